//! A user-space relay between two pseudo-terminals that delays every byte,
//! and can echo the host's bytes back: what a USB RS-485 adapter adds to the
//! line, for tests (the kernel's netem does not act on ttys). The host opens
//! the relay's tty ([`Relay::path`]) as it would the adapter; the relay
//! opens the virtual device's tty.
//!
//! Each direction has a reader, which stamps every chunk with when it is
//! due (arrival + the delay), and a writer, which writes it then; the echo
//! goes through the host's writer, so echo and replies keep their order.
//! The device gone (its tty hangs up), the relay ends and closes its own
//! tty: the host sees the hang-up, as at the device itself.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the relay does to the line.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RelayConfig {
    /// Every byte from the host reaches the device this much later.
    pub to_device: Duration,
    /// Every byte from the device (and every echoed byte) reaches the host this much later.
    pub to_host: Duration,
    /// Send the host's bytes back to it as well, as a half-duplex adapter does.
    pub echo: bool,
    /// Run the relay's threads under SCHED_FIFO at this priority (0: as
    /// the caller): an adapter is hardware, and a relay at normal priority
    /// beside a real-time mesh and a build is late by milliseconds.
    pub rt_priority: i32,
}

/// A running relay; dropping it stops it and closes its tty.
pub struct Relay {
    /// The tty the host opens.
    pub path: PathBuf,
    stop: Arc<AtomicBool>,
    /// While set, the device's replies are dropped on their way to the host.
    mute: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

type Chunk = (Instant, Vec<u8>);

impl Relay {
    /// A relay to the device on `device_tty`, its own tty at [`Relay::path`].
    pub fn start(device_tty: &str, cfg: RelayConfig) -> io::Result<Self> {
        let device = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(device_tty)
            .map_err(|e| io::Error::new(e.kind(), format!("relay: open {device_tty}: {e}")))?;
        let pty = Arc::new(nm_runtime::open_raw_pty()?);
        let device = Arc::new(device);
        let stop = Arc::new(AtomicBool::new(false));
        let mute = Arc::new(AtomicBool::new(false));
        let (to_dev_tx, to_dev_rx) = mpsc::channel::<Chunk>();
        let (to_host_tx, to_host_rx) = mpsc::channel::<Chunk>();
        let mut threads = Vec::new();
        // Host → device (and the echo back to the host).
        {
            let (pty, stop, tx, echo) = (pty.clone(), stop.clone(), to_dev_tx, to_host_tx.clone());
            let echo = cfg.echo.then_some((echo, cfg.to_host));
            threads.push(std::thread::spawn(move || {
                realtime(cfg.rt_priority);
                read_side(&pty.master, cfg.to_device, &tx, echo, &stop, None)
            }));
        }
        // Device → host.
        {
            let (device, stop, tx, mute) = (device.clone(), stop.clone(), to_host_tx, mute.clone());
            threads.push(std::thread::spawn(move || {
                realtime(cfg.rt_priority);
                read_side(&device, cfg.to_host, &tx, None, &stop, Some(&mute))
            }));
        }
        {
            let (device, stop) = (device.clone(), stop.clone());
            threads.push(std::thread::spawn(move || {
                realtime(cfg.rt_priority);
                write_side(&device, &to_dev_rx, &stop)
            }));
        }
        {
            let (pty, stop) = (pty.clone(), stop.clone());
            threads.push(std::thread::spawn(move || {
                realtime(cfg.rt_priority);
                write_side(&pty.master, &to_host_rx, &stop)
            }));
        }
        Ok(Self { path: pty.path.clone(), stop, mute, threads })
    }

    /// Drops every reply of the device's from now on (`true`), as a cable
    /// pulled between the adapter and the cards would, or passes them again.
    /// The frames still reach the device; the host's tty stays open.
    pub fn mute_replies(&self, mute: bool) {
        self.mute.store(mute, Ordering::Relaxed);
    }

    /// Whether the relay still runs (it ends when the device hangs up).
    pub fn running(&self) -> bool {
        !self.stop.load(Ordering::Relaxed)
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The calling thread under SCHED_FIFO at `priority`, if > 0 and permitted
/// (sched_setscheduler acts on the calling thread).
fn realtime(priority: i32) {
    if priority > 0 {
        if let Err(e) = nm_runtime::set_realtime_priority(priority) {
            eprintln!("relay: running at normal priority ({e})");
        }
    }
}

/// Reads `from` until stopped or it fails (the peer gone: then stops the
/// whole relay), sending each chunk on `tx` due `delay` after it came, and
/// on `echo` too if given; a chunk read while `mute` is set is dropped.
fn read_side(
    mut from: &File,
    delay: Duration,
    tx: &mpsc::Sender<Chunk>,
    echo: Option<(mpsc::Sender<Chunk>, Duration)>,
    stop: &AtomicBool,
    mute: Option<&AtomicBool>,
) {
    let mut buf = [0u8; 256];
    while !stop.load(Ordering::Relaxed) {
        match nm_runtime::wait_readable(from.as_fd(), Duration::from_millis(20)) {
            Ok(false) => continue,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => break,
            Ok(true) => {}
        }
        let got = match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(k) => k,
        };
        if mute.is_some_and(|m| m.load(Ordering::Relaxed)) {
            continue;
        }
        let now = Instant::now();
        if let Some((echo, d)) = &echo {
            let _ = echo.send((now + *d, buf[..got].to_vec()));
        }
        if tx.send((now + delay, buf[..got].to_vec())).is_err() {
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
}

/// Writes each chunk from `rx` to `to` when it is due, earliest first.
fn write_side(mut to: &File, rx: &mpsc::Receiver<Chunk>, stop: &AtomicBool) {
    let mut queue: Vec<Chunk> = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        let wait = queue.first().map_or(Duration::from_millis(20), |(due, _)| due.saturating_duration_since(now));
        if !wait.is_zero() {
            match rx.recv_timeout(wait.min(Duration::from_millis(20))) {
                Ok(c) => {
                    // Chunks from one reader come in order; the echo and the
                    // device's replies are merged by when they are due.
                    let at = queue.partition_point(|(d, _)| *d <= c.0);
                    queue.insert(at, c);
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) if queue.is_empty() => return,
                Err(mpsc::RecvTimeoutError::Disconnected) => std::thread::sleep(wait),
            }
            continue;
        }
        let (_, bytes) = queue.remove(0);
        if to.write_all(&bytes).is_err() {
            stop.store(true, Ordering::Relaxed);
            return;
        }
    }
}
