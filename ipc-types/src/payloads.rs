//! The fixed-size `#[repr(C)]` payloads exchanged over iceoryx2.
//!
//! Every payload is plain data (no pointers, no heap, no `Drop`) with a versioned
//! type name: a process built from another wire version refuses to connect
//! (`IncompatibleTypes`) instead of misreading bytes. Bump the `.vN` suffix of a
//! type name whenever its layout changes.
//!
//! Joints are numbered from 1 on the wire and in every user-facing message, as
//! in the dissertation; array slots in the all-joints payloads are 0-based.

use iceoryx2::prelude::ZeroCopySend;

/// Largest number of joints a mesh carries (the PA10-7CE has 7).
pub const MAX_JOINTS: usize = 8;

/// Bits of [`JointState::flags`].
pub mod state_flags {
    /// The gateway stops after this tick: controllers may exit after answering it.
    pub const LAST_TICK: u32 = 1 << 0;
    /// This joint's reading is not new this tick (its serial reply was bad):
    /// the position is held, the velocity extrapolated. A controller must
    /// not learn from it, nor from a prediction made from it.
    pub const STALE: u32 = 1 << 1;
    /// Lockstep, plant/state: this tick's commands were all in, but the
    /// answer count said not (a controller died between publishing its
    /// command and counting it in); the gateway found them at its
    /// once-a-period look, not by a wake-up.
    pub const FOUND_BY_TIMED_LOOK: u32 = 1 << 2;
    /// plant/state: the plant's reading of this tick came more than one of
    /// its periods after the one before (a plant with its own clock ran
    /// periods on held torques: it was late, or the gateway was).
    pub const PLANT_SKIPPED: u32 = 1 << 3;
    /// joint/i/state: the gateway's limit law has this joint (it crossed a
    /// position or velocity limit, `[supervise] on_limit`): the controller's
    /// command is not applied, and it must not learn from this tick.
    pub const LIMIT: u32 = 1 << 4;
}

/// Gateway → controller i, once per tick: what the joint's sensors read.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.JointState.v2")]
pub struct JointState {
    /// Tick index k (t = k T).
    pub tick: u64,
    /// Simulation (or hardware) time t = k T, s.
    pub time: f64,
    /// Measured position x1 = q_i: rad, or m for a prismatic joint.
    pub q: f64,
    /// Measured velocity x2 = dq_i (numerical differentiation on the 2-DOF arm).
    pub dq: f64,
    /// The torque the gateway actually applied during [k-1, k): the joint's own
    /// command, or its fallback after a miss (NaN at tick 0).
    pub u_applied: f64,
    /// Sample period T, s (so a controller never assumes it).
    pub period: f64,
    /// Joint number, 1-based.
    pub joint: u32,
    /// [`state_flags`] bits.
    pub flags: u32,
}

/// Reference generator → controller i: the desired position at k, k+1, k+2.
///
/// The generator publishes these ahead of the plant, so a controller finds the
/// window for tick k already waiting when the state of tick k arrives. A
/// motion command republishes the windows it changes with a higher
/// `revision`: a controller keeps, per tick, the window of the highest
/// revision it has received (docs/reference.md, "Revisable windows").
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.ReferenceWindow.v2")]
pub struct ReferenceWindow {
    /// Tick k of `x1d[0]`.
    pub tick: u64,
    /// x1d(k), x1d(k+1), x1d(k+2): rad or m.
    pub x1d: [f64; 3],
    /// Joint number, 1-based.
    pub joint: u32,
    /// The motion commands applied to the plan this window is from (0: the
    /// launch file's reference); a window replaces one of the same tick
    /// only if its revision is not lower.
    pub revision: u32,
}

impl ReferenceWindow {
    /// Whether this window replaces `held`: another tick's (a ring slot
    /// reused), or the same tick's of no higher revision.
    pub fn replaces(&self, held: &ReferenceWindow) -> bool {
        held.tick != self.tick || self.revision >= held.revision
    }
}

/// Values of [`JointCommand::status`].
pub mod command_status {
    /// The controller computed `u` from a valid measurement.
    pub const OK: u32 = 0;
    /// The measurement was rejected (NaN/Inf or implausible); `u` is the controller's safe output.
    pub const MEASUREMENT_REJECTED: u32 = 1;
    /// The controller had no reference for this tick and held its previous output.
    pub const NO_REFERENCE: u32 = 2;
    /// [`super::PlantState::status`]: no command of this tick came in (the
    /// joint's fallback ran).
    pub const NO_COMMAND: u32 = 255;

    /// The status in words (events.log, the viewer).
    pub fn describe(status: u32) -> &'static str {
        match status {
            OK => "computed from its measurement",
            MEASUREMENT_REJECTED => "measurement rejected (implausible or not finite): output held, nothing learned",
            NO_REFERENCE => "no reference window in time: output held, nothing learned",
            NO_COMMAND => "no command",
            _ => "unknown status",
        }
    }
}

/// Controller i → gateway (and observers): the torque for tick k with diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.JointCommand.v2")]
pub struct JointCommand {
    /// The tick this command answers.
    pub tick: u64,
    /// Torque (N m) or force (N), already bounded by the controller to |u| <= u0.
    pub u: f64,
    /// Identifier estimate chi1(k) of the position (DNBC); NaN where the scheme has none.
    pub chi1: f64,
    /// Identifier estimate chi2(k) of the velocity (DNBC); NaN where the scheme has none.
    pub chi2: f64,
    /// Identification error of the position block x1(k) - chi1(k).
    pub ident_error: f64,
    /// Sliding surface / second-block error.
    pub surface: f64,
    /// EKF health: sum over the joint's networks of trace(P).
    pub trace_p: f64,
    /// EKF health: Euclidean norm of all the joint's weights.
    pub weight_norm: f64,
    /// Joint number, 1-based.
    pub joint: u32,
    /// [`command_status`] value.
    pub status: u32,
}

impl JointCommand {
    /// A command that carries only a torque (the diagnostics NaN): what a
    /// transport without them (the bench's socket baseline) hands the gateway.
    pub fn torque(tick: u64, joint: u32, u: f64) -> Self {
        let nan = f64::NAN;
        Self {
            tick,
            u,
            chi1: nan,
            chi2: nan,
            ident_error: nan,
            surface: nan,
            trace_p: nan,
            weight_norm: nan,
            joint,
            status: command_status::OK,
        }
    }
}

/// How the gateway drove a joint during a tick ([`PlantState::mode`]).
pub mod joint_mode {
    /// The joint's controller command for this tick was applied.
    pub const CONTROLLER: u8 = 0;
    /// The command missed the deadline (or the controller is not yet trusted
    /// again): the joint's fallback was applied.
    pub const FALLBACK: u8 = 1;
    /// The applied torque is slewing from the fallback's to the controller's.
    pub const HANDOVER: u8 = 2;
    /// The gateway's limit law (a position or velocity limit was crossed).
    pub const LIMIT: u8 = 3;
}

/// Gateway → launcher and observers, once per tick: the whole plant.
///
/// Carries the true state (simulation) next to the measured one, so results are
/// computed off the critical path by whoever subscribes.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.PlantState.v6")]
pub struct PlantState {
    /// Tick k; the state is the one at t = k T, before `u` was applied.
    pub tick: u64,
    /// t = k T, s.
    pub time: f64,
    /// Time from publishing the joint states to the last command in, ns (0 if a joint missed).
    pub round_trip_ns: u64,
    /// Realtime: how long after the tick's due time the gateway published the
    /// joint states, ns (its own wake-up and read; 0 in lockstep). A miss
    /// with a large value was the gateway's, not the controller's.
    pub publish_late_ns: u64,
    /// Realtime, on a tick whose commands were not all in by the deadline:
    /// how long after the deadline the gateway stopped waiting for them, ns
    /// (its timer's wake-up; 0 on every other tick and in lockstep).
    pub wait_past_deadline_ns: u64,
    /// True positions (simulation) or measured ones (hardware).
    pub q: [f64; MAX_JOINTS],
    /// True velocities (simulation) or measured ones (hardware).
    pub dq: [f64; MAX_JOINTS],
    /// What the controllers were sent.
    pub q_meas: [f64; MAX_JOINTS],
    pub dq_meas: [f64; MAX_JOINTS],
    /// The torque applied during [k, k+1), after the gateway's own limit.
    pub u: [f64; MAX_JOINTS],
    /// The controllers' identifier estimate chi1(k) (NaN under fallback or without identifier).
    pub chi1: [f64; MAX_JOINTS],
    /// The controllers' identifier estimate chi2(k) of the velocity (NaN as chi1).
    pub chi2: [f64; MAX_JOINTS],
    /// The controllers' sliding surface / second-block error (NaN under fallback).
    pub surface: [f64; MAX_JOINTS],
    /// The controllers' identification error (NaN under fallback or without identifier).
    pub ident_error: [f64; MAX_JOINTS],
    /// EKF health: trace of the covariance P, and the weight vector's norm (NaN under fallback).
    pub trace_p: [f64; MAX_JOINTS],
    pub weight_norm: [f64; MAX_JOINTS],
    /// Motor current the cards measured, A (the serial ANAT; NaN for a plant without a current sensor).
    pub current: [f64; MAX_JOINTS],
    /// Cumulative deadline misses per joint up to and including this tick.
    pub misses: [u32; MAX_JOINTS],
    /// Hardware link: cumulative replies per joint that were bad (short,
    /// late, wrong length, implausible) and not used; 0 for a simulated plant.
    pub bad_replies: [u32; MAX_JOINTS],
    /// [`joint_mode`] per joint for this tick.
    pub mode: [u8; MAX_JOINTS],
    /// The [`command_status`] of each joint's command this tick
    /// (`NO_COMMAND` where none came in).
    pub status: [u8; MAX_JOINTS],
    /// Number of joints in use.
    pub joints: u32,
    /// [`state_flags`] bits (LAST_TICK on the final tick).
    pub flags: u32,
}

/// Kinds of process in a mesh ([`Ready::kind`]).
pub mod process_kind {
    pub const GATEWAY: u32 = 1;
    pub const JOINT: u32 = 2;
    pub const REFERENCE: u32 = 3;
    pub const LOGGER: u32 = 4;
    /// The bridge of a mesh across hosts (docs/distributed.md).
    pub const BRIDGE: u32 = 5;
}

/// Every process → gateway and launcher: "my ports are up".
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.Ready.v1")]
pub struct Ready {
    /// [`process_kind`] value.
    pub kind: u32,
    /// Joint number for a controller, 0 otherwise.
    pub joint: u32,
    /// Operating-system process id.
    pub pid: u32,
    pub _reserved: u32,
}

impl PlantState {
    /// An all-zero state for `joints` joints (chi1 NaN: nothing estimated yet).
    pub fn empty(joints: usize) -> Self {
        Self {
            tick: 0,
            time: 0.0,
            round_trip_ns: 0,
            publish_late_ns: 0,
            wait_past_deadline_ns: 0,
            q: [0.0; MAX_JOINTS],
            dq: [0.0; MAX_JOINTS],
            q_meas: [0.0; MAX_JOINTS],
            dq_meas: [0.0; MAX_JOINTS],
            u: [0.0; MAX_JOINTS],
            chi1: [f64::NAN; MAX_JOINTS],
            chi2: [f64::NAN; MAX_JOINTS],
            surface: [f64::NAN; MAX_JOINTS],
            ident_error: [f64::NAN; MAX_JOINTS],
            trace_p: [f64::NAN; MAX_JOINTS],
            weight_norm: [f64::NAN; MAX_JOINTS],
            current: [f64::NAN; MAX_JOINTS],
            misses: [0; MAX_JOINTS],
            bad_replies: [0; MAX_JOINTS],
            mode: [joint_mode::CONTROLLER; MAX_JOINTS],
            status: [command_status::NO_COMMAND as u8; MAX_JOINTS],
            joints: joints as u32,
            flags: 0,
        }
    }
}

/// Kinds of [`MeshEvent`].
pub mod event_kind {
    /// A joint's command missed the deadline: its fallback is applied (value: tick of the first miss).
    pub const FALLBACK_ENGAGED: u32 = 1;
    /// A joint's controller has control again, after the bumpless hand-over (value: fallback ticks).
    pub const CONTROL_RESTORED: u32 = 2;
    /// A process exited (value: exit code, or -signal).
    pub const PROCESS_EXITED: u32 = 3;
    /// A process was started again by the supervisor (value: restarts so far).
    pub const PROCESS_RESTARTED: u32 = 4;
    /// A controller resumed from a snapshot (value: the snapshot's tick).
    pub const WARM_START: u32 = 5;
    /// A controller started with nothing learned (value: 1 if a snapshot was refused).
    pub const COLD_START: u32 = 6;
    /// The gateway stopped the motors and latched a plant fault (joint: the
    /// joint concerned, 0 for the link; value: a [`plant_fault`] code).
    pub const PLANT_FAULT: u32 = 7;
    /// A motion command was accepted (tick: the tick it starts at; joint: 0;
    /// value: the plant time it ends, s).
    pub const MOTION: u32 = 8;
    /// `ctl set`: a controller took a gain change (tick: the first tick it
    /// computed with it; joint; value: the new value; detail: the gain's
    /// code, [`super::GAIN_KEYS`]). Published by the launcher on the
    /// controller's acknowledgement.
    pub const GAIN_CHANGED: u32 = 9;
    /// A (re)started controller was built with a gain the launcher passed
    /// it, an earlier `ctl set` (tick 0: from its first tick; joint; value;
    /// detail: the gain's code). Published by the controller.
    pub const GAIN_RESTORED: u32 = 10;
    /// The link to another host of the mesh is lost (its bridge gone or the
    /// network down): its joints are on their fallbacks until it returns
    /// (joint: the host's first joint; value: its joints; detail: the host's
    /// index in the launch file's `[hosts]`, by name). Published by the bridge.
    pub const HOST_LOST: u32 = 11;
    /// Another host's bridge is reachable (again); fields as [`HOST_LOST`].
    pub const HOST_UP: u32 = 12;
    /// A joint's controller answered with a status other than OK (value:
    /// the [`super::command_status`]; tick: the first such tick; detail 0),
    /// or such a run of ticks ended (tick: its last; detail: its length in
    /// ticks). Published by the launcher, from plant/state.
    pub const CONTROLLER_STATUS: u32 = 13;
    /// A joint crossed one of the gateway's limits and its limit law took it
    /// (joint; value: by how much it was past the limit, rad, m or rad/s;
    /// detail: a [`super::limit`] code). Published by the gateway.
    pub const LIMIT_CROSSED: u32 = 14;
    /// A controller back after ticks it did not control rejoins its
    /// reference along a planned path (joint; value: how long the path
    /// takes, s; detail: its offset's peak speed, mrad/s or mm/s).
    /// Published by the controller.
    pub const REJOIN: u32 = 15;

    /// A [`REJOIN`] event (its path's duration, s; its offset's peak speed,
    /// the event's detail in thousandths), for logs.
    pub fn rejoin_text(duration: f64, peak_milli: u32) -> String {
        format!(
            "back under its controller: rejoins its reference over {duration:.2} s, at most {:.3} rad/s off \
             the reference's own speed",
            peak_milli as f64 * 1e-3
        )
    }
}

/// Codes of [`event_kind::LIMIT_CROSSED`] events: which limit.
pub mod limit {
    /// The position limit below (the robot file's lower limit plus the margin).
    pub const POSITION_LOW: u32 = 1;
    /// The position limit above (the upper limit minus the margin).
    pub const POSITION_HIGH: u32 = 2;
    /// The velocity limit (the robot file's, either way).
    pub const VELOCITY: u32 = 3;

    /// What a code means, for logs.
    pub fn describe(code: u32) -> &'static str {
        match code {
            POSITION_LOW => "lower position limit",
            POSITION_HIGH => "upper position limit",
            VELOCITY => "velocity limit",
            _ => "unknown limit",
        }
    }

    /// A crossing event (code, by how much), for logs: a position limit not
    /// yet crossed (by 0) was tripped by the stop distance, the joint too
    /// fast to stop before it.
    pub fn crossing(code: u32, excess: f64) -> String {
        if code != VELOCITY && excess == 0.0 {
            format!("cannot stop before its {}", describe(code))
        } else {
            format!("crossed its {} by {excess:.4}", describe(code))
        }
    }
}

/// The gains `ctl set` may change, by code (the code is the index + 1):
/// the spellings of `nm_control::Gain` (a test in the joint crate holds the
/// two together; this crate depends on iceoryx2 only).
pub const GAIN_KEYS: [&str; 11] =
    ["k1", "k2", "ekf1.q", "ekf1.r", "ekf1.eta", "ekf2.q", "ekf2.r", "ekf2.eta", "kp", "ki", "kd"];

/// The key of gain code `code` ("?" for none).
pub fn gain_key(code: u32) -> &'static str {
    (code as usize).checked_sub(1).and_then(|i| GAIN_KEYS.get(i)).copied().unwrap_or("?")
}

/// Codes of [`event_kind::PLANT_FAULT`] events.
pub mod plant_fault {
    /// The simulated plant's integration failed.
    pub const INTEGRATION: u32 = 1;
    /// The serial device is gone (hang-up, I/O error).
    pub const LINK_LOST: u32 = 2;
    /// Too many consecutive bad periods on the link.
    pub const BAD_PERIODS: u32 = 3;
    /// A joint left its workspace limits.
    pub const WORKSPACE: u32 = 4;
    /// A joint's limit switch tripped.
    pub const LIMIT_SWITCH: u32 = 5;
    /// A joint's encoder stopped counting under a large command.
    pub const ENCODER_STUCK: u32 = 6;
    /// A command that was not finite reached the link (never sent).
    pub const NON_FINITE_COMMAND: u32 = 7;
    /// The plant fell silent: no reading within its timeout (an outside
    /// plant that died or hung, a driver thread that stalled).
    pub const SILENT: u32 = 8;
    /// The plant broke the plant interface's rules (a torque before a
    /// reading, the wrong number of joints, a reading out of sequence).
    pub const PROTOCOL: u32 = 9;
    /// The plant stopped on a fault of its own that has no code here (its
    /// message says what).
    pub const OTHER: u32 = 10;

    /// What a code means, for logs.
    pub fn describe(code: u32) -> &'static str {
        match code {
            INTEGRATION => "plant integration failed",
            LINK_LOST => "serial link lost",
            BAD_PERIODS => "too many consecutive bad periods on the serial link",
            WORKSPACE => "workspace limit exceeded",
            LIMIT_SWITCH => "limit switch tripped",
            ENCODER_STUCK => "encoder stuck",
            NON_FINITE_COMMAND => "non-finite command refused",
            SILENT => "the plant fell silent",
            PROTOCOL => "the plant broke the plant interface's rules",
            OTHER => "the plant stopped on a fault of its own",
            _ => "unknown plant fault",
        }
    }
}

/// Anyone → launcher and observers: something happened in the mesh.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.MeshEvent.v2")]
pub struct MeshEvent {
    /// Plant tick when it happened (the latest known to the sender).
    pub tick: u64,
    /// [`event_kind`] value.
    pub kind: u32,
    /// Joint concerned, 1-based (0: none).
    pub joint: u32,
    /// Kind-specific value.
    pub value: f64,
    /// Kind-specific code (the gain of GAIN_CHANGED, GAIN_RESTORED), else 0.
    pub detail: u32,
    pub _reserved: u32,
}

impl MeshEvent {
    /// An event without a detail code.
    pub fn new(tick: u64, kind: u32, joint: u32, value: f64) -> Self {
        Self { tick, kind, joint, value, detail: 0, _reserved: 0 }
    }
}

/// Commands of [`CtlRequest::command`].
pub mod ctl_command {
    pub const STATUS: u32 = 1;
    pub const KILL: u32 = 2;
    pub const RESTART: u32 = 3;
    pub const STOP: u32 = 4;
    /// A minimum-jerk move to rest at [`MotionRequest::to`] over its duration.
    pub const MOVE: u32 = 5;
    /// Follow the waypoint file [`MotionRequest::path`] from now on.
    pub const FOLLOW: u32 = 6;
    /// Come to rest over [`MotionRequest::duration`] (0: the default).
    pub const HOLD: u32 = 7;
    /// Change a gain of joint [`CtlRequest::joint`]'s controller ([`CtlRequest::tune`]).
    pub const SET: u32 = 8;
}

/// `neuromesh ctl` → launcher.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.CtlRequest.v3")]
pub struct CtlRequest {
    /// [`ctl_command`] value.
    pub command: u32,
    /// Joint for KILL / RESTART / SET, 1-based.
    pub joint: u32,
    /// MOVE / FOLLOW / HOLD: the motion (forwarded to the reference generator).
    pub motion: MotionRequest,
    /// SET: the gain and its value (checked by the launcher, then forwarded
    /// to the joint's controller on `joint/<i>/tune`).
    pub tune: TuneRequest,
}

impl CtlRequest {
    /// A command without a motion or a gain.
    pub fn new(command: u32, joint: u32) -> Self {
        Self { command, joint, motion: MotionRequest::new(command), tune: TuneRequest::new("", f64::NAN) }
    }
}

/// Longest gain key a [`TuneRequest`] carries, bytes.
pub const TUNE_KEY_LEN: usize = 16;

/// Launcher → controller i (`joint/<i>/tune`): change a gain from the next tick on.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.TuneRequest.v1")]
pub struct TuneRequest {
    /// The new value.
    pub value: f64,
    /// The gain's key as `ctl set` spells it ([`GAIN_KEYS`]), NUL-padded.
    pub key: [u8; TUNE_KEY_LEN],
}

impl TuneRequest {
    pub fn new(key: &str, value: f64) -> Self {
        Self { value, key: put_str(key) }
    }
}

/// Controller i → launcher: a gain change taken or refused.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.TuneReply.v1")]
pub struct TuneReply {
    /// 1 if taken.
    pub ok: u32,
    /// The gain's code ([`GAIN_KEYS`]; 0 if the key was not one).
    pub gain: u32,
    /// Taken: the first tick whose command was computed with it.
    pub tick: u64,
    /// The value in force now (the new one if taken), as the controller reads it back.
    pub value: f64,
    /// The value before.
    pub previous: f64,
    /// Refused: why, NUL-padded UTF-8.
    pub message: [u8; 192],
}

/// Longest path of a waypoint file a FOLLOW carries, bytes.
pub const MOTION_PATH_LEN: usize = 512;

/// Launcher → reference generator (`reference/motion`): a motion command.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.MotionRequest.v1")]
pub struct MotionRequest {
    /// [`ctl_command`] MOVE, FOLLOW or HOLD.
    pub command: u32,
    /// MOVE: entries of `to` in use.
    pub count: u32,
    /// MOVE: target positions, rad or m.
    pub to: [f64; MAX_JOINTS],
    /// MOVE, HOLD: seconds (HOLD: 0 for the default); FOLLOW: the blend to the first row, s.
    pub duration: f64,
    /// FOLLOW: absolute path of the waypoint CSV, NUL-padded UTF-8.
    pub path: [u8; MOTION_PATH_LEN],
}

impl MotionRequest {
    /// An empty request of `command`.
    pub fn new(command: u32) -> Self {
        Self { command, count: 0, to: [0.0; MAX_JOINTS], duration: 0.0, path: [0; MOTION_PATH_LEN] }
    }
}

/// Reference generator → launcher: a motion command accepted or refused.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.MotionReply.v1")]
pub struct MotionReply {
    /// 1 if accepted.
    pub ok: u32,
    /// Accepted: its index in the run's `motion.json` (0-based).
    pub edit: u32,
    /// Accepted: the tick it starts at and the tick it ends at.
    pub start_tick: u64,
    pub end_tick: u64,
    /// Refused: why, NUL-padded UTF-8.
    pub message: [u8; 256],
}

/// A client → reference generator: a joint-position setpoint of a stream
/// (`reference/setpoints`; `neuromesh ctl stream`, `examples/python/stream_setpoints.py`).
/// The generator turns the newest into a smooth reference to rest at it
/// (docs/reference.md, "Streamed setpoints").
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.Setpoint.v1")]
pub struct Setpoint {
    /// The client's count from 0: a gap is setpoints lost on the way.
    pub seq: u64,
    /// When the client took it, s on a clock of its own (a file's t column,
    /// the client's monotonic clock): its velocity and its age are taken
    /// from these, not from when it arrived.
    pub t: f64,
    /// Entries of `q` in use: the robot's joint count.
    pub count: u32,
    /// [`setpoint_flags`] bits.
    pub flags: u32,
    /// Target positions, rad or m.
    pub q: [f64; MAX_JOINTS],
}

/// Bits of [`Setpoint::flags`] and [`SetpointApplied::flags`].
pub mod setpoint_flags {
    /// The stream's last setpoint.
    pub const END: u32 = 1 << 0;
    /// (applied) The first setpoint of a stream: none came for a second before.
    pub const FIRST: u32 = 1 << 1;
}

impl Setpoint {
    /// A setpoint of `q` (at most MAX_JOINTS entries are kept).
    pub fn new(seq: u64, t: f64, q: &[f64], flags: u32) -> Self {
        let mut to = [0.0; MAX_JOINTS];
        let n = q.len().min(MAX_JOINTS);
        to[..n].copy_from_slice(&q[..n]);
        Self { seq, t, count: n as u32, flags, q: to }
    }

    /// The targets in use.
    pub fn targets(&self) -> &[f64] {
        &self.q[..(self.count as usize).min(MAX_JOINTS)]
    }
}

/// Reference generator → launcher (and observers): a streamed setpoint
/// applied to the reference (`reference/applied`), so the launcher takes
/// the figures against the same reference.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.SetpointApplied.v1")]
pub struct SetpointApplied {
    /// The setpoint's own count.
    pub seq: u64,
    /// The tick the motion to it starts at and the tick it comes to rest.
    pub start_tick: u64,
    pub end_tick: u64,
    /// The motion to it (nm_trajectory::Motion::Setpoint): reach `q` with
    /// `velocity` and `acceleration` in `duration` s, then come to rest over `stop` s.
    pub duration: f64,
    pub stop: f64,
    /// Ticks from the plant's tick when the generator took it to its first changed one.
    pub latency_ticks: u64,
    /// Setpoints that came since the last one applied and were replaced by a newer one.
    pub coalesced: u32,
    /// [`setpoint_flags`] bits.
    pub flags: u32,
    /// Entries of `q` in use.
    pub count: u32,
    pub _reserved: u32,
    pub q: [f64; MAX_JOINTS],
    pub velocity: [f64; MAX_JOINTS],
    pub acceleration: [f64; MAX_JOINTS],
}

/// Most processes a status reply lists.
pub const MAX_PROCESSES: usize = MAX_JOINTS + 4;

/// States of [`ProcessStatus::state`].
pub mod process_state {
    pub const STARTING: u32 = 1;
    pub const RUNNING: u32 = 2;
    /// Exited; waiting out the restart back-off.
    pub const BACKOFF: u32 = 3;
    /// Exited for good (policy, limit, or the mesh is ending).
    pub const STOPPED: u32 = 4;
}

/// One process in a status reply.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ProcessStatus {
    /// "gateway", "reference", "joint 3", NUL-padded.
    pub name: [u8; 16],
    /// [`process_state`] value.
    pub state: u32,
    pub pid: u32,
    pub restarts: u32,
    /// Joint, 1-based (0: not a controller).
    pub joint: u32,
    /// Ticks this joint spent under its fallback so far.
    pub fallback_ticks: u64,
    /// Last fault, e.g. "killed by signal 9 at t = 5.00 s", NUL-padded UTF-8.
    pub last_fault: [u8; 96],
    /// [`gains_state`] of `gains`.
    pub gains_state: u32,
    pub _reserved: u32,
    /// The gains `ctl set` changed on this joint, e.g. "k2 = 0.3, ekf2.r = 300", NUL-padded UTF-8.
    pub gains: [u8; 96],
}

/// States of [`ProcessStatus::gains`].
pub mod gains_state {
    /// No gain changed: the launch file's.
    pub const LAUNCH_FILE: u32 = 0;
    /// The running controller took every change listed (it acknowledged
    /// them, or was built with them and said so).
    pub const IN_FORCE: u32 = 1;
    /// The controller is (re)starting with them and has not said so yet.
    pub const PENDING: u32 = 2;
}

/// Where the last accepted motion command stands (in every [`CtlResponse`],
/// for `neuromesh ctl move --wait`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct MotionProgress {
    /// The tick the last accepted motion command starts at, and the tick it
    /// ends at (both 0 before the first).
    pub start_tick: u64,
    pub end_tick: u64,
    /// Joints in use.
    pub joints: u32,
    pub _reserved: u32,
    /// Each joint's position at [`CtlResponse::tick`] (true in simulation,
    /// measured on hardware), rad or m.
    pub q: [f64; MAX_JOINTS],
    /// Each joint's largest |q − reference| from `start_tick` to
    /// [`CtlResponse::tick`]: its path error, rad or m.
    pub path_error: [f64; MAX_JOINTS],
}

impl MotionProgress {
    pub const NONE: Self = Self {
        start_tick: 0,
        end_tick: 0,
        joints: 0,
        _reserved: 0,
        q: [0.0; MAX_JOINTS],
        path_error: [0.0; MAX_JOINTS],
    };
}

/// Launcher → `neuromesh ctl`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.CtlResponse.v4")]
pub struct CtlResponse {
    /// 1 if the command was carried out.
    pub ok: u32,
    /// Entries of `processes` in use.
    pub count: u32,
    /// Current plant tick.
    pub tick: u64,
    pub processes: [ProcessStatus; MAX_PROCESSES],
    /// The last motion command's progress.
    pub motion: MotionProgress,
    /// What was done, or why not, NUL-padded UTF-8.
    pub message: [u8; 320],
}

/// Copy `s` into a NUL-padded fixed buffer, cut at a character boundary.
pub fn put_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = s.len().min(N);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&s.as_bytes()[..end]);
    out
}

/// The text of a NUL-padded buffer.
pub fn get_str(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

impl ProcessStatus {
    pub const EMPTY: Self = Self {
        name: [0; 16],
        state: 0,
        pid: 0,
        restarts: 0,
        joint: 0,
        fallback_ticks: 0,
        last_fault: [0; 96],
        gains_state: gains_state::LAUNCH_FILE,
        _reserved: 0,
        gains: [0; 96],
    };
}
