//! Splitting stages into jobs, and who runs them.
//!
//! The core stays free of any thread pool: a stage cuts its work into a *fixed* number of chunks
//! ([`CHUNKS`], whatever the machine), wraps each in a job that owns its disjoint slices, and
//! hands the jobs to an [`Executor`]. [`Serial`] runs them in order; the sandbox runs them on
//! Bevy's compute task pool. Because the cut and the order in which partial results are merged
//! never depend on the thread count, every executor gives bit-identical results.

/// Chunks a particle stage is cut into: enough to keep 8 threads busy, few enough that merging
/// per-chunk grid accumulators stays cheap.
pub const CHUNKS: usize = 8;

/// A unit of work that owns its borrows.
pub type Job<'a> = Box<dyn FnOnce() + Send + 'a>;

/// Runs jobs, possibly concurrently, and returns when all have finished.
pub trait Executor: Sync {
    /// Runs every job.
    fn run<'a>(&self, jobs: Vec<Job<'a>>);

    /// How many jobs can run at once: the split to use where the result does not depend on it.
    fn threads(&self) -> usize;

    /// Whether a batch starts on every thread within about a microsecond
    /// ([`crate::sim::team::Team`]), so that kernels of tens of microseconds pay to split; a task
    /// pool that wakes sleeping threads does not.
    fn fine_grained(&self) -> bool {
        false
    }
}

/// The items from which a stage pays to cut into jobs on `exec`: `pool` on a task pool, `fine`
/// on a [`Executor::fine_grained`] one; never with a single thread.
pub fn split_from(exec: &impl Executor, pool: usize, fine: usize) -> usize {
    match (exec.threads() > 1, exec.fine_grained()) {
        (false, _) => usize::MAX,
        (true, false) => pool,
        (true, true) => fine,
    }
}

/// A vector that the jobs of one call write at disjoint elements through a raw pointer (a grid
/// vector cut by rows, cells or faces rather than into contiguous slices).
///
/// Whoever creates one promises that, for as long as the jobs run, each element is written by
/// at most one job and read by no other job while it may be written.
#[derive(Clone, Copy)]
pub struct SharedMut(*mut f32);

// SAFETY: the creator's promise above: no two jobs touch an element where one of them writes it.
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

impl SharedMut {
    /// Wraps `v`, which the jobs then write only as the creator promised.
    pub fn new(v: &mut [f32]) -> Self {
        Self(v.as_mut_ptr())
    }

    /// The start of the vector (a method, so closures capture the whole `SharedMut`).
    pub fn ptr(self) -> *mut f32 {
        self.0
    }
}

/// Runs jobs one after another on the calling thread.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Executor for Serial {
    fn run<'a>(&self, jobs: Vec<Job<'a>>) {
        for job in jobs {
            job();
        }
    }

    fn threads(&self) -> usize {
        1
    }
}

/// Runs jobs on scoped OS threads (for headless use without a pool).
#[derive(Clone, Copy, Debug, Default)]
pub struct ScopedThreads;

impl Executor for ScopedThreads {
    fn run<'a>(&self, mut jobs: Vec<Job<'a>>) {
        let Some(first) = jobs.pop() else { return };
        std::thread::scope(|s| {
            for job in jobs {
                s.spawn(job);
            }
            first();
        });
    }

    fn threads(&self) -> usize {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

/// Boundaries cutting `n` items into [`CHUNKS`] nearly equal contiguous ranges.
pub fn chunk_bounds(n: usize) -> [usize; CHUNKS + 1] {
    let mut b = [0; CHUNKS + 1];
    for (k, v) in b.iter_mut().enumerate() {
        *v = n * k / CHUNKS;
    }
    b
}

/// Cuts `slice` at `bounds` into disjoint mutable pieces.
pub fn split_at_bounds<'a, T>(mut slice: &'a mut [T], bounds: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(bounds.len().saturating_sub(1));
    for w in bounds.windows(2) {
        let (head, tail) = slice.split_at_mut(w[1] - w[0]);
        out.push(head);
        slice = tail;
    }
    out
}

/// Runs `f(first_item_index, a_chunk, b_chunk)` over [`CHUNKS`] contiguous chunks of two
/// parallel slices of equal length.
pub fn for_chunks2<A: Send, B: Send>(
    exec: &impl Executor,
    a: &mut [A],
    b: &mut [B],
    f: impl Fn(usize, &mut [A], &mut [B]) + Sync,
) {
    debug_assert_eq!(a.len(), b.len());
    let bounds = chunk_bounds(a.len());
    let f = &f;
    let jobs: Vec<Job> = split_at_bounds(a, &bounds)
        .into_iter()
        .zip(split_at_bounds(b, &bounds))
        .enumerate()
        .map(|(k, (a, b))| {
            let start = bounds[k];
            Box::new(move || f(start, a, b)) as Job
        })
        .collect();
    exec.run(jobs);
}

/// Like [`for_chunks2`], returning each chunk's result in chunk order (so that merging them is
/// deterministic).
pub fn map_chunks2<A: Send, B: Send, R: Send + Default>(
    exec: &impl Executor,
    a: &mut [A],
    b: &mut [B],
    f: impl Fn(usize, &mut [A], &mut [B]) -> R + Sync,
) -> Vec<R> {
    debug_assert_eq!(a.len(), b.len());
    let bounds = chunk_bounds(a.len());
    let mut out: Vec<R> = (0..CHUNKS).map(|_| R::default()).collect();
    let f = &f;
    let jobs: Vec<Job> = split_at_bounds(a, &bounds)
        .into_iter()
        .zip(split_at_bounds(b, &bounds))
        .zip(out.iter_mut())
        .enumerate()
        .map(|(k, ((a, b), slot))| {
            let start = bounds[k];
            Box::new(move || *slot = f(start, a, b)) as Job
        })
        .collect();
    exec.run(jobs);
    out
}

/// Runs `f` on each range `bounds[k]..bounds[k + 1]` and returns the results in range order
/// (so that merging them is deterministic).
pub fn map_ranges<R: Send + Default>(
    exec: &impl Executor,
    bounds: &[usize],
    f: impl Fn(std::ops::Range<usize>) -> R + Sync,
) -> Vec<R> {
    let mut out: Vec<R> = (1..bounds.len()).map(|_| R::default()).collect();
    let f = &f;
    let jobs: Vec<Job> = bounds
        .windows(2)
        .zip(out.iter_mut())
        .map(|(w, slot)| {
            let range = w[0]..w[1];
            Box::new(move || *slot = f(range)) as Job
        })
        .collect();
    exec.run(jobs);
    out
}

/// An executor for tests that reports `.0` threads, whatever the machine has, and runs its jobs
/// on scoped threads: for the cuts that follow the thread count.
#[cfg(test)]
pub struct Threads(pub usize);

#[cfg(test)]
impl Executor for Threads {
    fn run<'a>(&self, jobs: Vec<Job<'a>>) {
        ScopedThreads.run(jobs)
    }

    fn threads(&self) -> usize {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn chunks_cover_every_item_once_with_any_executor() {
        for n in [0, 1, 7, 8, 1000, 1001] {
            let b = chunk_bounds(n);
            assert_eq!((b[0], b[CHUNKS]), (0, n));
            assert!(b.windows(2).all(|w| w[0] <= w[1]));
            let mut x = vec![0u32; n];
            let mut y = vec![0u32; n];
            let calls = AtomicUsize::new(0);
            for_chunks2(&ScopedThreads, &mut x, &mut y, |start, a, b| {
                calls.fetch_add(1, Ordering::Relaxed);
                for (i, (a, b)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
                    *a += 1;
                    *b = (start + i) as u32;
                }
            });
            assert_eq!(calls.load(Ordering::Relaxed), CHUNKS);
            assert!(x.iter().all(|&v| v == 1));
            assert!(y.iter().enumerate().all(|(i, &v)| v == i as u32));
        }
    }
}
