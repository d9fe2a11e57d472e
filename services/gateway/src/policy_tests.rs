//! Tests of the policy source's answer checks (a real embedded Zenoh session; no authority).

use super::*;
use mate_mesh::MeshConfig;

fn standing() -> Vec<f32> {
    let model = mate_kinematics::RobotModel::builtin_g1().expect("g1");
    let cmd = BodyCommand {
        body_target_rad: model.default_body(),
        hand_target_rad: model.default_hands(),
        base_height_m: model.standing_base_height_m(),
        ..BodyCommand::default()
    };
    layout::action78(&cmd).iter().map(|&v| v as f32).collect()
}

fn limits() -> ActionLimits {
    ActionLimits::of(&mate_kinematics::RobotModel::builtin_g1().expect("g1"))
}

#[test]
fn the_zero_action_and_small_overshoots_pass_and_the_world_clamps_them() {
    let limits = limits();
    assert!(limits.check(&[0.0; ACTION_DIM]).is_ok());
    let mut step = standing();
    // 0.2 rad past the knee's upper limit: within the slack, clamped by the world.
    let knee = layout::MOTION_BODY_TARGET.start + 3;
    let upper = mate_kinematics::RobotModel::builtin_g1()
        .expect("g1")
        .body_upper_rad()[3];
    step[knee] = (upper + 0.2) as f32;
    assert!(limits.check(&step).is_ok());
}

#[test]
fn nan_and_far_out_of_range_values_are_refused() {
    let limits = limits();
    for (index, value, refusal) in [
        (0, f32::NAN, Refusal::NonFinite),
        (40, f32::INFINITY, Refusal::NonFinite),
        (0, 50.0, Refusal::OutOfRange),
        (layout::MOTION_BASE_HEIGHT, -1.0, Refusal::OutOfRange),
        (
            layout::MOTION_BODY_TARGET.start + 15,
            9.0,
            Refusal::OutOfRange,
        ),
        (
            layout::MOTION_BODY_VELOCITY.start + 15,
            1e4,
            Refusal::OutOfRange,
        ),
        (layout::ACTION_RIGHT_HAND.start, -7.0, Refusal::OutOfRange),
    ] {
        let mut step = standing();
        step[index] = value;
        assert_eq!(
            limits.check(&step).map(|_| ()),
            Err(refusal),
            "{index} = {value}"
        );
    }
}

async fn source(horizon: u32) -> (PolicySource, mate_mesh::Session) {
    let session = MeshConfig::embedded().open().await.expect("session");
    let keys = Keys::new("policy-test").expect("keys");
    let scene = v1::SceneDescription {
        task: "bottle-handoff".into(),
        ..v1::SceneDescription::default()
    };
    let config = PolicyConfig {
        timeout_secs: 0.2,
        execution_horizon: horizon,
        camera: None,
        reask_secs: 0.05,
    };
    let source = PolicySource::declare(
        &session,
        &keys,
        0,
        &scene,
        "receiver",
        config,
        Arc::default(),
    )
    .await
    .expect("policy source");
    (source, session)
}

fn answer(episode: &str, seq: u64, start_tick: u64, steps: u32) -> v1::PolicyAction {
    let mut action = Vec::new();
    for i in 0..steps {
        let mut step = standing();
        step[0] = 0.01 * i as f32;
        action.extend(step);
    }
    v1::PolicyAction {
        episode_id: episode.into(),
        robot_index: 0,
        observation_seq: seq,
        start_tick,
        steps,
        action,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_chunk_is_executed_up_to_the_horizon_from_the_next_tick_on() {
    let (mut s, session) = source(8).await;
    s.episode_id = "ep".into();
    s.sent = 1;
    // A 20-step chunk for ticks 5..25, read at tick 7: steps for 7..13 (horizon 8 from 5).
    assert_eq!(s.accept(&answer("ep", 0, 5, 20), 7), Ok(()));
    let ticks: Vec<u64> = s.plan.iter().map(|(t, _)| *t).collect();
    assert_eq!(ticks, (7..13).collect::<Vec<_>>());
    for t in 7..13 {
        let cmd = s.command(t, None);
        assert!(
            (cmd.base_vx_mps - 0.01 * (t - 5) as f64).abs() < 1e-6,
            "{t}"
        );
    }
    // Past the horizon the robot holds the last step until the next answer.
    let held = s.command(13, None);
    assert!((held.base_vx_mps - 0.07).abs() < 1e-6);
    assert_eq!(s.counters.held_ticks.load(Ordering::Relaxed), 1);
    assert_eq!(s.counters.steps_applied.load(Ordering::Relaxed), 6);
    let _ = session.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_answers_are_refused_whole_and_leave_the_plan_alone() {
    let (mut s, session) = source(8).await;
    s.episode_id = "ep".into();
    s.sent = 3;
    assert_eq!(s.accept(&answer("ep", 2, 10, 4), 10), Ok(()));
    let before = s.plan.clone();
    let mut short = answer("ep", 2, 10, 2);
    short.action.pop();
    let mut nan = answer("ep", 2, 10, 3);
    nan.action[ACTION_DIM + 7] = f32::NAN;
    let mut other_robot = answer("ep", 2, 10, 1);
    other_robot.robot_index = 1;
    for (bad, refusal) in [
        (short, Refusal::Shape),
        (answer("ep", 2, 10, 0), Refusal::Shape),
        (answer("ep", 2, 10, MAX_CHUNK_STEPS + 1), Refusal::Shape),
        (nan, Refusal::NonFinite),
        (answer("another", 2, 10, 1), Refusal::Stale),
        (answer("ep", 3, 10, 1), Refusal::Stale),
        (other_robot, Refusal::Stale),
        // Every step is for a tick already past.
        (answer("ep", 2, 2, 4), Refusal::Stale),
    ] {
        assert_eq!(s.accept(&bad, 10), Err(refusal), "{bad:?}");
        assert_eq!(s.plan, before, "a refused answer changed the plan");
    }
    let _ = session.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_policy_times_out_in_lockstep_and_the_robot_holds() {
    let (mut s, session) = source(1).await;
    let tick = v1::Tick {
        seq: 0,
        episode_id: "ep".into(),
        mode: v1::TickMode::Lockstep as i32,
        ..v1::Tick::default()
    };
    let state = v1::RobotState {
        tick: 0,
        body_joint_position_rad: vec![0.0; mate_proto::BODY_JOINTS],
        hand_joint_position_rad: vec![0.0; mate_proto::HAND_JOINTS],
        ..v1::RobotState::default()
    };
    let started = std::time::Instant::now();
    if let Some(wait) = s.prepare(1, Some(&state), &tick) {
        wait.await;
    }
    assert!(started.elapsed() >= Duration::from_millis(200));
    assert_eq!(s.counters.timeouts.load(Ordering::Relaxed), 1);
    assert_eq!(s.counters.observations.load(Ordering::Relaxed), 1);
    // Asked again every 50 ms while it waited.
    assert!(s.counters.reasked.load(Ordering::Relaxed) >= 2);
    let held = s.command(1, None);
    assert_eq!(held.base_height_m, s.last.base_height_m);
    let _ = session.close().await;
}
