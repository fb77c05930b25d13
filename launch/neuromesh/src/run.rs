//! `neuromesh run`: start a mesh from a launch file, watch it, write the results.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use ipc_types::iceoryx2::port::{listener::Listener, subscriber::Subscriber};
use ipc_types::mesh::{remove_mesh_files, Ipc};
use ipc_types::{process_kind, Mesh, PlantState, Ready};
use nm_config::Launch;
use nm_runtime::{monotonic_ns, stop_requested};

use crate::children::{describe, spawn, stop_all, MeshChild};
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
    /// Mesh name (default: the launch file's name plus a random suffix). Selects the
    /// iceoryx2 prefix, so meshes with different names never see each other.
    #[arg(long)]
    pub mesh: Option<String>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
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
}

pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    let launch = resolve(args)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let resolved = args.out.join("launch.resolved.toml");
    std::fs::write(&resolved, launch.to_toml()).with_context(|| format!("cannot write {}", resolved.display()))?;
    let mesh_name = mesh_name(args)?;
    println!("mesh: {mesh_name}");
    let result = run_mesh(args, &launch, &mesh_name, &resolved);
    remove_mesh_files(&mesh_name);
    result
}

fn run_mesh(args: &RunArgs, launch: &Launch, mesh_name: &str, resolved: &Path) -> anyhow::Result<()> {
    let mesh = Mesh::join(mesh_name, "launcher")?;
    let watch = Watch {
        plant: mesh.plant_state()?.subscriber_builder().create().context("launcher: plant/state")?,
        plant_tick: mesh.plant_tick()?.listener_builder().create().context("launcher: plant/tick")?,
        ready: mesh.ready()?.subscriber_builder().create().context("launcher: mesh/ready")?,
    };
    let trajectory = nm_reference::trajectory(launch);
    let mut rec = Recorder::new(launch, trajectory, &args.out)?;
    let mut children = Vec::new();
    let outcome = start_and_watch(args, launch, &mesh, &watch, resolved, &mut children, &mut rec);
    stop_all(&mut children, Duration::from_secs(3));
    drain(&watch, &mut rec)?;
    let (joints, run) = rec.finish(launch, mesh_name)?;
    write_results(&args.out, &joints, &run)?;
    println!("{}", table(&joints, &run));
    println!("results: {}", args.out.join("results.json").display());
    outcome?;
    if !run.complete {
        bail!("run incomplete: {} of {} ticks received, {} lost", run.ticks_received, run.ticks_expected, run.lost_samples);
    }
    Ok(())
}

/// Start the gateway, wait until it is up, then the reference and the joints
/// (so the gateway's subscriber sees their announcements), then watch until
/// the gateway finishes or something fails.
fn start_and_watch(
    args: &RunArgs,
    launch: &Launch,
    mesh: &Mesh,
    watch: &Watch,
    resolved: &Path,
    children: &mut Vec<MeshChild>,
    rec: &mut Recorder,
) -> anyhow::Result<()> {
    let name = mesh.name();
    children.push(spawn("gateway", "gateway", name, resolved, &[])?);
    wait_ready(watch, children, process_kind::GATEWAY)?;
    children.push(spawn("reference", "reference", name, resolved, &[])?);
    for j in 1..=launch.joint.len() {
        children.push(spawn(&format!("joint {j}"), "joint", name, resolved, &["--joint".into(), j.to_string()])?);
    }
    let pids: Vec<String> = children.iter().map(|c| format!("{} {}", c.name, c.pid())).collect();
    println!("processes: {}", pids.join(", "));
    let mut progress = Progress::new(launch.ticks(), !args.quiet);
    let mut last_cleanup = monotonic_ns();
    loop {
        let _ = watch.plant_tick.timed_wait(|_| {}, Duration::from_millis(50));
        let before = rec.received;
        drain(watch, rec)?;
        if before == 0 && rec.received > 0 {
            println!("running: every process is up, the plant is ticking");
        }
        progress.show(rec.received);
        if stop_requested() {
            progress.done();
            bail!("interrupted: the mesh was stopped at tick {}", rec.received);
        }
        for c in children.iter_mut() {
            // A controller exits 0 once it has answered the last tick, which
            // may be seen before the gateway's own exit: a success is an end.
            match c.poll() {
                Some(s) if s.success() && c.name != "gateway" => {}
                Some(s) if s.success() => {
                    progress.done();
                    return Ok(());
                }
                Some(s) => {
                    progress.done();
                    bail!("{} (pid {}) stopped unexpectedly: {}", c.name, c.pid(), describe(s));
                }
                None => {}
            }
        }
        if monotonic_ns() - last_cleanup > 1_000_000_000 {
            mesh.cleanup_dead_nodes();
            last_cleanup = monotonic_ns();
        }
    }
}

/// Wait until a process of `kind` announces itself; fail if a child dies first.
fn wait_ready(watch: &Watch, children: &mut [MeshChild], kind: u32) -> anyhow::Result<()> {
    let give_up = monotonic_ns() + 30_000_000_000;
    loop {
        while let Some(r) = watch.ready.receive().context("launcher: mesh/ready")? {
            if r.kind == kind {
                return Ok(());
            }
        }
        for c in children.iter_mut() {
            if let Some(status) = c.poll() {
                bail!("{} (pid {}) stopped during start-up: {}", c.name, c.pid(), describe(status));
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
