//! `neuromesh run`: start a mesh from a launch file, watch it, write the results.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use ipc_types::iceoryx2::port::{listener::Listener, publisher::Publisher, server::Server, subscriber::Subscriber};
use ipc_types::mesh::{remove_mesh_files, Ipc};
use ipc_types::{ctl_command, event_kind, process_kind, CtlRequest, CtlResponse, Mesh, MeshEvent, PlantState, Ready};
use nm_config::Launch;
use nm_runtime::{monotonic_ns, stop_requested};

use crate::children::{describe, stop_all, MeshChild};
use crate::supervise::{Happening, Supervisor};
use crate::record::{table, write_results, Recorder};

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
    /// Override the launch file's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Override the launch file's control period, s (benchmarks: e.g. 0.0001 for 10 kHz).
    #[arg(long)]
    pub period: Option<f64>,
    /// Mesh name (default: the launch file's name plus a random suffix). Selects the
    /// iceoryx2 prefix, so meshes with different names never see each other.
    #[arg(long)]
    pub mesh: Option<String>,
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

fn mesh_name(args: &RunArgs) -> anyhow::Result<String> {
    if let Some(m) = &args.mesh {
        if !ipc_types::names::valid_mesh_name(m) {
            bail!("--mesh {m:?}: use 1-48 characters of A-Z a-z 0-9 _ -");
        }
        return Ok(m.clone());
    }
    let stem = args.launch.file_stem().map_or("mesh".into(), |s| s.to_string_lossy().to_string());
    let stem: String = stem.chars().filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-').take(32).collect();
    let salt = (monotonic_ns() ^ ((std::process::id() as u64) << 20)) & 0xff_ffff;
    Ok(format!("{stem}-{salt:06x}"))
}

struct Watch {
    plant: Subscriber<Ipc, PlantState, ()>,
    plant_tick: Listener<Ipc>,
    ready: Subscriber<Ipc, Ready, ()>,
    events_in: Subscriber<Ipc, MeshEvent, ()>,
    events_out: Publisher<Ipc, MeshEvent, ()>,
    control: Server<Ipc, CtlRequest, (), CtlResponse, ()>,
}

/// Why the watch ended without an error.
enum End {
    /// The gateway ran the whole duration.
    Completed,
    /// `neuromesh ctl stop`.
    StoppedByCtl,
}

pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    let launch = resolve(args)?;
    // Every mesh process inherits the launcher's CPUs (and re-applies them once set up).
    nm_runtime::set_affinity(&launch.run.affinity).map_err(|e| anyhow::anyhow!("{}: run.affinity: {e}", args.launch.display()))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let resolved = args.out.join("launch.resolved.toml");
    std::fs::write(&resolved, launch.to_toml()).with_context(|| format!("cannot write {}", resolved.display()))?;
    // Snapshots are this run's own: never resume from an earlier run's.
    let snapshots = args.out.join("snapshots");
    let _ = std::fs::remove_dir_all(&snapshots);
    let mesh_name = mesh_name(args)?;
    refuse_running_mesh(&mesh_name)?;
    println!("mesh: {mesh_name}");
    let result = run_mesh(args, &launch, &mesh_name, &resolved, snapshots);
    remove_mesh_files(&mesh_name);
    result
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

fn open_watch(mesh: &Mesh) -> anyhow::Result<Watch> {
    let ctx = "launcher: mesh services";
    Ok(Watch {
        plant: mesh.plant_state()?.subscriber_builder().create().context(ctx)?,
        plant_tick: mesh.plant_tick()?.listener_builder().create().context(ctx)?,
        ready: mesh.ready()?.subscriber_builder().create().context(ctx)?,
        events_in: mesh.events()?.subscriber_builder().create().context(ctx)?,
        events_out: mesh.events()?.publisher_builder().create().context(ctx)?,
        control: mesh.control_create()?.server_builder().create().context(ctx)?,
    })
}

fn run_mesh(args: &RunArgs, launch: &Launch, mesh_name: &str, resolved: &Path, snapshots: PathBuf) -> anyhow::Result<()> {
    let mesh = Mesh::join(mesh_name, "launcher")?;
    let watch = open_watch(&mesh)?;
    let mut rec = Recorder::new(launch, nm_reference::trajectory(launch), &args.out)?;
    let mut log = EventLog::create(&args.out.join("events.log"))?;
    let mut sup = Supervisor::new(launch, mesh_name, resolved.to_path_buf(), snapshots);
    let mut device = None;
    let mut logger = None;
    let outcome = start_device(args, launch, mesh_name, resolved, &mut sup, &mut device)
        .and_then(|()| start_and_watch(args, launch, (&mesh, mesh_name, resolved), &watch, &mut sup, &mut rec, &mut log, &mut logger));
    sup.ending();
    stop_all(sup.children(), Duration::from_secs(3));
    // The logger finishes on its own after the last tick (flushing its
    // recording); only a run that ended otherwise stops it.
    if let Some(l) = logger.as_mut() {
        let until = monotonic_ns() + if outcome.is_ok() { 30_000_000_000 } else { 0 };
        while l.poll().is_none() && monotonic_ns() < until {
            std::thread::sleep(Duration::from_millis(20));
        }
        stop_all(vec![l], Duration::from_secs(10));
    }
    // The device last: the gateway's final zero-PWM frame must reach it.
    let device_status = device.as_mut().map(|d: &mut MeshChild| {
        stop_all(vec![&mut *d], Duration::from_secs(2));
        d.exited
    });
    drain(&watch, &mut rec)?;
    drain_events(&watch, &rec, &mut log);
    let (joints, run) = rec.finish(launch, mesh_name, &sup.joint_restarts())?;
    write_results(&args.out, &joints, &run)?;
    println!("{}", table(&joints, &run));
    println!("results: {}", args.out.join("results.json").display());
    let outcome = outcome.map_err(|e| match device_status {
        // A device that died on its own (not stopped by us) is part of the story.
        Some(Some(st)) if !st.success() => e.context(format!("the virtual ANAT device ended with {}", describe(st))),
        _ => e,
    });
    match outcome? {
        End::StoppedByCtl => println!("stopped by `neuromesh ctl stop` at tick {}", run.ticks_received),
        End::Completed if !run.complete => {
            bail!("run incomplete: {} of {} ticks received, {} lost", run.ticks_received, run.ticks_expected, run.lost_samples)
        }
        End::Completed => {}
    }
    Ok(())
}

/// Start the rerun logger (`nm-logger`, beside this executable) and wait
/// until it is subscribed, so it sees tick 0. It is never required: if it
/// cannot start, the run goes on without it and says so.
fn start_logger(args: &RunArgs, launch: &Launch, mesh: &str, resolved: &Path, watch: &Watch, sup: &mut Supervisor) -> anyhow::Result<Option<MeshChild>> {
    let v = &launch.viewer;
    let exe = std::env::current_exe().context("cannot find the neuromesh executable")?;
    let program = exe.with_file_name("nm-logger");
    if !program.exists() {
        eprintln!("neuromesh: the logger is not built ({} is missing): `cargo build --release -p nm-logger`; running without a viewer or recording", program.display());
        return Ok(None);
    }
    let mut a: Vec<String> = vec!["--mesh".into(), mesh.into(), "--launch".into(), resolved.display().to_string()];
    a.extend(["--batch".into(), v.batch.to_string(), "--arm-rate".into(), v.arm_rate.to_string(), "--bind".into(), v.bind.clone()]);
    a.extend(["--display-rate".into(), v.display_rate.to_string()]);
    if let Some(save) = &v.save {
        let path = args.out.join(save);
        a.extend(["--save".into(), path.display().to_string()]);
    }
    if v.serve {
        a.extend(["--serve".into(), v.port.to_string(), "--web-port".into(), v.web_port.to_string()]);
    }
    if let Some(url) = &v.connect {
        a.extend(["--connect".into(), url.clone()]);
    }
    if v.spawn {
        a.push("--spawn".into());
    }
    let mut child = crate::children::spawn_program("logger", &program, &a)?;
    let give_up = monotonic_ns() + 20_000_000_000;
    loop {
        while let Some(r) = watch.ready.receive().context("launcher: mesh/ready")? {
            sup.mark_ready(r.pid);
            if r.kind == process_kind::LOGGER {
                println!("logger: pid {}", child.pid());
                return Ok(Some(child));
            }
        }
        if let Some(st) = child.poll() {
            eprintln!("neuromesh: the logger stopped during start-up ({}); running without it", describe(st));
            return Ok(None);
        }
        if stop_requested() || monotonic_ns() > give_up {
            eprintln!("neuromesh: the logger did not come up within 20 s; running without it");
            stop_all(vec![&mut child], Duration::from_secs(2));
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// With `plant.serial.port = "virtual"`: start the virtual ANAT device, wait
/// for its tty, and point the gateway at it.
fn start_device(args: &RunArgs, launch: &Launch, mesh: &str, resolved: &Path, sup: &mut Supervisor, device: &mut Option<MeshChild>) -> anyhow::Result<()> {
    if launch.plant.backend != nm_config::Backend::Anat || launch.plant.serial.as_ref().is_none_or(|s| s.port != nm_config::VIRTUAL_PORT) {
        return Ok(());
    }
    let path_file = args.out.join("device.tty");
    let _ = std::fs::remove_file(&path_file);
    let extra = vec![
        "--path-file".to_string(),
        path_file.display().to_string(),
        "--report".to_string(),
        args.out.join("device.json").display().to_string(),
    ];
    let d = device.insert(crate::children::spawn("anat device", "anat-device", mesh, resolved, &extra)?);
    let give_up = monotonic_ns() + 10_000_000_000;
    loop {
        if let Ok(tty) = std::fs::read_to_string(&path_file) {
            println!("virtual ANAT device: pid {} on {tty}", d.pid());
            sup.gateway_args(vec!["--port".into(), tty]);
            return Ok(());
        }
        if let Some(st) = d.poll() {
            bail!("the virtual ANAT device stopped during start-up: {}", describe(st));
        }
        if stop_requested() || monotonic_ns() > give_up {
            bail!("the virtual ANAT device did not open its tty within 10 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Start the gateway, wait until it is up, then the reference and the joints
/// (so the gateway's subscriber sees their announcements), then watch until
/// the gateway finishes or something fails, supervising and answering `ctl`.
#[allow(clippy::too_many_arguments)]
fn start_and_watch(
    args: &RunArgs,
    launch: &Launch,
    (mesh, mesh_name, resolved): (&Mesh, &str, &Path),
    watch: &Watch,
    sup: &mut Supervisor,
    rec: &mut Recorder,
    log: &mut EventLog,
    logger: &mut Option<MeshChild>,
) -> anyhow::Result<End> {
    sup.start(0, false)?;
    wait_ready(watch, sup, process_kind::GATEWAY)?;
    if launch.viewer.enabled() {
        *logger = start_logger(args, launch, mesh_name, resolved, watch, sup)?;
    }
    for i in 1..sup.procs.len() {
        sup.start(i, false)?;
    }
    let pids: Vec<String> = sup.procs.iter().map(|p| format!("{} {}", p.name, p.child.as_ref().map_or(0, |c| c.pid()))).collect();
    println!("processes: {}", pids.join(", "));
    let mut progress = Progress::new(launch.ticks(), !args.quiet);
    let mut last_cleanup = monotonic_ns();
    let mut logger_reported = false;
    loop {
        let _ = watch.plant_tick.timed_wait(|_| {}, Duration::from_millis(20));
        let before = rec.received;
        drain(watch, rec)?;
        if before == 0 && rec.received > 0 {
            println!("running: every process is up, the plant is ticking");
        }
        progress.show(rec.received);
        drain_ready(watch, sup)?;
        drain_events(watch, rec, log);
        if serve_control(watch, sup, rec, log)? {
            progress.done();
            return Ok(End::StoppedByCtl);
        }
        if stop_requested() {
            progress.done();
            bail!("interrupted: the mesh was stopped at tick {}", rec.received);
        }
        let mut exited = false;
        for h in sup.poll(rec.time()) {
            match h {
                Happening::GatewayEnded(Ok(())) => {
                    progress.done();
                    return Ok(End::Completed);
                }
                Happening::GatewayEnded(Err(e)) => {
                    drain_events(watch, rec, log);
                    match &log.plant_fault {
                        Some(f) => bail!("gateway stopped the motors: {f} (gateway {e})"),
                        None => bail!("gateway stopped unexpectedly: {e}"),
                    }
                }
                Happening::Fatal(msg) => bail!("{msg}"),
                Happening::Exited { name, joint, fault, restart_in } => {
                    exited = true;
                    let then = restart_in.map_or(String::new(), |s| format!("; restarting in {s:.2} s"));
                    log.line(rec.time(), &format!("{name} exited: {fault}{then}"));
                    publish(watch, rec, event_kind::PROCESS_EXITED, joint, 0.0);
                }
                Happening::Restarted { name, joint, pid, restarts } => {
                    log.line(rec.time(), &format!("{name} restarted (pid {pid}, restart {restarts})"));
                    publish(watch, rec, event_kind::PROCESS_RESTARTED, joint, restarts as f64);
                }
            }
        }
        if let Some(st) = logger.as_mut().and_then(|l| l.poll().filter(|_| !logger_reported)) {
            logger_reported = true;
            log.line(rec.time(), &format!("logger exited ({}); the run goes on without it", describe(st)));
        }
        if exited || monotonic_ns() - last_cleanup > 1_000_000_000 {
            mesh.cleanup_dead_nodes();
            last_cleanup = monotonic_ns();
        }
    }
}

/// Wait until a process of `kind` announces itself; fail if a child dies first.
fn wait_ready(watch: &Watch, sup: &mut Supervisor, kind: u32) -> anyhow::Result<()> {
    let give_up = monotonic_ns() + 30_000_000_000;
    loop {
        while let Some(r) = watch.ready.receive().context("launcher: mesh/ready")? {
            sup.mark_ready(r.pid);
            if r.kind == kind {
                return Ok(());
            }
        }
        for p in sup.procs.iter_mut() {
            if let Some(status) = p.child.as_mut().and_then(|c| c.poll()) {
                bail!("{} stopped during start-up: {}", p.name, describe(status));
            }
        }
        if stop_requested() || monotonic_ns() > give_up {
            bail!("start-up did not complete (process kind {kind} never announced itself)");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn drain(watch: &Watch, rec: &mut Recorder) -> anyhow::Result<()> {
    while let Some(s) = watch.plant.receive().context("launcher: plant/state")? {
        rec.add(&s, monotonic_ns())?;
    }
    Ok(())
}

fn drain_ready(watch: &Watch, sup: &mut Supervisor) -> anyhow::Result<()> {
    while let Some(r) = watch.ready.receive().context("launcher: mesh/ready")? {
        sup.mark_ready(r.pid);
    }
    Ok(())
}

fn publish(watch: &Watch, rec: &Recorder, kind: u32, joint: u32, value: f64) {
    let tick = rec.received.saturating_sub(1);
    let _ = watch.events_out.send_copy(MeshEvent { tick, kind, joint, value });
}

/// Write the mesh's events into events.log and on standard output.
fn drain_events(watch: &Watch, rec: &Recorder, log: &mut EventLog) {
    while let Ok(Some(e)) = watch.events_in.receive() {
        let what = match e.kind {
            event_kind::FALLBACK_ENGAGED => "fallback engaged (command missed the deadline)".to_string(),
            event_kind::CONTROL_RESTORED => format!("control handed back to the controller ({} ticks under fallback so far)", e.value),
            event_kind::WARM_START => format!("controller warm-started from its snapshot of tick {}", e.value),
            event_kind::COLD_START if e.value > 0.0 => "controller started cold (its snapshot was refused)".to_string(),
            event_kind::COLD_START => "controller started cold".to_string(),
            event_kind::PLANT_FAULT => {
                let what = ipc_types::plant_fault::describe(e.value as u32);
                let f = if e.joint > 0 { format!("joint {}: {what}", e.joint) } else { what.to_string() };
                let t = e.tick as f64 * rec.period();
                log.line(t, &format!("plant fault at tick {}: {f}; motors stopped", e.tick));
                log.plant_fault = Some(f);
                continue;
            }
            _ => continue, // the launcher's own events are logged where they happen
        };
        let t = if e.tick > 0 { e.tick as f64 * rec.period() } else { rec.time() };
        log.line(t, &format!("joint {}: {what}", e.joint));
    }
}

/// Answer `neuromesh ctl` requests; true if asked to stop the mesh.
fn serve_control(watch: &Watch, sup: &mut Supervisor, rec: &Recorder, log: &mut EventLog) -> anyhow::Result<bool> {
    let mut stop = false;
    while let Some(req) = watch.control.receive().context("launcher: mesh/control")? {
        let r = *req.payload();
        let (ok, message) = match r.command {
            ctl_command::STATUS => (true, String::new()),
            ctl_command::KILL => flat(sup.kill(r.joint)),
            ctl_command::RESTART => flat(sup.restart(r.joint)),
            ctl_command::STOP => {
                stop = true;
                (true, "stopping the mesh".to_string())
            }
            other => (false, format!("unknown command {other}")),
        };
        if !message.is_empty() {
            log.line(rec.time(), &format!("ctl: {message}"));
        }
        let (processes, count) = sup.status(rec.fallback_ticks());
        let resp = CtlResponse {
            ok: ok as u32,
            count,
            tick: rec.received.saturating_sub(1),
            processes,
            message: ipc_types::put_str(&message),
        };
        let _ = req.send_copy(resp);
    }
    Ok(stop)
}

fn flat(r: Result<String, String>) -> (bool, String) {
    match r {
        Ok(m) => (true, m),
        Err(m) => (false, m),
    }
}

/// events.log in the run directory, echoed on standard output.
struct EventLog {
    file: std::io::BufWriter<std::fs::File>,
    /// The plant fault the gateway reported, if any.
    plant_fault: Option<String>,
}

impl EventLog {
    fn create(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self { file: std::io::BufWriter::new(file), plant_fault: None })
    }

    fn line(&mut self, t: f64, what: &str) {
        use std::io::Write;
        let line = format!("t = {t:9.4} s  {what}");
        println!("{line}");
        let _ = writeln!(self.file, "{line}");
        let _ = self.file.flush();
    }
}

/// A progress bar on a terminal, a line every few seconds otherwise.
struct Progress {
    total: u64,
    enabled: bool,
    tty: bool,
    last_ns: u64,
    started_ns: u64,
}

impl Progress {
    fn new(total: u64, enabled: bool) -> Self {
        let now = monotonic_ns();
        Self { total, enabled, tty: std::io::stderr().is_terminal(), last_ns: now, started_ns: now }
    }

    fn show(&mut self, done: u64) {
        let now = monotonic_ns();
        let every = if self.tty { 200_000_000 } else { 5_000_000_000 };
        if !self.enabled || now - self.last_ns < every || now - self.started_ns < 1_000_000_000 {
            return;
        }
        self.last_ns = now;
        let frac = done as f64 / self.total.max(1) as f64;
        let rate = done as f64 / ((now - self.started_ns) as f64 / 1e9);
        if self.tty {
            let filled = (frac * 30.0) as usize;
            eprint!("\r[{}{}] {:>5.1}%  tick {done}/{}  {rate:.0} ticks/s ", "#".repeat(filled), "-".repeat(30 - filled.min(30)), 100.0 * frac, self.total);
        } else {
            eprintln!("progress: {:.1}% (tick {done}/{}, {rate:.0} ticks/s)", 100.0 * frac, self.total);
        }
    }

    fn done(&mut self) {
        if self.enabled && self.tty && monotonic_ns() - self.started_ns >= 1_000_000_000 {
            eprintln!();
        }
    }
}
