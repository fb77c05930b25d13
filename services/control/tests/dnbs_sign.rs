//! The DNBS update sign convention (docs/dnbs.md): each update moves its
//! network's output against its error; the dissertation's literal sign on the
//! virtual-control network makes the loop diverge.

mod common;

use common::closed_loop::{dnbs_config, run, PERIOD};
use nm_control::{Dnbs, JointController, Measurement, Reference};

#[test]
fn one_update_raises_the_virtual_control_when_the_joint_lags() {
    let mut c = Dnbs::new(dnbs_config(0)).unwrap();
    let still = Measurement::new(0.0, 0.0);
    let ahead = Reference([0.01, 0.01, 0.01]); // the joint lags its reference by 0.01 rad
                                               // surface = x2 - alpha1, and x2 = 0: alpha1 = -surface.
    let alpha_before = -c.step(still, ahead, PERIOD).surface;
    let alpha_after = -c.step(still, ahead, PERIOD).surface;
    assert!(alpha_before > 0.0, "the nominal law already asks for velocity: {alpha_before}");
    assert!(alpha_after > alpha_before, "alpha1 {alpha_before} -> {alpha_after}: learning must ask for more velocity");
}

#[test]
fn the_literal_sign_on_the_first_network_makes_tracking_far_worse() {
    let pair = |literal: bool| -> Vec<Box<dyn JointController>> {
        (0..2)
            .map(|j| {
                let c = Dnbs::new(dnbs_config(j)).unwrap();
                let c = if literal && j == 0 { c.with_literal_dissertation_sign() } else { c };
                Box::new(c) as Box<dyn JointController>
            })
            .collect()
    };
    let ours = run(pair(false), 10.0)[0].mse;
    let literal = run(pair(true), 10.0)[0].mse;
    eprintln!("joint 1 MSE over 10 s: convergent sign {ours:e}, literal sign {literal:e}");
    assert!(literal > 100.0 * ours, "literal {literal:e} vs ours {ours:e}");
}
