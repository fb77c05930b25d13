//! Activation functions (SPEC §2).

/// Logistic activation `S(v) = 1 / (1 + exp(-beta v))` (RHONN, SPEC §2).
///
/// `v` is the (dimensionless or physical) input, `beta > 0` the slope; the
/// result lies in `[0, 1]`, with `S(0) = 1/2` and `dS/dv = beta S (1 - S)`.
/// Evaluated without overflow for any finite `beta v` (large `|beta v|`
/// saturates to exactly 0 or 1). Returns NaN only if `v` or `beta` is NaN
/// (or `beta v` is `0 * inf`). Never allocates.
pub fn logistic(v: f64, beta: f64) -> f64 {
    let x = beta * v;
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        // exp(x) <= 1 here, so neither branch can overflow.
        let e = x.exp();
        e / (1.0 + e)
    }
}

#[cfg(test)]
mod tests {
    use super::logistic;

    #[test]
    fn logistic_values_symmetry_and_saturation() {
        assert_eq!(logistic(0.0, 3.0), 0.5);
        // S(1) with beta = 1: 1/(1+e^-1) = 0.7310585786300049.
        assert!((logistic(1.0, 1.0) - 0.731_058_578_630_004_9).abs() < 1e-15);
        // S(-v) = 1 - S(v).
        for &v in &[0.1, 0.7, 2.5, 9.0] {
            assert!((logistic(-v, 1.3) + logistic(v, 1.3) - 1.0).abs() < 1e-15);
        }
        assert_eq!(logistic(1e6, 1.0), 1.0);
        assert_eq!(logistic(-1e6, 1.0), 0.0);
        assert!(logistic(f64::NAN, 1.0).is_nan());
    }
}
