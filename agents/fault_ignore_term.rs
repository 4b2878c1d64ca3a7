//! Fault injection: a working agent that ignores SIGTERM and `Stop`, so only SIGKILL ends it.
//! Used by `tests/it/runtime.rs::an_agent_that_ignores_sigterm_is_killed`.

use iziman::runtime::fault::serve_tampered;
use iziman::runtime::host::AgentArgs;

fn main() -> std::process::ExitCode {
    let args = <AgentArgs as clap::Parser>::parse();
    // SAFETY: installing SIG_IGN for SIGTERM has no preconditions.
    unsafe {
        libc::signal(libc::SIGTERM, libc::SIG_IGN);
    }
    serve_tampered(&args, true, |ports, _, reply| {
        if let Some(r) = reply {
            let _ = ports.reply(&r);
        }
    })
}
