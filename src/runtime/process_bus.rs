//! The coordinator's process: its [`Bus`] over the transport ([`ProcessBus`]) — deadlines, restart
//! requests to the launcher, controllers that are down or disabled, messages outside the
//! protocol dropped and counted — and the coordinator's main loop.

use std::time::{Duration, Instant};

use tracing::{info, warn};

use crate::agents::Addr;
use crate::agents::coordinator::{Bus, BusError, Coordinator, WalkError};
use crate::config::RunConfig;
use crate::protocol::{Control, ControlKind, Msg, Record};
use crate::runtime::host::{
    HostError, Poller, addr_of_slot, controller_index, exit_leaving_ports, orphaned, role_name, slot_of,
};
use crate::runtime::transport::{
    BUFFER, CONTROLLERS, COORDINATOR, Inlet, LAUNCHER, Outlet, Pub, Transport, TransportError, Waker, Wakeup, publish,
};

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
    /// Polling for a reply before sleeping (`launch.spin_us`).
    poller: Poller,
    /// `launch.ask_ahead`.
    ask_ahead: bool,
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

/// A transport error as the coordinator sees it.
fn transport(e: TransportError) -> BusError {
    BusError::Transport(e.to_string())
}

/// Why a walk or a wait ended when the launcher sent `Stop`.
const STOPPED: &str = "stopped by the launcher";

/// A controller that sends more than this many messages outside the protocol while one request is
/// pending floods the coordinator. It is below the queue's length ([`BUFFER`]) so that
/// a flood is seen whatever the timing: the queue drops the oldest samples when full, so a
/// controller that sends more than the queue holds before its command has at least a full queue
/// of them read ahead of that command. At 256, above the 64-sample queue, a flood read late went
/// unseen (CI, 2026-12-25). A well-behaved controller sends one command per request.
pub const FLOOD_LIMIT: usize = BUFFER / 2;
const _: () = assert!(FLOOD_LIMIT + 1 < BUFFER);

impl ProcessBus {
    fn open(prefix: &str, cfg: &RunConfig) -> Result<Self, TransportError> {
        let t = Transport::new(prefix, COORDINATOR, "coordinator")?;
        let n = cfg.controllers.len();
        let slots: Vec<usize> = (0..7).chain(CONTROLLERS..CONTROLLERS + n).collect();
        type Opened = (Vec<Outlet>, Vec<Inlet>, Inlet, Pub, Waker, Wakeup);
        let (to, from, control, out, launcher, wake) = t.open_clearing_dead(|t| -> Result<Opened, TransportError> {
            Ok((
                slots.iter().map(|&s| t.outlet(s)).collect::<Result<_, _>>()?,
                slots.iter().map(|&s| t.inlet(s)).collect::<Result<_, _>>()?,
                t.own_inlet()?,
                t.own_outlet()?,
                t.notifier(LAUNCHER)?,
                t.wakeup()?,
            ))
        })?;
        let mut bus = Self {
            to,
            from,
            control,
            out,
            launcher,
            wake,
            deadline: Duration::from_millis(cfg.launch.deadline_ms),
            poller: Poller::new(Duration::from_micros(cfg.launch.spin_us)),
            ask_ahead: cfg.launch.ask_ahead,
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
        self.tell_launcher(&Msg::Control(Control::new(ControlKind::Restart, slot as u8, 0))).map_err(transport)
    }

    fn tell_launcher(&mut self, msg: &Msg) -> Result<(), TransportError> {
        let seq = self.t.next_seq();
        publish(&self.out, &[&self.launcher], COORDINATOR, seq, msg)
    }

    /// Waits for a message from the launcher that `pick` takes (a `Stop` aborts).
    fn await_launcher<T>(&mut self, within: Duration, mut pick: impl FnMut(&Msg) -> Option<T>) -> Result<T, BusError> {
        let until = Instant::now() + within;
        loop {
            while let Some(w) = self.control.receive().map_err(transport)? {
                match w.decode() {
                    Some(Msg::Control(c)) if c.kind() == Ok(ControlKind::Stop) => {
                        return Err(BusError::Aborted(STOPPED.into()));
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
            if !self.wake.wait(until - now).map_err(transport)? && orphaned() {
                return Err(BusError::Aborted("the launcher is gone".into()));
            }
        }
    }

    /// Handles what the launcher sent while the coordinator waits for `from`: a `Stop` aborts;
    /// a restarted built-in agent (it missed this frame's task, so the frame is searched again)
    /// or a restarted `from` ends the wait.
    fn read_control(&mut self, from: Addr) -> Result<(), BusError> {
        let slot = slot_of(from);
        while let Some(w) = self.control.receive().map_err(transport)? {
            let Some(m @ Msg::Control(c)) = w.decode() else { continue };
            let agent = c.agent as usize;
            if c.kind() == Ok(ControlKind::Stop) {
                return Err(BusError::Aborted(STOPPED.into()));
            }
            self.note_controller(&m);
            if c.kind() == Ok(ControlKind::Restarted) {
                // A controller back from a restart is asked again from the next request on; the
                // one being waited for gives no command this time.
                if agent < COORDINATOR
                    && let Some(a) = addr_of_slot(agent)
                {
                    return Err(BusError::Restarted(a));
                }
                if agent == slot {
                    return Err(BusError::Restarted(from));
                }
            }
        }
        Ok(())
    }

    /// The first message from `from` that `accept` takes; anything else it sent is outside the
    /// protocol: dropped, traced once per request, and counted (a controller past
    /// [`FLOOD_LIMIT`] is restarted).
    fn read_from(
        &mut self,
        from: Addr,
        accept: &dyn Fn(&Msg) -> bool,
        dropped: &mut usize,
    ) -> Result<Option<Msg>, BusError> {
        let slot = slot_of(from);
        while let Some(w) = self.from[from.index()].receive().map_err(transport)? {
            match w.decode() {
                Some(m) if accept(&m) => return Ok(Some(m)),
                // An agent's hello is the launcher's (it reads the same service); any other
                // control message from an agent is outside the protocol and counts.
                Some(Msg::Control(c)) if c.kind() == Ok(ControlKind::Hello) => {}
                _ => {
                    *dropped += 1;
                    if *dropped == 1 {
                        let (agent, kind) = (self.name(from), w.kind);
                        if self.warned.insert(slot) {
                            warn!(target: "iziman::hierarchy", agent, kind, "message outside the protocol dropped");
                        } else {
                            info!(target: "iziman::hierarchy", agent, kind, "message outside the protocol dropped");
                        }
                    }
                    if controller_index(slot).is_some() && *dropped > FLOOD_LIMIT {
                        warn!(agent = self.name(from), dropped = *dropped, "flooding; asking for a restart");
                        self.ask_restart(slot)?;
                        return Err(BusError::Flooding(from));
                    }
                }
            }
        }
        Ok(None)
    }

    /// `from` missed its deadline: a restart is asked. A controller is optional, so the walk goes
    /// on without its command; a built-in agent is waited for until the launcher restarted it.
    fn missed_deadline(&mut self, from: Addr, deadline: Duration) -> BusError {
        let slot = slot_of(from);
        let ms = deadline.as_millis() as u64;
        warn!(agent = self.name(from), deadline_ms = ms, "deadline missed; asking for a restart");
        if let Err(e) = self.ask_restart(slot) {
            return e;
        }
        if controller_index(slot).is_some() {
            return BusError::Silent(from);
        }
        let restarted = self.await_launcher(Duration::from_secs(60), |m| match m {
            Msg::Control(c) if c.kind() == Ok(ControlKind::Restarted) && c.agent as usize == slot => Some(()),
            _ => None,
        });
        match restarted {
            Ok(()) => BusError::Restarted(from),
            Err(e) => e,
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
    fn asks_ahead(&self) -> bool {
        self.ask_ahead
    }

    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        if !self.available(to) {
            return Err(BusError::Unavailable(to));
        }
        self.sent += 1;
        let seq = self.t.next_seq();
        self.to[to.index()].send(COORDINATOR, seq, msg).map_err(transport)
    }

    fn post(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        if !self.available(to) {
            return Err(BusError::Unavailable(to));
        }
        self.sent += 1;
        let seq = self.t.next_seq();
        self.to[to.index()].post(COORDINATOR, seq, msg).map_err(transport)
    }

    fn recv(&mut self, from: Addr, accept: &dyn Fn(&Msg) -> bool) -> Result<Msg, BusError> {
        let slot = slot_of(from);
        let controller = controller_index(slot);
        let deadline = controller.map(|i| self.controller_deadline[i]).unwrap_or(self.deadline);
        let until = Instant::now() + deadline;
        let mut dropped = 0usize;
        let mut polling = self.poller.start();
        loop {
            self.read_control(from)?;
            // A controller disabled meanwhile (or still being restarted) is not waited for.
            if !self.available(from) {
                return Err(BusError::Unavailable(from));
            }
            if let Some(m) = self.read_from(from, accept, &mut dropped)? {
                return Ok(m);
            }
            let now = Instant::now();
            if now >= until {
                return Err(self.missed_deadline(from, deadline));
            }
            let polled = Instant::now();
            if self.poller.poll(&mut polling) {
                self.waiting += polled.elapsed();
                continue;
            }
            let blocked = Instant::now();
            self.wake.wait(until - now).map_err(transport)?;
            self.waiting += blocked.elapsed();
        }
    }

    fn record(&mut self, record: &Record) -> Result<(), BusError> {
        // Quiet: the launcher drains records on its own tick and on every other wake-up.
        let seq = self.t.next_seq();
        publish(&self.out, &[], COORDINATOR, seq, &Msg::Record(*record)).map_err(transport)
    }

    fn journal(&mut self, frame: u32) -> Result<Option<Record>, BusError> {
        if frame as u64 >= self.journal_len {
            return Ok(None);
        }
        self.tell_launcher(&Msg::Control(Control::new(ControlKind::Journal, COORDINATOR as u8, frame as u64)))
            .map_err(transport)?;
        let r = self.await_launcher(Duration::from_secs(10), |m| match m {
            Msg::Record(r) if r.task.frame == frame => Some(*r),
            _ => None,
        })?;
        Ok(Some(r))
    }
}

/// The coordinator's main: waits for `Start`, runs the walk (resuming from the journal when the
/// launcher has one), reports the outcome, and stays until `Stop`.
pub fn coordinator_process(prefix: &str, cfg: &RunConfig) -> Result<(), HostError> {
    let mut bus = ProcessBus::open(prefix, cfg)?;
    let replay = bus.wait_start().map_err(|e| HostError::Walk(WalkError::Bus(e)))?;
    bus.journal_len = replay;
    if replay > 0 {
        info!(frames = replay, "resuming from the journal");
    }
    let mut coordinator =
        Coordinator::new(cfg.model(), cfg.swarm).with_controllers(cfg.controllers.clone(), cfg.arbitration);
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
        match bus.await_launcher(Duration::from_secs(3600), |_| None::<()>) {
            Ok(()) => {}
            Err(BusError::Aborted(why)) if why == STOPPED => {
                exit_leaving_ports(bus);
                return Ok(());
            }
            Err(_) => return Ok(()),
        }
    }
}
