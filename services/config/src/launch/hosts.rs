//! `[hosts]`: the machines of a mesh spread over several (docs/distributed.md),
//! and which host each process runs on.

use serde::{Deserialize, Serialize};

use super::Launch;

/// `[hosts.NAME]`: one machine of a mesh over several hosts, and how its
/// bridge reaches the others over Zenoh (docs/distributed.md).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostSection {
    /// Zenoh endpoints this host's bridge listens on, e.g. `"tcp/10.0.0.1:7447"`.
    #[serde(default)]
    pub listen: Vec<String>,
    /// Zenoh endpoints this host's bridge connects to.
    #[serde(default)]
    pub connect: Vec<String>,
}

impl Launch {
    /// The mesh spans several hosts (`[hosts]`, docs/distributed.md).
    pub fn is_distributed(&self) -> bool {
        !self.hosts.is_empty()
    }

    /// The gateway's host (`run.host`); None on one host.
    pub fn gateway_host(&self) -> Option<&str> {
        self.run.host.as_deref().filter(|_| self.is_distributed())
    }

    /// The host joint `j` (0-based) runs on: its `host`, else the gateway's
    /// (None on one host).
    pub fn joint_host(&self, j: usize) -> Option<&str> {
        self.joint[j].host.as_deref().or(self.gateway_host())
    }

    /// The joints (0-based) whose controllers run on `host`.
    pub fn joints_on<'a>(&'a self, host: &'a str) -> impl Iterator<Item = usize> + 'a {
        (0..self.joint.len()).filter(move |&j| self.joint_host(j) == Some(host))
    }
}
