//! What the recorder lets into a file: a sample is decoded by its key's schema or refused.
//!
//! The schema of every key is fixed in `mate-keyspace` ([`mate_keyspace::Key::schema`]); the
//! encoding tag a publisher puts on a sample is only checked against it. A sample is refused,
//! and counted by key and reason, when it is tagged with another schema, does not decode as its
//! key's schema, names another robot or camera than its key, or claims a size out of bounds (a
//! tick past [`MAX_EPISODE_TICKS`], an image past [`MAX_IMAGE_SIDE_PX`] or [`MAX_IMAGE_BYTES`]).
//! A refused sample never reaches a file, a derived view or the recorder's coverage, so no size a
//! sample claims is allocated or multiplied before it is bounded here.

use mate_keyspace::Key;
use mate_proto::v1;

/// The most ticks of one episode the recorder follows (2^22: 23 hours at 50 Hz). Its coverage
/// table grows with the ticks seen, never with the ticks an episode start claims; a sample of a
/// later tick is refused.
pub const MAX_EPISODE_TICKS: u64 = 1 << 22;

/// The widest and tallest camera image the recorder accepts (pixels).
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;

/// The largest camera image the recorder accepts (bytes of pixel data, raw or compressed).
pub const MAX_IMAGE_BYTES: usize = 64 << 20;

/// Why a sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Refusal {
    /// Tagged with another schema than its key's (or with no protobuf schema).
    WrongSchema,
    /// Does not decode as its key's schema.
    Malformed,
    /// Claims a tick, an image size or a name out of bounds.
    OutOfBounds,
    /// Names another robot or camera than its key.
    KeyMismatch,
    /// Its key has no data schema (a queryable's or a liveliness key), or is not a mesh key.
    NoSchema,
}

impl Refusal {
    /// The reason's name in `RecorderStatus.refusals`.
    pub fn name(self) -> &'static str {
        match self {
            Refusal::WrongSchema => "wrong_schema",
            Refusal::Malformed => "malformed",
            Refusal::OutOfBounds => "out_of_bounds",
            Refusal::KeyMismatch => "key_mismatch",
            Refusal::NoSchema => "no_schema",
        }
    }
}

/// A sample's message, decoded by its key's schema.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// `clock/tick`.
    Tick(v1::Tick),
    /// `robot/{r}/cmd`.
    Command(v1::Command),
    /// `robot/{r}/state`.
    RobotState(v1::RobotState),
    /// `robot/{r}/camera/{name}`.
    CameraFrame(v1::CameraFrame),
    /// `robot/{r}/calibration/{name}`.
    CameraCalibration(v1::CameraCalibration),
    /// `world/state`.
    WorldState(v1::WorldState),
    /// `world/events`.
    Event(v1::Event),
    /// The recorder's own outputs and the EAIS manifest: decoded, never recorded.
    NotRecorded,
}

/// A sample the recorder accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct Admitted {
    /// Its key's schema, which is also its MCAP channel's.
    pub schema: &'static str,
    /// The tick it belongs to ([`mate_codec::tick_of`]; 0 for untimed messages).
    pub tick: u64,
    /// The decoded message.
    pub message: Message,
    /// The bytes to record instead of the sample's: a command is recorded as
    /// [`mate_proto::domain::recorded_command`] (no padding, no claim token), the same bytes
    /// as its copy in the authority's history.
    pub recorded: Option<Vec<u8>>,
}

fn decode<M: mate_codec::Wire>(payload: &[u8]) -> Result<M, Refusal> {
    mate_codec::decode_untagged(payload).map_err(|_| Refusal::Malformed)
}

fn tick_within(tick: u64) -> Result<u64, Refusal> {
    if tick <= MAX_EPISODE_TICKS {
        Ok(tick)
    } else {
        Err(Refusal::OutOfBounds)
    }
}

/// Whether an image's claimed size is within bounds and, for raw pixels, its data has exactly
/// that size. The arithmetic is checked: no claimed dimension is multiplied unbounded.
pub fn image_within_bounds(format: &str, width: u32, height: u32, data_len: usize) -> bool {
    if width > MAX_IMAGE_SIDE_PX || height > MAX_IMAGE_SIDE_PX || data_len > MAX_IMAGE_BYTES {
        return false;
    }
    match raw_bytes_per_pixel(format) {
        Some(bpp) => (width as usize)
            .checked_mul(height as usize)
            .and_then(|n| n.checked_mul(bpp))
            .is_some_and(|n| n == data_len),
        None => true,
    }
}

/// Bytes per pixel of the raw formats a Foxglove image can show directly.
pub fn raw_bytes_per_pixel(format: &str) -> Option<usize> {
    match format {
        "mono8" => Some(1),
        "rgb8" => Some(3),
        _ => None,
    }
}

/// Decodes a sample on `key` by the key's schema; `tagged` is the schema its encoding carried
/// (`None`: no protobuf tag), which must be the key's.
pub fn admit(key: &Key, tagged: Option<&str>, payload: &[u8]) -> Result<Admitted, Refusal> {
    let schema = key.schema().ok_or(Refusal::NoSchema)?;
    if tagged != Some(schema) {
        return Err(Refusal::WrongSchema);
    }
    let mut recorded = None;
    let (tick, message) = match key {
        Key::Tick => {
            let tick: v1::Tick = decode(payload)?;
            check_episode_id(&tick.episode_id)?;
            (tick_within(tick.seq)?, Message::Tick(tick))
        }
        Key::RobotCmd(robot) => {
            let command: v1::Command = decode(payload)?;
            if command.robot_index != *robot {
                return Err(Refusal::KeyMismatch);
            }
            // Logged at the tick it was computed from (`mate_codec::tick_of`).
            let tick = tick_within(command.target_tick.saturating_sub(1))?;
            let command =
                mate_proto::domain::recorded_command(&command).ok_or(Refusal::Malformed)?;
            recorded = Some(mate_codec::encode(&command));
            (tick, Message::Command(command))
        }
        Key::RobotState(robot) => {
            let state: v1::RobotState = decode(payload)?;
            if state.robot_index != *robot {
                return Err(Refusal::KeyMismatch);
            }
            (tick_within(state.tick)?, Message::RobotState(state))
        }
        Key::Camera(robot, camera) => {
            let frame: v1::CameraFrame = decode(payload)?;
            if frame.robot_index != *robot || frame.camera != *camera {
                return Err(Refusal::KeyMismatch);
            }
            if !image_within_bounds(&frame.format, frame.width, frame.height, frame.data.len()) {
                return Err(Refusal::OutOfBounds);
            }
            (tick_within(frame.tick)?, Message::CameraFrame(frame))
        }
        Key::CameraCalibration(robot, camera) => {
            let calibration: v1::CameraCalibration = decode(payload)?;
            if calibration.robot_index != *robot || calibration.camera != *camera {
                return Err(Refusal::KeyMismatch);
            }
            if calibration.eye_width_px > MAX_IMAGE_SIDE_PX
                || calibration.eye_height_px > MAX_IMAGE_SIDE_PX
            {
                return Err(Refusal::OutOfBounds);
            }
            (0, Message::CameraCalibration(calibration))
        }
        Key::WorldState => {
            let world: v1::WorldState = decode(payload)?;
            (tick_within(world.tick)?, Message::WorldState(world))
        }
        Key::WorldEvents => {
            let event: v1::Event = decode(payload)?;
            check_episode_id(&event.episode_id)?;
            if let Some(v1::event::Kind::EpisodeStarted(started)) = &event.kind {
                check_episode_id(&started.episode_id)?;
            }
            if let Some(v1::event::Kind::EpisodeEnded(ended)) = &event.kind {
                check_episode_id(&ended.episode_id)?;
            }
            (tick_within(event.tick)?, Message::Event(event))
        }
        // A policy's observations are derived from what is recorded (state, camera frame) and
        // its answers reach the recording as the applied commands in the robot states.
        Key::RecordingClosed(_)
        | Key::RecordingStatus
        | Key::EaisManifest
        | Key::PolicyObservation(_)
        | Key::PolicyAction(_) => (0, Message::NotRecorded),
        Key::Control(_) | Key::ControlRobot(..) | Key::Alive(..) | Key::RenderLease(_) => {
            return Err(Refusal::NoSchema);
        }
    };
    Ok(Admitted {
        schema,
        tick,
        message,
        recorded,
    })
}

/// An episode id names the episode's files (`{episode}.mcap`) and a key chunk: empty (none), or
/// one valid key chunk, never a path.
fn check_episode_id(id: &str) -> Result<(), Refusal> {
    if id.is_empty() || mate_keyspace::check_id("episode id", id).is_ok() {
        Ok(())
    } else {
        Err(Refusal::OutOfBounds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mate_keyspace::Keys;
    use proptest::prelude::*;

    fn key(text: &str) -> Key {
        mate_keyspace::parse(text).unwrap().key
    }

    #[test]
    fn a_camera_frame_tagged_put_on_a_command_key_is_refused_by_name() {
        let keys = Keys::new("s").unwrap();
        let frame = v1::CameraFrame {
            format: "rgb8".into(),
            width: u32::MAX,
            height: 1,
            data: vec![0; 3],
            ..Default::default()
        };
        let bytes = mate_codec::encode(&frame);
        let cmd = key(&keys.robot_cmd(0));
        assert_eq!(
            admit(&cmd, Some("mate.v1.CameraFrame"), &bytes),
            Err(Refusal::WrongSchema)
        );
        assert_eq!(admit(&cmd, None, &bytes), Err(Refusal::WrongSchema));
        // The same frame on its own key is refused for its size.
        let camera = key(&keys.camera(0, "head").unwrap());
        assert_eq!(
            admit(&camera, Some("mate.v1.CameraFrame"), &bytes),
            Err(Refusal::KeyMismatch)
        );
        let frame = v1::CameraFrame {
            camera: "head".into(),
            ..frame
        };
        assert_eq!(
            admit(
                &camera,
                Some("mate.v1.CameraFrame"),
                &mate_codec::encode(&frame)
            ),
            Err(Refusal::OutOfBounds)
        );
    }

    #[test]
    fn a_command_is_recorded_without_its_claim_token_as_the_history_keeps_it() {
        let keys = Keys::new("s").unwrap();
        let cmd = v1::Command {
            robot_index: 1,
            target_tick: 5,
            device_id: "quest-1".into(),
            seq: 7,
            enable: true,
            claim_token: 0xDEAD_BEEF,
            body: Some(v1::WholeBodyCommand::from(
                &mate_proto::domain::BodyCommand::default(),
            )),
            ..Default::default()
        };
        let admitted = admit(
            &key(&keys.robot_cmd(1)),
            Some("mate.v1.Command"),
            &mate_codec::encode(&cmd),
        )
        .unwrap();
        let kept = mate_proto::domain::recorded_command(&cmd).unwrap();
        assert_eq!(kept.claim_token, 0);
        assert_eq!(admitted.recorded, Some(mate_codec::encode(&kept)));
        // A command that does not validate (no body) never reaches a file.
        let bodiless = v1::Command { body: None, ..cmd };
        assert_eq!(
            admit(
                &key(&keys.robot_cmd(1)),
                Some("mate.v1.Command"),
                &mate_codec::encode(&bodiless),
            ),
            Err(Refusal::Malformed)
        );
    }

    #[test]
    fn a_well_formed_sample_is_admitted_with_the_codecs_tick() {
        let keys = Keys::new("s").unwrap();
        let cmd = v1::Command {
            robot_index: 2,
            target_tick: 10,
            device_id: "quest-2".into(),
            seq: 1,
            enable: true,
            body: Some(v1::WholeBodyCommand::from(
                &mate_proto::domain::BodyCommand::default(),
            )),
            ..Default::default()
        };
        let bytes = mate_codec::encode(&cmd);
        let admitted = admit(&key(&keys.robot_cmd(2)), Some("mate.v1.Command"), &bytes).unwrap();
        assert_eq!(admitted.schema, "mate.v1.Command");
        assert_eq!(
            Some(admitted.tick),
            mate_codec::tick_of("mate.v1.Command", &bytes)
        );
        assert_eq!(admitted.message, Message::Command(cmd));
        assert_eq!(
            admit(
                &key(&keys.robot_cmd(2)),
                Some("mate.v1.Command"),
                &[0xff; 4]
            ),
            Err(Refusal::Malformed)
        );
        assert_eq!(
            admit(
                &key(&keys.control_episode()),
                Some("mate.v1.Command"),
                &bytes
            ),
            Err(Refusal::NoSchema)
        );
    }

    #[test]
    fn episode_ids_that_are_paths_are_refused() {
        let keys = Keys::new("s").unwrap();
        for id in ["../../etc/passwd", "a/b", "x y", &"e".repeat(65)] {
            let event = v1::Event {
                kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
                    episode_id: id.to_owned(),
                    ..Default::default()
                })),
                ..Default::default()
            };
            assert_eq!(
                admit(
                    &key(&keys.world_events()),
                    Some("mate.v1.Event"),
                    &mate_codec::encode(&event)
                ),
                Err(Refusal::OutOfBounds),
                "{id}"
            );
        }
    }

    fn keys_strategy() -> impl Strategy<Value = String> {
        let k = Keys::new("s").unwrap();
        let fixed = vec![
            k.tick(),
            k.robot_cmd(0),
            k.robot_state(0),
            k.camera(0, "head").unwrap(),
            k.camera_calibration(0, "head").unwrap(),
            k.world_state(),
            k.world_events(),
            k.control_episode(),
            k.recording_status(),
            k.eais_manifest(),
        ];
        prop_oneof![
            4 => proptest::sample::select(fixed),
            1 => "mate/v1/s/[a-z0-9/]{0,24}",
        ]
    }

    fn tag_strategy() -> impl Strategy<Value = Option<String>> {
        let schemas = [
            "mate.v1.Tick",
            "mate.v1.Command",
            "mate.v1.RobotState",
            "mate.v1.CameraFrame",
            "mate.v1.CameraCalibration",
            "mate.v1.WorldState",
            "mate.v1.Event",
        ]
        .map(str::to_owned)
        .to_vec();
        prop_oneof![
            6 => proptest::sample::select(schemas).prop_map(Some),
            1 => Just(None),
            1 => ".{0,20}".prop_map(Some),
        ]
    }

    fn payload_strategy() -> impl Strategy<Value = Vec<u8>> {
        let frame = (
            any::<u64>(),
            prop_oneof![Just("mono8"), Just("rgb8"), Just("jpeg"), Just("")],
            any::<u32>(),
            any::<u32>(),
            proptest::collection::vec(any::<u8>(), 0..64),
        )
            .prop_map(|(tick, format, width, height, data)| {
                mate_codec::encode(&v1::CameraFrame {
                    tick,
                    camera: "head".into(),
                    format: format.into(),
                    width: width % 64,
                    height: height % 64,
                    data,
                    ..Default::default()
                })
            });
        let huge_frame = (any::<u32>(), any::<u32>()).prop_map(|(width, height)| {
            mate_codec::encode(&v1::CameraFrame {
                camera: "head".into(),
                format: "rgb8".into(),
                width,
                height,
                data: vec![0; 12],
                ..Default::default()
            })
        });
        let start = (any::<u64>(), "[a-z./]{0,8}").prop_map(|(planned_ticks, id)| {
            mate_codec::encode(&v1::Event {
                kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
                    episode_id: id,
                    planned_ticks,
                    ..Default::default()
                })),
                ..Default::default()
            })
        });
        prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..256),
            frame,
            huge_frame,
            start,
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(4_000),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// The sample decode path end to end: admission, then the derived Foxglove view of
        /// what was admitted. Nothing panics; everything admitted is within bounds.
        #[test]
        fn fuzz_sample_admission(
            key in keys_strategy(),
            tag in tag_strategy(),
            payload in payload_strategy(),
        ) {
            let Ok(parsed) = mate_keyspace::parse(&key) else { return Ok(()); };
            if let Ok(admitted) = admit(&parsed.key, tag.as_deref(), &payload) {
                prop_assert_eq!(Some(admitted.schema), parsed.key.schema());
                prop_assert!(admitted.tick <= MAX_EPISODE_TICKS);
                match &admitted.message {
                    Message::CameraFrame(frame) => {
                        prop_assert!(frame.width <= MAX_IMAGE_SIDE_PX);
                        let _ = crate::foxglove_view::image(frame, admitted.tick);
                    }
                    Message::WorldState(world) => {
                        let _ = crate::foxglove_view::transforms(world);
                        let _ = crate::foxglove_view::scene(world, &[]);
                    }
                    _ => {}
                }
            }
        }
    }
}
