//! Running the agents in this process: a [`Bus`] that hands each message straight to the agent's
//! state machine and queues its answer for the coordinator. The same agents, in the same order,
//! with the same streams, as the multi-process runtime, hence the same bytes.

use std::collections::VecDeque;

use crate::agents::coordinator::{Bus, BusError, Coordinator, WalkError};
use crate::agents::registry::{self, builtin_controllers};
use crate::agents::swarm::JointSwarm;
use crate::agents::{Addr, Agent};
use crate::config::RunConfig;
use crate::model::joint::JointId;
use crate::model::walk::{FrameRecord, Walk};
use crate::protocol::{Msg, Record};
use crate::runtime::progress::Progress;
use crate::runtime::signals;

/// The six swarms, the stability agent and the controllers, called directly.
pub struct LocalBus {
    swarms: Vec<JointSwarm>,
    stability: Box<dyn Agent>,
    controllers: Vec<Box<dyn Agent>>,
    inbox: Vec<VecDeque<Msg>>,
    progress: Option<Progress>,
    frames: usize,
}

impl std::fmt::Debug for LocalBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LocalBus {{ controllers: {}, frames: {} }}", self.controllers.len(), self.frames)
    }
}

impl LocalBus {
    /// The built-in agents of a run, with these controller agents (one per `[[controller]]`).
    pub fn new(cfg: &RunConfig, controllers: Vec<Box<dyn Agent>>) -> Self {
        let model = cfg.model();
        Self {
            swarms: JointId::ALL.iter().map(|&j| JointSwarm::new(j, model.clone(), cfg.swarm, cfg.seed)).collect(),
            stability: Box::new(registry::stability_agent(cfg)),
            inbox: (0..7 + controllers.len()).map(|_| VecDeque::new()).collect(),
            controllers,
            progress: None,
            frames: 0,
        }
    }
}

impl Bus for LocalBus {
    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        let agent: &mut dyn Agent = match to {
            Addr::Swarm(j) => &mut self.swarms[j.index()],
            Addr::Stability => self.stability.as_mut(),
            Addr::Controller(i) => match self.controllers.get_mut(i as usize) {
                Some(c) => c.as_mut(),
                None => return Err(BusError::Unavailable(to)),
            },
        };
        match agent.handle(msg) {
            Ok(Some(reply)) => {
                self.inbox[to.index()].push_back(reply);
                Ok(())
            }
            Ok(None) => Ok(()),
            Err(e) => Err(BusError::Agent { agent: to.name(), message: e.to_string() }),
        }
    }

    fn record(&mut self, record: &Record) -> Result<(), BusError> {
        if signals::interrupted() {
            return Err(BusError::Aborted("interrupted".into()));
        }
        self.frames += 1;
        if let Some(p) = &mut self.progress {
            p.frame(record.task.step, self.frames);
        }
        Ok(())
    }

    fn recv(&mut self, from: Addr, accept: &dyn Fn(&Msg) -> bool) -> Result<Msg, BusError> {
        while let Some(m) = self.inbox[from.index()].pop_front() {
            if accept(&m) {
                return Ok(m);
            }
            tracing::warn!(agent = from.name(), "message outside the protocol dropped");
        }
        match from {
            // A controller that does not answer is silent: the coordinator goes on without it.
            Addr::Controller(_) => Err(BusError::Silent(from)),
            _ => Err(BusError::Agent { agent: from.name(), message: "no answer".into() }),
        }
    }
}

/// Runs a whole walk with every agent in this process (built-in controllers only).
pub fn run_in_process(cfg: &RunConfig) -> Result<Walk, Unfinished> {
    run_in_process_with(cfg, None)
}

/// A walk in this process that did not complete: why, and the frames committed before.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct Unfinished {
    /// Why.
    pub error: WalkError,
    /// Every frame committed before.
    pub frames: Vec<FrameRecord>,
}

/// Runs a whole walk in this process, reporting every committed frame to `progress`. A SIGINT or
/// SIGTERM counted by `runtime::signals` stops it after the frame being committed.
pub fn run_in_process_with(cfg: &RunConfig, progress: Option<Progress>) -> Result<Walk, Unfinished> {
    let controllers = builtin_controllers(cfg).map_err(|e| Unfinished {
        error: WalkError::Bus(BusError::Agent { agent: "launcher".into(), message: e.to_string() }),
        frames: Vec::new(),
    })?;
    drive(cfg, controllers, progress)
}

/// Runs a whole walk in this process with these controller agents, one per `[[controller]]`.
pub fn run_with_controllers(
    cfg: &RunConfig,
    controllers: Vec<Box<dyn Agent>>,
    progress: Option<Progress>,
) -> Result<Walk, WalkError> {
    drive(cfg, controllers, progress).map_err(|u| u.error)
}

fn drive(cfg: &RunConfig, controllers: Vec<Box<dyn Agent>>, progress: Option<Progress>) -> Result<Walk, Unfinished> {
    let mut bus = LocalBus::new(cfg, controllers);
    bus.progress = progress;
    let mut coordinator =
        Coordinator::new(cfg.model(), cfg.swarm).with_controllers(cfg.controllers.clone(), cfg.arbitration);
    let walk = coordinator.run(&mut bus);
    if let Some(p) = &bus.progress {
        p.finish();
    }
    walk.map_err(|error| Unfinished { error, frames: coordinator.frames().to_vec() })
}
