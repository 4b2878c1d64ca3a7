//! Sharing one batch of evaluations with a second thread: a swarm's particles of one iteration
//! are independent of each other (eq. 6 moves them all before any is scored), so a second core
//! may score some while this thread scores the rest. This module holds the batch and how it is
//! shared; the thread itself is the runtime's ([`Partner`] is implemented by `runtime::team`).
//!
//! The caller never waits for the partner to arrive: both claim candidates one at a time from a
//! shared counter, so a partner that is asleep, descheduled or busy elsewhere only takes fewer of
//! them. Each value is the same pure function of its candidate whichever thread computed it, and
//! it lands in the candidate's own slot, so a batch's values are the serial ones to the bit,
//! however the work was shared (GAIT.md invariant 7). A value whose evaluation panics on the
//! partner is evaluated again on the caller, which then panics as a serial evaluation would.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// A batch of independent evaluations: `len` values, each a pure function of its index.
pub trait Evaluations: Send + Sync + 'static {
    /// Per-thread scratch an evaluation may keep between candidates (a cache keyed by its inputs'
    /// exact bits, say): it must never change a value.
    type Scratch: Default;
    /// How many values.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Value `i`.
    fn value(&self, i: usize, scratch: &mut Self::Scratch) -> f64;
}

/// A batch as the partner sees it.
pub trait Shareable: Send + Sync {
    /// The partner's share: claims and evaluates values until none is left, catching panics.
    fn help(&self);
}

/// The thread that takes part in batches (`runtime::team::Team`).
pub trait Partner: Send + Sync + std::fmt::Debug {
    /// Offers `job` to the partner (waking it if it sleeps) and returns at once: `false` when
    /// another caller's batch is on offer (the caller then evaluates alone).
    fn offer(&self, job: Arc<dyn Shareable>) -> bool;
    /// Withdraws the offer.
    fn withdraw(&self);
    /// Returns once `done()` holds: spinning, then giving the core away if it takes long.
    fn wait(&self, done: &dyn Fn() -> bool);
    /// The caller's request is over: a partner that only helps requests may stop watching for
    /// work until the next offer. Changes nothing computed.
    fn rest(&self) {}
}

/// One offered batch, shared by both threads.
struct Batch<E: Evaluations> {
    work: E,
    /// The next unclaimed index.
    next: AtomicUsize,
    /// How many claimed values are written (or failed).
    done: AtomicUsize,
    /// Each value's bits.
    out: Box<[AtomicU64]>,
    /// The indices whose evaluation panicked on the partner.
    failed: Mutex<Vec<usize>>,
}

impl<E: Evaluations> Shareable for Batch<E> {
    fn help(&self) {
        self.work(true, &mut E::Scratch::default());
    }
}

impl<E: Evaluations> Batch<E> {
    /// Claims and evaluates values until none is left; on the partner, catching panics.
    fn work(&self, partner: bool, scratch: &mut E::Scratch) {
        let n = self.work.len();
        loop {
            let i = self.next.fetch_add(1, Ordering::AcqRel);
            if i >= n {
                return;
            }
            if partner {
                match catch_unwind(AssertUnwindSafe(|| self.work.value(i, scratch))) {
                    Ok(v) => self.out[i].store(v.to_bits(), Ordering::Release),
                    Err(_) => {
                        self.failed.lock().unwrap_or_else(|e| e.into_inner()).push(i);
                        *scratch = E::Scratch::default();
                    }
                }
            } else {
                self.out[i].store(self.work.value(i, scratch).to_bits(), Ordering::Release);
            }
            self.done.fetch_add(1, Ordering::AcqRel);
        }
    }
}

/// An offer out: dropping it withdraws it (also when an evaluation panics on the caller).
struct Offered<'a>(&'a dyn Partner);

impl Drop for Offered<'_> {
    fn drop(&mut self) {
        self.0.withdraw();
    }
}

/// The values of `work`, in its order: shared with `partner` when one is given and free, else
/// computed here alone. `scratch` is this thread's, kept between batches.
pub fn evaluate<E: Evaluations>(partner: Option<&dyn Partner>, work: E, scratch: &mut E::Scratch) -> Vec<f64> {
    let n = work.len();
    let Some(partner) = partner.filter(|_| n >= 2) else {
        return (0..n).map(|i| work.value(i, scratch)).collect();
    };
    let batch = Arc::new(Batch {
        work,
        next: AtomicUsize::new(0),
        done: AtomicUsize::new(0),
        out: (0..n).map(|_| AtomicU64::new(0)).collect(),
        failed: Mutex::new(Vec::new()),
    });
    let offered = partner.offer(batch.clone()).then_some(Offered(partner));
    batch.work(false, scratch);
    // Nothing is left to claim: withdraw the offer, then wait for the values the partner claimed
    // (at most the one it is computing).
    drop(offered);
    partner.wait(&|| batch.done.load(Ordering::Acquire) >= n);
    let failed = std::mem::take(&mut *batch.failed.lock().unwrap_or_else(|e| e.into_inner()));
    let mut out: Vec<f64> = batch.out.iter().map(|b| f64::from_bits(b.load(Ordering::Acquire))).collect();
    for i in failed {
        // As a serial evaluation: if it panics again, here.
        out[i] = batch.work.value(i, scratch);
    }
    out
}

/// The values of `work` computed on this thread: what [`evaluate`] must give.
#[cfg(test)]
pub fn serial<E: Evaluations>(work: &E) -> Vec<f64> {
    let mut scratch = E::Scratch::default();
    (0..work.len()).map(|i| work.value(i, &mut scratch)).collect()
}
