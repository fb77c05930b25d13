//! Fixed-step classical Runge–Kutta (RK4) integration of the rigid-body ODE.

use crate::Dynamics;

/// Fixed-step classical RK4 on the state `x = (q, dq)`, `dx/dt = (dq, ddq)`,
/// with `ddq = forward(q, dq, tau)` and `tau` held constant over the step
/// (zero-order hold).
///
/// Scratch is sized once in [`Rk4::new`]; [`Rk4::step`] and
/// [`Rk4::advance`] never allocate.
///
/// Step-size note (PLANTS.md): the smooth Coulomb term `fc tanh(dq/eps)`
/// makes the ODE stiff near `dq = 0`; for the 2-DOF arm with
/// `eps = 0.01 rad/s` keep `h` under about 1.4 ms (0.25–0.5 ms sub-steps).
#[derive(Clone, Debug)]
pub struct Rk4 {
    n: usize,
    /// Stage position and velocity.
    qs: Vec<f64>,
    vs: Vec<f64>,
    /// Stage acceleration.
    acc: Vec<f64>,
    /// Weighted sums of stage velocities / accelerations.
    qsum: Vec<f64>,
    vsum: Vec<f64>,
    /// Backup of the state for `advance` (restored on failure).
    bq: Vec<f64>,
    bv: Vec<f64>,
}

impl Rk4 {
    /// Integrator for models with `n` joints (allocates 7 n floats once).
    pub fn new(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self { n, qs: z(), vs: z(), acc: z(), qsum: z(), vsum: z(), bq: z(), bv: z() }
    }

    /// Number of joints this integrator was sized for.
    pub fn dof(&self) -> usize {
        self.n
    }

    fn sizes_ok<D: Dynamics + ?Sized>(&self, model: &D, q: &[f64], dq: &[f64], tau: &[f64]) -> bool {
        let n = self.n;
        model.dof() == n && q.len() == n && dq.len() == n && tau.len() == n
    }

    /// One RK4 step of size `h` (s): with `a_i = forward(q_i, v_i, tau)`,
    ///
    /// ```text
    /// (q_1, v_1) = (q, dq)
    /// (q_2, v_2) = (q + h/2 v_1, dq + h/2 a_1)
    /// (q_3, v_3) = (q + h/2 v_2, dq + h/2 a_2)
    /// (q_4, v_4) = (q + h   v_3, dq + h   a_3)
    /// q  <- q  + h/6 (v_1 + 2 v_2 + 2 v_3 + v_4)
    /// dq <- dq + h/6 (a_1 + 2 a_2 + 2 a_3 + a_4)
    /// ```
    ///
    /// `q` (rad), `dq` (rad/s), `tau` (N m), all of length `model.dof()`.
    /// Returns false, leaving `q` and `dq` untouched, if a length differs
    /// from the size given to [`Rk4::new`], `h` is not finite and positive,
    /// forward dynamics failed at a stage, or the result is not finite.
    pub fn step<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        q: &mut [f64],
        dq: &mut [f64],
        tau: &[f64],
        h: f64,
    ) -> bool {
        if !(self.sizes_ok(model, q, dq, tau) && h.is_finite() && h > 0.0) {
            return false;
        }
        if !model.forward(q, dq, tau, &mut self.acc) {
            return false;
        }
        self.qsum.copy_from_slice(dq);
        self.vsum.copy_from_slice(&self.acc);
        self.vs.copy_from_slice(dq);
        for (c, w) in [(0.5 * h, 2.0), (0.5 * h, 2.0), (h, 1.0)] {
            for j in 0..self.n {
                self.qs[j] = q[j] + c * self.vs[j];
                self.vs[j] = dq[j] + c * self.acc[j];
            }
            if !model.forward(&self.qs, &self.vs, tau, &mut self.acc) {
                return false;
            }
            for j in 0..self.n {
                self.qsum[j] += w * self.vs[j];
                self.vsum[j] += w * self.acc[j];
            }
        }
        self.commit(q, dq, h / 6.0)
    }

    /// `q += k qsum`, `dq += k vsum`, only if every new value is finite.
    fn commit(&mut self, q: &mut [f64], dq: &mut [f64], k: f64) -> bool {
        for j in 0..self.n {
            self.qs[j] = q[j] + k * self.qsum[j];
            self.vs[j] = dq[j] + k * self.vsum[j];
            if !(self.qs[j].is_finite() && self.vs[j].is_finite()) {
                return false;
            }
        }
        q.copy_from_slice(&self.qs);
        dq.copy_from_slice(&self.vs);
        true
    }

    /// `substeps` RK4 steps of size `h = period / substeps` (s), `tau` held
    /// over the whole period. Returns false, with `q` and `dq` restored to
    /// their values on entry, if `substeps == 0`, `period` is not finite and
    /// positive, or any step fails (see [`Rk4::step`]).
    pub fn advance<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        q: &mut [f64],
        dq: &mut [f64],
        tau: &[f64],
        period: f64,
        substeps: u32,
    ) -> bool {
        if substeps == 0 || !(period.is_finite() && period > 0.0) {
            return false;
        }
        if !self.sizes_ok(model, q, dq, tau) {
            return false;
        }
        self.bq.copy_from_slice(q);
        self.bv.copy_from_slice(dq);
        let h = period / f64::from(substeps);
        for _ in 0..substeps {
            if !self.step(model, q, dq, tau, h) {
                q.copy_from_slice(&self.bq);
                dq.copy_from_slice(&self.bv);
                return false;
            }
        }
        true
    }
}
