//! Stereo frames per second of one worker at 640×480 per eye, for every scene under
//! `sim-scenes/`, two robots live (robot 0 and robot 1 alternate, as the live pool renders a
//! tick's robots back to back), JPEG encode included.
//!
//! `cargo run -p mate-render --example render_bench -- [frames] [repeats]`
//!
//! For each scene it prints medians over `repeats` runs of `frames` stereo frames: the serial
//! baseline (one slot: render, read back, encode, then the next), the pipelined worker (two
//! slots: the next view renders while this one is encoded) and their ratio, with the encode
//! time per frame alone.

#![allow(clippy::unwrap_used, clippy::print_stdout)]

use mate_kinematics::RobotModel;
use mate_render::{JpegEncoder, StereoConfig, StereoRenderer};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut args = std::env::args().skip(1);
    let frames: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(120);
    let repeats: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(5);
    let robot = RobotModel::builtin_g1().unwrap();
    let stereo = StereoConfig::default();
    println!(
        "stereo {}x{} per eye, {frames} frames x {repeats} repeats, JPEG q80 4:2:0",
        stereo.width_px, stereo.height_px
    );
    for task in mate_scene::scene_names() {
        let mut world = mate_world::open_world(&task, 1).unwrap();
        // A few ticks in, so bodies have settled where the physics put them.
        for _ in 0..5 {
            world.step(mate_proto::DEFAULT_PERIOD_SECS);
        }
        let state = world.world_state();
        let scene = world.scene().clone();
        let robots = world.robot_count().min(2) as u32;
        let mut serial = StereoRenderer::new(&scene, &robot, stereo, 1).unwrap();
        let mut pipelined = StereoRenderer::new(&scene, &robot, stereo, 2).unwrap();
        let mut encoder = JpegEncoder::new(80).unwrap();
        let views: Vec<_> = (0..frames)
            .map(|i| {
                let r = i as u32 % robots;
                (&state, r, serial.world_from_camera(&state, r).unwrap())
            })
            .collect();
        let primitives = serial.model().instances(&state).instances.len();
        let (mut serial_fps, mut piped_fps, mut encode_ms, mut jpeg_kb) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..repeats {
            for (renderer, out) in [
                (&mut serial, &mut serial_fps),
                (&mut pipelined, &mut piped_fps),
            ] {
                let start = Instant::now();
                renderer
                    .render_many(views.iter().cloned(), |image| {
                        let t = Instant::now();
                        let jpeg = encoder.encode(&image.rgba, image.width_px, image.height_px)?;
                        encode_ms.push(t.elapsed().as_secs_f64() * 1e3);
                        jpeg_kb.push(jpeg.len() as f64 / 1e3);
                        Ok(())
                    })
                    .unwrap();
                out.push(frames as f64 / start.elapsed().as_secs_f64());
            }
        }
        let (s, p) = (median(serial_fps), median(piped_fps));
        println!(
            "{task:>16}: {robots} robot(s), {primitives} primitives | serial {s:6.1} stereo fps | pipelined {p:6.1} stereo fps ({:.2}x) | encode {:.2} ms/frame, {:.0} KB | adapter {}",
            p / s,
            median(encode_ms),
            median(jpeg_kb),
            serial.adapter()
        );
    }
}
