//! The waist roll that unloads the stance hip (`options.waist_roll: "unload_hip"`,
//! DESIGN 1.4a, beyond the paper: the paper keeps the waist attitude fixed).
//!
//! In single support the stance hip roll joint holds the upper body (its COM above
//! the hip line and half the hip spacing towards the swing side) and the swing leg.
//! Rolling the waist towards the stance leg by phi turns that load's lever arm
//! (r_y, r_z) about the hip roll axis into r_y cos phi - r_z sin phi, so the gravity
//! moment falls. The swing hip rises by about hip spacing x sin phi, so per single
//! support phase the roll is bounded at every sample by the largest roll at which the
//! swing leg still reaches its planned path with the stance leg straight (the highest
//! waist a straight-leg plan can take, Eq. 21), up to the limit; the bound is 0 near
//! lift-off and touch-down, where the swing leg does not reach (see
//! [`roll_trajectory`]). The roll stays under that bound, so the swing height is
//! unchanged, in one of two shapes ([`RollShape`]), whichever rolls more on average:
//! the bound's smooth lower envelope ([`smooth_lower_envelope`]: a running minimum,
//! then three box means of half-width `TUNING.roll_smoothing` of the pendulum time),
//! which follows a flat-topped bound (hoap1), or the plateau profile
//! ([`plateau_profile`], quintic ramps with zero rate and acceleration at both ends)
//! at the largest peak under the bound, which fits a bound that is itself one bump
//! (OP3, TALOS). Either way angle, rate and acceleration are continuous with the roll
//! of 0 at lift-off, touch-down, in double support and the settle phases.
//!
//! Frames: world x forward, y left, z up; the roll is about the waist's own x axis
//! after its yaw (intrinsic Z-Y-X, DESIGN 1), rad, positive = left side up.

use super::convergence::LoopInputs;
use super::footsteps::{Timeline, smoothstep5};
use super::sway::SwayTrajectory;
use super::waist_height::smooth_lower_envelope;
use crate::gait::output::Support;
use crate::gait::robot::kinematics::{hip_position, max_waist_z};
use crate::gait::robot::model::{GRAVITY, Model, Side};
use crate::gait::tuning::TUNING;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Bisection steps of the per-sample roll bound (2^-30 of the limit).
const BISECTION_STEPS: usize = 30;

/// The roll profile on a window, u in [0, 1]: a quintic ramp ([`smoothstep5`], zero
/// rate and acceleration at both ends) up over the first `ramp` share (at most 1/2),
/// 1 between, down over the last. Its third derivative is at most 60 / ramp^3.
pub fn plateau_profile(u: f64, ramp: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    smoothstep5((u / ramp).min(1.0)) * smoothstep5(((1.0 - u) / ramp).min(1.0))
}

/// How a single support phase's roll follows its per-sample bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RollShape {
    /// `peak b((t - t0) / (t1 - t0), ramp)` ([`plateau_profile`]): the bound's
    /// shape where it is itself one bump (OP3).
    Plateau { ramp: f64 },
    /// The smooth lower envelope of the bound ([`smooth_lower_envelope`], box means
    /// of half-width `smoothing` samples): where the bound is flat-topped (hoap1).
    Envelope { smoothing: usize },
}

/// The roll of one single support phase on the window (t0, t1), 0 outside it: of
/// the two shapes, each at most the bound everywhere, the one with the larger mean
/// roll.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RollWindow {
    /// s
    pub t0: f64,
    /// s
    pub t1: f64,
    /// Signed peak of the shape, rad (negative for a left stance leg): the
    /// plateau's amplitude, the envelope's largest roll.
    pub peak: f64,
    pub shape: RollShape,
}

/// The roll trajectory: per sample (rad) and per single support phase.
#[derive(Clone, Debug, PartialEq)]
pub struct RollPlan {
    pub roll: Vec<f64>,
    pub windows: Vec<RollWindow>,
}

/// The roll at every sample of `inputs` (rad; 0 outside single support), for a waist
/// roll limit `limit` (rad). `inputs.waist_rot` must not roll yet (yaw and the
/// constant pitch only).
///
/// Per single support phase the window is the run of samples around the phase's
/// middle where the swing leg reaches its foot from the straight-stance waist with the
/// waist upright (near lift-off and touch-down it does not: the trailing or leading
/// foot is a step away on the ground, and a straight-leg plan's waist there is held
/// down by the swing leg already, so any roll would bend the stance knee further).
pub fn roll_trajectory(
    model: &Model,
    timeline: &Timeline,
    inputs: &LoopInputs,
    sway: &SwayTrajectory,
    limit: f64,
) -> RollPlan {
    let mut plan = RollPlan {
        roll: vec![0.0; inputs.len()],
        windows: Vec::new(),
    };
    let mut hint = 0;
    for phase in &timeline.phases {
        let stance = match phase.support {
            Support::Left => Side::Left,
            Support::Right => Side::Right,
            Support::Double => continue,
        };
        let samples: Vec<(usize, [f64; 2])> = phase_samples(inputs, phase.t0, phase.duration)
            .into_iter()
            .map(|t| (t, sway.eval(inputs.t[t], &mut hint).pos))
            .collect();
        let Some((t0, t1)) = reach_window(model, inputs, stance, &samples) else {
            continue;
        };
        let inside: Vec<(usize, f64)> = samples
            .iter()
            .filter(|(t, _)| inputs.t[*t] > t0 && inputs.t[*t] < t1)
            .map(|&(t, xy)| (t, sample_bound(model, inputs, t, xy, stance, limit)))
            .collect();
        let plateau = plateau_roll(inputs, (t0, t1), &inside);
        let first = samples.first().map_or(0, |s| s.0);
        let envelope = envelope_roll(model, inputs, (first, samples.len()), &inside);
        let sum = |r: &[(usize, f64)]| r.iter().map(|x| x.1).sum::<f64>();
        let (roll, shape, peak) = if sum(&plateau.0) >= sum(&envelope.0) {
            plateau
        } else {
            envelope
        };
        // Towards the stance leg: left stance rolls the left side down (phi < 0).
        let sign = -stance.sign();
        for &(t, phi) in &roll {
            plan.roll[t] = sign * phi;
        }
        plan.windows.push(RollWindow {
            t0,
            t1,
            peak: sign * peak,
            shape,
        });
    }
    plan
}

/// Rolls the waist attitude of every sample by `roll` (rad) about its own x axis.
pub fn apply(inputs: &mut LoopInputs, roll: &[f64]) {
    for (rot, &phi) in inputs.waist_rot.iter_mut().zip(roll) {
        *rot *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi);
    }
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

/// The run of samples around the phase's middle sample where the upright swing leg
/// reaches its foot from the straight-stance waist; the window's ends are the times
/// of the last sample before it and the first after it, s. `None` where the middle
/// sample does not reach.
fn reach_window(
    model: &Model,
    inputs: &LoopInputs,
    stance: Side,
    samples: &[(usize, [f64; 2])],
) -> Option<(f64, f64)> {
    let reaches = |k: usize| {
        let (t, xy) = samples[k];
        swing_shortfall(model, inputs, t, xy, stance, 0.0).is_some_and(|s| s < 0.0)
    };
    let mid = samples.len() / 2;
    if samples.is_empty() || !reaches(mid) {
        return None;
    }
    let (mut a, mut b) = (mid, mid);
    while a > 0 && reaches(a - 1) {
        a -= 1;
    }
    while b + 1 < samples.len() && reaches(b + 1) {
        b += 1;
    }
    let time = |k: usize| inputs.t[samples[k].0];
    let t0 = if a > 0 {
        time(a - 1)
    } else {
        time(a) - inputs.dt
    };
    let t1 = if b + 1 < samples.len() {
        time(b + 1)
    } else {
        time(b) + inputs.dt
    };
    Some((t0, t1))
}

/// A shape's roll: (sample, roll) pairs, rad; the shape; its peak, rad (the plateau's
/// amplitude, the envelope's largest roll).
type ShapedRoll = (Vec<(usize, f64)>, RollShape, f64);

/// The plateau shape on the window `(t0, t1)` through the samples `inside` it (each
/// with its bound, rad): the largest peak at which [`plateau_profile`] stays within
/// every sample's bound.
fn plateau_roll(inputs: &LoopInputs, (t0, t1): (f64, f64), inside: &[(usize, f64)]) -> ShapedRoll {
    let ramp = TUNING.roll_ramp_share;
    let profile: Vec<(usize, f64, f64)> = inside
        .iter()
        .map(|&(t, bound)| {
            (
                t,
                plateau_profile((inputs.t[t] - t0) / (t1 - t0), ramp),
                bound,
            )
        })
        .collect();
    let peak = profile
        .iter()
        .filter(|p| p.1 > 0.0)
        .map(|&(_, b, bound)| bound / b)
        .fold(f64::INFINITY, f64::min);
    let peak = if peak.is_finite() { peak } else { 0.0 };
    let roll = profile.iter().map(|&(t, b, _)| (t, peak * b)).collect();
    (roll, RollShape::Plateau { ramp }, peak)
}

/// The envelope shape: the smooth lower envelope of the bound over the phase's `len`
/// samples from sample `first` (0 outside the window, padded with zeros so that the
/// envelope is 0 at the phase's ends whatever its width), with the samples `inside`
/// the window and their bounds, rad.
fn envelope_roll(
    model: &Model,
    inputs: &LoopInputs,
    (first, len): (usize, usize),
    inside: &[(usize, f64)],
) -> ShapedRoll {
    let h = roll_smoothing_samples(model, inputs.dt);
    let pad = 6 * h + 1;
    let mut bound = vec![0.0; len + 2 * pad];
    for &(t, b) in inside {
        bound[pad + t - first] = b;
    }
    let (mut envelope, mut scratch) = (Vec::new(), Vec::new());
    smooth_lower_envelope(&bound, h, &mut envelope, &mut scratch);
    let roll: Vec<(usize, f64)> = (0..len).map(|k| (first + k, envelope[pad + k])).collect();
    let peak = roll.iter().map(|r| r.1).fold(0.0, f64::max);
    (roll, RollShape::Envelope { smoothing: h }, peak)
}

/// The envelope's half-width in samples of `dt` s: `TUNING.roll_smoothing` times
/// the robot's pendulum time sqrt(L / g) (L its leg length, m), at least one sample;
/// a larger robot rolls its heavier upper body more slowly.
fn roll_smoothing_samples(model: &Model, dt: f64) -> usize {
    let pendulum = (model.leg_scale() / GRAVITY).sqrt();
    ((TUNING.roll_smoothing * pendulum / dt).round() as usize).max(1)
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
        let p = prepare(&m, &spec, crate::gait::spec::SwingPath::Standard).unwrap();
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
    /// towards the stance leg in single support, and its sampled third differences stay
    /// within what the window's shape gives: the plateau's peak 60 / (ramp T)^3 dt^3
    /// (see [`plateau_profile`]); for the envelope, three box means of w = 2h + 1
    /// samples, whose third difference is that of the running minimum m over spans of
    /// w divided by w^3, with m in [0, peak], so at most 4 peak / w^3. A step in the
    /// rate or the acceleration would show as a third difference of the step times dt
    /// or dt^2.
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
        let dt = inputs.dt;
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
        let singles = p
            .timeline
            .phases
            .iter()
            .filter(|ph| ph.support != Support::Double);
        assert_eq!(
            plan.windows.len(),
            singles.count(),
            "every single support rolls"
        );
        // hoap1's bound is flat-topped under the limit: the envelope follows it
        assert!(
            plan.windows
                .iter()
                .all(|w| matches!(w.shape, RollShape::Envelope { .. })),
            "{:?}",
            plan.windows
        );
        for t in 3..roll.len() {
            let d3 = roll[t] - 3.0 * roll[t - 1] + 3.0 * roll[t - 2] - roll[t - 3];
            let (t_lo, t_hi) = (inputs.t[t - 3], inputs.t[t]);
            let bound = plan
                .windows
                .iter()
                .filter(|w| w.t1 > t_lo && w.t0 < t_hi)
                .map(|w| match w.shape {
                    RollShape::Plateau { ramp } => {
                        w.peak.abs() * 60.0 / (ramp * (w.t1 - w.t0)).powi(3) * dt.powi(3)
                    }
                    RollShape::Envelope { smoothing } => {
                        4.0 * w.peak.abs() / ((2 * smoothing + 1) as f64).powi(3)
                    }
                })
                .fold(0.0, f64::max);
            assert!(
                d3.abs() <= bound * 1.01 + 1e-15,
                "third difference {d3:e} at {} s",
                inputs.t[t]
            );
        }
    }

    /// The profile: 0 with zero rate and acceleration at both ends (it grows as the
    /// cube of the distance from them), 1 on the plateau, and at ramp 1/2 one bump.
    #[test]
    fn plateau_profile_is_smooth_at_its_ends() {
        for ramp in [0.5, 0.35, 0.25, 0.15] {
            let h = 1e-3;
            let b = |x: f64| plateau_profile(x, ramp);
            for (end, inner) in [(0.0, h), (1.0, 1.0 - h)] {
                assert_eq!(b(end), 0.0);
                assert!(b(inner) <= 10.0 * (h / ramp).powi(3) * 1.0001, "{ramp}");
            }
            assert_eq!(b(0.5), 1.0);
            if ramp < 0.5 {
                assert_eq!(b(ramp), 1.0);
                assert_eq!(b(1.0 - ramp), 1.0);
            }
        }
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
