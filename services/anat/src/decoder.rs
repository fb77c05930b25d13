//! Host side: card replies → joint positions, velocities (SVF), currents,
//! switch states, with plausibility checks, turn counting for the prismatic
//! joint and a stuck-encoder detector. Sized once; never allocates in
//! [`ReplyDecoder::decode`], never panics on any input.

use crate::filter::{Svf, SvfConfig};
use crate::wire::{
    check_cards, decode_card, prismatic_position, rotative_position, JointKind, JointWire, WireError, CARD_BYTES,
};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Decoder tuning.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecoderConfig {
    /// Velocity filter (default 200 Hz, ζ = 0.9).
    pub svf: SvfConfig,
    /// Good periods with an unchanged count under a large command before a
    /// joint is flagged stuck (default 200; 0 disables the detector).
    pub stuck_periods: u32,
    /// Smallest |PWM| / full scale that counts as a large command (default 0.3).
    pub stuck_pwm: f64,
    /// Consecutive good readings with a limit-switch bit set before the
    /// switch counts as tripped (default 2): one corrupted bit must not stop
    /// the robot, a real switch stays set.
    pub switch_periods: u32,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        Self { svf: SvfConfig::default(), stuck_periods: 200, stuck_pwm: 0.3, switch_periods: 2 }
    }
}

/// A problem seen in one period; joints are 1-based.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkFault {
    /// The reply had `got` bytes instead of `expected`: the whole period is bad.
    WrongLength {
        /// Bytes needed, `5 n`.
        expected: usize,
        /// Bytes received (for an over-long reply, at least `expected + 1`).
        got: usize,
    },
    /// The period given to the decoder was not finite and > 0.
    BadPeriod,
    /// This joint's card reply was implausible (position, jump, reserved bits).
    BadCard {
        /// Joint (1-based).
        joint: usize,
    },
    /// This joint's count has not moved under a large command.
    EncoderStuck {
        /// Joint (1-based).
        joint: usize,
    },
    /// This joint's limit switch reads tripped.
    LimitSwitch {
        /// Joint (1-based).
        joint: usize,
        /// Upper (true) or lower switch.
        upper: bool,
    },
}

impl fmt::Display for LinkFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::WrongLength { expected, got } => {
                write!(f, "ANAT link: reply of {got} bytes, expected {expected}")
            }
            Self::BadPeriod => write!(f, "ANAT link: period not finite and > 0"),
            Self::BadCard { joint } => write!(f, "ANAT joint {joint}: implausible card reply"),
            Self::EncoderStuck { joint } => {
                write!(f, "ANAT joint {joint}: encoder stuck under load")
            }
            Self::LimitSwitch { joint, upper } => {
                let which = if upper { "upper" } else { "lower" };
                write!(f, "ANAT joint {joint}: {which} limit switch tripped")
            }
        }
    }
}

/// What one period's reply gave; bit `j` of a mask is joint `j + 1`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PeriodOutcome {
    /// Bytes in the reply.
    pub got: usize,
    /// The reply had exactly `5 n` bytes.
    pub length_ok: bool,
    /// The period was finite and > 0.
    pub period_ok: bool,
    /// Joints whose reading was bad this period (all of them if the length was wrong).
    pub bad_cards: u8,
    /// Joints flagged stuck (latched until [`ReplyDecoder::clear_stuck`]).
    pub stuck: u8,
    /// Joints whose lower switch reads tripped (last good reading).
    pub lower_switches: u8,
    /// Joints whose upper switch reads tripped (last good reading).
    pub upper_switches: u8,
}

impl PeriodOutcome {
    /// A good period: right length, valid period, every card good.
    pub fn is_good(&self) -> bool {
        self.length_ok && self.period_ok && self.bad_cards == 0
    }

    /// The faults of this period, most serious first (no allocation).
    pub fn faults(&self, n: usize) -> impl Iterator<Item = LinkFault> + '_ {
        let link = [
            (!self.length_ok).then_some(LinkFault::WrongLength { expected: CARD_BYTES * n, got: self.got }),
            (!self.period_ok).then_some(LinkFault::BadPeriod),
        ];
        let bit = |m: u8, j: usize| m & (1 << j) != 0;
        let cards = (0..n.min(8)).flat_map(move |j| {
            let joint = j + 1;
            [
                (self.length_ok && self.period_ok && bit(self.bad_cards, j)).then_some(LinkFault::BadCard { joint }),
                bit(self.stuck, j).then_some(LinkFault::EncoderStuck { joint }),
                bit(self.lower_switches, j).then_some(LinkFault::LimitSwitch { joint, upper: false }),
                bit(self.upper_switches, j).then_some(LinkFault::LimitSwitch { joint, upper: true }),
            ]
        });
        link.into_iter().chain(cards).flatten()
    }
}

/// Per-joint reply decoder state for `n` cards (1 ≤ n ≤ 8).
///
/// Before the first good reading a joint's position is its wire `zero`
/// (the plant's start position) and the prismatic turn count is 0.
#[derive(Clone, Debug)]
pub struct ReplyDecoder {
    wires: Vec<JointWire>,
    cfg: DecoderConfig,
    /// Published positions: the last good reading, or extrapolated from it.
    q: Vec<f64>,
    /// The last good reading of each joint.
    q_good: Vec<f64>,
    dq: Vec<f64>,
    current: Vec<f64>,
    lower: Vec<bool>,
    upper: Vec<bool>,
    bad: Vec<u64>,
    good: Vec<u64>,
    svf: Vec<Svf>,
    has_good: Vec<bool>,
    since_good: Vec<u64>,
    v_good: Vec<f64>,
    turns: Vec<i64>,
    last_raw: Vec<Option<u32>>,
    pwm_frac: Vec<f64>,
    stuck_run: Vec<u32>,
    stuck: Vec<bool>,
    /// Consecutive good readings with the lower / upper switch bit set.
    switch_run: Vec<(u32, u32)>,
    periods: u64,
    bad_periods: u64,
    consecutive_bad: u64,
}

fn mask(n: usize) -> u8 {
    ((1u16 << n) - 1) as u8
}

impl ReplyDecoder {
    /// A decoder for `wires` (card 1 first) with nominal period `period` (s).
    /// Fails, naming the joint, if a wire is invalid, if `n` is not in 1..=8,
    /// or (joint 0, link-wide) if the SVF or `period` is invalid.
    pub fn new(wires: Vec<JointWire>, cfg: DecoderConfig, period: f64) -> Result<Self, WireError> {
        let n = wires.len();
        check_cards(n)?;
        for (j, w) in wires.iter().enumerate() {
            w.validate(j + 1)?;
        }
        if !(cfg.stuck_pwm.is_finite() && cfg.stuck_pwm >= 0.0) {
            return Err(WireError::Config { joint: 0, what: "stuck_pwm must be finite and >= 0" });
        }
        let svf = Svf::new(&cfg.svf, period)
            .ok_or(WireError::Config { joint: 0, what: "SVF bandwidth, damping and period must be finite and > 0" })?;
        let svf: Vec<Svf> = wires
            .iter()
            .map(|w| {
                let mut f = svf.clone();
                f.reset(w.zero);
                f
            })
            .collect();
        Ok(Self {
            q: wires.iter().map(|w| w.zero).collect(),
            q_good: wires.iter().map(|w| w.zero).collect(),
            dq: vec![0.0; n],
            current: vec![0.0; n],
            lower: vec![false; n],
            upper: vec![false; n],
            bad: vec![0; n],
            good: vec![0; n],
            svf,
            has_good: vec![false; n],
            since_good: vec![0; n],
            v_good: vec![0.0; n],
            turns: vec![0; n],
            last_raw: vec![None; n],
            pwm_frac: vec![0.0; n],
            stuck_run: vec![0; n],
            stuck: vec![false; n],
            switch_run: vec![(0, 0); n],
            periods: 0,
            bad_periods: 0,
            consecutive_bad: 0,
            wires,
            cfg,
        })
    }

    /// Tells the decoder the torques commanded this period (N m or N), for
    /// the stuck detector: `|u_j| / effort_limit_j`, capped at 1; a
    /// non-finite torque counts as 0 (it is never sent). Extra or missing
    /// entries are ignored.
    pub fn commanded(&mut self, u: &[f64]) {
        for ((f, w), &u) in self.pwm_frac.iter_mut().zip(&self.wires).zip(u) {
            let r = (u / w.effort_limit).abs();
            *f = if r.is_finite() { r.min(1.0) } else { 0.0 };
        }
    }

    /// Decodes one period's reply (any bytes, any length) taken over period
    /// `period` (s). A wrong length or invalid period makes every joint's
    /// reading bad; otherwise each card is checked on its own. A joint with a
    /// bad reading holds its position and its SVF runs open-loop.
    pub fn decode(&mut self, reply: &[u8], period: f64) -> PeriodOutcome {
        let n = self.wires.len();
        let period_ok = period.is_finite() && period > 0.0 && self.svf.iter_mut().all(|f| f.set_period(period));
        let length_ok = reply.len() == CARD_BYTES * n;
        let mut out = PeriodOutcome { got: reply.len(), length_ok, period_ok, ..Default::default() };
        for j in 0..n {
            let ok = period_ok && length_ok && {
                let mut b = [0u8; CARD_BYTES];
                b.copy_from_slice(&reply[CARD_BYTES * j..CARD_BYTES * (j + 1)]);
                self.card(j, b, period)
            };
            if !ok {
                self.hold(j, period_ok.then_some(period));
                out.bad_cards |= 1 << j;
            }
            out.stuck |= (self.stuck[j] as u8) << j;
            out.lower_switches |= (self.lower[j] as u8) << j;
            out.upper_switches |= (self.upper[j] as u8) << j;
        }
        self.periods += 1;
        if out.is_good() {
            self.consecutive_bad = 0;
        } else {
            self.bad_periods += 1;
            self.consecutive_bad += 1;
        }
        debug_assert!(out.bad_cards & !mask(n) == 0);
        out
    }

    /// Records a period whose reply length was wrong without its bytes
    /// (e.g. the transport saw extra bytes after the expected `5 n`): every
    /// joint's reading is bad, as in [`decode`](Self::decode) of a reply of
    /// the wrong length; `length_ok` is false whatever `got` is.
    pub fn record_wrong_length(&mut self, got: usize, period: f64) -> PeriodOutcome {
        let n = self.wires.len();
        let period_ok = period.is_finite() && period > 0.0 && self.svf.iter_mut().all(|f| f.set_period(period));
        for j in 0..n {
            self.hold(j, period_ok.then_some(period));
        }
        self.periods += 1;
        self.bad_periods += 1;
        self.consecutive_bad += 1;
        let bits = |v: &[bool]| v.iter().enumerate().fold(0u8, |m, (j, &b)| m | (b as u8) << j);
        PeriodOutcome {
            got,
            length_ok: false,
            period_ok,
            bad_cards: mask(n),
            stuck: bits(&self.stuck),
            lower_switches: bits(&self.lower),
            upper_switches: bits(&self.upper),
        }
    }

    /// A period without a usable reading of joint `j`: the position is
    /// extrapolated from the last good one at its velocity (within the
    /// joint's limit), and the filter follows the extrapolation, so a reading
    /// after a short outage continues smoothly instead of jumping.
    fn hold(&mut self, j: usize, period: Option<f64>) {
        self.bad[j] += 1;
        self.since_good[j] = self.since_good[j].saturating_add(1);
        if let Some(t) = period {
            if self.has_good[j] {
                let vlim = self.wires[j].velocity_limit;
                let v = self.v_good[j].clamp(-vlim, vlim);
                self.q[j] = self.q_good[j] + v * self.since_good[j] as f64 * t;
                self.svf[j].update(self.q[j]);
            } else {
                self.svf[j].predict();
            }
            self.dq[j] = self.svf[j].velocity();
        }
    }

    /// Checks and, if plausible, applies joint `j`'s card; true if good.
    fn card(&mut self, j: usize, b: [u8; CARD_BYTES], period: f64) -> bool {
        let w = &self.wires[j];
        let r = decode_card(w, b);
        if r.reserved_bits {
            return false;
        }
        let elapsed = (self.since_good[j] + 1) as f64;
        let (pos, turns) = match w.kind {
            JointKind::Rotative => (rotative_position(w, r.count_raw), 0),
            JointKind::Prismatic => {
                // Turn count nearest to the prediction from the last good reading
                // (a change of more than half a turn is a wrap).
                let cpt = w.counts_per_turn as f64;
                // The cards send the count within the turn: anything above is corrupt.
                if r.count_raw >= w.counts_per_turn {
                    return false;
                }
                let c = r.count_raw;
                // Consecutive readings: the last position (a corrupted but
                // plausible reading must not skew the next turn through its
                // velocity). After an outage: plus the last good velocity,
                // within the joint's limit, over the time since.
                let drift = if self.since_good[j] == 0 {
                    0.0
                } else {
                    self.v_good[j].clamp(-w.velocity_limit, w.velocity_limit) * elapsed * period
                };
                let pred = self.q_good[j] + drift;
                let t = (((pred - w.zero) / w.resolution - c as f64) / cpt).round();
                if !(t.abs() < 1e12) {
                    return false;
                }
                (prismatic_position(w, t as i64, c), t as i64)
            }
        };
        let (lo, hi) = w.plausible_range();
        if !(pos >= lo && pos <= hi) {
            return false;
        }
        if self.has_good[j] && !((pos - self.q_good[j]).abs() <= w.max_step(period) * elapsed) {
            return false;
        }
        let stuck_candidate = self.last_raw[j] == Some(r.count_raw) && self.pwm_frac[j] >= self.cfg.stuck_pwm;
        self.stuck_run[j] = if stuck_candidate { self.stuck_run[j].saturating_add(1) } else { 0 };
        if self.cfg.stuck_periods > 0 && self.stuck_run[j] >= self.cfg.stuck_periods {
            self.stuck[j] = true;
        }
        if self.has_good[j] && self.since_good[j] > 0 {
            // The first reading after an outage: the filter followed the
            // extrapolation, at a velocity that may have been the noise of
            // one period; fed this reading as one period's step it would
            // see the whole gap between the two as velocity (seen: -9.3
            // rad/s on a joint limited to 2, after 3 bad periods of a
            // chattering start). The velocity over the outage is what the
            // two good readings tell.
            self.svf[j].reset_moving(pos, (pos - self.q_good[j]) / (elapsed * period));
        } else if self.has_good[j] {
            self.svf[j].update(pos);
        } else {
            // The first reading: start the filter at rest there (no step
            // from the configured zero).
            self.svf[j].reset(pos);
        }
        (self.q[j], self.q_good[j], self.dq[j], self.turns[j]) = (pos, pos, self.svf[j].velocity(), turns);
        self.v_good[j] = self.dq[j];
        let run = &mut self.switch_run[j];
        let bump = |set: bool, n: u32| if set { n.saturating_add(1) } else { 0 };
        *run = (bump(r.lower_switch, run.0), bump(r.upper_switch, run.1));
        let need = self.cfg.switch_periods.max(1);
        (self.current[j], self.lower[j], self.upper[j]) = (r.current_a, run.0 >= need, run.1 >= need);
        (self.has_good[j], self.since_good[j], self.last_raw[j]) = (true, 0, Some(r.count_raw));
        self.good[j] += 1;
        true
    }

    /// Clears the latched stuck flags and their counters.
    pub fn clear_stuck(&mut self) {
        self.stuck.iter_mut().for_each(|s| *s = false);
        self.stuck_run.iter_mut().for_each(|s| *s = 0);
    }

    /// Number of cards n.
    pub fn n(&self) -> usize {
        self.wires.len()
    }
    /// The wire configuration, card 1 first.
    pub fn wires(&self) -> &[JointWire] {
        &self.wires
    }
    /// Positions (m or rad): the last good reading of each joint.
    pub fn q(&self) -> &[f64] {
        &self.q
    }
    /// Velocities from the SVF (m/s or rad/s).
    pub fn dq(&self) -> &[f64] {
        &self.dq
    }
    /// Motor currents (A), last good reading.
    pub fn current(&self) -> &[f64] {
        &self.current
    }
    /// Lower limit switches, last good reading.
    pub fn lower_switch(&self) -> &[bool] {
        &self.lower
    }
    /// Upper limit switches, last good reading.
    pub fn upper_switch(&self) -> &[bool] {
        &self.upper
    }
    /// Per joint: periods whose reading was bad (wrong length counts for all).
    pub fn bad_replies(&self) -> &[u64] {
        &self.bad
    }
    /// Per joint: periods whose reading was good; `good + bad = periods`.
    pub fn good_replies(&self) -> &[u64] {
        &self.good
    }
    /// Per joint: latched stuck-encoder flags.
    pub fn stuck(&self) -> &[bool] {
        &self.stuck
    }
    /// Prismatic turn counts (0 for rotative joints).
    pub fn turns(&self) -> &[i64] {
        &self.turns
    }
    /// Periods decoded so far.
    pub fn periods(&self) -> u64 {
        self.periods
    }
    /// Bad periods so far (wrong length, invalid period or any bad card).
    pub fn bad_periods(&self) -> u64 {
        self.bad_periods
    }
    /// Bad periods in a row up to now (0 after a good one).
    pub fn consecutive_bad_periods(&self) -> u64 {
        self.consecutive_bad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::encode_card;

    fn wires() -> Vec<JointWire> {
        vec![
            JointWire::for_joint(true, 1e-5, 500.0, (0.57, 1.27), 0.5, 0.9),
            JointWire::for_joint(false, std::f64::consts::TAU / 409600.0, 60.0, (-1.6, 1.6), 2.0, 0.0),
        ]
    }

    fn reply(ws: &[JointWire], q: &[f64]) -> Vec<u8> {
        ws.iter().zip(q).flat_map(|(w, &q)| encode_card(w, q, 0.0, false, false)).collect()
    }

    #[test]
    fn tracks_a_fast_lift_through_many_turns() {
        let ws = wires();
        let t = 0.005;
        let mut d = ReplyDecoder::new(ws.clone(), DecoderConfig::default(), t).unwrap();
        // Accelerate at 5 m/s² to 0.48 m/s, just under the lift's velocity
        // limit: 2.4 mm per period, nearly half a turn (2.5 mm) — the most
        // consecutive readings can be unwrapped without a velocity guess.
        let (a, v) = (5.0, 0.48);
        let t1 = v / a;
        for k in 0..150 {
            let tk = t * k as f64;
            let s = if tk < t1 { 0.5 * a * tk * tk } else { 0.5 * a * t1 * t1 + v * (tk - t1) };
            let q = [0.9 + s, 0.1];
            let o = d.decode(&reply(&ws, &q), t);
            assert!(o.is_good(), "period {k}: {o:?}");
            assert!((d.q()[0] - q[0]).abs() <= 1e-5 + 1e-12, "{} vs {}", d.q()[0], q[0]);
        }
        assert!(d.turns()[0] > 60, "{}", d.turns()[0]);
        assert!((d.dq()[0] - v).abs() < 0.01, "{}", d.dq()[0]);
    }

    #[test]
    fn bad_cards_hold_and_count() {
        let ws = wires();
        let mut d = ReplyDecoder::new(ws.clone(), DecoderConfig::default(), 0.005).unwrap();
        assert!(d.decode(&reply(&ws, &[0.9, 0.1]), 0.005).is_good());
        let mut r = reply(&ws, &[0.9, 0.1]);
        r[5] ^= 0x40; // a 2^22-count jump on joint 2
        let o = d.decode(&r, 0.005);
        assert_eq!(o.bad_cards, 0b10);
        assert_eq!(o.faults(2).next(), Some(LinkFault::BadCard { joint: 2 }));
        let o = d.decode(&r[..9], 0.005);
        assert!(!o.length_ok && o.bad_cards == 0b11);
        assert_eq!(d.bad_replies(), &[1, 2]);
        assert_eq!(d.consecutive_bad_periods(), 2);
        assert!((d.q()[1] - 0.1).abs() < 1e-4);
        let o = d.record_wrong_length(11, 0.005);
        assert!(!o.is_good() && d.periods() == 4 && d.bad_periods() == 3);
    }

    #[test]
    fn an_outage_is_bridged_at_the_last_velocity_without_a_velocity_kick() {
        let ws = wires();
        let t = 0.005;
        let mut d = ReplyDecoder::new(ws.clone(), DecoderConfig::default(), t).unwrap();
        let v = 0.5; // rad/s on joint 2
        let q = |k: u64| [0.9, 0.1 + v * t * k as f64];
        for k in 0..50 {
            assert!(d.decode(&reply(&ws, &q(k)), t).is_good());
        }
        for k in 50..54 {
            assert!(!d.decode(&[], t).is_good());
            assert!((d.q()[1] - q(k)[1]).abs() < 1e-4, "tick {k}: {} vs {}", d.q()[1], q(k)[1]);
        }
        assert!(d.decode(&reply(&ws, &q(54)), t).is_good());
        assert!((d.dq()[1] - v).abs() < 0.05, "velocity after the outage {}", d.dq()[1]);
    }

    #[test]
    fn a_reading_after_an_outage_restarts_the_velocity_from_the_two_good_readings() {
        let ws = wires();
        let t = 0.005;
        let mut d = ReplyDecoder::new(ws.clone(), DecoderConfig::default(), t).unwrap();
        // Joint 2 chatters about 0.1 (+-5 mrad a period, as a cold start's
        // saturated torque makes it): its filtered velocity is noise, up to
        // 2 rad/s, when the replies stop.
        for k in 0..40 {
            let q2 = 0.1 + if k % 2 == 0 { 0.005 } else { -0.005 };
            assert!(d.decode(&reply(&ws, &[0.9, q2]), t).is_good());
        }
        let v_before = d.dq()[1];
        assert!(v_before.abs() > 0.5, "the chatter's velocity {v_before}");
        let q_last = d.q()[1];
        for _ in 0..3 {
            assert!(!d.decode(&[], t).is_good());
        }
        // Back 2 mrad from the last good reading, 4 periods later: 0.1 rad/s.
        let q_back = q_last - 0.002;
        assert!(d.decode(&reply(&ws, &[0.9, q_back]), t).is_good());
        let want = (q_back - q_last) / (4.0 * t);
        assert!((d.dq()[1] - want).abs() < 1e-3, "velocity after the outage {} (over it: {want})", d.dq()[1]);
        assert!((d.q()[1] - q_back).abs() < 1e-5);
    }

    #[test]
    fn stuck_detector() {
        let ws = wires();
        let cfg = DecoderConfig { stuck_periods: 10, ..Default::default() };
        let mut d = ReplyDecoder::new(ws.clone(), cfg, 0.005).unwrap();
        let r = reply(&ws, &[0.9, 0.1]);
        for _ in 0..20 {
            d.commanded(&[0.0, 10.0]); // 1/6 of full scale: not large
            d.decode(&r, 0.005);
        }
        assert_eq!(d.stuck(), &[false, false]);
        for _ in 0..10 {
            d.commanded(&[0.0, 30.0]);
            d.decode(&r, 0.005);
        }
        let o = d.decode(&r, 0.005);
        assert_eq!(d.stuck(), &[false, true]);
        assert!(o.faults(2).any(|f| f == LinkFault::EncoderStuck { joint: 2 }));
    }
}
