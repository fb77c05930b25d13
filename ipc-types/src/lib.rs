//! The only crate two neuromesh processes share: the wire payloads, every
//! service name, and the one place where each service is opened with its QoS.
//!
//! It depends on iceoryx2 and nothing else (no nalgebra, no rerun).

// Denied, not forbidden: `mesh::listener_fd` needs iceoryx2's unsafe descriptor
// accessor (its note says why it is sound); nothing else may use unsafe.
#![deny(unsafe_code)]

pub mod mesh;
pub mod names;
pub mod payloads;
pub mod plant;
pub mod wire;

pub use iceoryx2;
pub use mesh::{Mesh, MeshError};
pub use names::{service_name, ServiceId};
pub use payloads::*;
pub use plant::{PlantReading, PlantTorques};
