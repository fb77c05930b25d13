//! The bench's helper processes: the ping-pong and futex peers and the CPU
//! hog (`nm-bench peer`), and the guards that kill them when a case ends.

use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

use anyhow::Context;

/// A busy-looping process beside the measurement (killed on drop).
pub(super) struct Hog(Child);

impl Hog {
    pub(super) fn start() -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        Ok(Hog(Command::new(exe)
            .arg("peer")
            .arg("--hog")
            .stdin(Stdio::null())
            .spawn()
            .context("cannot start the CPU hog")?))
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Arguments of the hidden `nm-bench peer` (a ping-pong peer or a CPU hog).
#[derive(Debug, Clone, clap::Args)]
pub struct PeerArgs {
    /// Spin forever instead of answering pings.
    #[arg(long)]
    pub hog: bool,
    /// Answer futex broadcasts on this tick signal file instead of pipe bytes
    /// (the futex floor; `--joints` peers count their answers).
    #[arg(long)]
    pub futex: Option<PathBuf>,
    /// Peers answering the futex floor's broadcast.
    #[arg(long, default_value_t = 1)]
    pub joints: u32,
    /// SCHED_FIFO priority of a ping-pong peer (0: normal scheduling).
    #[arg(long, default_value_t = 20)]
    pub priority: i32,
}

/// Answer every byte on stdin with one byte on stdout, sleeping in read().
pub fn peer(args: &PeerArgs) -> anyhow::Result<()> {
    if args.hog {
        // An ordinary process, whatever its parent was running as.
        let _ = nm_runtime::set_normal_scheduling();
        let mut x = 0u64;
        loop {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
    // Like the mesh's controllers in realtime mode (where permitted).
    if args.priority > 0 {
        let _ = nm_runtime::set_realtime_priority(args.priority);
    }
    if let Some(path) = &args.futex {
        // Like a controller on the futex wake-up: sleep on the tick word,
        // answer each broadcast (the bench kills the peers at the end).
        let signal = nm_runtime::TickSignal::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        let mut seen = signal.sequence();
        let parent = std::os::unix::process::parent_id();
        loop {
            signal.wait_tick(seen, std::time::Duration::from_millis(100));
            if std::os::unix::process::parent_id() != parent {
                return Ok(()); // the bench is gone
            }
            let now = signal.sequence();
            if now != seen {
                seen = now;
                signal.answered(args.joints);
            }
        }
    }
    let (mut input, mut output) = (std::io::stdin().lock(), std::io::stdout().lock());
    let mut b = [0u8; 1];
    while input.read_exact(&mut b).is_ok() {
        output.write_all(&b)?;
        output.flush()?;
    }
    Ok(())
}

/// Peer processes, killed and reaped on drop (also when a case fails).
pub(super) struct Peers(pub(super) Vec<Child>);

impl Drop for Peers {
    fn drop(&mut self) {
        for c in self.0.iter_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
