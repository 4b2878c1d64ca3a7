//! Asking ahead: while the stability agent judges a frame's candidate, the next frame's first
//! stage of swarms already searches under the task that the candidate's commit would give. The
//! verdict still comes before anything is committed; its answers are used only once the candidate
//! is committed and the coordinator's own next task is that one, bit for bit, and are otherwise
//! read and thrown away. A swarm's search depends only on the task it began and the requests that
//! followed, so the walk is the one asked in turn (docs/ALGORITHM.md item 11, "Asking ahead").
//! The coordinator's side of it is in `search.rs`.

use crate::model::joint::{Joint, JointId, Side};
use crate::model::objective::{Evaluation, Task};
use crate::protocol::FrameTask;

/// The frame after the one being searched, as the plan has it: its task before the committed
/// state fills it in, and the leg whose swing swarms hand their dynamics over as it begins.
#[derive(Debug, Clone, Copy)]
pub(super) struct Next {
    pub task: Task,
    pub transfer: Option<Side>,
}

/// A first stage asked ahead, awaiting its frame.
#[derive(Debug, Clone)]
pub(super) struct Ahead {
    /// The task message it was asked under (attempt 0 of the next frame); the stage's context
    /// (the coordinates of its memory) and its swarms (its first stage) follow from it.
    task: FrameTask,
    /// The swarms asked.
    joints: Vec<JointId>,
    /// The round number of their requests: [`crate::protocol::AHEAD`] and a sequence number.
    round: u32,
}

impl Ahead {
    /// A stage asked ahead: under `task`, of `joints`, with requests of `round`.
    pub fn new(task: FrameTask, joints: Vec<JointId>, round: u32) -> Self {
        Self { task, joints, round }
    }

    /// The task message it was asked under.
    pub fn task(&self) -> &FrameTask {
        &self.task
    }

    /// The round number its requests carry.
    pub fn round(&self) -> u32 {
        self.round
    }

    /// The swarms asked.
    pub fn joints(&self) -> &[JointId] {
        &self.joints
    }
}

/// The next frame's task message as committing `eval` with the dynamics `rms` would make it,
/// after `last` (the evaluation of the frame committed before it, if any) and with the swarms'
/// velocity scales `scales`: what the coordinator's own task message for that frame is after
/// the commit.
pub(super) fn task_after(
    next: &Next,
    eval: &Evaluation,
    rms: &[[f64; 2]; 6],
    scales: [[f64; 2]; 6],
    last: Option<&Evaluation>,
) -> FrameTask {
    let mut t = next.task;
    t.memory = eval.pose;
    t.velocity_scale = match next.transfer {
        Some(from) => transferred(scales, rms, from),
        None => scales,
    };
    t.com_history = [eval.com, last.map_or(eval.com, |e| e.com)];
    t.memory_prev = last.map_or(eval.pose, |e| e.pose);
    FrameTask::new(&t, 0)
}

/// The velocity scales after the swing swarms of leg `from` hand their RMS velocities `rms` to
/// the same joints of the other leg (a change of support).
pub(super) fn transferred(mut scales: [[f64; 2]; 6], rms: &[[f64; 2]; 6], from: Side) -> [[f64; 2]; 6] {
    for joint in [Joint::Hip, Joint::Knee] {
        let (src, dst) = (JointId::new(from, joint), JointId::new(from.other(), joint));
        scales[dst.index()] = rms[src.index()];
    }
    scales
}
