//! `iziman run`: walk in one process or many, write the run directory, draw the plots, print the
//! closing summary.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::agents::coordinator::walk_from_journal;
use crate::agents::registry::builtin_controllers;
use crate::cli::failure::Failure;
use crate::config::{self, RunConfig};
use crate::model::walk::{FrameRecord, Walk, steps_of};
use crate::rundir::{RunInfo, min_zmp_margin, trajectory_csv, write_incomplete, write_run, write_started};
use crate::runtime::launcher::{self, LaunchError, LaunchOptions};
use crate::runtime::local::{run_in_process_with, usable_cores};
use crate::runtime::progress::Progress;
use crate::runtime::signals;
use crate::runtime::trace::{self, TraceGuard};
use crate::runtime::transport::new_prefix;
use crate::tools::plot::{plot_run, read_reference};

/// What an interrupted run leaves.
const RUN_INTERRUPTED: &str = "every agent stopped; the run directory is marked incomplete";

/// What `iziman run` was asked.
#[derive(Debug)]
pub(super) struct RunArgs<'a> {
    pub config: &'a Path,
    pub out: &'a Path,
    pub seed: Option<u64>,
    pub overrides: &'a [String],
    pub in_process: bool,
    pub log: Option<&'a str>,
    pub trace: &'a str,
    pub no_plots: bool,
    pub reference: Option<&'a PathBuf>,
    pub quiet: bool,
}

/// `iziman run`.
pub(super) fn command(a: &RunArgs) -> Result<bool, Failure> {
    let reference =
        a.reference.map(|p| read_reference(p)).transpose().map_err(|e| Failure::Input(anyhow::anyhow!("{e}")))?;
    run(a)?;
    if !a.no_plots {
        plot_run(a.out, reference.as_ref(), false)
            .map_err(|e| Failure::Run(anyhow::Error::new(e).context("cannot draw the plots")))?;
    }
    if !a.quiet {
        let plots = if a.no_plots { String::new() } else { format!(", {}/plots/", a.out.display()) };
        eprintln!("files: {0}/trajectory.csv, {0}/summary.json, {0}/trace/{plots}", a.out.display());
    }
    Ok(true)
}

/// One process or many, then the run directory and the closing summary.
fn run(a: &RunArgs) -> Result<(), Failure> {
    let (given, file) = config::given_with(a.config, a.overrides).map_err(|e| Failure::Input(e.into()))?;
    let mut cfg = config::resolve_given(&given, file.clone()).map_err(|e| Failure::Input(e.into()))?;
    for w in config::no_effect(&given.table, &file) {
        eprintln!("warning: {w}");
    }
    // From here on a Ctrl-C, SIGTERM or SIGHUP is counted, never the end of the process: the run
    // stops in order and leaves `incomplete.json`. Until here nothing is written, and a signal
    // ends the process at once by its default action: validating a long planned walk takes
    // seconds (7,000 steps: about 5 s), which a Ctrl-C would otherwise have to wait out.
    signals::install();
    // One run at a time writes a directory: a second is refused before it starts, and before
    // it looks inside (what it would see there is the first run's half-written files).
    let _lock = OutLock::take(a.out).map_err(|e| Failure::Input(anyhow::anyhow!(e)))?;
    check_out(a.out).map_err(|e| Failure::Input(anyhow::anyhow!(e)))?;
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    let start = Instant::now();
    let (walk, info) = if a.in_process {
        builtin_controllers(&cfg).map_err(|e| Failure::Input(e.into()))?;
        started(a.out)?;
        let _trace = start_trace(a.out, "iziman", "in-process", a.log, a.trace);
        let progress = Progress::new(cfg.gait.steps, !a.quiet);
        let walk = run_in_process_with(&cfg, Some(progress)).map_err(|u| {
            let partial =
                Walk { steps: steps_of(&u.frames, cfg.gait.steps), frames: u.frames, stats: Default::default() };
            let csv = (!partial.frames.is_empty()).then(|| trajectory_csv(&partial, &cfg));
            let reason = if signals::interrupted() { "interrupted".to_string() } else { u.error.to_string() };
            let _ = write_incomplete(a.out, &reason, partial.frames.len(), "", csv.as_deref().map(|c| (c, &cfg)));
            if signals::interrupted() {
                Failure::Interrupted(RUN_INTERRUPTED)
            } else {
                Failure::Run(anyhow::Error::new(u.error).context("the walk failed"))
            }
        })?;
        let placement = cfg.placement(usable_cores(), false).name();
        (walk, RunInfo { placement, ..RunInfo::in_process(start.elapsed().as_secs_f64()) })
    } else {
        run_processes(a, &cfg, start)?
    };
    if let Err(e) = write_run(a.out, &cfg, &walk, &info) {
        // Said in `incomplete.json` too where it can be (on a full disk the marker the run
        // started with stays).
        let what = format!("cannot write {}", a.out.display());
        let _ = write_incomplete(a.out, &format!("{what}: {e}"), walk.frames.len(), "", None);
        return Err(Failure::Run(anyhow::Error::new(e).context(what)));
    }
    if !a.quiet {
        closing_summary(&cfg, &walk, &info);
    }
    Ok(())
}

/// Marks `out` as a run that has not ended, once the input is known to be good ([`write_started`]).
fn started(out: &Path) -> Result<(), Failure> {
    write_started(out)
        .map_err(|e| Failure::Run(anyhow::Error::new(e).context(format!("cannot write {}", out.display()))))
}

/// Every agent in its own process, under the launcher. A run that does not complete leaves
/// `incomplete.json` (and the frames committed so far) instead of a run directory.
fn run_processes(a: &RunArgs, cfg: &RunConfig, start: Instant) -> Result<(Walk, RunInfo), Failure> {
    let opts = LaunchOptions {
        config_path: a.config.to_path_buf(),
        seed: a.seed,
        overrides: a.overrides.to_vec(),
        log: a.log.map(String::from),
        exe_dir: launcher::exe_dir(),
        trace_dir: (a.trace != "off").then(|| a.out.join("trace")),
        trace_filter: a.trace.to_string(),
        prefix: new_prefix(),
        progress: !a.quiet,
    };
    launcher::check_programs(cfg, &opts).map_err(|e| Failure::Input(anyhow::anyhow!(e)))?;
    started(a.out)?;
    let _trace = start_trace(a.out, "launcher", &opts.prefix, a.log, a.trace);
    match launcher::run(cfg, &opts) {
        Ok(o) => {
            let info = RunInfo {
                wall_s: start.elapsed().as_secs_f64(),
                mode: "multi-process",
                processes: o.processes,
                restarts: o.restarts,
                prefix: o.prefix,
                walk_s: o.walk_s,
                placement: cfg.placement(usable_cores(), true).name(),
                start_s: o.start_s,
                stop_s: o.stop_s,
                disabled_controllers: o.disabled_controllers,
                dropped_messages: o.dropped,
            };
            Ok((o.walk, info))
        }
        Err(f) => {
            let partial = walk_from_journal(&cfg.model(), &f.journal).ok().map(|w| trajectory_csv(&w, cfg));
            // The coordinator's own reason (a stall's diagnosis), from its trace: the launcher
            // only hears its error code.
            let reason = match &f.error {
                LaunchError::WalkFailed { frames, .. } => {
                    coordinator_reason(a.out).map(|r| format!("{r} (in the coordinator, after {frames} frames)"))
                }
                _ => None,
            };
            let text = reason.clone().unwrap_or_else(|| f.error.to_string());
            let _ = write_incomplete(a.out, &text, f.journal.len(), &f.prefix, partial.as_deref().map(|c| (c, cfg)));
            Err(match (f.error, reason) {
                (LaunchError::Interrupted, _) => Failure::Interrupted(RUN_INTERRUPTED),
                (_, Some(r)) => Failure::Run(anyhow::anyhow!(r)),
                (e, None) => Failure::Run(anyhow::Error::new(e).context("the walk failed")),
            })
        }
    }
}

/// Why the coordinator failed the walk: the `error` of its last `walk failed` trace line.
fn coordinator_reason(out: &Path) -> Option<String> {
    let lines = crate::tools::inspect::read_traces_saying(out, "walk failed").ok()?;
    let last = lines.iter().rev().find(|l| l.role == "coordinator")?;
    last.fields.get("error")?.as_str().map(String::from)
}

/// The one line a finished run prints on stderr.
fn closing_summary(cfg: &RunConfig, walk: &Walk, info: &RunInfo) {
    // The margin the rule keeps: the COM's under the static rule, the ZMP's under the others.
    let (which, min_margin) = if cfg.stability.model == config::StabilityModel::Static {
        ("min margin", walk.frames.iter().map(|f| f.eval.margin).fold(f64::INFINITY, f64::min))
    } else {
        ("min ZMP margin", min_zmp_margin(walk, &cfg.walker, cfg.gait.dt, cfg.stability.gravity_m_s2))
    };
    let mid = |f: &FrameRecord| 0.5 * (f.eval.body.legs[0].ankle.x + f.eval.body.legs[1].ankle.x);
    let distance = walk.frames.last().map(mid).unwrap_or(0.0) - walk.frames.first().map(mid).unwrap_or(0.0);
    eprintln!(
        "walked {} steps, the feet {:.3} m forward, in {} frames ({:.2} s of gait); {which} {:.4} m (limit {:.4} m); {} vetoes; {} restarts; {:.2} s wall, {}",
        walk.steps.len(),
        distance,
        walk.frames.len(),
        (walk.frames.len() - 1) as f64 * cfg.gait.dt,
        min_margin,
        cfg.gait.min_margin,
        walk.stats.total_vetoes(),
        info.restarts,
        info.wall_s,
        info.mode,
    );
}

/// Starts this process's tracing for a run into `out` (a fresh `out/trace/`).
fn start_trace(out: &Path, role: &str, run: &str, log: Option<&str>, trace: &str) -> TraceGuard {
    let dir = out.join("trace");
    let _ = std::fs::remove_dir_all(&dir);
    trace::init(role, run, log, (trace != "off").then_some(dir.as_path()), Some(trace))
}

/// `--out` must be a directory this process can write, and either new, empty or a previous run
/// (which the new one replaces): checked before anything starts, and nothing is created here.
/// An exclusive lock on a run directory for the life of a run: `flock` on a hidden file beside
/// it (`.NAME.iziman-lock` in its parent), released by the kernel however the process ends, and
/// removed by the run that held it.
struct OutLock {
    path: PathBuf,
    _file: std::fs::File,
}

impl OutLock {
    fn take(out: &Path) -> Result<Self, String> {
        use std::os::unix::fs::MetadataExt;
        use std::os::unix::io::AsRawFd;
        let shown = out.display();
        let name = out.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "run".into());
        let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent)
            .map_err(|e| format!("invalid --out {shown}: cannot create {} ({e})", parent.display()))?;
        let path = parent.join(format!(".{name}.iziman-lock"));
        loop {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .read(true)
                .write(true)
                .open(&path)
                .map_err(|e| format!("invalid --out {shown}: cannot create its lock {} ({e})", path.display()))?;
            // SAFETY: flock(2) on a descriptor this function owns.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                return Err(format!(
                    "invalid --out {shown}: another run is writing it, expected a directory no run holds"
                ));
            }
            // The holder before us may have removed the file between our open and our lock: the
            // lock counts only on the file that is still there.
            match (std::fs::metadata(&path), file.metadata()) {
                (Ok(now), Ok(held)) if now.ino() == held.ino() && now.dev() == held.dev() => {
                    return Ok(Self { path, _file: file });
                }
                _ => continue,
            }
        }
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

fn check_out(out: &Path) -> Result<(), String> {
    let shown = out.display();
    let existing = if out.exists() {
        if !out.is_dir() {
            return Err(format!("invalid --out {shown}: a file, expected a directory"));
        }
        let entries: Vec<String> = std::fs::read_dir(out)
            .map_err(|e| format!("invalid --out {shown}: cannot read it ({e})"))?
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .collect();
        let run = ["summary.json", "incomplete.json", "trajectory.csv", "trajectory.partial.csv"];
        if !entries.is_empty() && !entries.iter().any(|e| run.contains(&e.as_str())) {
            return Err(format!(
                "invalid --out {shown}: a directory that holds no run ({} entries), expected a new, empty or previous run directory",
                entries.len()
            ));
        }
        out.to_path_buf()
    } else {
        // The nearest ancestor that exists is where the directory will be created.
        let mut p = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
        while !p.exists() {
            match p.parent() {
                Some(q) if !q.as_os_str().is_empty() => p = q.to_path_buf(),
                _ => p = PathBuf::from("."),
            }
        }
        if !p.is_dir() {
            return Err(format!("invalid --out {shown}: {} is a file, expected a directory", p.display()));
        }
        p
    };
    let probe = existing.join(format!(".iziman-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(format!("invalid --out {shown}: cannot write in {} ({e})", existing.display())),
    }
}
