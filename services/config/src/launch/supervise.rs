//! `[supervise]`: when the supervisor restarts a process (the policies and
//! their back-off), and the policy of each joint.

use serde::{Deserialize, Serialize};

use super::Launch;

/// When the supervisor starts a process again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    /// Only after a failure (a non-zero exit or a signal).
    OnFailure,
    /// After any exit before the run's end.
    Always,
}

/// A restart policy with its back-off: the first restart waits `backoff` s,
/// each next one twice as long up to `max_backoff`; at most `limit` restarts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Restart {
    pub policy: RestartPolicy,
    #[serde(default = "default_backoff")]
    pub backoff: f64,
    #[serde(default = "default_max_backoff")]
    pub max_backoff: f64,
    #[serde(default = "default_limit")]
    pub limit: u32,
}

fn default_backoff() -> f64 {
    0.1
}
fn default_max_backoff() -> f64 {
    2.0
}
fn default_limit() -> u32 {
    10
}

impl Default for Restart {
    fn default() -> Self {
        Self {
            policy: RestartPolicy::OnFailure,
            backoff: default_backoff(),
            max_backoff: default_max_backoff(),
            limit: default_limit(),
        }
    }
}

/// `[supervise]`: restart policies (a joint's own `restart` overrides `joints`).
/// The gateway is never restarted: it owns the plant and the clock, and its
/// death ends the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuperviseSection {
    #[serde(default)]
    pub joints: Restart,
    #[serde(default)]
    pub reference: Restart,
    /// The gateway's position limits lie this far inside the robot file's
    /// (rad, or m for a prismatic joint): the room its limit law has to
    /// stop a joint before the file's limit (docs/supervision.md, "Limits").
    #[serde(default = "default_limit_margin")]
    pub limit_margin: f64,
    /// The gateway's velocity limit, as a multiple of the robot file's; 0
    /// (the default): no velocity limit. Off by default because the shipped
    /// files cross their robot files' velocity limits in their start-up (up
    /// to 2.2x, the ANAT), after a hand-back to a controller whose reference
    /// moved on (10.2 rad/s on the 2-DOF elbow, whose limit is 10, before
    /// the rejoin path, `rejoin_speed`; 5.6 with it) and, on the serial ANAT, in the
    /// decoder's velocity after corrupted replies (docs/supervision.md).
    #[serde(default)]
    pub velocity_trip: f64,
    /// The velocity limit is enforced from this plant time on, s: the
    /// shipped PA10 and ANAT files exceed their files' velocity limits (by
    /// up to 2.2x on the ANAT's modules) while their learning controllers
    /// close the start-up offset (docs/supervision.md, "Limits"). The
    /// position limits hold from the first tick.
    #[serde(default = "default_velocity_from")]
    pub velocity_from: f64,
    /// What a joint's crossing a limit does to the run.
    #[serde(default)]
    pub on_limit: LimitPolicy,
    /// A controller back after ticks it did not control (its fallback, a
    /// restart, a lost link) rejoins its reference along a path at most
    /// this fraction of the robot file's velocity limit faster or slower
    /// than the reference (docs/supervision.md, "Rejoin"); 0: no path, the
    /// law chases the gap (23.6 rad/s on the 2-DOF elbow after 2 s away).
    #[serde(default = "default_rejoin_speed")]
    pub rejoin_speed: f64,
}

impl Default for SuperviseSection {
    fn default() -> Self {
        Self {
            joints: Restart::default(),
            reference: Restart::default(),
            limit_margin: default_limit_margin(),
            velocity_trip: 0.0,
            velocity_from: default_velocity_from(),
            on_limit: LimitPolicy::default(),
            rejoin_speed: default_rejoin_speed(),
        }
    }
}

fn default_rejoin_speed() -> f64 {
    0.1
}

fn default_limit_margin() -> f64 {
    0.05
}

fn default_velocity_from() -> f64 {
    1.0
}

/// What the gateway does when a joint crosses one of its limits. Either
/// way the joint's limit law takes it at once (the robot file's gravity and
/// its brake PD, toward the limit it crossed), the event says which limit
/// and by how much, and its controller is told (it learns nothing from it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LimitPolicy {
    /// The run stops: the plant is stopped at the end of the tick.
    #[default]
    Stop,
    /// The joint stays on its limit law for the rest of the run; the others go on.
    Hold,
}

impl Launch {
    /// Joint `j`'s (0-based) position range `margins` times
    /// `[supervise] limit_margin` inside the robot file's: at 1, the
    /// gateway's limits; at 2, where a rejoin path keeps to.
    pub fn range_inside(&self, j: usize, margins: f64) -> (f64, f64) {
        let ([lo, hi], m) = (self.robot().link[j].position_limits, margins * self.supervise.limit_margin);
        (lo + m, hi - m)
    }

    /// The restart policy of joint `j` (0-based).
    pub fn joint_restart(&self, j: usize) -> Restart {
        self.joint[j].restart.unwrap_or(self.supervise.joints)
    }
}
