//! Agent → coordinator: the answers of the swarms, the stability agent and the controllers.
//! Field order is part of the protocol.

use serde::{Deserialize, Serialize};
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Swarm → coordinator: the swarm's best after a round.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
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

/// Stability agent → coordinator: accept or veto, with the COM it recomputed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct Verdict {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// The proposal's candidate number.
    pub candidate: u32,
    /// 0 when accepted, else a [`VetoReason`](crate::model::gait::VetoReason) byte (the first found).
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
    /// The proposal's nonce, echoed.
    pub nonce: u64,
    /// The digest the stability agent computed from its task and the proposal's coordinates.
    pub digest: u64,
}

impl Verdict {
    /// True when the posture may be committed.
    pub fn accepted(&self) -> bool {
        self.reason == 0
    }
}

/// Controller → coordinator: the search coordinates this controller commands for some joints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
#[repr(C)]
pub struct Command {
    /// Frame.
    pub frame: u32,
    /// Attempt.
    pub attempt: u32,
    /// The controller's index (as in its request).
    pub controller: u8,
    /// The joints commanded ([`JointMask`](crate::model::joint::JointMask)); entries of other joints are ignored.
    pub mask: u8,
    /// Padding, zero.
    pub reserved: [u8; 6],
    /// Commanded search coordinates per joint ([`crate::model::coords::Coords`]), rad.
    pub coords: [[f64; 2]; 6],
}
