//! The real multi-process mesh on the 2-DOF arm under DNBC.

mod support;

use std::time::Duration;

use support::*;

/// Published real-time figures (SPEC §8), rad², and the actuator limits, N m.
const DNBC: [f64; 2] = [8.3325e-6, 1.5e-3];
const DNBS: [f64; 2] = [4.1611e-5, 1.3e-3];
const LIMITS: [f64; 2] = [150.0, 15.0];

fn lockstep_run(launch: &str, tag: &str) -> (Ended, String) {
    let run = MeshRun::start(launch, tag, &["--clock", "lockstep"], Duration::from_secs(240));
    let mesh = run.mesh.clone();
    let ended = run.wait();
    assert!(ended.success, "run failed\nstdout:\n{}\nstderr:\n{}", ended.stdout, ended.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    (ended, mesh)
}

/// Check results.json and run.json of a full 20 s lockstep run: per joint the
/// scheme, the MSE against the published figure, the torque and effort
/// figures, no misses, nothing lost.
fn check_full_run(e: &Ended, schemes: [&str; 2], published: [f64; 2]) -> serde_json::Value {
    let results = json(&e.out, "results.json");
    let joints = results.as_array().expect("results.json is a list");
    assert_eq!(joints.len(), 2);
    for (j, r) in joints.iter().enumerate() {
        let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("joint {}: no {k} in {r}", j + 1));
        assert_eq!(r["joint"].as_u64(), Some(j as u64 + 1));
        assert_eq!(r["scheme"].as_str(), Some(schemes[j]));
        assert_eq!(f("published_mse"), published[j]);
        assert!(f("mse") <= published[j] && f("mse") > 0.0, "joint {}: mse {}", j + 1, f("mse"));
        assert!(f("max_abs_torque") <= LIMITS[j], "joint {}: |tau| {}", j + 1, f("max_abs_torque"));
        assert_eq!(f("torque_limit"), LIMITS[j]);
        assert_eq!(r["deadline_misses"].as_u64(), Some(0), "joint {}", j + 1);
        assert!(f("saturated_fraction") <= 0.01, "joint {}: saturated {}", j + 1, f("saturated_fraction"));
        assert!(f("mean_abs_du") <= 0.05, "joint {}: mean |du| {}", j + 1, f("mean_abs_du"));
        assert!(f("rms_torque") > 0.05 * LIMITS[j], "joint {}: rms {} (did the loop run?)", j + 1, f("rms_torque"));
    }
    let run = json(&e.out, "run.json");
    assert_eq!(run["ticks_received"].as_u64(), Some(8000), "{run}");
    assert_eq!(run["lost_samples"].as_u64(), Some(0));
    results
}

#[test]
fn lockstep_mesh_tracks_within_the_published_figures_and_repeats_bit_for_bit() {
    let (a, _) = lockstep_run("launch/two_dof.toml", "det-a");
    let results = check_full_run(&a, ["dnbc", "dnbc"], DNBC);
    let (b, _) = lockstep_run("launch/two_dof.toml", "det-b");
    let series = |e: &Ended| std::fs::read(e.out.join("timeseries.csv")).unwrap();
    let (sa, sb) = (series(&a), series(&b));
    assert_eq!(sa.len(), sb.len());
    assert!(sa == sb, "two lockstep runs of one launch file differ");
    assert_eq!(json(&b.out, "results.json"), results);
    for e in [a, b] {
        let _ = std::fs::remove_dir_all(&e.out);
    }
}

#[test]
fn dnbs_mesh_tracks_within_the_published_figures() {
    let (e, _) = lockstep_run("launch/two_dof_dnbs.toml", "dnbs");
    check_full_run(&e, ["dnbs", "dnbs"], DNBS);
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn a_mixed_mesh_runs_one_scheme_per_joint_and_tracks() {
    let (e, _) = lockstep_run("launch/two_dof_mixed.toml", "mixed");
    check_full_run(&e, ["dnbc", "dnbs"], [DNBC[0], DNBS[1]]);
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn every_process_is_separate_and_a_dead_joint_stops_the_mesh_naming_it() {
    let mut run = MeshRun::start("launch/two_dof.toml", "kill", &["--clock", "realtime", "--duration", "60"], Duration::from_secs(60));
    let procs = run.processes();
    run.wait_line("running:");
    let names: Vec<&str> = procs.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["gateway", "reference", "joint 1", "joint 2"]);
    let comms: Vec<String> = procs.iter().map(|(_, pid)| comm(*pid)).collect();
    assert_eq!(comms, ["nm-gateway", "nm-reference", "nm-joint-1", "nm-joint-2"]);
    let mesh = run.mesh.clone();
    std::thread::sleep(Duration::from_millis(500));
    let joint1 = procs[2].1;
    // SAFETY: killing a process this test started.
    unsafe { libc::kill(joint1 as libc::pid_t, libc::SIGKILL) };
    let ended = run.wait();
    assert!(!ended.success, "the launcher must fail when a joint dies");
    assert!(ended.stderr.contains("joint 1") && ended.stderr.contains("signal 9"), "stderr: {}", ended.stderr);
    for (name, pid) in &procs {
        assert!(!alive(*pid), "{name} (pid {pid}) outlived the mesh");
    }
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the failed run left shared-memory files");
    // Nothing lost: the partial results are still written.
    assert!(ended.out.join("results.json").exists());
    let _ = std::fs::remove_dir_all(&ended.out);
}

#[test]
fn a_bad_launch_file_is_refused_naming_file_joint_and_key() {
    let dir = std::env::temp_dir().join(unique_mesh("bad"));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(repo().join("launch/two_dof.toml")).unwrap();
    // Joint 2's k1 (the second occurrence) out of range.
    let i = good.rfind("k1 = 0.95").unwrap();
    let bad = format!("{}k1 = 1.5{}", &good[..i], &good[i + "k1 = 0.95".len()..]);
    // The copy lives elsewhere: name the robot file by its absolute path.
    let robot = repo().join("launch/robots/two_dof.toml").canonicalize().unwrap();
    let bad = bad.replace("robot = \"robots/two_dof.toml\"", &format!("robot = {:?}", robot.display().to_string()));
    let file = dir.join("bad.toml");
    std::fs::write(&file, bad).unwrap();
    let out = std::process::Command::new(NEUROMESH)
        .args(["run"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("bad.toml") && stderr.contains("joint 2") && stderr.contains("dnbc.k1"), "stderr: {stderr}");
    assert!(!dir.join("out").exists(), "nothing may start from a refused file");
    let _ = std::fs::remove_dir_all(&dir);
}
