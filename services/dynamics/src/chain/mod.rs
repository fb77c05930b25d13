//! General serial chains of revolute and prismatic joints described by
//! Denavit–Hartenberg parameters: recursive Newton–Euler inverse dynamics
//! (RNEA), the Composite Rigid Body Algorithm (CRBA) for `M(q)`, and forward
//! dynamics by a Cholesky solve.
//!
//! # Frames
//!
//! Each joint transform is written `T_{j-1,j} = F_j Motion_j(q_j)` with
//! `Motion_j = Rz(theta_j) Tz(d_j)`; the recursions run in the *motion
//! frames* (the frame right after `Motion_j`), in which every joint moves
//! along or about its own `z` axis through its own origin.
//!
//! * [`DhConvention::Modified`]: `F_j = Rx(alpha_j) Tx(a_j)`; the motion
//!   frame is the link frame.
//! * [`DhConvention::Standard`]: `F_j = Tx(a_{j-1}) Rx(alpha_{j-1})`
//!   (identity for the first joint); the link frame is
//!   `motion_j Tx(a_j) Rx(alpha_j)`, so link `j`'s centre of mass and inertia
//!   are re-expressed in its motion frame once, at construction.
//!
//! Gravity enters as a base linear acceleration of `-gravity` (world = base
//! frame 0). Scratch lives in stack arrays of [`MAX_DOF`]; no per-call
//! function allocates.

mod algo;
mod solve;
mod validate;

pub(crate) use solve::{cholesky_solve, Square};

use nalgebra::{Matrix3, Vector3};
use std::fmt;

/// Largest number of joints a [`SerialChain`] holds (stack scratch size).
pub const MAX_DOF: usize = 8;

/// The kind of joint that moves a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointType {
    /// Rotation about the joint `z` axis: `theta_j = theta + q_j` (rad).
    Revolute,
    /// Translation along the joint `z` axis: `d_j = d + q_j` (m).
    Prismatic,
}

/// Which convention places each joint: Denavit–Hartenberg parameters, or
/// each joint's own frame (URDF).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DhConvention {
    /// Khalil–Kleinfinger / Craig modified DH: T_{j-1,j} = Rx(alpha_j) Tx(a_j) Rz(theta_j) Tz(d_j)
    Modified,
    /// Standard DH: T_{j-1,j} = Rz(theta_j) Tz(d_j) Tx(a_j) Rx(alpha_j)
    Standard,
    /// Each link's [`LinkSpec::frame`], as a URDF joint: T_{j-1,j} =
    /// Origin_j Motion(axis_j, q_j), link frame j = joint frame j (the DH
    /// parameters are unused).
    Frames,
}

/// Where a joint sits and how it moves, as a URDF `<joint>` says it: its
/// frame in the parent link's frame (`xyz`, m; `rpy`, rad: R = Rz(yaw)
/// Ry(pitch) Rx(roll)), and its axis in its own frame (normalized on use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFrame {
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
    pub axis: [f64; 3],
}

impl JointFrame {
    /// The rotation of `rpy`: Rz(yaw) Ry(pitch) Rx(roll).
    pub fn rotation(&self) -> Matrix3<f64> {
        let [r, p, y] = self.rpy;
        let (sp, cp) = p.sin_cos();
        let (sy, cy) = y.sin_cos();
        let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
        let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
        rz * ry * rot_x(r)
    }

    /// A rotation taking the z axis onto the (unit) joint axis: the motion
    /// frame's axes in the joint frame. The identity for axis z.
    fn align(&self) -> Matrix3<f64> {
        let a = Vector3::from(self.axis).normalize();
        let z = Vector3::z();
        let c = z.dot(&a);
        if c > 1.0 - 1e-15 {
            return Matrix3::identity();
        }
        if c < -1.0 + 1e-15 {
            // Half a turn about x.
            return Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        }
        // Rodrigues: rotation about z x a by acos(c).
        let v = z.cross(&a);
        let k = Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0);
        Matrix3::identity() + k + k * k * (1.0 / (1.0 + c))
    }
}

/// One link and the joint that moves it (all SI units). For a revolute joint theta_j = theta + q_j, for a prismatic one d_j = d + q_j.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSpec {
    pub name: String,
    pub joint: JointType,
    /// DH twist (rad), length (m), angle offset (rad) and offset (m).
    pub alpha: f64,
    pub a: f64,
    pub theta: f64,
    pub d: f64,
    /// Link mass (kg), > 0.
    pub mass: f64,
    /// Centre of mass in the link frame j (the DH frame attached to link j), m.
    pub com: [f64; 3],
    /// Inertia tensor about the centre of mass, in link-frame axes, row-major 3x3, kg m².
    pub inertia: [[f64; 3]; 3],
    /// Rotor inertia reflected to the joint (added to M_jj), kg m² or kg.
    pub armature: f64,
    /// Viscous friction coefficient fv and Coulomb level fc, smoothed fc*tanh(dq/eps).
    /// Units N m s/rad, N m, rad/s (revolute) or N s/m, N, m/s (prismatic);
    /// all >= 0, and `coulomb_eps = 0` selects the unsmoothed `fc sign(dq)`.
    pub viscous: f64,
    pub coulomb: f64,
    pub coulomb_eps: f64,
    /// Position limits (min, max), velocity limit (abs) and torque/force limit (abs). Stored and validated (min < max, limits > 0); the dynamics do not enforce them.
    /// Limits may be infinite (no limit) but not NaN.
    pub position_limits: (f64, f64),
    pub velocity_limit: f64,
    pub effort_limit: f64,
    /// [`DhConvention::Frames`]: the joint's frame and axis (the centre of
    /// mass and inertia are then in this joint's frame); None otherwise.
    pub frame: Option<JointFrame>,
}

/// Why [`SerialChain::new`] refused a description.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainError {
    /// No links, or more than MAX_DOF.
    Size(usize),
    /// Link `index` (0-based) named `name`: the problem, e.g. "mass must be
    /// positive", "inertia is not symmetric positive definite", "inertia
    /// violates the triangle inequality", "position limits: min must be <
    /// max", "non-finite value in ...".
    Link { index: usize, name: String, problem: String },
    /// Gravity not finite.
    Gravity,
}

impl fmt::Display for ChainError {
    /// E.g. `link 3 ("S3"): inertia is not symmetric positive definite`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ChainError::Size(n) => {
                write!(f, "a serial chain needs 1 to {MAX_DOF} links, got {n}")
            }
            ChainError::Link { index, name, problem } => write!(f, "link {index} ({name:?}): {problem}"),
            ChainError::Gravity => write!(f, "gravity must be finite"),
        }
    }
}

impl std::error::Error for ChainError {}

/// One joint and its link, precomputed in the joint's motion frame.
#[derive(Debug, Clone, Copy)]
struct Joint {
    kind: JointType,
    /// Rotation and origin of the pre-motion frame `F_j` in the parent
    /// motion frame (parent = base for the first joint).
    fixed_r: Matrix3<f64>,
    fixed_p: Vector3<f64>,
    theta: f64,
    d: f64,
    mass: f64,
    /// Centre of mass `c` (m), motion frame.
    com: Vector3<f64>,
    /// Inertia about the centre of mass, motion-frame axes (kg m²).
    inertia: Matrix3<f64>,
    /// Inertia about the motion-frame origin, `I_c + m (|c|² E - c c^T)`.
    inertia_o: Matrix3<f64>,
    /// Origin of the DH link frame in the motion frame (zero for modified DH).
    link_origin: Vector3<f64>,
    armature: f64,
    viscous: f64,
    coulomb: f64,
    eps: f64,
}

/// A serial chain of revolute/prismatic joints, immutable once built; every dynamics function works on stack arrays of MAX_DOF and never allocates.
///
/// Slices passed to the dynamics functions must hold at least `n` values
/// (`n*n` for matrices), `n = links().len()`; shorter slices panic (a
/// programming error, as for [`crate::Dynamics`]).
#[derive(Debug, Clone)]
pub struct SerialChain {
    links: Vec<LinkSpec>,
    convention: DhConvention,
    /// Gravitational acceleration in the base (world) frame, m/s².
    gravity: Vector3<f64>,
    joints: Vec<Joint>,
}

/// `Rx(alpha)`.
fn rot_x(alpha: f64) -> Matrix3<f64> {
    let (s, c) = alpha.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

impl Joint {
    /// Precomputes joint `j` of `links` (already validated).
    fn build(links: &[LinkSpec], j: usize, convention: DhConvention) -> Self {
        let l = &links[j];
        let com = Vector3::from(l.com);
        let inertia = Matrix3::from_fn(|r, c| l.inertia[r][c]);
        // The fixed part F_j, and the link's inertia and frame in the motion frame.
        let ((fixed_r, fixed_p), (com, inertia), link_origin, (theta, d)) = match convention {
            DhConvention::Modified => {
                ((rot_x(l.alpha), Vector3::new(l.a, 0.0, 0.0)), (com, inertia), Vector3::zeros(), (l.theta, l.d))
            }
            DhConvention::Standard => {
                let prev = if j == 0 { (0.0, 0.0) } else { (links[j - 1].alpha, links[j - 1].a) };
                let (rl, pl) = (rot_x(l.alpha), Vector3::new(l.a, 0.0, 0.0));
                let fixed = (rot_x(prev.0), Vector3::new(prev.1, 0.0, 0.0));
                (fixed, (rl * com + pl, rl * inertia * rl.transpose()), pl, (l.theta, l.d))
            }
            DhConvention::Frames => {
                // Motion frame j = joint frame j rotated by A_j (z onto the
                // axis): F_j = A_{j-1}^T Origin_j A_j, so the motion is Rz(q)
                // or Tz(q) as for DH; the inertia re-expressed by A_j^T.
                let frame = |i: usize| links[i].frame.expect("validated: Frames links have a frame");
                let f = frame(j);
                let a = f.align();
                let a_prev = if j == 0 { Matrix3::identity() } else { frame(j - 1).align() };
                let fixed = (a_prev.transpose() * f.rotation() * a, a_prev.transpose() * Vector3::from(f.xyz));
                (fixed, (a.transpose() * com, a.transpose() * inertia * a), Vector3::zeros(), (0.0, 0.0))
            }
        };
        let inertia_o = inertia + (Matrix3::identity() * com.dot(&com) - com * com.transpose()) * l.mass;
        Self {
            kind: l.joint,
            fixed_r,
            fixed_p,
            theta,
            d,
            mass: l.mass,
            com,
            inertia,
            inertia_o,
            link_origin,
            armature: l.armature,
            viscous: l.viscous,
            coulomb: l.coulomb,
            eps: l.coulomb_eps,
        }
    }

    /// Rotation `R` and origin `p` of this joint's motion frame in the
    /// parent motion frame at joint value `q`: `(R, p) = F_j Rz(theta_j) Tz(d_j)`,
    /// i.e. `R = R_F Rz(theta_j)`, `p = p_F + d_j R_F e_z`.
    fn local(&self, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (theta, d) = match self.kind {
            JointType::Revolute => (self.theta + q, self.d),
            JointType::Prismatic => (self.theta, self.d + q),
        };
        let (s, c) = theta.sin_cos();
        let rz = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let ez = Vector3::new(self.fixed_r[(0, 2)], self.fixed_r[(1, 2)], self.fixed_r[(2, 2)]);
        (self.fixed_r * rz, self.fixed_p + ez * d)
    }
}

impl SerialChain {
    /// Builds a chain from `links` (base to tip) in `convention`, with
    /// gravitational acceleration `gravity` (m/s², base frame; e.g.
    /// `[0, 0, -9.81]` when the base `z` axis points up).
    ///
    /// Fails with [`ChainError::Size`] for 0 or more than [`MAX_DOF`] links,
    /// [`ChainError::Link`] naming the first invalid link (non-finite values,
    /// mass <= 0, inertia not symmetric positive definite or violating the
    /// triangle inequality, negative armature or friction, bad limits), or
    /// [`ChainError::Gravity`] if `gravity` is not finite.
    pub fn new(links: Vec<LinkSpec>, convention: DhConvention, gravity: [f64; 3]) -> Result<Self, ChainError> {
        if links.is_empty() || links.len() > MAX_DOF {
            return Err(ChainError::Size(links.len()));
        }
        for (index, link) in links.iter().enumerate() {
            validate::check_link(index, link)?;
            if convention == DhConvention::Frames {
                validate::check_frame(index, link)?;
            }
        }
        if !gravity.iter().all(|g| g.is_finite()) {
            return Err(ChainError::Gravity);
        }
        let joints = (0..links.len()).map(|j| Joint::build(&links, j, convention)).collect();
        Ok(Self { links, convention, gravity: Vector3::from(gravity), joints })
    }

    /// The link descriptions, base to tip (length `n`, 1..=[`MAX_DOF`]).
    pub fn links(&self) -> &[LinkSpec] {
        &self.links
    }

    /// The DH convention the links were given in.
    pub fn convention(&self) -> DhConvention {
        self.convention
    }

    /// The same chain with armature and friction removed (for checks against references that have neither).
    /// Sets `armature = viscous = coulomb = 0` on every link.
    pub fn without_armature_and_friction(&self) -> Self {
        let mut out = self.clone();
        for l in &mut out.links {
            (l.armature, l.viscous, l.coulomb) = (0.0, 0.0, 0.0);
        }
        for j in &mut out.joints {
            (j.armature, j.viscous, j.coulomb) = (0.0, 0.0, 0.0);
        }
        out
    }
}
