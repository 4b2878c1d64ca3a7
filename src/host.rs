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
    COORDINATOR, Inlet, LAUNCHER, Outlet, Pub, STABILITY, Transport, TransportError, Waker, Wakeup, publish,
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
        _ => "launcher".into(),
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
/// launcher asks for it, the agent's JSON trace file.
pub fn init_agent_tracing(args: &AgentArgs) -> crate::trace::TraceGuard {
    crate::trace::init(
        &slot_name(args.slot),
        &args.prefix,
        args.log.as_deref(),
        args.trace_dir.as_deref(),
        args.trace_log.as_deref(),
    )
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

/// `main` of the built-in agent binaries: swarm, stability or coordinator by slot.
pub fn agent_main() -> std::process::ExitCode {
    run_agent_args(AgentArgs::parse())
}

/// Runs the agent these arguments name (also `iziman agent …`).
pub fn run_agent_args(args: AgentArgs) -> std::process::ExitCode {
    let _trace = init_agent_tracing(&args);
    match run_agent(&args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}: error: {e}", slot_name(args.slot));
            std::process::ExitCode::from(match e {
                HostError::Config(_) | HostError::Usage(_) => 2,
                _ => 1,
            })
        }
    }
}

/// The built-in agent of a swarm or stability slot.
pub fn build_agent(args: &AgentArgs) -> Result<Box<dyn Agent>, HostError> {
    let cfg = args.run_config()?;
    let model = Model::new(&cfg);
    match args.slot {
        s if s < 6 => Ok(Box::new(JointSwarm::new(JointId::ALL[s], model, cfg.swarm, cfg.seed))),
        STABILITY => Ok(Box::new(StabilityAgent::new(model))),
        s => Err(HostError::Usage(format!("invalid --slot {s}: expected 0 to 6 for an agent"))),
    }
}

fn run_agent(args: &AgentArgs) -> Result<(), HostError> {
    if args.slot == COORDINATOR {
        return coordinator_process(&args.prefix, &args.run_config()?);
    }
    let mut agent = build_agent(args)?;
    let mut ports = AgentPorts::open(&args.prefix, args.slot)?;
    serve(agent.as_mut(), &mut ports)
}

/// The coordinator's bus over the transport.
pub struct ProcessBus {
    t: Transport,
    to: Vec<Outlet>,
    from: Vec<Inlet>,
    control: Inlet,
    out: Pub,
    launcher: Waker,
    wake: Wakeup,
    deadline: Duration,
    journal_len: u64,
    /// Time spent blocked waiting for agents' replies, and messages sent.
    waiting: Duration,
    sent: u64,
}

fn slot_of(a: Addr) -> usize {
    match a {
        Addr::Swarm(j) => j.index(),
        Addr::Stability => STABILITY,
    }
}

impl ProcessBus {
    fn open(prefix: &str, deadline: Duration) -> Result<Self, TransportError> {
        let t = Transport::new(prefix, COORDINATOR, "coordinator")?;
        t.cleanup_dead();
        let mut bus = Self {
            to: (0..7).map(|s| t.outlet(s)).collect::<Result<_, _>>()?,
            from: (0..7).map(|s| t.inlet(s)).collect::<Result<_, _>>()?,
            control: t.own_inlet()?,
            out: t.own_outlet()?,
            launcher: t.notifier(LAUNCHER)?,
            wake: t.wakeup()?,
            deadline,
            journal_len: 0,
            waiting: Duration::ZERO,
            sent: 0,
            t,
        };
        bus.tell_launcher(&Msg::Control(Control::new(ControlKind::Hello, COORDINATOR as u8, 0)))?;
        Ok(bus)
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
        self.sent += 1;
        let seq = self.t.next_seq();
        self.to[slot_of(to)].send(COORDINATOR, seq, msg).map_err(|e| BusError::Transport(e.to_string()))
    }

    fn post(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        self.sent += 1;
        let seq = self.t.next_seq();
        self.to[slot_of(to)].post(COORDINATOR, seq, msg).map_err(|e| BusError::Transport(e.to_string()))
    }

    fn recv(&mut self, from: Addr, accept: &dyn Fn(&Msg) -> bool) -> Result<Msg, BusError> {
        let slot = slot_of(from);
        let until = Instant::now() + self.deadline;
        let t = |e: TransportError| BusError::Transport(e.to_string());
        loop {
            while let Some(w) = self.control.receive().map_err(t)? {
                match w.decode() {
                    Some(Msg::Control(c)) if c.kind() == Ok(ControlKind::Stop) => {
                        return Err(BusError::Aborted("stopped by the launcher".into()));
                    }
                    // Any restarted agent missed this frame's task: the frame is searched again.
                    Some(Msg::Control(c))
                        if c.kind() == Ok(ControlKind::Restarted) && (c.agent as usize) < COORDINATOR =>
                    {
                        let a = if (c.agent as usize) < 6 {
                            Addr::Swarm(JointId::ALL[c.agent as usize])
                        } else {
                            Addr::Stability
                        };
                        return Err(BusError::Restarted(a));
                    }
                    _ => {}
                }
            }
            while let Some(w) = self.from[slot].receive().map_err(t)? {
                match w.decode() {
                    Some(m) if accept(&m) => return Ok(m),
                    Some(Msg::Control(_)) => {}
                    _ => warn!(
                        target: "iziman::hierarchy",
                        agent = from.name(),
                        kind = w.kind,
                        "message outside the protocol dropped"
                    ),
                }
            }
            let now = Instant::now();
            if now >= until {
                warn!(
                    agent = from.name(),
                    deadline_ms = self.deadline.as_millis() as u64,
                    "deadline missed; asking for a restart"
                );
                self.tell_launcher(&Msg::Control(Control::new(ControlKind::Restart, slot as u8, 0))).map_err(t)?;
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
    let deadline = Duration::from_millis(cfg.launch.deadline_ms);
    let mut bus = ProcessBus::open(prefix, deadline)?;
    let replay = bus.wait_start().map_err(|e| HostError::Walk(WalkError::Bus(e)))?;
    bus.journal_len = replay;
    if replay > 0 {
        info!(frames = replay, "resuming from the journal");
    }
    let mut coordinator = Coordinator::new(Model::new(cfg), cfg.swarm);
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
