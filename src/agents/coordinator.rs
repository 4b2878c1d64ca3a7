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
use crate::config::{FirstSwing, SwarmParams};
use crate::gait::{
    Coords, Evaluation, Model, Task, coords, double_centre, evaluate, initial_pose, sole_centre,
};
use crate::kinematics::{Joint, JointId, Pose, Side, Vec3};
use crate::protocol::{
    Commit, Dynamics, Goal, Msg, Phase, Proposal, SearchRequest, Verdict, VetoReason,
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
    /// The transport failed.
    #[error("transport: {0}")]
    Transport(String),
}

/// The coordinator's view of the transport: send to one agent, receive from one agent.
pub trait Bus {
    /// Delivers `msg` to `to`.
    fn send(&mut self, to: Addr, msg: &Msg) -> Result<(), BusError>;
    /// Waits for the next message from `from`.
    fn recv(&mut self, from: Addr) -> Result<Msg, BusError>;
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
    pub vetoes: [u64; 7],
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
    frames: Vec<FrameRecord>,
    stats: WalkStats,
}

fn reply_agent(msg: &Msg) -> String {
    format!("{msg:?}")
        .split('(')
        .next()
        .unwrap_or("?")
        .to_string()
}

impl Coordinator {
    /// A coordinator for this model and swarm configuration.
    pub fn new(model: Model, params: SwarmParams) -> Self {
        Self {
            model,
            params,
            memory: Pose::default(),
            frames: Vec::new(),
            stats: WalkStats::default(),
        }
    }

    fn broadcast(&mut self, bus: &mut dyn Bus, msg: &Msg) -> Result<(), WalkError> {
        for a in Addr::all() {
            bus.send(a, msg)?;
        }
        Ok(())
    }

    fn ask_verdict(
        &mut self,
        bus: &mut dyn Bus,
        frame: u32,
        attempt: u32,
        c: &Coords,
    ) -> Result<Verdict, WalkError> {
        bus.send(
            Addr::Stability,
            &Msg::Proposal(Proposal {
                frame,
                attempt,
                coords: *c,
            }),
        )?;
        match bus.recv(Addr::Stability)? {
            Msg::Verdict(v) if v.frame == frame && v.attempt == attempt => Ok(v),
            other => Err(WalkError::Protocol {
                agent: "stability".into(),
                message: format!(
                    "expected the verdict on frame {frame} attempt {attempt}, got {}",
                    reply_agent(&other)
                ),
            }),
        }
    }

    /// Searches one frame: the rounds of the hierarchy, then the stability agent's verdict.
    fn search_frame(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
    ) -> Result<(Coords, Verdict), WalkError> {
        let _span = info_span!("search", frame = task.frame, attempt).entered();
        bus_broadcast_task(self, bus, task, attempt)?;
        let mut context = coords(&self.model.walker, &self.memory);
        let active = task.active_joints();
        for round in 0..self.params.rounds as u32 {
            let _r = tracing::debug_span!("round", round).entered();
            self.stats.rounds += 1;
            for &j in &active {
                let req = SearchRequest {
                    frame: task.frame,
                    attempt,
                    round,
                    joint: j.index() as u8,
                    reserved: [0; 3],
                    context,
                };
                bus.send(Addr::Swarm(j), &Msg::Search(req))?;
                let reply = match bus.recv(Addr::Swarm(j))? {
                    Msg::Reply(r)
                        if r.frame == task.frame
                            && r.attempt == attempt
                            && r.round == round
                            && r.joint == j.index() as u8 =>
                    {
                        r
                    }
                    other => {
                        return Err(WalkError::Protocol {
                            agent: Addr::Swarm(j).name(),
                            message: format!(
                                "expected its reply to round {round} of frame {}, got {}",
                                task.frame,
                                reply_agent(&other)
                            ),
                        });
                    }
                };
                if !(reply.best.iter().all(|v| v.is_finite()) && reply.fitness.is_finite()) {
                    return Err(WalkError::Protocol {
                        agent: Addr::Swarm(j).name(),
                        message: "a non-finite best".into(),
                    });
                }
                self.stats.iterations += reply.iterations as u64;
                self.stats.evaluations += reply.evaluations;
                context[j.index()] = reply.best;
                debug!(
                    joint = j.name(),
                    round,
                    fitness = reply.fitness,
                    "best moves up the hierarchy"
                );
            }
        }
        let verdict = self.ask_verdict(bus, task.frame, attempt, &context)?;
        Ok((context, verdict))
    }

    fn commit(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        eval: Evaluation,
        support: Support,
        held: bool,
    ) -> Result<(), WalkError> {
        self.memory = eval.pose;
        self.broadcast(
            bus,
            &Msg::Commit(Commit {
                frame: task.frame,
                reserved: 0,
                pose: eval.pose.q,
            }),
        )?;
        debug!(
            frame = task.frame,
            margin = eval.margin,
            com_x = eval.com.x,
            com_y = eval.com.y,
            held,
            "commit"
        );
        self.frames.push(FrameRecord {
            frame: task.frame,
            step: task.step,
            phase: task.phase,
            support,
            eval,
            held,
        });
        Ok(())
    }

    /// Runs one frame to a committed posture.
    fn frame(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        support: Support,
    ) -> Result<Evaluation, WalkError> {
        let _span = info_span!(
            "frame",
            frame = task.frame,
            step = task.step,
            phase = task.phase.name()
        )
        .entered();
        let retries = self.model.gait.max_retries as u32;
        for attempt in 0..=retries {
            let (pose, verdict) = self.search_frame(bus, task, attempt)?;
            let eval = evaluate(&self.model, task, &pose);
            if verdict.accepted() {
                check_agreement(&eval, &verdict)?;
                self.commit(bus, task, eval, support, false)?;
                return Ok(eval);
            }
            let reason = VetoReason::decode(verdict.reason)
                .map_err(|e| WalkError::Protocol {
                    agent: "stability".into(),
                    message: e.to_string(),
                })?
                .unwrap_or(VetoReason::OutsidePolygon);
            self.stats.vetoes[VetoReason::ALL
                .iter()
                .position(|r| *r == reason)
                .unwrap_or(0)] += 1;
            info!(
                frame = task.frame,
                attempt,
                reason = reason.name(),
                joint = verdict.joint,
                value = verdict.value,
                margin = verdict.margin,
                "veto"
            );
        }
        // Hold: the committed posture, judged again under this frame's task.
        let attempt = retries + 1;
        bus_broadcast_task(self, bus, task, attempt)?;
        let held = coords(&self.model.walker, &self.memory);
        let verdict = self.ask_verdict(bus, task.frame, attempt, &held)?;
        let eval = evaluate(&self.model, task, &held);
        if !verdict.accepted() {
            let reason = VetoReason::decode(verdict.reason)
                .ok()
                .flatten()
                .map(|r| r.name())
                .unwrap_or("unknown");
            return Err(WalkError::NoStablePosture {
                frame: task.frame,
                reason,
            });
        }
        check_agreement(&eval, &verdict)?;
        self.stats.holds += 1;
        warn!(
            frame = task.frame,
            "holding the committed posture after repeated vetoes"
        );
        self.commit(bus, task, eval, support, true)?;
        Ok(eval)
    }

    /// Runs frames of one phase until `done` holds for a committed frame. Returns the frames spent.
    /// The frames committed so far (all of them when a walk failed).
    pub fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }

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
        let now = evaluate(
            &self.model,
            &task,
            &coords(&self.model.walker, &self.memory),
        );
        if now.violation.is_none() && done(&self.model, &now) {
            return Ok((0, now));
        }
        for n in 1..=self.model.gait.max_phase_frames {
            task.frame = self.frames.len() as u32;
            task.memory = self.memory;
            let e = self.frame(bus, &task, support)?;
            if done(&self.model, &e) {
                return Ok((n, e));
            }
        }
        Err(WalkError::Stalled {
            step: task.step,
            phase: goal,
            frames: self.model.gait.max_phase_frames,
        })
    }

    fn transfer_dynamics(&mut self, bus: &mut dyn Bus, from: Side) -> Result<(), WalkError> {
        for joint in [Joint::Hip, Joint::Knee] {
            let src = JointId::new(from, joint);
            let dst = JointId::new(from.other(), joint);
            let ask = Dynamics {
                joint: src.index() as u8,
                request: 1,
                reserved: [0; 6],
                velocity_rms: [0.0; 2],
            };
            bus.send(Addr::Swarm(src), &Msg::Dynamics(ask))?;
            let got = match bus.recv(Addr::Swarm(src))? {
                Msg::Dynamics(d) if d.request == 0 && d.joint == src.index() as u8 => d,
                other => {
                    return Err(WalkError::Protocol {
                        agent: Addr::Swarm(src).name(),
                        message: format!("expected its dynamics, got {}", reply_agent(&other)),
                    });
                }
            };
            let hand = Dynamics {
                joint: dst.index() as u8,
                request: 0,
                ..got
            };
            bus.send(Addr::Swarm(dst), &Msg::Dynamics(hand))?;
            debug!(
                from = src.name(),
                to = dst.name(),
                rms_pitch = got.velocity_rms[0],
                "particle dynamics transferred"
            );
        }
        Ok(())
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

        // Frame 0: the initial stance, judged like any other posture.
        let stance = Task {
            frame: 0,
            step: 0,
            phase: Phase::Double,
            goal: Goal::Centre,
            root: first.other(),
            root_ankle: feet[first.other().index()],
            other_ankle: feet[first.index()],
            target: double_centre(&m.walker, &feet[0], &feet[1]),
            memory: pose0,
        };
        bus_broadcast_task(self, bus, &stance, 0)?;
        let c0 = coords(&m.walker, &pose0);
        let v = self.ask_verdict(bus, 0, 0, &c0)?;
        if !v.accepted() {
            let reason = VetoReason::decode(v.reason)
                .ok()
                .flatten()
                .map(|r| r.name())
                .unwrap_or("unknown");
            return Err(WalkError::NoStablePosture { frame: 0, reason });
        }
        let e0 = evaluate(&m, &stance, &c0);
        check_agreement(&e0, &v)?;
        self.commit(bus, &stance, e0, Support::Both, false)?;

        let mut steps = Vec::new();
        let mut swing = first;
        let mut last_support = first.other();
        for step in 1..=g.steps as u32 {
            let support = swing.other();
            let _s = info_span!("step", step, swing = swing.name()).entered();
            info!(step, support = support.name(), "change of support");
            let shift = Task {
                frame: 0,
                step,
                phase: Phase::Double,
                goal: Goal::Shift,
                root: support,
                root_ankle: feet[support.index()],
                other_ankle: feet[swing.index()],
                target: sole_centre(&m.walker, &feet[support.index()]),
                memory: self.memory,
            };
            let lift = m.liftoff_margin;
            let (shift_frames, _) =
                self.phase(bus, shift, Support::Both, move |_, e| e.root_margin >= lift)?;
            if step > 1 {
                self.transfer_dynamics(bus, support)?;
            }
            let closing = step == g.steps as u32 && g.steps >= 2;
            let ahead = if closing { 0.0 } else { g.step_length };
            let landing = Vec3::new(
                feet[support.index()].x + ahead,
                lanes[swing.index()],
                m.walker.ankle_height,
            );
            let swing_task = Task {
                frame: 0,
                step,
                phase: Phase::Single,
                goal: Goal::Swing,
                root: support,
                root_ankle: feet[support.index()],
                other_ankle: feet[swing.index()],
                target: landing,
                memory: self.memory,
            };
            let (swing_frames, e) =
                self.phase(bus, swing_task, Support::One(support), |_, e| e.touchdown)?;
            let landed = e.body.legs[swing.index()].ankle;
            let travel = landed.x - feet[swing.index()].x;
            feet[swing.index()] = landed;
            let length = landed.x - feet[support.index()].x;
            info!(step, length, travel, swing_frames, "footfall");
            steps.push(StepRecord {
                step,
                swing,
                length,
                travel,
                swing_frames,
                shift_frames,
                full: step > 1 && !closing,
            });
            last_support = support;
            swing = support;
        }
        let centre = Task {
            frame: 0,
            step: 0,
            phase: Phase::Double,
            goal: Goal::Centre,
            root: last_support,
            root_ankle: feet[last_support.index()],
            other_ankle: feet[last_support.other().index()],
            target: double_centre(&m.walker, &feet[0], &feet[1]),
            memory: self.memory,
        };
        self.phase(bus, centre, Support::Both, |m, e| {
            e.eq14 <= m.centre_tolerance
        })?;
        Ok(Walk {
            frames: std::mem::take(&mut self.frames),
            steps,
            stats: self.stats.clone(),
        })
    }
}

fn bus_broadcast_task(
    c: &mut Coordinator,
    bus: &mut dyn Bus,
    task: &Task,
    attempt: u32,
) -> Result<(), WalkError> {
    c.broadcast(bus, &Msg::Task(task.message(attempt)))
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
