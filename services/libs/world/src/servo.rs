//! [`ServoWorld`]: rapier3d rigid bodies with servo-joint robots on a supported base.
//!
//! Support model: each robot's base is one dynamic capsule (35 kg, the G1's mass) whose roll and
//! pitch are locked (the base is held upright, as a balance controller would hold it) and whose
//! planar velocity and yaw rate track the command through force- and torque-limited impulses, so
//! a robot that walks into an object pushes it through real contacts and is slowed by it. The 29
//! body and 14 hand joints are rate-limited position servos within their limits; they carry no
//! collision geometry. The articulated G1 ([`crate::ArticulatedWorld`]) replaced it everywhere:
//! `open-floor` and `bench-8` ran this world until issue 19. Nothing opens it now; it stays only
//! as the "old world" baseline of the physics benchmark ([`crate::bench`]), so that what the
//! whole-body physics costs is measured in the same run, not remembered.

use crate::clamp::{CommandLimits, clamp_command};
use crate::{World, WorldError, WorldEvent};
use mate_proto::domain::{BodyCommand, KinematicState, pose, vec3};
use mate_proto::{BODY_JOINTS, DEFAULT_PERIOD_SECS, HAND_JOINTS, v1};
use mate_rng::SplitMix64;
use mate_scene::Scene;
use rapier3d::prelude::*;

/// Physics substeps per control tick (5 ms at 50 Hz).
const SUBSTEPS: usize = 4;
/// Robot base mass (kg), Unitree G1.
const ROBOT_MASS_KG: f32 = 35.0;
/// Capsule radius and half height of the robot's base collider (m): 1.3 m tall in all.
const ROBOT_RADIUS_M: f32 = 0.2;
const ROBOT_HALF_HEIGHT_M: f32 = 0.45;
/// Pelvis (base frame) height above the floor when standing (m).
const STANDING_HEIGHT_M: f32 = ROBOT_RADIUS_M + ROBOT_HALF_HEIGHT_M;
/// Horizontal force and yaw torque limits of the support model (N, N·m).
const MAX_BASE_FORCE_N: f32 = 400.0;
const MAX_BASE_TORQUE_NM: f32 = 120.0;

/// Joint limits and servo speeds of the servo robot; [`World::apply`] clamps commands to the
/// limits (counted), besides the base limits every world shares ([`crate::clamp`]).
const BODY_JOINT_LIMIT_RAD: f64 = 2.6;
const HAND_JOINT_RANGE_RAD: (f64, f64) = (-1.05, 1.75);
const BODY_JOINT_SPEED_RADPS: f64 = 3.0;
const HAND_JOINT_SPEED_RADPS: f64 = 6.0;
/// The servo world's command limits: uniform joint ranges, the speed clamped as a whole.
const SERVO_LIMITS: CommandLimits = CommandLimits {
    clamp_axes_first: false,
    body_target_rad: [Some((-BODY_JOINT_LIMIT_RAD, BODY_JOINT_LIMIT_RAD)); BODY_JOINTS],
    body_velocity_radps: [Some(BODY_JOINT_SPEED_RADPS); BODY_JOINTS],
    hand_target_rad: [Some(HAND_JOINT_RANGE_RAD); HAND_JOINTS],
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Entity {
    Floor,
    Static(usize),
    Object(usize),
    Robot(usize),
}

/// The entity a collider's user data names (see `ServoWorld::tag`).
fn untag(data: u128) -> Option<Entity> {
    let kind = (data >> 64) as u64;
    let index = (data & u128::from(u64::MAX)) as usize;
    match kind {
        0 => Some(Entity::Floor),
        1 => Some(Entity::Static(index)),
        2 => Some(Entity::Object(index)),
        3 => Some(Entity::Robot(index)),
        _ => None,
    }
}

struct RobotSlot {
    body: RigidBodyHandle,
    command: BodyCommand,
    q_body: [f64; BODY_JOINTS],
    qd_body: [f64; BODY_JOINTS],
    q_hands: [f64; HAND_JOINTS],
}

/// The servo-joint world; see the module documentation for its support model.
pub struct ServoWorld {
    scene: Scene,
    physics: PhysicsWorld,
    robots: Vec<RobotSlot>,
    objects: Vec<RigidBodyHandle>,
    names: Vec<String>,
    contacts: crate::props::Touches<Entity>,
    /// Normal impulses of the current tick's earlier substeps, per touching pair (N·s).
    substep_impulses: std::collections::BTreeMap<(Entity, Entity), f64>,
    /// The last tick's period (s): contact impulses over it are mean forces.
    last_dt_secs: f64,
    events: Vec<WorldEvent>,
}

fn approach(current: f64, target: f64, max_step: f64) -> f64 {
    current + (target - current).clamp(-max_step, max_step)
}

fn yaw_of(rotation: &Rotation) -> f64 {
    let (x, y, z, w) = (
        rotation.x as f64,
        rotation.y as f64,
        rotation.z as f64,
        rotation.w as f64,
    );
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

impl ServoWorld {
    /// Builds the world of `scene` at its initial state for `seed`.
    pub fn new(scene: Scene, seed: u64) -> Self {
        let mut world = Self {
            scene,
            physics: PhysicsWorld::new(),
            robots: Vec::new(),
            objects: Vec::new(),
            names: Vec::new(),
            contacts: crate::props::Touches::new(),
            substep_impulses: std::collections::BTreeMap::new(),
            last_dt_secs: mate_proto::DEFAULT_PERIOD_SECS,
            events: Vec::new(),
        };
        world.reset(seed);
        world
    }

    fn entity_name(&self, entity: Entity) -> String {
        match entity {
            Entity::Floor => "floor".to_owned(),
            Entity::Static(i) => self.scene.statics[i].name.clone(),
            Entity::Object(i) => self.scene.objects[i].name.clone(),
            Entity::Robot(i) => format!("robot{i}/pelvis"),
        }
    }

    fn tag(kind: u64, index: usize) -> u128 {
        (u128::from(kind) << 64) | index as u128
    }

    fn build(&mut self, seed: u64) {
        let mut rng = SplitMix64::new(seed);
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = DEFAULT_PERIOD_SECS as f32 / SUBSTEPS as f32;
        let floor = physics.insert_body(RigidBodyBuilder::fixed());
        physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid(20.0, 20.0, 0.1)
                .translation(Vector::new(0.0, 0.0, -0.1))
                .friction(0.8)
                .user_data(Self::tag(0, 0)),
            floor,
            &mut physics.bodies,
        );
        for (i, s) in self.scene.statics.iter().enumerate() {
            crate::props::insert_static(&mut physics, s, Self::tag(1, i), None);
        }
        self.objects.clear();
        for (i, o) in self.scene.objects.iter().enumerate() {
            let body =
                crate::props::insert_object(&mut physics, o, &mut rng, Self::tag(2, i), None);
            self.objects.push(body);
        }
        self.robots.clear();
        for (i, r) in self.scene.robots.iter().enumerate() {
            let spawn = Vector::new(r.spawn_m[0] as f32, r.spawn_m[1] as f32, STANDING_HEIGHT_M);
            let body = physics.insert_body(
                RigidBodyBuilder::dynamic()
                    .translation(spawn)
                    .rotation(Vector::new(0.0, 0.0, r.spawn_yaw_rad as f32))
                    .locked_axes(LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y)
                    .can_sleep(false),
            );
            physics.colliders.insert_with_parent(
                ColliderBuilder::capsule_z(ROBOT_HALF_HEIGHT_M, ROBOT_RADIUS_M)
                    .mass(ROBOT_MASS_KG)
                    // The support model moves the base; floor friction would fight it.
                    .friction(0.0)
                    .friction_combine_rule(CoefficientCombineRule::Min)
                    .user_data(Self::tag(3, i)),
                body,
                &mut physics.bodies,
            );
            let command = BodyCommand {
                base_height_m: f64::from(STANDING_HEIGHT_M),
                ..BodyCommand::default()
            };
            self.robots.push(RobotSlot {
                body,
                command,
                q_body: [0.0; BODY_JOINTS],
                qd_body: [0.0; BODY_JOINTS],
                q_hands: [0.0; HAND_JOINTS],
            });
        }
        self.names = (0..self.scene.objects.len())
            .map(|i| self.scene.objects[i].name.clone())
            .collect();
        self.physics = physics;
        self.contacts.clear();
        self.substep_impulses.clear();
        self.events.clear();
    }

    fn drive_bases(&mut self, dt: f32) {
        for slot in &self.robots {
            let Some(body) = self.physics.bodies.get_mut(slot.body) else {
                continue;
            };
            let yaw = yaw_of(body.rotation());
            let (s, c) = yaw.sin_cos();
            let cmd = &slot.command;
            let vx = (c * cmd.base_vx_mps - s * cmd.base_vy_mps) as f32;
            let vy = (s * cmd.base_vx_mps + c * cmd.base_vy_mps) as f32;
            let v = body.linvel();
            let max_impulse = MAX_BASE_FORCE_N * dt;
            let ix = (ROBOT_MASS_KG * (vx - v.x)).clamp(-max_impulse, max_impulse);
            let iy = (ROBOT_MASS_KG * (vy - v.y)).clamp(-max_impulse, max_impulse);
            body.apply_impulse(Vector::new(ix, iy, 0.0), true);
            // Yaw: torque-limited tracking of the commanded rate (inertia of a 35 kg capsule).
            let inertia = 0.5 * ROBOT_MASS_KG * ROBOT_RADIUS_M * ROBOT_RADIUS_M;
            let w = body.angvel();
            let max_ang = MAX_BASE_TORQUE_NM * dt;
            let iz = (inertia * (cmd.base_yaw_rate_radps as f32 - w.z)).clamp(-max_ang, max_ang);
            body.apply_torque_impulse(Vector::new(0.0, 0.0, iz), true);
        }
    }

    fn servo_joints(&mut self, dt_secs: f64) {
        for slot in &mut self.robots {
            for j in 0..BODY_JOINTS {
                let before = slot.q_body[j];
                let feed_forward = slot.command.body_velocity_radps[j] * dt_secs;
                let target = slot.command.body_target_rad[j] + feed_forward;
                slot.q_body[j] = approach(before, target, BODY_JOINT_SPEED_RADPS * dt_secs)
                    .clamp(-BODY_JOINT_LIMIT_RAD, BODY_JOINT_LIMIT_RAD);
                slot.qd_body[j] = (slot.q_body[j] - before) / dt_secs;
            }
            for j in 0..HAND_JOINTS {
                slot.q_hands[j] = approach(
                    slot.q_hands[j],
                    slot.command.hand_target_rad[j],
                    HAND_JOINT_SPEED_RADPS * dt_secs,
                );
            }
        }
    }

    fn detect_contacts(&mut self) {
        let last = crate::props::touching(&self.physics, untag, Entity::Floor, true);
        let now = crate::props::tick_touches(last, &self.substep_impulses);
        let events = crate::props::contact_changes(&self.contacts, &now, |a, b, acquired| {
            self.contact_event(a, b, acquired)
        });
        self.events.extend(events);
        self.contacts = now;
    }

    fn contact_event(&self, a: Entity, b: Entity, acquired: bool) -> WorldEvent {
        let robot_index = [a, b].into_iter().find_map(|e| match e {
            Entity::Robot(i) => Some(i as u32),
            _ => None,
        });
        let (body_a, body_b) = self.ordered_names(a, b);
        WorldEvent::Contact(v1::ContactChange {
            robot_index,
            body_a,
            body_b,
            acquired,
        })
    }

    fn ordered_names(&self, a: Entity, b: Entity) -> (String, String) {
        let (na, nb) = (self.entity_name(a), self.entity_name(b));
        if na <= nb { (na, nb) } else { (nb, na) }
    }

    fn body_state(
        &self,
        name: String,
        kind: v1::BodyKind,
        robot_index: Option<u32>,
        handle: RigidBodyHandle,
    ) -> v1::BodyState {
        let Some(body) = self.physics.bodies.get(handle) else {
            return v1::BodyState {
                name,
                kind: kind as i32,
                robot_index,
                ..Default::default()
            };
        };
        let t = body.translation();
        let r = body.rotation();
        let v = body.linvel();
        let w = body.angvel();
        v1::BodyState {
            name,
            kind: kind as i32,
            robot_index,
            world_from_body: Some(pose(
                [t.x, t.y, t.z].map(f64::from),
                [r.x, r.y, r.z, r.w].map(f64::from),
            )),
            linear_velocity_mps: Some(vec3(v.x.into(), v.y.into(), v.z.into())),
            angular_velocity_radps: Some(vec3(w.x.into(), w.y.into(), w.z.into())),
        }
    }

    fn slot(&self, robot: usize) -> Result<&RobotSlot, WorldError> {
        self.robots.get(robot).ok_or(WorldError::NoSuchRobot {
            robot,
            count: self.robots.len(),
        })
    }
}

impl World for ServoWorld {
    fn robot_count(&self) -> usize {
        self.robots.len()
    }

    fn scene(&self) -> &Scene {
        &self.scene
    }

    fn reset(&mut self, seed: u64) {
        self.build(seed);
    }

    fn apply(&mut self, robot: usize, command: &BodyCommand) -> Result<usize, WorldError> {
        let count = self.robots.len();
        let slot = self
            .robots
            .get_mut(robot)
            .ok_or(WorldError::NoSuchRobot { robot, count })?;
        let (c, clamped) = clamp_command(command, &SERVO_LIMITS);
        slot.command = c;
        Ok(clamped)
    }

    fn hold(&mut self, robot: usize) -> Result<(), WorldError> {
        let count = self.robots.len();
        let slot = self
            .robots
            .get_mut(robot)
            .ok_or(WorldError::NoSuchRobot { robot, count })?;
        slot.command = BodyCommand {
            base_height_m: slot.command.base_height_m,
            body_target_rad: slot.q_body,
            hand_target_rad: slot.q_hands,
            ..BodyCommand::default()
        };
        Ok(())
    }

    fn impose(&mut self, robot: usize, _state: &KinematicState) -> Result<usize, WorldError> {
        self.slot(robot)?;
        Err(WorldError::Unsupported {
            what: "imposing a robot state",
        })
    }

    fn step(&mut self, dt_secs: f64) {
        let sub_dt = (dt_secs / SUBSTEPS as f64) as f32;
        self.physics.integration_parameters.dt = sub_dt;
        self.substep_impulses.clear();
        for k in 0..SUBSTEPS {
            self.drive_bases(sub_dt);
            self.physics.step();
            if k + 1 < SUBSTEPS {
                let substep = crate::props::touching(&self.physics, untag, Entity::Floor, false);
                crate::props::add_impulses(&mut self.substep_impulses, &substep);
            }
        }
        self.last_dt_secs = dt_secs;
        self.servo_joints(dt_secs);
        self.detect_contacts();
    }

    fn robot_state(&self, robot: usize) -> Result<v1::RobotState, WorldError> {
        let slot = self.slot(robot)?;
        let base = self.body_state(
            String::new(),
            v1::BodyKind::RobotLink,
            Some(robot as u32),
            slot.body,
        );
        Ok(v1::RobotState {
            robot_index: robot as u32,
            world_from_base: base.world_from_body,
            base_linear_velocity_mps: base.linear_velocity_mps,
            base_angular_velocity_radps: base.angular_velocity_radps,
            body_joint_position_rad: slot.q_body.to_vec(),
            body_joint_velocity_radps: slot.qd_body.to_vec(),
            hand_joint_position_rad: slot.q_hands.to_vec(),
            // The base is held upright by the support model: gravity is straight down.
            projected_gravity: Some(vec3(0.0, 0.0, -1.0)),
            applied_command: Some(v1::WholeBodyCommand::from(&slot.command)),
            ..Default::default()
        })
    }

    fn world_state(&self) -> v1::WorldState {
        let mut bodies = Vec::with_capacity(self.robots.len() + self.objects.len());
        for (i, slot) in self.robots.iter().enumerate() {
            bodies.push(self.body_state(
                format!("robot{i}/pelvis"),
                v1::BodyKind::RobotLink,
                Some(i as u32),
                slot.body,
            ));
        }
        for (i, handle) in self.objects.iter().enumerate() {
            bodies.push(self.body_state(
                self.names[i].clone(),
                v1::BodyKind::Object,
                None,
                *handle,
            ));
        }
        let contacts = self
            .contacts
            .iter()
            .map(|(&(a, b), touch)| {
                crate::props::contact_message(self.ordered_names(a, b), touch, self.last_dt_secs)
            })
            .collect();
        v1::WorldState {
            bodies,
            contacts,
            ..Default::default()
        }
    }

    fn take_events(&mut self) -> Vec<WorldEvent> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::clamp::MAX_SPEED_MPS;
    use mate_scene::load_scene;
    use prost::Message;

    fn run(seed: u64, ticks: usize) -> Vec<Vec<u8>> {
        let mut world = ServoWorld::new(load_scene("open-floor").unwrap(), seed);
        let mut out = Vec::new();
        for t in 0..ticks {
            let cmd = BodyCommand {
                base_vx_mps: 0.6,
                base_yaw_rate_radps: 0.1 * (t as f64 * 0.05).sin(),
                ..BodyCommand::default()
            };
            world.apply(0, &cmd).unwrap();
            world
                .apply(
                    1,
                    &BodyCommand {
                        base_vx_mps: 0.3,
                        ..BodyCommand::default()
                    },
                )
                .unwrap();
            world.step(DEFAULT_PERIOD_SECS);
            out.push(world.world_state().encode_to_vec());
        }
        out
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_bytes() {
        let a = run(7, 100);
        assert_eq!(a, run(7, 100));
        assert_ne!(a[0], run(8, 100)[0]);
    }

    #[test]
    fn a_robot_walking_into_the_crate_pushes_it() {
        let mut world = ServoWorld::new(load_scene("open-floor").unwrap(), 1);
        let crate_x0 = world.world_state().bodies[2]
            .world_from_body
            .unwrap()
            .position_m
            .unwrap()
            .x;
        let mut acquired = false;
        for _ in 0..150 {
            world
                .apply(
                    0,
                    &BodyCommand {
                        base_vx_mps: 0.8,
                        ..BodyCommand::default()
                    },
                )
                .unwrap();
            world.step(DEFAULT_PERIOD_SECS);
            acquired |= world.take_events().iter().any(|e| matches!(e, WorldEvent::Contact(c) if c.acquired && c.body_b == "robot0/pelvis"));
        }
        let crate_x1 = world.world_state().bodies[2]
            .world_from_body
            .unwrap()
            .position_m
            .unwrap()
            .x;
        assert!(acquired, "no contact between robot 0 and the crate");
        assert!(
            crate_x1 > crate_x0 + 0.5,
            "crate moved from {crate_x0} to {crate_x1}"
        );
    }

    #[test]
    fn out_of_range_commands_are_clamped_and_counted() {
        let mut world = ServoWorld::new(load_scene("open-floor").unwrap(), 1);
        let mut cmd = BodyCommand {
            base_vx_mps: 50.0,
            base_yaw_rate_radps: -9.0,
            ..BodyCommand::default()
        };
        cmd.body_target_rad[3] = 10.0;
        assert_eq!(world.apply(0, &cmd).unwrap(), 4); // speed, yaw rate, height (0 < min), joint 3
        for _ in 0..50 {
            world.step(DEFAULT_PERIOD_SECS);
        }
        let state = world.robot_state(0).unwrap();
        let v = state.base_linear_velocity_mps.unwrap();
        assert!(v.x.hypot(v.y) <= MAX_SPEED_MPS + 0.05);
        assert!(state.body_joint_position_rad[3] <= BODY_JOINT_LIMIT_RAD);
        assert!(matches!(
            world.apply(5, &cmd),
            Err(WorldError::NoSuchRobot { robot: 5, count: 2 })
        ));
    }

    #[test]
    fn hold_stops_the_base() {
        let mut world = ServoWorld::new(load_scene("open-floor").unwrap(), 1);
        for _ in 0..25 {
            world
                .apply(
                    1,
                    &BodyCommand {
                        base_vx_mps: 1.0,
                        ..BodyCommand::default()
                    },
                )
                .unwrap();
            world.step(DEFAULT_PERIOD_SECS);
        }
        world.hold(1).unwrap();
        for _ in 0..25 {
            world.step(DEFAULT_PERIOD_SECS);
        }
        let v = world
            .robot_state(1)
            .unwrap()
            .base_linear_velocity_mps
            .unwrap();
        assert!(v.x.abs() < 0.02, "still moving at {}", v.x);
    }
}
