//! A publisher allowed on one key (a gateway on its own `robot/{r}/cmd`) puts whatever it likes
//! there: other schemas, garbage, absurd sizes. The recorder decodes every sample by its key's
//! schema, refuses and counts the rest in `recording/status`, keeps recording, and the closed
//! episode is complete and verifies. An episode start claiming absurd tick counts is recorded
//! without preallocating them.

use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Shutdown, query_payload, reply, reply_error, serve};
use mate_proto::v1;
use std::time::Duration;
use zenoh::Session;
use zenoh::bytes::Encoding;

const PERIOD_NANOS: u64 = mate_proto::DEFAULT_PERIOD_NANOS;

async fn within<T>(secs: u64, f: impl Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(secs), f)
        .await
        .expect("timed out")
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mate-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Answers the recorder's history and scene queries as an authority would that holds nothing
/// the recorder lacks (every sample here is delivered live).
fn fake_authority(session: Session, keys: Keys, started: v1::EpisodeStarted, last_tick: u64) {
    tokio::spawn(async move {
        let mut history = serve(&session, keys.control_history(), 16)
            .await
            .expect("history");
        let mut scene = serve(&session, keys.control_scene(), 16)
            .await
            .expect("scene");
        loop {
            tokio::select! {
                Some(q) = history.rx.recv() => {
                    let request: v1::HistoryRequest = query_payload(&q).unwrap_or_default();
                    let answer = v1::HistoryReply {
                        episode_id: request.episode_id,
                        started: Some(started.clone()),
                        oldest_tick: 0,
                        newest_tick: last_tick,
                        samples: Vec::new(),
                        running: true,
                        ended: None,
                    };
                    let _ = reply(&q, &answer).await;
                }
                Some(q) = scene.rx.recv() => { let _ = reply_error(&q, "no scene here").await; }
                else => break,
            }
        }
    });
}

async fn put<M: mate_codec::Wire>(session: &Session, key: &str, message: &M) {
    put_tagged::<M>(session, key, mate_codec::encode(message)).await;
}

async fn put_tagged<M: mate_codec::Wire>(session: &Session, key: &str, payload: Vec<u8>) {
    session
        .put(key.to_owned(), payload)
        .encoding(mate_codec::encoding_of::<M>())
        .await
        .expect("put");
}

fn started(episode: &str, planned_ticks: u64) -> v1::EpisodeStarted {
    v1::EpisodeStarted {
        episode_id: episode.into(),
        task: "open-floor".into(),
        period_nanos: PERIOD_NANOS,
        planned_ticks,
        robots: vec![v1::RobotAssignment {
            robot_index: 0,
            device_id: "dev-0".into(),
            role: "a".into(),
        }],
        ..Default::default()
    }
}

/// One well-formed tick of a one-robot episode: its command, robot and world state, the tick.
async fn tick(session: &Session, keys: &Keys, episode: &str, t: u64, command: bool) {
    if command {
        let cmd = v1::Command {
            robot_index: 0,
            device_id: "dev-0".into(),
            seq: t + 1,
            target_tick: t + 1,
            enable: true,
            body: Some(v1::WholeBodyCommand::from(
                &mate_proto::domain::BodyCommand::default(),
            )),
            ..Default::default()
        };
        put(session, &keys.robot_cmd(0), &cmd).await;
    }
    let state = v1::RobotState {
        tick: t,
        robot_index: 0,
        ..Default::default()
    };
    put(session, &keys.robot_state(0), &state).await;
    let world = v1::WorldState {
        tick: t,
        sim_time_nanos: t * PERIOD_NANOS,
        ..Default::default()
    };
    put(session, &keys.world_state(), &world).await;
    let tick = v1::Tick {
        seq: t,
        sim_time_nanos: t * PERIOD_NANOS,
        episode_id: episode.into(),
        ..Default::default()
    };
    put(session, &keys.tick(), &tick).await;
}

struct Recording {
    closed: v1::EpisodeClosed,
    status: v1::RecorderStatus,
}

/// Records one episode of `last_tick + 1` ticks planned as `planned_ticks`, with `hostile` put
/// at tick 2; returns the closed notice and the last status.
async fn record<F, Fut>(name: &str, planned_ticks: u64, last_tick: u64, hostile: F) -> Recording
where
    F: FnOnce(Session, Keys) -> Fut,
    Fut: Future<Output = u64>,
{
    let out = temp_dir(name);
    let session = MeshConfig::embedded().open().await.expect("session");
    let keys = Keys::new(name).expect("keys");
    let episode = format!("{name}-ep");
    let start = started(&episode, planned_ticks);
    fake_authority(session.clone(), keys.clone(), start.clone(), last_tick);
    let mut closed = mate_mesh::subscribe(&session, keys.recording_closed_all(), 8)
        .await
        .expect("closed");
    let status = mate_mesh::subscribe_latest(&session, keys.recording_status())
        .await
        .expect("status");
    let shutdown = Shutdown::new();
    let config = mate_recorder::RecorderConfig {
        session: name.into(),
        out_dir: out.clone(),
        ..Default::default()
    };
    let recorder = tokio::spawn(mate_recorder::run(
        config,
        session.clone(),
        shutdown.clone(),
    ));
    mate_mesh::wait_for_alive(
        &session,
        &keys,
        mate_keyspace::Role::Recorder,
        1,
        Duration::from_secs(10),
    )
    .await
    .expect("recorder up");

    let event = v1::Event {
        tick: 0,
        episode_id: episode.clone(),
        kind: Some(v1::event::Kind::EpisodeStarted(start)),
        ..Default::default()
    };
    put(&session, &keys.world_events(), &event).await;
    let mut hostile = Some(hostile);
    let mut refused = 0;
    for t in 0..=last_tick {
        tick(&session, &keys, &episode, t, t < last_tick).await;
        if t == 2
            && let Some(hostile) = hostile.take()
        {
            refused = hostile(session.clone(), keys.clone()).await;
        }
    }
    let ended = v1::Event {
        tick: last_tick,
        episode_id: episode.clone(),
        kind: Some(v1::event::Kind::EpisodeEnded(v1::EpisodeEnded {
            episode_id: episode.clone(),
            outcome: v1::EpisodeOutcome::Completed as i32,
            last_tick,
            ..Default::default()
        })),
        ..Default::default()
    };
    put(&session, &keys.world_events(), &ended).await;
    let notice = within(30, closed.rx.recv())
        .await
        .expect("the recorder closes the episode");
    let closed: v1::EpisodeClosed = notice.decode().expect("EpisodeClosed");
    // Wait for a status that has counted every refusal.
    let status = within(10, async {
        loop {
            let latest = status
                .rx
                .borrow()
                .as_ref()
                .map(|r| r.decode::<v1::RecorderStatus>());
            if let Some(Ok(s)) = latest
                && s.refused_samples >= refused
            {
                return s;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    assert!(!recorder.is_finished(), "the recorder is still running");
    shutdown.trigger();
    within(30, recorder)
        .await
        .expect("join")
        .expect("the recorder ends cleanly");
    let _ = session.close().await;
    Recording { closed, status }
}

fn refusals(status: &v1::RecorderStatus) -> Vec<(String, String, u64)> {
    status
        .refusals
        .iter()
        .map(|r| (r.key.clone(), r.reason.clone(), r.count))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_camera_frame_put_on_a_command_key_is_refused_and_the_episode_still_verifies() {
    let recording = record("schema", 10, 10, |session, keys| async move {
        let cmd_key = keys.robot_cmd(0);
        // Another key's schema on a command key, sized to overflow any `width * 3`.
        let frame = v1::CameraFrame {
            tick: 2,
            robot_index: 0,
            camera: "head".into(),
            format: "rgb8".into(),
            width: u32::MAX,
            height: 1,
            data: vec![0; 3],
            ..Default::default()
        };
        put(&session, &cmd_key, &frame).await;
        // Garbage tagged as a command.
        put_tagged::<v1::Command>(&session, &cmd_key, vec![0xff; 9]).await;
        // A command of another robot on this robot's key.
        let other = v1::Command {
            robot_index: 1,
            target_tick: 3,
            ..Default::default()
        };
        put(&session, &cmd_key, &other).await;
        // A command aimed at the end of time.
        let late = v1::Command {
            robot_index: 0,
            target_tick: u64::MAX,
            ..Default::default()
        };
        put(&session, &cmd_key, &late).await;
        // No protobuf tag at all.
        session
            .put(cmd_key.clone(), b"{\"robot\":0}".to_vec())
            .encoding(Encoding::APPLICATION_JSON)
            .await
            .expect("put");
        // The right schema on a camera key, claiming an image no allocation should follow.
        put(&session, &keys.camera(0, "head").expect("key"), &frame).await;
        6
    })
    .await;
    let closed = &recording.closed;
    assert!(closed.complete, "{closed:?}");
    assert_eq!(closed.ticks_recorded, 11, "{closed:?}");
    let verdict = mate_recorder::verify::verify(&[closed.path.clone().into()]).expect("verify");
    assert!(verdict.ok, "{verdict}");
    assert_eq!(verdict.files[0].decode_errors, 0, "{verdict}");
    let inspection = mate_recorder::inspect::inspect(closed.path.as_ref()).expect("inspect");
    let cmd = &inspection.channels["/robot/0/cmd"];
    assert_eq!(cmd.schema, "mate.v1.Command");
    assert_eq!(
        cmd.messages, 10,
        "only the well-formed commands are in the file"
    );
    assert!(
        !inspection.channels.contains_key("/robot/0/camera/head"),
        "{:?}",
        inspection.channels.keys()
    );
    assert!(
        inspection.channels.keys().all(|t| !t.contains("camera")),
        "no derived image of a refused frame"
    );
    let status = &recording.status;
    assert_eq!(status.refused_samples, 6, "{status:?}");
    let rows = refusals(status);
    for (key, reason, count) in [
        ("/robot/0/cmd", "wrong_schema", 2),
        ("/robot/0/cmd", "malformed", 1),
        ("/robot/0/cmd", "key_mismatch", 1),
        ("/robot/0/cmd", "out_of_bounds", 1),
        ("/robot/0/camera/head", "out_of_bounds", 1),
    ] {
        assert!(
            rows.contains(&(key.to_owned(), reason.to_owned(), count)),
            "{key} {reason} {count}: {rows:?}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_episode_claiming_u64_max_planned_ticks_is_recorded_without_preallocating_them() {
    let recording = record("planned", u64::MAX, 5, |session, keys| async move {
        // A robot state claiming a tick 10^12 ticks away: nothing is sized by it.
        let far = v1::RobotState {
            tick: 1_000_000_000_000,
            robot_index: 0,
            ..Default::default()
        };
        put(&session, &keys.robot_state(0), &far).await;
        1
    })
    .await;
    let closed = &recording.closed;
    assert!(closed.complete, "{closed:?}");
    assert_eq!(closed.ticks_recorded, 6, "{closed:?}");
    assert_eq!(
        refusals(&recording.status),
        vec![("/robot/0/state".to_owned(), "out_of_bounds".to_owned(), 1)]
    );
    let verdict = mate_recorder::verify::verify(&[closed.path.clone().into()]).expect("verify");
    assert!(verdict.ok, "{verdict}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_episode_claiming_10_to_the_12_planned_ticks_is_recorded() {
    let recording = record("trillion", 1_000_000_000_000, 5, |_, _| async { 0 }).await;
    assert!(recording.closed.complete, "{:?}", recording.closed);
    assert_eq!(recording.status.refused_samples, 0);
}
