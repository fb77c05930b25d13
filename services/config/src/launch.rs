use serde::{Deserialize, Serialize};

use nm_control::dnbc::{DnbcConfig, EkfSettings};
use nm_control::dnbs::DnbsConfig;

use crate::robot::{RobotError, RobotFile};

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
    /// The robot description file, relative to the launch file (docs/robots.md).
    pub robot: String,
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
fn default_true() -> bool {
    true
}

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

fn default_deadline() -> f64 {
    0.8
}
fn default_watchdog() -> f64 {
    2.0
}
fn default_substeps() -> u32 {
    10
}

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
    /// (default: the frame's and the reply's line time + 1.5 ms, at most 0.9 T).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reply_timeout: Option<f64>,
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

/// Which controller a joint runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Neural block control with a RHONN identifier (SPEC §4).
    Dnbc,
    /// Neural backstepping, no identifier (SPEC §5).
    Dnbs,
    /// Independent-joint PID, the classical baseline (docs/pid.md).
    Pid,
}

impl Scheme {
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Dnbc => "dnbc",
            Scheme::Dnbs => "dnbs",
            Scheme::Pid => "pid",
        }
    }
}

/// What the gateway applies to a joint whose command missed the tick's deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    /// The joint's last applied torque, held (no torque step).
    Hold,
    /// PD hold at the position where the fallback engaged, on top of the last
    /// applied torque (which was holding the load): `u_last - kp (q - q_hold) - kd dq`.
    Brake,
    /// Gravity compensation from the robot file's model plus the PD hold:
    /// `g(q) - kp (q - q_hold) - kd dq`. On the simulated plant and the
    /// virtual ANAT the model is the plant's; on a real ANAT it is the robot
    /// file's, and the launcher warns ([`Launch::model_warnings`]).
    Gravity,
    /// Zero torque (on a vertical arm the joint falls).
    Zero,
}

/// EKF settings of one network (`{ p0, q, r, eta }`, optionally `p_cap`:
/// the largest mean variance `trace(P) / L` the covariance may reach before
/// it is scaled back; default none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfSection {
    pub p0: f64,
    pub q: f64,
    pub r: f64,
    pub eta: f64,
    #[serde(default = "no_cap", skip_serializing_if = "is_no_cap")]
    pub p_cap: f64,
}

fn no_cap() -> f64 {
    f64::INFINITY
}
fn is_no_cap(v: &f64) -> bool {
    *v == f64::INFINITY
}

/// `[joint.dnbc]`: DNBC gains (see docs/dnbc.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DnbcSection {
    pub k1: f64,
    pub k2: f64,
    pub inertia: f64,
    pub beta_q: f64,
    pub beta_dq: f64,
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
    pub ekf1: EkfSection,
    pub ekf2: EkfSection,
    /// The velocity block's input gain learned on-line (docs/dnbc.md).
    #[serde(default)]
    pub gain: GainSection,
    /// Periods of actuation delay the controller compensates (0 or 1; docs/dnbc.md).
    #[serde(default)]
    pub delay_ticks: u32,
}

/// `[joint.dnbc] gain = { learn, p0, q, min, max }`: the input gain
/// `w2' = (T/inertia) g` learned on-line, `g` starting at 1 with prior
/// variance `p0`, random walk `q`, kept in `[min, max]`; `learn = false` is
/// the dissertation's fixed `w2' = T/inertia`. Every key has a default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainSection {
    pub learn: bool,
    pub p0: f64,
    pub q: f64,
    pub min: f64,
    pub max: f64,
}

impl GainSection {
    /// The controller's setting: None if `learn = false`.
    pub fn learning(&self) -> Option<nm_control::velocity::GainLearning> {
        self.learn.then_some(nm_control::velocity::GainLearning {
            p0: self.p0,
            q: self.q,
            min: self.min,
            max: self.max,
        })
    }
}

impl Default for GainSection {
    fn default() -> Self {
        let g = nm_control::velocity::GainLearning::default();
        Self { learn: true, p0: g.p0, q: g.q, min: g.min, max: g.max }
    }
}

/// `[joint.dnbs]`: DNBS gains (see docs/dnbs.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DnbsSection {
    pub k1: f64,
    pub k2: f64,
    pub inertia: f64,
    pub c1: f64,
    pub c2: f64,
    pub beta_dq: f64,
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
    pub ekf1: EkfSection,
    pub ekf2: EkfSection,
    /// The input gain learned on-line, the control scaled by it (docs/dnbs.md).
    #[serde(default)]
    pub gain: GainSection,
    /// Periods of actuation delay the controller compensates (0 or 1; docs/dnbs.md).
    #[serde(default)]
    pub delay_ticks: u32,
}

/// `[joint.pid]`: PID gains (see docs/pid.md), explicit (`kp`, `ki`, `kd`)
/// or from a bandwidth (`bandwidth` = wn, rad/s, and `damping`, default 1)
/// on `inertia`: kp = m wn², kd = 2 zeta m wn, ki = m wn³/10.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSection {
    /// Rough inertia (kg m² or kg): the bandwidth rule and the feedforward.
    pub inertia: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bandwidth: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kp: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ki: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kd: Option<f64>,
    /// Add the reference acceleration through `inertia` (default false).
    #[serde(default)]
    pub feedforward: bool,
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
}

impl PidSection {
    /// (kp, ki, kd), or the key that is wrong and why: either all three
    /// gains, or `bandwidth` (with an optional `damping`), not both.
    pub fn gains(&self) -> Result<(f64, f64, f64), (&'static str, String)> {
        match (self.bandwidth, self.kp, self.ki, self.kd) {
            (Some(wn), None, None, None) => {
                if !(wn > 0.0 && wn.is_finite()) {
                    return Err(("bandwidth", format!("must be positive and finite, got {wn}")));
                }
                let zeta = self.damping.unwrap_or(1.0);
                if !(zeta > 0.0 && zeta.is_finite()) {
                    return Err(("damping", format!("must be positive and finite, got {zeta}")));
                }
                Ok(nm_control::PidConfig::gains_from_bandwidth(self.inertia, wn, zeta))
            }
            (None, Some(kp), Some(ki), Some(kd)) if self.damping.is_none() => Ok((kp, ki, kd)),
            (Some(_), ..) => {
                Err(("bandwidth", "give either bandwidth (and damping) or kp, ki and kd, not both".to_string()))
            }
            _ => Err(("kp", "give kp, ki and kd, or bandwidth (and damping)".to_string())),
        }
    }
}

/// One `[[joint]]`, in joint order (the first is joint 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSection {
    pub scheme: Scheme,
    #[serde(default = "default_fallback")]
    pub fallback: Fallback,
    /// PD gains of the brake and gravity fallbacks (N m/rad, N m s/rad).
    #[serde(default)]
    pub brake_kp: Option<f64>,
    #[serde(default)]
    pub brake_kd: Option<f64>,
    /// This joint's restart policy (default: `[supervise] joints`).
    #[serde(default)]
    pub restart: Option<Restart>,
    /// Controller bound u0; defaults to the robot's actuator limit and may not exceed it.
    #[serde(default)]
    pub u0: Option<f64>,
    #[serde(default)]
    pub dnbc: Option<DnbcSection>,
    #[serde(default)]
    pub dnbs: Option<DnbsSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<PidSection>,
    /// The `[hosts]` entry this joint's controller runs on (default: the
    /// gateway's, `run.host`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

fn default_fallback() -> Fallback {
    Fallback::Hold
}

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
                let (text, name) = load_robot(&raw.run.robot).map_err(|e| fail(None, "run.robot", e.to_string()))?;
                RobotFile::parse(&text, &name)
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

    /// The restart policy of joint `j` (0-based).
    pub fn joint_restart(&self, j: usize) -> Restart {
        self.joint[j].restart.unwrap_or(self.supervise.joints)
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

    /// Every joint's a-priori `inertia` (DNBC and DNBS sections) multiplied
    /// by `factor`: the plant is unchanged, only what the controllers are told
    /// about it (`neuromesh sim --inertia-scale`, the robustness tests).
    /// Refused (unchanged) unless `factor` is positive and finite.
    pub fn scale_inertia(&mut self, factor: f64) -> Result<(), String> {
        if !(factor > 0.0 && factor.is_finite()) {
            return Err(format!("the inertia scale must be positive and finite, not {factor}"));
        }
        for j in &mut self.joint {
            if let Some(d) = &mut j.dnbc {
                d.inertia *= factor;
            }
            if let Some(d) = &mut j.dnbs {
                d.inertia *= factor;
            }
            if let Some(d) = &mut j.pid {
                d.inertia *= factor;
            }
        }
        Ok(())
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

    /// Number of ticks of the run: round(duration / period); `u64::MAX`
    /// for a run until stopped ([`Launch::until_stopped`]).
    pub fn ticks(&self) -> u64 {
        if self.until_stopped() {
            return u64::MAX;
        }
        (self.run.duration / self.run.period).round() as u64
    }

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

    /// `run.duration = 0`: the mesh runs until `neuromesh ctl stop`.
    pub fn until_stopped(&self) -> bool {
        self.run.duration == 0.0
    }

    /// The bound u0 of joint `j` (0-based).
    pub fn u0(&self, j: usize) -> f64 {
        let limit = self.robot().link[j].effort_limit;
        self.joint[j].u0.unwrap_or(limit)
    }

    /// The DNBS configuration of joint `j` (0-based), or [`MissingGains`] if
    /// it has no `[joint.dnbs]` section.
    pub fn dnbs_config(&self, j: usize) -> Result<DnbsConfig, MissingGains> {
        let d = self.joint[j].dnbs.ok_or(MissingGains { joint: j + 1, scheme: Scheme::Dnbs })?;
        Ok(DnbsConfig {
            k1: d.k1,
            k2: d.k2,
            u0: self.u0(j),
            inertia: d.inertia,
            c1: d.c1,
            c2: d.c2,
            beta_dq: d.beta_dq,
            ekf1: d.ekf1.into(),
            ekf2: d.ekf2.into(),
            max_abs_q: d.max_abs_q,
            max_abs_dq: d.max_abs_dq,
            gain: d.gain.learning(),
            delay_ticks: d.delay_ticks,
        })
    }

    /// The PID configuration of joint `j` (0-based): [`PidError::Missing`]
    /// without a `[joint.pid]` section, [`PidError::Gains`] if its gains
    /// are given neither way or both ways.
    pub fn pid_config(&self, j: usize) -> Result<nm_control::PidConfig, PidError> {
        let d = self.joint[j].pid.ok_or(PidError::Missing(MissingGains { joint: j + 1, scheme: Scheme::Pid }))?;
        let (kp, ki, kd) = d.gains().map_err(|(key, message)| PidError::Gains { joint: j + 1, key, message })?;
        Ok(nm_control::PidConfig {
            kp,
            ki,
            kd,
            u0: self.u0(j),
            inertia: d.inertia,
            feedforward: d.feedforward,
            max_abs_q: d.max_abs_q,
            max_abs_dq: d.max_abs_dq,
        })
    }

    /// The DNBC configuration of joint `j` (0-based), or [`MissingGains`] if
    /// it has no `[joint.dnbc]` section.
    pub fn dnbc_config(&self, j: usize) -> Result<DnbcConfig, MissingGains> {
        let d = self.joint[j].dnbc.ok_or(MissingGains { joint: j + 1, scheme: Scheme::Dnbc })?;
        let ekf = EkfSettings::from;
        Ok(DnbcConfig {
            k1: d.k1,
            k2: d.k2,
            u0: self.u0(j),
            inertia: d.inertia,
            beta_q: d.beta_q,
            beta_dq: d.beta_dq,
            ekf1: ekf(d.ekf1),
            ekf2: ekf(d.ekf2),
            max_abs_q: d.max_abs_q,
            max_abs_dq: d.max_abs_dq,
            // SPEC §6: the identifier starts where the reference starts (every
            // trajectory shape is 0 at t = 0), not where the plant is.
            chi1_0: self.trajectory().position(j, 0.0).unwrap_or(0.0),
            gain: d.gain.learning(),
            delay_ticks: d.delay_ticks,
        })
    }
}

impl From<EkfSection> for EkfSettings {
    fn from(e: EkfSection) -> Self {
        EkfSettings { p0: e.p0, q: e.q, r: e.r, eta: e.eta, p_cap: e.p_cap }
    }
}

mod error;
mod reference;
mod tune;
mod validate;

pub use reference::{parse_csv, ReferenceSection, ShapeSection, Trajectory};

pub use error::{MissingGains, ParseClockModeError, PidError, RobotReadError};

#[cfg(test)]
mod tests;
