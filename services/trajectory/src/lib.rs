//! Reference trajectories (SPEC §7) as pure functions of time.
//!
//! Time is an argument (t = k T, s); nothing here reads a clock.

#![forbid(unsafe_code)]

use core::f64::consts::PI;

mod quintic;
pub use quintic::{
    check_waypoints, Broken, Limits, Path, Quintic, Violation, Waypoint, WaypointError, SAMPLES_PER_SEGMENT,
};

use serde::{Deserialize, Serialize};

/// A reference's position, velocity and acceleration at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub q: f64,
    pub dq: f64,
    pub ddq: f64,
}

impl Sample {
    /// At rest at `q`.
    pub fn at_rest(q: f64) -> Self {
        Self { q, dq: 0.0, ddq: 0.0 }
    }
}

/// One joint's reference shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// `b (1 - e^{d t^3}) + c (1 - e^{d t^3}) sin(w t + phase)` (2-DOF arm;
    /// PA10 with b = 0). With d < 0 the ramp starts at 0 with zero first and
    /// second derivatives.
    SmoothStartSine { b: f64, c: f64, d: f64, w: f64, phase: f64 },
    /// `a tanh(b t)` (ANAT prismatic joint).
    Tanh { a: f64, b: f64 },
    /// `a sin(b t + phase)` (ANAT rotative joints).
    Sine { a: f64, b: f64, phase: f64 },
    /// 0 (the joint holds its offset).
    Constant,
}

impl Shape {
    /// The shape's value at t (rad or m).
    pub fn at(&self, t: f64) -> f64 {
        match *self {
            Shape::SmoothStartSine { b, c, d, w, phase } => {
                let ramp = 1.0 - (d * t * t * t).exp();
                b * ramp + c * ramp * (w * t + phase).sin()
            }
            Shape::Tanh { a, b } => a * (b * t).tanh(),
            Shape::Sine { a, b, phase } => a * (b * t + phase).sin(),
            Shape::Constant => 0.0,
        }
    }

    /// Value, first and second derivative at t.
    pub fn sample(&self, t: f64) -> Sample {
        let q = self.at(t);
        let (dq, ddq) = match *self {
            Shape::SmoothStartSine { b, c, d, w, phase } => {
                let e = (d * t * t * t).exp();
                let (r, r1, r2) = (1.0 - e, -3.0 * d * t * t * e, -(6.0 * d * t + 9.0 * d * d * t.powi(4)) * e);
                let (s, co) = (w * t + phase).sin_cos();
                let f = b + c * s;
                (c * w * co * r + f * r1, -c * w * w * s * r + 2.0 * c * w * co * r1 + f * r2)
            }
            Shape::Tanh { a, b } => {
                let th = (b * t).tanh();
                let sech2 = 1.0 - th * th;
                (a * b * sech2, -2.0 * a * b * b * th * sech2)
            }
            Shape::Sine { a, b, phase } => {
                let (s, co) = (b * t + phase).sin_cos();
                (a * b * co, -a * b * b * s)
            }
            Shape::Constant => (0.0, 0.0),
        };
        Sample { q, dq, ddq }
    }
}

/// One joint's reference: a shape plus a constant offset (e.g. the prismatic
/// joint's starting height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointReference {
    pub shape: Shape,
    pub offset: f64,
}

impl JointReference {
    fn sample(&self, t: f64) -> Sample {
        let s = self.shape.sample(t);
        Sample { q: self.offset + s.q, ..s }
    }
}

/// What a stretch of a trajectory follows.
#[derive(Debug, Clone, PartialEq)]
enum Piece {
    /// Per-joint shapes of absolute time.
    Shapes(Vec<JointReference>),
    /// Quintic segments through waypoints.
    Path(Path),
}

/// A reference for every joint of a robot: what it starts with (shapes or
/// waypoints), then the motion commands, each from its start time on.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Start time and piece, in time order; the first covers all before it.
    pieces: Vec<(f64, Piece)>,
    joints: usize,
    edits: usize,
}

/// A motion command (`neuromesh ctl move | follow | hold`), from the
/// reference's state at its start on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Motion {
    /// A minimum-jerk move (a quintic) to rest at `to` over `duration` s.
    Move { to: Vec<f64>, duration: f64 },
    /// Waypoints, times from the command's start (the first later than 0,
    /// reached by such a move).
    Follow { points: Vec<Waypoint> },
    /// Come to rest over `duration` s.
    Hold { duration: f64 },
    /// A streamed setpoint (`neuromesh ctl stream`): reach `to` with
    /// `velocity` and `acceleration` in `duration` s, then come to rest
    /// over `stop` s (at `to` + velocity × stop / 2, kept inside the
    /// position limits); the generator chooses them within the limits.
    Setpoint { to: Vec<f64>, velocity: Vec<f64>, acceleration: Vec<f64>, duration: f64, stop: f64 },
}

/// A motion command as applied: from which tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Edit {
    pub start_tick: u64,
    #[serde(flatten)]
    pub motion: Motion,
}

/// The 2-DOF arm's shapes (SPEC §7, T = 2.5 ms).
pub fn two_dof_shapes() -> Vec<Shape> {
    vec![
        Shape::SmoothStartSine { b: PI / 4.0, c: PI / 18.0, d: -2.0, w: 5.0, phase: 0.0 },
        Shape::SmoothStartSine { b: PI / 3.0, c: 25.0 * PI / 36.0, d: -1.8, w: 1.0, phase: 0.0 },
    ]
}

/// The ANAT's shapes (SPEC §7, T = 5 ms): the prismatic joint rises 5 cm
/// smoothly, the four rotative joints swing ±45° in alternating phase.
pub fn anat_shapes() -> Vec<Shape> {
    let (a, b) = (45.0 * PI / 180.0, 0.5);
    vec![
        Shape::Tanh { a: 0.05, b: 0.1 },
        Shape::Sine { a, b, phase: 0.0 },
        Shape::Sine { a: -a, b, phase: 0.0 },
        Shape::Sine { a, b, phase: 0.0 },
        Shape::Sine { a: -a, b, phase: 0.0 },
    ]
}

/// The PA10-7CE's shapes (SPEC §7 table, T = 1 ms).
pub fn pa10_shapes() -> Vec<Shape> {
    let table = [
        (PI / 2.0, -0.001, 0.285),
        (PI / 3.0, -0.001, 0.435),
        (PI / 2.0, -0.01, 0.555),
        (PI / 3.0, -0.01, 0.645),
        (PI / 2.0, -0.01, 0.345),
        (PI / 3.0, -0.01, 0.615),
        (PI / 2.0, -0.01, 0.465),
    ];
    table.iter().map(|&(c, d, w)| Shape::SmoothStartSine { b: 0.0, c, d, w, phase: 0.0 }).collect()
}

impl Trajectory {
    /// A trajectory from per-joint shapes and offsets (missing offsets are 0).
    pub fn new(shapes: &[Shape], offsets: &[f64]) -> Self {
        let joints = shapes
            .iter()
            .enumerate()
            .map(|(j, &shape)| JointReference { shape, offset: offsets.get(j).copied().unwrap_or(0.0) })
            .collect();
        Self { pieces: vec![(0.0, Piece::Shapes(joints))], joints: shapes.len(), edits: 0 }
    }

    /// Quintic segments through `points` (checked with [`check_waypoints`]).
    pub fn waypoints(points: &[Waypoint]) -> Self {
        let path = Path::through(points);
        Self { joints: path.joints(), pieces: vec![(0.0, Piece::Path(path))], edits: 0 }
    }

    /// The 2-DOF arm's references, no offsets.
    pub fn two_dof() -> Self {
        Self::new(&two_dof_shapes(), &[])
    }

    /// Number of joints covered.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Motion commands applied.
    pub fn edits(&self) -> usize {
        self.edits
    }

    /// Joint `joint`'s (0-based) position, velocity and acceleration at t.
    pub fn sample(&self, joint: usize, t: f64) -> Option<Sample> {
        Some(match self.piece(joint, t)? {
            Piece::Shapes(s) => s[joint].sample(t),
            Piece::Path(p) => p.sample(joint, t),
        })
    }

    /// Desired position of joint `joint` (0-based) at time t. `None` if the joint is not covered.
    pub fn position(&self, joint: usize, t: f64) -> Option<f64> {
        // The shape's value alone (its derivatives cost more): the
        // generator and the recorder call this every tick.
        Some(match self.piece(joint, t)? {
            Piece::Shapes(s) => s[joint].offset + s[joint].shape.at(t),
            Piece::Path(p) => p.sample(joint, t).q,
        })
    }

    /// The piece that covers `t` (the last one started), if `joint` is covered.
    fn piece(&self, joint: usize, t: f64) -> Option<&Piece> {
        if joint >= self.joints {
            return None;
        }
        let i = self.pieces.partition_point(|(start, _)| *start <= t).saturating_sub(1);
        Some(&self.pieces[i].1)
    }

    /// The window x_d(kT), x_d((k+1)T), x_d((k+2)T) a controller needs at tick k.
    pub fn window(&self, joint: usize, tick: u64, period: f64) -> Option<[f64; 3]> {
        let at = |j: u64| self.position(joint, (tick + j) as f64 * period);
        Some([at(0)?, at(1)?, at(2)?])
    }

    /// This trajectory with `edit` applied (what came after its start is
    /// replaced), and the time the motion ends; Err says why it leaves the
    /// `limits` or cannot be done, and then nothing changed.
    pub fn with(&self, edit: &Edit, period: f64, limits: &[Limits]) -> Result<(Self, f64), String> {
        let planned = self.plan(edit, period, limits)?;
        let end = planned.end();
        let mut out = self.clone();
        out.take(planned);
        Ok((out, end))
    }

    /// Apply `edit` in place (as [`Trajectory::with`], without a copy of the
    /// whole trajectory: a stream's thousands of setpoints would copy every
    /// earlier one each time); the time the motion ends.
    pub fn apply(&mut self, edit: &Edit, period: f64, limits: &[Limits]) -> Result<f64, String> {
        let planned = self.plan(edit, period, limits)?;
        let end = planned.end();
        self.take(planned);
        Ok(end)
    }

    /// Take a motion [`Trajectory::plan`] made from this trajectory as it is now.
    pub fn take(&mut self, planned: Planned) {
        let Planned { t0, path, .. } = planned;
        self.edits += 1;
        self.pieces.retain(|(start, _)| *start < t0);
        if self.pieces.is_empty() {
            // An edit at t = 0 replaces the whole reference.
            self.pieces.push((0.0, Piece::Path(path)));
        } else {
            self.pieces.push((t0, Piece::Path(path)));
        }
    }

    /// The motion `edit` makes from this trajectory, checked against the
    /// `limits`, not yet taken; Err says why it leaves them or cannot be done.
    pub fn plan(&self, edit: &Edit, period: f64, limits: &[Limits]) -> Result<Planned, String> {
        let t0 = edit.start_tick as f64 * period;
        let n = self.joints;
        let start: Vec<Sample> = (0..n).map(|j| self.sample(j, t0).expect("j < joints")).collect();
        let positive = |d: f64| {
            if d > 0.0 && d.is_finite() {
                Ok(())
            } else {
                Err(format!("the duration must be positive and finite, not {d}"))
            }
        };
        let points = match &edit.motion {
            Motion::Setpoint { to, velocity, acceleration, duration, stop } => {
                positive(*duration)?;
                positive(*stop)?;
                if to.len() != n || velocity.len() != n || acceleration.len() != n {
                    return Err(format!("{} target positions for a robot of {n} joints", to.len()));
                }
                let rest = to
                    .iter()
                    .zip(velocity)
                    .zip(limits)
                    .map(|((q, v), l)| (q + v * stop / 2.0).clamp(l.q.0, l.q.1))
                    .collect();
                vec![
                    Waypoint {
                        t: *duration,
                        q: to.clone(),
                        dq: Some(velocity.clone()),
                        ddq: Some(acceleration.clone()),
                    },
                    Waypoint { t: duration + stop, q: rest, dq: None, ddq: None },
                ]
            }
            Motion::Move { to, duration } => {
                positive(*duration)?;
                if to.len() != n {
                    return Err(format!("{} target positions for a robot of {n} joints", to.len()));
                }
                vec![Waypoint { t: *duration, q: to.clone(), dq: None, ddq: None }]
            }
            Motion::Hold { duration } => {
                positive(*duration)?;
                let d = *duration;
                // Where a smooth stop from this velocity and acceleration comes
                // to rest (the quintic then decelerates monotonically), kept
                // inside the position limits.
                let q = start
                    .iter()
                    .zip(limits)
                    .map(|(s, l)| (s.q + s.dq * d / 2.0 + s.ddq * d * d / 12.0).clamp(l.q.0, l.q.1))
                    .collect();
                vec![Waypoint { t: d, q, dq: None, ddq: None }]
            }
            Motion::Follow { points } => {
                let row = |r: usize| format!("row {}", r + 1);
                check_waypoints(points, n, 0.0, limits).map_err(|e| match e.joint {
                    Some(j) => format!("{}: joint {}: {}", row(e.row), j + 1, e.message),
                    None => format!("{}: {}", row(e.row), e.message),
                })?;
                if points[0].t <= 0.0 {
                    return Err(
                        "row 1: t must be later than 0: the blend from the current reference takes that long".into()
                    );
                }
                points.clone()
            }
        };
        let shifted: Vec<Waypoint> = points.into_iter().map(|p| Waypoint { t: t0 + p.t, ..p }).collect();
        let path = Path::from_state(t0, &start, &shifted);
        path.check(limits, SAMPLES_PER_SEGMENT).map_err(|v| {
            let from = if v.segment == 0 {
                "the blend from the current reference".to_string()
            } else {
                format!("the segment into row {}", v.segment + 1)
            };
            format!("joint {}: {from}, at t = {:.3} s: {}", v.joint + 1, v.t, v.what)
        })?;
        let end = path.span().map_or(t0, |s| s.1);
        Ok(Planned { t0, end, path })
    }
}

/// A motion planned from a trajectory ([`Trajectory::plan`]), not yet taken.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    t0: f64,
    end: f64,
    path: Path,
}

impl Planned {
    /// When the motion ends, s.
    pub fn end(&self) -> f64 {
        self.end
    }

    /// Joint `j`'s state at `t` on the motion (from its start on).
    pub fn sample(&self, j: usize, t: f64) -> Sample {
        self.path.sample(j, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_at_rest_and_reaches_the_offset() {
        let tr = Trajectory::two_dof();
        assert_eq!(tr.position(0, 0.0), Some(0.0));
        // Near zero derivative at start (t^3 ramp).
        assert!(tr.position(0, 0.01).unwrap().abs() < 1e-5);
        // After the ramp the mean value is b.
        let mean: f64 = (0..20000).map(|k| tr.position(1, 10.0 + k as f64 * 1e-3).unwrap()).sum::<f64>() / 20000.0;
        assert!((mean - PI / 3.0).abs() < 0.25, "mean {mean}");
        assert_eq!(tr.position(2, 1.0), None);
    }

    #[test]
    fn window_is_three_consecutive_samples() {
        let tr = Trajectory::two_dof();
        let w = tr.window(0, 100, 0.0025).unwrap();
        assert_eq!(w[2], tr.position(0, 102.0 * 0.0025).unwrap());
        assert!(w[0] < w[1] && w[1] < w[2], "rising at t = 0.25 s: {w:?}");
    }

    #[test]
    fn anat_and_pa10_match_the_spec_formulas() {
        let anat = Trajectory::new(&anat_shapes(), &[0.9]);
        assert_eq!(anat.position(0, 0.0), Some(0.9));
        assert!((anat.position(0, 10.0).unwrap() - (0.9 + 0.05 * 1f64.tanh())).abs() < 1e-15);
        let a = 45.0 * PI / 180.0;
        assert!((anat.position(2, 3.0).unwrap() + a * 1.5f64.sin()).abs() < 1e-15);
        let pa10 = Trajectory::new(&pa10_shapes(), &[]);
        assert_eq!(pa10.joints(), 7);
        let t: f64 = 7.0;
        let want = PI / 3.0 * (1.0 - (-0.01 * t.powi(3)).exp()) * (0.615 * t).sin();
        assert!((pa10.position(5, t).unwrap() - want).abs() < 1e-15);
        assert_eq!(pa10.position(0, 0.0), Some(0.0));
    }
    #[test]
    fn shape_derivatives_match_differences() {
        let shapes = [
            two_dof_shapes()[1],
            Shape::Tanh { a: 0.05, b: 0.1 },
            Shape::Sine { a: 0.7, b: 2.0, phase: 0.4 },
            Shape::SmoothStartSine { b: 0.2, c: 0.5, d: -1.0, w: 3.0, phase: 1.0 },
            Shape::Constant,
        ];
        let h = 1e-5;
        for s in shapes {
            for t in [0.3, 1.1, 4.7] {
                let x = s.sample(t);
                let dq = (s.at(t + h) - s.at(t - h)) / (2.0 * h);
                let ddq = (s.sample(t + h).dq - s.sample(t - h).dq) / (2.0 * h);
                assert!((x.dq - dq).abs() < 1e-6, "{s:?} at {t}: {} against {dq}", x.dq);
                assert!((x.ddq - ddq).abs() < 1e-5, "{s:?} at {t}: {} against {ddq}", x.ddq);
            }
        }
    }

    #[test]
    fn a_move_starts_without_a_step_and_ends_at_rest_on_target() {
        let tr = Trajectory::two_dof();
        let lim = [Limits { q: (-3.6, 3.6), dq: 10.0 }; 2];
        let period = 0.0025;
        let edit = Edit { start_tick: 2000, motion: Motion::Move { to: vec![0.5, -0.2], duration: 2.0 } };
        let (moved, end) = tr.with(&edit, period, &lim).unwrap();
        assert!((end - 7.0).abs() < 1e-12);
        assert_eq!(moved.edits(), 1);
        let t0 = 5.0;
        for j in 0..2 {
            let (a, b) = (tr.sample(j, t0).unwrap(), moved.sample(j, t0).unwrap());
            assert_eq!(a.q, b.q, "no step in position at the junction");
            assert!((a.dq - b.dq).abs() < 1e-12 && (a.ddq - b.ddq).abs() < 1e-9, "{a:?} {b:?}");
            // Unchanged before the junction, on target at rest after the end.
            assert_eq!(tr.position(j, 4.0), moved.position(j, 4.0));
            let rest = moved.sample(j, 9.0).unwrap();
            assert_eq!((rest.q, rest.dq), ([0.5, -0.2][j], 0.0));
        }
        // Beyond a limit: refused, naming the joint.
        let far = Edit { start_tick: 2000, motion: Motion::Move { to: vec![0.5, 4.0], duration: 2.0 } };
        let e = tr.with(&far, period, &lim).unwrap_err();
        assert!(e.starts_with("joint 2:") && e.contains("outside"), "{e}");
        let fast = Edit { start_tick: 2000, motion: Motion::Move { to: vec![3.0, 0.0], duration: 0.2 } };
        assert!(tr.with(&fast, period, &lim).unwrap_err().contains("velocity"));
    }

    #[test]
    fn hold_comes_to_rest_and_follow_reaches_its_first_row() {
        let tr = Trajectory::two_dof();
        let lim = [Limits { q: (-3.6, 3.6), dq: 10.0 }; 2];
        let (held, end) =
            tr.with(&Edit { start_tick: 400, motion: Motion::Hold { duration: 1.0 } }, 0.0025, &lim).unwrap();
        assert!((end - 2.0).abs() < 1e-12);
        let s = held.sample(1, 2.5).unwrap();
        assert_eq!(s.dq, 0.0);
        assert_eq!(held.position(1, 3.0), held.position(1, 2.0));
        let points = vec![
            Waypoint { t: 1.0, q: vec![0.1, 0.2], dq: None, ddq: None },
            Waypoint { t: 2.0, q: vec![0.3, 0.0], dq: None, ddq: None },
        ];
        let (f, end) = held.with(&Edit { start_tick: 1200, motion: Motion::Follow { points } }, 0.0025, &lim).unwrap();
        assert!((end - 5.0).abs() < 1e-12);
        assert!((f.position(0, 4.0).unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(f.edits(), 2);
        let bad = vec![Waypoint { t: 0.0, q: vec![0.1, 0.2], dq: None, ddq: None }];
        assert!(held.with(&Edit { start_tick: 1200, motion: Motion::Follow { points: bad } }, 0.0025, &lim).is_err());
    }

    #[test]
    fn applied_in_place_a_stream_of_edits_is_what_a_copy_each_time_makes_and_a_refused_one_changes_nothing() {
        let lim = vec![Limits { q: (-3.0, 3.0), dq: 10.0 }; 2];
        let (mut copied, mut in_place) = (Trajectory::two_dof(), Trajectory::two_dof());
        for i in 0..40u64 {
            let to = vec![0.5 + 0.01 * i as f64, 1.0];
            let edit = Edit { start_tick: 400 + 8 * i, motion: Motion::Move { to, duration: 1.0 } };
            let (next, end) = copied.with(&edit, 0.0025, &lim).unwrap();
            copied = next;
            assert_eq!(in_place.apply(&edit, 0.0025, &lim).unwrap(), end);
        }
        assert_eq!(in_place, copied);
        let before = in_place.clone();
        let far = Edit { start_tick: 900, motion: Motion::Move { to: vec![2.9, 0.0], duration: 0.01 } };
        assert!(in_place.apply(&far, 0.0025, &lim).is_err(), "past the velocity limit");
        assert_eq!(in_place, before, "a refused edit changes nothing");
    }
}
