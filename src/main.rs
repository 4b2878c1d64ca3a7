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

fn run(config_path: &Path, out: &Path, seed: Option<u64>, in_process: bool, log: Option<&str>) -> Result<(), Failure> {
    let mut cfg = config::load(config_path).map_err(|e: ConfigError| Failure::Input(e.into()))?;
    if let Some(s) = seed {
        cfg.seed = s;
    }
    let start = Instant::now();
    let (walk, info) = if in_process {
        let walk = iziman::runtime::run_in_process(&cfg)
            .map_err(|e| Failure::Run(anyhow::Error::new(e).context("the walk failed")))?;
        (walk, RunInfo::in_process(start.elapsed().as_secs_f64()))
    } else {
        let opts = LaunchOptions {
            config_path: config_path.to_path_buf(),
            seed,
            log: log.map(String::from),
            exe_dir: launcher::exe_dir(),
        };
        launcher::check_programs(&cfg, &opts).map_err(|e| Failure::Input(anyhow::anyhow!(e)))?;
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
    let min_margin = walk.frames.iter().map(|f| f.eval.margin).fold(f64::INFINITY, f64::min);
    eprintln!(
        "walked {} steps in {} frames ({:.3} s simulated), min margin {:.5} m, {} vetoes, {} restarts, {:.3} s wall ({}); wrote {}",
        walk.steps.len(),
        walk.frames.len(),
        (walk.frames.len() - 1) as f64 * cfg.gait.dt,
        min_margin,
        walk.stats.total_vetoes(),
        info.restarts,
        info.wall_s,
        info.mode,
        out.display()
    );
    Ok(())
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Command::Agent(args) = cli.command {
        return iziman::host::run_agent_args(args);
    }
    let filter = cli
        .log
        .clone()
        .map(tracing_subscriber::EnvFilter::new)
        .unwrap_or_else(|| tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let result = match &cli.command {
        Command::Run { config, out, seed, in_process } => {
            run(config, out, *seed, *in_process, cli.log.as_deref()).map(|_| true)
        }
        Command::Check { dir, json } => check(dir, *json),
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
