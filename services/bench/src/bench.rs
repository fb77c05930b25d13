//! `neuromesh bench` (this package's `nm-bench`): the mesh measured beside what it must be compared with,
//! in one run, written to `<out>/performance.json` (docs/performance.md).
//!
//! Cases:
//! * `os-floor` — a bare one-byte pipe ping-pong between this process and N
//!   sleeping peer processes, paced like a realtime tick: the least any
//!   sleeping multi-process design can cost here;
//! * `iceoryx2` — the real mesh (`neuromesh run`) in realtime at the robot's
//!   period and at 10 kHz, and in lockstep;
//! * `uds` — the same plant, controllers and mixing over Unix-domain sockets
//!   (`crate::uds`);
//! * `inprocess` — the same launch file in one process (`neuromesh sim`),
//!   the throughput bound, and the per-step compute of each scheme;
//!
//! each realtime case idle and with a CPU hog process beside it, the 7-joint
//! 1 kHz case under each scheduling knob, and a long 7-joint run.
//!
//! Every case runs under the same knobs on every transport (the ping-pong
//! peers under SCHED_FIFO when the mesh is). A tick counts as missed when its
//! round trip ends later than 0.8 T after the tick's due time (the mesh's
//! default deadline). Context switches per tick come from getrusage over the
//! case's whole process tree.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{bail, Context};
use serde::Serialize;

use nm_config::{Placement, Wakeup};
use nm_runtime::Histogram;

/// Arguments of `neuromesh bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Directory for performance.json and the runs' own output.
    #[arg(long)]
    pub out: PathBuf,
    /// A smoke run: short cases (the figures are not for reports).
    #[arg(long)]
    pub quick: bool,
    /// Only the mesh across hosts: a remote joint over Zenoh (loopback, and
    /// veth between two network namespaces where this may make them) beside
    /// the same robot on one host (the same as `--only remote`).
    #[arg(long)]
    pub remote_only: bool,
    /// Only these parts of the run (repeatable, or comma-separated), e.g.
    /// `--only lockstep` to compare throughputs in two minutes; every part
    /// when not given.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub only: Vec<Part>,
}

/// The parts of a bench run, in the order they run (`--only`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    /// The round trip of every robot at its period and at 10 kHz, idle and beside a hog.
    RoundTrip,
    /// 7 joints at 1 kHz under each scheduling knob.
    Knobs,
    /// Lockstep throughput against the one-process bound.
    Lockstep,
    /// The per-step compute of each scheme on each robot.
    Steps,
    /// The long run: 7 joints at 1 kHz for 60 s.
    Long,
    /// A remote joint over Zenoh.
    Remote,
}

impl BenchArgs {
    /// Whether this run measures `part`.
    fn runs(&self, part: Part) -> bool {
        if self.remote_only {
            return part == Part::Remote || self.only.contains(&part);
        }
        self.only.is_empty() || self.only.contains(&part)
    }
}

/// One measured case of performance.json.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    pub case: String,
    pub transport: &'static str,
    pub joints: usize,
    pub mode: &'static str,
    pub period_us: f64,
    pub load: &'static str,
    pub p50_us: Option<f64>,
    pub p99_us: Option<f64>,
    pub p999_us: Option<f64>,
    pub max_us: Option<f64>,
    pub ticks_per_s: Option<f64>,
    pub deadline_misses: Option<u64>,
    /// The scheduling knobs of the case (`Knobs::name`).
    pub knobs: &'static str,
    /// Voluntary context switches (a process going to sleep to be woken
    /// again) per tick, over every process of the case.
    pub wakeups_per_tick: Option<f64>,
    /// Involuntary context switches (preemptions) per tick, over every process.
    pub preemptions_per_tick: Option<f64>,
    /// Lockstep: the throughput of every run of the case, ascending (the
    /// case's figures are the median run's).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub ticks_per_s_runs: Vec<f64>,
    /// Realtime, a robot at its own period, idle: the round-trip p50 of
    /// every run of the case, ascending (the case's figures are the run of
    /// median p50).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub p50_us_runs: Vec<f64>,
}

impl Case {
    /// A case with no figures yet.
    #[allow(clippy::too_many_arguments)]
    fn new(
        case: String,
        transport: &'static str,
        joints: usize,
        mode: &'static str,
        period: f64,
        load: &'static str,
        knobs: &'static str,
    ) -> Self {
        Self {
            case,
            transport,
            joints,
            mode,
            period_us: period * 1e6,
            load,
            p50_us: None,
            p99_us: None,
            p999_us: None,
            max_us: None,
            ticks_per_s: None,
            deadline_misses: None,
            knobs,
            wakeups_per_tick: None,
            preemptions_per_tick: None,
            ticks_per_s_runs: Vec::new(),
            p50_us_runs: Vec::new(),
        }
    }

    /// The figures of a mesh run: its run.json `run` (round trip, ticks/s)
    /// and the worst joint's misses from its results.json in `dir`.
    fn with_run(self, run: &serde_json::Value, dir: &Path) -> anyhow::Result<Self> {
        let rt = &run["round_trip_us"];
        Ok(Case {
            p50_us: rt["p50"].as_f64(),
            p99_us: rt["p99"].as_f64(),
            p999_us: rt["p999"].as_f64(),
            max_us: rt["max"].as_f64(),
            ticks_per_s: run["ticks_per_second"].as_f64(),
            deadline_misses: Some(misses_of(dir)?),
            ..self
        })
    }

    /// The round-trip quantiles of `h` (none if it is empty).
    fn with_latency(mut self, h: &Histogram) -> Self {
        (self.p50_us, self.p99_us, self.p999_us) = (h.quantile_us(0.5), h.quantile_us(0.99), h.quantile_us(0.999));
        self.max_us = self.p50_us.map(|_| h.max_us());
        self
    }
}

/// The per-tick wake-ups the mesh can run with (`run.wakeup`), measured side by side.
const WAKEUPS: [Wakeup; 2] = [Wakeup::Event, Wakeup::Futex];

/// A mesh case's `transport`: iceoryx2 for every payload, and its wake-up.
fn transport_of(w: Wakeup) -> &'static str {
    match w {
        Wakeup::Event => "iceoryx2",
        Wakeup::Futex => "iceoryx2-futex",
    }
}

/// "round trip 7 joints" in realtime, "throughput 7 joints" in lockstep.
fn mesh_case_name(n: usize, mode: &str) -> String {
    format!("{} {n} joints", if mode == "lockstep" { "throughput" } else { "round trip" })
}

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
const KNOB_SETS: [Knobs; 6] = [
    DEFAULT_KNOBS,
    Knobs { name: "normal-sched", rt_priority: 0, ..DEFAULT_KNOBS },
    Knobs { name: "spread", placement: Placement::Spread, ..DEFAULT_KNOBS },
    Knobs { name: "spread+normal-sched", rt_priority: 0, placement: Placement::Spread, ..DEFAULT_KNOBS },
    Knobs { name: "mlockall", mlockall: true, ..DEFAULT_KNOBS },
    Knobs { name: "spin-100us", spin_us: 100.0, ..DEFAULT_KNOBS },
];

/// Ticks of each lockstep run.
const LOCKSTEP_TICKS: f64 = 20_000.0;

/// Runs of each lockstep case (the median is kept).
const LOCKSTEP_ROUNDS: usize = 5;

/// Runs of each realtime case at a robot's own period, idle (the run of
/// median p50 is kept): the cases the targets compare, which swung
/// by ±30 % between single runs.
const ROUND_TRIP_ROUNDS: usize = 3;

/// Of repeated runs of one case, the run of median `key`, and every run's
/// `key` ascending.
fn median_by(mut runs: Vec<Case>, key: fn(&Case) -> Option<f64>) -> (Case, Vec<f64>) {
    runs.sort_by(|a, b| key(a).unwrap_or(0.0).total_cmp(&key(b).unwrap_or(0.0)));
    let all: Vec<f64> = runs.iter().filter_map(key).collect();
    (runs.swap_remove(runs.len() / 2), all)
}

/// `rounds` rounds of `round` (one run of each transport of a case, in
/// turn), as each transport's runs.
fn in_turns(rounds: usize, mut round: impl FnMut() -> anyhow::Result<Vec<Case>>) -> anyhow::Result<Vec<Vec<Case>>> {
    let mut runs: Vec<Vec<Case>> = Vec::new();
    for _ in 0..rounds {
        let cases = round()?;
        runs.resize_with(cases.len(), Vec::new);
        for (i, c) in cases.into_iter().enumerate() {
            runs[i].push(c);
        }
    }
    Ok(runs)
}

/// Of repeated lockstep runs, the run of median throughput, with every
/// run's throughput beside it (`ticks_per_s_runs`).
fn median_run(runs: Vec<Case>) -> Case {
    let (median, all) = median_by(runs, |c| c.ticks_per_s);
    Case { ticks_per_s_runs: all, ..median }
}

/// Of repeated realtime runs, the run of median p50, with every run's p50
/// beside it (`p50_us_runs`; none for a single run).
fn median_latency_run(runs: Vec<Case>) -> Case {
    let repeated = runs.len() > 1;
    let (median, all) = median_by(runs, |c| c.p50_us);
    Case { p50_us_runs: if repeated { all } else { Vec::new() }, ..median }
}

/// The knobs with the other placement, for the lockstep table's second column.
const SPREAD: Knobs = KNOB_SETS[2];

impl Knobs {
    /// The control CPUs this placement gives on this machine (empty:
    /// unpinned): the mesh, the floors and the UDS baseline all use them.
    fn cpus(&self) -> Vec<usize> {
        self.placement.control_cpus(&nm_runtime::allowed_cpus().unwrap_or_default())
    }

    fn apply_to(&self, l: &mut nm_config::Launch) {
        l.run.rt_priority = self.rt_priority;
        l.run.placement = self.placement;
        l.run.affinity = self.cpus();
        l.run.mlockall = self.mlockall;
        l.run.spin_us = self.spin_us;
    }
}

/// Context switches of this process and its waited-for descendants so far:
/// (voluntary, involuntary).
fn context_switches() -> (u64, u64) {
    let mut total = (0, 0);
    for of in [nm_runtime::UsageOf::This, nm_runtime::UsageOf::Children] {
        let (voluntary, involuntary) = nm_runtime::context_switches(of);
        total.0 += voluntary;
        total.1 += involuntary;
    }
    total
}

/// Measure one case: the case's own figures, plus its context switches per tick.
fn counted(ticks: impl FnOnce(&Case) -> f64, f: impl FnOnce() -> anyhow::Result<Case>) -> anyhow::Result<Case> {
    let before = context_switches();
    let mut c = f()?;
    let after = context_switches();
    let t = ticks(&c);
    if t > 0.0 {
        c.wakeups_per_tick = Some((after.0 - before.0) as f64 / t);
        c.preemptions_per_tick = Some((after.1 - before.1) as f64 / t);
    }
    Ok(c)
}

/// This process's scheduling class, CPUs and memory locking, restored on drop
/// (a case that changes them for itself must not leak them into the next).
struct SchedGuard(nm_runtime::SchedState);

impl SchedGuard {
    /// Save this process's state, then pin it to `cpus` for the case.
    fn pin(cpus: &[usize]) -> anyhow::Result<Self> {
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

/// The `neuromesh` executable beside this one: the mesh (`run`) and the
/// one-process bound (`sim`) that the bench measures.
fn neuromesh() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the nm-bench executable")?.with_file_name("neuromesh");
    if !exe.exists() {
        bail!("{} is missing: `cargo build --release -p neuromesh`", exe.display());
    }
    Ok(exe)
}

/// The robots measured: launch file, joints, period.
const ROBOTS: [(&str, usize, f64); 3] =
    [("launch/two_dof.toml", 2, 0.0025), ("launch/anat_dnbc.toml", 5, 0.005), ("launch/pa10_dnbc.toml", 7, 0.001)];

pub fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let secs = if args.quick { 1.0 } else { 10.0 };
    let mut cases = Vec::new();
    let d = DEFAULT_KNOBS;
    let out = args.out.as_path();
    let rt = |launch, joints, period, load, knobs| Setup {
        out,
        launch,
        joints,
        period,
        secs,
        load,
        mode: "realtime",
        knobs,
    };
    // Lockstep: a number of ticks, not of seconds (10 s of the ANAT at 5 ms
    // were 2,000 ticks, 0.4 s of wall time: start-up and noise showed).
    let lockstep_ticks = if args.quick { 2_000.0 } else { LOCKSTEP_TICKS };
    let ls = |launch, joints, period: f64, knobs| Setup {
        secs: lockstep_ticks * period,
        mode: "lockstep",
        ..rt(launch, joints, period, "idle", knobs)
    };
    // Round trip: every robot at its period and at 10 kHz, idle and beside a
    // hog. At its own period and idle, ROUND_TRIP_ROUNDS runs of each, the
    // transports taking turns, and the run of median p50 kept.
    for load in ["idle", "hog"].into_iter().filter(|_| args.runs(Part::RoundTrip)) {
        let _hog = (load == "hog").then(Hog::start).transpose()?;
        for (launch, n, period) in ROBOTS {
            for p in [period, 1e-4] {
                let rounds = if p == period && load == "idle" && !args.quick { ROUND_TRIP_ROUNDS } else { 1 };
                let setup = rt(launch, n, p, load, d);
                let runs = in_turns(rounds, || {
                    let mut round = vec![os_floor(n, p, secs, load, d)?, futex_floor(n, p, secs, load, d)?];
                    for w in WAKEUPS {
                        round.push(mesh(&setup, w)?);
                    }
                    round.push(uds_mesh(&setup)?);
                    Ok(round)
                })?;
                cases.extend(runs.into_iter().map(median_latency_run));
            }
        }
    }
    // The knobs, one at a time: 7 joints at 1 kHz, idle.
    let (pa10, n7, p7) = ROBOTS[2];
    for k in KNOB_SETS.iter().skip(1).filter(|_| args.runs(Part::Knobs)) {
        cases.push(os_floor(n7, p7, secs, "idle", *k)?);
        cases.push(futex_floor(n7, p7, secs, "idle", *k)?);
        for w in WAKEUPS {
            cases.push(mesh(&rt(pa10, n7, p7, "idle", *k), w)?);
        }
        cases.push(uds_mesh(&rt(pa10, n7, p7, "idle", *k))?);
    }
    // Lockstep throughput against the one-process bound: each case
    // LOCKSTEP_ROUNDS times, the transports taking turns, and the median run
    // kept (one run of each swung by ±8 % on this shared machine, more than
    // the differences measured).
    let rounds = if args.quick { 1 } else { LOCKSTEP_ROUNDS };
    for (launch, n, period) in ROBOTS.into_iter().filter(|_| args.runs(Part::Lockstep)) {
        for k in [d, SPREAD] {
            let setup = ls(launch, n, period, k);
            let runs = in_turns(rounds, || {
                let mut round = WAKEUPS.iter().map(|w| mesh(&setup, *w)).collect::<anyhow::Result<Vec<_>>>()?;
                round.push(uds_mesh(&setup)?);
                Ok(round)
            })?;
            cases.extend(runs.into_iter().map(median_run));
        }
        let bound = in_turns(rounds, || Ok(vec![in_process(&args.out, launch, n, period)?]))?;
        cases.extend(bound.into_iter().map(median_run));
    }
    // Per-step compute of each scheme on each robot.
    for (launch, n, period) in ROBOTS.into_iter().filter(|_| args.runs(Part::Steps)) {
        for scheme_launch in
            [launch.to_string(), launch.replace("dnbc", "dnbs").replace("two_dof.toml", "two_dof_dnbs.toml")]
        {
            cases.extend(step_compute(&args.out, &scheme_launch, n, period, if args.quick { 1.0 } else { 5.0 })?);
        }
    }
    // The long run: 7 joints at 1 kHz, 60 s (misses and their causes in its run.json).
    let long = if args.quick { 5.0 } else { 60.0 };
    let long_knobs = Knobs { name: "default, long run", ..d };
    if args.runs(Part::Long) {
        cases.push(mesh(&Setup { secs: long, ..rt(pa10, n7, p7, "idle", long_knobs) }, Wakeup::default())?);
    }
    // The mesh across hosts: a remote joint over Zenoh, beside the same robot on one host.
    if args.runs(Part::Remote) {
        if !args.runs(Part::RoundTrip) {
            let (launch, n, period) = ROBOTS[0];
            cases.push(mesh(&rt(launch, n, period, "idle", d), Wakeup::Futex)?);
        }
        cases.extend(remote_joint(out, secs, "loopback")?);
        cases.extend(remote_joint(out, secs, "veth")?);
    }
    finish(out, &cases)
}

/// Write performance.json and print the table.
fn finish(out: &Path, cases: &[Case]) -> anyhow::Result<()> {
    let path = out.join("performance.json");
    std::fs::write(&path, serde_json::to_string_pretty(cases)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    print_table(cases);
    println!("written: {}", path.display());
    Ok(())
}

/// A remote joint over Zenoh (docs/distributed.md): launch/two_dof_remote.toml
/// in realtime at its period, joint 2's controller on host b, the two hosts
/// on loopback or (`via = "veth"`) in two network namespaces joined by a veth
/// pair (skipped, saying why, where they cannot be made). The round trip is
/// the whole tick's, as for the local mesh; the bridges' own share is in the
/// run's run.json (`remote_round_trip_us`).
fn remote_joint(out: &Path, secs: f64, via: &'static str) -> anyhow::Result<Option<Case>> {
    let ns = match via {
        "veth" => match nm_testkit::netns::Netns::create(5) {
            Ok(n) => Some(n),
            Err(e) => {
                eprintln!("bench: the remote joint over veth needs root and iproute2 ({e}); skipped");
                return Ok(None);
            }
        },
        _ => None,
    };
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let endpoint = format!("tcp/{}:{port}", ns.as_ref().map_or("127.0.0.1", |n| n.addr_a.as_str()));
    let dir = out.join(format!("remote-{via}"));
    std::fs::create_dir_all(&dir)?;
    let mut l = nm_runtime::load_launch(Path::new("launch/two_dof_remote.toml"))?;
    (l.run.clock, l.run.duration) = (nm_config::ClockMode::Realtime, secs);
    for h in l.hosts.values_mut() {
        for e in h.listen.iter_mut().chain(h.connect.iter_mut()) {
            e.clone_from(&endpoint);
        }
    }
    let file = dir.join("launch.variant.toml");
    std::fs::write(&file, l.to_toml())?;
    let key = format!("bench-remote-{}-{via}", std::process::id());
    let command = |host: &str| {
        let mut c = match &ns {
            Some(n) => {
                let [p, rest @ ..] = n.exec(host);
                let mut c = Command::new(p);
                c.args(rest).arg(neuromesh().unwrap_or_default());
                c
            }
            None => Command::new(neuromesh().unwrap_or_default()),
        };
        c.args(["run", "--quiet", "--mesh", &key, "--out"]).arg(dir.join(host)).arg(&file);
        c
    };
    let mut b = command("b").arg("--host").arg("b").stdout(Stdio::null()).spawn().context("cannot start host b")?;
    std::thread::sleep(std::time::Duration::from_secs(1));
    let a = command("a").output().context("cannot run host a")?;
    let _ = b.wait();
    if !a.status.success() {
        bail!("the mesh across hosts ({via}) failed: {}", String::from_utf8_lossy(&a.stderr));
    }
    let run = run_json(&dir.join("a"))?;
    Case::new(
        "round trip 2 joints, joint 2 remote".into(),
        if via == "veth" { "zenoh-veth" } else { "zenoh-loopback" },
        2,
        "realtime",
        l.run.period,
        "idle",
        "default",
    )
    .with_run(&run, &dir.join("a"))
    .map(Some)
}

fn opt(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(v) if v.abs() < 10.0 => format!("{v:.2}"),
        Some(v) => format!("{v:.0}"),
    }
}

fn print_table(cases: &[Case]) {
    println!("| case | transport | knobs | joints | mode | period µs | load | p50 µs | p99 µs | p99.9 µs | max µs | ticks/s | misses | wake-ups/tick | preempt./tick |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for c in cases {
        println!(
            "| {} | {} | {} | {} | {} | {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            c.case,
            c.transport,
            c.knobs,
            c.joints,
            c.mode,
            c.period_us,
            c.load,
            opt(c.p50_us),
            opt(c.p99_us),
            opt(c.p999_us),
            opt(c.max_us),
            opt(c.ticks_per_s),
            c.deadline_misses.map_or("-".into(), |m| m.to_string()),
            opt(c.wakeups_per_tick),
            opt(c.preemptions_per_tick)
        );
    }
}

/// A busy-looping process beside the measurement (killed on drop).
struct Hog(Child);

impl Hog {
    fn start() -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        Ok(Hog(Command::new(exe)
            .arg("peer")
            .arg("--hog")
            .stdin(Stdio::null())
            .spawn()
            .context("cannot start the CPU hog")?))
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Arguments of the hidden `nm-bench peer` (a ping-pong peer or a CPU hog).
#[derive(Debug, Clone, clap::Args)]
pub struct PeerArgs {
    /// Spin forever instead of answering pings.
    #[arg(long)]
    pub hog: bool,
    /// Answer futex broadcasts on this tick signal file instead of pipe bytes
    /// (the futex floor; `--joints` peers count their answers).
    #[arg(long)]
    pub futex: Option<PathBuf>,
    /// Peers answering the futex floor's broadcast.
    #[arg(long, default_value_t = 1)]
    pub joints: u32,
    /// SCHED_FIFO priority of a ping-pong peer (0: normal scheduling).
    #[arg(long, default_value_t = 20)]
    pub priority: i32,
}

/// Answer every byte on stdin with one byte on stdout, sleeping in read().
pub fn peer(args: &PeerArgs) -> anyhow::Result<()> {
    if args.hog {
        // An ordinary process, whatever its parent was running as.
        let _ = nm_runtime::set_normal_scheduling();
        let mut x = 0u64;
        loop {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
    // Like the mesh's controllers in realtime mode (where permitted).
    if args.priority > 0 {
        let _ = nm_runtime::set_realtime_priority(args.priority);
    }
    if let Some(path) = &args.futex {
        // Like a controller on the futex wake-up: sleep on the tick word,
        // answer each broadcast (the bench kills the peers at the end).
        let signal = nm_runtime::TickSignal::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let mut seen = signal.sequence();
        let parent = std::os::unix::process::parent_id();
        loop {
            signal.wait_tick(seen, std::time::Duration::from_millis(100));
            if std::os::unix::process::parent_id() != parent {
                return Ok(()); // the bench is gone
            }
            let now = signal.sequence();
            if now != seen {
                seen = now;
                signal.answered(args.joints);
            }
        }
    }
    let (mut input, mut output) = (std::io::stdin().lock(), std::io::stdout().lock());
    let mut b = [0u8; 1];
    while input.read_exact(&mut b).is_ok() {
        output.write_all(&b)?;
        output.flush()?;
    }
    Ok(())
}

/// The OS wake-up floor: one round of one byte out to each of `n` sleeping
/// peers and back per tick, paced at `period` on an absolute clock for
/// `secs`, under the case's knobs (priority, CPUs) like the mesh.
fn os_floor(n: usize, period: f64, secs: f64, load: &'static str, knobs: Knobs) -> anyhow::Result<Case> {
    let ticks = (secs / period) as u64;
    counted(
        |_| ticks as f64,
        || {
            let _restore = SchedGuard::pin(&knobs.cpus())?;
            let exe = std::env::current_exe()?;
            let mut peers: Vec<Child> = (0..n)
                .map(|_| {
                    Command::new(&exe)
                        .args(["peer", "--priority", &knobs.rt_priority.to_string()])
                        .stdin(Stdio::piped())
                        .stdout(Stdio::piped())
                        .spawn()
                })
                .collect::<Result<_, _>>()
                .context("cannot start the ping-pong peers")?;
            let mut ins: Vec<_> = peers.iter_mut().map(|p| p.stdin.take().unwrap()).collect();
            let mut outs: Vec<_> = peers.iter_mut().map(|p| p.stdout.take().unwrap()).collect();
            if knobs.rt_priority > 0 {
                let _ = nm_runtime::set_realtime_priority(knobs.rt_priority as i32);
            }
            let mut b = [0u8; 1];
            let (h, misses) = paced(ticks, period, |_| {
                for i in ins.iter_mut() {
                    i.write_all(&[1])?;
                }
                for o in outs.iter_mut() {
                    o.read_exact(&mut b)?;
                }
                Ok(true)
            })?;
            drop(ins);
            for mut p in peers {
                let _ = p.wait();
            }
            let case = Case::new(format!("round trip, {n} peers"), "os-floor", n, "realtime", period, load, knobs.name)
                .with_latency(&h);
            Ok(Case { deadline_misses: Some(misses), ..case })
        },
    )
}

/// Run `round` once per tick for `ticks` ticks, paced at `period` on an
/// absolute clock; `round` gets the end of its period (ns) and says whether
/// every peer answered, and only then is its round trip counted. A miss: a
/// round that ended later than 0.8 T after its due time (the mesh's deadline).
fn paced(
    ticks: u64,
    period: f64,
    mut round: impl FnMut(u64) -> anyhow::Result<bool>,
) -> anyhow::Result<(Histogram, u64)> {
    let (mut h, mut misses) = (Histogram::new(), 0);
    let period_ns = (period * 1e9) as u64;
    let start = nm_runtime::monotonic_ns();
    for k in 0..ticks {
        let due = start + k * period_ns;
        nm_runtime::sleep_until_ns(due);
        let t0 = nm_runtime::monotonic_ns();
        let answered = round(due + period_ns)?;
        let now = nm_runtime::monotonic_ns();
        misses += u64::from(now > due + period_ns * 8 / 10);
        if answered {
            h.add(now - t0);
        }
    }
    Ok((h, misses))
}

/// The futex-broadcast floor: the mesh's futex wake-up with nothing else —
/// one `FUTEX_WAKE` to `n` sleeping peer processes, each answering by the
/// count that wakes this process when the last is in (`TickSignal`; like
/// `../shared/tools/futex_floor.c`), paced like a realtime tick, under the
/// case's knobs. The least the futex wake-up can cost here.
fn futex_floor(n: usize, period: f64, secs: f64, load: &'static str, knobs: Knobs) -> anyhow::Result<Case> {
    let ticks = (secs / period) as u64;
    counted(
        |_| ticks as f64,
        || {
            let _restore = SchedGuard::pin(&knobs.cpus())?;
            let path = PathBuf::from(format!("/dev/shm/nm_bench_{}_futex_floor", std::process::id()));
            let signal =
                nm_runtime::TickSignal::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
            let exe = std::env::current_exe()?;
            let mut peers = Peers(Vec::new());
            for _ in 0..n {
                let child = Command::new(&exe)
                    .args(["peer", "--priority", &knobs.rt_priority.to_string(), "--joints", &n.to_string(), "--futex"])
                    .arg(&path)
                    .stdin(Stdio::null())
                    .spawn()
                    .context("cannot start the futex peers")?;
                peers.0.push(child);
            }
            if knobs.rt_priority > 0 {
                let _ = nm_runtime::set_realtime_priority(knobs.rt_priority as i32);
            }
            std::thread::sleep(std::time::Duration::from_millis(200)); // the peers asleep on the word
            let (h, misses) = paced(ticks, period, |deadline| {
                signal.reset_answers();
                signal.broadcast();
                loop {
                    let seen = signal.answers();
                    if seen >= n as u32 || nm_runtime::monotonic_ns() >= deadline {
                        return Ok(seen >= n as u32);
                    }
                    signal.wait_answers(seen, deadline);
                }
            })?;
            drop(peers);
            let _ = std::fs::remove_file(&path);
            let case =
                Case::new(format!("round trip, {n} peers"), "futex-floor", n, "realtime", period, load, knobs.name)
                    .with_latency(&h);
            Ok(Case { deadline_misses: Some(misses), ..case })
        },
    )
}

/// Peer processes, killed and reaped on drop (also when a case fails).
struct Peers(Vec<Child>);

impl Drop for Peers {
    fn drop(&mut self) {
        for c in self.0.iter_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One mesh case: which launch file, joints and period, for how long, beside
/// what load, in which clock mode, under which knobs; its output under `out`.
#[derive(Clone, Copy)]
struct Setup<'a> {
    out: &'a Path,
    launch: &'a str,
    joints: usize,
    period: f64,
    secs: f64,
    load: &'static str,
    mode: &'static str,
    knobs: Knobs,
}

impl Setup<'_> {
    /// The case's own directory: `what` (the transport) and its settings.
    fn dir(&self, what: &str) -> PathBuf {
        let k: String = self.knobs.name.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '-' }).collect();
        self.out.join(format!("{what}-{}-{:.0}us-{}-{}-{k}", self.joints, self.period * 1e6, self.mode, self.load))
    }

    /// A case of this setup with no figures yet.
    fn case(&self, transport: &'static str) -> Case {
        let name = mesh_case_name(self.joints, self.mode);
        Case::new(name, transport, self.joints, self.mode, self.period, self.load, self.knobs.name)
    }

    /// The launch file with the case's settings, written into `dir` (robot
    /// inline); `wakeup` overrides `run.wakeup`.
    fn variant(&self, dir: &Path, wakeup: Option<Wakeup>) -> anyhow::Result<(nm_config::Launch, PathBuf)> {
        let mut l = nm_runtime::load_launch(Path::new(self.launch))?;
        l.run.clock =
            if self.mode == "lockstep" { nm_config::ClockMode::Lockstep } else { nm_config::ClockMode::Realtime };
        (l.run.duration, l.run.period) = (self.secs, self.period);
        self.knobs.apply_to(&mut l);
        if let Some(w) = wakeup {
            l.run.wakeup = w;
        }
        l.validate(self.launch)?;
        std::fs::create_dir_all(dir)?;
        let path = dir.join("launch.variant.toml");
        std::fs::write(&path, l.to_toml())?;
        Ok((l, path))
    }
}

fn ticks_of(c: &Case, secs: f64) -> f64 {
    (secs / (c.period_us * 1e-6)).round()
}

fn run_json(dir: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(dir.join("run.json")).with_context(|| format!("no run.json in {}", dir.display()))?;
    Ok(serde_json::from_str(&text)?)
}

fn misses_of(dir: &Path) -> anyhow::Result<u64> {
    let text = std::fs::read_to_string(dir.join("results.json"))?;
    let r: serde_json::Value = serde_json::from_str(&text)?;
    Ok(r.as_array().map_or(0, |a| a.iter().map(|j| j["deadline_misses"].as_u64().unwrap_or(0)).max().unwrap_or(0)))
}

/// The real mesh on a launch file, its own process tree, parsed from run.json.
fn mesh(s: &Setup, wakeup: Wakeup) -> anyhow::Result<Case> {
    let transport = transport_of(wakeup);
    let dir = s.dir(transport);
    let (_, file) = s.variant(&dir, Some(wakeup))?;
    counted(
        |c| ticks_of(c, s.secs),
        || {
            let o = Command::new(neuromesh()?)
                .args(["run", "--quiet", "--out"])
                .arg(dir.join("run"))
                .arg(&file)
                .output()
                .context("cannot run the mesh")?;
            // A 10 kHz run of gains tuned for 1 ms may track badly; only its timing is read here.
            let run = run_json(&dir.join("run"))?;
            if run["ticks_received"].as_u64().unwrap_or(0) == 0 {
                let (launch, mode, period) = (s.launch, s.mode, s.period);
                bail!("mesh {launch} ({mode}, {period} s) ran no tick: {}", String::from_utf8_lossy(&o.stderr));
            }
            s.case(transport).with_run(&run, &dir.join("run"))
        },
    )
}

/// The same launch file over plain Unix-domain sockets (`crate::uds`).
fn uds_mesh(s: &Setup) -> anyhow::Result<Case> {
    let dir = s.dir("uds");
    let (l, file) = s.variant(&dir, None)?;
    counted(
        |c| ticks_of(c, s.secs),
        || {
            // The UDS gateway is this process: it takes the knobs for the case only.
            let _restore = SchedGuard::pin(&s.knobs.cpus())?;
            let (h, tps, misses) = crate::uds::run(&l, &file, &dir.join("sockets"))?;
            Ok(Case { ticks_per_s: Some(tps), deadline_misses: Some(misses), ..s.case("uds").with_latency(&h) })
        },
    )
}

/// Per-step compute of one launch file's plant and controllers, ns
/// (`neuromesh sim --time-steps`), as cases with the figures in µs.
fn step_compute(out: &Path, launch: &str, n: usize, period: f64, secs: f64) -> anyhow::Result<Vec<Case>> {
    let stem = Path::new(launch).file_stem().map_or("x".into(), |s| s.to_string_lossy().to_string());
    let dir = out.join(format!("steps-{stem}"));
    let o = Command::new(neuromesh()?)
        .args(["sim", launch, "--time-steps", "--duration", &secs.to_string(), "--out"])
        .arg(&dir)
        .output()
        .context("cannot run sim")?;
    if !o.status.success() {
        bail!("sim {launch}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let text = std::fs::read_to_string(dir.join("step_ns.json"))
        .with_context(|| format!("no step_ns.json in {}", dir.display()))?;
    let t: serde_json::Value = serde_json::from_str(&text)?;
    let case = |what: String, q: &serde_json::Value| Case {
        p50_us: q["p50"].as_f64().map(|v| v / 1e3),
        p99_us: q["p99"].as_f64().map(|v| v / 1e3),
        ..Case::new(what, "inprocess", n, "lockstep", period, "idle", "-")
    };
    let mut cases = vec![case(format!("plant step ({stem})"), &t["plant"])];
    // Joints of one scheme are pooled by their median: one line per scheme and robot.
    for c in t["controllers"].as_array().into_iter().flatten() {
        cases.push(case(format!("{} step, joint {} ({stem})", c["scheme"].as_str().unwrap_or("?"), c["joint"]), c));
    }
    Ok(cases)
}

/// The same launch file in one process and one thread: the compute lower bound.
fn in_process(out: &Path, launch: &str, n: usize, period: f64) -> anyhow::Result<Case> {
    let dir = out.join(format!("inprocess-{n}"));
    let o = Command::new(neuromesh()?).args(["sim", launch, "--out"]).arg(&dir).output().context("cannot run sim")?;
    if !o.status.success() {
        bail!("sim {launch}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let run = run_json(&dir)?;
    Ok(Case {
        ticks_per_s: run["ticks_per_second"].as_f64(),
        ..Case::new(format!("throughput {n} joints"), "inprocess", n, "lockstep", period, "idle", "-")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(p50: f64, ticks_per_s: f64) -> Case {
        let c = Case::new("round trip".into(), "uds", 7, "realtime", 1e-3, "idle", "default");
        Case { p50_us: Some(p50), p99_us: Some(2.0 * p50), ticks_per_s: Some(ticks_per_s), ..c }
    }

    #[test]
    fn a_repeated_case_keeps_its_median_run_whole_with_every_run_beside_it() {
        let c = median_latency_run(vec![run(130.0, 1.0), run(95.0, 2.0), run(110.0, 3.0)]);
        // The figures are one run's, not a mix of quantiles from different runs.
        assert_eq!((c.p50_us, c.p99_us, c.ticks_per_s), (Some(110.0), Some(220.0), Some(3.0)));
        assert_eq!(c.p50_us_runs, [95.0, 110.0, 130.0]);
        assert!(c.ticks_per_s_runs.is_empty());
        let c =
            median_run(vec![run(1.0, 7000.0), run(2.0, 7400.0), run(3.0, 6900.0), run(4.0, 7100.0), run(5.0, 7300.0)]);
        assert_eq!((c.ticks_per_s, c.p50_us), (Some(7100.0), Some(4.0)));
        assert_eq!(c.ticks_per_s_runs, [6900.0, 7000.0, 7100.0, 7300.0, 7400.0]);
    }

    #[test]
    fn rounds_in_turns_come_back_as_each_transports_runs_in_order() {
        let mut k = 0.0;
        let runs = in_turns(3, || {
            k += 1.0;
            Ok(vec![run(k, 0.0), run(10.0 * k, 0.0)])
        })
        .unwrap();
        let p50s: Vec<Vec<f64>> = runs.iter().map(|r| r.iter().filter_map(|c| c.p50_us).collect()).collect();
        assert_eq!(p50s, [vec![1.0, 2.0, 3.0], vec![10.0, 20.0, 30.0]]);
    }

    #[test]
    fn a_single_run_lists_no_runs() {
        let c = median_latency_run(vec![run(100.0, 1.0)]);
        assert_eq!(c.p50_us, Some(100.0));
        assert!(c.p50_us_runs.is_empty(), "{:?}", c.p50_us_runs);
    }
}
