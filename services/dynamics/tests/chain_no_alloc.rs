//! The per-call `SerialChain` functions never allocate (STYLE "preallocated
//! workspace"). A counting global allocator records allocations made by this
//! thread (as in services/neural/tests/no_alloc.rs).

mod common;

use common::robots::pa10;
use common::SplitMix64;
use nm_dynamics::{Dynamics, Rk4};

#[global_allocator]
static GLOBAL: nm_testkit::Counting = nm_testkit::Counting;

use nm_testkit::allocs;

#[test]
fn pa10_dynamics_never_allocate() {
    let chain = pa10();
    let mut rk4 = Rk4::new(7);
    let mut rng = SplitMix64(0xa110_c001);
    let (mut q, mut dq, mut ddq) = ([0.0; 7], [0.0; 7], [0.0; 7]);
    let (mut tau, mut m, mut g, mut f) = ([0.0; 7], [0.0; 49], [0.0; 7], [0.0; 7]);
    let mut origins = [[0.0; 3]; 7];
    let (mut ok, mut energy) = (0u32, 0.0);
    let before = allocs();
    for _ in 0..1000 {
        for j in 0..7 {
            (q[j], dq[j], ddq[j]) = (rng.uniform(-3.0, 3.0), rng.uniform(-2.0, 2.0), rng.uniform(-3.0, 3.0));
        }
        chain.rnea(&q, &dq, &ddq, &mut tau);
        chain.crba(&q, &mut m);
        chain.gravity(&q, &mut g);
        chain.friction(&dq, &mut f);
        ok += u32::from(chain.forward(&q, &dq, &tau, &mut ddq));
        energy += chain.energy(&q, &dq);
        chain.frame_origins(&q, &mut origins);
        ok += u32::from(rk4.step(&chain, &mut q, &mut dq, &g, 1e-3));
    }
    // The refusal path (non-finite input) must not allocate either.
    ok += u32::from(!chain.forward(&[f64::NAN; 7], &dq, &tau, &mut ddq));
    let during = allocs() - before;
    assert_eq!(during, 0, "{during} allocations in the per-call path");
    assert_eq!(ok, 2001, "every forward/RK4 call succeeded and NaN was refused");
    assert!(energy.is_finite() && m[0] > 0.0, "calls did real work");
    // Positive control: the counter does see allocations.
    let before = allocs();
    let copy = chain.clone();
    assert!(allocs() > before, "allocation counter is not counting");
    drop(copy);
}
