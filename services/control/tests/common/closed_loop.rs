//! The 2-DOF arm under two DNBC joint controllers in one process and one
//! thread, no IPC: plant, encoders and controllers exactly as in the mesh.

use nm_control::metrics::{Figures, JointMetrics};
use nm_control::{Dnbc, DnbcConfig, JointController, Measurement, Reference};
use nm_control::dnbc::EkfSettings;
use nm_dynamics::{ArmSimulator, TwoDofArm, TwoDofParams, TWO_DOF_ENCODERS};
use nm_trajectory::Trajectory;

pub const PERIOD: f64 = 0.0025;

/// The default gains of launch/two_dof.toml (keep the two in step).
pub fn default_config(joint: usize) -> DnbcConfig {
    let ekf = EkfSettings { p0: 1e-2, q: 1e-6, r: 1e-2, eta: 1.0 };
    let common = DnbcConfig {
        k1: 0.95,
        k2: 0.5,
        u0: 150.0,
        inertia: 2.5,
        beta_q: 1.0,
        beta_dq: 5.0,
        ekf1: EkfSettings { p0: 1e-4, q: 1e-10, r: 1e-6, eta: 1.0 },
        ekf2: ekf,
        max_abs_q: 10.0,
        max_abs_dq: 50.0,
        chi1_0: 0.0,
    };
    match joint {
        0 => common,
        _ => DnbcConfig { u0: 15.0, inertia: 0.1, ..common },
    }
}

/// Run `duration` seconds; returns the figures per joint and the trajectory of
/// (t, q, u) per joint if `record`.
pub fn run(cfgs: [DnbcConfig; 2], duration: f64) -> [Figures; 2] {
    let mut sim = ArmSimulator::new(
        TwoDofArm::new(TwoDofParams::dissertation()),
        &[0.0, 0.0],
        &[0.0, 0.0],
        &TWO_DOF_ENCODERS,
        10,
    );
    let mut ctl = cfgs.map(|c| Dnbc::new(c).expect("valid config"));
    let tr = Trajectory::two_dof();
    let mut met = cfgs.map(|c| JointMetrics::new(c.u0, 1.0));
    let ticks = (duration / PERIOD).round() as u64;
    let (mut qm, mut dqm) = ([0.0; 2], [0.0; 2]);
    for k in 0..ticks {
        let t = k as f64 * PERIOD;
        sim.measure(PERIOD, &mut qm, &mut dqm);
        let mut u = [0.0; 2];
        for j in 0..2 {
            let r = Reference(tr.window(j, k, PERIOD).unwrap());
            u[j] = ctl[j].step(Measurement::new(qm[j], dqm[j]), r, PERIOD).u;
            met[j].add(t, sim.q()[j] - r.0[0], u[j]);
        }
        assert!(sim.step(&u, PERIOD), "integration failed at tick {k}");
    }
    [met[0].figures(), met[1].figures()]
}
