//! The hierarchy coordinator: it owns the walking cycle of Fig. 4(a) and routes every message.
//!
//! Per frame: post the [`FrameTask`](crate::protocol::FrameTask) to the swarms it asks and the stability agent; for each exchange round, ask the active swarms in
//! hierarchy order (root leg ankle → knee, swinging leg knee → hip) to search in the context of
//! the bests so far, each reply updating the context; hand the assembled posture to the stability
//! agent; on acceptance commit it (memory particles move), on a veto search the frame again, and
//! after `max_retries` vetoes hold the committed posture. Phases follow one another: shift the COM
//! over the next support sole (double support), swing the other foot to its landing point (single
//! support), change the support leg and transfer the swing swarms' dynamics to the other leg.
//!
//! The coordinator talks to the agents only through a [`Bus`], so the same code drives agents
//! in this process or in others.

mod ahead;
mod bus;
mod controllers;
mod cycle;
mod journal;
mod search;
mod state;

pub use bus::{Bus, BusError, WalkError};
pub use journal::{JournalError, walk_from_journal};
pub use state::Coordinator;
