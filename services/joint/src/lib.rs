//! A joint controller process: one per joint. It opens only its own joint's
//! services (`joint/<i>/…`), the gateway's wake-up event and the mesh's event
//! log, so it physically cannot see another joint's state.

#![forbid(unsafe_code)]

mod ipc;
pub mod snapshot;
pub mod step;

use std::path::PathBuf;

use anyhow::{bail, Context};
use ipc_types::mesh::REFERENCES_PER_STEP;
use ipc_types::{event_kind, process_kind, state_flags, Mesh, MAX_JOINTS};
use nm_config::Launch;
use nm_control::JointController;
use nm_runtime::{stop_requested, MeshArgs};

use crate::ipc::Ports;
use crate::snapshot::Identity;
use crate::step::{build_controller, ReferenceRing, Stepper};

/// Arguments of `neuromesh joint` (started by `neuromesh run`).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub mesh: MeshArgs,
    /// The joint this process controls, 1-based.
    #[arg(long)]
    pub joint: u32,
    /// Directory of the learned-state snapshots (warm restart); none: no snapshots.
    #[arg(long)]
    pub snapshots: Option<PathBuf>,
    /// A gain changed on the running mesh (`ctl set`), KEY=VALUE, e.g.
    /// k2=0.3 (repeated): the launcher passes the changes in force to a
    /// restarted controller, which is built with them (docs/tuning.md).
    #[arg(long = "gain", value_name = "KEY=VALUE")]
    pub gains: Vec<String>,
}

/// Run the controller of one joint until the last tick or a stop signal.
pub fn run(args: &Args) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity(&format!("nm-joint-{}", args.joint));
    let mut launch = args.mesh.load()?;
    let j = args.joint as usize;
    if j == 0 || j > launch.joint.len() {
        bail!("{}: there is no joint {j} (the file has {})", args.mesh.launch.display(), launch.joint.len());
    }
    let tuned = apply_gains(&mut launch, j - 1, &args.gains)?;
    let mut controller =
        build_controller(&launch, j - 1).with_context(|| format!("{}: joint {j}", args.mesh.launch.display()))?;
    let who = Identity {
        mesh: args.mesh.mesh.clone(),
        robot: launch.robot().name.clone(),
        joint: args.joint,
        scheme: launch.joint[j - 1].scheme.name().to_string(),
    };
    let start = warm_start(args, &launch, &who, controller.as_mut());
    let mesh = Mesh::join(&args.mesh.mesh, &format!("joint-{j}"))?;
    let path = ipc_types::mesh::tick_signal_path(&args.mesh.mesh);
    // The answers of a tick are counted per host: on the gateway's host
    // every joint's (the bridge counts the remote ones in), on another host
    // (docs/distributed.md) the joints placed there, whose bridge waits for them.
    let answers = match launch.joint_host(j - 1) {
        Some(h) if Some(h) != launch.gateway_host() => launch.joints_on(h).count(),
        _ => launch.joint.len(),
    };
    let signal =
        nm_runtime::TickSignal::for_launch(&launch, &path, false, &format!("joint {j}"))?.map(|s| (s, answers as u32));
    let ports = Ports::open(&mesh, args.joint, signal)?;
    ports.event(start.0, start.1);
    for (gain, value) in &tuned {
        eprintln!("joint {j}: {gain} = {value} (changed on the running mesh; the launch file's is not used)");
        ports.event_detail(event_kind::GAIN_RESTORED, *value, gain.code());
    }
    let mut refs = ReferenceRing::new();
    await_references(&ports, &mut refs, args.joint)?;
    // The writer thread is started first: it keeps the launcher's CPUs and
    // normal scheduling (its file writes stay off the control CPUs).
    let writer = match &args.snapshots {
        Some(dir) => Some(
            snapshot::Writer::start(dir.clone(), who)
                .with_context(|| format!("joint {j}: snapshots in {}", dir.display()))?,
        ),
        None => None,
    };
    let every = ((launch.run.snapshot_period / launch.run.period).round() as u64).max(1);
    // Its first tick's connections and page faults now, still at normal
    // priority off the control CPUs, not in tick 0 (which took up to 1.4 ms
    // with them: a miss in a third of realtime runs, often tick 1 as well).
    ports.connect();
    nm_runtime::prefault();
    // Only now, with node and ports set up: a (re)starting controller's set-up
    // (which also cleans up dead nodes) must not compete at real-time
    // priority with the controllers that are running. And before the
    // announcement: the gateway's first tick must not find this process
    // still moving to its CPU.
    let knobs = nm_runtime::apply_run_knobs(&launch, &format!("joint {j}"));
    // The tick sequence before the announcement: the gateway may start the
    // first tick (bump the sequence) the moment it sees the announcement,
    // and a sequence read after that bump would sleep through the first
    // tick's wake-up (seen: every run's tick 0 waited the 100 ms timeout).
    let seen = ports.tick_sequence();
    let _announcement = mesh.announce(process_kind::JOINT, args.joint)?;
    let rejoin = step::RejoinConfig {
        speed: launch.supervise.rejoin_speed * launch.robot().link[j - 1].velocity_limit,
        range: launch.range_inside(j - 1, 2.0),
        knee: launch.supervise.limit_margin,
    };
    let stepper = Stepper::new(controller, args.joint).with_rejoin(rejoin);
    let result = serve(&ports, seen, refs, stepper, writer.map(|w| (w, every)), reference_wait(&launch));
    knobs.leave();
    result
}

/// The gains `--gain KEY=VALUE` set in `launch`'s joint `j` (0-based),
/// each checked as the launch file is (the launcher checked them already).
fn apply_gains(launch: &mut Launch, j: usize, gains: &[String]) -> anyhow::Result<Vec<(nm_control::Gain, f64)>> {
    let mut out = Vec::new();
    for g in gains {
        let parsed = g.split_once('=').and_then(|(k, v)| Some((k, v.parse::<f64>().ok()?)));
        let Some((key, value)) = parsed else { bail!("--gain {g:?}: expected KEY=VALUE, e.g. k2=0.3") };
        let (gain, _) = launch.set_gain(j, key, value).map_err(|e| anyhow::anyhow!("--gain {g}: {e}"))?;
        out.push((gain, value));
    }
    Ok(out)
}

/// Resume from this joint's snapshot if the run allows it and one is valid;
/// say which, or why not. Returns the event to publish (kind, value).
fn warm_start(args: &Args, launch: &Launch, who: &Identity, controller: &mut dyn JointController) -> (u32, f64) {
    let Some(dir) = args.snapshots.as_ref().filter(|_| launch.run.warm_restart) else {
        return (event_kind::COLD_START, 0.0);
    };
    let path = snapshot::path(dir, who.joint);
    if !path.exists() {
        return (event_kind::COLD_START, 0.0);
    }
    match resume(&path, who, controller) {
        Ok((tick, time)) => {
            eprintln!(
                "joint {}: warm start from the snapshot of tick {tick} (t = {time:.3} s): {}",
                who.joint,
                path.display()
            );
            (event_kind::WARM_START, tick as f64)
        }
        Err(e) => {
            eprintln!("joint {}: snapshot refused, starting cold: {e}", who.joint);
            (event_kind::COLD_START, 1.0)
        }
    }
}

/// Load the snapshot at `path` and hand it to the controller: its tick and plant time.
fn resume(path: &std::path::Path, who: &Identity, controller: &mut dyn JointController) -> anyhow::Result<(u64, f64)> {
    let (s, tick, time) = snapshot::load(path, who, &who.scheme)?;
    controller.restore(&s).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok((tick, time))
}

/// Announce only once the reference windows are flowing, so the first tick
/// never waits for them (iceoryx2 hands the history to a new subscriber when
/// the generator next sends or refreshes its connections).
fn await_references(ports: &Ports, refs: &mut ReferenceRing, joint: u32) -> anyhow::Result<()> {
    // Start-up only: poll briskly, the generator does not wake us for history.
    let pause = |left: std::time::Duration| ports.wait(left.min(std::time::Duration::from_millis(5)));
    nm_runtime::wait_for(std::time::Duration::from_secs(30), pause, || {
        ports.drain_references(refs, usize::MAX)?;
        Ok(refs.newest().map(|_| ()))
    })
    .map_err(|e| match e {
        nm_runtime::WaitEnd::Stopped => anyhow::anyhow!("joint {joint}: stopped during start-up"),
        nm_runtime::WaitEnd::TimedOut(_) => {
            anyhow::anyhow!("joint {joint}: no reference windows from the reference generator within 30 s")
        }
        nm_runtime::WaitEnd::Failed(e) => e,
    })
}

/// Steps between looks for a gain change (`ctl set`): at 1 kHz a change
/// waits at most 16 ms, and the tick path saves a server receive per step.
const TUNE_EVERY: u64 = 16;

/// How long a state waits for its reference window before the controller
/// answers it without one (held torque, NO_REFERENCE): in realtime half the
/// deadline, so the held torque still makes it; in lockstep a quarter of
/// the watchdog, so a reference generator being restarted does not stop
/// the mesh.
fn reference_wait(launch: &nm_config::Launch) -> std::time::Duration {
    let s = match launch.run.clock {
        nm_config::ClockMode::Realtime => launch.run.deadline * launch.run.period / 2.0,
        nm_config::ClockMode::Lockstep => launch.run.watchdog / 4.0,
    };
    std::time::Duration::from_secs_f64(s)
}

/// The loop: sleep until woken; when the state of a new tick and its reference
/// are both in, compute and publish the command; now and then, hand a
/// snapshot to the writer thread (after the command is out). `seen`: the
/// tick sequence read before this controller announced itself.
fn serve(
    ports: &Ports,
    mut seen: u32,
    mut refs: ReferenceRing,
    mut stepper: Stepper,
    snapshots: Option<(snapshot::Writer, u64)>,
    reference_wait: std::time::Duration,
) -> anyhow::Result<()> {
    let mut pending = None;
    // When the pending state was first found without its window (read only
    // then: no clock read on a tick whose window is in, as nearly all are).
    let mut missing_since: Option<std::time::Instant> = None;
    let mut steps = 0u64;
    // The per-tick extras (reference top-up, gain-change look, snapshot)
    // each at a phase of this joint's own: the windows of every joint arrive
    // together, so equal phases had all seven do the same extra work in the
    // same tick, and the later controllers of that tick waited for it.
    let phase = u64::from(ports.joint());
    let snapshot_phase = snapshots.as_ref().map_or(0, |(_, every)| (phase - 1) * every / MAX_JOINTS as u64);
    loop {
        if stop_requested() {
            return Ok(());
        }
        if pending.is_some() {
            // A state without its reference window: the generator's event wakes us.
            let five_ms = std::time::Duration::from_millis(5);
            ports.wait(missing_since.map_or(five_ms, |t| reference_wait.saturating_sub(t.elapsed()).min(five_ms)));
        } else {
            ports.wait_tick(seen, std::time::Duration::from_millis(100));
        }
        seen = ports.tick_sequence();
        if let Some(s) = ports.latest_state()? {
            if stepper.is_new(s.tick) && pending.is_none_or(|p: ipc_types::JointState| p.tick != s.tick) {
                pending = Some(s);
                missing_since = None;
            }
        }
        let Some(state) = pending else { continue };
        // The generator keeps REFERENCE_LEAD ticks of windows ahead, topped
        // up REFERENCE_TOP_UP at a time, and a motion command sends the
        // lead again with a new revision, nearest tick first: up to
        // REFERENCES_PER_STEP a step take a top-up at once and a revision
        // within a few steps, always ahead of the plant, and no step takes
        // the whole lead (it did, when the generator topped up 128 at once:
        // every 128 ticks all seven controllers drained at once, a ~250 µs
        // round trip, 0.8 % of the ticks). A missing window (start-up, a
        // restart) takes everything queued.
        let take = if refs.get(state.tick).is_none() { usize::MAX } else { REFERENCES_PER_STEP };
        ports.drain_references(&mut refs, take)?;
        let stepped = match refs.get(state.tick) {
            Some(window) => {
                // A gain change is taken here, between two steps, never inside
                // one; looked for every TUNE_EVERY steps (a request waits in the service).
                if (steps + phase).is_multiple_of(TUNE_EVERY) {
                    ports.take_tune(|r| stepper.tune(r, state.tick))?;
                }
                steps += 1;
                ports.send_command(stepper.step(&state, window))?;
                if let Some(r) = stepper.take_rejoin() {
                    ports.event_detail(event_kind::REJOIN, r.duration, (r.peak_speed * 1e3).round() as u32);
                }
                true
            }
            // Waited long enough: the last torque held, nothing learned.
            None if missing_since.get_or_insert_with(std::time::Instant::now).elapsed() >= reference_wait => {
                ports.send_command(stepper.hold(&state))?;
                false
            }
            None => continue,
        };
        pending = None;
        if let Some((writer, every)) = snapshots.as_ref().filter(|_| stepped) {
            if (state.tick + snapshot_phase) % every == every - 1 {
                writer.offer(state.tick, state.time, stepper.controller().snapshot());
            }
        }
        if state.flags & state_flags::LAST_TICK != 0 {
            return Ok(());
        }
    }
}
