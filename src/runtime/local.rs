//! Running the agents in this process: a [`Bus`] that hands each message straight to the agent's
//! state machine and queues its answer for the coordinator. The same agents, in the same order,
//! with the same streams, as the multi-process runtime, hence the same bytes.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use crate::agents::coordinator::{Bus, BusError, Coordinator, WalkError};
use crate::agents::registry::{self, builtin_controllers};
use crate::agents::swarm::JointSwarm;
use crate::agents::{Addr, Agent, AgentError};
use crate::config::{Placement, RunConfig};
use crate::model::joint::JointId;
use crate::model::walk::{FrameRecord, Walk};
use crate::protocol::{Msg, Record};
use crate::runtime::helper::{Helper, SharedAgent};
use crate::runtime::progress::Progress;
use crate::runtime::signals;
use crate::runtime::team::Team;
use crate::search::team::Partner;

/// The six swarms, the stability agent and the controllers, called directly; with a second
/// thread ([`Helper`], under `launch.pin` "legs" or "none", or "auto" for large searches), the
/// second swarm asked in a stage searches on it while this thread runs the first.
pub struct LocalBus {
    swarms: Vec<Arc<Mutex<JointSwarm>>>,
    stability: Box<dyn Agent>,
    controllers: Vec<Box<dyn Agent>>,
    inbox: Vec<VecDeque<Msg>>,
    progress: Option<Progress>,
    frames: usize,
    helper: Option<Helper>,
    /// The swarm whose request the helper holds.
    out: Option<usize>,
    /// Searches sent and not yet run: they run on this thread when an answer is awaited.
    deferred: VecDeque<(usize, Msg)>,
    /// A failure of a deferred search, reported by the next call.
    failed: Option<BusError>,
}

impl std::fmt::Debug for LocalBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "LocalBus {{ controllers: {}, frames: {}, threads: {} }}",
            self.controllers.len(),
            self.frames,
            1 + self.helper.is_some() as usize
        )
    }
}

impl LocalBus {
    /// The built-in agents of a run, with these controller agents (one per `[[controller]]`),
    /// on as many threads as the run's placement gives on this machine.
    pub fn new(cfg: &RunConfig, controllers: Vec<Box<dyn Agent>>) -> Self {
        let model = cfg.model();
        let two = cfg.placement(usable_cores(), false) != Placement::OneCore;
        // A swarm searching alone in its stage shares its scoring with a second thread.
        let team = if two { Team::start().map(Arc::new) } else { None };
        Self {
            swarms: JointId::ALL
                .iter()
                .map(|&j| {
                    let partner = team.clone().map(|t| t as Arc<dyn Partner>);
                    let swarm = JointSwarm::new(j, model.clone(), cfg.swarm, cfg.seed).with_team(partner);
                    Arc::new(Mutex::new(swarm))
                })
                .collect(),
            stability: Box::new(registry::stability_agent(cfg)),
            inbox: (0..7 + controllers.len()).map(|_| VecDeque::new()).collect(),
            controllers,
            progress: None,
            frames: 0,
            helper: team.map(Helper::new),
            out: None,
            deferred: VecDeque::new(),
            failed: None,
        }
    }

    fn deliver(&mut self, to: usize, r: Result<Option<Msg>, AgentError>) {
        match r {
            Ok(Some(reply)) => self.inbox[to].push_back(reply),
            Ok(None) => {}
            Err(e) => {
                let agent = Addr::Swarm(JointId::ALL[to]).name();
                self.failed.get_or_insert(BusError::Agent { agent, message: e.to_string() });
            }
        }
    }

    /// Runs every deferred search here (while the helper runs its own), then collects the
    /// helper's: afterwards every message sent has been handled, in the order sent to each agent.
    fn settle(&mut self) -> Result<(), BusError> {
        while let Some((i, msg)) = self.deferred.pop_front() {
            let r = self.swarms[i].lock().unwrap_or_else(|e| e.into_inner()).handle(&msg);
            self.deliver(i, r);
        }
        if let (Some(h), Some(i)) = (self.helper.as_mut(), self.out.take()) {
            let r = h.take();
            self.deliver(i, r);
        }
        match self.failed.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// The cores this process may run on.
pub fn usable_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl Bus for LocalBus {
    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        if let (Addr::Swarm(j), Msg::Search(_)) = (to, msg) {
            // The first search of a stage waits for its answer to be asked for; a second one
            // goes to the helper at once.
            let i = j.index();
            if self.out == Some(i) {
                // The helper still runs this swarm's last request: its answer comes first.
                self.settle()?;
            }
            match self.helper.as_mut() {
                Some(h) if !self.deferred.is_empty() && !h.busy() && self.deferred.iter().all(|(k, _)| *k != i) => {
                    let agent: SharedAgent = self.swarms[i].clone();
                    h.give(agent, *msg);
                    self.out = Some(i);
                }
                _ => self.deferred.push_back((i, *msg)),
            }
            return Ok(());
        }
        self.settle()?;
        let r = match to {
            Addr::Swarm(j) => self.swarms[j.index()].lock().unwrap_or_else(|e| e.into_inner()).handle(msg),
            Addr::Stability => self.stability.handle(msg),
            Addr::Controller(i) => match self.controllers.get_mut(i as usize) {
                Some(c) => c.handle(msg),
                None => return Err(BusError::Unavailable(to)),
            },
        };
        match r {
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
        self.settle()?;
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
