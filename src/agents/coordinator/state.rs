//! The coordinator's state: the model, the committed pose and frames, the particle dynamics
//! handed between the legs, the controllers it asks, and the messages that carry its state.

use crate::agents::Addr;
use crate::agents::coordinator::ahead::{Ahead, Next};
use crate::agents::coordinator::bus::{Bus, WalkError};
use crate::config::{Arbitration, ControllerSpec, SwarmParams};
use crate::model::joint::{JointId, Pose, Vec3};
use crate::model::objective::{Model, Task};
use crate::model::walk::{FrameRecord, WalkStats};
use crate::protocol::{FrameTask, Msg};

/// The hierarchy coordinator.
#[derive(Debug)]
pub struct Coordinator {
    pub(super) model: Model,
    pub(super) params: SwarmParams,
    pub(super) memory: Pose,
    /// Initial velocity scale per swarm (the transferred dynamics).
    pub(super) scales: [[f64; 2]; 6],
    /// Each swarm's RMS velocity after its last round of the last committed frame.
    pub(super) rms: [[f64; 2]; 6],
    pub(super) frames: Vec<FrameRecord>,
    pub(super) stats: WalkStats,
    pub(super) controllers: Vec<ControllerSpec>,
    pub(super) arbitration: Arbitration,
    /// (controller, reason) pairs already reported as warnings.
    pub(super) warned: std::collections::BTreeSet<(usize, &'static str)>,
    /// The last proposal's nonce.
    pub(super) nonce: u64,
    /// The frame after the one being searched, when the plan knows it (`ahead`).
    pub(super) next: Option<Next>,
    /// The next frame's first stage, asked while the stability agent judged.
    pub(super) ahead: Option<Ahead>,
    /// Tells the requests asked ahead apart.
    pub(super) ahead_seq: u32,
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
            nonce: 0,
            next: None,
            ahead: None,
            ahead_seq: 0,
        }
    }

    /// The same coordinator, also asking these controllers for commands and arbitrating them
    /// against the swarms (`crate::search::arbitration`).
    pub fn with_controllers(mut self, controllers: Vec<ControllerSpec>, arbitration: Arbitration) -> Self {
        self.controllers = controllers;
        self.arbitration = arbitration;
        self
    }

    /// The COM of the last two committed frames, `[n-1, n-2]` (repeated at the start: the walker
    /// stood still before frame 0).
    pub(super) fn com_history(&self) -> [Vec3; 2] {
        let n = self.frames.len();
        match n {
            0 => [Vec3::zeros(); 2],
            1 => [self.frames[0].eval.com; 2],
            _ => [self.frames[n - 1].eval.com, self.frames[n - 2].eval.com],
        }
    }

    /// The pose committed before the last (the last at the start: the walker stood still).
    pub(super) fn memory_prev(&self) -> Pose {
        let n = self.frames.len();
        if n >= 2 { self.frames[n - 2].eval.pose } else { self.memory }
    }

    /// The message of `task` at this attempt, carrying the committed state (memory particles,
    /// transferred dynamics, COM history).
    pub(super) fn task_message(&self, task: &Task, attempt: u32) -> FrameTask {
        let mut t = *task;
        t.memory = self.memory;
        t.velocity_scale = self.scales;
        t.com_history = self.com_history();
        t.memory_prev = self.memory_prev();
        FrameTask::new(&t, attempt)
    }

    /// The frames committed so far (all of them when a walk failed).
    pub fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }

    /// Posts the frame's task to the swarms it asks to search and to the stability agent: it wakes
    /// nobody; each agent reads it first when the request that concerns it arrives. A swarm whose
    /// joint this frame derives by closure is not asked, so it is not told: the task it gets next
    /// carries the committed pose, its memory particle (a swarm's search depends only on the task
    /// it begins and the requests that follow, so the walk is the one of a swarm told every frame).
    /// The swarms in `told` have it already (asked ahead).
    pub(super) fn send_task(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        told: &[JointId],
    ) -> Result<(), WalkError> {
        let t = self.task_message(task, attempt);
        let msg = Msg::Task(t);
        for j in task.active_joints() {
            if !told.contains(&j) {
                bus.post(Addr::Swarm(j), &msg)?;
            }
        }
        bus.post(Addr::Stability, &msg)?;
        Ok(())
    }
}
