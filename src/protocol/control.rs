//! Launcher ↔ coordinator ↔ agents: lifecycle, supervision and the journal of committed frames.
//! Field order is part of the protocol.

use serde::{Deserialize, Serialize};
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

use crate::model::gait::VetoReason;
use crate::model::walk::FrameStats;
use crate::protocol::decode::Malformed;
use crate::protocol::to_agent::FrameTask;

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
    /// Coordinator → launcher: the walk failed (`code`, see `agents::coordinator::WalkError::code`).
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, IntoBytes, FromBytes, KnownLayout, Immutable)]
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
    pub vetoes: [u32; VetoReason::ALL.len()],
    /// PSO iterations in this frame.
    pub iterations: u64,
    /// Objective evaluations in this frame.
    pub evaluations: u64,
    /// Search rounds in this frame.
    pub rounds: u64,
}

impl Record {
    /// The frame's counters.
    pub fn stats(&self) -> FrameStats {
        FrameStats {
            vetoes: self.vetoes,
            iterations: self.iterations,
            evaluations: self.evaluations,
            rounds: self.rounds,
        }
    }
}
