//! Both pilots of a task against the articulated world, in one thread: the authority's
//! lockstep loop without the mesh (command for tick n + 1 from the states of tick n, apply,
//! step). Used to tune the scripts and by the crate's tests; episodes through the mesh come
//! from `mate demo --task <name>`.

use crate::{Observation, PilotError, TaskPilot};
use mate_kinematics::RobotModel;
use mate_proto::DEFAULT_PERIOD_SECS;
use mate_proto::v1;
use mate_scene::Scene;
use mate_world::{ArticulatedWorld, World, WorldEvent};
use std::sync::Arc;

/// What a simulated episode did.
#[derive(Debug, Clone, PartialEq)]
pub struct SimReport {
    /// Ticks stepped.
    pub ticks: u64,
    /// Outcome and its reason, if the episode ended.
    pub outcome: Option<(v1::EpisodeOutcome, String)>,
    /// Stage index reached.
    pub stage: u32,
    /// Grasp events: (tick, robot, hand, body, attached).
    pub grasps: Vec<(u64, u32, String, String, bool)>,
    /// Each pilot's step at the end.
    pub steps: Vec<&'static str>,
}

/// Runs `scene` with seed `seed` for at most `max_ticks`, both robots scripted.
pub fn simulate(
    scene: &Scene,
    model: Arc<RobotModel>,
    seed: u64,
    max_ticks: u64,
) -> Result<SimReport, PilotError> {
    let mut world = ArticulatedWorld::new(scene.clone(), Arc::clone(&model), seed);
    let mut pilots = (0..world.robot_count())
        .map(|r| TaskPilot::new(scene, Arc::clone(&model), r, seed))
        .collect::<Result<Vec<_>, _>>()?;
    let mut report = SimReport {
        ticks: 0,
        outcome: None,
        stage: 0,
        grasps: Vec::new(),
        steps: Vec::new(),
    };
    for tick in 0..max_ticks {
        let state = world.world_state();
        for (r, pilot) in pilots.iter_mut().enumerate() {
            let Ok(robot) = world.robot_state(r) else {
                continue;
            };
            let command = pilot.command(
                tick + 1,
                &Observation {
                    robot: &robot,
                    world: &state,
                },
            );
            let _ = world.apply(r, &command);
        }
        world.step(DEFAULT_PERIOD_SECS);
        report.ticks = tick + 1;
        for event in world.take_events() {
            if let WorldEvent::Grasp(g) = event {
                report
                    .grasps
                    .push((tick + 1, g.robot_index, g.hand, g.body, g.attached));
            }
        }
        if let Some(outcome) = world.outcome() {
            report.outcome = Some(outcome);
            break;
        }
    }
    report.stage = world.world_state().stage;
    report.steps = pilots.iter().map(TaskPilot::step_name).collect();
    Ok(report)
}
