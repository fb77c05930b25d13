//! The general algorithm equals the closed-form 2-DOF arm (`TwoDofArm`) on
//! the same arm, built in both DH conventions, friction included.

mod common;

use common::robots::{two_dof_chain, two_dof_chain_standard};
use common::{arm, assert_close, random_state, SplitMix64};
use nm_dynamics::{Dynamics, SerialChain, TwoDofParams};

fn chains() -> [(&'static str, SerialChain); 2] {
    let p = TwoDofParams::dissertation();
    [("modified DH", two_dof_chain(&p)), ("standard DH", two_dof_chain_standard(&p))]
}

/// `V_closed - V_chain`: the closed form puts `V = 0` hanging down, the
/// chain at the world origin, so they differ by `g (m1 lc1 + m2 l1 + m2 lc2)`.
fn potential_offset(p: &TwoDofParams) -> f64 {
    p.g * (p.m1 * p.lc1 + p.m2 * p.l1 + p.m2 * p.lc2)
}

#[test]
fn chain_equals_closed_form_at_random_states() {
    let closed = arm();
    let offset = potential_offset(&closed.params);
    for (label, chain) in chains() {
        let mut rng = SplitMix64(0x2d0f_0001);
        for k in 0..300 {
            let (q, dq, ddq) = random_state(&mut rng, 2, [4.0, 3.0, 5.0]);
            let what = |s: &str| format!("{label} case {k} {s}");
            let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
            chain.mass_matrix(&q, &mut a);
            closed.mass_matrix(&q, &mut b);
            (0..4).for_each(|i| assert_close(a[i], b[i], 1e-12, &what(&format!("M[{i}]"))));
            let (mut x, mut y) = ([[0.0; 2]; 3], [[0.0; 2]; 3]);
            for (m, out) in [(&chain as &dyn Dynamics, &mut x), (&closed, &mut y)] {
                m.gravity(&q, &mut out[0]);
                m.inverse(&q, &dq, &ddq, &mut out[1]);
                m.friction(&dq, &mut out[2]);
            }
            for (r, name) in ["g", "inverse", "friction"].iter().enumerate() {
                (0..2).for_each(|i| assert_close(x[r][i], y[r][i], 1e-12, &what(&format!("{name}[{i}]"))));
            }
            let tau = [rng.uniform(-100.0, 100.0), rng.uniform(-10.0, 10.0)];
            let (mut x, mut y) = ([0.0; 2], [0.0; 2]);
            assert!(chain.forward(&q, &dq, &tau, &mut x) && closed.forward(&q, &dq, &tau, &mut y));
            (0..2).for_each(|i| assert_close(x[i], y[i], 1e-10, &what(&format!("forward[{i}]"))));
            let (ec, ek) = (chain.energy(&q, &dq) + offset, closed.energy(&q, &dq));
            assert_close(ec, ek, 1e-12, &what("energy"));
        }
    }
}

#[test]
fn chain_matches_plants_md_two_dof_reference_values() {
    for (label, chain) in chains() {
        let chain = chain.without_armature_and_friction();
        let mut m = [0.0; 4];
        chain.crba(&[0.3, 0.0], &mut m);
        let m_ref = [2.519188, 0.185748, 0.185748, 0.101940];
        (0..4).for_each(|i| assert!((m[i] - m_ref[i]).abs() <= 5e-7, "{label}: M[{i}] = {}", m[i]));
        let q = [std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_4];
        let mut g = [0.0; 2];
        chain.gravity(&q, &mut g);
        assert!((g[0] - 39.7577).abs() <= 5e-5 && (g[1] - 1.2919).abs() <= 5e-5, "{label}: g = {g:?}");
        let mut tau = [0.0; 2];
        chain.rnea(&[0.5, -0.3], &[1.0, -2.0], &[0.3, 0.7], &mut tau);
        assert!((tau[0] - 19.685379).abs() <= 5e-7, "{label}: tau1 = {}", tau[0]);
        assert!((tau[1] - 0.464164).abs() <= 5e-7, "{label}: tau2 = {}", tau[1]);
    }
}

#[test]
fn frame_origins_follow_the_links() {
    let p = TwoDofParams::dissertation();
    let q = [0.7f64, -1.1];
    let (c1, s1, c12, s12) = (q[0].cos(), q[0].sin(), (q[0] + q[1]).cos(), (q[0] + q[1]).sin());
    let elbow = [p.l1 * c1, p.l1 * s1, 0.0];
    let tip = [elbow[0] + p.l2 * c12, elbow[1] + p.l2 * s12, 0.0];
    let mut out = [[f64::NAN; 3]; 2];
    // Modified DH: frame j sits at joint j.
    two_dof_chain(&p).frame_origins(&q, &mut out);
    assert_eq!(out[0], [0.0; 3]);
    (0..3).for_each(|i| assert!((out[1][i] - elbow[i]).abs() < 1e-15, "modified: {out:?}"));
    // Standard DH: frame j sits at the far end of link j.
    two_dof_chain_standard(&p).frame_origins(&q, &mut out);
    (0..3).for_each(|i| assert!((out[0][i] - elbow[i]).abs() < 1e-15, "standard: {out:?}"));
    (0..3).for_each(|i| assert!((out[1][i] - tip[i]).abs() < 1e-15, "standard: {out:?}"));
}
