//! The baseline a hand-rolled multi-process design would be: the same plant,
//! controllers, mixing and reference as the mesh, one process per joint, but
//! over plain Unix-domain datagram sockets (one per process) instead of
//! iceoryx2. For `neuromesh bench` only (`transport` = "uds").
//!
//! Per tick the gateway side sends each joint a datagram with its state and
//! reference window and waits (poll) for every joint's command datagram —
//! one send and one wake-up each way, like the mesh's critical path.

use std::os::fd::AsRawFd;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{bail, Context};
use ipc_types::{state_flags, JointCommand, JointState, PlantState};
use nm_config::{ClockMode, Launch};
use nm_gateway::core::{Exchange, Tick};
use nm_joint::step::{build_controller, Stepper};
use nm_runtime::{monotonic_ns, Histogram};

/// Wire: tick, q, dq, u_applied, period, x1d[3], flags — 8 little-endian 8-byte words.
const STATE_LEN: usize = 64;
/// Wire: tick, u.
const COMMAND_LEN: usize = 16;

/// Arguments of the hidden `nm-bench uds-joint`.
#[derive(Debug, Clone, clap::Args)]
pub struct UdsJointArgs {
    #[arg(long)]
    pub launch: PathBuf,
    #[arg(long)]
    pub joint: u32,
    /// Socket folder (the gateway's socket is `gw`, this joint's `j<joint>`).
    #[arg(long)]
    pub dir: PathBuf,
}

fn words<const N: usize>(b: &[u8]) -> [f64; N] {
    std::array::from_fn(|i| f64::from_le_bytes(b[8 * i..8 * i + 8].try_into().unwrap()))
}

/// A joint controller over a datagram socket, until the last tick.
pub fn joint(args: &UdsJointArgs) -> anyhow::Result<()> {
    let launch = nm_runtime::load_launch(&args.launch)?;
    let j = args.joint as usize;
    let mut stepper = Stepper::new(build_controller(&launch, j - 1)?, args.joint);
    let me = args.dir.join(format!("j{j}"));
    let _ = std::fs::remove_file(&me);
    let sock = UnixDatagram::bind(&me).with_context(|| format!("bind {}", me.display()))?;
    sock.connect(args.dir.join("gw")).context("connect to the gateway socket")?;
    sock.send(&[0u8; 1]).context("hello")?; // "ready"
    let knobs = nm_runtime::apply_run_knobs(&launch, &format!("uds joint {j}"));
    let mut buf = [0u8; STATE_LEN];
    let mut newer = [0u8; STATE_LEN];
    loop {
        sock.set_nonblocking(false)?;
        let n = sock.recv(&mut buf)?;
        // Like the mesh's latest-value state service: answer the newest state.
        sock.set_nonblocking(true)?;
        while let Ok(m) = sock.recv(&mut newer) {
            if m == STATE_LEN {
                buf = newer;
            }
        }
        if n != STATE_LEN {
            continue;
        }
        let [tick, q, dq, u_applied, period, r0, r1, r2] = words::<8>(&buf);
        let tick = tick.to_bits();
        let s = JointState { tick, time: 0.0, q, dq, u_applied, period, joint: args.joint, flags: 0 };
        let c = stepper.step(&s, [r0, r1, r2]);
        let mut out = [0u8; COMMAND_LEN];
        out[..8].copy_from_slice(&tick.to_le_bytes());
        out[8..].copy_from_slice(&c.u.to_le_bytes());
        let _ = sock.send(&out); // a full gateway queue: this command is late anyway
        if u_applied.is_infinite() {
            // The gateway's "last tick" marker; the teardown off the control
            // CPUs, as the mesh's controllers do.
            knobs.leave();
            return Ok(());
        }
    }
}

/// Run the UDS mesh of a launch file; round-trip histogram, ticks/s, worst misses.
pub fn run(launch: &Launch, resolved: &Path, dir: &Path) -> anyhow::Result<(Histogram, f64, u64)> {
    let n = launch.joint.len();
    std::fs::create_dir_all(dir)?;
    let gw_path = dir.join("gw");
    let _ = std::fs::remove_file(&gw_path);
    let gw = UnixDatagram::bind(&gw_path).context("bind the gateway socket")?;
    let exe = std::env::current_exe()?;
    let mut children: Vec<Child> = (1..=n)
        .map(|j| {
            Command::new(&exe)
                .args(["uds-joint", "--joint", &j.to_string(), "--launch"])
                .arg(resolved)
                .arg("--dir")
                .arg(dir)
                .stdin(Stdio::null())
                .spawn()
        })
        .collect::<Result<_, _>>()
        .context("cannot start the UDS joints")?;
    let mut hello = [0u8; 1];
    for _ in 0..n {
        gw.recv(&mut hello)?;
    }
    let result = drive(launch, &gw, dir);
    for c in children.iter_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    let _ = std::fs::remove_dir_all(dir);
    result
}

/// The gateway's side of the UDS mesh: the one tick ([`Tick`]) with its
/// states and commands carried by datagrams.
struct Sockets<'a> {
    gw: &'a UnixDatagram,
    joints: Vec<PathBuf>,
    trajectory: nm_trajectory::Trajectory,
    period: f64,
    realtime: bool,
    start: u64,
    period_ns: u64,
    deadline_ns: u64,
    /// This tick's due time and when it began.
    due: u64,
    t0: u64,
    latency: Histogram,
    worst_misses: u64,
}

impl Exchange for Sockets<'_> {
    fn begin(&mut self, k: u64, _pacing: nm_plant::Pacing) -> anyhow::Result<()> {
        self.due = self.start + k * self.period_ns;
        if self.realtime {
            nm_runtime::sleep_until_ns(self.due);
        }
        self.t0 = monotonic_ns();
        Ok(())
    }

    fn send(&mut self, k: u64, states: &[JointState]) -> anyhow::Result<()> {
        for (j, s) in states.iter().enumerate() {
            let w = self.trajectory.window(j, k, self.period).expect("checked at parse");
            let ua = if s.flags & state_flags::LAST_TICK != 0 { f64::INFINITY } else { s.u_applied };
            let vals = [f64::from_bits(k), s.q, s.dq, ua, s.period, w[0], w[1], w[2]];
            let mut b = [0u8; STATE_LEN];
            for (i, v) in vals.iter().enumerate() {
                b[8 * i..8 * i + 8].copy_from_slice(&v.to_le_bytes());
            }
            // A full queue means the joint is behind: it misses this tick.
            let _ = self.gw.send_to(&b, &self.joints[j]);
        }
        Ok(())
    }

    fn collect(&mut self, k: u64, got: &mut [Option<JointCommand>]) -> anyhow::Result<()> {
        let limit = if self.realtime {
            (self.due + self.deadline_ns).max(self.t0 + self.deadline_ns / 2)
        } else {
            self.t0 + 2_000_000_000
        };
        if collect(self.gw, k, limit, got)? {
            self.latency.add(monotonic_ns() - self.t0);
        } else if !self.realtime {
            bail!("uds mesh: a joint was silent for 2 s at tick {k}");
        }
        Ok(())
    }

    fn publish(&mut self, out: &mut PlantState) -> anyhow::Result<()> {
        // The misses are cumulative: the last tick's are the run's.
        if out.flags & state_flags::LAST_TICK != 0 {
            let n = self.joints.len();
            self.worst_misses = out.misses[..n].iter().copied().max().unwrap_or(0) as u64;
        }
        Ok(())
    }
}

fn drive(launch: &Launch, gw: &UnixDatagram, dir: &Path) -> anyhow::Result<(Histogram, f64, u64)> {
    let n = launch.joint.len();
    let period = launch.run.period;
    let mut tick = Tick::new(launch, nm_plant_sim::open(launch)?)?;
    let mut x = Sockets {
        gw,
        joints: (1..=n).map(|j| dir.join(format!("j{j}"))).collect(),
        trajectory: launch.trajectory(),
        period,
        realtime: launch.run.clock == ClockMode::Realtime,
        start: 0,
        period_ns: (period * 1e9) as u64,
        deadline_ns: (launch.run.deadline * period * 1e9) as u64,
        due: 0,
        t0: 0,
        latency: Histogram::new(),
        worst_misses: 0,
    };
    let _knobs = nm_runtime::apply_run_knobs(launch, "uds gateway");
    x.start = monotonic_ns();
    tick.run(&mut x)?;
    let secs = (monotonic_ns() - x.start) as f64 / 1e9;
    Ok((x.latency, tick.ticks() as f64 / secs, x.worst_misses))
}

/// Receive every joint's command of tick k until `limit`; whether all came.
fn collect(gw: &UnixDatagram, k: u64, limit: u64, got: &mut [Option<JointCommand>]) -> anyhow::Result<bool> {
    gw.set_nonblocking(true)?;
    let mut b = [0u8; 32];
    loop {
        while let Ok((len, from)) = gw.recv_from(&mut b) {
            let Some(j) = from.as_pathname().and_then(joint_of) else { continue };
            if len == COMMAND_LEN && u64::from_le_bytes(b[..8].try_into().unwrap()) == k && j < got.len() {
                got[j] = Some(JointCommand::torque(k, j as u32 + 1, f64::from_le_bytes(b[8..16].try_into().unwrap())));
            }
        }
        if got.iter().all(Option::is_some) {
            return Ok(true);
        }
        if monotonic_ns() >= limit {
            return Ok(false);
        }
        nm_runtime::wait_readable_until(gw.as_raw_fd(), limit);
    }
}

/// "…/j3" → joint index 2.
fn joint_of(p: &Path) -> Option<usize> {
    p.file_name()?.to_str()?.strip_prefix('j')?.parse::<usize>().ok()?.checked_sub(1)
}
