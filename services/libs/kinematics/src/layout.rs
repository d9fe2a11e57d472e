//! Joint layout of the G1-class humanoid: names in Unitree SDK order, groups, and the
//! model-facing 46-D state vector.
//!
//! Body joint indices are Unitree's `unitree_sdk2` G1 (29-DoF) motor indices; hand joint indices
//! are the Dex3-1 order per hand (thumb 0, 1, 2, middle 0, 1, index 0, 1), left hand (0..7) then
//! right hand (7..14). Every `q_body` / `q_hands` array in this crate uses these orders.

use std::ops::Range;

use nalgebra::{UnitQuaternion, Vector3};

/// Number of body joints (legs, waist, arms), Unitree G1 29-DoF.
pub const BODY_JOINTS: usize = 29;
/// Number of hand joints: two Dex3-1-style hands of 7 joints each.
pub const HAND_JOINTS: usize = 14;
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

/// Length of the model-facing state vector (GR00T `unitree_g1_sonic` layout).
pub const STATE_DIM: usize = 46;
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
/// State slice: left hand joint positions (rad), Dex3-1 order.
pub const STATE_LEFT_HAND: Range<usize> = 29..36;
/// State slice: right hand joint positions (rad), Dex3-1 order.
pub const STATE_RIGHT_HAND: Range<usize> = 36..43;
/// State slice: gravity direction in the pelvis frame (unit vector, `[0, 0, -1]` when upright).
pub const STATE_PROJECTED_GRAVITY: Range<usize> = 43..46;

/// Index of a body joint by name, in SDK order.
pub fn body_index(name: &str) -> Option<usize> {
    BODY_JOINT_NAMES.iter().position(|n| *n == name)
}

/// Index of a hand joint by name, in Dex3-1 order (left hand 0..7, right hand 7..14).
pub fn hand_index(name: &str) -> Option<usize> {
    HAND_JOINT_NAMES.iter().position(|n| *n == name)
}

/// Gravity direction expressed in the pelvis (base) frame, given the base orientation in the
/// world (z up). This is the "projected gravity" entry of the state vector.
pub fn projected_gravity(world_from_base: &UnitQuaternion<f64>) -> Vector3<f64> {
    world_from_base.inverse_transform_vector(&Vector3::new(0.0, 0.0, -1.0))
}

/// Packs joint positions and projected gravity into the 46-D state vector (layout above).
/// The body order is the state order, so `q_body` fills `0..29` unchanged.
pub fn pack_state(
    q_body: &[f64; BODY_JOINTS],
    q_hands: &[f64; HAND_JOINTS],
    projected_gravity: &Vector3<f64>,
) -> [f64; STATE_DIM] {
    let mut state = [0.0; STATE_DIM];
    state[..BODY_JOINTS].copy_from_slice(q_body);
    state[STATE_LEFT_HAND.start..STATE_RIGHT_HAND.end].copy_from_slice(q_hands);
    state[STATE_PROJECTED_GRAVITY].copy_from_slice(projected_gravity.as_slice());
    state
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
    fn pack_state_places_every_block() {
        let q_body: [f64; BODY_JOINTS] = std::array::from_fn(|i| i as f64);
        let q_hands: [f64; HAND_JOINTS] = std::array::from_fn(|i| 100.0 + i as f64);
        let g = projected_gravity(&UnitQuaternion::identity());
        assert_eq!(g, Vector3::new(0.0, 0.0, -1.0));
        let s = pack_state(&q_body, &q_hands, &g);
        assert_eq!(s[STATE_LEFT_ARM.start], LEFT_ARM.start as f64);
        assert_eq!(s[STATE_LEFT_HAND.start], 100.0);
        assert_eq!(s[STATE_RIGHT_HAND.start], 107.0);
        assert_eq!(&s[STATE_PROJECTED_GRAVITY], &[0.0, 0.0, -1.0]);
    }
}
