//! The static stability agent process: `iziman run` starts it; see `iziman::runtime::host`.

fn main() -> std::process::ExitCode {
    iziman::runtime::host::agent_main_as(iziman::agents::registry::AgentKind::Stability)
}
