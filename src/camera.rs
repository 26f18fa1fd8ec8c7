//! The cameras, on the CPU, shared by the rasteriser and the path tracer: the view's projection
//! ([`ViewProjection`], what the forward pass draws with), its primary rays ([`CameraRays`], what
//! the path tracer traces and what `renderer::plot` uses to know where a pixel of an orthographic
//! view looks), both with the depth range [`Forest::view_depth_range`] gives them, and the sun's
//! shadow camera ([`SunShadowFit`], [`shadow_map_texels`]).

use crate::forest::Forest;
use crate::scene::{Camera, Scene, ShadowMapSize};
use glam::dcamera::rh as glam_camera;
use glam::{DMat4, DVec3, Vec3};

/// The rasteriser's projection of a camera, for a frame whose positions are relative to an origin
/// (the renderer's frame origin).
#[derive(Debug, Clone, Copy)]
pub struct ViewProjection {
    /// Frame → clip: the eye's translation folded into the matrix in f64 (a point's error is then
    /// relative to its distance from the eye).
    pub clip_from_frame: DMat4,
    /// Clip → directions from the eye, which it keeps at the origin, so that the camera rays'
    /// directions do not depend on how far the eye is.
    pub eye_rays_from_clip: DMat4,
}

impl ViewProjection {
    /// The projection of `cam` for positions relative to `origin`. Near plane: 5 cm, or closer for
    /// a camera close to a small scene ([`Forest::view_depth_range`], shared with the path tracer).
    /// The perspective far plane is at infinity (an infinite ground reaches the horizon) with
    /// reversed Z, whose float depth keeps the same relative precision at every distance; the
    /// range's far end ends an orthographic view.
    pub fn new(cam: &Camera, forest: &Forest, origin: DVec3) -> ViewProjection {
        let (near, far) = forest.view_depth_range(cam.eye);
        let view = glam_camera::view::look_to_mat4(
            DVec3::ZERO,
            (cam.target - cam.eye).normalize(),
            cam.up.normalize(),
        );
        let aspect = cam.width as f64 / cam.height as f64;
        let proj = match cam.projection {
            // Vulkan clip space: depth in [0, 1] (1 at the near plane, 0 at infinity), +Y down.
            crate::scene::Projection::Perspective => {
                glam_camera::proj::vulkan::perspective_infinite_reverse(
                    cam.vfov_deg.to_radians(),
                    aspect,
                    near,
                )
            }
            // Parallel rays from the eye's plane to past the scene's farthest corner, reversed
            // (depth 1 at the eye's plane, 0 at `far`); an infinite ground ends at `far`.
            crate::scene::Projection::Orthographic { height } => {
                let (hw, hh) = (0.5 * height * aspect, 0.5 * height);
                glam_camera::proj::vulkan::orthographic(-hw, hw, -hh, hh, far, 0.0)
            }
        };
        let vp = proj * view;
        ViewProjection {
            clip_from_frame: vp * DMat4::from_translation(origin - cam.eye),
            eye_rays_from_clip: vp.inverse(),
        }
    }
}

/// The sun's orthographic shadow camera, fitted to the trees as the sun sees them.
#[derive(Debug, Clone, Copy)]
pub struct SunShadowFit {
    /// Frame → the shadow map's clip space (+Y up, no flip; depth in [0, 1]).
    pub clip_from_frame: DMat4,
    /// One texel's width (m) for a map `resolution` texels a side.
    pub texel: f64,
}

impl SunShadowFit {
    /// The fit of [`shadow_fit_bounds`] seen along `sun` (the direction toward the sun), for
    /// positions relative to `origin`, with the margin [`shadow_fit_pad`] on each side; `None`
    /// for a forest without trees.
    pub fn new(
        sun: DVec3,
        forest: &Forest,
        origin: DVec3,
        resolution: u32,
    ) -> Option<SunShadowFit> {
        let (lo, hi) = shadow_fit_bounds(forest)?;
        let centre = (lo + hi) * 0.5 - origin;
        let radius = (hi - lo).length() * 0.5 + 0.1;
        let up = if sun.y.abs() > 0.99 {
            DVec3::Z
        } else {
            DVec3::Y
        };
        let lview = glam_camera::view::look_at_mat4(centre + sun * radius * 2.0, centre, up);
        let (mut mn, mut mx) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for i in 0..8 {
            let c = DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            ) - origin;
            let p = lview.transform_point3(c);
            mn = mn.min(p);
            mx = mx.max(p);
        }
        let pad = shadow_fit_pad((mx - mn).max_element());
        let lproj = glam_camera::proj::directx::orthographic(
            mn.x - pad,
            mx.x + pad,
            mn.y - pad,
            mx.y + pad,
            -mx.z - pad,
            -mn.z + pad,
        );
        Some(SunShadowFit {
            clip_from_frame: lproj * lview,
            texel: ((mx.x - mn.x).max(mx.y - mn.y) + 2.0 * pad) / resolution as f64,
        })
    }
}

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

/// The exposure `scene`'s PNGs are shown at: [`crate::display::metered_exposure`] of its camera on its sun and
/// its sky, whose band-2 SH `sky_sh9` gives (asked for only when the camera meters). The one rule
/// the renderer and the reference's PNG share.
pub fn scene_exposure(
    scene: &crate::scene::Scene,
    sky_sh9: impl FnOnce() -> Option<[Vec3; 9]>,
) -> f32 {
    let c = &scene.camera;
    let e = match c.metering {
        crate::display::Metering::Manual => Vec3::ZERO,
        crate::display::Metering::Incident => {
            crate::sky::horizontal_irradiance(scene.sun.as_ref(), sky_sh9().as_ref())
        }
    };
    crate::display::metered_exposure(c.exposure, c.metering, e)
}

/// What the sun's shadow map is fitted to: the trees' bounds, reaching down to the ground
/// (y = 0) when there is one, which receives the trees' shadows even where no tree stands on it
/// (leaves above the ground, not rooted in it).
pub fn shadow_fit_bounds(forest: &Forest) -> Option<(DVec3, DVec3)> {
    let (lo, hi) = forest.tree_bounds()?;
    let lo = if forest.ground.is_some() {
        lo.min(DVec3::new(lo.x, 0.0, lo.z))
    } else {
        lo
    };
    Some((lo, hi))
}

/// The margin the shadow map's fit leaves on each side of a box `extent` wide (m).
pub fn shadow_fit_pad(extent: f64) -> f64 {
    0.05 * extent + 0.01
}

/// Texels per median leaf width that `render.shadow_map = "auto"` gives the sun's shadow map: a
/// leaf's shadow is rasterised into the map, so the map resolves the leaves' gaps only when a
/// texel is a small fraction of a leaf (docs/lighting.md "Shadow map and PCF" has the measured
/// error against the texels per leaf).
pub const AUTO_SHADOW_TEXELS_PER_LEAF: f64 = 16.0;
/// The least and the most texels per side `"auto"` chooses: below the least a map costs next to
/// nothing; beyond the most the pass's cost grows with the texels (a third of a second at 8192
/// on a CPU device) for little image; a scene can still set any size up to 16384.
pub const AUTO_SHADOW_TEXELS: std::ops::RangeInclusive<u32> = 2048..=8192;

/// Texels per side of the sun's shadow map for `render.shadow_map`. `Auto`: a texel of
/// `1/AUTO_SHADOW_TEXELS_PER_LEAF` of the median leaf's width ([`Forest::median_leaf_width`])
/// over the widest the map's fit can be, whatever the sun (the trees' bounds down to the ground,
/// their diagonal, with the fit's 5 % pad on each side), rounded up to a multiple of 256 and kept
/// within [`AUTO_SHADOW_TEXELS`], the device's largest image side and an eighth of its
/// device-local heap for `layers` layers of 16-bit depth
/// ([`crate::passes::shadow::SHADOW_DEPTH_FORMAT`]).
pub fn shadow_map_texels(
    size: ShadowMapSize,
    forest: &Forest,
    layers: u32,
    max_side: u32,
    heap_bytes: u64,
) -> u32 {
    let (lo, hi) = AUTO_SHADOW_TEXELS.into_inner();
    let n = match size {
        ShadowMapSize::Texels(n) => return n,
        ShadowMapSize::Auto => match (forest.median_leaf_width(), shadow_fit_bounds(forest)) {
            (Some(w), Some((a, b))) if w > 0.0 => {
                let diagonal = (b - a).length();
                let extent = diagonal + 2.0 * shadow_fit_pad(diagonal);
                let n = (extent * AUTO_SHADOW_TEXELS_PER_LEAF / w)
                    .ceil()
                    .min(hi as f64) as u32;
                n.div_ceil(256) * 256
            }
            _ => lo,
        },
    };
    let mut n = n.clamp(lo, hi).min(max_side);
    while n > 256 && layers as u64 * 2 * (n as u64).pow(2) > heap_bytes / 8 {
        n /= 2;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `render.shadow_map = "auto"` keeps its documented rule on forests of different sizes: a
    /// texel at most 1/16 of the median leaf's width over the widest fit unless the map is at its
    /// most texels, a multiple of 256 within the range, the device's side and memory obeyed; an
    /// explicit size is kept as given.
    #[test]
    fn the_auto_shadow_map_resolves_the_median_leaf() {
        let heap = 1u64 << 34;
        for count in [1, 3, 10] {
            let scene = Scene::default_forest(&[format!("forest.count={count}")]).expect("scene");
            let forest = Forest::build(&scene).expect("forest");
            let w = forest.median_leaf_width().expect("leaves");
            let (a, b) = forest.tree_bounds().expect("trees");
            let extent = (b - DVec3::new(a.x, 0.0, a.z)).length() * 1.1 + 0.02;
            let n = shadow_map_texels(ShadowMapSize::Auto, &forest, 1, 16384, heap);
            assert!(
                AUTO_SHADOW_TEXELS.contains(&n) && n.is_multiple_of(256),
                "{count} trees: {n}"
            );
            let texel = extent / n as f64;
            assert!(
                texel <= w / AUTO_SHADOW_TEXELS_PER_LEAF || n == *AUTO_SHADOW_TEXELS.end(),
                "{count} trees: texel {texel} m, leaf {w} m, {n} texels"
            );
            // The step below: one multiple of 256 fewer would not resolve the leaf.
            if n > *AUTO_SHADOW_TEXELS.start() && n < *AUTO_SHADOW_TEXELS.end() {
                assert!(extent / (n - 256) as f64 > w / AUTO_SHADOW_TEXELS_PER_LEAF);
            }
            println!("{count} trees: median leaf {w:.4} m, fit ≤ {extent:.1} m → {n} texels");
            assert_eq!(
                shadow_map_texels(ShadowMapSize::Auto, &forest, 1, 1024, heap),
                1024
            );
            // Two layers of 16-bit depth within an eighth of a 128 MiB heap: 2048² · 2 · 2 = 16 MiB.
            let small = shadow_map_texels(ShadowMapSize::Auto, &forest, 2, 16384, 128 << 20);
            assert!(small <= 2048, "{small}");
            let fixed = ShadowMapSize::Texels(777);
            assert_eq!(shadow_map_texels(fixed, &forest, 2, 16384, heap), 777);
        }
    }
}
