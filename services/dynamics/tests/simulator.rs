//! ArmSimulator on the 2-DOF arm: gravity hold, free swing, measurements.

mod common;

use common::arm;
use nm_dynamics::{ArmSimulator, Dynamics, TWO_DOF_ENCODERS};

const T: f64 = 2.5e-3;

#[test]
fn gravity_torque_holds_the_simulated_arm() {
    let q0 = [0.5, 0.3];
    let mut sim = ArmSimulator::new(arm(), &q0, &[0.0; 2], &TWO_DOF_ENCODERS, 5);
    let mut tau = [0.0; 2];
    sim.model.gravity(&q0, &mut tau);
    let (mut qm, mut vm) = ([0.0; 2], [0.0; 2]);
    for _ in 0..800 {
        sim.measure(T, &mut qm, &mut vm);
        assert_eq!(vm, [0.0; 2], "a still arm measures zero velocity");
        assert!(sim.step(&tau, T), "integration failed");
    }
    for (i, q0i) in q0.iter().enumerate() {
        assert!((sim.q()[i] - q0i).abs() < 1e-9, "q{i} = {}", sim.q()[i]);
        assert!(sim.dq()[i].abs() < 1e-9, "dq{i} = {}", sim.dq()[i]);
    }
}

#[test]
fn zero_torque_swings_and_stays_bounded() {
    let mut sim = ArmSimulator::new(arm(), &[0.5, 0.0], &[0.0; 2], &TWO_DOF_ENCODERS, 5);
    let e0 = sim.model.energy(sim.q(), sim.dq());
    let (mut qm, mut vm) = ([0.0; 2], [0.0; 2]);
    let (mut q1_min, mut q1_max, mut v_max) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for _ in 0..2000 {
        sim.measure(T, &mut qm, &mut vm);
        for i in 0..2 {
            let r = TWO_DOF_ENCODERS[i].resolution();
            assert!(qm[i] <= sim.q()[i] && sim.q()[i] - qm[i] < r, "measurement off by > 1 count");
        }
        v_max = v_max.max(vm[0].abs());
        assert!(sim.step(&[0.0; 2], T), "integration failed");
        q1_min = q1_min.min(sim.q()[0]);
        q1_max = q1_max.max(sim.q()[0]);
        assert!(sim.model.energy(sim.q(), sim.dq()) <= e0 + 1e-9, "energy rose");
    }
    // Swings through the bottom, and friction keeps it inside the start angle
    // (V(q) <= E0 bounds |q1| <= ~0.512 rad).
    assert!(q1_min < 0.0, "the arm never swung past the bottom: min q1 = {q1_min}");
    assert!(q1_max <= 0.5 + 1e-12 && q1_min > -0.52, "q1 left [{q1_min}, {q1_max}]");
    assert!(v_max > 0.5 && v_max < 5.0, "implausible peak measured speed {v_max}");
}

#[test]
fn step_rejects_bad_input_and_keeps_state() {
    let mut sim = ArmSimulator::new(arm(), &[0.5, 0.0], &[0.0; 2], &TWO_DOF_ENCODERS, 5);
    assert!(!sim.step(&[0.0; 3], T));
    assert!(!sim.step(&[f64::INFINITY, 0.0], T));
    assert!(!sim.step(&[0.0; 2], 0.0));
    assert_eq!(sim.q(), &[0.5, 0.0]);
    assert_eq!(sim.dq(), &[0.0, 0.0]);
}

#[test]
#[should_panic(expected = "q0 length")]
fn new_panics_on_wrong_length() {
    let _ = ArmSimulator::new(arm(), &[0.5], &[0.0; 2], &TWO_DOF_ENCODERS, 5);
}
