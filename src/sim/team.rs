//! A team of helper threads that wait for work by spinning: an [`Executor`] for kernels too short
//! for a task pool.
//!
//! The pressure solve runs dozens of kernels a projection that take 10–50 µs each on one core (a
//! half-sweep of the finest multigrid level, a CG vector update). A task pool's threads sleep
//! between jobs, and waking one costs a system call and a scheduling delay of the same order as
//! the kernel, so the solve ran on one core. A [`Team`]'s helpers instead spin on an epoch counter
//! for a short while after each batch ([`SPIN`]), so a batch posted meanwhile starts on every
//! core within a cache-line transfer; only after a longer pause do they sleep on a condition
//! variable, so an idle sandbox does not burn its cores. The caller can also send them to sleep
//! at once ([`Team::rest`]) when its last batch for a while is done: the sandbox does so once
//! each fixed step is measured, so that the helpers do not spin into the frame's drawing.
//!
//! The cut of a stage into jobs never depends on who runs them (see [`crate::sim::parallel`]),
//! so a team gives the same bits as [`crate::sim::parallel::Serial`]. Each thread first claims
//! the jobs of its own share of the batch (thread `t` of `T` starts at job `t·n/T`), so that
//! from one kernel to the next it works on the same part of the grid, which stays in its core's
//! cache; then it takes what others left. A helper that arrives late, or never, only leaves
//! more for the others: the calling thread runs whatever is left.
//!
//! A claim is one compare-exchange on the job's own slot (each slot on its own cache line), not
//! a lock: with a mutex around the batch, every thread took the lock at least twice a batch, so
//! sixteen threads queued on one line for each 10–50 µs kernel. A helper still scanning the
//! last batch may meet the next one's jobs as they open; that is harmless, because a slot opens
//! only after the batch's job count is set, and a job only ever runs once, for whoever won it.

use crate::sim::parallel::{Executor, Job};
use std::any::Any;
use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long a helper keeps spinning for the next batch before it sleeps: longer than the gaps
/// inside a projection (the coarse multigrid levels, about 0.1 ms), short enough that the
/// stages around it, which use the task pool's threads, lose at most this much of a core.
pub const SPIN: Duration = Duration::from_micros(200);

/// Most jobs one batch posts at once; a larger batch is posted in groups of this many.
pub const MAX_JOBS: usize = 128;

/// One job's place in a batch, on its own cache line so that claims by different threads do
/// not contend for one line.
#[repr(align(64))]
#[derive(Default)]
struct Slot {
    /// The epoch of the batch whose unclaimed job this slot holds; 0 once claimed (or never
    /// filled). A thread owns the job once its compare-exchange turns this to 0.
    open: AtomicU64,
    /// The job, its borrows' lifetime erased (see [`Team::run`]). Written by the caller only
    /// while `open` is 0 and every earlier job has finished; taken only by its claimer.
    job: UnsafeCell<Option<Job<'static>>>,
}

/// What the caller and the helpers share.
#[derive(Default)]
struct Shared {
    /// The current batch's jobs, in its first `len` slots.
    slots: Box<[Slot]>,
    /// Jobs in the current batch.
    len: AtomicUsize,
    /// The calling thread and the helpers.
    threads: usize,
    /// How long a helper spins after a batch before it sleeps ([`SPIN`] outside tests).
    spin: Duration,
    /// Jobs not yet finished; the caller returns when it reaches zero.
    pending: AtomicUsize,
    /// Counts the batches posted, so that a spinning helper sees a new one.
    epoch: AtomicU64,
    /// Helpers asleep on `wake` (or about to be).
    sleepers: AtomicUsize,
    /// Guards the sleep, so that a wake-up between a helper's last look and its wait is not lost.
    sleep: Mutex<()>,
    wake: Condvar,
    /// Set by [`Team::rest`]: spinning helpers go to sleep at once instead of after [`SPIN`].
    resting: AtomicBool,
    /// Set when the team is dropped.
    quit: AtomicBool,
    /// The first panic a helper caught in a job, raised again on the caller's thread.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
}

// SAFETY: a slot's job is written by the caller only while no thread can claim it (its `open`
// is 0, and the caller posts only after every job of the last batch finished, so no claimer
// still holds one), and read only by the one thread whose compare-exchange on `open` won it.
unsafe impl Sync for Shared {}

/// Locks `m`, ignoring poisoning: every critical section here leaves its data consistent.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Shared {
    /// Runs jobs for thread `me` until none is left to claim, catching a panic so that
    /// `pending` still counts down. A helper that arrives after the batch is done (or while the
    /// next one is posted) finds nothing open, or jobs of the next batch, which are as good.
    fn work(&self, me: usize) {
        let n = self.len.load(Ordering::Acquire).min(self.slots.len());
        if n == 0 {
            return;
        }
        // Start at this thread's own share of the batch, then take what others left.
        let start = me * n / self.threads.max(1);
        for d in 0..n {
            let slot = &self.slots[(start + d) % n];
            let epoch = slot.open.load(Ordering::Relaxed);
            if epoch == 0
                || slot
                    .open
                    .compare_exchange(epoch, 0, Ordering::Acquire, Ordering::Relaxed)
                    .is_err()
            {
                continue;
            }
            // SAFETY: the compare-exchange made this thread the job's only owner (see `Shared`).
            let Some(job) = (unsafe { (*slot.job.get()).take() }) else {
                continue;
            };
            if let Err(payload) = catch_unwind(AssertUnwindSafe(job)) {
                lock(&self.panic).get_or_insert(payload);
            }
            // The job and its borrows are dropped by now.
            self.pending.fetch_sub(1, Ordering::Release);
        }
    }

    /// Helper `me`'s life: wait for a batch, help with it, repeat until the team is dropped.
    fn help(&self, me: usize) {
        let mut seen = self.epoch.load(Ordering::Acquire);
        loop {
            let since = Instant::now();
            let mut spins = 0u32;
            loop {
                let now = self.epoch.load(Ordering::Acquire);
                if now != seen {
                    seen = now;
                    break;
                }
                if self.resting.load(Ordering::Relaxed) {
                    seen = self.sleep_until_after(seen);
                    break;
                }
                std::hint::spin_loop();
                spins = spins.wrapping_add(1);
                // Every 64 spins (about a microsecond) the clock is read, and the core is
                // offered to any thread waiting for it (the caller itself, where the scheduler
                // put both on one core).
                if spins.is_multiple_of(64) {
                    if since.elapsed() >= self.spin {
                        seen = self.sleep_until_after(seen);
                        break;
                    }
                    std::thread::yield_now();
                }
            }
            if self.quit.load(Ordering::Acquire) {
                return;
            }
            self.work(me);
        }
    }

    /// Sleeps until the epoch moves past `seen` (or the team quits); returns the new epoch.
    fn sleep_until_after(&self, seen: u64) -> u64 {
        let mut guard = lock(&self.sleep);
        // Counted before the last look at the epoch (both sequentially consistent): either that
        // look sees the new batch, or the caller, who bumps the epoch before reading `sleepers`,
        // sees this sleeper and notifies under the same lock.
        self.sleepers.fetch_add(1, Ordering::SeqCst);
        let mut now = self.epoch.load(Ordering::SeqCst);
        while now == seen && !self.quit.load(Ordering::SeqCst) {
            guard = self
                .wake
                .wait(guard)
                .unwrap_or_else(PoisonError::into_inner);
            now = self.epoch.load(Ordering::SeqCst);
        }
        self.sleepers.fetch_sub(1, Ordering::SeqCst);
        now
    }

    /// Tells the helpers a batch is posted, waking any that sleep.
    fn announce(&self) {
        self.epoch.fetch_add(1, Ordering::SeqCst);
        if self.sleepers.load(Ordering::SeqCst) > 0 {
            let _guard = lock(&self.sleep);
            self.wake.notify_all();
        }
    }
}

/// The calling thread and `threads − 1` helper threads, which run each batch of jobs together.
///
/// A job must not post a batch to the same team (it would wait for itself).
pub struct Team {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
    /// Serialises callers: one batch at a time.
    running: Mutex<()>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Team")
            .field("threads", &self.threads())
            .finish()
    }
}

impl Team {
    /// A team of `threads` (at least one: the caller); helpers that cannot be spawned are left
    /// out, which only makes the team smaller.
    pub fn new(threads: usize) -> Self {
        Self::spinning_for(threads, SPIN)
    }

    /// [`Team::new`] with helpers that spin for `spin` after each batch.
    fn spinning_for(threads: usize, spin: Duration) -> Self {
        let shared = Arc::new(Shared {
            slots: (0..MAX_JOBS).map(|_| Slot::default()).collect(),
            threads: threads.max(1),
            spin,
            ..Shared::default()
        });
        let helpers = (1..threads.max(1))
            .filter_map(|k| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("flipbox team {k}"))
                    .spawn(move || shared.help(k))
                    .ok()
            })
            .collect();
        Self {
            shared,
            helpers,
            running: Mutex::new(()),
        }
    }

    /// Sends the helpers to sleep now rather than after [`SPIN`]: the caller has no batch coming
    /// soon, and other threads want the cores (after a fixed step, the frame's drawing). The
    /// next batch wakes them, at the cost of one wake-up.
    pub fn rest(&self) {
        self.shared.resting.store(true, Ordering::Relaxed);
    }

    /// Posts up to [`MAX_JOBS`] jobs as one batch, helps run them, and returns when all have
    /// finished. The caller holds `running`.
    fn post<'a>(&self, jobs: Vec<Job<'a>>) {
        let shared = &*self.shared;
        let epoch = shared.epoch.load(Ordering::Relaxed) + 1;
        let n = jobs.len();
        debug_assert!(n <= shared.slots.len());
        // Counted before the first slot opens: a helper still scanning the last batch may claim
        // a job of this one as soon as it opens.
        shared.pending.store(n, Ordering::Relaxed);
        for (slot, job) in shared.slots.iter().zip(jobs) {
            // SAFETY: only the lifetime changes. Every job is run and dropped before this
            // function returns: `pending` counts a job down only after it finished (or
            // panicked), and the loop below returns only when `pending` is zero, so no borrow
            // outlives `'a`.
            let job = unsafe { std::mem::transmute::<Job<'a>, Job<'static>>(job) };
            debug_assert_eq!(slot.open.load(Ordering::Relaxed), 0);
            // SAFETY: the slot is closed (every job of the last batch was claimed and has
            // finished), so no other thread reads or writes its job now (see `Shared`).
            unsafe { *slot.job.get() = Some(job) };
            slot.open.store(epoch, Ordering::Release);
        }
        shared.len.store(n, Ordering::Release);
        shared.resting.store(false, Ordering::Relaxed);
        shared.announce();
        // The caller helps (a panic in its jobs is caught like a helper's), then waits for the
        // jobs the helpers claimed.
        shared.work(0);
        let mut spins = 0u32;
        while shared.pending.load(Ordering::Acquire) != 0 {
            std::hint::spin_loop();
            spins = spins.wrapping_add(1);
            // A helper descheduled mid-job: let it have the core.
            if spins.is_multiple_of(64) {
                std::thread::yield_now();
            }
        }
        let caught = lock(&shared.panic).take();
        if let Some(payload) = caught {
            resume_unwind(payload);
        }
    }
}

impl Executor for Team {
    fn run<'a>(&self, jobs: Vec<Job<'a>>) {
        if jobs.len() <= 1 || self.helpers.is_empty() {
            jobs.into_iter().for_each(|job| job());
            return;
        }
        let _one_batch = lock(&self.running);
        let mut jobs = jobs;
        while !jobs.is_empty() {
            let rest = jobs.split_off(jobs.len().min(MAX_JOBS));
            self.post(jobs);
            jobs = rest;
        }
    }

    fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    fn fine_grained(&self) -> bool {
        true
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        {
            let _guard = lock(&self.shared.sleep);
            self.shared.epoch.fetch_add(1, Ordering::SeqCst);
            self.shared.wake.notify_all();
        }
        for helper in self.helpers.drain(..) {
            let _ = helper.join();
        }
    }
}

#[cfg(test)]
mod tests;
