//! Reference trajectories (SPEC §7) as pure functions of time.
//!
//! Time is an argument (t = k T, s); nothing here reads a clock.

#![forbid(unsafe_code)]

use core::f64::consts::PI;

/// One joint's reference shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// `b (1 - e^{d t^3}) + c (1 - e^{d t^3}) sin(w t)` (2-DOF arm; PA10 with b = 0).
    /// With d < 0 the ramp starts at 0 with zero first and second derivatives.
    SmoothStartSine { b: f64, c: f64, d: f64, w: f64 },
    /// `a tanh(b t)` (ANAT prismatic joint).
    Tanh { a: f64, b: f64 },
    /// `a sin(b t)` (ANAT rotative joints).
    Sine { a: f64, b: f64 },
}

impl Shape {
    /// The shape's value at t (rad or m).
    pub fn at(&self, t: f64) -> f64 {
        match *self {
            Shape::SmoothStartSine { b, c, d, w } => {
                let ramp = 1.0 - (d * t * t * t).exp();
                b * ramp + c * ramp * (w * t).sin()
            }
            Shape::Tanh { a, b } => a * (b * t).tanh(),
            Shape::Sine { a, b } => a * (b * t).sin(),
        }
    }
}

/// One joint's reference: a shape plus a constant offset (e.g. the prismatic
/// joint's starting height).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointReference {
    pub shape: Shape,
    pub offset: f64,
}

/// A reference for every joint of a robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    joints: Vec<JointReference>,
}

/// The 2-DOF arm's shapes (SPEC §7, T = 2.5 ms).
pub fn two_dof_shapes() -> Vec<Shape> {
    vec![
        Shape::SmoothStartSine { b: PI / 4.0, c: PI / 18.0, d: -2.0, w: 5.0 },
        Shape::SmoothStartSine { b: PI / 3.0, c: 25.0 * PI / 36.0, d: -1.8, w: 1.0 },
    ]
}

/// The ANAT's shapes (SPEC §7, T = 5 ms): the prismatic joint rises 5 cm
/// smoothly, the four rotative joints swing ±45° in alternating phase.
pub fn anat_shapes() -> Vec<Shape> {
    let (a, b) = (45.0 * PI / 180.0, 0.5);
    vec![
        Shape::Tanh { a: 0.05, b: 0.1 },
        Shape::Sine { a, b },
        Shape::Sine { a: -a, b },
        Shape::Sine { a, b },
        Shape::Sine { a: -a, b },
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
    table.iter().map(|&(c, d, w)| Shape::SmoothStartSine { b: 0.0, c, d, w }).collect()
}

impl Trajectory {
    /// A trajectory from per-joint shapes and offsets (missing offsets are 0).
    pub fn new(shapes: &[Shape], offsets: &[f64]) -> Self {
        let joints = shapes
            .iter()
            .enumerate()
            .map(|(j, &shape)| JointReference { shape, offset: offsets.get(j).copied().unwrap_or(0.0) })
            .collect();
        Self { joints }
    }

    /// The 2-DOF arm's references, no offsets.
    pub fn two_dof() -> Self {
        Self::new(&two_dof_shapes(), &[])
    }

    /// Number of joints covered.
    pub fn joints(&self) -> usize {
        self.joints.len()
    }

    /// Desired position of joint `joint` (0-based) at time t. `None` if the joint is not covered.
    pub fn position(&self, joint: usize, t: f64) -> Option<f64> {
        self.joints.get(joint).map(|r| r.offset + r.shape.at(t))
    }

    /// The window x_d(kT), x_d((k+1)T), x_d((k+2)T) a controller needs at tick k.
    pub fn window(&self, joint: usize, tick: u64, period: f64) -> Option<[f64; 3]> {
        let at = |j: u64| self.position(joint, (tick + j) as f64 * period);
        Some([at(0)?, at(1)?, at(2)?])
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
}
