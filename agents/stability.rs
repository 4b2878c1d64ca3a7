//! The static stability agent process: `iziman run` starts it; see `iziman::runtime::entry`.

fn main() -> std::process::ExitCode {
    iziman::runtime::entry::agent_main_as(iziman::agents::registry::AgentKind::Stability)
}
