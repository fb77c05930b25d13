//! Robot description files: a serial chain in TOML, one `[[link]]` per joint,
//! placed by Denavit–Hartenberg parameters or by each joint's frame (the
//! `frames` convention, what a URDF gives: see [`crate::urdf`]). A user with
//! another arm writes a new file, or brings its URDF, not code. Parsing is pure; the
//! caller reads the file. Every error names the file and the link.

use serde::{Deserialize, Serialize};

use nm_dynamics::{ChainError, DhConvention, JointFrame, JointType, LinkSpec, SerialChain};

/// Which Denavit–Hartenberg convention the `[[link]]` parameters follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Convention {
    /// Khalil–Kleinfinger / Craig: T = Rx(alpha) Tx(a) Rz(theta) Tz(d).
    ModifiedDh,
    /// T = Rz(theta) Tz(d) Tx(a) Rx(alpha).
    StandardDh,
    /// Each link's `origin_xyz`, `origin_rpy` and `axis`, as a URDF joint's
    /// (the DH keys unused; centre of mass and inertia in the joint's frame).
    Frames,
}

/// The joint that moves a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// One `[[link]]`: geometry, inertia, drive and limits, SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkFile {
    pub name: String,
    pub joint: JointKind,
    #[serde(default)]
    pub alpha: f64,
    #[serde(default)]
    pub a: f64,
    /// Joint-angle offset (revolute: theta = theta + q).
    #[serde(default)]
    pub theta: f64,
    /// Joint-offset along z (prismatic: d = d + q).
    #[serde(default)]
    pub d: f64,
    pub mass: f64,
    /// Centre of mass in the link's DH frame, m.
    pub com: [f64; 3],
    /// Ixx, Iyy, Izz about the centre of mass, link-frame axes, kg m².
    pub inertia: [f64; 3],
    /// Ixy, Ixz, Iyz (default 0).
    #[serde(default)]
    pub inertia_products: [f64; 3],
    /// Rotor inertia reflected to the joint, added to M_jj.
    #[serde(default)]
    pub armature: f64,
    /// Viscous friction, N m s/rad (N s/m).
    #[serde(default)]
    pub viscous: f64,
    /// Coulomb friction level, smoothed as coulomb * tanh(dq / coulomb_eps).
    #[serde(default)]
    pub coulomb: f64,
    #[serde(default = "default_eps")]
    pub coulomb_eps: f64,
    /// [min, max] position, rad or m.
    pub position_limits: [f64; 2],
    /// |dq| limit, rad/s or m/s.
    pub velocity_limit: f64,
    /// |tau| limit of the actuator, N m or N: the controller's bound and the gateway's clamp.
    pub effort_limit: f64,
    /// Encoder counts per revolution (revolute joints), or…
    #[serde(default)]
    pub encoder_counts_per_rev: Option<f64>,
    /// …position per count (rad or m). Neither: positions are read exactly.
    #[serde(default)]
    pub encoder_resolution: Option<f64>,
    /// `frames` convention: the joint's frame in the previous link's (m; rad,
    /// R = Rz(yaw) Ry(pitch) Rx(roll)), and its axis in its own frame
    /// (default z).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_xyz: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_rpy: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<[f64; 3]>,
}

fn default_eps() -> f64 {
    0.01
}

/// A whole robot description file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// Short name: it keys the published figures ("two_dof", "pa10", "anat").
    pub name: String,
    pub description: String,
    /// Where the numbers come from.
    pub source: String,
    /// True when the parameters are our own invention (no published masses).
    #[serde(default)]
    pub synthetic: bool,
    pub convention: Convention,
    /// Gravity in the base frame, m/s².
    pub gravity: [f64; 3],
    pub link: Vec<LinkFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: String,
    description: String,
    source: String,
    #[serde(default)]
    synthetic: bool,
    convention: Convention,
    gravity: [f64; 3],
    link: Vec<toml::Table>,
}

/// A robot file that cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotError {
    pub file: String,
    /// 1-based index and name of the link concerned, if any.
    pub link: Option<(usize, String)>,
    pub message: String,
}

impl core::fmt::Display for RobotError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: ", self.file)?;
        if let Some((i, name)) = &self.link {
            write!(f, "link {i} ({name:?}): ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for RobotError {}

fn toml_message(e: &toml::de::Error) -> String {
    e.to_string().trim_end().replace('\n', "\n  ")
}

impl RobotFile {
    /// Parse and check a robot file's text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, RobotError> {
        let fail = |link, message| RobotError { file: file.to_string(), link, message };
        let raw: RawRobot = toml::from_str(text).map_err(|e| fail(None, toml_message(&e)))?;
        let mut links = Vec::with_capacity(raw.link.len());
        for (i, table) in raw.link.into_iter().enumerate() {
            let name = table.get("name").and_then(|v| v.as_str()).unwrap_or("?").to_string();
            let link = LinkFile::deserialize(table).map_err(|e| fail(Some((i + 1, name)), toml_message(&e)))?;
            links.push(link);
        }
        let robot = RobotFile {
            name: raw.name,
            description: raw.description,
            source: raw.source,
            synthetic: raw.synthetic,
            convention: raw.convention,
            gravity: raw.gravity,
            link: links,
        };
        robot.validate(file)?;
        Ok(robot)
    }

    /// Check everything a chain needs, and the encoder settings.
    pub fn validate(&self, file: &str) -> Result<(), RobotError> {
        self.chain().map_err(|e| match e {
            ChainError::Link { index, name, problem } => {
                RobotError { file: file.into(), link: Some((index + 1, name)), message: problem }
            }
            other => RobotError { file: file.into(), link: None, message: other.to_string() },
        })?;
        for (i, l) in self.link.iter().enumerate() {
            let bad = |v: Option<f64>| v.is_some_and(|v| !(v > 0.0 && v.is_finite()));
            let problem = if l.encoder_counts_per_rev.is_some() && l.encoder_resolution.is_some() {
                Some("give encoder_counts_per_rev or encoder_resolution, not both")
            } else if bad(l.encoder_counts_per_rev) || bad(l.encoder_resolution) {
                Some("encoder settings must be positive and finite")
            } else {
                None
            };
            if let Some(p) = problem {
                return Err(RobotError { file: file.into(), link: Some((i + 1, l.name.clone())), message: p.into() });
            }
        }
        Ok(())
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.link.len()
    }

    /// Actuator limit per joint.
    pub fn effort_limits(&self) -> Vec<f64> {
        self.link.iter().map(|l| l.effort_limit).collect()
    }

    /// Encoder resolution per joint (position per count), None = exact reading.
    pub fn encoder_resolutions(&self) -> Vec<Option<f64>> {
        self.link
            .iter()
            .map(|l| l.encoder_resolution.or(l.encoder_counts_per_rev.map(|c| 2.0 * core::f64::consts::PI / c)))
            .collect()
    }

    /// The dynamics model of this robot.
    pub fn chain(&self) -> Result<SerialChain, ChainError> {
        let convention = match self.convention {
            Convention::ModifiedDh => DhConvention::Modified,
            Convention::StandardDh => DhConvention::Standard,
            Convention::Frames => DhConvention::Frames,
        };
        let links = self.link.iter().map(|l| l.spec(convention == DhConvention::Frames)).collect();
        SerialChain::new(links, convention, self.gravity)
    }
}

impl LinkFile {
    fn spec(&self, frames: bool) -> LinkSpec {
        let [ixx, iyy, izz] = self.inertia;
        let [ixy, ixz, iyz] = self.inertia_products;
        LinkSpec {
            name: self.name.clone(),
            joint: match self.joint {
                JointKind::Revolute => JointType::Revolute,
                JointKind::Prismatic => JointType::Prismatic,
            },
            alpha: self.alpha,
            a: self.a,
            theta: self.theta,
            d: self.d,
            mass: self.mass,
            com: self.com,
            inertia: [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]],
            armature: self.armature,
            viscous: self.viscous,
            coulomb: self.coulomb,
            coulomb_eps: self.coulomb_eps,
            position_limits: (self.position_limits[0], self.position_limits[1]),
            velocity_limit: self.velocity_limit,
            effort_limit: self.effort_limit,
            frame: frames.then(|| JointFrame {
                xyz: self.origin_xyz.unwrap_or_default(),
                rpy: self.origin_rpy.unwrap_or_default(),
                axis: self.axis.unwrap_or([0.0, 0.0, 1.0]),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nm_dynamics::Dynamics;

    const PA10: &str = include_str!("../../../launch/robots/pa10.toml");
    const ANAT: &str = include_str!("../../../launch/robots/anat.toml");
    const TWO_DOF: &str = include_str!("../../../launch/robots/two_dof.toml");

    #[test]
    fn the_shipped_robots_parse_into_chains() {
        for (text, name, n) in [(PA10, "pa10", 7), (ANAT, "anat", 5), (TWO_DOF, "two_dof", 2)] {
            let r = RobotFile::parse(text, name).unwrap();
            assert_eq!((r.name.as_str(), r.joints()), (name, n));
            assert_eq!(r.chain().unwrap().dof(), n);
        }
        let anat = RobotFile::parse(ANAT, "anat").unwrap();
        assert!(anat.synthetic && anat.link[0].joint == JointKind::Prismatic);
        assert_eq!(anat.link[0].position_limits, [0.57, 1.27]);
    }

    #[test]
    fn the_two_dof_file_is_the_dissertation_arm() {
        // Gravity torque at q = (pi/2, pi/4) from PLANTS.md: (39.7577, 1.2919) N m.
        let chain = RobotFile::parse(TWO_DOF, "two_dof").unwrap().chain().unwrap();
        let mut g = [0.0; 2];
        chain.gravity(&[core::f64::consts::FRAC_PI_2, core::f64::consts::FRAC_PI_4], &mut g);
        assert!((g[0] - 39.7577).abs() < 1e-4 && (g[1] - 1.2919).abs() < 1e-4, "{g:?}");
    }

    fn err(text: &str) -> RobotError {
        RobotFile::parse(text, "r.toml").unwrap_err()
    }

    #[test]
    fn errors_name_the_file_and_the_link() {
        // Third link of the PA10 ("S3"): each mutation of its block.
        let i = PA10.find("name = \"S3\"").unwrap();
        let (head, tail) = PA10.split_at(i);
        let with = |from: &str, to: &str| format!("{head}{}", tail.replacen(from, to, 1));
        let cases = [
            with("mass = 5.64\n", ""),                             // missing field
            with("joint = \"revolute\"", "joint = \"spherical\""), // unknown joint type
            with("inertia = [0.008124, 0.008124, 0.00572413]", "inertia = [0.008124, -0.008124, 0.00572413]"), // not positive definite
            with("inertia = [0.008124, 0.008124, 0.00572413]", "inertia = [0.001, 0.001, 0.05]"), // triangle inequality
            with("mass = 5.64", "mass = 0.0"),
            with("effort_limit = 100.0", "effort_limit = 100.0\nencoder_counts_per_rev = -5"),
        ];
        for text in cases {
            let e = err(&text);
            assert_eq!(e.link.as_ref().map(|(i, n)| (*i, n.as_str())), Some((3, "S3")), "{e}");
            assert!(e.to_string().starts_with("r.toml: link 3 (\"S3\"): "), "{e}");
        }
        assert!(err("name = 1").to_string().starts_with("r.toml: "));
    }
}
