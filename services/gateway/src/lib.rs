//! The gateway: owns the clock and the plant. Each tick it publishes every
//! joint's measured state, waits for every joint's command (or the deadline),
//! applies them and steps the plant (docs/ARCHITECTURE.md, "The tick").

#![forbid(unsafe_code)]

pub mod core;
mod ipc;

use anyhow::bail;
use ipc_types::{process_kind, JointCommand, JointState, Mesh, PlantState, MAX_JOINTS};
use nm_config::{ClockMode, Launch};
use nm_plant::{Pacing, Plant};
use std::time::Duration;

use nm_runtime::{monotonic_ns, sleep_until_ns, stop_requested, MeshArgs, WaitEnd};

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

/// The plant a launch file names, from its backend's crate: the one place
/// backends are chosen (a new backend is one crate and one line here).
/// `mesh`: the gateway's (an outside plant's services live on it); `port`:
/// the ANAT's serial port instead of the launch file's.
pub fn open_plant(launch: &Launch, mesh: Option<&Mesh>, port: Option<&str>) -> anyhow::Result<Box<dyn Plant>> {
    use nm_config::Backend;
    Ok(match launch.plant.backend {
        Backend::Sim => nm_plant_sim::open(launch)?,
        Backend::Anat => Box::new(nm_plant_anat::AnatPlant::open(launch, port)?),
        Backend::External => match mesh {
            Some(mesh) => Box::new(nm_plant_external::ExternalPlant::open(launch, mesh)?),
            None => bail!("backend = \"external\" needs a mesh (`neuromesh run`): the outside plant joins it"),
        },
    })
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
    let path = ipc_types::mesh::tick_signal_path(&args.mesh.mesh);
    let signal = nm_runtime::TickSignal::for_launch(&launch, &path, true, "gateway")?;
    let ports = Ports::open(&mesh, n, signal)?;
    // The plant before the mesh: an outside plant's services must be there
    // for it to join (the ANAT reads its start position at the first tick).
    let plant = open_plant(&launch, Some(&mesh), args.port.as_deref())?;
    let mut tick = core::Tick::new(&launch, plant)?;
    let _announcement = mesh.announce(process_kind::GATEWAY, 0)?;
    wait_for_mesh(&ports, &launch, args.startup_timeout)?;
    // The first tick's connections and page faults now, not in tick 0.
    ports.connect();
    nm_runtime::prefault();
    let _knobs = nm_runtime::apply_run_knobs(&launch, "gateway");
    tick.run(&mut Gateway::new(&launch, &ports))
}

/// Wait until every joint controller and the reference generator are up.
fn wait_for_mesh(ports: &Ports, launch: &nm_config::Launch, timeout_s: f64) -> anyhow::Result<()> {
    let n = launch.joint.len();
    let (mut joints, mut reference) = (vec![false; n], false);
    let waited = nm_runtime::wait_for(
        Duration::from_secs_f64(timeout_s),
        |left| {
            let _ = ports.ready_in.timed_wait(|_| {}, left.min(Duration::from_millis(100)));
        },
        || {
            ports.collect_ready(&mut joints, &mut reference)?;
            Ok((reference && joints.iter().all(|&r| r)).then_some(()))
        },
    );
    match waited {
        Ok(()) => Ok(()),
        Err(WaitEnd::Stopped) => bail!("gateway: stopped while waiting for the mesh"),
        Err(WaitEnd::Failed(e)) => Err(e),
        Err(WaitEnd::TimedOut(_)) => {
            let missing: Vec<String> = joints
                .iter()
                .enumerate()
                .filter(|(_, r)| !**r)
                .map(|(j, _)| match launch.joint_host(j).filter(|h| Some(*h) != launch.gateway_host()) {
                    Some(h) => format!(
                        "joint {} (on host {h}: is `neuromesh run … --host {h}` running there, and its link up?)",
                        j + 1
                    ),
                    None => format!("joint {}", j + 1),
                })
                .chain((!reference).then(|| "reference".to_string()))
                .collect();
            bail!("gateway: after {timeout_s} s still waiting for {}", missing.join(", "));
        }
    }
}

/// The mesh's side of the tick ([`core::Tick`]): states out and commands
/// back over iceoryx2, the clock (realtime: absolute period boundaries), the
/// deadline or the lockstep watchdog.
struct Gateway<'a> {
    ports: &'a Ports,
    clock: ClockMode,
    start_ns: u64,
    period_ns: u64,
    deadline_ns: u64,
    watchdog_ns: u64,
    spin_ns: u64,
    /// This tick's start: its period boundary (realtime) or when it began (lockstep).
    tick_start: u64,
    /// When this tick's states went out.
    sent: u64,
    /// States out to the last command in, if all came in this tick (else 0).
    rtt: u64,
    /// Realtime: how long past its deadline this tick's wait ended, if it ran to it (else 0).
    past_deadline: u64,
    /// Lockstep: this tick's commands were found by the once-a-period look, not a wake-up.
    timed_look: bool,
}

impl<'a> Gateway<'a> {
    fn new(launch: &Launch, ports: &'a Ports) -> Self {
        let period_ns = (launch.run.period * 1e9).round() as u64;
        Self {
            ports,
            clock: launch.run.clock,
            start_ns: monotonic_ns(),
            period_ns,
            deadline_ns: (launch.run.deadline * period_ns as f64) as u64,
            watchdog_ns: (launch.run.watchdog * 1e9) as u64,
            spin_ns: (launch.run.spin_us * 1e3) as u64,
            tick_start: 0,
            sent: 0,
            rtt: 0,
            past_deadline: 0,
            timed_look: false,
        }
    }
}

impl core::Exchange for Gateway<'_> {
    fn begin(&mut self, k: u64, pacing: Pacing) -> anyhow::Result<()> {
        if stop_requested() {
            bail!("gateway: stopped by signal at tick {k}");
        }
        self.tick_start = match (self.clock, pacing) {
            // The plant's clock: the tick starts when its reading is in (at `send`).
            (_, Pacing::Plant) => 0,
            (ClockMode::Realtime, Pacing::Caller) => {
                let t = self.start_ns + k * self.period_ns;
                sleep_until_ns(t);
                t
            }
            (ClockMode::Lockstep, Pacing::Caller) => monotonic_ns(),
        };
        Ok(())
    }

    fn send(&mut self, _k: u64, states: &[JointState]) -> anyhow::Result<()> {
        self.sent = monotonic_ns();
        if self.tick_start == 0 {
            self.tick_start = self.sent;
        }
        self.ports.send_states(states)
    }

    /// Wait for every joint's command of tick k. Realtime: until the tick's
    /// deadline, then the missing joints fall back. Lockstep: until the
    /// watchdog, then the mesh stops with an error naming the silent joints.
    fn collect(&mut self, k: u64, got: &mut [Option<JointCommand>]) -> anyhow::Result<()> {
        // Realtime: due `deadline` after the period boundary; but if the
        // gateway itself published late, the controllers still get half the
        // deadline from the moment they were sent their state.
        let start = monotonic_ns();
        let limit = match self.clock {
            ClockMode::Realtime => (self.tick_start + self.deadline_ns).max(start + self.deadline_ns / 2),
            ClockMode::Lockstep => self.tick_start + self.watchdog_ns,
        };
        let spin_until = start + self.spin_ns;
        // Lockstep: the commands are also looked at once a period, woken or
        // not. A controller killed between publishing its command and
        // counting it in leaves the count short for good; this look finds
        // the command a period later, not at the watchdog (2 s) or whenever
        // its restarted successor answers.
        let look_every = match self.clock {
            ClockMode::Lockstep => self.period_ns.max(1),
            ClockMode::Realtime => u64::MAX,
        };
        let mut next_look = start.saturating_add(look_every);
        (self.rtt, self.past_deadline, self.timed_look) = (0, 0, false);
        loop {
            // Read the wake-up's state before looking at the commands, so a
            // command that lands after the look also changes what the sleep
            // below compares against (no lost wake-up).
            let seen = self.ports.wakeup_seen();
            let now = monotonic_ns();
            let last_look = now >= limit || stop_requested();
            let counted = self.ports.worth_looking(seen, got.len());
            let timed = now >= next_look;
            // With the futex the count says when every joint has answered:
            // the commands are looked at then (and once more at the deadline,
            // or once a period in lockstep, for a controller that died
            // between its command and its count), not on every wake-up.
            if last_look || timed || counted {
                for (j, slot) in got.iter_mut().enumerate() {
                    if slot.is_none() {
                        *slot = self.ports.take_command(j, k)?;
                    }
                }
                if got.iter().all(Option::is_some) {
                    self.rtt = monotonic_ns() - self.sent;
                    self.timed_look = timed && !counted;
                    return Ok(());
                }
                if timed {
                    next_look = now.saturating_add(look_every);
                    // A controller restarted while this tick waits gets the
                    // tick's state from the service's history, which iceoryx2
                    // delivers when the publisher updates its connections
                    // (else at its next send: never, in lockstep).
                    for (j, slot) in got.iter().enumerate() {
                        if slot.is_none() {
                            self.ports.offer_state(j);
                        }
                    }
                }
            }
            if last_look {
                if self.clock == ClockMode::Realtime {
                    self.past_deadline = now.saturating_sub(limit);
                }
                break;
            }
            if now < spin_until {
                std::hint::spin_loop();
                continue;
            }
            self.ports.wait_for_commands(seen, limit.min(next_look));
        }
        if self.clock == ClockMode::Lockstep && !stop_requested() {
            let silent: Vec<String> =
                got.iter().enumerate().filter(|(_, c)| c.is_none()).map(|(j, _)| format!("joint {}", j + 1)).collect();
            bail!(
                "gateway: lockstep watchdog: no command from {} for tick {k} within {:.1} s",
                silent.join(", "),
                self.watchdog_ns as f64 / 1e9
            );
        }
        Ok(())
    }

    fn transition(&mut self, k: u64, j: usize, t: Transition, fallback_ticks: u64) {
        self.ports.report(k, j, t, fallback_ticks);
    }

    fn limit(&mut self, k: u64, j: usize, which: u32, excess: f64) {
        self.ports.limit(k, j, which, excess);
    }

    fn plant_fault(&mut self, k: u64, fault: &nm_plant::PlantFault) {
        self.ports.plant_fault(k, fault);
    }

    fn publish(&mut self, out: &mut PlantState) -> anyhow::Result<()> {
        out.round_trip_ns = self.rtt;
        out.wait_past_deadline_ns = self.past_deadline;
        if self.timed_look {
            out.flags |= ipc_types::state_flags::FOUND_BY_TIMED_LOOK;
        }
        out.publish_late_ns =
            if self.clock == ClockMode::Realtime { self.sent.saturating_sub(self.tick_start) } else { 0 };
        self.ports.publish_plant(*out)
    }
}
