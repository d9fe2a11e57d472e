//! The whole-body controller of a scripted operator: base motion by proportional control on
//! the robot's measured pose, arm motion by the Clarabel differential IK of `mate-kinematics`
//! (the same solver the gateways retarget VR poses with), hands open or closed.
//!
//! Arm goals are palm poses; the wrist target handed to the IK is smoothed towards the goal at
//! a bounded Cartesian speed, as an operator's hand moves, and the IK integrates the commanded
//! joint positions from its own previous output (mink style), not from the measured joints, so
//! the command is smooth whatever the arm's tracking error.

use crate::obs::View;
use mate_kinematics::{
    BODY_JOINTS, FrameTaskWeights, HAND_JOINTS, IkConfig, IkSolver, IkTargets, JointSlot,
    RobotModel,
};
use mate_proto::domain::BodyCommand;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::PI;
use std::sync::Arc;

/// Control period (s): the default tick, which every scripted episode runs at.
pub(crate) const DT_SECS: f64 = mate_proto::DEFAULT_PERIOD_SECS;
/// Largest Cartesian speed of a smoothed wrist target (m/s) and its rotation speed (rad/s).
const WRIST_SPEED_MPS: f64 = 0.35;
const WRIST_ROT_SPEED_RADPS: f64 = 1.5;
/// Base position gain (1/s), yaw gain (1/s).
const BASE_GAIN_PER_SEC: f64 = 1.5;
const YAW_GAIN_PER_SEC: f64 = 2.0;
const MAX_YAW_RATE_RADPS: f64 = 0.8;

/// Where an arm should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum ArmGoal {
    /// The default (standing) posture.
    Rest,
    /// Palm at a world position, palm orientation given in the base frame.
    World {
        palm_m: Vector3<f64>,
        base_rot: UnitQuaternion<f64>,
    },
    /// Palm pose in the base frame.
    Base(Isometry3<f64>),
}

/// Where the base should go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum BaseGoal {
    /// Stand still.
    Stop,
    /// A world pose (x, y, yaw) approached at most at `speed_mps`.
    Pose {
        x_m: f64,
        y_m: f64,
        yaw_rad: f64,
        speed_mps: f64,
    },
    /// A velocity in the world frame plus a yaw rate, with a pose correction towards
    /// (x, y, yaw): used to move rigidly with an articulation.
    Track {
        x_m: f64,
        y_m: f64,
        yaw_rad: f64,
        vx_mps: f64,
        vy_mps: f64,
        yaw_rate_radps: f64,
    },
}

/// The controller state.
pub(crate) struct Body {
    model: Arc<RobotModel>,
    ik: IkSolver,
    q: Option<[f64; BODY_JOINTS]>,
    palm_from_wrist: [Isometry3<f64>; 2],
    rest_palm: [Isometry3<f64>; 2],
    rest_head: Isometry3<f64>,
    smoothed_palm: [Option<Isometry3<f64>>; 2],
    pub arm: [ArmGoal; 2],
    pub closed: [bool; 2],
    pub base: BaseGoal,
    open_hands: [f64; HAND_JOINTS],
    closed_hands: [f64; HAND_JOINTS],
    /// Base height (m).
    pub height_m: f64,
}

impl Body {
    pub fn new(model: Arc<RobotModel>) -> Result<Self, mate_kinematics::IkError> {
        let config = IkConfig {
            head: FrameTaskWeights {
                position: 1.0,
                orientation: 10.0,
            },
            left_wrist: FrameTaskWeights {
                position: 1.0,
                orientation: 2.0,
            },
            right_wrist: FrameTaskWeights {
                position: 1.0,
                orientation: 2.0,
            },
            ..IkConfig::default()
        };
        let ik = IkSolver::new(&model, config)?;
        let poses = model.forward(&model.default_body(), &model.default_hands());
        let palm_from_wrist = [
            poses.base_from_left_palm().inverse() * poses.base_from_left_wrist(),
            poses.base_from_right_palm().inverse() * poses.base_from_right_wrist(),
        ];
        let rest_palm = [*poses.base_from_left_palm(), *poses.base_from_right_palm()];
        let rest_head = *poses.base_from_head();
        let open_hands = model.default_hands();
        let mut closed_hands = open_hands;
        for j in model.joints() {
            if let JointSlot::Hand(i) = j.slot {
                // Fingers close towards their larger limit (as the world's hand model does).
                closed_hands[i] = if j.lower_rad.abs() > j.upper_rad.abs() {
                    j.lower_rad
                } else {
                    j.upper_rad
                };
            }
        }
        Ok(Self {
            height_m: model.standing_base_height_m(),
            model,
            ik,
            q: None,
            palm_from_wrist,
            rest_palm,
            rest_head,
            smoothed_palm: [None, None],
            arm: [ArmGoal::Rest, ArmGoal::Rest],
            closed: [false, false],
            base: BaseGoal::Stop,
            open_hands,
            closed_hands,
        })
    }

    /// The palm's rest pose in the base frame.
    pub fn rest_palm(&self, side: usize) -> Isometry3<f64> {
        self.rest_palm[side]
    }

    /// Palm orientation (base frame) with the forearm pointing forward, level: the palm faces
    /// the robot's midline, the fingers close towards it.
    pub fn grip_rot(&self, side: usize) -> UnitQuaternion<f64> {
        self.palm_from_wrist[side].inverse().rotation
    }

    /// Holds arm `side` where its smoothed target is now, in the base frame, raised by `lift_m`.
    pub fn freeze_in_base(&mut self, side: usize, view: &View<'_>, lift_m: f64) {
        let mut p = self.smoothed_palm[side].unwrap_or_else(|| self.palm_goal(side, view));
        p.translation.vector.z += lift_m;
        self.arm[side] = ArmGoal::Base(p);
    }

    /// Holds arm `side` where it measurably is now, and restarts the IK of that arm from the
    /// measured joints: for a hand gripping a rigid fixture (cart, bed, door) the command then
    /// matches the constraint, so two gripping arms do not fight each other through it.
    pub fn settle_on_grip(&mut self, side: usize, view: &View<'_>, q_measured: &[f64]) {
        let world_from_palm = self.measured_palm_pose_world(side, view, q_measured);
        let base_from_palm = view.world_from_base.inverse() * world_from_palm;
        self.smoothed_palm[side] = Some(base_from_palm);
        self.arm[side] = ArmGoal::Base(base_from_palm);
        let arm = if side == 0 { 15..22 } else { 22..29 };
        if let Some(q) = self.q.as_mut() {
            for i in arm {
                if let Some(m) = q_measured.get(i).filter(|m| m.is_finite()) {
                    q[i] = *m;
                }
            }
        }
    }

    /// Where the palm goal of `side` is, in the base frame, for this view.
    fn palm_goal(&self, side: usize, view: &View<'_>) -> Isometry3<f64> {
        match self.arm[side] {
            ArmGoal::Rest => self.rest_palm[side],
            ArmGoal::Base(p) => p,
            ArmGoal::World { palm_m, base_rot } => {
                let p = view.world_from_base.inverse() * nalgebra::Point3::from(palm_m);
                Isometry3::from_parts(Translation3::from(p.coords), base_rot)
            }
        }
    }

    /// Distance between the smoothed palm target and the goal (m): 0 once the target arrived.
    pub fn target_lag_m(&self, side: usize, view: &View<'_>) -> f64 {
        let goal = self.palm_goal(side, view);
        self.smoothed_palm[side].map_or(f64::INFINITY, |s| {
            (s.translation.vector - goal.translation.vector).norm()
        })
    }

    /// The measured palm pose in the world, from the robot state's joints.
    pub fn measured_palm_pose_world(
        &self,
        side: usize,
        view: &View<'_>,
        q_measured: &[f64],
    ) -> Isometry3<f64> {
        let mut q = self.model.default_body();
        for (d, s) in q.iter_mut().zip(q_measured) {
            *d = *s;
        }
        let poses = self.model.forward(&q, &self.model.default_hands());
        let p = if side == 0 {
            poses.base_from_left_palm()
        } else {
            poses.base_from_right_palm()
        };
        view.world_from_base * p
    }

    /// The measured palm position in the world.
    pub fn measured_palm_world(
        &self,
        side: usize,
        view: &View<'_>,
        q_measured: &[f64],
    ) -> Vector3<f64> {
        self.measured_palm_pose_world(side, view, q_measured)
            .translation
            .vector
    }

    /// The command for the next tick.
    pub fn command(&mut self, view: &View<'_>) -> BodyCommand {
        let q = *self.q.get_or_insert_with(|| self.model.default_body());
        // The head task keeps the waist upright and facing forward: the arms do the reaching.
        let mut targets = IkTargets {
            base_from_head: Some(self.rest_head),
            ..IkTargets::default()
        };
        for side in 0..2 {
            let goal = self.palm_goal(side, view);
            let current = self.smoothed_palm[side].unwrap_or(self.rest_palm[side]);
            let next = step_towards(&current, &goal);
            self.smoothed_palm[side] = Some(next);
            let wrist = next * self.palm_from_wrist[side];
            if side == 0 {
                targets.base_from_left_wrist = Some(wrist);
            } else {
                targets.base_from_right_wrist = Some(wrist);
            }
        }
        let q_next = match self.ik.solve(&q, &targets, DT_SECS) {
            Ok(solution) => solution.q_body,
            Err(_) => q,
        };
        self.q = Some(q_next);
        let mut cmd = BodyCommand {
            base_height_m: self.height_m,
            body_target_rad: q_next,
            ..BodyCommand::default()
        };
        for side in 0..2 {
            let src = if self.closed[side] {
                &self.closed_hands
            } else {
                &self.open_hands
            };
            cmd.hand_target_rad[side * 7..side * 7 + 7]
                .copy_from_slice(&src[side * 7..side * 7 + 7]);
        }
        let (vx, vy, wz) = self.base_velocity(view);
        cmd.base_vx_mps = vx;
        cmd.base_vy_mps = vy;
        cmd.base_yaw_rate_radps = wz;
        cmd
    }

    /// Base velocity command (base frame) for the base goal.
    fn base_velocity(&self, view: &View<'_>) -> (f64, f64, f64) {
        let here = view.world_from_base.translation.vector;
        let yaw = view.base_yaw();
        let (world_v, wz) = match self.base {
            BaseGoal::Stop => (Vector3::zeros(), 0.0),
            BaseGoal::Pose {
                x_m,
                y_m,
                yaw_rad,
                speed_mps,
            } => {
                let mut v = Vector3::new(x_m - here.x, y_m - here.y, 0.0) * BASE_GAIN_PER_SEC;
                let n = v.norm();
                if n > speed_mps {
                    v *= speed_mps / n;
                }
                let wz = (YAW_GAIN_PER_SEC * wrap(yaw_rad - yaw))
                    .clamp(-MAX_YAW_RATE_RADPS, MAX_YAW_RATE_RADPS);
                (v, wz)
            }
            BaseGoal::Track {
                x_m,
                y_m,
                yaw_rad,
                vx_mps,
                vy_mps,
                yaw_rate_radps,
            } => {
                let v = Vector3::new(vx_mps, vy_mps, 0.0)
                    + Vector3::new(x_m - here.x, y_m - here.y, 0.0) * 2.0 * BASE_GAIN_PER_SEC;
                let wz = yaw_rate_radps + 2.0 * YAW_GAIN_PER_SEC * wrap(yaw_rad - yaw);
                (v, wz.clamp(-1.5, 1.5))
            }
        };
        let (s, c) = yaw.sin_cos();
        (
            c * world_v.x + s * world_v.y,
            -s * world_v.x + c * world_v.y,
            wz,
        )
    }
}

/// `current` moved towards `goal` by at most one tick of the wrist speed limits.
fn step_towards(current: &Isometry3<f64>, goal: &Isometry3<f64>) -> Isometry3<f64> {
    let d = goal.translation.vector - current.translation.vector;
    let max = WRIST_SPEED_MPS * DT_SECS;
    let step = if d.norm() > max {
        d * (max / d.norm())
    } else {
        d
    };
    let angle = current.rotation.angle_to(&goal.rotation);
    let max_rot = WRIST_ROT_SPEED_RADPS * DT_SECS;
    let rot = if angle > max_rot {
        current.rotation.slerp(&goal.rotation, max_rot / angle)
    } else {
        goal.rotation
    };
    Isometry3::from_parts(Translation3::from(current.translation.vector + step), rot)
}

/// An angle wrapped to (-π, π].
pub(crate) fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}
