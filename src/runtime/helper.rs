//! The second thread of the in-process runtime running one agent's message at a time for the
//! thread that drives the walk, so that the two swarms of a stage search at once (one on each
//! core). It is the process's [`Team`] thread ([`Team::errand`]), the same thread that shares a
//! lone swarm's scoring: one thread watching for work, never two competing for the second core.
//! The hand-over is a flag both threads watch while work is near (about a microsecond instead
//! of a futex wake-up's tens).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use crate::agents::{Agent, AgentError};
use crate::protocol::Msg;
pub use crate::runtime::team::SPIN;
use crate::runtime::team::{Team, spin_until};

/// An agent both threads may run (never at the same time: the walk's thread waits for the
/// helper's result before it touches the agent again).
pub type SharedAgent = Arc<Mutex<dyn Agent + Send>>;

type Outcome = Result<Option<Msg>, AgentError>;

/// Where the helper leaves a job's outcome.
#[derive(Default)]
struct Slot {
    done: AtomicBool,
    result: Mutex<Option<Outcome>>,
}

/// One job at a time on the team's helper thread.
pub struct Helper {
    team: Arc<Team>,
    slot: Arc<Slot>,
    busy: bool,
}

impl std::fmt::Debug for Helper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Helper {{ busy: {} }}", self.busy)
    }
}

impl Helper {
    /// Jobs on `team`'s helper thread.
    pub fn new(team: Arc<Team>) -> Self {
        Self { team, slot: Arc::new(Slot::default()), busy: false }
    }

    /// Whether a job is out.
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Hands `msg` for `agent` to the helper (which must not be busy).
    pub fn give(&mut self, agent: SharedAgent, msg: Msg) {
        debug_assert!(!self.busy);
        self.slot.done.store(false, Ordering::SeqCst);
        let slot = self.slot.clone();
        self.team.errand(Box::new(move || {
            let outcome =
                catch_unwind(AssertUnwindSafe(|| agent.lock().unwrap_or_else(|e| e.into_inner()).handle(&msg)))
                    .unwrap_or_else(|_| Err(AgentError::Unexpected { agent: "helper".into(), what: "a panic".into() }));
            *slot.result.lock().unwrap_or_else(|e| e.into_inner()) = Some(outcome);
            slot.done.store(true, Ordering::SeqCst);
        }));
        self.busy = true;
    }

    /// Waits for the result of the job out.
    pub fn take(&mut self) -> Outcome {
        debug_assert!(self.busy);
        spin_until(&|| self.slot.done.load(Ordering::SeqCst));
        self.busy = false;
        let r = self.slot.result.lock().unwrap_or_else(|e| e.into_inner()).take();
        r.unwrap_or_else(|| Err(AgentError::Unexpected { agent: "helper".into(), what: "no result".into() }))
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        if self.busy {
            let _ = self.take();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Control, ControlKind};

    /// Answers a control message with its value plus one; panics on value 13.
    struct Echo {
        seen: Vec<u64>,
    }

    impl Agent for Echo {
        fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
            let Msg::Control(c) = msg else { return Ok(None) };
            assert!(c.value != 13, "unlucky");
            self.seen.push(c.value);
            Ok(Some(Msg::Control(Control::new(ControlKind::Done, c.agent, c.value + 1))))
        }
    }

    fn ask(h: &mut Helper, agent: &SharedAgent, value: u64) -> Outcome {
        h.give(agent.clone(), Msg::Control(Control::new(ControlKind::Hello, 0, value)));
        assert!(h.busy());
        h.take()
    }

    #[test]
    fn jobs_come_back_in_order_and_a_panic_is_an_error_not_a_hang() {
        let mut h = Helper::new(Arc::new(Team::start().expect("a thread")));
        let echo = Arc::new(Mutex::new(Echo { seen: Vec::new() }));
        let agent: SharedAgent = echo.clone();
        for v in 100..300 {
            match ask(&mut h, &agent, v) {
                Ok(Some(Msg::Control(c))) => assert_eq!(c.value, v + 1),
                other => panic!("job {v}: {other:?}"),
            }
            if v == 200 {
                // Long enough for the helper to park: it is woken by the next job.
                std::thread::sleep(SPIN * 4);
            }
        }
        assert_eq!(echo.lock().unwrap().seen, (100..300).collect::<Vec<_>>());
        let err = ask(&mut h, &agent, 13).unwrap_err();
        assert!(err.to_string().contains("panic"), "{err}");
        // The helper goes on after a panic.
        assert!(matches!(ask(&mut h, &agent, 14), Ok(Some(_))));
        drop(h);
    }
}
