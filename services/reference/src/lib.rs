//! The reference generator: publishes every joint's desired-position window
//! [`REFERENCE_LEAD`] ticks ahead of the plant, so it is never a hop on the
//! per-tick critical path and a restart of it is invisible. It follows the
//! plant's progress on `plant/tick` and tops the windows up
//! [`REFERENCE_TOP_UP`] at a time. A motion command (realtime) starts
//! [`REVISION_AHEAD`](ipc_types::mesh::REVISION_AHEAD) ticks after the plant: the windows it changes, already
//! out, go out again with the next revision (docs/reference.md, "Revisable
//! windows").

#![forbid(unsafe_code)]

use anyhow::Context;
use ipc_types::iceoryx2::port::update_connections::UpdateConnections;
use ipc_types::iceoryx2::port::{notifier::Notifier, publisher::Publisher};
use ipc_types::mesh::{Ipc, REFERENCE_LEAD, REFERENCE_TOP_UP};
use ipc_types::{process_kind, Mesh, ReferenceWindow};
use nm_runtime::{stop_requested, MeshArgs};
use nm_trajectory::Trajectory;

mod motion;
mod stream;
pub use motion::{followed, hold_duration, motion_file, read_accepted, read_edits, setpoint_move, StreamTarget};
pub use motion::{STREAM_LEAD_S, STREAM_MAX_S, STREAM_RAMP_S, STREAM_STOP_S};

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
    let mut stream = stream::Stream::open(&mesh, n, launch.run.period)?;
    let mut gen = Generator { tr, period: launch.run.period, end: launch.ticks().saturating_add(2), next: start };
    gen.top_up(start, &outs)?;
    let _announcement = mesh.announce(process_kind::REFERENCE, 0)?;
    let realtime = launch.run.clock == nm_config::ClockMode::Realtime;
    let mut plant_at = args.resume.then_some(start);
    while !stop_requested() {
        let _ = tick_in.timed_wait(|_| {}, std::time::Duration::from_millis(100));
        let latest = latest_tick(&plant)?;
        if let Some(k) = latest {
            gen.top_up(k, &outs)?;
            plant_at = Some(k);
        }
        // While the plant is idle nobody else wakes the controllers: do it.
        hand_history_to_new_controllers(&outs, latest.is_none());
        // The plant's tick as late as can be: a command starts from it.
        plant_at = latest_tick(&plant)?.or(plant_at);
        let at = motion::At { first_free: gen.next, plant: plant_at, revise: realtime };
        let mut starts = motions.serve(&mut gen.tr, at)?;
        starts.extend(stream.serve(&mut motions, &mut gen.tr, at)?);
        // Several taken in one wake-up: one revision, of the plan with them all,
        // from the earliest (the controllers' queue holds one lead's revision).
        if let Some(start_tick) = starts.into_iter().min() {
            gen.revise(start_tick, &outs)?;
            if let Some(k) = latest_tick(&plant)?.filter(|&k| k + 1 >= start_tick) {
                // Only a generator held off the CPU for ticks gets here.
                eprintln!(
                    "reference: the revision from tick {} went out with the plant at tick {k}: \
                     a controller may have used the older window of a tick or two",
                    start_tick - 1
                );
            }
        }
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
    /// With the plant at tick k: once REFERENCE_TOP_UP windows of the lead
    /// are gone, publish up to k + LEAD. The controllers are woken only if
    /// the lead was short (a start, a restart: one may be waiting for a
    /// window); a window far ahead waits in the queue for their next step.
    fn top_up(&mut self, k: u64, outs: &[JointOut]) -> anyhow::Result<()> {
        let due = self.take_due(k);
        if due.is_empty() {
            return Ok(());
        }
        let short = due.start < k + REFERENCE_LEAD / 2;
        self.send(due, outs)?;
        if short {
            for (j, out) in outs.iter().enumerate() {
                out.wake.notify().with_context(|| format!("reference: wake joint {}", j + 1))?;
            }
        }
        Ok(())
    }

    /// A motion command starting at `start_tick` was applied to `tr`: the
    /// windows already out that it changes — from start_tick − 1, whose
    /// last position is x_d(start_tick + 1) — go out again, nearest first,
    /// with the new revision.
    fn revise(&mut self, start_tick: u64, outs: &[JointOut]) -> anyhow::Result<()> {
        self.send(self.revised(start_tick), outs)
    }

    /// The ticks of the windows out that a command starting at `start_tick` changes.
    fn revised(&self, start_tick: u64) -> std::ops::Range<u64> {
        start_tick.saturating_sub(1).min(self.next)..self.next
    }

    /// Every joint's windows of `ticks`, tick by tick.
    fn send(&self, ticks: std::ops::Range<u64>, outs: &[JointOut]) -> anyhow::Result<()> {
        for tick in ticks {
            for (j, out) in outs.iter().enumerate() {
                out.publisher
                    .send_copy(self.window(j, tick))
                    .with_context(|| format!("reference: joint {} send", j + 1))?;
            }
        }
        Ok(())
    }

    /// The ticks whose windows go out with the plant at tick k, `next` moved
    /// past them: once at least REFERENCE_TOP_UP windows of the lead are
    /// gone, from `next` up to k + LEAD (at most `end`); none before.
    fn take_due(&mut self, k: u64) -> std::ops::Range<u64> {
        let target = (k + REFERENCE_LEAD).min(self.end);
        if self.next >= target || (self.next + REFERENCE_TOP_UP > target && target < self.end) {
            return self.next..self.next;
        }
        let due = self.next..target;
        self.next = target;
        due
    }

    /// Joint j's (0-based) window of `tick`, of the plan's revision.
    fn window(&self, j: usize, tick: u64) -> ReferenceWindow {
        let x1d = self.tr.window(j, tick, self.period).expect("joint count checked at start");
        ReferenceWindow { tick, x1d, joint: j as u32 + 1, revision: self.tr.edits() as u32 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEAD: u64 = REFERENCE_LEAD;
    const TOP_UP: u64 = REFERENCE_TOP_UP;
    const PERIOD: f64 = 0.001;

    fn generator(start: u64, end: u64) -> Generator {
        Generator { tr: Trajectory::two_dof(), period: PERIOD, end, next: start }
    }

    /// The ticks published as the plant reports `ticks` in turn (the first
    /// one the start, as `run` tops up before its loop), each look checked
    /// against the lead: a top-up only once REFERENCE_TOP_UP windows are
    /// gone (or the rest up to the end), and then to exactly LEAD ahead;
    /// never less than LEAD − TOP_UP ahead after a look, never more than LEAD.
    fn follow(g: &mut Generator, ticks: impl IntoIterator<Item = u64>) -> Vec<u64> {
        let mut out = Vec::new();
        for k in ticks {
            let due = g.take_due(k);
            assert_eq!(due.end, g.next, "plant at {k}: next moved past what went out");
            if !due.is_empty() {
                let to = (k + LEAD).min(g.end);
                let n = due.end - due.start;
                assert!(due.end == g.end || n >= TOP_UP, "plant at {k}: a top-up of {n}");
                assert_eq!(due.end, to, "plant at {k}: topped up to the whole lead");
            }
            assert!(g.next == g.end || g.next + TOP_UP > k + LEAD, "plant at {k}: only {} ahead", g.next - k);
            assert!(g.next <= k + LEAD, "plant at {k}: {} ahead, over the lead", g.next - k);
            out.extend(due);
        }
        out
    }

    #[test]
    fn the_start_publishes_the_whole_lead_and_nothing_more_until_a_top_ups_worth_is_gone() {
        let mut g = generator(0, u64::MAX);
        assert_eq!(g.take_due(0), 0..LEAD);
        for k in 0..TOP_UP {
            assert!(g.take_due(k).is_empty(), "plant at {k}: {} windows ahead, a top-up would be short", LEAD - k);
        }
        assert_eq!(g.take_due(TOP_UP), LEAD..LEAD + TOP_UP);
        assert!(g.take_due(TOP_UP).is_empty(), "the same tick again: nothing twice");
    }

    #[test]
    fn every_tick_goes_out_once_in_order_however_the_plant_advances() {
        let end = 5000;
        // Steps of 1, of a few, of half the lead and more, of more than the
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
    fn a_revision_sends_again_every_window_out_it_changes_and_leaves_the_rest_and_the_junction_smooth() {
        let mut g = generator(0, u64::MAX);
        let _ = g.take_due(0);
        let old: Vec<ReferenceWindow> = (0..g.next).map(|k| g.window(1, k)).collect();
        let start = 50 + ipc_types::mesh::REVISION_AHEAD;
        let edit = nm_trajectory::Edit {
            start_tick: start,
            motion: nm_trajectory::Motion::Move { to: vec![0.3, -0.4], duration: 0.5 },
        };
        let limits = vec![nm_trajectory::Limits { q: (-3.0, 3.0), dq: 10.0 }; 2];
        g.tr = g.tr.with(&edit, PERIOD, &limits).unwrap().0;
        let revised = g.revised(start);
        assert_eq!(revised, start - 1..LEAD, "from the window that reaches x_d(start + 1) to the last out");
        for k in 0..g.next {
            let w = g.window(1, k);
            if revised.contains(&k) {
                assert_eq!(w.revision, old[k as usize].revision + 1);
            } else {
                assert_eq!(w.x1d, old[k as usize].x1d, "tick {k}: a window the command does not change");
            }
        }
        // The window at start − 1 changes only x_d(start + 1), by a hair:
        // position, velocity and acceleration carry on through the junction.
        let (a, b) = (old[start as usize - 1].x1d, g.window(1, start - 1).x1d);
        assert_eq!((a[0], a[1]), (b[0], b[1]));
        assert!((a[2] - b[2]).abs() < 1e-6, "x_d(start + 1): {} then {}", a[2], b[2]);
        // Nothing out yet beyond the lead; at its end, nothing to send again.
        assert!(g.revised(g.next + 5).is_empty());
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
