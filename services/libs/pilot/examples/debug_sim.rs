//! Debug: prints a body's position and both pilots' steps every few ticks:
//! `cargo run -p mate-pilot --example debug_sim -- <task> <seed> <ticks> <body> [every]`.

#![allow(clippy::unwrap_used)]

use mate_kinematics::RobotModel;
use mate_pilot::{Observation, TaskPilot};
use mate_proto::DEFAULT_PERIOD_SECS;
use mate_world::{ArticulatedWorld, World};
use std::sync::Arc;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let scene = mate_scene::load_scene(&a[1]).unwrap();
    let seed: u64 = a[2].parse().unwrap();
    let ticks: u64 = a[3].parse().unwrap();
    let names: Vec<&str> = a[4].split(',').collect();
    let every: u64 = a.get(5).map_or(10, |s| s.parse().unwrap());
    let model =
        Arc::new(RobotModel::load(mate_scene::scene_dir().join("robots").join("g1.toml")).unwrap());
    let mut world = ArticulatedWorld::new(scene.clone(), Arc::clone(&model), seed);
    let mut pilots: Vec<TaskPilot> = (0..2)
        .map(|r| TaskPilot::new(&scene, Arc::clone(&model), r, seed).unwrap())
        .collect();
    for tick in 0..ticks {
        let state = world.world_state();
        if tick % every == 0 {
            let mut line = format!("{tick:5} st{} ", state.stage);
            for n in &names {
                if let Some(b) = state.bodies.iter().find(|b| b.name == *n) {
                    let p = b.world_from_body.unwrap().position_m.unwrap();
                    let q = b.world_from_body.unwrap().orientation.unwrap();
                    let yaw =
                        (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
                    let tilt = (1.0 - 2.0 * (q.x * q.x + q.y * q.y))
                        .clamp(-1.0, 1.0)
                        .acos();
                    line += &format!(
                        "{n}=({:.3},{:.3},{:.3} yaw {yaw:.2} tilt {tilt:.2}) ",
                        p.x, p.y, p.z
                    );
                }
                if let Some(ar) = state.articulations.iter().find(|x| x.name == *n) {
                    line += &format!("{n}={:.3} ", ar.position);
                }
            }
            line += &format!(
                "[{} | {}] grasps {:?}",
                pilots[0].step_name(),
                pilots[1].step_name(),
                state
                    .grasps
                    .iter()
                    .map(|g| format!("{}{}:{}", g.robot_index, g.hand, g.body))
                    .collect::<Vec<_>>()
            );
            println!("{line}");
        }
        for (r, p) in pilots.iter_mut().enumerate() {
            let rs = world.robot_state(r).unwrap();
            let c = p.command(
                tick + 1,
                &Observation {
                    robot: &rs,
                    world: &state,
                },
            );
            if r == 1 && tick % every == 0 && std::env::var("QDBG").is_ok() {
                let f = |v: &[f64]| {
                    v.iter()
                        .map(|x| format!("{x:.2}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                };
                let q = rs.world_from_base.unwrap().orientation.unwrap();
                println!(
                    "   cmd v {:.2} {:.2} w {:.2} rsq {:?}",
                    c.base_vx_mps, c.base_vy_mps, c.base_yaw_rate_radps, q
                );
                println!(
                    "   cmd q arm R {}  | meas {} | waist {} / {}",
                    f(&c.body_target_rad[22..29]),
                    f(&rs.body_joint_position_rad[22..29]),
                    f(&c.body_target_rad[12..15]),
                    f(&rs.body_joint_position_rad[12..15])
                );
            }
            world.apply(r, &c).unwrap();
        }
        world.step(DEFAULT_PERIOD_SECS);
        for e in world.take_events() {
            println!("      event {e:?}");
        }
        if let Some(o) = world.outcome() {
            println!("outcome at {tick}: {o:?}");
            break;
        }
    }
}
