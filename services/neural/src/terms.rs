//! High-order terms: the regressor `z` of a RHONN/HONN output (SPEC §2).

use std::fmt;

/// Why a list of high-order terms was refused by [`HighOrderTerms::new`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TermsError {
    /// The list has no terms (the regressor would have length 0).
    NoTerms,
    /// Term `term` refers to input `index`, but there are only `n_inputs`.
    IndexOutOfRange { term: usize, index: usize, n_inputs: usize },
    /// Term `term` raises input `index` to the power 0 (write the bias as the
    /// empty product `vec![]` instead).
    ZeroPower { term: usize, index: usize },
    /// Term `term` raises input `index` to a power above `i32::MAX`.
    PowerTooLarge { term: usize, index: usize },
    /// Term `term` lists input `index` twice (give one factor with the summed
    /// power instead).
    RepeatedInput { term: usize, index: usize },
    /// Terms `first` and `second` are the same product (up to factor order):
    /// the regressor would have two identical, perfectly collinear entries.
    DuplicateTerm { first: usize, second: usize },
}

impl fmt::Display for TermsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoTerms => write!(f, "terms: the list of high-order terms is empty"),
            Self::IndexOutOfRange { term, index, n_inputs } => {
                write!(f, "terms[{term}]: input index {index} out of range (n_inputs = {n_inputs})")
            }
            Self::ZeroPower { term, index } => {
                write!(f, "terms[{term}]: input {index} has power 0 (use the empty product for a bias)")
            }
            Self::PowerTooLarge { term, index } => {
                write!(f, "terms[{term}]: power of input {index} exceeds i32::MAX")
            }
            Self::RepeatedInput { term, index } => {
                write!(f, "terms[{term}]: input {index} appears more than once")
            }
            Self::DuplicateTerm { first, second } => {
                write!(f, "terms[{second}]: same product as terms[{first}]")
            }
        }
    }
}

impl std::error::Error for TermsError {}

/// A fixed list of high-order terms over `n_inputs` activated inputs.
///
/// Term `j` is a list of `(input index i, power p)` factors and evaluates to
/// `z_j = prod_(i,p) act_i^p`; the empty product is the bias `z_j = 1`.
/// Example over `act = [S(x1), S(x2)]`:
/// `[[(0,1)], [(0,2)], [(0,1),(1,1)], []]` gives
/// `z = [S(x1), S(x1)^2, S(x1) S(x2), 1]`.
///
/// Built once ([`new`](Self::new) allocates); [`eval`](Self::eval) never
/// allocates.
#[derive(Clone, Debug, PartialEq)]
pub struct HighOrderTerms {
    terms: Vec<Vec<(usize, u32)>>,
    n_inputs: usize,
}

impl HighOrderTerms {
    /// Validates and stores the terms (factor order within a term is kept).
    ///
    /// Fails with [`TermsError`] if the list is empty, an index is
    /// `>= n_inputs`, a power is 0 or above `i32::MAX`, an input repeats
    /// within a term, or two terms are the same product.
    pub fn new(n_inputs: usize, terms: Vec<Vec<(usize, u32)>>) -> Result<Self, TermsError> {
        if terms.is_empty() {
            return Err(TermsError::NoTerms);
        }
        for (j, term) in terms.iter().enumerate() {
            check_term(j, term, n_inputs)?;
        }
        check_duplicates(&terms)?;
        Ok(Self { terms, n_inputs })
    }

    /// Number of terms L (the length of the regressor `z`).
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Always false: a term list is never empty (see [`new`](Self::new)).
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Number of activated inputs the terms are built over.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    /// The terms as given to [`new`](Self::new).
    pub fn terms(&self) -> &[Vec<(usize, u32)>] {
        &self.terms
    }

    /// `out[j] = prod over (i, p) in term j of act[i]^p` (`out[j] = 1` for the
    /// empty product), for `j = 0..len()`.
    ///
    /// `act` holds the already-activated inputs (the caller applies
    /// [`logistic`](crate::logistic) or `tanh`), length `n_inputs()`; `out`
    /// has length `len()`. On a length mismatch every entry of `out` is set
    /// to NaN (no panic), so an EKF update with it is rejected. Non-finite
    /// activations propagate. Never allocates.
    pub fn eval(&self, act: &[f64], out: &mut [f64]) {
        if act.len() != self.n_inputs || out.len() != self.terms.len() {
            out.fill(f64::NAN);
            return;
        }
        for (o, term) in out.iter_mut().zip(&self.terms) {
            // Powers were checked to fit in i32 by `new`.
            *o = term.iter().map(|&(i, p)| act[i].powi(p as i32)).product();
        }
    }
}

/// Checks the factors of term `j`: index range, power range, no repeats.
fn check_term(j: usize, term: &[(usize, u32)], n_inputs: usize) -> Result<(), TermsError> {
    for (f, &(index, power)) in term.iter().enumerate() {
        if index >= n_inputs {
            return Err(TermsError::IndexOutOfRange { term: j, index, n_inputs });
        }
        if power == 0 {
            return Err(TermsError::ZeroPower { term: j, index });
        }
        if i32::try_from(power).is_err() {
            return Err(TermsError::PowerTooLarge { term: j, index });
        }
        if term[..f].iter().any(|&(i, _)| i == index) {
            return Err(TermsError::RepeatedInput { term: j, index });
        }
    }
    Ok(())
}

/// Refuses two terms that are the same product (compared sorted by index).
fn check_duplicates(terms: &[Vec<(usize, u32)>]) -> Result<(), TermsError> {
    let sorted: Vec<Vec<(usize, u32)>> = terms
        .iter()
        .map(|t| {
            let mut s = t.clone();
            s.sort_unstable();
            s
        })
        .collect();
    for second in 1..sorted.len() {
        if let Some(first) = sorted[..second].iter().position(|t| *t == sorted[second]) {
            return Err(TermsError::DuplicateTerm { first, second });
        }
    }
    Ok(())
}
