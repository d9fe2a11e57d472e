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
/// Ticks after a release during which the releasing robot still does not touch the object:
/// the fingers overlapped it while it was held, and touching at once would kick it away.
const RELEASE_GRACE_TICKS: u32 = 25;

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
            let before = self.robots[r].released.len();
            self.robots[r].released.retain_mut(|(_, ticks)| {
                *ticks = ticks.saturating_sub(1);
                *ticks > 0
            });
            if self.robots[r].released.len() != before {
                let objects: Vec<Entity> = (0..self.objects.len())
                    .map(Entity::Object)
                    .chain((0..self.artics.len()).map(Entity::Artic))
                    .collect();
                for e in objects {
                    self.set_held_collisions(e);
                }
            }
        }
        for r in 0..self.robots.len() {
            for side in 0..2 {
                let closed = self.robots[r].closure(side) >= CLOSED_FRACTION;
                match (self.robots[r].grasps[side], closed) {
                    (Some((joint, held)), false) => {
                        self.physics.remove_impulse_joint(joint);
                        self.robots[r].grasps[side] = None;
                        self.robots[r].released.push((held, RELEASE_GRACE_TICKS));
                        self.set_held_collisions(held);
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
                        self.set_held_collisions(target);
                        self.push_grasp_event(r, side, target, true);
                    }
                    _ => {}
                }
            }
        }
    }

    /// A held object collides neither with static geometry and the floor nor with the robots
    /// holding it, and collides with everything again once nobody holds it. The fixed joint
    /// makes it part of the hand: left in contact with the closing fingers, or pressed into a
    /// table by the arm's position motors, it closed a loop of contacts and motors through the
    /// arm multibody that diverged (NaN panics inside rapier's motor constraint while walking
    /// with a bottle). Placing lowers the object to just above the surface and lets go.
    /// A held articulation (door, cart, bed) keeps its contacts with the world and with the
    /// holders' hands but not with the holders' bodies: gripped rigidly, a cart that yawed into the pusher's legs lifted the
    /// robot onto it and the solver diverged. For [`RELEASE_GRACE_TICKS`] after a release the
    /// releasing robot still does not touch what it let go of.
    fn set_held_collisions(&mut self, e: Entity) {
        let Some(body) = self.body_of(e) else {
            return;
        };
        let (member, carried) = match e {
            Entity::Object(_) => (super::GROUP_OBJECT, true),
            Entity::Artic(_) => (super::GROUP_ARTIC, false),
            _ => return,
        };
        let mut filter = Group::ALL;
        for (r, robot) in self.robots.iter().enumerate() {
            if robot.grasps.iter().any(|g| g.is_some_and(|(_, h)| h == e)) {
                if carried {
                    filter = filter
                        & !super::robot_group(r)
                        & !super::GROUP_STATIC
                        & !super::GROUP_FLOOR;
                } else {
                    // Its hands still touch it (the second hand must reach it to grip).
                    filter &= !super::robot_base_group(r);
                }
            } else if robot.released.iter().any(|(h, _)| *h == e) {
                filter &= !super::robot_group(r);
            }
        }
        let colliders: Vec<ColliderHandle> = self
            .physics
            .bodies
            .get(body)
            .map(|b| b.colliders().to_vec())
            .unwrap_or_default();
        for c in colliders {
            if let Some(collider) = self.physics.colliders.get_mut(c) {
                collider.set_collision_groups(InteractionGroups::new(
                    member,
                    filter,
                    InteractionTestMode::And,
                ));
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
