//! The launcher and supervisor of a multi-process run (tokio).
//!
//! It makes a fresh iceoryx2 prefix, spawns the eight agent processes named by the `[launch]`
//! section and one per `[[controller]]` (each in its own process group, with the parent-death
//! signal set to SIGKILL so that none outlives the launcher, even when the launcher is
//! SIGKILLed), creates the run's services and opens its own ports while they start, then hands
//! each its key, waits until each says hello, starts the coordinator, keeps the journal of committed frames it streams, and
//! supervises:
//! - an agent that exits, or that the coordinator reports silent past `launch.deadline_ms`, or
//!   the coordinator itself when it sends nothing for ten deadlines, is killed if need be and
//!   started again, at most `launch.max_restarts` times within
//!   `launch.restart_window_s`; the coordinator then searches the interrupted frame again, and a
//!   restarted coordinator replays the journal first, so the walk is the one an undisturbed run
//!   makes;
//! - a controller is supervised alike, but with a restart window of its own: past it the
//!   controller is disabled (stopped, never restarted) and the walk goes on without it;
//! - Ctrl-C, SIGTERM or SIGHUP (counted by `runtime::signals` from the start of `iziman run`)
//!   stops the run; a second one during the stop skips the rest of the grace periods.
//!
//! The stop ladder, here and at the end of every run: `Stop` to every agent, `launch.grace_ms`
//! to exit, SIGTERM, the same grace again, SIGKILL, and a wait for every child (no zombies).
//! Then the run's files are removed from `/dev/shm` and iceoryx2's root, and the run's janitor
//! (started first, [`janitor`]) is stopped: it does that clean-up itself when the launcher dies
//! without running the ladder.

mod children;
mod janitor;
mod options;
mod supervisor;

use std::sync::Arc;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tracing::info;

use crate::agents::coordinator::{JournalError, walk_from_journal};
use crate::config::RunConfig;
use crate::model::objective::Model;
use crate::model::walk::Walk;
use crate::protocol::{Control, ControlKind, Msg, Record};
use crate::rundir::AgentProcess;
use crate::runtime::host::controller_index;
use crate::runtime::signals;
use crate::runtime::transport::{self, LAUNCHER, RunKey, Transport};

use children::{Children, Exit};
pub use children::{check_programs, exe_dir, slots, start_order};
pub use janitor::serve as janitor;
pub use options::{LaunchError, LaunchFailure, LaunchOptions, LaunchOutcome};
use supervisor::{Ports, SIGNAL_TICK, Supervisor};

/// Runs a walk with every agent in its own process.
pub fn run(cfg: &RunConfig, opts: &LaunchOptions) -> Result<LaunchOutcome, LaunchFailure> {
    let clock = Clock::default();
    signals::install();
    // Before anything is started: a limit of open files too low for the run fails it here, not
    // halfway through its start.
    let agents = slots(cfg).len();
    if let Err(limit) = transport::check_open_files(agents) {
        let needed = transport::open_files_needed(agents);
        let error = LaunchError::OpenFiles { limit, needed, agents };
        return Err(LaunchFailure { error, journal: Vec::new(), prefix: String::new() });
    }
    // Before any file of the run exists: whatever kills this launcher, the janitor removes them.
    let janitor = janitor::Janitor::start(&opts.prefix);
    // Whatever an agent program leaves behind (a script's background children) is re-parented to
    // the launcher rather than to init, so the sweep at the end finds and ends it.
    // SAFETY: prctl(PR_SET_CHILD_SUBREAPER) takes a plain integer.
    unsafe {
        libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1 as libc::c_ulong);
    }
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
    // Then, with what dead runs left removed, a /dev/shm too full for the run's queues, which
    // would kill a process halfway through (its janitor, started above, ends as it is dropped).
    if let Err(free) = transport::check_shared_memory(agents) {
        let error = LaunchError::SharedMemory { free, needed: transport::shared_memory_needed(agents), agents };
        return Err(LaunchFailure { error, journal: Vec::new(), prefix: String::new() });
    }
    let prefix = opts.prefix.clone();
    let result = rt.block_on(supervise(cfg, opts, &prefix, &clock, janitor.as_ref())).map_err(|mut f| {
        f.prefix = prefix.clone();
        f
    });
    drop(rt);
    let removed = transport::cleanup_prefix(&prefix);
    info!(prefix, removed, "run files removed");
    drop(janitor);
    result.map(|mut o| {
        o.start_s = clock.start_s();
        o.stop_s = clock.stop_s();
        clock.trace();
        o
    })
}

/// When each part of a run began, for `summary.json` and the trace: where the time of a
/// multi-process run goes besides the walk.
#[derive(Debug)]
struct Clock {
    born: Instant,
    services: OnceLock<Instant>,
    spawned: OnceLock<Instant>,
    walk_start: OnceLock<Instant>,
    walk_end: OnceLock<Instant>,
    reaped: OnceLock<Instant>,
}

impl Default for Clock {
    fn default() -> Self {
        let o = OnceLock::new;
        Self { born: Instant::now(), services: o(), spawned: o(), walk_start: o(), walk_end: o(), reaped: o() }
    }
}

impl Clock {
    fn mark(at: &OnceLock<Instant>) {
        let _ = at.set(Instant::now());
    }

    fn since(&self, at: &OnceLock<Instant>, from: Instant) -> f64 {
        at.get().map_or(0.0, |t| t.saturating_duration_since(from).as_secs_f64())
    }

    fn start_s(&self) -> f64 {
        self.since(&self.walk_start, self.born)
    }

    fn stop_s(&self) -> f64 {
        self.walk_end.get().map_or(0.0, |t| t.elapsed().as_secs_f64())
    }

    fn trace(&self) {
        let ms = |s: f64| (s * 1e4).round() / 10.0;
        let after = |a: &OnceLock<Instant>, b: &OnceLock<Instant>| b.get().map_or(0.0, |b| ms(self.since(a, *b)));
        info!(
            spawn_ms = ms(self.since(&self.spawned, self.born)),
            services_ms = after(&self.services, &self.spawned),
            hellos_ms = after(&self.walk_start, &self.services),
            walk_ms = after(&self.walk_end, &self.walk_start),
            reap_ms = after(&self.reaped, &self.walk_end),
            files_ms = self.reaped.get().map_or(0.0, |t| ms(t.elapsed().as_secs_f64())),
            start_ms = ms(self.start_s()),
            stop_ms = ms(self.stop_s()),
            "where the run's time went"
        );
    }
}

async fn supervise(
    cfg: &RunConfig,
    opts: &LaunchOptions,
    prefix: &str,
    clock: &Clock,
    janitor: Option<&janitor::Janitor>,
) -> Result<LaunchOutcome, LaunchFailure> {
    let (exit_tx, mut exit_rx) = mpsc::unbounded_channel();
    let failure = |error: LaunchError| LaunchFailure { error, journal: Vec::new(), prefix: prefix.into() };
    // The run's key, made here and handed to each agent on an inherited pipe.
    let opened = RunKey::fresh().and_then(|key| {
        transport::install_key(key);
        Ok((key, Transport::new(prefix, LAUNCHER, "launcher")?))
    });
    let (key, t) = opened.map_err(|e| failure(e.into()))?;
    let mut children = Children::new(cfg, exit_tx, key, janitor.and_then(janitor::Janitor::announcer));
    // The agents start while the launcher creates every service (agents only open them): each
    // loads its configuration and plan, then waits for its key, written once the services exist
    // and the launcher's inlets are open (no hello can come before).
    let made = spawn_all(cfg, opts, prefix, &mut children).and_then(|()| {
        Clock::mark(&clock.spawned);
        let services = t.create_services(&slots(cfg))?;
        Ok((services, Ports::open(&t, cfg)?))
    });
    let (services, ports) = match made {
        Ok(x) => x,
        Err(e) => {
            kill_and_reap(&mut children, &mut exit_rx).await;
            sweep_orphans(janitor.map(janitor::Janitor::pid));
            return Err(failure(e));
        }
    };
    children.release_keys();
    Clock::mark(&clock.services);
    let mut bridge = WakeBridge::start(prefix);
    let mut sup = Supervisor::new(cfg, opts, prefix, &t, ports);
    let outcome = sup.drive(&mut children, &mut exit_rx, &mut bridge.wakes).await;
    Clock::mark(&clock.walk_end);
    if outcome.is_ok() {
        let _ = clock.walk_start.set(sup.walk_start);
    }
    let peak_rss_kb = children.peak_rss();
    // The walk is rebuilt from the journal, every frame judged again, while the agents stop: the
    // one does not need the other, and in turn the launcher would wait for both.
    let rebuild = outcome.is_ok().then(|| Rebuild::start(cfg.model(), std::mem::take(&mut sup.journal)));
    stop_ladder(cfg, &mut sup.ports, &mut children, &mut exit_rx).await;
    sweep_orphans(janitor.map(janitor::Janitor::pid));
    bridge.stop(&t);
    Clock::mark(&clock.reaped);
    let (journal, walk_s, dropped) = (std::mem::take(&mut sup.journal), sup.walk_s, sup.dropped);
    drop(sup);
    drop(services);
    drop(t);
    match outcome {
        Ok(restarts) => {
            let model = cfg.model();
            let (journal, walk) = match rebuild {
                Some(r) => r.finish(&model),
                None => {
                    let walk = walk_from_journal(&model, &journal);
                    (journal, walk)
                }
            };
            let walk = walk.map_err(|e| LaunchFailure {
                error: LaunchError::Journal(e.to_string()),
                journal: journal.clone(),
                prefix: prefix.into(),
            })?;
            let processes = children
                .started
                .iter()
                .map(|p| AgentProcess { peak_rss_kb: peak_rss_kb.get(&p.pid).copied(), ..p.clone() })
                .collect();
            let disabled_controllers =
                slots(cfg).into_iter().filter(|&s| children.disabled[s]).filter_map(controller_index).collect();
            Ok(LaunchOutcome {
                walk,
                processes,
                restarts,
                prefix: prefix.into(),
                walk_s,
                start_s: 0.0,
                stop_s: 0.0,
                disabled_controllers,
                dropped,
            })
        }
        Err(error) => Err(LaunchFailure { error, journal, prefix: prefix.into() }),
    }
}

/// The walk rebuilt and judged again from a finished run's journal ([`walk_from_journal`]) on a
/// thread of its own, the journal shared with it.
struct Rebuild {
    journal: Arc<Vec<Record>>,
    thread: Option<std::thread::JoinHandle<Result<Walk, JournalError>>>,
}

impl Rebuild {
    fn start(model: Model, journal: Vec<Record>) -> Self {
        let journal = Arc::new(journal);
        let shared = journal.clone();
        let thread = std::thread::Builder::new()
            .name("iziman-journal".into())
            .spawn(move || walk_from_journal(&model, &shared))
            .ok();
        Self { journal, thread }
    }

    /// The journal back, and the walk it gives: the thread's, or judged on this thread when none
    /// could be started or it panicked (as it panicked here before the rebuild had a thread).
    fn finish(self, model: &Model) -> (Vec<Record>, Result<Walk, JournalError>) {
        let walk = self.thread.and_then(|t| t.join().ok());
        let journal = Arc::try_unwrap(self.journal).unwrap_or_else(|shared| (*shared).clone());
        let walk = walk.unwrap_or_else(|| walk_from_journal(model, &journal));
        (journal, walk)
    }
}

/// Starts every agent of the run, [`start_order`]; stops at a Ctrl-C.
fn spawn_all(cfg: &RunConfig, opts: &LaunchOptions, prefix: &str, children: &mut Children) -> Result<(), LaunchError> {
    for slot in start_order(cfg) {
        if signals::interrupted() {
            return Err(LaunchError::Interrupted);
        }
        children.spawn(cfg, opts, prefix, slot)?;
    }
    Ok(())
}

/// Kills and reaps every agent started before the run could begin (no agent has its key, so none
/// has made anything to clean up).
async fn kill_and_reap(children: &mut Children, exit_rx: &mut mpsc::UnboundedReceiver<Exit>) {
    for slot in 0..children.pids.len() {
        children.signal(slot, libc::SIGKILL, false);
    }
    while children.alive > 0 {
        match exit_rx.recv().await {
            Some(e) => {
                children.reaped(&e);
            }
            None => break,
        }
    }
}

/// The stop ladder, whatever happened: `Stop` to every agent, the grace to exit, SIGTERM, the
/// grace again, SIGKILL; every exit is reaped.
async fn stop_ladder(
    cfg: &RunConfig,
    ports: &mut Ports,
    children: &mut Children,
    exit_rx: &mut mpsc::UnboundedReceiver<Exit>,
) {
    let grace = Duration::from_millis(cfg.launch.grace_ms);
    for slot in slots(cfg) {
        let _ = ports.send(slot, &Msg::Control(Control::new(ControlKind::Stop, slot as u8, 0)));
    }
    for sig in [None, Some(libc::SIGTERM), Some(libc::SIGKILL)] {
        if let Some(sig) = sig {
            for slot in 0..children.pids.len() {
                children.signal(slot, sig, false);
            }
        }
        // A second Ctrl-C (or SIGTERM) during the stop skips what is left of each grace.
        let until = tokio::time::Instant::now() + grace;
        while children.alive > 0 && signals::count() < 2 {
            let slice = (tokio::time::Instant::now() + SIGNAL_TICK).min(until);
            match tokio::time::timeout_at(slice, exit_rx.recv()).await {
                Ok(Some(e)) => {
                    children.reaped(&e);
                }
                Ok(None) => break,
                Err(_) if slice >= until => break,
                Err(_) => {}
            }
        }
        if children.alive == 0 {
            break;
        }
    }
}

/// Kills and reaps every process still parented to the launcher once the agents are gone: the
/// descendants that agent programs left behind (re-parented here as their subreaper). They are
/// our own children, unreaped, so their pids cannot have been reused. The janitor (`keep`) stays
/// until the run's files are removed.
fn sweep_orphans(keep: Option<u32>) {
    let me = std::process::id();
    for _ in 0..10 {
        let orphans: Vec<i32> = std::fs::read_dir("/proc")
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
            .filter(|pid| {
                let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
                let after = stat.rfind(')').map(|i| &stat[i + 2..]).unwrap_or("");
                after.split(' ').nth(1).and_then(|p| p.parse::<u32>().ok()) == Some(me)
            })
            .filter(|&pid| Some(pid as u32) != keep)
            .collect();
        if orphans.is_empty() {
            return;
        }
        for pid in orphans {
            // SAFETY: kill and waitpid on a child of this process that is not yet reaped.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
                libc::waitpid(pid, std::ptr::null_mut(), 0);
            }
        }
    }
}

/// The wake-up bridge: iceoryx2 listeners block, so one lives on its own thread and turns the
/// launcher's wake-ups into channel messages for the supervisor's task.
struct WakeBridge {
    wakes: mpsc::UnboundedReceiver<()>,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<()>,
}

impl WakeBridge {
    fn start(prefix: &str) -> Self {
        let (wake_tx, wakes) = mpsc::unbounded_channel::<()>();
        let stop = Arc::new(AtomicBool::new(false));
        let (prefix, flag) = (prefix.to_string(), stop.clone());
        let thread = std::thread::spawn(move || {
            let Ok(t) = Transport::new(&prefix, LAUNCHER, "launcher-wake") else { return };
            let Ok(w) = t.wakeup() else { return };
            let _ = wake_tx.send(());
            while !flag.load(Ordering::Relaxed) {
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
        });
        Self { wakes, stop, thread }
    }

    /// Stops the bridge's thread: the flag, then a wake-up of its listener so that it sees the
    /// flag now rather than at the end of its wait.
    fn stop(self, t: &Transport) {
        self.stop.store(true, Ordering::Relaxed);
        if let Ok(n) = t.notifier(LAUNCHER) {
            let _ = n.notify();
        }
        let _ = self.thread.join();
    }
}

#[cfg(test)]
mod tests {
    use zerocopy::FromZeros;

    use super::*;

    fn model() -> Model {
        let cfg = crate::config::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/walk.toml")));
        cfg.unwrap().model()
    }

    /// The rebuild on its own thread gives the journal back with the verdict a rebuild on the
    /// caller's thread would give: a walk for a good journal, the first broken record's error for
    /// a bad one; so does one whose thread is gone.
    #[test]
    fn the_rebuild_returns_the_journal_and_its_verdict() {
        let (journal, walk) = Rebuild::start(model(), Vec::new()).finish(&model());
        assert!(journal.is_empty());
        assert_eq!(walk.expect("an empty journal is an empty walk").frames.len(), 0);

        let bad = vec![Record::new_zeroed(); 3];
        let here = walk_from_journal(&model(), &bad).unwrap_err().to_string();
        let (journal, walk) = Rebuild::start(model(), bad.clone()).finish(&model());
        assert_eq!((journal, walk.unwrap_err().to_string()), (bad.clone(), here.clone()));

        let threadless = Rebuild { journal: Arc::new(bad.clone()), thread: None };
        let (journal, walk) = threadless.finish(&model());
        assert_eq!((journal, walk.unwrap_err().to_string()), (bad, here));
    }
}
