//! Forward kinematics and geometric Jacobians, everything expressed in the base (pelvis) frame.

use nalgebra::{Isometry3, SMatrix, Translation3, UnitQuaternion, Vector3};

use crate::layout::{BODY_JOINTS, HAND_JOINTS};
use crate::model::{FrameId, JointSlot, RobotModel};

/// Geometric Jacobian of a frame w.r.t. the 29 body joints, in the base frame: rows 0..3 map
/// joint velocities (rad/s) to the frame origin's linear velocity (m/s), rows 3..6 to its angular
/// velocity (rad/s). Columns follow the SDK body order; joints that do not move the frame give
/// zero columns.
pub type BodyJacobian = SMatrix<f64, 6, BODY_JOINTS>;

/// Poses of every link and frame for one configuration, as `base_from_link` isometries
/// (`p_in_base = base_from_link * p_in_link`).
#[derive(Debug, Clone)]
pub struct LinkPoses<'m> {
    model: &'m RobotModel,
    base_from_link: Vec<Isometry3<f64>>,
    base_from_frame: Vec<Isometry3<f64>>,
    /// Rotation axis of each joint (model joint order) in the base frame.
    axis_in_base: Vec<Vector3<f64>>,
}

impl RobotModel {
    /// Forward kinematics: the pose of every link and frame in the base frame.
    ///
    /// Non-finite joint positions propagate into the poses; [`crate::IkSolver`] checks its
    /// inputs before calling this.
    pub fn forward(
        &self,
        q_body: &[f64; BODY_JOINTS],
        q_hands: &[f64; HAND_JOINTS],
    ) -> LinkPoses<'_> {
        let mut base_from_link = vec![Isometry3::identity(); self.links.len()];
        let mut axis_in_base = vec![Vector3::zeros(); self.joints.len()];
        for (j, joint) in self.joints.iter().enumerate() {
            let q = match joint.slot {
                JointSlot::Body(i) => q_body[i],
                JointSlot::Hand(i) => q_hands[i],
            };
            let joint_from_child = Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&joint.axis, q),
            );
            let base_from_child =
                base_from_link[joint.parent_link] * joint.parent_from_joint * joint_from_child;
            // The axis is fixed by the joint's own rotation, so the child's rotation maps it.
            axis_in_base[j] = base_from_child.rotation * joint.axis.into_inner();
            base_from_link[joint.child_link] = base_from_child;
        }
        let base_from_frame = self
            .frames
            .iter()
            .map(|f| base_from_link[f.link] * f.link_from_frame)
            .collect();
        LinkPoses {
            model: self,
            base_from_link,
            base_from_frame,
            axis_in_base,
        }
    }
}

impl LinkPoses<'_> {
    /// Pose of a link or frame in the base frame.
    pub fn base_from(&self, id: FrameId) -> &Isometry3<f64> {
        match id {
            FrameId::Link(l) => &self.base_from_link[l],
            FrameId::Frame(f) => &self.base_from_frame[f],
        }
    }

    /// Pose of a link or frame by name, or `None` when the model has no such name.
    pub fn base_from_name(&self, name: &str) -> Option<&Isometry3<f64>> {
        self.model.frame_id(name).map(|id| self.base_from(id))
    }

    /// `base_from_link` of every link, in [`RobotModel::links`] order.
    pub fn base_from_links(&self) -> &[Isometry3<f64>] {
        &self.base_from_link
    }

    /// `base_from_frame` of every frame, in [`RobotModel::frames`] order.
    pub fn base_from_frames(&self) -> &[Isometry3<f64>] {
        &self.base_from_frame
    }

    /// Pose of the `head` task frame.
    pub fn base_from_head(&self) -> &Isometry3<f64> {
        self.base_from(self.model.task_frames.head)
    }
    /// Pose of the `left_wrist` task frame.
    pub fn base_from_left_wrist(&self) -> &Isometry3<f64> {
        self.base_from(self.model.task_frames.left_wrist)
    }
    /// Pose of the `right_wrist` task frame.
    pub fn base_from_right_wrist(&self) -> &Isometry3<f64> {
        self.base_from(self.model.task_frames.right_wrist)
    }
    /// Pose of the `left_palm` frame (z out of the palm, x along the fingers).
    pub fn base_from_left_palm(&self) -> &Isometry3<f64> {
        self.base_from(self.model.task_frames.left_palm)
    }
    /// Pose of the `right_palm` frame.
    pub fn base_from_right_palm(&self) -> &Isometry3<f64> {
        self.base_from(self.model.task_frames.right_palm)
    }
    /// Pose of the `head_camera` frame (x optical axis, y left, z up).
    pub fn base_from_head_camera(&self) -> &Isometry3<f64> {
        self.base_from(self.model.task_frames.head_camera)
    }

    /// Geometric Jacobian of a link or frame origin w.r.t. the body joints (see
    /// [`BodyJacobian`]). Hand joints never appear: no task frame is on a finger.
    pub fn jacobian(&self, id: FrameId) -> BodyJacobian {
        let mut jac = BodyJacobian::zeros();
        let p_frame = self.base_from(id).translation.vector;
        let moved_by = self.model.body_ancestors[self.model.link_of(id)];
        for i in 0..BODY_JOINTS {
            if moved_by & (1 << i) == 0 {
                continue;
            }
            let j = self.model.body_joint[i];
            let axis = self.axis_in_base[j];
            let p_joint = self.base_from_link[self.model.joints[j].child_link]
                .translation
                .vector;
            let linear = axis.cross(&(p_frame - p_joint));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
        }
        jac
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests fail loudly by design.
mod tests {
    use super::*;
    use crate::layout::{LEFT_ARM, RIGHT_ARM, WAIST};

    fn model() -> RobotModel {
        RobotModel::builtin_g1().unwrap()
    }

    #[test]
    fn default_posture_has_plausible_heights() {
        let m = model();
        let poses = m.forward(&m.default_body(), &m.default_hands());
        let ground = -m.standing_base_height_m();
        for sole in ["left_sole", "right_sole"] {
            let z = poses.base_from_name(sole).unwrap().translation.z;
            assert!(
                (z - ground).abs() < 0.005,
                "{sole} at {z} m, ground at {ground} m"
            );
        }
        let head_above_ground = poses.base_from_head().translation.z - ground;
        assert!(
            (1.2..=1.3).contains(&head_above_ground),
            "head at {head_above_ground} m"
        );
        let cam_above_ground = poses.base_from_head_camera().translation.z - ground;
        assert!((1.2..=1.32).contains(&cam_above_ground));
        // The top of the head sphere: the published height is about 1.32 m.
        let torso = m.frame_id("torso_link").unwrap();
        let top = poses.base_from(torso).translation.z + 0.395 + 0.075 - ground;
        assert!((1.27..=1.35).contains(&top), "top of head at {top} m");
        // Wrists hang in front of the torso at about waist height.
        let lw = poses.base_from_left_wrist().translation;
        assert!(
            lw.x > 0.05 && lw.z > -0.2 && lw.z < 0.3,
            "left wrist at {lw:?}"
        );
    }

    #[test]
    fn default_posture_is_left_right_symmetric() {
        let m = model();
        let poses = m.forward(&m.default_body(), &m.default_hands());
        for (link, pose) in m.links().iter().zip(poses.base_from_links()) {
            let Some(mirror_name) = mirror(&link.name) else {
                continue;
            };
            let other = poses.base_from_name(&mirror_name).unwrap();
            let (a, b) = (pose.translation.vector, other.translation.vector);
            assert!((a.x - b.x).abs() < 1e-9, "{} x", link.name);
            assert!((a.y + b.y).abs() < 1e-9, "{} y", link.name);
            assert!((a.z - b.z).abs() < 1e-9, "{} z", link.name);
        }
        for f in m.frames() {
            if let Some(mirror_name) = mirror(&f.name) {
                let a = poses.base_from_name(&f.name).unwrap().translation.vector;
                let b = poses
                    .base_from_name(&mirror_name)
                    .unwrap()
                    .translation
                    .vector;
                assert!(
                    (a - Vector3::new(b.x, -b.y, b.z)).norm() < 1e-9,
                    "{}",
                    f.name
                );
            }
        }
    }

    fn mirror(name: &str) -> Option<String> {
        if let Some(rest) = name.strip_prefix("left_") {
            Some(format!("right_{rest}"))
        } else {
            name.strip_prefix("right_")
                .map(|rest| format!("left_{rest}"))
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = model();
        let mut q = m.default_body();
        // A generic posture away from symmetric zeros.
        for (i, v) in q.iter_mut().enumerate() {
            *v += 0.1 * ((i as f64) * 0.7).sin();
        }
        let hands = m.default_hands();
        let eps = 1e-6;
        for name in [
            "head",
            "left_wrist",
            "right_palm",
            "left_sole",
            "head_camera",
        ] {
            let id = m.frame_id(name).unwrap();
            let poses = m.forward(&q, &hands);
            let jac = poses.jacobian(id);
            let x0 = *poses.base_from(id);
            for i in 0..BODY_JOINTS {
                let mut qp = q;
                qp[i] += eps;
                let x1 = *m.forward(&qp, &hands).base_from(id);
                let dp = (x1.translation.vector - x0.translation.vector) / eps;
                let dr = (x1.rotation * x0.rotation.inverse()).scaled_axis() / eps;
                let col = jac.column(i);
                let lin_err = (dp - col.fixed_rows::<3>(0)).norm();
                let ang_err = (dr - col.fixed_rows::<3>(3)).norm();
                assert!(lin_err < 1e-5, "{name} joint {i} linear error {lin_err}");
                assert!(ang_err < 1e-5, "{name} joint {i} angular error {ang_err}");
            }
        }
    }

    #[test]
    fn task_frames_depend_on_the_right_groups() {
        let m = model();
        let poses = m.forward(&m.default_body(), &m.default_hands());
        let nonzero = |id: FrameId| -> Vec<usize> {
            let jac = poses.jacobian(id);
            (0..BODY_JOINTS)
                .filter(|&i| jac.column(i).norm() > 0.0)
                .collect()
        };
        let t = m.task_frames();
        assert_eq!(nonzero(t.head), WAIST.collect::<Vec<_>>());
        let left: Vec<usize> = WAIST.chain(LEFT_ARM).collect();
        assert_eq!(nonzero(t.left_wrist), left);
        let right: Vec<usize> = WAIST.chain(RIGHT_ARM).collect();
        assert_eq!(nonzero(t.right_palm), right);
    }
}
