//! Commands on their way into the world: validation, alignment to ticks, the watchdog.
//!
//! Every command is checked before it is buffered: decodable, addressed to the robot of its key,
//! from the device and token of the robot's claim, finite and complete, newer than the last one.
//! Anything else is rejected and counted by reason. Accepted commands wait in a per-robot buffer
//! keyed by target tick. When the authority steps from tick `n-1` to `n` it [`Inbox::select`]s, per
//! robot: the command aimed at `n` (fresh), else the newest one whose tick passed while it travelled
//! (late), else the previous command is held. A robot without a fresh command for longer than the
//! stale limit goes into safe hold; it leaves it only on an enabled command with a sequence number
//! newer than any seen before the hold, so nothing from before a gap is ever applied.
//!
//! Sequence numbers belong to the claim, not to the robot: a new claim (another device, or the
//! same one rejoining) starts a new window, so a `seq = u64::MAX` of one claim does not lock the
//! robot for the next, and commands buffered for the previous claim are dropped with it.
//!
//! Gateways may send each command twice, on two lanes (`mate_mesh::Lane`), so commands can
//! arrive out of order and in copies. Sequence numbers go through an anti-replay window (the one
//! of IPsec, RFC 4303 §3.4.3): a number above the highest accepted, or within the window below it
//! and not seen yet, is new; a number seen already is a duplicate (counted, not applied again,
//! not a rejection); one below the window is refused as a replay.

use crate::claims::{ClaimToken, Claims};
use mate_proto::domain::{BodyCommand, RobotCommand};
use mate_proto::v1;
use std::collections::BTreeMap;

/// How far ahead of the current tick a command may aim (ticks); beyond is refused.
pub const MAX_LEAD_TICKS: u64 = 250;

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Rejection {
    /// Not a decodable `mate.v1.Command`.
    Malformed,
    /// The payload names another robot than its key, or the key is not a robot's.
    KeyMismatch,
    /// The robot index is outside the scene.
    UnknownRobot,
    /// Nobody claimed the robot.
    NotClaimed,
    /// The device id is not the claim's.
    WrongDevice,
    /// The claim token is not the current one (an old connection).
    WrongToken,
    /// Missing field, wrong length, NaN or infinity.
    Invalid,
    /// The sequence number is not newer than the last accepted (duplicate or replay).
    Replayed,
    /// The target tick is too far in the future.
    TooFarAhead,
}

impl Rejection {
    /// Stable label for logs and manifests.
    pub fn label(self) -> &'static str {
        match self {
            Rejection::Malformed => "malformed",
            Rejection::KeyMismatch => "key_mismatch",
            Rejection::UnknownRobot => "unknown_robot",
            Rejection::NotClaimed => "not_claimed",
            Rejection::WrongDevice => "wrong_device",
            Rejection::WrongToken => "wrong_token",
            Rejection::Invalid => "invalid",
            Rejection::Replayed => "replayed",
            Rejection::TooFarAhead => "too_far_ahead",
        }
    }
}

/// What [`Inbox::offer`] did with a valid command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offered {
    /// Buffered for its tick.
    Accepted,
    /// A copy of one accepted already (the second lane's): dropped, counted.
    Duplicate,
}

/// What [`Inbox::select`] decided for one robot and one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// How the command was obtained.
    pub status: v1::CommandStatus,
    /// The command to apply, when there is a new one.
    pub command: Option<BodyCommand>,
    /// Seq of the command in force (0 = none yet).
    pub seq: u64,
    /// Sent time (authority clock) of the command applied now, if any.
    pub sent_authority_nanos: Option<i128>,
    /// Of the command applied now: its target tick and when it arrived (authority clock, ns).
    pub arrival: Option<(u64, i64)>,
    /// `Some(true)` when the robot enters safe hold at this tick, `Some(false)` when it leaves it.
    pub hold_change: Option<bool>,
}

/// The copy of an accepted command the authority keeps in its history (which the recorder writes
/// into repaired files): re-encoded from the validated domain value, so that unknown-field
/// padding and the claim token are not kept. `None` when `wire` does not validate.
pub fn history_copy(wire: &v1::Command) -> Option<v1::Command> {
    mate_proto::domain::recorded_command(wire)
}

/// How far below the highest accepted sequence number a command may still arrive (commands).
pub const SEQ_WINDOW: u64 = 64;

/// The sequence numbers accepted recently: the highest, and which of the [`SEQ_WINDOW`] below it.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct SeqWindow {
    /// The highest accepted (0: none yet).
    highest: u64,
    /// Bit `k` set: `highest - 1 - k` was accepted.
    below: u64,
}

/// What [`SeqWindow::check`] makes of a sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SeqCheck {
    New,
    Duplicate,
    TooOld,
}

impl SeqWindow {
    fn check(&self, seq: u64) -> SeqCheck {
        if seq > self.highest {
            return SeqCheck::New;
        }
        if seq == self.highest {
            return SeqCheck::Duplicate;
        }
        let back = self.highest - seq;
        if back > SEQ_WINDOW {
            SeqCheck::TooOld
        } else if self.below & (1 << (back - 1)) != 0 {
            SeqCheck::Duplicate
        } else {
            SeqCheck::New
        }
    }

    /// Marks `seq` accepted (after [`SeqWindow::check`] said it is new).
    fn accept(&mut self, seq: u64) {
        if seq > self.highest {
            let shift = seq - self.highest;
            let had_highest = self.highest != 0;
            self.below = self.below.checked_shl(shift as u32).unwrap_or(0);
            if had_highest && shift <= SEQ_WINDOW {
                self.below |= 1 << (shift - 1);
            }
            self.highest = seq;
        } else if seq < self.highest {
            self.below |= 1 << (self.highest - seq - 1);
        }
    }
}

#[derive(Debug, Default)]
struct RobotInbox {
    /// The claim whose commands `seqs` and `pending` hold.
    claim: Option<ClaimToken>,
    pending: BTreeMap<u64, RobotCommand>,
    seqs: SeqWindow,
    applied_seq: u64,
    last_fresh_tick: u64,
    safe_hold: bool,
    hold_seq: u64,
    stats: Counters,
}

/// Per-robot counters of one episode.
#[derive(Debug, Default, Clone)]
pub struct Counters {
    /// Commands applied (fresh or late).
    pub applied: u64,
    /// Commands that arrived after their tick.
    pub late: u64,
    /// Late commands never applied.
    pub stale_dropped: u64,
    /// Commands rejected, attributed to this robot.
    pub rejected: u64,
    /// Second copies of accepted commands (sent on two lanes), dropped.
    pub duplicates: u64,
    /// Ticks in safe hold.
    pub safe_hold_ticks: u64,
    /// Ticks holding the previous command.
    pub held_ticks: u64,
    /// Ages of applied commands (ns).
    pub ages_nanos: Vec<i64>,
}

impl Counters {
    /// The wire form, with age percentiles.
    pub fn to_wire(&self) -> v1::CommandStats {
        let mut ages = self.ages_nanos.clone();
        ages.sort_unstable();
        let pct = |p: f64| -> i64 {
            if ages.is_empty() {
                0
            } else {
                ages[((ages.len() - 1) as f64 * p).round() as usize]
            }
        };
        v1::CommandStats {
            applied: self.applied,
            late: self.late,
            stale_dropped: self.stale_dropped,
            rejected: self.rejected,
            duplicates: self.duplicates,
            safe_hold_ticks: self.safe_hold_ticks,
            held_ticks: self.held_ticks,
            age_p50_nanos: pct(0.5),
            age_p99_nanos: pct(0.99),
            age_max_nanos: ages.last().copied().unwrap_or(0),
        }
    }
}

/// The command buffers of every robot of the world.
#[derive(Debug)]
pub struct Inbox {
    robots: Vec<RobotInbox>,
    rejected: BTreeMap<Rejection, u64>,
    stale_limit_ticks: u64,
}

impl Inbox {
    /// Buffers for `robots` robots; a robot without a fresh command for more than
    /// `stale_limit_ticks` ticks goes into safe hold.
    pub fn new(robots: usize, stale_limit_ticks: u64) -> Self {
        Self {
            robots: (0..robots).map(|_| RobotInbox::default()).collect(),
            rejected: BTreeMap::new(),
            stale_limit_ticks: stale_limit_ticks.max(1),
        }
    }

    /// Starts an episode at tick 0: counters and buffers are cleared, every robot gets a full
    /// stale limit of grace, and nothing buffered before the start is applied. Sequence numbers are
    /// kept so that replays of earlier commands stay refused.
    pub fn start_episode(&mut self) {
        for r in &mut self.robots {
            r.pending.clear();
            r.last_fresh_tick = 0;
            r.safe_hold = false;
            r.hold_seq = r.seqs.highest;
            r.applied_seq = 0;
            r.stats = Counters::default();
        }
        self.rejected.clear();
    }

    fn reject(&mut self, robot: Option<u32>, why: Rejection) -> Rejection {
        *self.rejected.entry(why).or_default() += 1;
        if let Some(r) = robot.and_then(|r| self.robots.get_mut(r as usize)) {
            r.stats.rejected += 1;
        }
        why
    }

    /// Checks one command put on robot `key_robot`'s key and buffers it. `decoded` is the codec's
    /// result; `next_tick` is the tick the world will step to next.
    pub fn offer(
        &mut self,
        key_robot: Option<u32>,
        decoded: Option<&v1::Command>,
        claims: &Claims,
        next_tick: u64,
    ) -> Result<Offered, Rejection> {
        self.offer_at(key_robot, decoded, claims, next_tick, 0)
    }

    /// [`Inbox::offer`] of a command that arrived at `arrived_nanos` (authority wall clock): the
    /// selection of it reports its arrival, from which the authority tells its gateway how early
    /// it came.
    pub fn offer_at(
        &mut self,
        key_robot: Option<u32>,
        decoded: Option<&v1::Command>,
        claims: &Claims,
        next_tick: u64,
        arrived_nanos: i64,
    ) -> Result<Offered, Rejection> {
        let Some(wire) = decoded else {
            return Err(self.reject(key_robot, Rejection::Malformed));
        };
        let Some(robot) = key_robot.filter(|r| *r == wire.robot_index) else {
            return Err(self.reject(None, Rejection::KeyMismatch));
        };
        if robot as usize >= self.robots.len() {
            return Err(self.reject(None, Rejection::UnknownRobot));
        }
        let Some(claim) = claims.get(robot) else {
            return Err(self.reject(Some(robot), Rejection::NotClaimed));
        };
        if claim.device_id != wire.device_id {
            return Err(self.reject(Some(robot), Rejection::WrongDevice));
        }
        if !claim.token.matches(&wire.claim_token_v2) {
            return Err(self.reject(Some(robot), Rejection::WrongToken));
        }
        let Ok(mut command) = RobotCommand::try_from(wire) else {
            return Err(self.reject(Some(robot), Rejection::Invalid));
        };
        command.arrived_authority_nanos = arrived_nanos;
        self.bind(robot, Some(claim.token));
        match self.robots[robot as usize].seqs.check(command.seq) {
            SeqCheck::New => {}
            SeqCheck::Duplicate => {
                self.robots[robot as usize].stats.duplicates += 1;
                return Ok(Offered::Duplicate);
            }
            SeqCheck::TooOld => return Err(self.reject(Some(robot), Rejection::Replayed)),
        }
        if command.target_tick > next_tick.saturating_add(MAX_LEAD_TICKS) {
            return Err(self.reject(Some(robot), Rejection::TooFarAhead));
        }
        let slot = &mut self.robots[robot as usize];
        slot.seqs.accept(command.seq);
        if command.target_tick < next_tick {
            slot.stats.late += 1;
        }
        // Of two commands for the same tick the newer (higher seq) applies, the other never does:
        // with two lanes the older may be the one that arrives second.
        match slot.pending.entry(command.target_tick) {
            std::collections::btree_map::Entry::Vacant(v) => {
                v.insert(command);
            }
            std::collections::btree_map::Entry::Occupied(mut o) => {
                if o.get().seq < command.seq {
                    o.insert(command);
                }
                slot.stats.stale_dropped += 1;
            }
        }
        Ok(Offered::Accepted)
    }

    /// Ties robot `robot`'s buffers to its current claim (`None`: unclaimed). When the claim is
    /// another than the one they hold, the previous claim's sequence numbers and buffered
    /// commands are dropped: every number of the new claim is newer than any hold.
    pub fn bind(&mut self, robot: u32, claim: Option<ClaimToken>) {
        let Some(slot) = self.robots.get_mut(robot as usize) else {
            return;
        };
        if slot.claim != claim {
            slot.claim = claim;
            slot.seqs = SeqWindow::default();
            slot.pending.clear();
            slot.hold_seq = 0;
        }
    }

    /// Whether robot `robot` has its command for `tick` or need not be waited for (in safe hold).
    pub fn ready_for(&self, robot: u32, tick: u64) -> bool {
        self.robots
            .get(robot as usize)
            .is_none_or(|r| r.safe_hold || r.pending.keys().any(|t| *t >= tick))
    }

    /// Decides robot `robot`'s command for the step to `tick` (see the module documentation).
    pub fn select(&mut self, robot: u32, tick: u64, claimed: bool) -> Selection {
        let stale_limit = self.stale_limit_ticks;
        let Some(slot) = self.robots.get_mut(robot as usize) else {
            return Selection {
                status: v1::CommandStatus::SafeHold,
                command: None,
                seq: 0,
                sent_authority_nanos: None,
                arrival: None,
                hold_change: None,
            };
        };
        // Commands whose tick has passed: the newest may still apply (late), the rest never will.
        let mut late: Option<RobotCommand> = None;
        while let Some(entry) = slot.pending.first_entry() {
            if *entry.key() >= tick {
                break;
            }
            if late.replace(entry.remove()).is_some() {
                slot.stats.stale_dropped += 1;
            }
        }
        let (candidate, status) = match slot.pending.remove(&tick) {
            Some(cmd) => {
                if late.take().is_some() {
                    slot.stats.stale_dropped += 1;
                }
                (Some(cmd), v1::CommandStatus::Fresh)
            }
            None => (late.take(), v1::CommandStatus::Late),
        };
        let mut hold_change = None;
        if !claimed {
            slot.stats.safe_hold_ticks += 1;
            return Selection {
                status: v1::CommandStatus::SafeHold,
                command: None,
                seq: slot.applied_seq,
                sent_authority_nanos: None,
                arrival: None,
                hold_change,
            };
        }
        if slot.safe_hold {
            match candidate {
                // Only a fresh command releases the hold: one aimed at a tick that passed while the
                // operator was cut off answers a world that no longer exists.
                Some(cmd)
                    if cmd.enable
                        && cmd.seq > slot.hold_seq
                        && status == v1::CommandStatus::Fresh =>
                {
                    slot.safe_hold = false;
                    hold_change = Some(false);
                    return Self::accept(slot, cmd, status, tick, hold_change);
                }
                Some(_) => slot.stats.stale_dropped += 1,
                None => {}
            }
            slot.stats.safe_hold_ticks += 1;
            return Selection {
                status: v1::CommandStatus::SafeHold,
                command: None,
                seq: slot.applied_seq,
                sent_authority_nanos: None,
                arrival: None,
                hold_change,
            };
        }
        match candidate {
            Some(cmd) if cmd.enable => Self::accept(slot, cmd, status, tick, hold_change),
            other => {
                // No usable command: disabled by the operator, or nothing new.
                let disabled = other.is_some();
                if disabled || tick.saturating_sub(slot.last_fresh_tick) > stale_limit {
                    slot.safe_hold = true;
                    slot.hold_seq = slot.seqs.highest;
                    slot.pending.clear();
                    slot.stats.safe_hold_ticks += 1;
                    return Selection {
                        status: v1::CommandStatus::SafeHold,
                        command: None,
                        seq: slot.applied_seq,
                        sent_authority_nanos: None,
                        arrival: None,
                        hold_change: Some(true),
                    };
                }
                slot.stats.held_ticks += 1;
                Selection {
                    status: v1::CommandStatus::Held,
                    command: None,
                    seq: slot.applied_seq,
                    sent_authority_nanos: None,
                    arrival: None,
                    hold_change,
                }
            }
        }
    }

    fn accept(
        slot: &mut RobotInbox,
        cmd: RobotCommand,
        status: v1::CommandStatus,
        tick: u64,
        hold_change: Option<bool>,
    ) -> Selection {
        slot.stats.applied += 1;
        slot.last_fresh_tick = tick;
        slot.applied_seq = cmd.seq;
        Selection {
            status,
            seq: cmd.seq,
            sent_authority_nanos: Some(cmd.sent_authority_nanos),
            arrival: Some((cmd.target_tick, cmd.arrived_authority_nanos)),
            command: Some(cmd.body),
            hold_change,
        }
    }

    /// Records the age of the command applied to `robot`.
    pub fn record_age(&mut self, robot: u32, age_nanos: i64) {
        if let Some(r) = self.robots.get_mut(robot as usize) {
            r.stats.ages_nanos.push(age_nanos);
        }
    }

    /// Per-robot counters.
    pub fn counters(&self, robot: u32) -> Option<&Counters> {
        self.robots.get(robot as usize).map(|r| &r.stats)
    }

    /// Rejections by reason since the episode started.
    pub fn rejections(&self) -> &BTreeMap<Rejection, u64> {
        &self.rejected
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::time::Instant;

    type Token = [u8; 16];

    fn setup() -> (Inbox, Claims, Token) {
        let mut claims = Claims::new();
        let token = claims
            .claim(Ok(()), 0, 2, "dev0", "op", &[], Instant::now())
            .unwrap()
            .bytes();
        let mut inbox = Inbox::new(2, 12);
        inbox.start_episode();
        (inbox, claims, token)
    }

    fn cmd(seq: u64, target: u64, token: Token) -> v1::Command {
        v1::Command {
            robot_index: 0,
            device_id: "dev0".into(),
            seq,
            target_tick: target,
            enable: true,
            claim_token_v2: token.to_vec(),
            body: Some(v1::WholeBodyCommand::from(&BodyCommand::default())),
            ..Default::default()
        }
    }

    #[test]
    fn the_seq_window_takes_reordered_numbers_once_and_refuses_what_fell_out() {
        let mut w = SeqWindow::default();
        assert_eq!(w.check(10), SeqCheck::New);
        w.accept(10);
        assert_eq!(w.check(10), SeqCheck::Duplicate);
        // 12 overtakes 11 (another lane): both are new, each once.
        assert_eq!(w.check(12), SeqCheck::New);
        w.accept(12);
        assert_eq!(w.check(11), SeqCheck::New);
        w.accept(11);
        for seq in [10, 11, 12] {
            assert_eq!(w.check(seq), SeqCheck::Duplicate, "{seq}");
        }
        // The window slides: 64 below the highest is the last number that may still arrive.
        w.accept(12 + SEQ_WINDOW);
        assert_eq!(w.check(12), SeqCheck::Duplicate);
        assert_eq!(w.check(11), SeqCheck::TooOld);
        assert_eq!(w.check(13), SeqCheck::New);
        // A jump beyond the window forgets everything below it.
        w.accept(1_000);
        assert_eq!(w.check(999), SeqCheck::New);
        assert_eq!(w.check(1_000 - SEQ_WINDOW - 1), SeqCheck::TooOld);
    }

    #[test]
    fn two_lanes_apply_each_command_once_whichever_copy_arrives_first() {
        let (mut inbox, claims, token) = setup();
        // Lane A delivers 1, 2, 3; lane B's copies of 1 and 2 come late, its 3 before A's.
        for (seq, target) in [(1, 1), (1, 1), (2, 2), (3, 3), (2, 2), (3, 3)] {
            inbox
                .offer(Some(0), Some(&cmd(seq, target, token)), &claims, 1)
                .unwrap();
        }
        for tick in 1..=3 {
            let s = inbox.select(0, tick, true);
            assert_eq!(
                (s.status, s.seq),
                (v1::CommandStatus::Fresh, tick),
                "{tick}"
            );
        }
        let c = inbox.counters(0).unwrap();
        assert_eq!((c.applied, c.duplicates, c.rejected), (3, 3, 0));
        // An older command for a tick that a newer one holds already never replaces it.
        inbox
            .offer(Some(0), Some(&cmd(9, 7, token)), &claims, 4)
            .unwrap();
        inbox
            .offer(Some(0), Some(&cmd(8, 7, token)), &claims, 4)
            .unwrap();
        let s = inbox.select(0, 7, true);
        assert_eq!((s.status, s.seq), (v1::CommandStatus::Fresh, 9));
    }

    #[test]
    fn the_first_copys_arrival_is_reported_with_the_command_it_belongs_to() {
        let (mut inbox, claims, token) = setup();
        for (seq, target, at) in [(1, 1, 100), (1, 1, 150), (2, 2, 180)] {
            inbox
                .offer_at(Some(0), Some(&cmd(seq, target, token)), &claims, 1, at)
                .unwrap();
        }
        assert_eq!(inbox.select(0, 1, true).arrival, Some((1, 100)));
        // Applied late at tick 3: still its own target and arrival.
        assert_eq!(inbox.select(0, 3, true).arrival, Some((2, 180)));
        assert_eq!(inbox.select(0, 4, true).arrival, None, "nothing new");
    }

    #[test]
    fn hostile_commands_are_rejected_by_reason() {
        let (mut inbox, claims, token) = setup();
        assert_eq!(
            inbox.offer(Some(0), None, &claims, 1),
            Err(Rejection::Malformed)
        );
        assert_eq!(
            inbox.offer(Some(1), Some(&cmd(1, 1, token)), &claims, 1),
            Err(Rejection::KeyMismatch)
        );
        let mut other = cmd(1, 1, token);
        other.robot_index = 7;
        assert_eq!(
            inbox.offer(Some(7), Some(&other), &claims, 1),
            Err(Rejection::UnknownRobot)
        );
        let mut wrong_dev = cmd(1, 1, token);
        wrong_dev.device_id = "evil".into();
        assert_eq!(
            inbox.offer(Some(0), Some(&wrong_dev), &claims, 1),
            Err(Rejection::WrongDevice)
        );
        let mut forged = token;
        forged[15] ^= 2;
        assert_eq!(
            inbox.offer(Some(0), Some(&cmd(1, 1, forged)), &claims, 1),
            Err(Rejection::WrongToken)
        );
        // The token's first 8 bytes, in the field every command carried before, are not a
        // token any more (the old authority compared only those).
        let mut legacy = cmd(1, 1, token);
        legacy.claim_token_v2.clear();
        legacy.claim_token = claims.get(0).unwrap().token.legacy();
        assert_eq!(
            inbox.offer(Some(0), Some(&legacy), &claims, 1),
            Err(Rejection::WrongToken)
        );
        let mut half = cmd(1, 1, token);
        half.claim_token_v2.truncate(8);
        assert_eq!(
            inbox.offer(Some(0), Some(&half), &claims, 1),
            Err(Rejection::WrongToken)
        );
        let mut nan = cmd(1, 1, token);
        nan.body.as_mut().unwrap().body_joint_target_rad[4] = f64::NAN;
        assert_eq!(
            inbox.offer(Some(0), Some(&nan), &claims, 1),
            Err(Rejection::Invalid)
        );
        inbox
            .offer(Some(0), Some(&cmd(500, 1, token)), &claims, 1)
            .unwrap();
        // A number seen already is a copy, not applied again; one below the window is a replay.
        assert_eq!(
            inbox.offer(Some(0), Some(&cmd(500, 2, token)), &claims, 1),
            Ok(Offered::Duplicate)
        );
        assert_eq!(
            inbox.offer(
                Some(0),
                Some(&cmd(500 - SEQ_WINDOW - 1, 2, token)),
                &claims,
                1
            ),
            Err(Rejection::Replayed)
        );
        assert_eq!(
            inbox.offer(Some(0), Some(&cmd(501, 10_000, token)), &claims, 1),
            Err(Rejection::TooFarAhead)
        );
        let mut unclaimed = cmd(1, 1, token);
        unclaimed.robot_index = 1;
        assert_eq!(
            inbox.offer(Some(1), Some(&unclaimed), &claims, 1),
            Err(Rejection::NotClaimed)
        );
        assert_eq!(inbox.rejections().values().sum::<u64>(), 11);
        assert_eq!(inbox.counters(0).unwrap().rejected, 8);
    }

    #[test]
    fn fresh_then_held_then_late() {
        let (mut inbox, claims, token) = setup();
        inbox
            .offer(Some(0), Some(&cmd(1, 1, token)), &claims, 1)
            .unwrap();
        assert!(inbox.ready_for(0, 1));
        assert_eq!(inbox.select(0, 1, true).status, v1::CommandStatus::Fresh);
        assert!(!inbox.ready_for(0, 2));
        assert_eq!(inbox.select(0, 2, true).status, v1::CommandStatus::Held);
        // The command for tick 3 arrives while the world is already stepping to 4.
        inbox
            .offer(Some(0), Some(&cmd(2, 3, token)), &claims, 4)
            .unwrap();
        let s = inbox.select(0, 4, true);
        assert_eq!((s.status, s.seq), (v1::CommandStatus::Late, 2));
        let c = inbox.counters(0).unwrap();
        assert_eq!((c.applied, c.late, c.held_ticks), (2, 1, 1));
    }

    #[test]
    fn watchdog_holds_and_only_a_newer_enabled_command_releases() {
        let (mut inbox, claims, token) = setup();
        inbox
            .offer(Some(0), Some(&cmd(1, 1, token)), &claims, 1)
            .unwrap();
        inbox.select(0, 1, true);
        for t in 2..=13 {
            assert_eq!(
                inbox.select(0, t, true).status,
                v1::CommandStatus::Held,
                "tick {t}"
            );
        }
        let s = inbox.select(0, 14, true);
        assert_eq!(
            (s.status, s.hold_change),
            (v1::CommandStatus::SafeHold, Some(true))
        );
        // A disabled command does not release the hold.
        let mut disabled = cmd(2, 15, token);
        disabled.enable = false;
        inbox.offer(Some(0), Some(&disabled), &claims, 15).unwrap();
        assert_eq!(
            inbox.select(0, 15, true).status,
            v1::CommandStatus::SafeHold
        );
        inbox
            .offer(Some(0), Some(&cmd(3, 16, token)), &claims, 16)
            .unwrap();
        let s = inbox.select(0, 16, true);
        assert_eq!(
            (s.status, s.hold_change),
            (v1::CommandStatus::Fresh, Some(false))
        );
    }

    #[test]
    fn a_late_backlog_after_a_freeze_does_not_release_the_hold() {
        let (mut inbox, claims, token) = setup();
        inbox
            .offer(Some(0), Some(&cmd(1, 1, token)), &claims, 1)
            .unwrap();
        inbox.select(0, 1, true);
        for t in 2..=14 {
            inbox.select(0, t, true);
        }
        // The gateway wakes up and answers the ticks it slept through, all aimed in the past.
        for (seq, target) in [(2, 3), (3, 8), (4, 14)] {
            inbox
                .offer(Some(0), Some(&cmd(seq, target, token)), &claims, 20)
                .unwrap();
        }
        assert_eq!(
            inbox.select(0, 20, true).status,
            v1::CommandStatus::SafeHold
        );
        inbox
            .offer(Some(0), Some(&cmd(5, 21, token)), &claims, 21)
            .unwrap();
        let s = inbox.select(0, 21, true);
        assert_eq!(
            (s.status, s.seq, s.hold_change),
            (v1::CommandStatus::Fresh, 5, Some(false))
        );
    }

    #[test]
    fn commands_buffered_before_a_hold_never_apply() {
        let (mut inbox, claims, token) = setup();
        inbox
            .offer(Some(0), Some(&cmd(1, 1, token)), &claims, 1)
            .unwrap();
        inbox.select(0, 1, true);
        // A command aimed far ahead is buffered, then the stream stops.
        inbox
            .offer(Some(0), Some(&cmd(2, 40, token)), &claims, 2)
            .unwrap();
        let mut entered = false;
        for t in 2..40 {
            entered |= inbox.select(0, t, true).hold_change == Some(true);
        }
        assert!(entered);
        assert_eq!(
            inbox.select(0, 40, true).status,
            v1::CommandStatus::SafeHold
        );
    }

    /// The sequence window belongs to the claim: a hostile or broken gateway that sends
    /// `seq = u64::MAX` must not lock the robot for the device that claims it next.
    #[test]
    fn a_seq_of_u64_max_does_not_lock_the_robot_for_the_next_claim() {
        let (mut inbox, mut claims, token) = setup();
        inbox
            .offer(Some(0), Some(&cmd(u64::MAX, 1, token)), &claims, 1)
            .unwrap();
        assert!(claims.leave(0, "dev0", &token));
        let next = claims
            .claim(Ok(()), 0, 2, "dev0", "op", &[], Instant::now())
            .unwrap()
            .bytes();
        assert_eq!(
            inbox.offer(Some(0), Some(&cmd(1, 2, next)), &claims, 1),
            Ok(Offered::Accepted)
        );
    }

    /// Found by the `command` fuzz target: the lead bound was `next_tick + MAX_LEAD_TICKS`,
    /// which overflowed (a panic with overflow checks) once the tick neared `u64::MAX`.
    #[test]
    fn the_lead_bound_does_not_overflow_at_the_end_of_time() {
        let (mut inbox, claims, token) = setup();
        assert_eq!(
            inbox.offer(
                Some(0),
                Some(&cmd(1, u64::MAX, token)),
                &claims,
                u64::MAX - 1
            ),
            Ok(Offered::Accepted)
        );
    }

    #[test]
    fn unclaimed_robots_are_held_and_not_waited_for() {
        let (mut inbox, _claims, _token) = setup();
        assert_eq!(
            inbox.select(1, 1, false).status,
            v1::CommandStatus::SafeHold
        );
        assert!(!inbox.ready_for(0, 1));
    }
}
