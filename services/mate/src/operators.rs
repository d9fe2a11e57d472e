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
    let pilot = TaskPilot::new(
        &parsed,
        Arc::new(model),
        claimed.robot as usize,
        claimed.seed,
    )
    .map_err(|e| e.to_string())?;
    Ok(Box::new(Pilot {
        pilot,
        world: None,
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
/// tick whose states were lost), it repeats its previous command.
struct Pilot {
    pilot: TaskPilot,
    world: Option<v1::WorldState>,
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
}
