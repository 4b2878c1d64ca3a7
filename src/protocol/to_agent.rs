//! Coordinator → agent: the messages the coordinator sends to the swarms, the stability agent and
//! the controllers. Field order is part of the protocol.

use serde::{Deserialize, Serialize};
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

use crate::model::joint::{Pose, Vec3};
use crate::model::objective::Task;
use crate::protocol::decode::{Malformed, decode_goal, decode_phase, decode_side};

/// Coordinator → every swarm and the stability agent: a new frame (or a new attempt at one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct FrameTask {
    /// Frame number being searched.
    pub frame: u32,
    /// Step number, 1-based; 0 before the first step and after the last.
    pub step: u32,
    /// Attempt at this frame (0, then 1, 2, … after vetoes).
    pub attempt: u32,
    /// [`Phase`](crate::model::gait::Phase) as a byte.
    pub phase: u8,
    /// [`Goal`](crate::model::gait::Goal) as a byte.
    pub goal: u8,
    /// The leg whose planted foot roots the kinematic chain ([`Side`](crate::model::joint::Side) as a byte): the support leg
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
    /// The pose committed before the memory's (frame `n-2`): with the memory, the joints'
    /// velocities, from which the acceleration limit is judged.
    pub memory_prev: [[f64; 2]; 6],
}

impl FrameTask {
    /// The message that carries `task` at this attempt.
    pub fn new(task: &Task, attempt: u32) -> Self {
        let a = |v: Vec3| [v.x, v.y, v.z];
        FrameTask {
            frame: task.frame,
            step: task.step,
            attempt,
            phase: task.phase as u8,
            goal: task.goal as u8,
            root: task.root as u8,
            reserved: 0,
            root_ankle: a(task.root_ankle),
            other_ankle: a(task.other_ankle),
            target: a(task.target),
            memory: task.memory.q,
            velocity_scale: task.velocity_scale,
            com_history: [a(task.com_history[0]), a(task.com_history[1])],
            memory_prev: task.memory_prev.q,
        }
    }

    /// The memory particles as a pose.
    pub fn memory_pose(&self) -> Pose {
        Pose { q: self.memory }
    }
}

impl TryFrom<&FrameTask> for Task {
    type Error = Malformed;
    fn try_from(t: &FrameTask) -> Result<Self, Malformed> {
        let v = |a: [f64; 3]| Vec3::new(a[0], a[1], a[2]);
        Ok(Self {
            frame: t.frame,
            step: t.step,
            phase: decode_phase(t.phase)?,
            goal: decode_goal(t.goal)?,
            root: decode_side(t.root)?,
            root_ankle: v(t.root_ankle),
            other_ankle: v(t.other_ankle),
            target: v(t.target),
            memory: Pose { q: t.memory },
            velocity_scale: t.velocity_scale,
            com_history: [v(t.com_history[0]), v(t.com_history[1])],
            memory_prev: Pose { q: t.memory_prev },
        })
    }
}

/// The bit of [`SearchRequest::round`] that marks a request asked ahead: the next frame's first
/// stage, sent while the stability agent judges the candidate of the frame before it, under the
/// task that frame's commit would give (docs/ALGORITHM.md item 11, "Asking ahead"). Its reply is used
/// only once that candidate is committed and the task is the one the coordinator then has;
/// otherwise it is read and thrown away.
pub const AHEAD: u32 = 1 << 31;

/// Coordinator → one swarm: run one round of search in this context.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct SearchRequest {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// Round within the frame; with [`AHEAD`] set, the first stage of the next frame asked ahead
    /// (the rest of the bits tell one such request from another), which a swarm answers as it
    /// would round 0.
    pub round: u32,
    /// Which swarm ([`JointId::index`](crate::model::joint::JointId::index)).
    pub joint: u8,
    /// Padding, zero.
    pub reserved: [u8; 3],
    /// The current candidate in search coordinates: the other swarms' bests so far (GAIT.md's
    /// bottom-to-top flow).
    pub context: [[f64; 2]; 6],
}

/// Coordinator → stability agent: the candidate posture of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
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
    /// A number the coordinator gives this proposal alone; its verdict carries it back.
    pub nonce: u64,
    /// [`digest`] of the frame task this proposal belongs to and of `coords`: the stability
    /// agent judges only a proposal whose digest it computes itself from the task it holds, and
    /// echoes it, so a verdict answers exactly the posture and the task it was asked about.
    pub digest: u64,
}

/// FNV-1a (64-bit) of a frame task's bytes and a candidate's: what a verdict is bound to.
pub fn digest(task: &FrameTask, coords: &[[f64; 2]; 6]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in task.as_bytes().iter().chain(coords.as_bytes()) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Coordinator → one controller: the frame being searched and the swarms' candidate for it; answer
/// with a [`Command`](crate::protocol::Command). The request carries the whole task, so a controller keeps no state between
/// requests (a restarted controller answers as the one it replaces).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct CommandRequest {
    /// The frame's task, its memory particles being the committed pose.
    pub task: FrameTask,
    /// The controller's index in the configuration's `[[controller]]` list.
    pub controller: u8,
    /// The joints it claims ([`JointMask`](crate::model::joint::JointMask)).
    pub claims: u8,
    /// The joints searched in this frame ([`JointMask`](crate::model::joint::JointMask)); the others follow by closure.
    pub active: u8,
    /// Padding, zero.
    pub reserved: [u8; 5],
    /// The swarms' candidate for this frame, in search coordinates.
    pub context: [[f64; 2]; 6],
}
