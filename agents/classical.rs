//! The `classical` controller process (a `[[controller]]` with `command = ["iziman-classical"]`);
//! see `iziman::agents::classical`.

fn main() -> std::process::ExitCode {
    iziman::runtime::entry::agent_main_as(iziman::agents::registry::AgentKind::Classical)
}
