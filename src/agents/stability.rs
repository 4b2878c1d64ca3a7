//! The stability agent: the COM particle P*.0 of the paper. It is the only agent that sees the
//! whole candidate posture; it recomputes the closure, the COM and the support polygon and
//! accepts the posture or vetoes it with a reason. Nothing it vetoes is ever committed.
//!
//! It judges by one of two rules ([`ComRule`]):
//! - static (GAIT.md section "static stability", the default): the COM projection stays inside
//!   the support polygon by `min_margin`;
//! - `zmp` (`[stability] model = "zmp"`): dynamic stability. Every constraint of the static rule
//!   but the COM projection holds, and the zero-moment point of the cart-table model
//!   ([`crate::model::zmp`]) at the walk's own timing — the candidate's COM after the two committed
//!   frames the task carries, `dt` apart — is inside the support polygon by `min_margin`, and so
//!   is the ZMP of stopping at once in the next frame (so that holding a posture stays possible).

use crate::agents::{Agent, AgentError};
use crate::model::objective::{ComRule, Evaluation, Model, Task, evaluate_with};
use crate::protocol::{Msg, Proposal, Verdict};

/// The stability agent.
#[derive(Debug, Clone)]
pub struct StabilityAgent {
    model: Model,
    rule: ComRule,
    task: Option<(Task, u32)>,
}

/// The task a proposal must belong to: the current one, this attempt or a later one.
fn current_task(task: &Option<(Task, u32)>, p: &Proposal, agent: &str) -> Result<Task, AgentError> {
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
                self.task = Some((Task::try_from(t)?, t.attempt));
                Ok(None)
            }
            Msg::Proposal(p) => Ok(Some(Msg::Verdict(self.judge(p)?))),
            Msg::Commit(_) => Ok(None),
            other => Err(AgentError::Unexpected { agent: self.name().into(), what: format!("{other:?}") }),
        }
    }
}
