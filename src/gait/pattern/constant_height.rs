//! Constant-height planning (Section II, DESIGN 1.1-1.3): footsteps, sway trajectory,
//! the convergent calculation at constant COG height, the output trajectory, limits,
//! metrics and dynamics.
//!
//! The stages are public because straight-leg planning ([`super::straight_leg`]) starts
//! from them: [`prepare`] (timeline, per-sample inputs, bodies, sway trajectory),
//! [`sway_state`] (X_g^0 at constant height), [`convergence::run`], [`with_ramps`],
//! [`build_trajectory`], then the limits check and the metrics
//! ([`plan_constant_height`] shows the order). [`plan`] is `method: constant_height`.
// Index loops over fixed small arrays (axes, joints) read like the equations.
#![allow(clippy::needless_range_loop)]

use super::convergence::{self, LoopConfig, LoopInputs, LoopOutcome, LoopState, NoHooks};
use super::footsteps::Timeline;
use super::sway::{self, SwayTrajectory};
use super::waist_roll;
use crate::gait::evaluation::dynamics::add_dynamics;
use crate::gait::evaluation::limits::check_joint_limits;
use crate::gait::evaluation::metrics::kinematic_metrics;
use crate::gait::output::{
    FeetPoses, Metrics, PerLeg, PlanError, PlanOutput, ProgressFn, Sample, Stage, Trajectory,
};
use crate::gait::robot::kinematics::{BodySet, JointTrig};
use crate::gait::robot::model::{Model, Side};
use crate::gait::spec::{PlanSpec, SwingPath, WaistRoll};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use std::time::Instant;

/// Period of the decimated waist height trace in the iteration history, s.
pub const WAIST_TRACE_DT: f64 = 0.05;

/// Everything that is fixed before the convergent calculation.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub timeline: Timeline,
    pub inputs: LoopInputs,
    pub bodies: BodySet,
    pub sway: SwayTrajectory,
}

/// Timeline (its swings on `swing_path`), per-sample inputs, bodies and the
/// sway trajectory at `spec.options.com_height`.
pub fn prepare(
    model: &Model,
    spec: &PlanSpec,
    swing_path: SwingPath,
) -> Result<Prepared, PlanError> {
    let timeline = Timeline::build(model, spec, swing_path)?;
    let mut inputs = LoopInputs::new(model, &timeline, spec.options.dt);
    let bodies = BodySet::new(model)?;
    let sway = sway::solve(&timeline.zmp, spec.options.com_height);
    let pitch = spec.options.waist_pitch_deg.to_radians();
    if pitch != 0.0 {
        // A constant lean about the waist's own y axis after its yaw (intrinsic Z-Y-X,
        // DESIGN 1), before any roll: part of the fixed inputs, like the roll below.
        for rot in inputs.waist_rot.iter_mut() {
            *rot *= UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch);
        }
    }
    if spec.options.waist_roll == WaistRoll::UnloadHip {
        // DESIGN 1.4a: the roll is part of the fixed inputs, so the baseline of a
        // straight-leg plan (planned from these same inputs) rolls as the plan does.
        let limit = spec
            .options
            .waist_roll_limit_deg
            .unwrap_or(crate::gait::spec::WAIST_ROLL_LIMIT_DEG)
            .to_radians();
        let roll = waist_roll::roll_trajectory(model, &timeline, &inputs, &sway, limit);
        waist_roll::apply(&mut inputs, &roll.roll);
    }
    Ok(Prepared {
        timeline,
        inputs,
        bodies,
        sway,
    })
}

/// X_g^0: the sway trajectory at constant COG height `com_height`.
pub fn sway_state(prep: &Prepared, com_height: f64) -> LoopState {
    let mut hint = 0;
    let cog0 = prep
        .inputs
        .t
        .iter()
        .map(|&t| {
            let s = prep.sway.eval(t, &mut hint);
            [s.pos[0], s.pos[1], com_height]
        })
        .collect();
    LoopState::new(cog0)
}

/// The loop configuration of a constant-height plan.
pub fn constant_height_config(spec: &PlanSpec, stage: Stage) -> LoopConfig {
    let o = &spec.options;
    LoopConfig {
        stage,
        max_iterations: o.max_iterations,
        tolerance: o.tolerance,
        smoothing: o.smoothing,
        smoothing_k: o.smoothing_k,
        stretched_knee: false,
        waist_z_tolerance: None,
        trace_dt: WAIST_TRACE_DT,
    }
}

fn pose6(p: &Isometry3<f64>) -> [f64; 6] {
    let (r, pi, y) = p.rotation.euler_angles();
    let v = p.translation.vector;
    [v.x, v.y, v.z, r, pi, y]
}

/// The trajectory of the final loop state: every kinematic field of [`Sample`]; joint
/// rates and accelerations by central differences of q (one-sided first differences
/// and the neighbour's second difference at the two ends). Torques and power are zero
/// and the knee indexes `null` until the dynamics fill them.
pub fn build_trajectory(model: &Model, inputs: &LoopInputs, state: &LoopState) -> Trajectory {
    let n = state.len();
    let nq = model.nq();
    let dt = inputs.dt;
    let mut qs: Vec<f64> = Vec::with_capacity(n * nq);
    for t in 0..n {
        let start = qs.len();
        qs.extend_from_slice(&model.home);
        for side in Side::BOTH {
            let leg = model.leg(side);
            for k in 0..6 {
                qs[start + leg.q_indices[k]] = state.q_leg[t][side.index()][k];
            }
        }
    }
    let q = |t: usize| &qs[t * nq..(t + 1) * nq];
    let mut samples = Vec::with_capacity(n);
    for t in 0..n {
        let (lo, hi) = (t.saturating_sub(1), (t + 1).min(n - 1));
        let span = (hi - lo) as f64 * dt;
        let c = t.clamp(1, n - 2);
        let qd: Vec<f64> = (0..nq).map(|j| (q(hi)[j] - q(lo)[j]) / span).collect();
        let qdd: Vec<f64> = (0..nq)
            .map(|j| (q(c + 1)[j] - 2.0 * q(c)[j] + q(c - 1)[j]) / (dt * dt))
            .collect();
        let feet = &inputs.feet[t];
        samples.push(Sample {
            i: t,
            t: inputs.t[t],
            q: q(t).to_vec(),
            qd,
            qdd,
            waist: pose6(&state.waist[t]),
            cog: state.cog[t],
            zmp: state.zmp[t],
            zmp_ref: inputs.zmp_ref[t],
            support: inputs.support[t],
            feet: FeetPoses {
                left: pose6(&feet[0]),
                right: pose6(&feet[1]),
            },
            ksi: PerLeg::default(),
            kti: PerLeg::default(),
            tau: vec![0.0; nq],
            power: 0.0,
        });
    }
    Trajectory {
        robot: model.name.clone(),
        joints: model.joint_names(),
        dt,
        samples,
    }
}

/// Waist-to-ankle transforms of both legs in the home posture.
fn home_feet_in_waist(model: &Model, bs: &BodySet) -> [Isometry3<f64>; 2] {
    let mut out = [Isometry3::identity(); 2];
    let mut poses = [Isometry3::identity(); 6];
    for side in Side::BOTH {
        let leg = model.leg(side);
        let q: [f64; 6] = std::array::from_fn(|k| model.home[leg.q_indices[k]]);
        bs.leg_poses(side, &Isometry3::identity(), &q, &mut poses);
        out[side.index()] = poses[5] * bs.foot_in_carrier[side.index()];
    }
    out
}

/// The waist pose at which the home posture stands on `feet`, or an error saying how
/// far off the right ankle would be.
fn home_waist_on(
    model: &Model,
    bs: &BodySet,
    feet: &[Isometry3<f64>; 2],
    which: &str,
) -> Result<Isometry3<f64>, PlanError> {
    let rel = home_feet_in_waist(model, bs);
    let waist = feet[0] * rel[0].inverse();
    let right = waist * rel[1];
    let off = (right.translation.vector - feet[1].translation.vector).norm();
    let turn = right.rotation.angle_to(&feet[1].rotation);
    if off > 1e-6 || turn > 1e-6 {
        return Err(PlanError::Invalid(format!(
            "options.ramp_s: the home posture does not stand on the {which} footprints (the right ankle would be {off:.4} m and {turn:.4} rad away); use ramp_s = 0 or footprints at the hip spacing"
        )));
    }
    Ok(waist)
}

/// Adds `options.ramp_s` of ramp from the home posture before the plan and back to it
/// after (DESIGN 1.1), feet fixed. The waist moves along the straight line between
/// the home-posture waist and the plan's first (last) waist with the profile
/// smoothstep5(u)^2: near the straight home knee the bend grows with the square root
/// of the waist drop, so squaring the profile makes the knee itself start and stop
/// with zero velocity and acceleration. Legs by IK; the multi-body ZMP is recomputed
/// over the whole extended trajectory. Returns inputs and state with the ramps.
pub fn with_ramps(
    model: &Model,
    prep: &Prepared,
    state: &LoopState,
    ramp_s: f64,
) -> Result<(LoopInputs, LoopState), PlanError> {
    let inputs = &prep.inputs;
    let dt = inputs.dt;
    let r = (ramp_s / dt).round() as usize;
    let n = state.len();
    let bs = &prep.bodies;
    let start_home = home_waist_on(model, bs, &inputs.feet[0], "initial")?;
    let end_home = home_waist_on(model, bs, &inputs.feet[n - 1], "final")?;
    let total = n + 2 * r;
    let mut ext_in = LoopInputs {
        dt,
        t: (0..total).map(|i| i as f64 * dt).collect(),
        feet: Vec::with_capacity(total),
        support: Vec::with_capacity(total),
        zmp_ref: Vec::with_capacity(total),
        waist_rot: Vec::with_capacity(total),
    };
    let mut ext = LoopState::new(vec![[0.0; 3]; total]);
    let home_leg: [[f64; 6]; 2] =
        std::array::from_fn(|s| std::array::from_fn(|k| model.home[model.legs[s].q_indices[k]]));
    // One ramp sample: extended index i, the plan sample `from` whose feet it keeps,
    // u = 0 at home and 1 at the plan's posture.
    let ramp = |i: usize,
                from: usize,
                home: &Isometry3<f64>,
                u: f64,
                ext_in: &mut LoopInputs,
                ext: &mut LoopState| {
        let s = super::footsteps::smoothstep5(u).powi(2);
        let plan_waist = state.waist[from];
        let waist = Isometry3::from_parts(
            nalgebra::Translation3::from(
                home.translation
                    .vector
                    .lerp(&plan_waist.translation.vector, s),
            ),
            home.rotation.slerp(&plan_waist.rotation, s),
        );
        let feet = inputs.feet[from];
        let mut q = home_leg;
        if u > 0.0 {
            for side in Side::BOTH {
                q[side.index()] = crate::gait::robot::kinematics::leg_ik(
                    model,
                    side,
                    &waist,
                    &feet[side.index()],
                )
                .q;
            }
        }
        ext_in.feet.push(feet);
        ext_in.support.push(inputs.support[from]);
        ext_in.zmp_ref.push(inputs.zmp_ref[from]);
        ext_in.waist_rot.push(waist.rotation);
        ext.waist[i] = waist;
        ext.q_leg[i] = q;
        ext.trig_leg[i] = q.map(|q| JointTrig::of(&q));
        ext.knee_straight[i] = [u == 0.0; 2];
    };
    for j in 0..r {
        ramp(
            j,
            0,
            &start_home,
            j as f64 / r as f64,
            &mut ext_in,
            &mut ext,
        );
    }
    for t in 0..n {
        let i = r + t;
        ext_in.feet.push(inputs.feet[t]);
        ext_in.support.push(inputs.support[t]);
        ext_in.zmp_ref.push(inputs.zmp_ref[t]);
        ext_in.waist_rot.push(inputs.waist_rot[t]);
        ext.waist[i] = state.waist[t];
        ext.q_leg[i] = state.q_leg[t];
        ext.trig_leg[i] = state.trig_leg[t];
        ext.knee_straight[i] = state.knee_straight[t];
        ext.hip_ankle[i] = state.hip_ankle[t];
        ext.cog_target[i] = state.cog_target[t];
    }
    for j in 0..r {
        // From the plan's last posture back to home, ending exactly at home.
        ramp(
            r + n + j,
            n - 1,
            &end_home,
            1.0 - (j + 1) as f64 / r as f64,
            &mut ext_in,
            &mut ext,
        );
    }
    convergence::refresh_bodies(bs, &mut ext);
    for i in (0..r).chain(r + n..total) {
        ext.cog_target[i] = ext.cog[i];
    }
    super::zmp::multibody_zmp(bs, &ext.poses, dt, &mut ext.zmp);
    for i in 0..total {
        ext.e_zmp[i] = [
            ext_in.zmp_ref[i][0] - ext.zmp[i][0],
            ext_in.zmp_ref[i][1] - ext.zmp[i][1],
        ];
    }
    Ok((ext_in, ext))
}

/// A finished constant-height calculation.
#[derive(Clone, Debug)]
pub struct ConstantHeightPlan {
    pub prepared: Prepared,
    pub state: LoopState,
    pub outcome: LoopOutcome,
    pub trajectory: Trajectory,
    pub metrics: Metrics,
}

/// The output trajectory of a converged loop state: with `ramp_s` > 0 the ramps from
/// and back to the home posture are added (DESIGN 1.1). Returns the trajectory and
/// the time offset of the timeline's start in it, s.
pub fn finish_trajectory(
    model: &Model,
    prepared: &Prepared,
    state: &LoopState,
    ramp_s: f64,
) -> Result<(Trajectory, f64), PlanError> {
    if ramp_s > 0.0 {
        let (inputs, ext) = with_ramps(model, prepared, state, ramp_s)?;
        let offset = (ramp_s / inputs.dt).round() * inputs.dt;
        Ok((build_trajectory(model, &inputs, &ext), offset))
    } else {
        Ok((build_trajectory(model, &prepared.inputs, state), 0.0))
    }
}

/// Plans at constant COG height (Section II): sway trajectory, convergent
/// calculation, limits check, metrics. `started` is when planning began (for
/// `compute_s`).
pub fn plan_constant_height(
    model: &Model,
    spec: &PlanSpec,
    swing_path: SwingPath,
    stage: Stage,
    progress: &mut ProgressFn,
    started: Instant,
) -> Result<ConstantHeightPlan, PlanError> {
    let prepared = prepare(model, spec, swing_path)?;
    let mut state = sway_state(&prepared, spec.options.com_height);
    let cfg = constant_height_config(spec, stage);
    let outcome = convergence::run(
        model,
        &prepared.bodies,
        &prepared.inputs,
        &mut state,
        &cfg,
        &mut NoHooks,
        progress,
    )?;
    let (trajectory, offset) = finish_trajectory(model, &prepared, &state, spec.options.ramp_s)?;
    check_joint_limits(model, &trajectory)?;
    let metrics = kinematic_metrics(
        model,
        spec,
        &prepared.timeline,
        offset,
        &trajectory,
        &outcome,
        started.elapsed().as_secs_f64(),
    );
    Ok(ConstantHeightPlan {
        prepared,
        state,
        outcome,
        trajectory,
        metrics,
    })
}

/// Plans `spec` at constant COG height (`method: constant_height`), with its dynamics,
/// its swings on `swing_path`. Calls `progress` at least once per outer
/// iteration; when it returns `false` the plan stops with [`PlanError::Cancelled`].
pub fn plan(
    model: &Model,
    spec: &PlanSpec,
    swing_path: SwingPath,
    progress: &mut ProgressFn,
) -> Result<PlanOutput, PlanError> {
    let started = Instant::now();
    let mut p = plan_constant_height(model, spec, swing_path, Stage::Baseline, progress, started)?;
    add_dynamics(model, &mut p.trajectory, &mut p.metrics)?;
    p.metrics.compute_s = started.elapsed().as_secs_f64();
    Ok(PlanOutput {
        metrics: p.metrics,
        trajectory: p.trajectory,
        iterations: p.outcome.history,
        baseline: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::output::StopReason;
    use crate::gait::pattern::footsteps::SupportPolygon;
    use crate::gait::planner::plan;
    use crate::gait::robot::hoap1;
    use crate::gait::spec::Method;
    use crate::request::{GaitRequest, PlanOptions, PlanRequest};

    fn resolve(turn: f64, k: Option<f64>) -> (Model, PlanSpec) {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.method = Some(Method::ConstantHeight);
        r.regular_gait_mut().unwrap().turn_per_step = Some(turn);
        r.options = Some(PlanOptions {
            smoothing_k: k,
            ..Default::default()
        });
        let s = r.resolve(&m).unwrap();
        (m, s)
    }

    #[test]
    fn default_constant_height_plan_meets_the_figures() {
        let (m, s) = resolve(0.0, None);
        let out = plan(&m, &s, &mut |_| true).unwrap();
        let mt = &out.metrics;
        assert_eq!(mt.samples, 4401);
        assert!(mt.converged, "{mt:?}");
        assert_eq!(mt.stop_reason, StopReason::Converged);
        let first = out.iterations[0].zmp_error_rms_m;
        assert!(mt.zmp_error_rms_m < 2e-3, "{mt:?}");
        assert!(
            mt.zmp_error_rms_m <= first / 5.0,
            "{} vs {first}",
            mt.zmp_error_rms_m
        );
        assert!(mt.zmp_margin_min_m > 0.0, "{mt:?}");
        // The error falls over the iterations (each of the first few at least).
        let h = &out.iterations;
        for w in h.windows(2).take(3) {
            assert!(
                w[1].zmp_error_rms_m < w[0].zmp_error_rms_m,
                "{:?}",
                h.iter().map(|r| r.zmp_error_rms_m).collect::<Vec<_>>()
            );
        }
        // The ZMP inside the support polygon at every sample (checked independently of
        // the metric).
        let tl = Timeline::build(&m, &s, crate::gait::spec::SwingPath::Standard).unwrap();
        let mut hint = 0;
        for smp in &out.trajectory.samples {
            let (sup, fp) = tl.stance_footprints(smp.t, hint);
            hint = tl.phase_at(smp.t, hint);
            assert!(
                SupportPolygon::new(&m, sup, &fp).signed_distance(smp.zmp) > 0.0,
                "t = {}",
                smp.t
            );
        }
        // COG height constant, as the method says.
        for smp in &out.trajectory.samples {
            assert!((smp.cog[2] - s.options.com_height).abs() < 2e-7);
        }
    }

    #[test]
    fn turning_gait_keeps_the_zmp_on_the_rotated_lines() {
        let (m, s) = resolve(0.15, None);
        let out = plan(&m, &s, &mut |_| true).unwrap();
        assert!(out.metrics.converged);
        assert!(out.metrics.zmp_error_rms_m < 2e-3, "{:?}", out.metrics);
        let tl = Timeline::build(&m, &s, crate::gait::spec::SwingPath::Standard).unwrap();
        let mut worst: f64 = 0.0;
        for ph in tl.phases.iter().filter(|p| p.swing_to.is_some()) {
            let f = tl.footprints[ph.on[if ph.support == crate::gait::Support::Left {
                0
            } else {
                1
            }]];
            let fw = f.forward();
            for smp in out
                .trajectory
                .samples
                .iter()
                .filter(|x| x.t > ph.t0 && x.t < ph.t0 + ph.duration)
            {
                let lateral = -(smp.zmp[0] - f.x) * fw[1] + (smp.zmp[1] - f.y) * fw[0];
                worst = worst.max(lateral.abs());
            }
        }
        // The multi-body ZMP stays within the converged error of the rotated lines.
        assert!(worst < 5e-3, "{worst}");
    }

    #[test]
    fn explicit_footsteps_plan_and_converge() {
        let m = hoap1::model();
        let steps = [
            (0.0, 0.039, 0.0, Side::Left),
            (0.0, -0.039, 0.0, Side::Right),
            (0.04, -0.039, 0.0, Side::Right),
            (0.05, 0.045, 0.1, Side::Left),
            (0.06, -0.035, 0.1, Side::Right),
        ];
        let list: Vec<crate::request::FootstepRequest> = steps
            .iter()
            .enumerate()
            .map(|(i, &(x, y, yaw, side))| crate::request::FootstepRequest {
                x,
                y,
                yaw: Some(yaw),
                side,
                duration: (i >= 2).then_some(1.2),
            })
            .collect();
        // Entries 1 and 2 are both right: sides must alternate.
        let mut req = PlanRequest {
            method: Some(Method::ConstantHeight),
            gait: GaitRequest::Footsteps(list.clone()),
            ..Default::default()
        };
        let err = req.resolve(&m).unwrap_err();
        assert_eq!(err.0[0].field, "footsteps[2].side");
        let mut fixed = list;
        fixed.remove(2);
        req.gait = GaitRequest::Footsteps(fixed);
        let s = req.resolve(&m).unwrap();
        let out = plan(&m, &s, &mut |_| true).unwrap();
        assert!(out.metrics.converged, "{:?}", out.metrics);
        assert!(out.metrics.zmp_error_rms_m < 2e-3);
        assert!(out.metrics.zmp_margin_min_m > 0.0);
        // 1 s settle + 2 x (0.3 s DS + 1.2 s SS) + 1 s settle.
        assert!(
            (out.metrics.duration_s - 5.0).abs() < 1e-9,
            "{}",
            out.metrics.duration_s
        );
        let last = out.trajectory.samples.last().unwrap();
        assert!(
            (last.feet.left[0] - 0.05).abs() < 1e-12 && (last.feet.right[5] - 0.1).abs() < 1e-12
        );
    }

    #[test]
    fn paper_smoothing_leaves_the_bias_it_reports() {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.method = Some(Method::ConstantHeight);
        r.regular_gait_mut().unwrap().steps = Some(4);
        r.options = Some(PlanOptions {
            smoothing: Some(crate::gait::spec::Smoothing::Paper),
            smoothing_k: Some(0.3),
            max_iterations: Some(40),
            ..Default::default()
        });
        let s = r.resolve(&m).unwrap();
        let p = plan_constant_height(
            &m,
            &s,
            SwingPath::Standard,
            Stage::Baseline,
            &mut |_| true,
            Instant::now(),
        )
        .unwrap();
        let bound = p.outcome.smoothing_bias_bound_m.unwrap();
        let rms = p.metrics.zmp_error_rms_m;
        // The paper's smoothing leaves an error of the order of its bound, well above
        // what the default (correction-only) smoothing reaches.
        assert!(bound > 1e-5, "{bound}");
        assert!(
            rms > 0.3 * bound && rms < 3.0 * bound,
            "rms {rms} bound {bound}"
        );
        r.options.as_mut().unwrap().smoothing = None;
        let s2 = r.resolve(&m).unwrap();
        let q = plan(&m, &s2, &mut |_| true).unwrap();
        assert!(
            q.metrics.zmp_error_rms_m < rms / 5.0,
            "{} vs {rms}",
            q.metrics.zmp_error_rms_m
        );
    }

    #[test]
    fn a_cog_too_high_for_the_legs_is_an_unreachable_error() {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.method = Some(Method::ConstantHeight);
        r.options = Some(PlanOptions {
            com_height: Some(0.30),
            ..Default::default()
        });
        let s = r.resolve(&m).unwrap();
        match plan(&m, &s, &mut |_| true) {
            Err(PlanError::Unreachable {
                time_s,
                distance_m,
                reach_m,
                ..
            }) => {
                assert_eq!(time_s, 0.0);
                assert!(distance_m > reach_m);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn ramps_start_and_end_in_the_home_posture() {
        let m = hoap1::model();
        let mut r = PlanRequest::default_request();
        r.method = Some(Method::ConstantHeight);
        r.regular_gait_mut().unwrap().steps = Some(2);
        r.options = Some(PlanOptions {
            ramp_s: Some(0.5),
            ..Default::default()
        });
        let s = r.resolve(&m).unwrap();
        let out = plan(&m, &s, &mut |_| true).unwrap();
        let smp = &out.trajectory.samples;
        assert_eq!(smp[0].q, m.home);
        assert_eq!(smp.last().unwrap().q, m.home);
        // 0.5 + (1 + 2 x 2 + 1) + 0.5 s.
        assert!((out.metrics.duration_s - 7.0).abs() < 1e-9);
        assert!(out.metrics.zmp_margin_min_m > 0.0, "{:?}", out.metrics);
        // Smooth: no joint moves more than 0.03 rad a sample (6 rad/s), and the ramp
        // starts at rest.
        for w in smp.windows(2) {
            for j in 0..m.nq() {
                assert!(
                    (w[1].q[j] - w[0].q[j]).abs() < 0.03,
                    "t = {} joint {j}",
                    w[0].t
                );
            }
        }
        assert!(smp[1].qd.iter().all(|v| v.abs() < 0.05), "{:?}", smp[1].qd);
        // Feet never move during the ramps.
        assert_eq!(smp[0].feet, smp[100].feet);
        // A ramp needs the home posture to stand on the footprints.
        let bs = BodySet::new(&m).unwrap();
        let wide = [
            crate::gait::robot::kinematics::ankle_pose(&m, [0.0, 0.05], 0.0, 0.0),
            crate::gait::robot::kinematics::ankle_pose(&m, [0.0, -0.05], 0.0, 0.0),
        ];
        let r = home_waist_on(&m, &bs, &wide, "initial");
        assert!(
            matches!(&r, Err(PlanError::Invalid(e)) if e.starts_with("options.ramp_s")),
            "{r:?}"
        );
        let hip = [
            crate::gait::robot::kinematics::ankle_pose(&m, [0.0, 0.039], 0.0, 0.0),
            crate::gait::robot::kinematics::ankle_pose(&m, [0.0, -0.039], 0.0, 0.0),
        ];
        assert!(home_waist_on(&m, &bs, &hip, "initial").is_ok());
    }

    #[test]
    fn cancel_stops_the_plan() {
        let (m, s) = resolve(0.0, None);
        let mut calls = 0;
        let r = plan(&m, &s, &mut |_| {
            calls += 1;
            calls < 2
        });
        assert_eq!(r.unwrap_err(), PlanError::Cancelled);
    }
}
