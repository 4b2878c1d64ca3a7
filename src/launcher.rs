//! The launcher and supervisor of a multi-process run (tokio).
//!
//! It makes a fresh iceoryx2 prefix, opens its own ports, spawns the eight agent processes named
//! by the `[launch]` section and one per `[[controller]]` (each in its own process group, with the parent-death signal set to
//! SIGKILL so that none outlives the launcher, even when the launcher is SIGKILLed), waits until
//! each says hello, starts the coordinator, keeps the journal of committed frames it streams, and
//! supervises:
//! - an agent that exits, or that the coordinator reports silent past `launch.deadline_ms`, is
//!   killed if need be and started again, at most `launch.max_restarts` times within
//!   `launch.restart_window_s`; the coordinator then searches the interrupted frame again, and a
//!   restarted coordinator replays the journal first, so the walk is the one an undisturbed run
//!   makes;
//! - a controller is supervised alike, but with a restart window of its own: past it the
//!   controller is disabled (stopped, never restarted) and the walk goes on without it;
//! - Ctrl-C or SIGTERM stops the run.
//!
//! The stop ladder, here and at the end of every run: `Stop` to every agent, `launch.grace_ms`
//! to exit, SIGTERM, the same grace again, SIGKILL, and a wait for every child (no zombies).
//! Then the run's files are removed from `/dev/shm` and iceoryx2's root.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tracing::{info, warn};

use crate::agents::coordinator::Walk;
use crate::config::{Pinning, RunConfig};
use crate::gait::Model;
use crate::host::{controller_index, role_name};
use crate::kinematics::JointId;
use crate::protocol::{Control, ControlKind, Msg, Record};
use crate::transport::{self, CONTROLLERS, COORDINATOR, Inlet, LAUNCHER, Outlet, Transport, TransportError};

/// What a user controls from the command line.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The configuration file (passed on to every agent).
    pub config_path: PathBuf,
    /// Seed override.
    pub seed: Option<u64>,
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
    pub processes: Vec<(String, u32, Option<u64>)>,
    /// Restarts made.
    pub restarts: u64,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// Seconds from the coordinator's start to its last frame (no process start-up or stop).
    pub walk_s: f64,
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
    /// An agent did not say hello in time.
    #[error("agent {0} did not become ready within launch.ready_timeout_ms")]
    NotReady(String),
    /// The restart policy ran out.
    #[error("agent {agent} failed again after {restarts} restarts within launch.restart_window_s; giving up")]
    RestartsExhausted {
        /// The agent.
        agent: String,
        /// Restarts in the window.
        restarts: usize,
    },
    /// The coordinator reported a failed walk.
    #[error("the walk failed in the coordinator (error code {code}) after {frames} frames; see its log above")]
    WalkFailed {
        /// `WalkError::code`.
        code: u64,
        /// Frames committed.
        frames: u64,
    },
    /// The journal is inconsistent.
    #[error("journal: {0}")]
    Journal(String),
    /// Ctrl-C or SIGTERM.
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

struct Exit {
    slot: usize,
    generation: u32,
}

struct Children {
    /// The core every agent is pinned to, if any.
    cpu: Option<usize>,
    /// By slot (the launcher's own slot stays empty).
    pids: Vec<Option<u32>>,
    generation: Vec<u32>,
    /// Controllers stopped for good after too many failures.
    disabled: Vec<bool>,
    exits: mpsc::UnboundedSender<Exit>,
    alive: usize,
    started: Vec<(String, u32)>,
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) has no memory-safety preconditions; a stale pid is at worst ESRCH.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// Every agent slot of a run: the built-in agents, then the controllers.
pub fn slots(cfg: &RunConfig) -> Vec<usize> {
    (0..LAUNCHER).chain(CONTROLLERS..CONTROLLERS + cfg.controllers.len()).collect()
}

fn command(cfg: &RunConfig, opts: &LaunchOptions, prefix: &str, slot: usize) -> (PathBuf, Vec<String>) {
    let spec = match slot {
        s if s < 6 => cfg.launch.joints.get(JointId::ALL[s].name()).unwrap_or(&cfg.launch.swarm).clone(),
        6 => cfg.stability_command(),
        COORDINATOR => cfg.launch.coordinator.clone(),
        s => cfg.controllers[s - CONTROLLERS].command.clone(),
    };
    let mut program = if spec[0].contains('/') { PathBuf::from(&spec[0]) } else { opts.exe_dir.join(&spec[0]) };
    let mut args: Vec<String> = spec[1..].to_vec();
    // `cargo run` builds only the `iziman` binary: when a built-in agent binary is not beside it,
    // the same agent runs as `iziman agent`.
    let builtin = ["iziman-swarm", "iziman-stability", "iziman-zmp", "iziman-coordinator", crate::runtime::CLASSICAL]
        .contains(&spec[0].as_str());
    if builtin
        && !program.exists()
        && let Ok(me) = std::env::current_exe()
    {
        program = me;
        args.insert(0, "agent".into());
    }
    let config = std::fs::canonicalize(&opts.config_path).unwrap_or_else(|_| opts.config_path.clone());
    args.extend([
        "--prefix".into(),
        prefix.into(),
        "--config".into(),
        config.display().to_string(),
        "--slot".into(),
        slot.to_string(),
    ]);
    if let Some(s) = opts.seed {
        args.extend(["--seed".into(), s.to_string()]);
    }
    if let Some(l) = &opts.log {
        args.extend(["--agent-log".into(), l.clone()]);
    }
    if let Some(d) = &opts.trace_dir {
        args.extend(["--trace-dir".into(), d.display().to_string(), "--trace-log".into(), opts.trace_filter.clone()]);
    }
    (program, args)
}

impl Children {
    fn spawn(&mut self, cfg: &RunConfig, opts: &LaunchOptions, prefix: &str, slot: usize) -> Result<(), LaunchError> {
        let (program, args) = command(cfg, opts, prefix, slot);
        let mut cmd = tokio::process::Command::new(&program);
        cmd.args(&args).stdin(std::process::Stdio::null()).kill_on_drop(true);
        let cpu = self.cpu;
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                if let Some(cpu) = cpu {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(cpu, &mut set);
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                }
                // Its own process group: a Ctrl-C at the terminal reaches the launcher only, which
                // then stops the agents in order. The parent-death signal kills the agent if the
                // launcher dies, however it dies.
                libc::setpgid(0, 0);
                // Variadic: the signal must travel as an unsigned long.
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong);
                Ok(())
            });
        }
        let mut child =
            cmd.spawn().map_err(|error| LaunchError::Spawn { program: program.display().to_string(), error })?;
        let pid = child.id().unwrap_or(0);
        self.generation[slot] += 1;
        self.pids[slot] = Some(pid);
        self.alive += 1;
        self.started.push((role_name(cfg, slot), pid));
        let (tx, generation) = (self.exits.clone(), self.generation[slot]);
        tokio::spawn(async move {
            let _ = child.wait().await;
            let _ = tx.send(Exit { slot, generation });
        });
        info!(agent = role_name(cfg, slot), pid, "agent started");
        Ok(())
    }
}

/// By slot; the launcher's own slot has none.
struct Ports {
    to: Vec<Option<Outlet>>,
    from: Vec<Option<Inlet>>,
    seq: u64,
}

impl Ports {
    fn send(&mut self, slot: usize, msg: &Msg) -> Result<(), TransportError> {
        self.seq += 1;
        match &self.to[slot] {
            Some(o) => o.send(LAUNCHER, self.seq, msg),
            None => Ok(()),
        }
    }
}

/// Runs a walk with every agent in its own process.
pub fn run(cfg: &RunConfig, opts: &LaunchOptions) -> Result<LaunchOutcome, LaunchFailure> {
    let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            return Err(LaunchFailure {
                error: LaunchError::Spawn { program: "tokio runtime".into(), error: e },
                journal: Vec::new(),
                prefix: String::new(),
            });
        }
    };
    let stale = transport::cleanup_stale_runs();
    if stale > 0 {
        info!(files = stale, "removed the files of earlier runs whose launcher died");
    }
    let prefix = opts.prefix.clone();
    let result = rt.block_on(supervise(cfg, opts, &prefix)).map_err(|mut f| {
        f.prefix = prefix.clone();
        f
    });
    drop(rt);
    let removed = transport::cleanup_prefix(&prefix);
    info!(prefix, removed, "run files removed");
    result
}

async fn supervise(cfg: &RunConfig, opts: &LaunchOptions, prefix: &str) -> Result<LaunchOutcome, LaunchFailure> {
    let mut journal: Vec<Record> = Vec::new();
    let (exit_tx, mut exit_rx) = mpsc::unbounded_channel();
    let cpu = match cfg.launch.pin {
        // SAFETY: sched_getcpu has no preconditions; it returns -1 on failure.
        Pinning::OneCore => usize::try_from(unsafe { libc::sched_getcpu() }).ok(),
        Pinning::None => None,
    };
    let n = CONTROLLERS + cfg.controllers.len();
    let mut children = Children {
        cpu,
        pids: vec![None; n],
        generation: vec![0; n],
        disabled: vec![false; n],
        exits: exit_tx,
        alive: 0,
        started: Vec::new(),
    };
    let stop_bridge = Arc::new(AtomicBool::new(false));
    let opened = Transport::new(prefix, LAUNCHER, "launcher").and_then(|t| open_ports(&t, cfg).map(|p| (t, p)));
    let (t, mut ports) = match opened {
        Ok(tp) => tp,
        Err(e) => return Err(LaunchFailure { error: e.into(), journal, prefix: prefix.into() }),
    };
    // The wake-up bridge: iceoryx2 listeners block, so one lives on its own thread and turns
    // wake-ups into channel messages for this task.
    let (wake_tx, mut wake_rx) = mpsc::unbounded_channel::<()>();
    let bridge = {
        let (prefix, stop) = (prefix.to_string(), stop_bridge.clone());
        std::thread::spawn(move || {
            let Ok(t) = Transport::new(&prefix, LAUNCHER, "launcher-wake") else { return };
            let Ok(w) = t.wakeup() else { return };
            let _ = wake_tx.send(());
            while !stop.load(Ordering::Relaxed) {
                match w.wait(Duration::from_millis(100)) {
                    Ok(true) => {
                        if wake_tx.send(()).is_err() {
                            return;
                        }
                    }
                    Ok(false) => {}
                    Err(_) => return,
                }
            }
        })
    };
    let mut walk_s = 0.0;
    let outcome =
        drive(cfg, opts, prefix, &t, &mut ports, &mut journal, &mut children, &mut exit_rx, &mut wake_rx, &mut walk_s)
            .await;
    // Peak memory of every agent still alive, read before it goes.
    let mut peak_rss_kb = std::collections::BTreeMap::new();
    for pid in children.pids.iter().flatten() {
        if let Some(kb) = peak_rss(*pid) {
            peak_rss_kb.insert(*pid, kb);
        }
    }
    // The stop ladder, whatever happened.
    let grace = Duration::from_millis(cfg.launch.grace_ms);
    for slot in slots(cfg) {
        let _ = ports.send(slot, &Msg::Control(Control::new(ControlKind::Stop, slot as u8, 0)));
    }
    for sig in [None, Some(libc::SIGTERM), Some(libc::SIGKILL)] {
        if let Some(sig) = sig {
            for pid in children.pids.iter().flatten() {
                signal(*pid, sig);
            }
        }
        let until = tokio::time::Instant::now() + grace;
        while children.alive > 0 {
            match tokio::time::timeout_at(until, exit_rx.recv()).await {
                Ok(Some(e)) => {
                    children.alive -= 1;
                    if children.generation[e.slot] == e.generation {
                        children.pids[e.slot] = None;
                    }
                }
                _ => break,
            }
        }
        if children.alive == 0 {
            break;
        }
    }
    stop_bridge.store(true, Ordering::Relaxed);
    let _ = bridge.join();
    drop(ports);
    drop(t);
    match outcome {
        Ok(restarts) => {
            let walk = Walk::from_journal(&Model::new(cfg), &journal).map_err(|e| LaunchFailure {
                error: LaunchError::Journal(e.to_string()),
                journal: journal.clone(),
                prefix: prefix.into(),
            })?;
            let processes = children
                .started
                .iter()
                .map(|(role, pid)| (role.clone(), *pid, peak_rss_kb.get(pid).copied()))
                .collect();
            Ok(LaunchOutcome { walk, processes, restarts, prefix: prefix.into(), walk_s })
        }
        Err(error) => Err(LaunchFailure { error, journal, prefix: prefix.into() }),
    }
}

fn open_ports(t: &Transport, cfg: &RunConfig) -> Result<Ports, TransportError> {
    let mut ports = Ports { to: Vec::new(), from: Vec::new(), seq: 0 };
    for slot in 0..CONTROLLERS + cfg.controllers.len() {
        let live = slot != LAUNCHER;
        ports.to.push(if live { Some(t.outlet(slot)?) } else { None });
        ports.from.push(if live { Some(t.inlet(slot)?) } else { None });
    }
    Ok(ports)
}

#[allow(clippy::too_many_arguments)]
async fn drive(
    cfg: &RunConfig,
    opts: &LaunchOptions,
    prefix: &str,
    t: &Transport,
    ports: &mut Ports,
    journal: &mut Vec<Record>,
    children: &mut Children,
    exit_rx: &mut mpsc::UnboundedReceiver<Exit>,
    wake_rx: &mut mpsc::UnboundedReceiver<()>,
    walk_s: &mut f64,
) -> Result<u64, LaunchError> {
    let mut walk_start = Instant::now();
    let mut progress = crate::progress::Progress::new(cfg.gait.steps, opts.progress);
    let all = slots(cfg);
    for &slot in &all {
        children.spawn(cfg, opts, prefix, slot)?;
    }
    let ready_timeout = Duration::from_millis(cfg.launch.ready_timeout_ms);
    let mut awaiting: Vec<Option<Instant>> =
        (0..children.pids.len()).map(|s| (s != LAUNCHER).then(|| Instant::now() + ready_timeout)).collect();
    // Controllers have a restart window each; past it a controller is disabled, not the run.
    let mut controller_restarts: Vec<Vec<Instant>> = vec![Vec::new(); cfg.controllers.len()];
    let mut started = false;
    let mut restarts: Vec<Instant> = Vec::new();
    let mut total_restarts = 0u64;
    let window = Duration::from_secs_f64(cfg.launch.restart_window_s);
    let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .map_err(|error| LaunchError::Spawn { program: "SIGTERM handler".into(), error })?;
    let mut tick = tokio::time::interval(Duration::from_millis(250));

    macro_rules! restart {
        ($slot:expr, $why:expr) => {{
            let slot: usize = $slot;
            let now = Instant::now();
            let history = match controller_index(slot) {
                Some(i) => &mut controller_restarts[i],
                None => &mut restarts,
            };
            history.retain(|t| now.duration_since(*t) < window);
            let exhausted = history.len() >= cfg.launch.max_restarts;
            if !exhausted {
                history.push(now);
            }
            if exhausted && controller_index(slot).is_none() {
                return Err(LaunchError::RestartsExhausted { agent: role_name(cfg, slot), restarts: restarts.len() });
            }
            if exhausted {
                // A controller is optional: stop it for good, and the walk goes on without it.
                warn!(
                    target: "iziman::controller",
                    agent = role_name(cfg, slot),
                    why = $why,
                    restarts = cfg.launch.max_restarts,
                    "controller disabled"
                );
                if let Some(pid) = children.pids[slot].take() {
                    signal(pid, libc::SIGKILL);
                }
                children.disabled[slot] = true;
                awaiting[slot] = None;
                ports.send(COORDINATOR, &Msg::Control(Control::new(ControlKind::Disabled, slot as u8, 0)))?;
                continue;
            }
            total_restarts += 1;
            warn!(agent = role_name(cfg, slot), why = $why, "restarting agent");
            if let Some(pid) = children.pids[slot].take() {
                signal(pid, libc::SIGKILL);
            }
            t.cleanup_dead();
            children.spawn(cfg, opts, prefix, slot)?;
            awaiting[slot] = Some(Instant::now() + ready_timeout);
        }};
    }

    loop {
        tokio::select! {
            _ = wake_rx.recv() => {}
            Some(e) = exit_rx.recv() => {
                children.alive -= 1;
                if children.generation[e.slot] == e.generation && !children.disabled[e.slot] {
                    children.pids[e.slot] = None;
                    restart!(e.slot, "the process exited");
                }
            }
            _ = tokio::signal::ctrl_c() => return Err(LaunchError::Interrupted),
            _ = sigterm.recv() => return Err(LaunchError::Interrupted),
            _ = tick.tick() => {}
        }
        for &slot in &all {
            if let Some(until) = awaiting[slot]
                && Instant::now() > until
            {
                // A controller that never says hello is restarted, then disabled, like one that
                // falls silent later; a built-in agent that never does stops the run.
                if !started && controller_index(slot).is_none() {
                    return Err(LaunchError::NotReady(role_name(cfg, slot)));
                }
                restart!(slot, "it did not say hello in time");
            }
        }
        for &slot in &all {
            while let Some(w) = match &ports.from[slot] {
                Some(i) => i.receive()?,
                None => None,
            } {
                let Some(msg) = w.decode() else {
                    warn!(agent = role_name(cfg, slot), kind = w.kind, "an unknown message kind was dropped");
                    continue;
                };
                match msg {
                    Msg::Control(c) => match c.kind() {
                        Ok(ControlKind::Hello) => {
                            awaiting[slot] = None;
                            if !started && awaiting.iter().all(Option::is_none) {
                                started = true;
                                info!("every agent is ready; starting the walk");
                                walk_start = Instant::now();
                                ports.send(COORDINATOR, &Msg::Control(Control::new(ControlKind::Start, 7, 0)))?;
                            } else if started && slot == COORDINATOR {
                                let n = journal.len() as u64;
                                ports.send(COORDINATOR, &Msg::Control(Control::new(ControlKind::Start, 7, n)))?;
                            } else if started {
                                ports.send(
                                    COORDINATOR,
                                    &Msg::Control(Control::new(ControlKind::Restarted, slot as u8, 0)),
                                )?;
                            }
                        }
                        Ok(ControlKind::Restart) if slot == COORDINATOR => {
                            let agent = c.agent as usize;
                            let known = agent < COORDINATOR || all.contains(&agent);
                            if known && agent != COORDINATOR && !children.disabled[agent] {
                                restart!(agent, "it missed the coordinator's deadline");
                            }
                        }
                        Ok(ControlKind::Journal) if slot == COORDINATOR => {
                            let i = c.value as usize;
                            let r = journal
                                .get(i)
                                .copied()
                                .ok_or_else(|| LaunchError::Journal(format!("no record {i}")))?;
                            ports.send(COORDINATOR, &Msg::Record(r))?;
                        }
                        Ok(ControlKind::Done) if slot == COORDINATOR => {
                            if c.value as usize != journal.len() {
                                return Err(LaunchError::Journal(format!(
                                    "the coordinator committed {} frames, the journal holds {}",
                                    c.value,
                                    journal.len()
                                )));
                            }
                            *walk_s = walk_start.elapsed().as_secs_f64();
                            progress.finish();
                            info!(frames = journal.len(), restarts = total_restarts, walk_s = *walk_s, "walk complete");
                            return Ok(total_restarts);
                        }
                        Ok(ControlKind::Failed) if slot == COORDINATOR => {
                            return Err(LaunchError::WalkFailed { code: c.code, frames: c.value });
                        }
                        _ => {}
                    },
                    Msg::Record(r) if slot == COORDINATOR => {
                        let n = journal.len() as u32;
                        if r.task.frame < n {
                            // A restarted coordinator committing again what the journal holds.
                            continue;
                        }
                        if r.task.frame != n {
                            return Err(LaunchError::Journal(format!(
                                "record of frame {} after frame {}",
                                r.task.frame, n
                            )));
                        }
                        journal.push(r);
                        progress.frame(r.task.step, journal.len());
                    }
                    // Replies meant for the coordinator: not the launcher's business.
                    _ => {}
                }
            }
        }
    }
}

/// Checks, before anything is started or written, that every program of the `[launch]` section
/// can be run; the error names the field and the program.
pub fn check_programs(cfg: &RunConfig, opts: &LaunchOptions) -> Result<(), String> {
    for slot in slots(cfg) {
        let (program, _) = command(cfg, opts, "check", slot);
        let runnable = std::fs::metadata(&program)
            .map(|m| {
                use std::os::unix::fs::PermissionsExt;
                m.is_file() && m.permissions().mode() & 0o111 != 0
            })
            .unwrap_or(false);
        if !runnable {
            let field = match slot {
                s if s < 6 && cfg.launch.joints.contains_key(JointId::ALL[s].name()) => {
                    format!("launch.joints.{}", JointId::ALL[s].name())
                }
                s if s < 6 => "launch.swarm".to_string(),
                6 => "launch.stability".to_string(),
                COORDINATOR => "launch.coordinator".to_string(),
                s => format!("controller[{}].command", s - CONTROLLERS),
            };
            let hint = if controller_index(slot).is_some() {
                " (a controller of your own must be built first, e.g. `cargo build --release --workspace`)"
            } else {
                ""
            };
            return Err(format!(
                "invalid {field} {:?}: no executable program there{hint}",
                program.display().to_string()
            ));
        }
    }
    Ok(())
}

/// Peak resident set size of a live process, kB (`VmHWM`).
fn peak_rss(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The directory of the running executable (where the agent binaries are).
pub fn exe_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}
