//! The static stability agent process: `iziman run` starts it; see `iziman::host`.

fn main() -> std::process::ExitCode {
    iziman::host::agent_main_as(iziman::host::AgentKind::Stability)
}
