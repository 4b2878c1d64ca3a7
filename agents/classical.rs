//! The `classical` controller process (a `[[controller]]` with `command = ["iziman-classical"]`);
//! see `iziman::agents::classical`.

fn main() -> std::process::ExitCode {
    iziman::host::agent_main_as(iziman::host::AgentKind::Classical)
}
