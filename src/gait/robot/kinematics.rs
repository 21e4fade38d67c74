//! Leg inverse kinematics with the paper's stretched-knee approximation (Eqs. 20,
//! 21), the highest waist a straight leg reaches, and a leg-only forward kinematics
//! over composite rigid bodies for the hot loops.
//!
//! Frames: world x forward, y left, z up. `waist` is the world pose of the base link
//! frame, `ankle` the world pose of the leg's foot link frame (at the ankle joint
//! centre). Canonical leg angles follow [`LegChain`]: hip yaw (z), hip roll (x), hip
//! pitch (y), knee (y, positive = bent), ankle pitch (y), ankle roll (x).
// Index loops over fixed small arrays (axes, joints) read like the equations.
#![allow(clippy::needless_range_loop)]

use super::model::{JointKind, LegChain, LegIkSolution, Model, Side};
use crate::gait::output::PlanError;
use nalgebra::{Isometry3, Matrix3, Quaternion, Unit, UnitQuaternion, Vector3};

/// World position of the leg's hip joint centre.
pub fn hip_position(leg: &LegChain, waist: &Isometry3<f64>) -> Vector3<f64> {
    waist.transform_point(&leg.hip_in_base.into()).coords
}

/// Analytic 6-DOF leg IK for a leg with `analytic_ik == true`: the joint values of
/// [`leg_ik_trig`], `atan2(sin, cos)` of each.
pub fn leg_ik(
    model: &Model,
    side: Side,
    waist: &Isometry3<f64>,
    ankle: &Isometry3<f64>,
) -> LegIkSolution {
    let sol = leg_ik_trig(model, side, waist, ankle);
    LegIkSolution {
        q: sol.trig.angles(),
        knee_straight: sol.knee_straight,
        hip_ankle_distance: sol.hip_ankle_distance,
    }
}

/// Cosines and sines of a leg's six model joint values (model convention: canonical
/// angle times `axis_sign`), in `leg.q_indices` order. The hot loops pass a leg's
/// posture in this form from the analytic IK to [`BodySet::leg_poses_trig`], which
/// needs only these: no `atan2` to form the angles and no `sin_cos` to undo it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointTrig {
    pub cos: [f64; 6],
    pub sin: [f64; 6],
}

impl JointTrig {
    /// All six joint values 0.
    pub const ZERO: JointTrig = JointTrig {
        cos: [1.0; 6],
        sin: [0.0; 6],
    };

    /// The cosines and sines of joint values `q`, rad.
    pub fn of(q: &[f64; 6]) -> Self {
        let mut t = JointTrig::ZERO;
        for k in 0..6 {
            (t.sin[k], t.cos[k]) = q[k].sin_cos();
        }
        t
    }

    /// The joint values, rad, in (-pi, pi].
    pub fn angles(&self) -> [f64; 6] {
        std::array::from_fn(|k| self.sin[k].atan2(self.cos[k]))
    }

    /// The rotation by joint `k`'s value q about the unit `axis`: the quaternion
    /// (cos(q/2), axis sin(q/2)) by the half-angle formulas, q in (-pi, pi] so that
    /// cos(q/2) >= 0. Of the two half-angle terms the one at least sqrt(1/2) comes from
    /// its square root (cos(q/2) = sqrt((1 + cos q) / 2) where cos q >= 0, sin(q/2) =
    /// sign(sin q) sqrt((1 - cos q) / 2) elsewhere) and the other from sin q = 2
    /// sin(q/2) cos(q/2), so both keep full precision at every angle.
    #[inline]
    pub fn joint_rotation(&self, k: usize, axis: &Unit<Vector3<f64>>) -> UnitQuaternion<f64> {
        let (c, s) = (self.cos[k], self.sin[k]);
        let (w, v) = if c >= 0.0 {
            let w = (0.5 * (1.0 + c)).sqrt();
            (w, s / (2.0 * w))
        } else {
            let v = (0.5 * (1.0 - c)).sqrt().copysign(s);
            (s / (2.0 * v), v)
        };
        UnitQuaternion::new_unchecked(Quaternion::from_parts(w, axis.into_inner() * v))
    }
}

/// A leg IK solution as [`JointTrig`]: what the hot loops need of a posture.
#[derive(Clone, Copy, Debug)]
pub struct LegTrigSolution {
    pub trig: JointTrig,
    /// As [`LegIkSolution::knee_straight`].
    pub knee_straight: bool,
    /// As [`LegIkSolution::hip_ankle_distance`], m.
    pub hip_ankle_distance: f64,
}

/// The analytic 6-DOF leg IK as the cosines and sines of the joint values.
///
/// With r the hip centre in the ankle frame and l = |r|: knee bend q4 by Eq. 20/21;
/// ankle roll q6 = atan2(r_y, r_z); ankle pitch q5 = beta - q4 - gamma with beta =
/// atan2(L2 sin q4, L1 + L2 cos q4) the angle of the hip-ankle line against the thigh
/// and gamma = atan2(r_x, r_yz); then the hip rotation Rz(q1) Rx(q2) Ry(q3) = M =
/// R_waist^T R_ankle Rx(-q6) Ry(-(q4 + q5)) gives q1 = atan2(-M01, M11), q2 =
/// atan2(M21, cos q2) with cos q2 = hypot(M01, M11), q3 = atan2(-M20, M22).
///
/// Every cosine and sine comes from the vectors whose angles they are (no `atan2`,
/// `acos` or `sin_cos`), and only the five entries of M that the angles need are
/// formed (the same solution as the rotation product to rounding; a unit test
/// compares the two).
///
/// Where the hip centre is off the yaw axis (`LegChain::hip_yaw_offset`), it turns
/// with the yaw q1 about that axis: the solution is then the fixed point of solving
/// from the hip centre at the last pass's q1, which moves the hip by at most the offset
/// times the change in q1. Each pass shrinks the hip centre's error by a factor that
/// grows with the offset (measured: 4e-5 on OP3's 0.1 mm, whose error goes 4e-5 m,
/// 1e-9 m, 5e-14 m; 1.4e-3 on a 3.5 mm offset of a 0.4 m leg), so two to six passes
/// meet the forward kinematics to rounding. At q1 = 0, and on a leg whose hip axes
/// meet, the first solve stands.
pub fn leg_ik_trig(
    model: &Model,
    side: Side,
    waist: &Isometry3<f64>,
    ankle: &Isometry3<f64>,
) -> LegTrigSolution {
    let leg = model.leg(side);
    let hip0 = hip_position(leg, waist);
    let o = leg.hip_yaw_offset;
    if o == Vector3::zeros() {
        return leg_ik_trig_from_hip(leg, waist, ankle, &hip0, false);
    }
    // Reach (Eq. 21) is judged from the hip centre at q1 = 0, as the waist's height
    // bound (`max_waist_z`) and the numeric IK judge it, so that the clamp's straight
    // knee is straight here too: the turned centre differs by at most the offset times
    // q1 (1e-6 m on OP3 turning), which a straight knee leaves as a miss of the foot
    // along the leg. By the distance, as `max_waist_z` builds it, not by the first
    // solve's law-of-cosines test (c <= -1): the two differ by rounding where the clamp
    // puts the waist exactly at reach, and OP3 turning then falls back to `reach`.
    let hip_ankle = (hip0 - ankle.translation.vector).norm();
    let straight = hip_ankle >= leg.length();
    let mut sol = leg_ik_trig_from_hip(leg, waist, ankle, &hip0, straight);
    // The hip centre's displacement from where it is at q1 = 0 (base frame), as the
    // last solution was solved for.
    let mut shift = Vector3::zeros();
    let tolerance = HIP_YAW_TOLERANCE_SHARE * leg.length();
    for _ in 0..HIP_YAW_PASSES {
        // Canonical q1 (about +z of the base): the model's sine times its axis sign.
        let (c1, s1) = (sol.trig.cos[0], leg.axis_sign[0] * sol.trig.sin[0]);
        let next = Vector3::new(c1 * o.x - s1 * o.y, s1 * o.x + c1 * o.y, o.z) - o;
        if (next - shift).norm() <= tolerance {
            break;
        }
        shift = next;
        let hip = hip0 + waist.rotation.transform_vector(&shift);
        sol = leg_ik_trig_from_hip(leg, waist, ankle, &hip, straight);
    }
    sol.knee_straight = straight;
    sol.hip_ankle_distance = hip_ankle;
    sol
}

/// Fixed-point passes at most of [`leg_ik_trig`] about an offset hip yaw axis.
const HIP_YAW_PASSES: usize = 12;

/// Where [`leg_ik_trig`]'s passes stop: the hip centre would move by at most this
/// share of the leg length (2e-14 m on OP3); at q1 = 0 the first solution stands.
const HIP_YAW_TOLERANCE_SHARE: f64 = 1e-13;

/// [`leg_ik_trig`] with the hip centre at `hip` (world), m; `straight` makes the knee
/// straight whatever the distance (Eq. 21 decided elsewhere).
#[inline]
fn leg_ik_trig_from_hip(
    leg: &LegChain,
    waist: &Isometry3<f64>,
    ankle: &Isometry3<f64>,
    hip: &Vector3<f64>,
    straight: bool,
) -> LegTrigSolution {
    let r = ankle
        .rotation
        .inverse_transform_vector(&(hip - ankle.translation.vector));
    let relative = (waist.rotation.inverse() * ankle.rotation).to_rotation_matrix();
    leg_ik_trig_local(leg, &r, relative.matrix(), straight)
}

/// The analytic IK from the hip centre `r` in the ankle frame (m) and the ankle's
/// attitude in the waist frame, `relative` = R_waist^T R_ankle.
#[inline]
fn leg_ik_trig_local(
    leg: &LegChain,
    r: &Vector3<f64>,
    relative: &Matrix3<f64>,
    straight: bool,
) -> LegTrigSolution {
    let (l1, l2) = (leg.thigh, leg.shank);
    let l = r.norm();
    // Eq. 20 and 21: the cosine c of the angle between thigh and shank, clamped (beyond
    // reach, c < -1, the knee is straight). cos q4 = -c and sin q4 = sqrt((1 - c)(1 +
    // c)) (the product form keeps its precision near the straight knee, c -> -1).
    let c_raw = (l1 * l1 + l2 * l2 - l * l) / (2.0 * l1 * l2);
    let knee_straight = straight || c_raw <= -1.0;
    let c = if straight {
        -1.0
    } else {
        c_raw.clamp(-1.0, 1.0)
    };
    let (s4, c4) = (((1.0 - c) * (1.0 + c)).sqrt(), -c);
    let (bx, by) = (l1 + l2 * c4, l2 * s4);
    let h = (r.y * r.y + r.z * r.z).sqrt();
    let ryz = r.z.signum() * h;
    // q6: cos q6 = r_z / h, sin q6 = r_y / h; Rx(-q6) takes (cos q6, -sin q6).
    let (c6, s6) = if h > 0.0 {
        let inv = 1.0 / h;
        (r.z * inv, r.y * inv)
    } else {
        (1.0, 0.0)
    };
    let (cx, sx) = (c6, -s6);
    // Ry(gamma - beta) from the vectors of beta, (bx, by), and gamma, (ryz, r_x),
    // whose length is l: cos = (b . g) / (|b| l), sin = (b x g) / (|b| l).
    let (cy, sy) = {
        let nb = (bx * bx + by * by).sqrt();
        if nb > 0.0 && l > 0.0 {
            let inv = 1.0 / (nb * l);
            ((bx * ryz + by * r.x) * inv, (bx * r.x - by * ryz) * inv)
        } else {
            let (s, c) = (r.x.atan2(ryz) - by.atan2(bx)).sin_cos();
            (c, s)
        }
    };
    // q5 = (q4 + q5) - q4, with q4 + q5 = beta - gamma: cos = cy, sin = -sy.
    let (c45, s45) = (cy, -sy);
    let (c5, s5) = (c45 * c4 + s45 * s4, s45 * c4 - c45 * s4);
    // P = R_waist^T R_ankle; Q = P Rx(-q6); M = Q Ry(gamma - beta), of which only
    // column 1 (= Q's) and M20, M22 are needed.
    let p = relative;
    let q_col1 = |i: usize| p[(i, 1)] * cx + p[(i, 2)] * sx;
    let (m01, m11, m21) = (q_col1(0), q_col1(1), q_col1(2));
    let q22 = p[(2, 2)] * cx - p[(2, 1)] * sx;
    let m20 = p[(2, 0)] * cy - q22 * sy;
    let m22 = p[(2, 0)] * sy + q22 * cy;
    // The unit vector of atan2(y, x) given n = hypot(x, y), (1, 0) for atan2(0, 0) = 0.
    let unit_of = |y: f64, x: f64, n: f64| {
        if n > 0.0 {
            let inv = 1.0 / n;
            (x * inv, y * inv)
        } else {
            (1.0, 0.0)
        }
    };
    let unit = |y: f64, x: f64| unit_of(y, x, (x * x + y * y).sqrt());
    // (cos q2 = hypot(M01, M11), which q1's unit vector divides by)
    let n1 = (m01 * m01 + m11 * m11).sqrt();
    let (c1, s1) = unit_of(-m01, m11, n1);
    let (c2, s2) = unit(m21, n1);
    let (c3, s3) = unit(-m20, m22);
    let canonical = [(c1, s1), (c2, s2), (c3, s3), (c4, s4), (c5, s5), (c6, s6)];
    // The model's axis signs: cos(sign q) = cos q, sin(sign q) = sign sin q.
    LegTrigSolution {
        trig: JointTrig {
            cos: std::array::from_fn(|k| canonical[k].0),
            sin: std::array::from_fn(|k| leg.axis_sign[k] * canonical[k].1),
        },
        knee_straight,
        hip_ankle_distance: l,
    }
}

/// What the analytic leg IK needs of a sample besides the waist's position: the
/// foot's pose against the waist's attitude. The loops solve a sample's legs at one
/// waist attitude and foot pose many times (Newton steps, the index search's probes),
/// so they form this once per sample and run ([`leg_ik_trig_framed`]).
#[derive(Clone, Copy, Debug)]
pub struct LegFrame {
    /// The foot link's (ankle's) world pose.
    pub ankle: Isometry3<f64>,
    /// R_ankle^T: world to ankle axes.
    ankle_from_world: Matrix3<f64>,
    /// R_ankle^T (R_waist hip_in_base - ankle position), m: the hip centre in the
    /// ankle frame is `ankle_from_world * waist_position + hip_in_ankle`.
    hip_in_ankle: Vector3<f64>,
    /// R_waist^T R_ankle.
    relative: Matrix3<f64>,
}

impl LegFrame {
    /// The frame of `leg` at waist attitude `waist_rotation` with its foot link at
    /// `ankle` (world).
    pub fn new(
        leg: &LegChain,
        waist_rotation: &UnitQuaternion<f64>,
        ankle: &Isometry3<f64>,
    ) -> Self {
        let ankle_from_world = ankle.rotation.inverse().to_rotation_matrix().into_inner();
        let hip_offset = waist_rotation.transform_vector(&leg.hip_in_base);
        LegFrame {
            ankle: *ankle,
            ankle_from_world,
            hip_in_ankle: ankle_from_world * (hip_offset - ankle.translation.vector),
            relative: (waist_rotation.inverse() * ankle.rotation)
                .to_rotation_matrix()
                .into_inner(),
        }
    }
}

/// [`leg_ik_trig`] for an analytic leg at a waist of `frame`'s attitude: from the
/// frame's parts where the leg's hip axes meet, otherwise by [`leg_ik_trig`] (whose
/// hip centre turns with the yaw). The same solution to rounding.
#[inline]
pub fn leg_ik_trig_framed(
    model: &Model,
    side: Side,
    frame: &LegFrame,
    waist: &Isometry3<f64>,
) -> LegTrigSolution {
    let leg = model.leg(side);
    if leg.hip_yaw_offset != Vector3::zeros() {
        return leg_ik_trig(model, side, waist, &frame.ankle);
    }
    let r = frame.ankle_from_world * waist.translation.vector + frame.hip_in_ankle;
    leg_ik_trig_local(leg, &r, &frame.relative, false)
}

/// Leg IK for any leg: the analytic solver where it applies, otherwise the numeric one
/// ([`super::numeric_ik`]) warm-started from `seed`. A numeric solution that misses the
/// commanded foot pose (a joint limit or a locked coupled joint in the way) is an error
/// naming the leg and the miss; with a straight knee (Eq. 21) only the orientation must
/// be met, as for the analytic solver.
pub fn solve_leg(
    model: &Model,
    side: Side,
    waist: &Isometry3<f64>,
    ankle: &Isometry3<f64>,
    seed: &[f64; 6],
) -> Result<LegIkSolution, PlanError> {
    if model.leg(side).analytic_ik {
        return Ok(leg_ik(model, side, waist, ankle));
    }
    let (sol, res) =
        super::numeric_ik::leg_ik_numeric_with_residual(model, side, waist, ankle, seed);
    let position_miss = if sol.knee_straight { 0.0 } else { res.position };
    if position_miss > NUMERIC_IK_TOL_M || res.orientation > NUMERIC_IK_TOL_RAD {
        return Err(PlanError::Invalid(format!(
            "the {} leg of {} cannot take the commanded foot pose: the numeric IK misses it by {:.2e} m and {:.2e} rad ({})",
            side.name(),
            model.name,
            position_miss,
            res.orientation,
            super::numeric_ik::blocking_joints(model, side, &sol.q)
        )));
    }
    Ok(sol)
}

/// [`solve_leg`] as cosines and sines, from the sample's [`LegFrame`]: an analytic leg
/// by [`leg_ik_trig_framed`] (`q` untouched: its angles are formed from the cosines
/// and sines when needed), a numeric leg by the numeric IK warm-started from `q`, which
/// then holds its solution (a miss is an error, as for [`solve_leg`]).
pub fn solve_leg_framed(
    model: &Model,
    side: Side,
    frame: &LegFrame,
    waist: &Isometry3<f64>,
    q: &mut [f64; 6],
) -> Result<LegTrigSolution, PlanError> {
    if model.leg(side).analytic_ik {
        return Ok(leg_ik_trig_framed(model, side, frame, waist));
    }
    let sol = solve_leg(model, side, waist, &frame.ankle, q)?;
    *q = sol.q;
    Ok(LegTrigSolution {
        trig: JointTrig::of(&sol.q),
        knee_straight: sol.knee_straight,
        hip_ankle_distance: sol.hip_ankle_distance,
    })
}

/// How far a numeric leg IK solution may miss the commanded foot pose, m and rad.
pub const NUMERIC_IK_TOL_M: f64 = 1e-6;
pub const NUMERIC_IK_TOL_RAD: f64 = 1e-6;

/// The highest waist z at which the leg reaches `ankle` with a straight knee
/// (hip-ankle distance exactly L1 + L2), the waist keeping its x, y and attitude
/// (DESIGN 1.4, Eq. 21). `None` when the ankle is horizontally beyond the leg length.
pub fn max_waist_z(
    model: &Model,
    side: Side,
    waist_xy: [f64; 2],
    waist_rotation: &UnitQuaternion<f64>,
    ankle: &Isometry3<f64>,
) -> Option<f64> {
    let leg = model.leg(side);
    let hip_offset = waist_rotation.transform_vector(&leg.hip_in_base);
    let d = ankle.translation.vector;
    let dx = waist_xy[0] + hip_offset.x - d.x;
    let dy = waist_xy[1] + hip_offset.y - d.y;
    let reach2 = leg.length().powi(2) - dx * dx - dy * dy;
    (reach2 >= 0.0).then(|| d.z + reach2.sqrt() - hip_offset.z)
}

/// World pose of the ankle (foot link) frame for a flat foot whose sole centre is at
/// (x, y) on the ground (z = 0) plus `lift`, with yaw `yaw`.
pub fn ankle_pose(model: &Model, sole_center: [f64; 2], lift: f64, yaw: f64) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let off = rot.transform_vector(&Vector3::new(-model.foot.center_offset_x, 0.0, 0.0));
    Isometry3::from_parts(
        nalgebra::Translation3::new(
            sole_center[0] + off.x,
            sole_center[1] + off.y,
            model.foot.sole_depth + lift,
        ),
        rot,
    )
}

/// One rigid body of the [`BodySet`]: a composite of links that move together.
#[derive(Clone, Debug)]
pub struct Body {
    pub mass: f64,
    /// COM in the carrier frame, m.
    pub com: Vector3<f64>,
    /// Inertia about the COM in carrier-frame axes, kg m^2.
    pub inertia: Matrix3<f64>,
}

/// The model as 13 composite rigid bodies for the planner: body 0 is the base with
/// every link that does not move with a leg joint (the trunk and arms, whose joints
/// the planner holds at `home`), bodies 1 + 6 s + k the links carried by joint k of
/// leg s (the link itself and any link fixed to it).
///
/// This is exact for plans that move only the leg joints and lets the hot loops
/// evaluate 12 joint rotations instead of the whole tree.
#[derive(Clone, Debug)]
pub struct BodySet {
    pub bodies: Vec<Body>,
    /// Per leg and joint k: the fixed transform from the previous carrier (base for
    /// k = 0) to joint k's frame before its rotation.
    pub pre: [[Isometry3<f64>; 6]; 2],
    /// Per leg and joint k: the joint axis in its own frame, canonical sign folded in
    /// with the model value (we rotate by the model q).
    pub axis: [[nalgebra::Unit<Vector3<f64>>; 6]; 2],
    /// Carrier frame of the foot link (the ankle frame) relative to leg body 5.
    pub foot_in_carrier: [Isometry3<f64>; 2],
    /// Per leg and joint k: the structure [`Self::leg_poses`] exploits.
    steps: [[JointStep; 6]; 2],
    /// Sum of the body masses, kg.
    mass_total: f64,
}

/// The structure of one joint's step `frame * pre * Rot(axis, q)` of a leg chain that
/// lets [`BodySet::leg_poses`] skip products with exact zeros and ones: most models
/// have joint frames that are pure translations of their parents and joint axes along
/// a frame axis (hoap1 everywhere). Skipping those terms gives bit-for-bit the
/// general product, whose every other term is `x * 0` or `x * 1`.
#[derive(Clone, Copy, Debug)]
struct JointStep {
    /// `pre`'s rotation is exactly the identity.
    pre_is_translation: bool,
    /// The one nonzero component of the axis (0 = x, 1 = y, 2 = z), if only one is.
    principal_axis: Option<usize>,
}

impl JointStep {
    fn of(pre: &Isometry3<f64>, axis: &Vector3<f64>) -> Self {
        let nonzero: Vec<usize> = (0..3).filter(|&i| axis[i] != 0.0).collect();
        JointStep {
            pre_is_translation: pre.rotation.coords == nalgebra::Vector4::new(0.0, 0.0, 0.0, 1.0),
            principal_axis: (nonzero.len() == 1).then(|| nonzero[0]),
        }
    }
}

/// `a * Rot(axis, q)` for a unit `axis` along frame axis `i`, where `h` is the
/// quaternion of that rotation: nalgebra's quaternion product with the terms that
/// multiply `h`'s zero components left out (they add exact zeros), in the same order.
#[inline]
fn mul_principal(
    a: &UnitQuaternion<f64>,
    h: &UnitQuaternion<f64>,
    i: usize,
) -> UnitQuaternion<f64> {
    let (s0, s1, s2, s3) = (a.i, a.j, a.k, a.w);
    let c = h.w;
    let q = match i {
        0 => {
            let v = h.i;
            nalgebra::Quaternion::new(
                s3 * c - s0 * v,
                s3 * v + s0 * c,
                s1 * c + s2 * v,
                s2 * c - s1 * v,
            )
        }
        1 => {
            let v = h.j;
            nalgebra::Quaternion::new(
                s3 * c - s1 * v,
                s0 * c - s2 * v,
                s3 * v + s1 * c,
                s0 * v + s2 * c,
            )
        }
        _ => {
            let v = h.k;
            nalgebra::Quaternion::new(
                s3 * c - s2 * v,
                s0 * c + s1 * v,
                s1 * c - s0 * v,
                s3 * v + s2 * c,
            )
        }
    };
    UnitQuaternion::new_unchecked(q)
}

/// Number of bodies in a [`BodySet`].
pub const NBODIES: usize = 13;

impl BodySet {
    pub fn new(model: &Model) -> Result<Self, PlanError> {
        let mut data = super::model::Data::new(model);
        super::model::forward_kinematics(model, &mut data, &Isometry3::identity(), &model.home);
        // carrier[i]: body index of link i.
        let mut carrier = vec![0usize; model.links.len()];
        let mut leg_joint_body = std::collections::HashMap::new();
        for side in Side::BOTH {
            for (k, &j) in model.leg(side).joints.iter().enumerate() {
                leg_joint_body.insert(j, 1 + 6 * side.index() + k);
            }
        }
        for (i, link) in model.links.iter().enumerate().skip(1) {
            let j = link.parent_joint.expect("non-base link has a joint");
            carrier[i] = match leg_joint_body.get(&j) {
                Some(&b) => b,
                None => {
                    if model.joints[j].kind == JointKind::Revolute
                        && carrier[model.joints[j].parent] != 0
                    {
                        return Err(PlanError::Invalid(format!(
                            "joint {} moves a link below a leg joint but is not in the leg chain",
                            model.joints[j].name
                        )));
                    }
                    carrier[model.joints[j].parent]
                }
            };
        }
        let carrier_link = |b: usize| -> usize {
            if b == 0 {
                0
            } else {
                let side = if b <= 6 { Side::Left } else { Side::Right };
                model.joints[model.leg(side).joints[(b - 1) % 6]].child
            }
        };
        let mut bodies = Vec::with_capacity(NBODIES);
        for b in 0..NBODIES {
            let frame = data.link_pose[carrier_link(b)];
            let mut mass = 0.0;
            let mut moment = Vector3::zeros();
            for (i, l) in model.links.iter().enumerate() {
                if carrier[i] == b {
                    mass += l.mass;
                    moment += l.mass
                        * frame
                            .inverse_transform_point(&data.com_world[i].into())
                            .coords;
                }
            }
            let com = if mass > 0.0 {
                moment / mass
            } else {
                Vector3::zeros()
            };
            let mut inertia = Matrix3::zeros();
            for (i, l) in model.links.iter().enumerate() {
                if carrier[i] == b {
                    let rel = frame.inverse() * data.link_pose[i];
                    let r = rel.rotation.to_rotation_matrix();
                    let d = frame
                        .inverse_transform_point(&data.com_world[i].into())
                        .coords
                        - com;
                    inertia += r.matrix() * l.inertia * r.matrix().transpose()
                        + l.mass * (Matrix3::identity() * d.dot(&d) - d * d.transpose());
                }
            }
            bodies.push(Body { mass, com, inertia });
        }
        let mut pre = [[Isometry3::identity(); 6]; 2];
        let mut axis = [[Vector3::z_axis(); 6]; 2];
        let mut foot_in_carrier = [Isometry3::identity(); 2];
        for side in Side::BOTH {
            let leg = model.leg(side);
            let s = side.index();
            for k in 0..6 {
                let j = &model.joints[leg.joints[k]];
                let prev_link = if k == 0 {
                    0
                } else {
                    model.joints[leg.joints[k - 1]].child
                };
                // Pose of the joint's parent link relative to the previous carrier at
                // home (fixed links or non-leg joints at home in between).
                let parent_rel = data.link_pose[prev_link].inverse() * data.link_pose[j.parent];
                pre[s][k] = parent_rel * j.origin;
                axis[s][k] = j.axis;
            }
            let last = model.joints[leg.joints[5]].child;
            foot_in_carrier[s] = data.link_pose[last].inverse() * data.link_pose[leg.foot_link];
        }
        let steps = std::array::from_fn(|s| {
            std::array::from_fn(|k| JointStep::of(&pre[s][k], &axis[s][k].into_inner()))
        });
        Ok(BodySet {
            mass_total: bodies.iter().map(|b| b.mass).sum(),
            bodies,
            pre,
            axis,
            foot_in_carrier,
            steps,
        })
    }

    /// World poses of the 6 carriers of a leg from the waist pose and the leg's
    /// model joint values.
    #[inline]
    pub fn leg_poses(
        &self,
        side: Side,
        waist: &Isometry3<f64>,
        q: &[f64; 6],
        out: &mut [Isometry3<f64>; 6],
    ) {
        self.chain_poses(
            side,
            waist,
            |k, axis| UnitQuaternion::from_axis_angle(axis, q[k]),
            out,
        );
    }

    /// [`Self::leg_poses`] from the cosines and sines of the joint values.
    #[inline]
    pub fn leg_poses_trig(
        &self,
        side: Side,
        waist: &Isometry3<f64>,
        trig: &JointTrig,
        out: &mut [Isometry3<f64>; 6],
    ) {
        self.chain_poses(side, waist, |k, axis| trig.joint_rotation(k, axis), out);
    }

    /// The carriers' world poses with `joint(k, axis)` the rotation of joint k.
    #[inline]
    fn chain_poses(
        &self,
        side: Side,
        waist: &Isometry3<f64>,
        joint: impl Fn(usize, &Unit<Vector3<f64>>) -> UnitQuaternion<f64>,
        out: &mut [Isometry3<f64>; 6],
    ) {
        let s = side.index();
        let mut frame = *waist;
        for k in 0..6 {
            let step = self.steps[s][k];
            let pre = &self.pre[s][k];
            let joint = joint(k, &self.axis[s][k]);
            let moved = if step.pre_is_translation {
                Isometry3::from_parts(
                    (frame.translation.vector
                        + frame.rotation.transform_vector(&pre.translation.vector))
                    .into(),
                    frame.rotation,
                )
            } else {
                frame * pre
            };
            frame = match step.principal_axis {
                Some(i) => Isometry3::from_parts(
                    moved.translation,
                    mul_principal(&moved.rotation, &joint, i),
                ),
                None => moved * joint,
            };
            out[k] = frame;
        }
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.mass_total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::robot::hoap1;
    use crate::gait::robot::model::{Data, center_of_gravity, forward_kinematics, rpy};
    use nalgebra::{Rotation3, Translation3};

    /// The analytic IK as the rotation product it solves (the form [`leg_ik`] had
    /// before it took its sines from vectors): the reference of its unit test.
    ///
    /// With r the hip centre in the ankle frame and l = |r|: knee bend q4 by Eq. 20/21;
    /// ankle roll q6 = atan2(r_y, r_z); ankle pitch q5 = beta - q4 - atan2(r_x, r_yz) with
    /// beta = atan2(L2 sin q4, L1 + L2 cos q4) the angle of the hip-ankle line against the
    /// thigh; then the hip rotation Rz(q1) Rx(q2) Ry(q3) = R_waist^T R_ankle Rx(-q6)
    /// Ry(-(q4 + q5)) gives q1 = atan2(-M01, M11), q2 = atan2(M21, cos q2), q3 =
    /// atan2(-M20, M22).
    fn leg_ik_by_rotations(
        model: &Model,
        side: Side,
        waist: &Isometry3<f64>,
        ankle: &Isometry3<f64>,
    ) -> LegIkSolution {
        let leg = model.leg(side);
        let hip = hip_position(leg, waist);
        let r = ankle
            .rotation
            .inverse_transform_vector(&(hip - ankle.translation.vector));
        let l = r.norm();
        let (q4, knee_straight) = knee_bend(leg.thigh, leg.shank, l);
        let (s4, c4) = q4.sin_cos();
        let beta = (leg.shank * s4).atan2(leg.thigh + leg.shank * c4);
        let q6 = r.y.atan2(r.z);
        let ryz = r.z.signum() * r.y.hypot(r.z);
        let q5 = beta - q4 - r.x.atan2(ryz);
        let rw = waist.rotation.to_rotation_matrix();
        let ra = ankle.rotation.to_rotation_matrix();
        let m: Matrix3<f64> = rw.matrix().transpose()
            * ra.matrix()
            * Rotation3::from_axis_angle(&Vector3::x_axis(), -q6).matrix()
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -(q4 + q5)).matrix();
        let q1 = (-m[(0, 1)]).atan2(m[(1, 1)]);
        let (s1, c1) = q1.sin_cos();
        let q2 = m[(2, 1)].atan2(-m[(0, 1)] * s1 + m[(1, 1)] * c1);
        let q3 = (-m[(2, 0)]).atan2(m[(2, 2)]);
        leg_solution(leg, [q1, q2, q3, q4, q5, q6], knee_straight, l)
    }

    /// Knee bend of Eq. 20 with DESIGN 1's convention: `pi - acos(clamp((L1^2 + L2^2 -
    /// l^2) / (2 L1 L2), -1, 1))`; 0 = straight. Returns (bend, clamp active).
    fn knee_bend(l1: f64, l2: f64, l: f64) -> (f64, bool) {
        let c = (l1 * l1 + l2 * l2 - l * l) / (2.0 * l1 * l2);
        // Eq. 21: beyond reach (c < -1) the knee is straight.
        let straight = c <= -1.0;
        (std::f64::consts::PI - c.clamp(-1.0, 1.0).acos(), straight)
    }

    /// The model joint values of canonical leg angles (the axis signs of [`LegChain`]
    /// folded in), with the knee's Eq. 21 clamp and the hip-ankle distance l, m.
    fn leg_solution(
        leg: &LegChain,
        canonical: [f64; 6],
        knee_straight: bool,
        l: f64,
    ) -> LegIkSolution {
        LegIkSolution {
            q: std::array::from_fn(|k| leg.axis_sign[k] * canonical[k]),
            knee_straight,
            hip_ankle_distance: l,
        }
    }

    fn apply(model: &Model, q: &mut [f64], side: Side, sol: &LegIkSolution) {
        for k in 0..6 {
            q[model.leg(side).q_indices[k]] = sol.q[k];
        }
    }

    /// The vector-sine IK solves the same rotation product: over waists that pitch,
    /// roll and turn and feet across the workspace, knees from folded to beyond reach
    /// (Eq. 21), every joint within 1e-12 rad of [`leg_ik_by_rotations`].
    #[test]
    fn leg_ik_agrees_with_the_rotation_product() {
        let m = hoap1::model();
        let mut worst = 0.0f64;
        let mut straight = 0;
        for (side, waist, ankle) in workspace_cases(&m, 20_000) {
            let a = leg_ik(&m, side, &waist, &ankle);
            let b = leg_ik_by_rotations(&m, side, &waist, &ankle);
            assert_eq!(a.knee_straight, b.knee_straight);
            straight += usize::from(a.knee_straight);
            for k in 0..6 {
                worst = worst.max((a.q[k] - b.q[k]).abs());
            }
        }
        eprintln!(
            "{straight} straight knees of 40000 solves; largest joint difference {worst:e} rad"
        );
        assert!(
            straight > 100,
            "the cases must include straight knees, got {straight}"
        );
        assert!(worst < 1e-12, "largest joint difference {worst:e} rad");
    }

    /// [`leg_ik_trig_framed`], from a sample's [`LegFrame`] and the waist position,
    /// is [`leg_ik_trig`]: every cosine and sine within 1e-13, the same knee state
    /// (where the knee is not within 1e-12 of straight, where rounding may decide it)
    /// and distance, over the workspace and at waist positions away from the one the
    /// frame was formed at (the frame holds only the attitude).
    #[test]
    fn leg_ik_from_a_leg_frame_is_the_leg_ik() {
        let m = hoap1::model();
        let (mut worst, mut straight) = (0.0f64, 0);
        for (i, (side, waist, ankle)) in workspace_cases(&m, 5_000).into_iter().enumerate() {
            let frame = LegFrame::new(m.leg(side), &waist.rotation, &ankle);
            let moved = Isometry3::from_parts(
                Translation3::from(
                    waist.translation.vector + Vector3::new(0.01, -0.004, 0.02) * (i as f64).sin(),
                ),
                waist.rotation,
            );
            let a = leg_ik_trig_framed(&m, side, &frame, &moved);
            let b = leg_ik_trig(&m, side, &moved, &ankle);
            let reach = m.leg(side).length();
            if (b.hip_ankle_distance - reach).abs() > 1e-12 {
                assert_eq!(a.knee_straight, b.knee_straight);
            }
            straight += usize::from(b.knee_straight);
            assert!((a.hip_ankle_distance - b.hip_ankle_distance).abs() < 1e-15);
            for k in 0..6 {
                worst = worst
                    .max((a.trig.cos[k] - b.trig.cos[k]).abs())
                    .max((a.trig.sin[k] - b.trig.sin[k]).abs());
            }
        }
        assert!(
            straight > 10,
            "the cases must include straight knees, got {straight}"
        );
        assert!(worst < 1e-13, "largest cosine or sine difference {worst:e}");
    }

    /// Leg IK cases over waists that pitch, roll and turn and feet across the
    /// workspace, knees from folded to beyond reach (Eq. 21): `count` waists, each
    /// with both legs' ankles.
    fn workspace_cases(m: &Model, count: usize) -> Vec<(Side, Isometry3<f64>, Isometry3<f64>)> {
        let l = m.leg(Side::Left).length();
        let mut cases = Vec::with_capacity(2 * count);
        for i in 0..count {
            let t = i as f64;
            let waist = Isometry3::from_parts(
                Translation3::new(
                    0.05 * (0.37 * t).sin(),
                    0.03 * (0.91 * t).cos(),
                    0.7 * l + 0.6 * l * (0.13 * t).sin().abs(),
                ),
                rpy(
                    0.2 * (0.7 * t).sin(),
                    0.3 * (0.29 * t).cos(),
                    0.8 * (0.11 * t).sin(),
                ),
            );
            for side in Side::BOTH {
                let y = if side == Side::Left { 0.04 } else { -0.04 };
                let ankle = ankle_pose(
                    m,
                    [0.15 * l * (0.53 * t).cos(), y],
                    0.2 * l * (0.17 * t).sin().abs(),
                    0.5 * (0.41 * t).cos(),
                );
                cases.push((side, waist, ankle));
            }
        }
        cases
    }

    /// The half-angle quaternion of [`JointTrig::joint_rotation`] is the rotation of
    /// the angle: within 1e-15 rad of `from_axis_angle` and unit to 1e-15 over (-pi,
    /// pi], tiny angles and angles near pi included.
    #[test]
    fn joint_rotation_from_cos_and_sin_is_the_rotation_of_the_angle() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        let axis = Unit::new_unchecked(axis);
        let mut angles: Vec<f64> = (0..2000)
            .map(|i| {
                -std::f64::consts::PI
                    + 1e-3
                    + i as f64 * (2.0 * std::f64::consts::PI - 1e-3) / 1999.0
            })
            .collect();
        angles.extend([
            0.0,
            1e-12,
            -1e-9,
            3e-7,
            std::f64::consts::PI,
            std::f64::consts::PI - 1e-8,
        ]);
        for q in angles {
            let mut v = [0.0; 6];
            v[2] = q;
            let r = JointTrig::of(&v).joint_rotation(2, &axis);
            let e = UnitQuaternion::from_axis_angle(&axis, q);
            let d = r.angle_to(&e);
            assert!(d <= 1e-15, "q = {q}: {d:e} rad apart");
            assert!(
                (r.into_inner().norm() - 1.0).abs() < 1e-15,
                "q = {q}: not unit"
            );
        }
    }

    /// The hot loops' path, [`leg_ik_trig`] into [`BodySet::leg_poses_trig`], gives the
    /// frames of [`leg_ik`]'s angles through [`BodySet::leg_poses`] to rounding (1e-14
    /// m and rad), knees beyond reach included.
    #[test]
    fn leg_poses_from_the_ik_trig_are_the_poses_of_its_angles() {
        let m = hoap1::model();
        let bs = BodySet::new(&m).unwrap();
        let (mut worst_m, mut worst_rad, mut straight) = (0.0f64, 0.0f64, 0);
        for (side, waist, ankle) in workspace_cases(&m, 5_000) {
            let trig = leg_ik_trig(&m, side, &waist, &ankle);
            let angles = leg_ik(&m, side, &waist, &ankle);
            assert_eq!(trig.knee_straight, angles.knee_straight);
            straight += usize::from(trig.knee_straight);
            let (mut a, mut b) = ([Isometry3::identity(); 6], [Isometry3::identity(); 6]);
            bs.leg_poses_trig(side, &waist, &trig.trig, &mut a);
            bs.leg_poses(side, &waist, &angles.q, &mut b);
            for k in 0..6 {
                worst_m = worst_m.max((a[k].translation.vector - b[k].translation.vector).norm());
                worst_rad = worst_rad.max(a[k].rotation.angle_to(&b[k].rotation));
            }
        }
        assert!(
            straight > 10,
            "the cases must include straight knees, got {straight}"
        );
        assert!(
            worst_m < 1e-14 && worst_rad < 1e-14,
            "{worst_m:e} m, {worst_rad:e} rad"
        );
    }

    #[test]
    fn ik_then_fk_returns_the_commanded_foot_poses() {
        let m = hoap1::model();
        let mut d = Data::new(&m);
        let waists = [
            Isometry3::from_parts(Translation3::new(0.01, 0.005, 0.24), rpy(0.02, -0.03, 0.1)),
            Isometry3::from_parts(Translation3::new(-0.02, 0.0, 0.22), rpy(0.0, 0.0, -0.3)),
        ];
        let feet = [
            (Side::Left, ankle_pose(&m, [0.03, 0.05], 0.01, 0.2)),
            (Side::Right, ankle_pose(&m, [-0.02, -0.04], 0.0, -0.1)),
        ];
        for w in &waists {
            let mut q = m.home.clone();
            for (side, a) in &feet {
                let sol = leg_ik(&m, *side, w, a);
                assert!(!sol.knee_straight);
                apply(&m, &mut q, *side, &sol);
            }
            forward_kinematics(&m, &mut d, w, &q);
            for (side, a) in &feet {
                let got = d.link_pose[m.leg(*side).foot_link];
                assert!((got.translation.vector - a.translation.vector).norm() < 1e-12);
                assert!(got.rotation.angle_to(&a.rotation) < 1e-9);
            }
        }
    }

    #[test]
    fn stretched_knee_is_straight_and_nearest() {
        let m = hoap1::model();
        let mut d = Data::new(&m);
        let a = ankle_pose(&m, [0.02, 0.039], 0.0, 0.05);
        let w = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.40), rpy(0.0, 0.0, 0.0));
        let sol = leg_ik(&m, Side::Left, &w, &a);
        assert!(sol.knee_straight);
        assert_eq!(sol.q[3], 0.0);
        assert!(sol.hip_ankle_distance > 0.2);
        let mut q = m.home.clone();
        apply(&m, &mut q, Side::Left, &sol);
        forward_kinematics(&m, &mut d, &w, &q);
        let got = d.link_pose[m.leg(Side::Left).foot_link];
        let hip = hip_position(m.leg(Side::Left), &w);
        // On the hip-ankle line at distance L from the hip, foot orientation kept.
        let dir = (a.translation.vector - hip).normalize();
        let expect = hip + dir * 0.2;
        assert!((got.translation.vector - expect).norm() < 1e-12);
        assert!(got.rotation.angle_to(&a.rotation) < 1e-9);
    }

    #[test]
    fn max_waist_z_straightens_the_knee_exactly() {
        let m = hoap1::model();
        let a = ankle_pose(&m, [0.03, 0.045], 0.0, 0.1);
        let rot = rpy(0.0, 0.0, 0.05);
        let z = max_waist_z(&m, Side::Left, [0.0, 0.0], &rot, &a).unwrap();
        let w = Isometry3::from_parts(Translation3::new(0.0, 0.0, z), rot);
        let sol = leg_ik(&m, Side::Left, &w, &a);
        assert!((sol.hip_ankle_distance - 0.2).abs() < 1e-12);
        assert!(sol.q[3].abs() < 1e-6);
        assert!(max_waist_z(&m, Side::Left, [0.5, 0.0], &rot, &a).is_none());
    }

    #[test]
    fn body_set_matches_full_fk() {
        let m = hoap1::model();
        let bs = BodySet::new(&m).unwrap();
        assert!((bs.total_mass() - m.total_mass).abs() < 1e-12);
        let mut d = Data::new(&m);
        let w = Isometry3::from_parts(Translation3::new(0.01, 0.0, 0.23), rpy(0.0, 0.0, 0.2));
        let mut q = m.home.clone();
        for side in Side::BOTH {
            let sol = leg_ik(
                &m,
                side,
                &w,
                &ankle_pose(&m, [0.02, side.sign() * 0.04], 0.005, 0.1),
            );
            apply(&m, &mut q, side, &sol);
        }
        forward_kinematics(&m, &mut d, &w, &q);
        let full = center_of_gravity(&m, &d);
        let mut acc = bs.bodies[0].mass * w.transform_point(&bs.bodies[0].com.into()).coords;
        let mut poses = [Isometry3::identity(); 6];
        for side in Side::BOTH {
            let mut ql = [0.0; 6];
            for k in 0..6 {
                ql[k] = q[m.leg(side).q_indices[k]];
            }
            bs.leg_poses(side, &w, &ql, &mut poses);
            for k in 0..6 {
                let b = &bs.bodies[1 + 6 * side.index() + k];
                acc += b.mass * poses[k].transform_point(&b.com.into()).coords;
            }
            let foot = poses[5] * bs.foot_in_carrier[side.index()];
            assert!(
                (foot.translation.vector - d.link_pose[m.leg(side).foot_link].translation.vector)
                    .norm()
                    < 1e-12
            );
        }
        assert!((acc / m.total_mass - full).norm() < 1e-12);
    }
}
