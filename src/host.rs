//! Agent processes: the host loop that runs one agent's state machine over the transport, and
//! the coordinator's [`Bus`] over it ([`ProcessBus`]). The binaries under `agents/` only parse
//! their arguments and call [`agent_main`].
//!
//! Every agent blocks on its wake-up listener between messages (no spinning). An agent exits on
//! a `Stop` from the launcher; it dies with the launcher (the launcher sets the parent-death
//! signal before exec), and it exits by itself when its parent is gone (re-parented to init).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use tracing::{info, warn};

use crate::agents::coordinator::{Bus, BusError, Coordinator, WalkError};
use crate::agents::stability::StabilityAgent;
use crate::agents::swarm::JointSwarm;
use crate::agents::{Addr, Agent};
use crate::config::{self, RunConfig};
use crate::gait::Model;
use crate::kinematics::JointId;
use crate::protocol::{Control, ControlKind, Msg, Record};
use crate::transport::{
    CONTROLLERS, COORDINATOR, Inlet, LAUNCHER, Outlet, Pub, STABILITY, Transport, TransportError, Waker, Wakeup,
    publish,
};

/// How long an agent waits on its listener before it checks that its parent is alive.
const IDLE_CHECK: Duration = Duration::from_millis(500);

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

/// The built-in agent kinds, one binary each under `agents/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AgentKind {
    /// A joint swarm (`iziman-swarm`).
    Swarm,
    /// The static stability agent (`iziman-stability`).
    Stability,
    /// The ZMP stability agent (`iziman-zmp`).
    Zmp,
    /// The hierarchy coordinator (`iziman-coordinator`).
    Coordinator,
    /// The classical kinematics controller (`iziman-classical`).
    Classical,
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

impl AgentArgs {
    /// The validated configuration, with the seed override applied.
    pub fn run_config(&self) -> Result<RunConfig, config::ConfigError> {
        let mut cfg = config::load(&self.config)?;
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

fn orphaned() -> bool {
    // SAFETY: getppid has no preconditions.
    unsafe { libc::getppid() == 1 }
}

/// Sets up tracing for an agent process: stderr (shared with the launcher) and, when the
/// launcher asks for it, the agent's JSON trace file named after `role`.
pub fn init_agent_tracing(args: &AgentArgs, role: &str) -> crate::trace::TraceGuard {
    crate::trace::init(role, &args.prefix, args.log.as_deref(), args.trace_dir.as_deref(), args.trace_log.as_deref())
}

/// The ports of an agent: its inbox, its outbox, the coordinator's and the launcher's wake-ups.
pub struct AgentPorts {
    t: Transport,
    inbox: Inlet,
    out: Pub,
    coordinator: Waker,
    launcher: Waker,
    wake: Wakeup,
}

impl AgentPorts {
    /// Opens the ports of `slot` and says hello to the launcher.
    pub fn open(prefix: &str, slot: usize) -> Result<Self, TransportError> {
        let t = Transport::new(prefix, slot, &slot_name(slot))?;
        // A dead predecessor in this slot leaves its ports behind; free them first.
        t.cleanup_dead();
        let mut p = Self {
            inbox: t.own_inlet()?,
            out: t.own_outlet()?,
            coordinator: t.notifier(COORDINATOR)?,
            launcher: t.notifier(LAUNCHER)?,
            wake: t.wakeup()?,
            t,
        };
        let seq = p.t.next_seq();
        let hello = Msg::Control(Control::new(ControlKind::Hello, slot as u8, 0));
        publish(&p.out, &[&p.launcher], slot, seq, &hello)?;
        Ok(p)
    }

    /// Sends to the coordinator.
    pub fn reply(&mut self, msg: &Msg) -> Result<(), TransportError> {
        let seq = self.t.next_seq();
        publish(&self.out, &[&self.coordinator], self.t.slot(), seq, msg)
    }

    /// Sends a sample of an unknown kind to the coordinator (fault injection).
    pub fn send_unknown_kind(&mut self) -> Result<(), TransportError> {
        let seq = self.t.next_seq();
        crate::transport::publish_unknown(&self.out, &[&self.coordinator], self.t.slot(), seq)
    }

    /// Waits for the next batch of messages; `Ok(None)` when a `Stop` came.
    pub fn next_batch(&mut self) -> Result<Option<Vec<Msg>>, HostError> {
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
                return Ok(Some(batch));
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
    pub fn handle(&mut self, agent: &mut dyn Agent, msg: &Msg) -> Result<Option<Msg>, crate::agents::AgentError> {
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

/// Serves one agent until `Stop`.
pub fn serve(agent: &mut dyn Agent, ports: &mut AgentPorts) -> Result<(), HostError> {
    let mut clock = WorkClock::default();
    let result = (|| {
        while let Some(batch) = ports.next_batch()? {
            for msg in batch {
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

/// `main` of the built-in agent binaries that the slot names (swarm, coordinator).
pub fn agent_main() -> std::process::ExitCode {
    run_agent_args(AgentArgs::parse())
}

/// `main` of the binary of one agent kind.
pub fn agent_main_as(kind: AgentKind) -> std::process::ExitCode {
    let mut args = AgentArgs::parse();
    args.kind.get_or_insert(kind);
    run_agent_args(args)
}

/// Runs the agent these arguments name (also `iziman agent …`).
pub fn run_agent_args(args: AgentArgs) -> std::process::ExitCode {
    run_with(&args, run_agent)
}

/// Runs `body` as an agent process: tracing named after the agent's role, errors on stderr, exit
/// code 2 for bad arguments or configuration, 1 for any other failure.
pub fn run_with(args: &AgentArgs, body: impl FnOnce(&AgentArgs) -> Result<(), HostError>) -> std::process::ExitCode {
    let role = args.run_config().map(|c| role_name(&c, args.slot)).unwrap_or_else(|_| slot_name(args.slot));
    let _trace = init_agent_tracing(args, &role);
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

/// The kind of agent for these arguments: `--kind`, else what the slot and configuration name.
pub fn kind_of(args: &AgentArgs, cfg: &RunConfig) -> Result<AgentKind, HostError> {
    if let Some(k) = args.kind {
        return Ok(k);
    }
    Ok(match args.slot {
        s if s < 6 => AgentKind::Swarm,
        STABILITY => match cfg.stability.model {
            config::StabilityModel::Static => AgentKind::Stability,
            config::StabilityModel::Zmp => AgentKind::Zmp,
        },
        COORDINATOR => AgentKind::Coordinator,
        s => match controller_index(s) {
            Some(i) if crate::runtime::builtin_controller(cfg, i).is_some() => AgentKind::Classical,
            _ => return Err(HostError::Usage(format!("invalid --slot {s}: no built-in agent runs there"))),
        },
    })
}

/// The built-in agent these arguments name (not the coordinator).
pub fn build_agent(args: &AgentArgs) -> Result<Box<dyn Agent>, HostError> {
    let cfg = args.run_config()?;
    let model = Model::new(&cfg);
    let wrong = |what: &str| HostError::Usage(format!("invalid --slot {}: {what} does not run there", args.slot));
    match kind_of(args, &cfg)? {
        AgentKind::Swarm if args.slot < 6 => {
            Ok(Box::new(JointSwarm::new(JointId::ALL[args.slot], model, cfg.swarm, cfg.seed)))
        }
        AgentKind::Stability if args.slot == STABILITY => Ok(Box::new(StabilityAgent::new(model))),
        AgentKind::Zmp if args.slot == STABILITY => {
            let rule = crate::gait::ComRule::Zmp { gravity: cfg.stability.gravity_m_s2 };
            Ok(Box::new(StabilityAgent::with_rule(model, rule)))
        }
        AgentKind::Classical => {
            let i = controller_index(args.slot).filter(|i| *i < cfg.controllers.len()).ok_or(wrong("a controller"))?;
            let c = crate::agents::classical::Classical::new(model);
            Ok(Box::new(crate::sdk::ControllerAgent::new(cfg.controllers[i].name.clone(), c)))
        }
        k => Err(wrong(&format!("{k:?}"))),
    }
}

/// Opens the ports of the agent's slot and serves `agent` until `Stop`.
pub fn serve_slot(args: &AgentArgs, agent: &mut dyn Agent) -> Result<(), HostError> {
    let mut ports = AgentPorts::open(&args.prefix, args.slot)?;
    serve(agent, &mut ports)
}

fn run_agent(args: &AgentArgs) -> Result<(), HostError> {
    let cfg = args.run_config()?;
    if kind_of(args, &cfg)? == AgentKind::Coordinator {
        if args.slot != COORDINATOR {
            return Err(HostError::Usage(format!("invalid --slot {}: the coordinator runs in slot 7", args.slot)));
        }
        return coordinator_process(&args.prefix, &cfg);
    }
    let mut agent = build_agent(args)?;
    serve_slot(args, agent.as_mut())
}

/// The coordinator's bus over the transport.
pub struct ProcessBus {
    t: Transport,
    /// Outlets and inlets by [`Addr::index`].
    to: Vec<Outlet>,
    from: Vec<Inlet>,
    control: Inlet,
    out: Pub,
    launcher: Waker,
    wake: Wakeup,
    deadline: Duration,
    /// Per controller: its deadline, and whether it is down (being restarted) or disabled.
    controller_deadline: Vec<Duration>,
    down: Vec<bool>,
    disabled: Vec<bool>,
    /// Slots whose dropped messages were already reported as a warning.
    warned: std::collections::BTreeSet<usize>,
    /// The role names of the controllers (`controller-<name>`), for traces.
    names: Vec<String>,
    journal_len: u64,
    /// Time spent blocked waiting for agents' replies, and messages sent.
    waiting: Duration,
    sent: u64,
}

/// A controller that sends more than this many messages outside the protocol while one request is
/// pending floods the coordinator.
pub const FLOOD_LIMIT: usize = 256;

fn slot_of(a: Addr) -> usize {
    match a {
        Addr::Swarm(j) => j.index(),
        Addr::Stability => STABILITY,
        Addr::Controller(i) => CONTROLLERS + i as usize,
    }
}

impl ProcessBus {
    fn open(prefix: &str, cfg: &RunConfig) -> Result<Self, TransportError> {
        let t = Transport::new(prefix, COORDINATOR, "coordinator")?;
        t.cleanup_dead();
        let n = cfg.controllers.len();
        let slots: Vec<usize> = (0..7).chain(CONTROLLERS..CONTROLLERS + n).collect();
        let mut bus = Self {
            to: slots.iter().map(|&s| t.outlet(s)).collect::<Result<_, _>>()?,
            from: slots.iter().map(|&s| t.inlet(s)).collect::<Result<_, _>>()?,
            control: t.own_inlet()?,
            out: t.own_outlet()?,
            launcher: t.notifier(LAUNCHER)?,
            wake: t.wakeup()?,
            deadline: Duration::from_millis(cfg.launch.deadline_ms),
            controller_deadline: cfg.controllers.iter().map(|c| Duration::from_millis(c.deadline_ms)).collect(),
            down: vec![false; n],
            disabled: vec![false; n],
            warned: Default::default(),
            names: (0..n).map(|i| role_name(cfg, CONTROLLERS + i)).collect(),
            journal_len: 0,
            waiting: Duration::ZERO,
            sent: 0,
            t,
        };
        bus.tell_launcher(&Msg::Control(Control::new(ControlKind::Hello, COORDINATOR as u8, 0)))?;
        Ok(bus)
    }

    /// The name of an agent in traces: its role name.
    fn name(&self, a: Addr) -> String {
        match a {
            Addr::Controller(i) => self.names.get(i as usize).cloned().unwrap_or_else(|| a.name()),
            _ => a.name(),
        }
    }

    fn available(&self, a: Addr) -> bool {
        match a {
            Addr::Controller(i) => !self.down[i as usize] && !self.disabled[i as usize],
            _ => true,
        }
    }

    /// Keeps the controllers' state (back from a restart, disabled) from a launcher message.
    fn note_controller(&mut self, m: &Msg) {
        if let Msg::Control(c) = m
            && let Some(i) = controller_index(c.agent as usize).filter(|i| *i < self.down.len())
        {
            match c.kind() {
                Ok(ControlKind::Restarted) => self.down[i] = false,
                Ok(ControlKind::Disabled) => {
                    warn!(target: "iziman::controller", agent = self.names[i].as_str(), "controller disabled by the supervisor");
                    self.disabled[i] = true;
                }
                _ => {}
            }
        }
    }

    /// Asks the launcher to restart the agent in `slot`.
    fn ask_restart(&mut self, slot: usize) -> Result<(), BusError> {
        if let Some(i) = controller_index(slot) {
            self.down[i] = true;
        }
        self.tell_launcher(&Msg::Control(Control::new(ControlKind::Restart, slot as u8, 0)))
            .map_err(|e| BusError::Transport(e.to_string()))
    }

    fn tell_launcher(&mut self, msg: &Msg) -> Result<(), TransportError> {
        let seq = self.t.next_seq();
        publish(&self.out, &[&self.launcher], COORDINATOR, seq, msg)
    }

    /// Waits for a message from the launcher that `pick` takes (a `Stop` aborts).
    fn await_launcher<T>(&mut self, within: Duration, mut pick: impl FnMut(&Msg) -> Option<T>) -> Result<T, BusError> {
        let until = Instant::now() + within;
        loop {
            while let Some(w) = self.control.receive().map_err(|e| BusError::Transport(e.to_string()))? {
                match w.decode() {
                    Some(Msg::Control(c)) if c.kind() == Ok(ControlKind::Stop) => {
                        return Err(BusError::Aborted("stopped by the launcher".into()));
                    }
                    Some(m) => {
                        if let Some(v) = pick(&m) {
                            return Ok(v);
                        }
                        self.note_controller(&m);
                    }
                    None => warn!(kind = w.kind, "an unknown message kind from the launcher was dropped"),
                }
            }
            let now = Instant::now();
            if now >= until {
                return Err(BusError::Aborted("the launcher did not answer".into()));
            }
            if !self.wake.wait(until - now).map_err(|e| BusError::Transport(e.to_string()))? && orphaned() {
                return Err(BusError::Aborted("the launcher is gone".into()));
            }
        }
    }

    fn wait_start(&mut self) -> Result<u64, BusError> {
        self.await_launcher(Duration::from_secs(60), |m| match m {
            Msg::Control(c) if c.kind() == Ok(ControlKind::Start) => Some(c.value),
            _ => None,
        })
    }
}

impl Bus for ProcessBus {
    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        if !self.available(to) {
            return Err(BusError::Unavailable(to));
        }
        self.sent += 1;
        let seq = self.t.next_seq();
        self.to[to.index()].send(COORDINATOR, seq, msg).map_err(|e| BusError::Transport(e.to_string()))
    }

    fn post(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        if !self.available(to) {
            return Err(BusError::Unavailable(to));
        }
        self.sent += 1;
        let seq = self.t.next_seq();
        self.to[to.index()].post(COORDINATOR, seq, msg).map_err(|e| BusError::Transport(e.to_string()))
    }

    fn recv(&mut self, from: Addr, accept: &dyn Fn(&Msg) -> bool) -> Result<Msg, BusError> {
        let slot = slot_of(from);
        let controller = controller_index(slot);
        let deadline = controller.map(|i| self.controller_deadline[i]).unwrap_or(self.deadline);
        let until = Instant::now() + deadline;
        let t = |e: TransportError| BusError::Transport(e.to_string());
        let mut dropped = 0usize;
        loop {
            while let Some(w) = self.control.receive().map_err(t)? {
                let Some(m @ Msg::Control(c)) = w.decode() else { continue };
                let agent = c.agent as usize;
                if c.kind() == Ok(ControlKind::Stop) {
                    return Err(BusError::Aborted("stopped by the launcher".into()));
                }
                self.note_controller(&m);
                if c.kind() == Ok(ControlKind::Restarted) {
                    // Any restarted built-in agent missed this frame's task: the frame is searched
                    // again. A controller back from a restart is asked again from the next request
                    // on; the one being waited for gives no command this time.
                    if agent < COORDINATOR {
                        let a = if agent < 6 { Addr::Swarm(JointId::ALL[agent]) } else { Addr::Stability };
                        return Err(BusError::Restarted(a));
                    }
                    if agent == slot {
                        return Err(BusError::Restarted(from));
                    }
                }
            }
            // A controller disabled meanwhile (or still being restarted) is not waited for.
            if !self.available(from) {
                return Err(BusError::Unavailable(from));
            }
            while let Some(w) = self.from[from.index()].receive().map_err(t)? {
                match w.decode() {
                    Some(m) if accept(&m) => return Ok(m),
                    Some(Msg::Control(_)) => {}
                    _ => {
                        dropped += 1;
                        // One line per request is enough to see it in the trace.
                        if dropped == 1 && self.warned.insert(slot) {
                            warn!(
                                target: "iziman::hierarchy",
                                agent = self.name(from),
                                kind = w.kind,
                                "message outside the protocol dropped"
                            );
                        } else if dropped == 1 {
                            info!(
                                target: "iziman::hierarchy",
                                agent = self.name(from),
                                kind = w.kind,
                                "message outside the protocol dropped"
                            );
                        }
                        if controller.is_some() && dropped > FLOOD_LIMIT {
                            warn!(agent = self.name(from), dropped, "flooding; asking for a restart");
                            self.ask_restart(slot)?;
                            return Err(BusError::Flooding(from));
                        }
                    }
                }
            }
            let now = Instant::now();
            if now >= until {
                warn!(
                    agent = self.name(from),
                    deadline_ms = deadline.as_millis() as u64,
                    "deadline missed; asking for a restart"
                );
                self.ask_restart(slot)?;
                if controller.is_some() {
                    // A controller is optional: go on without its command.
                    return Err(BusError::Silent(from));
                }
                self.await_launcher(Duration::from_secs(60), |m| match m {
                    Msg::Control(c) if c.kind() == Ok(ControlKind::Restarted) && c.agent as usize == slot => Some(()),
                    _ => None,
                })?;
                return Err(BusError::Restarted(from));
            }
            let blocked = Instant::now();
            self.wake.wait(until - now).map_err(t)?;
            self.waiting += blocked.elapsed();
        }
    }

    fn record(&mut self, record: &Record) -> Result<(), BusError> {
        // Quiet: the launcher drains records on its own tick and on every other wake-up.
        let seq = self.t.next_seq();
        publish(&self.out, &[], COORDINATOR, seq, &Msg::Record(*record)).map_err(|e| BusError::Transport(e.to_string()))
    }

    fn journal(&mut self, frame: u32) -> Result<Option<Record>, BusError> {
        if frame as u64 >= self.journal_len {
            return Ok(None);
        }
        self.tell_launcher(&Msg::Control(Control::new(ControlKind::Journal, COORDINATOR as u8, frame as u64)))
            .map_err(|e| BusError::Transport(e.to_string()))?;
        let r = self.await_launcher(Duration::from_secs(10), |m| match m {
            Msg::Record(r) if r.task.frame == frame => Some(*r),
            _ => None,
        })?;
        Ok(Some(r))
    }
}

fn coordinator_process(prefix: &str, cfg: &RunConfig) -> Result<(), HostError> {
    let mut bus = ProcessBus::open(prefix, cfg)?;
    let replay = bus.wait_start().map_err(|e| HostError::Walk(WalkError::Bus(e)))?;
    bus.journal_len = replay;
    if replay > 0 {
        info!(frames = replay, "resuming from the journal");
    }
    let mut coordinator =
        Coordinator::new(Model::new(cfg), cfg.swarm).with_controllers(cfg.controllers.clone(), cfg.arbitration);
    let started = Instant::now();
    let outcome = coordinator.run(&mut bus);
    let wall = started.elapsed();
    info!(
        busy_s = wall.saturating_sub(bus.waiting).as_secs_f64(),
        waiting_s = bus.waiting.as_secs_f64(),
        messages = bus.sent,
        "agent time"
    );
    match outcome {
        Ok(walk) => {
            bus.tell_launcher(&Msg::Control(Control::new(
                ControlKind::Done,
                COORDINATOR as u8,
                walk.frames.len() as u64,
            )))?;
        }
        Err(WalkError::Bus(BusError::Aborted(why))) => {
            info!(why, "walk aborted");
        }
        Err(e) => {
            let mut c = Control::new(ControlKind::Failed, COORDINATOR as u8, coordinator.frames().len() as u64);
            c.code = e.code();
            warn!(error = %e, "walk failed");
            bus.tell_launcher(&Msg::Control(c))?;
        }
    }
    // Stay until the launcher says stop, so it decides when the run's services go away.
    loop {
        if bus.await_launcher(Duration::from_secs(3600), |_| None::<()>).is_err() {
            return Ok(());
        }
    }
}
