//! The swarms' search coordinates: how each joint swarm sees its joint ([`Coords`]).

use crate::model::joint::{Joint, JointId, Pose};
use crate::model::walker::Walker;

/// The search coordinates of the six swarms, `[[f64; 2]; 6]` in [`JointId::ALL`] order:
/// - hip: `[leg-axis pitch, hip roll]`, the pitch of the hip → ankle line in the leg's plane;
/// - knee: `[knee flexion, 0]`;
/// - ankle: `[leg-axis pitch, ankle roll]`, the same line seen from the ankle.
///
/// Flexing the knee at a fixed leg-axis pitch shortens the leg along its axis instead of
/// swinging the foot backward, so forward motion, lateral motion and height belong to different
/// swarms: the search that each swarm does in the context of the others then makes progress.
pub type Coords = [[f64; 2]; 6];

/// Angle between the thigh and the hip → ankle line for a knee flexion `knee`.
pub fn knee_offset(w: &Walker, knee: f64) -> f64 {
    (w.shank * knee.sin()).atan2(w.thigh + w.shank * knee.cos())
}

/// The search coordinates of joint `id` in a pose.
pub fn coords_of(w: &Walker, pose: &Pose, id: JointId) -> [f64; 2] {
    let l = pose.leg(id.side);
    match id.joint {
        Joint::Hip => [l.hip_pitch - knee_offset(w, l.knee), l.hip_roll],
        Joint::Knee => [l.knee, 0.0],
        Joint::Ankle => [l.knee - l.ankle_pitch - knee_offset(w, l.knee), l.ankle_roll],
    }
}

/// The search coordinates of every joint in a pose.
pub fn coords(w: &Walker, pose: &Pose) -> Coords {
    JointId::ALL.map(|id| coords_of(w, pose, id))
}
