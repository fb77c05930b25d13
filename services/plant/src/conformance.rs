//! The conformance suite every plant must pass (as iceoryx2 runs one generic
//! suite over every implementation of a concept): each plant's crate calls
//! [`check`] from a test with a [`Subject`] that makes its plants.
//!
//! What it holds a plant to:
//! * it reads before it writes (a write first is refused; the first read is
//!   the arm's state, finite, one value per joint);
//! * it refuses a non-finite torque (a fault naming the joint, the plant
//!   stopped, nothing applied);
//! * it stops on command (idempotent; afterwards reads and writes refused);
//! * it reports a fault instead of panicking, and keeps reporting it;
//! * it keeps its period: each reading's time is one period on (the
//!   caller's pace), or whole periods on (its own clock's, most of them one).

use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::{FaultKind, Pacing, Plant, Readings};

/// What the suite needs of a plant's test.
pub trait Subject {
    type P: Plant;
    /// A new plant, at rest where it starts. The suite holds one plant at
    /// a time: the last one made has been dropped (an outside plant's
    /// services are shared by every plant of its mesh).
    fn make(&mut self) -> Self::P;
    /// Make `plant` fail as it can in use (a simulator: a torque that blows
    /// up its integration, written through `plant`; a link: its device
    /// gone; an outside plant: its process killed). The suite then keeps
    /// reading and writing `hold` torques until the fault comes back.
    fn break_it(&mut self, plant: &mut Self::P);
    /// Torques that keep the plant near where it starts for a few hundred
    /// periods (zero for most).
    fn hold(&self, n: usize) -> Vec<f64> {
        vec![0.0; n]
    }
}

/// Periods the fault check waits for a broken plant to say so.
pub const FAULT_WITHIN: usize = 500;

/// One check of the suite: Err says what the plant did wrong.
type Check<S> = fn(&mut S) -> Result<(), String>;

/// Run every check on plants from `s`; panics listing every check that failed.
pub fn check<S: Subject>(s: &mut S) {
    let checks: [(&str, Check<S>); 5] = [
        ("reads before it writes", reads_before_it_writes),
        ("refuses a non-finite torque", refuses_a_non_finite_torque),
        ("stops on command", stops_on_command),
        ("reports a fault instead of panicking", reports_a_fault),
        ("keeps its period", keeps_its_period),
    ];
    let mut failed = vec![];
    for (name, f) in checks {
        match catch_unwind(AssertUnwindSafe(|| f(s))) {
            Ok(Ok(())) => {}
            Ok(Err(why)) => failed.push(format!("{name}: {why}")),
            Err(p) => failed.push(format!("{name}: panicked ({})", panic_text(&p))),
        }
    }
    assert!(failed.is_empty(), "plant conformance failed:\n  {}", failed.join("\n  "));
}

fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
}

fn reads_before_it_writes<S: Subject>(s: &mut S) -> Result<(), String> {
    // One plant at a time: an outside plant's services are the mesh's.
    {
        let mut p = s.make();
        let n = p.joints();
        match p.write(&s.hold(n)) {
            Err(f) if f.kind == FaultKind::Protocol => {}
            Err(f) => return Err(format!("a write before any read failed as {:?}, not Protocol: {f}", f.kind)),
            Ok(()) => return Err("a write before any read was taken".into()),
        }
    }
    let mut p = s.make();
    let n = p.joints();
    let mut r = Readings::new(n);
    p.read(&mut r).map_err(|f| format!("first read: {f}"))?;
    if r.q.iter().any(|q| !q.is_finite()) {
        return Err(format!("the first reading is not finite: q = {:?}", r.q));
    }
    p.write(&s.hold(n)).map_err(|f| format!("the first write after a read: {f}"))?;
    match p.write(&s.hold(n)) {
        Err(f) if f.kind == FaultKind::Protocol => Ok(()),
        Err(f) => Err(format!("a second write without a read failed as {:?}, not Protocol: {f}", f.kind)),
        Ok(()) => Err("a second write without a read between was taken".into()),
    }
}

fn refuses_a_non_finite_torque<S: Subject>(s: &mut S) -> Result<(), String> {
    let mut p = s.make();
    let n = p.joints();
    let mut r = Readings::new(n);
    p.read(&mut r).map_err(|f| format!("read: {f}"))?;
    let mut u = s.hold(n);
    let j = n - 1;
    u[j] = f64::NAN;
    match p.write(&u) {
        Err(f) if f.kind == FaultKind::NonFiniteCommand && f.joint as usize == j + 1 => {}
        Err(f) => {
            return Err(format!("a NaN torque on joint {} failed as {:?} on joint {}: {f}", j + 1, f.kind, f.joint))
        }
        Ok(()) => return Err(format!("a NaN torque on joint {} was taken", j + 1)),
    }
    if p.read(&mut r).is_ok() {
        return Err("the plant read on after refusing a non-finite torque (it must stop)".into());
    }
    Ok(())
}

fn stops_on_command<S: Subject>(s: &mut S) -> Result<(), String> {
    let mut p = s.make();
    let n = p.joints();
    let mut r = Readings::new(n);
    for k in 0..3 {
        p.read(&mut r).map_err(|f| format!("read {k}: {f}"))?;
        p.write(&s.hold(n)).map_err(|f| format!("write {k}: {f}"))?;
    }
    p.stop().map_err(|f| format!("stop: {f}"))?;
    p.stop().map_err(|f| format!("a second stop: {f}"))?;
    if p.read(&mut r).is_ok() {
        return Err("read after stop was taken".into());
    }
    if p.write(&s.hold(n)).is_ok() {
        return Err("write after stop was taken".into());
    }
    Ok(())
}

fn reports_a_fault<S: Subject>(s: &mut S) -> Result<(), String> {
    let mut p = s.make();
    let n = p.joints();
    let mut r = Readings::new(n);
    for k in 0..5 {
        p.read(&mut r).map_err(|f| format!("read {k}: {f}"))?;
        p.write(&s.hold(n)).map_err(|f| format!("write {k}: {f}"))?;
    }
    s.break_it(&mut p);
    let mut fault = None;
    for _ in 0..FAULT_WITHIN {
        let step = p.read(&mut r).and_then(|()| p.write(&s.hold(n)));
        if let Err(f) = step {
            fault = Some(f);
            break;
        }
    }
    let Some(f) = fault else {
        return Err(format!("broken, the plant ran {FAULT_WITHIN} more periods without a fault"));
    };
    if f.message.is_empty() {
        return Err(format!("the fault ({:?}) has no message", f.kind));
    }
    match p.read(&mut r) {
        Ok(()) => Err(format!("after the fault ({f}) the plant read on")),
        Err(again) if again.kind == f.kind => {
            let _ = p.stop();
            Ok(())
        }
        Err(again) => Err(format!("the fault was {:?} ({f}), then {:?} ({again}): not latched", f.kind, again.kind)),
    }
}

fn keeps_its_period<S: Subject>(s: &mut S) -> Result<(), String> {
    let mut p = s.make();
    let (n, period) = (p.joints(), p.period());
    if !(period > 0.0 && period.is_finite()) {
        return Err(format!("period {period} s"));
    }
    let mut r = Readings::new(n);
    let mut times = vec![];
    for k in 0..200 {
        p.read(&mut r).map_err(|f| format!("read {k}: {f}"))?;
        times.push(r.time);
        p.write(&s.hold(n)).map_err(|f| format!("write {k}: {f}"))?;
    }
    let _ = p.stop();
    let steps: Vec<f64> = times.windows(2).map(|w| (w[1] - w[0]) / period).collect();
    match p.pacing() {
        Pacing::Caller => match steps.iter().position(|&x| (x - 1.0).abs() > 1e-6) {
            Some(i) => Err(format!("reading {} came {} periods after the one before (want 1)", i + 1, steps[i])),
            None => Ok(()),
        },
        Pacing::Plant => {
            if let Some(i) = steps.iter().position(|&x| x < 0.5 || (x - x.round()).abs() > 1e-6) {
                return Err(format!(
                    "reading {} came {} periods after the one before (want a whole number >= 1)",
                    i + 1,
                    steps[i]
                ));
            }
            let ones = steps.iter().filter(|&&x| x.round() == 1.0).count();
            if 2 * ones < steps.len() {
                return Err(format!("only {ones} of {} readings came one period after the one before", steps.len()));
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PlantFault, Readings};

    /// A plant that keeps none of the rules: it takes any torque at any
    /// time, never stops, and panics when broken.
    struct Lax {
        broken: bool,
        k: u64,
    }

    impl Plant for Lax {
        fn joints(&self) -> usize {
            2
        }
        fn period(&self) -> f64 {
            0.001
        }
        fn pacing(&self) -> Pacing {
            Pacing::Caller
        }
        fn read(&mut self, r: &mut Readings) -> Result<(), PlantFault> {
            assert!(!self.broken, "lax plant: broken");
            r.q.fill(0.0);
            r.time = (self.k / 2) as f64 * 0.001;
            self.k += 1;
            Ok(())
        }
        fn truth(&self, _q: &mut [f64], _dq: &mut [f64]) -> bool {
            true
        }
        fn write(&mut self, _u: &[f64]) -> Result<(), PlantFault> {
            Ok(())
        }
        fn stop(&mut self) -> Result<(), PlantFault> {
            Ok(())
        }
    }

    struct LaxSubject;

    impl Subject for LaxSubject {
        type P = Lax;
        fn make(&mut self) -> Lax {
            Lax { broken: false, k: 0 }
        }
        fn break_it(&mut self, p: &mut Lax) {
            p.broken = true;
        }
    }

    #[test]
    fn the_suite_names_every_rule_a_lax_plant_breaks() {
        let failed = catch_unwind(|| check(&mut LaxSubject)).unwrap_err();
        let text = panic_text(&failed);
        for rule in ["reads before it writes", "non-finite", "stops on command", "panicking", "keeps its period"] {
            assert!(text.contains(rule), "the suite did not flag {rule:?}:\n{text}");
        }
    }
}
