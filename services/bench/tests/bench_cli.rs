//! `neuromesh bench` is the user's command; the bench itself is `nm-bench`,
//! a program of its own. The product's binary hands its arguments over, and
//! the bench's helper processes are not commands of the product.

use std::path::PathBuf;
use std::process::Command;

/// The `neuromesh` executable beside this package's `nm-bench` (cargo builds
/// both for `cargo test --workspace`).
fn neuromesh() -> PathBuf {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_nm-bench")).with_file_name("neuromesh");
    assert!(
        exe.exists(),
        "{} is missing: `cargo build --release -p neuromesh` (or run the workspace's tests)",
        exe.display()
    );
    exe
}

fn stdout(cmd: &mut Command) -> (bool, String) {
    let o = cmd.output().expect("the command starts");
    (o.status.success(), String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr))
}

#[test]
fn neuromesh_bench_runs_the_bench_program_with_its_arguments() {
    let (ok, help) = stdout(Command::new(neuromesh()).args(["bench", "--help"]));
    assert!(ok, "{help}");
    assert!(help.contains("--out") && help.contains("--quick"), "the bench's own options: {help}");
    // An argument the bench refuses is refused by the bench, naming it.
    let (ok, err) = stdout(Command::new(neuromesh()).args(["bench", "--out", "/tmp/x", "--no-such-flag"]));
    assert!(!ok && err.contains("--no-such-flag"), "{err}");
}

#[test]
fn the_helper_processes_are_not_commands_of_the_product() {
    let (ok, help) = stdout(Command::new(neuromesh()).arg("--help"));
    assert!(ok && help.contains("bench"), "{help}");
    for hidden in ["bench-peer", "bench-uds-joint"] {
        let (ok, err) = stdout(Command::new(neuromesh()).arg(hidden));
        assert!(!ok, "neuromesh {hidden} is gone: {err}");
    }
    let (ok, help) = stdout(Command::new(env!("CARGO_BIN_EXE_nm-bench")).arg("--help"));
    assert!(ok && help.contains("measure") && !help.contains("uds-joint"), "helpers hidden: {help}");
}
