//! Prismatic joints: a vertical slider, and a slider carrying a revolute
//! link in a vertical plane, against hand-derived closed forms (both DH
//! conventions).

mod common;

use common::robots::{link, modified_to_standard};
use common::{assert_close, SplitMix64};
use nm_dynamics::{DhConvention, Dynamics, JointType, LinkSpec, SerialChain};
use std::f64::consts::FRAC_PI_2;

const G: f64 = 9.81;
const GRAVITY: [f64; 3] = [0.0, 0.0, -G];

/// One vertical slider: `d = q`, axis = world z (up), mass `m`, armature `ma`.
fn slider(m: f64, ma: f64) -> LinkSpec {
    let mut l = link("slider", JointType::Prismatic, [0.0; 4], m, [0.02, -0.01, 0.15], [0.1, 0.2, 0.15]);
    l.armature = ma;
    l
}

#[test]
fn vertical_slider_weighs_m_g_and_has_mass_m_plus_armature() {
    let (m, ma) = (3.5, 0.4);
    let chain = SerialChain::new(vec![slider(m, ma)], DhConvention::Modified, GRAVITY).expect("valid");
    for q in [-0.3, 0.0, 0.8] {
        let (mut g, mut mm, mut tau) = ([0.0], [0.0], [0.0]);
        chain.gravity(&[q], &mut g);
        chain.crba(&[q], &mut mm);
        chain.rnea(&[q], &[1.7], &[-2.0], &mut tau);
        assert_close(g[0], m * G, 1e-12, "g");
        assert_close(mm[0], m + ma, 1e-12, "M");
        assert_close(tau[0], (m + ma) * -2.0 + m * G, 1e-12, "rnea");
        // V = m g z_com, z_com = q + 0.15; T = (m + ma) dq² / 2.
        let e = 0.5 * (m + ma) * 1.7 * 1.7 + m * G * (q + 0.15);
        assert_close(chain.energy(&[q], &[1.7]), e, 1e-12, "energy");
    }
}

/// Slider parameters, then a revolute link of mass `m2`, COM `lc` along its
/// x axis (plus an offset `cz` along its own joint axis, which must not
/// matter), `Izz` about its COM, hinged at `a` from the slider axis with a
/// horizontal joint axis (`alpha = pi/2`), both with armature.
struct PrLinks {
    m1: f64,
    arm1: f64,
    m2: f64,
    lc: f64,
    cz: f64,
    izz: f64,
    a: f64,
    arm2: f64,
}

const P: PrLinks = PrLinks { m1: 2.0, arm1: 0.3, m2: 1.2, lc: 0.25, cz: 0.03, izz: 0.02, a: 0.1, arm2: 0.01 };

fn pr_links(p: &PrLinks) -> Vec<LinkSpec> {
    let s = slider(p.m1, p.arm1);
    let mut r =
        link("hinge", JointType::Revolute, [FRAC_PI_2, p.a, 0.0, 0.0], p.m2, [p.lc, 0.0, p.cz], [0.015, 0.03, p.izz]);
    r.armature = p.arm2;
    vec![s, r]
}

/// By hand: COM of link 2 at `(a + lc cos q2, -cz, q1 + lc sin q2)`, so
/// ```text
/// M = [ m1 + m2 + arm1,  m2 lc c2 ;  m2 lc c2,  m2 lc² + Izz + arm2 ]
/// tau1 = M11 ddq1 + M12 ddq2 - m2 lc s2 dq2² + (m1 + m2) g
/// tau2 = M12 ddq1 + M22 ddq2 + m2 g lc c2
/// ```
fn closed_form(p: &PrLinks, q: &[f64; 2], dq: &[f64; 2], ddq: &[f64; 2]) -> ([f64; 4], [f64; 2], [f64; 2]) {
    let (s2, c2) = q[1].sin_cos();
    let m12 = p.m2 * p.lc * c2;
    let m = [p.m1 + p.m2 + p.arm1, m12, m12, p.m2 * p.lc * p.lc + p.izz + p.arm2];
    let g = [(p.m1 + p.m2) * G, p.m2 * G * p.lc * c2];
    let tau =
        [m[0] * ddq[0] + m[1] * ddq[1] - p.m2 * p.lc * s2 * dq[1] * dq[1] + g[0], m[2] * ddq[0] + m[3] * ddq[1] + g[1]];
    (m, g, tau)
}

type ClosedForm = fn(&[f64; 2], &[f64; 2], &[f64; 2]) -> ([f64; 4], [f64; 2], [f64; 2]);

/// `links` built in both conventions (the standard one derived with
/// `modified_to_standard`) against `closed` at 20 random states: M, g, RNEA
/// to 1e-12 relative, forward(RNEA) = ddq to 1e-10.
fn check_both_conventions(links: Vec<LinkSpec>, gravity: [f64; 3], closed: ClosedForm, seed: u64) {
    let chains = [
        ("modified", SerialChain::new(links.clone(), DhConvention::Modified, gravity).expect("valid")),
        ("standard", SerialChain::new(modified_to_standard(&links), DhConvention::Standard, gravity).expect("valid")),
    ];
    let mut rng = SplitMix64(seed);
    for k in 0..20 {
        let mut r = |s: f64| [rng.uniform(-s, s), rng.uniform(-s, s)];
        let (q, dq, ddq) = (r(3.0), r(2.0), r(4.0));
        let (m_ref, g_ref, tau_ref) = closed(&q, &dq, &ddq);
        for (label, chain) in &chains {
            let what = |s: String| format!("{label} case {k}: {s}");
            let (mut m, mut g, mut tau, mut back) = ([0.0; 4], [0.0; 2], [0.0; 2], [0.0; 2]);
            chain.crba(&q, &mut m);
            chain.gravity(&q, &mut g);
            chain.rnea(&q, &dq, &ddq, &mut tau);
            (0..4).for_each(|i| assert_close(m[i], m_ref[i], 1e-12, &what(format!("M[{i}]"))));
            for i in 0..2 {
                assert_close(g[i], g_ref[i], 1e-12, &what(format!("g[{i}]")));
                assert_close(tau[i], tau_ref[i], 1e-12, &what(format!("tau[{i}]")));
            }
            assert!(chain.forward(&q, &dq, &tau, &mut back), "{label}: forward failed");
            (0..2).for_each(|i| assert_close(back[i], ddq[i], 1e-10, &what(format!("ddq[{i}]"))));
        }
    }
}

#[test]
fn slider_with_hinge_matches_the_hand_derived_closed_form() {
    check_both_conventions(pr_links(&P), GRAVITY, |q, dq, ddq| closed_form(&P, q, dq, ddq), 0x9115_0001);
}

/// Revolute then prismatic (a polar arm in the horizontal plane): joint 1
/// about world z; joint 2 slides along the horizontal axis `u = (sin q1,
/// -cos q1, 0)` through the point `A (cos q1, sin q1, 0)` (`alpha = pi/2`,
/// `a = A`, `d = D0 + q2`); link 2's COM at `(B2, 0, CZ2)` in its frame,
/// i.e. `B2` further out along `(cos q1, sin q1, 0)` and at `r = D0 + q2 +
/// CZ2` along the axis. The offset `A + B2` couples the joints
/// (`M12 != 0`); gravity along -x, so both joints feel it.
mod polar {
    pub const M1: f64 = 1.5;
    pub const C1: [f64; 3] = [0.04, 0.03, 0.1];
    pub const I1: [f64; 3] = [0.02, 0.025, 0.01];
    pub const M2: f64 = 0.8;
    pub const B2: f64 = 0.05;
    pub const CZ2: f64 = 0.12;
    pub const I2: [f64; 3] = [0.01, 0.007, 0.004];
    pub const D0: f64 = 0.2;
    pub const A: f64 = 0.15;
    pub const ARM: [f64; 2] = [0.05, 0.3];
    pub const G: f64 = 9.81;
}

fn polar_links() -> Vec<LinkSpec> {
    use polar::*;
    let mut l1 = link("turn", JointType::Revolute, [0.0; 4], M1, C1, I1);
    let mut l2 = link("reach", JointType::Prismatic, [FRAC_PI_2, A, 0.0, D0], M2, [B2, 0.0, CZ2], I2);
    (l1.armature, l2.armature) = (ARM[0], ARM[1]);
    vec![l1, l2]
}

/// By hand (Lagrange): world z in frame 2 is its y axis, so link 2 turns
/// about its own y; with `b = A + B2` and `r = D0 + q2 + CZ2` the COM of
/// link 2 is at `b (cos q1, sin q1, 0) + r u` and moves with
/// `v = (dq2 - b dq1) u + r dq1 (cos q1, sin q1, 0)`, so
/// ```text
/// M11 = Izz1 + m1 (c1x² + c1y²) + Iyy2 + m2 (r² + b²) + arm1
/// M12 = -m2 b,  M22 = m2 + arm2
/// V = g (m1 (c1x cos q1 - c1y sin q1) + m2 (b cos q1 + r sin q1))   (gravity -x)
/// tau1 = M11 ddq1 + M12 ddq2 + 2 m2 r dq1 dq2 + dV/dq1
/// tau2 = M12 ddq1 + M22 ddq2 - m2 r dq1² + g m2 sin q1
/// ```
fn polar_closed_form(q: &[f64; 2], dq: &[f64; 2], ddq: &[f64; 2]) -> ([f64; 4], [f64; 2], [f64; 2]) {
    use polar::*;
    let (s1, c1) = q[0].sin_cos();
    let (r, b) = (D0 + q[1] + CZ2, A + B2);
    let m11 = I1[2] + M1 * (C1[0] * C1[0] + C1[1] * C1[1]) + I2[1] + M2 * (r * r + b * b) + ARM[0];
    let m = [m11, -M2 * b, -M2 * b, M2 + ARM[1]];
    let g = [G * (M1 * (-C1[0] * s1 - C1[1] * c1) + M2 * (r * c1 - b * s1)), G * M2 * s1];
    let tau = [
        m11 * ddq[0] + m[1] * ddq[1] + 2.0 * M2 * r * dq[0] * dq[1] + g[0],
        m[2] * ddq[0] + m[3] * ddq[1] - M2 * r * dq[0] * dq[0] + g[1],
    ];
    (m, g, tau)
}

#[test]
fn revolute_then_prismatic_matches_the_hand_derived_closed_form() {
    check_both_conventions(polar_links(), [-polar::G, 0.0, 0.0], polar_closed_form, 0x9115_0002);
}

#[test]
fn slider_with_hinge_frames_move_as_expected() {
    let chain = SerialChain::new(pr_links(&P), DhConvention::Modified, GRAVITY).expect("valid");
    let mut out = [[0.0; 3]; 2];
    chain.frame_origins(&[0.4, 1.0], &mut out);
    assert_eq!(out[0], [0.0, 0.0, 0.4], "slider frame rides up by q1");
    assert!((out[1][0] - P.a).abs() < 1e-15 && out[1][1].abs() < 1e-15 && (out[1][2] - 0.4).abs() < 1e-15, "{out:?}");
}
