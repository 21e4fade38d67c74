//! Inverse dynamics of the whole multi-body model (DESIGN 1.5): joint torques, the
//! ground wrench and how it is shared between the feet.
//!
//! Method: recursive Newton-Euler on the link tree with a floating base whose motion
//! (pose, twist, twist rate) is given. Everything is expressed in world axes; wrenches
//! are `(force, moment about the world origin)`, so summing the wrenches of a subtree
//! needs no frame changes.
//!
//! 1. Forward pass: from the base twist and q, qd, qdd, every link's angular velocity
//!    and acceleration and the linear acceleration of its COM.
//! 2. Each link's inertial wrench `f = m (a_com - g)`, `n = I w_dot + w x (I w)` (the
//!    force and moment the rest of the world must apply to it, gravity included).
//! 3. The base is not actuated, so the ground must supply the sum of all inertial
//!    wrenches. Its ZMP is the point of the ground plane about which that wrench has no
//!    horizontal moment (the same point as Eqs. 7, 8 of the paper). In single support
//!    the whole wrench acts on the stance foot; in double support it is split by the
//!    load share alpha (DESIGN 1.4) and each foot's part acts at that foot's centre of
//!    pressure ([`load_sharing`]).
//! 4. Backward pass: each joint transmits the sum of inertial minus external wrenches of
//!    its child subtree; the joint torque is that moment about the joint axis.
//!
//! Units: m, kg, s, rad, N, N m. Frames: world x forward, y left, z up.

use super::energy::{
    CycleEnergy, EnergyOptions, energy_over, joint_energies_over, sample_power, walking_cycle,
};
use super::knee_index::{knee_stretch_index, knee_torque_index, weighted_by_share};
use super::wrench::Wrench;
use crate::gait::output::{
    FeetPoses, LimitKind, Metrics, PerLeg, PlanError, Sample, Support, Trajectory,
};
use crate::gait::robot::model::{
    Data, GRAVITY, JointKind, Model, Side, center_of_gravity, forward_kinematics, pose_xyz_rpy,
};
use nalgebra::{Isometry3, Vector2, Vector3};
use std::collections::BTreeMap;

/// Motion of the floating base (link 0), world axes.
#[derive(Clone, Copy, Debug)]
pub struct BaseMotion {
    pub pose: Isometry3<f64>,
    /// Velocity of the base frame origin, m/s.
    pub linear_velocity: Vector3<f64>,
    /// Acceleration of the base frame origin, m/s^2.
    pub linear_acceleration: Vector3<f64>,
    /// rad/s
    pub angular_velocity: Vector3<f64>,
    /// rad/s^2
    pub angular_acceleration: Vector3<f64>,
}

impl BaseMotion {
    /// A base at rest at `pose`.
    pub fn at_rest(pose: Isometry3<f64>) -> Self {
        BaseMotion {
            pose,
            linear_velocity: Vector3::zeros(),
            linear_acceleration: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
        }
    }
}

/// A wrench applied by the environment to one link.
#[derive(Clone, Copy, Debug)]
pub struct ExternalWrench {
    pub link: usize,
    pub wrench: Wrench,
}

/// Scratch space of the inverse dynamics; allocate once per model, reuse per sample.
#[derive(Clone, Debug)]
pub struct DynamicsData {
    /// Link poses and world COMs (forward kinematics).
    pub kinematics: Data,
    /// Angular velocity of every link, rad/s.
    pub angular_velocity: Vec<Vector3<f64>>,
    /// Angular acceleration of every link, rad/s^2.
    pub angular_acceleration: Vec<Vector3<f64>>,
    /// Velocity of every link frame origin, m/s.
    pub origin_velocity: Vec<Vector3<f64>>,
    /// Acceleration of every link frame origin, m/s^2.
    pub origin_acceleration: Vec<Vector3<f64>>,
    /// Velocity of every link COM, m/s.
    pub com_velocity: Vec<Vector3<f64>>,
    /// Acceleration of every link COM, m/s^2.
    pub com_acceleration: Vec<Vector3<f64>>,
    /// Inertial wrench of every link alone (gravity included).
    pub inertial: Vec<Wrench>,
    /// After the backward pass: inertial minus external wrench summed over the subtree
    /// rooted at every link. For a joint's child link this is the wrench the parent
    /// applies to the child through the joint; for the base it is the wrench the base
    /// would need from outside (zero when the ground wrench balances the body).
    pub subtree: Vec<Wrench>,
}

impl DynamicsData {
    pub fn new(model: &Model) -> Self {
        let n = model.links.len();
        let z = vec![Vector3::zeros(); n];
        DynamicsData {
            kinematics: Data::new(model),
            angular_velocity: z.clone(),
            angular_acceleration: z.clone(),
            origin_velocity: z.clone(),
            origin_acceleration: z.clone(),
            com_velocity: z.clone(),
            com_acceleration: z,
            inertial: vec![Wrench::zero(); n],
            subtree: vec![Wrench::zero(); n],
        }
    }
}

/// Gravity vector, world axes.
pub fn gravity_vector() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -GRAVITY)
}

/// Forward pass: kinematics, velocities, accelerations and each link's inertial wrench.
/// Returns the sum of the inertial wrenches: the wrench the environment must apply to
/// the whole robot for this motion (for a robot on the ground, the ground wrench).
pub fn forward_pass(
    model: &Model,
    dd: &mut DynamicsData,
    base: &BaseMotion,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> Wrench {
    forward_kinematics(model, &mut dd.kinematics, &base.pose, q);
    dd.angular_velocity[0] = base.angular_velocity;
    dd.angular_acceleration[0] = base.angular_acceleration;
    dd.origin_velocity[0] = base.linear_velocity;
    dd.origin_acceleration[0] = base.linear_acceleration;
    for j in &model.joints {
        let (p, c) = (j.parent, j.child);
        let w_p = dd.angular_velocity[p];
        let wd_p = dd.angular_acceleration[p];
        // The child origin is fixed in the parent frame (the joint rotates about it).
        let r = dd.kinematics.link_pose[c].translation.vector
            - dd.kinematics.link_pose[p].translation.vector;
        dd.origin_velocity[c] = dd.origin_velocity[p] + w_p.cross(&r);
        dd.origin_acceleration[c] =
            dd.origin_acceleration[p] + wd_p.cross(&r) + w_p.cross(&w_p.cross(&r));
        match (j.kind, j.q_index) {
            (JointKind::Revolute, Some(qi)) => {
                let z = dd.kinematics.link_pose[c].rotation * j.axis.into_inner();
                dd.angular_velocity[c] = w_p + z * qd[qi];
                dd.angular_acceleration[c] = wd_p + z * qdd[qi] + w_p.cross(&(z * qd[qi]));
            }
            _ => {
                dd.angular_velocity[c] = w_p;
                dd.angular_acceleration[c] = wd_p;
            }
        }
    }
    let g = gravity_vector();
    let mut total = Wrench::zero();
    for (i, link) in model.links.iter().enumerate() {
        let pose = &dd.kinematics.link_pose[i];
        let rc = pose.rotation * link.com;
        let w = dd.angular_velocity[i];
        let wd = dd.angular_acceleration[i];
        dd.com_velocity[i] = dd.origin_velocity[i] + w.cross(&rc);
        dd.com_acceleration[i] = dd.origin_acceleration[i] + wd.cross(&rc) + w.cross(&w.cross(&rc));
        let rot = pose.rotation.to_rotation_matrix();
        let inertia_world = rot.matrix() * link.inertia * rot.matrix().transpose();
        let f = link.mass * (dd.com_acceleration[i] - g);
        let n = inertia_world * wd + w.cross(&(inertia_world * w));
        let c = dd.kinematics.com_world[i];
        let wrench = Wrench {
            force: f,
            moment: n + c.cross(&f),
        };
        dd.inertial[i] = wrench;
        total += wrench;
    }
    total
}

/// Backward pass after [`forward_pass`]: subtracts the external wrenches, sums the
/// subtrees and writes the joint torques (q order, model axis convention, N m) into
/// `tau`. Returns the wrench left at the base (zero up to rounding when the external
/// wrenches balance the body; for a free body the wrench that would have to drive the
/// base).
pub fn backward_pass(
    model: &Model,
    dd: &mut DynamicsData,
    external: &[ExternalWrench],
    tau: &mut [f64],
) -> Wrench {
    debug_assert_eq!(tau.len(), model.nq());
    dd.subtree.copy_from_slice(&dd.inertial);
    for e in external {
        dd.subtree[e.link] = dd.subtree[e.link] - e.wrench;
    }
    for j in model.joints.iter().rev() {
        let w = dd.subtree[j.child];
        if let (JointKind::Revolute, Some(qi)) = (j.kind, j.q_index) {
            let pose = &dd.kinematics.link_pose[j.child];
            let z = pose.rotation * j.axis.into_inner();
            tau[qi] = z.dot(&w.moment_about(&pose.translation.vector));
        }
        dd.subtree[j.parent] += w;
    }
    dd.subtree[0]
}

/// How the ground wrench is shared between the feet at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadSharing {
    /// Share of the ground wrench per foot (`[left, right]`), summing to 1; 0 for a
    /// swinging foot. In double support the share of the right foot is alpha measured
    /// from the left sole centre: the ZMP's position along the line from the left to
    /// the right sole centre, clamped to [0, 1] (the same split as DESIGN 1.4's
    /// trailing-to-leading alpha, whichever foot trails).
    pub share: [f64; 2],
    /// Centre of pressure of each foot on the ground plane, m (for a swinging foot, its
    /// sole centre).
    pub cop: [Vector3<f64>; 2],
}

/// Load shares and centres of pressure (DESIGN 1.4).
///
/// In double support each foot's centre of pressure is its sole centre plus the ZMP's
/// offset from the line between the sole centres, as DESIGN 1.4 states; when alpha is
/// clamped (the ZMP lies beyond a sole centre along the line) the loaded foot's centre
/// of pressure is moved along the line by the clamped amount, so that the shares,
/// acting at the centres of pressure, always reproduce the total ground wrench (for
/// alpha in (0, 1) this is exactly DESIGN's point; at alpha = 0 or 1 the loaded foot's
/// point is the ZMP itself, as in single support).
pub fn load_sharing(
    support: Support,
    sole_centre: &[Vector3<f64>; 2],
    zmp: &Vector3<f64>,
) -> LoadSharing {
    match support {
        Support::Left | Support::Right => {
            let stance = if support == Support::Left { 0 } else { 1 };
            let mut share = [0.0; 2];
            share[stance] = 1.0;
            let mut cop = *sole_centre;
            cop[stance] = *zmp;
            LoadSharing { share, cop }
        }
        Support::Double => {
            let (l, r) = (sole_centre[0].xy(), sole_centre[1].xy());
            let delta = r - l;
            let len2 = delta.norm_squared();
            let p: Vector2<f64> = zmp.xy();
            if len2 < 1e-12 {
                return LoadSharing {
                    share: [0.5, 0.5],
                    cop: [*zmp, *zmp],
                };
            }
            let s = (p - l).dot(&delta) / len2;
            let alpha = s.clamp(0.0, 1.0);
            let offset = p - (l + s * delta);
            let shift = (s - alpha) * delta;
            let at = |c: Vector2<f64>| {
                let v = c + offset + shift;
                Vector3::new(v.x, v.y, zmp.z)
            };
            LoadSharing {
                share: [1.0 - alpha, alpha],
                cop: [at(l), at(r)],
            }
        }
    }
}

/// The ground wrench on each foot: its share of the total, acting at its centre of
/// pressure, plus its share of the moment about the vertical through the ZMP (the only
/// moment component the total has there).
pub fn foot_wrenches(total: &Wrench, zmp: &Vector3<f64>, sharing: &LoadSharing) -> [Wrench; 2] {
    let free_moment = total.moment_about(zmp);
    let yaw = Vector3::new(0.0, 0.0, free_moment.z);
    let mut out = [Wrench::zero(); 2];
    for (k, w) in out.iter_mut().enumerate() {
        let s = sharing.share[k];
        if s == 0.0 {
            continue;
        }
        let f = total.force * s;
        *w = Wrench {
            force: f,
            moment: sharing.cop[k].cross(&f) + yaw * s,
        };
    }
    out
}

/// Rigid-body joint torques of a robot on flat ground at one sample.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundedDynamics {
    /// The ground wrench (sum of both feet).
    pub ground: Wrench,
    /// ZMP of the ground wrench on the ground plane, m.
    pub zmp: Vector3<f64>,
    pub sharing: LoadSharing,
    /// Ground wrench on each foot, `[left, right]`.
    pub foot: [Wrench; 2],
    /// Residual wrench at the base (rounding only), for checks.
    pub base_residual: Wrench,
}

/// Whole-body inverse dynamics of a robot standing or walking on flat ground at height
/// `ground_z`: fills `tau` (q order, N m) and returns the ground wrench and its split.
/// `sole_centre` are the world sole centres `[left, right]`. `None` when the ground
/// would have to pull the whole robot down (vertical ground force <= 0), where no ZMP
/// exists.
#[allow(clippy::too_many_arguments)]
pub fn grounded_inverse_dynamics(
    model: &Model,
    dd: &mut DynamicsData,
    base: &BaseMotion,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    support: Support,
    sole_centre: &[Vector3<f64>; 2],
    ground_z: f64,
    tau: &mut [f64],
) -> Option<GroundedDynamics> {
    let ground = forward_pass(model, dd, base, q, qd, qdd);
    // A ZMP needs the ground to push up; 1e-9 of the weight guards the division.
    let zmp = ground.zero_moment_point(ground_z, 1e-9 * model.total_mass * GRAVITY)?;
    if ground.force.z <= 0.0 {
        return None;
    }
    let sharing = load_sharing(support, sole_centre, &zmp);
    let foot = foot_wrenches(&ground, &zmp, &sharing);
    let external = [
        ExternalWrench {
            link: model.leg(Side::Left).foot_link,
            wrench: foot[0],
        },
        ExternalWrench {
            link: model.leg(Side::Right).foot_link,
            wrench: foot[1],
        },
    ];
    let base_residual = backward_pass(model, dd, &external, tau);
    Some(GroundedDynamics {
        ground,
        zmp,
        sharing,
        foot,
        base_residual,
    })
}

/// What [`evaluate`] measures over a whole trajectory (DESIGN section 2 metrics that
/// come from the dynamics, plus the figures behind them).
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicsReport {
    /// Mean over samples of the per-sample KSI (legs weighted by load share).
    pub ksi_mean: Option<f64>,
    /// Mean over samples of the per-sample KTI (from the inverse dynamics).
    pub kti_mean: Option<f64>,
    /// Peak |knee torque| over both knees and all samples, N m (rigid body).
    pub knee_torque_peak_nm: f64,
    /// RMS knee torque over both knees and all samples, N m (rigid body).
    pub knee_torque_rms_nm: f64,
    /// Electrical energy of all actuators over the walking cycle, J (`None` when the
    /// walk has no full cycle: fewer than two right touch-downs).
    pub energy_per_cycle_j: Option<f64>,
    pub joule_energy_per_cycle_j: Option<f64>,
    pub mechanical_energy_per_cycle_j: Option<f64>,
    /// The same at c / 2 and 2 c, c = R / (K_t G)^2.
    pub energy_per_cycle_half_c_j: Option<f64>,
    pub energy_per_cycle_double_c_j: Option<f64>,
    /// The same with the reflected rotor inertia left out, for comparison.
    pub energy_per_cycle_rigid_j: Option<f64>,
    /// `energy_per_cycle_j` joint by joint: joint name -> J.
    pub joint_energy_per_cycle_j: Option<BTreeMap<String, f64>>,
    /// The walking cycle, s.
    pub cycle_s: Option<(f64, f64)>,
    /// max over joints with an effort limit and samples of |tau| / limit.
    pub torque_limit_ratio_max: f64,
    /// The joint and time of that maximum.
    pub torque_limit_joint: String,
    pub torque_limit_time_s: f64,
    /// Smallest friction coefficient the plan needs: max |F_horizontal| / F_normal.
    pub friction_required: f64,
    /// Smallest normal force of a loaded foot, N.
    pub normal_force_min_n: f64,
    /// Largest distance between the ZMP of the inverse dynamics and the sample's
    /// multi-body ZMP, m (a consistency check of the two computations).
    pub zmp_deviation_max_m: f64,
    /// Whether the energy includes the reflected rotor inertia (it does).
    pub rotor_inertia_included: bool,
}

impl DynamicsReport {
    /// Writes the figures that come from the dynamics into `metrics` (the fields
    /// `ksi_mean` .. `friction_required` of DESIGN section 2).
    pub fn fill_metrics(&self, metrics: &mut Metrics) {
        metrics.ksi_mean = self.ksi_mean;
        metrics.kti_mean = self.kti_mean;
        metrics.knee_torque_peak_nm = Some(self.knee_torque_peak_nm);
        metrics.knee_torque_rms_nm = Some(self.knee_torque_rms_nm);
        metrics.energy_per_cycle_j = self.energy_per_cycle_j;
        metrics.joule_energy_per_cycle_j = self.joule_energy_per_cycle_j;
        metrics.mechanical_energy_per_cycle_j = self.mechanical_energy_per_cycle_j;
        metrics.energy_per_cycle_half_c_j = self.energy_per_cycle_half_c_j;
        metrics.energy_per_cycle_double_c_j = self.energy_per_cycle_double_c_j;
        metrics.joint_energy_per_cycle_j = self.joint_energy_per_cycle_j.clone();
        metrics.torque_limit_ratio_max = Some(self.torque_limit_ratio_max);
        metrics.friction_required = Some(self.friction_required);
    }
}

/// Motion of the base at sample `i` by finite differences of the waist poses: central
/// differences inside, one-sided at the ends (where a plan is at rest).
pub fn base_motion(traj: &Trajectory, i: usize) -> BaseMotion {
    let s = &traj.samples;
    let n = s.len();
    let dt = traj.dt;
    let pose = |k: usize| pose_xyz_rpy(&s[k].waist);
    let p = |k: usize| pose(k).translation.vector;
    // world-frame rotation vector from k to k + 1, rad
    let turn = |k: usize| (pose(k + 1).rotation * pose(k).rotation.inverse()).scaled_axis();
    if n < 3 {
        return BaseMotion::at_rest(pose(i));
    }
    let c = i.clamp(1, n - 2); // centre of the acceleration stencil
    let (lo, hi) = if i == 0 {
        (0, 1)
    } else if i == n - 1 {
        (n - 2, n - 1)
    } else {
        (i - 1, i + 1)
    };
    let span = (hi - lo) as f64 * dt;
    let linear_velocity = (p(hi) - p(lo)) / span;
    let linear_acceleration = (p(c + 1) - 2.0 * p(c) + p(c - 1)) / (dt * dt);
    let angular_velocity = if hi - lo == 2 {
        (turn(lo) + turn(lo + 1)) / span
    } else {
        turn(lo) / span
    };
    let angular_acceleration = (turn(c) - turn(c - 1)) / (dt * dt);
    BaseMotion {
        pose: pose(i),
        linear_velocity,
        linear_acceleration,
        angular_velocity,
        angular_acceleration,
    }
}

/// World sole centres `[left, right]` from a sample's ankle poses.
pub fn sole_centres(model: &Model, feet: &FeetPoses) -> [Vector3<f64>; 2] {
    [feet.left, feet.right].map(|f| sole_centre(model, &pose_xyz_rpy(&f)))
}

/// World sole centre of a foot whose ankle (foot link) frame is at `ankle`.
pub fn sole_centre(model: &Model, ankle: &Isometry3<f64>) -> Vector3<f64> {
    ankle
        .transform_point(
            &Vector3::new(model.foot.center_offset_x, 0.0, -model.foot.sole_depth).into(),
        )
        .coords
}

/// The height of the ground the ZMP lies on under `support`, m: the stance sole
/// centre's, in double support the mean of both (`soles` as [`sole_centres`]).
pub fn support_ground_z(support: Support, soles: &[Vector3<f64>; 2]) -> f64 {
    match support {
        Support::Left => soles[0].z,
        Support::Right => soles[1].z,
        Support::Double => 0.5 * (soles[0].z + soles[1].z),
    }
}

/// The dynamics pass the planner runs after convergence: fills `tau`, `power`, `ksi`
/// and `kti` of every sample of `traj` (whose q, qd, qdd, waist, feet and support are
/// final) and measures the figures of [`DynamicsReport`].
///
/// Errors: [`PlanError::PullingFoot`] where the ground would have to pull the robot
/// down; [`PlanError::JointLimit`] of kind `Effort` for the worst joint torque above
/// its effort limit (joints whose limit is 0 or not finite have none).
pub fn evaluate(model: &Model, traj: &mut Trajectory) -> Result<DynamicsReport, PlanError> {
    let energy_options = EnergyOptions::nominal();
    let tally = sample_pass(model, traj, &energy_options)?;
    tally.check_effort(model)?;
    let energies = cycle_energies(model, traj, energy_options);
    Ok(tally.report(energies, energy_options))
}

/// The running figures of [`evaluate`] over the samples.
struct Tally {
    ksi_sum: f64,
    ksi_count: usize,
    kti_sum: f64,
    kti_count: usize,
    knee_peak: f64,
    knee_sq: f64,
    knee_count: usize,
    /// (|tau| / effort limit, joint, time s) of the worst joint so far
    ratio_max: (f64, String, f64),
    friction: f64,
    normal_min: f64,
    zmp_deviation: f64,
}

/// One sample's ground reaction from [`sample_rnea`].
struct GroundReaction {
    /// ZMP of the inverse dynamics on the support's ground plane, world, m.
    zmp: Vector3<f64>,
    sharing: LoadSharing,
    /// The wrench on each foot `[left, right]`.
    foot: [Wrench; 2],
}

/// Per sample: the RNEA, the knee indexes and the power, written into the sample, and
/// the running figures.
fn sample_pass(
    model: &Model,
    traj: &mut Trajectory,
    energy_options: &EnergyOptions,
) -> Result<Tally, PlanError> {
    let n = traj.samples.len();
    let nq = model.nq();
    let mut dd = DynamicsData::new(model);
    let knees = [Side::Left, Side::Right].map(|s| model.leg(s).q_indices[3]);
    let knee_child = [Side::Left, Side::Right].map(|s| model.joints[model.leg(s).joints[3]].child);
    let mut tau = vec![0.0; nq];
    let mut tally = Tally {
        ksi_sum: 0.0,
        ksi_count: 0,
        kti_sum: 0.0,
        kti_count: 0,
        knee_peak: 0.0,
        knee_sq: 0.0,
        knee_count: 0,
        ratio_max: (0.0, String::new(), 0.0),
        friction: 0.0,
        normal_min: f64::INFINITY,
        zmp_deviation: 0.0,
    };

    for i in 0..n {
        let base = base_motion(traj, i);
        let sample = &traj.samples[i];
        let ground = sample_rnea(model, &mut dd, &base, sample, &mut tau)?;
        tally.zmp_deviation = tally
            .zmp_deviation
            .max((ground.zmp.xy() - Vector2::new(sample.zmp[0], sample.zmp[1])).norm());
        tally.add_ground(&ground);
        tally.add_torques(model, &tau, &knees, sample.t);
        let (ksi, kti) = knee_indexes(model, &dd, sample.support, &ground, &knee_child);
        tally.add_indexes(&ksi, &kti, &ground.sharing);
        let power = sample_power(model, energy_options, &tau, &sample.qd, &sample.qdd);
        let sample = &mut traj.samples[i];
        sample.tau.clear();
        sample.tau.extend_from_slice(&tau);
        sample.ksi = ksi;
        sample.kti = kti;
        sample.power = power.electrical;
    }
    Ok(tally)
}

/// Steps 1 to 4 of the module doc for one sample: leaves the link motion in `dd` and
/// the joint torques in `tau`, and returns the ground reaction.
fn sample_rnea(
    model: &Model,
    dd: &mut DynamicsData,
    base: &BaseMotion,
    sample: &Sample,
    tau: &mut [f64],
) -> Result<GroundReaction, PlanError> {
    let soles = sole_centres(model, &sample.feet);
    let support = sample.support;
    let ground_z = support_ground_z(support, &soles);
    let ground = forward_pass(model, dd, base, &sample.q, &sample.qd, &sample.qdd);
    let min_force = 1e-6 * model.total_mass * GRAVITY;
    if ground.force.z <= min_force {
        return Err(PlanError::PullingFoot {
            side: match support {
                Support::Left => "left",
                Support::Right => "right",
                Support::Double => "left and right",
            },
            time_s: sample.t,
            force_n: ground.force.z,
        });
    }
    let zmp = ground
        .zero_moment_point(ground_z, min_force)
        .expect("vertical force checked above");
    let sharing = load_sharing(support, &soles, &zmp);
    let foot = foot_wrenches(&ground, &zmp, &sharing);
    let external = [Side::Left, Side::Right].map(|s| ExternalWrench {
        link: model.leg(s).foot_link,
        wrench: foot[s.index()],
    });
    backward_pass(model, dd, &external, tau);
    Ok(GroundReaction { zmp, sharing, foot })
}

/// KSI and KTI of each stance leg at one sample, from the RNEA's link motion and subtree
/// wrenches in `dd`.
fn knee_indexes(
    model: &Model,
    dd: &DynamicsData,
    support: Support,
    ground: &GroundReaction,
    knee_child: &[usize; 2],
) -> (PerLeg, PerLeg) {
    let data = &dd.kinematics;
    let cog = center_of_gravity(model, data);
    let mut ksi = PerLeg::default();
    let mut kti = PerLeg::default();
    for side in Side::BOTH {
        if !support.is_stance(side) {
            continue;
        }
        let k = side.index();
        ksi.set(
            side,
            Some(knee_stretch_index(
                model,
                data,
                &cog,
                &ground.zmp,
                &ground.sharing.cop[k],
                side,
            )),
        );
        kti.set(
            side,
            knee_torque_index(model, data, side, &dd.subtree[knee_child[k]]),
        );
    }
    (ksi, kti)
}

impl Tally {
    /// The friction and normal force of the loaded feet.
    fn add_ground(&mut self, ground: &GroundReaction) {
        for (k, f) in ground.foot.iter().enumerate() {
            if ground.sharing.share[k] > 0.0 {
                self.normal_min = self.normal_min.min(f.force.z);
                self.friction = self.friction.max(f.force.xy().norm() / f.force.z);
            }
        }
    }

    /// The effort ratios of the joints and the knee torques.
    fn add_torques(&mut self, model: &Model, tau: &[f64], knees: &[usize; 2], t: f64) {
        for (qi, &t_qi) in tau.iter().enumerate() {
            let limit = model.q_joint(qi).effort_limit;
            if limit > 0.0 && limit.is_finite() {
                let r = t_qi.abs() / limit;
                if r > self.ratio_max.0 {
                    self.ratio_max = (r, model.q_joint(qi).name.clone(), t);
                }
            }
        }
        for &k in knees {
            self.knee_peak = self.knee_peak.max(tau[k].abs());
            self.knee_sq += tau[k] * tau[k];
            self.knee_count += 1;
        }
    }

    /// The sample's indexes, legs weighted by load share.
    fn add_indexes(&mut self, ksi: &PerLeg, kti: &PerLeg, sharing: &LoadSharing) {
        let per_leg = |v: &PerLeg| [v.left, v.right];
        if let Some(v) = weighted_by_share(per_leg(ksi), sharing.share) {
            self.ksi_sum += v;
            self.ksi_count += 1;
        }
        if let Some(v) = weighted_by_share(per_leg(kti), sharing.share) {
            self.kti_sum += v;
            self.kti_count += 1;
        }
    }

    /// The worst joint torque above its effort limit, as an error.
    fn check_effort(&self, model: &Model) -> Result<(), PlanError> {
        let ratio_max = &self.ratio_max;
        if ratio_max.0 > 1.0 + 1e-9 {
            let joint = model
                .joints
                .iter()
                .find(|j| j.name == ratio_max.1)
                .expect("named above");
            return Err(PlanError::JointLimit {
                joint: ratio_max.1.clone(),
                kind: LimitKind::Effort,
                time_s: ratio_max.2,
                value: ratio_max.0 * joint.effort_limit,
                limit: joint.effort_limit,
            });
        }
        Ok(())
    }

    /// The report: these figures and the cycle's energies.
    fn report(self, energies: CycleEnergies, energy_options: EnergyOptions) -> DynamicsReport {
        let CycleEnergies {
            nominal,
            half,
            double,
            rigid,
            per_joint,
        } = energies;
        let mean = |sum: f64, count: usize| (count > 0).then(|| sum / count as f64);
        DynamicsReport {
            ksi_mean: mean(self.ksi_sum, self.ksi_count),
            kti_mean: mean(self.kti_sum, self.kti_count),
            knee_torque_peak_nm: self.knee_peak,
            knee_torque_rms_nm: if self.knee_count > 0 {
                (self.knee_sq / self.knee_count as f64).sqrt()
            } else {
                0.0
            },
            energy_per_cycle_j: nominal.map(|e| e.electrical_j),
            joule_energy_per_cycle_j: nominal.map(|e| e.joule_j),
            mechanical_energy_per_cycle_j: nominal.map(|e| e.mechanical_j),
            energy_per_cycle_half_c_j: half.map(|e| e.electrical_j),
            energy_per_cycle_double_c_j: double.map(|e| e.electrical_j),
            energy_per_cycle_rigid_j: rigid.map(|e| e.electrical_j),
            joint_energy_per_cycle_j: per_joint,
            cycle_s: nominal.map(|e| (e.start_s, e.end_s)),
            torque_limit_ratio_max: self.ratio_max.0,
            torque_limit_joint: self.ratio_max.1,
            torque_limit_time_s: self.ratio_max.2,
            friction_required: self.friction,
            normal_force_min_n: self.normal_min,
            zmp_deviation_max_m: self.zmp_deviation,
            rotor_inertia_included: energy_options.rotor_inertia,
        }
    }
}

/// The energies of the walking cycle (`None` without a full cycle).
struct CycleEnergies {
    nominal: Option<CycleEnergy>,
    /// at c / 2 and 2 c
    half: Option<CycleEnergy>,
    double: Option<CycleEnergy>,
    /// without the reflected rotor inertia
    rigid: Option<CycleEnergy>,
    /// joint name -> electrical J
    per_joint: Option<BTreeMap<String, f64>>,
}

/// The energies over the walking cycle of `traj`, whose torques and power are filled.
fn cycle_energies(
    model: &Model,
    traj: &Trajectory,
    energy_options: EnergyOptions,
) -> CycleEnergies {
    let supports: Vec<Support> = traj.samples.iter().map(|s| s.support).collect();
    let cycle = walking_cycle(&supports);
    let at = |opts: EnergyOptions| cycle.map(|w| energy_over(model, traj, &opts, w));
    let nominal = at(energy_options);
    let half = at(energy_options.with_resistance_scale(0.5));
    let double = at(energy_options.with_resistance_scale(2.0));
    let rigid = at(EnergyOptions {
        rotor_inertia: false,
        ..energy_options
    });
    let per_joint = cycle.map(|w| {
        let energies = joint_energies_over(model, traj, &energy_options, w);
        traj.joints
            .iter()
            .zip(energies)
            .map(|(name, e)| (name.clone(), e.electrical_j))
            .collect()
    });
    CycleEnergies {
        nominal,
        half,
        double,
        rigid,
        per_joint,
    }
}

/// Runs the dynamics pass on a finished trajectory and writes its figures into the
/// metrics (for both constant-height and straight-leg plans).
pub fn add_dynamics(
    model: &Model,
    traj: &mut Trajectory,
    metrics: &mut Metrics,
) -> Result<DynamicsReport, PlanError> {
    let report = evaluate(model, traj)?;
    report.fill_metrics(metrics);
    // DESIGN 1.5: a plan beyond its drives fails, like an effort-limit breach
    let drive = super::drive::drive_report(model, traj);
    drive.fill_metrics(metrics);
    drive.check()?;
    Ok(report)
}

#[cfg(test)]
pub(crate) mod test_robot {
    //! A small hand-built biped for the physics tests of this module, `energy` and
    //! `knee_index`: canonical leg axes (hip yaw z, hip roll x, hip pitch y, knee y,
    //! ankle pitch y, ankle roll x), thigh and shank 0.1 m, hips 0.08 m apart.
    use crate::gait::robot::model::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    pub const THIGH: f64 = 0.1;
    pub const SHANK: f64 = 0.1;
    pub const HIP_Y: f64 = 0.04;
    pub const SOLE_DEPTH: f64 = 0.03;

    /// Masses of the hand-built robot, kg.
    #[derive(Clone, Copy)]
    pub struct Masses {
        pub base: f64,
        pub thigh: f64,
        pub shank: f64,
        pub foot: f64,
        /// Scale of every link's rotational inertia (0 = point masses).
        pub inertia_scale: f64,
    }

    /// The test biped's drive: an ideal gear (eta = 1) so that c = R / (K_t G)^2, and
    /// ratings high enough for any test motion.
    pub fn test_motor() -> MotorParams {
        MotorParams {
            torque_constant: 0.0115,
            resistance: 19.8,
            gear_ratio: 246.0,
            rotor_inertia: 0.56e-7,
            supply_voltage: 1000.0,
            rated_torque: 1.0,
            efficiency: 1.0,
            gear_continuous_torque: None,
            gear_intermittent_torque: None,
            source: "test".into(),
        }
    }

    pub fn biped(m: Masses) -> Model {
        let mut links = vec![Link {
            name: "pelvis".into(),
            mass: m.base,
            com: Vector3::new(0.0, 0.0, 0.05),
            inertia: box_inertia(m.base, 0.08, 0.12, 0.1) * m.inertia_scale,
            parent_joint: None,
        }];
        let mut joints = Vec::new();
        let mut q_joints = Vec::new();
        let mut legs = Vec::new();
        for side in Side::BOTH {
            let s = side.sign();
            // (name, origin offset in parent, axis, link mass, link com)
            type LinkSpec<'a> = (&'a str, Vector3<f64>, Vector3<f64>, f64, Vector3<f64>);
            let spec: [LinkSpec; 6] = [
                (
                    "hip_yaw",
                    Vector3::new(0.0, s * HIP_Y, 0.0),
                    Vector3::z(),
                    0.0,
                    Vector3::zeros(),
                ),
                (
                    "hip_roll",
                    Vector3::zeros(),
                    Vector3::x(),
                    0.0,
                    Vector3::zeros(),
                ),
                (
                    "hip_pitch",
                    Vector3::zeros(),
                    Vector3::y(),
                    m.thigh,
                    Vector3::new(0.0, 0.0, -THIGH / 2.0),
                ),
                (
                    "knee",
                    Vector3::new(0.0, 0.0, -THIGH),
                    Vector3::y(),
                    m.shank,
                    Vector3::new(0.0, 0.0, -SHANK / 2.0),
                ),
                (
                    "ankle_pitch",
                    Vector3::new(0.0, 0.0, -SHANK),
                    Vector3::y(),
                    0.0,
                    Vector3::zeros(),
                ),
                (
                    "ankle_roll",
                    Vector3::zeros(),
                    Vector3::x(),
                    m.foot,
                    Vector3::new(0.0, 0.0, -SOLE_DEPTH / 2.0),
                ),
            ];
            let mut parent = 0;
            let mut jidx = [0; 6];
            let mut qidx = [0; 6];
            for (k, (name, off, axis, mass, com)) in spec.into_iter().enumerate() {
                let child = links.len();
                let ji = joints.len();
                let qi = q_joints.len();
                joints.push(Joint {
                    name: format!("{}_{name}", side.name()),
                    kind: JointKind::Revolute,
                    parent,
                    child,
                    origin: Isometry3::from_parts(
                        Translation3::from(off),
                        UnitQuaternion::identity(),
                    ),
                    axis: nalgebra::Unit::new_normalize(axis),
                    lower: -2.5,
                    upper: 2.5,
                    velocity_limit: 10.0,
                    effort_limit: 5.0,
                    q_index: Some(qi),
                });
                links.push(Link {
                    name: format!("{}_{name}_link", side.name()),
                    mass,
                    com,
                    inertia: if k == 2 || k == 3 {
                        box_inertia(mass, 0.02, 0.02, 0.1) * m.inertia_scale
                    } else {
                        box_inertia(mass, 0.09, 0.06, 0.03) * m.inertia_scale
                    },
                    parent_joint: Some(ji),
                });
                q_joints.push(ji);
                jidx[k] = ji;
                qidx[k] = qi;
                parent = child;
            }
            legs.push(LegChain {
                side,
                joints: jidx,
                q_indices: qidx,
                axis_sign: [1.0; 6],
                foot_link: parent,
                hip_in_base: Vector3::new(0.0, s * HIP_Y, 0.0),
                hip_yaw_offset: Vector3::zeros(),
                thigh: THIGH,
                shank: SHANK,
                analytic_ik: true,
            });
        }
        let total_mass = links.iter().map(|l| l.mass).sum();
        let nq = q_joints.len();
        let model = Model {
            name: "test_biped".into(),
            links,
            joints,
            q_joints,
            legs: [legs[0].clone(), legs[1].clone()],
            foot: FootGeometry {
                sole_depth: SOLE_DEPTH,
                length: 0.09,
                width: 0.06,
                center_offset_x: 0.0,
            },
            motor: test_motor(),
            drives: vec![test_motor(); nq],
            effort_clamps: Vec::new(),
            home: vec![0.0; nq],
            total_mass,
        };
        model.check().unwrap();
        model
    }

    /// A trajectory of the test biped: `motion(t)` gives (waist pose [x, y, z, roll,
    /// pitch, yaw], q) and `support(i)` the support label; qd, qdd by central
    /// differences of q, feet from forward kinematics, the sample ZMP from the COG
    /// (static approximation; only the dynamics' own ZMP is used for the split).
    pub fn trajectory(
        model: &Model,
        n: usize,
        dt: f64,
        motion: impl Fn(f64) -> ([f64; 6], Vec<f64>),
        support: impl Fn(usize) -> crate::gait::output::Support,
    ) -> crate::gait::output::Trajectory {
        use crate::gait::output::*;
        let nq = model.nq();
        let q_at = |t: f64| motion(t).1;
        let mut samples = Vec::with_capacity(n);
        for i in 0..n {
            let t = i as f64 * dt;
            let (waist, q) = motion(t);
            let (qm, qp) = (q_at(t - dt), q_at(t + dt));
            let qd: Vec<f64> = (0..nq).map(|k| (qp[k] - qm[k]) / (2.0 * dt)).collect();
            let qdd: Vec<f64> = (0..nq)
                .map(|k| (qp[k] - 2.0 * q[k] + qm[k]) / (dt * dt))
                .collect();
            let base = pose_xyz_rpy(&waist);
            let mut d = Data::new(model);
            forward_kinematics(model, &mut d, &base, &q);
            let cog = center_of_gravity(model, &d);
            let foot = |s: Side| {
                let p = d.link_pose[model.leg(s).foot_link];
                let (r, pi, y) = p.rotation.euler_angles();
                let v = p.translation.vector;
                [v.x, v.y, v.z, r, pi, y]
            };
            samples.push(Sample {
                i,
                t,
                q,
                qd,
                qdd,
                waist,
                cog: [cog.x, cog.y, cog.z],
                zmp: [cog.x, cog.y],
                zmp_ref: [cog.x, cog.y],
                support: support(i),
                feet: FeetPoses {
                    left: foot(Side::Left),
                    right: foot(Side::Right),
                },
                ksi: PerLeg::default(),
                kti: PerLeg::default(),
                tau: vec![],
                power: 0.0,
            });
        }
        Trajectory {
            robot: model.name.clone(),
            joints: model.joint_names(),
            dt,
            samples,
        }
    }

    /// Point-like masses on a light leg: 3 kg pelvis, 1 g leg links.
    pub fn light_legs() -> Masses {
        Masses {
            base: 3.0,
            thigh: 1e-3,
            shank: 1e-3,
            foot: 1e-3,
            inertia_scale: 1.0,
        }
    }

    pub fn heavy_legs() -> Masses {
        Masses {
            base: 3.0,
            thigh: 0.4,
            shank: 0.3,
            foot: 0.2,
            inertia_scale: 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::test_robot::*;
    use super::*;
    use crate::gait::robot::model::center_of_gravity;
    use crate::gait::robot::posture::standing_posture;
    use approx::assert_relative_eq;
    use nalgebra::{Translation3, UnitQuaternion};

    fn sole_centres(model: &Model, d: &Data) -> [Vector3<f64>; 2] {
        Side::BOTH.map(|s| {
            let p = d.link_pose[model.leg(s).foot_link];
            p.transform_point(&Vector3::new(0.0, 0.0, -model.foot.sole_depth).into())
                .coords
        })
    }

    /// Standing still with both knees bent, feet at hip width: each foot carries half
    /// the weight under its ankle, so the knee must hold W/2 times the horizontal
    /// knee-ankle distance L1 sin(alpha) (less the lower leg's own weight), the ankle
    /// carries only the foot, and the hip nothing (the ankle is below the hip).
    #[test]
    fn standing_still_matches_hand_computed_gravity_torques() {
        for masses in [light_legs(), heavy_legs()] {
            let model = biped(masses);
            let bend: f64 = 40f64.to_radians();
            let q = standing_posture(&model, 2.0 * HIP_Y, bend);
            let mut dd = DynamicsData::new(&model);
            let zeros = vec![0.0; model.nq()];
            forward_kinematics(&model, &mut dd.kinematics, &Isometry3::identity(), &q);
            let soles = sole_centres(&model, &dd.kinematics);
            let ground_z = soles[0].z;
            let base = BaseMotion::at_rest(Isometry3::identity());
            let mut tau = vec![0.0; model.nq()];
            let out = grounded_inverse_dynamics(
                &model,
                &mut dd,
                &base,
                &q,
                &zeros,
                &zeros,
                Support::Double,
                &soles,
                ground_z,
                &mut tau,
            )
            .unwrap();
            let weight = model.total_mass * GRAVITY;
            assert_relative_eq!(out.ground.force.z, weight, epsilon = 1e-9);
            assert_relative_eq!(out.sharing.share[0], 0.5, epsilon = 1e-9);

            // Hand computation in the sagittal plane.
            let alpha = (SHANK * bend.sin()).atan2(THIGH + SHANK * bend.cos());
            let d = THIGH * alpha.sin(); // knee ahead of the ankle (and hip)
            let g = GRAVITY;
            // Torques about +y (the bend direction) that each joint applies to its
            // child subtree: for a vertical force F at horizontal offset r_x from the
            // joint the moment about +y is -r_x F. Knee: the ground pushes up at the
            // centre of pressure, the shank's weight acts d/2 behind the knee, the
            // foot's d behind (its COM is below the ankle).
            // The leg links' COMs lie ahead of the hips, so the COG, and with it the
            // ZMP and each foot's centre of pressure, lies x_cog ahead of the ankles.
            let x_cog = 2.0 * (masses.thigh + masses.shank) * (d / 2.0) / model.total_mass;
            assert_relative_eq!(out.zmp.x, x_cog, epsilon = 1e-12);
            let knee_hand =
                masses.shank * g * d / 2.0 + masses.foot * g * d - (d - x_cog) * weight / 2.0;
            let ankle_hand = x_cog * weight / 2.0;
            for side in Side::BOTH {
                let leg = model.leg(side);
                assert_relative_eq!(tau[leg.q_indices[3]], knee_hand, epsilon = 1e-9);
                assert_relative_eq!(tau[leg.q_indices[4]], ankle_hand, epsilon = 1e-9);
                // The hip holds the leg's own weight (thigh and shank COMs d/2 ahead of
                // it; the shank's midpoint lies between the knee at d and the ankle at
                // 0) against the ground force x_cog ahead of it.
                let hip_hand = -(masses.thigh + masses.shank) * g * d / 2.0 + x_cog * weight / 2.0;
                assert_relative_eq!(tau[leg.q_indices[2]], hip_hand, epsilon = 1e-9);
                // pure sagittal posture: no roll or yaw torques
                assert_relative_eq!(tau[leg.q_indices[1]], 0.0, epsilon = 1e-9);
                assert_relative_eq!(tau[leg.q_indices[0]], 0.0, epsilon = 1e-9);
            }
            assert!(out.base_residual.force.norm() < 1e-9);
            assert!(out.base_residual.moment.norm() < 1e-9);
            // The knee holds roughly W/2 times L1 sin(alpha): about 0.47 N m here.
            assert!(knee_hand.abs() > 0.3);
        }
    }

    /// A smooth motion of the free (ungrounded) robot: the power delivered by the
    /// joints and by the wrench on the base equals the rate of change of kinetic plus
    /// potential energy, the latter computed independently by finite differences of
    /// forward kinematics.
    #[test]
    fn free_motion_power_equals_energy_rate() {
        let model = biped(heavy_legs());
        let n = model.nq();
        let qf = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|i| 0.3 * (1.1 * t + i as f64).sin() + 0.1 * (0.7 * i as f64))
                .collect()
        };
        let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.2, 1.0));
        let base_pos =
            |t: f64| Vector3::new(0.1 * t.sin(), 0.05 * (2.0 * t).cos(), 0.3 + 0.02 * t * t);
        let base_angle = |t: f64| 0.4 * (0.9 * t).sin();
        let pose = |t: f64| {
            Isometry3::from_parts(
                Translation3::from(base_pos(t)),
                UnitQuaternion::from_axis_angle(&axis, base_angle(t)),
            )
        };
        let energy = |t: f64| -> f64 {
            let h = 1e-5;
            let mut d0 = Data::new(&model);
            let mut d1 = Data::new(&model);
            let mut dm = Data::new(&model);
            forward_kinematics(&model, &mut d0, &pose(t - h), &qf(t - h));
            forward_kinematics(&model, &mut d1, &pose(t + h), &qf(t + h));
            forward_kinematics(&model, &mut dm, &pose(t), &qf(t));
            let mut e = 0.0;
            for (i, l) in model.links.iter().enumerate() {
                let v = (d1.com_world[i] - d0.com_world[i]) / (2.0 * h);
                let dr = d1.link_pose[i].rotation * d0.link_pose[i].rotation.inverse();
                let w = dr.scaled_axis() / (2.0 * h);
                let r = dm.link_pose[i].rotation.to_rotation_matrix();
                let iw = r.matrix() * l.inertia * r.matrix().transpose();
                e += 0.5 * l.mass * v.norm_squared()
                    + 0.5 * w.dot(&(iw * w))
                    + l.mass * GRAVITY * dm.com_world[i].z;
            }
            e
        };
        for &t in &[0.3, 1.2, 2.0] {
            let h = 1e-5;
            let q = qf(t);
            let qd: Vec<f64> = qf(t + h)
                .iter()
                .zip(qf(t - h))
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect();
            let qdd: Vec<f64> = (0..n)
                .map(|i| (qf(t + 1e-4)[i] - 2.0 * q[i] + qf(t - 1e-4)[i]) / 1e-8)
                .collect();
            let hd = 1e-4;
            let v = (base_pos(t + h) - base_pos(t - h)) / (2.0 * h);
            let a = (base_pos(t + hd) - 2.0 * base_pos(t) + base_pos(t - hd)) / (hd * hd);
            let wd_s = (base_angle(t + h) - base_angle(t - h)) / (2.0 * h);
            let wdd_s = (base_angle(t + hd) - 2.0 * base_angle(t) + base_angle(t - hd)) / (hd * hd);
            let base = BaseMotion {
                pose: pose(t),
                linear_velocity: v,
                linear_acceleration: a,
                angular_velocity: axis.into_inner() * wd_s,
                angular_acceleration: axis.into_inner() * wdd_s,
            };
            let mut dd = DynamicsData::new(&model);
            let mut tau = vec![0.0; n];
            let total = forward_pass(&model, &mut dd, &base, &q, &qd, &qdd);
            let base_wrench = backward_pass(&model, &mut dd, &[], &mut tau);
            // The whole inertial wrench must come from the base when nothing else
            // touches the robot.
            assert_relative_eq!(base_wrench.force, total.force, epsilon = 1e-9);
            // Base wrench = m (a_cog - g), with a_cog from finite differences of the COG.
            let cog_at = |t: f64| {
                let mut d = Data::new(&model);
                forward_kinematics(&model, &mut d, &pose(t), &qf(t));
                center_of_gravity(&model, &d)
            };
            let a_cog = (cog_at(t + hd) - 2.0 * cog_at(t) + cog_at(t - hd)) / (hd * hd);
            assert_relative_eq!(
                base_wrench.force,
                model.total_mass * (a_cog - gravity_vector()),
                epsilon = 1e-3
            );
            let p0 = base.pose.translation.vector;
            let power_base = base_wrench.force.dot(&v)
                + base_wrench.moment_about(&p0).dot(&base.angular_velocity);
            let power_joints: f64 = tau.iter().zip(&qd).map(|(t, w)| t * w).sum();
            let de = (energy(t + 1e-4) - energy(t - 1e-4)) / 2e-4;
            let power = power_base + power_joints;
            assert!(
                (power - de).abs() < 1e-3 * (1.0 + de.abs()),
                "t = {t}: power {power} W against dE/dt {de} W"
            );
            // and the check is not vacuous: the motion does real work
            assert!(de.abs() > 0.05, "dE/dt {de}");
        }
    }

    #[test]
    fn load_sharing_reproduces_the_total_wrench() {
        let soles = [Vector3::new(0.0, 0.04, 0.0), Vector3::new(0.05, -0.04, 0.0)];
        let total = Wrench {
            force: Vector3::new(1.5, -0.7, 58.0),
            moment: Vector3::new(0.3, -0.9, 0.05),
        };
        for s in [0.3, -0.2, 1.4] {
            // put the ZMP at parameter s along the line, offset sideways
            let along = soles[0] + (soles[1] - soles[0]) * s;
            let dir = soles[1] - soles[0];
            let zmp_xy = along + Vector3::new(-dir.y, dir.x, 0.0) * 0.05; // off the line
            let mut w = total;
            // choose the moment so the ZMP is where we want it
            w.moment = zmp_xy.cross(&w.force) + Vector3::new(0.0, 0.0, 0.05);
            let zmp = w.zero_moment_point(0.0, 1e-9).unwrap();
            assert_relative_eq!(zmp, zmp_xy, epsilon = 1e-12);
            let sh = load_sharing(Support::Double, &soles, &zmp);
            assert_relative_eq!(sh.share[1], s.clamp(0.0, 1.0), epsilon = 1e-12);
            let feet = foot_wrenches(&w, &zmp, &sh);
            let sum = feet[0] + feet[1];
            assert_relative_eq!(sum.force, w.force, epsilon = 1e-12);
            assert_relative_eq!(sum.moment, w.moment, epsilon = 1e-12);
        }
        // single support: all on the stance foot, at the ZMP
        let zmp = Vector3::new(0.01, 0.04, 0.0);
        let sh = load_sharing(Support::Left, &soles, &zmp);
        assert_eq!(sh.share, [1.0, 0.0]);
        assert_eq!(sh.cop[0], zmp);
    }

    fn standing(model: &Model, bend_deg: f64) -> ([f64; 6], Vec<f64>) {
        let q = standing_posture(model, 2.0 * HIP_Y, bend_deg.to_radians());
        let mut d = Data::new(model);
        forward_kinematics(model, &mut d, &Isometry3::identity(), &q);
        let sole_z = d.link_pose[model.leg(Side::Left).foot_link]
            .translation
            .vector
            .z
            - SOLE_DEPTH;
        ([0.0, 0.0, -sole_z, 0.0, 0.0, 0.0], q)
    }

    /// 40 samples 5 ms apart of `model` standing still in double support, knees bent
    /// `bend_deg`.
    fn standing_still(model: &Model, bend_deg: f64) -> Trajectory {
        let (waist, q) = standing(model, bend_deg);
        trajectory(
            model,
            40,
            0.005,
            |_| (waist, q.clone()),
            |_| Support::Double,
        )
    }

    /// `evaluate` on a robot standing still: the hand-computed knee torque in every
    /// sample, holding power c tau^2 per joint, a ZMP on the COG.
    #[test]
    fn evaluate_standing_still() {
        let masses = heavy_legs();
        let model = biped(masses);
        let mut traj = standing_still(&model, 40.0);
        let report = evaluate(&model, &mut traj).unwrap();
        let bend: f64 = 40f64.to_radians();
        let alpha = (SHANK * bend.sin()).atan2(THIGH + SHANK * bend.cos());
        let d = THIGH * alpha.sin();
        let weight = model.total_mass * GRAVITY;
        let x_cog = 2.0 * (masses.thigh + masses.shank) * (d / 2.0) / model.total_mass;
        let knee_hand = masses.shank * GRAVITY * d / 2.0 + masses.foot * GRAVITY * d
            - (d - x_cog) * weight / 2.0;
        let c = model.motor.joule_constant();
        for s in &traj.samples {
            for side in Side::BOTH {
                assert_relative_eq!(
                    s.tau[model.leg(side).q_indices[3]],
                    knee_hand,
                    epsilon = 1e-9
                );
                assert!(s.ksi.get(side).unwrap() > 0.05);
                assert!(s.kti.get(side).unwrap() > 0.05);
            }
            let holding: f64 = s.tau.iter().map(|t| c * t * t).sum();
            assert_relative_eq!(s.power, holding, epsilon = 1e-9);
        }
        assert_relative_eq!(report.knee_torque_peak_nm, knee_hand.abs(), epsilon = 1e-9);
        assert_relative_eq!(report.knee_torque_rms_nm, knee_hand.abs(), epsilon = 1e-9);
        assert_relative_eq!(report.normal_force_min_n, weight / 2.0, epsilon = 1e-9);
        assert!(report.friction_required < 1e-9);
        assert!(report.zmp_deviation_max_m < 1e-12);
        assert_eq!(
            report.energy_per_cycle_j, None,
            "no steps, no walking cycle"
        );
        assert_relative_eq!(
            report.torque_limit_ratio_max,
            knee_hand.abs() / 5.0,
            epsilon = 1e-9
        );
    }

    /// Drive ratios of a robot standing still with its knees bent 40 deg (DESIGN 1.5):
    /// qd = qdd = 0, so tau_m is the static knee torque, I = tau / (eta K_t G), the
    /// voltage R I; every ratio is a hand formula in the knee torque. Then the same
    /// robot with a gearhead rated below that torque fails naming the knee.
    #[test]
    fn drive_ratios_of_a_robot_standing_with_bent_knees() {
        use crate::gait::evaluation::drive::{JointDrive, drive_report};
        use crate::gait::output::DriveRating;
        use crate::gait::robot::model::MotorParams;
        let masses = heavy_legs();
        let mut model = biped(masses);
        let mut traj = standing_still(&model, 40.0);
        evaluate(&model, &mut traj).unwrap();
        // standing still: tau_m = tau whatever the rotor, so the drive can be set after
        let knee = traj.samples[0].tau[model.leg(Side::Left).q_indices[3]].abs();
        assert!(knee > 0.3, "a bent knee carries the robot: {knee}");
        let (kt, r, g, eta, u) = (0.0115, 19.8, 246.0, 0.7, 12.0);
        let gear_peak = 0.8 * knee; // below the stall torque: the gearhead rules
        let drive = MotorParams {
            supply_voltage: u,
            rated_torque: 2.0e-3,
            efficiency: eta,
            gear_continuous_torque: Some(10.0),
            gear_intermittent_torque: Some(gear_peak),
            ..test_robot::test_motor()
        };
        model.motor = drive.clone();
        model.drives = vec![drive; model.nq()];
        let stall = kt * u / r * g * eta; // 1.200 N m
        assert!(stall > gear_peak);
        let rated = 2.0e-3 * g * eta; // 0.344 N m, below the gearhead's 10 N m
        let volts = r * knee / (eta * kt * g); // R I, no back-EMF at rest
        let report = drive_report(&model, &traj);
        let worst = |f: fn(&JointDrive) -> f64| report.joints.iter().map(f).fold(0.0, f64::max);
        assert_relative_eq!(
            worst(|j| j.peak_torque_ratio),
            knee / gear_peak,
            epsilon = 1e-9
        );
        assert_relative_eq!(worst(|j| j.rms_torque_ratio), knee / rated, epsilon = 1e-9);
        assert_relative_eq!(worst(|j| j.voltage_ratio), volts / u, epsilon = 1e-9);
        assert_relative_eq!(report.voltage_max_v(), volts, epsilon = 1e-9);
        assert_eq!(worst(|j| j.speed_ratio), 0.0);
        // the knee asks 1.25 x the gearhead's rating: the check names the knee
        match report.check() {
            Err(PlanError::Drive {
                joint,
                rating,
                value,
                limit,
                ..
            }) => {
                assert!(joint.ends_with("knee"), "{joint}");
                assert_eq!(rating, DriveRating::PeakTorque);
                assert_relative_eq!(value, knee, epsilon = 1e-9);
                assert_relative_eq!(limit, gear_peak, epsilon = 1e-12);
            }
            other => panic!("expected a drive failure, got {other:?}"),
        }
    }

    /// A swaying, bobbing robot with a labelled support sequence: the reported cycle
    /// energy is the integral of the reported power over the cycle, and the Joule
    /// constant orders the energies.
    #[test]
    fn cycle_energy_is_the_integral_of_the_reported_power() {
        let model = biped(heavy_legs());
        let (waist0, q0) = standing(&model, 30.0);
        let dt = 0.005;
        let period = 1.0; // one "cycle" of support labels
        let steps_per = (period / dt) as usize;
        let n = 5 * steps_per + 1;
        let motion = |t: f64| {
            let w = 2.0 * std::f64::consts::PI / period;
            let mut waist = waist0;
            waist[0] += 0.01 * (w * t).sin();
            waist[1] += 0.01 * (0.5 * w * t).sin();
            waist[2] += 0.003 * (w * t).cos();
            waist[5] += 0.05 * (w * t).sin();
            let q: Vec<f64> = q0
                .iter()
                .enumerate()
                .map(|(k, v)| v + 0.05 * (w * t + k as f64).sin())
                .collect();
            (waist, q)
        };
        // DS 10 %, left stance 40 %, DS 10 %, right stance 40 % of each period
        let support = |i: usize| {
            let f = (i % steps_per) as f64 / steps_per as f64;
            if f < 0.1 || (0.5..0.6).contains(&f) {
                Support::Double
            } else if f < 0.5 {
                Support::Left
            } else {
                Support::Right
            }
        };
        let mut traj = trajectory(&model, n, dt, motion, support);
        let report = evaluate(&model, &mut traj).unwrap();
        let (t0, t1) = report.cycle_s.unwrap();
        assert_relative_eq!(t1 - t0, period, epsilon = 1e-9);
        let (i0, i1) = ((t0 / dt).round() as usize, (t1 / dt).round() as usize);
        // the sample before each end is left single support, the end itself double
        assert_eq!(traj.samples[i0 - 1].support, Support::Left);
        assert_eq!(traj.samples[i0].support, Support::Double);
        let integral =
            crate::gait::evaluation::energy::integrate(i0, i1, dt, |i| traj.samples[i].power);
        assert_relative_eq!(
            report.energy_per_cycle_j.unwrap(),
            integral,
            epsilon = 1e-12
        );
        assert!(integral > 0.1);
        let (h, e, dbl) = (
            report.energy_per_cycle_half_c_j.unwrap(),
            report.energy_per_cycle_j.unwrap(),
            report.energy_per_cycle_double_c_j.unwrap(),
        );
        assert!(h < e && e < dbl);
        assert_relative_eq!(
            report.joule_energy_per_cycle_j.unwrap()
                + report.mechanical_energy_per_cycle_j.unwrap(),
            e,
            epsilon = 1e-9
        );
        // swing legs carry no index, stance legs do
        for s in &traj.samples {
            for side in Side::BOTH {
                assert_eq!(s.ksi.get(side).is_some(), s.support.is_stance(side));
            }
        }
        // the ZMP moved off the COG: the body accelerates
        assert!(report.zmp_deviation_max_m > 1e-4);
        assert!(report.friction_required > 0.0);
    }

    #[test]
    fn a_body_falling_faster_than_gravity_needs_a_pulling_foot() {
        let model = biped(heavy_legs());
        let (waist0, q0) = standing(&model, 30.0);
        let motion = |t: f64| {
            let mut w = waist0;
            w[2] -= 0.5 * 12.0 * t * t; // 12 m/s^2 down: the ground would have to pull
            (w, q0.clone())
        };
        let mut traj = trajectory(&model, 20, 0.005, motion, |_| Support::Left);
        match evaluate(&model, &mut traj) {
            Err(PlanError::PullingFoot { side, force_n, .. }) => {
                assert_eq!(side, "left");
                assert!(force_n < 0.0);
            }
            other => panic!("expected a pulling foot, got {other:?}"),
        }
    }

    #[test]
    fn a_knee_above_its_effort_limit_is_named() {
        let mut model = biped(heavy_legs());
        let knee = model.leg(Side::Right).joints[3];
        model.joints[knee].effort_limit = 0.1;
        let (waist, q) = standing(&model, 40.0);
        let mut traj = trajectory(
            &model,
            10,
            0.005,
            |_| (waist, q.clone()),
            |_| Support::Double,
        );
        match evaluate(&model, &mut traj) {
            Err(PlanError::JointLimit {
                joint,
                kind,
                value,
                limit,
                ..
            }) => {
                assert_eq!(joint, "right_knee");
                assert_eq!(kind, LimitKind::Effort);
                assert!(value.abs() > limit);
            }
            other => panic!("expected an effort limit error, got {other:?}"),
        }
    }

    /// The base motion from finite differences of the waist poses matches the analytic
    /// derivatives of a translating, yawing and pitching waist.
    #[test]
    fn base_motion_from_waist_poses() {
        let model = biped(light_legs());
        let q = vec![0.0; model.nq()];
        let dt = 0.002;
        let f = |t: f64| 0.2 * (1.3 * t).sin();
        let motion = |t: f64| {
            (
                [0.1 * t * t, 0.02 * t.sin(), 0.3, 0.0, 0.5 * f(t), f(t)],
                q.clone(),
            )
        };
        let traj = trajectory(&model, 200, dt, motion, |_| Support::Double);
        let i = 120;
        let t = i as f64 * dt;
        let b = base_motion(&traj, i);
        assert_relative_eq!(
            b.linear_velocity,
            Vector3::new(0.2 * t, 0.02 * t.cos(), 0.0),
            epsilon = 1e-5
        );
        assert_relative_eq!(
            b.linear_acceleration,
            Vector3::new(0.2, -0.02 * t.sin(), 0.0),
            epsilon = 1e-5
        );
        // R = Rz(yaw) Ry(pitch): w = yaw' z + pitch' Rz(yaw) y
        let (yaw, yawd, yawdd) = (f(t), 0.26 * (1.3 * t).cos(), -0.338 * (1.3 * t).sin());
        let (pd, pdd) = (0.5 * yawd, 0.5 * yawdd);
        let y_axis = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
        let w = Vector3::z() * yawd + y_axis * pd;
        // w' = yaw'' z + pitch'' y_axis + pitch' yaw' dy_axis/dyaw
        let wd = Vector3::z() * yawdd
            + y_axis * pdd
            + Vector3::new(-yaw.cos(), -yaw.sin(), 0.0) * (pd * yawd);
        assert_relative_eq!(b.angular_velocity, w, epsilon = 1e-5);
        assert_relative_eq!(b.angular_acceleration, wd, epsilon = 1e-4);
    }

    /// The default constant-height plan of `hoap1`: the ZMP of the inverse dynamics
    /// agrees with the planner's multi-body ZMP (Eqs. 7, 8, computed independently
    /// from finite differences of body poses), every foot pushes, and the cycle energy
    /// is the integral of the reported power.
    #[test]
    fn default_hoap1_baseline_dynamics_are_consistent() {
        use crate::gait::spec::Method;
        use crate::request::PlanRequest;
        let model = crate::gait::robot::hoap1::model();
        let mut r = PlanRequest::default_request();
        r.method = Some(Method::ConstantHeight);
        let spec = r.resolve(&model).unwrap();
        let mut out = crate::gait::planner::plan(&model, &spec, &mut |_| true).unwrap();
        let rep = evaluate(&model, &mut out.trajectory).unwrap();
        assert!(
            rep.zmp_deviation_max_m < 1e-6,
            "{}",
            rep.zmp_deviation_max_m
        );
        assert!(rep.normal_force_min_n >= 0.0);
        let (t0, t1) = rep.cycle_s.unwrap();
        assert!((t1 - t0 - 2.0 * spec.regular_gait().unwrap().step_period).abs() < 1e-9);
        let dt = out.trajectory.dt;
        let (i0, i1) = ((t0 / dt).round() as usize, (t1 / dt).round() as usize);
        let integral = crate::gait::evaluation::energy::integrate(i0, i1, dt, |i| {
            out.trajectory.samples[i].power
        });
        assert_relative_eq!(rep.energy_per_cycle_j.unwrap(), integral, epsilon = 1e-9);
        // the knees carry the bent-knee stance: 40 degrees, about 1.7 N m in single support
        assert!(rep.knee_torque_peak_nm > 1.0 && rep.knee_torque_peak_nm < 3.0);
        assert!(rep.torque_limit_ratio_max < 1.0);
        eprintln!("hoap1 40 deg baseline: {rep:?}");
    }

    /// `metrics.joint_energy_per_cycle_j` of the default straight-leg plan and of its
    /// baseline: one entry per joint, none negative (the drives do not regenerate), and
    /// their sum is `energy_per_cycle_j`.
    #[test]
    fn joint_energies_per_cycle_sum_to_the_energy_per_cycle() {
        let model = crate::gait::robot::hoap1::model();
        let spec = crate::request::PlanRequest::default_request()
            .resolve(&model)
            .unwrap();
        let out = crate::gait::planner::plan(&model, &spec, &mut |_| true).unwrap();
        let base = out.metrics.baseline.as_deref().unwrap();
        for (which, m) in [("plan", &out.metrics), ("baseline", base)] {
            let joints = m.joint_energy_per_cycle_j.as_ref().unwrap();
            let mut names: Vec<&String> = joints.keys().collect();
            let mut expected: Vec<&String> = out.trajectory.joints.iter().collect();
            names.sort();
            expected.sort();
            assert_eq!(names, expected, "{which}");
            assert!(joints.values().all(|&e| e >= 0.0), "{which}: {joints:?}");
            let sum: f64 = joints.values().sum();
            let total = m.energy_per_cycle_j.unwrap();
            assert_relative_eq!(sum, total, max_relative = 1e-12);
            assert!(total > 0.0, "{which}");
        }
    }
}
