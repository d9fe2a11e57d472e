//! Runs a scripted task episode in-process and prints what happened:
//! `cargo run -p mate-pilot --example pilot_sim -- <task> <seed> [max_ticks]`.

#![allow(clippy::unwrap_used)]

use mate_kinematics::RobotModel;
use std::sync::Arc;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = args.get(1).map_or("bottle-handoff", String::as_str);
    let seeds: Vec<u64> = args
        .get(2)
        .map_or("1", String::as_str)
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let max: u64 = args.get(3).map_or(3000, |s| s.parse().unwrap());
    let scene = mate_scene::load_scene(task).unwrap();
    let model =
        Arc::new(RobotModel::load(mate_scene::scene_dir().join("robots").join("g1.toml")).unwrap());
    for seed in seeds {
        let t0 = std::time::Instant::now();
        let r = mate_pilot::simulate(&scene, Arc::clone(&model), seed, max).unwrap();
        println!(
            "seed {seed}: {:?} stage {} ticks {} steps {:?} ({:.1} s)",
            r.outcome,
            r.stage,
            r.ticks,
            r.steps,
            t0.elapsed().as_secs_f64()
        );
        for g in &r.grasps {
            println!("   grasp {g:?}");
        }
    }
}
