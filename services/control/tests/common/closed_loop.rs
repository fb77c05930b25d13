//! The 2-DOF arm under two joint controllers in one process and one thread,
//! no IPC: plant, encoders and controllers exactly as in the mesh.

#![allow(dead_code)]

use nm_control::dnbc::EkfSettings;
use nm_control::metrics::{Figures, JointMetrics};
use nm_control::{Dnbc, DnbcConfig, Dnbs, DnbsConfig, JointController, Measurement, Pid, PidConfig, Reference};
use nm_dynamics::{ArmSimulator, TwoDofArm, TwoDofParams, TWO_DOF_ENCODERS};
use nm_trajectory::Trajectory;

pub const PERIOD: f64 = 0.0025;
pub const LIMITS: [f64; 2] = [150.0, 15.0];
/// Rough inertias of the 2-DOF joints (kg m²).
pub const INERTIA: [f64; 2] = [2.5, 0.1];

/// The DNBC gains of launch/two_dof.toml (keep the two in step).
pub fn dnbc_config(joint: usize) -> DnbcConfig {
    DnbcConfig { k1: 0.95, k2: 0.5, law: nm_control::Law::Identifier, ..dnbc_measured_config(joint) }
}

/// The measured-state law's gains on the 2-DOF arm (docs/dnbc.md "Untold":
/// law = "measured", k1 = 0.9, k2 = 0.8), not shipped in two_dof.toml yet.
pub fn dnbc_measured_config(joint: usize) -> DnbcConfig {
    DnbcConfig {
        k1: 0.9,
        k2: 0.8,
        u0: LIMITS[joint],
        inertia: INERTIA[joint],
        beta_q: 1.0,
        beta_dq: 5.0,
        ekf1: EkfSettings::new(1e-4, 1e-10, 1e-6, 1.0),
        ekf2: EkfSettings::new(1e-2, 1e-6, 1e-2, 1.0),
        max_abs_q: 10.0,
        max_abs_dq: 50.0,
        chi1_0: 0.0,
        gain: Some(Default::default()),
        delay_ticks: 0,
        law: nm_control::Law::Measured,
    }
}

/// The DNBS gains of launch/two_dof_dnbs.toml (keep the two in step).
pub fn dnbs_config(joint: usize) -> DnbsConfig {
    DnbsConfig {
        k1: 0.9,
        k2: 0.5,
        u0: LIMITS[joint],
        inertia: INERTIA[joint],
        c1: 0.5,
        c2: 2.0,
        beta_dq: 5.0,
        ekf1: EkfSettings::new(0.1, 1e-6, 100.0, 1.0),
        ekf2: EkfSettings::new(1.0, 1e-3, 100.0, 1.0),
        max_abs_q: 10.0,
        max_abs_dq: 50.0,
        gain: Some(Default::default()),
        delay_ticks: 0,
    }
}

/// The PID gains of launch/two_dof_pid.toml (wn = 200 rad/s, damping 1; keep the two in step).
pub fn pid_config(joint: usize) -> PidConfig {
    let (kp, ki, kd) = PidConfig::gains_from_bandwidth(INERTIA[joint], 200.0, 1.0);
    PidConfig {
        kp,
        ki,
        kd,
        u0: LIMITS[joint],
        inertia: INERTIA[joint],
        feedforward: false,
        max_abs_q: 10.0,
        max_abs_dq: 50.0,
    }
}

pub fn pid_pair() -> Vec<Box<dyn JointController>> {
    (0..2).map(|j| Box::new(Pid::new(pid_config(j)).unwrap()) as Box<dyn JointController>).collect()
}

pub fn dnbc_pair() -> Vec<Box<dyn JointController>> {
    (0..2).map(|j| Box::new(Dnbc::new(dnbc_config(j)).unwrap()) as Box<dyn JointController>).collect()
}

pub fn dnbc_measured_pair() -> Vec<Box<dyn JointController>> {
    (0..2).map(|j| Box::new(Dnbc::new(dnbc_measured_config(j)).unwrap()) as Box<dyn JointController>).collect()
}

pub fn dnbs_pair() -> Vec<Box<dyn JointController>> {
    (0..2).map(|j| Box::new(Dnbs::new(dnbs_config(j)).unwrap()) as Box<dyn JointController>).collect()
}

/// Run `duration` seconds of the 2-DOF arm from rest at q = 0 with one
/// controller per joint; the SPEC §8 figures per joint.
pub fn run(mut ctl: Vec<Box<dyn JointController>>, duration: f64) -> Vec<Figures> {
    run_on(&mut new_plant(), &mut ctl, 0.0, duration)
}

/// The simulated 2-DOF arm at rest at q = 0, encoders included.
pub fn new_plant() -> ArmSimulator<TwoDofArm> {
    ArmSimulator::new(TwoDofArm::new(TwoDofParams::dissertation()), &[0.0; 2], &[0.0; 2], &TWO_DOF_ENCODERS, 10)
}

/// Run `plant` from time `start` (s) for `duration` s under `ctl`; the
/// figures (effort figures from `start` + 1 s). The plant keeps its state, so
/// a run can be continued, or cloned and continued twice.
pub fn run_on(
    sim: &mut ArmSimulator<TwoDofArm>,
    ctl: &mut [Box<dyn JointController>],
    start: f64,
    duration: f64,
) -> Vec<Figures> {
    run_delayed_on(sim, ctl, start, duration, false)
}

/// [`run`] on a plant whose drives apply each command one period late.
pub fn run_delayed(mut ctl: Vec<Box<dyn JointController>>, duration: f64) -> Vec<Figures> {
    run_delayed_on(&mut new_plant(), &mut ctl, 0.0, duration, true)
}

/// [`run_on`], the commands applied one period late if `delayed`.
pub fn run_delayed_on(
    sim: &mut ArmSimulator<TwoDofArm>,
    ctl: &mut [Box<dyn JointController>],
    start: f64,
    duration: f64,
    delayed: bool,
) -> Vec<Figures> {
    let mut in_flight = [0.0; 2];
    let tr = Trajectory::two_dof();
    let mut met: Vec<_> = (0..2).map(|j| JointMetrics::new(LIMITS[j], start + 1.0)).collect();
    let first = (start / PERIOD).round() as u64;
    let ticks = first + (duration / PERIOD).round() as u64;
    let (mut qm, mut dqm) = ([0.0; 2], [0.0; 2]);
    for k in first..ticks {
        let t = k as f64 * PERIOD;
        sim.measure(PERIOD, &mut qm, &mut dqm);
        let mut u = [0.0; 2];
        for j in 0..2 {
            let r = Reference(tr.window(j, k, PERIOD).unwrap());
            u[j] = ctl[j].step(Measurement::new(qm[j], dqm[j]), r, PERIOD).u;
            met[j].add(t, sim.q()[j] - r.0[0], u[j]);
        }
        let acting = if delayed { std::mem::replace(&mut in_flight, u) } else { u };
        if !sim.step(&acting, PERIOD) {
            // The arm left any sane state (a diverging controller): report infinite error.
            return met.iter().map(|m| Figures { mse: f64::INFINITY, ..m.figures() }).collect();
        }
    }
    met.iter().map(JointMetrics::figures).collect()
}

/// What a real arm adds to the plant (docs/plant-realism.md), in-process:
/// the controllers are told nothing of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conditions {
    /// Each command acts one period late.
    pub delay: bool,
    /// First-order lag of the applied torque (s; 0: none), once per period.
    pub motor_lag: f64,
    /// White noise on every position reading, RMS in counts of the joint's encoder.
    pub encoder_noise: f64,
    /// The plant's viscous and Coulomb friction times this.
    pub friction_scale: f64,
    /// Applied torque times `1 + ripple sin(36 q)`.
    pub ripple: f64,
}

impl Conditions {
    pub const NOMINAL: Self =
        Self { delay: false, motor_lag: 0.0, encoder_noise: 0.0, friction_scale: 1.0, ripple: 0.0 };
    /// The five of `neuromesh compare`'s real_arm at once (motor lag T).
    pub const REAL_ARM: Self =
        Self { delay: true, motor_lag: PERIOD, encoder_noise: 2.0, friction_scale: 2.0, ripple: 0.02 };
    /// Each condition alone, named, then real_arm.
    pub fn each() -> [(&'static str, Self); 6] {
        let n = Self::NOMINAL;
        [
            ("delay", Self { delay: true, ..n }),
            ("motor_lag", Self { motor_lag: PERIOD, ..n }),
            ("encoder_noise", Self { encoder_noise: 2.0, ..n }),
            ("friction_x2", Self { friction_scale: 2.0, ..n }),
            ("ripple", Self { ripple: 0.02, ..n }),
            ("real_arm", Self::REAL_ARM),
        ]
    }
}

/// [`run`] on the 2-DOF arm under `c` (the plant's drives, sensors and
/// friction as the simulated plant's realism keys make them).
pub fn run_under(mut ctl: Vec<Box<dyn JointController>>, duration: f64, c: &Conditions) -> Vec<Figures> {
    let mut p = TwoDofParams::dissertation();
    for j in 0..2 {
        p.fv[j] *= c.friction_scale;
        p.fc[j] *= c.friction_scale;
    }
    let mut sim = ArmSimulator::new(TwoDofArm::new(p), &[0.0; 2], &[0.0; 2], &TWO_DOF_ENCODERS, 10);
    let tr = Trajectory::two_dof();
    let mut met: Vec<_> = (0..2).map(|j| JointMetrics::new(LIMITS[j], 1.0)).collect();
    let (mut qm, mut dqm) = ([0.0; 2], [0.0; 2]);
    let (mut in_flight, mut lagged, mut noise) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    let mut gauss = nm_dynamics::Gauss(1);
    let lag = if c.motor_lag > 0.0 { 1.0 - (-PERIOD / c.motor_lag).exp() } else { 1.0 };
    for k in 0..(duration / PERIOD).round() as u64 {
        let t = k as f64 * PERIOD;
        sim.measure(PERIOD, &mut qm, &mut dqm);
        if c.encoder_noise > 0.0 {
            for j in 0..2 {
                let n = c.encoder_noise * TWO_DOF_ENCODERS[j].resolution() * gauss.next();
                qm[j] += n;
                dqm[j] += (n - noise[j]) / PERIOD;
                noise[j] = n;
            }
        }
        let mut u = [0.0; 2];
        for j in 0..2 {
            let r = Reference(tr.window(j, k, PERIOD).unwrap());
            u[j] = ctl[j].step(Measurement::new(qm[j], dqm[j]), r, PERIOD).u;
            met[j].add(t, sim.q()[j] - r.0[0], u[j]);
        }
        let mut acting = if c.delay { std::mem::replace(&mut in_flight, u) } else { u };
        for j in 0..2 {
            lagged[j] += lag * (acting[j] - lagged[j]);
            acting[j] = lagged[j] * (1.0 + c.ripple * (36.0 * sim.q()[j]).sin());
        }
        if !sim.step(&acting, PERIOD) {
            return met.iter().map(|m| Figures { mse: f64::INFINITY, ..m.figures() }).collect();
        }
    }
    met.iter().map(JointMetrics::figures).collect()
}
