//! The robot description file as written on disk (serde types, one per TOML table).
//!
//! These mirror the file one-to-one and reject unknown keys. Turning them into a model is the
//! kinematics crate's job (`mate_kinematics::RobotModel::from_file`): it validates the file while
//! it builds the indexed model (link indices, normalised axes, inertia from the shapes, the joint
//! tree), so every check runs once, on the way to the value that needs it. The format is
//! documented at the top of `sim-scenes/robots/g1.toml` and in `mate_kinematics`'s crate docs.

use serde::{Deserialize, Serialize};

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// `[robot]`: name, base link, layout, standing height.
    pub robot: RobotSection,
    /// `[[links]]`, in any order.
    pub links: Vec<LinkSpec>,
    /// `[[joints]]`; body joints in SDK order by convention (the loader indexes them by name).
    pub joints: Vec<JointSpec>,
    /// `[[frames]]`: fixed frames of interest.
    #[serde(default)]
    pub frames: Vec<FrameSpec>,
    /// `[[cameras]]`: stereo cameras mounted on frames.
    #[serde(default)]
    pub cameras: Vec<CameraSpec>,
}

impl RobotFile {
    /// Parses a description's text: TOML syntax, required and unknown keys, value types. The
    /// contents are checked when the model is built from it.
    pub fn from_toml_str(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// The hand joint targets of closure `closure` (0 open, 1 closed; clamped, NaN is open) by
    /// the file's synergy, for the joints named `names` in order: each joint moves from its
    /// `default_rad` towards its `closed_rad` (a joint without one, or unknown, stays at its
    /// default, 0 if unknown).
    pub fn hand_closure<'a>(
        &self,
        names: impl IntoIterator<Item = &'a str>,
        closure: f64,
    ) -> Vec<f64> {
        let c = if closure.is_nan() {
            0.0
        } else {
            closure.clamp(0.0, 1.0)
        };
        names
            .into_iter()
            .map(|name| {
                self.joints
                    .iter()
                    .find(|j| j.name == name)
                    .map_or(0.0, |j| {
                        let closed = j.closed_rad.unwrap_or(j.default_rad);
                        j.default_rad + c * (closed - j.default_rad)
                    })
            })
            .collect()
    }
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// Model name.
    pub name: String,
    /// The floating-base link, root of the tree.
    pub base_link: String,
    /// Joint layout the file claims to follow.
    pub layout: Layout,
    /// Base origin height above flat ground in the default posture (m).
    pub standing_base_height_m: f64,
}

/// Joint layouts this crate knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// Unitree G1 29-DoF body plus two Dex3-1 hands (29 + 14 revolute joints).
    #[serde(rename = "g1_29dof_dex3")]
    G1Dof29Dex3,
}

/// A pose: translation and optional roll-pitch-yaw (URDF convention, `Rz * Ry * Rx`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation (m).
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw (rad); zero when left out.
    #[serde(default)]
    pub rpy_rad: [f64; 3],
}

/// `[[links]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    /// Unique link name.
    pub name: String,
    /// Mass (kg), > 0.
    pub mass_kg: f64,
    /// Centre of mass in the link frame (m).
    pub com_m: [f64; 3],
    /// Principal moments about the centre of mass (kg·m²); computed from the first collision
    /// primitive when left out.
    #[serde(default)]
    pub inertia_diag_kg_m2: Option<[f64; 3]>,
    /// Collision primitives.
    #[serde(default)]
    pub collisions: Vec<CollisionSpec>,
}

/// Primitive kinds of a collision shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    /// Capsule along the shape's z: `radius_m`, `length_m` (the cylindrical part).
    Capsule,
    /// Cylinder along the shape's z: `radius_m`, `length_m`.
    Cylinder,
    /// Box: `size_m` (full edge lengths).
    Box,
    /// Sphere: `radius_m`.
    Sphere,
}

/// One entry of `collisions = [...]`; which size fields are required depends on `shape`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionSpec {
    /// Primitive kind.
    pub shape: ShapeKind,
    /// Radius (m): capsule, cylinder, sphere.
    #[serde(default)]
    pub radius_m: Option<f64>,
    /// Length along the shape's z (m): capsule (cylindrical part), cylinder.
    #[serde(default)]
    pub length_m: Option<f64>,
    /// Full edge lengths (m): box.
    #[serde(default)]
    pub size_m: Option<[f64; 3]>,
    /// Translation of the shape in the link frame (m).
    pub xyz_m: [f64; 3],
    /// Orientation of the shape in the link frame (rad); zero when left out.
    #[serde(default)]
    pub rpy_rad: [f64; 3],
}

/// Joint kinds. Only revolute joints exist in the G1 layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// One rotational degree of freedom about `axis`.
    Revolute,
}

/// `limits = { ... }` of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsSpec {
    /// Lower position limit (rad).
    pub lower_rad: f64,
    /// Upper position limit (rad).
    pub upper_rad: f64,
    /// Speed limit (rad/s), symmetric.
    pub velocity_rad_per_sec: f64,
    /// Torque limit (N·m), symmetric.
    pub effort_n_m: f64,
}

/// `pd_hint = { ... }` of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdHintSpec {
    /// Stiffness (N·m/rad).
    pub kp_n_m_per_rad: f64,
    /// Damping (N·m·s/rad).
    pub kd_n_m_s_per_rad: f64,
}

/// `[[joints]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Unique joint name (Unitree naming).
    pub name: String,
    /// Joint kind.
    #[serde(rename = "type")]
    pub kind: JointKind,
    /// Parent link name.
    pub parent: String,
    /// Child link name.
    pub child: String,
    /// Joint frame in the parent link at q = 0.
    pub origin: PoseSpec,
    /// Rotation axis in the joint frame (normalised on load).
    pub axis: [f64; 3],
    /// Position, velocity and effort limits.
    pub limits: LimitsSpec,
    /// Standing posture (rad).
    pub default_rad: f64,
    /// PD gain hint.
    pub pd_hint: PdHintSpec,
    /// Hand joints: the joint's angle with the hand fully closed, its part of the hand's
    /// closure synergy (a closure `c` in [0, 1] commands `default_rad + c · (closed_rad −
    /// default_rad)`, see [`RobotFile::hand_closure`]). Within the limits; body joints leave it
    /// out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closed_rad: Option<f64>,
}

/// `[[frames]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    /// Unique frame name (distinct from link names).
    pub name: String,
    /// Link the frame is fixed to.
    pub parent: String,
    /// Frame pose in the parent link.
    pub origin: PoseSpec,
}

/// `[[cameras]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Camera name (used in camera keys).
    pub name: String,
    /// The `[[frames]]` entry the camera sits on (x optical axis, y left, z up).
    pub frame: String,
    /// Distance between the two eyes along the frame's y (m).
    pub stereo_baseline_m: f64,
    /// Horizontal field of view of each eye (rad).
    pub horizontal_fov_rad: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    const G1: &str = include_str!("../../../../sim-scenes/robots/g1.toml");

    #[test]
    fn the_shipped_g1_parses() {
        let file = RobotFile::from_toml_str(G1).expect("g1.toml parses");
        assert_eq!(file.robot.layout, Layout::G1Dof29Dex3);
        assert_eq!(file.joints.len(), 43);
        assert!(file.cameras.iter().any(|c| c.name == "head_camera"));
    }

    #[test]
    fn the_g1_hands_close_by_a_per_joint_synergy_within_their_limits() {
        let file = RobotFile::from_toml_str(G1).expect("g1.toml parses");
        let hands: Vec<&JointSpec> = file
            .joints
            .iter()
            .filter(|j| j.name.contains("_hand_"))
            .collect();
        assert_eq!(hands.len(), 14);
        for j in &hands {
            let closed = j.closed_rad.expect("every hand joint has closed_rad");
            assert!(
                (j.limits.lower_rad..=j.limits.upper_rad).contains(&closed),
                "{}",
                j.name
            );
        }
        let names: Vec<&str> = hands.iter().map(|j| j.name.as_str()).collect();
        let open = file.hand_closure(names.iter().copied(), 0.0);
        let closed = file.hand_closure(names.iter().copied(), 1.0);
        let half = file.hand_closure(names.iter().copied(), 0.5);
        assert!(open.iter().zip(&hands).all(|(q, j)| *q == j.default_rad));
        // Not one value for all: the joints close by different amounts.
        let distinct: std::collections::BTreeSet<u64> =
            closed.iter().map(|q| q.abs().to_bits()).collect();
        assert!(distinct.len() >= 3, "{closed:?}");
        for ((h, o), c) in half.iter().zip(&open).zip(&closed) {
            assert!((h - 0.5 * (o + c)).abs() < 1e-12);
        }
        assert_eq!(file.hand_closure(names.iter().copied(), f64::NAN), open);
    }

    #[test]
    fn unknown_keys_are_refused() {
        let text = G1.replacen("mass_kg = 3.8", "mass_kg = 3.8\ncolour = \"red\"", 1);
        assert_ne!(text, G1);
        assert!(RobotFile::from_toml_str(&text).is_err());
    }
}
