//! Conversions between the kinematics crate's nalgebra types (f64) and rapier's glam types (f32).

use mate_kinematics::Shape;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// An nalgebra isometry as a rapier pose.
pub(crate) fn iso_to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.into_inner();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// A rapier pose as an nalgebra isometry.
pub(crate) fn pose_to_iso(pose: &Pose) -> Isometry3<f64> {
    let t = pose.translation;
    let r = pose.rotation;
    Isometry3::from_parts(
        Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(r.w),
            f64::from(r.x),
            f64::from(r.y),
            f64::from(r.z),
        )),
    )
}

/// The rapier shape of a primitive and the fix-up from the file's shape frame (cylinders lie
/// along z in the file, along y in rapier).
pub(crate) fn shape_of(shape: &Shape) -> (SharedShape, Isometry3<f64>) {
    let y_to_z = Isometry3::rotation(Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0));
    match *shape {
        Shape::Capsule { radius_m, length_m } => (
            SharedShape::capsule_z((length_m / 2.0) as f32, radius_m as f32),
            Isometry3::identity(),
        ),
        Shape::Cylinder { radius_m, length_m } => (
            SharedShape::cylinder((length_m / 2.0) as f32, radius_m as f32),
            y_to_z,
        ),
        Shape::Box { half_extents_m: h } => (
            SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32),
            Isometry3::identity(),
        ),
        Shape::Sphere { radius_m } => (SharedShape::ball(radius_m as f32), Isometry3::identity()),
    }
}

/// Yaw about world z (rad) and tilt of the body z axis from the vertical (rad).
pub(crate) fn yaw_and_tilt(rotation: &Rotation) -> (f64, f64) {
    let (x, y, z, w) = (
        f64::from(rotation.x),
        f64::from(rotation.y),
        f64::from(rotation.z),
        f64::from(rotation.w),
    );
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    let up_z = 1.0 - 2.0 * (x * x + y * y);
    (yaw, up_z.clamp(-1.0, 1.0).acos())
}
