//! Per-joint performance figures of a run (SPEC §8): tracking MSE and the
//! control-effort figures that tell a usable torque from a chattering one.
//!
//! Accumulated online, one tick at a time, in O(1) memory.

/// Accumulator of one joint's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMetrics {
    /// Torque (or force) limit of the joint.
    pub limit: f64,
    /// Effort figures count only ticks at t >= this (s); SPEC: after the first second.
    pub effort_from: f64,
    ticks: u64,
    sum_e2: f64,
    max_abs_u: f64,
    effort_ticks: u64,
    saturated: u64,
    sum_abs_du: f64,
    sum_u2: f64,
    u_prev: Option<f64>,
}

/// The figures of one joint at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// MSE[e] = (T / t) sum e(k)^2 = mean of e^2 over the ticks (rad² or m²).
    pub mse: f64,
    /// max |u| over the whole run.
    pub max_abs_torque: f64,
    /// Share of effort ticks with |u| at the limit (within 1e-9 relative).
    pub saturated_fraction: f64,
    /// Mean |u(k) - u(k-1)| over the effort ticks, divided by the limit.
    pub mean_abs_du: f64,
    /// Root mean square of u over the effort ticks.
    pub rms_torque: f64,
    /// Ticks counted in the MSE.
    pub ticks: u64,
}

impl JointMetrics {
    /// A fresh accumulator for a joint with the given limit.
    pub fn new(limit: f64, effort_from: f64) -> Self {
        Self {
            limit,
            effort_from,
            ticks: 0,
            sum_e2: 0.0,
            max_abs_u: 0.0,
            effort_ticks: 0,
            saturated: 0,
            sum_abs_du: 0.0,
            sum_u2: 0.0,
            u_prev: None,
        }
    }

    /// Add tick at time t with tracking error e and applied control u.
    pub fn add(&mut self, t: f64, e: f64, u: f64) {
        self.ticks += 1;
        self.sum_e2 += e * e;
        self.max_abs_u = self.max_abs_u.max(u.abs());
        if t >= self.effort_from {
            self.effort_ticks += 1;
            if u.abs() >= self.limit * (1.0 - 1e-9) {
                self.saturated += 1;
            }
            if let Some(p) = self.u_prev {
                self.sum_abs_du += (u - p).abs();
            }
            self.sum_u2 += u * u;
        }
        self.u_prev = Some(u);
    }

    /// The figures so far (NaN where nothing was counted).
    pub fn figures(&self) -> Figures {
        let n = self.effort_ticks as f64;
        Figures {
            mse: self.sum_e2 / self.ticks as f64,
            max_abs_torque: self.max_abs_u,
            saturated_fraction: self.saturated as f64 / n,
            mean_abs_du: self.sum_abs_du / n / self.limit,
            rms_torque: (self.sum_u2 / n).sqrt(),
            ticks: self.ticks,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_of_a_known_sequence() {
        let mut m = JointMetrics::new(10.0, 1.0);
        m.add(0.0, 1.0, 10.0); // before effort window
        m.add(1.0, 1.0, 10.0); // saturated, du = 0
        m.add(2.0, 2.0, -10.0); // saturated, du = 20
        m.add(3.0, 0.0, 0.0); // du = 10
        let f = m.figures();
        assert_eq!(f.mse, (1.0 + 1.0 + 4.0) / 4.0);
        assert_eq!(f.max_abs_torque, 10.0);
        assert!((f.saturated_fraction - 2.0 / 3.0).abs() < 1e-12);
        assert!((f.mean_abs_du - 30.0 / 3.0 / 10.0).abs() < 1e-12);
        assert!((f.rms_torque - (200.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }
}
