//! A simulated arm: true state, RK4 sub-steps and encoder measurements.

use crate::{DifferentiatingEncoder, Dynamics, Encoder, Rk4};

/// A simulated arm: the model, its true state `(q, dq)`, RK4 with
/// `substeps` sub-steps inside each control period, and one differentiating
/// encoder per joint. Sizes are fixed at construction (every `Vec` is
/// allocated once in [`ArmSimulator::new`]); `measure` and `step` never
/// allocate.
#[derive(Clone, Debug)]
pub struct ArmSimulator<D: Dynamics> {
    pub model: D,
    q: Vec<f64>,
    dq: Vec<f64>,
    rk4: Rk4,
    encoders: Vec<DifferentiatingEncoder>,
    substeps: u32,
}

impl<D: Dynamics> ArmSimulator<D> {
    /// Simulator starting at `q0` (rad), `dq0` (rad/s), with one encoder per
    /// joint and `substeps` RK4 steps per control period.
    ///
    /// # Panics
    /// If `q0`, `dq0` or `encoders` has a length other than `model.dof()`,
    /// or `substeps == 0` (construction-time configuration errors).
    pub fn new(model: D, q0: &[f64], dq0: &[f64], encoders: &[Encoder], substeps: u32) -> Self {
        let n = model.dof();
        assert_eq!(q0.len(), n, "ArmSimulator::new: q0 length != model.dof()");
        assert_eq!(dq0.len(), n, "ArmSimulator::new: dq0 length != model.dof()");
        assert_eq!(encoders.len(), n, "ArmSimulator::new: encoders length != model.dof()");
        assert!(substeps > 0, "ArmSimulator::new: substeps must be > 0");
        Self {
            model,
            q: q0.to_vec(),
            dq: dq0.to_vec(),
            rk4: Rk4::new(n),
            encoders: encoders.iter().map(|e| DifferentiatingEncoder::new(*e)).collect(),
            substeps,
        }
    }

    /// True joint positions (rad), length `dof()`.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// True joint velocities (rad/s), length `dof()`.
    pub fn dq(&self) -> &[f64] {
        &self.dq
    }

    /// Number of sub-steps per control period.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Measurement of the current state: `q_meas_i = quantize_i(q_i)` (rad)
    /// and `dq_meas_i = (q_meas_i(k) - q_meas_i(k-1)) / period` (rad/s, 0 on
    /// the first call). Updates the differentiators, so call it once per
    /// control period, with `period` (s) the time since the previous call.
    ///
    /// # Panics
    /// If `q_meas` or `dq_meas` has a length other than `dof()`.
    pub fn measure(&mut self, period: f64, q_meas: &mut [f64], dq_meas: &mut [f64]) {
        let n = self.q.len();
        assert_eq!(q_meas.len(), n, "ArmSimulator::measure: q_meas length != dof()");
        assert_eq!(dq_meas.len(), n, "ArmSimulator::measure: dq_meas length != dof()");
        for (i, enc) in self.encoders.iter_mut().enumerate() {
            let (qm, vm) = enc.measure(self.q[i], period);
            q_meas[i] = qm;
            dq_meas[i] = vm;
        }
    }

    /// Applies `tau` (N m, zero-order hold) for one control period `period`
    /// (s): `substeps` RK4 steps of `period / substeps`. Returns false, with
    /// the state untouched, if `tau.len() != dof()`, `period` is not finite
    /// and positive, or integration failed (see [`Rk4::advance`]).
    pub fn step(&mut self, tau: &[f64], period: f64) -> bool {
        self.rk4.advance(&self.model, &mut self.q, &mut self.dq, tau, period, self.substeps)
    }

    /// Resets the true state to `(q, dq)` and forgets the encoders' previous
    /// samples. Returns false (nothing changed) if a length differs from
    /// `dof()` or a value is not finite.
    pub fn reset(&mut self, q: &[f64], dq: &[f64]) -> bool {
        let n = self.q.len();
        let finite = q.iter().chain(dq).all(|x| x.is_finite());
        if q.len() != n || dq.len() != n || !finite {
            return false;
        }
        self.q.copy_from_slice(q);
        self.dq.copy_from_slice(dq);
        self.encoders.iter_mut().for_each(DifferentiatingEncoder::reset);
        true
    }
}
