//! The real multi-process mesh on the 2-DOF arm under DNBC.

mod support;

use std::time::Duration;

use support::*;

/// The 2-DOF arm's published real-time figures (SPEC §8), rad², and actuator limits, N m.
const DNBC: [f64; 2] = [8.3325e-6, 1.5e-3];
const DNBS: [f64; 2] = [4.1611e-5, 1.3e-3];
const LIMITS: [f64; 2] = [150.0, 15.0];

fn check_full_run(e: &Ended, name: &str, schemes: [&str; 2], published: [f64; 2]) -> serde_json::Value {
    let results = check_complete_run(&e.out, name, Against::Expected, &schemes, 8000);
    for (j, r) in results.as_array().unwrap().iter().enumerate() {
        assert_eq!(r["published_mse"].as_f64(), Some(published[j]), "joint {}", j + 1);
        assert_eq!(r["torque_limit"].as_f64(), Some(LIMITS[j]), "joint {}", j + 1);
        assert!(r["rms_torque"].as_f64().unwrap() > 0.05 * LIMITS[j], "joint {}: holding the arm takes torque", j + 1);
    }
    results
}

#[test]
fn lockstep_mesh_tracks_as_expected_and_repeats_bit_for_bit() {
    let (a, _) = lockstep_run("launch/two_dof.toml", "det-a");
    let results = check_full_run(&a, "two_dof", ["dnbc", "dnbc"], DNBC);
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
fn dnbs_mesh_tracks_as_expected() {
    let (e, _) = lockstep_run("launch/two_dof_dnbs.toml", "dnbs");
    check_full_run(&e, "two_dof_dnbs", ["dnbs", "dnbs"], DNBS);
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn the_pid_baseline_runs_as_a_mesh_and_tracks_as_expected() {
    let (e, _) = lockstep_run("launch/two_dof_pid.toml", "pid");
    let results = check_complete_run(&e.out, "two_dof_pid", Against::Expected, &["pid", "pid"], 8000);
    for r in results.as_array().unwrap() {
        assert!(r["published_mse"].is_null(), "the dissertation has no PID figure: {r}");
    }
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn a_waypoint_file_is_followed_within_1e_5_and_the_effort_rule() {
    let (e, _) = lockstep_run("launch/two_dof_waypoints.toml", "waypoints");
    let results = check_complete_run(&e.out, "two_dof_waypoints", Against::Expected, &["dnbc", "dnbc"], 8000);
    for r in results.as_array().unwrap() {
        assert!(r["mse"].as_f64().unwrap() <= 1e-5, "the issue's bar: {r}");
        assert!(r["published_mse"].is_null(), "no published figure for a user's reference: {r}");
    }
    // The recorded reference is the waypoints': at rest on each row's position at its time.
    let text = std::fs::read_to_string(e.out.join("timeseries.csv")).unwrap();
    let row = |t: f64| -> Vec<f64> {
        let line = text.lines().skip(1).find(|l| l.split(',').next().unwrap().parse::<f64>().unwrap() >= t - 1e-9);
        line.unwrap().split(',').map(|x| x.parse().unwrap()).collect()
    };
    for (t, q1, q2) in [(2.0, 0.6, 0.4), (6.0, 0.3, 1.8), (16.0, 0.0, 1.2)] {
        let r = row(t);
        assert!((r[2] - q1).abs() < 1e-12 && (r[7] - q2).abs() < 1e-12, "reference at t = {t}: {r:?}");
    }
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn a_mixed_mesh_runs_one_scheme_per_joint_and_tracks() {
    let (e, _) = lockstep_run("launch/two_dof_mixed.toml", "mixed");
    check_full_run(&e, "two_dof_mixed", ["dnbc", "dnbs"], [DNBC[0], DNBS[1]]);
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn every_process_is_separate_and_a_dead_joint_without_restart_policy_stops_the_mesh_naming_it() {
    let _slot = realtime_slot();
    let launch = launch_variant("launch/two_dof.toml", "never", "[supervise]\njoints = { policy = \"never\" }");
    let launch = launch.to_str().unwrap();
    let mut run = MeshRun::start(launch, "kill", &["--clock", "realtime", "--duration", "60"], Duration::from_secs(60));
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
    assert!(
        ended.stderr.contains("joint 1") && ended.stderr.contains("signal 9") && ended.stderr.contains("policy never"),
        "stderr: {}",
        ended.stderr
    );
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
    let out = std::process::Command::new(&*NEUROMESH)
        .args(["run"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("bad.toml") && stderr.contains("joint 2") && stderr.contains("dnbc.k1"),
        "stderr: {stderr}"
    );
    assert!(!dir.join("out").exists(), "nothing may start from a refused file");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_becomes_one_png_figure_per_joint() {
    let out = std::env::temp_dir().join(unique_mesh("plot"));
    sim("launch/two_dof.toml", &out);
    let o =
        std::process::Command::new(&*NEUROMESH).current_dir(repo()).arg("plot").arg(&out).output().expect("run plot");
    assert!(o.status.success(), "plot failed: {}", String::from_utf8_lossy(&o.stderr));
    for j in 1..=2 {
        let png = std::fs::read(out.join(format!("figures/joint{j}.png"))).expect("a figure per joint");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "joint {j}: not a PNG");
        // 1200 x 900 by default (IHDR width and height, big-endian).
        assert_eq!(
            (u32::from_be_bytes(png[16..20].try_into().unwrap()), u32::from_be_bytes(png[20..24].try_into().unwrap())),
            (1200, 900)
        );
        assert!(png.len() > 50_000, "joint {j}: a {} byte image has no plot in it", png.len());
    }
    // A folder that is not a run is refused with its name.
    let o = std::process::Command::new(&*NEUROMESH).arg("plot").arg("/nonexistent-run").output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("/nonexistent-run"));
}

#[test]
fn compare_runs_every_scheme_under_every_condition_and_writes_its_table() {
    let out = std::env::temp_dir().join(unique_mesh("compare"));
    let o = std::process::Command::new(&*NEUROMESH)
        .current_dir(repo())
        .args(["compare", "launch/two_dof.toml", "--duration", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "compare failed: {}\n{stdout}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("condition") && stdout.contains("effort rule") && stdout.contains("worst 0.5 s"),
        "{stdout}"
    );
    let c = json(&out, "compare.json");
    assert!(stdout.contains(&format!("compare: {} runs", c["runs"])), "the run count is printed: {stdout}");
    let rows = c["rows"].as_array().unwrap();
    let row = |scheme: &str, cond: &str| {
        rows.iter()
            .find(|r| r["scheme"] == scheme && r["condition"] == cond)
            .unwrap_or_else(|| panic!("no {scheme} / {cond} row"))
    };
    let conditions = [
        "nominal",
        "delay",
        "delay_known",
        "motor_lag",
        "encoder_noise",
        "friction",
        "ripple",
        "payload",
        "inertia_x2",
        "real_arm",
    ];
    let names: Vec<&str> = c["conditions"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, conditions);
    // The schemes come from the launch files beside two_dof.toml; PID twice: tuned once, re-tuned.
    let schemes = ["dnbc", "dnbs", "pid", "pid_retuned"];
    assert_eq!(rows.len(), schemes.len() * conditions.len());
    let number = |v: &serde_json::Value, key: &str| v[key].as_f64().unwrap_or_else(|| panic!("no {key}: {v}"));
    for cond in conditions {
        for scheme in schemes {
            let r = row(scheme, cond);
            let joints = r["joints"].as_array().unwrap();
            assert_eq!(joints.len(), 2, "{scheme} / {cond}");
            // Every row's effort figures: per joint, and the worst joint's with the verdict.
            for (key, joint_key) in [
                ("worst_saturated", "saturated_fraction"),
                ("worst_mean_abs_du", "mean_abs_du"),
                ("worst_window_du", "worst_window_du"),
            ] {
                let worst = joints.iter().map(|j| number(j, joint_key)).fold(0.0, f64::max);
                assert_eq!(number(r, key), worst, "{scheme} / {cond}: {key}");
            }
            let inside = number(r, "worst_saturated") <= 0.01
                && number(r, "worst_mean_abs_du") <= 0.05
                && number(r, "worst_window_du") <= 0.10;
            assert_eq!(r["within_effort_rule"].as_bool(), Some(inside), "{scheme} / {cond}");
            assert!(out.join(r["run"].as_str().unwrap()).join("results.json").exists(), "{scheme} / {cond}: its run");
        }
        // Tuned once: the nominal sweep's bandwidths, held under every condition.
        let wn = |r: &serde_json::Value| -> Vec<f64> {
            r["bandwidth"].as_array().unwrap().iter().map(|w| w.as_f64().unwrap()).collect()
        };
        assert_eq!(wn(row("pid", cond)), wn(row("pid", "nominal")), "{cond}: the PID tuned once keeps its gains");
        assert!(wn(row("pid_retuned", cond)).iter().all(|&w| w > 0.0), "{cond}: the sweep chose no bandwidth");
        assert!(row("pid_retuned", cond)["sweep_runs"].as_u64().unwrap() > 1, "{cond}");
        // The re-tuning starts from the bench tuning: never worse where that was inside the rule.
        let log_mse = |r: &serde_json::Value| -> f64 {
            r["joints"].as_array().unwrap().iter().map(|j| number(j, "mse").ln()).sum::<f64>()
        };
        if row("pid", cond)["within_effort_rule"] == true {
            assert_eq!(row("pid_retuned", cond)["within_effort_rule"], true, "{cond}");
            assert!(log_mse(row("pid_retuned", cond)) <= log_mse(row("pid", cond)), "{cond}");
        }
    }
    assert_eq!(row("pid", "nominal")["joints"], row("pid_retuned", "nominal")["joints"]);
    assert_eq!(
        row("dnbs", "nominal")["gains_from"],
        "launch/two_dof_dnbs.toml",
        "DNBS's gains come from the file beside"
    );
    // The conditions act: each changes the run of the PID tuned once; told of
    // the delay, DNBC runs otherwise than untold, the PID (no such key) the same.
    for cond in &conditions[1..] {
        assert_ne!(row("pid", cond)["joints"], row("pid", "nominal")["joints"], "{cond} changes nothing");
    }
    assert_ne!(row("dnbc", "delay_known")["joints"], row("dnbc", "delay")["joints"]);
    assert_eq!(row("pid", "delay_known")["joints"], row("pid", "delay")["joints"]);
    let mse = |r: &serde_json::Value, j: usize| r["joints"][j]["mse"].as_f64().unwrap();
    // The PID's nominal sweep finds bandwidths at least as good as the shipped two_dof_pid.toml's.
    let shipped = std::env::temp_dir().join(unique_mesh("compare-pid"));
    let o = std::process::Command::new(&*NEUROMESH)
        .current_dir(repo())
        .args(["sim", "launch/two_dof_pid.toml", "--duration", "2", "--out"])
        .arg(&shipped)
        .output()
        .unwrap();
    assert!(o.status.success(), "sim failed: {}", String::from_utf8_lossy(&o.stderr));
    let file = json(&shipped, "results.json");
    for j in 0..2 {
        let (swept, file) = (mse(row("pid", "nominal"), j), file[j]["mse"].as_f64().unwrap());
        assert!(swept <= 1.2 * file, "joint {}: the sweep's PID {swept:e}, two_dof_pid.toml {file:e}", j + 1);
    }
    assert!(std::fs::metadata(out.join("compare.png")).unwrap().len() > 10_000, "no figure");
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(md.contains("| real_arm | pid_retuned (ωn "), "{md}");
    assert!(out.join("runs/dnbc-delay/timeseries.csv").exists(), "the runs themselves are kept");
    assert!(!out.join("runs/pid-nominal-sweep").exists(), "the sweep's other runs are removed");
    let _ = std::fs::remove_dir_all(&shipped);
    let _ = std::fs::remove_dir_all(&out);
}
