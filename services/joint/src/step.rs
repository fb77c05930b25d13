//! The controller process's testable step: wire messages in, wire message out.

use ipc_types::mesh::REFERENCE_BUFFER;
use ipc_types::{command_status, get_str, put_str, state_flags, JointCommand, JointState, ReferenceWindow};
use ipc_types::{TuneReply, TuneRequest};
use nm_config::{Launch, Scheme};
use nm_control::{Dnbc, Dnbs, Gain, JointController, Measurement, Reference, Status};

/// The controller the launch file gives joint `j` (0-based).
pub fn build_controller(launch: &Launch, j: usize) -> anyhow::Result<Box<dyn JointController + Send>> {
    match launch.joint[j].scheme {
        Scheme::Dnbc => {
            let cfg = launch.dnbc_config(j).map_err(|e| anyhow::anyhow!("missing [joint.{}]", e.key()))?;
            Ok(Box::new(Dnbc::new(cfg)?))
        }
        Scheme::Dnbs => {
            let cfg = launch.dnbs_config(j).map_err(|e| anyhow::anyhow!("missing [joint.{}]", e.key()))?;
            Ok(Box::new(Dnbs::new(cfg)?))
        }
        Scheme::Pid => Ok(Box::new(nm_control::Pid::new(launch.pid_config(j)?)?)),
    }
}

/// The reference windows received ahead of the plant, by tick (fixed size, no allocation per tick).
pub struct ReferenceRing {
    slots: Vec<Option<ReferenceWindow>>,
    newest: Option<u64>,
}

impl Default for ReferenceRing {
    fn default() -> Self {
        Self::new()
    }
}

impl ReferenceRing {
    pub fn new() -> Self {
        Self { slots: vec![None; REFERENCE_BUFFER], newest: None }
    }

    pub fn insert(&mut self, w: ReferenceWindow) {
        let i = (w.tick % REFERENCE_BUFFER as u64) as usize;
        self.slots[i] = Some(w);
        self.newest = self.newest.max(Some(w.tick));
    }

    /// The latest tick a window has arrived for.
    pub fn newest(&self) -> Option<u64> {
        self.newest
    }

    /// The window of `tick`, if it has arrived.
    pub fn get(&self, tick: u64) -> Option<[f64; 3]> {
        let i = (tick % REFERENCE_BUFFER as u64) as usize;
        self.slots[i].filter(|w| w.tick == tick).map(|w| w.x1d)
    }
}

/// A controller plus what the process remembers between ticks.
pub struct Stepper {
    controller: Box<dyn JointController + Send>,
    joint: u32,
    last_tick: Option<u64>,
    /// Times ticks were skipped (resynchronizations).
    pub gaps: u64,
    /// The last state answered was stale (held, not measured).
    last_stale: bool,
    /// Stale states answered without learning.
    pub stale: u64,
    /// The last torque sent (what a tick without a reference holds).
    last_u: f64,
}

impl Stepper {
    pub fn new(controller: Box<dyn JointController + Send>, joint: u32) -> Self {
        Self { controller, joint, last_tick: None, gaps: 0, last_stale: false, stale: 0, last_u: 0.0 }
    }

    /// The controller (for snapshots).
    pub fn controller(&self) -> &dyn JointController {
        self.controller.as_ref()
    }

    /// Whether `tick` is one this controller has not answered yet.
    pub fn is_new(&self, tick: u64) -> bool {
        self.last_tick.is_none_or(|t| tick > t)
    }

    /// Take the gain change `r` before the step of `tick` (a tick boundary:
    /// the command of `tick` is the first computed with it); the reply says
    /// so, or why it was refused (the controller unchanged).
    pub fn tune(&mut self, r: &TuneRequest, tick: u64) -> TuneReply {
        let key = get_str(&r.key);
        let gains = self.controller.gains();
        let mut reply = TuneReply { ok: 0, gain: 0, tick, value: f64::NAN, previous: f64::NAN, message: put_str("") };
        let Some(gain) = Gain::parse(&key).filter(|g| gains.contains(g)) else {
            reply.message = put_str(&format!("no gain {key:?}; this controller's are {}", Gain::names(gains)));
            return reply;
        };
        reply.gain = gain.code();
        reply.previous = self.controller.gain(gain).unwrap_or(f64::NAN);
        match self.controller.set_gain(gain, r.value) {
            Ok(()) => reply.ok = 1,
            Err(e) => reply.message = put_str(&e.to_string()),
        }
        reply.value = self.controller.gain(gain).unwrap_or(f64::NAN);
        reply
    }

    /// Compute the command answering `state` with reference window `x1d`.
    ///
    /// If ticks were skipped since the last answered one (this process was
    /// too late and the gateway moved on), the controller is resynchronized
    /// first: it must not learn across the gap. Likewise for a state marked
    /// stale, and the one after it.
    pub fn step(&mut self, state: &JointState, x1d: [f64; 3]) -> JointCommand {
        match self.last_tick {
            Some(t) if state.tick != t + 1 => {
                self.controller.resync();
                self.gaps += 1;
            }
            // A (re)started controller joining a running mesh: nothing pending to learn from.
            None if state.tick > 0 => self.controller.resync(),
            _ => {}
        }
        // A held reading, or the first fresh one after it (the pending
        // prediction was made from the held one): control, but learn nothing.
        // The gateway's limit law has the joint: what it does is not the
        // controller's, so it is no more to learn from than a held reading.
        let stale = state.flags & (state_flags::STALE | state_flags::LIMIT) != 0;
        if stale || self.last_stale {
            self.controller.resync();
        }
        self.stale += u64::from(stale);
        self.last_stale = stale;
        let m = Measurement { q: state.q, dq: state.dq, applied: state.u_applied };
        let out = self.controller.step(m, Reference(x1d), state.period);
        self.last_tick = Some(state.tick);
        self.last_u = out.u;
        JointCommand {
            tick: state.tick,
            u: out.u,
            chi1: out.chi1,
            chi2: out.chi2,
            ident_error: out.ident_error,
            surface: out.surface,
            trace_p: self.controller.trace_p(),
            weight_norm: self.controller.weight_norm(),
            joint: self.joint,
            status: match out.status {
                Status::Ok => command_status::OK,
                Status::MeasurementRejected => command_status::MEASUREMENT_REJECTED,
            },
        }
    }

    /// Answer `state` without its reference window (it did not come in
    /// time): the last torque held, status NO_REFERENCE, nothing learned —
    /// the controller is resynchronized, so its next step learns nothing
    /// from a prediction this tick never checked.
    pub fn hold(&mut self, state: &JointState) -> JointCommand {
        self.controller.resync();
        self.last_tick = Some(state.tick);
        self.last_stale = false;
        JointCommand {
            status: command_status::NO_REFERENCE,
            trace_p: self.controller.trace_p(),
            weight_norm: self.controller.weight_norm(),
            ..JointCommand::torque(state.tick, self.joint, self.last_u)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wire_keys_are_the_controllers_gains() {
        let names: Vec<&str> = Gain::ALL.iter().map(|g| g.name()).collect();
        assert_eq!(names, ipc_types::GAIN_KEYS);
        for g in Gain::ALL {
            assert_eq!(ipc_types::gain_key(g.code()), g.name());
        }
    }

    #[test]
    fn a_gain_change_is_taken_at_a_tick_boundary_or_refused_unchanged() {
        let mut s = Stepper::new(build_controller(&launch(), 1).unwrap(), 2);
        for k in 0..10 {
            s.step(&state(k, 0.0), [0.0; 3]);
        }
        let r = s.tune(&TuneRequest::new("k1", 1.5), 10);
        assert_eq!((r.ok, r.gain, r.value), (0, Gain::K1.code(), 0.95), "{}", get_str(&r.message));
        assert!(get_str(&r.message).contains("|k1| < 1"), "{}", get_str(&r.message));
        let r = s.tune(&TuneRequest::new("kp", 1.0), 10);
        assert_eq!((r.ok, r.gain), (0, 0));
        assert!(get_str(&r.message).contains("k1, k2, ekf1.q"), "{}", get_str(&r.message));
        let r = s.tune(&TuneRequest::new("k2", 0.3), 10);
        assert_eq!((r.ok, r.tick, r.previous, r.value), (1, 10, 0.5, 0.3));
        assert_eq!(s.controller().gain(Gain::K2), Some(0.3));
    }

    #[test]
    fn a_state_without_its_reference_holds_the_last_torque_and_learns_nothing() {
        let mut s = Stepper::new(build_controller(&launch(), 0).unwrap(), 1);
        let mut u = 0.0;
        for k in 0..10 {
            u = s.step(&state(k, 0.01 * k as f64), [0.2; 3]).u;
        }
        let held = s.hold(&state(10, 0.1));
        assert_eq!((held.tick, held.joint, held.status), (10, 1, command_status::NO_REFERENCE));
        assert_eq!(held.u, u, "the last torque held");
        assert!(held.chi1.is_nan() && held.ident_error.is_nan(), "nothing identified: {held:?}");
        assert!(!s.is_new(10), "tick 10 is answered");
        // The next tick is a step again, not a gap.
        let next = s.step(&state(11, 0.11), [0.2; 3]);
        assert_eq!((next.status, s.gaps), (command_status::OK, 0));
    }

    #[test]
    fn ring_returns_only_the_matching_tick() {
        let mut r = ReferenceRing::new();
        let w = |tick| ReferenceWindow { tick, x1d: [tick as f64; 3], joint: 1, _reserved: 0 };
        r.insert(w(5));
        assert_eq!(r.get(5), Some([5.0; 3]));
        assert_eq!(r.get(6), None);
        r.insert(w(5 + REFERENCE_BUFFER as u64));
        assert_eq!(r.get(5), None, "overwritten by the window one lap later");
    }

    fn launch() -> Launch {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch/two_dof.toml");
        nm_runtime::load_launch(&path).unwrap()
    }

    fn state(tick: u64, q: f64) -> JointState {
        JointState {
            tick,
            time: tick as f64 * 0.0025,
            q,
            dq: 0.0,
            u_applied: f64::NAN,
            period: 0.0025,
            joint: 1,
            flags: 0,
        }
    }

    #[test]
    fn a_skipped_tick_resynchronizes_instead_of_learning_across_the_gap() {
        let mut s = Stepper::new(build_controller(&launch(), 0).unwrap(), 1);
        for k in 0..10 {
            s.step(&state(k, 0.0), [0.0; 3]);
        }
        assert_eq!(s.gaps, 0);
        let c = s.step(&state(15, 0.02), [0.0; 3]);
        assert_eq!(s.gaps, 1);
        // No identification error is learned from a prediction five periods old.
        assert!(c.ident_error.abs() < 0.02, "ident error {} spans the gap", c.ident_error);
        assert!(c.u.is_finite() && c.u.abs() <= 150.0);
        assert!(!s.is_new(15) && s.is_new(16));
    }

    #[test]
    fn a_stale_reading_and_the_one_after_it_are_not_learned_from() {
        let run = |stale_at: Option<u64>| {
            let mut s = Stepper::new(build_controller(&launch(), 0).unwrap(), 1);
            let mut errors = Vec::new();
            for k in 0..12u64 {
                let mut st = state(k, 0.001 * k as f64);
                if Some(k) == stale_at {
                    // Held at the previous reading, flagged.
                    st = JointState { q: 0.001 * (k - 1) as f64, flags: state_flags::STALE, ..st };
                }
                errors.push(s.step(&st, [0.0; 3]).ident_error);
            }
            (s.stale, errors)
        };
        let (none, clean) = run(None);
        let (one, held) = run(Some(6));
        assert_eq!((none, one), (0, 1));
        // Up to the stale tick the runs are the same; at it and the next
        // nothing is learned (no identification error: no pending prediction).
        assert_eq!(clean[..6], held[..6]);
        assert_eq!((held[6], held[7]), (0.0, 0.0), "{held:?}");
        assert!(clean[6] != 0.0 && clean[7] != 0.0, "{clean:?}");
    }
}
