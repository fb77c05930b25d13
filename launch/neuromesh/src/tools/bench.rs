//! `neuromesh bench ARGS` and `neuromesh bridge ARGS`: programs of their own
//! beside this one (`nm-bench`, package services/bench, so that the bench's
//! helper processes stay out of this binary; `nm-bridge`, services/bridge,
//! the only one that links zenoh). This process becomes that program (exec).

use std::os::unix::process::CommandExt;

/// Arguments handed to the program beside this one as they are (its
/// `--help` shows its options).
#[derive(Debug, Clone, clap::Args)]
#[command(disable_help_flag = true)]
pub struct ForwardArgs {
    /// The program's arguments, see `neuromesh bench --help`, `neuromesh bridge --help`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, num_args = 0..)]
    pub args: Vec<String>,
}

/// `neuromesh bench`: `nm-bench measure ARGS`.
pub fn bench(args: &ForwardArgs) -> anyhow::Result<()> {
    exec_beside("nm-bench", "the bench", &["measure"], &args.args)
}

/// `neuromesh bridge`: `nm-bridge ARGS` (started by `neuromesh run` on a mesh with `[hosts]`).
pub fn bridge(args: &ForwardArgs) -> anyhow::Result<()> {
    exec_beside("nm-bridge", "the bridge", &[], &args.args)
}

fn exec_beside(name: &str, what: &str, first: &[&str], args: &[String]) -> anyhow::Result<()> {
    let exe = std::env::current_exe().map_err(|e| anyhow::anyhow!("cannot find the neuromesh executable: {e}"))?;
    let program = exe.with_file_name(name);
    if !program.exists() {
        anyhow::bail!("{what} is not built ({} is missing): `cargo build --release -p {name}`", program.display());
    }
    let e = std::process::Command::new(&program).args(first).args(args).exec();
    Err(anyhow::anyhow!("cannot start {}: {e}", program.display()))
}
