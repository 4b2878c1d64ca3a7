//! The `main` of every built-in agent binary under `agents/` (and of `iziman agent`): parse the
//! launcher's arguments, then serve the slot's agent, or run the coordinator.

use std::process::ExitCode;

use clap::Parser;

use crate::agents::registry::AgentKind;
use crate::runtime::host::{AgentArgs, HostError, build_agent, kind_of, run_with, serve_slot};
use crate::runtime::process_bus::coordinator_process;
use crate::runtime::transport::COORDINATOR;

/// `main` of the built-in agent binaries that the slot names (swarm, coordinator).
pub fn agent_main() -> ExitCode {
    run_agent_args(AgentArgs::parse())
}

/// `main` of the binary of one agent kind.
pub fn agent_main_as(kind: AgentKind) -> ExitCode {
    let mut args = AgentArgs::parse();
    args.kind.get_or_insert(kind);
    run_agent_args(args)
}

/// Runs the agent these arguments name (also `iziman agent …`).
pub fn run_agent_args(args: AgentArgs) -> ExitCode {
    run_with(&args, run_agent)
}

/// Runs the agent of `args`' slot, or the coordinator.
fn run_agent(args: &AgentArgs) -> Result<(), HostError> {
    let cfg = args.run_config()?;
    if kind_of(args, &cfg)? == AgentKind::Coordinator {
        if args.slot != COORDINATOR {
            return Err(HostError::Usage(format!("invalid --slot {}: the coordinator runs in slot 7", args.slot)));
        }
        return coordinator_process(&args.prefix, &cfg);
    }
    let mut agent = build_agent(args)?;
    serve_slot(args, agent.as_mut())
}
