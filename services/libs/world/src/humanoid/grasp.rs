//! The grasp assist: a fixed joint from a palm to a body, only while a link of that hand really
//! touches the body and the hand is commanded closed.
//!
//! Why an assist at all: the reduced hands (two joints each) and the position-controlled arm
//! cannot hold a bottle by friction alone robustly at 50 Hz with 10 ms substeps. The assist is
//! created only from a real contact (so the arm must really bring the hand there) and at the
//! current relative pose (nothing moves when it attaches), and it is published as a
//! `GraspChange` event and in `WorldState.grasps`, so a recording shows every assisted grasp.
//!
//! A held body touches its hand for as long as it is held: the solver no longer sees contacts
//! between them (see [`ArticulatedWorld::set_held_collisions`]), so the grasp publishes the
//! contact it stands for ([`ArticulatedWorld::add_grasp_contacts`]): the pair of the hand link
//! that started it and the held body, at the point where that link first touched it (riding
//! with the palm), with the grasp joint's force as its normal force. The contact a recording
//! shows is what happened physically (the hand touches what it holds), not what the solver
//! does internally (docs/decisions/0032-honest-contacts.md).

use super::robot::Hold;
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

    /// The graspable body a hand link of robot `r`'s hand `side` touches, if any: the link, the
    /// body and the contact's point (world frame, m).
    fn touched_by_hand(&self, r: usize, side: usize) -> Option<(usize, Entity, [f64; 3])> {
        let links = &self.robots[r].arms[side].hand_links;
        self.contacts.iter().find_map(|(&(a, b), touch)| {
            let pick = |hand: Entity, other: Entity| match (hand, other) {
                (Entity::Robot(rr, l), Entity::Object(_) | Entity::Artic(_))
                    if rr == r && links.contains(&l) =>
                {
                    Some((l, other, touch.point_m))
                }
                _ => None,
            };
            pick(a, b).or_else(|| pick(b, a))
        })
    }

    /// Adds, after a substep, each grasp joint's linear impulse to its hold's running sum.
    pub(crate) fn add_grasp_impulses(&mut self) {
        for robot in &mut self.robots {
            for hold in robot.grasps.iter_mut().flatten() {
                if let Some(j) = self.physics.impulse_joints.get(hold.joint) {
                    let lin = (0..3)
                        .map(|k| f64::from(j.impulses[k]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    if lin.is_finite() {
                        hold.impulse_n_s += lin;
                    }
                }
            }
        }
    }

    /// Starts a tick's impulse sums of the grasp joints.
    pub(crate) fn clear_grasp_impulses(&mut self) {
        for robot in &mut self.robots {
            for hold in robot.grasps.iter_mut().flatten() {
                hold.impulse_n_s = 0.0;
            }
        }
    }

    /// Publishes the contact of every held body with the hand link that grasped it (see the
    /// module documentation). Its normal force is the grasp joint's: the magnitude of the fixed
    /// joint's linear constraint impulse over the tick divided by the period, i.e. the force the
    /// hand exerts to carry the body (its weight, its inertia, and what else pushes on it), not
    /// a sum over finger pads. Where the solver also still sees a real contact of that pair (a
    /// held articulation keeps touching the fingers), both impulses add and the solver's point
    /// stays.
    pub(crate) fn add_grasp_contacts(&mut self) {
        self.grasp_only.clear();
        for (r, robot) in self.robots.iter().enumerate() {
            for (side, hold) in robot.grasps.iter().enumerate() {
                let Some(hold) = hold else { continue };
                let link = Entity::Robot(r, hold.link);
                let key = if link <= hold.held {
                    (link, hold.held)
                } else {
                    (hold.held, link)
                };
                let palm = body_iso(&self.physics, robot.arms[side].palm);
                let p = palm * hold.point_in_palm;
                let touch = self.contacts.entry(key).or_insert_with(|| {
                    self.grasp_only.push(key);
                    crate::props::Touch {
                        point_m: [p.x, p.y, p.z],
                        impulse_n_s: 0.0,
                    }
                });
                touch.impulse_n_s += hold.impulse_n_s;
            }
        }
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
                    (Some(Hold { joint, held, .. }), false) => {
                        self.physics.remove_impulse_joint(joint);
                        self.robots[r].grasps[side] = None;
                        self.robots[r].released.push((held, RELEASE_GRACE_TICKS));
                        self.set_held_collisions(held);
                        self.push_grasp_event(r, side, held, false);
                    }
                    (None, true) => {
                        let Some((link, target, point_m)) = self.touched_by_hand(r, side) else {
                            continue;
                        };
                        let Some(body) = self.body_of(target) else {
                            continue;
                        };
                        let palm = self.robots[r].arms[side].palm;
                        let world_from_palm = body_iso(&self.physics, palm);
                        let palm_from_body =
                            world_from_palm.inverse() * body_iso(&self.physics, body);
                        let point_in_palm = world_from_palm.inverse()
                            * nalgebra::Point3::new(point_m[0], point_m[1], point_m[2]);
                        let joint = FixedJointBuilder::new()
                            .local_frame1(iso_to_pose(&palm_from_body))
                            .local_frame2(Pose::IDENTITY)
                            .contacts_enabled(false);
                        let handle = self.physics.insert_impulse_joint(palm, body, joint);
                        self.robots[r].grasps[side] = Some(Hold {
                            joint: handle,
                            held: target,
                            link,
                            point_in_palm,
                            impulse_n_s: 0.0,
                        });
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
            if robot.grasps.iter().any(|g| g.is_some_and(|h| h.holds(e))) {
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
            .any(|rb| rb.grasps.iter().any(|g| g.is_some_and(|h| h.holds(e))))
    }
}
