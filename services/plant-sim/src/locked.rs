//! The simulated arm with some joints locked to their reference
//! (`[plant] lock`, issue 19, docs/plant-realism.md): [`nm_dynamics::LockedArm`]
//! as a [`Stage`], its time counted in periods.

use nm_dynamics::{Dynamics, LockedArm};

use crate::Stage;

/// A [`LockedArm`] driven one period per [`Stage::step`], from t = 0.
pub struct LockedPlant<D: Dynamics, P: Fn(usize, f64) -> [f64; 3]> {
    arm: LockedArm<D, P>,
    /// Periods applied so far: the next starts at t = k T.
    k: u64,
}

impl<D: Dynamics, P: Fn(usize, f64) -> [f64; 3]> LockedPlant<D, P> {
    pub fn new(arm: LockedArm<D, P>) -> Self {
        Self { arm, k: 0 }
    }
}

impl<D: Dynamics, P: Fn(usize, f64) -> [f64; 3]> Stage for LockedPlant<D, P> {
    fn measure(&mut self, period: f64, q: &mut [f64], dq: &mut [f64]) {
        self.arm.measure(period, q, dq);
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) {
        q.copy_from_slice(self.arm.q());
        dq.copy_from_slice(self.arm.dq());
    }
    /// The free joints get `u`; the locked joints' entries are ignored.
    fn step(&mut self, u: &[f64], period: f64) -> Result<(), String> {
        // t = k T as the tick computes it, not a running sum.
        let (t0, t1) = (self.k as f64 * period, (self.k + 1) as f64 * period);
        if !self.arm.step(u, t0, t1) {
            return Err(format!("integration failed (u = {u:?}, q = {:?})", self.arm.q()));
        }
        self.k += 1;
        Ok(())
    }
}
