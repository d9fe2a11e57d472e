//! Headless stereo rendering of a MATE scene for the renderer pool and the offline re-render.
//!
//! [`StereoRenderer`] draws a scene's floor, static geometry, objects, articulated parts and
//! every robot link (the robot file's collision primitives) with Lambert shading and per-object
//! colours, depth-tested, from a robot's head-mounted stereo camera at one tick's
//! `WorldState`. Both eyes land side by side in one image (left eye left), which
//! [`JpegEncoder`] turns into the `CameraFrame` payload. It runs on wgpu's Vulkan backend: a GPU
//! where there is one, Mesa's lavapipe (CPU) elsewhere, the same code. Several views can be in
//! flight ([`StereoRenderer::render_many`]): the next renders while the previous one is read
//! back and encoded.
//!
//! This crate knows nothing of Zenoh; the renderer service and `mate render` drive it.

mod camera;
mod encode;
mod geometry;
mod gpu;
mod scene_model;

pub use camera::{Eye, Intrinsics, StereoConfig};
pub use encode::{JpegEncoder, decode_rgb};
pub use geometry::{Mesh, Primitive, Vertex};
pub use gpu::{Gpu, SKY_RGB, shade};
pub use scene_model::{Appearance, Instance, Instances, SceneModel, isometry, object_color};

use mate_kinematics::RobotModel;
use mate_proto::v1;
use mate_scene::Scene;
use nalgebra::Isometry3;

/// Why a view could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No Vulkan adapter (install `mesa-vulkan-drivers` for lavapipe).
    #[error("no Vulkan adapter: {0}")]
    NoAdapter(String),
    /// The device failed or timed out.
    #[error("render device failure: {0}")]
    Device(String),
    /// A slot index past the renderer's slots.
    #[error("no render slot {0}")]
    NoSlot(usize),
    /// A slot submitted twice without a read.
    #[error("render slot {0} is still in flight")]
    SlotBusy(usize),
    /// A slot read without a submit.
    #[error("render slot {0} has nothing in flight")]
    SlotIdle(usize),
    /// libjpeg-turbo refused.
    #[error("JPEG coding failed")]
    Jpeg(#[source] turbojpeg::Error),
    /// Pixel data of the wrong length.
    #[error("{bytes} bytes are not a {width_px}x{height_px} RGBA image")]
    ImageSize {
        /// Bytes given.
        bytes: usize,
        /// Width (pixels).
        width_px: u32,
        /// Height (pixels).
        height_px: u32,
    },
    /// Camera settings that cannot render.
    #[error("{0}")]
    Config(String),
    /// The robot model has no camera.
    #[error("the robot model has no [[cameras]] entry")]
    NoCamera,
}

/// One rendered side-by-side stereo view.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoImage {
    /// Tick of the world state shown.
    pub tick: u64,
    /// Robot whose head camera it is.
    pub robot_index: u32,
    /// Width of the whole image: two eyes (pixels).
    pub width_px: u32,
    /// Height (pixels).
    pub height_px: u32,
    /// Tightly packed RGBA8, rows top to bottom.
    pub rgba: Vec<u8>,
}

impl StereoImage {
    /// The RGB of pixel (u, v) of the whole side-by-side image.
    pub fn rgb(&self, u: u32, v: u32) -> [u8; 3] {
        let at = ((v * self.width_px + u) * 4) as usize;
        [self.rgba[at], self.rgba[at + 1], self.rgba[at + 2]]
    }
}

/// Where a camera is fixed: to a robot link, or to the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mount {
    /// On link `link` (index into the robot model's links) of the viewed robot.
    Link {
        /// Link index.
        link: usize,
        /// The camera frame in that link.
        link_from_camera: Isometry3<f64>,
    },
    /// Fixed in the world.
    World(Isometry3<f64>),
}

/// The stereo renderer of one scene.
pub struct StereoRenderer {
    gpu: Gpu,
    model: SceneModel,
    stereo: StereoConfig,
    /// The robot file's head camera.
    head: Mount,
}

impl std::fmt::Debug for StereoRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StereoRenderer")
            .field("gpu", &self.gpu)
            .field("stereo", &self.stereo)
            .finish_non_exhaustive()
    }
}

impl StereoRenderer {
    /// A renderer of `scene` with robots of `robot`, the robot file's first camera as the head
    /// camera, `stereo` per eye and `slots` views in flight at most.
    pub fn new(
        scene: &Scene,
        robot: &RobotModel,
        stereo: StereoConfig,
        slots: usize,
    ) -> Result<Self, RenderError> {
        Self::with_appearance(scene, robot, stereo, &Appearance::default(), slots)
    }

    /// As [`StereoRenderer::new`], in the colours of `appearance`.
    pub fn with_appearance(
        scene: &Scene,
        robot: &RobotModel,
        stereo: StereoConfig,
        appearance: &Appearance,
        slots: usize,
    ) -> Result<Self, RenderError> {
        if let Some(problem) = stereo.problem().or_else(|| appearance.problem()) {
            return Err(RenderError::Config(problem));
        }
        let camera = robot.cameras().first().ok_or(RenderError::NoCamera)?;
        let frame = &robot.frames()[camera.frame];
        let mut gpu = Gpu::new(stereo.width_px, stereo.height_px, slots)?;
        gpu.set_sky(appearance.sky());
        Ok(Self {
            gpu,
            model: SceneModel::with_appearance(scene, robot, appearance),
            stereo,
            head: Mount::Link {
                link: frame.link,
                link_from_camera: frame.link_from_frame,
            },
        })
    }

    /// The robot file's head camera.
    pub fn head_mount(&self) -> Mount {
        self.head
    }

    /// A camera on the robot's link or frame `name`, at `frame_from_camera` in it.
    pub fn mount_on(&self, name: &str, frame_from_camera: Isometry3<f64>) -> Option<Mount> {
        let robot = self.model.robot();
        let id = robot.frame_id(name)?;
        let link = robot.link_of(id);
        let link_from_frame = match id {
            mate_kinematics::FrameId::Link(_) => Isometry3::identity(),
            mate_kinematics::FrameId::Frame(f) => robot.frames()[f].link_from_frame,
        };
        Some(Mount::Link {
            link,
            link_from_camera: link_from_frame * frame_from_camera,
        })
    }

    /// `world_from_camera` of a camera on `mount` of robot `robot` at `world`, if the robot is
    /// in it (world mounts always are).
    pub fn world_from_mount(
        &self,
        world: &v1::WorldState,
        robot: u32,
        mount: &Mount,
    ) -> Option<Isometry3<f64>> {
        match mount {
            Mount::World(world_from_camera) => Some(*world_from_camera),
            Mount::Link {
                link,
                link_from_camera,
            } => {
                let poses = SceneModel::poses(world);
                let links = self.model.robot_links(&poses, robot)?;
                Some(links[*link] * link_from_camera)
            }
        }
    }

    /// The stereo settings.
    pub fn stereo(&self) -> &StereoConfig {
        &self.stereo
    }

    /// The adapter rendering (name, type, backend).
    pub fn adapter(&self) -> &str {
        self.gpu.adapter()
    }

    /// The drawable scene.
    pub fn model(&self) -> &SceneModel {
        &self.model
    }

    /// `world_from_camera` of robot `robot`'s head camera at `world`, if the robot is in it.
    pub fn world_from_camera(&self, world: &v1::WorldState, robot: u32) -> Option<Isometry3<f64>> {
        self.world_from_mount(world, robot, &self.head)
    }

    /// Renders one view: robot `robot`'s head camera at `world`.
    pub fn render(
        &mut self,
        world: &v1::WorldState,
        robot: u32,
    ) -> Result<Option<StereoImage>, RenderError> {
        let Some(world_from_camera) = self.world_from_camera(world, robot) else {
            return Ok(None);
        };
        let mut out = None;
        self.render_many([(world, robot, world_from_camera)], |image| {
            out = Some(image);
            Ok(())
        })?;
        Ok(out)
    }

    /// Renders every `(world, robot, world_from_camera)` view in order and hands each image
    /// (stamped with the world's tick and `robot`) to `sink` in the same order, keeping up to
    /// the renderer's slot count in flight so that the device renders the next views while
    /// `sink` (JPEG encoding, publishing) works on this one.
    pub fn render_many<'w>(
        &mut self,
        views: impl IntoIterator<Item = (&'w v1::WorldState, u32, Isometry3<f64>)>,
        mut sink: impl FnMut(StereoImage) -> Result<(), RenderError>,
    ) -> Result<(), RenderError> {
        let slots = self.gpu.slots();
        let mut in_flight: std::collections::VecDeque<(usize, u64, u32)> = Default::default();
        let mut next_slot = 0;
        let (w, h) = (2 * self.stereo.width_px, self.stereo.height_px);
        let mut drain_one = |gpu: &mut Gpu,
                             in_flight: &mut std::collections::VecDeque<(usize, u64, u32)>|
         -> Result<(), RenderError> {
            if let Some((slot, tick, robot_index)) = in_flight.pop_front() {
                let mut rgba = Vec::new();
                gpu.read(slot, &mut rgba)?;
                sink(StereoImage {
                    tick,
                    robot_index,
                    width_px: w,
                    height_px: h,
                    rgba,
                })?;
            }
            Ok(())
        };
        for (world, robot, world_from_camera) in views {
            if in_flight.len() == slots {
                drain_one(&mut self.gpu, &mut in_flight)?;
            }
            let instances = self.model.instances(world);
            let left = self.stereo.clip_from_world(&world_from_camera, Eye::Left);
            let right = self.stereo.clip_from_world(&world_from_camera, Eye::Right);
            self.gpu.submit(next_slot, &instances, [&left, &right])?;
            in_flight.push_back((next_slot, world.tick, robot));
            next_slot = (next_slot + 1) % slots;
        }
        while !in_flight.is_empty() {
            drain_one(&mut self.gpu, &mut in_flight)?;
        }
        Ok(())
    }
}
