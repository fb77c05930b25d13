//! `SerialChain` (RNEA, CRBA, gravity) against Pinocchio 4.1.0 and against
//! the PA10 reference values of PLANTS.md.
//!
//! The Pinocchio cases do NOT include armature: their `M_77 = 0.0004` is
//! link 7's `Izz` alone (with armature it would be 0.00615), and
//! `pinocchio_fixtures_exclude_armature` checks every diagonal entry of every
//! case both ways. So the comparisons use `without_armature_and_friction()`.

mod common;

use common::robots::{pa10, pa10_standard, two_dof_chain};
use common::{assert_close, load_cases, Case};
use nm_dynamics::{Dynamics, SerialChain, TwoDofParams};
use std::f64::consts::FRAC_PI_2;

/// `arm2dof_vertical` of `/work/shared/fixtures/pinocchio-4.1.0.json`.
const ARM2: &str = include_str!("data/pinocchio-4.1.0-arm2dof.json");
/// `pa10_humans` of the same file.
const PA10: &str = include_str!("data/pinocchio-4.1.0-pa10.json");

const TOL: f64 = 1e-9;

/// rnea = tau, crba = M, gravity = g, each to `TOL` relative.
fn check_against(chain: &SerialChain, cases: &[Case], label: &str) {
    let n = chain.dof();
    assert_eq!(cases.len(), 5, "{label}: expected the 5 Pinocchio cases");
    for (k, c) in cases.iter().enumerate() {
        let (mut tau, mut g, mut m) = (vec![0.0; n], vec![0.0; n], vec![0.0; n * n]);
        chain.rnea(&c.q, &c.dq, &c.ddq, &mut tau);
        chain.gravity(&c.q, &mut g);
        chain.crba(&c.q, &mut m);
        for i in 0..n {
            assert_close(tau[i], c.tau[i], TOL, &format!("{label} case {k} tau[{i}]"));
            assert_close(g[i], c.g[i], TOL, &format!("{label} case {k} g[{i}]"));
            for j in 0..n {
                let what = format!("{label} case {k} M[{i}][{j}]");
                assert_close(m[i * n + j], c.m[i * n + j], TOL, &what);
            }
        }
    }
}

#[test]
fn two_dof_chain_matches_pinocchio() {
    let chain = two_dof_chain(&TwoDofParams::dissertation()).without_armature_and_friction();
    check_against(&chain, &load_cases(ARM2, 2), "2-DOF");
}

#[test]
fn pa10_matches_pinocchio_without_armature() {
    check_against(&pa10().without_armature_and_friction(), &load_cases(PA10, 7), "PA10");
}

#[test]
fn pa10_in_standard_dh_matches_pinocchio() {
    let chain = pa10_standard().without_armature_and_friction();
    check_against(&chain, &load_cases(PA10, 7), "PA10 standard DH");
}

#[test]
fn pinocchio_fixtures_exclude_armature() {
    let (with, without) = (pa10(), pa10().without_armature_and_friction());
    let armature: Vec<f64> = with.links().iter().map(|l| l.armature).collect();
    assert!(armature.iter().all(|&a| a >= 0.005), "PA10 armature missing: {armature:?}");
    for (k, c) in load_cases(PA10, 7).iter().enumerate() {
        let (mut ma, mut m0) = ([0.0; 49], [0.0; 49]);
        with.crba(&c.q, &mut ma);
        without.crba(&c.q, &mut m0);
        for j in 0..7 {
            let (fix, jj) = (c.m[j * 8], j * 8);
            assert_close(m0[jj], fix, TOL, &format!("case {k}: M[{j}][{j}] without armature"));
            assert_close(ma[jj] - armature[j], fix, TOL, &format!("case {k}: M[{j}][{j}] - armature"));
            assert!((ma[jj] - fix).abs() > 1e3 * TOL, "case {k}: armature invisible at joint {j}");
        }
    }
}

/// `|a - b| <= tol` per entry.
fn assert_within(got: &[f64], want: &[f64], tol: f64, what: &str) {
    for (i, (a, b)) in got.iter().zip(want).enumerate() {
        assert!((a - b).abs() <= tol, "{what}[{i}]: got {a}, PLANTS.md {b} (tol {tol})");
    }
}

#[test]
fn pa10_matches_plants_md_reference_values() {
    // "no armature, no friction"; printed values, so half a unit of the last digit.
    let chain = pa10().without_armature_and_friction();
    let mut g = [0.0; 7];
    chain.gravity(&[0.0, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0], &mut g);
    assert_within(&g, &[0.0, -94.32, 0.0, -28.21, 0.0, -1.08, 0.0], 5e-3, "g(0, pi/2, 0..)");
    let q = [0.3, 0.7, -0.4, 1.2, 0.5, -0.8, 0.2];
    chain.gravity(&q, &mut g);
    let g_ref = [0.0, -67.531, -6.678, -26.060, -0.174, -0.917, 0.0];
    assert_within(&g, &g_ref, 5e-4, "g(q_ref)");
    let mut m = [0.0; 49];
    chain.crba(&q, &mut m);
    let diag: Vec<f64> = (0..7).map(|j| m[j * 8]).collect();
    assert_within(&diag[..4], &[3.8918, 4.8086, 1.0656, 1.2427], 5e-5, "diag M");
    assert_within(&diag[4..], &[0.00833, 0.00583, 0.0004], 5e-6, "diag M (wrist)");
}
