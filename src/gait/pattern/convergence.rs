//! The multi-mass refinement: the paper's two convergent loops (Eqs. 7-16,
//! DESIGN 1.3), over all samples at once in flat arrays.
//!
//! Per outer iteration n (the second loop):
//! 1. waist from the COG target X_g^n by Newton steps (COG to 1e-7 m, warm-started),
//!    legs by IK with the feet on their fixed trajectories;
//! 2. multi-body ZMP (Eqs. 7, 8; [`super::zmp`]);
//! 3. e_zmp = X_zmp^ref - X_zmp;
//! 4. the first loop: Eq. 15's fixed point as one tridiagonal system per axis,
//!    `(1+k) e^t - (b + k/2)(e^{t+1} + e^{t-1}) = e_zmp^t / (1+2B) + k s^t`,
//!    B = A^t / dt^2, b = B / (1+2B), e = 0 at both ends, by the Thomas algorithm;
//! 5. X_g^{n+1} = X_g^n + e_g (Eq. 16); converged when sum |e_g| < tolerance for 3
//!    iterations in a row.
//!
//! The loop state is a 3-D COG trajectory (x, y, z per sample); constant height keeps
//! z fixed. Straight-leg planning reuses this loop through [`LoopConfig`] (the
//! stretched-knee waist height of Eq. 21, the waist-z convergence test) and
//! [`LoopHooks`] (a knee acceleration limit after step 1, the x-z target field added
//! to the correction after step 4, index means for the history).
// Index loops over fixed small arrays (axes, joints) read like the equations.
#![allow(clippy::needless_range_loop)]

use super::footsteps::Timeline;
use super::zmp::{BodyPose, multibody_zmp};
use crate::gait::output::{
    IterationRecord, PlanError, Progress, ProgressFn, Stage, StopReason, Support,
};
use crate::gait::robot::kinematics::{
    BodySet, JointTrig, LegFrame, NBODIES, NUMERIC_IK_TOL_M, NUMERIC_IK_TOL_RAD,
    leg_ik_trig_framed, max_waist_z,
};
use crate::gait::robot::model::{GRAVITY, KNEE, Model, Side};
use crate::gait::robot::numeric_ik::{self, leg_ik_numeric};
use crate::gait::spec::Smoothing;
use crate::gait::tuning::TUNING;
use nalgebra::{Isometry3, Matrix2, Matrix3, Translation3, UnitQuaternion, Vector2, Vector3};

/// COG accuracy of the waist solve, m (DESIGN 1.3 step 1): its largest value. A
/// loop over n samples solves to `options.tolerance / n` within
/// [`COG_TOLERANCE_FLOOR`, `COG_TOLERANCE`] ([`cog_tolerance`]).
pub const COG_TOLERANCE: f64 = 1e-7;
/// The smallest COG accuracy the waist solve is asked for, m: a loop tolerance that no
/// plan meets (1e-15 m) then costs a few Newton steps a sample more, not 50 (the
/// clamped solve's fixed x, y Jacobian converges linearly; at 1e-11 it needed more
/// than 50 on hoap1). A solve that stops short of it but within [`COG_TOLERANCE`]
/// stands.
pub const COG_TOLERANCE_FLOOR: f64 = 1e-9;

/// The waist solve's COG accuracy for a loop over `samples` samples with convergence
/// threshold `tolerance` on sum |e_g|, m: the threshold's share per sample, within
/// [`COG_TOLERANCE_FLOOR`, `COG_TOLERANCE`]. The solve's residuals make ZMP errors that
/// the next correction returns, a floor of about a quarter of the accuracy per sample
/// in sum |e_g| (hoap1, 80 steps at 1e-7: 8e-4 m, 2.5e-8 a sample), so at a fixed
/// accuracy a walk of more than about 4 x tolerance / accuracy samples could not
/// converge (at 1e-7 and the default 1e-3, 160 steps of 2 s did not; the index search
/// fell back to the reach ladder after 100 iterations).
pub fn cog_tolerance(tolerance: f64, samples: usize) -> f64 {
    (tolerance / samples.max(1) as f64).clamp(COG_TOLERANCE_FLOOR, COG_TOLERANCE)
}
/// Newton steps per sample after which the waist solve stops where its residual is
/// within DESIGN's `COG_TOLERANCE` (short of the loop's share of the tolerance).
pub const MAX_NEWTON_STEPS: usize = 50;
/// Newton steps per sample before the waist solve gives up: past `MAX_NEWTON_STEPS`
/// it goes on only while the residual is above `COG_TOLERANCE`, where it would fail.
/// (OP3 with its waist pitched forward 7 to 8 deg: near a straight knee the fixed
/// Jacobian's steps, halved where the error grows, reach 4e-6 m after 50 steps and
/// 1e-7 m within 400.)
pub const MAX_NEWTON_STEPS_RESCUE: usize = 400;
/// How far past L1 + L2 a commanded ankle may be before the plan fails, m.
pub const REACH_TOLERANCE: f64 = 1e-9;
/// Consecutive iterations below the tolerance that count as converged.
pub const CONVERGED_RUN: u32 = 3;

/// What stays fixed over the iterations: timing, feet, support, ZMP reference, waist
/// attitude.
#[derive(Clone, Debug)]
pub struct LoopInputs {
    pub dt: f64,
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Ankle (foot link) world poses, left and right.
    pub feet: Vec<[Isometry3<f64>; 2]>,
    pub support: Vec<Support>,
    pub zmp_ref: Vec<[f64; 2]>,
    /// Waist attitude: upright, yaw the mean of the feet's yaws.
    pub waist_rot: Vec<UnitQuaternion<f64>>,
}

impl LoopInputs {
    /// Samples the timeline at t = i dt, i = 0 ..= round(duration / dt).
    pub fn new(model: &Model, timeline: &Timeline, dt: f64) -> Self {
        let n = (timeline.duration / dt).round() as usize + 1;
        let mut s = LoopInputs {
            dt,
            t: Vec::with_capacity(n),
            feet: Vec::with_capacity(n),
            support: Vec::with_capacity(n),
            zmp_ref: Vec::with_capacity(n),
            waist_rot: Vec::with_capacity(n),
        };
        let (mut hp, mut hz) = (0, 0);
        for i in 0..n {
            let t = (i as f64 * dt).min(timeline.duration);
            let (feet, support) = timeline.feet_at(model, t, &mut hp);
            // The mean of the two feet's yaws on the circle (euler_angles wraps to
            // (-pi, pi], so a turn past pi must not flip the waist).
            let (y0, y1) = (
                feet[0].rotation.euler_angles().2,
                feet[1].rotation.euler_angles().2,
            );
            let yaw = y1 + (y0 - y1).sin().atan2((y0 - y1).cos()) / 2.0;
            s.t.push(t);
            s.feet.push(feet);
            s.support.push(support);
            s.zmp_ref.push(timeline.zmp_ref(t, &mut hz));
            s.waist_rot
                .push(UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw));
        }
        s
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// How the loop runs.
#[derive(Clone, Debug)]
pub struct LoopConfig {
    pub stage: Stage,
    pub max_iterations: u32,
    /// Converged when sum |e_g| (both axes, all samples) is below this, m.
    pub tolerance: f64,
    pub smoothing: Smoothing,
    pub smoothing_k: f64,
    /// Straight-leg (Eq. 21): where the COG target needs a waist higher than every
    /// stance leg reaches, the waist takes the highest reachable z and the COG of that
    /// posture becomes the target.
    pub stretched_knee: bool,
    /// Straight-leg: also require max |change of waist z| below this, m.
    pub waist_z_tolerance: Option<f64>,
    /// Period of the decimated waist height trace in the history, s.
    pub trace_dt: f64,
}

/// Everything that changes over the iterations, per sample in flat arrays.
#[derive(Clone, Debug)]
pub struct LoopState {
    /// X_g^n, the COG target (x, y, z), m.
    pub cog_target: Vec<[f64; 3]>,
    /// Solved waist (base) poses.
    pub waist: Vec<Isometry3<f64>>,
    /// Leg joint values in model convention, [left, right][chain order], rad. While
    /// [`run`] iterates, an analytic leg's entries other than the knee's (3) are not
    /// formed (they would cost six atan2 a sample and iteration, and only the knee's
    /// is read there): [`run`] forms them from [`Self::trig_leg`] before it returns.
    pub q_leg: Vec<[[f64; 6]; 2]>,
    /// The cosines and sines of `q_leg`, [left, right]: what the body poses are
    /// computed from (the analytic IK's own, no angles formed).
    pub trig_leg: Vec<[JointTrig; 2]>,
    /// Per sample, [left, right], the IK's view of the foot at the sample's waist
    /// attitude (formed from the inputs when [`run`] starts).
    pub leg_frames: Vec<[LegFrame; 2]>,
    /// Eq. 21 clamp active per leg.
    pub knee_straight: Vec<[bool; 2]>,
    /// Hip-ankle distance per leg, m.
    pub hip_ankle: Vec<[f64; 2]>,
    /// Achieved whole-body COG, m.
    pub cog: Vec<[f64; 3]>,
    /// Body poses, `poses[t * NBODIES + b]`.
    pub poses: Vec<BodyPose>,
    /// Multi-body ZMP, m.
    pub zmp: Vec<[f64; 2]>,
    /// X_zmp^ref - X_zmp, m.
    pub e_zmp: Vec<[f64; 2]>,
    /// e_g of the current iteration (x, y, z), m. Hooks may add to it.
    pub correction: Vec<[f64; 3]>,
    /// The current outer iteration.
    pub iteration: u32,
    /// Total Newton evaluations of the waist solve so far (for profiling).
    pub newton_evaluations: u64,
    /// Per sample, the inverse Jacobian of the COG against the waist position that the
    /// waist solve has learnt (Broyden updates of the solver's fixed one, kept across
    /// iterations); empty until the first pass.
    waist_jinv: Vec<Matrix3<f64>>,
    tri: TridiagonalScratch,
}

impl LoopState {
    /// A state starting from the COG trajectory `cog0`.
    pub fn new(cog0: Vec<[f64; 3]>) -> Self {
        let n = cog0.len();
        LoopState {
            cog_target: cog0,
            waist: vec![Isometry3::identity(); n],
            q_leg: vec![[[0.0; 6]; 2]; n],
            trig_leg: vec![[JointTrig::ZERO; 2]; n],
            leg_frames: Vec::new(),
            knee_straight: vec![[false; 2]; n],
            hip_ankle: vec![[0.0; 2]; n],
            cog: vec![[0.0; 3]; n],
            poses: vec![BodyPose::default(); n * NBODIES],
            zmp: vec![[0.0; 2]; n],
            e_zmp: vec![[0.0; 2]; n],
            correction: vec![[0.0; 3]; n],
            iteration: 0,
            newton_evaluations: 0,
            waist_jinv: Vec::new(),
            tri: TridiagonalScratch::default(),
        }
    }

    pub fn len(&self) -> usize {
        self.cog_target.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cog_target.is_empty()
    }

    /// Sets leg `side` of sample `t` to joint cosines and sines `trig`: of an analytic
    /// leg's joint values only the knee's is formed now, the rest when [`run`]
    /// returns ([`Self::settle_angles`]). A numeric leg's `q_leg` is its own and must
    /// be written already (`trig` its cosines and sines).
    pub fn set_leg_trig(&mut self, model: &Model, t: usize, side: Side, trig: JointTrig) {
        let s = side.index();
        if model.leg(side).analytic_ik {
            self.q_leg[t][s][KNEE] = trig.sin[KNEE].atan2(trig.cos[KNEE]);
        }
        self.trig_leg[t][s] = trig;
    }

    /// Forms every analytic leg's joint values from `trig_leg` (see `q_leg`).
    pub fn settle_angles(&mut self, model: &Model) {
        for side in Side::BOTH {
            if !model.leg(side).analytic_ik {
                continue;
            }
            let s = side.index();
            for (q, trig) in self.q_leg.iter_mut().zip(&self.trig_leg) {
                q[s] = trig[s].angles();
            }
        }
    }
}

/// Extension points for straight-leg planning (DESIGN 1.4). Every method has a
/// do-nothing default, which is constant-height planning.
pub trait LoopHooks {
    /// After step 1 (waist and IK at every sample), before the ZMP. May change
    /// `state.waist` and the legs' joints (by [`LoopState::set_leg_trig`]; e.g. a knee
    /// acceleration limit); return `true` to have the body poses and COG re-evaluated
    /// from them.
    fn after_kinematics(
        &mut self,
        _model: &Model,
        _inputs: &LoopInputs,
        _state: &mut LoopState,
    ) -> Result<bool, PlanError> {
        Ok(false)
    }
    /// After step 4: may add a target field to `state.correction` (x, z: the Delta
    /// P_min / -Delta H field smoothed by Eq. 19).
    fn adjust_correction(
        &mut self,
        _model: &Model,
        _inputs: &LoopInputs,
        _state: &mut LoopState,
    ) -> Result<(), PlanError> {
        Ok(())
    }
    /// The waist height the hooks hold sample `t` on at waist position `p` (its x and
    /// y; m), or `None` to let the COG target set it. Where it is given, step 1 solves
    /// x and y for the COG target with z on that surface, as where the Eq. 21 clamp
    /// holds, and the COG's z target becomes the posture's.
    fn waist_z_on(&self, _inputs: &LoopInputs, _t: usize, _p: &Vector3<f64>) -> Option<f64> {
        None
    }
    /// Whether the hooks' own search is at rest after this iteration's step 4 (the
    /// index search's stationarity, DESIGN 1.4): the loop converges only where it is,
    /// as well as within its tolerance.
    fn settled(&self) -> bool {
        true
    }
    /// Means of the knee indexes for the iteration record (KSI, KTI).
    fn index_means(
        &mut self,
        _model: &Model,
        _inputs: &LoopInputs,
        _state: &LoopState,
    ) -> (Option<f64>, Option<f64>) {
        (None, None)
    }
}

/// Constant-height planning: no hooks.
pub struct NoHooks;
impl LoopHooks for NoHooks {}

/// How the loop ended.
#[derive(Clone, Debug)]
pub struct LoopOutcome {
    /// Corrections applied (the final trajectory is X_g^iterations).
    pub iterations: u32,
    pub converged: bool,
    pub stop_reason: StopReason,
    pub history: Vec<IterationRecord>,
    /// With `smoothing = paper`: RMS of k (A + dt^2/2) |Xddot_g|, the ZMP error the
    /// smoothing term leaves at convergence (DESIGN 1.3), m.
    pub smoothing_bias_bound_m: Option<f64>,
    /// Waist-solve posture evaluations over the whole run (IK + FK of both legs).
    pub newton_evaluations: u64,
}

impl LoopOutcome {
    /// This outcome followed by `next`, a further run of the loop from where this one
    /// stopped: its iterations are numbered on from this one's last, and it decides
    /// whether the whole converged.
    pub fn append(&mut self, next: LoopOutcome) {
        let offset = self.iterations + 1;
        self.history.extend(next.history.into_iter().map(|mut r| {
            r.iteration += offset;
            r
        }));
        self.iterations += next.iterations + 1;
        self.converged = next.converged;
        self.stop_reason = next.stop_reason;
        self.smoothing_bias_bound_m = next.smoothing_bias_bound_m;
        self.newton_evaluations += next.newton_evaluations;
    }
}

/// Scratch of the Thomas solver (reused, so the loop does not allocate).
#[derive(Clone, Debug, Default)]
struct TridiagonalScratch {
    off: Vec<f64>,
    cp: Vec<f64>,
    inv_den: Vec<f64>,
    rhs: Vec<[f64; 2]>,
}

/// Solves the tridiagonal system `sub[i] x[i-1] + diag[i] x[i] + sup[i] x[i+1] = rhs[i]`
/// (sub[0] and sup[m-1] unused) in place of `rhs` by the Thomas algorithm.
/// Requires diagonal dominance (true for the first loop's matrix: 1 + k > 2b + k).
pub fn thomas(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &mut [f64], cp: &mut Vec<f64>) {
    let m = rhs.len();
    cp.clear();
    cp.resize(m, 0.0);
    if m == 0 {
        return;
    }
    cp[0] = sup[0] / diag[0];
    rhs[0] /= diag[0];
    for i in 1..m {
        let den = diag[i] - sub[i] * cp[i - 1];
        cp[i] = sup[i] / den;
        rhs[i] = (rhs[i] - sub[i] * rhs[i - 1]) / den;
    }
    for i in (0..m - 1).rev() {
        rhs[i] -= cp[i] * rhs[i + 1];
    }
}

/// Step 4, the first loop: e_g for all samples (x and y), into `out[..][0..2]`; z is
/// set to 0. See the module doc for the system.
fn first_loop(
    e_zmp: &[[f64; 2]],
    cog_target: &[[f64; 3]],
    dt: f64,
    smoothing: Smoothing,
    k: f64,
    scratch: &mut TridiagonalScratch,
    out: &mut [[f64; 3]],
) {
    let n = e_zmp.len();
    for o in out.iter_mut() {
        *o = [0.0; 3];
    }
    if n < 3 {
        return;
    }
    let m = n - 2;
    let s = scratch;
    s.off.clear();
    s.rhs.clear();
    s.cp.clear();
    s.inv_den.clear();
    let inv_dt2 = 1.0 / (dt * dt);
    for t in 1..n - 1 {
        let big_b = cog_target[t][2] / GRAVITY * inv_dt2;
        let b = big_b / (1.0 + 2.0 * big_b);
        s.off.push(-(b + k / 2.0));
        let mut r = [
            e_zmp[t][0] / (1.0 + 2.0 * big_b),
            e_zmp[t][1] / (1.0 + 2.0 * big_b),
        ];
        if smoothing == Smoothing::Paper {
            for a in 0..2 {
                let st = (cog_target[t + 1][a] + cog_target[t - 1][a]) / 2.0 - cog_target[t][a];
                r[a] += k * st;
            }
        }
        s.rhs.push(r);
    }
    // Thomas, both axes at once (same matrix): row i has sub = sup = off[i], diag 1+k.
    let diag = 1.0 + k;
    s.cp.resize(m, 0.0);
    s.inv_den.resize(m, 0.0);
    s.inv_den[0] = 1.0 / diag;
    s.cp[0] = s.off[0] * s.inv_den[0];
    for a in 0..2 {
        s.rhs[0][a] *= s.inv_den[0];
    }
    for i in 1..m {
        let inv = 1.0 / (diag - s.off[i] * s.cp[i - 1]);
        s.inv_den[i] = inv;
        s.cp[i] = s.off[i] * inv;
        for a in 0..2 {
            s.rhs[i][a] = (s.rhs[i][a] - s.off[i] * s.rhs[i - 1][a]) * inv;
        }
    }
    for i in (0..m - 1).rev() {
        for a in 0..2 {
            s.rhs[i][a] -= s.cp[i] * s.rhs[i + 1][a];
        }
    }
    for i in 0..m {
        out[i + 1][0] = s.rhs[i][0];
        out[i + 1][1] = s.rhs[i][1];
    }
}

/// Body poses and COG of one posture: both legs by IK for `waist` and the feet (in
/// `frames`, of `waist`'s attitude). A leg
/// with the analytic IK leaves its joint values in `trig` only (see
/// [`LoopState::settle_angles`]); a numeric one warm-starts from and writes `q`.
#[inline]
#[allow(clippy::too_many_arguments)]
fn evaluate_posture(
    model: &Model,
    bs: &BodySet,
    waist: &Isometry3<f64>,
    frames: &[LegFrame; 2],
    q: &mut [[f64; 6]; 2],
    trig: &mut [JointTrig; 2],
    straight: &mut [bool; 2],
    dist: &mut [f64; 2],
    poses: &mut [BodyPose],
) -> Vector3<f64> {
    for side in Side::BOTH {
        let s = side.index();
        let (t, knee_straight, d) = if model.leg(side).analytic_ik {
            let sol = leg_ik_trig_framed(model, side, &frames[s], waist);
            (sol.trig, sol.knee_straight, sol.hip_ankle_distance)
        } else {
            // Warm-started from this sample's previous solution.
            let sol = leg_ik_numeric(model, side, waist, &frames[s].ankle, &q[s]);
            q[s] = sol.q;
            (
                JointTrig::of(&sol.q),
                sol.knee_straight,
                sol.hip_ankle_distance,
            )
        };
        trig[s] = t;
        straight[s] = knee_straight;
        dist[s] = d;
    }
    body_poses_of(bs, waist, poses, |side, legp| {
        bs.leg_poses_trig(side, waist, &trig[side.index()], legp)
    })
}

/// Both legs' [`LegFrame`]s at waist attitude `rot` and the feet's poses.
pub fn leg_frames(
    model: &Model,
    rot: &UnitQuaternion<f64>,
    feet: &[Isometry3<f64>; 2],
) -> [LegFrame; 2] {
    Side::BOTH.map(|side| LegFrame::new(model.leg(side), rot, &feet[side.index()]))
}

/// Body poses with `leg_poses(side, out)` giving each leg's carrier frames; returns
/// the COG.
#[inline]
fn body_poses_of(
    bs: &BodySet,
    waist: &Isometry3<f64>,
    poses: &mut [BodyPose],
    leg_poses: impl Fn(Side, &mut [Isometry3<f64>; 6]),
) -> Vector3<f64> {
    let b0 = &bs.bodies[0];
    let c0 = waist.transform_point(&b0.com.into()).coords;
    poses[0] = BodyPose {
        com: c0,
        rot: waist.rotation,
    };
    let mut moment = b0.mass * c0;
    let mut legp = [Isometry3::identity(); 6];
    for side in Side::BOTH {
        let s = side.index();
        leg_poses(side, &mut legp);
        for k in 0..6 {
            let b = 1 + 6 * s + k;
            let body = &bs.bodies[b];
            let c = legp[k].transform_point(&body.com.into()).coords;
            moment += body.mass * c;
            poses[b] = BodyPose {
                com: c,
                rot: legp[k].rotation,
            };
        }
    }
    moment / bs.total_mass()
}

/// The waist solver: fixed Jacobian of the COG against the waist position (quasi-
/// Newton; measured once by finite differences at the first sample).
struct WaistSolver {
    jinv: Matrix3<f64>,
    jinv_xy: Matrix2<f64>,
    /// The first sample's waist estimate (one Newton step from the finite
    /// differences' base point), m.
    first_guess: Vector3<f64>,
}

impl WaistSolver {
    fn new(model: &Model, bs: &BodySet, inputs: &LoopInputs, target: &[f64; 3]) -> Self {
        let rot = inputs.waist_rot[0];
        let frames = leg_frames(model, &rot, &inputs.feet[0]);
        let mut q = [[0.0; 6]; 2];
        let mut trig = [JointTrig::ZERO; 2];
        let mut st = [false; 2];
        let mut d = [0.0; 2];
        let mut poses = [BodyPose::default(); NBODIES];
        let tv = Vector3::from(*target);
        let mut eval = |p: &Vector3<f64>| {
            let w = Isometry3::from_parts(Translation3::from(*p), rot);
            evaluate_posture(
                model, bs, &w, &frames, &mut q, &mut trig, &mut st, &mut d, &mut poses,
            )
        };
        // Initial guess: the COG offset of a posture with the waist above the target.
        let guess = tv + Vector3::new(0.0, 0.0, 0.05);
        let p0 = guess + (tv - eval(&guess));
        let c0 = eval(&p0);
        let h = 1e-6;
        let mut j = Matrix3::zeros();
        for a in 0..3 {
            let mut p = p0;
            p[a] += h;
            let c = eval(&p);
            j.set_column(a, &((c - c0) / h));
        }
        let jinv = j.try_inverse().unwrap_or_else(Matrix3::identity);
        let jinv_xy = Matrix2::new(j[(0, 0)], j[(0, 1)], j[(1, 0)], j[(1, 1)])
            .try_inverse()
            .unwrap_or_else(Matrix2::identity);
        WaistSolver {
            jinv,
            jinv_xy,
            first_guess: p0 + jinv * (tv - c0),
        }
    }
}

/// Step 1 for every sample.
fn kinematics_pass(
    model: &Model,
    bs: &BodySet,
    inputs: &LoopInputs,
    cfg: &LoopConfig,
    solver: &WaistSolver,
    hooks: &dyn LoopHooks,
    state: &mut LoopState,
) -> Result<(), PlanError> {
    let n = state.len();
    // A state that has been solved before (the baseline's, for a straight-leg plan)
    // warm-starts every sample from its own waist.
    let first_pass = state.waist_jinv.len() != n;
    let cog_tol = cog_tolerance(cfg.tolerance, n);
    let mut prev_waist = solver.first_guess;
    for t in 0..n {
        let target = Vector3::from(state.cog_target[t]);
        // Warm start: from this sample's previous iteration, or (first pass) from the
        // previous sample, corrected by how far the target moved.
        let mut p = if first_pass {
            if t == 0 {
                prev_waist
            } else {
                let prev_cog = Vector3::from(state.cog[t - 1]);
                prev_waist + solver.jinv * (target - prev_cog)
            }
        } else {
            let w = state.waist[t].translation.vector;
            w + state.waist_jinv[t] * (target - Vector3::from(state.cog[t]))
        };
        if first_pass {
            state.waist_jinv.resize(n, solver.jinv);
        }
        let mut jinv = state.waist_jinv[t];
        // The last unclamped evaluation (waist, COG), for the Broyden update.
        let mut last_free: Option<(Vector3<f64>, Vector3<f64>)> = None;
        let rot = inputs.waist_rot[t];
        let feet = &inputs.feet[t];
        if first_pass && t > 0 {
            // Seed the numeric leg IK from the previous sample (the analytic one
            // ignores it).
            state.q_leg[t] = state.q_leg[t - 1];
        }
        let poses = &mut state.poses[t * NBODIES..(t + 1) * NBODIES];
        let mut trig = [JointTrig::ZERO; 2];
        let mut done = false;
        let mut last_clamped = false;
        let mut residual = f64::INFINITY;
        let mut gain = 1.0_f64;
        let mut prev_res = f64::INFINITY;
        for step in 0..MAX_NEWTON_STEPS_RESCUE {
            if step >= MAX_NEWTON_STEPS && residual < COG_TOLERANCE {
                break;
            }
            let mut clamped = false;
            if let Some(z) = hooks.waist_z_on(inputs, t, &p) {
                p.z = z;
                clamped = true;
            } else if cfg.stretched_knee {
                let zmax = waist_z_bound(model, &p, &rot, feet, inputs.t[t])?;
                if p.z >= zmax {
                    p.z = zmax;
                    clamped = true;
                }
            }
            let waist = Isometry3::from_parts(Translation3::from(p), rot);
            let cog = evaluate_posture(
                model,
                bs,
                &waist,
                &state.leg_frames[t],
                &mut state.q_leg[t],
                &mut trig,
                &mut state.knee_straight[t],
                &mut state.hip_ankle[t],
                poses,
            );
            state.newton_evaluations += 1;
            let err = target - cog;
            // The Jacobian was measured once, at the first sample (and, in straight-leg
            // planning, is refined per sample by Broyden updates below only where the
            // waist is free); near straight knees the COG's dependence on the waist
            // differs, and full steps can cycle between the Eq. 21 clamp and free z.
            // Halve the step when the error (x, y only where clamped: there z is the
            // clamp's) grew; regrow it otherwise.
            let r = if clamped { err.xy().norm() } else { err.norm() };
            gain = if r > prev_res {
                (gain * TUNING.waist_gain.shrink).max(TUNING.waist_gain.min)
            } else {
                (gain * TUNING.waist_gain.grow).min(1.0)
            };
            prev_res = r;
            state.waist[t] = waist;
            state.cog[t] = cog.into();
            last_clamped = clamped;
            if clamped {
                let exy = Vector2::new(err.x, err.y);
                residual = exy.norm();
                if residual < cog_tol {
                    // The straight-kneed posture's COG becomes the target (Eq. 21).
                    state.cog_target[t][2] = cog.z;
                    done = true;
                    break;
                }
                let step = solver.jinv_xy * exy * gain;
                p.x += step.x;
                p.y += step.y;
                // Let z try to follow the target again; the clamp decides next step.
                p.z += (solver.jinv * err).z * gain;
            } else {
                residual = err.norm();
                if let (true, Some((p_prev, cog_prev))) = (cfg.stretched_knee, last_free) {
                    // "Bad" Broyden update of the inverse: jinv maps the COG change of
                    // the last step to its waist change exactly. Straight-leg planning
                    // only: there the fixed Jacobian is furthest off (near straight
                    // knees) and the waist moves most between iterations; at constant
                    // height it is accurate, and per-sample Jacobians would decorrelate
                    // the samples' residuals (1e-7 m, which the ZMP's second
                    // differences amplify by 1/dt^2) for no fewer evaluations.
                    let dc = cog - cog_prev;
                    let dc2 = dc.norm_squared();
                    if dc2 > 1e-24 {
                        jinv += ((p - p_prev) - jinv * dc) * (dc.transpose() / dc2);
                    }
                }
                last_free = Some((p, cog));
                if residual < cog_tol {
                    done = true;
                    break;
                }
                p += jinv * err * gain;
            }
        }
        state.waist_jinv[t] = jinv;
        for side in Side::BOTH {
            state.set_leg_trig(model, t, side, trig[side.index()]);
        }
        if !done && residual < COG_TOLERANCE {
            // Short of the loop's share but within DESIGN's 1e-7 m: the last posture
            // stands (where clamped, with its COG height as the target, as above).
            if last_clamped {
                state.cog_target[t][2] = state.cog[t][2];
            }
            done = true;
        }
        if !done {
            return Err(PlanError::CogSolve {
                time_s: inputs.t[t],
                residual_m: residual,
            });
        }
        check_legs_reach(model, state, inputs, t)?;
        prev_waist = state.waist[t].translation.vector;
    }
    Ok(())
}

/// The Eq. 21 bound on the waist height at waist position `p` (x, y): the highest z at
/// which every leg still reaches its foot with a straight knee.
fn waist_z_bound(
    model: &Model,
    p: &Vector3<f64>,
    rot: &UnitQuaternion<f64>,
    feet: &[Isometry3<f64>; 2],
    time_s: f64,
) -> Result<f64, PlanError> {
    let mut zmax = f64::INFINITY;
    // Every leg bounds the waist, the swing leg too: it must reach its foot, and
    // bounding by the stance set alone would make the waist height jump where that set
    // changes (lift-off, touch-down).
    for side in Side::BOTH {
        let z =
            max_waist_z(model, side, [p.x, p.y], rot, &feet[side.index()]).ok_or_else(|| {
                let hip = rot.transform_vector(&model.leg(side).hip_in_base);
                let a = feet[side.index()].translation.vector;
                PlanError::Unreachable {
                    side: side.name(),
                    time_s,
                    distance_m: (p.x + hip.x - a.x).hypot(p.y + hip.y - a.y),
                    reach_m: model.leg(side).length(),
                }
            })?;
        zmax = zmax.min(z);
    }
    Ok(zmax)
}

/// After sample `t` is solved: every leg takes its commanded foot pose.
fn check_legs_reach(
    model: &Model,
    state: &LoopState,
    inputs: &LoopInputs,
    t: usize,
) -> Result<(), PlanError> {
    // The Eq. 21 clamp puts an out-of-reach ankle on the hip-ankle line: the foot
    // would not be where the timeline puts it. That is an error, not a plan (the
    // stretched-knee waist height keeps stance legs exactly at reach).
    for side in Side::BOTH {
        let s = side.index();
        let reach = model.leg(side).length();
        if state.knee_straight[t][s] && state.hip_ankle[t][s] > reach + REACH_TOLERANCE {
            return Err(PlanError::Unreachable {
                side: side.name(),
                time_s: inputs.t[t],
                distance_m: state.hip_ankle[t][s],
                reach_m: reach,
            });
        }
        // A numeric leg solution can miss the foot (a joint limit, a locked coupled
        // joint): that posture is not the commanded one, so the plan cannot stand.
        if !model.leg(side).analytic_ik {
            let (dp, dr) = numeric_ik::foot_pose_miss(
                model,
                side,
                &state.waist[t],
                &inputs.feet[t][s],
                &state.q_leg[t][s],
            );
            let dp = if state.knee_straight[t][s] { 0.0 } else { dp };
            if dp > NUMERIC_IK_TOL_M || dr > NUMERIC_IK_TOL_RAD {
                return Err(PlanError::Invalid(format!(
                    "the {} leg of {} cannot take the commanded foot pose at t = {:.3} s: the numeric IK misses it by {dp:.2e} m and {dr:.2e} rad ({})",
                    side.name(),
                    model.name,
                    inputs.t[t],
                    numeric_ik::blocking_joints(model, side, &state.q_leg[t][s])
                )));
            }
        }
    }
    Ok(())
}

/// Re-evaluates body poses and COG from `state.waist` and `state.trig_leg`.
pub fn refresh_bodies(bs: &BodySet, state: &mut LoopState) {
    for t in 0..state.len() {
        let (waist, trig) = (&state.waist[t], &state.trig_leg[t]);
        let cog = body_poses_of(
            bs,
            waist,
            &mut state.poses[t * NBODIES..(t + 1) * NBODIES],
            |side, legp| bs.leg_poses_trig(side, waist, &trig[side.index()], legp),
        );
        state.cog[t] = cog.into();
    }
}

fn rms_and_max(e: &[[f64; 2]]) -> (f64, f64) {
    let mut s = 0.0;
    let mut mx: f64 = 0.0;
    for v in e {
        let d2 = v[0] * v[0] + v[1] * v[1];
        s += d2;
        mx = mx.max(d2.sqrt());
    }
    ((s / e.len().max(1) as f64).sqrt(), mx)
}

/// RMS over the samples of the ZMP bias that Eq. 15 as written leaves,
/// k (A + dt^2/2) |Xddot| with A = z / g (see [`Smoothing::Paper`]), m.
fn smoothing_bias_bound(cog_target: &[[f64; 3]], dt: f64, smoothing_k: f64) -> f64 {
    let n = cog_target.len();
    let mut s = 0.0;
    for t in 1..n - 1 {
        let a = cog_target[t][2] / GRAVITY;
        let mut acc2 = 0.0;
        for ax in 0..2 {
            let xdd = (cog_target[t + 1][ax] - 2.0 * cog_target[t][ax] + cog_target[t - 1][ax])
                / (dt * dt);
            acc2 += xdd * xdd;
        }
        let b = smoothing_k * (a + dt * dt / 2.0) * acc2.sqrt();
        s += b * b;
    }
    (s / (n - 2) as f64).sqrt()
}

/// Runs the convergent calculation from `state.cog_target` (X_g^0). On return the
/// state holds the last evaluated trajectory (X_g^iterations with its waist, joints,
/// COG and ZMP).
pub fn run(
    model: &Model,
    bs: &BodySet,
    inputs: &LoopInputs,
    state: &mut LoopState,
    cfg: &LoopConfig,
    hooks: &mut dyn LoopHooks,
    progress: &mut ProgressFn,
) -> Result<LoopOutcome, PlanError> {
    state.leg_frames.clear();
    state.leg_frames.extend(
        (0..inputs.len()).map(|t| leg_frames(model, &inputs.waist_rot[t], &inputs.feet[t])),
    );
    let outcome = iterate(model, bs, inputs, state, cfg, hooks, progress);
    // (on an error too: a caller may plan on from this state)
    state.settle_angles(model);
    outcome
}

/// [`run`]'s iterations; an analytic leg's joint values are left unformed but for
/// the knee's (see [`LoopState::q_leg`]).
fn iterate(
    model: &Model,
    bs: &BodySet,
    inputs: &LoopInputs,
    state: &mut LoopState,
    cfg: &LoopConfig,
    hooks: &mut dyn LoopHooks,
    progress: &mut ProgressFn,
) -> Result<LoopOutcome, PlanError> {
    let n = state.len();
    if n < 3 || inputs.len() != n {
        return Err(PlanError::Invalid(format!(
            "the plan needs at least 3 samples, got {n}"
        )));
    }
    let solver = WaistSolver::new(model, bs, inputs, &state.cog_target[0]);
    let dt = inputs.dt;
    let decimate = ((cfg.trace_dt / dt).round() as usize).max(1);
    let mut history = Vec::new();
    let mut below = 0u32;
    let mut prev_waist_z: Vec<f64> = Vec::new();
    state.iteration = 0;
    loop {
        // Step 1.
        kinematics_pass(model, bs, inputs, cfg, &solver, &*hooks, state)?;
        if hooks.after_kinematics(model, inputs, state)? {
            refresh_bodies(bs, state);
        }
        // Step 2.
        multibody_zmp(bs, &state.poses, dt, &mut state.zmp);
        // Step 3.
        for t in 0..n {
            state.e_zmp[t] = [
                inputs.zmp_ref[t][0] - state.zmp[t][0],
                inputs.zmp_ref[t][1] - state.zmp[t][1],
            ];
        }
        let (rms, _) = rms_and_max(&state.e_zmp);
        // Step 4.
        first_loop(
            &state.e_zmp,
            &state.cog_target,
            dt,
            cfg.smoothing,
            cfg.smoothing_k,
            &mut state.tri,
            &mut state.correction,
        );
        hooks.adjust_correction(model, inputs, state)?;
        let correction_sum: f64 = state
            .correction
            .iter()
            .map(|c| c[0].abs() + c[1].abs())
            .sum();
        let waist_z_ok = match cfg.waist_z_tolerance {
            None => true,
            Some(tol) => {
                let ok = prev_waist_z.len() == n
                    && state
                        .waist
                        .iter()
                        .zip(&prev_waist_z)
                        .all(|(w, z)| (w.translation.vector.z - z).abs() < tol);
                prev_waist_z.clear();
                prev_waist_z.extend(state.waist.iter().map(|w| w.translation.vector.z));
                ok
            }
        };
        let (ksi_mean, kti_mean) = hooks.index_means(model, inputs, state);
        let mean_z = state
            .waist
            .iter()
            .map(|w| w.translation.vector.z)
            .sum::<f64>()
            / n as f64;
        history.push(IterationRecord {
            iteration: state.iteration,
            zmp_error_rms_m: rms,
            correction_sum_m: correction_sum,
            waist_height_mean_m: mean_z,
            ksi_mean,
            kti_mean,
            waist_height_trace_m: state
                .waist
                .iter()
                .step_by(decimate)
                .map(|w| w.translation.vector.z)
                .collect(),
            waist_height_trace_dt_s: decimate as f64 * dt,
        });
        if !progress(&Progress {
            stage: cfg.stage,
            iteration: state.iteration,
            max_iterations: cfg.max_iterations,
            zmp_error_rms_m: Some(rms),
        }) {
            return Err(PlanError::Cancelled);
        }
        // Step 5.
        if correction_sum < cfg.tolerance && waist_z_ok && hooks.settled() {
            below += 1;
        } else {
            below = 0;
        }
        let (converged, stop) = if below >= CONVERGED_RUN {
            (true, true)
        } else {
            (false, state.iteration >= cfg.max_iterations)
        };
        if stop {
            let bound = (cfg.smoothing == Smoothing::Paper)
                .then(|| smoothing_bias_bound(&state.cog_target, dt, cfg.smoothing_k));
            return Ok(LoopOutcome {
                iterations: state.iteration,
                converged,
                stop_reason: if converged {
                    StopReason::Converged
                } else {
                    StopReason::IterationLimit
                },
                history,
                smoothing_bias_bound_m: bound,
                newton_evaluations: state.newton_evaluations,
            });
        }
        for t in 0..n {
            for a in 0..3 {
                state.cog_target[t][a] += state.correction[t][a];
            }
        }
        state.iteration += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn thomas_equals_a_dense_solve() {
        let m = 7;
        let sub: Vec<f64> = (0..m).map(|i| -0.3 - 0.01 * i as f64).collect();
        let sup: Vec<f64> = (0..m).map(|i| -0.2 + 0.02 * i as f64).collect();
        let diag: Vec<f64> = (0..m).map(|i| 1.5 + 0.1 * i as f64).collect();
        let rhs: Vec<f64> = (0..m).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut a = DMatrix::zeros(m, m);
        for i in 0..m {
            a[(i, i)] = diag[i];
            if i > 0 {
                a[(i, i - 1)] = sub[i];
            }
            if i + 1 < m {
                a[(i, i + 1)] = sup[i];
            }
        }
        let dense = a
            .lu()
            .solve(&nalgebra::DVector::from_vec(rhs.clone()))
            .unwrap();
        let mut x = rhs.clone();
        let mut cp = Vec::new();
        thomas(&sub, &diag, &sup, &mut x, &mut cp);
        for i in 0..m {
            assert!((x[i] - dense[i]).abs() < 1e-14, "{i}");
        }
    }

    #[test]
    fn first_loop_matches_a_dense_solve_of_the_design_system() {
        let n = 9;
        let dt = 0.01;
        let k = 0.1;
        let cog: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                [
                    0.01 * (i as f64).powi(2),
                    0.002 * i as f64,
                    0.2 + 0.001 * i as f64,
                ]
            })
            .collect();
        let e: Vec<[f64; 2]> = (0..n)
            .map(|i| [(i as f64).sin() * 1e-3, (i as f64).cos() * 1e-3])
            .collect();
        for smoothing in [Smoothing::Correction, Smoothing::Paper] {
            let mut out = vec![[0.0; 3]; n];
            first_loop(
                &e,
                &cog,
                dt,
                smoothing,
                k,
                &mut TridiagonalScratch::default(),
                &mut out,
            );
            assert_eq!(out[0], [0.0; 3]);
            assert_eq!(out[n - 1], [0.0; 3]);
            for ax in 0..2 {
                let m = n - 2;
                let mut a = DMatrix::zeros(m, m);
                let mut r = nalgebra::DVector::zeros(m);
                for i in 0..m {
                    let t = i + 1;
                    let bb = cog[t][2] / GRAVITY / (dt * dt);
                    let b = bb / (1.0 + 2.0 * bb);
                    a[(i, i)] = 1.0 + k;
                    if i > 0 {
                        a[(i, i - 1)] = -(b + k / 2.0);
                    }
                    if i + 1 < m {
                        a[(i, i + 1)] = -(b + k / 2.0);
                    }
                    let s = if smoothing == Smoothing::Paper {
                        (cog[t + 1][ax] + cog[t - 1][ax]) / 2.0 - cog[t][ax]
                    } else {
                        0.0
                    };
                    r[i] = e[t][ax] / (1.0 + 2.0 * bb) + k * s;
                }
                let x = a.lu().solve(&r).unwrap();
                for i in 0..m {
                    assert!(
                        (out[i + 1][ax] - x[i]).abs() < 1e-15,
                        "{smoothing:?} axis {ax} row {i}"
                    );
                }
            }
        }
    }

    /// A hook that is not at rest keeps the loop from converging: with `settled`
    /// false before iteration `k`, the loop converges after `CONVERGED_RUN` settled
    /// iterations (at iteration k + CONVERGED_RUN - 1), where without the hook it
    /// converged sooner.
    #[test]
    fn the_loop_converges_only_where_the_hooks_are_settled() {
        use crate::gait::output::Stage;
        use crate::gait::pattern::constant_height::{constant_height_config, prepare, sway_state};
        /// (k, the iteration that step 4 last ran in)
        struct RestlessUntil(u32, u32);
        impl LoopHooks for RestlessUntil {
            fn adjust_correction(
                &mut self,
                _model: &Model,
                _inputs: &LoopInputs,
                state: &mut LoopState,
            ) -> Result<(), PlanError> {
                self.1 = state.iteration;
                Ok(())
            }
            fn settled(&self) -> bool {
                self.1 >= self.0
            }
        }
        let m = crate::gait::robot::hoap1::model();
        let spec = crate::request::PlanRequest::default_request()
            .resolve(&m)
            .unwrap();
        let prepared = prepare(&m, &spec, crate::gait::spec::SwingPath::Standard).unwrap();
        let cfg = constant_height_config(&spec, Stage::Baseline);
        let run_with = |hooks: &mut dyn LoopHooks| {
            let mut state = sway_state(&prepared, spec.options.com_height);
            run(
                &m,
                &prepared.bodies,
                &prepared.inputs,
                &mut state,
                &cfg,
                hooks,
                &mut |_| true,
            )
            .unwrap()
        };
        let free = run_with(&mut NoHooks);
        assert!(free.converged);
        let k = free.iterations + 5;
        let held = run_with(&mut RestlessUntil(k, 0));
        assert!(held.converged, "{:?}", held.stop_reason);
        assert_eq!(
            held.iterations,
            k + CONVERGED_RUN - 1,
            "free: {}",
            free.iterations
        );
    }

    /// A constant-height loop on hoap1's default request with `options` and its
    /// configuration edited by `edit`: the inputs, the state it leaves and its outcome.
    fn baseline_loop(
        options: Option<crate::request::PlanOptions>,
        edit: impl FnOnce(&mut LoopConfig),
    ) -> (Model, LoopInputs, LoopState, LoopOutcome) {
        use crate::gait::output::Stage;
        use crate::gait::pattern::constant_height::{constant_height_config, prepare, sway_state};
        let m = crate::gait::robot::hoap1::model();
        let mut r = crate::request::PlanRequest::default_request();
        r.options = options;
        let spec = r.resolve(&m).unwrap();
        let prepared = prepare(&m, &spec, crate::gait::spec::SwingPath::Standard).unwrap();
        let mut cfg = constant_height_config(&spec, Stage::Baseline);
        edit(&mut cfg);
        let mut state = sway_state(&prepared, spec.options.com_height);
        let out = run(
            &m,
            &prepared.bodies,
            &prepared.inputs,
            &mut state,
            &cfg,
            &mut NoHooks,
            &mut |_| true,
        )
        .unwrap();
        (m, prepared.inputs, state, out)
    }

    /// The waist solve meets its accuracy at every sample: after a constant-height
    /// loop at `tolerance: 1e-5` m on the default request (4,401 samples, so 2.3e-9 m a
    /// sample, below the 1e-7 m bound), every sample's COG is within that of the
    /// target it was solved for, and the loop converges below the tolerance.
    #[test]
    fn the_waist_solve_meets_the_tolerance_share_of_every_sample() {
        assert_eq!(cog_tolerance(1e-3, 100), COG_TOLERANCE);
        let options = crate::request::PlanOptions {
            tolerance: Some(1e-5),
            ..Default::default()
        };
        let (_, _, state, out) = baseline_loop(Some(options), |_| ());
        let n = state.len();
        let tol = cog_tolerance(1e-5, n);
        assert!((tol - 1e-5 / n as f64).abs() < 1e-20 && tol < COG_TOLERANCE);
        assert!(out.converged, "{:?}", out.stop_reason);
        assert!(out.history.last().unwrap().correction_sum_m < 1e-5);
        let worst = (0..n)
            .map(|t| (Vector3::from(state.cog[t]) - Vector3::from(state.cog_target[t])).norm())
            .fold(0.0, f64::max);
        assert!(worst < tol, "{worst:e} m against {tol:e}");
    }

    /// What [`run`] returns is a posture of the whole model: though an analytic leg's
    /// joint values are formed only when it returns (but for the knee), the full
    /// model's forward kinematics of every sample's waist and `q_leg` puts both feet
    /// where the inputs command them (1e-12 m, 1e-9 rad) and the COG where the loop
    /// computed it (1e-12 m). The run is cut short at 3 iterations, so that it also
    /// returns from within the iterations.
    #[test]
    fn the_returned_joint_values_are_the_solved_posture() {
        use crate::gait::robot::model::{Data, center_of_gravity, forward_kinematics};
        let (m, inputs, state, _) = baseline_loop(None, |cfg| {
            cfg.max_iterations = 3;
            cfg.tolerance = 0.0;
        });
        let mut d = Data::new(&m);
        let mut q = m.home.clone();
        let (mut foot_m, mut foot_rad, mut cog_m) = (0.0f64, 0.0f64, 0.0f64);
        for t in (0..state.len()).step_by(7) {
            for side in Side::BOTH {
                let leg = m.leg(side);
                for k in 0..6 {
                    q[leg.q_indices[k]] = state.q_leg[t][side.index()][k];
                }
            }
            forward_kinematics(&m, &mut d, &state.waist[t], &q);
            for side in Side::BOTH {
                let got = d.link_pose[m.leg(side).foot_link];
                let want = inputs.feet[t][side.index()];
                foot_m = foot_m.max((got.translation.vector - want.translation.vector).norm());
                foot_rad = foot_rad.max(got.rotation.angle_to(&want.rotation));
            }
            let cog = center_of_gravity(&m, &d);
            cog_m = cog_m.max((cog - Vector3::from(state.cog[t])).norm());
        }
        assert!(
            foot_m < 1e-12 && foot_rad < 1e-9 && cog_m < 1e-12,
            "feet {foot_m:e} m, {foot_rad:e} rad; COG {cog_m:e} m"
        );
    }
}
