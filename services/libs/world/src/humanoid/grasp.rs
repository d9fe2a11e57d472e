//! The grasp assist: a fixed joint from a palm to a body, only while a link of that hand really
//! touches the body and the hand is commanded closed.
//!
//! Why an assist at all: the reduced hands (two joints each) and the position-controlled arm
//! cannot hold a bottle by friction alone robustly at 50 Hz with 10 ms substeps. The assist is
//! created only from a real contact (so the arm must really bring the hand there) and at the
//! current relative pose (nothing moves when it attaches), and it is published as a
//! `GraspChange` event and in `WorldState.grasps`, so a recording shows every assisted grasp.

use super::state::hand_name;
use super::{ArticulatedWorld, Entity, body_iso, convert::iso_to_pose};
use mate_proto::v1;
use rapier3d::prelude::*;

/// A hand counts as closed from this fraction of its finger range.
const CLOSED_FRACTION: f64 = 0.5;

impl ArticulatedWorld {
    fn body_of(&self, e: Entity) -> Option<RigidBodyHandle> {
        match e {
            Entity::Object(i) => self.objects.get(i).copied(),
            Entity::Artic(i) => self.artics.get(i).map(|a| a.body),
            _ => None,
        }
    }

    /// The graspable body a hand link of robot `r`'s hand `side` touches, if any.
    fn touched_by_hand(&self, r: usize, side: usize) -> Option<Entity> {
        let links = &self.robots[r].arms[side].hand_links;
        self.contacts.iter().find_map(|&(a, b)| {
            let pick = |hand: Entity, other: Entity| match (hand, other) {
                (Entity::Robot(rr, l), Entity::Object(_) | Entity::Artic(_))
                    if rr == r && links.contains(&l) =>
                {
                    Some(other)
                }
                _ => None,
            };
            pick(a, b).or_else(|| pick(b, a))
        })
    }

    pub(crate) fn update_grasps(&mut self) {
        for r in 0..self.robots.len() {
            for side in 0..2 {
                let closed = self.robots[r].closure(side) >= CLOSED_FRACTION;
                match (self.robots[r].grasps[side], closed) {
                    (Some((joint, held)), false) => {
                        self.physics.remove_impulse_joint(joint);
                        self.robots[r].grasps[side] = None;
                        self.push_grasp_event(r, side, held, false);
                    }
                    (None, true) => {
                        let Some(target) = self.touched_by_hand(r, side) else {
                            continue;
                        };
                        let Some(body) = self.body_of(target) else {
                            continue;
                        };
                        let palm = self.robots[r].arms[side].palm;
                        let palm_from_body =
                            body_iso(&self.physics, palm).inverse() * body_iso(&self.physics, body);
                        let joint = FixedJointBuilder::new()
                            .local_frame1(iso_to_pose(&palm_from_body))
                            .local_frame2(Pose::IDENTITY)
                            .contacts_enabled(false);
                        let handle = self.physics.insert_impulse_joint(palm, body, joint);
                        self.robots[r].grasps[side] = Some((handle, target));
                        self.push_grasp_event(r, side, target, true);
                    }
                    _ => {}
                }
            }
        }
    }

    fn push_grasp_event(&mut self, r: usize, side: usize, held: Entity, attached: bool) {
        let body = self.entity_name(held);
        self.events.push(v1::event::Kind::Grasp(v1::GraspChange {
            robot_index: r as u32,
            hand: hand_name(side).to_owned(),
            body,
            attached,
        }));
    }

    /// Whether any robot holds `e`.
    pub(crate) fn is_held(&self, e: Entity) -> bool {
        self.robots
            .iter()
            .any(|rb| rb.grasps.iter().any(|g| g.is_some_and(|(_, h)| h == e)))
    }
}
