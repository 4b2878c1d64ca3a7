//! The hierarchy coordinator: it owns the walking cycle of Fig. 4(a) and routes every message.
//!
//! Per frame: broadcast the [`FrameTask`]; for each exchange round, ask the active swarms in
//! hierarchy order (root leg ankle → knee, swinging leg knee → hip) to search in the context of
//! the bests so far, each reply updating the context; hand the assembled posture to the stability
//! agent; on acceptance commit it (memory particles move), on a veto search the frame again, and
//! after `max_retries` vetoes hold the committed posture. Phases follow one another: shift the COM
//! over the next support sole (double support), swing the other foot to its landing point (single
//! support), change the support leg and transfer the swing swarms' dynamics to the other leg.
//!
//! The coordinator talks to the agents only through a [`Bus`], so the same code drives agents
//! in this process or in others.

use tracing::{debug, info, info_span, warn};

use crate::agents::Addr;
use crate::arbitration::{Candidate, Choice, Decision, Source, decide, postures};
use crate::config::{Arbitration, ControllerSpec, FirstSwing, SwarmParams};
use crate::gait::{Coords, Evaluation, Model, Task, coords, double_centre, evaluate, initial_pose, sole_centre};
use crate::kinematics::{Joint, JointId, Pose, Side, Vec3};
use crate::protocol::{
    Command, CommandRequest, Commit, Goal, JointMask, Msg, Phase, Proposal, Record, SearchRequest, Verdict, VetoReason,
};

/// A transport failure or a broken agent, as seen by the coordinator.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// An agent refused a message or failed.
    #[error("agent {agent} failed: {message}")]
    Agent {
        /// The agent's name.
        agent: String,
        /// What happened.
        message: String,
    },
    /// The agent missed its deadline or died and the supervisor replaced it: whatever it was
    /// doing must be asked again.
    #[error("agent {} was restarted", .0.name())]
    Restarted(Addr),
    /// A controller missed its deadline; the supervisor was asked to restart it, and the
    /// coordinator goes on without its command.
    #[error("agent {} missed its deadline", .0.name())]
    Silent(Addr),
    /// A controller is being restarted or was disabled: it is not asked.
    #[error("agent {} is not available", .0.name())]
    Unavailable(Addr),
    /// A controller sent far more messages than the protocol asks for; the supervisor was asked
    /// to restart it.
    #[error("agent {} floods the coordinator", .0.name())]
    Flooding(Addr),
    /// The supervisor gave up (restarts exhausted, or a stop was asked).
    #[error("{0}")]
    Aborted(String),
    /// The transport failed.
    #[error("transport: {0}")]
    Transport(String),
}

/// The coordinator's view of the transport. The coordinator routes every message: agents never
/// see each other, only this bus.
pub trait Bus {
    /// Delivers `msg` to `to`.
    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError>;
    /// Delivers `msg` to `to` without waking it: it reads the message before the next one that
    /// does wake it. For messages nobody waits on (tasks, commits), so they cost no wake-up.
    fn post(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError> {
        self.send(to, msg)
    }
    /// Waits for the next message from `from` that `accept` takes. Anything else `from` sends
    /// meanwhile is outside the protocol: the bus drops it and traces it, and never returns it.
    fn recv(&mut self, from: Addr, accept: &dyn Fn(&Msg) -> bool) -> Result<Msg, BusError>;
    /// Hands a committed frame to whoever keeps the journal (the launcher).
    fn record(&mut self, _record: &Record) -> Result<(), BusError> {
        Ok(())
    }
    /// The journal's record of frame `frame`, when this coordinator resumes a walk that a previous
    /// coordinator process started.
    fn journal(&mut self, _frame: u32) -> Result<Option<Record>, BusError> {
        Ok(None)
    }
}

/// Why a walk did not complete.
#[derive(Debug, thiserror::Error)]
pub enum WalkError {
    /// The transport or an agent failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// An agent answered out of turn or out of the hierarchy.
    #[error("protocol violation by {agent}: {message}")]
    Protocol {
        /// The agent.
        agent: String,
        /// What was wrong.
        message: String,
    },
    /// A phase did not finish within `gait.max_phase_frames`.
    #[error("the walk stalled: step {step} ({phase}) did not finish within {frames} frames")]
    Stalled {
        /// Step number.
        step: u32,
        /// Phase goal.
        phase: &'static str,
        /// Frames spent.
        frames: usize,
    },
    /// The journal of a resumed walk does not match what this coordinator computes.
    #[error("frame {frame}: the journal does not match the walk being resumed")]
    JournalMismatch {
        /// Frame.
        frame: u32,
    },
    /// Even holding the committed posture was vetoed.
    #[error("frame {frame}: the stability agent vetoed even the committed posture ({reason})")]
    NoStablePosture {
        /// Frame.
        frame: u32,
        /// Reason.
        reason: &'static str,
    },
}

/// Who supports the walker in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// Both feet.
    Both,
    /// One foot.
    One(Side),
}

impl Support {
    /// Name as written in `trajectory.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Support::Both => "both",
            Support::One(s) => s.name(),
        }
    }
}

/// One committed frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRecord {
    /// Frame number.
    pub frame: u32,
    /// Step (0 outside steps).
    pub step: u32,
    /// Phase.
    pub phase: Phase,
    /// Support.
    pub support: Support,
    /// The committed posture, completed and scored.
    pub eval: Evaluation,
    /// True when this frame holds the previous posture after repeated vetoes.
    pub held: bool,
}

/// One completed step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Step number, 1-based.
    pub step: u32,
    /// The swinging leg.
    pub swing: Side,
    /// Forward distance between the two ankles at footfall, m.
    pub length: f64,
    /// Forward distance the swing foot travelled, m.
    pub travel: f64,
    /// Frames of single support.
    pub swing_frames: usize,
    /// Frames of the double-support shift before it.
    pub shift_frames: usize,
    /// A full step (not the first or last half step).
    pub full: bool,
}

/// Counters of a walk.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WalkStats {
    /// Vetoes per reason, in [`VetoReason::ALL`] order.
    pub vetoes: [u64; 8],
    /// PSO iterations run by all swarms.
    pub iterations: u64,
    /// Objective evaluations by all swarms.
    pub evaluations: u64,
    /// Frames committed as holds.
    pub holds: u64,
    /// Search rounds run.
    pub rounds: u64,
}

impl WalkStats {
    /// Total vetoes.
    pub fn total_vetoes(&self) -> u64 {
        self.vetoes.iter().sum()
    }
}

/// A completed walk.
#[derive(Debug, Clone, PartialEq)]
pub struct Walk {
    /// Every committed frame, in order.
    pub frames: Vec<FrameRecord>,
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// Counters.
    pub stats: WalkStats,
}

/// The hierarchy coordinator.
#[derive(Debug)]
pub struct Coordinator {
    model: Model,
    params: SwarmParams,
    memory: Pose,
    /// Initial velocity scale per swarm (the transferred dynamics).
    scales: [[f64; 2]; 6],
    /// Each swarm's RMS velocity after its last round of the last committed frame.
    rms: [[f64; 2]; 6],
    frames: Vec<FrameRecord>,
    stats: WalkStats,
    controllers: Vec<ControllerSpec>,
    arbitration: Arbitration,
    /// (controller, reason) pairs already reported as warnings.
    warned: std::collections::BTreeSet<(usize, &'static str)>,
}

/// Counters of one frame, journaled with it.
#[derive(Debug, Clone, Copy, Default)]
struct FrameStats {
    vetoes: [u32; 8],
    iterations: u64,
    evaluations: u64,
    rounds: u64,
}

fn kind_of(msg: &Msg) -> &'static str {
    match msg {
        Msg::Task(_) => "a frame task",
        Msg::Search(_) => "a search request",
        Msg::Reply(_) => "a search reply",
        Msg::Proposal(_) => "a proposal",
        Msg::Verdict(_) => "a verdict",
        Msg::Commit(_) => "a commit",
        Msg::Control(_) => "a control message",
        Msg::Record(_) => "a record",
        Msg::Request(_) => "a command request",
        Msg::Command(_) => "a command",
    }
}

impl Coordinator {
    /// A coordinator for this model and swarm configuration.
    pub fn new(model: Model, params: SwarmParams) -> Self {
        let r = 0.25 * params.search_step_rad;
        Self {
            model,
            params,
            memory: Pose::default(),
            scales: [[r, r]; 6],
            rms: [[r, r]; 6],
            frames: Vec::new(),
            stats: WalkStats::default(),
            controllers: Vec::new(),
            arbitration: Arbitration { tolerance: 0.0, swarm_rank: 1 },
            warned: Default::default(),
        }
    }

    /// The same coordinator, also asking these controllers for commands and arbitrating them
    /// against the swarms (`crate::arbitration`).
    pub fn with_controllers(mut self, controllers: Vec<ControllerSpec>, arbitration: Arbitration) -> Self {
        self.controllers = controllers;
        self.arbitration = arbitration;
        self
    }

    /// The COM of the last two committed frames, `[n-1, n-2]` (repeated at the start: the walker
    /// stood still before frame 0).
    fn com_history(&self) -> [Vec3; 2] {
        let n = self.frames.len();
        match n {
            0 => [Vec3::zeros(); 2],
            1 => [self.frames[0].eval.com; 2],
            _ => [self.frames[n - 1].eval.com, self.frames[n - 2].eval.com],
        }
    }

    fn task_message(&self, task: &Task, attempt: u32) -> crate::protocol::FrameTask {
        let mut t = *task;
        t.memory = self.memory;
        t.velocity_scale = self.scales;
        t.com_history = self.com_history();
        t.message(attempt)
    }

    /// The frames committed so far (all of them when a walk failed).
    pub fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }

    /// Posts `msg` to every agent: tasks and commits wake nobody; each agent reads them first
    /// when the request that concerns it arrives.
    fn broadcast(&mut self, bus: &mut dyn Bus, msg: &Msg) -> Result<(), WalkError> {
        for a in Addr::all() {
            bus.post(a, msg)?;
        }
        Ok(())
    }

    fn send_task(&mut self, bus: &mut dyn Bus, task: &Task, attempt: u32) -> Result<(), WalkError> {
        let t = self.task_message(task, attempt);
        self.broadcast(bus, &Msg::Task(t))
    }

    fn ask_verdict(
        &mut self,
        bus: &mut dyn Bus,
        frame: u32,
        (attempt, candidate): (u32, u32),
        c: &Coords,
    ) -> Result<Verdict, WalkError> {
        let p = Proposal { frame, attempt, candidate, reserved: 0, coords: *c };
        bus.send(Addr::Stability, &Msg::Proposal(p))?;
        let accept = move |m: &Msg| matches!(m, Msg::Verdict(v) if v.frame == frame && v.attempt == attempt && v.candidate == candidate);
        match bus.recv(Addr::Stability, &accept)? {
            Msg::Verdict(v) => Ok(v),
            other => Err(WalkError::Protocol {
                agent: "stability".into(),
                message: format!("answered with {}", kind_of(&other)),
            }),
        }
    }

    /// Searches one frame: the rounds of the hierarchy, then the stability agent's verdict.
    fn search_frame(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        fs: &mut FrameStats,
        rms: &mut [[f64; 2]; 6],
    ) -> Result<Coords, WalkError> {
        let _span = tracing::debug_span!("search", frame = task.frame, attempt).entered();
        self.send_task(bus, task, attempt)?;
        let mut context = coords(&self.model.walker, &self.memory);
        let active = task.active_joints();
        let mut by_round = Vec::with_capacity(self.params.rounds);
        // Where the search starts from: the memory particles in this frame's task.
        let start_fitness = evaluate(&self.model, task, &context).fitness;
        for round in 0..self.params.rounds as u32 {
            let _r = tracing::debug_span!("round", round).entered();
            fs.rounds += 1;
            for &j in &active {
                let (frame, joint) = (task.frame, j.index() as u8);
                let req = SearchRequest { frame, attempt, round, joint, reserved: [0; 3], context };
                bus.send(Addr::Swarm(j), &Msg::Search(req))?;
                let accept = move |m: &Msg| matches!(m, Msg::Reply(r) if r.frame == frame && r.attempt == attempt && r.round == round && r.joint == joint);
                let reply = match bus.recv(Addr::Swarm(j), &accept)? {
                    Msg::Reply(r) => r,
                    other => {
                        return Err(WalkError::Protocol {
                            agent: Addr::Swarm(j).name(),
                            message: format!("answered with {}", kind_of(&other)),
                        });
                    }
                };
                if !(reply.best.iter().all(|v| v.is_finite()) && reply.fitness.is_finite()) {
                    // A broken best is not acted on: the joint keeps its context value, and the
                    // stability agent judges the posture as usual.
                    warn!(joint = j.name(), frame, round, "a non-finite best was dropped");
                    continue;
                }
                fs.iterations += reply.iterations as u64;
                fs.evaluations += reply.evaluations;
                context[j.index()] = reply.best;
                rms[j.index()] = reply.velocity_rms;
                debug!(joint = j.name(), round, fitness = reply.fitness, "best moves up the hierarchy");
                // The last swarm of a round scored the whole assembled candidate.
                if by_round.len() == round as usize {
                    by_round.push(reply.fitness);
                } else if let Some(last) = by_round.last_mut() {
                    *last = reply.fitness;
                }
            }
        }
        let list = by_round.iter().map(|f| format!("{f:.6e}")).collect::<Vec<_>>().join(",");
        info!(frame = task.frame, attempt, start_fitness, fitness_by_round = %list, "search converged");
        Ok(context)
    }

    /// Asks every controller for its command on this frame, given the swarms' candidate. A
    /// controller that is silent, floods, was restarted or is disabled gives no command; every
    /// entry that is non-finite, out of range or for a joint it does not claim is rejected. Each
    /// case is traced; none stops the walk.
    fn gather(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        swarm: &Coords,
    ) -> Result<Vec<Command>, WalkError> {
        let mut out = Vec::with_capacity(self.controllers.len());
        let active = task.active_joints().into_iter().fold(JointMask::NONE, JointMask::with);
        let frame = task.frame;
        for i in 0..self.controllers.len() {
            let (name, claims) = (self.controllers[i].name.clone(), self.controllers[i].claims);
            let addr = Addr::Controller(i as u8);
            let req = CommandRequest {
                task: self.task_message(task, attempt),
                controller: i as u8,
                claims: claims.0,
                active: active.0,
                reserved: [0; 5],
                context: *swarm,
            };
            let warned = &mut self.warned;
            // Every rejection is traced; only the first of each kind per controller reaches the
            // terminal as a warning, so a broken controller cannot drown the log.
            let mut reject = |reason: &'static str, detail: String| {
                if warned.insert((i, reason)) {
                    warn!(target: "iziman::controller", controller = name.as_str(), frame, attempt, reason, detail, "command rejected");
                } else {
                    info!(target: "iziman::controller", controller = name.as_str(), frame, attempt, reason, detail, "command rejected");
                }
            };
            let sent = bus.send(addr, &Msg::Request(req));
            let accept = move |m: &Msg| matches!(m, Msg::Command(c) if c.frame == frame && c.attempt == attempt);
            let got = sent.and_then(|_| bus.recv(addr, &accept));
            let cmd = match got {
                Ok(Msg::Command(c)) => c,
                Ok(other) => {
                    reject("malformed", format!("answered with {}", kind_of(&other)));
                    continue;
                }
                Err(BusError::Silent(_)) => {
                    reject("timeout", "no command within its deadline; restart asked".into());
                    continue;
                }
                Err(BusError::Flooding(_)) => {
                    reject("flooding", "too many messages outside the protocol; restart asked".into());
                    continue;
                }
                Err(BusError::Restarted(_)) => {
                    reject("restarted", "the controller was restarted before it answered".into());
                    continue;
                }
                Err(BusError::Unavailable(_)) => {
                    debug!(controller = name.as_str(), frame, "controller unavailable (restarting or disabled)");
                    continue;
                }
                Err(BusError::Agent { message, .. }) => {
                    reject("refused", message);
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            if cmd.controller as usize != i {
                reject("malformed", format!("signed as controller {}", cmd.controller));
                continue;
            }
            let mask = JointMask(cmd.mask);
            if mask.stray_bits() != 0 {
                reject("malformed", format!("joint mask {:#010b} names no joint", cmd.mask));
                continue;
            }
            let mut kept = JointMask::NONE;
            for j in mask.joints() {
                let v = cmd.coords[j.index()];
                if !claims.contains(j) {
                    reject("foreign_joint", format!("commanded {}, which it does not claim", j.name()));
                } else if !v.iter().all(|x| x.is_finite()) {
                    reject("non_finite", format!("{} = {:?}", j.name(), v));
                } else if v.iter().any(|x| x.abs() > std::f64::consts::PI) {
                    reject("out_of_range", format!("{} = {:?}, beyond ±π", j.name(), v));
                } else if active.contains(j) {
                    kept = kept.with(j);
                }
            }
            out.push(Command { mask: kept.0, ..cmd });
        }
        Ok(out)
    }

    /// Settles every searched joint between the swarm and the controllers that commanded it.
    fn decisions(&self, task: &Task, swarm: &Coords, commands: &[Command]) -> Vec<Decision> {
        if commands.iter().all(|c| c.mask == 0) {
            return Vec::new();
        }
        let memory = coords(&self.model.walker, &self.memory);
        let mut out = Vec::new();
        for j in task.active_joints() {
            let mut cands =
                vec![Candidate { source: Source::Swarm, rank: self.arbitration.swarm_rank, value: swarm[j.index()] }];
            for c in commands {
                if JointMask(c.mask).contains(j) {
                    let rank = self.controllers[c.controller as usize].rank;
                    cands.push(Candidate {
                        source: Source::Controller(c.controller),
                        rank,
                        value: c.coords[j.index()],
                    });
                }
            }
            if cands.len() > 1 {
                out.push(decide(j, memory[j.index()], cands, self.arbitration.tolerance));
            }
        }
        out
    }

    fn source_name(&self, s: Source) -> &str {
        match s {
            Source::Swarm => "swarm",
            Source::Controller(i) => &self.controllers[i as usize].name,
        }
    }

    /// Traces each decision with the choice the committed posture made (`None`: every posture
    /// of the attempt was vetoed).
    fn trace_decisions(&self, task: &Task, attempt: u32, decisions: &[Decision], chosen: Option<(usize, &[Choice])>) {
        for (n, d) in decisions.iter().enumerate() {
            let list = d
                .candidates
                .iter()
                .map(|c| format!("{}#{}=({:.5},{:.5})", self.source_name(c.source), c.rank, c.value[0], c.value[1]))
                .collect::<Vec<_>>()
                .join(" ");
            let (winner, reason, choice): (Vec<usize>, &str, String) = match chosen {
                None => (Vec::new(), "all_vetoed", "none".into()),
                Some((_, ch)) => match ch[n] {
                    Choice::Memory => (Vec::new(), "memory_stays", "memory".into()),
                    Choice::Group(0) => (d.groups[0].members.clone(), d.settled.name(), "0".into()),
                    Choice::Group(g) => (d.groups[g].members.clone(), "next_after_veto", g.to_string()),
                },
            };
            let names = |idx: &mut dyn Iterator<Item = usize>| {
                idx.map(|i| self.source_name(d.candidates[i].source).to_string()).collect::<Vec<_>>().join("+")
            };
            let winners = names(&mut winner.iter().copied());
            let losers = names(&mut (0..d.candidates.len()).filter(|i| !winner.contains(i)));
            info!(
                target: "iziman::arbitration",
                frame = task.frame,
                attempt,
                joint = d.joint.name(),
                settled = d.settled.name(),
                reason,
                choice,
                winner = if winners.is_empty() { "none" } else { winners.as_str() },
                losers = losers.as_str(),
                candidates = list.as_str(),
                "arbitration"
            );
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn commit(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        (c, eval): (Coords, Evaluation),
        support: Support,
        held: bool,
        fs: FrameStats,
        rms: [[f64; 2]; 6],
    ) -> Result<(), WalkError> {
        let record = Record {
            task: self.task_message(task, attempt),
            coords: c,
            rms,
            support: match support {
                Support::Both => 0,
                Support::One(Side::Left) => 1,
                Support::One(Side::Right) => 2,
            },
            held: held as u8,
            reserved: [0; 6],
            vetoes: fs.vetoes,
            iterations: fs.iterations,
            evaluations: fs.evaluations,
            rounds: fs.rounds,
        };
        self.apply(task, eval, support, held, &fs, rms);
        // Commits flow back top down; a swarm that misses one loses nothing (the next task
        // carries the memory), so a restart here is not an error.
        match self.broadcast(bus, &Msg::Commit(Commit { frame: task.frame, reserved: 0, pose: eval.pose.q })) {
            Ok(()) | Err(WalkError::Bus(BusError::Restarted(_))) => {}
            Err(e) => return Err(e),
        }
        bus.record(&record)?;
        Ok(())
    }

    fn apply(
        &mut self,
        task: &Task,
        eval: Evaluation,
        support: Support,
        held: bool,
        fs: &FrameStats,
        rms: [[f64; 2]; 6],
    ) {
        self.memory = eval.pose;
        self.rms = rms;
        for (i, v) in fs.vetoes.iter().enumerate() {
            self.stats.vetoes[i] += *v as u64;
        }
        self.stats.iterations += fs.iterations;
        self.stats.evaluations += fs.evaluations;
        self.stats.rounds += fs.rounds;
        self.stats.holds += held as u64;
        info!(frame = task.frame, margin = eval.margin, com_x = eval.com.x, com_y = eval.com.y, held, "commit");
        self.frames.push(FrameRecord { frame: task.frame, step: task.step, phase: task.phase, support, eval, held });
    }

    /// Replays frame `task.frame` from the journal of a previous coordinator process.
    fn replay(&mut self, task: &Task, r: &Record, support: Support) -> Result<Evaluation, WalkError> {
        let mismatch = || WalkError::JournalMismatch { frame: task.frame };
        let same = r.task.frame == task.frame
            && r.task
                .memory
                .iter()
                .flatten()
                .zip(self.memory.q.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            return Err(mismatch());
        }
        let eval = evaluate(&self.model, task, &r.coords);
        let fs =
            FrameStats { vetoes: r.vetoes, iterations: r.iterations, evaluations: r.evaluations, rounds: r.rounds };
        self.apply(task, eval, support, r.held == 1, &fs, r.rms);
        Ok(eval)
    }

    /// Runs one frame to a committed posture.
    fn frame(&mut self, bus: &mut dyn Bus, task: &Task, support: Support) -> Result<Evaluation, WalkError> {
        let _span = info_span!("frame", frame = task.frame, step = task.step, phase = task.phase.name()).entered();
        if let Some(r) = bus.journal(task.frame)? {
            return self.replay(task, &r, support);
        }
        let retries = self.model.gait.max_retries as u32;
        let mut fs = FrameStats::default();
        let mut attempt = 0;
        'attempts: while attempt <= retries {
            let mut rms = self.rms;
            let swarm = match self.search_frame(bus, task, attempt, &mut fs, &mut rms) {
                Err(WalkError::Bus(BusError::Restarted(a))) => {
                    info!(agent = a.name(), frame = task.frame, attempt, "agent restarted; searching the frame again");
                    continue;
                }
                other => other?,
            };
            let commands =
                if self.controllers.is_empty() { Vec::new() } else { self.gather(bus, task, attempt, &swarm)? };
            let decisions = self.decisions(task, &swarm, &commands);
            let tries = postures(&swarm, &decisions);
            for (k, (c, choices)) in tries.iter().enumerate() {
                let verdict = match self.ask_verdict(bus, task.frame, (attempt, k as u32), c) {
                    Err(WalkError::Bus(BusError::Restarted(a))) => {
                        info!(
                            agent = a.name(),
                            frame = task.frame,
                            attempt,
                            "agent restarted; searching the frame again"
                        );
                        continue 'attempts;
                    }
                    other => other?,
                };
                let eval = evaluate(&self.model, task, c);
                if verdict.accepted() {
                    check_agreement(&eval, &verdict)?;
                    self.trace_decisions(task, attempt, &decisions, Some((k, choices)));
                    self.commit(bus, task, attempt, (*c, eval), support, false, fs, rms)?;
                    return Ok(eval);
                }
                let reason = VetoReason::decode(verdict.reason)
                    .map_err(|e| WalkError::Protocol { agent: "stability".into(), message: e.to_string() })?
                    .unwrap_or(VetoReason::OutsidePolygon);
                fs.vetoes[VetoReason::ALL.iter().position(|r| *r == reason).unwrap_or(0)] += 1;
                info!(
                    frame = task.frame,
                    attempt,
                    candidate = k,
                    reason = reason.name(),
                    joint = verdict.joint,
                    value = verdict.value,
                    margin = verdict.margin,
                    "veto"
                );
            }
            self.trace_decisions(task, attempt, &decisions, None);
            attempt += 1;
        }
        // Hold: the committed posture, judged again under this frame's task.
        let attempt = retries + 1;
        let held = coords(&self.model.walker, &self.memory);
        let verdict = loop {
            let r =
                self.send_task(bus, task, attempt).and_then(|_| self.ask_verdict(bus, task.frame, (attempt, 0), &held));
            match r {
                Err(WalkError::Bus(BusError::Restarted(_))) => continue,
                other => break other?,
            }
        };
        let eval = evaluate(&self.model, task, &held);
        if !verdict.accepted() {
            let reason = VetoReason::decode(verdict.reason).ok().flatten().map(|r| r.name()).unwrap_or("unknown");
            return Err(WalkError::NoStablePosture { frame: task.frame, reason });
        }
        check_agreement(&eval, &verdict)?;
        warn!(frame = task.frame, "holding the committed posture after repeated vetoes");
        let rms = self.rms;
        self.commit(bus, task, attempt, (held, eval), support, true, fs, rms)?;
        Ok(eval)
    }

    /// Runs frames of one phase until `done` holds for a committed frame. Returns the frames spent.
    fn phase(
        &mut self,
        bus: &mut dyn Bus,
        mut task: Task,
        support: Support,
        done: impl Fn(&Model, &Evaluation) -> bool,
    ) -> Result<(usize, Evaluation), WalkError> {
        let goal = match task.goal {
            Goal::Shift => "shift",
            Goal::Swing => "swing",
            Goal::Centre => "centre",
        };
        let _span = info_span!("phase", step = task.step, goal).entered();
        task.memory = self.memory;
        task.com_history = self.com_history();
        let now = evaluate(&self.model, &task, &coords(&self.model.walker, &self.memory));
        if now.violation.is_none() && done(&self.model, &now) {
            return Ok((0, now));
        }
        for n in 1..=self.model.gait.max_phase_frames {
            task.frame = self.frames.len() as u32;
            task.memory = self.memory;
            task.com_history = self.com_history();
            let e = self.frame(bus, &task, support)?;
            if done(&self.model, &e) {
                return Ok((n, e));
            }
        }
        Err(WalkError::Stalled { step: task.step, phase: goal, frames: self.model.gait.max_phase_frames })
    }

    /// At a change of support the swing swarms of the leg that just landed hand their particle
    /// dynamics (RMS velocities of their last search) to the same joints of the other leg.
    fn transfer_dynamics(&mut self, from: Side) {
        for joint in [Joint::Hip, Joint::Knee] {
            let (src, dst) = (JointId::new(from, joint), JointId::new(from.other(), joint));
            self.scales[dst.index()] = self.rms[src.index()];
            debug!(
                from = src.name(),
                to = dst.name(),
                rms_pitch = self.rms[src.index()][0],
                "particle dynamics transferred"
            );
        }
    }

    /// Runs the whole walk.
    pub fn run(&mut self, bus: &mut dyn Bus) -> Result<Walk, WalkError> {
        let m = self.model.clone();
        let g = m.gait;
        let _span = info_span!("walk", steps = g.steps).entered();
        let (pose0, mut feet) = initial_pose(&m);
        let lanes = [feet[0].y, feet[1].y];
        let first = match g.first_swing {
            FirstSwing::Left => Side::Left,
            FirstSwing::Right => Side::Right,
        };
        self.memory = pose0;
        self.frames.clear();
        self.stats = WalkStats::default();
        let r = 0.25 * self.params.search_step_rad;
        self.scales = [[r, r]; 6];
        self.rms = self.scales;
        let task = |step, phase, goal, root: Side, feet: &[Vec3; 2], target| Task {
            frame: 0,
            step,
            phase,
            goal,
            root,
            root_ankle: feet[root.index()],
            other_ankle: feet[root.other().index()],
            target,
            memory: Pose::default(),
            velocity_scale: [[0.0; 2]; 6],
            com_history: [Vec3::zeros(); 2],
        };

        // Frame 0: the initial stance, judged like any other posture.
        let stance =
            task(0, Phase::Double, Goal::Centre, first.other(), &feet, double_centre(&m.walker, &feet[0], &feet[1]));
        if let Some(r) = bus.journal(0)? {
            self.replay(&Task { memory: pose0, ..stance }, &r, Support::Both)?;
        } else {
            let c0 = coords(&m.walker, &pose0);
            let v = loop {
                let r = self.send_task(bus, &stance, 0).and_then(|_| self.ask_verdict(bus, 0, (0, 0), &c0));
                match r {
                    Err(WalkError::Bus(BusError::Restarted(_))) => continue,
                    other => break other?,
                }
            };
            if !v.accepted() {
                let reason = VetoReason::decode(v.reason).ok().flatten().map(|r| r.name()).unwrap_or("unknown");
                return Err(WalkError::NoStablePosture { frame: 0, reason });
            }
            let e0 = evaluate(&m, &Task { memory: pose0, ..stance }, &c0);
            check_agreement(&e0, &v)?;
            let rms = self.rms;
            self.commit(
                bus,
                &Task { memory: pose0, ..stance },
                0,
                (c0, e0),
                Support::Both,
                false,
                FrameStats::default(),
                rms,
            )?;
        }

        let mut swing = first;
        let mut last_support = first.other();
        for step in 1..=g.steps as u32 {
            let support = swing.other();
            let _s = info_span!("step", step, swing = swing.name()).entered();
            info!(step, support = support.name(), "change of support");
            let shift =
                task(step, Phase::Double, Goal::Shift, support, &feet, sole_centre(&m.walker, &feet[support.index()]));
            let (lift, min) = (m.liftoff_margin, g.min_margin);
            // Under the ZMP rule the walker must also be slow enough to stop over that sole.
            let ready = move |_: &Model, e: &Evaluation| {
                e.root_margin >= lift && e.zmp.is_none_or(|z| z.stop_root_margin >= min)
            };
            let (shift_frames, _) = self.phase(bus, shift, Support::Both, ready)?;
            if step > 1 {
                self.transfer_dynamics(support);
            }
            let closing = step == g.steps as u32 && g.steps >= 2;
            let ahead = if closing { 0.0 } else { g.step_length };
            let landing = Vec3::new(feet[support.index()].x + ahead, lanes[swing.index()], m.walker.ankle_height);
            let swing_task = task(step, Phase::Single, Goal::Swing, support, &feet, landing);
            let (swing_frames, e) = self.phase(bus, swing_task, Support::One(support), |_, e| e.touchdown)?;
            let landed = e.body.legs[swing.index()].ankle;
            info!(step, length = landed.x - feet[support.index()].x, swing_frames, shift_frames, "footfall");
            feet[swing.index()] = landed;
            last_support = support;
            swing = support;
        }
        let centre =
            task(0, Phase::Double, Goal::Centre, last_support, &feet, double_centre(&m.walker, &feet[0], &feet[1]));
        self.phase(bus, centre, Support::Both, |m, e| e.eq14 <= m.centre_tolerance)?;
        let frames = std::mem::take(&mut self.frames);
        Ok(Walk { steps: steps_of(&frames, g.steps), frames, stats: self.stats.clone() })
    }
}

/// The steps of a walk, read off its committed frames: a step is a run of single-support frames
/// ending in a touchdown; its length is the forward distance between the ankles then.
pub fn steps_of(frames: &[FrameRecord], requested: usize) -> Vec<StepRecord> {
    let mut steps = Vec::new();
    let Some(first) = frames.first() else { return steps };
    let mut feet = [first.eval.body.legs[0].ankle, first.eval.body.legs[1].ankle];
    let (mut i, mut doubles) = (1, 0);
    while i < frames.len() {
        let Support::One(support) = frames[i].support else {
            doubles += 1;
            i += 1;
            continue;
        };
        let start = i;
        while i < frames.len() && frames[i].support == Support::One(support) {
            i += 1;
        }
        let last = &frames[i - 1];
        if !last.eval.touchdown {
            break;
        }
        let swing = support.other();
        let landed = last.eval.body.legs[swing.index()].ankle;
        let step = steps.len() as u32 + 1;
        let closing = step as usize == requested && requested >= 2;
        steps.push(StepRecord {
            step,
            swing,
            length: landed.x - feet[support.index()].x,
            travel: landed.x - feet[swing.index()].x,
            swing_frames: i - start,
            shift_frames: doubles,
            full: step > 1 && !closing,
        });
        feet[swing.index()] = landed;
        doubles = 0;
    }
    steps
}

impl Walk {
    /// Rebuilds a walk from its journal (what a multi-process run's launcher receives): every
    /// frame is evaluated again from its task and committed coordinates.
    pub fn from_journal(model: &Model, records: &[Record]) -> Result<Walk, crate::protocol::Malformed> {
        let mut frames = Vec::with_capacity(records.len());
        let mut stats = WalkStats::default();
        for r in records {
            let task = Task::try_from(&r.task)?;
            let eval = evaluate(model, &task, &r.coords);
            let support = match r.support {
                1 => Support::One(Side::Left),
                2 => Support::One(Side::Right),
                _ => Support::Both,
            };
            frames.push(FrameRecord {
                frame: task.frame,
                step: task.step,
                phase: task.phase,
                support,
                eval,
                held: r.held == 1,
            });
            for (k, v) in r.vetoes.iter().enumerate() {
                stats.vetoes[k] += *v as u64;
            }
            stats.iterations += r.iterations;
            stats.evaluations += r.evaluations;
            stats.rounds += r.rounds;
            stats.holds += (r.held == 1) as u64;
        }
        Ok(Walk { steps: steps_of(&frames, model.gait.steps), frames, stats })
    }
}

/// The stability agent and the coordinator computed the same COM from the same posture; if not,
/// an agent runs different code or a message was corrupted.
fn check_agreement(e: &Evaluation, v: &Verdict) -> Result<(), WalkError> {
    let same = e.com.x.to_bits() == v.com[0].to_bits()
        && e.com.y.to_bits() == v.com[1].to_bits()
        && e.com.z.to_bits() == v.com[2].to_bits();
    if same {
        Ok(())
    } else {
        Err(WalkError::Protocol {
            agent: "stability".into(),
            message: format!(
                "accepted a posture whose COM it computed as {:?}, not {:?}",
                v.com,
                [e.com.x, e.com.y, e.com.z]
            ),
        })
    }
}

impl WalkError {
    /// A stable number for each kind of failure, carried in `Control::code` across processes.
    pub fn code(&self) -> u64 {
        match self {
            WalkError::Bus(_) => 1,
            WalkError::Protocol { .. } => 2,
            WalkError::Stalled { .. } => 3,
            WalkError::JournalMismatch { .. } => 4,
            WalkError::NoStablePosture { .. } => 5,
        }
    }
}
