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
//! A command may carry a state to impose (kinematic replay, `Command.imposed_state`): it is
//! validated with the rest of the command (a bad one rejects the whole command as invalid) and
//! selected with it, but only a command applied fresh brings its state ([`Selection::imposed`]).
//!
//! Gateways may send each command twice, on two lanes (`mate_mesh::Lane`), so commands can
//! arrive out of order and in copies. Sequence numbers go through an anti-replay window (the one
//! of IPsec, RFC 4303 §3.4.3): a number above the highest accepted, or within the window below it
//! and not seen yet, is new; a number seen already is a duplicate (counted, not applied again,
//! not a rejection); one below the window is refused as a replay.

use crate::claims::{ClaimToken, Claims};
use mate_proto::domain::{BodyCommand, KinematicState, RobotCommand};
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
    /// The state to impose after stepping to this tick (kinematic replay): the applied command's,
    /// only when it is applied fresh. A late command's state belongs to a tick that has passed,
    /// and putting the robot back there would jerk it; its body is applied as any late command's.
    pub imposed: Option<KinematicState>,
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
                imposed: None,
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
                imposed: None,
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
                imposed: None,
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
                        imposed: None,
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
                    imposed: None,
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
            imposed: cmd.imposed.filter(|_| status == v1::CommandStatus::Fresh),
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
mod tests;
