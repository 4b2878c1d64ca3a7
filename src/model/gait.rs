//! The walking cycle's vocabulary: support phases, the task of a phase, the reasons a posture is
//! refused, and the resolved gait parameters. Plain data: no I/O.

use serde::{Deserialize, Serialize};

/// Single or double support.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Phase {
    /// Both feet on the ground.
    Double = 0,
    /// One foot on the ground, the other swinging.
    Single = 1,
}

impl Phase {
    /// Name as written in `trajectory.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Double => "double",
            Phase::Single => "single",
        }
    }
}

/// What a frame's search is for: the phase's task term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Goal {
    /// Double support: bring the COM over the next support sole.
    Shift = 0,
    /// Single support: carry the swing foot to its landing point and set it down.
    Swing = 1,
    /// Double support, end of the walk: bring the COM to the centre of both soles.
    Centre = 2,
}

/// Why the stability agent refused a posture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum VetoReason {
    /// The COM projection is outside the support polygon, or closer to its edge than `min_margin`.
    OutsidePolygon = 1,
    /// A joint angle is outside its limits.
    JointLimit = 2,
    /// A sole point is below the ground.
    GroundPenetration = 3,
    /// A value is NaN or infinite.
    NonFinite = 4,
    /// The chain does not close: a planted foot cannot be reached (eq. 10's residual).
    KinematicInconsistency = 5,
    /// A joint would move faster than `max_joint_speed`.
    JointSpeed = 6,
    /// The swing foot crosses the support foot's side.
    FeetCrossing = 7,
    /// The zero-moment point of the cart-table model is outside the support polygon, or closer
    /// to its edge than `min_margin` (the `zmp` stability agent).
    ZmpOutside = 8,
    /// A joint would accelerate faster than `max_joint_accel`.
    JointAccel = 9,
    /// The posture is farther from the planned one than the COM particle may correct (the
    /// dynamic rule: the swarms have not found the plan's posture).
    OffPlan = 10,
}

impl VetoReason {
    /// All reasons.
    pub const ALL: [VetoReason; 10] = [
        VetoReason::OutsidePolygon,
        VetoReason::JointLimit,
        VetoReason::GroundPenetration,
        VetoReason::NonFinite,
        VetoReason::KinematicInconsistency,
        VetoReason::JointSpeed,
        VetoReason::FeetCrossing,
        VetoReason::ZmpOutside,
        VetoReason::JointAccel,
        VetoReason::OffPlan,
    ];

    /// Snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            VetoReason::OutsidePolygon => "outside_polygon",
            VetoReason::JointLimit => "joint_limit",
            VetoReason::GroundPenetration => "ground_penetration",
            VetoReason::NonFinite => "non_finite",
            VetoReason::KinematicInconsistency => "kinematic_inconsistency",
            VetoReason::JointSpeed => "joint_speed",
            VetoReason::FeetCrossing => "feet_crossing",
            VetoReason::ZmpOutside => "zmp_outside",
            VetoReason::JointAccel => "joint_accel",
            VetoReason::OffPlan => "off_plan",
        }
    }
}

/// Which leg swings first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum FirstSwing {
    /// The left foot steps first.
    Left,
    /// The right foot steps first.
    Right,
}

/// Resolved gait parameters (SI units, radians).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GaitParams {
    /// Number of steps.
    pub steps: usize,
    /// Step length, m.
    pub step_length: f64,
    /// Swing clearance, m.
    pub clearance: f64,
    /// Frame period, s.
    pub dt: f64,
    /// Minimum margin, m.
    pub min_margin: f64,
    /// Joint speed limit, rad/s.
    pub max_joint_speed: f64,
    /// Knee flexion of the stance, rad.
    pub stance_knee: f64,
    /// First swing leg.
    pub first_swing: FirstSwing,
    /// Stall limit per phase.
    pub max_phase_frames: usize,
    /// Retries after a veto.
    pub max_retries: usize,
    /// Duration of one single-support phase, s (the dynamic rule's plan).
    pub single_support: f64,
    /// Duration of one double-support phase between steps, s.
    pub double_support: f64,
    /// Gravity, m/s².
    pub gravity: f64,
    /// Joint acceleration limit, rad/s² (the dynamic rule).
    pub max_joint_accel: f64,
    /// COM acceleration limit at a change of phase, m/s² (bounds the jump of the COM velocity
    /// to `max_com_accel · dt`).
    pub max_com_accel: f64,
    /// Largest vertical speed of a swing sole at touchdown, m/s.
    pub max_touchdown_speed: f64,
    /// Weight of the imitation of the normative gait, 0 to 1 (the planned rule's plan).
    pub imitation: f64,
    /// The trailing sole's steepest toe-down pitch, as a share of the normative one (rolling feet).
    pub toe_off_share: f64,
    /// Where in the swing that pitch is reached, as a share of the swing (rolling feet).
    pub steepest_in_swing: f64,
    /// Whether the trunk turns about the vertical against the legs' moment
    /// ([`crate::model::trunk`]; `trunk_yaw` in `trajectory.csv`).
    pub trunk_counter_rotation: bool,
}

impl GaitParams {
    /// Largest change of any joint angle between two frames, rad.
    pub fn max_joint_step(&self) -> f64 {
        self.max_joint_speed * self.dt
    }

    /// Largest second difference of any joint angle over three frames, rad.
    pub fn max_joint_step2(&self) -> f64 {
        self.max_joint_accel * self.dt * self.dt
    }
}
