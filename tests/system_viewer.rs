//! The rerun logger (issue 6): a mesh run recorded to .rrd and read back;
//! the logger killed mid-run leaves the control as it was.
//!
//! An integration test of the `nm-logger` package (so cargo builds the
//! logger); it starts `neuromesh`, built beside it by `cargo test --workspace`.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn neuromesh() -> PathBuf {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_nm-logger")).with_file_name("neuromesh");
    assert!(
        exe.exists(),
        "{} is not built: run `cargo test --release --workspace` (or build -p neuromesh first)",
        exe.display()
    );
    exe
}

fn unique(tag: &str) -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    format!("t-{tag}-{}-{nanos:x}", std::process::id())
}

/// A `neuromesh run`, killed and cleaned up on drop; watchdog `timeout`.
struct Run {
    mesh: String,
    out: PathBuf,
    child: Child,
    deadline: Instant,
}

impl Run {
    fn start(tag: &str, extra: &[&str], timeout: Duration) -> Self {
        Self::start_with(tag, extra, &[], timeout)
    }

    /// [`Run::start`] with environment variables for the mesh's processes.
    fn start_with(tag: &str, extra: &[&str], env: &[(&str, &str)], timeout: Duration) -> Self {
        let mesh = unique(tag);
        let out = std::env::temp_dir().join(format!("neuromesh-test-{mesh}"));
        let child = Command::new(neuromesh())
            .current_dir(repo())
            .args(["run", "launch/two_dof.toml", "--clock", "lockstep", "--quiet", "--mesh", &mesh, "--out"])
            .arg(&out)
            .args(extra)
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start neuromesh");
        Self { mesh, out, child, deadline: Instant::now() + timeout }
    }

    /// Lines of stdout until the launcher exits; `on_line` sees each as it comes.
    fn wait(&mut self, mut on_line: impl FnMut(&str)) -> (bool, String) {
        let stdout = self.child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        let mut all = String::new();
        loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(l) => {
                    on_line(&l);
                    all += &l;
                    all.push('\n');
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
                Err(_) => {}
            }
            assert!(Instant::now() < self.deadline, "watchdog: mesh {} overstayed; stdout:\n{all}", self.mesh);
        }
        let status = self.child.wait().expect("wait");
        (status.success(), all)
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        ipc_types::mesh::remove_mesh_files(&self.mesh);
    }
}

fn results(out: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap()
}

/// Rows of temporal data per entity path in the recording (not the blueprint).
fn rows_per_entity(rrd: &std::path::Path) -> HashMap<String, usize> {
    let file = std::fs::File::open(rrd).unwrap_or_else(|e| panic!("{}: {e}", rrd.display()));
    let mut rows = HashMap::new();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        let msg = msg.unwrap_or_else(|e| panic!("{}: {e}", rrd.display()));
        let LogMsg::ArrowMsg(store, arrow) = msg else { continue };
        if store.kind() != rerun::StoreKind::Recording {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
        if !chunk.is_static() {
            *rows.entry(chunk.entity_path().to_string()).or_insert(0) += chunk.num_rows();
        }
    }
    rows
}

/// The texts of the recording's `/events` (TextLog), in the order logged.
fn event_texts(rrd: &std::path::Path) -> Vec<String> {
    let file = std::fs::File::open(rrd).unwrap_or_else(|e| panic!("{}: {e}", rrd.display()));
    let mut texts = vec![];
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        let LogMsg::ArrowMsg(store, arrow) = msg.unwrap_or_else(|e| panic!("{}: {e}", rrd.display())) else { continue };
        let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
        if store.kind() != rerun::StoreKind::Recording || chunk.entity_path().to_string() != "/events" {
            continue;
        }
        let text = rerun::TextLog::descriptor_text().component;
        texts.extend(chunk.iter_slices::<String>(text).flatten().map(|t| t.to_string()));
    }
    texts
}

/// The blueprint stored in the recording: (blueprint entity paths, activation commands for it).
fn blueprint_in(rrd: &std::path::Path) -> (Vec<String>, usize) {
    let file = std::fs::File::open(rrd).unwrap_or_else(|e| panic!("{}: {e}", rrd.display()));
    let (mut paths, mut activations) = (Vec::new(), 0);
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        match msg.unwrap_or_else(|e| panic!("{}: {e}", rrd.display())) {
            LogMsg::ArrowMsg(store, arrow) if store.kind() == rerun::StoreKind::Blueprint => {
                paths.push(Chunk::from_arrow_msg(&arrow).expect("a chunk").entity_path().to_string());
            }
            LogMsg::BlueprintActivationCommand(cmd) if cmd.make_default => activations += 1,
            _ => {}
        }
    }
    (paths, activations)
}

#[test]
fn a_run_recorded_to_rrd_has_every_joint_every_tick() {
    let rrd = std::env::temp_dir().join(format!("{}.rrd", unique("rrd")));
    let mut run =
        Run::start("rrd", &["--duration", "2", "--save", &rrd.display().to_string()], Duration::from_secs(120));
    let (ok, stdout) = run.wait(|_| {});
    assert!(ok, "run failed:\n{stdout}");
    assert!(stdout.contains("nm-logger: done, 800 ticks logged, 0 lost"), "{stdout}");
    let rows = rows_per_entity(&rrd);
    println!("rows per entity: {rows:?}");
    for j in 1..=2 {
        // `effort` (torque / limit) feeds the overview tab (issue 17).
        for what in ["position", "error", "torque", "ekf", "velocity", "mode", "effort"] {
            let e = format!("/joints/{j}/{what}");
            assert_eq!(rows.get(&e).copied(), Some(800), "{e}: {rows:?}");
        }
    }
    assert!(rows.get("/arm/links").copied().unwrap_or(0) > 0, "no 3D arm: {rows:?}");
    assert!(rows.get("/events").copied().unwrap_or(0) >= 2, "no events (the two cold starts): {rows:?}");
    // The layout travels with the recording (`rerun run.rrd` opens with it):
    // an overview and one tab per joint (4 views each), every legend hidden.
    let (paths, activations) = blueprint_in(&rrd);
    let count = |suffix: &str| paths.iter().filter(|p| p.ends_with(suffix)).count();
    assert_eq!(activations, 1, "the blueprint is not activated as the default: {paths:?}");
    assert_eq!(count("/PlotLegend"), 2 + 2 * 4, "one hidden legend per time series view: {paths:?}");
    assert_eq!(count("/ViewContents"), 2 + 2 + 2 * 4, "views: 2 plots, arm, events, 4 per joint: {paths:?}");
    assert_eq!(ipc_types::mesh::count_mesh_files(&run.mesh), 0);
}

#[test]
fn killing_the_logger_mid_run_leaves_the_control_unaffected() {
    // Without a logger.
    let mut plain = Run::start("nolog", &[], Duration::from_secs(180));
    let (ok, out) = plain.wait(|_| {});
    assert!(ok, "{out}");
    // With one, killed 1 s into the run.
    let rrd = std::env::temp_dir().join(format!("{}.rrd", unique("killed")));
    let mut run = Run::start("killlog", &["--save", &rrd.display().to_string()], Duration::from_secs(180));
    let (mut pid, mut killed) = (None, false);
    let (ok, stdout) = run.wait(|line| {
        if let Some(p) = line.strip_prefix("logger: pid ").and_then(|p| p.trim().parse::<i32>().ok()) {
            pid = Some(p);
        }
        // The plant is ticking (8000 lockstep ticks take about a second): kill it now.
        if let (Some(p), true) = (pid, line.starts_with("running:")) {
            // SAFETY: killing the logger this test's mesh started.
            unsafe { libc::kill(p, libc::SIGKILL) };
            killed = true;
        }
    });
    assert!(killed, "no logger pid line:\n{stdout}");
    assert!(ok, "the run must complete without its logger:\n{stdout}");
    assert!(stdout.contains("logger exited (killed by signal 9); the run goes on without it"), "{stdout}");
    let (a, b) = (results(&plain.out), results(&run.out));
    for j in 0..2 {
        assert_eq!(a[j]["mse"], b[j]["mse"], "joint {}: MSE changed by the logger's death", j + 1);
        assert_eq!(b[j]["deadline_misses"].as_u64(), Some(0));
    }
    assert_eq!(ipc_types::mesh::count_mesh_files(&run.mesh), 0);
}

/// A controller that rejects its measurements (an encoder spike: 1000 rad
/// added to joint 2's reading on ticks 400-404, far outside its
/// plausibility box) is reported: its count in results.json, the first and
/// last tick of the run in events.log, both as events in the recording.
#[test]
fn a_rejected_measurement_shows_in_the_results_the_events_log_and_the_viewer() {
    let rrd = std::env::temp_dir().join(format!("{}.rrd", unique("spike")));
    let mut run = Run::start_with(
        "spike",
        &["--duration", "2", "--save", &rrd.display().to_string()],
        &[("NEUROMESH_FAULT_ENCODER_SPIKE", "2@400@5")],
        Duration::from_secs(120),
    );
    let (ok, stdout) = run.wait(|_| {});
    assert!(ok, "run failed:\n{stdout}");
    let r = results(&run.out);
    let count = |key: &str| -> Vec<u64> { (0..2).map(|j| r[j][key].as_u64().unwrap()).collect() };
    assert_eq!(count("measurements_rejected"), [0, 5], "{r}");
    assert_eq!(count("no_reference"), [0, 0], "{r}");
    let log = std::fs::read_to_string(run.out.join("events.log")).unwrap();
    println!("{log}");
    assert!(log.contains("joint 2: from tick 400, measurement rejected"), "{log}");
    assert!(log.contains("joint 2: measurements rejected on 5 ticks, 400 to 404; normal again"), "{log}");
    assert!(!log.contains("joint 1: from tick"), "{log}");
    let texts = event_texts(&rrd);
    println!("viewer events: {texts:?}");
    assert!(texts.iter().any(|t| t.starts_with("joint 2: from tick 400, measurement rejected")), "{texts:?}");
    assert!(
        texts.iter().any(|t| t.starts_with("joint 2: normal again after 5 ticks to tick 404 of: measurement rejected")),
        "{texts:?}"
    );
    // Held, not learned from: joint 2 still tracks (its MSE a fraction of
    // the published figure, as without the spike).
    let mse = r[1]["mse"].as_f64().unwrap();
    assert!(mse < r[1]["published_mse"].as_f64().unwrap(), "{r}");
    let _ = std::fs::remove_file(&rrd);
}
