//! A mesh in the shared memory a container gives (issue 30): /dev/shm is
//! 64 MB by default under Docker. A mesh takes what its model
//! (`ipc_types::mesh::shm_footprint`) says and no more; it runs in a 64 MB
//! /dev/shm; and where /dev/shm is too small the launcher refuses before
//! anything starts, naming the size needed.
//!
//! The tmpfs tests mount a /dev/shm of their own in a private mount
//! namespace (`unshare -m`): root only (`NEUROMESH_TEST_SKIP=shm` opts out).

mod support;

use std::time::Duration;

use support::*;

#[test]
fn a_running_mesh_takes_no_more_shared_memory_than_its_model_says() {
    let _slot = realtime_slot();
    let mut run = MeshRun::start(
        "launch/pa10_dnbc.toml",
        "shm-size",
        &["--clock", "realtime", "--duration", "3"],
        Duration::from_secs(60),
    );
    run.wait_line("running:");
    std::thread::sleep(Duration::from_millis(500));
    let (size, held) = ipc_types::mesh::mesh_shm_bytes(&run.mesh);
    let model = ipc_types::mesh::shm_footprint(7);
    let e = run.wait();
    assert!(e.success, "run failed\nstdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    let mb = |b: u64| b as f64 / (1 << 20) as f64;
    eprintln!("PA10 mesh: files {:.1} MB, memory held {:.1} MB; model {:.1} MB", mb(size), mb(held), mb(model));
    assert!(size <= model, "the mesh's files take {size} bytes, more than the model's {model}");
    assert!(
        model <= size + size / 2,
        "the model ({model} bytes) is over 1.5x the files' {size}: it refuses meshes that fit"
    );
    assert!(model < 48 << 20, "a 7-joint mesh needs {:.1} MB: no room in a 64 MB /dev/shm", mb(model));
    let _ = std::fs::remove_dir_all(&e.out);
}

/// `neuromesh run <launch> <args>` in a mount namespace of its own with a
/// `size` tmpfs as /dev/shm; None (after recording the skip) if opted out.
fn in_private_shm(test: &str, size: &str, launch: &str, tag: &str, args: &[&str]) -> Option<Ended> {
    if opted_out("shm", test) {
        return None;
    }
    let probe = std::process::Command::new("unshare")
        .args(["-m", "--propagation", "private", "sh", "-c", "mount -t tmpfs -o size=1m nm-probe /dev/shm"])
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(o) => cannot_run(
            "shm",
            test,
            &format!("a tmpfs in a private mount namespace needs root: {}", String::from_utf8_lossy(&o.stderr).trim()),
        ),
        Err(e) => cannot_run("shm", test, &format!("cannot run unshare (util-linux): {e}")),
    }
    let script = format!("mount -t tmpfs -o size={size} nm-shm /dev/shm && exec \"$0\" \"$@\"");
    let prefix = ["unshare", "-m", "--propagation", "private", "sh", "-c", &script];
    Some(MeshRun::start_prefixed(&prefix, launch, &unique_mesh(tag), args, Duration::from_secs(120)).wait())
}

#[test]
fn a_seven_joint_mesh_runs_in_a_64_mb_dev_shm() {
    let test = "a_seven_joint_mesh_runs_in_a_64_mb_dev_shm";
    let _slot = realtime_slot();
    let Some(e) =
        in_private_shm(test, "64m", "launch/pa10_dnbc.toml", "shm64", &["--clock", "lockstep", "--duration", "2"])
    else {
        return;
    };
    assert!(e.success, "run failed in a 64 MB /dev/shm\nstdout:\n{}\nstderr:\n{}", e.stdout, e.stderr);
    let run = json(&e.out, "run.json");
    assert_eq!(run["ticks_received"].as_u64(), Some(2000), "{run}");
    assert_eq!(run["lost_samples"].as_u64(), Some(0), "{run}");
    let _ = std::fs::remove_dir_all(&e.out);
}

#[test]
fn a_dev_shm_too_small_is_refused_before_anything_starts_naming_the_size_needed() {
    let test = "a_dev_shm_too_small_is_refused_before_anything_starts_naming_the_size_needed";
    let Some(e) =
        in_private_shm(test, "8m", "launch/pa10_dnbc.toml", "shm8", &["--clock", "lockstep", "--duration", "2"])
    else {
        return;
    };
    assert!(!e.success, "a mesh started in an 8 MB /dev/shm:\n{}", e.stdout);
    let need = ipc_types::mesh::shm_footprint(7) as f64 / (1 << 20) as f64;
    assert!(
        e.stderr.contains("/dev/shm has") && e.stderr.contains(&format!("needs about {need:.1} MB")),
        "the refusal names /dev/shm and the size needed ({need:.1} MB): {}",
        e.stderr
    );
    assert!(!e.stdout.contains("processes:"), "nothing may start: {}", e.stdout);
}
