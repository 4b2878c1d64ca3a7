//! Fault injection: a stability agent that vetoes every `--every N`-th proposal it would have
//! accepted (reason `outside_polygon`), so a run has vetoes to inspect. Used by
//! `tests/it/inspect.rs::inspect_reports_injected_vetoes_and_a_restart`.

use clap::Parser;
use iziman::model::gait::VetoReason;
use iziman::protocol::Msg;
use iziman::runtime::fault::serve_tampered;
use iziman::runtime::host::AgentArgs;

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
    let mut accepted = 0u64;
    serve_tampered(&args.agent, false, |ports, _, reply| {
        let Some(mut reply) = reply else { return };
        if let Msg::Verdict(v) = &mut reply
            && v.accepted()
        {
            accepted += 1;
            if accepted.is_multiple_of(args.every.max(1)) {
                v.reason = VetoReason::OutsidePolygon as u8;
            }
        }
        let _ = ports.reply(&reply);
    })
}
