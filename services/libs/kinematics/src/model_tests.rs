//! Loading and validation tests: the shipped files load, bad files give the right error.

#![allow(clippy::unwrap_used)] // Tests fail loudly by design.

use std::path::PathBuf;

use crate::layout::{BODY_JOINT_NAMES, BODY_JOINTS, HAND_JOINT_NAMES, HAND_JOINTS};
use crate::model::{G1_TOML, JointSlot, ModelError, RobotModel, Shape};
use mate_scene::robot::ShapeKind;

fn robots_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../sim-scenes/robots")
}

/// Applies a textual edit to the shipped file and loads the result.
fn load_edited(from: &str, to: &str) -> Result<RobotModel, ModelError> {
    assert!(
        G1_TOML.contains(from),
        "test edit target {from:?} not in g1.toml"
    );
    RobotModel::from_toml_str(&G1_TOML.replacen(from, to, 1))
}

#[test]
fn every_robot_file_loads() {
    let mut loaded = 0;
    for entry in std::fs::read_dir(robots_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            RobotModel::load(&path).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
            loaded += 1;
        }
    }
    assert!(
        loaded >= 1,
        "no robot files found in {}",
        robots_dir().display()
    );
}

#[test]
fn g1_loads_with_sdk_order_and_counts() {
    let m = RobotModel::load(robots_dir().join("g1.toml")).unwrap();
    assert_eq!(m.joints().len(), BODY_JOINTS + HAND_JOINTS);
    assert_eq!(m.links().len(), BODY_JOINTS + HAND_JOINTS + 1);
    for (i, name) in BODY_JOINT_NAMES.iter().enumerate() {
        let j = m.body_joint(i).unwrap();
        assert_eq!(j.name, *name);
        assert_eq!(j.slot, JointSlot::Body(i));
    }
    for (i, name) in HAND_JOINT_NAMES.iter().enumerate() {
        assert_eq!(m.hand_joint(i).unwrap().name, *name);
    }
    // The file itself lists the body joints in SDK order, then the hands.
    let file = mate_scene::RobotFile::from_toml_str(G1_TOML).unwrap();
    let in_file: Vec<&str> = file.joints.iter().map(|j| j.name.as_str()).collect();
    let expected: Vec<&str> = BODY_JOINT_NAMES
        .iter()
        .chain(HAND_JOINT_NAMES.iter())
        .copied()
        .collect();
    assert_eq!(in_file, expected);
    assert_eq!(m.links()[m.base_link()].name, "pelvis");
}

#[test]
fn g1_matches_published_figures() {
    let m = RobotModel::builtin_g1().unwrap();
    let mass = m.total_mass_kg();
    assert!((34.0..=37.5).contains(&mass), "total mass {mass} kg");
    let knee = m.body_joint(3).unwrap();
    assert_eq!(knee.name, "left_knee_joint");
    assert_eq!(knee.effort_n_m, 139.0);
    assert!((knee.lower_rad - -0.087267).abs() < 1e-9 && (knee.upper_rad - 2.8798).abs() < 1e-9);
    // Mirrored roll limits.
    let l = m.body_joint(16).unwrap();
    let r = m.body_joint(23).unwrap();
    assert_eq!((l.lower_rad, l.upper_rad), (-r.upper_rad, -r.lower_rad));
    // Every link has a positive inertia; the torso's comes from its box primitive.
    for link in m.links() {
        assert!(
            link.inertia_diag_kg_m2.iter().all(|v| *v > 0.0),
            "{}",
            link.name
        );
    }
    let cam = &m.cameras()[0];
    assert_eq!(cam.name, "head_camera");
    assert_eq!(cam.stereo_baseline_m, 0.06);
    assert_eq!(m.frames()[cam.frame].name, "head_camera");
}

#[test]
fn primitive_inertia_formulas() {
    use crate::model::primitive_inertia;
    let sphere = primitive_inertia(&Shape::Sphere { radius_m: 0.1 }, 2.0);
    assert!((sphere.x - 0.008).abs() < 1e-12);
    let cube = primitive_inertia(
        &Shape::Box {
            half_extents_m: nalgebra::Vector3::repeat(0.5),
        },
        6.0,
    );
    assert!((cube.z - 1.0).abs() < 1e-12);
    // A capsule with no cylinder is a sphere.
    let ball = primitive_inertia(
        &Shape::Capsule {
            radius_m: 0.1,
            length_m: 0.0,
        },
        2.0,
    );
    assert!((ball - sphere).norm() < 1e-12);
}

#[test]
fn unknown_parent_link_is_rejected() {
    let err = load_edited("parent = \"pelvis\"", "parent = \"pelvis_typo\"").unwrap_err();
    assert!(
        matches!(&err, ModelError::UnknownLink { role: "parent", link, .. } if link == "pelvis_typo"),
        "{err:?}"
    );
}

#[test]
fn duplicate_link_is_rejected() {
    let err = load_edited(
        "name = \"left_hip_roll_link\"",
        "name = \"left_hip_pitch_link\"",
    )
    .unwrap_err();
    assert!(
        matches!(err, ModelError::DuplicateName { kind: "link", .. }),
        "{err:?}"
    );
}

#[test]
fn duplicate_joint_is_rejected() {
    let err = load_edited(
        "name = \"left_hip_roll_joint\"",
        "name = \"left_hip_pitch_joint\"",
    )
    .unwrap_err();
    assert!(
        matches!(err, ModelError::DuplicateName { kind: "joint", .. }),
        "{err:?}"
    );
}

#[test]
fn inverted_limits_are_rejected() {
    let err = load_edited(
        "lower_rad = -2.5307, upper_rad = 2.8798",
        "lower_rad = 2.9, upper_rad = 2.8798",
    )
    .unwrap_err();
    assert!(matches!(err, ModelError::LimitsInverted { .. }), "{err:?}");
}

#[test]
fn non_positive_mass_is_rejected() {
    let err = load_edited("mass_kg = 3.8", "mass_kg = 0.0").unwrap_err();
    assert!(matches!(err, ModelError::NonPositiveMass { .. }), "{err:?}");
}

#[test]
fn nan_is_rejected() {
    let err = load_edited("mass_kg = 3.8", "mass_kg = nan").unwrap_err();
    assert!(matches!(err, ModelError::NonFinite(_)), "{err:?}");
    let err = load_edited("axis = [0.0, 1.0, 0.0]", "axis = [0.0, inf, 0.0]").unwrap_err();
    assert!(matches!(err, ModelError::NonFinite(_)), "{err:?}");
}

#[test]
fn zero_axis_is_rejected() {
    let err = load_edited("axis = [0.0, 1.0, 0.0]", "axis = [0.0, 0.0, 0.0]").unwrap_err();
    assert!(matches!(err, ModelError::ZeroAxis(_)), "{err:?}");
}

#[test]
fn wrong_joint_count_is_rejected() {
    // Drop the last joint of the file (right_hand_index_1_joint) and its link's reference.
    let cut = G1_TOML.rfind("[[joints]]").unwrap();
    let rest = &G1_TOML[cut..];
    let end = rest.find("\n\n").unwrap();
    let text = format!("{}{}", &G1_TOML[..cut], &rest[end..]);
    let err = RobotModel::from_toml_str(&text).unwrap_err();
    assert!(
        matches!(
            err,
            ModelError::WrongJointCount {
                expected: 43,
                found: 42,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn unknown_joint_name_is_rejected() {
    let err = load_edited(
        "name = \"waist_roll_joint\"",
        "name = \"waist_twist_joint\"",
    )
    .unwrap_err();
    assert!(matches!(err, ModelError::UnknownJoint(_)), "{err:?}");
}

#[test]
fn unknown_key_is_rejected() {
    let err = load_edited("mass_kg = 3.8", "mass_kg = 3.8\ncolour = \"red\"").unwrap_err();
    assert!(matches!(err, ModelError::Parse(_)), "{err:?}");
    let err = load_edited(
        "default_rad = -0.1",
        "default_rad = -0.1\ndefault_deg = 3.0",
    )
    .unwrap_err();
    assert!(matches!(err, ModelError::Parse(_)), "{err:?}");
}

#[test]
fn default_outside_limits_is_rejected() {
    let err = load_edited("default_rad = 0.3", "default_rad = 3.0").unwrap_err();
    assert!(
        matches!(err, ModelError::DefaultOutsideLimits(_)),
        "{err:?}"
    );
}

#[test]
fn bad_shape_is_rejected() {
    let err = load_edited("shape = \"box\", size_m", "shape = \"sphere\", size_m").unwrap_err();
    assert!(
        matches!(
            err,
            ModelError::BadShape {
                shape: ShapeKind::Sphere,
                ..
            }
        ),
        "{err:?}"
    );
    let err = load_edited("radius_m = 0.05,", "radius_m = -0.05,").unwrap_err();
    assert!(matches!(err, ModelError::BadShape { .. }), "{err:?}");
}

#[test]
fn link_without_inertia_source_is_rejected() {
    let err = load_edited("inertia_diag_kg_m2 = [1e-05, 2e-05, 1.3e-05]\n", "").unwrap_err();
    assert!(matches!(err, ModelError::BadInertia(_)), "{err:?}");
    let err = load_edited("[1e-05, 2e-05, 1.3e-05]", "[1e-05, 2e-05, 1.0]").unwrap_err();
    assert!(matches!(err, ModelError::BadInertia(_)), "{err:?}");
}

#[test]
fn two_parents_are_rejected() {
    let err = load_edited(
        "child = \"right_hip_pitch_link\"",
        "child = \"left_hip_pitch_link\"",
    )
    .unwrap_err();
    assert!(matches!(err, ModelError::MultipleParents(_)), "{err:?}");
}

#[test]
fn missing_frame_is_rejected() {
    let err = load_edited(
        "name = \"head_camera\"\nparent",
        "name = \"face_camera\"\nparent",
    )
    .unwrap_err();
    // The camera names head_camera, which now does not exist.
    assert!(
        matches!(
            err,
            ModelError::UnknownFrame { .. } | ModelError::MissingFrame(_)
        ),
        "{err:?}"
    );
}

#[test]
fn missing_file_is_an_io_error() {
    let err = RobotModel::load("/nonexistent/robot.toml").unwrap_err();
    assert!(matches!(err, ModelError::Io { .. }));
    assert_eq!(
        err.to_string(),
        "cannot read robot description /nonexistent/robot.toml"
    );
}
