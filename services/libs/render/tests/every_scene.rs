//! Every scene file renders from every robot's head camera: the view shows more than sky and
//! floor, and a robot the world does not publish is not drawn.

#![allow(clippy::unwrap_used)]

use mate_kinematics::RobotModel;
use mate_render::{SKY_RGB, SceneModel, StereoConfig, StereoRenderer};

#[test]
fn every_scene_renders_from_every_robots_head_camera() {
    let robot = RobotModel::builtin_g1().unwrap();
    let names = mate_scene::scene_names();
    assert!(!names.is_empty(), "no scene files found");
    let sky = SKY_RGB.map(|c| (c * 255.0).round() as i32);
    for task in names {
        let world = mate_world::open_world(&task, 3).unwrap();
        let state = world.world_state();
        let robots = SceneModel::robots_in(&state);
        assert_eq!(robots.len(), world.robot_count(), "{task}");
        let mut renderer =
            StereoRenderer::new(world.scene(), &robot, StereoConfig::default(), 2).unwrap();
        for r in robots {
            let image = renderer.render(&state, r).unwrap().unwrap();
            let (mut sky_px, mut other_px) = (0usize, 0usize);
            for px in image.rgba.chunks(4) {
                let rgb = [px[0], px[1], px[2]].map(i32::from);
                if (0..3).all(|k| (rgb[k] - sky[k]).abs() <= 1) {
                    sky_px += 1;
                } else {
                    other_px += 1;
                }
            }
            let total = (image.width_px * image.height_px) as usize;
            // Looking slightly down: mostly the scene below the horizon (a robot facing a wall,
            // as behind the hospital bed, sees no sky at all).
            assert!(sky_px < total / 2, "{task} robot {r}: {sky_px} sky pixels");
            assert!(other_px > total / 2, "{task} robot {r}");
        }
        // A robot index the world does not have gets no view.
        assert!(renderer.render(&state, 99).unwrap().is_none());
    }
}
