//! What a real arm adds to the simulated plant (`[plant]` delay_ticks,
//! motor_lag, encoder_noise, torque_ripple; issue 18, docs/plant-realism.md):
//! a [`Stage`] around the plant that delays, lags and ripples the torque on
//! its way in and adds encoder noise on the way out. friction_scale and
//! payload change the model itself ([`plant_robot`]). With every key at its
//! default none of this is built, and the plant is exactly what it was.

use nm_config::{Realism, RobotFile};
use nm_dynamics::Gauss;

use crate::Stage;

/// Ripple periods per joint revolution (or per 2 pi m of a prismatic joint).
pub const RIPPLE_ORDER: f64 = 36.0;

/// Count size for the noise of a joint the robot file gives no encoder:
/// 2 pi / 409,600 rad (the ANAT's modules), 10 µm for a prismatic joint.
fn default_count(prismatic: bool) -> f64 {
    if prismatic {
        1e-5
    } else {
        std::f64::consts::TAU / 409_600.0
    }
}

/// The robot file the plant integrates: the launch file's, with the
/// friction scaled and the payload added to the last link (at its centre of
/// mass: its mass grows, its inertia about the centre does not).
pub fn plant_robot(robot: &RobotFile, r: &Realism) -> RobotFile {
    let mut robot = robot.clone();
    for l in &mut robot.link {
        l.viscous *= r.friction_scale;
        l.coulomb *= r.friction_scale;
    }
    if let Some(last) = robot.link.last_mut() {
        last.mass += r.payload;
    }
    robot
}

/// The plant as a real arm's drives and sensors present it.
pub struct RealisticPlant {
    inner: Box<dyn Stage>,
    r: Realism,
    /// The last `delay_ticks` commands, oldest at `head`.
    queue: Vec<Vec<f64>>,
    head: usize,
    /// The lagged torque, per joint.
    lagged: Vec<f64>,
    /// The torque handed to the plant this period (scratch).
    out: Vec<f64>,
    /// Encoder noise: the count size per joint and the last noise sample.
    count: Vec<f64>,
    noise: Vec<f64>,
    gauss: Gauss,
    /// The true state (scratch, for the ripple).
    q: Vec<f64>,
    dq: Vec<f64>,
}

impl RealisticPlant {
    /// Wrap `inner` (n joints; `prismatic[j]` and the encoder resolutions of
    /// the robot file, for the noise's count size).
    pub fn new(inner: Box<dyn Stage>, r: Realism, resolutions: &[Option<f64>], prismatic: &[bool]) -> Self {
        let n = resolutions.len();
        let count = resolutions.iter().zip(prismatic).map(|(res, &p)| res.unwrap_or(default_count(p))).collect();
        Self {
            inner,
            r,
            queue: vec![vec![0.0; n]; r.delay_ticks as usize],
            head: 0,
            lagged: vec![0.0; n],
            out: vec![0.0; n],
            count,
            noise: vec![0.0; n],
            gauss: Gauss(r.seed),
            q: vec![0.0; n],
            dq: vec![0.0; n],
        }
    }
}

impl Stage for RealisticPlant {
    /// The reading with white noise of `encoder_noise` counts RMS on each
    /// position; the velocity, differentiated from the noisy positions as
    /// the plant's own is, sees the noise's difference over the period.
    fn measure(&mut self, period: f64, q: &mut [f64], dq: &mut [f64]) {
        self.inner.measure(period, q, dq);
        if self.r.encoder_noise > 0.0 {
            for j in 0..q.len() {
                let n = self.r.encoder_noise * self.count[j] * self.gauss.next();
                q[j] += n;
                dq[j] += (n - self.noise[j]) / period;
                self.noise[j] = n;
            }
        }
    }

    fn truth(&self, q: &mut [f64], dq: &mut [f64]) {
        self.inner.truth(q, dq);
    }

    /// `u` enters the queue; what the plant gets is the command of
    /// `delay_ticks` periods ago, through the first-order lag (exact for a
    /// torque held over the period, evaluated once per period), times the
    /// position ripple.
    fn step(&mut self, u: &[f64], period: f64) -> Result<(), String> {
        if self.queue.is_empty() {
            self.out.copy_from_slice(u);
        } else {
            self.out.copy_from_slice(&self.queue[self.head]);
            self.queue[self.head].copy_from_slice(u);
            self.head = (self.head + 1) % self.queue.len();
        }
        if self.r.motor_lag > 0.0 {
            let a = 1.0 - (-period / self.r.motor_lag).exp();
            for (s, o) in self.lagged.iter_mut().zip(self.out.iter_mut()) {
                *s += a * (*o - *s);
                *o = *s;
            }
        }
        if self.r.torque_ripple > 0.0 {
            self.inner.truth(&mut self.q, &mut self.dq);
            for (o, q) in self.out.iter_mut().zip(&self.q) {
                *o *= 1.0 + self.r.torque_ripple * (RIPPLE_ORDER * q).sin();
            }
        }
        self.inner.step(&self.out, period)
    }
}
