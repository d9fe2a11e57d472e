//! Collection efficiency on the authority's wall clock: what each episode cost its operators, and
//! the session's amortized wall time per successful episode (the paper's collection-efficiency
//! figure, "amortized over successful episodes and includes virtual environment reset; failed
//! retries are excluded").
//!
//! An attempt costs its operators the reset and set-up before it plus its run. The reset is
//! counted from the end of the session's previous episode; for the session's first episode, or
//! after a break longer than [`BREAK_SECS`] (the operators left; that is not a reset), from the
//! arrival of its start request. Failed and stopped attempts add nothing to the session's
//! figures, as in the paper.

/// A gap between an episode's end and the next start request longer than this is a break in
/// collection, not a reset (the same bound as `mate report`'s folder index).
pub const BREAK_SECS: u64 = 300;

/// The session's collection clock.
#[derive(Debug, Default)]
pub struct CollectionClock {
    /// Wall time (UNIX ns) the previous episode ended.
    previous_end_wall_nanos: Option<u64>,
    successes: u64,
    success_collection_nanos: u64,
}

/// One attempt's figures, as written into `EpisodeEnded`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attempt {
    /// Reset and set-up before the start (ns).
    pub reset_nanos: u64,
    /// Reset plus run (ns).
    pub collection_nanos: u64,
    /// Successful episodes of the session so far, this one included.
    pub session_successes: u64,
    /// Their collection time summed (ns).
    pub session_success_collection_nanos: u64,
}

impl CollectionClock {
    /// Where the reset before an episode whose start request arrived at `requested_wall_nanos`
    /// is counted from.
    pub fn reset_from(&self, requested_wall_nanos: u64) -> u64 {
        match self.previous_end_wall_nanos {
            Some(end)
                if end <= requested_wall_nanos
                    && requested_wall_nanos - end <= BREAK_SECS * 1_000_000_000 =>
            {
                end
            }
            _ => requested_wall_nanos,
        }
    }

    /// Closes an attempt that was reset from `reset_from_wall_nanos` (see [`Self::reset_from`]),
    /// started at `start_wall_nanos` and ended at `end_wall_nanos`, successfully or not.
    pub fn close(
        &mut self,
        reset_from_wall_nanos: u64,
        start_wall_nanos: u64,
        end_wall_nanos: u64,
        success: bool,
    ) -> Attempt {
        let reset_nanos = start_wall_nanos.saturating_sub(reset_from_wall_nanos);
        let collection_nanos = end_wall_nanos.saturating_sub(reset_from_wall_nanos);
        if success {
            self.successes += 1;
            self.success_collection_nanos += collection_nanos;
        }
        self.previous_end_wall_nanos = Some(end_wall_nanos);
        Attempt {
            reset_nanos,
            collection_nanos,
            session_successes: self.successes,
            session_success_collection_nanos: self.success_collection_nanos,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn the_first_attempt_counts_from_its_request_and_later_ones_from_the_previous_end() {
        let mut clock = CollectionClock::default();
        let from = clock.reset_from(100 * S);
        assert_eq!(from, 100 * S);
        let a = clock.close(from, 101 * S, 141 * S, true);
        assert_eq!((a.reset_nanos, a.collection_nanos), (S, 41 * S));
        // A failed retry: its time is not in the session's figures.
        let from = clock.reset_from(150 * S);
        assert_eq!(from, 141 * S);
        let b = clock.close(from, 152 * S, 160 * S, false);
        assert_eq!((b.reset_nanos, b.collection_nanos), (11 * S, 19 * S));
        assert_eq!(
            (b.session_successes, b.session_success_collection_nanos),
            (1, 41 * S)
        );
        let from = clock.reset_from(161 * S);
        let c = clock.close(from, 162 * S, 200 * S, true);
        assert_eq!(c.collection_nanos, 40 * S);
        assert_eq!(
            (c.session_successes, c.session_success_collection_nanos),
            (2, 81 * S)
        );
    }

    #[test]
    fn a_break_is_not_a_reset() {
        let mut clock = CollectionClock::default();
        let from = clock.reset_from(0);
        clock.close(from, S, 10 * S, true);
        let later = 10 * S + (BREAK_SECS + 1) * S;
        assert_eq!(clock.reset_from(later), later);
        // A clock that went backwards (NTP step) counts from the request, never negative.
        assert_eq!(clock.reset_from(5 * S), 5 * S);
    }
}
