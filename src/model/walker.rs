//! The walker's body, sized from its height and mass with Winter's anthropometry (paper eqs. 1
//! to 5; GAIT.md's tables). Pure data and arithmetic: no I/O.

use serde::{Deserialize, Serialize};

use crate::model::joint::Joint;

/// Joint limits in radians, `[min, max]`, anatomical conventions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JointLimits {
    /// Hip flexion / extension.
    pub hip_pitch: [f64; 2],
    /// Hip abduction / adduction.
    pub hip_roll: [f64; 2],
    /// Knee flexion.
    pub knee_pitch: [f64; 2],
    /// Ankle dorsiflexion / plantarflexion.
    pub ankle_pitch: [f64; 2],
    /// Ankle eversion / inversion.
    pub ankle_roll: [f64; 2],
}

impl JointLimits {
    /// The limits of one joint as `[[pitch_min, pitch_max], [roll_min, roll_max]]`; the knee has
    /// no frontal freedom, so its roll range is `[0, 0]`.
    pub fn of(&self, joint: Joint) -> [[f64; 2]; 2] {
        match joint {
            Joint::Hip => [self.hip_pitch, self.hip_roll],
            Joint::Knee => [self.knee_pitch, [0.0, 0.0]],
            Joint::Ankle => [self.ankle_pitch, self.ankle_roll],
        }
    }
}

/// A walker: segment lengths (m), masses (kg), centre-of-mass fractions and joint limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Walker {
    /// Body height, m.
    pub height: f64,
    /// Body mass, kg.
    pub mass: f64,
    /// Foot length `fl`, heel to toe (eq. 1).
    pub foot_length: f64,
    /// Foot breadth `fb` (eq. 2).
    pub foot_breadth: f64,
    /// Shank, knee to ankle (eq. 3).
    pub shank: f64,
    /// Thigh, hip to knee.
    pub thigh: f64,
    /// Ankle height above the sole.
    pub ankle_height: f64,
    /// Leg length: hip height when standing straight (eq. 4).
    pub leg_length: f64,
    /// Inter-hip distance (eq. 5).
    pub inter_hip: f64,
    /// Pelvis to neck.
    pub hat: f64,
    /// Heel to the ankle's ground projection, m.
    pub heel_to_ankle: f64,
    /// Segment masses, kg: HAT, each thigh, each shank, each foot.
    pub segment_mass: SegmentMasses,
    /// The fractions the lengths came from.
    pub length_fractions: LengthFractions,
    /// The fractions the masses came from.
    pub mass_fractions: MassFractions,
    /// Centre-of-mass fractions along the segments.
    pub com_fractions: ComFractions,
    /// Joint limits, radians.
    pub limits: JointLimits,
}

/// Segment masses in kilograms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentMasses {
    /// Head, arms and trunk.
    pub hat: f64,
    /// Each thigh.
    pub thigh: f64,
    /// Each shank.
    pub shank: f64,
    /// Each foot.
    pub foot: f64,
}

impl SegmentMasses {
    /// Sum of the seven segments.
    pub fn total(&self) -> f64 {
        self.hat + 2.0 * (self.thigh + self.shank + self.foot)
    }
}

impl Walker {
    /// Sizes a walker from its height and mass.
    pub fn new(
        height: f64,
        mass: f64,
        lengths: LengthFractions,
        masses: MassFractions,
        com: ComFractions,
        limits: JointLimits,
    ) -> Self {
        let l = lengths;
        let foot_length = l.foot_length * height;
        Self {
            height,
            mass,
            foot_length,
            foot_breadth: l.foot_breadth * height,
            shank: l.shank * height,
            thigh: l.thigh * height,
            ankle_height: l.ankle_height * height,
            leg_length: (l.thigh + l.shank + l.ankle_height) * height,
            inter_hip: l.inter_hip * height,
            hat: l.hat * height,
            heel_to_ankle: l.ankle_from_heel * foot_length,
            segment_mass: SegmentMasses {
                hat: masses.hat * mass,
                thigh: masses.thigh * mass,
                shank: masses.shank * mass,
                foot: masses.foot * mass,
            },
            length_fractions: l,
            mass_fractions: masses,
            com_fractions: com,
            limits,
        }
    }

    /// Distance hip to ankle with the given knee flexion.
    pub fn hip_ankle_distance(&self, knee: f64) -> f64 {
        let (t, s) = (self.thigh, self.shank);
        (t * t + s * s + 2.0 * t * s * knee.cos()).sqrt()
    }

    /// Pelvis height of the stance: feet under the hips, knees flexed by `stance_knee`.
    pub fn stance_height(&self, stance_knee: f64) -> f64 {
        self.ankle_height + self.hip_ankle_distance(stance_knee)
    }

    /// Heel to toe offsets of the sole's centre line from the ankle, along the foot.
    pub fn ankle_to_heel(&self) -> f64 {
        -self.heel_to_ankle
    }

    /// Ankle to toe along the foot.
    pub fn ankle_to_toe(&self) -> f64 {
        self.foot_length - self.heel_to_ankle
    }

    /// From the ankle's ground projection to the sole's centre, along the foot.
    pub fn ankle_to_sole_centre(&self) -> f64 {
        0.5 * self.foot_length - self.heel_to_ankle
    }

    /// The longest step the swing leg can reach while the pelvis is held over the support sole's
    /// centre at the stance height: the forward reach of a fully stretched leg from that hip, with
    /// the lateral offset of half the inter-hip distance, plus the sole-centre offset.
    pub fn max_step_length(&self, stance_knee: f64) -> f64 {
        let reach = self.thigh + self.shank;
        let vertical = self.hip_ankle_distance(stance_knee);
        let lateral = 0.5 * self.inter_hip;
        let forward2 = reach * reach - vertical * vertical - lateral * lateral;
        if forward2 <= 0.0 { 0.0 } else { forward2.sqrt() + self.ankle_to_sole_centre() }
    }
}

/// Segment lengths as fractions of the body height (Winter).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LengthFractions {
    /// Foot length, heel to toe (eq. 1).
    pub foot_length: f64,
    /// Foot breadth (eq. 2).
    pub foot_breadth: f64,
    /// Shank, knee to ankle (eq. 3).
    pub shank: f64,
    /// Thigh, hip to knee (0.53 − 0.246 − 0.039).
    pub thigh: f64,
    /// Ankle height above the sole.
    pub ankle_height: f64,
    /// Inter-hip distance, hip centre to hip centre (eq. 5).
    pub inter_hip: f64,
    /// Head-arms-trunk, pelvis to neck.
    pub hat: f64,
    /// Where the ankle's ground projection lies along the sole, as a fraction of the foot length
    /// from the heel.
    pub ankle_from_heel: f64,
}

impl Default for LengthFractions {
    fn default() -> Self {
        Self {
            foot_length: 0.152,
            foot_breadth: 0.055,
            shank: 0.246,
            thigh: 0.245,
            ankle_height: 0.039,
            inter_hip: 0.191,
            hat: 0.288,
            ankle_from_heel: 0.25,
        }
    }
}

/// Segment masses as fractions of the body mass (Winter).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MassFractions {
    /// Head, arms and trunk.
    pub hat: f64,
    /// Each thigh.
    pub thigh: f64,
    /// Each shank.
    pub shank: f64,
    /// Each foot.
    pub foot: f64,
}

impl Default for MassFractions {
    fn default() -> Self {
        Self { hat: 0.678, thigh: 0.100, shank: 0.0465, foot: 0.0145 }
    }
}

/// Position of each segment's centre of mass along the segment, from its proximal end (Winter).
/// The foot's centre is the centroid of ankle, heel and toe and has no fraction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ComFractions {
    /// Along pelvis → neck.
    pub hat: f64,
    /// Along hip → knee.
    pub thigh: f64,
    /// Along knee → ankle.
    pub shank: f64,
}

impl Default for ComFractions {
    fn default() -> Self {
        Self { hat: 0.626, thigh: 0.433, shank: 0.433 }
    }
}

#[cfg(test)]
mod tests {
    use crate::config;

    #[test]
    fn winter_fractions_of_height() {
        let c = config::parse("[walker]\nheight_m = 1.75\nmass_kg = 70\n", "t").unwrap();
        let w = &c.walker;
        assert!((w.foot_length - 0.266).abs() < 1e-12);
        assert!((w.leg_length - 0.9275).abs() < 1e-12);
        assert!((w.segment_mass.total() - 70.0).abs() < 1e-9);
        assert!(w.max_step_length(40f64.to_radians()) > 0.1 * 1.75);
    }
}
