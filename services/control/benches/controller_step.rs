//! Compute cost of one control step per scheme (and of one plant step), on the
//! inputs of a real 2-DOF run, in ns: median and p99 over many steps.
//!
//! `cargo bench -p nm-control --bench controller_step` prints the table and
//! writes `results/bench/controller_step.json` at the repository root.
//! Each step is timed alone with two `Instant::now()` calls; the cost of that
//! pair (measured here, "timer" row) is included in every figure.

#[path = "../tests/common/closed_loop.rs"]
mod closed_loop;

use std::time::Instant;

use closed_loop::{dnbc_pair, dnbs_pair, PERIOD};
use nm_control::{JointController, Measurement, Reference};
use nm_dynamics::{ArmSimulator, TwoDofArm, TwoDofParams, TWO_DOF_ENCODERS};
use nm_trajectory::Trajectory;

const STEPS: u64 = 200_000;

struct Row {
    case: String,
    median_ns: u64,
    p99_ns: u64,
    samples: usize,
}

fn summarize(case: &str, mut ns: Vec<u64>) -> Row {
    ns.sort_unstable();
    let at = |q: f64| ns[((q * ns.len() as f64) as usize).min(ns.len() - 1)];
    Row { case: case.to_string(), median_ns: at(0.5), p99_ns: at(0.99), samples: ns.len() }
}

/// Run the closed loop for STEPS ticks, timing every controller step (per
/// joint) and every plant step.
fn closed_loop(mut ctl: Vec<Box<dyn JointController>>) -> ([Vec<u64>; 2], Vec<u64>) {
    let mut sim =
        ArmSimulator::new(TwoDofArm::new(TwoDofParams::dissertation()), &[0.0; 2], &[0.0; 2], &TWO_DOF_ENCODERS, 10);
    let tr = Trajectory::two_dof();
    let (mut qm, mut dqm) = ([0.0; 2], [0.0; 2]);
    let mut t_ctl = [Vec::with_capacity(STEPS as usize), Vec::with_capacity(STEPS as usize)];
    let mut t_plant = Vec::with_capacity(STEPS as usize);
    for k in 0..STEPS {
        sim.measure(PERIOD, &mut qm, &mut dqm);
        let mut u = [0.0; 2];
        for j in 0..2 {
            let r = Reference(tr.window(j, k % 8000, PERIOD).unwrap());
            let m = Measurement::new(qm[j], dqm[j]);
            let t0 = Instant::now();
            u[j] = std::hint::black_box(ctl[j].step(m, r, PERIOD)).u;
            t_ctl[j].push(t0.elapsed().as_nanos() as u64);
        }
        if k % 8000 == 7999 {
            // Start the reference over from rest so the 20 s trajectory repeats.
            let _ = sim.reset(&[0.0; 2], &[0.0; 2]);
        }
        let t0 = Instant::now();
        std::hint::black_box(sim.step(&u, PERIOD));
        t_plant.push(t0.elapsed().as_nanos() as u64);
    }
    (t_ctl, t_plant)
}

fn main() {
    let timer: Vec<u64> = (0..STEPS)
        .map(|_| {
            let t0 = Instant::now();
            t0.elapsed().as_nanos() as u64
        })
        .collect();
    let mut rows = vec![summarize("timer (Instant pair, included below)", timer)];
    let (dnbc, plant) = closed_loop(dnbc_pair());
    let (dnbs, _) = closed_loop(dnbs_pair());
    for (scheme, t) in [("dnbc", dnbc), ("dnbs", dnbs)] {
        for (j, v) in t.into_iter().enumerate() {
            rows.push(summarize(&format!("{scheme} step, 2-DOF joint {}", j + 1), v));
        }
    }
    rows.push(summarize("plant step, 2-DOF (RK4, 10 sub-steps)", plant));
    println!("{:<42} {:>10} {:>10} {:>9}", "case", "median ns", "p99 ns", "samples");
    for r in &rows {
        println!("{:<42} {:>10} {:>10} {:>9}", r.case, r.median_ns, r.p99_ns, r.samples);
    }
    let json: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "  {{\"case\": \"{}\", \"median_ns\": {}, \"p99_ns\": {}, \"samples\": {}}}",
                r.case, r.median_ns, r.p99_ns, r.samples
            )
        })
        .collect();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results/bench");
    let path = dir.join("controller_step.json");
    match std::fs::create_dir_all(&dir).and_then(|_| std::fs::write(&path, format!("[\n{}\n]\n", json.join(",\n")))) {
        Ok(()) => println!("written: {}", path.display()),
        Err(e) => eprintln!("cannot write {}: {e}", path.display()),
    }
}
