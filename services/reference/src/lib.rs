//! The reference generator: publishes every joint's desired-position window
//! [`REFERENCE_LEAD`] ticks ahead of the plant, so it is never a hop on the
//! per-tick critical path. It follows the plant's progress on `plant/tick`
//! and tops the windows up in chunks, waking the controllers once per chunk.

#![forbid(unsafe_code)]

use anyhow::Context;
use ipc_types::iceoryx2::port::update_connections::UpdateConnections;
use ipc_types::iceoryx2::port::{notifier::Notifier, publisher::Publisher};
use ipc_types::mesh::{Ipc, REFERENCE_LEAD};
use ipc_types::{process_kind, Mesh, ReferenceWindow};
use nm_runtime::{stop_requested, MeshArgs};
use nm_trajectory::Trajectory;

mod motion;
pub use motion::{followed, hold_duration, motion_file, read_edits};

/// Arguments of `neuromesh reference` (started by `neuromesh run`).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub mesh: MeshArgs,
    /// Joining a running mesh (a restart): start from the plant's current tick, not 0.
    #[arg(long)]
    pub resume: bool,
}

struct JointOut {
    publisher: Publisher<Ipc, ReferenceWindow, ()>,
    wake: Notifier<Ipc>,
}

/// Run until the last tick's window is out and a stop signal arrives.
pub fn run(args: &Args) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity("nm-reference");
    let launch = args.mesh.load()?;
    let mut tr = launch.trajectory();
    let n = launch.joint.len();
    anyhow::ensure!(
        tr.joints() >= n,
        "{}: trajectory covers {} joints, robot has {n}",
        args.mesh.launch.display(),
        tr.joints()
    );
    let mesh = Mesh::join(&args.mesh.mesh, "reference")?;
    let outs = (1..=n as u32)
        .map(|j| -> anyhow::Result<JointOut> {
            let ctx = || format!("reference: joint {j} services");
            Ok(JointOut {
                publisher: mesh.joint_reference(j)?.publisher_builder().create().with_context(ctx)?,
                wake: mesh.joint_wake(j)?.notifier_builder().create().with_context(ctx)?,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let plant = mesh.plant_state()?.subscriber_builder().buffer_size(1).create().context("reference: plant/state")?;
    let tick_in = mesh.plant_tick()?.listener_builder().create().context("reference: plant/tick")?;
    let start = if args.resume { current_tick(&plant)? } else { 0 };
    let mut motions = motion::Motions::open(&mesh, &launch, &args.mesh.launch, args.resume, &mut tr)?;
    let mut gen = Generator { tr, period: launch.run.period, end: launch.ticks().saturating_add(2), next: start };
    gen.top_up(start, &outs)?;
    let _announcement = mesh.announce(process_kind::REFERENCE, 0)?;
    while !stop_requested() {
        let _ = tick_in.timed_wait(|_| {}, std::time::Duration::from_millis(100));
        let latest = latest_tick(&plant)?;
        if let Some(k) = latest {
            gen.top_up(k, &outs)?;
        }
        // While the plant is idle nobody else wakes the controllers: do it.
        hand_history_to_new_controllers(&outs, latest.is_none());
        motions.serve(&mut gen.tr, gen.next)?;
    }
    Ok(())
}

/// The plant's latest tick, from plant/state's history (a restart joins a
/// running mesh; the gateway publishes every tick).
fn current_tick(
    plant: &ipc_types::iceoryx2::port::subscriber::Subscriber<Ipc, ipc_types::PlantState, ()>,
) -> anyhow::Result<u64> {
    let every = std::time::Duration::from_millis(2);
    nm_runtime::wait_for(std::time::Duration::from_secs(5), nm_runtime::sleep_for(every), || latest_tick(plant))
        .map_err(|e| match e {
            nm_runtime::WaitEnd::Failed(e) => e,
            _ => anyhow::anyhow!("reference: --resume, but no plant state within 5 s"),
        })
}

/// The newest tick on plant/state, if any arrived since the last look.
fn latest_tick(
    plant: &ipc_types::iceoryx2::port::subscriber::Subscriber<Ipc, ipc_types::PlantState, ()>,
) -> anyhow::Result<Option<u64>> {
    let mut latest = None;
    while let Some(s) = plant.receive().context("reference: plant/state")? {
        latest = Some(s.tick);
    }
    Ok(latest)
}

/// A publisher hands its history to a new subscriber only when it next sends
/// or updates its connections: do it on every wake, so a controller started or
/// restarted mid-run gets the windows ahead now, not at the next top-up (cheap
/// when nobody new connected); `wake` the controllers so they look.
fn hand_history_to_new_controllers(outs: &[JointOut], wake: bool) {
    for out in outs {
        let _ = out.publisher.update_connections();
        if wake {
            let _ = out.wake.notify();
        }
    }
}

struct Generator {
    tr: Trajectory,
    period: f64,
    /// No windows beyond this tick.
    end: u64,
    /// The next tick to publish.
    next: u64,
}

impl Generator {
    /// With the plant at tick k: if no more than half the lead is left, publish up
    /// to k + LEAD and wake the controllers once.
    fn top_up(&mut self, k: u64, outs: &[JointOut]) -> anyhow::Result<()> {
        let due = self.take_due(k);
        if due.is_empty() {
            return Ok(());
        }
        for tick in due {
            for (j, out) in outs.iter().enumerate() {
                out.publisher
                    .send_copy(self.window(j, tick))
                    .with_context(|| format!("reference: joint {} send", j + 1))?;
            }
        }
        for (j, out) in outs.iter().enumerate() {
            out.wake.notify().with_context(|| format!("reference: wake joint {}", j + 1))?;
        }
        Ok(())
    }

    /// The ticks whose windows go out with the plant at tick k, `next` moved
    /// past them: once no more than half the lead is left, from `next` up to
    /// k + LEAD (at most `end`); none before.
    fn take_due(&mut self, k: u64) -> std::ops::Range<u64> {
        let target = (k + REFERENCE_LEAD).min(self.end);
        if self.next >= target || self.next > k + REFERENCE_LEAD / 2 {
            return self.next..self.next;
        }
        let due = self.next..target;
        self.next = target;
        due
    }

    /// Joint j's (0-based) window of `tick`.
    fn window(&self, j: usize, tick: u64) -> ReferenceWindow {
        let x1d = self.tr.window(j, tick, self.period).expect("joint count checked at start");
        ReferenceWindow { tick, x1d, joint: j as u32 + 1, _reserved: 0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEAD: u64 = REFERENCE_LEAD;
    const PERIOD: f64 = 0.001;

    fn generator(start: u64, end: u64) -> Generator {
        Generator { tr: Trajectory::two_dof(), period: PERIOD, end, next: start }
    }

    /// The ticks published as the plant reports `ticks` in turn (the first
    /// one the start, as `run` tops up before its loop), each look checked
    /// against the lead: a top-up only once no more than half of it is left,
    /// and then to exactly LEAD ahead (short only at the end); never less
    /// than half of it ahead after a look, never more than all of it.
    fn follow(g: &mut Generator, ticks: impl IntoIterator<Item = u64>) -> Vec<u64> {
        let mut out = Vec::new();
        for k in ticks {
            let due = g.take_due(k);
            assert_eq!(due.end, g.next, "plant at {k}: next moved past what went out");
            if !due.is_empty() {
                assert!(due.start <= k + LEAD / 2, "plant at {k}: topped up with {} left", due.start - k);
                assert_eq!(due.end, (k + LEAD).min(g.end), "plant at {k}: topped up to the whole lead");
            }
            assert!(g.next == g.end || g.next > k + LEAD / 2, "plant at {k}: only {} ahead", g.next - k);
            assert!(g.next <= k + LEAD, "plant at {k}: {} ahead, over the lead", g.next - k);
            out.extend(due);
        }
        out
    }

    #[test]
    fn the_start_publishes_the_whole_lead_and_nothing_more_until_half_is_gone() {
        let mut g = generator(0, u64::MAX);
        assert_eq!(g.take_due(0), 0..LEAD);
        for k in 0..LEAD / 2 {
            assert!(g.take_due(k).is_empty(), "plant at {k}: {} windows ahead, over half the lead", LEAD - k);
        }
        // Half the lead left: topped up to the full lead in one chunk.
        assert_eq!(g.take_due(LEAD / 2), LEAD..LEAD / 2 + LEAD);
        assert!(g.take_due(LEAD / 2).is_empty(), "the same tick again: nothing twice");
    }

    #[test]
    fn every_tick_goes_out_once_in_order_however_the_plant_advances() {
        let end = 5000;
        // Steps of 1, of a few, of exactly half the lead, of more than the
        // whole lead (a plant that ran ahead: the windows it passed go out
        // late rather than never), and a step that reports the same tick again.
        for step in [1, 7, LEAD / 2, LEAD / 2 + 1, LEAD + 44, 3 * LEAD] {
            let mut g = generator(0, end);
            let ticks = (0..end).step_by(step as usize).flat_map(|k| [k, k]);
            let out = follow(&mut g, ticks.chain([end]));
            assert_eq!(out, (0..end).collect::<Vec<_>>(), "plant steps of {step}");
        }
    }

    #[test]
    fn a_resumed_generator_starts_at_the_plant_and_stops_at_the_end() {
        let (start, end) = (1000, 1300);
        let mut g = generator(start, end);
        let out = follow(&mut g, start..=end + 10);
        assert_eq!(out, (start..end).collect::<Vec<_>>());
        assert_eq!(g.next, end);
    }

    #[test]
    fn a_window_is_its_tick_and_the_two_after() {
        let g = generator(0, u64::MAX);
        for (j, tick) in [(0, 0), (1, 417)] {
            let w = g.window(j, tick);
            let x = |i: u64| g.tr.position(j, (tick + i) as f64 * PERIOD).unwrap();
            assert_eq!((w.tick, w.joint, w.x1d), (tick, j as u32 + 1, [x(0), x(1), x(2)]));
        }
    }
}
