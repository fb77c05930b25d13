//! `neuromesh bench`: the mesh measured beside what it must be compared with,
//! in one run, written to `<out>/performance.json`.
//!
//! Cases so far (issue 8 is not complete: the Unix-socket mesh baseline and
//! the knob measurements are still to come):
//! * `os-floor` — a bare one-byte pipe ping-pong between this process and N
//!   sleeping peer processes, paced like a realtime tick: the least any
//!   sleeping multi-process design can cost here;
//! * `iceoryx2` — the real mesh (`neuromesh run`) in realtime at the robot's
//!   period and at 10 kHz, and in lockstep;
//! * `inprocess` — the same launch file in one process (`neuromesh sim`);
//! each realtime case idle and with a CPU hog process beside it.
//!
//! The ping-pong processes run under SCHED_FIFO where permitted, like the
//! mesh's gateway and controllers in realtime mode, so both stand on the same
//! footing. A tick counts as missed when its round trip ends later than 0.8 T
//! after the tick's due time (the mesh's default deadline).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{bail, Context};
use serde::Serialize;

use crate::record::Histogram;

/// Arguments of `neuromesh bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Directory for performance.json and the runs' own output.
    #[arg(long)]
    pub out: PathBuf,
    /// A smoke run: short cases (the figures are not for reports).
    #[arg(long)]
    pub quick: bool,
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
}

/// The robots measured: launch file, joints, period.
const ROBOTS: [(&str, usize, f64); 3] =
    [("launch/two_dof.toml", 2, 0.0025), ("launch/anat_dnbc.toml", 5, 0.005), ("launch/pa10_dnbc.toml", 7, 0.001)];

pub fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let secs = if args.quick { 1.0 } else { 10.0 };
    let mut cases = Vec::new();
    for load in ["idle", "hog"] {
        let _hog = (load == "hog").then(Hog::start).transpose()?;
        for (launch, n, period) in ROBOTS {
            for p in [period, 1e-4] {
                cases.push(os_floor(n, p, (secs / p) as u64, load)?);
                cases.push(mesh(&args.out, launch, n, p, secs, load, "realtime")?);
                cases.push(uds_mesh(&args.out, launch, n, p, secs, load, "realtime")?);
            }
        }
    }
    for (launch, n, period) in ROBOTS {
        cases.push(mesh(&args.out, launch, n, period, secs.min(20.0), "idle", "lockstep")?);
        cases.push(uds_mesh(&args.out, launch, n, period, secs.min(20.0), "idle", "lockstep")?);
        cases.push(in_process(&args.out, launch, n, period)?);
    }
    let path = args.out.join("performance.json");
    std::fs::write(&path, serde_json::to_string_pretty(&cases)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    print_table(&cases);
    println!("written: {}", path.display());
    Ok(())
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.0}"))
}

fn print_table(cases: &[Case]) {
    println!("| case | transport | joints | mode | period µs | load | p50 µs | p99 µs | p99.9 µs | max µs | ticks/s | misses |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for c in cases {
        println!(
            "| {} | {} | {} | {} | {:.0} | {} | {} | {} | {} | {} | {} | {} |",
            c.case, c.transport, c.joints, c.mode, c.period_us, c.load, opt(c.p50_us), opt(c.p99_us), opt(c.p999_us),
            opt(c.max_us), opt(c.ticks_per_s), c.deadline_misses.map_or("-".into(), |m| m.to_string())
        );
    }
}

/// A busy-looping process beside the measurement (killed on drop).
struct Hog(Child);

impl Hog {
    fn start() -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        Ok(Hog(Command::new(exe).arg("bench-peer").arg("--hog").stdin(Stdio::null()).spawn().context("cannot start the CPU hog")?))
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Arguments of the hidden `neuromesh bench-peer` (a ping-pong peer or a CPU hog).
#[derive(Debug, Clone, clap::Args)]
pub struct PeerArgs {
    /// Spin forever instead of answering pings.
    #[arg(long)]
    pub hog: bool,
}

/// Answer every byte on stdin with one byte on stdout, sleeping in read().
pub fn peer(args: &PeerArgs) -> anyhow::Result<()> {
    if args.hog {
        let mut x = 0u64;
        loop {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
    // Like the mesh's controllers in realtime mode (where permitted).
    let _ = nm_runtime::set_realtime_priority(20);
    let (mut input, mut output) = (std::io::stdin().lock(), std::io::stdout().lock());
    let mut b = [0u8; 1];
    while input.read_exact(&mut b).is_ok() {
        output.write_all(&b)?;
        output.flush()?;
    }
    Ok(())
}

/// The OS wake-up floor: `ticks` rounds of one byte out to each of `n`
/// sleeping peers and back, paced at `period` on an absolute clock.
fn os_floor(n: usize, period: f64, ticks: u64, load: &'static str) -> anyhow::Result<Case> {
    let exe = std::env::current_exe()?;
    let mut peers: Vec<Child> = (0..n)
        .map(|_| Command::new(&exe).arg("bench-peer").stdin(Stdio::piped()).stdout(Stdio::piped()).spawn())
        .collect::<Result<_, _>>()
        .context("cannot start the ping-pong peers")?;
    let mut ins: Vec<_> = peers.iter_mut().map(|p| p.stdin.take().unwrap()).collect();
    let mut outs: Vec<_> = peers.iter_mut().map(|p| p.stdout.take().unwrap()).collect();
    // The same footing as the mesh's gateway: SCHED_FIFO where permitted.
    let rt = nm_runtime::set_realtime_priority(20).is_ok();
    let mut h = Histogram::new();
    let period_ns = (period * 1e9) as u64;
    let mut misses = 0;
    let start = nm_runtime::monotonic_ns();
    for k in 0..ticks {
        let due = start + k * period_ns;
        nm_runtime::sleep_until_ns(due);
        let t0 = nm_runtime::monotonic_ns();
        for i in ins.iter_mut() {
            i.write_all(&[1])?;
        }
        let mut b = [0u8; 1];
        for o in outs.iter_mut() {
            o.read_exact(&mut b)?;
        }
        let rtt = nm_runtime::monotonic_ns() - t0;
        misses += u64::from(nm_runtime::monotonic_ns() > due + period_ns * 8 / 10);
        h.add(rtt);
    }
    drop(ins);
    for mut p in peers {
        let _ = p.wait();
    }
    if rt {
        // Back to normal scheduling for the rest of the bench.
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: plain syscall on this process.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    }
    Ok(Case {
        case: format!("round trip, {n} peers"),
        transport: "os-floor",
        joints: n,
        mode: "realtime",
        period_us: period * 1e6,
        load,
        p50_us: h.quantile_us(0.5),
        p99_us: h.quantile_us(0.99),
        p999_us: h.quantile_us(0.999),
        max_us: Some(h.max_us()),
        ticks_per_s: None,
        deadline_misses: Some(misses),
    })
}

fn run_json(dir: &Path) -> anyhow::Result<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("run.json")).with_context(|| format!("no run.json in {}", dir.display()))?;
    Ok(serde_json::from_str(&text)?)
}

fn misses_of(dir: &Path) -> anyhow::Result<u64> {
    let text = std::fs::read_to_string(dir.join("results.json"))?;
    let r: serde_json::Value = serde_json::from_str(&text)?;
    Ok(r.as_array().map_or(0, |a| a.iter().map(|j| j["deadline_misses"].as_u64().unwrap_or(0)).max().unwrap_or(0)))
}

/// The real mesh on a launch file, its own process tree, parsed from run.json.
fn mesh(out: &Path, launch: &str, n: usize, period: f64, secs: f64, load: &'static str, mode: &'static str) -> anyhow::Result<Case> {
    let dir = out.join(format!("mesh-{n}-{:.0}us-{mode}-{load}", period * 1e6));
    let exe = std::env::current_exe()?;
    let o = Command::new(exe)
        .args(["run", launch, "--quiet", "--clock", mode, "--duration", &secs.to_string(), "--period", &period.to_string(), "--out"])
        .arg(&dir)
        .output()
        .context("cannot run the mesh")?;
    // A 10 kHz run of gains tuned for 1 ms may track badly; only its timing is read here.
    let run = run_json(&dir)?;
    if run["ticks_received"].as_u64().unwrap_or(0) == 0 {
        bail!("mesh {launch} ({mode}, {period} s) ran no tick: {}", String::from_utf8_lossy(&o.stderr));
    }
    let rt = &run["round_trip_us"];
    Ok(Case {
        case: format!("{} {n} joints", if mode == "lockstep" { "throughput" } else { "round trip" }),
        transport: "iceoryx2",
        joints: n,
        mode,
        period_us: period * 1e6,
        load,
        p50_us: rt["p50"].as_f64(),
        p99_us: rt["p99"].as_f64(),
        p999_us: rt["p999"].as_f64(),
        max_us: rt["max"].as_f64(),
        ticks_per_s: run["ticks_per_second"].as_f64(),
        deadline_misses: Some(misses_of(&dir)?),
    })
}

/// The same launch file over plain Unix-domain sockets (`crate::uds`).
fn uds_mesh(out: &Path, launch: &str, n: usize, period: f64, secs: f64, load: &'static str, mode: &'static str) -> anyhow::Result<Case> {
    let mut l = nm_runtime::load_launch(Path::new(launch))?;
    l.run.clock = if mode == "lockstep" { nm_config::ClockMode::Lockstep } else { nm_config::ClockMode::Realtime };
    (l.run.duration, l.run.period) = (secs, period);
    let dir = out.join(format!("uds-{n}-{:.0}us-{mode}-{load}", period * 1e6));
    std::fs::create_dir_all(&dir)?;
    let resolved = dir.join("launch.resolved.toml");
    std::fs::write(&resolved, l.to_toml())?;
    let (h, tps, misses) = crate::uds::run(&l, &resolved, &dir.join("sockets"))?;
    Ok(Case {
        case: format!("{} {n} joints", if mode == "lockstep" { "throughput" } else { "round trip" }),
        transport: "uds",
        joints: n,
        mode,
        period_us: period * 1e6,
        load,
        p50_us: h.quantile_us(0.5),
        p99_us: h.quantile_us(0.99),
        p999_us: h.quantile_us(0.999),
        max_us: h.quantile_us(0.5).map(|_| h.max_us()),
        ticks_per_s: Some(tps),
        deadline_misses: Some(misses),
    })
}

/// The same launch file in one process and one thread: the compute lower bound.
fn in_process(out: &Path, launch: &str, n: usize, period: f64) -> anyhow::Result<Case> {
    let dir = out.join(format!("inprocess-{n}"));
    let exe = std::env::current_exe()?;
    let o = Command::new(exe).args(["sim", launch, "--out"]).arg(&dir).output().context("cannot run sim")?;
    if !o.status.success() {
        bail!("sim {launch}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let run = run_json(&dir)?;
    Ok(Case {
        case: format!("throughput {n} joints"),
        transport: "inprocess",
        joints: n,
        mode: "lockstep",
        period_us: period * 1e6,
        load: "idle",
        p50_us: None,
        p99_us: None,
        p999_us: None,
        max_us: None,
        ticks_per_s: run["ticks_per_second"].as_f64(),
        deadline_misses: None,
    })
}
