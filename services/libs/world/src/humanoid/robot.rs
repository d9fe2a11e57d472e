//! One articulated G1 in the rapier world: a supported base, gait-driven kinematic legs, a
//! kinematic waist, and two force-limited multibody arms with reduced hands.
//!
//! Layout of a robot in the physics world:
//! - **base**: one dynamic body (pelvis frame) carrying the colliders of the pelvis, legs, waist
//!   and torso, placed by forward kinematics of the current leg and waist positions, gravity
//!   off. Its support ([`super::support`]) is one of two models: `Balancing` (the default) feels
//!   the arms' measured loads, leans within what the feet hold and falls past it; `Level` locks
//!   roll and pitch, and a force-limited virtual wrench holds the commanded height and tracks the
//!   commanded planar velocity and yaw rate.
//! - **legs**: driven by the robot's own gait ([`mate_kinematics::gait`], the lower body of a
//!   whole-body controller): every tick, after the physics, the gait turns the applied base
//!   velocity and yaw rate into stepping leg joints, holding each stance foot where it was put
//!   down in the world (leg IK from the base's actual pose) and swinging the other to its
//!   Raibert touchdown; an idle command stands on the standing posture. The gait's joints are the
//!   leg targets of the applied command (an operator's leg targets are replaced) and their change
//!   over the tick its leg velocities. Legs are rate-limited kinematic servos (no load) on those
//!   targets and their colliders move with them. The feet (the sole links)
//!   touch the floor (contacts in the physics) without floor impulses: the support above
//!   carries the robot, and a foot's collider rides the base within a tick.
//! - **waist**: a rate-limited kinematic servo; its colliders move with it.
//! - **mounts**: two kinematic bodies at the torso frame, following the base every substep; each
//!   arm is a multibody rooted on its own mount (9 DoF: 7 arm joints, a coupled finger joint, a
//!   thumb joint). A kinematic root passes no force between the arms, so one shared mount made
//!   one 18-DoF multibody for the same dynamics, and rapier's mass-matrix update grows with the
//!   square of a multibody's DoF: two 9-DoF arms cost less than half as much per substep
//!   (`physics_bench`).
//! - **arm joints**: revolute multibody joints with position motors (`MotorModel::ForceBased`),
//!   stiffness and damping from the file's `pd_hint`, `max_force` from the effort limit, limits
//!   from the file. The motor setpoint is slewed towards the commanded target at the joint's
//!   velocity limit, at most [`MAX_ARM_SETPOINT_RATE_RADPS`], and its slew rate is the velocity
//!   feed-forward (a target step fed straight to the motor makes the multibody diverge).
//! - **hand reduction**: the index and middle proximal joints are coaxial, so they are one
//!   physical joint (target: the mean of the two commanded proximal angles); the distal segments
//!   are rigid on it. The thumb is one joint (thumb_1, target thumb_1's command) with thumb_2
//!   rigid on it and thumb_0 held at 0. Reported hand positions: proximal = the physical joint,
//!   distal = proximal scaled to the distal range, thumb_0 and thumb_2 = their rate-limited
//!   commands.

use super::arm_build::{build_arm, rate_limit};
use super::convert::{iso_to_pose, shape_of};
use super::{
    Entity, GROUP_FLOOR, GROUP_STATIC, robot_arm_group, robot_base_group, robot_group, tag,
};
use mate_kinematics::gait::{Gait, GaitCommand, GaitConfig};
use mate_kinematics::{JointSlot, RobotModel};
use mate_proto::domain::BodyCommand;
use mate_proto::layout::LEGS;
use mate_proto::{BODY_JOINTS, HAND_JOINTS};
use nalgebra::Isometry3;
use rapier3d::prelude::*;

/// Smallest principal moment given to a physics link (kg·m²).
const INERTIA_FLOOR_KG_M2: f32 = 2e-4;
/// Largest slew rate of an arm motor's setpoint (rad/s). A commanded target may jump across a
/// joint's whole range from one tick to the next (a clamped 1e300 flips between the limits);
/// fed to the motor as a step, the force-limited PD accelerates the light links to 60–120 rad/s
/// (0.3–0.6 rad per 5 ms), past the joint limits, and the multibody's velocity terms
/// diverge to inf and NaN within a tick. The setpoint is slewed instead, like the kinematic
/// joints' servo; 10 rad/s is far above teleoperated arm speeds.
pub(super) const MAX_ARM_SETPOINT_RATE_RADPS: f64 = 10.0;
/// Largest arm joint speed the physics keeps (rad/s); the G1's fastest arm joints are rated
/// 37 rad/s (`sim-scenes/robots/g1.toml`).
const MAX_ARM_JOINT_SPEED_RADPS: f32 = 40.0;
/// Body joints driven by the arm multibodies, in SDK order (left 15..22, right 22..29).
pub(crate) const ARM_START: [usize; 2] = [15, 22];
/// Hand joint offsets within a hand (Dex3 order).
const THUMB_0: usize = 0;
const THUMB_1: usize = 1;
const THUMB_2: usize = 2;
const MIDDLE_0: usize = 3;
const MIDDLE_1: usize = 4;
const INDEX_0: usize = 5;
const INDEX_1: usize = 6;

/// One physical arm joint.
pub(crate) struct ArmJoint {
    /// Model link index of the body this joint moves.
    pub link: usize,
    pub handle: MultibodyJointHandle,
    pub body: RigidBodyHandle,
    pub lower_rad: f32,
    pub upper_rad: f32,
    pub kp: f32,
    pub kd: f32,
    /// Largest speed of the motor setpoint (rad/s).
    pub max_rate_radps: f32,
    /// The motor's current setpoint (rad), slewed towards the command.
    pub setpoint_rad: f32,
}

impl ArmJoint {
    /// A motor on `joint` moving `body`, gains from the robot file scaled by `kp_scale` and
    /// `kd_scale`, its setpoint starting at the joint's default.
    pub(super) fn new(
        joint: &mate_kinematics::Joint,
        handle: MultibodyJointHandle,
        body: RigidBodyHandle,
        kp_scale: f64,
        kd_scale: f64,
    ) -> Self {
        Self {
            link: joint.child_link,
            handle,
            body,
            lower_rad: joint.lower_rad as f32,
            upper_rad: joint.upper_rad as f32,
            kp: (joint.kp_n_m_per_rad * kp_scale) as f32,
            kd: (joint.kd_n_m_s_per_rad * kd_scale) as f32,
            max_rate_radps: rate_limit(joint),
            setpoint_rad: joint.default_rad as f32,
        }
    }
}

/// One arm: 7 joints, then fingers and thumb.
pub(crate) struct Arm {
    pub joints: Vec<ArmJoint>,
    /// The wrist-yaw (palm) body, the grasp assist's anchor.
    pub palm: RigidBodyHandle,
    /// Model link indices of the palm and hand links (hand-contact tests).
    pub hand_links: Vec<usize>,
    /// Finger closing direction: the sign of the fully closed proximal angle, and its magnitude.
    pub close_sign: f64,
    pub close_range_rad: f64,
}

impl Arm {
    /// This arm's multibody: each arm is its own, rooted on its mount.
    fn multibody<'a>(&self, joints: &'a mut MultibodyJointSet) -> Option<&'a mut Multibody> {
        let first = self.joints.first()?;
        joints.get_mut(first.handle).map(|(mb, _)| mb)
    }
}

/// One hand's grasp through the assist, and the contact it stands for.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hold {
    /// The fixed joint from the palm to the held body.
    pub joint: ImpulseJointHandle,
    /// What the hand holds.
    pub held: Entity,
    /// The hand link whose real contact started the grasp: the held body's contact is published
    /// as this link's for as long as the grasp lasts.
    pub link: usize,
    /// Where that contact was, in the palm's frame (m): it rides with the hand.
    pub point_in_palm: nalgebra::Point3<f64>,
    /// The magnitude of the fixed joint's linear constraint impulse, summed over the current
    /// tick's substeps (N·s).
    pub impulse_n_s: f64,
}

impl Hold {
    /// Whether this grasp holds `e`.
    pub fn holds(&self, e: Entity) -> bool {
        self.held == e
    }
}

/// A robot's physics handles and servo state.
pub(crate) struct Robot {
    pub base: RigidBodyHandle,
    /// The arms' kinematic roots at the torso frame, one per arm (left, right).
    pub mounts: [RigidBodyHandle; 2],
    pub arms: [Arm; 2],
    pub base_mass_kg: f32,
    /// The whole robot's mass, arms included (kg).
    pub total_mass_kg: f32,
    /// The sole boxes' colliders (the support region's corners).
    pub foot_colliders: Vec<ColliderHandle>,
    /// The filtered loads the base support carries.
    pub support_load: super::support::Load,
    /// Colliders on the base: (handle, model link, link_from_shape).
    pub base_colliders: Vec<(ColliderHandle, usize, Isometry3<f64>)>,
    pub command: BodyCommand,
    pub q_body: [f64; BODY_JOINTS],
    pub qd_body: [f64; BODY_JOINTS],
    pub q_hands: [f64; HAND_JOINTS],
    /// Active grasp of each hand.
    pub grasps: [Option<Hold>; 2],
    /// Objects this robot let go of recently and the ticks until its hands touch them again.
    pub released: Vec<(Entity, u32)>,
    /// Height at which the base is considered fallen (m).
    pub fall_height_m: f64,
    /// The legs' gait (none for a model without sole frames: its legs follow the command).
    pub gait: Option<Gait>,
}

fn is_arm_joint(slot: JointSlot) -> bool {
    matches!(slot, JointSlot::Body(i) if i >= ARM_START[0])
}

/// Links carried by the arms (arm joints' children and every hand link).
pub(super) fn arm_links(model: &RobotModel) -> Vec<bool> {
    let mut on_arm = vec![false; model.links().len()];
    // Joints are parent-before-child in the file, so one pass propagates down the chains.
    for j in model.joints() {
        if is_arm_joint(j.slot) || matches!(j.slot, JointSlot::Hand(_)) || on_arm[j.parent_link] {
            on_arm[j.child_link] = true;
        }
    }
    on_arm
}

/// Which collision rules a robot collider follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Part {
    /// Pelvis, waist, torso.
    Base,
    /// A leg link above the sole.
    Leg,
    /// A sole link.
    Foot,
    /// Arm and hand links.
    Arm,
}

/// A collider of robot `r`'s link. Base colliders (pelvis, legs, torso) touch everything but
/// the floor and the robot itself; the feet touch the floor too; arm colliders ([`Part::Arm`]) touch objects, articulations and
/// other robots only. Arms hang from a mount that is placed, not driven (see
/// [`Robot::follow_mount`]), so a fast torso can sweep a hand deep into a table or the floor
/// within a substep; those contacts' impulses drove the arm multibody to NaN in the fuzz test.
/// Tables still stop the robot (its torso and legs), and hands interact with what they handle.
pub(super) fn collider_for(
    model: &RobotModel,
    link: usize,
    shape_index: usize,
    body_from_shape: &Isometry3<f64>,
    r: usize,
    part: Part,
) -> ColliderBuilder {
    let c = &model.links()[link].collisions[shape_index];
    let (shape, shape_fix) = shape_of(&c.shape);
    let filter = match part {
        Part::Arm => Group::ALL ^ robot_group(r) ^ GROUP_FLOOR ^ GROUP_STATIC,
        Part::Base => Group::ALL ^ robot_group(r) ^ GROUP_FLOOR,
        // The scenes' tables are solid boxes down to the floor where a real table leaves toe
        // space: stepping legs reach 0.25 m ahead of the pelvis and would stop (and, off
        // centre, spin) a robot walking up to a table that its pelvis and torso still meet.
        Part::Leg => Group::ALL ^ robot_group(r) ^ GROUP_FLOOR ^ GROUP_STATIC,
        Part::Foot => Group::ALL ^ robot_group(r) ^ GROUP_STATIC,
    };
    let on_arm = part == Part::Arm;
    // The feet touch the floor, but the solver leaves those contacts alone: the base support
    // carries the robot, and a foot's collider rides the base within a tick (it is re-placed
    // after the physics), so floor impulses on it would brake a planted foot's base and, through
    // the base's tilted principal frame with roll and pitch locked, spin it about z (measured:
    // a commanded -0.3 rad/s turned at +1.9 rad/s).
    let solver_filter = if part == Part::Foot {
        filter ^ GROUP_FLOOR
    } else {
        filter
    };
    let member = if on_arm {
        robot_arm_group(r)
    } else {
        robot_base_group(r)
    };
    ColliderBuilder::new(shape)
        .position(iso_to_pose(&(body_from_shape * shape_fix)))
        .density(0.0)
        .friction(1.0)
        .solver_groups(InteractionGroups::new(
            member,
            solver_filter,
            InteractionTestMode::And,
        ))
        .collision_groups(InteractionGroups::new(
            member,
            filter,
            InteractionTestMode::And,
        ))
        .user_data(tag(Entity::Robot(r, link)))
}

pub(super) fn mass_props(model: &RobotModel, links: &[(usize, Isometry3<f64>)]) -> MassProperties {
    let mut total: Option<MassProperties> = None;
    for (link, body_from_link) in links {
        let l = &model.links()[*link];
        let com = body_from_link * nalgebra::Point3::from(l.com_m);
        let i = l.inertia_diag_kg_m2;
        let m = MassProperties::new(
            Vector::new(com.x as f32, com.y as f32, com.z as f32),
            l.mass_kg as f32,
            // A floor on the principal moments: the file's finger and wrist-roll inertias
            // (~1e-6 kg·m²) make the arm's joint-space mass matrix ill-conditioned.
            Vector::new(i.x as f32, i.y as f32, i.z as f32).max(Vector::splat(INERTIA_FLOOR_KG_M2)),
        );
        // Summing onto MassProperties::default() gives a NaN principal frame: start from the
        // first link instead.
        total = Some(match total {
            None => m,
            Some(t) => t + m,
        });
    }
    total.unwrap_or_default()
}

impl Robot {
    /// Builds robot `r` at `world_from_base`.
    pub fn build(
        physics: &mut PhysicsWorld,
        model: &RobotModel,
        r: usize,
        world_from_base: Isometry3<f64>,
        support_model: super::SupportModel,
    ) -> Self {
        let q_body = model.default_body();
        let q_hands = model.default_hands();
        let poses = model.forward(&q_body, &q_hands);
        let on_arm = arm_links(model);
        let base_links: Vec<usize> = (0..model.links().len()).filter(|l| !on_arm[*l]).collect();
        let base_props = mass_props(
            model,
            &base_links
                .iter()
                .map(|l| (*l, poses.base_from_links()[*l]))
                .collect::<Vec<_>>(),
        );
        let base_mass_kg = base_props.mass();
        let base = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(iso_to_pose(&world_from_base))
                .locked_axes(match support_model {
                    super::SupportModel::Level => {
                        LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y
                    }
                    super::SupportModel::Balancing => LockedAxes::empty(),
                })
                .gravity_scale(0.0)
                .additional_mass_properties(base_props)
                .can_sleep(false),
        );
        let feet: Vec<usize> = ["left_sole", "right_sole"]
            .iter()
            .filter_map(|f| model.frame_id(f).map(|id| model.link_of(id)))
            .collect();
        let legs: Vec<usize> = LEGS
            .filter_map(|i| model.body_joint(i).map(|j| j.child_link))
            .collect();
        let mut base_colliders = Vec::new();
        let mut foot_colliders = Vec::new();
        for &link in &base_links {
            let part = if feet.contains(&link) {
                Part::Foot
            } else if legs.contains(&link) {
                Part::Leg
            } else {
                Part::Base
            };
            for (k, c) in model.links()[link].collisions.iter().enumerate() {
                let base_from_shape = poses.base_from_links()[link] * c.link_from_shape;
                let builder = collider_for(model, link, k, &base_from_shape, r, part);
                let h = physics
                    .colliders
                    .insert_with_parent(builder, base, &mut physics.bodies);
                base_colliders.push((h, link, c.link_from_shape * shape_of(&c.shape).1));
                if part == Part::Foot {
                    foot_colliders.push(h);
                }
            }
        }
        let torso = model.link_index("torso_link").unwrap_or(model.base_link());
        let world_from_torso = world_from_base * poses.base_from_links()[torso];
        let mounts = [0, 1].map(|_| {
            physics.insert_body(
                RigidBodyBuilder::kinematic_position_based().pose(iso_to_pose(&world_from_torso)),
            )
        });
        let arms = [0, 1].map(|side| {
            build_arm(
                physics,
                model,
                r,
                side,
                mounts[side],
                torso,
                &world_from_torso,
            )
        });
        let fall_height_m = 0.4 * model.standing_base_height_m();
        Self {
            base,
            mounts,
            arms,
            base_mass_kg,
            total_mass_kg: model.total_mass_kg() as f32,
            foot_colliders,
            support_load: super::support::Load::default(),
            base_colliders,
            command: BodyCommand {
                base_height_m: model.standing_base_height_m(),
                body_target_rad: q_body,
                hand_target_rad: q_hands,
                ..BodyCommand::default()
            },
            q_body,
            qd_body: [0.0; BODY_JOINTS],
            q_hands,
            grasps: [None, None],
            released: Vec::new(),
            fall_height_m,
            gait: Gait::new(model, GaitConfig::default(), &world_from_base).ok(),
        }
    }

    /// Runs the gait for the tick of `dt_secs` that just ended: from the base's pose after it and
    /// the applied base twist, the gait's leg joints become the command's leg targets, and their
    /// change over the tick its leg velocities.
    pub fn run_gait(&mut self, physics: &PhysicsWorld, dt_secs: f64) {
        let Some(gait) = self.gait.as_mut() else {
            return;
        };
        let world_from_base = super::body_iso(physics, self.base);
        let cmd = GaitCommand {
            vx_mps: self.command.base_vx_mps,
            vy_mps: self.command.base_vy_mps,
            yaw_rate_radps: self.command.base_yaw_rate_radps,
        };
        let out = gait.step(dt_secs, &world_from_base, &cmd);
        for (k, i) in LEGS.enumerate() {
            let before = self.q_body[i];
            self.command.body_target_rad[i] = out.q_legs_rad[k];
            self.command.body_velocity_radps[i] = (out.q_legs_rad[k] - before) / dt_secs;
        }
    }

    /// Moves the arm mounts to where the torso will be after a substep of `dt` seconds.
    pub fn follow_mount(&self, physics: &mut PhysicsWorld, base_from_torso: &Pose, dt: f32) {
        let Some(base) = physics.bodies.get(self.base) else {
            return;
        };
        let w = base.angvel();
        let next_rot = Rotation::from_scaled_axis(w * dt) * *base.rotation();
        let next = Pose::from_parts(base.translation() + base.linvel() * dt, next_rot);
        let target = next * *base_from_torso;
        // Placed, not driven: rapier (0.36) rewrites a multibody's root body from the root
        // link's pose after its forward kinematics, which resets a kinematic root's
        // `next_kinematic_position` to where it was, so a driven mount never moves and the arms
        // stay behind a walking base (regression test `arms_follow_a_walking_base`). The root
        // link reads the body's current pose, so the mount is put where the torso will be.
        self.place_mounts(physics, target);
    }

    /// Puts both arm mounts at `world_from_torso`.
    pub fn place_mounts(&self, physics: &mut PhysicsWorld, world_from_torso: Pose) {
        for handle in self.mounts {
            if let Some(mount) = physics.bodies.get_mut(handle) {
                mount.set_position(world_from_torso, true);
            }
        }
    }

    /// Caps the arms' joint speeds at [`MAX_ARM_JOINT_SPEED_RADPS`] (a non-finite speed becomes
    /// zero), in each arm's multibody. Extreme base and waist motion (the fuzz test's flipping
    /// commands) moves a mount a few centimetres per substep without a velocity the multibody
    /// sees; the arm's contact and limit impulses then fed on each other from 35 to 340 rad/s
    /// within a tick and to NaN in the next. Real arms cannot move at those speeds, so the cap
    /// only cuts runaways.
    ///
    /// Returns false when a joint coordinate is no longer finite: the arm has diverged.
    pub fn limit_arm_speeds(&self, physics: &mut PhysicsWorld) -> bool {
        let mut finite = true;
        for arm in &self.arms {
            let Some(mb) = arm.multibody(&mut physics.multibody_joints) else {
                continue;
            };
            for v in mb.generalized_velocity_mut().iter_mut() {
                *v = if v.is_finite() {
                    v.clamp(-MAX_ARM_JOINT_SPEED_RADPS, MAX_ARM_JOINT_SPEED_RADPS)
                } else {
                    0.0
                };
            }
            finite &= (0..mb.num_links()).all(|l| {
                mb.link(l)
                    .is_none_or(|link| link.joint.coords().iter().all(|c| c.is_finite()))
            });
        }
        finite
    }

    /// Slews every arm motor's setpoint towards the command for a tick of `dt` seconds.
    pub fn set_arm_targets(&mut self, physics: &mut PhysicsWorld, dt: f32) {
        for (side, arm) in self.arms.iter_mut().enumerate() {
            let hand = &self.command.hand_target_rad[side * 7..side * 7 + 7];
            for (k, j) in arm.joints.iter_mut().enumerate() {
                let target = if k < 7 {
                    self.command.body_target_rad[ARM_START[side] + k]
                } else if k == 7 {
                    0.5 * (hand[INDEX_0] + hand[MIDDLE_0])
                } else {
                    hand[THUMB_1]
                };
                let target = (target as f32).clamp(j.lower_rad, j.upper_rad);
                let step = j.max_rate_radps * dt;
                let before = j.setpoint_rad;
                j.setpoint_rad =
                    (before + (target - before).clamp(-step, step)).clamp(j.lower_rad, j.upper_rad);
                let vel = if dt > 0.0 {
                    (j.setpoint_rad - before) / dt
                } else {
                    0.0
                };
                if let Some((mb, link)) = physics.multibody_joints.get_mut(j.handle)
                    && let Some(l) = mb.link_mut(link)
                {
                    l.joint
                        .data
                        .set_motor(JointAxis::AngX, j.setpoint_rad, vel, j.kp, j.kd);
                }
            }
        }
    }

    /// Puts the arm multibody at the robot's current `q_body` and `q_hands` (kinematic replay):
    /// every physical arm, finger and thumb joint at its position (within its limits) with the
    /// arm joints' velocities from `qd_body` (fingers and thumbs at rest: a state has no hand
    /// velocities), each motor's setpoint where its joint now is (the slew starts from there),
    /// then forward kinematics from the mount's pose and the link bodies placed by it. The mount
    /// must already be where the torso is.
    pub fn impose_arms(&mut self, physics: &mut PhysicsWorld) {
        for (side, arm) in self.arms.iter_mut().enumerate() {
            let hand = &self.q_hands[side * 7..side * 7 + 7];
            for (k, j) in arm.joints.iter_mut().enumerate() {
                let (q, qd) = if k < 7 {
                    (
                        self.q_body[ARM_START[side] + k],
                        self.qd_body[ARM_START[side] + k],
                    )
                } else if k == 7 {
                    (0.5 * (hand[INDEX_0] + hand[MIDDLE_0]), 0.0)
                } else {
                    (hand[THUMB_1], 0.0)
                };
                let q = (q as f32).clamp(j.lower_rad, j.upper_rad);
                j.setpoint_rad = q;
                if k < 7 {
                    // The state reports what the multibody holds.
                    self.q_body[ARM_START[side] + k] = f64::from(q);
                }
                if let Some((mb, link)) = physics.multibody_joints.get_mut(j.handle) {
                    let Some(l) = mb.link_mut(link) else { continue };
                    // Rapier sets joint coordinates only by displacement. Two of them put the
                    // angle at `q` exactly (c - c = 0, then 0 + q), where one (q - c) may round:
                    // a replay imposing the recorded angle again must land on the same bits.
                    let now = l.joint.coords()[3];
                    l.joint.apply_displacement(&[-now]);
                    l.joint.apply_displacement(&[q]);
                    let dof = l.assembly_id();
                    if let Some(v) = mb.generalized_velocity_mut().get_mut(dof) {
                        *v = qd as f32;
                    }
                }
            }
        }
        for arm in &self.arms {
            if let Some(mb) = arm.multibody(&mut physics.multibody_joints) {
                mb.forward_kinematics(&physics.bodies, true);
                mb.update_rigid_bodies(&mut physics.bodies, true);
            }
        }
    }

    /// Reads the arm joint positions back and servos the kinematic joints for `dt_secs`.
    pub fn update_joints(&mut self, physics: &PhysicsWorld, model: &RobotModel, dt_secs: f64) {
        let before = self.q_body;
        for (i, q) in self.q_body.iter_mut().enumerate() {
            if i >= ARM_START[0] {
                continue;
            }
            let Some(joint) = model.body_joint(i) else {
                continue;
            };
            // A gait's leg target is already where the leg is due at the end of the tick (its
            // velocity is the step there), so it gets no velocity feed-forward on top.
            // Its trajectory is smooth, so the servo may run at the joint's rated speed; other
            // targets (an operator's waist) are capped at 6 rad/s.
            let gait_leg = self.gait.is_some() && LEGS.contains(&i);
            let (feed_forward, speed_radps) = if gait_leg {
                (0.0, joint.velocity_rad_per_sec)
            } else {
                (
                    self.command.body_velocity_radps[i] * dt_secs,
                    joint.velocity_rad_per_sec.min(6.0),
                )
            };
            let target = (self.command.body_target_rad[i] + feed_forward)
                .clamp(joint.lower_rad, joint.upper_rad);
            let step = speed_radps * dt_secs;
            *q += (target - *q).clamp(-step, step);
        }
        let mut fingers = [0.0; 2];
        let mut thumbs = [0.0; 2];
        for (side, arm) in self.arms.iter().enumerate() {
            for (k, j) in arm.joints.iter().enumerate() {
                let angle = physics
                    .multibody_joints
                    .get(j.handle)
                    .and_then(|(mb, link)| mb.link(link))
                    .map_or(0.0, |l| f64::from(l.joint.coords()[3]));
                match k {
                    0..7 => self.q_body[ARM_START[side] + k] = angle,
                    7 => fingers[side] = angle,
                    _ => thumbs[side] = angle,
                }
            }
        }
        for ((qd, q), was) in self.qd_body.iter_mut().zip(self.q_body).zip(before) {
            *qd = (q - was) / dt_secs;
        }
        for side in 0..2 {
            let o = side * 7;
            let cmd = &self.command.hand_target_rad[o..o + 7];
            let distal = |proximal_joint: usize, distal_joint: usize| {
                let (Some(p), Some(d)) = (
                    model.hand_joint(o + proximal_joint),
                    model.hand_joint(o + distal_joint),
                ) else {
                    return 0.0;
                };
                let ratio = (d.upper_rad - d.lower_rad) / (p.upper_rad - p.lower_rad).max(1e-6);
                (fingers[side] * ratio).clamp(d.lower_rad, d.upper_rad)
            };
            let servo = |current: f64, joint: usize, target: f64| {
                let step = 6.0 * dt_secs;
                let v = current + (target - current).clamp(-step, step);
                model
                    .hand_joint(o + joint)
                    .map_or(v, |j| v.clamp(j.lower_rad, j.upper_rad))
            };
            self.q_hands[o + THUMB_0] = servo(self.q_hands[o + THUMB_0], THUMB_0, cmd[THUMB_0]);
            self.q_hands[o + THUMB_1] = thumbs[side];
            self.q_hands[o + THUMB_2] = servo(self.q_hands[o + THUMB_2], THUMB_2, cmd[THUMB_2]);
            self.q_hands[o + MIDDLE_0] = fingers[side];
            self.q_hands[o + INDEX_0] = fingers[side];
            self.q_hands[o + MIDDLE_1] = distal(MIDDLE_0, MIDDLE_1);
            self.q_hands[o + INDEX_1] = distal(INDEX_0, INDEX_1);
        }
    }

    /// Moves the base colliders to the legs' and waist's current positions.
    pub fn place_base_colliders(&self, physics: &mut PhysicsWorld, model: &RobotModel) -> Pose {
        let poses = model.forward(&self.q_body, &self.q_hands);
        for (h, link, link_from_shape) in &self.base_colliders {
            if let Some(c) = physics.colliders.get_mut(*h) {
                let base_from_shape = poses.base_from_links()[*link] * link_from_shape;
                c.set_position_wrt_parent(iso_to_pose(&base_from_shape));
            }
        }
        let torso = model.link_index("torso_link").unwrap_or(model.base_link());
        iso_to_pose(&poses.base_from_links()[torso])
    }

    /// How far hand `side` is commanded closed, 0 (open) to 1 (closed).
    pub fn closure(&self, side: usize) -> f64 {
        let arm = &self.arms[side];
        let hand = &self.command.hand_target_rad[side * 7..side * 7 + 7];
        let proximal = 0.5 * (hand[INDEX_0] + hand[MIDDLE_0]);
        (proximal * arm.close_sign / arm.close_range_rad).clamp(0.0, 1.0)
    }
}
