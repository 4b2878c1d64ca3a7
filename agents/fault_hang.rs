//! Fault injection: says hello, handles `--after N` messages, then stays alive but silent (it
//! never answers again and ignores `Stop`), until it is killed. Used by
//! `tests/it/runtime.rs::a_silent_agent_is_treated_as_dead`.

use clap::Parser;
use iziman::runtime::fault::serve_tampered;
use iziman::runtime::host::AgentArgs;

#[derive(Debug, Parser)]
struct Args {
    #[command(flatten)]
    agent: AgentArgs,
    /// Messages to handle before falling silent.
    #[arg(long, default_value_t = 0)]
    after: usize,
    /// Marker file: created when it falls silent; when it exists, behave normally.
    #[arg(long)]
    marker: Option<std::path::PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let armed = args.marker.as_ref().is_none_or(|m| !m.exists());
    let mut seen = 0;
    serve_tampered(&args.agent, false, |ports, _, reply| {
        seen += 1;
        if armed && seen > args.after {
            if let Some(m) = &args.marker {
                let _ = std::fs::write(m, b"silent\n");
            }
            loop {
                std::thread::sleep(std::time::Duration::from_secs(3600));
            }
        }
        if let Some(r) = reply {
            let _ = ports.reply(&r);
        }
    })
}
