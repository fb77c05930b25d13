//! The recorder's per-joint and run figures from a small synthetic run: two
//! joints of the 2-DOF launch file, 2 s, each tick's state made up so every
//! figure has a value worked out by hand.

use super::*;

fn launch() -> Launch {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../two_dof.toml");
    nm_runtime::load_launch(&path).unwrap()
}

/// Ticks of the synthetic run (2 s at T = 2.5 ms).
const TICKS: u64 = 800;

/// Tick k's made-up plant state: joint 1 off its reference by 0.01 rad,
/// its torque at the limit (150 N m) on every fourth tick of the second
/// second and 75 N m else; joint 2 off by +-0.02 rad, alternating, its
/// torque alternating 1 and 3 N m; joint 2 under its fallback on ticks
/// 100-109 (with a miss on 100), its measurement rejected on 300-304;
/// joint 1's identifier error 1e-3 on every tick.
fn state(k: u64, tr: &nm_trajectory::Trajectory) -> PlantState {
    let mut s = PlantState::empty(2);
    s.tick = k;
    s.time = k as f64 * 0.0025;
    let sign = if k.is_multiple_of(2) { 1.0 } else { -1.0 };
    s.q[0] = tr.position(0, s.time).unwrap() + 0.01;
    s.q[1] = tr.position(1, s.time).unwrap() + 0.02 * sign;
    s.u[0] = if s.time >= 1.0 && k.is_multiple_of(4) { 150.0 } else { 75.0 };
    s.u[1] = if k.is_multiple_of(2) { 1.0 } else { 3.0 };
    s.ident_error[0] = 1e-3;
    s.misses[1] = u32::from(k >= 100);
    s.mode[1] = if (100..110).contains(&k) { joint_mode::FALLBACK } else { joint_mode::CONTROLLER };
    s.status = [ipc_types::command_status::OK as u8; ipc_types::MAX_JOINTS];
    if (300..305).contains(&k) {
        s.status[1] = ipc_types::command_status::MEASUREMENT_REJECTED as u8;
    }
    if (100..110).contains(&k) {
        s.status[1] = ipc_types::command_status::NO_COMMAND as u8;
    }
    s
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1e-12)
}

#[test]
fn the_per_joint_figures_of_a_synthetic_run_are_the_ones_worked_out_by_hand() {
    let launch = launch();
    let tr = launch.trajectory();
    let out = std::env::temp_dir().join(format!("nm-record-test-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let mut rec = Recorder::new(&launch, tr.clone(), &out).unwrap();
    for k in 0..TICKS {
        // Tick 500 never arrives: one lost sample.
        if k != 500 {
            rec.add(&state(k, &tr), 1_000_000 * k).unwrap();
        }
    }
    let (joints, run) = rec.finish(&launch, "m", &[0, 3]).unwrap();
    let (j1, j2) = (&joints[0], &joints[1]);
    // MSE over the ticks received: 0.01² and 0.02².
    assert!(close(j1.mse, 1e-4) && close(j2.mse, 4e-4), "{} {}", j1.mse, j2.mse);
    // Effort from t = 1 s (tick 400): 399 ticks (500 lost), those of 400,
    // 404, …, 796 at the limit but the lost one: 99.
    assert_eq!(j1.ticks, TICKS - 1);
    assert!(close(j1.saturated_fraction, 99.0 / 399.0), "{}", j1.saturated_fraction);
    assert!(close(j1.max_abs_torque, 150.0) && j2.saturated_fraction == 0.0);
    // Joint 2's |du| is 2 N m on every effort tick (the first against tick
    // 399's torque) but across the lost tick (499 to 501: 0): 398 x 2 / 399, over 15 N m.
    assert!(close(j2.mean_abs_du, 398.0 * 2.0 / 399.0 / 15.0), "{}", j2.mean_abs_du);
    assert!(close(j1.ident_mse.unwrap(), 1e-6) && j2.ident_mse.is_none(), "{:?} {:?}", j1.ident_mse, j2.ident_mse);
    assert_eq!((j1.deadline_misses, j2.deadline_misses), (0, 1));
    assert_eq!((j1.fallback_ticks, j2.fallback_ticks), (0, 10));
    assert_eq!((j2.measurements_rejected, j2.no_reference, j1.measurements_rejected), (5, 0, 0));
    assert_eq!((j1.restarts, j2.restarts), (0, 3));
    assert!(j1.within_position_limits && j2.within_position_limits);
    assert_eq!((run.ticks_expected, run.ticks_received, run.lost_samples), (8000, TICKS - 1, 1));
    // timeseries.csv: a header and a row per tick received.
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, TICKS);
    assert!(csv.starts_with("t,q1,qd1,chi1,u1,mode1,q2,qd2,chi2,u2,mode2,miss1,miss2\n"), "{}", &csv[..80]);
    let _ = std::fs::remove_dir_all(&out);
}
