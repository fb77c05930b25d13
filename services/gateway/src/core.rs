//! The gateway's testable step, no IPC: which torque each joint gets this tick
//! (its controller's, or its fallback), the actuator limit, the plant.

use nm_config::Fallback;
use nm_dynamics::{ArmSimulator, Dynamics};

/// A plant the gateway drives: read sensors, apply torques for one period.
pub trait Plant {
    /// Number of joints.
    fn joints(&self) -> usize;
    /// Sensor readings now (call once per period: velocity is differentiated).
    fn read(&mut self, period: f64, q: &mut [f64], dq: &mut [f64]);
    /// The true state where known (simulation), else the last measurement.
    fn truth(&self, q: &mut [f64], dq: &mut [f64]);
    /// Apply `u` (zero-order hold) for one period. Err on integration failure.
    fn apply(&mut self, u: &[f64], period: f64) -> Result<(), String>;
}

impl<D: Dynamics> Plant for ArmSimulator<D> {
    fn joints(&self) -> usize {
        self.model.dof()
    }
    fn read(&mut self, period: f64, q: &mut [f64], dq: &mut [f64]) {
        self.measure(period, q, dq);
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) {
        q.copy_from_slice(self.q());
        dq.copy_from_slice(self.dq());
    }
    fn apply(&mut self, u: &[f64], period: f64) -> Result<(), String> {
        if self.step(u, period) {
            Ok(())
        } else {
            Err(format!("plant integration failed (u = {u:?}, q = {:?})", self.q()))
        }
    }
}

/// Per-joint command selection with fallback and limits.
#[derive(Debug, Clone)]
pub struct CommandMixer {
    limits: Vec<f64>,
    fallback: Vec<Fallback>,
    last: Vec<f64>,
    misses: Vec<u32>,
}

impl CommandMixer {
    pub fn new(limits: &[f64], fallback: &[Fallback]) -> Self {
        Self {
            limits: limits.to_vec(),
            fallback: fallback.to_vec(),
            last: vec![0.0; limits.len()],
            misses: vec![0; limits.len()],
        }
    }

    /// The torque joint `j` gets: its command clamped to the actuator limit, or,
    /// when `command` is None (deadline missed) or not finite, its fallback:
    /// `Hold` repeats the last applied torque, `Zero` applies none. A fallback
    /// counts as a miss. Returns (torque, used_fallback).
    pub fn select(&mut self, j: usize, command: Option<f64>) -> (f64, bool) {
        let (u, fell_back) = match command.filter(|u| u.is_finite()) {
            Some(u) => (u.clamp(-self.limits[j], self.limits[j]), false),
            None => {
                self.misses[j] += 1;
                let u = match self.fallback[j] {
                    Fallback::Hold => self.last[j],
                    Fallback::Zero => 0.0,
                };
                (u, true)
            }
        };
        self.last[j] = u;
        (u, fell_back)
    }

    /// Misses of joint `j` so far.
    pub fn misses(&self, j: usize) -> u32 {
        self.misses[j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_limited_and_misses_fall_back() {
        let mut m = CommandMixer::new(&[10.0, 1.0], &[Fallback::Hold, Fallback::Zero]);
        assert_eq!(m.select(0, Some(20.0)), (10.0, false));
        assert_eq!(m.select(0, None), (10.0, true));
        assert_eq!(m.select(0, Some(f64::NAN)), (10.0, true));
        assert_eq!(m.misses(0), 2);
        assert_eq!(m.select(1, Some(-0.5)), (-0.5, false));
        assert_eq!(m.select(1, None), (0.0, true));
        assert_eq!(m.misses(1), 1);
    }
}
