//! `[[plant.disturbance]]` and `[plant] lock` act as docs/plant-realism.md
//! says (issue 19): a step changes the trajectory from its time on and not
//! before, a pulse ends, noise has the RMS and bandwidth asked and repeats
//! for a seed; a locked joint sits on the launch file's reference.

use std::cell::RefCell;
use std::rc::Rc;

use nm_config::{Disturbance, DisturbanceKind, Launch};

mod common;
use common::two_dof;
use nm_dynamics::Dynamics;
use nm_plant_sim::{DisturbedPlant, Stage};

/// The true state after each of `ticks` periods, every joint held by its
/// gravity torque at its measured position (a held arm, no feedback).
fn held(launch: &Launch, ticks: usize) -> Vec<Vec<f64>> {
    let mut p = nm_plant_sim::stages(launch).unwrap();
    let model = launch.robot().chain().unwrap();
    let period = launch.run.period;
    let (mut q, mut dq, mut g) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    let mut out = vec![];
    for _ in 0..ticks {
        p.measure(period, &mut q, &mut dq);
        model.gravity(&q, &mut g);
        p.step(&g, period).unwrap();
        p.truth(&mut q, &mut dq);
        out.push(q.to_vec());
    }
    out
}

#[test]
fn a_step_on_a_held_joint_moves_it_from_its_time_on_and_not_before() {
    // Frictionless, so that M^-1 alone predicts the motion.
    let nominal = two_dof("friction_scale = 0.0\n");
    let step =
        two_dof("friction_scale = 0.0\n[[plant.disturbance]]\njoint = 2\nkind = \"step\"\nat = 0.5\nmagnitude = 1.0\n");
    let (a, b) = (held(&nominal, 220), held(&step, 220));
    // t = 0.5 s is tick 200: the states after periods 0..=199 are the same bit for bit.
    assert_eq!(a[..200], b[..200], "nothing before the step's time");
    assert_ne!(a[200], b[200], "the step acts during period 200");
    // From rest, a torque e2 accelerates the arm by M^-1 e2: joint 2 by
    // (M^-1)_22 = M11 / det M, so it has moved (M^-1)_22 t² / 2 after t.
    let chain = nominal.robot().chain().unwrap();
    let mut m = [0.0; 4];
    chain.mass_matrix(&a[199], &mut m);
    let t = 20.0 * nominal.run.period;
    let want = 0.5 * m[0] / (m[0] * m[3] - m[1] * m[2]) * t * t;
    let got = b[219][1] - a[219][1];
    assert!(got > 0.8 * want && got < 1.2 * want, "joint 2 moved {got} rad in {t} s, M^-1 predicts {want}");
}

/// A plant that records every torque it is given.
struct Recorder(Rc<RefCell<Vec<Vec<f64>>>>);

impl Stage for Recorder {
    fn measure(&mut self, _period: f64, q: &mut [f64], dq: &mut [f64]) {
        q.fill(0.0);
        dq.fill(0.0);
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) {
        q.fill(0.0);
        dq.fill(0.0);
    }
    fn step(&mut self, u: &[f64], _period: f64) -> Result<(), String> {
        self.0.borrow_mut().push(u.to_vec());
        Ok(())
    }
}

/// The torques a recorder gets from `ticks` periods of command `u` with `d`.
fn applied(d: &[Disturbance], u: [f64; 2], period: f64, ticks: usize, seed: u64) -> Vec<Vec<f64>> {
    let log = Rc::new(RefCell::new(vec![]));
    let mut p = DisturbedPlant::new(Box::new(Recorder(log.clone())), 2, d, period, seed);
    for _ in 0..ticks {
        p.step(&u, period).unwrap();
    }
    let got = log.borrow().clone();
    got
}

fn entry(joint: usize, kind: DisturbanceKind, at: f64, magnitude: f64) -> Disturbance {
    Disturbance { joint, kind, at, magnitude, duration: None, bandwidth: None }
}

#[test]
fn a_pulse_adds_its_magnitude_for_its_duration_and_ends() {
    let pulse = Disturbance { duration: Some(0.005), ..entry(1, DisturbanceKind::Pulse, 0.01, -3.0) };
    let step = entry(2, DisturbanceKind::Step, 0.0125, 0.5);
    let got = applied(&[pulse, step], [1.0, 2.0], 0.0025, 10, 1);
    for (k, u) in got.iter().enumerate() {
        // The pulse: periods 4 and 5 (t = 0.01 and 0.0125); the step: from period 5 on.
        let want = [if (4..6).contains(&k) { -2.0 } else { 1.0 }, if k >= 5 { 2.5 } else { 2.0 }];
        assert_eq!(u, &want, "period {k}");
    }
}

#[test]
fn noise_has_the_rms_and_bandwidth_asked_and_repeats_for_a_seed() {
    let (period, rms, f) = (0.001, 2.0, 5.0);
    let noise = Disturbance { bandwidth: Some(f), duration: Some(100.0), ..entry(2, DisturbanceKind::Noise, 1.0, rms) };
    let got = applied(&[noise], [0.0, 0.0], period, 102_000, 7);
    assert!(got.iter().all(|u| u[0] == 0.0), "joint 1 untouched");
    assert!(got[..1000].iter().chain(&got[101_000..]).all(|u| u[1] == 0.0), "none before at, none after at + duration");
    let x: Vec<f64> = got[1000..101_000].iter().map(|u| u[1]).collect();
    let n = x.len() as f64;
    let measured = (x.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    // 100 s of a 5 Hz low-pass is about 3,000 correlation times: the RMS
    // estimate's own spread is about 1.3 %.
    assert!((measured / rms - 1.0).abs() < 0.05, "RMS {measured}, asked {rms}");
    // The first-order low-pass's lag-1 autocorrelation is a = e^{-2 pi f T}.
    let r1 = x.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / x.iter().map(|v| v * v).sum::<f64>();
    let a = (-std::f64::consts::TAU * f * period).exp();
    assert!((r1 - a).abs() < 0.005, "lag-1 autocorrelation {r1}, the low-pass gives {a}");
    let again = applied(&[noise], [0.0, 0.0], period, 102_000, 7);
    assert_eq!(again, got, "the same seed repeats bit for bit");
    let other = applied(&[noise], [0.0, 0.0], period, 102_000, 8);
    assert_ne!(other[1000..1010], got[1000..1010], "another seed, other noise");
}

#[test]
fn a_locked_joint_sits_on_the_launch_files_reference_and_the_free_one_moves() {
    for lock in [1usize, 2] {
        let launch = two_dof(&format!("lock = [{lock}]\n"));
        let reference = launch.trajectory();
        let mut p = nm_plant_sim::stages(&launch).unwrap();
        let (period, l) = (launch.run.period, lock - 1);
        let (mut q, mut dq) = ([0.0; 2], [0.0; 2]);
        let mut free_moved = 0.0f64;
        for k in 0..800u32 {
            p.step(&[30.0, 5.0], period).unwrap();
            p.truth(&mut q, &mut dq);
            let s = reference.sample(l, f64::from(k + 1) * period).unwrap();
            assert_eq!((q[l], dq[l]), (s.q, s.dq), "locked joint {lock} after period {k}");
            free_moved = free_moved.max(q[1 - l].abs());
        }
        // The free joint, driven past its Coulomb friction, moves.
        assert!(free_moved > 0.1, "lock = [{lock}]: the free joint moved only {free_moved} rad");
    }
}
