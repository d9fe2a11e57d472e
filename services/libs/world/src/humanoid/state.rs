//! Command clamping and the robot and world states the authority publishes.

use super::{ArticulatedWorld, robot::Robot};
use crate::clamp::CommandLimits;
use mate_kinematics::RobotModel;
use mate_proto::domain::{BodyCommand, pose, vec3};
use mate_proto::v1;
use mate_scene::ArticulationKind;
use rapier3d::prelude::*;

/// The command clamped to the robot's limits (joint limits and velocity limits from the model),
/// and how many values were clamped.
pub(crate) fn clamp_command(model: &RobotModel, command: &BodyCommand) -> (BodyCommand, usize) {
    let limits = CommandLimits {
        clamp_axes_first: true,
        body_target_rad: std::array::from_fn(|i| {
            model.body_joint(i).map(|j| (j.lower_rad, j.upper_rad))
        }),
        body_velocity_radps: std::array::from_fn(|i| {
            model.body_joint(i).map(|j| j.velocity_rad_per_sec)
        }),
        hand_target_rad: std::array::from_fn(|i| {
            model.hand_joint(i).map(|j| (j.lower_rad, j.upper_rad))
        }),
    };
    crate::clamp::clamp_command(command, &limits)
}

/// `v`, or 0 where it is not finite (published states never carry NaN or infinities).
fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

fn finite_or_zero(v: f32) -> f64 {
    if v.is_finite() { f64::from(v) } else { 0.0 }
}

fn body_state(
    physics: &PhysicsWorld,
    name: String,
    kind: v1::BodyKind,
    robot_index: Option<u32>,
    handle: RigidBodyHandle,
) -> v1::BodyState {
    let Some(body) = physics.bodies.get(handle) else {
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
            [t.x, t.y, t.z].map(finite_or_zero),
            [r.x, r.y, r.z, r.w].map(finite_or_zero),
        )),
        linear_velocity_mps: Some(vec3(
            finite_or_zero(v.x),
            finite_or_zero(v.y),
            finite_or_zero(v.z),
        )),
        angular_velocity_radps: Some(vec3(
            finite_or_zero(w.x),
            finite_or_zero(w.y),
            finite_or_zero(w.z),
        )),
    }
}

impl ArticulatedWorld {
    pub(crate) fn robot_state_of(&self, r: usize, slot: &Robot) -> v1::RobotState {
        let base = body_state(
            &self.physics,
            String::new(),
            v1::BodyKind::RobotLink,
            Some(r as u32),
            slot.base,
        );
        v1::RobotState {
            robot_index: r as u32,
            world_from_base: base.world_from_body,
            base_linear_velocity_mps: base.linear_velocity_mps,
            base_angular_velocity_radps: base.angular_velocity_radps,
            body_joint_position_rad: slot.q_body.iter().map(|v| finite(*v)).collect(),
            body_joint_velocity_radps: slot.qd_body.iter().map(|v| finite(*v)).collect(),
            hand_joint_position_rad: slot.q_hands.iter().map(|v| finite(*v)).collect(),
            projected_gravity: Some(self.projected_gravity(slot)),
            applied_command: Some(v1::WholeBodyCommand::from(&slot.command)),
            ..Default::default()
        }
    }

    /// Gravity's direction in the base frame (the IMU's projected gravity), unit length.
    fn projected_gravity(&self, slot: &Robot) -> v1::Vec3 {
        let g = self
            .physics
            .bodies
            .get(slot.base)
            .map_or(Vector::new(0.0, 0.0, -1.0), |b| {
                b.rotation().inverse() * Vector::new(0.0, 0.0, -1.0)
            });
        vec3(
            finite_or_zero(g.x),
            finite_or_zero(g.y),
            finite_or_zero(g.z),
        )
    }

    pub(crate) fn build_world_state(&self) -> v1::WorldState {
        let mut bodies = Vec::new();
        let torso = self
            .model
            .link_index("torso_link")
            .unwrap_or(self.model.base_link());
        for (r, slot) in self.robots.iter().enumerate() {
            let link_name = |l: usize| format!("robot{r}/{}", self.model.links()[l].name);
            let ri = Some(r as u32);
            let kind = v1::BodyKind::RobotLink;
            bodies.push(body_state(
                &self.physics,
                link_name(self.model.base_link()),
                kind,
                ri,
                slot.base,
            ));
            bodies.push(body_state(
                &self.physics,
                link_name(torso),
                kind,
                ri,
                slot.mounts[0],
            ));
            for arm in &slot.arms {
                for j in &arm.joints {
                    bodies.push(body_state(
                        &self.physics,
                        link_name(j.link),
                        kind,
                        ri,
                        j.body,
                    ));
                }
            }
        }
        for (i, h) in self.objects.iter().enumerate() {
            bodies.push(body_state(
                &self.physics,
                self.scene.objects[i].name.clone(),
                v1::BodyKind::Object,
                None,
                *h,
            ));
        }
        let mut articulations = Vec::new();
        for (i, a) in self.artics.iter().enumerate() {
            let spec = &self.scene.articulations[i];
            bodies.push(body_state(
                &self.physics,
                spec.name.clone(),
                v1::BodyKind::Articulated,
                None,
                a.body,
            ));
            match spec.kind {
                ArticulationKind::Revolute => articulations.push(v1::ArticulationState {
                    name: spec.name.clone(),
                    position: a.coords[0],
                    velocity: a.velocity[0],
                }),
                ArticulationKind::Planar => {
                    for (k, axis) in ["x", "y", "yaw"].iter().enumerate() {
                        articulations.push(v1::ArticulationState {
                            name: format!("{}/{axis}", spec.name),
                            position: a.coords[k],
                            velocity: a.velocity[k],
                        });
                    }
                }
            }
        }
        let contacts = self
            .contacts
            .iter()
            .map(|(&(a, b), touch)| {
                crate::props::contact_message(self.ordered_names(a, b), touch, self.last_dt_secs)
            })
            .collect();
        let mut grasps = Vec::new();
        for (r, slot) in self.robots.iter().enumerate() {
            for (side, g) in slot.grasps.iter().enumerate() {
                if let Some(hold) = g {
                    grasps.push(v1::Grasp {
                        robot_index: r as u32,
                        hand: hand_name(side).to_owned(),
                        body: self.entity_name(hold.held),
                    });
                }
            }
        }
        v1::WorldState {
            bodies,
            articulations,
            contacts,
            stage: self.task.stage,
            grasps,
            ..Default::default()
        }
    }
}

/// "left" or "right".
pub(crate) fn hand_name(side: usize) -> &'static str {
    if side == 0 { "left" } else { "right" }
}
