//! The waist roll that unloads the stance hip (`options.waist_roll: "unload_hip"`,
//! DESIGN 1.4a, beyond the paper: the paper keeps the waist attitude fixed).
//!
//! In single support the stance hip roll joint holds the upper body (its COM above
//! the hip line and half the hip spacing towards the swing side) and the swing leg.
//! Rolling the waist towards the stance leg by phi turns that load's lever arm
//! (r_y, r_z) about the hip roll axis into r_y cos phi - r_z sin phi, so the gravity
//! moment falls. The swing hip rises by about hip spacing x sin phi, so at every
//! sample the roll is bounded by the largest roll at which the swing leg still
//! reaches its planned path with the stance leg straight (the highest waist a
//! straight-leg plan can take, Eq. 21), so the swing height is unchanged; and by
//! `waist_roll_limit_deg`. The roll is the smooth lower envelope of that bound
//! (`waist_height::smooth_lower_envelope`, half-width `TUNING.roll_blend_share` of
//! the single support): never above it, so 0 at lift-off, touch-down, in double
//! support and the settle phases, with angle, rate and acceleration continuous. With
//! the roll the swing rises sooner (`TUNING.roll_lift_share`, `footsteps`), since the
//! bound stays near 0 while the foot is low.
//!
//! Frames: world x forward, y left, z up; the roll is about the waist's own x axis
//! after its yaw (intrinsic Z-Y-X, DESIGN 1), rad, positive = left side up.

use super::convergence::LoopInputs;
use super::footsteps::Timeline;
use super::sway::SwayTrajectory;
use super::waist_height::smooth_lower_envelope;
use crate::gait::output::Support;
use crate::gait::robot::kinematics::{hip_position, max_waist_z};
use crate::gait::robot::model::{Model, Side};
use crate::gait::tuning::TUNING;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Bisection steps of the per-sample roll bound (2^-30 of the limit).
const BISECTION_STEPS: usize = 30;

/// The roll trajectory: per sample (rad) and the smoothing that made it.
#[derive(Clone, Debug, PartialEq)]
pub struct RollPlan {
    pub roll: Vec<f64>,
    /// Per sample, the largest roll towards the stance leg at which the swing leg
    /// still reaches its path from the straight-stance waist (rad, >= 0; 0 in double
    /// support and wherever the upright swing leg does not reach).
    pub bound: Vec<f64>,
    /// Half-width h of the smoothing's running means, samples: |roll| is the smooth
    /// lower envelope of `bound` ([`smooth_lower_envelope`]), so its third difference
    /// is at most 4 max(bound) / (2h + 1)^3.
    pub half_width: usize,
}

/// The roll at every sample of `inputs` (rad; 0 outside single support), for a waist
/// roll limit `limit` (rad). `inputs.waist_rot` must still be upright (yaw only).
///
/// Per sample of single support the bound is the largest roll, up to `limit`, at
/// which the swing leg reaches its foot from the straight-stance waist (0 where it
/// does not reach even upright: near lift-off and touch-down the trailing or leading
/// foot is a step away on the ground, and a straight-leg plan's waist there is held
/// down by the swing leg already, so any roll would bend the stance knee further).
/// |roll| is the bound's smooth lower envelope: never above it, exactly 0 wherever the
/// bound is 0 (every running minimum that reaches such a sample is 0), so through
/// double support, with angle, rate and acceleration continuous. Its half-width is `TUNING.roll_blend_share` of the
/// shortest single support, so a slower gait rolls more gently.
pub fn roll_trajectory(
    model: &Model,
    timeline: &Timeline,
    inputs: &LoopInputs,
    sway: &SwayTrajectory,
    limit: f64,
) -> RollPlan {
    let n = inputs.len();
    let mut bound = vec![0.0; n];
    let mut stance_sign = vec![0.0; n];
    let mut hint = 0;
    for (t, support) in inputs.support.iter().enumerate() {
        let stance = match support {
            Support::Left => Side::Left,
            Support::Right => Side::Right,
            Support::Double => continue,
        };
        // Towards the stance leg: left stance rolls the left side down (phi < 0).
        stance_sign[t] = -stance.sign();
        let xy = sway.eval(inputs.t[t], &mut hint).pos;
        let reaches = swing_shortfall(model, inputs, t, xy, stance, 0.0).is_some_and(|s| s < 0.0);
        if reaches {
            bound[t] = sample_bound(model, inputs, t, xy, stance, limit);
        }
    }
    let shortest = timeline
        .phases
        .iter()
        .filter(|p| p.support != Support::Double)
        .map(|p| p.duration)
        .fold(f64::INFINITY, f64::min);
    let share = TUNING.roll_blend_share;
    let half_width = if shortest.is_finite() {
        ((share * shortest / inputs.dt).round() as usize).max(1)
    } else {
        1
    };
    let (mut envelope, mut scratch) = (Vec::new(), Vec::new());
    smooth_lower_envelope(&bound, half_width, &mut envelope, &mut scratch);
    let roll = envelope
        .iter()
        .zip(&stance_sign)
        .map(|(e, s)| s * e)
        .collect();
    RollPlan {
        roll,
        bound,
        half_width,
    }
}

/// Rolls the waist attitude of every sample by `roll` (rad) about its own x axis.
pub fn apply(inputs: &mut LoopInputs, roll: &[f64]) {
    for (rot, &phi) in inputs.waist_rot.iter_mut().zip(roll) {
        *rot *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi);
    }
}

/// How far the stance-side waist height bound (Eq. 21) exceeds the swing leg's at
/// roll `phi`: positive where the swing leg, not the stance leg, would bind the waist
/// of a straight-leg plan. `None` where the stance ankle is horizontally out of reach.
fn swing_shortfall(
    model: &Model,
    inputs: &LoopInputs,
    t: usize,
    xy: [f64; 2],
    stance: Side,
    phi: f64,
) -> Option<f64> {
    let rot = inputs.waist_rot[t] * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi);
    let feet = &inputs.feet[t];
    let swing = stance.other();
    let z = max_waist_z(model, stance, xy, &rot, &feet[stance.index()])?;
    let waist = Isometry3::from_parts(Translation3::new(xy[0], xy[1], z), rot);
    let hip = hip_position(model.leg(swing), &waist);
    let reach = model.leg(swing).length();
    let d = (hip - feet[swing.index()].translation.vector).norm();
    Some(d - reach)
}

/// The largest roll in [0, `upto`] (rad, towards the stance leg) at which the swing
/// leg reaches its foot from the straight-stance waist, to a slack of
/// `TUNING.roll_reach_slack` L (the waist-xy estimate is the sway COG).
fn sample_bound(
    model: &Model,
    inputs: &LoopInputs,
    t: usize,
    xy: [f64; 2],
    stance: Side,
    upto: f64,
) -> f64 {
    let sign = -stance.sign();
    let slack = TUNING.roll_reach_slack * model.leg(stance.other()).length();
    let ok = |phi: f64| {
        swing_shortfall(model, inputs, t, xy, stance, sign * phi).is_none_or(|s| s <= slack)
    };
    if ok(upto) {
        return upto;
    }
    let (mut lo, mut hi) = (0.0, upto);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::pattern::constant_height::{Prepared, prepare};
    use crate::gait::robot::hoap1;
    use crate::gait::spec::WaistRoll;
    use crate::request::{PlanOptions, PlanRequest};

    fn rolled(limit_deg: f64) -> (Model, Prepared) {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.options = Some(PlanOptions {
            waist_roll: Some(WaistRoll::UnloadHip),
            waist_roll_limit_deg: Some(limit_deg),
            ..PlanOptions::default()
        });
        let spec = r.resolve(&m).unwrap();
        let p = prepare(&m, &spec).unwrap();
        (m, p)
    }

    fn roll_of(inputs: &LoopInputs) -> Vec<f64> {
        inputs
            .waist_rot
            .iter()
            .map(|q| q.euler_angles().0)
            .collect()
    }

    /// Angle, rate and acceleration are continuous: the roll is 0 in double support,
    /// towards the stance leg in single support and below its reach bound, every single
    /// support rolls, and the sampled third differences stay within what the smoothing
    /// allows.
    #[test]
    fn roll_is_continuous_and_zero_outside_single_support() {
        let (m, p) = rolled(12.0);
        let up = upright(&p.inputs);
        let plan = roll_trajectory(&m, &p.timeline, &up, &p.sway, 12f64.to_radians());
        let roll = roll_of(&p.inputs);
        for (a, b) in roll.iter().zip(&plan.roll) {
            assert!((a - b).abs() < 1e-12);
        }
        let inputs = &p.inputs;
        for (t, s) in inputs.support.iter().enumerate() {
            if *s == Support::Double {
                assert_eq!(roll[t], 0.0, "roll at t = {}", inputs.t[t]);
            } else {
                // towards the stance leg: left stance rolls the left side down
                let stance_sign = if *s == Support::Left { 1.0 } else { -1.0 };
                assert!(roll[t] * stance_sign <= 0.0, "roll {} at {}", roll[t], t);
            }
        }
        let max = roll.iter().fold(0.0_f64, |a, r| a.max(r.abs()));
        assert!(
            max > 5f64.to_radians(),
            "largest roll {} deg",
            max.to_degrees()
        );
        assert!(max <= 12f64.to_radians() + 1e-12);
        // Every single support rolls, and the roll stays below its bound.
        for phase in p
            .timeline
            .phases
            .iter()
            .filter(|ph| ph.support != Support::Double)
        {
            let inside = phase_samples(inputs, phase.t0, phase.duration);
            let peak = inside.iter().fold(0.0_f64, |a, &t| a.max(roll[t].abs()));
            assert!(
                peak > 1f64.to_radians(),
                "phase at {} s: {peak} rad",
                phase.t0
            );
        }
        for (t, (r, b)) in roll.iter().zip(&plan.bound).enumerate() {
            assert!(
                r.abs() <= b + 1e-12,
                "t = {}: roll {r} above its bound {b}",
                inputs.t[t]
            );
        }
        // The third differences of three running means of width w = 2h + 1 over a
        // series in [0, M]: each mean's difference is (f[t+h+1] - f[t-h]) / w, so
        // |Delta^3| <= 4 M / w^3 (a jerk of 4 M / (w dt)^3). A step in the rate or the
        // acceleration would show as a third difference of the step times dt or dt^2.
        let top = plan.bound.iter().fold(0.0_f64, |a, b| a.max(*b));
        let w = (2 * plan.half_width + 1) as f64;
        let bound = 4.0 * top / w.powi(3);
        for t in 3..roll.len() {
            let d3 = roll[t] - 3.0 * roll[t - 1] + 3.0 * roll[t - 2] - roll[t - 3];
            assert!(
                d3.abs() <= bound * (1.0 + 1e-9),
                "third difference {d3:e} at {} s, bound {bound:e}",
                inputs.t[t]
            );
        }
        // and that bound is not loose by orders of magnitude
        assert!(plan.half_width >= 2, "half-width {}", plan.half_width);
        let peak_d3 = (3..roll.len())
            .map(|t| (roll[t] - 3.0 * roll[t - 1] + 3.0 * roll[t - 2] - roll[t - 3]).abs())
            .fold(0.0, f64::max);
        assert!(peak_d3 > 0.05 * bound, "peak {peak_d3:e} against {bound:e}");
    }

    /// The samples strictly inside a phase.
    fn phase_samples(inputs: &LoopInputs, t0: f64, duration: f64) -> Vec<usize> {
        inputs
            .t
            .iter()
            .enumerate()
            .filter_map(|(i, &t)| {
                let u = (t - t0) / duration;
                (u > 0.0 && u < 1.0).then_some(i)
            })
            .collect()
    }

    fn upright(inputs: &LoopInputs) -> LoopInputs {
        let mut up = inputs.clone();
        for q in up.waist_rot.iter_mut() {
            let (r, _, _) = q.euler_angles();
            *q *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -r);
        }
        up
    }

    /// The swing leg keeps its reach: with the stance leg straight (the highest waist),
    /// the rolled swing hip is within its leg length of its ankle (to the slack), and
    /// a limit beyond what the reach allows is cut by it.
    #[test]
    fn swing_leg_reaches_its_path_from_the_straight_stance_waist() {
        let (m, p) = rolled(30.0);
        let (timeline, inputs) = (&p.timeline, &p.inputs);
        let roll = roll_of(inputs);
        let max = roll.iter().fold(0.0_f64, |a, r| a.max(r.abs()));
        assert!(
            max < 29f64.to_radians(),
            "largest roll {} deg",
            max.to_degrees()
        );
        let up = upright(inputs);
        let mut hint = 0;
        let slack = TUNING.roll_reach_slack * m.leg(Side::Left).length();
        for phase in timeline
            .phases
            .iter()
            .filter(|p| p.support != Support::Double)
        {
            let stance = if phase.support == Support::Left {
                Side::Left
            } else {
                Side::Right
            };
            for t in phase_samples(inputs, phase.t0, phase.duration) {
                if roll[t] == 0.0 {
                    continue;
                }
                let xy = p.sway.eval(inputs.t[t], &mut hint).pos;
                let s = swing_shortfall(&m, &up, t, xy, stance, roll[t]).unwrap();
                assert!(s <= slack + 1e-12, "t = {}: shortfall {s:e} m", inputs.t[t]);
            }
        }
    }
}
