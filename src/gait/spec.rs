//! The resolved plan request: every default filled in and validated (see
//! `crate::request` for the wire format and its validation). This is what the
//! planner consumes and what the store keeps as "the request as resolved".

use super::robot::model::Side;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Planning method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Straight-legged walking with up-and-down waist motion (Sections III, IV).
    #[default]
    StraightLeg,
    /// The sway compensation trajectory at constant COG height (Section II).
    ConstantHeight,
}

/// Which knee index drives the waist's target field (DESIGN 1.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "lowercase")]
pub enum KneeIndex {
    /// Knee Stretch Index, Eq. 17.
    #[default]
    Ksi,
    /// Knee Torque Index, Eq. 18.
    Kti,
}

/// How a straight-leg plan sets its waist height (the modified step 4, DESIGN 1.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum HeightSearch {
    /// The paper's search: Delta P_min on the circle (the index of `options.index`)
    /// where the stance knee is bent, -Delta H where it is straight and the ZMP error
    /// exceeds e_th, smoothed by Eq. 19, with per-sample Rprop step sizes. The
    /// default; where it does not converge the reach ladder makes the plan and
    /// `metrics.height_search` says `reach:<envelope>`.
    #[default]
    Index,
    /// The waist rises to a smooth envelope below the Eq. 21 reach cap; no index is
    /// evaluated.
    Reach,
}

impl HeightSearch {
    /// The wire name (`"index"`, `"reach"`).
    pub fn name(self) -> &'static str {
        match self {
            HeightSearch::Index => "index",
            HeightSearch::Reach => "reach",
        }
    }
}

/// The waist (pelvis and trunk) attitude in single support (DESIGN 1.4a).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum WaistRoll {
    /// Upright (roll 0) throughout, as the paper.
    #[default]
    Fixed,
    /// Rolled towards the stance leg in single support, to unload the stance hip roll
    /// joint; 0 at lift-off, touch-down, in double support and the settle phases;
    /// capped by `waist_roll_limit_deg` and by the swing leg's reach (beyond the paper).
    UnloadHip,
}

/// Default `waist_roll_limit_deg`, deg: just above where hoap1's swing leg (0.02 m
/// swing height, 0.078 m hip spacing) stops reaching its path from a straight stance
/// leg (14.6 deg on the default request), so there the reach sets the roll.
pub const WAIST_ROLL_LIMIT_DEG: f64 = 15.0;

impl WaistRoll {
    /// The wire name (`"fixed"`, `"unload_hip"`).
    pub fn name(self) -> &'static str {
        match self {
            WaistRoll::Fixed => "fixed",
            WaistRoll::UnloadHip => "unload_hip",
        }
    }
}

/// The path of a swing foot. A rolling plan (`waist_roll: unload_hip`, DESIGN 1.4a)
/// cannot roll before its swing foot has risen, and its stance hip roll carries the
/// swing leg's weight on a lever of about the step width, so it is planned with both
/// paths and keeps the one with the lower energy per cycle; a fixed-attitude plan
/// swings as standard (the paper's pattern).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum SwingPath {
    /// The foot moves on the straight line between its footprints and has risen by
    /// the trailing leg's reach deficit within the share u* =
    /// `TUNING.lift_deficit_share` of the swing (`footsteps::lift_share`).
    #[default]
    Standard,
    /// For the roll: the foot rises within u* = `TUNING.roll_lift_deficit_share`
    /// (the same swing height, reached sooner), and passes the stance foot closer,
    /// by `TUNING.roll_swing_gap_share` of the standing gap between the two soles
    /// (`footsteps::swing_inset`). (Plans stored before it passed the stance foot
    /// closer say `sooner`.)
    #[serde(alias = "sooner")]
    UnloadHip,
}

impl SwingPath {
    /// The wire name (`"standard"`, `"unload_hip"`).
    pub fn name(self) -> &'static str {
        match self {
            SwingPath::Standard => "standard",
            SwingPath::UnloadHip => "unload_hip",
        }
    }

    /// The share u* of the swing within which the foot rises by the reach deficit.
    pub fn deficit_share(self) -> f64 {
        match self {
            SwingPath::Standard => crate::gait::tuning::TUNING.lift_deficit_share,
            SwingPath::UnloadHip => crate::gait::tuning::TUNING.roll_lift_deficit_share,
        }
    }

    /// The share of the standing gap between the soles by which the swing foot passes
    /// the stance foot closer (0: the straight line).
    pub fn gap_share(self) -> f64 {
        match self {
            SwingPath::Standard => 0.0,
            SwingPath::UnloadHip => crate::gait::tuning::TUNING.roll_swing_gap_share,
        }
    }
}

/// Smoothing term of the first convergent loop (DESIGN 1.3, step 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum Smoothing {
    /// Smooth the correction only: no steady-state ZMP bias.
    #[default]
    Correction,
    /// Eq. 15 as written (smooths the corrected trajectory; leaves a bias of
    /// k (A + dt^2/2) |Xddot|).
    Paper,
}

/// One footprint in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Footstep {
    /// Sole centre x, m.
    pub x: f64,
    /// Sole centre y, m.
    pub y: f64,
    /// Foot yaw, rad.
    pub yaw: f64,
    pub side: Side,
    /// Duration of the single support that places this foot (the swing before it
    /// lands), s. `None` for the two initial footprints.
    pub duration: Option<f64>,
}

/// Regular gait parameters, resolved.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RegularGaitSpec {
    pub steps: u32,
    /// m
    pub step_length: f64,
    /// m
    pub step_width: f64,
    /// s, one step (SS + DS)
    pub step_period: f64,
    /// share of the step period spent in double support, (0, 1)
    pub double_support_ratio: f64,
    /// m
    pub swing_height: f64,
    /// rad per step
    pub turn_per_step: f64,
}

/// The default knee jerk limit (`options.knee_jerk_limit`), rad/s^3: 1e4. At the
/// default 5 ms sample period the knee's acceleration then steps by at most 50 rad/s^2
/// per sample, a tenth of the 500 rad/s^2 acceleration limit, so the knee takes at
/// least 10 samples (50 ms) to build up to the limit: no one-sample acceleration step
/// for a gear train or a tracking controller. The issue asks for no looser than 2e4
/// (a fifth of the limit per sample); 1e4 is half that, and on hoap1's default plan it
/// keeps the knee torque saving (the tighter the bound, the more the knee stays bent
/// ahead of a straight spell, see `pattern::joint_limiter`).
pub const DEFAULT_KNEE_JERK_LIMIT: f64 = 1e4;

fn default_knee_jerk_limit() -> f64 {
    DEFAULT_KNEE_JERK_LIMIT
}

/// Planner options, resolved (units in each field's doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OptionsSpec {
    /// Sample period, s.
    pub dt: f64,
    pub max_iterations: u32,
    /// Convergence threshold on sum |e_g| over all samples and both axes, m.
    pub tolerance: f64,
    /// Constant COG height of the sway trajectory and the baseline, m.
    pub com_height: f64,
    /// Knee bend of the standing posture that defines `com_height` when it is not
    /// given, deg.
    pub baseline_knee_bend_deg: f64,
    /// How a straight-leg plan sets its waist height; absent for `constant_height`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub height_search: Option<HeightSearch>,
    /// The index of the search (`height_search: index` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub index: Option<KneeIndex>,
    /// rad/s^2
    pub knee_accel_limit: f64,
    /// rad/s^3 (absent in specs stored before it existed: the default).
    #[serde(default = "default_knee_jerk_limit")]
    pub knee_jerk_limit: f64,
    pub smoothing: Smoothing,
    /// k of Eq. 15 / Eq. 19.
    pub smoothing_k: f64,
    /// Initial and final double support, s.
    pub settle_s: f64,
    /// Ramp from and to the home posture, s (0 = off).
    pub ramp_s: f64,
    /// ZMP travel around the sole centre in single support, m.
    pub zmp_sweep: f64,
    /// Radius r of the Delta P_min search circle (Fig. 6), m: the initial per-sample
    /// step of the search (`height_search: index` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub circle_radius: Option<f64>,
    /// Delta H, the initial waist lowering step where the knee is straight, m
    /// (`height_search: index` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub delta_h: Option<f64>,
    /// e_th, the ZMP error above which a straight knee lowers the waist, m
    /// (`height_search: index` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub zmp_error_threshold: Option<f64>,
    /// k of Eq. 19 for the waist height field (`height_search: index` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub height_smoothing_k: Option<f64>,
    /// The waist attitude in single support (DESIGN 1.4a).
    #[serde(default)]
    pub waist_roll: WaistRoll,
    /// Largest waist roll, deg (`waist_roll: unload_hip` only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub waist_roll_limit_deg: Option<f64>,
    /// Constant forward lean of the waist, deg (0: upright, the paper).
    #[serde(default)]
    pub waist_pitch_deg: f64,
}

/// How explicit footsteps walk, resolved: a request has no field for these, so they
/// are the defaults of a regular gait.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FootstepGaitSpec {
    /// Double support before each step as a share of the step (SS + DS), (0, 1): each
    /// double support lasts its step's single support times r / (1 - r).
    pub double_support_ratio: f64,
    /// Peak sole lift of the swing foot, m.
    pub swing_height: f64,
}

impl FootstepGaitSpec {
    /// What a footsteps plan stored before `footstep_gait` existed walked with: the
    /// request defaults of then (double-support ratio 0.2, swing height 0.02 m). Kept
    /// as numbers, not as `request::defaults`, so the core does not depend on the
    /// request layer and an old row keeps meaning what it was planned with.
    pub const BEFORE_THE_FIELD: FootstepGaitSpec = FootstepGaitSpec {
        double_support_ratio: 0.2,
        swing_height: 0.02,
    };
}

/// Explicit footprints, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct FootstepsSpec {
    /// The first two are the initial stance (one per side); every later one has its
    /// single-support `duration`.
    pub footsteps: Vec<Footstep>,
    pub gait: FootstepGaitSpec,
}

/// Footstep source, resolved: a regular gait or explicit footprints.
#[derive(Clone, Debug, PartialEq)]
pub enum GaitSpec {
    Regular(RegularGaitSpec),
    Footsteps(FootstepsSpec),
}

/// A validated plan request with every default filled in. On the wire (and in the
/// store) it is [`PlanSpecWire`]: the gait is `gait` or `footsteps`, as in the request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PlanSpecWire", into = "PlanSpecWire")]
pub struct PlanSpec {
    pub robot: String,
    pub method: Method,
    pub gait: GaitSpec,
    pub options: OptionsSpec,
}

impl PlanSpec {
    /// The regular gait, if the plan walks one.
    pub fn regular_gait(&self) -> Option<&RegularGaitSpec> {
        match &self.gait {
            GaitSpec::Regular(g) => Some(g),
            GaitSpec::Footsteps(_) => None,
        }
    }
}

/// A validated plan request with every default filled in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanSpecWire {
    pub robot: String,
    pub method: Method,
    /// Exactly one of `gait` and `footsteps` is present.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gait: Option<RegularGaitSpec>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub footsteps: Option<Vec<Footstep>>,
    /// With `footsteps` only: the double-support ratio and swing height they walk
    /// with.
    // A request stored before this field existed lacks it: it was planned with the
    // defaults of then, `FootstepGaitSpec::BEFORE_THE_FIELD`, which `PlanSpec::try_from`
    // fills in.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub footstep_gait: Option<FootstepGaitSpec>,
    pub options: OptionsSpec,
}

/// The error of a stored or sent resolved request that does not name exactly one gait.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("a resolved plan request has exactly one of `gait` and `footsteps`; this one has {0}")]
pub struct GaitSpecError(&'static str);

impl TryFrom<PlanSpecWire> for PlanSpec {
    type Error = GaitSpecError;

    fn try_from(w: PlanSpecWire) -> Result<Self, GaitSpecError> {
        let gait = match (w.gait, w.footsteps, w.footstep_gait) {
            (Some(g), None, None) => GaitSpec::Regular(g),
            (None, Some(footsteps), gait) => GaitSpec::Footsteps(FootstepsSpec {
                footsteps,
                gait: gait.unwrap_or(FootstepGaitSpec::BEFORE_THE_FIELD),
            }),
            (Some(_), Some(_), _) => return Err(GaitSpecError("both")),
            (Some(_), None, Some(_)) => return Err(GaitSpecError("`gait` with `footstep_gait`")),
            (None, None, _) => return Err(GaitSpecError("neither")),
        };
        Ok(PlanSpec {
            robot: w.robot,
            method: w.method,
            gait,
            options: w.options,
        })
    }
}

impl From<PlanSpec> for PlanSpecWire {
    fn from(s: PlanSpec) -> Self {
        let (gait, footsteps, footstep_gait) = match s.gait {
            GaitSpec::Regular(g) => (Some(g), None, None),
            GaitSpec::Footsteps(f) => (None, Some(f.footsteps), Some(f.gait)),
        };
        PlanSpecWire {
            robot: s.robot,
            method: s.method,
            gait,
            footsteps,
            footstep_gait,
            options: s.options,
        }
    }
}

// The schema of a `PlanSpec` is that of its wire form, under the name `PlanSpec`.
impl utoipa::PartialSchema for PlanSpec {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        PlanSpecWire::schema()
    }
}

impl ToSchema for PlanSpec {
    fn name() -> std::borrow::Cow<'static, str> {
        "PlanSpec".into()
    }
    fn schemas(
        schemas: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        PlanSpecWire::schemas(schemas)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{Value, json};

    fn spec_json(gait: Value) -> Value {
        let mut v = json!({
            "robot": "hoap1",
            "method": "constant_height",
            "options": {
                "dt": 0.005, "max_iterations": 100, "tolerance": 1e-4, "com_height": 0.2,
                "baseline_knee_bend_deg": 40.0, "knee_accel_limit": 400.0, "knee_jerk_limit": 2e4,
                "smoothing": "correction", "smoothing_k": 0.0, "settle_s": 1.0, "ramp_s": 0.0,
                "zmp_sweep": 0.0, "waist_roll": "fixed", "waist_pitch_deg": 0.0
            }
        });
        for (k, x) in gait.as_object().unwrap() {
            v[k] = x.clone();
        }
        v
    }

    fn footsteps() -> Value {
        json!([
            {"x": 0.0, "y": 0.039, "yaw": 0.0, "side": "left", "duration": null},
            {"x": 0.0, "y": -0.039, "yaw": 0.0, "side": "right", "duration": null},
            {"x": 0.05, "y": 0.039, "yaw": 0.0, "side": "left", "duration": 1.6}
        ])
    }

    #[test]
    fn a_stored_row_without_exactly_one_gait_is_an_error() {
        let regular = json!({"steps": 2, "step_length": 0.05, "step_width": 0.078,
            "step_period": 2.0, "double_support_ratio": 0.2, "swing_height": 0.02,
            "turn_per_step": 0.0});
        let ok: PlanSpec = serde_json::from_value(spec_json(json!({"gait": regular}))).unwrap();
        assert!(ok.regular_gait().is_some());
        for (gait, what) in [
            (json!({}), "neither"),
            (json!({"gait": regular, "footsteps": footsteps()}), "both"),
            (
                json!({"gait": regular, "footstep_gait": {"double_support_ratio": 0.3, "swing_height": 0.01}}),
                "`footstep_gait`",
            ),
        ] {
            let e = serde_json::from_value::<PlanSpec>(spec_json(gait)).unwrap_err();
            assert!(e.to_string().contains(what), "{e}");
        }
    }

    #[test]
    fn footstep_gait_round_trips_and_an_old_row_walks_the_old_defaults() {
        let given = FootstepGaitSpec {
            double_support_ratio: 0.3,
            swing_height: 0.01,
        };
        let row = spec_json(json!({"footsteps": footsteps(), "footstep_gait": given}));
        let spec: PlanSpec = serde_json::from_value(row.clone()).unwrap();
        let GaitSpec::Footsteps(f) = &spec.gait else {
            panic!("{spec:?}")
        };
        assert_eq!(f.gait, given);
        assert_eq!(f.footsteps.len(), 3);
        assert_eq!(serde_json::to_value(&spec).unwrap(), row);
        // a row stored before knee_jerk_limit existed gets its default
        let mut before_jerk = row.clone();
        before_jerk["options"]
            .as_object_mut()
            .unwrap()
            .remove("knee_jerk_limit");
        let spec: PlanSpec = serde_json::from_value(before_jerk).unwrap();
        assert_eq!(spec.options.knee_jerk_limit, DEFAULT_KNEE_JERK_LIMIT);
        let old: PlanSpec =
            serde_json::from_value(spec_json(json!({"footsteps": footsteps()}))).unwrap();
        let GaitSpec::Footsteps(f) = &old.gait else {
            panic!("{old:?}")
        };
        assert_eq!(f.gait, FootstepGaitSpec::BEFORE_THE_FIELD);
        // A row stored before `waist_roll` and `waist_pitch_deg` existed walks at the
        // paper's fixed, upright attitude.
        let mut before = spec_json(json!({"footsteps": footsteps()}));
        let options = before["options"].as_object_mut().unwrap();
        options.remove("waist_roll");
        options.remove("waist_pitch_deg");
        let old: PlanSpec = serde_json::from_value(before).unwrap();
        assert_eq!(old.options.waist_roll, WaistRoll::Fixed);
        assert_eq!(old.options.waist_roll_limit_deg, None);
        assert_eq!(old.options.waist_pitch_deg, 0.0);
    }
}
