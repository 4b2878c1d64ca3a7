//! Running the agents in this process: a [`Bus`] that hands each message straight to the agent's
//! state machine and queues its answer for the coordinator. The same agents, in the same order,
//! with the same streams, as the multi-process runtime, hence the same bytes.

use std::collections::VecDeque;

use crate::agents::coordinator::{Bus, BusError, Coordinator, Walk, WalkError};
use crate::agents::stability::StabilityAgent;
use crate::agents::swarm::JointSwarm;
use crate::agents::{Addr, Agent};
use crate::config::RunConfig;
use crate::gait::Model;
use crate::kinematics::JointId;
use crate::protocol::Msg;

/// The six swarms and the stability agent, called directly.
#[derive(Debug)]
pub struct LocalBus {
    swarms: Vec<JointSwarm>,
    stability: StabilityAgent,
    inbox: [VecDeque<Msg>; 7],
    progress: Option<crate::progress::Progress>,
    frames: usize,
}

fn slot(a: Addr) -> usize {
    match a {
        Addr::Swarm(j) => j.index(),
        Addr::Stability => 6,
    }
}

impl LocalBus {
    /// The built-in agents of a run.
    pub fn new(cfg: &RunConfig) -> Self {
        let model = Model::new(cfg);
        Self {
            swarms: JointId::ALL.iter().map(|&j| JointSwarm::new(j, model.clone(), cfg.swarm, cfg.seed)).collect(),
            stability: StabilityAgent::new(model),
            inbox: Default::default(),
            progress: None,
            frames: 0,
        }
    }
}

impl Bus for LocalBus {
    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        let agent: &mut dyn Agent = match to {
            Addr::Swarm(j) => &mut self.swarms[j.index()],
            Addr::Stability => &mut self.stability,
        };
        match agent.handle(msg) {
            Ok(Some(reply)) => {
                self.inbox[slot(to)].push_back(reply);
                Ok(())
            }
            Ok(None) => Ok(()),
            Err(e) => Err(BusError::Agent { agent: to.name(), message: e.to_string() }),
        }
    }

    fn record(&mut self, record: &crate::protocol::Record) -> Result<(), BusError> {
        self.frames += 1;
        if let Some(p) = &mut self.progress {
            p.frame(record.task.step, self.frames);
        }
        Ok(())
    }

    fn recv(&mut self, from: Addr, accept: &dyn Fn(&Msg) -> bool) -> Result<Msg, BusError> {
        while let Some(m) = self.inbox[slot(from)].pop_front() {
            if accept(&m) {
                return Ok(m);
            }
            tracing::warn!(agent = from.name(), "message outside the protocol dropped");
        }
        Err(BusError::Agent { agent: from.name(), message: "no answer".into() })
    }
}

/// Runs a whole walk with every agent in this process.
pub fn run_in_process(cfg: &RunConfig) -> Result<Walk, WalkError> {
    run_in_process_with(cfg, None)
}

/// Runs a whole walk in this process, reporting every committed frame to `progress`.
pub fn run_in_process_with(cfg: &RunConfig, progress: Option<crate::progress::Progress>) -> Result<Walk, WalkError> {
    let mut bus = LocalBus::new(cfg);
    bus.progress = progress;
    let mut coordinator = Coordinator::new(Model::new(cfg), cfg.swarm);
    let walk = coordinator.run(&mut bus);
    if let Some(p) = &bus.progress {
        p.finish();
    }
    walk
}
