//! Fault injection for the test agents under `agents/fault_*.rs`: a built-in agent served with a
//! hook between it and the wire, so each fault program states only its fault. Not for production
//! agents: nothing here is needed to write one.

use std::process::ExitCode;
use std::time::Duration;

use crate::protocol::{Msg, Verdict};
use crate::runtime::host::{AgentArgs, AgentPorts, build_agent, init_agent_tracing, slot_name};

/// Serves the built-in agent of `args` until `Stop` (or forever, with `ignore_stop`). For each
/// message received, `tamper` gets the ports, the message and the agent's reply, and sends what
/// it likes in its place.
pub fn serve_tampered(
    args: &AgentArgs,
    ignore_stop: bool,
    mut tamper: impl FnMut(&mut AgentPorts, &Msg, Option<Msg>),
) -> ExitCode {
    let _trace = init_agent_tracing(args, &slot_name(args.slot));
    let (mut agent, mut ports) = match build_agent(args).map(|a| (a, AgentPorts::open(&args.prefix, args.slot))) {
        Ok((a, Ok(p))) => (a, p),
        Ok((_, Err(e))) => return fail(&e),
        Err(e) => return fail(&e),
    };
    loop {
        match ports.next_batch() {
            Ok(Some(batch)) => {
                for msg in batch {
                    let reply = agent.handle(&msg).ok().flatten();
                    tamper(&mut ports, &msg, reply);
                }
            }
            Ok(None) if ignore_stop => continue,
            Err(_) if ignore_stop => std::thread::sleep(Duration::from_millis(50)),
            Ok(None) | Err(_) => return ExitCode::SUCCESS,
        }
    }
}

fn fail(e: &dyn std::fmt::Display) -> ExitCode {
    eprintln!("fault agent: error: {e}");
    ExitCode::FAILURE
}

/// A verdict that accepts anything, as a process pretending to be the stability agent would
/// send it.
pub fn forged_acceptance(frame: u32, attempt: u32) -> Verdict {
    Verdict {
        frame,
        attempt,
        candidate: 0,
        reason: 0,
        joint: 255,
        reserved: [0; 2],
        value: 0.0,
        margin: 1.0,
        fitness: 0.0,
        com: [0.0; 3],
        nonce: 0,
        digest: 0,
    }
}
