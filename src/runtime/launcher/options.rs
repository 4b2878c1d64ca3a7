//! What the launcher is asked, what it returns, and how a multi-process run fails.

use std::path::PathBuf;

use crate::model::walk::Walk;
use crate::protocol::Record;
use crate::rundir::AgentProcess;
use crate::runtime::transport::TransportError;

/// What a user controls from the command line.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The configuration file (passed on to every agent).
    pub config_path: PathBuf,
    /// Seed override.
    pub seed: Option<u64>,
    /// `--set KEY=VALUE` overrides, passed on to every agent.
    pub overrides: Vec<String>,
    /// Log filter for the agents.
    pub log: Option<String>,
    /// Where programs named without a `/` are found (the `iziman` executable's directory).
    pub exe_dir: PathBuf,
    /// Where every agent writes its JSON trace (`DIR/trace`), if anywhere.
    pub trace_dir: Option<PathBuf>,
    /// The filter of those traces.
    pub trace_filter: String,
    /// The run's iceoryx2 prefix, which is also its run id in the traces.
    pub prefix: String,
    /// Show a progress bar (on a terminal, after a second).
    pub progress: bool,
}

/// A completed multi-process walk.
#[derive(Debug)]
pub struct LaunchOutcome {
    /// The walk, rebuilt from the journal.
    pub walk: Walk,
    /// Role, pid and peak resident memory (kB, when it was alive at the end) of every agent
    /// process, restarted ones included, in start order.
    pub processes: Vec<AgentProcess>,
    /// Restarts made.
    pub restarts: u64,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// Seconds from the coordinator's start to its last frame (no process start-up or stop).
    pub walk_s: f64,
    /// Seconds from the launcher's start to the walk's: services, processes, hellos.
    pub start_s: f64,
    /// Seconds from the last frame to every process reaped and the run's files removed.
    pub stop_s: f64,
    /// The controllers (by index in the configuration) the supervisor disabled: restarts used up,
    /// or no hello before the walk started.
    pub disabled_controllers: Vec<usize>,
    /// Messages outside the hierarchy the launcher dropped.
    pub dropped: u64,
}

/// Why a multi-process run did not complete.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A program could not be started.
    #[error("cannot start {program}: {error}")]
    Spawn {
        /// The program.
        program: String,
        /// Why.
        error: std::io::Error,
    },
    /// This process may open too few files for the run.
    #[error(
        "this process may open {limit} files and a run of {agents} agents needs about {needed} (the transport's shared \
         memory and sockets): raise the limit, `ulimit -n {needed}` or more"
    )]
    OpenFiles {
        /// The soft limit, raised as far as the hard one allows.
        limit: u64,
        /// What the run needs.
        needed: u64,
        /// The run's agents.
        agents: usize,
    },
    /// `/dev/shm` (`transport::SHARED_MEMORY_DIR`) has too little room for the run's shared
    /// memory.
    #[error(
        "{} has {} MB free and a run of {agents} agents needs about {} MB of shared memory (the transport's \
         queues): free some, or give it more (a container's `--shm-size`)",
        crate::runtime::transport::SHARED_MEMORY_DIR,
        mb(*free),
        mb(*needed)
    )]
    SharedMemory {
        /// Its free bytes.
        free: u64,
        /// What the run needs.
        needed: u64,
        /// The run's agents.
        agents: usize,
    },
    /// An agent did not say hello in time.
    #[error("agent {0} did not become ready within launch.ready_timeout_ms")]
    NotReady(String),
    /// The restart policy ran out.
    #[error("agent {agent} failed again after {restarts} restarts within launch.restart_window_s; giving up: {why}")]
    RestartsExhausted {
        /// The agent.
        agent: String,
        /// Restarts in the window.
        restarts: usize,
        /// Why it failed the last time.
        why: String,
    },
    /// The coordinator reported a failed walk.
    #[error("the walk failed in the coordinator (error code {code}) after {frames} frames; see its log above")]
    WalkFailed {
        /// `agents::coordinator::WalkError::code`.
        code: u64,
        /// Frames committed.
        frames: u64,
    },
    /// The journal is inconsistent.
    #[error("journal: {0}")]
    Journal(String),
    /// Ctrl-C, SIGTERM or SIGHUP.
    #[error("interrupted")]
    Interrupted,
}

/// A failed run: the error, and the frames committed before it.
#[derive(Debug)]
pub struct LaunchFailure {
    /// Why.
    pub error: LaunchError,
    /// The journal so far.
    pub journal: Vec<Record>,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
}

/// `bytes` in megabytes, to one decimal.
fn mb(bytes: u64) -> String {
    format!("{:.1}", bytes as f64 / 1e6)
}
