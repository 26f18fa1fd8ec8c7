//! The ground truth: a CPU path tracer over exactly the geometry and materials `render` draws.
//!
//! # What it computes
//! The scene's [`Forest`] (the same data the rasteriser draws: every leaf and bark triangle of
//! every instance, alpha-tested leaves cut where the leaf texture's alpha is below 0.5, and the
//! ground square) is flattened into one BVH (a CWBVH from the `obvhs` crate, built over `f32`
//! triangles relative to the scene's centre; the ground's plane is intersected analytically
//! beside it).
//! Materials (docs/lighting.md):
//! - leaves: two-sided Lambertian, reflectance `ρ_r` back to the side the light came from and
//!   diffuse transmittance `ρ_t` to the other side;
//! - bark and ground: Lambertian albedo `a`, both faces (nothing transmitted).
//!
//! Shading uses the interpolated vertex normal, as the rasteriser does (the leaf's flat normal on
//! leaves, the mesh's smooth normals on bark); which side of a surface a direction is on is
//! decided by the triangle's own (geometric) normal, and a direction the two disagree about
//! carries no light.
//!
//! Lights: the directional sun (irradiance `E_sun` on a plane facing it, next-event estimation
//! with an alpha-tested shadow ray) and the sky ([`SkyRadiance::radiance`], zero below the
//! horizon), sampled at every vertex both from a tabulated importance distribution of the sky
//! ([`sky_sampler`]) and by the BSDF, the two combined with the power heuristic (MIS). Paths are
//! cut by Russian roulette from the fourth vertex on (survival = the throughput's largest
//! channel, at most 0.95) and at [`ReferenceOptions::max_depth`] surface vertices.
//!
//! # Components (the same meaning as `render`'s, docs/lighting.md)
//! - `sun`: sun light arriving straight at the first surface the camera sees (the sun NEE at the
//!   first hit), reflected or transmitted to the eye;
//! - `sky`: sky light arriving straight at that first surface (the sky NEE and the BSDF-sampled
//!   rays that escape to the sky from the first hit, MIS-weighted), plus the sky the camera sees
//!   directly where its ray escapes;
//! - `indirect`: everything else — light scattered at least once more before the first surface;
//! - `total = sun + sky + indirect`.
//!
//! # Camera
//! As the rasteriser's (`camera::ViewProjection`): `look_at_rh(eye, target, up)`, vertical field of
//! view `vfov_deg`, aspect `width/height`, row 0 at the top. Each sample jitters uniformly inside
//! its pixel (box filter), and camera rays start at the rasteriser's near plane.
//!
//! # Sampling and determinism
//! Every pixel has its own sample stream ([`sampler`]: Owen-scrambled Sobol points by default,
//! one 4-D set per event of a path; independent PCG32 numbers with [`SamplerKind::Independent`]),
//! keyed by `(seed, spp, pixel index)`, so an image depends on the seed, the sample count and the
//! sampler alone, not on the number of threads or their schedule. Two renders that differ in seed
//! *or* in spp are statistically independent (a 64-spp image is not a prefix of the 1024-spp
//! one), so the error of one against another is honest.

pub mod flux;
pub mod geometry;
pub mod sampler;
pub mod sky_sampler;
pub mod sky_view;

use crate::camera::CameraRays;
use crate::component::Component;
use crate::forest::Forest;
use crate::scene::Scene;
use crate::sky::{SkyError, SkyRadiance};
use geometry::{Hit, SceneGeometry, NO_PRIM};
use glam::Vec3;
use rayon::prelude::*;
use sampler::PixelSampler;
pub use sampler::SamplerKind;
use sky_sampler::SkySampler;
use std::f32::consts::PI;
use std::sync::atomic::{AtomicU64, Ordering};

pub use geometry::Material;

/// Surface vertices after which Russian roulette may end a path (the first three are kept).
const RR_START_DEPTH: u32 = 3;

/// Options of one reference render.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceOptions {
    /// Samples per pixel (≥ 1).
    pub spp: u32,
    /// Seed of the random streams: the same seed gives the same image.
    pub seed: u64,
    /// Most surface vertices on a path (≥ 1; 1 = direct light only, no indirect).
    pub max_depth: u32,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Which numbers the paths draw ([`sampler`]).
    pub sampler: SamplerKind,
}

impl Default for ReferenceOptions {
    fn default() -> Self {
        ReferenceOptions {
            spp: 64,
            seed: 0,
            max_depth: 64,
            progress: false,
            sampler: SamplerKind::default(),
        }
    }
}

/// Figures of one reference render.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReferenceStats {
    pub spp: u32,
    /// Rays traced: camera, bounce and shadow rays (sun and sky).
    pub rays: u64,
    /// Seconds spent tracing (the BVH build excluded: see `build_seconds`).
    pub seconds: f64,
    pub rays_per_second: f64,
    /// Seconds the flattening and the BVH build took.
    pub build_seconds: f64,
    /// Triangles in the BVH.
    pub triangles: usize,
    /// Samples dropped because they were not finite (should be 0).
    pub dropped_samples: u64,
}

/// The components of a reference render: linear RGB radiance, row-major, row 0 at the top.
#[derive(Debug, Clone)]
pub struct ReferenceImages {
    pub width: u32,
    pub height: u32,
    pub sun: Vec<Vec3>,
    pub sky: Vec<Vec3>,
    pub indirect: Vec<Vec3>,
    /// Per pixel, the fraction of its camera rays whose first surface is a leaf (x), bark (y) or
    /// the ground (z); the rest saw the sky (docs/reference.md "Surface classes").
    pub classes: Vec<Vec3>,
    pub stats: ReferenceStats,
}

impl ReferenceImages {
    /// The sum of the components in `c` (`Total`, `Direct`, or one of them).
    pub fn get(&self, c: Component) -> Vec<Vec3> {
        let mask = c.mask();
        let mut out = vec![Vec3::ZERO; self.sun.len()];
        for (bit, img) in [(1, &self.sun), (2, &self.sky), (4, &self.indirect)] {
            if mask & bit != 0 {
                for (o, p) in out.iter_mut().zip(img) {
                    *o += *p;
                }
            }
        }
        out
    }

    /// `sun + sky + indirect`.
    pub fn total(&self) -> Vec<Vec3> {
        self.get(Component::Total)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error(transparent)]
    Sky(#[from] SkyError),
    #[error("reference: {0}")]
    Options(String),
    #[error("{file}: {message}")]
    Fluxes { file: String, message: String },
}

/// A scene made ready for path tracing (BVH built, sky tabulated), to render several times.
pub struct ReferenceScene {
    geometry: SceneGeometry,
    sky: Option<(SkyRadiance, SkySampler)>,
    /// Unit direction toward the sun and its irradiance, when the sun lights anything.
    sun: Option<(Vec3, Vec3)>,
    camera: CameraRays,
}

/// Radiance gathered by one camera sample, per component.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    sun: Vec3,
    sky: Vec3,
    indirect: Vec3,
    /// The camera ray's first surface (`None`: the sky).
    class: Option<geometry::SurfaceClass>,
}

/// `[sun, sky, indirect, classes]` accumulators of one pixel (classes: camera rays whose first
/// surface is a leaf, bark, the ground).
type Acc = [[f64; 3]; 4];

impl ReferenceScene {
    /// The sky the tracer lights with (as loaded and scaled), if the scene has one.
    pub fn sky(&self) -> Option<&SkyRadiance> {
        self.sky.as_ref().map(|(s, _)| s)
    }

    /// Flattens the forest into a BVH and tabulates the sky. `forest` must be
    /// `Forest::build(scene)`.
    pub fn new(scene: &Scene, forest: &Forest) -> Result<ReferenceScene, ReferenceError> {
        let sky = match &scene.sky {
            Some(s) => {
                let radiance = SkyRadiance::from_scene(s, scene.sun.as_ref())?;
                let sampler = SkySampler::new(&radiance);
                Some((radiance, sampler))
            }
            None => None,
        };
        let sun = scene
            .sun
            .as_ref()
            .filter(|s| s.is_up())
            .map(|s| (s.direction().as_vec3().normalize(), s.irradiance));
        let geometry = SceneGeometry::build(scene, forest);
        Ok(ReferenceScene {
            sky,
            sun,
            camera: CameraRays::new(scene, forest, geometry.origin),
            geometry,
        })
    }

    /// Triangles in the BVH.
    pub fn triangle_count(&self) -> usize {
        self.geometry.triangle_count()
    }

    /// Seconds the BVH build took.
    pub fn build_seconds(&self) -> f64 {
        self.geometry.build_seconds
    }

    /// Path traces the scene's camera view.
    pub fn render(&self, opts: &ReferenceOptions) -> Result<ReferenceImages, ReferenceError> {
        if opts.spp == 0 {
            return Err(ReferenceError::Options(
                "spp must be at least 1".to_string(),
            ));
        }
        if opts.max_depth == 0 {
            return Err(ReferenceError::Options(
                "max_depth must be at least 1".to_string(),
            ));
        }
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let start = std::time::Instant::now();
        let rays = AtomicU64::new(0);
        let dropped = AtomicU64::new(0);
        let bar = if opts.progress {
            let bar = indicatif::ProgressBar::new(h as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "reference {bar:40} {pos}/{len} rows, {elapsed} (eta {eta}) {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar.set_message(format!("{} spp", opts.spp));
            bar
        } else {
            indicatif::ProgressBar::hidden()
        };
        let mut acc: Vec<Acc> = vec![[[0.0; 3]; 4]; w * h];
        acc.par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(y, row)| {
                let mut row_rays = 0u64;
                let mut row_dropped = 0u64;
                for (x, px) in row.iter_mut().enumerate() {
                    let pixel = (y * w + x) as u64;
                    let mut rng = PixelSampler::new(opts.sampler, opts.seed, opts.spp, pixel);
                    for index in 0..opts.spp {
                        rng.start(index);
                        let [jx, jy] = rng.event2();
                        let s = self.trace(
                            x as f32 + jx,
                            y as f32 + jy,
                            opts.max_depth,
                            &mut rng,
                            &mut row_rays,
                        );
                        if !(s.sun.is_finite() && s.sky.is_finite() && s.indirect.is_finite()) {
                            row_dropped += 1;
                            continue;
                        }
                        for (a, v) in px.iter_mut().zip([s.sun, s.sky, s.indirect]) {
                            a[0] += v.x as f64;
                            a[1] += v.y as f64;
                            a[2] += v.z as f64;
                        }
                        if let Some(c) = s.class {
                            px[3][c as usize] += 1.0;
                        }
                    }
                }
                rays.fetch_add(row_rays, Ordering::Relaxed);
                dropped.fetch_add(row_dropped, Ordering::Relaxed);
                bar.inc(1);
            });
        bar.finish_and_clear();
        let seconds = start.elapsed().as_secs_f64();
        let inv = 1.0 / opts.spp as f64;
        let image = |k: usize| -> Vec<Vec3> {
            acc.iter()
                .map(|a| {
                    Vec3::new(
                        (a[k][0] * inv) as f32,
                        (a[k][1] * inv) as f32,
                        (a[k][2] * inv) as f32,
                    )
                })
                .collect()
        };
        let rays = rays.into_inner();
        Ok(ReferenceImages {
            width: w as u32,
            height: h as u32,
            sun: image(0),
            sky: image(1),
            indirect: image(2),
            classes: image(3),
            stats: ReferenceStats {
                spp: opts.spp,
                rays,
                seconds,
                rays_per_second: if seconds > 0.0 {
                    rays as f64 / seconds
                } else {
                    0.0
                },
                build_seconds: self.geometry.build_seconds,
                triangles: self.geometry.triangle_count(),
                dropped_samples: dropped.into_inner(),
            },
        })
    }

    /// One camera path through the image point `(px, py)`.
    fn trace(
        &self,
        px: f32,
        py: f32,
        max_depth: u32,
        rng: &mut PixelSampler,
        rays: &mut u64,
    ) -> Sample {
        let mut out = Sample::default();
        let (origin, dir, tmin, tmax) = self.camera.ray(px, py);
        *rays += 1;
        let Some(mut hit) = self
            .geometry
            .intersect_within(origin, dir, tmin, tmax, NO_PRIM)
        else {
            if let Some((sky, _)) = &self.sky {
                out.sky = sky.radiance(dir);
            }
            return out;
        };
        out.class = Some(self.geometry.surface_class(&hit));
        let mut dir = dir;
        let mut throughput = Vec3::ONE;
        let mut depth = 0u32;
        loop {
            let first = depth == 0;
            let m = self.geometry.material(&hit);
            let frame = LocalFrame::new(&hit, dir);
            let eps = offset_scale(hit.position);

            // Sun: next-event estimation.
            if let Some((ws, e_sun)) = self.sun {
                if let Some((f, cos)) = frame.eval(&m, ws) {
                    *rays += 1;
                    let o = frame.leave(hit.position, ws, eps);
                    if !self.geometry.occluded(o, ws, hit.prim) {
                        let c = throughput * f * e_sun * cos;
                        if first {
                            out.sun += c;
                        } else {
                            out.indirect += c;
                        }
                    }
                }
            }

            // Sky: light sampling, MIS-weighted against BSDF sampling.
            if let Some((sky, sampler)) = &self.sky {
                let [u0, u1, u2] = rng.event3();
                let (wi, pdf_light) = sampler.sample(u0, u1, u2);
                if pdf_light > 0.0 {
                    if let Some((f, cos)) = frame.eval(&m, wi) {
                        let l = sky.radiance(wi);
                        if l.max_element() > 0.0 {
                            *rays += 1;
                            let o = frame.leave(hit.position, wi, eps);
                            if !self.geometry.occluded(o, wi, hit.prim) {
                                let pdf_bsdf = frame.pdf(&m, wi);
                                let w = power_heuristic(pdf_light, pdf_bsdf);
                                let c = throughput * f * l * (cos * w / pdf_light);
                                if first {
                                    out.sky += c;
                                } else {
                                    out.indirect += c;
                                }
                            }
                        }
                    }
                }
            }

            // Continue the path by sampling the BSDF.
            let [u0, u1, u2] = rng.event3();
            let Some((wi, weight, pdf_bsdf)) = frame.sample(&m, u0, u1, u2) else {
                break;
            };
            throughput *= weight;
            if depth >= RR_START_DEPTH {
                let q = throughput.max_element().min(0.95);
                if q.is_nan() || q <= 0.0 || rng.event1() >= q {
                    break;
                }
                throughput /= q;
            }
            *rays += 1;
            let o = frame.leave(hit.position, wi, eps);
            match self.geometry.intersect(o, wi, 0.0, hit.prim) {
                None => {
                    if let Some((sky, sampler)) = &self.sky {
                        let l = sky.radiance(wi);
                        if l.max_element() > 0.0 {
                            let w = power_heuristic(pdf_bsdf, sampler.pdf(wi));
                            let c = throughput * l * w;
                            if first {
                                out.sky += c;
                            } else {
                                out.indirect += c;
                            }
                        }
                    }
                    break;
                }
                Some(next) => {
                    depth += 1;
                    if depth >= max_depth {
                        break;
                    }
                    hit = next;
                    dir = wi;
                }
            }
        }
        out
    }
}

/// Path traces `scene` (whose forest is `forest = Forest::build(scene)`): builds the BVH, then
/// renders. Use [`ReferenceScene`] to render one scene several times.
pub fn render_reference(
    scene: &Scene,
    forest: &Forest,
    opts: &ReferenceOptions,
) -> Result<ReferenceImages, ReferenceError> {
    ReferenceScene::new(scene, forest)?.render(opts)
}

/// Power heuristic (β = 2) weight of the strategy with density `a` against `b`.
fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 {
        a2 / (a2 + b2)
    } else {
        0.0
    }
}

/// How far a ray leaving a surface starts off it: relative to the distance from the geometry's
/// origin (the scene's centre), where its `f32` coordinates lose precision.
fn offset_scale(p: Vec3) -> f32 {
    1e-5 * (1.0 + p.abs().max_element())
}

fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The shading frame at a hit, oriented toward the side the path arrived from.
struct LocalFrame {
    /// Geometric normal on the viewer's side.
    ng: Vec3,
    /// Shading normal on the viewer's side.
    ns: Vec3,
}

impl LocalFrame {
    /// `dir` is the direction the path travelled to reach the hit.
    fn new(hit: &Hit, dir: Vec3) -> LocalFrame {
        let side = if hit.geometric_normal.dot(dir) <= 0.0 {
            1.0
        } else {
            -1.0
        };
        LocalFrame {
            ng: hit.geometric_normal * side,
            ns: hit.shading_normal * side,
        }
    }

    /// BSDF value and `|cos|` (against the shading normal) for light arriving from `wi`: `ρ_r/π`
    /// when `wi` is on the viewer's side, `ρ_t/π` on the other side; `None` when it is zero or
    /// the geometric and shading normals disagree about the side.
    #[inline]
    fn eval(&self, m: &Material, wi: Vec3) -> Option<(Vec3, f32)> {
        let cg = self.ng.dot(wi);
        let cs = self.ns.dot(wi);
        if cg == 0.0 || cs == 0.0 || (cg > 0.0) != (cs > 0.0) {
            return None;
        }
        let rho = if cs > 0.0 { m.reflect } else { m.transmit };
        if rho.max_element() <= 0.0 {
            return None;
        }
        Some((rho / PI, cs.abs()))
    }

    /// Probability of choosing reflection rather than transmission.
    #[inline]
    fn reflect_probability(m: &Material) -> f32 {
        let (r, t) = (
            luminance(m.reflect).max(0.0) + 1e-3 * m.reflect.max_element().max(0.0),
            luminance(m.transmit).max(0.0) + 1e-3 * m.transmit.max_element().max(0.0),
        );
        if r + t > 0.0 {
            r / (r + t)
        } else {
            0.0
        }
    }

    /// Density of [`Self::sample`] for `wi`.
    #[inline]
    fn pdf(&self, m: &Material, wi: Vec3) -> f32 {
        let cs = self.ns.dot(wi);
        let p_r = Self::reflect_probability(m);
        let p = if cs > 0.0 { p_r } else { 1.0 - p_r };
        p * cs.abs() / PI
    }

    /// Samples the next direction: reflection or transmission (by the lobes' luminance), cosine
    /// distributed about the shading normal. Returns the direction, `f·|cos|/pdf` and the pdf.
    fn sample(&self, m: &Material, u0: f32, u1: f32, u2: f32) -> Option<(Vec3, Vec3, f32)> {
        let p_r = Self::reflect_probability(m);
        let reflect = u0 < p_r;
        let (p, rho) = if reflect {
            (p_r, m.reflect)
        } else {
            (1.0 - p_r, m.transmit)
        };
        if p <= 0.0 || rho.max_element() <= 0.0 {
            return None;
        }
        let n = if reflect { self.ns } else { -self.ns };
        let wi = cosine_sample(n, u1, u2);
        let cs = n.dot(wi);
        let cg = self.ng.dot(wi);
        // The direction must leave on the chosen side of the actual surface.
        if cs <= 1e-7 || (cg > 0.0) != reflect || cg == 0.0 {
            return None;
        }
        Some((wi, rho / p, p * cs / PI))
    }

    /// Start of a ray leaving the surface toward `wi` (off the surface on `wi`'s side).
    #[inline]
    fn leave(&self, p: Vec3, wi: Vec3, eps: f32) -> Vec3 {
        if self.ng.dot(wi) >= 0.0 {
            p + self.ng * eps
        } else {
            p - self.ng * eps
        }
    }
}

/// Cosine-distributed unit direction about the unit normal `n`.
pub(crate) fn cosine_sample(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (s, c) = phi.sin_cos();
    let (t, b) = n.any_orthonormal_pair();
    let z = (1.0 - u1).max(0.0).sqrt();
    (t * (r * c) + b * (r * s) + n * z).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::Draw;
    use glam::DVec3;
    use rand::SeedableRng;
    use rand_pcg::Pcg32;

    #[test]
    fn camera_matches_the_rasteriser_projection() {
        let scene = Scene::default_forest(&[
            "camera.width=64".to_string(),
            "camera.height=48".to_string(),
        ])
        .unwrap();
        let forest = Forest {
            species: vec![],
            instances: vec![],
            leaves: vec![],
            ground: None,
            leaf_textures: vec![],
            leaf_optics: vec![],
            card_cells: vec![],
            warnings: vec![],
        };
        let cam = CameraRays::new(&scene, &forest, DVec3::ZERO);
        let c = &scene.camera;
        let view = glam::dcamera::rh::view::look_to_mat4(
            DVec3::ZERO,
            (c.target - c.eye).normalize(),
            c.up.normalize(),
        );
        let proj = glam::dcamera::rh::proj::vulkan::perspective(
            c.vfov_deg.to_radians(),
            64.0 / 48.0,
            0.05,
            100.0,
        );
        let vp = proj * view;
        for (x, y) in [(0.0, 0.0), (64.0, 48.0), (10.5, 40.25), (32.0, 24.0)] {
            let (_, d, _, _) = cam.ray(x, y);
            let clip = vp * d.as_dvec3().extend(1.0) * 10.0;
            let clip = clip.truncate() / clip.w;
            // Vulkan framebuffer coordinates: x right, y down.
            let fx = (clip.x + 1.0) * 0.5 * 64.0;
            let fy = (clip.y + 1.0) * 0.5 * 48.0;
            assert!(
                (fx - x as f64).abs() < 1e-3 && (fy - y as f64).abs() < 1e-3,
                "({x}, {y}) → ({fx}, {fy})"
            );
        }
    }

    #[test]
    fn bsdf_sampling_matches_its_pdf_and_weights() {
        let hit = Hit {
            prim: 0,
            position: Vec3::ZERO,
            geometric_normal: Vec3::Y,
            shading_normal: Vec3::Y,
            material: 0,
            tint: Vec3::ONE,
        };
        let m = Material {
            reflect: Vec3::new(0.3, 0.4, 0.2),
            transmit: Vec3::new(0.2, 0.1, 0.05),
        };
        let frame = LocalFrame::new(&hit, -Vec3::Y);
        let mut rng = Pcg32::seed_from_u64(1);
        let (mut sum, n) = (Vec3::ZERO, 100_000);
        for _ in 0..n {
            if let Some((wi, weight, pdf)) =
                frame.sample(&m, rng.unit_f32(), rng.unit_f32(), rng.unit_f32())
            {
                let (f, cos) = frame.eval(&m, wi).unwrap();
                assert!((frame.pdf(&m, wi) - pdf).abs() < 1e-4 * pdf.max(1.0));
                assert!((f * cos / pdf - weight).abs().max_element() < 1e-4);
                sum += weight;
            }
        }
        // E[f cos / pdf] = ρ_r + ρ_t (the albedo).
        let mean = sum / n as f32;
        assert!(
            (mean - (m.reflect + m.transmit)).abs().max_element() < 0.01,
            "{mean}"
        );
    }

    #[test]
    fn pixel_streams_differ() {
        for kind in [SamplerKind::Sobol, SamplerKind::Independent] {
            let first = |seed: u64, spp: u32, pixel: u64| {
                let mut s = PixelSampler::new(kind, seed, spp, pixel);
                s.start(0);
                s.event3()
            };
            let (a, b, c, d) = (
                first(1, 4, 0),
                first(1, 4, 1),
                first(2, 4, 0),
                first(1, 8, 0),
            );
            assert!(a != b && a != c && b != c && a != d, "{kind:?}");
            assert_eq!(a, first(1, 4, 0), "{kind:?}");
        }
    }

    /// A camera ray from an eye 20 km away starts just before the scene's bounds, on the eye's
    /// own ray (the step taken in f64), and a ray that misses the bounds starts at the eye.
    #[test]
    fn far_camera_rays_start_at_the_scene() {
        // The ground square is centred on the world's origin: so is the geometry's frame.
        let o = DVec3::ZERO;
        let scene = crate::scene::Scene::from_toml(
            "[camera]\neye = [1.0, 20000.0, 2.0]\ntarget = [1.0, 0.0, 2.0]\n\
             up = [0.0, 0.0, -1.0]\nvfov_deg = 0.015\nwidth = 64\nheight = 48\n\
             [ground]\nsize = 10.0\n",
            "test.toml",
            std::path::Path::new("."),
            &[],
        )
        .expect("scene");
        let forest = Forest::build(&scene).expect("forest");
        let geometry = SceneGeometry::build(&scene, &forest);
        assert!((geometry.origin - o).length() < 1e-9);
        let cam = CameraRays::new(&scene, &forest, geometry.origin);
        let eye = scene.camera.eye - o;
        for (x, y) in [(0.0, 0.0), (32.0, 24.0), (63.9, 47.9)] {
            let (origin, d, tmin, _) = cam.ray(x, y);
            let p = origin.as_dvec3();
            // Just above the ground square (y = 0, ±5 m): its bounds are flat, so the ray enters
            // them at the ground itself and starts a margin of about 1 cm before.
            assert!(p.y > 0.0 && p.y < 0.05, "origin {p}");
            assert!(p.x.abs() < 5.0 && p.z.abs() < 5.0, "origin {p}");
            // On the eye's ray: the offset from the eye is parallel to d.
            let (off, dd) = (p - eye, d.as_dvec3().normalize());
            let miss = (off - dd * off.dot(dd)).length();
            assert!(miss < 1e-5, "off the ray by {miss} m");
            assert_eq!(tmin, 0.0);
        }
        // Looking away from the scene: the eye itself.
        let mut up = scene.clone();
        up.camera.target = up.camera.eye + DVec3::Y;
        let cam = CameraRays::new(&up, &forest, geometry.origin);
        let (origin, _, _, _) = cam.ray(32.0, 24.0);
        assert!((origin.as_dvec3() - eye).length() < 1e-2);
    }
}
