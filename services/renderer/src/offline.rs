//! Offline re-render leases: the frames of one chunk of a `mate render` job, what a worker needs
//! to render them without any state of its own, and the one chunk renderer both the thread mode
//! of `mate render` and the pool's workers run, so that the two give the same bytes.
//!
//! A [`Lease`] is the validated domain form of the wire `RenderLease` ([`Lease::try_from`]
//! refuses every field that cannot render: a scene name that is a path, a camera that does not
//! fit a GPU, a non-finite pose, a frame whose tick has no world state). [`wire_lease`] builds the
//! wire form on the coordinator's side.

use mate_kinematics::RobotModel;
use mate_proto::v1;
use mate_render::{Appearance, JpegEncoder, Mount, RenderError, StereoConfig, StereoRenderer};
use mate_scene::Scene;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::collections::{BTreeMap, BTreeSet};

/// Most cameras one lease may carry.
pub const MAX_CAMERAS: usize = 16;
/// Most frames one lease may carry.
pub const MAX_FRAMES: usize = 1024;
/// Most megapixels (both eyes) one lease may ask for, so that a lease cannot exhaust memory.
pub const MAX_LEASE_MEGAPIXELS: f64 = 2048.0;
/// Frames rendered between two looks at the live streams (see [`ChunkRenderer::render`]).
pub const FRAMES_BETWEEN_BREAKS: usize = 4;

/// One camera of a re-render.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineCamera {
    /// Channel name (`/robot/{r}/camera/{name}`).
    pub name: String,
    /// Robot frame or link it is fixed to.
    pub mount: String,
    /// Position in the mount frame (m).
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw in the mount frame (rad).
    pub rpy_rad: [f64; 3],
    /// Image size, field of view, baseline and clipping.
    pub stereo: StereoConfig,
}

/// What every frame of a job shares: scene, cameras, colours and encoder settings.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineSetup {
    /// Scene file name under `sim-scenes/` (no path, no extension).
    pub scene: String,
    /// SHA-256 (hex) of the scene file the coordinator loaded.
    pub scene_sha256: String,
    /// The cameras, indexed by [`FrameJob::camera`].
    pub cameras: Vec<OfflineCamera>,
    /// Colours.
    pub appearance: Appearance,
    /// JPEG quality (1–100).
    pub jpeg_quality: i32,
}

/// One frame to render: robot `robot`'s camera `camera` at tick `tick`. Ordered by (tick,
/// camera, robot), the order of the output file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct FrameJob {
    /// Tick of the world state shown.
    pub tick: u64,
    /// Camera index into [`OfflineSetup::cameras`].
    pub camera: usize,
    /// Robot index.
    pub robot: u32,
}

/// One encoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedFrame {
    /// The frame it answers.
    pub job: FrameJob,
    /// Width of the side-by-side image (pixels, both eyes).
    pub width_px: u32,
    /// Height (pixels).
    pub height_px: u32,
    /// The JPEG.
    pub jpeg: Vec<u8>,
}

/// A validated lease: a chunk of a job.
#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    /// The coordinator's job id.
    pub job_id: String,
    /// The chunk's index in the job.
    pub chunk: u64,
    /// Scene, cameras, colours.
    pub setup: OfflineSetup,
    /// The frames, in (tick, camera, robot) order.
    pub frames: Vec<FrameJob>,
    /// The world state of every tick the frames show.
    pub worlds: BTreeMap<u64, v1::WorldState>,
}

/// Why a lease cannot be rendered.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// A field of the lease is missing or out of range.
    #[error("invalid lease: {0}")]
    Invalid(String),
    /// The lease's scene does not load here.
    #[error("cannot load scene `{scene}`")]
    Scene {
        /// The scene name.
        scene: String,
        /// Why.
        #[source]
        source: mate_scene::SceneError,
    },
    /// This worker's scene file differs from the coordinator's.
    #[error("scene `{scene}` here has SHA-256 {here}, the lease asks for {wanted}")]
    SceneMismatch {
        /// The scene name.
        scene: String,
        /// The hash of the file here.
        here: String,
        /// The hash in the lease.
        wanted: String,
    },
    /// The built-in robot file does not load.
    #[error("cannot load the robot model")]
    Robot(#[source] mate_kinematics::ModelError),
    /// A camera's mount is not a frame or link of the robot.
    #[error("camera `{camera}`: the robot has no frame or link `{mount}`")]
    NoMount {
        /// Camera name.
        camera: String,
        /// The missing mount.
        mount: String,
    },
    /// The renderer or the encoder failed.
    #[error("rendering failed")]
    Render(#[from] RenderError),
}

fn invalid(message: impl Into<String>) -> OfflineError {
    OfflineError::Invalid(message.into())
}

fn rgb_from_wire(rgb: &v1::Rgb) -> [f32; 3] {
    [rgb.r, rgb.g, rgb.b]
}

fn rgb_to_wire(rgb: &[f32; 3]) -> v1::Rgb {
    v1::Rgb {
        r: rgb[0],
        g: rgb[1],
        b: rgb[2],
    }
}

fn finite_pose(pose: Option<&v1::Pose>) -> bool {
    pose.is_some_and(|p| {
        let (Some(t), Some(q)) = (p.position_m.as_ref(), p.orientation.as_ref()) else {
            return false;
        };
        let values = [t.x, t.y, t.z, q.x, q.y, q.z, q.w];
        values.iter().all(|v| v.is_finite())
            && (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt() > 1e-9
    })
}

impl TryFrom<&v1::RenderCamera> for OfflineCamera {
    type Error = OfflineError;

    fn try_from(c: &v1::RenderCamera) -> Result<Self, OfflineError> {
        mate_keyspace::check_id("camera name", &c.name).map_err(|e| invalid(e.to_string()))?;
        if c.mount.is_empty() || c.mount.len() > 128 {
            return Err(invalid(format!("camera `{}`: bad mount", c.name)));
        }
        let xyz_m = [c.x_m, c.y_m, c.z_m];
        let rpy_rad = [c.roll_rad, c.pitch_rad, c.yaw_rad];
        if xyz_m.iter().chain(&rpy_rad).any(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "camera `{}`: position and orientation must be finite",
                c.name
            )));
        }
        let stereo = StereoConfig {
            width_px: c.width_px,
            height_px: c.height_px,
            horizontal_fov_rad: c.horizontal_fov_rad,
            baseline_m: c.baseline_m,
            near_m: c.near_m,
            far_m: c.far_m,
        };
        if let Some(problem) = stereo.problem() {
            return Err(invalid(format!("camera `{}`: {problem}", c.name)));
        }
        Ok(Self {
            name: c.name.clone(),
            mount: c.mount.clone(),
            xyz_m,
            rpy_rad,
            stereo,
        })
    }
}

impl From<&OfflineCamera> for v1::RenderCamera {
    fn from(c: &OfflineCamera) -> Self {
        Self {
            name: c.name.clone(),
            mount: c.mount.clone(),
            x_m: c.xyz_m[0],
            y_m: c.xyz_m[1],
            z_m: c.xyz_m[2],
            roll_rad: c.rpy_rad[0],
            pitch_rad: c.rpy_rad[1],
            yaw_rad: c.rpy_rad[2],
            width_px: c.stereo.width_px,
            height_px: c.stereo.height_px,
            horizontal_fov_rad: c.stereo.horizontal_fov_rad,
            baseline_m: c.stereo.baseline_m,
            near_m: c.stereo.near_m,
            far_m: c.stereo.far_m,
        }
    }
}

/// The wire form of `appearance`.
pub fn appearance_to_wire(a: &Appearance) -> v1::RenderAppearance {
    v1::RenderAppearance {
        sky_rgb: a.sky_rgb.as_ref().map(rgb_to_wire),
        floor_rgb: a.floor_rgb.as_ref().map(rgb_to_wire),
        static_rgb: a.static_rgb.as_ref().map(rgb_to_wire),
        robot_rgb: a.robot_rgb.iter().map(rgb_to_wire).collect(),
        // A BTreeMap iterates sorted, so the wire form is the same every time.
        colors: a
            .colors
            .iter()
            .map(|(name, rgb)| v1::NamedRgb {
                name: name.clone(),
                rgb: Some(rgb_to_wire(rgb)),
            })
            .collect(),
    }
}

fn appearance_from_wire(a: &v1::RenderAppearance) -> Result<Appearance, OfflineError> {
    let mut colors = BTreeMap::new();
    for c in &a.colors {
        if c.name.is_empty() || c.name.len() > 128 {
            return Err(invalid("appearance: bad colour name"));
        }
        let rgb = c
            .rgb
            .as_ref()
            .ok_or_else(|| invalid(format!("appearance: colour `{}` has no rgb", c.name)))?;
        if colors.insert(c.name.clone(), rgb_from_wire(rgb)).is_some() {
            return Err(invalid(format!("appearance: colour `{}` twice", c.name)));
        }
    }
    let appearance = Appearance {
        sky_rgb: a.sky_rgb.as_ref().map(rgb_from_wire),
        floor_rgb: a.floor_rgb.as_ref().map(rgb_from_wire),
        static_rgb: a.static_rgb.as_ref().map(rgb_from_wire),
        robot_rgb: a.robot_rgb.iter().map(rgb_from_wire).collect(),
        colors,
    };
    // `problem` refuses anything outside [0, 1], NaN included.
    match appearance.problem() {
        Some(problem) => Err(invalid(format!("appearance: {problem}"))),
        None => Ok(appearance),
    }
}

impl TryFrom<v1::RenderLease> for Lease {
    type Error = OfflineError;

    fn try_from(wire: v1::RenderLease) -> Result<Self, OfflineError> {
        mate_keyspace::check_id("job id", &wire.job_id).map_err(|e| invalid(e.to_string()))?;
        // A scene is named, never given as a path: a lease must not make a worker read files.
        mate_keyspace::check_id("scene name", &wire.scene).map_err(|e| invalid(e.to_string()))?;
        if wire.scene_sha256.len() != 64
            || !wire.scene_sha256.bytes().all(|b| b.is_ascii_hexdigit())
        {
            return Err(invalid("scene_sha256 is not a SHA-256 in hex"));
        }
        if wire.cameras.is_empty() || wire.cameras.len() > MAX_CAMERAS {
            return Err(invalid(format!(
                "{} cameras (1 to {MAX_CAMERAS})",
                wire.cameras.len()
            )));
        }
        let cameras = wire
            .cameras
            .iter()
            .map(OfflineCamera::try_from)
            .collect::<Result<Vec<_>, _>>()?;
        let mut names = BTreeSet::new();
        if !cameras.iter().all(|c| names.insert(c.name.as_str())) {
            return Err(invalid("two cameras with one name"));
        }
        let appearance = appearance_from_wire(&wire.appearance.unwrap_or_default())?;
        if !(1..=100).contains(&wire.jpeg_quality) {
            return Err(invalid(format!(
                "jpeg_quality {} (1 to 100)",
                wire.jpeg_quality
            )));
        }
        if wire.frames.is_empty() || wire.frames.len() > MAX_FRAMES {
            return Err(invalid(format!(
                "{} frames (1 to {MAX_FRAMES})",
                wire.frames.len()
            )));
        }
        let mut worlds = BTreeMap::new();
        for world in wire.worlds {
            if let Some(body) = world
                .bodies
                .iter()
                .find(|b| !finite_pose(b.world_from_body.as_ref()))
            {
                return Err(invalid(format!(
                    "tick {}: body `{}` has no finite pose",
                    world.tick, body.name
                )));
            }
            let tick = world.tick;
            if worlds.insert(tick, world).is_some() {
                return Err(invalid(format!("tick {tick}: two world states")));
            }
        }
        let mut frames = Vec::with_capacity(wire.frames.len());
        let mut megapixels = 0.0;
        for f in &wire.frames {
            let camera = f.camera_index as usize;
            let Some(spec) = cameras.get(camera) else {
                return Err(invalid(format!("frame of camera {camera}: no such camera")));
            };
            if !worlds.contains_key(&f.tick) {
                return Err(invalid(format!("frame of tick {}: no world state", f.tick)));
            }
            let job = FrameJob {
                tick: f.tick,
                camera,
                robot: f.robot_index,
            };
            if frames.last().is_some_and(|last| *last >= job) {
                return Err(invalid("frames not in strict (tick, camera, robot) order"));
            }
            frames.push(job);
            megapixels +=
                2.0 * f64::from(spec.stereo.width_px) * f64::from(spec.stereo.height_px) / 1e6;
        }
        if megapixels > MAX_LEASE_MEGAPIXELS {
            return Err(invalid(format!(
                "{megapixels:.0} megapixels (at most {MAX_LEASE_MEGAPIXELS})"
            )));
        }
        Ok(Self {
            job_id: wire.job_id,
            chunk: wire.chunk,
            setup: OfflineSetup {
                scene: wire.scene,
                scene_sha256: wire.scene_sha256,
                cameras,
                appearance,
                jpeg_quality: wire.jpeg_quality,
            },
            frames,
            worlds,
        })
    }
}

/// The wire lease of chunk `chunk` of job `job_id`: `frames` and the world states they show.
pub fn wire_lease(
    job_id: &str,
    chunk: u64,
    setup: &OfflineSetup,
    frames: &[FrameJob],
    worlds: &BTreeMap<u64, v1::WorldState>,
) -> v1::RenderLease {
    let ticks: BTreeSet<u64> = frames.iter().map(|f| f.tick).collect();
    v1::RenderLease {
        job_id: job_id.to_owned(),
        chunk,
        scene: setup.scene.clone(),
        scene_sha256: setup.scene_sha256.clone(),
        cameras: setup.cameras.iter().map(v1::RenderCamera::from).collect(),
        appearance: Some(appearance_to_wire(&setup.appearance)),
        jpeg_quality: setup.jpeg_quality,
        frames: frames
            .iter()
            .map(|f| v1::RenderFrameJob {
                tick: f.tick,
                camera_index: f.camera as u32,
                robot_index: f.robot,
            })
            .collect(),
        worlds: ticks
            .iter()
            .filter_map(|t| worlds.get(t).cloned())
            .collect(),
    }
}

impl From<&RenderedFrame> for v1::RenderedFrame {
    fn from(f: &RenderedFrame) -> Self {
        Self {
            tick: f.job.tick,
            camera_index: f.job.camera as u32,
            robot_index: f.job.robot,
            width_px: f.width_px,
            height_px: f.height_px,
            jpeg: f.jpeg.clone(),
        }
    }
}

/// The frames of a worker's reply, checked against the lease they answer: the lease's frames
/// (or some of them, a robot absent from its world state being left out) in its order, each of
/// its camera's size, none empty.
pub fn frames_from_reply(
    reply: &v1::RenderedChunk,
    lease_frames: &[FrameJob],
    setup: &OfflineSetup,
) -> Result<Vec<RenderedFrame>, OfflineError> {
    let mut wanted = lease_frames.iter();
    let mut out = Vec::with_capacity(reply.frames.len());
    for f in &reply.frames {
        let job = FrameJob {
            tick: f.tick,
            camera: f.camera_index as usize,
            robot: f.robot_index,
        };
        // Advance through the lease's frames: the reply's must be a subsequence of them.
        if !wanted.by_ref().any(|w| *w == job) {
            return Err(invalid(format!("reply frame {job:?} is not in the lease")));
        }
        let spec = &setup.cameras[job.camera];
        if (f.width_px, f.height_px) != (2 * spec.stereo.width_px, spec.stereo.height_px)
            || f.jpeg.is_empty()
        {
            return Err(invalid(format!("reply frame {job:?} has the wrong size")));
        }
        out.push(RenderedFrame {
            job,
            width_px: f.width_px,
            height_px: f.height_px,
            jpeg: f.jpeg.clone(),
        });
    }
    Ok(out)
}

fn rpy(r: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(r[0], r[1], r[2])
}

/// The renderers (one per camera, each with its own device) and the encoder of one setup.
pub struct ChunkRenderer {
    setup: OfflineSetup,
    renderers: Vec<StereoRenderer>,
    mounts: Vec<Mount>,
    encoder: JpegEncoder,
}

impl std::fmt::Debug for ChunkRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ChunkRenderer")
            .field("setup", &self.setup)
            .finish_non_exhaustive()
    }
}

impl ChunkRenderer {
    /// Renderers of `setup` for `scene` (already loaded and checked) with robots of `robot`.
    pub fn new(
        setup: &OfflineSetup,
        scene: &Scene,
        robot: &RobotModel,
    ) -> Result<Self, OfflineError> {
        let mut renderers = Vec::new();
        let mut mounts = Vec::new();
        for spec in &setup.cameras {
            // Two slots: the next view renders while this one is read back and encoded.
            let r =
                StereoRenderer::with_appearance(scene, robot, spec.stereo, &setup.appearance, 2)?;
            let offset = nalgebra::Isometry3::from_parts(
                Translation3::new(spec.xyz_m[0], spec.xyz_m[1], spec.xyz_m[2]),
                rpy(spec.rpy_rad),
            );
            let mount: Mount =
                r.mount_on(&spec.mount, offset)
                    .ok_or_else(|| OfflineError::NoMount {
                        camera: spec.name.clone(),
                        mount: spec.mount.clone(),
                    })?;
            renderers.push(r);
            mounts.push(mount);
        }
        let encoder = JpegEncoder::new(setup.jpeg_quality)?;
        Ok(Self {
            setup: setup.clone(),
            renderers,
            mounts,
            encoder,
        })
    }

    /// Loads `setup`'s scene (refusing a file other than the coordinator's) and the built-in
    /// robot, and builds the renderers: what a pool worker does for a lease of a new setup.
    pub fn load(setup: &OfflineSetup) -> Result<Self, OfflineError> {
        let scene = mate_scene::load_scene(&setup.scene).map_err(|source| OfflineError::Scene {
            scene: setup.scene.clone(),
            source,
        })?;
        let here = mate_scene::scene_sha256(&scene);
        if here != setup.scene_sha256 {
            return Err(OfflineError::SceneMismatch {
                scene: setup.scene.clone(),
                here,
                wanted: setup.scene_sha256.clone(),
            });
        }
        let robot = RobotModel::builtin_g1().map_err(OfflineError::Robot)?;
        Self::new(setup, &scene, &robot)
    }

    /// The setup these renderers draw.
    pub fn setup(&self) -> &OfflineSetup {
        &self.setup
    }

    /// Renders and encodes `frames` (each tick's world state in `worlds`), camera by camera in
    /// the frames' order, and returns them in (tick, camera, robot) order; a frame whose robot is
    /// not in its world state is left out. `between` runs after every
    /// [`FRAMES_BETWEEN_BREAKS`] frames: a pool worker renders its live streams there, so they
    /// keep their frame rate while a lease is rendered.
    pub fn render(
        &mut self,
        frames: &[FrameJob],
        worlds: &BTreeMap<u64, v1::WorldState>,
        mut between: impl FnMut(),
    ) -> Result<Vec<RenderedFrame>, OfflineError> {
        let mut out = Vec::with_capacity(frames.len());
        for (c, renderer) in self.renderers.iter_mut().enumerate() {
            let mut views: Vec<(&v1::WorldState, u32, Isometry3<f64>)> = Vec::new();
            let mut kept = Vec::new();
            for job in frames.iter().filter(|j| j.camera == c) {
                let Some(world) = worlds.get(&job.tick) else {
                    return Err(invalid(format!("no world state for tick {}", job.tick)));
                };
                if let Some(pose) = renderer.world_from_mount(world, job.robot, &self.mounts[c]) {
                    views.push((world, job.robot, pose));
                    kept.push(*job);
                }
            }
            for (batch, jobs) in views
                .chunks(FRAMES_BETWEEN_BREAKS)
                .zip(kept.chunks(FRAMES_BETWEEN_BREAKS))
            {
                let mut jobs = jobs.iter();
                let encoder = &mut self.encoder;
                renderer.render_many(batch.iter().copied(), |image| {
                    let jpeg = encoder.encode(&image.rgba, image.width_px, image.height_px)?;
                    if let Some(job) = jobs.next() {
                        out.push(RenderedFrame {
                            job: *job,
                            width_px: image.width_px,
                            height_px: image.height_px,
                            jpeg,
                        });
                    }
                    Ok(())
                })?;
                between();
            }
        }
        out.sort_by_key(|f| f.job);
        Ok(out)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn setup() -> OfflineSetup {
        OfflineSetup {
            scene: "bottle-handoff".into(),
            scene_sha256: "ab".repeat(32),
            cameras: vec![OfflineCamera {
                name: "head_wide".into(),
                mount: "head_camera".into(),
                xyz_m: [0.1, 0.0, 0.0],
                rpy_rad: [0.0, 0.1, 0.0],
                stereo: StereoConfig {
                    width_px: 32,
                    height_px: 24,
                    ..Default::default()
                },
            }],
            appearance: toml::from_str(
                "sky_rgb = [0.2, 0.2, 0.2]\n[colors]\nbottle = [0.0, 1.0, 0.0]\n",
            )
            .unwrap(),
            jpeg_quality: 80,
        }
    }

    fn world(tick: u64) -> v1::WorldState {
        v1::WorldState {
            tick,
            bodies: vec![v1::BodyState {
                name: "bottle".into(),
                world_from_body: Some(v1::Pose {
                    position_m: Some(v1::Vec3 {
                        x: 1.0,
                        y: 0.0,
                        z: 0.5,
                    }),
                    orientation: Some(v1::Quat {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    }),
                }),
                ..Default::default()
            }],
            ..Default::default()
        }
    }

    fn good() -> v1::RenderLease {
        let frames = [
            FrameJob {
                tick: 2,
                camera: 0,
                robot: 0,
            },
            FrameJob {
                tick: 2,
                camera: 0,
                robot: 1,
            },
            FrameJob {
                tick: 4,
                camera: 0,
                robot: 0,
            },
        ];
        let worlds = BTreeMap::from([(2, world(2)), (3, world(3)), (4, world(4))]);
        wire_lease("job-1", 7, &setup(), &frames, &worlds)
    }

    #[test]
    fn a_lease_round_trips_through_the_wire() {
        let wire = good();
        // Only the ticks the frames show travel.
        assert_eq!(wire.worlds.len(), 2);
        let lease = Lease::try_from(wire).unwrap();
        assert_eq!(lease.setup, setup());
        assert_eq!((lease.job_id.as_str(), lease.chunk), ("job-1", 7));
        assert_eq!(lease.frames.len(), 3);
        assert_eq!(lease.worlds.keys().copied().collect::<Vec<_>>(), vec![2, 4]);
    }

    #[test]
    fn every_bad_field_is_refused_not_rendered() {
        type Break = fn(&mut v1::RenderLease);
        let cases: Vec<(&str, Break)> = vec![
            ("path as scene", |l| l.scene = "../../etc/passwd".into()),
            ("empty job id", |l| l.job_id.clear()),
            ("bad hash", |l| l.scene_sha256 = "xyz".into()),
            ("no cameras", |l| l.cameras.clear()),
            ("NaN fov", |l| l.cameras[0].horizontal_fov_rad = f64::NAN),
            ("zero width", |l| l.cameras[0].width_px = 0),
            ("huge image", |l| l.cameras[0].width_px = 100_000),
            ("NaN offset", |l| l.cameras[0].x_m = f64::NAN),
            ("infinite rpy", |l| l.cameras[0].yaw_rad = f64::INFINITY),
            ("camera name with a slash", |l| {
                l.cameras[0].name = "a/b".into()
            }),
            ("no mount", |l| l.cameras[0].mount.clear()),
            ("twice the camera", |l| {
                let c = l.cameras[0].clone();
                l.cameras.push(c);
            }),
            ("NaN colour", |l| {
                l.appearance.as_mut().unwrap().sky_rgb = Some(v1::Rgb {
                    r: f32::NAN,
                    g: 0.0,
                    b: 0.0,
                })
            }),
            ("colour above 1", |l| {
                l.appearance.as_mut().unwrap().colors[0].rgb = Some(v1::Rgb {
                    r: 2.0,
                    g: 0.0,
                    b: 0.0,
                })
            }),
            ("quality 0", |l| l.jpeg_quality = 0),
            ("no frames", |l| l.frames.clear()),
            ("unknown camera", |l| l.frames[0].camera_index = 3),
            ("tick without a world", |l| l.frames[2].tick = 99),
            ("frames out of order", |l| l.frames.swap(0, 2)),
            ("frame twice", |l| l.frames[1] = l.frames[0]),
            ("world twice", |l| {
                let w = l.worlds[0].clone();
                l.worlds.push(w);
            }),
            ("NaN pose", |l| {
                l.worlds[0].bodies[0]
                    .world_from_body
                    .as_mut()
                    .unwrap()
                    .position_m
                    .as_mut()
                    .unwrap()
                    .x = f64::NAN
            }),
            ("zero quaternion", |l| {
                l.worlds[1].bodies[0]
                    .world_from_body
                    .as_mut()
                    .unwrap()
                    .orientation = Some(v1::Quat::default())
            }),
            ("no pose", |l| l.worlds[0].bodies[0].world_from_body = None),
            ("too many pixels", |l| {
                l.cameras[0].width_px = 4096;
                l.cameras[0].height_px = 4096;
                let f = l.frames[2];
                l.frames = (0..100)
                    .map(|r| v1::RenderFrameJob {
                        robot_index: r,
                        ..f
                    })
                    .collect();
            }),
        ];
        for (what, break_it) in cases {
            let mut wire = good();
            break_it(&mut wire);
            match Lease::try_from(wire) {
                Err(OfflineError::Invalid(_)) => {}
                other => panic!("{what}: {other:?}"),
            }
        }
        // The default (an empty query payload decodes to it) is refused too.
        assert!(Lease::try_from(v1::RenderLease::default()).is_err());
    }

    #[test]
    fn a_reply_must_answer_its_lease() {
        let lease = Lease::try_from(good()).unwrap();
        let frame = |job: FrameJob, w: u32| v1::RenderedFrame {
            tick: job.tick,
            camera_index: job.camera as u32,
            robot_index: job.robot,
            width_px: w,
            height_px: 24,
            jpeg: vec![1, 2, 3],
        };
        let reply = |frames: Vec<v1::RenderedFrame>| v1::RenderedChunk {
            frames,
            ..Default::default()
        };
        let f = &lease.frames;
        // A subsequence in order is fine (robot 1 absent from its world).
        let ok = reply(vec![frame(f[0], 64), frame(f[2], 64)]);
        assert_eq!(frames_from_reply(&ok, f, &lease.setup).unwrap().len(), 2);
        for bad in [
            reply(vec![frame(f[2], 64), frame(f[0], 64)]),
            reply(vec![frame(f[0], 64), frame(f[0], 64)]),
            reply(vec![frame(f[0], 32)]),
            reply(vec![frame(FrameJob { tick: 3, ..f[0] }, 64)]),
        ] {
            assert!(frames_from_reply(&bad, f, &lease.setup).is_err(), "{bad:?}");
        }
    }
}
