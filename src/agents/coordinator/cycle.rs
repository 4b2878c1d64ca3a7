//! The walking cycle of Fig. 4(a): the initial stance, then per step a COM shift and a swing,
//! then the final centring; each phase frame by frame, each frame attempt by attempt.

use tracing::{debug, info, info_span, warn};

use crate::agents::coordinator::ahead::{Next, transferred};
use crate::agents::coordinator::bus::{Bus, BusError, WalkError};
use crate::agents::coordinator::journal::Committed;
use crate::agents::coordinator::search::check_agreement;
use crate::agents::coordinator::state::Coordinator;
use crate::model::coords::coords;
use crate::model::gait::{FirstSwing, Goal, Phase, VetoReason};
use crate::model::joint::{Joint, JointId, Pose, Side, Vec3};
use crate::model::objective::{ComRule, Evaluation, Model, Task, double_centre, evaluate, initial_pose, sole_centre};
use crate::model::plan::PlanFrame;
use crate::model::walk::{FrameStats, Support, Walk, WalkStats, steps_of};
use crate::protocol::decode_reason;
use crate::search::arbitration::postures;

impl Coordinator {
    /// Runs one frame to a committed posture: up to `max_retries + 1` attempts, then a hold.
    fn frame(&mut self, bus: &mut dyn Bus, task: &Task, support: Support) -> Result<Evaluation, WalkError> {
        let _span = info_span!("frame", frame = task.frame, step = task.step, phase = task.phase.name()).entered();
        if let Some(r) = bus.journal(task.frame)? {
            return self.replay(task, &r, support);
        }
        let retries = self.model.gait.max_retries as u32;
        let mut fs = FrameStats::default();
        let mut attempt = 0;
        while attempt <= retries {
            match self.attempt(bus, task, support, attempt, &mut fs) {
                Ok(Some(eval)) => return Ok(eval),
                Ok(None) => attempt += 1,
                // A restarted agent missed this attempt's task: search it again.
                Err(WalkError::Bus(BusError::Restarted(a))) => {
                    // What was asked ahead may have been lost with the agent; its replies, if
                    // any come, answer no request of the frame searched again.
                    self.ahead = None;
                    info!(agent = a.name(), frame = task.frame, attempt, "agent restarted; searching the frame again");
                }
                Err(e) => return Err(e),
            }
        }
        // Hold: the committed posture, judged again under this frame's task.
        let attempt = retries + 1;
        let held = coords(&self.model.walker, &self.memory);
        let eval = self.judge_or_fail(bus, task, attempt, &held)?;
        warn!(frame = task.frame, "holding the committed posture after repeated vetoes");
        let c = Committed { coords: held, eval, support, held: true, stats: fs, rms: self.rms };
        self.commit(bus, task, attempt, c)?;
        Ok(eval)
    }

    /// One attempt at a frame: the swarms' search, the controllers' commands, arbitration, then
    /// the arbitrated postures in order until the stability agent accepts one (`Some`, committed)
    /// or has vetoed them all (`None`).
    fn attempt(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        support: Support,
        attempt: u32,
        fs: &mut FrameStats,
    ) -> Result<Option<Evaluation>, WalkError> {
        let mut rms = self.rms;
        let (swarm, settled) = self.search_frame(bus, task, attempt, fs, &mut rms)?;
        let commands = if self.controllers.is_empty() { Vec::new() } else { self.gather(bus, task, attempt, &swarm)? };
        let decisions = self.decisions(task, &swarm, &commands);
        for (k, (c, choices)) in postures(&swarm, &decisions).iter().enumerate() {
            // The search's own evaluation of its candidate when it has one (the same pure
            // function of the same task and bits), else computed.
            let same = c.iter().flatten().zip(swarm.iter().flatten()).all(|(x, y)| x.to_bits() == y.to_bits());
            let eval = match settled {
                Some(e) if same => e,
                _ => evaluate(&self.model, task, c),
            };
            // A candidate that may be committed lets the next frame begin while it is judged.
            let ahead = eval.violation.is_none().then_some((&eval, &rms));
            let verdict = self.ask_verdict(bus, task, (attempt, k as u32), c, ahead)?;
            let reason = if verdict.accepted() {
                check_agreement(&eval, &verdict)?;
                // The coordinator's own evaluation has the last word: an acceptance of a posture
                // that breaks a constraint (a broken or rogue stability agent) is refused.
                let Some(v) = eval.violation else {
                    self.trace_decisions(task, attempt, &decisions, Some(choices));
                    let c = Committed { coords: *c, eval, support, held: false, stats: *fs, rms };
                    self.commit(bus, task, attempt, c)?;
                    return Ok(Some(eval));
                };
                warn!(
                    target: "iziman::hierarchy",
                    frame = task.frame,
                    attempt,
                    candidate = k,
                    reason = v.reason.name(),
                    "the stability agent accepted a posture that breaks a constraint; refused"
                );
                v.reason
            } else {
                decode_reason(verdict.reason)
                    .map_err(|e| WalkError::Protocol { agent: "stability".into(), message: e.to_string() })?
                    .unwrap_or(VetoReason::OutsidePolygon)
            };
            fs.vetoes[VetoReason::ALL.iter().position(|r| *r == reason).unwrap_or(0)] += 1;
            // Where, by name: the stability agent's joint byte, else the coordinator's own
            // evaluation of the same posture (a sole point below the ground).
            let place = match JointId::ALL.get(verdict.joint as usize) {
                Some(id) => id.name().to_string(),
                None => eval
                    .violation
                    .filter(|v| v.reason == reason)
                    .map(|v| crate::model::objective::violation_place(&v, &eval.body))
                    .unwrap_or_default(),
            };
            info!(
                frame = task.frame,
                attempt,
                candidate = k,
                reason = reason.name(),
                joint = if place.is_empty() { "none" } else { place.as_str() },
                value = verdict.value,
                margin = verdict.margin,
                "veto"
            );
        }
        self.trace_decisions(task, attempt, &decisions, None);
        Ok(None)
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
        let vetoes_before = self.stats.vetoes;
        for n in 1..=self.model.gait.max_phase_frames {
            task.frame = self.frames.len() as u32;
            task.memory = self.memory;
            task.com_history = self.com_history();
            let e = self.frame(bus, &task, support)?;
            if done(&self.model, &e) {
                return Ok((n, e));
            }
        }
        let vetoes: Vec<(&str, u64)> = VetoReason::ALL
            .iter()
            .zip(self.stats.vetoes.iter().zip(vetoes_before))
            .map(|(r, (after, before))| (r.name(), after - before))
            .filter(|(_, n)| *n > 0)
            .collect();
        let diagnosis = self.stall_diagnosis(&vetoes);
        warn!(step = task.step, phase = goal, frames = self.model.gait.max_phase_frames, diagnosis, "walk stalled");
        Err(WalkError::Stalled { step: task.step, phase: goal, frames: self.model.gait.max_phase_frames, diagnosis })
    }

    /// Why a phase did not finish, as far as the committed frames tell: the phase's vetoes by
    /// reason, the joints of the last committed posture at (within 0.5° of) a limit, and its margin.
    fn stall_diagnosis(&self, vetoes: &[(&str, u64)]) -> String {
        let limits = &self.model.walker.limits;
        let mut at_limit = Vec::new();
        for id in JointId::ALL {
            let q = self.memory.joint(id);
            for (axis, name) in [(0, "pitch"), (1, "roll")] {
                let [lo, hi] = limits.of(id.joint)[axis];
                if id.joint == Joint::Knee && axis == 1 {
                    continue;
                }
                for (bound, side) in [(lo, "lower"), (hi, "upper")] {
                    if (q[axis] - bound).abs() < 0.5f64.to_radians() {
                        at_limit.push(format!("{}_{name} at its {side} limit {:.1}°", id.name(), bound.to_degrees()));
                    }
                }
            }
        }
        let vetoes = if vetoes.is_empty() {
            "no veto in the phase".to_string()
        } else {
            let list: Vec<String> = vetoes.iter().map(|(r, n)| format!("{r} {n}")).collect();
            format!("vetoes in the phase: {}", list.join(", "))
        };
        let limits = if at_limit.is_empty() {
            "no joint at a limit".to_string()
        } else {
            format!("in its last frame {}", at_limit.join(", "))
        };
        let margin = self.frames.last().map(|f| format!("; last margin {:.4} m", f.eval.margin)).unwrap_or_default();
        format!("{vetoes}; {limits}{margin}")
    }

    /// At a change of support the swing swarms of the leg that just landed hand their particle
    /// dynamics (RMS velocities of their last search) to the same joints of the other leg.
    fn transfer_dynamics(&mut self, from: Side) {
        self.scales = transferred(self.scales, &self.rms, from);
        for joint in [Joint::Hip, Joint::Knee] {
            let (src, dst) = (JointId::new(from, joint), JointId::new(from.other(), joint));
            debug!(
                from = src.name(),
                to = dst.name(),
                rms_pitch = self.rms[src.index()][0],
                "particle dynamics transferred"
            );
        }
    }
    /// Runs the whole walk: the initial stance, `steps` steps (shift, then swing), and the final
    /// centring.
    pub fn run(&mut self, bus: &mut dyn Bus) -> Result<Walk, WalkError> {
        if let ComRule::Planned { .. } = self.model.rule {
            return self.run_planned(bus);
        }
        let m = self.model.clone();
        let g = m.gait;
        let _span = info_span!("walk", steps = g.steps).entered();
        let (pose0, mut feet) = initial_pose(&m);
        let first = match g.first_swing {
            FirstSwing::Left => Side::Left,
            FirstSwing::Right => Side::Right,
        };
        self.start(pose0);

        self.stance(bus, pose0, &feet, first)?;
        let lanes = [feet[0].y, feet[1].y];
        let mut swing = first;
        let mut last_support = first.other();
        for step in 1..=g.steps as u32 {
            self.step(bus, step, swing, &mut feet, lanes)?;
            last_support = swing.other();
            swing = last_support;
        }
        let centre =
            plan(0, Phase::Double, Goal::Centre, last_support, &feet, double_centre(&m.walker, &feet[0], &feet[1]));
        self.phase(bus, centre, Support::Both, |m, e| e.eq14 <= m.centre_tolerance)?;
        let frames = std::mem::take(&mut self.frames);
        Ok(Walk { steps: steps_of(&frames, g.steps), frames, stats: self.stats.clone() })
    }

    /// A new walk from `pose0`: nothing committed, the particle dynamics at their initial scale.
    fn start(&mut self, pose0: Pose) {
        self.memory = pose0;
        self.frames.clear();
        self.stats = WalkStats::default();
        let r = 0.25 * self.params.search_step_rad;
        self.scales = [[r, r]; 6];
        self.rms = self.scales;
    }

    /// The planned rule's walk: every frame of the plan in order, each searched, judged and
    /// committed (or the walk fails); the phases last as long as the plan says.
    fn run_planned(&mut self, bus: &mut dyn Bus) -> Result<Walk, WalkError> {
        let plan = match &self.model.plan {
            Ok(p) => p.clone(),
            Err(e) => return Err(WalkError::Unplannable(e.what.clone())),
        };
        let g = self.model.gait;
        let _span = info_span!("walk", steps = g.steps, frames = plan.frames.len()).entered();
        let (pose0, _) = initial_pose(&self.model);
        self.start(pose0);
        let first = plan.frames[0];
        self.stance(bus, pose0, &first.feet, first.root.other())?;
        let mut support = support_of(&first);
        for (n, pf) in plan.frames.iter().enumerate().skip(1) {
            let now = support_of(pf);
            if landing(support, pf).is_some() {
                info!(step = pf.step, support = pf.root.name(), "change of support");
            }
            if let Some(from) = transfer_at(support, pf) {
                self.transfer_dynamics(from);
            }
            support = now;
            let task = Task {
                memory: self.memory,
                velocity_scale: self.scales,
                com_history: self.com_history(),
                memory_prev: self.memory_prev(),
                ..planned_task(n, pf)
            };
            self.next = plan
                .frames
                .get(n + 1)
                .map(|after| Next { task: planned_task(n + 1, after), transfer: transfer_at(now, after) });
            let e = self.frame(bus, &task, now)?;
            if pf.touchdown {
                info!(
                    step = pf.step,
                    length = e.body.legs[pf.root.other().index()].ankle.x - pf.feet[pf.root.index()].x,
                    "footfall"
                );
            }
        }
        self.next = None;
        let frames = std::mem::take(&mut self.frames);
        Ok(Walk { steps: steps_of(&frames, g.steps), frames, stats: self.stats.clone() })
    }

    /// Frame 0: the initial stance, judged like any other posture.
    fn stance(&mut self, bus: &mut dyn Bus, pose0: Pose, feet: &[Vec3; 2], first: Side) -> Result<(), WalkError> {
        let w = &self.model.walker;
        let centre = double_centre(w, &feet[0], &feet[1]);
        let stance = Task {
            memory: pose0,
            memory_prev: pose0,
            ..plan(0, Phase::Double, Goal::Centre, first.other(), feet, centre)
        };
        if let Some(r) = bus.journal(0)? {
            self.replay(&stance, &r, Support::Both)?;
            return Ok(());
        }
        let c0 = coords(w, &pose0);
        let eval = self.judge_or_fail(bus, &stance, 0, &c0)?;
        let c = Committed {
            coords: c0,
            eval,
            support: Support::Both,
            held: false,
            stats: FrameStats::default(),
            rms: self.rms,
        };
        self.commit(bus, &stance, 0, c)
    }

    /// One step: shift the COM over the support sole, then swing the other foot to its landing
    /// point (the last step closes the feet).
    fn step(
        &mut self,
        bus: &mut dyn Bus,
        step: u32,
        swing: Side,
        feet: &mut [Vec3; 2],
        lanes: [f64; 2],
    ) -> Result<(), WalkError> {
        let m = self.model.clone();
        let g = m.gait;
        let support = swing.other();
        let _s = info_span!("step", step, swing = swing.name()).entered();
        info!(step, support = support.name(), "change of support");
        let shift =
            plan(step, Phase::Double, Goal::Shift, support, feet, sole_centre(&m.walker, &feet[support.index()]));
        let (lift, min) = (m.liftoff_margin, g.min_margin);
        // Under the ZMP rule the walker must also be slow enough to stop over that sole.
        let ready =
            move |_: &Model, e: &Evaluation| e.root_margin >= lift && e.zmp.is_none_or(|z| z.stop_root_margin >= min);
        let (shift_frames, _) = self.phase(bus, shift, Support::Both, ready)?;
        if step > 1 {
            self.transfer_dynamics(support);
        }
        let closing = step == g.steps as u32 && g.steps >= 2;
        let ahead = if closing { 0.0 } else { g.step_length };
        let landing = Vec3::new(feet[support.index()].x + ahead, lanes[swing.index()], m.walker.ankle_height);
        let swing_task = plan(step, Phase::Single, Goal::Swing, support, feet, landing);
        let (swing_frames, e) = self.phase(bus, swing_task, Support::One(support), |_, e| e.touchdown)?;
        let landed = e.body.legs[swing.index()].ankle;
        info!(step, length = landed.x - feet[support.index()].x, swing_frames, shift_frames, "footfall");
        feet[swing.index()] = landed;
        Ok(())
    }
}

/// Who supports the walker in a planned frame.
fn support_of(pf: &PlanFrame) -> Support {
    if pf.phase == Phase::Single { Support::One(pf.root) } else { Support::Both }
}

/// The leg that lands as planned frame `pf` follows a frame with support `before` (one foot,
/// then both).
fn landing(before: Support, pf: &PlanFrame) -> Option<Side> {
    match (before, support_of(pf)) {
        (Support::One(s), Support::Both) => Some(s.other()),
        _ => None,
    }
}

/// The leg whose swing swarms hand their dynamics to the other leg's as planned frame `pf`
/// follows a frame with support `before`: the leg that lands, from the second step on.
fn transfer_at(before: Support, pf: &PlanFrame) -> Option<Side> {
    landing(before, pf).filter(|_| pf.step > 1)
}

/// Planned frame `pf` (number `n`) as a task, before the committed state (memory, dynamics, COM
/// history) fills it in.
fn planned_task(n: usize, pf: &PlanFrame) -> Task {
    Task {
        frame: n as u32,
        step: pf.step,
        phase: pf.phase,
        goal: pf.goal,
        root: pf.root,
        root_ankle: pf.ankles[pf.root.index()],
        other_ankle: pf.ankles[pf.root.other().index()],
        target: pf.swing.unwrap_or(Vec3::new(pf.com[0], pf.com[1], 0.0)),
        memory: Pose::default(),
        velocity_scale: [[0.0; 2]; 6],
        com_history: [Vec3::zeros(); 2],
        memory_prev: Pose::default(),
    }
}

/// The task of a phase, before the committed state (memory, dynamics, COM history) fills it in.
fn plan(step: u32, phase: Phase, goal: Goal, root: Side, feet: &[Vec3; 2], target: Vec3) -> Task {
    Task {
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
        memory_prev: Pose::default(),
    }
}
