//! The Python examples (`examples/python/`) against the Rust payloads and a
//! live mesh: its ctypes mirrors have the Rust types' sizes, offsets and
//! type names, it watches every tick of a running mesh and moves it, and
//! MuJoCo as an outside plant (`launch/panda_mujoco.toml`) tracks as the
//! project's own simulator of the same URDF, in lockstep and in realtime,
//! and stops the mesh when it is killed.
//!
//! Needs Python with iceoryx2's package at the crate's version (PyPI
//! `iceoryx2==0.10.0`) and MuJoCo's (`mujoco==4.2.0`): tests/run.sh makes
//! a virtual environment with both.

mod support;

use std::process::Command;
use std::time::{Duration, Instant};

use ipc_types::iceoryx2::prelude::ZeroCopySend;
use ipc_types::{
    CtlRequest, CtlResponse, MotionProgress, MotionRequest, PlantReading, PlantState, PlantTorques, ProcessStatus,
    Setpoint, TuneRequest,
};
use support::*;

/// Python with iceoryx2's package at the crate's version: `$NEUROMESH_PYTHON`,
/// else the virtual environment tests/run.sh makes beside the build
/// (`<target>/neuromesh-py`), else `python3`. None when the test is opted out
/// (`NEUROMESH_TEST_SKIP=python`); a failure naming what is missing when it
/// cannot be found.
fn python(test: &str) -> Option<Command> {
    if opted_out("python", test) {
        return None;
    }
    let venv = target_dir().join("neuromesh-py/bin/python");
    let exe = std::env::var("NEUROMESH_PYTHON").ok().unwrap_or_else(|| {
        if venv.exists() {
            venv.display().to_string()
        } else {
            "python3".into()
        }
    });
    let want = iceoryx2_version();
    let probe = Command::new(&exe)
        .args(["-c", "import importlib.metadata as m, iceoryx2; print(m.version('iceoryx2'))"])
        .output();
    match probe {
        Ok(o) if o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == want => {}
        Ok(o) if o.status.success() => cannot_run(
            "python",
            test,
            &format!("{exe} has iceoryx2 {}, the crate is {want}", String::from_utf8_lossy(&o.stdout).trim()),
        ),
        _ => cannot_run("python", test, &format!("{exe} cannot import iceoryx2 (PyPI iceoryx2=={want})")),
    }
    let mut c = Command::new(exe);
    c.current_dir(repo());
    Some(c)
}

/// The iceoryx2 crate's version, from Cargo.lock (the Python package must match).
fn iceoryx2_version() -> String {
    let lock = std::fs::read_to_string(repo().join("Cargo.lock")).expect("Cargo.lock");
    let mut lines = lock.lines();
    while let Some(l) = lines.next() {
        if l == "name = \"iceoryx2\"" {
            let v = lines.next().expect("a version line");
            return v.trim_start_matches("version = ").trim_matches('"').to_string();
        }
    }
    panic!("Cargo.lock has no iceoryx2")
}

/// The Rust side of one mirrored payload: size, alignment, type name, field offsets.
struct Rust {
    name: &'static str,
    size: usize,
    align: usize,
    type_name: Option<&'static str>,
    offsets: Vec<(&'static str, usize)>,
}

macro_rules! layout {
    ($t:ty, $named:expr, [$($f:ident),*]) => {
        Rust {
            name: stringify!($t),
            size: core::mem::size_of::<$t>(),
            align: core::mem::align_of::<$t>(),
            type_name: $named,
            offsets: vec![$((stringify!($f), core::mem::offset_of!($t, $f))),*],
        }
    };
}

/// The name iceoryx2 checks when a port connects.
fn type_name<T: ZeroCopySend>() -> Option<&'static str> {
    // SAFETY: type_name only reads the name the derive wrote; it is unsafe
    // because a wrong *implementation* would break iceoryx2's type check.
    Some(unsafe { <T as ZeroCopySend>::type_name() })
}

#[test]
fn the_python_mirrors_have_the_rust_payloads_sizes_offsets_and_type_names() {
    let rust = [
        layout!(
            PlantState,
            type_name::<PlantState>(),
            [
                tick,
                time,
                round_trip_ns,
                publish_late_ns,
                wait_past_deadline_ns,
                q,
                dq,
                q_meas,
                dq_meas,
                u,
                chi1,
                chi2,
                surface,
                ident_error,
                trace_p,
                weight_norm,
                current,
                misses,
                bad_replies,
                mode,
                status,
                joints,
                flags
            ]
        ),
        layout!(MotionRequest, type_name::<MotionRequest>(), [command, count, to, duration, path]),
        layout!(TuneRequest, type_name::<TuneRequest>(), [value, key]),
        layout!(CtlRequest, type_name::<CtlRequest>(), [command, joint, motion, tune]),
        layout!(
            ProcessStatus,
            None,
            [name, state, pid, restarts, joint, fallback_ticks, last_fault, gains_state, _reserved, gains]
        ),
        layout!(MotionProgress, None, [start_tick, end_tick, joints, _reserved, q, path_error]),
        layout!(CtlResponse, type_name::<CtlResponse>(), [ok, count, tick, processes, motion, message]),
        layout!(
            PlantReading,
            type_name::<PlantReading>(),
            [seq, time, applied, q, dq, current, joints, flags, fault_joint, fault_code, message]
        ),
        layout!(PlantTorques, type_name::<PlantTorques>(), [seq, u, joints, flags]),
        layout!(Setpoint, type_name::<Setpoint>(), [seq, t, count, flags, q]),
    ];
    let Some(mut py) = python("the_python_mirrors_have_the_rust_payloads_sizes_offsets_and_type_names") else {
        return;
    };
    let o = py.args(["examples/python/neuromesh_ipc.py", "--layout"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let py: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for r in &rust {
        let p = &py[r.name];
        assert!(p.is_object(), "examples/python/neuromesh_ipc.py has no mirror of {}", r.name);
        assert_eq!(p["size"].as_u64(), Some(r.size as u64), "{}: size", r.name);
        assert_eq!(p["align"].as_u64(), Some(r.align as u64), "{}: alignment", r.name);
        assert_eq!(p["type_name"].as_str(), r.type_name, "{}: type name", r.name);
        let fields = p["offsets"].as_object().unwrap();
        assert_eq!(fields.len(), r.offsets.len(), "{}: fields {:?}", r.name, fields.keys().collect::<Vec<_>>());
        for (f, off) in &r.offsets {
            assert_eq!(fields.get(*f).and_then(|v| v.as_u64()), Some(*off as u64), "{}.{f}: offset", r.name);
        }
    }
}

#[test]
fn the_python_example_sees_every_tick_of_a_live_mesh_and_moves_it() {
    let Some(mut py) = python("the_python_example_sees_every_tick_of_a_live_mesh_and_moves_it") else {
        return;
    };
    let _slot = realtime_slot();
    let mut run = MeshRun::start(
        "launch/two_dof.toml",
        "python",
        &["--clock", "realtime", "--duration", "0"],
        Duration::from_secs(120),
    );
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    let o = py
        .args(["examples/python/move_and_watch.py", "--mesh", &mesh, "--to", "0.5,-0.3", "--duration", "2"])
        .args(["--timeout", "60"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    let (ok, stop) = ctl(&mesh, &["stop"]);
    let e = run.wait();
    assert!(ok, "{stop}");
    assert!(o.status.success(), "the example failed:\n{said}\n{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_str(said.lines().last().unwrap()).unwrap();
    eprintln!("{report}");
    assert_eq!(report["gaps"].as_u64(), Some(0), "every tick, in order: {report}");
    assert!(report["received"].as_u64().unwrap() >= 400 * 3, "at least the move and the settling: {report}");
    assert_eq!(report["answer"]["ok"].as_bool(), Some(true), "{report}");
    for err in report["errors"].as_array().unwrap() {
        // Measured 2e-6 to 3e-5 rad, as the Rust client's moves (tests/system_motion.rs).
        assert!(err.as_f64().unwrap() < 1e-4, "at rest on the target: {report}");
    }
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(json(&e.out, "motion.json").as_array().unwrap().len(), 1);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let _ = std::fs::remove_dir_all(&e.out);
}

/// examples/python/move_and_wait.py, `ctl move --wait` from Python: a move
/// reached (exit 0, the final errors), and one whose path a stopped
/// controller breaks (exit 1, the joint named, the reference held).
#[test]
fn the_python_example_waits_for_a_move_and_names_the_joint_that_breaks_its_path() {
    let test = "the_python_example_waits_for_a_move_and_names_the_joint_that_breaks_its_path";
    let Some(_) = python(test) else {
        return;
    };
    let _slot = realtime_slot();
    let mut run = MeshRun::start(
        "launch/two_dof.toml",
        "py-wait",
        &["--clock", "realtime", "--duration", "0"],
        Duration::from_secs(120),
    );
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    let wait = move |mesh: &str, extra: &[&str]| {
        let mut py = python(test).unwrap();
        let o = py.args(["examples/python/move_and_wait.py", "--mesh", mesh]).args(extra).output().unwrap();
        let said = String::from_utf8_lossy(&o.stdout).to_string();
        let report: serde_json::Value = serde_json::from_str(said.lines().last().unwrap_or("null"))
            .unwrap_or_else(|_| panic!("no JSON line:\n{said}\n{}", String::from_utf8_lossy(&o.stderr)));
        (o.status.success(), report)
    };
    let (ok, report) = wait(&mesh, &["--to", "0.5,-0.3", "--duration", "1", "--tolerance", "0.01"]);
    eprintln!("{report}");
    assert!(ok && report["outcome"] == "reached", "{report}");
    assert!(report["errors"].as_array().unwrap().iter().all(|e| e.as_f64().unwrap().abs() <= 0.01), "{report}");
    let pid = joint_pid(&mesh, 2);
    let m = mesh.clone();
    let waiter =
        std::thread::spawn(move || wait(&m, &["--to=-0.5,0.8", "--duration", "2", "--path-tolerance", "0.05"]));
    std::thread::sleep(Duration::from_millis(600));
    signal(pid, libc::SIGSTOP);
    let (ok, report) = waiter.join().unwrap();
    signal(pid, libc::SIGCONT);
    eprintln!("{report}");
    assert!(!ok && report["outcome"] == "path broken", "{report}");
    assert_eq!(report["joint"].as_u64(), Some(2), "{report}");
    assert_eq!(report["held"].as_bool(), Some(true), "{report}");
    let (ok, stop) = ctl(&mesh, &["stop"]);
    assert!(ok, "{stop}");
    let e = run.wait();
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let _ = std::fs::remove_dir_all(&e.out);
}

/// examples/python/stream_setpoints.py: a sine sent at 50 Hz with ±10 ms
/// of jitter from Python is followed (every setpoint taken, the arm within
/// the Rust client's bound of it, the effort rule kept) and the reference
/// comes to rest at its last setpoint.
#[test]
fn the_python_example_streams_setpoints_at_50_hz_with_jitter_and_the_arm_follows() {
    let Some(mut py) = python("the_python_example_streams_setpoints_at_50_hz_with_jitter_and_the_arm_follows") else {
        return;
    };
    let _slot = realtime_slot();
    let mut run = MeshRun::start(
        "launch/two_dof.toml",
        "py-stream",
        &["--clock", "realtime", "--duration", "0"],
        Duration::from_secs(120),
    );
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    std::thread::sleep(Duration::from_secs(1));
    let o = py.args(["examples/python/stream_setpoints.py", "--mesh", &mesh, "--seconds", "6"]).output().unwrap();
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    std::thread::sleep(Duration::from_secs(1));
    let (ok, stop) = ctl(&mesh, &["stop"]);
    let e = run.wait();
    assert!(ok, "{stop}");
    assert!(o.status.success(), "the example failed:\n{said}\n{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_str(said.lines().last().unwrap()).unwrap();
    eprintln!("{r}");
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert!(!e.stderr.contains("refused"), "{}", e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    // Sent as asked: 50 Hz on average, each send up to 10 ms off the 20 ms
    // grid (intervals 0–40 ms, and the scheduler's lateness).
    let rate = r["rate_hz"].as_f64().unwrap();
    assert!((rate - 50.0).abs() < 1.0, "{r}");
    assert!(r["interval_ms"]["max"].as_f64().unwrap() <= 45.0, "{r}");
    let log = std::fs::read_to_string(e.out.join("events.log")).unwrap();
    assert!(log.contains("stream: first setpoint") && log.contains("stream: ended"), "{log}");
    let edits = json(&e.out, "motion.json");
    let setpoints: Vec<&serde_json::Value> =
        edits.as_array().unwrap().iter().filter(|e| e["kind"] == "setpoint").collect();
    let k0 = setpoints[0]["arrival_tick"].as_u64().unwrap() as usize;
    let k_end = setpoints.last().unwrap()["arrival_tick"].as_u64().unwrap() as usize;
    let f = |key: &str| -> Vec<f64> { r[key].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
    let (centre, phase) = (f("centre"), f("phase"));
    let (a, w) = (r["amplitude"].as_f64().unwrap(), 2.0 * std::f64::consts::PI * r["frequency"].as_f64().unwrap());
    let want =
        |t: f64| -> Vec<f64> { (0..2).map(|j| centre[j] + a * ((w * t + phase[j]).sin() - phase[j].sin())).collect() };
    let s = series(&e.out, 2);
    // From 0.5 s into the stream (it starts where the arm is) to its last setpoint.
    let off = off_the_stream(&s, 0.0025, k0, k0 + 200..k_end, want);
    eprintln!("Python stream: |q - stream| rms, max per joint {off:?}");
    for (j, (rms, worst)) in off.iter().enumerate() {
        // The bound of tests/system_motion.rs's stream from a file.
        assert!(*rms < 0.015 && *worst < 0.03, "joint {}: rms {rms}, max {worst} rad off the stream", j + 1);
    }
    for j in json(&e.out, "results.json").as_array().unwrap() {
        let (sat, du) = (j["saturated_fraction"].as_f64().unwrap(), j["mean_abs_du"].as_f64().unwrap());
        let limit = j["torque_limit"].as_f64().unwrap();
        assert!(sat <= 0.01 && du <= 0.05 * limit, "joint {}: effort rule: {j}", j["joint"]);
    }
    // At rest at the stream's last setpoint.
    let last = f("last");
    for j in 0..2 {
        let qd = *s.qd[j].last().unwrap();
        assert!((qd - last[j]).abs() < 2e-3, "joint {}: the reference rests at {qd}, not {}", j + 1, last[j]);
    }
    let _ = std::fs::remove_dir_all(&e.out);
}

/// `PATH=<python's bin>:$PATH` for a launcher whose outside plant runs
/// `python3` (launch/panda_mujoco.toml): the Python of [`python`], which
/// must also import MuJoCo. None when opted out.
fn mujoco_path(test: &str) -> Option<String> {
    let mut py = python(test)?;
    let o = py.args(["-c", "import sys, mujoco; print(sys.executable)"]).output().unwrap();
    if !o.status.success() {
        cannot_run("python", test, "its Python cannot import mujoco (PyPI mujoco==4.2.0; tests/run.sh installs it)");
    }
    let exe = std::path::PathBuf::from(String::from_utf8_lossy(&o.stdout).trim());
    let bin = exe.parent().expect("python's directory").display().to_string();
    Some(format!("PATH={bin}:{}", std::env::var("PATH").unwrap_or_default()))
}

/// Per joint: MSE, saturated fraction and mean |du| (fraction of the limit) of a run.
fn figures(out: &std::path::Path) -> Vec<(f64, f64, f64)> {
    let r = json(out, "results.json");
    r.as_array()
        .unwrap()
        .iter()
        .map(|j| {
            let f = |k: &str| j[k].as_f64().unwrap_or(f64::NAN);
            (f("mse"), f("saturated_fraction"), f("mean_abs_du"))
        })
        .collect()
}

/// The effort rule after the first second: at most 1 % of ticks on the
/// bound, mean |du| at most 5 % of the limit, on every joint.
fn assert_effort_rule(what: &str, f: &[(f64, f64, f64)]) {
    for (j, &(_, sat, du)) in f.iter().enumerate() {
        assert!(
            sat <= 0.01 && du <= 0.05,
            "{what}: joint {}: {:.2} % saturated, mean |du| {:.2} %",
            j + 1,
            100.0 * sat,
            100.0 * du
        );
    }
}

#[test]
fn the_panda_on_mujoco_tracks_as_on_the_projects_own_simulator_in_lockstep_and_in_realtime() {
    let test = "the_panda_on_mujoco_tracks_as_on_the_projects_own_simulator_in_lockstep_and_in_realtime";
    let Some(path) = mujoco_path(test) else {
        return;
    };
    let minutes = Duration::from_secs(300);
    let ours = MeshRun::start("launch/panda_dnbc.toml", "panda-own", &[], minutes).wait();
    assert!(ours.success, "stdout:\n{}\nstderr:\n{}", ours.stdout, ours.stderr);
    let own = figures(&ours.out);
    let mujoco = |tag: &str, extra: &[&str]| {
        let mesh = unique_mesh(tag);
        let e = MeshRun::start_prefixed(&["env", &path], "launch/panda_mujoco.toml", &mesh, extra, minutes).wait();
        assert!(e.success, "{tag}: stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
        let names = process_names(&e);
        for j in 1..=7 {
            assert!(names.contains(&format!("joint {j}")), "{tag}: one controller process per joint: {names:?}");
        }
        assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "{tag}: the run left shared-memory files");
        e
    };
    // Lockstep: the two simulators of one URDF (MuJoCo reporting positions
    // only, as the project's encoders) give the same tracking: measured
    // within 4 % on every joint.
    let lock = mujoco("panda-mujoco", &[]);
    let theirs = figures(&lock.out);
    assert_effort_rule("MuJoCo, lockstep", &theirs);
    for (j, (a, b)) in own.iter().zip(&theirs).enumerate() {
        let ratio = b.0 / a.0;
        eprintln!("joint {}: MSE {:.4e} on MuJoCo, {:.4e} on our simulator ({ratio:.3}x)", j + 1, b.0, a.0);
        assert!((1.0 / 3.0..=3.0).contains(&ratio), "lockstep, joint {}: MuJoCo's MSE is {ratio:.2}x ours", j + 1);
    }
    // Realtime: the plant's own clock paces the mesh at 1 kHz; what it and
    // the controllers missed is reported, and the tracking stays near.
    let _slot = realtime_slot();
    let rt = mujoco("panda-mujoco-rt", &["--clock", "realtime"]);
    let run = json(&rt.out, "run.json");
    assert_eq!(run["ticks_received"].as_u64(), Some(20_000), "{run}");
    let (skipped, misses) = (run["plant_periods_skipped"].as_u64(), run["miss_causes"]["ticks_with_misses"].as_u64());
    eprintln!("realtime: {skipped:?} plant periods skipped, {misses:?} ticks with a controller's miss");
    assert!(skipped.is_some() && misses.is_some(), "run.json reports both: {run}");
    let fast = figures(&rt.out);
    assert_effort_rule("MuJoCo, realtime", &fast);
    // Measured 1.0-2.4x on joints 2-7 and 2-9x on joint 1 (whose MSE is the
    // smallest, 8e-10) over five runs with 6-48 periods skipped: 20x, for a
    // run that skipped at most 50. A skipped period is one on held torques,
    // and a noisy hour's runs skip many, in bursts (133 skipped: joint 1 at
    // 33x; 547: at 943x, 7.6e-7 rad²): then the run is held to tracking at
    // all, every joint under 1e-5 rad² (3 mrad rms; an outside plant that
    // mistook the torques would be far off), with the effort rule above.
    let skipped = skipped.unwrap_or(0);
    for (j, (a, b)) in own.iter().zip(&fast).enumerate() {
        let ratio = b.0 / a.0;
        eprintln!("joint {}: realtime MSE {:.4e} on MuJoCo ({ratio:.2}x our lockstep)", j + 1, b.0);
        if skipped <= 50 {
            assert!(ratio <= 20.0, "realtime, joint {}: MuJoCo's MSE is {ratio:.1}x our lockstep", j + 1);
        } else {
            assert!(b.0 <= 1e-5, "realtime, joint {}: MSE {:.3e} with {skipped} periods skipped", j + 1, b.0);
        }
    }
    for d in [&ours.out, &lock.out, &rt.out] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_killed_outside_plant_stops_the_mesh_with_a_message_and_leaves_nothing() {
    let test = "a_killed_outside_plant_stops_the_mesh_with_a_message_and_leaves_nothing";
    let Some(path) = mujoco_path(test) else {
        return;
    };
    let _slot = realtime_slot();
    let mesh = unique_mesh("mujoco-kill");
    let extra = ["--clock", "realtime", "--duration", "0"];
    let mut run =
        MeshRun::start_prefixed(&["env", &path], "launch/panda_mujoco.toml", &mesh, &extra, Duration::from_secs(120));
    let plant: u32 = run.wait_line("outside plant: pid")["outside plant: pid ".len()..]
        .split(' ')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("the plant's pid");
    let gateway = run.processes().into_iter().find(|(n, _)| n == "gateway").expect("a gateway").1;
    run.wait_line("running:");
    std::thread::sleep(Duration::from_secs(2));
    signal(plant, libc::SIGKILL);
    let killed = Instant::now();
    while alive(gateway) && killed.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let stopped = killed.elapsed();
    eprintln!("the gateway stopped {:.1} ms after the plant was killed", stopped.as_secs_f64() * 1e3);
    let e = run.wait();
    assert!(!e.success, "a run whose plant died must fail:\n{}", e.stdout);
    for said in ["the outside plant", "no reading for", "it died or hung", "killed by signal 9"] {
        assert!(e.stderr.contains(said), "the message says {said:?}:\n{}", e.stderr);
    }
    // Every tick before the fault is recorded: the gateway failed at the
    // read of tick K, and ticks 0..K are in the results.
    let failed_at: u64 = e
        .stderr
        .split("tick ")
        .filter_map(|s| s.split(':').next().and_then(|k| k.parse().ok()))
        .next()
        .expect("the gateway's message names the tick it stopped at");
    let ticks = json(&e.out, "run.json")["ticks_received"].as_u64().unwrap();
    assert_eq!(ticks, failed_at, "ticks recorded, and the tick the gateway stopped at");
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let _ = std::fs::remove_dir_all(&e.out);
}

/// The plant conformance suite (nm-plant) on the MuJoCo outside plant, in
/// lockstep: each plant the suite makes is the gateway's side
/// (`ExternalPlant`, in this process) and a `mujoco_plant.py` process;
/// broken, that process is killed.
struct MuJoCo {
    launch: nm_config::Launch,
    mesh: ipc_types::Mesh,
    python: String,
    plant: Option<std::process::Child>,
}

impl MuJoCo {
    /// The last plant process: stopped by its gateway side's drop, else killed after 5 s.
    fn end_plant(&mut self) {
        if let Some(mut c) = self.plant.take() {
            let until = Instant::now() + Duration::from_secs(5);
            while c.try_wait().unwrap().is_none() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for MuJoCo {
    fn drop(&mut self) {
        self.end_plant();
        ipc_types::mesh::remove_mesh_files(self.mesh.name());
    }
}

impl nm_plant::conformance::Subject for MuJoCo {
    type P = nm_plant_external::ExternalPlant;
    fn make(&mut self) -> Self::P {
        self.end_plant();
        let plant = nm_plant_external::ExternalPlant::open(&self.launch, &self.mesh).unwrap();
        let csv = |v: Vec<String>| v.join(",");
        let joints = csv(self.launch.robot().link.iter().map(|l| l.name.clone()).collect());
        let q0 = csv(self.launch.q0().iter().map(|q| q.to_string()).collect());
        let child = Command::new(&self.python)
            .current_dir(repo().join("launch"))
            .args(["../examples/python/mujoco_plant.py", "--urdf", "robots/panda.urdf", "--velocity", "none"])
            .args(["--mesh", self.mesh.name(), "--period", "0.001", "--clock", "lockstep"])
            .args(["--joints", &joints, "--q0", &q0])
            .stdin(std::process::Stdio::null())
            .spawn()
            .expect("start mujoco_plant.py");
        self.plant = Some(child);
        plant
    }
    fn break_it(&mut self, _plant: &mut Self::P) {
        if let Some(c) = self.plant.as_mut() {
            let _ = c.kill();
        }
    }
    /// The robot file's gravity at the start: the arm stays near it.
    fn hold(&self, n: usize) -> Vec<f64> {
        use nm_dynamics::Dynamics;
        let mut g = vec![0.0; n];
        self.launch.robot().chain().unwrap().gravity(&self.launch.q0(), &mut g);
        g
    }
}

#[test]
fn the_mujoco_plant_passes_the_plant_conformance_suite() {
    let test = "the_mujoco_plant_passes_the_plant_conformance_suite";
    let Some(path) = mujoco_path(test) else {
        return;
    };
    let python = format!("{}/python3", path["PATH=".len()..].split(':').next().unwrap());
    let mut launch = nm_runtime::load_launch(&repo().join("launch/panda_mujoco.toml")).unwrap();
    launch.run.watchdog = 1.0;
    // The only mesh this test process joins (iceoryx2's config is process-wide).
    let mesh = ipc_types::Mesh::join(&unique_mesh("mujoco-conf"), "gateway").unwrap();
    nm_plant::conformance::check(&mut MuJoCo { launch, mesh, python, plant: None });
}
