//! Kill and restart single joint controllers while the arm moves (realtime):
//! per-joint fallback, bumpless hand-back, warm restart, supervision, clean ends.

mod support;

use std::time::Duration;

use support::*;

/// Mode 2 in timeseries.csv: the gateway handing control back to a joint.
const HANDING_BACK: u8 = 2;

/// The largest |u(k) - u(k-1)| of joint j into a tick it was being handed
/// back at, and how many such ticks there were.
fn handback_steps(s: &Series, j: usize) -> (f64, usize) {
    (1..s.t.len())
        .filter(|&k| s.mode[j][k] == HANDING_BACK)
        .fold((0.0_f64, 0), |(worst, n), k| (worst.max((s.u[j][k] - s.u[j][k - 1]).abs()), n + 1))
}

/// Plant time of the first events.log line containing `what` after time `after`.
fn event_time(out: &std::path::Path, what: &str, after: f64) -> Option<f64> {
    let log = std::fs::read_to_string(out.join("events.log")).unwrap();
    log.lines()
        .filter(|l| l.contains(what))
        .filter_map(|l| l.trim_start_matches("t =").trim_start().split(' ').next()?.parse().ok())
        .find(|&t| t > after)
}

fn mse(results: &serde_json::Value, j: usize) -> f64 {
    results[j]["mse"].as_f64().unwrap()
}

/// A realtime run of the 2-DOF arm for `secs`; with `kill_at`, joint 2's
/// controller is SIGKILLed at that plant time through `neuromesh ctl`.
fn realtime_run(launch: &str, tag: &str, secs: f64, kill_at: Option<f64>) -> Ended {
    let mut run = MeshRun::start(
        launch,
        tag,
        &["--clock", "realtime", "--duration", &secs.to_string()],
        Duration::from_secs_f64(secs + 30.0),
    );
    run.wait_line("running:");
    if let Some(at) = kill_at {
        std::thread::sleep(Duration::from_secs_f64(at));
        let o =
            std::process::Command::new(&*NEUROMESH).args(["ctl", "--mesh", &run.mesh, "kill", "2"]).output().unwrap();
        assert!(o.status.success(), "ctl kill: {}", String::from_utf8_lossy(&o.stderr));
    }
    let mesh = run.mesh.clone();
    let e = run.wait();
    assert!(e.success, "run failed\nstdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    e
}

/// Seconds from `from` until joint j's |error| stays under `bound` for 0.25 s.
fn recovery(s: &Series, j: usize, from: f64, bound: f64) -> Option<f64> {
    let start = s.t.iter().position(|&t| t >= from)?;
    let window = s.t.iter().take_while(|&&t| t < s.t[start] + 0.25).count() - start;
    (start..s.t.len().saturating_sub(window))
        .find(|&i| s.err[j][i..i + window].iter().all(|e| e.abs() < bound))
        .map(|i| s.t[i] - from)
}

struct Outage {
    kill: f64,
    first_fallback: f64,
    restored: f64,
    restarted: f64,
    recovered_after_restart: f64,
}

fn outage(e: &Ended, bound: f64) -> Outage {
    let s = series(&e.out, 2);
    let kill = event_time(&e.out, "ctl: joint 2", 0.0).expect("the kill is logged");
    let first =
        s.t.iter()
            .zip(&s.mode[1])
            .find(|(t, m)| **t >= kill - 0.01 && **m != 0)
            .map(|(t, _)| *t)
            .expect("a fallback tick");
    let restored = event_time(&e.out, "joint 2: control handed back", kill).expect("control came back");
    let restarted = event_time(&e.out, "joint 2 restarted", kill).expect("a restart");
    let rec = recovery(&s, 1, restarted, bound).expect("joint 2 recovered before the run ended");
    Outage { kill, first_fallback: first, restored, restarted, recovered_after_restart: rec }
}

/// Undisturbed, warm-restart and cold-restart realtime runs of the same settings.
fn three_runs() -> Vec<(String, Ended, Outage)> {
    let secs = 10.0;
    let base = realtime_run("launch/two_dof.toml", "undisturbed", secs, None);
    let undisturbed = json(&base.out, "results.json");
    let rms2 = mse(&undisturbed, 1).sqrt();
    let cold_launch = launch_variant("launch/two_dof.toml", "cold", "");
    let text = std::fs::read_to_string(&cold_launch).unwrap().replace("[run]\n", "[run]\nwarm_restart = false\n");
    std::fs::write(&cold_launch, text).unwrap();
    let mut out = vec![];
    for (name, launch) in [("warm", "launch/two_dof.toml".to_string()), ("cold", cold_launch.display().to_string())] {
        let e = realtime_run(&launch, name, secs, Some(5.0));
        let o = outage(&e, 2.0 * rms2);
        let r = json(&e.out, "results.json");
        eprintln!(
            "{name}: kill at {:.4} s, fallback from {:.4} s, restarted {:.4} s, control back {:.4} s ({:.0} ms after the kill), joint 2 under 2x RMS {:.3} s after the restart; joint 1 MSE {:e} vs undisturbed {:e} ({:+.1} %); misses joint 1 {} / undisturbed {}; joint 2 restarts {}, fallback ticks {}",
            o.kill, o.first_fallback, o.restarted, o.restored, 1000.0 * (o.restored - o.kill), o.recovered_after_restart,
            mse(&r, 0), mse(&undisturbed, 0), 100.0 * (mse(&r, 0) / mse(&undisturbed, 0) - 1.0),
            r[0]["deadline_misses"], undisturbed[0]["deadline_misses"], r[1]["restarts"], r[1]["fallback_ticks"]
        );
        out.push((name.to_string(), e, o));
    }
    out.push((
        "undisturbed".to_string(),
        base,
        Outage { kill: 0.0, first_fallback: 0.0, restored: 0.0, restarted: 0.0, recovered_after_restart: 0.0 },
    ));
    out
}

#[test]
fn killing_a_joint_controller_mid_run_leaves_the_others_tracking_and_it_comes_back_warm_faster_than_cold() {
    let _slot = realtime_slot();
    let runs = three_runs();
    let undisturbed = json(&runs[2].1.out, "results.json");
    let period = 0.0025;
    for (name, e, o) in &runs[..2] {
        let r = json(&e.out, "results.json");
        assert!(
            o.first_fallback - o.kill <= 2.0 * period + 1e-9,
            "{name}: fallback engaged {} s after the kill",
            o.first_fallback - o.kill
        );
        assert!(o.restored - o.kill <= 0.5, "{name}: control back {} s after the kill", o.restored - o.kill);
        assert!(
            o.recovered_after_restart <= 1.0,
            "{name}: joint 2 recovered {} s after the restart",
            o.recovered_after_restart
        );
        let ratio = mse(&r, 0) / mse(&undisturbed, 0);
        assert!((ratio - 1.0).abs() <= 0.10, "{name}: joint 1 MSE changed by {:.1} %", 100.0 * (ratio - 1.0));
        assert_eq!(r[1]["restarts"].as_u64(), Some(1));
        assert!(r[1]["fallback_ticks"].as_u64().unwrap() > 0);
        // Bumpless: while handing back, the applied torque moves at most 10 %
        // of the limit per tick (run.handback_step), as the gateway applied it.
        let limit = r[1]["torque_limit"].as_f64().unwrap();
        let (step, ticks) = handback_steps(&series(&e.out, 2), 1);
        eprintln!("{name}: {ticks} hand-back ticks, largest torque step {step:.3} N m (limit {limit} N m)");
        assert!(ticks > 0, "{name}: no hand-back tick in timeseries.csv");
        assert!(step <= 0.1 * limit * (1.0 + 1e-9), "{name}: torque stepped {step} N m while handing back");
    }
    let (warm, cold) = (runs[0].2.recovered_after_restart, runs[1].2.recovered_after_restart);
    assert!(warm < cold, "warm restart recovered in {warm} s, cold in {cold} s");
    for (_, e, _) in runs {
        let _ = std::fs::remove_dir_all(&e.out);
    }
}

/// The pids of the launcher's "processes:" line.
fn process_pids(e: &Ended) -> std::collections::BTreeSet<u32> {
    let line = e.stdout.lines().find(|l| l.starts_with("processes:")).expect("a processes: line");
    line.split(',').filter_map(|p| p.trim().rsplit_once(' ')?.1.parse().ok()).collect()
}

/// The pids of every process in a `ctl status` table.
fn status_pids(status: &str) -> Vec<u32> {
    let states = ["starting", "running", "back-off", "stopped"];
    status
        .lines()
        .skip(2)
        .filter_map(|l| {
            let cols: Vec<&str> = l.split_whitespace().collect();
            let i = cols.iter().position(|c| states.contains(c))?;
            cols.get(i + 1)?.parse().ok()
        })
        .collect()
}

#[test]
fn fifty_kill_restart_cycles_leak_nothing_and_every_joint_still_tracks() {
    let _slot = realtime_slot();
    let launch = launch_variant(
        "launch/two_dof.toml",
        "cycles",
        "[supervise]\njoints = { policy = \"on-failure\", backoff = 0.05, max_backoff = 0.2, limit = 100 }",
    );
    let mut run = MeshRun::start(
        launch.to_str().unwrap(),
        "cycles",
        &["--clock", "realtime", "--duration", "120"],
        Duration::from_secs(150),
    );
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    let mut seed = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64 | 1;
    eprintln!("random seed {seed}");
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let mut seen_pids = std::collections::BTreeSet::new();
    let mut kills = [0u32; 2];
    while kills.iter().sum::<u32>() < 50 {
        std::thread::sleep(Duration::from_millis(50 + next() % 250));
        let joint = 1 + (next() % 2) as usize;
        let (ok, out) = ctl(&mesh, &["kill", &joint.to_string()]);
        if ok {
            kills[joint - 1] += 1;
        } else {
            assert!(out.contains("starting") || out.contains("not running"), "ctl kill refused oddly: {out}");
        }
        let (_, status) = ctl(&mesh, &["status"]);
        seen_pids.extend(status_pids(&status));
    }
    // Let the last restart settle (2 s, and a second past the end of the
    // last rejoin path: a controller restarted into the mesh rejoins its
    // reference along a path, up to 6.7 s long for the 2-DOF's range at its
    // rejoin speed; docs/supervision.md, "Rejoin"), then check the status
    // and the tracking.
    std::thread::sleep(Duration::from_secs(2));
    let waited = std::time::Instant::now();
    loop {
        let (ok, status) = ctl(&mesh, &["status"]);
        assert!(ok, "{status}");
        let now = status.lines().next().and_then(|l| l.strip_prefix("tick ")).and_then(|t| t.parse::<f64>().ok());
        let now = now.expect("ctl status begins with the tick") * 0.0025;
        let end = rejoins_end(&run.out);
        if now >= end + 1.0 {
            eprintln!("the last rejoin path ended at t = {end:.2} s; now t = {now:.2} s");
            break;
        }
        assert!(waited.elapsed() < Duration::from_secs(20), "a rejoin path still running at t = {now} (ends {end})");
        std::thread::sleep(Duration::from_millis(200));
    }
    let (ok, status) = ctl(&mesh, &["status"]);
    assert!(ok, "{status}");
    eprintln!("{status}");
    seen_pids.extend(status_pids(&status));
    for j in 1..=2usize {
        let line = status.lines().find(|l| l.starts_with(&format!("joint {j}"))).expect("a joint line");
        let cols: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(cols[2], "running", "{line}");
        assert_eq!(cols[4].parse::<u32>().unwrap(), kills[j - 1], "restarts of joint {j}: {line}");
        if kills[j - 1] > 0 {
            assert!(line.contains("killed by signal 9"), "last fault of joint {j}: {line}");
        }
    }
    let (ok, out) = ctl(&mesh, &["stop"]);
    assert!(ok, "{out}");
    let e = run.wait();
    assert!(e.success, "stdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert!(e.stdout.contains("stopped by `neuromesh ctl stop`"));
    // Every process the mesh ever had: the first four and one per restart.
    let mut all: std::collections::BTreeSet<u32> = process_pids(&e);
    for l in e.stdout.lines().filter(|l| l.contains(" restarted (pid ")) {
        let pid =
            l.split("(pid ").nth(1).and_then(|r| r.split(',').next()).and_then(|p| p.parse().ok()).expect("a pid");
        all.insert(pid);
    }
    assert_eq!(all.len(), 4 + 50, "distinct processes over the run");
    assert!(seen_pids.is_subset(&all), "ctl status showed a pid the launcher never reported");
    for pid in &all {
        assert!(!alive(*pid), "pid {pid} outlived the mesh");
    }
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    // Every joint still tracking: the last second before the stop (the stop
    // itself, its final ticks, left out), against the same ticks of the same
    // launch file run undisturbed (`neuromesh sim`: a lockstep mesh's bits).
    let s = series(&e.out, 2);
    let end = s.t.len().saturating_sub(40);
    let last = end.saturating_sub(400)..end;
    let twin_out = std::env::temp_dir().join(unique_mesh("cycles-twin"));
    sim_with(launch.to_str().unwrap(), &twin_out, &["--duration", &format!("{}", s.t.len() as f64 * 0.0025)]);
    let twin = series(&twin_out, 2);
    let _ = std::fs::remove_dir_all(&twin_out);
    let mse_of = |err: &[f64]| err[last.clone()].iter().map(|e| e * e).sum::<f64>() / 400.0;
    for j in 0..2 {
        let controlled = s.mode[j][last.clone()].iter().filter(|&&m| m == 0).count();
        let (mse_last, undisturbed) = (mse_of(&s.err[j]), mse_of(&twin.err[j]));
        eprintln!(
            "joint {}: MSE over the last second {mse_last:e} (undisturbed {undisturbed:e}, x{:.2}), under its controller {controlled} of 400 ticks",
            j + 1,
            mse_last / undisturbed
        );
        assert!(controlled >= 396, "joint {} not under its controller at the end", j + 1);
        // Measured over sixteen runs, 2026-12-19: joint 1 1.1e-7 to 1.3e-6
        // (x24 to x259 the undisturbed run's same ticks: 2 s after the last
        // of 50 warm restarts it has not re-converged), joint 2 4.4e-8 to
        // 2.3e-6 (the spread is the kills' random timing); twice the worst
        // bounds each (the published figures it was held to were 8.3e-6
        // and 1.5e-3).
        let bound = [2.65e-6, 4.5e-6][j];
        assert!(
            mse_last <= bound,
            "joint {} not tracking at the end: MSE {mse_last:e} above {bound:e} ({undisturbed:e} undisturbed)",
            j + 1
        );
    }
    let r = json(&e.out, "results.json");
    assert_eq!(r[0]["restarts"].as_u64().unwrap() + r[1]["restarts"].as_u64().unwrap(), 50);
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn ctl_names_a_missing_mesh_and_refuses_to_kill_a_joint_that_does_not_exist() {
    let _slot = realtime_slot();
    let (ok, out) = ctl("no-such-mesh-here", &["status"]);
    assert!(!ok && out.contains("no mesh named"), "{out}");
    let mut run = MeshRun::start(
        "launch/two_dof.toml",
        "ctlerr",
        &["--clock", "realtime", "--duration", "30"],
        Duration::from_secs(60),
    );
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    let (ok, out) = ctl(&mesh, &["kill", "7"]);
    assert!(!ok && out.contains("no joint 7"), "{out}");
    let (ok, out) = ctl(&mesh, &["restart", "1"]);
    assert!(ok && out.contains("joint 1 restarted"), "{out}");
    let (ok, _) = ctl(&mesh, &["stop"]);
    assert!(ok);
    let e = run.wait();
    assert!(e.success, "{}", e.stderr);
    assert_eq!(json(&e.out, "results.json")[0]["restarts"].as_u64(), Some(1));
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn sigint_or_sigterm_to_the_launcher_ends_every_process_and_leaves_nothing() {
    let _slot = realtime_slot();
    for sig in [libc::SIGINT, libc::SIGTERM] {
        let mut run = MeshRun::start(
            "launch/pa10_dnbc.toml",
            "signal",
            &["--clock", "realtime", "--duration", "60"],
            Duration::from_secs(60),
        );
        let procs = run.processes();
        run.wait_line("running:");
        std::thread::sleep(Duration::from_millis(500));
        let mesh = run.mesh.clone();
        // SAFETY: signalling the launcher this test started.
        unsafe { libc::kill(run.pid() as libc::pid_t, sig) };
        let e = run.wait();
        assert!(!e.success && e.stderr.contains("interrupted"), "signal {sig}: {}", e.stderr);
        for (name, pid) in &procs {
            assert!(!alive(*pid), "signal {sig}: {name} (pid {pid}) outlived the launcher");
        }
        assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "signal {sig}: files left");
        assert!(!ipc_types::mesh::config_path(&mesh).exists(), "signal {sig}: config file left");
        let r = json(&e.out, "results.json");
        assert_eq!(r.as_array().unwrap().len(), 7, "partial results are written");
        let _ = std::fs::remove_dir_all(&e.out);
    }
}

#[test]
fn with_the_futex_wakeup_a_controller_killed_asleep_or_while_the_gateway_waits_for_it_falls_back_within_a_tick() {
    let _slot = realtime_slot();
    let period = 0.0025;
    let launch = launch_edit("launch/two_dof.toml", "futex-kill", &[("[run]\n", "[run]\nwakeup = \"futex\"\n")], "");
    let mut run = MeshRun::start(
        launch.to_str().unwrap(),
        "futex-kill",
        &["--clock", "realtime", "--duration", "8"],
        Duration::from_secs(40),
    );
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    // 1. Killed asleep: a controller spends nearly all of a 2.5 ms period in
    //    its wait on the tick word (its step takes about a microsecond).
    std::thread::sleep(Duration::from_secs(2));
    let (ok, said) = ctl(&mesh, &["kill", "2"]);
    assert!(ok, "{said}");
    // 2. Stopped, then killed while stopped: every tick of the stop, the
    //    gateway waits for joint 2's command on the answer count, which the
    //    stopped (then dead) process never touches again.
    std::thread::sleep(Duration::from_secs(2));
    let (ok, status) = ctl(&mesh, &["status"]);
    assert!(ok, "{status}");
    let pid = status_pids(&status)[3];
    assert!(alive(pid), "joint 2 restarted: {status}");
    support::signal(pid, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    support::signal(pid, libc::SIGKILL);
    let e = run.wait();
    assert!(e.success, "run failed\nstdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let r = json(&e.out, "results.json");
    let run_json = json(&e.out, "run.json");
    assert_eq!(run_json["ticks_received"].as_u64(), Some(3200), "every tick ran: {run_json}");
    assert_eq!(run_json["lost_samples"].as_u64(), Some(0));
    let s = series(&e.out, 2);
    let kill = event_time(&e.out, "ctl: joint 2", 0.0).expect("the kill is logged");
    let first = s.t.iter().zip(&s.mode[1]).find(|(t, m)| **t >= kill - 0.01 && **m != 0).map(|(t, _)| *t);
    let first = first.expect("a fallback tick after the kill");
    assert!(first - kill <= 2.0 * period + 1e-9, "fallback engaged {} s after the kill", first - kill);
    // The stop: a run of fallback ticks of at least most of its 0.3 s, while
    // joint 1 stayed with its controller (the gateway never waited for
    // joint 2 past the tick's deadline).
    let longest = longest_run(s.mode[1].iter().map(|&m| m != 0));
    let stop_ticks = longest.len();
    assert!(stop_ticks as f64 * period >= 0.25, "joint 2 under its fallback for {} ticks", stop_ticks);
    let joint1_controlled = s.mode[0][longest].iter().filter(|&&m| m == 0).count();
    assert!(
        joint1_controlled as f64 >= 0.95 * stop_ticks as f64,
        "joint 1 controlled in {joint1_controlled} of {stop_ticks} ticks while joint 2 was stopped"
    );
    assert_eq!(r[1]["restarts"].as_u64(), Some(2), "two deaths, two restarts");
    assert!(event_time(&e.out, "joint 2: control handed back", kill).is_some(), "control came back");
    // The gateway never waited past a tick's deadline for the stopped (then
    // dead) controller. Every tick of the stop waited to its deadline; a
    // gateway that then waited on for joint 2 would end those waits a stop's
    // 300 ms late, or a period late each. Measured here: the median wait ends
    // ~0.1 ms past the deadline (the timer's wake-up), and the worst ~15 ms:
    // a dying process's exit runs on the control CPU unpreempted on this
    // kernel (docs/performance.md), delaying the gateway's wake-up, not its wait.
    let waits = &run_json["waits_to_deadline"];
    eprintln!("waits to the deadline: {waits}");
    let ticks = waits["ticks"].as_u64().unwrap_or(0);
    assert!(ticks >= 100, "the stop's ticks waited to their deadline: {waits}");
    let us = |q: &str| waits["past_deadline_us"][q].as_f64().expect("how long past the deadline the waits ended");
    let period_us = period * 1e6;
    assert!(
        us("p50") < period_us / 5.0,
        "the median wait ended {} µs past its deadline ({period_us} µs a period)",
        us("p50")
    );
    assert!(us("max") < 0.1e6, "a wait ended {} µs past its deadline: it waited for the stopped controller", us("max"));
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn in_lockstep_a_controller_killed_between_its_command_and_its_count_costs_the_mesh_at_most_a_period() {
    // Joint 2's controller aborts right after publishing its command of tick
    // 1000, before counting it in (a test hook: docs/supervision.md). The
    // count stays short; the gateway must find the command at its
    // once-a-period look, not at the watchdog or when the restarted
    // controller (0.5 s of back-off later) answers.
    let _slot = realtime_slot();
    let launch = launch_variant(
        "launch/two_dof.toml",
        "die-after-publish",
        "[supervise]\njoints = { policy = \"on-failure\", backoff = 0.5 }",
    );
    let marker = std::env::temp_dir().join(unique_mesh("die-marker"));
    let hook = format!("NEUROMESH_FAULT_JOINT_DIE_AFTER_PUBLISH=2@1000@{}", marker.display());
    let mesh = unique_mesh("die");
    let run = MeshRun::start_prefixed(
        &["env", &hook],
        launch.to_str().unwrap(),
        &mesh,
        &["--clock", "lockstep", "--duration", "5"],
        Duration::from_secs(120),
    );
    let e = run.wait();
    assert!(e.success, "run failed\nstdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert!(marker.exists(), "the hook fired");
    let _ = std::fs::remove_file(&marker);
    assert_eq!(json(&e.out, "results.json")[1]["restarts"].as_u64(), Some(1), "one death, one restart");
    let run_json = json(&e.out, "run.json");
    assert_eq!(run_json["ticks_received"].as_u64(), Some(2000), "{run_json}");
    let looks = &run_json["found_by_timed_look"];
    eprintln!("found by the once-a-period look: {looks}");
    assert_eq!(looks["ticks"].as_u64(), Some(1), "tick 1000's commands found by the look: {run_json}");
    // A period is 2,500 µs: found at the first look after it (a noisy
    // machine may add to it); waiting for the restart would be over 500,000.
    let rtt = looks["longest_round_trip_us"].as_f64().unwrap();
    assert!(rtt < 200_000.0, "tick 1000 waited {rtt} µs for a command that was there");
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let _ = std::fs::remove_dir_all(&e.out);
}

/// The CPUs a process may run on (`Cpus_allowed_list` of /proc/PID/status).
fn cpus_of(pid: u32) -> Vec<usize> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let list = status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).expect("Cpus_allowed_list").trim();
    list.split(',')
        .flat_map(|r| match r.split_once('-') {
            Some((a, b)) => (a.parse::<usize>().unwrap()..=b.parse().unwrap()).collect::<Vec<_>>(),
            None => vec![r.parse().unwrap()],
        })
        .collect()
}

#[test]
fn by_default_the_control_processes_share_one_cpu_and_the_rest_run_beside_it_also_after_a_restart() {
    let _slot = realtime_slot();
    let allowed = cpus_of(std::process::id());
    let mut run = MeshRun::start(
        "launch/two_dof.toml",
        "placement",
        &["--clock", "realtime", "--duration", "4"],
        Duration::from_secs(40),
    );
    let placement = run.wait_line("placement:");
    let procs = run.processes();
    run.wait_line("running:");
    let (control, beside) = match allowed.as_slice() {
        [.., last] if allowed.len() > 1 => (vec![*last], allowed[..allowed.len() - 1].to_vec()),
        _ => (allowed.clone(), allowed.clone()),
    };
    let pid_of = |name: &str| procs.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("no {name}: {procs:?}")).1;
    for name in ["gateway", "joint 1", "joint 2"] {
        assert_eq!(cpus_of(pid_of(name)), control, "{name} ({placement})");
    }
    assert_eq!(cpus_of(run.pid()), beside, "the launcher ({placement})");
    assert_eq!(cpus_of(pid_of("reference")), beside, "the reference generator ({placement})");
    // A restarted controller goes back to the control CPU.
    let mesh = run.mesh.clone();
    let (ok, said) = ctl(&mesh, &["restart", "2"]);
    assert!(ok, "{said}");
    std::thread::sleep(Duration::from_millis(1500));
    let (ok, status) = ctl(&mesh, &["status"]);
    assert!(ok, "{status}");
    let joint2 = status_pids(&status)[3];
    assert_ne!(joint2, pid_of("joint 2"), "joint 2 restarted: {status}");
    assert_eq!(cpus_of(joint2), control, "the restarted joint 2");
    let e = run.wait();
    assert!(e.success, "run failed\nstdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let _ = std::fs::remove_dir_all(&e.out);
}

/// When the last rejoin path of a running mesh's events.log ends, s of plant time (0 if none).
fn rejoins_end(out: &std::path::Path) -> f64 {
    let log = std::fs::read_to_string(out.join("events.log")).unwrap_or_default();
    log.lines()
        .filter_map(|l| {
            let t: f64 = l.strip_prefix("t =")?.split(" s").next()?.trim().parse().ok()?;
            let over: f64 = l.split("rejoins its reference over ").nth(1)?.split(" s").next()?.parse().ok()?;
            Some(t + over)
        })
        .fold(0.0, f64::max)
}

/// The peak speed of `q` over ticks `from..to` of a series at `period`.
fn peak_speed(q: &[f64], from: usize, to: usize, period: f64) -> f64 {
    q[from..to.min(q.len())].windows(2).map(|w| ((w[1] - w[0]) / period).abs()).fold(0.0, f64::max)
}

#[test]
fn a_controller_stopped_two_seconds_rejoins_its_moving_reference_along_a_path_not_by_chasing_it() {
    let _slot = realtime_slot();
    let period = 0.0025;
    let mut run = MeshRun::start(
        "launch/two_dof.toml",
        "rejoin",
        &["--clock", "realtime", "--duration", "12"],
        Duration::from_secs(60),
    );
    run.wait_line("running:");
    let mesh = run.mesh.clone();
    std::thread::sleep(Duration::from_secs(2));
    let (ok, status) = ctl(&mesh, &["status"]);
    assert!(ok, "{status}");
    let pid = status_pids(&status)[3];
    support::signal(pid, libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(2));
    support::signal(pid, libc::SIGCONT);
    let e = run.wait();
    assert!(e.success, "run failed\nstdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");
    let s = series(&e.out, 2);
    let away = longest_run(s.mode[1].iter().map(|&m| m != 0));
    assert!(away.len() as f64 * period >= 1.5, "joint 2 on its fallback for only {} ticks", away.len());
    let back = away.end;
    let second = (1.0 / period) as usize;
    let gap = s.err[1][back];
    let (joint, reference) =
        (peak_speed(&s.q[1], back, back + second, period), peak_speed(&s.qd[1], back, back + second, period));
    println!(
        "joint 2 back at t = {:.3} s, {gap:+.3} rad from its reference; over the next second its peak speed {joint:.2} \
         rad/s, the reference's {reference:.2} rad/s",
        s.t[back]
    );
    assert!(gap.abs() > 0.5, "the reference moved on while joint 2 was away: the gap {gap} rad tests nothing");
    assert!(
        joint <= 1.5 * reference,
        "joint 2 rejoined at {joint:.2} rad/s, above 1.5x the reference's {reference:.2}"
    );
    // The path ends on the reference: the last second tracks it.
    let last = s.err[1][s.t.len() - second..].iter().fold(0.0f64, |m, e| m.max(e.abs()));
    assert!(last < 0.05, "joint 2 still {last} rad off its reference in the run's last second");
    let log = std::fs::read_to_string(e.out.join("events.log")).unwrap();
    assert!(log.contains("joint 2: back under its controller: rejoins its reference over"), "{log}");
    let _ = std::fs::remove_dir_all(&e.out);
}
