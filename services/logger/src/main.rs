//! `nm-logger`: the mesh made visible in the rerun viewer, and recorded.
//!
//! A process of its own (the only one that links rerun), started by
//! `neuromesh run` when the launch file or the command line asks for a
//! viewer or a recording. It only *subscribes*: `plant/state` (every tick:
//! per joint the measured and true position, velocity, torque, the
//! identifier's estimate, identification error and EKF health) and
//! `mesh/events`; it never publishes to the control path, so a slow or
//! killed logger cannot delay a tick. When it falls behind, iceoryx2 drops
//! the oldest samples of its subscription (4096 ticks of slack); it counts
//! every lost tick and says so in its log and in the recording.
//!
//! Sinks (any together): a `.rrd` file (`--save`), a gRPC server viewers
//! connect to (`--serve`, also hosting the web viewer), a running viewer
//! (`--connect`), a spawned local viewer (`--spawn`). The scalars of every
//! tick go into the recording in column batches (`--batch` ticks); the 3D
//! arm at a display rate (`--arm-rate`).

#![forbid(unsafe_code)]

mod layout;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::Parser;
use ipc_types::{event_kind, joint_mode, plant_fault, state_flags, Mesh, PlantState};
use rerun::{RecordingStream, TimeColumn};

#[derive(Debug, Parser)]
#[command(
    name = "nm-logger",
    version,
    about = "The neuromesh logger: shows a running mesh live in the rerun viewer and records it (started by `neuromesh run`)"
)]
struct Args {
    /// The mesh to watch.
    #[arg(long)]
    mesh: String,
    /// The mesh's resolved launch file (robot, reference, limits, and its
    /// `[viewer]`: where the data goes, at what rates; docs/viewer.md). A
    /// relative `viewer.save` is taken beside this file (the run's --out).
    #[arg(long)]
    launch: PathBuf,
    /// Memory the gRPC server keeps for late viewers (oldest dropped first).
    #[arg(long, default_value = "512MiB")]
    server_memory: String,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    nm_runtime::exit_code("nm-logger", run(&args))
}

/// Where the data goes: the recording (every tick) and the live viewers
/// (every `every`-th tick), each a stream of its own with its own columns.
struct Out {
    rec: RecordingStream,
    cols: Columns,
    every: u64,
}

fn stream(args: &Args, sinks: Vec<Box<dyn rerun::sink::LogSink>>) -> anyhow::Result<RecordingStream> {
    rerun::RecordingStreamBuilder::new("neuromesh")
        .recording_id(args.mesh.clone())
        .batcher_config(rerun::log::ChunkBatcherConfig::LOW_LATENCY)
        .set_sinks(sinks)
        .context("cannot open the rerun recording stream")
}

/// The recording, and the live sinks asked for (with the web viewer's server, kept alive).
fn open_streams(
    args: &Args,
    v: &nm_config::ViewerSection,
    n: usize,
    period: f64,
    currents: bool,
) -> anyhow::Result<(Vec<Out>, Option<impl Drop>)> {
    let mut outs = Vec::new();
    let beside = args.launch.parent().unwrap_or(std::path::Path::new("."));
    if let Some(path) = v.save.as_ref().map(|s| beside.join(s)) {
        let sink = rerun::sink::FileSink::new(&path).with_context(|| format!("cannot record to {}", path.display()))?;
        outs.push(Out { rec: stream(args, vec![Box::new(sink)])?, cols: Columns::new(n, v.batch, currents), every: 1 });
    }
    let mut live: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
    let mut web = None;
    if let Some(port) = v.serve.then_some(v.port) {
        let memory_limit =
            rerun::MemoryLimit::parse(&args.server_memory).map_err(|e| anyhow::anyhow!("--server-memory: {e}"))?;
        let options = rerun::ServerOptions { memory_limit, ..Default::default() };
        let sink = rerun::grpc_server::GrpcServerSink::new(&v.bind, port, options)
            .with_context(|| format!("cannot serve on {}:{port}", v.bind))?;
        let url = format!("rerun+http://{}:{port}/proxy", v.bind);
        live.push(Box::new(sink));
        if v.web_port > 0 {
            let config = rerun::web_viewer::WebViewerConfig {
                bind_ip: v.bind.clone(),
                web_port: v.web_port.into(),
                connect_to: vec![url.clone()],
                open_browser: false,
                ..Default::default()
            };
            let server = rerun::serve_web_viewer(config)
                .with_context(|| format!("cannot serve the web viewer on {}:{}", v.bind, v.web_port))?;
            let encoded = percent_encoding::utf8_percent_encode(&url, percent_encoding::NON_ALPHANUMERIC);
            println!("nm-logger: web viewer: http://{}:{}/?url={encoded}", v.bind, v.web_port);
            web = Some(server);
        }
        println!("nm-logger: serving {url} (rerun --connect {url})");
    }
    if let Some(url) = &v.connect {
        let uri = url.parse().map_err(|e| anyhow::anyhow!("--connect {url}: {e}"))?;
        live.push(Box::new(rerun::sink::GrpcSink::new(uri)));
    }
    if v.spawn {
        let opts = rerun::SpawnOptions::default();
        rerun::spawn(&opts).context(
            "cannot start a local viewer (is the `rerun` executable on PATH? pip install rerun-sdk==0.36.3)",
        )?;
        let url = format!("rerun+http://{}/proxy", opts.connect_addr());
        live.push(Box::new(rerun::sink::GrpcSink::new(url.parse().map_err(|e| anyhow::anyhow!("{url}: {e}"))?)));
    }
    if !live.is_empty() {
        let every = ((1.0 / (period * v.display_rate)).round() as u64).max(1);
        println!(
            "nm-logger: live viewers get every {every}. tick ({:.0} Hz); the recording gets them all",
            1.0 / (period * every as f64)
        );
        outs.push(Out { rec: stream(args, live)?, cols: Columns::new(n, v.batch, currents), every });
    }
    if outs.is_empty() {
        bail!("{}: its [viewer] asks for nothing (save, serve, connect or spawn)", args.launch.display());
    }
    Ok((outs, web))
}

/// Per-joint columns of the ticks not sent yet.
struct Columns {
    ticks: Vec<i64>,
    times: Vec<f64>,
    /// Per joint: (reference, measured, identifier), (tracking, identification,
    /// sliding surface), (torque, +limit, -limit), (trace P, weight norm),
    /// (velocity, its identifier estimate), mode,
    /// torque / limit (the overview's effort).
    position: Vec<Vec<f64>>,
    error: Vec<Vec<f64>>,
    torque: Vec<Vec<f64>>,
    ekf: Vec<Vec<f64>>,
    velocity: Vec<Vec<f64>>,
    mode: Vec<Vec<f64>>,
    effort: Vec<Vec<f64>>,
    /// Motor current, where the plant measures it (the serial ANAT; else left empty).
    current: Vec<Vec<f64>>,
    currents: bool,
}

impl Columns {
    fn new(n: usize, cap: usize, currents: bool) -> Self {
        let v = |k: usize| (0..n).map(|_| Vec::with_capacity(cap * k)).collect();
        Self {
            ticks: Vec::with_capacity(cap),
            times: Vec::with_capacity(cap),
            position: v(3),
            error: v(3),
            torque: v(3),
            ekf: v(2),
            velocity: v(2),
            mode: v(1),
            effort: v(1),
            current: v(usize::from(currents)),
            currents,
        }
    }

    fn len(&self) -> usize {
        self.ticks.len()
    }

    /// Add one tick of every joint, with each joint's reference position.
    fn push(&mut self, s: &PlantState, reference: &[f64], limits: &[f64]) {
        self.ticks.push(s.tick as i64);
        self.times.push(s.time);
        for (j, &qd) in reference.iter().enumerate() {
            self.position[j].extend([qd, s.q_meas[j], s.chi1[j]]);
            self.error[j].extend([s.q[j] - qd, s.ident_error[j], s.surface[j]]);
            self.torque[j].extend([s.u[j], limits[j], -limits[j]]);
            self.ekf[j].extend([s.trace_p[j], s.weight_norm[j]]);
            self.velocity[j].extend([s.dq_meas[j], s.chi2[j]]);
            self.mode[j].push(match s.mode[j] {
                joint_mode::CONTROLLER => 0.0,
                joint_mode::FALLBACK => 1.0,
                _ => 2.0,
            });
            self.effort[j].push(s.u[j] / limits[j]);
            if self.currents {
                self.current[j].push(s.current[j]);
            }
        }
    }

    /// Send every column and start again.
    fn send(&mut self, rec: &RecordingStream) -> anyhow::Result<()> {
        if self.ticks.is_empty() {
            return Ok(());
        }
        let rows = self.ticks.len();
        let index = || {
            [
                TimeColumn::new_sequence("tick", self.ticks.iter().copied()),
                TimeColumn::new_duration_secs("sim_time", self.times.iter().copied()),
            ]
        };
        let groups: [(&str, &mut Vec<Vec<f64>>, usize); 8] = [
            ("position", &mut self.position, 3),
            ("error", &mut self.error, 3),
            ("torque", &mut self.torque, 3),
            ("ekf", &mut self.ekf, 2),
            ("velocity", &mut self.velocity, 2),
            ("mode", &mut self.mode, 1),
            ("effort", &mut self.effort, 1),
            ("current", &mut self.current, 1),
        ];
        for (name, per_joint, k) in groups {
            if name == "current" && !self.currents {
                continue;
            }
            for (j, values) in per_joint.iter_mut().enumerate() {
                let scalars = rerun::Scalars::new(values.drain(..)).columns(std::iter::repeat_n(k, rows))?;
                rec.send_columns(format!("joints/{}/{name}", j + 1), index(), scalars)?;
            }
        }
        self.ticks.clear();
        self.times.clear();
        Ok(())
    }
}

/// An entity's series: its name, the series' names, colours and line widths (ui points).
type Series<'a> = (&'a str, &'a [&'a str], &'a [[u8; 3]], &'a [f32]);

/// Static styling: series names, colours and widths per entity (the torque
/// limits as thin lines), each joint's colour for its effort in the overview,
/// the arm's axes.
fn send_static(rec: &RecordingStream, n: usize, currents: bool) -> anyhow::Result<()> {
    let grey = [140, 140, 140];
    let series: [Series; 6] = [
        ("position", &["reference", "measured", "identifier"], &[grey, [31, 119, 180], [255, 127, 14]], &[1.5; 3]),
        (
            "error",
            &["tracking error", "identification error", "sliding surface"],
            &[[214, 39, 40], [148, 103, 189], [140, 86, 75]],
            &[1.5; 3],
        ),
        (
            "torque",
            &["applied", "+limit", "-limit"],
            &[[44, 160, 44], [170, 170, 170], [170, 170, 170]],
            &[1.5, 0.5, 0.5],
        ),
        ("ekf", &["trace P", "weight norm"], &[[23, 190, 207], [188, 189, 34]], &[1.5; 2]),
        ("velocity", &["measured velocity", "identifier"], &[[31, 119, 180], [255, 127, 14]], &[1.5; 2]),
        ("mode", &["0 controller, 1 fallback, 2 hand-back"], &[[227, 119, 194]], &[1.5]),
    ];
    for j in 1..=n {
        for (name, names, colors, widths) in series {
            let lines = rerun::SeriesLines::new()
                .with_names(names.iter().copied())
                .with_colors(colors.iter().map(|c| rerun::Color::from_rgb(c[0], c[1], c[2])))
                .with_widths(widths.iter().copied());
            rec.log_static(format!("joints/{j}/{name}"), &lines)?;
        }
        let effort = rerun::SeriesLines::new()
            .with_names([format!("joint {j}")])
            .with_colors([layout::joint_color(j)])
            .with_widths([1.5]);
        rec.log_static(format!("joints/{j}/effort"), &effort)?;
        if currents {
            let current = rerun::SeriesLines::new()
                .with_names(["motor current (A)"])
                .with_colors([rerun::Color::from_rgb(23, 190, 207)])
                .with_widths([1.5]);
            rec.log_static(format!("joints/{j}/current"), &current)?;
        }
    }
    rec.log_static("arm", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    Ok(())
}

/// Log `what` at `path` on every output, at tick `tick` (plant time `time`).
fn log_all(outs: &[Out], tick: u64, time: f64, path: &str, what: &dyn rerun::AsComponents) -> anyhow::Result<()> {
    for o in outs {
        o.rec.set_time_sequence("tick", tick as i64);
        o.rec.set_duration_secs("sim_time", time);
        o.rec.log(path, what)?;
    }
    Ok(())
}

fn describe_event(e: &ipc_types::MeshEvent) -> Option<(String, &'static str)> {
    let j = e.joint;
    Some(match e.kind {
        event_kind::FALLBACK_ENGAGED => (format!("joint {j}: deadline missed, fallback engaged"), "WARN"),
        event_kind::CONTROL_RESTORED => (format!("joint {j}: control handed back to the controller"), "INFO"),
        event_kind::PROCESS_EXITED if j > 0 => (format!("joint {j}: controller exited"), "ERROR"),
        event_kind::PROCESS_EXITED => ("a process exited".to_string(), "ERROR"),
        event_kind::PROCESS_RESTARTED => (format!("joint {j}: controller restarted (restart {})", e.value), "INFO"),
        event_kind::WARM_START => (format!("joint {j}: controller warm-started from tick {}", e.value), "INFO"),
        event_kind::COLD_START => (format!("joint {j}: controller started cold"), "INFO"),
        event_kind::PLANT_FAULT => {
            (format!("joint {j}: {}; motors stopped", plant_fault::describe(e.value as u32)), "CRITICAL")
        }
        event_kind::MOTION => (format!("motion command from tick {} until t = {:.3} s", e.tick, e.value), "INFO"),
        event_kind::GAIN_CHANGED => (
            format!("joint {j}: {} = {} from tick {} (ctl set)", ipc_types::gain_key(e.detail), e.value, e.tick),
            "INFO",
        ),
        event_kind::GAIN_RESTORED => (
            format!("joint {j}: controller started with {} = {} (ctl set)", ipc_types::gain_key(e.detail), e.value),
            "INFO",
        ),
        event_kind::HOST_LOST => (format!("host of joint {j}: link lost, its joints on their fallbacks"), "WARN"),
        event_kind::HOST_UP => (format!("host of joint {j}: link up"), "INFO"),
        event_kind::REJOIN => (format!("joint {j}: {}", event_kind::rejoin_text(e.value, e.detail)), "INFO"),
        event_kind::LIMIT_CROSSED => {
            (format!("joint {j}: {}; limit law", ipc_types::limit::crossing(e.detail, e.value)), "CRITICAL")
        }
        event_kind::CONTROLLER_STATUS if e.detail == 0 => (
            format!("joint {j}: from tick {}, {}", e.tick, ipc_types::command_status::describe(e.value as u32)),
            "WARN",
        ),
        event_kind::CONTROLLER_STATUS => (
            format!(
                "joint {j}: normal again after {} ticks to tick {} of: {}",
                e.detail,
                e.tick,
                ipc_types::command_status::describe(e.value as u32)
            ),
            "INFO",
        ),
        _ => return None,
    })
}

fn run(args: &Args) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity("nm-logger");
    let launch = nm_runtime::load_launch(&args.launch)?;
    let v = &launch.viewer;
    if v.batch == 0 || [v.arm_rate, v.display_rate].iter().any(|r| r.is_nan() || *r <= 0.0) {
        bail!("{}: viewer.batch, viewer.arm_rate and viewer.display_rate must be positive", args.launch.display());
    }
    let robot = launch.robot();
    let chain = robot.chain().map_err(|e| anyhow::anyhow!("robot {}: {e}", robot.name))?;
    let limits = robot.effort_limits();
    // The reference as followed: the launch file's, then each motion command
    // (re-read from the run's motion.json when its event arrives, before it starts).
    let mut trajectory = launch.trajectory();
    let n = launch.joint.len();
    let currents = launch.plant.backend == nm_config::Backend::Anat;
    let (mut outs, _web) = open_streams(args, v, n, launch.run.period, currents)?;
    for o in &outs {
        send_static(&o.rec, n, currents)?;
        layout::send(&o.rec, n, currents)?;
    }
    let mesh = Mesh::join(&args.mesh, "logger")?;
    let ctx = "logger: mesh services";
    let plant = mesh.plant_state()?.subscriber_builder().create().context(ctx)?;
    let wake = mesh.plant_tick()?.listener_builder().create().context(ctx)?;
    let events = mesh.events()?.subscriber_builder().create().context(ctx)?;
    // Subscribed: tell the launcher, which waits for this before the first tick.
    let _announcement = mesh.announce(ipc_types::process_kind::LOGGER, 0)?;
    println!("nm-logger: watching mesh {} ({n} joints)", args.mesh);
    let arm_every = Duration::from_secs_f64(1.0 / v.arm_rate);
    let (mut last_arm, mut next_tick, mut lost, mut done) = (Instant::now() - arm_every, None::<u64>, 0u64, false);
    let mut origins = vec![[0.0; 3]; n];
    let mut reference = vec![0.0; n];
    let mut latest: Option<PlantState> = None;
    while !done && !nm_runtime::stop_requested() {
        let _ = wake.timed_wait(|_| {}, Duration::from_millis(50));
        while let Some(s) = plant.receive().context("logger: plant/state")? {
            let s = *s;
            if let Some(expected) = next_tick {
                if s.tick > expected {
                    lost += s.tick - expected;
                    let what = format!(
                        "logger fell behind: {} ticks lost before tick {} ({lost} so far)",
                        s.tick - expected,
                        s.tick
                    );
                    eprintln!("nm-logger: {what}");
                    log_all(&outs, s.tick, s.time, "events", &rerun::TextLog::new(what).with_level("WARN"))?;
                }
            }
            next_tick = Some(s.tick + 1);
            for (j, qd) in reference.iter_mut().enumerate() {
                *qd = trajectory.position(j, s.time).unwrap_or(f64::NAN);
            }
            for o in outs.iter_mut().filter(|o| s.tick % o.every == 0) {
                o.cols.push(&s, &reference, &limits);
                // A batch spans `batch` mesh ticks on every stream, so live viewers stay as current as the recording.
                if o.cols.len() as u64 >= (v.batch as u64 / o.every).max(1) {
                    o.cols.send(&o.rec)?;
                }
            }
            done |= s.flags & state_flags::LAST_TICK != 0;
            latest = Some(s);
        }
        // The arm at display rate, and only for a state not drawn yet.
        if let Some(s) = (last_arm.elapsed() >= arm_every).then(|| latest.take()).flatten() {
            last_arm = Instant::now();
            chain.frame_origins(&s.q[..n], &mut origins);
            let points: Vec<[f32; 3]> = std::iter::once([0.0f32; 3])
                .chain(origins.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]))
                .collect();
            log_all(
                &outs,
                s.tick,
                s.time,
                "arm/links",
                &rerun::LineStrips3D::new([points.clone()]).with_radii([0.015]),
            )?;
            log_all(&outs, s.tick, s.time, "arm/joints", &rerun::Points3D::new(points).with_radii([0.03]))?;
        }
        while let Ok(Some(e)) = events.receive() {
            if e.kind == event_kind::MOTION {
                match nm_reference::followed(&launch, &args.launch) {
                    Ok(t) => trajectory = t,
                    Err(err) => eprintln!("nm-logger: {err:#}; the reference shown stays the one before"),
                }
            }
            if let Some((text, level)) = describe_event(&e) {
                log_all(
                    &outs,
                    e.tick,
                    e.tick as f64 * launch.run.period,
                    "events",
                    &rerun::TextLog::new(text).with_level(level),
                )?;
            }
        }
    }
    for o in outs.iter_mut() {
        o.cols.send(&o.rec)?;
    }
    if lost > 0 {
        eprintln!("nm-logger: {lost} ticks were lost in all (the logger could not keep up)");
    }
    for o in &outs {
        o.rec.flush_with_timeout(Duration::from_secs(10)).context("logger: flushing the recording")?;
    }
    println!("nm-logger: done, {} ticks logged, {lost} lost", next_tick.unwrap_or(0).saturating_sub(lost));
    Ok(())
}
