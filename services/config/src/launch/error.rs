//! The small errors of launch files besides [`LaunchError`](super::LaunchError):
//! a clock mode that does not parse, a robot file that cannot be read, a
//! joint without the gains of its scheme.

use core::fmt;

use super::Scheme;

/// A clock mode other than `lockstep` or `realtime` (`ClockMode::from_str`); holds the text given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseClockModeError(pub String);

impl fmt::Display for ParseClockModeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown clock mode {:?} (lockstep or realtime)", self.0)
    }
}

impl std::error::Error for ParseClockModeError {}

/// A [`RobotLoader`](super::RobotLoader) could not read the robot file.
#[derive(Debug)]
pub struct RobotReadError {
    /// The file as the loader names it (e.g. the path resolved against the launch file's folder).
    pub file: String,
    pub error: std::io::Error,
}

impl fmt::Display for RobotReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot read robot file {}: {}", self.file, self.error)
    }
}

// The I/O error is part of the message, not a `source`.
impl std::error::Error for RobotReadError {}

/// Joint `joint` (1-based) runs `scheme` but has no `[joint.<scheme>]` section
/// ([`Launch::dnbc_config`](super::Launch::dnbc_config), [`Launch::dnbs_config`](super::Launch::dnbs_config)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissingGains {
    pub joint: usize,
    pub scheme: Scheme,
}

impl MissingGains {
    /// The missing section's key: "dnbc" or "dnbs".
    pub fn key(&self) -> &'static str {
        self.scheme.name()
    }
}

impl fmt::Display for MissingGains {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "joint {}: missing [joint.{}]", self.joint, self.key())
    }
}

impl std::error::Error for MissingGains {}

/// Joint `joint`'s PID gains cannot be built ([`Launch::pid_config`](super::Launch::pid_config)).
#[derive(Debug, Clone, PartialEq)]
pub enum PidError {
    /// No `[joint.pid]` section.
    Missing(MissingGains),
    /// The gains are given neither as kp, ki, kd nor as a bandwidth, or both ways; `key` is the offending key.
    Gains { joint: usize, key: &'static str, message: String },
}

impl fmt::Display for PidError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Missing(m) => m.fmt(f),
            Self::Gains { joint, key, message } => write!(f, "joint {joint}: pid.{key}: {message}"),
        }
    }
}

impl std::error::Error for PidError {}
