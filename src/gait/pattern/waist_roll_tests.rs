//! Physics checks of `options.waist_roll: "unload_hip"` (DESIGN 1.4a) on hoap1's
//! default request: the stance hip roll's static gravity torque against a hand
//! prediction, the swing foot on its path, the ZMP, the limits, and the options.
use crate::gait::output::{PlanOutput, Sample, Support, Trajectory};
use crate::gait::pattern::straight_leg::plan_straight_leg;
use crate::gait::robot::hoap1;
use crate::gait::robot::model::{Data, GRAVITY, Model, Side, forward_kinematics, pose_xyz_rpy};
use crate::gait::spec::{Method, PlanSpec, SwingPath, WaistRoll};
use crate::request::{PlanOptions, PlanRequest};
use nalgebra::Vector3;

fn spec_with(m: &Model, f: impl FnOnce(&mut PlanOptions)) -> PlanSpec {
    let mut r = PlanRequest::default_request();
    let mut o = PlanOptions::default();
    f(&mut o);
    r.options = Some(o);
    r.resolve(m).unwrap()
}

fn unload(o: &mut PlanOptions) {
    o.waist_roll = Some(WaistRoll::UnloadHip);
}

/// The plan of `spec` as the service makes it (a rolling plan keeps the cheaper of
/// its two swing lifts, `planner::plan`).
fn plan(m: &Model, spec: &PlanSpec) -> PlanOutput {
    crate::gait::planner::plan(m, spec, &mut |_| true).unwrap()
}

fn fk(m: &Model, s: &Sample) -> Data {
    let w = s.waist;
    let base = pose_xyz_rpy(&w);
    let mut d = Data::new(m);
    forward_kinematics(m, &mut d, &base, &s.q);
    d
}

/// The links that hang below `side`'s hip roll joint (its child and the child's
/// subtree): the rest is the load the joint holds up.
fn below_hip_roll(m: &Model, side: Side) -> Vec<bool> {
    subtree(m, m.leg(side).joints[1])
}

/// The load above the stance hip roll joint at one sample: its mass (kg) and its COM
/// relative to the joint in world axes (m), and the joint's world axis.
fn hip_load(m: &Model, s: &Sample, stance: Side) -> (f64, Vector3<f64>, Vector3<f64>) {
    let d = fk(m, s);
    let j = &m.joints[m.leg(stance).joints[1]];
    let pose = d.link_pose[j.child];
    let axis = pose.rotation * j.axis.into_inner();
    let below = below_hip_roll(m, stance);
    let (mut mass, mut moment) = (0.0, Vector3::zeros());
    for (i, l) in m.links.iter().enumerate() {
        if !below[i] {
            mass += l.mass;
            moment += l.mass * d.com_world[i];
        }
    }
    (mass, moment / mass - pose.translation.vector, axis)
}

/// The static gravity torque about the joint axis, N m: axis . (r x M g).
fn gravity_torque(mass: f64, r: &Vector3<f64>, axis: &Vector3<f64>) -> f64 {
    axis.dot(&r.cross(&Vector3::new(0.0, 0.0, -mass * GRAVITY)))
}

/// The sample in the middle of the single support that starts closest to the middle
/// of the walk, and its stance leg.
fn mid_single_support(traj: &Trajectory) -> (usize, Side) {
    let n = traj.samples.len();
    let mut runs = Vec::new();
    let mut start = None;
    for (i, s) in traj.samples.iter().enumerate() {
        match (s.support, start) {
            (Support::Double, Some(a)) => {
                runs.push((a, i));
                start = None;
            }
            (Support::Left | Support::Right, None) => start = Some(i),
            _ => {}
        }
    }
    let (a, b) = *runs
        .iter()
        .min_by_key(|(a, _)| a.abs_diff(n / 2))
        .expect("a single support");
    let mid = (a + b) / 2;
    let stance = if traj.samples[mid].support == Support::Left {
        Side::Left
    } else {
        Side::Right
    };
    (mid, stance)
}

/// The links below `joint` (its child and the child's subtree).
fn subtree(m: &Model, joint: usize) -> Vec<bool> {
    let mut below = vec![false; m.links.len()];
    below[m.joints[joint].child] = true;
    let mut joints: Vec<_> = m.joints.iter().collect();
    joints.sort_by_key(|j| j.child);
    for j in joints {
        if below[j.parent] {
            below[j.child] = true;
        }
    }
    below
}

/// Mass (kg) and world COM (m) of the links marked in `set`.
fn mass_and_com(m: &Model, d: &Data, set: &[bool]) -> (f64, Vector3<f64>) {
    let (mut mass, mut moment) = (0.0, Vector3::zeros());
    for (i, l) in m.links.iter().enumerate() {
        if set[i] {
            mass += l.mass;
            moment += l.mass * d.com_world[i];
        }
    }
    (mass, moment / mass)
}

/// Stance hip torque by hand. The load of the stance hip roll joint is the trunk
/// (pelvis, upper body, the stance hip yaw link) and the swing leg. Rolling the waist
/// by phi about the hip roll axis (world x on this straight gait) turns the trunk's
/// COM offset (r_y, r_z) from the stance hip into (r_y cos phi - r_z sin phi, ...) and
/// carries the swing hip along the same way, while the swing leg keeps hanging from
/// its hip to its foot's planned path (its COM offset below its hip does not turn).
/// From the fixed plan's posture at mid single support and the model's masses this
/// predicts the rolled plan's static gravity torque there, to 8 % of the fixed torque
/// (the loops move the waist a little and the swing knee bends more under the raised
/// hip); the roll must lower the torque by at least a quarter (DESIGN 3).
#[test]
fn rolled_stance_hip_torque_falls_as_the_roll_and_masses_predict() {
    let m = hoap1::model();
    let fixed = plan(&m, &spec_with(&m, |_| {}));
    let rolled = plan(&m, &spec_with(&m, unload));
    let (t, stance) = mid_single_support(&fixed.trajectory);
    assert_eq!((t, stance), mid_single_support(&rolled.trajectory));
    let swing = stance.other();
    let (mass, r, axis) = hip_load(&m, &fixed.trajectory.samples[t], stance);
    let tau_fixed = gravity_torque(mass, &r, &axis);
    // The load split by hand: the swing leg (below its hip yaw joint) and the trunk.
    let d = fk(&m, &fixed.trajectory.samples[t]);
    let above: Vec<bool> = below_hip_roll(&m, stance).iter().map(|b| !b).collect();
    let swing_set = subtree(&m, m.leg(swing).joints[0]);
    let trunk_set: Vec<bool> = above
        .iter()
        .zip(&swing_set)
        .map(|(a, s)| *a && !s)
        .collect();
    let (m_swing, c_swing) = mass_and_com(&m, &d, &swing_set);
    let (m_trunk, c_trunk) = mass_and_com(&m, &d, &trunk_set);
    assert!((m_swing + m_trunk - mass).abs() < 1e-12);
    let hip_roll = &m.joints[m.leg(stance).joints[1]];
    let p_stance = d.link_pose[hip_roll.child].translation.vector;
    let p_swing = d.link_pose[m.joints[m.leg(swing).joints[1]].child]
        .translation
        .vector;
    let phi = rolled.trajectory.samples[t].waist[3];
    assert!(
        phi.abs() > 5f64.to_radians(),
        "roll {} deg",
        phi.to_degrees()
    );
    // Towards the stance leg: left stance rolls the left side down.
    assert_eq!(phi.signum(), -stance.sign());
    let (c, s) = (phi.cos(), phi.sin());
    let lateral = |v: Vector3<f64>| v.y * c - v.z * s;
    let r_trunk = c_trunk - p_stance;
    let r_hip = p_swing - p_stance;
    let y_load =
        (m_trunk * lateral(r_trunk) + m_swing * (lateral(r_hip) + (c_swing - p_swing).y)) / mass;
    // tau_x = r_y F_z - r_z F_y with F = (0, 0, -M g): -M g r_y.
    let predicted = -mass * GRAVITY * y_load * axis.x.signum();
    let (mass2, r2, axis2) = hip_load(&m, &rolled.trajectory.samples[t], stance);
    let tau_rolled = gravity_torque(mass2, &r2, &axis2);
    assert!((mass2 - mass).abs() < 1e-12);
    let upright = -mass * GRAVITY * r.y * axis.x.signum();
    assert!(
        (upright - tau_fixed).abs() < 0.02 * tau_fixed.abs(),
        "{upright} vs {tau_fixed}"
    );
    assert!(
        (tau_rolled - predicted).abs() < 0.08 * tau_fixed.abs(),
        "fixed {tau_fixed:.4} N m, rolled {tau_rolled:.4} N m, predicted {predicted:.4} N m at roll {:.2} deg",
        phi.to_degrees()
    );
    assert!(
        tau_rolled.abs() <= 0.75 * tau_fixed.abs(),
        "fixed {tau_fixed:.4} N m, rolled {tau_rolled:.4} N m"
    );
}

/// The rolled plan: every foot on its planned path within 0.1 mm, the ZMP by the same
/// rule as at fixed attitude (max 3 mm, margin 5 mm, RMS at most max(1.5 x the
/// baseline's, 2 mm)), every joint and drive limit held, at least 2 straight spells a
/// cycle, the knees shaped, and the baseline rolling exactly as the plan.
#[test]
fn rolled_plan_keeps_feet_zmp_and_limits() {
    let m = hoap1::model();
    let spec = spec_with(&m, unload);
    let out = plan(&m, &spec);
    let mx = &out.metrics;
    assert!(mx.waist_roll_max_deg > 5.0, "{}", mx.waist_roll_max_deg);
    let base = out.baseline.as_ref().unwrap();
    let bm = mx.baseline.as_ref().unwrap();
    for (traj, name) in [(&out.trajectory, "plan"), (&base.trajectory, "baseline")] {
        let mut miss: f64 = 0.0;
        for s in &traj.samples {
            let d = fk(&m, s);
            for side in Side::BOTH {
                let f = if side == Side::Left {
                    s.feet.left
                } else {
                    s.feet.right
                };
                let p = d.link_pose[m.leg(side).foot_link].translation.vector;
                miss = miss.max((p - Vector3::new(f[0], f[1], f[2])).norm());
            }
        }
        assert!(miss <= 1e-4, "{name}: a foot misses its path by {miss:e} m");
    }
    // The baseline rolls as the plan does (DESIGN 1.4a).
    for (a, b) in out.trajectory.samples.iter().zip(&base.trajectory.samples) {
        assert!((a.waist[3] - b.waist[3]).abs() < 1e-12, "t = {}", a.t);
    }
    assert!((bm.waist_roll_max_deg - mx.waist_roll_max_deg).abs() < 1e-9);
    assert!(mx.zmp_error_max_m <= 3e-3, "{}", mx.zmp_error_max_m);
    assert!(mx.zmp_margin_min_m >= 5e-3, "{}", mx.zmp_margin_min_m);
    assert!(
        mx.zmp_error_rms_m <= (1.5 * bm.zmp_error_rms_m).max(2e-3),
        "{} vs baseline {}",
        mx.zmp_error_rms_m,
        bm.zmp_error_rms_m
    );
    for x in [mx, bm.as_ref()] {
        assert!(x.torque_limit_ratio_max.unwrap() <= 1.0);
        assert!(x.motor_peak_torque_ratio.unwrap() <= 1.0);
        assert!(x.motor_rms_torque_ratio.unwrap() <= 1.0);
        assert!(x.motor_voltage_ratio.unwrap() <= 1.0);
    }
    assert!(mx.knee_straight_spells_per_cycle.unwrap() >= 2.0);
    // The knees are shaped (DESIGN 1.4): within their acceleration and jerk bounds.
    let o = &spec.options;
    crate::gait::pattern::knee_physics_tests::assert_knee_physics(
        "unload_hip",
        &m,
        o.knee_accel_limit,
        o.knee_jerk_limit,
        &out,
    );
}

/// Every option changes the plan it applies to: the roll and its limit change a
/// constant-height plan too; `fixed` leaves it upright.
#[test]
fn waist_roll_and_its_limit_change_the_plan() {
    let m = hoap1::model();
    let ch = |f: fn(&mut PlanOptions)| {
        let mut spec = spec_with(&m, f);
        spec.method = Method::ConstantHeight;
        crate::gait::planner::plan(&m, &spec, &mut |_| true).unwrap()
    };
    let fixed = ch(|_| {});
    let rolled = ch(unload);
    let small = ch(|o| {
        o.waist_roll = Some(WaistRoll::UnloadHip);
        o.waist_roll_limit_deg = Some(4.0);
    });
    assert_eq!(fixed.metrics.waist_roll_max_deg, 0.0);
    assert!(rolled.metrics.waist_roll_max_deg > 5.0);
    assert!((small.metrics.waist_roll_max_deg - 4.0).abs() < 1e-6);
    for p in [&rolled, &small] {
        assert_ne!(
            p.metrics.energy_per_cycle_j, fixed.metrics.energy_per_cycle_j,
            "the roll changes the energy"
        );
    }
}

/// `waist_roll_limit_deg` applies to `unload_hip` only: with `fixed` it is an error
/// naming it; the resolved request lists it only where it applies; out of range is an
/// error.
#[test]
fn waist_roll_limit_applies_to_unload_hip_only() {
    let m = hoap1::model();
    let resolve = |o: PlanOptions| {
        let mut r = PlanRequest::default_request();
        r.options = Some(o);
        r.resolve(&m)
    };
    let err = resolve(PlanOptions {
        waist_roll_limit_deg: Some(10.0),
        ..PlanOptions::default()
    })
    .unwrap_err();
    let text = format!("{err:?}");
    assert!(text.contains("options.waist_roll_limit_deg"), "{text}");
    assert!(text.contains("unload_hip"), "{text}");
    for bad in [0.0, 31.0, f64::NAN] {
        let err = resolve(PlanOptions {
            waist_roll: Some(WaistRoll::UnloadHip),
            waist_roll_limit_deg: Some(bad),
            ..PlanOptions::default()
        })
        .unwrap_err();
        assert!(format!("{err:?}").contains("options.waist_roll_limit_deg"));
    }
    let fixed = resolve(PlanOptions::default()).unwrap();
    assert_eq!(fixed.options.waist_roll, WaistRoll::Fixed);
    assert_eq!(fixed.options.waist_roll_limit_deg, None);
    let json = serde_json::to_value(&fixed.options).unwrap();
    assert!(json.get("waist_roll_limit_deg").is_none());
    assert_eq!(json["waist_roll"], "fixed");
    let rolled = resolve(PlanOptions {
        waist_roll: Some(WaistRoll::UnloadHip),
        ..PlanOptions::default()
    })
    .unwrap();
    assert_eq!(
        rolled.options.waist_roll_limit_deg,
        Some(crate::gait::spec::WAIST_ROLL_LIMIT_DEG)
    );
}

/// A turning gait rolls about the turned waist's own x axis and still plans.
#[test]
fn turning_gait_rolls_and_plans() {
    let m = hoap1::model();
    let mut r = PlanRequest::default_request();
    if let crate::request::GaitRequest::Regular(g) = &mut r.gait {
        g.turn_per_step = Some(0.1);
        g.steps = Some(6);
    }
    r.options = Some(PlanOptions {
        waist_roll: Some(WaistRoll::UnloadHip),
        ..PlanOptions::default()
    });
    let spec = r.resolve(&m).unwrap();
    let out = plan(&m, &spec);
    assert!(out.metrics.waist_roll_max_deg > 5.0);
    assert!(out.metrics.zmp_error_max_m <= 3e-3);
    // The roll is about the waist's own x axis: roll and yaw, no pitch.
    for s in &out.trajectory.samples {
        assert!(s.waist[4].abs() < 1e-9, "pitch {} at {}", s.waist[4], s.t);
    }
}

/// `waist_pitch_deg` leans the waist of baseline and plan alike, by both methods,
/// beside a roll too (intrinsic Z-Y-X: the roll about the leaning waist's own x axis);
/// the hoap1 plan differs from the upright one that rolls alike; out of [-20, 20] deg
/// is an error naming the field.
#[test]
fn waist_pitch_leans_baseline_and_plan_alike() {
    let m = hoap1::model();
    let upright = plan(&m, &spec_with(&m, unload));
    let spec = spec_with(&m, |o| {
        o.waist_pitch_deg = Some(5.0);
        unload(o);
    });
    assert_eq!(spec.options.waist_pitch_deg, 5.0);
    let leaning = plan(&m, &spec);
    let base = &leaning.baseline.as_ref().unwrap().trajectory;
    let mut rolled = 0.0f64;
    for (s, b) in leaning.trajectory.samples.iter().zip(&base.samples) {
        assert!(
            (s.waist[4] - 5f64.to_radians()).abs() < 1e-12,
            "t = {}",
            s.t
        );
        assert!((b.waist[4] - s.waist[4]).abs() < 1e-12, "t = {}", s.t);
        assert!((b.waist[3] - s.waist[3]).abs() < 1e-12, "t = {}", s.t);
        rolled = rolled.max(s.waist[3].abs());
    }
    assert!(rolled > 5f64.to_radians(), "{}", rolled.to_degrees());
    // The legs take the lean: the joint angles differ from the upright plan's by
    // about the lean somewhere (the hip pitch). (Their energies per cycle need not:
    // with the rolling swing path's sooner lift alone, which both plans took, they
    // differed by 7e-5 J.)
    let dq = upright
        .trajectory
        .samples
        .iter()
        .zip(&leaning.trajectory.samples)
        .flat_map(|(u, l)| u.q.iter().zip(&l.q).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    assert!(dq > 0.5 * 5f64.to_radians(), "{dq} rad");
    let b = &leaning.metrics;
    assert!(b.zmp_error_max_m <= 3e-3, "{}", b.zmp_error_max_m);
    let mut r = PlanRequest::default_request();
    r.method = Some(Method::ConstantHeight);
    for bad in [20.5, -21.0, f64::NAN] {
        r.options = Some(PlanOptions {
            waist_pitch_deg: Some(bad),
            ..PlanOptions::default()
        });
        let text = format!("{:?}", r.resolve(&m).unwrap_err());
        assert!(text.contains("options.waist_pitch_deg"), "{text}");
    }
}

/// A rolling plan's swing path (DESIGN 1.4a, `planner::plan`). Its roll waits for the
/// swing foot to rise, and its stance hip roll carries the swing leg on a lever of
/// about the step width; on hoap1 the rolling path (a sooner lift, passing the stance
/// foot closer) lets the roll set in earlier after each lift-off and shortens that
/// lever, and the plan is cheaper so, which makes the planner keep it: the kept plan
/// is the rolling path's, bit for bit, its iterations counted with the other plan's.
/// With it the rolling baseline's hip roll energy is at least 30 % below the
/// fixed-attitude baseline's, and the plan's energy at least 35 % below the
/// fixed-attitude 40 deg baseline's (issue 16; with the standard path 23.8 % and 30.8
/// %). A fixed-attitude plan swings as standard.
#[test]
fn a_rolling_plan_keeps_the_cheaper_swing_path() {
    let m = hoap1::model();
    let spec = spec_with(&m, unload);
    let planned = |path| plan_straight_leg(&m, &spec, path, &mut |_| true).unwrap();
    let (standard, rolling) = (planned(SwingPath::Standard), planned(SwingPath::UnloadHip));
    let energy = |o: &PlanOutput| o.metrics.energy_per_cycle_j.unwrap();
    assert!(
        energy(&rolling) < energy(&standard),
        "rolling {} J, standard {} J",
        energy(&rolling),
        energy(&standard)
    );
    let kept = plan(&m, &spec);
    assert_eq!(kept.metrics.swing_path, SwingPath::UnloadHip);
    assert_eq!(standard.metrics.swing_path, SwingPath::Standard);
    assert_eq!(kept.trajectory, rolling.trajectory);
    assert_eq!(
        kept.metrics.iterations_run,
        standard.metrics.iterations_run + rolling.metrics.iterations_run
    );
    // The roll sets in sooner: more of single support is rolled by more than 1 deg
    // (0.72 against 0.62; in mid-walk the roll starts 0.145 s after lift-off, not
    // 0.23 s).
    let rolled = |o: &PlanOutput| {
        let s = &o.trajectory.samples;
        s.iter()
            .filter(|x| x.waist[3].abs() > 1f64.to_radians())
            .count() as f64
            / s.iter().filter(|x| x.support != Support::Double).count() as f64
    };
    assert!(
        rolled(&rolling) > rolled(&standard) + 0.05,
        "rolled share of single support: rolling path {}, standard {}",
        rolled(&rolling),
        rolled(&standard)
    );
    let fixed = plan(&m, &spec_with(&m, |_| {}));
    assert_eq!(fixed.metrics.swing_path, SwingPath::Standard);
    let hip_roll_energy = |o: &PlanOutput| {
        let joints = o.metrics.baseline.as_ref().unwrap();
        let joints = joints.joint_energy_per_cycle_j.as_ref().unwrap();
        joints["l_hip_roll"] + joints["r_hip_roll"]
    };
    let (r, f) = (hip_roll_energy(&kept), hip_roll_energy(&fixed));
    assert!(r <= 0.7 * f, "rolling baseline {r} J, fixed baseline {f} J");
    let fixed_baseline = fixed.metrics.baseline.as_ref().unwrap();
    let (p, b) = (energy(&kept), fixed_baseline.energy_per_cycle_j.unwrap());
    assert_eq!(fixed_baseline.waist_roll_max_deg, 0.0);
    assert!(
        p <= 0.65 * b,
        "rolling plan {p} J, fixed 40 deg baseline {b} J"
    );
}
