//! Every Zenoh key expression of the MATE mesh, declared once.
//!
//! Services build keys with the functions of [`Keys`] and classify incoming keys with [`parse`];
//! no key string is formatted anywhere else. Each key's doc line names its payload, its one
//! publisher and its delivery. Planes live under separate prefixes (`clock`, `robot`, `world`,
//! `control`, `alive`, `eais`, `recording`, `render`) so that access-control rules and
//! subscriptions can select a plane with one expression. Data keys never contain `@` (Zenoh
//! reserves it for its own and zenoh-ext's chunks).

use std::fmt;

/// The root of every key of protocol version 1.
pub const ROOT: &str = "mate/v1";

/// Why an identifier or a key is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// A session, worker or camera id that cannot be one key chunk.
    #[error("invalid {what} `{value}`: use 1-64 characters of [A-Za-z0-9_.-]")]
    InvalidId {
        /// What the id names.
        what: &'static str,
        /// The refused value.
        value: String,
    },
    /// A key that is not one of the mesh's.
    #[error("`{0}` is not a mate/v1 key")]
    Unknown(String),
}

fn valid_chunk(value: &str) -> bool {
    !value.is_empty()
        && value.len() <= 64
        && value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
}

/// Checks that `value` can stand as one key chunk (no `/`, `*`, `$`, `#`, `?`, `@`).
pub fn check_id(what: &'static str, value: &str) -> Result<(), KeyError> {
    if valid_chunk(value) {
        Ok(())
    } else {
        Err(KeyError::InvalidId {
            what,
            value: value.to_owned(),
        })
    }
}

/// Who holds a liveliness token under `alive/{role}/{id}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The physics authority (one per session).
    Authority,
    /// An operator gateway (one per operator).
    Gateway,
    /// A renderer worker of the pool.
    Renderer,
    /// The recorder.
    Recorder,
    /// The EAIS worker.
    Eais,
}

impl Role {
    /// Every role, in a fixed order.
    pub const ALL: [Role; 5] = [
        Role::Authority,
        Role::Gateway,
        Role::Renderer,
        Role::Recorder,
        Role::Eais,
    ];

    /// The role's key chunk.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Authority => "authority",
            Role::Gateway => "gateway",
            Role::Renderer => "renderer",
            Role::Recorder => "recorder",
            Role::Eais => "eais",
        }
    }

    fn from_chunk(chunk: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.as_str() == chunk)
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The keys of one session. Construct with [`Keys::new`], which validates the session id.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
    session: String,
}

impl Keys {
    /// Keys of session `session`.
    pub fn new(session: &str) -> Result<Self, KeyError> {
        check_id("session id", session)?;
        Ok(Self {
            prefix: format!("{ROOT}/{session}"),
            session: session.to_owned(),
        })
    }

    /// The session id.
    pub fn session(&self) -> &str {
        &self.session
    }

    /// `mate/v1/{s}/**`: everything of the session (recorder, monitors).
    pub fn everything(&self) -> String {
        format!("{}/**", self.prefix)
    }

    /// `clock/tick` — `mate.v1.Tick`, authority → all, reliable, one per tick.
    pub fn tick(&self) -> String {
        format!("{}/clock/tick", self.prefix)
    }

    /// `robot/{r}/cmd` — `mate.v1.Command`, gateway r → authority, reliable, one per tick.
    pub fn robot_cmd(&self, robot: u32) -> String {
        format!("{}/robot/{robot}/cmd", self.prefix)
    }

    /// `robot/*/cmd`: every robot's commands (the authority's subscription).
    pub fn robot_cmd_all(&self) -> String {
        format!("{}/robot/*/cmd", self.prefix)
    }

    /// `robot/{r}/state` — `mate.v1.RobotState`, authority → all, reliable, one per tick.
    pub fn robot_state(&self, robot: u32) -> String {
        format!("{}/robot/{robot}/state", self.prefix)
    }

    /// `robot/*/state`: every robot's state.
    pub fn robot_state_all(&self) -> String {
        format!("{}/robot/*/state", self.prefix)
    }

    /// `robot/{r}/camera/{name}` — `mate.v1.CameraFrame`, renderer → gateway r and recorder.
    pub fn camera(&self, robot: u32, camera: &str) -> Result<String, KeyError> {
        check_id("camera name", camera)?;
        Ok(format!("{}/robot/{robot}/camera/{camera}", self.prefix))
    }

    /// `robot/{r}/camera/*`: every camera stream of one robot (its operator console).
    pub fn robot_cameras(&self, robot: u32) -> String {
        format!("{}/robot/{robot}/camera/*", self.prefix)
    }

    /// `robot/{r}/calibration/{name}` — `mate.v1.CameraCalibration`, renderer → all, reliable,
    /// once a second per rendered stream: how to read the frames of `robot/{r}/camera/{name}`.
    pub fn camera_calibration(&self, robot: u32, camera: &str) -> Result<String, KeyError> {
        check_id("camera name", camera)?;
        Ok(format!(
            "{}/robot/{robot}/calibration/{camera}",
            self.prefix
        ))
    }

    /// `robot/{r}/policy/obs` — `mate.v1.PolicyObservation`, gateway r → the policy driving
    /// robot r, reliable, one per tick the gateway must answer (the policy protocol).
    pub fn policy_observation(&self, robot: u32) -> String {
        format!("{}/robot/{robot}/policy/obs", self.prefix)
    }

    /// `robot/{r}/policy/action` — `mate.v1.PolicyAction`, the policy driving robot r →
    /// gateway r, reliable, one action or action chunk per observation.
    pub fn policy_action(&self, robot: u32) -> String {
        format!("{}/robot/{robot}/policy/action", self.prefix)
    }

    /// `robot/*/camera/*`: every camera stream.
    pub fn camera_all(&self) -> String {
        format!("{}/robot/*/camera/*", self.prefix)
    }

    /// `robot/*/calibration/*`: every camera calibration of the session (the renderer pool's
    /// other output, beside [`Keys::camera_all`]).
    pub fn calibration_all(&self) -> String {
        format!("{}/robot/*/calibration/*", self.prefix)
    }

    /// `world/state` — `mate.v1.WorldState`, authority → all, reliable, one per tick.
    pub fn world_state(&self) -> String {
        format!("{}/world/state", self.prefix)
    }

    /// `world/events` — `mate.v1.Event`, authority → all, reliable.
    pub fn world_events(&self) -> String {
        format!("{}/world/events", self.prefix)
    }

    /// `control/claim/*` — the authority's claim queryable, over every robot's claim key.
    pub fn control_claim(&self) -> String {
        format!("{}/control/claim/*", self.prefix)
    }

    /// `control/claim/{r}` — queryable of the authority: `ClaimRequest` for robot `r` →
    /// `ClaimReply`. The robot is in the key so that a router's access control can let each
    /// gateway claim only its own robot; the authority refuses a request whose robot differs.
    pub fn control_claim_robot(&self, robot: u32) -> String {
        format!("{}/control/claim/{robot}", self.prefix)
    }

    /// `control/leave/*` — the authority's leave queryable, over every robot's leave key.
    pub fn control_leave(&self) -> String {
        format!("{}/control/leave/*", self.prefix)
    }

    /// `control/leave/{r}` — queryable of the authority: `LeaveRequest` for robot `r` →
    /// `LeaveReply` (per robot for the same reason as the claim).
    pub fn control_leave_robot(&self, robot: u32) -> String {
        format!("{}/control/leave/{robot}", self.prefix)
    }

    /// `control/episode` — queryable of the authority: `EpisodeControl` → `EpisodeControlReply`.
    pub fn control_episode(&self) -> String {
        format!("{}/control/episode", self.prefix)
    }

    /// `control/scene` — queryable of the authority: (empty) → `SceneDescription`.
    pub fn control_scene(&self) -> String {
        format!("{}/control/scene", self.prefix)
    }

    /// `control/clock` — queryable of the authority: `ClockSyncRequest` → `ClockSyncReply`.
    pub fn control_clock(&self) -> String {
        format!("{}/control/clock", self.prefix)
    }

    /// `control/history` — queryable of the authority: `HistoryRequest` → `HistoryReply`.
    pub fn control_history(&self) -> String {
        format!("{}/control/history", self.prefix)
    }

    /// `recording/status` — `mate.v1.RecorderStatus`, recorder → all, once a second.
    pub fn recording_status(&self) -> String {
        format!("{}/recording/status", self.prefix)
    }

    /// `render/lease/{id}` — queryable of renderer worker `id`: `RenderLease` → `RenderedChunk`
    /// (or an error reply). Only the offline re-render's coordinator (`mate render --pool`)
    /// queries it; only worker `id` declares it and replies on it.
    pub fn render_lease(&self, worker: &str) -> Result<String, KeyError> {
        check_id("worker id", worker)?;
        Ok(format!("{}/render/lease/{worker}", self.prefix))
    }

    /// `render/lease/*`: every worker's lease queryable (access control of the pool).
    pub fn render_lease_all(&self) -> String {
        format!("{}/render/lease/*", self.prefix)
    }

    /// `alive/{role}/{id}` — liveliness token of one service instance.
    pub fn alive(&self, role: Role, id: &str) -> Result<String, KeyError> {
        check_id("service id", id)?;
        Ok(format!("{}/alive/{role}/{id}", self.prefix))
    }

    /// `alive/{role}/*`: every live instance of a role.
    pub fn alive_role(&self, role: Role) -> String {
        format!("{}/alive/{role}/*", self.prefix)
    }

    /// `recording/{episode}/closed` — `mate.v1.EpisodeClosed`, recorder → all, reliable.
    pub fn recording_closed(&self, episode: &str) -> Result<String, KeyError> {
        check_id("episode id", episode)?;
        Ok(format!("{}/recording/{episode}/closed", self.prefix))
    }

    /// `recording/*/closed`: every closed-episode notice.
    pub fn recording_closed_all(&self) -> String {
        format!("{}/recording/*/closed", self.prefix)
    }

    /// `eais/manifest` — `mate.v1.SamplingManifest`, EAIS worker → all, reliable.
    pub fn eais_manifest(&self) -> String {
        format!("{}/eais/manifest", self.prefix)
    }
}

/// A key of the mesh, classified.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Key {
    /// `clock/tick`.
    Tick,
    /// `robot/{r}/cmd`.
    RobotCmd(u32),
    /// `robot/{r}/state`.
    RobotState(u32),
    /// `robot/{r}/camera/{name}`.
    Camera(u32, String),
    /// `robot/{r}/calibration/{name}`.
    CameraCalibration(u32, String),
    /// `robot/{r}/policy/obs`.
    PolicyObservation(u32),
    /// `robot/{r}/policy/action`.
    PolicyAction(u32),
    /// `world/state`.
    WorldState,
    /// `world/events`.
    WorldEvents,
    /// `control/{name}`.
    Control(String),
    /// `control/{name}/{r}`: a per-robot control key (`claim`, `leave`).
    ControlRobot(String, u32),
    /// `alive/{role}/{id}`.
    Alive(Role, String),
    /// `recording/{episode}/closed`.
    RecordingClosed(String),
    /// `eais/manifest`.
    EaisManifest,
    /// `recording/status`.
    RecordingStatus,
    /// `render/lease/{id}`.
    RenderLease(String),
}

/// A parsed key: its session and what it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParsedKey {
    /// Session id.
    pub session: String,
    /// The key's kind.
    pub key: Key,
}

fn robot_index(chunk: &str) -> Option<u32> {
    // Canonical decimal only: "01" or "+1" would alias robot 1 under a different key.
    if chunk == "0" || (!chunk.starts_with('0') && chunk.bytes().all(|b| b.is_ascii_digit())) {
        chunk.parse().ok()
    } else {
        None
    }
}

/// Classifies a concrete key (no wildcards).
pub fn parse(key: &str) -> Result<ParsedKey, KeyError> {
    let unknown = || KeyError::Unknown(key.to_owned());
    let rest = key
        .strip_prefix(ROOT)
        .and_then(|r| r.strip_prefix('/'))
        .ok_or_else(unknown)?;
    let chunks: Vec<&str> = rest.split('/').collect();
    let (session, tail) = chunks.split_first().ok_or_else(unknown)?;
    if !valid_chunk(session) {
        return Err(unknown());
    }
    let parsed = parse_tail(tail).ok_or_else(unknown)?;
    Ok(ParsedKey {
        session: (*session).to_owned(),
        key: parsed,
    })
}

/// Classifies a recording's channel topic: a key without its `mate/v1/{session}` prefix
/// (`/robot/0/cmd`). Derived topics (`/foxglove/...`) and anything else are `None`.
pub fn parse_topic(topic: &str) -> Option<Key> {
    let tail: Vec<&str> = topic.strip_prefix('/')?.split('/').collect();
    parse_tail(&tail)
}

fn parse_tail(tail: &[&str]) -> Option<Key> {
    Some(match tail {
        ["clock", "tick"] => Key::Tick,
        ["robot", r, "cmd"] => Key::RobotCmd(robot_index(r)?),
        ["robot", r, "state"] => Key::RobotState(robot_index(r)?),
        ["robot", r, "camera", name] if valid_chunk(name) => {
            Key::Camera(robot_index(r)?, (*name).to_owned())
        }
        ["robot", r, "calibration", name] if valid_chunk(name) => {
            Key::CameraCalibration(robot_index(r)?, (*name).to_owned())
        }
        ["robot", r, "policy", "obs"] => Key::PolicyObservation(robot_index(r)?),
        ["robot", r, "policy", "action"] => Key::PolicyAction(robot_index(r)?),
        ["world", "state"] => Key::WorldState,
        ["world", "events"] => Key::WorldEvents,
        ["control", name] if valid_chunk(name) => Key::Control((*name).to_owned()),
        ["control", name, r] if valid_chunk(name) => {
            Key::ControlRobot((*name).to_owned(), robot_index(r)?)
        }
        ["alive", role, id] if valid_chunk(id) => {
            Key::Alive(Role::from_chunk(role)?, (*id).to_owned())
        }
        ["recording", episode, "closed"] if valid_chunk(episode) => {
            Key::RecordingClosed((*episode).to_owned())
        }
        ["eais", "manifest"] => Key::EaisManifest,
        ["recording", "status"] => Key::RecordingStatus,
        ["render", "lease", id] if valid_chunk(id) => Key::RenderLease((*id).to_owned()),
        _ => return None,
    })
}

impl Key {
    /// The one schema (fully qualified `mate.v1` message name) of every sample put on this key;
    /// `None` for keys that carry no put (queryables, liveliness tokens). The schema belongs to
    /// the key, not to the sample: a reader decodes by it and refuses a sample tagged with
    /// another, so a publisher allowed on one key cannot pass off another key's message there.
    pub fn schema(&self) -> Option<&'static str> {
        Some(match self {
            Key::Tick => "mate.v1.Tick",
            Key::RobotCmd(_) => "mate.v1.Command",
            Key::RobotState(_) => "mate.v1.RobotState",
            Key::Camera(..) => "mate.v1.CameraFrame",
            Key::CameraCalibration(..) => "mate.v1.CameraCalibration",
            Key::PolicyObservation(_) => "mate.v1.PolicyObservation",
            Key::PolicyAction(_) => "mate.v1.PolicyAction",
            Key::WorldState => "mate.v1.WorldState",
            Key::WorldEvents => "mate.v1.Event",
            Key::RecordingClosed(_) => "mate.v1.EpisodeClosed",
            Key::RecordingStatus => "mate.v1.RecorderStatus",
            Key::EaisManifest => "mate.v1.SamplingManifest",
            Key::Control(_) | Key::ControlRobot(..) | Key::Alive(..) | Key::RenderLease(_) => {
                return None;
            }
        })
    }
}

/// The one schema of what is put on `key` ([`Key::schema`]).
pub fn schema_of(key: &ParsedKey) -> Option<&'static str> {
    key.key.schema()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn every_builder_round_trips_through_parse() {
        let k = Keys::new("s1").unwrap();
        let cases = [
            (k.tick(), Key::Tick),
            (k.robot_cmd(3), Key::RobotCmd(3)),
            (k.robot_state(0), Key::RobotState(0)),
            (
                k.camera(1, "head_stereo").unwrap(),
                Key::Camera(1, "head_stereo".into()),
            ),
            (
                k.camera_calibration(1, "head_stereo").unwrap(),
                Key::CameraCalibration(1, "head_stereo".into()),
            ),
            (k.policy_observation(2), Key::PolicyObservation(2)),
            (k.policy_action(2), Key::PolicyAction(2)),
            (k.world_state(), Key::WorldState),
            (k.world_events(), Key::WorldEvents),
            (
                k.control_claim_robot(3),
                Key::ControlRobot("claim".into(), 3),
            ),
            (
                k.control_leave_robot(0),
                Key::ControlRobot("leave".into(), 0),
            ),
            (k.control_episode(), Key::Control("episode".into())),
            (k.control_scene(), Key::Control("scene".into())),
            (k.control_clock(), Key::Control("clock".into())),
            (k.control_history(), Key::Control("history".into())),
            (k.recording_status(), Key::RecordingStatus),
            (
                k.alive(Role::Renderer, "r-2").unwrap(),
                Key::Alive(Role::Renderer, "r-2".into()),
            ),
            (
                k.recording_closed("ep-1").unwrap(),
                Key::RecordingClosed("ep-1".into()),
            ),
            (k.eais_manifest(), Key::EaisManifest),
            (
                k.render_lease("r-2").unwrap(),
                Key::RenderLease("r-2".into()),
            ),
        ];
        for (key, expected) in cases {
            assert!(!key.contains('@'), "{key}");
            let parsed = parse(&key).unwrap();
            assert_eq!(parsed.session, "s1");
            assert_eq!(parsed.key, expected, "{key}");
        }
    }

    #[test]
    fn every_data_key_has_one_fixed_schema() {
        let k = Keys::new("s1").unwrap();
        let cases = [
            (k.tick(), Some("mate.v1.Tick")),
            (k.robot_cmd(0), Some("mate.v1.Command")),
            (k.robot_state(2), Some("mate.v1.RobotState")),
            (k.camera(1, "head").unwrap(), Some("mate.v1.CameraFrame")),
            (
                k.camera_calibration(1, "head").unwrap(),
                Some("mate.v1.CameraCalibration"),
            ),
            (k.policy_observation(0), Some("mate.v1.PolicyObservation")),
            (k.policy_action(0), Some("mate.v1.PolicyAction")),
            (k.world_state(), Some("mate.v1.WorldState")),
            (k.world_events(), Some("mate.v1.Event")),
            (
                k.recording_closed("ep").unwrap(),
                Some("mate.v1.EpisodeClosed"),
            ),
            (k.recording_status(), Some("mate.v1.RecorderStatus")),
            (k.eais_manifest(), Some("mate.v1.SamplingManifest")),
            (k.control_episode(), None),
            (k.control_claim_robot(0), None),
            (k.alive(Role::Gateway, "g").unwrap(), None),
            (k.render_lease("r").unwrap(), None),
        ];
        for (key, schema) in cases {
            let parsed = parse(&key).unwrap();
            assert_eq!(schema_of(&parsed), schema, "{key}");
            let topic = key.strip_prefix("mate/v1/s1").unwrap();
            assert_eq!(parse_topic(topic), Some(parsed.key), "{topic}");
        }
        assert_eq!(parse_topic("/foxglove/tf"), None);
        assert_eq!(parse_topic("robot/0/cmd"), None);
    }

    #[test]
    fn hostile_ids_are_refused() {
        for bad in ["", "a/b", "*", "**", "a@b", "$x", "a b", &"x".repeat(65)] {
            assert!(Keys::new(bad).is_err(), "{bad:?}");
        }
        let k = Keys::new("s").unwrap();
        assert!(k.camera(0, "../x").is_err());
        assert!(k.alive(Role::Gateway, "@adv").is_err());
    }

    #[test]
    fn non_canonical_robot_indices_do_not_parse() {
        for key in [
            "mate/v1/s/robot/01/cmd",
            "mate/v1/s/robot/+1/cmd",
            "mate/v1/s/robot/x/cmd",
            "mate/v1/s/robot/99999999999/cmd",
        ] {
            assert!(parse(key).is_err(), "{key}");
        }
        assert_eq!(
            parse("mate/v1/s/robot/0/cmd").unwrap().key,
            Key::RobotCmd(0)
        );
    }

    #[test]
    fn foreign_keys_do_not_parse() {
        for key in [
            "mate/v2/s/clock/tick",
            "other/v1/s/clock/tick",
            "mate/v1/s/clock",
            "mate/v1/s/alive/boss/x",
        ] {
            assert!(parse(key).is_err(), "{key}");
        }
    }
}
