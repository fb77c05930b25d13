//! A mesh across hosts (issue 14, docs/distributed.md): joint 2's controller
//! on host b, the rest on host a, joined over Zenoh by the two hosts'
//! bridges, on one machine over loopback.
//!
//! An integration test of the `nm-bridge` package (so cargo builds the
//! bridge); it starts `neuromesh`, built beside it by `cargo test --workspace`.

mod support;

use std::time::Duration;

use support::*;

/// A TCP port nobody listens on now (the hosts' endpoints of one test).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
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

#[test]
fn two_hosts_on_loopback_compute_in_lockstep_exactly_what_one_host_does() {
    let port = free_port().to_string();
    let launch = launch_edit("launch/two_dof_remote.toml", "remote", &[("7447", &port)], "");
    let launch = launch.to_str().unwrap();
    let mesh = unique_mesh("rm").chars().take(36).collect::<String>();
    let _files = HostMeshes(mesh.clone());
    // Host b first: it waits for host a (either order works).
    let mut b = MeshRun::start_named(launch, &mesh, &["--host", "b", "--clock", "lockstep"], Duration::from_secs(240));
    b.wait_line("processes:");
    let a = MeshRun::start_named(launch, &mesh, &["--clock", "lockstep"], Duration::from_secs(240));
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
