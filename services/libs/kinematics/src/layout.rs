//! Joint layout of the G1-class humanoid: names in Unitree SDK order, groups, and the
//! model-facing 46-D state vector.
//!
//! The layout is the wire contract's ([`mate_proto::layout`]), re-exported here so that the model,
//! the IK and the messages can never disagree on it; this module adds what needs `nalgebra`
//! (projected gravity, packing the state from it). Body joint indices are Unitree's
//! `unitree_sdk2` G1 (29-DoF) motor indices; hand joint indices are the Dex3-1 order per hand
//! (thumb 0, 1, 2, middle 0, 1, index 0, 1), left hand (0..7) then right hand (7..14). Every
//! `q_body` / `q_hands` array in this crate uses these orders.

use nalgebra::{UnitQuaternion, Vector3};

pub use mate_proto::layout::{
    BODY_JOINT_NAMES, HAND_JOINT_NAMES, JOINTS_PER_HAND, LEFT_ARM, LEFT_HAND, LEFT_LEG, LEGS,
    RIGHT_ARM, RIGHT_HAND, RIGHT_LEG, STATE_DIM, STATE_LEFT_ARM, STATE_LEFT_HAND, STATE_LEFT_LEG,
    STATE_PROJECTED_GRAVITY, STATE_RIGHT_ARM, STATE_RIGHT_HAND, STATE_RIGHT_LEG, STATE_WAIST,
    WAIST, WAIST_AND_ARMS, body_index, hand_index,
};
pub use mate_proto::{BODY_JOINTS, HAND_JOINTS};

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
    let g = projected_gravity;
    mate_proto::layout::state46(q_body, q_hands, [g.x, g.y, g.z])
}

#[cfg(test)]
mod tests {
    use super::*;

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
