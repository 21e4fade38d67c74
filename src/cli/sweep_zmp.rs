//! `gaitplan sweep --zmp-sweeps`: the straight-leg plan's saving, the knees' above all,
//! against `options.zmp_sweep`, the ZMP's travel around the sole centre in single
//! support (DESIGN 1.1), at the request's baseline bend. Each value plans the
//! straight-leg plan with its own constant-height baseline, on the same ZMP reference.
//! On hoap1's default request the knees' saving is bounded by the reach at lift-off
//! (README, "What bounds the knees' saving"), and a wider sweep puts the COG further
//! back there, so the two legs share the reach.

use super::sweep::{
    Figures, KNEE, Saving, Unit, legs_joint_energy, parse_number_list, plan_metrics,
};
use super::table::render;
use crate::gait::output::Metrics;
use crate::gait::robot::model::Model;
use crate::gait::spec::Method;
use crate::request::{PlanOptions, PlanRequest};
use serde::Serialize;

/// The ZMP sweeps of a sweep, m, ascending, distinct.
#[derive(Clone, Debug, PartialEq)]
pub struct ZmpSweeps(pub Vec<f64>);

/// Parses `--zmp-sweeps`: comma-separated finite numbers of metres, at least 0,
/// distinct, sorted ascending (the request validation checks the upper end, half the
/// sole length).
pub fn parse_zmp_sweeps(text: &str) -> Result<ZmpSweeps, String> {
    let metres = Unit {
        symbol: "m",
        plural: "metres",
        example: "0.01,0.02,0.025",
    };
    parse_number_list(text, metres, |part, v| {
        (v.is_finite() && v >= 0.0).then_some(()).ok_or_else(|| {
            format!(
                "{part} m: a ZMP sweep must be a finite number of metres, at least 0 (0 = the paper's line between the sole centres)"
            )
        })
    })
    .map(ZmpSweeps)
}

/// One ZMP sweep of the sweep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ZmpRow {
    /// m.
    pub zmp_sweep_m: f64,
    /// What made the straight-leg plan's waist height (`metrics.height_search`).
    pub height_search: Option<String>,
    #[serde(flatten)]
    pub figures: Option<Figures>,
    /// Both knees' energy per cycle at c, J: the baseline's, the plan's, the saving.
    pub knees_energy_per_cycle_j: Option<Saving>,
    pub knee_straight_spells_per_cycle: Option<f64>,
    /// m.
    pub zmp_error_max_m: Option<f64>,
    /// m.
    pub zmp_margin_min_m: Option<f64>,
    pub error: Option<String>,
}

/// The ZMP sweep, as printed on stdout.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ZmpSweepReport {
    pub robot: String,
    /// The baselines' knee bend, deg (`null` when no value planned).
    pub baseline_knee_bend_deg: Option<f64>,
    pub rows: Vec<ZmpRow>,
}

/// `req` as a straight-leg plan with `options.zmp_sweep = sweep_m`.
pub fn request_with_sweep(req: &PlanRequest, sweep_m: f64) -> PlanRequest {
    let mut r = req.clone();
    r.method = Some(Method::StraightLeg);
    let mut o: PlanOptions = r.options.take().unwrap_or_default();
    o.zmp_sweep = Some(sweep_m);
    r.options = Some(o);
    r
}

/// The row of one sweep value from its plan's metrics, or why it failed.
fn row(model: &Model, sweep_m: f64, result: Result<Metrics, String>) -> ZmpRow {
    match result {
        Ok(m) => {
            let base = m.baseline.as_deref();
            ZmpRow {
                zmp_sweep_m: sweep_m,
                height_search: m.height_search.clone(),
                figures: Figures::of(&m),
                knees_energy_per_cycle_j: base.map(|b| {
                    Saving::of(
                        legs_joint_energy(model, b, KNEE),
                        legs_joint_energy(model, &m, KNEE),
                    )
                }),
                knee_straight_spells_per_cycle: m.knee_straight_spells_per_cycle,
                zmp_error_max_m: Some(m.zmp_error_max_m),
                zmp_margin_min_m: Some(m.zmp_margin_min_m),
                error: None,
            }
        }
        Err(e) => ZmpRow {
            zmp_sweep_m: sweep_m,
            height_search: None,
            figures: None,
            knees_energy_per_cycle_j: None,
            knee_straight_spells_per_cycle: None,
            zmp_error_max_m: None,
            zmp_margin_min_m: None,
            error: Some(e),
        },
    }
}

/// The sweep over `sweeps` for `req` on `model`.
pub fn sweep_zmp(model: &Model, req: &PlanRequest, sweeps: &[f64]) -> ZmpSweepReport {
    let planned: Vec<(f64, Result<Metrics, String>)> = sweeps
        .iter()
        .map(|&s| (s, plan_metrics(model, &request_with_sweep(req, s))))
        .collect();
    let bend = planned
        .iter()
        .find_map(|(_, r)| r.as_ref().ok().map(|m| m.baseline_knee_bend_deg));
    ZmpSweepReport {
        robot: model.name.clone(),
        baseline_knee_bend_deg: bend,
        rows: planned
            .into_iter()
            .map(|(s, result)| row(model, s, result))
            .collect(),
    }
}

/// The human table of a ZMP sweep (stderr).
pub fn human(report: &ZmpSweepReport) -> String {
    let header: Vec<String> = [
        "ZMP sweep (m)",
        "height search",
        "base (J)",
        "straight (J)",
        "saving",
        "knees base (J)",
        "knees (J)",
        "knees' saving",
        "knee RMS saving",
        "spells/cycle",
        "ZMP err max (mm)",
        "margin (mm)",
    ]
    .map(String::from)
    .to_vec();
    let num = |v: Option<f64>, d: usize| v.map_or("-".into(), |x| format!("{x:.d$}"));
    let pct = |v: Option<f64>| v.map_or("-".into(), |s| format!("{s:.1} %"));
    let mm = |v: Option<f64>| num(v.map(|x| 1e3 * x), 2);
    let rows: Vec<Vec<String>> = report
        .rows
        .iter()
        .map(|r| {
            let e = r.figures.as_ref().map(|f| &f.energy_per_cycle_j);
            let k = r.knees_energy_per_cycle_j.as_ref();
            let rms = r.figures.as_ref().map(|f| &f.knee_torque_rms_nm);
            vec![
                format!("{:.4}", r.zmp_sweep_m),
                r.height_search.clone().unwrap_or_else(|| "-".into()),
                num(e.and_then(|e| e.baseline), 2),
                num(e.and_then(|e| e.straight_leg), 2),
                pct(e.and_then(|e| e.saving_pct)),
                num(k.and_then(|k| k.baseline), 3),
                num(k.and_then(|k| k.straight_leg), 3),
                pct(k.and_then(|k| k.saving_pct)),
                pct(rms.and_then(|k| k.saving_pct)),
                num(r.knee_straight_spells_per_cycle, 1),
                mm(r.zmp_error_max_m),
                mm(r.zmp_margin_min_m),
            ]
        })
        .collect();
    let bend = report
        .baseline_knee_bend_deg
        .map_or("-".into(), |b| format!("{b:.1}"));
    let mut out = format!(
        "Straight-leg plan against options.zmp_sweep, {} (its own {bend} deg baseline at each \
         sweep; energy per cycle at c; savings = 1 - straight / base)\n",
        report.robot
    );
    out.push_str(&render(&header, &rows));
    for r in &report.rows {
        if let Some(e) = &r.error {
            out.push_str(&format!("at {:.4} m: {e}\n", r.zmp_sweep_m));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::planner;
    use crate::gait::robot::hoap1;

    #[test]
    fn zmp_sweeps_parse_sorted_and_bad_ones_are_named() {
        assert_eq!(
            parse_zmp_sweeps("0.02, 0,0.01").unwrap(),
            ZmpSweeps(vec![0.0, 0.01, 0.02])
        );
        assert!(
            parse_zmp_sweeps("0.01,x")
                .unwrap_err()
                .contains("'x' is not a number of metres")
        );
        assert!(
            parse_zmp_sweeps("-0.01")
                .unwrap_err()
                .contains("at least 0")
        );
        assert!(
            parse_zmp_sweeps("0.01,0.01")
                .unwrap_err()
                .contains("0.01 m is given twice")
        );
        assert!(
            parse_zmp_sweeps("0.01,,0.02")
                .unwrap_err()
                .contains("empty entry")
        );
    }

    /// Each row is the plan of the request at its sweep: the sweep reaches the spec, and
    /// the knees' figures are those of the two knee joints of the plan and its baseline.
    /// A sweep beyond half the sole is refused by the request validation, naming the
    /// field.
    #[test]
    fn zmp_sweep_rows_are_the_plans_at_each_sweep_on_hoap1() {
        let model = hoap1::model();
        let mut req = PlanRequest::default_request();
        req.regular_gait_mut().unwrap().steps = Some(4);
        let report = sweep_zmp(&model, &req, &[0.005, 0.02]);
        assert_eq!(report.rows.len(), 2);
        let mut savings = Vec::new();
        for row in &report.rows {
            let spec = request_with_sweep(&req, row.zmp_sweep_m)
                .resolve(&model)
                .unwrap();
            assert_eq!(spec.options.zmp_sweep, row.zmp_sweep_m);
            let out = planner::plan(&model, &spec, &mut |_| true).unwrap();
            let m = &out.metrics;
            let base = m.baseline.as_deref().unwrap();
            let knees = |m: &Metrics| {
                let j = m.joint_energy_per_cycle_j.as_ref().unwrap();
                j["l_knee"] + j["r_knee"]
            };
            let k = row.knees_energy_per_cycle_j.as_ref().expect("planned");
            assert_eq!(k.baseline, Some(knees(base)));
            assert_eq!(k.straight_leg, Some(knees(m)));
            assert_eq!(k.saving_pct, Some(100.0 * (1.0 - knees(m) / knees(base))));
            assert_eq!(row.height_search, m.height_search);
            assert_eq!(row.zmp_margin_min_m, Some(m.zmp_margin_min_m));
            assert_eq!(
                row.figures
                    .as_ref()
                    .unwrap()
                    .energy_per_cycle_j
                    .straight_leg,
                m.energy_per_cycle_j
            );
            savings.push(k.saving_pct.unwrap());
        }
        assert_ne!(savings[0], savings[1], "the sweep changes the plan");
        let json: serde_json::Value = serde_json::to_value(&report).unwrap();
        assert!(json["rows"][1]["knees_energy_per_cycle_j"]["saving_pct"].is_number());
        assert!(json["rows"][1]["energy_per_cycle_j"]["saving_pct"].is_number());
        eprint!("{}", human(&report));
        let e = request_with_sweep(&req, 0.05).resolve(&model).unwrap_err();
        assert!(e.0.iter().any(|f| f.field == "options.zmp_sweep"), "{e:?}");
    }
}
