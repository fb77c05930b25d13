//! Recursive Newton–Euler (RNEA), Composite Rigid Body Algorithm (CRBA) and
//! forward kinematics, all in motion frames on stack scratch.
//!
//! Notation for joint `i` (motion frame `i`, parent `i-1`, base = world):
//! `R_i`, `p_i` rotation and origin of frame `i` in frame `i-1`; `z` the
//! joint axis `(0, 0, 1)`; `c_i`, `m_i`, `I_i` centre of mass, mass and
//! inertia about the centre of mass, all in frame `i`.

use super::{Joint, JointType, SerialChain, MAX_DOF};
use nalgebra::{Matrix3, Vector3};

type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

const Z: V3 = V3::new(0.0, 0.0, 1.0);

/// Per-joint transforms and spatial force (force, moment about the origin)
/// in each motion frame.
struct Scratch {
    r: [M3; MAX_DOF],
    p: [V3; MAX_DOF],
    force: [V3; MAX_DOF],
    moment: [V3; MAX_DOF],
}

impl Scratch {
    fn new() -> Self {
        Self {
            r: [M3::identity(); MAX_DOF],
            p: [V3::zeros(); MAX_DOF],
            force: [V3::zeros(); MAX_DOF],
            moment: [V3::zeros(); MAX_DOF],
        }
    }
}

/// Velocity state of a motion frame, expressed in that frame: angular
/// velocity `w` (rad/s), angular acceleration `dw` (rad/s²) and linear
/// acceleration `a` of the origin (m/s², gravity included as `-g` at the base).
#[derive(Clone, Copy)]
struct Motion {
    w: V3,
    dw: V3,
    a: V3,
}

/// `[v]x`, the cross-product matrix.
fn skew(v: &V3) -> M3 {
    M3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

impl Joint {
    /// Outward RNEA step: parent motion `m` (parent frame) to this frame, with
    /// `R^T` = `rt`, origin `p`, joint rate `dq` and acceleration `ddq`:
    ///
    /// ```text
    /// a_i  = R^T (a_p + dw_p x p + w_p x (w_p x p))
    /// revolute:  w_i = R^T w_p + z dq,  dw_i = R^T dw_p + z ddq + (R^T w_p) x z dq
    /// prismatic: w_i = R^T w_p,  dw_i = R^T dw_p,  a_i += 2 w_i x z dq + z ddq
    /// ```
    fn propagate(&self, m: &Motion, rt: &M3, p: &V3, dq: f64, ddq: f64) -> Motion {
        let a = rt * (m.a + m.dw.cross(p) + m.w.cross(&m.w.cross(p)));
        let (w, dw) = (rt * m.w, rt * m.dw);
        match self.kind {
            JointType::Revolute => Motion { w: w + Z * dq, dw: dw + Z * ddq + w.cross(&(Z * dq)), a },
            JointType::Prismatic => Motion { w, dw, a: a + w.cross(&(Z * dq)) * 2.0 + Z * ddq },
        }
    }

    /// Inertial wrench of the link alone, about the frame origin:
    /// `F = m (a + dw x c + w x (w x c))`, `N = I dw + w x (I w) + c x F`.
    fn inertial_wrench(&self, m: &Motion) -> (V3, V3) {
        let c = &self.com;
        let f = (m.a + m.dw.cross(c) + m.w.cross(&m.w.cross(c))) * self.mass;
        let n = self.inertia * m.dw + m.w.cross(&(self.inertia * m.w)) + c.cross(&f);
        (f, n)
    }

    /// `S^T (n, f)`: the joint's share of a wrench, `n_z` (revolute) or `f_z`.
    fn project(&self, f: &V3, n: &V3) -> f64 {
        match self.kind {
            JointType::Revolute => n.z,
            JointType::Prismatic => f.z,
        }
    }
}

/// Wrench `(f, n)` of frame `i` expressed in frame `i-1`:
/// `f' = R f`, `n' = R n + p x f'`.
fn wrench_to_parent(r: &M3, p: &V3, f: &V3, n: &V3) -> (V3, V3) {
    let fp = r * f;
    (fp, r * n + p.cross(&fp))
}

impl SerialChain {
    /// Recursive Newton–Euler inverse dynamics (no friction, but WITH armature: tau_j += armature_j * ddq_j, so that inverse/forward/mass_matrix are mutually consistent).
    ///
    /// `tau = M(q) ddq + C(q,dq) dq + g(q)` (N m or N), `q` rad or m, `dq`
    /// rad/s or m/s, `ddq` rad/s² or m/s², all of length `n`; gravity
    /// included. Outward pass of velocities/accelerations from the base
    /// (acceleration `-gravity`), inward pass of link wrenches
    /// `f_i = F_i + R_{i+1} f_{i+1}`, `n_i = N_i + R_{i+1} n_{i+1} + p_{i+1} x R_{i+1} f_{i+1}`,
    /// `tau_i = z . n_i` (revolute) or `z . f_i` (prismatic). O(n), no
    /// allocation; non-finite inputs give non-finite outputs.
    pub fn rnea(&self, q: &[f64], dq: &[f64], ddq: &[f64], tau: &mut [f64]) {
        let n = self.joints.len();
        let mut s = Scratch::new();
        let mut m = Motion { w: V3::zeros(), dw: V3::zeros(), a: -self.gravity };
        for (i, joint) in self.joints.iter().enumerate() {
            let (r, p) = joint.local(q[i]);
            m = joint.propagate(&m, &r.transpose(), &p, dq[i], ddq[i]);
            (s.r[i], s.p[i]) = (r, p);
            (s.force[i], s.moment[i]) = joint.inertial_wrench(&m);
        }
        for i in (0..n).rev() {
            if i + 1 < n {
                let (f, nn) = wrench_to_parent(&s.r[i + 1], &s.p[i + 1], &s.force[i + 1], &s.moment[i + 1]);
                s.force[i] += f;
                s.moment[i] += nn;
            }
            let joint = &self.joints[i];
            tau[i] = joint.project(&s.force[i], &s.moment[i]) + joint.armature * ddq[i];
        }
    }

    /// Joint-space inertia by the Composite Rigid Body Algorithm (Featherstone), plus armature on the diagonal; row-major n*n into m.
    ///
    /// `M(q)` (kg m², kg, or kg m for mixed entries), `q` of length `n`,
    /// `m` of length `n*n`. From the tip inward, composite body `i` (mass,
    /// first moment `h = sum m c`, inertia about the origin `I_o`) gives the
    /// wrench of a unit joint-`i` motion, `(z x h, I_o z)` (revolute) or
    /// `(m z, h x z)` (prismatic); carried inward it yields column `i`:
    /// `M_ji = S_j^T X_j..i F_i` for `j <= i`; then `M_ii += armature_i`.
    /// O(n²), no allocation; symmetric by construction.
    pub fn crba(&self, q: &[f64], m: &mut [f64]) {
        let n = self.joints.len();
        let mut s = Scratch::new();
        let mut mass = [0.0; MAX_DOF];
        let mut first = [V3::zeros(); MAX_DOF];
        let mut inertia = [M3::zeros(); MAX_DOF];
        for (i, joint) in self.joints.iter().enumerate() {
            (s.r[i], s.p[i]) = joint.local(q[i]);
            mass[i] = joint.mass;
            first[i] = joint.com * joint.mass;
            inertia[i] = joint.inertia_o;
        }
        for i in (0..n).rev() {
            let joint = &self.joints[i];
            let (mut f, mut nn) = match joint.kind {
                JointType::Revolute => (Z.cross(&first[i]), inertia[i] * Z),
                JointType::Prismatic => (Z * mass[i], first[i].cross(&Z)),
            };
            m[i * n + i] = joint.project(&f, &nn) + joint.armature;
            for j in (0..i).rev() {
                (f, nn) = wrench_to_parent(&s.r[j + 1], &s.p[j + 1], &f, &nn);
                let mji = self.joints[j].project(&f, &nn);
                (m[j * n + i], m[i * n + j]) = (mji, mji);
            }
            if i > 0 {
                let (mi, hi, ii) = (mass[i], first[i], inertia[i]);
                let (h, io) = composite_to_parent(&s.r[i], &s.p[i], mi, &hi, &ii);
                mass[i - 1] += mi;
                first[i - 1] += h;
                inertia[i - 1] += io;
            }
        }
    }

    /// World positions of each link frame origin (forward kinematics), for checks and display; out[j] = origin of frame j.
    ///
    /// `out[j]` (m, base frame) is the origin of the DH frame of
    /// `links()[j]` (0-based, so `out[0]` is the frame of the first link,
    /// not the base); `q` of length `n`, `out` of length `>= n`.
    pub fn frame_origins(&self, q: &[f64], out: &mut [[f64; 3]]) {
        self.for_each_pose(q, |j, joint, r, p| out[j] = (p + r * joint.link_origin).into());
    }

    /// Potential energy `V = sum_j -m_j gravity . p_com_j` (J), world
    /// positions of the centres of mass; zero at the world origin.
    pub(super) fn potential(&self, q: &[f64]) -> f64 {
        let mut v = 0.0;
        self.for_each_pose(q, |_, joint, r, p| {
            v -= joint.mass * self.gravity.dot(&(p + r * joint.com));
        });
        v
    }

    /// Calls `visit(j, joint, R_0j, p_0j)` with the world pose of every
    /// motion frame, base to tip.
    fn for_each_pose<F: FnMut(usize, &Joint, &M3, &V3)>(&self, q: &[f64], mut visit: F) {
        let (mut rw, mut pw) = (M3::identity(), V3::zeros());
        for (j, joint) in self.joints.iter().enumerate() {
            let (r, p) = joint.local(q[j]);
            pw += rw * p;
            rw *= r;
            visit(j, joint, &rw, &pw);
        }
    }
}

/// Composite inertia `(m, h, I_o)` of frame `i` in frame `i-1` (same mass):
/// `h' = R h + m p`,
/// `I_o' = R I_o R^T - m [p]x[p]x - [p]x[R h]x - [R h]x[p]x` (parallel axis
/// with a first moment, `I_o` about the frame origin).
fn composite_to_parent(r: &M3, p: &V3, mass: f64, h: &V3, io: &M3) -> (V3, M3) {
    let hs = r * h;
    let (sp, sh) = (skew(p), skew(&hs));
    let io_parent = r * io * r.transpose() - sp * sp * mass - sp * sh - sh * sp;
    (hs + p * mass, io_parent)
}
