//! Energy behaviour of the 2-DOF arm under RK4 (PLANTS.md "How to check").

mod common;

use common::{arm, frictionless_arm};
use nm_dynamics::{Dynamics, Rk4};

#[test]
fn energy_conserved_without_friction_or_torque() {
    let arm = frictionless_arm();
    let (mut q, mut dq) = ([1.0, -0.5], [0.0, 0.0]);
    let q0 = q;
    let e0 = arm.energy(&q, &dq);
    let mut rk4 = Rk4::new(2);
    let (mut max_drift, mut max_move) = (0.0f64, 0.0f64);
    for _ in 0..10_000 {
        assert!(rk4.step(&arm, &mut q, &mut dq, &[0.0; 2], 1e-3), "RK4 step failed");
        max_drift = max_drift.max((arm.energy(&q, &dq) - e0).abs());
        max_move = max_move.max((q[0] - q0[0]).abs()).max((q[1] - q0[1]).abs());
    }
    assert!(e0 > 10.0, "start must hold real potential energy, E0 = {e0}");
    assert!(max_drift < 1e-6, "energy drift {max_drift:e} J over 10 s");
    assert!(max_move > 0.1, "the arm did not swing: max |q - q0| = {max_move}");
    assert!(q.iter().chain(&dq).all(|x| x.is_finite() && x.abs() < 50.0), "state blew up");
}

#[test]
fn friction_only_dissipates_energy() {
    let arm = arm();
    let (mut q, mut dq) = ([1.0, -0.5], [0.0, 0.0]);
    let e0 = arm.energy(&q, &dq);
    let mut rk4 = Rk4::new(2);
    let mut e_prev = e0;
    let mut max_rise = f64::NEG_INFINITY;
    for _ in 0..20_000 {
        assert!(rk4.step(&arm, &mut q, &mut dq, &[0.0; 2], 5e-4), "RK4 step failed");
        let e = arm.energy(&q, &dq);
        max_rise = max_rise.max(e - e_prev);
        e_prev = e;
    }
    assert!(max_rise <= 1e-9, "energy rose by {max_rise:e} J in one step");
    assert!(e_prev >= 0.0, "energy below the potential minimum: {e_prev}");
    assert!(e_prev < 0.5 * e0, "friction dissipated too little: {e0} -> {e_prev} J");
}

#[test]
fn gravity_torque_holds_the_arm_still() {
    let arm = arm();
    for q0 in [[1.0, -0.5], [0.5, 0.3], [-2.0, 1.2]] {
        let (mut q, mut dq) = (q0, [0.0, 0.0]);
        let mut tau = [0.0; 2];
        arm.gravity(&q0, &mut tau);
        assert!(tau[0].abs() > 1.0, "test needs a real gravity load at {q0:?}");
        let mut rk4 = Rk4::new(2);
        for _ in 0..800 {
            assert!(rk4.advance(&arm, &mut q, &mut dq, &tau, 2.5e-3, 5), "RK4 failed");
        }
        for i in 0..2 {
            assert!((q[i] - q0[i]).abs() < 1e-9, "q{i} drifted to {} from {}", q[i], q0[i]);
        }
    }
}

#[test]
fn zero_gravity_compensation_lets_the_arm_fall() {
    // Counterpart of the hold test: without tau = g(q0) the arm does move.
    let arm = arm();
    let (mut q, mut dq) = ([1.0, -0.5], [0.0, 0.0]);
    let mut rk4 = Rk4::new(2);
    assert!(rk4.advance(&arm, &mut q, &mut dq, &[0.0; 2], 0.2, 400));
    assert!(q[0] < 0.95, "arm did not fall: q1 = {}", q[0]);
}

#[test]
fn failed_step_leaves_state_untouched() {
    let arm = frictionless_arm();
    let (mut q, mut dq) = ([0.3, 0.2], [0.1, -0.1]);
    let mut rk4 = Rk4::new(2);
    assert!(!rk4.step(&arm, &mut q, &mut dq, &[f64::NAN, 0.0], 1e-3));
    assert!(!rk4.step(&arm, &mut q, &mut dq, &[0.0; 3], 1e-3));
    assert!(!rk4.step(&arm, &mut q, &mut dq, &[0.0; 2], -1e-3));
    assert!(!rk4.advance(&arm, &mut q, &mut dq, &[0.0; 2], 1e-3, 0));
    // Overflow after some sub-steps: advance restores the state on entry.
    assert!(!rk4.advance(&arm, &mut q, &mut dq, &[1e300, 0.0], 1.0, 10));
    assert_eq!((q, dq), ([0.3, 0.2], [0.1, -0.1]));
}
