//! One suite for the `JointController` trait, run for every scheme (DNBC, DNBS, PID):
//! the bound holds on any input, the loop converges on the nominal 2-DOF plant
//! with a usable torque, bad measurements are refused without poisoning the
//! weights, and the EKF covariances stay symmetric positive definite.

mod common;

use common::closed_loop::{
    dnbc_config, dnbc_measured_config, dnbc_measured_pair, dnbc_pair, dnbs_config, dnbs_pair, pid_config, pid_pair,
    run, LIMITS, PERIOD,
};
use nm_control::{Dnbc, Dnbs, JointController, Measurement, Pid, Reference, RestoreError, Status};
use nm_neural::StateError;

type Factory = fn(usize) -> Box<dyn JointController>;

/// The expected MSE per joint of a launch file (tests/expected.toml at the
/// repository root, measured by launch/expected_figures.sh).
fn expected_mse(launch: &str) -> Vec<f64> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/expected.toml");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let table: toml::Table = text.parse().unwrap_or_else(|e| panic!("{path}: {e}"));
    table[launch]["mse"].as_array().unwrap().iter().map(|v| v.as_float().unwrap()).collect()
}

fn dnbc(j: usize) -> Box<dyn JointController> {
    Box::new(Dnbc::new(dnbc_config(j)).unwrap())
}
fn dnbs(j: usize) -> Box<dyn JointController> {
    Box::new(Dnbs::new(dnbs_config(j)).unwrap())
}

fn pid(j: usize) -> Box<dyn JointController> {
    Box::new(Pid::new(pid_config(j)).unwrap())
}

const SCHEMES: [(&str, Factory); 3] = [("dnbc", dnbc), ("dnbs", dnbs), ("pid", pid)];

/// A deterministic SplitMix64 stream of f64 in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[test]
fn output_never_exceeds_u0_on_any_input() {
    let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300, 0.0];
    for (name, make) in SCHEMES {
        for j in 0..2 {
            let mut c = make(j);
            let mut rng = Rng(7 + j as u64);
            let mut hit_limit = false;
            for k in 0..20_000 {
                // Mostly plausible wild values, now and then a special one.
                let mut v =
                    |scale: f64| if k % 97 == 0 { specials[(k / 97) % specials.len()] } else { scale * rng.next() };
                let m = Measurement { q: v(8.0), dq: v(40.0), applied: v(200.0) };
                let r = Reference([v(5.0), v(5.0), v(5.0)]);
                let u = c.step(m, r, PERIOD).u;
                assert!(u.is_finite() && u.abs() <= c.u0(), "{name} joint {}: u = {u} at step {k}", j + 1);
                hit_limit |= u.abs() == c.u0();
            }
            assert!(
                hit_limit,
                "{name} joint {}: wild inputs never reached the bound: the test did not exercise it",
                j + 1
            );
        }
    }
}

#[test]
fn both_schemes_track_the_two_dof_reference_with_smooth_torque() {
    // Published real-time figures (SPEC §8), rad² (the baseline PID is held
    // to DNBC's), and the launch files whose gains common::closed_loop copies.
    let published = [
        ("dnbc", [8.3325e-6, 1.5e-3], "two_dof"),
        ("dnbs", [4.1611e-5, 1.3e-3], "two_dof_dnbs"),
        ("pid", [8.3325e-6, 1.5e-3], "two_dof_pid"),
    ];
    for ((name, bound, launch), pair) in published.iter().zip([dnbc_pair(), dnbs_pair(), pid_pair()]) {
        let f = run(pair, 20.0);
        let want = expected_mse(launch);
        for j in 0..2 {
            let f = &f[j];
            let who = format!("{name} joint {}", j + 1);
            assert!(f.mse <= bound[j], "{who}: mse {:e} above the published {:e}", f.mse, bound[j]);
            // The same plant and gains as the launch file: its expected figure, within 3x either way.
            assert!(
                f.mse <= 3.0 * want[j] && f.mse >= want[j] / 3.0,
                "{who}: mse {:e} not within 3x of tests/expected.toml [{launch}] {:e}",
                f.mse,
                want[j]
            );
            assert!(f.saturated_fraction <= 0.01, "{who}: saturated {}", f.saturated_fraction);
            assert!(f.mean_abs_du <= 0.05, "{who}: mean |du| {}", f.mean_abs_du);
            // The loop did real work: holding the arm against gravity takes torque.
            assert!(f.rms_torque > 0.05 * LIMITS[j], "{who}: rms {} suspiciously small", f.rms_torque);
        }
    }
}

#[test]
fn learning_is_what_cancels_gravity_and_coupling() {
    // Each scheme with its learning slowed a million times: its fixed structure
    // or nominal law alone tracks far worse.
    let frozen_dnbc = (0..2)
        .map(|j| {
            let mut c = dnbc_config(j);
            c.ekf2.eta = 1e-6;
            Box::new(Dnbc::new(c).unwrap()) as Box<dyn JointController>
        })
        .collect();
    let frozen_dnbs = (0..2)
        .map(|j| {
            let mut c = dnbs_config(j);
            c.ekf1.eta = 1e-6;
            c.ekf2.eta = 1e-6;
            Box::new(Dnbs::new(c).unwrap()) as Box<dyn JointController>
        })
        .collect();
    // Measured 2026-12-19 (deterministic): frozen/learned MSE DNBC 31.4 and
    // 21.3, DNBS 171.8 and 43.2 (joints 1, 2); each held to half its figure.
    let at_least = [("dnbc", [15.7, 10.6]), ("dnbs", [85.9, 21.6])];
    for ((name, frozen, learned), (_, ratio)) in
        [("dnbc", frozen_dnbc, dnbc_pair()), ("dnbs", frozen_dnbs, dnbs_pair())].into_iter().zip(at_least)
    {
        let (frozen, learned) = (run(frozen, 10.0), run(learned, 10.0));
        for j in 0..2 {
            eprintln!("{name} joint {}: frozen/learned MSE {:.1}", j + 1, frozen[j].mse / learned[j].mse);
            assert!(
                frozen[j].mse > ratio[j] * learned[j].mse,
                "{name} joint {}: frozen {:e} vs learned {:e}",
                j + 1,
                frozen[j].mse,
                learned[j].mse
            );
        }
    }
}

#[test]
fn bad_measurements_are_refused_without_poisoning_the_weights() {
    let bad = [
        Measurement::new(f64::NAN, 0.0),
        Measurement::new(0.1, f64::INFINITY),
        Measurement::new(f64::NEG_INFINITY, f64::NAN),
        Measurement::new(1e6, 0.0), // no arm is a million radians away
        Measurement::new(0.1, -1e4),
    ];
    for (name, make) in SCHEMES {
        let mut c = make(0);
        let r = Reference([0.01, 0.011, 0.012]);
        // A few good samples first, so there are weights and an output to keep.
        let mut u = 0.0;
        for k in 0..50 {
            u = c.step(Measurement::new(0.001 * k as f64, 0.4), r, PERIOD).u;
        }
        assert!(u != 0.0, "{name}: no output to hold");
        // What it has learned (weights, covariances; PID: its integral and
        // output) is the whole of what a bad sample must not touch. A good
        // sample changes it, so the comparison below can fail.
        let learned = c.snapshot();
        let mut probe = make(0);
        probe.restore(&learned).unwrap_or_else(|e| panic!("{name}: {e}"));
        // (Near the reference: the PID's integral winds only off its limit.)
        for k in 0..3 {
            probe.step(Measurement::new(0.0100 + 1e-5 * k as f64, 0.4), r, PERIOD);
        }
        assert_ne!(probe.snapshot(), learned, "{name}: a good sample changed nothing: the check below cannot fail");
        for m in bad {
            let out = c.step(m, r, PERIOD);
            assert_eq!(out.status, Status::MeasurementRejected, "{name}: {m:?} accepted");
            assert_eq!(out.u, u, "{name}: output not held on {m:?}");
            assert_eq!(c.snapshot(), learned, "{name}: {m:?} changed what it has learned");
        }
        // And it goes on working.
        let out = c.step(Measurement::new(0.05, 0.4), r, PERIOD);
        assert_eq!(out.status, Status::Ok, "{name}");
        assert!(out.u.is_finite());
    }
}

#[test]
fn ekf_covariance_stays_symmetric_positive_definite_over_a_long_run() {
    use nm_dynamics::{ArmSimulator, TwoDofArm, TwoDofParams, TWO_DOF_ENCODERS};
    use nm_trajectory::Trajectory;
    // The schemes with an EKF (the PID has no covariance to check: its
    // health is a constant, and it is left out rather than passed).
    for (name, make) in SCHEMES.into_iter().filter(|(name, _)| *name != "pid") {
        let mut ctl: Vec<_> = (0..2).map(make).collect();
        let mut sim = ArmSimulator::new(
            TwoDofArm::new(TwoDofParams::dissertation()),
            &[0.0; 2],
            &[0.0; 2],
            &TWO_DOF_ENCODERS,
            10,
        );
        let tr = Trajectory::two_dof();
        let (mut qm, mut dqm) = ([0.0; 2], [0.0; 2]);
        // 200 s of closed loop: 80,000 EKF updates per network.
        for k in 0..80_000u64 {
            sim.measure(PERIOD, &mut qm, &mut dqm);
            let mut u = [0.0; 2];
            for j in 0..2 {
                let r = Reference(tr.window(j, k, PERIOD).unwrap());
                u[j] = ctl[j].step(Measurement::new(qm[j], dqm[j]), r, PERIOD).u;
            }
            assert!(sim.step(&u, PERIOD));
            if k % 20_000 == 19_999 {
                for (j, c) in ctl.iter().enumerate() {
                    let h = c.covariance_health();
                    assert!(
                        h.min_eigenvalue > 0.0,
                        "{name} joint {}: P not positive definite at tick {k}: {h:?}",
                        j + 1
                    );
                    assert!(h.max_asymmetry < 1e-12, "{name} joint {}: P asymmetric at tick {k}: {h:?}", j + 1);
                }
            }
        }
        for c in &ctl {
            assert_eq!(c.covariance_resets(), 0, "{name}: covariance was reset in a nominal run");
        }
    }
}

#[test]
fn a_restored_snapshot_resumes_as_if_never_stopped() {
    use common::closed_loop::{new_plant, run_on};
    for (name, make) in SCHEMES {
        // Learn for 10 s and snapshot. Then, from the same plant state, the
        // next 0.25 s under (a) the original controllers, uninterrupted, and
        // (b) fresh controllers restored from the snapshot, which is what a
        // restarted joint process does, and (c) fresh controllers with
        // nothing learned.
        let mut learned: Vec<_> = (0..2).map(make).collect();
        let mut plant = new_plant();
        run_on(&mut plant, &mut learned, 0.0, 10.0);
        let mut warm: Vec<_> = (0..2).map(make).collect();
        for (c, l) in warm.iter_mut().zip(&learned) {
            let s = l.snapshot();
            c.restore(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(c.snapshot().nets, s.nets, "{name}: restore is exact");
        }
        let mut cold: Vec<_> = (0..2).map(make).collect();
        for c in cold.iter_mut() {
            c.resync();
        }
        const WINDOW: f64 = 0.1;
        let warm_f = run_on(&mut plant.clone(), &mut warm, 10.0, WINDOW);
        let cold_f = run_on(&mut plant.clone(), &mut cold, 10.0, WINDOW);
        let on_f = run_on(&mut plant.clone(), &mut learned, 10.0, WINDOW);
        for j in 0..2 {
            let (w, u, c) = (warm_f[j].mse, on_f[j].mse, cold_f[j].mse);
            eprintln!(
                "{name} joint {}: {WINDOW} s after a restart at 10 s: warm {w:e}, uninterrupted {u:e}, cold {c:e}",
                j + 1
            );
            // A restore is faithful: it loses only the one pending prediction.
            assert!(w <= 1.5 * u && w >= u / 1.5, "{name} joint {}: warm {w:e} vs uninterrupted {u:e}", j + 1);
            // And where what was learned is worth having (the uninterrupted
            // controller beats a fresh one), the restarted joint keeps it.
            if u <= 0.5 * c {
                assert!(w <= 0.5 * c, "{name} joint {}: warm {w:e} lost what was learned (cold {c:e})", j + 1);
            }
        }
    }
}

#[test]
fn a_mismatched_or_corrupt_snapshot_is_refused_and_changes_nothing() {
    let good_dnbc = dnbc(0).snapshot();
    let good_dnbs = dnbs(0).snapshot();
    for (name, make) in SCHEMES {
        let mut c = make(0);
        c.step(Measurement::new(0.01, 0.1), Reference([0.0; 3]), PERIOD);
        let before = c.snapshot();
        let other = if name == "dnbc" { good_dnbs.clone() } else { good_dnbc.clone() };
        assert!(
            matches!(c.restore(&other), Err(RestoreError::Scheme { .. })),
            "{name}: took another scheme's snapshot"
        );
        if before.nets.is_empty() {
            // PID: nothing learned but its integral and last output.
            let mut short = before.clone();
            short.memory.pop();
            assert!(matches!(c.restore(&short), Err(RestoreError::Shape { .. })), "{name}: took a short memory");
            let mut nan = before.clone();
            nan.memory[0] = f64::NAN;
            assert_eq!(c.restore(&nan), Err(RestoreError::Memory { index: 0 }), "{name}: took a NaN integral");
            assert_eq!(c.snapshot(), before, "{name}: a refused snapshot changed the controller");
            continue;
        }
        let mut short = before.clone();
        short.nets[0].0.pop();
        let e = c.restore(&short);
        assert!(
            matches!(e, Err(RestoreError::Net { net: 1, error: StateError::Length { .. } })),
            "{name}: took a short weight vector: {e:?}"
        );
        let mut nan = before.clone();
        nan.nets[1].0[0] = f64::NAN;
        let e = c.restore(&nan);
        assert!(
            matches!(e, Err(RestoreError::Net { net: 2, error: StateError::NonFinite { index: 0, .. } })),
            "{name}: took a NaN weight: {e:?}"
        );
        let mut indefinite = before.clone();
        let l = (indefinite.nets[1].1.len() as f64).sqrt() as usize;
        indefinite.nets[1].1[l + 1] = -1.0; // P[1][1] < 0
        let e = c.restore(&indefinite);
        assert!(
            matches!(e, Err(RestoreError::Net { net: 2, error: StateError::NotPositiveDefinite })),
            "{name}: took an indefinite P: {e:?}"
        );
        assert_eq!(c.snapshot(), before, "{name}: a refused snapshot changed the controller");
    }
}

/// The 2-DOF closed loop of `scheme` with every joint told `scale` x its
/// rough inertia, learning the input gain or not.
fn scaled_pair(scheme: &str, scale: f64, learn: bool) -> Vec<Box<dyn JointController>> {
    let gain = learn.then(nm_control::velocity::GainLearning::default);
    (0..2)
        .map(|j| -> Box<dyn JointController> {
            if scheme == "dnbc" {
                let c = dnbc_config(j);
                Box::new(Dnbc::new(nm_control::DnbcConfig { inertia: scale * c.inertia, gain, ..c }).unwrap())
            } else {
                let c = dnbs_config(j);
                Box::new(Dnbs::new(nm_control::DnbsConfig { inertia: scale * c.inertia, gain, ..c }).unwrap())
            }
        })
        .collect()
}

#[test]
fn both_schemes_track_with_a_smooth_torque_when_the_inertia_is_guessed_half_or_double() {
    for scheme in ["dnbc", "dnbs"] {
        let nominal = run(scaled_pair(scheme, 1.0, true), 20.0);
        for scale in [0.5, 2.0] {
            let f = run(scaled_pair(scheme, scale, true), 20.0);
            for j in 0..2 {
                let (f, n) = (&f[j], &nominal[j]);
                let who = format!("{scheme} joint {} inertia x{scale}", j + 1);
                eprintln!(
                    "{who}: mse {:e} (nominal {:e}), saturated {}, mean |du| {}",
                    f.mse, n.mse, f.saturated_fraction, f.mean_abs_du
                );
                assert!(f.mse <= 3.0 * n.mse, "{who}: mse {:e} above 3x nominal {:e}", f.mse, n.mse);
                assert!(f.saturated_fraction <= 0.01, "{who}: saturated {}", f.saturated_fraction);
                assert!(f.mean_abs_du <= 0.05, "{who}: mean |du| {}", f.mean_abs_du);
            }
        }
    }
}

#[test]
fn without_learning_its_input_gain_dnbc_chatters_when_the_inertia_is_guessed_double() {
    // Why the gain is learned (docs/dnbc.md): the dissertation's fixed
    // w2' = T/m with m twice the truth drives joint 2 into its bounds.
    // With the identifier's errors (SPEC §4). The measured-state law
    // (docs/dnbc.md "Untold") stays smooth even then.
    let identifier = scaled_pair("dnbc", 2.0, false)
        .into_iter()
        .enumerate()
        .map(|(j, _)| {
            let c = dnbc_config(j);
            let c =
                nm_control::DnbcConfig { inertia: 2.0 * c.inertia, gain: None, law: nm_control::Law::Identifier, ..c };
            Box::new(Dnbc::new(c).unwrap()) as Box<dyn JointController>
        })
        .collect();
    let f = run(identifier, 20.0);
    eprintln!("fixed gain, inertia x2: joint 2 saturated {}, mean |du| {}", f[1].saturated_fraction, f[1].mean_abs_du);
    assert!(f[1].saturated_fraction > 0.1 && f[1].mean_abs_du > 0.2, "joint 2: {:?}", f[1]);
    // Measured 4.6e-7 rad², 0 saturated, mean |du| 0.49 %.
    let measured = (0..2)
        .map(|j| {
            let c = dnbc_measured_config(j);
            let c = nm_control::DnbcConfig { inertia: 2.0 * c.inertia, gain: None, ..c };
            Box::new(Dnbc::new(c).unwrap()) as Box<dyn JointController>
        })
        .collect();
    let f = run(measured, 20.0);
    assert!(f[1].saturated_fraction == 0.0 && f[1].mean_abs_du < 0.01 && f[1].mse < 1e-6, "joint 2: {:?}", f[1]);
}

#[test]
fn told_of_a_one_period_delay_both_neural_schemes_track_smoothly_and_untold_they_chatter() {
    use common::closed_loop::run_delayed;
    for scheme in ["dnbc", "dnbs"] {
        let nominal = run(scaled_pair(scheme, 1.0, true), 20.0);
        let told: Vec<Box<dyn JointController>> = (0..2)
            .map(|j| -> Box<dyn JointController> {
                if scheme == "dnbc" {
                    Box::new(Dnbc::new(nm_control::DnbcConfig { delay_ticks: 1, ..dnbc_config(j) }).unwrap())
                } else {
                    Box::new(Dnbs::new(nm_control::DnbsConfig { delay_ticks: 1, ..dnbs_config(j) }).unwrap())
                }
            })
            .collect();
        let f = run_delayed(told, 20.0);
        let untold = run_delayed(scaled_pair(scheme, 1.0, true), 20.0);
        for j in 0..2 {
            let who = format!("{scheme} joint {}", j + 1);
            let (f, n, u) = (&f[j], &nominal[j], &untold[j]);
            eprintln!(
                "{who}, delay 1: told mse {:e} (no delay {:e}), saturated {}, mean |du| {}; untold saturated {}",
                f.mse, n.mse, f.saturated_fraction, f.mean_abs_du, u.saturated_fraction
            );
            assert!(f.mse <= 10.0 * n.mse, "{who}: mse {:e} above 10x the undelayed {:e}", f.mse, n.mse);
            // DNBC adds the running mean of its velocity innovations to the
            // prediction it acts on: joint 2 at 2.2x (3.2x without it).
            if scheme == "dnbc" {
                assert!(f.mse <= 3.0 * n.mse, "{who}: mse {:e} above 3x the undelayed {:e}", f.mse, n.mse);
            }
            assert!(f.saturated_fraction <= 0.01 && f.mean_abs_du <= 0.05, "{who}: {f:?}");
            // Untold, both chatter (DNBC's measured-state law does not:
            // docs/dnbc.md "Untold"; pinned in dnbc_untold_...).
            assert!(u.saturated_fraction > 0.1, "{who}: the untold controller did not chatter: the test shows nothing");
        }
    }
}

/// A value of `gain` the scheme accepts (near `now`), and one it must refuse.
fn tune_values(gain: nm_control::Gain, now: f64) -> (f64, f64) {
    use nm_control::Gain as G;
    match gain {
        G::K1 | G::K2 => (0.3, 1.5),
        G::Ekf1Q | G::Ekf2Q => (2.0 * now + 1e-7, -1e-6),
        G::Ekf1R | G::Ekf2R => (2.0 * now, 0.0),
        G::Ekf1Eta | G::Ekf2Eta => (0.5, 1.5),
        G::Kp => (1.5 * now, 0.0),
        G::Ki | G::Kd => (1.5 * now + 1.0, -1.0),
    }
}

#[test]
fn a_gain_change_is_range_checked_and_a_refused_one_changes_nothing() {
    use nm_control::{Gain, TuneError};
    for (name, make) in SCHEMES {
        let mut c = make(1);
        let mut plant = common::closed_loop::new_plant();
        let mut pair = vec![make(0), c];
        common::closed_loop::run_on(&mut plant, &mut pair, 0.0, 1.0);
        c = pair.pop().unwrap();
        assert!(!c.gains().is_empty());
        let gains = c.gains();
        for &g in gains {
            let now = c.gain(g).unwrap_or_else(|| panic!("{name}: no value of its own gain {g}"));
            let (good, bad) = tune_values(g, now);
            for v in [bad, f64::NAN, f64::INFINITY] {
                let before = c.snapshot();
                let e = c.set_gain(g, v);
                assert!(matches!(e, Err(TuneError::OutOfRange { .. })), "{name}: {g} = {v} was not refused: {e:?}");
                assert_eq!((c.gain(g), c.snapshot()), (Some(now), before), "{name}: refused {g} = {v} changed it");
            }
            c.set_gain(g, good).unwrap_or_else(|e| panic!("{name}: {g} = {good}: {e}"));
            assert_eq!(c.gain(g), Some(good), "{name}: {g}");
            let u = c.step(Measurement::new(0.01, 0.0), Reference([0.0; 3]), PERIOD).u;
            assert!(u.is_finite() && u.abs() <= c.u0(), "{name}: {g} = {good}: u = {u}");
        }
        for g in Gain::ALL.into_iter().filter(|g| !gains.contains(g)) {
            let before = c.snapshot();
            let e = c.set_gain(g, 0.5);
            assert!(matches!(e, Err(TuneError::NotOfScheme { .. })), "{name}: took {g}: {e:?}");
            assert!(e.unwrap_err().to_string().contains(&Gain::names(gains)), "{name}: the refusal names its gains");
            assert_eq!((c.gain(g), c.snapshot()), (None, before));
        }
    }
}

#[test]
fn a_restart_with_a_changed_gain_resumes_as_the_retuned_controller_would() {
    use common::closed_loop::{new_plant, run_on};
    use nm_control::Gain;
    // A warm restart whose snapshot predates a `ctl set` (the launcher
    // starts the controller with the gain in force): it must carry on as the
    // controller tuned live does, not as the launch file's gains would.
    let schemes: [(&str, Factory, Gain, f64, Factory); 3] = [
        ("dnbc", dnbc, Gain::K2, 0.3, |j| {
            Box::new(Dnbc::new(nm_control::DnbcConfig { k2: 0.3, ..dnbc_config(j) }).unwrap())
        }),
        ("dnbs", dnbs, Gain::K2, 0.3, |j| {
            Box::new(Dnbs::new(nm_control::DnbsConfig { k2: 0.3, ..dnbs_config(j) }).unwrap())
        }),
        ("pid", pid, Gain::Ki, 0.0, |j| {
            let c = pid_config(j);
            Box::new(Pid::new(nm_control::PidConfig { ki: 2.0 * c.ki, ..c }).unwrap())
        }),
    ];
    for (name, make, gain, value, tuned) in schemes {
        let mut live: Vec<_> = (0..2).map(make).collect();
        let mut plant = new_plant();
        run_on(&mut plant, &mut live, 0.0, 5.0);
        let snapshots: Vec<_> = live.iter().map(|c| c.snapshot()).collect();
        // Resumed from the snapshot three ways: built with the gain in force
        // (what the launcher starts), retuned live after the restore, and
        // with the launch file's gains (the revert that must not happen).
        let v = if value == 0.0 { 2.0 * live[1].gain(gain).unwrap() } else { value };
        let mut restarted: Vec<_> = vec![make(0), tuned(1)];
        let mut reverted: Vec<_> = (0..2).map(make).collect();
        let mut live: Vec<_> = (0..2).map(make).collect();
        for (((r, o), l), s) in restarted.iter_mut().zip(reverted.iter_mut()).zip(live.iter_mut()).zip(&snapshots) {
            r.restore(s).unwrap_or_else(|e| panic!("{name}: {e}"));
            o.restore(s).unwrap();
            l.restore(s).unwrap();
        }
        live[1].set_gain(gain, v).unwrap();
        assert_eq!(restarted[1].gain(gain), Some(v));
        let from = |ctl: &mut Vec<Box<dyn JointController>>| {
            let mut sim = plant.clone();
            let tr = nm_trajectory::Trajectory::two_dof();
            let (mut qm, mut dqm, mut u2) = ([0.0; 2], [0.0; 2], Vec::new());
            for k in 2000..2040u64 {
                sim.measure(PERIOD, &mut qm, &mut dqm);
                let mut u = [0.0; 2];
                for j in 0..2 {
                    let r = Reference(tr.window(j, k, PERIOD).unwrap());
                    u[j] = ctl[j].step(Measurement::new(qm[j], dqm[j]), r, PERIOD).u;
                }
                u2.push(u[1]);
                assert!(sim.step(&u, PERIOD));
            }
            u2
        };
        let (a, b, c) = (from(&mut live), from(&mut restarted), from(&mut reverted));
        let gap = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        let (same, other) = (gap(&a, &b), gap(&a, &c));
        eprintln!("{name}: {gain} {v}: restarted vs retuned {same:e} N m, launch-file gains vs retuned {other:e} N m");
        assert!(same <= 1e-9 * (1.0 + other), "{name}: the restarted controller differs by {same:e} N m");
        assert!(other > 1e-6, "{name}: {gain} = {v} changed nothing ({other:e} N m)");
    }
}

/// Untold (docs/dnbc.md "Untold: delay, lag and noise"): the 2-DOF arm under
/// each of what a real arm adds, and all five at once, the controllers told
/// nothing. Prints every figure; the assertions are in the tests below.
fn untold(
    make: fn() -> Vec<Box<dyn JointController>>,
) -> (Vec<nm_control::metrics::Figures>, Vec<(&'static str, Vec<nm_control::metrics::Figures>)>) {
    use common::closed_loop::{run_under, Conditions};
    let nominal = run_under(make(), 20.0, &Conditions::NOMINAL);
    let under = Conditions::each().into_iter().map(|(name, c)| (name, run_under(make(), 20.0, &c))).collect();
    (nominal, under)
}

fn print_untold(
    scheme: &str,
    nominal: &[nm_control::metrics::Figures],
    under: &[(&str, Vec<nm_control::metrics::Figures>)],
) {
    for (name, f) in std::iter::once(("nominal", nominal.to_vec())).chain(under.iter().map(|(n, f)| (*n, f.clone()))) {
        for j in 0..2 {
            eprintln!(
                "{scheme} {name:14} joint {}: mse {:.3e} (x{:.2}) saturated {:.4} mean|du| {:.4} worst window {:.4}",
                j + 1,
                f[j].mse,
                f[j].mse / nominal[j].mse,
                f[j].saturated_fraction,
                f[j].mean_abs_du,
                f[j].worst_window_du
            );
        }
    }
}

#[test]
#[ignore = "prints the untold table; run with --ignored --nocapture"]
fn print_the_untold_table() {
    let (n, u) = untold(dnbc_measured_pair);
    print_untold("dnbc", &n, &u);
    let (n, u) = untold(dnbs_pair);
    print_untold("dnbs", &n, &u);
}

/// Per joint: MSE, mean |du| and worst window, measured.
type Measured = [(f64, f64, f64); 2];

/// DNBC untold on the 2-DOF arm with the measured-state law (law =
/// "measured", k1 = 0.9, k2 = 0.8; not shipped in two_dof.toml yet:
/// docs/dnbc.md "Untold"), measured 2026-12 in-process (the same
/// figures as `neuromesh sim` on the launch file with the [plant] keys):
/// per condition and joint, MSE, mean |du| and worst 0.5 s window (over the
/// limit). Each is held to twice its measured value, so a regression of 2x
/// fails; the effort rule is asserted where it holds (all but real_arm's
/// joint 2 window, 17 %: docs/dnbc.md says so).
const DNBC_UNTOLD: [(&str, Measured); 7] = [
    ("nominal", [(4.647e-8, 0.0050, 0.0064), (1.826e-7, 0.0131, 0.0173)]),
    ("delay", [(4.706e-8, 0.0057, 0.0268), (5.407e-7, 0.0138, 0.0858)]),
    ("motor_lag", [(4.665e-8, 0.0050, 0.0067), (1.857e-7, 0.0107, 0.0135)]),
    ("encoder_noise", [(6.716e-8, 0.0154, 0.0180), (4.726e-7, 0.0304, 0.0378)]),
    ("friction_x2", [(7.365e-8, 0.0103, 0.0157), (3.065e-7, 0.0153, 0.0276)]),
    ("ripple", [(4.580e-8, 0.0049, 0.0064), (1.828e-7, 0.0130, 0.0185)]),
    ("real_arm", [(1.050e-7, 0.0256, 0.0453), (1.613e-6, 0.0354, 0.1713)]),
];

#[test]
fn dnbc_untold_of_delay_lag_noise_friction_and_ripple_stays_smooth_on_the_two_dof_arm() {
    let (nominal, under) = untold(dnbc_measured_pair);
    print_untold("dnbc", &nominal, &under);
    let all: Vec<_> = std::iter::once(("nominal", nominal.clone())).chain(under).collect();
    for ((name, f), (want_name, want)) in all.iter().zip(DNBC_UNTOLD) {
        assert_eq!(*name, want_name);
        for j in 0..2 {
            let (f, (mse, du, window)) = (&f[j], want[j]);
            let who = format!("dnbc {name} joint {}", j + 1);
            assert!(f.mse <= 2.0 * mse, "{who}: mse {:e} above 2x the measured {mse:e}", f.mse);
            assert!(f.mean_abs_du <= 2.0 * du, "{who}: mean |du| {} above 2x the measured {du}", f.mean_abs_du);
            assert!(
                f.worst_window_du <= 2.0 * window,
                "{who}: window {} above 2x the measured {window}",
                f.worst_window_du
            );
            // The rule: <= 1 % saturated, mean |du| <= 5 %, within 10x of nominal, window <= 10 % (but one).
            assert!(f.saturated_fraction <= 0.01, "{who}: saturated {}", f.saturated_fraction);
            assert!(f.mean_abs_du <= 0.05, "{who}: mean |du| {}", f.mean_abs_du);
            assert!(f.mse <= 10.0 * nominal[j].mse, "{who}: mse {:e} above 10x nominal {:e}", f.mse, nominal[j].mse);
            if !(*name == "real_arm" && j == 1) {
                assert!(f.worst_window_du <= 0.10, "{who}: worst window {}", f.worst_window_du);
            }
        }
    }
}

#[test]
fn the_dissertations_identifier_law_untold_of_one_period_of_delay_chatters() {
    // Why DNBC's measured-state law measures its errors from the state:
    // the same gains with the identifier's errors (SPEC §4) put joint 2 on
    // its bounds under one period of delay (docs/dnbc.md "Untold").
    use common::closed_loop::{run_under, Conditions};
    let pair = (0..2)
        .map(|j| {
            let c = nm_control::DnbcConfig { law: nm_control::Law::Identifier, ..dnbc_measured_config(j) };
            Box::new(Dnbc::new(c).unwrap()) as Box<dyn JointController>
        })
        .collect();
    let f = run_under(pair, 20.0, &Conditions { delay: true, ..Conditions::NOMINAL });
    eprintln!("identifier law, delay: joint 2 saturated {} mean |du| {}", f[1].saturated_fraction, f[1].mean_abs_du);
    assert!(f[1].saturated_fraction > 0.1 && f[1].mean_abs_du > 0.1, "{:?}", f[1]);
}
