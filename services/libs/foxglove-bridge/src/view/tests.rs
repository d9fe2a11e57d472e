//! Tests of the Foxglove view: schemas, link primitives, calibration and transforms.

use super::*;
use foxglove::Decode;
use mate_proto::domain::pose;

fn standing_state(robot: u32, model: &RobotModel) -> v1::RobotState {
    v1::RobotState {
        robot_index: robot,
        world_from_base: Some(pose([1.0, 2.0, 0.78], [0.0, 0.0, 0.0, 1.0])),
        body_joint_position_rad: model.default_body().to_vec(),
        hand_joint_position_rad: model.default_hands().to_vec(),
        ..Default::default()
    }
}

#[test]
fn a_raw_image_claiming_a_huge_width_is_refused_not_an_overflow() {
    for (format, width, height, data) in [
        ("rgb8", u32::MAX, 1, vec![0u8; 3]),
        ("rgb8", 1 << 31, 2, vec![]),
        ("mono8", 65_536, 65_536, vec![0u8; 16]),
        ("rgb8", 4, 4, vec![0u8; 47]),
        ("jpeg", 0, 4, vec![0xff, 0xd8]),
        ("jpeg", 4, 4, vec![]),
        ("tiff", 1, 1, vec![0]),
    ] {
        let frame = v1::CameraFrame {
            format: format.into(),
            width,
            height,
            data,
            ..Default::default()
        };
        assert!(image(&frame, 0).is_none(), "{format} {width}x{height}");
    }
}

#[test]
fn jpeg_frames_are_compressed_images_and_raw_frames_raw_images() {
    let jpeg = v1::CameraFrame {
        robot_index: 1,
        camera: "head_camera".into(),
        format: "jpeg".into(),
        width: 32,
        height: 16,
        data: vec![0xff, 0xd8, 0xff, 0xd9],
        ..Default::default()
    };
    let d = image(&jpeg, 1_500_000_000).expect("view");
    assert_eq!(d.schema, "foxglove.CompressedImage");
    assert_eq!(d.topic, "/foxglove/robot/1/camera/head_camera");
    let decoded = fg::CompressedImage::decode(d.payload.as_slice()).expect("decodes");
    assert_eq!(decoded.format, "jpeg");
    assert_eq!(decoded.frame_id, "robot1/head_camera/left_eye");
    assert_eq!(&decoded.data[..], &jpeg.data[..]);
    let raw = v1::CameraFrame {
        format: "mono8".into(),
        width: 2,
        height: 1,
        data: vec![1, 2],
        ..Default::default()
    };
    assert_eq!(image(&raw, 0).expect("raw").schema, "foxglove.RawImage");
}

#[test]
fn a_calibration_describes_the_side_by_side_frame_with_the_left_eye() {
    let c = v1::CameraCalibration {
        robot_index: 0,
        camera: "head_camera".into(),
        eye_width_px: 320,
        eye_height_px: 240,
        fx_px: 200.0,
        fy_px: 200.0,
        cx_px: 159.5,
        cy_px: 119.5,
        baseline_m: 0.06,
        ..Default::default()
    };
    let d = calibration(&c, 0).expect("view");
    assert_eq!(d.schema, "foxglove.CameraCalibration");
    assert_eq!(d.topic, "/foxglove/robot/0/camera/head_camera/calibration");
    let decoded = fg::CameraCalibration::decode(d.payload.as_slice()).expect("decodes");
    assert_eq!((decoded.width, decoded.height), (640, 240));
    assert_eq!(decoded.k[0], 200.0);
    assert_eq!(decoded.k[2], 159.5);
    assert_eq!(decoded.p.len(), 12);
    for bad in [
        v1::CameraCalibration {
            fx_px: f64::NAN,
            ..c.clone()
        },
        v1::CameraCalibration {
            eye_width_px: 0,
            ..c.clone()
        },
        v1::CameraCalibration {
            fy_px: 0.0,
            ..c.clone()
        },
    ] {
        assert!(calibration(&bad, 0).is_none());
    }
}

#[test]
fn every_link_of_the_g1_is_drawn_with_its_primitives_at_its_world_pose() {
    let geometry = RobotGeometry::of_scene(None).expect("built-in G1");
    let model = geometry.model().clone();
    let state = standing_state(1, &model);
    let derived = geometry.links(&state, 20_000_000);
    assert_eq!(derived.len(), 2, "links and camera frames");
    assert_eq!(derived[0].topic, "/foxglove/robot/1/links");
    assert_eq!(derived[0].schema, "foxglove.SceneUpdate");
    let update = fg::SceneUpdate::decode(derived[0].payload.as_slice()).expect("decodes");
    let with_shapes = model
        .links()
        .iter()
        .filter(|l| !l.collisions.is_empty())
        .count();
    assert_eq!(update.entities.len(), with_shapes);
    for (entity, link) in update
        .entities
        .iter()
        .zip(model.links().iter().filter(|l| !l.collisions.is_empty()))
    {
        assert_eq!(entity.id, format!("robot1/{}", link.name));
        assert_eq!(entity.frame_id, "world");
        let expected: usize = link
            .collisions
            .iter()
            .map(|c| match c.shape {
                Shape::Capsule { .. } => 3,
                _ => 1,
            })
            .sum();
        let drawn = entity.cubes.len() + entity.cylinders.len() + entity.spheres.len();
        assert_eq!(drawn, expected, "{}", link.name);
    }
    // The pelvis box sits at the base pose plus its offset in the pelvis frame.
    let pelvis = &update.entities[0];
    assert_eq!(pelvis.id, "robot1/pelvis");
    let p = pelvis.cubes[0]
        .pose
        .as_ref()
        .and_then(|p| p.position)
        .expect("pose");
    assert!((p.x - 1.0).abs() < 1e-9 && (p.y - 2.0).abs() < 1e-9);
    assert!((p.z - (0.78 - 0.06)).abs() < 1e-9, "{p:?}");
    // Feet are below the pelvis: the legs follow the joint positions, not only the base.
    let lowest = update
        .entities
        .iter()
        .flat_map(|e| e.cubes.iter().filter_map(|c| c.pose.as_ref()?.position))
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    assert!(lowest < 0.2, "lowest box at {lowest} m");
    let tf = fg::FrameTransforms::decode(derived[1].payload.as_slice()).expect("tf");
    assert_eq!(
        tf.transforms[0].child_frame_id,
        "robot1/head_camera/left_eye"
    );
}

#[test]
fn a_state_without_a_consistent_pose_draws_nothing() {
    let geometry = RobotGeometry::of_scene(None).expect("built-in G1");
    let model = geometry.model().clone();
    let mut short = standing_state(0, &model);
    short.body_joint_position_rad.pop();
    let mut nan = standing_state(0, &model);
    nan.hand_joint_position_rad[3] = f64::NAN;
    let mut no_base = standing_state(0, &model);
    no_base.world_from_base = Some(pose([0.0; 3], [0.0; 4]));
    for state in [short, nan, no_base, v1::RobotState::default()] {
        assert!(geometry.links(&state, 0).is_empty());
    }
}

#[test]
fn the_scene_is_written_once_and_draws_no_robot_link_marker() {
    let world = v1::WorldState {
        sim_time_nanos: 1_500_000_000,
        bodies: vec![
            v1::BodyState {
                name: "robot0/pelvis".into(),
                kind: v1::BodyKind::RobotLink as i32,
                world_from_body: Some(pose([1.0, 2.0, 0.7], [0.0, 0.0, 0.0, 1.0])),
                ..Default::default()
            },
            v1::BodyState {
                name: "crate".into(),
                kind: v1::BodyKind::Object as i32,
                world_from_body: Some(pose([3.0, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0])),
                ..Default::default()
            },
        ],
        ..Default::default()
    };
    let scene = v1::SceneDescription {
        static_boxes: vec![v1::StaticBox {
            name: "table".into(),
            half_x_m: 0.5,
            half_y_m: 0.5,
            half_z_m: 0.4,
            ..Default::default()
        }],
        ..Default::default()
    };
    let mut view = View::new(Some(&scene));
    assert!(view.has_geometry());
    let first = view.derive(Source::WorldState(&world), 0);
    let topics: Vec<&str> = first.iter().map(|d| d.topic.as_str()).collect();
    assert_eq!(topics, [SCENE_TOPIC, TF_TOPIC]);
    let update = fg::SceneUpdate::decode(first[0].payload.as_slice()).expect("scene");
    let ids: Vec<&str> = update.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["static/table", "body/crate"]);
    let tf = fg::FrameTransforms::decode(first[1].payload.as_slice()).expect("tf");
    assert_eq!(tf.transforms.len(), 2);
    let second = view.derive(Source::WorldState(&world), 20_000_000);
    assert_eq!(second.len(), 1, "the scene once");
    view.repeat_scene();
    assert_eq!(view.derive(Source::WorldState(&world), 40_000_000).len(), 2);
}
