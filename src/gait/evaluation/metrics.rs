//! The metrics of DESIGN section 2 that follow from the kinematics of a plan. The
//! dynamic ones (torques, energy, indexes) stay `null` here; the dynamics fill them.
// Index loops over fixed small arrays (axes, joints) read like the equations.
#![allow(clippy::needless_range_loop)]

use crate::gait::output::{Metrics, Trajectory};
use crate::gait::pattern::convergence::LoopOutcome;
use crate::gait::pattern::footsteps::{SupportPolygon, Timeline};
use crate::gait::robot::model::{Model, Side};
use crate::gait::spec::PlanSpec;

/// A knee within this of straight counts as straight, deg (DESIGN 2).
pub const STRAIGHT_DEG: f64 = 2.0;
/// A bend over this separates two straight spells, deg (DESIGN 2).
pub const SPELL_BREAK_DEG: f64 = 5.0;

/// Knee bend (canonical: 0 = straight, positive = bent) of `side` at sample q, rad.
pub fn knee_bend(model: &Model, side: Side, q: &[f64]) -> f64 {
    let leg = model.leg(side);
    leg.axis_sign[3] * q[leg.q_indices[3]]
}

/// Straight-knee statistics: (share of stance samples with the stance knee within
/// 2 deg of straight, spells per leg per walking cycle). A spell starts when a stance
/// knee comes within 2 deg of straight after the knee was last bent over 5 deg (or at
/// the start); a walking cycle is two steps.
pub fn knee_straight_stats(model: &Model, traj: &Trajectory, steps: usize) -> (f64, f64) {
    let mut stance = 0usize;
    let mut straight = 0usize;
    let mut spells = [0usize; 2];
    let mut armed = [true; 2];
    for s in &traj.samples {
        for side in Side::BOTH {
            let bend = knee_bend(model, side, &s.q).to_degrees();
            if bend > SPELL_BREAK_DEG {
                armed[side.index()] = true;
            }
            if s.support.is_stance(side) {
                stance += 1;
                if bend < STRAIGHT_DEG {
                    straight += 1;
                    if armed[side.index()] {
                        spells[side.index()] += 1;
                        armed[side.index()] = false;
                    }
                }
            }
        }
    }
    let cycles = (steps as f64 / 2.0).max(1.0);
    let fraction = if stance > 0 {
        straight as f64 / stance as f64
    } else {
        0.0
    };
    (fraction, (spells[0] + spells[1]) as f64 / 2.0 / cycles)
}

/// Metrics of a constant-height (or any kinematic) plan. `time_offset` is the ramp
/// before the timeline starts (0 without `options.ramp_s`), s.
pub fn kinematic_metrics(
    model: &Model,
    spec: &PlanSpec,
    timeline: &Timeline,
    time_offset: f64,
    traj: &Trajectory,
    outcome: &LoopOutcome,
    compute_s: f64,
) -> Metrics {
    let n = traj.samples.len();
    let mut sq = 0.0;
    let mut err_max: f64 = 0.0;
    let mut margin = f64::INFINITY;
    let mut bend_min = f64::INFINITY;
    let mut zmin = f64::INFINITY;
    let mut zmax = f64::NEG_INFINITY;
    let mut roll_max: f64 = 0.0;
    let mut hint = 0;
    for s in &traj.samples {
        let e = (s.zmp_ref[0] - s.zmp[0]).hypot(s.zmp_ref[1] - s.zmp[1]);
        sq += e * e;
        err_max = err_max.max(e);
        // Trajectory time minus the ramp before the plan is timeline time.
        let (support, feet) = timeline.stance_footprints(s.t - time_offset, hint);
        hint = timeline.phase_at(s.t - time_offset, hint);
        margin = margin.min(SupportPolygon::new(model, support, &feet).signed_distance(s.zmp));
        for side in Side::BOTH {
            if s.support.is_stance(side) {
                bend_min = bend_min.min(knee_bend(model, side, &s.q));
            }
        }
        zmin = zmin.min(s.waist[2]);
        zmax = zmax.max(s.waist[2]);
        roll_max = roll_max.max(s.waist[3].abs());
    }
    let steps = timeline.footprints.len() - 2;
    let (fraction, spells) = knee_straight_stats(model, traj, steps);
    Metrics {
        iterations: outcome.iterations,
        converged: outcome.converged,
        stop_reason: outcome.stop_reason,
        iterations_run: outcome.iterations,
        height_search: None,
        height_step_max_m: None,
        height_clamp_share: None,
        height_stationary: None,
        knee_shaped: None,
        zmp_error_rms_m: (sq / n.max(1) as f64).sqrt(),
        zmp_error_max_m: err_max,
        zmp_margin_min_m: margin,
        knee_bend_min_deg: bend_min.to_degrees(),
        waist_roll_max_deg: roll_max.to_degrees(),
        swing_path: timeline.swing_path,
        knee_straight_fraction: Some(fraction),
        knee_straight_spells_per_cycle: Some(spells),
        waist_height_min_m: zmin,
        waist_height_max_m: zmax,
        ksi_mean: None,
        kti_mean: None,
        knee_torque_peak_nm: None,
        knee_torque_rms_nm: None,
        energy_per_cycle_j: None,
        joule_energy_per_cycle_j: None,
        mechanical_energy_per_cycle_j: None,
        energy_per_cycle_half_c_j: None,
        energy_per_cycle_double_c_j: None,
        torque_limit_ratio_max: None,
        friction_required: None,
        motor_peak_torque_ratio: None,
        motor_rms_torque_ratio: None,
        motor_voltage_ratio: None,
        motor_voltage_max_v: None,
        joint_drive: None,
        samples: n,
        duration_s: traj.samples.last().map_or(0.0, |s| s.t),
        compute_s,
        joint_energy_per_cycle_j: None,
        baseline_knee_bend_deg: spec.options.baseline_knee_bend_deg,
        baseline: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::output::{FeetPoses, PerLeg, Sample, Support};
    use crate::gait::robot::hoap1;

    #[test]
    fn straight_spells_need_a_bend_between_them() {
        let m = hoap1::model();
        let kl = m.leg(Side::Left).q_indices[3];
        let kr = m.leg(Side::Right).q_indices[3];
        // Left knee (deg): 10, 1, 3, 1 (no new spell: never over 5), 6, 0.5 (new spell).
        let bends = [10.0, 1.0, 3.0, 1.0, 6.0, 0.5];
        let samples = bends
            .iter()
            .enumerate()
            .map(|(i, &b): (usize, &f64)| {
                let mut q = m.home.clone();
                q[kl] = b.to_radians();
                q[kr] = 30f64.to_radians();
                Sample {
                    i,
                    t: i as f64,
                    q,
                    qd: vec![0.0; m.nq()],
                    qdd: vec![0.0; m.nq()],
                    waist: [0.0; 6],
                    cog: [0.0; 3],
                    zmp: [0.0; 2],
                    zmp_ref: [0.0; 2],
                    support: Support::Left,
                    feet: FeetPoses::default(),
                    ksi: PerLeg::default(),
                    kti: PerLeg::default(),
                    tau: vec![],
                    power: 0.0,
                }
            })
            .collect();
        let traj = Trajectory {
            robot: "hoap1".into(),
            joints: m.joint_names(),
            dt: 1.0,
            samples,
        };
        let (fraction, spells) = knee_straight_stats(&m, &traj, 2);
        // 3 of 6 stance samples straight (the right leg swings); 2 spells of the left
        // leg, 0 of the right, over 1 cycle: mean 1 per leg.
        assert!((fraction - 0.5).abs() < 1e-12);
        assert!((spells - 1.0).abs() < 1e-12);
    }
}
