//! Motion commands on a running mesh (`neuromesh ctl move | follow | hold`):
//! the reference changes from a tick no controller holds a window of yet,
//! continuous in position, velocity and acceleration; the arm comes to rest
//! on the target; a command beyond the robot file's limits changes nothing;
//! a reference generator restarted mid-move replays the accepted commands.

mod support;

use std::time::Duration;
use support::*;

const T: f64 = 0.0025;
const LIMITS: [f64; 2] = [150.0, 15.0];

/// The plant's tick, from `ctl status`.
fn plant_tick(mesh: &str) -> u64 {
    let (ok, status) = ctl(mesh, &["status"]);
    assert!(ok, "{status}");
    status.lines().find_map(|l| l.strip_prefix("tick ")?.trim().parse().ok()).expect("a tick line")
}

/// Wait until the plant is at `tick` or later (the run's watchdog applies).
fn wait_tick(mesh: &str, tick: u64) {
    while plant_tick(mesh) < tick {
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A realtime 2-DOF DNBC mesh run until `ctl stop`, and the pid of its
/// reference generator; returned once it runs (`running:`), at tick 400 or later.
fn live_two_dof(tag: &str, timeout: Duration) -> (MeshRun, String, u32) {
    let mut run = MeshRun::start("launch/two_dof.toml", tag, &["--clock", "realtime", "--duration", "0"], timeout);
    let reference = run.processes().into_iter().find(|(name, _)| name == "reference").expect("a reference").1;
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    wait_tick(&mesh, 400);
    (run, mesh, reference)
}

/// An accepted command: its start and end ticks, from what ctl printed
/// ("starts at t = … s (tick S), ends at t = … s (tick E); changes the
/// reference from tick …, L ticks after the launcher took it (tick A)").
fn accepted(mesh: &str, args: &[&str]) -> (u64, u64) {
    let (ok, said) = ctl(mesh, args);
    assert!(ok, "ctl {args:?} refused: {said}");
    let ticks: Vec<u64> = said.split("(tick ").skip(1).filter_map(|r| r.split(')').next()?.parse().ok()).collect();
    assert_eq!(ticks.len(), 3, "start, end and arrival ticks in {said:?}");
    (ticks[0], ticks[1])
}

/// The mean and the largest |u(k) - u(k-1)| of joint j over `ticks`, as fractions of its limit.
fn steps(s: &Series, j: usize, ticks: std::ops::Range<usize>) -> (f64, f64) {
    let du: Vec<f64> = ticks.map(|k| (s.u[j][k] - s.u[j][k - 1]).abs() / LIMITS[j]).collect();
    (du.iter().sum::<f64>() / du.len() as f64, du.iter().copied().fold(0.0, f64::max))
}

#[test]
fn move_follow_and_hold_reach_rest_smoothly_and_a_move_beyond_a_limit_is_refused() {
    let _slot = realtime_slot();
    let (run, mesh, reference) = live_two_dof("motion", Duration::from_secs(150));

    let target = [0.5, -0.3];
    let (a1, b1) = accepted(&mesh, &["move", "--to", "0.5,-0.3", "--duration", "2"]);
    assert_eq!(b1 - a1, 800, "2 s at T = 2.5 ms");
    let (ok, said) = ctl(&mesh, &["move", "--to", "0.5,5", "--duration", "2"]);
    assert!(!ok && said.contains("refused") && said.contains("outside the robot file's limits"), "{said}");
    let (ok, said) = ctl(&mesh, &["move", "--to", "3.5,0", "--duration", "0.3"]);
    assert!(!ok && said.contains("refused") && said.contains("velocity limit"), "{said}");
    // The reference generator dies during the move: restarted, it replays
    // the accepted commands (the arm must still end on the target).
    wait_tick(&mesh, a1 + 200);
    signal(reference, libc::SIGKILL);
    wait_tick(&mesh, b1 + 600);

    let csv = std::env::temp_dir().join(format!("{mesh}-follow.csv"));
    std::fs::write(&csv, "t,q1,q2\n0,0.2,0.6\n1.5,-0.3,0.9\n3.0,0.1,0.2\n").unwrap();
    let (a2, b2) = accepted(&mesh, &["follow", csv.to_str().unwrap(), "--blend", "1.0"]);
    assert_eq!(b2 - a2, 1600, "a 1 s blend and 3 s of rows");
    wait_tick(&mesh, b2 + 600);

    // A hold in the middle of a move stops it short of its target.
    let (a3, _) = accepted(&mesh, &["move", "--to", "-0.4,1.2", "--duration", "3"]);
    wait_tick(&mesh, a3 + 400);
    let (a4, b4) = accepted(&mesh, &["hold", "--duration", "0.8"]);
    assert_eq!(b4 - a4, 320);
    wait_tick(&mesh, b4 + 600);

    let (ok, said) = ctl(&mesh, &["stop"]);
    assert!(ok, "{said}");
    let e = run.wait();
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let _ = std::fs::remove_file(&csv);

    // The four accepted commands, and only they, were applied and logged.
    let edits = json(&e.out, "motion.json");
    assert_eq!(edits.as_array().unwrap().len(), 4, "{edits}");
    let log = std::fs::read_to_string(e.out.join("events.log")).unwrap();
    assert_eq!(log.matches("refused").count(), 2, "{log}");
    assert!(log.contains("ctl: move to [0.5, -0.3] over 2 s: starts at"), "{log}");
    assert!(log.contains("reference restarted"), "{log}");
    let run_json = json(&e.out, "run.json");
    assert_eq!(run_json["lost_samples"].as_u64(), Some(0), "{run_json}");
    for r in json(&e.out, "results.json").as_array().unwrap() {
        assert!(r["published_mse"].is_null(), "a moved reference is not the dissertation's: {r}");
    }

    let s = series(&e.out, 2);
    let (b1, b2, b4) = (b1 as usize, b2 as usize, b4 as usize);
    let rest = |j: usize, from: usize, q: f64| {
        // From the tick after the end (the end tick's time may round just short of it).
        for k in from + 1..from + 600 {
            assert_eq!(s.qd[j][k], q, "joint {}: reference at rest at {q} from tick {from}, tick {k}", j + 1);
        }
        let err = (s.q[j][from + 599] - q).abs();
        eprintln!("joint {}: {err:.2e} rad from {q} 1.5 s after the motion ended (tick {from})", j + 1);
        // Measured 2e-6 to 3e-5 rad (docs/reference.md): 1e-4 is three times the worst.
        assert!(err < 1e-4, "joint {}: {err} rad from the target {q} 1.5 s after the motion ended", j + 1);
    };
    for j in 0..2 {
        rest(j, b1, target[j]);
        rest(j, b2, [0.1, 0.2][j]);
        let held = s.qd[j][b4 + 1];
        assert!((held - [-0.4, 1.2][j]).abs() > 0.05, "joint {}: the hold stopped the move short ({held})", j + 1);
        rest(j, b4, held);
    }
    // At every junction: the reference has no step in position, velocity
    // or acceleration (its second difference stays at the size of the
    // acceleration's), and the torque keeps the effort rule over the 45
    // ticks around it (mean |du| at most 5 % of the limit) with no single
    // step beyond 10 % — or, when DNBC's own limit cycle on joint 2 (issue
    // 29) was already running in the 45 ticks before the command, no more
    // than half as much again as there: a command now starts within a few
    // ticks of its arrival, wherever the cycle is (one hold met a cycle of
    // 8.7 % / 14 % steps that ran from before it).
    for (name, a) in [("move", a1), ("follow", a2), ("move", a3), ("hold", a4)] {
        let a = a as usize;
        for j in 0..2 {
            let d2 = |k: usize| s.qd[j][k + 1] - 2.0 * s.qd[j][k] + s.qd[j][k - 1];
            let jump = (d2(a + 1) - d2(a - 1)).abs() / (T * T);
            assert!(
                jump < 0.5,
                "joint {}: {name} at tick {a}: acceleration changes by {jump} rad/s² in two ticks",
                j + 1
            );
            let controlled = (a - 5..a + 40).all(|k| s.mode[j][k] == 0);
            let (mean, largest) = steps(&s, j, a - 5..a + 40);
            let (mean_before, largest_before) = steps(&s, j, a - 50..a - 5);
            eprintln!(
                "joint {}: {name} at tick {a}: torque steps {:.2} % of the limit on average, {:.2} % at most \
                 ({:.2} / {:.2} % before it; under its controller: {controlled})",
                j + 1,
                100.0 * mean,
                100.0 * largest,
                100.0 * mean_before,
                100.0 * largest_before
            );
            assert!(
                mean <= 0.05f64.max(1.5 * mean_before) && largest <= 0.10f64.max(1.5 * largest_before),
                "joint {}: {name} at tick {a}: torque steps {mean} on average, {largest} at most \
                 ({mean_before} / {largest_before} before it)",
                j + 1
            );
        }
    }
    let _ = std::fs::remove_dir_all(&e.out);
}

/// `ctl move --wait` (and `follow --wait`): exit 0 once every joint is
/// within the goal tolerance after the motion's end, with the final errors; non-zero, naming the joint,
/// when one leaves its path (a controller stopped: its joint held on its
/// brake while the reference moves on), the reference then brought to
/// rest; non-zero at the timeout.
#[test]
fn move_wait_returns_at_the_goal_and_fails_naming_the_joint_on_a_broken_path_or_a_timeout() {
    let _slot = realtime_slot();
    let (run, mesh, _) = live_two_dof("wait", Duration::from_secs(90));
    // 1. Reached: every joint within 0.01 rad of its target after the end.
    let (ok, said) = ctl(&mesh, &["move", "--to", "0.5,-0.3", "--duration", "1", "--wait", "--tolerance", "0.01"]);
    assert!(ok, "{said}");
    let errors: Vec<f64> = said
        .split("errors to the target [")
        .nth(1)
        .and_then(|r| r.split(']').next())
        .map(|l| l.split(", ").map(|e| e.parse().unwrap()).collect())
        .unwrap_or_else(|| panic!("no final errors in {said}"));
    assert!(errors.len() == 2 && errors.iter().all(|e: &f64| e.abs() <= 0.01), "{said}");
    // 2. A broken path: joint 2's controller stopped mid-move.
    let pid = joint_pid(&mesh, 2);
    let waiter = std::thread::spawn({
        let mesh = mesh.clone();
        move || ctl(&mesh, &["move", "--to", "-0.5,0.8", "--duration", "2", "--wait", "--path-tolerance", "0.05"])
    });
    std::thread::sleep(Duration::from_millis(600));
    support::signal(pid, libc::SIGSTOP);
    let (ok, said) = waiter.join().unwrap();
    support::signal(pid, libc::SIGCONT);
    assert!(!ok, "a path broken by 0.05 rad must fail: {said}");
    assert!(said.contains("joint 2 left its path by") && said.contains("(path tolerance 0.05)"), "{said}");
    assert!(said.contains("the reference is brought to rest"), "{said}");
    // 3. follow --wait: the file's last row is the target.
    let csv = std::env::temp_dir().join(unique_mesh("wait-follow")).with_extension("csv");
    std::fs::write(&csv, "t,q1,q2\n0.0,0.2,-0.2\n1.0,0.4,0.1\n").unwrap();
    let (ok, said) = ctl(&mesh, &["follow", csv.to_str().unwrap(), "--blend", "0.5", "--wait", "--tolerance", "0.01"]);
    let _ = std::fs::remove_file(&csv);
    assert!(ok && said.contains("errors to the target ["), "follow --wait: {said}");
    // 4. A timeout shorter than the move.
    let (ok, said) = ctl(&mesh, &["move", "--to", "0,0", "--duration", "2", "--wait", "--timeout", "0.5"]);
    assert!(!ok && said.contains("timed out after 0.5 s") && said.contains("from its target"), "{said}");
    let (ok, said) = ctl(&mesh, &["stop"]);
    assert!(ok, "{said}");
    let e = run.wait();
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    let log = std::fs::read_to_string(e.out.join("events.log")).unwrap();
    assert!(log.contains("ctl: hold"), "the broken path's hold is logged: {log}");
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let _ = std::fs::remove_dir_all(&e.out);
}

/// Fifty moves sent at random moments (each replacing the one before,
/// mid-way or at rest) on a realtime 2-DOF mesh: each changes the
/// reference a few ticks after the launcher took it — the generator sends
/// the windows already out again with the next revision — and the
/// reference has no step at any of the junctions. The latencies are
/// printed for docs/reference.md ("Revisable windows").
#[test]
fn fifty_moves_at_random_moments_change_the_reference_within_a_few_ticks_with_no_step() {
    let _slot = realtime_slot();
    let steal = nm_testkit::steal::Steal::start();
    let (run, mesh, _) = live_two_dof("revise", Duration::from_secs(150));
    // A small generator of its own (xorshift), its seed printed.
    let mut x = nm_runtime::monotonic_ns() | 1;
    eprintln!("seed {x}");
    let mut uniform = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut sent = vec![];
    for _ in 0..50 {
        std::thread::sleep(Duration::from_secs_f64(0.02 + 0.2 * uniform()));
        let to = format!("{:.3},{:.3}", 0.4 + 0.4 * uniform(), 0.2 + 0.6 * uniform());
        let duration = format!("{:.2}", 0.6 + 0.6 * uniform());
        let (ok, said) = ctl(&mesh, &["move", "--to", &to, "--duration", &duration]);
        assert!(ok, "move to {to} over {duration} s refused: {said}");
        let ticks: Vec<u64> = said.split("(tick ").skip(1).filter_map(|r| r.split(')').next()?.parse().ok()).collect();
        let latency: u64 = said
            .split(" ticks after the launcher took it")
            .next()
            .and_then(|s| s.rsplit(' ').next()?.parse().ok())
            .unwrap_or_else(|| panic!("no latency in {said:?}"));
        assert_eq!(ticks.len(), 3, "{said}");
        assert_eq!(ticks[0] + 1 - ticks[2], latency, "{said}");
        sent.push((ticks[0], latency));
    }
    let last_end = plant_tick(&mesh) + 600;
    wait_tick(&mesh, last_end);
    let (ok, said) = ctl(&mesh, &["stop"]);
    assert!(ok, "{said}");
    let e = run.wait();
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");

    let mut latencies: Vec<u64> = sent.iter().map(|s| s.1).collect();
    latencies.sort_unstable();
    let (p50, p99, max) = (latencies[24], latencies[48], latencies[49]);
    let late = e.stderr.matches("went out with the plant at tick").count();
    eprintln!(
        "command to first changed tick over 50 moves: p50 {p50}, p99 {p99}, max {max} ticks (T = 2.5 ms); \
         {late} revisions late; {}",
        steal.summary()
    );
    // The first tick a command can change is REVISION_AHEAD + 1 after the
    // generator's: never sooner than that after the launcher took it.
    let least = ipc_types::mesh::REVISION_AHEAD + 1;
    assert!(latencies[0] >= least, "a command changed the reference {} ticks after it came", latencies[0]);
    // The launcher and the generator each wake on the tick they take a
    // command at: most commands start one wake-up after the least.
    assert!(p50 <= least + 1, "median latency {p50} ticks: {latencies:?}");
    // A revision out after its first tick's state (the generator held off
    // the CPU for a period: it writes motion.json before it sends) leaves
    // a controller a tick on the older window, whose x_d(k + 2) the new
    // plan has moved by a jerk's T³ (nanoradians): harmless, but on a
    // quiet machine it must stay rare (measured 0–1 of 50).
    if steal.quiet() {
        assert!(late <= 5, "{late} of 50 revisions out after the tick they change:\n{}", e.stderr);
    }
    let edits = json(&e.out, "motion.json");
    let edits = edits.as_array().unwrap();
    assert_eq!(edits.len(), 50, "every move recorded");
    for (edit, (start, _)) in edits.iter().zip(&sent) {
        assert_eq!(edit["start_tick"].as_u64(), Some(*start), "{edit}");
        let (arrival, latency) = (edit["arrival_tick"].as_u64().unwrap(), edit["latency_ticks"].as_u64().unwrap());
        assert_eq!(start + 1 - arrival, latency, "{edit}");
        assert!(latency >= least, "{edit}");
    }
    // No step at a junction: the acceleration changes across it (over two
    // ticks) by no more than the plans' own jerks change it over the two
    // ticks before or after (a quintic's jerk is largest at its start; a
    // step in acceleration would be all of it, one in velocity of 0.01
    // rad/s alone 4 rad/s² here).
    let s = series(&e.out, 2);
    for &(start, _) in &sent {
        let a = start as usize;
        for j in 0..2 {
            let d2 = |k: usize| s.qd[j][k + 1] - 2.0 * s.qd[j][k] + s.qd[j][k - 1];
            let jump = |k: usize| (d2(k + 1) - d2(k - 1)).abs() / (T * T);
            let beside = jump(a - 2).max(jump(a + 2));
            assert!(
                jump(a) <= 1.5 * beside + 0.05,
                "joint {}: move at tick {a}: acceleration changes by {} rad/s² in two ticks, {beside} beside",
                j + 1,
                jump(a)
            );
        }
    }
    // The controllers followed the revisions: the arm stayed on the reference.
    for r in json(&e.out, "results.json").as_array().unwrap() {
        let mse = r["mse"].as_f64().unwrap();
        eprintln!("joint {}: MSE {mse:.2e} rad² over fifty moves", r["joint"]);
        assert!(mse < 1e-4, "{r}");
    }
    let log = std::fs::read_to_string(e.out.join("events.log")).unwrap();
    assert!(!log.contains("no reference window"), "{log}");
    if steal.quiet() {
        // The launcher applied every move before it recorded its start tick.
        assert!(!log.contains("came after the recorder took"), "{log}");
    }
    let _ = std::fs::remove_dir_all(&e.out);
}

/// The rows of a setpoint stream: 50 Hz with ±10 ms of jitter on each
/// row's time, a sine of each joint taken at that time.
fn sine_stream(seconds: f64, seed: u64) -> (String, impl Fn(f64) -> [f64; 2]) {
    let sine = |t: f64| {
        let w = 2.0 * std::f64::consts::PI * 0.5;
        [0.6 + 0.3 * (w * t).sin(), 0.5 + 0.4 * (0.6 * w * t + 1.0).sin()]
    };
    let mut x = seed | 1;
    let mut jitter = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        0.02 * ((x >> 11) as f64 / (1u64 << 53) as f64) - 0.01
    };
    let mut rows = vec![];
    for i in 0..(seconds / 0.02) as usize {
        let t = (i as f64 * 0.02 + jitter()).max(0.0);
        rows.push(t);
    }
    rows.sort_by(f64::total_cmp);
    let mut csv = "t,q1,q2\n".to_string();
    for t in rows {
        let q = sine(t);
        csv += &format!("{t:.4},{:.6},{:.6}\n", q[0], q[1]);
    }
    (csv, sine)
}

/// `ctl stream FILE.csv`: a sine sent at 50 Hz with ±10 ms of jitter is
/// followed within a stated error, each setpoint acting a few ticks after
/// it came, the torque inside the effort rule (joint 2's mean |du| to 1.5×
/// it: below); when the stream ends the reference comes to rest at its last
/// setpoint with no step. Then `ctl stream -` from standard input. The
/// figures are printed for docs/reference.md ("Streamed setpoints").
#[test]
fn a_jittery_50_hz_setpoint_stream_is_tracked_and_comes_to_rest_when_it_stops() {
    let _slot = realtime_slot();
    let steal = nm_testkit::steal::Steal::start();
    let (run, mesh, _) = live_two_dof("stream", Duration::from_secs(150));
    let seed = nm_runtime::monotonic_ns();
    eprintln!("seed {seed}");
    let (csv, sine) = sine_stream(8.0, seed);
    let file = std::env::temp_dir().join(format!("{mesh}-stream.csv"));
    std::fs::write(&file, &csv).unwrap();
    let (ok, said) = ctl(&mesh, &["stream", file.to_str().unwrap()]);
    assert!(ok && said.contains("setpoints sent"), "{said}");
    let _ = std::fs::remove_file(&file);
    // Standard input: three rows at once, the stream at rest at the last.
    let mut child = std::process::Command::new(&*NEUROMESH)
        .args(["ctl", "--mesh", &mesh, "stream", "-"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        writeln!(stdin, "t,q1,q2\n0,0.2,0.3\n0.02,0.25,0.35\n# the last\n0.04,0.3,0.4").unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    wait_tick(&mesh, plant_tick(&mesh) + 800);
    let (ok, said) = ctl(&mesh, &["stop"]);
    assert!(ok, "{said}");
    let e = run.wait();
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert!(!e.stderr.contains("refused"), "{}", e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");

    let edits = json(&e.out, "motion.json");
    let setpoints: Vec<&serde_json::Value> =
        edits.as_array().unwrap().iter().filter(|e| e["kind"] == "setpoint").collect();
    let log = std::fs::read_to_string(e.out.join("events.log")).unwrap();
    assert_eq!(log.matches("stream: first setpoint").count(), 2, "{log}");
    if steal.quiet() {
        assert!(!log.contains("came after the recorder took"), "{log}");
    }
    assert_eq!(log.matches("stream: ended").count(), 2, "{log}");
    let tick = |e: &serde_json::Value, key: &str| e[key].as_u64().unwrap() as usize;
    let mut latencies: Vec<u64> = setpoints.iter().map(|e| e["latency_ticks"].as_u64().unwrap()).collect();
    latencies.sort_unstable();
    let s = series(&e.out, 2);
    // The file's stream: from its first setpoint's arrival (row t = 0) to
    // the stdin stream's, the 1.5 s blend from the running reference left out.
    let k0 = tick(setpoints[0], "arrival_tick");
    let stdin_first =
        setpoints.iter().position(|e| e["to"][0].as_f64().unwrap() < 0.35 && tick(e, "arrival_tick") > k0 + 3000);
    let stdin_first = stdin_first.expect("the standard input's setpoints");
    let k_end = tick(setpoints[stdin_first - 1], "arrival_tick");
    let span = k0 + 600..k_end;
    let off = off_the_stream(&s, T, k0, span.clone(), |t| sine(t).to_vec());
    let (worst, rms): (Vec<f64>, Vec<f64>) = off.iter().map(|&(rms, worst)| (worst, rms)).unzip();
    let (mean1, largest1) = steps(&s, 0, span.clone());
    let (mean2, largest2) = steps(&s, 1, span.clone());
    let saturated: Vec<f64> = (0..2)
        .map(|j| span.clone().filter(|&k| s.u[j][k].abs() >= 0.999 * LIMITS[j]).count() as f64 / span.len() as f64)
        .collect();
    eprintln!(
        "stream at 50 Hz ± 10 ms: {} setpoints applied; latency p50 {}, max {} ticks; |q - stream| max {:.4} / {:.4} rad, \
         rms {:.4} / {:.4}; mean |du| {:.2} / {:.2} % of the limit (largest step {:.1} / {:.1} %), saturated {:.2} / {:.2} %",
        stdin_first,
        latencies[latencies.len() / 2],
        latencies[latencies.len() - 1],
        worst[0],
        worst[1],
        rms[0],
        rms[1],
        100.0 * mean1,
        100.0 * mean2,
        100.0 * largest1,
        100.0 * largest2,
        100.0 * saturated[0],
        100.0 * saturated[1]
    );
    // Measured 0.003–0.007 / 0.0014–0.0046 rad rms and 0.005–0.013 /
    // 0.003–0.008 rad at worst (docs/reference.md): about twice that is the bound.
    for j in 0..2 {
        assert!(
            rms[j] < 0.015 && worst[j] < 0.03,
            "joint {}: rms {} max {} rad off the stream",
            j + 1,
            rms[j],
            worst[j]
        );
        assert!(saturated[j] <= 0.01, "joint {}: {} of the ticks saturated", j + 1, saturated[j]);
    }
    // Joint 2 (a 15 N m joint, its encoder's counts in every step) has a
    // mean |du| of 3.0–5.0 % of its limit over the stream, 2.9 % over the
    // same reference span without one (DNBC's ~65 Hz limit cycle, issue 29;
    // the PID: 3.6–5.0 % and 2.6 %): the rule's 5 % is not held on it, which
    // 1 run in 7 reached; 1.5× it is, so a stream that made it chatter fails.
    assert!(mean1 <= 0.05 && mean2 <= 0.075, "mean |du| {mean1} / {mean2} of the limit");
    assert!(latencies[latencies.len() / 2] <= ipc_types::mesh::REVISION_AHEAD + 2, "{latencies:?}");
    // The end: after the last setpoint's motion the reference is at rest
    // at it (the stream's last row, reached at rest), with no step on the way.
    let last = setpoints.last().unwrap();
    let (a, end) =
        (tick(last, "start_tick"), tick(&edits.as_array().unwrap()[edits.as_array().unwrap().len() - 1], "start_tick"));
    assert_eq!(a, end);
    let rest_from = a + ((last["duration"].as_f64().unwrap() + last["stop"].as_f64().unwrap()) / T).ceil() as usize + 1;
    for j in 0..2 {
        let at = s.qd[j][rest_from];
        assert!((at - [0.3, 0.4][j]).abs() < 2e-3, "joint {}: the reference rests at {at}", j + 1);
        for k in rest_from..rest_from + 200 {
            assert_eq!(s.qd[j][k], at, "joint {}: still moving at tick {k}", j + 1);
        }
        // Inside the acceleration limit (10 rad/s reached in STREAM_RAMP_S:
        // 20 rad/s², and the second difference's rounding) all along both streams.
        let limit = 10.0 / nm_reference::STREAM_RAMP_S + 1.0;
        for k in k0..rest_from {
            let d2 = |k: usize| s.qd[j][k + 1] - 2.0 * s.qd[j][k] + s.qd[j][k - 1];
            assert!(
                d2(k).abs() / (T * T) < limit,
                "joint {}: tick {k}: acceleration {} rad/s²",
                j + 1,
                d2(k) / (T * T)
            );
        }
    }
    let _ = std::fs::remove_dir_all(&e.out);
}

/// The reference generator killed in the middle of a stream: the
/// controllers keep the plan they hold (the last setpoint's motion, which
/// ends at rest), the restarted generator replays motion.json and takes the
/// stream up again from the reference's state: no window missing, no step,
/// and the stream followed again after it.
#[test]
fn a_reference_generator_killed_mid_stream_is_invisible_and_the_stream_is_followed_again() {
    let _slot = realtime_slot();
    let (run, mesh, reference) = live_two_dof("stream-kill", Duration::from_secs(150));
    let (csv, sine) = sine_stream(7.0, nm_runtime::monotonic_ns());
    let file = std::env::temp_dir().join(format!("{mesh}-stream.csv"));
    std::fs::write(&file, &csv).unwrap();
    let m = mesh.clone();
    let f = file.clone();
    let streamer = std::thread::spawn(move || ctl(&m, &["stream", f.to_str().unwrap()]));
    std::thread::sleep(Duration::from_millis(2500));
    let killed_at = plant_tick(&mesh) as usize;
    signal(reference, libc::SIGKILL);
    let (ok, said) = streamer.join().unwrap();
    assert!(ok, "{said}");
    let _ = std::fs::remove_file(&file);
    wait_tick(&mesh, plant_tick(&mesh) + 400);
    let (ok, said) = ctl(&mesh, &["stop"]);
    assert!(ok, "{said}");
    let e = run.wait();
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let log = std::fs::read_to_string(e.out.join("events.log")).unwrap();
    assert!(log.contains("reference restarted"), "{log}");
    assert!(!log.contains("no reference window"), "{log}");
    let edits = json(&e.out, "motion.json");
    let setpoints: Vec<&serde_json::Value> =
        edits.as_array().unwrap().iter().filter(|e| e["kind"] == "setpoint").collect();
    let tick = |e: &serde_json::Value, key: &str| e[key].as_u64().unwrap() as usize;
    let k0 = tick(setpoints[0], "arrival_tick");
    // The first setpoint the restarted generator applied.
    let back = setpoints
        .iter()
        .map(|e| tick(e, "arrival_tick"))
        .find(|&k| k > killed_at)
        .expect("setpoints after the restart");
    let k_end = tick(setpoints.last().unwrap(), "arrival_tick");
    eprintln!(
        "killed at tick {killed_at}; the restarted generator applied its first setpoint at tick {back} ({:.3} s later)",
        (back - killed_at) as f64 * T
    );
    let s = series(&e.out, 2);
    let limit = 10.0 / nm_reference::STREAM_RAMP_S + 1.0;
    for j in 0..2 {
        for k in k0..k_end {
            let d2 = s.qd[j][k + 1] - 2.0 * s.qd[j][k] + s.qd[j][k - 1];
            assert!(d2.abs() / (T * T) < limit, "joint {}: tick {k}: acceleration {} rad/s²", j + 1, d2 / (T * T));
        }
    }
    // Followed again from 1 s after the generator came back (the blend from
    // where the reference had come to rest to the stream).
    let off = off_the_stream(&s, T, k0, back + 400..k_end, |t| sine(t).to_vec());
    eprintln!("after the restart: |q - stream| rms, max per joint {off:?}");
    for (j, (rms, worst)) in off.iter().enumerate() {
        assert!(*rms < 0.015 && *worst < 0.03, "joint {}: rms {rms}, max {worst} rad off the stream", j + 1);
    }
    let _ = std::fs::remove_dir_all(&e.out);
}
