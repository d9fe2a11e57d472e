//! `mate.v1` samples as Foxglove's well-known schemas: the one conversion both the recorder (the
//! derived channels of an episode file) and the live bridge (`mate foxglove`) use, so a recording
//! and a running session show the same channels with the same schemas.
//!
//! | topic | schema | from |
//! |---|---|---|
//! | [`TF_TOPIC`] | `foxglove.FrameTransforms` | `world → {body}` of every body of a world state |
//! | [`SCENE_TOPIC`] | `foxglove.SceneUpdate` | the scene's static boxes, a marker on every object and articulated part |
//! | `/foxglove/robot/{r}/links` | `foxglove.SceneUpdate` | every link of robot `r` with its collision primitives, at its world pose (forward kinematics of the robot state) |
//! | `/foxglove/robot/{r}/tf` | `foxglove.FrameTransforms` | `world → robot{r}/{camera}/left_eye`, the optical frame of each camera's left eye |
//! | `/foxglove/robot/{r}/camera/{name}` | `foxglove.CompressedImage` (`jpeg`, `png`) or `foxglove.RawImage` | camera frames |
//! | `/foxglove/robot/{r}/camera/{name}/calibration` | `foxglove.CameraCalibration` | the camera's intrinsics |
//!
//! Everything here is a view: the `mate.v1` channels stay the source of truth. A message that
//! does not make a consistent view (non-finite poses, wrong joint counts, image sizes that do not
//! match the data) has none; nothing here panics, allocates or multiplies by what a message claims.

use foxglove::Encode;
use foxglove::messages as fg;
use mate_kinematics::{BODY_JOINTS, HAND_JOINTS, RobotModel, Shape};
use mate_proto::v1;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::borrow::Cow;

/// Transforms of every body of a world state.
pub const TF_TOPIC: &str = "/foxglove/tf";
/// Static boxes and object markers.
pub const SCENE_TOPIC: &str = "/foxglove/scene";

/// Largest image side a view is made for (pixels), as the recorder admits.
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;

/// `/foxglove/robot/{r}/links`.
pub fn links_topic(robot: u32) -> String {
    format!("/foxglove/robot/{robot}/links")
}

/// `/foxglove/robot/{r}/tf`.
pub fn robot_tf_topic(robot: u32) -> String {
    format!("/foxglove/robot/{robot}/tf")
}

/// `/foxglove/robot/{r}/camera/{name}`.
pub fn camera_topic(robot: u32, camera: &str) -> String {
    format!("/foxglove/robot/{robot}/camera/{camera}")
}

/// `/foxglove/robot/{r}/camera/{name}/calibration`.
pub fn calibration_topic(robot: u32, camera: &str) -> String {
    format!("/foxglove/robot/{robot}/camera/{camera}/calibration")
}

/// The optical frame of a camera's left eye (z along the view, x right, y down), which images
/// and calibrations name: `robot{r}/{camera}/left_eye`.
pub fn left_eye_frame(robot: u32, camera: &str) -> String {
    format!("robot{robot}/{camera}/left_eye")
}

/// One derived message: topic, schema name, schema data, payload.
#[derive(Debug, Clone)]
pub struct Derived {
    /// Topic (MCAP channel or WebSocket channel).
    pub topic: String,
    /// Foxglove schema name (e.g. `foxglove.FrameTransforms`).
    pub schema: String,
    /// The schema's FileDescriptorSet (protobuf encoding).
    pub schema_data: Cow<'static, [u8]>,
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
    // Sim time fits u32 seconds for 136 years; saturate rather than wrap beyond.
    let secs = u32::try_from(sim_nanos / 1_000_000_000).unwrap_or(u32::MAX);
    fg::Timestamp::new(secs, (sim_nanos % 1_000_000_000) as u32)
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> fg::Color {
    fg::Color { r, g, b, a }
}

fn color(kind: i32) -> fg::Color {
    match v1::BodyKind::try_from(kind) {
        Ok(v1::BodyKind::RobotLink) => rgba(0.2, 0.5, 0.9, 1.0),
        Ok(v1::BodyKind::Object) => rgba(0.9, 0.3, 0.2, 1.0),
        Ok(v1::BodyKind::Articulated) => rgba(0.9, 0.7, 0.2, 1.0),
        _ => rgba(0.6, 0.6, 0.6, 1.0),
    }
}

/// Robot colours by index: blue, orange, green, purple, then again.
fn robot_color(robot: u32) -> fg::Color {
    match robot % 4 {
        0 => rgba(0.25, 0.5, 0.9, 1.0),
        1 => rgba(0.95, 0.55, 0.2, 1.0),
        2 => rgba(0.3, 0.75, 0.35, 1.0),
        _ => rgba(0.6, 0.4, 0.8, 1.0),
    }
}

fn fg_vector(v: &Vector3<f64>) -> fg::Vector3 {
    fg::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn fg_pose(world_from_shape: &Isometry3<f64>) -> fg::Pose {
    let q = world_from_shape.rotation.quaternion();
    fg::Pose {
        position: Some(fg_vector(&world_from_shape.translation.vector)),
        orientation: Some(fg::Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

/// A wire pose as an isometry; `None` when missing, non-finite or with a zero quaternion.
fn isometry(pose: Option<&v1::Pose>) -> Option<Isometry3<f64>> {
    let pose = pose?;
    let p = pose.position_m.as_ref()?;
    let q = pose.orientation.as_ref()?;
    let values = [p.x, p.y, p.z, q.x, q.y, q.z, q.w];
    if !values.iter().all(|v| v.is_finite()) {
        return None;
    }
    let q = Quaternion::new(q.w, q.x, q.y, q.z);
    if q.norm() < 1e-9 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(p.x, p.y, p.z),
        UnitQuaternion::from_quaternion(q),
    ))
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
    derive(TF_TOPIC.into(), &fg::FrameTransforms { transforms })
}

/// The scene: static boxes in `world`, and one marker locked to the frame of each body that is
/// not a robot link (robots are drawn link by link from their states, [`RobotGeometry::links`]).
pub fn scene(world: &v1::WorldState, statics: &[v1::StaticBox]) -> Option<Derived> {
    let stamp = timestamp(world.sim_time_nanos);
    let mut entities: Vec<fg::SceneEntity> = statics
        .iter()
        .map(|s| fg::SceneEntity {
            timestamp: Some(stamp),
            frame_id: "world".into(),
            id: format!("static/{}", s.name),
            cubes: vec![fg::CubePrimitive {
                pose: Some(fg_pose(&Isometry3::translation(
                    s.center_x_m,
                    s.center_y_m,
                    s.center_z_m,
                ))),
                size: Some(fg::Vector3 {
                    x: 2.0 * s.half_x_m,
                    y: 2.0 * s.half_y_m,
                    z: 2.0 * s.half_z_m,
                }),
                color: Some(rgba(0.55, 0.55, 0.55, 1.0)),
            }],
            ..Default::default()
        })
        .collect();
    for b in &world.bodies {
        if b.kind == v1::BodyKind::RobotLink as i32 {
            continue;
        }
        let size = 0.12;
        entities.push(fg::SceneEntity {
            timestamp: Some(stamp),
            frame_id: b.name.clone(),
            id: format!("body/{}", b.name),
            frame_locked: true,
            spheres: vec![fg::SpherePrimitive {
                pose: Some(fg_pose(&Isometry3::identity())),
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
        SCENE_TOPIC.into(),
        &fg::SceneUpdate {
            deletions: Vec::new(),
            entities,
        },
    )
}

/// Bytes per pixel of the raw encodings a view is made for.
fn raw_bytes_per_pixel(format: &str) -> Option<u32> {
    match format {
        "mono8" | "8UC1" => Some(1),
        "mono16" | "16UC1" => Some(2),
        "rgb8" | "bgr8" => Some(3),
        "rgba8" | "bgra8" => Some(4),
        _ => None,
    }
}

/// A camera frame as a Foxglove image: `foxglove.CompressedImage` for `jpeg` and `png`,
/// `foxglove.RawImage` for raw encodings whose data is exactly `width × height` pixels. Frames
/// with sides out of bounds, empty data, or another format have no view.
pub fn image(frame: &v1::CameraFrame, sim_nanos: u64) -> Option<Derived> {
    if frame.width == 0
        || frame.height == 0
        || frame.width > MAX_IMAGE_SIDE_PX
        || frame.height > MAX_IMAGE_SIDE_PX
        || frame.data.is_empty()
    {
        return None;
    }
    let topic = camera_topic(frame.robot_index, &frame.camera);
    let frame_id = left_eye_frame(frame.robot_index, &frame.camera);
    match frame.format.as_str() {
        "jpeg" | "png" => derive(
            topic,
            &fg::CompressedImage {
                timestamp: Some(timestamp(sim_nanos)),
                frame_id,
                data: frame.data.clone().into(),
                format: frame.format.clone(),
            },
        ),
        raw => {
            let bytes_per_pixel = raw_bytes_per_pixel(raw)?;
            // Both sides are at most MAX_IMAGE_SIDE_PX: the products fit a u64.
            let step = u64::from(frame.width) * u64::from(bytes_per_pixel);
            if step * u64::from(frame.height) != frame.data.len() as u64 {
                return None;
            }
            derive(
                topic,
                &fg::RawImage {
                    timestamp: Some(timestamp(sim_nanos)),
                    frame_id,
                    width: frame.width,
                    height: frame.height,
                    encoding: raw.to_owned(),
                    step: u32::try_from(step).ok()?,
                    data: frame.data.clone().into(),
                },
            )
        }
    }
}

/// A stereo camera's calibration as Foxglove's: the frames of `robot/{r}/camera/{name}` hold the
/// two eyes side by side, so the calibrated image is the whole frame (`2 × eye_width_px` by
/// `eye_height_px`) with the left eye's pinhole intrinsics, whose pixels are the frame's left
/// half; no distortion. Foxglove draws one camera per image (it ignores a stereo `Tx`), so the
/// right eye is not described. Non-finite or non-positive focal lengths have no view.
pub fn calibration(calibration: &v1::CameraCalibration, sim_nanos: u64) -> Option<Derived> {
    let c = calibration;
    let finite = [c.fx_px, c.fy_px, c.cx_px, c.cy_px]
        .iter()
        .all(|v| v.is_finite());
    if !finite
        || c.fx_px <= 0.0
        || c.fy_px <= 0.0
        || c.eye_width_px == 0
        || c.eye_height_px == 0
        || c.eye_width_px > MAX_IMAGE_SIDE_PX
        || c.eye_height_px > MAX_IMAGE_SIDE_PX
    {
        return None;
    }
    let (fx, fy, cx, cy) = (c.fx_px, c.fy_px, c.cx_px, c.cy_px);
    derive(
        calibration_topic(c.robot_index, &c.camera),
        &fg::CameraCalibration {
            timestamp: Some(timestamp(sim_nanos)),
            frame_id: left_eye_frame(c.robot_index, &c.camera),
            width: 2 * c.eye_width_px,
            height: c.eye_height_px,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: vec![fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        },
    )
}

/// A robot's links and cameras, from its description file: what [`RobotGeometry::links`] draws.
#[derive(Debug, Clone)]
pub struct RobotGeometry {
    model: RobotModel,
    /// `camera_from_optical`: the MATE camera frame (x along the view, y left, z up) to the
    /// optical frame Foxglove expects (z along the view, x right, y down).
    camera_from_optical: UnitQuaternion<f64>,
}

/// Why a robot description gives no geometry.
#[derive(Debug, thiserror::Error)]
#[error("the robot description does not load")]
pub struct GeometryError(#[source] pub mate_kinematics::ModelError);

impl RobotGeometry {
    /// The geometry of a validated robot model.
    pub fn new(model: RobotModel) -> Self {
        // Columns: the optical axes in the camera frame. x_opt = -y, y_opt = -z, z_opt = x.
        let rotation = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        Self {
            model,
            camera_from_optical: UnitQuaternion::from_rotation_matrix(&rotation),
        }
    }

    /// The geometry of a scene: its first robot file (every robot of a scene uses it), or the
    /// built-in G1 when the scene names none.
    pub fn of_scene(scene: Option<&v1::SceneDescription>) -> Result<Self, GeometryError> {
        let model = match scene.and_then(|s| s.robot_files.first()) {
            Some(file) => RobotModel::from_toml_str(&file.text),
            None => RobotModel::builtin_g1(),
        };
        model.map(Self::new).map_err(GeometryError)
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// `world_from_link` of every link of a robot state (forward kinematics from its base pose
    /// and joint positions); `None` when the state's joint counts are not the model's or any
    /// value is not finite.
    fn world_from_links(&self, state: &v1::RobotState) -> Option<Vec<Isometry3<f64>>> {
        let world_from_base = isometry(state.world_from_base.as_ref())?;
        let q_body: [f64; BODY_JOINTS] =
            state.body_joint_position_rad.as_slice().try_into().ok()?;
        let q_hands: [f64; HAND_JOINTS] =
            state.hand_joint_position_rad.as_slice().try_into().ok()?;
        if !q_body.iter().chain(q_hands.iter()).all(|q| q.is_finite()) {
            return None;
        }
        let poses = self.model.forward(&q_body, &q_hands);
        Some(
            poses
                .base_from_links()
                .iter()
                .map(|base_from_link| world_from_base * base_from_link)
                .collect(),
        )
    }

    /// Robot `r`'s links at a state: on [`links_topic`] one `foxglove.SceneUpdate` with one
    /// entity per link (`robot{r}/{link}`, in `world`) holding that link's collision primitives
    /// at their world poses (a box is a cube, a cylinder a cylinder, a sphere a sphere, a capsule
    /// a cylinder with a sphere at each end: Foxglove has no capsule); and on [`robot_tf_topic`]
    /// the optical frame of each camera's left eye. Empty when the state has no consistent pose.
    pub fn links(&self, state: &v1::RobotState, sim_nanos: u64) -> Vec<Derived> {
        let Some(world_from_links) = self.world_from_links(state) else {
            return Vec::new();
        };
        let r = state.robot_index;
        let stamp = timestamp(sim_nanos);
        let color = robot_color(r);
        let entities = self
            .model
            .links()
            .iter()
            .zip(&world_from_links)
            .filter(|(link, _)| !link.collisions.is_empty())
            .map(|(link, world_from_link)| {
                let mut entity = fg::SceneEntity {
                    timestamp: Some(stamp),
                    frame_id: "world".into(),
                    id: format!("robot{r}/{}", link.name),
                    ..Default::default()
                };
                for collision in &link.collisions {
                    let world_from_shape = world_from_link * collision.link_from_shape;
                    push_shape(&mut entity, &collision.shape, &world_from_shape, color);
                }
                entity
            })
            .collect();
        let mut out: Vec<Derived> = derive(
            links_topic(r),
            &fg::SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        )
        .into_iter()
        .collect();
        let base_from_links = world_from_links;
        let transforms = self
            .model
            .cameras()
            .iter()
            .filter_map(|camera| {
                let frame = self.model.frames().get(camera.frame)?;
                let world_from_link = base_from_links.get(frame.link)?;
                let world_from_eye = world_from_link
                    * frame.link_from_frame
                    * Translation3::new(0.0, camera.stereo_baseline_m / 2.0, 0.0)
                    * self.camera_from_optical;
                let q = world_from_eye.rotation.quaternion();
                Some(fg::FrameTransform {
                    timestamp: Some(stamp),
                    parent_frame_id: "world".into(),
                    child_frame_id: left_eye_frame(r, &camera.name),
                    translation: Some(fg_vector(&world_from_eye.translation.vector)),
                    rotation: Some(fg::Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    }),
                })
            })
            .collect::<Vec<_>>();
        if !transforms.is_empty() {
            out.extend(derive(
                robot_tf_topic(r),
                &fg::FrameTransforms { transforms },
            ));
        }
        out
    }
}

fn push_shape(
    entity: &mut fg::SceneEntity,
    shape: &Shape,
    world_from_shape: &Isometry3<f64>,
    color: fg::Color,
) {
    let cylinder = |radius_m: f64, length_m: f64| fg::CylinderPrimitive {
        pose: Some(fg_pose(world_from_shape)),
        size: Some(fg::Vector3 {
            x: 2.0 * radius_m,
            y: 2.0 * radius_m,
            z: length_m,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: Some(color),
    };
    let sphere = |radius_m: f64, world_from_centre: &Isometry3<f64>| fg::SpherePrimitive {
        pose: Some(fg_pose(world_from_centre)),
        size: Some(fg::Vector3 {
            x: 2.0 * radius_m,
            y: 2.0 * radius_m,
            z: 2.0 * radius_m,
        }),
        color: Some(color),
    };
    match *shape {
        Shape::Box { half_extents_m } => entity.cubes.push(fg::CubePrimitive {
            pose: Some(fg_pose(world_from_shape)),
            size: Some(fg_vector(&(2.0 * half_extents_m))),
            color: Some(color),
        }),
        Shape::Cylinder { radius_m, length_m } => {
            entity.cylinders.push(cylinder(radius_m, length_m));
        }
        Shape::Sphere { radius_m } => entity.spheres.push(sphere(radius_m, world_from_shape)),
        Shape::Capsule { radius_m, length_m } => {
            entity.cylinders.push(cylinder(radius_m, length_m));
            for end in [-0.5, 0.5] {
                let world_from_cap = world_from_shape * Translation3::new(0.0, 0.0, end * length_m);
                entity.spheres.push(sphere(radius_m, &world_from_cap));
            }
        }
    }
}

/// A decoded `mate.v1` sample that has a Foxglove view.
#[derive(Debug, Clone, Copy)]
pub enum Source<'a> {
    /// `world/state`.
    WorldState(&'a v1::WorldState),
    /// `robot/{r}/state`.
    RobotState(&'a v1::RobotState),
    /// `robot/{r}/camera/{name}`.
    CameraFrame(&'a v1::CameraFrame),
    /// `robot/{r}/calibration/{name}`.
    CameraCalibration(&'a v1::CameraCalibration),
}

/// The Foxglove view of one episode, sample by sample: what the recorder writes beside the
/// `mate.v1` channels and what the live bridge serves.
#[derive(Debug, Clone)]
pub struct View {
    statics: Vec<v1::StaticBox>,
    geometry: Option<RobotGeometry>,
    scene_due: bool,
}

impl View {
    /// The view of an episode of `scene` (`None`: the scene is not known; robots are drawn as
    /// the built-in G1 and there are no static boxes).
    pub fn new(scene: Option<&v1::SceneDescription>) -> Self {
        Self {
            statics: scene.map(|s| s.static_boxes.clone()).unwrap_or_default(),
            geometry: RobotGeometry::of_scene(scene).ok(),
            scene_due: true,
        }
    }

    /// Whether robot links can be drawn (the scene's robot file loaded).
    pub fn has_geometry(&self) -> bool {
        self.geometry.is_some()
    }

    /// Writes [`SCENE_TOPIC`] again with the next world state (the live bridge does this now and
    /// then for clients that connect later; a recording has it once, at its first world state).
    pub fn repeat_scene(&mut self) {
        self.scene_due = true;
    }

    /// The derived messages of one sample logged at `log_time_nanos` (sim time).
    pub fn derive(&mut self, source: Source<'_>, log_time_nanos: u64) -> Vec<Derived> {
        match source {
            Source::WorldState(world) => {
                let mut out = Vec::new();
                if self.scene_due {
                    out.extend(scene(world, &self.statics));
                    self.scene_due = false;
                }
                out.extend(transforms(world));
                out
            }
            Source::RobotState(state) => self
                .geometry
                .as_ref()
                .map(|g| g.links(state, log_time_nanos))
                .unwrap_or_default(),
            Source::CameraFrame(frame) => image(frame, log_time_nanos).into_iter().collect(),
            Source::CameraCalibration(c) => calibration(c, log_time_nanos).into_iter().collect(),
        }
    }
}

#[cfg(test)]
mod tests;
