//! Numeric leg inverse kinematics for legs the analytic solution does not fit (hip
//! roll and pitch axes that do not meet, a hip yaw axis more than 1 % of the leg off
//! the hip centre, NAO's tilted and coupled hip yaw-pitch joint):
//! damped least squares on the 6x6 leg Jacobian, with joint limits and the paper's
//! stretched-knee approximation (Eq. 21).
//!
//! Frames: `waist` is the base (link 0) pose in the world, `ankle` the world pose of the
//! leg's foot link (whose frame sits at the ankle centre, see [`super::urdf`]). Joint
//! values are the model's (not canonical), in leg order hip yaw, hip roll, hip pitch,
//! knee, ankle pitch, ankle roll. Metres, radians.
//!
//! Straight knee (Eq. 21): when the hip-ankle distance is at least L1 + L2 the knee is
//! held straight and the ankle target is moved onto the sphere of radius L1 + L2
//! around the hip centre along the hip-target line (the nearest reachable point), so the
//! solver still places the foot with the commanded orientation; `knee_straight` says so.
//! A knee is never bent backwards (canonical bend >= 0), whatever the URDF limits allow.
//!
//! No allocation: fixed-size nalgebra types only; a warm-started solve takes a few
//! iterations (see `benches/numeric_ik.rs`).

use super::model::{LegIkSolution, Model, Side};
use nalgebra::{Isometry3, Matrix6, Unit, UnitQuaternion, Vector3, Vector6};

/// How closely a numeric solution meets the commanded ankle pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkResidual {
    /// Ankle position error against the commanded pose, m (with a straight knee,
    /// the distance by which the target was out of reach).
    pub position: f64,
    /// Ankle orientation error, rad.
    pub orientation: f64,
    /// Damped least-squares iterations used.
    pub iterations: usize,
}

/// Iteration cap: a cold start from the zero posture needs about ten.
const MAX_ITERATIONS: usize = 60;
/// Convergence: position error, m, and orientation error, rad.
const POSITION_TOL: f64 = 1e-11;
const ORIENTATION_TOL: f64 = 1e-10;
/// Levenberg damping, relative to the squared leg length: small enough for
/// Gauss-Newton's quadratic convergence, large enough to keep a nearly straight leg's
/// step bounded.
const DAMPING: f64 = 1e-10;
/// Largest joint change per iteration, rad.
const MAX_STEP: f64 = 0.4;

/// The leg as seen by the solver, in chain order (base to foot).
struct Chain {
    /// Fixed transform from the previous chain joint's child frame (the base for the
    /// first) to this joint's child frame at q = 0.
    pre: [Isometry3<f64>; 6],
    axis: [Unit<Vector3<f64>>; 6],
    lower: [f64; 6],
    upper: [f64; 6],
    /// Leg slot (0 hip yaw .. 5 ankle roll) of each chain position.
    slot: [usize; 6],
    knee: usize,
}

fn chain(model: &Model, side: Side) -> Chain {
    let leg = model.leg(side);
    let mut slot = [0usize, 1, 2, 3, 4, 5];
    // Joints are stored in topological order, so index order is chain order.
    slot.sort_by_key(|&s| leg.joints[s]);
    let mut c = Chain {
        pre: [Isometry3::identity(); 6],
        axis: [Vector3::x_axis(); 6],
        lower: [0.0; 6],
        upper: [0.0; 6],
        slot,
        knee: 0,
    };
    let mut above = 0usize;
    for (k, &s) in slot.iter().enumerate() {
        let j = &model.joints[leg.joints[s]];
        let mut t = j.origin;
        let mut link = j.parent;
        // Fixed joints (and, should there be any, non-leg joints at home) between
        // consecutive leg joints fold into one transform.
        while link != above {
            let pj = model.links[link]
                .parent_joint
                .expect("a leg chain hangs from the base");
            let pjt = &model.joints[pj];
            let local = match pjt.q_index {
                Some(qi) => pjt.origin * UnitQuaternion::from_axis_angle(&pjt.axis, model.home[qi]),
                None => pjt.origin,
            };
            t = local * t;
            link = pjt.parent;
        }
        c.pre[k] = t;
        c.axis[k] = j.axis;
        c.lower[k] = j.lower;
        c.upper[k] = j.upper;
        if s == 3 {
            c.knee = k;
            // Canonical bend >= 0: q_model = axis_sign * bend.
            if leg.axis_sign[3] > 0.0 {
                c.lower[k] = c.lower[k].max(0.0);
            } else {
                c.upper[k] = c.upper[k].min(0.0);
            }
        }
        above = j.child;
    }
    c
}

/// Foot pose in the base frame and the world position and axis of every joint.
#[inline]
fn fk(c: &Chain, q: &[f64; 6]) -> (Isometry3<f64>, [Vector3<f64>; 6], [Vector3<f64>; 6]) {
    let mut t = Isometry3::identity();
    let mut p = [Vector3::zeros(); 6];
    let mut a = [Vector3::zeros(); 6];
    for k in 0..6 {
        let frame = t * c.pre[k];
        p[k] = frame.translation.vector;
        a[k] = frame.rotation * c.axis[k].into_inner();
        t = frame * UnitQuaternion::from_axis_angle(&c.axis[k], q[k]);
    }
    (t, p, a)
}

/// Numeric leg IK warm-started from `seed` (model joint values in leg order).
pub fn leg_ik_numeric(
    model: &Model,
    side: Side,
    waist: &Isometry3<f64>,
    ankle: &Isometry3<f64>,
    seed: &[f64; 6],
) -> LegIkSolution {
    leg_ik_numeric_with_residual(model, side, waist, ankle, seed).0
}

/// [`leg_ik_numeric`] and how closely its solution meets the target: a caller that
/// must not accept a pose the leg cannot take (a turn with NAO's locked hip yaw-pitch,
/// a joint limit in the way) checks the residual.
pub fn leg_ik_numeric_with_residual(
    model: &Model,
    side: Side,
    waist: &Isometry3<f64>,
    ankle: &Isometry3<f64>,
    seed: &[f64; 6],
) -> (LegIkSolution, IkResidual) {
    let leg = model.leg(side);
    let c = chain(model, side);
    let target = waist.inv_mul(ankle);
    let hip = leg.hip_in_base;
    let to_target = target.translation.vector - hip;
    let distance = to_target.norm();
    let (l1, l2) = (leg.thigh, leg.shank);
    let reach = l1 + l2;
    let knee_sign = leg.axis_sign[3];

    let mut q = [0.0; 6];
    let mut free = [true; 6];
    for k in 0..6 {
        q[k] = seed[c.slot[k]].clamp(c.lower[k], c.upper[k]);
        free[k] = c.upper[k] - c.lower[k] > 1e-12;
    }
    let knee_straight = distance >= reach;
    let mut goal = target;
    if knee_straight {
        // Eq. 21: knee straight, the ankle at the nearest reachable point.
        q[c.knee] = 0.0_f64.clamp(c.lower[c.knee], c.upper[c.knee]);
        free[c.knee] = false;
        if distance > 0.0 {
            goal.translation.vector = hip + to_target * (reach / distance);
        }
    } else {
        // The hip-ankle distance fixes the knee (law of cosines, exact where the hip
        // and ankle axes meet); start there unless the seed is already close, since a
        // straight seed leaves the Jacobian blind to the leg's length.
        let cos_inner =
            ((l1 * l1 + l2 * l2 - distance * distance) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let bend = std::f64::consts::PI - cos_inner.acos();
        let seed_bend = knee_sign * q[c.knee];
        if seed_bend < 0.05 || (seed_bend - bend).abs() > 0.05 {
            q[c.knee] = (knee_sign * bend).clamp(c.lower[c.knee], c.upper[c.knee]);
        }
    }

    let w = reach; // orientation rows in metres at the leg's scale
    let damping = DAMPING * reach * reach;
    let mut iterations = 0;
    let (mut pos_err, mut rot_err);
    loop {
        let (foot, p, a) = fk(&c, &q);
        let ep = goal.translation.vector - foot.translation.vector;
        let er = (goal.rotation * foot.rotation.inverse()).scaled_axis();
        pos_err = ep.norm();
        rot_err = er.norm();
        if (pos_err < POSITION_TOL && rot_err < ORIENTATION_TOL) || iterations >= MAX_ITERATIONS {
            break;
        }
        iterations += 1;
        let mut jac = Matrix6::zeros();
        for k in 0..6 {
            if free[k] {
                let lin = a[k].cross(&(foot.translation.vector - p[k]));
                jac.fixed_view_mut::<3, 1>(0, k).copy_from(&lin);
                jac.fixed_view_mut::<3, 1>(3, k).copy_from(&(a[k] * w));
            }
        }
        let e = Vector6::new(ep.x, ep.y, ep.z, er.x * w, er.y * w, er.z * w);
        let jt = jac.transpose();
        let mut h = jt * jac;
        for k in 0..6 {
            h[(k, k)] += if free[k] { damping } else { 1.0 };
        }
        let g = jt * e;
        let Some(chol) = h.cholesky() else { break };
        let mut dq = chol.solve(&g);
        let largest = dq.amax();
        if largest > MAX_STEP {
            dq *= MAX_STEP / largest;
        }
        let mut moved = 0.0_f64;
        for k in 0..6 {
            if free[k] {
                let next = (q[k] + dq[k]).clamp(c.lower[k], c.upper[k]);
                moved = moved.max((next - q[k]).abs());
                q[k] = next;
            }
        }
        if moved < 1e-14 {
            break; // stalled against a limit or at the least-squares optimum
        }
    }
    let mut out = [0.0; 6];
    for k in 0..6 {
        out[c.slot[k]] = q[k];
    }
    if knee_straight {
        // Report against the commanded pose, not the moved goal.
        let (foot, _, _) = fk(&c, &q);
        pos_err = (target.translation.vector - foot.translation.vector).norm();
    }
    (
        LegIkSolution {
            q: out,
            knee_straight,
            hip_ankle_distance: distance,
        },
        IkResidual {
            position: pos_err,
            orientation: rot_err,
            iterations,
        },
    )
}

/// How far the leg's foot link is from `ankle` with leg joint values `q` (model values
/// in leg order): (position m, orientation rad). One leg FK, no allocation.
pub fn foot_pose_miss(
    model: &Model,
    side: Side,
    waist: &Isometry3<f64>,
    ankle: &Isometry3<f64>,
    q: &[f64; 6],
) -> (f64, f64) {
    let c = chain(model, side);
    let mut qc = [0.0; 6];
    for k in 0..6 {
        qc[k] = q[c.slot[k]];
    }
    let (foot, _, _) = fk(&c, &qc);
    let target = waist.inv_mul(ankle);
    (
        (target.translation.vector - foot.translation.vector).norm(),
        (target.rotation * foot.rotation.inverse()).angle(),
    )
}

/// Why a numeric solution may miss its target: the leg joints that are locked
/// (lower = upper, e.g. NAO's coupled hip yaw-pitch) or sit on a limit at `q`.
pub fn blocking_joints(model: &Model, side: Side, q: &[f64; 6]) -> String {
    let leg = model.leg(side);
    let mut why = Vec::new();
    for (&ji, &qk) in leg.joints.iter().zip(q) {
        let j = &model.joints[ji];
        if j.upper - j.lower <= 1e-12 {
            why.push(format!("'{}' is locked at {} rad", j.name, j.lower));
        } else if (qk - j.lower).abs() < 1e-9 || (qk - j.upper).abs() < 1e-9 {
            why.push(format!("'{}' is at its limit {qk:.4} rad", j.name));
        }
    }
    if why.is_empty() {
        "no joint is locked or at a limit; the pose may be out of the leg's workspace".into()
    } else {
        why.join(", ")
    }
}

#[cfg(test)]
#[path = "numeric_ik_tests.rs"]
mod tests;
