//! `neuromesh run`: start a mesh from a launch file, watch it, write the results.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context};
use ipc_types::iceoryx2::active_request::ActiveRequest;
use ipc_types::iceoryx2::pending_response::PendingResponse;
use ipc_types::iceoryx2::port::{
    client::Client, listener::Listener, publisher::Publisher, server::Server, subscriber::Subscriber,
};
use ipc_types::mesh::{remove_mesh_files, Ipc};
use ipc_types::{
    ctl_command, event_kind, process_kind, CtlRequest, CtlResponse, Mesh, MeshEvent, MotionReply, MotionRequest,
    PlantState, Ready, TuneReply, TuneRequest,
};
use nm_config::Launch;
use nm_runtime::{monotonic_ns, sleep_for, stop_requested, wait_for, WaitEnd};

use super::children::{describe, spawn, spawn_program, stop_all, MeshChild};
use super::console::{EventLog, Progress};
use super::record::{table, write_results, Recorder};
use super::supervise::{Happening, HostShare, Supervisor};

mod tune;
use tune::PendingTune;

use core::fmt::Debug;
use ipc_types::iceoryx2::prelude::ZeroCopySend;

/// Arguments of `neuromesh run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The launch file (TOML), e.g. launch/two_dof.toml.
    pub launch: PathBuf,
    /// Directory for results.json, run.json, timeseries.csv and the resolved launch file.
    #[arg(long)]
    pub out: PathBuf,
    /// Override the launch file's clock mode.
    #[arg(long, value_parser = ["lockstep", "realtime"])]
    pub clock: Option<String>,
    /// Override the launch file's duration, s; 0 runs until `neuromesh ctl stop` (results are written then).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Override the launch file's control period, s (benchmarks: e.g. 0.0001 for 10 kHz).
    #[arg(long)]
    pub period: Option<f64>,
    /// Tell every controller an `inertia` this many times the launch file's
    /// (the plant is unchanged): how robust a tuning is to a wrong guess.
    #[arg(long, value_name = "FACTOR")]
    pub inertia_scale: Option<f64>,
    /// Mesh name (default: the launch file's name plus a random suffix). Selects the
    /// iceoryx2 prefix, so meshes with different names never see each other.
    #[arg(long)]
    pub mesh: Option<String>,
    /// Of a launch file with `[hosts]`: start this host's share of the mesh
    /// (its controllers and its bridge; docs/distributed.md). Without it, the
    /// gateway's host (`run.host`) starts its share.
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
    /// Record the run for the rerun viewer into this .rrd file (starts the logger).
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Serve the run live: gRPC for `rerun --connect`, and the web viewer (prints the URL).
    #[arg(long)]
    pub serve: bool,
    /// Send the run live to a rerun viewer already running at this URL (rerun+http://host:port/proxy).
    #[arg(long)]
    pub connect: Option<String>,
    /// Start a local rerun viewer (the `rerun` executable on PATH) and show the run in it.
    #[arg(long)]
    pub spawn_viewer: bool,
    /// No logger, whatever the launch file's [viewer] says.
    #[arg(long, conflicts_with_all = ["save", "serve", "connect", "spawn_viewer"])]
    pub no_viewer: bool,
}

/// Read the launch file, apply the command-line overrides, check it all.
fn resolve(args: &RunArgs) -> anyhow::Result<Launch> {
    let mut launch = nm_runtime::load_launch(&args.launch)?;
    if let Some(c) = &args.clock {
        launch.run.clock = c.parse().map_err(anyhow::Error::msg)?;
    }
    if let Some(d) = args.duration {
        launch.run.duration = d;
    }
    if let Some(p) = args.period {
        launch.run.period = p;
    }
    if let Some(f) = args.inertia_scale {
        launch.scale_inertia(f).map_err(|e| anyhow::anyhow!("--inertia-scale: {e}"))?;
    }
    let v = &mut launch.viewer;
    if args.no_viewer {
        *v = nm_config::ViewerSection::default();
    }
    if let Some(path) = &args.save {
        let abs = std::env::current_dir().map(|d| d.join(path)).unwrap_or_else(|_| path.clone());
        v.save = Some(abs.display().to_string());
    }
    v.serve |= args.serve;
    v.spawn |= args.spawn_viewer;
    if let Some(url) = &args.connect {
        v.connect = Some(url.clone());
    }
    launch.validate(&format!("{} (with command-line overrides)", args.launch.display()))?;
    Ok(launch)
}

fn mesh_name(args: &RunArgs, share: Option<&HostShare>) -> anyhow::Result<String> {
    if let Some(s) = share {
        // Every host of a mesh across hosts derives the same name; this
        // host's own iceoryx2 mesh is named after it too, so two hosts on
        // one machine (the tests) never share a service.
        return Ok(format!("{}-{}", s.key, s.host));
    }
    if let Some(m) = &args.mesh {
        if !ipc_types::names::valid_mesh_name(m) {
            bail!("--mesh {m:?}: use 1-48 characters of A-Z a-z 0-9 _ -");
        }
        return Ok(m.clone());
    }
    let salt = (monotonic_ns() ^ ((std::process::id() as u64) << 20)) & 0xff_ffff;
    Ok(format!("{}-{salt:06x}", launch_stem(args)))
}

/// The launch file's name, as mesh-name characters.
fn launch_stem(args: &RunArgs) -> String {
    let stem = args.launch.file_stem().map_or("mesh".into(), |s| s.to_string_lossy().to_string());
    stem.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-').take(24).collect()
}

/// This launcher's share of a mesh across hosts (None: one host). The
/// mesh's name across hosts is `--mesh`, or the launch file's name: the
/// same on every host without a word between them.
fn host_share(args: &RunArgs, launch: &Launch) -> anyhow::Result<Option<HostShare>> {
    let file = args.launch.display();
    let Some(gateway) = launch.gateway_host() else {
        if let Some(h) = &args.host {
            bail!("--host {h}: {file} has no [hosts]; it runs on one host");
        }
        return Ok(None);
    };
    let host = args.host.clone().unwrap_or_else(|| gateway.to_string());
    if !launch.hosts.contains_key(&host) {
        let known: Vec<&str> = launch.hosts.keys().map(String::as_str).collect();
        bail!("--host {host}: {file} has no [hosts.{host}]; its hosts are {}", known.join(", "));
    }
    if host != gateway && launch.joints_on(&host).next().is_none() {
        bail!("--host {host}: no [[joint]] of {file} is placed there (host = {host:?}); nothing to run");
    }
    let key = match &args.mesh {
        Some(m) if ipc_types::names::valid_mesh_name(m) && m.len() <= 40 => m.clone(),
        Some(m) => bail!("--mesh {m:?}: use 1-40 characters of A-Z a-z 0-9 _ - (a mesh across hosts)"),
        None => launch_stem(args),
    };
    Ok(Some(HostShare { gateway: host == gateway, host, key }))
}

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

/// A `ctl move | follow | hold` waiting for the reference generator's answer.
type PendingMotion = Forwarded<MotionRequest, MotionReply, ()>;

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
            tuned: launch.clone(),
            tune: None,
            share,
        })
    }

    /// Start every process, watch the run, stop what is left, write the results.
    fn run(mut self) -> anyhow::Result<()> {
        if self.share.as_ref().is_some_and(|s| !s.gateway) {
            return self.run_controllers_host();
        }
        let outcome = self.start_device().and_then(|()| self.start_mesh()).and_then(|()| self.watch_run());
        let device_status = self.stop_processes(outcome.is_ok());
        self.drain()?;
        self.rec.statuses.close();
        self.log_statuses();
        self.drain_events();
        let (joints, mut run) =
            self.rec.finish(self.launch, &self.name, &self.sup.joint_restarts(self.launch.joint.len()))?;
        if self.share.is_some() {
            // The bridge's round trips of the remote joints and the commands that arrived.
            let v = self.bridge_report();
            run.remote_round_trip_us = v.as_ref().map(|v| v["remote_round_trip_us"].clone());
            run.remote_commands_in = v.map(|v| v["remote_commands_in"].clone());
        }
        write_results(&self.args.out, &joints, &run)?;
        println!("{}", table(&joints, &run));
        println!("results: {}", self.args.out.join("results.json").display());
        let outcome = outcome.map_err(|e| match device_status {
            // A device that died on its own (not stopped by us) is part of the story.
            Some(st) if !st.success() => e.context(format!("the virtual ANAT device ended with {}", describe(st))),
            _ => e,
        });
        match outcome? {
            End::StoppedByCtl => println!("stopped by `neuromesh ctl stop` at tick {}", run.ticks_received),
            End::Completed if !run.complete => {
                bail!(
                    "run incomplete: {} of {} ticks received, {} lost",
                    run.ticks_received,
                    run.ticks_expected,
                    run.lost_samples
                )
            }
            End::Completed => {}
        }
        Ok(())
    }

    /// A controllers' host of a mesh across hosts: the bridge first (it makes
    /// this host's tick signal and brings the windows), then the controllers
    /// placed here; supervised until the bridge ends (after the last tick);
    /// this host's part of the results in `host.json`.
    fn run_controllers_host(mut self) -> anyhow::Result<()> {
        let outcome = self.start_mesh().and_then(|()| self.watch_run());
        self.stop_processes(outcome.is_ok());
        self.drain_events();
        let share = self.share.clone().expect("a controllers' host");
        let joints: Vec<serde_json::Value> = self
            .sup
            .procs
            .iter()
            .filter(|p| p.joint > 0)
            .map(|p| serde_json::json!({ "joint": p.joint, "restarts": p.restarts, "last_fault": p.last_fault }))
            .collect();
        // What this host's bridge took of its controllers' commands to send
        // (the gateway's host counts what arrived).
        let bridge = self.bridge_report();
        let part = serde_json::json!({
            "host": share.host,
            "commands_out": bridge.map(|b| b["commands_out"].clone()),
            "mesh": share.key,
            "gateway_host": self.launch.gateway_host(),
            "joints": joints,
            "completed": outcome.is_ok(),
        });
        let path = self.args.out.join("host.json");
        std::fs::write(&path, serde_json::to_string_pretty(&part)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("host part: {}", path.display());
        outcome.map(|_| ())
    }

    /// The bridge's `bridge.json` in the run directory, written as it ended (None: none, or unreadable).
    fn bridge_report(&self) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(self.args.out.join("bridge.json")).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Stop every process still running, in order; the virtual device's exit
    /// status if it had ended on its own.
    fn stop_processes(&mut self, completed: bool) -> Option<std::process::ExitStatus> {
        self.sup.ending();
        stop_all(self.sup.children(), Duration::from_secs(3));
        // The logger finishes on its own after the last tick (flushing its
        // recording); only a run that ended otherwise stops it.
        if let Some(l) = self.logger.as_mut() {
            let until = monotonic_ns() + if completed { 30_000_000_000 } else { 0 };
            while l.poll().is_none() && monotonic_ns() < until {
                std::thread::sleep(Duration::from_millis(20));
            }
            stop_all(vec![l], Duration::from_secs(10));
        }
        // The device last: the gateway's final zero-PWM frame must reach it.
        let d = self.device.as_mut()?;
        stop_all(vec![&mut *d], Duration::from_secs(2));
        d.exited
    }

    /// With `plant.serial.port = "virtual"`: start the virtual ANAT device, wait
    /// for its tty, and point the gateway at it.
    fn start_device(&mut self) -> anyhow::Result<()> {
        let l = self.launch;
        if l.plant.backend != nm_config::Backend::Anat
            || l.plant.serial.as_ref().is_none_or(|s| s.port != nm_config::VIRTUAL_PORT)
        {
            return Ok(());
        }
        let out = &self.args.out;
        let path_file = out.join("device.tty");
        let _ = std::fs::remove_file(&path_file);
        let report = out.join("device.json");
        let extra = [
            "--path-file".to_string(),
            path_file.display().to_string(),
            "--report".to_string(),
            report.display().to_string(),
        ];
        let d = self.device.insert(spawn("anat device", "anat-device", &self.name, &self.resolved, &extra)?);
        let tty = wait_for(Duration::from_secs(10), sleep_for(Duration::from_millis(5)), || {
            if let Ok(tty) = std::fs::read_to_string(&path_file) {
                return Ok(Some(tty));
            }
            match d.poll() {
                Some(st) => bail!("the virtual ANAT device stopped during start-up: {}", describe(st)),
                None => Ok(None),
            }
        })
        .map_err(|e| match e {
            WaitEnd::Failed(e) => e,
            _ => anyhow::anyhow!("the virtual ANAT device did not open its tty within 10 s"),
        })?;
        println!("virtual ANAT device: pid {} on {tty}", d.pid());
        self.sup.gateway_args(vec!["--port".into(), tty]);
        Ok(())
    }

    /// Start the first process — the gateway, or on a controllers' host the
    /// bridge — and wait until it is up, then the logger (if asked for, on
    /// the gateway's host), the reference and the joints (so the first
    /// process's subscriber sees their announcements).
    fn start_mesh(&mut self) -> anyhow::Result<()> {
        let controllers_host = self.share.as_ref().is_some_and(|s| !s.gateway);
        self.sup.start(0, false)?;
        self.wait_ready(if controllers_host { process_kind::BRIDGE } else { process_kind::GATEWAY })?;
        if !controllers_host && self.launch.viewer.enabled() {
            self.logger = self.start_logger()?;
        }
        for i in 1..self.sup.procs.len() {
            self.sup.start(i, false)?;
        }
        let pids: Vec<String> = self
            .sup
            .procs
            .iter()
            .filter(|p| !p.remote)
            .map(|p| format!("{} {}", p.name, p.child.as_ref().map_or(0, |c| c.pid())))
            .collect();
        println!("processes: {}", pids.join(", "));
        Ok(())
    }

    /// Start the rerun logger (`nm-logger`, beside this executable) and wait
    /// until it is subscribed, so it sees tick 0. It is never required: if it
    /// cannot start, the run goes on without it and says so.
    fn start_logger(&mut self) -> anyhow::Result<Option<MeshChild>> {
        let exe = std::env::current_exe().context("cannot find the neuromesh executable")?;
        let program = exe.with_file_name("nm-logger");
        if !program.exists() {
            eprintln!("neuromesh: the logger is not built ({} is missing): `cargo build --release -p nm-logger`; running without a viewer or recording", program.display());
            return Ok(None);
        }
        // The viewer settings travel as they are, in the resolved launch
        // file's [viewer] (a relative `save` is beside it, in --out).
        let a: Vec<String> =
            vec!["--mesh".into(), self.name.clone(), "--launch".into(), self.resolved.display().to_string()];
        let mut child = spawn_program("logger", &program, &a)?;
        let (watch, sup) = (&self.watch, &mut self.sup);
        let up = wait_for(Duration::from_secs(20), sleep_for(Duration::from_millis(5)), || {
            if take_ready(watch, sup, Some(process_kind::LOGGER))? {
                return Ok(Some(true));
            }
            match child.poll() {
                Some(st) => {
                    eprintln!("neuromesh: the logger stopped during start-up ({}); running without it", describe(st));
                    Ok(Some(false))
                }
                None => Ok(None),
            }
        });
        match up {
            Ok(true) => {
                println!("logger: pid {}", child.pid());
                Ok(Some(child))
            }
            Ok(false) => Ok(None),
            Err(WaitEnd::Failed(e)) => Err(e),
            Err(_) => {
                eprintln!("neuromesh: the logger did not come up within 20 s; running without it");
                stop_all(vec![&mut child], Duration::from_secs(2));
                Ok(None)
            }
        }
    }

    /// Wait until a process of `kind` announces itself; fail if a child dies first.
    fn wait_ready(&mut self, kind: u32) -> anyhow::Result<()> {
        let (watch, sup) = (&self.watch, &mut self.sup);
        wait_for(Duration::from_secs(30), sleep_for(Duration::from_millis(5)), || {
            if take_ready(watch, sup, Some(kind))? {
                return Ok(Some(()));
            }
            for p in sup.procs.iter_mut() {
                if let Some(status) = p.child.as_mut().and_then(|c| c.poll()) {
                    bail!("{} stopped during start-up: {}", p.name, describe(status));
                }
            }
            Ok(None)
        })
        .map_err(|e| match e {
            WaitEnd::Failed(e) => e,
            _ => anyhow::anyhow!("start-up did not complete (process kind {kind} never announced itself)"),
        })
    }

    /// Watch until the gateway finishes or something fails, recording,
    /// supervising and answering `ctl`.
    fn watch_run(&mut self) -> anyhow::Result<End> {
        let mut progress = Progress::new(self.launch.ticks(), !self.args.quiet);
        let mut last_cleanup = monotonic_ns();
        let mut logger_reported = false;
        let mut said_running = false;
        loop {
            let _ = self.watch.plant_tick.timed_wait(|_| {}, Duration::from_millis(20));
            let before = self.rec.received;
            self.drain()?;
            if before == 0 && self.rec.received > 0 {
                println!("running: every process is up, the plant is ticking");
            }
            progress.show(self.rec.received);
            self.drain_ready()?;
            if !said_running
                && self.share.as_ref().is_some_and(|s| !s.gateway)
                && self.sup.procs.iter().all(|p| p.ready)
            {
                // A controllers' host records no plant: it is running once its processes are up.
                println!("running: the bridge and every controller here are up");
                said_running = true;
            }
            self.drain_events();
            if self.serve_control()? {
                progress.done();
                return Ok(End::StoppedByCtl);
            }
            self.serve_motion()?;
            self.serve_tune()?;
            if stop_requested() {
                progress.done();
                bail!("interrupted: the mesh was stopped at tick {}", self.rec.received);
            }
            let mut exited = false;
            for h in self.sup.poll(self.rec.time()) {
                exited |= matches!(h, Happening::Exited { .. });
                if let Some(end) = self.happened(h)? {
                    progress.done();
                    return Ok(end);
                }
            }
            if let Some(st) = self.logger.as_mut().and_then(|l| l.poll().filter(|_| !logger_reported)) {
                logger_reported = true;
                self.log
                    .line(self.rec.time(), &format!("logger exited ({}); the run goes on without it", describe(st)));
            }
            if exited || monotonic_ns() - last_cleanup > 1_000_000_000 {
                self.mesh.cleanup_dead_nodes();
                last_cleanup = monotonic_ns();
            }
        }
    }

    /// Act on what the supervisor saw; Some when the run is over.
    fn happened(&mut self, h: Happening) -> anyhow::Result<Option<End>> {
        match h {
            Happening::GatewayEnded(Ok(())) => return Ok(Some(End::Completed)),
            Happening::GatewayEnded(Err(e)) => {
                self.drain_events();
                match &self.log.plant_fault {
                    Some(f) => bail!("gateway stopped the motors: {f} (gateway {e})"),
                    None if self.share.as_ref().is_some_and(|s| !s.gateway) => {
                        bail!("the bridge stopped unexpectedly: {e}; this host's controllers are stopped, their joints on their fallbacks on the gateway's host")
                    }
                    None => bail!("gateway stopped unexpectedly: {e}"),
                }
            }
            Happening::Fatal(msg) => bail!("{msg}"),
            Happening::Exited { name, joint, fault, restart_in } => {
                let then = restart_in.map_or(String::new(), |s| format!("; restarting in {s:.2} s"));
                self.log.line(self.rec.time(), &format!("{name} exited: {fault}{then}"));
                self.publish(event_kind::PROCESS_EXITED, joint, 0.0);
            }
            Happening::Restarted { name, joint, pid, restarts } => {
                self.log.line(self.rec.time(), &format!("{name} restarted (pid {pid}, restart {restarts})"));
                self.publish(event_kind::PROCESS_RESTARTED, joint, restarts as f64);
            }
        }
        Ok(None)
    }

    fn drain(&mut self) -> anyhow::Result<()> {
        while let Some(s) = self.watch.plant.receive().context("launcher: plant/state")? {
            self.rec.add(&s, monotonic_ns())?;
            self.log_statuses();
        }
        Ok(())
    }

    /// The controllers' status changes (rejected measurements, missing
    /// references) into events.log and onto mesh/events (the viewer).
    fn log_statuses(&mut self) {
        let changes: Vec<_> = self.rec.statuses.take_changes().collect();
        for c in changes {
            self.log.line(c.tick() as f64 * self.rec.period(), &c.describe());
            let _ = self.watch.events_out.send_copy(c.event());
        }
    }

    fn drain_ready(&mut self) -> anyhow::Result<()> {
        take_ready(&self.watch, &mut self.sup, None).map(|_| ())
    }

    fn publish(&self, kind: u32, joint: u32, value: f64) {
        self.publish_at(self.rec.received.saturating_sub(1), kind, joint, value);
    }

    fn publish_at(&self, tick: u64, kind: u32, joint: u32, value: f64) {
        self.publish_detail(tick, kind, joint, value, 0);
    }

    fn publish_detail(&self, tick: u64, kind: u32, joint: u32, value: f64, detail: u32) {
        let _ = self.watch.events_out.send_copy(MeshEvent { detail, ..MeshEvent::new(tick, kind, joint, value) });
    }

    /// Write the mesh's events into events.log and on standard output.
    fn drain_events(&mut self) {
        while let Ok(Some(e)) = self.watch.events_in.receive() {
            let what = match e.kind {
                event_kind::FALLBACK_ENGAGED => "fallback engaged (command missed the deadline)".to_string(),
                event_kind::CONTROL_RESTORED => {
                    format!("control handed back to the controller ({} ticks under fallback so far)", e.value)
                }
                event_kind::WARM_START => format!("controller warm-started from its snapshot of tick {}", e.value),
                event_kind::COLD_START if e.value > 0.0 => {
                    "controller started cold (its snapshot was refused)".to_string()
                }
                event_kind::COLD_START => "controller started cold".to_string(),
                event_kind::GAIN_RESTORED => self.gain_restored(&e),
                event_kind::PLANT_FAULT => {
                    let what = ipc_types::plant_fault::describe(e.value as u32);
                    let f = if e.joint > 0 { format!("joint {}: {what}", e.joint) } else { what.to_string() };
                    let t = e.tick as f64 * self.rec.period();
                    self.log.line(t, &format!("plant fault at tick {}: {f}; motors stopped", e.tick));
                    self.log.plant_fault = Some(f);
                    continue;
                }
                event_kind::HOST_LOST | event_kind::HOST_UP => {
                    let host = self.launch.hosts.keys().nth(e.detail as usize).cloned().unwrap_or_default();
                    let on: Vec<String> = (0..self.launch.joint.len())
                        .filter(|&j| self.launch.joint_host(j) == Some(host.as_str()))
                        .map(|j| (j + 1).to_string())
                        .collect();
                    self.sup.remote_link(&host, e.kind == event_kind::HOST_UP);
                    let what = if e.kind == event_kind::HOST_LOST {
                        format!("host {host}: link lost; joints {} on their fallbacks until it returns", on.join(", "))
                    } else {
                        format!("host {host}: link up (joints {})", on.join(", "))
                    };
                    self.log.line(self.rec.time(), &what);
                    continue;
                }
                _ => continue, // the launcher's own events are logged where they happen
            };
            let t = if e.tick > 0 { e.tick as f64 * self.rec.period() } else { self.rec.time() };
            self.log.line(t, &format!("joint {}: {what}", e.joint));
        }
    }

    /// Answer `neuromesh ctl` requests; true if asked to stop the mesh.
    fn serve_control(&mut self) -> anyhow::Result<bool> {
        let mut stop = false;
        while let Some(req) = self.watch.control.receive().context("launcher: mesh/control")? {
            let r = *req.payload();
            if matches!(r.command, ctl_command::MOVE | ctl_command::FOLLOW | ctl_command::HOLD) {
                self.forward_motion(req, &r)?;
                continue;
            }
            if r.command == ctl_command::SET {
                self.forward_tune(req, &r);
                continue;
            }
            let (ok, message) = match r.command {
                ctl_command::STATUS => (true, String::new()),
                ctl_command::KILL => flat(self.sup.kill(r.joint)),
                ctl_command::RESTART => flat(self.sup.restart(r.joint)),
                ctl_command::STOP => {
                    stop = true;
                    (true, "stopping the mesh".to_string())
                }
                other => (false, format!("unknown command {other}")),
            };
            if !message.is_empty() {
                self.log.line(self.rec.time(), &format!("ctl: {message}"));
            }
            let _ = req.send_copy(self.response(ok, &message));
        }
        Ok(stop)
    }

    /// The answer to a ctl request: the mesh's status and `message`.
    fn response(&self, ok: bool, message: &str) -> CtlResponse {
        let (processes, count) = self.sup.status(self.rec.fallback_ticks());
        CtlResponse {
            ok: ok as u32,
            count,
            tick: self.rec.received.saturating_sub(1),
            processes,
            message: ipc_types::put_str(message),
        }
    }

    /// Send a motion command on to the reference generator (one at a time);
    /// [`Launcher::serve_motion`] answers when it has.
    fn forward_motion(
        &mut self,
        req: ActiveRequest<Ipc, CtlRequest, (), CtlResponse, ()>,
        r: &CtlRequest,
    ) -> anyhow::Result<()> {
        let what = describe_motion(&r.motion);
        if self.motion.is_some() {
            let _ = req.send_copy(
                self.response(false, &format!("{what} refused: another motion command is being applied; try again")),
            );
            return Ok(());
        }
        match self.watch.motion.send_copy(r.motion) {
            Ok(reply) => self.motion = Some(PendingMotion::new(req, reply, what, ())),
            Err(e) => {
                let _ = req.send_copy(
                    self.response(false, &format!("{what} refused: cannot reach the reference generator: {e:?}")),
                );
            }
        }
        Ok(())
    }

    /// The reference generator's answer to the pending motion command, if
    /// it came: an accepted command is applied to the recorded reference,
    /// logged and published on mesh/events; either way ctl hears of it.
    fn serve_motion(&mut self) -> anyhow::Result<()> {
        let Some((p, answer)) = Forwarded::done(&mut self.motion, "reference/motion")? else { return Ok(()) };
        let (ok, message) = match answer {
            None => (false, format!("{} refused: the reference generator did not answer within 5 s", p.what)),
            Some(a) if a.ok == 0 => (false, format!("{} refused: {}", p.what, ipc_types::get_str(&a.message))),
            Some(a) => match self.record_motion(&a) {
                Ok(()) => {
                    let t = |k: u64| k as f64 * self.rec.period();
                    let (start, end) = (a.start_tick, a.end_tick);
                    self.publish_at(start, event_kind::MOTION, 0, t(end));
                    (
                        true,
                        format!(
                            "{}: starts at t = {:.3} s (tick {start}), ends at t = {:.3} s (tick {end})",
                            p.what,
                            t(start),
                            t(end)
                        ),
                    )
                }
                // The generator follows it; the figures would not: stop rather than report a wrong MSE.
                Err(e) => {
                    bail!("{} accepted by the reference generator, but the launcher cannot apply it: {e}", p.what)
                }
            },
        };
        self.log.line(self.rec.time(), &format!("ctl: {message}"));
        let _ = p.ctl.send_copy(self.response(ok, &message));
        Ok(())
    }

    /// Apply accepted command `a` (from the run's motion.json) to the reference the figures are taken against.
    fn record_motion(&mut self, a: &MotionReply) -> anyhow::Result<()> {
        let file = nm_reference::motion_file(&self.resolved);
        let edits = nm_reference::read_edits(&file)?;
        let edit = edits.get(a.edit as usize).with_context(|| format!("{}: no command {}", file.display(), a.edit))?;
        self.rec.apply(edit).map_err(|e| anyhow::anyhow!(e))
    }
}

/// Mark every process announced on mesh/ready as up; whether one of `kind`
/// announced itself (it stops at that one; the rest stay for the next call).
fn take_ready(watch: &Watch, sup: &mut Supervisor, kind: Option<u32>) -> anyhow::Result<bool> {
    while let Some(r) = watch.ready.receive().context("launcher: mesh/ready")? {
        sup.mark_ready(r.pid);
        if Some(r.kind) == kind {
            return Ok(true);
        }
    }
    Ok(false)
}

/// A motion command in words, for ctl and events.log.
fn describe_motion(m: &MotionRequest) -> String {
    match m.command {
        ctl_command::MOVE => {
            let to: Vec<String> = m.to[..(m.count as usize).min(m.to.len())].iter().map(|q| q.to_string()).collect();
            format!("move to [{}] over {} s", to.join(", "), m.duration)
        }
        ctl_command::FOLLOW => format!("follow {} (blend {} s)", ipc_types::get_str(&m.path), m.duration),
        _ => format!("hold (come to rest over {} s)", nm_reference::hold_duration(m.duration)),
    }
}

fn flat(r: Result<String, String>) -> (bool, String) {
    match r {
        Ok(m) => (true, m),
        Err(m) => (false, m),
    }
}
