//! The bridge on the gateway's host: for every remote joint, its state and
//! reference windows out to its controller's host, its commands, readiness
//! and events back in.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::mesh::{tick_signal_path, REFERENCE_BUFFER};
use ipc_types::wire::Wire;
use ipc_types::{event_kind, process_kind, state_flags, JointCommand, JointState, Mesh, MeshEvent, ReferenceWindow};
use zenoh::Wait;

use crate::keys::Keys;
use crate::Args;

/// A Zenoh result as an anyhow one, saying what failed.
pub fn z<T>(r: zenoh::Result<T>, what: impl FnOnce() -> String) -> anyhow::Result<T> {
    r.map_err(|e| anyhow::anyhow!("{}: {e}", what()))
}

/// What the two threads share.
struct Shared {
    /// Bumped each time a remote host's bridge (re)appears: the outbound
    /// thread then sends it every window it holds (Zenoh keeps no history).
    hosts_seen: AtomicU64,
    /// The outbound thread has forwarded the last tick's states.
    last_tick_out: AtomicBool,
}

pub fn run(args: &Args, launch: &nm_config::Launch, session: &zenoh::Session, keys: &Keys) -> anyhow::Result<()> {
    let host = args.host.as_str();
    let remote: Vec<u32> =
        (0..launch.joint.len()).filter(|&j| launch.joint_host(j) != Some(host)).map(|j| j as u32 + 1).collect();
    let joints = launch.joint.len() as u32;
    let _alive = z(session.liveliness().declare_token(keys.host(host)).wait(), || "liveliness token".into())?;
    let shared = Arc::new(Shared { hosts_seen: AtomicU64::new(0), last_tick_out: AtomicBool::new(false) });
    let inbound = {
        let (session, shared, remote) = (session.clone(), shared.clone(), remote.clone());
        let (mesh, key, launch) = (args.mesh.clone(), args.key.clone(), launch.clone());
        std::thread::Builder::new()
            .name("bridge-in".into())
            .spawn(move || inbound(&mesh, &launch, &session, &Keys::new(&key), &remote, joints, &shared))
            .context("bridge: cannot start its inbound thread")?
    };
    let out = outbound(&args.mesh, session, keys, &remote, &shared);
    shared.last_tick_out.store(true, Ordering::SeqCst);
    let back = inbound.join().map_err(|_| anyhow::anyhow!("bridge: the inbound thread panicked"))?;
    out.and(back)
}

/// Gateway → remote controllers: each tick's state (woken by the tick signal
/// like a controller), and the reference windows as they come.
fn outbound(
    mesh_name: &str,
    session: &zenoh::Session,
    keys: &Keys,
    remote: &[u32],
    shared: &Shared,
) -> anyhow::Result<()> {
    let mesh = Mesh::join(mesh_name, "bridge-out")?;
    let path = tick_signal_path(mesh_name);
    let signal = nm_runtime::TickSignal::open(&path)
        .with_context(|| format!("bridge: cannot open the tick signal {} (the gateway makes it)", path.display()))?;
    let ctx = || "bridge: joint services".to_string();
    let mut states = Vec::new();
    let mut windows = Vec::new();
    let mut out_states = Vec::new();
    let mut out_windows = Vec::new();
    for &j in remote {
        states.push(mesh.joint_state(j)?.subscriber_builder().create().with_context(ctx)?);
        windows.push(mesh.joint_reference(j)?.subscriber_builder().create().with_context(ctx)?);
        out_states.push(z(session.declare_publisher(keys.state(j)).wait(), || keys.state(j))?);
        out_windows.push(z(session.declare_publisher(keys.reference(j)).wait(), || keys.reference(j))?);
    }
    // Every window sent so far, by tick: resent to a host whose bridge (re)appears.
    let mut ring: Vec<Vec<Option<ReferenceWindow>>> = vec![vec![None; REFERENCE_BUFFER]; remote.len()];
    let mut last: Vec<Option<u64>> = vec![None; remote.len()];
    let mut done = vec![false; remote.len()];
    let mut hosts_seen = 0;
    let mut seen = signal.sequence();
    let mut buf = [0u8; ipc_types::wire::MAX_LEN];
    while !nm_runtime::stop_requested() && !done.iter().all(|d| *d) {
        // Woken by the gateway's broadcast; at most 20 ms (windows at start-up).
        signal.wait_tick(seen, Duration::from_millis(20));
        seen = signal.sequence();
        for (i, sub) in states.iter().enumerate() {
            let Some(s) = sub.receive().context("bridge: state")?.map(|s| *s) else { continue };
            if last[i].is_some_and(|t| s.tick <= t) {
                continue;
            }
            last[i] = Some(s.tick);
            s.encode(&mut buf);
            z(out_states[i].put(&buf[..JointState::LEN]).wait(), || keys.state(remote[i]))?;
            done[i] |= s.flags & state_flags::LAST_TICK != 0;
        }
        let again = shared.hosts_seen.load(Ordering::SeqCst);
        let resend = again != hosts_seen;
        hosts_seen = again;
        for (i, sub) in windows.iter().enumerate() {
            if resend {
                for w in ring[i].iter().flatten() {
                    w.encode(&mut buf);
                    z(out_windows[i].put(&buf[..ReferenceWindow::LEN]).wait(), || keys.reference(remote[i]))?;
                }
            }
            while let Some(w) = sub.receive().context("bridge: reference")?.map(|w| *w) {
                ring[i][(w.tick % REFERENCE_BUFFER as u64) as usize] = Some(w);
                w.encode(&mut buf);
                z(out_windows[i].put(&buf[..ReferenceWindow::LEN]).wait(), || keys.reference(remote[i]))?;
            }
        }
    }
    Ok(())
}

/// Remote controllers → gateway: commands (published and counted in like a
/// local controller's), readiness (announced for the joint), events.
fn inbound(
    mesh_name: &str,
    launch: &nm_config::Launch,
    session: &zenoh::Session,
    keys: &Keys,
    remote: &[u32],
    joints: u32,
    shared: &Shared,
) -> anyhow::Result<()> {
    let mesh = Mesh::join(mesh_name, "bridge-in")?;
    let path = tick_signal_path(mesh_name);
    let signal = nm_runtime::TickSignal::open(&path)
        .with_context(|| format!("bridge: cannot open the tick signal {}", path.display()))?;
    let ctx = || "bridge: joint services".to_string();
    let mut commands = Vec::new();
    for &j in remote {
        commands.push(mesh.joint_command(j)?.publisher_builder().create().with_context(ctx)?);
    }
    let events = mesh.events()?.publisher_builder().create().with_context(ctx)?;
    let from = z(session.declare_subscriber(keys.commands()).wait(), || keys.commands())?;
    let readiness =
        z(session.liveliness().declare_subscriber(keys.readiness()).history(true).wait(), || keys.readiness())?;
    let hosts = z(session.liveliness().declare_subscriber(keys.hosts()).history(true).wait(), || keys.hosts())?;
    let remote_events = z(session.declare_subscriber(keys.all_events()).wait(), || keys.all_events())?;
    let mut announced: Vec<Option<ipc_types::mesh::Announcement>> = (0..remote.len()).map(|_| None).collect();
    let index = |j: u32| remote.iter().position(|&r| r == j);
    let mut ended: Option<Instant> = None;
    while !nm_runtime::stop_requested() {
        if shared.last_tick_out.load(Ordering::SeqCst) {
            // The last tick went out: its commands come within the gateway's
            // deadline (or watchdog); then nothing more is carried.
            let t = *ended.get_or_insert_with(Instant::now);
            if t.elapsed() > Duration::from_secs_f64(launch.run.watchdog.max(0.1)) {
                break;
            }
        }
        if let Some(sample) = z(from.recv_timeout(Duration::from_millis(5)), || "commands".into())? {
            let bytes = sample.payload().to_bytes();
            if let Some((c, i)) = JointCommand::decode(&bytes).and_then(|c| Some((c, index(c.joint)?))) {
                commands[i].send_copy(c).context("bridge: command")?;
                signal.answered(joints);
            }
        }
        while let Some(s) = z(readiness.try_recv(), || "readiness".into())? {
            let Some(i) = Keys::joint_of(s.key_expr().as_str()).and_then(index) else { continue };
            match s.kind() {
                zenoh::sample::SampleKind::Put if announced[i].is_none() => {
                    announced[i] = Some(mesh.announce(process_kind::JOINT, remote[i])?);
                }
                zenoh::sample::SampleKind::Delete => announced[i] = None,
                _ => {}
            }
        }
        while let Some(s) = z(hosts.try_recv(), || "hosts".into())? {
            let Some(h) = Keys::host_of(s.key_expr().as_str()) else { continue };
            let on: Vec<u32> =
                remote.iter().copied().filter(|&j| launch.joint_host(j as usize - 1) == Some(h)).collect();
            let Some(&first) = on.first() else { continue };
            let kind = match s.kind() {
                zenoh::sample::SampleKind::Put => {
                    shared.hosts_seen.fetch_add(1, Ordering::SeqCst);
                    event_kind::HOST_UP
                }
                // A host's bridge ends after the last tick: not a lost link.
                zenoh::sample::SampleKind::Delete if shared.last_tick_out.load(Ordering::SeqCst) => continue,
                zenoh::sample::SampleKind::Delete => event_kind::HOST_LOST,
            };
            let index_of_host = launch.hosts.keys().position(|k| k == h).unwrap_or(0) as u32;
            let _ = events
                .send_copy(MeshEvent { detail: index_of_host, ..MeshEvent::new(0, kind, first, on.len() as f64) });
        }
        while let Some(s) = z(remote_events.try_recv(), || "events".into())? {
            if let Some(e) = MeshEvent::decode(&s.payload().to_bytes()) {
                let _ = events.send_copy(e);
            }
        }
    }
    Ok(())
}
