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

#[test]
fn only_runs_the_parts_asked_for_and_refuses_one_it_does_not_know_naming_the_parts() {
    let (ok, err) = stdout(Command::new(neuromesh()).args(["bench", "--out", "/tmp/x", "--only", "latency"]));
    assert!(!ok && err.contains("latency") && err.contains("lockstep") && err.contains("round-trip"), "{err}");
    // The per-step compute alone: in-process runs only, a few seconds.
    let out = std::env::temp_dir().join(format!("nm-bench-only-{}", std::process::id()));
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let (ok, log) = stdout(
        Command::new(neuromesh()).current_dir(root).args(["bench", "--quick", "--only", "steps", "--out"]).arg(&out),
    );
    assert!(ok, "{log}");
    let text = std::fs::read_to_string(out.join("performance.json")).expect("performance.json written");
    let cases: Vec<serde_json::Value> = serde_json::from_str(&text).expect("a JSON list of cases");
    let _ = std::fs::remove_dir_all(&out);
    assert!(!cases.is_empty(), "no case measured: {log}");
    for c in &cases {
        let name = c["case"].as_str().unwrap_or("");
        assert!(name.contains("step") && c["transport"] == "inprocess", "a case of another part: {c}");
    }
}
