//! The batch schedule: which consecutive cases each worker takes next, and
//! the reorder window that bounds how far a worker runs ahead of the writer.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex};

use raceway_core::LANES;

/// Most cases a worker may be ahead of the oldest unwritten one.
pub fn reorder_window(threads: usize) -> usize {
    (16 * threads).max(64)
}

/// The batches of a run of `total` cases on `threads` threads, as
/// (start, end) positions in the to-do list: full batches of [`LANES`],
/// then the tail (what is left of a whole round of `LANES × threads`) split
/// into one near-equal batch per thread, so that the last cases spread
/// over every thread instead of leaving one to finish alone.
pub(super) fn batches(total: usize, threads: usize) -> Vec<(usize, usize)> {
    let round = LANES * threads.max(1);
    let tail = total % round;
    let full = total - tail;
    let mut out: Vec<(usize, usize)> = (0..full / LANES)
        .map(|b| (b * LANES, (b + 1) * LANES))
        .collect();
    let parts = threads.max(1).min(tail);
    let mut start = full;
    for p in 0..parts {
        let size = tail / parts + usize::from(p < tail % parts);
        out.push((start, start + size));
        start += size;
    }
    out
}

/// Shared scheduling state of the workers and the writer.
pub(super) struct Schedule {
    /// (start, end) positions in the to-do list, in the order handed out.
    pub(super) batches: Vec<(usize, usize)>,
    /// The next batch to hand out.
    pub(super) next: AtomicUsize,
    pub(super) abort: AtomicBool,
    pub(super) written: Mutex<usize>,
    pub(super) advanced: Condvar,
    pub(super) window: usize,
}

impl Schedule {
    /// Blocks until case `id` is inside the reorder window (or the run is
    /// aborted); false when aborted.
    pub(super) fn wait_for_window(&self, id: usize) -> bool {
        let mut written = self.written.lock().unwrap_or_else(|e| e.into_inner());
        while id >= *written + self.window && !self.abort.load(Ordering::Relaxed) {
            written = self
                .advanced
                .wait(written)
                .unwrap_or_else(|e| e.into_inner());
        }
        !self.abort.load(Ordering::Relaxed)
    }

    pub(super) fn set_written(&self, n: usize) {
        *self.written.lock().unwrap_or_else(|e| e.into_inner()) = n;
        self.advanced.notify_all();
    }

    pub(super) fn abort(&self) {
        self.abort.store(true, Ordering::Relaxed);
        let _guard = self.written.lock().unwrap_or_else(|e| e.into_inner());
        self.advanced.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The batches cover every position exactly once, in order; all but
    /// the tail are full; the tail has one batch per thread (or per case).
    #[test]
    fn batches_cover_the_ids_and_split_the_tail_over_the_threads() {
        for (total, threads) in [
            (0, 2),
            (1, 2),
            (7, 2),
            (36, 2),
            (37, 3),
            (1000, 8),
            (5, 16),
            (36, 1),
        ] {
            let b = batches(total, threads);
            let mut next = 0;
            for &(start, end) in &b {
                assert_eq!(start, next, "{total} on {threads}: {b:?}");
                assert!(end > start && end - start <= LANES, "{b:?}");
                next = end;
            }
            assert_eq!(next, total);
            let tail = total % (LANES * threads);
            let full = b
                .iter()
                .filter(|(s, e)| e - s == LANES && *e <= total - tail)
                .count();
            assert_eq!(full, (total - tail) / LANES);
            assert_eq!(b.len() - full, threads.min(tail));
        }
        let sizes: Vec<usize> = batches(36, 2).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [4, 4, 4, 4, 4, 4, 4, 4, 2, 2]);
        let sizes: Vec<usize> = batches(41, 3).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [4, 4, 4, 4, 4, 4, 4, 4, 4, 2, 2, 1]);
    }
}
