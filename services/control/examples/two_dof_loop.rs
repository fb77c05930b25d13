//! Tuning aid: the in-process 2-DOF loop, printing the SPEC §8 figures.
//!
//! `cargo run --release -p nm-control --example two_dof_loop -- dnbc [k1 k2 q2 r2]`
//! `cargo run --release -p nm-control --example two_dof_loop -- dnbs [k1 k2 p1 q1 r1 p2 q2 r2]`
#[path = "../tests/common/closed_loop.rs"]
mod closed_loop;

use nm_control::{Dnbc, Dnbs, JointController};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scheme = args.first().map(String::as_str).unwrap_or("dnbc");
    let a: Vec<f64> = args.iter().skip(1).filter_map(|s| s.parse().ok()).collect();
    let ctl: Vec<Box<dyn JointController>> = (0..2)
        .map(|j| -> Box<dyn JointController> {
            if scheme == "dnbs" {
                let mut c = closed_loop::dnbs_config(j);
                if a.len() >= 2 {
                    c.k1 = a[0];
                    c.k2 = a[1];
                }
                if a.len() >= 5 {
                    c.ekf1.p0 = a[2];
                    c.ekf1.q = a[3];
                    c.ekf1.r = a[4];
                }
                if a.len() >= 8 {
                    c.ekf2.p0 = a[5];
                    c.ekf2.q = a[6];
                    c.ekf2.r = a[7];
                }
                Box::new(Dnbs::new(c).unwrap())
            } else {
                let mut c = closed_loop::dnbc_config(j);
                if a.len() >= 2 {
                    c.k1 = a[0];
                    c.k2 = a[1];
                }
                if a.len() >= 4 {
                    c.ekf2.q = a[2];
                    c.ekf2.r = a[3];
                }
                Box::new(Dnbc::new(c).unwrap())
            }
        })
        .collect();
    for (j, f) in closed_loop::run(ctl, 20.0).iter().enumerate() {
        println!(
            "joint {}: mse {:.4e} max|u| {:.2} sat {:.4} du {:.4} rms {:.3}",
            j + 1,
            f.mse,
            f.max_abs_torque,
            f.saturated_fraction,
            f.mean_abs_du,
            f.rms_torque
        );
    }
}
