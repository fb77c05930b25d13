//! The only crate two neuromesh processes share: the wire payloads, every
//! service name, and the one place where each service is opened with its QoS.
//!
//! It depends on iceoryx2 and nothing else (no nalgebra, no rerun).

pub mod mesh;
pub mod names;
pub mod payloads;

pub use iceoryx2;
pub use mesh::{Mesh, MeshError};
pub use names::{service_name, ServiceId};
pub use payloads::*;
