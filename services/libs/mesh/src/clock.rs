//! NTP-style clock-offset estimation between a gateway and the authority.
//!
//! One exchange gives four wall-clock readings: t0 (gateway sends), t1 (authority receives),
//! t2 (authority replies), t3 (gateway receives). With symmetric paths,
//! `offset = ((t1 - t0) + (t2 - t3)) / 2` is the authority clock minus the gateway clock and
//! `delay = (t3 - t0) - (t2 - t1)` is the round trip without the authority's processing time.
//! As in NTP's clock filter, the estimate is taken from the sample of least delay among the
//! recent ones: queueing only ever adds delay, so the fastest exchange is the least biased.

use std::collections::VecDeque;

/// The four timestamps of one exchange (UNIX nanoseconds on the two clocks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockSample {
    /// Gateway send time.
    pub t0: u64,
    /// Authority receive time.
    pub t1: u64,
    /// Authority send time.
    pub t2: u64,
    /// Gateway receive time.
    pub t3: u64,
}

impl ClockSample {
    /// Authority clock minus gateway clock (ns).
    pub fn offset_nanos(&self) -> i64 {
        let a = self.t1 as i128 - self.t0 as i128;
        let b = self.t2 as i128 - self.t3 as i128;
        ((a + b) / 2) as i64
    }

    /// Round-trip network delay (ns), never negative.
    pub fn delay_nanos(&self) -> i64 {
        let total = self.t3 as i128 - self.t0 as i128;
        let service = self.t2 as i128 - self.t1 as i128;
        (total - service).max(0) as i64
    }
}

/// The current estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockEstimate {
    /// Authority clock minus gateway clock (ns).
    pub offset_nanos: i64,
    /// Round-trip delay of the sample it comes from (ns): the least in the window among the
    /// current path's samples, right for the offset, optimistic for anything that must arrive
    /// in time.
    pub delay_nanos: i64,
    /// The median round trip of the last [`RECENT_SAMPLES`] exchanges (ns): what a deadline
    /// must allow for. It follows a path that got slower within two exchanges, where the
    /// window's minimum keeps the old, fast sample until it rolls out, and it ignores one
    /// exchange held up by a retransmission.
    pub recent_delay_nanos: i64,
    /// How much the round trip jitters (ns): a standard deviation estimated from the window's
    /// interquartile range (IQR / 1.35, exact for normal jitter), so that one or two samples held
    /// up behind a retransmission do not count.
    pub jitter_nanos: i64,
    /// Samples held.
    pub samples: usize,
}

/// How much faster than the fastest recent round trip a sample may be and still count as the
/// same path for the offset ([`ClockFilter::estimate`]).
pub const OTHER_PATH_FRACTION: f64 = 0.25;

/// Exchanges [`ClockEstimate::recent_delay_nanos`] looks back over.
pub const RECENT_SAMPLES: usize = 3;

/// Keeps the last `window` samples and estimates from the one of least delay.
#[derive(Debug, Clone)]
pub struct ClockFilter {
    window: usize,
    samples: VecDeque<ClockSample>,
}

impl ClockFilter {
    /// A filter over the last `window` samples (at least 1).
    pub fn new(window: usize) -> Self {
        Self {
            window: window.max(1),
            samples: VecDeque::new(),
        }
    }

    /// Adds a sample; samples whose clocks run backwards (t3 < t0 or t2 < t1) are refused.
    pub fn add(&mut self, sample: ClockSample) -> bool {
        if sample.t3 < sample.t0 || sample.t2 < sample.t1 {
            return false;
        }
        if self.samples.len() == self.window {
            self.samples.pop_front();
        }
        self.samples.push_back(sample);
        true
    }

    /// The estimate, once there is a sample.
    ///
    /// The offset comes from the sample of least delay among those of the current path: a sample
    /// more than [`OTHER_PATH_FRACTION`] faster than the fastest of the last
    /// [`RECENT_SAMPLES`] exchanges was taken on another path (before it got slower) or half on
    /// each, and its offset is off by half the asymmetry. (The fastest, not the median: an
    /// exchange held up by queueing or a retransmission must not push the good samples out.) Measured through the Compose WAN: an exchange whose request left before the
    /// WAN was shaped and whose reply came back through it (40 ms round trip, all of it one way)
    /// set the offset 20–26 ms wrong for the window's two seconds, and every command went out
    /// that much late.
    pub fn estimate(&self) -> Option<ClockEstimate> {
        let mut recent: Vec<i64> = self
            .samples
            .iter()
            .rev()
            .take(RECENT_SAMPLES)
            .map(ClockSample::delay_nanos)
            .collect();
        recent.sort_unstable();
        let fastest_recent = *recent.first()?;
        let recent = recent[recent.len() / 2];
        let floor = fastest_recent - (fastest_recent as f64 * OTHER_PATH_FRACTION) as i64;
        let best = self
            .samples
            .iter()
            .filter(|s| s.delay_nanos() >= floor)
            .min_by_key(|s| s.delay_nanos())?;
        let mut all: Vec<i64> = self.samples.iter().map(ClockSample::delay_nanos).collect();
        all.sort_unstable();
        let n = all.len();
        let iqr = all[(3 * n / 4).min(n - 1)] - all[n / 4];
        Some(ClockEstimate {
            offset_nanos: best.offset_nanos(),
            delay_nanos: best.delay_nanos(),
            recent_delay_nanos: recent,
            jitter_nanos: iqr * 100 / 135,
            samples: self.samples.len(),
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_path_that_gets_slower_shows_in_the_recent_delay_at_once() {
        let sample = |t0: u64, one_way: u64| ClockSample {
            t0,
            t1: t0 + one_way,
            t2: t0 + one_way,
            t3: t0 + 2 * one_way,
        };
        let mut f = ClockFilter::new(8);
        for i in 0..5 {
            f.add(sample(i * 1_000_000_000, 100_000)); // a LAN: 0.2 ms round trip
        }
        f.add(sample(5_000_000_000, 40_000_000)); // then 80 ms: one slow exchange is ignored
        assert_eq!(f.estimate().unwrap().recent_delay_nanos, 200_000);
        f.add(sample(6_000_000_000, 40_000_000)); // a second one is the path
        let e = f.estimate().unwrap();
        assert_eq!(
            e.delay_nanos, 200_000,
            "the window's best sample is still the LAN's"
        );
        assert_eq!(e.recent_delay_nanos, 80_000_000);
        // A path that has just changed counts as jitter until the window holds only its samples.
        assert!(e.jitter_nanos > 50_000_000, "{}", e.jitter_nanos);
        // Three exchanges on the new path: the LAN's samples are another path's.
        f.add(sample(7_000_000_000, 40_000_000));
        assert_eq!(f.estimate().unwrap().delay_nanos, 80_000_000);
    }

    #[test]
    fn an_exchange_half_on_the_old_path_does_not_set_the_offset() {
        // Same clocks. The request left on a LAN (0 ms), the reply came back over the WAN
        // (40 ms): a 40 ms round trip whose offset reads -20 ms. Then the WAN both ways.
        let mut f = ClockFilter::new(8);
        f.add(ClockSample {
            t0: 0,
            t1: 0,
            t2: 0,
            t3: 40_000_000,
        });
        for i in 1..4u64 {
            let t0 = i * 250_000_000;
            f.add(ClockSample {
                t0,
                t1: t0 + 41_000_000,
                t2: t0 + 41_000_000,
                t3: t0 + 82_000_000,
            });
        }
        let e = f.estimate().unwrap();
        assert_eq!((e.offset_nanos, e.delay_nanos), (0, 82_000_000));
    }

    #[test]
    fn jitter_comes_from_the_interquartile_range_and_ignores_a_stalled_exchange() {
        let mut f = ClockFilter::new(8);
        // Round trips of 80, 82, ..., 92 ms and one held up by a retransmission (300 ms).
        // (The window's best, 80 ms, is within a quarter of the recent median: the same path.)
        for (i, rtt_ms) in [80, 82, 84, 86, 88, 90, 92, 300].into_iter().enumerate() {
            let t0 = i as u64 * 250_000_000;
            let half = rtt_ms * 500_000;
            f.add(ClockSample {
                t0,
                t1: t0 + half,
                t2: t0 + half,
                t3: t0 + 2 * half,
            });
        }
        let e = f.estimate().unwrap();
        // Quartiles 84 and 92 ms: IQR 8 ms, a standard deviation of about 5.9 ms.
        assert_eq!(e.jitter_nanos, 8_000_000 * 100 / 135);
        assert_eq!(e.delay_nanos, 80_000_000);
    }

    #[test]
    fn symmetric_exchange_recovers_the_offset() {
        // Authority is 5 ms ahead; 2 ms each way; 1 ms processing.
        let s = ClockSample {
            t0: 1_000_000_000,
            t1: 1_007_000_000,
            t2: 1_008_000_000,
            t3: 1_005_000_000,
        };
        assert_eq!(s.offset_nanos(), 5_000_000);
        assert_eq!(s.delay_nanos(), 4_000_000);
    }

    #[test]
    fn least_delay_sample_wins_and_window_slides() {
        let mut f = ClockFilter::new(2);
        assert!(f.estimate().is_none());
        // A queued (slow, asymmetric) exchange biases the offset; a fast one does not.
        f.add(ClockSample {
            t0: 0,
            t1: 5_000_000 + 9_000_000,
            t2: 5_000_000 + 9_000_000,
            t3: 10_000_000,
        });
        f.add(ClockSample {
            t0: 100,
            t1: 5_000_100 + 500,
            t2: 5_000_100 + 500,
            t3: 1_100,
        });
        let e = f.estimate().unwrap();
        assert_eq!(e.offset_nanos, 5_000_000);
        assert_eq!(e.delay_nanos, 1_000);
        f.add(ClockSample {
            t0: 0,
            t1: 10,
            t2: 10,
            t3: 20,
        });
        assert_eq!(f.estimate().unwrap().samples, 2);
        assert!(!f.add(ClockSample {
            t0: 10,
            t1: 0,
            t2: 0,
            t3: 5
        }));
    }
}
