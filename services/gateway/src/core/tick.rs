//! The tick, once: read the plant → every joint's state → the commands back
//! → mix → apply → the plant state. The gateway (over iceoryx2), `neuromesh
//! sim` (controllers called in-process) and the bench's Unix-socket baseline
//! all run this one loop and differ only in their [`Exchange`]: how states go
//! out, how commands come back, how time passes. So a lockstep mesh and
//! `neuromesh sim` compute the same numbers by construction.

use ipc_types::{command_status, state_flags, JointCommand, JointState, PlantState, MAX_JOINTS};
use nm_dynamics::{Dynamics, SerialChain};
use nm_plant::{Pacing, Plant, PlantFault, Readings};

use super::{CommandMixer, Transition};

/// How a tick's states reach the controllers and their commands come back.
pub trait Exchange {
    /// Tick `k` is about to start: wait for its time (realtime, when the
    /// caller paces the plant; a plant with its own clock paces the tick by
    /// its reading), or refuse to go on (a stop was asked for).
    fn begin(&mut self, k: u64, pacing: Pacing) -> anyhow::Result<()>;
    /// Hand every joint its state of tick `k` (index j = joint j + 1).
    fn send(&mut self, k: u64, states: &[JointState]) -> anyhow::Result<()>;
    /// The commands answering tick `k`, per joint; `None` where a joint's did
    /// not come in time (the mixer gives it its fallback). `got` is all `None`
    /// on entry.
    fn collect(&mut self, k: u64, got: &mut [Option<JointCommand>]) -> anyhow::Result<()>;
    /// Joint j's fallback changed this tick (only called for a change).
    fn transition(&mut self, _k: u64, _j: usize, _t: Transition, _fallback_ticks: u64) {}
    /// Joint j crossed a limit at tick k (an [`ipc_types::limit`] code) by `excess`.
    fn limit(&mut self, _k: u64, _j: usize, _which: u32, _excess: f64) {}
    /// The plant stopped at tick `k` (its motors are already stopped).
    fn plant_fault(&mut self, _k: u64, _fault: &PlantFault) {}
    /// Tick `k` is done: the plant state it produced. The exchange may fill
    /// in what only it knows (round trip, how late it published).
    fn publish(&mut self, out: &mut PlantState) -> anyhow::Result<()>;
}

/// The gateway's side of a run: the plant, the command mixer, the robot
/// file's model (the gravity fallback's: what the controllers are told, not
/// the plant's truth) and the per-tick buffers (allocated once: nothing is
/// allocated per tick).
pub struct Tick {
    plant: Box<dyn Plant>,
    mixer: CommandMixer,
    model: SerialChain,
    readings: Readings,
    /// The last tick's positions and the plant's time of them, for a plant
    /// that measures no velocity.
    q_last: [f64; MAX_JOINTS],
    t_last: f64,
    n: usize,
    period: f64,
    ticks: u64,
    q: [f64; MAX_JOINTS],
    dq: [f64; MAX_JOINTS],
    u: [f64; MAX_JOINTS],
    gravity: [f64; MAX_JOINTS],
    mass: [f64; MAX_JOINTS * MAX_JOINTS],
    states: [JointState; MAX_JOINTS],
    got: [Option<JointCommand>; MAX_JOINTS],
    out: PlantState,
    /// Test hook ([`EncoderSpike`]).
    spike: Option<EncoderSpike>,
    limits: Limits,
}

/// The gateway's limits on the measured state (docs/supervision.md,
/// "Limits"): per joint the robot file's position range less the margin,
/// and its velocity limit; what a crossing does to the run.
#[derive(Debug, Clone)]
struct Limits {
    position: Vec<(f64, f64)>,
    /// The velocity limits (0: none).
    velocity: Vec<f64>,
    /// The robot file's velocity limits (to tell a glitch).
    reach: Vec<f64>,
    effort: Vec<f64>,
    names: Vec<String>,
    policy: nm_config::LimitPolicy,
    /// The velocity limits hold from this tick on.
    velocity_from: u64,
    /// Each joint's last plausible position and its tick, and the period
    /// (to tell a glitch).
    last_ok: Vec<(f64, u64)>,
    period: f64,
    /// A crossing under `Stop`: the run ends after this tick, with this message.
    stop: Option<String>,
}

impl Limits {
    fn of(launch: &nm_config::Launch) -> Self {
        let links = &launch.robot().link;
        Self {
            position: (0..links.len()).map(|j| launch.range_inside(j, 1.0)).collect(),
            velocity: links.iter().map(|l| l.velocity_limit * launch.supervise.velocity_trip).collect(),
            reach: links.iter().map(|l| l.velocity_limit).collect(),
            effort: links.iter().map(|l| l.effort_limit).collect(),
            names: links.iter().map(|l| l.name.clone()).collect(),
            policy: launch.supervise.on_limit,
            velocity_from: (launch.supervise.velocity_from / launch.run.period - 1e-9).ceil().max(0.0) as u64,
            last_ok: vec![(f64::NAN, 0); links.len()],
            period: launch.run.period,
            stop: None,
        }
    }

    /// The limit joint j is past, if any, with by how much and where it
    /// would stop: its velocity limit, or a position limit that the joint
    /// will cross before it can stop — where it gets to braking with `decel`
    /// (rad/s², its whole torque less gravity over its inertia), the stop
    /// distance ahead of `q`.
    fn crossed(&mut self, k: u64, j: usize, q: f64, dq: f64, decel: f64) -> Option<(u32, f64, f64)> {
        // A reading ten times farther from the last plausible one than the
        // joint can move in the time between is a sensor's glitch, not a
        // crossing: its controller rejects it (its plausibility box).
        let (q_ok, k_ok) = self.last_ok[j];
        let reach = 10.0 * self.reach[j] * self.period * (k.saturating_sub(k_ok)).max(1) as f64;
        if self.reach[j] > 0.0 && q_ok.is_finite() && (q - q_ok).abs() > reach {
            return None;
        }
        self.last_ok[j] = (q, k);
        use ipc_types::limit::{POSITION_HIGH, POSITION_LOW, VELOCITY};
        let (lo, hi) = self.position[j];
        let v = if k >= self.velocity_from { self.velocity[j] } else { 0.0 };
        let ahead = if decel > 0.0 { dq * dq.abs() / (2.0 * decel) } else { dq.signum() * f64::INFINITY };
        let stop_at = if dq == 0.0 { q } else { q + ahead };
        if v > 0.0 && dq.abs() > v {
            Some((VELOCITY, dq.abs() - v, stop_at))
        } else if stop_at > hi {
            Some((POSITION_HIGH, (q - hi).max(0.0), stop_at))
        } else if stop_at < lo {
            Some((POSITION_LOW, (lo - q).max(0.0), stop_at))
        } else {
            None
        }
    }
}

/// Test hook (docs/supervision.md, "Testing hooks"):
/// `NEUROMESH_FAULT_ENCODER_SPIKE=J@K@N` adds 1000 (rad, or m) to joint J's
/// reading on the N ticks from tick K, as a glitching encoder would: far
/// outside every controller's plausibility box, so its controller must
/// reject those measurements (and the run report it).
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderSpike {
    /// 0-based joint index.
    pub j: usize,
    pub ticks: std::ops::Range<u64>,
}

impl EncoderSpike {
    /// The spike `spec` (`J@K@N`) asks for, if it parses.
    pub fn parse(spec: &str) -> Option<Self> {
        let mut p = spec.splitn(3, '@').map(|x| x.trim().parse::<u64>().ok());
        let (j, k, n) = (p.next()??, p.next()??, p.next()??);
        (j >= 1 && (j as usize) <= MAX_JOINTS).then(|| Self { j: j as usize - 1, ticks: k..k + n })
    }

    fn from_env() -> Option<Self> {
        let spec = std::env::var("NEUROMESH_FAULT_ENCODER_SPIKE").ok()?;
        let spike = Self::parse(&spec);
        if spike.is_none() {
            eprintln!("gateway: NEUROMESH_FAULT_ENCODER_SPIKE={spec:?} ignored (want J@K@N)");
        }
        spike
    }
}

impl Tick {
    /// The tick of a launch file's run (its joints, period, duration, mixer,
    /// the robot file's model) driving `plant`. Panics if the launch file has
    /// more joints than the wire carries (the launch file's validation
    /// refuses that).
    pub fn new(launch: &nm_config::Launch, plant: Box<dyn Plant>) -> anyhow::Result<Self> {
        let n = launch.joint.len();
        assert!(n <= MAX_JOINTS, "{n} joints: the wire carries at most {MAX_JOINTS}");
        let robot = launch.robot();
        let model = robot.chain().map_err(|e| anyhow::anyhow!("robot {}: {e}", robot.name))?;
        if plant.joints() != n {
            anyhow::bail!("the plant drives {} joints, the launch file has {n}", plant.joints());
        }
        let none =
            JointState { tick: 0, time: 0.0, q: 0.0, dq: 0.0, u_applied: f64::NAN, period: 0.0, joint: 0, flags: 0 };
        Ok(Self {
            plant,
            mixer: super::mixer(launch),
            model,
            readings: Readings::new(n),
            q_last: [f64::NAN; MAX_JOINTS],
            t_last: f64::NAN,
            n,
            period: launch.run.period,
            ticks: launch.ticks(),
            q: [0.0; MAX_JOINTS],
            dq: [0.0; MAX_JOINTS],
            u: [0.0; MAX_JOINTS],
            gravity: [f64::NAN; MAX_JOINTS],
            mass: [0.0; MAX_JOINTS * MAX_JOINTS],
            states: [none; MAX_JOINTS],
            got: [None; MAX_JOINTS],
            out: PlantState::empty(n),
            spike: EncoderSpike::from_env(),
            limits: Limits::of(launch),
        })
    }

    /// Ticks in the run.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Run every tick of the run through `x`, then stop the plant (whatever
    /// ended the run). Err on the first failure: the exchange's, or the
    /// plant's (then `x` has been told, and the message names the tick).
    pub fn run(&mut self, x: &mut impl Exchange) -> anyhow::Result<()> {
        let pacing = self.plant.pacing();
        let ran = (0..self.ticks).try_for_each(|k| {
            x.begin(k, pacing)?;
            self.step(k, x)
        });
        let stopped = self.plant.stop();
        ran?;
        stopped.map_err(|f| anyhow::anyhow!("stopping the plant: {f}"))
    }

    /// The plant failed at tick k: tell `x`, and the error that ends the run.
    fn failed(k: u64, fault: &PlantFault, x: &mut impl Exchange) -> anyhow::Error {
        x.plant_fault(k, fault);
        anyhow::anyhow!("tick {k}: {fault}")
    }

    /// One tick.
    pub fn step(&mut self, k: u64, x: &mut impl Exchange) -> anyhow::Result<()> {
        let n = self.n;
        let time = k as f64 * self.period;
        let last = if k + 1 == self.ticks { state_flags::LAST_TICK } else { 0 };
        if let Err(f) = self.plant.read(&mut self.readings) {
            return Err(Self::failed(k, &f, x));
        }
        let r = &self.readings;
        self.q[..n].copy_from_slice(&r.q);
        // A plant without a velocity sensor: the position's backward
        // difference over the plant's time since the last reading (more
        // than T when a plant with its own clock skipped periods).
        let dt = match r.time - self.t_last {
            dt if dt > 0.0 => dt,
            _ => self.period,
        };
        for j in 0..n {
            self.dq[j] = match r.dq[j] {
                dq if dq.is_finite() => dq,
                _ if self.q_last[j].is_finite() => (r.q[j] - self.q_last[j]) / dt,
                _ => 0.0,
            };
        }
        self.q_last[..n].copy_from_slice(&r.q);
        self.t_last = r.time;
        // A reading more than one period after the last: what a controller
        // predicted one period ahead cannot be checked against it, so it is
        // flagged as a controller must not learn from (STALE).
        let plant_skipped = r.skipped > 0;
        let skipped = if plant_skipped { state_flags::STALE } else { 0 };
        if let Some(spike) = self.spike.as_ref().filter(|s| s.j < n && s.ticks.contains(&k)) {
            self.q[spike.j] += 1000.0;
        }
        self.check_limits(k, x);
        for j in 0..n {
            let mut flags = if self.readings.fresh[j] { last | skipped } else { last | state_flags::STALE };
            if self.mixer.tripped(j) {
                flags |= state_flags::LIMIT;
            }
            let u_applied = if k == 0 { f64::NAN } else { self.u[j] };
            let (q, dq, period, joint) = (self.q[j], self.dq[j], self.period, j as u32 + 1);
            self.states[j] = JointState { tick: k, time, q, dq, u_applied, period, joint, flags };
        }
        x.send(k, &self.states[..n])?;
        self.got[..n].fill(None);
        x.collect(k, &mut self.got[..n])?;
        let o = &mut self.out;
        o.q_meas[..n].copy_from_slice(&self.q[..n]);
        o.dq_meas[..n].copy_from_slice(&self.dq[..n]);
        if !self.plant.truth(&mut o.q[..n], &mut o.dq[..n]) {
            o.q[..n].copy_from_slice(&self.q[..n]);
            o.dq[..n].copy_from_slice(&self.dq[..n]);
        }
        for j in 0..n {
            let c = self.got[j];
            let a = self.mixer.select(j, c.map(|c| c.u), self.q[j], self.dq[j], self.gravity[j]);
            self.u[j] = a.u;
            o.u[j] = a.u;
            o.chi1[j] = c.map_or(f64::NAN, |c| c.chi1);
            o.chi2[j] = c.map_or(f64::NAN, |c| c.chi2);
            o.surface[j] = c.map_or(f64::NAN, |c| c.surface);
            o.status[j] = c.map_or(command_status::NO_COMMAND, |c| c.status) as u8;
            o.ident_error[j] = c.map_or(f64::NAN, |c| c.ident_error);
            o.trace_p[j] = c.map_or(f64::NAN, |c| c.trace_p);
            o.weight_norm[j] = c.map_or(f64::NAN, |c| c.weight_norm);
            o.mode[j] = a.mode;
            o.misses[j] = self.mixer.misses(j);
            if a.transition != Transition::None {
                x.transition(k, j, a.transition, self.mixer.fallback_ticks(j));
            }
        }
        let skipped = if plant_skipped { state_flags::PLANT_SKIPPED } else { 0 };
        (o.tick, o.time, o.flags, o.round_trip_ns, o.publish_late_ns, o.wait_past_deadline_ns) =
            (k, time, last | skipped, 0, 0, 0);
        o.bad_replies[..n].copy_from_slice(&self.readings.bad);
        o.current[..n].copy_from_slice(&self.readings.current);
        if let Err(f) = self.plant.write(&self.u[..n]) {
            return Err(Self::failed(k, &f, x));
        }
        x.publish(&mut self.out)?;
        match self.limits.stop.take() {
            Some(why) => anyhow::bail!("tick {k}: {why}"),
            None => Ok(()),
        }
    }

    /// Put every joint past one of its limits on its limit law (once: it
    /// stays there), tell `x`, and under `on_limit = "stop"` end the run
    /// after this tick.
    fn check_limits(&mut self, k: u64, x: &mut impl Exchange) {
        let n = self.n;
        // The robot file's inertia and gravity here: how fast each joint can stop.
        self.model.mass_matrix(&self.q[..n], &mut self.mass[..n * n]);
        self.model.gravity(&self.q[..n], &mut self.gravity[..n]);
        for j in 0..n {
            if self.mixer.tripped(j) {
                continue;
            }
            let decel = (self.limits.effort[j] - self.gravity[j].abs()) / self.mass[j * n + j];
            let Some((which, excess, stop_at)) = self.limits.crossed(k, j, self.q[j], self.dq[j], decel) else {
                continue;
            };
            // The joint's inertia lies between 1 / (M^-1)_jj (the rest of the
            // arm free) and M_jj (the rest held): the law brakes on the
            // larger and holds on the smaller (docs/supervision.md, "Limits").
            let inertia = (1.0 / self.model.inverse_mass_diagonal(&self.q[..n], j), self.mass[j * n + j]);
            let dir = self.dq[j].signum();
            self.mixer.trip(j, dir, self.limits.position[j], inertia, self.period);
            x.limit(k, j, which, excess);
            if self.limits.policy == nm_config::LimitPolicy::Stop && self.limits.stop.is_none() {
                let unit = if which == ipc_types::limit::VELOCITY { "rad/s" } else { "rad" };
                // Inside its range but too fast to stop in it: say so, with
                // where braking at full torque would end.
                let what = if which != ipc_types::limit::VELOCITY && excess == 0.0 {
                    format!(
                        "{} (braking with its whole torque, {decel:.1} rad/s^2, it would stop at {stop_at:.4} rad)",
                        ipc_types::limit::crossing(which, excess)
                    )
                } else {
                    format!("{} {unit}", ipc_types::limit::crossing(which, excess))
                };
                self.limits.stop = Some(format!(
                    "joint {} ({}) {what} (q = {:.4}, dq = {:.4}); its limit law holds it, and the run stops \
                     ([supervise] on_limit = \"stop\"; \"hold\" keeps the others going)",
                    j + 1,
                    self.limits.names[j],
                    self.q[j],
                    self.dq[j],
                ));
            }
        }
    }
}
