//! Incremental encoders and velocity by numerical differentiation.

use std::f64::consts::TAU;

/// Incremental encoder: position quantized to `counts_per_rev` counts per
/// revolution, floored to the count below (like a counter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encoder {
    /// Counts per revolution (> 0).
    pub counts_per_rev: f64,
}

/// Encoders of the 2-DOF arm (SPEC §6): 1,024,000 and 655,300 counts/rev.
pub const TWO_DOF_ENCODERS: [Encoder; 2] =
    [Encoder { counts_per_rev: 1_024_000.0 }, Encoder { counts_per_rev: 655_300.0 }];

impl Encoder {
    /// An encoder of the given resolution (rad or m per count; for a prismatic
    /// joint the "revolution" is 2 pi metres), or an exact reading for `None`
    /// (counts_per_rev = +inf: [`quantize`](Encoder::quantize) passes q through).
    pub fn with_resolution(resolution: Option<f64>) -> Self {
        match resolution {
            Some(r) => Self { counts_per_rev: TAU / r },
            None => Self { counts_per_rev: f64::INFINITY },
        }
    }

    /// Resolution `r = 2 pi / counts_per_rev` (rad per count).
    pub fn resolution(&self) -> f64 {
        TAU / self.counts_per_rev
    }

    /// Quantized position `qm = floor(q / r) r` (rad), `r` = [`resolution`]
    /// (q itself for an exact encoder, counts_per_rev = +inf),
    /// corrected for rounding so that `qm <= q < qm + r` holds in floating
    /// point. Returns NaN if `q` is not finite or `counts_per_rev` is not
    /// finite and positive.
    ///
    /// [`resolution`]: Encoder::resolution
    pub fn quantize(&self, q: f64) -> f64 {
        if self.counts_per_rev == f64::INFINITY {
            return if q.is_finite() { q } else { f64::NAN };
        }
        let r = self.resolution();
        if !(q.is_finite() && r.is_finite() && r > 0.0) {
            return f64::NAN;
        }
        let mut k = (q / r).floor();
        if k * r > q {
            k -= 1.0;
        } else if (k + 1.0) * r <= q {
            k += 1.0;
        }
        k * r
    }
}

/// Velocity by backward difference of successive quantized positions, as on
/// the real arm: `v(k) = (qm(k) - qm(k-1)) / T`; 0 on the first sample.
#[derive(Clone, Copy, Debug)]
pub struct DifferentiatingEncoder {
    pub encoder: Encoder,
    last: Option<f64>,
}

impl DifferentiatingEncoder {
    /// A differentiator with no previous sample.
    pub fn new(encoder: Encoder) -> Self {
        Self { encoder, last: None }
    }

    /// Samples the true position `q_true` (rad) with sample period `period`
    /// (s, the time since the previous call) and returns
    /// `(qm(k), (qm(k) - qm(k-1)) / period)` (rad, rad/s). The velocity is 0
    /// on the first sample after [`new`](Self::new)/[`reset`](Self::reset),
    /// and also when `period` is not finite and positive (the sample is still
    /// stored).
    pub fn measure(&mut self, q_true: f64, period: f64) -> (f64, f64) {
        let qm = self.encoder.quantize(q_true);
        let v = match self.last {
            Some(prev) if period.is_finite() && period > 0.0 => (qm - prev) / period,
            _ => 0.0,
        };
        self.last = Some(qm);
        (qm, v)
    }

    /// Forgets the previous sample (the next velocity is 0).
    pub fn reset(&mut self) {
        self.last = None;
    }
}
