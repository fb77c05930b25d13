//! `SerialChain::new` refuses bad descriptions with a `ChainError` that
//! names the link (index and name), and accepts edge cases that are valid.

mod common;

use common::robots::{link, pa10_links};
use nm_dynamics::{ChainError, DhConvention, JointType, LinkSpec, SerialChain, MAX_DOF};

const G: [f64; 3] = [0.0, 0.0, -9.81];

fn build(links: Vec<LinkSpec>) -> Result<SerialChain, ChainError> {
    SerialChain::new(links, DhConvention::Modified, G)
}

/// The PA10 with `edit` applied to link 3 ("S4") must be refused naming
/// link 3 with a problem containing `needle`.
fn refused(edit: impl Fn(&mut LinkSpec), needle: &str) {
    let mut links = pa10_links();
    edit(&mut links[3]);
    match build(links) {
        Err(ChainError::Link { index, name, problem }) => {
            assert_eq!((index, name.as_str()), (3, "S4"), "wrong link for {needle:?}");
            assert!(problem.contains(needle), "problem {problem:?} lacks {needle:?}");
        }
        other => panic!("expected a link error containing {needle:?}, got {other:?}"),
    }
}

#[test]
fn the_unedited_pa10_is_accepted() {
    // Control for every refusal below: the same edits on a valid base.
    assert!(build(pa10_links()).is_ok());
}

#[test]
fn bad_mass_is_refused() {
    refused(|l| l.mass = 0.0, "mass must be positive");
    refused(|l| l.mass = -1.0, "mass must be positive");
    refused(|l| l.mass = f64::NAN, "non-finite value in mass");
}

#[test]
fn bad_inertia_is_refused() {
    let spd = "inertia is not symmetric positive definite";
    refused(|l| l.inertia[0][1] = 1e-3, spd); // not symmetric
    refused(|l| l.inertia[2][2] = -1e-3, spd); // indefinite
    refused(|l| l.inertia = [[0.0; 3]; 3], spd);
    refused(|l| l.inertia = [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.0]], spd);
    // Positive definite but no rigid body has it: Izz > Ixx + Iyy.
    refused(
        |l| l.inertia = [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.05]],
        "inertia violates the triangle inequality",
    );
    refused(|l| l.inertia[1][1] = f64::INFINITY, "non-finite value in inertia");
}

#[test]
fn non_finite_geometry_and_friction_are_refused() {
    refused(|l| l.alpha = f64::NAN, "non-finite value in alpha");
    refused(|l| l.a = f64::INFINITY, "non-finite value in a");
    refused(|l| l.d = f64::NAN, "non-finite value in d");
    refused(|l| l.com[1] = f64::NAN, "non-finite value in com");
    refused(|l| l.viscous = f64::NAN, "non-finite value in viscous");
    refused(|l| l.armature = -0.1, "armature must be >= 0");
    refused(|l| l.viscous = -1.0, "viscous friction must be >= 0");
    refused(|l| l.coulomb = -1.0, "Coulomb friction must be >= 0");
    refused(|l| l.coulomb_eps = -0.01, "coulomb_eps must be >= 0");
}

#[test]
fn bad_limits_are_refused() {
    refused(|l| l.position_limits = (1.0, -1.0), "position limits: min must be < max");
    refused(|l| l.position_limits = (1.0, 1.0), "position limits: min must be < max");
    refused(|l| l.position_limits = (f64::NAN, 1.0), "non-finite value in position_limits");
    refused(|l| l.velocity_limit = 0.0, "velocity limit must be > 0");
    refused(|l| l.velocity_limit = f64::NAN, "velocity limit must be > 0");
    refused(|l| l.effort_limit = -5.0, "effort limit must be > 0");
}

#[test]
fn sizes_and_gravity_are_checked() {
    assert_eq!(build(vec![]).unwrap_err(), ChainError::Size(0));
    let r = JointType::Revolute;
    let many: Vec<LinkSpec> = (0..=MAX_DOF)
        .map(|j| link(&format!("L{j}"), r, [0.0, 0.1, 0.0, 0.0], 1.0, [0.05, 0.0, 0.0], [0.01; 3]))
        .collect();
    assert_eq!(build(many.clone()).unwrap_err(), ChainError::Size(MAX_DOF + 1));
    assert!(build(many[..MAX_DOF].to_vec()).is_ok(), "MAX_DOF links must be accepted");
    let bad_g = SerialChain::new(pa10_links(), DhConvention::Standard, [0.0, f64::NAN, -9.81]);
    assert_eq!(bad_g.unwrap_err(), ChainError::Gravity);
}

#[test]
fn the_first_bad_link_is_named_and_messages_read_well() {
    let mut links = pa10_links();
    links[5].mass = 0.0;
    links[2].inertia[0][1] = 1.0;
    let err = build(links).unwrap_err();
    assert_eq!(err.to_string(), "link 2 (\"S3\"): inertia is not symmetric positive definite");
    assert_eq!(ChainError::Size(9).to_string(), "a serial chain needs 1 to 8 links, got 9");
    let _: &dyn std::error::Error = &err;
}

#[test]
fn physical_edge_cases_are_accepted() {
    let mut links = pa10_links();
    // A flat plate: Izz = Ixx + Iyy (equality in the triangle inequality).
    links[0].inertia = [[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]];
    // A full, non-diagonal but symmetric positive definite tensor.
    links[1].inertia = [[0.05, 0.01, -0.005], [0.01, 0.06, 0.002], [-0.005, 0.002, 0.03]];
    // Unbounded limits, unsmoothed Coulomb friction.
    links[2].position_limits = (f64::NEG_INFINITY, f64::INFINITY);
    links[2].velocity_limit = f64::INFINITY;
    links[3].coulomb_eps = 0.0;
    let chain = build(links.clone()).expect("valid edge cases");
    assert_eq!(chain.links(), &links[..]);
    assert_eq!(chain.convention(), DhConvention::Modified);
}
