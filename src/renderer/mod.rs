//! The frame graph, built from the scene and nothing more: shadow map (only with a sun above the
//! horizon and trees to cast) → per-leaf direct light and indirect exchange (only with a kernel and
//! leaves) → scene (sun, sky, indirect components) → sky background (only with a sky) → tone map
//! (only for PNG) → read-back. Everything view-independent is uploaded once, and the light-dependent
//! passes (shadow, leaf-direct, indirect) run only on the first frame after the light changes.

mod build;
pub mod exchange;
mod frame;
pub mod plot;

use crate::forest::Forest;
use crate::gpu::{Buffer, Gpu, GpuError, GpuResult, PassTiming, TimestampPool};
use crate::passes::geometry::SceneGeometry;
use crate::passes::resolve::ResolvePass;
use crate::passes::scene::{Outputs, ScenePass, SkyShading, SunShading};
use crate::passes::shadow::ShadowPass;
use crate::passes::shared::FrameUniforms;
use crate::passes::sky::SkyPass;
use crate::passes::tonemap::TonemapPass;
use crate::scene::{OutputImages, Projection, Scene};
use crate::sky::{SkyRadiance, SkySh};
use exchange::LeafExchange;
use glam::{DVec3, Mat4, Vec3};
use std::time::Instant;

pub use crate::component::Component;
pub use frame::FramePass;

/// Linear radiance per component, row 0 at the top; `None` for a light the scene does not have
/// (its image is zero everywhere).
#[derive(Debug, Clone)]
pub struct ComponentImages {
    pub width: u32,
    pub height: u32,
    pub sun: Option<Vec<[f32; 4]>>,
    pub sky: Option<Vec<[f32; 4]>>,
    pub indirect: Option<Vec<[f32; 4]>>,
    /// The sum of every component, when the renderer drew it alone ([`Renderer::for_total`]);
    /// then `sun`, `sky` and `indirect` are `None`.
    pub total: Option<Vec<[f32; 4]>>,
}

impl ComponentImages {
    /// Sum of the components in `c`, RGB per pixel.
    ///
    /// # Panics
    /// When the images hold the total alone ([`Renderer::for_total`]) and `c` is a part of it.
    pub fn get(&self, c: Component) -> Vec<Vec3> {
        let n = (self.width * self.height) as usize;
        let mut out = vec![Vec3::ZERO; n];
        let mask = c.mask();
        assert!(
            self.total.is_none() || mask == Component::Total.mask(),
            "the renderer drew the total alone (Renderer::for_total): {c:?} is not among its images"
        );
        for (bit, img) in [
            (1, &self.sun),
            (2, &self.sky),
            (4, &self.indirect),
            (7, &self.total),
        ] {
            if mask & bit == bit {
                if let Some(img) = img {
                    for (o, p) in out.iter_mut().zip(img) {
                        *o += Vec3::new(p[0], p[1], p[2]);
                    }
                }
            }
        }
        out
    }
}

/// What a frame should produce.
#[derive(Debug, Clone, Copy)]
pub struct FrameRequest {
    /// Tone-mapped RGBA8 of this component (for PNG / the window).
    pub ldr: Option<Component>,
    /// Read back the float component images (EXR, tests).
    pub float_components: bool,
    /// The tone-mapped pixels stay on the GPU ([`Renderer::ldr_pixels`], for a presenter to
    /// copy onto its swapchain): no read-back, [`FrameOutput::ldr`] is `None`.
    pub keep_ldr_on_gpu: bool,
}

impl FrameRequest {
    /// Tone-mapped pixels of component `c`, read back to the host.
    pub const fn ldr(c: Component) -> FrameRequest {
        FrameRequest {
            ldr: Some(c),
            float_components: false,
            keep_ldr_on_gpu: false,
        }
    }

    /// The float component images, read back to the host (no tone map).
    pub const fn float_components() -> FrameRequest {
        FrameRequest {
            ldr: None,
            float_components: true,
            keep_ldr_on_gpu: false,
        }
    }
}

#[derive(Debug, Clone)]
pub struct FrameOutput {
    pub ldr: Option<Vec<u8>>,
    pub components: Option<ComponentImages>,
    /// GPU time per pass that ran (empty when the device has no timestamps).
    pub gpu_passes: Vec<PassTiming>,
    /// Wall time of the frame's submission, CPU side (ms).
    pub frame_ms: f64,
    /// The passes this frame ran, in order (the light-dependent ones only after a light change).
    pub passes: Vec<&'static str>,
}

/// A CPU-side span of setup work (scene build, uploads …).
#[derive(Debug, Clone, serde::Serialize)]
pub struct CpuSpan {
    pub name: String,
    pub ms: f64,
    /// When it started (traces place it there: spans that ran side by side overlap).
    #[serde(skip)]
    pub start: Instant,
    /// The rayon worker it ran on, `None` on a thread of the caller's.
    #[serde(skip)]
    pub worker: Option<usize>,
}

impl CpuSpan {
    /// The span `name` that started at `start` and ends now, on the calling thread.
    pub fn since(name: &str, start: Instant) -> CpuSpan {
        CpuSpan {
            name: name.into(),
            ms: start.elapsed().as_secs_f64() * 1e3,
            start,
            worker: rayon::current_thread_index(),
        }
    }
}

pub struct Renderer {
    pub width: u32,
    pub height: u32,
    /// The origin of every position the GPU sees (`FrameUniforms`, instances, the exchange's
    /// lookups): the centre of the forest's bounds, or the camera's target in an empty scene.
    /// Positions are relative to it in `f64` before they are rounded to `f32`, so their precision
    /// is the scene's size, whatever the distances to the world's origin and to the eye; the
    /// camera moves in this frame (only `FrameUniforms` changes).
    frame_origin: DVec3,
    /// The PNG exposure: `camera.exposure`, metered when `camera.metering = "incident"`
    /// (follows the light: [`Renderer::set_light`]).
    exposure: f32,
    /// The PNG tone curve (`camera.display`).
    curve: crate::display::ToneCurve,
    uniforms: FrameUniforms,
    /// `uniforms` changed since the frame buffer last received them: the next frame's command
    /// buffer writes them first.
    uniforms_dirty: bool,
    frame: Buffer,
    geometry: SceneGeometry,
    shadow: Option<ShadowPass>,
    /// The canopy field's grids, held for the descriptor sets of the passes that sample them.
    _canopy: Option<build::CanopyImages>,
    sky: Option<SkyPass>,
    // Declared before the forward pass whose images they read, so they are destroyed first.
    tonemap: Option<TonemapPass>,
    /// Averages the forward pass's samples into the output images (`render.supersample` > 1).
    resolve: Option<ResolvePass>,
    scene: Option<ScenePass>,
    readback: Vec<Buffer>,
    timestamps: Option<TimestampPool>,
    /// The passes this renderer has, chosen once from its scene, in recording order
    /// ([`FramePass`]; each frame runs those it needs).
    passes: Vec<FramePass>,
    /// Setup spans, in order.
    pub cpu_spans: Vec<CpuSpan>,
    pub sun_shading: SunShading,
    pub sky_shading: SkyShading,
    pub exchange: Option<LeafExchange>,
    /// World position of the canopy field's min corner, when there is one.
    canopy_origin: Option<DVec3>,
    /// What the sky's visibility was corrected by ([`crate::reference::sky_view`]).
    sky_view: Vec<crate::reference::sky_view::SkyViewMeasurement>,
    /// The forward pass's images: one per light component, or their sum alone.
    outputs: Outputs,
    /// The exchange keeps each leaf's direct irradiance ([`Renderer::for_leaf_fluxes`]).
    leaf_irradiance: bool,
    /// What each of the frame's resources saw so far (`frame::FrameResource`): the barriers
    /// between passes follow from it and from each pass's declared uses.
    sync: std::cell::RefCell<[crate::gpu::sync::UseState; frame::FrameResource::COUNT]>,
    /// The light changed since the shadow map and the per-leaf passes last ran.
    lighting_dirty: bool,
    /// Progressive bounces (`set_progressive_bounces`): after a light change each frame runs one
    /// more bounce of the exchange, instead of all of them in the first frame.
    progressive_bounces: bool,
    /// Bounce dispatches of the current light already run.
    bounces_done: usize,
}

fn span<T>(spans: &mut Vec<CpuSpan>, name: &str, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let r = f();
    let s = CpuSpan::since(name, t);
    tracing::debug!("set-up span `{name}`: {:.1} ms", s.ms);
    spans.push(s);
    r
}

/// Errors of building or rendering a frame.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Sky(#[from] crate::sky::SkyError),
    #[error(transparent)]
    Forest(#[from] crate::forest::ForestError),
    /// Scene settings that cannot be honoured (the message names the scene and the key).
    #[error("{0}")]
    Settings(String),
}

/// Resolution of the sky background texture: an equirect image keeps its own, analytic models
/// are baked at 512×257 (0.7° per texel: finer than the sky's variation, the sun is not drawn).
fn bake_size(radiance: &SkyRadiance) -> (u32, u32) {
    match radiance {
        SkyRadiance::Equirect(img) => (img.width, img.height),
        _ => (512, 257),
    }
}

/// The sky as the frame uses it, for the sun of the scene (a Preetham sky follows it): its band-2
/// SH for the irradiance (`FrameUniforms::sky_sh`) and its equirect bake for the background,
/// `width`×`height` texels.
struct SkyLight {
    sh: [[f32; 4]; 9],
    bake: Vec<[f32; 4]>,
    width: u32,
    height: u32,
}

impl SkyLight {
    fn of(
        sky: &crate::scene::Sky,
        scene: &Scene,
        spans: &mut Vec<CpuSpan>,
    ) -> Result<SkyLight, RenderError> {
        let radiance = SkyRadiance::from_scene(sky, scene.sun.as_ref())?;
        let sh = span(spans, "sky SH projection", || radiance.project_sh9());
        let (width, height) = bake_size(&radiance);
        let bake = span(spans, "sky bake", || radiance.bake_equirect(width, height));
        Ok(SkyLight {
            sh: SkySh::from_sh9(&sh).coeffs,
            bake,
            width,
            height,
        })
    }
}

/// The sky's band-2 SH as the frame uploads it (`None` without a sky).
fn uploaded_sky_sh9(scene: &Scene, uniforms: &FrameUniforms) -> Option<[Vec3; 9]> {
    let sh = SkySh {
        coeffs: uniforms.sky_sh,
    };
    scene.sky.as_ref().map(|_| sh.to_sh9())
}

/// The PNG exposure of `scene` lit as `uniforms` say (the sky's SH as the frame uses it):
/// docs/lighting.md "Display".
fn metered_exposure(scene: &Scene, uniforms: &FrameUniforms) -> f32 {
    crate::camera::scene_exposure(scene, || uploaded_sky_sh9(scene, uniforms))
}

/// `FrameUniforms::ground_beyond`: [`crate::indirect::open_ground_exitance`] of the scene, its
/// sky through the SH the frame uploads.
fn ground_beyond(scene: &Scene, uniforms: &FrameUniforms) -> [f32; 4] {
    crate::indirect::open_ground_exitance(scene, uploaded_sky_sh9(scene, uniforms).as_ref())
        .extend(0.0)
        .to_array()
}

/// A rendered frame and the figures of the run.
pub struct RenderRun {
    pub output: FrameOutput,
    pub trees: usize,
    pub leaves: usize,
    pub triangles: usize,
    pub passes: Vec<&'static str>,
    pub cpu_spans: Vec<CpuSpan>,
    pub warnings: Vec<String>,
    pub exchange: Option<exchange::ExchangeFigures>,
    /// Texels per side of the sun's shadow map, when the scene has one.
    pub shadow_map: Option<u32>,
    /// Per species, the side of the cells its cards were cut into ([`Forest::card_cells`]).
    pub card_cells: Vec<Option<f64>>,
    /// The measured sky view of each species' leaves, trunks and crown bark (empty without the
    /// canopy field's sky visibility: `crate::reference::sky_view`).
    pub sky_view: Vec<crate::reference::sky_view::SkyViewMeasurement>,
    /// Per leaf, its light and the flux it absorbs, when the renderer was built for them
    /// ([`Renderer::for_leaf_fluxes`]).
    pub leaf_fluxes: Option<Vec<LeafFlux>>,
}

/// One leaf's light in a frame (`sylva render --leaf-flux`, docs/cli.md): the leaf, the
/// irradiance on each face (direct + indirect, W/m² per band) and the flux it absorbs (W per
/// band, [`crate::indirect::leaf_absorbed`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeafFlux {
    pub leaf: crate::forest::LeafElement,
    /// Front and back: direct (sun and sky) plus indirect irradiance.
    pub irradiance: [Vec3; 2],
    pub absorbed: Vec3,
}

/// [`render_once`] with a renderer built for per-leaf fluxes ([`RenderRun::leaf_fluxes`]).
pub fn render_once_with_leaf_fluxes(
    gpu: &Gpu,
    scene: &Scene,
    req: FrameRequest,
) -> Result<RenderRun, RenderError> {
    render_once_with(gpu, scene, req, Renderer::for_leaf_fluxes)
}

/// Builds the forest, the frame graph, and renders one frame (every component apart).
pub fn render_once(gpu: &Gpu, scene: &Scene, req: FrameRequest) -> Result<RenderRun, RenderError> {
    render_once_with(gpu, scene, req, Renderer::new)
}

/// [`render_once`] for a frame asked for the total alone ([`Renderer::for_total`]).
pub fn render_total_once(
    gpu: &Gpu,
    scene: &Scene,
    req: FrameRequest,
) -> Result<RenderRun, RenderError> {
    render_once_with(gpu, scene, req, Renderer::for_total)
}

/// How a renderer is built: [`Renderer::new`] (every component apart) or [`Renderer::for_total`]
/// (the total drawn alone).
pub type BuildRenderer = fn(&Gpu, &Scene, &Forest) -> Result<Renderer, RenderError>;

fn render_once_with(
    gpu: &Gpu,
    scene: &Scene,
    req: FrameRequest,
    build: BuildRenderer,
) -> Result<RenderRun, RenderError> {
    let t = Instant::now();
    let forest = Forest::build(scene)?;
    let forest_span = CpuSpan::since("forest", t);
    let mut renderer = build(gpu, scene, &forest)?;
    let output = renderer.render(gpu, req)?;
    let mut cpu_spans = vec![forest_span];
    cpu_spans.append(&mut renderer.cpu_spans);
    tracing::info!(
        "{}: {} trees, {} leaves; the frame ran {} in {:.1} ms",
        scene.source,
        forest.instances.len(),
        forest.leaves.len(),
        output.passes.join(", "),
        output.frame_ms
    );
    Ok(RenderRun {
        passes: output.passes.clone(),
        output,
        trees: forest.instances.len(),
        leaves: forest.leaves.len(),
        triangles: forest.triangle_count(),
        cpu_spans,
        warnings: forest
            .warnings
            .iter()
            .chain(renderer.exchange.iter().flat_map(|x| &x.warnings))
            .cloned()
            .collect(),
        exchange: renderer.exchange.as_ref().map(LeafExchange::figures),
        shadow_map: renderer.shadow_map_texels(),
        card_cells: forest.card_cells.clone(),
        sky_view: renderer.sky_view.clone(),
        leaf_fluxes: renderer.leaf_fluxes(gpu, &forest)?,
    })
}

impl Renderer {
    /// A renderer whose frames give every light component (sun, sky, indirect) apart.
    pub fn new(gpu: &Gpu, scene: &Scene, forest: &Forest) -> Result<Renderer, RenderError> {
        Self::build(gpu, scene, forest, Outputs::Components, false)
    }

    /// [`Renderer::new`] whose exchange also keeps each leaf's direct irradiance, for the
    /// per-leaf fluxes of [`Renderer::leaf_fluxes`] (`sylva render --leaf-flux`).
    pub fn for_leaf_fluxes(
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
    ) -> Result<Renderer, RenderError> {
        Self::build(gpu, scene, forest, Outputs::Components, true)
    }

    /// A renderer for frames that show or save the total alone: the forward pass writes one
    /// image, the components' sum, unless `render.outputs = "components"` keeps one per
    /// component (docs/scene.md). Its frames can only be asked for [`Component::Total`].
    pub fn for_total(gpu: &Gpu, scene: &Scene, forest: &Forest) -> Result<Renderer, RenderError> {
        let outputs = match scene.render.outputs {
            OutputImages::Auto => Outputs::Total,
            OutputImages::Components => Outputs::Components,
        };
        Self::build(gpu, scene, forest, outputs, false)
    }

    /// Moves the camera to `scene.camera` (same size). The light-dependent results (shadow map,
    /// per-leaf direct and indirect light) are view-independent and are re-used as they are.
    pub fn set_view(&mut self, scene: &Scene, forest: &Forest) -> GpuResult<()> {
        self.set_camera(scene, forest, self.canopy_origin)
    }

    /// Changes the sun to `scene.sun` (and re-derives a Preetham sky, which follows the sun): the
    /// next frame re-runs the shadow map and the per-leaf passes. The renderer keeps the frame graph
    /// it was built with: a scene built without a sun cannot gain one here (build a new renderer).
    pub fn set_light(
        &mut self,
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
    ) -> Result<(), RenderError> {
        match (&scene.sun, self.sun_shading) {
            (Some(_), SunShading::None) => {
                return Err(RenderError::Settings(format!(
                    "{}: `sun`: this renderer was built without sunlight; build a new one",
                    scene.source
                )))
            }
            (Some(s), _) => {
                // Below the horizon the sun keeps its passes but brings no light.
                let e = if s.is_up() { s.irradiance } else { Vec3::ZERO };
                self.uniforms.sun_direction = s.direction().as_vec3().extend(0.0).to_array();
                self.uniforms.sun_irradiance = e.extend(0.0).to_array();
            }
            (None, _) => self.uniforms.sun_irradiance = [0.0; 4],
        }
        if let (Some(sky_desc), Some(sky_pass)) = (&scene.sky, &self.sky) {
            if matches!(sky_desc.model, crate::scene::SkyModel::Preetham { .. }) {
                let light = SkyLight::of(sky_desc, scene, &mut Vec::new())?;
                self.uniforms.sky_sh = light.sh;
                sky_pass.upload(gpu, &light.bake)?;
            }
        }
        self.exposure = metered_exposure(scene, &self.uniforms);
        self.uniforms.ground_beyond = ground_beyond(scene, &self.uniforms);
        self.lighting_dirty = true;
        Ok(self.set_camera(scene, forest, self.canopy_origin)?)
    }

    /// The frame's matrices for the scene's camera (and the sun's view of the trees).
    fn set_camera(
        &mut self,
        scene: &Scene,
        forest: &Forest,
        canopy_origin: Option<DVec3>,
    ) -> GpuResult<()> {
        let cam = &scene.camera;
        let origin = self.frame_origin;
        let vp = crate::camera::ViewProjection::new(cam, forest, origin);
        let view_proj = vp.clip_from_frame.as_mat4().to_cols_array_2d();
        // A moved camera draws other depth: the next frame runs the depth pre-pass again.
        if view_proj != self.uniforms.view_proj {
            if let Some(s) = &self.scene {
                s.keep_depth(false);
            }
        }
        self.uniforms.view_proj = view_proj;
        self.uniforms.inv_view_proj_eye = vp.eye_rays_from_clip.as_mat4().to_cols_array_2d();
        self.uniforms.eye_position = (cam.eye - origin).as_vec3().extend(0.0).to_array();
        let ortho = matches!(cam.projection, Projection::Orthographic { .. });
        self.uniforms.view_direction = cam
            .forward()
            .as_vec3()
            .extend(ortho as u32 as f32)
            .to_array();
        if let (Some(sun), Some(shadow)) = (&scene.sun, &self.shadow) {
            if let Some(fit) =
                crate::camera::SunShadowFit::new(sun.direction(), forest, origin, shadow.resolution)
            {
                self.uniforms.light_view_proj = fit.clip_from_frame.as_mat4().to_cols_array_2d();
                // Normal offset of 1.5 texels: enough to clear the PCF footprint's own depth slope.
                self.uniforms.shadow_params[0] = (1.5 * fit.texel) as f32;
            }
        }
        if let Some(g) = self
            .exchange
            .as_ref()
            .and_then(|x| x.ground_patches.as_ref())
        {
            let rel = (g.first_centre - origin).as_vec3();
            self.uniforms.ground_patches = [rel.x, rel.y, rel.z, g.patch as f32];
        }
        if let Some(o) = canopy_origin {
            let rel = (o - origin).as_vec3();
            self.uniforms.canopy_origin = [rel.x, rel.y, rel.z, self.uniforms.canopy_origin[3]];
        }
        self.uniforms_dirty = true;
        Ok(())
    }

    /// Each leaf's light and absorbed flux after the last frame ([`LeafFlux`]), when the renderer
    /// was built for them ([`Renderer::for_leaf_fluxes`]) and the scene exchanges light per leaf.
    pub fn leaf_fluxes(
        &self,
        gpu: &Gpu,
        forest: &Forest,
    ) -> Result<Option<Vec<LeafFlux>>, RenderError> {
        let Some(x) = &self.exchange else {
            return Ok(None);
        };
        let Some((direct, indirect)) = x.read_irradiance(gpu)? else {
            return Ok(None);
        };
        Ok(Some(
            forest
                .leaves
                .iter()
                .zip(direct.iter().zip(&indirect))
                .map(|(l, (d, i))| {
                    let e = [d[0] + i[0], d[1] + i[1]];
                    let o = forest.leaf_optics[l.species as usize];
                    LeafFlux {
                        leaf: *l,
                        irradiance: e,
                        absorbed: crate::indirect::leaf_absorbed(
                            l.area as f64,
                            o.reflectance,
                            o.transmittance,
                            e,
                        ),
                    }
                })
                .collect(),
        ))
    }

    /// Texels per side of the sun's shadow map, when the scene needs one.
    pub fn shadow_map_texels(&self) -> Option<u32> {
        self.shadow.as_ref().map(|s| s.resolution)
    }
}

impl FrameUniforms {
    fn zeroed_default() -> Self {
        let mut u: FrameUniforms = bytemuck::Zeroable::zeroed();
        u.shadow_params = [0.0, -1.0, -1.0, 0.0];
        u.view_proj = Mat4::IDENTITY.to_cols_array_2d();
        u
    }
}
