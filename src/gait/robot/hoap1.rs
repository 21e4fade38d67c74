//! The built-in `hoap1` model (DESIGN 1.6): a HOAP-1-like biped, 0.48 m tall, 6 kg,
//! 20 revolute joints (6 per leg, 4 per arm).
//!
//! HOAP-1's link data is not public. The legs use the HOAP-2 leg as a stand-in (the
//! numbers DESIGN 1.6 gives: thigh and shank 0.100 m, hip yaw axes 0.078 m apart, sole
//! 0.035 m below the ankle, a 0.094 x 0.062 m foot, link masses 0.039, 0.439, 0.173,
//! 0.286, 0.171, 0.157 kg from hip yaw to foot). Everything above the hips (pelvis,
//! trunk and head, arms) is an assumption, sized so that the total is 6 kg and the
//! robot is 0.48 m tall; each number says so beside it.
//!
//! Frames: the base link 0 is the pelvis ("waist"); its frame sits 0.035 m above the
//! hip joint centres, on the robot's midline. At q = 0 the robot stands upright with
//! straight legs, every joint frame parallel to the world frame, and every joint axis
//! is the canonical one of [`super::model::LegChain`] (so `axis_sign` is +1 for all
//! twelve leg joints).

use super::model::{
    FootGeometry, Joint, JointKind, LegChain, Link, Model, Side, box_inertia, translation,
};
use nalgebra::{Isometry3, Matrix3, Unit, Vector3};

/// Thigh length (hip pitch axis to knee axis), m. HOAP-2 leg (DESIGN 1.6).
pub const THIGH: f64 = 0.100;
/// Shank length (knee axis to ankle pitch axis), m. HOAP-2 leg (DESIGN 1.6).
pub const SHANK: f64 = 0.100;
/// Lateral distance between the two hip yaw axes, m. HOAP-2 leg (DESIGN 1.6).
pub const HIP_SPACING: f64 = 0.078;
/// Ankle joint centre to sole, m. HOAP-2 leg (DESIGN 1.6).
pub const SOLE_DEPTH: f64 = 0.035;
/// Sole length and width, m. HOAP-2 foot (DESIGN 1.6).
pub const FOOT_LENGTH: f64 = 0.094;
pub const FOOT_WIDTH: f64 = 0.062;
/// Pelvis frame to the hip yaw joint, m (assumption: room for the hip yaw motor).
pub const PELVIS_TO_HIP_YAW: f64 = 0.015;
/// Hip yaw joint to the hip roll/pitch centre, along the yaw axis, m (assumption).
pub const HIP_YAW_TO_HIP_CENTER: f64 = 0.020;
/// Total mass, m (DESIGN 1.6: 6 kg).
pub const TOTAL_MASS: f64 = 6.0;
/// Overall height standing straight, m (DESIGN 1.6).
pub const HEIGHT: f64 = 0.48;

/// HOAP-2 leg link masses from hip yaw to foot, kg (DESIGN 1.6). Sum 1.265 kg per leg.
const LEG_MASSES: [f64; 6] = [0.039, 0.439, 0.173, 0.286, 0.171, 0.157];
/// Pelvis (waist) mass, kg. Assumption: hip yaw motors' housing, frame; with the trunk
/// and arms below it makes up 6 kg - 2 x 1.265 kg = 3.47 kg above the legs.
const PELVIS_MASS: f64 = 0.80;
/// Trunk and head (chest, electronics, head), kg. Assumption (see PELVIS_MASS).
const TRUNK_MASS: f64 = 1.87;
/// Arm link masses from shoulder to forearm, kg. Assumption: 0.4 kg per arm.
const ARM_MASSES: [f64; 4] = [0.08, 0.12, 0.08, 0.12];

/// Joint ranges in canonical angles, rad. HOAP-1/2 ranges are not public in detail;
/// these are assumptions of a typical small humanoid, wide enough for walking and
/// documented here so a broken limit is never a surprise:
/// hip yaw +-60 deg, hip roll +-45 deg, hip pitch -100..+30 deg (negative = thigh
/// forward), knee 0..130 deg (0 = straight, the mechanical stop the stretched-knee
/// approximation of Eq. 21 touches), ankle pitch +-60 deg, ankle roll +-45 deg.
const LEG_LIMITS_DEG: [(f64, f64); 6] = [
    (-60.0, 60.0),
    (-45.0, 45.0),
    (-100.0, 30.0),
    (0.0, 130.0),
    (-60.0, 60.0),
    (-45.0, 45.0),
];
/// Joint velocity limit, rad/s (assumption: a small servo with about 1 rad/s per
/// 0.1 s, typical of HOAP-class joints; the same for every joint).
const VELOCITY_LIMIT: f64 = 6.0;
/// Leg joint effort limit, N m (assumption: peak output torque of a small geared DC
/// servo; HOAP-1's own figure is not public).
const LEG_EFFORT_LIMIT: f64 = 3.0;
/// Arm joint effort limit, N m (assumption).
const ARM_EFFORT_LIMIT: f64 = 1.5;

/// Leg joint names in chain order, without the side prefix.
const LEG_JOINT_NAMES: [&str; 6] = [
    "hip_yaw",
    "hip_roll",
    "hip_pitch",
    "knee",
    "ankle_pitch",
    "ankle_roll",
];
/// Arm joint names in chain order, without the side prefix.
const ARM_JOINT_NAMES: [&str; 4] = [
    "shoulder_pitch",
    "shoulder_roll",
    "elbow_yaw",
    "elbow_pitch",
];

struct Builder {
    links: Vec<Link>,
    joints: Vec<Joint>,
    q_joints: Vec<usize>,
}

impl Builder {
    /// Adds a child link and the joint that carries it; returns the child link index.
    #[allow(clippy::too_many_arguments)]
    fn add(
        &mut self,
        parent: usize,
        joint_name: String,
        kind: JointKind,
        origin: Isometry3<f64>,
        axis: Vector3<f64>,
        limits: (f64, f64),
        effort_limit: f64,
        link_name: String,
        mass: f64,
        com: Vector3<f64>,
        inertia: Matrix3<f64>,
    ) -> usize {
        let child = self.links.len();
        let ji = self.joints.len();
        let q_index = if kind == JointKind::Revolute {
            self.q_joints.push(ji);
            Some(self.q_joints.len() - 1)
        } else {
            None
        };
        self.joints.push(Joint {
            name: joint_name,
            kind,
            parent,
            child,
            origin,
            axis: Unit::new_normalize(axis),
            lower: limits.0,
            upper: limits.1,
            velocity_limit: VELOCITY_LIMIT,
            effort_limit,
            q_index,
        });
        self.links.push(Link {
            name: link_name,
            mass,
            com,
            inertia,
            parent_joint: Some(ji),
        });
        child
    }
}

/// The `hoap1` model.
pub fn model() -> Model {
    let z = Vector3::z();
    let x = Vector3::x();
    let y = Vector3::y();
    let mut b = Builder {
        links: vec![Link {
            name: "waist".into(),
            mass: PELVIS_MASS,
            // Assumption: pelvis block 0.10 x 0.12 x 0.05 m centred 0.01 m above its frame.
            com: Vector3::new(0.0, 0.0, 0.01),
            inertia: box_inertia(PELVIS_MASS, 0.10, 0.12, 0.05),
            parent_joint: None,
        }],
        joints: Vec::new(),
        q_joints: Vec::new(),
    };

    // Legs. Axes, in chain order: hip yaw z, hip roll x, hip pitch y, knee y, ankle
    // pitch y, ankle roll x (canonical, DESIGN 1).
    let leg_axes = [z, x, y, y, y, x];
    let mut legs = Vec::new();
    for side in Side::BOTH {
        let prefix = if side == Side::Left { "l" } else { "r" };
        let hip_y = side.sign() * HIP_SPACING / 2.0;
        // Joint origins (child frame in parent frame at q = 0).
        let origins = [
            translation(0.0, hip_y, -PELVIS_TO_HIP_YAW),
            translation(0.0, 0.0, -HIP_YAW_TO_HIP_CENTER),
            translation(0.0, 0.0, 0.0), // hip roll and pitch axes intersect
            translation(0.0, 0.0, -THIGH),
            translation(0.0, 0.0, -SHANK),
            translation(0.0, 0.0, 0.0), // ankle pitch and roll axes intersect
        ];
        // Link COMs in link frames, and box sizes for the inertias (assumptions: each
        // link a solid box of the HOAP-2 mass with plausible outer dimensions).
        let coms = [
            Vector3::new(0.0, 0.0, -0.010),
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -THIGH / 2.0),
            Vector3::new(0.0, 0.0, -SHANK / 2.0),
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -SOLE_DEPTH + 0.010),
        ];
        let boxes = [
            (0.03, 0.03, 0.02),
            (0.06, 0.05, 0.05),
            (0.04, 0.04, THIGH),
            (0.05, 0.04, SHANK),
            (0.04, 0.04, 0.04),
            (FOOT_LENGTH, FOOT_WIDTH, 0.02),
        ];
        let link_names = [
            "hip_yaw_link",
            "hip_roll_link",
            "thigh",
            "shank",
            "ankle_link",
            "foot",
        ];
        let mut parent = 0;
        let mut joints = [0usize; 6];
        let mut q_indices = [0usize; 6];
        for k in 0..6 {
            let (lo, hi) = LEG_LIMITS_DEG[k];
            // The roll limits are symmetric, so no side mirroring is needed.
            let child = b.add(
                parent,
                format!("{prefix}_{}", LEG_JOINT_NAMES[k]),
                JointKind::Revolute,
                origins[k],
                leg_axes[k],
                (lo.to_radians(), hi.to_radians()),
                LEG_EFFORT_LIMIT,
                format!("{prefix}_{}", link_names[k]),
                LEG_MASSES[k],
                coms[k],
                box_inertia(LEG_MASSES[k], boxes[k].0, boxes[k].1, boxes[k].2),
            );
            joints[k] = b.joints.len() - 1;
            q_indices[k] = b.joints[joints[k]].q_index.expect("revolute");
            parent = child;
        }
        legs.push(LegChain {
            side,
            joints,
            q_indices,
            axis_sign: [1.0; 6],
            foot_link: parent,
            hip_in_base: Vector3::new(0.0, hip_y, -PELVIS_TO_HIP_YAW - HIP_YAW_TO_HIP_CENTER),
            hip_yaw_offset: Vector3::zeros(),
            thigh: THIGH,
            shank: SHANK,
            analytic_ik: true,
        });
    }

    // Trunk and head, fixed to the pelvis. Assumption: a 0.10 x 0.14 x 0.145 m block
    // from the pelvis frame up; head on top to reach 0.48 m overall (sole to head:
    // 0.035 + 0.2 + 0.035 = 0.27 m to the pelvis frame, plus 0.21 m above it).
    let trunk = b.add(
        0,
        "waist_trunk".into(),
        JointKind::Fixed,
        translation(0.0, 0.0, 0.03),
        z,
        (0.0, 0.0),
        0.0,
        "trunk".into(),
        TRUNK_MASS,
        Vector3::new(0.0, 0.0, 0.07),
        box_inertia(TRUNK_MASS, 0.10, 0.14, 0.18),
    );

    // Arms, 4 DOF each: shoulder pitch (y), shoulder roll (x), elbow yaw (z), elbow
    // pitch (y). Assumption: shoulders 0.085 m to each side, 0.13 m above the trunk
    // frame; upper arm 0.07 m, forearm 0.08 m; hanging straight down at q = 0.
    let arm_axes = [y, x, z, y];
    let arm_limits_deg = [(-180.0, 180.0), (-90.0, 90.0), (-90.0, 90.0), (-120.0, 0.0)];
    for side in Side::BOTH {
        let prefix = if side == Side::Left { "l" } else { "r" };
        let origins = [
            translation(0.0, side.sign() * 0.085, 0.13),
            translation(0.0, 0.0, 0.0),
            translation(0.0, 0.0, -0.035),
            translation(0.0, 0.0, -0.035),
        ];
        let coms = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -0.020),
            Vector3::new(0.0, 0.0, -0.015),
            Vector3::new(0.0, 0.0, -0.040),
        ];
        let lengths = [0.03, 0.04, 0.035, 0.08];
        let link_names = ["shoulder_link", "upper_arm", "elbow_link", "forearm"];
        let mut parent = trunk;
        for k in 0..4 {
            let (lo, hi) = arm_limits_deg[k];
            parent = b.add(
                parent,
                format!("{prefix}_{}", ARM_JOINT_NAMES[k]),
                JointKind::Revolute,
                origins[k],
                arm_axes[k],
                (f64::to_radians(lo), f64::to_radians(hi)),
                ARM_EFFORT_LIMIT,
                format!("{prefix}_{}", link_names[k]),
                ARM_MASSES[k],
                coms[k],
                box_inertia(ARM_MASSES[k], 0.03, 0.03, lengths[k]),
            );
        }
    }

    let total_mass = b.links.iter().map(|l| l.mass).sum();
    let nq = b.q_joints.len();
    let [left, right]: [LegChain; 2] = legs.try_into().expect("two legs");
    Model {
        name: "hoap1".into(),
        links: b.links,
        joints: b.joints,
        q_joints: b.q_joints,
        legs: [left, right],
        foot: FootGeometry {
            sole_depth: SOLE_DEPTH,
            length: FOOT_LENGTH,
            width: FOOT_WIDTH,
            center_offset_x: 0.0, // assumption: sole centred below the ankle
        },
        // A cited datasheet motor and gearhead for every joint (DESIGN 1.5): see
        // `energy::hoap1_motor`; HOAP-1's own motor data is not public.
        motor: crate::gait::evaluation::energy::hoap1_motor(),
        drives: vec![crate::gait::evaluation::energy::hoap1_motor(); nq],
        effort_clamps: Vec::new(),
        // Resting posture: standing straight, arms hanging (q = 0).
        home: vec![0.0; nq],
        total_mass,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::robot::model::{Data, center_of_gravity, forward_kinematics};

    #[test]
    fn mass_joints_and_structure() {
        let m = model();
        m.check().unwrap();
        assert!(
            (m.total_mass - TOTAL_MASS).abs() < 1e-12,
            "{}",
            m.total_mass
        );
        assert_eq!(m.nq(), 20);
        let leg_mass: f64 = LEG_MASSES.iter().sum();
        assert!((leg_mass - 1.265).abs() < 1e-12);
        for side in Side::BOTH {
            let leg = m.leg(side);
            assert_eq!(leg.length(), 0.2);
            assert!(leg.analytic_ik);
            // The knee's lower limit is the straight knee (Eq. 21 clamp).
            assert_eq!(m.joints[leg.joints[3]].lower, 0.0);
        }
        let names = m.joint_names();
        assert_eq!(names.len(), 20);
        assert!(names.contains(&"l_knee".to_string()));
        assert!(names.contains(&"r_elbow_pitch".to_string()));
    }

    #[test]
    fn standing_fk_is_sensible() {
        let m = model();
        let mut d = Data::new(&m);
        forward_kinematics(&m, &mut d, &Isometry3::identity(), &m.home);
        for side in Side::BOTH {
            let leg = m.leg(side);
            let ankle = d.link_pose[leg.foot_link].translation.vector;
            let hip = leg.hip_in_base;
            // Ankle straight below the hip, one leg length down.
            assert!((ankle.x - hip.x).abs() < 1e-12);
            assert!((ankle.y - hip.y).abs() < 1e-12);
            assert!((hip.z - ankle.z - 0.2).abs() < 1e-12);
            assert!((ankle.y - side.sign() * HIP_SPACING / 2.0).abs() < 1e-12);
        }
        let sole_z = d.link_pose[m.leg(Side::Left).foot_link]
            .translation
            .vector
            .z
            - SOLE_DEPTH;
        // Pelvis frame 0.27 m above the sole; the robot 0.48 m tall overall.
        assert!((-sole_z - 0.27).abs() < 1e-12);
        let top = 0.03 + 0.18; // trunk frame + trunk/head block
        assert!((top - sole_z - HEIGHT).abs() < 1e-9);
        // COG on the midline, between hips and shoulders.
        let cog = center_of_gravity(&m, &d);
        assert!(cog.y.abs() < 1e-12 && cog.x.abs() < 1e-12);
        assert!(
            cog.z - sole_z > 0.2 && cog.z - sole_z < 0.35,
            "{}",
            cog.z - sole_z
        );
    }
}
