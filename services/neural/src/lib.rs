//! Neural networks trained on-line by an extended Kalman filter (pure library).
//!
//! SPEC §2–§3: every scalar neural output is linear in its weights,
//! `y_hat = w^T z`, where the regressor `z` is a vector of high-order terms
//! (products of powers of activated inputs). The weights are trained one
//! sample at a time by the EKF with `H = d y_hat / d w = z`.
//!
//! * [`logistic`]: the RHONN activation `S(v) = 1 / (1 + exp(-beta v))`
//!   (the HONN activation is `f64::tanh`).
//! * [`HighOrderTerms`]: a fixed list of products of powers of activations,
//!   evaluated into a caller-provided slice (the regressor `z`).
//! * [`EkfTrainer`]: the weights `w`, the covariance `P` and the EKF update
//!   (Joseph form, re-symmetrized, reset to `P(0)` on divergence).
//! * [`EkfConfig`]: `P(0)`, `Q`, `R`, `eta` and the divergence bound.
//!
//! Storage is sized once at construction; the per-step functions
//! ([`EkfTrainer::update`], [`EkfTrainer::predict`], [`HighOrderTerms::eval`],
//! [`logistic`]) never allocate and never panic. No clock, no files, no
//! environment, no IPC.

#![forbid(unsafe_code)]

mod activation;
mod ekf;
mod terms;

pub use activation::logistic;
pub use ekf::{EkfConfig, EkfConfigError, EkfTrainer, StateError, UpdateOutcome};
pub use terms::{HighOrderTerms, TermsError};
