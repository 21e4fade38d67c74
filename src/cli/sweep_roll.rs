//! `gaitplan sweep --roll-limits`: the saving of the waist roll that unloads the
//! stance hip (`options.waist_roll: unload_hip`, DESIGN 1.4a) against its limit
//! `options.waist_roll_limit_deg`, at the request's baseline bend. Each limit plans the
//! straight-leg plan with its own (rolling) baseline; a limit of 0 is the paper's fixed
//! attitude, whose baseline is the reference of `total_vs_fixed_baseline_pct` and
//! `hip_roll_energy_vs_fixed_baseline_pct` (`1 - x / fixed baseline`).

use super::sweep::{
    Figures, HIP_ROLL, legs_joint_energy, parse_degree_list, plan_metrics, saving_percent,
};
use super::table::render;
use crate::gait::output::Metrics;
use crate::gait::robot::model::Model;
use crate::gait::spec::{Method, SwingPath, WaistRoll};
use crate::request::{PlanOptions, PlanRequest};
use serde::Serialize;

/// The roll limits of a sweep, deg, ascending, distinct; 0 = fixed attitude.
#[derive(Clone, Debug, PartialEq)]
pub struct RollLimits(pub Vec<f64>);

/// Parses `--roll-limits`: comma-separated finite numbers of degrees, at least 0,
/// distinct, sorted ascending (the request validation checks the upper end).
pub fn parse_roll_limits(text: &str) -> Result<RollLimits, String> {
    parse_degree_list(text, |part, v| {
        (v.is_finite() && v >= 0.0).then_some(()).ok_or_else(|| {
            format!(
                "{part} deg: a roll limit must be a finite number of degrees, at least 0 (0 = fixed attitude)"
            )
        })
    })
    .map(RollLimits)
}

/// One roll limit of the sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RollRow {
    /// deg; 0 = `waist_roll: fixed`.
    pub waist_roll_limit_deg: f64,
    /// The largest roll the plan reached, deg.
    pub waist_roll_max_deg: Option<f64>,
    /// The swing path the plan kept (a rolling plan keeps the cheaper, DESIGN 1.4a).
    pub swing_path: Option<SwingPath>,
    /// The straight knees against this plan's own (rolling) baseline.
    #[serde(flatten)]
    pub figures: Option<Figures>,
    /// The straight-leg plan's energy at c against the fixed-attitude baseline, %.
    pub total_vs_fixed_baseline_pct: Option<f64>,
    /// Both hip roll joints' energy at c of this plan's baseline, J.
    pub baseline_hip_roll_energy_j: Option<f64>,
    /// That energy against the fixed-attitude baseline's, %.
    pub hip_roll_energy_vs_fixed_baseline_pct: Option<f64>,
    pub error: Option<String>,
}

/// The roll sweep, as printed on stdout.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RollSweepReport {
    pub robot: String,
    /// The baselines' knee bend, deg (`null` when the fixed-attitude plan failed).
    pub baseline_knee_bend_deg: Option<f64>,
    /// The fixed-attitude baseline's energy per cycle at c, J.
    pub fixed_baseline_energy_per_cycle_j: Option<f64>,
    pub rows: Vec<RollRow>,
}

/// `req` as a straight-leg plan with the roll limit `limit_deg` (0 = fixed).
pub fn request_with_roll(req: &PlanRequest, limit_deg: f64) -> PlanRequest {
    let mut r = req.clone();
    r.method = Some(Method::StraightLeg);
    let mut o: PlanOptions = r.options.take().unwrap_or_default();
    if limit_deg > 0.0 {
        o.waist_roll = Some(WaistRoll::UnloadHip);
        o.waist_roll_limit_deg = Some(limit_deg);
    } else {
        o.waist_roll = Some(WaistRoll::Fixed);
        o.waist_roll_limit_deg = None;
    }
    r.options = Some(o);
    r
}

/// The sweep over `limits` for `req` on `model` (the fixed attitude is planned too,
/// as the reference, when 0 is not among the limits).
pub fn sweep_roll(model: &Model, req: &PlanRequest, limits: &[f64]) -> RollSweepReport {
    let mut planned: Vec<(f64, Result<Metrics, String>)> = Vec::new();
    let fixed = if limits.first() == Some(&0.0) {
        None
    } else {
        Some(plan_metrics(model, &request_with_roll(req, 0.0)))
    };
    for &l in limits {
        planned.push((l, plan_metrics(model, &request_with_roll(req, l))));
    }
    let fixed_metrics = match &fixed {
        Some(r) => r.as_ref().ok(),
        None => planned[0].1.as_ref().ok(),
    };
    let fixed_base = fixed_metrics.and_then(|m| m.baseline.as_deref());
    let bend = fixed_metrics.map(|m| m.baseline_knee_bend_deg);
    let fixed_energy = fixed_base.and_then(|b| b.energy_per_cycle_j);
    let fixed_hip = fixed_base.and_then(|b| legs_joint_energy(model, b, HIP_ROLL));
    let rows = planned
        .into_iter()
        .map(|(limit, result)| match result {
            Ok(m) => {
                let base_hip = m
                    .baseline
                    .as_deref()
                    .and_then(|b| legs_joint_energy(model, b, HIP_ROLL));
                RollRow {
                    waist_roll_limit_deg: limit,
                    waist_roll_max_deg: Some(m.waist_roll_max_deg),
                    swing_path: Some(m.swing_path),
                    figures: Figures::of(&m),
                    total_vs_fixed_baseline_pct: saving_percent(fixed_energy, m.energy_per_cycle_j),
                    baseline_hip_roll_energy_j: base_hip,
                    hip_roll_energy_vs_fixed_baseline_pct: saving_percent(fixed_hip, base_hip),
                    error: None,
                }
            }
            Err(e) => RollRow {
                waist_roll_limit_deg: limit,
                waist_roll_max_deg: None,
                swing_path: None,
                figures: None,
                total_vs_fixed_baseline_pct: None,
                baseline_hip_roll_energy_j: None,
                hip_roll_energy_vs_fixed_baseline_pct: None,
                error: Some(e),
            },
        })
        .collect();
    RollSweepReport {
        robot: model.name.clone(),
        baseline_knee_bend_deg: bend,
        fixed_baseline_energy_per_cycle_j: fixed_energy,
        rows,
    }
}

/// The human table of a roll sweep (stderr).
pub fn human(report: &RollSweepReport) -> String {
    let header: Vec<String> = [
        "roll limit (deg)",
        "largest roll (deg)",
        "swing path",
        "base (J)",
        "straight (J)",
        "knee saving",
        "vs fixed base",
        "base hip roll (J)",
        "vs fixed",
    ]
    .map(String::from)
    .to_vec();
    let num = |v: Option<f64>, d: usize| v.map_or("-".into(), |x| format!("{x:.d$}"));
    let pct = |v: Option<f64>| v.map_or("-".into(), |s| format!("{s:.1} %"));
    let rows: Vec<Vec<String>> = report
        .rows
        .iter()
        .map(|r| {
            let e = r.figures.as_ref().map(|f| &f.energy_per_cycle_j);
            vec![
                format!("{:.2}", r.waist_roll_limit_deg),
                num(r.waist_roll_max_deg, 2),
                r.swing_path.map_or("-".into(), |l| l.name().into()),
                num(e.and_then(|e| e.baseline), 2),
                num(e.and_then(|e| e.straight_leg), 2),
                pct(e.and_then(|e| e.saving_pct)),
                pct(r.total_vs_fixed_baseline_pct),
                num(r.baseline_hip_roll_energy_j, 2),
                pct(r.hip_roll_energy_vs_fixed_baseline_pct),
            ]
        })
        .collect();
    let mut out = format!(
        "Waist roll (unload_hip) against its limit, {} (energy per cycle at c; savings = 1 - \
         x / reference; 0 deg = fixed attitude)\n",
        report.robot
    );
    out.push_str(&render(&header, &rows));
    for r in &report.rows {
        if let Some(e) = &r.error {
            out.push_str(&format!("at {:.2} deg: {e}\n", r.waist_roll_limit_deg));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roll_limits_parse_sorted_and_bad_ones_are_named() {
        assert_eq!(
            parse_roll_limits("8, 0,4").unwrap(),
            RollLimits(vec![0.0, 4.0, 8.0])
        );
        assert!(parse_roll_limits("4,x").unwrap_err().contains("'x'"));
        assert!(parse_roll_limits("-1").unwrap_err().contains("at least 0"));
        assert!(parse_roll_limits("4,4").unwrap_err().contains("twice"));
        assert!(
            parse_roll_limits("4,,8")
                .unwrap_err()
                .contains("empty entry")
        );
    }

    /// The roll limit reaches the plan: 0 is the fixed attitude, a positive limit
    /// rolls, and the request validation sees the limit.
    #[test]
    fn roll_requests_carry_the_limit() {
        let req = PlanRequest::default_request();
        let m = crate::gait::robot::hoap1::model();
        let fixed = request_with_roll(&req, 0.0).resolve(&m).unwrap();
        assert_eq!(fixed.options.waist_roll, WaistRoll::Fixed);
        assert_eq!(fixed.options.waist_roll_limit_deg, None);
        let rolled = request_with_roll(&req, 6.0).resolve(&m).unwrap();
        assert_eq!(rolled.options.waist_roll, WaistRoll::UnloadHip);
        assert_eq!(rolled.options.waist_roll_limit_deg, Some(6.0));
        assert!(request_with_roll(&req, 45.0).resolve(&m).is_err());
    }
}
