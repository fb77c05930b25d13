//! HighOrderTerms: evaluation against hand-computed products, refusal of
//! malformed term lists.

use nm_neural::{logistic, HighOrderTerms, TermsError};

#[test]
fn eval_matches_hand_computed_products() {
    let t =
        HighOrderTerms::new(3, vec![vec![(0, 1)], vec![(0, 2)], vec![(0, 1), (1, 1)], vec![], vec![(2, 3), (1, 2)]])
            .unwrap();
    assert_eq!((t.len(), t.n_inputs(), t.is_empty()), (5, 3, false));
    let mut out = [0.0; 5];
    t.eval(&[0.5, 2.0, -3.0], &mut out);
    // 0.5, 0.5^2, 0.5*2, 1 (bias), (-3)^3 * 2^2 — all exact in binary.
    assert_eq!(out, [0.5, 0.25, 1.0, 1.0, -108.0]);

    // With logistic activations: [S(x1), S(x1)^2, S(x1) S(x2), 1].
    let t = HighOrderTerms::new(2, vec![vec![(0, 1)], vec![(0, 2)], vec![(0, 1), (1, 1)], vec![]]).unwrap();
    let (x1, x2, beta) = (0.3_f64, -1.2_f64, 2.0_f64);
    let (s1, s2) = (1.0 / (1.0 + (-beta * x1).exp()), 1.0 / (1.0 + (-beta * x2).exp()));
    let mut z = [0.0; 4];
    t.eval(&[logistic(x1, beta), logistic(x2, beta)], &mut z);
    let want = [s1, s1 * s1, s1 * s2, 1.0];
    for (a, b) in z.iter().zip(&want) {
        assert!((a - b).abs() < 1e-15, "{z:?} vs {want:?}");
    }
}

#[test]
fn eval_with_wrong_lengths_fills_nan() {
    let t = HighOrderTerms::new(2, vec![vec![(0, 1)], vec![(1, 1)]]).unwrap();
    let mut out = [0.0; 2];
    t.eval(&[1.0], &mut out);
    assert!(out.iter().all(|v| v.is_nan()));
    let mut short = [0.0; 1];
    t.eval(&[1.0, 2.0], &mut short);
    assert!(short[0].is_nan());
    t.eval(&[1.0, 2.0], &mut out);
    assert_eq!(out, [1.0, 2.0]);
}

#[test]
fn bad_terms_are_refused() {
    let err = |n, terms| HighOrderTerms::new(n, terms).unwrap_err();
    assert_eq!(err(2, vec![]), TermsError::NoTerms);
    assert_eq!(
        err(2, vec![vec![(0, 1)], vec![(2, 1)]]),
        TermsError::IndexOutOfRange { term: 1, index: 2, n_inputs: 2 }
    );
    assert_eq!(err(2, vec![vec![(1, 0)]]), TermsError::ZeroPower { term: 0, index: 1 });
    assert_eq!(err(2, vec![vec![(1, 1 << 31)]]), TermsError::PowerTooLarge { term: 0, index: 1 });
    assert_eq!(err(2, vec![vec![(0, 1), (1, 1), (0, 2)]]), TermsError::RepeatedInput { term: 0, index: 0 });
    assert_eq!(
        err(2, vec![vec![], vec![(0, 1), (1, 2)], vec![(1, 2), (0, 1)]]),
        TermsError::DuplicateTerm { first: 1, second: 2 }
    );
    assert_eq!(err(2, vec![vec![], vec![]]), TermsError::DuplicateTerm { first: 0, second: 1 });
    // Messages name the offending term.
    assert!(TermsError::ZeroPower { term: 3, index: 1 }.to_string().contains("terms[3]"));
    // Edge: a bias-only network over no inputs is valid.
    assert_eq!(HighOrderTerms::new(0, vec![vec![]]).unwrap().len(), 1);
}
