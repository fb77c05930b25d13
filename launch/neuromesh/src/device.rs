//! `neuromesh anat-device`: a virtual ANAT on a pseudo-terminal. It prints
//! the tty's path, then answers every frame on it like the robot's cards
//! would (docs/anat-protocol.md): the simulated 5-DOF ANAT (the same model
//! and start state as the simulated gateway), encoder quantization, motor
//! current, limit switches, and the faults the launch file or its stdin asks
//! for. `neuromesh run` starts it when `plant.serial.port = "virtual"`.

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use nm_anat::{Fault, Framer, Pty, VirtualAnat};
use nm_dynamics::{ArmSimulator, Encoder};

/// Arguments of `neuromesh anat-device`.
#[derive(Debug, Clone, clap::Args)]
pub struct DeviceArgs {
    /// The launch file: robot, `[plant]` start position, `[plant.serial]`
    /// wire settings, `[plant.virtual]` faults.
    #[arg(long)]
    pub launch: PathBuf,
    /// The mesh it serves (only for its messages; the device is not on the mesh).
    #[arg(long, default_value = "")]
    pub mesh: String,
    /// Write the tty's path into this file once it is ready.
    #[arg(long)]
    pub path_file: Option<PathBuf>,
    /// Write a JSON summary here on exit: frames, injected faults, last torques.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Fault probability per reply, instead of the launch file's.
    #[arg(long)]
    pub fault_rate: Option<f64>,
}

/// Parse a command line of the device's stdin: `drop`, `corrupt`, `late`,
/// `start-byte`, `trip J [upper|lower]`, `stuck J FRAMES`.
fn parse_command(line: &str) -> Result<Fault, String> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let joint = |i: usize| words.get(i).and_then(|w| w.parse::<usize>().ok()).ok_or_else(|| format!("{line:?}: which joint?"));
    match words.first().copied() {
        Some("drop") => Ok(Fault::Drop),
        Some("corrupt") => Ok(Fault::Corrupt),
        Some("late") => Ok(Fault::Late),
        Some("start-byte") => Ok(Fault::StartByte),
        Some("trip") => Ok(Fault::Trip { joint: joint(1)?, upper: words.get(2).is_none_or(|w| *w != "lower") }),
        Some("stuck") => {
            let frames = words.get(2).and_then(|w| w.parse().ok()).unwrap_or(200);
            Ok(Fault::Stuck { joint: joint(1)?, frames })
        }
        _ => Err(format!("{line:?}: commands are drop, corrupt, late, start-byte, trip J [upper|lower], stuck J FRAMES")),
    }
}

pub fn device(args: &DeviceArgs) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity("nm-anat-device");
    let launch = nm_runtime::load_launch(&args.launch)?;
    let file = args.launch.display();
    let (Some(serial), nm_config::Backend::Anat) = (&launch.plant.serial, launch.plant.backend) else {
        bail!("{file}: the virtual ANAT needs backend = \"anat\" and a [plant.serial] section");
    };
    let virt = launch.plant.virtual_device.clone().unwrap_or_default();
    let period = launch.run.period;
    let mut faults = virt.faults.clone();
    if let Some(r) = args.fault_rate {
        if !(0.0..=1.0).contains(&r) {
            bail!("--fault-rate must be in [0, 1], got {r}");
        }
        faults.rate = r;
    }
    for i in &virt.inject {
        faults.schedule.push(((i.at / period).round() as u64, i.fault));
    }
    let robot = launch.robot();
    let chain = robot.chain().map_err(|e| anyhow::anyhow!("robot {}: {e}", robot.name))?;
    let n = robot.joints();
    // Exact positions: the cards' encoders quantize on the wire.
    let exact = vec![Encoder::with_resolution(None); n];
    let sim = ArmSimulator::new(chain, &launch.q0(), &vec![0.0; n], &exact, launch.run.substeps);
    let mut dev = VirtualAnat::new(sim, launch.anat_wires(), period, faults).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    let pty = Pty::open().context("cannot open a pseudo-terminal")?;
    println!("{}", pty.path.display());
    std::io::stdout().flush()?;
    if let Some(p) = &args.path_file {
        // Written whole, then renamed: a reader never sees half a path.
        let tmp = p.with_extension("tmp");
        std::fs::write(&tmp, pty.path.display().to_string()).with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, p).with_context(|| format!("cannot write {}", p.display()))?;
    }
    // Pacing is the launch file's `[plant.virtual] line_rate` only: the
    // gateway reads the same key to know how soon a reply can come.
    let pace = virt.line_rate;
    eprintln!("anat device: {} cards on {} ({} baud{}), T = {period} s", n, pty.path.display(), serial.baud, if pace { "" } else { ", no line pacing" });
    let commands = stdin_commands();
    // The device stands for hardware that is always on time: it runs at the
    // mesh's real-time priority when the mesh does.
    nm_runtime::apply_run_knobs(&launch, "anat device");
    let reply_pace = nm_anat::link::exchange_time(n, serial.baud);
    // Frames of one read, back to back (a frame is 1 + n bytes): one buffer, reused.
    let frame_len = 1 + n;
    let (mut buf, mut reply, mut frames) = ([0u8; 256], Vec::with_capacity(nm_anat::CARD_BYTES * n + 1), Vec::with_capacity(256 + frame_len));
    let mut framer = Framer::new(n);
    let mut superseded = 0u64;
    while !nm_runtime::stop_requested() {
        while let Ok(c) = commands.try_recv() {
            match c {
                Ok(f) => {
                    eprintln!("anat device: injecting {f:?} into the next reply");
                    dev.inject(f);
                }
                Err(e) => eprintln!("anat device: {e}"),
            }
        }
        let got = match pty.read_available(&mut buf, Duration::from_millis(100)) {
            Ok(k) => k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e).context("anat device: reading the pty"),
        };
        let arrived = Instant::now();
        framer.push(&buf[..got], |f| frames.extend_from_slice(f));
        // Frames that queued up while this process was not running (the
        // host timed out and sent the next): each still drives the plant for
        // its period, but only the newest is answered — a card answers at
        // once or not at all, and a stale answer would misalign the host.
        let newest = (frames.len() / frame_len).saturating_sub(1);
        for (i, f) in frames.chunks_exact(frame_len).enumerate() {
            let action = dev.on_frame(f, &mut reply);
            if i < newest {
                superseded += u64::from(action != nm_anat::FrameAction::Ignored);
                continue;
            }
            let delay = match action {
                nm_anat::FrameAction::Reply => 0.0,
                nm_anat::FrameAction::ReplyAfter(d) => d,
                nm_anat::FrameAction::NoReply | nm_anat::FrameAction::Ignored => continue,
            };
            let due = arrived + Duration::from_secs_f64(delay + if pace { reply_pace } else { 0.0 });
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            pty.write_all(&reply).context("anat device: writing the pty")?;
        }
        frames.clear();
    }
    let summary = serde_json::json!({
        "frames": dev.frames(),
        "ignored_bytes": framer.discarded(),
        "superseded_frames": superseded,
        "step_failures": dev.step_failures(),
        "injected": format!("{:?}", dev.injected()),
        "last_torque": dev.applied_torque(),
    });
    eprintln!("anat device: stopped after {} frames", dev.frames());
    if let Some(p) = &args.report {
        std::fs::write(p, serde_json::to_string_pretty(&summary)? + "\n").with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

/// Fault commands typed on stdin, one per line (nothing when stdin is closed).
fn stdin_commands() -> mpsc::Receiver<Result<Fault, String>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { return };
            if !line.trim().is_empty() && tx.send(parse_command(&line)).is_err() {
                return;
            }
        }
    });
    rx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stdin_commands_parse() {
        assert_eq!(parse_command("trip 3"), Ok(Fault::Trip { joint: 3, upper: true }));
        assert_eq!(parse_command("trip 2 lower"), Ok(Fault::Trip { joint: 2, upper: false }));
        assert_eq!(parse_command("stuck 4 50"), Ok(Fault::Stuck { joint: 4, frames: 50 }));
        assert_eq!(parse_command(" drop "), Ok(Fault::Drop));
        assert!(parse_command("trip").unwrap_err().contains("which joint"));
        assert!(parse_command("explode").unwrap_err().contains("commands are"));
    }
}
