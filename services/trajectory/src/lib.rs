//! Reference trajectories (SPEC §7) as pure functions of time.
//!
//! Time is an argument (t = k T, s); nothing here reads a clock.

/// One joint's smooth-start trajectory of the 2-DOF arm:
/// `x_d(t) = b (1 - e^{d t^3}) + c (1 - e^{d t^3}) sin(w t)`, rad.
///
/// With d < 0 the ramp `1 - e^{d t^3}` starts at 0 with zero first and second
/// derivatives, so the arm starts at rest at q = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothStartSine {
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub w: f64,
}

impl SmoothStartSine {
    /// x_d(t), rad.
    pub fn position(&self, t: f64) -> f64 {
        let ramp = 1.0 - (self.d * t * t * t).exp();
        self.b * ramp + self.c * ramp * (self.w * t).sin()
    }
}

/// The 2-DOF arm's references of SPEC §7, joint 1 then joint 2.
pub const TWO_DOF: [SmoothStartSine; 2] = [
    SmoothStartSine { b: core::f64::consts::FRAC_PI_4, c: core::f64::consts::PI / 18.0, d: -2.0, w: 5.0 },
    SmoothStartSine { b: core::f64::consts::FRAC_PI_3, c: 25.0 * core::f64::consts::PI / 36.0, d: -1.8, w: 1.0 },
];

/// A reference for every joint of a robot.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    /// One [`SmoothStartSine`] per joint (the 2-DOF arm's family).
    SmoothStartSine(Vec<SmoothStartSine>),
}

impl Trajectory {
    /// The 2-DOF arm's references.
    pub fn two_dof() -> Self {
        Self::SmoothStartSine(TWO_DOF.to_vec())
    }

    /// Number of joints covered.
    pub fn joints(&self) -> usize {
        match self {
            Self::SmoothStartSine(v) => v.len(),
        }
    }

    /// Desired position of joint `joint` (0-based) at time t. `None` if the joint is not covered.
    pub fn position(&self, joint: usize, t: f64) -> Option<f64> {
        match self {
            Self::SmoothStartSine(v) => v.get(joint).map(|s| s.position(t)),
        }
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
        assert!((mean - core::f64::consts::FRAC_PI_3).abs() < 0.25, "mean {mean}");
        assert_eq!(tr.position(2, 1.0), None);
    }

    #[test]
    fn window_is_three_consecutive_samples() {
        let tr = Trajectory::two_dof();
        let w = tr.window(0, 100, 0.0025).unwrap();
        assert_eq!(w[2], tr.position(0, 102.0 * 0.0025).unwrap());
        assert!(w[0] < w[1] && w[1] < w[2], "rising at t = 0.25 s: {w:?}");
    }
}
