//! The head-mounted stereo camera: intrinsics, the two eyes' poses and their projections.
//!
//! The camera frame is the robot file's (`head_camera`): x along the optical axis, y left, z up.
//! The left eye sits at `+baseline/2` along y, the right one at `-baseline/2`, both looking along
//! x. Pixels: u to the right, v down, the principal point at the image centre; intrinsics follow
//! the pinhole convention `u = fx · x_right / depth + cx` with pixel centres at integers
//! (OpenCV), so `cx = (width - 1) / 2`.

use nalgebra::{Isometry3, Matrix4, Translation3};
use serde::Deserialize;

/// Settings of one stereo pair (each eye's image).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StereoConfig {
    /// Width of each eye's image (pixels).
    pub width_px: u32,
    /// Height of each eye's image (pixels).
    pub height_px: u32,
    /// Horizontal field of view of each eye (rad).
    pub horizontal_fov_rad: f64,
    /// Distance between the eyes (m).
    pub baseline_m: f64,
    /// Near clipping distance (m).
    pub near_m: f64,
    /// Far clipping distance (m).
    pub far_m: f64,
}

impl Default for StereoConfig {
    /// 640×480 per eye; baseline and field of view of the G1 file's `head_camera`.
    fn default() -> Self {
        Self {
            width_px: 640,
            height_px: 480,
            horizontal_fov_rad: 1.2,
            baseline_m: 0.06,
            near_m: 0.05,
            far_m: 40.0,
        }
    }
}

/// Pinhole intrinsics of one eye (pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along u.
    pub fx_px: f64,
    /// Focal length along v.
    pub fy_px: f64,
    /// Principal point u.
    pub cx_px: f64,
    /// Principal point v.
    pub cy_px: f64,
}

/// Which eye.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Eye {
    /// At `+baseline/2` along the camera's y; the left half of a side-by-side image.
    Left,
    /// At `-baseline/2`; the right half.
    Right,
}

impl StereoConfig {
    /// Why this configuration cannot render, if it cannot.
    pub fn problem(&self) -> Option<String> {
        let ok = self.width_px > 0
            && self.height_px > 0
            && self.width_px <= 4096
            && self.height_px <= 4096
            && self.horizontal_fov_rad.is_finite()
            && self.horizontal_fov_rad > 0.01
            && self.horizontal_fov_rad < 3.0
            && self.baseline_m.is_finite()
            && self.baseline_m >= 0.0
            && self.near_m.is_finite()
            && self.near_m > 0.0
            && self.far_m.is_finite()
            && self.far_m > self.near_m;
        (!ok).then(|| format!("invalid stereo camera settings {self:?}"))
    }

    /// Each eye's intrinsics (square pixels).
    pub fn intrinsics(&self) -> Intrinsics {
        let fx_px = (self.width_px as f64 / 2.0) / (self.horizontal_fov_rad / 2.0).tan();
        Intrinsics {
            fx_px,
            fy_px: fx_px,
            cx_px: (self.width_px as f64 - 1.0) / 2.0,
            cy_px: (self.height_px as f64 - 1.0) / 2.0,
        }
    }

    /// The eye's pose in the camera frame.
    pub fn camera_from_eye(&self, eye: Eye) -> Isometry3<f64> {
        let y = match eye {
            Eye::Left => self.baseline_m / 2.0,
            Eye::Right => -self.baseline_m / 2.0,
        };
        Isometry3::from_parts(Translation3::new(0.0, y, 0.0), Default::default())
    }

    /// Clip-space projection of the eye (wgpu: depth 0 at near, 1 at far) applied to points in
    /// the world: `clip = clip_from_world * p_in_world`.
    pub fn clip_from_world(&self, world_from_camera: &Isometry3<f64>, eye: Eye) -> Matrix4<f64> {
        let eye_from_world = (world_from_camera * self.camera_from_eye(eye)).inverse();
        // Camera axes (x forward, y left, z up) to view axes (x right, y up, looking along -z).
        #[rustfmt::skip]
        let view_from_eye = Matrix4::new(
            0.0, -1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, 0.0,
            -1.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        );
        let k = self.intrinsics();
        let (w, h) = (self.width_px as f64, self.height_px as f64);
        let (n, f) = (self.near_m, self.far_m);
        // The pixel-centre principal point (cx + 0.5) in the [0, w] raster convention.
        let (cx, cy) = (k.cx_px + 0.5, k.cy_px + 0.5);
        #[rustfmt::skip]
        let clip_from_view = Matrix4::new(
            2.0 * k.fx_px / w, 0.0, 1.0 - 2.0 * cx / w, 0.0,
            0.0, 2.0 * k.fy_px / h, 2.0 * cy / h - 1.0, 0.0,
            0.0, 0.0, f / (n - f), n * f / (n - f),
            0.0, 0.0, -1.0, 0.0,
        );
        clip_from_view * view_from_eye * eye_from_world.to_homogeneous()
    }

    /// Where a world point lands in the eye's image (u, v in pixels), if in front of it.
    pub fn project(
        &self,
        world_from_camera: &Isometry3<f64>,
        eye: Eye,
        p_in_world: &nalgebra::Point3<f64>,
    ) -> Option<(f64, f64)> {
        let p_in_eye = (world_from_camera * self.camera_from_eye(eye)).inverse() * p_in_world;
        if p_in_eye.x <= 0.0 {
            return None;
        }
        let k = self.intrinsics();
        Some((
            k.cx_px - k.fx_px * p_in_eye.y / p_in_eye.x,
            k.cy_px - k.fy_px * p_in_eye.z / p_in_eye.x,
        ))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector4};

    /// The GPU projection and the calibration published beside the frames must agree.
    #[test]
    fn clip_projection_matches_the_published_intrinsics() {
        let cfg = StereoConfig::default();
        let world_from_camera = Isometry3::new(
            nalgebra::Vector3::new(0.3, -0.2, 1.4),
            nalgebra::Vector3::new(0.0, 0.3, 0.4),
        );
        for eye in [Eye::Left, Eye::Right] {
            let clip = cfg.clip_from_world(&world_from_camera, eye);
            for p in [Point3::new(2.0, 0.5, 0.7), Point3::new(3.0, -1.0, 1.9)] {
                let (u, v) = cfg.project(&world_from_camera, eye, &p).unwrap();
                let c = clip * Vector4::new(p.x, p.y, p.z, 1.0);
                let (x_ndc, y_ndc, z_ndc) = (c.x / c.w, c.y / c.w, c.z / c.w);
                // Raster: pixel u covers [u - 0.5, u + 0.5] in the OpenCV convention.
                let u_gpu = (x_ndc + 1.0) / 2.0 * cfg.width_px as f64 - 0.5;
                let v_gpu = (1.0 - y_ndc) / 2.0 * cfg.height_px as f64 - 0.5;
                assert!(
                    (u - u_gpu).abs() < 1e-9 && (v - v_gpu).abs() < 1e-9,
                    "{eye:?} {p}"
                );
                assert!((0.0..1.0).contains(&z_ndc));
            }
        }
        // A point straight ahead of the left eye lands at its principal point.
        let ahead = world_from_camera * Point3::new(2.0, cfg.baseline_m / 2.0, 0.0);
        let (u, v) = cfg.project(&world_from_camera, Eye::Left, &ahead).unwrap();
        let k = cfg.intrinsics();
        assert!((u - k.cx_px).abs() < 1e-9 && (v - k.cy_px).abs() < 1e-9);
    }
}
