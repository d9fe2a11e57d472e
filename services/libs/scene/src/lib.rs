//! The file formats of the MATE mesh's worlds: scene files (`sim-scenes/*.toml`, one per task)
//! and robot description files (`sim-scenes/robots/*.toml`). This crate parses and validates
//! them and describes a scene in a few lines; it knows no physics and no Zenoh, so anything that
//! only needs to read a task (its roles, objects, stages) depends on it rather than on the world.
//!
//! - [`scene`]: [`Scene`] and [`load_scene`], with the validation of everything a scene names;
//! - [`task`]: the task part of a scene (articulated fixtures, stages, success and failure);
//! - [`robot`]: the robot description file ([`RobotFile`]), which `mate-kinematics` turns into a
//!   validated model;
//! - [`Scene::describe`]: the scene's task, roles by robot index, objects and stages;
//! - [`source`]: where the files come from: the scene folder on disk, else the copies of
//!   `sim-scenes/` built into the crate, so an installed binary has its tasks.

mod describe;
pub mod robot;
pub mod scene;
pub mod source;
pub mod task;

pub use describe::Description;
pub use robot::RobotFile;
pub use scene::{
    BaseSupport, Scene, SceneError, SceneHeader, SceneObject, SceneRobot, SceneStatic, load_scene,
    scene_names, scene_sha256,
};
pub use source::{list_scene_files, read_scene_file, scene_dir};
pub use task::{
    ArticulationKind, Condition, ConditionKind, Failure, FailureKind, Phase, SceneArticulation,
    Stage, StageEntry, Success,
};
