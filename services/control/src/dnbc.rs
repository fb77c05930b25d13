//! DNBC — decentralized neural block control of one joint (SPEC §4).
//!
//! Series-parallel RHONN identifier, fed by the measured state, with the
//! a priori structure of a mechanical joint built in (source §2.2: "a block's
//! state carries over from one sample to the next"):
//!
//! ```text
//! chi1(k+1) = x1(k) + w1' x2(k)        + w1(k)^T z1(x1(k))
//! chi2(k+1) = x2(k) + w2' u(k)          + w2(k)^T z2(x1(k), x2(k))
//! ```
//!
//! with `w1' = T` (position integrates velocity) and `w2' = T / m` (a rough
//! inertia m of the joint, the only plant knowledge a joint has). The neural
//! parts learn what the joint cannot see: gravity, friction and the coupling
//! with the other joints. Terms (all logistic `S` with slope beta):
//!
//! ```text
//! z1 = [ 1, S(x1), S(x1)^2 ]
//! z2 = [ 1, S(x1), S(x1)^2, S(x2), S(x1) S(x2) ]
//! ```
//!
//! Both weight vectors are trained by the EKF of SPEC §3 with the errors
//! `e1 = x1(k) - chi1(k)`, `e2 = x2(k) - chi2(k)`.
//!
//! Block control with sliding modes, `|k1| < 1`, `|k2| < 1`:
//!
//! ```text
//! e_z1(k)  = chi1(k) - x1d(k)
//! x2d(k)   = ( x1d(k+1) + k1 e_z1(k) - [x1 + w1^T z1](k) ) / w1'
//! e_z2(k)  = chi2(k) - x2d(k)                     (sliding surface S_D)
//! x2d(k+1) = the same law one step ahead, at x1 = chi1(k+1) with x1d(k+2)
//! u_eq(k)  = ( x2d(k+1) + k2 e_z2(k) - [x2 + w2^T z2](k) ) / w2'
//! u(k)     = u_eq            if |u_eq| <= u0,   u0 u_eq / |u_eq| otherwise
//! ```

use nm_neural::{logistic, EkfTrainer, HighOrderTerms};

pub use crate::settings::{ConfigError as DnbcConfigError, EkfSettings, GainLearning, Law};
use crate::tune::{neural_gain, set_neural_gain, Gain, TuneError};
use crate::velocity::{InnovationMean, VelocityModel};
use crate::{bound, plausible, JointController, Measurement, Output, Reference, Status};

/// Gains and settings of one DNBC joint controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DnbcConfig {
    /// Position-block gain, |k1| < 1 (closer to 1 = slower, smoother).
    pub k1: f64,
    /// Sliding-surface gain, |k2| < 1 (0 = the dissertation's S_D(k+1) = 0).
    pub k2: f64,
    /// Actuator bound u0 (N m or N).
    pub u0: f64,
    /// Rough inertia m of the joint (kg m² or kg): w2' = T / m.
    pub inertia: f64,
    /// Logistic slope for the position input.
    pub beta_q: f64,
    /// Logistic slope for the velocity input.
    pub beta_dq: f64,
    /// EKF of the position block.
    pub ekf1: EkfSettings,
    /// EKF of the velocity block.
    pub ekf2: EkfSettings,
    /// Plausibility box: a measurement with |q| or |dq| above these is rejected.
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
    /// Identifier's initial position estimate chi1(0) (SPEC §6: it may differ from the plant's).
    pub chi1_0: f64,
    /// Learn the input gain on-line (`None`: the dissertation's fixed `w2' = T/m`).
    pub gain: Option<GainLearning>,
    /// Periods between computing a command and its acting on the plant that
    /// the controller compensates (0 or 1; docs/dnbc.md "Delay").
    pub delay_ticks: u32,
    /// Which state the law measures its errors from (docs/dnbc.md "Untold").
    pub law: Law,
}

const Z1_LEN: usize = 3;

/// The DNBC controller of one joint.
pub struct Dnbc {
    cfg: DnbcConfig,
    terms1: HighOrderTerms,
    ekf1: EkfTrainer,
    /// The second block: velocity predictor and learned input gain.
    vel: VelocityModel,
    /// Regressor of the previous step (what chi1(k) was predicted from).
    z1_prev: [f64; Z1_LEN],
    /// Prediction chi1(k) made at k-1 (None before the first step, and
    /// whenever the velocity block's is None: the two go together).
    chi1: Option<f64>,
    /// Whether a step has run (before it, chi(0) is the configured initial estimate;
    /// after a lost prediction, the measurement itself).
    started: bool,
    u_prev: f64,
    /// delay_ticks = 1: the torque the plant reported applied last step (it
    /// acted during the period the pending prediction spans).
    applied_prev: f64,
    /// delay_ticks = 1: the running mean of the velocity innovations.
    bias: InnovationMean,
}

fn ekf(len: usize, s: &EkfSettings, name: &'static str) -> Result<EkfTrainer, DnbcConfigError> {
    EkfTrainer::new(&vec![0.0; len], s.config(len)).map_err(|e| DnbcConfigError::Ekf(name, e))
}

impl DnbcConfig {
    /// Check the ranges of SPEC §4: |k1|, |k2| < 1; u0, inertia, slopes, bounds > 0.
    pub fn validate(&self) -> Result<(), DnbcConfigError> {
        for (name, k) in [("k1", self.k1), ("k2", self.k2)] {
            if !(k.abs() < 1.0) {
                return Err(DnbcConfigError::GainOutOfRange(name));
            }
        }
        let positive = [
            ("u0", self.u0),
            ("inertia", self.inertia),
            ("beta_q", self.beta_q),
            ("beta_dq", self.beta_dq),
            ("max_abs_q", self.max_abs_q),
            ("max_abs_dq", self.max_abs_dq),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(DnbcConfigError::NotPositive(name));
            }
        }
        if !self.chi1_0.is_finite() {
            return Err(DnbcConfigError::NotPositive("chi1_0"));
        }
        self.ekf1.config(Z1_LEN).validate().map_err(|e| DnbcConfigError::Ekf("ekf1", e))?;
        crate::velocity::ekf_config(&self.ekf2, None).validate().map_err(|e| DnbcConfigError::Ekf("ekf2", e))?;
        if self.delay_ticks > 1 {
            return Err(DnbcConfigError::Delay(self.delay_ticks));
        }
        self.gain.map_or(Ok(()), |g| g.validate()).map_err(DnbcConfigError::Gain)
    }
}

impl Dnbc {
    /// A controller with zero neural weights (the structure alone is the initial model).
    pub fn new(cfg: DnbcConfig) -> Result<Self, DnbcConfigError> {
        cfg.validate()?;
        let terms1 =
            HighOrderTerms::new(1, vec![vec![], vec![(0, 1)], vec![(0, 2)]]).expect("static z1 terms are valid");
        let vel =
            VelocityModel::new(cfg.inertia, cfg.beta_q, cfg.beta_dq, &cfg.ekf2, cfg.gain, cfg.law == Law::Measured)
                .map_err(|e| DnbcConfigError::Ekf("ekf2", e))?;
        Ok(Self {
            ekf1: ekf(Z1_LEN, &cfg.ekf1, "ekf1")?,
            vel,
            terms1,
            cfg,
            z1_prev: [0.0; Z1_LEN],
            chi1: None,
            started: false,
            u_prev: 0.0,
            applied_prev: f64::NAN,
            bias: InnovationMean::default(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &DnbcConfig {
        &self.cfg
    }

    fn z1(&self, x1: f64) -> [f64; Z1_LEN] {
        let mut z = [0.0; Z1_LEN];
        self.terms1.eval(&[logistic(x1, self.cfg.beta_q)], &mut z);
        z
    }

    /// The position block's drift at x1, `x1 + w1^T z1(x1)`, with its regressor.
    fn drift1(&self, x1: f64) -> (f64, [f64; Z1_LEN]) {
        let z1 = self.z1(x1);
        (x1 + self.ekf1.predict(&z1), z1)
    }

    /// Pseudo-control x2d with errors measured against x1d_now, aiming at
    /// x1d_next: `( x1d_next + k1 (chi1 - x1d_now) - drift1 ) / T`.
    fn pseudo_control(&self, drift1: f64, chi1: f64, x1d_now: f64, x1d_next: f64, period: f64) -> f64 {
        (x1d_next + self.cfg.k1 * (chi1 - x1d_now) - drift1) / period
    }

    /// Train both networks on the errors of the predictions made last step.
    ///
    /// If the plant reports that another control than ours was applied (a
    /// fallback), the velocity prediction is corrected to the applied one
    /// first, so the network does not learn the difference as plant behaviour.
    /// `applied` is the torque that acted over the period the pending
    /// prediction spans (without delay: the one reported with `m`).
    fn learn(&mut self, m: &Measurement, applied: f64, period: f64) -> (f64, f64, f64) {
        let chi2 = self.vel.learn(m.dq, applied, period);
        let (chi1, chi2) = match (self.chi1.take(), chi2) {
            (Some(chi1), Some(chi2)) => {
                self.ekf1.update(&self.z1_prev, m.q - chi1);
                (chi1, chi2)
            }
            _ if self.started => (m.q, m.dq),
            _ => (self.cfg.chi1_0, 0.0),
        };
        (chi1, chi2, m.q - chi1)
    }

    /// Reject a sample: hold the last output, and forget the pending prediction
    /// so the next valid sample is not trained against a stale one.
    fn hold(&mut self, m: &Measurement, r: &Reference) -> Output {
        let chi1 = self.chi1.take().unwrap_or(f64::NAN);
        let chi2 = self.vel.pending().unwrap_or(f64::NAN);
        self.vel.forget();
        Output::rejected(self.u_prev, chi1, chi2, m.q - r.0[0])
    }
}

/// What the block-control law computes at a state: the bounded control, the
/// sliding surface, and the identifier's regressors and predictions there.
struct Computed {
    u: f64,
    surface: f64,
    z1: [f64; Z1_LEN],
    chi1_next: f64,
    drift2: f64,
    z2: [f64; crate::velocity::LEN],
}

impl Dnbc {
    /// The block-control law at state x = (x1, x2) with the identifier's
    /// estimates chi = (chi1, chi2) and the reference window r: block 1 now,
    /// and one step ahead at the identifier's prediction of x1; block 2
    /// drives the sliding surface S_D = chi2 - x2d.
    fn law(&self, x: (f64, f64), chi: (f64, f64), r: [f64; 3], period: f64) -> Computed {
        let [x1d0, x1d1, x1d2] = r;
        let (drift1, z1) = self.drift1(x.0);
        // Law::Measured: the errors from the measured state (docs/dnbc.md "Untold").
        let e = if self.cfg.law == Law::Measured { x } else { chi };
        let x2d = self.pseudo_control(drift1, e.0, x1d0, x1d1, period);
        let chi1_next = x.0 + period * x.1 + self.ekf1.predict(&z1);
        let x2d_next = self.pseudo_control(self.drift1(chi1_next).0, chi1_next, x1d1, x1d2, period);
        let surface = e.1 - x2d;
        let (drift2, z2) = self.vel.drift(x.0, x.1);
        let u_eq = (x2d_next + self.cfg.k2 * surface - drift2) / self.vel.input_gain(period);
        Computed { u: bound(u_eq, self.cfg.u0), surface, z1, chi1_next, drift2, z2 }
    }

    /// delay_ticks = 1: the command computed now acts during the next
    /// period, while the previous one acts during this. The identifier
    /// predicts the next state with the torque in flight (and learns against
    /// it), and the law is the undelayed one, one step ahead: at that
    /// predicted state, against the reference one period later (its third
    /// value extrapolated, quadratically). The predicted velocity carries the
    /// running mean of the innovations (docs/dnbc.md "Delay").
    fn step_delayed(&mut self, m: Measurement, r: Reference, period: f64) -> Output {
        let applied = std::mem::replace(&mut self.applied_prev, m.applied);
        let compared = self.chi1.is_some() && self.vel.pending().is_some();
        let (chi1, chi2, e1) = self.learn(&m, applied, period);
        let (x1, x2) = (m.q, m.dq);
        let (_, z1) = self.drift1(x1);
        let chi1_next = x1 + period * x2 + self.ekf1.predict(&z1);
        let (drift2, z2) = self.vel.drift(x1, x2);
        // The law acts on a prediction one period further than the one the
        // identifier learns on: the bias its weights have not learned yet
        // would count twice, so the running mean of the innovations is added.
        self.bias.update(Some(x2 - chi2).filter(|_| compared));
        let chi2_next = self.vel.commit(z2, drift2, self.u_prev, period) + self.bias.value();
        let ahead = r.one_period_later().0;
        let Computed { u, surface, .. } = self.law((chi1_next, chi2_next), (chi1_next, chi2_next), ahead, period);
        self.chi1 = Some(chi1_next);
        self.z1_prev = z1;
        self.u_prev = u;
        self.started = true;
        Output { u, chi1, chi2, tracking_error: x1 - r.0[0], ident_error: e1, surface, status: Status::Ok }
    }
}

impl JointController for Dnbc {
    fn step(&mut self, m: Measurement, r: Reference, period: f64) -> Output {
        let reference_ok = r.0.iter().all(|v| v.is_finite());
        if !plausible(&m, self.cfg.max_abs_q, self.cfg.max_abs_dq) || !reference_ok || !(period > 0.0) {
            return self.hold(&m, &r);
        }
        if self.cfg.delay_ticks == 1 {
            return self.step_delayed(m, r, period);
        }
        let (chi1, chi2, e1) = self.learn(&m, m.applied, period);
        let Computed { u, surface, z1, chi1_next, drift2, z2 } = self.law((m.q, m.dq), (chi1, chi2), r.0, period);
        self.vel.commit(z2, drift2, u, period);
        self.chi1 = Some(chi1_next);
        self.z1_prev = z1;
        self.u_prev = u;
        self.started = true;
        Output { u, chi1, chi2, tracking_error: m.q - r.0[0], ident_error: e1, surface, status: Status::Ok }
    }

    fn resync(&mut self) {
        self.chi1 = None;
        self.vel.forget();
        self.started = true;
    }

    fn snapshot(&self) -> crate::LearnedState {
        crate::LearnedState {
            scheme: "dnbc".into(),
            nets: crate::snapshot_nets(&[&self.ekf1, self.vel.ekf()]),
            memory: vec![self.u_prev],
        }
    }

    /// The pending prediction is not restored (a snapshot is older than the
    /// present sample): the next step starts from the measurement.
    fn restore(&mut self, s: &crate::LearnedState) -> Result<(), crate::RestoreError> {
        crate::restore_nets(s, "dnbc", &mut [&mut self.ekf1, self.vel.ekf_mut()], 1)?;
        self.u_prev = crate::bound(s.memory[0], self.cfg.u0);
        self.vel.set_last_torque(self.u_prev);
        self.resync();
        Ok(())
    }

    fn gains(&self) -> &'static [Gain] {
        Gain::NEURAL
    }

    fn gain(&self, gain: Gain) -> Option<f64> {
        neural_gain(gain, self.cfg.k1, self.cfg.k2, [&self.cfg.ekf1, &self.cfg.ekf2])
    }

    /// k1 and k2 act in the law from the next step; an EKF's Q, R or eta in
    /// its next update (weights and P kept; the learned input gain's own Q
    /// is not ekf2.q).
    fn set_gain(&mut self, gain: Gain, value: f64) -> Result<(), TuneError> {
        let mut cfg = self.cfg;
        let c = &mut cfg;
        let field = set_neural_gain(gain, value, (&mut c.k1, &mut c.k2), [&mut c.ekf1, &mut c.ekf2], "dnbc")?;
        let refused = |reason: String| TuneError::OutOfRange { gain, value, reason };
        cfg.validate().map_err(|e| refused(e.to_string()))?;
        match field {
            Some((1, f)) => f.apply(&mut self.ekf1, &cfg.ekf1, Z1_LEN),
            Some((_, f)) => f.apply(self.vel.ekf_mut(), &cfg.ekf2, crate::velocity::Z2_LEN),
            None => Ok(()),
        }
        .map_err(|e| refused(e.to_string()))?;
        self.cfg = cfg;
        Ok(())
    }

    fn u0(&self) -> f64 {
        self.cfg.u0
    }

    fn trace_p(&self) -> f64 {
        self.ekf1.trace_p() + self.vel.ekf().trace_p()
    }

    fn weight_norm(&self) -> f64 {
        self.ekf1.weight_norm().hypot(self.vel.ekf().weight_norm())
    }

    fn covariance_health(&self) -> crate::CovarianceHealth {
        crate::covariance_health(&[&self.ekf1, self.vel.ekf()])
    }

    fn covariance_resets(&self) -> u64 {
        self.ekf1.resets() + self.vel.ekf().resets()
    }
}
