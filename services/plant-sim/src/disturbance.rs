//! Torque disturbances on chosen joints (`[[plant.disturbance]]`, issue 19,
//! docs/plant-realism.md): a [`Stage`] around the integrated model that adds
//! a step, a pulse or band-limited noise to the torque each joint gets, the
//! d(k) of the dissertation's (4.1) made explicit. The controllers never see
//! it: the gateway reports (and records as `u`) the torque it commanded.
//! With no entry none of this is built.

use nm_config::{Disturbance, DisturbanceKind};

use crate::Stage;
use nm_dynamics::Gauss;

/// One entry, in ticks: it acts on the periods `start <= k < end`.
struct Entry {
    joint: usize,
    kind: DisturbanceKind,
    start: u64,
    end: u64,
    magnitude: f64,
    /// Noise: `x(k+1) = a x(k) + b w(k)`, w white N(0, 1); its state and stream.
    a: f64,
    b: f64,
    x: f64,
    gauss: Gauss,
}

/// The first tick k with k T >= t (to 1e-9 of a period, so that a time on
/// the grid such as 5.0 s at T = 2.5 ms is tick 2000 whatever the rounding).
fn first_tick_at(t: f64, period: f64) -> u64 {
    (t / period - 1e-9).ceil().max(0.0) as u64
}

impl Entry {
    fn new(d: &Disturbance, period: f64, seed: u64, index: usize) -> Self {
        let start = first_tick_at(d.at, period);
        let end = d.duration.map_or(u64::MAX, |len| first_tick_at(d.at + len, period));
        // The first-order low-pass of corner f_c sampled at T: a = e^{-2 pi f_c T};
        // b = RMS sqrt(1 - a²) keeps the variance at RMS² (stationary from its start).
        let a = d.bandwidth.map_or(0.0, |f| (-std::f64::consts::TAU * f * period).exp());
        let b = d.magnitude * (1.0 - a * a).sqrt();
        // Each entry its own stream, none the encoder noise's (Gauss(seed)).
        let gauss = Gauss(seed ^ 0xD1B5_4A32_D192_ED03u64.wrapping_mul(index as u64 + 1));
        Self { joint: d.joint - 1, kind: d.kind, start, end, magnitude: d.magnitude, a, b, x: 0.0, gauss }
    }

    /// The torque of period k (N m or N), held over the period.
    fn torque(&mut self, k: u64) -> f64 {
        if k < self.start || k >= self.end {
            return 0.0;
        }
        match self.kind {
            DisturbanceKind::Step | DisturbanceKind::Pulse => self.magnitude,
            DisturbanceKind::Noise => {
                self.x = if k == self.start {
                    self.magnitude * self.gauss.next()
                } else {
                    self.a * self.x + self.b * self.gauss.next()
                };
                self.x
            }
        }
    }
}

/// The plant with disturbance torques added to the torque it is given.
pub struct DisturbedPlant {
    inner: Box<dyn Stage>,
    entries: Vec<Entry>,
    /// Periods applied so far: the next one is period `k`.
    k: u64,
    out: Vec<f64>,
}

impl DisturbedPlant {
    /// `inner` with `n` joints, the launch file's entries (checked: joints
    /// 1..=n), the control period (s) and the `[plant]` seed of the noise.
    pub fn new(inner: Box<dyn Stage>, n: usize, disturbances: &[Disturbance], period: f64, seed: u64) -> Self {
        let entries = disturbances.iter().enumerate().map(|(i, d)| Entry::new(d, period, seed, i)).collect();
        Self { inner, entries, k: 0, out: vec![0.0; n] }
    }
}

impl Stage for DisturbedPlant {
    fn measure(&mut self, period: f64, q: &mut [f64], dq: &mut [f64]) {
        self.inner.measure(period, q, dq);
    }

    fn truth(&self, q: &mut [f64], dq: &mut [f64]) {
        self.inner.truth(q, dq);
    }

    /// `u` plus every entry's torque on its joint during this period.
    fn step(&mut self, u: &[f64], period: f64) -> Result<(), String> {
        self.out.copy_from_slice(u);
        for e in &mut self.entries {
            self.out[e.joint] += e.torque(self.k);
        }
        self.k += 1;
        self.inner.step(&self.out, period)
    }
}
