//! The gains a running controller lets be changed (`neuromesh ctl set`,
//! docs/tuning.md): their names, and the refusal of a change.
//!
//! A change is made between two steps and checked with the same range
//! checks as the scheme's configuration (`DnbcConfig::validate`, …); a
//! refused change leaves the controller as it was.

/// A gain that may be changed on a running controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Gain {
    /// DNBC, DNBS: the first block's gain, |k1| < 1.
    K1,
    /// DNBC, DNBS: the second block's gain, |k2| < 1.
    K2,
    /// DNBC, DNBS: process noise Q of the first network's EKF, >= 0.
    Ekf1Q,
    /// DNBC, DNBS: measurement noise R of the first network's EKF, > 0.
    Ekf1R,
    /// DNBC, DNBS: learning rate of the first network's EKF, 0 < eta <= 1.
    Ekf1Eta,
    /// DNBC, DNBS: Q of the second network's EKF.
    Ekf2Q,
    /// DNBC, DNBS: R of the second network's EKF.
    Ekf2R,
    /// DNBC, DNBS: eta of the second network's EKF.
    Ekf2Eta,
    /// PID: proportional gain, > 0.
    Kp,
    /// PID: integral gain, >= 0.
    Ki,
    /// PID: derivative gain, >= 0.
    Kd,
}

impl Gain {
    /// Every gain, in the order of their codes.
    pub const ALL: [Gain; 11] = [
        Gain::K1,
        Gain::K2,
        Gain::Ekf1Q,
        Gain::Ekf1R,
        Gain::Ekf1Eta,
        Gain::Ekf2Q,
        Gain::Ekf2R,
        Gain::Ekf2Eta,
        Gain::Kp,
        Gain::Ki,
        Gain::Kd,
    ];
    /// The gains of DNBC and DNBS.
    pub const NEURAL: &'static [Gain] =
        &[Gain::K1, Gain::K2, Gain::Ekf1Q, Gain::Ekf1R, Gain::Ekf1Eta, Gain::Ekf2Q, Gain::Ekf2R, Gain::Ekf2Eta];
    /// The gains of PID.
    pub const PID: &'static [Gain] = &[Gain::Kp, Gain::Ki, Gain::Kd];

    /// The key as `ctl set` and the launch file spell it below `[joint.<scheme>]`.
    pub fn name(self) -> &'static str {
        match self {
            Gain::K1 => "k1",
            Gain::K2 => "k2",
            Gain::Ekf1Q => "ekf1.q",
            Gain::Ekf1R => "ekf1.r",
            Gain::Ekf1Eta => "ekf1.eta",
            Gain::Ekf2Q => "ekf2.q",
            Gain::Ekf2R => "ekf2.r",
            Gain::Ekf2Eta => "ekf2.eta",
            Gain::Kp => "kp",
            Gain::Ki => "ki",
            Gain::Kd => "kd",
        }
    }

    /// The gain spelled `name` (exactly: lower case), if any.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|g| g.name() == name)
    }

    /// A small number for the wire (1-based; 0 is no gain).
    pub fn code(self) -> u32 {
        Self::ALL.iter().position(|&g| g == self).expect("every gain is in ALL") as u32 + 1
    }

    /// The gain of [`Gain::code`] `code`.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.get((code as usize).checked_sub(1)?).copied()
    }

    /// The names of `gains`, comma-separated (for a refusal that lists them).
    pub fn names(gains: &[Gain]) -> String {
        gains.iter().map(|g| g.name()).collect::<Vec<_>>().join(", ")
    }
}

impl core::fmt::Display for Gain {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a controller refused a gain change (it is unchanged).
#[derive(Debug, Clone, PartialEq)]
pub enum TuneError {
    /// The scheme has no such gain; the ones it has are given.
    NotOfScheme { gain: Gain, scheme: &'static str, gains: &'static [Gain] },
    /// The value fails the scheme's range check (its message).
    OutOfRange { gain: Gain, value: f64, reason: String },
}

impl core::fmt::Display for TuneError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotOfScheme { gain, scheme, gains } => {
                write!(f, "{scheme} has no gain {gain}; its gains are {}", Gain::names(gains))
            }
            Self::OutOfRange { gain, value, reason } => write!(f, "{gain} = {value}: {reason}"),
        }
    }
}

impl std::error::Error for TuneError {}

/// Gain `gain` of a DNBC or DNBS configuration with gains `k1`, `k2` and
/// EKF settings `ekf` (`[ekf1, ekf2]`), if it has that gain.
pub(crate) fn neural_gain(gain: Gain, k1: f64, k2: f64, ekf: [&crate::settings::EkfSettings; 2]) -> Option<f64> {
    match gain {
        Gain::K1 => Some(k1),
        Gain::K2 => Some(k2),
        _ => ekf_field(gain).map(|(b, f)| f.get(ekf[b - 1])),
    }
}

/// Set gain `gain` of a DNBC or DNBS configuration (`scheme`, for the
/// refusal) to `value`, not yet checked; the EKF it names, if any.
pub(crate) fn set_neural_gain(
    gain: Gain,
    value: f64,
    (k1, k2): (&mut f64, &mut f64),
    ekf: [&mut crate::settings::EkfSettings; 2],
    scheme: &'static str,
) -> Result<Option<(usize, EkfField)>, TuneError> {
    let field = ekf_field(gain);
    match (gain, field) {
        (Gain::K1, _) => *k1 = value,
        (Gain::K2, _) => *k2 = value,
        (_, Some((b, f))) => {
            let [e1, e2] = ekf;
            f.set(if b == 1 { e1 } else { e2 }, value)
        }
        (_, None) => return Err(TuneError::NotOfScheme { gain, scheme, gains: Gain::NEURAL }),
    }
    Ok(field)
}

/// The settings of one EKF a gain names (1 or 2) and which of them: Q, R or eta.
pub(crate) fn ekf_field(gain: Gain) -> Option<(usize, EkfField)> {
    Some(match gain {
        Gain::Ekf1Q => (1, EkfField::Q),
        Gain::Ekf1R => (1, EkfField::R),
        Gain::Ekf1Eta => (1, EkfField::Eta),
        Gain::Ekf2Q => (2, EkfField::Q),
        Gain::Ekf2R => (2, EkfField::R),
        Gain::Ekf2Eta => (2, EkfField::Eta),
        _ => return None,
    })
}

/// A field of [`crate::settings::EkfSettings`] a gain may change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum EkfField {
    Q,
    R,
    Eta,
}

impl EkfField {
    /// Settings `s` with this field set to `v`.
    pub(crate) fn set(self, s: &mut crate::settings::EkfSettings, v: f64) {
        match self {
            Self::Q => s.q = v,
            Self::R => s.r = v,
            Self::Eta => s.eta = v,
        }
    }

    pub(crate) fn get(self, s: &crate::settings::EkfSettings) -> f64 {
        match self {
            Self::Q => s.q,
            Self::R => s.r,
            Self::Eta => s.eta,
        }
    }

    /// The trainer `t` retuned to settings `s` on its first `n` weights
    /// (Q; a learned gain's slot beyond them keeps its own), or R, eta.
    pub(crate) fn apply(
        self,
        t: &mut nm_neural::EkfTrainer,
        s: &crate::settings::EkfSettings,
        n: usize,
    ) -> Result<(), nm_neural::EkfConfigError> {
        t.retune(|c| match self {
            Self::Q => c.q.iter_mut().take(n).for_each(|q| *q = s.q),
            Self::R => c.r = s.r,
            Self::Eta => c.eta = s.eta,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_codes_round_trip() {
        for g in Gain::ALL {
            assert_eq!(Gain::parse(g.name()), Some(g));
            assert_eq!(Gain::from_code(g.code()), Some(g));
        }
        assert_eq!(Gain::from_code(0), None);
        assert_eq!(Gain::from_code(12), None);
        assert_eq!(Gain::parse("K1"), None);
        assert_eq!(Gain::names(Gain::PID), "kp, ki, kd");
    }
}
