//! Scripted task operators: both roles of every task scene, driven through the same inverse
//! kinematics a human operator's VR poses go through.
//!
//! A [`TaskPilot`] plays one role of one task for one robot. Every tick it reads the robot's
//! state and the world state of the tick (poses of every body, articulation coordinates,
//! grasps: what a human operator sees through the robot's cameras) and returns the whole-body
//! command for the next tick: base velocity by proportional control towards a goal pose, palm
//! goals turned into arm joint targets by `mate-kinematics`' Clarabel differential IK, hands open
//! or closed. A role is a script of named steps (approach, reach, grip, carry, place, push, hold
//! the door…, see [`tasks`]); steps that depend on the partner wait for what the partner does
//! (the bottle held out, the cart in place, the door open), so the two robots really
//! collaborate through the shared world.
//!
//! The pilot is a pure function of the observations, the scene and the seed: in `lockstep` the
//! same seed gives the same commands and so the same world, byte for byte. The seed varies the
//! partner's timing and speeds; the scene's own randomization moves the objects, which the
//! scripts follow because they aim at measured poses.
//!
//! [`simulate`] runs both pilots against an [`ArticulatedWorld`](mate_world::ArticulatedWorld)
//! in-process (the world the authority steps, without the mesh), for tuning and tests; the mesh
//! path is `mate demo --task <name>`.

mod body;
mod harness;
mod obs;
pub mod open_floor;
mod script;
pub mod tasks;

pub use harness::{SimReport, run_lockstep, simulate};
pub use obs::Observation;

use body::Body;
use mate_kinematics::RobotModel;
use mate_proto::domain::BodyCommand;
use mate_rng::SplitMix64;
use mate_scene::Scene;
use script::{Ctx, Flow, Memory, Step};
use std::sync::Arc;

/// Why a pilot cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum PilotError {
    /// The scene's task has no script.
    #[error("no scripted operator for task `{0}` (scripted tasks: {list})", list = tasks::TASKS.join(", "))]
    UnknownTask(String),
    /// The robot index is not in the scene.
    #[error("robot {robot} is not in scene `{task}` ({count} robots)")]
    NoSuchRobot {
        /// Task name.
        task: String,
        /// Requested robot.
        robot: usize,
        /// Robots in the scene.
        count: usize,
    },
    /// The scene lacks a body or role the script needs.
    #[error("scene `{task}` does not fit its script: {reason}")]
    Scene {
        /// Task name.
        task: String,
        /// What is missing.
        reason: String,
    },
    /// The IK solver could not be built.
    #[error("inverse kinematics")]
    Ik(#[from] mate_kinematics::IkError),
}

/// One robot's scripted operator for one task role.
pub struct TaskPilot {
    role: String,
    me: usize,
    other: usize,
    body: Body,
    steps: Vec<Step>,
    current: usize,
    step_started_tick: Option<u64>,
    memory: Memory,
}

impl std::fmt::Debug for TaskPilot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TaskPilot")
            .field("role", &self.role)
            .field("robot", &self.me)
            .field("step", &self.step_name())
            .finish()
    }
}

impl TaskPilot {
    /// The pilot of robot `robot` in `scene`, its timing varied by `seed`.
    pub fn new(
        scene: &Scene,
        model: Arc<RobotModel>,
        robot: usize,
        seed: u64,
    ) -> Result<Self, PilotError> {
        let task = scene.scene.name.clone();
        let count = scene.robots.len();
        let Some(spec) = scene.robots.get(robot) else {
            return Err(PilotError::NoSuchRobot { task, robot, count });
        };
        let other = if robot == 0 { 1 } else { 0 };
        if count != 2 {
            return Err(PilotError::Scene {
                task,
                reason: format!("scripted tasks have two robots, this scene has {count}"),
            });
        }
        let mut rng = SplitMix64::new(seed ^ 0x5049_4C4F_5400 ^ ((robot as u64) << 40));
        let steps = tasks::script(scene, robot, &mut rng)?;
        Ok(Self {
            role: spec.role.clone(),
            me: robot,
            other,
            body: Body::new(model)?,
            steps,
            current: 0,
            step_started_tick: None,
            memory: Memory::new(),
        })
    }

    /// Whether `task` has a script.
    pub fn supports(task: &str) -> bool {
        tasks::TASKS.contains(&task)
    }

    /// The role this pilot plays.
    pub fn role(&self) -> &str {
        &self.role
    }

    /// The name of the step running now (`done` after the last).
    pub fn step_name(&self) -> &'static str {
        self.steps.get(self.current).map_or("done", |s| s.name)
    }

    /// The command aimed at `target_tick`, from the observation of the tick before it.
    pub fn command(&mut self, target_tick: u64, obs: &Observation<'_>) -> BodyCommand {
        let view = obs::View::new(obs);
        // At most a few step transitions per tick (a step that is done at once falls through).
        for _ in 0..8 {
            let Some(step) = self.steps.get_mut(self.current) else {
                break;
            };
            let started = *self.step_started_tick.get_or_insert(target_tick);
            let ctx = Ctx {
                view: obs::View::new(obs),
                me: self.me,
                other: self.other,
                step_secs: (target_tick - started) as f64 * body::DT_SECS,
                q_measured: &obs.robot.body_joint_position_rad,
            };
            match (step.run)(&mut self.body, &ctx, &mut self.memory) {
                Flow::Stay => break,
                Flow::Next => self.current += 1,
                Flow::Goto(name) => {
                    self.current = self
                        .steps
                        .iter()
                        .position(|s| s.name == name)
                        .unwrap_or(self.current + 1);
                }
            }
            self.step_started_tick = None;
        }
        self.body.command(&view)
    }
}
