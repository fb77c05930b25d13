//! `[run]`: the mesh as a whole — robot file, clock mode, period and
//! duration, deadlines and supervision timing, and the scheduling knobs
//! (priority, placement, memory locking, busy-polling, the wake-up) — and
//! the run's length in ticks.

use serde::{Deserialize, Serialize};

use super::{Launch, ParseClockModeError};

/// How the gateway paces ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// As fast as the mesh goes; every tick waits for every command (deterministic).
    Lockstep,
    /// Paced at T on an absolute clock; a command later than the deadline is a miss.
    Realtime,
}

impl core::str::FromStr for ClockMode {
    type Err = ParseClockModeError;
    fn from_str(s: &str) -> Result<Self, ParseClockModeError> {
        match s {
            "lockstep" => Ok(Self::Lockstep),
            "realtime" => Ok(Self::Realtime),
            _ => Err(ParseClockModeError(s.to_string())),
        }
    }
}

/// `[run]`: the mesh as a whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// The robot description file, relative to the launch file (docs/robots.md):
    /// a robot TOML, or a URDF (`.urdf`; then `tip` names the chain's last link).
    pub robot: String,
    /// A URDF robot: the chain's last link, its first (default: the URDF's
    /// root link), and the movable joints off the chain locked at a value
    /// (rad or m; every other is locked at 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub root: Option<String>,
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub locked: std::collections::BTreeMap<String, f64>,
    /// Control period T, s.
    pub period: f64,
    /// Length of the run, s; 0: until `neuromesh ctl stop` (`neuromesh run` only).
    pub duration: f64,
    pub clock: ClockMode,
    /// Realtime: commands must be in within this fraction of the period.
    #[serde(default = "default_deadline")]
    pub deadline: f64,
    /// Lockstep: a joint silent this long (wall time, s) stops the mesh with an error.
    #[serde(default = "default_watchdog")]
    pub watchdog: f64,
    /// RK4 sub-steps of the simulated plant per period.
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// Missed ticks in a row during which the last torque is held and the
    /// controller may take over again at once; past them the joint's fallback
    /// law engages and the controller must earn the joint back.
    #[serde(default = "default_grace_ticks")]
    pub grace_ticks: u32,
    /// After a fallback, a controller must send valid commands for this many
    /// consecutive ticks before it gets the joint back.
    #[serde(default = "default_handback_ticks")]
    pub handback_ticks: u32,
    /// During a hand-over (and entering a fallback), the applied torque moves
    /// at most this fraction of the joint's limit per tick.
    #[serde(default = "default_handback_step")]
    pub handback_step: f64,
    /// Controllers snapshot their learned state every this many seconds of plant time.
    #[serde(default = "default_snapshot_period")]
    pub snapshot_period: f64,
    /// Realtime mode: the gateway and the controllers run under SCHED_FIFO at
    /// this priority (1–99; 0: normal scheduling). Where not permitted they say
    /// so and run at normal priority.
    #[serde(default = "default_rt_priority")]
    pub rt_priority: u32,
    /// A restarted controller resumes from its latest snapshot (false: starts cold).
    #[serde(default = "default_true")]
    pub warm_restart: bool,
    /// The control processes' CPUs (gateway, controllers), explicitly; the
    /// launcher, reference generator and logger run on the others. Empty:
    /// `placement` decides (docs/performance.md, "Placement").
    #[serde(default)]
    pub affinity: Vec<usize>,
    /// Where the control processes run when `affinity` is empty:
    /// `"control-cpu"` (the default), all on one CPU — the last the launcher
    /// may use — with everything else on the others; `"spread"`, wherever the
    /// scheduler puts them. On a one-CPU machine both are "unpinned".
    #[serde(default)]
    pub placement: Placement,
    /// Lock each control process's memory (mlockall) once it is set up, so a
    /// page fault can never stall a tick.
    #[serde(default)]
    pub mlockall: bool,
    /// The gateway busy-polls for commands this long (µs) after publishing
    /// the states before it sleeps (0: sleep at once).
    #[serde(default)]
    pub spin_us: f64,
    /// How the gateway and the controllers wake each other every tick
    /// (docs/performance.md, "The wake-up"): `"futex"`, one futex word in
    /// shared memory each way, or `"event"`, iceoryx2's Unix-datagram events.
    /// The payloads are on iceoryx2 either way.
    #[serde(default)]
    pub wakeup: Wakeup,
    /// With `[hosts]`: the host the gateway runs on (and every process not
    /// placed elsewhere); `neuromesh run` without `--host` starts its share.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

/// `run.placement`: where the control processes run when `run.affinity`
/// does not say.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Placement {
    /// Gateway and controllers on one CPU (each wake-up a local context
    /// switch, no cross-CPU interrupt), launcher, reference generator and
    /// logger on the other CPUs. Measured faster in lockstep and at p99 on
    /// every robot (docs/performance.md, "Placement").
    #[default]
    ControlCpu,
    /// No pinning: the scheduler places every process.
    Spread,
}

impl Placement {
    /// The control processes' CPUs under this placement, given the CPUs the
    /// launcher may use (`allowed`, ascending): the last of them when there
    /// are two or more, none (unpinned) otherwise.
    pub fn control_cpus(self, allowed: &[usize]) -> Vec<usize> {
        match (self, allowed) {
            (Placement::ControlCpu, [_, .., last]) => vec![*last],
            _ => Vec::new(),
        }
    }
}

/// `run.wakeup`: the per-tick wake-up mechanism.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wakeup {
    /// iceoryx2 0.10's event service (a Unix datagram per wake-up, about
    /// ten system calls per side per tick); kept as a bench case.
    Event,
    /// A tick word every controller waits on and an answer count that wakes
    /// the gateway: one system call per side per tick. The default: faster in
    /// latency and throughput on every case measured (docs/performance.md).
    #[default]
    Futex,
}

fn default_grace_ticks() -> u32 {
    4
}
fn default_handback_ticks() -> u32 {
    3
}
fn default_handback_step() -> f64 {
    0.1
}
fn default_snapshot_period() -> f64 {
    0.5
}
fn default_rt_priority() -> u32 {
    20
}
pub(super) fn default_true() -> bool {
    true
}

fn default_deadline() -> f64 {
    0.8
}
fn default_watchdog() -> f64 {
    2.0
}
fn default_substeps() -> u32 {
    10
}

impl Launch {
    /// Number of ticks of the run: round(duration / period); `u64::MAX`
    /// for a run until stopped ([`Launch::until_stopped`]).
    pub fn ticks(&self) -> u64 {
        if self.until_stopped() {
            return u64::MAX;
        }
        (self.run.duration / self.run.period).round() as u64
    }

    /// `run.duration = 0`: the mesh runs until `neuromesh ctl stop`.
    pub fn until_stopped(&self) -> bool {
        self.run.duration == 0.0
    }
}
