//! The episode as Foxglove sees it: derived channels in Foxglove's well-known schemas, so that a
//! recording opens as a 3-D scene without configuration.
//!
//! - `/foxglove/tf` (`foxglove.FrameTransforms`): `world → {body}` for every body of every world
//!   state (robot links `robot{r}/{link}`, objects, articulated parts);
//! - `/foxglove/scene` (`foxglove.SceneUpdate`): the static boxes of the scene in `world`, and a
//!   marker locked to every body frame;
//! - `/foxglove/robot/{r}/camera/{name}` (`foxglove.RawImage`): camera frames in raw encodings.
//!
//! These are views derived from the `mate.v1` channels at recording time; the `mate.v1` channels
//! stay the source of truth.

use foxglove::Encode;
use foxglove::messages as fg;
use mate_proto::v1;

/// One derived message: topic, schema name, schema data, payload.
pub struct Derived {
    /// MCAP topic.
    pub topic: String,
    /// Foxglove schema name (e.g. `foxglove.FrameTransforms`).
    pub schema: String,
    /// The schema's FileDescriptorSet.
    pub schema_data: std::borrow::Cow<'static, [u8]>,
    /// Encoded message.
    pub payload: Vec<u8>,
}

fn derive<M: Encode>(topic: String, message: &M) -> Option<Derived> {
    let schema = M::get_schema()?;
    let mut payload = Vec::with_capacity(message.encoded_len().unwrap_or(256));
    message.encode(&mut payload).ok()?;
    Some(Derived {
        topic,
        schema: schema.name,
        schema_data: schema.data,
        payload,
    })
}

fn timestamp(sim_nanos: u64) -> fg::Timestamp {
    fg::Timestamp::new(
        (sim_nanos / 1_000_000_000) as u32,
        (sim_nanos % 1_000_000_000) as u32,
    )
}

fn color(kind: i32) -> fg::Color {
    match v1::BodyKind::try_from(kind) {
        Ok(v1::BodyKind::RobotLink) => fg::Color {
            r: 0.2,
            g: 0.5,
            b: 0.9,
            a: 1.0,
        },
        Ok(v1::BodyKind::Object) => fg::Color {
            r: 0.9,
            g: 0.3,
            b: 0.2,
            a: 1.0,
        },
        Ok(v1::BodyKind::Articulated) => fg::Color {
            r: 0.9,
            g: 0.7,
            b: 0.2,
            a: 1.0,
        },
        _ => fg::Color {
            r: 0.6,
            g: 0.6,
            b: 0.6,
            a: 1.0,
        },
    }
}

/// Transforms of every body of a world state.
pub fn transforms(world: &v1::WorldState) -> Option<Derived> {
    let stamp = timestamp(world.sim_time_nanos);
    let transforms = world
        .bodies
        .iter()
        .filter_map(|b| {
            let pose = b.world_from_body.as_ref()?;
            let p = pose.position_m.as_ref()?;
            let q = pose.orientation.as_ref()?;
            Some(fg::FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: "world".into(),
                child_frame_id: b.name.clone(),
                translation: Some(fg::Vector3 {
                    x: p.x,
                    y: p.y,
                    z: p.z,
                }),
                rotation: Some(fg::Quaternion {
                    x: q.x,
                    y: q.y,
                    z: q.z,
                    w: q.w,
                }),
            })
        })
        .collect();
    derive("/foxglove/tf".into(), &fg::FrameTransforms { transforms })
}

/// The scene: static boxes in `world`, and one marker locked to each body's frame.
pub fn scene(world: &v1::WorldState, statics: &[v1::StaticBox]) -> Option<Derived> {
    let stamp = timestamp(world.sim_time_nanos);
    let identity = || fg::Pose {
        position: Some(fg::Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        orientation: Some(fg::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    };
    let mut entities: Vec<fg::SceneEntity> = statics
        .iter()
        .map(|s| fg::SceneEntity {
            timestamp: Some(stamp),
            frame_id: "world".into(),
            id: format!("static/{}", s.name),
            cubes: vec![fg::CubePrimitive {
                pose: Some(fg::Pose {
                    position: Some(fg::Vector3 {
                        x: s.center_x_m,
                        y: s.center_y_m,
                        z: s.center_z_m,
                    }),
                    orientation: Some(fg::Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    }),
                }),
                size: Some(fg::Vector3 {
                    x: 2.0 * s.half_x_m,
                    y: 2.0 * s.half_y_m,
                    z: 2.0 * s.half_z_m,
                }),
                color: Some(fg::Color {
                    r: 0.55,
                    g: 0.55,
                    b: 0.55,
                    a: 1.0,
                }),
            }],
            ..Default::default()
        })
        .collect();
    for b in &world.bodies {
        let size = if b.kind == v1::BodyKind::RobotLink as i32 {
            0.08
        } else {
            0.12
        };
        entities.push(fg::SceneEntity {
            timestamp: Some(stamp),
            frame_id: b.name.clone(),
            id: format!("body/{}", b.name),
            frame_locked: true,
            spheres: vec![fg::SpherePrimitive {
                pose: Some(identity()),
                size: Some(fg::Vector3 {
                    x: size,
                    y: size,
                    z: size,
                }),
                color: Some(color(b.kind)),
            }],
            ..Default::default()
        });
    }
    derive(
        "/foxglove/scene".into(),
        &fg::SceneUpdate {
            deletions: Vec::new(),
            entities,
        },
    )
}

/// A camera frame as a Foxglove image (raw encodings only; compressed frames keep their own
/// schema until the renderer publishes JPEG). A frame whose dimensions are out of bounds or do
/// not match its data has no view: nothing is multiplied or allocated by what it claims.
pub fn image(frame: &v1::CameraFrame, sim_nanos: u64) -> Option<Derived> {
    let bytes_per_pixel = crate::sample::raw_bytes_per_pixel(&frame.format)?;
    if !crate::sample::image_within_bounds(
        &frame.format,
        frame.width,
        frame.height,
        frame.data.len(),
    ) {
        return None;
    }
    // Within bounds: width <= MAX_IMAGE_SIDE_PX, so the row fits a u32.
    let step = frame
        .width
        .checked_mul(u32::try_from(bytes_per_pixel).ok()?)?;
    let image = fg::RawImage {
        timestamp: Some(timestamp(sim_nanos)),
        frame_id: format!("robot{}/{}", frame.robot_index, frame.camera),
        width: frame.width,
        height: frame.height,
        encoding: frame.format.clone(),
        step,
        data: frame.data.clone().into(),
    };
    derive(
        format!(
            "/foxglove/robot/{}/camera/{}",
            frame.robot_index, frame.camera
        ),
        &image,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use mate_proto::domain::pose;

    #[test]
    fn a_raw_image_claiming_a_huge_width_is_refused_not_an_overflow() {
        // A put on `robot/0/cmd` tagged as a camera frame used to reach here and panic the
        // writer thread on `width * 3`.
        for (format, width, height, data) in [
            ("rgb8", u32::MAX, 1, vec![0u8; 3]),
            ("rgb8", 1 << 31, 2, vec![]),
            ("mono8", 65_536, 65_536, vec![0u8; 16]),
            ("rgb8", 4, 4, vec![0u8; 47]),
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
    fn every_body_gets_a_transform_and_a_marker() {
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
        let tf = transforms(&world).expect("tf");
        assert_eq!(tf.schema, "foxglove.FrameTransforms");
        assert!(!tf.schema_data.is_empty());
        let statics = [v1::StaticBox {
            name: "table".into(),
            half_x_m: 0.5,
            half_y_m: 0.5,
            half_z_m: 0.4,
            ..Default::default()
        }];
        let scene = scene(&world, &statics).expect("scene");
        assert_eq!(scene.schema, "foxglove.SceneUpdate");
        let frame = v1::CameraFrame {
            format: "mono8".into(),
            width: 2,
            height: 1,
            data: vec![1, 2],
            ..Default::default()
        };
        assert_eq!(image(&frame, 0).expect("image").schema, "foxglove.RawImage");
        assert!(
            image(
                &v1::CameraFrame {
                    format: "jpeg".into(),
                    ..Default::default()
                },
                0
            )
            .is_none()
        );
    }
}
