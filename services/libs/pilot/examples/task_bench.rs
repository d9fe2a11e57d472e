//! Tick cost of every task with its scripted operators, on one core: each task's seed-1 episode
//! in-process, timing the physics step and the two pilots (IK included) of every tick.
//! `cargo run -p mate-pilot --example task_bench`. Prints medians and the real-time factor
//! (the default tick period over the median tick).

#![allow(clippy::unwrap_used)]

use mate_kinematics::RobotModel;
use mate_pilot::{Observation, TaskPilot};
use mate_proto::{DEFAULT_PERIOD_SECS, DEFAULT_TICK_HZ};
use mate_world::{ArticulatedWorld, World};
use std::sync::Arc;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let model =
        Arc::new(RobotModel::load(mate_scene::scene_dir().join("robots").join("g1.toml")).unwrap());
    println!("task episode tick cost, seed 1, medians over the episode (ms)");
    println!(
        "{:<22} {:>6} {:>8} {:>8} {:>8} {:>10}",
        "task", "ticks", "step", "pilots", "tick", "x realtime"
    );
    for task in mate_pilot::tasks::TASKS {
        let scene = mate_scene::load_scene(task).unwrap();
        let mut world = ArticulatedWorld::new(scene.clone(), Arc::clone(&model), 1);
        let mut pilots: Vec<TaskPilot> = (0..2)
            .map(|r| TaskPilot::new(&scene, Arc::clone(&model), r, 1).unwrap())
            .collect();
        let (mut steps, mut pilot_ms, mut ticks) = (Vec::new(), Vec::new(), Vec::new());
        let max = (scene.scene.duration_secs * DEFAULT_TICK_HZ) as u64;
        for tick in 0..max {
            let t0 = Instant::now();
            let state = world.world_state();
            for (r, p) in pilots.iter_mut().enumerate() {
                let rs = world.robot_state(r).unwrap();
                let c = p.command(
                    tick + 1,
                    &Observation {
                        robot: &rs,
                        world: &state,
                    },
                );
                world.apply(r, &c).unwrap();
            }
            let t1 = Instant::now();
            world.step(DEFAULT_PERIOD_SECS);
            let t2 = Instant::now();
            let _ = world.take_events();
            steps.push((t2 - t1).as_secs_f64() * 1e3);
            pilot_ms.push((t1 - t0).as_secs_f64() * 1e3);
            ticks.push((t2 - t0).as_secs_f64() * 1e3);
            if world.outcome().is_some() {
                break;
            }
        }
        let n = ticks.len();
        let tick = median(ticks);
        println!(
            "{:<22} {:>6} {:>8.3} {:>8.3} {:>8.3} {:>10.1}",
            task,
            n,
            median(steps),
            median(pilot_ms),
            tick,
            DEFAULT_PERIOD_SECS * 1e3 / tick
        );
    }
}
