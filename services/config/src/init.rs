//! `neuromesh init`: a launch file for a robot, ready to run (docs/robots.md,
//! "A new arm"). Pure: a robot in, the launch file's text out. How each
//! figure is chosen is written at the top of the file it makes:
//!
//! * the reference: per joint a smooth-start sine (at rest at home, then a
//!   sine of its own frequency), inside the position limits with a margin
//!   and under a third of the velocity limit;
//! * each joint's rough `inertia`: the smallest effective inertia
//!   1/(M⁻¹)_jj it sees along that reference, rotor inertia included (the
//!   rule of docs/robots.md, "Rough inertias");
//! * the brake fallback: a PD at 10 rad/s, damping 0.7, on that inertia;
//! * the scheme's gains: those of its shipped launch file (launch/pa10_dnbc.toml,
//!   pa10_dnbs.toml, two_dof_pid.toml), read from them at build time.

use nm_dynamics::Dynamics;

use crate::robot::RobotFile;
use crate::Scheme;

/// The shipped launch files whose first joint's gains a new file takes.
const DNBC: &str = include_str!("../../../launch/pa10_dnbc.toml");
const DNBS: &str = include_str!("../../../launch/pa10_dnbs.toml");
const PID: &str = include_str!("../../../launch/two_dof_pid.toml");

/// Length of the reference (the SPEC §8 MSE horizon), s.
pub const DURATION: f64 = 20.0;

/// What `neuromesh init` is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct InitSpec {
    /// `[run] robot` as the launch file will say it (relative to it).
    pub robot_path: String,
    /// A URDF's `[run] tip` and `root`.
    pub tip: Option<String>,
    pub root: Option<String>,
    pub scheme: Scheme,
    /// Control period, s.
    pub period: f64,
}

/// One joint's reference: smooth-start sine about `home`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointReference {
    pub home: f64,
    pub amplitude: f64,
    /// rad/s.
    pub frequency: f64,
}

/// Rate of the smooth start `1 - e^(-rate t³)`: 95 % in 2 s.
const RATE: f64 = 0.375;

impl JointReference {
    /// Position at `t`: `home + amplitude sin(frequency t) (1 - e^(-RATE t³))`.
    pub fn at(&self, t: f64) -> f64 {
        self.home + self.amplitude * (self.frequency * t).sin() * (1.0 - (-RATE * t * t * t).exp())
    }
}

/// The reference of joint `j` (0-based) of a joint with these limits: half
/// a radian (or 0.1 m), at most a quarter of the range; home at 0 unless
/// that leaves less than 1.2 amplitudes to a limit (then the nearest point
/// that does); each joint its own frequency (0.6 rad/s + 0.1 per joint), at
/// most a third of the velocity limit.
pub fn reference(j: usize, prismatic: bool, limits: [f64; 2], velocity_limit: f64) -> JointReference {
    let range = limits[1] - limits[0];
    let amplitude = (if prismatic { 0.1 } else { 0.5f64 }).min(range / 4.0);
    let margin = 1.2 * amplitude;
    let home = 0.0f64.clamp(limits[0] + margin, limits[1] - margin);
    // |dq| <= amplitude (frequency + 0.85): the sine's, plus the smooth
    // start's rise (its derivative peaks at 0.85 /s); kept under a third of the limit.
    let frequency = (0.6 + 0.1 * j as f64).min(velocity_limit / (3.0 * amplitude) - 0.85).max(0.05);
    JointReference { home, amplitude, frequency }
}

/// The smallest 1/(M⁻¹)_jj per joint along `refs` (every 10 ms of [`DURATION`]).
pub fn effective_inertias(robot: &RobotFile, refs: &[JointReference]) -> Result<Vec<f64>, String> {
    let chain = robot.chain().map_err(|e| e.to_string())?;
    let n = chain.dof();
    let mut m = vec![0.0; n * n];
    let mut least = vec![f64::INFINITY; n];
    for k in 0..=(DURATION * 100.0) as usize {
        let t = k as f64 * 0.01;
        let q: Vec<f64> = refs.iter().map(|r| r.at(t)).collect();
        chain.mass_matrix(&q, &mut m);
        let inv = nalgebra::DMatrix::from_row_slice(n, n, &m)
            .try_inverse()
            .ok_or_else(|| format!("the mass matrix is singular at t = {t} s of the reference"))?;
        for (j, l) in least.iter_mut().enumerate() {
            *l = l.min(1.0 / inv[(j, j)]);
        }
    }
    Ok(least)
}

/// A scheme's gains: the first joint's `[joint.<scheme>]` of its shipped file.
struct Gains {
    scheme: Scheme,
    /// The shipped file they come from.
    file: &'static str,
    section: toml::Table,
}

impl Gains {
    fn of(scheme: Scheme) -> Self {
        let (text, file) = match scheme {
            Scheme::Dnbc => (DNBC, "launch/pa10_dnbc.toml"),
            Scheme::Dnbs => (DNBS, "launch/pa10_dnbs.toml"),
            Scheme::Pid => (PID, "launch/two_dof_pid.toml"),
        };
        let table: toml::Table = text.parse().expect("a shipped launch file parses");
        let section = table["joint"].as_array().and_then(|j| j[0].get(scheme.name())).and_then(|s| s.as_table());
        Self { scheme, file, section: section.expect("its gains").clone() }
    }

    /// The `[joint.<scheme>]` section, `inertia` replaced.
    fn with_inertia(&self, inertia: f64) -> String {
        let mut out = format!("[joint.{}]\n", self.scheme.name());
        for (k, v) in &self.section {
            let v = if k == "inertia" { toml::Value::Float(round(inertia)) } else { v.clone() };
            out += &format!("{k} = {v}\n");
        }
        out
    }
}

/// Four significant digits.
fn round(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(3 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// The launch file's text for `robot`, as `spec` asks.
pub fn launch_text(robot: &RobotFile, spec: &InitSpec) -> Result<String, String> {
    let n = robot.joints();
    let refs: Vec<JointReference> = robot
        .link
        .iter()
        .enumerate()
        .map(|(j, l)| reference(j, l.joint == crate::robot::JointKind::Prismatic, l.position_limits, l.velocity_limit))
        .collect();
    let inertias = effective_inertias(robot, &refs)?;
    let scheme = spec.scheme.name();
    let gains = Gains::of(spec.scheme);
    let gains_file = gains.file;
    let mut s = format!(
        "# {name} ({n} joints) under {upper} on every joint: made by `neuromesh init`.\n\
         #\n\
         #   neuromesh run {{this file}} --out results/{name}_{scheme}\n\
         #\n\
         # How each figure was chosen (docs/robots.md, \"A new arm\"):\n\
         # * reference: per joint a smooth-start sine, home + a sin(w t) (1 - e^(-{RATE} t^3)):\n\
         #   a = 0.5 rad (0.1 m) or a quarter of the range, home 0 or as near it as leaves\n\
         #   1.2 a to either limit, w = 0.6 + 0.1 j rad/s but |dq| under a third of the\n\
         #   velocity limit; the plant starts at rest at home;\n\
         # * inertia: the smallest effective inertia 1/(M^-1)_jj the joint sees along\n\
         #   that reference (every 10 ms of {DURATION} s), rotor inertia included;\n\
         # * fallback: the model's gravity torque + a PD at 10 rad/s, damping 0.7, on\n\
         #   that inertia (brake_kp = 100 inertia, brake_kd = 14 inertia);\n\
         # * gains: those of {gains_file} (its first joint), inertia replaced.\n\n",
        name = robot.name,
        upper = scheme.to_uppercase(),
    );
    s += "[run]\n";
    s += &format!("robot = {:?}\n", spec.robot_path);
    if let Some(tip) = &spec.tip {
        s += &format!("tip = {tip:?}\n");
    }
    if let Some(root) = &spec.root {
        s += &format!("root = {root:?}\n");
    }
    s += &format!(
        "period = {:?}       # s\nduration = {DURATION:?}       # s (the SPEC §8 MSE horizon)\nclock = \"lockstep\"    # or \"realtime\"\n\
         deadline = 0.8        # realtime: commands due within this fraction of T\n\
         watchdog = 2.0        # lockstep: a joint silent this long (s) stops the mesh\n\
         substeps = 4          # RK4 sub-steps per period\n\n",
        spec.period
    );
    let homes: Vec<String> = refs.iter().map(|r| format!("{}", round(r.home))).collect();
    s += &format!("[plant]\nq0 = [{}]\n\n[reference]\n", homes.join(", "));
    for r in &refs {
        s += &format!(
            "[[reference.joint]]\nshape = \"smooth_start_sine\"\namplitude = {}\nfrequency = {}\nrate = {RATE}\noffset = {}\n",
            round(r.amplitude),
            round(r.frequency),
            round(r.home)
        );
    }
    for (j, (l, &m)) in robot.link.iter().zip(&inertias).enumerate() {
        let gains = gains.with_inertia(m);
        s += &format!(
            "\n# Joint {} ({}, {} N m; effective inertia {:.4e})\n[[joint]]\nscheme = \"{scheme}\"\n\
             fallback = \"gravity\"  # on a missed deadline: the model's gravity torque + PD hold\n\
             brake_kp = {}\nbrake_kd = {}\n\n{gains}",
            j + 1,
            l.name,
            l.effort_limit,
            m,
            round(100.0 * m),
            round(14.0 * m)
        );
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reference_stays_inside_its_limits_and_a_third_of_its_velocity_limit() {
        for (limits, v) in [([-6.2, 6.2], 3.15), ([-3.07, -0.07], 2.175), ([-0.0175, 3.75], 2.61), ([0.0, 0.04], 0.2)] {
            let r = reference(3, limits[1] - limits[0] < 0.5, limits, v);
            let (mut lo, mut hi, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
            for k in 0..20_000 {
                let t = k as f64 * 1e-3;
                let (a, b) = (r.at(t), r.at(t + 1e-6));
                (lo, hi, vmax) = (lo.min(a), hi.max(a), vmax.max((b - a).abs() / 1e-6));
            }
            assert!(limits[0] < lo && hi < limits[1], "{limits:?}: reference in [{lo}, {hi}] ({r:?})");
            assert!(vmax < v / 3.0, "{limits:?}: |dq| up to {vmax} against the limit {v}");
        }
    }

    #[test]
    fn the_gains_are_the_shipped_files_with_the_inertia_replaced() {
        let dnbc = Gains::of(Scheme::Dnbc);
        let g = dnbc.with_inertia(0.1234);
        assert_eq!(dnbc.file, "launch/pa10_dnbc.toml");
        assert!(
            g.starts_with("[joint.dnbc]\n") && g.contains("inertia = 0.1234\n") && g.contains("k1 = 0.97\n"),
            "{g}"
        );
        let g = Gains::of(Scheme::Dnbs).with_inertia(2.0);
        assert!(g.contains("c2 = 2.0\n") && g.contains("p_cap = 20.0"), "{g}");
    }
}
