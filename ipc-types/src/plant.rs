//! The outside plant's payloads (`[plant] backend = "external"`,
//! docs/external-plant.md): a plant in another process, in any language,
//! publishes its joint readings on `plant/reading` each period and takes the
//! torques the gateway sends on `plant/torques`. Each side wakes the other
//! with an event after every sample (`plant/reading-event`,
//! `plant/torques-event`). `examples/python/neuromesh_ipc.py` mirrors both
//! (a test compares the layouts).

use iceoryx2::prelude::ZeroCopySend;

use crate::MAX_JOINTS;

/// Bytes of a fault message in [`PlantReading::message`] (UTF-8, NUL-padded).
pub const PLANT_MESSAGE_LEN: usize = 160;

/// Bits of [`PlantReading::flags`].
pub mod reading_flags {
    /// The plant has stopped (its motors are off) and takes no more torques:
    /// after a [`super::torque_flags::STOP`], or on a fault of its own.
    pub const STOPPED: u32 = 1 << 0;
    /// The plant stopped on a fault: `fault_joint`, `fault_code` (a
    /// [`crate::plant_fault`] code) and `message` say which and why.
    pub const FAULT: u32 = 1 << 1;
}

/// Bits of [`PlantTorques::flags`].
pub mod torque_flags {
    /// Stop: motors off (a simulator freezes), answer with a `STOPPED`
    /// reading, and exit. Sent when the run ends or fails; `u` is then zero.
    pub const STOP: u32 = 1 << 0;
}

/// `seq` of [`PlantReading::applied`] before any torque was applied.
pub const NONE_APPLIED: u64 = u64::MAX;

/// Outside plant → gateway, once per plant period (`plant/reading`).
///
/// Lockstep: reading `seq = 0` is the start state (published at start, and
/// again every 100 ms until torques for it come, for a gateway that joins
/// late); the torques answering reading k make the plant step one period and
/// publish reading k + 1. Realtime: the plant publishes a reading at each of
/// its own period boundaries (`seq` counts them), applies the newest torques
/// it has been sent (holding the last ones if none came), and its clock paces
/// the mesh.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.PlantReading.v1")]
pub struct PlantReading {
    /// The plant's period count (see above).
    pub seq: u64,
    /// The plant's own time at this reading, s (seq × its period).
    pub time: f64,
    /// The [`PlantTorques::seq`] of the torques applied over the period that
    /// ended at this reading ([`NONE_APPLIED`]: none yet).
    pub applied: u64,
    /// Measured positions: rad, or m for a prismatic joint.
    pub q: [f64; MAX_JOINTS],
    /// Measured velocities; NaN where the plant has no velocity sensor (the
    /// gateway then differentiates the position).
    pub dq: [f64; MAX_JOINTS],
    /// Measured motor currents, A; NaN where not measured.
    pub current: [f64; MAX_JOINTS],
    /// Joints in use (must be the launch file's).
    pub joints: u32,
    /// [`reading_flags`] bits.
    pub flags: u32,
    /// With `FAULT`: the joint (1-based; 0 the plant as a whole).
    pub fault_joint: u32,
    /// With `FAULT`: a [`crate::plant_fault`] code.
    pub fault_code: u32,
    /// With `FAULT`: what happened, for the user (UTF-8, NUL-padded).
    pub message: [u8; PLANT_MESSAGE_LEN],
}

impl PlantReading {
    /// An empty reading of `joints` joints (seq 0, nothing measured).
    pub fn empty(joints: usize) -> Self {
        Self {
            seq: 0,
            time: 0.0,
            applied: NONE_APPLIED,
            q: [0.0; MAX_JOINTS],
            dq: [f64::NAN; MAX_JOINTS],
            current: [f64::NAN; MAX_JOINTS],
            joints: joints as u32,
            flags: 0,
            fault_joint: 0,
            fault_code: 0,
            message: [0; PLANT_MESSAGE_LEN],
        }
    }

    /// The fault message, as text.
    pub fn message(&self) -> String {
        let end = self.message.iter().position(|&b| b == 0).unwrap_or(PLANT_MESSAGE_LEN);
        String::from_utf8_lossy(&self.message[..end]).into_owned()
    }

    /// Set the fault message (cut at [`PLANT_MESSAGE_LEN`] bytes, on a character boundary).
    pub fn set_message(&mut self, text: &str) {
        let mut end = text.len().min(PLANT_MESSAGE_LEN);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        self.message = [0; PLANT_MESSAGE_LEN];
        self.message[..end].copy_from_slice(&text.as_bytes()[..end]);
    }
}

/// Gateway → outside plant, once per tick (`plant/torques`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("neuromesh.PlantTorques.v1")]
pub struct PlantTorques {
    /// The [`PlantReading::seq`] these torques answer.
    pub seq: u64,
    /// Torque per joint for the next period, N m (N for a prismatic joint),
    /// already inside each joint's effort limit.
    pub u: [f64; MAX_JOINTS],
    /// Joints in use.
    pub joints: u32,
    /// [`torque_flags`] bits.
    pub flags: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fault_message_round_trips_and_is_cut_on_a_character_boundary() {
        let mut r = PlantReading::empty(2);
        r.set_message("joint 3: limit");
        assert_eq!(r.message(), "joint 3: limit");
        let long = "é".repeat(PLANT_MESSAGE_LEN);
        r.set_message(&long);
        assert!(r.message().len() <= PLANT_MESSAGE_LEN);
        assert!(r.message().chars().all(|c| c == 'é'));
    }
}
