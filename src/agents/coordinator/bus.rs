//! The coordinator's view of the transport ([`Bus`]) and how a walk fails ([`WalkError`]).

use crate::agents::Addr;
use crate::protocol::{Msg, Record};

/// A transport failure or a broken agent, as seen by the coordinator.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// An agent refused a message or failed.
    #[error("agent {agent} failed: {message}")]
    Agent {
        /// The agent's name.
        agent: String,
        /// What happened.
        message: String,
    },
    /// The agent missed its deadline or died and the supervisor replaced it: whatever it was
    /// doing must be asked again.
    #[error("agent {} was restarted", .0.name())]
    Restarted(Addr),
    /// A controller missed its deadline; the supervisor was asked to restart it, and the
    /// coordinator goes on without its command.
    #[error("agent {} missed its deadline", .0.name())]
    Silent(Addr),
    /// A controller is being restarted or was disabled: it is not asked.
    #[error("agent {} is not available", .0.name())]
    Unavailable(Addr),
    /// A controller sent far more messages than the protocol asks for; the supervisor was asked
    /// to restart it.
    #[error("agent {} floods the coordinator", .0.name())]
    Flooding(Addr),
    /// The supervisor gave up (restarts exhausted, or a stop was asked).
    #[error("{0}")]
    Aborted(String),
    /// The transport failed.
    #[error("transport: {0}")]
    Transport(String),
}

/// The coordinator's view of the transport. The coordinator routes every message: agents never
/// see each other, only this bus.
pub trait Bus {
    /// Delivers `msg` to `to`.
    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError>;
    /// Delivers `msg` to `to` without waking it: it reads the message before the next one that
    /// does wake it. For messages nobody waits on (tasks, commits), so they cost no wake-up.
    fn post(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        self.send(to, msg)
    }
    /// Whether the coordinator asks the next frame's first stage while the stability agent judges
    /// (`launch.ask_ahead`): worth it where they run at the same time, in other processes.
    fn asks_ahead(&self) -> bool {
        false
    }
    /// Waits for the next message from `from` that `accept` takes. Anything else `from` sends
    /// meanwhile is outside the protocol: the bus drops it and traces it, and never returns it.
    fn recv(&mut self, from: Addr, accept: &dyn Fn(&Msg) -> bool) -> Result<Msg, BusError>;
    /// Hands a committed frame to whoever keeps the journal (the launcher).
    fn record(&mut self, _record: &Record) -> Result<(), BusError> {
        Ok(())
    }
    /// The journal's record of frame `frame`, when this coordinator resumes a walk that a previous
    /// coordinator process started.
    fn journal(&mut self, _frame: u32) -> Result<Option<Record>, BusError> {
        Ok(None)
    }
}

/// Why a walk did not complete.
#[derive(Debug, thiserror::Error)]
pub enum WalkError {
    /// The transport or an agent failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// An agent answered out of turn or out of the hierarchy.
    #[error("protocol violation by {agent}: {message}")]
    Protocol {
        /// The agent.
        agent: String,
        /// What was wrong.
        message: String,
    },
    /// A phase did not finish within `gait.max_phase_frames`.
    #[error("the walk stalled: step {step} ({phase}) did not finish within {frames} frames; {diagnosis}")]
    Stalled {
        /// Step number.
        step: u32,
        /// Phase goal.
        phase: &'static str,
        /// Frames spent.
        frames: usize,
        /// What held it: the vetoes of the phase by reason, the joints at a limit in its last
        /// frame, the last frame's margin.
        diagnosis: String,
    },
    /// The journal of a resumed walk does not match what this coordinator computes.
    #[error("frame {frame}: the journal does not match the walk being resumed")]
    JournalMismatch {
        /// Frame.
        frame: u32,
    },
    /// Even holding the committed posture was vetoed.
    #[error("frame {frame}: the stability agent vetoed even the committed posture ({reason})")]
    NoStablePosture {
        /// Frame.
        frame: u32,
        /// Reason.
        reason: &'static str,
    },
    /// The dynamic rule's plan could not be made for this gait.
    #[error("the gait cannot be planned: {0}")]
    Unplannable(String),
}

impl WalkError {
    /// A stable number for each kind of failure, carried in `Control::code` across processes.
    pub fn code(&self) -> u64 {
        match self {
            WalkError::Bus(_) => 1,
            WalkError::Protocol { .. } => 2,
            WalkError::Stalled { .. } => 3,
            WalkError::JournalMismatch { .. } => 4,
            WalkError::NoStablePosture { .. } => 5,
            WalkError::Unplannable(_) => 6,
        }
    }
}
