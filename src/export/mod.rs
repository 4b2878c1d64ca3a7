//! The walker and its gait for the tools robotics people use: a MuJoCo model (MJCF) and a URDF
//! generated from the walker's anthropometry with the same joint names, axes and signs, the
//! planned motion in their joint coordinates (resampled to a control rate), servo goal
//! positions, and the walk as ROS 2 messages in an MCAP file. Pure: text and numbers out, no I/O.

pub mod joints;
pub mod mjcf;
pub mod motion;
pub mod ros2;
pub mod urdf;
