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

/// Ticks after a bad reply that the comparison with the simulated plant
/// leaves out: the tracking error's decay after a held reading, 0.9^40 < 2 %
/// (k1 = 0.9 per tick).
const SETTLE: usize = 40;

/// The largest ratio of a serial run's MSE to the simulated plant's, per
/// joint, in 27 realtime runs of 2026-12-19 beside a CPU hog: the learning
/// takes a different path now and then (j1: 0.7-5.2x, j5: 1.7-5.2x; the
/// 25 Hz velocity filter of docs/anat-protocol.md cost 100-200x).
const WORST_RATIO: [f64; 5] = [5.19, 0.86, 1.55, 2.34, 5.17];

/// The ticks at least `settle` after any joint's bad reply.
fn delivered_ticks(s: &Series, settle: usize) -> Vec<bool> {
    let mut since = usize::MAX / 2;
    (0..s.t.len())
        .map(|k| {
            since = if s.bad.iter().any(|b| b[k] != 0) { 0 } else { since + 1 };
            since >= settle
        })
        .collect()
}

/// The mean square of `err` over the ticks `on` marks.
fn mse_on(err: &[f64], on: &[bool]) -> f64 {
    let (sum, n) = err.iter().zip(on).filter(|(_, &o)| o).fold((0.0, 0), |(s, n), (e, _)| (s + e * e, n + 1));
    sum / n as f64
}

/// The launch file's safety stop after 5 consecutive bad periods (25 ms)
/// raised to 40 (200 ms) for runs that must complete: a stall of the VM's
/// (10-30 ms seen while the hypervisor took a tenth of the CPUs) is not
/// the link under test. The stop itself is nm-plant-anat's
/// `replies_gone_stop_the_plant_after_the_launch_files_consecutive_bad_periods`.
const TEST_BAD_STOP: (&str, &str) = ("max_bad_periods = 5 ", "max_bad_periods = 40 ");

/// A run that must complete (with [`TEST_BAD_STOP`]); its results.json.
fn complete(launch: &str, tag: &str, extra: &[&str]) -> (serde_json::Value, Ended) {
    let launch = launch_edit(launch, tag, &[TEST_BAD_STOP], "");
    let run = MeshRun::start(launch.to_str().unwrap(), tag, extra, Duration::from_secs(120));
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
    let steal = nm_testkit::steal::Steal::start();
    let (clean, ended) = complete(SERIAL, "serial", &[]);
    let against = realtime_against("the serial run", &steal);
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
    check_complete_run(&ended.out, "anat_serial", against, &["dnbc"; 5], 4000);
    check_currents(&ended.out);
    // What the link's velocity filter, quantization and realtime timing cost
    // over the simulated plant: at most twice the worst ratio of 27 runs
    // (WORST_RATIO), on the ticks the link delivered (on a quiet machine:
    // a noisy one's missed deadlines move it too, docs/testing.md). A reply the host's
    // scheduler made late is bad (its reading held), and how many there are
    // is this machine's, not the link's (5 to 650 a run here): both runs are
    // compared on the ticks at least SETTLE after any joint's bad reply.
    let (s_serial, s_sim) = (series(&ended.out, 5), series(&sim_out, 5));
    let delivered = delivered_ticks(&s_serial, SETTLE);
    let n_clean = delivered.iter().filter(|&&c| c).count();
    println!("ticks at least {SETTLE} after a bad reply: {n_clean} of {}", delivered.len());
    assert!(
        n_clean >= delivered.len() / 2,
        "only {n_clean} of {} ticks were {SETTLE} ticks clear of a bad reply: the link failed, or this machine \
         delayed the virtual device's replies too often to measure it",
        delivered.len()
    );
    for j in 0..5 {
        let (a, b) = (mse_on(&s_serial.err[j], &delivered), mse_on(&s_sim.err[j], &delivered));
        println!("joint {}: on those ticks serial {a:e}, simulated {b:e} ({:.2}x)", j + 1, a / b);
        let bound = 2.0 * WORST_RATIO[j];
        if against == Against::RealtimeNoisy {
            continue;
        }
        assert!(
            a <= bound * b,
            "joint {}: serial MSE {a:e} > {bound} x simulated {b:e} on the ticks clear of bad replies",
            j + 1
        );
    }
    let _ = std::fs::remove_dir_all(&sim_out);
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
    // Whole run: within the published figures. After the outages, no worse
    // than 3x the clean run on the ticks both runs delivered (a reading
    // taken from a corrupted reply would show after them, in the learned
    // weights; the outages themselves are the machine's as much as the
    // device's).
    for (j, r) in results.as_array().unwrap().iter().enumerate() {
        let (m, p) = (r["mse"].as_f64().unwrap(), r["published_mse"].as_f64().unwrap());
        assert!(m <= p, "joint {}: MSE with corruption {m:e} above the published {p:e}", j + 1);
    }
    let s_corrupt = series(&ended.out, 5);
    let both: Vec<bool> = delivered_ticks(&s_corrupt, SETTLE).iter().zip(&delivered).map(|(a, b)| *a && *b).collect();
    let n_both = both.iter().filter(|&&c| c).count();
    println!("ticks both runs delivered: {n_both} of {}", both.len());
    // The ticks clear of both runs' bad replies: the 1 % injected, and the
    // machine's (36 in a clean run at 3.2 % steal left 856 of 4000 clear of
    // both). A tenth of the run, 2 s, is the least to compare on.
    assert!(n_both >= both.len() / 10, "only {n_both} ticks clear of bad replies in both runs");
    for j in 0..5 {
        let (c, s) = (mse_on(&s_corrupt.err[j], &both), mse_on(&s_serial.err[j], &both));
        println!("joint {}: on those ticks corrupted {c:e}, clean {s:e} ({:.2}x)", j + 1, c / s);
        assert!(
            c <= 3.0 * s,
            "joint {}: MSE with corruption {c:e} > 3 x clean {s:e} on the ticks both delivered",
            j + 1
        );
    }
}

#[test]
fn killing_the_device_stops_the_motors_and_the_mesh() {
    // The serial link's timing matters in lockstep too: one mesh at a time.
    let _slot = realtime_slot();
    // Lockstep: the gateway still talks to the device at the line's pace.
    let devkill = launch_edit(SERIAL, "devkill", &[TEST_BAD_STOP], "");
    let mut run =
        MeshRun::start(devkill.to_str().unwrap(), "devkill", &["--clock", "lockstep"], Duration::from_secs(60));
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
            TEST_BAD_STOP,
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

// ---- The line's echo and latency (docs/anat-protocol.md, "Start-up") ----

const HOST_ECHO: (&str, &str) = ("max_bad_periods = 5 ", "echo = true\nmax_bad_periods = 5 ");
const DEVICE_ECHO: (&str, &str) = ("line_rate = true ", "echo = true\nline_rate = true ");

/// Bad periods per joint, from timeseries.csv's `bad1…bad5`.
fn bad_in_timeseries(out: &std::path::Path) -> Vec<usize> {
    let s = series(out, 5);
    s.bad.iter().map(|b| b.iter().filter(|&&x| x != 0).count()).collect()
}

/// A run that must stop at start-up: its stderr, after the common checks
/// (non-zero exit, no tick run, no panic, no shared-memory files left).
fn stopped_at_start_up(launch: &str, tag: &str) -> String {
    let run = MeshRun::start(launch, tag, &[], Duration::from_secs(60));
    let mesh = run.mesh.clone();
    let ended = run.wait();
    println!("{tag}: stderr\n{}", ended.stderr);
    assert!(!ended.success, "the run must fail at start-up");
    assert!(!ended.stderr.contains("panicked"), "{}", ended.stderr);
    assert!(!ended.stderr.contains("consecutive bad periods"), "the old stop, not the start-up's: {}", ended.stderr);
    assert!(ended.stderr.contains("tick 0: ANAT on"), "not the first reading's fault: {}", ended.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    ended.stderr
}

#[test]
fn the_serial_file_with_the_echo_on_both_sides_runs_clean_and_tracks() {
    let _slot = realtime_slot();
    let echo = launch_edit(SERIAL, "echo", &[HOST_ECHO, DEVICE_ECHO], "");
    let steal = nm_testkit::steal::Steal::start();
    let (results, ended) = complete(echo.to_str().unwrap(), "echo", &[]);
    let against = realtime_against("the echo run", &steal);
    assert!(ended.stderr.contains("echoing each frame"), "the device did not echo: {}", ended.stderr);
    assert!(!ended.stderr.contains("echo is not the frame sent"), "{}", ended.stderr);
    let (bad, in_csv) = (bad_replies(&results), bad_in_timeseries(&ended.out));
    let device = json(&ended.out, "device.json");
    println!(
        "echo on both sides: bad replies {bad:?} (timeseries {in_csv:?}); MSE {:?}; device {device}",
        mse(&results)
    );
    for l in ended.stderr.lines().filter(|l| l.starts_with("gateway:")) {
        println!("  {l}");
    }
    assert_eq!(bad.iter().map(|&b| b as usize).collect::<Vec<_>>(), in_csv, "results.json and timeseries.csv disagree");
    // Bad periods the echo caused: none (each would say so, above). Those
    // of this machine's scheduler (a reply the device wrote late: counted
    // in device.json) are the clean run's, 5-25 a run here.
    let late = device["late_replies"].as_u64().unwrap();
    assert!(bad.iter().all(|&b| b <= late + 25), "bad replies {bad:?}, the device late {late} times");
    check_complete_run(&ended.out, "anat_serial", against, &["dnbc"; 5], 4000);
    check_currents(&ended.out);
}

#[test]
fn an_echo_in_the_device_only_stops_the_run_at_the_first_frame_naming_the_key() {
    let _slot = realtime_slot();
    let device_only = launch_edit(SERIAL, "echo-dev", &[DEVICE_ECHO], "");
    let e = stopped_at_start_up(device_only.to_str().unwrap(), "echo-dev");
    assert!(e.contains("the line echoes: the reply to the first start-up frame began with the frame just sent"), "{e}");
    assert!(e.contains("31 bytes, 6 (1 + n) more than the cards' 25"), "{e}");
    assert!(e.contains("set [plant.serial] echo = true"), "{e}");
    let host_only = launch_edit(SERIAL, "echo-host", &[HOST_ECHO], "");
    let e = stopped_at_start_up(host_only.to_str().unwrap(), "echo-host");
    assert!(e.contains("[plant.serial] echo = true, but the line does not echo"), "{e}");
    assert!(e.contains("set [plant.serial] echo = false"), "{e}");
}

/// The virtual device started by the test, as the launcher starts it for
/// `port = "virtual"`, for a run over a relay (which the launcher does not
/// start); stopped on drop.
struct DeviceProcess {
    child: std::process::Child,
    tty: String,
}

impl DeviceProcess {
    fn start(launch: &std::path::Path) -> Self {
        let path_file = launch.with_file_name("device.tty");
        let child = std::process::Command::new(&*NEUROMESH)
            .args(["anat-device", "--launch"])
            .arg(launch)
            .arg("--path-file")
            .arg(&path_file)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("start neuromesh anat-device");
        let t0 = std::time::Instant::now();
        let tty = loop {
            if let Ok(t) = std::fs::read_to_string(&path_file) {
                break t;
            }
            assert!(t0.elapsed() < Duration::from_secs(10), "the device opened no tty within 10 s");
            std::thread::sleep(Duration::from_millis(10));
        };
        Self { child, tty }
    }
}

impl Drop for DeviceProcess {
    fn drop(&mut self) {
        signal(self.child.id(), libc::SIGTERM);
        let _ = self.child.wait();
    }
}

/// A mesh over a relay that delays every byte from the device by
/// `to_host`: launch/anat_serial.toml with the relay's tty for a port, 5 s.
fn over_a_relay(to_host: Duration, tag: &str) -> Ended {
    let device = DeviceProcess::start(&launch_edit(SERIAL, &format!("{tag}-dev"), &[], ""));
    // The mesh's real-time priority (launch/anat_serial.toml: the default, 20), as the device's.
    let cfg = nm_anat_device::RelayConfig { to_host, rt_priority: 20, ..Default::default() };
    let relay = nm_anat_device::Relay::start(&device.tty, cfg).expect("start the relay");
    let port = format!("port = {:?}", relay.path.display().to_string());
    let virtual_section = "[plant.virtual]\nline_rate = true       # answer at the pace of a real 115200 baud line\nfaults = { rate = 0.0, seed = 1 }";
    // TEST_BAD_STOP: a line that does not fit still makes every period
    // bad, and stops on them.
    let host = launch_edit(SERIAL, tag, &[("port = \"virtual\"", &port), (virtual_section, ""), TEST_BAD_STOP], "");
    let run = MeshRun::start(host.to_str().unwrap(), tag, &["--duration", "5"], Duration::from_secs(60));
    let mesh = run.mesh.clone();
    let ended = run.wait();
    println!("{tag} (relay + {to_host:?}): exit ok {}; stderr\n{}", ended.success, ended.stderr);
    assert!(!ended.stderr.contains("panicked"), "{}", ended.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    ended
}

/// The measured reply time of the start-up message, ms.
fn measured_ms(stderr: &str) -> f64 {
    stderr
        .split("replies took up to ")
        .nth(1)
        .and_then(|s| s.split(" ms").next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no measured reply time in {stderr}"))
}

#[test]
fn a_slow_line_is_measured_at_start_up_and_never_left_to_the_bad_period_stop() {
    let _slot = realtime_slot();
    // 2 ms more per reply: 4.7 ms and more after the frame, past 0.9 T.
    let steal = nm_testkit::steal::Steal::start();
    let ended = over_a_relay(Duration::from_millis(2), "slow");
    assert!(!ended.success, "replies 4.7 ms after the frame cannot fit T = 5 ms");
    let e = &ended.stderr;
    assert!(e.contains("tick 0: ANAT on") && e.contains("the replies are too slow for the period"), "{e}");
    let took = measured_ms(e);
    // A stall of the VM's during the start-up frames is measured too.
    let most = if steal.quiet() { 8.0 } else { 40.0 };
    assert!(
        (4.6..most).contains(&took),
        "measured {took} ms for 2.7 ms of line and 2 ms of relay ({})",
        steal.summary()
    );
    assert!(e.contains("the reply timeout is 4.19 ms") && e.contains("T = 5.0 ms"), "{e}");
    assert!(e.contains("echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSBx/latency_timer"), "{e}");
    assert!(e.contains("ASYNC_LOW_LATENCY") && e.contains("the port's low-latency flag could not be set"), "{e}");
    assert!(!e.contains("consecutive bad periods"), "{e}");
    // About 1 ms more: it fits with its margin, in a raised timeout, or
    // it stops at start-up with the figures; the run never ends on bad periods.
    for us in [300, 1000] {
        let steal = nm_testkit::steal::Steal::start();
        let ended = over_a_relay(Duration::from_micros(us), &format!("relay{us}"));
        let e = &ended.stderr;
        assert!(!e.contains("consecutive bad periods"), "relay + {us} us: {e}");
        if ended.success {
            let run = json(&ended.out, "run.json");
            assert_eq!(run["ticks_received"].as_u64(), Some(1000), "{run}");
            let bad = bad_replies(&json(&ended.out, "results.json"));
            // A relay 300 us slow leaves a reply 0.8 ms of margin: on a
            // quiet machine a few percent of the periods miss it (9 and 41
            // of 1000 seen, the second at 2.5 % steal: the relay's and the
            // pty's own jitter); noisy, the VM's stalls spoil more. A
            // timeout the line does not meet spoils them all.
            let bound = if steal.quiet() { 100 } else { 500 };
            println!("relay + {us} us: ran; bad replies {bad:?} (bound {bound}; {})", steal.summary());
            assert!(
                bad.iter().all(|&b| b <= bound),
                "relay + {us} us: bad replies {bad:?} > {bound} ({})",
                steal.summary()
            );
            assert!(e.contains("start-up replies in") || e.contains("raised to"), "{e}");
        } else {
            assert!(e.contains("tick 0: ANAT on") && e.contains("the replies are too slow for the period"), "{e}");
            println!("relay + {us} us: stopped at start-up, measured {} ms", measured_ms(e));
        }
    }
}
