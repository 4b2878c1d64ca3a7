//! Running the agents: in this process ([`local`], with a second thread from [`helper`]) or each in its own process over iceoryx2
//! shared memory ([`transport`], the only module that names iceoryx2), with the agent host loop
//! ([`host`]), the agent binaries' `main` ([`entry`]), the coordinator's bus over the transport ([`process_bus`]), the launcher and
//! supervisor ([`launcher`]), fault-injection support for the test agents ([`fault`]), traces
//! ([`trace`]), the progress bar ([`progress`]) and Ctrl-C ([`signals`]).

pub mod cores;
pub mod entry;
pub mod fault;
pub mod helper;
pub mod host;
pub mod launcher;
pub mod local;
pub mod process_bus;
pub mod progress;
pub mod signals;
pub mod team;
pub mod trace;
pub mod transport;
