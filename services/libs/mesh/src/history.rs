//! The authority's recent history: every sample it published for the last ticks, so that a
//! recorder can repair gaps and resume after a restart (`control/history`).
//!
//! Zenoh's reliability retransmits nothing end to end and puts can be dropped under congestion
//! (shared/facts.md), so the only copy that can fill a hole is the publisher's. The history holds
//! `capacity_ticks` ticks (30 s at 50 Hz by default): the longest gap a recording can recover,
//! and at most `max_bytes` of samples ([`History::DEFAULT_MAX_BYTES`] by default): a message can
//! be up to 1 GiB on Zenoh, so a bound in ticks alone bounds nothing. When either bound is
//! passed the oldest ticks go first; a tick that alone is over the byte bound is not kept.
//!
//! Samples are kept by tick, not in arrival order: an accepted command is filed under the tick
//! it answers (its target − 1), which can be ahead of the tick being published, so arrivals
//! interleave ticks. Counting arrival runs instead of ticks once let two runs per tick halve the
//! window.

use mate_proto::v1;
use std::collections::BTreeMap;
use std::sync::Mutex;

/// Ticks held by default: 30 s at 50 Hz.
pub const DEFAULT_HISTORY_TICKS: usize = 1500;

#[derive(Default)]
struct Inner {
    capacity_ticks: usize,
    max_bytes: usize,
    /// What the held samples weigh ([`weight`]).
    bytes: usize,
    started: Option<v1::EpisodeStarted>,
    ended: Option<v1::EpisodeEnded>,
    ticks: BTreeMap<u64, Vec<v1::HistorySample>>,
}

/// A bounded, shareable history of published samples.
pub struct History {
    inner: Mutex<Inner>,
}

/// What one sample weighs against the byte bound: its payload, key and schema, and a fixed
/// allowance for the bookkeeping around them.
fn weight(sample: &v1::HistorySample) -> usize {
    sample.payload.len() + sample.key.len() + sample.schema.len() + 64
}

impl History {
    /// Bytes held at most by default: 30 s at 50 Hz of eight robots' states, world states and
    /// commands need about a fifth of it.
    pub const DEFAULT_MAX_BYTES: usize = 64 << 20;

    /// A history holding the last `capacity_ticks` ticks, at most [`History::DEFAULT_MAX_BYTES`].
    pub fn new(capacity_ticks: usize) -> Self {
        Self::with_byte_limit(capacity_ticks, Self::DEFAULT_MAX_BYTES)
    }

    /// A history holding the last `capacity_ticks` ticks and at most `max_bytes` of samples.
    pub fn with_byte_limit(capacity_ticks: usize, max_bytes: usize) -> Self {
        Self {
            inner: Mutex::new(Inner {
                capacity_ticks: capacity_ticks.max(1),
                max_bytes,
                ..Inner::default()
            }),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Starts the history of a new episode (the previous one is forgotten).
    pub fn begin(&self, started: v1::EpisodeStarted) {
        let mut inner = self.lock();
        inner.started = Some(started);
        inner.ended = None;
        inner.ticks.clear();
        inner.bytes = 0;
    }

    /// Marks the episode ended.
    pub fn end(&self, ended: v1::EpisodeEnded) {
        self.lock().ended = Some(ended);
    }

    /// Records one sample as published.
    pub fn record(&self, key: &str, schema: &str, payload: &[u8], tick: u64) {
        let mut inner = self.lock();
        if inner.started.is_none() {
            return;
        }
        let sample = v1::HistorySample {
            key: key.to_owned(),
            schema: schema.to_owned(),
            payload: payload.to_vec(),
            tick,
        };
        inner.bytes += weight(&sample);
        inner.ticks.entry(tick).or_default().push(sample);
        while inner.ticks.len() > inner.capacity_ticks || inner.bytes > inner.max_bytes {
            let Some((_, dropped)) = inner.ticks.pop_first() else {
                break;
            };
            let freed: usize = dropped.iter().map(weight).sum();
            inner.bytes -= freed;
        }
    }

    /// Answers a history request.
    pub fn reply(&self, request: &v1::HistoryRequest) -> v1::HistoryReply {
        let inner = self.lock();
        let Some(started) = inner.started.clone() else {
            return v1::HistoryReply::default();
        };
        if !request.episode_id.is_empty() && request.episode_id != started.episode_id {
            return v1::HistoryReply {
                episode_id: started.episode_id.clone(),
                running: inner.ended.is_none(),
                ..Default::default()
            };
        }
        let samples = if request.from_tick <= request.to_tick {
            inner
                .ticks
                .range(request.from_tick..=request.to_tick)
                .flat_map(|(_, s)| s.iter().cloned())
                .collect()
        } else {
            Vec::new()
        };
        v1::HistoryReply {
            episode_id: started.episode_id.clone(),
            oldest_tick: inner.ticks.first_key_value().map_or(0, |(t, _)| *t),
            newest_tick: inner.ticks.last_key_value().map_or(0, |(t, _)| *t),
            started: Some(started),
            samples,
            running: inner.ended.is_none(),
            ended: inner.ended.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_the_last_ticks_of_the_current_episode() {
        let h = History::new(3);
        h.record("k", "s", b"ignored before begin", 0);
        h.begin(v1::EpisodeStarted {
            episode_id: "e1".into(),
            ..Default::default()
        });
        for t in 0..5 {
            h.record("a", "s", &[t as u8], t);
            h.record("b", "s", &[t as u8], t);
        }
        let r = h.reply(&v1::HistoryRequest {
            episode_id: String::new(),
            from_tick: 0,
            to_tick: 10,
        });
        assert_eq!((r.oldest_tick, r.newest_tick, r.samples.len()), (2, 4, 6));
        assert!(r.running);
        let other = h.reply(&v1::HistoryRequest {
            episode_id: "e0".into(),
            from_tick: 0,
            to_tick: 10,
        });
        assert!(other.samples.is_empty());
        h.end(v1::EpisodeEnded::default());
        assert!(!h.reply(&v1::HistoryRequest::default()).running);
    }

    /// A gateway may send commands of any size (Zenoh allows 1 GiB messages): the history is
    /// bounded in bytes as well as in ticks, and keeps the newest ticks.
    #[test]
    fn the_history_is_bounded_in_bytes() {
        let h = History::new(DEFAULT_HISTORY_TICKS);
        assert_eq!(History::DEFAULT_MAX_BYTES, 64 << 20);
        h.begin(v1::EpisodeStarted {
            episode_id: "e".into(),
            ..Default::default()
        });
        let mib = vec![7u8; 1 << 20];
        for t in 0..200u64 {
            h.record("cmd", "c", &mib, t);
        }
        let r = h.reply(&v1::HistoryRequest {
            episode_id: "e".into(),
            from_tick: 0,
            to_tick: 1000,
        });
        let held: usize = r.samples.iter().map(|s| s.payload.len()).sum();
        assert!(held <= 64 << 20, "{} MiB held", held >> 20);
        assert_eq!(r.newest_tick, 199, "the newest tick is kept");
        // A bound in bytes of its own, and one tick over it alone is not kept.
        let small = History::with_byte_limit(100, 10_000);
        small.begin(v1::EpisodeStarted::default());
        small.record("a", "s", &[0; 4_000], 1);
        small.record("a", "s", &[0; 4_000], 2);
        small.record("a", "s", &[0; 4_000], 3);
        let r = small.reply(&v1::HistoryRequest {
            episode_id: String::new(),
            from_tick: 0,
            to_tick: 10,
        });
        assert_eq!((r.oldest_tick, r.newest_tick, r.samples.len()), (2, 3, 2));
        small.record("a", "s", &[0; 20_000], 4);
        let r = small.reply(&v1::HistoryRequest::default());
        assert_eq!((r.oldest_tick, r.newest_tick), (0, 0), "nothing held");
        small.record("a", "s", &[0; 100], 5);
        let r = small.reply(&v1::HistoryRequest {
            episode_id: String::new(),
            from_tick: 0,
            to_tick: 10,
        });
        assert_eq!(
            (r.oldest_tick, r.samples.len()),
            (5, 1),
            "the count starts again"
        );
    }

    /// Commands are filed under the tick they answer, ahead of the tick being published: the
    /// history still holds `capacity_ticks` whole ticks, in tick order.
    #[test]
    fn commands_filed_ahead_do_not_shorten_the_window() {
        let h = History::new(100);
        h.begin(v1::EpisodeStarted {
            episode_id: "e".into(),
            ..Default::default()
        });
        for t in 0..300u64 {
            h.record("state", "s", &[1], t);
            h.record("cmd", "c", &[2], t + 2);
        }
        let r = h.reply(&v1::HistoryRequest {
            episode_id: "e".into(),
            from_tick: 0,
            to_tick: 1000,
        });
        assert_eq!((r.oldest_tick, r.newest_tick), (202, 301));
        // Ticks 202..=299 hold their state and their command, 300 and 301 only commands.
        assert_eq!(r.samples.len(), 98 * 2 + 2);
        let ticks: Vec<u64> = r.samples.iter().map(|s| s.tick).collect();
        assert!(ticks.windows(2).all(|w| w[0] <= w[1]), "in tick order");
        let status = h.reply(&v1::HistoryRequest {
            episode_id: "e".into(),
            from_tick: 1,
            to_tick: 0,
        });
        assert!(
            status.samples.is_empty(),
            "from > to asks for the status only"
        );
    }
}
