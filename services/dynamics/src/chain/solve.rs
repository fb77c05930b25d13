//! Forward dynamics (Cholesky solve) and the [`Dynamics`] implementation.

use super::{SerialChain, MAX_DOF};
use crate::{joint_friction, Dynamics};

pub(crate) type Square = [[f64; MAX_DOF]; MAX_DOF];

/// Solves `A x = b` for symmetric positive definite `A` (leading `n x n`
/// block of `a`, lower triangle read) in place: `a` becomes the Cholesky
/// factor `L` (`A = L L^T`, lower triangle) and `b` becomes `x`.
///
/// Returns false (contents unspecified) if a pivot `A_jj - sum_k L_jk²` is
/// not finite and positive, i.e. `A` is not positive definite or holds a
/// NaN/infinity, or if `x` is not finite. O(n³/6), no allocation.
pub(crate) fn cholesky_solve(n: usize, a: &mut Square, b: &mut [f64; MAX_DOF]) -> bool {
    for j in 0..n {
        let pivot = a[j][j] - (0..j).map(|k| a[j][k] * a[j][k]).sum::<f64>();
        if !(pivot > 0.0 && pivot.is_finite()) {
            return false;
        }
        let l = pivot.sqrt();
        a[j][j] = l;
        for i in j + 1..n {
            a[i][j] = (a[i][j] - (0..j).map(|k| a[i][k] * a[j][k]).sum::<f64>()) / l;
        }
    }
    // L y = b, then L^T x = y.
    for i in 0..n {
        b[i] = (b[i] - (0..i).map(|k| a[i][k] * b[k]).sum::<f64>()) / a[i][i];
    }
    for i in (0..n).rev() {
        b[i] = (b[i] - (i + 1..n).map(|k| a[k][i] * b[k]).sum::<f64>()) / a[i][i];
    }
    b[..n].iter().all(|x| x.is_finite())
}

impl SerialChain {
    /// `(M(q)^-1)_jj`: the inverse of the smallest inertia joint j shows at
    /// q (the rest of the chain free), by the Cholesky solve of `M x = e_j`.
    /// NaN if M is not positive definite.
    pub fn inverse_mass_diagonal(&self, q: &[f64], j: usize) -> f64 {
        let mut a = self.mass_square(q);
        let mut b = [0.0; MAX_DOF];
        b[j] = 1.0;
        if cholesky_solve(self.joints.len(), &mut a, &mut b) {
            b[j]
        } else {
            f64::NAN
        }
    }

    /// `M(q)` by [`SerialChain::crba`] into a square stack array.
    fn mass_square(&self, q: &[f64]) -> Square {
        let n = self.joints.len();
        let mut flat = [0.0; MAX_DOF * MAX_DOF];
        self.crba(q, &mut flat[..n * n]);
        let mut a = [[0.0; MAX_DOF]; MAX_DOF];
        for (i, row) in a.iter_mut().enumerate().take(n) {
            row[..n].copy_from_slice(&flat[i * n..(i + 1) * n]);
        }
        a
    }
}

impl Dynamics for SerialChain {
    /// Number of joints `n` (1..=[`MAX_DOF`]).
    fn dof(&self) -> usize {
        self.joints.len()
    }

    /// `M(q)` by [`SerialChain::crba`] (armature on the diagonal), n*n row-major.
    fn mass_matrix(&self, q: &[f64], m: &mut [f64]) {
        self.crba(q, m);
    }

    /// `g(q) = rnea(q, 0, 0)` (N m or N).
    fn gravity(&self, q: &[f64], g: &mut [f64]) {
        let zero = [0.0; MAX_DOF];
        let n = self.joints.len();
        self.rnea(q, &zero[..n], &zero[..n], g);
    }

    /// `f_j = fv_j dq_j + fc_j tanh(dq_j / eps_j)` per joint (N m or N); the
    /// unsmoothed `fc_j sign(dq_j)` where `eps_j = 0`.
    fn friction(&self, dq: &[f64], f: &mut [f64]) {
        for (j, joint) in self.joints.iter().enumerate() {
            f[j] = joint_friction(joint.viscous, joint.coulomb, joint.eps, dq[j]);
        }
    }

    /// [`SerialChain::rnea`]: `tau = M(q) ddq + C(q,dq) dq + g(q)`, no friction.
    fn inverse(&self, q: &[f64], dq: &[f64], ddq: &[f64], tau: &mut [f64]) {
        self.rnea(q, dq, ddq, tau);
    }

    /// `ddq = M(q)^-1 (tau - rnea(q, dq, 0) - f(dq))` (rad/s² or m/s²) with
    /// `M` from CRBA and a hand-written Cholesky solve on stack arrays.
    /// Returns false (contents of `ddq` unspecified) if `q`, `dq` or `tau`
    /// holds a non-finite value, `M(q)` is not positive definite, or the
    /// result is not finite.
    fn forward(&self, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) -> bool {
        let n = self.joints.len();
        let mut inputs = q[..n].iter().chain(&dq[..n]).chain(&tau[..n]);
        if !inputs.all(|x| x.is_finite()) {
            return false;
        }
        let zero = [0.0; MAX_DOF];
        let (mut bias, mut fr, mut b) = ([0.0; MAX_DOF], [0.0; MAX_DOF], [0.0; MAX_DOF]);
        self.rnea(q, dq, &zero[..n], &mut bias[..n]);
        self.friction(dq, &mut fr[..n]);
        for j in 0..n {
            b[j] = tau[j] - bias[j] - fr[j];
        }
        let mut a = self.mass_square(q);
        if !cholesky_solve(n, &mut a, &mut b) {
            return false;
        }
        ddq[..n].copy_from_slice(&b[..n]);
        true
    }

    /// `E = 1/2 dq^T M(q) dq + V(q)` (J), `M` with armature (rotor kinetic
    /// energy included), `V = sum_j -m_j gravity . p_com_j` with `p_com_j`
    /// the world position of link `j`'s centre of mass: the potential is zero
    /// when every centre of mass is at the world (base frame) origin, so `V`
    /// may be negative.
    fn energy(&self, q: &[f64], dq: &[f64]) -> f64 {
        let n = self.joints.len();
        let a = self.mass_square(q);
        let mut kinetic = 0.0;
        for i in 0..n {
            kinetic += dq[i] * (0..n).map(|k| a[i][k] * dq[k]).sum::<f64>();
        }
        0.5 * kinetic + self.potential(q)
    }
}
