//! Fault injection: a controller that misbehaves in one way, chosen by `--fault`. Every mode is
//! exercised by `tests/it/controllers.rs::bad_controllers_never_commit_an_unstable_frame`:
//! - `nan`, `inf`: commands non-finite values for the joints it claims;
//! - `foreign`: commands every joint, also those it does not claim;
//! - `malformed`: sends a sample of an unknown kind, then a command with a garbled joint mask,
//!   signed as another controller;
//! - `wrong-type`: sends a verdict that accepts everything (only the stability agent's count),
//!   then a valid command;
//! - `flood`: sends thousands of messages per request (verdicts, then control messages), then
//!   its command;
//! - `flood-after`: answers each request, then sends thousands of messages at once; the
//!   coordinator's queue keeps the newest, so a coordinator that reads late finds its answer
//!   pushed out by the flood, and one that reads early finds the flood at the next request;
//! - `silent`: never answers;
//! - `crash`: aborts at its third request;
//! - `unstable`: commands moves far beyond the joint speed limit, which the stability agent
//!   vetoes.

use clap::Parser;
use iziman::protocol::{Command, Control, ControlKind, Msg};
use iziman::runtime::fault::forged_acceptance;
use iziman::runtime::host::{AgentArgs, AgentPorts, init_agent_tracing, slot_name};

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Fault {
    Nan,
    Inf,
    Foreign,
    Malformed,
    WrongType,
    Flood,
    FloodAfter,
    Silent,
    Crash,
    Unstable,
}

#[derive(Debug, Parser)]
struct Args {
    /// How to misbehave.
    #[arg(long, value_enum)]
    fault: Fault,
    #[command(flatten)]
    agent: AgentArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let _trace = init_agent_tracing(&args.agent, &slot_name(args.agent.slot));
    let mut ports = AgentPorts::open(&args.agent.prefix, args.agent.slot).expect("ports");
    let mut requests = 0u32;
    while let Ok(Some(batch)) = ports.next_batch() {
        for msg in batch {
            let Msg::Request(r) = msg else { continue };
            requests += 1;
            let good = Command {
                frame: r.task.frame,
                attempt: r.task.attempt,
                controller: r.controller,
                mask: r.claims,
                reserved: [0; 6],
                coords: r.context,
            };
            let verdict = forged_acceptance(r.task.frame, r.task.attempt);
            let _ = match args.fault {
                Fault::Nan => ports.reply(&Msg::Command(Command { coords: [[f64::NAN; 2]; 6], ..good })),
                Fault::Inf => ports.reply(&Msg::Command(Command { coords: [[f64::INFINITY, 0.0]; 6], ..good })),
                Fault::Foreign => ports.reply(&Msg::Command(Command { mask: 0b11_1111, ..good })),
                Fault::Malformed => {
                    let _ = ports.send_unknown_kind();
                    ports.reply(&Msg::Command(Command { mask: 0xC0 | r.claims, controller: r.controller ^ 1, ..good }))
                }
                Fault::WrongType => {
                    let _ = ports.reply(&Msg::Verdict(verdict));
                    ports.reply(&Msg::Command(good))
                }
                Fault::Flood => {
                    flood(&mut ports, &Msg::Verdict(verdict));
                    ports.reply(&Msg::Command(good))
                }
                Fault::FloodAfter => {
                    let sent = ports.reply(&Msg::Command(good));
                    flood(&mut ports, &Msg::Verdict(verdict));
                    sent
                }
                Fault::Silent => Ok(()),
                Fault::Crash if requests >= 3 => std::process::abort(),
                Fault::Crash => ports.reply(&Msg::Command(good)),
                Fault::Unstable => {
                    let mut coords = r.context;
                    for c in coords.iter_mut() {
                        c[0] += 1.0;
                    }
                    ports.reply(&Msg::Command(Command { coords, ..good }))
                }
            };
        }
    }
    std::process::ExitCode::SUCCESS
}

/// Sends 3,000 messages outside the protocol. Control messages count toward the flood limit as
/// much as any other: the last 2,000 are only control messages (a restart of the stability
/// agent, which only the coordinator may ask for).
fn flood(ports: &mut AgentPorts, verdict: &Msg) {
    for i in 0..3000 {
        let _ = if i < 1000 {
            ports.reply(verdict)
        } else {
            ports.reply(&Msg::Control(Control::new(ControlKind::Restart, 6, 0)))
        };
    }
}
