//! Validated domain values converted from wire messages with `TryFrom`.
//!
//! A command that crosses the network is hostile until proven otherwise: every repeated field must
//! have its exact length and every number must be finite. Range clamping (joint limits, velocity
//! limits) is the world's business, since the limits live in the robot file.

use crate::v1;
use crate::{BODY_JOINTS, HAND_JOINTS};

/// Why a wire message does not convert into a domain value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DomainError {
    /// A required sub-message is absent.
    #[error("field `{field}` is missing")]
    Missing {
        /// The field's name.
        field: &'static str,
    },
    /// A repeated field has the wrong number of values.
    #[error("field `{field}` has {got} values, expected {expected}")]
    WrongLength {
        /// The field's name.
        field: &'static str,
        /// Values present.
        got: usize,
        /// Values required.
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("field `{field}` has a non-finite value at index {index}")]
    NonFinite {
        /// The field's name.
        field: &'static str,
        /// Index of the first bad value (0 for scalars).
        index: usize,
    },
    /// A quaternion that should be a unit quaternion is not one (its norm is off by more than
    /// [`UNIT_QUATERNION_TOLERANCE`]): normalizing a near-zero one would make NaN.
    #[error("field `{field}` is not a unit quaternion")]
    NotUnit {
        /// The field's name.
        field: &'static str,
    },
}

/// How far from 1 the norm of a wire quaternion that must be a unit quaternion may be.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-3;

/// A whole-body command whose every value is finite and every array complete.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyCommand {
    /// Base velocity forward in the heading frame (m/s).
    pub base_vx_mps: f64,
    /// Base velocity to the left in the heading frame (m/s).
    pub base_vy_mps: f64,
    /// Yaw rate about world z (rad/s).
    pub base_yaw_rate_radps: f64,
    /// Pelvis height above the floor (m).
    pub base_height_m: f64,
    /// Torso roll target (rad).
    pub torso_roll_rad: f64,
    /// Torso pitch target (rad).
    pub torso_pitch_rad: f64,
    /// Body joint position targets, SDK order (rad).
    pub body_target_rad: [f64; BODY_JOINTS],
    /// Body joint velocity feed-forward (rad/s).
    pub body_velocity_radps: [f64; BODY_JOINTS],
    /// Hand joint targets, left hand then right (rad).
    pub hand_target_rad: [f64; HAND_JOINTS],
}

impl Default for BodyCommand {
    fn default() -> Self {
        Self {
            base_vx_mps: 0.0,
            base_vy_mps: 0.0,
            base_yaw_rate_radps: 0.0,
            base_height_m: 0.0,
            torso_roll_rad: 0.0,
            torso_pitch_rad: 0.0,
            body_target_rad: [0.0; BODY_JOINTS],
            body_velocity_radps: [0.0; BODY_JOINTS],
            hand_target_rad: [0.0; HAND_JOINTS],
        }
    }
}

fn finite(field: &'static str, value: f64) -> Result<f64, DomainError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(DomainError::NonFinite { field, index: 0 })
    }
}

fn fixed<const N: usize>(
    field: &'static str,
    values: &[f64],
    empty_is_zero: bool,
) -> Result<[f64; N], DomainError> {
    if values.is_empty() && empty_is_zero {
        return Ok([0.0; N]);
    }
    if values.len() != N {
        return Err(DomainError::WrongLength {
            field,
            got: values.len(),
            expected: N,
        });
    }
    if let Some(index) = values.iter().position(|v| !v.is_finite()) {
        return Err(DomainError::NonFinite { field, index });
    }
    let mut out = [0.0; N];
    out.copy_from_slice(values);
    Ok(out)
}

impl TryFrom<&v1::WholeBodyCommand> for BodyCommand {
    type Error = DomainError;

    fn try_from(wire: &v1::WholeBodyCommand) -> Result<Self, Self::Error> {
        Ok(Self {
            base_vx_mps: finite("base_vx_mps", wire.base_vx_mps)?,
            base_vy_mps: finite("base_vy_mps", wire.base_vy_mps)?,
            base_yaw_rate_radps: finite("base_yaw_rate_radps", wire.base_yaw_rate_radps)?,
            base_height_m: finite("base_height_m", wire.base_height_m)?,
            torso_roll_rad: finite("torso_roll_rad", wire.torso_roll_rad)?,
            torso_pitch_rad: finite("torso_pitch_rad", wire.torso_pitch_rad)?,
            body_target_rad: fixed("body_joint_target_rad", &wire.body_joint_target_rad, false)?,
            body_velocity_radps: fixed(
                "body_joint_velocity_radps",
                &wire.body_joint_velocity_radps,
                true,
            )?,
            hand_target_rad: fixed("hand_joint_target_rad", &wire.hand_joint_target_rad, false)?,
        })
    }
}

impl From<&BodyCommand> for v1::WholeBodyCommand {
    fn from(cmd: &BodyCommand) -> Self {
        Self {
            base_vx_mps: cmd.base_vx_mps,
            base_vy_mps: cmd.base_vy_mps,
            base_yaw_rate_radps: cmd.base_yaw_rate_radps,
            base_height_m: cmd.base_height_m,
            torso_roll_rad: cmd.torso_roll_rad,
            torso_pitch_rad: cmd.torso_pitch_rad,
            body_joint_target_rad: cmd.body_target_rad.to_vec(),
            body_joint_velocity_radps: cmd.body_velocity_radps.to_vec(),
            hand_joint_target_rad: cmd.hand_target_rad.to_vec(),
        }
    }
}

/// A whole robot state to impose (kinematic replay, `mate.v1.KinematicState`) whose every value
/// is finite and every array complete, and whose orientation is a unit quaternion within
/// [`UNIT_QUATERNION_TOLERANCE`]. Range clamping (joint limits, the floor, velocity limits) is the
/// world's, as for commands.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicState {
    /// Base (pelvis) position in the world frame (m).
    pub base_position_m: [f64; 3],
    /// Base orientation in the world frame, unit quaternion (x, y, z, w).
    pub base_orientation_xyzw: [f64; 4],
    /// Base linear velocity in the world frame (m/s).
    pub base_linear_velocity_mps: [f64; 3],
    /// Base angular velocity in the world frame (rad/s).
    pub base_angular_velocity_radps: [f64; 3],
    /// Body joint positions, SDK order (rad).
    pub body_position_rad: [f64; BODY_JOINTS],
    /// Body joint velocities, SDK order (rad/s).
    pub body_velocity_radps: [f64; BODY_JOINTS],
    /// Hand joint positions, left hand then right (rad).
    pub hand_position_rad: [f64; HAND_JOINTS],
}

fn vec3_of(field: &'static str, v: Option<&v1::Vec3>) -> Result<[f64; 3], DomainError> {
    let v = v.ok_or(DomainError::Missing { field })?;
    fixed(field, &[v.x, v.y, v.z], false)
}

fn unit_quat_of(field: &'static str, q: Option<&v1::Quat>) -> Result<[f64; 4], DomainError> {
    let q = q.ok_or(DomainError::Missing { field })?;
    let xyzw: [f64; 4] = fixed(field, &[q.x, q.y, q.z, q.w], false)?;
    let norm = xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
        return Err(DomainError::NotUnit { field });
    }
    Ok(xyzw)
}

impl KinematicState {
    /// The state of `base` pose and velocities and joint arrays, as the wire's `KinematicState`
    /// and `RobotState` both hold them.
    #[allow(clippy::too_many_arguments)]
    fn from_parts(
        world_from_base: Option<&v1::Pose>,
        linear: Option<&v1::Vec3>,
        angular: Option<&v1::Vec3>,
        body_position: &[f64],
        body_velocity: &[f64],
        hand_position: &[f64],
    ) -> Result<Self, DomainError> {
        let pose = world_from_base.ok_or(DomainError::Missing {
            field: "world_from_base",
        })?;
        Ok(Self {
            base_position_m: vec3_of("world_from_base.position_m", pose.position_m.as_ref())?,
            base_orientation_xyzw: unit_quat_of(
                "world_from_base.orientation",
                pose.orientation.as_ref(),
            )?,
            base_linear_velocity_mps: vec3_of("base_linear_velocity_mps", linear)?,
            base_angular_velocity_radps: vec3_of("base_angular_velocity_radps", angular)?,
            body_position_rad: fixed("body_joint_position_rad", body_position, false)?,
            body_velocity_radps: fixed("body_joint_velocity_radps", body_velocity, true)?,
            hand_position_rad: fixed("hand_joint_position_rad", hand_position, false)?,
        })
    }
}

impl TryFrom<&v1::KinematicState> for KinematicState {
    type Error = DomainError;

    fn try_from(wire: &v1::KinematicState) -> Result<Self, Self::Error> {
        Self::from_parts(
            wire.world_from_base.as_ref(),
            wire.base_linear_velocity_mps.as_ref(),
            wire.base_angular_velocity_radps.as_ref(),
            &wire.body_joint_position_rad,
            &wire.body_joint_velocity_radps,
            &wire.hand_joint_position_rad,
        )
    }
}

/// A recorded robot state as the state to impose: its base pose and velocities and its joint
/// positions and velocities (kinematic replay reads these from an episode file).
impl TryFrom<&v1::RobotState> for KinematicState {
    type Error = DomainError;

    fn try_from(wire: &v1::RobotState) -> Result<Self, Self::Error> {
        Self::from_parts(
            wire.world_from_base.as_ref(),
            wire.base_linear_velocity_mps.as_ref(),
            wire.base_angular_velocity_radps.as_ref(),
            &wire.body_joint_position_rad,
            &wire.body_joint_velocity_radps,
            &wire.hand_joint_position_rad,
        )
    }
}

impl From<&KinematicState> for v1::KinematicState {
    fn from(s: &KinematicState) -> Self {
        let [x, y, z] = s.base_linear_velocity_mps;
        let [wx, wy, wz] = s.base_angular_velocity_radps;
        Self {
            world_from_base: Some(pose(s.base_position_m, s.base_orientation_xyzw)),
            base_linear_velocity_mps: Some(vec3(x, y, z)),
            base_angular_velocity_radps: Some(vec3(wx, wy, wz)),
            body_joint_position_rad: s.body_position_rad.to_vec(),
            body_joint_velocity_radps: s.body_velocity_radps.to_vec(),
            hand_joint_position_rad: s.hand_position_rad.to_vec(),
        }
    }
}

/// A command from the wire whose payload is well formed. Whether the robot index, device and
/// claim token are the right ones is the authority's check, since only it knows the claims: the
/// token stays on the wire value and never enters this one (which is logged and kept).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotCommand {
    /// Robot the command drives.
    pub robot_index: u32,
    /// Device bound to the robot.
    pub device_id: String,
    /// Gateway sequence number.
    pub seq: u64,
    /// Tick the command is meant for.
    pub target_tick: u64,
    /// Sent time on the authority's clock (gateway wall clock + its offset estimate), ns.
    pub sent_authority_nanos: i128,
    /// When the authority received it (its wall clock, ns; 0 when not stamped).
    pub arrived_authority_nanos: i64,
    /// Operator enable switch.
    pub enable: bool,
    /// The whole-body command.
    pub body: BodyCommand,
    /// The state to impose at the target tick (kinematic replay), if the command carries one.
    pub imposed: Option<KinematicState>,
}

impl TryFrom<&v1::Command> for RobotCommand {
    type Error = DomainError;

    fn try_from(wire: &v1::Command) -> Result<Self, Self::Error> {
        let body = wire
            .body
            .as_ref()
            .ok_or(DomainError::Missing { field: "body" })?;
        Ok(Self {
            robot_index: wire.robot_index,
            device_id: wire.device_id.clone(),
            seq: wire.seq,
            target_tick: wire.target_tick,
            sent_authority_nanos: i128::from(wire.sent_wall_nanos)
                + i128::from(wire.clock_offset_nanos),
            arrived_authority_nanos: 0,
            enable: wire.enable,
            body: BodyCommand::try_from(body)?,
            imposed: wire
                .imposed_state
                .as_ref()
                .map(KinematicState::try_from)
                .transpose()?,
        })
    }
}

/// Builds a wire vector.
pub fn vec3(x: f64, y: f64, z: f64) -> v1::Vec3 {
    v1::Vec3 { x, y, z }
}

/// Builds a wire pose from a translation (m) and a unit quaternion (x, y, z, w).
pub fn pose(position_m: [f64; 3], quat_xyzw: [f64; 4]) -> v1::Pose {
    v1::Pose {
        position_m: Some(vec3(position_m[0], position_m[1], position_m[2])),
        orientation: Some(v1::Quat {
            x: quat_xyzw[0],
            y: quat_xyzw[1],
            z: quat_xyzw[2],
            w: quat_xyzw[3],
        }),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn wire_body() -> v1::WholeBodyCommand {
        v1::WholeBodyCommand::from(&BodyCommand::default())
    }

    #[test]
    fn complete_command_converts() {
        let wire = v1::Command {
            robot_index: 1,
            body: Some(wire_body()),
            ..Default::default()
        };
        let cmd = RobotCommand::try_from(&wire).unwrap();
        assert_eq!(cmd.robot_index, 1);
    }

    #[test]
    fn missing_body_is_an_error_not_a_default() {
        let wire = v1::Command::default();
        assert_eq!(
            RobotCommand::try_from(&wire),
            Err(DomainError::Missing { field: "body" })
        );
    }

    #[test]
    fn short_or_nan_arrays_are_refused() {
        let mut body = wire_body();
        body.body_joint_target_rad.pop();
        assert!(matches!(
            BodyCommand::try_from(&body),
            Err(DomainError::WrongLength { got: 28, .. })
        ));
        let mut body = wire_body();
        body.hand_joint_target_rad[3] = f64::INFINITY;
        assert!(matches!(
            BodyCommand::try_from(&body),
            Err(DomainError::NonFinite { index: 3, .. })
        ));
        let mut body = wire_body();
        body.base_vx_mps = f64::NAN;
        assert!(BodyCommand::try_from(&body).is_err());
    }

    #[test]
    fn a_recorded_command_keeps_neither_token() {
        let wire = v1::Command {
            robot_index: 1,
            body: Some(wire_body()),
            claim_token: 0xDEAD_BEEF,
            claim_token_v2: vec![0xAB; 16],
            ..Default::default()
        };
        let kept = recorded_command(&wire).unwrap();
        assert_eq!((kept.claim_token, kept.claim_token_v2.len()), (0, 0));
        let shown = format!("{:?}", RobotCommand::try_from(&wire).unwrap());
        assert!(
            !shown.contains("171"),
            "no token in a domain value's Debug: {shown}"
        );
    }

    fn wire_state() -> v1::KinematicState {
        v1::KinematicState {
            world_from_base: Some(pose([0.5, -1.0, 0.75], [0.0, 0.0, 0.0, 1.0])),
            base_linear_velocity_mps: Some(vec3(0.1, 0.0, 0.0)),
            base_angular_velocity_radps: Some(vec3(0.0, 0.0, 0.2)),
            body_joint_position_rad: vec![0.1; BODY_JOINTS],
            body_joint_velocity_radps: Vec::new(),
            hand_joint_position_rad: vec![0.0; HAND_JOINTS],
        }
    }

    #[test]
    fn an_imposed_state_validates_and_is_recorded_with_its_command() {
        let wire = v1::Command {
            robot_index: 0,
            body: Some(wire_body()),
            imposed_state: Some(wire_state()),
            ..Default::default()
        };
        let cmd = RobotCommand::try_from(&wire).unwrap();
        let imposed = cmd.imposed.unwrap();
        assert_eq!(imposed.base_position_m, [0.5, -1.0, 0.75]);
        // Empty joint velocities mean zeros, as a command's feed-forward.
        assert_eq!(imposed.body_velocity_radps, [0.0; BODY_JOINTS]);
        let kept = recorded_command(&wire).unwrap();
        assert_eq!(
            KinematicState::try_from(kept.imposed_state.as_ref().unwrap()).unwrap(),
            imposed
        );
        // A command without one converts without one.
        let plain = v1::Command {
            imposed_state: None,
            ..wire
        };
        assert_eq!(RobotCommand::try_from(&plain).unwrap().imposed, None);
    }

    #[test]
    fn hostile_imposed_states_are_refused() {
        let refused = |edit: &dyn Fn(&mut v1::KinematicState)| {
            let mut s = wire_state();
            edit(&mut s);
            let wire = v1::Command {
                body: Some(wire_body()),
                imposed_state: Some(s),
                ..Default::default()
            };
            RobotCommand::try_from(&wire).unwrap_err()
        };
        assert!(matches!(
            refused(&|s| s.body_joint_position_rad.push(0.0)),
            DomainError::WrongLength { got: 30, .. }
        ));
        assert!(matches!(
            refused(&|s| s.hand_joint_position_rad[2] = f64::NAN),
            DomainError::NonFinite { index: 2, .. }
        ));
        assert!(matches!(
            refused(&|s| s.world_from_base = None),
            DomainError::Missing { .. }
        ));
        assert!(matches!(
            refused(&|s| s.base_linear_velocity_mps = None),
            DomainError::Missing { .. }
        ));
        assert!(matches!(
            refused(&|s| s.base_angular_velocity_radps.as_mut().unwrap().z = f64::INFINITY),
            DomainError::NonFinite { .. }
        ));
        // A zero quaternion would normalize to NaN; a long one is not a rotation.
        for q in [[0.0; 4], [0.0, 0.0, 0.0, 1.1], [1e-9, 0.0, 0.0, 0.0]] {
            assert!(matches!(
                refused(&|s| s.world_from_base = Some(pose([0.0; 3], q))),
                DomainError::NotUnit { .. }
            ));
        }
        assert!(matches!(
            refused(&|s| s
                .world_from_base
                .as_mut()
                .unwrap()
                .orientation
                .as_mut()
                .unwrap()
                .w = f64::NAN),
            DomainError::NonFinite { .. }
        ));
    }

    #[test]
    fn a_recorded_robot_state_is_a_state_to_impose() {
        let s = wire_state();
        let recorded = v1::RobotState {
            world_from_base: s.world_from_base,
            base_linear_velocity_mps: s.base_linear_velocity_mps,
            base_angular_velocity_radps: s.base_angular_velocity_radps,
            body_joint_position_rad: s.body_joint_position_rad.clone(),
            body_joint_velocity_radps: vec![0.5; BODY_JOINTS],
            hand_joint_position_rad: s.hand_joint_position_rad.clone(),
            ..Default::default()
        };
        let imposed = KinematicState::try_from(&recorded).unwrap();
        assert_eq!(imposed.body_velocity_radps, [0.5; BODY_JOINTS]);
        assert_eq!(imposed.base_angular_velocity_radps, [0.0, 0.0, 0.2]);
        assert!(KinematicState::try_from(&v1::RobotState::default()).is_err());
    }

    #[test]
    fn empty_velocity_feed_forward_means_zero() {
        let mut body = wire_body();
        body.body_joint_velocity_radps.clear();
        assert_eq!(
            BodyCommand::try_from(&body).unwrap().body_velocity_radps,
            [0.0; BODY_JOINTS]
        );
    }
}

/// The most ticks one episode may run (2^22: 23 hours at 50 Hz): the authority refuses an
/// `EpisodeStart` asking for more, and the recorder follows no tick past it
/// (`mate_recorder::sample::MAX_EPISODE_TICKS`, the same number), so that every episode the
/// authority runs can be recorded whole.
pub const MAX_EPISODE_TICKS: u64 = 1 << 22;

/// The copy of a command that may be kept (the authority's history) or recorded (the
/// recorder's files): re-encoded from the validated domain value, so unknown-field padding is
/// dropped and the claim token is never stored. The authority and the recorder both keep this
/// copy, so a command heard live and the same command repaired from the history are the same
/// bytes. `None` when `wire` does not validate.
pub fn recorded_command(wire: &v1::Command) -> Option<v1::Command> {
    let valid = RobotCommand::try_from(wire).ok()?;
    Some(v1::Command {
        robot_index: valid.robot_index,
        device_id: valid.device_id,
        seq: valid.seq,
        target_tick: valid.target_tick,
        sent_wall_nanos: wire.sent_wall_nanos,
        clock_offset_nanos: wire.clock_offset_nanos,
        enable: valid.enable,
        body: Some(v1::WholeBodyCommand::from(&valid.body)),
        claim_token: 0,
        claim_token_v2: Vec::new(),
        imposed_state: valid.imposed.as_ref().map(v1::KinematicState::from),
    })
}

/// How the authority paces its ticks: the one set of pacing names of the mesh (CLI values,
/// manifests, reports, the console). The wire's `TICK_MODE_UNSPECIFIED` (and any value this
/// build does not know) is [`Pacing::Lockstep`], the reproducible mode, everywhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Pacing {
    /// Wall-clock paced at the tick period; late commands are held.
    Realtime,
    /// Each tick waits (bounded) for the commands aimed at it: bit-identical episodes.
    #[default]
    Lockstep,
    /// No waiting, no pacing.
    Batch,
}

/// The name of an episode outcome as manifests, reports and `mate eval` write it: `success`,
/// `completed`, `stopped`, `failure`, or `unknown` (unspecified or not a known value).
pub fn outcome_name(outcome: i32) -> &'static str {
    match v1::EpisodeOutcome::try_from(outcome) {
        Ok(v1::EpisodeOutcome::Success) => "success",
        Ok(v1::EpisodeOutcome::Completed) => "completed",
        Ok(v1::EpisodeOutcome::Stopped) => "stopped",
        Ok(v1::EpisodeOutcome::Failure) => "failure",
        _ => "unknown",
    }
}

impl Pacing {
    /// Every pacing, in the order the CLI lists them.
    pub const ALL: [Pacing; 3] = [Pacing::Realtime, Pacing::Lockstep, Pacing::Batch];

    /// The pacing's name: `realtime`, `lockstep` or `batch`.
    pub fn name(self) -> &'static str {
        match self {
            Pacing::Realtime => "realtime",
            Pacing::Lockstep => "lockstep",
            Pacing::Batch => "batch",
        }
    }

    /// The pacing a wire `TickMode` value asks for (unspecified or unknown: lockstep).
    pub fn from_wire(mode: i32) -> Self {
        match v1::TickMode::try_from(mode) {
            Ok(v1::TickMode::Realtime) => Pacing::Realtime,
            Ok(v1::TickMode::Batch) => Pacing::Batch,
            _ => Pacing::Lockstep,
        }
    }

    /// The wire value of this pacing.
    pub fn to_wire(self) -> v1::TickMode {
        match self {
            Pacing::Realtime => v1::TickMode::Realtime,
            Pacing::Lockstep => v1::TickMode::Lockstep,
            Pacing::Batch => v1::TickMode::Batch,
        }
    }
}

impl std::fmt::Display for Pacing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Pacing {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Pacing::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown pacing `{s}` (realtime, lockstep or batch)"))
    }
}

#[cfg(test)]
mod pacing_tests {
    use super::Pacing;
    use crate::v1;

    #[test]
    fn names_round_trip_and_unspecified_is_lockstep() {
        for p in Pacing::ALL {
            assert_eq!(p.name().parse::<Pacing>(), Ok(p));
            assert_eq!(Pacing::from_wire(p.to_wire() as i32), p);
        }
        assert_eq!(
            Pacing::from_wire(v1::TickMode::Unspecified as i32),
            Pacing::Lockstep
        );
        assert_eq!(Pacing::from_wire(99), Pacing::Lockstep);
        assert!("fast".parse::<Pacing>().is_err());
    }
}
