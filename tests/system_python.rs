//! The Python example (`examples/python/`) against the Rust payloads and a
//! live mesh: its ctypes mirrors have the Rust types' sizes, offsets and
//! type names, and it watches every tick of a running mesh and moves it.
//!
//! Needs Python with iceoryx2's package at the crate's version (PyPI
//! `iceoryx2==0.10.0`): tests/run.sh makes a virtual environment with it.

mod support;

use std::process::Command;
use std::time::Duration;

use ipc_types::iceoryx2::prelude::ZeroCopySend;
use ipc_types::{CtlRequest, CtlResponse, MotionRequest, PlantState, ProcessStatus, TuneRequest};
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
        layout!(CtlResponse, type_name::<CtlResponse>(), [ok, count, tick, processes, message]),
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
