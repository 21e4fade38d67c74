//! Issue 13's physics checks of a straight-leg plan (DESIGN 1.4, the knee paragraph),
//! measured on the returned trajectory by finite differences of the joint angles:
//! every knee within the acceleration limit, every leg joint's third difference
//! (stance or swing, hip and ankle too) within the jerk bound, so no one-sample spike,
//! and the multi-body ZMP error at most 3 mm. The OP3 and TALOS cases are in
//! `robot::urdf_plan_tests`.

use super::joint_limiter::peak_derivatives;
use crate::gait::evaluation::dynamics::{DynamicsReport, add_dynamics};
use crate::gait::output::PlanOutput;
use crate::gait::planner::plan;
use crate::gait::robot::model::{Model, Side};
use crate::request::{PlanOptions, PlanRequest};

/// Largest multi-body ZMP error the issue allows, m (max, not RMS).
pub const ZMP_ERROR_MAX_M: f64 = 3e-3;

/// Relative slack of the derivative checks (the IK solves to 1e-11 m; the bounds are
/// met by the limiter to within rounding).
const SLACK: f64 = 1e-6;

/// One leg joint's angles over the plan, rad, and its name.
fn leg_joint_series(model: &Model, out: &PlanOutput, side: Side, k: usize) -> (String, Vec<f64>) {
    let qi = model.leg(side).q_indices[k];
    let name = out.trajectory.joints[qi].clone();
    (
        name,
        out.trajectory.samples.iter().map(|s| s.q[qi]).collect(),
    )
}

/// The peaks of a plan's leg joints: (knee peak |qdd| rad/s^2, stance knee peak
/// jerk, leg peak jerk rad/s^3 with the joint's name). A stance knee's jerk is taken
/// over the third differences whose four samples are all stance for that leg.
pub fn leg_peaks(model: &Model, out: &PlanOutput) -> (f64, f64, (f64, String)) {
    let dt = out.trajectory.dt;
    let (mut knee_acc, mut knee_jerk) = (0.0f64, 0.0f64);
    let mut leg_jerk = (0.0f64, String::new());
    let samples = &out.trajectory.samples;
    for side in Side::BOTH {
        for k in 0..6 {
            let (name, q) = leg_joint_series(model, out, side, k);
            let (acc, jerk) = peak_derivatives(&q, dt);
            if k == 3 {
                knee_acc = knee_acc.max(acc);
                for t in 1..q.len().saturating_sub(2) {
                    if (t - 1..=t + 2).all(|i| samples[i].support.is_stance(side)) {
                        let d3 = q[t + 2] - 3.0 * q[t + 1] + 3.0 * q[t] - q[t - 1];
                        knee_jerk = knee_jerk.max(d3.abs() / (dt * dt * dt));
                    }
                }
            }
            if jerk > leg_jerk.0 {
                leg_jerk = (jerk, name);
            }
        }
    }
    (knee_acc, knee_jerk, leg_jerk)
}

/// The checks every robot's straight-leg plan must pass (issue 13).
pub fn assert_knee_physics(
    label: &str,
    model: &Model,
    spec_accel: f64,
    spec_jerk: f64,
    out: &PlanOutput,
) {
    let (knee_acc, knee_jerk, (leg_jerk, joint)) = leg_peaks(model, out);
    let m = &out.metrics;
    assert_eq!(
        m.knee_shaped,
        Some(true),
        "{label}: the knee shaping did not settle"
    );
    eprintln!(
        "{label}: knee peak |qdd| {knee_acc:.1} rad/s^2, stance knee peak jerk {knee_jerk:.3e}, leg peak jerk {leg_jerk:.3e} rad/s^3 ({joint}), ZMP error max {:.3} mm, knee torque RMS {:.4} N m (baseline {:.4}), energy/cycle {:?} J (baseline {:?}), spells/cycle {:?}, {} iterations ({} run, {:?})",
        m.zmp_error_max_m * 1e3,
        m.knee_torque_rms_nm.unwrap_or(f64::NAN),
        m.baseline
            .as_ref()
            .and_then(|b| b.knee_torque_rms_nm)
            .unwrap_or(f64::NAN),
        m.energy_per_cycle_j,
        m.baseline.as_ref().and_then(|b| b.energy_per_cycle_j),
        m.knee_straight_spells_per_cycle,
        m.iterations,
        m.iterations_run,
        m.height_search
    );
    assert!(
        knee_acc <= spec_accel * (1.0 + SLACK),
        "{label}: a knee accelerates at {knee_acc:.1} rad/s^2 (limit {spec_accel})"
    );
    // |Delta^3 q| <= jerk dt^3 for every leg joint, stance or swing: no one-sample
    // spike and no acceleration step between samples.
    assert!(
        knee_jerk <= spec_jerk * (1.0 + SLACK),
        "{label}: a stance knee has a jerk of {knee_jerk:.3e} rad/s^3 (bound {spec_jerk:.1e})"
    );
    assert!(
        leg_jerk <= spec_jerk * (1.0 + SLACK),
        "{label}: {joint} has a jerk of {leg_jerk:.3e} rad/s^3 (bound {spec_jerk:.1e})"
    );
    assert!(
        m.zmp_error_max_m <= ZMP_ERROR_MAX_M,
        "{label}: the multi-body ZMP error reaches {:.3} mm",
        m.zmp_error_max_m * 1e3
    );
}

/// The share of the cycle's electrical energy that the reflected rotor inertia
/// (J_m G^2 qdd, energy module) adds: 1 - rigid / nominal.
pub fn rotor_energy_share(model: &Model, out: &PlanOutput) -> f64 {
    let mut traj = out.trajectory.clone();
    let mut metrics = out.metrics.clone();
    let r: DynamicsReport = add_dynamics(model, &mut traj, &mut metrics).expect("dynamics");
    let (nominal, rigid) = (
        r.energy_per_cycle_j.expect("a walking cycle"),
        r.energy_per_cycle_rigid_j.expect("a walking cycle"),
    );
    1.0 - rigid / nominal
}

/// hoap1 and the default request with `options`: its plan and the knee bounds.
fn hoap1_plan(options: PlanOptions) -> (Model, PlanOutput, f64, f64) {
    let mut r = PlanRequest::default_request();
    r.options = Some(options);
    hoap1_plan_of_request(r)
}

/// hoap1 and a request given as JSON (DESIGN 2): its plan and the knee bounds.
fn hoap1_plan_of(request: serde_json::Value) -> (Model, PlanOutput, f64, f64) {
    hoap1_plan_of_request(serde_json::from_value(request).unwrap())
}

fn hoap1_plan_of_request(r: PlanRequest) -> (Model, PlanOutput, f64, f64) {
    let model = crate::gait::robot::hoap1::model();
    let spec = r.resolve(&model).unwrap();
    let (a, j) = (spec.options.knee_accel_limit, spec.options.knee_jerk_limit);
    let out = plan(&model, &spec, &mut |_| true).unwrap();
    (model, out, a, j)
}

/// hoap1's default plan: the knee physics, from the index search (the knee-shaping
/// stage converges; a fallback would hide a shaping that fails).
#[test]
fn hoap1_default_plan_has_knees_that_stop_smoothly() {
    let (model, out, a, j) = hoap1_plan(PlanOptions::default());
    assert!(j <= 2e4, "the default jerk bound is {j}");
    assert_knee_physics("hoap1", &model, a, j, &out);
    assert!(out.metrics.converged, "{:?}", out.metrics.stop_reason);
    assert_eq!(out.metrics.height_search.as_deref(), Some("index"));
}

/// `options.knee_jerk_limit` and `options.knee_accel_limit` each change the plan, and
/// each plan keeps its own bounds (all the knee physics, every leg joint's jerk too).
#[test]
fn the_knee_limits_change_the_plan_and_bound_it() {
    let (model, default, _, _) = hoap1_plan(PlanOptions::default());
    let left_knee = |o: &PlanOutput| -> Vec<f64> {
        o.trajectory
            .samples
            .iter()
            .map(|s| s.q[model.leg(Side::Left).q_indices[3]])
            .collect()
    };
    for (label, options) in [
        (
            "knee_jerk_limit 2e4",
            PlanOptions {
                knee_jerk_limit: Some(2e4),
                ..Default::default()
            },
        ),
        (
            "knee_accel_limit 250",
            PlanOptions {
                knee_accel_limit: Some(250.0),
                ..Default::default()
            },
        ),
    ] {
        let (_, other, a, j) = hoap1_plan(options);
        assert!(a == 250.0 || j == 2e4, "{label}: {a} {j}");
        assert_knee_physics(label, &model, a, j, &other);
        assert_ne!(left_knee(&other), left_knee(&default), "{label}");
    }
}

/// Bad jerk limits are refused naming the field.
#[test]
fn a_bad_jerk_limit_is_refused_naming_the_field() {
    let model = crate::gait::robot::hoap1::model();
    for bad in [0.0, -1e4, f64::NAN, 1e9] {
        let mut r = PlanRequest::default_request();
        r.options = Some(PlanOptions {
            knee_jerk_limit: Some(bad),
            ..Default::default()
        });
        let err = r.resolve(&model).unwrap_err();
        assert!(
            err.0
                .iter()
                .any(|e| e.field == "options.knee_jerk_limit" && !e.reason.is_empty()),
            "{bad}: {err:?}"
        );
    }
}

/// Where the knee limiter's passes do not settle (the two legs' waist targets keep
/// moving each other), the smooth waist shapes the knees: a short gait's, a turning
/// footstep plan's (the digest's), and the default gait's at a half and a quarter of
/// the default jerk bound. Each keeps all the knee physics.
#[test]
fn the_smooth_waist_shapes_the_knees_where_the_limiter_does_not_settle() {
    let footsteps = serde_json::json!([
        {"x": 0.0, "y": 0.039, "side": "left"}, {"x": 0.0, "y": -0.039, "side": "right"},
        {"x": 0.05, "y": 0.045, "yaw": 0.1, "side": "left", "duration": 1.2},
        {"x": 0.1, "y": -0.035, "yaw": 0.1, "side": "right"},
        {"x": 0.1, "y": 0.045, "yaw": 0.1, "side": "left"}
    ]);
    for (label, request) in [
        (
            "4 steps of 0.03 m at 1 s",
            serde_json::json!({"gait": {"steps": 4, "step_length": 0.03, "step_period": 1.0}}),
        ),
        (
            "a turning footstep plan",
            serde_json::json!({"footsteps": footsteps}),
        ),
        (
            "knee_jerk_limit 5e3",
            serde_json::json!({"gait": {}, "options": {"knee_jerk_limit": 5e3}}),
        ),
        (
            "knee_jerk_limit 2.5e3",
            serde_json::json!({"gait": {}, "options": {"knee_jerk_limit": 2.5e3}}),
        ),
    ] {
        let (model, out, a, j) = hoap1_plan_of(request);
        assert_knee_physics(label, &model, a, j, &out);
    }
}

/// The knees' energy saving of one walking cycle (DESIGN 1.5): 1 - (l_knee + r_knee)
/// of the plan over its baseline's.
fn knees_saving(out: &PlanOutput) -> f64 {
    let knees = |m: &crate::gait::output::Metrics| {
        let joints = m
            .joint_energy_per_cycle_j
            .as_ref()
            .expect("a walking cycle");
        joints["l_knee"] + joints["r_knee"]
    };
    let baseline = out.metrics.baseline.as_ref().expect("a straight-leg plan");
    1.0 - knees(&out.metrics) / knees(baseline)
}

/// What bounds the knees' saving on hoap1's default request (README, "What bounds the
/// knees' saving"): the reach (Eq. 21) at the start of single support, where the
/// trailing leg, still on the ground and straight, holds the waist below where the
/// stance leg would be straight. The reach ladder, which puts the waist at the highest
/// smooth height every leg reaches, saves within 3 points of the index search (48.9 %
/// and 49.5 %); a ZMP sweep of half the step length puts the COG further back at
/// lift-off, the two legs share the reach, and the same index search saves 10 points
/// more (68.7 %).
#[test]
fn the_reach_bounds_the_knees_saving_and_a_wider_zmp_sweep_lifts_it() {
    let (_, index, _, _) = hoap1_plan(PlanOptions::default());
    let (_, reach, _, _) =
        hoap1_plan_of(serde_json::json!({"gait": {}, "options": {"height_search": "reach"}}));
    let (_, wide, _, _) =
        hoap1_plan_of(serde_json::json!({"gait": {}, "options": {"zmp_sweep": 0.025}}));
    let (s_index, s_reach, s_wide) = (
        knees_saving(&index),
        knees_saving(&reach),
        knees_saving(&wide),
    );
    eprintln!(
        "knees' saving: index {:.1} %, reach {:.1} %, index at zmp_sweep 0.025 m {:.1} %",
        100.0 * s_index,
        100.0 * s_reach,
        100.0 * s_wide
    );
    assert_eq!(index.metrics.height_search.as_deref(), Some("index"));
    assert_eq!(reach.metrics.height_search.as_deref(), Some("reach"));
    assert_eq!(wide.metrics.height_search.as_deref(), Some("index"));
    assert!(
        (s_index - s_reach).abs() < 0.03,
        "the index search's knees' saving {s_index:.3} is not within 3 points of the reach cap's {s_reach:.3}"
    );
    assert!(
        s_wide > s_index + 0.10,
        "zmp_sweep 0.025 m saves {s_wide:.3} at the knees, not 10 points more than the default's {s_index:.3}"
    );
}
