//! The agents of the IZIMAN architecture as state machines over [`Msg`]: they react to one
//! message at a time and return their answer, and know nothing of processes or transports. The
//! in-process runtime calls them directly; the multi-process hosts put the same state machines
//! behind the transport.

pub mod classical;
pub mod controller;
pub mod coordinator;
pub mod registry;
pub mod stability;
pub mod swarm;

use crate::model::joint::JointId;
use crate::protocol::{Malformed, Msg};

/// Where a message goes (or comes from), seen from the coordinator that routes them all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Addr {
    /// One of the six joint swarms.
    Swarm(JointId),
    /// The stability agent (the COM particle P*.0).
    Stability,
    /// The `[[controller]]` of this index.
    Controller(u8),
}

impl Addr {
    /// Every agent the coordinator talks to: the six swarms, then the stability agent.
    pub fn all() -> [Addr; 7] {
        let j = JointId::ALL;
        [
            Addr::Swarm(j[0]),
            Addr::Swarm(j[1]),
            Addr::Swarm(j[2]),
            Addr::Swarm(j[3]),
            Addr::Swarm(j[4]),
            Addr::Swarm(j[5]),
            Addr::Stability,
        ]
    }

    /// The agent's index among those the coordinator talks to: 0 to 5 the swarms, 6 the
    /// stability agent, 7 and up the controllers (what a bus indexes its ports or queues by).
    pub fn index(self) -> usize {
        match self {
            Addr::Swarm(j) => j.index(),
            Addr::Stability => 6,
            Addr::Controller(i) => 7 + i as usize,
        }
    }

    /// Name of the agent, e.g. `swarm-l_knee` or `stability`.
    pub fn name(self) -> String {
        match self {
            Addr::Swarm(j) => format!("swarm-{}", j.name()),
            Addr::Stability => "stability".to_string(),
            Addr::Controller(i) => format!("controller-{i}"),
        }
    }
}

/// An agent refused a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AgentError {
    /// A field did not decode.
    #[error(transparent)]
    Malformed(#[from] Malformed),
    /// The message is not one this agent takes, or not now.
    #[error("{agent} cannot take {what}")]
    Unexpected {
        /// The agent.
        agent: String,
        /// What it was sent.
        what: String,
    },
}

/// An agent: one message in, at most one message out.
pub trait Agent {
    /// Handles one message; `Ok(Some(reply))` when it answers.
    fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError>;
}
