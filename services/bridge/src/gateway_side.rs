//! The bridge on the gateway's host: for every remote joint, its state and
//! reference windows out to its controller's host, its commands, readiness
//! and events back in.

use std::path::Path;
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

/// Ticks of send times kept per remote joint (a command older than this is a miss anyway).
const SENT_RING: usize = 64;

/// Reference windows sent on per joint and wake-up, at most.
const WINDOWS_PER_WAKE: u64 = 16;

/// What the two threads share.
struct Shared {
    /// Bumped each time a remote host's bridge (re)appears: the outbound
    /// thread then sends it every window it holds (Zenoh keeps no history).
    hosts_seen: AtomicU64,
    /// The last tick, once the outbound thread has forwarded its states
    /// (u64::MAX before; 0 if it ended before the last tick).
    last_tick: AtomicU64,
    /// The inbound thread has carried the last tick's commands (or given up).
    inbound_done: AtomicBool,
    /// Per remote joint, per tick modulo [`SENT_RING`]: the tick and when its
    /// state went out (ns), for the round trip through the bridges.
    sent: Vec<[(AtomicU64, AtomicU64); SENT_RING]>,
}

impl Shared {
    /// The last tick, once its states are out.
    fn last_tick_out(&self) -> Option<u64> {
        Some(self.last_tick.load(Ordering::SeqCst)).filter(|&t| t != u64::MAX)
    }
}

/// What the inbound thread works with.
struct Inbound<'a> {
    /// The run directory (`bridge.json` goes there).
    out: &'a Path,
    mesh: &'a str,
    launch: &'a nm_config::Launch,
    session: &'a zenoh::Session,
    keys: &'a Keys,
    remote: &'a [u32],
    shared: &'a Shared,
}

pub fn run(args: &Args, launch: &nm_config::Launch, session: &zenoh::Session, keys: &Keys) -> anyhow::Result<()> {
    let host = args.host.as_str();
    let remote: Vec<u32> =
        (0..launch.joint.len()).filter(|&j| launch.joint_host(j) != Some(host)).map(|j| j as u32 + 1).collect();
    let _alive = z(session.liveliness().declare_token(keys.host(host)).wait(), || "liveliness token".into())?;
    let shared = Arc::new(Shared {
        hosts_seen: AtomicU64::new(0),
        last_tick: AtomicU64::new(u64::MAX),
        inbound_done: AtomicBool::new(false),
        sent: remote.iter().map(|_| std::array::from_fn(|_| (AtomicU64::new(u64::MAX), AtomicU64::new(0)))).collect(),
    });
    let inbound = {
        let (session, shared, remote) = (session.clone(), shared.clone(), remote.clone());
        let (mesh, key, launch) = (args.mesh.clone(), args.key.clone(), launch.clone());
        // The run directory: the resolved launch file is written there.
        let out = args.launch.parent().map(Path::to_path_buf).unwrap_or_default();
        std::thread::Builder::new()
            .name("bridge-in".into())
            .spawn(move || {
                let keys = Keys::new(&key);
                let i = Inbound {
                    out: &out,
                    mesh: &mesh,
                    launch: &launch,
                    session: &session,
                    keys: &keys,
                    remote: &remote,
                    shared: &shared,
                };
                let r = inbound(&i);
                shared.inbound_done.store(true, Ordering::SeqCst);
                r
            })
            .context("bridge: cannot start its inbound thread")?
    };
    let out = outbound(&args.mesh, session, keys, &remote, &shared);
    if shared.last_tick_out().is_none() {
        // Stopped (or failed) before the end: nothing more to wait for.
        shared.last_tick.store(0, Ordering::SeqCst);
    }
    let back = inbound.join().map_err(|_| anyhow::anyhow!("bridge: the inbound thread panicked"))?;
    // However this host's run ended, the others' shares end with it.
    let how = if shared.last_tick.load(Ordering::SeqCst) > 0 { "completed" } else { "stopped" };
    let _ = session.put(keys.end(), how).wait();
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
    // Per remote joint: the newest window received, the last one sent on.
    let mut newest: Vec<Option<u64>> = vec![None; remote.len()];
    let mut sent_upto: Vec<Option<u64>> = vec![None; remote.len()];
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
            let slot = &shared.sent[i][(s.tick % SENT_RING as u64) as usize];
            slot.1.store(nm_runtime::monotonic_ns(), Ordering::SeqCst);
            slot.0.store(s.tick, Ordering::SeqCst);
            z(out_states[i].put(&buf[..JointState::LEN]).wait(), || keys.state(remote[i]))?;
            done[i] |= s.flags & state_flags::LAST_TICK != 0;
        }
        if let (true, Some(t)) = (done.iter().all(|d| *d), last.iter().copied().flatten().max()) {
            // Said at once, not after this thread's teardown.
            shared.last_tick.store(t, Ordering::SeqCst);
        }
        let again = shared.hosts_seen.load(Ordering::SeqCst);
        let resend = again != hosts_seen;
        hosts_seen = again;
        for (i, sub) in windows.iter().enumerate() {
            while let Some(w) = sub.receive().context("bridge: reference")?.map(|w| *w) {
                let slot = &mut ring[i][(w.tick % REFERENCE_BUFFER as u64) as usize];
                if slot.is_none_or(|held| w.replaces(&held)) {
                    *slot = Some(w);
                    // A revision of a window already sent on: send on again
                    // from it (a revision's windows come nearest first).
                    if sent_upto[i].is_some_and(|t| w.tick <= t) {
                        sent_upto[i] = w.tick.checked_sub(1);
                    }
                }
                newest[i] = newest[i].max(Some(w.tick));
            }
            if resend {
                // A host (re)appeared: everything from the plant's tick on again.
                sent_upto[i] = last[i].map(|t| t.saturating_sub(1));
            }
            // At most WINDOWS_PER_WAKE a wake-up: the generator tops up 128
            // windows at once, and sending them all would hold the next
            // tick's state back (its lead is 256 ticks: this keeps up).
            let Some(top) = newest[i] else { continue };
            let from = sent_upto[i].map_or(0, |t| t + 1);
            for tick in from..=top.min(from + WINDOWS_PER_WAKE - 1) {
                let Some(w) = ring[i][(tick % REFERENCE_BUFFER as u64) as usize].filter(|w| w.tick == tick) else {
                    continue;
                };
                w.encode(&mut buf);
                z(out_windows[i].put(&buf[..ReferenceWindow::LEN]).wait(), || keys.reference(remote[i]))?;
            }
            sent_upto[i] = Some(top.min(from + WINDOWS_PER_WAKE - 1));
        }
    }
    // The last states are out: this thread's ports stay until the last
    // commands are in (tearing an iceoryx2 node down takes milliseconds of
    // the CPU the Zenoh threads need for them).
    while shared.last_tick_out().is_some()
        && !shared.inbound_done.load(Ordering::SeqCst)
        && !nm_runtime::stop_requested()
    {
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// Remote controllers → gateway: commands (published and counted in like a
/// local controller's), readiness (announced for the joint), the remote
/// hosts' links and events.
fn inbound(i: &Inbound) -> anyhow::Result<()> {
    let (keys, remote, shared, session, launch) = (i.keys, i.remote, i.shared, i.session, i.launch);
    let joints = launch.joint.len() as u32;
    let mesh = Mesh::join(i.mesh, "bridge-in")?;
    let path = tick_signal_path(i.mesh);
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
    let mut last_in = vec![false; remote.len()];
    let mut round_trips: Vec<nm_runtime::Histogram> = remote.iter().map(|_| nm_runtime::Histogram::new()).collect();
    let mut carried = vec![0u64; remote.len()];
    let result = (|| {
        while !nm_runtime::stop_requested() {
            if let Some(last) = shared.last_tick_out() {
                // The last tick went out: its commands come within the
                // gateway's deadline (or watchdog); then nothing more is carried.
                let t = *ended.get_or_insert_with(Instant::now);
                let given_up = t.elapsed() > Duration::from_secs_f64(launch.run.watchdog.max(0.1));
                if given_up || last == 0 || last_in.iter().all(|d| *d) {
                    break;
                }
            }
            if let Some(sample) = z(from.recv_timeout(Duration::from_millis(5)), || "commands".into())? {
                let bytes = sample.payload().to_bytes();
                if let Some((c, i)) = JointCommand::decode(&bytes).and_then(|c| Some((c, index(c.joint)?))) {
                    commands[i].send_copy(c).context("bridge: command")?;
                    signal.answered(joints);
                    carried[i] += 1;
                    let slot = &shared.sent[i][(c.tick % SENT_RING as u64) as usize];
                    if slot.0.load(Ordering::SeqCst) == c.tick {
                        round_trips[i].add(nm_runtime::monotonic_ns().saturating_sub(slot.1.load(Ordering::SeqCst)));
                    }
                    last_in[i] |= shared.last_tick_out().is_some_and(|t| c.tick >= t);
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
                    zenoh::sample::SampleKind::Delete if shared.last_tick_out().is_some() => continue,
                    zenoh::sample::SampleKind::Delete => event_kind::HOST_LOST,
                };
                let index_of_host = launch.hosts.keys().position(|k| k == h).unwrap_or(0) as u32;
                let e = MeshEvent { detail: index_of_host, ..MeshEvent::new(0, kind, first, on.len() as f64) };
                let _ = events.send_copy(e);
            }
            while let Some(s) = z(remote_events.try_recv(), || "events".into())? {
                if let Some(e) = MeshEvent::decode(&s.payload().to_bytes()) {
                    let _ = events.send_copy(e);
                }
            }
        }
        Ok(())
    })();
    write_round_trips(i.out, remote, &round_trips, &carried);
    result
}

/// `bridge.json` in the run directory: per remote joint, the round trip from
/// its state leaving this bridge to its command arriving back, µs, and the
/// commands that arrived (the launcher puts them into run.json as
/// `remote_round_trip_us` and `remote_commands_in`).
fn write_round_trips(out: &Path, remote: &[u32], h: &[nm_runtime::Histogram], carried: &[u64]) {
    let per_joint: serde_json::Map<String, serde_json::Value> = remote
        .iter()
        .zip(h)
        .filter(|(_, h)| h.count() > 0)
        .map(|(j, h)| {
            let q = |p| h.quantile_us(p).unwrap_or(f64::NAN);
            let v = serde_json::json!({ "p50": q(0.5), "p99": q(0.99), "p999": q(0.999), "max": h.max_us(), "samples": h.count() });
            (j.to_string(), v)
        })
        .collect();
    let commands_in = crate::per_joint_counts(remote, carried);
    crate::write_report(
        out,
        serde_json::json!({ "remote_round_trip_us": per_joint, "remote_commands_in": commands_in }),
    );
}
