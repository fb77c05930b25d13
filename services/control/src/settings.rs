//! The settings both neural schemes share, and why a configuration is
//! refused: an EKF's settings, the input gain's learning, the config error.
//! DNBC, DNBS, the velocity block and live gain changes all use them; they
//! live here so that none of those modules needs another for them (the
//! module graph has no circle: `services/testkit/tests/module_graph.rs`).

use nm_neural::{EkfConfig, EkfConfigError};

/// EKF settings of one network: diagonal P(0) and Q (uniform), R, eta, and
/// the cap on the mean variance `trace(P) / L` (infinite: none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfSettings {
    pub p0: f64,
    pub q: f64,
    pub r: f64,
    pub eta: f64,
    pub p_cap: f64,
}

impl EkfSettings {
    /// `p0`, `q`, `r`, `eta`, no cap.
    pub const fn new(p0: f64, q: f64, r: f64, eta: f64) -> Self {
        Self { p0, q, r, eta, p_cap: f64::INFINITY }
    }

    /// The configuration of a network of `len` weights (not validated).
    pub fn config(&self, len: usize) -> EkfConfig {
        let mut c = EkfConfig::uniform(len, self.p0, self.q, self.r, self.eta);
        c.p_cap = self.p_cap * len as f64;
        c
    }
}

/// Which state DNBC's block-control law measures its errors from
/// (docs/dnbc.md "Untold: delay, lag and noise").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Law {
    /// The dissertation's (SPEC §4): `e_z1 = chi1 - x1d`, `e_z2 = chi2 - x2d`,
    /// the identifier's one-step predictions; the velocity block's input is
    /// the torque of the period.
    #[default]
    Identifier,
    /// `e_z1 = x1 - x1d`, `e_z2 = x2 - x2d`, the measured state (the
    /// identifier still supplies the drift and the input gain), and the
    /// velocity block learns with the mean of the last two torques, the
    /// input the encoder's velocity (a mean over the period) responds to.
    /// k1 and k2 are then the loop's own poles, whatever the identifier's
    /// timing, so a slower k2 buys latency margin.
    Measured,
}

/// On-line learning of the input gain: `w2' = (T/m) g`, with `g` a weight
/// of the velocity block's EKF (start 1, prior variance `p0`, random walk
/// `q`), projected onto `[min, max]` after every update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainLearning {
    pub p0: f64,
    pub q: f64,
    pub min: f64,
    pub max: f64,
}

impl Default for GainLearning {
    /// The gain may be anything from a quarter to four times the a-priori
    /// one, and is uncertain by ±2 at the start (docs/dnbc.md has the sweep).
    fn default() -> Self {
        Self { p0: 4.0, q: 1e-8, min: 0.25, max: 4.0 }
    }
}

/// Why a gain-learning setting is refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GainError {
    /// `p0`, `min` or `max` is not positive and finite (the key is given).
    NotPositive(&'static str),
    /// `q` is negative or not finite.
    Q(f64),
    /// `[min, max]` does not contain 1 (the a-priori gain).
    Range { min: f64, max: f64 },
}

impl core::fmt::Display for GainError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotPositive(k) => write!(f, "{k} must be positive and finite"),
            Self::Q(q) => write!(f, "gain.q = {q} must be finite and >= 0"),
            Self::Range { min, max } => write!(f, "gain: min = {min} and max = {max} must satisfy 0 < min <= 1 <= max"),
        }
    }
}

impl std::error::Error for GainError {}

impl GainLearning {
    /// `p0`, `min`, `max` positive and finite, `q >= 0`, `min <= 1 <= max`.
    pub fn validate(&self) -> Result<(), GainError> {
        for (name, v) in [("gain.p0", self.p0), ("gain.min", self.min), ("gain.max", self.max)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(GainError::NotPositive(name));
            }
        }
        if !(self.q >= 0.0 && self.q.is_finite()) {
            return Err(GainError::Q(self.q));
        }
        if !(self.min <= 1.0 && 1.0 <= self.max) {
            return Err(GainError::Range { min: self.min, max: self.max });
        }
        Ok(())
    }
}

/// Why a DNBC or DNBS configuration is refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    /// A gain outside (-1, 1); the field name is given.
    GainOutOfRange(&'static str),
    /// A value that must be positive and finite is not; the field name is given.
    NotPositive(&'static str),
    /// An EKF setting is invalid; the block ("ekf1"/"ekf2") is given.
    Ekf(&'static str, EkfConfigError),
    /// The input-gain learning settings are invalid.
    Gain(GainError),
    /// A compensated delay other than 0 or 1 period.
    Delay(u32),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::GainOutOfRange(k) => write!(f, "{k} must satisfy |{k}| < 1"),
            Self::NotPositive(k) => write!(f, "{k} must be positive and finite"),
            Self::Ekf(b, e) => write!(f, "{b}: {e}"),
            Self::Gain(e) => write!(f, "{e}"),
            Self::Delay(d) => write!(f, "delay_ticks = {d}: the schemes compensate 0 or 1 period of delay"),
        }
    }
}

impl std::error::Error for ConfigError {}
