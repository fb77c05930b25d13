//! Tuning aid: the in-process 2-DOF DNBC loop, printing the SPEC §8 figures.
//! `cargo run --release -p nm-control --example two_dof_loop -- [k1 k2 q2 r2]`
#[path = "../tests/common/closed_loop.rs"]
mod closed_loop;

fn main() {
    let a: Vec<f64> = std::env::args().skip(1).filter_map(|s| s.parse().ok()).collect();
    let mut cfgs = [closed_loop::default_config(0), closed_loop::default_config(1)];
    for c in cfgs.iter_mut() {
        if a.len() >= 2 { c.k1 = a[0]; c.k2 = a[1]; }
        if a.len() >= 4 { c.ekf2.q = a[2]; c.ekf2.r = a[3]; }
    }
    let f = closed_loop::run(cfgs, 20.0);
    for (j, f) in f.iter().enumerate() {
        println!("joint {}: mse {:.4e} max|u| {:.2} sat {:.4} du {:.4} rms {:.3}", j + 1, f.mse, f.max_abs_torque, f.saturated_fraction, f.mean_abs_du, f.rms_torque);
    }
}
