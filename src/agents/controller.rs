//! Controller agents: the [`Controller`] trait a controller implements, and [`ControllerAgent`],
//! which turns one into an [`Agent`] answering each [`CommandRequest`](crate::protocol::CommandRequest) with a [`Command`]. The
//! request carries the whole task, so a controller needs no state between frames (the trait takes
//! `&mut self` so one may keep caches or statistics; a restarted controller starts without them).

use crate::agents::{Agent, AgentError};
use crate::model::coords::Coords;
use crate::model::joint::{JointId, JointMask};
use crate::model::objective::Task;
use crate::protocol::{Command, Msg};

/// What a controller is asked for one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// The frame's task; its memory particles are the committed pose.
    pub task: Task,
    /// The attempt at this frame (0, then more after vetoes).
    pub attempt: u32,
    /// The joints this controller claims.
    pub claims: JointMask,
    /// The joints searched in this frame; commands for the others are ignored (they follow by
    /// closure).
    pub active: JointMask,
    /// The swarms' candidate for this frame.
    pub swarm: Coords,
}

/// A controller's answer: a value for some joints, in search coordinates (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Commands {
    mask: JointMask,
    coords: Coords,
}

impl Commands {
    /// Commands nothing.
    pub fn none() -> Self {
        Self::default()
    }

    /// Commands `value` for joint `j`.
    pub fn set(&mut self, j: JointId, value: [f64; 2]) -> &mut Self {
        self.mask = self.mask.with(j);
        self.coords[j.index()] = value;
        self
    }

    /// Commands every joint of `mask` to its value in `c`.
    pub fn from_coords(mask: JointMask, c: &Coords) -> Self {
        let mut out = Self::none();
        for j in mask.joints() {
            out.set(j, c[j.index()]);
        }
        out
    }

    /// The joints commanded.
    pub fn mask(&self) -> JointMask {
        self.mask
    }
}

/// A controller agent's behaviour.
pub trait Controller {
    /// The commands for one frame.
    fn command(&mut self, req: &Request) -> Result<Commands, AgentError>;
}

/// A [`Controller`] as an [`Agent`]: it answers each [`CommandRequest`](crate::protocol::CommandRequest) with a [`Command`].
#[derive(Debug, Clone)]
pub struct ControllerAgent<C> {
    name: String,
    inner: C,
}

impl<C: Controller> ControllerAgent<C> {
    /// Wraps `inner`; `name` names it in errors.
    pub fn new(name: impl Into<String>, inner: C) -> Self {
        Self { name: name.into(), inner }
    }
}

impl<C: Controller> Agent for ControllerAgent<C> {
    fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
        match msg {
            Msg::Request(r) => {
                let req = Request {
                    task: Task::try_from(&r.task)?,
                    attempt: r.task.attempt,
                    claims: JointMask(r.claims),
                    active: JointMask(r.active),
                    swarm: r.context,
                };
                let c = self.inner.command(&req)?;
                Ok(Some(Msg::Command(Command {
                    frame: r.task.frame,
                    attempt: r.task.attempt,
                    controller: r.controller,
                    mask: c.mask.0,
                    reserved: [0; 6],
                    coords: c.coords,
                })))
            }
            Msg::Task(_) => Ok(None),
            other => Err(AgentError::Unexpected { agent: self.name.clone(), what: format!("{other:?}") }),
        }
    }
}
