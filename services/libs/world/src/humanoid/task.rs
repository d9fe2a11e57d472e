//! Task stages, success and failure, evaluated after every step from the scene's conditions.

use super::{ArticulatedWorld, Entity, body_iso, convert::yaw_and_tilt};
use mate_proto::v1;
use mate_scene::Scene;
use mate_scene::{Condition, ConditionKind, FailureKind};

/// Progress of the task in an episode.
#[derive(Debug, Clone, Default)]
pub(crate) struct TaskState {
    /// How many stages are reached (`WorldState.stage`): stages are reached independently,
    /// each role's at the tick its condition first holds, so this only counts them.
    pub stage: u32,
    /// Whether each of the scene's stages ([`Scene::stages`], every role's) is reached.
    reached: Vec<bool>,
    pub sim_secs: f64,
    success_held_secs: f64,
    missing_contact_secs: Vec<f64>,
    dropped: Vec<bool>,
    fallen: Vec<bool>,
    pub outcome: Option<(v1::EpisodeOutcome, String)>,
}

impl TaskState {
    /// Whether robot `r` has fallen in this episode.
    pub(super) fn fallen(&self, r: usize) -> bool {
        self.fallen.get(r).copied().unwrap_or(false)
    }

    pub fn new(scene: &Scene) -> Self {
        Self {
            missing_contact_secs: vec![0.0; scene.failures.len()],
            dropped: vec![false; scene.objects.len()],
            fallen: vec![false; scene.robots.len()],
            reached: vec![false; scene.stages.len()],
            ..Self::default()
        }
    }
}

impl ArticulatedWorld {
    fn role_robot(&self, role: Option<&str>) -> Option<usize> {
        let role = role?;
        self.scene.robots.iter().position(|r| r.role == role)
    }

    /// The entity named `name` (objects, articulations, statics).
    pub(crate) fn entity_named(&self, name: &str) -> Option<Entity> {
        if let Some(i) = self.scene.objects.iter().position(|o| o.name == name) {
            return Some(Entity::Object(i));
        }
        if let Some(i) = self.scene.articulations.iter().position(|a| a.name == name) {
            return Some(Entity::Artic(i));
        }
        self.scene
            .statics
            .iter()
            .position(|s| s.name == name)
            .map(Entity::Static)
    }

    fn position_of(&self, e: Entity) -> Option<[f64; 3]> {
        let handle = match e {
            Entity::Object(i) => *self.objects.get(i)?,
            Entity::Artic(i) => self.artics.get(i)?.body,
            Entity::Static(i) => return Some(self.scene.statics.get(i)?.center_m),
            Entity::Robot(r, _) => self.robots.get(r)?.base,
            Entity::Floor => return None,
        };
        let t = body_iso(&self.physics, handle).translation.vector;
        Some([t.x, t.y, t.z])
    }

    fn artic_coord(&self, name: &str) -> Option<f64> {
        let (base, axis) = name.split_once('/').unwrap_or((name, ""));
        let i = self
            .scene
            .articulations
            .iter()
            .position(|a| a.name == base)?;
        let k = match axis {
            "" | "x" => 0,
            "y" => 1,
            "yaw" => 2,
            _ => return None,
        };
        self.artics.get(i).map(|a| a.coords[k])
    }

    /// Whether a hand link of robot `r` touches `e`, or one of its hands holds it.
    fn hand_on(&self, r: usize, e: Entity) -> bool {
        let Some(robot) = self.robots.get(r) else {
            return false;
        };
        let held = robot.grasps.iter().any(|g| g.is_some_and(|h| h.holds(e)));
        held || self.contacts.keys().any(|&(a, b)| {
            let on = |x: Entity, y: Entity| {
                y == e && matches!(x, Entity::Robot(rr, l) if rr == r && robot.arms.iter().any(|arm| arm.hand_links.contains(&l)))
            };
            on(a, b) || on(b, a)
        })
    }

    fn holds(&self, c: &Condition) -> bool {
        let robot = self.role_robot(c.role.as_deref());
        let target = self.entity_named(&c.target);
        match c.kind {
            ConditionKind::Near => {
                let (Some(r), Some(t)) = (robot, target) else {
                    return false;
                };
                let (Some(p), Some(q)) =
                    (self.position_of(Entity::Robot(r, 0)), self.position_of(t))
                else {
                    return false;
                };
                (p[0] - q[0]).hypot(p[1] - q[1]) <= c.radius_m.unwrap_or(0.0)
            }
            ConditionKind::Touching => match (robot, target) {
                (Some(r), Some(t)) => self.hand_on(r, t),
                _ => false,
            },
            ConditionKind::Grasped => match (robot, target) {
                (Some(r), Some(t)) => self.robots[r]
                    .grasps
                    .iter()
                    .any(|g| g.is_some_and(|h| h.holds(t))),
                _ => false,
            },
            ConditionKind::Released => {
                target.is_some_and(|t| !self.is_held(t) && self.speed_of(t) < 0.2)
            }
            ConditionKind::InRegion => {
                let Some(t) = target else { return false };
                if c.released && self.is_held(t) {
                    return false;
                }
                let Some(p) = self.position_of(t) else {
                    return false;
                };
                let p = match c.frame.as_deref().and_then(|f| self.entity_named(f)) {
                    Some(Entity::Artic(i)) => {
                        let frame = body_iso(&self.physics, self.artics[i].body);
                        let local = frame.inverse() * nalgebra::Point3::new(p[0], p[1], p[2]);
                        [local.x, local.y, local.z]
                    }
                    _ => p,
                };
                let (Some(center), Some(half)) = (c.region_center_m, c.region_half_extents_m)
                else {
                    return false;
                };
                (0..3).all(|k| (p[k] - center[k]).abs() <= half[k])
            }
            ConditionKind::ArticulationAtLeast => self
                .artic_coord(&c.target)
                .is_some_and(|v| v >= c.value.unwrap_or(f64::INFINITY)),
        }
    }

    fn speed_of(&self, e: Entity) -> f64 {
        let h = match e {
            Entity::Object(i) => self.objects.get(i).copied(),
            Entity::Artic(i) => self.artics.get(i).map(|a| a.body),
            _ => None,
        };
        h.and_then(|h| self.physics.bodies.get(h))
            .map_or(0.0, |b| f64::from(b.linvel().length()))
    }

    pub(crate) fn evaluate_task(&mut self, dt_secs: f64) {
        self.task.sim_secs += dt_secs;
        if self.task.outcome.is_some() {
            return;
        }
        // Falls: the base below the fall height or tilted past 0.6 rad.
        for r in 0..self.robots.len() {
            let iso = body_iso(&self.physics, self.robots[r].base);
            let q = iso.rotation;
            let rot = rapier3d::prelude::Rotation::from_xyzw(
                q.i as f32, q.j as f32, q.k as f32, q.w as f32,
            );
            let (_, tilt) = yaw_and_tilt(&rot);
            let low = iso.translation.vector.z < self.robots[r].fall_height_m;
            if (low || tilt > 0.6) && !self.task.fallen[r] {
                self.task.fallen[r] = true;
                let reason = if low {
                    "base below the fall height"
                } else {
                    "base tilted past 0.6 rad"
                };
                self.events.push(v1::event::Kind::Fell(v1::RobotFell {
                    robot_index: r as u32,
                    reason: reason.into(),
                }));
                self.task.outcome = Some((
                    v1::EpisodeOutcome::Failure,
                    format!("robot {r} fell: {reason}"),
                ));
            }
        }
        for (i, o) in self.scene.objects.iter().enumerate() {
            let Some(limit) = o.drop_below_m else {
                continue;
            };
            let e = Entity::Object(i);
            let z = self.position_of(e).map_or(f64::INFINITY, |p| p[2]);
            if z < limit && !self.is_held(e) && !self.task.dropped[i] {
                self.task.dropped[i] = true;
                self.events
                    .push(v1::event::Kind::Dropped(v1::ObjectDropped {
                        object: o.name.clone(),
                    }));
                if self.task.outcome.is_none() {
                    self.task.outcome = Some((
                        v1::EpisodeOutcome::Failure,
                        format!("{} was dropped", o.name),
                    ));
                }
            }
        }
        // Stages: each is reached at the first tick its condition holds (once the stages it
        // names in `after` are), independently of the others; a pass repeats while stages that
        // others wait for are reached, so a chain completes in one step.
        loop {
            let mut progressed = false;
            for (i, stage) in self.scene.stages.iter().enumerate() {
                if self.task.reached[i] {
                    continue;
                }
                let ready = stage.after.iter().all(|name| {
                    self.scene
                        .stages
                        .iter()
                        .position(|s| &s.name == name)
                        .is_some_and(|k| self.task.reached[k])
                });
                if !ready || !self.holds(stage) {
                    continue;
                }
                self.task.reached[i] = true;
                self.task.stage += 1;
                progressed = true;
                self.events.push(v1::event::Kind::Stage(v1::StageReached {
                    stage: i as u32 + 1,
                    name: stage.name.clone(),
                    role: stage.role.clone().unwrap_or_default(),
                }));
            }
            if !progressed {
                break;
            }
        }
        for (k, f) in self.scene.failures.iter().enumerate() {
            let FailureKind::ContactLost = f.kind;
            let after = self
                .scene
                .stages
                .iter()
                .position(|s| s.name == f.after_stage);
            if !after.is_some_and(|a| self.task.reached[a]) {
                continue;
            }
            let (Some(r), Some(t)) = (self.role_robot(Some(&f.role)), self.entity_named(&f.target))
            else {
                continue;
            };
            if self.hand_on(r, t) {
                self.task.missing_contact_secs[k] = 0.0;
            } else {
                self.task.missing_contact_secs[k] += dt_secs;
                if self.task.missing_contact_secs[k] > f.grace_secs && self.task.outcome.is_none() {
                    self.task.outcome = Some((
                        v1::EpisodeOutcome::Failure,
                        format!("{} lost sustained contact with {}", f.role, f.target),
                    ));
                }
            }
        }
        if self.task.outcome.is_some() {
            return;
        }
        if let Some(success) = &self.scene.success
            && self.task.stage as usize == self.scene.stages.len()
        {
            if self.holds(success) {
                self.task.success_held_secs += dt_secs;
                if self.task.success_held_secs + 1e-9 >= success.hold_secs {
                    self.task.outcome =
                        Some((v1::EpisodeOutcome::Success, "success condition held".into()));
                }
            } else {
                self.task.success_held_secs = 0.0;
            }
        }
        if self.task.outcome.is_none()
            && self.scene.success.is_some()
            && self.task.sim_secs + 1e-9 >= self.scene.scene.duration_secs
        {
            self.task.outcome = Some((v1::EpisodeOutcome::Failure, "timeout".into()));
        }
    }
}
