//! Tests of the URDF import: the three reference models in robots/ and every malformed case.

use super::*;
use crate::gait::robot::drives::MotorSpec;
use crate::gait::robot::model::MotorParams;
use crate::gait::robot::model::{Data, center_of_gravity, forward_kinematics};
use std::path::PathBuf;

/// Reads a model from the repository's `robots/`; a missing file fails the test loudly.
pub(crate) fn shared_urdf(file: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("robots")
        .join(file);
    std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "robot model {} is missing ({e}); these tests need robots/ in the repository",
            path.display()
        )
    })
}

/// Foot geometry the URDFs do not state (collision elements were stripped), given the
/// way a user would give them (`scripts/urdf_figures.sh` gives the same). OP3: sole
/// depth 0.0305 m from ROBOTIS' kinematics code (robots README), sole size from MuJoCo
/// Menagerie's collision boxes; TALOS: the sole rectangle of Gepetto's controllers;
/// NAO: a guess consistent with the URDF's FSR frames (x -0.030..0.070 m, inside) and
/// toe bumpers (x 0.0876 m), not a measured outline.
pub(crate) fn shared_options(file: &str) -> UrdfOptions {
    let foot = match file {
        // The sole boxes of MuJoCo Menagerie's robotis_op3 model (op3.xml, foot geoms
        // of l_ank_roll_link: a cross of 0.127 x 0.056 m and 0.114 x 0.078 m, bottom
        // 0.0305 m below the ankle, centred 0.1 mm behind it and 12.5 mm outward):
        // the largest rectangle on the ankle line inside them, 0.114 x 0.053 m.
        "robotis_op3.urdf" => FootOptions {
            sole_depth: Some(0.0305),
            length: Some(0.114),
            width: Some(0.053),
            center_offset_x: Some(-0.0001),
        },
        "nao_v50.urdf" => FootOptions {
            sole_depth: None, // the URDF's l_sole link gives 0.04511 m
            length: Some(0.16),
            width: Some(0.088),
            center_offset_x: Some(0.016),
        },
        // The sole rectangle Gepetto's TALOS controllers use (half length 0.1 m, half
        // width 0.05 m around leg_*_sole_fix_joint); the URDF's sole is a mesh.
        "talos_reduced.urdf" => FootOptions {
            sole_depth: None, // left_sole_link: 0.107 m
            length: Some(0.20),
            width: Some(0.10),
            center_offset_x: None,
        },
        other => panic!("no options for {other}"),
    };
    UrdfOptions {
        foot,
        ..Default::default()
    }
}

pub(crate) fn import_shared(file: &str) -> UrdfImport {
    model_from_urdf(file, &shared_urdf(file), &shared_options(file))
        .unwrap_or_else(|e| panic!("{file}: {e}"))
}

fn leg_names(m: &Model, side: Side) -> Vec<String> {
    m.leg(side)
        .joints
        .iter()
        .map(|&j| m.joints[j].name.clone())
        .collect()
}

#[test]
fn op3_imports_as_the_readme_lists() {
    let imp = import_shared("robotis_op3.urdf");
    let m = &imp.model;
    m.check().unwrap();
    assert!((m.total_mass - 3.147).abs() < 5e-4, "{}", m.total_mass);
    assert_eq!(
        leg_names(m, Side::Left),
        [
            "l_hip_yaw",
            "l_hip_roll",
            "l_hip_pitch",
            "l_knee",
            "l_ank_pitch",
            "l_ank_roll"
        ]
    );
    assert_eq!(
        leg_names(m, Side::Right),
        [
            "r_hip_yaw",
            "r_hip_roll",
            "r_hip_pitch",
            "r_knee",
            "r_ank_pitch",
            "r_ank_roll"
        ]
    );
    for side in Side::BOTH {
        let leg = m.leg(side);
        // README: 0.110 / 0.110 m (the URDF's 0.11015 m thigh, rounded)
        assert!((leg.thigh - 0.11015).abs() < 1e-9, "{}", leg.thigh);
        assert!((leg.shank - 0.110).abs() < 1e-9, "{}", leg.shank);
        // Hip centre where the roll and pitch axes meet, 0.1 mm ahead of the yaw axis.
        let h = leg.hip_in_base;
        assert!(
            (h - Vector3::new(0.0001, side.sign() * 0.035, -0.0285)).norm() < 1e-9,
            "{h}"
        );
        // The yaw axis is 0.1 mm behind the hip centre: the analytic IK follows the
        // centre about it (see `an_offset_hip_yaw_axis_keeps_the_analytic_ik_exact`).
        assert!(
            (leg.hip_yaw_offset - Vector3::new(0.0001, 0.0, 0.0)).norm() < 1e-9,
            "{}",
            leg.hip_yaw_offset
        );
        assert!(leg.analytic_ik);
        // foot frame moved 0.0241 m forward to the ankle centre, below the hip
        let mut data = Data::new(m);
        forward_kinematics(m, &mut data, &Isometry3::identity(), &m.home);
        let a = data.link_pose[leg.foot_link].translation.vector;
        assert!(
            (a - Vector3::new(0.0001, side.sign() * 0.035, -0.24865)).norm() < 1e-9,
            "{a}"
        );
    }
    // URDF axes: hip yaw -z, hip roll -x on both sides; left pitch +y, right pitch -y.
    assert_eq!(
        m.leg(Side::Left).axis_sign,
        [-1.0, -1.0, 1.0, 1.0, -1.0, 1.0]
    );
    assert_eq!(
        m.leg(Side::Right).axis_sign,
        [-1.0, -1.0, -1.0, -1.0, 1.0, 1.0]
    );
    assert_eq!(m.foot.sole_depth, 0.0305);
    assert!(
        imp.warnings.iter().any(|w| w.contains("placeholders")),
        "{:?}",
        imp.warnings
    );
    assert!(imp.repairs.is_empty());
    assert_eq!(m.nq(), 20);
}

#[test]
fn nao_imports_with_its_coupled_hip_locked() {
    let imp = import_shared("nao_v50.urdf");
    let m = &imp.model;
    m.check().unwrap();
    assert!((m.total_mass - 5.305).abs() < 5e-4, "{}", m.total_mass);
    assert_eq!(
        leg_names(m, Side::Left),
        [
            "LHipYawPitch",
            "LHipRoll",
            "LHipPitch",
            "LKneePitch",
            "LAnklePitch",
            "LAnkleRoll"
        ]
    );
    assert_eq!(
        leg_names(m, Side::Right),
        [
            "RHipYawPitch",
            "RHipRoll",
            "RHipPitch",
            "RKneePitch",
            "RAnklePitch",
            "RAnkleRoll"
        ]
    );
    for side in Side::BOTH {
        let leg = m.leg(side);
        assert!((leg.thigh - 0.100).abs() < 1e-9);
        assert!((leg.shank - 0.1029).abs() < 1e-9);
        assert!(!leg.analytic_ik, "tilted hip yaw-pitch");
        let yp = &m.joints[leg.joints[0]];
        assert_eq!((yp.lower, yp.upper), (0.0, 0.0), "coupled joint locked");
    }
    assert_eq!(m.links[0].name, "base_link");
    assert!(
        (m.foot.sole_depth - 0.04511).abs() < 1e-12,
        "from the l_sole link"
    );
    assert!(
        imp.warnings
            .iter()
            .any(|w| w.contains("mimics 'LHipYawPitch'")),
        "{:?}",
        imp.warnings
    );
    assert!(
        imp.warnings.iter().any(|w| w.contains("45.0 deg")),
        "{:?}",
        imp.warnings
    );
}

#[test]
fn talos_imports_with_analytic_legs() {
    let imp = import_shared("talos_reduced.urdf");
    let m = &imp.model;
    m.check().unwrap();
    assert!((m.total_mass - 90.27).abs() < 5e-3, "{}", m.total_mass);
    for side in Side::BOTH {
        let s = side.name();
        let expect: Vec<String> = (1..=6).map(|i| format!("leg_{s}_{i}_joint")).collect();
        assert_eq!(leg_names(m, side), expect);
        let leg = m.leg(side);
        assert!((leg.thigh - 0.380).abs() < 1e-9);
        assert!((leg.shank - 0.325).abs() < 1e-9);
        assert!(leg.analytic_ik);
        assert_eq!(leg.axis_sign, [1.0; 6]);
        assert!(
            (leg.hip_in_base - Vector3::new(-0.02, side.sign() * 0.085, -0.27105)).norm() < 1e-12
        );
    }
    assert!(
        (m.foot.sole_depth - 0.107).abs() < 1e-12,
        "from left_sole_link"
    );
    // realistic limits: the knee can bend 2.618 rad, not backwards
    let knee = &m.joints[m.leg(Side::Left).joints[3]];
    assert_eq!(
        (knee.lower, knee.upper, knee.effort_limit),
        (0.0, 2.618, 300.0)
    );
    assert!(!imp.warnings.iter().any(|w| w.contains("placeholders")));
    assert!(
        m.motor.gear_ratio == 100.0,
        "adult-size default motor class"
    );
}

#[test]
fn inertia_is_rotated_into_the_link_frame() {
    // A thin rod along its inertial frame's x, turned 90 degrees about z: along y in
    // the link frame.
    let urdf = biped_with(
        r#"<link name="pelvis"><inertial><origin xyz="0 0 0.1" rpy="0 0 1.5707963267948966"/><mass value="2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial></link>"#,
        PELVIS,
    );
    let m = model_from_urdf("b", &urdf, &UrdfOptions::default())
        .unwrap()
        .model;
    let i = m.links[0].inertia;
    assert!(
        (i[(0, 0)] - 0.05).abs() < 1e-12 && (i[(1, 1)] - 0.001).abs() < 1e-12,
        "{i}"
    );
    assert!((m.links[0].com - Vector3::new(0.0, 0.0, 0.1)).norm() < 1e-15);
}

#[test]
fn foot_reframing_keeps_the_physics() {
    // The OP3 with its ankle roll joint origin already at the ankle centre (and the foot
    // inertial shifted to match) is the same robot: every pose gives the same COG.
    let original = shared_urdf("robotis_op3.urdf");
    let mut shifted = original.clone();
    for (side_y, com_y) in [("-0.019", "0.01037"), ("0.019", "-0.01037")] {
        let from = format!(r#"<origin rpy="0 0 0" xyz="-0.0241 {side_y} 0" />"#);
        assert!(shifted.contains(&from), "OP3 URDF changed: {from}");
        shifted = shifted.replacen(
            &from,
            &format!(r#"<origin rpy="0 0 0" xyz="0 {side_y} 0" />"#),
            1,
        );
        let com = format!(r#"<origin xyz="0.02373 {com_y} -0.02760" />"#);
        assert!(shifted.contains(&com), "OP3 URDF changed: {com}");
        shifted = shifted.replacen(
            &com,
            &format!(r#"<origin xyz="{} {com_y} -0.02760" />"#, 0.02373 - 0.0241),
            1,
        );
    }
    let opts = shared_options("robotis_op3.urdf");
    let a = model_from_urdf("a", &original, &opts).unwrap().model;
    let b = model_from_urdf("b", &shifted, &opts).unwrap().model;
    let (mut da, mut db) = (Data::new(&a), Data::new(&b));
    for t in 0..20 {
        let q: Vec<f64> = (0..a.nq())
            .map(|i| ((i * 7 + t * 13) as f64 * 0.37).sin() * 0.8)
            .collect();
        let base = Isometry3::new(
            Vector3::new(0.1, -0.2, 0.3),
            Vector3::new(0.1 * t as f64, 0.2, -0.3),
        );
        forward_kinematics(&a, &mut da, &base, &q);
        forward_kinematics(&b, &mut db, &base, &q);
        assert!((center_of_gravity(&a, &da) - center_of_gravity(&b, &db)).norm() < 1e-12);
        for side in Side::BOTH {
            let fa = da.link_pose[a.leg(side).foot_link];
            let fb = db.link_pose[b.leg(side).foot_link];
            assert!((fa.translation.vector - fb.translation.vector).norm() < 1e-12);
            // and the link's world inertia is the same
            let ia = fa.rotation.to_rotation_matrix().matrix()
                * a.links[a.leg(side).foot_link].inertia
                * fa.rotation.to_rotation_matrix().matrix().transpose();
            let ib = fb.rotation.to_rotation_matrix().matrix()
                * b.links[b.leg(side).foot_link].inertia
                * fb.rotation.to_rotation_matrix().matrix().transpose();
            assert!((ia - ib).norm() < 1e-15);
        }
    }
}

// --- a small synthetic biped for the malformed cases -----------------------------------

const PELVIS: &str = r#"<link name="pelvis"><inertial><mass value="3"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>"#;

fn link(name: &str) -> String {
    format!(
        r#"<link name="{name}"><inertial><origin xyz="0 0 -0.05"/><mass value="0.5"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial></link>"#
    )
}

fn joint(name: &str, parent: &str, child: &str, xyz: &str, axis: &str) -> String {
    format!(
        r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/><origin xyz="{xyz}"/><axis xyz="{axis}"/><limit lower="-1.5" upper="2.0" effort="20" velocity="6"/></joint>"#
    )
}

/// A 13-link biped: hips 0.1 m apart, thigh and shank 0.2 m, a foot collision box
/// 0.16 x 0.08 x 0.02 m whose bottom is 0.06 m below the ankle.
pub(crate) fn biped() -> String {
    let mut s = String::from(r#"<?xml version="1.0"?><robot name="b">"#);
    s += PELVIS;
    for (p, y) in [("l", "0.05"), ("r", "-0.05")] {
        let names = ["hy", "hr", "hp", "kn", "ap", "ar"].map(|n| format!("{p}_{n}"));
        let xyz = [
            format!("0 {y} -0.05"),
            "0 0 0".into(),
            "0 0 0".into(),
            "0 0 -0.2".into(),
            "0 0 -0.2".into(),
            "0 0 0".into(),
        ];
        let axes = ["0 0 1", "1 0 0", "0 1 0", "0 1 0", "0 1 0", "1 0 0"];
        let mut parent = "pelvis".to_string();
        for k in 0..6 {
            let child = format!("{}_link", names[k]);
            s += &joint(&names[k], &parent, &child, &xyz[k], axes[k]);
            if k == 5 {
                s += &format!(
                    r#"<link name="{child}"><inertial><mass value="0.4"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial><collision><origin xyz="0.01 0 -0.05"/><geometry><box size="0.16 0.08 0.02"/></geometry></collision></link>"#
                );
            } else {
                s += &link(&child);
            }
            parent = child;
        }
    }
    s + "</robot>"
}

fn biped_with(new: &str, old: &str) -> String {
    let b = biped();
    assert!(b.contains(old), "fixture does not contain {old}");
    b.replacen(old, new, 1)
}

fn import(urdf: &str) -> Result<UrdfImport, UrdfError> {
    model_from_urdf("b", urdf, &UrdfOptions::default())
}

fn repaired(urdf: &str) -> UrdfImport {
    model_from_urdf(
        "b",
        urdf,
        &UrdfOptions {
            repair: true,
            ..Default::default()
        },
    )
    .unwrap()
}

fn problems(r: Result<UrdfImport, UrdfError>) -> Vec<Problem> {
    match r {
        Err(UrdfError::Invalid(p)) => p,
        other => panic!("expected a validation error, got {other:?}"),
    }
}

#[test]
fn synthetic_biped_imports_with_the_foot_from_its_collision_box() {
    let imp = import(&biped()).unwrap();
    let m = imp.model;
    m.check().unwrap();
    assert!((m.total_mass - (3.0 + 2.0 * (5.0 * 0.5 + 0.4))).abs() < 1e-12);
    assert!((m.foot.sole_depth - 0.06).abs() < 1e-12);
    assert!((m.foot.length - 0.16).abs() < 1e-12 && (m.foot.width - 0.08).abs() < 1e-12);
    assert!((m.foot.center_offset_x - 0.01).abs() < 1e-12);
    for side in Side::BOTH {
        assert!(m.leg(side).analytic_ik);
        assert_eq!(m.leg(side).thigh, 0.2);
    }
    assert_eq!(m.home, vec![0.0; 12]);
    // medium default motor class stated
    assert!(imp.warnings.iter().any(|w| w.contains("DCX 22 L")));
}

#[test]
fn missing_mass_is_an_error_and_repairable() {
    let urdf = biped_with(r#"<link name="l_hp_link"/>"#, &link("l_hp_link"));
    let p = problems(import(&urdf));
    assert_eq!(
        p,
        vec![Problem::MissingMass {
            link: "l_hp_link".into()
        }]
    );
    assert!(p[0].to_string().contains("l_hp_link"));
    let r = repaired(&urdf);
    assert_eq!(r.repairs.len(), 1, "{:?}", r.repairs);
    assert!(r.repairs[0].contains("l_hp_link"));
    r.model.check().unwrap();
}

#[test]
fn zero_and_negative_masses_are_errors() {
    let zero = biped_with(
        &link("r_kn_link").replace(r#"mass value="0.5""#, r#"mass value="0""#),
        &link("r_kn_link"),
    );
    assert_eq!(
        problems(import(&zero)),
        vec![Problem::NonPositiveMass {
            link: "r_kn_link".into(),
            mass: 0.0
        }]
    );
    assert!(!repaired(&zero).repairs.is_empty());
    let negative = biped_with(
        &link("r_kn_link").replace(r#"mass value="0.5""#, r#"mass value="-0.5""#),
        &link("r_kn_link"),
    );
    let p = problems(import(&negative));
    assert_eq!(
        p,
        vec![Problem::NonPositiveMass {
            link: "r_kn_link".into(),
            mass: -0.5
        }]
    );
    // a negative mass is not guessable: repair refuses too
    assert!(matches!(
        model_from_urdf(
            "b",
            &negative,
            &UrdfOptions {
                repair: true,
                ..Default::default()
            }
        ),
        Err(UrdfError::Invalid(_))
    ));
}

#[test]
fn bad_inertia_is_an_error_and_clamped_on_repair() {
    let not_pd = biped_with(
        &link("l_kn_link").replace(r#"izz="0.001""#, r#"izz="-0.001""#),
        &link("l_kn_link"),
    );
    let p = problems(import(&not_pd));
    assert!(
        matches!(&p[..], [Problem::InertiaNotPositiveDefinite { link, .. }] if link == "l_kn_link"),
        "{p:?}"
    );
    let triangle = biped_with(
        &link("l_kn_link").replace(r#"izz="0.001""#, r#"izz="0.005""#),
        &link("l_kn_link"),
    );
    let p = problems(import(&triangle));
    assert!(
        matches!(&p[..], [Problem::InertiaTriangle { link, principal }] if link == "l_kn_link" && principal[2] == 0.005),
        "{p:?}"
    );
    assert!(p[0].to_string().contains("triangle inequality"));
    for urdf in [&not_pd, &triangle] {
        let r = repaired(urdf);
        assert_eq!(r.repairs.len(), 1);
        let l = r
            .model
            .links
            .iter()
            .find(|l| l.name == "l_kn_link")
            .unwrap();
        let e = sorted_eigenvalues(&l.inertia);
        assert!(e[0] > 0.0 && e[0] + e[1] >= e[2] * (1.0 - 1e-12), "{e:?}");
    }
    // The triangle repair is the nearest valid tensor (projection onto I1 + I2 = I3):
    // (2, 2, 5) e-3 -> (2 + 1/3, 2 + 1/3, 5 - 1/3) e-3.
    let r = repaired(&triangle);
    let l = r
        .model
        .links
        .iter()
        .find(|l| l.name == "l_kn_link")
        .unwrap();
    let third = 1e-3 / 3.0;
    let expect = Matrix3::from_diagonal(&Vector3::new(0.002 + third, 0.002 + third, 0.005 - third));
    assert!((l.inertia - expect).norm() < 1e-12, "{}", l.inertia);
}

#[test]
fn missing_and_bad_limits_are_errors() {
    let j = joint("l_kn", "l_hp_link", "l_kn_link", "0 0 -0.2", "0 1 0");
    let no_limit = biped_with(
        &j.replace(
            r#"<limit lower="-1.5" upper="2.0" effort="20" velocity="6"/>"#,
            "",
        ),
        &j,
    );
    let p = problems(import(&no_limit));
    assert!(
        matches!(&p[..], [Problem::MissingLimits { joint, .. }] if joint == "l_kn"),
        "{p:?}"
    );
    // not repairable: the planner cannot guess a joint's range
    assert!(
        model_from_urdf(
            "b",
            &no_limit,
            &UrdfOptions {
                repair: true,
                ..Default::default()
            }
        )
        .is_err()
    );
    let no_effort = biped_with(&j.replace(r#" effort="20""#, ""), &j);
    let p = problems(import(&no_effort));
    assert!(
        matches!(&p[..], [Problem::MissingLimits { joint, missing }] if joint == "l_kn" && missing.contains("effort")),
        "{p:?}"
    );
    let inverted = biped_with(
        &j.replace(r#"lower="-1.5" upper="2.0""#, r#"lower="2.0" upper="-1.5""#),
        &j,
    );
    let p = problems(import(&inverted));
    assert!(
        matches!(&p[..], [Problem::BadLimits { joint, .. }] if joint == "l_kn"),
        "{p:?}"
    );
}

#[test]
fn several_problems_are_reported_together() {
    let urdf = biped_with(r#"<link name="l_hp_link"/>"#, &link("l_hp_link"));
    let j = joint("r_ap", "r_kn_link", "r_ap_link", "0 0 -0.2", "0 1 0");
    let urdf = urdf.replacen(&j, &j.replace(r#" velocity="6""#, ""), 1);
    let p = problems(import(&urdf));
    assert_eq!(p.len(), 2, "{p:?}");
    let msg = UrdfError::Invalid(p).to_string();
    assert!(msg.contains("l_hp_link") && msg.contains("r_ap"), "{msg}");
}

#[test]
fn trees_with_loops_or_several_roots_are_rejected() {
    // a second parent for l_kn_link
    let extra = r#"<joint name="loop" type="fixed"><parent link="pelvis"/><child link="l_kn_link"/></joint>"#;
    let urdf = biped().replace("</robot>", &format!("{extra}</robot>"));
    match import(&urdf) {
        Err(UrdfError::Tree(m)) => assert!(
            m.contains("l_kn_link") && m.contains("two parents") && m.contains("loop"),
            "{m}"
        ),
        other => panic!("{other:?}"),
    }
    // a detached cycle a -> b -> a
    let cycle = r#"<link name="a"/><link name="b"/><joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint><joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>"#;
    let urdf = biped().replace("</robot>", &format!("{cycle}</robot>"));
    match import(&urdf) {
        Err(UrdfError::Tree(m)) => assert!(m.contains("closed loop") && m.contains("'a'"), "{m}"),
        other => panic!("{other:?}"),
    }
    // a second root
    let urdf = biped().replace("</robot>", r#"<link name="stray"/></robot>"#);
    match import(&urdf) {
        Err(UrdfError::Tree(m)) => assert!(m.contains("stray") && m.contains("one root"), "{m}"),
        other => panic!("{other:?}"),
    }
    // a joint to a link that does not exist
    let urdf = biped().replace(
        r#"<child link="l_ar_link"/>"#,
        r#"<child link="l_ar_lnk"/>"#,
    );
    assert!(matches!(import(&urdf), Err(UrdfError::Tree(m)) if m.contains("l_ar_lnk")));
}

#[test]
fn prismatic_joints_and_bad_xml_are_rejected() {
    let j = joint("l_kn", "l_hp_link", "l_kn_link", "0 0 -0.2", "0 1 0");
    let urdf = biped_with(&j.replace(r#"type="revolute""#, r#"type="prismatic""#), &j);
    assert_eq!(
        import(&urdf).unwrap_err(),
        UrdfError::UnsupportedJoint {
            joint: "l_kn".into(),
            kind: "prismatic".into()
        }
    );
    assert!(matches!(
        import("<robot><link name='a'></robot>"),
        Err(UrdfError::Syntax(_))
    ));
    assert!(matches!(import("<model/>"), Err(UrdfError::Syntax(m)) if m.contains("<model>")));
    for bad in ["nan", "inf", "1e400"] {
        let urdf = biped().replacen(r#"xyz="0 0 -0.2""#, &format!(r#"xyz="0 0 {bad}""#), 1);
        assert!(
            matches!(import(&urdf), Err(UrdfError::Syntax(m)) if m.contains("finite") && m.contains("l_kn")),
            "{bad}"
        );
    }
    let urdf = biped().replacen(r#"<mass value="0.5"/>"#, r#"<mass value="heavy"/>"#, 1);
    assert!(
        matches!(import(&urdf), Err(UrdfError::Syntax(m)) if m.contains("heavy") && m.contains("l_hy_link"))
    );
}

#[test]
fn a_leg_with_five_joints_is_rejected() {
    // make the left ankle roll fixed
    let j = joint("l_ar", "l_ap_link", "l_ar_link", "0 0 0", "1 0 0");
    let urdf = biped_with(&j.replace(r#"type="revolute""#, r#"type="fixed""#), &j);
    match import(&urdf) {
        Err(UrdfError::Legs(m)) => assert!(
            m.contains("left leg") && m.contains("5 revolute") && m.contains("needs six"),
            "{m}"
        ),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_seventh_joint_needs_the_explicit_mapping() {
    // a toe joint below each ankle roll
    let toes = ["l", "r"]
        .map(|p| {
            format!(
                r#"{}<joint name="{p}_toe" type="revolute"><parent link="{p}_ar_link"/><child link="{p}_toe_link"/><origin xyz="0.08 0 -0.06"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="5"/></joint>"#,
                link(&format!("{p}_toe_link"))
            )
        })
        .join("");
    let urdf = biped().replace("</robot>", &format!("{toes}</robot>"));
    match import(&urdf) {
        Err(UrdfError::Legs(m)) => {
            assert!(m.contains("7 revolute") && m.contains("legs.left"), "{m}")
        }
        other => panic!("{other:?}"),
    }
    let legs = LegJointNames {
        left: ["hy", "hr", "hp", "kn", "ap", "ar"]
            .map(|n| format!("l_{n}"))
            .to_vec(),
        right: ["hy", "hr", "hp", "kn", "ap", "ar"]
            .map(|n| format!("r_{n}"))
            .to_vec(),
    };
    let opts = UrdfOptions {
        legs: Some(legs.clone()),
        ..Default::default()
    };
    let m = model_from_urdf("b", &urdf, &opts).unwrap().model;
    assert_eq!(m.joints[m.leg(Side::Right).joints[3]].name, "r_kn");
    assert_eq!(m.nq(), 14);
    // explicit lists are checked
    let mut bad = legs.clone();
    bad.left.pop();
    let e = model_from_urdf(
        "b",
        &urdf,
        &UrdfOptions {
            legs: Some(bad),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::Legs(m) if m.contains("legs.left lists 5")),
        "{e}"
    );
    let mut bad = legs.clone();
    bad.left[2] = "l_hip_pitch".into();
    let e = model_from_urdf(
        "b",
        &urdf,
        &UrdfOptions {
            legs: Some(bad),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::Legs(m) if m.contains("'l_hip_pitch'")),
        "{e}"
    );
    let swapped = LegJointNames {
        left: legs.right.clone(),
        right: legs.left.clone(),
    };
    let e = model_from_urdf(
        "b",
        &urdf,
        &UrdfOptions {
            legs: Some(swapped),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::Legs(m) if m.contains("left is +y")),
        "{e}"
    );
    let mut wrong_slot = legs;
    wrong_slot.left.swap(0, 1); // roll joint in the yaw slot
    let e = model_from_urdf(
        "b",
        &urdf,
        &UrdfOptions {
            legs: Some(wrong_slot),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::Legs(m) if m.contains("'l_hr'") && m.contains("hip yaw")),
        "{e}"
    );
}

/// The synthetic biped with its left hip as yaw, pitch, roll along the chain.
pub(crate) fn permuted_hip_biped() -> String {
    biped()
        .replacen(r#"<joint name="l_hr" type="revolute"><parent link="l_hy_link"/><child link="l_hr_link"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/>"#,
                  r#"<joint name="l_hr" type="revolute"><parent link="l_hy_link"/><child link="l_hr_link"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>"#, 1)
        .replacen(r#"<joint name="l_hp" type="revolute"><parent link="l_hr_link"/><child link="l_hp_link"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>"#,
                  r#"<joint name="l_hp" type="revolute"><parent link="l_hr_link"/><child link="l_hp_link"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/>"#, 1)
}

/// The largest foot pose miss (m, rad) of the analytic leg IK over bent-knee poses
/// of both legs: waist rolled and pitched, the foot yawed up to 0.4 rad against it
/// (where the hip centre turns with the hip yaw) and displaced about the hip.
fn analytic_ik_miss(m: &Model) -> (f64, f64) {
    use crate::gait::robot::kinematics::{hip_position, leg_ik};
    use crate::gait::robot::model::rpy;
    use crate::gait::robot::numeric_ik::foot_pose_miss;
    let mut worst = (0.0f64, 0.0f64);
    for side in Side::BOTH {
        let len = m.leg(side).length();
        for (roll, pitch) in [(0.0, 0.0), (0.1, -0.05), (-0.08, 0.12)] {
            let waist =
                Isometry3::from_parts(Translation3::new(0.01, 0.0, len), rpy(roll, pitch, 0.0));
            let hip = hip_position(m.leg(side), &waist);
            for yaw in [-0.4, 0.0, 0.3] {
                for (dx, dy) in [(-0.15, 0.0), (0.0, 0.08), (0.2, -0.1)] {
                    let ankle = Isometry3::from_parts(
                        Translation3::new(hip.x + dx * len, hip.y + dy * len, hip.z - 0.85 * len),
                        rpy(0.0, 0.0, yaw),
                    );
                    let sol = leg_ik(m, side, &waist, &ankle);
                    assert!(!sol.knee_straight);
                    let (dp, dr) = foot_pose_miss(m, side, &waist, &ankle, &sol.q);
                    worst = (worst.0.max(dp), worst.1.max(dr));
                }
            }
        }
    }
    worst
}

/// OP3's hip yaw axis is 0.1 mm off its hip centre, which turns about it with the
/// yaw; the analytic IK follows it and meets the forward kinematics of the URDF chain
/// to rounding. Solved from the hip centre of q = 0 alone it would miss the foot by
/// up to the offset times the yaw (40 um at 0.4 rad). A synthetic leg takes offsets
/// up to 1 % of its length; beyond, the numeric IK, with the reason.
#[test]
fn an_offset_hip_yaw_axis_keeps_the_analytic_ik_exact() {
    let op3 = import_shared("robotis_op3.urdf").model;
    let (dp, dr) = analytic_ik_miss(&op3);
    assert!(
        dp < 1e-10 && dr < 1e-10,
        "OP3 misses by {dp:.2e} m, {dr:.2e} rad"
    );
    let mut fixed_hip = op3.clone();
    for leg in fixed_hip.legs.iter_mut() {
        leg.hip_yaw_offset = Vector3::zeros();
    }
    let (dp, _) = analytic_ik_miss(&fixed_hip);
    assert!(dp > 1e-5, "without following the hip centre: {dp:.2e} m");

    // The left hip roll joint 3.5 mm ahead of the yaw axis, 0.875 % of the 0.4 m leg.
    let hip_roll = r#"<joint name="l_hr" type="revolute"><parent link="l_hy_link"/><child link="l_hr_link"/><origin xyz="0 0 0"/>"#;
    let offset = |x: &str| hip_roll.replace(r#"xyz="0 0 0""#, &format!(r#"xyz="{x} 0 0""#));
    let imp = import(&biped_with(&offset("0.0035"), hip_roll)).unwrap();
    assert!(
        imp.warnings
            .iter()
            .any(|w| w.contains("left leg: the hip yaw axis is 3.50e-3 m from the hip centre")),
        "{:?}",
        imp.warnings
    );
    let m = imp.model;
    assert!(m.leg(Side::Left).analytic_ik);
    assert!((m.leg(Side::Left).hip_yaw_offset.x - 0.0035).abs() < 1e-12);
    let (dp, dr) = analytic_ik_miss(&m);
    assert!(
        dp < 1e-10 && dr < 1e-10,
        "3.5 mm offset: misses by {dp:.2e} m, {dr:.2e} rad"
    );
    let imp = import(&biped_with(&offset("0.005"), hip_roll)).unwrap();
    assert!(!imp.model.leg(Side::Left).analytic_ik);
    assert!(imp.model.leg(Side::Right).analytic_ik);
    assert!(
        imp.warnings
            .iter()
            .any(|w| w.contains("left leg uses the numeric IK")
                && w.contains("5.00e-3 m from the hip centre")),
        "{:?}",
        imp.warnings
    );
}

#[test]
fn hip_joints_in_another_order_are_classified_by_axis() {
    let b = permuted_hip_biped();
    let imp = import(&b).unwrap();
    let m = &imp.model;
    // "l_hr" now turns about y, so it is the pitch joint
    assert_eq!(
        leg_names(m, Side::Left),
        ["l_hy", "l_hp", "l_hr", "l_kn", "l_ap", "l_ar"]
    );
    assert!(!m.leg(Side::Left).analytic_ik);
    assert!(m.leg(Side::Right).analytic_ik);
}

#[test]
fn missing_foot_geometry_names_what_to_give() {
    let urdf = biped().replace(
        r#"<collision><origin xyz="0.01 0 -0.05"/><geometry><box size="0.16 0.08 0.02"/></geometry></collision>"#,
        "",
    );
    match import(&urdf) {
        Err(UrdfError::Foot(m)) => assert!(
            m.contains("sole_depth, length, width")
                && m.contains("l_ar_link")
                && m.contains("foot.sole_depth"),
            "{m}"
        ),
        other => panic!("{other:?}"),
    }
    let opts = UrdfOptions {
        foot: FootOptions {
            sole_depth: Some(0.05),
            length: Some(0.2),
            width: Some(0.1),
            center_offset_x: None,
        },
        ..Default::default()
    };
    let m = model_from_urdf("b", &urdf, &opts).unwrap().model;
    assert_eq!(
        (
            m.foot.sole_depth,
            m.foot.length,
            m.foot.width,
            m.foot.center_offset_x
        ),
        (0.05, 0.2, 0.1, 0.0)
    );
    // options override what the URDF says, field by field
    let opts = UrdfOptions {
        foot: FootOptions {
            width: Some(0.09),
            ..Default::default()
        },
        ..Default::default()
    };
    let m = model_from_urdf("b", &biped(), &opts).unwrap().model;
    assert_eq!((m.foot.length, m.foot.width), (0.16, 0.09));
    let opts = UrdfOptions {
        foot: FootOptions {
            sole_depth: Some(-0.01),
            ..Default::default()
        },
        ..Default::default()
    };
    assert!(
        matches!(model_from_urdf("b", &biped(), &opts), Err(UrdfError::Foot(m)) if m.contains("sole_depth"))
    );
}

#[test]
fn a_sole_link_gives_the_sole_depth() {
    let sole = ["l", "r"]
        .map(|p| format!(r#"<link name="{p}_sole"/><joint name="{p}_sole_fix" type="fixed"><parent link="{p}_ar_link"/><child link="{p}_sole"/><origin xyz="0.005 0 -0.045"/></joint>"#))
        .join("");
    let urdf = biped().replace("</robot>", &format!("{sole}</robot>"));
    let m = import(&urdf).unwrap().model;
    assert!(
        (m.foot.sole_depth - 0.045).abs() < 1e-12 && (m.foot.center_offset_x - 0.005).abs() < 1e-12
    );
    assert_eq!(m.foot.length, 0.16, "the box still gives the size");
}

#[test]
fn motor_defaults_by_size_and_overrides() {
    let tiny = default_motor(3.0);
    let small = default_motor(5.0);
    let large = default_motor(90.0);
    assert!(tiny.source.contains("XM430-W350"));
    assert!(small.source.contains("DCX 22 L") && large.source.contains("353297"));
    // Each class reproduces its datasheet stall point: the servo's K_t G I, the DC
    // motors' K_t U / R.
    assert!((tiny.torque_constant * tiny.gear_ratio * 2.3 - 4.1).abs() < 0.01);
    assert!((small.torque_constant * 18.0 / small.resistance - 0.386).abs() < 1e-9);
    assert!((large.torque_constant * 48.0 / large.resistance - 16.1).abs() < 0.1);
    assert_eq!(large.rated_torque, 0.8);
    // The tiny servo's rotor inertia estimate scales with its motor's stall torque
    // (the reference coreless motor: 0.56 g cm^2 at 6.92 mN m).
    let per_stall = |m: &MotorParams, stall: f64| m.rotor_inertia / (stall / m.gear_ratio);
    assert!((per_stall(&tiny, 4.1) - 0.56e-7 / 6.92e-3).abs() < 1e-12);
    // A given drive must reach the URDF's 20 N m limits (DESIGN 1.5): with the class
    // gearhead's 5.3 N m it would be refused, so the override names a stronger one.
    let opts = UrdfOptions {
        motor: MotorSpec::One(MotorOptions {
            gear_ratio: Some(160.0),
            gear_intermittent_torque: Some(25.0),
            ..Default::default()
        }),
        ..Default::default()
    };
    let m = model_from_urdf("b", &biped(), &opts).unwrap().model;
    assert_eq!(m.motor.gear_ratio, 160.0);
    assert_eq!(m.motor.resistance, small.resistance);
    assert!(m.motor.source.contains("gear_ratio"));
    let opts = UrdfOptions {
        motor: MotorSpec::One(MotorOptions {
            resistance: Some(0.0),
            ..Default::default()
        }),
        ..Default::default()
    };
    assert!(
        matches!(model_from_urdf("b", &biped(), &opts), Err(UrdfError::Motor(m)) if m.contains("motor.resistance"))
    );
}

#[test]
fn options_round_trip_as_json() {
    let json = r#"{"legs": {"left": ["a","b","c","d","e","f"], "right": ["g","h","i","j","k","l"]},
                   "foot": {"sole_depth": 0.03, "length": 0.1, "width": 0.05},
                   "motor": {"torque_constant": 0.01, "resistance": 2.0, "gear_ratio": 200, "rotor_inertia": 1e-6},
                   "repair": true}"#;
    let o: UrdfOptions = serde_json::from_str(json).unwrap();
    assert_eq!(o.foot.sole_depth, Some(0.03));
    assert_eq!(o.legs.as_ref().unwrap().right[5], "l");
    let back: UrdfOptions = serde_json::from_str(&serde_json::to_string(&o).unwrap()).unwrap();
    assert_eq!(back, o);
    assert!(
        serde_json::from_str::<UrdfOptions>(r#"{"foot": {"depth": 1}}"#).is_err(),
        "unknown fields rejected"
    );
}

#[test]
fn model_hash_is_stable_across_imports_and_sensitive_to_options() {
    let a = import_shared("talos_reduced.urdf").model.hash();
    let b = import_shared("talos_reduced.urdf").model.hash();
    assert_eq!(a, b);
    let mut opts = shared_options("talos_reduced.urdf");
    opts.foot.width = Some(0.14);
    let c = model_from_urdf(
        "talos_reduced.urdf",
        &shared_urdf("talos_reduced.urdf"),
        &opts,
    )
    .unwrap()
    .model
    .hash();
    assert_ne!(a, c);
}

/// A regular gait scaled to the robot: step length 0.2 L, step width the hip spacing
/// (at least 1.2 sole widths, room between the feet), swing height 0.06 L. NAO walks
/// with 1 s steps: with the default 2 s its slow lateral sway stretches the stance knee
/// straight and the knee then breaks its 6.4 rad/s velocity limit.
pub(crate) fn scaled_request(
    model: &Model,
    method: crate::gait::spec::Method,
) -> crate::request::PlanRequest {
    use crate::request::{GaitRequest, PlanRequest, RegularGait};
    let l = model.leg(Side::Left).length();
    let spacing = model.leg(Side::Left).hip_in_base.y - model.leg(Side::Right).hip_in_base.y;
    let mut req = PlanRequest::default_request();
    req.robot = Some(model.name.clone());
    req.method = Some(method);
    req.gait = GaitRequest::Regular(RegularGait {
        step_length: Some(0.2 * l),
        step_width: Some(spacing.max(model.foot.width * 1.2)),
        swing_height: Some(0.06 * l),
        step_period: (model.name == "nao_v50.urdf").then_some(1.0),
        ..Default::default()
    });
    req
}

#[test]
fn shared_robots_plan_at_constant_height() {
    use crate::gait::spec::Method;
    for file in ["robotis_op3.urdf", "talos_reduced.urdf", "nao_v50.urdf"] {
        let model = import_shared(file).model;
        let spec = scaled_request(&model, Method::ConstantHeight)
            .resolve(&model)
            .unwrap_or_else(|e| panic!("{file}: {e:?}"));
        let out = crate::gait::planner::plan(&model, &spec, &mut |_| true)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        let m = &out.metrics;
        eprintln!(
            "{file}: iterations {} converged {} zmp rms {:.2e} m margin {:.4} m energy/cycle {:?} J compute {:.3} s",
            m.iterations,
            m.converged,
            m.zmp_error_rms_m,
            m.zmp_margin_min_m,
            m.energy_per_cycle_j,
            m.compute_s
        );
        assert!(m.converged, "{file}: {:?}", m.stop_reason);
        assert!(
            m.zmp_margin_min_m > 0.0,
            "{file}: ZMP leaves the support polygon"
        );
    }
}

#[test]
fn nao_cannot_turn_and_the_plan_says_which_joint_is_in_the_way() {
    use crate::gait::spec::Method;
    let model = import_shared("nao_v50.urdf").model;
    let mut req = scaled_request(&model, Method::ConstantHeight);
    req.regular_gait_mut().unwrap().turn_per_step = Some(0.1);
    let spec = req.resolve(&model).unwrap();
    let e = crate::gait::planner::plan(&model, &spec, &mut |_| true)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cannot take the commanded foot pose") && e.contains("'LHipYawPitch' is locked"),
        "{e}"
    );
}

// --- drives per joint, transmissions, effort limits (DESIGN 1.5) -----------------------

fn with_motor(motor: serde_json::Value) -> UrdfOptions {
    serde_json::from_value(serde_json::json!({ "motor": motor })).unwrap()
}

/// The synthetic biped (8.8 kg) gets the 4-20 kg class drive, whose gearhead delivers
/// 5.3 N m for a moment: its URDF's 20 N m limits are clamped to that, and said so.
#[test]
fn effort_limits_above_a_default_drive_are_clamped_and_reported() {
    let imp = import(&biped()).unwrap();
    let m = &imp.model;
    let cap = m.drive(0).peak_torque_capability();
    assert_eq!(cap, 5.3);
    assert_eq!(m.effort_clamps.len(), 12);
    for (qi, c) in m.effort_clamps.iter().enumerate() {
        assert_eq!((c.urdf_limit_nm, c.drive_limit_nm), (20.0, 5.3));
        assert_eq!(m.q_joint(qi).effort_limit, 5.3);
    }
    assert!(
        imp.warnings
            .iter()
            .any(|w| w.contains("'l_kn'") && w.contains("clamped"))
    );
    // a limit below the drive stays as the URDF has it
    let j = r#"<joint name="l_kn" type="revolute"><parent link="l_hp_link"/><child link="l_kn_link"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="2.0" effort="20" velocity="6"/></joint>"#;
    let urdf = biped_with(&j.replace(r#"effort="20""#, r#"effort="3""#), j);
    let m = import(&urdf).unwrap().model;
    let knee = m.leg(Side::Left).joints[3];
    assert_eq!(m.joints[knee].effort_limit, 3.0);
    assert!(m.effort_clamps.iter().all(|c| c.joint != "l_kn"));
}

/// A drive the upload gives that cannot reach the URDF's limit is an error naming the
/// joint; the same drive with a lower limit imports.
#[test]
fn a_given_drive_below_the_urdf_effort_limit_is_refused_naming_the_joint() {
    let opts = with_motor(serde_json::json!({"l_kn": {"gear_intermittent_torque": 2.0}}));
    let e = model_from_urdf("b", &biped(), &opts).unwrap_err();
    let UrdfError::Motor(msg) = &e else {
        panic!("{e}")
    };
    assert!(msg.contains("'l_kn'") && msg.contains("20 N m"), "{msg}");
    // one drive for all joints: the first joint it cannot carry is named
    let opts = with_motor(serde_json::json!({"gear_ratio": 10.0}));
    let e = model_from_urdf("b", &biped(), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("joint 'l_hy'"), "{e}");
}

/// `motor` as a map gives that joint its own drive; a URDF `<transmission>` sets its
/// joint's gear ratio; the rest keep the class default.
#[test]
fn per_joint_drives_from_the_upload_and_the_urdf_transmission() {
    let tx = r#"<transmission name="t_r_kn"><type>transmission_interface/SimpleTransmission</type><joint name="r_kn"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="m_r_kn"><mechanicalReduction>62</mechanicalReduction></actuator></transmission></robot>"#;
    let urdf = biped().replace("</robot>", tx);
    let opts = with_motor(serde_json::json!({
        "l_kn": {"supply_voltage": 24.0, "efficiency": 0.8, "gear_continuous_torque": 8.0,
                 "gear_intermittent_torque": 30.0, "rated_torque": 0.05}
    }));
    let imp = model_from_urdf("b", &urdf, &opts).unwrap();
    let m = &imp.model;
    let q = |name: &str| (0..m.nq()).find(|&qi| m.q_joint(qi).name == name).unwrap();
    let (lk, rk, lh) = (q("l_kn"), q("r_kn"), q("l_hy"));
    let d = m.drive(lk);
    assert_eq!((d.supply_voltage, d.efficiency), (24.0, 0.8));
    assert_eq!(d.gear_intermittent_torque, Some(30.0));
    assert!(d.source.contains("user-given"));
    // 24 V: stall K_t U / R G eta = 0.0146 x 24 / 0.68 x 83 x 0.8 = 34 N m > 20: no clamp
    assert_eq!(m.q_joint(lk).effort_limit, 20.0);
    assert_eq!(m.drive(rk).gear_ratio, 62.0);
    assert!(m.drive(rk).source.contains("transmission"));
    assert_eq!(m.drive(lh), &m.motor);
    assert_ne!(m.hash(), import(&biped()).unwrap().model.hash());
    // a map key that is no joint, and a map mixed with drive fields, are refused
    let opts = with_motor(serde_json::json!({"l_knee": {"gear_ratio": 50.0}}));
    let e = model_from_urdf("b", &biped(), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("'l_knee'") && e.contains("l_kn"), "{e}");
    let r: Result<UrdfOptions, _> = serde_json::from_value(serde_json::json!({
        "motor": {"gear_ratio": 50.0, "l_kn": {"gear_ratio": 60.0}}
    }));
    let e = r.unwrap_err().to_string();
    assert!(
        e.contains("mixes drive fields (gear_ratio)") && e.contains("l_kn"),
        "{e}"
    );
    let r: Result<UrdfOptions, _> =
        serde_json::from_value(serde_json::json!({"motor": {"l_kn": {"gear_ratoi": 60.0}}}));
    assert!(r.unwrap_err().to_string().contains("motor.l_kn"));
    // round trip of the stored options
    let back: UrdfOptions = serde_json::from_str(&serde_json::to_string(&opts).unwrap()).unwrap();
    assert_eq!(back, opts);
}

/// Shared robots on their default drives: OP3's 1000 N m placeholder limits are clamped
/// to its servo, and no effort limit of any robot is above its drive.
#[test]
fn shared_robots_have_no_effort_limit_above_their_drive() {
    for file in ["robotis_op3.urdf", "nao_v50.urdf", "talos_reduced.urdf"] {
        let m = import_shared(file).model;
        for qi in 0..m.nq() {
            let cap = m.drive(qi).peak_torque_capability();
            assert!(m.q_joint(qi).effort_limit <= cap * (1.0 + 1e-9), "{file}");
        }
        if file == "robotis_op3.urdf" {
            assert!(m.effort_clamps.iter().any(|c| c.urdf_limit_nm == 1000.0));
        }
    }
    let h = crate::gait::robot::hoap1::model();
    for qi in 0..h.nq() {
        assert!(h.q_joint(qi).effort_limit <= h.drive(qi).peak_torque_capability());
    }
}
