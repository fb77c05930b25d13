//! The gateway: owns the clock and the plant. Each tick it publishes every
//! joint's measured state, waits for every joint's command (or the deadline),
//! applies them and steps the plant (docs/ARCHITECTURE.md, "The tick").

#![forbid(unsafe_code)]

pub mod anat;
pub mod core;
mod ipc;

use anyhow::bail;
use ipc_types::{process_kind, state_flags, JointState, Mesh, PlantState, MAX_JOINTS};
use nm_config::{ClockMode, Launch};
use nm_dynamics::{ArmSimulator, Encoder};
use nm_runtime::{monotonic_ns, sleep_until_ns, stop_requested, until, MeshArgs};

use crate::core::{CommandMixer, Plant};
pub use crate::core::Transition;
use crate::ipc::Ports;

/// Arguments of `neuromesh gateway` (started by `neuromesh run`).
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub mesh: MeshArgs,
    /// How long to wait for every process to announce itself, s.
    #[arg(long, default_value_t = 30.0)]
    pub startup_timeout: f64,
    /// The ANAT's serial port, instead of the launch file's `plant.serial.port`
    /// (the launcher passes the virtual device's tty here).
    #[arg(long)]
    pub port: Option<String>,
}

/// What this gateway drives: the ANAT over its serial port for `backend =
/// "anat"`, else the simulated plant.
pub fn gateway_plant(launch: &Launch, port: Option<&str>) -> anyhow::Result<Box<dyn Plant>> {
    match (&launch.plant.backend, &launch.plant.serial) {
        (nm_config::Backend::Anat, Some(serial)) => {
            let port = port.unwrap_or(&serial.port);
            if port == nm_config::VIRTUAL_PORT {
                bail!("plant.serial.port = \"virtual\": the launcher starts the virtual device and passes its tty with --port");
            }
            Ok(Box::new(anat::AnatPlant::open(launch, port)?))
        }
        _ => build_plant(launch),
    }
}

/// The simulated plant a launch file names: the robot's serial chain, its
/// encoders, the `[plant]` initial state, RK4 with the run's sub-steps.
pub fn build_plant(launch: &Launch) -> anyhow::Result<Box<dyn Plant>> {
    let robot = launch.robot();
    let chain = robot.chain().map_err(|e| anyhow::anyhow!("robot {}: {e}", robot.name))?;
    let encoders: Vec<Encoder> = robot.encoder_resolutions().into_iter().map(Encoder::with_resolution).collect();
    let n = robot.joints();
    Ok(Box::new(ArmSimulator::new(chain, &launch.q0(), &vec![0.0; n], &encoders, launch.run.substeps)))
}

/// Run the gateway until the launch file's duration is done (Ok) or something fails.
pub fn run(args: &Args) -> anyhow::Result<()> {
    nm_runtime::install_stop_handler();
    nm_runtime::set_process_identity("nm-gateway");
    let launch = args.mesh.load()?;
    let n = launch.joint.len();
    if n > MAX_JOINTS {
        bail!("{}: {n} joints, the wire carries at most {MAX_JOINTS}", args.mesh.launch.display());
    }
    let mesh = Mesh::join(&args.mesh.mesh, "gateway")?;
    let ports = Ports::open(&mesh, n)?;
    let _announcement = mesh.announce(process_kind::GATEWAY, 0)?;
    wait_for_mesh(&ports, n, args.startup_timeout)?;
    let mut gw = Gateway::new(&launch, gateway_plant(&launch, args.port.as_deref())?);
    nm_runtime::apply_run_knobs(&launch, "gateway");
    gw.run(&ports)
}

/// Wait until every joint controller and the reference generator are up.
fn wait_for_mesh(ports: &Ports, n: usize, timeout_s: f64) -> anyhow::Result<()> {
    let give_up = monotonic_ns() + (timeout_s * 1e9) as u64;
    let (mut joints, mut reference) = (vec![false; n], false);
    loop {
        ports.collect_ready(&mut joints, &mut reference)?;
        if reference && joints.iter().all(|&r| r) {
            return Ok(());
        }
        let now = monotonic_ns();
        if stop_requested() {
            bail!("gateway: stopped while waiting for the mesh");
        }
        if now >= give_up {
            let missing: Vec<String> = joints
                .iter()
                .enumerate()
                .filter(|(_, r)| !**r)
                .map(|(j, _)| format!("joint {}", j + 1))
                .chain((!reference).then(|| "reference".to_string()))
                .collect();
            bail!("gateway: after {timeout_s} s still waiting for {}", missing.join(", "));
        }
        let _ = ports.ready_in.timed_wait(|_| {}, until(give_up, now).min(std::time::Duration::from_millis(100)));
    }
}

struct Gateway {
    plant: Box<dyn Plant>,
    mixer: CommandMixer,
    n: usize,
    period: f64,
    ticks: u64,
    clock: ClockMode,
    deadline_ns: u64,
    watchdog_ns: u64,
    period_ns: u64,
    spin_ns: u64,
}

/// Per-tick buffers, allocated once.
struct TickData {
    q: [f64; MAX_JOINTS],
    dq: [f64; MAX_JOINTS],
    u: [f64; MAX_JOINTS],
    gravity: [f64; MAX_JOINTS],
    got: [Option<ipc_types::JointCommand>; MAX_JOINTS],
    out: PlantState,
}

impl Gateway {
    fn new(launch: &Launch, plant: Box<dyn Plant>) -> Self {
        let n = launch.joint.len();
        let period_ns = (launch.run.period * 1e9).round() as u64;
        Self {
            plant,
            mixer: core::mixer(launch),
            n,
            period: launch.run.period,
            ticks: launch.ticks(),
            clock: launch.run.clock,
            deadline_ns: (launch.run.deadline * period_ns as f64) as u64,
            watchdog_ns: (launch.run.watchdog * 1e9) as u64,
            period_ns,
            spin_ns: (launch.run.spin_us * 1e3) as u64,
        }
    }

    fn run(&mut self, ports: &Ports) -> anyhow::Result<()> {
        let mut d = TickData {
            q: [0.0; MAX_JOINTS],
            dq: [0.0; MAX_JOINTS],
            u: [0.0; MAX_JOINTS],
            gravity: [f64::NAN; MAX_JOINTS],
            got: [None; MAX_JOINTS],
            out: PlantState::empty(self.n),
        };
        let start = monotonic_ns();
        for k in 0..self.ticks {
            if stop_requested() {
                bail!("gateway: stopped by signal at tick {k}");
            }
            let tick_start = match self.clock {
                ClockMode::Realtime => {
                    let t = start + k * self.period_ns;
                    sleep_until_ns(t);
                    t
                }
                ClockMode::Lockstep => monotonic_ns(),
            };
            self.tick(k, tick_start, ports, &mut d)?;
        }
        Ok(())
    }

    /// One tick: publish states, collect commands, apply, step, publish the plant.
    fn tick(&mut self, k: u64, tick_start: u64, ports: &Ports, d: &mut TickData) -> anyhow::Result<()> {
        let n = self.n;
        let time = k as f64 * self.period;
        let flags = if k + 1 == self.ticks { state_flags::LAST_TICK } else { 0 };
        self.plant.read(self.period, &mut d.q[..n], &mut d.dq[..n]);
        let sent = monotonic_ns();
        for j in 0..n {
            let u_applied = if k == 0 { f64::NAN } else { d.u[j] };
            let flags = if self.plant.fresh(j) { flags } else { flags | state_flags::STALE };
            let s = JointState { tick: k, time, q: d.q[j], dq: d.dq[j], u_applied, period: self.period, joint: j as u32 + 1, flags };
            ports.send_state(j, s)?;
        }
        let all_in = self.collect(k, tick_start, ports, &mut d.got[..n])?;
        let rtt = if all_in { monotonic_ns() - sent } else { 0 };
        let o = &mut d.out;
        o.q_meas[..n].copy_from_slice(&d.q[..n]);
        o.dq_meas[..n].copy_from_slice(&d.dq[..n]);
        self.plant.truth(&mut o.q[..n], &mut o.dq[..n]);
        if (0..n).any(|j| self.mixer.needs_gravity(j)) && !self.plant.gravity(&d.q[..n], &mut d.gravity[..n]) {
            d.gravity[..n].fill(f64::NAN);
        }
        for j in 0..n {
            let a = self.mixer.select(j, d.got[j].map(|c| c.u), d.q[j], d.dq[j], d.gravity[j]);
            d.u[j] = a.u;
            o.u[j] = a.u;
            o.chi1[j] = d.got[j].map_or(f64::NAN, |c| c.chi1);
            o.ident_error[j] = d.got[j].map_or(f64::NAN, |c| c.ident_error);
            o.trace_p[j] = d.got[j].map_or(f64::NAN, |c| c.trace_p);
            o.weight_norm[j] = d.got[j].map_or(f64::NAN, |c| c.weight_norm);
            o.mode[j] = a.mode;
            o.misses[j] = self.mixer.misses(j);
            ports.report(k, j, a.transition, self.mixer.fallback_ticks(j));
        }
        (o.tick, o.time, o.round_trip_ns, o.flags) = (k, time, rtt, flags);
        o.publish_late_ns = if self.clock == ClockMode::Realtime { sent.saturating_sub(tick_start) } else { 0 };
        self.plant.bad_replies(&mut o.bad_replies[..n]);
        if let Err(fault) = self.plant.apply(&d.u[..n], self.period) {
            ports.plant_fault(k, &fault);
            bail!("gateway: tick {k}: {fault}");
        }
        ports.publish_plant(*o)
    }

    /// Wait for every joint's command of tick k. Realtime: until the tick's
    /// deadline, then the missing joints fall back. Lockstep: until the
    /// watchdog, then the mesh stops with an error naming the silent joints.
    /// Returns whether all commands arrived.
    fn collect(&self, k: u64, tick_start: u64, ports: &Ports, got: &mut [Option<ipc_types::JointCommand>]) -> anyhow::Result<bool> {
        got.fill(None);
        // Realtime: due `deadline` after the period boundary; but if the
        // gateway itself published late, the controllers still get half the
        // deadline from the moment they were sent their state.
        let start = monotonic_ns();
        let limit = match self.clock {
            ClockMode::Realtime => (tick_start + self.deadline_ns).max(start + self.deadline_ns / 2),
            ClockMode::Lockstep => tick_start + self.watchdog_ns,
        };
        let spin_until = start + self.spin_ns;
        loop {
            let signalled = ports.drain_commands_event();
            for (j, slot) in got.iter_mut().enumerate() {
                if slot.is_none() {
                    *slot = ports.take_command(j, k)?;
                }
            }
            if got.iter().all(Option::is_some) {
                return Ok(true);
            }
            let now = monotonic_ns();
            if now >= limit || stop_requested() {
                break;
            }
            if now < spin_until {
                std::hint::spin_loop();
                continue;
            }
            // Sleep only after a drain that found nothing (see wait_for_commands).
            if signalled == 0 {
                ports.wait_for_commands(limit);
            }
        }
        if self.clock == ClockMode::Lockstep && !stop_requested() {
            let silent: Vec<String> = got.iter().enumerate().filter(|(_, c)| c.is_none()).map(|(j, _)| format!("joint {}", j + 1)).collect();
            bail!("gateway: lockstep watchdog: no command from {} for tick {k} within {:.1} s", silent.join(", "), self.watchdog_ns as f64 / 1e9);
        }
        Ok(false)
    }
}

