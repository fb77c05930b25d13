//! `[viewer]`: the rerun logger's sinks (record, serve, connect, spawn) and
//! rates.

use serde::{Deserialize, Serialize};

/// `[viewer]`: the rerun logger (`nm-logger`, docs/viewer.md); off unless
/// something here (or on the command line) asks for it. Sinks combine:
/// record and watch at once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewerSection {
    /// Record the run into this .rrd file (relative to the run's --out directory).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub save: Option<String>,
    /// Serve the data over gRPC (`port`) and the web viewer (`web_port`).
    #[serde(default)]
    pub serve: bool,
    #[serde(default = "default_viewer_port")]
    pub port: u16,
    #[serde(default = "default_web_port")]
    pub web_port: u16,
    /// Address to serve on ("0.0.0.0": any machine may watch).
    #[serde(default = "default_bind")]
    pub bind: String,
    /// Send to a viewer already running at this URL (rerun+http://host:port/proxy).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connect: Option<String>,
    /// Start a local viewer (the `rerun` executable on PATH).
    #[serde(default)]
    pub spawn: bool,
    /// Ticks of scalars per batch the logger sends.
    #[serde(default = "default_batch")]
    pub batch: usize,
    /// Display rate of the 3D arm, Hz.
    #[serde(default = "default_arm_rate")]
    pub arm_rate: f64,
    /// Rate of the scalars sent to live viewers, Hz (the recording keeps every tick).
    #[serde(default = "default_display_rate")]
    pub display_rate: f64,
}

impl Default for ViewerSection {
    fn default() -> Self {
        Self {
            save: None,
            serve: false,
            port: default_viewer_port(),
            web_port: default_web_port(),
            bind: default_bind(),
            connect: None,
            spawn: false,
            batch: default_batch(),
            arm_rate: default_arm_rate(),
            display_rate: default_display_rate(),
        }
    }
}

impl ViewerSection {
    /// Whether the logger is wanted at all.
    pub fn enabled(&self) -> bool {
        self.save.is_some() || self.serve || self.connect.is_some() || self.spawn
    }
}

fn default_viewer_port() -> u16 {
    9876
}
fn default_web_port() -> u16 {
    9090
}
fn default_bind() -> String {
    "127.0.0.1".to_string()
}
fn default_batch() -> usize {
    100
}
fn default_arm_rate() -> f64 {
    30.0
}
fn default_display_rate() -> f64 {
    100.0
}
