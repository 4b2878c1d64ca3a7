//! A second thread for the in-process runtime: it handles one agent's message at a time for the
//! thread that drives the walk, so that the two swarms of a stage search at once (one on each
//! core). The hand-over is a flag in shared memory that both threads watch while work is near
//! (a spin of [`SPIN`] at most, about a microsecond per hand-over instead of a futex wake-up's
//! tens), then the helper parks until it is given something.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::agents::{Agent, AgentError};
use crate::protocol::Msg;

/// How long the helper watches for the next job before it parks.
pub const SPIN: Duration = Duration::from_micros(500);

const IDLE: u8 = 0;
const JOB: u8 = 1;
const DONE: u8 = 2;
const QUIT: u8 = 3;

/// An agent both threads may run (never at the same time: the walk's thread waits for the
/// helper's result before it touches the agent again).
pub type SharedAgent = Arc<Mutex<dyn Agent + Send>>;

type Outcome = Result<Option<Msg>, AgentError>;

struct Slot {
    state: AtomicU8,
    parked: AtomicBool,
    job: Mutex<Option<(SharedAgent, Msg)>>,
    result: Mutex<Option<Outcome>>,
}

/// The helper thread and its one job slot.
pub struct Helper {
    slot: Arc<Slot>,
    thread: Option<JoinHandle<()>>,
    busy: bool,
}

impl std::fmt::Debug for Helper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Helper {{ busy: {} }}", self.busy)
    }
}

impl Helper {
    /// Starts the thread; `None` if the system refuses one (the walk then runs on one thread).
    pub fn start() -> Option<Self> {
        let slot = Arc::new(Slot {
            state: AtomicU8::new(IDLE),
            parked: AtomicBool::new(false),
            job: Mutex::new(None),
            result: Mutex::new(None),
        });
        let s = slot.clone();
        let thread = std::thread::Builder::new().name("iziman-helper".into()).spawn(move || serve(&s)).ok()?;
        Some(Self { slot, thread: Some(thread), busy: false })
    }

    /// Whether a job is out.
    pub fn busy(&self) -> bool {
        self.busy
    }

    /// Hands `msg` for `agent` to the helper (which must not be busy).
    pub fn give(&mut self, agent: SharedAgent, msg: Msg) {
        debug_assert!(!self.busy);
        *self.slot.job.lock().unwrap_or_else(|e| e.into_inner()) = Some((agent, msg));
        self.slot.state.store(JOB, Ordering::SeqCst);
        if self.slot.parked.load(Ordering::SeqCst)
            && let Some(t) = &self.thread
        {
            t.thread().unpark();
        }
        self.busy = true;
    }

    /// Waits for the result of the job out.
    pub fn take(&mut self) -> Outcome {
        debug_assert!(self.busy);
        let start = Instant::now();
        let mut spins = 0u32;
        while self.slot.state.load(Ordering::SeqCst) != DONE {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) && start.elapsed() > SPIN {
                // The helper was descheduled (a busy machine): give the core away meanwhile.
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        self.busy = false;
        let r = self.slot.result.lock().unwrap_or_else(|e| e.into_inner()).take();
        self.slot.state.store(IDLE, Ordering::SeqCst);
        r.unwrap_or_else(|| Err(AgentError::Unexpected { agent: "helper".into(), what: "no result".into() }))
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        if self.busy {
            let _ = self.take();
        }
        self.slot.state.store(QUIT, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

fn serve(slot: &Slot) {
    loop {
        let since = Instant::now();
        let mut spins = 0u32;
        loop {
            match slot.state.load(Ordering::SeqCst) {
                JOB => break,
                QUIT => return,
                _ => {}
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(256) && since.elapsed() > SPIN {
                slot.parked.store(true, Ordering::SeqCst);
                if slot.state.load(Ordering::SeqCst) == IDLE || slot.state.load(Ordering::SeqCst) == DONE {
                    std::thread::park_timeout(Duration::from_millis(100));
                }
                slot.parked.store(false, Ordering::SeqCst);
            } else {
                std::hint::spin_loop();
            }
        }
        let job = slot.job.lock().unwrap_or_else(|e| e.into_inner()).take();
        let outcome = match job {
            Some((agent, msg)) => {
                catch_unwind(AssertUnwindSafe(|| agent.lock().unwrap_or_else(|e| e.into_inner()).handle(&msg)))
                    .unwrap_or_else(|_| Err(AgentError::Unexpected { agent: "helper".into(), what: "a panic".into() }))
            }
            None => Err(AgentError::Unexpected { agent: "helper".into(), what: "an empty job".into() }),
        };
        *slot.result.lock().unwrap_or_else(|e| e.into_inner()) = Some(outcome);
        slot.state.store(DONE, Ordering::SeqCst);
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
        let mut h = Helper::start().expect("a thread");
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
