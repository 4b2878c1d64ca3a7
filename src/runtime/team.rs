//! The process's second thread: it takes part in swarms' batches of evaluations
//! ([`crate::search::team::Partner`]) and runs errands, whole jobs such as the second swarm of a
//! stage in one process ([`crate::runtime::helper`]). One thread watches for both, so two
//! helpers never compete for the second core.
//!
//! It watches for work for [`SPIN`] after its last job (a hand-over of about a microsecond),
//! then parks until work comes; giving work wakes it. A swarm process's helper
//! ([`Team::start_resting`]: big searches under the legs placement, on the core its swarm is not
//! on) yields between its looks, since other processes share that core, and parks as soon as its
//! swarm's request is over ([`Partner::rest`]) instead of watching on into the next stage.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::search::team::{Partner, Shareable};

/// How long the helper watches for the next job before it parks.
pub const SPIN: Duration = Duration::from_micros(500);

/// A job the helper runs whole.
pub type Errand = Box<dyn FnOnce() + Send>;

struct Shared {
    /// The batch on offer, if any.
    job: Mutex<Option<Arc<dyn Shareable>>>,
    /// A caller's batch is on offer (another caller evaluates alone).
    taken: AtomicBool,
    /// The errand given, if any.
    errand: Mutex<Option<Errand>>,
    /// Counts offers and errands: the helper looks at `job` and `errand` when it changes.
    offers: AtomicU64,
    parked: AtomicBool,
    quit: AtomicBool,
    /// Park at once instead of watching for [`SPIN`] (set by [`Partner::rest`] on a resting team).
    rest: AtomicBool,
    /// How many times the helper parked because it was told to.
    rested: AtomicU64,
    /// Whether [`Partner::rest`] parks the helper, which then yields between its looks (a swarm
    /// process's team).
    rests: bool,
}

/// The helper thread.
pub struct Team {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

/// The kernel's id of the helper of this process's resting team, once it runs (0: none).
static RESTING_HELPER: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

/// The thread id of this process's resting team's helper ([`Team::start_resting`]), if one runs.
pub fn resting_helper() -> Option<i32> {
    Some(RESTING_HELPER.load(Ordering::SeqCst)).filter(|&t| t > 0)
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Team")
    }
}

impl Team {
    /// Starts the helper; `None` if the system refuses a thread (work then stays on the caller).
    pub fn start() -> Option<Self> {
        Self::start_with(false)
    }

    /// A team whose helper parks as soon as its caller says a request is over
    /// ([`Partner::rest`]), for a swarm process.
    pub fn start_resting() -> Option<Self> {
        Self::start_with(true)
    }

    fn start_with(rests: bool) -> Option<Self> {
        let shared = Arc::new(Shared {
            job: Mutex::new(None),
            taken: AtomicBool::new(false),
            errand: Mutex::new(None),
            offers: AtomicU64::new(0),
            parked: AtomicBool::new(false),
            quit: AtomicBool::new(false),
            rest: AtomicBool::new(false),
            rested: AtomicU64::new(0),
            rests,
        });
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("iziman-team".into())
            .spawn(move || {
                if rests {
                    // SAFETY: gettid has no preconditions.
                    RESTING_HELPER.store(unsafe { libc::gettid() }, Ordering::SeqCst);
                }
                serve(&s)
            })
            .ok()?;
        Some(Self { shared, thread: Some(thread) })
    }

    /// Has the helper run `errand` (after the errand before it, between the values of any batch
    /// it is sharing); the caller learns of its end from the errand itself.
    pub fn errand(&self, errand: Errand) {
        let before = self.shared.errand.lock().unwrap_or_else(|e| e.into_inner()).replace(errand);
        if let Some(e) = before {
            // Never lost (`runtime::helper` gives one at a time): the earlier one runs here.
            e();
        }
        self.wake();
    }

    fn wake(&self) {
        self.shared.offers.fetch_add(1, Ordering::SeqCst);
        if self.shared.parked.load(Ordering::SeqCst)
            && let Some(t) = &self.thread
        {
            t.thread().unpark();
        }
    }
}

impl Partner for Team {
    fn offer(&self, job: Arc<dyn Shareable>) -> bool {
        if self.shared.taken.swap(true, Ordering::AcqRel) {
            return false;
        }
        *self.shared.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(job);
        self.wake();
        true
    }

    fn withdraw(&self) {
        self.shared.job.lock().unwrap_or_else(|e| e.into_inner()).take();
        self.shared.taken.store(false, Ordering::Release);
    }

    fn wait(&self, done: &dyn Fn() -> bool) {
        spin_until(done);
    }

    fn rest(&self) {
        if self.shared.rests {
            self.shared.rest.store(true, Ordering::SeqCst);
        }
    }
}

/// Returns once `done()` holds: spinning, and after [`SPIN`] yielding the core between looks
/// (the other thread was descheduled: a busy machine).
pub fn spin_until(done: &dyn Fn() -> bool) {
    let start = Instant::now();
    let mut spins = 0u32;
    while !done() {
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(256) && start.elapsed() > SPIN {
            std::thread::yield_now();
        } else {
            std::hint::spin_loop();
        }
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            // The last owner may be an errand the helper itself runs: it ends on its own.
            if t.thread().id() != std::thread::current().id() {
                let _ = t.join();
            }
        }
    }
}

fn serve(shared: &Shared) {
    let rests = shared.rests;
    let mut seen = 0u64;
    loop {
        let since = Instant::now();
        let mut spins = 0u32;
        loop {
            if shared.quit.load(Ordering::SeqCst) {
                return;
            }
            if shared.offers.load(Ordering::SeqCst) != seen {
                break;
            }
            spins = spins.wrapping_add(1);
            let told = shared.rest.load(Ordering::Relaxed);
            if told || ((rests || spins.is_multiple_of(256)) && since.elapsed() > SPIN) {
                if told {
                    shared.rest.store(false, Ordering::SeqCst);
                    shared.rested.fetch_add(1, Ordering::SeqCst);
                }
                shared.parked.store(true, Ordering::SeqCst);
                if shared.offers.load(Ordering::SeqCst) == seen && !shared.quit.load(Ordering::SeqCst) {
                    std::thread::park_timeout(Duration::from_millis(100));
                }
                shared.parked.store(false, Ordering::SeqCst);
            } else if rests {
                // A swarm process's helper shares its core with other processes: it looks between
                // their turns.
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        seen = shared.offers.load(Ordering::SeqCst);
        let errand = shared.errand.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(errand) = errand {
            // An errand reports its own failure; the helper outlives it.
            let _ = catch_unwind(AssertUnwindSafe(errand));
        }
        let job = shared.job.lock().unwrap_or_else(|e| e.into_inner()).clone();
        if let Some(job) = job {
            job.help();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::search::team::{Evaluations, evaluate, serial};
    use proptest::prelude::*;

    struct Sines(Vec<f64>);

    impl Evaluations for Sines {
        type Scratch = u32;
        fn len(&self) -> usize {
            self.0.len()
        }
        fn value(&self, i: usize, calls: &mut u32) -> f64 {
            *calls += 1;
            (self.0[i] * 1.7).sin() * self.0[i].exp()
        }
    }

    struct Panics(usize);

    impl Evaluations for Panics {
        type Scratch = ();
        fn len(&self) -> usize {
            self.0
        }
        fn value(&self, i: usize, _: &mut ()) -> f64 {
            if i == self.0 - 1 {
                panic!("value {i}");
            }
            i as f64
        }
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    proptest! {
        /// A shared batch gives the serial values, bit for bit, in order.
        #[test]
        fn a_shared_batch_gives_the_serial_values(xs in proptest::collection::vec(-5.0f64..5.0, 0..200)) {
            let team = Team::start().unwrap();
            let want = serial(&Sines(xs.clone()));
            for _ in 0..3 {
                let shared = evaluate(Some(&team), Sines(xs.clone()), &mut 0);
                prop_assert_eq!(bits(&shared), bits(&want));
            }
        }
    }

    /// Batches offered while the helper sleeps, back to back, and from several threads at once
    /// (one holds the helper, the others evaluate alone) all come back complete and exact; and
    /// the helper really takes part.
    #[test]
    fn batches_from_many_threads_and_after_a_sleep_are_exact() {
        let team = Team::start().unwrap();
        let xs: Vec<f64> = (0..97).map(|i| i as f64 * 0.03 - 1.0).collect();
        let want = bits(&serial(&Sines(xs.clone())));
        std::thread::sleep(SPIN * 4);
        assert_eq!(bits(&evaluate(Some(&team), Sines(xs.clone()), &mut 0)), want, "after the helper parked");
        std::thread::scope(|s| {
            for _ in 0..4 {
                let (team, xs, want) = (&team, &xs, &want);
                s.spawn(move || {
                    for _ in 0..50 {
                        assert_eq!(&bits(&evaluate(Some(team), Sines(xs.clone()), &mut 0)), want);
                    }
                });
            }
        });
        // Of many batches, the caller computes only part of some: the helper took the rest. How
        // soon depends on when the kernel runs the helper (on a busy machine, after thousands of
        // batches): batches until it does, for at most a minute.
        let since = Instant::now();
        let mut batches = 0u64;
        loop {
            let mut mine = 0;
            evaluate(Some(&team), Sines(xs.clone()), &mut mine);
            batches += 1;
            if mine < 97 {
                break;
            }
            assert!(since.elapsed() < Duration::from_secs(60), "the helper never took a value in {batches} batches");
        }
    }

    /// A panic in an evaluation reaches the caller, as it would serially, and the team still works.
    #[test]
    fn a_panicking_evaluation_panics_the_caller_and_leaves_the_team_working() {
        let team = Team::start().unwrap();
        for _ in 0..20 {
            let r = catch_unwind(AssertUnwindSafe(|| evaluate(Some(&team), Panics(64), &mut ())));
            assert!(r.is_err());
        }
        let xs = vec![0.5; 10];
        assert_eq!(bits(&evaluate(Some(&team), Sines(xs.clone()), &mut 0)), bits(&serial(&Sines(xs))));
    }

    /// A swarm process's team: its helper names its thread, takes part in batches, parks when
    /// told the request is over (taking the word), and after that still shares batches exactly. A
    /// plain team's helper is never told to park that way.
    #[test]
    fn a_resting_team_parks_when_told_and_still_shares_exactly() {
        let wait = |what: &str, cond: &dyn Fn() -> bool| {
            let since = Instant::now();
            while !cond() {
                assert!(since.elapsed() < Duration::from_secs(60), "{what}");
                std::thread::sleep(Duration::from_millis(1));
            }
        };
        let plain = Team::start().unwrap();
        plain.rest();
        assert!(!plain.shared.rest.load(Ordering::SeqCst), "a plain team's helper told to park");
        assert_eq!(plain.shared.rested.load(Ordering::SeqCst), 0);
        let team = Team::start_resting().unwrap();
        wait("the helper's thread id", &|| resting_helper().is_some());
        let xs: Vec<f64> = (0..97).map(|i| i as f64 * 0.03 - 1.0).collect();
        let want = bits(&serial(&Sines(xs.clone())));
        for k in 1..=20 {
            assert_eq!(bits(&evaluate(Some(&team), Sines(xs.clone()), &mut 0)), want);
            team.rest();
            wait("the helper taking the word", &|| team.shared.rested.load(Ordering::SeqCst) == k);
            wait("the helper parked", &|| team.shared.parked.load(Ordering::SeqCst));
        }
        let since = Instant::now();
        loop {
            let mut mine = 0;
            assert_eq!(bits(&evaluate(Some(&team), Sines(xs.clone()), &mut mine)), want);
            if mine < 97 {
                break;
            }
            assert!(since.elapsed() < Duration::from_secs(60), "the helper never took part");
        }
    }

    /// Errands run in the order given, and one that panics leaves the helper running.
    #[test]
    fn errands_run_and_a_panicking_one_leaves_the_helper_running() {
        let team = Team::start().unwrap();
        let seen = Arc::new(Mutex::new(Vec::new()));
        for k in 0..100 {
            let done = Arc::new(AtomicBool::new(false));
            let (d, s) = (done.clone(), seen.clone());
            team.errand(Box::new(move || {
                s.lock().unwrap().push(k);
                d.store(true, Ordering::SeqCst);
                assert!(k != 50, "unlucky");
            }));
            spin_until(&|| done.load(Ordering::SeqCst));
        }
        assert_eq!(*seen.lock().unwrap(), (0..100).collect::<Vec<_>>());
    }
}
