//! `neuromesh bench ARGS`: the benchmarks, a program of their own (`nm-bench`,
//! package services/bench) so that their helper processes stay out of this
//! binary. This process becomes `nm-bench measure ARGS` (exec), which finds
//! this executable beside it to run the mesh.

use std::os::unix::process::CommandExt;

/// Arguments of `neuromesh bench`, handed to `nm-bench measure` as they are
/// (`neuromesh bench --help` shows its options).
#[derive(Debug, Clone, clap::Args)]
#[command(disable_help_flag = true)]
pub struct BenchArgs {
    /// `--out DIR [--quick]`, see `neuromesh bench --help`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, num_args = 0..)]
    pub args: Vec<String>,
}

pub fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    let exe = std::env::current_exe().map_err(|e| anyhow::anyhow!("cannot find the neuromesh executable: {e}"))?;
    let program = exe.with_file_name("nm-bench");
    if !program.exists() {
        anyhow::bail!("the bench is not built ({} is missing): `cargo build --release -p nm-bench`", program.display());
    }
    let e = std::process::Command::new(&program).arg("measure").args(&args.args).exec();
    Err(anyhow::anyhow!("cannot start {}: {e}", program.display()))
}
