//! Tracing set-up for every process of a run: human-readable lines on stderr (filtered by
//! `--log` or `RUST_LOG`, default `warn`), and, when a run directory is given, JSON lines in
//! `DIR/trace/<role>.jsonl` (default level `info`, with span closes, so `iziman inspect` can
//! rebuild the timeline and the time each agent spent working). The lines are tracing-subscriber's
//! JSON format to the byte, written by `JsonLines`, which builds each span's JSON once.
//!
//! Every line of a process sits inside one root span, `agent{run, role, pid}`, so lines from
//! different processes (and from a restarted process, which appends to the same file) can be
//! told apart and merged; timestamps are wall-clock UTC with microseconds, comparable across
//! processes of one machine.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use tracing::{Event, Subscriber};
use tracing_serde::AsSerde;
use tracing_serde::fields::AsMap;
use tracing_subscriber::fmt::MakeWriter;
use tracing_subscriber::fmt::format::{FmtSpan, FormatEvent, FormatFields, JsonFields, Writer};
use tracing_subscriber::fmt::time::{FormatTime, SystemTime};
use tracing_subscriber::fmt::{FmtContext, FormattedFields};
use tracing_subscriber::prelude::*;
use tracing_subscriber::registry::{LookupSpan, SpanRef};
use tracing_subscriber::{EnvFilter, Layer};

/// The file-trace filter when none is given: every event `inspect` reads.
pub const DEFAULT_TRACE_FILTER: &str = "info";

/// Keeps the root span entered for the life of the process; dropped, it writes out what the
/// file trace still holds.
#[derive(Debug)]
pub struct TraceGuard {
    entered: Option<tracing::span::EnteredSpan>,
}

impl Drop for TraceGuard {
    fn drop(&mut self) {
        // The root span's close is the process's last line.
        drop(self.entered.take());
        flush();
    }
}

/// Lines the file trace holds before it writes them, at most: about a hundred.
const BATCH_BYTES: usize = 48 * 1024;

/// How long the file trace holds a line while the process is busy, at most. A process writes out
/// what it holds before it sleeps ([`flush`]), at exit, and with every warning or error line, so
/// only a process killed while busy loses lines, at most this long's worth.
const BATCH_AGE: Duration = Duration::from_millis(2);

/// The file trace's lines, gathered and written a batch at a time: one `write` for many lines
/// instead of one for each, three lines a frame (with its run directory on ext4 the default walk
/// took 1.1 times as long as on tmpfs in one process, 1.16 in eight: BENCHMARKS.md, "Asking
/// ahead and the trace written in batches").
struct Batched(Mutex<Pending>);

struct Pending {
    file: std::fs::File,
    buf: Vec<u8>,
    /// When the oldest line held was written.
    since: Option<Instant>,
}

impl Pending {
    fn write_out(&mut self) {
        if !self.buf.is_empty() {
            // A trace that cannot be written is not worth stopping a walk for.
            let _ = self.file.write_all(&self.buf);
            self.buf.clear();
        }
        self.since = None;
    }
}

/// This process's file trace, once installed.
static FILE_TRACE: OnceLock<Arc<Batched>> = OnceLock::new();

impl Batched {
    fn write_out(&self) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).write_out();
    }
}

/// Writes out every line the file trace holds: before the process sleeps, and at exit.
pub fn flush() {
    if let Some(b) = FILE_TRACE.get() {
        b.write_out();
    }
}

/// One line of the file trace, handed over when dropped (tracing-subscriber writes each line
/// with one `write_all` on a writer of its own).
struct Line<'a> {
    batch: &'a Batched,
    line: Vec<u8>,
    urgent: bool,
}

impl std::io::Write for Line<'_> {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.line.extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for Line<'_> {
    fn drop(&mut self) {
        let mut p = self.batch.0.lock().unwrap_or_else(|e| e.into_inner());
        p.buf.extend_from_slice(&self.line);
        let since = *p.since.get_or_insert_with(Instant::now);
        if self.urgent || p.buf.len() >= BATCH_BYTES || since.elapsed() >= BATCH_AGE {
            p.write_out();
        }
    }
}

impl<'a> MakeWriter<'a> for ArcBatched {
    type Writer = Line<'a>;
    fn make_writer(&'a self) -> Line<'a> {
        Line { batch: &self.0, line: Vec::new(), urgent: false }
    }
    fn make_writer_for(&'a self, meta: &tracing::Metadata<'_>) -> Line<'a> {
        Line { batch: &self.0, line: Vec::with_capacity(512), urgent: *meta.level() <= tracing::Level::WARN }
    }
}

/// The installed [`Batched`], shared with [`flush`].
struct ArcBatched(Arc<Batched>);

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
        let batch = Arc::new(Batched(Mutex::new(Pending { file: f, buf: Vec::new(), since: None })));
        // The first subscriber of a process is its only one (`try_init` below).
        let batch = FILE_TRACE.get_or_init(|| batch).clone();
        Some(
            tracing_subscriber::fmt::layer()
                .json()
                .with_span_events(FmtSpan::CLOSE)
                .event_format(JsonLines)
                .with_writer(ArcBatched(batch))
                .with_filter(EnvFilter::new(trace_filter.unwrap_or(DEFAULT_TRACE_FILTER))),
        )
    });
    let _ = tracing_subscriber::registry().with(stderr).with(file).try_init();
    let root = tracing::info_span!("agent", run, role, pid = std::process::id());
    TraceGuard { entered: Some(root.entered()) }
}

/// The file trace's lines: tracing-subscriber's JSON format with the current span and the span
/// list (`.json().with_current_span(true).with_span_list(true)`), the same bytes, but each span's
/// JSON is built once and kept with the span, where that format parses the span's stored fields
/// again for every line and for every span on it (most of a line's cost: about 12 µs a line, a
/// fifth of the default walk, before).
struct JsonLines;

/// A span's JSON as a line holds it (its fields, then its name), built once.
struct SpanJson(String);

impl JsonLines {
    /// Appends `span`'s JSON to `line`, building and keeping it the first time.
    fn push_span<S: for<'a> LookupSpan<'a>>(line: &mut String, span: &SpanRef<'_, S>) {
        if let Some(j) = span.extensions().get::<SpanJson>() {
            line.push_str(&j.0);
            return;
        }
        // As the JSON format does it: the stored fields read into a map (sorted by key), then
        // the name.
        let fields = span
            .extensions()
            .get::<FormattedFields<JsonFields>>()
            .and_then(|f| serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(f).ok())
            .unwrap_or_default();
        let mut j = serde_json::to_string(&fields).unwrap_or_else(|_| "{}".into());
        j.pop();
        if !fields.is_empty() {
            j.push(',');
        }
        let _ = write!(j, "\"name\":{}}}", serde_json::Value::from(span.metadata().name()));
        line.push_str(&j);
        span.extensions_mut().insert(SpanJson(j));
    }
}

impl<S, N> FormatEvent<S, N> for JsonLines
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'w> FormatFields<'w> + 'static,
{
    fn format_event(&self, ctx: &FmtContext<'_, S, N>, mut w: Writer<'_>, event: &Event<'_>) -> std::fmt::Result {
        let mut timestamp = String::new();
        SystemTime.format_time(&mut Writer::new(&mut timestamp))?;
        let meta = event.metadata();
        let mut line = String::with_capacity(512);
        line.push_str("{\"timestamp\":");
        line.push_str(&json(&timestamp)?);
        line.push_str(",\"level\":");
        line.push_str(&json(&meta.level().as_serde())?);
        line.push_str(",\"fields\":");
        line.push_str(&json(&event.field_map())?);
        line.push_str(",\"target\":");
        line.push_str(&json(meta.target())?);
        // The span of the event (for a span's close, that span), and the entered spans from the
        // root, as the JSON format chooses them.
        if let Some(span) = event.parent().and_then(|id| ctx.span(id)).or_else(|| ctx.lookup_current()) {
            line.push_str(",\"span\":");
            Self::push_span(&mut line, &span);
            line.push_str(",\"spans\":[");
            if let Some(leaf) = ctx.lookup_current() {
                for (k, s) in leaf.scope().from_root().enumerate() {
                    if k > 0 {
                        line.push(',');
                    }
                    Self::push_span(&mut line, &s);
                }
            }
            line.push(']');
        }
        line.push('}');
        writeln!(w, "{line}")
    }
}

/// `v` as compact JSON.
fn json<T: serde::Serialize + ?Sized>(v: &T) -> Result<String, std::fmt::Error> {
    serde_json::to_string(v).map_err(|_| std::fmt::Error)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// The lines a JSON layer writes for the same events: nested spans with fields of every
    /// kind, an event outside any span, events inside, a span's close, the timestamps and the
    /// close's durations taken out.
    fn lines(ours: bool) -> Vec<String> {
        let out = Arc::new(Mutex::new(Vec::<u8>::new()));
        let sink = out.clone();
        let writer = move || Sink(sink.clone());
        let base = tracing_subscriber::fmt::layer().json().with_span_events(FmtSpan::CLOSE);
        let dispatch = if ours {
            tracing::Dispatch::new(
                tracing_subscriber::registry().with(base.event_format(JsonLines).with_writer(writer)),
            )
        } else {
            let stock = base.with_current_span(true).with_span_list(true).with_writer(writer);
            tracing::Dispatch::new(tracing_subscriber::registry().with(stock))
        };
        tracing::dispatcher::with_default(&dispatch, || {
            tracing::info!(x = 1.5e-19, "outside \"any\" span");
            let root = tracing::info_span!("agent", run = "r", role = "coordinator", pid = 7u32);
            let _r = root.enter();
            tracing::warn!(n = -3i64, ok = true, what = ?Some("x"), "in the root");
            for frame in 0..3u32 {
                let span = tracing::info_span!("frame", frame, phase = "double", empty = tracing::field::Empty);
                let _f = span.enter();
                tracing::info!(frame, list = %format_args!("{},{}", 1, 2), "commit");
                let quiet = tracing::info_span!("quiet");
                let _q = quiet.enter();
                tracing::error!("no fields");
            }
        });
        let text = String::from_utf8(out.lock().unwrap().clone()).unwrap();
        let cut = |l: &str, key: &str| match l.find(key) {
            Some(a) => {
                let b = a + key.len() + l[a + key.len()..].find('"').unwrap() + 1;
                format!("{}{}", &l[..a], &l[b..])
            }
            None => l.to_string(),
        };
        text.lines().map(|l| cut(&cut(&cut(l, "\"timestamp\":\""), "\"time.busy\":\""), "\"time.idle\":\"")).collect()
    }

    struct Sink(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Sink {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn the_file_trace_writes_lines_in_batches_in_order_and_at_once_when_urgent_old_or_flushed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.jsonl");
        let file = std::fs::OpenOptions::new().create(true).append(true).open(&path).unwrap();
        let b = Batched(Mutex::new(Pending { file, buf: Vec::new(), since: None }));
        let line = |text: &str, urgent: bool| {
            let mut l = Line { batch: &b, line: Vec::new(), urgent };
            writeln!(l, "{text}").unwrap();
        };
        let written = || std::fs::read_to_string(&path).unwrap();
        line("a", false);
        line("b", false);
        assert_eq!(written(), "", "held while busy");
        line("warn", true);
        assert_eq!(written(), "a\nb\nwarn\n", "a warning writes what is held, in order");
        line("c", false);
        std::thread::sleep(BATCH_AGE + Duration::from_millis(1));
        line("d", false);
        assert_eq!(written(), "a\nb\nwarn\nc\nd\n", "a line held longer than the age is written with the next");
        line("e", false);
        assert!(!written().ends_with("e\n"));
        b.write_out();
        assert!(written().ends_with("d\ne\n"), "a flush writes the rest");
        let big = "x".repeat(BATCH_BYTES);
        line(&big, false);
        assert!(written().ends_with(&format!("{big}\n")), "a full batch is written at once");
    }

    #[test]
    fn the_trace_lines_are_the_json_formats_to_the_byte() {
        let (ours, stock) = (lines(true), lines(false));
        assert!(stock.len() >= 12 && stock.iter().any(|l| l.contains("\"close\"")), "{stock:#?}");
        assert_eq!(ours, stock);
    }
}
