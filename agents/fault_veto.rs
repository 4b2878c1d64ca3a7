//! Fault injection: a stability agent that vetoes every `--every N`-th proposal it would have
//! accepted (reason `outside_polygon`), so a run has vetoes to inspect; with `--accept-all`, one
//! that accepts every posture, whatever it breaks. Used by
//! `tests/it/inspect.rs::inspect_reports_injected_vetoes_and_a_restart` and
//! `tests/it/controllers.rs::an_agent_that_accepts_everything_commits_nothing_unsafe`.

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
    #[arg(long, default_value_t = 0)]
    every: u64,
    /// Accept every proposal instead.
    #[arg(long)]
    accept_all: bool,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let mut accepted = 0u64;
    serve_tampered(&args.agent, false, |ports, _, reply| {
        let Some(mut reply) = reply else { return };
        if let Msg::Verdict(v) = &mut reply
            && args.accept_all
        {
            v.reason = 0;
        } else if let Msg::Verdict(v) = &mut reply
            && v.accepted()
            && args.every > 0
        {
            accepted += 1;
            if accepted.is_multiple_of(args.every) {
                v.reason = VetoReason::OutsidePolygon as u8;
            }
        }
        let _ = ports.reply(&reply);
    })
}
