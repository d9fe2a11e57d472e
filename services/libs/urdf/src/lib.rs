//! A MATE robot file as URDF, so the robot the physics authority simulates can be opened in
//! rerun, Foxglove, MuJoCo, RViz or any URDF tool.
//!
//! The input is a validated [`RobotModel`] (the robot file after `mate-kinematics` checked it),
//! so every inertia is resolved (given in the file or that of the link's first primitive) and every
//! axis is normalised. The mapping is one to one except where URDF has no equivalent:
//!
//! - links → `<link>` with `<inertial>` (centre of mass, mass, diagonal inertia: the file stores
//!   principal moments on link-aligned axes) and one `<visual>` + `<collision>` per primitive;
//! - a capsule, which URDF lacks, → its cylinder and the two end spheres at ±length/2 along the
//!   shape's z (the same solid, three URDF geometries);
//! - revolute joints → `<joint type="revolute">`: origin (the joint frame in the parent at q = 0),
//!   axis, `<limit lower upper effort velocity>`, `<dynamics damping>` from the PD damping hint;
//!   the child link frame is the joint frame rotated by q, which is URDF's convention;
//! - fixed frames (task frames, soles, cameras' mount) → a massless link on a fixed joint, named
//!   as in the file, so tools can show and look up `head_camera` or `left_palm`;
//! - the floating base is the URDF root; URDF has no floating joint (tools add their own).
//!
//! The output is a pure function of the model: same file, same bytes.

use std::fmt::Write as _;

use mate_kinematics::{Collision, RobotModel, Shape};
use nalgebra::Isometry3;

/// The URDF document of `model`, as UTF-8 XML.
pub fn to_urdf(model: &RobotModel) -> String {
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\"?>\n");
    let _ = writeln!(
        out,
        "<!-- Written by mate-urdf from the MATE robot file of {}; capsules are a cylinder and \
         two spheres. -->",
        escape(model.name())
    );
    let _ = writeln!(out, "<robot name=\"{}\">", escape(model.name()));
    for link in model.links() {
        let _ = writeln!(out, "  <link name=\"{}\">", escape(&link.name));
        let c = link.com_m;
        let i = link.inertia_diag_kg_m2;
        let _ = writeln!(out, "    <inertial>");
        let _ = writeln!(
            out,
            "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>",
            triple([c.x, c.y, c.z])
        );
        let _ = writeln!(out, "      <mass value=\"{}\"/>", num(link.mass_kg));
        let _ = writeln!(
            out,
            "      <inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{}\" iyz=\"0\" izz=\"{}\"/>",
            num(i.x),
            num(i.y),
            num(i.z)
        );
        let _ = writeln!(out, "    </inertial>");
        for collision in &link.collisions {
            for (pose, geometry) in geometries(collision) {
                for element in ["visual", "collision"] {
                    let _ = writeln!(out, "    <{element}>");
                    let _ = writeln!(out, "      {}", origin(&pose));
                    let _ = writeln!(out, "      <geometry>{geometry}</geometry>");
                    let _ = writeln!(out, "    </{element}>");
                }
            }
        }
        out.push_str("  </link>\n");
    }
    for joint in model.joints() {
        let parent = &model.links()[joint.parent_link].name;
        let child = &model.links()[joint.child_link].name;
        let a = joint.axis;
        let _ = writeln!(
            out,
            "  <joint name=\"{}\" type=\"revolute\">",
            escape(&joint.name)
        );
        let _ = writeln!(out, "    <parent link=\"{}\"/>", escape(parent));
        let _ = writeln!(out, "    <child link=\"{}\"/>", escape(child));
        let _ = writeln!(out, "    {}", origin(&joint.parent_from_joint));
        let _ = writeln!(out, "    <axis xyz=\"{}\"/>", triple([a.x, a.y, a.z]));
        let _ = writeln!(
            out,
            "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
            num(joint.lower_rad),
            num(joint.upper_rad),
            num(joint.effort_n_m),
            num(joint.velocity_rad_per_sec)
        );
        let _ = writeln!(
            out,
            "    <dynamics damping=\"{}\"/>",
            num(joint.kd_n_m_s_per_rad)
        );
        out.push_str("  </joint>\n");
    }
    for frame in model.frames() {
        let parent = &model.links()[frame.link].name;
        let _ = writeln!(out, "  <link name=\"{}\"/>", escape(&frame.name));
        let _ = writeln!(
            out,
            "  <joint name=\"{}_fixed\" type=\"fixed\">",
            escape(&frame.name)
        );
        let _ = writeln!(out, "    <parent link=\"{}\"/>", escape(parent));
        let _ = writeln!(out, "    <child link=\"{}\"/>", escape(&frame.name));
        let _ = writeln!(out, "    {}", origin(&frame.link_from_frame));
        out.push_str("  </joint>\n");
    }
    out.push_str("</robot>\n");
    out
}

/// URDF geometries (pose in the link, XML element) of one primitive.
fn geometries(collision: &Collision) -> Vec<(Isometry3<f64>, String)> {
    let at = collision.link_from_shape;
    match collision.shape {
        Shape::Sphere { radius_m } => vec![(at, format!("<sphere radius=\"{}\"/>", num(radius_m)))],
        Shape::Box { half_extents_m: h } => vec![(
            at,
            format!(
                "<box size=\"{}\"/>",
                triple([2.0 * h.x, 2.0 * h.y, 2.0 * h.z])
            ),
        )],
        Shape::Cylinder { radius_m, length_m } => vec![(at, cylinder(radius_m, length_m))],
        Shape::Capsule { radius_m, length_m } => {
            let cap = |sign: f64| at * nalgebra::Translation3::new(0.0, 0.0, sign * 0.5 * length_m);
            let sphere = format!("<sphere radius=\"{}\"/>", num(radius_m));
            vec![
                (at, cylinder(radius_m, length_m)),
                (cap(1.0), sphere.clone()),
                (cap(-1.0), sphere),
            ]
        }
    }
}

fn cylinder(radius_m: f64, length_m: f64) -> String {
    format!(
        "<cylinder radius=\"{}\" length=\"{}\"/>",
        num(radius_m),
        num(length_m)
    )
}

/// `<origin xyz rpy>` of a pose; rpy is URDF's (`Rz(yaw) * Ry(pitch) * Rx(roll)`), as in the
/// robot file.
fn origin(pose: &Isometry3<f64>) -> String {
    let t = pose.translation.vector;
    let (roll, pitch, yaw) = pose.rotation.euler_angles();
    format!(
        "<origin xyz=\"{}\" rpy=\"{}\"/>",
        triple([t.x, t.y, t.z]),
        triple([roll, pitch, yaw])
    )
}

fn triple(v: [f64; 3]) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

/// Shortest decimal that reads back to the same f64, with -0 written as 0 and values within
/// 1e-15 of zero (rotation round-off) as 0.
fn num(x: f64) -> String {
    if x.abs() < 1e-15 {
        "0".to_string()
    } else {
        format!("{x}")
    }
}

/// XML attribute escaping (robot files allow any name characters).
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g1() -> RobotModel {
        RobotModel::builtin_g1().expect("the embedded G1 loads")
    }

    #[test]
    fn every_link_joint_and_frame_is_written_once() {
        let model = g1();
        let urdf = to_urdf(&model);
        let links = urdf.matches("<link name=").count();
        assert_eq!(links, model.links().len() + model.frames().len());
        assert_eq!(
            urdf.matches("type=\"revolute\"").count(),
            model.joints().len()
        );
        assert_eq!(urdf.matches("type=\"fixed\"").count(), model.frames().len());
        for joint in model.joints() {
            assert!(urdf.contains(&format!("<joint name=\"{}\"", joint.name)));
        }
    }

    #[test]
    fn same_model_same_bytes() {
        assert_eq!(to_urdf(&g1()), to_urdf(&g1()));
    }

    #[test]
    fn a_capsule_is_a_cylinder_and_two_spheres() {
        let capsule = Collision {
            shape: Shape::Capsule {
                radius_m: 0.05,
                length_m: 0.3,
            },
            link_from_shape: Isometry3::translation(0.0, 0.0, -0.2),
        };
        let parts = geometries(&capsule);
        assert_eq!(parts.len(), 3);
        assert!(
            parts[0]
                .1
                .starts_with("<cylinder radius=\"0.05\" length=\"0.3\"")
        );
        let z: Vec<f64> = parts.iter().map(|(p, _)| p.translation.z).collect();
        assert!(
            (z[1] - -0.05).abs() < 1e-12 && (z[2] - -0.35).abs() < 1e-12,
            "{z:?}"
        );
    }

    #[test]
    fn origins_round_trip_through_rpy() {
        let pose = Isometry3::from_parts(
            nalgebra::Translation3::new(0.1, -0.2, 0.3),
            nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.4, 1.2),
        );
        let text = origin(&pose);
        let rpy: Vec<f64> = text
            .split("rpy=\"")
            .nth(1)
            .and_then(|s| s.split('"').next())
            .map(|s| s.split(' ').map(|v| v.parse().unwrap()).collect())
            .unwrap();
        let back = nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        assert!(back.angle_to(&pose.rotation) < 1e-12);
    }

    #[test]
    fn names_are_escaped() {
        assert_eq!(escape("a\"<b>&"), "a&quot;&lt;b&gt;&amp;");
    }
}
