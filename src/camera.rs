//! The CPU camera's primary rays, matching the rasteriser's projection: what the path tracer
//! traces and what `renderer::plot` uses to know where a pixel of an orthographic view looks.

use crate::forest::Forest;
use crate::scene::Scene;
use glam::{DVec3, Vec3};

/// Primary-ray generation, matching the rasteriser's projection. Rays are generated in the
/// geometry's frame (relative to [`SceneGeometry::origin`]) and start where they enter the
/// scene's bounds, the step from the eye taken in `f64`: an eye kilometres away gives the same
/// hit points, to `f32` precision of the scene's own size, as a near one (docs/lighting.md "The
/// reference path tracer").
#[derive(Debug, Clone, Copy)]
pub(crate) struct CameraRays {
    /// The eye relative to the geometry's origin.
    eye: DVec3,
    /// The scene's bounds relative to the geometry's origin, when it has any geometry.
    bounds: Option<(DVec3, DVec3)>,
    pub(crate) width: u32,
    pub(crate) height: u32,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_half: f32,
    aspect: f32,
    near: f32,
    /// Half the width and height (m) of an orthographic view (`None`: perspective).
    ortho: Option<(f64, f64)>,
    /// The rasteriser's far plane from the eye's plane (orthographic views end there).
    far: f64,
}

impl CameraRays {
    pub(crate) fn new(scene: &Scene, forest: &Forest, origin: DVec3) -> CameraRays {
        let cam = &scene.camera;
        let f = (cam.target - cam.eye).normalize_or(DVec3::NEG_Z);
        let r = f.cross(cam.up).normalize_or(DVec3::X);
        let u = r.cross(f);
        // The rasteriser's depth range (Forest::view_depth_range).
        let (near, far) = forest.view_depth_range(cam.eye);
        CameraRays {
            eye: cam.eye - origin,
            bounds: forest.bounds().map(|(lo, hi)| (lo - origin, hi - origin)),
            width: cam.width,
            height: cam.height,
            forward: f.as_vec3(),
            right: r.as_vec3(),
            up: u.as_vec3(),
            tan_half: (cam.vfov_deg.to_radians() * 0.5).tan() as f32,
            aspect: (cam.width as f64 / cam.height.max(1) as f64) as f32,
            near: near as f32,
            ortho: match cam.projection {
                crate::scene::Projection::Perspective => None,
                crate::scene::Projection::Orthographic { height } => Some((
                    0.5 * height * cam.width as f64 / cam.height.max(1) as f64,
                    0.5 * height,
                )),
            },
            far,
        }
    }

    /// The ray through the image point `(x, y)` in pixels (row 0 at the top): its origin, its
    /// unit direction and its start `t` (at the near plane). The origin is the eye (for an
    /// orthographic camera, the pixel's point on the eye's plane) moved along the ray, in `f64`,
    /// to just before the ray enters the scene's bounds (not moved when it is inside them or the
    /// ray misses them), and the farthest `t` it sees: infinite, or an orthographic view's far
    /// plane, where the rasteriser's view ends too.
    pub(crate) fn ray(&self, x: f32, y: f32) -> (Vec3, Vec3, f32, f32) {
        let ndc_x = 2.0 * x / self.width as f32 - 1.0;
        let ndc_y = 1.0 - 2.0 * y / self.height as f32;
        let (start, d, t_near) = match self.ortho {
            // Parallel rays from the eye's plane (the rasteriser's near plane there).
            Some((hw, hh)) => (
                self.eye
                    + self.right.as_dvec3() * (ndc_x as f64 * hw)
                    + self.up.as_dvec3() * (ndc_y as f64 * hh),
                self.forward,
                0.0,
            ),
            None => {
                let d = (self.forward
                    + self.right * (ndc_x * self.tan_half * self.aspect)
                    + self.up * (ndc_y * self.tan_half))
                    .normalize();
                (
                    self.eye,
                    d,
                    (self.near / d.dot(self.forward).max(1e-6)) as f64,
                )
            }
        };
        let t0 = self.bounds.map_or(0.0, |(lo, hi)| {
            let dd = d.as_dvec3();
            let (a, b) = ((lo - start) / dd, (hi - start) / dd);
            let (enter, exit) = (a.min(b).max_element(), a.max(b).min_element());
            // A margin of a thousandth of the box: the f32 origin rounds at the scene's scale.
            let margin = 1e-3 * (hi - lo).length() + 1e-3;
            if enter.is_finite() && exit >= enter.max(0.0) {
                (enter - margin).max(0.0)
            } else {
                0.0
            }
        });
        let origin = (start + d.as_dvec3() * t0).as_vec3();
        let t_far = match self.ortho {
            Some(_) => (self.far - t0) as f32,
            None => f32::INFINITY,
        };
        (origin, d, (t_near - t0).max(0.0) as f32, t_far)
    }
}
