//! Straight-legged walking (Sections III, IV; DESIGN 1.4): the pieces the convergent
//! calculation adds for the up-and-down waist motion.
//!
//! - [`circle_search`]: Delta P_min of the modified step 4 (Fig. 6), the best of the
//!   current waist point and 8 points on a circle of radius r in the x-z plane.
//! - [`smooth_field`]: the Eq. 19 smoothing of the per-sample target field, the
//!   tridiagonal fixed point of relaxing Eq. 19 sample by sample.
//! - [`limit_acceleration`]: the knee angular acceleration limit, clamping second
//!   differences forward then backward in time.
//! - [`waist_z_for_knee_bend`]: the waist height at which a leg reaches its ankle with
//!   a given knee bend (the waist keeps x, y and attitude), used to make the waist
//!   consistent with the limited knee; with bend 0 it is the Eq. 21 highest reach.
//!
//! - [`StraightLegHooks`] and [`plan_straight_leg`]: these pieces plugged into the
//!   convergent calculation of `convergence::run`, after the constant-height baseline,
//!   in two stages: the height search below, with the stance knees' acceleration
//!   limit ([`limit_acceleration`]); then, from the converged search, knee shaping:
//!   every knee, stance and swing, raised to a series within the acceleration limit
//!   and `options.knee_jerk_limit` ([`super::joint_limiter`]), the waist lowered to
//!   where each leg has its limited bend, and the first loop run again on x and y
//!   until it converges. A knee near straight is where the leg length is flat (Eq. 20:
//!   l = 2L cos(bend/2) for equal links), so a smooth waist brings it to straight at a
//!   finite rate that stops within a sample; the limited knee arrives with rate and
//!   acceleration going to 0 instead. A stage of its own because the limiter's output
//!   is not continuous in its input: inside the search it made the ZMP error grow
//!   (hoap1: 0.09 mm RMS at iteration 1, 5 mm from iteration 3) and the search fall
//!   back to the reach ladder.
//!
//! The waist height (`options.height_search`, DESIGN 1.4; constants in
//! [`TUNING`]). Every leg, the swing leg too, bounds the waist (Eq. 21), and the COG
//! target height stays below a smooth envelope of that reach cap (the parabolic
//! [`opening`] whose acceleration bound keeps the knee within its acceleration limit),
//! moving at most `max_height_step` x L per iteration.
//! - `index` (the default): the modified step 4's field, smoothed by Eq. 19
//!   ([`smooth_field`]): Delta P_min on the circle where a stance knee is bent and no
//!   bound holds the sample, with per-sample Rprop steps; where the cap (or the
//!   ceiling below it) holds the sample, no probe, and -Delta H deepens a lowering
//!   of the cap once the x/y loop has settled and |e_zmp| > e_th. The lowering is
//!   smoothed by Eq. 19 with a large k, and the field's dips below the bound get the
//!   opening's curvature bound upwards too (a closing), so no one-sample dent puts a
//!   z'' spike into the multi-body ZMP (Eq. 7's g + z''). The cap holds a sample
//!   where its own envelope set the height, or where the envelope lowered a sample
//!   the field would raise (or held already) by less than its step; the lowering
//!   only deepens, so the search cannot cycle; a sample whose last lowering did not
//!   bring its ZMP error down (`lowering_progress`) is lowered no more. Circle points
//!   within `circle_tie_slope` x step / L of the best tie and go to the highest (the
//!   paper's rule ii). It is stationary when no probe moves (or moves at the
//!   smallest step, or against the bounds of z) and -Delta H acts nowhere; from then
//!   on the heights stay and the loop settles x and y, and it converges only where
//!   the search is stationary (`LoopHooks::settled`), so a converged search is a
//!   stationary one.
//!   hoap1 default request: 30 iterations. Where its loop does not converge within
//!   `options.max_iterations`, the reach ladder makes the plan and
//!   `metrics.height_search` says `reach:<envelope>`.
//! - `reach`: the target is the envelope itself, the first of `TUNING.envelopes`
//!   whose loop converges (hoap1 default request: the opening, 16 iterations).
//!
//! Frames: world x forward, y left, z up. Units: m, rad, s.

// Index loops over per-sample arrays read like the equations.
#![allow(clippy::needless_range_loop)]

use super::constant_height::{
    Prepared, constant_height_config, finish_trajectory, plan_constant_height,
};
use super::convergence::{
    LoopConfig, LoopHooks, LoopInputs, LoopOutcome, LoopState, refresh_bodies, run,
};
use super::joint_limiter::{SeriesBounds, limit_series, peak_derivatives, raise_to_bounds};
use super::waist_height::{HeightScratch, closing, opening, smooth_lower_envelope};
use crate::gait::evaluation::dynamics::{
    LoadSharing, add_dynamics, load_sharing, sole_centre, support_ground_z,
};
use crate::gait::evaluation::knee_index::{
    ksi_from_axis, kti_quasi_static_from_axis, weighted_by_share,
};
use crate::gait::evaluation::limits::check_joint_limits;
use crate::gait::evaluation::metrics::{kinematic_metrics, knee_straight_stats};
use crate::gait::output::{
    BaselineOutput, Metrics, PlanError, PlanOutput, Progress, ProgressFn, Stage, Support,
    Trajectory,
};
use crate::gait::robot::kinematics::{BodySet, LegFrame, NBODIES, max_waist_z, solve_leg_framed};
use crate::gait::robot::model::{GRAVITY, Model, Side};
use crate::gait::spec::{HeightSearch, KneeIndex, OptionsSpec, PlanSpec, SwingPath};
use crate::gait::tuning::TUNING;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::time::Instant;

/// The 8 directions of the Delta P_min circle (Fig. 6), (x, z) unit vectors at 45 deg
/// steps starting forward.
pub const CIRCLE_DIRECTIONS: [(f64, f64); 8] = {
    const S: f64 = std::f64::consts::FRAC_1_SQRT_2;
    [
        (1.0, 0.0),
        (S, S),
        (0.0, 1.0),
        (-S, S),
        (-1.0, 0.0),
        (-S, -S),
        (0.0, -1.0),
        (S, -S),
    ]
};

/// Delta P_min (Fig. 6): evaluates `index(dx, dz)` at the current point (0, 0) and at
/// the 8 points of the circle of radius `radius` around it in the x-z plane, and
/// returns the displacement of the best one. `index` returns `None` where the
/// displaced posture is not reachable; such a point is skipped.
///
/// Points whose index is within `tie` of the best (the index's own units; KSI and KTI
/// are lengths over the leg length L, so a tie is scale-free) count as ties, and a tie
/// goes to the highest point, the current point before the circle's among equals: the
/// paper's rule ii (raise the body where the index allows it, for the straighter
/// knee) where the index cannot tell the points apart.
pub fn circle_search(
    radius: f64,
    tie: f64,
    mut index: impl FnMut(f64, f64) -> Option<f64>,
) -> (f64, f64) {
    let mut points = [(0.0, 0.0, f64::INFINITY); 9];
    points[0].2 = index(0.0, 0.0).unwrap_or(f64::INFINITY);
    for (point, (cx, cz)) in points[1..].iter_mut().zip(CIRCLE_DIRECTIONS) {
        let (dx, dz) = (radius * cx, radius * cz);
        *point = (dx, dz, index(dx, dz).unwrap_or(f64::INFINITY));
    }
    let best = points.iter().map(|p| p.2).fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return (0.0, 0.0);
    }
    // (the best itself is a tie, so some point is picked)
    let mut pick = (0.0, f64::NEG_INFINITY);
    for &(dx, dz, v) in &points {
        // (strictly higher: among equal heights the first, the current point first)
        if v <= best + tie && dz > pick.1 {
            pick = (dx, dz);
        }
    }
    pick
}

/// Eq. 19 smoothing of a per-sample target field `d` (one axis), in the form DESIGN 1.3
/// uses for the first loop: the fixed point of minimising, sample by sample,
/// `(e^t - d^t)^2 + k (e^t - (e^{t+1} + e^{t-1}) / 2)^2`, i.e. the tridiagonal system
/// `(1 + k) e^t - (k / 2) (e^{t+1} + e^{t-1}) = d^t`, smoothing the correction only
/// (no pull towards a smooth total trajectory, so no steady-state bias). The ends are
/// free (the missing neighbour equals the end value), so a field that is constant
/// stays exactly constant and the settle phases can rise with the walk. Solved
/// directly by the Thomas algorithm in O(n). `scratch` is resized as needed.
pub fn smooth_field(d: &[f64], k: f64, out: &mut Vec<f64>, scratch: &mut Vec<f64>) {
    let n = d.len();
    out.clear();
    out.resize(n, 0.0);
    scratch.clear();
    scratch.resize(n, 0.0);
    if n == 0 {
        return;
    }
    if n == 1 || k == 0.0 {
        out.copy_from_slice(d);
        return;
    }
    let off = -k / 2.0;
    // diagonal: 1 + k inside, 1 + k/2 at the free ends (the mirrored neighbour folds in)
    let diag = |t: usize| {
        if t == 0 || t == n - 1 {
            1.0 + k / 2.0
        } else {
            1.0 + k
        }
    };
    // forward sweep: c' in scratch, d' in out
    let mut denom = diag(0);
    scratch[0] = off / denom;
    out[0] = d[0] / denom;
    for t in 1..n {
        denom = diag(t) - off * scratch[t - 1];
        scratch[t] = off / denom;
        out[t] = (d[t] - off * out[t - 1]) / denom;
    }
    for t in (0..n - 1).rev() {
        out[t] -= scratch[t] * out[t + 1];
    }
}

/// Limits the second differences of `x` (a joint trajectory sampled every `dt`) to
/// `max_accel * dt^2` in magnitude: a forward pass moves each next sample onto the
/// limit where it is exceeded, then a backward pass moves each previous sample. After
/// the backward pass every second difference is within the limit (each backward step
/// fixes the constraint at t and only changes constraints still to be visited).
/// Returns the number of samples changed.
pub fn limit_acceleration(x: &mut [f64], max_accel: f64, dt: f64) -> usize {
    let n = x.len();
    if n < 3 {
        return 0;
    }
    let c = max_accel * dt * dt;
    let mut changed = 0;
    for t in 1..n - 1 {
        let dd = x[t + 1] - 2.0 * x[t] + x[t - 1];
        if dd.abs() > c {
            x[t + 1] = 2.0 * x[t] - x[t - 1] + c * dd.signum();
            changed += 1;
        }
    }
    for t in (1..n - 1).rev() {
        let dd = x[t + 1] - 2.0 * x[t] + x[t - 1];
        if dd.abs() > c {
            x[t - 1] = 2.0 * x[t] - x[t + 1] + c * dd.signum();
            changed += 1;
        }
    }
    changed
}

/// Hip-ankle distance of a leg with knee bend `bend` (0 = straight), m:
/// sqrt(L1^2 + L2^2 + 2 L1 L2 cos(bend)), the inverse of Eq. 20.
pub fn folded_length(model: &Model, side: Side, bend: f64) -> f64 {
    let leg = model.leg(side);
    let (l1, l2) = (leg.thigh, leg.shank);
    (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * bend.cos()).sqrt()
}

/// The waist z (upper solution) at which the `side` leg reaches `ankle` with knee bend
/// `bend`, the waist keeping its x, y (`waist_xy`) and attitude; `None` when the ankle
/// is horizontally farther from the hip than the folded leg length. With `bend = 0`
/// this is the highest waist the leg reaches (Eq. 21).
pub fn waist_z_for_knee_bend(
    model: &Model,
    side: Side,
    waist_xy: [f64; 2],
    waist_rotation: &UnitQuaternion<f64>,
    ankle: &Isometry3<f64>,
    bend: f64,
) -> Option<f64> {
    let hip = waist_rotation.transform_vector(&model.leg(side).hip_in_base);
    let a = ankle.translation.vector;
    let dx = waist_xy[0] + hip.x - a.x;
    let dy = waist_xy[1] + hip.y - a.y;
    let l = folded_length(model, side, bend);
    let vertical2 = l * l - dx * dx - dy * dy;
    (vertical2 >= 0.0).then(|| a.z + vertical2.sqrt() - hip.z)
}

// ---------------------------------------------------------------------------------
// The straight-leg plan: the hooks into the convergent calculation and the planner.
// ---------------------------------------------------------------------------------

pub use crate::gait::tuning::Envelope;

/// The downward acceleration bound of [`Envelope::Opening`], m/s^2. Near full reach a
/// leg with thigh L1 and shank L2 is c theta^2 shorter than L1 + L2, c = L1 L2 / (2
/// (L1 + L2)), so a waist `delta` below reach bends the knee theta = sqrt(delta / c).
/// Where the waist leaves the reach with vertical acceleration A (delta = delta_m + A
/// tau^2 / 2, delta_m = `TUNING.height_margin`) the knee's angular acceleration is A /
/// (2 c theta_m), theta_m = sqrt(delta_m / c). Keeping that within
/// `TUNING.knee_accel_share x knee_accel_limit` for the leg with the smallest c gives
/// `A = knee_accel_share x knee_accel_limit x 2 sqrt(c delta_m)` (hoap1 at 500
/// rad/s^2: 0.32 m/s^2), at most `TUNING.opening_accel_max_g` x g.
pub fn opening_accel_limit(model: &Model, knee_accel_limit: f64) -> f64 {
    let c = near_straight_coefficient(model);
    let knee_bound =
        TUNING.knee_accel_share * knee_accel_limit * 2.0 * (c * TUNING.height_margin).sqrt();
    knee_bound.min(TUNING.opening_accel_max_g * GRAVITY)
}

/// The smaller of the two legs' c = L1 L2 / (2 (L1 + L2)), m: near full reach a leg
/// with knee bend theta is c theta^2 shorter than L1 + L2.
pub fn near_straight_coefficient(model: &Model) -> f64 {
    Side::BOTH
        .iter()
        .map(|&side| {
            let leg = model.leg(side);
            leg.thigh * leg.shank / (2.0 * (leg.thigh + leg.shank))
        })
        .fold(f64::INFINITY, f64::min)
}

/// A stand-in for the knee index in tests of the search: `f(waist, stance reach z)`
/// (the waist pose and the highest waist z every stance leg reaches, Eq. 21).
pub type SyntheticIndex = fn(&Isometry3<f64>, f64) -> f64;

/// What the modified step 4 found at the last iteration (`height_search: index`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SearchReport {
    /// Largest per-sample step still acting, m (0 when stationary).
    pub step_max_m: f64,
    /// Share of samples (every one has a stance leg) at the Eq. 21 clamp: the waist
    /// within twice the height margin of the stance legs' reach.
    pub clamp_share: f64,
    /// DESIGN 1.4 stationarity.
    pub stationary: bool,
}

/// One sample's ground for the knee indexes: its support, the reference ZMP on the
/// ground (world, m) and how the feet share the load there.
struct IndexGround {
    support: Support,
    zmp: Vector3<f64>,
    sharing: LoadSharing,
}

/// The straight-leg extensions of the convergent calculation (DESIGN 1.4).
pub struct StraightLegHooks<'a> {
    /// Which stage of the straight-leg plan the hooks serve.
    stage: HookStage,
    model: &'a Model,
    bodies: &'a BodySet,
    options: OptionsSpec,
    /// Per sample, what the knee indexes measure against (footsteps only, so formed
    /// once, not at each index evaluation).
    ground: Vec<IndexGround>,
    field_x: Vec<f64>,
    field_z: Vec<f64>,
    smoothed: Vec<f64>,
    scratch: Vec<f64>,
    knee: Vec<f64>,
    /// How the reach cap becomes the target height.
    envelope: Envelope,
    opening_scratch: HeightScratch,
    /// The bound of each sample's target at the last iteration (the cap less the
    /// lowering), COG terms, m, and its opening.
    bound: Vec<f64>,
    bound_envelope: Vec<f64>,
    /// COG rise per waist rise, the least-squares slope of the COG heights against
    /// the waist heights between the last two iterations (1 until measured).
    cog_per_waist: f64,
    /// Waist and COG heights of the last iteration, m (empty before the first).
    last_heights: Vec<(f64, f64)>,
    /// Samples whose waist the knee acceleration limit changed in the last pass.
    pub limited_samples: usize,
    /// `Some` for `height_search: index`, `None` for `reach`.
    search: Option<IndexSearch>,
    /// The height each sample asked for at the last iteration, COG terms, m.
    desired: Vec<f64>,
    /// The converged search's waist heights, m (knee shaping's input).
    searched_z: Vec<f64>,
    /// The smooth waist's limited root depth sigma per sample, sqrt(m) (empty until
    /// its stage's first iteration).
    root_depth: Vec<f64>,
    /// The smooth waist's surface of the last iteration, per sample the softmin width
    /// delta (m) and sigma (sqrt(m)): step 1 holds the waist on it as x and y move
    /// ([`LoopHooks::waist_z_on`]; empty until the stage's first iteration).
    surface: Vec<(f64, f64)>,
}

/// The stages of a straight-leg plan's convergent calculation (DESIGN 1.4): the
/// search, then knee shaping in one of two ways.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum HookStage {
    /// The waist height search (`index` or `reach`), with the stance knees'
    /// acceleration limit.
    Search,
    /// Knee shaping, first way: from the converged search the heights stay, every
    /// knee (stance and swing) is raised to a series within the acceleration and jerk
    /// bounds, the waist follows the raised knees in passes, and the first loop
    /// settles x and y on that.
    KneeLimiter,
    /// Knee shaping by the smooth waist: the waist in closed form from smooth series
    /// ([`StraightLegHooks::shape_waist`]), the blend between the two legs' reaches
    /// as wide as the given rule says; step 1 keeps the waist on that surface while
    /// it solves x and y ([`LoopHooks::waist_z_on`]), so the shaped height follows
    /// the legs' reaches within the pass instead of an iteration behind.
    SmoothWaist(Blend),
}

/// How wide the smooth waist's blend between the two legs' reaches is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Blend {
    /// Following the rate at which the reaches cross ([`blend_width`] with
    /// `TUNING.smooth_waist_blend_s` and `smooth_waist_floor`): the knees bend only
    /// where a fast crossing needs it, so the stance knees keep their straight spells.
    Following,
    /// `TUNING.smooth_waist_softness` everywhere: wider where the reaches stay close,
    /// for plans whose crossings the first rule leaves too sharp.
    Constant,
}

impl HookStage {
    fn is_shaping(self) -> bool {
        self != HookStage::Search
    }
}

/// State of the index search (the modified step 4 made to converge, DESIGN 1.4):
/// per-sample Rprop step sizes, the sign of each sample's last field and what the
/// last iteration found.
struct IndexSearch {
    /// Per-sample step, m: the radius of the Delta P_min circle and the size of the
    /// field there (times delta_h / r where -Delta H acts). Starts at `circle_radius`.
    step: Vec<f64>,
    /// Last nonzero sign of each sample's field (-1, 1; 0 before any or after a flip).
    sign: Vec<i8>,
    /// Whether the reach cap held each sample at the last iteration: its height is at
    /// the cap's own envelope (the opening of the bound), or the envelope lowered it,
    /// by less than the sample's step, where the field wanted it up or it was held
    /// already. Such a sample is held at its bound at the next iteration. (A sample
    /// that only the closing raised, or that the opening lowered on its way down or
    /// by more than its step, is not capped: the field sets it.)
    capped: Vec<bool>,
    /// The field's sign before Rprop at the last iteration (0: the current point is
    /// the best on the circle, or nothing acts).
    raw: Vec<i8>,
    /// Whether -Delta H acted at each sample at the last iteration.
    lowered: Vec<bool>,
    /// Whether the closing undid the field's descent at each sample at the last
    /// iteration: the field lowered the sample and the closing, whose curvature bound
    /// forbids that dip, raised it back above the field's target.
    undone: Vec<bool>,
    /// Whether the reach cap or the lowered ceiling holds each sample at this
    /// iteration (not probed; the target is the bound).
    held: Vec<bool>,
    /// Whether -Delta H would act at each sample (held, |e_zmp| > e_th, depth left),
    /// gate or not: what stationarity checks.
    wants_lower: Vec<bool>,
    /// Accumulated -Delta H per sample (COG terms, m), before the Eq. 19 smoothing.
    low: Vec<f64>,
    /// |e_zmp| of each sample when -Delta H last acted there, m (infinite before).
    error_at_lowering: Vec<f64>,
    /// Where a lowering did not bring |e_zmp| down by `TUNING.lowering_progress`
    /// (an error that a lower waist does not reduce): -Delta H acts there no more.
    lowering_spent: Vec<bool>,
    /// `low` smoothed by Eq. 19 with `TUNING.lowering_smoothing x k`: how far the
    /// ceiling is below the reach cap.
    low_smoothed: Vec<f64>,
    /// Whether -Delta H may act at this iteration (the x/y loop has settled).
    gate_open: bool,
    /// Samples at the Eq. 21 clamp at this iteration (the waist within twice the
    /// height margin of the stance legs' reach).
    clamped: usize,
    /// Replaces the knee index (tests).
    synthetic: Option<SyntheticIndex>,
    /// What the last iteration found. Once it is stationary it stays so: the heights
    /// stay as they are and the loop settles x and y on them
    /// ([`LoopHooks::adjust_correction`] no longer runs the search).
    report: SearchReport,
}

/// One evaluated posture: COG and per-leg knee (point, axis) and lower-leg bodies.
struct Posture {
    cog: Vector3<f64>,
    knee: [(Vector3<f64>, Vector3<f64>); 2],
    lower: [[(f64, Vector3<f64>); 3]; 2],
    /// Whether the Eq. 21 clamp straightened each knee (read by the tests).
    #[cfg_attr(not(test), allow(dead_code))]
    straight: [bool; 2],
}

impl<'a> StraightLegHooks<'a> {
    pub fn new(
        model: &'a Model,
        bodies: &'a BodySet,
        inputs: &LoopInputs,
        options: &OptionsSpec,
    ) -> Self {
        let ground = (0..inputs.feet.len())
            .map(|t| {
                let soles = inputs.feet[t].map(|f| sole_centre(model, &f));
                let [x, y] = inputs.zmp_ref[t];
                let zmp = Vector3::new(x, y, support_ground_z(inputs.support[t], &soles));
                IndexGround {
                    support: inputs.support[t],
                    zmp,
                    sharing: load_sharing(inputs.support[t], &soles, &zmp),
                }
            })
            .collect();
        StraightLegHooks {
            stage: HookStage::Search,
            model,
            bodies,
            options: options.clone(),
            ground,
            field_x: Vec::new(),
            field_z: Vec::new(),
            smoothed: Vec::new(),
            scratch: Vec::new(),
            knee: Vec::new(),
            envelope: TUNING.envelopes[TUNING.envelopes.len() - 1],
            opening_scratch: HeightScratch::default(),
            bound: Vec::new(),
            bound_envelope: Vec::new(),
            cog_per_waist: 1.0,
            last_heights: Vec::new(),
            limited_samples: 0,
            desired: Vec::new(),
            searched_z: Vec::new(),
            root_depth: Vec::new(),
            surface: Vec::new(),
            search: (options.height_search == Some(HeightSearch::Index)).then(|| IndexSearch {
                step: vec![options.circle_radius.unwrap_or(0.0); inputs.len()],
                sign: vec![0; inputs.len()],
                capped: vec![false; inputs.len()],
                raw: vec![0; inputs.len()],
                lowered: vec![false; inputs.len()],
                undone: vec![false; inputs.len()],
                held: vec![false; inputs.len()],
                wants_lower: vec![false; inputs.len()],
                low: vec![0.0; inputs.len()],
                error_at_lowering: vec![f64::INFINITY; inputs.len()],
                lowering_spent: vec![false; inputs.len()],
                low_smoothed: vec![0.0; inputs.len()],
                gate_open: false,
                clamped: 0,
                synthetic: None,
                report: SearchReport::default(),
            }),
        }
    }

    /// The highest waist z at sample `t` (waist x, y and attitude kept) that each
    /// leg, `[left, right]`, reaches (Eq. 21), m; `None` for a leg whose ankle is
    /// beyond its reach horizontally.
    fn leg_reaches(&self, inputs: &LoopInputs, t: usize, w: &Vector3<f64>) -> [Option<f64>; 2] {
        Side::BOTH.map(|side| {
            max_waist_z(
                self.model,
                side,
                [w.x, w.y],
                &inputs.waist_rot[t],
                &inputs.feet[t][side.index()],
            )
        })
    }

    /// The highest waist z at sample `t` (waist x, y and attitude kept) that every
    /// leg reaches (Eq. 21), or every stance leg with `stance_only`, m; infinite when
    /// none is given.
    fn reach_z(&self, inputs: &LoopInputs, t: usize, w: &Vector3<f64>, stance_only: bool) -> f64 {
        let reaches = self.leg_reaches(inputs, t, w);
        Side::BOTH
            .iter()
            .filter(|&&side| !stance_only || inputs.support[t].is_stance(side))
            .filter_map(|&side| reaches[side.index()])
            .fold(f64::INFINITY, f64::min)
    }

    /// The modified step 4's raw field at every sample (DESIGN 1.4), made to converge:
    /// `field_x`, `field_z` (m) before the Eq. 19 smoothing, and the accumulated
    /// -Delta H (`IndexSearch::low`).
    ///
    /// - Where a stance knee is bent and no bound holds the sample, Delta P_min on the
    ///   circle of the sample's step (probes above every leg's reach take the Eq. 21
    ///   clamp: the waist at the highest z every leg reaches less the height margin).
    ///   A sample's step grows by `rprop_grow` while the sign of its z field holds
    ///   (unless the closing undid its last descent, where it stays: hoap1's default
    ///   request at `zmp_sweep` 0.0272 to 0.03 m cycled with a period of about 6
    ///   iterations and fell back to the reach ladder) and shrinks by `rprop_shrink`
    ///   where it flips, that iteration's move then skipped (iRprop-), and once where
    ///   it comes to rest after moving; the steps stay within [`rprop_min_step`,
    ///   `rprop_max_step`] x L. Points within
    ///   `circle_tie_slope` x step / L of the best count as ties, which go to the
    ///   highest point ([`circle_search`]).
    /// - Where the reach cap (Eq. 21, or its envelope) or the lowered ceiling holds
    ///   the sample, no probe: the target is the bound. There, once the x/y first
    ///   loop has settled (its sum |e_g| below `lowering_gate` x tolerance) and
    ///   |e_zmp| > e_th, -Delta H adds to the sample's lowering depth, which the
    ///   caller smooths by Eq. 19 with a large k (`lowering_smoothing`) and takes off
    ///   the cap: a smooth dent whose z'' (Eq. 7's g + z'') stays small, not a
    ///   one-sample notch. The depth only grows, so -Delta H cannot cycle against
    ///   the raise; it stops where the error is within e_th, at `lowering_max`, or
    ///   where the last lowering, once the x/y loop settled on it, did not bring the
    ///   error below `lowering_progress` times what it was (hoap1 at e_th 0.5 mm:
    ///   samples near the contact changes, whose error a lower waist does not
    ///   reduce, kept the search from ever being stationary).
    /// - Where a swing knee is straight, the swing leg's reach (every leg's counts,
    ///   Eq. 21) holds the sample: as above, no probe, and -Delta H only where
    ///   |e_zmp| > e_th.
    fn index_field(&mut self, inputs: &LoopInputs, state: &LoopState) {
        let n = state.len();
        let Some(mut search) = self.search.take() else {
            return;
        };
        let o = &self.options;
        let delta_h = o.delta_h.unwrap_or(0.0);
        let e_th = o.zmp_error_threshold.unwrap_or(f64::INFINITY);
        let which = o.index.unwrap_or_default();
        let scale = self.model.leg_scale();
        let (min_step, max_step) = (TUNING.rprop_min_step * scale, TUNING.rprop_max_step * scale);
        let low_max = TUNING.lowering_max * scale;
        let margin = TUNING.height_margin;
        // The x/y first loop's correction of this iteration (z is 0 here).
        let xy_sum: f64 = state
            .correction
            .iter()
            .map(|c| c[0].abs() + c[1].abs())
            .sum();
        search.gate_open = xy_sum < TUNING.lowering_gate * o.tolerance;
        let x_weight = TUNING.delta_p_x_weight;
        search.clamped = 0;
        for t in 0..n {
            let support = inputs.support[t];
            let straight = state.knee_straight[t];
            let w = state.waist[t].translation.vector;
            let stance_reach = self.reach_z(inputs, t, &w, true);
            let all_reach = self.reach_z(inputs, t, &w, false);
            // The swing leg's reach bounds the waist too (Eq. 21, every leg): a
            // straight swing knee is the cap holding the sample.
            let swing_straight = Side::BOTH
                .iter()
                .any(|&s| !support.is_stance(s) && straight[s.index()]);
            let clamped = w.z >= stance_reach - 2.0 * margin;
            search.clamped += usize::from(clamped);
            let held = search.capped[t] || clamped || swing_straight;
            let step = search.step[t];
            let (mut dx, mut raw): (f64, i8) = (0.0, 0);
            search.held[t] = held;
            let e = state.e_zmp[t][0].hypot(state.e_zmp[t][1]);
            let mut wants =
                held && e > e_th && search.low[t] < low_max && !search.lowering_spent[t];
            search.lowered[t] = false;
            if wants && search.gate_open {
                // Each lowering is judged once the x/y loop has settled on it (the
                // gate is open again): one that did not reduce the error is the last.
                if e > TUNING.lowering_progress * search.error_at_lowering[t] {
                    search.lowering_spent[t] = true;
                    wants = false;
                } else {
                    search.low[t] = (search.low[t] + delta_h).min(low_max);
                    search.error_at_lowering[t] = e;
                    search.lowered[t] = true;
                }
            }
            search.wants_lower[t] = wants;
            if !held {
                let waist = state.waist[t];
                let frames = &state.leg_frames[t];
                let seed = state.q_leg[t];
                let top = all_reach - margin;
                let synthetic = search.synthetic;
                // (the index moves by about its slope x step / L between points)
                let tie = TUNING.circle_tie_slope * step / scale;
                let (bx, bz) = circle_search(step, tie, |dx, dz| {
                    let mut p = waist;
                    p.translation.vector += Vector3::new(dx, 0.0, dz);
                    // Eq. 21: above every leg's reach the waist takes the clamp.
                    let reach = if dx == 0.0 {
                        top
                    } else {
                        self.reach_z(inputs, t, &p.translation.vector, false) - margin
                    };
                    if dz > 0.0 {
                        p.translation.vector.z = p.translation.vector.z.min(reach);
                    }
                    if let Some(f) = synthetic {
                        return Some(f(&p, stance_reach));
                    }
                    // The centre is the posture the loop solved (no IK).
                    let posture = if dx == 0.0 && dz == 0.0 {
                        self.solved_posture(state, t)
                    } else {
                        self.posture(&p, frames, &seed).ok()?
                    };
                    self.index(which, &posture, t)
                });
                dx = bx;
                raw = if bz > 0.0 {
                    1
                } else if bz < 0.0 {
                    -1
                } else {
                    0
                };
            }
            // Rprop (iRprop-): grow while the sign holds, shrink and skip a move where
            // it flips. `sign` is the last nonzero sign (a sample that rests in
            // between keeps it), reset after a flip so the next move counts afresh.
            let last = search.sign[t];
            let mut applied = raw;
            let mut new_step = step;
            let mut memory = if raw != 0 { raw } else { last };
            if raw != 0 && last != 0 {
                if raw == last {
                    // Where the closing undid the last descent the sample did not move
                    // by its step, so the step does not grow (a growing push against
                    // the curvature bound deepens the dip of its free neighbours a
                    // little each iteration until the field flips, and round again).
                    if !search.undone[t] {
                        new_step = (step * TUNING.rprop_grow).min(max_step);
                    }
                } else {
                    new_step = (step * TUNING.rprop_shrink).max(min_step);
                    applied = 0;
                    memory = 0;
                }
            }
            // A sample that comes to rest after moving has the best point of its
            // circle at its centre, so the index's minimum (or the highest of its
            // ties) lies within the circle: its step halves once, as at a flip, and the
            // rest point is then within about (1 + tie slope) / 2 of that step.
            if !held && raw == 0 && last != 0 {
                new_step = (step * TUNING.rprop_shrink).max(min_step);
                memory = 0;
            }
            search.raw[t] = raw;
            search.sign[t] = memory;
            search.step[t] = new_step;
            self.field_z[t] = f64::from(applied) * step;
            self.field_x[t] = if applied != 0 { dx * x_weight } else { 0.0 };
        }
        self.search = Some(search);
    }

    /// What the index search found at the last iteration (`None` for `reach`).
    pub fn search_report(&self) -> Option<SearchReport> {
        self.search.as_ref().map(|s| s.report)
    }

    fn posture(
        &self,
        waist: &Isometry3<f64>,
        frames: &[LegFrame; 2],
        seed: &[[f64; 6]; 2],
    ) -> Result<Posture, PlanError> {
        let bs = self.bodies;
        let b0 = &bs.bodies[0];
        let mut moment = b0.mass * waist.transform_point(&b0.com.into()).coords;
        let mut knee = [(Vector3::zeros(), Vector3::zeros()); 2];
        let mut lower = [[(0.0, Vector3::zeros()); 3]; 2];
        let mut straight = [false; 2];
        let mut carriers = [Isometry3::identity(); 6];
        for side in Side::BOTH {
            let s = side.index();
            // (a numeric leg's probe solution is not kept: the seed stays)
            let sol = solve_leg_framed(self.model, side, &frames[s], waist, &mut seed[s].clone())?;
            straight[s] = sol.knee_straight;
            bs.leg_poses_trig(side, waist, &sol.trig, &mut carriers);
            for k in 0..6 {
                let body = &bs.bodies[1 + 6 * s + k];
                let c = carriers[k].transform_point(&body.com.into()).coords;
                moment += body.mass * c;
                if k >= 3 {
                    lower[s][k - 3] = (body.mass, c);
                }
            }
            knee[s] = (
                carriers[3].translation.vector,
                carriers[3].rotation * bs.axis[s][3].into_inner(),
            );
        }
        Ok(Posture {
            cog: moment / bs.total_mass(),
            knee,
            lower,
            straight,
        })
    }

    /// The per-sample index of `options.index` for a posture (stance legs weighted by
    /// their load share with the ZMP at the reference). KTI quasi-statically.
    fn index(&self, which: KneeIndex, p: &Posture, t: usize) -> Option<f64> {
        let IndexGround {
            support,
            zmp,
            sharing,
        } = &self.ground[t];
        let mut v = [None; 2];
        for side in Side::BOTH {
            if !support.is_stance(side) {
                continue;
            }
            let s = side.index();
            let (k, a) = &p.knee[s];
            let len = self.model.leg(side).length();
            v[s] = match which {
                KneeIndex::Ksi => Some(ksi_from_axis(k, a, &p.cog, zmp, &sharing.cop[s], len)),
                KneeIndex::Kti => kti_quasi_static_from_axis(
                    k,
                    a,
                    p.lower[s],
                    self.bodies.total_mass(),
                    &p.cog,
                    zmp,
                    &sharing.cop[s],
                    sharing.share[s],
                    len,
                ),
            };
        }
        weighted_by_share(v, sharing.share)
    }

    /// The posture of sample `t` as the loop last solved it, read from its body poses
    /// (no IK): the same [`Posture`] that [`Self::posture`] computes from the waist
    /// and joints. A body's frame origin is its world COM minus its rotated local COM.
    fn solved_posture(&self, state: &LoopState, t: usize) -> Posture {
        let bs = self.bodies;
        let poses = &state.poses[t * NBODIES..(t + 1) * NBODIES];
        let mut knee = [(Vector3::zeros(), Vector3::zeros()); 2];
        let mut lower = [[(0.0, Vector3::zeros()); 3]; 2];
        for s in 0..2 {
            for k in 3..6 {
                let b = 1 + 6 * s + k;
                lower[s][k - 3] = (bs.bodies[b].mass, poses[b].com);
            }
            let shank = &poses[1 + 6 * s + 3];
            knee[s] = (
                shank.com - shank.rot * bs.bodies[1 + 6 * s + 3].com,
                shank.rot * bs.axis[s][3].into_inner(),
            );
        }
        Posture {
            cog: Vector3::from(state.cog[t]),
            knee,
            lower,
            straight: state.knee_straight[t],
        }
    }

    /// Means of KSI and quasi-static KTI over the samples of `state`.
    pub fn means(&self, state: &LoopState) -> (Option<f64>, Option<f64>) {
        let mut sums = [0.0; 2];
        let mut counts = [0usize; 2];
        for t in 0..state.len() {
            let p = self.solved_posture(state, t);
            for (i, which) in [KneeIndex::Ksi, KneeIndex::Kti].into_iter().enumerate() {
                if let Some(v) = self.index(which, &p, t) {
                    sums[i] += v;
                    counts[i] += 1;
                }
            }
        }
        let mean = |i: usize| (counts[i] > 0).then(|| sums[i] / counts[i] as f64);
        (mean(0), mean(1))
    }
}

impl StraightLegHooks<'_> {
    /// The COG rise per waist rise (`cog_per_waist`): the least-squares slope of the
    /// COG heights against the waist heights between the last iteration and this one,
    /// within `TUNING.cog_per_waist_range`; keeps this iteration's heights for the
    /// next.
    fn measure_cog_per_waist(&mut self, state: &LoopState) {
        let n = state.len();
        if self.last_heights.len() == n {
            let (mut num, mut den) = (0.0, 0.0);
            for t in 0..n {
                let (w0, c0) = self.last_heights[t];
                let dw = state.waist[t].translation.vector.z - w0;
                num += (state.cog[t][2] - c0) * dw;
                den += dw * dw;
            }
            if den > n as f64 * 1e-12 {
                let (lo, hi) = TUNING.cog_per_waist_range;
                self.cog_per_waist = (num / den).clamp(lo, hi);
            }
        }
        self.last_heights.clear();
        self.last_heights
            .extend((0..n).map(|t| (state.waist[t].translation.vector.z, state.cog[t][2])));
    }

    /// `self.smoothed` = `self.envelope` of the target heights in `self.field_x`
    /// (below the bound, see [`Envelope`]); `dt` is the sample period, s.
    fn apply_envelope(&mut self, dt: f64) {
        match self.envelope {
            Envelope::Opening => {
                let accel = opening_accel_limit(self.model, self.options.knee_accel_limit);
                // per sample^2: the parabola -a s^2 has acceleration -2 a / dt^2
                let a = accel * dt * dt / 2.0;
                opening(&mut self.field_x, a, &mut self.opening_scratch);
                let close = TUNING.closing_share;
                if self.search.is_some() && close > 0.0 {
                    // The field's dips below the bound get the same curvature bound
                    // upwards (a closing, never above the bound's own envelope), then
                    // the opening again: where the field, not the cap, sets the
                    // height, z'' is bounded both ways.
                    self.bound_envelope.clear();
                    self.bound_envelope.extend_from_slice(&self.bound);
                    opening(&mut self.bound_envelope, a, &mut self.opening_scratch);
                    closing(&mut self.field_x, a * close, &mut self.opening_scratch);
                    for (v, b) in self.field_x.iter_mut().zip(&self.bound_envelope) {
                        *v = v.min(*b);
                    }
                    opening(&mut self.field_x, a, &mut self.opening_scratch);
                }
                self.smoothed.clear();
                self.smoothed.extend_from_slice(&self.field_x);
            }
            Envelope::RunningMin(half_width) => smooth_lower_envelope(
                &self.field_x,
                half_width,
                &mut self.smoothed,
                &mut self.scratch,
            ),
        }
    }

    /// The index search's report of this iteration (`SearchReport`), and which
    /// samples the cap or its envelope held.
    fn report_search(&mut self) {
        let n = self.smoothed.len();
        if let Some(search) = self.search.as_mut() {
            // Stationary (DESIGN 1.4) at every sample: the current point is the best
            // on the circle of the sample's step (ties within `TUNING.circle_tie_slope`
            // going to the highest point), or the step is the smallest, or the
            // height's bounds undo the field's step (the cap or the opening lowers a
            // sample the field would raise, the closing raises one it would lower:
            // the bounded curvature of z holds it); and -Delta H acts nowhere (where
            // it acted the ZMP error was above e_th).
            let min_step = TUNING.rprop_min_step * self.model.leg_scale();
            let (mut step_max, mut stationary) = (0.0f64, true);
            for t in 0..n {
                let bound = self.bound_envelope.get(t).unwrap_or(&self.bound[t]);
                let raised = self.smoothed[t] > self.desired[t] + 1e-9;
                let lowered = self.smoothed[t] < self.desired[t] - 1e-9;
                // (a held sample that the opening took more than its step below the
                // bound is free again: the field can act there)
                let near_bound = self.smoothed[t] >= bound - search.step[t];
                search.capped[t] = self.smoothed[t] >= bound - 1e-9
                    || (lowered && (search.raw[t] > 0 || search.held[t]) && near_bound);
                // (at the smallest step a sample whose field still flips moves by less
                // than the loop's waist tolerance: at rest, `TUNING.rprop_min_step`)
                search.undone[t] = search.raw[t] < 0 && raised;
                let at_smallest_step = search.step[t] <= min_step * (1.0 + 1e-9);
                let at_rest = (search.raw[t] == 0
                    || at_smallest_step
                    || (search.raw[t] > 0 && lowered)
                    || (search.raw[t] < 0 && raised))
                    && !search.wants_lower[t];
                if !at_rest {
                    stationary = false;
                    step_max = step_max.max(search.step[t]);
                }
            }
            search.report = SearchReport {
                step_max_m: step_max,
                clamp_share: search.clamped as f64 / n.max(1) as f64,
                stationary,
            };
        }
    }

    /// One pass of the knee limits (DESIGN 1.4) over both legs. Returns, per sample,
    /// the waist height the limited knees ask for (infinite where none changed): the
    /// lowest over the legs.
    /// - Search stage: each knee's bend series is limited in acceleration
    ///   ([`limit_acceleration`], forward then backward); where a stance knee changed
    ///   the waist takes the height of its limited bend.
    /// - Knee shaping: each knee's series, stance and swing, is raised (more bent,
    ///   never less) to a series within the acceleration and jerk bounds
    ///   ([`raise_to_bounds`]); the swing foot keeps its planned path, so the waist
    ///   comes down to give the swing leg its limited bend too.
    fn knee_waist_targets(
        &mut self,
        model: &Model,
        inputs: &LoopInputs,
        state: &LoopState,
    ) -> Vec<f64> {
        let n = state.len();
        let bounds = SeriesBounds {
            accel: self.options.knee_accel_limit,
            jerk: self.options.knee_jerk_limit,
            dt: inputs.dt,
        };
        let free = vec![false; n];
        let mut target_z = vec![f64::INFINITY; n];
        for side in Side::BOTH {
            let s = side.index();
            let sign = model.leg(side).axis_sign[3];
            let original: Vec<f64> = state.q_leg.iter().map(|q| q[s][3] * sign).collect();
            let limited = match self.stage {
                HookStage::Search => {
                    self.knee.clear();
                    self.knee.extend_from_slice(&original);
                    limit_acceleration(&mut self.knee, bounds.accel, inputs.dt)
                }
                HookStage::KneeLimiter | HookStage::SmoothWaist(_) => {
                    raise_to_bounds(&original, &free, bounds, &mut self.knee).changed
                }
            };
            if limited == 0 {
                continue;
            }
            let stance_only = self.stage == HookStage::Search;
            for t in 0..n {
                let bend = self.knee[t].max(0.0);
                if (stance_only && !inputs.support[t].is_stance(side))
                    || (bend - original[t]).abs() < 1e-9
                {
                    continue;
                }
                let w = state.waist[t].translation.vector;
                if let Some(z) = waist_z_for_knee_bend(
                    model,
                    side,
                    [w.x, w.y],
                    &inputs.waist_rot[t],
                    &inputs.feet[t][s],
                    bend,
                ) {
                    target_z[t] = target_z[t].min(z);
                }
            }
        }
        target_z
    }

    /// Knee shaping (DESIGN 1.4): the waist height of every sample in closed form
    /// from smooth series, so that both knees are smooth (no ping-pong between legs).
    ///
    /// Near straight a leg's knee bend b and its slack s (the waist's distance below
    /// the highest z that leg reaches, R, Eq. 21) are tied by s ~ c b^2, c = L1 L2 /
    /// (2 (L1 + L2)): b ~ sqrt(s / c). So b is smooth where s is a smooth square. The
    /// waist is z = softmin_delta(R_left, R_right) - sigma^2:
    /// - softmin_delta(a, b) = min - delta ln(1 + exp(-|a - b| / delta)) makes each
    ///   leg's slack delta ln(1 + exp(x)) for a smooth x, whose square root is smooth:
    ///   where the two legs' reaches cross (the swing leg reaching forward), both knees
    ///   bend a little and neither snaps onto straight;
    /// - sigma is the square root of the search's depth below min(R_left, R_right),
    ///   raised to a series within the knee bounds times sqrt(c): where the search
    ///   dips, the knees bend and straighten again with bounded acceleration and jerk.
    fn shape_waist(
        &mut self,
        model: &Model,
        inputs: &LoopInputs,
        state: &mut LoopState,
        blend: Blend,
    ) -> Result<(), PlanError> {
        let n = state.len();
        let c = near_straight_coefficient(model);
        let share = TUNING.smooth_waist_bound_share;
        let bounds = SeriesBounds {
            accel: self.options.knee_accel_limit * c.sqrt() * share,
            jerk: self.options.knee_jerk_limit * c.sqrt() * share,
            dt: inputs.dt,
        };
        let mut caps = Vec::with_capacity(n);
        let mut root = Vec::with_capacity(n);
        for t in 0..n {
            let cap = self.leg_reaches(inputs, t, &state.waist[t].translation.vector);
            let lowest = cap[0]
                .unwrap_or(f64::INFINITY)
                .min(cap[1].unwrap_or(f64::INFINITY));
            root.push((lowest - self.searched_z[t]).max(0.0).sqrt());
            caps.push(cap);
        }
        // The limited root depth: at the stage's first iteration from a smooth upper
        // envelope of the root (the limiter alone takes thousands of sweeps to lift a
        // square root's cusp), then from the last iteration's as x and y settle.
        let free = vec![false; n];
        let start = if self.root_depth.len() == n {
            std::mem::take(&mut self.root_depth)
        } else {
            let h = (TUNING.smooth_waist_envelope_s / inputs.dt).round() as usize;
            let negated: Vec<f64> = root.iter().map(|r| -r).collect();
            let (mut lower, mut scratch) = (Vec::new(), Vec::new());
            smooth_lower_envelope(&negated, h.max(1), &mut lower, &mut scratch);
            lower.iter().map(|v| -v).collect()
        };
        limit_series(&start, &root, &free, bounds, &mut self.root_depth);
        let sigma = &self.root_depth;
        let gap: Vec<f64> = caps
            .iter()
            .map(|c| match c {
                [Some(a), Some(b)] => a - b,
                _ => 0.0,
            })
            .collect();
        let scale = model.leg_scale();
        let width = match blend {
            Blend::Following => blend_width(
                &gap,
                inputs.dt,
                TUNING.smooth_waist_blend_s,
                TUNING.smooth_waist_floor * scale,
            ),
            Blend::Constant => vec![TUNING.smooth_waist_softness * scale; n],
        };
        for t in 0..n {
            let Some(z) = surface_z(caps[t], width[t], sigma[t]) else {
                continue;
            };
            self.move_waist_z(model, inputs, state, t, z)?;
        }
        self.surface.clear();
        self.surface
            .extend(width.iter().zip(sigma).map(|(&d, &s)| (d, s)));
        refresh_bodies(self.bodies, state);
        for t in 0..n {
            state.cog_target[t][2] = state.cog[t][2];
        }
        Ok(())
    }

    /// Moves the waist of sample `t` to height `z` (never above what every leg
    /// reaches, Eq. 21; in the search stage, what every stance leg reaches) and solves
    /// both legs there. Returns whether it moved.
    fn move_waist_z(
        &self,
        model: &Model,
        inputs: &LoopInputs,
        state: &mut LoopState,
        t: usize,
        z: f64,
    ) -> Result<bool, PlanError> {
        let mut w = state.waist[t].translation.vector;
        let stance_only = self.stage == HookStage::Search;
        let z = z.min(self.reach_z(inputs, t, &w, stance_only));
        if (z - w.z).abs() < 1e-12 {
            return Ok(false);
        }
        w.z = z;
        let waist = Isometry3::from_parts(Translation3::from(w), inputs.waist_rot[t]);
        for side in Side::BOTH {
            let s = side.index();
            let frame = &state.leg_frames[t][s];
            let sol = solve_leg_framed(model, side, frame, &waist, &mut state.q_leg[t][s])?;
            state.set_leg_trig(model, t, side, sol.trig);
            state.knee_straight[t][s] = sol.knee_straight;
            state.hip_ankle[t][s] = sol.hip_ankle_distance;
        }
        state.waist[t] = waist;
        Ok(true)
    }
}

impl LoopHooks for StraightLegHooks<'_> {
    /// The knee limits (DESIGN 1.4). In the search stage and the knee limiter's,
    /// passes of [`StraightLegHooks::knee_waist_targets`] (3 in the search,
    /// `TUNING.knee_limiter_passes` in the limiter): where a limited knee asks for
    /// another waist height the waist takes it and the legs are solved again (a moved
    /// waist bends the other knee too, hence the passes); the COG of that posture
    /// becomes the target's height. In the smooth waist's stage, one
    /// [`StraightLegHooks::shape_waist`].
    fn after_kinematics(
        &mut self,
        model: &Model,
        inputs: &LoopInputs,
        state: &mut LoopState,
    ) -> Result<bool, PlanError> {
        let n = state.len();
        let passes = match self.stage {
            HookStage::Search => 3,
            HookStage::KneeLimiter => TUNING.knee_limiter_passes,
            HookStage::SmoothWaist(blend) => {
                self.shape_waist(model, inputs, state, blend)?;
                return Ok(false);
            }
        };
        let mut changed = vec![false; n];
        for _pass in 0..passes {
            let target_z = self.knee_waist_targets(model, inputs, state);
            let mut pass_changed = false;
            for t in 0..n {
                if target_z[t].is_finite()
                    && self.move_waist_z(model, inputs, state, t, target_z[t])?
                {
                    changed[t] = true;
                    pass_changed = true;
                }
            }
            if !pass_changed {
                break;
            }
        }
        self.limited_samples = changed.iter().filter(|&&c| c).count();
        if self.limited_samples > 0 {
            refresh_bodies(self.bodies, state);
            for t in 0..n {
                if changed[t] {
                    state.cog_target[t][2] = state.cog[t][2];
                }
            }
        }
        Ok(false)
    }

    /// The modified step 4 (DESIGN 1.4): the target field d^t (Delta P_min where a
    /// stance knee is bent, -Delta H where every stance knee is straight and the ZMP
    /// error exceeds e_th), smoothed by Eq. 19 and added to the correction.
    fn adjust_correction(
        &mut self,
        _model: &Model,
        inputs: &LoopInputs,
        state: &mut LoopState,
    ) -> Result<(), PlanError> {
        if self.stage.is_shaping() || self.search.as_ref().is_some_and(|s| s.report.stationary) {
            // The heights are the search's (reshaped only by the knee limits when
            // shaping); the first loop corrects x and y. A stationary search keeps its
            // heights: without that, samples that the opening lowered just past a
            // touch-down creep by about 1 um an iteration on hoap1, and a tight
            // `tolerance` of 2e-5 never converges.
            return Ok(());
        }
        let n = state.len();
        self.field_x.clear();
        self.field_x.resize(n, 0.0);
        self.field_z.clear();
        self.field_z.resize(n, 0.0);
        self.index_field(inputs, state);
        let index_search = self.search.is_some();
        let k = self.options.height_smoothing_k.unwrap_or(0.0);
        if index_search {
            smooth_field(&self.field_z, k, &mut self.smoothed, &mut self.scratch);
            for t in 0..n {
                state.correction[t][2] += self.smoothed[t];
            }
        }
        if index_search {
            smooth_field(&self.field_x, k, &mut self.smoothed, &mut self.scratch);
            for t in 0..n {
                state.correction[t][0] += self.smoothed[t];
            }
        }
        // The ceiling: the cap less the accumulated -Delta H, smoothed by Eq. 19 with
        // a large k so the dent has small z''.
        if let Some(search) = self.search.as_mut() {
            let k_low = TUNING.lowering_smoothing * k;
            smooth_field(
                &search.low,
                k_low,
                &mut search.low_smoothed,
                &mut self.scratch,
            );
        }
        // Keep the new COG height within what every leg (the swing leg too, whose
        // foot moves smoothly, unlike the stance set) reaches: the waist's headroom
        // to its highest reach, times the COG rise per waist rise, is the COG's. The
        // new height is `self.envelope` of min(desired, cap) (see [`Envelope`]), so it
        // stays below the cap with bounded downward acceleration, and it moves at most
        // `max_height_step` x L per iteration (a trust region: the x/y first loop assumes
        // the height it was computed for).
        //
        // The COG rises less than the waist (the legs' links rise less): measure by
        // how much from the last two iterations, so that the headroom in COG terms
        // does not overshoot the reach.
        self.measure_cog_per_waist(state);
        self.field_x.clear();
        let mut desired_all = std::mem::take(&mut self.desired);
        desired_all.clear();
        self.bound.clear();
        for t in 0..n {
            let w = state.waist[t].translation.vector;
            let zmax = self.reach_z(inputs, t, &w, false);
            // The margin is the waist's (it sets the knee bend at the cap).
            let cap = state.cog[t][2] + self.cog_per_waist * (zmax - TUNING.height_margin - w.z);
            let (desired, cap) = match &self.search {
                // A held sample's target is its bound (the cap less the lowering).
                Some(search) => (
                    if search.held[t] {
                        f64::INFINITY
                    } else {
                        state.cog_target[t][2] + state.correction[t][2]
                    },
                    cap - search.low_smoothed[t],
                ),
                None => (cap, cap),
            };
            desired_all.push(desired);
            self.field_x.push(desired.min(cap));
            self.bound.push(cap);
        }
        self.desired = desired_all;
        self.apply_envelope(inputs.dt);
        let max_step = TUNING.max_height_step * self.model.leg_scale();
        self.report_search();
        for t in 0..n {
            let step = (self.smoothed[t] - state.cog_target[t][2]).clamp(-max_step, max_step);
            state.correction[t][2] = step;
        }
        Ok(())
    }

    /// In the smooth-waist stage, the surface [`Self::shape_waist`] put the waist on
    /// at the last iteration: x and y then move along it, so the legs' Eq. 21 reaches
    /// and the shaped height move with them in the same pass.
    fn waist_z_on(&self, inputs: &LoopInputs, t: usize, p: &Vector3<f64>) -> Option<f64> {
        if !matches!(self.stage, HookStage::SmoothWaist(_)) || self.surface.len() != inputs.len() {
            return None;
        }
        let (delta, sigma) = self.surface[t];
        surface_z(self.leg_reaches(inputs, t, p), delta, sigma)
    }

    /// In the search stage of `index`, the search's stationarity at this iteration:
    /// the loop converges only where the search is at rest (DESIGN 1.4).
    fn settled(&self) -> bool {
        match (&self.search, self.stage) {
            (Some(search), HookStage::Search) => search.report.stationary,
            _ => true,
        }
    }

    fn index_means(
        &mut self,
        _model: &Model,
        _inputs: &LoopInputs,
        state: &LoopState,
    ) -> (Option<f64>, Option<f64>) {
        self.means(state)
    }
}

/// A straight-leg plan with its constant-height baseline (DESIGN 1.4): the baseline is
/// planned first (the same plan `--method constant_height` gives), then the
/// straight-leg loop starts from its solved state with the stretched-knee IK, the knee
/// acceleration limit and the waist height of `options.height_search`: the index
/// search, then (or for `reach` at once) the entries of `TUNING.envelopes` until one
/// converges.
pub fn plan_straight_leg(
    model: &Model,
    spec: &PlanSpec,
    swing_path: SwingPath,
    progress: &mut ProgressFn,
) -> Result<PlanOutput, PlanError> {
    plan_straight_leg_with(model, spec, swing_path, progress, SearchProbe::default())
}

/// What tests of the height search change in a straight-leg plan.
#[derive(Clone, Copy, Debug, Default)]
pub struct SearchProbe {
    /// Replaces the knee index of the search.
    pub synthetic: Option<SyntheticIndex>,
    /// The plan is the search's: no knee shaping after it (`metrics.knee_shaped`
    /// false), so a test sees what the search alone did.
    pub skip_knee_shaping: bool,
}

/// [`plan_straight_leg`] with the search changed by `probe` (tests of the search).
pub fn plan_straight_leg_with(
    model: &Model,
    spec: &PlanSpec,
    swing_path: SwingPath,
    progress: &mut ProgressFn,
    probe: SearchProbe,
) -> Result<PlanOutput, PlanError> {
    let started = Instant::now();
    let baseline =
        plan_constant_height(model, spec, swing_path, Stage::Baseline, progress, started)?;
    let mut baseline_traj = baseline.trajectory;
    let mut baseline_metrics = baseline.metrics;
    add_dynamics(model, &mut baseline_traj, &mut baseline_metrics)?;

    let prepared = baseline.prepared;
    let cfg = LoopConfig {
        stretched_knee: true,
        waist_z_tolerance: Some(WAIST_Z_TOLERANCE),
        ..constant_height_config(spec, Stage::StraightLeg)
    };
    // Every iteration that runs, failed attempts included (metrics.iterations_run).
    let mut iterations_run = 0u32;
    // One convergent loop from the baseline's solved state: the index search
    // (`index`), or the reach cap through `envelope` (`index = false`).
    let mut attempt =
        |envelope: Envelope,
         index: bool,
         max_iterations: u32|
         -> Result<(Trajectory, Metrics, LoopOutcome, Option<SearchReport>), PlanError> {
            let cfg = LoopConfig {
                max_iterations,
                ..cfg.clone()
            };
            // From the baseline's solved state: its converged COG target is X_g^0, and
            // its waists and joints warm-start the first pass.
            let mut state = baseline.state.clone();
            state.newton_evaluations = 0;
            let mut hooks =
                StraightLegHooks::new(model, &prepared.bodies, &prepared.inputs, &spec.options);
            hooks.envelope = envelope;
            match hooks.search.as_mut() {
                Some(search) if index => search.synthetic = probe.synthetic,
                _ => hooks.search = None,
            }
            let mut counting = |p: &Progress| {
                iterations_run += 1;
                progress(p)
            };
            let mut outcome = run(
                model,
                &prepared.bodies,
                &prepared.inputs,
                &mut state,
                &cfg,
                &mut hooks,
                &mut counting,
            )?;
            let report = hooks.search_report();
            // Knee shaping from the converged search.
            let mut knee_shaped = false;
            let mut finished = None;
            if outcome.converged && !probe.skip_knee_shaping {
                let shaping = shape_knees(
                    model,
                    &prepared,
                    &spec.options,
                    &cfg,
                    &mut hooks,
                    &mut state,
                    &mut counting,
                )?;
                if let Some(shaped) = shaping.outcome {
                    outcome.append(shaped);
                    knee_shaped = true;
                }
                finished = Some(shaping.trajectory);
            }
            let (mut traj, offset) = match finished {
                Some(trajectory) => trajectory?,
                None => finish_trajectory(model, &prepared, &state, spec.options.ramp_s)?,
            };
            check_joint_limits(model, &traj)?;
            let mut metrics = kinematic_metrics(
                model,
                spec,
                &prepared.timeline,
                offset,
                &traj,
                &outcome,
                started.elapsed().as_secs_f64(),
            );
            metrics.knee_shaped = Some(knee_shaped);
            add_dynamics(model, &mut traj, &mut metrics)?;
            Ok((traj, metrics, outcome, report))
        };
    let envelopes = TUNING.envelopes;
    let close = cfg.max_iterations.min(TUNING.close_envelope_max_iterations);
    let mut result = None;
    // `index`: the search with the opening of the reach cap above it, with the
    // request's whole iteration budget (its loop converges only where the search is
    // stationary, and -Delta H may take more than the close envelopes' budget: hoap1's
    // default request at `zmp_error_threshold: 0.001` takes 41); where it fails, does
    // not converge or leaves a joint outside its limits, the reach ladder.
    if spec.options.height_search == Some(HeightSearch::Index) {
        match attempt(envelopes[0], true, cfg.max_iterations) {
            Ok(done) if done.2.converged => result = Some((done, "index".to_string())),
            Err(PlanError::Cancelled) => return Err(PlanError::Cancelled),
            // (a failed or unconverged search: the reach ladder below)
            Ok(_) | Err(_) => {}
        }
    }
    let fallback = spec.options.height_search == Some(HeightSearch::Index);
    // The reach ladder: the closest envelope first, a wider one where its loop fails,
    // does not converge or leaves a joint outside its limits. Cancellation ends it;
    // the last envelope's result stands whatever it is.
    let (&widest, closer) = envelopes.split_last().expect("at least one envelope");
    let label = |i: usize, e: Envelope| {
        if i == 0 && !fallback {
            "reach".to_string()
        } else {
            format!("reach:{}", e.name())
        }
    };
    if result.is_none() {
        for (i, &envelope) in closer.iter().enumerate() {
            match attempt(envelope, false, close) {
                Ok(done) if done.2.converged => {
                    result = Some((done, label(i, envelope)));
                    break;
                }
                Err(PlanError::Cancelled) => return Err(PlanError::Cancelled),
                Ok(_) | Err(_) => {}
            }
        }
    }
    let ((traj, mut metrics, outcome, report), made_by) = match result {
        Some(done) => done,
        None => (
            attempt(widest, false, cfg.max_iterations)?,
            label(envelopes.len() - 1, widest),
        ),
    };
    metrics.iterations_run = iterations_run;
    metrics.height_search = Some(made_by);
    if let Some(r) = report {
        metrics.height_step_max_m = Some(r.step_max_m);
        metrics.height_clamp_share = Some(r.clamp_share);
        metrics.height_stationary = Some(r.stationary);
    }
    metrics.baseline = Some(Box::new(baseline_metrics));
    metrics.compute_s = started.elapsed().as_secs_f64();
    Ok(PlanOutput {
        metrics,
        trajectory: traj,
        iterations: outcome.history,
        baseline: Some(BaselineOutput {
            trajectory: baseline_traj,
            iterations: baseline.outcome.history,
        }),
    })
}

/// Knee shaping (DESIGN 1.4) from a converged height search in `state`: the loop
/// runs again with `hooks` in each way of shaping until one converges with every knee
/// within its bounds ([`check_knee_bounds`]) and every joint within its limits, and,
/// but for the last way, keeps the search's straight spells per cycle (up to 2):
/// 1. the smooth waist with the blend following the crossings (the smoothest knees
///    and the least energy on hoap1, OP3 and TALOS);
/// 2. the knee limiter's passes (TALOS with `height_search: reach`, where the first
///    keeps fewer spells than the search's 2.2 a cycle);
/// 3. the smooth waist with a constant blend (short gaits, where neither settles; it
///    may cost spells: hoap1's 4-step 1 s gait keeps 1.0 a cycle of 2.0).
///
/// Returns that way's outcome. Where none does, `state` is the search's again and the
/// outcome `None` (the plan is the search's, `metrics.knee_shaped: false`). Either way
/// with the output trajectory of the state it leaves, which the ways' checks built.
/// Only cancellation is an error.
fn shape_knees(
    model: &Model,
    prepared: &Prepared,
    options: &OptionsSpec,
    cfg: &LoopConfig,
    hooks: &mut StraightLegHooks,
    state: &mut LoopState,
    progress: &mut ProgressFn,
) -> Result<KneeShaping, PlanError> {
    let searched = state.clone();
    hooks.searched_z = state.waist.iter().map(|w| w.translation.vector.z).collect();
    let steps = prepared.timeline.footprints.len() - 2;
    let spells = |traj: &Trajectory| knee_straight_stats(model, traj, steps).1;
    // The spells a way must keep (all but the last way): the search's, up to 2.
    let searched_trajectory = finish_trajectory(model, prepared, state, options.ramp_s);
    let kept = searched_trajectory
        .as_ref()
        .map_or(0.0, |(traj, _)| spells(traj))
        .min(2.0);
    for (stage, keeps_spells) in [
        (HookStage::SmoothWaist(Blend::Following), true),
        (HookStage::KneeLimiter, true),
        (HookStage::SmoothWaist(Blend::Constant), false),
    ] {
        hooks.stage = stage;
        hooks.root_depth.clear();
        hooks.surface.clear();
        let shaped = run(
            model,
            &prepared.bodies,
            &prepared.inputs,
            state,
            cfg,
            hooks,
            progress,
        );
        let accepted = match shaped {
            Err(PlanError::Cancelled) => return Err(PlanError::Cancelled),
            Ok(outcome) if outcome.converged => {
                let within_knees =
                    check_knee_bounds(model, options, prepared.inputs.dt, &state.q_leg).is_ok();
                within_knees
                    .then(|| finish_trajectory(model, prepared, state, options.ramp_s).ok())
                    .flatten()
                    .filter(|(traj, _)| {
                        check_joint_limits(model, traj).is_ok()
                            && (!keeps_spells || spells(traj) >= kept - 1e-9)
                    })
                    .map(|trajectory| (outcome, trajectory))
            }
            Ok(_) | Err(_) => None,
        };
        if let Some((outcome, trajectory)) = accepted {
            return Ok(KneeShaping {
                outcome: Some(outcome),
                trajectory: Ok(trajectory),
            });
        }
        *state = searched.clone();
    }
    Ok(KneeShaping {
        outcome: None,
        trajectory: searched_trajectory,
    })
}

/// What [`shape_knees`] leaves.
struct KneeShaping {
    /// The accepted way's outcome; `None` where the search's plan stands.
    outcome: Option<LoopOutcome>,
    /// The output trajectory of the state it leaves and the timeline's offset in it
    /// ([`finish_trajectory`]).
    trajectory: Result<(Trajectory, f64), PlanError>,
}

/// The knee-shaping stage's promise (DESIGN 1.4): every knee's acceleration and jerk
/// (second and third differences of the solved bends) within `options.knee_accel_limit`
/// and `options.knee_jerk_limit`. The limiter's passes can leave a violation where the
/// two legs keep moving each other's waist, and the smooth waist one where its
/// softness is too small for the bound; then the caller tries the next way or keeps
/// the search's plan and says so (`metrics.knee_shaped: false`).
fn check_knee_bounds(
    model: &Model,
    options: &OptionsSpec,
    dt: f64,
    q_leg: &[[[f64; 6]; 2]],
) -> Result<(), PlanError> {
    // (the limiter meets its bounds to within rounding of the IK's re-solve)
    const SLACK: f64 = 1e-6;
    for side in Side::BOTH {
        let s = side.index();
        let sign = model.leg(side).axis_sign[3];
        let knee: Vec<f64> = q_leg.iter().map(|q| q[s][3] * sign).collect();
        let (accel, jerk) = peak_derivatives(&knee, dt);
        if accel > options.knee_accel_limit * (1.0 + SLACK)
            || jerk > options.knee_jerk_limit * (1.0 + SLACK)
        {
            return Err(PlanError::Invalid(format!(
                "the {} knee of {} could not be kept within its limits: {accel:.1} rad/s^2 (limit {}) and {jerk:.3e} rad/s^3 (limit {:.3e}); try a larger options.knee_jerk_limit",
                side.name(),
                model.name,
                options.knee_accel_limit,
                options.knee_jerk_limit
            )));
        }
    }
    Ok(())
}

/// The smooth minimum's width per sample, m: `floor` where the gap between the two
/// legs' reaches (`gap`, m, per sample `dt` s) holds, growing as tau x its rate where
/// it changes (sqrt(floor^2 + (tau rate)^2)), then averaged over +-tau so that it is
/// itself smooth: a crossing at rate v blends over about tau seconds, and a slow one
/// costs the knees no more bend than it needs.
pub fn blend_width(gap: &[f64], dt: f64, tau: f64, floor: f64) -> Vec<f64> {
    let n = gap.len();
    let raw: Vec<f64> = (0..n)
        .map(|t| {
            let (lo, hi) = (t.saturating_sub(1), (t + 1).min(n - 1));
            let rate = (gap[hi] - gap[lo]) / ((hi - lo).max(1) as f64 * dt);
            (floor * floor + (tau * rate).powi(2)).sqrt()
        })
        .collect();
    let half = (tau / dt).round() as usize;
    (0..n)
        .map(|t| {
            let (lo, hi) = (t.saturating_sub(half), (t + half).min(n - 1));
            raw[lo..=hi].iter().sum::<f64>() / (hi - lo + 1) as f64
        })
        .collect()
}

/// The smooth waist's height from the legs' Eq. 21 reaches (`[left, right]`, m):
/// softmin_delta of the two less sigma^2, or the one reach given; `None` for none.
fn surface_z(caps: [Option<f64>; 2], delta: f64, sigma: f64) -> Option<f64> {
    let top = match caps {
        [Some(a), Some(b)] => smooth_min(a, b, delta),
        [Some(a), None] | [None, Some(a)] => a,
        [None, None] => return None,
    };
    Some(top - sigma * sigma)
}

/// A smooth minimum of `a` and `b`, m: min(a, b) - delta ln(1 + exp(-|a - b| /
/// delta)), i.e. -delta ln(exp(-a / delta) + exp(-b / delta)). It lies below both,
/// delta ln 2 below at a = b, and each argument's excess over it, delta ln(1 + exp(x)),
/// x = (a - b) / delta or its negative, has a smooth square root.
pub fn smooth_min(a: f64, b: f64, delta: f64) -> f64 {
    a.min(b) - delta * (-(a - b).abs() / delta).exp().ln_1p()
}

/// Straight-leg convergence also needs max |change of waist z| below this, m
/// (DESIGN 1.3 step 5).
pub const WAIST_Z_TOLERANCE: f64 = 1e-5;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::evaluation::dynamics::test_robot::*;
    use crate::gait::robot::model::{Data, forward_kinematics, translation};
    use crate::gait::robot::posture::standing_posture;
    use approx::assert_relative_eq;

    /// The smooth minimum lies below both arguments, delta ln 2 below at a tie, and
    /// is the minimum far from one; as two reaches cross at a steady rate, each leg's
    /// knee ~ sqrt(its excess) has bounded third differences (a clamp to min(a, b)
    /// has an unbounded one where the excess leaves 0 as sqrt(t)).
    #[test]
    fn smooth_min_gives_each_leg_a_smooth_root_excess() {
        let delta = 1e-3;
        assert_relative_eq!(smooth_min(0.3, 0.3, delta), 0.3 - delta * 2f64.ln());
        assert_relative_eq!(smooth_min(0.3, 0.32, delta), 0.3, epsilon = 1e-10);
        assert_relative_eq!(smooth_min(0.32, 0.3, delta), 0.3, epsilon = 1e-10);
        // a crosses b at 0.05 m/s, sampled every 5 ms
        let (dt, rate, b) = (0.005, 0.05, 0.3);
        let root = |t: f64, z: f64| (b + rate * t - z).sqrt();
        let series =
            |f: &dyn Fn(f64) -> f64| -> Vec<f64> { (-40..=40).map(|k| f(k as f64 * dt)).collect() };
        let smooth = series(&|t| root(t, smooth_min(b + rate * t, b, delta)));
        let clamped = series(&|t| root(t, (b + rate * t).min(b)));
        let peak3 = |y: &[f64]| {
            y.windows(4)
                .map(|w| (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]).abs() / dt.powi(3))
                .fold(0.0, f64::max)
        };
        for (t, z) in [(-0.2, b + rate * -0.2), (0.0, b), (0.2, b)] {
            assert!(smooth_min(b + rate * t, b, delta) <= z + 1e-15);
        }
        // the bound: sqrt(delta) (rate / delta)^3 times an O(1) factor of the
        // function sqrt(ln(1 + e^x)), whose third derivative stays below 0.2
        let bound = delta.sqrt() * (rate / delta).powi(3) * 0.2;
        assert!(peak3(&smooth) < bound, "{} vs {bound}", peak3(&smooth));
        assert!(peak3(&clamped) > 10.0 * peak3(&smooth));
    }

    #[test]
    fn circle_search_finds_the_downhill_neighbour() {
        // index = distance to (0.01, 0.02), at 63 deg above forward: of the 8 circle
        // points the one at 45 deg (18 deg off) beats the one straight up (27 deg off)
        let target = (0.01, 0.02);
        let f = |dx: f64, dz: f64| Some(((dx - target.0).powi(2) + (dz - target.1).powi(2)).sqrt());
        let (dx, dz) = circle_search(0.002, 0.0, f);
        assert_relative_eq!(dx, 0.002 * std::f64::consts::FRAC_1_SQRT_2, epsilon = 1e-15);
        assert_relative_eq!(dz, dx, epsilon = 1e-15);
        // at the minimum the current point wins
        assert_eq!(
            circle_search(0.002, 0.0, |dx, dz| Some(dx * dx + dz * dz)),
            (0.0, 0.0)
        );
        // unreachable points are skipped
        let (dx, dz) = circle_search(0.002, 0.0, |dx, dz| (dz <= 0.0).then_some(-dx));
        assert!(dz <= 0.0 && dx > 0.0);
        assert_relative_eq!(dx, 0.002, epsilon = 1e-15);
    }

    #[test]
    fn circle_search_gives_ties_to_the_highest_point() {
        // a valley whose minimum lies 1.5 mm below the current point, shallow in z
        let bowl = |dx: f64, dz: f64| Some(dx.abs() + 0.1 * (dz + 0.0015).abs());
        // without a tie: straight down
        assert_eq!(circle_search(0.002, 0.0, bowl), (0.0, -0.002));
        // the current point is 1e-4 worse than the best (the point below): a tie of
        // 2e-4 keeps it (the point above, 3e-4 worse, is not a tie)
        assert_eq!(circle_search(0.002, 2e-4, bowl), (0.0, 0.0));
        // with a tie of 4e-4 the point straight above wins
        assert_eq!(circle_search(0.002, 4e-4, bowl), (0.0, 0.002));
        // equal values: the current point before the circle's at its height (x +-r)
        assert_eq!(
            circle_search(0.002, 0.0, |_, dz| Some(dz.abs())),
            (0.0, 0.0)
        );
    }

    #[test]
    fn smooth_field_solves_the_eq19_system() {
        let d: Vec<f64> = (0..50)
            .map(|i| if (20..30).contains(&i) { 1e-3 } else { 0.0 })
            .collect();
        let (mut e, mut scratch) = (vec![], vec![]);
        let k = 1.0;
        smooth_field(&d, k, &mut e, &mut scratch);
        let n = d.len();
        for t in 0..n {
            let prev = if t == 0 { e[0] } else { e[t - 1] };
            let next = if t == n - 1 { e[n - 1] } else { e[t + 1] };
            assert_relative_eq!(
                (1.0 + k) * e[t] - k / 2.0 * (prev + next),
                d[t],
                epsilon = 1e-15
            );
        }
        // the step is spread out, keeps its total and never overshoots
        assert!(e[19] > 0.0 && e[19] < 1e-3 && e[30] > 0.0);
        assert_relative_eq!(
            e.iter().sum::<f64>(),
            d.iter().sum::<f64>(),
            epsilon = 1e-15
        );
        assert!(e.iter().all(|&v| (0.0..=1e-3).contains(&v)));
        // constant in, constant out
        smooth_field(&[2e-3; 10], 5.0, &mut e, &mut scratch);
        assert!(e.iter().all(|&v| (v - 2e-3).abs() < 1e-15));
    }

    #[test]
    fn acceleration_limit_holds_everywhere_after_both_passes() {
        let dt = 0.005;
        let a = 500.0;
        // a knee that straightens and bends again abruptly (a V), with noise
        let mut x: Vec<f64> = (0..200)
            .map(|i| {
                let t = i as f64 * dt;
                (0.7 - 3.0 * t).abs().min(0.7) + 0.01 * ((i * 7919) % 13) as f64 / 13.0
            })
            .collect();
        let changed = limit_acceleration(&mut x, a, dt);
        assert!(changed > 0);
        for t in 1..x.len() - 1 {
            let acc = (x[t + 1] - 2.0 * x[t] + x[t - 1]) / (dt * dt);
            assert!(acc.abs() <= a * (1.0 + 1e-9), "t = {t}: {acc} rad/s^2");
        }
        // a trajectory within the limit is left alone
        let mut smooth: Vec<f64> = (0..100)
            .map(|i| 0.3 + 0.1 * (i as f64 * dt).sin())
            .collect();
        let copy = smooth.clone();
        assert_eq!(limit_acceleration(&mut smooth, a, dt), 0);
        assert_eq!(smooth, copy);
    }

    /// The waist height for a knee bend puts the hip exactly the folded length from the
    /// ankle: check against forward kinematics of the bent standing posture.
    #[test]
    fn waist_height_for_a_bend_matches_forward_kinematics() {
        let model = biped(light_legs());
        for bend_deg in [0.0f64, 25.0, 60.0] {
            let bend = bend_deg.to_radians();
            let q = standing_posture(&model, 2.0 * HIP_Y, bend);
            let mut d = Data::new(&model);
            let waist = translation(0.01, -0.003, 0.4);
            forward_kinematics(&model, &mut d, &waist, &q);
            for side in Side::BOTH {
                let ankle = d.link_pose[model.leg(side).foot_link];
                let z = waist_z_for_knee_bend(
                    &model,
                    side,
                    [0.01, -0.003],
                    &UnitQuaternion::identity(),
                    &ankle,
                    bend,
                )
                .unwrap();
                assert_relative_eq!(z, 0.4, epsilon = 1e-12);
            }
        }
        assert_relative_eq!(
            folded_length(&model, Side::Left, 0.0),
            THIGH + SHANK,
            epsilon = 1e-15
        );
        assert_relative_eq!(
            folded_length(&model, Side::Left, std::f64::consts::PI),
            0.0,
            epsilon = 1e-7
        );
        // an ankle beyond reach
        let far = translation(0.5, 0.0, 0.0);
        assert_eq!(
            waist_z_for_knee_bend(
                &model,
                Side::Left,
                [0.0, 0.0],
                &UnitQuaternion::identity(),
                &far,
                0.0
            ),
            None
        );
    }

    /// The posture read from the loop's body poses (what the index means use every
    /// iteration) is the one the IK gives from the same waist and joints.
    #[test]
    fn solved_posture_is_the_posture_of_the_solved_waist_and_joints() {
        use crate::gait::robot::hoap1;
        use crate::gait::spec::Method;
        let m = hoap1::model();
        let mut r = crate::request::PlanRequest::default_request();
        r.method = Some(Method::ConstantHeight);
        r.regular_gait_mut().unwrap().steps = Some(4);
        let spec = r.resolve(&m).unwrap();
        let p = plan_constant_height(
            &m,
            &spec,
            SwingPath::Standard,
            Stage::Baseline,
            &mut |_| true,
            Instant::now(),
        )
        .unwrap();
        let inputs = &p.prepared.inputs;
        let hooks = StraightLegHooks::new(&m, &p.prepared.bodies, inputs, &spec.options);
        let mut checked = 0;
        for t in (0..p.state.len()).step_by(37) {
            let solved = hooks.solved_posture(&p.state, t);
            let fresh = hooks
                .posture(&p.state.waist[t], &p.state.leg_frames[t], &p.state.q_leg[t])
                .unwrap();
            assert_relative_eq!(solved.cog, fresh.cog, epsilon = 1e-9);
            for s in 0..2 {
                assert_relative_eq!(solved.knee[s].0, fresh.knee[s].0, epsilon = 1e-9);
                assert_relative_eq!(solved.knee[s].1, fresh.knee[s].1, epsilon = 1e-9);
                for k in 0..3 {
                    assert_eq!(solved.lower[s][k].0, fresh.lower[s][k].0);
                    assert_relative_eq!(solved.lower[s][k].1, fresh.lower[s][k].1, epsilon = 1e-9);
                }
            }
            assert_eq!(solved.straight, fresh.straight);
            checked += 1;
        }
        assert!(checked > 10);
    }

    /// Where the waist leaves full reach with the opening's acceleration bound, the
    /// knee (exact law of cosines, leg vertical) accelerates at the planned share of
    /// the knee limit: the small-angle formula of `opening_accel_limit` holds.
    #[test]
    fn opening_accel_limit_keeps_the_knee_at_its_share_of_the_limit() {
        let m = crate::gait::robot::hoap1::model();
        let limit = 500.0;
        let accel = opening_accel_limit(&m, limit);
        assert!(accel > 0.2 && accel < 0.5, "{accel}");
        let leg = m.leg(Side::Left);
        let (l1, l2) = (leg.thigh, leg.shank);
        let bend = |tau: f64| {
            let l = l1 + l2 - (TUNING.height_margin + accel * tau * tau / 2.0);
            ((l * l - l1 * l1 - l2 * l2) / (2.0 * l1 * l2))
                .clamp(-1.0, 1.0)
                .acos()
        };
        let h = 1e-4;
        let knee_accel = (bend(h) - 2.0 * bend(0.0) + bend(-h)) / (h * h);
        assert_relative_eq!(
            knee_accel,
            TUNING.knee_accel_share * limit,
            max_relative = 0.02
        );
        // and the knee is within the 2 deg of "straight" there
        assert!(bend(0.0).to_degrees() < 2.0, "{}", bend(0.0).to_degrees());
        // A loose knee limit meets the cap (0.33 g uncapped at 5000 rad/s^2).
        assert_eq!(
            opening_accel_limit(&m, 5000.0),
            TUNING.opening_accel_max_g * GRAVITY
        );
    }

    // ---- the height search (issue 14) ----

    use crate::request::{PlanOptions, PlanRequest};

    /// The default hoap1 request (10 steps) with `options` changed by `f`, resolved.
    use super::super::height_search_tests::hoap1_spec;

    fn plan_of(m: &Model, spec: &PlanSpec) -> PlanOutput {
        plan_straight_leg(m, spec, SwingPath::Standard, &mut |_| true).unwrap()
    }

    /// The knee-shaping check: a knee series within both bounds passes; one that
    /// stops from 3 rad/s within a sample (the snap of a knee reaching straight)
    /// breaks the jerk bound and is named; a gentler jerk bound is what it is checked
    /// against.
    #[test]
    fn the_knee_check_passes_smooth_knees_and_names_a_snapping_one() {
        let m = crate::gait::robot::hoap1::model();
        let (_, spec) = hoap1_spec(|_| {});
        let o = &spec.options;
        let dt = 0.005;
        let sign = m.leg(Side::Left).axis_sign[3];
        let series = |bend: &dyn Fn(f64) -> f64| -> Vec<[[f64; 6]; 2]> {
            (0..400)
                .map(|i| {
                    let mut q = [[0.0; 6]; 2];
                    q[0][3] = sign * bend(i as f64 * dt);
                    q[1][3] = m.leg(Side::Right).axis_sign[3] * 0.3;
                    q
                })
                .collect()
        };
        // 0.1 rad amplitude at 1 Hz: qdd 3.9 rad/s^2, jerk 25 rad/s^3
        let smooth = series(&|t| 0.3 + 0.1 * (std::f64::consts::TAU * t).sin());
        assert!(check_knee_bounds(&m, o, dt, &smooth).is_ok());
        // straightening at 3 rad/s, then straight: the last step stops it
        let snap = series(&|t| (3.0 * (0.2 - t)).max(0.0));
        let err = check_knee_bounds(&m, o, dt, &snap).unwrap_err().to_string();
        assert!(
            err.contains("left knee") && err.contains("rad/s^3"),
            "{err}"
        );
        let mut gentle = o.clone();
        gentle.knee_jerk_limit = 10.0;
        assert!(check_knee_bounds(&m, &gentle, dt, &smooth).is_err());
    }

    /// The options of the index search apply to `index` only: given with `reach` or
    /// `constant_height` they are errors naming them, and the resolved request lists
    /// only the options that apply. The knee limits (and `height_search`) apply to
    /// straight-leg plans only.
    #[test]
    fn index_options_apply_to_the_index_search_only() {
        let m = crate::gait::robot::hoap1::model();
        let mut r = PlanRequest::default_request();
        r.options = Some(PlanOptions {
            height_search: Some(HeightSearch::Reach),
            circle_radius: Some(0.004),
            index: Some(KneeIndex::Kti),
            ..Default::default()
        });
        let err = r.resolve(&m).unwrap_err();
        let fields: Vec<_> = err.0.iter().map(|e| e.field.as_str()).collect();
        assert_eq!(
            fields,
            ["options.index", "options.circle_radius"],
            "{err:?}"
        );
        r.method = Some(crate::gait::spec::Method::ConstantHeight);
        r.options = Some(PlanOptions {
            delta_h: Some(0.002),
            zmp_error_threshold: Some(0.001),
            height_smoothing_k: Some(2.0),
            height_search: Some(HeightSearch::Index),
            knee_accel_limit: Some(400.0),
            knee_jerk_limit: Some(5e3),
            ..Default::default()
        });
        let err = r.resolve(&m).unwrap_err();
        let fields: Vec<_> = err.0.iter().map(|e| e.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "options.height_search",
                "options.knee_accel_limit",
                "options.knee_jerk_limit",
                "options.delta_h",
                "options.zmp_error_threshold",
                "options.height_smoothing_k"
            ],
            "{err:?}"
        );
        // the default search is index: an index option alone applies
        let mut d = PlanRequest::default_request();
        d.options = Some(PlanOptions {
            circle_radius: Some(0.003),
            ..Default::default()
        });
        let resolved = d.resolve(&m).unwrap();
        assert_eq!(resolved.options.height_search, Some(HeightSearch::Index));
        assert_eq!(resolved.options.circle_radius, Some(0.003));
        // resolved: index lists them all, reach and constant height none
        let (_, index) = hoap1_spec(|o| o.height_search = Some(HeightSearch::Index));
        let o = &index.options;
        assert_eq!(o.height_search, Some(HeightSearch::Index));
        assert!(o.index.is_some() && o.circle_radius.is_some() && o.delta_h.is_some());
        assert!(o.zmp_error_threshold.is_some() && o.height_smoothing_k.is_some());
        let (_, reach) = hoap1_spec(|o| o.height_search = Some(HeightSearch::Reach));
        let json = serde_json::to_value(&reach.options).unwrap();
        for k in [
            "index",
            "circle_radius",
            "delta_h",
            "zmp_error_threshold",
            "height_smoothing_k",
        ] {
            assert!(json.get(k).is_none(), "{k} in {json}");
        }
        assert_eq!(json["height_search"], "reach");
        let mut ch = PlanRequest::default_request();
        ch.method = Some(crate::gait::spec::Method::ConstantHeight);
        let json = serde_json::to_value(ch.resolve(&m).unwrap().options).unwrap();
        assert!(json.get("height_search").is_none() && json.get("index").is_none());
    }

    /// `index` on the default request: either the search converges within the
    /// request's iteration budget and its last iteration is stationary, or the plan is the
    /// reach ladder's and says so (never `index`), with the failed search's
    /// iterations counted in `iterations_run`.
    #[test]
    fn index_search_is_reported_as_what_made_the_plan() {
        let (m, spec) = hoap1_spec(|o| o.height_search = Some(HeightSearch::Index));
        let out = plan_of(&m, &spec);
        let mt = &out.metrics;
        match mt.height_search.as_deref() {
            Some("index") => {
                assert!(mt.converged && mt.iterations <= 40, "{}", mt.iterations);
                assert_eq!(mt.height_stationary, Some(true));
                assert_eq!(mt.height_step_max_m, Some(0.0));
                assert_eq!(mt.iterations_run, mt.iterations + 1);
            }
            Some(other) => {
                assert!(other.starts_with("reach:"), "{other}");
                // the search's reports belong to the failed attempt, not to this plan
                assert_eq!(mt.height_stationary, None);
                let budget = spec.options.max_iterations;
                assert!(
                    mt.iterations_run > budget + 1 + mt.iterations,
                    "{} run, {} in the plan",
                    mt.iterations_run,
                    mt.iterations
                );
            }
            None => panic!("a straight-leg plan names its height search"),
        }
    }

    /// `reach` is today's envelope ladder, and a straight-leg plan's baseline is the
    /// constant-height plan bit for bit whatever the search.
    #[test]
    fn reach_is_the_envelope_ladder_and_the_baseline_is_constant_height() {
        let (m, spec) = hoap1_spec(|o| o.height_search = Some(HeightSearch::Reach));
        let out = plan_of(&m, &spec);
        assert_eq!(out.metrics.height_search.as_deref(), Some("reach"));
        assert_eq!(out.metrics.height_stationary, None);
        assert_eq!(out.metrics.iterations_run, out.metrics.iterations + 1);
        super::super::height_search_tests::assert_baseline_is_the_constant_height_plan(&m, &out);
    }
}
