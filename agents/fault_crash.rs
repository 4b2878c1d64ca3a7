//! Fault injection: a swarm or stability agent that aborts after `--after N` messages, once (a
//! marker file `--marker PATH` records that it already crashed, so its replacement runs
//! normally); with `--bus-error` it dies of SIGBUS instead, as an agent does that writes a page
//! of shared memory a full `/dev/shm` cannot give. Used by
//! `tests/it/runtime.rs::a_crashing_agent_is_restarted_and_the_walk_is_identical` and
//! `tests/it/runtime.rs::a_full_dev_shm_is_named`.

use clap::Parser;
use iziman::runtime::fault::serve_tampered;
use iziman::runtime::host::AgentArgs;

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
    /// Die of SIGBUS instead of aborting.
    #[arg(long)]
    bus_error: bool,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let armed = !args.marker.exists();
    let mut seen = 0;
    serve_tampered(&args.agent, false, |ports, _, reply| {
        seen += 1;
        if armed && seen > args.after {
            let _ = std::fs::write(&args.marker, b"crashed\n");
            if args.bus_error {
                // SAFETY: raise(3) of a signal whose handler the transport installed.
                unsafe { libc::raise(libc::SIGBUS) };
            }
            std::process::abort();
        }
        if let Some(r) = reply {
            let _ = ports.reply(&r);
        }
    })
}
