//! The velocity block of a joint: a one-step predictor of the measured
//! velocity, with the input gain learned on-line (docs/dnbc.md, "The input
//! gain"). DNBC's identifier uses it as its second block; DNBS uses it only
//! for the gain, to scale its control law to the inertia the joint really has.
//!
//! ```text
//! chi2(k+1) = x2(k) + w^T z2(x1, x2) + (T/m) g u(k)
//!   z2 = [ 1, S(x1), S(x1)^2, S(x2), S(x1) S(x2) ]      (logistic S)
//! ```
//!
//! One EKF trains the five drift weights and `g - 1` together (regressor
//! `(T/m) u`); after each update `g` is projected onto `[min, max]`, so the
//! predictor stays controllable (`g > 0`). With the gain fixed the last
//! weight never moves (regressor 0, no process noise): the dissertation's
//! `w2' = T/m`.

use nm_neural::{logistic, EkfConfig, EkfConfigError, EkfTrainer, HighOrderTerms};

use crate::settings::EkfSettings;
pub use crate::settings::{GainError, GainLearning};

/// With one period of delay, the share of each velocity innovation
/// (measured minus predicted) that the running mean of the innovations
/// takes: `b += SMOOTHING (e - b)`, a time constant of about three periods.
/// Measured on the ANAT (docs/dnbc.md "Delay"): 0.2-0.35 work alike, 0.7
/// and above pass the innovation's sample-to-sample noise on to the torque
/// (1, the raw innovation, chatters). DNBC only: on DNBS it made the ANAT
/// chatter.
pub const INNOVATION_SMOOTHING: f64 = 0.3;

/// The running mean of the velocity block's innovations: the bias its
/// weights have not yet learned. A delay-compensating law adds it to the
/// predicted velocity (the prediction it acts on is one period further
/// than the identifier learns on, so a bias left there counts twice).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InnovationMean(f64);

impl InnovationMean {
    /// Take in the innovation `x2 - chi2` (None: no prediction to compare, no change).
    pub fn update(&mut self, innovation: Option<f64>) {
        if let Some(e) = innovation.filter(|e| e.is_finite()) {
            self.0 += INNOVATION_SMOOTHING * (e - self.0);
        }
    }

    /// The mean.
    pub fn value(&self) -> f64 {
        self.0
    }
}

/// The drift terms z2.
pub const Z2_LEN: usize = 5;
/// The EKF's weights: z2, then the gain correction `g - 1`.
pub const LEN: usize = Z2_LEN + 1;

/// The EKF of the velocity block: `ekf` on the drift weights, the gain's own
/// prior on the gain weight (a fixed gain: a weight that never moves).
pub fn ekf_config(s: &EkfSettings, gain: Option<GainLearning>) -> EkfConfig {
    let (p0, q) = gain.map_or((s.p0, 0.0), |g| (g.p0, g.q));
    let mut cfg = s.config(LEN);
    cfg.p0[Z2_LEN] = p0;
    cfg.q[Z2_LEN] = q;
    cfg.p_max = 1e6 * cfg.p0.iter().sum::<f64>();
    // The cap is on the drift weights' mean variance; the gain weight's prior is its own allowance.
    cfg.p_cap = s.p_cap * Z2_LEN as f64 + p0;
    cfg
}

/// A one-step velocity predictor with a learned input gain.
#[derive(Clone)]
pub struct VelocityModel {
    terms: HighOrderTerms,
    ekf: EkfTrainer,
    inertia: f64,
    beta_q: f64,
    beta_dq: f64,
    gain: Option<GainLearning>,
    /// The regressor of the pending prediction, gain slot included.
    z_prev: [f64; LEN],
    /// chi2(k+1) predicted at k, and the u it assumed.
    pending: Option<(f64, f64)>,
    /// The velocity responds to the mean of the last two torques committed
    /// (the encoder's velocity is the mean over the period: half of the
    /// torque acting now reaches the next reading, half of it the one after).
    mean_input: bool,
    /// The torque committed before the pending one (with `mean_input`).
    u_before: f64,
}

impl VelocityModel {
    /// A predictor with zero drift weights and `g = 1`. `inertia`, the slopes
    /// and the EKF settings are the caller's, already validated.
    pub fn new(
        inertia: f64,
        beta_q: f64,
        beta_dq: f64,
        ekf: &EkfSettings,
        gain: Option<GainLearning>,
        mean_input: bool,
    ) -> Result<Self, EkfConfigError> {
        let bias = vec![];
        let terms = HighOrderTerms::new(2, vec![bias, vec![(0, 1)], vec![(0, 2)], vec![(1, 1)], vec![(0, 1), (1, 1)]])
            .expect("static z2 terms are valid");
        Ok(Self {
            terms,
            ekf: EkfTrainer::new(&[0.0; LEN], ekf_config(ekf, gain))?,
            inertia,
            beta_q,
            beta_dq,
            gain,
            z_prev: [0.0; LEN],
            pending: None,
            mean_input,
            u_before: 0.0,
        })
    }

    /// The input gain in use, `w2' = (T/m) g`.
    pub fn input_gain(&self, period: f64) -> f64 {
        period / self.inertia * self.gain_ratio()
    }

    /// `g`: the learned input gain as a multiple of the a-priori `T/m` (1 if
    /// fixed). The joint's inertia as the controller now sees it is `m / g`.
    pub fn gain_ratio(&self) -> f64 {
        if self.gain.is_some() {
            1.0 + self.ekf.weights()[Z2_LEN]
        } else {
            1.0
        }
    }

    /// The pending prediction chi2(k), if one was made at k-1.
    pub fn pending(&self) -> Option<f64> {
        self.pending.map(|(chi2, _)| chi2)
    }

    /// Train on the measured velocity `x2(k)` against the pending
    /// prediction; returns that prediction (None if there was none).
    ///
    /// If the plant reports that another control than the predicted one
    /// was applied (`applied` finite: a fallback), the prediction and the
    /// gain's regressor are corrected to it first, so the network does not
    /// learn the difference as plant behaviour.
    pub fn learn(&mut self, x2: f64, applied: f64, period: f64) -> Option<f64> {
        let (mut chi2, u) = self.pending.take()?;
        if applied.is_finite() && applied != u {
            // With the mean input, the applied torque is half of the input.
            let share = if self.mean_input { 0.5 } else { 1.0 };
            chi2 += share * self.input_gain(period) * (applied - u);
            if self.gain.is_some() {
                self.z_prev[Z2_LEN] += share * period / self.inertia * (applied - u);
            }
        }
        self.ekf.update(&self.z_prev, x2 - chi2);
        if let Some(g) = self.gain {
            self.ekf.clamp_weight(Z2_LEN, g.min - 1.0, g.max - 1.0);
        }
        Some(chi2)
    }

    /// The drift `x2 + w^T z2(x1, x2)` (the prediction without the control)
    /// and its regressor, to hand to [`commit`](Self::commit).
    pub fn drift(&self, x1: f64, x2: f64) -> (f64, [f64; LEN]) {
        let act = [logistic(x1, self.beta_q), logistic(x2, self.beta_dq)];
        let mut z = [0.0; LEN];
        self.terms.eval(&act, &mut z[..Z2_LEN]);
        (x2 + self.ekf.predict(&z), z)
    }

    /// Predict chi2(k+1) = drift + w2' u for the control `u` applied now;
    /// returns the prediction.
    /// With the mean input, the prediction takes the mean of `u` and the
    /// torque committed before it.
    pub fn commit(&mut self, mut z: [f64; LEN], drift: f64, u: f64, period: f64) -> f64 {
        let input = if self.mean_input { (u + self.u_before) / 2.0 } else { u };
        let chi2 = drift + self.input_gain(period) * input;
        if self.gain.is_some() {
            z[Z2_LEN] = period / self.inertia * input;
        }
        self.z_prev = z;
        self.pending = Some((chi2, u));
        self.u_before = u;
        chi2
    }

    /// The torque committed last (a restored snapshot's), for the mean input.
    pub fn set_last_torque(&mut self, u: f64) {
        self.u_before = u;
    }

    /// Drop the pending prediction (samples were lost or rejected).
    pub fn forget(&mut self) {
        self.pending = None;
    }

    /// The EKF (for snapshots and health figures).
    pub fn ekf(&self) -> &EkfTrainer {
        &self.ekf
    }

    /// The EKF, mutably (to restore a snapshot).
    pub fn ekf_mut(&mut self) -> &mut EkfTrainer {
        &mut self.ekf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: f64 = 0.0025;
    const EKF: EkfSettings = EkfSettings::new(1e-2, 1e-6, 1e-2, 1.0);

    /// A joint x2(k+1) = x2 + (T / m_true) u + T a (constant drift a), driven
    /// by a deterministic excitation; the model is told `m_told`. Returns g.
    fn learned_ratio(m_told: f64, m_true: f64, gain: Option<GainLearning>) -> f64 {
        let mut v = VelocityModel::new(m_told, 1.0, 5.0, &EKF, gain, false).unwrap();
        let (mut x1, mut x2) = (0.0, 0.0);
        for k in 0..8000 {
            v.learn(x2, f64::NAN, T);
            let t = k as f64 * T;
            // Hold the velocity near a slow sine (a feedback) plus a faster
            // wiggle: torques of tens of N m, as on the 2-DOF arm.
            let u = 40.0 * (0.5 * (3.0 * t).sin() - x2) + 20.0 * (40.0 * t).sin();
            let (drift, z) = v.drift(x1, x2);
            v.commit(z, drift, u, T);
            x1 += T * x2;
            x2 += T / m_true * u - T * 0.3;
        }
        v.gain_ratio()
    }

    #[test]
    fn the_gain_converges_to_the_ratio_of_told_to_true_inertia() {
        for (told, truth) in [(2.0, 1.0), (0.5, 1.0), (1.0, 1.0)] {
            let g = learned_ratio(told, truth, Some(GainLearning::default()));
            assert!((g / (told / truth) - 1.0).abs() < 0.1, "told {told}, true {truth}: g = {g}");
        }
    }

    #[test]
    fn the_gain_stays_inside_its_bounds_and_fixed_means_fixed() {
        let g = learned_ratio(8.0, 1.0, Some(GainLearning::default()));
        assert_eq!(g, GainLearning::default().max, "a true ratio of 8 is held at the bound");
        assert_eq!(learned_ratio(2.0, 1.0, None), 1.0, "a fixed gain never moves");
    }

    #[test]
    fn bad_gain_settings_are_refused_by_name() {
        let ok = GainLearning::default();
        assert_eq!(ok.validate(), Ok(()));
        assert_eq!(GainLearning { p0: 0.0, ..ok }.validate(), Err(GainError::NotPositive("gain.p0")));
        assert_eq!(GainLearning { q: -1.0, ..ok }.validate(), Err(GainError::Q(-1.0)));
        assert_eq!(GainLearning { min: 1.5, ..ok }.validate(), Err(GainError::Range { min: 1.5, max: 4.0 }));
    }
}
