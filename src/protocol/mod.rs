//! The messages agents exchange: fixed-size, `#[repr(C)]`, `Copy`, heap-free, so the transport
//! can place them in shared memory as they are. This is the one place that defines them.
//!
//! Direction is in each type's name or doc: the coordinator talks to the swarms
//! ([`FrameTask`], [`SearchRequest`]; a task carries the committed pose, so the memory particles
//! move with the next one) and to the stability agent ([`FrameTask`],
//! [`Proposal`]); the swarms and the stability agent answer only the coordinator
//! ([`SearchReply`], [`Verdict`]). [`Control`] and [`Record`] run between the launcher, the
//! coordinator and the agents: lifecycle, supervision and the journal of committed frames.
//!
//! One file per direction: `to_agent` (coordinator → agent), `from_agent` (agent →
//! coordinator), `control` (launcher ↔ coordinator ↔ agents); `decode` turns the bytes that carry
//! enumerations back into them. Field order is part of the protocol. Every message derives
//! `zerocopy`'s `IntoBytes` and `FromBytes`, which prove at compile time that it has no padding
//! and that any bytes are a valid value: the transport copies them into shared memory as they are,
//! and a garbled byte is caught by the decoders, never undefined behaviour.

use serde::{Deserialize, Serialize};

mod control;
mod decode;
mod from_agent;
mod to_agent;

pub use control::{Control, ControlKind, Record};
pub use decode::{
    Malformed, decode_goal, decode_joint, decode_phase, decode_reason, decode_side, decode_support, support_byte,
};
pub use from_agent::{Command, SearchReply, Verdict};
pub use to_agent::{AHEAD, CommandRequest, FrameTask, Proposal, SearchRequest, digest};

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
    /// See [`Control`].
    Control(Control),
    /// See [`Record`].
    Record(Record),
    /// See [`CommandRequest`].
    Request(CommandRequest),
    /// See [`Command`].
    Command(Command),
}

impl Msg {
    /// What kind of message this is, for errors and traces (e.g. `a verdict`).
    pub fn kind_name(&self) -> &'static str {
        match self {
            Msg::Task(_) => "a frame task",
            Msg::Search(_) => "a search request",
            Msg::Reply(_) => "a search reply",
            Msg::Proposal(_) => "a proposal",
            Msg::Verdict(_) => "a verdict",
            Msg::Control(_) => "a control message",
            Msg::Record(_) => "a record",
            Msg::Request(_) => "a command request",
            Msg::Command(_) => "a command",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_plain_fixed_size_data() {
        fn assert_copy<T: Copy + 'static>() {}
        assert_copy::<FrameTask>();
        assert_copy::<Verdict>();
        assert_eq!(std::mem::size_of::<FrameTask>(), 16 + 9 * 8 + 24 * 8 + 6 * 8 + 12 * 8);
        assert_eq!(std::mem::size_of::<SearchRequest>(), 16 + 12 * 8);
    }
}
