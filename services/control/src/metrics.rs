//! Per-joint performance figures of a run (SPEC §8): tracking MSE and the
//! control-effort figures that tell a usable torque from a chattering one —
//! over the run, and over its worst half second (a gearbox feels a burst,
//! not the run's mean).
//!
//! Accumulated online, one tick at a time, in O(1) memory.

/// The windowed effort rule's window, s: the worst [`WINDOW`] of the run
/// after `effort_from` must keep mean |du| within 10 % of the limit.
pub const WINDOW: f64 = 0.5;

/// Blocks per window: the window slides a block (50 ms) at a time.
const BLOCKS: usize = 10;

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
    /// The sliding window: |du| summed per block of WINDOW / BLOCKS s
    /// (its sum and ticks), the last BLOCKS complete blocks in a ring.
    block: i64,
    block_sum: f64,
    block_ticks: u64,
    ring: [(f64, u64); BLOCKS],
    blocks_done: usize,
    worst: f64,
    worst_at: f64,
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
    /// The worst [`WINDOW`] (sliding by 50 ms) after `effort_from`: its
    /// mean |u(k) - u(k-1)| over the limit (NaN: no whole window).
    pub worst_window_du: f64,
    /// When that window starts, s (NaN: none).
    pub worst_window_at: f64,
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
            block: -1,
            block_sum: 0.0,
            block_ticks: 0,
            ring: [(0.0, 0); BLOCKS],
            blocks_done: 0,
            worst: f64::NAN,
            worst_at: f64::NAN,
        }
    }

    /// Account |du| at effort time t to its block; a block that ends
    /// completes a window with the blocks before it.
    fn add_window(&mut self, t: f64, abs_du: f64) {
        let len = WINDOW / BLOCKS as f64;
        let b = ((t - self.effort_from) / len + 1e-9).floor() as i64;
        if b != self.block {
            if self.block >= 0 {
                self.close_block(len);
            }
            self.block = b;
        }
        self.block_sum += abs_du;
        self.block_ticks += 1;
    }

    fn close_block(&mut self, len: f64) {
        self.ring[self.blocks_done % BLOCKS] = (self.block_sum, self.block_ticks);
        self.blocks_done += 1;
        (self.block_sum, self.block_ticks) = (0.0, 0);
        if self.blocks_done >= BLOCKS {
            let (sum, ticks) = self.ring.iter().fold((0.0, 0), |(s, n), &(bs, bn)| (s + bs, n + bn));
            let mean = sum / ticks.max(1) as f64 / self.limit;
            if !(mean <= self.worst) {
                self.worst = mean;
                self.worst_at = self.effort_from + (self.block + 1 - BLOCKS as i64) as f64 * len;
            }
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
                self.add_window(t, (u - p).abs());
            }
            self.sum_u2 += u * u;
        }
        self.u_prev = Some(u);
    }

    /// The figures so far (NaN where nothing was counted).
    pub fn figures(&self) -> Figures {
        let n = self.effort_ticks as f64;
        // The block in progress counts if it is whole: as many ticks as the
        // block before it (the run ended on its last tick).
        let mut done = *self;
        if done.blocks_done > 0 && done.block_ticks >= done.ring[(done.blocks_done - 1) % BLOCKS].1 {
            done.close_block(WINDOW / BLOCKS as f64);
        }
        Figures {
            mse: self.sum_e2 / self.ticks as f64,
            max_abs_torque: self.max_abs_u,
            saturated_fraction: self.saturated as f64 / n,
            mean_abs_du: self.sum_abs_du / n / self.limit,
            rms_torque: (self.sum_u2 / n).sqrt(),
            worst_window_du: done.worst,
            worst_window_at: done.worst_at,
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
        assert!(f.worst_window_du.is_nan(), "no whole window in 3 s of 1 s ticks? {}", f.worst_window_du);
    }

    #[test]
    fn the_worst_window_finds_a_burst_the_run_mean_hides() {
        // 10 s at T = 1 ms, smooth, with a 0.3 s burst of +-1 steps (10 % of
        // the limit each tick) from t = 6.2 s.
        let (t_step, limit) = (0.001, 10.0);
        let mut m = JointMetrics::new(limit, 1.0);
        for k in 0..10_000 {
            let t = k as f64 * t_step;
            let burst = (6.2..6.5).contains(&(t + 1e-9));
            let u = if burst {
                if k % 2 == 0 {
                    1.0
                } else {
                    0.0
                }
            } else {
                0.0
            };
            m.add(t, 0.0, u);
        }
        let f = m.figures();
        // The run: 300 steps of 1 over 9,000 ticks, /10.
        assert!((f.mean_abs_du - 300.0 / 9000.0 / limit).abs() < 1e-4, "{}", f.mean_abs_du);
        // The worst 0.5 s holds the whole burst: 300 of ~500 ticks at 1, /10.
        assert!((f.worst_window_du - 300.0 / 500.0 / limit).abs() < 2e-3, "{}", f.worst_window_du);
        assert!((6.0..=6.2).contains(&f.worst_window_at), "starts at {}", f.worst_window_at);
    }
}
