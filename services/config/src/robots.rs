//! Built-in robots and the dissertation's published figures (SPEC §6, §8).

use serde::{Deserialize, Serialize};

/// A robot the simulated gateway knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Robot {
    /// The 2-DOF direct-drive arm (vertical plane), SPEC §6.
    TwoDof,
}

impl Robot {
    /// Number of joints.
    pub fn joints(self) -> usize {
        match self {
            Robot::TwoDof => 2,
        }
    }

    /// Actuator limit per joint (N m), SPEC §6.
    pub fn torque_limits(self) -> &'static [f64] {
        match self {
            Robot::TwoDof => &[150.0, 15.0],
        }
    }

    /// The name used in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Robot::TwoDof => "two_dof",
        }
    }
}

/// The dissertation's MSE (rad²) for a robot, scheme ("dnbc"/"dnbs") and
/// 0-based joint, SPEC §8 (2-DOF: real-time experiment).
pub fn published_mse(robot: Robot, scheme: &str, joint: usize) -> Option<f64> {
    let row: &[f64] = match (robot, scheme) {
        (Robot::TwoDof, "dnbc") => &[8.3325e-6, 1.5e-3],
        (Robot::TwoDof, "dnbs") => &[4.1611e-5, 1.3e-3],
        _ => &[],
    };
    row.get(joint).copied()
}
