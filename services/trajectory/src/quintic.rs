//! Quintic segments: position, velocity and acceleration continuous at both
//! ends; the waypoint paths and the motion commands are made of them.

use crate::Sample;
use serde::{Deserialize, Serialize};

/// A quintic polynomial from one state to another over `[t0, t0 + d]`; before
/// `t0` it is its start state (at rest there, whatever its start velocity: it
/// is only evaluated from `t0` on), after the end its end state (the last
/// segment of a path ends at rest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic {
    t0: f64,
    d: f64,
    c: [f64; 6],
    /// The end state, exact (the polynomial at s = 1 is within rounding of it).
    end: Sample,
}

impl Quintic {
    /// From `from` at `t0` to `to` at `t0 + d` (d > 0).
    pub fn new(t0: f64, d: f64, from: Sample, to: Sample) -> Self {
        let (p0, v0, a0) = (from.q, from.dq * d, from.ddq * d * d);
        let (p1, v1, a1) = (to.q, to.dq * d, to.ddq * d * d);
        // In s = (t - t0)/d: p(s) = c0 + c1 s + ... + c5 s^5.
        let dp = p1 - p0 - v0 - a0 / 2.0;
        let dv = v1 - v0 - a0;
        let da = a1 - a0;
        let c3 = 10.0 * dp - 4.0 * dv + da / 2.0;
        let c4 = -15.0 * dp + 7.0 * dv - da;
        let c5 = 6.0 * dp - 3.0 * dv + da / 2.0;
        Self { t0, d, c: [p0, v0, a0 / 2.0, c3, c4, c5], end: to }
    }

    /// When it starts and ends.
    pub fn span(&self) -> (f64, f64) {
        (self.t0, self.t0 + self.d)
    }

    /// Position, velocity and acceleration at `t`.
    pub fn sample(&self, t: f64) -> Sample {
        if t >= self.t0 + self.d {
            return self.end;
        }
        let s = ((t - self.t0) / self.d).max(0.0);
        let c = &self.c;
        let q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))));
        let dq = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])));
        let ddq = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]));
        Sample { q, dq: dq / self.d, ddq: ddq / (self.d * self.d) }
    }
}

/// One waypoint: the time (s) and every joint's position; velocities and
/// accelerations are zero unless given (a file gives no accelerations:
/// only a streamed setpoint's motion has them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    pub t: f64,
    pub q: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dq: Option<Vec<f64>>,
    /// Accelerations (none: zero); a streamed setpoint's, not a file's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ddq: Option<Vec<f64>>,
}

impl Waypoint {
    /// Joint `j`'s state at this waypoint.
    pub fn sample(&self, j: usize) -> Sample {
        let at = |v: &Option<Vec<f64>>| v.as_ref().map_or(0.0, |v| v[j]);
        Sample { q: self.q[j], dq: at(&self.dq), ddq: at(&self.ddq) }
    }
}

/// Waypoints joined by quintic segments (the same knots for every joint),
/// holding the first point before it and the last after it.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// `segments[i][j]`: joint j from knot i to knot i + 1.
    segments: Vec<Vec<Quintic>>,
    first: Vec<f64>,
}

impl Path {
    /// Through `points` (times increasing, every row as long as the first):
    /// checked by the caller ([`check_waypoints`]).
    pub fn through(points: &[Waypoint]) -> Self {
        let n = points.first().map_or(0, |p| p.q.len());
        let segments = points
            .windows(2)
            .map(|w| (0..n).map(|j| Quintic::new(w[0].t, w[1].t - w[0].t, w[0].sample(j), w[1].sample(j))).collect())
            .collect();
        Self { segments, first: points.first().map_or_else(Vec::new, |p| p.q.clone()) }
    }

    /// From the state `start` (one sample per joint) at `t0` through `points`
    /// (the first reached at its own time, which must be later than `t0`).
    pub fn from_state(t0: f64, start: &[Sample], points: &[Waypoint]) -> Self {
        let mut path = Self::through(points);
        if let Some(p) = points.first() {
            let blend = start.iter().enumerate().map(|(j, &s)| Quintic::new(t0, p.t - t0, s, p.sample(j))).collect();
            path.segments.insert(0, blend);
        }
        path.first = start.iter().map(|s| s.q).collect();
        path
    }

    /// Joints covered.
    pub fn joints(&self) -> usize {
        self.first.len()
    }

    /// Start of the first segment and end of the last (None: a single point).
    pub fn span(&self) -> Option<(f64, f64)> {
        let first = self.segments.first()?.first()?.span().0;
        let last = self.segments.last()?.first()?.span().1;
        Some((first, last))
    }

    /// Joint `j`'s state at `t`.
    pub fn sample(&self, j: usize, t: f64) -> Sample {
        let Some(first) = self.segments.first() else {
            return Sample::at_rest(self.first[j]);
        };
        if t <= first[j].span().0 {
            return first[j].sample(first[j].span().0);
        }
        // The last segment that has started.
        let i = self.segments.partition_point(|s| s[j].span().0 <= t).saturating_sub(1);
        self.segments[i][j].sample(t)
    }

    /// The worst sample of every segment against the limits: Err names the
    /// segment (0-based, in order) and what it broke. Each segment is
    /// sampled at `per_segment` points, ends included.
    pub fn check(&self, limits: &[Limits], per_segment: usize) -> Result<(), Violation> {
        for (i, seg) in self.segments.iter().enumerate() {
            for (j, (q, lim)) in seg.iter().zip(limits).enumerate() {
                let (a, b) = q.span();
                for k in 0..=per_segment {
                    let t = a + (b - a) * k as f64 / per_segment as f64;
                    lim.check(q.sample(t)).map_err(|what| Violation { segment: i, joint: j, t, what })?;
                }
            }
        }
        Ok(())
    }
}

/// One joint's limits (the robot file's): position range and |velocity|.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub q: (f64, f64),
    pub dq: f64,
}

impl Limits {
    /// Whether `s` is inside; Err says which limit it leaves.
    pub fn check(&self, s: Sample) -> Result<(), Broken> {
        // A hair of slack: a path that ends exactly on a limit is inside it.
        let eps = 1e-9;
        if !(s.q >= self.q.0 - eps && s.q <= self.q.1 + eps) {
            return Err(Broken::Position { q: s.q, range: self.q });
        }
        if s.dq.is_nan() || s.dq.abs() > self.dq * (1.0 + eps) {
            return Err(Broken::Velocity { dq: s.dq, limit: self.dq });
        }
        Ok(())
    }
}

/// A limit a reference leaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Broken {
    Position { q: f64, range: (f64, f64) },
    Velocity { dq: f64, limit: f64 },
}

impl core::fmt::Display for Broken {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Broken::Position { q, range } => {
                write!(f, "position {q:.6} is outside the robot file's limits [{}, {}]", range.0, range.1)
            }
            Broken::Velocity { dq, limit } => {
                write!(f, "velocity {dq:.4} exceeds the robot file's velocity limit {limit}")
            }
        }
    }
}

/// Where a path leaves its limits: segment, joint (0-based), time and what.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    pub segment: usize,
    pub joint: usize,
    pub t: f64,
    pub what: Broken,
}

/// Why a list of waypoints cannot be used: the row (0-based) and why.
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointError {
    pub row: usize,
    pub joint: Option<usize>,
    pub message: String,
}

/// Rows of `joints` positions (and velocities, if given; the last row at
/// rest), times finite and strictly increasing from `t_min` on, inside the limits; then the path
/// through them inside the limits between the rows too (Err names the
/// later row of the segment and the joint).
pub fn check_waypoints(points: &[Waypoint], joints: usize, t_min: f64, limits: &[Limits]) -> Result<(), WaypointError> {
    let fail = |row, joint, message| Err(WaypointError { row, joint, message });
    if points.is_empty() {
        return fail(0, None, "no waypoints".to_string());
    }
    let mut last = t_min;
    for (row, p) in points.iter().enumerate() {
        if !p.t.is_finite() || p.t < t_min || (row > 0 && p.t <= last) {
            let why = if row == 0 {
                format!("t = {} must be finite and at least {t_min}", p.t)
            } else {
                format!("t = {} must be later than the previous row's t = {last}", p.t)
            };
            return fail(row, None, why);
        }
        last = p.t;
        if p.q.len() != joints {
            return fail(row, None, format!("{} positions for a robot of {joints} joints", p.q.len()));
        }
        if let Some(dq) = p.dq.as_ref().filter(|dq| dq.len() != joints) {
            return fail(row, None, format!("{} velocities for a robot of {joints} joints", dq.len()));
        }
        for (j, lim) in limits.iter().enumerate().take(joints) {
            let s = p.sample(j);
            if !(s.q.is_finite() && s.dq.is_finite()) {
                return fail(row, Some(j), "positions and velocities must be finite".to_string());
            }
            lim.check(s).map_err(|b| WaypointError { row, joint: Some(j), message: b.to_string() })?;
        }
    }
    let last = points.len() - 1;
    if points[last].dq.as_ref().is_some_and(|dq| dq.iter().any(|&v| v != 0.0)) {
        return fail(last, None, "the last row must be at rest (velocities 0): the reference holds it".to_string());
    }
    Path::through(points).check(limits, SAMPLES_PER_SEGMENT).map_err(|v| WaypointError {
        row: v.segment + 1,
        joint: Some(v.joint),
        message: format!("between the previous row and this one, at t = {:.4} s: {}", v.t, v.what),
    })
}

/// Points per segment a path is checked at.
pub const SAMPLES_PER_SEGMENT: usize = 512;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quintic_meets_both_end_states() {
        let from = Sample { q: 0.3, dq: -0.7, ddq: 2.0 };
        let to = Sample { q: -1.2, dq: 0.4, ddq: -0.5 };
        let p = Quintic::new(1.5, 0.8, from, to);
        let (a, b) = (p.sample(1.5), p.sample(2.3));
        for (x, y) in [(a.q, from.q), (a.dq, from.dq), (a.ddq, from.ddq), (b.q, to.q), (b.dq, to.dq), (b.ddq, to.ddq)] {
            assert!((x - y).abs() < 1e-9, "{x} against {y}");
        }
        // Velocity is the derivative of position (central difference).
        let h = 1e-6;
        let t = 1.9;
        let num = (p.sample(t + h).q - p.sample(t - h).q) / (2.0 * h);
        assert!((num - p.sample(t).dq).abs() < 1e-6);
    }

    #[test]
    fn a_rest_to_rest_path_holds_its_ends_and_is_smooth() {
        let pts = [
            Waypoint { t: 1.0, q: vec![0.0], dq: None, ddq: None },
            Waypoint { t: 3.0, q: vec![1.0], dq: None, ddq: None },
            Waypoint { t: 4.0, q: vec![0.5], dq: Some(vec![0.0]), ddq: None },
        ];
        let p = Path::through(&pts);
        assert_eq!(p.sample(0, 0.0), Sample::at_rest(0.0));
        assert_eq!(p.sample(0, 9.0).q, 0.5);
        assert!((p.sample(0, 2.0).q - 0.5).abs() < 1e-12, "midpoint of a symmetric quintic");
        // Peak velocity of a rest-to-rest quintic: 15/8 of the mean.
        assert!((p.sample(0, 2.0).dq - 15.0 / 8.0 * 0.5).abs() < 1e-12);
        let lim = [Limits { q: (-1.0, 1.0), dq: 0.95 }];
        assert!(p.check(&lim, 64).is_ok());
        let slow = [Limits { q: (-1.0, 1.0), dq: 0.5 }];
        assert_eq!(p.check(&slow, 64).unwrap_err().segment, 0);
    }

    #[test]
    fn waypoints_are_refused_naming_the_row() {
        let lim = [Limits { q: (-1.0, 1.0), dq: 2.0 }; 2];
        let row = |t: f64, q: [f64; 2]| Waypoint { t, q: q.to_vec(), dq: None, ddq: None };
        let ok = [row(0.0, [0.0, 0.0]), row(1.0, [0.5, -0.5])];
        assert!(check_waypoints(&ok, 2, 0.0, &lim).is_ok());
        let e = check_waypoints(&[row(0.0, [0.0, 0.0]), row(0.0, [0.1, 0.1])], 2, 0.0, &lim).unwrap_err();
        assert_eq!(e.row, 1);
        let e = check_waypoints(&[row(0.0, [0.0, 0.0]), row(1.0, [0.1, 1.5])], 2, 0.0, &lim).unwrap_err();
        assert_eq!((e.row, e.joint), (1, Some(1)));
        assert!(e.message.contains("outside"), "{}", e.message);
        let e = check_waypoints(&[row(0.0, [0.0, 0.0]), row(0.1, [0.9, 0.0])], 2, 0.0, &lim).unwrap_err();
        assert_eq!((e.row, e.joint), (1, Some(0)));
        assert!(e.message.contains("velocity"), "{}", e.message);
        let short = [Waypoint { t: 0.0, q: vec![0.0], dq: None, ddq: None }];
        assert!(check_waypoints(&short, 2, 0.0, &lim).unwrap_err().message.contains("1 positions"));
    }
}
