//! The plan request as clients send it (DESIGN section 2, `PlanRequest`), and its
//! validation into a [`PlanSpec`] with every default filled in.
//!
//! Unknown fields are rejected (`deny_unknown_fields`): a misspelt option silently
//! ignored would plan something the user did not ask for.

use crate::gait::robot::model::{Model, Side};
use crate::gait::robot::posture::{standing_cog_height, standing_hip_height};
use crate::gait::spec::{
    Footstep, FootstepGaitSpec, FootstepsSpec, GaitSpec, HeightSearch, KneeIndex, Method,
    OptionsSpec, PlanSpec, RegularGaitSpec, Smoothing, WaistRoll,
};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Most samples one plan may have (about 8 minutes at the default 5 ms): bounds memory
/// (a sample of a 20-joint robot is about 1 kB in RAM) and planning time.
pub const MAX_SAMPLES: usize = 100_000;
/// Most outer iterations one plan may ask for.
pub const MAX_ITERATIONS: u32 = 1_000;
/// Most sample-iterations (samples x max_iterations) one plan may cost; at about
/// 1-5 us each this keeps a plan under a minute or two of one core.
pub const MAX_SAMPLE_ITERATIONS: u64 = 20_000_000;
/// Most footsteps in a regular gait or an explicit list.
pub const MAX_STEPS: u32 = 1_000;

// The wire form of a `PlanRequest` (its schema is the API's `PlanRequest`): the gait
// is two keys here, one value there. The API reads this form so that the 422 for a
// body with both keys names the field `gait` (`PlanRequest::try_from`); a serde error
// could only name the body.
/// A gait request. Give at most one of `gait` and `footsteps`; with neither, the
/// request walks the default regular gait.
#[derive(Clone, Debug, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"robot": "hoap1", "method": "straight_leg", "gait": {"steps": 10, "step_length": 0.05}}))]
pub struct PlanRequestBody {
    /// Robot model name (default `hoap1`).
    pub robot: Option<String>,
    /// Planning method (default `straight_leg`).
    pub method: Option<Method>,
    /// A regular gait.
    pub gait: Option<RegularGait>,
    /// An explicit footstep list: the first two are the initial stance, one per side;
    /// then the footprints in the order they are placed, alternating sides.
    pub footsteps: Option<Vec<FootstepRequest>>,
    pub options: Option<PlanOptions>,
}

impl PlanRequestBody {
    /// The robot name this request asks for.
    pub fn robot_name(&self) -> &str {
        self.robot.as_deref().unwrap_or(defaults::ROBOT)
    }
}

/// What a request walks: a regular gait or explicit footsteps.
#[derive(Clone, Debug)]
pub enum GaitRequest {
    Regular(RegularGait),
    Footsteps(Vec<FootstepRequest>),
}

impl Default for GaitRequest {
    /// The default regular gait: a request with neither `gait` nor `footsteps`, `{}`
    /// included, walks it (DESIGN 2).
    fn default() -> Self {
        GaitRequest::Regular(RegularGait::default())
    }
}

/// A plan request (DESIGN section 2, `PlanRequest`), read from its wire form
/// [`PlanRequestBody`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(try_from = "PlanRequestBody", into = "PlanRequestBody")]
pub struct PlanRequest {
    /// Robot model name (default `hoap1`).
    pub robot: Option<String>,
    /// Planning method (default `straight_leg`).
    pub method: Option<Method>,
    pub gait: GaitRequest,
    pub options: Option<PlanOptions>,
}

impl TryFrom<PlanRequestBody> for PlanRequest {
    type Error = ValidationError;

    /// A body with both `gait` and `footsteps` is an error on `gait`; with neither it
    /// walks the default gait.
    fn try_from(b: PlanRequestBody) -> Result<Self, ValidationError> {
        let gait = match (b.gait, b.footsteps) {
            (Some(_), Some(_)) => {
                return Err(ValidationError::single(
                    "gait",
                    "give either gait or footsteps, not both",
                ));
            }
            (Some(g), None) => GaitRequest::Regular(g),
            (None, Some(list)) => GaitRequest::Footsteps(list),
            (None, None) => GaitRequest::default(),
        };
        Ok(PlanRequest {
            robot: b.robot,
            method: b.method,
            gait,
            options: b.options,
        })
    }
}

impl From<PlanRequest> for PlanRequestBody {
    fn from(r: PlanRequest) -> Self {
        let (gait, footsteps) = match r.gait {
            GaitRequest::Regular(g) => (Some(g), None),
            GaitRequest::Footsteps(list) => (None, Some(list)),
        };
        PlanRequestBody {
            robot: r.robot,
            method: r.method,
            gait,
            footsteps,
            options: r.options,
        }
    }
}

// The schema of a `PlanRequest` is that of its wire form, under the name `PlanRequest`.
impl utoipa::PartialSchema for PlanRequest {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        PlanRequestBody::schema()
    }
}

impl ToSchema for PlanRequest {
    fn name() -> std::borrow::Cow<'static, str> {
        "PlanRequest".into()
    }
    fn schemas(
        schemas: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        PlanRequestBody::schemas(schemas)
    }
}

/// A regular gait; every field is optional with the default shown.
#[derive(Clone, Debug, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RegularGait {
    /// Number of footsteps, first and last half steps included (default 10).
    #[schema(minimum = 1, maximum = 1000)]
    pub steps: Option<u32>,
    /// Forward distance between successive footprints, m (default 0.05).
    pub step_length: Option<f64>,
    /// Lateral distance between the sole centres, m (default: the hip spacing, 0.078 for hoap1).
    pub step_width: Option<f64>,
    /// Duration of one step (single plus double support), s (default 2.0).
    pub step_period: Option<f64>,
    /// Share of the step period in double support, in (0, 1) (default 0.2).
    pub double_support_ratio: Option<f64>,
    /// Peak sole lift of the swing foot, m (default 0.02).
    pub swing_height: Option<f64>,
    /// Heading change per step, rad (default 0).
    pub turn_per_step: Option<f64>,
}

/// One footprint of an explicit footstep list.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FootstepRequest {
    /// Sole centre x, m.
    pub x: f64,
    /// Sole centre y, m.
    pub y: f64,
    /// Foot yaw, rad (default 0).
    pub yaw: Option<f64>,
    pub side: Side,
    /// Single-support time of the step that places this foot, s (default: the gait's
    /// step period times (1 - double support ratio)).
    pub duration: Option<f64>,
}

/// Planner options; every field is optional with the default shown.
#[derive(Clone, Debug, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanOptions {
    /// Sample period, s (default 0.005).
    pub dt: Option<f64>,
    /// Outer iterations at most (default 100, as the paper).
    pub max_iterations: Option<u32>,
    /// Convergence threshold on sum |e_g|, m (default 1e-3).
    pub tolerance: Option<f64>,
    /// COG height of the sway trajectory and the baseline, m (default: the COG height
    /// of the robot standing at step width with knees bent `baseline_knee_bend_deg`).
    pub com_height: Option<f64>,
    /// Knee bend that defines the default `com_height`, deg (default 40).
    pub baseline_knee_bend_deg: Option<f64>,
    /// How a straight-leg plan sets its waist height (default `index`: the paper's
    /// search, which falls back to the reach ladder, reported in
    /// `metrics.height_search`, where it does not converge; `reach`: a smooth
    /// envelope below the Eq. 21 reach cap). Straight-leg plans only.
    pub height_search: Option<HeightSearch>,
    /// Index that drives the waist height (default `ksi`). `height_search: index` only.
    pub index: Option<KneeIndex>,
    /// Knee angular acceleration limit, rad/s^2 (default 500, as the paper): every
    /// knee, stance and swing. Straight-leg plans only.
    pub knee_accel_limit: Option<f64>,
    /// Knee jerk limit, rad/s^3 (default 1e4: at 5 ms samples the knee's acceleration
    /// steps by at most a tenth of the 500 rad/s^2 limit per sample). Straight-leg
    /// plans bound every knee's third differences by it, stance and swing, and bring
    /// a knee to straight with rate and acceleration going to 0. Straight-leg plans
    /// only.
    pub knee_jerk_limit: Option<f64>,
    /// First-loop smoothing (default `correction`).
    pub smoothing: Option<Smoothing>,
    /// k of Eq. 15 (default 0.05).
    pub smoothing_k: Option<f64>,
    /// Initial and final double support, s (default 1.0).
    pub settle_s: Option<f64>,
    /// Ramp from and to the home posture, s (default 0 = off).
    pub ramp_s: Option<f64>,
    /// ZMP travel around the sole centre in single support, m (default 0.01).
    pub zmp_sweep: Option<f64>,
    /// Radius of the Delta P_min search circle, the initial per-sample step, m
    /// (default 0.01 L, L the leg length: 0.002 on hoap1). `height_search: index` only.
    pub circle_radius: Option<f64>,
    /// Delta H, initial waist lowering where the knee is straight, m (default 0.005 L,
    /// L the leg length: 0.001 on hoap1). `height_search: index` only.
    pub delta_h: Option<f64>,
    /// e_th, ZMP error that lowers a straight-kneed waist, m (default 0.01 L, L the leg
    /// length: 0.002 on hoap1). `height_search: index` only.
    pub zmp_error_threshold: Option<f64>,
    /// k of Eq. 19 for the waist height field (default 1.0). `height_search: index`
    /// only.
    pub height_smoothing_k: Option<f64>,
    /// Waist attitude in single support (default `fixed`, the paper; `unload_hip`
    /// rolls the waist towards the stance leg to unload the stance hip, beyond the
    /// paper).
    pub waist_roll: Option<WaistRoll>,
    /// Largest waist roll, deg, in (0, 30] (default 15; the swing leg's reach may
    /// hold the roll lower). `waist_roll: unload_hip` only.
    pub waist_roll_limit_deg: Option<f64>,
    /// Constant forward lean of the waist, pelvis and trunk together, deg, in [-20,
    /// 20] (default 0: the paper's upright waist; positive leans forward). A robot
    /// whose trunk's centre of mass lies behind its hip line walks with straighter
    /// knees leaning forward: ROBOTIS's own OP3 walking module tilts its body 7 deg
    /// forward (`hip_pitch_offset`). Baseline and plan lean alike.
    pub waist_pitch_deg: Option<f64>,
}

/// Default values, in one place.
pub mod defaults {
    pub const ROBOT: &str = "hoap1";
    pub const STEPS: u32 = 10;
    pub const STEP_LENGTH: f64 = 0.05;
    pub const STEP_PERIOD: f64 = 2.0;
    pub const DOUBLE_SUPPORT_RATIO: f64 = 0.2;
    pub const SWING_HEIGHT: f64 = 0.02;
    pub const TURN_PER_STEP: f64 = 0.0;
    pub const WAIST_ROLL_LIMIT_DEG: f64 = crate::gait::spec::WAIST_ROLL_LIMIT_DEG;
    pub const DT: f64 = 0.005;
    pub const MAX_ITERATIONS: u32 = 100;
    pub const TOLERANCE: f64 = 1e-3;
    pub const BASELINE_KNEE_BEND_DEG: f64 = 40.0;
    pub const KNEE_ACCEL_LIMIT: f64 = 500.0;
    pub const KNEE_JERK_LIMIT: f64 = crate::gait::spec::DEFAULT_KNEE_JERK_LIMIT;
    pub const SMOOTHING_K: f64 = 0.05;
    pub const SETTLE_S: f64 = 1.0;
    pub const RAMP_S: f64 = 0.0;
    pub const ZMP_SWEEP: f64 = 0.01;
    /// The index search's lengths (`circle_radius`, `delta_h`,
    /// `zmp_error_threshold`) are these for a robot whose shorter leg is
    /// [`SEARCH_LEG_LENGTH`] long (hoap1, where they were fitted) and scale with the
    /// leg length elsewhere ([`search_length`]).
    pub const CIRCLE_RADIUS: f64 = 0.002;
    pub const DELTA_H: f64 = 0.001;
    pub const ZMP_ERROR_THRESHOLD: f64 = 0.002;
    /// Leg length (thigh + shank) at which the search lengths take the values above, m.
    pub const SEARCH_LEG_LENGTH: f64 = 0.2;

    /// A search length's default for `model`: `at_hoap1` times the model's shorter
    /// leg length over [`SEARCH_LEG_LENGTH`] (TALOS's ZMP errors, like its steps, are
    /// larger: at hoap1's 2 mm e_th its -Delta H kept acting and the index search did
    /// not converge in 100 iterations).
    pub fn search_length(at_hoap1: f64, model: &crate::gait::robot::model::Model) -> f64 {
        use crate::gait::robot::model::Side;
        let l = model
            .leg(Side::Left)
            .length()
            .min(model.leg(Side::Right).length());
        at_hoap1 * (l / SEARCH_LEG_LENGTH)
    }
    pub const HEIGHT_SMOOTHING_K: f64 = 1.0;
}

/// One rejected field: its JSON path and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FieldError {
    /// JSON path of the field, e.g. `gait.step_length` or `footsteps[3].x`.
    pub field: String,
    pub reason: String,
}

/// A request that validation rejected, with every problem found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}", .0.iter().map(|e| format!("{}: {}", e.field, e.reason)).collect::<Vec<_>>().join("; "))]
pub struct ValidationError(pub Vec<FieldError>);

impl ValidationError {
    pub fn single(field: impl Into<String>, reason: impl Into<String>) -> Self {
        ValidationError(vec![FieldError {
            field: field.into(),
            reason: reason.into(),
        }])
    }
}

struct Checker {
    errors: Vec<FieldError>,
}

impl Checker {
    fn fail(&mut self, field: &str, reason: String) {
        self.errors.push(FieldError {
            field: field.to_string(),
            reason,
        });
    }
    fn finite(&mut self, field: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.fail(field, format!("must be a finite number, got {v}"));
            false
        }
    }
    fn range(&mut self, field: &str, v: f64, lo: f64, hi: f64, unit: &str) {
        if self.finite(field, v) && !(lo..=hi).contains(&v) {
            self.fail(field, format!("must be in [{lo}, {hi}] {unit}, got {v}"));
        }
    }
    fn positive(&mut self, field: &str, v: f64, hi: f64, unit: &str) {
        if self.finite(field, v) && !(v > 0.0 && v <= hi) {
            self.fail(
                field,
                format!("must be positive and at most {hi} {unit}, got {v}"),
            );
        }
    }
}

/// The leg dimensions a request is checked against.
struct Legs {
    /// Lateral distance between the hip joints, m: the default step width.
    hip_spacing: f64,
    /// The shorter leg's length, m.
    length: f64,
}

impl Legs {
    fn of(model: &Model) -> Self {
        Legs {
            hip_spacing: model.leg(Side::Left).hip_in_base.y - model.leg(Side::Right).hip_in_base.y,
            length: model
                .leg(Side::Left)
                .length()
                .min(model.leg(Side::Right).length()),
        }
    }
}

impl PlanRequest {
    /// The robot name this request asks for.
    pub fn robot_name(&self) -> &str {
        self.robot.as_deref().unwrap_or(defaults::ROBOT)
    }

    /// The default request of DESIGN section 2: 10 steps of the default gait.
    pub fn default_request() -> Self {
        PlanRequest::default()
    }

    /// The regular gait, if the request walks one (to change its fields).
    pub fn regular_gait_mut(&mut self) -> Option<&mut RegularGait> {
        match &mut self.gait {
            GaitRequest::Regular(g) => Some(g),
            GaitRequest::Footsteps(_) => None,
        }
    }

    /// Validates against `model` (the robot this request names) and fills every
    /// default. Checks that need no planning: finiteness, ranges, reach, sample caps.
    /// The stages run in this order, which is the order of the errors: options, gait,
    /// COG height, reach, sample caps; the last two only when all before passed.
    pub fn resolve(&self, model: &Model) -> Result<PlanSpec, ValidationError> {
        let mut c = Checker { errors: Vec::new() };
        let o = self.options.clone().unwrap_or_default();
        let method = self.method.unwrap_or_default();
        let legs = Legs::of(model);
        let mut options = resolve_options(&mut c, method, &o, model);
        let (gait, stance_width) = match &self.gait {
            GaitRequest::Regular(g) => {
                let g = resolve_regular_gait(&mut c, g, model, &legs);
                let width = g.step_width;
                (GaitSpec::Regular(g), width)
            }
            GaitRequest::Footsteps(list) => {
                let (f, width) = resolve_footsteps(&mut c, list, model);
                (GaitSpec::Footsteps(f), width.unwrap_or(legs.hip_spacing))
            }
        };
        options.com_height = resolve_com_height(
            &mut c,
            o.com_height,
            model,
            &legs,
            stance_width,
            options.baseline_knee_bend_deg,
        );
        if let GaitSpec::Regular(g) = &gait
            && c.errors.is_empty()
        {
            check_reach(&mut c, g, model, &legs, options.baseline_knee_bend_deg);
        }
        if c.errors.is_empty() {
            check_sample_caps(&mut c, &gait, &options);
        }
        if !c.errors.is_empty() {
            return Err(ValidationError(c.errors));
        }
        Ok(PlanSpec {
            robot: self.robot_name().to_string(),
            method,
            gait,
            options,
        })
    }
}

/// The options, defaults filled in, except `com_height`: its default depends on the
/// stance width, so [`resolve_com_height`] sets it once the gait is resolved.
fn resolve_options(c: &mut Checker, method: Method, o: &PlanOptions, model: &Model) -> OptionsSpec {
    let bend_deg = o
        .baseline_knee_bend_deg
        .unwrap_or(defaults::BASELINE_KNEE_BEND_DEG);
    c.range(
        "options.baseline_knee_bend_deg",
        bend_deg,
        1.0,
        120.0,
        "deg",
    );
    let dt = o.dt.unwrap_or(defaults::DT);
    c.range("options.dt", dt, 1e-4, 0.05, "s");
    let max_iterations = o.max_iterations.unwrap_or(defaults::MAX_ITERATIONS);
    if max_iterations == 0 || max_iterations > MAX_ITERATIONS {
        c.fail(
            "options.max_iterations",
            format!("must be in [1, {MAX_ITERATIONS}], got {max_iterations}"),
        );
    }
    let tolerance = o.tolerance.unwrap_or(defaults::TOLERANCE);
    c.positive("options.tolerance", tolerance, 1.0, "m");
    let knee_accel_limit = o.knee_accel_limit.unwrap_or(defaults::KNEE_ACCEL_LIMIT);
    c.positive("options.knee_accel_limit", knee_accel_limit, 1e6, "rad/s^2");
    let knee_jerk_limit = o.knee_jerk_limit.unwrap_or(defaults::KNEE_JERK_LIMIT);
    c.positive("options.knee_jerk_limit", knee_jerk_limit, 1e8, "rad/s^3");
    let smoothing_k = o.smoothing_k.unwrap_or(defaults::SMOOTHING_K);
    c.range("options.smoothing_k", smoothing_k, 0.0, 10.0, "");
    let settle_s = o.settle_s.unwrap_or(defaults::SETTLE_S);
    c.positive("options.settle_s", settle_s, 60.0, "s");
    let ramp_s = o.ramp_s.unwrap_or(defaults::RAMP_S);
    c.range("options.ramp_s", ramp_s, 0.0, 60.0, "s");
    let zmp_sweep = o.zmp_sweep.unwrap_or(defaults::ZMP_SWEEP);
    c.range(
        "options.zmp_sweep",
        zmp_sweep,
        0.0,
        model.foot.length / 2.0,
        "m (half the sole length)",
    );
    let index_search = check_height_search(c, method, o);
    let search_length = |at_hoap1: f64| defaults::search_length(at_hoap1, model);
    let circle_radius = o
        .circle_radius
        .unwrap_or_else(|| search_length(defaults::CIRCLE_RADIUS));
    c.positive("options.circle_radius", circle_radius, 0.05, "m");
    let delta_h = o
        .delta_h
        .unwrap_or_else(|| search_length(defaults::DELTA_H));
    c.positive("options.delta_h", delta_h, 0.05, "m");
    let zmp_error_threshold = o
        .zmp_error_threshold
        .unwrap_or_else(|| search_length(defaults::ZMP_ERROR_THRESHOLD));
    c.positive("options.zmp_error_threshold", zmp_error_threshold, 0.1, "m");
    let height_smoothing_k = o.height_smoothing_k.unwrap_or(defaults::HEIGHT_SMOOTHING_K);
    c.range(
        "options.height_smoothing_k",
        height_smoothing_k,
        0.0,
        100.0,
        "",
    );
    let waist_roll_limit_deg = check_waist_roll(c, o);
    let waist_pitch_deg = o.waist_pitch_deg.unwrap_or(0.0);
    c.range(
        "options.waist_pitch_deg",
        waist_pitch_deg,
        -20.0,
        20.0,
        "deg",
    );
    // Only the options that apply are resolved (DESIGN 1.4).
    let applies = |v| index_search.then_some(v);
    OptionsSpec {
        dt,
        max_iterations,
        tolerance,
        // set by `resolve_com_height`
        com_height: 0.0,
        baseline_knee_bend_deg: bend_deg,
        height_search: (method == Method::StraightLeg).then(|| o.height_search.unwrap_or_default()),
        index: index_search.then(|| o.index.unwrap_or_default()),
        knee_accel_limit,
        knee_jerk_limit,
        smoothing: o.smoothing.unwrap_or_default(),
        smoothing_k,
        settle_s,
        ramp_s,
        zmp_sweep,
        circle_radius: applies(circle_radius),
        delta_h: applies(delta_h),
        zmp_error_threshold: applies(zmp_error_threshold),
        height_smoothing_k: applies(height_smoothing_k),
        waist_roll: o.waist_roll.unwrap_or_default(),
        waist_roll_limit_deg,
        waist_pitch_deg,
    }
}

/// `waist_roll_limit_deg` applies to `waist_roll: unload_hip` only (DESIGN 1.4a): given
/// with `fixed` it is an error naming it. Returns the resolved limit where it applies.
fn check_waist_roll(c: &mut Checker, o: &PlanOptions) -> Option<f64> {
    let roll = o.waist_roll.unwrap_or_default();
    if roll != WaistRoll::UnloadHip {
        if o.waist_roll_limit_deg.is_some() {
            c.fail(
                "options.waist_roll_limit_deg",
                format!(
                    "applies to waist_roll unload_hip only, not to waist_roll {}",
                    roll.name()
                ),
            );
        }
        return None;
    }
    let limit = o
        .waist_roll_limit_deg
        .unwrap_or(defaults::WAIST_ROLL_LIMIT_DEG);
    if c.finite("options.waist_roll_limit_deg", limit) && !(limit > 0.0 && limit <= 30.0) {
        c.fail(
            "options.waist_roll_limit_deg",
            format!("must be in (0, 30] deg, got {limit}"),
        );
    }
    Some(limit)
}

/// A regular gait, defaults filled in (the step width defaults to the hip spacing).
fn resolve_regular_gait(
    c: &mut Checker,
    g: &RegularGait,
    model: &Model,
    legs: &Legs,
) -> RegularGaitSpec {
    let spec = RegularGaitSpec {
        steps: g.steps.unwrap_or(defaults::STEPS),
        step_length: g.step_length.unwrap_or(defaults::STEP_LENGTH),
        step_width: g.step_width.unwrap_or(legs.hip_spacing),
        step_period: g.step_period.unwrap_or(defaults::STEP_PERIOD),
        double_support_ratio: g
            .double_support_ratio
            .unwrap_or(defaults::DOUBLE_SUPPORT_RATIO),
        swing_height: g.swing_height.unwrap_or(defaults::SWING_HEIGHT),
        turn_per_step: g.turn_per_step.unwrap_or(defaults::TURN_PER_STEP),
    };
    if spec.steps == 0 || spec.steps > MAX_STEPS {
        c.fail(
            "gait.steps",
            format!("must be in [1, {MAX_STEPS}], got {}", spec.steps),
        );
    }
    c.range(
        "gait.step_length",
        spec.step_length,
        -legs.length,
        legs.length,
        "m",
    );
    c.range(
        "gait.step_width",
        spec.step_width,
        model.foot.width,
        2.0 * legs.length,
        "m (at least the sole width, so the feet do not collide)",
    );
    c.positive("gait.step_period", spec.step_period, 60.0, "s");
    let r = spec.double_support_ratio;
    if c.finite("gait.double_support_ratio", r) && !(r > 0.0 && r < 1.0) {
        c.fail(
            "gait.double_support_ratio",
            format!("must be in (0, 1), got {r}"),
        );
    }
    c.range(
        "gait.swing_height",
        spec.swing_height,
        0.0,
        legs.length / 2.0,
        "m",
    );
    c.range("gait.turn_per_step", spec.turn_per_step, -0.5, 0.5, "rad");
    spec
}

/// An explicit footstep list, defaults filled in: a step's single support defaults to
/// that of the default regular gait, and the list walks with the default gait's
/// double-support ratio and swing height (the request has no field for them). Also
/// returns the initial stance width, where the footprints allow one.
fn resolve_footsteps(
    c: &mut Checker,
    list: &[FootstepRequest],
    model: &Model,
) -> (FootstepsSpec, Option<f64>) {
    let gait = FootstepGaitSpec {
        double_support_ratio: defaults::DOUBLE_SUPPORT_RATIO,
        swing_height: defaults::SWING_HEIGHT,
    };
    let default_ss = defaults::STEP_PERIOD * (1.0 - gait.double_support_ratio);
    let mut footsteps = Vec::with_capacity(list.len());
    if list.len() < 3 {
        c.fail(
            "footsteps",
            format!(
                "needs the two initial footprints and at least one step, got {} entries",
                list.len()
            ),
        );
    } else if list.len() as u64 > MAX_STEPS as u64 + 2 {
        c.fail(
            "footsteps",
            format!("at most {} entries, got {}", MAX_STEPS + 2, list.len()),
        );
    }
    for (i, f) in list.iter().enumerate() {
        let field = |n: &str| format!("footsteps[{i}].{n}");
        c.finite(&field("x"), f.x);
        c.finite(&field("y"), f.y);
        let yaw = f.yaw.unwrap_or(0.0);
        c.range(
            &field("yaw"),
            yaw,
            -std::f64::consts::PI * 8.0,
            std::f64::consts::PI * 8.0,
            "rad",
        );
        let duration = if i < 2 {
            if f.duration.is_some() {
                c.fail(
                    &field("duration"),
                    "the two initial footprints have no step duration".into(),
                );
            }
            None
        } else {
            let d = f.duration.unwrap_or(default_ss);
            c.positive(&field("duration"), d, 60.0, "s");
            Some(d)
        };
        if i >= 1 && list[i - 1].side == f.side {
            c.fail(
                &field("side"),
                format!(
                    "sides must alternate, but entries {} and {i} are both {}",
                    i - 1,
                    f.side.name()
                ),
            );
        }
        footsteps.push(Footstep {
            x: f.x,
            y: f.y,
            yaw,
            side: f.side,
            duration,
        });
    }
    let width = check_footstep_geometry(c, &footsteps, model);
    (FootstepsSpec { footsteps, gait }, width)
}

/// `options.com_height`, given or by default the COG height of the robot standing at
/// `stance_width` with its knees bent `bend_deg`.
fn resolve_com_height(
    c: &mut Checker,
    given: Option<f64>,
    model: &Model,
    legs: &Legs,
    stance_width: f64,
    bend_deg: f64,
) -> f64 {
    let com_height = given.unwrap_or_else(|| {
        standing_cog_height(model, stance_width, bend_deg.clamp(0.0, 120.0).to_radians())
    });
    c.positive(
        "options.com_height",
        com_height,
        2.0 * legs.length + 1.0,
        "m",
    );
    com_height
}

/// Reach: in double support the hip is between the feet; at the baseline's bent-knee
/// hip height h each ankle is step_length / 2 ahead or behind, so the leg must span
/// sqrt((s/2)^2 + h^2) <= L.
fn check_reach(c: &mut Checker, g: &RegularGaitSpec, model: &Model, legs: &Legs, bend_deg: f64) {
    let leg_length = legs.length;
    let h = standing_hip_height(model, g.step_width, bend_deg.to_radians());
    let reach = 2.0 * (leg_length * leg_length - h * h).max(0.0).sqrt();
    if g.step_length.abs() > reach {
        c.fail(
            "gait.step_length",
            format!(
                "{} m is longer than the legs reach: at the baseline hip height {h:.4} m the legs of {leg_length:.3} m span at most {reach:.4} m between the feet",
                g.step_length
            ),
        );
    }
}

/// The caps on samples and sample-iterations, from the timeline's length (the
/// timeline of `gait::pattern::footsteps`: settle, the steps, settle, and the ramps).
fn check_sample_caps(c: &mut Checker, gait: &GaitSpec, o: &OptionsSpec) {
    let (walking, field) = match gait {
        GaitSpec::Regular(g) => (g.steps as f64 * g.step_period, "gait.steps"),
        GaitSpec::Footsteps(f) => {
            // each step's double support is its single support times r / (1 - r)
            let r = f.gait.double_support_ratio;
            let single: f64 = f.footsteps.iter().filter_map(|s| s.duration).sum();
            (single * (1.0 + r / (1.0 - r)), "footsteps")
        }
    };
    let duration = walking + 2.0 * o.settle_s + 2.0 * o.ramp_s;
    let samples = (duration / o.dt).round() as u64 + 1;
    if samples > MAX_SAMPLES as u64 {
        c.fail(
            field,
            format!(
                "the plan would have {samples} samples ({duration:.1} s at dt = {} s); at most {MAX_SAMPLES} are allowed",
                o.dt
            ),
        );
    } else if samples * o.max_iterations as u64 > MAX_SAMPLE_ITERATIONS {
        c.fail(
            "options.max_iterations",
            format!(
                "{samples} samples x {} iterations exceeds the cap of {MAX_SAMPLE_ITERATIONS} sample-iterations",
                o.max_iterations
            ),
        );
    }
}

/// The options of the index search apply to `height_search: index` only, and
/// `height_search` and the knee limits to straight-leg plans only (DESIGN 1.4): one given explicitly where
/// it does not apply is an error naming it. Returns whether the index search runs.
fn check_height_search(c: &mut Checker, method: Method, o: &PlanOptions) -> bool {
    let search = match method {
        Method::ConstantHeight => {
            // (the knee limits shape the straight-leg waist motion; a constant-height
            // plan has none to shape)
            let given = [
                ("options.height_search", o.height_search.is_some()),
                ("options.knee_accel_limit", o.knee_accel_limit.is_some()),
                ("options.knee_jerk_limit", o.knee_jerk_limit.is_some()),
            ];
            for (field, _) in given.iter().filter(|(_, g)| *g) {
                c.fail(
                    field,
                    "applies to straight_leg plans only, not to method constant_height".into(),
                );
            }
            None
        }
        Method::StraightLeg => Some(o.height_search.unwrap_or_default()),
    };
    if search == Some(HeightSearch::Index) {
        return true;
    }
    let given = [
        ("options.index", o.index.is_some()),
        ("options.circle_radius", o.circle_radius.is_some()),
        ("options.delta_h", o.delta_h.is_some()),
        (
            "options.zmp_error_threshold",
            o.zmp_error_threshold.is_some(),
        ),
        ("options.height_smoothing_k", o.height_smoothing_k.is_some()),
    ];
    let context = match search {
        Some(s) => format!("height_search {}", s.name()),
        None => "method constant_height".to_string(),
    };
    for (field, _) in given.iter().filter(|(_, g)| *g) {
        c.fail(
            field,
            format!("applies to height_search index only, not to {context}"),
        );
    }
    false
}

/// Explicit footsteps: the initial pair must have left left of right; each new
/// footprint must lie on its own side of the stance foot (no crossed feet: at least a
/// sole width apart laterally in the stance foot's frame) and within reach of it.
/// Returns the initial stance width.
fn check_footstep_geometry(c: &mut Checker, steps: &[Footstep], model: &Model) -> Option<f64> {
    if steps.len() < 2
        || steps
            .iter()
            .any(|s| !s.x.is_finite() || !s.y.is_finite() || !s.yaw.is_finite())
    {
        return None;
    }
    let leg_length = model.leg(Side::Left).length();
    let mut width = None;
    for i in 1..steps.len() {
        let (prev, cur) = (steps[i - 1], steps[i]);
        if prev.side == cur.side {
            continue;
        }
        let (dx, dy) = (cur.x - prev.x, cur.y - prev.y);
        // cur in prev's foot frame
        let (s, co) = prev.yaw.sin_cos();
        let forward = co * dx + s * dy;
        let lateral = -s * dx + co * dy;
        let outward = cur.side.sign() * lateral; // positive when cur is on its own side
        if i == 1 {
            width = Some(outward);
        }
        if outward < model.foot.width {
            c.fail(
                &format!("footsteps[{i}].y"),
                format!(
                    "the {} foot must be at least {:.3} m (a sole width) to the {} of the {} foot, got {:.4} m: the feet would cross or collide",
                    cur.side.name(),
                    model.foot.width,
                    cur.side.name(),
                    prev.side.name(),
                    outward
                ),
            );
        }
        let dist = forward.hypot(outward);
        if dist > leg_length {
            c.fail(&format!("footsteps[{i}]"), format!("{dist:.4} m from the previous footprint is beyond the leg length {leg_length:.3} m"));
        }
    }
    width
}
