//! What a training set learns from, per task and robot: how many of the 46 state dimensions
//! (`mate_proto::layout::state46_of`) and of the 78 action dimensions (`action78` of the
//! applied command) change during an episode, and, for a robot whose hand holds an articulation
//! (cart, bed, door) and is commanded to move, its measured planar base speed over its commanded
//! one (1.000: the load does not slow it). Both roles scripted, the authority's lockstep loop
//! without the mesh.
//!
//! `cargo run -p mate-pilot --example data_figures -- [seed]` (default seed 5).

use mate_kinematics::RobotModel;
use mate_pilot::run_lockstep;
use mate_proto::DEFAULT_TICK_HZ;
use mate_proto::domain::BodyCommand;
use mate_proto::layout::{ACTION_DIM, STATE_DIM, action78, state46_of};
use mate_world::World;
use std::sync::Arc;

/// Per dimension, the smallest and largest value seen.
struct Span(Vec<(f64, f64)>);

impl Span {
    fn new(width: usize) -> Self {
        Self(vec![(f64::INFINITY, f64::NEG_INFINITY); width])
    }

    fn add(&mut self, values: &[f64]) {
        for ((lo, hi), v) in self.0.iter_mut().zip(values) {
            *lo = lo.min(*v);
            *hi = hi.max(*v);
        }
    }

    /// Dimensions that changed by more than 1e-9.
    fn varying(&self) -> usize {
        self.0.iter().filter(|(lo, hi)| hi - lo > 1e-9).count()
    }
}

/// Commanded planar speeds below this are not a push (m/s).
const MOVING_MPS: f64 = 0.05;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed: u64 = std::env::args().nth(1).map_or(Ok(5), |s| s.parse())?;
    let model = Arc::new(RobotModel::builtin_g1()?);
    println!(
        "seed {seed}: task, robot: varying state dims / {STATE_DIM}, varying action dims / \
         {ACTION_DIM}; while holding an articulation and commanded to move: ticks, measured \
         speed / commanded speed"
    );
    for task in mate_pilot::tasks::TASKS {
        let scene = mate_scene::load_scene(task)?;
        let artics: Vec<&str> = scene
            .articulations
            .iter()
            .map(|a| a.name.as_str())
            .collect();
        let robots = scene.robots.len();
        let mut state_span: Vec<Span> = (0..robots).map(|_| Span::new(STATE_DIM)).collect();
        let mut action_span: Vec<Span> = (0..robots).map(|_| Span::new(ACTION_DIM)).collect();
        // Per robot: pushing ticks, summed measured and commanded planar speed.
        let mut push = vec![(0u64, 0.0f64, 0.0f64); robots];
        let ticks = (scene.scene.duration_secs * DEFAULT_TICK_HZ) as u64;
        let (world, _) = run_lockstep(&scene, Arc::clone(&model), seed, ticks, |_, world| {
            let state = world.world_state();
            for r in 0..robots {
                let Ok(robot) = world.robot_state(r) else {
                    continue;
                };
                if let Ok(s) = state46_of(&robot) {
                    state_span[r].add(&s);
                }
                let Some(Ok(applied)) = robot.applied_command.as_ref().map(BodyCommand::try_from)
                else {
                    continue;
                };
                action_span[r].add(&action78(&applied));
                let commanded = applied.base_vx_mps.hypot(applied.base_vy_mps);
                let holds_load = state
                    .grasps
                    .iter()
                    .any(|g| g.robot_index as usize == r && artics.contains(&g.body.as_str()));
                if holds_load && commanded > MOVING_MPS {
                    let v = robot
                        .base_linear_velocity_mps
                        .as_ref()
                        .map_or(0.0, |v| v.x.hypot(v.y));
                    push[r].0 += 1;
                    push[r].1 += v;
                    push[r].2 += commanded;
                }
            }
        })?;
        for r in 0..robots {
            let (n, measured, commanded) = push[r];
            let ratio = if n > 0 {
                format!("{n} ticks, {:.3}", measured / commanded)
            } else {
                "-".to_owned()
            };
            println!(
                "{task}, robot {r}: state {}/{STATE_DIM}, action {}/{ACTION_DIM}; push {ratio}",
                state_span[r].varying(),
                action_span[r].varying()
            );
        }
        println!("{task}: outcome {:?}", world.outcome());
    }
    Ok(())
}
