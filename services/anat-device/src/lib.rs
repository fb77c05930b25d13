//! `neuromesh anat-device`: a virtual ANAT on a pseudo-terminal. It prints
//! the tty's path, then answers every frame on it like the robot's cards
//! would (docs/anat-protocol.md): the simulated 5-DOF ANAT (the same model
//! and start state as the simulated gateway), encoder quantization, motor
//! current, limit switches, and the faults the launch file or its stdin asks
//! for. `neuromesh run` starts it when `plant.serial.port = "virtual"`.
//!
//! Not on the mesh: no iceoryx2. The device model is the pure
//! [`nm_anat::VirtualAnat`]; this crate adds the process around it — the
//! pseudo-terminal ([`Pty`]), the clock that paces the replies, stdin, the report.

#![forbid(unsafe_code)]

mod commands;
pub mod pty;
pub mod relay;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use nm_anat::{Fault, FaultConfig, FrameAction, Framer, VirtualAnat};
use nm_config::{Launch, VirtualDeviceSection};
use nm_dynamics::{ArmSimulator, Encoder, SerialChain};

pub use commands::parse_command;
pub use pty::Pty;
pub use relay::{Relay, RelayConfig};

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

/// Run the virtual device until SIGINT/SIGTERM (Ok) or until the pty fails.
pub fn run(args: &DeviceArgs) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity("nm-anat-device");
    let launch = nm_runtime::load_launch(&args.launch)?;
    let file = args.launch.display();
    let (Some(serial), nm_config::Backend::Anat) = (&launch.plant.serial, launch.plant.backend) else {
        bail!("{file}: the virtual ANAT needs backend = \"anat\" and a [plant.serial] section");
    };
    let virt = launch.plant.virtual_device.clone().unwrap_or_default();
    let dev = virtual_anat(&launch, device_faults(&virt, args.fault_rate, launch.run.period)?)
        .with_context(|| file.to_string())?;
    let n = launch.robot().joints();
    let pty = Pty::open().context("cannot open a pseudo-terminal")?;
    publish_path(&pty, args.path_file.as_deref())?;
    // Pacing is the launch file's `[plant.virtual] line_rate` only: the
    // gateway reads the same key to know how soon a reply can come.
    let pace = virt.line_rate;
    let period = launch.run.period;
    eprintln!(
        "anat device: {} cards on {} ({} baud{}{}), T = {period} s",
        n,
        pty.path.display(),
        serial.baud,
        if pace { "" } else { ", no line pacing" },
        if virt.echo { ", echoing each frame" } else { "" }
    );
    let commands = commands::stdin_commands();
    // The device stands for hardware that is always on time: it runs at the
    // mesh's real-time priority when the mesh does, but not on the control
    // CPUs (hardware does not take the controllers' CPU time): it keeps the
    // CPUs it was started on (the launcher's, beside the control CPUs).
    nm_runtime::apply_knobs_beside(&launch, "anat device");
    let mut server = Server::new(dev, n, Pacing::of(&virt, n, serial.baud));
    while !nm_runtime::stop_requested() {
        server.take_commands(&commands);
        server.serve(&pty)?;
    }
    eprintln!("anat device: stopped after {} frames", server.dev.frames());
    match &args.report {
        Some(p) => write_report(p, &server),
        None => Ok(()),
    }
}

/// The virtual device of `launch` in a thread of this process, for tests
/// (the ANAT plant's conformance and start-up tests; at SCHED_FIFO 20
/// where permitted): its tty's path, and the thread. Setting
/// `stop` ends the thread within 100 ms and closes the pty: the device is
/// gone, as a pulled cable.
pub fn spawn_in_thread(
    launch: &Launch,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> anyhow::Result<(String, std::thread::JoinHandle<()>)> {
    let serial = launch.plant.serial.as_ref().context("the virtual ANAT needs a [plant.serial] section")?;
    let virt = launch.plant.virtual_device.clone().unwrap_or_default();
    let dev = virtual_anat(launch, device_faults(&virt, None, launch.run.period)?)?;
    let n = launch.robot().joints();
    let pace = Pacing::of(&virt, n, serial.baud);
    let pty = Pty::open().context("cannot open a pseudo-terminal")?;
    let path = pty.path.display().to_string();
    let thread = std::thread::spawn(move || {
        // Hardware is on time: SCHED_FIFO where permitted (as the relays
        // that stand for an adapter), else normal priority.
        let _ = nm_runtime::set_realtime_priority(20);
        let mut server = Server::new(dev, n, pace);
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            if server.serve(&pty).is_err() {
                break;
            }
        }
    });
    Ok((path, thread))
}

/// The launch file's faults (`[plant.virtual] faults`, and `inject` at plant
/// times turned into frame numbers), the rate replaced by `--fault-rate` if given.
fn device_faults(virt: &VirtualDeviceSection, fault_rate: Option<f64>, period: f64) -> anyhow::Result<FaultConfig> {
    let mut faults = virt.faults.clone();
    if let Some(r) = fault_rate {
        if !(0.0..=1.0).contains(&r) {
            bail!("--fault-rate must be in [0, 1], got {r}");
        }
        faults.rate = r;
    }
    for i in &virt.inject {
        faults.schedule.push(((i.at / period).round() as u64, i.fault));
    }
    Ok(faults)
}

/// The simulated ANAT of the launch file: the robot file's chain, the
/// `[plant]` start state at rest, RK4 with the run's sub-steps, behind the
/// launch file's wires, injecting `faults`.
fn virtual_anat(launch: &Launch, faults: FaultConfig) -> anyhow::Result<VirtualAnat<SerialChain>> {
    let robot = launch.robot();
    let chain = robot.chain().map_err(|e| anyhow::anyhow!("robot {}: {e}", robot.name))?;
    let n = robot.joints();
    // Exact positions: the cards' encoders quantize on the wire.
    let exact = vec![Encoder::with_resolution(None); n];
    let sim = ArmSimulator::new(chain, &launch.q0(), &vec![0.0; n], &exact, launch.run.substeps);
    VirtualAnat::new(sim, launch.anat_wires(), launch.run.period, faults).map_err(|e| anyhow::anyhow!("{e}"))
}

/// Print the tty's path on stdout and, if asked, write it into `path_file`
/// (whole, then renamed: a reader never sees half a path).
fn publish_path(pty: &Pty, path_file: Option<&Path>) -> anyhow::Result<()> {
    println!("{}", pty.path.display());
    std::io::stdout().flush()?;
    if let Some(p) = path_file {
        let tmp = p.with_extension("tmp");
        std::fs::write(&tmp, pty.path.display().to_string())
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, p).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

/// When the device's bytes go out, after the frame that caused them.
#[derive(Clone, Copy, Debug)]
struct Pacing {
    /// Line time of a frame and its reply, waited before each answer (0: no pacing), s.
    reply: f64,
    /// Echo what arrives (`[plant.virtual] echo`), at the line time of the
    /// bytes echoed (0: at once): on a half-duplex bus the echo is the frame
    /// itself crossing the line, so it ends as the frame does and adds no time.
    echo: Option<f64>,
}

impl Pacing {
    fn of(virt: &VirtualDeviceSection, n: usize, baud: u32) -> Self {
        let line = |bytes: f64| if virt.line_rate { bytes } else { 0.0 };
        Self {
            reply: line(nm_anat::exchange_time(n, baud)),
            echo: virt.echo.then(|| line(nm_anat::line_time(1, baud))),
        }
    }
}

/// The device between reads: the model, its framer and the reused buffers.
struct Server {
    dev: VirtualAnat<SerialChain>,
    framer: Framer,
    /// A frame's length, 1 + n bytes.
    frame_len: usize,
    /// Line time of a frame and its reply (0: no pacing), and the echo's, s.
    pace: Pacing,
    buf: [u8; 256],
    reply: Vec<u8>,
    /// The frames one read completed, back to back.
    frames: Vec<u8>,
    /// Frames that drove the plant but were not answered: a newer one was waiting.
    superseded: u64,
    /// Replies written more than 0.5 ms after they were due (this process
    /// was not running), and the most any was, s.
    late_replies: u64,
    max_late: f64,
}

impl Server {
    fn new(dev: VirtualAnat<SerialChain>, n: usize, pace: Pacing) -> Self {
        let frame_len = 1 + n;
        Self {
            dev,
            framer: Framer::new(n),
            frame_len,
            pace,
            buf: [0u8; 256],
            reply: Vec::with_capacity(nm_anat::CARD_BYTES * n + 1),
            frames: Vec::with_capacity(256 + frame_len),
            superseded: 0,
            late_replies: 0,
            max_late: 0.0,
        }
    }

    /// Queue the faults typed on stdin since the last call; report bad lines.
    fn take_commands(&mut self, commands: &mpsc::Receiver<Result<Fault, String>>) {
        while let Ok(c) = commands.try_recv() {
            match c {
                Ok(f) => {
                    eprintln!("anat device: injecting {f:?} into the next reply");
                    self.dev.inject(f);
                }
                Err(e) => eprintln!("anat device: {e}"),
            }
        }
    }

    /// One read of the pty (up to 100 ms, so a stop request is seen), then
    /// every frame it completed: each drives the plant for its period.
    fn serve(&mut self, pty: &Pty) -> anyhow::Result<()> {
        let got = match pty.read_available(&mut self.buf, Duration::from_millis(100)) {
            Ok(k) => k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => return Ok(()),
            Err(e) => return Err(e).context("anat device: reading the pty"),
        };
        let arrived = Instant::now();
        if let Some(per_byte) = self.pace.echo {
            // Every byte on the line comes back, a frame or not, as it crosses it.
            sleep_until(arrived + Duration::from_secs_f64(per_byte * got as f64));
            pty.write_all(&self.buf[..got]).context("anat device: writing the echo")?;
        }
        let frames = &mut self.frames;
        self.framer.push(&self.buf[..got], |f| frames.extend_from_slice(f));
        // Frames that queued up while this process was not running (the
        // host timed out and sent the next): each still drives the plant for
        // its period, but only the newest is answered — a card answers at
        // once or not at all, and a stale answer would misalign the host.
        let newest = (self.frames.len() / self.frame_len).saturating_sub(1);
        for (i, f) in self.frames.chunks_exact(self.frame_len).enumerate() {
            let action = self.dev.on_frame(f, &mut self.reply);
            if i < newest {
                self.superseded += u64::from(action != FrameAction::Ignored);
                continue;
            }
            if let Some(delay) = reply_delay(action) {
                let due = arrived + Duration::from_secs_f64(delay + self.pace.reply);
                sleep_until(due);
                let late = Instant::now().saturating_duration_since(due).as_secs_f64();
                self.max_late = self.max_late.max(late);
                self.late_replies += u64::from(late > 0.5e-3);
                pty.write_all(&self.reply).context("anat device: writing the pty")?;
            }
        }
        self.frames.clear();
        Ok(())
    }

    /// What the device did, for `--report`: frames, ignored bytes, superseded
    /// frames, failed plant steps, injected faults, the last torques applied.
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "frames": self.dev.frames(),
            "ignored_bytes": self.framer.discarded(),
            "truncated_frames": self.framer.truncated(),
            "superseded_frames": self.superseded,
            "late_replies": self.late_replies,
            "max_reply_lateness_ms": self.max_late * 1e3,
            "step_failures": self.dev.step_failures(),
            "injected": format!("{:?}", self.dev.injected()),
            "last_torque": self.dev.applied_torque(),
        })
    }
}

/// Sleep until `due` (at once if it has passed).
fn sleep_until(due: Instant) {
    if let Some(wait) = due.checked_duration_since(Instant::now()) {
        std::thread::sleep(wait);
    }
}

/// How long after the frame the device answers, beyond the line time, s
/// (`None`: it does not answer this frame).
fn reply_delay(action: FrameAction) -> Option<f64> {
    match action {
        FrameAction::Reply => Some(0.0),
        FrameAction::ReplyAfter(d) => Some(d),
        FrameAction::NoReply | FrameAction::Ignored => None,
    }
}

fn write_report(path: &Path, server: &Server) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(&server.summary())? + "\n";
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}
