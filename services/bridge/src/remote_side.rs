//! The bridge on a controller's host: it plays the gateway's part for the
//! controllers here (the tick signal: reset, publish the state, broadcast;
//! the reference windows), and carries their commands, readiness and events
//! to the gateway's host.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::mesh::tick_signal_path;
use ipc_types::wire::Wire;
use ipc_types::{process_kind, state_flags, JointCommand, JointState, Mesh, MeshEvent, ReferenceWindow};
use zenoh::Wait;

use crate::gateway_side::z;
use crate::keys::Keys;
use crate::Args;

pub fn run(args: &Args, launch: &nm_config::Launch, session: &zenoh::Session, keys: &Keys) -> anyhow::Result<()> {
    let host = args.host.as_str();
    let local: Vec<u32> = launch.joints_on(host).map(|j| j as u32 + 1).collect();
    if local.is_empty() {
        anyhow::bail!("host {host}: no [[joint]] is placed here (host = {host:?}): nothing to bridge");
    }
    // The tick signal of this host's controllers: made here, before they start.
    let path = tick_signal_path(&args.mesh);
    let signal = nm_runtime::TickSignal::create(&path)
        .with_context(|| format!("bridge: cannot create the tick signal {}", path.display()))?;
    let mesh = Mesh::join(&args.mesh, "bridge-in")?;
    // The last tick once its state came in (u64::MAX before).
    let last_tick = Arc::new(AtomicU64::new(u64::MAX));
    let outbound = {
        let (session, last_tick, local) = (session.clone(), last_tick.clone(), local.clone());
        let (mesh, key, host, watchdog) = (args.mesh.clone(), args.key.clone(), args.host.clone(), launch.run.watchdog);
        // The run directory: the resolved launch file is written there.
        let out = args.launch.parent().map(std::path::Path::to_path_buf).unwrap_or_default();
        std::thread::Builder::new()
            .name("bridge-out".into())
            .spawn(move || {
                let carried = outbound(&mesh, &host, &session, &Keys::new(&key), &local, watchdog, &last_tick)?;
                write_commands_out(&out, &local, &carried);
                Ok(())
            })
            .context("bridge: cannot start its outbound thread")?
    };
    let here = Here { mesh: &mesh, signal: &signal, host, local: &local };
    let r = inbound(&here, session, keys, &last_tick, &outbound);
    if last_tick.load(Ordering::SeqCst) == u64::MAX {
        // Stopped before the end: the outbound thread need not wait for a last tick.
        last_tick.store(0, Ordering::SeqCst);
    }
    let out = outbound.join().map_err(|_| anyhow::anyhow!("bridge: the outbound thread panicked"))?;
    drop(signal);
    let _ = std::fs::remove_file(&path);
    r.and(out)
}

/// This host's side of the bridge: its mesh, tick signal, name and joints.
#[derive(Clone, Copy)]
struct Here<'a> {
    mesh: &'a Mesh,
    signal: &'a nm_runtime::TickSignal,
    host: &'a str,
    local: &'a [u32],
}

/// Gateway's host → the controllers here: the states (then the broadcast)
/// and the reference windows.
fn inbound(
    here: &Here,
    session: &zenoh::Session,
    keys: &Keys,
    last_tick: &AtomicU64,
    outbound: &std::thread::JoinHandle<anyhow::Result<()>>,
) -> anyhow::Result<()> {
    let Here { mesh, signal, host, local } = *here;
    let ctx = || "bridge: joint services".to_string();
    let mut states = Vec::new();
    let mut windows = Vec::new();
    let mut from_states = Vec::new();
    let mut from_windows = Vec::new();
    for &j in local {
        states.push(mesh.joint_state(j)?.publisher_builder().create().with_context(ctx)?);
        windows.push(mesh.joint_reference(j)?.publisher_builder().create().with_context(ctx)?);
        from_states.push(z(session.declare_subscriber(keys.state(j)).wait(), || keys.state(j))?);
        from_windows.push(z(session.declare_subscriber(keys.reference(j)).wait(), || keys.reference(j))?);
    }
    // Only now, with its subscribers declared (Zenoh sends declarations in
    // order), this host says it is up: the gateway's bridge then sends it
    // every window it holds.
    let _alive = z(session.liveliness().declare_token(keys.host(host)).wait(), || keys.host(host))?;
    // Ready: the launcher here starts the controllers once it sees this.
    let _announcement = mesh.announce(process_kind::BRIDGE, 0)?;
    let end = z(session.declare_subscriber(keys.end()).wait(), || keys.end())?;
    let mut tick: Option<u64> = None;
    let mut done = vec![false; local.len()];
    while !nm_runtime::stop_requested() && !done.iter().all(|d| *d) {
        if let Some(s) = z(end.try_recv(), || keys.end())? {
            // The gateway's host ended its run before the last tick reached us.
            let how = String::from_utf8_lossy(&s.payload().to_bytes()).to_string();
            if how != "completed" {
                anyhow::bail!(
                    "the gateway's host ended its run ({how}) before the last tick: this host's share ends too"
                );
            }
            break;
        }
        let mut any = false;
        for (i, sub) in from_states.iter().enumerate() {
            // The first joint's state is waited for (briefly), the others taken as they are.
            let got = if i == 0 && !any {
                z(sub.recv_timeout(Duration::from_millis(5)), || keys.state(local[i]))?
            } else {
                z(sub.try_recv(), || keys.state(local[i]))?
            };
            let Some(s) = got.and_then(|s| JointState::decode(&s.payload().to_bytes())) else { continue };
            // The gateway's order: the count reset before a tick's first state.
            if tick.is_none_or(|t| s.tick > t) {
                signal.reset_answers();
                tick = Some(s.tick);
            }
            states[i].send_copy(s).context("bridge: state")?;
            if s.flags & state_flags::LAST_TICK != 0 {
                done[i] = true;
                last_tick.store(s.tick, Ordering::SeqCst);
            }
            any = true;
        }
        if any {
            signal.broadcast();
        }
        for (i, sub) in from_windows.iter().enumerate() {
            while let Some(s) = z(sub.try_recv(), || keys.reference(local[i]))? {
                if let Some(w) = ReferenceWindow::decode(&s.payload().to_bytes()) {
                    windows[i].send_copy(w).context("bridge: reference")?;
                }
            }
        }
    }
    // The last state is out to the controllers: this host's ports and its
    // liveliness stay until their last commands have gone (the other thread
    // ends then), so neither a controller's last state nor the link vanishes
    // under them.
    if last_tick.load(Ordering::SeqCst) != u64::MAX {
        while !outbound.is_finished() && !nm_runtime::stop_requested() {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    Ok(())
}

/// Test hook (docs/distributed.md, "Testing a bridge"): with
/// `NEUROMESH_FAULT_BRIDGE_DROP_EVERY=N` this bridge drops every Nth command
/// of its controllers instead of sending it — a lossy bridge, for the test
/// that must catch one.
fn drop_every() -> Option<u64> {
    std::env::var("NEUROMESH_FAULT_BRIDGE_DROP_EVERY").ok()?.parse().ok().filter(|&n| n > 0)
}

/// `bridge.json` in this host's run directory: per joint here, the commands
/// its controller published that this bridge took to send (the launcher
/// puts them into host.json as `commands_out`; the gateway's host counts
/// what arrived, `remote_commands_in`).
fn write_commands_out(out: &std::path::Path, local: &[u32], carried: &[u64]) {
    crate::write_report(out, serde_json::json!({ "commands_out": crate::per_joint_counts(local, carried) }));
}

/// The controllers here → the gateway's host: their commands (woken by
/// their answer count), their readiness and their events. Returns how many
/// commands of each joint here it took to send.
fn outbound(
    mesh_name: &str,
    host: &str,
    session: &zenoh::Session,
    keys: &Keys,
    local: &[u32],
    watchdog: f64,
    last_tick: &AtomicU64,
) -> anyhow::Result<Vec<u64>> {
    let mesh = Mesh::join(mesh_name, "bridge-out")?;
    let drop_every = drop_every();
    let mut carried = vec![0u64; local.len()];
    let path = tick_signal_path(mesh_name);
    let signal = nm_runtime::TickSignal::open(&path)
        .with_context(|| format!("bridge: cannot open the tick signal {}", path.display()))?;
    let ctx = || "bridge: joint services".to_string();
    let mut commands = Vec::new();
    let mut to_commands = Vec::new();
    for &j in local {
        commands.push(mesh.joint_command(j)?.subscriber_builder().create().with_context(ctx)?);
        to_commands.push(z(session.declare_publisher(keys.command(j)).wait(), || keys.command(j))?);
    }
    let ready = mesh.ready()?.subscriber_builder().create().with_context(ctx)?;
    let events = mesh.events()?.subscriber_builder().create().with_context(ctx)?;
    let to_events = z(session.declare_publisher(keys.events(host)).wait(), || keys.events(host))?;
    let mut tokens: Vec<Option<zenoh::liveliness::LivelinessToken>> = (0..local.len()).map(|_| None).collect();
    let mut buf = [0u8; ipc_types::wire::MAX_LEN];
    let mut ended: Option<Instant> = None;
    let mut last_sent = vec![false; local.len()];
    while !nm_runtime::stop_requested() {
        let last = last_tick.load(Ordering::SeqCst);
        if last != u64::MAX {
            // The last tick's state is in: its commands go out, then this ends
            // (at most the lockstep watchdog later, for a controller that died).
            let t = *ended.get_or_insert_with(Instant::now);
            if last_sent.iter().all(|s| *s) || t.elapsed() > Duration::from_secs_f64(watchdog.max(0.1)) {
                break;
            }
        }
        let seen = signal.answers();
        for (i, sub) in commands.iter().enumerate() {
            while let Some(c) = sub.receive().context("bridge: command")?.map(|c| *c) {
                carried[i] += 1;
                last_sent[i] |= c.tick >= last_tick.load(Ordering::SeqCst);
                if drop_every.is_some_and(|n| carried[i].is_multiple_of(n)) {
                    continue;
                }
                c.encode(&mut buf);
                z(to_commands[i].put(&buf[..JointCommand::LEN]).wait(), || keys.command(local[i]))?;
            }
        }
        while let Some(r) = ready.receive().context("bridge: mesh/ready")?.map(|r| *r) {
            if r.kind != process_kind::JOINT {
                continue;
            }
            if let Some(i) = local.iter().position(|&j| j == r.joint) {
                if tokens[i].is_none() {
                    tokens[i] = Some(z(session.liveliness().declare_token(keys.ready(r.joint)).wait(), || {
                        keys.ready(r.joint)
                    })?);
                }
            }
        }
        while let Some(e) = events.receive().context("bridge: mesh/events")?.map(|e| *e) {
            e.encode(&mut buf);
            let _ = to_events.put(&buf[..MeshEvent::LEN]).wait();
        }
        // Until a controller counts its command in (or 5 ms: readiness, events, the end).
        signal.wait_answers(seen, nm_runtime::monotonic_ns() + 5_000_000);
    }
    Ok(carried)
}
