//! The ZMP stability agent process (`[stability] model = "zmp"`); see `iziman::agents::stability`.

fn main() -> std::process::ExitCode {
    iziman::host::agent_main_as(iziman::host::AgentKind::Zmp)
}
