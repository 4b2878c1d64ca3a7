//! The walker and its gait as pure functions and plain data: joints and poses, the body sized
//! from its height, kinematics, support polygons, the zero-moment point, the objective the swarms
//! search and the stability agent judges, and the records a walk leaves.
//!
//! Nothing here does I/O, reads a clock, spawns, or knows of processes, transports or files
//! (`tests/it/layers.rs` keeps it so).

pub mod coords;
pub mod gait;
pub mod joint;
pub mod kinematics;
pub mod normative;
pub mod objective;
pub mod plan;
pub mod polygon;
pub mod trunk;
pub mod walk;
pub mod walker;
pub mod zmp;
