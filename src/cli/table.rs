//! Tables for people, printed on stderr by `gaitplan plan` for a straight-leg plan: the
//! baseline and the straight-leg figures side by side in the manner of the paper's
//! Table I, and the electrical energy of one walking cycle joint by joint.
//!
//! Every figure comes from the plan's own metrics and trajectories; nothing here is
//! a constant of the paper.

use crate::gait::evaluation::drive::{DriveReport, drive_report};
use crate::gait::evaluation::energy::{EnergyOptions, joint_energies_over, walking_cycle};
use crate::gait::output::{Metrics, PlanOutput, Support, Trajectory};
use crate::gait::robot::model::Model;

/// Lays out a table: the first column left-aligned, the others right-aligned, columns
/// two spaces apart, a rule under the header. Every line has the same width.
pub fn render(header: &[String], rows: &[Vec<String>]) -> String {
    let columns = header.len();
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        assert_eq!(
            r.len(),
            columns,
            "a row of {} cells in a table of {columns}",
            r.len()
        );
        for (w, cell) in width.iter_mut().zip(r) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: &[String]| {
        let mut s = String::new();
        for (k, (cell, &w)) in cells.iter().zip(&width).enumerate() {
            if k == 0 {
                s.push_str(&format!("{cell:<w$}"));
            } else {
                s.push_str(&format!("  {cell:>w$}"));
            }
        }
        s.push('\n');
        s
    };
    let total = width.iter().sum::<usize>() + 2 * (columns.saturating_sub(1));
    let mut out = line(header);
    out.push_str(&"-".repeat(total));
    out.push('\n');
    for r in rows {
        out.push_str(&line(r));
    }
    out
}

/// A value with `decimals` decimals, `n/a` when the metric is absent or not finite.
fn cell(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        _ => "n/a".into(),
    }
}

/// Change from `baseline` to `plan` in percent of |baseline|; `n/a` when either is
/// absent or the baseline is 0.
pub fn change_percent(baseline: Option<f64>, plan: Option<f64>) -> Option<f64> {
    match (baseline, plan) {
        (Some(b), Some(p)) if b != 0.0 && b.is_finite() && p.is_finite() => {
            Some(100.0 * (p - b) / b.abs())
        }
        _ => None,
    }
}

/// One row of Table I: its label (with the unit), how to read the figure from a
/// metric set (already scaled to the unit), and the decimals shown.
struct Figure {
    label: &'static str,
    value: fn(&Metrics) -> Option<f64>,
    decimals: usize,
}

const MM: f64 = 1e3;

/// The figures of DESIGN section 2 that a plan and its baseline both have.
const FIGURES: &[Figure] = &[
    Figure {
        label: "energy per cycle at c (J)",
        value: |m| m.energy_per_cycle_j,
        decimals: 2,
    },
    Figure {
        label: "  Joule part (J)",
        value: |m| m.joule_energy_per_cycle_j,
        decimals: 2,
    },
    Figure {
        label: "  mechanical part (J)",
        value: |m| m.mechanical_energy_per_cycle_j,
        decimals: 2,
    },
    Figure {
        label: "energy per cycle at c/2 (J)",
        value: |m| m.energy_per_cycle_half_c_j,
        decimals: 2,
    },
    Figure {
        label: "energy per cycle at 2c (J)",
        value: |m| m.energy_per_cycle_double_c_j,
        decimals: 2,
    },
    Figure {
        label: "knee torque peak (N m)",
        value: |m| m.knee_torque_peak_nm,
        decimals: 3,
    },
    Figure {
        label: "knee torque RMS (N m)",
        value: |m| m.knee_torque_rms_nm,
        decimals: 3,
    },
    Figure {
        label: "KSI mean",
        value: |m| m.ksi_mean,
        decimals: 4,
    },
    Figure {
        label: "KTI mean",
        value: |m| m.kti_mean,
        decimals: 4,
    },
    Figure {
        label: "knee straight, share of stance (%)",
        value: |m| m.knee_straight_fraction.map(|f| 100.0 * f),
        decimals: 1,
    },
    Figure {
        label: "knee straight spells per cycle",
        value: |m| m.knee_straight_spells_per_cycle,
        decimals: 2,
    },
    Figure {
        label: "knee bend min (deg)",
        value: |m| Some(m.knee_bend_min_deg),
        decimals: 1,
    },
    Figure {
        label: "waist height min (mm)",
        value: |m| Some(m.waist_height_min_m * MM),
        decimals: 1,
    },
    Figure {
        label: "waist height max (mm)",
        value: |m| Some(m.waist_height_max_m * MM),
        decimals: 1,
    },
    Figure {
        label: "ZMP error RMS (mm)",
        value: |m| Some(m.zmp_error_rms_m * MM),
        decimals: 3,
    },
    Figure {
        label: "ZMP error max (mm)",
        value: |m| Some(m.zmp_error_max_m * MM),
        decimals: 3,
    },
    Figure {
        label: "ZMP margin in the support polygon (mm)",
        value: |m| Some(m.zmp_margin_min_m * MM),
        decimals: 1,
    },
    Figure {
        label: "torque limit ratio max",
        value: |m| m.torque_limit_ratio_max,
        decimals: 3,
    },
    Figure {
        label: "motor peak torque ratio",
        value: |m| m.motor_peak_torque_ratio,
        decimals: 3,
    },
    Figure {
        label: "motor RMS torque ratio",
        value: |m| m.motor_rms_torque_ratio,
        decimals: 3,
    },
    Figure {
        label: "motor voltage ratio",
        value: |m| m.motor_voltage_ratio,
        decimals: 3,
    },
    Figure {
        label: "motor voltage max (V)",
        value: |m| m.motor_voltage_max_v,
        decimals: 2,
    },
    Figure {
        label: "friction coefficient required",
        value: |m| m.friction_required,
        decimals: 3,
    },
    Figure {
        label: "iterations",
        value: |m| Some(f64::from(m.iterations)),
        decimals: 0,
    },
    Figure {
        label: "compute time (ms)",
        value: |m| Some(m.compute_s * 1e3),
        decimals: 1,
    },
];

/// Table I of a straight-leg plan: its baseline and itself side by side with the change
/// in percent. `None` for a plan without a baseline (constant height).
pub fn table_one(robot: &str, metrics: &Metrics) -> Option<String> {
    let baseline = metrics.baseline.as_deref()?;
    let header = vec![
        String::new(),
        format!(
            "baseline ({} deg bend)",
            trim_number(baseline.baseline_knee_bend_deg)
        ),
        "straight-leg".to_string(),
        "change".to_string(),
    ];
    let rows: Vec<Vec<String>> = FIGURES
        .iter()
        .map(|f| {
            let (b, p) = ((f.value)(baseline), (f.value)(metrics));
            vec![
                f.label.to_string(),
                cell(b, f.decimals),
                cell(p, f.decimals),
                change_percent(b, p).map_or("n/a".into(), |c| format!("{c:+.1} %")),
            ]
        })
        .collect();
    Some(format!(
        "Table I, {robot}: constant-height baseline against straight-leg walking \
         (one walking cycle: right touch-down to right touch-down in mid-walk)\n{}\
         (the straight-leg compute time includes planning its baseline)\n",
        render(&header, &rows)
    ))
}

/// A bend like 40 as "40", 37.5 as "37.5".
fn trim_number(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e6 {
        format!("{x:.0}")
    } else {
        format!("{x}")
    }
}

/// Electrical energy of each joint over the trajectory's walking cycle (the window and
/// power of `energy_per_cycle_j`, at the model's motor constant c), J, in
/// `traj.joints` order, with the cycle in s. `None` without a full walking cycle.
pub fn joint_energies(model: &Model, traj: &Trajectory) -> Option<(Vec<f64>, (f64, f64))> {
    let supports: Vec<Support> = traj.samples.iter().map(|s| s.support).collect();
    let window = walking_cycle(&supports)?;
    let per_joint = joint_energies_over(model, traj, &EnergyOptions::nominal(), window);
    let cycle = (traj.samples[window.0].t, traj.samples[window.1].t);
    Some((per_joint.iter().map(|e| e.electrical_j).collect(), cycle))
}

/// The per-joint breakdown of one walking cycle's electrical energy for the baseline
/// and the straight-leg trajectory: J per joint and its share of the total.
pub fn joint_energy_table(
    joints: &[String],
    baseline: &[f64],
    plan: &[f64],
    cycle: (f64, f64),
) -> String {
    let share = |v: f64, total: f64| {
        if total > 0.0 {
            format!("{:.1} %", 100.0 * v / total)
        } else {
            "n/a".into()
        }
    };
    let (tb, tp): (f64, f64) = (baseline.iter().sum(), plan.iter().sum());
    let header: Vec<String> = [
        "joint",
        "baseline (J)",
        "share",
        "straight-leg (J)",
        "share",
    ]
    .map(String::from)
    .into();
    let mut rows: Vec<Vec<String>> = joints
        .iter()
        .zip(baseline.iter().zip(plan))
        .map(|(name, (&b, &p))| {
            vec![
                name.clone(),
                format!("{b:.3}"),
                share(b, tb),
                format!("{p:.3}"),
                share(p, tp),
            ]
        })
        .collect();
    rows.push(vec![
        "total".into(),
        format!("{tb:.3}"),
        share(tb, tb),
        format!("{tp:.3}"),
        share(tp, tp),
    ]);
    format!(
        "Electrical energy of one walking cycle per joint (t = {:.3}..{:.3} s, motor constant c)\n{}",
        cycle.0,
        cycle.1,
        render(&header, &rows)
    )
}

/// Each joint's drive demand against its capability (DESIGN 1.5, [`drive_report`]):
/// peak and RMS motor torque tau_m = tau + J_m G^2 qdd, peak speed and peak terminal
/// voltage, each with its rating and the ratio, for one trajectory.
pub fn drive_table(title: &str, report: &DriveReport) -> String {
    let header: Vec<String> = [
        "joint",
        "peak (N m)",
        "of",
        "ratio",
        "RMS (N m)",
        "of",
        "ratio",
        "speed (rad/s)",
        "of",
        "ratio",
        "voltage (V)",
        "of",
        "ratio",
    ]
    .map(String::from)
    .into();
    let rows: Vec<Vec<String>> = report
        .joints
        .iter()
        .map(|j| {
            vec![
                j.joint.clone(),
                format!("{:.3}", j.peak_torque_nm),
                format!("{:.3}", j.peak_torque_capability_nm),
                format!("{:.3}", j.peak_torque_ratio),
                format!("{:.3}", j.rms_torque_nm),
                format!("{:.3}", j.rms_torque_capability_nm),
                format!("{:.3}", j.rms_torque_ratio),
                format!("{:.2}", j.speed_max_rad_s),
                format!("{:.2}", j.no_load_speed_rad_s),
                format!("{:.3}", j.speed_ratio),
                format!("{:.2}", j.voltage_max_v),
                format!("{:.2}", j.supply_voltage_v),
                format!("{:.3}", j.voltage_ratio),
            ]
        })
        .collect();
    format!(
        "Drive demand against rating per joint, {title} (peak over the plan, RMS over the \
         walking cycle; torque at the joint incl. J_m G^2 qdd; ratings: min(stall K_t U / R G eta, \
         gearhead intermittent), min(rated G eta, gearhead continuous), U / (K_t G), U)\n{}",
        render(&header, &rows)
    )
}

/// Both tables of a straight-leg plan, for stderr; `None` for a plan without a
/// baseline. The per-joint table is left out (with a line saying why) when a
/// trajectory has no full walking cycle.
pub fn straight_leg_report(model: &Model, out: &PlanOutput) -> Option<String> {
    let mut text = table_one(&model.name, &out.metrics)?;
    let breakdown = out.baseline.as_ref().and_then(|b| {
        let (base, cycle) = joint_energies(model, &b.trajectory)?;
        let (plan, _) = joint_energies(model, &out.trajectory)?;
        Some(joint_energy_table(
            &out.trajectory.joints,
            &base,
            &plan,
            cycle,
        ))
    });
    text.push('\n');
    match breakdown {
        Some(t) => text.push_str(&t),
        None => text.push_str("no per-joint energy: the walk has no full walking cycle\n"),
    }
    if let Some(b) = &out.baseline {
        text.push('\n');
        text.push_str(&drive_table(
            "baseline",
            &drive_report(model, &b.trajectory),
        ));
    }
    text.push('\n');
    text.push_str(&drive_table(
        "straight-leg",
        &drive_report(model, &out.trajectory),
    ));
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::output::StopReason;
    use crate::gait::planner;
    use crate::gait::robot::hoap1;
    use crate::gait::spec::Method;
    use crate::request::PlanRequest;

    fn metrics(energy: Option<f64>, rms_m: f64) -> Metrics {
        Metrics {
            iterations: 7,
            converged: true,
            stop_reason: StopReason::Converged,
            iterations_run: 7,
            height_search: None,
            height_step_max_m: None,
            height_clamp_share: None,
            height_stationary: None,
            knee_shaped: None,
            zmp_error_rms_m: rms_m,
            zmp_error_max_m: 2.0 * rms_m,
            zmp_margin_min_m: 0.03,
            knee_bend_min_deg: 1.5,
            waist_roll_max_deg: 0.0,
            swing_path: Default::default(),
            knee_straight_fraction: Some(0.25),
            knee_straight_spells_per_cycle: Some(2.0),
            waist_height_min_m: 0.25,
            waist_height_max_m: 0.27,
            ksi_mean: Some(0.1),
            kti_mean: None,
            knee_torque_peak_nm: Some(1.5),
            knee_torque_rms_nm: Some(0.5),
            energy_per_cycle_j: energy,
            joule_energy_per_cycle_j: energy,
            mechanical_energy_per_cycle_j: Some(0.0),
            energy_per_cycle_half_c_j: energy,
            energy_per_cycle_double_c_j: energy,
            torque_limit_ratio_max: Some(0.8),
            friction_required: Some(0.05),
            motor_peak_torque_ratio: Some(0.5),
            motor_rms_torque_ratio: Some(0.4),
            motor_voltage_ratio: Some(0.3),
            motor_voltage_max_v: Some(3.6),
            joint_drive: None,
            samples: 100,
            duration_s: 0.5,
            compute_s: 0.25,
            joint_energy_per_cycle_j: None,
            baseline_knee_bend_deg: 40.0,
            baseline: None,
        }
    }

    #[test]
    fn table_one_lays_out_every_figure_with_its_change() {
        let mut plan = metrics(Some(5.0), 0.002);
        plan.baseline = Some(Box::new(metrics(Some(10.0), 0.001)));
        let text = table_one("hoap1", &plan).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        // title, header, rule, one row per figure, footnote
        assert_eq!(lines.len(), 3 + FIGURES.len() + 1, "{text}");
        let header = lines[1];
        assert!(header.contains("baseline (40 deg bend)"), "{header}");
        assert!(header.ends_with("change"), "{header}");
        let width = header.chars().count();
        for l in &lines[1..lines.len() - 1] {
            assert_eq!(l.chars().count(), width, "ragged line {l:?} in\n{text}");
        }
        assert!(lines[2].chars().all(|c| c == '-'));
        let row = |label: &str| -> Vec<&str> {
            let l = lines
                .iter()
                .find(|l| l.starts_with(label))
                .unwrap_or_else(|| panic!("no row {label} in\n{text}"));
            // the columns after the label, split on the two-space gaps
            l[label.len()..]
                .split("  ")
                .map(str::trim)
                .filter(|c| !c.is_empty())
                .collect()
        };
        assert_eq!(
            row("energy per cycle at c (J)"),
            ["10.00", "5.00", "-50.0 %"]
        );
        assert_eq!(row("ZMP error RMS (mm)"), ["1.000", "2.000", "+100.0 %"]);
        // a metric neither has: n/a, and no change
        assert_eq!(row("KTI mean"), ["n/a", "n/a", "n/a"]);
        // the numbers line up under their header: right edges of the value columns
        let edge = |l: &str, cell: &str| l.find(cell).unwrap() + cell.len();
        let e = lines
            .iter()
            .find(|l| l.starts_with("energy per cycle at c (J)"))
            .unwrap();
        assert_eq!(edge(e, "10.00"), edge(header, "baseline (40 deg bend)"));
        assert_eq!(edge(e, "-50.0 %"), width);
        // a plan without a baseline has no table
        assert!(table_one("hoap1", &metrics(Some(1.0), 0.001)).is_none());
    }

    #[test]
    fn change_is_relative_to_the_baseline_magnitude() {
        assert_eq!(change_percent(Some(4.0), Some(3.0)), Some(-25.0));
        assert_eq!(change_percent(Some(-2.0), Some(-1.0)), Some(50.0));
        assert_eq!(change_percent(Some(0.0), Some(1.0)), None);
        assert_eq!(change_percent(None, Some(1.0)), None);
    }

    #[test]
    fn joint_table_shares_add_up_and_columns_align() {
        let joints = ["a".to_string(), "knee".to_string()];
        let t = joint_energy_table(&joints, &[1.0, 3.0], &[0.5, 0.5], (1.0, 3.0));
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 1 + 2 + joints.len() + 1, "{t}");
        let width = lines[1].chars().count();
        assert!(lines[1..].iter().all(|l| l.chars().count() == width), "{t}");
        assert!(
            lines[3].starts_with("a ") && lines[3].contains("25.0 %"),
            "{t}"
        );
        assert!(
            lines[4].contains("75.0 %") && lines[4].contains("50.0 %"),
            "{t}"
        );
        assert!(
            lines[5].starts_with("total") && lines[5].contains("4.000"),
            "{t}"
        );
    }

    /// The per-joint energies of a real straight-leg plan of hoap1 (a short walk) add
    /// up to the plan's `energy_per_cycle_j`, for the plan and for its baseline.
    #[test]
    fn per_joint_energies_add_up_to_the_cycle_energy_of_a_real_plan() {
        let model = hoap1::model();
        let mut req = PlanRequest::default_request();
        req.method = Some(Method::StraightLeg);
        req.regular_gait_mut().unwrap().steps = Some(4);
        let spec = req.resolve(&model).unwrap();
        let out = planner::plan(&model, &spec, &mut |_| true).unwrap();
        let baseline = out
            .baseline
            .as_ref()
            .expect("a straight-leg plan has a baseline");
        let cases = [
            (&out.trajectory, &out.metrics),
            (
                &baseline.trajectory,
                out.metrics.baseline.as_deref().unwrap(),
            ),
        ];
        for (traj, m) in cases {
            let (per_joint, cycle) = joint_energies(&model, traj).expect("4 steps hold a cycle");
            assert_eq!(per_joint.len(), model.nq());
            assert!(cycle.1 > cycle.0);
            let total: f64 = per_joint.iter().sum();
            let reported = m.energy_per_cycle_j.expect("energy per cycle");
            assert!(reported > 0.0);
            assert!(
                ((total - reported) / reported).abs() < 1e-9,
                "sum over joints {total} J against energy_per_cycle_j {reported} J"
            );
            assert!(per_joint.iter().all(|&e| e >= 0.0), "{per_joint:?}");
        }
        let report = straight_leg_report(&model, &out).unwrap();
        for j in &out.trajectory.joints {
            assert!(report.contains(j.as_str()), "{j} missing from\n{report}");
        }
    }
}
