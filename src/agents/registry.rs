//! The built-in agents: which kind runs where under a configuration, and how to build one. Both
//! runtimes build their agents here, so one process and many run the same state machines.

use std::sync::Arc;

use crate::agents::classical::Classical;
use crate::agents::controller::ControllerAgent;
use crate::agents::stability::StabilityAgent;
use crate::agents::swarm::JointSwarm;
use crate::agents::{Addr, Agent};
use crate::config::{RunConfig, StabilityModel};
use crate::model::objective::ComRule;
use crate::search::team::Partner;

/// The program name of the built-in `classical` controller.
pub const CLASSICAL: &str = "iziman-classical";

/// The built-in agent kinds, one binary each under `agents/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AgentKind {
    /// A joint swarm (`iziman-swarm`).
    Swarm,
    /// The static stability agent (`iziman-stability`).
    Stability,
    /// The ZMP stability agent (`iziman-zmp`).
    Zmp,
    /// The hierarchy coordinator (`iziman-coordinator`).
    Coordinator,
    /// The classical kinematics controller (`iziman-classical`).
    Classical,
}

impl AgentKind {
    /// The built-in kind that runs at `at` under `cfg`; `None` for a controller whose program is
    /// not a built-in one.
    pub fn at(cfg: &RunConfig, at: Addr) -> Option<AgentKind> {
        match at {
            Addr::Swarm(_) => Some(AgentKind::Swarm),
            Addr::Stability => Some(match cfg.stability.model {
                StabilityModel::Static => AgentKind::Stability,
                StabilityModel::Zmp | StabilityModel::Planned => AgentKind::Zmp,
            }),
            Addr::Controller(i) => is_builtin_controller(cfg, i as usize).then_some(AgentKind::Classical),
        }
    }
}

/// True when controller `i`'s program is the built-in `classical` one.
pub fn is_builtin_controller(cfg: &RunConfig, i: usize) -> bool {
    let Some(spec) = cfg.controllers.get(i) else { return false };
    std::path::Path::new(&spec.command[0]).file_name().and_then(|n| n.to_str()) == Some(CLASSICAL)
}

/// The built-in agent of this kind at `at`, or `None` when that kind does not run there (the
/// coordinator is not an [`Agent`]: it drives them). A swarm shares its batches with `team` when
/// it searches alone in its stage (`JointSwarm::with_team`); the other kinds ignore it.
pub fn build(kind: AgentKind, cfg: &RunConfig, at: Addr, team: Option<Arc<dyn Partner>>) -> Option<Box<dyn Agent>> {
    let model = cfg.model();
    match (kind, at) {
        (AgentKind::Swarm, Addr::Swarm(j)) => {
            Some(Box::new(JointSwarm::new(j, model, cfg.swarm, cfg.seed).with_team(team)))
        }
        (AgentKind::Stability, Addr::Stability) => Some(Box::new(StabilityAgent::new(model))),
        (AgentKind::Zmp, Addr::Stability) => {
            // The ZMP agent judges frame by frame, or against the plan under the planned rule.
            let rule = match cfg.stability.rule() {
                r @ ComRule::Planned { .. } => r,
                _ => ComRule::Zmp { gravity: cfg.stability.gravity_m_s2 },
            };
            Some(Box::new(StabilityAgent::with_rule(model, rule)))
        }
        (AgentKind::Classical, Addr::Controller(i)) => {
            let spec = cfg.controllers.get(i as usize)?;
            Some(Box::new(ControllerAgent::new(spec.name.clone(), Classical::new(model))))
        }
        _ => None,
    }
}

/// The stability agent of a configuration: the rule of its `[stability] model`.
pub fn stability_agent(cfg: &RunConfig) -> StabilityAgent {
    StabilityAgent::with_rule(cfg.model(), cfg.stability.rule())
}

/// The built-in agent that runs at `at` under `cfg`, if there is one.
pub fn builtin(cfg: &RunConfig, at: Addr) -> Option<Box<dyn Agent>> {
    build(AgentKind::at(cfg, at)?, cfg, at, None)
}

/// Why a configuration cannot run in one process.
#[derive(Debug, thiserror::Error)]
#[error(
    "invalid controller[{index}].command {program:?}: only built-in controllers ({CLASSICAL}) run in one process; drop --in-process to run it as its own process"
)]
pub struct NotInProcess {
    /// The controller's index.
    pub index: usize,
    /// Its program.
    pub program: String,
}

/// The built-in controller agents of every `[[controller]]`, or which one is not built in.
pub fn builtin_controllers(cfg: &RunConfig) -> Result<Vec<Box<dyn Agent>>, NotInProcess> {
    (0..cfg.controllers.len())
        .map(|i| {
            builtin(cfg, Addr::Controller(i as u8))
                .ok_or_else(|| NotInProcess { index: i, program: cfg.controllers[i].command[0].clone() })
        })
        .collect()
}
