//! Ingest benchmark: the recorder's file layer against the `mcap` crate alone, on the same
//! messages, in the same run.

use crate::file::EpisodeFile;
use mate_proto::v1;
use std::time::Instant;

/// One synthetic session second for `robots` robots with one camera each at 30 fps.
fn session_second(robots: u32, camera_bytes: usize) -> Vec<(String, &'static str, Vec<u8>, u64)> {
    let mut out = Vec::new();
    let mut noise = 0x1234_5678_u64;
    let mut frame = vec![0u8; camera_bytes];
    for tick in 0..50u64 {
        for r in 0..robots {
            let state = v1::RobotState {
                tick,
                robot_index: r,
                body_joint_position_rad: (0..29).map(|j| (tick * 29 + j) as f64 * 1e-3).collect(),
                body_joint_velocity_radps: vec![0.1; 29],
                hand_joint_position_rad: vec![0.2; 14],
                applied_command: Some(v1::WholeBodyCommand {
                    body_joint_target_rad: vec![0.3; 29],
                    hand_joint_target_rad: vec![0.0; 14],
                    ..Default::default()
                }),
                ..Default::default()
            };
            out.push((
                format!("/robot/{r}/state"),
                "mate.v1.RobotState",
                mate_codec::encode(&state),
                tick,
            ));
            let cmd = v1::Command {
                robot_index: r,
                target_tick: tick + 1,
                body: state.applied_command.clone(),
                ..Default::default()
            };
            out.push((
                format!("/robot/{r}/cmd"),
                "mate.v1.Command",
                mate_codec::encode(&cmd),
                tick,
            ));
            if tick % 5 == 0 || tick % 5 == 2 || tick % 5 == 4 {
                // ~30 fps; JPEG-like (incompressible) bytes.
                for b in frame.iter_mut() {
                    noise ^= noise << 13;
                    noise ^= noise >> 7;
                    noise ^= noise << 17;
                    *b = noise as u8;
                }
                let cam = v1::CameraFrame {
                    tick,
                    robot_index: r,
                    camera: "head_stereo".into(),
                    format: "jpeg".into(),
                    width: 1280,
                    height: 480,
                    data: frame.clone(),
                    ..Default::default()
                };
                out.push((
                    format!("/robot/{r}/camera/head_stereo"),
                    "mate.v1.CameraFrame",
                    mate_codec::encode(&cam),
                    tick,
                ));
            }
        }
        let world = v1::WorldState {
            tick,
            bodies: (0..robots * 44 + 4)
                .map(|i| v1::BodyState {
                    name: format!("body{i}"),
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        };
        out.push((
            "/world/state".into(),
            "mate.v1.WorldState",
            mate_codec::encode(&world),
            tick,
        ));
        out.push((
            "/clock/tick".into(),
            "mate.v1.Tick",
            mate_codec::encode(&v1::Tick {
                seq: tick,
                ..Default::default()
            }),
            tick,
        ));
    }
    out
}

/// Figures of one ingest comparison.
#[derive(Debug, Clone, serde::Serialize)]
pub struct IngestReport {
    /// Robots simulated.
    pub robots: u32,
    /// Messages and bytes of one second of session data.
    pub messages_per_session_sec: usize,
    /// Bytes of one second of session data.
    pub bytes_per_session_sec: usize,
    /// Recorder file layer: messages/s (median).
    pub recorder_msgs_per_sec: f64,
    /// `mcap` crate alone: messages/s (median).
    pub mcap_msgs_per_sec: f64,
}

impl std::fmt::Display for IngestReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mb = |msgs: f64| {
            msgs * self.bytes_per_session_sec as f64 / self.messages_per_session_sec as f64 / 1e6
        };
        write!(
            f,
            "  {} robots + cameras: session rate {} msg/s, {:.1} MB/s | recorder {:.0} msg/s ({:.0} MB/s, {:.0}x the session) | mcap alone {:.0} msg/s ({:.0} MB/s) | ratio {:.2}",
            self.robots,
            self.messages_per_session_sec,
            self.bytes_per_session_sec as f64 / 1e6,
            self.recorder_msgs_per_sec,
            mb(self.recorder_msgs_per_sec),
            self.recorder_msgs_per_sec / self.messages_per_session_sec as f64,
            self.mcap_msgs_per_sec,
            mb(self.mcap_msgs_per_sec),
            self.recorder_msgs_per_sec / self.mcap_msgs_per_sec
        )
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Writes `seconds` of an 8-robot session (with 60 KB camera frames) through the recorder's
/// `EpisodeFile` and through a bare `mcap::Writer` with the same options, `repeats` times
/// interleaved, into `dir`.
pub fn ingest(
    dir: &std::path::Path,
    robots: u32,
    seconds: u32,
    repeats: usize,
) -> std::io::Result<IngestReport> {
    let second = session_second(robots, 60_000);
    let bytes: usize = second.iter().map(|m| m.2.len()).sum();
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for i in 0..repeats {
        let path = dir.join(format!("ingest-ours-{i}.mcap"));
        let t0 = Instant::now();
        let mut file =
            EpisodeFile::create(&path, crate::CHUNK_SIZE_BYTES).map_err(std::io::Error::other)?;
        for s in 0..seconds {
            for (topic, schema, payload, tick) in &second {
                let t = (u64::from(s) * 50 + tick) * mate_proto::DEFAULT_PERIOD_NANOS;
                file.write(topic, "", schema, payload, t, t)
                    .map_err(std::io::Error::other)?;
            }
        }
        file.finish(Vec::new(), Vec::new())
            .map_err(std::io::Error::other)?;
        ours.push((second.len() * seconds as usize) as f64 / t0.elapsed().as_secs_f64());
        let _ = std::fs::remove_file(&path);

        let path = dir.join(format!("ingest-mcap-{i}.mcap"));
        let t0 = Instant::now();
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(crate::CHUNK_SIZE_BYTES))
            .compression_threads(0)
            .create(std::fs::File::create(&path)?)
            .map_err(std::io::Error::other)?;
        let mut channels = std::collections::HashMap::new();
        let mut schemas = std::collections::HashMap::new();
        for s in 0..seconds {
            for (topic, schema, payload, tick) in &second {
                let schema_id = match schemas.get(schema) {
                    Some(id) => *id,
                    None => {
                        let id = writer
                            .add_schema(schema, "protobuf", mate_proto::FILE_DESCRIPTOR_SET)
                            .map_err(std::io::Error::other)?;
                        schemas.insert(*schema, id);
                        id
                    }
                };
                let id = match channels.get(topic) {
                    Some(id) => *id,
                    None => {
                        let id = writer
                            .add_channel(schema_id, topic, "protobuf", &Default::default())
                            .map_err(std::io::Error::other)?;
                        channels.insert(topic.clone(), id);
                        id
                    }
                };
                let t = (u64::from(s) * 50 + tick) * mate_proto::DEFAULT_PERIOD_NANOS;
                writer
                    .write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: id,
                            sequence: 0,
                            log_time: t,
                            publish_time: t,
                        },
                        payload,
                    )
                    .map_err(std::io::Error::other)?;
            }
        }
        writer.finish().map_err(std::io::Error::other)?;
        theirs.push((second.len() * seconds as usize) as f64 / t0.elapsed().as_secs_f64());
        let _ = std::fs::remove_file(&path);
    }
    Ok(IngestReport {
        robots,
        messages_per_session_sec: second.len(),
        bytes_per_session_sec: bytes,
        recorder_msgs_per_sec: median(&mut ours),
        mcap_msgs_per_sec: median(&mut theirs),
    })
}
