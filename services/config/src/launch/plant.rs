//! `[plant]`: what the gateway drives — the simulated plant (its start
//! position, what a real arm adds to it, disturbances, locked joints) or the
//! ANAT over its serial link (`[plant.serial]`, `[plant.virtual]`) — and
//! the wire configuration of each ANAT card.

use serde::{Deserialize, Serialize};

use super::run::default_true;
use super::Launch;

/// `[plant]`: what the gateway drives — the simulated plant (its initial
/// state; default: at rest at q = 0) or the ANAT over its serial link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// Initial joint positions, one per joint (empty: all zero). With the
    /// ANAT: the home position the encoders count from (`zero` per joint).
    #[serde(default)]
    pub q0: Vec<f64>,
    #[serde(default)]
    pub backend: Backend,
    /// `backend = "anat"`: the RS-485 link (docs/anat-protocol.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub serial: Option<SerialSection>,
    /// `backend = "external"`: the outside plant (docs/external-plant.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalSection>,
    /// `serial.port = "virtual"`: the virtual ANAT device the launcher starts.
    #[serde(default, rename = "virtual", skip_serializing_if = "Option::is_none")]
    pub virtual_device: Option<VirtualDeviceSection>,
    /// What a real arm adds to the simulated plant (all off by default: the
    /// dissertation's model; [`Realism`], docs/plant-realism.md).
    #[serde(default)]
    pub delay_ticks: u32,
    #[serde(default)]
    pub motor_lag: f64,
    #[serde(default)]
    pub encoder_noise: f64,
    #[serde(default)]
    pub torque_ripple: f64,
    #[serde(default = "default_scale")]
    pub friction_scale: f64,
    #[serde(default)]
    pub payload: f64,
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// `[[plant.disturbance]]`: torques added to the applied torque inside
    /// the simulated plant (issue 19; none by default).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disturbance: Vec<Disturbance>,
    /// Joints (1-based) locked to their reference: their position, velocity
    /// and acceleration are the launch file's reference, whatever their
    /// controller commands (issue 19; none by default).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lock: Vec<usize>,
}

/// What kind of torque a [`Disturbance`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceKind {
    /// `magnitude` from `at` to the end of the run.
    Step,
    /// `magnitude` from `at` for `duration` s.
    Pulse,
    /// White noise through a first-order low-pass of corner `bandwidth` Hz,
    /// `magnitude` RMS, from `at` to `at + duration` (or the end of the run).
    Noise,
}

/// `[[plant.disturbance]]`: a torque on one joint of the simulated plant,
/// added to the torque the drive applies (the controllers never see it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// 1-based joint.
    pub joint: usize,
    pub kind: DisturbanceKind,
    /// Start, s of plant time.
    pub at: f64,
    /// N m (N on a prismatic joint); noise: RMS.
    pub magnitude: f64,
    /// Pulse: its length, s (required); noise: how long it lasts (default: to the end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Noise only: corner frequency of the low-pass, Hz (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bandwidth: Option<f64>,
}

fn default_scale() -> f64 {
    1.0
}
fn default_seed() -> u64 {
    1
}

impl Default for PlantSection {
    fn default() -> Self {
        let r = Realism::default();
        Self {
            q0: vec![],
            backend: Backend::default(),
            serial: None,
            external: None,
            virtual_device: None,
            delay_ticks: r.delay_ticks,
            motor_lag: r.motor_lag,
            encoder_noise: r.encoder_noise,
            torque_ripple: r.torque_ripple,
            friction_scale: r.friction_scale,
            payload: r.payload,
            seed: r.seed,
            disturbance: vec![],
            lock: vec![],
        }
    }
}

impl PlantSection {
    /// The realism keys of `[plant]` as one value.
    pub fn realism(&self) -> Realism {
        Realism {
            delay_ticks: self.delay_ticks,
            motor_lag: self.motor_lag,
            encoder_noise: self.encoder_noise,
            torque_ripple: self.torque_ripple,
            friction_scale: self.friction_scale,
            payload: self.payload,
            seed: self.seed,
        }
    }
}

/// `[plant]` keys that make the simulated plant more like a real arm.
/// Default: none of it, and the plant is exactly the robot file's model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realism {
    /// A command acts this many periods after it was computed (drives, fieldbus).
    pub delay_ticks: u32,
    /// First-order lag of the torque, time constant in s (current loop, amplifier).
    pub motor_lag: f64,
    /// White noise on each encoder reading, RMS in counts (joints without an
    /// encoder in the robot file: counts of 2 pi / 409,600 rad or 10 µm).
    pub encoder_noise: f64,
    /// Torque ripple: the applied torque is u (1 + torque_ripple sin(36 q)).
    pub torque_ripple: f64,
    /// The plant's viscous and Coulomb friction, times this (an unknown friction).
    pub friction_scale: f64,
    /// A point mass on the last link, kg (an unknown payload), at its centre of mass.
    pub payload: f64,
    /// Seed of the noise (lockstep runs repeat bit for bit).
    pub seed: u64,
}

impl Default for Realism {
    fn default() -> Self {
        Self {
            delay_ticks: 0,
            motor_lag: 0.0,
            encoder_noise: 0.0,
            torque_ripple: 0.0,
            friction_scale: 1.0,
            payload: 0.0,
            seed: 1,
        }
    }
}

impl Realism {
    /// True if nothing is added: the plant is exactly the robot file's model.
    pub fn is_ideal(&self) -> bool {
        let d = Self::default();
        Self { seed: d.seed, ..*self } == d
    }

    /// True if a key acts on the torque going in or the readings coming out
    /// (delay, lag, noise, ripple), not only on the model (friction, payload).
    pub fn acts_on_signals(&self) -> bool {
        self.delay_ticks > 0 || self.motor_lag > 0.0 || self.encoder_noise > 0.0 || self.torque_ripple > 0.0
    }
}

/// Which plant the gateway drives.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The robot file's model, integrated by the gateway.
    #[default]
    Sim,
    /// The ANAT modular robot over RS-485 (real, or the virtual device on a pty).
    Anat,
    /// A plant in another process, on the mesh's iceoryx2 services
    /// (`[plant.external]`, docs/external-plant.md).
    External,
}

/// `[plant.external]`: the outside plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalSection {
    /// The plant's command line, if the launcher is to start it (empty: it
    /// is started by hand, with `--mesh NAME`). Run in the launch file's
    /// directory, with `--mesh NAME --period T --clock C --joints a,b,..
    /// --q0 x,y,..` appended; the launcher stops it with the mesh.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub command: Vec<String>,
    /// Realtime: a plant silent this long is a fault and the run stops, s
    /// (default 20 periods, at least 10 ms). Lockstep: the run's watchdog.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout: Option<f64>,
    /// How long the gateway waits for the plant's first reading, s.
    #[serde(default = "default_startup_timeout")]
    pub startup_timeout: f64,
}

impl Default for ExternalSection {
    fn default() -> Self {
        Self { command: vec![], timeout: None, startup_timeout: default_startup_timeout() }
    }
}

fn default_startup_timeout() -> f64 {
    30.0
}

/// The port name that makes the launcher start the virtual ANAT device.
pub const VIRTUAL_PORT: &str = "virtual";

/// `[plant.serial]`: the ANAT's RS-485 link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialSection {
    /// The serial device (e.g. "/dev/ttyUSB0"), or "virtual".
    pub port: String,
    /// Bits per second (8N1).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// How long after sending a frame the whole reply must be in, s
    /// (default: the frame's and the reply's line time, plus the echo's with
    /// `echo`, + 1.5 ms, at most 0.9 T). The gateway measures the reply time
    /// at start-up and raises the default to fit it, within 0.9 T.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reply_timeout: Option<f64>,
    /// The adapter echoes what the host sends (half-duplex RS-485: many USB
    /// adapters do): the host reads back its own 1 + n frame bytes before the
    /// cards' reply and checks them (default false). The gateway tells at the
    /// first frame if this does not match the line.
    #[serde(default)]
    pub echo: bool,
    /// Consecutive bad periods after which the gateway stops the motors and exits.
    #[serde(default = "default_max_bad_periods")]
    pub max_bad_periods: u32,
    /// Velocity filter and stuck-encoder detector.
    #[serde(default)]
    pub decoder: nm_anat::DecoderConfig,
    /// Per-joint wire overrides, in joint order (fewer than the joints: the rest keep the defaults).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joint: Vec<nm_anat::JointWireOverrides>,
}

fn default_baud() -> u32 {
    115_200
}
fn default_max_bad_periods() -> u32 {
    5
}

/// `[plant.virtual]`: the virtual ANAT device.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VirtualDeviceSection {
    /// Answer no sooner than the bytes would take on a real line at `baud` (default true).
    #[serde(default = "default_true")]
    pub line_rate: bool,
    /// Echo each frame's bytes back before its reply, as a half-duplex
    /// RS-485 adapter does (default false; the launch file's
    /// `[plant.serial] echo` must then be true).
    #[serde(default)]
    pub echo: bool,
    /// Faults at a rate (`rate`, `kinds`, `seed`, `late_by`).
    #[serde(default)]
    pub faults: nm_anat::FaultConfig,
    /// Faults at given plant times.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inject: Vec<Injection>,
}

/// One fault injected at plant time `at` (s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Injection {
    pub at: f64,
    pub fault: nm_anat::Fault,
}

impl Launch {
    /// The wire configuration of each ANAT card (docs/anat-protocol.md): the
    /// robot file's joint type, encoder resolution, effort, position and
    /// velocity limits, counting from the `[plant]` start position, then the
    /// `[plant.serial]` per-joint overrides. The gateway and the virtual
    /// device both take it from here, so they always agree.
    pub fn anat_wires(&self) -> Vec<nm_anat::JointWire> {
        let robot = self.robot();
        let q0 = self.q0();
        let resolutions = robot.encoder_resolutions();
        let overrides = self.plant.serial.as_ref().map_or(&[][..], |s| &s.joint[..]);
        robot
            .link
            .iter()
            .enumerate()
            .map(|(j, l)| {
                let prismatic = l.joint == crate::robot::JointKind::Prismatic;
                // Robot files without an encoder: 10 µm, or 409,600 counts per turn.
                let fallback = if prismatic { 1e-5 } else { std::f64::consts::TAU / 409_600.0 };
                let [lo, hi] = l.position_limits;
                let mut w = nm_anat::JointWire::for_joint(
                    prismatic,
                    resolutions[j].unwrap_or(fallback),
                    l.effort_limit,
                    (lo, hi),
                    l.velocity_limit,
                    q0[j],
                );
                if let Some(o) = overrides.get(j) {
                    o.apply(&mut w);
                }
                w
            })
            .collect()
    }
}
