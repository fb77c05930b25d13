//! `[reference]`: what the reference generator follows — a preset of
//! SPEC §7, per-joint shapes, or waypoints (inline or from a CSV file) —
//! and the checks against the robot file's limits.

use serde::{Deserialize, Serialize};

use super::{Launch, LaunchError};
use nm_trajectory::{check_waypoints, Limits, Shape, Waypoint, WaypointError};

/// `[reference]`: exactly one of `trajectory` (a preset, with `offsets`),
/// `[[reference.joint]]` (one shape per joint), `[[reference.waypoint]]`
/// rows or `file` (a CSV of waypoints, relative to the launch file).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSection {
    /// Trajectory family of SPEC §7: "two_dof", "anat" or "pa10".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Trajectory>,
    /// Constant added to each joint's preset reference (e.g. the lift's start height), per joint; default 0.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub offsets: Vec<f64>,
    /// One shape per joint.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joint: Vec<ShapeSection>,
    /// Waypoints (`t`, `q = [...]`, optional `dq = [...]`), joined by quintic segments.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub waypoint: Vec<Waypoint>,
    /// A CSV of waypoints (columns `t,q1,…,qn`, optionally `dq1,…,dqn`),
    /// relative to the launch file. Read when the launch file is parsed:
    /// the resolved launch file carries its rows as `waypoint`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
}

/// Trajectories the reference generator knows (SPEC §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trajectory {
    TwoDof,
    Anat,
    Pa10,
}

impl Trajectory {
    /// Joints the preset covers.
    pub fn joints(self) -> usize {
        match self {
            Trajectory::TwoDof => 2,
            Trajectory::Anat => 5,
            Trajectory::Pa10 => 7,
        }
    }

    fn shapes(self) -> Vec<Shape> {
        match self {
            Trajectory::TwoDof => nm_trajectory::two_dof_shapes(),
            Trajectory::Anat => nm_trajectory::anat_shapes(),
            Trajectory::Pa10 => nm_trajectory::pa10_shapes(),
        }
    }
}

/// One `[[reference.joint]]`: a shape (`shape = "…"`) and its parameters;
/// frequencies in rad/s, every shape plus `offset`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeSection {
    /// `offset + amplitude sin(frequency t + phase)`.
    Sine {
        amplitude: f64,
        frequency: f64,
        #[serde(default)]
        phase: f64,
        #[serde(default)]
        offset: f64,
    },
    /// `offset + (bias + amplitude sin(frequency t + phase)) (1 - e^(-rate t³))`:
    /// starts at `offset` with zero velocity and acceleration (the 2-DOF and PA10 presets).
    SmoothStartSine {
        #[serde(default)]
        bias: f64,
        amplitude: f64,
        frequency: f64,
        rate: f64,
        #[serde(default)]
        phase: f64,
        #[serde(default)]
        offset: f64,
    },
    /// `offset + amplitude tanh(rate t)` (the ANAT lift's preset).
    Tanh {
        amplitude: f64,
        rate: f64,
        #[serde(default)]
        offset: f64,
    },
    /// `offset`.
    Constant {
        #[serde(default)]
        offset: f64,
    },
}

impl ShapeSection {
    fn reference(self) -> (Shape, f64) {
        match self {
            ShapeSection::Sine { amplitude, frequency, phase, offset } => {
                (Shape::Sine { a: amplitude, b: frequency, phase }, offset)
            }
            ShapeSection::SmoothStartSine { bias, amplitude, frequency, rate, phase, offset } => {
                (Shape::SmoothStartSine { b: bias, c: amplitude, d: -rate, w: frequency, phase }, offset)
            }
            ShapeSection::Tanh { amplitude, rate, offset } => (Shape::Tanh { a: amplitude, b: rate }, offset),
            ShapeSection::Constant { offset } => (Shape::Constant, offset),
        }
    }

    /// Its parameters finite, rates and frequencies not negative.
    fn check(self) -> Result<(), String> {
        let (values, nonnegative): (Vec<f64>, Vec<(&str, f64)>) = match self {
            ShapeSection::Sine { amplitude, frequency, phase, offset } => {
                (vec![amplitude, frequency, phase, offset], vec![("frequency", frequency)])
            }
            ShapeSection::SmoothStartSine { bias, amplitude, frequency, rate, phase, offset } => {
                (vec![bias, amplitude, frequency, rate, phase, offset], vec![("frequency", frequency), ("rate", rate)])
            }
            ShapeSection::Tanh { amplitude, rate, offset } => (vec![amplitude, rate, offset], vec![("rate", rate)]),
            ShapeSection::Constant { offset } => (vec![offset], vec![]),
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(format!("every parameter must be finite, got {self:?}"));
        }
        match nonnegative.iter().find(|(_, v)| *v < 0.0) {
            Some((key, v)) => Err(format!("{key} must not be negative, got {v}")),
            None => Ok(()),
        }
    }
}

/// How long a run until stopped checks a shape reference for (s).
const UNTIL_STOPPED_HORIZON: f64 = 120.0;

impl Launch {
    /// The reference the launch file asks for, as the generator follows it
    /// before any motion command.
    pub fn trajectory(&self) -> nm_trajectory::Trajectory {
        let r = &self.reference;
        if let Some(preset) = r.trajectory {
            return nm_trajectory::Trajectory::new(&preset.shapes(), &r.offsets);
        }
        if !r.joint.is_empty() {
            let (shapes, offsets): (Vec<Shape>, Vec<f64>) = r.joint.iter().map(|s| s.reference()).unzip();
            return nm_trajectory::Trajectory::new(&shapes, &offsets);
        }
        nm_trajectory::Trajectory::waypoints(&r.waypoint)
    }

    /// Whether the reference is one of the dissertation's presets (so its
    /// published figures apply).
    pub fn preset(&self) -> Option<Trajectory> {
        self.reference.trajectory
    }

    /// Every joint's position and velocity limits, from the robot file.
    pub fn limits(&self) -> Vec<Limits> {
        self.robot()
            .link
            .iter()
            .map(|l| Limits { q: (l.position_limits[0], l.position_limits[1]), dq: l.velocity_limit })
            .collect()
    }

    /// `[reference]` as a whole: one source, as many joints as the robot,
    /// inside the robot file's limits (presets are the dissertation's and
    /// are not checked against them). Err: (key, message).
    pub(super) fn validate_reference(&self, n: usize) -> Result<(), (String, String)> {
        let r = &self.reference;
        let sources = [r.trajectory.is_some(), !r.joint.is_empty(), !r.waypoint.is_empty(), r.file.is_some()];
        if sources.iter().filter(|&&s| s).count() != 1 {
            return Err((
                "reference".into(),
                "give exactly one of trajectory (a preset), [[reference.joint]] shapes, [[reference.waypoint]] rows or file"
                    .into(),
            ));
        }
        if r.offsets.len() > n || r.offsets.iter().any(|x| !x.is_finite()) {
            return Err(("reference.offsets".into(), format!("at most {n} finite values, got {:?}", r.offsets)));
        }
        if !r.offsets.is_empty() && r.trajectory.is_none() {
            return Err((
                "reference.offsets".into(),
                "offsets apply to a preset trajectory only; shapes have their own offset, waypoints their positions"
                    .into(),
            ));
        }
        let limits = self.limits();
        if let Some(preset) = r.trajectory {
            if preset.joints() != n {
                let msg = format!("the {preset:?} trajectory has {} joints, the robot {n}", preset.joints());
                return Err(("reference.trajectory".into(), msg));
            }
        } else if !r.joint.is_empty() {
            if r.joint.len() != n {
                let msg = format!("{} [[reference.joint]] shapes for a robot of {n} joints", r.joint.len());
                return Err(("reference.joint".into(), msg));
            }
            for (j, s) in r.joint.iter().enumerate() {
                s.check().map_err(|m| (format!("reference.joint {}", j + 1), m))?;
            }
            self.check_shapes(&limits)?;
        } else if !r.waypoint.is_empty() {
            check_rows(&r.waypoint, n, &limits).map_err(|e| {
                let joint = e.joint.map_or(String::new(), |j| format!("joint {}: ", j + 1));
                (format!("reference.waypoint row {}", e.row + 1), format!("{joint}{}", e.message))
            })?;
        }
        Ok(())
    }

    /// Shapes sampled every period over the run (a run until stopped: its
    /// first two minutes) against the limits.
    fn check_shapes(&self, limits: &[Limits]) -> Result<(), (String, String)> {
        let tr = self.trajectory();
        let horizon = if self.until_stopped() { UNTIL_STOPPED_HORIZON } else { self.run.duration };
        let ticks = (horizon / self.run.period).ceil() as u64;
        for (j, lim) in limits.iter().enumerate() {
            for k in 0..=ticks {
                let t = k as f64 * self.run.period;
                let s = tr.sample(j, t).expect("one shape per joint");
                if let Err(b) = lim.check(s) {
                    return Err((format!("reference.joint {}", j + 1), format!("at t = {t:.4} s: {b}")));
                }
            }
        }
        Ok(())
    }

    /// `reference.file`, read with `load` (relative to the launch file): its
    /// rows become `reference.waypoint`. Errors name the CSV file and line.
    pub(super) fn load_waypoints(
        &mut self,
        load: &super::RobotLoader<'_>,
        fail: &dyn Fn(&str, String) -> LaunchError,
    ) -> Result<(), LaunchError> {
        let Some(file) = self.reference.file.clone() else {
            return Ok(());
        };
        let key = "reference.file";
        if !self.reference.waypoint.is_empty() {
            return Err(fail(key, "give waypoints either inline or in a file, not both".into()));
        }
        let (text, name) = load(&file).map_err(|e| fail(key, format!("cannot read {}: {}", e.file, e.error)))?;
        let n = self.robot().joints();
        let (rows, lines) = parse_csv(&text, n).map_err(|(line, m)| fail(key, format!("{name}: line {line}: {m}")))?;
        check_rows(&rows, n, &self.limits()).map_err(|e| {
            let joint = e.joint.map_or(String::new(), |j| format!("joint {}: ", j + 1));
            let line = lines.get(e.row).copied().unwrap_or(0);
            fail(key, format!("{name}: line {line}: {joint}{}", e.message))
        })?;
        self.reference.waypoint = rows;
        self.reference.file = None;
        Ok(())
    }
}

/// Waypoints of a launch file: from t = 0 on, the first row at rest too
/// (before it the reference holds it).
fn check_rows(rows: &[Waypoint], n: usize, limits: &[Limits]) -> Result<(), WaypointError> {
    check_waypoints(rows, n, 0.0, limits)?;
    if rows[0].dq.as_ref().is_some_and(|dq| dq.iter().any(|&v| v != 0.0)) {
        let message = "the first row must be at rest (velocities 0): the reference holds it before".to_string();
        return Err(WaypointError { row: 0, joint: None, message });
    }
    Ok(())
}

/// A waypoint CSV: `t,q1,…,qn` or `t,q1,…,qn,dq1,…,dqn` per line; a first
/// line that is not numbers is a header; blank lines and `#` comments are
/// skipped. The rows and each row's line number; Err: (line, why).
pub fn parse_csv(text: &str, n: usize) -> Result<(Vec<Waypoint>, Vec<usize>), (usize, String)> {
    let (mut rows, mut lines) = (Vec::new(), Vec::new());
    let mut first = true;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let numbers: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        let header = first && numbers.is_err();
        first = false;
        if header {
            continue;
        }
        let values = numbers.map_err(|_| (i + 1, format!("not a number in {line:?}")))?;
        let (t, rest) = values.split_first().ok_or((i + 1, "empty row".to_string()))?;
        let (q, dq) = match rest.len() {
            len if len == n => (rest.to_vec(), None),
            len if len == 2 * n => (rest[..n].to_vec(), Some(rest[n..].to_vec())),
            len => {
                let m = format!(
                    "{} columns: expected t and {n} positions (t,q1..q{n}), optionally {n} velocities after them",
                    len + 1
                );
                return Err((i + 1, m));
            }
        };
        rows.push(Waypoint { t: *t, q, dq, ddq: None });
        lines.push(i + 1);
    }
    if rows.is_empty() {
        return Err((1, "no waypoints".into()));
    }
    Ok((rows, lines))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_csv_reads_with_or_without_header_and_velocities() {
        let (rows, lines) = parse_csv("t,q1,q2\n# start\n0,0,0\n\n1.5,0.5,-0.5\n", 2).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(lines, vec![3, 5]);
        assert_eq!(rows[1].q, vec![0.5, -0.5]);
        let (rows, _) = parse_csv("0,0,0,0,0\n1,1,1,0.2,0\n", 2).unwrap();
        assert_eq!(rows[1].dq, Some(vec![0.2, 0.0]));
        assert_eq!(parse_csv("0,0\n", 2).unwrap_err().0, 1);
        let (line, m) = parse_csv("t,q1,q2\n0,0,0\n1,x,0\n", 2).unwrap_err();
        assert_eq!(line, 3);
        assert!(m.contains("not a number"), "{m}");
    }
}
