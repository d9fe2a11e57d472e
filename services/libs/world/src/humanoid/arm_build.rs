//! Building one arm of a robot: the 9-DoF multibody (7 arm joints, the coupled finger joint,
//! the thumb joint) on its mount, its bodies and colliders, and the revolute joints' motors.

use super::convert::iso_to_pose;
use super::robot::{
    ARM_START, Arm, ArmJoint, MAX_ARM_SETPOINT_RATE_RADPS, Part, collider_for, mass_props,
};
use mate_kinematics::RobotModel;
use nalgebra::Isometry3;
use rapier3d::prelude::*;
pub(super) fn build_arm(
    physics: &mut PhysicsWorld,
    model: &RobotModel,
    r: usize,
    side: usize,
    mount: RigidBodyHandle,
    torso: usize,
    world_from_torso: &Isometry3<f64>,
) -> Arm {
    // Bodies are created where the multibody puts them at q = 0: created at the origin they
    // would sit inside the floor for the first narrow phase and be blown apart.
    let mut world_from_parent = *world_from_torso;
    let mut joints = Vec::new();
    let mut parent = mount;
    let mut parent_link = torso;
    let prefix = if side == 0 { "left" } else { "right" };
    let mut hand_links = Vec::new();
    // The 7 arm joints, in chain order.
    for k in 0..7 {
        let Some(j) = model.body_joint(ARM_START[side] + k) else {
            continue;
        };
        debug_assert_eq!(j.parent_link, parent_link);
        let world_from_child = world_from_parent * j.parent_from_joint;
        let body = arm_body(
            physics,
            model,
            r,
            &world_from_child,
            &[(j.child_link, Isometry3::identity())],
        );
        let handle = insert_revolute(physics, parent, body, j, &j.parent_from_joint);
        if let Some(handle) = handle {
            joints.push(ArmJoint::new(j, handle, body, 1.0, 1.0));
        }
        parent = body;
        parent_link = j.child_link;
        world_from_parent = world_from_child;
    }
    let palm = parent;
    hand_links.push(parent_link);
    let hand = |name: &str| {
        model
            .joints()
            .iter()
            .find(|j| j.name == format!("{prefix}_hand_{name}_joint"))
    };
    let (Some(t0), Some(t1), Some(t2), Some(m0), Some(m1), Some(i0), Some(i1)) = (
        hand("thumb_0"),
        hand("thumb_1"),
        hand("thumb_2"),
        hand("middle_0"),
        hand("middle_1"),
        hand("index_0"),
        hand("index_1"),
    ) else {
        return Arm {
            joints,
            palm,
            hand_links,
            close_sign: 1.0,
            close_range_rad: 1.0,
        };
    };
    for j in [t0, t1, t2, m0, m1, i0, i1] {
        hand_links.push(j.child_link);
    }
    // Fingers: one body in the index joint frame moved onto the shared axis (x, y of the index
    // origin; the middle origin differs only along the axis, z).
    let mut axis_frame = i0.parent_from_joint;
    axis_frame.translation.vector.z = 0.0;
    let palm_to_axis_inv = axis_frame.inverse();
    let links_f = [
        (i0.child_link, palm_to_axis_inv * i0.parent_from_joint),
        (m0.child_link, palm_to_axis_inv * m0.parent_from_joint),
        (
            i1.child_link,
            palm_to_axis_inv * i0.parent_from_joint * i1.parent_from_joint,
        ),
        (
            m1.child_link,
            palm_to_axis_inv * m0.parent_from_joint * m1.parent_from_joint,
        ),
    ];
    let fingers = arm_body(
        physics,
        model,
        r,
        &(world_from_parent * axis_frame),
        &links_f,
    );
    if let Some(h) = insert_revolute(physics, palm, fingers, i0, &axis_frame) {
        joints.push(ArmJoint::new(i0, h, fingers, 4.0, 2.0));
    }
    // Thumb: thumb_1's frame with thumb_0 at 0; thumb_2 rigid on it.
    let thumb_frame = t0.parent_from_joint * t1.parent_from_joint;
    let links_t = [
        (t1.child_link, Isometry3::identity()),
        (t2.child_link, t2.parent_from_joint),
    ];
    let thumb = arm_body(
        physics,
        model,
        r,
        &(world_from_parent * t0.parent_from_joint * t1.parent_from_joint),
        &links_t,
    );
    if let Some(h) = insert_revolute(physics, palm, thumb, t1, &thumb_frame) {
        joints.push(ArmJoint::new(t1, h, thumb, 4.0, 2.0));
    }
    let (close_sign, close_range_rad) = if i0.lower_rad.abs() > i0.upper_rad.abs() {
        (-1.0, i0.lower_rad.abs())
    } else {
        (1.0, i0.upper_rad.abs())
    };
    Arm {
        joints,
        palm,
        hand_links,
        close_sign,
        close_range_rad: close_range_rad.max(1e-3),
    }
}

/// A dynamic arm body carrying the colliders and mass of `links` (each at `body_from_link`).
fn arm_body(
    physics: &mut PhysicsWorld,
    model: &RobotModel,
    r: usize,
    world_from_body: &Isometry3<f64>,
    links: &[(usize, Isometry3<f64>)],
) -> RigidBodyHandle {
    let props = mass_props(model, links);
    let body = physics.insert_body(
        RigidBodyBuilder::dynamic()
            .pose(iso_to_pose(world_from_body))
            .additional_mass_properties(props)
            .can_sleep(false),
    );
    for (link, body_from_link) in links {
        for (k, c) in model.links()[*link].collisions.iter().enumerate() {
            let builder = collider_for(
                model,
                *link,
                k,
                &(body_from_link * c.link_from_shape),
                r,
                Part::Arm,
            );
            physics
                .colliders
                .insert_with_parent(builder, body, &mut physics.bodies);
        }
    }
    body
}

/// The setpoint slew rate of an arm motor (rad/s): the file's velocity limit, at most
/// [`MAX_ARM_SETPOINT_RATE_RADPS`].
pub(super) fn rate_limit(joint: &mate_kinematics::Joint) -> f32 {
    joint.velocity_rad_per_sec.min(MAX_ARM_SETPOINT_RATE_RADPS) as f32
}

fn insert_revolute(
    physics: &mut PhysicsWorld,
    parent: RigidBodyHandle,
    child: RigidBodyHandle,
    joint: &mate_kinematics::Joint,
    parent_from_joint: &Isometry3<f64>,
) -> Option<MultibodyJointHandle> {
    let a = parent_from_joint.rotation * joint.axis.into_inner();
    let t = parent_from_joint.translation.vector;
    let built = RevoluteJointBuilder::new(Vector::new(a.x as f32, a.y as f32, a.z as f32))
        .local_anchor1(Vector::new(t.x as f32, t.y as f32, t.z as f32))
        .local_anchor2(Vector::ZERO)
        .limits([joint.lower_rad as f32, joint.upper_rad as f32])
        .motor_model(MotorModel::ForceBased)
        .motor_position(
            joint.default_rad as f32,
            joint.kp_n_m_per_rad as f32,
            joint.kd_n_m_s_per_rad as f32,
        )
        .motor_max_force(joint.effort_n_m as f32)
        .contacts_enabled(false)
        .build();
    physics.insert_multibody_joint(parent, child, built)
}
