//! Imposing a robot's state (kinematic replay, [`crate::World::impose`]): the robot is put into a
//! recorded state instead of being simulated into one.
//!
//! What is set, in order: the joint positions and velocities the world keeps (`q_body`,
//! `qd_body`, `q_hands`), the base body's pose and velocity, the base colliders (forward
//! kinematics of the legs and waist), both arm mounts at the torso, every physical arm, finger
//! and thumb joint of each arm's multibody with forward kinematics from its mount (so every link
//! body sits where the joints put it: the multibodies stay consistent), and the free objects the
//! robot's hands hold, carried rigidly with their palms.
//!
//! Grasps: an imposed robot grasps and releases as any robot does. The grasp assist works from
//! its hand poses (a hand link must really touch the body while the step moves the robot) and
//! from the hand closure of the command it was sent with (kinematic replay sends the recorded
//! applied command); what a hand holds when a state is imposed moves with the palm, keeping
//! where it sat in it. A held articulation (door, cart) is not moved: it hangs on its hinge or
//! casters, and the grasp joint pulls it towards the hand in the next step, as for any hand.
//!
//! Nothing outside the limits reaches the physics: the state is clamped ([`clamp_state`]) and
//! every value that had to move is counted.

use super::convert::iso_to_pose;
use super::{ArticulatedWorld, Entity, SupportModel, body_iso};
use crate::WorldError;
use crate::clamp::clamp_count;
use mate_kinematics::RobotModel;
use mate_proto::domain::KinematicState;
use mate_proto::layout::LEGS;
use nalgebra::Isometry3;
use rapier3d::prelude::*;
use std::sync::Arc;

/// An imposed base stays over the floor: |x| and |y| at most this (m).
pub(crate) const FLOOR_HALF_EXTENT_M: f64 = 30.0;
/// Height range of an imposed base (m): from the floor to well above a standing pelvis.
pub(crate) const IMPOSED_HEIGHT_RANGE_M: (f64, f64) = (0.0, 2.0);
/// Largest imposed base speed along each world axis (m/s): a falling or shoved robot, not a
/// launched one.
pub(crate) const MAX_IMPOSED_SPEED_MPS: f64 = 5.0;
/// Largest imposed yaw rate (rad/s).
pub(crate) const MAX_IMPOSED_YAW_RATE_RADPS: f64 = 10.0;
/// Largest roll and pitch rates of an imposed base (rad/s), per support model: a level base's
/// are round-off (a recorded one's are ~1e-7 rad/s); a balancing one's as the yaw rate's.
pub(crate) const fn max_imposed_roll_pitch_rate_radps(support: SupportModel) -> f64 {
    match support {
        SupportModel::Level => 1e-3,
        SupportModel::Balancing => MAX_IMPOSED_YAW_RATE_RADPS,
    }
}
/// Largest tilt of an imposed base orientation kept as given (rad), per support model: a level
/// base is level (roll and pitch are locked), a balancing one may lean past its fall (0.6 rad,
/// `RobotFell`). A more tilted orientation keeps only its yaw, and counts as clamped.
pub(crate) const fn max_imposed_tilt_rad(support: SupportModel) -> f64 {
    match support {
        SupportModel::Level => 1e-3,
        SupportModel::Balancing => 1.0,
    }
}
/// How far from 1 the f32 norm of an imposed orientation may be before it is normalized. A
/// recorded orientation (rapier's own, already normalized) is kept bit for bit, so that imposing
/// a recorded imposed state again lands on the same bits (`mate replay --check`).
const NORMALIZE_ABOVE: f32 = 1e-6;

/// Yaw (rad) and tilt from the vertical (rad) of a unit quaternion (x, y, z, w).
fn yaw_and_tilt(q: [f64; 4]) -> (f64, f64) {
    let [x, y, z, w] = q;
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    let up_z = 1.0 - 2.0 * (x * x + y * y);
    (yaw, up_z.clamp(-1.0, 1.0).acos())
}

/// `state` within the robot's and the world's limits, and how many values had to move: joint
/// positions within the joint limits, joint velocities within the velocity limits, the base over
/// the floor, level, and within [`MAX_IMPOSED_SPEED_MPS`] and [`MAX_IMPOSED_YAW_RATE_RADPS`].
pub(crate) fn clamp_state(
    model: &RobotModel,
    support: SupportModel,
    state: &KinematicState,
) -> (KinematicState, usize) {
    let mut n = 0;
    let mut s = state.clone();
    let f = FLOOR_HALF_EXTENT_M;
    let [x, y, z] = &mut s.base_position_m;
    *x = clamp_count(*x, -f, f, &mut n);
    *y = clamp_count(*y, -f, f, &mut n);
    *z = clamp_count(
        *z,
        IMPOSED_HEIGHT_RANGE_M.0,
        IMPOSED_HEIGHT_RANGE_M.1,
        &mut n,
    );
    let (yaw, tilt) = yaw_and_tilt(s.base_orientation_xyzw);
    if tilt > max_imposed_tilt_rad(support) {
        n += 1;
        let (sin, cos) = (0.5 * yaw).sin_cos();
        s.base_orientation_xyzw = [0.0, 0.0, sin, cos];
    }
    for v in &mut s.base_linear_velocity_mps {
        *v = clamp_count(*v, -MAX_IMPOSED_SPEED_MPS, MAX_IMPOSED_SPEED_MPS, &mut n);
    }
    let [wx, wy, wz] = &mut s.base_angular_velocity_radps;
    for w in [wx, wy] {
        // A level base's roll and pitch rates are the solver's round-off at most.
        *w = clamp_count(
            *w,
            -max_imposed_roll_pitch_rate_radps(support),
            max_imposed_roll_pitch_rate_radps(support),
            &mut n,
        );
    }
    *wz = clamp_count(
        *wz,
        -MAX_IMPOSED_YAW_RATE_RADPS,
        MAX_IMPOSED_YAW_RATE_RADPS,
        &mut n,
    );
    for (i, (q, qd)) in s
        .body_position_rad
        .iter_mut()
        .zip(&mut s.body_velocity_radps)
        .enumerate()
    {
        if let Some(j) = model.body_joint(i) {
            *q = clamp_count(*q, j.lower_rad, j.upper_rad, &mut n);
            let v = j.velocity_rad_per_sec;
            *qd = clamp_count(*qd, -v, v, &mut n);
        }
    }
    for (i, q) in s.hand_position_rad.iter_mut().enumerate() {
        if let Some(j) = model.hand_joint(i) {
            *q = clamp_count(*q, j.lower_rad, j.upper_rad, &mut n);
        }
    }
    (s, n)
}

/// The base pose of a clamped state as rapier holds it.
fn base_pose(s: &KinematicState) -> Pose {
    let [x, y, z] = s.base_position_m.map(|v| v as f32);
    let [qx, qy, qz, qw] = s.base_orientation_xyzw.map(|v| v as f32);
    let mut rotation = Rotation::from_xyzw(qx, qy, qz, qw);
    if (rotation.length() - 1.0).abs() > NORMALIZE_ABOVE {
        rotation = rotation.normalize();
    }
    Pose::from_parts(Vector::new(x, y, z), rotation)
}

impl ArticulatedWorld {
    /// [`crate::World::impose`] (see the module documentation).
    pub(crate) fn impose_state(
        &mut self,
        r: usize,
        state: &KinematicState,
    ) -> Result<usize, WorldError> {
        let count = self.robots.len();
        if r >= count {
            return Err(WorldError::NoSuchRobot { robot: r, count });
        }
        let model = Arc::clone(&self.model);
        let (s, clamped) = clamp_state(&model, self.support, state);
        if self.diverged {
            // A diverged world is frozen at its last finite state (see `diverge`).
            return Ok(clamped);
        }
        let carried = self.carried_objects(r);
        let robot = &mut self.robots[r];
        robot.q_body = s.body_position_rad;
        robot.qd_body = s.body_velocity_radps;
        robot.q_hands = s.hand_position_rad;
        let world_from_base = base_pose(&s);
        if let Some(base) = self.physics.bodies.get_mut(robot.base) {
            let [vx, vy, vz] = s.base_linear_velocity_mps.map(|v| v as f32);
            base.set_position(world_from_base, true);
            base.set_linvel(Vector::new(vx, vy, vz), true);
            let [wx, wy, wz] = s.base_angular_velocity_radps.map(|v| v as f32);
            base.set_angvel(Vector::new(wx, wy, wz), true);
        }
        if let Some(gait) = robot.gait.as_mut() {
            let mut legs = [0.0; 12];
            for (k, i) in LEGS.enumerate() {
                legs[k] = s.body_position_rad[i];
            }
            gait.replant(&super::convert::pose_to_iso(&world_from_base), &legs);
        }
        let base_from_torso = robot.place_base_colliders(&mut self.physics, &model);
        self.base_from_torso[r] = base_from_torso;
        robot.place_mounts(&mut self.physics, world_from_base * base_from_torso);
        robot.impose_arms(&mut self.physics);
        for (side, body, palm_from_body) in carried {
            let world_from_palm = body_iso(&self.physics, self.robots[r].arms[side].palm);
            if let Some(b) = self.physics.bodies.get_mut(body) {
                b.set_position(iso_to_pose(&(world_from_palm * palm_from_body)), true);
            }
        }
        Ok(clamped)
    }

    /// The free objects robot `r`'s hands hold: the hand, the body, and where it sits in the palm.
    /// An object another robot holds too (a handover) is not carried: moving it under the other
    /// robot's grasp joint would tear that joint apart; the shared grasp moves it by physics.
    fn carried_objects(&self, r: usize) -> Vec<(usize, RigidBodyHandle, Isometry3<f64>)> {
        let robot = &self.robots[r];
        let held_by_others = |i: usize| {
            self.robots.iter().enumerate().any(|(o, other)| {
                o != r
                    && other
                        .grasps
                        .iter()
                        .flatten()
                        .any(|g| matches!(g.held, Entity::Object(j) if j == i))
            })
        };
        robot
            .grasps
            .iter()
            .enumerate()
            .filter_map(|(side, grasp)| {
                let Entity::Object(i) = grasp.as_ref()?.held else {
                    return None;
                };
                if held_by_others(i) {
                    return None;
                }
                let body = *self.objects.get(i)?;
                let world_from_palm = body_iso(&self.physics, robot.arms[side].palm);
                Some((
                    side,
                    body,
                    world_from_palm.inverse() * body_iso(&self.physics, body),
                ))
            })
            .collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::World;
    use mate_proto::domain::BodyCommand;
    use mate_proto::{DEFAULT_PERIOD_SECS, v1};
    use mate_scene::load_scene;

    fn world(seed: u64) -> ArticulatedWorld {
        ArticulatedWorld::open(load_scene("bottle-handoff").unwrap(), seed).unwrap()
    }

    /// A stand command with the left arm raised and the base walking (backwards: away from the
    /// table robot 0 faces) and turning.
    fn moving(model: &RobotModel, t: usize) -> BodyCommand {
        let mut c = BodyCommand {
            base_vx_mps: -0.3,
            base_yaw_rate_radps: 0.4,
            base_height_m: model.standing_base_height_m(),
            body_target_rad: model.default_body(),
            hand_target_rad: model.default_hands(),
            ..BodyCommand::default()
        };
        c.body_target_rad[15] = -0.8 * (t as f64 * 0.05).sin();
        c.body_target_rad[18] = 0.9;
        c.body_target_rad[13] = 0.1;
        c
    }

    fn world_from_link(w: &ArticulatedWorld, name: &str) -> Isometry3<f64> {
        let s = w.world_state();
        let pose = s
            .bodies
            .iter()
            .find(|b| b.name == name)
            .unwrap()
            .world_from_body
            .unwrap();
        let (p, q) = (pose.position_m.unwrap(), pose.orientation.unwrap());
        Isometry3::from_parts(
            nalgebra::Translation3::new(p.x, p.y, p.z),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q.w, q.x, q.y, q.z,
            )),
        )
    }

    fn link_position(w: &ArticulatedWorld, name: &str) -> [f64; 3] {
        let p = world_from_link(w, name).translation.vector;
        [p.x, p.y, p.z]
    }

    /// Where link `name` is in the torso's frame (m).
    fn on_torso(w: &ArticulatedWorld, name: &str) -> [f64; 3] {
        let torso_from_link =
            world_from_link(w, "robot0/torso_link").inverse() * world_from_link(w, name);
        let p = torso_from_link.translation.vector;
        [p.x, p.y, p.z]
    }

    fn close(a: &[f64], b: &[f64], tol: f64, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!((x - y).abs() <= tol, "{what}[{i}]: {x} vs {y}");
        }
    }

    fn xyz(v: Option<v1::Vec3>) -> [f64; 3] {
        let v = v.unwrap();
        [v.x, v.y, v.z]
    }

    #[test]
    fn an_imposed_state_is_the_state_the_world_reports_and_stepping_stays_finite() {
        // A robot that walked, turned and moved its arm for 60 ticks...
        let mut source = world(1);
        let model = Arc::clone(&source.model);
        for t in 0..60 {
            source.apply(0, &moving(&model, t)).unwrap();
            source.step(DEFAULT_PERIOD_SECS);
        }
        let recorded = source.robot_state(0).unwrap();
        let imposed = KinematicState::try_from(&recorded).unwrap();
        // ...imposed on the same robot of a world that stood still.
        let mut w = world(1);
        let (a, b) = (
            xyz(w
                .robot_state(0)
                .unwrap()
                .world_from_base
                .unwrap()
                .position_m),
            xyz(recorded.world_from_base.unwrap().position_m),
        );
        assert!(
            (a[0] - b[0]).hypot(a[1] - b[1]) > 0.1,
            "the source robot walked"
        );
        assert_eq!(w.impose(0, &imposed).unwrap(), 0, "nothing to clamp");
        let got = w.robot_state(0).unwrap();
        let (pose, want) = (
            got.world_from_base.unwrap(),
            recorded.world_from_base.unwrap(),
        );
        close(&xyz(pose.position_m), &xyz(want.position_m), 1e-6, "base");
        let (q, p) = (pose.orientation.unwrap(), want.orientation.unwrap());
        close(
            &[q.x, q.y, q.z, q.w],
            &[p.x, p.y, p.z, p.w],
            1e-6,
            "base orientation",
        );
        close(
            &xyz(got.base_linear_velocity_mps),
            &xyz(recorded.base_linear_velocity_mps),
            1e-6,
            "base velocity",
        );
        close(
            &xyz(got.base_angular_velocity_radps),
            &xyz(recorded.base_angular_velocity_radps),
            1e-6,
            "base yaw rate",
        );
        close(
            &got.body_joint_position_rad,
            &recorded.body_joint_position_rad,
            1e-6,
            "body joints",
        );
        close(
            &got.body_joint_velocity_radps,
            &recorded.body_joint_velocity_radps,
            1e-5,
            "body joint velocities",
        );
        close(
            &got.hand_joint_position_rad,
            &recorded.hand_joint_position_rad,
            1e-6,
            "hand joints",
        );
        // The multibody is consistent: every arm link is where the source world has it on the
        // torso. The torso (the arms' mount) itself is at the base's forward kinematics; a
        // stepped world has it where the last substep predicted (within a substep's travel).
        close(
            &link_position(&w, "robot0/torso_link"),
            &link_position(&source, "robot0/torso_link"),
            5e-3,
            "torso",
        );
        for link in [
            "robot0/left_elbow_link",
            "robot0/left_wrist_yaw_link",
            "robot0/right_wrist_yaw_link",
        ] {
            close(&on_torso(&w, link), &on_torso(&source, link), 1e-4, link);
        }
        // Stepping on from the imposed state stays finite and near it.
        for t in 60..120 {
            w.apply(0, &moving(&model, t)).unwrap();
            w.step(DEFAULT_PERIOD_SECS);
            let s = w.robot_state(0).unwrap();
            assert!(
                s.body_joint_position_rad
                    .iter()
                    .chain(&s.body_joint_velocity_radps)
                    .chain(&s.hand_joint_position_rad)
                    .all(|v| v.is_finite()),
                "tick {t}"
            );
            for b in &w.world_state().bodies {
                let p = xyz(b.world_from_body.unwrap().position_m);
                assert!(p.iter().all(|v| v.is_finite()), "{} at {p:?}", b.name);
            }
        }
        assert!(w.outcome().is_none(), "{:?}", w.outcome());
        let end = xyz(w
            .robot_state(0)
            .unwrap()
            .world_from_base
            .unwrap()
            .position_m);
        let from = xyz(recorded.world_from_base.unwrap().position_m);
        let walked = (end[0] - from[0]).hypot(end[1] - from[1]);
        assert!(
            (0.2..0.6).contains(&walked),
            "walked {walked} m in 1.2 s at 0.3 m/s"
        );
    }

    #[test]
    fn out_of_range_states_are_clamped_counted_and_never_leave_the_limits() {
        let mut w = world(2);
        let model = Arc::clone(&w.model);
        let good = KinematicState::try_from(&w.robot_state(1).unwrap()).unwrap();
        let mut bad = good.clone();
        bad.base_position_m = [100.0, -100.0, -1.0];
        // 90° of roll: only the yaw is kept.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        bad.base_orientation_xyzw = [h, 0.0, 0.0, h];
        bad.base_linear_velocity_mps = [1e9, 0.0, 0.0];
        bad.base_angular_velocity_radps = [100.0, 0.0, 1e9];
        bad.body_position_rad[3] = 1e300;
        bad.body_position_rad[20] = -1e300;
        bad.body_velocity_radps[4] = 1e12;
        bad.hand_position_rad[5] = 99.0;
        let clamped = w.impose(1, &bad).unwrap();
        assert_eq!(clamped, 11);
        let s = w.robot_state(1).unwrap();
        let p = xyz(s.world_from_base.unwrap().position_m);
        assert_eq!(p, [30.0, -30.0, 0.0]);
        let q = s.world_from_base.unwrap().orientation.unwrap();
        assert!(q.x.abs() < 1e-6 && q.y.abs() < 1e-6, "{q:?}");
        for (i, v) in s.body_joint_position_rad.iter().enumerate() {
            let j = model.body_joint(i).unwrap();
            assert!(
                *v >= j.lower_rad - 1e-6 && *v <= j.upper_rad + 1e-6,
                "{i}: {v}"
            );
        }
        for (i, v) in s.hand_joint_position_rad.iter().enumerate() {
            let j = model.hand_joint(i).unwrap();
            assert!(*v >= j.lower_rad && *v <= j.upper_rad, "hand {i}: {v}");
        }
        assert!(
            s.base_linear_velocity_mps.unwrap().x <= MAX_IMPOSED_SPEED_MPS,
            "{:?}",
            s.base_linear_velocity_mps
        );
        // Stepping the clamped state stays finite; an in-range state puts the robot back.
        for _ in 0..20 {
            w.step(DEFAULT_PERIOD_SECS);
        }
        assert_eq!(w.impose(1, &good).unwrap(), 0);
        w.step(DEFAULT_PERIOD_SECS);
        for b in &w.world_state().bodies {
            let p = xyz(b.world_from_body.unwrap().position_m);
            assert!(p.iter().all(|v| v.is_finite()), "{} at {p:?}", b.name);
        }
        assert!(matches!(
            w.impose(2, &good),
            Err(WorldError::NoSuchRobot { robot: 2, count: 2 })
        ));
    }

    /// `mate replay --check` imposes the recorded (imposed) state again: the same bits come back.
    #[test]
    fn imposing_a_reported_state_again_changes_no_bit() {
        let mut source = world(3);
        let model = Arc::clone(&source.model);
        for t in 0..40 {
            source.apply(0, &moving(&model, t)).unwrap();
            source.step(DEFAULT_PERIOD_SECS);
        }
        let state = KinematicState::try_from(&source.robot_state(0).unwrap()).unwrap();
        let run = |twice: bool| {
            let mut w = world(3);
            for t in 0..10 {
                w.apply(0, &moving(&model, t)).unwrap();
                w.step(DEFAULT_PERIOD_SECS);
            }
            w.impose(0, &state).unwrap();
            if twice {
                let reported = KinematicState::try_from(&w.robot_state(0).unwrap()).unwrap();
                w.impose(0, &reported).unwrap();
            }
            use prost::Message;
            (
                w.world_state().encode_to_vec(),
                w.robot_state(0).unwrap().encode_to_vec(),
            )
        };
        assert_eq!(run(false), run(true));
    }

    #[test]
    fn the_servo_world_says_it_cannot_impose() {
        let mut w = crate::ServoWorld::new(load_scene("bottle-handoff").unwrap(), 1);
        let state = KinematicState::try_from(&w.robot_state(0).unwrap()).unwrap();
        assert!(matches!(
            w.impose(0, &state),
            Err(WorldError::Unsupported { .. })
        ));
    }
}
