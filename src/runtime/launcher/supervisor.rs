//! The supervisor's loop, once the agents are started: wait for their hellos, start the walk, keep the
//! journal, serve the coordinator's requests (restart an agent, send a journal record), restart
//! what exits or falls silent within the restart policy, and stop on Ctrl-C, SIGTERM or SIGHUP.

use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tracing::{info, warn};

use crate::config::RunConfig;
use crate::protocol::{Control, ControlKind, Msg, Record};
use crate::runtime::host::{controller_index, role_name};
use crate::runtime::launcher::children::{Children, Exit, slots};
use crate::runtime::launcher::options::{LaunchError, LaunchOptions};
use crate::runtime::progress::Progress;
use crate::runtime::signals;
use crate::runtime::transport::{CONTROLLERS, COORDINATOR, Inlet, LAUNCHER, Outlet, Transport, TransportError};

/// How often the supervisor looks at the signal count and the hello deadlines.
pub(super) const SIGNAL_TICK: Duration = Duration::from_millis(25);

/// How many of `launch.deadline_ms` the coordinator may send nothing for, while no agent is being
/// restarted, before it counts as hung and is restarted. Nothing watches the coordinator's
/// deadlines but the launcher: a frame asks its stages one after the other, each within the
/// deadline, so a live coordinator commits a frame, or reports a missed deadline, well within it.
/// A restart it did not need costs time and a restart, not the walk (it replays the journal).
pub const COORDINATOR_SILENCE_DEADLINES: u32 = 10;

/// A gap between two of the supervisor's looks longer than this (40 ticks) is the launcher's own
/// pause, not the coordinator's silence.
const LAUNCHER_GAP: Duration = Duration::from_secs(1);

/// The launcher's ports, by slot; the launcher's own slot has none.
pub(super) struct Ports {
    to: Vec<Option<Outlet>>,
    from: Vec<Option<Inlet>>,
    seq: u64,
}

impl Ports {
    /// An inlet from every agent slot of the run (before any agent has the run's key, so that no
    /// hello is missed); the outlets come with [`Ports::open_outlets`].
    pub fn open(t: &Transport, cfg: &RunConfig) -> Result<Self, TransportError> {
        let mut ports = Ports { to: Vec::new(), from: Vec::new(), seq: 0 };
        for slot in 0..CONTROLLERS + cfg.controllers.len() {
            ports.from.push(if slot != LAUNCHER { Some(t.inlet(slot)?) } else { None });
        }
        Ok(ports)
    }

    /// An outlet to every agent slot: opened while the agents start (nothing is sent to them
    /// before they are all ready).
    pub fn open_outlets(&mut self, t: &Transport) -> Result<(), TransportError> {
        for slot in 0..self.from.len() {
            self.to.push(if slot != LAUNCHER { Some(t.outlet(slot)?) } else { None });
        }
        Ok(())
    }

    /// Sends `msg` to `slot` and wakes it.
    pub fn send(&mut self, slot: usize, msg: &Msg) -> Result<(), TransportError> {
        self.seq += 1;
        match self.to.get(slot).and_then(Option::as_ref) {
            Some(o) => o.send(LAUNCHER, self.seq, msg),
            None => Ok(()),
        }
    }
}

/// The state of a supervised run.
pub(super) struct Supervisor<'a> {
    cfg: &'a RunConfig,
    opts: &'a LaunchOptions,
    prefix: &'a str,
    t: &'a Transport,
    pub ports: Ports,
    /// Every committed frame, in order.
    pub journal: Vec<Record>,
    /// Seconds from the walk's start to its last frame.
    pub walk_s: f64,
    all: Vec<usize>,
    ready_timeout: Duration,
    /// Per slot: until when its hello is awaited.
    awaiting: Vec<Option<Instant>>,
    /// Restart times of the built-in agents (one window for all), and per controller.
    restarts: Vec<Instant>,
    controller_restarts: Vec<Vec<Instant>>,
    total_restarts: u64,
    window: Duration,
    started: bool,
    /// When the coordinator was started (meaningful once `started`).
    pub walk_start: Instant,
    progress: Progress,
    /// Messages outside the hierarchy dropped.
    pub dropped: u64,
    /// When the coordinator last sent anything (or an agent last came back from a restart).
    heard_from_coordinator: Instant,
    /// When the supervisor last looked (to tell a silent coordinator from a launcher that was
    /// itself stopped or starved).
    looked: Instant,
}

impl<'a> Supervisor<'a> {
    pub fn new(cfg: &'a RunConfig, opts: &'a LaunchOptions, prefix: &'a str, t: &'a Transport, ports: Ports) -> Self {
        Self {
            cfg,
            opts,
            prefix,
            t,
            ports,
            journal: Vec::new(),
            walk_s: 0.0,
            all: slots(cfg),
            ready_timeout: Duration::from_millis(cfg.launch.ready_timeout_ms),
            awaiting: Vec::new(),
            restarts: Vec::new(),
            controller_restarts: vec![Vec::new(); cfg.controllers.len()],
            total_restarts: 0,
            window: Duration::from_secs_f64(cfg.launch.restart_window_s),
            started: false,
            walk_start: Instant::now(),
            progress: Progress::new(cfg.gait.steps, opts.progress),
            dropped: 0,
            heard_from_coordinator: Instant::now(),
            looked: Instant::now(),
        }
    }

    /// Supervises the run until the walk completes (the restarts made) or fails.
    pub async fn drive(
        &mut self,
        children: &mut Children,
        exit_rx: &mut mpsc::UnboundedReceiver<Exit>,
        wake_rx: &mut mpsc::UnboundedReceiver<()>,
    ) -> Result<u64, LaunchError> {
        self.ports.open_outlets(self.t)?;
        self.awaiting =
            (0..children.pids.len()).map(|s| (s != LAUNCHER).then(|| Instant::now() + self.ready_timeout)).collect();
        // SIGINT, SIGTERM and SIGHUP are counted by `signals` from the start of the run (none can
        // be lost or kill the launcher by default action); this tick bounds how late one is seen.
        let mut tick = tokio::time::interval(SIGNAL_TICK);
        loop {
            tokio::select! {
                _ = wake_rx.recv() => {}
                Some(e) = exit_rx.recv() => {
                    if children.reaped(&e) && !children.disabled[e.slot] {
                        self.restart(children, e.slot, &e.why())?;
                    }
                }
                _ = tick.tick() => {}
            }
            if signals::interrupted() {
                return Err(LaunchError::Interrupted);
            }
            self.check_hellos(children)?;
            for i in 0..self.all.len() {
                if let Some(restarts) = self.drain(children, self.all[i])? {
                    return Ok(restarts);
                }
            }
            self.check_coordinator(children)?;
        }
    }

    /// Restarts the coordinator when it has sent nothing for [`COORDINATOR_SILENCE_DEADLINES`]
    /// deadlines while every agent is up: hung (stopped, deadlocked, spinning), it would hold
    /// the run forever, since nothing else watches it.
    fn check_coordinator(&mut self, children: &mut Children) -> Result<(), LaunchError> {
        // The supervisor looks every `SIGNAL_TICK`; a much longer gap means the launcher itself
        // was stopped (a debugger, a frozen process tree) or starved, and the coordinator with
        // it maybe: its silence is counted afresh from now.
        let now = Instant::now();
        if now.duration_since(self.looked) > LAUNCHER_GAP {
            self.heard_from_coordinator = now;
        }
        self.looked = now;
        let limit = Duration::from_millis(self.cfg.launch.deadline_ms) * COORDINATOR_SILENCE_DEADLINES;
        let waiting = self.awaiting.iter().any(Option::is_some);
        if self.started && !waiting && self.heard_from_coordinator.elapsed() > limit {
            let why = format!("it sent nothing for {} ms", limit.as_millis());
            self.restart(children, COORDINATOR, &why)?;
        }
        Ok(())
    }

    /// Restarts (or, past its window, disables) every agent whose hello is overdue.
    fn check_hellos(&mut self, children: &mut Children) -> Result<(), LaunchError> {
        for i in 0..self.all.len() {
            let slot = self.all[i];
            if let Some(until) = self.awaiting[slot]
                && Instant::now() > until
            {
                // Before the walk: a built-in agent that never says hello stops the run; a
                // controller is disabled (the walk starts without it, so a controller takes part
                // from the first frame or not at all, and the start waits `ready_timeout_ms` at
                // most). Later, one that does not come back from a restart is restarted again.
                match (self.started, controller_index(slot)) {
                    (false, None) => return Err(LaunchError::NotReady(role_name(self.cfg, slot))),
                    (false, Some(_)) => self.disable(children, slot, "it did not say hello before the walk")?,
                    (true, _) => self.restart(children, slot, "it did not say hello in time")?,
                }
                self.start_when_ready(children)?;
            }
        }
        Ok(())
    }

    /// Restarts the agent of `slot` within the restart policy. A built-in agent past it stops
    /// the run; a controller past its own window is disabled (killed, never restarted) and the
    /// walk goes on without it.
    fn restart(&mut self, children: &mut Children, slot: usize, why: &str) -> Result<(), LaunchError> {
        let cfg = self.cfg;
        let now = Instant::now();
        let history = match controller_index(slot) {
            Some(i) => &mut self.controller_restarts[i],
            None => &mut self.restarts,
        };
        history.retain(|t| now.duration_since(*t) < self.window);
        let exhausted = history.len() >= cfg.launch.max_restarts;
        if !exhausted {
            history.push(now);
        }
        if exhausted && controller_index(slot).is_none() {
            let (agent, restarts, why) = (role_name(cfg, slot), self.restarts.len(), why.to_string());
            return Err(LaunchError::RestartsExhausted { agent, restarts, why });
        }
        children.signal(slot, libc::SIGKILL, true);
        if exhausted {
            return self.disable(children, slot, why);
        }
        self.total_restarts += 1;
        self.heard_from_coordinator = now;
        warn!(agent = role_name(cfg, slot), why, "restarting agent");
        self.t.cleanup_dead();
        children.spawn(cfg, self.opts, self.prefix, slot)?;
        self.awaiting[slot] = Some(Instant::now() + self.ready_timeout);
        Ok(())
    }

    /// Stops the controller of `slot` for good (killed, never restarted); the walk goes on
    /// without it and the summary lists it.
    fn disable(&mut self, children: &mut Children, slot: usize, why: &str) -> Result<(), LaunchError> {
        let (agent, restarts) = (role_name(self.cfg, slot), self.cfg.launch.max_restarts);
        warn!(target: "iziman::controller", agent, why, restarts, "controller disabled");
        children.signal(slot, libc::SIGKILL, true);
        children.disabled[slot] = true;
        self.awaiting[slot] = None;
        self.ports.send(COORDINATOR, &Msg::Control(Control::new(ControlKind::Disabled, slot as u8, 0)))?;
        Ok(())
    }

    /// Starts the walk once no agent's hello is awaited, the agents pinned to their cores first.
    fn start_when_ready(&mut self, children: &mut Children) -> Result<(), LaunchError> {
        if !self.started && self.awaiting.iter().all(Option::is_none) {
            self.started = true;
            children.pin_all();
            info!("every agent is ready; starting the walk");
            self.walk_start = Instant::now();
            self.heard_from_coordinator = self.walk_start;
            self.ports.send(COORDINATOR, &Msg::Control(Control::new(ControlKind::Start, 7, 0)))?;
        }
        Ok(())
    }

    /// Handles everything `slot` sent; `Some(restarts)` when the coordinator reported the walk
    /// complete.
    fn drain(&mut self, children: &mut Children, slot: usize) -> Result<Option<u64>, LaunchError> {
        while let Some(w) = match &self.ports.from[slot] {
            Some(i) => i.receive()?,
            None => None,
        } {
            if slot == COORDINATOR {
                self.heard_from_coordinator = Instant::now();
            }
            let Some(msg) = w.decode() else {
                self.outside(slot, "an unknown message kind");
                continue;
            };
            match msg {
                Msg::Control(c) => {
                    if let Some(done) = self.control(children, slot, &c)? {
                        return Ok(Some(done));
                    }
                }
                Msg::Record(r) if slot == COORDINATOR => self.record(r)?,
                Msg::Record(_) => self.outside(slot, "a journal record from an agent other than the coordinator"),
                // Replies meant for the coordinator: not the launcher's business.
                _ => {}
            }
        }
        Ok(None)
    }

    /// A control message from `slot`; `Some(restarts)` on the coordinator's `Done`.
    fn control(&mut self, children: &mut Children, slot: usize, c: &Control) -> Result<Option<u64>, LaunchError> {
        match c.kind() {
            Ok(ControlKind::Hello) => self.hello(children, slot)?,
            Ok(ControlKind::Restart) if slot == COORDINATOR => {
                let agent = c.agent as usize;
                let known = agent < COORDINATOR || self.all.contains(&agent);
                if known && agent != COORDINATOR && !children.disabled[agent] {
                    self.restart(children, agent, "it missed the coordinator's deadline")?;
                }
            }
            Ok(ControlKind::Journal) if slot == COORDINATOR => {
                let i = c.value as usize;
                let r = self.journal.get(i).copied().ok_or_else(|| LaunchError::Journal(format!("no record {i}")))?;
                self.ports.send(COORDINATOR, &Msg::Record(r))?;
            }
            Ok(ControlKind::Done) if slot == COORDINATOR => {
                if c.value as usize != self.journal.len() {
                    return Err(LaunchError::Journal(format!(
                        "the coordinator committed {} frames, the journal holds {}",
                        c.value,
                        self.journal.len()
                    )));
                }
                self.walk_s = self.walk_start.elapsed().as_secs_f64();
                self.progress.finish();
                let (frames, restarts, walk_s) = (self.journal.len(), self.total_restarts, self.walk_s);
                info!(frames, restarts, walk_s, "walk complete");
                return Ok(Some(self.total_restarts));
            }
            Ok(ControlKind::Failed) if slot == COORDINATOR => {
                return Err(LaunchError::WalkFailed { code: c.code, frames: c.value });
            }
            _ => self.outside(slot, "a control message the launcher does not take from this agent"),
        }
        Ok(None)
    }

    /// An agent's hello: when the last one arrives the walk starts; a restarted coordinator is
    /// started with the journal to replay; any other restarted agent is announced to the
    /// coordinator.
    fn hello(&mut self, children: &mut Children, slot: usize) -> Result<(), LaunchError> {
        // Only a process this launcher started (or restarted) and has not heard from says hello:
        // another one (an agent reopening its ports) would make the coordinator search a frame
        // again without spending any restart budget.
        if self.awaiting[slot].is_none() {
            self.outside(slot, "a hello from an agent that was not started again");
            return Ok(());
        }
        self.awaiting[slot] = None;
        self.heard_from_coordinator = Instant::now();
        if !self.started {
            self.start_when_ready(children)?;
        } else if slot == COORDINATOR {
            let n = self.journal.len() as u64;
            self.ports.send(COORDINATOR, &Msg::Control(Control::new(ControlKind::Start, 7, n)))?;
        } else {
            self.ports.send(COORDINATOR, &Msg::Control(Control::new(ControlKind::Restarted, slot as u8, 0)))?;
        }
        Ok(())
    }

    /// A message outside the hierarchy from `slot`: dropped, traced and counted.
    fn outside(&mut self, slot: usize, why: &str) {
        self.dropped += 1;
        let (agent, dropped) = (role_name(self.cfg, slot), self.dropped);
        // Traced one by one up to a hundred, then every thousandth (a flood stays readable).
        if dropped == 1 {
            warn!(target: "iziman::hierarchy", agent, why, dropped, "message outside the protocol dropped");
        } else if dropped <= 100 || dropped.is_multiple_of(1000) {
            info!(target: "iziman::hierarchy", agent, why, dropped, "message outside the protocol dropped");
        }
    }

    /// A committed frame from the coordinator, appended to the journal in order.
    fn record(&mut self, r: Record) -> Result<(), LaunchError> {
        let n = self.journal.len() as u32;
        if r.task.frame < n {
            // A restarted coordinator committing again what the journal holds.
            return Ok(());
        }
        if r.task.frame != n {
            return Err(LaunchError::Journal(format!("record of frame {} after frame {}", r.task.frame, n)));
        }
        self.journal.push(r);
        self.progress.frame(r.task.step, self.journal.len());
        Ok(())
    }
}
