//! Structural properties of the 2-DOF model (PLANTS.md "How to check").

mod common;

use common::{assert_close, frictionless_arm, SplitMix64};
use nm_dynamics::{Dynamics, TwoDofArm};

fn random_state(rng: &mut SplitMix64) -> ([f64; 2], [f64; 2], [f64; 2]) {
    let mut r = || rng.uniform(-3.0, 3.0);
    ([r(), r()], [r(), r()], [r(), r()])
}

#[test]
fn forward_inverts_inverse_at_random_states() {
    let arm = frictionless_arm();
    let mut rng = SplitMix64(0x5eed_0001);
    for k in 0..200 {
        let (q, dq, ddq) = random_state(&mut rng);
        let mut tau = [0.0; 2];
        arm.inverse(&q, &dq, &ddq, &mut tau);
        let mut back = [0.0; 2];
        assert!(arm.forward(&q, &dq, &tau, &mut back), "forward failed at case {k}");
        for i in 0..2 {
            assert_close(back[i], ddq[i], 1e-9, &format!("case {k} ddq[{i}]"));
        }
    }
}

#[test]
fn mass_matrix_symmetric_positive_definite_at_random_q() {
    let arm = frictionless_arm();
    let mut rng = SplitMix64(0x5eed_0002);
    for k in 0..200 {
        let q = [rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0)];
        let mut m = [0.0; 4];
        arm.mass_matrix(&q, &mut m);
        assert_eq!(m[1], m[2], "case {k}: M not symmetric");
        let det = m[0] * m[3] - m[1] * m[2];
        // Bounded both sides: the 2x2 leading minors are positive, and the
        // entries stay in the range the closed form allows.
        assert!(m[0] > 0.0 && det > 0.0, "case {k}: M not positive definite: {m:?}");
        assert!(m[0] < 3.0 && m[3] < 0.2, "case {k}: implausible M {m:?}");
    }
}

#[test]
fn inverse_at_rest_is_gravity_and_columns_are_mass_matrix() {
    let arm = frictionless_arm();
    let mut rng = SplitMix64(0x5eed_0003);
    for k in 0..50 {
        let (q, _, _) = random_state(&mut rng);
        let (mut g, mut tau, mut m) = ([0.0; 2], [0.0; 2], [0.0; 4]);
        arm.gravity(&q, &mut g);
        arm.mass_matrix(&q, &mut m);
        arm.inverse(&q, &[0.0; 2], &[0.0; 2], &mut tau);
        assert_eq!(tau, g, "case {k}: RNEA(q,0,0) != g(q)");
        for j in 0..2 {
            let mut e = [0.0; 2];
            e[j] = 1.0;
            arm.inverse(&q, &[0.0; 2], &e, &mut tau);
            for i in 0..2 {
                assert_close(tau[i] - g[i], m[2 * i + j], 1e-12, &format!("case {k} M e_{j}"));
            }
        }
    }
}

/// dM/dt along dq by central differences: (M(q + d dq) - M(q - d dq)) / 2d.
fn mass_matrix_rate(arm: &TwoDofArm, q: &[f64; 2], dq: &[f64; 2]) -> [f64; 4] {
    let d = 1e-6;
    let (mut mp, mut mm) = ([0.0; 4], [0.0; 4]);
    arm.mass_matrix(&[q[0] + d * dq[0], q[1] + d * dq[1]], &mut mp);
    arm.mass_matrix(&[q[0] - d * dq[0], q[1] - d * dq[1]], &mut mm);
    std::array::from_fn(|i| (mp[i] - mm[i]) / (2.0 * d))
}

#[test]
fn mdot_minus_two_c_is_skew_symmetric() {
    let arm = frictionless_arm();
    let mut rng = SplitMix64(0x5eed_0004);
    for k in 0..20 {
        let (q, dq, _) = random_state(&mut rng);
        let mdot = mass_matrix_rate(&arm, &q, &dq);
        let mut c = [0.0; 4];
        arm.coriolis(&q, &dq, &mut c);
        let n: [f64; 4] = std::array::from_fn(|i| mdot[i] - 2.0 * c[i]);
        for i in 0..2 {
            for j in 0..2 {
                let s = n[2 * i + j] + n[2 * j + i];
                assert!(s.abs() < 1e-6, "case {k}: N + N^T [{i}][{j}] = {s:e}");
            }
        }
        // Non-trivial check: dM/dt itself is not ~0 unless sin q2 dq2 ~ 0.
        let h = 3.880 * 0.45 * 0.048 * q[1].sin();
        assert_close(mdot[0], -2.0 * h * dq[1], 1e-6, &format!("case {k} dM11/dt"));
    }
}

#[test]
fn coriolis_matrix_times_dq_matches_inverse_dynamics() {
    let arm = frictionless_arm();
    let mut rng = SplitMix64(0x5eed_0005);
    for k in 0..50 {
        let (q, dq, _) = random_state(&mut rng);
        let (mut c, mut g, mut tau) = ([0.0; 4], [0.0; 2], [0.0; 2]);
        arm.coriolis(&q, &dq, &mut c);
        arm.gravity(&q, &mut g);
        arm.inverse(&q, &dq, &[0.0; 2], &mut tau);
        for i in 0..2 {
            let cdq = c[2 * i] * dq[0] + c[2 * i + 1] * dq[1];
            assert_close(tau[i] - g[i], cdq, 1e-12, &format!("case {k} (C dq)[{i}]"));
        }
    }
}

#[test]
fn forward_rejects_non_positive_definite_mass() {
    let mut arm = frictionless_arm();
    arm.params.i1 = -10.0;
    let mut ddq = [0.0; 2];
    assert!(!arm.forward(&[0.0; 2], &[0.0; 2], &[0.0; 2], &mut ddq));
}
