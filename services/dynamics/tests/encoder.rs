//! Encoder quantization and backward-difference velocity.

mod common;

use common::SplitMix64;
use nm_dynamics::{DifferentiatingEncoder, Encoder, TWO_DOF_ENCODERS};
use std::f64::consts::TAU;

#[test]
fn two_dof_encoder_resolutions() {
    assert_eq!(TWO_DOF_ENCODERS[0].counts_per_rev, 1_024_000.0);
    assert_eq!(TWO_DOF_ENCODERS[1].counts_per_rev, 655_300.0);
    assert!((TWO_DOF_ENCODERS[0].resolution() - TAU / 1_024_000.0).abs() < 1e-20);
}

#[test]
fn quantize_is_within_one_count_below() {
    let mut rng = SplitMix64(0x5eed_0100);
    for enc in TWO_DOF_ENCODERS.iter().chain(&[Encoder { counts_per_rev: 16.0 }]) {
        let r = enc.resolution();
        for _ in 0..2000 {
            let q = rng.uniform(-10.0, 10.0);
            let qm = enc.quantize(q);
            assert!(qm <= q && q < qm + r, "q = {q}, qm = {qm}, r = {r}");
            // On the count grid.
            let k = qm / r;
            assert!((k - k.round()).abs() < 1e-6, "qm = {qm} not a whole count ({k})");
        }
        // Exact multiples map to themselves; just below maps one count down.
        assert_eq!(enc.quantize(3.0 * r), 3.0 * r);
        assert_eq!(enc.quantize(0.0), 0.0);
        assert!(enc.quantize(-1e-12) < 0.0);
    }
    assert!(TWO_DOF_ENCODERS[0].quantize(f64::NAN).is_nan());
}

#[test]
fn differentiated_velocity_of_constant_motion() {
    let period = 2.5e-3;
    for enc in TWO_DOF_ENCODERS {
        let r = enc.resolution();
        for v in [0.37, -1.9, 0.0, 5.0] {
            let mut d = DifferentiatingEncoder::new(enc);
            let q_start = 0.123;
            let (qm, v0) = d.measure(q_start, period);
            assert_eq!(v0, 0.0, "first sample must give velocity 0");
            assert_eq!(qm, enc.quantize(q_start));
            for k in 1..400 {
                let (_, vm) = d.measure(q_start + v * period * k as f64, period);
                assert!((vm - v).abs() <= r / period + 1e-9, "v = {v}, measured {vm} at k = {k}");
            }
            d.reset();
            assert_eq!(d.measure(1.0, period).1, 0.0, "first sample after reset gives 0");
        }
    }
}

#[test]
fn differentiated_velocity_averages_to_true_velocity() {
    // Over many samples the count differences telescope: mean error <= r / (N T).
    let enc = TWO_DOF_ENCODERS[1];
    let (period, v, n) = (2.5e-3, 0.05, 1000);
    let mut d = DifferentiatingEncoder::new(enc);
    d.measure(0.0, period);
    let sum: f64 = (1..=n).map(|k| d.measure(v * period * k as f64, period).1).sum();
    let mean = sum / n as f64;
    assert!((mean - v).abs() <= enc.resolution() / (n as f64 * period) + 1e-12, "mean {mean}");
}
