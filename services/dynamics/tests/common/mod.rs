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

pub mod robots;

use serde_json::Value;

/// One Pinocchio case: `tau = RNEA(q, dq, ddq)`, `M = CRBA(q)`, `g = g(q)`.
pub struct Case {
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
    pub ddq: Vec<f64>,
    pub tau: Vec<f64>,
    /// Row-major n*n.
    pub m: Vec<f64>,
    pub g: Vec<f64>,
}

fn numbers(v: &Value, n: usize, what: &str) -> Vec<f64> {
    let a = v.as_array().unwrap_or_else(|| panic!("fixture: {what} is not an array"));
    assert_eq!(a.len(), n, "fixture: {what} has {} entries, expected {n}", a.len());
    a.iter().map(|x| x.as_f64().unwrap_or_else(|| panic!("fixture: {what} not a number"))).collect()
}

/// Parses a fixture array of `n`-joint cases (see `tests/data/README.md`).
pub fn load_cases(json: &str, n: usize) -> Vec<Case> {
    let cases: Value = serde_json::from_str(json).expect("fixture parses");
    let cases = cases.as_array().expect("fixture is an array");
    cases
        .iter()
        .map(|c| {
            let rows = c["M"].as_array().expect("fixture: M rows");
            assert_eq!(rows.len(), n, "fixture: M has {} rows", rows.len());
            Case {
                q: numbers(&c["q"], n, "q"),
                dq: numbers(&c["dq"], n, "dq"),
                ddq: numbers(&c["ddq"], n, "ddq"),
                tau: numbers(&c["tau"], n, "tau"),
                m: rows.iter().flat_map(|r| numbers(r, n, "M row")).collect(),
                g: numbers(&c["g"], n, "g"),
            }
        })
        .collect()
}

/// A random state `(q, dq, ddq)` of `n` joints, uniform in +-`range` each.
pub fn random_state(rng: &mut SplitMix64, n: usize, range: [f64; 3]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut draw = |r: f64| (0..n).map(|_| rng.uniform(-r, r)).collect::<Vec<f64>>();
    let q = draw(range[0]);
    let dq = draw(range[1]);
    let ddq = draw(range[2]);
    (q, dq, ddq)
}
