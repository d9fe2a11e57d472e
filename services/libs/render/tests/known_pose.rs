//! A known pose renders known pixels: a box placed in front of a robot's head camera shows in
//! each eye where the published intrinsics say, with its colour and shading, offset between the
//! eyes by the stereo disparity; the sky and the floor are where they must be.

#![allow(clippy::unwrap_used)]

use mate_kinematics::RobotModel;
use mate_proto::domain::pose;
use mate_proto::v1;
use mate_render::{
    Eye, JpegEncoder, SKY_RGB, StereoConfig, StereoRenderer, decode_rgb, object_color, shade,
};
use mate_scene::Scene;
use nalgebra::Point3;
use std::path::Path;

const SCENE: &str = r#"
[scene]
name = "probe"
description = "one box"
duration_secs = 5.0

[[object]]
name = "probe"
half_extents_m = [0.1, 0.1, 0.1]
mass_kg = 1.0
position_m = [1.0, 0.0, 1.0]

[[robot]]
role = "focal"
spawn_m = [0.0, 0.0]
"#;

fn world(robot: &RobotModel, box_at: Point3<f64>) -> v1::WorldState {
    v1::WorldState {
        tick: 7,
        bodies: vec![
            v1::BodyState {
                name: "robot0/pelvis".into(),
                kind: v1::BodyKind::RobotLink as i32,
                robot_index: Some(0),
                world_from_body: Some(pose(
                    [0.0, 0.0, robot.standing_base_height_m()],
                    [0.0, 0.0, 0.0, 1.0],
                )),
                ..Default::default()
            },
            v1::BodyState {
                name: "probe".into(),
                kind: v1::BodyKind::Object as i32,
                world_from_body: Some(pose([box_at.x, box_at.y, box_at.z], [0.0, 0.0, 0.0, 1.0])),
                ..Default::default()
            },
        ],
        ..Default::default()
    }
}

fn close(a: [u8; 3], b: [f64; 3], tolerance: f64) -> bool {
    a.iter()
        .zip(b)
        .all(|(a, b)| (f64::from(*a) - b * 255.0).abs() <= tolerance)
}

#[test]
fn box_in_front_of_the_head_camera_lands_where_the_intrinsics_say() {
    let scene = Scene::from_toml_str(SCENE, Path::new("probe.toml")).unwrap();
    let robot = RobotModel::builtin_g1().unwrap();
    let stereo = StereoConfig::default();
    let mut renderer = StereoRenderer::new(&scene, &robot, stereo, 2).unwrap();
    println!("adapter: {}", renderer.adapter());
    // Where the camera is, from the robot alone (no box yet).
    let world_from_camera = renderer
        .world_from_camera(&world(&robot, Point3::new(9.0, 9.0, -9.0)), 0)
        .unwrap();
    // The box 1 m ahead along the optical axis, between the eyes.
    let box_at = world_from_camera * Point3::new(1.0, 0.0, 0.0);
    let state = world(&robot, box_at);
    let image = renderer.render(&state, 0).unwrap().unwrap();
    assert_eq!((image.width_px, image.height_px), (1280, 480));
    assert_eq!(image.tick, 7);
    // The camera sees the box's -x face.
    let face = object_color("probe").map(|c| f64::from(c) * shade([-1.0, 0.0, 0.0]));
    let eye_u0 = |eye| match eye {
        Eye::Left => 0,
        Eye::Right => stereo.width_px,
    };
    let (u_left, v_left) = stereo
        .project(&world_from_camera, Eye::Left, &box_at)
        .unwrap();
    let (u_right, v_right) = stereo
        .project(&world_from_camera, Eye::Right, &box_at)
        .unwrap();
    let disparity_px = u_left - u_right;
    let k = stereo.intrinsics();
    // The box is 1 m along the optical axis but its -x face is nearer; disparity = fx·b/depth.
    assert!(
        disparity_px > 0.9 * k.fx_px * stereo.baseline_m,
        "{disparity_px}"
    );
    for (eye, u, v) in [(Eye::Left, u_left, v_left), (Eye::Right, u_right, v_right)] {
        let px = image.rgb(eye_u0(eye) + u.round() as u32, v.round() as u32);
        assert!(
            close(px, face, 3.0),
            "{eye:?}: box centre is {px:?}, expected {face:?}"
        );
        // The top row looks above the horizon: sky.
        let sky = image.rgb(eye_u0(eye) + 5, 0);
        assert!(close(sky, SKY_RGB, 1.0), "{eye:?}: top row is {sky:?}");
        // The bottom row looks at the floor (grey, darker than the sky), not the sky.
        let floor = image.rgb(eye_u0(eye) + 5, stereo.height_px - 1);
        assert!(
            !close(floor, SKY_RGB, 10.0),
            "{eye:?}: bottom row is {floor:?}"
        );
    }
    // A pixel on the box in the left eye, 45 px right of its centre, is off the box in the
    // right eye (the box is ~100 px wide, the disparity ~30 px): the eyes are not swapped.
    let u = (u_left + 45.0).round() as u32;
    let v = v_left.round() as u32;
    let left = image.rgb(u, v);
    let right = image.rgb(stereo.width_px + u, v);
    assert!(close(left, face, 3.0), "left eye at u={u}: {left:?}");
    assert!(!close(right, face, 20.0), "right eye at u={u}: {right:?}");
    // The JPEG of the frame decodes to the same picture (within compression error).
    let jpeg = JpegEncoder::new(90)
        .unwrap()
        .encode(&image.rgba, image.width_px, image.height_px)
        .unwrap();
    let (rgb, w, h) = decode_rgb(&jpeg).unwrap();
    assert_eq!((w, h), (1280, 480));
    let at = ((v_left.round() as u32 * w + u_left.round() as u32) * 3) as usize;
    let decoded = [rgb[at], rgb[at + 1], rgb[at + 2]];
    assert!(close(decoded, face, 12.0), "decoded {decoded:?}");
}

#[test]
fn same_world_renders_the_same_bytes() {
    let scene = Scene::from_toml_str(SCENE, Path::new("probe.toml")).unwrap();
    let robot = RobotModel::builtin_g1().unwrap();
    let mut a = StereoRenderer::new(&scene, &robot, StereoConfig::default(), 1).unwrap();
    let mut b = StereoRenderer::new(&scene, &robot, StereoConfig::default(), 3).unwrap();
    let worlds: Vec<_> = (0..5)
        .map(|i| world(&robot, Point3::new(1.0 + 0.1 * f64::from(i), 0.1, 1.0)))
        .collect();
    let mut first = Vec::new();
    let views = |r: &StereoRenderer| -> Vec<_> {
        worlds
            .iter()
            .map(|w| (w, 0, r.world_from_camera(w, 0).unwrap()))
            .collect()
    };
    let (va, vb) = (views(&a), views(&b));
    a.render_many(va, |img| {
        first.push(img);
        Ok(())
    })
    .unwrap();
    let mut second = Vec::new();
    b.render_many(vb, |img| {
        second.push(img);
        Ok(())
    })
    .unwrap();
    assert_eq!(first.len(), 5);
    assert!(first == second, "pipelined and serial renders differ");
    assert!(
        first[0] != first[4],
        "the box moved but the image did not change"
    );
}
