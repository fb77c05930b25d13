//! The PA10-7CE (7 joints) and the simulated ANAT (5 joints) as real
//! multi-process meshes, full 20 s in lockstep, both schemes: every joint
//! at or below the dissertation's figure for that robot, scheme and joint.

mod support;

use support::*;

fn robot_run(launch: &str, tag: &str, scheme: &str, joints: usize, ticks: u64) {
    let (e, _) = lockstep_run(launch, tag);
    let mut want = vec!["gateway".to_string(), "reference".to_string()];
    want.extend((1..=joints).map(|j| format!("joint {j}")));
    assert_eq!(process_names(&e), want, "one controller process per joint");
    check_complete_run(&e.out, &vec![scheme; joints], ticks);
    let _ = std::fs::remove_dir_all(&e.out);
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
    check_complete_run(&e.out, &["dnbc"; 7], 20_000);
    for d in [e.out, direct] {
        let _ = std::fs::remove_dir_all(d);
    }
}
