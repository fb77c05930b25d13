//! `neuromesh`: the launcher (`run`) and, as subcommands, every process of the
//! mesh it starts (`gateway`, `joint`, `reference`). One binary, so one
//! `cargo build` gives every process, and a launcher can never start a child
//! built from another version of the wire types.

// Every OS call that needs unsafe is behind a safe function of nm-runtime.
#![forbid(unsafe_code)]

mod mesh;
mod tools;

use mesh::{ctl, run};
use tools::{bench, compare, init, plot, sim};

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "neuromesh",
    version,
    about = "Decentralized neural control of robot arms: one process per joint over iceoryx2 shared memory"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Start a mesh from a launch file, watch it, and write the results.
    Run(run::RunArgs),
    /// Run a launch file in one process, no IPC (tuning; the compute lower bound).
    Sim(sim::SimArgs),
    /// Every scheme the launch file and its siblings run (and the PID, tuned once on the nominal plant
    /// and re-tuned per condition) under every condition (nominal, delay, delay told, motor lag, encoder
    /// noise, payload, inertia x2, friction, ripple, real_arm): a table, compare.json, compare.md, compare.png.
    Compare(compare::CompareArgs),
    /// Control a running mesh: status, kill or restart a joint's controller, move the arm (move, follow, hold), stop.
    Ctl(ctl::CtlArgs),
    /// A run's results as PNG figures: per joint tracking, error and torque (no viewer needed).
    Plot(plot::PlotArgs),
    /// Write a launch file for a robot (its URDF and tip link, or a robot TOML), ready to run:
    /// reference, rough inertias, fallback and the scheme's gains, each explained in the file.
    Init(init::InitArgs),
    /// A virtual ANAT robot on a pseudo-terminal, answering the RS-485 protocol (prints its tty).
    AnatDevice(nm_anat_device::DeviceArgs),
    /// Measure the mesh beside the OS wake-up floor, a Unix-socket mesh and the in-process bound
    /// (performance.json; runs `nm-bench`: `cargo build --release -p nm-bench`).
    Bench(bench::ForwardArgs),
    /// The bridge of a mesh across hosts over Zenoh (started by `run` on a launch file with
    /// [hosts]; runs `nm-bridge`: `cargo build --release -p nm-bridge`).
    Bridge(bench::ForwardArgs),
    /// The gateway process: plant and clock (started by `run`).
    Gateway(nm_gateway::Args),
    /// One joint's controller process (started by `run`).
    Joint(nm_joint::Args),
    /// The reference-generator process (started by `run`).
    Reference(nm_reference::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let (who, result) = match &cli.command {
        Command::Run(a) => ("neuromesh", run::run(a)),
        Command::Sim(a) => ("neuromesh sim", sim::sim(a)),
        Command::Compare(a) => ("neuromesh compare", compare::compare(a)),
        Command::Ctl(a) => ("neuromesh ctl", ctl::ctl(a)),
        Command::Bench(a) => ("neuromesh bench", bench::bench(a)),
        Command::Bridge(a) => ("neuromesh bridge", bench::bridge(a)),
        Command::AnatDevice(a) => ("anat device", nm_anat_device::run(a)),
        Command::Plot(a) => ("neuromesh plot", plot::plot(a)),
        Command::Init(a) => ("neuromesh init", init::init(a)),
        Command::Gateway(a) => ("gateway", nm_gateway::run(a)),
        Command::Joint(a) => ("joint", nm_joint::run(a)),
        Command::Reference(a) => ("reference", nm_reference::run(a)),
    };
    nm_runtime::exit_code(who, result)
}
