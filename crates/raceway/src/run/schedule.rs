//! The batch schedule: which consecutive cases each worker takes next, and
//! the reorder window that bounds how far a worker runs ahead of the writer.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex};

use crate::store::output::Outcome;

/// Most cases a worker may be ahead of the oldest unwritten one.
pub fn reorder_window(threads: usize) -> usize {
    (16 * threads).max(64)
}

/// The batches of a run of `total` cases on `threads` threads, as
/// (start, end) positions in the to-do list: full batches of `lanes` (the
/// CPU's batch width, [`raceway_core::lanes`]), then the tail (what is left
/// of a whole round of `lanes × threads`) split
/// into one near-equal batch per thread, so that the last cases spread
/// over every thread instead of leaving one to finish alone.
pub(super) fn batches(total: usize, threads: usize, lanes: usize) -> Vec<(usize, usize)> {
    let lanes = lanes.max(1);
    let round = lanes * threads.max(1);
    let tail = total % round;
    let full = total - tail;
    let mut out: Vec<(usize, usize)> = (0..full / lanes)
        .map(|b| (b * lanes, (b + 1) * lanes))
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
    /// The batches being run, as (start, end) positions in the to-do list.
    pub(super) running: Mutex<Vec<(usize, usize)>>,
    /// Positions of the cases a stop ended (they have no outcome).
    pub(super) stopped: Mutex<Vec<usize>>,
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

    /// Records that a worker runs the batch `batch` now.
    pub(super) fn begin(&self, batch: (usize, usize)) {
        self.running
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(batch);
    }

    /// Records that the batch `batch` (the cases `ids`) is done, with
    /// `outcomes`: the cases without one were stopped.
    pub(super) fn end(&self, batch: (usize, usize), ids: &[usize], outcomes: &[Outcome]) {
        if outcomes.len() < ids.len() {
            let have: std::collections::BTreeSet<usize> = outcomes.iter().map(|o| o.id).collect();
            let mut stopped = self.stopped.lock().unwrap_or_else(|e| e.into_inner());
            stopped.extend(
                ids.iter()
                    .enumerate()
                    .filter(|(_, id)| !have.contains(id))
                    .map(|(k, _)| batch.0 + k),
            );
        }
        let mut running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = running.iter().position(|&b| b == batch) {
            running.swap_remove(i);
        }
    }

    /// The positions (in the to-do list) of the cases being run or
    /// stopped, ascending.
    pub(super) fn in_flight(&self) -> Vec<usize> {
        let mut at: Vec<usize> = self
            .stopped
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        let running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        at.extend(running.iter().flat_map(|&(s, e)| s..e));
        at.sort_unstable();
        at.dedup();
        at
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
        for lanes in [2, 4, 8] {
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
                let b = batches(total, threads, lanes);
                let mut next = 0;
                for &(start, end) in &b {
                    assert_eq!(start, next, "{total} on {threads}: {b:?}");
                    assert!(end > start && end - start <= lanes, "{b:?}");
                    next = end;
                }
                assert_eq!(next, total);
                let tail = total % (lanes * threads);
                let full = b
                    .iter()
                    .filter(|(s, e)| e - s == lanes && *e <= total - tail)
                    .count();
                assert_eq!(full, (total - tail) / lanes);
                assert_eq!(b.len() - full, threads.min(tail));
            }
        }
        let sizes: Vec<usize> = batches(36, 2, 4).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [4, 4, 4, 4, 4, 4, 4, 4, 2, 2]);
        let sizes: Vec<usize> = batches(41, 3, 4).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [4, 4, 4, 4, 4, 4, 4, 4, 4, 2, 2, 1]);
        let sizes: Vec<usize> = batches(64, 2, 8).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [8; 8]);
        let sizes: Vec<usize> = batches(36, 2, 8).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [8, 8, 8, 8, 2, 2]);
    }
}
