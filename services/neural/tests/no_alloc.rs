//! The per-step functions never allocate (STYLE "preallocated workspace").
//! A counting global allocator records allocations made by this thread.

use nm_neural::{logistic, EkfConfig, EkfTrainer, HighOrderTerms, UpdateOutcome};

#[global_allocator]
static GLOBAL: nm_testkit::Counting = nm_testkit::Counting;

use nm_testkit::allocs;

#[test]
fn update_predict_eval_never_allocate() {
    let terms = HighOrderTerms::new(2, vec![vec![(0, 1)], vec![(0, 2)], vec![(0, 1), (1, 1)], vec![]]).unwrap();
    let mut ekf = EkfTrainer::new(&[0.0; 4], EkfConfig::uniform(4, 10.0, 1e-3, 0.1, 0.9)).unwrap();
    // A second trainer whose guard fires on every step: Q = I adds 4 to
    // trace(P(0)) = 40 > p_max = 41 (exercises the reset path).
    let mut cfg = EkfConfig::uniform(4, 10.0, 1.0, 0.1, 0.9);
    cfg.p_max = 41.0;
    let mut guarded = EkfTrainer::new(&[0.0; 4], cfg).unwrap();
    let mut z = [0.0; 4];
    let mut seen = [0u32; 3];
    let mut count = |o: UpdateOutcome| {
        seen[match o {
            UpdateOutcome::Updated => 0,
            UpdateOutcome::Reset => 1,
            UpdateOutcome::Rejected => 2,
        }] += 1
    };
    let before = allocs();
    for k in 0..2000 {
        let x = (k as f64 * 0.01).sin();
        terms.eval(&[logistic(x, 1.0), logistic(-x, 1.0)], &mut z);
        // A NaN error every 7th step is Rejected.
        let e = if k % 7 == 0 { f64::NAN } else { x * x - ekf.predict(&z) };
        count(ekf.update(&z, e));
        count(guarded.update(&z, 0.1));
    }
    let during = allocs() - before;
    assert_eq!(during, 0, "{during} allocations in the per-step path");
    assert!(seen.iter().all(|&c| c > 0), "every outcome exercised: {seen:?}");
    // Positive control: the counter does see allocations.
    let before = allocs();
    let _ = ekf.min_eigenvalue_p();
    assert!(allocs() > before, "allocation counter is not counting");
}
