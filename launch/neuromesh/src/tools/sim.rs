//! `neuromesh sim`: a launch file run in one process and one thread, no IPC —
//! the same plant, controllers, reference, mixing and recording as the mesh,
//! called directly. For tuning gains quickly, and as the pure-compute lower
//! bound the mesh is measured against. A lockstep mesh run of the same launch
//! file gives the same numbers bit for bit (system test).

use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;

use anyhow::Context;
use ipc_types::{JointCommand, JointState, PlantState};
use nm_gateway::core::{Exchange, Tick};
use nm_joint::step::{build_controller, Stepper};
use nm_plant::{Pacing, Plant, PlantFault, Readings};
use nm_runtime::{monotonic_ns, Histogram};
use nm_trajectory::Trajectory;

use crate::mesh::record::{table, write_results, JointResult, Recorder, RunResult};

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
    /// Tell every controller an `inertia` this many times the launch file's
    /// (the plant is unchanged): how robust a tuning is to a wrong guess.
    #[arg(long, value_name = "FACTOR")]
    pub inertia_scale: Option<f64>,
    /// Lock these joints (1-based, comma-separated) to their reference: the
    /// launch file's `[plant] lock` (docs/plant-realism.md), e.g. `--lock 2`
    /// tracks joint 1 alone on the 2-DOF arm.
    #[arg(long, value_delimiter = ',', value_name = "JOINTS")]
    pub lock: Option<Vec<usize>>,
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

/// step_ns.json's figures of one step, ns (10 ns resolution).
#[derive(Debug, serde::Serialize)]
struct Quantiles {
    p50: u64,
    p99: u64,
    samples: u64,
}

impl Quantiles {
    fn of(h: &Histogram) -> Self {
        Self { p50: h.quantile_ns(0.5).unwrap_or(0), p99: h.quantile_ns(0.99).unwrap_or(0), samples: h.count() }
    }
}

/// A step time histogram: 10 ns buckets up to 1 ms.
fn step_histogram() -> Histogram {
    Histogram::with_resolution(10)
}

/// The controllers called in-process: a state out is answered at once.
struct InProcess {
    joints: Vec<Stepper>,
    trajectory: Trajectory,
    period: f64,
    commands: Vec<JointCommand>,
    recorder: Recorder,
    /// Per-controller step times (`--time-steps`).
    timing: Option<Vec<Histogram>>,
}

impl Exchange for InProcess {
    fn begin(&mut self, _k: u64, _pacing: Pacing) -> anyhow::Result<()> {
        Ok(())
    }

    fn send(&mut self, k: u64, states: &[JointState]) -> anyhow::Result<()> {
        for (j, s) in states.iter().enumerate() {
            let window =
                self.trajectory.window(j, k, self.period).expect("trajectory covers every joint (checked at parse)");
            let t0 = if self.timing.is_some() { monotonic_ns() } else { 0 };
            self.commands[j] = self.joints[j].step(s, window);
            if let Some(t) = self.timing.as_mut() {
                t[j].add(monotonic_ns() - t0);
            }
        }
        Ok(())
    }

    fn collect(&mut self, _k: u64, got: &mut [Option<JointCommand>]) -> anyhow::Result<()> {
        for (slot, c) in got.iter_mut().zip(&self.commands) {
            *slot = Some(*c);
        }
        Ok(())
    }

    fn publish(&mut self, out: &mut PlantState) -> anyhow::Result<()> {
        self.recorder.add(out, monotonic_ns())
    }
}

/// A plant whose every `write` (a period's integration) is timed (`--time-steps`).
struct TimedPlant {
    plant: Box<dyn Plant>,
    ns: Rc<RefCell<Histogram>>,
}

impl Plant for TimedPlant {
    fn joints(&self) -> usize {
        self.plant.joints()
    }
    fn period(&self) -> f64 {
        self.plant.period()
    }
    fn pacing(&self) -> Pacing {
        self.plant.pacing()
    }
    fn read(&mut self, r: &mut Readings) -> Result<(), PlantFault> {
        self.plant.read(r)
    }
    fn truth(&self, q: &mut [f64], dq: &mut [f64]) -> bool {
        self.plant.truth(q, dq)
    }
    fn write(&mut self, u: &[f64]) -> Result<(), PlantFault> {
        let t0 = monotonic_ns();
        let r = self.plant.write(u);
        self.ns.borrow_mut().add(monotonic_ns() - t0);
        r
    }
    fn stop(&mut self) -> Result<(), PlantFault> {
        self.plant.stop()
    }
}

pub fn sim(args: &SimArgs) -> anyhow::Result<()> {
    let mut launch = nm_runtime::load_launch(&args.launch)?;
    if let Some(d) = args.duration {
        launch.run.duration = d;
    }
    if let Some(f) = args.inertia_scale {
        launch.scale_inertia(f).map_err(|e| anyhow::anyhow!("--inertia-scale: {e}"))?;
    }
    if let Some(lock) = &args.lock {
        launch.plant.lock.clone_from(lock);
    }
    launch.validate(&args.launch.display().to_string())?;
    // `sim` always simulates the robot file's model: say so when the launch
    // file's plant is something else, so a user does not take the figures
    // for their hardware's.
    let other = match launch.plant.backend {
        nm_config::Backend::Sim => None,
        nm_config::Backend::Anat => Some("\"anat\" (the ANAT over RS-485)"),
        nm_config::Backend::External => Some("\"external\" (an outside plant)"),
    };
    if let Some(other) = other {
        eprintln!(
            "neuromesh sim: {}: the plant is backend = {other}; simulating its robot file's model instead \
             (`neuromesh run` drives the plant itself)",
            args.launch.display()
        );
    }
    let (joints, run) = run_in_process(&launch, &args.out, args.time_steps)?;
    println!("{}", table(&joints, &run));
    println!("results: {}", args.out.join("results.json").display());
    Ok(())
}

/// Run a checked launch file in this process and write results.json,
/// run.json and timeseries.csv (and step_ns.json with `time_steps`) into `out`.
pub fn run_in_process(
    launch: &nm_config::Launch,
    out: &std::path::Path,
    time_steps: bool,
) -> anyhow::Result<(Vec<JointResult>, RunResult)> {
    if launch.until_stopped() {
        anyhow::bail!(
            "run.duration = 0 (until `neuromesh ctl stop`) needs a mesh: `neuromesh run`; give `sim` a --duration"
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let n = launch.joint.len();
    let joints = (0..n)
        .map(|j| {
            Ok(Stepper::new(build_controller(launch, j).with_context(|| format!("joint {}", j + 1))?, j as u32 + 1))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let trajectory = launch.trajectory();
    let recorder = Recorder::new(launch, trajectory.clone(), out)?;
    let plant_ns = Rc::new(RefCell::new(step_histogram()));
    let mut plant = nm_plant_sim::open(launch)?;
    if time_steps {
        plant = Box::new(TimedPlant { plant, ns: plant_ns.clone() });
    }
    let timing = time_steps.then(|| (0..n).map(|_| step_histogram()).collect());
    let mut x = InProcess {
        joints,
        trajectory,
        period: launch.run.period,
        commands: vec![JointCommand::torque(0, 0, 0.0); n],
        recorder,
        timing,
    };
    Tick::new(launch, plant)?.run(&mut x)?;
    let (joints, run) = x.recorder.finish(launch, "in-process", &[])?;
    write_results(out, &joints, &run)?;
    if let Some(timing) = &x.timing {
        let controllers = timing
            .iter()
            .enumerate()
            .map(|(j, h)| ControllerTimes {
                joint: j + 1,
                scheme: launch.joint[j].scheme.name().to_string(),
                ns: Quantiles::of(h),
            })
            .collect();
        let t = StepTimes { plant: Quantiles::of(&plant_ns.borrow()), controllers };
        let path = out.join("step_ns.json");
        std::fs::write(&path, serde_json::to_string_pretty(&t)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok((joints, run))
}
