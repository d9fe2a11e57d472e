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
    let mut report = SimReport {
        ticks: 0,
        outcome: None,
        stage: 0,
        grasps: Vec::new(),
        steps: Vec::new(),
    };
    let (world, pilots) = run_lockstep(scene, model, seed, max_ticks, |tick, world| {
        report.ticks = tick;
        for event in world.take_events() {
            if let WorldEvent::Grasp(g) = event {
                report
                    .grasps
                    .push((tick, g.robot_index, g.hand, g.body, g.attached));
            }
        }
    })?;
    report.outcome = world.outcome();
    report.stage = world.world_state().stage;
    report.steps = pilots.iter().map(TaskPilot::step_name).collect();
    Ok(report)
}

/// The lockstep loop of [`simulate`]: both scripted pilots of `scene` (seed `seed`) command
/// tick n + 1 from the states of tick n, the world steps, and `after_step` sees the world after
/// tick n + 1 (its argument); at most `max_ticks` ticks, fewer when the episode ends. Returns
/// the world and the pilots as they ended.
pub fn run_lockstep(
    scene: &Scene,
    model: Arc<RobotModel>,
    seed: u64,
    max_ticks: u64,
    mut after_step: impl FnMut(u64, &mut ArticulatedWorld),
) -> Result<(ArticulatedWorld, Vec<TaskPilot>), PilotError> {
    let mut world = ArticulatedWorld::new(scene.clone(), Arc::clone(&model), seed);
    let mut pilots = (0..world.robot_count())
        .map(|r| TaskPilot::new(scene, Arc::clone(&model), r, seed))
        .collect::<Result<Vec<_>, _>>()?;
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
        after_step(tick + 1, &mut world);
        if world.outcome().is_some() {
            break;
        }
    }
    Ok((world, pilots))
}
