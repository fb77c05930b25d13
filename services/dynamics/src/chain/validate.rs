//! Checks of one [`LinkSpec`] at construction time.

use super::{ChainError, LinkSpec};
use nalgebra::Matrix3;

/// Relative tolerance of the symmetry and triangle-inequality tests: the
/// inertia is compared against its own largest entry / principal moment, so
/// tensors typed with ~15 significant digits pass, and a thin rod or flat
/// plate (equality in the triangle inequality) passes too.
const REL_TOL: f64 = 1e-9;

fn refuse(index: usize, link: &LinkSpec, problem: &str) -> ChainError {
    ChainError::Link { index, name: link.name.clone(), problem: problem.to_string() }
}

/// Validates link `index`: every geometric, inertial and friction value
/// finite; `mass > 0`; inertia symmetric positive definite with principal
/// moments satisfying `I1 + I2 >= I3` (each permutation); armature, friction
/// and `coulomb_eps >= 0`; position limits not NaN with `min < max`;
/// velocity and effort limits `> 0` (limits may be infinite).
pub(super) fn check_link(index: usize, link: &LinkSpec) -> Result<(), ChainError> {
    check_finite(link).map_err(|field| refuse(index, link, &format!("non-finite value in {field}")))?;
    if link.mass <= 0.0 {
        return Err(refuse(index, link, "mass must be positive"));
    }
    check_inertia(&link.inertia).map_err(|p| refuse(index, link, p))?;
    let nonnegative = [
        (link.armature, "armature must be >= 0"),
        (link.viscous, "viscous friction must be >= 0"),
        (link.coulomb, "Coulomb friction must be >= 0"),
        (link.coulomb_eps, "coulomb_eps must be >= 0"),
    ];
    if let Some((_, problem)) = nonnegative.iter().find(|(v, _)| *v < 0.0) {
        return Err(refuse(index, link, problem));
    }
    check_limits(link).map_err(|p| refuse(index, link, p))
}

/// Name of the first non-finite field (limits excepted), if any.
fn check_finite(link: &LinkSpec) -> Result<(), &'static str> {
    let scalars = [
        (link.alpha, "alpha"),
        (link.a, "a"),
        (link.theta, "theta"),
        (link.d, "d"),
        (link.mass, "mass"),
        (link.armature, "armature"),
        (link.viscous, "viscous"),
        (link.coulomb, "coulomb"),
        (link.coulomb_eps, "coulomb_eps"),
    ];
    if let Some((_, name)) = scalars.iter().find(|(v, _)| !v.is_finite()) {
        return Err(name);
    }
    if !link.com.iter().all(|v| v.is_finite()) {
        return Err("com");
    }
    if !link.inertia.iter().flatten().all(|v| v.is_finite()) {
        return Err("inertia");
    }
    Ok(())
}

/// Symmetric (to [`REL_TOL`] of the largest entry), positive definite, and
/// principal moments obeying the triangle inequality.
fn check_inertia(i: &[[f64; 3]; 3]) -> Result<(), &'static str> {
    const NOT_SPD: &str = "inertia is not symmetric positive definite";
    let m = Matrix3::from_fn(|r, c| i[r][c]);
    let scale = m.amax();
    let asym = (m - m.transpose()).amax();
    if !(scale > 0.0) || asym > REL_TOL * scale {
        return Err(NOT_SPD);
    }
    let sym = (m + m.transpose()) * 0.5;
    let ev = sym.symmetric_eigenvalues();
    let (lo, hi) = (ev.min(), ev.max());
    if !(lo > 0.0 && lo > REL_TOL * hi) {
        return Err(NOT_SPD);
    }
    let sum = ev.sum();
    // I_a + I_b >= I_c for every permutation  <=>  sum - 2 I_max >= 0.
    if sum - 2.0 * hi < -REL_TOL * sum {
        return Err("inertia violates the triangle inequality");
    }
    Ok(())
}

/// `min < max` (neither NaN), `velocity_limit > 0`, `effort_limit > 0`.
fn check_limits(link: &LinkSpec) -> Result<(), &'static str> {
    let (lo, hi) = link.position_limits;
    if lo.is_nan() || hi.is_nan() {
        return Err("non-finite value in position_limits (NaN)");
    }
    if !(lo < hi) {
        return Err("position limits: min must be < max");
    }
    if !(link.velocity_limit > 0.0) {
        return Err("velocity limit must be > 0");
    }
    if !(link.effort_limit > 0.0) {
        return Err("effort limit must be > 0");
    }
    Ok(())
}

/// A [`super::DhConvention::Frames`] link: it has a frame, finite, with a
/// non-zero axis.
pub(super) fn check_frame(index: usize, link: &LinkSpec) -> Result<(), ChainError> {
    let Some(f) = link.frame else {
        return Err(refuse(index, link, "no joint frame (origin and axis): every link of a frames chain needs one"));
    };
    if !f.xyz.iter().chain(&f.rpy).chain(&f.axis).all(|v| v.is_finite()) {
        return Err(refuse(index, link, "non-finite value in the joint frame"));
    }
    if f.axis.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-9 {
        return Err(refuse(index, link, "the joint axis is zero"));
    }
    Ok(())
}
