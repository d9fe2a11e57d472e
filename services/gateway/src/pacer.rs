//! Which tick each command aims at, and when it is sent: the gateway's side of the tick protocol.
//!
//! In `lockstep` and `batch` the authority waits for the commands, so arrival order is the
//! schedule: every tick `n` heard is answered at once by a command aimed at `n + 1`.
//!
//! In `realtime` the authority selects the commands aimed at tick `m` at a fixed instant, the
//! tick's slot (`Tick::slot_wall_nanos`: episode start + `m` periods on its wall clock), whether
//! or not anything arrived. So the gateway keeps that grid on its own clock (the newest tick's
//! slot and the clock offset) and sends the command for `m` when there is just enough time left
//! for it to arrive: [`Schedule::ahead_nanos`] before the slot, half the recent round trip plus
//! a jitter margin. It aims at the targets one after another, from the newest state it has then;
//! a target whose slot is nearer than the one-way delay (at the start, or after the gateway was
//! held up) is skipped, since its command would arrive late. Two things follow:
//!
//! - a command's age at its tick (authority time of the slot minus the time it was sent) is
//!   [`Schedule::ahead_nanos`], whatever the jitter on the way down: the ticks a gateway hears
//!   only move the grid's anchor and bring newer states, they no longer clock the commands; a
//!   tick held up behind a lost packet holds up nothing;
//! - the lead over the newest tick heard is whatever the round trip makes it, in whole ticks or
//!   not, with no rounding up to a period.
//!
//! At most [`MAX_COAST_TICKS`] targets beyond the newest tick heard are commanded: past that the
//! authority is gone or the episode is over, and the gateway waits for ticks again.
//!
//! How far ahead is then learned from the authority's answer rather than trusted to the clock
//! estimate ([`Arrivals`]): every state says how long before its slot the applied command arrived
//! (`RobotState::command_lead_nanos`). The send-to-arrival time this gives (the ahead it was
//! sent with minus that lead) holds the clock offset's error as well as the path's delay: NTP's
//! offset is wrong by half the asymmetry of the two directions, which a FIFO shared with the bulk
//! traffic makes several ms (measured: up to 8.7 ms through the Compose WAN, enough to put a run
//! of commands just past their slot). Once [`MIN_ARRIVALS`] are in, commands are sent the
//! [`ARRIVAL_QUANTILE`] of the recent send-to-arrival times plus [`ARRIVAL_SPARE_NANOS`] ahead:
//! the rate of late commands is then what the quantile says, whatever the offset's error.

use mate_mesh::clock::ClockEstimate;
use mate_proto::v1;

/// Targets commanded beyond the newest tick heard before the gateway stops sending on its clock
/// (0.5 s at 50 Hz, longer than a TCP retransmission timeout of a lost segment), not counting
/// the ticks the round trip itself keeps in flight.
pub const MAX_COAST_TICKS: u64 = 25;

/// Least jitter margin of a realtime command (ns): what the authority's own step-to-step timing
/// wobbles by on a loaded machine.
pub const MIN_MARGIN_NANOS: i64 = 5_000_000;

/// Most jitter margin (ns): a round-trip sample held up behind a retransmission must not push
/// every command that far ahead.
pub const MAX_MARGIN_NANOS: i64 = 30_000_000;

/// When realtime commands go out, from the gateway's clock estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Schedule {
    /// Authority clock minus gateway clock (ns).
    pub offset_nanos: i64,
    /// Expected one-way delay to the authority (ns): half the recent round trip.
    pub one_way_nanos: i64,
    /// Spare time for jitter (ns).
    pub margin_nanos: i64,
    /// How far ahead the authority's answers say to send ([`Arrivals::ahead_nanos`]); until
    /// there are enough of them, one-way delay plus margin.
    pub learned_ahead_nanos: Option<i64>,
}

impl Schedule {
    /// The schedule from a clock estimate: the one-way delay is half the median of the recent
    /// round trips, the margin three standard deviations of the round trip's jitter (about four
    /// of the one-way delay's), within [`MIN_MARGIN_NANOS`]..=[`MAX_MARGIN_NANOS`]. Measured
    /// through the Compose WAN (40 ± 5 ms each way, a FIFO queue, so one slow packet slows every
    /// packet behind it): half the window's spread as the margin left 3 % of the commands late;
    /// the whole spread kept them on time but a round trip held up by a retransmission pushed it
    /// to the maximum for the window's two seconds, and the age with it. The margin is also at
    /// least a quarter of the one-way delay: eight samples can by chance jitter little, and a
    /// 5 ms margin on a 40 ms path let a few commands arrive just after their slot.
    pub fn from_estimate(estimate: Option<&ClockEstimate>) -> Self {
        let Some(e) = estimate else {
            return Self {
                margin_nanos: MIN_MARGIN_NANOS,
                ..Self::default()
            };
        };
        Self {
            offset_nanos: e.offset_nanos,
            one_way_nanos: e.recent_delay_nanos.max(0) / 2,
            margin_nanos: (3 * e.jitter_nanos)
                .max(e.recent_delay_nanos.max(0) / 8)
                .clamp(MIN_MARGIN_NANOS, MAX_MARGIN_NANOS),
            learned_ahead_nanos: None,
        }
    }

    /// This schedule, sending as far ahead as `arrivals` say (when they say).
    pub fn learned(self, arrivals: &Arrivals) -> Self {
        Self {
            learned_ahead_nanos: arrivals.ahead_nanos(),
            ..self
        }
    }

    /// How long before its tick's slot a command is sent (ns): its age when it applies. The
    /// learned value is kept between the least margin and the one-way delay plus the most
    /// margin, so that a burst of late arrivals cannot push every command far ahead.
    pub fn ahead_nanos(&self) -> i64 {
        match self.learned_ahead_nanos {
            Some(ahead) => ahead.clamp(MIN_MARGIN_NANOS, self.one_way_nanos + MAX_MARGIN_NANOS),
            None => self.one_way_nanos + self.margin_nanos,
        }
    }

    /// A target whose slot is nearer than this (ns) when its turn comes is skipped: its command
    /// would arrive late. The one-way delay, or less when the authority's answers send commands
    /// less far ahead than that (the clock estimate's offset was wrong the other way); never so
    /// near a command sent on time, a timer's lateness after its send time, that it is skipped
    /// (that skipped every other target once).
    pub fn skip_below_nanos(&self) -> i64 {
        self.one_way_nanos
            .min(self.ahead_nanos() - MIN_MARGIN_NANOS)
            .max(0)
    }
}

/// Send-to-arrival times the authority's answers needed before they set the schedule (2 s).
pub const MIN_ARRIVALS: usize = 100;

/// Send-to-arrival times kept (10 s at 50 Hz).
pub const ARRIVAL_WINDOW: usize = 500;

/// Which of the recent send-to-arrival times commands are sent ahead of: 1 in 500 arrives later.
pub const ARRIVAL_QUANTILE: f64 = 0.998;

/// Added to that quantile (ns): the authority's own step timing wobbles by about this much.
pub const ARRIVAL_SPARE_NANOS: i64 = 3_000_000;

/// Commands sent and not yet answered that are remembered (their seq and ahead).
const SENT_REMEMBERED: usize = 256;

/// How long commands took from their sending to the authority, from its answers: the gateway's
/// side of `RobotState::command_lead_nanos`.
#[derive(Debug, Default)]
pub struct Arrivals {
    /// Seq → how far ahead of its slot it was sent (authority clock as estimated, ns).
    sent: std::collections::BTreeMap<u64, i64>,
    /// The newest send-to-arrival times (ns), oldest first.
    window: std::collections::VecDeque<i64>,
    /// [`Arrivals::ahead_nanos`] of the current window.
    ahead: Option<i64>,
    /// Whether the newest sample is of a command that arrived after its slot.
    last_late: bool,
}

impl Arrivals {
    /// A realtime command `seq` went out `ahead_nanos` before its slot.
    pub fn sent(&mut self, seq: u64, ahead_nanos: i64) {
        self.sent.insert(seq, ahead_nanos);
        while self.sent.len() > SENT_REMEMBERED {
            self.sent.pop_first();
        }
    }

    /// The authority's state for this gateway's robot: if it applied one of our realtime
    /// commands and says when it arrived, that command's send-to-arrival time joins the window.
    ///
    /// The commands sent before it and never answered were not applied: they arrived after their
    /// slot behind a newer one (dropped as stale) or not at all. Left out, the slowest arrivals
    /// would never be learned from (one run: 1.6 % of one robot's commands missed their slot
    /// while the learned 99.8 % said 0.2 %). Each joins the window as a late arrival at the
    /// least it took, the ahead it went with.
    pub fn answered(&mut self, state: &v1::RobotState) {
        let applied = state.command_status == v1::CommandStatus::Fresh as i32
            || state.command_status == v1::CommandStatus::Late as i32;
        if !applied || state.command_lead_nanos == 0 {
            return;
        }
        let Some(ahead) = self.sent.remove(&state.applied_command_seq) else {
            return;
        };
        let mut rest = self.sent.split_off(&state.applied_command_seq);
        std::mem::swap(&mut self.sent, &mut rest);
        for missed_ahead in rest.into_values() {
            self.push(missed_ahead, true);
        }
        self.push(
            ahead - state.command_lead_nanos,
            state.command_lead_nanos < 0,
        );
        self.ahead = (self.window.len() >= MIN_ARRIVALS).then(|| {
            let mut sorted: Vec<i64> = self.window.iter().copied().collect();
            sorted.sort_unstable();
            // Never the largest: before the window is full that would be the quantile, and one
            // stall in the first seconds set every command's age near the most (99.3 %, p99
            // 81.4 ms in one run).
            let rank = ((sorted.len() - 1) as f64 * ARRIVAL_QUANTILE).floor() as usize;
            sorted[rank.min(sorted.len() - 2)] + ARRIVAL_SPARE_NANOS
        });
    }

    /// One send-to-arrival time (ns); `late`: the command arrived after its slot.
    fn push(&mut self, took: i64, late: bool) {
        match self.window.back_mut() {
            // Consecutive late arrivals are one stall (the machine or the path held everything
            // up), not independent jitter: they count once, as the worst of them. Counted one
            // by one, a 100 ms stall of 5 commands set the quantile, and with it every command's
            // age, near the most for the window's 10 s.
            Some(last) if late && self.last_late => *last = (*last).max(took),
            _ => self.window.push_back(took),
        }
        self.last_late = late;
        while self.window.len() > ARRIVAL_WINDOW {
            self.window.pop_front();
        }
    }

    /// How far ahead of its slot to send a command (ns), once [`MIN_ARRIVALS`] are known.
    pub fn ahead_nanos(&self) -> Option<i64> {
        self.ahead
    }
}

/// The newest tick heard: where the authority's grid is anchored.
#[derive(Debug, Clone, PartialEq)]
struct Anchor {
    seq: u64,
    slot_wall_nanos: i64,
    period_nanos: i64,
}

impl Anchor {
    /// The slot of tick `m` on the authority's clock.
    fn slot(&self, m: u64) -> i64 {
        self.slot_wall_nanos + (m as i64 - self.seq as i64) * self.period_nanos
    }
}

/// The gateway's schedule of commands.
#[derive(Debug, Default)]
pub struct Pacer {
    episode: Option<String>,
    realtime: bool,
    anchor: Option<Anchor>,
    /// The newest target commanded (or skipped).
    last_target: Option<u64>,
}

impl Pacer {
    /// A tick was heard. Lockstep and batch: the target to command now (`seq + 1`), unless done
    /// already. Realtime: `None`, the clock decides ([`Pacer::next_send_at`]); the tick anchors
    /// the grid.
    pub fn heard(&mut self, tick: &v1::Tick) -> Option<u64> {
        if self.episode.as_deref() != Some(tick.episode_id.as_str()) {
            *self = Self {
                episode: Some(tick.episode_id.clone()),
                ..Self::default()
            };
        }
        self.realtime = tick.mode == v1::TickMode::Realtime as i32 && tick.period_nanos > 0;
        if self.anchor.as_ref().is_none_or(|a| tick.seq > a.seq) {
            // An authority from before the slot field stamps only the publish time.
            let slot = if tick.slot_wall_nanos > 0 {
                tick.slot_wall_nanos
            } else {
                tick.wall_time_nanos
            };
            self.anchor = Some(Anchor {
                seq: tick.seq,
                slot_wall_nanos: slot as i64,
                period_nanos: tick.period_nanos as i64,
            });
        }
        if self.realtime {
            return None;
        }
        let target = tick.seq + 1;
        if self.last_target.is_some_and(|t| t >= target) {
            return None;
        }
        self.last_target = Some(target);
        Some(target)
    }

    /// In realtime, the slot of tick `m` on the authority's clock (UNIX ns).
    pub fn slot_nanos(&self, m: u64) -> Option<i64> {
        self.anchor
            .as_ref()
            .filter(|_| self.realtime)
            .map(|a| a.slot(m))
    }

    /// The next target to command in realtime.
    fn next_target(&self) -> Option<(u64, &Anchor)> {
        if !self.realtime {
            return None;
        }
        let anchor = self.anchor.as_ref()?;
        let next = self.last_target.map_or(anchor.seq + 1, |t| t + 1);
        Some((next, anchor))
    }

    /// When (gateway wall clock, UNIX ns) the next realtime command is to be sent; `None`
    /// outside realtime, before any tick, or once [`MAX_COAST_TICKS`] targets beyond the newest
    /// tick heard have been commanded.
    pub fn next_send_at(&self, schedule: &Schedule) -> Option<i64> {
        let (next, anchor) = self.next_target()?;
        let in_flight = (schedule.ahead_nanos() / anchor.period_nanos.max(1)).max(0) as u64 + 1;
        if next > anchor.seq + in_flight + MAX_COAST_TICKS {
            return None;
        }
        Some(anchor.slot(next) - schedule.offset_nanos - schedule.ahead_nanos())
    }

    /// The send time has come (`now_nanos`, gateway clock): the target to command now, and how
    /// many targets before it were skipped because their command could no longer arrive in
    /// time (their slot is nearer than the one-way delay).
    pub fn due(&mut self, now_nanos: i64, schedule: &Schedule) -> Option<(u64, u64)> {
        let (mut target, anchor) = self.next_target()?;
        let mut skipped = 0;
        while anchor.slot(target) - schedule.offset_nanos - now_nanos < schedule.skip_below_nanos()
        {
            target += 1;
            skipped += 1;
        }
        self.last_target = Some(target);
        Some((target, skipped))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: i64 = mate_proto::DEFAULT_PERIOD_NANOS as i64;
    const SLOT0: i64 = 1_000_000_000_000;

    fn tick(seq: u64, mode: v1::TickMode) -> v1::Tick {
        v1::Tick {
            seq,
            sim_time_nanos: seq * PERIOD as u64,
            // Published 7 ms after its slot (the step's time).
            wall_time_nanos: (SLOT0 + seq as i64 * PERIOD + 7_000_000) as u64,
            period_nanos: PERIOD as u64,
            episode_id: "ep".into(),
            mode: mode as i32,
            slot_wall_nanos: (SLOT0 + seq as i64 * PERIOD) as u64,
            seed: 0,
        }
    }

    /// 80 ms round trip, authority 3 ms behind the gateway, 15 ms margin.
    fn wan() -> Schedule {
        Schedule {
            offset_nanos: -3_000_000,
            one_way_nanos: 40_000_000,
            margin_nanos: 15_000_000,
            learned_ahead_nanos: None,
        }
    }

    #[test]
    fn lockstep_answers_each_tick_heard_and_never_on_the_clock() {
        let mut p = Pacer::default();
        assert_eq!(p.heard(&tick(0, v1::TickMode::Lockstep)), Some(1));
        assert_eq!(p.next_send_at(&wan()), None);
        assert_eq!(p.heard(&tick(1, v1::TickMode::Lockstep)), Some(2));
        assert_eq!(
            p.heard(&tick(1, v1::TickMode::Lockstep)),
            None,
            "a duplicate"
        );
    }

    #[test]
    fn realtime_commands_go_out_one_way_plus_margin_before_their_slot() {
        let mut p = Pacer::default();
        let s = wan();
        assert_eq!(p.heard(&tick(0, v1::TickMode::Realtime)), None);
        // Tick 0 reaches the gateway 42 ms after its slot (+ the 3 ms offset on its clock).
        let now = SLOT0 + 3_000_000 + 42_000_000;
        // Targets 1..=4 have slots nearer than the one-way delay: skipped. 5's slot is 100 ms
        // after tick 0's, 58 ms from now: sent at once.
        assert_eq!(p.due(now, &s), Some((5, 4)));
        // 6 goes out 55 ms (one way + margin) before its slot, on the gateway's clock.
        let at = p.next_send_at(&s).unwrap();
        assert_eq!(at, SLOT0 + 6 * PERIOD + 3_000_000 - 55_000_000);
        assert_eq!(p.due(at, &s), Some((6, 0)));
        // Every later target follows one period apart, heard ticks or not.
        let next = p.next_send_at(&s).unwrap();
        assert_eq!(next - at, PERIOD);
        assert_eq!(p.heard(&tick(1, v1::TickMode::Realtime)), None);
        assert_eq!(p.next_send_at(&s), Some(next));
        // A gateway held up for 60 ms skips the targets it can no longer make.
        assert_eq!(p.due(next + 60_000_000, &s), Some((10, 3)));
    }

    #[test]
    fn coasting_stops_when_the_authority_falls_silent_and_a_new_episode_starts_afresh() {
        let mut p = Pacer::default();
        let s = wan();
        p.heard(&tick(5, v1::TickMode::Realtime));
        let mut sent = Vec::new();
        while let Some(at) = p.next_send_at(&s) {
            sent.push(p.due(at, &s).unwrap());
        }
        // In flight (55 ms ahead: 3 slots) plus the coasting allowance, beyond tick 5.
        assert_eq!(sent.last().unwrap().0, 5 + 3 + MAX_COAST_TICKS);
        assert!(sent.iter().all(|(_, skipped)| *skipped == 0));
        let mut next = tick(0, v1::TickMode::Realtime);
        next.episode_id = "ep2".into();
        p.heard(&next);
        assert!(p.next_send_at(&s).is_some());
    }

    #[test]
    fn the_margin_follows_the_round_trips_jitter_within_bounds() {
        let e = |recent, jitter| ClockEstimate {
            offset_nanos: 1,
            delay_nanos: recent,
            recent_delay_nanos: recent,
            jitter_nanos: jitter,
            samples: 8,
        };
        let lan = Schedule::from_estimate(Some(&e(300_000, 100_000)));
        assert_eq!(
            (lan.one_way_nanos, lan.margin_nanos),
            (150_000, MIN_MARGIN_NANOS)
        );
        let wan = Schedule::from_estimate(Some(&e(84_000_000, 7_000_000)));
        assert_eq!(
            (wan.one_way_nanos, wan.margin_nanos),
            (42_000_000, 21_000_000)
        );
        let stalled = Schedule::from_estimate(Some(&e(84_000_000, 100_000_000)));
        assert_eq!(stalled.margin_nanos, MAX_MARGIN_NANOS);
        assert_eq!(
            Schedule::from_estimate(None).ahead_nanos(),
            MIN_MARGIN_NANOS
        );
    }

    fn answer(seq: u64, status: v1::CommandStatus, lead_nanos: i64) -> v1::RobotState {
        v1::RobotState {
            applied_command_seq: seq,
            command_status: status as i32,
            command_lead_nanos: lead_nanos,
            ..Default::default()
        }
    }

    /// Command `seq`, sent 60 ms ahead, applied with `lead_nanos` (late when negative).
    fn sent_and_answered(arrivals: &mut Arrivals, seq: u64, lead_nanos: i64) {
        arrivals.sent(seq, 60_000_000);
        let status = if lead_nanos < 0 {
            v1::CommandStatus::Late
        } else {
            v1::CommandStatus::Fresh
        };
        arrivals.answered(&answer(seq, status, lead_nanos));
    }

    #[test]
    fn commands_go_out_as_far_ahead_as_the_authoritys_answers_say() {
        let mut arrivals = Arrivals::default();
        let s = wan();
        assert_eq!(s.learned(&arrivals).ahead_nanos(), 55_000_000, "the prior");
        // Sent 55 ms ahead; the clock offset is 9 ms wrong, so each arrives 45..=54 ms after it
        // was sent by the estimated clock: 10..=1 ms before its slot.
        for seq in 1..=(MIN_ARRIVALS as u64 - 1) {
            arrivals.sent(seq, 55_000_000);
            let took = 45_000_000 + (seq as i64 % 10) * 1_000_000;
            arrivals.answered(&answer(seq, v1::CommandStatus::Fresh, 55_000_000 - took));
        }
        assert_eq!(arrivals.ahead_nanos(), None, "too few answers yet");
        arrivals.sent(1000, 55_000_000);
        arrivals.answered(&answer(1000, v1::CommandStatus::Fresh, 10_000_000));
        // The 99.8 % of the send-to-arrival times (54 ms) plus the spare.
        assert_eq!(arrivals.ahead_nanos(), Some(57_000_000));
        assert_eq!(s.learned(&arrivals).ahead_nanos(), 57_000_000);
    }

    #[test]
    fn one_stalled_arrival_does_not_move_the_schedule_and_non_answers_are_ignored() {
        let mut arrivals = Arrivals::default();
        for seq in 1..=ARRIVAL_WINDOW as u64 {
            // One command held up 200 ms (late, applied a tick after its slot).
            let lead = if seq == 7 { -140_000_000 } else { 15_000_000 };
            sent_and_answered(&mut arrivals, seq, lead);
        }
        assert_eq!(arrivals.ahead_nanos(), Some(48_000_000));
        let before = arrivals.ahead_nanos();
        // Not ours, not applied now, or no arrival known (lockstep): nothing learned.
        arrivals.answered(&answer(99_999, v1::CommandStatus::Fresh, 1));
        arrivals.sent(600, 60_000_000);
        arrivals.answered(&answer(600, v1::CommandStatus::Held, -90_000_000));
        arrivals.answered(&answer(600, v1::CommandStatus::Fresh, 0));
        assert_eq!(arrivals.ahead_nanos(), before);
        // A learned value stays within the least margin and one way plus the most margin.
        let s = Schedule {
            learned_ahead_nanos: Some(500_000_000),
            ..wan()
        };
        assert_eq!(s.ahead_nanos(), 40_000_000 + MAX_MARGIN_NANOS);
        let s = Schedule {
            learned_ahead_nanos: Some(1),
            ..wan()
        };
        assert_eq!(s.ahead_nanos(), MIN_MARGIN_NANOS);
    }

    #[test]
    fn a_stall_of_consecutive_late_arrivals_counts_once() {
        let mut arrivals = Arrivals::default();
        // One stall (five commands in a row 20..100 ms late) between on-time ones.
        let stall = [20, 40, 60, 80, 100].map(|late_ms: i64| -late_ms * 1_000_000);
        let leads = std::iter::repeat_n(15_000_000, ARRIVAL_WINDOW)
            .chain(stall)
            .chain([15_000_000]);
        for (seq, lead) in (1..).zip(leads) {
            sent_and_answered(&mut arrivals, seq, lead);
        }
        // One sample of 160 ms among 500: the 99.8 % is the next one down (45 ms).
        assert_eq!(
            arrivals.ahead_nanos(),
            Some(45_000_000 + ARRIVAL_SPARE_NANOS)
        );
    }

    #[test]
    fn commands_never_applied_count_as_late_arrivals() {
        let mut arrivals = Arrivals::default();
        // Every 50th command is never answered (dropped as stale behind the next one): 2 %
        // of the arrivals are slower than the 60 ms they went with, while the answered ones
        // all took 45 ms.
        for seq in 1..=ARRIVAL_WINDOW as u64 {
            if seq % 50 == 25 {
                arrivals.sent(seq, 60_000_000);
            } else {
                sent_and_answered(&mut arrivals, seq, 15_000_000);
            }
        }
        // Without them the 99.8 % would be 45 ms; with them it is at least the 60 ms they
        // took at the least.
        assert_eq!(
            arrivals.ahead_nanos(),
            Some(60_000_000 + ARRIVAL_SPARE_NANOS)
        );
        assert!(
            arrivals.sent.is_empty(),
            "missed commands are forgotten once counted"
        );
    }

    #[test]
    fn before_the_window_is_full_one_slow_arrival_does_not_set_the_schedule() {
        let mut arrivals = Arrivals::default();
        for seq in 1..=MIN_ARRIVALS as u64 {
            let lead = if seq == 3 { -50_000_000 } else { 15_000_000 };
            sent_and_answered(&mut arrivals, seq, lead);
        }
        assert_eq!(
            arrivals.ahead_nanos(),
            Some(45_000_000 + ARRIVAL_SPARE_NANOS)
        );
    }

    #[test]
    fn a_learned_schedule_nearer_than_the_one_way_delay_skips_no_target_sent_on_time() {
        let mut p = Pacer::default();
        // The answers say 42 ms ahead is enough, less than the clock's 40 ms one way + 15.
        let s = Schedule {
            one_way_nanos: 45_000_000,
            learned_ahead_nanos: Some(42_000_000),
            ..wan()
        };
        p.heard(&tick(0, v1::TickMode::Realtime));
        p.due(SLOT0 + 3_000_000 + 45_000_000, &s);
        for _ in 0..10 {
            // Each timer fires a little late.
            let at = p.next_send_at(&s).unwrap() + 1_000_000;
            assert_eq!(p.due(at, &s).map(|(_, skipped)| skipped), Some(0));
        }
    }
}
