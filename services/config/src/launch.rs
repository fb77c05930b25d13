//! A launch file as a whole: the [`Launch`] type, its parsing in two stages
//! (the file, then each `[[joint]]`) with the robot file it names, its errors,
//! and what spans sections (the start position, the model warnings). Each
//! TOML section's types are in a submodule of their own (`[run]`, `[plant]`,
//! `[supervise]`, `[[joint]]`, `[hosts]`, `[viewer]`, `[reference]`),
//! re-exported here.

use serde::{Deserialize, Serialize};

use crate::robot::{RobotError, RobotFile};

mod error;
mod hosts;
mod joint;
mod plant;
mod reference;
mod run;
mod supervise;
mod tune;
mod validate;
mod viewer;

pub use error::{MissingGains, ParseClockModeError, PidError, RobotReadError};
pub use hosts::HostSection;
pub use joint::{DnbcSection, DnbsSection, EkfSection, Fallback, GainSection, JointSection, PidSection, Scheme};
pub use plant::{
    Backend, Disturbance, DisturbanceKind, ExternalSection, Injection, PlantSection, Realism, SerialSection,
    VirtualDeviceSection, VIRTUAL_PORT,
};
pub use reference::{parse_csv, ReferenceSection, ShapeSection, Trajectory};
pub use run::{ClockMode, Placement, RunSection, Wakeup};
pub use supervise::{LimitPolicy, Restart, RestartPolicy, SuperviseSection};
pub use viewer::ViewerSection;

/// A whole launch file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Launch {
    pub run: RunSection,
    #[serde(default)]
    pub plant: PlantSection,
    #[serde(default)]
    pub supervise: SuperviseSection,
    #[serde(default)]
    pub viewer: ViewerSection,
    pub reference: ReferenceSection,
    pub joint: Vec<JointSection>,
    /// `[hosts.NAME]`: the machines of a mesh spread over several
    /// (docs/distributed.md); empty: one host, no Zenoh session.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub hosts: std::collections::BTreeMap<String, HostSection>,
    /// The robot file's content. In a launch file a user writes `run.robot`
    /// (a path); the resolved launch file the launcher hands its children
    /// carries the description inline, so every process sees the same robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<RobotFile>,
}

/// Reads the robot file a launch file names: path as written → (text, name
/// for errors), or why not.
pub type RobotLoader<'a> = dyn Fn(&str) -> Result<(String, String), RobotReadError> + 'a;

/// A launch file with its joints not yet parsed.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLaunch {
    run: RunSection,
    #[serde(default)]
    plant: PlantSection,
    #[serde(default)]
    supervise: SuperviseSection,
    #[serde(default)]
    viewer: ViewerSection,
    reference: ReferenceSection,
    joint: Vec<toml::Table>,
    #[serde(default)]
    hosts: std::collections::BTreeMap<String, HostSection>,
    #[serde(default)]
    robot: Option<toml::Table>,
}

/// A launch file that cannot be used, with where and why.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchError {
    /// The file (as given by the caller).
    pub file: String,
    /// The joint concerned (1-based), if any.
    pub joint: Option<usize>,
    /// The key concerned, e.g. "dnbc.k1" or "run.period".
    pub key: String,
    pub message: String,
}

impl core::fmt::Display for LaunchError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: ", self.file)?;
        if let Some(j) = self.joint {
            write!(f, "joint {j}: ")?;
        }
        if !self.key.is_empty() {
            write!(f, "{}: ", self.key)?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for LaunchError {}

impl Launch {
    /// Parse and check a launch file's text; `file` names it in errors.
    ///
    /// Parsed in two stages so that an error inside a `[[joint]]` names the
    /// joint: the file as a whole first (joints kept as raw tables), then each
    /// joint on its own.
    ///
    /// `load_robot(path)` returns the text of the robot file `run.robot` names
    /// (relative to the launch file) and the name to use for it in errors; it
    /// is not called when the description is inline (a resolved launch file).
    pub fn parse(text: &str, file: &str, load_robot: &RobotLoader<'_>) -> Result<Self, LaunchError> {
        let fail = |joint: Option<usize>, key: &str, message: String| LaunchError {
            file: file.to_string(),
            joint,
            key: key.to_string(),
            message,
        };
        let toml_fail = |joint, e: toml::de::Error| fail(joint, "", e.to_string().trim_end().replace('\n', "\n  "));
        let raw: RawLaunch = toml::from_str(text).map_err(|e| toml_fail(None, e))?;
        let joint = raw
            .joint
            .into_iter()
            .enumerate()
            .map(|(i, table)| JointSection::deserialize(table).map_err(|e| toml_fail(Some(i + 1), e)))
            .collect::<Result<Vec<_>, _>>()?;
        let robot_err = |e: RobotError| fail(None, "run.robot", e.to_string());
        let robot = match raw.robot {
            Some(table) => RobotFile::parse(&toml::to_string(&table).unwrap_or_default(), &format!("{file} [robot]")),
            None => {
                let run = &raw.run;
                let urdf = crate::urdf::ChainSpec {
                    tip: run.tip.clone().unwrap_or_default(),
                    root: run.root.clone(),
                    locked: run.locked.clone(),
                };
                load_robot_file(&run.robot, &urdf, load_robot)
            }
        }
        .map_err(robot_err)?;
        let launch = Launch {
            run: raw.run,
            plant: raw.plant,
            supervise: raw.supervise,
            viewer: raw.viewer,
            reference: raw.reference,
            joint,
            hosts: raw.hosts,
            robot: Some(robot),
        };
        let mut launch = launch;
        launch.load_waypoints(load_robot, &|key, message| fail(None, key, message))?;
        launch.validate(file)?;
        Ok(launch)
    }

    /// The robot (always present after [`Launch::parse`]).
    pub fn robot(&self) -> &RobotFile {
        self.robot.as_ref().expect("Launch::parse always sets the robot")
    }

    /// Initial position of every joint of the simulated plant.
    pub fn q0(&self) -> Vec<f64> {
        let mut q = self.plant.q0.clone();
        q.resize(self.joint.len(), 0.0);
        q
    }

    /// The launch file as TOML (what the launcher hands its children).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a Launch always serializes")
    }

    /// Warnings for fallbacks that use a model which is not the plant's:
    /// `fallback = "gravity"` computes g(q) from the robot file. On the
    /// simulated plant and the virtual ANAT device that model *is* the plant;
    /// on a real ANAT (a serial port other than "virtual") it is only as good
    /// as the robot file, and a made-up one (`synthetic = true`) may not hold
    /// the arm at all. One message naming the joints, or none.
    pub fn model_warnings(&self) -> Vec<String> {
        let real =
            self.plant.backend == Backend::Anat && self.plant.serial.as_ref().is_some_and(|s| s.port != VIRTUAL_PORT);
        let joints: Vec<String> = (0..self.joint.len())
            .filter(|&j| self.joint[j].fallback == Fallback::Gravity)
            .map(|j| (j + 1).to_string())
            .collect();
        if !real || joints.is_empty() {
            return vec![];
        }
        let robot = &self.run.robot;
        let what = if self.robot().synthetic {
            "whose parameters are synthetic (our own choice, not measured on this robot): its gravity torque may not hold the arm"
        } else {
            "not identified on this robot: the gravity torque is only as good as that file"
        };
        vec![format!(
            "joint {}: fallback = \"gravity\" uses the model of {robot}, {what}; identify the robot's masses or use fallback = \"brake\"",
            joints.join(", ")
        )]
    }
}

#[cfg(test)]
mod tests;

/// The robot file `robot` names (relative, read by `load`): a robot TOML,
/// or a URDF (`.urdf`), whose chain `urdf` picks (its tip must be given),
/// completed by the overlay beside it (`<name>.overlay.toml`) if there is one.
pub fn load_robot_file(
    robot: &str,
    urdf: &crate::urdf::ChainSpec,
    load: &RobotLoader<'_>,
) -> Result<RobotFile, RobotError> {
    let read_fail =
        |e: RobotReadError| RobotError { file: e.file, link: None, message: format!("cannot read it: {}", e.error) };
    let (text, name) = load(robot).map_err(read_fail)?;
    if !robot.ends_with(".urdf") {
        return RobotFile::parse(&text, &name);
    }
    if urdf.tip.is_empty() {
        return Err(RobotError {
            file: name,
            link: None,
            message: "a URDF robot needs [run] tip = \"LINK\": the last link of the chain to control".to_string(),
        });
    }
    let overlay_rel = format!("{}.overlay.toml", robot.trim_end_matches(".urdf"));
    let (overlay, overlay_name) = match load(&overlay_rel) {
        Ok((text, name)) => (crate::urdf::Overlay::parse(&text, &name)?, name),
        Err(e) if e.error.kind() == std::io::ErrorKind::NotFound => (crate::urdf::Overlay::default(), e.file),
        Err(e) => return Err(read_fail(e)),
    };
    crate::urdf::robot(&text, &name, urdf, &overlay, &overlay_name)
}
