//! The runs themselves: each a launch file in this process (`neuromesh
//! sim`'s loop, `run_in_process`), counted, and spread over the machine's
//! cores by [`par_map`] (every run is deterministic, so the threads change
//! the time a comparison takes, not its figures); what a run gave, and the
//! effort rule it is judged by.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use nm_config::Launch;

use crate::mesh::record::JointResult;
use crate::tools::sim::run_in_process;

/// What a run gave: its joints' figures, or why it stopped before its end
/// (e.g. a joint across its position limit, `[supervise] on_limit`).
#[derive(Debug, Clone)]
pub(super) struct Outcome {
    /// Empty if it stopped.
    pub joints: Vec<JointResult>,
    pub stopped: Option<String>,
}

impl Outcome {
    /// Ran to its end, inside the effort rule on every joint.
    pub(super) fn inside(&self) -> bool {
        self.stopped.is_none() && within_effort_rule(&self.joints)
    }
}

/// The SPEC §8 effort rule on every joint (after the first second), and
/// the windowed rule: the worst 0.5 s at most 10 % mean |du| (a run too
/// short for a whole window has none to fail).
pub(super) fn within_effort_rule(joints: &[JointResult]) -> bool {
    joints.iter().all(|j| {
        j.saturated_fraction <= 0.01
            && j.mean_abs_du <= 0.05
            && (j.worst_window_du.is_nan() || j.worst_window_du <= 0.10)
    })
}

/// Geometric mean of the joints' MSE, as a log: what the PID sweep minimizes.
pub(super) fn mean_log_mse(joints: &[JointResult]) -> f64 {
    joints.iter().map(|j| j.mse.max(1e-300).ln()).sum::<f64>() / joints.len() as f64
}

/// Runs launch files and counts them.
#[derive(Debug, Default)]
pub(super) struct Runner {
    runs: AtomicUsize,
    stopped: AtomicUsize,
}

impl Runner {
    /// Run `launch` with its results, run.json and series in `dir`. A run
    /// that fails is an outcome (the row says why), not the comparison's end.
    pub(super) fn run(&self, launch: &Launch, dir: &Path) -> Outcome {
        self.runs.fetch_add(1, Ordering::Relaxed);
        match run_in_process(launch, dir, false) {
            Ok((joints, _)) => Outcome { joints, stopped: None },
            Err(e) => {
                self.stopped.fetch_add(1, Ordering::Relaxed);
                Outcome { joints: vec![], stopped: Some(format!("{e:#}")) }
            }
        }
    }

    /// How many runs so far, and how many of them stopped before their end.
    pub(super) fn runs(&self) -> (usize, usize) {
        (self.runs.load(Ordering::Relaxed), self.stopped.load(Ordering::Relaxed))
    }
}

/// How many runs at once: the cores this process may use.
pub(super) fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

/// `f` over `items` on up to `threads` threads, the results in the items'
/// order; the first error stops the others taking new items and is returned.
pub(super) fn par_map<T: Sync, R: Send>(
    threads: usize,
    items: &[T],
    f: impl Fn(&T) -> anyhow::Result<R> + Sync,
) -> anyhow::Result<Vec<R>> {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let slots: Vec<Mutex<Option<anyhow::Result<R>>>> = items.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= items.len() || failed.load(Ordering::Relaxed) {
                    break;
                }
                let r = f(&items[i]);
                if r.is_err() {
                    failed.store(true, Ordering::Relaxed);
                }
                *slots[i].lock().expect("no thread panics holding a slot") = Some(r);
            });
        }
    });
    let mut out = Vec::with_capacity(items.len());
    for slot in slots {
        match slot.into_inner().expect("no thread panics holding a slot") {
            Some(r) => out.push(r?),
            // Not taken: an earlier item failed, and its error comes first.
            None => continue,
        }
    }
    anyhow::ensure!(out.len() == items.len(), "a run failed");
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn par_map_keeps_the_order_and_returns_an_error() {
        let items: Vec<u32> = (0..50).collect();
        let doubled = super::par_map(3, &items, |i| Ok(2 * i)).unwrap();
        assert_eq!(doubled, items.iter().map(|i| 2 * i).collect::<Vec<_>>());
        let e = super::par_map(2, &items, |&i| if i == 7 { anyhow::bail!("item 7") } else { Ok(i) }).unwrap_err();
        assert!(e.to_string().contains("item 7"), "{e}");
    }
}
