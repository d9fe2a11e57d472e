//! A software raster of the world seen from above, centred on one robot and turned to its
//! heading: the renderer pool's minimal view until the wgpu stereo renderer lands. One byte per
//! pixel: floor 40, static geometry 120, objects 200, robots 255.

use mate_proto::v1;

/// Image side (pixels).
pub const SIZE_PX: u32 = 96;
/// Metres per pixel: the image covers 6 m × 6 m around the robot.
pub const M_PER_PX: f64 = 6.0 / SIZE_PX as f64;

fn yaw_of(q: &v1::Quat) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// Renders the overview of robot `robot` (its base at the centre, its heading up).
pub fn overview(world: &v1::WorldState, statics: &[v1::StaticBox], robot: u32) -> Option<Vec<u8>> {
    let base = world.bodies.iter().find(|b| b.robot_index == Some(robot))?;
    let pose = base.world_from_body.as_ref()?;
    let centre = pose.position_m.as_ref()?;
    let yaw = yaw_of(pose.orientation.as_ref()?);
    let (s, c) = yaw.sin_cos();
    let n = SIZE_PX as usize;
    let mut image = vec![40_u8; n * n];
    // Pixel (u, v) -> world: u to the robot's right, v forward (up in the image).
    let to_world = |u: usize, v: usize| -> (f64, f64) {
        let right = (u as f64 + 0.5 - n as f64 / 2.0) * M_PER_PX;
        let forward = (n as f64 / 2.0 - v as f64 - 0.5) * M_PER_PX;
        (
            centre.x + c * forward + s * right,
            centre.y + s * forward - c * right,
        )
    };
    for v in 0..n {
        for u in 0..n {
            let (x, y) = to_world(u, v);
            let mut value = 40;
            if statics.iter().any(|b| {
                (x - b.center_x_m).abs() <= b.half_x_m && (y - b.center_y_m).abs() <= b.half_y_m
            }) {
                value = 120;
            }
            for body in &world.bodies {
                let Some(p) = body
                    .world_from_body
                    .as_ref()
                    .and_then(|p| p.position_m.as_ref())
                else {
                    continue;
                };
                let radius = if body.kind == v1::BodyKind::RobotLink as i32 {
                    0.2
                } else {
                    0.12
                };
                if (x - p.x).hypot(y - p.y) <= radius {
                    value = if body.kind == v1::BodyKind::RobotLink as i32 {
                        255
                    } else {
                        200
                    };
                }
            }
            image[v * n + u] = value;
        }
    }
    Some(image)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use mate_proto::domain::pose;

    fn body(name: &str, kind: v1::BodyKind, robot: Option<u32>, x: f64, y: f64) -> v1::BodyState {
        v1::BodyState {
            name: name.into(),
            kind: kind as i32,
            robot_index: robot,
            world_from_body: Some(pose([x, y, 0.5], [0.0, 0.0, 0.0, 1.0])),
            ..Default::default()
        }
    }

    #[test]
    fn robot_at_centre_and_object_ahead_is_above_it() {
        let world = v1::WorldState {
            bodies: vec![
                body("robot0/pelvis", v1::BodyKind::RobotLink, Some(0), 1.0, 1.0),
                body("crate", v1::BodyKind::Object, None, 2.0, 1.0),
            ],
            ..Default::default()
        };
        let img = overview(&world, &[], 0).unwrap();
        let n = SIZE_PX as usize;
        assert_eq!(img[(n / 2) * n + n / 2], 255);
        // 1 m ahead (x+, the robot's heading) is 16 px up.
        assert_eq!(img[(n / 2 - 16) * n + n / 2], 200);
        assert_eq!(img[(n / 2 + 16) * n + n / 2], 40);
        assert!(overview(&world, &[], 3).is_none());
    }
}
