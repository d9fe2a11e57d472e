//! The G1 joint layout of the wire contract and the model-facing views of robot state and
//! command (GR00T `unitree_g1_sonic` layout). This is the one declaration of the layout:
//! `mate-kinematics` re-exports it.
//!
//! - body joints (29, `RobotState.body_joint_position_rad`, `BodyCommand.body_target_rad`, ...)
//!   in Unitree `unitree_sdk2` G1 29-DoF motor order: left leg 6, right leg 6, waist 3, left arm
//!   7, right arm 7 ([`BODY_JOINT_NAMES`]);
//! - hand joints (14) in Dex3-1 order per hand (thumb 0, 1, 2, middle 0, 1, index 0, 1), left
//!   hand then right hand ([`HAND_JOINT_NAMES`]);
//! - state 46 = left leg 6 | right leg 6 | waist 3 | left arm 7 | right arm 7 | left hand 7 |
//!   right hand 7 | projected gravity 3;
//! - action 78 = whole-body motion command 64 | left hand 7 | right hand 7.
//!
//! SONIC's 64-D motion command is a learned latent; ours is explicit (see `robot.proto`):
//! base velocity 3 | base height 1 | torso roll, pitch 2 | body joint targets 29 |
//! body joint velocity feed-forward 29.

use crate::domain::{BodyCommand, DomainError};
use crate::{BODY_JOINTS, HAND_JOINTS};
use std::ops::Range;

/// Joints of one hand.
pub const JOINTS_PER_HAND: usize = 7;

/// Body joint names in Unitree SDK order (index = motor index).
pub const BODY_JOINT_NAMES: [&str; BODY_JOINTS] = [
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
];

/// Hand joint names: Dex3-1 order per hand, left hand then right hand.
pub const HAND_JOINT_NAMES: [&str; HAND_JOINTS] = [
    "left_hand_thumb_0_joint",
    "left_hand_thumb_1_joint",
    "left_hand_thumb_2_joint",
    "left_hand_middle_0_joint",
    "left_hand_middle_1_joint",
    "left_hand_index_0_joint",
    "left_hand_index_1_joint",
    "right_hand_thumb_0_joint",
    "right_hand_thumb_1_joint",
    "right_hand_thumb_2_joint",
    "right_hand_middle_0_joint",
    "right_hand_middle_1_joint",
    "right_hand_index_0_joint",
    "right_hand_index_1_joint",
];

/// Body indices of the left leg (hip pitch, hip roll, hip yaw, knee, ankle pitch, ankle roll).
pub const LEFT_LEG: Range<usize> = 0..6;
/// Body indices of the right leg, same order as the left.
pub const RIGHT_LEG: Range<usize> = 6..12;
/// Body indices of the waist (yaw, roll, pitch).
pub const WAIST: Range<usize> = 12..15;
/// Body indices of the left arm (shoulder pitch, roll, yaw, elbow, wrist roll, pitch, yaw).
pub const LEFT_ARM: Range<usize> = 15..22;
/// Body indices of the right arm, same order as the left.
pub const RIGHT_ARM: Range<usize> = 22..29;
/// Body indices of both legs.
pub const LEGS: Range<usize> = 0..12;
/// Body indices of the waist and both arms (the default IK variables).
pub const WAIST_AND_ARMS: Range<usize> = 12..29;
/// Hand indices of the left hand.
pub const LEFT_HAND: Range<usize> = 0..7;
/// Hand indices of the right hand.
pub const RIGHT_HAND: Range<usize> = 7..14;

/// Length of the model-facing state vector.
pub const STATE_DIM: usize = 46;
/// Length of the model-facing action vector.
pub const ACTION_DIM: usize = 78;
/// Length of the explicit whole-body motion command inside the action.
pub const MOTION_DIM: usize = 64;

/// State 46: body joints 0..29 in SDK order (legs, waist, arms).
pub const STATE_BODY: Range<usize> = 0..29;
/// State slice: left leg joint positions (rad), body order.
pub const STATE_LEFT_LEG: Range<usize> = 0..6;
/// State slice: right leg joint positions (rad).
pub const STATE_RIGHT_LEG: Range<usize> = 6..12;
/// State slice: waist joint positions (rad).
pub const STATE_WAIST: Range<usize> = 12..15;
/// State slice: left arm joint positions (rad).
pub const STATE_LEFT_ARM: Range<usize> = 15..22;
/// State slice: right arm joint positions (rad).
pub const STATE_RIGHT_ARM: Range<usize> = 22..29;
/// State 46: left hand joints.
pub const STATE_LEFT_HAND: Range<usize> = 29..36;
/// State 46: right hand joints.
pub const STATE_RIGHT_HAND: Range<usize> = 36..43;
/// State 46: gravity direction in the base frame.
pub const STATE_PROJECTED_GRAVITY: Range<usize> = 43..46;

/// Motion 64: base vx, vy (m/s), yaw rate (rad/s).
pub const MOTION_BASE_VELOCITY: Range<usize> = 0..3;
/// Motion 64: base height (m).
pub const MOTION_BASE_HEIGHT: usize = 3;
/// Motion 64: torso roll, pitch (rad).
pub const MOTION_TORSO: Range<usize> = 4..6;
/// Motion 64: body joint position targets (rad).
pub const MOTION_BODY_TARGET: Range<usize> = 6..35;
/// Motion 64: body joint velocity feed-forward (rad/s).
pub const MOTION_BODY_VELOCITY: Range<usize> = 35..64;
/// Action 78: left hand targets.
pub const ACTION_LEFT_HAND: Range<usize> = 64..71;
/// Action 78: right hand targets.
pub const ACTION_RIGHT_HAND: Range<usize> = 71..78;

/// Index of a body joint by name, in SDK order.
pub fn body_index(name: &str) -> Option<usize> {
    BODY_JOINT_NAMES.iter().position(|n| *n == name)
}

/// Index of a hand joint by name, in Dex3-1 order (left hand 0..7, right hand 7..14).
pub fn hand_index(name: &str) -> Option<usize> {
    HAND_JOINT_NAMES.iter().position(|n| *n == name)
}

/// The 46-D state from body joints, hand joints and projected gravity.
pub fn state46(
    body_rad: &[f64; BODY_JOINTS],
    hands_rad: &[f64; HAND_JOINTS],
    projected_gravity: [f64; 3],
) -> [f64; STATE_DIM] {
    let mut out = [0.0; STATE_DIM];
    out[STATE_BODY].copy_from_slice(body_rad);
    out[STATE_LEFT_HAND.start..STATE_RIGHT_HAND.end].copy_from_slice(hands_rad);
    out[STATE_PROJECTED_GRAVITY].copy_from_slice(&projected_gravity);
    out
}

/// The 46-D state of a wire robot state (projected gravity `(0, 0, -1)` when absent); a state
/// whose joint arrays are short is an error value, never a panic.
pub fn state46_of(state: &crate::v1::RobotState) -> Result<[f64; STATE_DIM], DomainError> {
    let body: &[f64; BODY_JOINTS] = state
        .body_joint_position_rad
        .get(..BODY_JOINTS)
        .and_then(|s| s.try_into().ok())
        .ok_or(DomainError::WrongLength {
            field: "body_joint_position_rad",
            got: state.body_joint_position_rad.len(),
            expected: BODY_JOINTS,
        })?;
    let hands: &[f64; HAND_JOINTS] = state
        .hand_joint_position_rad
        .get(..HAND_JOINTS)
        .and_then(|s| s.try_into().ok())
        .ok_or(DomainError::WrongLength {
            field: "hand_joint_position_rad",
            got: state.hand_joint_position_rad.len(),
            expected: HAND_JOINTS,
        })?;
    let g = state
        .projected_gravity
        .as_ref()
        .map_or([0.0, 0.0, -1.0], |g| [g.x, g.y, g.z]);
    Ok(state46(body, hands, g))
}

/// The 78-D action of a command.
pub fn action78(cmd: &BodyCommand) -> [f64; ACTION_DIM] {
    let mut out = [0.0; ACTION_DIM];
    out[0] = cmd.base_vx_mps;
    out[1] = cmd.base_vy_mps;
    out[2] = cmd.base_yaw_rate_radps;
    out[MOTION_BASE_HEIGHT] = cmd.base_height_m;
    out[4] = cmd.torso_roll_rad;
    out[5] = cmd.torso_pitch_rad;
    out[MOTION_BODY_TARGET].copy_from_slice(&cmd.body_target_rad);
    out[MOTION_BODY_VELOCITY].copy_from_slice(&cmd.body_velocity_radps);
    out[ACTION_LEFT_HAND.start..ACTION_RIGHT_HAND.end].copy_from_slice(&cmd.hand_target_rad);
    out
}

/// A command from a 78-D action; every value must be finite.
pub fn command_from_action78(action: &[f64; ACTION_DIM]) -> Result<BodyCommand, DomainError> {
    if let Some(index) = action.iter().position(|v| !v.is_finite()) {
        return Err(DomainError::NonFinite {
            field: "action",
            index,
        });
    }
    let mut cmd = BodyCommand {
        base_vx_mps: action[0],
        base_vy_mps: action[1],
        base_yaw_rate_radps: action[2],
        base_height_m: action[MOTION_BASE_HEIGHT],
        torso_roll_rad: action[4],
        torso_pitch_rad: action[5],
        ..BodyCommand::default()
    };
    cmd.body_target_rad
        .copy_from_slice(&action[MOTION_BODY_TARGET]);
    cmd.body_velocity_radps
        .copy_from_slice(&action[MOTION_BODY_VELOCITY]);
    cmd.hand_target_rad
        .copy_from_slice(&action[ACTION_LEFT_HAND.start..ACTION_RIGHT_HAND.end]);
    Ok(cmd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_tile_the_body_in_sdk_order() {
        let groups = [LEFT_LEG, RIGHT_LEG, WAIST, LEFT_ARM, RIGHT_ARM];
        let mut next = 0;
        for g in groups {
            assert_eq!(g.start, next);
            next = g.end;
        }
        assert_eq!(next, BODY_JOINTS);
        assert!(BODY_JOINT_NAMES[LEFT_LEG.start].starts_with("left_hip"));
        assert!(BODY_JOINT_NAMES[WAIST.start].starts_with("waist_yaw"));
        assert!(BODY_JOINT_NAMES[RIGHT_ARM.end - 1].starts_with("right_wrist_yaw"));
        assert_eq!(body_index("left_knee_joint"), Some(3));
        assert_eq!(body_index("right_elbow_joint"), Some(25));
        assert_eq!(hand_index("right_hand_thumb_0_joint"), Some(7));
        assert_eq!(hand_index("nope"), None);
    }

    #[test]
    fn state_layout_is_46_and_contiguous() {
        let slices = [
            STATE_LEFT_LEG,
            STATE_RIGHT_LEG,
            STATE_WAIST,
            STATE_LEFT_ARM,
            STATE_RIGHT_ARM,
            STATE_LEFT_HAND,
            STATE_RIGHT_HAND,
            STATE_PROJECTED_GRAVITY,
        ];
        let lens = [6, 6, 3, 7, 7, 7, 7, 3];
        let mut next = 0;
        for (s, len) in slices.into_iter().zip(lens) {
            assert_eq!(s.start, next);
            assert_eq!(s.len(), len);
            next = s.end;
        }
        assert_eq!(next, STATE_DIM);
    }

    #[test]
    fn action78_round_trips_and_layout_is_contiguous() {
        assert_eq!(MOTION_BODY_VELOCITY.end, MOTION_DIM);
        assert_eq!(ACTION_RIGHT_HAND.end, ACTION_DIM);
        assert_eq!(STATE_PROJECTED_GRAVITY.end, STATE_DIM);
        let mut action = [0.0; ACTION_DIM];
        for (i, v) in action.iter_mut().enumerate() {
            *v = i as f64 * 0.01;
        }
        let cmd = command_from_action78(&action).expect("finite action");
        assert_eq!(cmd.body_target_rad[0], 0.06);
        assert_eq!(cmd.hand_target_rad[13], 0.77);
        assert_eq!(action78(&cmd), action);
    }

    #[test]
    fn action_with_nan_is_refused() {
        let mut action = [0.0; ACTION_DIM];
        action[70] = f64::NAN;
        assert!(matches!(
            command_from_action78(&action),
            Err(DomainError::NonFinite { index: 70, .. })
        ));
    }

    #[test]
    fn state46_places_hands_after_body() {
        let body = [1.0; BODY_JOINTS];
        let hands = [2.0; HAND_JOINTS];
        let s = state46(&body, &hands, [0.0, 0.0, -1.0]);
        assert_eq!(s[28], 1.0);
        assert_eq!(s[29], 2.0);
        assert_eq!(s[42], 2.0);
        assert_eq!(s[45], -1.0);
    }
}
