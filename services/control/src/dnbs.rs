//! DNBS — decentralized neural backstepping of one joint (SPEC §5).
//!
//! Two high-order neural networks with tanh activations, trained on-line by
//! the EKF, no identifier. The model is used as a 2-step-ahead predictor:
//!
//! ```text
//! alpha1(k) = w1^T z1(k)     virtual control: the velocity x2 should have
//!   z1 = [ s(e_a/c1), s(e_0/c1), 1, s(x1), s(x1d(k+2)) ]
//!        e_a = x1d(k+2) - x1(k),  e_0 = x1d(k) - x1(k)
//! u(k)      = w2^T z2(k)     actual control, saturated to |u| <= u0
//!   z2 = [ s((alpha1 - x2)/c2), 1, s(x1), s(beta x2), s(x1) s(beta x2) ]
//! ```
//!
//! Initial weights are the nominal backstepping law of a crude model (a
//! rough inertia m, nothing else), so the loop is stable from the first
//! sample and learning refines it (SPEC §5 design note):
//!
//! * `alpha1 = (e_a - k1 e_0) / (2T)`: moving at alpha1 for two periods gives
//!   `x1d - x1` at k+2 equal to `k1` times its value at k — weights
//!   `c1/(2T)` and `-k1 c1/(2T)` on the first two terms (tanh(v) ≈ v);
//! * `u = m (1 - k2) (alpha1 - x2) / T`: the velocity error shrinks by `k2`
//!   per step — weight `m (1 - k2) c2 / T` on the first term.
//!
//! Gravity, friction and coupling are what the remaining weights learn.
//!
//! Training (SPEC §5 errors, H = z): `e1(k) = x1d(k) - x1(k)`,
//! `e2(k) = x2(k) - alpha1(k-1)`, each paired with the regressor that
//! produced the output it judges (the previous step's). Sign convention,
//! derived in docs/dnbs.md: an update must move each network's output
//! *against* its error — `alpha1` up when the joint lags its reference
//! (`w1 += eta K e1`), `u` down when the joint is faster than `alpha1`
//! (`w2 -= eta K e2`). Each error is expressed in its network's output units
//! through the crude model (`e1 / (2T)` rad/s, `m e2 / T` N m), so that one
//! EKF step can correct at most what would cancel the error in one step.

use nm_neural::{EkfTrainer, HighOrderTerms};

use crate::settings::GainLearning;
use crate::settings::{ConfigError, EkfSettings};
use crate::tune::{neural_gain, set_neural_gain, Gain, TuneError};
use crate::velocity::VelocityModel;
use crate::{bound, plausible, JointController, Measurement, Output, Reference};

/// Gains and settings of one DNBS joint controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DnbsConfig {
    /// Two-step position error contraction of the nominal virtual control, |k1| < 1.
    pub k1: f64,
    /// One-step velocity error contraction of the nominal control, |k2| < 1.
    pub k2: f64,
    /// Actuator bound u0 (N m or N).
    pub u0: f64,
    /// Rough inertia m of the joint (kg m² or kg).
    pub inertia: f64,
    /// Position-error scale c1 before tanh (rad): errors well below c1 stay linear.
    pub c1: f64,
    /// Velocity-error scale c2 before tanh (rad/s).
    pub c2: f64,
    /// tanh slope on the velocity input of the friction terms.
    pub beta_dq: f64,
    /// EKF of the virtual-control network.
    pub ekf1: EkfSettings,
    /// EKF of the control network.
    pub ekf2: EkfSettings,
    /// Plausibility box for measurements.
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
    /// Learn the input gain on-line and scale the control by it (`None`:
    /// the nominal law's inertia is taken as exact). docs/dnbs.md.
    pub gain: Option<GainLearning>,
    /// Periods of actuation delay compensated (0 or 1; docs/dnbs.md "Delay").
    pub delay_ticks: u32,
}

/// The gain estimator's velocity predictor: DNBC's second block with its
/// shipped EKF settings and logistic slopes (docs/dnbs.md).
const VELOCITY_EKF: EkfSettings = EkfSettings::new(1e-2, 1e-6, 1e-2, 1.0);
const VELOCITY_BETA_Q: f64 = 1.0;

const Z1_LEN: usize = 5;
const Z2_LEN: usize = 5;

impl DnbsConfig {
    /// Check the ranges: |k1|, |k2| < 1; u0, inertia, scales, slope, bounds > 0; EKF settings.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, k) in [("k1", self.k1), ("k2", self.k2)] {
            if !(k.abs() < 1.0) {
                return Err(ConfigError::GainOutOfRange(name));
            }
        }
        let positive = [
            ("u0", self.u0),
            ("inertia", self.inertia),
            ("c1", self.c1),
            ("c2", self.c2),
            ("beta_dq", self.beta_dq),
            ("max_abs_q", self.max_abs_q),
            ("max_abs_dq", self.max_abs_dq),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ConfigError::NotPositive(name));
            }
        }
        for (name, s, len) in [("ekf1", &self.ekf1, Z1_LEN), ("ekf2", &self.ekf2, Z2_LEN)] {
            s.config(len).validate().map_err(|e| ConfigError::Ekf(name, e))?;
        }
        if self.delay_ticks > 1 {
            return Err(ConfigError::Delay(self.delay_ticks));
        }
        self.gain.map_or(Ok(()), |g| g.validate()).map_err(ConfigError::Gain)
    }
}

/// One step's regressors, virtual control and control, kept until the
/// sample that judges them.
type Outputs = ([f64; Z1_LEN], [f64; Z2_LEN], f64, f64);

/// The DNBS controller of one joint.
pub struct Dnbs {
    cfg: DnbsConfig,
    terms1: HighOrderTerms,
    terms2: HighOrderTerms,
    net1: EkfTrainer,
    net2: EkfTrainer,
    /// Regressors and virtual control of the previous step (None before the first).
    prev: Option<([f64; Z1_LEN], [f64; Z2_LEN], f64)>,
    /// Sample period the initial weights were built for (set at the first step).
    period: Option<f64>,
    u_prev: f64,
    /// The input-gain estimator and, with a delay, the predictor of the next
    /// velocity (None: no delay and the gain taken as exact).
    vel: Option<VelocityModel>,
    /// delay_ticks = 1: the outputs of the last two steps (oldest first),
    /// judged two periods later; the torques reported applied at the last
    /// two steps (newest first); the command before `u_prev`.
    in_flight: [Option<Outputs>; 2],
    applied_prev: [f64; 2],
    u_prev2: f64,
    /// +1: the convergent convention (docs/dnbs.md); -1: the dissertation's
    /// literal `w - eta K e1` on the first network, kept only to show it diverge.
    sign1: f64,
}

fn first_order(n: usize, bias_at: usize) -> Vec<Vec<(usize, u32)>> {
    let mut t: Vec<Vec<(usize, u32)>> = (0..n).map(|i| vec![(i, 1)]).collect();
    t.insert(bias_at, vec![]);
    t
}

impl Dnbs {
    /// A controller whose weights are set from the nominal law at its first step
    /// (the period is only known then).
    pub fn new(cfg: DnbsConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let ekf = |s: &EkfSettings, len: usize, name| {
            EkfTrainer::new(&vec![0.0; len], s.config(len)).map_err(|e| ConfigError::Ekf(name, e))
        };
        // z1 = [s(ea), s(e0), 1, s(x1), s(x1d2)]; z2 = [s(ev), 1, s(x1), s(bx2), s(x1) s(bx2)].
        let terms1 = HighOrderTerms::new(4, first_order(4, 2)).expect("static z1 terms");
        let mut t2 = first_order(3, 1);
        t2.push(vec![(1, 1), (2, 1)]);
        let terms2 = HighOrderTerms::new(3, t2).expect("static z2 terms");
        Ok(Self {
            net1: ekf(&cfg.ekf1, Z1_LEN, "ekf1")?,
            net2: ekf(&cfg.ekf2, Z2_LEN, "ekf2")?,
            terms1,
            terms2,
            cfg,
            prev: None,
            period: None,
            u_prev: 0.0,
            vel: if cfg.gain.is_some() || cfg.delay_ticks > 0 {
                Some(
                    VelocityModel::new(cfg.inertia, VELOCITY_BETA_Q, cfg.beta_dq, &VELOCITY_EKF, cfg.gain, false)
                        .map_err(|e| ConfigError::Ekf("gain", e))?,
                )
            } else {
                None
            },
            in_flight: [None; 2],
            applied_prev: [f64::NAN; 2],
            u_prev2: 0.0,
            sign1: 1.0,
        })
    }

    /// The same controller with the dissertation's literal update sign on the
    /// virtual-control network (`w1 - eta K e1`, e1 = x1d - x1). It diverges:
    /// this exists for the test that shows it, not for use.
    #[doc(hidden)]
    pub fn with_literal_dissertation_sign(mut self) -> Self {
        self.sign1 = -1.0;
        self
    }

    /// Nominal backstepping weights for period T.
    fn nominal_weights(&mut self, t: f64) {
        let c = &self.cfg;
        let w1 = [c.c1 / (2.0 * t), -c.k1 * c.c1 / (2.0 * t), 0.0, 0.0, 0.0];
        let w2 = [c.inertia * (1.0 - c.k2) * c.c2 / t, 0.0, 0.0, 0.0, 0.0];
        // Refused only if T is so small that a weight overflows: the previous weights stay.
        let _ = self.net1.set_weights(&w1);
        let _ = self.net2.set_weights(&w2);
        self.period = Some(t);
    }

    /// Carry the weights over a change of k1 or k2 from `k_old`: the nominal
    /// law's part of them moves by what the gains change (w1's second weight
    /// by `-dk1 c1/(2T)`, w2's first by `-m dk2 c2/T`), what was learned on
    /// top is kept. Before the first step there is nothing to carry: the
    /// nominal weights are built then, from the gains in force.
    fn shift_nominal(&mut self, k_old: (f64, f64)) {
        let Some(t) = self.period else { return };
        let c = &self.cfg;
        let mut w1 = self.net1.weights().to_vec();
        let mut w2 = self.net2.weights().to_vec();
        w1[1] -= (c.k1 - k_old.0) * c.c1 / (2.0 * t);
        w2[0] -= c.inertia * (c.k2 - k_old.1) * c.c2 / t;
        // Refused only on an overflow (T tiny): the previous weights stay.
        let _ = self.net1.set_weights(&w1);
        let _ = self.net2.set_weights(&w2);
    }

    fn z1(&self, x1: f64, r: &Reference) -> [f64; Z1_LEN] {
        let c1 = self.cfg.c1;
        let act = [((r.0[2] - x1) / c1).tanh(), ((r.0[0] - x1) / c1).tanh(), x1.tanh(), r.0[2].tanh()];
        let mut z = [0.0; Z1_LEN];
        self.terms1.eval(&act, &mut z);
        z
    }

    fn z2(&self, x1: f64, x2: f64, alpha1: f64) -> [f64; Z2_LEN] {
        let act = [((alpha1 - x2) / self.cfg.c2).tanh(), x1.tanh(), (self.cfg.beta_dq * x2).tanh()];
        let mut z = [0.0; Z2_LEN];
        self.terms2.eval(&act, &mut z);
        z
    }

    /// Train both networks on what the previous step's outputs achieved.
    ///
    /// Anti-windup: no update after a step whose control sat on the bound.
    /// The joint could not follow the networks then, so the errors say
    /// nothing about their weights, and integrating them winds the outputs up
    /// (on the PA10's start-up offset that turned into a limit cycle at the
    /// bounds).
    fn learn(&mut self, m: &Measurement, r: &Reference, t: f64) {
        if let Some((z1, z2, alpha1)) = self.prev {
            self.train((z1, z2, alpha1, self.u_prev), m, r, t);
        }
    }

    /// One update of both networks from the outputs `judged` (regressors,
    /// virtual control, control) and the sample that judges them; none after
    /// a control on the bound (see [`learn`](Self::learn)).
    fn train(&mut self, judged: Outputs, m: &Measurement, r: &Reference, t: f64) {
        let (z1, z2, alpha1, u) = judged;
        if u.abs() < self.cfg.u0 * (1.0 - 1e-9) {
            self.net1.update(&z1, self.sign1 * (r.0[0] - m.q) / (2.0 * t));
            self.net2.update(&z2, -self.cfg.inertia * (m.dq - alpha1) / t);
        }
    }

    /// Every EKF: the two networks, then the gain estimator's if any.
    fn ekfs(&self) -> impl Iterator<Item = &EkfTrainer> {
        [&self.net1, &self.net2].into_iter().chain(self.vel.as_ref().map(VelocityModel::ekf))
    }

    /// delay_ticks = 1: the command computed now acts during the next period.
    /// The law is the undelayed one, one step ahead: at the state predicted
    /// for the next sample (the velocity block with the torque in flight),
    /// against the reference one period later (third value extrapolated);
    /// each step's outputs are judged by the sample two periods later.
    ///
    /// The measured velocity is the difference of two position readings over
    /// the period (the encoder's), the mean velocity over it: the next one
    /// moves by half the torque in flight and half the one acting now. So
    /// the velocity block predicts and learns with the mean of those two
    /// torques (and of the two the plant reported applied). With the torque
    /// in flight alone it over-predicts every change of torque: an
    /// alternating torque moves the measured velocity by nothing and the
    /// prediction by its full swing, and the law answers each command with
    /// about -(1 - k2) times it — the ANAT's joints chattered at half the
    /// sampling rate (docs/dnbs.md "Delay").
    fn step_delayed(&mut self, m: Measurement, r: Reference, t: f64) -> Output {
        let judged = self.in_flight[0].take();
        self.in_flight[0] = self.in_flight[1].take();
        if let Some(judged) = judged {
            self.train(judged, &m, &r, t);
        }
        let [applied, applied2] = self.applied_prev;
        self.applied_prev = [m.applied, applied];
        let vel = self.vel.as_mut().expect("a delayed DNBS always has its velocity block");
        vel.learn(m.dq, (applied + applied2) / 2.0, t);
        let (drift, zv) = vel.drift(m.q, m.dq);
        let x2 = vel.commit(zv, drift, (self.u_prev + self.u_prev2) / 2.0, t);
        let g = vel.gain_ratio();
        let x1 = m.q + t * m.dq;
        let ahead = r.one_period_later();
        let z1 = self.z1(x1, &ahead);
        let alpha1 = self.net1.predict(&z1);
        let z2 = self.z2(x1, x2, alpha1);
        let u = bound(self.net2.predict(&z2) / g, self.cfg.u0);
        self.in_flight[1] = Some((z1, z2, alpha1, u));
        self.u_prev2 = self.u_prev;
        self.u_prev = u;
        Output::without_identifier(u, m.q - r.0[0], x2 - alpha1)
    }

    fn hold(&mut self, m: &Measurement, r: &Reference) -> Output {
        self.prev = None;
        self.in_flight = [None; 2];
        if let Some(v) = &mut self.vel {
            v.forget();
        }
        Output::rejected(self.u_prev, f64::NAN, f64::NAN, m.q - r.0[0])
    }
}

impl JointController for Dnbs {
    fn step(&mut self, m: Measurement, r: Reference, period: f64) -> Output {
        let finite_ref = r.0.iter().all(|v| v.is_finite());
        if !plausible(&m, self.cfg.max_abs_q, self.cfg.max_abs_dq) || !finite_ref || !(period > 0.0) {
            return self.hold(&m, &r);
        }
        if self.period != Some(period) {
            self.nominal_weights(period);
            self.prev = None;
            self.in_flight = [None; 2];
        }
        if self.cfg.delay_ticks == 1 {
            return self.step_delayed(m, r, period);
        }
        self.learn(&m, &r, period);
        let z1 = self.z1(m.q, &r);
        let alpha1 = self.net1.predict(&z1);
        let z2 = self.z2(m.q, m.dq, alpha1);
        // The network's torque is for the nominal inertia; the joint's is m / g.
        let u = match &mut self.vel {
            Some(v) => {
                v.learn(m.dq, m.applied, period);
                let u = bound(self.net2.predict(&z2) / v.gain_ratio(), self.cfg.u0);
                let (drift, zv) = v.drift(m.q, m.dq);
                v.commit(zv, drift, u, period);
                u
            }
            None => bound(self.net2.predict(&z2), self.cfg.u0),
        };
        self.prev = Some((z1, z2, alpha1));
        self.u_prev = u;
        Output::without_identifier(u, m.q - r.0[0], m.dq - alpha1)
    }

    fn resync(&mut self) {
        self.prev = None;
        self.in_flight = [None; 2];
        if let Some(v) = &mut self.vel {
            v.forget();
        }
    }

    fn snapshot(&self) -> crate::LearnedState {
        crate::LearnedState {
            scheme: "dnbs".into(),
            nets: crate::snapshot_nets(&self.ekfs().collect::<Vec<_>>()),
            memory: vec![self.period.unwrap_or(f64::NAN), self.u_prev, self.cfg.k1, self.cfg.k2],
        }
    }

    /// Restores the period the weights were learned at, so the first step does
    /// not reset them to the nominal law.
    fn restore(&mut self, s: &crate::LearnedState) -> Result<(), crate::RestoreError> {
        let nets = self.ekfs().count();
        crate::check_shape(s, "dnbs", nets, 4)?;
        let period = s.memory[0];
        if !(period > 0.0 && period.is_finite()) {
            return Err(crate::RestoreError::Period(period));
        }
        if let Some(index) = s.memory.iter().skip(1).position(|v| !v.is_finite()) {
            return Err(crate::RestoreError::Memory { index: index + 1 });
        }
        let mut nets = vec![&mut self.net1, &mut self.net2];
        nets.extend(self.vel.as_mut().map(VelocityModel::ekf_mut));
        crate::restore_nets(s, "dnbs", &mut nets, 4)?;
        self.period = Some(period);
        // The weights were learned under the snapshot's k1, k2; the gains
        // in force may have been changed since (`ctl set`, docs/tuning.md).
        self.shift_nominal((s.memory[2], s.memory[3]));
        self.u_prev = crate::bound(s.memory[1], self.cfg.u0);
        self.u_prev2 = self.u_prev;
        self.prev = None;
        self.in_flight = [None; 2];
        Ok(())
    }

    fn gains(&self) -> &'static [Gain] {
        Gain::NEURAL
    }

    fn gain(&self, gain: Gain) -> Option<f64> {
        neural_gain(gain, self.cfg.k1, self.cfg.k2, [&self.cfg.ekf1, &self.cfg.ekf2])
    }

    /// k1 and k2 shape the nominal law the weights started from: a change
    /// moves that part of the weights ([`Dnbs::shift_nominal`]) and keeps
    /// what was learned. An EKF's Q, R or eta act in its next update.
    fn set_gain(&mut self, gain: Gain, value: f64) -> Result<(), TuneError> {
        let mut cfg = self.cfg;
        let c = &mut cfg;
        let field = set_neural_gain(gain, value, (&mut c.k1, &mut c.k2), [&mut c.ekf1, &mut c.ekf2], "dnbs")?;
        let refused = |reason: String| TuneError::OutOfRange { gain, value, reason };
        cfg.validate().map_err(|e| refused(e.to_string()))?;
        match field {
            Some((1, f)) => f.apply(&mut self.net1, &cfg.ekf1, Z1_LEN),
            Some((_, f)) => f.apply(&mut self.net2, &cfg.ekf2, Z2_LEN),
            None => Ok(()),
        }
        .map_err(|e| refused(e.to_string()))?;
        let k_old = (self.cfg.k1, self.cfg.k2);
        self.cfg = cfg;
        self.shift_nominal(k_old);
        Ok(())
    }

    fn u0(&self) -> f64 {
        self.cfg.u0
    }

    fn trace_p(&self) -> f64 {
        self.ekfs().map(EkfTrainer::trace_p).sum()
    }

    fn weight_norm(&self) -> f64 {
        self.ekfs().map(EkfTrainer::weight_norm).fold(0.0, f64::hypot)
    }

    fn covariance_health(&self) -> crate::CovarianceHealth {
        crate::covariance_health(&self.ekfs().collect::<Vec<_>>())
    }

    fn covariance_resets(&self) -> u64 {
        self.ekfs().map(EkfTrainer::resets).sum()
    }
}
