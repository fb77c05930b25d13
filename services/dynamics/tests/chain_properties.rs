//! Structural properties of `SerialChain` on the 2-DOF arm and the PA10
//! (PLANTS.md "How to check"): forward inverts inverse, M symmetric positive
//! definite and equal to the unit-acceleration RNEA columns, and
//! `dM/dt - 2C` skew-symmetric.

mod common;

use common::robots::test_arms;
use common::{assert_close, random_state, SplitMix64};
use nalgebra::DMatrix;
use nm_dynamics::{Dynamics, SerialChain};

const RANGE: [f64; 3] = [3.0, 2.0, 3.0];

/// `forward(q, dq, rnea(q, dq, ddq) + friction(dq)) = ddq` to 1e-9 relative
/// at 200 random states (friction is zero on a frictionless chain).
fn check_round_trip(label: &str, chain: &SerialChain, seed: u64) {
    let n = chain.dof();
    let mut rng = SplitMix64(seed);
    for k in 0..200 {
        let (q, dq, ddq) = random_state(&mut rng, n, RANGE);
        let (mut tau, mut fr, mut back) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        chain.rnea(&q, &dq, &ddq, &mut tau);
        chain.friction(&dq, &mut fr);
        for i in 0..n {
            tau[i] += fr[i];
        }
        assert!(chain.forward(&q, &dq, &tau, &mut back), "{label}: forward failed at case {k}");
        for i in 0..n {
            assert_close(back[i], ddq[i], 1e-9, &format!("{label} case {k} ddq[{i}]"));
        }
    }
}

#[test]
fn forward_inverts_rnea_with_armature_with_and_without_friction() {
    for arm in test_arms() {
        let chain = arm.build();
        let n = chain.dof();
        let mut fr = vec![0.0; n];
        chain.friction(&vec![1.0; n], &mut fr);
        assert!(fr.iter().all(|&f| f > 0.1), "{}: friction must be active: {fr:?}", arm.label);
        let armature: f64 = chain.links().iter().map(|l| l.armature).sum();
        check_round_trip(arm.label, &chain, 0xc4a1_0001);
        let frictionless = arm.build_with(|l| (l.viscous, l.coulomb) = (0.0, 0.0));
        assert_eq!(frictionless.links().iter().map(|l| l.armature).sum::<f64>(), armature);
        check_round_trip(&format!("{} frictionless", arm.label), &frictionless, 0xc4a1_0002);
        let bare = chain.without_armature_and_friction();
        check_round_trip(&format!("{} without armature/friction", arm.label), &bare, 0xc4a1_0003);
    }
}

#[test]
fn mass_matrix_spd_and_equal_to_unit_acceleration_columns() {
    for arm in test_arms() {
        let (label, chain) = (arm.label, arm.build());
        let n = chain.dof();
        let mut rng = SplitMix64(0xc4a1_0010);
        let zero = vec![0.0; n];
        for k in 0..100 {
            let (q, _, _) = random_state(&mut rng, n, [10.0, 0.0, 0.0]);
            let (mut m, mut g, mut tau) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; n]);
            chain.crba(&q, &mut m);
            chain.rnea(&q, &zero, &zero, &mut g);
            let mm = DMatrix::from_row_slice(n, n, &m);
            assert!((&mm - mm.transpose()).amax() == 0.0, "{label} case {k}: M not symmetric");
            let ev = mm.clone().symmetric_eigenvalues();
            // Bounded on both sides: at least the smallest armature/inertia,
            // at most the arm's whole inertia about its base.
            assert!(ev.min() > 1e-4 && ev.max() < 20.0, "{label} case {k}: eigenvalues {ev}");
            assert!(mm.cholesky().is_some(), "{label} case {k}: Cholesky failed");
            for j in 0..n {
                let mut e = vec![0.0; n];
                e[j] = 1.0;
                chain.rnea(&q, &zero, &e, &mut tau);
                for i in 0..n {
                    let what = format!("{label} case {k} (M e_{j})[{i}]");
                    assert_close(tau[i] - g[i], m[i * n + j], 1e-12, &what);
                }
            }
        }
    }
}

/// `dM/dq_k` by central differences (step 1e-6), row-major n*n per k.
fn mass_matrix_gradient(chain: &SerialChain, q: &[f64]) -> Vec<Vec<f64>> {
    let (n, h) = (chain.dof(), 1e-6);
    (0..n)
        .map(|k| {
            let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
            qp[k] += h;
            qm[k] -= h;
            let (mut mp, mut mm) = (vec![0.0; n * n], vec![0.0; n * n]);
            chain.crba(&qp, &mut mp);
            chain.crba(&qm, &mut mm);
            mp.iter().zip(&mm).map(|(a, b)| (a - b) / (2.0 * h)).collect()
        })
        .collect()
}

/// `C` from RNEA alone: `h(dq) = rnea(q, dq, 0) - g(q) = C(q, dq) dq` is
/// quadratic in `dq`, and with the Christoffel `C`, `dh/ddq = 2 C`; a central
/// difference of a quadratic is exact up to rounding.
fn coriolis_from_rnea(chain: &SerialChain, q: &[f64], dq: &[f64]) -> Vec<f64> {
    let (n, d) = (chain.dof(), 1e-3);
    let zero = vec![0.0; n];
    let mut c = vec![0.0; n * n];
    for j in 0..n {
        let (mut vp, mut vm) = (dq.to_vec(), dq.to_vec());
        vp[j] += d;
        vm[j] -= d;
        let (mut hp, mut hm) = (vec![0.0; n], vec![0.0; n]);
        chain.rnea(q, &vp, &zero, &mut hp);
        chain.rnea(q, &vm, &zero, &mut hm);
        for i in 0..n {
            c[i * n + j] = 0.5 * (hp[i] - hm[i]) / (2.0 * d);
        }
    }
    c
}

/// Checks, at random states, with `N = dM/dt - 2 C_rnea`:
/// (a) `N + N^T = 0` (skew-symmetry; `dM/dt = sum_k dM/dq_k dq_k` by finite
///     differences of CRBA, `C_rnea` from RNEA alone, so this ties the two);
/// (b) `C_rnea` equals the Christoffel-symbol `C` of the finite-difference
///     `dM/dq`, `C_ij = 1/2 sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k`;
/// (c) the power balance `dq^T dM/dt dq = 2 dq^T (rnea(q,dq,0) - g(q))`,
///     i.e. `dT/dt = dq^T (tau - g)` along any trajectory.
#[test]
fn mdot_minus_two_c_is_skew_symmetric() {
    for arm in test_arms() {
        let (label, chain) = (arm.label, arm.build());
        let n = chain.dof();
        let mut rng = SplitMix64(0xc4a1_0020);
        for k in 0..30 {
            let (q, dq, _) = random_state(&mut rng, n, RANGE);
            let dm = mass_matrix_gradient(&chain, &q);
            let mdot: Vec<f64> = (0..n * n).map(|e| (0..n).map(|k| dm[k][e] * dq[k]).sum()).collect();
            let c = coriolis_from_rnea(&chain, &q, &dq);
            let scale = mdot.iter().chain(&c).fold(1.0f64, |s, x| s.max(x.abs()));
            let tol = 1e-7 * scale;
            let mut power = 0.0;
            for i in 0..n {
                for j in 0..n {
                    let nij = mdot[i * n + j] - 2.0 * c[i * n + j];
                    let nji = mdot[j * n + i] - 2.0 * c[j * n + i];
                    assert!((nij + nji).abs() <= tol, "{label} case {k}: N[{i}][{j}] + N[{j}][{i}] = {}", nij + nji);
                    let chr: f64 =
                        (0..n).map(|l| 0.5 * (dm[l][i * n + j] + dm[j][i * n + l] - dm[i][j * n + l]) * dq[l]).sum();
                    assert!(
                        (chr - c[i * n + j]).abs() <= tol,
                        "{label} case {k}: C[{i}][{j}] {chr} vs {}",
                        c[i * n + j]
                    );
                    power += dq[i] * nij * dq[j];
                }
            }
            assert!(power.abs() <= tol * 10.0, "{label} case {k}: dq^T (dM/dt - 2C) dq = {power}");
            assert!(scale > 0.05, "{label} case {k}: velocity terms too small to test ({scale})");
        }
    }
}

#[test]
fn the_inverse_mass_diagonal_solves_m_x_for_a_unit_vector() {
    let chain = common::robots::pa10();
    let q = [0.3, -0.7, 0.2, 1.1, -0.4, 0.9, 0.1];
    let n = chain.dof();
    let mut m = vec![0.0; n * n];
    chain.mass_matrix(&q, &mut m);
    for j in 0..n {
        let inv = chain.inverse_mass_diagonal(&q, j);
        // (M^-1)_jj lies in (0, 1/M_jj]: the joint is lightest with the rest free.
        assert!(inv > 0.0 && inv >= 1.0 / m[j * n + j] * (1.0 - 1e-12), "joint {}: {inv}", j + 1);
    }
    // Against the dense inverse's diagonal.
    let mut a = DMatrix::from_row_slice(n, n, &m);
    assert!(a.try_inverse_mut());
    for j in 0..n {
        assert!((a[(j, j)] - chain.inverse_mass_diagonal(&q, j)).abs() < 1e-9 * a[(j, j)].abs(), "joint {}", j + 1);
    }
}
