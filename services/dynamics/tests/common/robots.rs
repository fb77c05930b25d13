//! Robot descriptions used by the chain tests (test data, not library data).

use nm_dynamics::{DhConvention, JointType, LinkSpec, SerialChain, TwoDofParams};
use std::f64::consts::FRAC_PI_2;

/// A link with diagonal inertia at the centre of mass, no armature, no
/// friction, placeholder limits (+-3 rad, 3 rad/s, 100 N m).
pub fn link(name: &str, joint: JointType, dh: [f64; 4], mass: f64, com: [f64; 3], diag: [f64; 3]) -> LinkSpec {
    let [alpha, a, theta, d] = dh;
    LinkSpec {
        name: name.to_string(),
        joint,
        alpha,
        a,
        theta,
        d,
        mass,
        com,
        inertia: [[diag[0], 0.0, 0.0], [0.0, diag[1], 0.0], [0.0, 0.0, diag[2]]],
        armature: 0.0,
        viscous: 0.0,
        coulomb: 0.0,
        coulomb_eps: 0.01,
        position_limits: (-3.0, 3.0),
        velocity_limit: 3.0,
        effort_limit: 100.0,
        frame: None,
    }
}

/// Friction and effort limits of a 2-DOF link from `TwoDofParams`.
fn with_two_dof_joint(mut l: LinkSpec, p: &TwoDofParams, j: usize) -> LinkSpec {
    (l.viscous, l.coulomb, l.coulomb_eps) = (p.fv[j], p.fc[j], p.eps);
    l.position_limits = (-std::f64::consts::PI, std::f64::consts::PI);
    l.effort_limit = [150.0, 15.0][j];
    l
}

/// The 2-DOF arm of PLANTS.md, modified DH: link 1 all zero, link 2 `a = l1`;
/// COM `(lc, 0, 0)`, inertia `diag(I, I, I)`, gravity `+x` ("down"), friction
/// per joint from `p`.
pub fn two_dof_chain(p: &TwoDofParams) -> SerialChain {
    let r = JointType::Revolute;
    let l1 = link("L1", r, [0.0; 4], p.m1, [p.lc1, 0.0, 0.0], [p.i1; 3]);
    let l2 = link("L2", r, [0.0, p.l1, 0.0, 0.0], p.m2, [p.lc2, 0.0, 0.0], [p.i2; 3]);
    let links = vec![with_two_dof_joint(l1, p, 0), with_two_dof_joint(l2, p, 1)];
    SerialChain::new(links, DhConvention::Modified, [p.g, 0.0, 0.0]).expect("2-DOF chain is valid")
}

/// The same arm in standard DH: `a_j = l_j`, so link frame `j` sits at the
/// far end of link `j` and the COM is at `(lc_j - l_j, 0, 0)`.
pub fn two_dof_chain_standard(p: &TwoDofParams) -> SerialChain {
    let r = JointType::Revolute;
    let l1 = link("L1", r, [0.0, p.l1, 0.0, 0.0], p.m1, [p.lc1 - p.l1, 0.0, 0.0], [p.i1; 3]);
    let l2 = link("L2", r, [0.0, p.l2, 0.0, 0.0], p.m2, [p.lc2 - p.l2, 0.0, 0.0], [p.i2; 3]);
    let links = vec![with_two_dof_joint(l1, p, 0), with_two_dof_joint(l2, p, 1)];
    SerialChain::new(links, DhConvention::Standard, [p.g, 0.0, 0.0]).expect("2-DOF chain is valid")
}

/// PA10-7CE table of PLANTS.md (HuMAnS): (alpha, r, lambda, m, COM, Ixx/Iyy/Izz).
#[allow(clippy::type_complexity)]
pub const PA10_TABLE: [(f64, f64, f64, f64, [f64; 3], [f64; 3]); 7] = [
    (0.0, 0.0, 0.0, 9.22, [0.0, 0.0, -0.01], [0.122706, 0.122706, 0.0530564]),
    (-FRAC_PI_2, 0.0, 0.0, 4.51, [0.0, -0.2, 0.0], [0.055035, 0.055035, 0.018144]),
    (FRAC_PI_2, 0.0, 0.45, 5.64, [0.0, 0.0, -0.035], [0.008124, 0.008124, 0.00572413]),
    (-FRAC_PI_2, 0.0, 0.0, 2.04, [0.0, -0.115, 0.0], [0.008124, 0.008124, 0.00572413]),
    (FRAC_PI_2, 0.0, 0.48, 2.61, [0.0, 0.0, -0.084], [0.002546007, 0.002546007, 0.002747347]),
    (-FRAC_PI_2, 0.0, 0.0, 2.07, [0.0, -0.042, 0.0], [0.002977, 0.002977, 0.001141]),
    (FRAC_PI_2, 0.0, 0.0, 1.05, [0.0, 0.0, 0.022], [0.0005294, 0.0005294, 0.0004]),
];
/// Reflected rotor inertia (MBDyn tests/invdyn/pa10), kg m².
pub const PA10_ARMATURE: [f64; 7] = [0.75, 0.75, 0.2125, 0.2125, 0.00575, 0.00575, 0.00575];
/// Viscous friction (HuMAnS simulator), N m s/rad.
pub const PA10_VISCOUS: [f64; 7] = [10.0, 10.0, 5.0, 5.0, 2.0, 2.0, 2.0];
/// Torque limits, N m.
pub const PA10_EFFORT: [f64; 7] = [232.0, 232.0, 100.0, 100.0, 14.5, 14.5, 14.5];

/// PA10 links (modified DH, `a = r`, `d = lambda`) with armature, viscous
/// friction and torque limits; +-3 rad and 3 rad/s as placeholder limits.
pub fn pa10_links() -> Vec<LinkSpec> {
    PA10_TABLE
        .iter()
        .enumerate()
        .map(|(j, &(alpha, r, lambda, m, com, diag))| {
            let mut l = link(&format!("S{}", j + 1), JointType::Revolute, [alpha, r, 0.0, lambda], m, com, diag);
            (l.armature, l.viscous, l.effort_limit) = (PA10_ARMATURE[j], PA10_VISCOUS[j], PA10_EFFORT[j]);
            l
        })
        .collect()
}

/// The PA10-7CE (modified DH, gravity (0, 0, -9.81)), armature and viscous
/// friction included.
pub fn pa10() -> SerialChain {
    SerialChain::new(pa10_links(), DhConvention::Modified, [0.0, 0.0, -9.81]).expect("PA10 is valid")
}

/// `Rx(alpha)^T v`.
fn rot_x_t(alpha: f64, v: [f64; 3]) -> [f64; 3] {
    let (s, c) = alpha.sin_cos();
    [v[0], c * v[1] + s * v[2], -s * v[1] + c * v[2]]
}

/// `Rx(alpha)^T I Rx(alpha)` (row-major).
fn rot_x_t_inertia(alpha: f64, i: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let (s, c) = alpha.sin_cos();
    let r = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]];
    // (R^T I R)_ab = sum_kl R_ka I_kl R_lb.
    std::array::from_fn(|a| {
        std::array::from_fn(|b| {
            let mut acc = 0.0;
            for k in 0..3 {
                for l in 0..3 {
                    acc += r[k][a] * i[k][l] * r[l][b];
                }
            }
            acc
        })
    })
}

/// Re-describes a modified-DH chain whose first link has `alpha = a = 0` in
/// standard DH, derived by hand: the joint (motion) frames are unchanged,
/// standard link frame `j` = motion frame `j` `Tx(a_{j+1}) Rx(alpha_{j+1})`
/// (modified parameters of the next link; 0 for the last), so
/// `(alpha, a)` shift down one link, the COM becomes
/// `Rx(alpha_{j+1})^T (c - (a_{j+1}, 0, 0))` and the inertia
/// `Rx^T I Rx`. `theta`, `d` and everything else are kept.
pub fn modified_to_standard(m: &[LinkSpec]) -> Vec<LinkSpec> {
    assert!(m[0].alpha == 0.0 && m[0].a == 0.0, "first link must have alpha = a = 0");
    (0..m.len())
        .map(|j| {
            let mut l = m[j].clone();
            let (alpha, a) = m.get(j + 1).map_or((0.0, 0.0), |n| (n.alpha, n.a));
            (l.alpha, l.a) = (alpha, a);
            l.com = rot_x_t(alpha, [l.com[0] - a, l.com[1], l.com[2]]);
            l.inertia = rot_x_t_inertia(alpha, &l.inertia);
            l
        })
        .collect()
}

/// The PA10 of [`pa10`] re-described in standard DH ([`modified_to_standard`]).
pub fn pa10_standard() -> SerialChain {
    let links = modified_to_standard(&pa10_links());
    SerialChain::new(links, DhConvention::Standard, [0.0, 0.0, -9.81]).expect("PA10 (standard DH) is valid")
}

/// A chain description kept as data, so tests can rebuild variants.
pub struct Arm {
    pub label: &'static str,
    pub links: Vec<LinkSpec>,
    pub convention: DhConvention,
    pub gravity: [f64; 3],
}

impl Arm {
    pub fn build(&self) -> SerialChain {
        self.build_with(|_| {})
    }

    /// The chain with `edit` applied to every link.
    pub fn build_with(&self, edit: impl Fn(&mut LinkSpec)) -> SerialChain {
        let mut links = self.links.clone();
        links.iter_mut().for_each(edit);
        SerialChain::new(links, self.convention, self.gravity).expect("test arm is valid")
    }
}

/// The arms every chain property test runs on: the 2-DOF arm (modified
/// DH, with friction) and the PA10 in both conventions (armature, viscous).
pub fn test_arms() -> Vec<Arm> {
    let p = TwoDofParams::dissertation();
    let pa10 = pa10_links();
    vec![
        Arm {
            label: "2-DOF",
            links: two_dof_chain(&p).links().to_vec(),
            convention: DhConvention::Modified,
            gravity: [p.g, 0.0, 0.0],
        },
        Arm { label: "PA10", links: pa10.clone(), convention: DhConvention::Modified, gravity: [0.0, 0.0, -9.81] },
        Arm {
            label: "PA10 standard DH",
            links: modified_to_standard(&pa10),
            convention: DhConvention::Standard,
            gravity: [0.0, 0.0, -9.81],
        },
    ]
}
