//! Fault injection: a stability agent that vetoes every `--every N`-th proposal it would have
//! accepted (reason `outside_polygon`), so a run has vetoes to inspect; with `--accept-all`, one
//! that accepts every posture, whatever it breaks; with `--twice`, one that sends every verdict
//! twice; with `--late`, one that answers each proposal with its verdict on the one before; with
//! `--wrong-candidate`, one that answers each proposal under the next candidate's number. Used by
//! `tests/it/inspect.rs::inspect_reports_injected_vetoes_and_a_restart`,
//! `tests/it/controllers.rs::an_agent_that_accepts_everything_commits_nothing_unsafe` and
//! `tests/it/controllers.rs::a_verdict_answers_its_own_proposal_only`.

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
    /// Send every verdict twice.
    #[arg(long)]
    twice: bool,
    /// Answer each proposal with the verdict on the previous one.
    #[arg(long)]
    late: bool,
    /// Answer under the next candidate's number.
    #[arg(long)]
    wrong_candidate: bool,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let mut accepted = 0u64;
    let mut held: Option<Msg> = None;
    serve_tampered(&args.agent, false, |ports, _, reply| {
        let Some(mut reply) = reply else { return };
        if let Msg::Verdict(v) = &mut reply {
            if args.accept_all {
                v.reason = 0;
            } else if v.accepted() && args.every > 0 {
                accepted += 1;
                if accepted.is_multiple_of(args.every) {
                    v.reason = VetoReason::OutsidePolygon as u8;
                }
            }
            if args.wrong_candidate {
                v.candidate += 1;
            }
            if args.late {
                if let Some(previous) = held.replace(reply) {
                    let _ = ports.reply(&previous);
                }
                return;
            }
        }
        let _ = ports.reply(&reply);
        if args.twice {
            let _ = ports.reply(&reply);
        }
    })
}
