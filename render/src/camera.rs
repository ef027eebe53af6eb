//! Orthographic and perspective cameras.
//!
//! Camera space: x right, y up, z toward the viewer (the camera looks along -z). Image pixels:
//! x right, y down, origin at the top-left corner; pixel (i, j) covers [i, i+1) x [j, j+1), so
//! its centre is at (i + 0.5, j + 0.5).
use crate::error::SceneError;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The projection of a camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// `height`: the world-space height of the view (vertical fit); the width follows the
    /// image aspect ratio.
    Orthographic { height: f64 },
    /// `fov_y`: the vertical field of view, radians.
    Perspective { fov_y: f64 },
}

/// Largest image the renderer accepts, in pixels (16384 x 16384, i.e. 2^28: one 16k-wide
/// square frame; a render holds about 60 bytes per pixel). [`crate::integrator::render`]
/// refuses larger cameras, so pixel indices never overflow.
pub const MAX_PIXELS: u64 = 1 << 28;

/// A camera placed in the world, for an image of `width` x `height` pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub position: DVec3,
    /// Camera-space axes in world coordinates (orthonormal, right-handed: right x up = back).
    pub right: DVec3,
    pub up: DVec3,
    /// Camera +z: from the look-at point toward the camera.
    pub back: DVec3,
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
}

/// JSON form of a camera (the scene's `camera` object).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// "orthographic" or "perspective".
    pub projection: String,
    pub position: [f64; 3],
    pub look_at: [f64; 3],
    #[serde(default = "default_up")]
    pub up: [f64; 3],
    /// Orthographic: the world height of the view.
    #[serde(default)]
    pub ortho_scale: Option<f64>,
    /// Perspective: vertical field of view, degrees.
    #[serde(default)]
    pub fov_deg: Option<f64>,
}

fn default_up() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}

impl CameraSpec {
    /// The camera for an image of `width` x `height`; errors name the offending key.
    pub fn to_camera(&self, width: u32, height: u32) -> Result<Camera, SceneError> {
        let projection = match self.projection.as_str() {
            "orthographic" => {
                let h = self
                    .ortho_scale
                    .ok_or("camera.ortho_scale is required for an orthographic camera")?;
                if !(h.is_finite() && h > 0.0) {
                    return Err(SceneError(format!(
                        "camera.ortho_scale must be a positive number, got {h}"
                    )));
                }
                if self.fov_deg.is_some() {
                    return Err(
                        "camera.fov_deg is for perspective cameras; this one is orthographic"
                            .into(),
                    );
                }
                Projection::Orthographic { height: h }
            }
            "perspective" => {
                let f = self
                    .fov_deg
                    .ok_or("camera.fov_deg is required for a perspective camera")?;
                if !(f.is_finite() && f > 0.0 && f < 180.0) {
                    return Err(SceneError(format!(
                        "camera.fov_deg must be in (0, 180) degrees, got {f}"
                    )));
                }
                if self.ortho_scale.is_some() {
                    return Err(
                        "camera.ortho_scale is for orthographic cameras; this one is perspective"
                            .into(),
                    );
                }
                Projection::Perspective {
                    fov_y: f.to_radians(),
                }
            }
            other => {
                return Err(SceneError(format!(
                "camera.projection must be \"orthographic\" or \"perspective\", got \"{other}\""
            )))
            }
        };
        let v = |a: [f64; 3]| DVec3::from_array(a);
        for (k, a) in [
            ("position", self.position),
            ("look_at", self.look_at),
            ("up", self.up),
        ] {
            if !a.iter().all(|x| x.is_finite()) {
                return Err(SceneError(format!("camera.{k} must be finite, got {a:?}")));
            }
        }
        Camera::look_at(
            v(self.position),
            v(self.look_at),
            v(self.up),
            projection,
            width,
            height,
        )
    }
}

impl Camera {
    /// A camera at `position` looking at `target` with `up` as the approximate up direction.
    pub fn look_at(
        position: DVec3,
        target: DVec3,
        up: DVec3,
        projection: Projection,
        width: u32,
        height: u32,
    ) -> Result<Camera, SceneError> {
        if width == 0 || height == 0 {
            return Err(SceneError(format!(
                "image size must be positive, got {width} x {height}"
            )));
        }
        let unit = crate::light::unit_direction;
        let Some(back) = unit(position - target) else {
            return Err(if position == target {
                "camera.position and camera.look_at coincide"
            } else {
                "camera.position - camera.look_at overflows f64"
            }
            .into());
        };
        let Some(right) = unit(up.cross(back)) else {
            return Err(if up.is_finite() && up.cross(back).is_finite() {
                "camera.up is parallel to the viewing direction"
            } else {
                "camera.up overflows f64"
            }
            .into());
        };
        let up = back.cross(right);
        Ok(Camera {
            position,
            right,
            up,
            back,
            projection,
            width,
            height,
        })
    }

    /// Half extents of the image plane at unit distance (perspective) or in world units
    /// (orthographic).
    fn half_extent(&self) -> (f64, f64) {
        let aspect = self.width as f64 / self.height as f64;
        let hh = match self.projection {
            Projection::Orthographic { height } => 0.5 * height,
            Projection::Perspective { fov_y } => (0.5 * fov_y).tan(),
        };
        (hh * aspect, hh)
    }

    /// The primary ray (origin, unit direction) through the continuous pixel position (px, py).
    pub fn ray(&self, px: f64, py: f64) -> (DVec3, DVec3) {
        let (hw, hh) = self.half_extent();
        let u = (2.0 * px / self.width as f64 - 1.0) * hw;
        let v = (1.0 - 2.0 * py / self.height as f64) * hh;
        match self.projection {
            Projection::Orthographic { .. } => {
                (self.position + self.right * u + self.up * v, -self.back)
            }
            Projection::Perspective { .. } => (
                self.position,
                (self.right * u + self.up * v - self.back).normalize(),
            ),
        }
    }

    /// The continuous pixel position of a world point (inverse of [`Camera::ray`]); None for a
    /// point behind a perspective camera.
    pub fn project(&self, p: DVec3) -> Option<(f64, f64)> {
        let d = p - self.position;
        let (x, y, z) = (d.dot(self.right), d.dot(self.up), d.dot(self.back));
        let (hw, hh) = self.half_extent();
        let (u, v) = match self.projection {
            Projection::Orthographic { .. } => (x, y),
            Projection::Perspective { .. } => {
                if z >= 0.0 {
                    return None;
                }
                (x / -z, y / -z)
            }
        };
        Some((
            (u / hw + 1.0) * 0.5 * self.width as f64,
            (1.0 - v / hh) * 0.5 * self.height as f64,
        ))
    }

    /// Direction from a point toward the camera (the view direction wo of a shading point).
    pub fn toward_camera(&self, p: DVec3) -> DVec3 {
        match self.projection {
            Projection::Orthographic { .. } => self.back,
            Projection::Perspective { .. } => (self.position - p).normalize(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ortho_camera_matches_the_cycles_swatch_convention() {
        // The shared Cycles swatches: camera at (0, 0, 100) looking down -z, ortho_scale 30 with
        // vertical fit, 400 x 500 px; u = (x + 12)/0.06, v = (15 - y)/0.06.
        let c = CameraSpec {
            projection: "orthographic".into(),
            position: [0.0, 0.0, 100.0],
            look_at: [0.0, 0.0, 0.0],
            up: [0.0, 1.0, 0.0],
            ortho_scale: Some(30.0),
            fov_deg: None,
        }
        .to_camera(400, 500)
        .unwrap();
        for (x, y) in [(0.0, 0.0), (-10.0, 13.0), (2.0, -13.0), (-12.0, 15.0)] {
            let (u, v) = c.project(DVec3::new(x, y, -0.5)).unwrap();
            assert!((u - (x + 12.0) / 0.06).abs() < 1e-9, "{x} {u}");
            assert!((v - (15.0 - y) / 0.06).abs() < 1e-9, "{y} {v}");
        }
        let (o, d) = c.ray(200.0, 250.0);
        assert!(
            (o - DVec3::new(0.0, 0.0, 100.0)).length() < 1e-12 && (d + DVec3::Z).length() < 1e-12
        );
    }

    #[test]
    fn ray_and_project_are_inverse() {
        let c = Camera::look_at(
            DVec3::new(3.0, 2.0, 10.0),
            DVec3::new(0.0, 0.5, 0.0),
            DVec3::Y,
            Projection::Perspective { fov_y: 0.7 },
            320,
            240,
        )
        .unwrap();
        for (px, py) in [(0.5, 0.5), (160.0, 120.0), (319.5, 10.25)] {
            let (o, d) = c.ray(px, py);
            let (u, v) = c.project(o + d * 7.3).unwrap();
            assert!((u - px).abs() < 1e-9 && (v - py).abs() < 1e-9);
        }
        // Pixel y grows downward: a point above the look-at point is in the upper half.
        let (_, v) = c.project(DVec3::new(0.0, 1.5, 0.0)).unwrap();
        assert!(v < 120.0);
        assert!(c.project(DVec3::new(3.0, 2.0, 20.0)).is_none());
    }

    #[test]
    fn bad_cameras_name_the_key() {
        let mut s = CameraSpec {
            projection: "fisheye".into(),
            position: [0.0, 0.0, 1.0],
            look_at: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            ortho_scale: None,
            fov_deg: None,
        };
        assert!(s
            .to_camera(10, 10)
            .unwrap_err()
            .message()
            .contains("camera.projection"));
        s.projection = "orthographic".into();
        assert!(s
            .to_camera(10, 10)
            .unwrap_err()
            .message()
            .contains("ortho_scale"));
        s.ortho_scale = Some(-1.0);
        assert!(s
            .to_camera(10, 10)
            .unwrap_err()
            .message()
            .contains("ortho_scale"));
        s.ortho_scale = Some(1.0);
        s.up = [0.0, 0.0, 1.0];
        assert!(s.to_camera(10, 10).unwrap_err().message().contains("up"));
    }
}
