//! The walker's joints and postures: legs, joints, sets of joints and the anatomical angles of
//! both legs. Plain data: no I/O.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// A 3D point or vector in the world frame (x forward, y left, z up; metres).
pub type Vec3 = Vector3<f64>;

/// Left or right leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Side {
    /// The left leg (+y).
    Left = 0,
    /// The right leg (−y).
    Right = 1,
}

impl Side {
    /// Both sides, left first.
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// +1 for left, −1 for right: the sign that turns an anatomical abduction into a world
    /// rotation about x.
    pub fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }

    /// The other leg.
    pub fn other(self) -> Side {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }

    /// Index 0 (left) or 1 (right).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lowercase name, as written in `trajectory.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// A joint of one leg (the paper's particles P*.1, P*.2, P*.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Joint {
    /// Hip: pitch and roll.
    Hip = 0,
    /// Knee: pitch only.
    Knee = 1,
    /// Ankle: pitch and roll.
    Ankle = 2,
}

/// One of the six joints of the walker; the index of its swarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct JointId {
    /// Which leg.
    pub side: Side,
    /// Which joint.
    pub joint: Joint,
}

impl JointId {
    /// All six joints in swarm-index order: left hip, knee, ankle, right hip, knee, ankle.
    pub const ALL: [JointId; 6] = [
        JointId { side: Side::Left, joint: Joint::Hip },
        JointId { side: Side::Left, joint: Joint::Knee },
        JointId { side: Side::Left, joint: Joint::Ankle },
        JointId { side: Side::Right, joint: Joint::Hip },
        JointId { side: Side::Right, joint: Joint::Knee },
        JointId { side: Side::Right, joint: Joint::Ankle },
    ];

    /// A joint id.
    pub const fn new(side: Side, joint: Joint) -> Self {
        Self { side, joint }
    }

    /// Swarm index, 0 to 5.
    pub fn index(self) -> usize {
        self.side as usize * 3 + self.joint as usize
    }

    /// The joint with that swarm index.
    pub fn from_index(i: usize) -> Option<Self> {
        Self::ALL.get(i).copied()
    }

    /// Name such as `l_knee`.
    pub fn name(self) -> &'static str {
        ["l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle"][self.index()]
    }
}

/// Anatomical angles of both legs, radians: `q[joint.index()] = [pitch, roll]` (the knee's roll is
/// always 0). Positive pitch is hip flexion, knee flexion and ankle dorsiflexion; positive roll is
/// hip abduction and ankle eversion, mirrored between the legs (GAIT.md).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// `[pitch, roll]` per joint, in [`JointId::ALL`] order.
    pub q: [[f64; 2]; 6],
}

/// The five anatomical angles of one leg, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegAngles {
    /// Hip flexion (+).
    pub hip_pitch: f64,
    /// Hip abduction (+).
    pub hip_roll: f64,
    /// Knee flexion (+), 0 = straight.
    pub knee: f64,
    /// Ankle dorsiflexion (+).
    pub ankle_pitch: f64,
    /// Ankle eversion (+).
    pub ankle_roll: f64,
}

impl LegAngles {
    /// Hip and knee given; the ankle set so that the foot is flat under a level pelvis.
    pub fn flat_from_hip(hip_pitch: f64, hip_roll: f64, knee: f64) -> Self {
        Self { hip_pitch, hip_roll, knee, ankle_pitch: knee - hip_pitch, ankle_roll: -hip_roll }
    }
}

impl Pose {
    /// The angles of one joint.
    pub fn joint(&self, id: JointId) -> [f64; 2] {
        self.q[id.index()]
    }

    /// The five angles of one leg.
    pub fn leg(&self, side: Side) -> LegAngles {
        let b = side.index() * 3;
        LegAngles {
            hip_pitch: self.q[b][0],
            hip_roll: self.q[b][1],
            knee: self.q[b + 1][0],
            ankle_pitch: self.q[b + 2][0],
            ankle_roll: self.q[b + 2][1],
        }
    }

    /// Sets the five angles of one leg.
    pub fn set_leg(&mut self, side: Side, a: LegAngles) {
        let b = side.index() * 3;
        self.q[b] = [a.hip_pitch, a.hip_roll];
        self.q[b + 1] = [a.knee, 0.0];
        self.q[b + 2] = [a.ankle_pitch, a.ankle_roll];
    }

    /// The ten angles in CSV order: per leg hip pitch, hip roll, knee, ankle pitch, ankle roll.
    pub fn flat10(&self) -> [f64; 10] {
        let mut out = [0.0; 10];
        for side in Side::BOTH {
            let l = self.leg(side);
            let b = side.index() * 5;
            out[b..b + 5].copy_from_slice(&[l.hip_pitch, l.hip_roll, l.knee, l.ankle_pitch, l.ankle_roll]);
        }
        out
    }
}

/// A set of joints (what a controller claims or commands), one bit per [`JointId::index`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct JointMask(pub u8);

impl JointMask {
    /// No joint.
    pub const NONE: JointMask = JointMask(0);
    /// All six joints.
    pub const ALL: JointMask = JointMask(0b11_1111);

    /// The mask of one joint.
    pub fn of(j: JointId) -> Self {
        JointMask(1 << j.index())
    }

    /// True when `j` is in the mask.
    pub fn contains(self, j: JointId) -> bool {
        self.0 & (1 << j.index()) != 0
    }

    /// This mask with `j` added.
    pub fn with(self, j: JointId) -> Self {
        JointMask(self.0 | (1 << j.index()))
    }

    /// The joints in the mask, in [`JointId::ALL`] order.
    pub fn joints(self) -> Vec<JointId> {
        JointId::ALL.into_iter().filter(|j| self.contains(*j)).collect()
    }

    /// Bits that name no joint (a garbled mask).
    pub fn stray_bits(self) -> u8 {
        self.0 & !Self::ALL.0
    }

    /// Joint names joined by `+`, e.g. `l_hip+l_knee`.
    pub fn names(self) -> String {
        self.joints().iter().map(|j| j.name()).collect::<Vec<_>>().join("+")
    }
}

/// The names of the ten degrees of freedom, in the robot models' order (left leg first, each leg
/// hip roll, hip pitch, knee, ankle pitch, ankle roll): the names every export uses, and the
/// angle columns of `trajectory.csv` (whose order is pitch before roll).
pub const DOF_NAMES: [&str; 10] = [
    "l_hip_roll",
    "l_hip_pitch",
    "l_knee_pitch",
    "l_ankle_pitch",
    "l_ankle_roll",
    "r_hip_roll",
    "r_hip_pitch",
    "r_knee_pitch",
    "r_ankle_pitch",
    "r_ankle_roll",
];
