//! How a subcommand fails: the user's input (exit code 2), the run (1), or an interrupt (130).

/// Errors that are the user's input (exit code 2) versus failures of the run (exit code 1).
pub(crate) enum Failure {
    /// Bad input: exit code 2.
    Input(anyhow::Error),
    /// The run failed: exit code 1.
    Run(anyhow::Error),
    /// Ctrl-C, SIGTERM or SIGHUP: exit code 130, and what was left behind.
    Interrupted(&'static str),
}
