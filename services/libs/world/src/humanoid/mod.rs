//! [`ArticulatedWorld`]: whole-body G1 humanoids, objects and articulated fixtures in one
//! rapier3d world.
//!
//! The robot comes from `sim-scenes/robots/g1.toml` through `mate-kinematics` (the file the
//! gateways' IK loads); [`robot`] documents how it is put into the physics world (supported
//! base, kinematic legs stepping to the robot's own gait with feet on the floor, two
//! force-limited 9-DoF multibody arms). Objects are free rigid bodies;
//! doors are 1-DoF multibodies on a fixed hinge; carts and beds are bodies on caster spheres.
//! Every interaction between robots, objects and fixtures goes through contacts and friction. The
//! only assist is the grasp assist ([`grasp`]): a fixed joint created when a hand link touches a
//! body while the hand is commanded closed, removed when it opens, published as an event.
//! Task stages, success and failure are evaluated after every step ([`task`]). A robot's state
//! can also be imposed instead of simulated (kinematic replay, [`impose`]).

mod arm_build;
mod convert;
mod grasp;
mod impose;
mod robot;
mod state;
mod support;
mod task;

use crate::{World, WorldError, WorldEvent};
use mate_kinematics::RobotModel;
use mate_proto::domain::{BodyCommand, KinematicState};
use mate_proto::{DEFAULT_PERIOD_SECS, v1};
use mate_rng::SplitMix64;
use mate_scene::ArticulationKind;
use mate_scene::Scene;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rapier3d::prelude::*;
use robot::Robot;
use std::sync::Arc;
pub use support::SupportModel;

/// Physics substeps per control tick (10 ms at 50 Hz). Measured with `physics_bench`: 4 × 5 ms
/// cost 5.9 ms a tick for two robots and 21.5 ms for eight, 2 × 10 ms 3.1 ms and 11.7 ms, with
/// the same standing, contact and fuzz behaviour (the arm setpoints are slewed, see
/// `robot::MAX_ARM_SETPOINT_RATE_RADPS`).
pub(crate) const SUBSTEPS: usize = 2;
/// Solver iterations per substep (rapier's default).
const SOLVER_ITERATIONS: usize = 4;
/// Radius of a caster sphere (m).
const CASTER_RADIUS_M: f32 = 0.05;

pub(crate) const GROUP_FLOOR: Group = Group::GROUP_1;
pub(crate) const GROUP_STATIC: Group = Group::GROUP_2;
pub(crate) const GROUP_OBJECT: Group = Group::GROUP_3;
pub(crate) const GROUP_ARTIC: Group = Group::GROUP_4;

/// Robots per articulated world with distinct collision groups (more share groups).
const ROBOT_GROUP_SLOTS: usize = 12;

/// The collision group of robot `r`'s base colliders (pelvis, legs, torso).
pub(crate) fn robot_base_group(r: usize) -> Group {
    Group::from_bits_truncate(1 << (8 + (r % ROBOT_GROUP_SLOTS)))
}

/// The collision group of robot `r`'s arm and hand colliders.
pub(crate) fn robot_arm_group(r: usize) -> Group {
    Group::from_bits_truncate(1 << (8 + ROBOT_GROUP_SLOTS + (r % ROBOT_GROUP_SLOTS)))
}

/// Every collider of robot `r` (its parts never collide with each other).
pub(crate) fn robot_group(r: usize) -> Group {
    robot_base_group(r) | robot_arm_group(r)
}

/// What a collider belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Entity {
    Floor,
    Static(usize),
    Object(usize),
    Artic(usize),
    /// Robot index and model link index.
    Robot(usize, usize),
}

pub(crate) fn tag(e: Entity) -> u128 {
    let (kind, a, b) = match e {
        Entity::Floor => (0u128, 0u128, 0u128),
        Entity::Static(i) => (1, 0, i as u128),
        Entity::Object(i) => (2, 0, i as u128),
        Entity::Artic(i) => (3, 0, i as u128),
        Entity::Robot(r, l) => (4, r as u128, l as u128),
    };
    (kind << 120) | (a << 64) | b
}

fn untag(data: u128) -> Option<Entity> {
    let kind = data >> 120;
    let a = ((data >> 64) & 0xFFFF_FFFF) as usize;
    let b = (data & u128::from(u64::MAX)) as usize;
    match kind {
        0 => Some(Entity::Floor),
        1 => Some(Entity::Static(b)),
        2 => Some(Entity::Object(b)),
        3 => Some(Entity::Artic(b)),
        4 => Some(Entity::Robot(a, b)),
        _ => None,
    }
}

/// An articulated fixture's physics.
pub(crate) struct Artic {
    pub body: RigidBodyHandle,
    /// The hinge joint (revolute).
    pub hinge: Option<MultibodyJointHandle>,
    pub latched: bool,
    /// Coordinates after the last step and the step before (angle, or x, y, yaw).
    pub coords: [f64; 3],
    pub velocity: [f64; 3],
}

/// The articulated-humanoid world; see the module documentation.
pub struct ArticulatedWorld {
    scene: Scene,
    model: Arc<RobotModel>,
    physics: PhysicsWorld,
    robots: Vec<Robot>,
    base_from_torso: Vec<Pose>,
    /// Which model links are on an arm (their loads reach the base through [`support`]).
    on_arm: Vec<bool>,
    /// How the robots' bases are supported.
    support: SupportModel,
    objects: Vec<RigidBodyHandle>,
    artics: Vec<Artic>,
    /// The touching pairs of the last tick, grasps' contacts included.
    contacts: crate::props::Touches<Entity>,
    /// The pairs of [`Self::contacts`] that only a grasp publishes (the solver did not see them).
    grasp_only: Vec<(Entity, Entity)>,
    /// Normal impulses of the current tick's earlier substeps, per touching pair (N·s).
    substep_impulses: std::collections::BTreeMap<(Entity, Entity), f64>,
    /// The last tick's period (s): contact impulses over it are mean forces.
    last_dt_secs: f64,
    events: Vec<WorldEvent>,
    task: task::TaskState,
    /// Time spent in the last step's physics and in its bookkeeping (s), for the benchmark.
    pub(crate) last_step_profile: [f64; 2],
    /// The solver panicked: the world no longer steps (see [`World::step`]).
    diverged: bool,
}

impl ArticulatedWorld {
    /// Builds the world of `scene` with robots of `model` at its initial state for `seed`, on
    /// the support model the scene names (`base_support`, balancing by default).
    pub fn new(scene: Scene, model: Arc<RobotModel>, seed: u64) -> Self {
        let support = match scene.scene.base_support {
            mate_scene::BaseSupport::Balancing => SupportModel::Balancing,
            mate_scene::BaseSupport::Level => SupportModel::Level,
        };
        Self::with_support(scene, model, seed, support)
    }

    /// As [`Self::new`], with the robots' bases on `support` (see [`SupportModel`]).
    pub fn with_support(
        scene: Scene,
        model: Arc<RobotModel>,
        seed: u64,
        support: SupportModel,
    ) -> Self {
        let on_arm = robot::arm_links(&model);
        let mut world = Self {
            scene,
            model,
            on_arm,
            support,
            physics: PhysicsWorld::new(),
            robots: Vec::new(),
            base_from_torso: Vec::new(),
            objects: Vec::new(),
            artics: Vec::new(),
            contacts: crate::props::Touches::new(),
            grasp_only: Vec::new(),
            substep_impulses: std::collections::BTreeMap::new(),
            last_dt_secs: DEFAULT_PERIOD_SECS,
            events: Vec::new(),
            task: task::TaskState::default(),
            last_step_profile: [0.0; 2],
            diverged: false,
        };
        world.build(seed);
        world
    }

    /// Loads the robot description from the scene folder (`robots/g1.toml`, or its copy built
    /// into the binary) and builds the world.
    pub fn open(scene: Scene, seed: u64) -> Result<Self, WorldError> {
        let (path, text) = mate_scene::read_scene_file("robots/g1.toml").map_err(|source| {
            let path = mate_scene::scene_dir().join("robots").join("g1.toml");
            WorldError::Robot {
                path: path.clone(),
                source: mate_kinematics::ModelError::Io { path, source },
            }
        })?;
        let model = RobotModel::from_toml_str(&text).map_err(|source| WorldError::Robot {
            path: path.clone(),
            source,
        })?;
        Ok(Self::new(scene, Arc::new(model), seed))
    }

    /// The contacts of the last step that the solver itself saw, as `(body_a, body_b)` names:
    /// `WorldState.contacts` without those only a grasp publishes (which is what the world
    /// published before docs/decisions/0032). For measurements; the recording has the whole set.
    pub fn solver_contacts(&self) -> Vec<(String, String)> {
        self.contacts
            .keys()
            .filter(|k| !self.grasp_only.contains(k))
            .map(|&(a, b)| self.ordered_names(a, b))
            .collect()
    }

    /// The physics diverged: the episode fails with `why`, the world stops stepping, and what it
    /// publishes stays the last finite state (published states are sanitised).
    fn diverge(&mut self, why: &str) {
        self.diverged = true;
        self.task.outcome.get_or_insert((
            v1::EpisodeOutcome::Failure,
            format!("physics diverged ({why}); the world is frozen"),
        ));
    }

    fn slot(&self, robot: usize) -> Result<&Robot, WorldError> {
        self.robots.get(robot).ok_or(WorldError::NoSuchRobot {
            robot,
            count: self.robots.len(),
        })
    }

    fn groups(member: Group) -> InteractionGroups {
        InteractionGroups::new(member, Group::ALL, InteractionTestMode::And)
    }

    fn build(&mut self, seed: u64) {
        self.diverged = false;
        let mut rng = SplitMix64::new(seed);
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = DEFAULT_PERIOD_SECS as f32 / SUBSTEPS as f32;
        physics.integration_parameters.num_solver_iterations = SOLVER_ITERATIONS;
        let floor = physics.insert_body(RigidBodyBuilder::fixed());
        physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid(30.0, 30.0, 0.1)
                .translation(Vector::new(0.0, 0.0, -0.1))
                .friction(0.8)
                .collision_groups(Self::groups(GROUP_FLOOR))
                // Named as the floor for the solver too, so that the feet can leave it out (see
                // `robot::collider_for`).
                .solver_groups(Self::groups(GROUP_FLOOR))
                .user_data(tag(Entity::Floor)),
            floor,
            &mut physics.bodies,
        );
        for (i, s) in self.scene.statics.iter().enumerate() {
            crate::props::insert_static(
                &mut physics,
                s,
                tag(Entity::Static(i)),
                Some(Self::groups(GROUP_STATIC)),
            );
        }
        // Draw order is part of the seed contract: objects, then articulations.
        self.objects.clear();
        for (i, o) in self.scene.objects.iter().enumerate() {
            let body = crate::props::insert_object(
                &mut physics,
                o,
                &mut rng,
                tag(Entity::Object(i)),
                Some(Self::groups(GROUP_OBJECT)),
            );
            self.objects.push(body);
        }
        self.artics.clear();
        for (i, a) in self.scene.articulations.iter().enumerate() {
            let artic = Self::build_artic(&mut physics, &mut rng, i, a);
            self.artics.push(artic);
        }
        self.robots.clear();
        self.base_from_torso.clear();
        for (i, r) in self.scene.robots.iter().enumerate() {
            let world_from_base = Isometry3::from_parts(
                Translation3::new(
                    r.spawn_m[0],
                    r.spawn_m[1],
                    self.model.standing_base_height_m(),
                ),
                UnitQuaternion::from_euler_angles(0.0, 0.0, r.spawn_yaw_rad),
            );
            let robot = Robot::build(&mut physics, &self.model, i, world_from_base, self.support);
            let torso = robot.place_base_colliders(&mut physics, &self.model);
            self.base_from_torso.push(torso);
            self.robots.push(robot);
        }
        // Mass properties (the links' additional masses) are otherwise only computed lazily,
        // after the multibodies' first mass matrix: the arms would start massless and blow up.
        let handles: Vec<RigidBodyHandle> = physics.bodies.iter().map(|(h, _)| h).collect();
        for h in handles {
            if let Some(b) = physics.bodies.get_mut(h) {
                b.recompute_mass_properties_from_colliders(&physics.colliders);
            }
        }
        self.physics = physics;
        self.contacts.clear();
        self.grasp_only.clear();
        self.substep_impulses.clear();
        self.events.clear();
        self.task = task::TaskState::new(&self.scene);
        self.refresh_artic_coords(DEFAULT_PERIOD_SECS);
    }

    fn build_artic(
        physics: &mut PhysicsWorld,
        rng: &mut SplitMix64,
        i: usize,
        a: &mate_scene::SceneArticulation,
    ) -> Artic {
        let [hx, hy, hz] = a.half_extents_m.map(|v| v as f32);
        let groups = Self::groups(GROUP_ARTIC);
        match a.kind {
            ArticulationKind::Revolute => {
                let hinge = a.hinge_m.unwrap_or(a.center_m);
                let [lo, hi] = a.limits_rad.unwrap_or([0.0, 0.0]);
                let anchor = physics.insert_body(RigidBodyBuilder::fixed().translation(
                    Vector::new(hinge[0] as f32, hinge[1] as f32, hinge[2] as f32),
                ));
                let center = Vector::new(
                    a.center_m[0] as f32,
                    a.center_m[1] as f32,
                    a.center_m[2] as f32,
                );
                let leaf = physics.insert_body(
                    RigidBodyBuilder::dynamic()
                        .translation(center)
                        .can_sleep(false),
                );
                physics.colliders.insert_with_parent(
                    ColliderBuilder::cuboid(hx, hy, hz)
                        .mass(a.mass_kg as f32)
                        .friction(a.friction as f32)
                        .collision_groups(groups)
                        .user_data(tag(Entity::Artic(i))),
                    leaf,
                    &mut physics.bodies,
                );
                let hinge_in_leaf = Vector::new(
                    (hinge[0] - a.center_m[0]) as f32,
                    (hinge[1] - a.center_m[1]) as f32,
                    0.0,
                );
                let (stiffness, max_torque) = Self::hinge_drive(a, a.latched);
                let joint = RevoluteJointBuilder::new(Vector::Z)
                    .local_anchor1(Vector::new(0.0, 0.0, center.z - hinge[2] as f32))
                    .local_anchor2(hinge_in_leaf)
                    .limits([lo as f32, hi as f32])
                    .motor_model(MotorModel::ForceBased)
                    .motor_position(0.0, stiffness, a.damping_n_m_s_per_rad as f32)
                    .motor_max_force(max_torque)
                    .contacts_enabled(false)
                    .build();
                let hinge = physics.insert_multibody_joint(anchor, leaf, joint);
                Artic {
                    body: leaf,
                    hinge,
                    latched: a.latched,
                    coords: [0.0; 3],
                    velocity: [0.0; 3],
                }
            }
            ArticulationKind::Planar => {
                let dx = rng.symmetric(a.randomize_xy_m);
                let dy = rng.symmetric(a.randomize_xy_m);
                let center = Vector::new(
                    (a.center_m[0] + dx) as f32,
                    (a.center_m[1] + dy) as f32,
                    a.center_m[2] as f32,
                );
                let body = physics.insert_body(
                    RigidBodyBuilder::dynamic()
                        .translation(center)
                        .locked_axes(LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y)
                        .linear_damping(a.linear_damping_per_sec as f32)
                        .angular_damping(a.linear_damping_per_sec as f32)
                        .can_sleep(false),
                );
                // The body rides on its casters: its box stops a caster's radius above the floor.
                // Down to the floor, the box carried most of the weight and the cart slid on the
                // box's friction (195 N of its 245 N on the box, a pushed cart measured).
                physics.colliders.insert_with_parent(
                    ColliderBuilder::cuboid(hx, hy, hz - 0.5 * CASTER_RADIUS_M)
                        .translation(Vector::new(0.0, 0.0, 0.5 * CASTER_RADIUS_M))
                        .mass(a.mass_kg as f32)
                        .friction(a.friction as f32)
                        .collision_groups(groups)
                        .user_data(tag(Entity::Artic(i))),
                    body,
                    &mut physics.bodies,
                );
                // Casters: spheres under the corners, touching the floor, nearly frictionless.
                let z = -center.z + CASTER_RADIUS_M;
                for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    physics.colliders.insert_with_parent(
                        ColliderBuilder::ball(CASTER_RADIUS_M)
                            .translation(Vector::new(
                                sx * (hx - CASTER_RADIUS_M),
                                sy * (hy - CASTER_RADIUS_M),
                                z,
                            ))
                            .mass(0.2)
                            .friction(a.caster_friction as f32)
                            .friction_combine_rule(CoefficientCombineRule::Min)
                            .collision_groups(groups)
                            .user_data(tag(Entity::Artic(i))),
                        body,
                        &mut physics.bodies,
                    );
                }
                Artic {
                    body,
                    hinge: None,
                    latched: false,
                    coords: [0.0; 3],
                    velocity: [0.0; 3],
                }
            }
        }
    }

    /// Hinge motor stiffness and torque limit: the latch while latched, else the door closer.
    fn hinge_drive(a: &mate_scene::SceneArticulation, latched: bool) -> (f32, f32) {
        if latched {
            (2000.0, a.latch_torque_n_m as f32)
        } else {
            (
                a.closer_stiffness_n_m_per_rad as f32,
                a.closer_max_torque_n_m as f32,
            )
        }
    }

    fn refresh_artic_coords(&mut self, dt_secs: f64) {
        for (i, a) in self.artics.iter_mut().enumerate() {
            let before = a.coords;
            match self.scene.articulations[i].kind {
                ArticulationKind::Revolute => {
                    a.coords[0] = a
                        .hinge
                        .and_then(|h| self.physics.multibody_joints.get(h))
                        .and_then(|(mb, link)| mb.link(link))
                        .map_or(0.0, |l| f64::from(l.joint.coords()[3]));
                }
                ArticulationKind::Planar => {
                    if let Some(b) = self.physics.bodies.get(a.body) {
                        let t = b.translation();
                        a.coords = [
                            f64::from(t.x),
                            f64::from(t.y),
                            convert::yaw_and_tilt(b.rotation()).0,
                        ];
                    }
                }
            }
            for ((v, now), was) in a.velocity.iter_mut().zip(a.coords).zip(before) {
                *v = (now - was) / dt_secs;
            }
        }
    }

    /// The tick's contacts: what the solver saw (the pairs touching after the last substep,
    /// with the impulses of every substep) and the contacts of the grasps; contact events for
    /// every pair that started or stopped touching.
    fn detect_contacts(&mut self) {
        let last = crate::props::touching(&self.physics, untag, Entity::Floor, true);
        let before = std::mem::replace(
            &mut self.contacts,
            crate::props::tick_touches(last, &self.substep_impulses),
        );
        self.add_grasp_contacts();
        let events = crate::props::contact_changes(&before, &self.contacts, |a, b, acquired| {
            self.contact_event(a, b, acquired)
        });
        self.events.extend(events);
    }

    fn contact_event(&self, a: Entity, b: Entity, acquired: bool) -> WorldEvent {
        let robot_index = [a, b].into_iter().find_map(|e| match e {
            Entity::Robot(r, _) => Some(r as u32),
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

    pub(crate) fn entity_name(&self, e: Entity) -> String {
        match e {
            Entity::Floor => "floor".to_owned(),
            Entity::Static(i) => self.scene.statics[i].name.clone(),
            Entity::Object(i) => self.scene.objects[i].name.clone(),
            Entity::Artic(i) => self.scene.articulations[i].name.clone(),
            Entity::Robot(r, l) => format!("robot{r}/{}", self.model.links()[l].name),
        }
    }

    fn ordered_names(&self, a: Entity, b: Entity) -> (String, String) {
        let (na, nb) = (self.entity_name(a), self.entity_name(b));
        if na <= nb { (na, nb) } else { (nb, na) }
    }

    fn release_latches(&mut self) {
        for (i, a) in self.artics.iter_mut().enumerate() {
            if !a.latched {
                continue;
            }
            let touched = self.contacts.keys().any(|&(x, y)| {
                let hand_on = |e: Entity, other: Entity| {
                    other == Entity::Artic(i)
                        && matches!(e, Entity::Robot(r, l) if self.robots.get(r).is_some_and(|rb| rb.arms.iter().any(|arm| arm.hand_links.contains(&l))))
                };
                hand_on(x, y) || hand_on(y, x)
            });
            if touched {
                a.latched = false;
                let spec = &self.scene.articulations[i];
                let (k, max) = Self::hinge_drive(spec, false);
                if let Some((mb, link)) = a
                    .hinge
                    .and_then(|h| self.physics.multibody_joints.get_mut(h))
                    && let Some(l) = mb.link_mut(link)
                {
                    l.joint.data.set_motor(
                        JointAxis::AngX,
                        0.0,
                        0.0,
                        k,
                        spec.damping_n_m_s_per_rad as f32,
                    );
                    l.joint.data.set_motor_max_force(JointAxis::AngX, max);
                }
            }
        }
    }
}

impl World for ArticulatedWorld {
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
        let model = Arc::clone(&self.model);
        let slot = self
            .robots
            .get_mut(robot)
            .ok_or(WorldError::NoSuchRobot { robot, count })?;
        let (c, clamped) = state::clamp_command(&model, command);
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
            // Hands keep their command: a hold never drops what a robot carries.
            hand_target_rad: slot.command.hand_target_rad,
            ..BodyCommand::default()
        };
        Ok(())
    }

    fn impose(&mut self, robot: usize, state: &KinematicState) -> Result<usize, WorldError> {
        self.impose_state(robot, state)
    }

    fn step(&mut self, dt_secs: f64) {
        // Joint and articulation velocities are differences over `dt_secs`: a zero, negative or
        // non-finite step would put inf or NaN into the state. Such a step advances nothing.
        if !(dt_secs > 0.0 && dt_secs.is_finite()) || self.diverged {
            return;
        }
        let t0 = std::time::Instant::now();
        let sub_dt = (dt_secs / SUBSTEPS as f64) as f32;
        self.physics.integration_parameters.dt = sub_dt;
        for robot in &mut self.robots {
            robot.set_arm_targets(&mut self.physics, dt_secs as f32);
        }
        self.substep_impulses.clear();
        self.clear_grasp_impulses();
        self.last_dt_secs = dt_secs;
        for k in 0..SUBSTEPS {
            for (r, (robot, torso)) in self.robots.iter().zip(&self.base_from_torso).enumerate() {
                robot.drive_base(&mut self.physics, sub_dt, self.support, self.task.fallen(r));
                robot.follow_mount(&mut self.physics, torso, sub_dt);
            }
            // rapier panics (a NaN reaching a motor constraint's clamp) rather than returning an
            // error when its solver diverges. The authority must outlive that: the episode ends
            // as a failure, the world stops moving, and the published state stays finite.
            let physics = &mut self.physics;
            let stepped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| physics.step()));
            if stepped.is_err() {
                self.diverge("the solver panicked");
                return;
            }
            let mut finite = true;
            for robot in &self.robots {
                finite &= robot.limit_arm_speeds(&mut self.physics);
            }
            if !finite {
                self.diverge("an arm's joint state stopped being finite");
                return;
            }
            self.add_grasp_impulses();
            if self.support == SupportModel::Balancing {
                let gravity = self.physics.gravity;
                let loads =
                    support::measure(&self.physics, &self.robots, &self.on_arm, gravity, sub_dt);
                for (robot, load) in self.robots.iter_mut().zip(&loads) {
                    robot.filter_loads(load, sub_dt);
                }
            }
            if k + 1 < SUBSTEPS {
                let substep = crate::props::touching(&self.physics, untag, Entity::Floor, false);
                crate::props::add_impulses(&mut self.substep_impulses, &substep);
            }
        }
        let t1 = std::time::Instant::now();
        let model = Arc::clone(&self.model);
        for (i, robot) in self.robots.iter_mut().enumerate() {
            // The gait reads where the physics put the base, so its stance feet stay planted.
            robot.run_gait(&self.physics, dt_secs);
            robot.update_joints(&self.physics, &model, dt_secs);
            self.base_from_torso[i] = robot.place_base_colliders(&mut self.physics, &model);
        }
        self.refresh_artic_coords(dt_secs);
        self.detect_contacts();
        self.release_latches();
        self.update_grasps();
        self.evaluate_task(dt_secs);
        self.last_step_profile = [(t1 - t0).as_secs_f64(), t1.elapsed().as_secs_f64()];
    }

    fn robot_state(&self, robot: usize) -> Result<v1::RobotState, WorldError> {
        let slot = self.slot(robot)?;
        Ok(self.robot_state_of(robot, slot))
    }

    fn world_state(&self) -> v1::WorldState {
        self.build_world_state()
    }

    fn take_events(&mut self) -> Vec<WorldEvent> {
        std::mem::take(&mut self.events)
    }

    fn outcome(&self) -> Option<(v1::EpisodeOutcome, String)> {
        self.task.outcome.clone()
    }
}

/// The pose of a body as an nalgebra isometry (identity if the handle is stale).
pub(crate) fn body_iso(physics: &PhysicsWorld, h: RigidBodyHandle) -> Isometry3<f64> {
    physics
        .bodies
        .get(h)
        .map_or_else(Isometry3::identity, |b| convert::pose_to_iso(b.position()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod support_tests;
#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;
