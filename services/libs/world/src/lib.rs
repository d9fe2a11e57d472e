//! The shared physics world of a MATE session and the scenes it is built from.
//!
//! The physics authority owns one [`World`] and drives it once per tick: apply every active
//! robot's command (or hold), step, read back robot and world state and the events of the step.
//! [`open_world`] builds an [`ArticulatedWorld`] for every scene, the task scenes and the open
//! floors (`open-floor`, `bench-8`) alike: whole-body G1 humanoids loaded from
//! `sim-scenes/robots/g1.toml` (force-limited multibody arms and hands on a supported base),
//! objects, hinged doors and carts on casters, with task stages, success and failure where the
//! scene has them. [`ServoWorld`] (capsule bases, servo joints) is what the open floors ran
//! before; nothing opens it any more, and it stays only as the "old world" baseline of the
//! physics benchmark ([`bench`]: `cargo run --release -p mate-world --example physics_bench`,
//! beside MuJoCo on the same robot file).
//!
//! Scenes, their files and their validation are `mate-scene`'s; this crate builds worlds from
//! them. Every world is deterministic: the same scene, seed and command sequence give
//! bit-identical states (rapier3d is built with `enhanced-determinism`, and randomization uses
//! [`mate_rng::SplitMix64`]).

pub mod bench;
mod clamp;
mod humanoid;
mod props;
mod servo;

pub use humanoid::{ArticulatedWorld, SupportModel};
pub use servo::ServoWorld;

use mate_proto::domain::{BodyCommand, KinematicState};
use mate_proto::v1;
use mate_scene::{Scene, SceneError, load_scene};

/// Why a world cannot be built or used.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The scene is invalid.
    #[error("invalid scene")]
    Scene(#[from] SceneError),
    /// The robot description cannot be loaded.
    #[error("cannot load the robot description {path}")]
    Robot {
        /// The file.
        path: std::path::PathBuf,
        /// The loader's error.
        #[source]
        source: mate_kinematics::ModelError,
    },
    /// The world cannot do what was asked of it (the servo world imposes no states).
    #[error("this world does not support {what}")]
    Unsupported {
        /// What was asked.
        what: &'static str,
    },
    /// A robot index outside the scene's robots.
    #[error("robot {robot} does not exist (the scene has {count})")]
    NoSuchRobot {
        /// The requested robot.
        robot: usize,
        /// Robots in the scene.
        count: usize,
    },
}

/// One discrete happening of a step, in the order it was detected.
pub type WorldEvent = v1::event::Kind;

/// What the authority needs of a physics world.
pub trait World: Send + Sync {
    /// Robots in the world.
    fn robot_count(&self) -> usize;
    /// The scene the world was built from.
    fn scene(&self) -> &Scene;
    /// Puts the world back into the scene's initial state, randomized by `seed`.
    fn reset(&mut self, seed: u64);
    /// Sets robot `robot`'s command for the next step. Values are clamped to the robot's limits;
    /// returns how many values had to be clamped.
    fn apply(&mut self, robot: usize, command: &BodyCommand) -> Result<usize, WorldError>;
    /// Puts robot `robot` in safe hold: zero base velocity, joints held where they are.
    fn hold(&mut self, robot: usize) -> Result<(), WorldError>;
    /// Puts robot `robot` into `state` now (kinematic replay): base pose and velocity, every
    /// joint position and velocity, the robot's links placed by forward kinematics, and what
    /// its hands hold carried along. Values are clamped to the robot's joint and velocity limits
    /// and the base to the floor and level (a tilted orientation keeps only its yaw); returns how
    /// many values had to be clamped. `robot_state` reports the imposed state until the next
    /// step (docs/decisions/0040-kinematic-state-replay.md).
    fn impose(&mut self, robot: usize, state: &KinematicState) -> Result<usize, WorldError>;
    /// Advances the world by one control period of `dt_secs`.
    fn step(&mut self, dt_secs: f64);
    /// Robot state after the last step (tick and command fields are the authority's).
    fn robot_state(&self, robot: usize) -> Result<v1::RobotState, WorldError>;
    /// Every dynamic body, articulation and contact after the last step.
    fn world_state(&self) -> v1::WorldState;
    /// Events detected by the last step (contacts acquired and released, stages, falls).
    fn take_events(&mut self) -> Vec<WorldEvent>;
    /// How the episode ended, once the world knows: the task's success condition held, or a
    /// failure (timeout, fall, dropped object, lost sustained contact). Stays set until reset.
    fn outcome(&self) -> Option<(v1::EpisodeOutcome, String)> {
        None
    }
}

/// Builds the world of task `task` (a scene under [`scene_dir`], or a path to a scene file) at
/// its initial state for `seed`.
pub fn open_world(task: &str, seed: u64) -> Result<Box<dyn World>, WorldError> {
    let scene = load_scene(task)?;
    // Every scene runs the articulated G1, the open floors too: the mesh's own tests and the
    // 8-robot figures are then about the robot the tasks use (issue 19). Scenes without stages
    // or a success condition simply never end by outcome.
    Ok(Box::new(ArticulatedWorld::open(scene, seed)?))
}
