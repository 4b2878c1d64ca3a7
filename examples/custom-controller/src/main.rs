//! The knee damper as a controller process: name it in a `[[controller]]` entry,
//! `command = ["custom-controller", "--blend", "0.6"]`, and `iziman run` starts and supervises it.

use clap::Parser;
use custom_controller::KneeDamper;
use iziman::sdk::{AgentArgs, run_controller};

#[derive(Debug, Parser)]
#[command(about = "A knee damper controller for iziman; started by `iziman run`.")]
struct Args {
    /// Share of the swarms' proposed knee motion to let through, 0 to 1.
    #[arg(long, default_value_t = 0.6)]
    blend: f64,
    /// What the launcher passes to every agent.
    #[command(flatten)]
    agent: AgentArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    run_controller(&args.agent, |setup| KneeDamper::new(setup.model.clone(), args.blend))
}
