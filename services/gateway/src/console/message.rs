//! The browser's messages, parsed and bounded before anything acts on them.
//!
//! A text message is one JSON object tagged by `type` (see the [module docs](super)); anything
//! else (not JSON, another shape, an unknown type or action, a number out of its range, more
//! than [`MAX_MESSAGE_BYTES`]) is refused with a reason and counted, never acted on. JSON has no
//! NaN or infinity; the bounds below keep the finite numbers it has where the retargeter and
//! the authority expect them (a `ticks` of 2^64 − 1 once reached the recorder's allocator).

use serde::Deserialize;

use crate::retarget::{DesktopInput, XrFrame, XrPose};

/// The longest text message the console reads (bytes); the socket refuses longer frames.
/// A desktop message is ~200 bytes, an XR frame ~600.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024;

/// The most ticks an episode started from the console may plan (2^22, 23 hours at 50 Hz; the
/// recorder follows no more).
pub const MAX_EPISODE_TICKS: u64 = 1 << 22;

/// Largest magnitude of an input axis or hand closure; the retargeter clamps to [−1, 1] (or
/// [0, 1]), this only refuses what no page sends (a gamepad adds to the keys, so up to 2).
const MAX_AXIS: f64 = 4.0;

/// Largest distance of an XR pose from the reference space's origin (m).
const MAX_XR_POSITION_M: f64 = 100.0;

/// How far an XR quaternion's norm may be from 1 (browsers send unit quaternions).
const QUATERNION_NORM_SLACK: f64 = 0.1;

/// An episode control the console accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeAction {
    /// Toggle "ready" (start is refused until then).
    Ready,
    /// Start a realtime episode.
    Start,
    /// Stop the running episode.
    Stop,
    /// Stop it as "discarded by operator".
    Discard,
    /// Reset the world.
    Reset,
}

impl EpisodeAction {
    /// The action's name on the wire.
    pub fn name(self) -> &'static str {
        match self {
            EpisodeAction::Ready => "ready",
            EpisodeAction::Start => "start",
            EpisodeAction::Stop => "stop",
            EpisodeAction::Discard => "discard",
            EpisodeAction::Reset => "reset",
        }
    }
}

/// A browser message that parsed and is within bounds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ClientMessage {
    /// Keyboard or gamepad input.
    Desktop(DesktopInput),
    /// One XR frame.
    Xr(XrFrame),
    /// Re-pair the operator's and the robot's poses.
    Calibrate,
    /// Ask for the driver role (granted when free).
    Drive,
    /// An episode control.
    Episode {
        /// What to do.
        action: EpisodeAction,
        /// Planned ticks of a start (0: until stopped), at most [`MAX_EPISODE_TICKS`].
        #[serde(default)]
        ticks: u64,
        /// Seed of a start or reset.
        #[serde(default)]
        seed: u64,
    },
}

impl ClientMessage {
    /// Whether only the driver may send it.
    pub fn drives(&self) -> bool {
        !matches!(self, ClientMessage::Drive)
    }
}

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Malformed {
    /// Longer than [`MAX_MESSAGE_BYTES`].
    #[error("message of {0} bytes is longer than the console reads")]
    TooLong(usize),
    /// Not a message of the console's protocol.
    #[error("not a console message: {0}")]
    Json(String),
    /// A value out of its range.
    #[error("{0} out of range")]
    OutOfRange(&'static str),
}

/// Parses one text message and checks every number it carries.
pub fn parse(text: &str) -> Result<ClientMessage, Malformed> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(Malformed::TooLong(text.len()));
    }
    let message: ClientMessage =
        serde_json::from_str(text).map_err(|e| Malformed::Json(e.to_string()))?;
    check(&message)?;
    Ok(message)
}

fn check(message: &ClientMessage) -> Result<(), Malformed> {
    match message {
        ClientMessage::Desktop(d) => {
            axes("base", &d.base)?;
            axes("left_arm", &d.left_arm)?;
            axes("right_arm", &d.right_arm)?;
            axes("grip", &[d.left_grip, d.right_grip])
        }
        ClientMessage::Xr(x) => {
            axes("base", &x.base)?;
            axes("grip", &[x.left_grip, x.right_grip])?;
            for (name, pose) in [("head", &x.head), ("left", &x.left), ("right", &x.right)] {
                if let Some(pose) = pose {
                    xr_pose(name, pose)?;
                }
            }
            Ok(())
        }
        ClientMessage::Episode { ticks, .. } if *ticks > MAX_EPISODE_TICKS => {
            Err(Malformed::OutOfRange("ticks"))
        }
        ClientMessage::Calibrate | ClientMessage::Drive | ClientMessage::Episode { .. } => Ok(()),
    }
}

fn axes(name: &'static str, values: &[f64]) -> Result<(), Malformed> {
    if values.iter().all(|v| v.is_finite() && v.abs() <= MAX_AXIS) {
        Ok(())
    } else {
        Err(Malformed::OutOfRange(name))
    }
}

fn xr_pose(name: &'static str, pose: &XrPose) -> Result<(), Malformed> {
    let position_ok = pose.p.iter().all(|v| v.is_finite())
        && pose.p.iter().map(|v| v * v).sum::<f64>().sqrt() <= MAX_XR_POSITION_M;
    let norm = pose.q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let orientation_ok = pose.q.iter().all(|v| v.is_finite() && v.abs() <= 1.5)
        && (norm - 1.0).abs() <= QUATERNION_NORM_SLACK;
    if position_ok && orientation_ok {
        Ok(())
    } else {
        Err(Malformed::OutOfRange(name))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::retarget::{RetargetConfig, Retargeter};
    use proptest::prelude::*;

    const DESKTOP: &str = r#"{"type":"desktop","base":[1,0,0],"left_arm":[0,0,0],"right_arm":[0,0,0],"left_grip":0,"right_grip":0,"recenter":false}"#;
    const XR: &str = r#"{"type":"xr","head":{"p":[0,1.6,0],"q":[0,0,0,1]},"left":{"p":[-0.2,1.2,-0.3],"q":[0,0,0,1]},"right":null,"left_grip":1,"right_grip":0,"base":[0,0,0]}"#;

    #[test]
    fn what_the_page_sends_parses() {
        assert!(matches!(parse(DESKTOP), Ok(ClientMessage::Desktop(_))));
        assert!(matches!(parse(XR), Ok(ClientMessage::Xr(_))));
        assert_eq!(
            parse(r#"{"type":"calibrate"}"#),
            Ok(ClientMessage::Calibrate)
        );
        assert_eq!(parse(r#"{"type":"drive"}"#), Ok(ClientMessage::Drive));
        assert_eq!(
            parse(r#"{"type":"episode","action":"start","ticks":1500,"seed":3}"#),
            Ok(ClientMessage::Episode {
                action: EpisodeAction::Start,
                ticks: 1500,
                seed: 3
            })
        );
        assert_eq!(
            parse(r#"{"type":"episode","action":"stop"}"#),
            Ok(ClientMessage::Episode {
                action: EpisodeAction::Stop,
                ticks: 0,
                seed: 0
            })
        );
    }

    /// Regression (issue 18, items 2 and 5): the console passed any `ticks` on to the
    /// authority's `EpisodeStart`, and the recorder preallocated that many entries.
    #[test]
    fn an_episode_of_2_pow_64_ticks_is_refused() {
        let text = format!(
            r#"{{"type":"episode","action":"start","ticks":{},"seed":0}}"#,
            u64::MAX
        );
        assert_eq!(parse(&text), Err(Malformed::OutOfRange("ticks")));
        let at_bound =
            format!(r#"{{"type":"episode","action":"start","ticks":{MAX_EPISODE_TICKS}}}"#);
        assert!(parse(&at_bound).is_ok());
    }

    /// Regression: an unknown action was answered "unknown action" only after it had been
    /// accepted as a message; now it is refused as malformed.
    #[test]
    fn an_unknown_action_is_malformed() {
        assert!(matches!(
            parse(r#"{"type":"episode","action":"delete_everything"}"#),
            Err(Malformed::Json(_))
        ));
    }

    /// Regression: numbers JSON can carry but no page sends (a pose a light-year away, a
    /// quaternion of norm 10^300 that normalizes to zeros, an axis of 10^308) reached the IK.
    #[test]
    fn numbers_out_of_their_range_are_refused() {
        let huge_axis = DESKTOP.replace("[1,0,0]", "[1e308,0,0]");
        assert_eq!(parse(&huge_axis), Err(Malformed::OutOfRange("base")));
        let far = XR.replace("[0,1.6,0]", "[9.4e15,1.6,0]");
        assert_eq!(parse(&far), Err(Malformed::OutOfRange("head")));
        let huge_q = XR.replace(
            r#""q":[0,0,0,1]},"left""#,
            r#""q":[1e300,1e300,0,0]},"left""#,
        );
        assert_eq!(parse(&huge_q), Err(Malformed::OutOfRange("head")));
        let zero_q = XR.replace(r#""q":[0,0,0,1]},"right""#, r#""q":[0,0,0,0]},"right""#);
        assert_eq!(parse(&zero_q), Err(Malformed::OutOfRange("left")));
        let grip = DESKTOP.replace(r#""left_grip":0"#, r#""left_grip":-7"#);
        assert_eq!(parse(&grip), Err(Malformed::OutOfRange("grip")));
    }

    #[test]
    fn structurally_wrong_json_is_refused() {
        for text in [
            "",
            "null",
            "[]",
            "42",
            "\"desktop\"",
            "{}",
            r#"{"type":"nope"}"#,
            r#"{"type":7}"#,
            r#"{"type":"desktop"}"#,
            r#"{"type":"desktop","base":[1,0]}"#,
            r#"{"type":"desktop","base":"fast"}"#,
            r#"{"type":"episode"}"#,
            r#"{"type":"episode","action":"start","ticks":-1}"#,
            r#"{"type":"episode","action":"start","ticks":1.5}"#,
            r#"{"type":"episode","action":"start","ticks":18446744073709551616}"#,
            r#"{"type":"xr","head":{"p":[0,0,0]}}"#,
            r#"{"type":"calibrate""#,
            &format!("{}{}", "[".repeat(10_000), "]".repeat(10_000)),
            &format!(
                r#"{{"type":"desktop","pad":"{}"}}"#,
                "x".repeat(MAX_MESSAGE_BYTES)
            ),
        ] {
            assert!(parse(text).is_err(), "{:.80}", text);
        }
    }

    /// Structurally plausible messages: right keys, any JSON values in them.
    fn json_value() -> impl Strategy<Value = serde_json::Value> {
        let leaf = prop_oneof![
            Just(serde_json::Value::Null),
            any::<bool>().prop_map(serde_json::Value::from),
            any::<i64>().prop_map(serde_json::Value::from),
            any::<u64>().prop_map(serde_json::Value::from),
            any::<f64>().prop_map(serde_json::Value::from),
            prop_oneof![Just(0.0), Just(1.0), Just(-1.0), Just(1e308), Just(-1e-308)]
                .prop_map(serde_json::Value::from),
            "[a-z_]{0,12}".prop_map(serde_json::Value::from),
        ];
        leaf.prop_recursive(4, 32, 6, |inner| {
            prop_oneof![
                proptest::collection::vec(inner.clone(), 0..6).prop_map(serde_json::Value::from),
                proptest::collection::btree_map(
                    prop_oneof![
                        Just("p".to_owned()),
                        Just("q".to_owned()),
                        "[a-z]{1,6}".prop_map(String::from)
                    ],
                    inner,
                    0..4
                )
                .prop_map(|m| serde_json::Value::Object(m.into_iter().collect())),
            ]
        })
    }

    fn message_json() -> impl Strategy<Value = String> {
        let types = prop_oneof![
            Just("desktop"),
            Just("xr"),
            Just("calibrate"),
            Just("drive"),
            Just("episode"),
            Just("Desktop"),
            Just(""),
        ];
        let fields = proptest::collection::btree_map(
            prop_oneof![
                Just("base"),
                Just("left_arm"),
                Just("right_arm"),
                Just("left_grip"),
                Just("right_grip"),
                Just("recenter"),
                Just("head"),
                Just("left"),
                Just("right"),
                Just("action"),
                Just("ticks"),
                Just("seed"),
            ],
            json_value(),
            0..12,
        );
        (types, fields).prop_map(|(t, fields)| {
            let mut object = serde_json::Map::new();
            object.insert("type".into(), t.into());
            for (k, v) in fields {
                object.insert(k.into(), v);
            }
            serde_json::Value::Object(object).to_string()
        })
    }

    fn finite(cmd: &mate_proto::domain::BodyCommand) -> bool {
        [
            cmd.base_vx_mps,
            cmd.base_vy_mps,
            cmd.base_yaw_rate_radps,
            cmd.base_height_m,
            cmd.torso_roll_rad,
            cmd.torso_pitch_rad,
        ]
        .iter()
        .chain(&cmd.body_target_rad)
        .chain(&cmd.body_velocity_radps)
        .chain(&cmd.hand_target_rad)
        .all(|v| v.is_finite())
    }

    thread_local! {
        // One retargeter for every case of a thread: what one accepted message leaves in its
        // state (calibration, warm start) must not spoil the next.
        static RETARGETER: std::cell::RefCell<Retargeter> = std::cell::RefCell::new(
            Retargeter::new(RetargetConfig::default(), mate_proto::DEFAULT_PERIOD_SECS)
                .expect("retargeter"),
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(4_000),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// Any string: parsing never panics, and whatever parses is within bounds.
        #[test]
        fn fuzz_parse_any_string(text in any::<String>()) {
            if let Ok(message) = parse(&text) {
                prop_assert!(check(&message).is_ok());
            }
        }

        /// Any bytes, as the socket's lossy text would give them.
        #[test]
        fn fuzz_parse_any_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let _ = parse(&String::from_utf8_lossy(&bytes));
        }

        /// Right keys, wrong values: refused or within bounds, and what is accepted is valid
        /// input for the retargeter, whose commands stay finite.
        #[test]
        fn fuzz_parse_structurally_wrong_json(text in message_json()) {
            if let Ok(message) = parse(&text) {
                prop_assert!(check(&message).is_ok());
                let cmd = RETARGETER.with_borrow_mut(|r| match &message {
                    ClientMessage::Desktop(d) => r.desktop(d).0,
                    ClientMessage::Xr(x) => r.xr(x).0,
                    ClientMessage::Calibrate => {
                        r.recalibrate();
                        r.hold().0
                    }
                    _ => r.hold().0,
                });
                prop_assert!(finite(&cmd), "{:?}", message);
            }
        }
    }
}
