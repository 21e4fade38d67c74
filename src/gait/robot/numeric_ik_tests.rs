//! The numeric leg IK against forward kinematics on the reference robots of robots/.

use super::*;
use crate::gait::robot::model::{Data, forward_kinematics};
use crate::gait::robot::urdf::tests::import_shared;

/// A deterministic pseudo-random sequence in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Random leg joint values (model convention): canonical angles within comfortable
/// ranges, knee bent at least `min_bend`, clamped into the joint limits.
fn random_leg(model: &Model, side: Side, rng: &mut Lcg, min_bend: f64) -> [f64; 6] {
    let leg = model.leg(side);
    let canonical = [
        rng.range(-0.4, 0.4),
        rng.range(-0.3, 0.3),
        rng.range(-1.0, 0.3),
        rng.range(min_bend, 1.4),
        rng.range(-0.6, 0.4),
        rng.range(-0.3, 0.3),
    ];
    let mut q = [0.0; 6];
    for k in 0..6 {
        let j = &model.joints[leg.joints[k]];
        q[k] = (leg.axis_sign[k] * canonical[k]).clamp(j.lower, j.upper);
    }
    q
}

/// World pose of the foot link for leg values `ql` (the rest of the body at home).
fn foot_pose(model: &Model, side: Side, waist: &Isometry3<f64>, ql: &[f64; 6]) -> Isometry3<f64> {
    let mut q = model.home.clone();
    let leg = model.leg(side);
    for k in 0..6 {
        q[leg.q_indices[k]] = ql[k];
    }
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, waist, &q);
    data.link_pose[leg.foot_link]
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        (a.rotation * b.rotation.inverse()).angle(),
    )
}

fn check_round_trip(file: &str, samples: usize) {
    let model = import_shared(file).model;
    let mut rng = Lcg(7);
    let waist = Isometry3::new(Vector3::new(0.3, -0.1, 0.5), Vector3::new(0.02, -0.03, 0.4));
    let mut worst_iterations = [0usize; 2];
    for side in Side::BOTH {
        for _ in 0..samples {
            let truth = random_leg(&model, side, &mut rng, 0.15);
            let target = foot_pose(&model, side, &waist, &truth);
            // warm: the seed a previous sample would give; cold: the zero posture
            let mut warm = truth;
            for v in &mut warm {
                *v += rng.range(-0.03, 0.03);
            }
            for (i, seed) in [warm, [0.0; 6]].iter().enumerate() {
                let (sol, res) = leg_ik_numeric_with_residual(&model, side, &waist, &target, seed);
                let reached = foot_pose(&model, side, &waist, &sol.q);
                let (dp, dr) = pose_error(&reached, &target);
                assert!(
                    dp < 1e-9 && dr < 1e-9,
                    "{file} {side:?} seed {i}: error {dp:.2e} m {dr:.2e} rad after {} iterations, truth {truth:?} got {:?}",
                    res.iterations,
                    sol.q
                );
                assert!(!sol.knee_straight);
                assert!(res.position < 1e-9 && res.orientation < 1e-9);
                for k in 0..6 {
                    let j = &model.joints[model.leg(side).joints[k]];
                    assert!(
                        sol.q[k] >= j.lower && sol.q[k] <= j.upper,
                        "{} out of limits",
                        j.name
                    );
                }
                worst_iterations[i] = worst_iterations[i].max(res.iterations);
            }
        }
    }
    // Warm starts are what the planner runs: they must converge in a handful of steps.
    assert!(
        worst_iterations[0] <= 6,
        "{file}: warm start took {} iterations",
        worst_iterations[0]
    );
}

#[test]
fn numeric_ik_inverts_fk_on_op3() {
    check_round_trip("robotis_op3.urdf", 200);
}

#[test]
fn numeric_ik_inverts_fk_on_talos() {
    check_round_trip("talos_reduced.urdf", 200);
}

#[test]
fn numeric_ik_inverts_fk_on_nao_with_the_hip_yaw_pitch_locked() {
    // The locked joint (limits [0, 0]) comes out as 0: random_leg clamps it there.
    check_round_trip("nao_v50.urdf", 200);
}

#[test]
fn out_of_reach_targets_give_a_straight_knee_and_the_nearest_pose() {
    for file in ["talos_reduced.urdf", "robotis_op3.urdf"] {
        let model = import_shared(file).model;
        let waist = Isometry3::translation(0.0, 0.0, 1.0);
        for side in Side::BOTH {
            let leg = model.leg(side);
            let hip = waist * nalgebra::Point3::from(leg.hip_in_base);
            let reach = leg.length();
            for (dx, overshoot) in [(0.0, 0.01), (0.05 * reach, 0.002), (-0.1 * reach, 0.05)] {
                // flat foot, some way below and ahead of the hip, beyond reach
                let dir = Vector3::new(dx, 0.0, -reach).normalize();
                let p = hip.coords + dir * (reach + overshoot);
                let target = Isometry3::translation(p.x, p.y, p.z);
                let (sol, res) =
                    leg_ik_numeric_with_residual(&model, side, &waist, &target, &[0.0; 6]);
                assert!(sol.knee_straight);
                assert_eq!(sol.q[3], 0.0);
                assert!((sol.hip_ankle_distance - (reach + overshoot)).abs() < 1e-12);
                let reached = foot_pose(&model, side, &waist, &sol.q);
                let (_, dr) = pose_error(&reached, &target);
                assert!(dr < 1e-9, "{file}: foot orientation off by {dr}");
                // the ankle sits on the hip-target line at the leg's length
                let expect = hip.coords + dir * reach;
                let off = (reached.translation.vector - expect).norm();
                // (hip yaw 0: OP3's hip centre, 0.1 mm off its yaw axis, is where it is
                // at q = 0, from which reach is judged)
                let tol = 1e-9;
                assert!(
                    off < tol,
                    "{file} {side:?}: ankle {off:.2e} m from the nearest point"
                );
                assert!((res.position - overshoot).abs() < tol);
            }
        }
    }
}

#[test]
fn a_knee_is_never_bent_backwards() {
    // OP3's placeholder limits allow +-2.83 rad at the knee; the solver keeps bend >= 0.
    let model = import_shared("robotis_op3.urdf").model;
    let waist = Isometry3::translation(0.0, 0.0, 0.5);
    let mut rng = Lcg(3);
    for side in Side::BOTH {
        for _ in 0..100 {
            let truth = random_leg(&model, side, &mut rng, 0.0);
            let target = foot_pose(&model, side, &waist, &truth);
            let mut seed = truth;
            seed[3] = -seed[3]; // a hyper-extended seed
            let sol = leg_ik_numeric(&model, side, &waist, &target, &seed);
            assert!(model.leg(side).axis_sign[3] * sol.q[3] >= 0.0);
        }
    }
}

#[test]
fn nao_cannot_turn_its_foot_and_the_residual_says_so() {
    let model = import_shared("nao_v50.urdf").model;
    let waist = Isometry3::translation(0.0, 0.0, 0.3);
    let truth = [0.0, 0.05, -0.4, 0.8, -0.4, -0.05];
    let flat = foot_pose(&model, Side::Left, &waist, &truth);
    let turned = Isometry3::from_parts(
        flat.translation,
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2),
    );
    let (sol, res) = leg_ik_numeric_with_residual(&model, Side::Left, &waist, &turned, &truth);
    assert_eq!(sol.q[0], 0.0, "the coupled joint stays locked");
    assert!(
        res.orientation > 0.05,
        "a 0.2 rad turn cannot be met: residual {}",
        res.orientation
    );
}

#[test]
fn numeric_ik_agrees_with_the_analytic_ik_on_hoap1_and_talos() {
    use crate::gait::robot::kinematics::{ankle_pose, leg_ik};
    let hoap1 = crate::gait::robot::hoap1::model();
    let talos = import_shared("talos_reduced.urdf").model;
    let mut rng = Lcg(11);
    for model in [&hoap1, &talos] {
        assert!(model.legs.iter().all(|l| l.analytic_ik));
        let scale = model.leg(Side::Left).length();
        let mut compared = 0;
        for _ in 0..300 {
            let waist = Isometry3::new(
                Vector3::new(
                    rng.range(-0.1, 0.1) * scale,
                    rng.range(-0.05, 0.05) * scale,
                    0.0,
                ),
                Vector3::new(
                    rng.range(-0.1, 0.1),
                    rng.range(-0.1, 0.1),
                    rng.range(-0.4, 0.4),
                ),
            );
            for side in Side::BOTH {
                let hip = waist * nalgebra::Point3::from(model.leg(side).hip_in_base);
                let foot = [
                    hip.x + rng.range(-0.25, 0.25) * scale,
                    hip.y + rng.range(-0.15, 0.15) * scale,
                ];
                let mut a = ankle_pose(model, foot, 0.0, rng.range(-0.4, 0.4));
                a.translation.vector.z = hip.z - rng.range(0.75, 1.1) * scale;
                let analytic = leg_ik(model, side, &waist, &a);
                // warm start near the answer, as the planner does
                let mut seed = analytic.q;
                for v in &mut seed {
                    *v += rng.range(-0.02, 0.02);
                }
                let numeric = leg_ik_numeric(model, side, &waist, &a, &seed);
                assert_eq!(numeric.knee_straight, analytic.knee_straight);
                assert!((numeric.hip_ankle_distance - analytic.hip_ankle_distance).abs() < 1e-12);
                let in_limits = (0..6).all(|k| {
                    let j = &model.joints[model.leg(side).joints[k]];
                    analytic.q[k] >= j.lower && analytic.q[k] <= j.upper
                });
                if in_limits {
                    for k in 0..6 {
                        assert!(
                            (numeric.q[k] - analytic.q[k]).abs() < 1e-7,
                            "{} {side:?} joint {k}: numeric {:?} analytic {:?}",
                            model.name,
                            numeric.q,
                            analytic.q
                        );
                    }
                    compared += 1;
                }
            }
        }
        assert!(
            compared > 200,
            "{}: only {compared} samples inside the limits",
            model.name
        );
    }
}

#[test]
fn numeric_ik_inverts_fk_on_a_leg_with_its_hip_joints_permuted() {
    // yaw, pitch, roll along the chain: the solver works in chain order, answers in
    // leg (slot) order
    let urdf = crate::gait::robot::urdf::tests::permuted_hip_biped();
    let model = crate::gait::robot::urdf::model_from_urdf("p", &urdf, &Default::default())
        .unwrap()
        .model;
    assert!(!model.leg(Side::Left).analytic_ik);
    let waist = Isometry3::new(Vector3::new(0.0, 0.0, 0.45), Vector3::new(0.0, 0.0, 0.1));
    let mut rng = Lcg(5);
    for _ in 0..100 {
        let truth = random_leg(&model, Side::Left, &mut rng, 0.2);
        let target = foot_pose(&model, Side::Left, &waist, &truth);
        let (sol, res) =
            leg_ik_numeric_with_residual(&model, Side::Left, &waist, &target, &[0.0; 6]);
        let (dp, dr) = pose_error(&foot_pose(&model, Side::Left, &waist, &sol.q), &target);
        assert!(
            dp < 1e-9 && dr < 1e-9,
            "miss {dp:.2e} m {dr:.2e} rad after {} iterations",
            res.iterations
        );
    }
}

#[test]
fn nearly_straight_legs_are_solved_to_full_precision() {
    // Straight-leg walking keeps the knees within a few degrees of straight, where the
    // knee angle is most sensitive to the hip-ankle distance (d bend / d l ~ L / (L1 L2
    // bend)): a solution accepted at a looser residual shows as a joint glitch.
    for file in ["robotis_op3.urdf", "nao_v50.urdf", "talos_reduced.urdf"] {
        let model = import_shared(file).model;
        let mut rng = Lcg(11);
        let waist = Isometry3::new(Vector3::new(0.1, 0.0, 0.5), Vector3::new(0.0, 0.0, 0.0));
        for side in Side::BOTH {
            let mut worst = (0.0_f64, 0usize);
            for _ in 0..300 {
                let mut truth = random_leg(&model, side, &mut rng, 0.0);
                let bend = rng.range(0.01, 0.08);
                // Hip yaw 0 as in straight walking: OP3's hip centre is 0.1 mm off the
                // yaw axis, so a yawed hip moves it and the leg's reach with it.
                truth[0] = 0.0;
                let j = &model.joints[model.leg(side).joints[3]];
                truth[3] = (model.leg(side).axis_sign[3] * bend).clamp(j.lower, j.upper);
                let target = foot_pose(&model, side, &waist, &truth);
                // the seed a neighbouring sample gives: a little off in every joint
                let mut seed = truth;
                for v in &mut seed {
                    *v += rng.range(-2e-3, 2e-3);
                }
                let (sol, res) = leg_ik_numeric_with_residual(&model, side, &waist, &target, &seed);
                assert!(!sol.knee_straight, "{file} {side:?} bend {bend}");
                let dq = (0..6)
                    .map(|k| (sol.q[k] - truth[k]).abs())
                    .fold(0.0, f64::max);
                assert!(
                    res.position < 1e-10 && res.orientation < 1e-10 && dq < 1e-6,
                    "{file} {side:?} bend {bend:.4}: residual {:.2e} m {:.2e} rad, joints off by {dq:.2e} rad after {} iterations",
                    res.position,
                    res.orientation,
                    res.iterations
                );
                worst = (worst.0.max(dq), worst.1.max(res.iterations));
            }
            eprintln!(
                "{file} {side:?}: worst joint error {:.2e} rad, {} iterations",
                worst.0, worst.1
            );
        }
    }
}
