//! Robot model and scratch data, split in the manner of pinocchio's `Model`/`Data`.
//!
//! A [`Model`] is an immutable tree of rigid links joined by revolute or fixed joints,
//! with the two six-joint leg chains identified. A [`Data`] holds everything that
//! changes per evaluation (link poses, world COMs) so the hot loops allocate nothing:
//! `forward_kinematics(&model, &mut data, &base, &q)`.
//!
//! Frames and units: world x forward, y left, z up; metres, kilograms, seconds, radians.
//! Link frames follow URDF: a joint's `origin` places the child link frame in the parent
//! link frame at q = 0, and the joint rotates the child frame about `axis` (expressed in
//! the child frame). Link 0 is the base (pelvis / waist); links are stored in
//! topological order, so every joint's parent link index is below its child's.

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt::Write as _;

/// Standard gravity, m/s^2 (DESIGN 1).
pub const GRAVITY: f64 = 9.80665;

/// Which leg.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];
    /// 0 for left, 1 for right: the index into `[T; 2]` per-leg arrays.
    pub fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }
    /// +1 for left (positive y), -1 for right.
    pub fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }
    pub fn other(self) -> Side {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Fixed,
}

/// A joint between a parent and a child link.
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index (> parent).
    pub child: usize,
    /// Child frame in the parent frame at q = 0.
    pub origin: Isometry3<f64>,
    /// Rotation axis in the child frame (unit). Unused for fixed joints.
    pub axis: Unit<Vector3<f64>>,
    /// Position limits, rad.
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit, rad/s.
    pub velocity_limit: f64,
    /// Effort (torque) limit, N m.
    pub effort_limit: f64,
    /// Index into the configuration vector `q` (revolute joints only).
    pub q_index: Option<usize>,
}

/// A rigid link.
#[derive(Clone, Debug)]
pub struct Link {
    pub name: String,
    /// kg
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: Vector3<f64>,
    /// Inertia tensor about the COM, in link-frame axes, kg m^2.
    pub inertia: Matrix3<f64>,
    /// The joint whose child this link is (`None` for the base).
    pub parent_joint: Option<usize>,
}

/// Index of the hip roll joint in a leg chain's order ([`LegChain::joints`]).
pub const HIP_ROLL: usize = 1;
/// Index of the knee in a leg chain's order.
pub const KNEE: usize = 3;

/// One leg, from the base to the foot.
///
/// The leg's joint values follow one canonical convention (DESIGN 1): hip yaw about +z,
/// hip roll about +x, hip pitch about +y, knee about +y with positive = bent, ankle
/// pitch about +y, ankle roll about +x, all at q = 0 with the leg straight down. A
/// model whose joint axes point the other way records that in `axis_sign`:
/// `q_model = axis_sign * q_canonical`.
#[derive(Clone, Debug)]
pub struct LegChain {
    pub side: Side,
    /// Joint indices into `Model::joints`, in order hip yaw, hip roll, hip pitch, knee,
    /// ankle pitch, ankle roll.
    pub joints: [usize; 6],
    /// The same joints as indices into `q`.
    pub q_indices: [usize; 6],
    /// +1 or -1 per joint: model axis against the canonical axis.
    pub axis_sign: [f64; 6],
    /// The link whose frame sits at the ankle joint centre (child of the ankle roll joint).
    pub foot_link: usize,
    /// Hip joint centre (where the hip roll and pitch axes meet) in the base frame at
    /// q = 0, m.
    pub hip_in_base: Vector3<f64>,
    /// The hip centre's offset from the hip yaw axis (perpendicular to it, base frame
    /// at q = 0), m: zero where the three hip axes meet in one point. Otherwise the
    /// hip centre turns about the yaw axis with the yaw joint, and the analytic IK
    /// follows it ([`crate::gait::robot::kinematics::leg_ik_trig`]); OP3's is 0.1 mm
    /// forward.
    pub hip_yaw_offset: Vector3<f64>,
    /// Hip to knee, m (the paper's L1).
    pub thigh: f64,
    /// Knee to ankle, m (the paper's L2).
    pub shank: f64,
    /// True when the hip roll and pitch axes meet in one point within a small
    /// `hip_yaw_offset` of the yaw axis, the knee and ankle axes are parallel to the
    /// hip pitch axis and the thigh and shank are straight lines through the axes: the
    /// analytic 6-DOF leg IK applies. Otherwise the numeric solver is used.
    pub analytic_ik: bool,
}

impl LegChain {
    /// L = L1 + L2, the leg length of Eqs. 17, 18, m.
    pub fn length(&self) -> f64 {
        self.thigh + self.shank
    }
}

/// Sole geometry, the same for both feet, in the foot (ankle) frame.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FootGeometry {
    /// Ankle joint centre to sole, m (positive).
    pub sole_depth: f64,
    /// Sole length along the foot's x axis, m.
    pub length: f64,
    /// Sole width along the foot's y axis, m.
    pub width: f64,
    /// Sole centre's offset from the point below the ankle, along foot x, m.
    #[serde(default)]
    pub center_offset_x: f64,
}

/// DC motor and gearhead of one joint (DESIGN 1.5): the motor constants and the
/// ratings the drive checks of [`super::drive`] compare a plan's demand with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MotorParams {
    /// Torque constant K_t, N m / A (equal to the back-EMF constant, V s / rad, in SI).
    pub torque_constant: f64,
    /// Terminal resistance R, ohm.
    pub resistance: f64,
    /// Gear ratio G (motor turns per joint turn).
    pub gear_ratio: f64,
    /// Rotor inertia J_m, kg m^2.
    pub rotor_inertia: f64,
    /// Supply voltage U, V.
    pub supply_voltage: f64,
    /// The motor's rated (maximum continuous) torque at its shaft, N m.
    pub rated_torque: f64,
    /// Gear efficiency eta, in (0, 1]: the joint gets eta G K_t I while motoring.
    pub efficiency: f64,
    /// The gearhead's rated continuous output torque, N m (`null`: not rated).
    pub gear_continuous_torque: Option<f64>,
    /// The gearhead's rated intermittent (short-time) output torque, N m (`null`:
    /// not rated).
    pub gear_intermittent_torque: Option<f64>,
    /// Where these numbers come from.
    pub source: String,
}

impl MotorParams {
    /// c = R / (eta K_t G)^2, W / (N m)^2: Joule power per squared joint torque while
    /// motoring (I = tau_m / (eta K_t G), DESIGN 1.5).
    pub fn joule_constant(&self) -> f64 {
        self.resistance / (self.efficiency * self.torque_constant * self.gear_ratio).powi(2)
    }

    /// Stall torque at the joint at the supply voltage, K_t U / R x G x eta, N m.
    pub fn stall_torque_at_joint(&self) -> f64 {
        self.torque_constant * self.supply_voltage / self.resistance
            * self.gear_ratio
            * self.efficiency
    }

    /// The motor's rated torque at the joint, rated x G x eta, N m.
    pub fn rated_torque_at_joint(&self) -> f64 {
        self.rated_torque * self.gear_ratio * self.efficiency
    }

    /// The largest joint torque the drive delivers for a moment: the stall torque at
    /// the joint, or the gearhead's intermittent rating if lower, N m.
    pub fn peak_torque_capability(&self) -> f64 {
        let stall = self.stall_torque_at_joint();
        self.gear_intermittent_torque
            .map_or(stall, |g| stall.min(g))
    }

    /// The largest RMS joint torque the drive carries continuously: the motor's rated
    /// torque at the joint, or the gearhead's continuous rating if lower, N m.
    pub fn continuous_torque_capability(&self) -> f64 {
        let rated = self.rated_torque_at_joint();
        self.gear_continuous_torque.map_or(rated, |g| rated.min(g))
    }

    /// No-load joint speed at the supply voltage, U / (K_t G), rad/s (the no-load
    /// current's friction left out).
    pub fn no_load_speed_at_joint(&self) -> f64 {
        self.supply_voltage / (self.torque_constant * self.gear_ratio)
    }

    /// What is not a physical drive, by field name (`None` when all is well).
    pub fn invalid(&self) -> Option<String> {
        let positive = [
            ("torque_constant", self.torque_constant),
            ("resistance", self.resistance),
            ("gear_ratio", self.gear_ratio),
            ("supply_voltage", self.supply_voltage),
            ("rated_torque", self.rated_torque),
            ("efficiency", self.efficiency),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Some(format!("{name} = {v} must be a finite positive number"));
            }
        }
        if self.efficiency > 1.0 {
            return Some(format!(
                "efficiency = {} must be at most 1",
                self.efficiency
            ));
        }
        if !(self.rotor_inertia.is_finite() && self.rotor_inertia >= 0.0) {
            return Some(format!(
                "rotor_inertia = {} must be a finite non-negative number",
                self.rotor_inertia
            ));
        }
        for (name, v) in [
            ("gear_continuous_torque", self.gear_continuous_torque),
            ("gear_intermittent_torque", self.gear_intermittent_torque),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Some(format!("{name} = {v} must be a finite positive number"));
            }
        }
        None
    }
}

// Made by `super::drives` at import; defined here, with the model that holds it, so
// that the import graph has no cycle.
/// An imported effort limit lowered to what the joint's drive delivers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct EffortClamp {
    pub joint: String,
    /// The URDF's limit, N m.
    pub urdf_limit_nm: f64,
    /// The drive's peak capability the limit was clamped to, N m.
    pub drive_limit_nm: f64,
}

/// An immutable robot model.
#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
    /// Revolute joint indices in `q` order.
    pub q_joints: Vec<usize>,
    /// Left leg at index 0, right leg at index 1 (see [`Side::index`]).
    pub legs: [LegChain; 2],
    pub foot: FootGeometry,
    /// The common drive: the size-class default or the upload's single `motor`; what
    /// `c` and the energies at c / 2 and 2 c are reported for.
    pub motor: MotorParams,
    /// Each joint's drive in q order (DESIGN 1.5; all equal to `motor` unless an
    /// upload or a URDF `<transmission>` says otherwise).
    pub drives: Vec<MotorParams>,
    /// Imported effort limits lowered to what the drive delivers (DESIGN 1.5).
    pub effort_clamps: Vec<EffortClamp>,
    /// Resting posture (q), rad.
    pub home: Vec<f64>,
    /// Sum of link masses, kg.
    pub total_mass: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ModelError {
    #[error("{0}")]
    Invalid(String),
}

impl Model {
    /// Number of revolute joints (the length of q).
    pub fn nq(&self) -> usize {
        self.q_joints.len()
    }

    pub fn leg(&self, side: Side) -> &LegChain {
        &self.legs[side.index()]
    }

    /// The shorter leg's length L1 + L2, m: the scale of the tuning's steps
    /// (`gait::tuning::TUNING`).
    pub fn leg_scale(&self) -> f64 {
        self.leg(Side::Left)
            .length()
            .min(self.leg(Side::Right).length())
    }

    /// Revolute joint names in q order.
    pub fn joint_names(&self) -> Vec<String> {
        self.q_joints
            .iter()
            .map(|&j| self.joints[j].name.clone())
            .collect()
    }

    /// The joint of q index `qi`.
    pub fn q_joint(&self, qi: usize) -> &Joint {
        &self.joints[self.q_joints[qi]]
    }

    /// The drive of the joint of q index `qi`.
    pub fn drive(&self, qi: usize) -> &MotorParams {
        &self.drives[qi]
    }

    /// Checks the structural invariants every algorithm here relies on.
    pub fn check(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::Invalid(m));
        if self.drives.len() != self.q_joints.len() {
            return bad(format!(
                "{} drives for {} joints",
                self.drives.len(),
                self.q_joints.len()
            ));
        }
        if self.links.is_empty() {
            return bad("model has no links".into());
        }
        if self.links[0].parent_joint.is_some() {
            return bad("link 0 must be the base".into());
        }
        for (ji, j) in self.joints.iter().enumerate() {
            if j.parent >= j.child || j.child >= self.links.len() {
                return bad(format!("joint {} breaks topological order", j.name));
            }
            if self.links[j.child].parent_joint != Some(ji) {
                return bad(format!(
                    "link {} does not name joint {}",
                    self.links[j.child].name, j.name
                ));
            }
            if j.kind == JointKind::Revolute
                && (j.lower.is_nan() || j.upper.is_nan() || j.lower > j.upper)
            {
                return bad(format!("joint {} has lower limit above upper", j.name));
            }
        }
        for l in &self.links {
            if l.mass < 0.0 || !l.mass.is_finite() {
                return bad(format!("link {} has a negative or non-finite mass", l.name));
            }
        }
        if self.home.len() != self.nq() {
            return bad("home posture has the wrong length".into());
        }
        Ok(())
    }

    /// A stable SHA-256 of every number and name that affects planning, hex.
    pub fn hash(&self) -> String {
        let mut s = String::new();
        let _ = write!(s, "{}|", self.name);
        for l in &self.links {
            let _ = write!(
                s,
                "L{}:{:e}:{:?}:{:?}:{:?}|",
                l.name,
                l.mass,
                l.com.as_slice(),
                l.inertia.as_slice(),
                l.parent_joint
            );
        }
        for j in &self.joints {
            let _ = write!(
                s,
                "J{}:{:?}:{}:{}:{:?}:{:?}:{:?}:{:e}:{:e}:{:e}:{:e}|",
                j.name,
                j.kind,
                j.parent,
                j.child,
                j.origin.translation.vector.as_slice(),
                j.origin.rotation.coords.as_slice(),
                j.axis.as_slice(),
                j.lower,
                j.upper,
                j.velocity_limit,
                j.effort_limit
            );
        }
        for leg in &self.legs {
            let _ = write!(
                s,
                "G{:?}:{:?}:{:?}|",
                leg.joints, leg.axis_sign, leg.foot_link
            );
        }
        let _ = write!(s, "F{:?}|M{:?}|H{:?}", self.foot, self.motor, self.home);
        if self.drives.iter().any(|d| d != &self.motor) {
            let _ = write!(s, "|D{:?}", self.drives);
        }
        hex::encode(Sha256::digest(s.as_bytes()))
    }
}

/// Per-evaluation scratch data for a [`Model`].
#[derive(Clone, Debug)]
pub struct Data {
    /// World pose of every link frame.
    pub link_pose: Vec<Isometry3<f64>>,
    /// World position of every link's COM.
    pub com_world: Vec<Vector3<f64>>,
}

impl Data {
    pub fn new(model: &Model) -> Self {
        let n = model.links.len();
        Data {
            link_pose: vec![Isometry3::identity(); n],
            com_world: vec![Vector3::zeros(); n],
        }
    }
}

/// World pose of every link from the base pose and q; fills `data.link_pose` and
/// `data.com_world`.
pub fn forward_kinematics(model: &Model, data: &mut Data, base: &Isometry3<f64>, q: &[f64]) {
    debug_assert_eq!(q.len(), model.nq());
    data.link_pose[0] = *base;
    for j in &model.joints {
        let parent = data.link_pose[j.parent];
        let local = match (j.kind, j.q_index) {
            (JointKind::Revolute, Some(qi)) => {
                j.origin * UnitQuaternion::from_axis_angle(&j.axis, q[qi])
            }
            _ => j.origin,
        };
        data.link_pose[j.child] = parent * local;
    }
    for (i, l) in model.links.iter().enumerate() {
        data.com_world[i] = data.link_pose[i].transform_point(&l.com.into()).coords;
    }
}

/// Whole-body centre of gravity from `data` after [`forward_kinematics`], m.
pub fn center_of_gravity(model: &Model, data: &Data) -> Vector3<f64> {
    let mut acc = Vector3::zeros();
    for (i, l) in model.links.iter().enumerate() {
        acc += l.mass * data.com_world[i];
    }
    acc / model.total_mass
}

/// A pure translation, the common case for base poses.
pub fn translation(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

/// Rotation from roll-pitch-yaw (intrinsic Z-Y-X: yaw, then pitch, then roll; DESIGN 1).
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// The pose written as `[x, y, z, roll, pitch, yaw]` (m, rad; a sample's `waist` and
/// `feet`, DESIGN 2), its angles read by [`rpy`].
pub fn pose_xyz_rpy(p: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), rpy(p[3], p[4], p[5]))
}

/// Inertia tensor of a solid box of the given mass and edge lengths, about its centre.
pub fn box_inertia(mass: f64, x: f64, y: f64, z: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(
        mass * (y * y + z * z) / 12.0,
        mass * (x * x + z * z) / 12.0,
        mass * (x * x + y * y) / 12.0,
    ))
}
/// A leg's inverse kinematics result, analytic ([`super::kinematics`]) or numeric
/// ([`super::numeric_ik`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegIkSolution {
    /// Model joint values in `leg.q_indices` order (model convention, i.e. canonical
    /// angle times `axis_sign`), rad.
    pub q: [f64; 6],
    /// The Eq. 21 clamp is active: hip-ankle distance >= L1 + L2, the knee is straight
    /// and the ankle lies on the hip-ankle line at distance L1 + L2 from the hip (the
    /// nearest reachable pose, with the commanded foot orientation).
    pub knee_straight: bool,
    /// Distance from the hip joint centre to the commanded ankle centre, m (the
    /// paper's l).
    pub hip_ankle_distance: f64,
}
