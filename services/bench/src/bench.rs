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
//!
//! Here: the arguments, the robots and the order the parts run in
//! ([`bench`]); the case and performance.json are `case.rs`, the knobs
//! `knobs.rs`, the floors `floor.rs` (their helper processes `peer.rs`), the
//! mesh runs `mesh.rs` and the one-process bound `inprocess.rs`.

use std::path::PathBuf;

use anyhow::Context;

use nm_config::Wakeup;

mod case;
mod floor;
mod inprocess;
mod knobs;
mod mesh;
mod peer;

use case::{finish, in_turns, median_latency_run, median_run};
use floor::{futex_floor, os_floor};
use inprocess::{in_process, step_compute};
pub use knobs::{Knobs, DEFAULT_KNOBS};
use knobs::{KNOB_SETS, SPREAD};
use mesh::{mesh, remote_joint, uds_mesh, Setup, WAKEUPS};
use peer::Hog;
pub use peer::{peer, PeerArgs};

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

/// Ticks of each lockstep run.
const LOCKSTEP_TICKS: f64 = 20_000.0;

/// Runs of each lockstep case (the median is kept).
const LOCKSTEP_ROUNDS: usize = 5;

/// Runs of each realtime case at a robot's own period, idle (the run of
/// median p50 is kept): the cases the targets compare, which swung
/// by ±30 % between single runs.
const ROUND_TRIP_ROUNDS: usize = 3;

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
