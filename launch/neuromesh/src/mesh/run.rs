//! `neuromesh run`: start a mesh from a launch file, watch it, write the results.
//!
//! Here: the entry point (`run`: the launch file resolved, the machine
//! checked, the mesh named), the `Launcher` with its ports, and what the
//! forwarded `ctl` requests share. The launcher's phases are child modules,
//! each adding an `impl` block to `Launcher`: `args` (the command line and
//! what it resolves to), `start` (the virtual device, the gateway or bridge,
//! the logger, the controllers), `watch` (the watch loop: plant/state,
//! mesh/ready and mesh/events drained, the supervisor heard, `ctl`
//! answered), `motion` and `tune` (`ctl move | follow | hold` and `ctl set`,
//! sent on and answered), `results` (the phases in order, the processes
//! stopped, results.json, the table, host.json, the bridge's report).

use std::path::PathBuf;

use anyhow::{bail, Context};
use ipc_types::iceoryx2::active_request::ActiveRequest;
use ipc_types::iceoryx2::pending_response::PendingResponse;
use ipc_types::iceoryx2::port::{
    client::Client, listener::Listener, notifier::Notifier, publisher::Publisher, server::Server,
    subscriber::Subscriber,
};
use ipc_types::mesh::{remove_mesh_files, Ipc};
use ipc_types::{
    CtlRequest, CtlResponse, Mesh, MeshEvent, MotionReply, MotionRequest, PlantState, Ready, TuneReply, TuneRequest,
};
use nm_config::Launch;
use nm_runtime::monotonic_ns;

use super::children::MeshChild;
use super::console::EventLog;
use super::record::Recorder;
use super::supervise::{HostShare, Supervisor};

mod args;
mod motion;
mod results;
mod start;
mod tune;
mod watch;
pub use args::RunArgs;
use args::{host_share, mesh_name, resolve};
use motion::PendingMotion;
use tune::PendingTune;

use core::fmt::Debug;
use ipc_types::iceoryx2::prelude::ZeroCopySend;

pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    let mut launch = resolve(args)?;
    nm_runtime::resolve_placement(&mut launch)
        .map_err(|e| anyhow::anyhow!("{}: run.placement: {e}", args.launch.display()))?;
    for w in launch.model_warnings() {
        eprintln!("neuromesh: warning: {}: {w}", args.launch.display());
    }
    // run.affinity is the control loop's (gateway, controllers), which pin
    // themselves once set up; the launcher, and the reference generator and
    // logger it starts, run on the machine's other CPUs where it has any
    // (docs/performance.md, "Placement"). A CPU the machine lacks is
    // refused here, before anything starts.
    let beside = nm_runtime::set_affinity_beside(&launch.run.affinity)
        .map_err(|e| anyhow::anyhow!("{}: run.affinity: {e}", args.launch.display()))?;
    println!("{}", placement_line(&launch.run.affinity, &beside));
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let resolved = args.out.join("launch.resolved.toml");
    std::fs::write(&resolved, launch.to_toml()).with_context(|| format!("cannot write {}", resolved.display()))?;
    // Snapshots are this run's own: never resume from an earlier run's.
    let snapshots = args.out.join("snapshots");
    let _ = std::fs::remove_dir_all(&snapshots);
    let share = host_share(args, &launch)?;
    let mesh_name = mesh_name(args, share.as_ref())?;
    refuse_running_mesh(&mesh_name)?;
    check_shm(launch.joint.len())?;
    println!("mesh: {mesh_name}");
    if let Some(s) = &share {
        println!("host: {} of {} ({})", s.host, s.key, if s.gateway { "the gateway's" } else { "controllers" });
    }
    let result = Launcher::new(args, &launch, &mesh_name, resolved, snapshots, share).and_then(Launcher::run);
    remove_mesh_files(&mesh_name);
    result
}

/// What `run` says of where the processes run.
fn placement_line(control: &[usize], beside: &[usize]) -> String {
    let list = |c: &[usize]| c.iter().map(usize::to_string).collect::<Vec<_>>().join(",");
    match (control, beside) {
        ([], _) => "placement: unpinned (the scheduler places every process)".to_string(),
        (c, b) if c == b => format!("placement: every process on CPU {} (no other CPU to put the rest on)", list(c)),
        (c, b) => format!(
            "placement: gateway and controllers on CPU {}, launcher, reference and logger on CPU {}",
            list(c),
            list(b)
        ),
    }
}

/// Refuse, before anything starts, a mesh /dev/shm has no room for (a
/// container's default /dev/shm is 64 MB), naming what it needs and has.
fn check_shm(joints: usize) -> anyhow::Result<()> {
    let need = ipc_types::mesh::shm_footprint(joints);
    let dir = std::path::Path::new("/dev/shm");
    let free =
        nm_runtime::available_bytes(dir).with_context(|| format!("cannot read the free space of {}", dir.display()))?;
    let mb = |b: u64| b as f64 / (1 << 20) as f64;
    if free < need {
        bail!(
            "{} has {:.1} MB free; a mesh of {joints} joints needs about {:.1} MB of shared memory \
             (docs/ARCHITECTURE.md, \"Shared memory\"): free some, or give the machine or container a larger \
             /dev/shm (e.g. `docker run --shm-size=256m`, or `mount -o remount,size=256M /dev/shm`)",
            dir.display(),
            mb(free),
            mb(need)
        );
    }
    Ok(())
}

/// Two launchers must never share a mesh name; files a crashed run left are removed.
fn refuse_running_mesh(name: &str) -> anyhow::Result<()> {
    if !ipc_types::mesh::config_path(name).exists() {
        return Ok(());
    }
    let running = Mesh::join(name, &format!("probe-{}", std::process::id())).is_ok_and(|m| m.control_open().is_ok());
    if running {
        bail!("a mesh named {name:?} is already running (`neuromesh ctl --mesh {name} status`); choose another --mesh");
    }
    let removed = remove_mesh_files(name);
    eprintln!("neuromesh: removed {removed} files a previous run of mesh {name:?} left behind");
    Ok(())
}

/// The launcher's ports on the mesh.
struct Watch {
    plant: Subscriber<Ipc, PlantState, ()>,
    plant_tick: Listener<Ipc>,
    ready: Subscriber<Ipc, Ready, ()>,
    events_in: Subscriber<Ipc, MeshEvent, ()>,
    events_out: Publisher<Ipc, MeshEvent, ()>,
    control: Server<Ipc, CtlRequest, (), CtlResponse, ()>,
    motion: Client<Ipc, MotionRequest, (), MotionReply, ()>,
    /// Wakes the reference generator for a motion command sent on.
    nudge: Notifier<Ipc>,
    /// `reference/applied`: the streamed setpoints the generator applied.
    applied: Subscriber<Ipc, ipc_types::SetpointApplied, ()>,
    /// Per joint (0-based): `joint/<i>/tune`.
    tune: Vec<Client<Ipc, TuneRequest, (), TuneReply, ()>>,
}

impl Watch {
    fn open(mesh: &Mesh, joints: u32) -> anyhow::Result<Self> {
        let mut tune = Vec::new();
        for j in 1..=joints {
            tune.push(mesh.joint_tune(j)?.client_builder().create().context("launcher: joint tune")?);
        }
        let ctx = "launcher: mesh services";
        Ok(Self {
            plant: mesh.plant_state()?.subscriber_builder().create().context(ctx)?,
            plant_tick: mesh.plant_tick()?.listener_builder().create().context(ctx)?,
            ready: mesh.ready()?.subscriber_builder().create().context(ctx)?,
            events_in: mesh.events()?.subscriber_builder().create().context(ctx)?,
            events_out: mesh.events()?.publisher_builder().create().context(ctx)?,
            control: mesh.control_create()?.server_builder().create().context(ctx)?,
            motion: mesh.motion()?.client_builder().create().context(ctx)?,
            nudge: mesh.plant_tick()?.notifier_builder().create().context(ctx)?,
            applied: mesh.applied()?.subscriber_builder().create().context(ctx)?,
            tune,
        })
    }
}

/// Why the watch ended without an error.
enum End {
    /// The gateway ran the whole duration.
    Completed,
    /// `neuromesh ctl stop`.
    StoppedByCtl,
}

/// One run of a mesh: its processes, what it records, what it tells the user.
struct Launcher<'a> {
    args: &'a RunArgs,
    launch: &'a Launch,
    name: String,
    resolved: PathBuf,
    mesh: Mesh,
    watch: Watch,
    sup: Supervisor,
    rec: Recorder,
    log: EventLog,
    /// The virtual ANAT, when the launch file asks for it (not supervised: not on the mesh).
    device: Option<MeshChild>,
    /// The rerun logger, when a viewer or a recording is asked for (never required).
    logger: Option<MeshChild>,
    /// A motion command sent on to the reference generator, not yet answered.
    motion: Option<PendingMotion>,
    /// The current setpoint stream's figures, for events.log.
    stream: motion::StreamLog,
    /// The launch file with every gain change a controller took (`ctl set`):
    /// what the next change is checked against. `launch.resolved.toml`
    /// stays the launch file as given.
    tuned: Launch,
    /// A gain change sent on to a controller, not yet answered.
    tune: Option<PendingTune>,
    /// This host's share of a mesh across hosts (None: one host).
    share: Option<HostShare>,
}

/// A `ctl` request sent on to the process that carries it out (the
/// reference generator, a controller), waiting for its answer off the
/// launcher's loop; `about` is what the launcher keeps of it.
struct Forwarded<Q: Debug + ZeroCopySend, A: Debug + ZeroCopySend, X> {
    ctl: ActiveRequest<Ipc, CtlRequest, (), CtlResponse, ()>,
    reply: PendingResponse<Ipc, Q, (), A, ()>,
    /// The request in words, for ctl and events.log.
    what: String,
    since_ns: u64,
    about: X,
}

/// How long the launcher waits for the process a request went on to
/// (a controller takes a gain change before its next step, the reference
/// generator answers on its next wake, within 100 ms).
const FORWARD_TIMEOUT_NS: u64 = 5_000_000_000;

impl<Q: Debug + ZeroCopySend, A: Debug + ZeroCopySend + Copy, X> Forwarded<Q, A, X> {
    fn new(
        ctl: ActiveRequest<Ipc, CtlRequest, (), CtlResponse, ()>,
        reply: PendingResponse<Ipc, Q, (), A, ()>,
        what: String,
        about: X,
    ) -> Self {
        Self { ctl, reply, what, since_ns: monotonic_ns(), about }
    }

    /// Take `slot`'s request out once it is answered or has timed out: the
    /// request and its answer (None: timed out). None while it waits.
    fn done(slot: &mut Option<Self>, port: &str) -> anyhow::Result<Option<(Self, Option<A>)>> {
        let Some(p) = slot else { return Ok(None) };
        let answer = p.reply.receive().with_context(|| format!("launcher: {port}"))?.map(|a| *a.payload());
        if answer.is_none() && monotonic_ns() - p.since_ns <= FORWARD_TIMEOUT_NS {
            return Ok(None);
        }
        Ok(slot.take().map(|p| (p, answer)))
    }
}

impl<'a> Launcher<'a> {
    /// Join the mesh and open the launcher's ports (before any other process
    /// exists, so nothing the plant publishes is missed).
    fn new(
        args: &'a RunArgs,
        launch: &'a Launch,
        name: &str,
        resolved: PathBuf,
        snapshots: PathBuf,
        share: Option<HostShare>,
    ) -> anyhow::Result<Self> {
        let mesh = Mesh::join(name, "launcher")?;
        let watch = Watch::open(&mesh, launch.joint.len() as u32)?;
        Ok(Self {
            args,
            launch,
            name: name.to_string(),
            sup: Supervisor::new(launch, name, resolved.clone(), snapshots, share.as_ref()),
            resolved,
            mesh,
            watch,
            rec: Recorder::new(launch, launch.trajectory(), &args.out)?,
            log: EventLog::create(&args.out.join("events.log"))?,
            device: None,
            logger: None,
            motion: None,
            stream: Default::default(),
            tuned: launch.clone(),
            tune: None,
            share,
        })
    }
}
