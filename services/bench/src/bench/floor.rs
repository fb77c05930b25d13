//! The OS floors: the least a sleeping multi-process design can cost here
//! (`os-floor`, a pipe ping-pong) and the least the futex wake-up can
//! (`futex-floor`, one broadcast), each paced like a realtime tick.

use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

use anyhow::Context;

use nm_runtime::Histogram;

use super::case::{counted, Case};
use super::knobs::{Knobs, SchedGuard};
use super::peer::Peers;

/// The OS wake-up floor: one round of one byte out to each of `n` sleeping
/// peers and back per tick, paced at `period` on an absolute clock for
/// `secs`, under the case's knobs (priority, CPUs) like the mesh.
pub(super) fn os_floor(n: usize, period: f64, secs: f64, load: &'static str, knobs: Knobs) -> anyhow::Result<Case> {
    let ticks = (secs / period) as u64;
    counted(
        |_| ticks as f64,
        || {
            let _restore = SchedGuard::pin(&knobs.cpus())?;
            let exe = std::env::current_exe()?;
            let mut peers: Vec<Child> = (0..n)
                .map(|_| {
                    Command::new(&exe)
                        .args(["peer", "--priority", &knobs.rt_priority.to_string()])
                        .stdin(Stdio::piped())
                        .stdout(Stdio::piped())
                        .spawn()
                })
                .collect::<Result<_, _>>()
                .context("cannot start the ping-pong peers")?;
            let mut ins: Vec<_> = peers.iter_mut().map(|p| p.stdin.take().unwrap()).collect();
            let mut outs: Vec<_> = peers.iter_mut().map(|p| p.stdout.take().unwrap()).collect();
            if knobs.rt_priority > 0 {
                let _ = nm_runtime::set_realtime_priority(knobs.rt_priority as i32);
            }
            let mut b = [0u8; 1];
            let (h, misses) = paced(ticks, period, |_| {
                for i in ins.iter_mut() {
                    i.write_all(&[1])?;
                }
                for o in outs.iter_mut() {
                    o.read_exact(&mut b)?;
                }
                Ok(true)
            })?;
            drop(ins);
            for mut p in peers {
                let _ = p.wait();
            }
            let case = Case::new(format!("round trip, {n} peers"), "os-floor", n, "realtime", period, load, knobs.name)
                .with_latency(&h);
            Ok(Case { deadline_misses: Some(misses), ..case })
        },
    )
}

/// Run `round` once per tick for `ticks` ticks, paced at `period` on an
/// absolute clock; `round` gets the end of its period (ns) and says whether
/// every peer answered, and only then is its round trip counted. A miss: a
/// round that ended later than 0.8 T after its due time (the mesh's deadline).
fn paced(
    ticks: u64,
    period: f64,
    mut round: impl FnMut(u64) -> anyhow::Result<bool>,
) -> anyhow::Result<(Histogram, u64)> {
    let (mut h, mut misses) = (Histogram::new(), 0);
    let period_ns = (period * 1e9) as u64;
    let start = nm_runtime::monotonic_ns();
    for k in 0..ticks {
        let due = start + k * period_ns;
        nm_runtime::sleep_until_ns(due);
        let t0 = nm_runtime::monotonic_ns();
        let answered = round(due + period_ns)?;
        let now = nm_runtime::monotonic_ns();
        misses += u64::from(now > due + period_ns * 8 / 10);
        if answered {
            h.add(now - t0);
        }
    }
    Ok((h, misses))
}

/// The futex-broadcast floor: the mesh's futex wake-up with nothing else —
/// one `FUTEX_WAKE` to `n` sleeping peer processes, each answering by the
/// count that wakes this process when the last is in (`TickSignal`; like
/// `../shared/tools/futex_floor.c`), paced like a realtime tick, under the
/// case's knobs. The least the futex wake-up can cost here.
pub(super) fn futex_floor(n: usize, period: f64, secs: f64, load: &'static str, knobs: Knobs) -> anyhow::Result<Case> {
    let ticks = (secs / period) as u64;
    counted(
        |_| ticks as f64,
        || {
            let _restore = SchedGuard::pin(&knobs.cpus())?;
            let path = PathBuf::from(format!("/dev/shm/nm_bench_{}_futex_floor", std::process::id()));
            let signal =
                nm_runtime::TickSignal::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
            let exe = std::env::current_exe()?;
            let mut peers = Peers(Vec::new());
            for _ in 0..n {
                let child = Command::new(&exe)
                    .args(["peer", "--priority", &knobs.rt_priority.to_string(), "--joints", &n.to_string(), "--futex"])
                    .arg(&path)
                    .stdin(Stdio::null())
                    .spawn()
                    .context("cannot start the futex peers")?;
                peers.0.push(child);
            }
            if knobs.rt_priority > 0 {
                let _ = nm_runtime::set_realtime_priority(knobs.rt_priority as i32);
            }
            std::thread::sleep(std::time::Duration::from_millis(200)); // the peers asleep on the word
            let (h, misses) = paced(ticks, period, |deadline| {
                signal.reset_answers();
                signal.broadcast();
                loop {
                    let seen = signal.answers();
                    if seen >= n as u32 || nm_runtime::monotonic_ns() >= deadline {
                        return Ok(seen >= n as u32);
                    }
                    signal.wait_answers(seen, deadline);
                }
            })?;
            drop(peers);
            let _ = std::fs::remove_file(&path);
            let case =
                Case::new(format!("round trip, {n} peers"), "futex-floor", n, "realtime", period, load, knobs.name)
                    .with_latency(&h);
            Ok(Case { deadline_misses: Some(misses), ..case })
        },
    )
}
