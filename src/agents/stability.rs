//! The stability agent: the COM particle P*.0 of the paper. It is the only agent that sees the
//! whole candidate posture; it recomputes the closure, the COM and the support polygon and
//! accepts the posture or vetoes it with a reason (GAIT.md section "static stability"). Nothing
//! it vetoes is ever committed.

use crate::agents::{Agent, AgentError};
use crate::gait::{ComRule, Evaluation, Model, Task, evaluate_with};
use crate::protocol::{Msg, Proposal, Verdict};

/// The stability agent.
#[derive(Debug, Clone)]
pub struct StabilityAgent {
    model: Model,
    task: Option<(Task, u32)>,
}

/// The task a proposal must belong to: the current one, this attempt or a later one.
pub(crate) fn current_task(task: &Option<(Task, u32)>, p: &Proposal, agent: &str) -> Result<Task, AgentError> {
    let Some((task, attempt)) = *task else {
        return Err(AgentError::Unexpected { agent: agent.into(), what: "a proposal before any frame task".into() });
    };
    if p.frame != task.frame || p.attempt < attempt {
        return Err(AgentError::Unexpected {
            agent: agent.into(),
            what: format!(
                "a proposal for frame {} attempt {} during frame {} attempt {attempt}",
                p.frame, p.attempt, task.frame
            ),
        });
    }
    Ok(task)
}

/// The verdict on proposal `p` whose evaluation is `e`: accepted unless `e` breaks a constraint.
pub(crate) fn verdict(p: &Proposal, e: &Evaluation) -> Verdict {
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
    }
}

impl StabilityAgent {
    /// A stability agent for this model.
    pub fn new(model: Model) -> Self {
        Self { model, task: None }
    }

    /// Judges one proposal against the current task.
    pub fn judge(&self, p: &Proposal) -> Result<Verdict, AgentError> {
        let task = current_task(&self.task, p, "stability")?;
        Ok(verdict(p, &evaluate_with(&self.model, &task, &p.coords, ComRule::Static)))
    }
}

impl Agent for StabilityAgent {
    fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
        match msg {
            Msg::Task(t) => {
                self.task = Some((Task::try_from(t)?, t.attempt));
                Ok(None)
            }
            Msg::Proposal(p) => Ok(Some(Msg::Verdict(self.judge(p)?))),
            Msg::Commit(_) => Ok(None),
            other => Err(AgentError::Unexpected { agent: "stability".into(), what: format!("{other:?}") }),
        }
    }
}
