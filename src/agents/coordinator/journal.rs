//! Committing a frame, journaling it, and replaying a journal: what lets a restarted coordinator
//! resume a walk, and the launcher rebuild the walk it writes.

use tracing::{debug, info};

use crate::agents::coordinator::bus::{Bus, WalkError};
use crate::agents::coordinator::state::Coordinator;
use crate::model::coords::Coords;
use crate::model::joint::JointId;
use crate::model::objective::{Evaluation, Model, Task, evaluate};
use crate::model::walk::{FrameRecord, FrameStats, Support, Walk, WalkStats, steps_of};
use crate::protocol::{Malformed, Record, decode_support, support_byte};

/// A posture about to be committed: its coordinates, its evaluation, who supports the walker,
/// whether it holds the previous posture, and the frame's counters and swarm dynamics.
pub(super) struct Committed {
    pub coords: Coords,
    pub eval: Evaluation,
    pub support: Support,
    pub held: bool,
    pub stats: FrameStats,
    pub rms: [[f64; 2]; 6],
}

impl Coordinator {
    /// Commits a frame: the memory particles move, the swarms are told (top down), and the
    /// launcher journals it.
    pub(super) fn commit(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        c: Committed,
    ) -> Result<(), WalkError> {
        let record = Record {
            task: self.task_message(task, attempt),
            coords: c.coords,
            rms: c.rms,
            support: support_byte(c.support),
            held: c.held as u8,
            reserved: [0; 6],
            vetoes: c.stats.vetoes,
            iterations: c.stats.iterations,
            evaluations: c.stats.evaluations,
            rounds: c.stats.rounds,
        };
        if tracing::enabled!(tracing::Level::DEBUG) {
            self.trace_joints(task, &c);
        }
        self.apply(task, c.eval, c.support, c.held, &c.stats, c.rms);
        // The memory particles move with the next task, which carries this pose.
        bus.record(&record)?;
        Ok(())
    }

    /// One line per joint: the committed angles, how the joint got them (searched by its swarm
    /// or derived by closure) and how far the COM particle's projection onto the plan moved it.
    fn trace_joints(&self, task: &Task, c: &Committed) {
        let searched = crate::model::objective::searched_pose(&self.model, task, &c.coords);
        let active = task.active_joints();
        for id in JointId::ALL {
            let (q, s) = (c.eval.pose.joint(id), searched.joint(id));
            let moved = ((q[0] - s[0]).powi(2) + (q[1] - s[1]).powi(2)).sqrt();
            let source = if c.held {
                "held: the previous posture, after repeated vetoes"
            } else if active.contains(&id) {
                "searched: the settled coordinates of its swarm (or the arbitrated command)"
            } else {
                "derived: closes the chain to the planted foot"
            };
            let projected = moved > 1e-9;
            debug!(
                frame = task.frame,
                joint = id.name(),
                pitch_deg = q[0].to_degrees(),
                roll_deg = q[1].to_degrees(),
                searched_pitch_deg = s[0].to_degrees(),
                searched_roll_deg = s[1].to_degrees(),
                source,
                projected,
                "joint committed"
            );
        }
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
        self.stats.add(fs, held);
        info!(frame = task.frame, margin = eval.margin, com_x = eval.com.x, com_y = eval.com.y, held, "commit");
        self.frames.push(FrameRecord { frame: task.frame, step: task.step, phase: task.phase, support, eval, held });
    }

    /// Replays frame `task.frame` from the journal of a previous coordinator process.
    pub(super) fn replay(&mut self, task: &Task, r: &Record, support: Support) -> Result<Evaluation, WalkError> {
        let mismatch = || WalkError::JournalMismatch { frame: task.frame };
        let same = r.task.frame == task.frame
            && r.task
                .memory
                .iter()
                .flatten()
                .zip(self.memory.q.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same || r.support != support_byte(support) {
            return Err(mismatch());
        }
        let eval = evaluate(&self.model, task, &r.coords);
        // Judged again: a journal record that breaks a constraint is not a frame of this walk.
        if eval.violation.is_some() {
            return Err(mismatch());
        }
        self.apply(task, eval, support, r.held == 1, &r.stats(), r.rms);
        Ok(eval)
    }
}

/// Why a journal is not a walk.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// A field did not decode.
    #[error(transparent)]
    Malformed(#[from] Malformed),
    /// A record's posture, judged again, breaks a constraint.
    #[error("frame {frame}: the recorded posture breaks a constraint ({reason})")]
    Violation {
        /// Frame.
        frame: u32,
        /// The constraint.
        reason: &'static str,
    },
}

/// Rebuilds a walk from its journal (what a multi-process run's launcher receives): every frame
/// is evaluated again from its task and committed coordinates, and judged again.
pub fn walk_from_journal(model: &Model, records: &[Record]) -> Result<Walk, JournalError> {
    let mut frames = Vec::with_capacity(records.len());
    let mut stats = WalkStats::default();
    for r in records {
        let task = Task::try_from(&r.task)?;
        let eval = evaluate(model, &task, &r.coords);
        if let Some(v) = eval.violation {
            return Err(JournalError::Violation { frame: task.frame, reason: v.reason.name() });
        }
        let support = decode_support(r.support)?;
        let held = r.held == 1;
        frames.push(FrameRecord { frame: task.frame, step: task.step, phase: task.phase, support, eval, held });
        stats.add(&r.stats(), held);
    }
    Ok(Walk { steps: steps_of(&frames, model.gait.steps), frames, stats })
}
