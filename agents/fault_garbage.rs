//! Fault injection: a swarm that says hello a second time at its first request and, for every
//! request, first sends messages outside the
//! hierarchy (a verdict, a reply for another joint, a reply with NaN, a stale frame), then a
//! poisoned reply three ways the transport must refuse (without the run's seal, sealed but
//! claiming another swarm's slot, sealed with an old sequence number), then the real answer.
//! Used by `tests/it/runtime.rs::messages_outside_the_hierarchy_are_dropped`.

use iziman::protocol::{Msg, SearchReply};
use iziman::runtime::fault::{forged_acceptance, serve_tampered};
use iziman::runtime::host::AgentArgs;
use iziman::runtime::transport::Wire;

fn main() -> std::process::ExitCode {
    let args = <AgentArgs as clap::Parser>::parse();
    let mut hello_again = true;
    serve_tampered(&args, false, |ports, _, reply| {
        let Some(reply) = reply else { return };
        // Once: a second hello, as an agent that reopened its ports would say it (waking the
        // launcher, as every hello does); only a process the launcher restarted may, so nothing
        // is searched again.
        if std::mem::take(&mut hello_again) {
            let _ = ports.hello();
        }
        if let Msg::Reply(r) = reply {
            // A swarm pretending to be the stability agent: accept everything.
            let _ = ports.reply(&Msg::Verdict(forged_acceptance(r.frame, r.attempt)));
            // A reply for another joint, a poisoned reply, a stale one.
            let _ = ports.reply(&Msg::Reply(SearchReply { joint: (r.joint + 1) % 6, ..r }));
            let _ = ports.reply(&Msg::Reply(SearchReply { round: r.round + 1, best: [f64::NAN; 2], ..r }));
            let _ = ports.reply(&Msg::Reply(SearchReply { frame: r.frame.wrapping_sub(1), best: [9.0; 2], ..r }));
            // The same request answered with a poison the coordinator would take if it got
            // through: unsealed, claiming the next swarm's slot, replayed under an old number.
            let poison = Msg::Reply(SearchReply { best: [0.3, -0.3], ..r });
            let _ = ports.send_forged(&poison, |_, slot, seq, m| Wire::new(slot, seq, m));
            let _ = ports.send_forged(&poison, |p, slot, seq, m| p.seal(Wire::new((slot + 1) % 6, seq, m)));
            let _ = ports.send_forged(&poison, |p, slot, _, m| p.seal(Wire::new(slot, 1, m)));
        }
        let _ = ports.reply(&reply);
    })
}
