//! A mesh across hosts (issue 14, docs/distributed.md): joint 2's controller
//! on host b, the rest on host a, joined over Zenoh by the two hosts'
//! bridges, on one machine over loopback.
//!
//! An integration test of the `nm-bridge` package (so cargo builds the
//! bridge); it starts `neuromesh`, built beside it by `cargo test --workspace`.

mod support;

use std::time::Duration;

use nm_testkit::netns::Netns;
use support::*;

/// A TCP port nobody listens on now (the hosts' endpoints of one test).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// launch/two_dof_remote.toml on a free loopback port, with `extra` appended.
fn loopback_launch(tag: &str, extra: &str) -> std::path::PathBuf {
    let port = free_port().to_string();
    launch_edit("launch/two_dof_remote.toml", tag, &[("7447", &port)], extra)
}

/// The two hosts' mesh files, removed whatever happens.
struct HostMeshes(String);

impl Drop for HostMeshes {
    fn drop(&mut self) {
        for h in ["a", "b"] {
            ipc_types::mesh::remove_mesh_files(&format!("{}-{h}", self.0));
        }
    }
}

/// Both hosts of one mesh across hosts, each in its namespace if `ns` is
/// given: host b first (it waits for host a; either order works), then host
/// a, both with `extra`. Returns (a, b), and the mesh's files guard.
fn start_two_hosts(
    ns: Option<&Netns>,
    launch: &str,
    tag: &str,
    extra: &[&str],
    timeout: Duration,
) -> (MeshRun, MeshRun, HostMeshes) {
    start_two_hosts_b_with(ns, &[], launch, tag, extra, timeout)
}

/// [`start_two_hosts`], host b's launcher started through `b_prefix` too
/// (e.g. `env VAR=VALUE`: a test hook for its processes).
fn start_two_hosts_b_with(
    ns: Option<&Netns>,
    b_prefix: &[&str],
    launch: &str,
    tag: &str,
    extra: &[&str],
    timeout: Duration,
) -> (MeshRun, MeshRun, HostMeshes) {
    let mesh = unique_mesh(tag).chars().take(36).collect::<String>();
    let files = HostMeshes(mesh.clone());
    let prefix = |host| ns.map_or(Vec::new(), |n| n.exec(host).to_vec());
    let with_b: Vec<&str> = ["--host", "b"].iter().chain(extra).copied().collect();
    let b_prefix: Vec<&str> = prefix("b").into_iter().chain(b_prefix.iter().copied()).collect();
    let mut b = MeshRun::start_prefixed(&b_prefix, launch, &mesh, &with_b, timeout);
    b.wait_line("processes:");
    let a = MeshRun::start_prefixed(&prefix("a"), launch, &mesh, extra, timeout);
    (a, b, files)
}

#[test]
fn two_hosts_on_loopback_compute_in_lockstep_exactly_what_one_host_does() {
    // One mesh across hosts at a time (each is two meshes on a 2-core machine).
    let _slot = realtime_slot();
    let launch = loopback_launch("remote", "");
    let launch = launch.to_str().unwrap();
    let (a, b, files) = start_two_hosts(None, launch, "rm", &["--clock", "lockstep"], Duration::from_secs(240));
    let mesh = files.0.clone();
    let ea = a.wait();
    assert!(ea.success, "host a failed\nstdout:\n{}\nstderr:\n{}", ea.stdout, ea.stderr);
    let eb = b.wait();
    assert!(eb.success, "host b failed\nstdout:\n{}\nstderr:\n{}", eb.stdout, eb.stderr);
    let one = std::env::temp_dir().join(unique_mesh("one-host"));
    sim("launch/two_dof.toml", &one);
    let read = |d: &std::path::Path| std::fs::read_to_string(d.join("timeseries.csv")).unwrap();
    assert!(read(&ea.out) == read(&one), "the two-host lockstep run differs from one host's (sim)");
    let part = json(&eb.out, "host.json");
    assert_eq!(part["host"], "b", "{part}");
    assert_eq!(part["joints"][0]["joint"], 2, "{part}");
    for h in ["a", "b"] {
        assert_eq!(ipc_types::mesh::count_mesh_files(&format!("{mesh}-{h}")), 0, "host {h} left shared-memory files");
    }
    for d in [&ea.out, &eb.out, &one] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// Both hosts of `launch` in their namespaces; both must succeed.
fn run_two_hosts(ns: &Netns, launch: &str, extra: &[&str]) -> (Ended, Ended, String) {
    let (a, b, files) = start_two_hosts(Some(ns), launch, "ns", extra, Duration::from_secs(240));
    let mesh = files.0.clone();
    let ea = a.wait();
    assert!(ea.success, "host a failed\nstdout:\n{}\nstderr:\n{}", ea.stdout, ea.stderr);
    let eb = b.wait();
    assert!(eb.success, "host b failed\nstdout:\n{}\nstderr:\n{}", eb.stdout, eb.stderr);
    (ea, eb, mesh)
}

/// What a realtime run of the 2-DOF arm across two hosts (`a`: the gateway's,
/// `b`: joint 2's, `ticks` long) must show, whatever deadlines a busy machine
/// made it miss: every tick ran; every command joint 2's controller published
/// on host b arrived on host a (late or not: a miss is a late command, never
/// a lost one); and up to the first tick on which any joint missed, its
/// timeseries.csv is one host's lockstep run (`neuromesh sim`), line for line.
/// Err says which failed; Ok what was seen.
fn realtime_check(a: &Ended, b: &Ended, ticks: u64) -> Result<String, String> {
    let run = json(&a.out, "run.json");
    if run["ticks_received"].as_u64() != Some(ticks) {
        return Err(format!("{} of {ticks} ticks ran: {run}", run["ticks_received"]));
    }
    let sent =
        json(&b.out, "host.json")["commands_out"]["2"].as_u64().ok_or("host.json has no commands_out of joint 2")?;
    let arrived = run["remote_commands_in"]["2"].as_u64().ok_or("run.json has no remote_commands_in of joint 2")?;
    if sent != arrived || sent < ticks / 2 {
        return Err(format!(
            "joint 2's controller published {sent} commands on host b, {arrived} arrived on host a (lost {})",
            sent.saturating_sub(arrived)
        ));
    }
    let s = series(&a.out, 2);
    let first_miss = (0..s.t.len()).find(|&k| s.mode.iter().any(|m| m[k] != 0)).unwrap_or(s.t.len());
    let twin = std::env::temp_dir().join(unique_mesh("rt-twin"));
    sim_with("launch/two_dof.toml", &twin, &["--duration", &format!("{}", ticks as f64 * 0.0025)]);
    let read = |d: &std::path::Path| std::fs::read_to_string(d.join("timeseries.csv")).unwrap();
    let (got, want) = (read(&a.out), read(&twin));
    let _ = std::fs::remove_dir_all(&twin);
    // Line 0 is the header; line k + 1 is tick k.
    let differs = got.lines().zip(want.lines()).take(first_miss + 1).position(|(g, w)| g != w);
    if let Some(line) = differs {
        return Err(format!(
            "tick {} differs from one host's lockstep run before any miss (first miss at tick {first_miss})",
            line as i64 - 1
        ));
    }
    let results = json(&a.out, "results.json");
    let misses: Vec<u64> = (0..2).map(|j| results[j]["deadline_misses"].as_u64().unwrap_or(0)).collect();
    Ok(format!("{sent} commands of joint 2 sent and arrived; misses {misses:?}; one host's run up to tick {first_miss} of {ticks}"))
}

/// The longest run of ticks joint `j` (0-based) spent off its controller, s.
fn longest_fallback(s: &Series, j: usize, period: f64) -> f64 {
    longest_run(s.mode[j].iter().map(|&m| m != 0)).len() as f64 * period
}

#[test]
fn two_hosts_in_network_namespaces_match_one_host_and_ride_out_a_200_ms_link_cut() {
    let test = "two_hosts_in_network_namespaces_match_one_host_and_ride_out_a_200_ms_link_cut";
    if opted_out("netns", test) {
        return;
    }
    let ns = Netns::create(0).unwrap_or_else(|why| {
        cannot_run(
            "netns",
            test,
            &format!("two network namespaces joined by a veth pair need root and iproute2: {why}"),
        )
    });
    let endpoint = format!("{}:{}", ns.addr_a, free_port());
    let launch = launch_edit("launch/two_dof_remote.toml", "ns", &[("127.0.0.1:7447", &endpoint)], "");
    let launch = launch.to_str().unwrap();
    let period = 0.0025;
    let _slot = realtime_slot();
    // 1. Lockstep across the veth pair: what one host computes, byte for byte.
    let (ea, eb, _) = run_two_hosts(&ns, launch, &["--clock", "lockstep", "--duration", "5"]);
    assert_eq!(json(&eb.out, "host.json")["completed"], true);
    let one = std::env::temp_dir().join(unique_mesh("ns-one"));
    sim_with("launch/two_dof.toml", &one, &["--duration", "5"]);
    let read = |d: &std::path::Path| std::fs::read_to_string(d.join("timeseries.csv")).unwrap();
    assert!(read(&ea.out) == read(&one), "lockstep over the veth pair differs from one host's");
    for d in [&ea.out, &eb.out, &one] {
        let _ = std::fs::remove_dir_all(d);
    }
    // 2. Realtime: every command crosses, and up to the first tick any joint
    //    missed its deadline the run is one host's, tick for tick (figures a
    //    noisy machine's misses cannot move; docs/distributed.md).
    let (ra, rb, _) = run_two_hosts(&ns, launch, &["--clock", "realtime", "--duration", "4"]);
    let said = realtime_check(&ra, &rb, 1600).unwrap_or_else(|e| panic!("realtime across the veth pair: {e}"));
    eprintln!("realtime across the veth pair: {said}");
    let rtt = &json(&ra.out, "run.json")["remote_round_trip_us"]["2"];
    assert!(rtt["samples"].as_u64().unwrap_or(0) > 1000, "joint 2's round trip through the bridges is measured: {rtt}");
    // 3. Realtime with the link cut for 200 ms: joint 2 on its fallback, back
    //    under its controller within 500 ms of the link's return, the run whole.
    let rt = ["--clock", "realtime", "--duration", "6"];
    let (mut a, b, _files) = start_two_hosts(Some(&ns), launch, "cut", &rt, Duration::from_secs(120));
    a.wait_line("running:");
    std::thread::sleep(Duration::from_secs(2));
    ns.link(false).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    ns.link(true).unwrap();
    let (ea, eb) = (a.wait(), b.wait());
    assert!(ea.success, "host a failed\nstdout:\n{}\nstderr:\n{}", ea.stdout, ea.stderr);
    assert!(eb.success, "host b failed\nstdout:\n{}\nstderr:\n{}", eb.stdout, eb.stderr);
    let run = json(&ea.out, "run.json");
    assert_eq!(run["ticks_received"].as_u64(), Some(2400), "the run completed: {run}");
    let s = series(&ea.out, 2);
    // The cut: joint 2's longest run of missed ticks (a busy machine misses a
    // few in a row, never 40), under its fallback throughout. It lasts the
    // cut, and as long again as TCP takes to resend what the cut dropped:
    // its retransmission timer starts at 200 ms and doubles, so up to three
    // resends, 1.4 s, after the cut (measured 0.205-0.21 s in 20 runs, and
    // 1.25 s once, in the cold run of 2026-12-19).
    let cut_ticks = longest_run(s.miss[1].iter().map(|&m| m != 0));
    let (from, to) = (cut_ticks.start, cut_ticks.end);
    let cut = (to - from) as f64 * period;
    assert!((0.1..=1.6).contains(&cut), "around the 200 ms cut joint 2 missed {cut} s in a row");
    assert!(s.mode[1][from..to].iter().all(|&m| m != 0), "joint 2 on its fallback throughout the cut");
    // Back under its controller at the first chance the hand-back rule gives
    // after the link's return — whatever deadlines the busy machine misses
    // after it: run.handback_ticks (3) on-time commands in a row, then the
    // torque slews to the controller's by at most 10 % of the limit a tick
    // (at most 20 ticks). So by W = 23 ticks after the first tick from which
    // W commands in a row were on time.
    const W: usize = 23;
    let chance = (to..s.t.len() - W).find(|&k| s.miss[1][k..k + W].iter().all(|&m| m == 0));
    let chance = chance.expect("on-time commands of joint 2 after the cut");
    let back = (to..s.t.len()).find(|&k| s.mode[1][k] == 0).expect("joint 2 back under its controller");
    let off = longest_fallback(&s, 1, period);
    eprintln!(
        "200 ms link cut: joint 2 missed {cut:.4} s in a row, back {:.4} s after the link returned (first chance {:.4} s); longest off its controller {off:.4} s; round trip through the bridges {rtt}",
        (back - to) as f64 * period,
        (chance - to) as f64 * period
    );
    assert!(back <= chance + W, "joint 2 back at tick {back}, though from tick {chance} its commands were on time");
    assert!(longest_fallback(&s, 0, period) <= 4.0 * period, "joint 1, on host a, kept its controller");
    let log = std::fs::read_to_string(ea.out.join("events.log")).unwrap();
    assert!(log.contains("joint 2: fallback engaged") && log.contains("joint 2: control handed back"), "{log}");
    for d in [&ea.out, &eb.out, &ra.out, &rb.out] {
        let _ = std::fs::remove_dir_all(d);
    }
    // 4. The link cut for 2 s while the reference moves on: the remote
    //    controller, back, rejoins its reference along a path from where
    //    its joint is (docs/supervision.md, "Rejoin"), not by chasing the
    //    gap: over the second after the hand-back, no faster than 1.5x the
    //    reference's own peak speed over that second.
    let rt = ["--clock", "realtime", "--duration", "10"];
    let (mut a, b, _files) = start_two_hosts(Some(&ns), launch, "cut2", &rt, Duration::from_secs(120));
    a.wait_line("running:");
    std::thread::sleep(Duration::from_secs(2));
    ns.link(false).unwrap();
    std::thread::sleep(Duration::from_secs(2));
    ns.link(true).unwrap();
    let (ea, eb) = (a.wait(), b.wait());
    assert!(ea.success, "host a failed\nstdout:\n{}\nstderr:\n{}", ea.stdout, ea.stderr);
    assert!(eb.success, "host b failed\nstdout:\n{}\nstderr:\n{}", eb.stdout, eb.stderr);
    let s = series(&ea.out, 2);
    let away = longest_run(s.mode[1].iter().map(|&m| m != 0));
    assert!(
        away.len() as f64 * period >= 1.5,
        "joint 2 off its controller for only {} ticks of the 2 s cut",
        away.len()
    );
    let (back, second) = (away.end, (1.0 / period) as usize);
    assert!(back + second < s.t.len(), "joint 2 came back at tick {back}, too late to watch a second of it");
    let peak =
        |q: &[f64]| q[back..back + second].windows(2).map(|w| ((w[1] - w[0]) / period).abs()).fold(0.0, f64::max);
    let (joint, reference, gap) = (peak(&s.q[1]), peak(&s.qd[1]), s.err[1][back]);
    eprintln!(
        "2 s link cut: joint 2 off its controller {:.3} s, back {gap:+.3} rad from its reference; over the next second \
         its peak speed {joint:.2} rad/s, the reference's {reference:.2} rad/s",
        away.len() as f64 * period
    );
    assert!(gap.abs() > 0.3, "the reference moved on while joint 2 was away: a gap of {gap} rad tests nothing");
    assert!(
        joint <= 1.5 * reference,
        "joint 2 rejoined at {joint:.2} rad/s, above 1.5x the reference's {reference:.2}"
    );
    let logs = [&ea.out, &eb.out].map(|d| std::fs::read_to_string(d.join("events.log")).unwrap_or_default());
    assert!(logs.iter().any(|l| l.contains("rejoins its reference over")), "no rejoin event: {logs:?}");
    for d in [&ea.out, &eb.out] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_bridge_that_drops_every_tenth_command_fails_the_realtime_check() {
    let _slot = realtime_slot();
    let launch = loopback_launch("remote-lossy", "");
    let launch = launch.to_str().unwrap();
    let rt = ["--clock", "realtime", "--duration", "2"];
    let lossy = ["env", "NEUROMESH_FAULT_BRIDGE_DROP_EVERY=10"];
    let (a, b, _files) = start_two_hosts_b_with(None, &lossy, launch, "lossy", &rt, Duration::from_secs(120));
    let (ea, eb) = (a.wait(), b.wait());
    assert!(ea.success, "host a failed\nstdout:\n{}\nstderr:\n{}", ea.stdout, ea.stderr);
    let verdict = realtime_check(&ea, &eb, 800);
    eprintln!("a bridge dropping every tenth command: {verdict:?}");
    let why = verdict.expect_err("the check passed a bridge that drops commands");
    assert!(why.contains("lost"), "{why}");
    for d in [&ea.out, &eb.out] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_remote_joint_is_shown_with_its_host_and_killed_and_restarted_by_its_hosts_launcher() {
    let _slot = realtime_slot();
    let launch = loopback_launch("remote-ctl", "");
    let launch = launch.to_str().unwrap();
    let rt = ["--clock", "realtime", "--duration", "6"];
    let (mut a, b, files) = start_two_hosts(None, launch, "rc", &rt, Duration::from_secs(120));
    let mesh = files.0.clone();
    a.wait_line("running:");
    std::thread::sleep(Duration::from_secs(1));
    let (on_a, on_b) = (format!("{mesh}-a"), format!("{mesh}-b"));
    let (ok, status) = ctl(&on_a, &["status"]);
    assert!(ok && status.contains("joint 1 @a") && status.contains("joint 2 @b"), "{status}");
    let (ok, said) = ctl(&on_a, &["kill", "2"]);
    assert!(!ok && said.contains("runs on host b") && said.contains(&on_b), "{said}");
    let (ok, said) = ctl(&on_b, &["kill", "2"]);
    assert!(ok, "{said}");
    let (ea, eb) = (a.wait(), b.wait());
    assert!(ea.success, "host a failed\nstdout:\n{}\nstderr:\n{}", ea.stdout, ea.stderr);
    assert!(eb.success, "host b failed\nstdout:\n{}\nstderr:\n{}", eb.stdout, eb.stderr);
    // Host b restarted it by its policy; host a saw the fallback, the start
    // (an event carried over the link) and the hand-back.
    assert_eq!(json(&eb.out, "host.json")["joints"][0]["restarts"], 1);
    let log = std::fs::read_to_string(ea.out.join("events.log")).unwrap();
    let after_kill = &log[log.find("joint 2: fallback engaged").expect("a fallback after the kill")..];
    assert!(
        after_kill.contains("joint 2: controller warm-started")
            || after_kill.contains("joint 2: controller started cold"),
        "{log}"
    );
    assert!(after_kill.contains("joint 2: control handed back"), "{log}");
    for d in [&ea.out, &eb.out] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_host_that_never_comes_back_ends_the_run_by_its_joints_restart_policy() {
    let _slot = realtime_slot();
    let policy = "[supervise]\njoints = { policy = \"on-failure\", limit = 3 }";
    let launch = loopback_launch("remote-gone", policy);
    let launch = launch.to_str().unwrap();
    let rt = ["--clock", "realtime", "--duration", "30"];
    let (mut a, b, _files) = start_two_hosts(None, launch, "rg", &rt, Duration::from_secs(60));
    a.wait_line("running:");
    std::thread::sleep(Duration::from_secs(1));
    // Host b dies: its launcher killed, its bridge and controller with it.
    let gone = std::time::Instant::now();
    drop(b);
    let ea = a.wait();
    let took = gone.elapsed().as_secs_f64();
    // Its policy (on-failure, limit 3, back-off 0.1 s doubling) gives a
    // failed controller 0.1 + 0.2 + 0.4 = 0.7 s.
    assert!(!ea.success, "the run must end, and not as a success:\n{}", ea.stdout);
    assert!(
        ea.stderr.contains("joint 2 on host b") && ea.stderr.contains("on-failure, limit 3"),
        "the end names the joint, its host and its policy:\n{}",
        ea.stderr
    );
    // Measured 0.7-0.8 s (the policy's 0.7 s and the lost link seen at once:
    // the bridge's liveliness token goes with its process); twice that bounds it.
    assert!((0.7..1.5).contains(&took), "ended {took:.2} s after host b went (its policy allows 0.7 s)");
    let log = std::fs::read_to_string(ea.out.join("events.log")).unwrap();
    assert!(log.contains("host b: link lost; joints 2 on their fallbacks"), "{log}");
    let _ = std::fs::remove_dir_all(&ea.out);
}

/// A move on a mesh across hosts: its revision reaches the remote joint
/// over the bridge in time (the bridge sends a revised window on again from
/// its tick), so joint 2, on host b, follows the new plan from its start
/// as joint 1 on the gateway's host does, a few ticks after the command.
#[test]
fn a_move_reaches_a_remote_joint_over_the_bridge_a_few_ticks_after_the_command() {
    let _slot = realtime_slot();
    let launch = loopback_launch("remote-move", "");
    let launch = launch.to_str().unwrap();
    let rt = ["--clock", "realtime", "--duration", "7"];
    let (mut a, b, files) = start_two_hosts(None, launch, "rm", &rt, Duration::from_secs(120));
    let mesh = files.0.clone();
    a.wait_line("running:");
    std::thread::sleep(Duration::from_secs(2));
    let on_a = format!("{mesh}-a");
    let (ok, said) = ctl(&on_a, &["move", "--to", "0.5,-0.3", "--duration", "1.5"]);
    assert!(ok, "{said}");
    let ticks: Vec<u64> = said.split("(tick ").skip(1).filter_map(|r| r.split(')').next()?.parse().ok()).collect();
    let (start, end, took) = (ticks[0] as usize, ticks[1] as usize, ticks[2]);
    eprintln!("{said}");
    let (ea, eb) = (a.wait(), b.wait());
    assert!(ea.success, "host a failed\nstdout:\n{}\nstderr:\n{}", ea.stdout, ea.stderr);
    assert!(eb.success, "host b failed\nstdout:\n{}\nstderr:\n{}", eb.stdout, eb.stderr);
    assert!(start as u64 + 1 - took <= ipc_types::mesh::REVISION_AHEAD + 2, "{said}");
    let log = std::fs::read_to_string(ea.out.join("events.log")).unwrap();
    assert!(!log.contains("no reference window"), "{log}");
    // Both joints on the new plan from its start: a remote joint left on the
    // old one would be tenths of a radian off the recorded reference. (A
    // cold run on a loaded machine missed deadlines over the bridge now and
    // then, a tick on the fallback each: 1.5e-3 rad at worst, all ticks.)
    let s = series(&ea.out, 2);
    for j in 0..2 {
        let worst = (start..end + 400).map(|k| s.err[j][k].abs()).fold(0.0, f64::max);
        let before = (start - 400..start).map(|k| s.err[j][k].abs()).fold(0.0, f64::max);
        eprintln!("joint {}: |q - qd| at most {worst:.2e} rad during the move, {before:.2e} before", j + 1);
        assert!(worst < 0.01, "joint {}: {worst} rad off the moved reference", j + 1);
    }
    for d in [&ea.out, &eb.out] {
        let _ = std::fs::remove_dir_all(d);
    }
}
