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

    /// Keep `w` unless its tick's slot holds a higher revision of it (a
    /// revision and the windows it replaces may arrive in either order).
    pub fn insert(&mut self, w: ReferenceWindow) {
        let i = (w.tick % REFERENCE_BUFFER as u64) as usize;
        if self.slots[i].is_none_or(|held| w.replaces(&held)) {
            self.slots[i] = Some(w);
        }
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

/// The shortest rejoin path, s: a joint back a hair from its reference
/// (one missed deadline) returns over this, not in one period.
pub const REJOIN_MIN_S: f64 = 0.1;

/// How a joint rejoins its reference ([`Stepper::with_rejoin`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RejoinConfig {
    /// The held offset's peak shrinking speed, rad/s or m/s (0: no path, the law chases the gap).
    pub speed: f64,
    /// The range the offset reference keeps to (the robot file's less two
    /// limit margins: inside the gateway's limits by one), and the width of
    /// the knee it bends into before either end (0: no range).
    pub range: (f64, f64),
    pub knee: f64,
}

impl RejoinConfig {
    /// No path: the law chases the gap.
    pub const OFF: Self = Self { speed: 0.0, range: (f64::NEG_INFINITY, f64::INFINITY), knee: 0.0 };

    /// At `speed`, with no range.
    pub fn speed(speed: f64) -> Self {
        Self { speed, ..Self::OFF }
    }
}

/// The joint's offset from its reference window `x1d` (positions at tick,
/// tick+1, tick+2): in position, and in velocity (the reference's by its
/// forward difference over `period`).
fn offset_from(q: f64, dq: f64, x1d: [f64; 3], period: f64) -> (f64, f64) {
    (q - x1d[0], dq - (x1d[1] - x1d[0]) / period)
}

/// A joint's way back to its reference after ticks it was not controlled
/// (docs/supervision.md, "Rejoin"): the reference plus an offset that
/// starts at the joint's offset from it, in position and velocity, and
///
/// * stops the offset's velocity over [`REJOIN_MIN_S`] (a quintic to rest
///   relative to the reference): the joint takes up the reference's own
///   velocity, with no step in either;
/// * then shrinks the held offset to zero with the quintic smooth step σ
///   over `duration`, chosen so that its speed, σ' |gap|, peaks at the
///   rejoin speed (1.875 |gap| / duration);
/// * inside the joint's range: the offset reference approaches the range
///   less two limit margins smoothly (an exponential knee one margin wide,
///   no step in position or velocity) instead of crossing it.
///
/// So the joint's speed is at most its own at the start or the reference's,
/// plus the rejoin speed. (Two earlier forms failed: an offset decaying over
/// the whole path kept the joint's speed relative to the reference for all
/// of it and carried a held joint away from a moving reference; a stop of
/// the joint's absolute velocity blended into the reference made the blend
/// up to 1.76x as fast as a moving reference — 8.6 rad/s on the 2-DOF elbow
/// in kill/restart cycles against its reference's 4.5.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rejoin {
    /// The tick the path starts at.
    pub from: u64,
    /// How long the path takes, s.
    pub duration: f64,
    /// The held offset's shrinking speed at its peak, rad/s (or m/s): the
    /// rejoin speed, or less for a gap the shortest path closes slower.
    pub peak_speed: f64,
    /// The offset held once its velocity is stopped, rad (or m).
    pub gap: f64,
    period: f64,
    /// The offset while its velocity stops: `d0 + v0 s + c3 s^3 + c4 s^4 + c5 s^5`, s < REJOIN_MIN_S.
    d0: f64,
    v0: f64,
    c: [f64; 3],
    /// The range the offset reference keeps to, and the knee's width.
    range: (f64, f64),
    knee: f64,
}

impl Rejoin {
    /// The path from the measured `q`, `dq` at `tick` onto the reference
    /// window `x1d` (positions at tick, tick+1, tick+2) as `cfg` says; None
    /// if not finite or `cfg` is off.
    pub fn plan(tick: u64, (q, dq): (f64, f64), x1d: [f64; 3], period: f64, cfg: RejoinConfig) -> Option<Self> {
        let (d0, v0) = offset_from(q, dq, x1d, period);
        let RejoinConfig { speed, range, knee } = cfg;
        if !(d0.is_finite() && v0.is_finite() && speed > 0.0 && period > 0.0) {
            return None;
        }
        let t = REJOIN_MIN_S;
        // From (d0, v0, 0) to (d0 + v0 t / 2, 0, 0) over t.
        let (d, v) = (v0 * t / 2.0, v0);
        let c = [
            (10.0 * d - 6.0 * v * t) / t.powi(3),
            (-15.0 * d + 8.0 * v * t) / t.powi(4),
            (6.0 * d - 3.0 * v * t) / t.powi(5),
        ];
        let gap = d0 + d;
        let duration = (1.875 * gap.abs() / speed).max(2.0 * REJOIN_MIN_S);
        let knee = if knee.is_finite() && knee > 0.0 { knee } else { 0.0 };
        Some(Self {
            from: tick,
            duration,
            peak_speed: 1.875 * gap.abs() / duration,
            gap,
            period,
            d0,
            v0,
            c,
            range,
            knee,
        })
    }

    /// The offset `s` seconds into the path.
    fn offset(&self, s: f64) -> f64 {
        let u = (s / self.duration).clamp(0.0, 1.0);
        let sigma = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
        let s = s.min(REJOIN_MIN_S);
        let c = &self.c;
        let held = self.d0 + s * (self.v0 + s * s * (c[0] + s * (c[1] + s * c[2])));
        (1.0 - sigma) * held
    }

    /// `y` kept inside the range: unchanged up to a knee short of either
    /// end, then approaching the end exponentially (continuous in value and
    /// slope). A reference already past the knee is left as it is.
    fn inside(&self, y: f64, x: f64) -> f64 {
        let ((lo, hi), w) = (self.range, self.knee);
        if !(w > 0.0 && lo.is_finite() && hi.is_finite() && hi - lo > 2.0 * w) {
            return y;
        }
        if y > x && y > hi - w {
            let start = (hi - w).max(x);
            let room = hi - start;
            if room <= 0.0 {
                return y.min(x.max(hi));
            }
            start + room * (1.0 - (-(y - start) / room).exp())
        } else if y < x && y < lo + w {
            let start = (lo + w).min(x);
            let room = start - lo;
            if room <= 0.0 {
                return y.max(x.min(lo));
            }
            start - room * (1.0 - (-(start - y) / room).exp())
        } else {
            y
        }
    }

    /// The reference to track at `tick`, whose reference is `x`.
    pub fn blend(&self, tick: u64, x: f64) -> f64 {
        let y = x + self.offset(tick.saturating_sub(self.from) as f64 * self.period);
        self.inside(y, x)
    }

    /// Whether the path is over by `tick` (the reference itself from then on).
    pub fn done(&self, tick: u64) -> bool {
        tick >= self.from && (tick - self.from) as f64 * self.period >= self.duration
    }
}

/// Whether a joint back under its controller is off its reference by more
/// than its law should close on its own: by more than the rejoin speed
/// covers in [`REJOIN_ON_REFERENCE`] periods, or moving relative to it
/// faster than the rejoin speed. (A path for a joint still on a moving
/// reference starts with the stop of its own velocity, up to 0.025 v off
/// it: more than a missed deadline or two moves it.)
fn off_its_reference(state: &JointState, x1d: [f64; 3], speed: f64) -> bool {
    let (gap, rel) = offset_from(state.q, state.dq, x1d, state.period);
    !(gap.abs() <= speed * state.period * REJOIN_ON_REFERENCE && rel.abs() <= speed)
}

/// See [`off_its_reference`]: ten periods (25 mrad on the 2-DOF arm at its
/// default rejoin speed, 1 rad/s; 10 mrad on the ANAT's modules).
const REJOIN_ON_REFERENCE: f64 = 10.0;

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
    /// How the joint rejoins its reference ([`Stepper::with_rejoin`]).
    rejoin_cfg: RejoinConfig,
    /// The rejoin path being followed, if any.
    rejoin: Option<Rejoin>,
    /// A rejoin planned and not yet told ([`Stepper::take_rejoin`]).
    rejoin_new: bool,
}

impl Stepper {
    pub fn new(controller: Box<dyn JointController + Send>, joint: u32) -> Self {
        Self {
            controller,
            joint,
            last_tick: None,
            gaps: 0,
            last_stale: false,
            stale: 0,
            last_u: 0.0,
            rejoin_cfg: RejoinConfig::OFF,
            rejoin: None,
            rejoin_new: false,
        }
    }

    /// After ticks it did not control (skipped, or before a restart into a
    /// running mesh), the joint rejoins its reference along a [`Rejoin`]
    /// path as `cfg` says (a speed that is not finite and > 0: off, the law
    /// chases the gap).
    pub fn with_rejoin(mut self, cfg: RejoinConfig) -> Self {
        let on = cfg.speed.is_finite() && cfg.speed > 0.0;
        self.rejoin_cfg = if on { cfg } else { RejoinConfig::OFF };
        self
    }

    /// The rejoin path planned since the last call, once (for the event).
    pub fn take_rejoin(&mut self) -> Option<Rejoin> {
        std::mem::take(&mut self.rejoin_new).then_some(self.rejoin).flatten()
    }

    /// The rejoin path being followed, if any.
    pub fn rejoin(&self) -> Option<&Rejoin> {
        self.rejoin.as_ref()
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
        let rejoining = match self.last_tick {
            Some(t) if state.tick != t + 1 => {
                self.controller.resync();
                self.gaps += 1;
                true
            }
            // A (re)started controller joining a running mesh: nothing pending to learn from.
            None if state.tick > 0 => {
                self.controller.resync();
                true
            }
            _ => false,
        };
        // Back after ticks another law had the joint: the way back to the
        // reference is planned from where the joint is, not chased — unless
        // the joint is still on it (a missed deadline or two), where a path
        // from its stop would only throw it off a moving reference.
        let cfg = self.rejoin_cfg;
        if rejoining && cfg.speed > 0.0 && off_its_reference(state, x1d, cfg.speed) {
            self.rejoin = Rejoin::plan(state.tick, (state.q, state.dq), x1d, state.period, cfg);
            self.rejoin_new = self.rejoin.is_some();
        }
        let x1d = match self.rejoin {
            Some(r) if r.done(state.tick) => {
                self.rejoin = None;
                x1d
            }
            Some(r) => [0, 1, 2].map(|i| r.blend(state.tick + i as u64, x1d[i])),
            None => x1d,
        };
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
        let w = |tick| ReferenceWindow { tick, x1d: [tick as f64; 3], joint: 1, revision: 0 };
        r.insert(w(5));
        assert_eq!(r.get(5), Some([5.0; 3]));
        assert_eq!(r.get(6), None);
        r.insert(w(5 + REFERENCE_BUFFER as u64));
        assert_eq!(r.get(5), None, "overwritten by the window one lap later");
    }

    #[test]
    fn a_ring_keeps_each_ticks_highest_revision_in_whatever_order_they_arrive() {
        let mut r = ReferenceRing::new();
        let w = |tick, revision| ReferenceWindow { tick, x1d: [revision as f64; 3], joint: 1, revision };
        r.insert(w(9, 0));
        r.insert(w(9, 2));
        assert_eq!(r.get(9), Some([2.0; 3]), "a revision replaces the plan's window");
        // A top-up of the older plan sent before the revision, taken after it.
        r.insert(w(9, 1));
        assert_eq!(r.get(9), Some([2.0; 3]), "an older revision never replaces a newer one");
        r.insert(w(9, 2));
        assert_eq!(r.get(9), Some([2.0; 3]), "the same revision again (a restarted generator)");
        // A later lap's window replaces whatever revision the slot held.
        r.insert(w(9 + REFERENCE_BUFFER as u64, 0));
        assert_eq!((r.get(9), r.get(9 + REFERENCE_BUFFER as u64)), (None, Some([0.0; 3])));
    }

    #[test]
    fn a_rejoin_path_starts_at_the_joint_and_ends_on_the_reference_within_the_rejoin_speed() {
        let t = 0.0025;
        // Held still 3.6 rad above a reference at rest at 0; then moving at 0.4 rad/s.
        for dq in [0.0, 0.4] {
            let r = Rejoin::plan(100, (3.6, dq), [0.0; 3], t, RejoinConfig::speed(0.5)).unwrap();
            assert!((r.duration - 1.875 * 3.6 / 0.5).abs() < 0.1, "{r:?}");
            assert!((r.blend(100, 0.0) - 3.6).abs() < 1e-12, "starts where the joint is");
            let v0 = (r.blend(101, 0.0) - r.blend(100, 0.0)) / t;
            assert!((v0 - dq).abs() < 0.01, "starts at the joint's velocity {dq}: {v0}");
            let ticks = (r.duration / t).ceil() as u64;
            let path: Vec<f64> = (0..=ticks + 10).map(|i| r.blend(100 + i, 0.0)).collect();
            let peak = path.windows(2).map(|w| ((w[1] - w[0]) / t).abs()).fold(0.0, f64::max);
            assert!(peak <= 0.5 + dq + 1e-3, "peak speed {peak} above the rejoin speed 0.5 + the stop's {dq}");
            assert!(path[ticks as usize].abs() < 1e-9 && r.done(100 + ticks), "ends on the reference");
        }
        // A gap the shortest blend closes: no faster than needed.
        let r = Rejoin::plan(0, (0.001, 0.0), [0.0; 3], t, RejoinConfig::speed(0.5)).unwrap();
        assert_eq!(r.duration, 2.0 * REJOIN_MIN_S);
        assert!(r.peak_speed < 0.05);
    }

    #[test]
    fn a_held_joint_takes_up_its_moving_references_speed_and_keeps_inside_its_range() {
        let t = 0.0025;
        // Held still 3.0 rad above a reference at 0 moving up at 1.35 rad/s
        // (a sine of amplitude 3.2, inside the range); the range's top at 3.5
        // (knee 0.05).
        let v_ref = 1.35;
        let x = |k: u64| 3.2 * (v_ref / 3.2 * t * k as f64).sin();
        let r = Rejoin::plan(
            0,
            (3.0, 0.0),
            [x(0), x(1), x(2)],
            t,
            RejoinConfig { speed: 1.0, range: (-3.5, 3.5), knee: 0.05 },
        )
        .unwrap();
        let path: Vec<f64> = (0..=(r.duration / t) as u64 + 4).map(|k| r.blend(k, x(k))).collect();
        assert!((path[0] - 3.0).abs() < 1e-12, "starts where the joint is");
        let speeds: Vec<f64> = path.windows(2).map(|w| (w[1] - w[0]) / t).collect();
        assert!(speeds[0].abs() < 0.05, "starts at the joint's own velocity, 0: {}", speeds[0]);
        let peak = speeds.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak <= v_ref + 1.0 + 1e-3, "peak {peak}: the reference's speed plus the rejoin speed at most");
        let top = path.iter().fold(f64::MIN, |m, &y| m.max(y));
        assert!(top < 3.5, "the path stays inside the range: {top}");
        let k_end = (r.duration / t).ceil() as usize;
        assert!((path[k_end] - x(k_end as u64)).abs() < 1e-9, "ends on the reference");
        // No step in the slope where the knee begins.
        assert!(speeds.windows(2).all(|w| (w[1] - w[0]).abs() < 0.5), "the path's velocity jumps");
    }

    #[test]
    fn a_joint_still_on_its_reference_after_a_missed_deadline_gets_no_path() {
        let mut s = Stepper::new(build_controller(&launch(), 0).unwrap(), 1).with_rejoin(RejoinConfig::speed(1.0));
        for k in 0..10 {
            s.step(&state(k, 0.0), [0.0; 3]);
        }
        // Two ticks missed, the joint 1 mrad off: its law closes that.
        s.step(&state(12, 0.001), [0.0; 3]);
        assert!(s.take_rejoin().is_none() && s.rejoin().is_none());
        // 0.1 rad off: a path.
        s.step(&state(20, 0.1), [0.0; 3]);
        assert!(s.take_rejoin().is_some());
    }

    #[test]
    fn after_a_gap_the_controller_is_given_the_rejoin_path_once_planned_then_the_reference() {
        let mut s = Stepper::new(build_controller(&launch(), 0).unwrap(), 1).with_rejoin(RejoinConfig::speed(1.0));
        for k in 0..10 {
            s.step(&state(k, 0.0), [0.0; 3]);
        }
        assert!(s.take_rejoin().is_none(), "no gap, no path");
        s.step(&state(800, 2.0), [0.0; 3]);
        let r = s.take_rejoin().expect("a path after the gap");
        assert!(s.take_rejoin().is_none(), "told once");
        assert_eq!((r.from, r.gap), (800, 2.0));
        let end = 800 + (r.duration / 0.0025).ceil() as u64;
        for k in 801..end {
            s.step(&state(k, 2.0), [0.0; 3]);
            assert!(s.rejoin().is_some(), "tick {k}: still on the path");
        }
        s.step(&state(end, 0.0), [0.0; 3]);
        assert!(s.rejoin().is_none(), "the reference itself after the path");
        // Off: no path.
        let mut off = Stepper::new(build_controller(&launch(), 0).unwrap(), 1);
        off.step(&state(0, 0.0), [0.0; 3]);
        off.step(&state(800, 2.0), [0.0; 3]);
        assert!(off.take_rejoin().is_none() && off.rejoin().is_none());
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
