//! The `zmp` stability agent: it judges dynamic rather than static stability. A candidate passes
//! when every constraint of the static agent but the COM projection holds, and the zero-moment
//! point of the cart-table model ([`crate::zmp`]) at the walk's own timing — the candidate's COM
//! after the two committed frames the task carries, `dt` apart — is inside the support polygon
//! by at least `min_margin`. Selected by `[stability] model = "zmp"` (under which the swarms
//! search for the same thing, [`crate::gait::ComRule::Zmp`]).

use crate::agents::stability::{current_task, verdict};
use crate::agents::{Agent, AgentError};
use crate::gait::{ComRule, Model, Task, evaluate_with};
use crate::protocol::{Msg, Proposal, Verdict};

/// The ZMP stability agent.
#[derive(Debug, Clone)]
pub struct ZmpAgent {
    model: Model,
    gravity: f64,
    task: Option<(Task, u32)>,
}

impl ZmpAgent {
    /// A ZMP agent for this model and gravity (m/s²).
    pub fn new(model: Model, gravity: f64) -> Self {
        Self { model, gravity, task: None }
    }

    /// Judges one proposal against the current task.
    pub fn judge(&self, p: &Proposal) -> Result<Verdict, AgentError> {
        let task = current_task(&self.task, p, "zmp")?;
        let e = evaluate_with(&self.model, &task, &p.coords, ComRule::Zmp { gravity: self.gravity });
        Ok(verdict(p, &e))
    }
}

impl Agent for ZmpAgent {
    fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
        match msg {
            Msg::Task(t) => {
                self.task = Some((Task::try_from(t)?, t.attempt));
                Ok(None)
            }
            Msg::Proposal(p) => Ok(Some(Msg::Verdict(self.judge(p)?))),
            Msg::Commit(_) => Ok(None),
            other => Err(AgentError::Unexpected { agent: "zmp".into(), what: format!("{other:?}") }),
        }
    }
}
