//! The 2-DOF direct-drive arm in closed form (`docs/PLANTS.md`).
//!
//! Vertical plane, gravity acts, both angles measured from the downward
//! vertical (`q2` relative to link 1), so `q = 0` hangs straight down.

use crate::{joint_friction, Dynamics};

/// Physical parameters of the 2-DOF arm (SI units).
///
/// `m*` link masses (kg), `l*` link lengths (m), `lc*` distance from the joint
/// to the link's centre of mass (m), `i*` link inertia about its centre of
/// mass (kg m²), `g` gravitational acceleration (m/s²), `fv` viscous friction
/// (N m s/rad), `fc` Coulomb friction (N m), `eps` Coulomb smoothing
/// velocity (rad/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoDofParams {
    pub m1: f64,
    pub l1: f64,
    pub lc1: f64,
    pub i1: f64,
    pub m2: f64,
    pub l2: f64,
    pub lc2: f64,
    pub i2: f64,
    pub g: f64,
    pub fv: [f64; 2],
    pub fc: [f64; 2],
    pub eps: f64,
}

impl TwoDofParams {
    /// Dissertation Table 5.1 (m1 = 23.902 kg, l1 = 0.45 m, lc1 = 0.091 m,
    /// I1 = 1.266 kg m²; m2 = 3.880 kg, l2 = 0.45 m, lc2 = 0.048 m,
    /// I2 = 0.093 kg m²) with Reyes & Kelly (2001) friction
    /// fv = (2.288, 0.175) N m s/rad, fc = (7.17, 1.734) N m,
    /// eps = 0.01 rad/s, g = 9.81 m/s².
    pub fn dissertation() -> Self {
        Self {
            m1: 23.902,
            l1: 0.45,
            lc1: 0.091,
            i1: 1.266,
            m2: 3.880,
            l2: 0.45,
            lc2: 0.048,
            i2: 0.093,
            g: 9.81,
            fv: [2.288, 0.175],
            fc: [7.17, 1.734],
            eps: 0.01,
        }
    }

    /// The same parameters without friction (`fv = fc = 0`; `eps` kept).
    pub fn frictionless(self) -> Self {
        Self { fv: [0.0; 2], fc: [0.0; 2], ..self }
    }
}

/// The 2-DOF direct-drive arm, vertical plane, angles from the downward
/// vertical, closed form (PLANTS.md Christoffel form):
///
/// ```text
/// M11 = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos q2) + I1 + I2
/// M12 = M21 = m2 (lc2² + l1 lc2 cos q2) + I2
/// M22 = m2 lc2² + I2
/// h   = m2 l1 lc2 sin q2
/// C   = [ -h dq2   -h (dq1 + dq2) ;  h dq1   0 ]
/// g1  = (m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2)
/// g2  = m2 lc2 g sin(q1 + q2)
/// ```
///
/// `l2` does not enter the dynamics (only the centre of mass of link 2 does).
/// All trait slices have length 2 (matrices 4, row-major); shorter slices panic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoDofArm {
    pub params: TwoDofParams,
}

impl TwoDofArm {
    /// Wraps the parameters; no validation (a non-physical set shows up as
    /// `forward` returning false).
    pub fn new(params: TwoDofParams) -> Self {
        Self { params }
    }

    /// `h(q2) = m2 l1 lc2 sin q2` (kg m²).
    fn h(&self, q2: f64) -> f64 {
        let p = &self.params;
        p.m2 * p.l1 * p.lc2 * q2.sin()
    }

    /// Coriolis/centrifugal matrix (kg m²/s, 2x2 row-major into `c`, len 4):
    /// `C = [ -h dq2, -h (dq1 + dq2) ; h dq1, 0 ]`, `h = m2 l1 lc2 sin q2`.
    /// This choice makes `dM/dt - 2C` skew-symmetric.
    pub fn coriolis(&self, q: &[f64], dq: &[f64], c: &mut [f64]) {
        let h = self.h(q[1]);
        c[0] = -h * dq[1];
        c[1] = -h * (dq[0] + dq[1]);
        c[2] = h * dq[0];
        c[3] = 0.0;
    }

    /// `C(q,dq) dq` (N m): `(-h (2 dq1 dq2 + dq2²), h dq1²)`.
    fn coriolis_times_dq(&self, q: &[f64], dq: &[f64]) -> [f64; 2] {
        let h = self.h(q[1]);
        [-h * (2.0 * dq[0] * dq[1] + dq[1] * dq[1]), h * dq[0] * dq[0]]
    }

    /// `M(q)` as `[M11, M12, M22]` (kg m²).
    fn mass_terms(&self, q2: f64) -> [f64; 3] {
        let p = &self.params;
        let c2 = q2.cos();
        let lc2sq = p.lc2 * p.lc2;
        let m11 = p.m1 * p.lc1 * p.lc1 + p.m2 * (p.l1 * p.l1 + lc2sq + 2.0 * p.l1 * p.lc2 * c2) + p.i1 + p.i2;
        let m12 = p.m2 * (lc2sq + p.l1 * p.lc2 * c2) + p.i2;
        let m22 = p.m2 * lc2sq + p.i2;
        [m11, m12, m22]
    }
}

impl Dynamics for TwoDofArm {
    /// Always 2.
    fn dof(&self) -> usize {
        2
    }

    /// `M(q)` (kg m²) into `m` = `[M11, M12, M21, M22]`; depends on `q2` only.
    fn mass_matrix(&self, q: &[f64], m: &mut [f64]) {
        let [m11, m12, m22] = self.mass_terms(q[1]);
        m[0] = m11;
        m[1] = m12;
        m[2] = m12;
        m[3] = m22;
    }

    /// `g1 = (m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2)`,
    /// `g2 = m2 lc2 g sin(q1 + q2)` (N m).
    fn gravity(&self, q: &[f64], g: &mut [f64]) {
        let p = &self.params;
        let s12 = p.m2 * p.lc2 * p.g * (q[0] + q[1]).sin();
        g[0] = (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * q[0].sin() + s12;
        g[1] = s12;
    }

    /// `f_i = fv_i dq_i + fc_i tanh(dq_i / eps)` (N m).
    fn friction(&self, dq: &[f64], f: &mut [f64]) {
        let p = &self.params;
        for i in 0..2 {
            f[i] = joint_friction(p.fv[i], p.fc[i], p.eps, dq[i]);
        }
    }

    /// `tau = M(q) ddq + C(q,dq) dq + g(q)` (N m), no friction.
    fn inverse(&self, q: &[f64], dq: &[f64], ddq: &[f64], tau: &mut [f64]) {
        let [m11, m12, m22] = self.mass_terms(q[1]);
        let cdq = self.coriolis_times_dq(q, dq);
        self.gravity(q, tau);
        tau[0] += m11 * ddq[0] + m12 * ddq[1] + cdq[0];
        tau[1] += m12 * ddq[0] + m22 * ddq[1] + cdq[1];
    }

    /// `ddq = M^-1 (tau - C dq - g - f)` (rad/s²) by the explicit 2x2
    /// inverse. Returns false if `M11 <= 0` or `det M <= 0` (not positive
    /// definite) or the result is not finite.
    fn forward(&self, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) -> bool {
        let [m11, m12, m22] = self.mass_terms(q[1]);
        let det = m11 * m22 - m12 * m12;
        // Negated test so that NaN also fails.
        if !(m11 > 0.0 && det > 0.0) {
            return false;
        }
        let cdq = self.coriolis_times_dq(q, dq);
        let mut gf = [0.0; 2];
        self.gravity(q, &mut gf);
        let mut fr = [0.0; 2];
        self.friction(dq, &mut fr);
        let r0 = tau[0] - cdq[0] - gf[0] - fr[0];
        let r1 = tau[1] - cdq[1] - gf[1] - fr[1];
        ddq[0] = (m22 * r0 - m12 * r1) / det;
        ddq[1] = (m11 * r1 - m12 * r0) / det;
        ddq[0].is_finite() && ddq[1].is_finite()
    }

    /// `E = 1/2 dq^T M(q) dq + V(q)` (J) with the potential zero at `q = 0`
    /// (arm hanging straight down), so `V >= 0`:
    /// `V = (m1 lc1 + m2 l1) g (1 - cos q1) + m2 lc2 g (1 - cos(q1 + q2))`.
    fn energy(&self, q: &[f64], dq: &[f64]) -> f64 {
        let p = &self.params;
        let [m11, m12, m22] = self.mass_terms(q[1]);
        let kinetic = 0.5 * (m11 * dq[0] * dq[0] + 2.0 * m12 * dq[0] * dq[1] + m22 * dq[1] * dq[1]);
        let potential =
            (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * (1.0 - q[0].cos()) + p.m2 * p.lc2 * p.g * (1.0 - (q[0] + q[1]).cos());
        kinetic + potential
    }
}
