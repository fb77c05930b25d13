//! Cross-checks of the EKF trainer against independent textbook
//! formulations (STYLE §7): recursive least squares (Q = 0) and the standard
//! Kalman filter for a random-walk state (Q != 0). The reference filters are
//! written here with plain loops and share no code with the library.

mod common;

use common::{dot, rel_diff, rel_diff_to_max, Rng};
use nm_neural::{EkfConfig, EkfTrainer, UpdateOutcome};

type Mat = Vec<Vec<f64>>;

fn diag(d: &[f64]) -> Mat {
    let n = d.len();
    (0..n).map(|i| (0..n).map(|j| if i == j { d[i] } else { 0.0 }).collect()).collect()
}

fn mat_vec(a: &Mat, x: &[f64]) -> Vec<f64> {
    a.iter().map(|row| dot(row, x)).collect()
}

fn mat_mul(a: &Mat, b: &Mat) -> Mat {
    let n = a.len();
    (0..n).map(|i| (0..n).map(|j| (0..n).map(|k| a[i][k] * b[k][j]).sum()).collect()).collect()
}

/// Row-major copy of the trainer's P, scaled by `s`.
fn ekf_p(t: &EkfTrainer, s: f64) -> Vec<f64> {
    let p = t.covariance();
    let n = p.nrows();
    (0..n * n).map(|k| s * p[(k / n, k % n)]).collect()
}

fn flat(a: &Mat) -> Vec<f64> {
    a.iter().flatten().copied().collect()
}

/// Textbook RLS with forgetting factor lambda = 1:
///   k = P phi / (1 + phi^T P phi); w += k (y - phi^T w); P -= k phi^T P.
struct Rls {
    w: Vec<f64>,
    p: Mat,
}

impl Rls {
    fn step(&mut self, phi: &[f64], y: f64) {
        let n = phi.len();
        let p_phi = mat_vec(&self.p, phi);
        let denom = 1.0 + dot(phi, &p_phi);
        let k: Vec<f64> = p_phi.iter().map(|v| v / denom).collect();
        let err = y - dot(phi, &self.w);
        for i in 0..n {
            self.w[i] += k[i] * err;
        }
        // phi^T P = (P phi)^T for symmetric P.
        for i in 0..n {
            for j in 0..n {
                self.p[i][j] -= k[i] * p_phi[j];
            }
        }
    }
}

/// With Q = 0, eta = 1, P(0) = p0 I and R = r, the EKF is RLS with lambda = 1
/// and P_rls(0) = (p0 / r) I, with P_ekf = r P_rls at every step (the gains
/// are identical: P_ekf H / (r + H^T P_ekf H) = P_rls H / (1 + H^T P_rls H)).
#[test]
fn ekf_equals_rls_with_unit_forgetting() {
    let (n, p0, r) = (5, 100.0, 0.25);
    let mut rng = Rng::new(1);
    let w_true = rng.vec_range(n, -2.0, 2.0);
    let mut ekf = EkfTrainer::new(&vec![0.0; n], EkfConfig::uniform(n, p0, 0.0, r, 1.0)).unwrap();
    let mut rls = Rls { w: vec![0.0; n], p: diag(&vec![p0 / r; n]) };
    for _ in 0..500 {
        let z = rng.vec_range(n, -1.0, 1.0);
        let y = dot(&w_true, &z) + 0.05 * rng.gauss();
        let e = y - ekf.predict(&z);
        assert_eq!(ekf.update(&z, e), UpdateOutcome::Updated);
        rls.step(&z, y);
    }
    // Tolerance 1e-9 relative (weights: to max(1, max|w|); P: to max|P_ij|): the two recursions are
    // algebraically identical; they differ only by rounding (Joseph form and
    // operation order), which stays near 1e-14 here.
    let dw = rel_diff(ekf.weights(), &rls.w);
    assert!(dw < 1e-9, "EKF vs RLS weights: relative difference {dw:e}");
    let dp = rel_diff_to_max(&ekf_p(&ekf, 1.0 / r), &flat(&rls.p));
    assert!(dp < 1e-9, "EKF P / r vs RLS P: relative difference {dp:e}");
    // Both must also have learned (guards against two identical no-ops).
    assert!(rel_diff(&rls.w, &w_true) < 0.05, "RLS did not converge");
    assert_eq!(ekf.resets(), 0);
}

/// Textbook Kalman filter for x(k+1) = x(k) + process noise (covariance Q),
/// y(k) = h(k)^T x(k) + v (variance R), prior form:
///   S = h^T P- h + R; K = P- h / S; x+ = x- + K (y - h^T x-);
///   P+ = (I - K h^T) P-;  x-(k+1) = x+, P-(k+1) = P+ + Q.
/// The EKF's (w, P) after an update are the KF's prior (x-, P-) of the next step.
struct Kf {
    x: Vec<f64>,
    p: Mat,
    q: Vec<f64>,
    r: f64,
}

impl Kf {
    fn step(&mut self, h: &[f64], y: f64) {
        let n = h.len();
        let ph = mat_vec(&self.p, h);
        let s = dot(h, &ph) + self.r;
        let k: Vec<f64> = ph.iter().map(|v| v / s).collect();
        let innov = y - dot(h, &self.x);
        for i in 0..n {
            self.x[i] += k[i] * innov;
        }
        let a: Mat = (0..n).map(|i| (0..n).map(|j| f64::from(u8::from(i == j)) - k[i] * h[j]).collect()).collect();
        self.p = mat_mul(&a, &self.p);
        for i in 0..n {
            self.p[i][i] += self.q[i];
        }
    }
}

#[test]
fn ekf_equals_textbook_kalman_filter_random_walk() {
    let p0 = vec![1.0, 2.0, 0.5, 3.0];
    let q = vec![1e-3, 2e-3, 5e-4, 1e-3];
    let r = 0.01;
    let n = p0.len();
    let mut rng = Rng::new(2);
    let mut w_true = rng.vec_range(n, -1.0, 1.0);
    let w0 = vec![0.1, -0.2, 0.0, 0.3];
    let mut ekf = EkfTrainer::new(&w0, EkfConfig::new(p0.clone(), q.clone(), r, 1.0)).unwrap();
    let mut kf = Kf { x: w0.clone(), p: diag(&p0), q: q.clone(), r };
    let mut worst = (0.0_f64, 0.0_f64);
    for _ in 0..300 {
        for i in 0..n {
            w_true[i] += q[i].sqrt() * rng.gauss();
        }
        let z = rng.vec_range(n, -1.0, 1.0);
        let y = dot(&w_true, &z) + r.sqrt() * rng.gauss();
        let e = y - ekf.predict(&z);
        assert_eq!(ekf.update(&z, e), UpdateOutcome::Updated);
        kf.step(&z, y);
        worst.0 = worst.0.max(rel_diff(ekf.weights(), &kf.x));
        worst.1 = worst.1.max(rel_diff_to_max(&ekf_p(&ekf, 1.0), &flat(&kf.p)));
    }
    // Tolerance 1e-9 relative at every step (weights: to max(1, max|w|);
    // P: to max|P_ij|): same recursion, different
    // (Joseph vs. standard) covariance formula, so only rounding differs.
    assert!(worst.0 < 1e-9, "EKF vs KF weights: worst relative difference {:e}", worst.0);
    assert!(worst.1 < 1e-9, "EKF vs KF P: worst relative difference {:e}", worst.1);
    // The filter tracks the drifting weights (non-trivial comparison).
    assert!(rel_diff(&kf.x, &w_true) < 0.3, "KF lost track of the random walk");
}
