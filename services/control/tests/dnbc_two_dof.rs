//! DNBC in one process on the 2-DOF plant (no IPC) tracks the reference.
mod common;
use common::closed_loop::{default_config, run};

/// Published real-time figures (SPEC §8), rad².
const PUBLISHED: [f64; 2] = [8.3325e-6, 1.5e-3];

#[test]
fn dnbc_tracks_the_two_dof_reference_with_smooth_torque() {
    let f = run([default_config(0), default_config(1)], 20.0);
    let limits = [150.0, 15.0];
    for j in 0..2 {
        let f = &f[j];
        assert!(f.mse <= PUBLISHED[j], "joint {}: mse {:e} above the published {:e}", j + 1, f.mse, PUBLISHED[j]);
        assert!(f.max_abs_torque <= limits[j], "joint {}: |u| {}", j + 1, f.max_abs_torque);
        assert!(f.saturated_fraction <= 0.01, "joint {}: saturated {}", j + 1, f.saturated_fraction);
        assert!(f.mean_abs_du <= 0.05, "joint {}: mean |du| {}", j + 1, f.mean_abs_du);
        // The loop did real work: holding the arm against gravity takes torque.
        assert!(f.rms_torque > 0.05 * limits[j], "joint {}: rms {} suspiciously small", j + 1, f.rms_torque);
    }
}

#[test]
fn learning_is_what_cancels_gravity_and_coupling() {
    // The same loop with the velocity block's learning slowed 10^6 times: the
    // structure alone (no learned gravity, friction, coupling) tracks far worse.
    let mut cfgs = [default_config(0), default_config(1)];
    for c in cfgs.iter_mut() {
        c.ekf2.eta = 1e-6;
    }
    let frozen = run(cfgs, 10.0);
    let learned = run([default_config(0), default_config(1)], 10.0);
    for j in 0..2 {
        assert!(
            frozen[j].mse > 10.0 * learned[j].mse,
            "joint {}: frozen {:e} vs learned {:e}",
            j + 1,
            frozen[j].mse,
            learned[j].mse
        );
    }
}
