//! The closed-form 2-DOF arm against Pinocchio 4.1.0 (RNEA, CRBA,
//! generalized gravity) and against the reference values of PLANTS.md.

mod common;

use common::{assert_close, frictionless_arm};
use nm_dynamics::Dynamics;
use serde_json::Value;
use std::f64::consts::PI;

/// Cases copied from `/work/shared/fixtures/pinocchio-4.1.0.json`
/// (key `arm2dof_vertical`), see `tests/data/README.md`.
const FIXTURE: &str = include_str!("data/pinocchio-4.1.0-arm2dof.json");

fn vec2(v: &Value) -> [f64; 2] {
    let a = v.as_array().expect("fixture: expected an array");
    assert_eq!(a.len(), 2, "fixture: expected 2 entries");
    [a[0].as_f64().expect("number"), a[1].as_f64().expect("number")]
}

#[test]
fn matches_pinocchio_fixtures() {
    let cases: Value = serde_json::from_str(FIXTURE).expect("fixture parses");
    let cases = cases.as_array().expect("fixture is an array");
    assert_eq!(cases.len(), 5, "expected the 5 Pinocchio cases");
    let arm = frictionless_arm();
    for (k, c) in cases.iter().enumerate() {
        let (q, dq, ddq) = (vec2(&c["q"]), vec2(&c["dq"]), vec2(&c["ddq"]));
        let (tau_ref, g_ref) = (vec2(&c["tau"]), vec2(&c["g"]));
        let m_rows = c["M"].as_array().expect("M rows");
        let m_ref = [vec2(&m_rows[0]), vec2(&m_rows[1])];
        let mut tau = [0.0; 2];
        arm.inverse(&q, &dq, &ddq, &mut tau);
        let mut g = [0.0; 2];
        arm.gravity(&q, &mut g);
        let mut m = [0.0; 4];
        arm.mass_matrix(&q, &mut m);
        for i in 0..2 {
            assert_close(tau[i], tau_ref[i], 1e-9, &format!("case {k} tau[{i}]"));
            assert_close(g[i], g_ref[i], 1e-9, &format!("case {k} g[{i}]"));
            for j in 0..2 {
                assert_close(m[2 * i + j], m_ref[i][j], 1e-9, &format!("case {k} M[{i}][{j}]"));
            }
        }
    }
}

#[test]
fn matches_plants_md_reference_values() {
    let arm = frictionless_arm();
    // M at q2 = 0 (printed to 6 decimals).
    let mut m = [0.0; 4];
    arm.mass_matrix(&[0.3, 0.0], &mut m);
    let m_ref = [2.519188, 0.185748, 0.185748, 0.101940];
    for i in 0..4 {
        assert!((m[i] - m_ref[i]).abs() <= 5e-7, "M[{i}] = {} vs {}", m[i], m_ref[i]);
    }
    // q = (pi/2, pi/4): g (4 decimals) and M11 (6 decimals).
    let q = [PI / 2.0, PI / 4.0];
    let mut g = [0.0; 2];
    arm.gravity(&q, &mut g);
    assert!((g[0] - 39.7577).abs() <= 5e-5, "g1 = {}", g[0]);
    assert!((g[1] - 1.2919).abs() <= 5e-5, "g2 = {}", g[1]);
    arm.mass_matrix(&q, &mut m);
    assert!((m[0] - 2.470094).abs() <= 5e-7, "M11 = {}", m[0]);
    // Inverse dynamics, no friction (6 decimals).
    let mut tau = [0.0; 2];
    arm.inverse(&[0.5, -0.3], &[1.0, -2.0], &[0.3, 0.7], &mut tau);
    assert!((tau[0] - 19.685379).abs() <= 5e-7, "tau1 = {}", tau[0]);
    assert!((tau[1] - 0.464164).abs() <= 5e-7, "tau2 = {}", tau[1]);
}
