//! Launch files: what a mesh runs (robot, clock, period, duration, the scheme
//! and gains of every joint), parsed and checked before any process starts.
//!
//! Parsing is pure (text in, values or errors out); reading the file is the
//! caller's job, and every error names the file, the joint and the key.

#![forbid(unsafe_code)]

pub mod init;
mod launch;
mod published;
pub mod robot;
pub mod urdf;

pub use launch::*;
pub use published::published_mse;
pub use robot::{RobotError, RobotFile};
