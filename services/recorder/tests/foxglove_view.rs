//! An episode opens in Foxglove as it is: its JPEG camera frames as `foxglove.CompressedImage`
//! with a `foxglove.CameraCalibration` beside them, and every robot link drawn with its collision
//! primitives from the robot file (`sim-scenes/robots/g1.toml`) in `foxglove.SceneUpdate`. The
//! file the recorder writes is read back with the `mcap` crate, then with the third-party Python
//! readers (`mcap` + `mcap-protobuf-support`, `tests/python/foxglove_client.py`), which also
//! decode the JPEG (ffmpeg) and check it has the calibrated size.

use foxglove::Decode;
use foxglove::messages as fg;
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Shutdown, query_payload, reply, serve};
use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;
use zenoh::Session;

const PERIOD_NANOS: u64 = mate_proto::DEFAULT_PERIOD_NANOS;
const LAST_TICK: u64 = 10;
const CAMERA: &str = "head_camera";

/// A 32 × 16 JPEG (ffmpeg, one colour): two 16 × 16 eyes side by side.
const JPEG: &[u8] = &[
    0xff, 0xd8, 0xff, 0xe0, 0x00, 0x10, 0x4a, 0x46, 0x49, 0x46, 0x00, 0x01, 0x02, 0x00, 0x00, 0x01,
    0x00, 0x01, 0x00, 0x00, 0xff, 0xfe, 0x00, 0x10, 0x4c, 0x61, 0x76, 0x63, 0x35, 0x39, 0x2e, 0x33,
    0x37, 0x2e, 0x31, 0x30, 0x30, 0x00, 0xff, 0xdb, 0x00, 0x43, 0x00, 0x08, 0x14, 0x14, 0x17, 0x14,
    0x17, 0x1b, 0x1b, 0x1b, 0x1b, 0x1b, 0x1b, 0x20, 0x1e, 0x20, 0x21, 0x21, 0x21, 0x20, 0x20, 0x20,
    0x20, 0x21, 0x21, 0x21, 0x24, 0x24, 0x24, 0x2a, 0x2a, 0x2a, 0x24, 0x24, 0x24, 0x21, 0x21, 0x24,
    0x24, 0x28, 0x28, 0x2a, 0x2a, 0x2e, 0x2f, 0x2e, 0x2b, 0x2b, 0x2a, 0x2b, 0x2f, 0x2f, 0x32, 0x32,
    0x32, 0x3c, 0x3c, 0x39, 0x39, 0x46, 0x46, 0x48, 0x56, 0x56, 0x67, 0xff, 0xc4, 0x00, 0x4c, 0x00,
    0x01, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x05, 0x01, 0x01, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x06, 0x10, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x11, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xff, 0xc0, 0x00, 0x11, 0x08, 0x00, 0x10,
    0x00, 0x20, 0x03, 0x01, 0x22, 0x00, 0x02, 0x11, 0x00, 0x03, 0x11, 0x00, 0xff, 0xda, 0x00, 0x0c,
    0x03, 0x01, 0x00, 0x02, 0x11, 0x03, 0x11, 0x00, 0x3f, 0x00, 0x82, 0x02, 0xed, 0x3a, 0x00, 0x0f,
    0xff, 0xd9,
];

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

async fn within<T>(secs: u64, f: impl Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(secs), f)
        .await
        .expect("timed out")
}

fn g1_toml() -> String {
    std::fs::read_to_string(repo_root().join("sim-scenes/robots/g1.toml")).expect("g1.toml")
}

/// Answers the recorder's scene query with the G1 robot file and one static box, and its
/// history queries as an authority that holds nothing the recorder lacks.
fn fake_authority(session: Session, keys: Keys, started: v1::EpisodeStarted) {
    let scene = v1::SceneDescription {
        task: "open-floor".into(),
        robot_count: 1,
        static_boxes: vec![v1::StaticBox {
            name: "table".into(),
            center_x_m: 1.0,
            half_x_m: 0.5,
            half_y_m: 0.4,
            half_z_m: 0.375,
            ..Default::default()
        }],
        robot_files: vec![v1::NamedFile {
            name: "robots/g1.toml".into(),
            text: g1_toml(),
        }],
        ..Default::default()
    };
    tokio::spawn(async move {
        let mut history = serve(&session, keys.control_history(), 16)
            .await
            .expect("history");
        let mut scenes = serve(&session, keys.control_scene(), 16)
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
                        newest_tick: LAST_TICK,
                        running: true,
                        ..Default::default()
                    };
                    let _ = reply(&q, &answer).await;
                }
                Some(q) = scenes.rx.recv() => { let _ = reply(&q, &scene).await; }
                else => break,
            }
        }
    });
}

async fn put<M: mate_codec::Wire>(session: &Session, key: &str, message: &M) {
    session
        .put(key.to_owned(), mate_codec::encode(message))
        .encoding(mate_codec::encoding_of::<M>())
        .await
        .expect("put");
}

/// Records a one-robot episode of `LAST_TICK + 1` ticks with a camera; returns its file.
async fn record(name: &str) -> PathBuf {
    let out = std::env::temp_dir().join(format!("mate-foxglove-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).expect("temp dir");
    let session = MeshConfig::embedded().open().await.expect("session");
    let keys = Keys::new(name).expect("keys");
    let episode = format!("{name}-ep");
    let started = v1::EpisodeStarted {
        episode_id: episode.clone(),
        task: "open-floor".into(),
        period_nanos: PERIOD_NANOS,
        planned_ticks: LAST_TICK + 1,
        robots: vec![v1::RobotAssignment {
            robot_index: 0,
            device_id: "dev-0".into(),
            role: "a".into(),
        }],
        ..Default::default()
    };
    fake_authority(session.clone(), keys.clone(), started.clone());
    let mut closed = mate_mesh::subscribe(&session, keys.recording_closed_all(), 8)
        .await
        .expect("closed");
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
    let start = v1::Event {
        episode_id: episode.clone(),
        kind: Some(v1::event::Kind::EpisodeStarted(started)),
        ..Default::default()
    };
    put(&session, &keys.world_events(), &start).await;
    let calibration = v1::CameraCalibration {
        robot_index: 0,
        camera: CAMERA.into(),
        eye_width_px: 16,
        eye_height_px: 16,
        fx_px: 12.0,
        fy_px: 12.0,
        cx_px: 7.5,
        cy_px: 7.5,
        baseline_m: 0.06,
        frame: "head_camera".into(),
        ..Default::default()
    };
    let camera_key = keys.camera(0, CAMERA).expect("camera key");
    put(
        &session,
        &keys.camera_calibration(0, CAMERA).expect("key"),
        &calibration,
    )
    .await;
    for t in 0..=LAST_TICK {
        let state = v1::RobotState {
            tick: t,
            robot_index: 0,
            world_from_base: Some(mate_proto::domain::pose(
                [0.01 * t as f64, 0.0, 0.78],
                [0.0, 0.0, 0.0, 1.0],
            )),
            body_joint_position_rad: vec![0.0; mate_proto::BODY_JOINTS],
            hand_joint_position_rad: vec![0.0; mate_proto::HAND_JOINTS],
            ..Default::default()
        };
        put(&session, &keys.robot_state(0), &state).await;
        let world = v1::WorldState {
            tick: t,
            sim_time_nanos: t * PERIOD_NANOS,
            ..Default::default()
        };
        put(&session, &keys.world_state(), &world).await;
        if t % 2 == 0 {
            let frame = v1::CameraFrame {
                tick: t,
                robot_index: 0,
                camera: CAMERA.into(),
                format: "jpeg".into(),
                width: 32,
                height: 16,
                data: JPEG.to_vec(),
                renderer_id: "r0".into(),
            };
            put(&session, &camera_key, &frame).await;
        }
        let tick = v1::Tick {
            seq: t,
            sim_time_nanos: t * PERIOD_NANOS,
            period_nanos: PERIOD_NANOS,
            episode_id: episode.clone(),
            ..Default::default()
        };
        put(&session, &keys.tick(), &tick).await;
    }
    let ended = v1::Event {
        tick: LAST_TICK,
        episode_id: episode.clone(),
        kind: Some(v1::event::Kind::EpisodeEnded(v1::EpisodeEnded {
            episode_id: episode.clone(),
            outcome: v1::EpisodeOutcome::Completed as i32,
            last_tick: LAST_TICK,
            ..Default::default()
        })),
        ..Default::default()
    };
    put(&session, &keys.world_events(), &ended).await;
    let notice = within(30, closed.rx.recv())
        .await
        .expect("the recorder closes the episode");
    let closed: v1::EpisodeClosed = notice.decode().expect("EpisodeClosed");
    assert!(closed.complete, "{closed:?}");
    shutdown.trigger();
    within(10, recorder).await.expect("join").expect("recorder");
    PathBuf::from(closed.path)
}

/// Every link of the robot file with collisions, and the primitives Foxglove draws for it (a
/// capsule is a cylinder and two spheres).
fn expected_links() -> BTreeMap<String, usize> {
    let file = mate_scene::RobotFile::from_toml_str(&g1_toml()).expect("robot file");
    file.links
        .iter()
        .filter(|l| !l.collisions.is_empty())
        .map(|l| {
            let primitives = l
                .collisions
                .iter()
                .map(|c| match c.shape {
                    mate_scene::robot::ShapeKind::Capsule => 3,
                    _ => 1,
                })
                .sum();
            (format!("robot0/{}", l.name), primitives)
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_episode_shows_its_jpeg_camera_calibrated_and_every_robot_link() {
    let path = within(60, record("fgview")).await;
    let bytes = std::fs::read(&path).expect("episode file");
    let mut schemas: BTreeMap<String, String> = BTreeMap::new();
    let (mut images, mut calibrations, mut link_updates) = (0, 0, 0);
    let mut links_at_tick = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).expect("mcap") {
        let message = message.expect("message");
        let topic = message.channel.topic.clone();
        let schema = message
            .channel
            .schema
            .as_ref()
            .expect("schema")
            .name
            .clone();
        schemas.insert(topic.clone(), schema.clone());
        match schema.as_str() {
            "foxglove.CompressedImage" => {
                let image = fg::CompressedImage::decode(&message.data[..]).expect("image");
                assert_eq!(image.format, "jpeg");
                assert_eq!(&image.data[..], JPEG);
                assert_eq!(image.frame_id, "robot0/head_camera/left_eye");
                images += 1;
            }
            "foxglove.CameraCalibration" => {
                let c = fg::CameraCalibration::decode(&message.data[..]).expect("calibration");
                assert_eq!((c.width, c.height), (32, 16), "both eyes side by side");
                assert_eq!(c.k, [12.0, 0.0, 7.5, 0.0, 12.0, 7.5, 0.0, 0.0, 1.0]);
                assert_eq!(c.frame_id, "robot0/head_camera/left_eye");
                calibrations += 1;
            }
            "foxglove.SceneUpdate" if topic == "/foxglove/robot/0/links" => {
                let update = fg::SceneUpdate::decode(&message.data[..]).expect("links");
                let drawn: BTreeMap<String, usize> = update
                    .entities
                    .iter()
                    .map(|e| {
                        assert_eq!(e.frame_id, "world");
                        (
                            e.id.clone(),
                            e.cubes.len() + e.cylinders.len() + e.spheres.len(),
                        )
                    })
                    .collect();
                assert_eq!(
                    drawn,
                    expected_links(),
                    "one entity per link, its primitives"
                );
                let pelvis = update
                    .entities
                    .iter()
                    .find(|e| e.id == "robot0/pelvis")
                    .and_then(|e| e.cubes.first()?.pose.as_ref()?.position)
                    .expect("pelvis box");
                links_at_tick.insert(message.log_time / PERIOD_NANOS, pelvis.x);
                link_updates += 1;
            }
            _ => {}
        }
    }
    assert_eq!(images, LAST_TICK / 2 + 1, "every JPEG frame");
    assert_eq!(calibrations, 1);
    assert_eq!(link_updates, LAST_TICK + 1, "one update per robot state");
    // The links follow the robot state of their tick.
    assert!((links_at_tick[&LAST_TICK] - 0.01 * LAST_TICK as f64).abs() < 1e-9);
    for (topic, schema) in [
        (
            "/foxglove/robot/0/camera/head_camera",
            "foxglove.CompressedImage",
        ),
        (
            "/foxglove/robot/0/camera/head_camera/calibration",
            "foxglove.CameraCalibration",
        ),
        ("/foxglove/robot/0/links", "foxglove.SceneUpdate"),
        ("/foxglove/robot/0/tf", "foxglove.FrameTransforms"),
        ("/foxglove/scene", "foxglove.SceneUpdate"),
        ("/foxglove/tf", "foxglove.FrameTransforms"),
        ("/robot/0/camera/head_camera", "mate.v1.CameraFrame"),
    ] {
        assert_eq!(
            schemas.get(topic).map(String::as_str),
            Some(schema),
            "{topic}"
        );
    }
    assert!(
        !schemas.values().any(|s| s == "foxglove.RawImage"),
        "JPEG frames are not raw images"
    );

    let output = std::process::Command::new("python3")
        .arg(repo_root().join("tests/python/foxglove_client.py"))
        .arg("recording")
        .arg(&path)
        .output()
        .expect("python3 must be installed (.ci/run installs tests/python/requirements.txt)");
    assert!(
        output.status.success(),
        "third-party reader failed: {}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).expect("json");
    assert_eq!(summary["image"]["format"], "jpeg");
    assert_eq!(summary["image"]["width"], 32);
    assert_eq!(summary["image"]["height"], 16);
    assert_eq!(
        summary["links"]["entities"].as_object().map(|e| e.len()),
        Some(expected_links().len())
    );
    let _ = std::fs::remove_dir_all(path.parent().expect("folder"));
}
