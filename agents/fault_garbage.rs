//! Fault injection: a swarm that, for every request, first sends messages outside the
//! hierarchy (a verdict, a reply for another joint, a reply with NaN, a stale frame), then the
//! real answer. Used by `tests/it/runtime.rs::messages_outside_the_hierarchy_are_dropped`.

use iziman::protocol::{Msg, SearchReply};
use iziman::runtime::fault::{forged_acceptance, serve_tampered};
use iziman::runtime::host::AgentArgs;

fn main() -> std::process::ExitCode {
    let args = <AgentArgs as clap::Parser>::parse();
    serve_tampered(&args, false, |ports, _, reply| {
        let Some(reply) = reply else { return };
        if let Msg::Reply(r) = reply {
            // A swarm pretending to be the stability agent: accept everything.
            let _ = ports.reply(&Msg::Verdict(forged_acceptance(r.frame, r.attempt)));
            // A reply for another joint, a poisoned reply, a stale one.
            let _ = ports.reply(&Msg::Reply(SearchReply { joint: (r.joint + 1) % 6, ..r }));
            let _ = ports.reply(&Msg::Reply(SearchReply { round: r.round + 1, best: [f64::NAN; 2], ..r }));
            let _ = ports.reply(&Msg::Reply(SearchReply { frame: r.frame.wrapping_sub(1), best: [9.0; 2], ..r }));
        }
        let _ = ports.reply(&reply);
    })
}
