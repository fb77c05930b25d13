//! Energy behaviour of `SerialChain` under the existing RK4 (PLANTS.md "How
//! to check"): conserved without friction or torque, never rising with
//! friction, work of a constant torque, and `tau = g(q)` holding the arm.

mod common;

use common::robots::{pa10, pa10_links};
use nm_dynamics::{DhConvention, Dynamics, Rk4, SerialChain};

const Q0: [f64; 7] = [0.3, 0.7, -0.4, 1.2, 0.5, -0.8, 0.2];
const DQ0: [f64; 7] = [0.5, -0.3, 0.8, 0.4, -1.0, 1.5, 2.0];

/// The PA10 with armature, without friction.
fn frictionless_pa10() -> SerialChain {
    let links = pa10_links()
        .into_iter()
        .map(|mut l| {
            (l.viscous, l.coulomb) = (0.0, 0.0);
            l
        })
        .collect();
    SerialChain::new(links, DhConvention::Modified, [0.0, 0.0, -9.81]).expect("valid")
}

/// Runs `steps` RK4 steps of `h` from `(Q0, dq0)` with constant `tau`,
/// calling `visit(q, dq)` after each.
fn run(
    chain: &SerialChain,
    dq0: [f64; 7],
    tau: &[f64; 7],
    h: f64,
    steps: usize,
    mut visit: impl FnMut(&[f64; 7], &[f64; 7]),
) {
    let (mut q, mut dq) = (Q0, dq0);
    let mut rk4 = Rk4::new(7);
    for k in 0..steps {
        assert!(rk4.step(chain, &mut q, &mut dq, tau, h), "RK4 step {k} failed");
        visit(&q, &dq);
    }
}

/// |E - E0| over 5 s at 1 ms, relative to the energy scale: the largest
/// kinetic energy reached (all of it came from the potential, so it is the
/// energy exchanged). Tolerance 1e-7 of that scale (tighter than the 1e-6
/// asked for; observed ~2e-8, about 3e-6 J on ~140 J).
#[test]
fn pa10_energy_conserved_without_friction_or_torque() {
    let chain = frictionless_pa10();
    let e0 = chain.energy(&Q0, &DQ0);
    let (mut drift, mut moved, mut t_max) = (0.0f64, 0.0f64, 0.0f64);
    run(&chain, DQ0, &[0.0; 7], 1e-3, 5000, |q, dq| {
        let e = chain.energy(q, dq);
        drift = drift.max((e - e0).abs());
        t_max = t_max.max(e - chain.energy(q, &[0.0; 7]));
        moved = moved.max(q.iter().zip(&Q0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
    });
    assert!(t_max > 10.0, "the arm must exchange real energy: max kinetic {t_max} J");
    assert!(drift <= 1e-7 * t_max, "energy drift {drift:e} J vs scale {t_max} J over 5 s");
    assert!(moved > 0.5, "the arm did not move: max |q - q0| = {moved} rad");
    eprintln!("PA10 energy drift over 5 s at 1 ms: {drift:e} J (scale {t_max:.3} J)");
}

#[test]
fn pa10_friction_never_adds_energy() {
    let chain = pa10();
    let e0 = chain.energy(&Q0, &DQ0);
    let (mut e_prev, mut max_rise) = (e0, f64::NEG_INFINITY);
    run(&chain, DQ0, &[0.0; 7], 1e-3, 5000, |q, dq| {
        let e = chain.energy(q, dq);
        max_rise = max_rise.max(e - e_prev);
        e_prev = e;
    });
    assert!(max_rise <= 1e-9, "energy rose by {max_rise:e} J in one step");
    assert!(e0 - e_prev > 10.0, "friction dissipated too little: {e0} -> {e_prev} J");
}

/// Without friction and with a constant torque, `E(t) - E(0) = tau^T (q(t) - q(0))`
/// (the work of the torque), to 1e-6 of the work done.
#[test]
fn pa10_constant_torque_work_balance() {
    let chain = frictionless_pa10();
    let tau = [5.0, -8.0, 3.0, 2.0, -0.5, 0.3, 0.1];
    let e0 = chain.energy(&Q0, &[0.0; 7]);
    let (mut worst, mut max_work) = (0.0f64, 0.0f64);
    run(&chain, [0.0; 7], &tau, 1e-3, 2000, |q, dq| {
        let work: f64 = tau.iter().zip(q.iter().zip(&Q0)).map(|(t, (a, b))| t * (a - b)).sum();
        worst = worst.max((chain.energy(q, dq) - e0 - work).abs());
        max_work = max_work.max(work.abs());
    });
    assert!(max_work > 1.0, "torque did too little work: {max_work} J");
    assert!(worst <= 1e-6 * max_work, "energy balance off by {worst:e} J (work {max_work} J)");
}

#[test]
fn gravity_torque_holds_the_pa10_still() {
    let chain = pa10();
    let mut tau = [0.0; 7];
    chain.gravity(&Q0, &mut tau);
    assert!(tau[1].abs() > 10.0, "test needs a real gravity load: {tau:?}");
    let mut last = (Q0, [0.0; 7]);
    run(&chain, [0.0; 7], &tau, 1e-3, 1000, |q, dq| last = (*q, *dq));
    for j in 0..7 {
        assert!((last.0[j] - Q0[j]).abs() < 1e-9, "q{j} drifted: {} vs {}", last.0[j], Q0[j]);
        assert!(last.1[j].abs() < 1e-9, "dq{j} = {}", last.1[j]);
    }
    // Counterpart: without compensation the arm falls.
    let mut fell = 0.0f64;
    run(&chain, [0.0; 7], &[0.0; 7], 1e-3, 200, |q, _| fell = fell.max((q[1] - Q0[1]).abs()));
    assert!(fell > 0.01, "the uncompensated arm did not move: {fell}");
}
