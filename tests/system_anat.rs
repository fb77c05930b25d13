//! The ANAT over its serial link: the mesh against the virtual ANAT device
//! through a real pseudo-terminal (launch/anat_serial.toml; issue 5).

mod support;

use std::time::Duration;

use support::*;

const SERIAL: &str = "launch/anat_serial.toml";
const NO_FAULTS: &str = "faults = { rate = 0.0, seed = 1 }";

fn mse(results: &serde_json::Value) -> Vec<f64> {
    results.as_array().unwrap().iter().map(|j| j["mse"].as_f64().unwrap()).collect()
}

fn bad_replies(results: &serde_json::Value) -> Vec<u64> {
    results.as_array().unwrap().iter().map(|j| j["bad_replies"].as_u64().unwrap()).collect()
}

/// A run that must complete; its results.json.
fn complete(launch: &str, tag: &str, extra: &[&str]) -> (serde_json::Value, Ended) {
    let run = MeshRun::start(launch, tag, extra, Duration::from_secs(120));
    let mesh = run.mesh.clone();
    let ended = run.wait();
    assert!(ended.success, "run failed\nstdout:\n{}\nstderr:\n{}", ended.stdout, ended.stderr);
    assert!(!ended.stderr.contains("panicked"), "{}", ended.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let run = json(&ended.out, "run.json");
    assert_eq!(run["ticks_received"].as_u64(), Some(4000), "{run}");
    (json(&ended.out, "results.json"), ended)
}

/// The motor currents the cards report are in timeseries.csv (`i1..i5`,
/// after the joints' blocks): the virtual cards measure the torque of the
/// frame before (12-bit ADC, 0.01 A; 10 A at full torque), so row k + 1's
/// current is row k's torque over `torque_per_amp` = limit / 10, within the
/// PWM's and the ADC's quantization (limit / 254 and 0.005 A).
fn check_currents(out: &std::path::Path) {
    let text = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect()).collect();
    let limits = [500.0, 60.0, 40.0, 20.0, 8.0];
    let bad_replies = bad_replies(&json(out, "results.json"));
    for (j, limit) in limits.iter().enumerate() {
        let (iu, ii) = (col(&format!("u{}", j + 1)), col(&format!("i{}", j + 1)));
        let tol = 10.0 / 254.0 + 0.005 + 1e-6;
        let pairs = rows.windows(2).skip(1);
        let (total, near) = pairs.fold((0, 0), |(t, n), w| {
            let want = w[0][iu] / (limit / 10.0);
            (t + 1, n + usize::from((w[1][ii] - want).abs() <= tol))
        });
        // A bad reply leaves the current held from an older frame: the row
        // after it, and the one after that, compare against the wrong torque.
        let bad = bad_replies[j] as usize;
        println!(
            "joint {}: current within {tol:.3} A of the torque before on {near} of {total} ticks ({bad} bad replies)",
            j + 1
        );
        assert!(
            (near + 2 * bad) as f64 >= 0.99 * total as f64,
            "joint {}: current matches the torque on {near} of {total} ticks, with {bad} bad replies",
            j + 1
        );
    }
}

#[test]
fn serial_tracking_matches_the_simulated_plant_and_survives_corrupted_replies() {
    let _slot = realtime_slot();
    // The mesh in realtime over the tty, 20 s.
    let (clean, ended) = complete(SERIAL, "serial", &[]);
    assert!(ended.stdout.contains("virtual ANAT device: pid"), "{}", ended.stdout);
    assert!(process_names(&ended).contains(&"gateway".to_string()));
    // The same launch settings on the simulated plant (one process, lockstep).
    let sim_out = std::env::temp_dir().join(unique_mesh("serial-sim"));
    sim(SERIAL, &sim_out);
    let simulated = mse(&json(&sim_out, "results.json"));
    let serial = mse(&clean);
    println!("MSE over the serial link {serial:?}\nMSE of the simulated plant {simulated:?}");
    println!("bad replies, clean run: {:?}", bad_replies(&clean));
    // Published figures, effort rule, within 3x of the expected serial run.
    check_complete_run(&ended.out, "anat_serial", Against::Realtime, &["dnbc"; 5], 4000);
    check_currents(&ended.out);
    // The link's velocity filter and realtime timing cost at most 3x over the
    // simulated plant (measured 0.5-2.7x, docs/anat-protocol.md).
    for j in 0..5 {
        assert!(
            serial[j] <= 3.0 * simulated[j],
            "joint {}: serial MSE {} > 3 x simulated {}",
            j + 1,
            serial[j],
            simulated[j]
        );
    }
    // 1 % of the replies corrupted by the device.
    let corrupt =
        launch_edit(SERIAL, "corrupt", &[(NO_FAULTS, "faults = { rate = 0.01, kinds = [\"corrupt\"], seed = 3 }")], "");
    let (results, ended) = complete(corrupt.to_str().unwrap(), "corrupt", &[]);
    let device = json(&ended.out, "device.json");
    let injected = device["injected"].as_str().unwrap().to_string();
    let bad = bad_replies(&results);
    println!("corrupted: injected {injected}; bad replies per joint {bad:?}; MSE {:?}", mse(&results));
    assert!(!injected.contains("corrupt: 0,"), "the device injected no corruption: {injected}");
    assert!(bad.iter().sum::<u64>() > 0, "no bad reply was detected");
    assert!(ended.stdout.contains("bad replies"), "the table shows no bad-reply count:\n{}", ended.stdout);
    for (j, (&c, &s)) in mse(&results).iter().zip(&serial).enumerate() {
        assert!(c <= 3.0 * s, "joint {}: MSE with corruption {c} > 3 x clean {s}", j + 1);
    }
}

#[test]
fn killing_the_device_stops_the_motors_and_the_mesh() {
    // The serial link's timing matters in lockstep too: one mesh at a time.
    let _slot = realtime_slot();
    // Lockstep: the gateway still talks to the device at the line's pace.
    let mut run = MeshRun::start(SERIAL, "devkill", &["--clock", "lockstep"], Duration::from_secs(60));
    let line = run.wait_line("virtual ANAT device: pid");
    let pid: i32 = line.split_whitespace().nth(4).unwrap().parse().unwrap();
    assert_eq!(comm(pid as u32), "nm-anat-device");
    run.wait_line("running:");
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: killing the device process this test's mesh started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let mesh = run.mesh.clone();
    let ended = run.wait();
    assert!(!ended.success, "the launcher must exit non-zero");
    assert!(ended.stderr.contains("gateway stopped the motors: serial link lost"), "{}", ended.stderr);
    assert!(ended.stderr.contains("virtual ANAT device ended with killed by signal 9"), "{}", ended.stderr);
    // The gateway noticed within 3 periods of the last good reply.
    let since: u64 = ended
        .stderr
        .split(" periods after the last good reply")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("no 'periods after the last good reply' in {}", ended.stderr));
    assert!(since <= 3, "reported {since} periods after the last good reply");
    let log = std::fs::read_to_string(ended.out.join("events.log")).unwrap();
    assert!(log.contains("plant fault") && log.contains("serial link lost"), "{log}");
    let run = json(&ended.out, "run.json");
    assert!(run["ticks_received"].as_u64().unwrap() > 0 && run["complete"] == false, "{run}");
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
}

#[test]
fn a_tripped_limit_switch_stops_the_motors_and_names_the_joint() {
    let _slot = realtime_slot();
    let trip = launch_edit(
        SERIAL,
        "trip",
        &[
            ("line_rate = true ", "line_rate = false"),
            (
                "# inject = [{ at = 5.0, fault = { trip = { joint = 3, upper = true } } }]",
                "inject = [{ at = 2.0, fault = { trip = { joint = 3, upper = true } } }]",
            ),
        ],
        "",
    );
    let run = MeshRun::start(trip.to_str().unwrap(), "trip", &["--clock", "lockstep"], Duration::from_secs(60));
    let ended = run.wait();
    assert!(!ended.success, "the launcher must exit non-zero");
    assert!(ended.stderr.contains("joint 3 (module3): upper limit switch tripped; motors stopped"), "{}", ended.stderr);
    assert!(ended.stderr.contains("gateway stopped the motors: joint 3: limit switch tripped"), "{}", ended.stderr);
    // Tripped at t = 2 s; the switch reads tripped twice before it counts.
    let ticks = json(&ended.out, "run.json")["ticks_received"].as_u64().unwrap();
    assert!((400..=403).contains(&ticks), "stopped after {ticks} ticks");
    // The last frame the device got drove every motor at zero.
    let device = json(&ended.out, "device.json");
    let last: Vec<f64> = device["last_torque"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(last, vec![0.0; 5], "{device}");
}
