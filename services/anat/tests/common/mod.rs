//! Shared test fixtures: a 5-joint model of independent double integrators
//! and the ANAT wires (numbers from launch/robots/anat.toml).
#![allow(dead_code)]

use nm_anat::{FaultConfig, JointWire, VirtualAnat};
use nm_dynamics::{ArmSimulator, Dynamics, Encoder};
use std::f64::consts::{FRAC_PI_2, TAU};

/// ANAT control period (s).
pub const T: f64 = 0.005;
/// Start position of the plant (and the wires' `zero`).
pub const Q0: [f64; 5] = [0.9, 0.0, 0.1, -0.2, 0.3];

/// `m_i ddq_i = tau_i`: no gravity, no friction, exact under RK4 for a
/// constant torque (q = q0 + v0 t + tau t² / 2m).
#[derive(Clone, Debug)]
pub struct DoubleIntegrators(pub Vec<f64>);

impl Dynamics for DoubleIntegrators {
    fn dof(&self) -> usize {
        self.0.len()
    }
    fn mass_matrix(&self, _q: &[f64], m: &mut [f64]) {
        let n = self.0.len();
        m[..n * n].fill(0.0);
        for i in 0..n {
            m[i * n + i] = self.0[i];
        }
    }
    fn gravity(&self, _q: &[f64], g: &mut [f64]) {
        g.fill(0.0);
    }
    fn friction(&self, _dq: &[f64], f: &mut [f64]) {
        f.fill(0.0);
    }
    fn inverse(&self, _q: &[f64], _dq: &[f64], ddq: &[f64], tau: &mut [f64]) {
        for i in 0..self.0.len() {
            tau[i] = self.0[i] * ddq[i];
        }
    }
    fn forward(&self, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) -> bool {
        for i in 0..self.0.len() {
            ddq[i] = tau[i] / self.0[i];
        }
        q.iter().chain(dq).chain(tau).all(|x| x.is_finite())
    }
    fn energy(&self, _q: &[f64], dq: &[f64]) -> f64 {
        self.0.iter().zip(dq).map(|(m, v)| 0.5 * m * v * v).sum()
    }
}

/// Masses / inertias of the test model.
pub const MASS: [f64; 5] = [100.0, 1.0, 5.0, 0.2, 0.1];

/// The ANAT's five wires with zero = `Q0`.
pub fn anat_wires() -> Vec<JointWire> {
    let rot = TAU / 409_600.0;
    let mut w = vec![JointWire::for_joint(true, 1e-5, 500.0, (0.57, 1.27), 0.5, Q0[0])];
    for (j, e) in [60.0, 40.0, 20.0, 8.0].into_iter().enumerate() {
        w.push(JointWire::for_joint(false, rot, e, (-FRAC_PI_2, FRAC_PI_2), 2.0, Q0[j + 1]));
    }
    w
}

/// A virtual ANAT on the double integrators, at rest at `Q0`.
pub fn device(faults: FaultConfig) -> VirtualAnat<DoubleIntegrators> {
    let enc = [Encoder::with_resolution(None); 5];
    let sim = ArmSimulator::new(DoubleIntegrators(MASS.to_vec()), &Q0, &[0.0; 5], &enc, 1);
    VirtualAnat::new(sim, anat_wires(), T, faults).expect("valid device")
}
