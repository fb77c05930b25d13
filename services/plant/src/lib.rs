//! The plant interface: what the gateway ticks, whatever drives the arm — the
//! project's simulator, the ANAT over RS-485, an outside plant in another
//! process, or a lab's own driver in a crate of its own (docs/robots.md,
//! "Driving your own arm").
//!
//! A plant reads the joints, takes the torques, and stops safely. It holds no
//! model of the arm: what the controllers and the gateway's fallbacks know
//! of the arm comes from the robot file, never from the plant (a simulator's
//! truth is not something a real controller could ask). Every method is
//! required: nothing a backend leaves out is silently defaulted.
//!
//! Each period, strictly alternating: [`Plant::read`], then [`Plant::write`].
//! The [`Guard`] keeps those rules for a plant, in one place, and
//! [`conformance`] is the suite every plant must pass.

#![forbid(unsafe_code)]

pub mod conformance;
mod guard;

pub use guard::Guard;

/// Who paces the periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// The caller: each [`Plant::write`] applies the torques over one period
    /// (a simulator integrates it; a serial link exchanges one frame), and
    /// the gateway's clock (realtime) or nothing (lockstep) spaces them.
    Caller,
    /// The plant's own clock: [`Plant::read`] blocks until the plant's next
    /// reading, and the gateway's tick starts when it arrives — as real
    /// hardware with its own servo clock paces its host.
    Plant,
}

/// One period's readings, filled by [`Plant::read`]. Allocated once for
/// the plant's joint count ([`Readings::new`]); nothing is allocated per period.
#[derive(Debug, Clone, PartialEq)]
pub struct Readings {
    /// The plant's time of this reading, s: k T for its k-th period.
    pub time: f64,
    /// Measured positions: rad, or m for a prismatic joint.
    pub q: Vec<f64>,
    /// Measured velocities; NaN where the plant has no velocity sensor
    /// (the gateway then differentiates the position).
    pub dq: Vec<f64>,
    /// Measured motor currents, A; NaN where not measured.
    pub current: Vec<f64>,
    /// Whether each joint's reading is new this period (false: the plant
    /// could not measure it and holds the last one; a controller must not
    /// learn from it).
    pub fresh: Vec<bool>,
    /// Per joint, the readings so far that were bad and not used
    /// (cumulative; a link's short or late replies).
    pub bad: Vec<u32>,
    /// Periods since the last reading that did not run on the torques
    /// written for them: 0 when the reading came one period on and the
    /// last write was applied (always, for a caller-paced plant); more when
    /// a plant with its own clock ran periods on held torques (it, or the
    /// mesh, was late). A controller must not learn across them.
    pub skipped: u32,
}

impl Readings {
    /// Readings of `n` joints: nothing measured yet (NaN), all fresh.
    pub fn new(n: usize) -> Self {
        Self {
            time: 0.0,
            q: vec![f64::NAN; n],
            dq: vec![f64::NAN; n],
            current: vec![f64::NAN; n],
            fresh: vec![true; n],
            bad: vec![0; n],
            skipped: 0,
        }
    }

    /// Joints read.
    pub fn joints(&self) -> usize {
        self.q.len()
    }
}

/// What kind of fault stopped a plant. The codes are the wire's
/// (`ipc_types::plant_fault`; a test in the gateway holds them equal).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// A simulator's integration failed (a non-finite state).
    Integration = 1,
    /// The device or the link to it is gone.
    LinkLost = 2,
    /// Too many consecutive bad periods on a link.
    BadPeriods = 3,
    /// A joint left its workspace.
    Workspace = 4,
    /// A joint's limit switch tripped.
    LimitSwitch = 5,
    /// A joint's encoder stopped counting under a large command.
    EncoderStuck = 6,
    /// A torque that was not finite was refused (never applied).
    NonFiniteCommand = 7,
    /// The plant fell silent (no reading within its timeout).
    Silent = 8,
    /// The plant interface's rules were broken (a write before a read, the
    /// wrong number of joints, a reading out of sequence).
    Protocol = 9,
    /// A fault of the plant's own with no other kind (the message says).
    Other = 10,
}

impl FaultKind {
    /// The wire code.
    pub fn code(self) -> u32 {
        self as u32
    }

    /// The kind of a wire code (an unknown one is [`FaultKind::Other`]).
    pub fn from_code(code: u32) -> Self {
        use FaultKind::*;
        [Integration, LinkLost, BadPeriods, Workspace, LimitSwitch, EncoderStuck, NonFiniteCommand, Silent, Protocol]
            .into_iter()
            .find(|k| k.code() == code)
            .unwrap_or(Other)
    }
}

/// Why a plant stopped: the joint (1-based; 0: the plant or link as a
/// whole), the kind, and the full message for the user (naming the device
/// or process, the joint, and what to do where known).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantFault {
    pub joint: u32,
    pub kind: FaultKind,
    pub message: String,
}

impl PlantFault {
    pub fn new(joint: u32, kind: FaultKind, message: impl Into<String>) -> Self {
        Self { joint, kind, message: message.into() }
    }
}

impl std::fmt::Display for PlantFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for PlantFault {}

/// A plant the gateway ticks. Each period: [`Plant::read`], then
/// [`Plant::write`] (strictly alternating; a write without a read before it
/// is refused). Any fault is returned, never panicked, and latched: the
/// plant's motors are stopped when it is returned, and every later call
/// returns it again.
pub trait Plant {
    /// Joints driven.
    fn joints(&self) -> usize;

    /// The period, s.
    fn period(&self) -> f64;

    /// Who paces the periods.
    fn pacing(&self) -> Pacing;

    /// The readings at the start of this period (with [`Pacing::Plant`]:
    /// blocks until the plant's next reading, a fault if it falls silent).
    fn read(&mut self, r: &mut Readings) -> Result<(), PlantFault>;

    /// The true state, where the plant knows it (a simulator: true); else
    /// false, and the readings are all there is.
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) -> bool;

    /// The torques for the period just read (N m, N for a prismatic joint;
    /// inside each joint's limit already). A non-finite torque is refused: a
    /// fault, the motors stopped, nothing applied.
    fn write(&mut self, u: &[f64]) -> Result<(), PlantFault>;

    /// Stop safely: motors off (a simulator stops integrating), for good.
    /// Idempotent; afterwards reads and writes are refused. Err only if the
    /// stop itself could not be made sure (e.g. the link was gone): the
    /// message says what state the motors were left in.
    fn stop(&mut self) -> Result<(), PlantFault>;
}

impl<P: Plant + ?Sized> Plant for Box<P> {
    fn joints(&self) -> usize {
        (**self).joints()
    }
    fn period(&self) -> f64 {
        (**self).period()
    }
    fn pacing(&self) -> Pacing {
        (**self).pacing()
    }
    fn read(&mut self, r: &mut Readings) -> Result<(), PlantFault> {
        (**self).read(r)
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) -> bool {
        (**self).truth(q, dq)
    }
    fn write(&mut self, u: &[f64]) -> Result<(), PlantFault> {
        (**self).write(u)
    }
    fn stop(&mut self) -> Result<(), PlantFault> {
        (**self).stop()
    }
}
