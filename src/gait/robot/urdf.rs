//! Robot models from URDF: parse, validate (and, when asked, repair), find the legs, and
//! build the [`Model`] every planner stage uses.
//!
//! Conventions (see [`super::model`]): the **base** (link 0) is the URDF's root link.
//! Both legs must branch from it through fixed joints only (NAO's root `base_link` is
//! fixed to `torso`, where the legs branch; that is fine). A URDF whose legs branch below
//! a revolute joint (a model rooted at the chest, say) is rejected with a message: the
//! walking base must be the link the legs hang from.
//!
//! Leg detection: the lowest link (at q = 0) on the left (y > 0) and on the right
//! (y < 0) each end a chain from the base; the revolute joints on it are the leg, which
//! must have exactly six. They are put in the canonical slots hip yaw, hip roll, hip
//! pitch, knee, ankle pitch, ankle roll by their axis direction at q = 0 (the first three
//! are the hip, the fourth the knee, the last two the ankle), and
//! `axis_sign` records whether each URDF axis points along or against the canonical
//! axis. Models where this is ambiguous take an explicit list
//! ([`UrdfOptions::legs`]).
//!
//! Frames: the foot link (child of the ankle roll joint) is re-expressed so its frame
//! sits at the ankle centre (where the ankle pitch and roll axes meet) with the base's
//! orientation at q = 0. This is an exact change of frame (the shift is along the ankle
//! roll axis, so the joint motion is unchanged); its inertial and its children are
//! re-expressed with it. Every such change is listed in [`UrdfImport::warnings`].
//!
//! Units: the URDF's (metres, kilograms, radians); world x forward, y left, z up.

use super::model::{FootGeometry, Joint, JointKind, LegChain, Link, Model, Side, rpy};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fmt;

/// Explicit leg joints, each list in the order hip yaw, hip roll, hip pitch, knee,
/// ankle pitch, ankle roll.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LegJointNames {
    pub left: Vec<String>,
    pub right: Vec<String>,
}

/// Foot geometry given by the user; each field overrides what the URDF gives.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FootOptions {
    /// Ankle centre to sole, m.
    #[serde(default)]
    pub sole_depth: Option<f64>,
    /// Sole length along the foot's x axis, m.
    #[serde(default)]
    pub length: Option<f64>,
    /// Sole width along the foot's y axis, m.
    #[serde(default)]
    pub width: Option<f64>,
    /// Sole centre ahead of the point below the ankle, m.
    #[serde(default)]
    pub center_offset_x: Option<f64>,
}

pub use super::drives::{
    DriveError, MotorOptions, SMALL_ROBOT_MASS_LIMIT, TINY_ROBOT_MASS_LIMIT, default_motor,
};

impl From<DriveError> for UrdfError {
    fn from(e: DriveError) -> UrdfError {
        UrdfError::Motor(e.0)
    }
}

/// How to import a URDF.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UrdfOptions {
    /// Leg joints by name, when detection from the tree is ambiguous.
    #[serde(default)]
    pub legs: Option<LegJointNames>,
    #[serde(default)]
    pub foot: FootOptions,
    /// One drive for every joint, or a map from joint name to one (DESIGN 1.5).
    #[serde(default)]
    pub motor: super::drives::MotorSpec,
    /// Fix what can be fixed (missing masses on moving links, inertia tensors that are
    /// not physical) instead of failing; every repair is reported.
    #[serde(default)]
    pub repair: bool,
}

/// A successful import.
#[derive(Clone, Debug)]
pub struct UrdfImport {
    pub model: Model,
    /// What the importer assumed or changed without being asked (frame changes,
    /// locked coupled joints, placeholder limits, default motor constants).
    pub warnings: Vec<String>,
    /// What `repair = true` fixed, one line each.
    pub repairs: Vec<String>,
}

/// One validation problem, naming its link or joint.
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    /// A link moved by a joint has no `<inertial>` or no `<mass>`.
    MissingMass { link: String },
    /// Mass zero on a moving link, or negative / not finite anywhere, kg.
    NonPositiveMass { link: String, mass: f64 },
    /// An `<inertial>` with a positive mass but no `<inertia>`.
    MissingInertia { link: String },
    /// Principal moments (kg m^2), ascending; the smallest is not positive.
    InertiaNotPositiveDefinite { link: String, principal: [f64; 3] },
    /// Principal moments (kg m^2), ascending; I1 + I2 < I3, which no rigid body has.
    InertiaTriangle { link: String, principal: [f64; 3] },
    /// A revolute joint without `<limit>` or without the named attributes.
    MissingLimits { joint: String, missing: String },
    /// Limits that cannot be right (lower above upper, non-positive effort), with why.
    BadLimits { joint: String, reason: String },
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::MissingMass { link } => write!(
                f,
                "link '{link}' moves with a joint but has no mass (no <inertial><mass>)"
            ),
            Problem::NonPositiveMass { link, mass } => {
                write!(f, "link '{link}' has mass {mass} kg; it must be positive")
            }
            Problem::MissingInertia { link } => {
                write!(f, "link '{link}' has a mass but no <inertia> tensor")
            }
            Problem::InertiaNotPositiveDefinite { link, principal } => write!(
                f,
                "link '{link}': inertia tensor is not positive definite (principal moments {:.3e}, {:.3e}, {:.3e} kg m^2)",
                principal[0], principal[1], principal[2]
            ),
            Problem::InertiaTriangle { link, principal } => write!(
                f,
                "link '{link}': inertia tensor breaks the triangle inequality (principal moments {:.3e} + {:.3e} < {:.3e} kg m^2)",
                principal[0], principal[1], principal[2]
            ),
            Problem::MissingLimits { joint, missing } => {
                write!(f, "revolute joint '{joint}' has no {missing}")
            }
            Problem::BadLimits { joint, reason } => write!(f, "joint '{joint}': {reason}"),
        }
    }
}

fn join_problems(ps: &[Problem]) -> String {
    ps.iter()
        .map(|p| p.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Why a URDF could not be imported.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum UrdfError {
    /// Not well-formed XML, or not a `<robot>`.
    #[error("URDF is not readable: {0}")]
    Syntax(String),
    /// Unknown or duplicate names, multiple parents, closed loops, several roots.
    #[error("URDF kinematic tree: {0}")]
    Tree(String),
    #[error(
        "joint '{joint}' has type '{kind}', which this planner cannot model (only revolute, continuous and fixed joints)"
    )]
    UnsupportedJoint { joint: String, kind: String },
    /// Every problem validation found that was not (or could not be) repaired.
    #[error("URDF validation failed: {}", join_problems(.0))]
    Invalid(Vec<Problem>),
    #[error("legs: {0}")]
    Legs(String),
    #[error("foot geometry: {0}")]
    Foot(String),
    #[error("motor: {0}")]
    Motor(String),
}

// ---------------------------------------------------------------------------------------
// Raw parse

#[derive(Clone, Debug)]
struct RawBox {
    origin: Isometry3<f64>,
    size: Vector3<f64>,
}

#[derive(Clone, Debug)]
struct RawInertial {
    origin: Isometry3<f64>,
    mass: Option<f64>,
    /// In the inertial frame.
    inertia: Option<Matrix3<f64>>,
}

#[derive(Clone, Debug)]
struct RawLink {
    name: String,
    inertial: Option<RawInertial>,
    boxes: Vec<RawBox>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum RawKind {
    Revolute,
    Continuous,
    Fixed,
}

#[derive(Clone, Debug, Default)]
struct RawLimit {
    lower: Option<f64>,
    upper: Option<f64>,
    effort: Option<f64>,
    velocity: Option<f64>,
}

#[derive(Clone, Debug)]
struct RawMimic {
    leader: String,
    multiplier: f64,
    offset: f64,
}

#[derive(Clone, Debug)]
struct RawJoint {
    name: String,
    kind: RawKind,
    parent: String,
    child: String,
    origin: Isometry3<f64>,
    axis: Vector3<f64>,
    limit: Option<RawLimit>,
    mimic: Option<RawMimic>,
}

fn syntax(msg: String) -> UrdfError {
    UrdfError::Syntax(msg)
}

fn parse_f64(text: &str, ctx: &str) -> Result<f64, UrdfError> {
    let lower = text.trim().to_ascii_lowercase();
    let v = lower
        .parse::<f64>()
        .map_err(|_| syntax(format!("{ctx}: '{text}' is not a number")))?;
    // Rust reads "inf" and "nan"; a URDF means neither. (Continuous joints have no
    // limits rather than infinite ones.)
    if !v.is_finite() {
        return Err(syntax(format!("{ctx}: '{text}' is not a finite number")));
    }
    Ok(v)
}

fn attr_f64(node: roxmltree::Node, attr: &str, ctx: &str) -> Result<Option<f64>, UrdfError> {
    node.attribute(attr)
        .map(|t| parse_f64(t, &format!("{ctx} attribute {attr}")))
        .transpose()
}

fn parse_vec3(text: &str, ctx: &str) -> Result<Vector3<f64>, UrdfError> {
    let parts: Vec<&str> = text.split_whitespace().collect();
    if parts.len() != 3 {
        return Err(syntax(format!(
            "{ctx}: '{text}' must be three numbers separated by spaces"
        )));
    }
    Ok(Vector3::new(
        parse_f64(parts[0], ctx)?,
        parse_f64(parts[1], ctx)?,
        parse_f64(parts[2], ctx)?,
    ))
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

/// `<origin xyz rpy>`; URDF rpy is roll about fixed x, then pitch about fixed y, then
/// yaw about fixed z, the same rotation as [`rpy`].
fn parse_origin(node: Option<roxmltree::Node>, ctx: &str) -> Result<Isometry3<f64>, UrdfError> {
    let Some(node) = node else {
        return Ok(Isometry3::identity());
    };
    let xyz = match node.attribute("xyz") {
        Some(t) => parse_vec3(t, &format!("{ctx} origin xyz"))?,
        None => Vector3::zeros(),
    };
    let r = match node.attribute("rpy") {
        Some(t) => parse_vec3(t, &format!("{ctx} origin rpy"))?,
        None => Vector3::zeros(),
    };
    Ok(Isometry3::from_parts(
        Translation3::from(xyz),
        rpy(r.x, r.y, r.z),
    ))
}

fn parse_link(node: roxmltree::Node) -> Result<RawLink, UrdfError> {
    let name = node
        .attribute("name")
        .ok_or_else(|| syntax("a <link> has no name".into()))?
        .to_string();
    let ctx = format!("link '{name}'");
    let inertial = match child(node, "inertial") {
        None => None,
        Some(i) => {
            let origin = parse_origin(child(i, "origin"), &format!("{ctx} inertial"))?;
            let mass = match child(i, "mass") {
                Some(m) => attr_f64(m, "value", &format!("{ctx} mass"))?,
                None => None,
            };
            let inertia = match child(i, "inertia") {
                None => None,
                Some(t) => {
                    let g = |a: &str| -> Result<f64, UrdfError> {
                        Ok(attr_f64(t, a, &format!("{ctx} inertia"))?.unwrap_or(0.0))
                    };
                    let (ixx, ixy, ixz, iyy, iyz, izz) = (
                        g("ixx")?,
                        g("ixy")?,
                        g("ixz")?,
                        g("iyy")?,
                        g("iyz")?,
                        g("izz")?,
                    );
                    Some(Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz))
                }
            };
            Some(RawInertial {
                origin,
                mass,
                inertia,
            })
        }
    };
    let mut boxes = Vec::new();
    for c in node
        .children()
        .filter(|c| c.is_element() && c.tag_name().name() == "collision")
    {
        let origin = parse_origin(child(c, "origin"), &format!("{ctx} collision"))?;
        if let Some(b) = child(c, "geometry").and_then(|g| child(g, "box")) {
            let size = parse_vec3(
                b.attribute("size").unwrap_or(""),
                &format!("{ctx} collision box size"),
            )?;
            boxes.push(RawBox { origin, size });
        }
    }
    Ok(RawLink {
        name,
        inertial,
        boxes,
    })
}

fn parse_joint(node: roxmltree::Node) -> Result<RawJoint, UrdfError> {
    let name = node
        .attribute("name")
        .ok_or_else(|| syntax("a <joint> has no name".into()))?
        .to_string();
    let ctx = format!("joint '{name}'");
    let type_text = node
        .attribute("type")
        .ok_or_else(|| syntax(format!("{ctx} has no type")))?;
    let kind = match type_text {
        "revolute" => RawKind::Revolute,
        "continuous" => RawKind::Continuous,
        "fixed" => RawKind::Fixed,
        "prismatic" | "floating" | "planar" => {
            return Err(UrdfError::UnsupportedJoint {
                joint: name,
                kind: type_text.into(),
            });
        }
        other => return Err(syntax(format!("{ctx} has unknown type '{other}'"))),
    };
    let link_of = |tag: &str| -> Result<String, UrdfError> {
        child(node, tag)
            .and_then(|p| p.attribute("link"))
            .map(str::to_string)
            .ok_or_else(|| syntax(format!("{ctx} has no <{tag} link=...>")))
    };
    let parent = link_of("parent")?;
    let child_link = link_of("child")?;
    let origin = parse_origin(child(node, "origin"), &ctx)?;
    let axis = match child(node, "axis").and_then(|a| a.attribute("xyz")) {
        Some(t) => parse_vec3(t, &format!("{ctx} axis"))?,
        None => Vector3::x(), // the URDF default
    };
    let limit = match child(node, "limit") {
        None => None,
        Some(l) => Some(RawLimit {
            lower: attr_f64(l, "lower", &format!("{ctx} limit"))?,
            upper: attr_f64(l, "upper", &format!("{ctx} limit"))?,
            effort: attr_f64(l, "effort", &format!("{ctx} limit"))?,
            velocity: attr_f64(l, "velocity", &format!("{ctx} limit"))?,
        }),
    };
    let mimic = match child(node, "mimic") {
        None => None,
        Some(m) => Some(RawMimic {
            leader: m
                .attribute("joint")
                .ok_or_else(|| syntax(format!("{ctx} <mimic> has no joint")))?
                .to_string(),
            multiplier: attr_f64(m, "multiplier", &ctx)?.unwrap_or(1.0),
            offset: attr_f64(m, "offset", &ctx)?.unwrap_or(0.0),
        }),
    };
    Ok(RawJoint {
        name,
        kind,
        parent,
        child: child_link,
        origin,
        axis,
        limit,
        mimic,
    })
}

// ---------------------------------------------------------------------------------------
// Geometry helpers

/// Closest points of two lines p + s u and q + t v (u, v unit); `None` when parallel.
fn closest_points(
    p: &Vector3<f64>,
    u: &Vector3<f64>,
    q: &Vector3<f64>,
    v: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let w = p - q;
    let b = u.dot(v);
    let denom = 1.0 - b * b;
    if denom < 1e-12 {
        return None;
    }
    let d = u.dot(&w);
    let e = v.dot(&w);
    let s = (b * e - d) / denom;
    let t = (e - b * d) / denom;
    Some((p + u * s, q + v * t))
}

/// Distance from point x to the line p + s u (u unit).
fn point_line_distance(x: &Vector3<f64>, p: &Vector3<f64>, u: &Vector3<f64>) -> f64 {
    point_line_offset(x, p, u).norm()
}

/// The offset of point `x` from the line through `p` along the unit `u`: `x` less its
/// foot on the line, perpendicular to `u`.
fn point_line_offset(x: &Vector3<f64>, p: &Vector3<f64>, u: &Vector3<f64>) -> Vector3<f64> {
    let w = x - p;
    w - u * u.dot(&w)
}

fn sorted_eigenvalues(m: &Matrix3<f64>) -> [f64; 3] {
    let e = m.symmetric_eigenvalues();
    let mut v = [e[0], e[1], e[2]];
    v.sort_by(|a, b| a.total_cmp(b));
    v
}

/// The nearest physical inertia tensor (Frobenius norm, eigenvectors kept): principal
/// moments raised to a floor, then projected onto I1 + I2 >= I3.
fn nearest_valid_inertia(m: &Matrix3<f64>) -> Matrix3<f64> {
    let eig = m.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let mut e = [
        eig.eigenvalues[idx[0]],
        eig.eigenvalues[idx[1]],
        eig.eigenvalues[idx[2]],
    ];
    let floor = (e[2].abs() * 1e-3).max(1e-12);
    for x in &mut e {
        *x = x.max(floor);
    }
    e.sort_by(|a, b| a.total_cmp(b));
    let excess = e[2] - e[0] - e[1];
    if excess > 0.0 {
        // Orthogonal projection onto the plane I1 + I2 - I3 = 0.
        let d = excess / 3.0;
        e[0] += d;
        e[1] += d;
        e[2] -= d;
    }
    let mut out = Matrix3::zeros();
    for (k, &i) in idx.iter().enumerate() {
        let v = eig.eigenvectors.column(i);
        out += v * v.transpose() * e[k];
    }
    (out + out.transpose()) * 0.5
}

/// The relative slack allowed on the triangle inequality: CAD exports round the
/// tensor's entries, and a body that is nearly a thin rod or disc sits on the boundary.
const TRIANGLE_REL_TOL: f64 = 1e-6;

/// True when `x` is at most `limit` or not a number.
fn at_most(x: f64, limit: f64) -> bool {
    x.is_nan() || x <= limit
}

/// Mass given to a massless moving body by `repair`, kg: small enough to change no
/// figure, large enough to keep the dynamics well posed.
const REPAIR_MASS: f64 = 1e-6;

// ---------------------------------------------------------------------------------------
// The import

/// Canonical axis of each leg slot (hip yaw, hip roll, hip pitch, knee, ankle pitch,
/// ankle roll).
const CANONICAL: [Vector3<f64>; 6] = [
    Vector3::new(0.0, 0.0, 1.0),
    Vector3::new(1.0, 0.0, 0.0),
    Vector3::new(0.0, 1.0, 0.0),
    Vector3::new(0.0, 1.0, 0.0),
    Vector3::new(0.0, 1.0, 0.0),
    Vector3::new(1.0, 0.0, 0.0),
];
const SLOT_NAMES: [&str; 6] = [
    "hip yaw",
    "hip roll",
    "hip pitch",
    "knee",
    "ankle pitch",
    "ankle roll",
];

/// Tolerance for "the axes meet" and "the leg is straight" in the analytic-IK test, m.
const GEOMETRY_TOL: f64 = 1e-6;

/// The largest offset of the hip centre from the hip yaw axis, as a share of the leg
/// length, at which the analytic leg IK applies: it follows the hip centre about the
/// axis by fixed-point passes, each shrinking the error by 1.4e-3 at 0.875 % of the
/// leg, so its 12 passes are ample (OP3's 0.1 mm is 0.05 % of its 0.22 m leg).
const MAX_HIP_YAW_OFFSET_SHARE: f64 = 0.01;

/// Builds a [`Model`] named `name` from URDF text. The stages, each a function below:
/// parse the elements, order the tree, the links' masses and inertias, the joints,
/// the rigid-body checks, the legs (their joints, coupled joints locked, foot frames
/// at the ankle centres, leg geometry), then the foot, the motor and the home posture.
pub fn model_from_urdf(
    name: &str,
    urdf: &str,
    opts: &UrdfOptions,
) -> Result<UrdfImport, UrdfError> {
    let (raw_links, raw_joints, reductions) = parse_elements(urdf)?;
    let mut warnings = Vec::new();
    let mut repairs = Vec::new();
    let tree = order_tree(&raw_links, &raw_joints)?;
    let mut problems = Vec::new();
    let ImportedLinks {
        mut links,
        mut boxes,
        status,
    } = import_links(&raw_links, &tree.order, opts, &mut problems, &mut repairs);
    let ImportedJoints {
        mut joints,
        joint_index_of_raw,
        q_joints,
        mimics,
    } = import_joints(&raw_joints, &tree, &mut links, &mut problems)?;
    let total_mass = check_bodies(
        &mut links,
        &joints,
        &status,
        opts.repair,
        problems,
        &mut repairs,
        &mut warnings,
    )?;
    let leg_joints = find_leg_joints(opts, &joints, &links)?;
    let home_override = lock_coupled_joints(
        &mimics,
        &tree.joint_names,
        &joint_index_of_raw,
        &leg_joints,
        &mut joints,
        &mut warnings,
    )?;
    reframe_feet(
        &leg_joints,
        &mut joints,
        &mut links,
        &mut boxes,
        &mut warnings,
    )?;
    let legs = leg_geometry(&leg_joints, &links, &joints, &mut warnings)?;
    let foot = foot_geometry(&legs, &joints, &links, &boxes, &opts.foot, &mut warnings)?;
    let drives = super::drives::assign(
        total_mass,
        &opts.motor,
        &reductions,
        &mut joints,
        &q_joints,
        &mut warnings,
    )?;

    let home = home_posture(&q_joints, &joints, &home_override);

    let model = Model {
        name: name.to_string(),
        links,
        joints,
        q_joints,
        legs,
        foot,
        drives: drives.per_joint,
        motor: drives.common,
        effort_clamps: drives.clamps,
        home,
        total_mass,
    };
    model
        .check()
        .map_err(|e| UrdfError::Tree(format!("the imported model is inconsistent: {e}")))?;
    Ok(UrdfImport {
        model,
        warnings,
        repairs,
    })
}

/// The `<link>` and `<joint>` elements of a `<robot>`, and the gear ratio each
/// `<transmission>` gives its joint (joint name -> `mechanicalReduction`).
type UrdfElements = (Vec<RawLink>, Vec<RawJoint>, HashMap<String, f64>);

/// The `<link>` and `<joint>` elements of the `<robot>`, and its transmissions.
fn parse_elements(urdf: &str) -> Result<UrdfElements, UrdfError> {
    let doc = roxmltree::Document::parse(urdf).map_err(|e| syntax(e.to_string()))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(syntax(format!(
            "the root element is <{}>, not <robot>",
            robot.tag_name().name()
        )));
    }
    let mut raw_links = Vec::new();
    let mut raw_joints = Vec::new();
    for c in robot.children().filter(|c| c.is_element()) {
        match c.tag_name().name() {
            "link" => raw_links.push(parse_link(c)?),
            "joint" => raw_joints.push(parse_joint(c)?),
            _ => {}
        }
    }
    let reductions = super::drives::transmissions(robot)?;
    Ok((raw_links, raw_joints, reductions))
}

/// The link tree of a URDF, checked to be one tree with one root.
struct Tree<'a> {
    link_by_name: HashMap<&'a str, usize>,
    joint_names: HashMap<&'a str, usize>,
    /// Per raw link, the raw joint whose child it is.
    parent_joint_of: Vec<Option<usize>>,
    /// Raw link indices in pre-order from the root: parents before children (the
    /// model's link order).
    order: Vec<usize>,
    /// Raw link index -> model link index.
    new_index: Vec<usize>,
}

/// The tree: unique names, existing parents and children, one parent per link, one
/// root, no loop.
fn order_tree<'a>(
    raw_links: &'a [RawLink],
    raw_joints: &'a [RawJoint],
) -> Result<Tree<'a>, UrdfError> {
    if raw_links.is_empty() {
        return Err(UrdfError::Tree("the URDF has no links".into()));
    }
    let mut link_by_name: HashMap<&str, usize> = HashMap::new();
    for (i, l) in raw_links.iter().enumerate() {
        if link_by_name.insert(l.name.as_str(), i).is_some() {
            return Err(UrdfError::Tree(format!("two links are named '{}'", l.name)));
        }
    }
    let mut joint_names: HashMap<&str, usize> = HashMap::new();
    let mut parent_joint_of: Vec<Option<usize>> = vec![None; raw_links.len()];
    let mut children_of: Vec<Vec<usize>> = vec![Vec::new(); raw_links.len()];
    for (ji, j) in raw_joints.iter().enumerate() {
        if joint_names.insert(j.name.as_str(), ji).is_some() {
            return Err(UrdfError::Tree(format!(
                "two joints are named '{}'",
                j.name
            )));
        }
        let p = *link_by_name.get(j.parent.as_str()).ok_or_else(|| {
            UrdfError::Tree(format!(
                "joint '{}' names parent link '{}', which does not exist",
                j.name, j.parent
            ))
        })?;
        let c = *link_by_name.get(j.child.as_str()).ok_or_else(|| {
            UrdfError::Tree(format!(
                "joint '{}' names child link '{}', which does not exist",
                j.name, j.child
            ))
        })?;
        if p == c {
            return Err(UrdfError::Tree(format!(
                "joint '{}' joins link '{}' to itself (a closed loop)",
                j.name, j.parent
            )));
        }
        if let Some(other) = parent_joint_of[c] {
            return Err(UrdfError::Tree(format!(
                "link '{}' has two parents, through joints '{}' and '{}': a URDF must be a tree (closed loops are not supported)",
                j.child, raw_joints[other].name, j.name
            )));
        }
        parent_joint_of[c] = Some(ji);
        children_of[p].push(ji);
    }
    let roots: Vec<usize> = (0..raw_links.len())
        .filter(|&i| parent_joint_of[i].is_none())
        .collect();
    if roots.is_empty() {
        return Err(UrdfError::Tree(
            "every link has a parent, so the joints form a closed loop; a URDF must be a tree"
                .into(),
        ));
    }
    if roots.len() > 1 {
        let names: Vec<&str> = roots.iter().map(|&i| raw_links[i].name.as_str()).collect();
        return Err(UrdfError::Tree(format!(
            "links {} have no parent joint: a robot must be one connected tree with one root",
            names
                .iter()
                .map(|n| format!("'{n}'"))
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    // Pre-order from the root: parents before children.
    let mut order = Vec::with_capacity(raw_links.len());
    let mut stack = vec![roots[0]];
    while let Some(l) = stack.pop() {
        order.push(l);
        for &ji in children_of[l].iter().rev() {
            stack.push(link_by_name[raw_joints[ji].child.as_str()]);
        }
    }
    if order.len() != raw_links.len() {
        let mut seen = vec![false; raw_links.len()];
        for &l in &order {
            seen[l] = true;
        }
        let stray: Vec<String> = (0..raw_links.len())
            .filter(|&i| !seen[i])
            .map(|i| format!("'{}'", raw_links[i].name))
            .collect();
        return Err(UrdfError::Tree(format!(
            "links {} form a closed loop not connected to the root '{}'",
            stray.join(", "),
            raw_links[roots[0]].name
        )));
    }
    let mut new_index = vec![0usize; raw_links.len()];
    for (k, &l) in order.iter().enumerate() {
        new_index[l] = k;
    }
    Ok(Tree {
        link_by_name,
        joint_names,
        parent_joint_of,
        order,
        new_index,
    })
}

/// The links in model order, with the collision boxes of each.
struct ImportedLinks {
    links: Vec<Link>,
    boxes: Vec<Vec<RawBox>>,
    /// per link: (a mass was given, a problem was already reported)
    status: Vec<(bool, bool)>,
}

/// Masses and inertias, in model order (checked per rigid body by [`check_bodies`]);
/// the parent joints are set by [`import_joints`].
fn import_links(
    raw_links: &[RawLink],
    order: &[usize],
    opts: &UrdfOptions,
    problems: &mut Vec<Problem>,
    repairs: &mut Vec<String>,
) -> ImportedLinks {
    let mut links = Vec::with_capacity(order.len());
    let mut boxes: Vec<Vec<RawBox>> = Vec::with_capacity(order.len());
    let mut mass_given = Vec::with_capacity(order.len());
    let mut flagged = Vec::with_capacity(order.len());
    for &l in order {
        let problems_before = problems.len();
        let raw = &raw_links[l];
        let (mut mass, mut com, mut inertia) = (0.0, Vector3::zeros(), Matrix3::zeros());
        let mut has_mass = false;
        if let Some(i) = &raw.inertial {
            com = i.origin.translation.vector;
            if let Some(m) = i.mass {
                has_mass = true;
                mass = m;
            }
            if let Some(t) = &i.inertia {
                // URDF gives the tensor in the inertial frame; the model keeps it in the
                // link frame: I_link = R I R^T.
                let r = i.origin.rotation.to_rotation_matrix();
                inertia = r.matrix() * t * r.matrix().transpose();
            }
        }
        if !mass.is_finite() || mass < 0.0 {
            problems.push(Problem::NonPositiveMass {
                link: raw.name.clone(),
                mass,
            });
            mass = 0.0;
        } else if mass > 0.0 {
            let has_tensor = raw.inertial.as_ref().is_some_and(|i| i.inertia.is_some());
            let e = sorted_eigenvalues(&inertia);
            if !has_tensor {
                if opts.repair {
                    // A solid sphere of water density: the least informed guess.
                    let radius = (3.0 * mass / (4.0 * std::f64::consts::PI * 1000.0)).cbrt();
                    inertia = Matrix3::identity() * (0.4 * mass * radius * radius);
                    repairs.push(format!(
                        "link '{}': no inertia tensor; used a solid sphere of {mass} kg and radius {radius:.4} m",
                        raw.name
                    ));
                } else {
                    problems.push(Problem::MissingInertia {
                        link: raw.name.clone(),
                    });
                }
            } else if e[0] < -1e-12 * e[2].abs().max(1e-300) {
                // A negative principal moment is broken data whatever else is attached;
                // zero moments are a point mass or a rod, which a rigid body may contain.
                if opts.repair {
                    let fixed = nearest_valid_inertia(&inertia);
                    let f = sorted_eigenvalues(&fixed);
                    repairs.push(format!(
                        "link '{}': inertia principal moments {:.3e}, {:.3e}, {:.3e} kg m^2 include a negative one; clamped to the nearest valid tensor ({:.3e}, {:.3e}, {:.3e})",
                        raw.name, e[0], e[1], e[2], f[0], f[1], f[2]
                    ));
                    inertia = fixed;
                } else {
                    problems.push(Problem::InertiaNotPositiveDefinite {
                        link: raw.name.clone(),
                        principal: e,
                    });
                }
            }
        }
        mass_given.push(has_mass);
        flagged.push(problems.len() > problems_before);
        links.push(Link {
            name: raw.name.clone(),
            mass,
            com,
            inertia,
            parent_joint: None,
        });
        boxes.push(raw.boxes.clone());
    }
    ImportedLinks {
        links,
        boxes,
        status: mass_given.into_iter().zip(flagged).collect(),
    }
}

/// The joints in model order, with what the later stages need of the raw ones.
struct ImportedJoints {
    joints: Vec<Joint>,
    /// Raw joint index -> model joint index.
    joint_index_of_raw: Vec<usize>,
    q_joints: Vec<usize>,
    /// (model joint, its mimic element) of the revolute joints that mimic another
    mimics: Vec<(usize, RawMimic)>,
}

/// The joints, in the order of their child links: kinds, limits, axes; sets each
/// link's parent joint.
fn import_joints(
    raw_joints: &[RawJoint],
    tree: &Tree,
    links: &mut [Link],
    problems: &mut Vec<Problem>,
) -> Result<ImportedJoints, UrdfError> {
    let mut joints: Vec<Joint> = Vec::with_capacity(raw_joints.len());
    let mut joint_index_of_raw = vec![usize::MAX; raw_joints.len()];
    let mut q_joints = Vec::new();
    let mut mimics: Vec<(usize, RawMimic)> = Vec::new();
    for &l in tree.order.iter().skip(1) {
        let ji_raw = tree.parent_joint_of[l].expect("non-root links have a parent");
        let rj = &raw_joints[ji_raw];
        let ji = joints.len();
        joint_index_of_raw[ji_raw] = ji;
        let child_index = tree.new_index[l];
        links[child_index].parent_joint = Some(ji);
        let (kind, mut lower, mut upper, mut effort, mut velocity) = match rj.kind {
            RawKind::Fixed => (JointKind::Fixed, 0.0, 0.0, 0.0, 0.0),
            RawKind::Continuous => {
                // No limit: f64::MAX rather than infinity, so the model stays JSON
                // numbers end to end (serde_json writes infinity as null).
                let lim = rj.limit.clone().unwrap_or_default();
                (
                    JointKind::Revolute,
                    -f64::MAX,
                    f64::MAX,
                    lim.effort.unwrap_or(f64::MAX),
                    lim.velocity.unwrap_or(f64::MAX),
                )
            }
            RawKind::Revolute => match &rj.limit {
                None => {
                    problems.push(Problem::MissingLimits {
                        joint: rj.name.clone(),
                        missing: "<limit> element".into(),
                    });
                    (JointKind::Revolute, 0.0, 0.0, 0.0, 0.0)
                }
                Some(lim) => {
                    let mut missing = Vec::new();
                    if lim.lower.is_none() && lim.upper.is_none() {
                        missing.push("lower and upper");
                    }
                    if lim.effort.is_none() {
                        missing.push("effort");
                    }
                    if lim.velocity.is_none() {
                        missing.push("velocity");
                    }
                    if !missing.is_empty() {
                        problems.push(Problem::MissingLimits {
                            joint: rj.name.clone(),
                            missing: format!("limit {}", missing.join(", ")),
                        });
                    }
                    (
                        JointKind::Revolute,
                        lim.lower.unwrap_or(0.0),
                        lim.upper.unwrap_or(0.0),
                        lim.effort.unwrap_or(0.0),
                        lim.velocity.unwrap_or(0.0),
                    )
                }
            },
        };
        if kind == JointKind::Revolute && rj.limit.is_some() {
            if lower.is_nan() || upper.is_nan() || lower > upper {
                problems.push(Problem::BadLimits {
                    joint: rj.name.clone(),
                    reason: format!("lower limit {lower} rad is above upper limit {upper} rad"),
                });
                (lower, upper) = (0.0, 0.0);
            }
            if effort.is_nan() || effort < 0.0 || velocity.is_nan() || velocity < 0.0 {
                problems.push(Problem::BadLimits {
                    joint: rj.name.clone(),
                    reason: format!(
                        "negative effort ({effort} N m) or velocity ({velocity} rad/s) limit"
                    ),
                });
                effort = effort.abs();
                velocity = velocity.abs();
            }
        }
        let axis_norm = rj.axis.norm();
        let axis = if kind == JointKind::Revolute {
            if at_most(axis_norm, 1e-12) {
                return Err(syntax(format!("joint '{}' has a zero axis", rj.name)));
            }
            Unit::new_normalize(rj.axis)
        } else {
            Vector3::x_axis()
        };
        let q_index = if kind == JointKind::Revolute {
            q_joints.push(ji);
            Some(q_joints.len() - 1)
        } else {
            None
        };
        if let Some(m) = &rj.mimic
            && kind == JointKind::Revolute
        {
            mimics.push((ji, m.clone()));
        }
        joints.push(Joint {
            name: rj.name.clone(),
            kind,
            parent: tree.new_index[tree.link_by_name[rj.parent.as_str()]],
            child: child_index,
            origin: rj.origin,
            axis,
            lower,
            upper,
            velocity_limit: velocity,
            effort_limit: effort,
            q_index,
        });
    }
    Ok(ImportedJoints {
        joints,
        joint_index_of_raw,
        q_joints,
        mimics,
    })
}

/// The rigid-body checks ([`check_rigid_bodies`]), then every problem found so far as
/// one error; returns the total mass, which must be positive.
fn check_bodies(
    links: &mut [Link],
    joints: &[Joint],
    status: &[(bool, bool)],
    repair: bool,
    mut problems: Vec<Problem>,
    repairs: &mut Vec<String>,
    warnings: &mut Vec<String>,
) -> Result<f64, UrdfError> {
    check_rigid_bodies(
        links,
        joints,
        status,
        repair,
        &mut problems,
        repairs,
        warnings,
    );
    if !problems.is_empty() {
        return Err(UrdfError::Invalid(problems));
    }
    let total_mass: f64 = links.iter().map(|l| l.mass).sum();
    if at_most(total_mass, 0.0) {
        return Err(UrdfError::Invalid(vec![Problem::NonPositiveMass {
            link: links[0].name.clone(),
            mass: total_mass,
        }]));
    }
    let placeholder = placeholder_limits(joints);
    if let Some(msg) = placeholder {
        warnings.push(msg);
    }
    Ok(total_mass)
}

/// The six joints of each leg (`[left, right]`, hip yaw to ankle roll), named in the
/// options or detected; each needs positive effort and velocity limits.
fn find_leg_joints(
    opts: &UrdfOptions,
    joints: &[Joint],
    links: &[Link],
) -> Result<[[usize; 6]; 2], UrdfError> {
    let pose0 = zero_poses(links, joints);
    let leg_joints = match &opts.legs {
        Some(names) => explicit_legs(names, joints, links)?,
        None => detect_legs(joints, links, &pose0)?,
    };
    for side in Side::BOTH {
        for &j in &leg_joints[side.index()] {
            let jt = &joints[j];
            if at_most(jt.effort_limit, 0.0) || at_most(jt.velocity_limit, 0.0) {
                return Err(UrdfError::Invalid(vec![Problem::BadLimits {
                    joint: jt.name.clone(),
                    reason: format!(
                        "a leg joint needs positive effort and velocity limits (has {} N m, {} rad/s)",
                        jt.effort_limit, jt.velocity_limit
                    ),
                }]));
            }
        }
    }
    Ok(leg_joints)
}

/// Locks the coupled (mimic) joints of the legs; returns the home value of each locked
/// joint.
fn lock_coupled_joints(
    mimics: &[(usize, RawMimic)],
    joint_names: &HashMap<&str, usize>,
    joint_index_of_raw: &[usize],
    leg_joints: &[[usize; 6]; 2],
    joints: &mut [Joint],
    warnings: &mut Vec<String>,
) -> Result<HashMap<usize, f64>, UrdfError> {
    // Coupled (mimic) joints: the model has none, so a leg joint that mimics another, or
    // is mimicked, is locked at the value that satisfies the coupling with the leader at
    // zero. That keeps straight walking without turning (the leg's other five joints
    // place a flat foot), and makes a plan that needs the joint fail its limit check.
    let mut home_override: HashMap<usize, f64> = HashMap::new();
    let mut other_mimics = 0usize;
    let is_leg = |j: usize| leg_joints.iter().any(|l| l.contains(&j));
    for (follower, m) in mimics {
        let Some(&leader_raw) = joint_names.get(m.leader.as_str()) else {
            return Err(UrdfError::Tree(format!(
                "joint '{}' mimics joint '{}', which does not exist",
                joints[*follower].name, m.leader
            )));
        };
        let leader = joint_index_of_raw[leader_raw];
        if is_leg(*follower) || is_leg(leader) {
            for (j, v) in [(leader, 0.0), (*follower, m.offset)] {
                let jt = &mut joints[j];
                if jt.kind == JointKind::Revolute {
                    if v < jt.lower || v > jt.upper {
                        return Err(UrdfError::Legs(format!(
                            "joint '{}' is coupled (mimic) and would be locked at {v} rad, outside its limits [{}, {}]",
                            jt.name, jt.lower, jt.upper
                        )));
                    }
                    jt.lower = v;
                    jt.upper = v;
                    home_override.insert(j, v);
                }
            }
            warnings.push(format!(
                "leg joint '{}' mimics '{}' (multiplier {}, offset {}); the model has no coupled joints, so both are locked ('{}' at 0 rad, '{}' at {} rad): straight walking without turning is still possible, turning is not",
                joints[*follower].name,
                joints[leader].name,
                m.multiplier,
                m.offset,
                joints[leader].name,
                joints[*follower].name,
                m.offset
            ));
        } else {
            other_mimics += 1;
        }
    }
    if other_mimics > 0 {
        warnings.push(format!(
            "{other_mimics} non-leg joints mimic others (hands, grippers); they are held independently at the home posture"
        ));
    }
    Ok(home_override)
}

/// Moves each foot link's frame to its ankle centre, turned to the base's orientation.
fn reframe_feet(
    leg_joints: &[[usize; 6]; 2],
    joints: &mut [Joint],
    links: &mut [Link],
    boxes: &mut [Vec<RawBox>],
    warnings: &mut Vec<String>,
) -> Result<(), UrdfError> {
    // Re-express each foot frame at its ankle centre with the base's orientation.
    for side in Side::BOTH {
        let lj = leg_joints[side.index()];
        let poses = zero_poses(links, joints);
        let ap = &joints[lj[4]];
        let ar = &joints[lj[5]];
        let ap_axis = poses[ap.child].rotation * ap.axis.into_inner();
        let ar_axis = poses[ar.child].rotation * ar.axis.into_inner();
        let ap_p = poses[ap.child].translation.vector;
        let ar_p = poses[ar.child].translation.vector;
        let centre = match closest_points(&ar_p, &ar_axis, &ap_p, &ap_axis) {
            Some((on_roll, on_pitch)) => {
                if (on_roll - on_pitch).norm() > GEOMETRY_TOL {
                    warnings.push(format!(
                        "{} leg: the ankle pitch and roll axes miss each other by {:.4} m; the ankle centre is taken on the roll axis",
                        side.name(),
                        (on_roll - on_pitch).norm()
                    ));
                }
                on_roll
            }
            None => {
                return Err(UrdfError::Legs(format!(
                    "{} leg: ankle pitch '{}' and ankle roll '{}' have parallel axes",
                    side.name(),
                    ap.name,
                    ar.name
                )));
            }
        };
        let foot = ar.child;
        let foot_pose = poses[foot];
        let delta = foot_pose.inverse_transform_vector(&(centre - ar_p));
        let rot = foot_pose.rotation.inverse();
        let moved = delta.norm() > 1e-12;
        let turned = rot.angle() > 1e-12;
        if moved || turned {
            let x = Isometry3::from_parts(Translation3::from(delta), rot);
            reframe_child(joints, links, boxes, lj[5], &x);
            warnings.push(format!(
                "{} foot link '{}': frame moved {:.4} m along the ankle roll axis to the ankle centre{}; its inertial and child frames were re-expressed (joint motion unchanged)",
                side.name(),
                links[foot].name,
                delta.norm(),
                if turned {
                    format!(" and turned {:.4} rad to the base's orientation", rot.angle())
                } else {
                    String::new()
                }
            ));
        }
    }
    Ok(())
}

/// The leg chains `[left, right]` at the zero posture.
fn leg_geometry(
    leg_joints: &[[usize; 6]; 2],
    links: &[Link],
    joints: &[Joint],
    warnings: &mut Vec<String>,
) -> Result<[LegChain; 2], UrdfError> {
    let poses = zero_poses(links, joints);
    let mut legs = Vec::with_capacity(2);
    for side in Side::BOTH {
        legs.push(leg_chain(
            side,
            leg_joints[side.index()],
            joints,
            &poses,
            warnings,
        )?);
    }
    let legs: [LegChain; 2] = [legs[0].clone(), legs[1].clone()];
    let d = (legs[0].length() - legs[1].length()).abs();
    if d > 1e-3 {
        warnings.push(format!(
            "the legs differ in length by {d:.4} m (left {:.4} m, right {:.4} m)",
            legs[0].length(),
            legs[1].length()
        ));
    }
    Ok(legs)
}

/// The home posture, q order: 0 rad clamped to each joint's limits, or the value a
/// coupled joint is locked at.
fn home_posture(
    q_joints: &[usize],
    joints: &[Joint],
    home_override: &HashMap<usize, f64>,
) -> Vec<f64> {
    q_joints
        .iter()
        .map(|&j| {
            home_override
                .get(&j)
                .copied()
                .unwrap_or_else(|| 0.0_f64.clamp(joints[j].lower, joints[j].upper))
        })
        .collect()
}

/// Mass and inertia checks per rigid body: a link moved by a revolute joint (or the
/// base) together with everything fixed below it. A sensor frame or a point mass fixed to
/// a link is part of that link's body, so what must be physical is the body's composite
/// inertia, not every fixed part's own. Composite about the body's COM, in the frame of
/// its first link: I = sum(R_i I_i R_i^T + m_i (|r_i|^2 E - r_i r_i^T)).
fn check_rigid_bodies(
    links: &mut [Link],
    joints: &[Joint],
    // per link: (a mass was given, a problem was already reported)
    link_status: &[(bool, bool)],
    repair: bool,
    problems: &mut Vec<Problem>,
    repairs: &mut Vec<String>,
    warnings: &mut Vec<String>,
) {
    let n = links.len();
    let mut root = vec![0usize; n];
    let mut in_root = vec![Isometry3::identity(); n];
    for j in joints {
        if j.kind == JointKind::Fixed {
            root[j.child] = root[j.parent];
            in_root[j.child] = in_root[j.parent] * j.origin;
        } else {
            root[j.child] = j.child;
        }
    }
    for b in 0..n {
        if root[b] != b {
            continue;
        }
        let members: Vec<usize> = (0..n).filter(|&i| root[i] == b).collect();
        if members.iter().any(|&i| link_status[i].1) {
            continue; // reported once, for the link itself
        }
        let mass: f64 = members.iter().map(|&i| links[i].mass).sum();
        let named = if members.len() > 1 {
            format!(
                "{} (with fixed {})",
                links[b].name,
                members[1..]
                    .iter()
                    .map(|&i| format!("'{}'", links[i].name))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        } else {
            links[b].name.clone()
        };
        let moving = b != 0;
        if at_most(mass, 0.0) {
            if moving {
                if repair {
                    links[b].mass = REPAIR_MASS;
                    links[b].inertia = Matrix3::identity() * (0.4 * REPAIR_MASS * 0.01 * 0.01);
                    repairs.push(format!(
                        "link '{named}': no mass on a moving body; set to {REPAIR_MASS} kg with a 1 cm sphere's inertia"
                    ));
                } else if members.iter().any(|&i| link_status[i].0) {
                    problems.push(Problem::NonPositiveMass { link: named, mass });
                } else {
                    problems.push(Problem::MissingMass { link: named });
                }
            }
            continue;
        }
        let com: Vector3<f64> = members
            .iter()
            .map(|&i| in_root[i].transform_point(&links[i].com.into()).coords * links[i].mass)
            .sum::<Vector3<f64>>()
            / mass;
        let mut inertia = Matrix3::zeros();
        for &i in &members {
            let r = in_root[i].rotation.to_rotation_matrix();
            let d = in_root[i].transform_point(&links[i].com.into()).coords - com;
            inertia += r.matrix() * links[i].inertia * r.matrix().transpose()
                + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * links[i].mass;
        }
        let e = sorted_eigenvalues(&inertia);
        let bad_pd = at_most(e[0], 0.0);
        let bad_tri = e[0] + e[1] < e[2] * (1.0 - TRIANGLE_REL_TOL);
        if !(bad_pd || bad_tri) {
            if members.len() > 1 {
                for &i in &members {
                    let own = sorted_eigenvalues(&links[i].inertia);
                    if links[i].mass > 0.0 && own[0] + own[1] < own[2] * (1.0 - TRIANGLE_REL_TOL) {
                        warnings.push(format!(
                            "link '{}': its own inertia breaks the triangle inequality ({:.3e} + {:.3e} < {:.3e} kg m^2), but the rigid body {} it is fixed to is physical, so it is accepted",
                            links[i].name, own[0], own[1], own[2], named
                        ));
                    }
                }
            }
            continue;
        }
        if repair {
            // Changing the first link's own tensor by D changes the composite by D.
            let fixed = nearest_valid_inertia(&inertia);
            let f = sorted_eigenvalues(&fixed);
            links[b].inertia += fixed - inertia;
            repairs.push(format!(
                "link '{named}': inertia principal moments {:.3e}, {:.3e}, {:.3e} kg m^2 are not physical; clamped to the nearest valid tensor ({:.3e}, {:.3e}, {:.3e})",
                e[0], e[1], e[2], f[0], f[1], f[2]
            ));
        } else if bad_pd {
            problems.push(Problem::InertiaNotPositiveDefinite {
                link: named,
                principal: e,
            });
        } else {
            problems.push(Problem::InertiaTriangle {
                link: named,
                principal: e,
            });
        }
    }
}

/// Link frame poses in the base frame at q = 0.
fn zero_poses(links: &[Link], joints: &[Joint]) -> Vec<Isometry3<f64>> {
    let mut p = vec![Isometry3::identity(); links.len()];
    for j in joints {
        p[j.child] = p[j.parent] * j.origin;
    }
    p
}

fn placeholder_limits(joints: &[Joint]) -> Option<String> {
    let rev: Vec<&Joint> = joints
        .iter()
        .filter(|j| j.kind == JointKind::Revolute && j.lower > -f64::MAX)
        .collect();
    if rev.len() < 4 {
        return None;
    }
    let f = rev[0];
    let same = rev.iter().all(|j| {
        j.lower == f.lower
            && j.upper == f.upper
            && j.effort_limit == f.effort_limit
            && j.velocity_limit == f.velocity_limit
    });
    same.then(|| {
        format!(
            "all {} revolute joints have the same limits ([{}, {}] rad, {} N m, {} rad/s): these look like placeholders, so limit and torque checks against them mean little",
            rev.len(),
            f.lower,
            f.upper,
            f.effort_limit,
            f.velocity_limit
        )
    })
}

/// Moves joint `ji`'s child frame by `x` (in the old child frame). `x`'s translation must
/// lie along the joint axis so the joint's motion is unchanged.
fn reframe_child(
    joints: &mut [Joint],
    links: &mut [Link],
    boxes: &mut [Vec<RawBox>],
    ji: usize,
    x: &Isometry3<f64>,
) {
    let inv = x.inverse();
    let child = joints[ji].child;
    joints[ji].origin *= x;
    joints[ji].axis = Unit::new_normalize(inv.rotation * joints[ji].axis.into_inner());
    let l = &mut links[child];
    l.com = inv.transform_point(&l.com.into()).coords;
    let r = inv.rotation.to_rotation_matrix();
    l.inertia = r.matrix() * l.inertia * r.matrix().transpose();
    for b in &mut boxes[child] {
        b.origin = inv * b.origin;
    }
    for j in joints.iter_mut() {
        if j.parent == child {
            j.origin = inv * j.origin;
        }
    }
}

/// Number of joints between the base and `link`.
fn depth(links: &[Link], joints: &[Joint], link: usize) -> usize {
    let mut n = 0;
    let mut l = link;
    while let Some(j) = links[l].parent_joint {
        n += 1;
        l = joints[j].parent;
    }
    n
}

/// Joint indices on the path from the base to `link`, base first.
fn path_joints(joints: &[Joint], links: &[Link], link: usize) -> Vec<usize> {
    let mut path = Vec::new();
    let mut l = link;
    while let Some(j) = links[l].parent_joint {
        path.push(j);
        l = joints[j].parent;
    }
    path.reverse();
    path
}

fn names(joints: &[Joint], idx: &[usize]) -> String {
    idx.iter()
        .map(|&j| format!("'{}'", joints[j].name))
        .collect::<Vec<_>>()
        .join(", ")
}

fn detect_legs(
    joints: &[Joint],
    links: &[Link],
    pose0: &[Isometry3<f64>],
) -> Result<[[usize; 6]; 2], UrdfError> {
    let mut feet = [0usize; 2];
    for side in Side::BOTH {
        let lowest = (1..links.len())
            .filter(|&i| side.sign() * pose0[i].translation.vector.y > 1e-4)
            .min_by(|&a, &b| {
                let (za, zb) = (pose0[a].translation.vector.z, pose0[b].translation.vector.z);
                if (za - zb).abs() > 1e-9 {
                    za.total_cmp(&zb)
                } else {
                    // Level links (an ankle pitch and roll pair): the deeper one ends the leg.
                    depth(links, joints, b).cmp(&depth(links, joints, a))
                }
            });
        feet[side.index()] = lowest.ok_or_else(|| {
            UrdfError::Legs(format!(
                "no link lies on the {} side (y {} 0) of base '{}' at q = 0; give legs explicitly",
                side.name(),
                if side == Side::Left { ">" } else { "<" },
                links[0].name
            ))
        })?;
    }
    let paths = [
        path_joints(joints, links, feet[0]),
        path_joints(joints, links, feet[1]),
    ];
    let common = paths[0]
        .iter()
        .zip(&paths[1])
        .take_while(|(a, b)| a == b)
        .count();
    let shared_revolute: Vec<usize> = paths[0][..common]
        .iter()
        .copied()
        .filter(|&j| joints[j].kind == JointKind::Revolute)
        .collect();
    if !shared_revolute.is_empty() {
        return Err(UrdfError::Legs(format!(
            "both legs hang below revolute joint(s) {} of the root '{}'; the root link must be the one the legs branch from (the pelvis): re-root the URDF there",
            names(joints, &shared_revolute),
            links[0].name
        )));
    }
    let mut out = [[0usize; 6]; 2];
    for side in Side::BOTH {
        let rev: Vec<usize> = paths[side.index()][common..]
            .iter()
            .copied()
            .filter(|&j| joints[j].kind == JointKind::Revolute)
            .collect();
        let foot_name = &links[feet[side.index()]].name;
        if rev.len() < 6 {
            return Err(UrdfError::Legs(format!(
                "{} leg: the chain from base '{}' to its lowest link '{}' has {} revolute joint(s) ({}); a leg needs six (hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll)",
                side.name(),
                links[0].name,
                foot_name,
                rev.len(),
                names(joints, &rev)
            )));
        }
        if rev.len() > 6 {
            return Err(UrdfError::Legs(format!(
                "{} leg: the chain from base '{}' to its lowest link '{}' has {} revolute joints ({}); give legs.{} with the six to use",
                side.name(),
                links[0].name,
                foot_name,
                rev.len(),
                names(joints, &rev),
                side.name()
            )));
        }
        let chain: [usize; 6] = rev.try_into().expect("six");
        out[side.index()] = classify(side, chain, joints, pose0)?;
    }
    Ok(out)
}

/// Puts six chain-ordered joints into the canonical slots by their axes at q = 0.
fn classify(
    side: Side,
    chain: [usize; 6],
    joints: &[Joint],
    pose0: &[Isometry3<f64>],
) -> Result<[usize; 6], UrdfError> {
    let axis = |j: usize| pose0[joints[j].child].rotation * joints[j].axis.into_inner();
    let along = |j: usize, c: usize| axis(j)[c].abs(); // c: 0 x, 1 y, 2 z
    let mut hips = [chain[0], chain[1], chain[2]];
    // yaw: the most vertical of the three hip joints
    hips.sort_by(|&a, &b| along(b, 2).total_cmp(&along(a, 2)));
    let yaw = hips[0];
    let (roll, pitch) = if along(hips[1], 0) >= along(hips[2], 0) {
        (hips[1], hips[2])
    } else {
        (hips[2], hips[1])
    };
    let knee = chain[3];
    let (ap, ar) = if along(chain[4], 1) >= along(chain[5], 1) {
        (chain[4], chain[5])
    } else {
        (chain[5], chain[4])
    };
    let slots = [yaw, roll, pitch, knee, ap, ar];
    check_slots(side, slots, joints, pose0)?;
    Ok(slots)
}

fn check_slots(
    side: Side,
    slots: [usize; 6],
    joints: &[Joint],
    pose0: &[Isometry3<f64>],
) -> Result<(), UrdfError> {
    for k in 0..6 {
        let j = slots[k];
        let a = pose0[joints[j].child].rotation * joints[j].axis.into_inner();
        // Accept up to 60 degrees off the canonical axis (NAO's hip yaw-pitch is 45).
        if a.dot(&CANONICAL[k]).abs() < 0.5 {
            return Err(UrdfError::Legs(format!(
                "{} leg: joint '{}' (axis ({:.3}, {:.3}, {:.3}) in the base frame at q = 0) cannot be the {}, whose axis is along {}; give legs explicitly",
                side.name(),
                joints[j].name,
                a.x,
                a.y,
                a.z,
                SLOT_NAMES[k],
                ["x", "y", "z"][CANONICAL[k].iamax()]
            )));
        }
    }
    Ok(())
}

fn explicit_legs(
    names_given: &LegJointNames,
    joints: &[Joint],
    links: &[Link],
) -> Result<[[usize; 6]; 2], UrdfError> {
    let pose0 = zero_poses(links, joints);
    let mut out = [[0usize; 6]; 2];
    for side in Side::BOTH {
        let list = match side {
            Side::Left => &names_given.left,
            Side::Right => &names_given.right,
        };
        if list.len() != 6 {
            return Err(UrdfError::Legs(format!(
                "legs.{} lists {} joint(s); a leg needs six (hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll)",
                side.name(),
                list.len()
            )));
        }
        let mut slots = [0usize; 6];
        for (k, n) in list.iter().enumerate() {
            let j = joints.iter().position(|j| &j.name == n).ok_or_else(|| {
                UrdfError::Legs(format!(
                    "legs.{}[{k}] names joint '{n}', which is not in the URDF",
                    side.name()
                ))
            })?;
            if joints[j].kind != JointKind::Revolute {
                return Err(UrdfError::Legs(format!(
                    "legs.{}[{k}]: joint '{n}' is fixed; leg joints must be revolute",
                    side.name()
                )));
            }
            if slots[..k].contains(&j) {
                return Err(UrdfError::Legs(format!(
                    "legs.{} names joint '{n}' twice",
                    side.name()
                )));
            }
            slots[k] = j;
        }
        // One chain from the base: between consecutive leg joints and above the first,
        // only fixed joints.
        let mut chain = slots;
        chain.sort_unstable();
        let mut above = 0usize; // the link the next leg joint must hang from
        for &j in &chain {
            let mut l = joints[j].parent;
            while l != above {
                let Some(pj) = links[l].parent_joint else {
                    return Err(UrdfError::Legs(format!(
                        "legs.{}: joint '{}' is not below the previous leg joint; the six must form one chain from the base",
                        side.name(),
                        joints[j].name
                    )));
                };
                if joints[pj].kind == JointKind::Revolute {
                    return Err(UrdfError::Legs(format!(
                        "legs.{}: revolute joint '{}' lies between leg joints (or between the base and the leg); it must be one of the six",
                        side.name(),
                        joints[pj].name
                    )));
                }
                l = joints[pj].parent;
            }
            above = joints[j].child;
        }
        check_slots(side, slots, joints, &pose0)?;
        out[side.index()] = slots;
    }
    if out[0].iter().any(|j| out[1].contains(j)) {
        return Err(UrdfError::Legs(
            "legs.left and legs.right share a joint".into(),
        ));
    }
    let yl = pose0[joints[out[0][5]].child].translation.vector.y;
    let yr = pose0[joints[out[1][5]].child].translation.vector.y;
    if yl <= yr {
        return Err(UrdfError::Legs(format!(
            "legs.left ends at y = {yl:.4} m, not left of legs.right (y = {yr:.4} m); left is +y"
        )));
    }
    Ok(out)
}

fn leg_chain(
    side: Side,
    slots: [usize; 6],
    joints: &[Joint],
    poses: &[Isometry3<f64>],
    warnings: &mut Vec<String>,
) -> Result<LegChain, UrdfError> {
    let axis = |j: usize| poses[joints[j].child].rotation * joints[j].axis.into_inner();
    let point = |j: usize| poses[joints[j].child].translation.vector;
    let mut axis_sign = [1.0; 6];
    let mut tilted = Vec::new();
    for k in 0..6 {
        let a = axis(slots[k]);
        let c = a.dot(&CANONICAL[k]);
        axis_sign[k] = if c >= 0.0 { 1.0 } else { -1.0 };
        if c.abs() < 1.0 - 1e-9 {
            tilted.push(format!(
                "'{}' ({} axis {:.1} deg off the canonical)",
                joints[slots[k]].name,
                SLOT_NAMES[k],
                c.abs().clamp(-1.0, 1.0).acos().to_degrees()
            ));
        }
    }
    let [yaw, roll, pitch, knee, ap, _ar] = slots;
    let hip = match closest_points(&point(roll), &axis(roll), &point(pitch), &axis(pitch)) {
        Some((a, b)) => (a + b) * 0.5,
        None => point(pitch),
    };
    let foot_link = joints[slots[5]].child;
    let ankle = poses[foot_link].translation.vector;
    let thigh = point_line_distance(&hip, &point(knee), &axis(knee));
    let shank = point_line_distance(&ankle, &point(knee), &axis(knee));
    if at_most(thigh, 1e-4) || at_most(shank, 1e-4) {
        return Err(UrdfError::Legs(format!(
            "{} leg: thigh {thigh:.4} m or shank {shank:.4} m is degenerate (knee '{}')",
            side.name(),
            joints[knee].name
        )));
    }
    // Canonical knee bend must be possible: q_model = sign * bend with bend > 0.
    let kj = &joints[knee];
    let max_bend = if axis_sign[3] > 0.0 {
        kj.upper
    } else {
        -kj.lower
    };
    if at_most(max_bend, 0.0) {
        return Err(UrdfError::Legs(format!(
            "{} leg: knee '{}' cannot bend forward: its limits [{}, {}] rad with the axis {} the canonical +y allow no positive bend",
            side.name(),
            kj.name,
            kj.lower,
            kj.upper,
            if axis_sign[3] > 0.0 {
                "along"
            } else {
                "against"
            }
        )));
    }
    let in_order = {
        let mut s = slots;
        s.sort_unstable();
        s == slots
    };
    let hip_to_ankle = ankle - hip;
    // The hip centre's offset from the yaw axis: zero within the geometry tolerance,
    // else followed by the analytic IK up to `MAX_HIP_YAW_OFFSET_SHARE` of the leg.
    let hip_yaw_offset = {
        let off = point_line_offset(&hip, &point(yaw), &axis(yaw));
        if off.norm() < GEOMETRY_TOL {
            Vector3::zeros()
        } else {
            off
        }
    };
    let yaw_offset = hip_yaw_offset.norm();
    let max_yaw_offset = MAX_HIP_YAW_OFFSET_SHARE * (thigh + shank);
    let roll_pitch_gap =
        match closest_points(&point(roll), &axis(roll), &point(pitch), &axis(pitch)) {
            Some((a, b)) => (a - b).norm(),
            None => f64::INFINITY,
        };
    let ankle_gap = point_line_distance(&ankle, &point(ap), &axis(ap));
    let foot_upright = poses[foot_link].rotation.angle() < 1e-9;
    let straight = hip_to_ankle.xy().norm() < GEOMETRY_TOL
        && (hip_to_ankle.norm() - thigh - shank).abs() < GEOMETRY_TOL;
    let analytic_ik = tilted.is_empty()
        && in_order
        && yaw_offset <= max_yaw_offset
        && roll_pitch_gap < GEOMETRY_TOL
        && ankle_gap < GEOMETRY_TOL
        && foot_upright
        && straight;
    if analytic_ik && yaw_offset > 0.0 {
        warnings.push(format!(
            "{} leg: the hip yaw axis is {yaw_offset:.2e} m from the hip centre, which turns about it with the yaw; the analytic IK follows it",
            side.name()
        ));
    }
    if !analytic_ik {
        let mut why = Vec::new();
        if !tilted.is_empty() {
            why.push(format!("tilted axes: {}", tilted.join(", ")));
        }
        if !in_order {
            why.push("the joints are not in the order yaw, roll, pitch, knee, ankle pitch, ankle roll along the chain".into());
        }
        if yaw_offset > max_yaw_offset || roll_pitch_gap >= GEOMETRY_TOL {
            why.push(format!(
                "the hip axes do not meet in one point (yaw axis {yaw_offset:.2e} m from the hip centre, at most {max_yaw_offset:.2e} m; roll and pitch axes {roll_pitch_gap:.2e} m apart)"
            ));
        }
        if ankle_gap >= GEOMETRY_TOL {
            why.push(format!(
                "the ankle axes miss each other by {ankle_gap:.2e} m"
            ));
        }
        if !straight {
            why.push(format!(
                "the leg at q = 0 is not a straight vertical line (hip to ankle ({:.4}, {:.4}, {:.4}) m, thigh + shank {:.4} m)",
                hip_to_ankle.x,
                hip_to_ankle.y,
                hip_to_ankle.z,
                thigh + shank
            ));
        }
        warnings.push(format!(
            "{} leg uses the numeric IK: {}",
            side.name(),
            why.join("; ")
        ));
    }
    Ok(LegChain {
        side,
        joints: slots,
        q_indices: slots.map(|j| joints[j].q_index.expect("leg joints are revolute")),
        axis_sign,
        foot_link,
        hip_in_base: hip,
        hip_yaw_offset,
        thigh,
        shank,
        analytic_ik,
    })
}

/// Sole and box found on one foot, in the foot frame.
struct FootFound {
    sole: Option<(String, Vector3<f64>)>,
    bx: Option<(String, RawBox)>,
}

fn find_foot(
    foot_link: usize,
    joints: &[Joint],
    links: &[Link],
    boxes: &[Vec<RawBox>],
) -> FootFound {
    // The foot link and everything fixed below it, with poses in the foot frame.
    let mut found = FootFound {
        sole: None,
        bx: None,
    };
    let mut stack = vec![(foot_link, Isometry3::identity())];
    let mut lowest_box = f64::INFINITY;
    while let Some((l, pose)) = stack.pop() {
        if l != foot_link && found.sole.is_none() && links[l].name.to_lowercase().contains("sole") {
            found.sole = Some((links[l].name.clone(), pose.translation.vector));
        }
        for b in &boxes[l] {
            let origin = pose * b.origin;
            let bottom = origin.translation.vector.z - b.size.z / 2.0;
            if bottom < lowest_box {
                lowest_box = bottom;
                found.bx = Some((
                    links[l].name.clone(),
                    RawBox {
                        origin,
                        size: b.size,
                    },
                ));
            }
        }
        for j in joints
            .iter()
            .filter(|j| j.parent == l && j.kind == JointKind::Fixed)
        {
            stack.push((j.child, pose * j.origin));
        }
    }
    found
}

fn foot_geometry(
    legs: &[LegChain; 2],
    joints: &[Joint],
    links: &[Link],
    boxes: &[Vec<RawBox>],
    given: &FootOptions,
    warnings: &mut Vec<String>,
) -> Result<FootGeometry, UrdfError> {
    let left = find_foot(legs[0].foot_link, joints, links, boxes);
    let right = find_foot(legs[1].foot_link, joints, links, boxes);
    let (mut depth, mut length, mut width, mut offset) = (None, None, None, None);
    if let Some((n, b)) = &left.bx {
        depth = Some(-(b.origin.translation.vector.z - b.size.z / 2.0));
        length = Some(b.size.x);
        width = Some(b.size.y);
        offset = Some(b.origin.translation.vector.x);
        if b.origin.rotation.angle() > 1e-6 {
            warnings.push(format!(
                "foot collision box on '{n}' is rotated; its size is read in the foot frame's axes"
            ));
        }
    }
    if let Some((n, p)) = &left.sole {
        // A sole frame is the more deliberate statement of where the sole is.
        depth = Some(-p.z);
        offset = Some(p.x);
        if p.y.abs() > 1e-3 {
            warnings.push(format!(
                "sole link '{n}' is {:.4} m to the side of the ankle; the lateral offset is ignored",
                p.y
            ));
        }
        if let Some((rn, rp)) = &right.sole
            && (rp.z - p.z).abs() > 1e-6
        {
            warnings.push(format!(
                "sole links '{n}' and '{rn}' sit at different depths ({:.4} m, {:.4} m); using the left",
                -p.z, -rp.z
            ));
        }
    }
    depth = given.sole_depth.or(depth);
    length = given.length.or(length);
    width = given.width.or(width);
    offset = given.center_offset_x.or(offset);
    let mut missing = Vec::new();
    if depth.is_none() {
        missing.push("sole_depth");
    }
    if length.is_none() {
        missing.push("length");
    }
    if width.is_none() {
        missing.push("width");
    }
    if !missing.is_empty() {
        return Err(UrdfError::Foot(format!(
            "{} not known: the URDF has {} and no collision box on foot link '{}' or its fixed children; give foot.{}",
            missing.join(", "),
            if left.sole.is_some() {
                "a sole link (which gives only the depth)".to_string()
            } else {
                format!(
                    "no fixed child link named '*sole*' below '{}'",
                    links[legs[0].foot_link].name
                )
            },
            links[legs[0].foot_link].name,
            missing.join(", foot.")
        )));
    }
    let foot = FootGeometry {
        sole_depth: depth.unwrap_or_default(),
        length: length.unwrap_or_default(),
        width: width.unwrap_or_default(),
        center_offset_x: offset.unwrap_or(0.0),
    };
    for (n, v) in [
        ("sole_depth", foot.sole_depth),
        ("length", foot.length),
        ("width", foot.width),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(UrdfError::Foot(format!(
                "foot.{n} = {v} m must be positive (the sole lies below the ankle)"
            )));
        }
    }
    if !foot.center_offset_x.is_finite() || foot.center_offset_x.abs() >= foot.length / 2.0 {
        return Err(UrdfError::Foot(format!(
            "foot.center_offset_x = {} m puts the point below the ankle off a {} m sole",
            foot.center_offset_x, foot.length
        )));
    }
    Ok(foot)
}

#[cfg(test)]
#[path = "urdf_tests.rs"]
pub(crate) mod tests;

#[cfg(test)]
#[path = "urdf_plan_tests.rs"]
mod plan_tests;
