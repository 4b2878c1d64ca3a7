//! The walker and its gait for the tools robotics people use: a MuJoCo model (MJCF) generated
//! from the walker's anthropometry, and the planned motion in its joint coordinates. Pure: text
//! and numbers out, no I/O.

pub mod mjcf;
pub mod motion;
