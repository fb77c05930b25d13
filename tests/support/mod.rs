//! Harness for multi-process system tests: every mesh gets its own name (so its
//! own iceoryx2 prefix), a watchdog kills a run that overstays, and whatever
//! happens the run's processes are gone and its shared-memory files removed.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The `neuromesh` executable: the package's own in the neuromesh package's
/// tests; beside `nm-bridge` in that package's (cargo builds both with
/// `cargo test --workspace`).
pub static NEUROMESH: std::sync::LazyLock<PathBuf> = std::sync::LazyLock::new(|| {
    let exe = option_env!("CARGO_BIN_EXE_neuromesh")
        .map(PathBuf::from)
        .or_else(|| option_env!("CARGO_BIN_EXE_nm-bridge").map(|b| PathBuf::from(b).with_file_name("neuromesh")))
        .expect("a test of the neuromesh or nm-bridge package");
    assert!(exe.exists(), "{} is not built: `cargo test --release --workspace`", exe.display());
    exe
});

/// The repository root (launch files are named relative to it).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A mesh name no other test (or test process) uses.
pub fn unique_mesh(tag: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::SeqCst);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
    format!("t-{tag}-{}-{n}-{nanos:x}", std::process::id())
}

/// A running `neuromesh run`, killed and cleaned up on drop.
pub struct MeshRun {
    pub mesh: String,
    pub out: PathBuf,
    child: Child,
    lines: mpsc::Receiver<String>,
    stderr: std::thread::JoinHandle<String>,
    pub stdout: Vec<String>,
    deadline: Instant,
}

/// How a run ended.
pub struct Ended {
    pub success: bool,
    pub stdout: String,
    pub stderr: String,
    pub out: PathBuf,
}

impl MeshRun {
    /// Start `neuromesh run <launch> --out <tmp> --mesh <unique> --quiet <extra…>`
    /// with a watchdog of `timeout`.
    pub fn start(launch: &str, tag: &str, extra: &[&str], timeout: Duration) -> Self {
        Self::start_named(launch, &unique_mesh(tag), extra, timeout)
    }

    /// [`MeshRun::start`] with the mesh name given (the hosts of one mesh
    /// across hosts share it).
    pub fn start_named(launch: &str, mesh: &str, extra: &[&str], timeout: Duration) -> Self {
        Self::start_prefixed(&[], launch, mesh, extra, timeout)
    }

    /// [`MeshRun::start_named`] through a command that execs it, e.g.
    /// `ip netns exec NS` (the pid stays the launcher's).
    pub fn start_prefixed(prefix: &[&str], launch: &str, mesh: &str, extra: &[&str], timeout: Duration) -> Self {
        let mesh = mesh.to_string();
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let out = std::env::temp_dir().join(format!("neuromesh-test-{mesh}-{n}"));
        let mut cmd = match prefix.split_first() {
            Some((first, rest)) => {
                let mut c = Command::new(first);
                c.args(rest).arg(&*NEUROMESH);
                c
            }
            None => Command::new(&*NEUROMESH),
        };
        let mut child = cmd
            .current_dir(repo())
            .args(["run", launch, "--quiet", "--mesh", &mesh, "--out"])
            .arg(&out)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start neuromesh");
        let (tx, lines) = mpsc::channel();
        let stdout = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut err = child.stderr.take().unwrap();
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = err.read_to_string(&mut s);
            s
        });
        Self { mesh, out, child, lines, stderr, stdout: Vec::new(), deadline: Instant::now() + timeout }
    }

    /// Wait for a stdout line starting with `prefix` (watchdog applies).
    pub fn wait_line(&mut self, prefix: &str) -> String {
        loop {
            let left = self.deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left.min(Duration::from_millis(200))) {
                Ok(line) => {
                    self.stdout.push(line.clone());
                    if line.starts_with(prefix) {
                        return line;
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) if Instant::now() < self.deadline => {}
                Err(_) => panic!("no line {prefix:?} before the watchdog/exit; stdout so far: {:?}", self.stdout),
            }
        }
    }

    /// The launcher's pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The pids of the mesh's processes by name, from the launcher's "processes:" line.
    pub fn processes(&mut self) -> Vec<(String, u32)> {
        let line = self.wait_line("processes:");
        line["processes:".len()..]
            .split(',')
            .filter_map(|p| {
                let p = p.trim();
                let (name, pid) = p.rsplit_once(' ')?;
                Some((name.to_string(), pid.parse().ok()?))
            })
            .collect()
    }

    /// Wait for the launcher to exit (watchdog: kill it and fail).
    pub fn wait(mut self) -> Ended {
        let status = loop {
            if let Some(s) = self.child.try_wait().expect("wait") {
                break s;
            }
            if Instant::now() > self.deadline {
                self.kill();
                panic!("watchdog: neuromesh run of mesh {} overstayed; stdout {:?}", self.mesh, self.stdout);
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        while let Ok(l) = self.lines.recv_timeout(Duration::from_millis(500)) {
            self.stdout.push(l);
        }
        let stderr = std::mem::replace(&mut self.stderr, std::thread::spawn(String::new)).join().unwrap_or_default();
        Ended { success: status.success(), stdout: self.stdout.join("\n"), stderr, out: self.out.clone() }
    }

    fn kill(&mut self) {
        // SAFETY: signalling our own child; its children get SIGTERM by PDEATHSIG.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGKILL) };
        let _ = self.child.wait();
    }
}

impl Drop for MeshRun {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            self.kill();
            std::thread::sleep(Duration::from_millis(300));
        }
        ipc_types::mesh::remove_mesh_files(&self.mesh);
    }
}

/// `neuromesh ctl --mesh MESH <args…>` (from the repository root): whether
/// it succeeded, and what it printed (stdout then stderr).
pub fn ctl(mesh: &str, args: &[&str]) -> (bool, String) {
    let o = Command::new(&*NEUROMESH).current_dir(repo()).args(["ctl", "--mesh", mesh]).args(args).output().unwrap();
    (o.status.success(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

/// The pid of joint `joint`'s controller in a running mesh, from `ctl status`.
#[allow(dead_code)] // not every test binary uses every helper
pub fn joint_pid(mesh: &str, joint: u32) -> u32 {
    let (ok, status) = ctl(mesh, &["status"]);
    assert!(ok, "{status}");
    status
        .lines()
        .find(|l| l.starts_with(&format!("joint {joint} ")))
        .and_then(|l| l.split_whitespace().nth(3)?.parse().ok())
        .unwrap_or_else(|| panic!("no pid of joint {joint} in {status}"))
}

/// Send `sig` to process `pid` (a test's own mesh process).
#[allow(dead_code)] // not every test binary uses every helper
pub fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: plain kill(2) on a pid of this test's own mesh.
    let rc = unsafe { libc::kill(pid as libc::pid_t, sig) };
    assert_eq!(rc, 0, "kill({pid}, {sig}): {}", std::io::Error::last_os_error());
}

/// Whether a process is still alive.
pub fn alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    unsafe { libc::kill(pid as libc::pid_t, 0) == 0 }
}

/// The kernel's name of a process (/proc/<pid>/comm).
pub fn comm(pid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/comm")).unwrap_or_default().trim().to_string()
}

/// A run's timeseries.csv by tick: t, and per joint the true position, the
/// reference, their difference, the applied torque and the mode.
pub struct Series {
    pub t: Vec<f64>,
    pub q: Vec<Vec<f64>>,
    pub qd: Vec<Vec<f64>>,
    /// q - qd.
    pub err: Vec<Vec<f64>>,
    pub u: Vec<Vec<f64>>,
    pub mode: Vec<Vec<u8>>,
    /// 1 where the joint's command missed the tick's deadline.
    pub miss: Vec<Vec<u8>>,
    /// 1 where the joint's reply over a hardware link was bad (its reading
    /// held); all 0 for a run without `bad` columns (a simulated plant).
    pub bad: Vec<Vec<u8>>,
}

/// The time series of a finished run with `joints` joints.
pub fn series(out: &std::path::Path, joints: usize) -> Series {
    let text = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap_or_default().split(',').collect();
    let miss_col: Vec<usize> = (1..=joints)
        .map(|j| header.iter().position(|h| *h == format!("miss{j}")).expect("a miss column per joint"))
        .collect();
    let bad_col: Vec<Option<usize>> =
        (1..=joints).map(|j| header.iter().position(|h| *h == format!("bad{j}"))).collect();
    let per_joint = || vec![vec![]; joints];
    let mut s = Series {
        t: vec![],
        q: per_joint(),
        qd: per_joint(),
        err: per_joint(),
        u: per_joint(),
        mode: vec![vec![]; joints],
        miss: vec![vec![]; joints],
        bad: vec![vec![]; joints],
    };
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
        s.t.push(v[0]);
        for j in 0..joints {
            let c = 1 + 5 * j;
            s.q[j].push(v[c]);
            s.qd[j].push(v[c + 1]);
            s.err[j].push(v[c] - v[c + 1]);
            s.u[j].push(v[c + 3]);
            s.mode[j].push(v[c + 4] as u8);
            s.miss[j].push(v[miss_col[j]] as u8);
            s.bad[j].push(bad_col[j].map_or(0, |c| v[c] as u8));
        }
    }
    s
}

/// The longest run of `true` in `flags`: its ticks [from, to) (0..0 if none).
pub fn longest_run(flags: impl IntoIterator<Item = bool>) -> std::ops::Range<usize> {
    let (mut best, mut start) = (0..0, None);
    for (i, f) in flags.into_iter().chain(std::iter::once(false)).enumerate() {
        match (f, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s > best.len() {
                    best = s..i;
                }
                start = None;
            }
            _ => {}
        }
    }
    best
}

/// Parse a JSON file of the run directory.
pub fn json(out: &std::path::Path, name: &str) -> serde_json::Value {
    let path = out.join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The expected figures of one launch file (tests/expected.toml, measured by
/// launch/expected_figures.sh), per joint: the tracking MSE, the
/// identifier's MSE (NaN: the scheme has none), and the effort after the
/// first second (saturated share of ticks, mean |du| over the limit).
pub struct Expected {
    pub mse: Vec<f64>,
    pub ident_mse: Vec<f64>,
    pub saturated: Vec<f64>,
    pub mean_du: Vec<f64>,
    /// A realtime entry's worst MSE over many runs (`mse_max`; their
    /// learning takes different paths: a 3x spread), if it has one.
    pub mse_max: Option<Vec<f64>>,
}

/// The expected figures of `name` (the launch file's stem, e.g. "two_dof").
pub fn expected(name: &str) -> Expected {
    let path = repo().join("tests/expected.toml");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let table: toml::Table = text.parse().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let entry = table.get(name).unwrap_or_else(|| panic!("{}: no [{name}]", path.display()));
    let list = |key: &str| -> Vec<f64> {
        entry
            .get(key)
            .and_then(|v| v.as_array())
            .unwrap_or_else(|| panic!("{}: [{name}] has no {key}", path.display()))
            .iter()
            .map(|v| v.as_float().unwrap_or_else(|| panic!("{}: [{name}] {key}: {v} is not a number", path.display())))
            .collect()
    };
    Expected {
        mse: list("mse"),
        ident_mse: list("ident_mse"),
        saturated: list("saturated"),
        mean_du: list("mean_du"),
        mse_max: entry.get("mse_max").map(|_| list("mse_max")),
    }
}

/// What a run's figures are held to.
#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Against {
    /// The launch file's expected figures: MSE within 3x both ways, the
    /// identifier's MSE and the effort at most 2x (a lockstep run computes
    /// them to the bit; a realtime run within its spread).
    Expected,
    /// A run with the controllers told a wrong inertia (the issue-15
    /// robustness bound): MSE at most 3x the file's nominal figures, the
    /// identifier's MSE and the effort at most [`NOMINAL_EFFORT`] times.
    Nominal,
    /// A realtime run against the virtual ANAT (the serial link's bad
    /// replies vary from run to run: 29-330 in four runs on one machine):
    /// MSE at most twice the worst of many runs (`mse_max`; the learning
    /// takes different paths from run to run, whatever the bad replies: 7x
    /// apart in 27 runs) and at least a third of the expected; the identifier's MSE at most 10x the median
    /// of those runs (they spanned 6x); the effort within the SPEC §8 rule
    /// (their worst mean |du|, 2.5 %, is half of it).
    Realtime,
    /// [`Against::Realtime`] on a machine the hypervisor made noisy during
    /// the run ([`realtime_against`]): its stalls of 10-30 ms make the
    /// joints miss deadlines and the link lose bursts of replies (seen: 42
    /// bad replies and joint 3's MSE 3x the worst of the 27 runs, at a
    /// noisy hour). Only what no machine may move: every joint at or below
    /// the published MSE, the SPEC §8 effort rule, the position limits,
    /// every tick.
    RealtimeNoisy,
}

/// [`Against::Realtime`] if the hypervisor left the machine quiet over
/// `steal` (docs/testing.md), else [`Against::RealtimeNoisy`]; says which.
pub fn realtime_against(what: &str, steal: &nm_testkit::steal::Steal) -> Against {
    let quiet = steal.quiet();
    println!(
        "{what}: {}; held to {}",
        steal.summary(),
        if quiet { "the realtime figures" } else { "the published figures only" }
    );
    if quiet {
        Against::Realtime
    } else {
        Against::RealtimeNoisy
    }
}

/// How far a run told a wrong inertia (x0.5, x2) may take the identifier's
/// MSE and the effort above the nominal figures: measured 2026-12-19 over
/// every shipped launch file, at most 2.13x (identifier MSE) and 1.87x
/// (mean |du|, none saturated); twice the worst.
pub const NOMINAL_EFFORT: f64 = 4.3;

/// The effort bound: `factor` times the expected figure, plus `floor` (an
/// expected 0 must not demand exactly 0: a tick or a rounding), and never
/// above the SPEC §8 rule `rule`.
fn effort_bound(expected: f64, factor: f64, floor: f64, rule: f64) -> f64 {
    (factor * expected + floor).min(rule)
}

/// Checks a finished run's results.json against its launch file's expected
/// figures (`name`, see [`expected`]) and the SPEC §8 rules: every joint at
/// or below the published MSE (if the scheme has one), the effort rule (at most 1 % of the ticks
/// saturated, mean |du| at most 5 % of the limit, after the first second),
/// inside its position limits, every tick run. Returns results.json.
pub fn check_complete_run(
    out: &std::path::Path,
    name: &str,
    against: Against,
    schemes: &[&str],
    ticks: u64,
) -> serde_json::Value {
    let want = expected(name);
    let results = json(out, "results.json");
    let joints = results.as_array().expect("results.json is a list");
    assert_eq!(joints.len(), schemes.len());
    assert_eq!(want.mse.len(), schemes.len(), "tests/expected.toml [{name}]: one figure per joint");
    for (j, r) in joints.iter().enumerate() {
        let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("joint {}: no {k} in {r}", j + 1));
        let who = format!("{name} joint {} ({})", j + 1, schemes[j]);
        assert_eq!(r["joint"].as_u64(), Some(j as u64 + 1));
        assert_eq!(r["scheme"].as_str(), Some(schemes[j]), "{who}");
        let (mse, e) = (f("mse"), want.mse[j]);
        // The baseline PID has no published figure (null).
        if let Some(p) = r["published_mse"].as_f64() {
            assert!(mse > 0.0 && mse <= p, "{who}: mse {mse:e} vs published {p:e}");
        }
        match against {
            Against::Expected => assert!(
                mse <= 3.0 * e && mse >= e / 3.0,
                "{who}: mse {mse:e} is not within 3x of the expected {e:e} (tests/expected.toml)"
            ),
            Against::Realtime => {
                let worst = want.mse_max.as_ref().map_or(e, |m| m[j]);
                assert!(
                    mse <= 2.0 * worst && mse >= e / 3.0,
                    "{who}: mse {mse:e} outside [{:e}, {:e}]: a third of the expected {e:e}, twice the worst \
                     {worst:e} (tests/expected.toml)",
                    e / 3.0,
                    2.0 * worst
                )
            }
            Against::Nominal => {
                assert!(mse <= 3.0 * e, "{who}: mse {mse:e} is above 3x the nominal {e:e} (tests/expected.toml)")
            }
            Against::RealtimeNoisy => {}
        }
        // The effort: the file's own figure (tests/expected.toml) within the
        // margin, and the SPEC §8 rule (1 % of ticks saturated, mean |du| 5 %
        // of the limit) in any case.
        let factor = match against {
            Against::Expected => 2.0,
            Against::Nominal => NOMINAL_EFFORT,
            Against::Realtime | Against::RealtimeNoisy => f64::INFINITY,
        };
        let (sat, du) = (f("saturated_fraction"), f("mean_abs_du"));
        let sat_bound = effort_bound(want.saturated[j], factor, 1e-3, 0.01);
        let du_bound = effort_bound(want.mean_du[j], factor, 1e-6, 0.05);
        assert!(sat <= sat_bound, "{who}: saturated {sat:e} above {sat_bound:e} (expected {:e})", want.saturated[j]);
        assert!(du <= du_bound, "{who}: mean |du| {du:e} above {du_bound:e} (expected {:e})", want.mean_du[j]);
        // Did the loop run? (A wrist's torque can be 5e-4 of its limit: the UR5's joint 6.)
        assert!(f("rms_torque") > 1e-5 * f("torque_limit"), "{who}: rms {} (did the loop run?)", f("rms_torque"));
        assert_eq!(r["within_position_limits"].as_bool(), Some(true), "{who}: left its position limits: {r}");
        // The identifier's own MSE: DNBC has one (its estimate against the
        // measured position, far below the tracking MSE's scale of the
        // reference); DNBS and PID have no identifier.
        match schemes[j] {
            "dnbc" => {
                let (m, e) = (f("ident_mse"), want.ident_mse[j]);
                let (lo, hi) = match against {
                    Against::Expected => (e / 3.0, 2.0 * e),
                    Against::Nominal => (0.0, NOMINAL_EFFORT * e),
                    Against::Realtime => (0.0, 10.0 * e),
                    Against::RealtimeNoisy => (0.0, f64::INFINITY),
                };
                assert!(m > lo && m <= hi, "{who}: identification MSE {m:e} outside ({lo:e}, {hi:e}] (expected {e:e})");
            }
            _ => assert!(r["ident_mse"].is_null(), "{who}: no identifier, yet ident_mse {}", r["ident_mse"]),
        }
        assert_eq!(r["ticks"].as_u64(), Some(ticks), "{who}");
    }
    let run = json(out, "run.json");
    assert_eq!(run["ticks_received"].as_u64(), Some(ticks), "{run}");
    assert_eq!(run["lost_samples"].as_u64(), Some(0));
    results
}

/// Run `neuromesh sim` (one process, no IPC) on a launch file.
pub fn sim(launch: &str, out: &std::path::Path) {
    sim_with(launch, out, &[]);
}

/// [`sim`] with more arguments, e.g. `["--duration", "5"]`.
pub fn sim_with(launch: &str, out: &std::path::Path, extra: &[&str]) {
    let o = Command::new(&*NEUROMESH)
        .current_dir(repo())
        .args(["sim", launch])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run sim");
    assert!(o.status.success(), "sim {launch} failed: {}", String::from_utf8_lossy(&o.stderr));
}

/// A complete `neuromesh run` in lockstep (watchdog 240 s) that must succeed
/// and leave no shared-memory files. Returns how it ended and the mesh name.
pub fn lockstep_run(launch: &str, tag: &str) -> (Ended, String) {
    lockstep_run_with(launch, tag, &[])
}

/// [`lockstep_run`] with more `neuromesh run` arguments.
pub fn lockstep_run_with(launch: &str, tag: &str, extra: &[&str]) -> (Ended, String) {
    let args: Vec<&str> = ["--clock", "lockstep"].iter().chain(extra).copied().collect();
    let run = MeshRun::start(launch, tag, &args, Duration::from_secs(240));
    let mesh = run.mesh.clone();
    let ended = run.wait();
    assert!(ended.success, "run failed\nstdout:\n{}\nstderr:\n{}", ended.stdout, ended.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    (ended, mesh)
}

/// The process names of the launcher's "processes:" line of a finished run.
pub fn process_names(ended: &Ended) -> Vec<String> {
    let line = ended.stdout.lines().find(|l| l.starts_with("processes:")).expect("a processes: line");
    line["processes:".len()..]
        .split(',')
        .filter_map(|p| p.trim().rsplit_once(' ').map(|(n, _)| n.to_string()))
        .collect()
}

/// A copy of a repository launch file with `extra` TOML appended (and the
/// robot named by its absolute path), in a fresh temporary folder.
pub fn launch_variant(launch: &str, tag: &str, extra: &str) -> PathBuf {
    launch_edit(launch, tag, &[], extra)
}

/// [`launch_variant`], after replacing each `(from, to)` of `edits` (each
/// `from` must occur in the file).
pub fn launch_edit(launch: &str, tag: &str, edits: &[(&str, &str)], extra: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(repo().join(launch)).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{launch} has no {from:?}");
        text = text.replace(from, to);
    }
    let dir = repo().join(launch).parent().unwrap().canonicalize().unwrap();
    let robot_line = text.lines().find(|l| l.starts_with("robot = ")).expect("a robot line");
    let rel = robot_line.trim_start_matches("robot = ").trim_matches('"');
    let text = text.replace(robot_line, &format!("robot = {:?}", dir.join(rel).display().to_string()));
    let out = std::env::temp_dir().join(unique_mesh(tag));
    std::fs::create_dir_all(&out).unwrap();
    let path = out.join("launch.toml");
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

static REALTIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Realtime meshes measure timing on a 2-core machine: one at a time per test
/// binary (cargo runs test binaries one after another). Hold the guard for
/// the test's whole realtime part.
pub fn realtime_slot() -> std::sync::MutexGuard<'static, ()> {
    REALTIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// The environment variable that opts tests out of what this machine cannot
/// give them (comma-separated needs: `python`, `netns`, `shm`); README, tests/run.sh.
pub const SKIP_VAR: &str = "NEUROMESH_TEST_SKIP";

/// Whether the user opted out of the tests that need `need` (see [`SKIP_VAR`]);
/// if so the skip is recorded (stderr, and the file `NEUROMESH_SKIP_LOG`
/// names, which tests/run.sh lists at the end of the run). Call first thing,
/// and return from the test when it says true.
pub fn opted_out(need: &str, test: &str) -> bool {
    let list = std::env::var(SKIP_VAR).unwrap_or_default();
    if !list.split(',').any(|s| s.trim() == need) {
        return false;
    }
    eprintln!("skipped ({SKIP_VAR}={need}): {test}");
    if let Ok(log) = std::env::var("NEUROMESH_SKIP_LOG") {
        use std::io::Write;
        if let Ok(mut f) = std::fs::OpenOptions::new().append(true).create(true).open(log) {
            let _ = writeln!(f, "{test} ({need})");
        }
    }
    true
}

/// A test that cannot run here and was not opted out: fail, naming what is
/// missing and how to give it or opt out.
pub fn cannot_run(need: &str, test: &str, missing: &str) -> ! {
    panic!(
        "{test} cannot run here: {missing}. `tests/run.sh` installs or makes what the tests need; \
         or opt this test out with {SKIP_VAR}={need}"
    )
}

/// The build directory this test binary runs from (`<target>/release/deps/…`).
pub fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    exe.ancestors().nth(3).expect("<target>/<profile>/deps/<test>").to_path_buf()
}

/// How far the arm stayed from a setpoint stream `want(t)` (the stream's
/// own time t, 0 at its first setpoint, taken to be tick `k0`'s: its
/// arrival), over the ticks `span`: per joint, the rms and the largest
/// |q − want|, rad (or m).
#[allow(dead_code)] // not every test binary uses every helper
pub fn off_the_stream(
    s: &Series,
    period: f64,
    k0: usize,
    span: std::ops::Range<usize>,
    want: impl Fn(f64) -> Vec<f64>,
) -> Vec<(f64, f64)> {
    let n = s.q.len();
    let (mut sq, mut worst) = (vec![0.0; n], vec![0.0f64; n]);
    for k in span.clone() {
        let w = want((k - k0) as f64 * period);
        for j in 0..n {
            let e = (s.q[j][k] - w[j]).abs();
            sq[j] += e * e;
            worst[j] = worst[j].max(e);
        }
    }
    (0..n).map(|j| ((sq[j] / span.len() as f64).sqrt(), worst[j])).collect()
}
