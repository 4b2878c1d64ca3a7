//! The `iziman` command line: one file per group of subcommands. `src/main.rs` only calls
//! [`main`].

/// Prints a line on standard output, through [`write_out`]: a reader that went away (`| head`)
/// ends the output quietly instead of a panic.
macro_rules! outln {
    ($($t:tt)*) => { $crate::cli::write_out(format_args!("{}\n", format_args!($($t)*))) };
}
/// Prints on standard output without a newline, as [`outln!`].
macro_rules! out {
    ($($t:tt)*) => { $crate::cli::write_out(format_args!($($t)*)) };
}

mod failure;
mod inspect;
mod output;
mod run;
mod tools;

/// Set once standard output failed (its reader closed the pipe): nothing more is written to it.
static STDOUT_GONE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Writes to standard output; after the first failure (a broken pipe), writes nothing more. The
/// command still ends with its own exit code.
pub(crate) fn write_out(args: std::fmt::Arguments) {
    use std::io::Write;
    use std::sync::atomic::Ordering;
    if STDOUT_GONE.load(Ordering::Relaxed) {
        return;
    }
    let mut o = std::io::stdout().lock();
    if o.write_fmt(args).and_then(|()| o.flush()).is_err() {
        STDOUT_GONE.store(true, Ordering::Relaxed);
    }
}

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use failure::Failure;
use tools::ExportFormat;

/// Statically stable biped gaits from cooperating particle swarms (IZIMAN).
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log filter in `RUST_LOG` syntax (e.g. `iziman=debug`); overrides `RUST_LOG`.
    #[arg(long, global = true, value_parser = log_filter)]
    log: Option<String>,
}

#[derive(Debug, Subcommand)]
/// The subcommands.
pub enum Command {
    /// Generate a walk and write `trajectory.csv` and `summary.json` into a run directory.
    ///
    /// Example: iziman run config/walk.toml --out runs/walk --seed 7
    Run {
        /// Configuration file (TOML). Defaults to `config/walk.toml` in the current directory,
        /// else the default walk built into the binary.
        #[arg(default_value = DEFAULT_CONFIG)]
        config: PathBuf,
        /// Output directory: new, empty or a previous run directory, which the run replaces;
        /// anything else is refused before the walk starts.
        #[arg(long)]
        out: PathBuf,
        /// Override the configuration's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override one configuration value, as a dotted key and a TOML value: `--set gait.steps=4`,
        /// `--set swarm.particles=100`, `--set stability.model=static` (repeatable, applied in
        /// order, validated as the file is).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Run every agent in this process instead of one process per agent.
        #[arg(long)]
        in_process: bool,
        /// Filter of the JSON traces in `DIR/trace` (`RUST_LOG` syntax; `off` writes none).
        #[arg(long, default_value = crate::runtime::trace::DEFAULT_TRACE_FILTER, value_parser = log_filter)]
        trace: String,
        /// Do not write `DIR/plots/`.
        #[arg(long)]
        no_plots: bool,
        /// No progress bar and no closing summary.
        #[arg(long, short)]
        quiet: bool,
        /// Normative joint angles to draw behind the joint curves: `builtin` (Schwartz et al.
        /// 2008, shipped in `data/normative/`) or a CSV file of `percent,joint,mean,sd`.
        #[arg(long, value_name = "FILE")]
        reference: Option<PathBuf>,
    },
    /// Print the effective configuration as TOML: every field with the value a run would use
    /// (defaults filled in and marked), its range and what it does. The output loads as the same
    /// configuration. Values the chosen model never reads are warned about on stderr.
    ///
    /// Examples: iziman config; iziman config config/human.toml --set gait.steps=4 > mine.toml;
    /// iziman config --schema > iziman.schema.json
    Config {
        /// Configuration file (TOML); defaults as for `run`.
        #[arg(default_value = DEFAULT_CONFIG)]
        config: PathBuf,
        /// Override one configuration value, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the file's JSON Schema instead (for editors that complete and check TOML).
        #[arg(long)]
        schema: bool,
    },
    /// Draw the plots of a run into `DIR/plots/` (SVG, and PNG with `--png`): joint angles over the
    /// gait cycle, the COM path over the footprints, the COM against time, side-view stick figures
    /// per step, the search's convergence.
    ///
    /// Example: iziman plot runs/walk --reference lab/normative.csv
    Plot {
        /// The run directory.
        dir: PathBuf,
        /// Also write each plot as PNG (twice the SVG's size), beside the SVG.
        #[arg(long)]
        png: bool,
        /// Normative joint angles to draw behind the joint curves: `builtin` (Schwartz et al.
        /// 2008, shipped in `data/normative/`) or a CSV file of `percent,joint,mean,sd`.
        #[arg(long, value_name = "FILE")]
        reference: Option<PathBuf>,
    },
    /// Export the walker and its walk for a simulator or a robot.
    ///
    /// `--to urdf` or `mjcf`: the walker as a robot model (links with masses, centres of mass and
    /// inertias from its anthropometry; joints in chain order with axes, limits and the gait's
    /// speed limit; box feet). `--to csv`: the joint trajectories in radians under the models'
    /// joint names, with the pelvis's position and orientation, at the walk's frame rate or
    /// `--rate` ticks per second. `--to servo`: goal positions per control tick for the
    /// configuration's `[servo]` map (AX-12 by default), refused naming the tick and the joint
    /// where a servo cannot follow. `--to mcap`: one MCAP file of ROS 2 messages (the URDF on
    /// /robot_description, sensor_msgs/JointState on /joint_states, the pelvis on /tf, markers for
    /// the COM, the ZMP, the support polygon and the footsteps on /markers), for Foxglove and
    /// `ros2 bag`.
    ///
    /// Examples: iziman export runs/walk --to urdf --out walker.urdf;
    /// iziman export runs/walk --to mcap --out walk.mcap;
    /// iziman export runs/walk --to csv --rate 100 --out joints.csv;
    /// iziman export runs/walk --to servo --rate 50 --config my-robot.toml
    Export {
        /// The run directory.
        dir: PathBuf,
        /// What to write: urdf, mjcf, csv, servo or mcap.
        #[arg(long, value_name = "FORMAT")]
        to: ExportFormat,
        /// Where to write it (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Control rate, ticks per second (csv, servo; default: the walk's frame rate).
        #[arg(long)]
        rate: Option<f64>,
        /// A configuration whose `[servo]` section maps the joints to servos (servo).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Write the walk as a moving picture: one self-contained HTML page (no network) with the
    /// walker's side, front and top views, the COM, the ZMP and the support polygon, play/pause
    /// and a frame slider. Open it in any browser; `#frame=40` in the address shows frame 40,
    /// `#play` starts playing.
    ///
    /// Example: iziman view runs/walk (writes runs/walk/view.html)
    View {
        /// The run directory.
        dir: PathBuf,
        /// Where to write the page (default `DIR/view.html`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Check a run directory against every invariant of a valid gait; exit 0 only when all hold.
    ///
    /// Example: iziman check runs/walk
    Check {
        /// The run directory.
        dir: PathBuf,
        /// Print the findings as JSON.
        #[arg(long)]
        json: bool,
        /// Check the frames a failed run committed (`trajectory.partial.csv`): every per-frame
        /// invariant, not the whole walk's.
        #[arg(long)]
        partial: bool,
    },
    /// Compare written walks side by side: COM path, joint curves, margins, time.
    ///
    /// Example: iziman compare runs/walk runs/classical
    Compare {
        /// Two or more run directories.
        #[arg(num_args = 1.., required = true)]
        dirs: Vec<PathBuf>,
        /// Compare each run's mean stride with normative gait data: `builtin` (Schwartz et al.
        /// 2008, shipped in `data/normative/`) or a CSV file of `percent,joint,mean,sd`. Adds
        /// per leg and joint r, RMS difference and range of motion, and speed, cadence, step
        /// length, stance, swing and double-support shares.
        #[arg(long, value_name = "builtin|FILE")]
        reference: Option<PathBuf>,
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
        /// Gravity, m/s² (default: the walk's own, `summary.json`'s `stability.gravity_m_s2`).
        #[arg(long)]
        gravity: Option<f64>,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Play a written walk in the MuJoCo physics engine, at its own timing, on a model generated
    /// from the walker's anthropometry: joints servoed to the plan with its inverse-dynamics
    /// torques fed forward, no balance feedback. Exit 0 when the walker stays upright, 1 when it
    /// falls; the report also says whether GAIT.md invariant 12 holds (upright, and the loaded
    /// feet slipping less than 1 % of a foot length). MuJoCo is installed from PyPI on first use.
    ///
    /// Examples: iziman sim runs/walk; iziman sim runs/walk --speed 0.1 --friction 0.6
    Sim {
        /// The run directory.
        dir: PathBuf,
        /// Speed factor, from 0.05 to 20 (1 = the walk's own timing; 0.5 = twice as slowly).
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        speed: f64,
        /// Sole-floor friction coefficient.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        friction: f64,
        /// Multiply every simulated segment mass (the servos keep the planner's).
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        mass_scale: f64,
        /// Multiply the servos' stiffness and damping.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        stiffness: f64,
        /// A foot counts as loaded, and its slip is measured, from this share of the body's
        /// weight on its sole (0.001 to 0.5).
        #[arg(long, default_value_t = crate::tools::sim::DEFAULT_LOADED, allow_negative_numbers = true)]
        loaded: f64,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Report what happened in a run: per-step timeline, vetoes by reason, time per agent,
    /// restarts, rejected messages (from the traces in `DIR/trace`).
    ///
    /// Examples: iziman inspect runs/walk; iziman inspect runs/walk --frame 40;
    /// iziman inspect runs/walk --frame 40 --joint l_knee;
    /// iziman inspect runs/walk --json; iziman inspect runs/walk --chrome walk.trace.json
    Inspect {
        /// The run directory.
        dir: PathBuf,
        /// Show everything that happened for this frame, across all agents, in order.
        #[arg(long)]
        frame: Option<u64>,
        /// With `--frame`: the story of one joint (`l_hip`, `l_knee`, `l_ankle`, `r_hip`, …) in that
        /// frame — its swarm's best per round, controller commands, arbitration, the frame's
        /// vetoes, the projection onto the plan, the committed value. Needs `--trace debug` on the run.
        #[arg(long, requires = "frame")]
        joint: Option<String>,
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
    Agent(crate::runtime::host::AgentArgs),
    /// The janitor of a multi-process run: cleans up after its launcher if the launcher is
    /// killed (started by `iziman run`; reads the launcher's pipe on standard input).
    #[command(hide = true)]
    Janitor {
        /// The run's prefix.
        #[arg(long)]
        prefix: String,
    },
}

/// A `--log` or `--trace` filter, refused (exit 2) unless every directive parses: `RUST_LOG`
/// would skip a bad one with a warning, but a filter typed on the command line is meant whole.
fn log_filter(s: &str) -> Result<String, String> {
    tracing_subscriber::EnvFilter::builder()
        .parse(s)
        .map(|_| s.to_string())
        .map_err(|e| format!("{e} (expected RUST_LOG syntax: `info`, `iziman=debug`, `off`, ...)"))
}

/// The `iziman` program: parses the command line, runs the subcommand, maps the outcome to the
/// exit code (0 success, 1 failure or findings, 2 bad input, 130 interrupted).
pub fn main() -> ExitCode {
    // A Ctrl-C or SIGTERM ends any command at any moment (a run in order, once it has validated
    // its configuration), even one started with them ignored or blocked.
    crate::runtime::signals::default_actions();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap suggests close names itself; a short typo (`rn`) is below its threshold.
            let typed = match e.get(clap::error::ContextKind::InvalidSubcommand) {
                Some(clap::error::ContextValue::String(t)) => Some(t.clone()),
                _ => None,
            };
            let suggested = e.get(clap::error::ContextKind::SuggestedSubcommand).is_some();
            let hint = typed.filter(|_| !suggested).and_then(|t| nearest_command(&t));
            let _ = e.print();
            if let Some(name) = hint {
                eprintln!("\n  did you mean `iziman {name}`?");
            }
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match cli.command {
        Command::Agent(args) => return crate::runtime::entry::run_agent_args(args),
        Command::Janitor { prefix } => return crate::runtime::launcher::janitor(&prefix),
        _ => {}
    }
    if !matches!(cli.command, Command::Run { .. }) {
        // `run` sets up its own tracing once it knows the run directory.
        let _ = tracing_subscriber::fmt()
            .with_env_filter(cli.log.clone().map(tracing_subscriber::EnvFilter::new).unwrap_or_else(|| {
                tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into())
            }))
            .with_writer(std::io::stderr)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .try_init();
    }
    if matches!(cli.command, Command::Plot { .. } | Command::View { .. } | Command::Export { .. })
        || matches!(cli.command, Command::Inspect { chrome: Some(_), .. })
    {
        // These write files and have no stop of their own: a signal removes what they are
        // writing and ends them (exit 130).
        crate::runtime::signals::remove_pending_on_signal();
    }
    let result = match &cli.command {
        Command::Run { config, out, seed, set, in_process, trace, no_plots, reference, quiet } => {
            let config = &default_config(config);
            run::command(&run::RunArgs {
                config,
                out,
                seed: *seed,
                overrides: set,
                in_process: *in_process,
                log: cli.log.as_deref(),
                trace,
                no_plots: *no_plots,
                reference: reference.as_ref(),
                quiet: *quiet,
            })
        }
        Command::Config { config, set, schema } => tools::config(&default_config(config), set, *schema),
        Command::View { dir, out } => tools::view(dir, out.as_deref()),
        Command::Export { dir, to, out, rate, config } => {
            tools::export(dir, *to, out.as_deref(), *rate, config.as_deref())
        }
        Command::Plot { dir, reference, png } => tools::plot(dir, reference.as_deref(), *png),
        Command::Check { dir, json, partial } => tools::check(dir, *json, *partial),
        Command::Zmp { dir, speeds, gravity, json } => tools::zmp(dir, speeds, *gravity, *json),
        Command::Compare { dirs, reference, json } => tools::compare(dirs, reference.as_deref(), *json),
        Command::Sim { dir, speed, friction, mass_scale, stiffness, loaded, json } => {
            let o = crate::tools::sim::SimOptions {
                speed: *speed,
                friction: *friction,
                mass_scale: *mass_scale,
                stiffness: *stiffness,
                loaded: *loaded,
            };
            tools::sim(dir, &o, *json)
        }
        Command::Inspect { dir, frame, joint, json, chrome } => {
            inspect::inspect(dir, *frame, joint.as_deref(), *json, chrome.as_deref())
        }
        Command::Agent(_) | Command::Janitor { .. } => unreachable!("handled above"),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(Failure::Input(e)) => {
            eprintln!("error: {}", chain_text(&e));
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("error: {}", chain_text(&e));
            ExitCode::from(1)
        }
        Err(Failure::Interrupted(what)) => {
            eprintln!("interrupted: {what}");
            ExitCode::from(130)
        }
    }
}

/// The default configuration of `iziman run`.
const DEFAULT_CONFIG: &str = "config/walk.toml";

/// The configuration to load: the one given, or, for the default when the current directory has
/// no `config/walk.toml`, the copy built into the binary (so that a walk needs no repository at
/// hand).
fn default_config(given: &std::path::Path) -> PathBuf {
    if given == std::path::Path::new(DEFAULT_CONFIG) && !given.exists() {
        return PathBuf::from(crate::config::BUILTIN);
    }
    given.to_path_buf()
}

/// An error and its causes, each once: a cause whose text its parent already carries (a
/// `thiserror` message that names its source) is not repeated.
pub(crate) fn chain_text(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// The subcommand within two edits of `typed` (a typo such as `rn` for `run`), when one is.
fn nearest_command(typed: &str) -> Option<String> {
    use clap::CommandFactory;
    let distance = |a: &str, b: &str| {
        let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
        let mut row: Vec<usize> = (0..=b.len()).collect();
        for i in 1..=a.len() {
            let mut prev = row[0];
            row[0] = i;
            for j in 1..=b.len() {
                let cur = row[j];
                row[j] = (row[j] + 1).min(row[j - 1] + 1).min(prev + usize::from(a[i - 1] != b[j - 1]));
                prev = cur;
            }
        }
        row[b.len()]
    };
    Cli::command()
        .get_subcommands()
        .filter(|c| !c.is_hide_set())
        .map(|c| (distance(typed, c.get_name()), c.get_name().to_string()))
        .filter(|(d, _)| *d <= 2)
        .min()
        .map(|(_, name)| name)
}
