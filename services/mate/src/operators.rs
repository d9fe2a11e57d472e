//! The scripted operator sources the composition root hands to gateways: a task scene's role
//! played by `mate-pilot`'s [`TaskPilot`], or the open-floor role scripts. The gateway itself
//! knows neither; it calls [`scripted`]'s factory once its claim names the robot's role.

use mate_gateway::operator::{Claimed, OperatorSource, SourceFactory};
use mate_pilot::TaskPilot;
use mate_pilot::open_floor::RoleScript;
use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use std::sync::Arc;

/// The factory of the scripted operator: the task's pilot where the scene has one, else the
/// open-floor role script.
pub fn scripted() -> SourceFactory {
    Box::new(scripted_source)
}

fn scripted_source(claimed: &Claimed<'_>) -> Result<Box<dyn OperatorSource>, String> {
    let scene = claimed.scene;
    if !TaskPilot::supports(&scene.task) {
        return Ok(Box::new(OpenFloor(RoleScript::new(
            claimed.role,
            claimed.seed,
            claimed.robot,
            claimed.period_secs,
        ))));
    }
    let parsed =
        mate_scene::Scene::from_toml_str(&scene.scene_toml, std::path::Path::new(&scene.task))
            .map_err(|e| e.to_string())?;
    let robot_file = scene
        .robot_files
        .first()
        .ok_or("the authority sent no robot description")?;
    let model = mate_kinematics::RobotModel::from_toml_str(&robot_file.text)
        .map_err(|e| format!("robot description `{}`: {e}", robot_file.name))?;
    let standing_height_m = model.standing_base_height_m();
    let model = Arc::new(model);
    let robot = claimed.robot as usize;
    let rebuild = move |seed| TaskPilot::new(&parsed, Arc::clone(&model), robot, seed);
    let pilot = rebuild(claimed.seed).map_err(|e| e.to_string())?;
    Ok(Box::new(Pilot {
        rebuild: Box::new(rebuild),
        seed: claimed.seed,
        pilot,
        episode_id: String::new(),
        world: None,
        standing_height_m,
        last: BodyCommand {
            base_height_m: standing_height_m,
            ..BodyCommand::default()
        },
    }))
}

/// An open-floor role script (reads no state).
struct OpenFloor(RoleScript);

impl OperatorSource for OpenFloor {
    fn command(&mut self, target_tick: u64, _state: Option<&v1::RobotState>) -> BodyCommand {
        self.0.command(target_tick)
    }
}

/// A task scene's scripted role. Without the robot and world state of the tick it answers (a
/// tick whose states were lost), it repeats its previous command. Every episode starts from a
/// fresh pilot of the episode's seed: one gateway serving several episodes (`mate demo
/// --episodes`) plays each as a single-episode demo of that seed does.
struct Pilot {
    pilot: TaskPilot,
    /// Builds the pilot of a seed as it is before its first command.
    rebuild: Box<dyn Fn(u64) -> Result<TaskPilot, mate_pilot::PilotError> + Send>,
    /// The seed `pilot` was built with.
    seed: u64,
    /// The episode being played ("" before the first tick).
    episode_id: String,
    world: Option<v1::WorldState>,
    standing_height_m: f64,
    last: BodyCommand,
}

impl OperatorSource for Pilot {
    fn command(&mut self, target_tick: u64, state: Option<&v1::RobotState>) -> BodyCommand {
        if let (Some(robot), Some(world)) = (state, self.world.as_ref())
            && world.tick == robot.tick
        {
            self.last = self
                .pilot
                .command(target_tick, &mate_pilot::Observation { robot, world });
        }
        self.last.clone()
    }

    fn wants_world(&self) -> bool {
        true
    }

    fn observe_world(&mut self, world: &v1::WorldState) {
        self.world = Some(world.clone());
    }

    fn prepare<'a>(
        &'a mut self,
        _target_tick: u64,
        _state: Option<&'a v1::RobotState>,
        tick: &'a v1::Tick,
    ) -> Option<mate_gateway::operator::Preparing<'a>> {
        if tick.episode_id != self.episode_id {
            // The pilot follows the episode's seed (`Tick::seed`), as a gateway started with that
            // seed would; a first episode of the claimed seed keeps the pilot built at the claim.
            if !self.episode_id.is_empty() || tick.seed != self.seed {
                match (self.rebuild)(tick.seed) {
                    Ok(pilot) => {
                        self.pilot = pilot;
                        self.seed = tick.seed;
                    }
                    Err(e) => tracing::error!(error = %e, "cannot restart the pilot"),
                }
                // The world kept is the newest one, observed just before: the new episode's
                // (the pilot only uses a world of the same tick as the robot's state).
                self.last = BodyCommand {
                    base_height_m: self.standing_height_m,
                    ..BodyCommand::default()
                };
            }
            self.episode_id = tick.episode_id.clone();
        }
        None
    }
}
