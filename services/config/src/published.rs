//! The dissertation's published figures (SPEC §8).

/// The dissertation's MSE (rad², m² for the ANAT lift) for a robot (by its
/// description's `name`), scheme ("dnbc"/"dnbs") and 0-based joint. 2-DOF and
/// ANAT: real-time experiments; PA10: simulation.
pub fn published_mse(robot: &str, scheme: &str, joint: usize) -> Option<f64> {
    let row: &[f64] = match (robot, scheme) {
        ("two_dof", "dnbc") => &[8.3325e-6, 1.5e-3],
        ("two_dof", "dnbs") => &[4.1611e-5, 1.3e-3],
        ("anat", "dnbc") => &[1.1127e-5, 1.0332e-3, 6.8420e-4, 4.8675e-4, 6.4256e-4],
        ("anat", "dnbs") => &[1.4905e-4, 1.8864e-3, 1.8407e-3, 1.2894e-3, 1.8743e-3],
        ("pa10", "dnbc") => &[6.5249e-5, 4.1362e-5, 2.2253e-4, 2.4993e-4, 1.3198e-4, 9.4548e-5, 1.8754e-4],
        ("pa10", "dnbs") => &[3.0900e-4, 2.9e-3, 8.3493e-4, 1.3e-3, 3.8e-3, 2.7e-3, 4.7e-3],
        _ => &[],
    };
    row.get(joint).copied()
}
