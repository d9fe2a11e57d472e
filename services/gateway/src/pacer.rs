//! Which tick each command answers, and when: the gateway's side of the tick protocol.
//!
//! A command answers a tick `n` and aims at `n + 1` (plus the realtime lead). In `lockstep` and
//! `batch` the gateway answers every tick it hears, when it hears it: those episodes wait for
//! the command, so arrival order is the schedule. In `realtime` the authority steps on its wall
//! clock whether or not a tick reached the gateway in time, so the gateway also keeps the
//! authority's clock: from the newest tick heard (its seq and its authority wall time) and the
//! clock offset it knows when every later tick is published, and a tick that has not arrived
//! [`OVERDUE_GRACE_NANOS`] after it was due (one-way delay included) is answered anyway, from the
//! newest state it has. A tick held up behind a lost packet on the way down therefore no longer
//! holds up the commands for the ticks after it. The tick, when it does arrive, is not answered
//! again. At most [`MAX_COAST_TICKS`] ticks are answered unheard in a row: past that the
//! authority is gone or the episode over, and the gateway waits for ticks again.

use mate_proto::v1;

/// How long after a realtime tick was due at the gateway (its authority wall time, the clock
/// offset and half the round trip) it is answered unheard (ns). The realtime lead keeps at least
/// 10 ms spare (`LEAD_MARGIN_NANOS`), so a command sent this late is still on time.
pub const OVERDUE_GRACE_NANOS: i64 = 5_000_000;

/// Ticks answered unheard in a row before the gateway stops coasting on its clock (0.5 s at
/// 50 Hz, longer than a TCP retransmission timeout of a lost segment).
pub const MAX_COAST_TICKS: u64 = 25;

/// The newest tick heard: where the authority's timeline is anchored.
#[derive(Debug, Clone, PartialEq)]
struct Anchor {
    seq: u64,
    wall_nanos: i64,
    period_nanos: i64,
}

/// The gateway's schedule of answers.
#[derive(Debug, Default)]
pub struct Pacer {
    episode: Option<String>,
    realtime: bool,
    anchor: Option<Anchor>,
    /// The newest tick answered, heard or not.
    answered: Option<u64>,
}

impl Pacer {
    /// A tick was heard: the tick to answer now, if it has not been answered already.
    pub fn heard(&mut self, tick: &v1::Tick) -> Option<u64> {
        if self.episode.as_deref() != Some(tick.episode_id.as_str()) {
            *self = Self {
                episode: Some(tick.episode_id.clone()),
                ..Self::default()
            };
        }
        self.realtime = tick.mode == v1::TickMode::Realtime as i32 && tick.period_nanos > 0;
        if self.anchor.as_ref().is_none_or(|a| tick.seq > a.seq) {
            self.anchor = Some(Anchor {
                seq: tick.seq,
                wall_nanos: tick.wall_time_nanos as i64,
                period_nanos: tick.period_nanos as i64,
            });
        }
        if self.answered.is_some_and(|a| a >= tick.seq) {
            return None;
        }
        self.answered = Some(tick.seq);
        Some(tick.seq)
    }

    /// When (gateway wall clock, UNIX ns) the next unanswered tick is overdue, given the clock
    /// offset (authority − gateway) and the round trip; `None` outside realtime, before any
    /// tick, or after coasting [`MAX_COAST_TICKS`].
    pub fn overdue_at(&self, offset_nanos: i64, round_trip_nanos: i64) -> Option<i64> {
        if !self.realtime {
            return None;
        }
        let anchor = self.anchor.as_ref()?;
        let next = self.answered? + 1;
        let ahead = next.checked_sub(anchor.seq)?;
        if ahead > MAX_COAST_TICKS {
            return None;
        }
        Some(
            anchor.wall_nanos + ahead as i64 * anchor.period_nanos - offset_nanos
                + round_trip_nanos.max(0) / 2
                + OVERDUE_GRACE_NANOS,
        )
    }

    /// The next tick is overdue (its [`Pacer::overdue_at`] passed): the tick to answer unheard.
    pub fn overdue(&mut self) -> Option<u64> {
        let next = self.answered? + 1;
        self.answered = Some(next);
        Some(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: i64 = 20_000_000;

    fn tick(seq: u64, mode: v1::TickMode) -> v1::Tick {
        v1::Tick {
            seq,
            sim_time_nanos: seq * PERIOD as u64,
            wall_time_nanos: 1_000_000_000_000 + seq * PERIOD as u64,
            period_nanos: PERIOD as u64,
            episode_id: "ep".into(),
            mode: mode as i32,
        }
    }

    #[test]
    fn lockstep_answers_each_tick_heard_and_never_on_the_clock() {
        let mut p = Pacer::default();
        assert_eq!(p.heard(&tick(0, v1::TickMode::Lockstep)), Some(0));
        assert_eq!(p.overdue_at(0, 80_000_000), None);
        assert_eq!(p.heard(&tick(1, v1::TickMode::Lockstep)), Some(1));
        assert_eq!(
            p.heard(&tick(1, v1::TickMode::Lockstep)),
            None,
            "a duplicate"
        );
    }

    #[test]
    fn a_realtime_tick_held_up_is_answered_on_the_clock_and_not_again_when_it_arrives() {
        let mut p = Pacer::default();
        let rtt = 80_000_000;
        let offset = -3_000_000; // the authority's clock is 3 ms behind the gateway's
        assert_eq!(p.heard(&tick(10, v1::TickMode::Realtime)), Some(10));
        // Tick 11 is published at anchor + 1 period on the authority's clock, reaches the
        // gateway half a round trip later; 5 ms after that it is overdue.
        let due = p.overdue_at(offset, rtt).unwrap();
        assert_eq!(
            due,
            1_000_000_000_000 + 11 * PERIOD + 3_000_000 + 40_000_000 + OVERDUE_GRACE_NANOS
        );
        assert_eq!(p.overdue(), Some(11));
        assert_eq!(p.overdue_at(offset, rtt), Some(due + PERIOD));
        assert_eq!(p.overdue(), Some(12));
        // The held-up ticks arrive in a burst: 11 and 12 were answered, 13 was not.
        assert_eq!(p.heard(&tick(11, v1::TickMode::Realtime)), None);
        assert_eq!(p.heard(&tick(12, v1::TickMode::Realtime)), None);
        assert_eq!(p.heard(&tick(13, v1::TickMode::Realtime)), Some(13));
    }

    #[test]
    fn coasting_stops_when_the_authority_falls_silent_and_a_new_episode_starts_afresh() {
        let mut p = Pacer::default();
        p.heard(&tick(5, v1::TickMode::Realtime));
        let mut coasted = 0;
        while p.overdue_at(0, 0).is_some() {
            p.overdue();
            coasted += 1;
        }
        assert_eq!(coasted, MAX_COAST_TICKS);
        let mut next = tick(0, v1::TickMode::Realtime);
        next.episode_id = "ep2".into();
        assert_eq!(p.heard(&next), Some(0));
        assert!(p.overdue_at(0, 0).is_some());
    }
}
