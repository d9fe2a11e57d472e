//! What to draw: the scene's floor, statics, objects and articulations and every robot link's
//! collision primitives, placed from one tick's `WorldState`.
//!
//! Objects and articulated parts are boxes of the scene's half extents at their body pose
//! (rapier bodies are centred on their cuboid). Robot links are drawn from the robot file's
//! collision primitives at the link's published pose; a link the world does not publish (the
//! servo support model publishes only the pelvis, the articulated G1 leaves out legs and finger
//! links) is placed at its standing-posture pose relative to its nearest published ancestor, so
//! a robot is always drawn whole.

use crate::geometry::Primitive;
use bytemuck::{Pod, Zeroable};
use mate_kinematics::{RobotModel, Shape};
use mate_proto::v1;
use mate_scene::Scene;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;

/// One drawn primitive, as the vertex shader reads it (`instance` buffer, 96 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Instance {
    /// Columns of `world_from_part`'s rotation (w unused).
    pub rotation_cols: [[f32; 4]; 3],
    /// `world_from_part`'s translation (m; w unused).
    pub translation_m: [f32; 4],
    /// Scale of the unit mesh along the part's axes (m; w unused).
    pub scale_m: [f32; 4],
    /// Linear RGB colour in [0, 1] (a unused).
    pub color: [f32; 4],
}

/// The instances of one view, grouped by primitive in [`Primitive::ALL`] order.
#[derive(Debug, Clone, Default)]
pub struct Instances {
    /// Every instance; those of `Primitive::ALL[k]` are `ranges[k]`.
    pub instances: Vec<Instance>,
    /// Index ranges into `instances`, one per primitive.
    pub ranges: [std::ops::Range<u32>; 3],
}

/// Where a part hangs.
#[derive(Debug, Clone, PartialEq)]
enum Anchor {
    /// Fixed in the world (floor, statics).
    World,
    /// A scene body by name (object or articulated part).
    Body(String),
    /// Link `l` of every robot.
    RobotLink(usize),
}

/// A primitive fixed to an anchor.
#[derive(Debug, Clone)]
struct Part {
    anchor: Anchor,
    anchor_from_part: Isometry3<f64>,
    primitive: Primitive,
    scale_m: [f32; 3],
    color: [f32; 3],
}

/// Floor: 0.02 m thick, its top at z = 0.
const FLOOR_HALF_M: f64 = 15.0;
const FLOOR_COLOR: [f32; 3] = [0.42, 0.42, 0.40];
const STATIC_COLOR: [f32; 3] = [0.55, 0.38, 0.22];
const ARTICULATED_COLOR: [f32; 3] = [0.75, 0.62, 0.40];
/// Robot body colours by robot index (cycled).
const ROBOT_COLORS: [[f32; 3]; 4] = [
    [0.20, 0.35, 0.80],
    [0.85, 0.45, 0.15],
    [0.20, 0.65, 0.30],
    [0.60, 0.25, 0.65],
];

/// Colours of a render, overriding the defaults (`mate render --appearance`): TOML such as
/// ```toml
/// sky_rgb = [0.9, 0.9, 1.0]
/// floor_rgb = [0.3, 0.3, 0.3]
/// static_rgb = [0.5, 0.5, 0.5]
/// robot_rgb = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]   # by robot index, cycled
/// [colors]                                          # any static, object or articulation by name
/// bottle = [0.1, 0.8, 0.1]
/// ```
/// Colours are linear RGB in [0, 1].
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Appearance {
    /// Background where nothing is drawn.
    pub sky_rgb: Option<[f32; 3]>,
    /// The floor.
    pub floor_rgb: Option<[f32; 3]>,
    /// Static geometry without its own entry in `colors`.
    pub static_rgb: Option<[f32; 3]>,
    /// Robot body colours by robot index (cycled); empty keeps the defaults.
    pub robot_rgb: Vec<[f32; 3]>,
    /// Per-name colours of statics, objects and articulations.
    pub colors: std::collections::BTreeMap<String, [f32; 3]>,
}

impl Appearance {
    /// Why these colours cannot be used, if they cannot.
    pub fn problem(&self) -> Option<String> {
        let all = self
            .sky_rgb
            .iter()
            .chain(&self.floor_rgb)
            .chain(&self.static_rgb)
            .chain(&self.robot_rgb)
            .chain(self.colors.values());
        for c in all {
            if c.iter().any(|v| !(0.0..=1.0).contains(v)) {
                return Some(format!("colour {c:?} is outside [0, 1]"));
            }
        }
        None
    }

    /// The sky colour in effect.
    pub fn sky(&self) -> [f64; 3] {
        self.sky_rgb
            .map(|c| c.map(f64::from))
            .unwrap_or(crate::gpu::SKY_RGB)
    }
}

/// A stable colour for an object name: FNV-1a of the name picks a saturated hue.
pub fn object_color(name: &str) -> [f32; 3] {
    let mut h: u32 = 0x811c_9dc5;
    for b in name.bytes() {
        h ^= u32::from(b);
        h = h.wrapping_mul(0x0100_0193);
    }
    let hue = (h % 360) as f32 / 60.0;
    let x = 1.0 - (hue % 2.0 - 1.0).abs();
    let (r, g, b) = match hue as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [0.15 + 0.8 * r, 0.15 + 0.8 * g, 0.15 + 0.8 * b]
}

/// A wire pose as an isometry; `None` if a part is missing or not finite.
pub fn isometry(pose: &v1::Pose) -> Option<Isometry3<f64>> {
    let p = pose.position_m.as_ref()?;
    let q = pose.orientation.as_ref()?;
    let values = [p.x, p.y, p.z, q.x, q.y, q.z, q.w];
    if values.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if norm < 1e-9 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(p.x, p.y, p.z),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z)),
    ))
}

/// The drawable model of one scene with its robots.
#[derive(Debug, Clone)]
pub struct SceneModel {
    parts: Vec<Part>,
    robot_colors: Vec<[f32; 3]>,
    robot: RobotModel,
    /// Per link: its parent link and `parent_from_link` at the standing posture (base: none).
    parent_of: Vec<Option<(usize, Isometry3<f64>)>>,
    /// Links in an order where each parent comes before its children.
    link_order: Vec<usize>,
}

impl SceneModel {
    /// The model of `scene` with robots of `robot` in the default colours.
    pub fn new(scene: &Scene, robot: &RobotModel) -> Self {
        Self::with_appearance(scene, robot, &Appearance::default())
    }

    /// The model of `scene` with robots of `robot` in the colours of `appearance`.
    pub fn with_appearance(scene: &Scene, robot: &RobotModel, appearance: &Appearance) -> Self {
        let named =
            |name: &str, default: [f32; 3]| *appearance.colors.get(name).unwrap_or(&default);
        let static_color = appearance.static_rgb.unwrap_or(STATIC_COLOR);
        let mut parts = vec![Part {
            anchor: Anchor::World,
            anchor_from_part: Isometry3::translation(0.0, 0.0, -0.01),
            primitive: Primitive::Box,
            scale_m: [FLOOR_HALF_M as f32, FLOOR_HALF_M as f32, 0.01],
            color: appearance.floor_rgb.unwrap_or(FLOOR_COLOR),
        }];
        for s in &scene.statics {
            parts.push(Part {
                anchor: Anchor::World,
                anchor_from_part: Isometry3::translation(
                    s.center_m[0],
                    s.center_m[1],
                    s.center_m[2],
                ),
                primitive: Primitive::Box,
                scale_m: s.half_extents_m.map(|v| v as f32),
                color: named(&s.name, static_color),
            });
        }
        for o in &scene.objects {
            parts.push(Part {
                anchor: Anchor::Body(o.name.clone()),
                anchor_from_part: Isometry3::identity(),
                primitive: Primitive::Box,
                scale_m: o.half_extents_m.map(|v| v as f32),
                color: named(&o.name, object_color(&o.name)),
            });
        }
        for a in &scene.articulations {
            parts.push(Part {
                anchor: Anchor::Body(a.name.clone()),
                anchor_from_part: Isometry3::identity(),
                primitive: Primitive::Box,
                scale_m: a.half_extents_m.map(|v| v as f32),
                color: named(&a.name, ARTICULATED_COLOR),
            });
        }
        for (l, link) in robot.links().iter().enumerate() {
            // A little shading per link so neighbouring links stay apart in the image.
            let shade = 0.85 + 0.15 * ((l % 3) as f32 / 2.0);
            for c in &link.collisions {
                let part = |anchor_from_part, primitive, scale_m| Part {
                    anchor: Anchor::RobotLink(l),
                    anchor_from_part,
                    primitive,
                    scale_m,
                    color: [shade; 3],
                };
                match c.shape {
                    Shape::Box { half_extents_m } => parts.push(part(
                        c.link_from_shape,
                        Primitive::Box,
                        [
                            half_extents_m.x as f32,
                            half_extents_m.y as f32,
                            half_extents_m.z as f32,
                        ],
                    )),
                    Shape::Sphere { radius_m } => parts.push(part(
                        c.link_from_shape,
                        Primitive::Sphere,
                        [radius_m as f32; 3],
                    )),
                    Shape::Cylinder { radius_m, length_m } => parts.push(part(
                        c.link_from_shape,
                        Primitive::Cylinder,
                        [radius_m as f32, radius_m as f32, (length_m / 2.0) as f32],
                    )),
                    Shape::Capsule { radius_m, length_m } => {
                        let r = radius_m as f32;
                        parts.push(part(
                            c.link_from_shape,
                            Primitive::Cylinder,
                            [r, r, (length_m / 2.0) as f32],
                        ));
                        for end in [-1.0, 1.0] {
                            parts.push(part(
                                c.link_from_shape
                                    * Isometry3::translation(0.0, 0.0, end * length_m / 2.0),
                                Primitive::Sphere,
                                [r; 3],
                            ));
                        }
                    }
                }
            }
        }
        let standing = robot.forward(&robot.default_body(), &robot.default_hands());
        let base_from_link = standing.base_from_links();
        let mut parent_of = vec![None; robot.links().len()];
        let mut link_order = vec![robot.base_link()];
        for joint in robot.joints() {
            let parent_from_child =
                base_from_link[joint.parent_link].inverse() * base_from_link[joint.child_link];
            parent_of[joint.child_link] = Some((joint.parent_link, parent_from_child));
            link_order.push(joint.child_link);
        }
        let robot_colors = if appearance.robot_rgb.is_empty() {
            ROBOT_COLORS.to_vec()
        } else {
            appearance.robot_rgb.clone()
        };
        Self {
            parts,
            robot_colors,
            robot: robot.clone(),
            parent_of,
            link_order,
        }
    }

    /// The robot model the robots are drawn from.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// `world_from_link` of every link of robot `robot` (model link order), or `None` if the
    /// world does not publish the robot's base link.
    pub fn robot_links(
        &self,
        poses: &HashMap<&str, Isometry3<f64>>,
        robot: u32,
    ) -> Option<Vec<Isometry3<f64>>> {
        let links = self.robot.links();
        let name = |l: usize| format!("robot{robot}/{}", links[l].name);
        let base = *poses.get(name(self.robot.base_link()).as_str())?;
        let mut world_from_link = vec![base; links.len()];
        for &l in &self.link_order {
            if let Some(pose) = poses.get(name(l).as_str()) {
                world_from_link[l] = *pose;
            } else if let Some((parent, parent_from_link)) = self.parent_of[l] {
                world_from_link[l] = world_from_link[parent] * parent_from_link;
            }
        }
        Some(world_from_link)
    }

    /// Every body pose of `world` by name.
    pub fn poses(world: &v1::WorldState) -> HashMap<&str, Isometry3<f64>> {
        world
            .bodies
            .iter()
            .filter_map(|b| Some((b.name.as_str(), isometry(b.world_from_body.as_ref()?)?)))
            .collect()
    }

    /// The robots present in `world` (sorted robot indices).
    pub fn robots_in(world: &v1::WorldState) -> Vec<u32> {
        let set: std::collections::BTreeSet<u32> =
            world.bodies.iter().filter_map(|b| b.robot_index).collect();
        set.into_iter().collect()
    }

    /// The instances of every part at `world`'s poses. Bodies the world does not publish are
    /// left out (an object that fell out of the world, a robot not spawned).
    pub fn instances(&self, world: &v1::WorldState) -> Instances {
        let poses = Self::poses(world);
        let robots: Vec<(u32, Vec<Isometry3<f64>>)> = Self::robots_in(world)
            .into_iter()
            .filter_map(|r| Some((r, self.robot_links(&poses, r)?)))
            .collect();
        let mut by_primitive: [Vec<Instance>; 3] = Default::default();
        let mut push = |part: &Part, world_from_anchor: &Isometry3<f64>, color: [f32; 3]| {
            let world_from_part = world_from_anchor * part.anchor_from_part;
            let k = Primitive::ALL
                .iter()
                .position(|p| *p == part.primitive)
                .unwrap_or(0);
            by_primitive[k].push(instance(&world_from_part, part.scale_m, color));
        };
        for part in &self.parts {
            match &part.anchor {
                Anchor::World => push(part, &Isometry3::identity(), part.color),
                Anchor::Body(name) => {
                    if let Some(pose) = poses.get(name.as_str()) {
                        push(part, pose, part.color);
                    }
                }
                Anchor::RobotLink(l) => {
                    for (r, links) in &robots {
                        let base = self.robot_colors[*r as usize % self.robot_colors.len()];
                        let color = [0, 1, 2].map(|k| base[k] * part.color[k]);
                        push(part, &links[*l], color);
                    }
                }
            }
        }
        let mut out = Instances::default();
        for (k, list) in by_primitive.into_iter().enumerate() {
            let start = out.instances.len() as u32;
            out.instances.extend(list);
            out.ranges[k] = start..out.instances.len() as u32;
        }
        out
    }
}

fn instance(world_from_part: &Isometry3<f64>, scale_m: [f32; 3], color: [f32; 3]) -> Instance {
    let r = world_from_part.rotation.to_rotation_matrix();
    let m = r.matrix();
    let col = |c: usize| [m[(0, c)] as f32, m[(1, c)] as f32, m[(2, c)] as f32, 0.0];
    let t: Vector3<f64> = world_from_part.translation.vector;
    Instance {
        rotation_cols: [col(0), col(1), col(2)],
        translation_m: [t.x as f32, t.y as f32, t.z as f32, 0.0],
        scale_m: [scale_m[0], scale_m[1], scale_m[2], 0.0],
        color: [color[0], color[1], color[2], 1.0],
    }
}
