//! Fault injection: a swarm that, for every request, first sends messages outside the
//! hierarchy (a verdict, a reply for another joint, a reply with NaN, a stale frame), then the
//! real answer. Used by `tests/it/runtime.rs::messages_outside_the_hierarchy_are_dropped`.

use iziman::host::{AgentArgs, AgentPorts, build_agent};
use iziman::protocol::{Msg, Verdict};

fn main() -> std::process::ExitCode {
    let args = <AgentArgs as clap::Parser>::parse();
    let _trace = iziman::host::init_agent_tracing(&args, &iziman::host::slot_name(args.slot));
    let mut agent = build_agent(&args).expect("agent");
    let mut ports = AgentPorts::open(&args.prefix, args.slot).expect("ports");
    while let Ok(Some(batch)) = ports.next_batch() {
        for msg in batch {
            if let Ok(Some(reply)) = agent.handle(&msg) {
                if let Msg::Reply(r) = reply {
                    // A swarm pretending to be the stability agent: accept everything.
                    let fake = Verdict {
                        frame: r.frame,
                        attempt: r.attempt,
                        candidate: 0,
                        reason: 0,
                        joint: 255,
                        reserved: [0; 2],
                        value: 0.0,
                        margin: 1.0,
                        fitness: 0.0,
                        com: [0.0; 3],
                    };
                    let _ = ports.reply(&Msg::Verdict(fake));
                    // A reply for another joint, a poisoned reply, a stale one.
                    let _ = ports.reply(&Msg::Reply(iziman::protocol::SearchReply { joint: (r.joint + 1) % 6, ..r }));
                    let _ = ports.reply(&Msg::Reply(iziman::protocol::SearchReply {
                        round: r.round + 1,
                        best: [f64::NAN; 2],
                        ..r
                    }));
                    let _ = ports.reply(&Msg::Reply(iziman::protocol::SearchReply {
                        frame: r.frame.wrapping_sub(1),
                        best: [9.0; 2],
                        ..r
                    }));
                }
                let _ = ports.reply(&reply);
            }
        }
    }
    std::process::ExitCode::SUCCESS
}
