//! Tests of the inbox: queues, fairness, lateness, claims and tokens.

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

fn with_state(mut wire: v1::Command, base_x_m: f64) -> v1::Command {
    let state = KinematicState {
        base_position_m: [base_x_m, 0.0, 0.75],
        base_orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        base_linear_velocity_mps: [0.0; 3],
        base_angular_velocity_radps: [0.0; 3],
        body_position_rad: [0.0; mate_proto::BODY_JOINTS],
        body_velocity_radps: [0.0; mate_proto::BODY_JOINTS],
        hand_position_rad: [0.0; mate_proto::HAND_JOINTS],
    };
    wire.imposed_state = Some(v1::KinematicState::from(&state));
    wire
}

#[test]
fn an_imposed_state_comes_with_its_command_only_when_fresh_and_a_bad_one_is_refused() {
    let (mut inbox, claims, token) = setup();
    inbox
        .offer(
            Some(0),
            Some(&with_state(cmd(1, 1, token), 1.5)),
            &claims,
            1,
        )
        .unwrap();
    let s = inbox.select(0, 1, true);
    assert_eq!(s.status, v1::CommandStatus::Fresh);
    assert_eq!(s.imposed.map(|i| i.base_position_m[0]), Some(1.5));
    // Held: nothing new, nothing imposed.
    assert_eq!(inbox.select(0, 2, true).imposed, None);
    // Late: the body applies, the state of the passed tick does not.
    inbox
        .offer(
            Some(0),
            Some(&with_state(cmd(2, 3, token), 2.0)),
            &claims,
            4,
        )
        .unwrap();
    let s = inbox.select(0, 4, true);
    assert_eq!((s.status, s.imposed), (v1::CommandStatus::Late, None));
    assert!(s.command.is_some());
    // A state with a NaN, a short joint array or a zero quaternion rejects its whole command.
    let mut nan = with_state(cmd(3, 5, token), 0.0);
    nan.imposed_state.as_mut().unwrap().body_joint_position_rad[7] = f64::NAN;
    let mut short = with_state(cmd(4, 5, token), 0.0);
    short
        .imposed_state
        .as_mut()
        .unwrap()
        .hand_joint_position_rad
        .pop();
    let mut zero = with_state(cmd(5, 5, token), 0.0);
    zero.imposed_state.as_mut().unwrap().world_from_base =
        Some(mate_proto::domain::pose([0.0; 3], [0.0; 4]));
    for bad in [nan, short, zero] {
        assert_eq!(
            inbox.offer(Some(0), Some(&bad), &claims, 5),
            Err(Rejection::Invalid)
        );
    }
    assert_eq!(inbox.counters(0).unwrap().rejected, 3);
    assert_eq!(inbox.select(0, 5, true).imposed, None);
}
