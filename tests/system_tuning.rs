//! Live tuning on a running mesh (`neuromesh ctl set JOINT KEY VALUE`,
//! docs/tuning.md): a change in range is taken by the joint's controller at
//! a tick boundary and acknowledged with that tick, recorded in events.log;
//! one out of range, not finite, of a key the scheme does not have or of a
//! joint the mesh does not have is refused with the reason and changes
//! nothing; a restarted controller keeps the change; launch.resolved.toml
//! stays the launch file as given; nothing is left in shared memory.

mod support;

use std::time::{Duration, Instant};
use support::*;

fn status(mesh: &str) -> String {
    let (ok, status) = ctl(mesh, &["status"]);
    assert!(ok, "{status}");
    status
}

/// The plant's tick, from `ctl status`.
fn plant_tick(mesh: &str) -> u64 {
    status(mesh).lines().find_map(|l| l.strip_prefix("tick ")?.trim().parse().ok()).expect("a tick line")
}

/// Poll `ctl status` until `ready` holds for it (at most 20 s).
fn status_until(mesh: &str, ready: impl Fn(&str) -> bool) -> String {
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let s = status(mesh);
        if ready(&s) {
            return s;
        }
        assert!(Instant::now() < until, "status never got there:\n{s}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The "gains of joint J" line of a status, if any.
fn gains_line(status: &str, joint: u32) -> Option<String> {
    status.lines().find(|l| l.starts_with(&format!("gains of joint {joint} "))).map(str::to_string)
}

fn refused(mesh: &str, args: &[&str], reason: &str) {
    let (ok, said) = ctl(mesh, args);
    assert!(!ok, "ctl {args:?} was accepted: {said}");
    assert!(said.contains(reason), "ctl {args:?}: the refusal {said:?} does not say {reason:?}");
}

#[test]
fn a_gain_set_on_a_running_mesh_is_checked_taken_at_a_tick_recorded_and_kept_over_a_restart() {
    let _slot = realtime_slot();
    let mut run = MeshRun::start(
        "launch/two_dof.toml",
        "tune",
        &["--clock", "realtime", "--duration", "0"],
        Duration::from_secs(120),
    );
    let mesh = run.mesh.clone();
    run.wait_line("running:");

    // Taken: acknowledged with the tick it took effect from, at or after the
    // tick the plant was at when it was asked, and shown by status.
    let asked_at = plant_tick(&mesh);
    let (ok, said) = ctl(&mesh, &["set", "2", "k2", "0.3"]);
    assert!(ok, "set 2 k2 0.3 refused: {said}");
    let from: u64 = said
        .split("from tick ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no tick in {said:?}"));
    // Taken at the controller's next look for a change (every 16 steps) after
    // the launcher sent it on; the launcher's view of the plant lags by up to
    // the 16 ticks between its wake-ups: 32 ticks, and 8 for scheduling.
    let sent_on: u64 = said
        .split("sent on at tick ")
        .nth(1)
        .and_then(|r| r.trim().parse().ok())
        .unwrap_or_else(|| panic!("no sending tick in {said:?}"));
    eprintln!("asked at tick {asked_at} (ctl status), sent on at {sent_on}, taken from {from}");
    assert!(from >= asked_at && sent_on >= asked_at, "taken from tick {from}, asked at {asked_at}");
    assert!(from <= sent_on + 40, "taken from tick {from}, {} ticks after it was sent on at {sent_on}", from - sent_on);
    assert!(said.contains("joint 2: k2 = 0.3") && said.contains("was 0.5"), "{said}");
    let s = status(&mesh);
    assert_eq!(gains_line(&s, 2).as_deref(), Some("gains of joint 2 set by ctl: k2 = 0.3"), "{s}");
    assert_eq!(gains_line(&s, 1), None, "{s}");

    // Refused, with the reason, changing nothing.
    refused(&mesh, &["set", "1", "k1", "1.5"], "|k1| < 1");
    refused(
        &mesh,
        &["set", "1", "gain", "0.5"],
        "its gains are k1, k2, ekf1.q, ekf1.r, ekf1.eta, ekf2.q, ekf2.r, ekf2.eta",
    );
    refused(&mesh, &["set", "1", "kp", "10"], "has no gain \"kp\"");
    refused(&mesh, &["set", "2", "k2", "nan"], "not a finite number");
    refused(&mesh, &["set", "2", "ekf2.eta", "0"], "dnbc.ekf2");
    refused(&mesh, &["set", "3", "k1", "0.5"], "there is no joint 3");
    let s = status(&mesh);
    assert_eq!(gains_line(&s, 2).as_deref(), Some("gains of joint 2 set by ctl: k2 = 0.3"), "{s}");
    assert_eq!(gains_line(&s, 1), None, "a refused set changed joint 1: {s}");

    // A restarted controller is built with the change (and says so); status
    // shows it pending until it has.
    let (ok, said) = ctl(&mesh, &["restart", "2"]);
    assert!(ok, "{said}");
    let s = status_until(&mesh, |s| {
        let running = s.lines().any(|l| l.starts_with("joint 2 ") && l.contains(" running "));
        running && gains_line(s, 2).as_deref() == Some("gains of joint 2 set by ctl: k2 = 0.3")
    });
    assert!(s.lines().any(|l| l.starts_with("joint 2 ") && l.split_whitespace().nth(4) == Some("1")), "{s}");
    // And it takes a next change as the first one was.
    let (ok, said) = ctl(&mesh, &["set", "2", "ekf2.r", "0.02"]);
    assert!(ok, "{said}");
    let s = status(&mesh);
    assert_eq!(gains_line(&s, 2).as_deref(), Some("gains of joint 2 set by ctl: k2 = 0.3, ekf2.r = 0.02"), "{s}");

    let (ok, said) = ctl(&mesh, &["stop"]);
    assert!(ok, "{said}");
    let ended = run.wait();
    assert!(ended.success, "stdout:\n{}\nstderr:\n{}", ended.stdout, ended.stderr);
    assert_eq!(ipc_types::mesh::count_mesh_files(&mesh), 0, "the run left shared-memory files");

    let log = std::fs::read_to_string(ended.out.join("events.log")).unwrap();
    let has = |what: &str| log.lines().any(|l| l.contains(what));
    assert!(has(&format!("joint 2: k2 changed from 0.5 to 0.3 by ctl set, from tick {from}")), "{log}");
    assert!(has("joint 2: controller started with k2 = 0.3 (set by ctl; the launch file's is 0.5)"), "{log}");
    assert!(has("joint 2: ekf2.r changed from 0.01 to 0.02 by ctl set"), "{log}");
    assert!(has("ctl: set joint 1 k1 1.5 refused"), "{log}");
    assert!(!log.lines().any(|l| l.contains("joint 1: k1 changed") || l.contains("joint 1: controller started with")));
    // The resolved launch file is the launch file as given.
    let resolved = std::fs::read_to_string(ended.out.join("launch.resolved.toml")).unwrap();
    let launch: toml::Table = resolved.parse().unwrap();
    for j in 0..2 {
        assert_eq!(launch["joint"][j]["dnbc"]["k2"].as_float(), Some(0.5), "{resolved}");
        assert_eq!(launch["joint"][j]["dnbc"]["ekf2"]["r"].as_float(), Some(0.01), "{resolved}");
    }
    let _ = std::fs::remove_dir_all(&ended.out);
}
