//! Retargeting: operator input (desktop keys/gamepad, or VR head + wrist poses and hand
//! closure) to the robot's 78-D whole-body command, through the Clarabel differential IK of
//! `mate-kinematics` (frame tasks for the head and both wrists, a posture task, joint position
//! and velocity limits as constraints).
//!
//! # Frames
//! WebXR reports poses in its `local-floor` reference space: x right, y up, −z forward, origin
//! where the headset started. The robot's base frame is x forward, y left, z up. The fixed
//! rotation between them is `base_from_xr` (`p_in_base = base_from_xr * p_in_xr`). XR motion is
//! retargeted *relatively*: at calibration (the first XR frame, or on request) the operator's
//! head and wrist poses are paired with the robot's default head and wrist poses, and from then
//! on every target is the robot's calibration pose moved by the operator's displacement since
//! calibration (translation scaled by `arm_scale`, rotation applied in the base frame).

use mate_kinematics::{
    BODY_JOINTS, HAND_JOINTS, IkConfig, IkError, IkSolver, IkTargets, ModelError, RobotModel,
};
use mate_proto::domain::BodyCommand;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};

/// A pose as the browser sends it: position (m) and quaternion `[x, y, z, w]` in the XR
/// reference space.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct XrPose {
    /// Position (m).
    pub p: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`.
    pub q: [f64; 4],
}

impl XrPose {
    /// `xr_from_device`, or `None` when a component is not finite or the quaternion is zero.
    fn isometry(&self) -> Option<Isometry3<f64>> {
        if !self.p.iter().chain(self.q.iter()).all(|v| v.is_finite()) {
            return None;
        }
        let [x, y, z, w] = self.q;
        let quat = nalgebra::Quaternion::new(w, x, y, z);
        // try_new refuses a (near-)zero quaternion instead of producing NaN.
        let rotation = UnitQuaternion::try_new(quat, 1e-9)?;
        Some(Isometry3::from_parts(
            Translation3::new(self.p[0], self.p[1], self.p[2]),
            rotation,
        ))
    }
}

/// One XR frame of operator input.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct XrFrame {
    /// Headset (viewer) pose.
    pub head: Option<XrPose>,
    /// Left wrist: controller grip pose or the tracked hand's wrist joint.
    pub left: Option<XrPose>,
    /// Right wrist.
    pub right: Option<XrPose>,
    /// Left hand closure in [0, 1] (trigger, or pinch from hand tracking).
    pub left_grip: f64,
    /// Right hand closure in [0, 1].
    pub right_grip: f64,
    /// Base velocity from the thumbsticks, `[forward, left, yaw left]` in [−1, 1].
    pub base: [f64; 3],
}

/// Desktop input: what the keys or the gamepad ask for, each axis in [−1, 1].
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct DesktopInput {
    /// Base velocity `[forward, left, yaw left]`.
    pub base: [f64; 3],
    /// Left wrist velocity in the base frame `[x, y, z]`.
    pub left_arm: [f64; 3],
    /// Right wrist velocity in the base frame `[x, y, z]`.
    pub right_arm: [f64; 3],
    /// Left hand closure in [0, 1].
    pub left_grip: f64,
    /// Right hand closure in [0, 1].
    pub right_grip: f64,
    /// Bring the wrists back to the default posture.
    pub recenter: bool,
}

/// Scales from normalised input to robot units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetargetConfig {
    /// Forward/backward speed at full input (m/s).
    pub max_vx_mps: f64,
    /// Sideways speed at full input (m/s).
    pub max_vy_mps: f64,
    /// Yaw rate at full input (rad/s).
    pub max_yaw_rate_radps: f64,
    /// Wrist target speed at full desktop input (m/s).
    pub wrist_speed_mps: f64,
    /// How far a desktop wrist target may move from its default (m, per axis).
    pub wrist_reach_m: f64,
    /// Operator-to-robot scale of XR hand displacements.
    pub arm_scale: f64,
    /// Commanded pelvis height (m); `None`: the robot file's standing height
    /// (`standing_base_height_m`, 0.778 m for the G1).
    pub base_height_m: Option<f64>,
}

impl Default for RetargetConfig {
    fn default() -> Self {
        Self {
            max_vx_mps: 0.6,
            max_vy_mps: 0.3,
            max_yaw_rate_radps: 0.8,
            wrist_speed_mps: 0.25,
            wrist_reach_m: 0.3,
            arm_scale: 1.0,
            base_height_m: None,
        }
    }
}

/// Why the retargeter could not be built.
#[derive(Debug, thiserror::Error)]
pub enum RetargetError {
    /// The robot description did not load.
    #[error("cannot load the robot model")]
    Model(#[from] ModelError),
    /// The IK solver refused its configuration.
    #[error("cannot build the IK solver")]
    Ik(#[from] IkError),
}

/// `base_from_xr`: XR (x right, y up, −z forward) to base (x forward, y left, z up).
fn base_from_xr() -> Rotation3<f64> {
    // Columns: where XR's x, y, z axes point in the base frame.
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, -1.0, //
        -1.0, 0.0, 0.0, //
        0.0, 1.0, 0.0,
    ))
}

/// An XR device pose re-expressed in base axes (`base_from_xr · xr_from_device · base_from_xr⁻¹`),
/// so that displacements and rotations read in the robot's axes.
fn in_base_axes(xr_from_device: &Isometry3<f64>) -> Isometry3<f64> {
    let m = UnitQuaternion::from_rotation_matrix(&base_from_xr());
    Isometry3::from_parts(
        Translation3::from(m * xr_from_device.translation.vector),
        m * xr_from_device.rotation * m.inverse(),
    )
}

#[derive(Debug, Clone, Copy)]
struct Calibration {
    operator: [Isometry3<f64>; 3],
}

/// What one retargeting step did, for the console's status.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RetargetReport {
    /// IK solve time (µs).
    pub solve_us: f64,
    /// Remaining left wrist position error (m).
    pub left_wrist_error_m: f64,
    /// Remaining right wrist position error (m).
    pub right_wrist_error_m: f64,
    /// The IK failed and the previous posture was held.
    pub ik_failed: bool,
}

/// Retargets operator input to whole-body commands, one differential IK step per tick.
#[derive(Debug, Clone)]
pub struct Retargeter {
    solver: IkSolver,
    config: RetargetConfig,
    period_secs: f64,
    q_body: [f64; BODY_JOINTS],
    default_targets: [Isometry3<f64>; 3],
    left_wrist: Isometry3<f64>,
    right_wrist: Isometry3<f64>,
    calibration: Option<Calibration>,
    hand_open: [f64; HAND_JOINTS],
    hand_closed: [f64; HAND_JOINTS],
    /// The pelvis height commanded (m): the config's, else the robot file's standing height.
    base_height_m: f64,
}

impl Retargeter {
    /// A retargeter for the built-in G1 at control period `period_secs`.
    pub fn new(config: RetargetConfig, period_secs: f64) -> Result<Self, RetargetError> {
        let model = RobotModel::builtin_g1()?;
        let solver = IkSolver::new(&model, IkConfig::default())?;
        let q_body = model.default_body();
        let hand_open = model.default_hands();
        let poses = model.forward(&q_body, &hand_open);
        let default_targets = [
            *poses.base_from_head(),
            *poses.base_from_left_wrist(),
            *poses.base_from_right_wrist(),
        ];
        // The robot file's closure synergy: each Dex3 joint closes towards its own
        // `closed_rad` (the fingers towards negative angles, the thumb's distal joint towards
        // positive ones, each by its own amount), as the pilots and the world's grasp read it.
        let hand_closed = model.closed_hands();
        let base_height_m = config
            .base_height_m
            .filter(|h| h.is_finite())
            .unwrap_or_else(|| model.standing_base_height_m());
        Ok(Self {
            base_height_m,
            solver,
            config,
            period_secs,
            q_body,
            default_targets,
            left_wrist: default_targets[1],
            right_wrist: default_targets[2],
            calibration: None,
            hand_open,
            hand_closed,
        })
    }

    /// The body posture of the last step (SDK order).
    pub fn q_body(&self) -> &[f64; BODY_JOINTS] {
        &self.q_body
    }

    /// The desktop wrist targets in the base frame (left, right).
    pub fn wrist_targets(&self) -> (Isometry3<f64>, Isometry3<f64>) {
        (self.left_wrist, self.right_wrist)
    }

    /// Forgets the XR calibration: the next XR frame becomes the new neutral pose.
    pub fn recalibrate(&mut self) {
        self.calibration = None;
    }

    /// One step from desktop input.
    pub fn desktop(&mut self, input: &DesktopInput) -> (BodyCommand, RetargetReport) {
        if input.recenter {
            self.left_wrist = self.default_targets[1];
            self.right_wrist = self.default_targets[2];
        }
        let step = self.config.wrist_speed_mps * self.period_secs;
        let reach = self.config.wrist_reach_m;
        for (target, rate, default) in [
            (
                &mut self.left_wrist,
                input.left_arm,
                self.default_targets[1],
            ),
            (
                &mut self.right_wrist,
                input.right_arm,
                self.default_targets[2],
            ),
        ] {
            for (axis, &r) in rate.iter().enumerate() {
                let v = clamp_unit(r);
                let home = default.translation.vector[axis];
                let moved = target.translation.vector[axis] + v * step;
                target.translation.vector[axis] = moved.clamp(home - reach, home + reach);
            }
        }
        let targets = IkTargets {
            base_from_head: None,
            base_from_left_wrist: Some(self.left_wrist),
            base_from_right_wrist: Some(self.right_wrist),
        };
        let grips = [input.left_grip, input.right_grip];
        self.step(&targets, input.base, grips)
    }

    /// One step from an XR frame; the first frame after (re)calibration sets the neutral pose.
    pub fn xr(&mut self, frame: &XrFrame) -> (BodyCommand, RetargetReport) {
        let poses = [frame.head, frame.left, frame.right].map(|p| {
            p.and_then(|p| p.isometry())
                .map(|xr_from_device| in_base_axes(&xr_from_device))
        });
        if self.calibration.is_none()
            && let [Some(h), Some(l), Some(r)] = poses
        {
            self.calibration = Some(Calibration {
                operator: [h, l, r],
            });
        }
        let mut targets = IkTargets::default();
        if let Some(cal) = self.calibration {
            let mapped: Vec<Option<Isometry3<f64>>> = (0..3)
                .map(|k| {
                    poses[k].map(|now| {
                        let then = cal.operator[k];
                        let robot = self.default_targets[k];
                        let displacement = (now.translation.vector - then.translation.vector)
                            * self.config.arm_scale;
                        let rotation = now.rotation * then.rotation.inverse();
                        Isometry3::from_parts(
                            Translation3::from(robot.translation.vector + displacement),
                            rotation * robot.rotation,
                        )
                    })
                })
                .collect();
            // The head rides on the torso: only its orientation is a real target.
            targets.base_from_head = mapped[0].map(|h| {
                Isometry3::from_parts(
                    Translation3::from(self.default_targets[0].translation.vector),
                    h.rotation,
                )
            });
            targets.base_from_left_wrist = mapped[1];
            targets.base_from_right_wrist = mapped[2];
        }
        if let Some(l) = targets.base_from_left_wrist {
            self.left_wrist = l;
        }
        if let Some(r) = targets.base_from_right_wrist {
            self.right_wrist = r;
        }
        self.step(&targets, frame.base, [frame.left_grip, frame.right_grip])
    }

    /// A step that only holds the posture (no input yet, or input gone stale): base stopped.
    pub fn hold(&mut self) -> (BodyCommand, RetargetReport) {
        let targets = IkTargets {
            base_from_head: None,
            base_from_left_wrist: Some(self.left_wrist),
            base_from_right_wrist: Some(self.right_wrist),
        };
        self.step(&targets, [0.0; 3], [0.0; 2])
    }

    fn step(
        &mut self,
        targets: &IkTargets,
        base: [f64; 3],
        grips: [f64; 2],
    ) -> (BodyCommand, RetargetReport) {
        let start = std::time::Instant::now();
        let mut report = RetargetReport::default();
        let mut qd = [0.0; BODY_JOINTS];
        match self.solver.solve(&self.q_body, targets, self.period_secs) {
            Ok(solution) => {
                self.q_body = solution.q_body;
                qd = solution.qd_body_rad_per_sec;
                report.left_wrist_error_m = solution.left_wrist_error.map_or(0.0, |e| e.position_m);
                report.right_wrist_error_m =
                    solution.right_wrist_error.map_or(0.0, |e| e.position_m);
            }
            Err(err) => {
                tracing::debug!(error = %err, "IK step failed, holding the posture");
                report.ik_failed = true;
            }
        }
        report.solve_us = start.elapsed().as_secs_f64() * 1e6;
        let cfg = &self.config;
        let mut cmd = BodyCommand {
            base_vx_mps: clamp_unit(base[0]) * cfg.max_vx_mps,
            base_vy_mps: clamp_unit(base[1]) * cfg.max_vy_mps,
            base_yaw_rate_radps: clamp_unit(base[2]) * cfg.max_yaw_rate_radps,
            base_height_m: self.base_height_m,
            body_target_rad: self.q_body,
            body_velocity_radps: qd,
            ..BodyCommand::default()
        };
        let per_hand = HAND_JOINTS / 2;
        for (hand, grip) in grips.iter().enumerate() {
            let g = if grip.is_finite() {
                grip.clamp(0.0, 1.0)
            } else {
                0.0
            };
            for j in hand * per_hand..(hand + 1) * per_hand {
                cmd.hand_target_rad[j] =
                    self.hand_open[j] + g * (self.hand_closed[j] - self.hand_open[j]);
            }
        }
        (cmd, report)
    }
}

/// `v` clamped to [−1, 1]; NaN becomes 0.
fn clamp_unit(v: f64) -> f64 {
    if v.is_finite() {
        v.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(p: [f64; 3]) -> XrPose {
        XrPose {
            p,
            q: [0.0, 0.0, 0.0, 1.0],
        }
    }

    #[test]
    fn keys_drive_the_base_and_move_the_wrist_through_the_ik() {
        let mut rt = Retargeter::new(RetargetConfig::default(), mate_proto::DEFAULT_PERIOD_SECS)
            .expect("retargeter");
        let start = *rt.q_body();
        let (_, right_before) = rt.wrist_targets();
        let input = DesktopInput {
            base: [1.0, 0.0, -0.5],
            right_arm: [1.0, 0.0, 0.0],
            right_grip: 1.0,
            ..DesktopInput::default()
        };
        let mut last = None;
        for _ in 0..25 {
            last = Some(rt.desktop(&input));
        }
        let (cmd, report) = last.expect("steps");
        assert!((cmd.base_vx_mps - 0.6).abs() < 1e-12);
        assert!((cmd.base_yaw_rate_radps + 0.4).abs() < 1e-12);
        // The pelvis stands at the robot file's height, not a literal.
        let standing = RobotModel::builtin_g1()
            .expect("g1")
            .standing_base_height_m();
        assert_eq!(cmd.base_height_m, standing);
        assert!((standing - 0.778).abs() < 1e-9);
        assert!(!report.ik_failed);
        // Half a second at 0.25 m/s: the right wrist target moved 12.5 cm forward.
        let (_, right) = rt.wrist_targets();
        assert!((right.translation.x - right_before.translation.x - 0.125).abs() < 1e-9);
        let right_arm = 22..29;
        assert!(
            right_arm
                .clone()
                .any(|i| (rt.q_body()[i] - start[i]).abs() > 0.05),
            "the right arm must move"
        );
        // The left wrist had no input: it stays put (its arm only compensates the shared waist).
        assert!(
            report.left_wrist_error_m < 0.01,
            "left wrist held: {report:?}"
        );
        assert!(report.right_wrist_error_m < 0.05, "IK tracks: {report:?}");
        // The right hand is closed, the left open.
        assert_ne!(cmd.hand_target_rad[7..], rt.hand_open[7..]);
        assert_eq!(cmd.hand_target_rad[..7], rt.hand_open[..7]);
    }

    #[test]
    fn hand_closure_follows_the_robot_files_per_joint_synergy() {
        let model = RobotModel::builtin_g1().expect("g1");
        let (open, closed) = (model.default_hands(), model.closed_hands());
        let mut rt = Retargeter::new(RetargetConfig::default(), mate_proto::DEFAULT_PERIOD_SECS)
            .expect("retargeter");
        let (cmd, _) = rt.desktop(&DesktopInput {
            left_grip: 0.5,
            right_grip: 1.0,
            ..DesktopInput::default()
        });
        for j in 0..HAND_JOINTS {
            let expected = if j < HAND_JOINTS / 2 {
                open[j] + 0.5 * (closed[j] - open[j])
            } else {
                closed[j]
            };
            assert!(
                (cmd.hand_target_rad[j] - expected).abs() < 1e-12,
                "joint {j}: {} vs {expected}",
                cmd.hand_target_rad[j]
            );
        }
        // A synergy, not one value for all: the fully closed joints differ from one another
        // (the thumb's distal joint closes the other way from the fingers).
        let right = &cmd.hand_target_rad[HAND_JOINTS / 2..];
        assert!(right.iter().any(|&q| q > 0.1) && right.iter().any(|&q| q < -0.1));
        let distinct: std::collections::BTreeSet<i64> =
            right.iter().map(|q| (q * 1e6).round() as i64).collect();
        assert!(distinct.len() >= 4, "{right:?}");
    }

    #[test]
    fn xr_displacement_moves_the_robot_wrist_the_same_way_in_base_axes() {
        let mut rt = Retargeter::new(RetargetConfig::default(), mate_proto::DEFAULT_PERIOD_SECS)
            .expect("retargeter");
        let (left0, _) = rt.wrist_targets();
        let neutral = XrFrame {
            head: Some(pose([0.0, 1.6, 0.0])),
            left: Some(pose([-0.2, 1.2, -0.3])),
            right: Some(pose([0.2, 1.2, -0.3])),
            ..XrFrame::default()
        };
        rt.xr(&neutral);
        // The operator's left hand goes 10 cm forward (−z in XR) and 5 cm up (+y in XR).
        let reach = XrFrame {
            left: Some(pose([-0.2, 1.25, -0.4])),
            ..neutral.clone()
        };
        let mut report = RetargetReport::default();
        for _ in 0..50 {
            report = rt.xr(&reach).1;
        }
        let (left, _) = rt.wrist_targets();
        let d = left.translation.vector - left0.translation.vector;
        assert!((d.x - 0.1).abs() < 1e-9 && (d.z - 0.05).abs() < 1e-9 && d.y.abs() < 1e-9);
        assert!(report.left_wrist_error_m < 0.03, "IK tracks: {report:?}");
    }

    #[test]
    fn non_finite_xr_input_is_ignored_not_propagated() {
        let mut rt = Retargeter::new(RetargetConfig::default(), mate_proto::DEFAULT_PERIOD_SECS)
            .expect("retargeter");
        let bad = XrFrame {
            head: Some(XrPose {
                p: [f64::NAN, 0.0, 0.0],
                q: [0.0, 0.0, 0.0, 1.0],
            }),
            left: Some(XrPose {
                p: [0.0; 3],
                q: [0.0; 4],
            }),
            right: Some(pose([0.0, 1.0, 0.0])),
            left_grip: f64::NAN,
            base: [f64::INFINITY, f64::NAN, 0.0],
            ..XrFrame::default()
        };
        let (cmd, _) = rt.xr(&bad);
        let v = mate_proto::layout::action78(&cmd);
        assert!(v.iter().all(|x| x.is_finite()));
        assert_eq!(cmd.base_vx_mps, 0.0);
        assert_eq!(cmd.base_vy_mps, 0.0);
    }
}
