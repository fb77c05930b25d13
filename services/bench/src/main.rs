//! `nm-bench`: neuromesh's benchmarks, an executable of their own so that the
//! bench's helper processes (ping-pong peers, the CPU hog, the Unix-socket
//! baseline's joints) stay out of the product's binary. Users run it as
//! `neuromesh bench`, which starts this program beside itself; it runs the
//! mesh and `sim` through the `neuromesh` executable beside it.

// Every OS call that needs unsafe is behind a safe function of nm-runtime.
#![forbid(unsafe_code)]

mod bench;
mod uds;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "nm-bench", version, about = "neuromesh's benchmarks (run them as `neuromesh bench`)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Measure the mesh beside the OS wake-up floor, a Unix-socket baseline
    /// mesh and the one-process bound; writes performance.json
    /// (`neuromesh bench ARGS` runs `nm-bench measure ARGS`).
    Measure(bench::BenchArgs),
    /// A ping-pong peer or CPU hog of the bench (started by it).
    #[command(hide = true)]
    Peer(bench::PeerArgs),
    /// A joint controller of the Unix-socket baseline (started by the bench).
    #[command(hide = true)]
    UdsJoint(uds::UdsJointArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let (who, result) = match &cli.command {
        Command::Measure(a) => ("neuromesh bench", bench::bench(a)),
        Command::Peer(a) => ("nm-bench peer", bench::peer(a)),
        Command::UdsJoint(a) => ("nm-bench uds-joint", uds::joint(a)),
    };
    nm_runtime::exit_code(who, result)
}
