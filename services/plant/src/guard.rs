//! The rules every plant keeps, in one place: a read before each write, one
//! torque per joint and every one finite, nothing after a stop, and a fault
//! once returned returned again.

use crate::{FaultKind, PlantFault};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// A read is due (at the start, and after each write).
    Unread,
    /// Read: a write is due.
    Read,
    /// Stopped on command: nothing more.
    Stopped,
}

/// A plant's rule keeper. The plant calls [`Guard::read`] and
/// [`Guard::write`] first in its own `read` and `write`; on an Err it stops
/// its motors (when the Err is new: see [`Guard::write`]) and returns it.
#[derive(Debug, Clone)]
pub struct Guard {
    /// The plant as a message names it ("the simulated plant", "ANAT on /dev/ttyUSB0").
    name: String,
    n: usize,
    phase: Phase,
    fault: Option<PlantFault>,
}

impl Guard {
    /// The guard of plant `name` with `n` joints.
    pub fn new(name: impl Into<String>, n: usize) -> Self {
        Self { name: name.into(), n, phase: Phase::Unread, fault: None }
    }

    /// The plant's name, as messages give it.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<&PlantFault> {
        self.fault.as_ref()
    }

    /// Whether the plant has stopped (on command or on a fault).
    pub fn stopped(&self) -> bool {
        self.phase == Phase::Stopped || self.fault.is_some()
    }

    /// Latch `fault` (the first one stays: later calls return it) and return it.
    pub fn fail(&mut self, fault: PlantFault) -> PlantFault {
        self.fault.get_or_insert(fault).clone()
    }

    fn refuse(&mut self, what: &str) -> PlantFault {
        let f = PlantFault::new(0, FaultKind::Protocol, format!("{}: {what}", self.name));
        self.fail(f)
    }

    /// A read may start: Err if a fault is latched, the plant was stopped,
    /// or the last read has had no write yet.
    pub fn read(&mut self) -> Result<(), PlantFault> {
        if let Some(f) = &self.fault {
            return Err(f.clone());
        }
        match self.phase {
            Phase::Unread => {
                self.phase = Phase::Read;
                Ok(())
            }
            Phase::Read => Err(self.refuse("read twice in one period (a write is due)")),
            Phase::Stopped => Err(self.refuse("read after the plant was stopped")),
        }
    }

    /// `u` may be applied: Err if a fault is latched, no read came since
    /// the last write, `u` has the wrong length, or a torque is not finite.
    /// A new Err is latched, and the plant must stop its motors before
    /// returning it.
    pub fn write(&mut self, u: &[f64]) -> Result<(), PlantFault> {
        if let Some(f) = &self.fault {
            return Err(f.clone());
        }
        match self.phase {
            Phase::Read => {}
            Phase::Unread => return Err(self.refuse("torques written before the period's reading")),
            Phase::Stopped => return Err(self.refuse("torques written after the plant was stopped")),
        }
        if u.len() != self.n {
            let what = format!("{} torques written for {} joints", u.len(), self.n);
            return Err(self.refuse(&what));
        }
        if let Some(j) = u.iter().position(|x| !x.is_finite()) {
            let what = format!("{}: joint {}: torque {} refused (not finite); motors stopped", self.name, j + 1, u[j]);
            return Err(self.fail(PlantFault::new(j as u32 + 1, FaultKind::NonFiniteCommand, what)));
        }
        self.phase = Phase::Unread;
        Ok(())
    }

    /// Mark the plant stopped; true the first time (the plant stops its
    /// motors then), false if it already was.
    pub fn stop(&mut self) -> bool {
        let first = self.phase != Phase::Stopped;
        self.phase = Phase::Stopped;
        first
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rules_alternate_reads_and_writes_and_latch_the_first_fault() {
        let mut g = Guard::new("test plant", 2);
        let e = g.write(&[0.0, 0.0]).unwrap_err();
        assert_eq!(e.kind, FaultKind::Protocol);
        assert!(e.message.contains("test plant") && e.message.contains("before"), "{e}");
        assert_eq!(g.read().unwrap_err(), e, "latched");

        let mut g = Guard::new("p", 2);
        g.read().unwrap();
        g.write(&[1.0, 2.0]).unwrap();
        g.read().unwrap();
        assert_eq!(g.read().unwrap_err().kind, FaultKind::Protocol, "read twice");

        let mut g = Guard::new("p", 2);
        g.read().unwrap();
        let e = g.write(&[1.0, f64::NAN]).unwrap_err();
        assert_eq!((e.kind, e.joint), (FaultKind::NonFiniteCommand, 2));
        assert!(g.stopped());

        let mut g = Guard::new("p", 2);
        g.read().unwrap();
        assert_eq!(g.write(&[1.0]).unwrap_err().kind, FaultKind::Protocol);

        let mut g = Guard::new("p", 1);
        assert!(g.stop());
        assert!(!g.stop(), "idempotent");
        assert_eq!(g.read().unwrap_err().kind, FaultKind::Protocol);
    }

    #[test]
    fn every_fault_kind_round_trips_its_code() {
        for code in 1..=10 {
            assert_eq!(FaultKind::from_code(code).code(), code);
        }
        assert_eq!(FaultKind::from_code(99), FaultKind::Other);
    }
}
