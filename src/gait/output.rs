//! What a plan produces: the trajectory, the per-iteration history, the metrics of
//! DESIGN section 2, progress reports and errors. Units: SI (m, s, rad, N m, W, J).

use super::robot::model::Side;
use super::spec::SwingPath;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// Which feet carry the robot at a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Support {
    Double,
    Left,
    Right,
}

impl Support {
    /// Is this leg a stance leg at this sample?
    pub fn is_stance(self, side: Side) -> bool {
        match self {
            Support::Double => true,
            Support::Left => side == Side::Left,
            Support::Right => side == Side::Right,
        }
    }
}

/// A per-leg value, `null` for a swinging leg.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PerLeg {
    pub left: Option<f64>,
    pub right: Option<f64>,
}

impl PerLeg {
    pub fn get(&self, side: Side) -> Option<f64> {
        match side {
            Side::Left => self.left,
            Side::Right => self.right,
        }
    }
    pub fn set(&mut self, side: Side, v: Option<f64>) {
        match side {
            Side::Left => self.left = v,
            Side::Right => self.right = v,
        }
    }
}

/// Foot poses `[x, y, z, roll, pitch, yaw]` of the ankle frame, world, m and rad.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FeetPoses {
    pub left: [f64; 6],
    pub right: [f64; 6],
}

/// One sample of a trajectory (DESIGN section 2, "A sample holds").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Sample {
    /// Sample index.
    pub i: usize,
    /// Time, s.
    pub t: f64,
    /// Joint angles in `joints` order, rad.
    pub q: Vec<f64>,
    /// Joint rates, rad/s.
    pub qd: Vec<f64>,
    /// Joint accelerations, rad/s^2.
    pub qdd: Vec<f64>,
    /// Waist (base link) pose `[x, y, z, roll, pitch, yaw]`, m and rad.
    pub waist: [f64; 6],
    /// Whole-body centre of gravity, m.
    pub cog: [f64; 3],
    /// Multi-body ZMP on the ground (Eqs. 7, 8), m.
    pub zmp: [f64; 2],
    /// Planned ZMP (Eq. 2 support lines), m.
    pub zmp_ref: [f64; 2],
    pub support: Support,
    pub feet: FeetPoses,
    /// Knee Stretch Index (Eq. 17) per stance leg.
    pub ksi: PerLeg,
    /// Knee Torque Index (Eq. 18) per stance leg.
    pub kti: PerLeg,
    /// Joint torques in `joints` order, N m.
    pub tau: Vec<f64>,
    /// Total electrical power of all actuators, W (DESIGN 1.5).
    pub power: f64,
}

/// A whole trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Trajectory {
    pub robot: String,
    /// Joint names, the order of `q`, `qd`, `qdd`, `tau`.
    pub joints: Vec<String>,
    /// Sample period, s.
    pub dt: f64,
    pub samples: Vec<Sample>,
}

/// One outer iteration of the convergent calculation (DESIGN 1.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IterationRecord {
    /// 0 = the single-mass sway trajectory before any correction.
    pub iteration: u32,
    /// RMS over samples of |X_zmp^ref - X_zmp|, m.
    pub zmp_error_rms_m: f64,
    /// sum over samples of |e_g| (both axes), m.
    pub correction_sum_m: f64,
    /// Mean waist height over the plan, m.
    pub waist_height_mean_m: f64,
    /// Mean Knee Stretch Index over stance samples (null before it is computed).
    pub ksi_mean: Option<f64>,
    /// Mean Knee Torque Index over stance samples.
    pub kti_mean: Option<f64>,
    /// Waist height decimated to `waist_height_trace_dt_s`, m (Fig. 10).
    pub waist_height_trace_m: Vec<f64>,
    /// Period of `waist_height_trace_m`, s.
    pub waist_height_trace_dt_s: f64,
}

/// Why the convergent calculation stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Converged,
    IterationLimit,
}

/// Metrics of one trajectory (DESIGN section 2). Fields that a method does not
/// produce are `null`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Metrics {
    pub iterations: u32,
    pub converged: bool,
    pub stop_reason: StopReason,
    /// Outer iterations of every convergent loop this plan ran, failed attempts of
    /// the envelope ladder and of a failed `index` search included (the baseline's
    /// own are in `baseline`).
    pub iterations_run: u32,
    /// What made a straight-leg plan's waist height (DESIGN 1.4): `"index"`,
    /// `"reach"`, or `"reach:<envelope>"` when a fallback envelope did (a fallback from
    /// `index` is reported as what made the plan). `null` for constant height.
    pub height_search: Option<String>,
    /// `index` only: the largest per-sample search step still acting at the last
    /// iteration (samples whose best circle point is not their current point, or
    /// where -Delta H acts), m; 0 when the search is stationary.
    pub height_step_max_m: Option<f64>,
    /// `index` only: share of stance samples at the Eq. 21 clamp at the last
    /// iteration (waist within twice the height margin of the stance legs' reach).
    pub height_clamp_share: Option<f64>,
    /// `index` only: whether the last iteration is stationary (DESIGN 1.4): every
    /// bent stance sample's best circle point at its final step is its current
    /// point, and where -Delta H acted the ZMP error is within e_th (or the last
    /// lowering there did not reduce it, and -Delta H acts there no more).
    pub height_stationary: Option<bool>,
    /// Straight-leg plans: whether the knee-shaping stage (DESIGN 1.4) kept every
    /// knee within `options.knee_accel_limit` and `options.knee_jerk_limit`. `false`:
    /// neither its limiter's passes nor the smooth waist settled, and the plan is the
    /// height search's, whose
    /// knees meet the acceleration limit only where they stand (a knee reaching
    /// straight can stop within a few samples). `null` for constant height.
    pub knee_shaped: Option<bool>,
    /// m
    pub zmp_error_rms_m: f64,
    /// m
    pub zmp_error_max_m: f64,
    /// Smallest distance from the multi-body ZMP to the support polygon's edge,
    /// negative when outside, m.
    pub zmp_margin_min_m: f64,
    /// Smallest stance-knee bend, deg.
    pub knee_bend_min_deg: f64,
    /// Largest waist roll |roll| reached, deg (`options.waist_roll`, DESIGN 1.4a; 0 at
    /// fixed attitude).
    #[serde(default)]
    pub waist_roll_max_deg: f64,
    /// The swing feet's path: `unload_hip` (lifting sooner, passing the stance foot
    /// closer) where a rolling plan was cheaper so (DESIGN 1.4a), else `standard`.
    /// (Plans stored before the rename say `swing_lift`, and `sooner` for a rolling
    /// path that only lifted sooner: they read as `swing_path: unload_hip`.)
    #[serde(default, alias = "swing_lift")]
    pub swing_path: SwingPath,
    /// Share of stance time with the stance knee within 2 deg of straight.
    pub knee_straight_fraction: Option<f64>,
    /// Spells under 2 deg separated by bends over 5 deg, per leg, mean per cycle.
    pub knee_straight_spells_per_cycle: Option<f64>,
    /// m
    pub waist_height_min_m: f64,
    /// m
    pub waist_height_max_m: f64,
    pub ksi_mean: Option<f64>,
    pub kti_mean: Option<f64>,
    /// Peak |knee torque| over both knees, N m.
    pub knee_torque_peak_nm: Option<f64>,
    /// RMS knee torque over both knees and all samples, N m.
    pub knee_torque_rms_nm: Option<f64>,
    /// Electrical energy of all actuators over one walking cycle, J.
    pub energy_per_cycle_j: Option<f64>,
    pub joule_energy_per_cycle_j: Option<f64>,
    pub mechanical_energy_per_cycle_j: Option<f64>,
    /// The same at half the motor constant c = R / (K_t G)^2, J.
    pub energy_per_cycle_half_c_j: Option<f64>,
    /// The same at twice c, J.
    pub energy_per_cycle_double_c_j: Option<f64>,
    /// `energy_per_cycle_j` joint by joint (joint name -> J over the same cycle, the
    /// same electrical power per joint); the values sum to `energy_per_cycle_j`.
    pub joint_energy_per_cycle_j: Option<BTreeMap<String, f64>>,
    /// max over joints and samples of |tau| / effort limit.
    pub torque_limit_ratio_max: Option<f64>,
    /// Smallest friction coefficient the plan needs.
    pub friction_required: Option<f64>,
    /// Worst joint's peak motor torque tau_m = tau + J_m G^2 qdd over its peak
    /// capability (stall torque at the supply voltage K_t U / R x G x eta, or the
    /// gearhead's intermittent rating if lower) (DESIGN 1.5).
    pub motor_peak_torque_ratio: Option<f64>,
    /// Worst joint's RMS tau_m over the walking cycle over its continuous capability
    /// (rated torque x G x eta, or the gearhead's continuous rating if lower).
    pub motor_rms_torque_ratio: Option<f64>,
    /// Worst joint's peak terminal voltage R I + K_t G omega over its supply voltage.
    pub motor_voltage_ratio: Option<f64>,
    /// The largest terminal voltage any joint needs, V.
    pub motor_voltage_max_v: Option<f64>,
    /// Every joint's drive demand and capability (DESIGN 1.5), in q order.
    pub joint_drive: Option<Vec<JointDrive>>,
    pub samples: usize,
    /// s
    pub duration_s: f64,
    /// Wall-clock planning time, s.
    pub compute_s: f64,
    /// Knee bend of the standing posture that set the baseline's COG height, deg.
    pub baseline_knee_bend_deg: f64,
    /// Metrics of the constant-height baseline (`null` for a constant-height plan).
    #[schema(no_recursion)]
    pub baseline: Option<Box<Metrics>>,
}

/// Planning stage reported in progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Baseline,
    StraightLeg,
    Dynamics,
}

/// A progress report, emitted at least once per outer iteration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Progress {
    pub stage: Stage,
    pub iteration: u32,
    pub max_iterations: u32,
    /// m
    pub zmp_error_rms_m: Option<f64>,
}

/// The progress callback: return `false` to cancel (the planner stops within one
/// iteration with [`PlanError::Cancelled`]).
pub type ProgressFn<'a> = dyn FnMut(&Progress) -> bool + 'a;

/// Everything a successful plan produces.
#[derive(Clone, Debug)]
pub struct PlanOutput {
    /// Metrics of the plan, with `baseline` filled for a straight-leg plan.
    pub metrics: Metrics,
    pub trajectory: Trajectory,
    pub iterations: Vec<IterationRecord>,
    /// The constant-height baseline of a straight-leg plan.
    pub baseline: Option<BaselineOutput>,
}

#[derive(Clone, Debug)]
pub struct BaselineOutput {
    pub trajectory: Trajectory,
    pub iterations: Vec<IterationRecord>,
}

/// Which limit a trajectory broke.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitKind {
    Position,
    Velocity,
    Effort,
}

// Computed by `crate::gait::evaluation::drive`; defined here, with the metrics it is
// part of, so that the import graph has no cycle.
/// One joint's demand and its drive's capability (DESIGN 1.5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JointDrive {
    pub joint: String,
    /// Peak |tau_m| over the trajectory, N m, and when, s.
    pub peak_torque_nm: f64,
    pub peak_torque_time_s: f64,
    /// min(stall torque at the joint, gearhead intermittent rating), N m.
    pub peak_torque_capability_nm: f64,
    /// RMS tau_m over the walking cycle, N m.
    pub rms_torque_nm: f64,
    /// min(rated torque at the joint, gearhead continuous rating), N m.
    pub rms_torque_capability_nm: f64,
    /// Peak |qd|, rad/s, and when, s.
    pub speed_max_rad_s: f64,
    pub speed_max_time_s: f64,
    /// No-load joint speed U / (K_t G), rad/s.
    pub no_load_speed_rad_s: f64,
    /// Peak |R I + K_t G omega|, V, and when, s.
    pub voltage_max_v: f64,
    pub voltage_max_time_s: f64,
    /// Supply voltage U, V.
    pub supply_voltage_v: f64,
    pub peak_torque_ratio: f64,
    pub rms_torque_ratio: f64,
    pub speed_ratio: f64,
    pub voltage_ratio: f64,
}

/// Which drive rating a plan exceeds (DESIGN 1.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveRating {
    /// Peak motor torque against stall torque or gearhead intermittent rating, N m.
    PeakTorque,
    /// RMS motor torque over the walking cycle against the continuous rating, N m.
    RmsTorque,
    /// Peak joint speed against the no-load speed, rad/s.
    Speed,
    /// Peak terminal voltage against the supply, V.
    Voltage,
}

impl std::fmt::Display for DriveRating {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DriveRating::PeakTorque => "peak torque (N m)",
            DriveRating::RmsTorque => "RMS torque (N m)",
            DriveRating::Speed => "speed (rad/s)",
            DriveRating::Voltage => "terminal voltage (V)",
        })
    }
}

/// ` at t = T s`, or ` over the walking cycle` for a whole-cycle figure (`NaN` time).
fn at_time(t: f64) -> String {
    if t.is_nan() {
        " over the walking cycle".into()
    } else {
        format!(" at t = {t:.3} s")
    }
}

/// Why a plan failed. Every variant names what, where and when.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error(
        "joint {joint} breaks its {kind:?} limit at t = {time_s:.3} s: {value:.4} against limit {limit:.4}"
    )]
    JointLimit {
        joint: String,
        kind: LimitKind,
        time_s: f64,
        value: f64,
        limit: f64,
    },
    #[error(
        "joint {joint}'s drive cannot deliver the plan's {rating}{}: {value:.4} against its rating {limit:.4} (DESIGN 1.5)",
        at_time(*.time_s)
    )]
    Drive {
        joint: String,
        rating: DriveRating,
        /// When the demand peaks, s (`NaN` for the RMS torque, a whole-cycle figure).
        time_s: f64,
        /// The demand: N m, rad/s or V.
        value: f64,
        /// The capability in the same unit.
        limit: f64,
    },
    #[error(
        "the {side} foot is out of reach at t = {time_s:.3} s: hip-ankle distance {distance_m:.4} m, leg length {reach_m:.4} m"
    )]
    Unreachable {
        side: &'static str,
        time_s: f64,
        distance_m: f64,
        reach_m: f64,
    },
    #[error(
        "the {side} foot would have to pull on the ground at t = {time_s:.3} s (normal force {force_n:.3} N)"
    )]
    PullingFoot {
        side: &'static str,
        time_s: f64,
        force_n: f64,
    },
    #[error(
        "the waist solve for the COG did not converge at t = {time_s:.3} s (residual {residual_m:.2e} m)"
    )]
    CogSolve { time_s: f64, residual_m: f64 },
    #[error("cancelled")]
    Cancelled,
    #[error("{0}")]
    Invalid(String),
}
