//! Writes one stereo JPEG of a scene's robot as the head camera sees it a few ticks in.
//!
//! `cargo run -p mate-render --example snapshot -- <task> <robot> <out.jpg>`

#![allow(clippy::unwrap_used, clippy::print_stdout)]

use mate_kinematics::RobotModel;
use mate_render::{JpegEncoder, StereoConfig, StereoRenderer};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let task = args.first().map_or("bottle-handoff", String::as_str);
    let robot_index: u32 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(0);
    let out = args.get(2).map_or("snapshot.jpg", String::as_str);
    let mut world = mate_world::open_world(task, 1).unwrap();
    for _ in 0..5 {
        world.step(mate_proto::DEFAULT_PERIOD_SECS);
    }
    let state = world.world_state();
    let robot = RobotModel::builtin_g1().unwrap();
    let mut renderer =
        StereoRenderer::new(world.scene(), &robot, StereoConfig::default(), 1).unwrap();
    let image = renderer.render(&state, robot_index).unwrap().unwrap();
    let jpeg = JpegEncoder::new(90)
        .unwrap()
        .encode(&image.rgba, image.width_px, image.height_px)
        .unwrap();
    std::fs::write(out, &jpeg).unwrap();
    if let Ok(raw) = std::env::var("SNAPSHOT_RAW") {
        std::fs::write(raw, &image.rgba).unwrap();
    }
    println!("{out}: {} bytes from {}", jpeg.len(), renderer.adapter());
}
