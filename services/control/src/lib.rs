//! Per-joint decentralized neural controllers: pure, no IPC, no clock, no files.
//!
//! A controller sees only its own joint: the measured position and velocity,
//! the reference window and the sample period. Everything else the arm does to
//! it (coupling, gravity, friction) is learned on-line.

#![forbid(unsafe_code)]
// `!(x > 0.0)` is deliberate throughout: it is true for NaN, so a NaN is refused.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod dnbc;
pub mod dnbs;
pub mod metrics;
pub mod pid;
pub mod settings;
pub mod tune;
pub mod velocity;

pub use dnbc::{Dnbc, DnbcConfig};
pub use dnbs::{Dnbs, DnbsConfig};
pub use pid::{Pid, PidConfig};
pub use settings::Law;
pub use tune::{Gain, TuneError};

/// What a joint's sensors read at tick k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// x1 = q_i: rad (or m for a prismatic joint).
    pub q: f64,
    /// x2 = dq_i: rad/s (or m/s).
    pub dq: f64,
    /// The control actually applied during the last period, if the plant side
    /// reports it (it differs from the controller's own output when the gateway
    /// fell back after a missed deadline); NaN if unknown.
    pub applied: f64,
}

impl Measurement {
    /// A measurement without applied-torque feedback.
    pub fn new(q: f64, dq: f64) -> Self {
        Self { q, dq, applied: f64::NAN }
    }
}

/// The desired positions x1d(k), x1d(k+1), x1d(k+2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference(pub [f64; 3]);

impl Reference {
    /// The window one period later, x1d(k+1..k+3), its last value
    /// extrapolated quadratically (the delay-compensating laws' reference).
    pub fn one_period_later(&self) -> Self {
        let [r0, r1, r2] = self.0;
        Self([r1, r2, 3.0 * r2 - 3.0 * r1 + r0])
    }
}

/// Why a step's output is what it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Computed from a valid measurement.
    Ok,
    /// The measurement was non-finite or implausible: the previous output is held,
    /// nothing was learned from this sample.
    MeasurementRejected,
}

/// One control step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// Bounded control, |u| <= u0 (N m or N).
    pub u: f64,
    /// Identifier estimate chi1(k) (NaN if the scheme has no identifier).
    pub chi1: f64,
    /// Identifier estimate chi2(k) (NaN if the scheme has no identifier).
    pub chi2: f64,
    /// x1(k) - x1d(k).
    pub tracking_error: f64,
    /// x1(k) - chi1(k) (identification error of the first block).
    pub ident_error: f64,
    /// Second-block error (sliding surface).
    pub surface: f64,
    pub status: Status,
}

impl Output {
    /// A rejected sample's output: `u` (the last output) held, nothing learned.
    pub fn rejected(u: f64, chi1: f64, chi2: f64, tracking_error: f64) -> Self {
        Self {
            u,
            chi1,
            chi2,
            tracking_error,
            ident_error: f64::NAN,
            surface: f64::NAN,
            status: Status::MeasurementRejected,
        }
    }

    /// The output of a scheme without an identifier (DNBS, PID): chi and the
    /// identification error are NaN.
    pub fn without_identifier(u: f64, tracking_error: f64, surface: f64) -> Self {
        Self { u, chi1: f64::NAN, chi2: f64::NAN, tracking_error, ident_error: f64::NAN, surface, status: Status::Ok }
    }
}

/// The interface every per-joint scheme implements (DNBC, DNBS, PID).
pub trait JointController {
    /// One control period: measurement and reference of tick k in, u(k) out.
    /// `period` is T in seconds. Never panics on any input; never returns |u| > u0.
    fn step(&mut self, measured: Measurement, reference: Reference, period: f64) -> Output;
    /// Samples were lost since the last step (the process missed ticks): forget
    /// the pending one-step predictions, so the next step does not learn from a
    /// prediction that spans several periods. The weights are kept.
    fn resync(&mut self);
    /// The actuator bound u0.
    fn u0(&self) -> f64;
    /// EKF health: sum of trace(P) over the controller's networks.
    fn trace_p(&self) -> f64;
    /// EKF health: Euclidean norm of all weights.
    fn weight_norm(&self) -> f64;
    /// Times an EKF covariance was reset after divergence.
    fn covariance_resets(&self) -> u64;
    /// Symmetry and definiteness of every EKF covariance (allocates: for
    /// checks and tests, not the per-step path).
    fn covariance_health(&self) -> CovarianceHealth;
    /// The learned state (weights, covariances, last estimates) for a warm
    /// restart. Allocates: call now and then, not every tick.
    fn snapshot(&self) -> LearnedState;
    /// Resume from a snapshot. Refused (state unchanged) with a [`RestoreError`]
    /// if it is of another scheme or shape, or holds a non-finite weight or a
    /// covariance that is not symmetric positive definite.
    fn restore(&mut self, s: &LearnedState) -> Result<(), RestoreError>;
    /// The gains this scheme lets be changed while it runs ([`Gain::NEURAL`] or [`Gain::PID`]).
    fn gains(&self) -> &'static [Gain];
    /// The value of `gain` in force; None if the scheme has no such gain.
    fn gain(&self, gain: Gain) -> Option<f64>;
    /// Change `gain` to `value` from the next step on, checked by the same
    /// range check as the scheme's configuration; what was learned is kept
    /// (docs/tuning.md says how each scheme carries it over). Refused with a
    /// [`TuneError`], the controller unchanged, if the scheme has no such
    /// gain or the value is out of range (or not finite). Allocates: call it
    /// between steps, not every tick.
    fn set_gain(&mut self, gain: Gain, value: f64) -> Result<(), TuneError>;
}

/// What a controller has learned, as plain data (the joint process writes it
/// to a snapshot file).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedState {
    /// "dnbc", "dnbs" or "pid".
    pub scheme: String,
    /// Per network: weights (length L) and covariance (L x L, row-major).
    pub nets: Vec<(Vec<f64>, Vec<f64>)>,
    /// Scheme-specific memory (DNBC: the last estimates chi1, chi2 and output; DNBS: the period and output).
    pub memory: Vec<f64>,
}

/// Why a controller refused a snapshot ([`JointController::restore`]); the
/// controller is unchanged.
#[derive(Debug, Clone, PartialEq)]
pub enum RestoreError {
    /// The snapshot is of scheme `found`, the controller of `expected`.
    Scheme { found: String, expected: String },
    /// The snapshot has `nets` networks and `memory` memory values, the
    /// scheme `expected_nets` and `expected_memory`.
    Shape { nets: usize, memory: usize, expected_nets: usize, expected_memory: usize },
    /// Network `net` (1-based) refused the snapshot's weights or covariance.
    Net { net: usize, error: nm_neural::StateError },
    /// DNBS: the period the weights were learned at is not finite and > 0.
    Period(f64),
    /// A memory value (0-based index) is not finite.
    Memory { index: usize },
}

impl core::fmt::Display for RestoreError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Scheme { found, expected } => {
                write!(f, "snapshot is of scheme {found}, this controller is {expected}")
            }
            Self::Shape { nets, memory, expected_nets, expected_memory } => {
                write!(f, "snapshot has {nets} networks and {memory} memory values, expected {expected_nets} and {expected_memory}")
            }
            Self::Net { net, error } => write!(f, "network {net}: {error}"),
            Self::Period(t) => write!(f, "snapshot has no valid period (T = {t} s, must be finite and > 0)"),
            Self::Memory { index } => write!(f, "snapshot memory value {index} is not finite"),
        }
    }
}

// The inner StateError is part of the message, not a `source`.
impl std::error::Error for RestoreError {}

/// Checks that a snapshot is of `scheme` with `nets` networks and `memory`
/// memory values: [`RestoreError::Scheme`] or [`RestoreError::Shape`] if not.
pub fn check_shape(s: &LearnedState, scheme: &str, nets: usize, memory: usize) -> Result<(), RestoreError> {
    if s.scheme != scheme {
        return Err(RestoreError::Scheme { found: s.scheme.clone(), expected: scheme.to_string() });
    }
    if s.nets.len() != nets || s.memory.len() != memory {
        return Err(RestoreError::Shape {
            nets: s.nets.len(),
            memory: s.memory.len(),
            expected_nets: nets,
            expected_memory: memory,
        });
    }
    Ok(())
}

/// Put a snapshot's networks into EKF trainers, all or nothing: each network
/// takes its weights and covariance on a copy, and the copies replace the
/// trainers only if every one took them. Fails with the first
/// [`check_shape`] violation or the first network that refused (see
/// [`nm_neural::EkfTrainer::set_covariance`]). Allocates.
pub fn restore_nets(
    s: &LearnedState,
    scheme: &str,
    nets: &mut [&mut nm_neural::EkfTrainer],
    memory: usize,
) -> Result<(), RestoreError> {
    check_shape(s, scheme, nets.len(), memory)?;
    let mut staged = Vec::with_capacity(nets.len());
    for (i, (net, (w, p))) in nets.iter().zip(&s.nets).enumerate() {
        let mut copy = (**net).clone();
        copy.set_weights(w)
            .and_then(|_| copy.set_covariance(p))
            .map_err(|error| RestoreError::Net { net: i + 1, error })?;
        staged.push(copy);
    }
    for (net, copy) in nets.iter_mut().zip(staged) {
        **net = copy;
    }
    Ok(())
}

/// A learned state's networks, from EKF trainers.
pub fn snapshot_nets(nets: &[&nm_neural::EkfTrainer]) -> Vec<(Vec<f64>, Vec<f64>)> {
    nets.iter().map(|n| (n.weights().to_vec(), n.covariance().transpose().as_slice().to_vec())).collect()
}

/// How healthy the EKF covariances of a controller are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CovarianceHealth {
    /// Smallest eigenvalue over all networks' P (must stay > 0).
    pub min_eigenvalue: f64,
    /// Largest |P_ij - P_ji| / max |P| over all networks (0 = exactly symmetric).
    pub max_asymmetry: f64,
}

/// The health of a set of EKF trainers.
pub fn covariance_health(nets: &[&nm_neural::EkfTrainer]) -> CovarianceHealth {
    let mut h = CovarianceHealth { min_eigenvalue: f64::INFINITY, max_asymmetry: 0.0 };
    for net in nets {
        h.min_eigenvalue = h.min_eigenvalue.min(net.min_eigenvalue_p());
        let p = net.covariance();
        let scale = p.amax().max(f64::MIN_POSITIVE);
        let asym = (p - p.transpose()).amax() / scale;
        h.max_asymmetry = h.max_asymmetry.max(asym);
    }
    h
}

/// u0 * v / |v| when |v| > u0, v otherwise; 0 for NaN (SPEC §4 bounded control).
pub fn bound(v: f64, u0: f64) -> f64 {
    if v.is_nan() {
        0.0
    } else {
        v.clamp(-u0, u0)
    }
}

/// Whether a measurement is usable: finite and inside the plausibility box.
pub fn plausible(m: &Measurement, max_abs_q: f64, max_abs_dq: f64) -> bool {
    m.q.is_finite() && m.dq.is_finite() && m.q.abs() <= max_abs_q && m.dq.abs() <= max_abs_dq
}
