//! The plant-realism keys each act, exactly as documented (docs/plant-realism.md),
//! and with every key at its default the plant is untouched.

use std::cell::RefCell;
use std::rc::Rc;

use nm_config::Realism;
use nm_plant_sim::{RealisticPlant, Stage, RIPPLE_ORDER};

const T: f64 = 0.001;

/// A plant that records every torque it is given and reads a fixed state.
struct Recorder {
    applied: Rc<RefCell<Vec<Vec<f64>>>>,
    q: Vec<f64>,
}

impl Stage for Recorder {
    fn measure(&mut self, _period: f64, q: &mut [f64], dq: &mut [f64]) {
        q.copy_from_slice(&self.q);
        dq.fill(0.0);
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) {
        q.copy_from_slice(&self.q);
        dq.fill(0.0);
    }
    fn step(&mut self, u: &[f64], _period: f64) -> Result<(), String> {
        self.applied.borrow_mut().push(u.to_vec());
        Ok(())
    }
}

fn realistic(r: Realism, q: Vec<f64>) -> (RealisticPlant, Rc<RefCell<Vec<Vec<f64>>>>) {
    let applied = Rc::new(RefCell::new(vec![]));
    let n = q.len();
    let inner = Box::new(Recorder { applied: applied.clone(), q });
    (RealisticPlant::new(inner, r, &vec![Some(1e-4); n], &vec![false; n]), applied)
}

fn commands(k: usize) -> Vec<f64> {
    vec![1.0 + k as f64, -2.0 * k as f64]
}

#[test]
fn delay_ticks_applies_each_command_exactly_that_many_periods_later() {
    for d in [1u32, 3] {
        let (mut p, applied) = realistic(Realism { delay_ticks: d, ..Realism::default() }, vec![0.0; 2]);
        for k in 0..10 {
            p.step(&commands(k), T).unwrap();
        }
        let a = applied.borrow();
        for (k, got) in a.iter().enumerate() {
            let want = if k < d as usize { vec![0.0, 0.0] } else { commands(k - d as usize) };
            assert_eq!(got, &want, "delay {d}, period {k}");
        }
    }
}

#[test]
fn motor_lag_is_a_first_order_lag_of_the_torque() {
    let tau = 0.004;
    let (mut p, applied) = realistic(Realism { motor_lag: tau, ..Realism::default() }, vec![0.0]);
    for _ in 0..20 {
        p.step(&[10.0], T).unwrap();
    }
    for (k, got) in applied.borrow().iter().enumerate() {
        let want = 10.0 * (1.0 - (-((k + 1) as f64) * T / tau).exp());
        assert!((got[0] - want).abs() < 1e-12, "period {k}: {} vs {want}", got[0]);
    }
}

#[test]
fn torque_ripple_scales_the_torque_with_the_joint_position() {
    let q = vec![0.3, -1.1];
    let (mut p, applied) = realistic(Realism { torque_ripple: 0.05, ..Realism::default() }, q.clone());
    p.step(&[10.0, 4.0], T).unwrap();
    let a = applied.borrow();
    for j in 0..2 {
        let want = [10.0, 4.0][j] * (1.0 + 0.05 * (RIPPLE_ORDER * q[j]).sin());
        assert_eq!(a[0][j], want, "joint {}", j + 1);
    }
}

#[test]
fn encoder_noise_has_the_rms_it_is_given_and_reaches_the_velocity() {
    let counts = 2.0;
    let (mut p, _) = realistic(Realism { encoder_noise: counts, ..Realism::default() }, vec![0.5]);
    let (mut q, mut dq) = ([0.0], [0.0]);
    let (mut sum, mut sum2, mut dq_sum2) = (0.0, 0.0, 0.0);
    let n = 20_000;
    for _ in 0..n {
        p.measure(T, &mut q, &mut dq);
        let e = q[0] - 0.5;
        sum += e;
        sum2 += e * e;
        dq_sum2 += dq[0] * dq[0];
    }
    let rms = (sum2 / n as f64).sqrt();
    let want = counts * 1e-4;
    assert!((rms / want - 1.0).abs() < 0.05, "rms {rms} vs {want}");
    assert!((sum / n as f64).abs() < 0.05 * want, "mean {}", sum / n as f64);
    // The velocity is the difference of two independent samples over T: RMS sqrt(2) x noise / T.
    let dq_rms = (dq_sum2 / n as f64).sqrt();
    assert!((dq_rms / (2f64.sqrt() * want / T) - 1.0).abs() < 0.05, "velocity rms {dq_rms}");
}

#[test]
fn the_same_seed_gives_the_same_noise_and_another_seed_other_noise() {
    let read = |seed| {
        let (mut p, _) = realistic(Realism { encoder_noise: 1.0, seed, ..Realism::default() }, vec![0.0]);
        let (mut q, mut dq) = ([0.0], [0.0]);
        (0..100)
            .map(|_| {
                p.measure(T, &mut q, &mut dq);
                q[0]
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(read(1), read(1));
    assert_ne!(read(1), read(2));
}

#[test]
fn friction_scale_and_payload_change_the_model_and_their_defaults_do_not() {
    let launch = |extra: &str| {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch");
        let text = std::fs::read_to_string(dir.join("two_dof.toml"))
            .unwrap()
            .replace("[reference]", &format!("{extra}\n[reference]"));
        let load = |rel: &str| -> Result<(String, String), nm_config::RobotReadError> {
            Ok((std::fs::read_to_string(dir.join(rel)).unwrap(), rel.to_string()))
        };
        nm_config::Launch::parse(&text, "two_dof.toml", &load).unwrap()
    };
    let run = |l: &nm_config::Launch| {
        let mut p = nm_plant_sim::stages(l).unwrap();
        let (mut q, mut dq) = (vec![0.0; 2], vec![0.0; 2]);
        for _ in 0..400 {
            p.step(&[20.0, 2.0], 0.0025).unwrap();
        }
        p.truth(&mut q, &mut dq);
        (q, dq)
    };
    let nominal = run(&launch(""));
    assert_eq!(run(&launch("[plant]\nfriction_scale = 1.0\npayload = 0.0")), nominal, "defaults change nothing");
    assert_ne!(run(&launch("[plant]\nfriction_scale = 3.0")).1, nominal.1, "friction acts");
    assert_ne!(run(&launch("[plant]\npayload = 2.0")).0, nominal.0, "payload acts");
}
