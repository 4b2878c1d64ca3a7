//! The swarms' search coordinates: how each joint swarm sees its joint ([`Coords`]).

use crate::model::joint::{Joint, JointId, LegAngles, Pose};
use crate::model::walker::Walker;

/// The search coordinates of the six swarms, `[[f64; 2]; 6]` in [`JointId::ALL`] order:
/// - hip: `[leg-axis pitch, hip roll]`, the pitch of the hip → ankle line in the leg's plane;
/// - knee: `[knee flexion, 0]`;
/// - ankle: `[leg-axis pitch, ankle roll]`, the same line seen from the ankle of a flat foot (a
///   sole pitched to the ground, rolling on its heel or toe, counts as flat).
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
        Joint::Ankle => {
            // A sole pitched to the ground (a foot rolling on its heel or toe) is seen as flat:
            // the ankle swarm's line is the leg axis against the ground, whatever the sole does.
            let sole = l.hip_pitch - l.knee + l.ankle_pitch;
            let ankle = if sole.abs() > 1e-9 { l.ankle_pitch - sole } else { l.ankle_pitch };
            [l.knee - ankle - knee_offset(w, l.knee), l.ankle_roll]
        }
    }
}

/// The anatomical angles (radians) of a leg with its foot flat on the ground, from search
/// coordinates: the leg-axis pitch and roll as its hip swarm sees them (`[axis_pitch, roll]`) and
/// the knee flexion. A supporting leg's ankle swarm sees the same line from the ankle: pass its
/// `[axis_pitch, -ankle_roll]`. The inverse of [`coords_of`] for such a leg (property-tested).
pub fn leg_from_coords(w: &Walker, hip: [f64; 2], knee: f64) -> LegAngles {
    LegAngles::flat_from_hip(hip[0] + knee_offset(w, knee), hip[1], knee)
}

/// The search coordinates of every joint in a pose.
pub fn coords(w: &Walker, pose: &Pose) -> Coords {
    JointId::ALL.map(|id| coords_of(w, pose, id))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::joint::Side;
    use proptest::prelude::*;

    proptest! {
        /// A flat-footed leg built from search coordinates gives them back, hip and ankle alike.
        #[test]
        fn leg_from_coords_inverts_coords_of(axis in -0.8f64..0.8, roll in -0.2f64..0.2, knee in 0.0f64..1.5) {
            let w = crate::config::parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n", "t").unwrap().walker;
            let leg = leg_from_coords(&w, [axis, roll], knee);
            let mut pose = Pose::default();
            pose.set_leg(Side::Left, leg);
            let hip = coords_of(&w, &pose, JointId::new(Side::Left, Joint::Hip));
            let k = coords_of(&w, &pose, JointId::new(Side::Left, Joint::Knee));
            let ankle = coords_of(&w, &pose, JointId::new(Side::Left, Joint::Ankle));
            prop_assert!((hip[0] - axis).abs() < 1e-12 && (hip[1] - roll).abs() < 1e-12);
            prop_assert!((k[0] - knee).abs() < 1e-12);
            prop_assert!((ankle[0] - axis).abs() < 1e-12 && (ankle[1] + roll).abs() < 1e-12);
        }
    }
}
