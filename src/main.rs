//! The `iziman` command line: `run` a walk, `check` a run directory.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};

use iziman::agents::coordinator::Walk;
use iziman::config::{self, ConfigError};
use iziman::gait::Model;
use iziman::launcher::{self, LaunchError, LaunchOptions};
use iziman::output::{RunInfo, trajectory_csv, write_incomplete, write_run};

/// Statically stable biped gaits from cooperating particle swarms (IZIMAN).
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log filter in `RUST_LOG` syntax (e.g. `iziman=debug`); overrides `RUST_LOG`.
    #[arg(long, global = true)]
    log: Option<String>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Generate a walk and write `trajectory.csv` and `summary.json` into a run directory.
    ///
    /// Example: iziman run config/walk.toml --out runs/walk --seed 7
    Run {
        /// Configuration file (TOML).
        #[arg(default_value = "config/walk.toml")]
        config: PathBuf,
        /// Output directory (created; existing files in it are replaced).
        #[arg(long)]
        out: PathBuf,
        /// Override the configuration's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Run every agent in this process instead of one process per agent.
        #[arg(long)]
        in_process: bool,
        /// Filter of the JSON traces in `DIR/trace` (`RUST_LOG` syntax; `off` writes none).
        #[arg(long, default_value = iziman::trace::DEFAULT_TRACE_FILTER)]
        trace: String,
        /// Do not write `DIR/plots/`.
        #[arg(long)]
        no_plots: bool,
        /// No progress bar and no closing summary.
        #[arg(long, short)]
        quiet: bool,
        /// Normative joint angles to draw behind the joint curves (CSV: percent,joint,mean,sd).
        #[arg(long, value_name = "FILE")]
        reference: Option<PathBuf>,
    },
    /// Draw the plots of a run into `DIR/plots/` (SVG): joint angles over the gait cycle, the COM
    /// path over the footprints, side-view stick figures, the search's convergence.
    ///
    /// Example: iziman plot runs/walk --reference lab/normative.csv
    Plot {
        /// The run directory.
        dir: PathBuf,
        /// Normative joint angles to draw behind the joint curves (CSV: percent,joint,mean,sd).
        #[arg(long, value_name = "FILE")]
        reference: Option<PathBuf>,
    },
    /// Check a run directory against every invariant of GAIT.md; exit 0 only when all hold.
    ///
    /// Example: iziman check runs/walk
    Check {
        /// The run directory.
        dir: PathBuf,
        /// Print the findings as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Compare written walks side by side: COM path, joint curves, margins, time.
    ///
    /// Example: iziman compare runs/walk runs/classical
    Compare {
        /// Two or more run directories.
        #[arg(num_args = 1.., required = true)]
        dirs: Vec<PathBuf>,
        /// Print the figures as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Which speeds of a written walk the `zmp` stability agent would accept: the walk's COM
    /// path replayed with its frames `dt / speed` apart, the cart-table ZMP (and the ZMP of a
    /// stop) checked against each frame's support polygon.
    ///
    /// Example: iziman zmp runs/walk --speeds 0.5,1,2,4
    Zmp {
        /// The run directory.
        dir: PathBuf,
        /// Speed factors to try (1 = the walk's own timing).
        #[arg(long, value_delimiter = ',', default_value = "0.05,0.1,0.2,0.5,1,2")]
        speeds: Vec<f64>,
        /// Gravity, m/s².
        #[arg(long, default_value_t = 9.81)]
        gravity: f64,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Report what happened in a run: per-step timeline, vetoes by reason, time per agent,
    /// restarts, rejected messages (from the traces in `DIR/trace`).
    ///
    /// Examples: iziman inspect runs/walk; iziman inspect runs/walk --frame 40;
    /// iziman inspect runs/walk --json; iziman inspect runs/walk --chrome walk.trace.json
    Inspect {
        /// The run directory.
        dir: PathBuf,
        /// Show everything that happened for this frame, across all agents, in order.
        #[arg(long)]
        frame: Option<u64>,
        /// Print the report as one JSON document.
        #[arg(long)]
        json: bool,
        /// Write the timeline in the Chrome trace event format (Perfetto, chrome://tracing).
        #[arg(long, value_name = "FILE")]
        chrome: Option<PathBuf>,
    },
    /// Run one built-in agent (what `iziman run` starts when the agent binaries are not beside
    /// this executable).
    #[command(hide = true)]
    Agent(iziman::host::AgentArgs),
}

/// Errors that are the user's input (exit code 2) versus failures of the run (exit code 1).
enum Failure {
    Input(anyhow::Error),
    Run(anyhow::Error),
    Interrupted,
}

fn run(
    config_path: &Path,
    out: &Path,
    seed: Option<u64>,
    in_process: bool,
    log: Option<&str>,
    trace: &str,
    quiet: bool,
) -> Result<(), Failure> {
    let mut cfg = config::load(config_path).map_err(|e: ConfigError| Failure::Input(e.into()))?;
    if let Some(s) = seed {
        cfg.seed = s;
    }
    let start = Instant::now();
    let (walk, info) = if in_process {
        iziman::runtime::builtin_controllers(&cfg).map_err(|e| Failure::Input(e.into()))?;
        let _trace = start_trace(out, "iziman", "in-process", log, trace);
        let progress = iziman::progress::Progress::new(cfg.gait.steps, !quiet);
        let walk = iziman::runtime::run_in_process_with(&cfg, Some(progress))
            .map_err(|e| Failure::Run(anyhow::Error::new(e).context("the walk failed")))?;
        (walk, RunInfo::in_process(start.elapsed().as_secs_f64()))
    } else {
        let opts = LaunchOptions {
            config_path: config_path.to_path_buf(),
            seed,
            log: log.map(String::from),
            exe_dir: launcher::exe_dir(),
            trace_dir: (trace != "off").then(|| out.join("trace")),
            trace_filter: trace.to_string(),
            prefix: iziman::transport::new_prefix(),
            progress: !quiet,
        };
        launcher::check_programs(&cfg, &opts).map_err(|e| Failure::Input(anyhow::anyhow!(e)))?;
        let _trace = start_trace(out, "launcher", &opts.prefix, log, trace);
        match launcher::run(&cfg, &opts) {
            Ok(o) => {
                let info = RunInfo {
                    wall_s: start.elapsed().as_secs_f64(),
                    mode: "multi-process",
                    processes: o.processes,
                    restarts: o.restarts,
                    prefix: o.prefix,
                    walk_s: o.walk_s,
                };
                (o.walk, info)
            }
            Err(f) => {
                let partial =
                    Walk::from_journal(&Model::new(&cfg), &f.journal).ok().map(|w| trajectory_csv(&w, cfg.gait.dt));
                let _ = write_incomplete(out, &f.error.to_string(), f.journal.len(), &f.prefix, partial.as_deref());
                return Err(match f.error {
                    LaunchError::Interrupted => Failure::Interrupted,
                    e => Failure::Run(anyhow::Error::new(e).context("the walk failed")),
                });
            }
        }
    };
    write_run(out, &cfg, &walk, &info)
        .map_err(|e| Failure::Run(anyhow::Error::new(e).context(format!("cannot write {}", out.display()))))?;
    if !quiet {
        let min_margin = walk.frames.iter().map(|f| f.eval.margin).fold(f64::INFINITY, f64::min);
        let mid = |f: &iziman::agents::coordinator::FrameRecord| {
            0.5 * (f.eval.body.legs[0].ankle.x + f.eval.body.legs[1].ankle.x)
        };
        let distance = walk.frames.last().map(mid).unwrap_or(0.0) - walk.frames.first().map(mid).unwrap_or(0.0);
        eprintln!(
            "walked {} steps, {:.3} m, in {} frames ({:.2} s of gait); min margin {:.4} m (limit {:.4} m); {} vetoes; {} restarts; {:.2} s wall, {}",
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
    Ok(())
}

fn plot(dir: &Path, reference: Option<&Path>) -> Result<bool, Failure> {
    let reference = reference.map(iziman::plot::read_reference).transpose().map_err(|e| Failure::Input(e.into()))?;
    let written = iziman::plot::plot_run(dir, reference.as_ref()).map_err(|e| match e {
        iziman::plot::PlotError::Read(_) => Failure::Input(e.into()),
        e => Failure::Run(e.into()),
    })?;
    for p in written {
        println!("{}", p.display());
    }
    Ok(true)
}

fn inspect(dir: &Path, frame: Option<u64>, json: bool, chrome: Option<&Path>) -> Result<bool, Failure> {
    let input = |e: iziman::inspect::InspectError| Failure::Input(e.into());
    if let Some(path) = chrome {
        let doc = iziman::inspect::chrome(dir).map_err(input)?;
        let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "trace.json".into());
        iziman::output::write_atomic(parent, &name, doc.to_string().as_bytes())
            .map_err(|e| Failure::Run(anyhow::Error::new(e).context(format!("cannot write {}", path.display()))))?;
        eprintln!("wrote {}", path.display());
        return Ok(true);
    }
    if let Some(n) = frame {
        let lines = iziman::inspect::frame_lines(dir, n).map_err(input)?;
        if json {
            println!("{}", serde_json::to_string_pretty(&lines).map_err(|e| Failure::Run(e.into()))?);
        } else {
            for l in &lines {
                let what = if l.message == "close" {
                    format!(
                        "end of {} {}",
                        l.span.get("name").and_then(|v| v.as_str()).unwrap_or("span"),
                        serde_json::Value::Object(l.fields.clone())
                    )
                } else {
                    format!("{} {}", l.message, serde_json::Value::Object(l.fields.clone()))
                };
                println!("{:.6}  {:<16} {}", l.t, l.role, what);
            }
            println!("{} lines for frame {n}", lines.len());
        }
        return Ok(true);
    }
    let r = iziman::inspect::report(dir).map_err(input)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&r).map_err(|e| Failure::Run(e.into()))?);
    } else {
        print!("{}", iziman::inspect::render(&r));
    }
    Ok(true)
}

/// Starts this process's tracing for a run into `out` (a fresh `out/trace/`).
fn start_trace(out: &Path, role: &str, run: &str, log: Option<&str>, trace: &str) -> iziman::trace::TraceGuard {
    let dir = out.join("trace");
    let _ = std::fs::remove_dir_all(&dir);
    iziman::trace::init(role, run, log, (trace != "off").then_some(dir.as_path()), Some(trace))
}

fn check(dir: &Path, json: bool) -> Result<bool, Failure> {
    let findings = iziman::check::check_dir(dir).map_err(|e| Failure::Input(e.into()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&findings).map_err(|e| Failure::Run(e.into()))?);
    } else if findings.is_empty() {
        println!("{}: every invariant holds", dir.display());
    } else {
        for f in &findings {
            println!("frame {:>5}  invariant {}  {}  (value {})", f.frame, f.invariant, f.what, f.value);
        }
        println!("{} violations", findings.len());
    }
    Ok(findings.is_empty())
}

fn zmp(dir: &Path, speeds: &[f64], gravity: f64, json: bool) -> Result<bool, Failure> {
    let bad = |what: String| Failure::Input(anyhow::anyhow!(what));
    if let Some(s) = speeds.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(bad(format!("invalid --speeds {s}: every speed must be a finite number > 0")));
    }
    if !(gravity.is_finite() && gravity > 0.0) {
        return Err(bad(format!("invalid --gravity {gravity}: expected a finite number > 0")));
    }
    let rows = iziman::check::read_trajectory(dir).map_err(|e| Failure::Input(e.into()))?;
    let text = std::fs::read_to_string(dir.join("summary.json"))
        .map_err(|e| bad(format!("cannot read {}: {e}", dir.join("summary.json").display())))?;
    let summary: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(format!("summary.json: {e}")))?;
    let num = |a: &str, b: &str| {
        let v = if b.is_empty() { &summary[a] } else { &summary[a][b] };
        v.as_f64().ok_or_else(|| bad(format!("summary.json: missing {a}.{b}")))
    };
    let (fb, min, dt) = (num("walker", "foot_breadth_m")?, num("gait", "min_margin_m")?, num("dt_s", "")?);
    let table = iziman::zmp::acceptance(&rows, fb, min, dt, gravity, speeds);
    if json {
        println!("{}", serde_json::to_string_pretty(&table).map_err(|e| Failure::Run(e.into()))?);
    } else {
        println!("{}: {} frames, dt {dt} s, min_margin {min} m", dir.display(), rows.len());
        println!("  speed   dt (s)   min ZMP margin (m)   min stop margin (m)   vetoed frames   zmp accepts");
        for a in &table {
            println!(
                "  {:>5}  {:>7.4}  {:>19.5}  {:>20.5}  {:>14}   {}",
                a.speed,
                a.dt_s,
                a.min_zmp_margin_m,
                a.min_stop_margin_m,
                a.vetoed_frames,
                if a.accepted { "yes" } else { "no" }
            );
        }
    }
    Ok(true)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Command::Agent(args) = cli.command {
        return iziman::host::run_agent_args(args);
    }
    if !matches!(cli.command, Command::Run { .. }) {
        // `run` sets up its own tracing once it knows the run directory.
        let _ = tracing_subscriber::fmt()
            .with_env_filter(cli.log.clone().map(tracing_subscriber::EnvFilter::new).unwrap_or_else(|| {
                tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into())
            }))
            .with_writer(std::io::stderr)
            .try_init();
    }
    let result = match &cli.command {
        Command::Run { config, out, seed, in_process, trace, no_plots, reference, quiet } => {
            let reference = match reference.as_deref().map(iziman::plot::read_reference).transpose() {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            run(config, out, *seed, *in_process, cli.log.as_deref(), trace, *quiet).and_then(|_| {
                if !*no_plots {
                    iziman::plot::plot_run(out, reference.as_ref())
                        .map_err(|e| Failure::Run(anyhow::Error::new(e).context("cannot draw the plots")))?;
                }
                if !*quiet {
                    let plots = if *no_plots { String::new() } else { format!(", {}/plots/", out.display()) };
                    eprintln!("files: {0}/trajectory.csv, {0}/summary.json, {0}/trace/{plots}", out.display());
                }
                Ok(true)
            })
        }
        Command::Plot { dir, reference } => plot(dir, reference.as_deref()),
        Command::Check { dir, json } => check(dir, *json),
        Command::Zmp { dir, speeds, gravity, json } => zmp(dir, speeds, *gravity, *json),
        Command::Compare { dirs, json } => {
            let dirs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
            iziman::compare::compare(&dirs).map_err(|e| Failure::Input(e.into())).and_then(|f| {
                if *json {
                    println!("{}", serde_json::to_string_pretty(&f).map_err(|e| Failure::Run(e.into()))?);
                } else {
                    print!("{}", iziman::compare::render(&f));
                }
                Ok(true)
            })
        }
        Command::Inspect { dir, frame, json, chrome } => inspect(dir, *frame, *json, chrome.as_deref()),
        Command::Agent(_) => unreachable!("handled above"),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(Failure::Input(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
        Err(Failure::Interrupted) => {
            eprintln!("interrupted: every agent stopped; the run directory is marked incomplete");
            ExitCode::from(130)
        }
    }
}
