//! The PA10-7CE (7 joints) and the simulated ANAT (5 joints) as real
//! multi-process meshes, full 20 s in lockstep, both schemes: every joint
//! at or below the dissertation's figure for that robot, scheme and joint,
//! within 3x of its expected figure (tests/expected.toml), with a usable
//! torque; and every shipped launch file with the controllers told an
//! inertia half or twice the launch file's.

mod support;

use support::*;

/// Joint 1's a-priori inertia in a launch file's text.
fn first_inertia(text: &str) -> f64 {
    let t: toml::Table = text.parse().unwrap();
    let j = &t["joint"].as_array().unwrap()[0];
    let gains = j.get("dnbc").or_else(|| j.get("dnbs")).unwrap();
    gains["inertia"].as_float().unwrap()
}

/// The expected-figures name of a launch file: its stem.
fn stem(launch: &str) -> &str {
    launch.trim_start_matches("launch/").trim_end_matches(".toml")
}

fn robot_run(launch: &str, tag: &str, scheme: &str, joints: usize, ticks: u64) {
    let (e, _) = lockstep_run(launch, tag);
    let mut want = vec!["gateway".to_string(), "reference".to_string()];
    want.extend((1..=joints).map(|j| format!("joint {j}")));
    assert_eq!(process_names(&e), want, "one controller process per joint");
    check_complete_run(&e.out, stem(launch), Against::Expected, &vec![scheme; joints], ticks);
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn every_shipped_launch_file_tracks_with_the_inertia_guessed_half_or_double() {
    // The controllers are told `inertia` x0.5 and x2 (the plant unchanged):
    // each joint within 3x of its nominal MSE, inside the effort rule.
    let files: [(&str, &[&str], u64); 7] = [
        ("launch/two_dof.toml", &["dnbc"; 2], 8_000),
        ("launch/two_dof_dnbs.toml", &["dnbs"; 2], 8_000),
        ("launch/two_dof_mixed.toml", &["dnbc", "dnbs"], 8_000),
        ("launch/pa10_dnbc.toml", &["dnbc"; 7], 20_000),
        ("launch/pa10_dnbs.toml", &["dnbs"; 7], 20_000),
        ("launch/anat_dnbc.toml", &["dnbc"; 5], 4_000),
        ("launch/anat_dnbs.toml", &["dnbs"; 5], 4_000),
    ];
    for (launch, schemes, ticks) in files {
        for scale in ["0.5", "2"] {
            let (e, _) = lockstep_run_with(launch, "inertia", &["--inertia-scale", scale]);
            // The run was told the scaled inertia (the resolved launch file it ran).
            let told = first_inertia(&std::fs::read_to_string(e.out.join("launch.resolved.toml")).unwrap());
            let shipped = first_inertia(&std::fs::read_to_string(repo().join(launch)).unwrap());
            let factor: f64 = scale.parse().unwrap();
            assert!(
                (told - factor * shipped).abs() <= 1e-12 * told,
                "{launch} x{scale}: told {told}, shipped {shipped}"
            );
            check_complete_run(&e.out, stem(launch), Against::Nominal, schemes, ticks);
            let _ = std::fs::remove_dir_all(&e.out);
        }
    }
}

#[test]
fn pa10_dnbc_meets_every_published_joint_figure() {
    robot_run("launch/pa10_dnbc.toml", "pa10-dnbc", "dnbc", 7, 20_000);
}

#[test]
fn pa10_dnbs_meets_every_published_joint_figure() {
    robot_run("launch/pa10_dnbs.toml", "pa10-dnbs", "dnbs", 7, 20_000);
}

#[test]
fn anat_dnbc_meets_every_published_joint_figure() {
    robot_run("launch/anat_dnbc.toml", "anat-dnbc", "dnbc", 5, 4_000);
}

#[test]
fn anat_dnbs_meets_every_published_joint_figure() {
    robot_run("launch/anat_dnbs.toml", "anat-dnbs", "dnbs", 5, 4_000);
}

#[test]
fn the_lockstep_mesh_computes_exactly_what_one_process_does() {
    // Same plant, controllers, reference and mixing called directly in one
    // thread: the mesh must add nothing and lose nothing, bit for bit.
    let (e, _) = lockstep_run("launch/anat_dnbs.toml", "vs-sim");
    let direct = std::env::temp_dir().join(unique_mesh("sim"));
    sim("launch/anat_dnbs.toml", &direct);
    let a = std::fs::read(e.out.join("timeseries.csv")).unwrap();
    let b = std::fs::read(direct.join("timeseries.csv")).unwrap();
    assert!(a.len() > 100_000, "a real series");
    assert!(a == b, "mesh and in-process runs differ");
    for d in [e.out, direct] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn with_iceoryx2s_event_wakeup_the_lockstep_mesh_still_computes_exactly_what_one_process_does() {
    // The shipped wake-up is the futex (the test above); the event stays selectable.
    let launch = launch_edit("launch/pa10_dnbc.toml", "event", &[("[run]\n", "[run]\nwakeup = \"event\"\n")], "");
    let launch = launch.to_str().unwrap();
    let (e, _) = lockstep_run(launch, "event-vs-sim");
    let direct = std::env::temp_dir().join(unique_mesh("event-sim"));
    sim(launch, &direct);
    let a = std::fs::read(e.out.join("timeseries.csv")).unwrap();
    let b = std::fs::read(direct.join("timeseries.csv")).unwrap();
    assert!(a.len() > 100_000, "a real series");
    assert!(a == b, "mesh (event wake-up) and in-process runs differ");
    check_complete_run(&e.out, "pa10_dnbc", Against::Expected, &["dnbc"; 7], 20_000);
    for d in [e.out, direct] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn the_realism_keys_at_their_defaults_change_no_bit_and_each_one_set_changes_the_run() {
    // `neuromesh sim` computes what a lockstep mesh does (the test above).
    let q0 = "q0 = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]\n";
    let run = |tag: &str, keys: &str| {
        let launch = launch_edit("launch/pa10_dnbc.toml", tag, &[(q0, &format!("{q0}{keys}"))], "");
        let out = std::env::temp_dir().join(unique_mesh(tag));
        sim(launch.to_str().unwrap(), &out);
        let series = std::fs::read(out.join("timeseries.csv")).unwrap();
        let _ = std::fs::remove_dir_all(&out);
        series
    };
    let shipped = run("shipped", "");
    let defaults = "delay_ticks = 0\nmotor_lag = 0.0\nencoder_noise = 0.0\ntorque_ripple = 0.0\nfriction_scale = 1.0\npayload = 0.0\nseed = 7\n";
    assert!(run("defaults", defaults) == shipped, "the defaults written out changed the run");
    for key in [
        "delay_ticks = 1",
        "motor_lag = 0.002",
        "encoder_noise = 1.0",
        "torque_ripple = 0.02",
        "friction_scale = 2.0",
        "payload = 1.0",
    ] {
        assert!(run("key", &format!("{key}\n")) != shipped, "{key} changed nothing");
    }
}

#[test]
fn the_anat_tuned_for_a_period_of_delay_keeps_the_effort_rule_within_10x_of_no_delay() {
    // Issue 18's bar: on a plant that applies every command a period late,
    // the controllers told, every joint inside the effort rule and within
    // 10x of the same scheme's figure without delay (tests/expected.toml).
    // The ANAT needs gains of its own for it (their reasons are in each
    // file's header); `neuromesh sim` computes what a lockstep mesh does.
    for (delayed, nominal, scheme) in
        [("launch/anat_dnbc_delay.toml", "anat_dnbc", "dnbc"), ("launch/anat_dnbs_delay.toml", "anat_dnbs", "dnbs")]
    {
        let out = std::env::temp_dir().join(unique_mesh("anat-delay"));
        sim(delayed, &out);
        let want = expected(nominal);
        let results = json(&out, "results.json");
        for (j, r) in results.as_array().unwrap().iter().enumerate() {
            let f = |k: &str| r[k].as_f64().unwrap();
            let who = format!("{delayed} joint {}", j + 1);
            assert_eq!(r["scheme"].as_str(), Some(scheme), "{who}");
            eprintln!(
                "{who}: MSE {:.3e} = x{:.1} of no delay, {:.2} % saturated, mean |du| {:.2} %",
                f("mse"),
                f("mse") / want.mse[j],
                100.0 * f("saturated_fraction"),
                100.0 * f("mean_abs_du")
            );
            assert!(
                f("mse") <= 10.0 * want.mse[j],
                "{who}: MSE {:e} above 10x the no-delay {:e}",
                f("mse"),
                want.mse[j]
            );
            assert!(f("saturated_fraction") <= 0.01 && f("mean_abs_du") <= 0.05, "{who}: effort {r}");
        }
        let run = json(&out, "run.json");
        assert_eq!(run["complete"].as_bool(), Some(true), "{run}");
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn two_hundred_seconds_keep_the_weights_and_covariances_bounded_and_the_tracking() {
    // Boundedness (the dissertation's Theorems 4 and 7 give bounded weights
    // and errors): both schemes, 2-DOF and PA10, 100 s and 200 s (`neuromesh
    // sim`, the lockstep mesh's bits; the 200 s run repeats the 100 s one and
    // goes on). The bounds are stated from a first run, 2026-12-16, with room:
    // largest weight norm DNBC 0.83 (2-DOF joint 2), DNBS 1,370 (PA10 joint 2);
    // largest trace of P DNBC 4.05 (its start, p0 = 4 on the input gain),
    // DNBS 101 (PA10: its control network's covariance, which the random
    // walk q would grow about 1 per second in the directions the regressor
    // does not excite, capped at p_cap = 20 per weight, 100 in all, plus the
    // other two EKFs'; docs/dnbs.md "Long runs"). Weight bounds: twice the
    // largest norm measured (2026-12-19: DNBC 0.83, DNBS 1,367). Trace
    // bounds: 5 % over the largest measured at 200 s (DNBC 4.05; DNBS 89.7
    // on the 2-DOF arm, still growing toward the cap, and 101.1 on the
    // PA10, held at it); these runs are deterministic, and a 2x margin
    // would reach past the cap the PA10's figure shows (without the cap it
    // was 228 at 200 s).
    let bounds = [
        ("two_dof", 1.7, 4.25),
        ("pa10_dnbc", 1.7, 4.25),
        ("two_dof_dnbs", 2740.0, 94.2),
        ("pa10_dnbs", 2740.0, 106.2),
    ];
    for (name, weight_bound, trace_bound) in bounds {
        let run = |secs: &str| {
            let out = std::env::temp_dir().join(unique_mesh(&format!("long-{name}-{secs}")));
            sim_with(&format!("launch/{name}.toml"), &out, &["--duration", secs]);
            let r = json(&out, "results.json");
            let _ = std::fs::remove_dir_all(&out);
            r
        };
        let (half, whole) = (run("100"), run("200"));
        for (j, (h, w)) in half.as_array().unwrap().iter().zip(whole.as_array().unwrap()).enumerate() {
            let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{name}: no {k} in {r}"));
            let who = format!("{name} joint {}", j + 1);
            let (w100, w200, p100, p200) =
                (f(h, "max_weight_norm"), f(w, "max_weight_norm"), f(h, "max_trace_p"), f(w, "max_trace_p"));
            eprintln!(
                "{who}: weight norm {w100:.3} -> {w200:.3}, trace P {p100:.2} -> {p200:.2}, MSE {:.2e} -> {:.2e}",
                f(h, "mse"),
                f(w, "mse")
            );
            assert!(
                w200 <= weight_bound && p200 <= trace_bound,
                "{who}: weight norm {w200}, trace P {p200} beyond the bounds {weight_bound}, {trace_bound}"
            );
            // The weights have settled: the second 100 s adds at most 10 % to the largest norm.
            assert!(w200 <= 1.1 * w100, "{who}: the weight norm still grows ({w100} in 100 s, {w200} in 200 s)");
            // And the tracking holds: the MSE over 200 s is no worse than over the first 100 s.
            assert!(
                f(w, "mse") <= 1.5 * f(h, "mse"),
                "{who}: MSE {} over 200 s against {} over 100 s",
                f(w, "mse"),
                f(h, "mse")
            );
        }
    }
}

/// Issue 27: the arms brought from their URDF (launch/robots/*.urdf, the
/// launch files made by `neuromesh init`) as lockstep meshes, one controller
/// process per joint, 20 s: every joint's MSE at most 1e-5 rad² besides its
/// expected figure, the effort rule, inside its position limits.
#[test]
fn the_arms_from_their_urdf_track_within_1e_5_as_lockstep_meshes() {
    for (launch, scheme, joints) in [
        ("launch/ur5_dnbc.toml", "dnbc", 6),
        ("launch/panda_dnbc.toml", "dnbc", 7),
        ("launch/panda_dnbs.toml", "dnbs", 7),
    ] {
        let (e, _) = lockstep_run_with(launch, stem(launch), &[]);
        let results = check_complete_run(&e.out, stem(launch), Against::Expected, &vec![scheme; joints], 20_000);
        for r in results.as_array().unwrap() {
            let mse = r["mse"].as_f64().unwrap();
            assert!(mse <= 1e-5, "{launch} joint {}: MSE {mse:e} above 1e-5 rad²", r["joint"]);
        }
        let _ = std::fs::remove_dir_all(&e.out);
    }
}

/// The shipped URDF launch files are what `neuromesh init` makes, unedited
/// (the robot's path aside, which is relative to where the file is written).
#[test]
fn neuromesh_init_makes_the_shipped_urdf_launch_files() {
    let dir = std::env::temp_dir().join(unique_mesh("init"));
    std::fs::create_dir_all(&dir).unwrap();
    for (file, robot, tip, scheme) in [
        ("ur5_dnbc.toml", "ur5_robot.urdf", "ee_link", "dnbc"),
        ("panda_dnbc.toml", "panda.urdf", "panda_link8", "dnbc"),
        ("panda_dnbs.toml", "panda.urdf", "panda_link8", "dnbs"),
    ] {
        let out = dir.join(file);
        let o = std::process::Command::new(&*NEUROMESH)
            .current_dir(repo())
            .args(["init", "--robot", &format!("launch/robots/{robot}"), "--tip", tip, "--scheme", scheme, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "init {file}: {}", String::from_utf8_lossy(&o.stderr));
        let robot_line = |t: &str| t.lines().find(|l| l.starts_with("robot = ")).unwrap_or_default().to_string();
        let made = std::fs::read_to_string(&out).unwrap();
        let shipped = std::fs::read_to_string(repo().join("launch").join(file)).unwrap();
        assert_eq!(robot_line(&shipped), format!("robot = \"robots/{robot}\""));
        assert_eq!(made.replace(&robot_line(&made), &robot_line(&shipped)), shipped, "launch/{file} is not init's");
        // A second time it refuses to overwrite.
        let again = std::process::Command::new(&*NEUROMESH)
            .current_dir(repo())
            .args(["init", "--robot", &format!("launch/robots/{robot}"), "--tip", tip, "--scheme", scheme, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--force"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
