//! Tracing set-up for every process of a run: human-readable lines on stderr (filtered by
//! `--log` or `RUST_LOG`, default `warn`), and, when a run directory is given, JSON lines in
//! `DIR/trace/<role>.jsonl` (default level `info`, with span closes, so `iziman inspect` can
//! rebuild the timeline and the time each agent spent working).
//!
//! Every line of a process sits inside one root span, `agent{run, role, pid}`, so lines from
//! different processes (and from a restarted process, which appends to the same file) can be
//! told apart and merged; timestamps are wall-clock UTC with microseconds, comparable across
//! processes of one machine.

use std::path::Path;

use tracing_subscriber::fmt::format::FmtSpan;
use tracing_subscriber::prelude::*;
use tracing_subscriber::{EnvFilter, Layer};

/// The file-trace filter when none is given: every event `inspect` reads.
pub const DEFAULT_TRACE_FILTER: &str = "info";

/// Keeps the root span entered for the life of the process.
#[derive(Debug)]
pub struct TraceGuard {
    _entered: tracing::span::EnteredSpan,
}

/// Installs the subscriber of one process. `trace_dir` is `DIR/trace`; `filter` overrides
/// `RUST_LOG` for stderr; `trace_filter` sets the file level.
pub fn init(
    role: &str,
    run: &str,
    filter: Option<&str>,
    trace_dir: Option<&Path>,
    trace_filter: Option<&str>,
) -> TraceGuard {
    let stderr_filter = filter
        .map(EnvFilter::new)
        .unwrap_or_else(|| EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn")));
    // Colours only for a terminal: a file or a pipe gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    // The terminal's lines stay short: time since start, no module path (the run directory's
    // trace has both in full).
    let stderr = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .with_target(false)
        .with_timer(tracing_subscriber::fmt::time::uptime())
        .with_filter(stderr_filter);
    let file = trace_dir.and_then(|dir| {
        std::fs::create_dir_all(dir).ok()?;
        let f = std::fs::OpenOptions::new().create(true).append(true).open(dir.join(format!("{role}.jsonl"))).ok()?;
        Some(
            tracing_subscriber::fmt::layer()
                .json()
                .with_writer(std::sync::Mutex::new(f))
                .with_span_events(FmtSpan::CLOSE)
                .with_current_span(true)
                .with_span_list(true)
                .with_filter(EnvFilter::new(trace_filter.unwrap_or(DEFAULT_TRACE_FILTER))),
        )
    });
    let _ = tracing_subscriber::registry().with(stderr).with(file).try_init();
    let root = tracing::info_span!("agent", run, role, pid = std::process::id());
    TraceGuard { _entered: root.entered() }
}
