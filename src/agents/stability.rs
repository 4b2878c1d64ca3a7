//! The stability agent: the COM particle P*.0 of the paper. It is the only agent that sees the
//! whole candidate posture; it recomputes the closure, the COM and the support polygon and
//! accepts the posture or vetoes it with a reason. Nothing it vetoes is ever committed.
//!
//! It judges by one of three rules ([`ComRule`]):
//! - planned (the default, `iziman-zmp`): the walk planned ahead ([`crate::model::plan`]); the
//!   contract's central-difference ZMP of the frame and of the one before inside the support
//!   polygon by `min_margin`, joint speeds and accelerations, and how far the posture had to be
//!   moved onto the plan;
//! - static (GAIT.md section "static stability", `iziman-stability`): the COM projection stays
//!   inside the support polygon by `min_margin`;
//! - `zmp` (`[stability] model = "zmp"`): dynamic stability. Every constraint of the static rule
//!   but the COM projection holds, and the zero-moment point of the cart-table model
//!   ([`crate::model::zmp`]) at the walk's own timing — the candidate's COM after the two committed
//!   frames the task carries, `dt` apart — is inside the support polygon by `min_margin`, and so
//!   is the ZMP of stopping at once in the next frame (so that holding a posture stays possible).

use crate::agents::{Agent, AgentError};
use crate::model::objective::{ComRule, Evaluation, Model, Task, evaluate_with};
use crate::protocol::{FrameTask, Msg, Proposal, Verdict, digest};

/// The stability agent.
#[derive(Debug, Clone)]
pub struct StabilityAgent {
    model: Model,
    rule: ComRule,
    task: Option<(Task, FrameTask)>,
}

/// The task a proposal must belong to: the current one, this very attempt, and — by its digest —
/// exactly the task this agent holds, with exactly these coordinates.
fn current_task(task: &Option<(Task, FrameTask)>, p: &Proposal, agent: &str) -> Result<Task, AgentError> {
    let Some((task, ft)) = *task else {
        return Err(AgentError::Unexpected { agent: agent.into(), what: "a proposal before any frame task".into() });
    };
    let attempt = ft.attempt;
    if p.frame != task.frame || p.attempt != attempt {
        return Err(AgentError::Unexpected {
            agent: agent.into(),
            what: format!(
                "a proposal for frame {} attempt {} during frame {} attempt {attempt}",
                p.frame, p.attempt, task.frame
            ),
        });
    }
    if digest(&ft, &p.coords) != p.digest {
        return Err(AgentError::Unexpected {
            agent: agent.into(),
            what: format!(
                "a proposal for frame {} attempt {} whose digest is not that of the task held (frame {} attempt {attempt}) and its coordinates",
                p.frame, p.attempt, task.frame
            ),
        });
    }
    Ok(task)
}

/// The verdict on proposal `p` whose evaluation is `e`: accepted unless `e` breaks a constraint.
fn verdict(p: &Proposal, e: &Evaluation) -> Verdict {
    let (reason, joint, value) = match e.violation {
        None => (0, u8::MAX, e.margin),
        Some(v) => (v.reason as u8, v.joint.map(|j| j.index() as u8).unwrap_or(u8::MAX), v.value),
    };
    Verdict {
        frame: p.frame,
        attempt: p.attempt,
        candidate: p.candidate,
        reason,
        joint,
        reserved: [0; 2],
        value,
        margin: e.margin,
        fitness: e.eq14,
        com: [e.com.x, e.com.y, e.com.z],
        nonce: p.nonce,
        digest: p.digest,
    }
}

impl StabilityAgent {
    /// The static stability agent for this model.
    pub fn new(model: Model) -> Self {
        Self::with_rule(model, ComRule::Static)
    }

    /// The stability agent judging by `rule`.
    pub fn with_rule(model: Model, rule: ComRule) -> Self {
        Self { model, rule, task: None }
    }

    /// `stability` or `zmp`, by rule (in errors).
    fn name(&self) -> &'static str {
        if self.rule == ComRule::Static { "stability" } else { "zmp" }
    }

    /// Judges one proposal against the current task.
    pub fn judge(&self, p: &Proposal) -> Result<Verdict, AgentError> {
        let task = current_task(&self.task, p, self.name())?;
        Ok(verdict(p, &evaluate_with(&self.model, &task, &p.coords, self.rule)))
    }
}

impl Agent for StabilityAgent {
    fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
        match msg {
            Msg::Task(t) => {
                self.task = Some((Task::try_from(t)?, *t));
                Ok(None)
            }
            Msg::Proposal(p) => Ok(Some(Msg::Verdict(self.judge(p)?))),
            other => Err(AgentError::Unexpected { agent: self.name().into(), what: format!("{other:?}") }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::coords::coords;
    use crate::model::gait::{Goal, Phase};
    use crate::model::joint::{Side, Vec3};
    use crate::model::objective::initial_pose;

    #[test]
    fn a_verdict_is_bound_to_the_task_and_the_posture_judged() {
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml"));
        let model = crate::config::load(path).unwrap().model();
        let (pose, ankles) = initial_pose(&model);
        let task = Task {
            frame: 0,
            step: 0,
            phase: Phase::Double,
            goal: Goal::Centre,
            root: Side::Right,
            root_ankle: ankles[1],
            other_ankle: ankles[0],
            target: Vec3::zeros(),
            memory: pose,
            velocity_scale: [[0.0; 2]; 6],
            com_history: [Vec3::zeros(); 2],
            memory_prev: pose,
        };
        let ft = FrameTask::new(&task, 0);
        let c = coords(&model.walker, &pose);
        let mut agent = StabilityAgent::new(model);
        agent.handle(&Msg::Task(ft)).unwrap();
        let p =
            Proposal { frame: 0, attempt: 0, candidate: 0, reserved: 0, coords: c, nonce: 7, digest: digest(&ft, &c) };
        let v = agent.judge(&p).unwrap();
        assert_eq!((v.nonce, v.digest), (7, p.digest));
        // Another posture under that digest, another attempt, a task that changed since.
        let mut moved = c;
        moved[0][0] += 1e-3;
        assert!(agent.judge(&Proposal { coords: moved, ..p }).is_err());
        assert!(agent.judge(&Proposal { attempt: 1, ..p }).is_err());
        let mut later = task;
        later.memory.q[0][0] += 1e-3;
        agent.handle(&Msg::Task(FrameTask::new(&later, 0))).unwrap();
        assert!(agent.judge(&p).is_err());
    }
}
