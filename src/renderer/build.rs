//! Building a renderer from its scene: each pass only when the scene needs it (the shadow map
//! with a sun above the horizon and trees to cast, the canopy field for the density sun modes and
//! the sky's visibility, the exchange with light and a kernel, the sky with a sky), the frame
//! uniforms they share, and the pass list the frames follow ([`super::FramePass`]).

use super::exchange::LeafExchange;
use super::frame::FrameResource;
use super::{ground_beyond, metered_exposure, span, CpuSpan, RenderError, Renderer, SkyLight};
use crate::component::Component;
use crate::forest::canopy::{CanopyField, SkyViewFit};
use crate::forest::Forest;
use crate::gpu::util;
use crate::gpu::{Buffer, Gpu, GpuError, GpuResult, Image, ImageDesc, Sampler, TimestampPool};
use crate::indirect::{KernelSettings, Material};
use crate::passes::geometry::SceneGeometry;
use crate::passes::resolve::ResolvePass;
use crate::passes::scene::{Outputs, SceneInputs, ScenePass, SkyShading, SunShading};
use crate::passes::shadow::{ShadowLayer, ShadowPass};
use crate::passes::shared::FrameUniforms;
use crate::passes::sky::{SkyPass, SkyTargets};
use crate::reference::sky_view::{FaceClass, SkyViewMeasurement};
use crate::scene::{OutputImages, Scene, SunVisibility};
use ash::vk;
use gpu_allocator::MemoryLocation;

impl Renderer {
    pub(super) fn build(
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
        outputs: Outputs,
        leaf_irradiance: bool,
    ) -> Result<Renderer, RenderError> {
        let mut spans = Vec::new();
        let cam = &scene.camera;
        check_image_limits(gpu, scene)?;
        check_device_memory(gpu, scene, forest)?;
        let mut geometry = span(&mut spans, "upload geometry", || {
            SceneGeometry::new(gpu, scene, forest)
        })?;
        let (sun_shading, sky_shading) = shading(scene, geometry.has_trees());
        let mut uniforms = FrameUniforms::zeroed_default();
        let frame = Buffer::new(
            &gpu.ctx,
            "frame uniforms",
            std::mem::size_of::<FrameUniforms>() as u64,
            // Written inside each frame's command buffer (`vkCmdUpdateBuffer`, in stream order),
            // so that frames in flight never see the host change it under them.
            vk::BufferUsageFlags::UNIFORM_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        let lit = sun_shading != SunShading::None || sky_shading != SkyShading::None;
        let (canopy, kernel, sky_view) =
            canopy_and_kernel(gpu, scene, forest, (sun_shading, sky_shading), &mut spans);
        geometry.set_sky_views(gpu, forest, |m| sky_view_of(&sky_view, m))?;
        let (canopy_origin, canopy) = match canopy.transpose()? {
            Some((field, images)) => {
                let ext = field.extent();
                uniforms.canopy_inv_extent = [
                    (1.0 / ext.x) as f32,
                    (1.0 / ext.y) as f32,
                    (1.0 / ext.z) as f32,
                    field.cell as f32,
                ];
                (Some(field.origin), Some(images))
            }
            None => (None, None),
        };
        uniforms.canopy_origin[3] = scene.render.extinction as f32;
        let shadow = shadow_pass(gpu, scene, forest, sun_shading, &frame, &geometry)?;
        set_sun_uniforms(scene, shadow.as_ref(), &mut uniforms);
        let sky_targets = SkyTargets {
            // With the total alone the background is its one image's.
            sun: sun_shading != SunShading::None && outputs == Outputs::Components,
            indirect: kernel.is_some() && outputs == Outputs::Components,
            samples: scene.render.msaa,
        };
        let sky = sky_pass(gpu, scene, &frame, sky_targets, &mut uniforms, &mut spans)?;
        let frame_origin = forest.frame_origin(cam.target);
        let timestamps = frame_timestamps(gpu)?;
        let mut r = Renderer {
            width: cam.width,
            height: cam.height,
            frame_origin,
            exposure: 1.0,
            curve: cam.display,
            uniforms,
            uniforms_dirty: true,
            frame,
            geometry,
            shadow,
            _canopy: canopy,
            sky,
            scene: None,
            resolve: None,
            tonemap: None,
            readback: Vec::new(),
            timestamps,
            passes: Vec::new(),
            cpu_spans: Vec::new(),
            sun_shading,
            sky_shading,
            exchange: None,
            canopy_origin,
            sky_view,
            outputs,
            leaf_irradiance,
            sync: Default::default(),
            lighting_dirty: true,
            progressive_bounces: false,
            bounces_done: 0,
        };
        if lit {
            // The exchange, the forward pass reading it and the resolve after it.
            r.rebuild_forward(gpu, scene, forest, Some(kernel), &mut spans)?;
        } else {
            // No light at all: every component is zero, nothing to draw.
            r.geometry.set_frame_origin(frame_origin)?;
            r.passes = r.choose_passes();
        }
        r.cpu_spans = spans;
        r.uniforms.ground_beyond = ground_beyond(scene, &r.uniforms);
        r.exposure = metered_exposure(scene, &r.uniforms);
        r.passes = r.choose_passes();
        r.set_camera(scene, forest, canopy_origin)?;
        Ok(r)
    }
}

impl Renderer {
    /// The forward pass's images a frame that shows `c` needs: the total alone for the total
    /// (unless `render.outputs = "components"` keeps one per component), every component apart
    /// for a part of it or the neighbour view.
    fn outputs_for(scene: &Scene, c: Component) -> Outputs {
        match (c, scene.render.outputs) {
            (Component::Total, OutputImages::Auto) => Outputs::Total,
            _ => Outputs::Components,
        }
    }

    /// A renderer for frames that show `c` (a window): the total alone for the total, every
    /// component apart otherwise; [`Renderer::set_shown`] switches.
    pub fn for_component(
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
        c: Component,
    ) -> Result<Renderer, RenderError> {
        Self::build(gpu, scene, forest, Self::outputs_for(scene, c), false)
    }

    /// Whether the renderer draws what a frame showing `c` needs ([`Renderer::set_shown`]).
    pub fn shows(&self, scene: &Scene, c: Component) -> bool {
        self.scene.is_none() || self.outputs == Self::outputs_for(scene, c)
    }

    /// Makes the renderer draw what showing `c` needs (a window whose shown component changed):
    /// the total alone or every component apart. The forward pass and the sky background are
    /// re-built for the new images; the exchange and its light are kept. The caller waits for
    /// the frames in flight first (the old images go).
    pub fn set_shown(
        &mut self,
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
        c: Component,
    ) -> Result<Vec<CpuSpan>, RenderError> {
        let mut spans = Vec::new();
        if self.shows(scene, c) {
            return Ok(spans);
        }
        self.outputs = Self::outputs_for(scene, c);
        self.tonemap = None;
        self.readback.clear();
        self.resolve = None;
        self.sky = None;
        let targets = SkyTargets {
            sun: self.sun_shading != SunShading::None && self.outputs == Outputs::Components,
            indirect: self.exchange.is_some() && self.outputs == Outputs::Components,
            samples: scene.render.msaa,
        };
        self.sky = sky_pass(
            gpu,
            scene,
            &self.frame,
            targets,
            &mut self.uniforms,
            &mut spans,
        )?;
        self.rebuild_forward(gpu, scene, forest, None, &mut spans)?;
        self.uniforms_dirty = true;
        Ok(spans)
    }

    /// Re-builds the forward pass (and the resolve reading its images), with a new exchange
    /// first when `kernel` says (the old one already dropped), and re-derives what follows
    /// from them: the bark's exchange elements in the instances, the pass list.
    fn rebuild_forward(
        &mut self,
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
        kernel: Option<Option<KernelSettings>>,
        spans: &mut Vec<CpuSpan>,
    ) -> Result<(), RenderError> {
        // What reads the old forward pass's images goes first.
        self.tonemap = None;
        self.readback.clear();
        self.resolve = None;
        self.scene = None;
        let inputs = SceneInputs {
            frame: &self.frame,
            shadow: self.shadow.as_ref(),
            canopy_density: self._canopy.as_ref().and_then(CanopyImages::density),
            sky_visibility: self._canopy.as_ref().and_then(CanopyImages::sky_visibility),
            indirect: None,
        };
        let forward = ForwardBuild {
            scene,
            forest,
            geometry: &self.geometry,
            shading: (self.sun_shading, self.sky_shading),
            outputs: self.outputs,
            leaf_irradiance: self.leaf_irradiance,
        };
        let new_exchange = kernel.is_some();
        if let Some(kernel) = kernel {
            self.exchange = None;
            self.exchange = forward.exchange(gpu, kernel, &inputs, &mut self.uniforms, spans)?;
        }
        let pass = forward.pass(gpu, self.exchange.as_ref(), &inputs)?;
        // New images (and a new exchange's buffers): nothing used them yet.
        let mut fresh = vec![FrameResource::ForwardImages, FrameResource::ResolvedImages];
        if new_exchange {
            fresh.push(FrameResource::ExchangeLight);
        }
        self.reset_sync(&fresh);
        let factor = scene.render.supersample;
        self.resolve = match factor > 1 {
            true => Some(ResolvePass::new(
                gpu,
                &pass,
                self.width,
                self.height,
                factor,
            )?),
            false => None,
        };
        if let Some(x) = &self.exchange {
            self.geometry
                .set_bark_elements(|k| x.bark_instances.get(k).copied().flatten());
        }
        self.geometry.set_frame_origin(self.frame_origin)?;
        self.scene = Some(pass);
        self.passes = self.choose_passes();
        Ok(())
    }

    /// Re-builds the exchange for the kernel `scene.indirect` now asks for (σ, kernel, cut-off,
    /// bounces, mode …), and the forward pass that reads it, keeping everything else: geometry,
    /// canopy field, shadow map, sky. The next frame re-lights. A change that adds or removes the
    /// exchange itself (a kernel of `none`, or one where there was none) changes the frame's
    /// passes: that is a [`RenderError::Settings`], and a new renderer is the way. The caller
    /// waits for the frames in flight first (the old exchange's buffers go).
    pub fn set_kernel(
        &mut self,
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
    ) -> Result<Vec<CpuSpan>, RenderError> {
        let lit = self.sun_shading != SunShading::None || self.sky_shading != SkyShading::None;
        let mut spans = Vec::new();
        let kernel = lit
            .then(|| {
                span(&mut spans, "exchange kernel", || {
                    KernelSettings::resolve(scene, forest)
                })
            })
            .flatten();
        if kernel.is_some() != self.exchange.is_some() || self.scene.is_none() {
            return Err(RenderError::Settings(format!(
                "{}: `indirect`: the new kernel {} the exchange; build a new renderer",
                scene.source,
                if kernel.is_some() { "adds" } else { "removes" }
            )));
        }
        self.rebuild_forward(gpu, scene, forest, Some(kernel), &mut spans)?;
        self.lighting_dirty = true;
        self.bounces_done = 0;
        self.set_camera(scene, forest, self.canopy_origin)?;
        Ok(spans)
    }
}

/// What the forward pass and the exchange it reads are built for.
struct ForwardBuild<'a> {
    scene: &'a Scene,
    forest: &'a Forest,
    geometry: &'a SceneGeometry,
    shading: (SunShading, SkyShading),
    outputs: Outputs,
    /// The exchange keeps each leaf's direct irradiance ([`Renderer::for_leaf_fluxes`]).
    leaf_irradiance: bool,
}

impl ForwardBuild<'_> {
    /// The exchange, with a kernel; the ground's patch ids go into the uniforms.
    fn exchange(
        &self,
        gpu: &Gpu,
        kernel: Option<KernelSettings>,
        inputs: &SceneInputs,
        uniforms: &mut FrameUniforms,
        spans: &mut Vec<CpuSpan>,
    ) -> Result<Option<LeafExchange>, RenderError> {
        let (scene, forest) = (self.scene, self.forest);
        let (sun_shading, sky_shading) = self.shading;
        let exchange = kernel
            .map(|k| {
                LeafExchange::new(
                    gpu,
                    scene,
                    forest,
                    k,
                    sun_shading,
                    sky_shading,
                    inputs,
                    &self.geometry.materials,
                    self.leaf_irradiance,
                    spans,
                )
            })
            .transpose()?;
        if let Some(x) = &exchange {
            if let Some(g) = &x.ground_patches {
                uniforms.ground_ids = [g.n, x.ground_first, 1, forest.species.len() as u32];
            }
        }
        Ok(exchange)
    }

    /// The forward pass, reading `inputs` and the exchange's light.
    fn pass(
        &self,
        gpu: &Gpu,
        exchange: Option<&LeafExchange>,
        inputs: &SceneInputs,
    ) -> GpuResult<ScenePass> {
        let scene = self.scene;
        let (sun_shading, sky_shading) = self.shading;
        let inputs = SceneInputs {
            indirect: exchange.map(LeafExchange::source),
            ..*inputs
        };
        let factor = scene.render.supersample;
        ScenePass::new(
            gpu,
            scene.camera.width * factor,
            scene.camera.height * factor,
            scene.render.msaa,
            sun_shading,
            sky_shading,
            self.outputs,
            self.geometry,
            &inputs,
        )
    }
}

/// The frame's timestamp pool (16 spans), when the queue has timestamps.
fn frame_timestamps(gpu: &Gpu) -> GpuResult<Option<TimestampPool>> {
    let timestamps = TimestampPool::new(gpu, 16)?;
    if timestamps.is_none() {
        tracing::warn!(
            "{}: the queue has no timestamps; GPU pass times are not reported",
            gpu.device_name()
        );
    }
    Ok(timestamps)
}

/// Refuses a camera (or its supersampled grid) larger than the device's largest image.
fn check_image_limits(gpu: &Gpu, scene: &Scene) -> Result<(), RenderError> {
    let (width, height) = (scene.camera.width, scene.camera.height);
    let factor = scene.render.supersample;
    let max2d = gpu.ctx.properties.limits.max_image_dimension2_d;
    if width > max2d || height > max2d {
        return Err(GpuError::Limit(format!(
            "camera {width}×{height} exceeds this device's largest image ({max2d} per side)"
        ))
        .into());
    }
    if (width.max(height) as u64) * factor as u64 > max2d as u64 {
        return Err(GpuError::Limit(format!(
            "{}: camera {width}×{height} with render.supersample = {factor} needs {}×{} samples, beyond this device's largest image ({max2d} per side); lower render.supersample",
            scene.source,
            width as u64 * factor as u64,
            height as u64 * factor as u64
        ))
        .into());
    }
    Ok(())
}

/// How the sun and the sky are shaded: nothing without them, unoccluded without trees, else
/// as `render.sun_visibility` says (the sky through the canopy's visibility).
fn shading(scene: &Scene, has_trees: bool) -> (SunShading, SkyShading) {
    let sun = scene.sun.as_ref().filter(|s| s.is_up());
    let sun_shading = match (sun, has_trees, scene.render.sun_visibility) {
        (None, _, _) => SunShading::None,
        (Some(_), false, _) => SunShading::Unoccluded,
        (Some(_), true, SunVisibility::ShadowMap) => SunShading::ShadowMap,
        (Some(_), true, SunVisibility::Density) => SunShading::Density,
        (Some(_), true, SunVisibility::Hybrid) => SunShading::Hybrid,
    };
    let sky_shading = match (&scene.sky, has_trees) {
        (None, _) => SkyShading::None,
        (Some(_), false) => SkyShading::Unoccluded,
        (Some(_), true) => SkyShading::CanopyVisibility,
    };
    (sun_shading, sky_shading)
}

/// Material `m`'s `MaterialData::sky_view` from the measurements (the field as it is where a
/// class was not measured): a leaf material's own faces are its leaves', its drawn bark
/// surfaces its trunks' (most of the bark the camera sees), the exchange's bark elements their
/// class's (trunk or crown).
fn sky_view_of(measured: &[SkyViewMeasurement], m: Material) -> [f32; 4] {
    let fit = |s: u32, class: FaceClass| {
        measured
            .iter()
            .find(|x| x.species == s && x.class == class)
            .map_or(SkyViewFit::IDENTITY, |x| x.fit)
            .to_gpu()
    };
    let ([a, b], [c, d]) = match m {
        Material::Leaf(s) => (fit(s, FaceClass::Leaves), fit(s, FaceClass::Trunk)),
        Material::Trunk(s) => (fit(s, FaceClass::Trunk), fit(s, FaceClass::Trunk)),
        Material::Bark(s) => (fit(s, FaceClass::CrownBark), fit(s, FaceClass::CrownBark)),
        Material::Ground => (SkyViewFit::IDENTITY.to_gpu(), SkyViewFit::IDENTITY.to_gpu()),
    };
    [a, b, c, d]
}

/// The canopy field's build, when the frame's variants read the field.
type CanopyBuild = Option<GpuResult<(CanopyField, CanopyImages)>>;

/// The canopy field (only for the density sun modes and the sky's visibility) and the exchange's
/// kernel (only with light to exchange and a kernel). σ depends on the scene alone (with
/// `sigma = "auto"` most of its span is the visibility measurement through a BVH of the scene),
/// so it is resolved beside the canopy field's build: each has serial parts that would leave a
/// core idle.
fn canopy_and_kernel(
    gpu: &Gpu,
    scene: &Scene,
    forest: &Forest,
    (sun_shading, sky_shading): (SunShading, SkyShading),
    spans: &mut Vec<CpuSpan>,
) -> (CanopyBuild, Option<KernelSettings>, Vec<SkyViewMeasurement>) {
    // (the shading modes that read the field are chosen only with trees, `shading`)
    let needs_density = matches!(sun_shading, SunShading::Density | SunShading::Hybrid);
    let needs_sky_visibility = sky_shading == SkyShading::CanopyVisibility;
    let lit = sun_shading != SunShading::None || sky_shading != SkyShading::None;
    let mut kernel_spans = Vec::new();
    // The scene's BVH, for the measured kernel and the measured sky view.
    let kernel_rays = lit && KernelSettings::measures_sigma(scene, forest);
    let (canopy, (rays, kernel)) = rayon::join(
        || {
            (needs_density || needs_sky_visibility).then(|| {
                CanopyImages::build(
                    gpu,
                    scene,
                    forest,
                    needs_density,
                    needs_sky_visibility,
                    spans,
                )
            })
        },
        || {
            let rays = (kernel_rays || needs_sky_visibility).then(|| {
                span(&mut kernel_spans, "scene BVH", || {
                    crate::reference::geometry::SceneGeometry::build_quick(scene, forest)
                })
            });
            let kernel = lit
                .then(|| {
                    span(&mut kernel_spans, "exchange kernel", || {
                        KernelSettings::resolve_with(scene, forest, rays.as_ref())
                    })
                })
                .flatten();
            (rays, kernel)
        },
    );
    spans.append(&mut kernel_spans);
    let sky_view = match (&canopy, &rays) {
        (Some(Ok((field, _))), Some(rays)) if needs_sky_visibility => {
            span(spans, "sky view", || {
                crate::reference::sky_view::measure(forest, rays, field)
            })
        }
        _ => Vec::new(),
    };
    (canopy, kernel, sky_view)
}

/// The sun's shadow map, fitted to the trees as seen from the sun, for the sun modes that read
/// it: the full map (leaves cut by their alpha), the opaque surfaces' map, or both.
fn shadow_pass(
    gpu: &Gpu,
    scene: &Scene,
    forest: &Forest,
    sun_shading: SunShading,
    frame: &Buffer,
    geometry: &SceneGeometry,
) -> GpuResult<Option<ShadowPass>> {
    let layers = match sun_shading {
        SunShading::ShadowMap => vec![ShadowLayer::Full],
        SunShading::Density => vec![ShadowLayer::Opaque],
        SunShading::Hybrid => vec![ShadowLayer::Full, ShadowLayer::Opaque],
        SunShading::None | SunShading::Unoccluded => return Ok(None),
    };
    let texels = crate::camera::shadow_map_texels(
        scene.render.shadow_map,
        forest,
        layers.len() as u32,
        gpu.ctx.properties.limits.max_image_dimension2_d,
        gpu.device_local_heap(),
    );
    Ok(Some(ShadowPass::new(gpu, texels, layers, frame, geometry)?))
}

/// The sun's direction and irradiance, and the shadow map's layers and texel, in the uniforms.
fn set_sun_uniforms(scene: &Scene, shadow: Option<&ShadowPass>, uniforms: &mut FrameUniforms) {
    if let Some(s) = scene.sun.as_ref().filter(|s| s.is_up()) {
        let d = s.direction().as_vec3();
        uniforms.sun_direction = d.extend(0.0).to_array();
        uniforms.sun_irradiance = s.irradiance.extend(0.0).to_array();
    }
    if let Some(sp) = shadow {
        uniforms.shadow_params[1] = sp.layer_index(ShadowLayer::Full);
        uniforms.shadow_params[2] = sp.layer_index(ShadowLayer::Opaque);
        uniforms.shadow_params[3] = 1.0 / sp.resolution as f32;
    }
}

/// The sky: its SH for irradiance (in the uniforms) and its equirect bake for the background.
fn sky_pass(
    gpu: &Gpu,
    scene: &Scene,
    frame: &Buffer,
    targets: SkyTargets,
    uniforms: &mut FrameUniforms,
    spans: &mut Vec<CpuSpan>,
) -> Result<Option<SkyPass>, RenderError> {
    let Some(sky_desc) = &scene.sky else {
        return Ok(None);
    };
    let light = SkyLight::of(sky_desc, scene, spans)?;
    uniforms.sky_sh = light.sh;
    uniforms.sky_params = [light.height as f32, 1.0, 0.0, 0.0];
    Ok(Some(SkyPass::new(
        gpu,
        frame,
        &light.bake,
        light.width,
        light.height,
        targets,
    )?))
}

/// Refuses, up front, a scene whose GPU buffers cannot fit in the device's memory, with the estimate.
/// Per leaf: the cloud (32 B), direct exitance (32 B), indirect irradiance (32 B), ping-pong
/// exitance when bouncing more than once (64 B), its grid index (4 B); plus the meshes.
pub(super) fn check_device_memory(
    gpu: &Gpu,
    scene: &Scene,
    forest: &Forest,
) -> Result<(), RenderError> {
    let leaves = forest.leaves.len() as u64;
    let per_leaf = 32
        + 32
        + 32
        + 4
        + if scene.indirect.bounces.fixed().is_some_and(|n| n <= 1) {
            0
        } else {
            64
        };
    let meshes: u64 = forest
        .species
        .iter()
        .map(|s| {
            (s.vertices.len() * std::mem::size_of::<crate::forest::Vertex>()) as u64
                + 4 * (s.leaf_indices.len() + s.bark_indices.len()) as u64
        })
        .sum();
    let need = leaves * per_leaf + meshes;
    let heap = gpu.device_local_heap();
    // Leave a quarter of the heap to the images, the driver and everything else.
    if need > heap / 4 * 3 {
        return Err(GpuError::Limit(format!(
            "{}: {} leaves need about {:.2} GiB of GPU memory and {} has {:.2} GiB (usable: 3/4 of it); use fewer trees or leaves",
            scene.source,
            leaves,
            need as f64 / (1u64 << 30) as f64,
            gpu.device_name(),
            heap as f64 / (1u64 << 30) as f64
        ))
        .into());
    }
    Ok(())
}

/// The canopy field on the device (`glsl/lighting.glsl`), each image only when a variant reads
/// it: the leaf-area density (`bindings::shading::CANOPY_DENSITY`, the density and hybrid sun modes) and the sky
/// visibility (`SKY_VISIBILITY`, `forest::canopy::SkyVisibility` per cell), one grid and one sampler.
pub(super) struct CanopyImages {
    density: Option<Image>,
    sky_visibility: Option<Image>,
    sampler: Sampler,
}

impl CanopyImages {
    /// Builds the canopy field over the trees (CPU, span `canopy field`) and uploads the grids
    /// the frame's variants read (span `upload canopy`); the field comes back for its geometry.
    fn build(
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
        needs_density: bool,
        needs_sky_visibility: bool,
        spans: &mut Vec<CpuSpan>,
    ) -> GpuResult<(CanopyField, CanopyImages)> {
        let bounds = forest.tree_bounds().expect("a canopy is built for trees");
        let field = span(spans, "canopy field", || {
            CanopyField::build(
                &forest.leaves,
                bounds,
                scene.render.extinction,
                needs_sky_visibility,
            )
        });
        let [nx, ny, nz] = field.dims;
        let grid = |name: &str, format: vk::Format, texels: &[u8]| -> GpuResult<Image> {
            let mut desc = ImageDesc::d2(
                nx,
                ny,
                format,
                vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
            );
            desc.extent.depth = nz;
            desc.image_type = vk::ImageType::TYPE_3D;
            desc.view_type = vk::ImageViewType::TYPE_3D;
            let image = Image::new(&gpu.ctx, name, desc)?;
            util::upload_image(gpu, &image, texels)?;
            Ok(image)
        };
        let (density, sky_visibility) = span(spans, "upload canopy", || {
            let density = needs_density
                .then(|| {
                    let texels = bytemuck::cast_slice(&field.density);
                    grid("canopy density", vk::Format::R32_SFLOAT, texels)
                })
                .transpose()?;
            let sky_visibility = match &field.sky_visibility {
                Some(v) => Some(grid(
                    "canopy sky visibility",
                    vk::Format::R32G32B32A32_SFLOAT,
                    bytemuck::cast_slice(v),
                )?),
                None => None,
            };
            GpuResult::Ok((density, sky_visibility))
        })?;
        let sampler = Sampler::clamped(&gpu.ctx, "canopy sampler", vk::Filter::LINEAR)?;
        let images = CanopyImages {
            density,
            sky_visibility,
            sampler,
        };
        Ok((field, images))
    }

    fn density(&self) -> Option<(&Image, &Sampler)> {
        self.density.as_ref().map(|i| (i, &self.sampler))
    }

    fn sky_visibility(&self) -> Option<(&Image, &Sampler)> {
        self.sky_visibility.as_ref().map(|i| (i, &self.sampler))
    }
}
