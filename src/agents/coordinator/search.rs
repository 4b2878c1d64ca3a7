//! One frame's search: the rounds of the hierarchy, bottom to top, and the stability agent's
//! verdict on what they assembled.

use tracing::{debug, info, warn};

use zerocopy::IntoBytes;

use crate::agents::Addr;
use crate::agents::coordinator::ahead::{Ahead, task_after};
use crate::agents::coordinator::bus::{Bus, BusError, WalkError};
use crate::agents::coordinator::state::Coordinator;
use crate::model::coords::{Coords, coords};
use crate::model::joint::{JointId, Pose};
use crate::model::objective::{Evaluation, Model, Task, evaluate, search_fitness};
use crate::model::walk::FrameStats;
use crate::protocol::{AHEAD, Msg, Proposal, SearchReply, SearchRequest, Verdict, decode_reason, digest};

impl Coordinator {
    /// Asks the stability agent to judge candidate `c` of this attempt; with `ahead` (the
    /// candidate's own evaluation and dynamics, when it would commit), the next frame's first
    /// stage is asked while the agent judges.
    pub(super) fn ask_verdict(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        (attempt, candidate): (u32, u32),
        c: &Coords,
        ahead: Option<(&Evaluation, &[[f64; 2]; 6])>,
    ) -> Result<Verdict, WalkError> {
        let frame = task.frame;
        let digest = digest(&self.task_message(task, attempt), c);
        self.nonce = self.nonce.wrapping_add(1);
        let nonce = self.nonce;
        let p = Proposal { frame, attempt, candidate, reserved: 0, coords: *c, nonce, digest };
        bus.send(Addr::Stability, &Msg::Proposal(p))?;
        if let Some((eval, rms)) = ahead {
            self.ask_ahead(bus, eval, rms)?;
        }
        // A verdict answers this proposal only: a late one, a repeated one or one for another
        // candidate or task is dropped (and traced by the bus).
        let accept = move |m: &Msg| {
            matches!(m, Msg::Verdict(v) if v.frame == frame && v.attempt == attempt && v.candidate == candidate
                && v.nonce == nonce && v.digest == digest)
        };
        match bus.recv(Addr::Stability, &accept)? {
            Msg::Verdict(v) => Ok(v),
            other => Err(WalkError::Protocol {
                agent: "stability".into(),
                message: format!("answered with {}", other.kind_name()),
            }),
        }
    }

    /// Has the stability agent judge `c` under this task and attempt (sending the task again
    /// after any restart) and returns its evaluation: for the initial stance and for a hold,
    /// where there is nothing else to fall back on, so a veto fails the walk.
    pub(super) fn judge_or_fail(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        c: &Coords,
    ) -> Result<Evaluation, WalkError> {
        let verdict = loop {
            let r = self
                .discard_ahead(bus)
                .and_then(|_| self.send_task(bus, task, attempt, &[]))
                .and_then(|_| self.ask_verdict(bus, task, (attempt, 0), c, None));
            match r {
                Err(WalkError::Bus(BusError::Restarted(_))) => continue,
                other => break other?,
            }
        };
        if !verdict.accepted() {
            let reason = decode_reason(verdict.reason).ok().flatten().map(|r| r.name()).unwrap_or("unknown");
            return Err(WalkError::NoStablePosture { frame: task.frame, reason });
        }
        let eval = evaluate(&self.model, task, c);
        check_agreement(&eval, &verdict)?;
        if let Some(v) = eval.violation {
            // Accepted by the agent, but it breaks a constraint: never committed.
            return Err(WalkError::NoStablePosture { frame: task.frame, reason: v.reason.name() });
        }
        Ok(eval)
    }

    /// Searches one frame: the rounds of the hierarchy, each stage of a round's swarms (one per
    /// leg's chain, bottom to top: [`Task::stages`]) asked at once with the bests so far, their
    /// bests merged before the next stage. Returns the assembled candidate, with its evaluation
    /// when the search settled (the settling computed it).
    pub(super) fn search_frame(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        fs: &mut FrameStats,
        rms: &mut [[f64; 2]; 6],
    ) -> Result<(Coords, Option<Evaluation>), WalkError> {
        let _span = tracing::debug_span!("search", frame = task.frame, attempt).entered();
        let mut ahead = self.take_ahead(bus, task, attempt)?;
        self.send_task(bus, task, attempt, ahead.as_ref().map_or(&[], |a| a.joints()))?;
        let mut context = coords(&self.model.walker, &self.memory);
        let stages = task.stages();
        let mut by_round = Vec::with_capacity(self.params.rounds);
        // The completed posture of the round before (before the first round, of the start: the
        // committed posture completed under this frame's task), while the search may settle.
        let settles = self.params.settle_rad > 0.0 && self.params.rounds > 1;
        let mut settling = if settles { completed(&self.model, task, &context) } else { None };
        let mut settled = None;
        // Where the search starts from: the memory particles in this frame's task.
        let start_fitness = search_fitness(&self.model, task, &context);
        for round in 0..self.params.rounds as u32 {
            let _r = tracing::debug_span!("round", round).entered();
            fs.rounds += 1;
            for stage in &stages {
                // The first stage may have been asked ahead: under this very task message, so in
                // this context (the coordinates of the task's memory) and of these swarms (the
                // task's first stage).
                let asked = ahead.take().map(|a| a.round());
                // Every swarm of the stage gets the same context, so they may search at once (on
                // other cores, or other threads); then their bests move up together.
                if asked.is_none() {
                    for &j in stage {
                        let (frame, joint) = (task.frame, j.index() as u8);
                        let req = SearchRequest { frame, attempt, round, joint, reserved: [0; 3], context };
                        bus.send(Addr::Swarm(j), &Msg::Search(req))?;
                    }
                }
                let mut next = context;
                for &j in stage {
                    let reply = self.search_reply(bus, task, (attempt, asked.unwrap_or(round)), j)?;
                    if !(reply.best.iter().all(|v| v.is_finite()) && reply.fitness.is_finite()) {
                        // A broken best is not acted on: the joint keeps its context value, and
                        // the stability agent judges the posture as usual.
                        warn!(joint = j.name(), frame = task.frame, round, "a non-finite best was dropped");
                        continue;
                    }
                    fs.iterations += reply.iterations as u64;
                    fs.evaluations += reply.evaluations;
                    next[j.index()] = reply.best;
                    rms[j.index()] = reply.velocity_rms;
                    debug!(
                        joint = j.name(),
                        round,
                        fitness = reply.fitness,
                        coords_deg = %format_args!("[{:.4}, {:.4}]", reply.best[0].to_degrees(), reply.best[1].to_degrees()),
                        "best moves up the hierarchy"
                    );
                }
                context = next;
            }
            // The round's assembled candidate, as the swarms score it.
            by_round.push(search_fitness(&self.model, task, &context));
            if settles && round + 1 < self.params.rounds as u32 {
                let now = completed(&self.model, task, &context);
                if let (Some(before), Some(now)) = (settling, now) {
                    let moved = largest_move(&before.pose, &now.pose);
                    if moved < self.params.settle_rad {
                        debug!(round, moved_deg = moved.to_degrees(), "the completed posture settled");
                        settled = Some(now);
                        break;
                    }
                }
                settling = now;
            }
        }
        let list = by_round.iter().map(|f| format!("{f:.6e}")).collect::<Vec<_>>().join(",");
        info!(frame = task.frame, attempt, start_fitness, fitness_by_round = %list, settled = settled.is_some(), "search converged");
        Ok((context, settled))
    }

    /// The reply of swarm `j` to this round's request.
    fn search_reply(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        (attempt, round): (u32, u32),
        j: JointId,
    ) -> Result<SearchReply, WalkError> {
        let (frame, joint) = (task.frame, j.index() as u8);
        let accept = move |m: &Msg| matches!(m, Msg::Reply(r) if r.frame == frame && r.attempt == attempt && r.round == round && r.joint == joint);
        match bus.recv(Addr::Swarm(j), &accept)? {
            Msg::Reply(r) => Ok(r),
            other => Err(WalkError::Protocol {
                agent: Addr::Swarm(j).name(),
                message: format!("answered with {}", other.kind_name()),
            }),
        }
    }
}

/// Candidate `c` as the stability rule completes it (the planned rule moves it onto the plan),
/// or `None` when it breaks a constraint (nothing to settle on).
fn completed(m: &Model, task: &Task, c: &Coords) -> Option<Evaluation> {
    let e = evaluate(m, task, c);
    e.violation.is_none().then_some(e)
}

/// The largest change of any joint angle between two postures, radians.
fn largest_move(a: &Pose, b: &Pose) -> f64 {
    a.q.iter().flatten().zip(b.q.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The stability agent and the coordinator computed the same COM from the same posture; if not,
/// an agent runs different code or a message was corrupted.
pub(super) fn check_agreement(e: &Evaluation, v: &Verdict) -> Result<(), WalkError> {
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

/// Asking ahead (`ahead.rs`): the coordinator's side.
impl Coordinator {
    /// Asks the next frame's first stage ahead, as if `eval` (with the dynamics `rms`) were
    /// committed, when the bus runs agents at the same time, the plan has a next frame and nothing
    /// asked ahead is still awaited.
    pub(super) fn ask_ahead(
        &mut self,
        bus: &mut dyn Bus,
        eval: &Evaluation,
        rms: &[[f64; 2]; 6],
    ) -> Result<(), WalkError> {
        let Some(next) = self.next else { return Ok(()) };
        if !bus.asks_ahead() || self.ahead.is_some() {
            return Ok(());
        }
        let task = task_after(&next, eval, rms, self.scales, self.frames.last().map(|f| &f.eval));
        let context = coords(&self.model.walker, &eval.pose);
        let joints = next.task.stages().into_iter().next().unwrap_or_default();
        self.ahead_seq = self.ahead_seq.wrapping_add(1);
        let round = AHEAD | (self.ahead_seq & !AHEAD);
        let msg = Msg::Task(task);
        for &j in &joints {
            bus.post(Addr::Swarm(j), &msg)?;
        }
        for &j in &joints {
            let req = SearchRequest {
                frame: task.frame,
                attempt: 0,
                round,
                joint: j.index() as u8,
                reserved: [0; 3],
                context,
            };
            bus.send(Addr::Swarm(j), &Msg::Search(req))?;
        }
        debug!(frame = task.frame, joints = joints.len(), "the next frame's first stage asked ahead");
        self.ahead = Some(Ahead::new(task, joints, round));
        Ok(())
    }

    /// What was asked ahead for `task` at `attempt`, if anything was and its task message is the
    /// one this frame posts; anything else asked ahead is read and thrown away first.
    pub(super) fn take_ahead(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
    ) -> Result<Option<Ahead>, WalkError> {
        let Some(a) = self.ahead.take() else { return Ok(None) };
        if a.task().as_bytes() == self.task_message(task, attempt).as_bytes() {
            return Ok(Some(a));
        }
        self.drop_ahead(bus, a)?;
        Ok(None)
    }

    /// Throws away whatever was asked ahead.
    pub(super) fn discard_ahead(&mut self, bus: &mut dyn Bus) -> Result<(), WalkError> {
        match self.ahead.take() {
            Some(a) => self.drop_ahead(bus, a),
            None => Ok(()),
        }
    }

    /// Reads the replies to what was asked ahead and throws them away.
    pub(super) fn drop_ahead(&mut self, bus: &mut dyn Bus, a: Ahead) -> Result<(), WalkError> {
        debug!(frame = a.task().frame, "what was asked ahead is not this frame's: thrown away");
        for &j in a.joints() {
            let (frame, round, joint) = (a.task().frame, a.round(), j.index() as u8);
            let accept =
                move |m: &Msg| matches!(m, Msg::Reply(r) if r.frame == frame && r.round == round && r.joint == joint);
            bus.recv(Addr::Swarm(j), &accept)?;
        }
        Ok(())
    }
}
