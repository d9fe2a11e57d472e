//! The lease book of a re-render: which chunks are pending, leased (to whom, until when) and
//! done. Both modes keep one: the thread mode behind a mutex its workers share, the pool's
//! coordinator on its own task.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::time::{Duration, Instant};

/// The lease book: chunks pending, leased (to whom, until when) and done.
#[derive(Debug)]
pub struct LeaseBook {
    pending: VecDeque<usize>,
    leased: BTreeMap<usize, (usize, Instant)>,
    done: BTreeSet<usize>,
    chunks: usize,
    lease: Duration,
    /// Leases handed out, re-issues included.
    pub issued: u64,
    /// Leases re-issued.
    pub reissued: u64,
}

impl LeaseBook {
    /// A book of `chunks` chunks, each lease good for `lease`.
    pub fn new(chunks: usize, lease: Duration) -> Self {
        Self {
            pending: (0..chunks).collect(),
            leased: BTreeMap::new(),
            done: BTreeSet::new(),
            chunks,
            lease,
            issued: 0,
            reissued: 0,
        }
    }

    /// The next chunk for `worker`, if any is free; expired leases are free again.
    pub fn lease(&mut self, worker: usize, now: Instant) -> Option<usize> {
        let expired: Vec<usize> = self
            .leased
            .iter()
            .filter(|(_, (_, until))| *until <= now)
            .map(|(c, _)| *c)
            .collect();
        for c in expired {
            self.leased.remove(&c);
            self.pending.push_back(c);
            self.reissued += 1;
        }
        let chunk = self.pending.pop_front()?;
        self.leased.insert(chunk, (worker, now + self.lease));
        self.issued += 1;
        Some(chunk)
    }

    /// Records `chunk` as done; false if it already was (a re-issued lease finished twice).
    pub fn complete(&mut self, chunk: usize) -> bool {
        self.leased.remove(&chunk);
        self.pending.retain(|c| *c != chunk);
        self.done.insert(chunk)
    }

    /// `worker` gave `chunk` back unfinished (an error reply, a query that timed out): it is
    /// pending again, first in line, unless it was already re-issued or done.
    pub fn failed(&mut self, chunk: usize, worker: usize) {
        if self.leased.get(&chunk).is_some_and(|(w, _)| *w == worker) {
            self.leased.remove(&chunk);
            self.pending.push_front(chunk);
            self.reissued += 1;
        }
    }

    /// Chunks done.
    pub fn done(&self) -> usize {
        self.done.len()
    }

    /// `worker` is gone: its leases go back to the pending queue, first in line.
    pub fn worker_died(&mut self, worker: usize) {
        let held: Vec<usize> = self
            .leased
            .iter()
            .filter(|(_, (w, _))| *w == worker)
            .map(|(c, _)| *c)
            .collect();
        for c in held.into_iter().rev() {
            self.leased.remove(&c);
            self.pending.push_front(c);
            self.reissued += 1;
        }
    }

    /// Every chunk is done.
    pub fn finished(&self) -> bool {
        self.done.len() == self.chunks
    }

    /// No chunk is pending or leased, yet not all are done (cannot happen; a guard).
    pub fn stuck(&self) -> bool {
        self.pending.is_empty() && self.leased.is_empty() && !self.finished()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dead_workers_lease_is_reissued_first() {
        let now = Instant::now();
        let mut book = LeaseBook::new(3, Duration::from_secs(10));
        assert_eq!(book.lease(0, now), Some(0));
        assert_eq!(book.lease(1, now), Some(1));
        book.worker_died(0);
        assert_eq!(book.lease(1, now), Some(0));
        assert!(book.complete(1) && book.complete(0));
        assert!(!book.complete(0), "a chunk is done once");
        assert_eq!(book.lease(1, now), Some(2));
        // An expired lease comes back too.
        assert_eq!(book.lease(0, now + Duration::from_secs(11)), Some(2));
        assert!(book.complete(2) && book.finished());
        assert_eq!((book.issued, book.reissued), (5, 2));
    }

    #[test]
    fn a_failed_lease_is_pending_again_unless_it_moved_on() {
        let now = Instant::now();
        let mut book = LeaseBook::new(2, Duration::from_secs(10));
        assert_eq!(book.lease(0, now), Some(0));
        assert_eq!(book.lease(1, now), Some(1));
        // Worker 0's query failed: chunk 0 is first in line again.
        book.failed(0, 0);
        assert_eq!(book.reissued, 1);
        assert_eq!(book.lease(1, now), Some(0));
        // A late failure from the old holder changes nothing: the chunk is worker 1's now.
        book.failed(0, 0);
        assert_eq!(book.reissued, 1);
        assert!(book.complete(0));
        // Nor does a failure after completion.
        book.failed(0, 1);
        assert_eq!((book.reissued, book.done()), (1, 1));
        assert!(book.complete(1) && book.finished());
    }
}
