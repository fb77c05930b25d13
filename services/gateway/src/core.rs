//! The gateway's testable core, no IPC: the tick ([`Tick`], the one loop every
//! driver of a run calls), which torque each joint gets this tick (its
//! controller's, or its fallback; [`CommandMixer`]), the actuator limit. The
//! plant is any [`nm_plant::Plant`].

use nm_config::Fallback;

mod tick;
pub use tick::{Exchange, Tick};

/// How one joint is driven when its controller is silent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointDrive {
    /// Actuator limit (N m or N).
    pub limit: f64,
    pub fallback: Fallback,
    /// PD gains of the brake and gravity fallbacks.
    pub kp: f64,
    pub kd: f64,
}

/// Who has a joint this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    /// Its controller's commands are applied.
    Controller,
    /// Missed up to `grace` ticks in a row: the last applied torque is held,
    /// and the controller's next command is taken as it is (it never stopped:
    /// it saw the held torque as applied).
    Grace { missed: u32 },
    /// The fallback is applied; `valid` consecutive valid commands have come in since.
    Fallback { q_hold: f64, u_bias: f64, valid: u32 },
    /// The applied torque slews from the fallback's to the controller's.
    Handover,
    /// A limit was crossed: the limit law has the joint for the rest of the
    /// run, whatever its controller sends (see [`CommandMixer::trip`]).
    Limit { q_hold: f64, dir: f64, braking: bool, brake: f64, kp: f64, kd: f64 },
}

/// What changed for a joint this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    None,
    /// Its command missed the deadline: the fallback took over this tick.
    FallbackEngaged,
    /// The hand-over back to its controller is complete.
    ControlRestored,
}

/// One joint's torque this tick and how it was chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    pub u: f64,
    /// [`ipc_types::joint_mode`] value.
    pub mode: u8,
    pub transition: Transition,
}

/// Per-joint liveness at tick granularity: a joint whose command missed the
/// tick's deadline gets its fallback at once; the others are untouched. For
/// the first `grace` missed ticks the fallback holds the last applied torque
/// (no step; a command that comes back then is applied at once — the
/// controller saw the held torque as applied and is in step). Past the grace
/// the joint's configured law (brake, gravity, zero, hold) takes over; then,
/// when its controller has sent `handback_ticks` valid commands in a row, the
/// applied torque slews to the controller's command by at most
/// `handback_step × limit` per tick (the documented bump bound), and the
/// controller has the joint again once the two meet.
#[derive(Debug, Clone)]
pub struct CommandMixer {
    drives: Vec<JointDrive>,
    mode: Vec<Mode>,
    /// Per joint, where the limit law may hold it (the gateway's limits).
    range: Vec<(f64, f64)>,
    last: Vec<f64>,
    misses: Vec<u32>,
    fallback_ticks: Vec<u64>,
    grace: u32,
    handback_ticks: u32,
    step: f64,
}

impl CommandMixer {
    pub fn new(drives: &[JointDrive], grace: u32, handback_ticks: u32, handback_step: f64) -> Self {
        let n = drives.len();
        Self {
            drives: drives.to_vec(),
            mode: vec![Mode::Controller; n],
            range: vec![(f64::NEG_INFINITY, f64::INFINITY); n],
            last: vec![0.0; n],
            misses: vec![0; n],
            fallback_ticks: vec![0; n],
            grace,
            handback_ticks,
            step: handback_step,
        }
    }

    /// Whether joint `j` needs the model's gravity torque this tick.
    pub fn needs_gravity(&self, j: usize) -> bool {
        matches!(self.mode[j], Mode::Limit { .. })
            || (self.drives[j].fallback == Fallback::Gravity && self.mode[j] != Mode::Controller)
    }

    /// Joint `j` crossed a limit, going the way of `dir` (+1 up its range,
    /// -1 down), its inertia between `inertia.0` (1/(M^-1)_jj: the rest of
    /// the arm free) and `inertia.1` (M_jj: the rest held) at period
    /// `period`: from this tick its limit law has it for good — the model's
    /// gravity torque and a damping that stops the joint within a few
    /// periods (kd T / M_jj = 0.3, at most the joint's whole torque), then,
    /// from where it stopped (inside `range`), a critically damped PD on the
    /// smaller inertia, which cannot overshoot (kd T / M = 0.3; both at
    /// least the joint's brake gains).
    pub fn trip(&mut self, j: usize, dir: f64, range: (f64, f64), inertia: (f64, f64), period: f64) {
        let d = self.drives[j];
        let brake = d.kd.max(0.3 * inertia.1 / period);
        let kd = d.kd.max(0.3 * inertia.0 / period);
        let kp = d.kp.max(kd * kd / (4.0 * inertia.0));
        self.mode[j] = Mode::Limit { q_hold: f64::NAN, dir: dir.signum(), braking: true, brake, kp, kd };
        self.range[j] = range;
    }

    /// Whether joint `j` is on its limit law.
    pub fn tripped(&self, j: usize) -> bool {
        matches!(self.mode[j], Mode::Limit { .. })
    }

    /// The torque joint `j` gets this tick from its `command` (None: missed
    /// the deadline; a non-finite command counts as missed), its measured
    /// position and velocity, and the model's gravity torque (NaN if unknown).
    pub fn select(&mut self, j: usize, command: Option<f64>, q: f64, dq: f64, gravity: f64) -> Applied {
        let d = self.drives[j];
        let command = command.filter(|u| u.is_finite()).map(|u| u.clamp(-d.limit, d.limit));
        let last = self.last[j];
        use ipc_types::joint_mode::{CONTROLLER, FALLBACK, HANDOVER, LIMIT};
        let (mode, transition, u, code) = match (self.mode[j], command) {
            // At once, no slew: the joint is heading out of its range.
            (Mode::Limit { q_hold, dir, braking, brake, kp, kd }, _) => {
                let g = if gravity.is_finite() { gravity } else { 0.0 };
                let (lo, hi) = self.range[j];
                let braking = braking && dq * dir > 0.0;
                // Held where it first stopped.
                let q_hold = if !braking && q_hold.is_nan() { q.clamp(lo, hi) } else { q_hold };
                let pd = if braking { -brake * dq } else { -kp * (q - q_hold) - kd * dq };
                let u = (g + pd).clamp(-d.limit, d.limit);
                let m = Mode::Limit { q_hold, dir, braking, brake, kp, kd };
                (m, Transition::None, if u.is_finite() { u } else { 0.0 }, LIMIT)
            }
            (Mode::Controller, Some(c)) | (Mode::Grace { .. }, Some(c)) => {
                let t = if matches!(self.mode[j], Mode::Grace { .. }) {
                    Transition::ControlRestored
                } else {
                    Transition::None
                };
                (Mode::Controller, t, c, CONTROLLER)
            }
            (Mode::Controller, None) if self.grace > 0 => {
                (Mode::Grace { missed: 1 }, Transition::FallbackEngaged, last, FALLBACK)
            }
            (Mode::Grace { missed }, None) if missed < self.grace => {
                (Mode::Grace { missed: missed + 1 }, Transition::None, last, FALLBACK)
            }
            (Mode::Controller, None) | (Mode::Handover, None) | (Mode::Grace { .. }, None) => {
                let m = Mode::Fallback { q_hold: q, u_bias: last, valid: 0 };
                let engaged =
                    if self.mode[j] == Mode::Controller { Transition::FallbackEngaged } else { Transition::None };
                // After the grace, the fallback law starts from the torque held so far.
                (m, engaged, self.slew(j, self.fallback_torque(j, m, q, dq, gravity)), FALLBACK)
            }
            (Mode::Fallback { q_hold, u_bias, valid }, c) => {
                let valid = if c.is_some() { valid + 1 } else { 0 };
                let m = Mode::Fallback { q_hold, u_bias, valid };
                let u = self.slew(j, self.fallback_torque(j, m, q, dq, gravity));
                let next = if valid >= self.handback_ticks { Mode::Handover } else { m };
                (next, Transition::None, u, FALLBACK)
            }
            (Mode::Handover, Some(c)) => {
                let u = self.slew(j, c);
                let done = u == c;
                let (next, t) = if done {
                    (Mode::Controller, Transition::ControlRestored)
                } else {
                    (Mode::Handover, Transition::None)
                };
                (next, t, u, HANDOVER)
            }
        };
        self.misses[j] += u32::from(command.is_none());
        self.fallback_ticks[j] += u64::from(code != CONTROLLER);
        self.mode[j] = mode;
        self.last[j] = u;
        Applied { u, mode: code, transition }
    }

    /// The fallback law's torque (before slewing), within the limit.
    fn fallback_torque(&self, j: usize, m: Mode, q: f64, dq: f64, gravity: f64) -> f64 {
        let d = self.drives[j];
        let Mode::Fallback { q_hold, u_bias, .. } = m else { return self.last[j] };
        let pd = -d.kp * (q - q_hold) - d.kd * dq;
        let u = match d.fallback {
            Fallback::Hold => u_bias,
            Fallback::Brake => u_bias + pd,
            Fallback::Gravity if gravity.is_finite() => gravity + pd,
            Fallback::Gravity => u_bias + pd,
            Fallback::Zero => 0.0,
        };
        if u.is_finite() {
            u.clamp(-d.limit, d.limit)
        } else {
            u_bias
        }
    }

    /// Move from the last applied torque toward `target` by at most step × limit.
    fn slew(&self, j: usize, target: f64) -> f64 {
        let max = self.step * self.drives[j].limit;
        let last = self.last[j];
        last + (target - last).clamp(-max, max)
    }

    /// Deadline misses of joint `j` so far.
    pub fn misses(&self, j: usize) -> u32 {
        self.misses[j]
    }

    /// Ticks joint `j` was not (fully) under its controller.
    pub fn fallback_ticks(&self, j: usize) -> u64 {
        self.fallback_ticks[j]
    }
}

/// The mixer a launch file configures: per joint its actuator limit,
/// fallback and brake gains; the run's hand-back settings.
pub fn mixer(launch: &nm_config::Launch) -> CommandMixer {
    let limits = launch.robot().effort_limits();
    let drives: Vec<JointDrive> = launch
        .joint
        .iter()
        .zip(limits)
        .map(|(j, limit)| JointDrive {
            limit,
            fallback: j.fallback,
            kp: j.brake_kp.unwrap_or(0.0),
            kd: j.brake_kd.unwrap_or(0.0),
        })
        .collect();
    CommandMixer::new(&drives, launch.run.grace_ticks, launch.run.handback_ticks, launch.run.handback_step)
}

#[cfg(test)]
mod tests;
