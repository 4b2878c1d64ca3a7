//! Fault injection: a stability agent that vetoes every `--every N`-th proposal it would have
//! accepted (reason `outside_polygon`), so a run has vetoes to inspect. Used by
//! `tests/it/inspect.rs::inspect_reports_injected_vetoes_and_a_restart`.

use clap::Parser;
use iziman::host::{AgentArgs, AgentPorts, build_agent};
use iziman::protocol::{Msg, VetoReason};

#[derive(Debug, Parser)]
struct Args {
    #[command(flatten)]
    agent: AgentArgs,
    /// Veto every N-th accepted proposal.
    #[arg(long)]
    every: u64,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let _trace = iziman::host::init_agent_tracing(&args.agent, &iziman::host::slot_name(args.agent.slot));
    let mut agent = build_agent(&args.agent).expect("agent");
    let mut ports = AgentPorts::open(&args.agent.prefix, args.agent.slot).expect("ports");
    let mut accepted = 0u64;
    while let Ok(Some(batch)) = ports.next_batch() {
        for msg in batch {
            if let Ok(Some(mut reply)) = agent.handle(&msg) {
                if let Msg::Verdict(v) = &mut reply
                    && v.accepted()
                {
                    accepted += 1;
                    if accepted.is_multiple_of(args.every.max(1)) {
                        v.reason = VetoReason::OutsidePolygon as u8;
                    }
                }
                let _ = ports.reply(&reply);
            }
        }
    }
    std::process::ExitCode::SUCCESS
}
