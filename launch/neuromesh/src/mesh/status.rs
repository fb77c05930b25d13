//! What the controllers said of their own commands (`command_status`, from
//! plant/state): per joint the ticks whose measurement was rejected or which
//! had no reference window (results.json), and each run of such ticks, its
//! first and its last, as events (events.log, `mesh/events` for the viewer).

use ipc_types::command_status;

/// A run of ticks with one status other than OK began or ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Change {
    /// Joint `joint` (1-based) answered tick `tick` with `status`.
    Began { joint: u32, tick: u64, status: u32 },
    /// That run's last tick was `last`, `ticks` ticks with the status in all
    /// (ticks without a command inside it, under the fallback, not counted);
    /// `open`: the run had not ended when the mesh stopped.
    Ended { joint: u32, status: u32, first: u64, last: u64, ticks: u64, open: bool },
}

/// A joint's current run: its status, first and last tick, length.
#[derive(Debug, Clone, Copy)]
struct Run {
    status: u32,
    first: u64,
    last: u64,
    ticks: u64,
}

/// The statuses of a run, tick by tick.
#[derive(Debug, Default)]
pub struct Statuses {
    runs: Vec<Option<Run>>,
    /// Per joint: ticks answered with MEASUREMENT_REJECTED.
    pub rejected: Vec<u64>,
    /// Per joint: ticks answered with NO_REFERENCE.
    pub no_reference: Vec<u64>,
    changes: Vec<Change>,
}

impl Statuses {
    pub fn new(joints: usize) -> Self {
        Self { runs: vec![None; joints], rejected: vec![0; joints], no_reference: vec![0; joints], changes: vec![] }
    }

    /// Tick `tick`'s statuses, one per joint (a tick without a command,
    /// NO_COMMAND, neither starts nor ends a run).
    pub fn add(&mut self, tick: u64, status: &[u8]) {
        for (j, &s) in status.iter().enumerate().take(self.runs.len()) {
            let s = u32::from(s);
            if s == command_status::NO_COMMAND {
                continue;
            }
            match s {
                command_status::MEASUREMENT_REJECTED => self.rejected[j] += 1,
                command_status::NO_REFERENCE => self.no_reference[j] += 1,
                _ => {}
            }
            let joint = j as u32 + 1;
            match self.runs[j] {
                Some(r) if r.status == s => self.runs[j] = Some(Run { last: tick, ticks: r.ticks + 1, ..r }),
                run => {
                    if let Some(r) = run {
                        self.changes.push(ended(joint, r, false));
                    }
                    self.runs[j] =
                        (s != command_status::OK).then_some(Run { status: s, first: tick, last: tick, ticks: 1 });
                    if s != command_status::OK {
                        self.changes.push(Change::Began { joint, tick, status: s });
                    }
                }
            }
        }
    }

    /// The mesh stopped: every run still going ends (marked open).
    pub fn close(&mut self) {
        for (j, run) in self.runs.iter_mut().enumerate() {
            if let Some(r) = run.take() {
                self.changes.push(ended(j as u32 + 1, r, true));
            }
        }
    }

    /// The changes since the last call, oldest first.
    pub fn take_changes(&mut self) -> std::vec::Drain<'_, Change> {
        self.changes.drain(..)
    }
}

fn ended(joint: u32, r: Run, open: bool) -> Change {
    Change::Ended { joint, status: r.status, first: r.first, last: r.last, ticks: r.ticks, open }
}

impl Change {
    /// The change in words, for events.log.
    pub fn describe(&self) -> String {
        match *self {
            Change::Began { joint, tick, status } => {
                format!("joint {joint}: from tick {tick}, {}", command_status::describe(status))
            }
            Change::Ended { joint, status, first, last, ticks, open } => format!(
                "joint {joint}: {} on {ticks} ticks, {first} to {last}{}",
                match status {
                    command_status::MEASUREMENT_REJECTED => "measurements rejected",
                    command_status::NO_REFERENCE => "no reference window",
                    _ => "unknown status",
                },
                if open { " (still so when the mesh stopped)" } else { "; normal again" }
            ),
        }
    }

    /// The change as a `mesh/events` event (event_kind::CONTROLLER_STATUS).
    pub fn event(&self) -> ipc_types::MeshEvent {
        let kind = ipc_types::event_kind::CONTROLLER_STATUS;
        match *self {
            Change::Began { joint, tick, status } => ipc_types::MeshEvent::new(tick, kind, joint, f64::from(status)),
            Change::Ended { joint, status, last, ticks, .. } => ipc_types::MeshEvent {
                detail: ticks as u32,
                ..ipc_types::MeshEvent::new(last, kind, joint, f64::from(status))
            },
        }
    }

    /// Plant tick of the change (its first tick, or its last).
    pub fn tick(&self) -> u64 {
        match *self {
            Change::Began { tick, .. } => tick,
            Change::Ended { last, .. } => last,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::command_status::{MEASUREMENT_REJECTED as R, NO_COMMAND as X, NO_REFERENCE as N, OK};

    #[test]
    fn runs_of_a_status_are_counted_and_reported_at_their_first_and_last_tick() {
        let mut s = Statuses::new(2);
        // Joint 1: OK, rejected x2, a tick without a command inside the run, rejected, OK; joint 2: no reference at the end.
        let ticks = [[OK, OK], [R, OK], [R, OK], [X, OK], [R, OK], [OK, N], [OK, N]];
        let mut seen = vec![];
        for (k, t) in ticks.iter().enumerate() {
            s.add(k as u64, &t.map(|x| x as u8));
            seen.extend(s.take_changes());
        }
        s.close();
        seen.extend(s.take_changes());
        assert_eq!(s.rejected, [3, 0]);
        assert_eq!(s.no_reference, [0, 2]);
        assert_eq!(
            seen,
            [
                Change::Began { joint: 1, tick: 1, status: R },
                Change::Ended { joint: 1, status: R, first: 1, last: 4, ticks: 3, open: false },
                Change::Began { joint: 2, tick: 5, status: N },
                Change::Ended { joint: 2, status: N, first: 5, last: 6, ticks: 2, open: true },
            ]
        );
        assert_eq!(seen[1].event().detail, 3);
        assert_eq!(seen[1].event().tick, 4);
        assert!(seen[1].describe().contains("measurements rejected on 3 ticks, 1 to 4"), "{}", seen[1].describe());
    }

    #[test]
    fn a_change_of_status_ends_one_run_and_begins_the_next() {
        let mut s = Statuses::new(1);
        for (k, st) in [R, N, OK].into_iter().enumerate() {
            s.add(k as u64, &[st as u8]);
        }
        let seen: Vec<Change> = s.take_changes().collect();
        assert_eq!(seen.len(), 4, "{seen:?}");
        assert!(matches!(seen[1], Change::Ended { status: R, ticks: 1, .. }));
        assert!(matches!(seen[2], Change::Began { status: N, tick: 1, .. }));
        assert!(matches!(seen[3], Change::Ended { status: N, ticks: 1, open: false, .. }));
    }
}
