//! Fault injection: a swarm or stability agent that aborts after `--after N` messages, once (a
//! marker file `--marker PATH` records that it already crashed, so its replacement runs
//! normally). Used by `tests/it/runtime.rs::a_crashing_agent_is_restarted_and_the_walk_is_identical`.

use clap::Parser;
use iziman::host::{AgentArgs, AgentPorts, build_agent};

#[derive(Debug, Parser)]
struct Args {
    #[command(flatten)]
    agent: AgentArgs,
    /// Messages to handle before aborting.
    #[arg(long)]
    after: usize,
    /// Marker file: created at the crash; when it exists, behave normally.
    #[arg(long)]
    marker: std::path::PathBuf,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let _trace = iziman::host::init_agent_tracing(&args.agent, &iziman::host::slot_name(args.agent.slot));
    let armed = !args.marker.exists();
    let mut agent = build_agent(&args.agent).expect("agent");
    let mut ports = AgentPorts::open(&args.agent.prefix, args.agent.slot).expect("ports");
    let mut seen = 0;
    while let Ok(Some(batch)) = ports.next_batch() {
        for msg in batch {
            seen += 1;
            if armed && seen > args.after {
                let _ = std::fs::write(&args.marker, b"crashed\n");
                std::process::abort();
            }
            if let Ok(Some(reply)) = agent.handle(&msg) {
                let _ = ports.reply(&reply);
            }
        }
    }
    std::process::ExitCode::SUCCESS
}
