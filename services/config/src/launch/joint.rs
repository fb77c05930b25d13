//! `[[joint]]`: each joint's scheme, fallback, restart policy and bound,
//! and the gains of its controller (`[joint.dnbc]`, `[joint.dnbs]`,
//! `[joint.pid]`), turned into the controllers' configurations.

use serde::{Deserialize, Serialize};

use nm_control::dnbc::{DnbcConfig, EkfSettings};
use nm_control::dnbs::DnbsConfig;

use super::{Launch, MissingGains, PidError, Restart};

/// Which controller a joint runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Neural block control with a RHONN identifier (SPEC §4).
    Dnbc,
    /// Neural backstepping, no identifier (SPEC §5).
    Dnbs,
    /// Independent-joint PID, the classical baseline (docs/pid.md).
    Pid,
}

impl Scheme {
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Dnbc => "dnbc",
            Scheme::Dnbs => "dnbs",
            Scheme::Pid => "pid",
        }
    }
}

/// What the gateway applies to a joint whose command missed the tick's deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    /// The joint's last applied torque, held (no torque step).
    Hold,
    /// PD hold at the position where the fallback engaged, on top of the last
    /// applied torque (which was holding the load): `u_last - kp (q - q_hold) - kd dq`.
    Brake,
    /// Gravity compensation from the robot file's model plus the PD hold:
    /// `g(q) - kp (q - q_hold) - kd dq`. On the simulated plant and the
    /// virtual ANAT the model is the plant's; on a real ANAT it is the robot
    /// file's, and the launcher warns ([`Launch::model_warnings`]).
    Gravity,
    /// Zero torque (on a vertical arm the joint falls).
    Zero,
}

/// EKF settings of one network (`{ p0, q, r, eta }`, optionally `p_cap`:
/// the largest mean variance `trace(P) / L` the covariance may reach before
/// it is scaled back; default none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfSection {
    pub p0: f64,
    pub q: f64,
    pub r: f64,
    pub eta: f64,
    #[serde(default = "no_cap", skip_serializing_if = "is_no_cap")]
    pub p_cap: f64,
}

fn no_cap() -> f64 {
    f64::INFINITY
}
fn is_no_cap(v: &f64) -> bool {
    *v == f64::INFINITY
}

/// `[joint.dnbc]`: DNBC gains (see docs/dnbc.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DnbcSection {
    pub k1: f64,
    pub k2: f64,
    pub inertia: f64,
    pub beta_q: f64,
    pub beta_dq: f64,
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
    pub ekf1: EkfSection,
    pub ekf2: EkfSection,
    /// The velocity block's input gain learned on-line (docs/dnbc.md).
    #[serde(default)]
    pub gain: GainSection,
    /// Periods of actuation delay the controller compensates (0 or 1; docs/dnbc.md).
    #[serde(default)]
    pub delay_ticks: u32,
    /// `law = "identifier"` (default, SPEC §4) or `"measured"`: which state
    /// the block-control law measures its errors from (docs/dnbc.md "Untold").
    #[serde(default, skip_serializing_if = "LawSection::is_default")]
    pub law: LawSection,
}

/// `[joint.dnbc] law`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LawSection {
    #[default]
    Identifier,
    Measured,
}

impl LawSection {
    fn is_default(&self) -> bool {
        *self == Self::Identifier
    }
}

impl From<LawSection> for nm_control::Law {
    fn from(l: LawSection) -> Self {
        match l {
            LawSection::Identifier => Self::Identifier,
            LawSection::Measured => Self::Measured,
        }
    }
}

/// `[joint.dnbc] gain = { learn, p0, q, min, max }`: the input gain
/// `w2' = (T/inertia) g` learned on-line, `g` starting at 1 with prior
/// variance `p0`, random walk `q`, kept in `[min, max]`; `learn = false` is
/// the dissertation's fixed `w2' = T/inertia`. Every key has a default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainSection {
    pub learn: bool,
    pub p0: f64,
    pub q: f64,
    pub min: f64,
    pub max: f64,
}

impl GainSection {
    /// The controller's setting: None if `learn = false`.
    pub fn learning(&self) -> Option<nm_control::velocity::GainLearning> {
        self.learn.then_some(nm_control::velocity::GainLearning {
            p0: self.p0,
            q: self.q,
            min: self.min,
            max: self.max,
        })
    }
}

impl Default for GainSection {
    fn default() -> Self {
        let g = nm_control::velocity::GainLearning::default();
        Self { learn: true, p0: g.p0, q: g.q, min: g.min, max: g.max }
    }
}

/// `[joint.dnbs]`: DNBS gains (see docs/dnbs.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DnbsSection {
    pub k1: f64,
    pub k2: f64,
    pub inertia: f64,
    pub c1: f64,
    pub c2: f64,
    pub beta_dq: f64,
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
    pub ekf1: EkfSection,
    pub ekf2: EkfSection,
    /// The input gain learned on-line, the control scaled by it (docs/dnbs.md).
    #[serde(default)]
    pub gain: GainSection,
    /// Periods of actuation delay the controller compensates (0 or 1; docs/dnbs.md).
    #[serde(default)]
    pub delay_ticks: u32,
}

/// `[joint.pid]`: PID gains (see docs/pid.md), explicit (`kp`, `ki`, `kd`)
/// or from a bandwidth (`bandwidth` = wn, rad/s, and `damping`, default 1)
/// on `inertia`: kp = m wn², kd = 2 zeta m wn, ki = m wn³/10.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSection {
    /// Rough inertia (kg m² or kg): the bandwidth rule and the feedforward.
    pub inertia: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bandwidth: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kp: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ki: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kd: Option<f64>,
    /// Add the reference acceleration through `inertia` (default false).
    #[serde(default)]
    pub feedforward: bool,
    pub max_abs_q: f64,
    pub max_abs_dq: f64,
}

impl PidSection {
    /// (kp, ki, kd), or the key that is wrong and why: either all three
    /// gains, or `bandwidth` (with an optional `damping`), not both.
    pub fn gains(&self) -> Result<(f64, f64, f64), (&'static str, String)> {
        match (self.bandwidth, self.kp, self.ki, self.kd) {
            (Some(wn), None, None, None) => {
                if !(wn > 0.0 && wn.is_finite()) {
                    return Err(("bandwidth", format!("must be positive and finite, got {wn}")));
                }
                let zeta = self.damping.unwrap_or(1.0);
                if !(zeta > 0.0 && zeta.is_finite()) {
                    return Err(("damping", format!("must be positive and finite, got {zeta}")));
                }
                Ok(nm_control::PidConfig::gains_from_bandwidth(self.inertia, wn, zeta))
            }
            (None, Some(kp), Some(ki), Some(kd)) if self.damping.is_none() => Ok((kp, ki, kd)),
            (Some(_), ..) => {
                Err(("bandwidth", "give either bandwidth (and damping) or kp, ki and kd, not both".to_string()))
            }
            _ => Err(("kp", "give kp, ki and kd, or bandwidth (and damping)".to_string())),
        }
    }
}

/// One `[[joint]]`, in joint order (the first is joint 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSection {
    pub scheme: Scheme,
    #[serde(default = "default_fallback")]
    pub fallback: Fallback,
    /// PD gains of the brake and gravity fallbacks (N m/rad, N m s/rad).
    #[serde(default)]
    pub brake_kp: Option<f64>,
    #[serde(default)]
    pub brake_kd: Option<f64>,
    /// This joint's restart policy (default: `[supervise] joints`).
    #[serde(default)]
    pub restart: Option<Restart>,
    /// Controller bound u0; defaults to the robot's actuator limit and may not exceed it.
    #[serde(default)]
    pub u0: Option<f64>,
    #[serde(default)]
    pub dnbc: Option<DnbcSection>,
    #[serde(default)]
    pub dnbs: Option<DnbsSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pid: Option<PidSection>,
    /// The `[hosts]` entry this joint's controller runs on (default: the
    /// gateway's, `run.host`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

fn default_fallback() -> Fallback {
    Fallback::Hold
}

impl Launch {
    /// Every joint's a-priori `inertia` (DNBC and DNBS sections) multiplied
    /// by `factor`: the plant is unchanged, only what the controllers are told
    /// about it (`neuromesh sim --inertia-scale`, the robustness tests).
    /// Refused (unchanged) unless `factor` is positive and finite.
    pub fn scale_inertia(&mut self, factor: f64) -> Result<(), String> {
        if !(factor > 0.0 && factor.is_finite()) {
            return Err(format!("the inertia scale must be positive and finite, not {factor}"));
        }
        for j in &mut self.joint {
            if let Some(d) = &mut j.dnbc {
                d.inertia *= factor;
            }
            if let Some(d) = &mut j.dnbs {
                d.inertia *= factor;
            }
            if let Some(d) = &mut j.pid {
                d.inertia *= factor;
            }
        }
        Ok(())
    }

    /// The bound u0 of joint `j` (0-based).
    pub fn u0(&self, j: usize) -> f64 {
        let limit = self.robot().link[j].effort_limit;
        self.joint[j].u0.unwrap_or(limit)
    }

    /// The DNBS configuration of joint `j` (0-based), or [`MissingGains`] if
    /// it has no `[joint.dnbs]` section.
    pub fn dnbs_config(&self, j: usize) -> Result<DnbsConfig, MissingGains> {
        let d = self.joint[j].dnbs.ok_or(MissingGains { joint: j + 1, scheme: Scheme::Dnbs })?;
        Ok(DnbsConfig {
            k1: d.k1,
            k2: d.k2,
            u0: self.u0(j),
            inertia: d.inertia,
            c1: d.c1,
            c2: d.c2,
            beta_dq: d.beta_dq,
            ekf1: d.ekf1.into(),
            ekf2: d.ekf2.into(),
            max_abs_q: d.max_abs_q,
            max_abs_dq: d.max_abs_dq,
            gain: d.gain.learning(),
            delay_ticks: d.delay_ticks,
        })
    }

    /// The PID configuration of joint `j` (0-based): [`PidError::Missing`]
    /// without a `[joint.pid]` section, [`PidError::Gains`] if its gains
    /// are given neither way or both ways.
    pub fn pid_config(&self, j: usize) -> Result<nm_control::PidConfig, PidError> {
        let d = self.joint[j].pid.ok_or(PidError::Missing(MissingGains { joint: j + 1, scheme: Scheme::Pid }))?;
        let (kp, ki, kd) = d.gains().map_err(|(key, message)| PidError::Gains { joint: j + 1, key, message })?;
        Ok(nm_control::PidConfig {
            kp,
            ki,
            kd,
            u0: self.u0(j),
            inertia: d.inertia,
            feedforward: d.feedforward,
            max_abs_q: d.max_abs_q,
            max_abs_dq: d.max_abs_dq,
        })
    }

    /// The DNBC configuration of joint `j` (0-based), or [`MissingGains`] if
    /// it has no `[joint.dnbc]` section.
    pub fn dnbc_config(&self, j: usize) -> Result<DnbcConfig, MissingGains> {
        let d = self.joint[j].dnbc.ok_or(MissingGains { joint: j + 1, scheme: Scheme::Dnbc })?;
        let ekf = EkfSettings::from;
        Ok(DnbcConfig {
            k1: d.k1,
            k2: d.k2,
            u0: self.u0(j),
            inertia: d.inertia,
            beta_q: d.beta_q,
            beta_dq: d.beta_dq,
            ekf1: ekf(d.ekf1),
            ekf2: ekf(d.ekf2),
            max_abs_q: d.max_abs_q,
            max_abs_dq: d.max_abs_dq,
            // SPEC §6: the identifier starts where the reference starts (every
            // trajectory shape is 0 at t = 0), not where the plant is.
            chi1_0: self.trajectory().position(j, 0.0).unwrap_or(0.0),
            gain: d.gain.learning(),
            delay_ticks: d.delay_ticks,
            law: d.law.into(),
        })
    }
}

impl From<EkfSection> for EkfSettings {
    fn from(e: EkfSection) -> Self {
        EkfSettings { p0: e.p0, q: e.q, r: e.r, eta: e.eta, p_cap: e.p_cap }
    }
}
