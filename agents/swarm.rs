//! The swarm agent process: `iziman run` starts it; see `iziman::runtime::entry`.

fn main() -> std::process::ExitCode {
    iziman::runtime::entry::agent_main()
}
