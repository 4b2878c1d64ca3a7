//! Forward and inverse kinematics of the 10-DOF lower body, segment centres and the whole-body
//! centre of mass (paper eqs. 8, 9, 11 to 13). Pure functions: no I/O, no randomness, nothing of
//! the transport.
//!
//! Each leg is the chain hip roll → hip pitch → knee pitch → ankle pitch → ankle roll, the
//! kinematic layout of small humanoids such as the Bioloid. With the trunk upright and the pelvis
//! level, a flat foot then needs `ankle_pitch = knee − hip_pitch` and `ankle_roll = −hip_roll`
//! (anatomical angles), so each leg has exactly three free angles and the foot position follows
//! from them (see `docs/ALGORITHM.md` for why the hip is roll-then-pitch rather than the paper's
//! `M_sg · M_ft`).

use nalgebra::{Matrix3, Rotation3};

use crate::model::joint::{LegAngles, Pose, Side, Vec3};
use crate::model::walker::Walker;

/// Sagittal rotation of eq. 12, `M_sg(θ)`: positive θ swings a hanging segment forward (+x) and
/// lifts the toe of a foot.
pub fn m_sg(theta: f64) -> Rotation3<f64> {
    let (s, c) = theta.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c))
}

/// Frontal rotation of eq. 13, `M_ft(α)`: positive α swings a hanging segment toward +y.
pub fn m_ft(alpha: f64) -> Rotation3<f64> {
    let (s, c) = alpha.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
}

/// The points of one leg, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegPoints {
    /// Hip centre.
    pub hip: Vec3,
    /// Knee centre.
    pub knee: Vec3,
    /// Ankle centre.
    pub ankle: Vec3,
    /// Heel: back end of the sole's centre line, on the underside.
    pub heel: Vec3,
    /// Toe: front end of the sole's centre line, on the underside.
    pub toe: Vec3,
    /// Rotation of the foot relative to the world (identity when flat).
    pub foot_rotation: Rotation3<f64>,
}

/// Every point of the walker that `trajectory.csv` carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Midpoint of the hips.
    pub pelvis: Vec3,
    /// Top of the HAT segment.
    pub neck: Vec3,
    /// Left leg, then right leg.
    pub legs: [LegPoints; 2],
}

/// Eq. 11 along one leg, top down: the leg's points for the given anatomical angles, with the
/// hip at `hip` and a level, upright pelvis.
pub fn leg_forward(w: &Walker, side: Side, hip: Vec3, a: &LegAngles) -> LegPoints {
    leg_chain(w, side, a).at(hip)
}

/// One leg's segments as vectors from the joint above, for given angles: the trigonometry and the
/// rotations of eq. 11, computed once and placed at any hip by [`LegChain::at`] (so a chain first
/// solved from its ankle and then placed on the pelvis costs one set of rotations, not two).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegChain {
    /// Hip to knee.
    pub thigh: Vec3,
    /// Knee to ankle.
    pub shank: Vec3,
    /// Ankle to heel.
    pub heel: Vec3,
    /// Ankle to toe.
    pub toe: Vec3,
    /// Rotation of the foot relative to the world.
    pub foot_rotation: Rotation3<f64>,
}

impl LegChain {
    /// The leg's points with its hip at `hip`.
    pub fn at(&self, hip: Vec3) -> LegPoints {
        let knee = hip + self.thigh;
        let ankle = knee + self.shank;
        LegPoints {
            hip,
            knee,
            ankle,
            heel: ankle + self.heel,
            toe: ankle + self.toe,
            foot_rotation: self.foot_rotation,
        }
    }

    /// Hip to ankle, as [`hip_to_ankle`] gives it.
    pub fn hip_to_ankle(&self) -> Vec3 {
        Vec3::zeros() + self.thigh + self.shank
    }
}

/// [`leg_chain`] for a leg whose foot is flat by construction ([`LegAngles::flat_from_hip`]):
/// the foot's rotation is then the identity (the ankle undoes the hip and knee exactly), so it is
/// not composed from five rotations that would give it to rounding only.
pub fn flat_leg_chain(w: &Walker, side: Side, a: &LegAngles) -> LegChain {
    flat_leg_chain_from(w, &m_ft(side.sign() * a.hip_roll), a.hip_pitch, &m_sg(-a.knee))
}

/// [`flat_leg_chain`] from the leg's frontal rotation at the hip (`m_ft(±hip_roll)`, the side's
/// sign applied) and its knee's rotation (`m_sg(−knee)`), computed by the caller: the same
/// segments to the bit.
pub fn flat_leg_chain_from(w: &Walker, roll: &Rotation3<f64>, hip_pitch: f64, knee: &Rotation3<f64>) -> LegChain {
    let thigh_rot = roll * m_sg(hip_pitch);
    let thigh = thigh_rot * Vec3::new(0.0, 0.0, -w.thigh);
    let shank = thigh_rot * (knee * Vec3::new(0.0, 0.0, -w.shank));
    let heel = Vec3::new(w.ankle_to_heel(), 0.0, -w.ankle_height);
    let toe = Vec3::new(w.ankle_to_toe(), 0.0, -w.ankle_height);
    LegChain { thigh, shank, heel, toe, foot_rotation: Rotation3::identity() }
}

/// The segments of eq. 11 for these angles (see [`LegChain`]).
pub fn leg_chain(w: &Walker, side: Side, a: &LegAngles) -> LegChain {
    let sg = side.sign();
    let thigh_rot = m_ft(sg * a.hip_roll) * m_sg(a.hip_pitch);
    let thigh = thigh_rot * Vec3::new(0.0, 0.0, -w.thigh);
    let shank_rot = thigh_rot * m_sg(-a.knee);
    let shank = shank_rot * Vec3::new(0.0, 0.0, -w.shank);
    let foot_rotation = shank_rot * m_sg(a.ankle_pitch) * m_ft(sg * a.ankle_roll);
    let heel = foot_rotation * Vec3::new(w.ankle_to_heel(), 0.0, -w.ankle_height);
    let toe = foot_rotation * Vec3::new(w.ankle_to_toe(), 0.0, -w.ankle_height);
    LegChain { thigh, shank, heel, toe, foot_rotation }
}

/// Heel and toe of a flat foot whose ankle is at `ankle`.
pub fn flat_foot(w: &Walker, ankle: Vec3) -> (Vec3, Vec3) {
    (
        ankle + Vec3::new(w.ankle_to_heel(), 0.0, -w.ankle_height),
        ankle + Vec3::new(w.ankle_to_toe(), 0.0, -w.ankle_height),
    )
}

/// Offset from a hip to its ankle for the given angles.
pub fn hip_to_ankle(w: &Walker, side: Side, a: &LegAngles) -> Vec3 {
    leg_chain(w, side, a).hip_to_ankle()
}

/// Where the pelvis is relative to the hip of `side`.
pub fn hip_offset(w: &Walker, side: Side) -> Vec3 {
    Vec3::new(0.0, side.sign() * 0.5 * w.inter_hip, 0.0)
}

/// Inverse kinematics of one leg with a flat foot and a level pelvis: the anatomical angles that
/// put the ankle of the leg whose hip is at `hip` at `ankle`, knee bent forward. When the ankle is
/// out of reach the leg is stretched (or folded) toward it and the second value is the distance by
/// which it misses (eq. 10's residual); it is 0 (to rounding) when reachable.
pub fn leg_inverse(w: &Walker, side: Side, hip: Vec3, ankle: Vec3) -> (LegAngles, f64) {
    let r = ankle - hip;
    let (t, s) = (w.thigh, w.shank);
    let rho = (r.y * r.y + r.z * r.z).sqrt();
    let chain_roll = r.y.atan2(-r.z);
    let d = (r.x * r.x + rho * rho).sqrt();
    // The shortest reach never above the longest, whatever the lengths (`clamp` panics there).
    let d_clamped = d.clamp(((t - s).abs() + 1e-12).min(t + s), t + s);
    let residual = (d - d_clamped).abs();
    let cos_k = ((d_clamped * d_clamped - t * t - s * s) / (2.0 * t * s)).clamp(-1.0, 1.0);
    let knee = cos_k.acos();
    let hip_pitch = r.x.atan2(rho) + (s * knee.sin()).atan2(t + s * knee.cos());
    let hip_roll = side.sign() * chain_roll;
    (LegAngles::flat_from_hip(hip_pitch, hip_roll, knee), residual)
}

/// Whole-body centre of mass (eqs. 8 and 9 in the segment-centre form of GAIT.md): the
/// mass-weighted mean of the seven segment centres. Returns the 3D point; its x and y are the
/// ground projection the stability rule uses.
pub fn centre_of_mass(w: &Walker, b: &Body) -> Vec3 {
    let m = &w.segment_mass;
    let f = &w.com_fractions;
    let mut sum = (b.pelvis + (b.neck - b.pelvis) * f.hat) * m.hat;
    for leg in &b.legs {
        sum += (leg.hip + (leg.knee - leg.hip) * f.thigh) * m.thigh;
        sum += (leg.knee + (leg.ankle - leg.knee) * f.shank) * m.shank;
        sum += (leg.ankle + leg.heel + leg.toe) / 3.0 * m.foot;
    }
    sum / m.total()
}

/// The seven segments' masses and centres (GAIT.md's table): HAT, then per leg thigh, shank,
/// foot.
pub fn segment_centres(w: &Walker, b: &Body) -> [(f64, Vec3); 7] {
    let m = &w.segment_mass;
    let f = &w.com_fractions;
    let mut out = [(m.hat, b.pelvis + (b.neck - b.pelvis) * f.hat); 7];
    for (i, leg) in b.legs.iter().enumerate() {
        out[1 + 3 * i] = (m.thigh, leg.hip + (leg.knee - leg.hip) * f.thigh);
        out[2 + 3 * i] = (m.shank, leg.knee + (leg.ankle - leg.knee) * f.shank);
        out[3 + 3 * i] = (m.foot, (leg.ankle + leg.heel + leg.toe) / 3.0);
    }
    out
}

/// Builds the whole body from the pelvis position and both legs' angles, top down.
pub fn body_from_pelvis(w: &Walker, pelvis: Vec3, pose: &Pose) -> Body {
    body_from_chains(w, pelvis, Side::BOTH.map(|side| leg_chain(w, side, &pose.leg(side))))
}

/// [`body_from_pelvis`] from the legs' chains already computed (left, right).
pub fn body_from_chains(w: &Walker, pelvis: Vec3, chains: [LegChain; 2]) -> Body {
    let leg = |side: Side| chains[side.index()].at(pelvis + hip_offset(w, side));
    // Written out: `array::map` copies each leg's points several times on the way.
    let legs = [leg(Side::BOTH[0]), leg(Side::BOTH[1])];
    Body { pelvis, neck: pelvis + Vec3::new(0.0, 0.0, w.hat), legs }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;
    use proptest::prelude::*;

    fn walker() -> Walker {
        config::parse("[walker]\nheight_m = 0.4\nmass_kg = 1.7\n", "t").unwrap().walker
    }

    #[test]
    fn rotations_follow_the_anatomical_signs() {
        let w = walker();
        // Hip flexion moves the knee forward; left abduction moves it to +y, right to −y.
        let a = LegAngles { hip_pitch: 0.3, ..Default::default() };
        assert!(leg_forward(&w, Side::Left, Vec3::zeros(), &a).knee.x > 0.0);
        let a = LegAngles { hip_roll: 0.3, ..Default::default() };
        assert!(leg_forward(&w, Side::Left, Vec3::zeros(), &a).knee.y > 0.0);
        assert!(leg_forward(&w, Side::Right, Vec3::zeros(), &a).knee.y < 0.0);
        // Dorsiflexion lifts the toe.
        let a = LegAngles { ankle_pitch: 0.3, ..Default::default() };
        let l = leg_forward(&w, Side::Left, Vec3::zeros(), &a);
        assert!(l.toe.z > l.heel.z);
        // Eversion turns the left sole outward: its outer edge (+y) goes up, i.e. the sole's
        // normal tilts toward +y.
        let a = LegAngles { ankle_roll: 0.3, ..Default::default() };
        let l = leg_forward(&w, Side::Left, Vec3::zeros(), &a);
        assert!((l.foot_rotation * Vec3::new(0.0, 0.0, -1.0)).y > 0.0);
    }

    proptest! {
        #[test]
        fn segment_lengths_hold_for_any_angles(
            hp in -3.0f64..3.0, hr in -3.0f64..3.0, k in -3.0f64..3.0, ap in -3.0f64..3.0, ar in -3.0f64..3.0,
            x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0, right in any::<bool>(),
        ) {
            let w = walker();
            let side = if right { Side::Right } else { Side::Left };
            let hip = Vec3::new(x, y, z);
            let l = leg_forward(&w, side, hip, &LegAngles { hip_pitch: hp, hip_roll: hr, knee: k, ankle_pitch: ap, ankle_roll: ar });
            prop_assert!(((l.knee - l.hip).norm() - w.thigh).abs() < 1e-12);
            prop_assert!(((l.ankle - l.knee).norm() - w.shank).abs() < 1e-12);
            prop_assert!(((l.toe - l.heel).norm() - w.foot_length).abs() < 1e-12);
            let ah = (w.heel_to_ankle.powi(2) + w.ankle_height.powi(2)).sqrt();
            prop_assert!(((l.heel - l.ankle).norm() - ah).abs() < 1e-12);
        }

        #[test]
        fn flat_closure_keeps_the_foot_flat(hp in -1.0f64..1.5, hr in -0.5f64..0.7, k in 0.0f64..2.0, right in any::<bool>()) {
            let w = walker();
            let side = if right { Side::Right } else { Side::Left };
            let l = leg_forward(&w, side, Vec3::zeros(), &LegAngles::flat_from_hip(hp, hr, k));
            prop_assert!((l.heel.z - l.toe.z).abs() < 1e-12);
            prop_assert!((l.heel.y - l.toe.y).abs() < 1e-12);
            prop_assert!((l.foot_rotation.matrix() - Matrix3::identity()).abs().max() < 1e-12);
        }

        #[test]
        fn inverse_kinematics_round_trips(hp in -0.4f64..1.2, hr in -0.4f64..0.6, k in 0.05f64..2.0, right in any::<bool>()) {
            let w = walker();
            let side = if right { Side::Right } else { Side::Left };
            let hip = Vec3::new(0.1, -0.2, 0.3);
            let a = LegAngles::flat_from_hip(hp, hr, k);
            let l = leg_forward(&w, side, hip, &a);
            let (b, residual) = leg_inverse(&w, side, hip, l.ankle);
            prop_assert!(residual < 1e-12);
            let l2 = leg_forward(&w, side, hip, &b);
            prop_assert!((l2.ankle - l.ankle).norm() < 1e-9);
            prop_assert!((b.knee - k).abs() < 1e-6);
        }
    }

    #[test]
    fn com_of_a_symmetric_stance_is_centred() {
        let w = walker();
        let mut pose = Pose::default();
        for side in Side::BOTH {
            pose.set_leg(side, LegAngles::flat_from_hip(0.2, 0.0, 0.4));
        }
        let b = body_from_pelvis(&w, Vec3::new(0.0, 0.0, 0.2), &pose);
        let c = centre_of_mass(&w, &b);
        assert!(c.y.abs() < 1e-12);
        assert!(c.z > 0.0 && c.z < b.neck.z);
    }

    #[test]
    fn com_is_the_mass_weighted_mean() {
        // Moving one foot by d moves the COM by d·m_foot/M.
        let w = walker();
        let pose = Pose::default();
        let mut b = body_from_pelvis(&w, Vec3::new(0.0, 0.0, 0.3), &pose);
        let c0 = centre_of_mass(&w, &b);
        let d = Vec3::new(0.1, 0.0, 0.0);
        b.legs[0].ankle += d;
        b.legs[0].heel += d;
        b.legs[0].toe += d;
        let c1 = centre_of_mass(&w, &b);
        let expected =
            0.1 * (w.segment_mass.foot + w.com_fractions.shank * w.segment_mass.shank) / w.segment_mass.total();
        assert!(((c1 - c0).x - expected).abs() < 1e-12);
    }
}
