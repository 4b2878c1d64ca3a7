//! Agent processes: the arguments every agent takes ([`AgentArgs`]), the names of the slots, the
//! ports of an agent ([`AgentPorts`]) and the host loop that runs one agent's state machine over
//! the transport ([`serve`]). The coordinator's side is `runtime::process_bus`; the binaries
//! under `agents/` only call `runtime::entry::agent_main`.
//!
//! After each batch an agent polls its inbox for `launch.spin_us`, yielding its core between
//! polls, then blocks on its wake-up listener; it stops polling for a while when a yield shows
//! its core contended ([`Poller`]), and it polls only from its first batch on. An agent exits on
//! a `Stop` from the launcher; it dies with the launcher (the launcher sets the parent-death
//! signal before exec), and it exits by itself when its parent is gone (re-parented to init).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use tracing::{info, warn};

use crate::agents::coordinator::WalkError;
use crate::agents::registry::{self, AgentKind};
use crate::agents::{Addr, Agent, AgentError};
use crate::config::{self, RunConfig};
use crate::model::joint::JointId;
use crate::protocol::{Control, ControlKind, Msg};
use crate::runtime::cores::{Follower, LegCores};
use crate::runtime::team::Team;
use crate::runtime::trace::{self, TraceGuard};
use crate::runtime::transport::{
    CONTROLLERS, COORDINATOR, Inlet, LAUNCHER, Pub, STABILITY, Transport, TransportError, Waker, Wakeup, Wire, publish,
    publish_unknown,
};
use crate::search::team::Partner;

/// How long an agent waits on its listener before it checks that its parent is alive.
const IDLE_CHECK: Duration = Duration::from_millis(500);

/// A yield that returns later than this means another process held the core for a time slice:
/// the core is contended, and polling would make every hand-over wait for such slices (a sleeper
/// woken by the kernel preempts a busy process at once; a poller that yielded does not).
const CONTENDED: Duration = Duration::from_micros(1500);

/// How many waits sleep at once after contention was seen, before polling is tried again.
const BACKOFF: u32 = 1000;

/// Polling before sleeping, with its back-off: a process polls its inbox for `spin`
/// (`launch.spin_us`) after each batch, yielding its core between polls — a message that comes
/// within it is seen in about a microsecond instead of after a wake-up, about 70 µs across cores
/// here; when a yield shows the core contended it sleeps at once for the next [`BACKOFF`] waits. Whether it polls or sleeps changes only when a message is
/// seen, never which.
#[derive(Debug)]
pub(crate) struct Poller {
    spin: Duration,
    backoff: u32,
}

impl Poller {
    pub(crate) fn new(spin: Duration) -> Self {
        Self { spin, backoff: 0 }
    }

    /// Whether the next wait polls: polling is on (`launch.spin_us` above 0) and no contention
    /// was seen lately.
    pub(crate) fn polls(&self) -> bool {
        !self.spin.is_zero() && self.backoff == 0
    }

    /// Starts a wait: until when to poll (`None`: sleep at once).
    pub(crate) fn start(&mut self) -> Option<Instant> {
        if self.spin.is_zero() {
            return None;
        }
        if self.backoff > 0 {
            self.backoff -= 1;
            return None;
        }
        Some(Instant::now() + self.spin)
    }

    /// One poll: yields the core and says whether to look at the inbox again (`false`: the
    /// window is over or the core is contended; sleep).
    pub(crate) fn poll(&mut self, until: &mut Option<Instant>) -> bool {
        let Some(end) = *until else { return false };
        let before = Instant::now();
        if before >= end {
            *until = None;
            return false;
        }
        std::thread::yield_now();
        if before.elapsed() > CONTENDED {
            self.backoff = BACKOFF;
            *until = None;
            return false;
        }
        true
    }
}

/// The command line every agent binary takes.
#[derive(Debug, Clone, Parser)]
#[command(about = "An iziman agent process; started by `iziman run`, not by hand.")]
pub struct AgentArgs {
    /// The run's iceoryx2 prefix.
    #[arg(long)]
    pub prefix: String,
    /// The run's configuration file.
    #[arg(long)]
    pub config: PathBuf,
    /// The run seed (overrides the file's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The run's `--set KEY=VALUE` overrides of the configuration file, in order.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// The agent's slot: 0 to 5 a joint swarm, 6 the stability agent, 7 the coordinator.
    #[arg(long)]
    pub slot: usize,
    /// Log filter (`RUST_LOG` syntax).
    #[arg(long = "agent-log")]
    pub log: Option<String>,
    /// Where to write this agent's JSON trace (`DIR/trace`).
    #[arg(long)]
    pub trace_dir: Option<PathBuf>,
    /// Filter of the JSON trace (default `info`).
    #[arg(long)]
    pub trace_log: Option<String>,
    /// Which built-in agent to run (default: the one the slot and the configuration name).
    #[arg(long, value_enum, hide = true)]
    pub kind: Option<AgentKind>,
}

/// The index of the controller in `slot`, if it is a controller's slot.
pub fn controller_index(slot: usize) -> Option<usize> {
    slot.checked_sub(CONTROLLERS)
}

/// The name of the role in a slot, with the controllers' names from the configuration.
pub fn role_name(cfg: &RunConfig, slot: usize) -> String {
    match controller_index(slot).and_then(|i| cfg.controllers.get(i)) {
        Some(c) => format!("controller-{}", c.name),
        None => slot_name(slot),
    }
}

/// Why the plan the launcher handed this agent could not be taken, once tracing can say so.
static HANDOVER_PROBLEM: std::sync::OnceLock<String> = std::sync::OnceLock::new();

impl AgentArgs {
    /// The validated configuration, with the seed override applied; read once per process (the
    /// host, the agent and its role name all ask for it).
    pub fn run_config(&self) -> Result<RunConfig, config::ConfigError> {
        type Loaded = (PathBuf, Vec<String>, RunConfig);
        static LOADED: std::sync::Mutex<Option<Loaded>> = std::sync::Mutex::new(None);
        let mut loaded = LOADED.lock().unwrap_or_else(|e| e.into_inner());
        let mut cfg = match &*loaded {
            Some((path, set, cfg)) if *path == self.config && *set == self.set => cfg.clone(),
            _ => {
                // The launcher's planned model, if it handed one: the configuration's checks and
                // the agent's model take it instead of planning the walk again.
                // Tracing starts only once the configuration is known: a problem is told then.
                let problem = match crate::runtime::transport::inherited_plan() {
                    Some(Ok(bytes)) => config::receive_handover(&bytes).err(),
                    Some(Err(e)) => Some(format!("the handed plan cannot be read: {e}")),
                    None => None,
                };
                if let Some(p) = problem {
                    let _ = HANDOVER_PROBLEM.set(p);
                }
                let cfg = config::load_with(&self.config, &self.set)?;
                *loaded = Some((self.config.clone(), self.set.clone(), cfg.clone()));
                cfg
            }
        };
        if let Some(s) = self.seed {
            cfg.seed = s;
        }
        Ok(cfg)
    }
}

/// The name of the agent in a slot.
pub fn slot_name(slot: usize) -> String {
    match slot {
        s if s < 6 => Addr::Swarm(JointId::ALL[s]).name(),
        STABILITY => "stability".into(),
        COORDINATOR => "coordinator".into(),
        LAUNCHER => "launcher".into(),
        s => format!("controller-{}", s - CONTROLLERS),
    }
}

/// Why an agent process stopped other than by a `Stop`.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// Bad arguments or configuration.
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The walk failed (coordinator only).
    #[error(transparent)]
    Walk(#[from] WalkError),
    /// The launcher went away.
    #[error("the launcher is gone")]
    Orphaned,
    /// Bad arguments.
    #[error("{0}")]
    Usage(String),
}

/// True when this process's parent is gone.
///
/// The parent is the one this process had when it first asked (the launcher that started it):
/// under a subreaper (systemd user sessions, tini, CI runners) an orphan is not re-parented to
/// pid 1, so comparing with 1 would never see it.
pub(crate) fn orphaned() -> bool {
    static PARENT: std::sync::OnceLock<i32> = std::sync::OnceLock::new();
    // SAFETY: getppid has no preconditions.
    let now = unsafe { libc::getppid() };
    *PARENT.get_or_init(|| now) != now
}

/// Sets up tracing for an agent process: stderr (shared with the launcher) and, when the
/// launcher asks for it, the agent's JSON trace file named after `role`.
pub fn init_agent_tracing(args: &AgentArgs, role: &str) -> TraceGuard {
    trace::init(role, &args.prefix, args.log.as_deref(), args.trace_dir.as_deref(), args.trace_log.as_deref())
}

/// The ports of an agent: its inbox, its outbox, the coordinator's and the launcher's wake-ups.
pub struct AgentPorts {
    t: Transport,
    poller: Poller,
    /// Whether a batch has come yet. Until the first, the agent sleeps at once: the other agents
    /// are still starting, and a poll would take their start-ups for contention and back off
    /// for most of the walk.
    served: bool,
    inbox: Inlet,
    out: Pub,
    coordinator: Waker,
    launcher: Waker,
    wake: Wakeup,
}

impl AgentPorts {
    /// Opens the ports of `slot` and says hello to the launcher.
    pub fn open(prefix: &str, slot: usize) -> Result<Self, TransportError> {
        let _ = orphaned();
        let t = Transport::new(prefix, slot, &slot_name(slot))?;
        let (inbox, out, coordinator, launcher, wake) = t.open_clearing_dead(|t| {
            Ok((t.own_inlet()?, t.own_outlet()?, t.notifier(COORDINATOR)?, t.notifier(LAUNCHER)?, t.wakeup()?))
        })?;
        // Polling as `launch.spin_us` defaults to, for agents without a configuration (the
        // fault-injection ones); `with_spin` sets the configured value.
        let spin = Duration::from_micros(config::LaunchConfig::default().spin_us);
        let mut p = Self { inbox, out, coordinator, launcher, wake, t, poller: Poller::new(spin), served: false };
        p.hello()?;
        Ok(p)
    }

    /// Says hello to the launcher: once when the ports open; again only from an agent that
    /// reopened its ports (fault injection: the launcher refuses a hello from a process it did not
    /// start again).
    pub fn hello(&mut self) -> Result<(), TransportError> {
        let (slot, seq) = (self.t.slot(), self.t.next_seq());
        let hello = Msg::Control(Control::new(ControlKind::Hello, slot as u8, 0));
        publish(&self.out, &[&self.launcher], slot, seq, &hello)
    }

    /// Polls the inbox for `spin` after each batch before sleeping (`launch.spin_us`, [`Poller`]).
    pub fn with_spin(mut self, spin: Duration) -> Self {
        self.poller = Poller::new(spin);
        self
    }

    /// Sends to the coordinator.
    pub fn reply(&mut self, msg: &Msg) -> Result<(), TransportError> {
        let seq = self.t.next_seq();
        publish(&self.out, &[&self.coordinator], self.t.slot(), seq, msg)
    }

    /// Sends a sample of an unknown kind to the coordinator (fault injection).
    pub fn send_unknown_kind(&mut self) -> Result<(), TransportError> {
        let seq = self.t.next_seq();
        publish_unknown(&self.out, &[&self.coordinator], self.t.slot(), seq)
    }

    /// Sends `msg` to the coordinator as `wire` makes it from this agent's slot and next sequence
    /// number, exactly as made (fault injection: a forged sender, a missing seal, an old number).
    pub fn send_forged(
        &mut self,
        msg: &Msg,
        wire: impl FnOnce(&Pub, usize, u64, &Msg) -> Wire,
    ) -> Result<(), TransportError> {
        let seq = self.t.next_seq();
        let w = wire(&self.out, self.t.slot(), seq, msg);
        self.out.send_raw(w, &[&self.coordinator])
    }

    /// Waits for the next batch of messages; `Ok(None)` when a `Stop` came.
    pub fn next_batch(&mut self) -> Result<Option<Vec<Msg>>, HostError> {
        let mut polling = if self.served { self.poller.start() } else { None };
        loop {
            let mut batch = Vec::new();
            while let Some(w) = self.inbox.receive()? {
                match w.decode() {
                    Some(Msg::Control(c)) if c.kind() == Ok(ControlKind::Stop) => return Ok(None),
                    Some(m) => batch.push(m),
                    None => warn!(kind = w.kind, from = w.from, "an unknown message kind was dropped"),
                }
            }
            if !batch.is_empty() {
                self.served = true;
                return Ok(Some(batch));
            }
            if self.poller.poll(&mut polling) {
                continue;
            }
            if !self.wake.wait(IDLE_CHECK)? && orphaned() {
                return Err(HostError::Orphaned);
            }
        }
    }
}

/// Where an agent's time goes: handling messages (working) or blocked on its listener
/// (waiting). Reported once per phase of the walk (`phase work`) and at exit (`agent time`), so
/// the trace stays small at the default level.
#[derive(Debug)]
pub struct WorkClock {
    born: Instant,
    busy: Duration,
    messages: u64,
    phase: Option<(u32, u8)>,
    phase_start: Instant,
    phase_busy: Duration,
}

impl Default for WorkClock {
    fn default() -> Self {
        let now = Instant::now();
        Self { born: now, busy: Duration::ZERO, messages: 0, phase: None, phase_start: now, phase_busy: Duration::ZERO }
    }
}

impl WorkClock {
    fn close_phase(&mut self) {
        if let Some((step, phase)) = self.phase.take() {
            info!(
                step,
                phase = if phase == 0 { "double" } else { "single" },
                busy_us = self.phase_busy.as_micros() as u64,
                wall_us = self.phase_start.elapsed().as_micros() as u64,
                "phase work"
            );
        }
    }

    /// Times one message.
    pub fn handle(&mut self, agent: &mut dyn Agent, msg: &Msg) -> Result<Option<Msg>, AgentError> {
        if let Msg::Task(t) = msg
            && self.phase != Some((t.step, t.phase))
        {
            self.close_phase();
            self.phase = Some((t.step, t.phase));
            self.phase_start = Instant::now();
            self.phase_busy = Duration::ZERO;
        }
        let start = Instant::now();
        let r = agent.handle(msg);
        let d = start.elapsed();
        self.busy += d;
        self.phase_busy += d;
        self.messages += 1;
        r
    }

    /// Reports the totals.
    pub fn finish(&mut self) {
        self.close_phase();
        let wall = self.born.elapsed();
        info!(
            busy_s = self.busy.as_secs_f64(),
            waiting_s = wall.saturating_sub(self.busy).as_secs_f64(),
            messages = self.messages,
            "agent time"
        );
    }
}

/// Serves one agent until `Stop`; a swarm or the stability agent under the legs placement moves
/// to its core on each frame task first ([`Follower`]).
pub fn serve(agent: &mut dyn Agent, ports: &mut AgentPorts) -> Result<(), HostError> {
    let mut clock = WorkClock::default();
    // Under the legs placement a swarm or the stability agent moves with the support.
    let mut follower = Follower::from_env(ports.t.slot());
    let result = (|| {
        while let Some(batch) = ports.next_batch()? {
            for msg in batch {
                if let (Some(f), Msg::Task(t)) = (follower.as_mut(), &msg) {
                    f.task(t, ports.poller.polls());
                }
                match clock.handle(agent, &msg) {
                    Ok(Some(reply)) => ports.reply(&reply)?,
                    Ok(None) => {}
                    // A message this agent cannot take is refused and traced; the coordinator's
                    // deadline decides what happens next.
                    Err(e) => warn!(error = %e, "message refused"),
                }
            }
        }
        Ok(())
    })();
    clock.finish();
    result
}

/// Runs `body` as an agent process: tracing named after the agent's role, errors on stderr, exit
/// code 2 for bad arguments or configuration, 1 for any other failure.
pub fn run_with(args: &AgentArgs, body: impl FnOnce(&AgentArgs) -> Result<(), HostError>) -> std::process::ExitCode {
    // Remember the parent now, before it can die.
    let _ = orphaned();
    let role = args.run_config().map(|c| role_name(&c, args.slot)).unwrap_or_else(|_| slot_name(args.slot));
    let _trace = init_agent_tracing(args, &role);
    if config::handed_plan_taken() {
        tracing::info!(agent = role, "the walk's plan taken from the launcher");
    } else if let Some(p) = HANDOVER_PROBLEM.get() {
        tracing::warn!(agent = role, error = p, "the launcher's plan was not taken: the walk planned again");
    } else if config::handed_plan_unused() {
        tracing::warn!(agent = role, "the launcher's plan is for another configuration: the walk planned again");
    }
    match body(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{role}: error: {e}");
            std::process::ExitCode::from(match e {
                HostError::Config(_) | HostError::Usage(_) => 2,
                _ => 1,
            })
        }
    }
}

/// The agent address of a slot the coordinator talks to (swarms, stability, controllers).
pub fn addr_of_slot(slot: usize) -> Option<Addr> {
    match slot {
        s if s < 6 => Some(Addr::Swarm(JointId::ALL[s])),
        STABILITY => Some(Addr::Stability),
        s => controller_index(s).and_then(|i| u8::try_from(i).ok()).map(Addr::Controller),
    }
}

/// The slot of an agent address.
pub fn slot_of(a: Addr) -> usize {
    match a {
        Addr::Swarm(j) => j.index(),
        Addr::Stability => STABILITY,
        Addr::Controller(i) => CONTROLLERS + i as usize,
    }
}

/// The kind of agent for these arguments: `--kind`, else what the slot and configuration name.
pub fn kind_of(args: &AgentArgs, cfg: &RunConfig) -> Result<AgentKind, HostError> {
    if let Some(k) = args.kind {
        return Ok(k);
    }
    if args.slot == COORDINATOR {
        return Ok(AgentKind::Coordinator);
    }
    addr_of_slot(args.slot)
        .and_then(|a| AgentKind::at(cfg, a))
        .ok_or_else(|| HostError::Usage(format!("invalid --slot {}: no built-in agent runs there", args.slot)))
}

/// The built-in agent these arguments name (not the coordinator). A swarm under the legs
/// placement with a big enough search ([`RunConfig::swarm_helper`]) gets a helper thread that
/// scores part of its batches when it searches alone; [`Follower`] keeps the helper on the core
/// the swarm is not on.
pub fn build_agent(args: &AgentArgs) -> Result<Box<dyn Agent>, HostError> {
    let cfg = args.run_config()?;
    let kind = kind_of(args, &cfg)?;
    let team: Option<std::sync::Arc<dyn Partner>> =
        if kind == AgentKind::Swarm && args.slot < 6 && LegCores::from_env().is_some() && cfg.swarm_helper() {
            let team = Team::start_resting().map(|t| std::sync::Arc::new(t) as _);
            info!(
                helper = team.is_some(),
                particles = cfg.swarm.particles,
                "a helper thread for the swarm's lone searches"
            );
            team
        } else {
            None
        };
    addr_of_slot(args.slot)
        .and_then(|a| registry::build(kind, &cfg, a, team))
        .ok_or_else(|| HostError::Usage(format!("invalid --slot {}: {kind:?} does not run there", args.slot)))
}

/// Opens the ports of the agent's slot and serves `agent` until `Stop`. After `Stop` its ports are
/// left for the launcher to remove ([`exit_leaving_ports`]): the process is expected to exit.
pub fn serve_slot(args: &AgentArgs, agent: &mut dyn Agent) -> Result<(), HostError> {
    let spin = Duration::from_micros(args.run_config()?.launch.spin_us);
    let mut ports = AgentPorts::open(&args.prefix, args.slot)?.with_spin(spin);
    serve(agent, &mut ports)?;
    exit_leaving_ports(ports);
    Ok(())
}

/// Lets an agent stopped by the launcher exit without taking its iceoryx2 node and ports down
/// one file at a time (a few hundred unlinks and unmaps for the coordinator): the launcher removes
/// every file of the run once its processes are gone (`transport::cleanup_prefix`), and the
/// kernel frees the rest with the process. Only after `Stop`: an agent that ends any other way
/// takes its ports down as it always did.
pub fn exit_leaving_ports<T>(ports: T) {
    std::mem::forget(ports);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_poller_polls_within_its_window_only_and_backs_off_after_contention() {
        // Zero: sleep at once, every time.
        let mut off = Poller::new(Duration::ZERO);
        assert_eq!(off.start(), None);
        assert!(!off.poll(&mut None));
        // A window that is over: polling stops and says so.
        let mut p = Poller::new(Duration::from_secs(3600));
        let mut over = Some(Instant::now() - Duration::from_millis(1));
        assert!(!p.poll(&mut over));
        assert_eq!(over, None);
        // After contention the next BACKOFF waits sleep at once, then polling is tried again.
        p.backoff = BACKOFF;
        for _ in 0..BACKOFF {
            assert_eq!(p.start(), None);
        }
        assert!(p.start().is_some());
    }
}
