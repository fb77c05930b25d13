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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuperviseSection {
    #[serde(default)]
    pub joints: Restart,
    #[serde(default)]
    pub reference: Restart,
}

impl Launch {
    /// The restart policy of joint `j` (0-based).
    pub fn joint_restart(&self, j: usize) -> Restart {
        self.joint[j].restart.unwrap_or(self.supervise.joints)
    }
}
