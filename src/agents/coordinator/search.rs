//! One frame's search: the rounds of the hierarchy, bottom to top, and the stability agent's
//! verdict on what they assembled.

use tracing::{debug, info, warn};

use crate::agents::Addr;
use crate::agents::coordinator::bus::{Bus, BusError, WalkError};
use crate::agents::coordinator::state::Coordinator;
use crate::model::coords::{Coords, coords};
use crate::model::joint::{JointId, Pose};
use crate::model::objective::{Evaluation, Model, Task, evaluate, search_fitness};
use crate::model::walk::FrameStats;
use crate::protocol::{Msg, Proposal, SearchReply, SearchRequest, Verdict, decode_reason, digest};

impl Coordinator {
    /// Asks the stability agent to judge candidate `c` of this attempt.
    pub(super) fn ask_verdict(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        (attempt, candidate): (u32, u32),
        c: &Coords,
    ) -> Result<Verdict, WalkError> {
        let frame = task.frame;
        let digest = digest(&self.task_message(task, attempt), c);
        self.nonce = self.nonce.wrapping_add(1);
        let nonce = self.nonce;
        let p = Proposal { frame, attempt, candidate, reserved: 0, coords: *c, nonce, digest };
        bus.send(Addr::Stability, &Msg::Proposal(p))?;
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
            let r = self.send_task(bus, task, attempt).and_then(|_| self.ask_verdict(bus, task, (attempt, 0), c));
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
        self.send_task(bus, task, attempt)?;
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
                // Every swarm of the stage gets the same context, so they may search at once (on
                // other cores, or other threads); then their bests move up together.
                for &j in stage {
                    let (frame, joint) = (task.frame, j.index() as u8);
                    let req = SearchRequest { frame, attempt, round, joint, reserved: [0; 3], context };
                    bus.send(Addr::Swarm(j), &Msg::Search(req))?;
                }
                let mut next = context;
                for &j in stage {
                    let reply = self.search_reply(bus, task, (attempt, round), j)?;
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
