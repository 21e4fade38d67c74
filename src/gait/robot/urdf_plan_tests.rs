//! Issue 8's acceptance tests: straight-legged walking (the default method) for the
//! real robots of `robots/`, each next to its own constant-height baseline.
//! A missing model fails loudly (see [`shared_urdf`]).

use crate::gait::evaluation::limits::check_joint_limits;
use crate::gait::output::{PlanError, PlanOutput};
use crate::gait::planner::plan;
use crate::gait::robot::model::Model;
use crate::gait::robot::urdf::tests::{import_shared, scaled_request};
use crate::gait::spec::Method;

/// Steps of the test gait: two full steps between the half steps, so a walking cycle
/// (right touch-down to right touch-down) exists for the energy figure.
const TEST_STEPS: u32 = 6;

/// Least distance of the ZMP from the support polygon's edge, m (issue 3's figure).
const ZMP_MARGIN_MIN_M: f64 = 0.005;

/// The regular gait a test plans.
#[derive(Clone, Copy, Debug)]
enum TestGait {
    /// The default request's gait (the hoap1-sized default step 0.05 m, swing 0.02 m,
    /// step width the hip spacing, step period 2 s).
    Default,
    /// The gait of [`scaled_request`]: step 0.2 L, swing 0.06 L (NAO: 1 s steps).
    Scaled,
}

/// A straight-leg plan of `file` with `gait`, [`TEST_STEPS`] steps.
///
/// Which gait each robot gets is what plans today (see the report of issue 8): OP3
/// converges on the scaled gait but not on the default (its 0.05 m step, 0.23 L,
/// leaves a one-sample ZMP spike the loop does not remove); TALOS converges on the
/// default but its waist solve fails on the scaled gait (the COG target height
/// overshoots what its legs reach).
fn straight_leg(model: &Model, file: &str, gait: TestGait) -> Result<PlanOutput, PlanError> {
    let mut req = match gait {
        TestGait::Default => {
            let mut r = crate::request::PlanRequest::default_request();
            r.robot = Some(model.name.clone());
            r
        }
        TestGait::Scaled => scaled_request(model, Method::StraightLeg),
    };
    req.regular_gait_mut().unwrap().steps = Some(TEST_STEPS);
    let spec = req
        .resolve(model)
        .unwrap_or_else(|e| panic!("{file}: the test request does not resolve: {e}"));
    assert_eq!(spec.method, Method::StraightLeg, "the default method");
    plan(model, &spec, &mut |_| true)
}

/// Converged, the ZMP at least 5 mm inside the support polygon, every joint inside its
/// position, velocity and effort limits.
fn assert_plans(file: &str, model: &Model, out: &PlanOutput) {
    let m = &out.metrics;
    let b = m
        .baseline
        .as_ref()
        .unwrap_or_else(|| panic!("{file}: a straight-leg plan carries its baseline"));
    eprintln!(
        "{file}: {} iterations ({:?}), ZMP error RMS {:.3} mm, margin {:.1} mm, energy/cycle {:?} J against {:?} J, knee torque RMS {:?} against {:?} N m, straight spells/cycle {:?}, torque/limit {:?}",
        m.iterations,
        m.stop_reason,
        m.zmp_error_rms_m * 1e3,
        m.zmp_margin_min_m * 1e3,
        m.energy_per_cycle_j,
        b.energy_per_cycle_j,
        m.knee_torque_rms_nm,
        b.knee_torque_rms_nm,
        m.knee_straight_spells_per_cycle,
        m.torque_limit_ratio_max,
    );
    assert!(m.converged, "{file}: not converged: {:?}", m.stop_reason);
    assert!(
        m.zmp_margin_min_m >= ZMP_MARGIN_MIN_M,
        "{file}: the ZMP comes {:.2} mm from the support polygon's edge (at least {} mm asked)",
        m.zmp_margin_min_m * 1e3,
        ZMP_MARGIN_MIN_M * 1e3
    );
    // The planner refuses a trajectory that breaks a position or velocity limit; check
    // the returned one again so a planner that stopped checking fails here.
    check_joint_limits(model, &out.trajectory)
        .unwrap_or_else(|e| panic!("{file}: joint limits broken: {e}"));
    let ratio = m
        .torque_limit_ratio_max
        .unwrap_or_else(|| panic!("{file}: no torque figures"));
    assert!(
        ratio <= 1.0,
        "{file}: a joint torque exceeds its effort limit ({ratio:.3} of it)"
    );
}

/// What issue 8 asks of OP3 and TALOS: [`assert_plans`], and less electrical energy
/// per walking cycle than the constant-height baseline.
fn assert_walks_straight_legged(file: &str, model: &Model, out: &PlanOutput) {
    assert_plans(file, model, out);
    let m = &out.metrics;
    let energy = m
        .energy_per_cycle_j
        .unwrap_or_else(|| panic!("{file}: no energy per cycle"));
    let baseline = m
        .baseline
        .as_ref()
        .and_then(|b| b.energy_per_cycle_j)
        .unwrap_or_else(|| panic!("{file}: no baseline energy per cycle"));
    assert!(
        energy < baseline,
        "{file}: straight-legged walking takes {energy:.3} J per cycle, the constant-height baseline {baseline:.3} J"
    );
}

#[test]
fn op3_walks_straight_legged_on_less_energy_than_its_baseline() {
    let file = "robotis_op3.urdf";
    let model = import_shared(file).model;
    let out =
        straight_leg(&model, file, TestGait::Scaled).unwrap_or_else(|e| panic!("{file}: {e}"));
    assert_walks_straight_legged(file, &model, &out);
    // the index search (the default) makes OP3's plan, stationary (DESIGN 1.4)
    assert_eq!(
        out.metrics.height_search.as_deref(),
        Some("index"),
        "{file}"
    );
    assert_eq!(out.metrics.height_stationary, Some(true), "{file}");
}

#[test]
fn talos_walks_straight_legged_on_less_energy_than_its_baseline() {
    let file = "talos_reduced.urdf";
    let model = import_shared(file).model;
    let out =
        straight_leg(&model, file, TestGait::Default).unwrap_or_else(|e| panic!("{file}: {e}"));
    assert_walks_straight_legged(file, &model, &out);
    // The index search makes TALOS's plan with the search lengths scaled by its leg
    // (at hoap1's e_th of 2 mm its -Delta H kept re-exciting the x/y loop, the search
    // did not settle in 100 iterations and the running minimum at h = 2 made the plan).
    let spec = {
        let mut r = crate::request::PlanRequest::default_request();
        r.robot = Some(model.name.clone());
        r.resolve(&model).unwrap()
    };
    let l = model.leg(crate::gait::robot::model::Side::Left).length();
    let e_th = spec.options.zmp_error_threshold.unwrap();
    assert!(
        (e_th - 0.002 * l / 0.2).abs() < 1e-12,
        "{file}: e_th {e_th} m, L {l} m"
    );
    assert_eq!(
        out.metrics.height_search.as_deref(),
        Some("index"),
        "{file}"
    );
    assert_reports_its_height_search(file, &out);
}

/// A plan of the default `height_search: index` says what made it: `index` with the
/// search's stationarity, or a fallback `reach:<envelope>` without it.
fn assert_reports_its_height_search(file: &str, out: &PlanOutput) {
    let m = &out.metrics;
    match m.height_search.as_deref() {
        Some("index") => assert_eq!(m.height_stationary, Some(true), "{file}"),
        Some(s) if s.starts_with("reach:") => {
            assert_eq!(m.height_stationary, None, "{file}: {s}");
            assert!(m.iterations_run > m.iterations + 1, "{file}: {s}");
        }
        other => panic!("{file}: height_search {other:?}"),
    }
}

/// NAO's hip yaw-pitch joint is shared by both legs; the import locks it (see
/// `nao_imports_with_its_coupled_hip_locked`), leaving each leg five joints. A plan
/// either walks (converged, ZMP margin, limits; issue 8 asks no energy saving of NAO,
/// and with the default servo it has none) or fails with an error that names the locked joint
/// and says why the leg cannot follow.
#[test]
fn nao_walks_straight_legged_or_says_its_coupled_hip_is_in_the_way() {
    let file = "nao_v50.urdf";
    let model = import_shared(file).model;
    match straight_leg(&model, file, TestGait::Scaled) {
        Ok(out) => assert_plans(file, &model, &out),
        Err(e) => {
            let e = e.to_string();
            eprintln!("{file}: {e}");
            // DESIGN 1.5: a plan beyond its drive fails, naming the joint (NAO's knee
            // on the 4 kg to 20 kg class default drive)
            let drive = e.contains("Knee") && e.contains("drive cannot deliver");
            assert!(
                drive
                    || (e.contains("'LHipYawPitch' is locked")
                        || e.contains("'RHipYawPitch' is locked"))
                        && e.contains("cannot take the commanded foot pose"),
                "{file}: the error does not explain itself by the coupled hip yaw-pitch joint: {e}"
            );
        }
    }
}

/// A URDF robot (its analytic leg IK following the hip centre about the offset yaw
/// axis) with `waist_roll: unload_hip` (DESIGN 1.4a): OP3 on
/// its scaled gait rolls its waist towards the stance leg, still plans (converged, ZMP
/// margin, limits), keeps the multi-body ZMP error within 3 mm, and its rolling
/// baseline rolls as the plan does. It keeps the standard swing path
/// (`planner::plan`): with the rolling one (a sooner lift, passing the stance foot
/// closer) its knee drive cannot carry the swing.
#[test]
fn op3_rolls_its_waist_and_still_walks() {
    let file = "robotis_op3.urdf";
    let model = import_shared(file).model;
    let mut req = scaled_request(&model, Method::StraightLeg);
    req.regular_gait_mut().unwrap().steps = Some(TEST_STEPS);
    let mut o = req.options.take().unwrap_or_default();
    o.waist_roll = Some(crate::gait::spec::WaistRoll::UnloadHip);
    req.options = Some(o);
    let spec = req.resolve(&model).unwrap();
    let out = plan(&model, &spec, &mut |_| true).unwrap_or_else(|e| panic!("{file}: {e}"));
    assert_plans(file, &model, &out);
    let m = &out.metrics;
    assert!(
        m.waist_roll_max_deg > 5.0,
        "{file}: {}",
        m.waist_roll_max_deg
    );
    assert!(m.zmp_error_max_m <= 3e-3, "{file}: {}", m.zmp_error_max_m);
    let base = &out.baseline.as_ref().unwrap().trajectory;
    for (a, b) in out.trajectory.samples.iter().zip(&base.samples) {
        assert!(
            (a.waist[3] - b.waist[3]).abs() < 1e-12,
            "{file}: t = {}",
            a.t
        );
    }
    use crate::gait::spec::SwingPath;
    assert_eq!(m.swing_path, SwingPath::Standard);
    let rolling = crate::gait::pattern::straight_leg::plan_straight_leg(
        &model,
        &spec,
        SwingPath::UnloadHip,
        &mut |_| true,
    );
    match rolling {
        Err(PlanError::Drive { joint, rating, .. }) => {
            assert!(joint.ends_with("knee"), "{joint}");
            assert_eq!(rating, crate::gait::output::DriveRating::RmsTorque);
        }
        other => panic!(
            "{file}: the rolling swing path: {:?}",
            other.map(|o| o.metrics)
        ),
    }
}

/// OP3 as issue 13 accepts it: the foot 0.0305 m deep, 0.12 x 0.066 m.
fn op3_acceptance_model() -> (&'static str, Model) {
    use crate::gait::robot::urdf::tests::shared_urdf;
    use crate::gait::robot::urdf::{FootOptions, model_from_urdf};
    let file = "robotis_op3.urdf";
    let mut options = crate::gait::robot::urdf::tests::shared_options(file);
    options.foot = FootOptions {
        sole_depth: Some(0.0305),
        length: Some(0.12),
        width: Some(0.066),
        center_offset_x: Some(-0.0001),
    };
    let model = model_from_urdf(file, &shared_urdf(file), &options)
        .unwrap_or_else(|e| panic!("{file}: {e}"))
        .model;
    (file, model)
}

/// Issue 13's OP3 gait: the default request with 8 steps of 0.03 m.
fn op3_acceptance_request(op3: &Model) -> crate::request::PlanRequest {
    let mut req = crate::request::PlanRequest::default_request();
    req.robot = Some(op3.name.clone());
    let gait = req.regular_gait_mut().unwrap();
    gait.steps = Some(8);
    gait.step_length = Some(0.03);
    req
}

/// OP3 turning 0.1 rad a step by the index search: the hip yaw turns OP3's hip
/// centre about its yaw axis 0.1 mm away, and the analytic IK follows it, so every
/// foot takes its commanded pose (a bent leg within 1e-9 m and rad; a straight one,
/// the Eq. 21 clamp, within 1e-5 m along the leg, where reach is judged from the hip
/// centre at q1 = 0 as the waist's height bound judges it: judged from the turned
/// centre, the clamp's straight leg was 1e-6 m beyond reach and the plan failed).
#[test]
fn op3_turns_by_the_index_search_with_its_analytic_ik() {
    use crate::gait::robot::model::{Side, pose_xyz_rpy};
    use crate::gait::robot::numeric_ik::foot_pose_miss;
    let (file, op3) = op3_acceptance_model();
    assert!(Side::BOTH.iter().all(|&s| op3.leg(s).analytic_ik));
    let mut req = op3_acceptance_request(&op3);
    req.regular_gait_mut().unwrap().turn_per_step = Some(0.1);
    let spec = req.resolve(&op3).unwrap();
    let out = plan(&op3, &spec, &mut |_| true).unwrap_or_else(|e| panic!("{file}: {e}"));
    assert_plans(file, &op3, &out);
    assert_eq!(out.metrics.height_search.as_deref(), Some("index"));
    let (mut yaw, mut bent, mut straight) = (0.0f64, (0.0f64, 0.0f64), 0.0f64);
    for s in &out.trajectory.samples {
        let waist = pose_xyz_rpy(&s.waist);
        for side in Side::BOTH {
            let leg = op3.leg(side);
            let q: [f64; 6] = std::array::from_fn(|k| s.q[leg.q_indices[k]]);
            yaw = yaw.max(q[0].abs());
            let foot = pose_xyz_rpy(match side {
                Side::Left => &s.feet.left,
                Side::Right => &s.feet.right,
            });
            let (dp, dr) = foot_pose_miss(&op3, side, &waist, &foot, &q);
            if leg.axis_sign[3] * q[3] > 1e-6 {
                bent = (bent.0.max(dp), bent.1.max(dr));
            } else {
                straight = straight.max(dp);
            }
        }
    }
    assert!(yaw > 0.03, "{file}: hip yaw up to {yaw} rad");
    assert!(
        bent.0 < 1e-9 && bent.1 < 1e-9,
        "{file}: bent legs miss by {bent:?}"
    );
    assert!(
        straight < 1e-5,
        "{file}: straight legs miss by {straight} m"
    );
}

/// Issue 13's straight spells on OP3's acceptance gait. Upright, OP3's body COM 15 mm
/// behind its hip line puts its hips 75 % of the way to the front foot at touch-down,
/// so the landing knee arrives 11 deg bent: one straight spell a stance (1.4 a cycle).
/// Leaning the waist 7 deg forward, as ROBOTIS's own walking module does
/// (`hip_pitch_offset`), brings that COM over the hips: the index search keeps both
/// spells a stance, with the same knee physics and every limit.
#[test]
fn op3_leaning_forward_as_robotis_does_keeps_two_straight_spells() {
    use crate::gait::pattern::knee_physics_tests::assert_knee_physics;
    let (file, op3) = op3_acceptance_model();
    let planned = |pitch: f64| {
        let mut req = op3_acceptance_request(&op3);
        let mut o = req.options.take().unwrap_or_default();
        o.waist_pitch_deg = Some(pitch);
        req.options = Some(o);
        let spec = req.resolve(&op3).unwrap();
        let out = plan(&op3, &spec, &mut |_| true).unwrap_or_else(|e| panic!("{file}: {e}"));
        (spec, out)
    };
    let (_, upright) = planned(0.0);
    let (spec, leaning) = planned(7.0);
    let m = &leaning.metrics;
    assert_eq!(m.height_search.as_deref(), Some("index"), "{file}");
    let (leaning_spells, upright_spells) = (
        m.knee_straight_spells_per_cycle.unwrap(),
        upright.metrics.knee_straight_spells_per_cycle.unwrap(),
    );
    assert!(
        leaning_spells >= 2.0,
        "{file}: {leaning_spells} spells a cycle leaning 7 deg"
    );
    assert!(
        upright_spells < 2.0,
        "{file}: upright {upright_spells} spells a cycle"
    );
    for s in &leaning.trajectory.samples {
        assert!(
            (s.waist[4] - 7f64.to_radians()).abs() < 1e-12,
            "t = {}",
            s.t
        );
    }
    assert_plans(file, &op3, &leaning);
    let o = &spec.options;
    assert_knee_physics(file, &op3, o.knee_accel_limit, o.knee_jerk_limit, &leaning);
}

/// Issue 13's physics checks on OP3 (8 steps of 0.03 m; the foot 0.0305 m deep, 0.12
/// x 0.066 m) and TALOS (its acceptance gait): every knee within the acceleration
/// limit, every leg joint's jerk within the bound (so no leg IK solution jumps for
/// one sample), the multi-body ZMP error at most 3 mm (see
/// `pattern::knee_physics_tests`).
#[test]
fn op3_and_talos_knees_stop_smoothly() {
    use crate::gait::pattern::knee_physics_tests::{assert_knee_physics, rotor_energy_share};
    let (file, op3) = op3_acceptance_model();
    let spec = op3_acceptance_request(&op3).resolve(&op3).unwrap();
    let out = plan(&op3, &spec, &mut |_| true).unwrap_or_else(|e| panic!("{file}: {e}"));
    let o = &spec.options;
    assert_knee_physics(file, &op3, o.knee_accel_limit, o.knee_jerk_limit, &out);
    // The reflected rotor inertia (J_m G^2 qdd) is below 5 % of OP3's energy (2.2 %
    // with the smooth waist, whose knees reach 53 rad/s^2; 5.3 % with the knee
    // limiter's passes, 148 rad/s^2).
    let share = rotor_energy_share(&op3, &out);
    eprintln!(
        "{file}: the rotor inertia is {:.1} % of the energy",
        share * 100.0
    );
    assert!(
        share < 0.05,
        "{file}: the rotor inertia is {share} of the energy"
    );

    let file = "talos_reduced.urdf";
    let talos = import_shared(file).model;
    let out =
        straight_leg(&talos, file, TestGait::Default).unwrap_or_else(|e| panic!("{file}: {e}"));
    let spec = {
        let mut r = crate::request::PlanRequest::default_request();
        r.robot = Some(talos.name.clone());
        r.resolve(&talos).unwrap()
    };
    let o = &spec.options;
    assert_knee_physics(file, &talos, o.knee_accel_limit, o.knee_jerk_limit, &out);
}
