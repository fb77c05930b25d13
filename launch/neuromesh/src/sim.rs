//! `neuromesh sim`: a launch file run in one process and one thread, no IPC —
//! the same plant, controllers, reference, mixing and recording as the mesh,
//! called directly. For tuning gains quickly, and as the pure-compute lower
//! bound the mesh is measured against. A lockstep mesh run of the same launch
//! file gives the same numbers bit for bit (system test).

use std::path::PathBuf;

use anyhow::Context;
use ipc_types::{state_flags, JointState, PlantState};
use nm_joint::step::{build_controller, Stepper};
use nm_runtime::monotonic_ns;

use crate::record::{table, write_results, Recorder};

/// Arguments of `neuromesh sim`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// The launch file (TOML).
    pub launch: PathBuf,
    /// Directory for results.json, run.json and timeseries.csv.
    #[arg(long)]
    pub out: PathBuf,
    /// Override the launch file's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Also time every plant and controller step and write step_ns.json
    /// (two clock reads per call: off for the throughput figure).
    #[arg(long)]
    pub time_steps: bool,
}

/// Per-step compute, ns (`neuromesh sim --time-steps`, step_ns.json).
#[derive(Debug, serde::Serialize)]
struct StepTimes {
    plant: Quantiles,
    controllers: Vec<ControllerTimes>,
}

#[derive(Debug, serde::Serialize)]
struct ControllerTimes {
    joint: usize,
    scheme: String,
    #[serde(flatten)]
    ns: Quantiles,
}

#[derive(Debug, serde::Serialize)]
struct Quantiles {
    p50: u64,
    p99: u64,
    samples: usize,
}

impl Quantiles {
    fn of(mut v: Vec<u64>) -> Self {
        v.sort_unstable();
        let at = |q: f64| v.get(((q * v.len() as f64).ceil() as usize).saturating_sub(1)).copied().unwrap_or(0);
        Self { p50: at(0.5), p99: at(0.99), samples: v.len() }
    }
}

pub fn sim(args: &SimArgs) -> anyhow::Result<()> {
    let mut launch = nm_runtime::load_launch(&args.launch)?;
    if let Some(d) = args.duration {
        launch.run.duration = d;
        launch.validate(&args.launch.display().to_string())?;
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let n = launch.joint.len();
    let mut plant = nm_gateway::build_plant(&launch)?;
    let mut joints = (0..n)
        .map(|j| Ok(Stepper::new(build_controller(&launch, j).with_context(|| format!("joint {}", j + 1))?, j as u32 + 1)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut mixer = nm_gateway::core::mixer(&launch);
    let tr = nm_reference::trajectory(&launch);
    let mut rec = Recorder::new(&launch, tr.clone(), &args.out)?;
    let (period, ticks) = (launch.run.period, launch.ticks());
    let (mut q, mut dq, mut u) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut out = PlantState::empty(n);
    let cap = if args.time_steps { ticks as usize } else { 0 };
    let (mut plant_ns, mut ctl_ns) = (Vec::with_capacity(cap), vec![Vec::with_capacity(cap); n]);
    let clock = |on: bool| if on { monotonic_ns() } else { 0 };
    for k in 0..ticks {
        let time = k as f64 * period;
        plant.read(period, &mut q, &mut dq);
        out.q_meas[..n].copy_from_slice(&q);
        out.dq_meas[..n].copy_from_slice(&dq);
        plant.truth(&mut out.q[..n], &mut out.dq[..n]);
        let flags = if k + 1 == ticks { state_flags::LAST_TICK } else { 0 };
        for j in 0..n {
            let u_applied = if k == 0 { f64::NAN } else { u[j] };
            let s = JointState { tick: k, time, q: q[j], dq: dq[j], u_applied, period, joint: j as u32 + 1, flags };
            let window = tr.window(j, k, period).expect("trajectory covers every joint (checked at parse)");
            let t0 = clock(args.time_steps);
            let c = joints[j].step(&s, window);
            if args.time_steps {
                ctl_ns[j].push(monotonic_ns() - t0);
            }
            let a = mixer.select(j, Some(c.u), q[j], dq[j], f64::NAN);
            u[j] = a.u;
            (out.u[j], out.chi1[j], out.mode[j], out.misses[j]) = (u[j], c.chi1, a.mode, 0);
            (out.ident_error[j], out.trace_p[j], out.weight_norm[j]) = (c.ident_error, c.trace_p, c.weight_norm);
        }
        (out.tick, out.time, out.flags) = (k, time, flags);
        let t0 = clock(args.time_steps);
        plant.apply(&u, period).map_err(|e| anyhow::anyhow!("tick {k}: {e}"))?;
        if args.time_steps {
            plant_ns.push(monotonic_ns() - t0);
        }
        rec.add(&out, monotonic_ns())?;
    }
    let (joints, run) = rec.finish(&launch, "in-process", &[])?;
    write_results(&args.out, &joints, &run)?;
    if args.time_steps {
        let controllers = ctl_ns
            .into_iter()
            .enumerate()
            .map(|(j, v)| ControllerTimes { joint: j + 1, scheme: launch.joint[j].scheme.name().to_string(), ns: Quantiles::of(v) })
            .collect();
        let t = StepTimes { plant: Quantiles::of(plant_ns), controllers };
        let path = args.out.join("step_ns.json");
        std::fs::write(&path, serde_json::to_string_pretty(&t)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!("{}", table(&joints, &run));
    println!("results: {}", args.out.join("results.json").display());
    Ok(())
}
