//! Kinematics of the MATE G1-class humanoid: the robot description loader, forward kinematics,
//! geometric Jacobians and a Clarabel QP differential IK in the style of
//! [mink](https://github.com/kevinzakka/mink). The physics authority and the operator gateways
//! load the same description file (`sim-scenes/robots/g1.toml`) through [`RobotModel`]; the
//! gateways retarget operator head and wrist poses with [`IkSolver`]. Of the mesh it depends only
//! on `mate-proto` (the joint layout, which is the wire contract's) and `mate-scene` (the robot
//! file format); no Zenoh, no physics engine.
//!
//! # Frames and units
//! Everything is in the base (pelvis) frame: x forward, y left, z up, metres and radians.
//! Poses are `base_from_link` isometries (`p_in_base = base_from_link * p_in_link`).
//!
//! # Joint layout
//! `q_body: [f64; 29]` is in Unitree SDK order (left leg 6, right leg 6, waist 3, left arm 7,
//! right arm 7) and `q_hands: [f64; 14]` in Dex3-1 order (per hand thumb 0, 1, 2, middle 0, 1,
//! index 0, 1; left hand first). [`layout`] has the names, the groups and the model-facing 46-D
//! state layout.
//!
//! # Description format
//! Parsed by [`mate_scene::RobotFile`], validated here while the model is built. A TOML file;
//! unknown keys are errors; SI units and radians. A pose is `{ xyz_m = [x, y, z], rpy_rad =
//! [roll, pitch, yaw] }` (rpy optional, URDF convention `Rz(yaw)·Ry(pitch)·Rx(roll)`).
//! - `[robot]`: `name`, `base_link` (floating base), `layout = "g1_29dof_dex3"` (the 29 body
//!   joints and 14 hand joints by their Unitree names, nothing more, nothing less),
//!   `standing_base_height_m` (base height above flat ground at the default posture).
//! - `[[links]]`: `name`, `mass_kg` (> 0), `com_m`, optional `inertia_diag_kg_m2` (principal
//!   moments about the com; computed from the first collision primitive when absent),
//!   `collisions = [{ shape, radius_m | length_m | size_m, xyz_m, rpy_rad }]` with shape
//!   `capsule` (radius, length of the cylindrical part along z), `cylinder` (radius, length along
//!   z), `box` (full edge lengths) or `sphere` (radius).
//! - `[[joints]]`: `name`, `type = "revolute"`, `parent`, `child`, `origin` (joint frame in the
//!   parent at q = 0; the child frame is it rotated by q about `axis`), `axis`,
//!   `limits = { lower_rad, upper_rad, velocity_rad_per_sec, effort_n_m }`, `default_rad`
//!   (standing posture), `pd_hint = { kp_n_m_per_rad, kd_n_m_s_per_rad }`.
//! - `[[frames]]`: `name`, `parent` (link), `origin`. Required: `head`, `left_wrist`,
//!   `right_wrist`, `left_palm`, `right_palm`, `head_camera`.
//! - `[[cameras]]`: `name`, `frame` (x optical axis, y left, z up), `stereo_baseline_m` (eyes at
//!   ±baseline/2 along y), `horizontal_fov_rad`.
//!
//! [`RobotModel::from_toml_str`] rejects, with a [`ModelError`]: syntax and unknown keys, NaN or
//! infinite numbers, duplicate names, unknown parent/child links, a link with two parents or
//! not connected to the base, non-positive mass or invalid inertia, malformed shapes,
//! `lower_rad > upper_rad`, a default outside the limits, non-positive velocity/effort limits,
//! a zero axis, the wrong joint count or an unknown joint for the layout, missing frames.
//!
//! # Example
//! ```
//! use mate_kinematics::{IkConfig, IkSolver, IkTargets, RobotModel};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let model = RobotModel::builtin_g1()?;
//! let q = model.default_body();
//! let poses = model.forward(&q, &model.default_hands());
//! let mut target = *poses.base_from_left_wrist();
//! target.translation.vector.x += 0.05;
//! let solver = IkSolver::new(&model, IkConfig::default())?;
//! let targets = IkTargets { base_from_left_wrist: Some(target), ..IkTargets::default() };
//! let solution = solver.solve(&q, &targets, mate_proto::DEFAULT_PERIOD_SECS)?;
//! assert!(solution.q_body.iter().all(|v| v.is_finite()));
//! # Ok(())
//! # }
//! ```

pub mod bench;
pub mod fk;
pub mod gait;
pub mod ik;
pub mod layout;
pub mod model;
mod validate;

#[cfg(test)]
mod ik_tests;
#[cfg(test)]
mod model_tests;

pub use bench::{BenchError, IkBench, SolveStats, bench_ik};
pub use fk::{BodyJacobian, LinkPoses};
pub use ik::{
    FrameTaskWeights, IkConfig, IkError, IkSolution, IkSolver, IkTargets, IkVariables, TaskError,
    hold_targets,
};
pub use layout::{BODY_JOINT_NAMES, BODY_JOINTS, HAND_JOINT_NAMES, HAND_JOINTS, STATE_DIM};
pub use model::{
    Camera, Collision, Frame, FrameId, G1_TOML, Joint, JointSlot, Link, ModelError,
    REQUIRED_FRAMES, RobotModel, Shape, TaskFrames,
};
