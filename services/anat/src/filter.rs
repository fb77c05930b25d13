//! Second-order state-variable filter (SVF): differentiates and low-passes
//! the measured position at once.
//!
//! Continuous model, input `q`: `x1' = x2`, `x2' = ω² (q − x1) − 2 ζ ω x2`,
//! i.e. `x' = A x + B q` with `A = [[0, 1], [−ω², −2ζω]]`, `B = [0, ω²]`.
//! Outputs: `x1` (filtered position), `x2` (velocity).
//!
//! Discretized exactly over period `T` for an input that is linear between
//! samples (first-order/"triangle" hold), which holds a constant input
//! exactly as a zero-order hold does:
//! `x(k+1) = Φ x(k) + Γ0 q(k) + Γ1 (q(k+1) − q(k))`, with
//!
//! * `Φ = e^{AT}` in closed form: `A = sI + N`, `s = −ζω`, `N² = δ I`,
//!   `δ = ω²(ζ² − 1)`, so `e^{AT} = e^{sT} (ch I + sh N)` with
//!   `ch = cosh(√δ T)`, `sh = sinh(√δ T)/√δ` (cos/sin for δ < 0, series
//!   near δ = 0; valid for ζ < 1, = 1, > 1);
//! * `Γ0 = A⁻¹(Φ − I)B = (I − Φ)[1, 0]ᵀ` (the ZOH input matrix);
//! * `Γ1 = (1/T)∫₀ᵀ e^{A(T−τ)} B τ dτ = [1, 0]ᵀ + (Φ − I) c / T`,
//!   `c = A⁻²B = [2ζ/ω, −1]ᵀ`.
//!
//! Why not a pure ZOH: at 25 Hz, T = 5 ms (ωT ≈ 0.79) the
//! ZOH response sampled at the instants is biased by the staircase: a ramp's
//! velocity reads 5 % low and a 0.5 Hz sine's amplitude 5 % low. With the
//! linear hold a ramp gives exactly its slope and the update uses the newest
//! sample, so the only lag is the continuous filter's (≈ 2ζ ω_in / ω rad).
//! Without a measurement ([`Svf::predict`]) the last input is held.

use serde::{Deserialize, Serialize};

/// SVF tuning: natural frequency `ω = 2π · bandwidth_hz` and damping `ζ`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvfConfig {
    /// Natural frequency (Hz, > 0; default 200). Measured on the ANAT under
    /// DNBC (docs/anat-protocol.md): at 25 Hz the filter's lag makes the
    /// loop unstable, at 100 Hz joints 4–5 track 1.5–3.5× worse than with
    /// raw differences, from 200 Hz on the MSE is that of raw differences.
    pub bandwidth_hz: f64,
    /// Damping ratio (> 0; default 0.9).
    pub damping: f64,
}

impl Default for SvfConfig {
    fn default() -> Self {
        Self { bandwidth_hz: 200.0, damping: 0.9 }
    }
}

/// `(Φ, Γ0, Γ1)` of the exact discretization (see the module doc) for
/// `ω` (rad/s), `ζ`, `T` (s); `None` unless all three are finite and > 0.
pub fn discretize(omega: f64, zeta: f64, period: f64) -> Option<Discrete> {
    if !(omega.is_finite() && zeta.is_finite() && period.is_finite()) {
        return None;
    }
    if !(omega > 0.0 && zeta > 0.0 && period > 0.0) {
        return None;
    }
    let (s, t) = (-zeta * omega, period);
    let delta = omega * omega * (zeta * zeta - 1.0);
    let z = delta * t * t;
    let (ech, esh) = if z.abs() < 1e-6 {
        let e = (s * t).exp();
        (e * (1.0 + z / 2.0 + z * z / 24.0), e * t * (1.0 + z / 6.0 + z * z / 120.0))
    } else if delta > 0.0 {
        // e^{sT} cosh(rT) and e^{sT} sinh(rT)/r without overflow (s + r <= 0).
        let r = delta.sqrt();
        let lo = ((s - r) * t).exp();
        let m1 = (2.0 * r * t).exp_m1();
        (lo * (1.0 + m1 / 2.0), lo * m1 / (2.0 * r))
    } else {
        let r = (-delta).sqrt();
        let e = (s * t).exp();
        (e * (r * t).cos(), e * (r * t).sin() / r)
    };
    let zw = zeta * omega;
    let phi = [[ech + esh * zw, esh], [-esh * omega * omega, ech - esh * zw]];
    let g0 = [1.0 - phi[0][0], -phi[1][0]];
    let c = [2.0 * zeta / omega, -1.0];
    let g1 =
        [1.0 + ((phi[0][0] - 1.0) * c[0] + phi[0][1] * c[1]) / t, (phi[1][0] * c[0] + (phi[1][1] - 1.0) * c[1]) / t];
    Some(Discrete { phi, g0, g1 })
}

/// Matrices of the discretized SVF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discrete {
    /// Transition matrix `Φ = e^{AT}`.
    pub phi: [[f64; 2]; 2],
    /// Input matrix of the held part `Γ0`.
    pub g0: [f64; 2],
    /// Input matrix of the linear part `Γ1`.
    pub g1: [f64; 2],
}

impl Discrete {
    /// `Φ x + Γ0 q0 + Γ1 (q1 − q0)`.
    pub fn step(&self, x: [f64; 2], q0: f64, q1: f64) -> [f64; 2] {
        let (p, d) = (&self.phi, q1 - q0);
        [
            p[0][0] * x[0] + p[0][1] * x[1] + self.g0[0] * q0 + self.g1[0] * d,
            p[1][0] * x[0] + p[1][1] * x[1] + self.g0[1] * q0 + self.g1[1] * d,
        ]
    }
}

/// A discretized SVF with its state; fixed size, never allocates.
#[derive(Clone, Debug, PartialEq)]
pub struct Svf {
    omega: f64,
    zeta: f64,
    period: f64,
    d: Discrete,
    x: [f64; 2],
    input: f64,
}

impl Svf {
    /// A filter at rest at 0 for `cfg` and period `period` (s); `None` if a
    /// value is not finite and > 0.
    pub fn new(cfg: &SvfConfig, period: f64) -> Option<Self> {
        let omega = std::f64::consts::TAU * cfg.bandwidth_hz;
        let d = discretize(omega, cfg.damping, period)?;
        Some(Self { omega, zeta: cfg.damping, period, d, x: [0.0; 2], input: 0.0 })
    }

    /// Re-discretizes for a new period (s) if it differs; false (unchanged)
    /// if `period` is not finite and > 0.
    pub fn set_period(&mut self, period: f64) -> bool {
        if period == self.period {
            return true;
        }
        match discretize(self.omega, self.zeta, period) {
            Some(d) => {
                (self.d, self.period) = (d, period);
                true
            }
            None => false,
        }
    }

    /// Starts at rest at `q`: `x = [q, 0]`, held input `q`.
    pub fn reset(&mut self, q: f64) {
        self.reset_moving(q, 0.0);
    }

    /// Starts at `q` moving at `v`: `x = [q, v]`, held input `q` (both finite, or unchanged).
    pub fn reset_moving(&mut self, q: f64, v: f64) {
        if q.is_finite() && v.is_finite() {
            self.x = [q, v];
            self.input = q;
        }
    }

    /// One period ending with measurement `q`, the input taken linear from
    /// the previous input to `q` (a non-finite `q` is ignored: the previous
    /// input is held, as in [`predict`](Self::predict)).
    pub fn update(&mut self, q: f64) {
        let q = if q.is_finite() { q } else { self.input };
        self.x = self.d.step(self.x, self.input, q);
        self.input = q;
    }

    /// One period without a measurement: the last input is held.
    pub fn predict(&mut self) {
        self.x = self.d.step(self.x, self.input, self.input);
    }

    /// Filtered position `x1`.
    pub fn position(&self) -> f64 {
        self.x[0]
    }

    /// Velocity estimate `x2`.
    pub fn velocity(&self) -> f64 {
        self.x[1]
    }

    /// The discretized matrices.
    pub fn discrete(&self) -> &Discrete {
        &self.d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RK4 of the ODE with the input linear from q0 to q1 over [0, t].
    fn rk4(omega: f64, zeta: f64, x: [f64; 2], (q0, q1): (f64, f64), t: f64, steps: usize) -> [f64; 2] {
        let f = |s: f64, x: [f64; 2]| {
            let q = q0 + (q1 - q0) * s / t;
            [x[1], omega * omega * (q - x[0]) - 2.0 * zeta * omega * x[1]]
        };
        let h = t / steps as f64;
        let mut x = x;
        for i in 0..steps {
            let s = i as f64 * h;
            let k1 = f(s, x);
            let k2 = f(s + h / 2.0, [x[0] + h / 2.0 * k1[0], x[1] + h / 2.0 * k1[1]]);
            let k3 = f(s + h / 2.0, [x[0] + h / 2.0 * k2[0], x[1] + h / 2.0 * k2[1]]);
            let k4 = f(s + h, [x[0] + h * k3[0], x[1] + h * k3[1]]);
            for i in 0..2 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        x
    }

    #[test]
    fn matches_fine_rk4_for_all_damping_regimes() {
        for zeta in [0.3, 0.9, 1.0, 1.0 + 1e-9, 1.5, 4.0] {
            for wt in [0.01, 0.3, 1.0, 3.0] {
                let (omega, t) = (100.0, wt / 100.0);
                let dis = discretize(omega, zeta, t).unwrap();
                let x0 = [0.3, -2.0];
                for q in [(1.2, 1.2), (1.2, -0.7)] {
                    let exact = rk4(omega, zeta, x0, q, t, 20_000);
                    let d = dis.step(x0, q.0, q.1);
                    assert!((d[0] - exact[0]).abs() < 1e-6, "ζ={zeta} ωT={wt}: {d:?} vs {exact:?}");
                    assert!((d[1] - exact[1]).abs() < 1e-6, "ζ={zeta} ωT={wt}: {d:?} vs {exact:?}");
                }
            }
        }
    }

    #[test]
    fn ramp_gives_its_slope() {
        let (t, v) = (0.005, 0.37);
        let mut f = Svf::new(&SvfConfig::default(), t).unwrap();
        f.reset(0.0);
        for k in 0..400 {
            f.update(v * k as f64 * t);
        }
        assert!((f.velocity() - v).abs() < 1e-9 * v + 1e-12, "{}", f.velocity());
    }

    #[test]
    fn sine_amplitude_and_phase() {
        let (t, a, w) = (0.005, 0.5, std::f64::consts::TAU * 0.5);
        // A low bandwidth, so that the lag is measurable at this sampling.
        let mut f = Svf::new(&SvfConfig { bandwidth_hz: 25.0, damping: 0.9 }, t).unwrap();
        f.reset(0.0);
        let (mut peak, mut lag) = (0.0f64, 0.0);
        for k in 0..4000 {
            let tk = k as f64 * t;
            f.update(a * (w * tk).sin());
            // Steady state over the last cycles: v ≈ a w cos(w t_k − φ).
            if k >= 2000 {
                let v = f.velocity();
                if v > peak {
                    peak = v;
                    lag = w * k as f64 * t % std::f64::consts::TAU;
                }
            }
        }
        let lag = if lag > std::f64::consts::PI { lag - std::f64::consts::TAU } else { lag };
        assert!((peak / (a * w) - 1.0).abs() < 0.02, "gain {}", peak / (a * w));
        assert!(lag > 0.0 && lag < 0.1, "phase lag {lag} rad");
    }

    #[test]
    fn stable_up_to_omega_t_10() {
        for wt in [0.1, 1.0, 3.0, 6.0, 10.0] {
            for zeta in [0.2, 0.9, 1.0, 3.0] {
                let mut f =
                    Svf::new(&SvfConfig { bandwidth_hz: wt / std::f64::consts::TAU, damping: zeta }, 1.0).unwrap();
                f.reset(5.0);
                for _ in 0..2000 {
                    f.update(1.0);
                }
                assert!((f.position() - 1.0).abs() < 1e-6 && f.velocity().abs() < 1e-6, "ωT={wt} ζ={zeta}");
                let p = f.discrete().phi;
                let (tr, det) = (p[0][0] + p[1][1], p[0][0] * p[1][1] - p[0][1] * p[1][0]);
                assert!(det < 1.0 && tr.abs() < 1.0 + det, "Jury: ωT={wt} ζ={zeta}");
            }
        }
        assert!(Svf::new(&SvfConfig::default(), f64::NAN).is_none());
    }
}
