//! Fault injection: a working agent that ignores SIGTERM and `Stop`, so only SIGKILL ends it.
//! Used by `tests/it/runtime.rs::an_agent_that_ignores_sigterm_is_killed`.

use iziman::host::{AgentArgs, AgentPorts, build_agent};

fn main() -> std::process::ExitCode {
    let args = <AgentArgs as clap::Parser>::parse();
    let _trace = iziman::host::init_agent_tracing(&args, &iziman::host::slot_name(args.slot));
    // SAFETY: installing SIG_IGN for SIGTERM has no preconditions.
    unsafe {
        libc::signal(libc::SIGTERM, libc::SIG_IGN);
    }
    let mut agent = build_agent(&args).expect("agent");
    let mut ports = AgentPorts::open(&args.prefix, args.slot).expect("ports");
    loop {
        match ports.next_batch() {
            Ok(Some(batch)) => {
                for msg in batch {
                    if let Ok(Some(reply)) = agent.handle(&msg) {
                        let _ = ports.reply(&reply);
                    }
                }
            }
            // `Stop`: ignored; keep serving until SIGKILL.
            Ok(None) => continue,
            Err(_) => std::thread::sleep(std::time::Duration::from_millis(50)),
        }
    }
}
