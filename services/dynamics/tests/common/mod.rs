//! Helpers shared by the integration tests (not every test uses all of them).
#![allow(dead_code)]

use nm_dynamics::{TwoDofArm, TwoDofParams};

/// Tiny deterministic PRNG (SplitMix64), so tests need no `rand` crate.
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
}

/// `|a - b| <= rel * max(1, |b|)`.
pub fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1.0)
}

pub fn assert_close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(close(a, b, rel), "{what}: got {a:.15e}, expected {b:.15e} (rel tol {rel:e})");
}

pub fn arm() -> TwoDofArm {
    TwoDofArm::new(TwoDofParams::dissertation())
}

pub fn frictionless_arm() -> TwoDofArm {
    TwoDofArm::new(TwoDofParams::dissertation().frictionless())
}
