//! The ZMP stability agent process (`[stability] model = "zmp"`); see `iziman::agents::stability`.

fn main() -> std::process::ExitCode {
    iziman::runtime::entry::agent_main_as(iziman::agents::registry::AgentKind::Zmp)
}
