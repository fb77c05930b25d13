//! Rigid-body dynamics of the simulated plants (pure library).
//!
//! Model: `M(q) ddq + C(q,dq) dq + g(q) + f(dq) = tau` (SPEC §6), angles in
//! rad, velocities in rad/s, torques in N m, energy in J, time in s.
//!
//! * [`Dynamics`]: the trait every plant model implements; fixed size,
//!   caller-provided slices, no allocation.
//! * [`TwoDofArm`]: the 2-DOF direct-drive arm in closed form
//!   (`docs/PLANTS.md`, dissertation Table 5.1).
//! * [`SerialChain`]: any serial chain of up to [`MAX_DOF`] revolute or
//!   prismatic joints from DH parameters (RNEA, CRBA, Cholesky forward
//!   dynamics).
//! * [`Rk4`]: fixed-step RK4 with zero-order-hold torque.
//! * [`Encoder`], [`DifferentiatingEncoder`]: position quantization and
//!   backward-difference velocity, as measured on the real arm.
//! * [`ArmSimulator`]: model + true state + integrator + encoders.
//! * [`LockedArm`]: the same with some joints locked to a prescribed
//!   motion (the others see them move along it).
//!
//! No clock, no files, no environment: time and the sample period are
//! arguments.

#![forbid(unsafe_code)]
// `!(x > 0.0)` is deliberate throughout: it is true for NaN, so a NaN is refused.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod chain;
mod encoder;
mod integrate;
mod locked;
mod noise;
mod sim;
mod two_dof;

pub use chain::{ChainError, DhConvention, JointFrame, JointType, LinkSpec, SerialChain, MAX_DOF};
pub use encoder::{DifferentiatingEncoder, Encoder, TWO_DOF_ENCODERS};
pub use integrate::Rk4;
pub use locked::LockedArm;
pub use noise::Gauss;
pub use sim::ArmSimulator;
pub use two_dof::{TwoDofArm, TwoDofParams};

/// A rigid-body model with n joints: `M(q) ddq + C(q,dq) dq + g(q) + f(dq) = tau`.
///
/// All slices have length `dof()` (matrices `dof()*dof()`, row-major);
/// functions never allocate. Implementations may panic if a slice is shorter
/// than that (a programming error, not a runtime condition); callers that
/// take sizes from outside check them first (as [`Rk4::step`] does).
pub trait Dynamics {
    /// Number of joints n.
    fn dof(&self) -> usize;
    /// Joint-space inertia `M(q)` (kg m², n*n, row-major) into `m`; `q` in rad.
    fn mass_matrix(&self, q: &[f64], m: &mut [f64]);
    /// Gravity torque `g(q) = dV/dq` (N m) into `g`; `q` in rad.
    fn gravity(&self, q: &[f64], g: &mut [f64]);
    /// Friction torque `f_i = fv_i dq_i + fc_i tanh(dq_i / eps)` (N m) into
    /// `f`; `dq` in rad/s (viscous + smooth Coulomb).
    fn friction(&self, dq: &[f64], f: &mut [f64]);
    /// Inverse dynamics without friction: `tau = M(q) ddq + C(q,dq) dq + g(q)`
    /// (N m); `q` rad, `dq` rad/s, `ddq` rad/s².
    fn inverse(&self, q: &[f64], dq: &[f64], ddq: &[f64], tau: &mut [f64]);
    /// Forward dynamics with friction:
    /// `ddq = M(q)^-1 (tau - C(q,dq) dq - g(q) - f(dq))` (rad/s²).
    /// Returns false (contents of `ddq` unspecified) if `M(q)` is not
    /// positive definite or an input is not finite.
    fn forward(&self, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) -> bool;
    /// Total energy `E = 1/2 dq^T M(q) dq + V(q)` (J). The zero of the
    /// potential `V` is chosen by the model and documented there.
    fn energy(&self, q: &[f64], dq: &[f64]) -> f64;
}

/// Smooth Coulomb + viscous friction of one joint:
/// `f = fv dq + fc tanh(dq / eps)` (N m); for `eps <= 0` (or NaN) the
/// discontinuous `fc sign(dq)` with `sign(0) = 0` is used instead.
pub(crate) fn joint_friction(fv: f64, fc: f64, eps: f64, dq: f64) -> f64 {
    let coulomb = if eps > 0.0 {
        (dq / eps).tanh()
    } else if dq > 0.0 {
        1.0
    } else if dq < 0.0 {
        -1.0
    } else {
        0.0
    };
    fv * dq + fc * coulomb
}
