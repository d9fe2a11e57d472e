//! The validated robot model: links, joints, frames and cameras, indexed for kinematics.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::layout::{BODY_JOINT_NAMES, BODY_JOINTS, HAND_JOINT_NAMES, HAND_JOINTS};
use mate_scene::robot::{CollisionSpec, Layout, PoseSpec, RobotFile, ShapeKind};

/// The G1 description shipped in `sim-scenes/robots/g1.toml`, embedded at compile time.
pub const G1_TOML: &str = include_str!("../../../../sim-scenes/robots/g1.toml");

/// Frames every G1-layout file must declare (IK task frames, palms, the head camera).
pub const REQUIRED_FRAMES: [&str; 6] = [
    "head",
    "left_wrist",
    "right_wrist",
    "left_palm",
    "right_palm",
    "head_camera",
];

/// Why a robot description was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("cannot read robot description {path}")]
    Io {
        /// The path given.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML for this format (syntax, missing or unknown keys, wrong types).
    #[error("cannot parse robot description")]
    Parse(#[source] toml::de::Error),
    /// Two links, two joints, two frames, two cameras, or a frame and a link share a name.
    #[error("duplicate {kind} name {name:?}")]
    DuplicateName {
        /// "link", "joint", "frame" or "camera".
        kind: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A joint, frame or the base names a link that does not exist.
    #[error("{owner} names unknown {role} link {link:?}")]
    UnknownLink {
        /// The joint or frame (or "robot") that refers to the link.
        owner: String,
        /// "parent", "child" or "base".
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// A camera names a frame that does not exist.
    #[error("camera {camera:?} names unknown frame {frame:?}")]
    UnknownFrame {
        /// The camera.
        camera: String,
        /// The missing frame.
        frame: String,
    },
    /// A frame the layout requires is missing.
    #[error("required frame {0:?} is missing")]
    MissingFrame(&'static str),
    /// A link is the child of two joints, or the base is a child.
    #[error("link {0:?} has more than one parent (or is the base and has one)")]
    MultipleParents(String),
    /// A link cannot be reached from the base through joints (or the joints form a cycle).
    #[error("link {0:?} is not connected to the base link")]
    Disconnected(String),
    /// A number is NaN or infinite.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// A link mass is zero or negative.
    #[error("link {link:?} has non-positive mass {mass_kg} kg")]
    NonPositiveMass {
        /// The link.
        link: String,
        /// The mass given.
        mass_kg: f64,
    },
    /// Inertia is missing (no collision shape to compute it from) or not physically valid.
    #[error("link {0:?} has no valid inertia (give inertia_diag_kg_m2 or a collision shape)")]
    BadInertia(String),
    /// A collision shape lacks a size field, has one that does not belong, or a non-positive size.
    #[error("link {link:?}: bad {shape:?} collision shape: {reason}")]
    BadShape {
        /// The link.
        link: String,
        /// The primitive kind.
        shape: ShapeKind,
        /// What is wrong.
        reason: &'static str,
    },
    /// A joint's lower limit is above its upper limit.
    #[error("joint {joint:?} has lower limit {lower_rad} rad above upper limit {upper_rad} rad")]
    LimitsInverted {
        /// The joint.
        joint: String,
        /// Lower limit given.
        lower_rad: f64,
        /// Upper limit given.
        upper_rad: f64,
    },
    /// A joint's default position is outside its limits.
    #[error("joint {0:?} has its default position outside its limits")]
    DefaultOutsideLimits(String),
    /// A hand joint's closed position is outside its limits or not finite.
    #[error("joint {0:?} has its closed position outside its limits")]
    ClosedOutsideLimits(String),
    /// A velocity or effort limit is not positive, or a gain is negative.
    #[error("joint {joint:?} has a non-positive {what}")]
    NonPositiveLimit {
        /// The joint.
        joint: String,
        /// "velocity limit", "effort limit", "kp" or "kd".
        what: &'static str,
    },
    /// A joint axis has (near) zero length.
    #[error("joint {0:?} has a zero axis")]
    ZeroAxis(String),
    /// The file does not have the layout's number of joints.
    #[error("layout {layout:?} needs {expected} joints, the file has {found}")]
    WrongJointCount {
        /// The layout.
        layout: Layout,
        /// Joints the layout needs.
        expected: usize,
        /// Joints found.
        found: usize,
    },
    /// A joint name is not part of the layout.
    #[error("joint {0:?} is not part of the G1 layout")]
    UnknownJoint(String),
    /// A camera has a non-positive baseline or field of view.
    #[error("camera {0:?} has a non-positive baseline or field of view")]
    BadCamera(String),
    /// The standing height is not positive.
    #[error("standing_base_height_m must be positive")]
    BadStandingHeight,
}

/// A collision primitive's size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Capsule along the shape frame's z; `length_m` is the cylindrical part.
    Capsule {
        /// Radius (m).
        radius_m: f64,
        /// Length of the cylindrical part (m).
        length_m: f64,
    },
    /// Cylinder along the shape frame's z.
    Cylinder {
        /// Radius (m).
        radius_m: f64,
        /// Length (m).
        length_m: f64,
    },
    /// Box centred on the shape frame.
    Box {
        /// Half edge lengths (m).
        half_extents_m: Vector3<f64>,
    },
    /// Sphere centred on the shape frame.
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
}

/// A collision primitive placed in its link.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// Primitive and size.
    pub shape: Shape,
    /// Pose of the shape in the link frame.
    pub link_from_shape: Isometry3<f64>,
}

/// A rigid link.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Name.
    pub name: String,
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the link frame (m).
    pub com_m: Vector3<f64>,
    /// Principal moments about the centre of mass, link-aligned axes (kg·m²).
    pub inertia_diag_kg_m2: Vector3<f64>,
    /// Collision primitives.
    pub collisions: Vec<Collision>,
}

/// Where a joint's position lives: the 29-D body vector or the 14-D hands vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointSlot {
    /// Index into `q_body` (SDK order).
    Body(usize),
    /// Index into `q_hands` (Dex3-1 order, left then right).
    Hand(usize),
}

/// A revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name.
    pub name: String,
    /// Index of the parent link in [`RobotModel::links`].
    pub parent_link: usize,
    /// Index of the child link in [`RobotModel::links`].
    pub child_link: usize,
    /// Joint frame in the parent link at q = 0.
    pub parent_from_joint: Isometry3<f64>,
    /// Rotation axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit (rad).
    pub lower_rad: f64,
    /// Upper position limit (rad).
    pub upper_rad: f64,
    /// Speed limit (rad/s).
    pub velocity_rad_per_sec: f64,
    /// Torque limit (N·m).
    pub effort_n_m: f64,
    /// Standing posture (rad).
    pub default_rad: f64,
    /// Hand joints: the angle with the hand fully closed (rad), the far end of the closure
    /// synergy; `None` for body joints.
    pub closed_rad: Option<f64>,
    /// PD stiffness hint (N·m/rad).
    pub kp_n_m_per_rad: f64,
    /// PD damping hint (N·m·s/rad).
    pub kd_n_m_s_per_rad: f64,
    /// Position in `q_body` or `q_hands`.
    pub slot: JointSlot,
}

/// A fixed frame of interest.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Name.
    pub name: String,
    /// Index of the link it is fixed to.
    pub link: usize,
    /// Frame pose in that link.
    pub link_from_frame: Isometry3<f64>,
}

/// A stereo camera on a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Name.
    pub name: String,
    /// Index into [`RobotModel::frames`].
    pub frame: usize,
    /// Distance between the eyes along the frame's y (m).
    pub stereo_baseline_m: f64,
    /// Horizontal field of view of each eye (rad).
    pub horizontal_fov_rad: f64,
}

/// A link or a frame of the model, resolved once by name ([`RobotModel::frame_id`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameId {
    /// A link, by index into [`RobotModel::links`].
    Link(usize),
    /// A fixed frame, by index into [`RobotModel::frames`].
    Frame(usize),
}

/// Indices of the frames the layout requires.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskFrames {
    /// `head` (IK task frame).
    pub head: FrameId,
    /// `left_wrist` (IK task frame).
    pub left_wrist: FrameId,
    /// `right_wrist` (IK task frame).
    pub right_wrist: FrameId,
    /// `left_palm`.
    pub left_palm: FrameId,
    /// `right_palm`.
    pub right_palm: FrameId,
    /// `head_camera` (renderer).
    pub head_camera: FrameId,
}

/// A validated G1-layout robot: load it with [`RobotModel::load`] or
/// [`RobotModel::from_toml_str`], then run [`RobotModel::forward`].
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub(crate) name: String,
    pub(crate) base_link: usize,
    pub(crate) standing_base_height_m: f64,
    pub(crate) links: Vec<Link>,
    /// Joints in topological order (a parent link's joint comes before its children's).
    pub(crate) joints: Vec<Joint>,
    pub(crate) frames: Vec<Frame>,
    pub(crate) cameras: Vec<Camera>,
    /// `body_joint[i]` is the index in `joints` of body joint `i` (SDK order).
    pub(crate) body_joint: [usize; BODY_JOINTS],
    /// `hand_joint[i]` is the index in `joints` of hand joint `i`.
    pub(crate) hand_joint: [usize; HAND_JOINTS],
    /// Bit `i` of `body_ancestors[link]` is set when body joint `i` moves that link.
    pub(crate) body_ancestors: Vec<u32>,
    pub(crate) task_frames: TaskFrames,
}

impl RobotModel {
    /// Reads and validates a description file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The G1 description embedded in this crate ([`G1_TOML`]).
    pub fn builtin_g1() -> Result<Self, ModelError> {
        Self::from_toml_str(G1_TOML)
    }

    /// Parses and validates a description (the format of `sim-scenes/robots/g1.toml`).
    pub fn from_toml_str(text: &str) -> Result<Self, ModelError> {
        let file = RobotFile::from_toml_str(text).map_err(ModelError::Parse)?;
        Self::from_file(&file)
    }

    /// Validates an already parsed description.
    pub fn from_file(file: &RobotFile) -> Result<Self, ModelError> {
        crate::validate::build(file)
    }

    /// Model name from `[robot]`.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Index of the floating-base link.
    pub fn base_link(&self) -> usize {
        self.base_link
    }
    /// Base origin height above flat ground in the default posture (m).
    pub fn standing_base_height_m(&self) -> f64 {
        self.standing_base_height_m
    }
    /// Links, in file order.
    pub fn links(&self) -> &[Link] {
        &self.links
    }
    /// Joints, in topological order (parents before children).
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
    /// Fixed frames, in file order.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }
    /// Cameras, in file order.
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }
    /// The frames the layout requires, resolved.
    pub fn task_frames(&self) -> TaskFrames {
        self.task_frames
    }
    /// Body joint `i` (SDK order).
    pub fn body_joint(&self, i: usize) -> Option<&Joint> {
        self.body_joint.get(i).map(|&j| &self.joints[j])
    }
    /// Hand joint `i` (Dex3-1 order, left hand then right hand).
    pub fn hand_joint(&self, i: usize) -> Option<&Joint> {
        self.hand_joint.get(i).map(|&j| &self.joints[j])
    }
    /// Sum of all link masses (kg).
    pub fn total_mass_kg(&self) -> f64 {
        self.links.iter().map(|l| l.mass_kg).sum()
    }

    /// Resolves a frame or link name (frames first; names are unique across both).
    pub fn frame_id(&self, name: &str) -> Option<FrameId> {
        if let Some(i) = self.frames.iter().position(|f| f.name == name) {
            return Some(FrameId::Frame(i));
        }
        self.links
            .iter()
            .position(|l| l.name == name)
            .map(FrameId::Link)
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// The link a frame id moves with.
    pub fn link_of(&self, id: FrameId) -> usize {
        match id {
            FrameId::Link(l) => l,
            FrameId::Frame(f) => self.frames[f].link,
        }
    }

    /// Standing (default) body posture, SDK order.
    pub fn default_body(&self) -> [f64; BODY_JOINTS] {
        std::array::from_fn(|i| self.joints[self.body_joint[i]].default_rad)
    }
    /// Default hand posture (open hands), Dex3-1 order.
    pub fn default_hands(&self) -> [f64; HAND_JOINTS] {
        std::array::from_fn(|i| self.joints[self.hand_joint[i]].default_rad)
    }
    /// Closed hand posture (the file's `closed_rad` of each hand joint, else its default),
    /// Dex3-1 order: closure `c` in [0, 1] commands `open + c · (closed − open)` per joint.
    pub fn closed_hands(&self) -> [f64; HAND_JOINTS] {
        std::array::from_fn(|i| {
            let j = &self.joints[self.hand_joint[i]];
            j.closed_rad.unwrap_or(j.default_rad)
        })
    }
    /// Body lower limits (rad), SDK order.
    pub fn body_lower_rad(&self) -> [f64; BODY_JOINTS] {
        std::array::from_fn(|i| self.joints[self.body_joint[i]].lower_rad)
    }
    /// Body upper limits (rad), SDK order.
    pub fn body_upper_rad(&self) -> [f64; BODY_JOINTS] {
        std::array::from_fn(|i| self.joints[self.body_joint[i]].upper_rad)
    }
    /// Body speed limits (rad/s), SDK order.
    pub fn body_velocity_rad_per_sec(&self) -> [f64; BODY_JOINTS] {
        std::array::from_fn(|i| self.joints[self.body_joint[i]].velocity_rad_per_sec)
    }
}

/// Joint names the G1 layout expects, with their slots.
pub(crate) fn layout_slots() -> HashMap<&'static str, JointSlot> {
    let body = BODY_JOINT_NAMES
        .iter()
        .enumerate()
        .map(|(i, n)| (*n, JointSlot::Body(i)));
    let hands = HAND_JOINT_NAMES
        .iter()
        .enumerate()
        .map(|(i, n)| (*n, JointSlot::Hand(i)));
    body.chain(hands).collect()
}

/// `parent_from_child` of a pose in the file.
pub(crate) fn isometry(pose: &PoseSpec) -> Isometry3<f64> {
    isometry_from(pose.xyz_m, pose.rpy_rad)
}

/// Isometry from a translation and URDF roll-pitch-yaw (`Rz(yaw) * Ry(pitch) * Rx(roll)`).
pub(crate) fn isometry_from(xyz_m: [f64; 3], rpy_rad: [f64; 3]) -> Isometry3<f64> {
    let [roll, pitch, yaw] = rpy_rad;
    Isometry3::from_parts(
        Translation3::new(xyz_m[0], xyz_m[1], xyz_m[2]),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// Checks the size fields of a collision entry and returns its primitive.
pub(crate) fn shape_of(link: &str, c: &CollisionSpec) -> Result<Shape, ModelError> {
    let bad = |reason| ModelError::BadShape {
        link: link.to_string(),
        shape: c.shape,
        reason,
    };
    let positive = |v: Option<f64>, missing| match v {
        Some(x) if x.is_finite() && x > 0.0 => Ok(x),
        Some(_) => Err(bad("sizes must be positive and finite")),
        None => Err(bad(missing)),
    };
    let radius_only = c.length_m.is_none() && c.size_m.is_none();
    match c.shape {
        ShapeKind::Sphere if radius_only => Ok(Shape::Sphere {
            radius_m: positive(c.radius_m, "needs radius_m")?,
        }),
        ShapeKind::Capsule | ShapeKind::Cylinder if c.size_m.is_none() => {
            let radius_m = positive(c.radius_m, "needs radius_m")?;
            let length_m = positive(c.length_m, "needs length_m")?;
            Ok(if c.shape == ShapeKind::Capsule {
                Shape::Capsule { radius_m, length_m }
            } else {
                Shape::Cylinder { radius_m, length_m }
            })
        }
        ShapeKind::Box if c.radius_m.is_none() && c.length_m.is_none() => {
            let size = c.size_m.ok_or_else(|| bad("needs size_m"))?;
            if size.iter().any(|s| !s.is_finite() || *s <= 0.0) {
                return Err(bad("sizes must be positive and finite"));
            }
            Ok(Shape::Box {
                half_extents_m: Vector3::new(size[0], size[1], size[2]) * 0.5,
            })
        }
        _ => Err(bad("has a size field that does not belong to this shape")),
    }
}

/// Principal moments of a solid primitive of mass `m` about its centre, in the shape frame.
pub(crate) fn primitive_inertia(shape: &Shape, m: f64) -> Vector3<f64> {
    match *shape {
        Shape::Sphere { radius_m: r } => Vector3::repeat(0.4 * m * r * r),
        Shape::Box { half_extents_m: h } => {
            let (a, b, c) = (2.0 * h.x, 2.0 * h.y, 2.0 * h.z);
            Vector3::new(b * b + c * c, a * a + c * c, a * a + b * b) * (m / 12.0)
        }
        Shape::Cylinder {
            radius_m: r,
            length_m: l,
        } => {
            let side = m * (3.0 * r * r + l * l) / 12.0;
            Vector3::new(side, side, 0.5 * m * r * r)
        }
        Shape::Capsule {
            radius_m: r,
            length_m: l,
        } => {
            // Split the mass by volume between the cylinder and the two hemispheres, then add
            // the hemispheres' offset from the centre (standard capsule formula).
            let v_cyl = std::f64::consts::PI * r * r * l;
            let v_sph = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
            let m_cyl = m * v_cyl / (v_cyl + v_sph);
            let m_sph = m - m_cyl;
            let axial = 0.5 * m_cyl * r * r + 0.4 * m_sph * r * r;
            let side = m_cyl * (l * l / 12.0 + r * r / 4.0)
                + m_sph * (0.4 * r * r + l * l / 4.0 + 3.0 * l * r / 8.0);
            Vector3::new(side, side, axial)
        }
    }
}

/// Diagonal, in the link frame, of a primitive's inertia rotated by `link_from_shape`.
/// Off-diagonal terms of a tilted shape are dropped (the format stores diagonal inertia only).
pub(crate) fn inertia_in_link(collision: &Collision, m: f64) -> Vector3<f64> {
    let r = collision.link_from_shape.rotation.to_rotation_matrix();
    let local = Matrix3::from_diagonal(&primitive_inertia(&collision.shape, m));
    let in_link = r.matrix() * local * r.matrix().transpose();
    in_link.diagonal()
}
