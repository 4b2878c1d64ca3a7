//! The messages agents exchange: fixed-size, `#[repr(C)]`, `Copy`, heap-free, so the transport
//! can place them in shared memory as they are. This is the one place that defines them.
//!
//! Direction is in each type's name or doc: the coordinator talks to the swarms
//! ([`FrameTask`], [`SearchRequest`], [`Commit`]) and to the stability agent ([`FrameTask`],
//! [`Proposal`]); the swarms and the stability agent answer only the coordinator
//! ([`SearchReply`], [`Verdict`]). [`Control`] and [`Record`] run between the launcher, the
//! coordinator and the agents: lifecycle, supervision and the journal of committed frames. Field order is part of the protocol. Enumerations
//! travel as `u8` and are decoded with a check, so a garbled byte is an error, never undefined
//! behaviour.

use serde::{Deserialize, Serialize};

use crate::kinematics::{JointId, Pose, Side};

/// Single or double support.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Goal {
    /// Double support: bring the COM over the next support sole.
    Shift = 0,
    /// Single support: carry the swing foot to its landing point and set it down.
    Swing = 1,
    /// Double support, end of the walk: bring the COM to the centre of both soles.
    Centre = 2,
}

/// A byte that does not decode to the expected enumeration.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("malformed {what} {value}: expected one of {expected}")]
pub struct Malformed {
    /// Which field.
    pub what: &'static str,
    /// The byte received.
    pub value: u8,
    /// The accepted values.
    pub expected: &'static str,
}

fn decode_side(v: u8) -> Result<Side, Malformed> {
    match v {
        0 => Ok(Side::Left),
        1 => Ok(Side::Right),
        _ => Err(Malformed { what: "side", value: v, expected: "0 (left), 1 (right)" }),
    }
}

/// Decodes a joint index.
pub fn decode_joint(v: u8) -> Result<JointId, Malformed> {
    JointId::from_index(v as usize).ok_or(Malformed { what: "joint", value: v, expected: "0 to 5" })
}

/// Coordinator → every swarm and the stability agent: a new frame (or a new attempt at one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct FrameTask {
    /// Frame number being searched.
    pub frame: u32,
    /// Step number, 1-based; 0 before the first step and after the last.
    pub step: u32,
    /// Attempt at this frame (0, then 1, 2, … after vetoes).
    pub attempt: u32,
    /// [`Phase`] as a byte.
    pub phase: u8,
    /// [`Goal`] as a byte.
    pub goal: u8,
    /// The leg whose planted foot roots the kinematic chain ([`Side`] as a byte): the support leg
    /// in single support, the leg the COM moves onto in double support.
    pub root: u8,
    /// Padding, zero.
    pub reserved: u8,
    /// Ankle of the root leg's planted foot, m.
    pub root_ankle: [f64; 3],
    /// Ankle of the other planted foot (double support); unused in single support.
    pub other_ankle: [f64; 3],
    /// COM target (shift, centre) or landing point of the swing ankle (swing), m.
    pub target: [f64; 3],
    /// The committed pose: every joint's memory particle.
    pub memory: [[f64; 2]; 6],
    /// Per swarm, the scale of its particles' initial velocities (rad per iteration): the
    /// particle dynamics handed over from the mirrored swarm at a change of support.
    pub velocity_scale: [[f64; 2]; 6],
    /// The COM of the last two committed frames (`[n-1, n-2]`), m: the trajectory's own timing,
    /// from which a dynamic stability agent takes the COM acceleration.
    pub com_history: [[f64; 3]; 2],
}

impl FrameTask {
    /// Decoded phase.
    pub fn phase(&self) -> Result<Phase, Malformed> {
        match self.phase {
            0 => Ok(Phase::Double),
            1 => Ok(Phase::Single),
            v => Err(Malformed { what: "phase", value: v, expected: "0 (double), 1 (single)" }),
        }
    }

    /// Decoded goal.
    pub fn goal(&self) -> Result<Goal, Malformed> {
        match self.goal {
            0 => Ok(Goal::Shift),
            1 => Ok(Goal::Swing),
            2 => Ok(Goal::Centre),
            v => Err(Malformed { what: "goal", value: v, expected: "0 (shift), 1 (swing), 2 (centre)" }),
        }
    }

    /// Decoded root leg.
    pub fn root(&self) -> Result<Side, Malformed> {
        decode_side(self.root)
    }

    /// The memory particles as a pose.
    pub fn memory_pose(&self) -> Pose {
        Pose { q: self.memory }
    }
}

/// Coordinator → one swarm: run one round of search in this context.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct SearchRequest {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// Round within the frame.
    pub round: u32,
    /// Which swarm ([`JointId::index`]).
    pub joint: u8,
    /// Padding, zero.
    pub reserved: [u8; 3],
    /// The current candidate in search coordinates: the other swarms' bests so far (GAIT.md's
    /// bottom-to-top flow).
    pub context: [[f64; 2]; 6],
}

/// Swarm → coordinator: the swarm's best after a round.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct SearchReply {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// Round.
    pub round: u32,
    /// Which swarm.
    pub joint: u8,
    /// Padding, zero.
    pub reserved: [u8; 3],
    /// Best position found, in the swarm's search coordinates, rad.
    pub best: [f64; 2],
    /// Its fitness in the request's context.
    pub fitness: f64,
    /// Objective evaluations this round.
    pub evaluations: u64,
    /// PSO iterations this round.
    pub iterations: u32,
    /// Padding, zero.
    pub reserved2: u32,
    /// RMS particle velocity per dimension after the round: the dynamics a swarm hands over.
    pub velocity_rms: [f64; 2],
}

/// Coordinator → stability agent: the candidate posture of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Proposal {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// Which of the attempt's arbitrated postures this is (0 the first choice, then the next
    /// candidates after vetoes).
    pub candidate: u32,
    /// Padding, zero.
    pub reserved: u32,
    /// Candidate in search coordinates (only the searched joints matter; the rest follow by
    /// closure).
    pub coords: [[f64; 2]; 6],
}

/// Why the stability agent refused a posture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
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
}

impl VetoReason {
    /// All reasons.
    pub const ALL: [VetoReason; 8] = [
        VetoReason::OutsidePolygon,
        VetoReason::JointLimit,
        VetoReason::GroundPenetration,
        VetoReason::NonFinite,
        VetoReason::KinematicInconsistency,
        VetoReason::JointSpeed,
        VetoReason::FeetCrossing,
        VetoReason::ZmpOutside,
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
        }
    }

    /// Decodes a reason byte (0 means "accepted").
    pub fn decode(v: u8) -> Result<Option<VetoReason>, Malformed> {
        if v == 0 {
            return Ok(None);
        }
        VetoReason::ALL.iter().copied().find(|r| *r as u8 == v).map(Some).ok_or(Malformed {
            what: "veto reason",
            value: v,
            expected: "0 to 8",
        })
    }
}

/// Stability agent → coordinator: accept or veto, with the COM it recomputed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Verdict {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// The proposal's candidate number.
    pub candidate: u32,
    /// 0 when accepted, else a [`VetoReason`] byte (the first found).
    pub reason: u8,
    /// The joint concerned (limit and speed vetoes), else 255.
    pub joint: u8,
    /// Padding, zero.
    pub reserved: [u8; 2],
    /// The offending value (angle in rad, depth in m, residual in m), or the margin.
    pub value: f64,
    /// Signed margin of the COM projection, m.
    pub margin: f64,
    /// Global fitness, eq. 14, m.
    pub fitness: f64,
    /// The COM the stability agent computed, m.
    pub com: [f64; 3],
}

impl Verdict {
    /// True when the posture may be committed.
    pub fn accepted(&self) -> bool {
        self.reason == 0
    }
}

/// Coordinator → every swarm: this pose is committed; move the memory particles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Commit {
    /// Frame committed.
    pub frame: u32,
    /// Padding, zero.
    pub reserved: u32,
    /// The complete pose, joints derived by closure included.
    pub pose: [[f64; 2]; 6],
}

/// Every message, for the routers that carry more than one type. Variants are unboxed on
/// purpose: a message is copied into shared memory as it is, never through the heap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(clippy::large_enum_variant)]
pub enum Msg {
    /// See [`FrameTask`].
    Task(FrameTask),
    /// See [`SearchRequest`].
    Search(SearchRequest),
    /// See [`SearchReply`].
    Reply(SearchReply),
    /// See [`Proposal`].
    Proposal(Proposal),
    /// See [`Verdict`].
    Verdict(Verdict),
    /// See [`Commit`].
    Commit(Commit),
    /// See [`Control`].
    Control(Control),
    /// See [`Record`].
    Record(Record),
    /// See [`CommandRequest`].
    Request(CommandRequest),
    /// See [`Command`].
    Command(Command),
}

/// What a [`Control`] message says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ControlKind {
    /// Launcher → agent: finish now and exit.
    Stop = 1,
    /// Launcher → coordinator: start the walk (`value` = journal records to replay first).
    Start = 2,
    /// Agent → launcher: ports are up (`agent`, `pid`).
    Hello = 3,
    /// Coordinator → launcher: the walk is complete (`value` = frames).
    Done = 4,
    /// Coordinator → launcher: the walk failed (`code`, see `WalkError::code`).
    Failed = 5,
    /// Coordinator → launcher: agent `agent` missed its deadline; restart it.
    Restart = 6,
    /// Launcher → coordinator: agent `agent` was restarted and is ready.
    Restarted = 7,
    /// Coordinator → launcher: send journal record number `value`.
    Journal = 8,
    /// Launcher → coordinator: controller `agent` failed too often and was stopped for good.
    Disabled = 9,
}

/// Lifecycle and supervision between the launcher, the coordinator and the agents.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Control {
    /// [`ControlKind`] as a byte.
    pub kind: u8,
    /// Agent slot concerned (0 to 5 swarms, 6 stability, 7 coordinator, 9 and up the
    /// controllers), or 255.
    pub agent: u8,
    /// Padding, zero.
    pub reserved: [u8; 2],
    /// Process id, for `Hello`.
    pub pid: u32,
    /// A count or an index, by kind.
    pub value: u64,
    /// An error code, for `Failed`.
    pub code: u64,
}

impl Control {
    /// A control message.
    pub fn new(kind: ControlKind, agent: u8, value: u64) -> Self {
        Self { kind: kind as u8, agent, reserved: [0; 2], pid: std::process::id(), value, code: 0 }
    }

    /// Decoded kind.
    pub fn kind(&self) -> Result<ControlKind, Malformed> {
        use ControlKind::*;
        [Stop, Start, Hello, Done, Failed, Restart, Restarted, Journal, Disabled]
            .into_iter()
            .find(|k| *k as u8 == self.kind)
            .ok_or(Malformed { what: "control kind", value: self.kind, expected: "1 to 9" })
    }
}

/// Coordinator → launcher, and back for a replay: one committed frame, everything needed to
/// write it and to resume a restarted coordinator after it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Record {
    /// The frame's task (its memory is the previous committed pose).
    pub task: FrameTask,
    /// The committed candidate, in search coordinates.
    pub coords: [[f64; 2]; 6],
    /// Each swarm's RMS velocity after its last round in this frame.
    pub rms: [[f64; 2]; 6],
    /// 0 both feet, 1 left, 2 right.
    pub support: u8,
    /// 1 when this frame holds the previous posture.
    pub held: u8,
    /// Padding, zero.
    pub reserved: [u8; 6],
    /// Vetoes in this frame per reason, in `VetoReason::ALL` order.
    pub vetoes: [u32; 8],
    /// PSO iterations in this frame.
    pub iterations: u64,
    /// Objective evaluations in this frame.
    pub evaluations: u64,
    /// Search rounds in this frame.
    pub rounds: u64,
}

/// The joints a command sets, one bit per [`JointId::index`].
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

/// Coordinator → one controller: the frame being searched and the swarms' candidate for it; answer
/// with a [`Command`]. The request carries the whole task, so a controller keeps no state between
/// requests (a restarted controller answers as the one it replaces).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct CommandRequest {
    /// The frame's task, its memory particles being the committed pose.
    pub task: FrameTask,
    /// The controller's index in the configuration's `[[controller]]` list.
    pub controller: u8,
    /// The joints it claims ([`JointMask`]).
    pub claims: u8,
    /// The joints searched in this frame ([`JointMask`]); the others follow by closure.
    pub active: u8,
    /// Padding, zero.
    pub reserved: [u8; 5],
    /// The swarms' candidate for this frame, in search coordinates.
    pub context: [[f64; 2]; 6],
}

/// Controller → coordinator: the search coordinates this controller commands for some joints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Command {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// The controller's index (as in its request).
    pub controller: u8,
    /// The joints commanded ([`JointMask`]); entries of other joints are ignored.
    pub mask: u8,
    /// Padding, zero.
    pub reserved: [u8; 6],
    /// Commanded search coordinates per joint ([`crate::gait::Coords`]), rad.
    pub coords: [[f64; 2]; 6],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_plain_fixed_size_data() {
        fn assert_copy<T: Copy + 'static>() {}
        assert_copy::<FrameTask>();
        assert_copy::<Verdict>();
        assert_eq!(std::mem::size_of::<FrameTask>(), 16 + 9 * 8 + 24 * 8 + 6 * 8);
        assert_eq!(std::mem::size_of::<SearchRequest>(), 16 + 12 * 8);
    }

    #[test]
    fn garbled_bytes_are_errors() {
        assert!(VetoReason::decode(99).is_err());
        assert_eq!(VetoReason::decode(0), Ok(None));
        assert!(decode_joint(6).is_err());
        for r in VetoReason::ALL {
            assert_eq!(VetoReason::decode(r as u8), Ok(Some(r)));
        }
    }
}
