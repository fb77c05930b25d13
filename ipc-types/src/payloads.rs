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
/// window for tick k already waiting when the state of tick k arrives.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.ReferenceWindow.v1")]
pub struct ReferenceWindow {
    /// Tick k of `x1d[0]`.
    pub tick: u64,
    /// x1d(k), x1d(k+1), x1d(k+2): rad or m.
    pub x1d: [f64; 3],
    /// Joint number, 1-based.
    pub joint: u32,
    pub _reserved: u32,
}

/// Values of [`JointCommand::status`].
pub mod command_status {
    /// The controller computed `u` from a valid measurement.
    pub const OK: u32 = 0;
    /// The measurement was rejected (NaN/Inf or implausible); `u` is the controller's safe output.
    pub const MEASUREMENT_REJECTED: u32 = 1;
    /// The controller had no reference for this tick and held its previous output.
    pub const NO_REFERENCE: u32 = 2;
}

/// Controller i → gateway (and observers): the torque for tick k with diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.JointCommand.v1")]
pub struct JointCommand {
    /// The tick this command answers.
    pub tick: u64,
    /// Torque (N m) or force (N), already bounded by the controller to |u| <= u0.
    pub u: f64,
    /// Identifier estimate chi1(k) of the position (DNBC); NaN where the scheme has none.
    pub chi1: f64,
    /// Identifier estimate chi2(k) of the velocity (DNBC); NaN where the scheme has none.
    pub chi2: f64,
    /// Tracking error x1(k) - x1d(k) as the controller saw it.
    pub tracking_error: f64,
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

/// How the gateway drove a joint during a tick ([`PlantState::mode`]).
pub mod joint_mode {
    /// The joint's controller command for this tick was applied.
    pub const CONTROLLER: u8 = 0;
    /// The command missed the deadline: the joint's safe (fallback) command was applied.
    pub const FALLBACK: u8 = 1;
}

/// Gateway → launcher and observers, once per tick: the whole plant.
///
/// Carries the true state (simulation) next to the measured one, so results are
/// computed off the critical path by whoever subscribes.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.PlantState.v1")]
pub struct PlantState {
    /// Tick k; the state is the one at t = k T, before `u` was applied.
    pub tick: u64,
    /// t = k T, s.
    pub time: f64,
    /// Time from publishing the joint states to the last command in, ns (0 if a joint missed).
    pub round_trip_ns: u64,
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
    /// Cumulative deadline misses per joint up to and including this tick.
    pub misses: [u32; MAX_JOINTS],
    /// [`joint_mode`] per joint for this tick.
    pub mode: [u8; MAX_JOINTS],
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
            q: [0.0; MAX_JOINTS],
            dq: [0.0; MAX_JOINTS],
            q_meas: [0.0; MAX_JOINTS],
            dq_meas: [0.0; MAX_JOINTS],
            u: [0.0; MAX_JOINTS],
            chi1: [f64::NAN; MAX_JOINTS],
            misses: [0; MAX_JOINTS],
            mode: [joint_mode::CONTROLLER; MAX_JOINTS],
            joints: joints as u32,
            flags: 0,
        }
    }
}
