//! The scheduling knobs a case runs with (`[run]` keys: priority,
//! placement, memory locking, busy-polling), the sets measured, and the
//! guard that gives this process a case's knobs for the case only.

use anyhow::Context;

use nm_config::Placement;

/// The scheduling knobs a case runs with (`[run]` keys of the launch file).
#[derive(Debug, Clone, Copy)]
pub struct Knobs {
    pub name: &'static str,
    /// SCHED_FIFO priority in realtime mode (0: normal scheduling).
    pub rt_priority: u32,
    /// Where the control processes run (`run.placement`).
    pub placement: Placement,
    pub mlockall: bool,
    /// The gateway busy-polls this long for commands before sleeping.
    pub spin_us: f64,
}

/// What the shipped launch files run with.
pub const DEFAULT_KNOBS: Knobs =
    Knobs { name: "default", rt_priority: 20, placement: Placement::ControlCpu, mlockall: false, spin_us: 0.0 };

/// Each knob alone against the default, and the two that change the most together.
pub(super) const KNOB_SETS: [Knobs; 6] = [
    DEFAULT_KNOBS,
    Knobs { name: "normal-sched", rt_priority: 0, ..DEFAULT_KNOBS },
    Knobs { name: "spread", placement: Placement::Spread, ..DEFAULT_KNOBS },
    Knobs { name: "spread+normal-sched", rt_priority: 0, placement: Placement::Spread, ..DEFAULT_KNOBS },
    Knobs { name: "mlockall", mlockall: true, ..DEFAULT_KNOBS },
    Knobs { name: "spin-100us", spin_us: 100.0, ..DEFAULT_KNOBS },
];

/// The knobs with the other placement, for the lockstep table's second column.
pub(super) const SPREAD: Knobs = KNOB_SETS[2];

impl Knobs {
    /// The control CPUs this placement gives on this machine (empty:
    /// unpinned): the mesh, the floors and the UDS baseline all use them.
    pub(super) fn cpus(&self) -> Vec<usize> {
        self.placement.control_cpus(&nm_runtime::allowed_cpus().unwrap_or_default())
    }

    pub(super) fn apply_to(&self, l: &mut nm_config::Launch) {
        l.run.rt_priority = self.rt_priority;
        l.run.placement = self.placement;
        l.run.affinity = self.cpus();
        l.run.mlockall = self.mlockall;
        l.run.spin_us = self.spin_us;
    }
}

/// This process's scheduling class, CPUs and memory locking, restored on drop
/// (a case that changes them for itself must not leak them into the next).
pub(super) struct SchedGuard(nm_runtime::SchedState);

impl SchedGuard {
    /// Save this process's state, then pin it to `cpus` for the case.
    pub(super) fn pin(cpus: &[usize]) -> anyhow::Result<Self> {
        let saved = Self(nm_runtime::SchedState::save().context("cannot save the scheduling state")?);
        nm_runtime::set_affinity(cpus).map_err(anyhow::Error::msg)?;
        Ok(saved)
    }
}

impl Drop for SchedGuard {
    fn drop(&mut self) {
        let _ = self.0.restore();
        let _ = nm_runtime::unlock_memory();
    }
}
