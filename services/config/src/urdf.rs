//! A URDF as a robot description (docs/robots.md): the serial chain from
//! the root link to a tip link becomes a [`RobotFile`] in the `frames`
//! convention (each joint's URDF origin and axis). Parsed by `urdf-rs`; what
//! that crate lets through silently is checked here:
//!
//! * a missing `<inertial>` reads as mass 0, and a missing `<limit>` as all
//!   zeros: a moving link without mass, a chain joint without limits are
//!   refused, naming the link or joint;
//! * links joined by `fixed` joints, and every movable joint off the chain
//!   (locked at 0 or at `locked`'s value), are merged into the link they hang
//!   from: one rigid body, its inertia moved to the link's frame (as
//!   Pinocchio's reduced models do);
//! * what a URDF cannot say (rotor inertia, encoders, a missing torque limit)
//!   comes from an overlay, keyed by joint name ([`Overlay`]).

use std::collections::{BTreeMap, HashMap};

use nalgebra::{Matrix3, Vector3};
use nm_dynamics::JointFrame;
use serde::Deserialize;

use crate::robot::{Convention, JointKind, LinkFile, RobotError, RobotFile};

/// Which part of the URDF is the arm.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ChainSpec {
    /// The chain's last link.
    pub tip: String,
    /// Its first (fixed to the ground); None: the URDF's root link.
    pub root: Option<String>,
    /// Movable joints off the chain locked at these values (rad or m; 0 if not named).
    pub locked: BTreeMap<String, f64>,
}

/// What a URDF cannot say, per joint (by its URDF name), from a TOML file
/// beside it (`<name>.overlay.toml`):
///
/// ```toml
/// name = "ur5"                # the robot's short name (default: the URDF's)
/// [joint.shoulder_pan_joint]
/// armature = 0.1              # rotor inertia reflected to the joint
/// encoder_counts_per_rev = 4096
/// effort_limit = 150.0        # where <limit effort> is 0 or missing
/// ```
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overlay {
    pub name: Option<String>,
    pub description: Option<String>,
    pub gravity: Option<[f64; 3]>,
    #[serde(default)]
    pub joint: BTreeMap<String, JointOverlay>,
}

/// One joint's [`Overlay`]: each key replaces or completes the URDF's.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointOverlay {
    pub armature: Option<f64>,
    pub viscous: Option<f64>,
    pub coulomb: Option<f64>,
    pub coulomb_eps: Option<f64>,
    pub position_limits: Option<[f64; 2]>,
    pub velocity_limit: Option<f64>,
    pub effort_limit: Option<f64>,
    pub encoder_counts_per_rev: Option<f64>,
    pub encoder_resolution: Option<f64>,
}

impl Overlay {
    /// Parse an overlay's text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, RobotError> {
        toml::from_str(text).map_err(|e| RobotError {
            file: file.to_string(),
            link: None,
            message: e.to_string().trim_end().replace('\n', "\n  "),
        })
    }
}

/// A rigid transform: rotation and origin of a frame in its parent's.
#[derive(Debug, Clone, Copy)]
struct Pose {
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

impl Pose {
    const IDENTITY: Pose =
        Pose { r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), p: Vector3::new(0.0, 0.0, 0.0) };

    fn of(o: &urdf_rs::Pose) -> Self {
        let f = JointFrame { xyz: o.xyz.0, rpy: o.rpy.0, axis: [0.0, 0.0, 1.0] };
        Pose { r: f.rotation(), p: Vector3::from(o.xyz.0) }
    }

    fn then(&self, b: &Pose) -> Pose {
        Pose { r: self.r * b.r, p: self.p + self.r * b.p }
    }
}

/// Roll, pitch, yaw of `r` = Rz(yaw) Ry(pitch) Rx(roll) (URDF's order).
fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    if r[(2, 0)].abs() < 1.0 - 1e-12 {
        [r[(2, 1)].atan2(r[(2, 2)]), pitch, r[(1, 0)].atan2(r[(0, 0)])]
    } else {
        // Gimbal lock: roll and yaw share one axis; put it all in yaw.
        [0.0, pitch, (-r[(0, 1)]).atan2(r[(1, 1)])]
    }
}

/// A rigid body being gathered: mass, first moment (m c) and the inertia
/// about the frame's origin, all in one link's frame.
#[derive(Debug, Clone, Copy)]
struct Body {
    mass: f64,
    moment: Vector3<f64>,
    inertia_o: Matrix3<f64>,
}

impl Body {
    const EMPTY: Body = Body {
        mass: 0.0,
        moment: Vector3::new(0.0, 0.0, 0.0),
        inertia_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// Add a body of mass `m`, centre `c` and inertia `ic` about its centre (this frame's axes).
    fn add(&mut self, m: f64, c: Vector3<f64>, ic: Matrix3<f64>) {
        self.mass += m;
        self.moment += c * m;
        self.inertia_o += ic + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * m;
    }

    /// Centre of mass and the inertia about it.
    fn about_centre(&self) -> (Vector3<f64>, Matrix3<f64>) {
        let c = self.moment / self.mass;
        (c, self.inertia_o - (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * self.mass)
    }
}

fn movable(t: &urdf_rs::JointType) -> bool {
    matches!(t, urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous | urdf_rs::JointType::Prismatic)
}

fn type_name(t: &urdf_rs::JointType) -> &'static str {
    use urdf_rs::JointType::*;
    match t {
        Revolute => "revolute",
        Continuous => "continuous",
        Prismatic => "prismatic",
        Fixed => "fixed",
        Floating => "floating",
        Planar => "planar",
        Spherical => "spherical",
    }
}

/// The pose of a joint's child in its parent at joint value `q` (0 for fixed).
fn joint_pose(j: &urdf_rs::Joint, q: f64) -> Pose {
    let origin = Pose::of(&j.origin);
    let axis = Vector3::from(j.axis.xyz.0);
    let motion = match j.joint_type {
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous if q != 0.0 && axis.norm() > 0.0 => Pose {
            r: nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), q).into_inner(),
            p: Vector3::zeros(),
        },
        urdf_rs::JointType::Prismatic if axis.norm() > 0.0 => Pose { r: Matrix3::identity(), p: axis.normalize() * q },
        _ => Pose::IDENTITY,
    };
    origin.then(&motion)
}

/// The serial chain `spec` picks out of the URDF `text` (`file` names it in
/// errors), completed by `overlay` (`overlay_file` names it).
pub fn robot(
    text: &str,
    file: &str,
    spec: &ChainSpec,
    overlay: &Overlay,
    overlay_file: &str,
) -> Result<RobotFile, RobotError> {
    let fail = |message: String| RobotError { file: file.to_string(), link: None, message };
    let urdf =
        urdf_rs::read_from_string(text).map_err(|e| fail(format!("not a URDF the parser (urdf-rs) reads: {e}")))?;
    let links: HashMap<&str, &urdf_rs::Link> = urdf.links.iter().map(|l| (l.name.as_str(), l)).collect();
    // Each link's joint from its parent; a link with two is a closed loop.
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &urdf.joints {
        for (end, name) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains_key(name.as_str()) {
                return Err(fail(format!("joint {:?}: its {end} link {name:?} is not in the file", j.name)));
            }
        }
        if let Some(other) = parent_joint.insert(j.child.link.as_str(), j) {
            return Err(fail(format!(
                "link {:?} is the child of joints {:?} and {:?}: a closed loop, which a serial chain cannot be",
                j.child.link, other.name, j.name
            )));
        }
    }
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &urdf.joints {
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    if !links.contains_key(spec.tip.as_str()) {
        return Err(fail(format!("no link {:?} (the tip) in the file", spec.tip)));
    }
    // From the tip up to the root: the chain's joints, root first.
    let mut path = vec![];
    let mut at = spec.tip.as_str();
    while Some(at) != spec.root.as_deref() {
        let Some(j) = parent_joint.get(at) else {
            if let Some(root) = &spec.root {
                return Err(fail(format!("the tip {:?} is not a descendant of the root {root:?}", spec.tip)));
            }
            break;
        };
        if path.len() > urdf.joints.len() {
            return Err(fail(format!("link {at:?}: its parents loop back to it (a closed loop)")));
        }
        path.push(*j);
        at = j.parent.link.as_str();
    }
    path.reverse();
    let root = at;
    let on_path: std::collections::HashSet<&str> = path.iter().map(|j| j.name.as_str()).collect();
    for j in &path {
        if !movable(&j.joint_type) && j.joint_type != urdf_rs::JointType::Fixed {
            return Err(fail(format!(
                "joint {:?} on the chain from {root:?} to {:?} is {}: only revolute, continuous, prismatic and fixed joints can be",
                j.name,
                spec.tip,
                type_name(&j.joint_type)
            )));
        }
        if j.mimic.is_some() && movable(&j.joint_type) {
            return Err(fail(format!(
                "joint {:?} on the chain is a mimic joint (it follows {:?}): each joint of the chain must have its own controller",
                j.name,
                j.mimic.as_ref().map(|m| m.joint.as_str()).unwrap_or("?")
            )));
        }
    }
    for name in spec.locked.keys() {
        if on_path.contains(name.as_str()) {
            return Err(fail(format!("joint {name:?} is locked ([run] locked) but on the chain to {:?}", spec.tip)));
        }
        if !urdf.joints.iter().any(|j| &j.name == name) {
            return Err(fail(format!("no joint {name:?} ([run] locked) in the file")));
        }
    }
    for name in overlay.joint.keys() {
        if !path.iter().any(|j| &j.name == name && movable(&j.joint_type)) {
            return Err(RobotError {
                file: overlay_file.to_string(),
                link: None,
                message: format!(
                    "[joint.{name}]: no such joint on the chain from {root:?} to {:?} of {file}",
                    spec.tip
                ),
            });
        }
    }
    // The bodies: everything rigidly attached to a chain link (fixed
    // joints, and off-chain joints locked), in that link's frame.
    let gather = |start: &str, body: &mut Body| -> Result<(), RobotError> {
        let mut stack = vec![(start, Pose::IDENTITY)];
        while let Some((name, pose)) = stack.pop() {
            let link = links[name];
            let i = &link.inertial;
            let inertia = Matrix3::new(
                i.inertia.ixx,
                i.inertia.ixy,
                i.inertia.ixz,
                i.inertia.ixy,
                i.inertia.iyy,
                i.inertia.iyz,
                i.inertia.ixz,
                i.inertia.iyz,
                i.inertia.izz,
            );
            if i.mass.value < 0.0 || !i.mass.value.is_finite() {
                return Err(fail(format!("link {name:?}: mass {} (it must be positive)", i.mass.value)));
            }
            if i.mass.value > 0.0 {
                let eig = inertia.symmetric_eigenvalues();
                if eig.min().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                    return Err(fail(format!(
                        "link {name:?}: its <inertia> is not positive definite (principal moments {:?})",
                        eig.as_slice()
                    )));
                }
                let at = pose.then(&Pose::of(&i.origin));
                body.add(i.mass.value, at.p, at.r * inertia * at.r.transpose());
            }
            for j in children.get(name).into_iter().flatten() {
                // The next chain joint starts the next body; everything else
                // is rigid here (a fixed joint moves by nothing, a locked one
                // by its value: `locked` never names a chain joint).
                if on_path.contains(j.name.as_str()) && movable(&j.joint_type) {
                    continue;
                }
                let q = spec.locked.get(&j.name).copied().unwrap_or(0.0);
                stack.push((j.child.link.as_str(), pose.then(&joint_pose(j, q))));
            }
        }
        Ok(())
    };
    // The chain: each movable joint's origin in the previous chain link's
    // frame (fixed joints between composed in), its body, its limits.
    let mut out = vec![];
    let mut since = Pose::IDENTITY;
    for j in &path {
        if !movable(&j.joint_type) {
            since = since.then(&Pose::of(&j.origin));
            continue;
        }
        let origin = since.then(&Pose::of(&j.origin));
        since = Pose::IDENTITY;
        let child = j.child.link.as_str();
        let own = &links[child].inertial;
        if own.mass.value == 0.0 {
            return Err(fail(format!(
                "link {child:?} (moved by joint {:?}) has no <inertial>, or a zero mass: the parser (urdf-rs) reads a missing \
                 <inertial> as mass 0, which would make the joint massless; give the link its <inertial>",
                j.name
            )));
        }
        let mut body = Body::EMPTY;
        gather(child, &mut body)?;
        let (com, ic) = body.about_centre();
        out.push(chain_link(j, origin, body.mass, com, ic, overlay.joint.get(&j.name), file, overlay_file)?);
    }
    if out.is_empty() {
        return Err(fail(format!("no movable joint between {root:?} and the tip {:?}", spec.tip)));
    }
    let robot = RobotFile {
        name: overlay.name.clone().unwrap_or_else(|| urdf.name.clone()),
        description: overlay
            .description
            .clone()
            .unwrap_or_else(|| format!("{}: {} joints, {root} to {}", urdf.name, out.len(), spec.tip)),
        source: format!("{file} (URDF, the chain from {root:?} to {:?})", spec.tip),
        synthetic: false,
        convention: Convention::Frames,
        gravity: overlay.gravity.unwrap_or([0.0, 0.0, -9.81]),
        link: out,
    };
    robot.validate(file)?;
    Ok(robot)
}

/// One chain joint and its link as a [`LinkFile`].
#[allow(clippy::too_many_arguments)]
fn chain_link(
    j: &urdf_rs::Joint,
    origin: Pose,
    mass: f64,
    com: Vector3<f64>,
    ic: Matrix3<f64>,
    overlay: Option<&JointOverlay>,
    file: &str,
    overlay_file: &str,
) -> Result<LinkFile, RobotError> {
    let o = overlay.cloned().unwrap_or_default();
    let fail = |message: String| RobotError { file: file.to_string(), link: None, message };
    let limit = &j.limit;
    let continuous = j.joint_type == urdf_rs::JointType::Continuous;
    if !continuous && *limit == urdf_rs::JointLimit::default() && o.position_limits.is_none() {
        return Err(fail(format!(
            "joint {:?} has no <limit> (or one of zeros): a {} joint on the chain needs lower, upper, effort and velocity",
            j.name,
            type_name(&j.joint_type)
        )));
    }
    let position_limits = o.position_limits.unwrap_or(if continuous {
        [f64::NEG_INFINITY, f64::INFINITY]
    } else {
        [limit.lower, limit.upper]
    });
    if position_limits[0].partial_cmp(&position_limits[1]) != Some(std::cmp::Ordering::Less) {
        return Err(fail(format!(
            "joint {:?}: <limit lower={} upper={}> leaves no range; give position_limits in {overlay_file}",
            j.name, position_limits[0], position_limits[1]
        )));
    }
    let positive = |urdf: f64, over: Option<f64>, what: &str, key: &str| -> Result<f64, RobotError> {
        match over {
            Some(v) => Ok(v),
            None if urdf > 0.0 && urdf.is_finite() => Ok(urdf),
            None => Err(fail(format!(
                "joint {:?}: <limit {what}> is {urdf} (0 or missing); give {key} in [joint.{}] of {overlay_file}",
                j.name, j.name
            ))),
        }
    };
    let effort_limit = positive(limit.effort, o.effort_limit, "effort", "effort_limit")?;
    let velocity_limit = positive(limit.velocity, o.velocity_limit, "velocity", "velocity_limit")?;
    let dynamics = j.dynamics.clone().unwrap_or_default();
    Ok(LinkFile {
        name: j.name.clone(),
        joint: if j.joint_type == urdf_rs::JointType::Prismatic { JointKind::Prismatic } else { JointKind::Revolute },
        alpha: 0.0,
        a: 0.0,
        theta: 0.0,
        d: 0.0,
        mass,
        com: com.into(),
        inertia: [ic[(0, 0)], ic[(1, 1)], ic[(2, 2)]],
        inertia_products: [ic[(0, 1)], ic[(0, 2)], ic[(1, 2)]],
        armature: o.armature.unwrap_or(0.0),
        viscous: o.viscous.unwrap_or(dynamics.damping),
        coulomb: o.coulomb.unwrap_or(dynamics.friction),
        coulomb_eps: o.coulomb_eps.unwrap_or(0.01),
        position_limits,
        velocity_limit,
        effort_limit,
        encoder_counts_per_rev: o.encoder_counts_per_rev,
        encoder_resolution: o.encoder_resolution,
        origin_xyz: Some(origin.p.into()),
        origin_rpy: Some(rpy(&origin.r)),
        axis: Some(j.axis.xyz.0),
    })
}
