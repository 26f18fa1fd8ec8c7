//! Forward shading of leaves, bark and ground into the component images: `sun` (eq. 4-9) and
//! `sky` (eq. 4-11) and `indirect` (eq. 4-22, per leaf or per fragment), each only when the scene
//! has that light — or, with [`Outputs::Total`], into one image of their sum. The sky background
//! is drawn into the same rendering scope by [`super::sky::SkyPass`].
//!
//! With `render.msaa = 4` the pass multisamples: depth and coverage are kept for four samples per
//! shaded sample, the fragment shader runs once per pixel of the attachments and tests the leaf
//! alpha at each of the four sample positions (its coverage mask), and the rendering scope
//! resolves the samples' average into the component images (the box filter of
//! [`super::resolve`] over the finer coverage grid).

use super::bindings::shading;
use super::geometry::{SceneGeometry, Surface};
use super::shadow::ShadowPass;
use super::shared::DrawPush;
use super::{
    INSTANCE_ATTRIBUTES, INSTANCE_MODEL_ATTRIBUTES, INSTANCE_STRIDE, POSITION_UV_ATTRIBUTES,
    VERTEX_ATTRIBUTES, VERTEX_STRIDE,
};
use crate::gpu::util::{self, Bound, Desc, GraphicsDesc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult, Image, ImageDesc, Sampler, TexelView};
use ash::vk;

/// Format of the component images: linear radiance, float32 (EXR output is float32 too).
pub const COMPONENT_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// How the sun's visibility is evaluated in this variant (build.rs `SUN_MODE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SunShading {
    None = 0,
    Unoccluded = 1,
    ShadowMap = 2,
    Density = 3,
    Hybrid = 4,
}

/// How the sky is evaluated (build.rs `SKY_MODE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkyShading {
    None = 0,
    Unoccluded = 1,
    CanopyVisibility = 2,
}

/// Where the forward pass gets the indirect light (build.rs `IND_MODE`).
pub enum IndirectSource<'a> {
    /// `E_ind` per leaf from the indirect compute pass.
    /// (`b_direct`: the ground's exitance for the ground bounce onto bark.)
    PerLeaf {
        e_ind: &'a Buffer,
        b_direct: &'a Buffer,
        neighbour_count: &'a Buffer,
        /// Bark vertices are elements: the vertex shader fetches their `E_ind`.
        bark: bool,
    },
    /// The thesis's scheme: the kernel sum over the leaf's explicit neighbour list, per fragment.
    PerFragment {
        leaves: &'a Buffer,
        b_direct: &'a Buffer,
        kernels: &'a Buffer,
        offsets: &'a Buffer,
        lists: &'a Buffer,
    },
}

impl IndirectSource<'_> {
    fn mode(&self) -> u32 {
        match self {
            IndirectSource::PerLeaf { bark: false, .. } => 1,
            IndirectSource::PerLeaf { bark: true, .. } => 3,
            IndirectSource::PerFragment { .. } => 2,
        }
    }
}

/// The images the forward pass writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outputs {
    /// One image per light component the scene has (sun, sky, indirect).
    Components,
    /// One image of their sum: a frame that shows or saves only the total needs no more (a
    /// third of the attachment writes per sample, of the resolve and of the tone map's reads).
    Total,
}

/// One image of the forward pass (or of its resolve): the sum of the light components in `mask`
/// (bits of [`crate::component::Component::mask`]: 1 sun, 2 sky, 4 indirect).
pub struct ForwardImage {
    pub mask: u32,
    pub image: Image,
}

/// The component masks of the forward pass's images, in attachment order: each light the scene
/// has (`sun`, `sky`, `indirect`) alone, or their sum in one image.
pub fn output_masks(sun: bool, sky: bool, indirect: bool, outputs: Outputs) -> Vec<u32> {
    let lights: Vec<u32> = [(sun, 1), (sky, 2), (indirect, 4)]
        .into_iter()
        .filter_map(|(has, bit)| has.then_some(bit))
        .collect();
    match outputs {
        Outputs::Components => lights,
        Outputs::Total if lights.is_empty() => Vec::new(),
        Outputs::Total => vec![lights.iter().sum()],
    }
}

/// The image name of a component mask (Vulkan object names, messages).
pub fn mask_name(mask: u32) -> &'static str {
    match mask {
        1 => "sun component",
        2 => "sky component",
        4 => "indirect component",
        _ => "total",
    }
}

/// The textures and buffers the variant reads besides the geometry.
pub struct SceneInputs<'a> {
    pub frame: &'a Buffer,
    pub shadow: Option<&'a ShadowPass>,
    /// The canopy's leaf-area density (the density and hybrid sun modes).
    pub canopy_density: Option<(&'a Image, &'a Sampler)>,
    /// The canopy's sky visibility per cell (`SkyShading::CanopyVisibility`).
    pub sky_visibility: Option<(&'a Image, &'a Sampler)>,
    pub indirect: Option<IndirectSource<'a>>,
}

/// The shadow map, the canopy's density and its sky visibility (`bindings::shading`), each when
/// the variant reads it; shared by the forward pass and the per-leaf direct pass
/// (`glsl/lighting.glsl`).
pub fn bind_light_inputs<'a>(
    sun: SunShading,
    sky: SkyShading,
    inputs: &SceneInputs<'a>,
    stages: vk::ShaderStageFlags,
    items: &mut Vec<Bound<'a>>,
) {
    if matches!(
        sun,
        SunShading::ShadowMap | SunShading::Density | SunShading::Hybrid
    ) {
        let s = inputs
            .shadow
            .expect("shadowed variants are built with a shadow pass");
        items.push((
            shading::SHADOW_MAP,
            stages,
            Desc::sampled(&s.map, &s.sampler),
        ));
    }
    let grids = [
        (
            shading::CANOPY_DENSITY,
            matches!(sun, SunShading::Density | SunShading::Hybrid),
            inputs.canopy_density,
        ),
        (
            shading::SKY_VISIBILITY,
            sky == SkyShading::CanopyVisibility,
            inputs.sky_visibility,
        ),
    ];
    for (binding, read, grid) in grids {
        if read {
            let (image, sampler) = grid.expect("canopy variants are built with the canopy's grids");
            items.push((binding, stages, Desc::sampled(image, sampler)));
        }
    }
}

pub struct ScenePass {
    /// Depth pre-pass: the visible surfaces' depth, leaves cut by their alpha (scene_depth.frag),
    /// and the surfaces no alpha cuts with no fragment shader at all (their depth alone): one
    /// pipeline each, when the scene draws such surfaces.
    depth_cut: Option<Pipeline>,
    depth_whole: Option<Pipeline>,
    /// Shading of the samples whose depth equals the pre-pass's (scene.frag, no discard): one
    /// pipeline per kind of surface the scene draws, specialized to it — a CPU device runs both
    /// sides of every branch its lanes could take, so each surface runs only its own code.
    shading: Vec<(Surface, Pipeline)>,
    /// The images in attachment order.
    pub images: Vec<ForwardImage>,
    /// Multisampled colour attachments in attachment order, resolved into the component images
    /// (empty with one sample).
    multisampled: Vec<Image>,
    pub depth: Image,
    /// Every sample is written by a surface or by the sky background (the sky pass draws where
    /// no surface is): the images need no clear.
    covered: bool,
    /// Per-leaf `E_ind` as texels (`bindings::shading::INDIRECT_TEXELS`: the ground's bilinear lookups), for the sets of
    /// the shading pipelines (dropped after them: declared after `shading`).
    _e_ind_texels: Option<TexelView>,
    /// The depth image holds the visible depth of the view being drawn (kept from the last
    /// frame, whose camera and geometry have not changed since): the pre-pass is skipped.
    depth_kept: std::cell::Cell<bool>,
    pub width: u32,
    pub height: u32,
}

/// The forward pass's images at `width`×`height`: one output per mask, their multisampled
/// attachments (with `samples` > 1) and the depth.
fn forward_images(
    ctx: &std::sync::Arc<crate::gpu::Context>,
    (width, height): (u32, u32),
    samples: u32,
    masks: Vec<u32>,
) -> GpuResult<(Vec<ForwardImage>, Vec<Image>, Image)> {
    let usage = vk::ImageUsageFlags::COLOR_ATTACHMENT
        | vk::ImageUsageFlags::STORAGE
        | vk::ImageUsageFlags::TRANSFER_SRC;
    let images = masks
        .into_iter()
        .map(|mask| {
            Ok(ForwardImage {
                mask,
                image: Image::new(
                    ctx,
                    mask_name(mask),
                    ImageDesc::d2(width, height, COMPONENT_FORMAT, usage),
                )?,
            })
        })
        .collect::<GpuResult<Vec<_>>>()?;
    let flags = util::sample_count(samples);
    let multisampled = if samples > 1 {
        (0..images.len())
            .map(|i| {
                Image::new(
                    ctx,
                    &format!("component attachment {i} ({samples} samples)"),
                    ImageDesc::d2(
                        width,
                        height,
                        COMPONENT_FORMAT,
                        vk::ImageUsageFlags::COLOR_ATTACHMENT
                            | vk::ImageUsageFlags::TRANSIENT_ATTACHMENT,
                    )
                    .multisampled(flags),
                )
            })
            .collect::<GpuResult<Vec<_>>>()?
    } else {
        Vec::new()
    };
    let depth = Image::new(
        ctx,
        "scene depth",
        ImageDesc::d2(
            width,
            height,
            vk::Format::D32_SFLOAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
        )
        .multisampled(flags),
    )?;
    Ok((images, multisampled, depth))
}

/// The depth pre-pass's pipelines: for leaves cut by their alpha (`scene_depth.frag`) and for
/// whole surfaces (depth only), each when the scene draws such surfaces. They run the shading
/// pass's vertex shader with its depth-only variant (scene.vert DEPTH_ONLY: the position and the
/// uv): the same `precise` code places every vertex identically in both pipelines, which the
/// EQUAL depth test needs.
fn depth_pipelines(
    ctx: &std::sync::Arc<crate::gpu::Context>,
    frame: &Buffer,
    geometry: &SceneGeometry,
    n_targets: usize,
    samples: u32,
) -> GpuResult<(Option<Pipeline>, Option<Pipeline>)> {
    let (fs, vs) = (vk::ShaderStageFlags::FRAGMENT, vk::ShaderStageFlags::VERTEX);
    let depth_items = [
        (shading::FRAME, vs, Desc::Uniform(frame)),
        (shading::LEAF_TEXTURE, fs, geometry.leaf_texture_sampled()),
    ];
    let formats = vec![COMPONENT_FORMAT; n_targets];
    let depth_pipeline = |fragment: Option<&str>| -> GpuResult<Pipeline> {
        let layout = util::written_layout(
            ctx,
            &depth_items,
            std::mem::size_of::<DrawPush>() as u32,
            fs,
        )?;
        let vertex = super::variants::SceneVert::Depth.variant().key;
        util::graphics_pipeline(
            ctx,
            layout,
            &GraphicsDesc {
                vertex: &vertex,
                fragment,
                vertex_input: Some((VERTEX_STRIDE, POSITION_UV_ATTRIBUTES)),
                instance_input: Some((INSTANCE_STRIDE, INSTANCE_MODEL_ATTRIBUTES)),
                color_formats: &formats,
                // Depth only: the component images are the shading pass's.
                color_writes: &vec![vk::ColorComponentFlags::empty(); n_targets],
                depth_format: vk::Format::D32_SFLOAT,
                depth_write: true,
                // Reversed Z (the camera's infinite reversed projection): nearer is greater.
                depth_compare: vk::CompareOp::GREATER,
                depth_bias: None,
                samples: util::sample_count(samples),
                fragment_constants: &[samples],
            },
        )
    };
    let (cut, whole) = geometry.alpha_kinds();
    let depth_cut = cut
        .then(|| depth_pipeline(Some("scene_depth.frag")))
        .transpose()?;
    let depth_whole = whole.then(|| depth_pipeline(None)).transpose()?;
    Ok((depth_cut, depth_whole))
}

/// The shading pipelines' bindings: frame, materials, leaf texture, the light inputs of the
/// sun and sky modes, and the indirect term's buffers (per leaf: `E_ind`, as texels too,
/// `B_direct` and the neighbour counts; per fragment: the thesis's lists).
fn shading_bindings<'a>(
    (sun, sky): (SunShading, SkyShading),
    inputs: &SceneInputs<'a>,
    geometry: &'a SceneGeometry,
    e_ind_texels: Option<&'a TexelView>,
) -> Vec<Bound<'a>> {
    let (fs, vs) = (vk::ShaderStageFlags::FRAGMENT, vk::ShaderStageFlags::VERTEX);
    let mut items = vec![
        (shading::FRAME, vs | fs, Desc::Uniform(inputs.frame)),
        (shading::MATERIALS, fs, Desc::Storage(&geometry.materials)),
        (shading::LEAF_TEXTURE, fs, geometry.leaf_texture_sampled()),
    ];
    bind_light_inputs(sun, sky, inputs, fs, &mut items);
    if let Some(t) = e_ind_texels {
        items.push((shading::INDIRECT_TEXELS, fs, Desc::Texels(t)));
    }
    match &inputs.indirect {
        None => {}
        Some(IndirectSource::PerLeaf {
            e_ind,
            b_direct,
            neighbour_count,
            ..
        }) => items.extend([
            (shading::NEIGHBOUR_COUNT, fs, Desc::Storage(neighbour_count)),
            (shading::LEAF_INDIRECT, vs | fs, Desc::Storage(e_ind)),
            (shading::DIRECT_EXITANCE, fs, Desc::Storage(b_direct)),
        ]),
        Some(IndirectSource::PerFragment {
            leaves,
            b_direct,
            kernels,
            offsets,
            lists,
        }) => items.extend(
            [
                (shading::LEAVES, *leaves),
                (shading::DIRECT_EXITANCE, *b_direct),
                (shading::KERNELS, *kernels),
                (shading::LIST_OFFSETS, *offsets),
                (shading::NEIGHBOUR_LISTS, *lists),
            ]
            .map(|(b, buf)| (b, fs, Desc::Storage(buf))),
        ),
    }
    items
}

impl ScenePass {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        gpu: &Gpu,
        width: u32,
        height: u32,
        samples: u32,
        sun: SunShading,
        sky: SkyShading,
        outputs: Outputs,
        geometry: &SceneGeometry,
        inputs: &SceneInputs,
    ) -> GpuResult<ScenePass> {
        let ctx = &gpu.ctx;
        let masks = output_masks(
            sun != SunShading::None,
            sky != SkyShading::None,
            inputs.indirect.is_some(),
            outputs,
        );
        let (images, multisampled, depth) = forward_images(ctx, (width, height), samples, masks)?;
        let n_targets = images.len();
        let (depth_cut, depth_whole) =
            depth_pipelines(ctx, inputs.frame, geometry, n_targets, samples)?;
        // The shading pass's vertex variant follows the indirect mode (what it fetches per
        // vertex).
        let ind_mode = inputs.indirect.as_ref().map_or(0, IndirectSource::mode);
        let vertex = super::variants::SceneVert::Shading {
            ind: if ind_mode == 2 { 0 } else { ind_mode },
        }
        .variant()
        .key;
        let e_ind_texels = match &inputs.indirect {
            Some(IndirectSource::PerLeaf { e_ind, .. }) => {
                Some(TexelView::new(ctx, e_ind, vk::Format::R32G32B32A32_SFLOAT)?)
            }
            _ => None,
        };
        let items = shading_bindings((sun, sky), inputs, geometry, e_ind_texels.as_ref());
        let formats = vec![COMPONENT_FORMAT; n_targets];
        let masks = vec![vk::ColorComponentFlags::RGBA; n_targets];
        let variant = super::variants::SceneFrag {
            sun: sun as u32,
            sky: sky as u32,
            ind: ind_mode,
            total: outputs == Outputs::Total,
        }
        .variant()
        .key;
        let fs = vk::ShaderStageFlags::FRAGMENT;
        let shading = geometry
            .surfaces()
            .into_iter()
            .map(|surface| {
                let layout =
                    util::written_layout(ctx, &items, std::mem::size_of::<DrawPush>() as u32, fs)?;
                let pipeline = util::graphics_pipeline(
                    ctx,
                    layout,
                    &GraphicsDesc {
                        vertex: &vertex,
                        fragment: Some(&variant),
                        vertex_input: Some((VERTEX_STRIDE, VERTEX_ATTRIBUTES)),
                        instance_input: Some((INSTANCE_STRIDE, INSTANCE_ATTRIBUTES)),
                        color_formats: &formats,
                        color_writes: &masks,
                        depth_format: vk::Format::D32_SFLOAT,
                        // The pre-pass wrote the visible depth: shade exactly there, once.
                        depth_write: false,
                        depth_compare: vk::CompareOp::EQUAL,
                        depth_bias: None,
                        samples: util::sample_count(samples),
                        fragment_constants: &surface.constants(),
                    },
                )?;
                Ok((surface, pipeline))
            })
            .collect::<GpuResult<Vec<_>>>()?;
        Ok(ScenePass {
            depth_cut,
            depth_whole,
            shading,
            images,
            covered: sky != SkyShading::None,
            _e_ind_texels: e_ind_texels,
            multisampled,
            depth,
            depth_kept: std::cell::Cell::new(false),
            width,
            height,
        })
    }

    /// Whether the depth image still holds the visible depth of the view the next frame draws:
    /// `true` after a frame completed and before the camera moves (the renderer says which), so
    /// a frame that only re-lights skips the depth pre-pass.
    pub fn keep_depth(&self, kept: bool) {
        self.depth_kept.set(kept);
    }

    /// The images in attachment order.
    pub fn targets(&self) -> Vec<&Image> {
        self.images.iter().map(|i| &i.image).collect()
    }

    /// Starts the rendering scope (clears the targets) and draws the scene; the caller may record
    /// the sky background before [`Self::end`]. The depth pre-pass runs unless the depth image
    /// still holds this view's depth ([`Self::keep_depth`]); either way the depth is stored for
    /// the next frame.
    pub fn begin_and_draw(&self, gpu: &Gpu, cmd: vk::CommandBuffer, geometry: &SceneGeometry) {
        let kept = self.depth_kept.get();
        let dev = gpu.device();
        self.record_attachment_barriers(dev, cmd, kept);
        let colors = self.colour_attachments();
        let depth = vk::RenderingAttachmentInfo::default()
            .image_view(self.depth.view)
            .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
            .load_op(if kept {
                vk::AttachmentLoadOp::LOAD
            } else {
                vk::AttachmentLoadOp::CLEAR
            })
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                // Reversed Z: 0 is infinitely far.
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 0.0,
                    stencil: 0,
                },
            });
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent: vk::Extent2D {
                    width: self.width,
                    height: self.height,
                },
            })
            .layer_count(1)
            .color_attachments(&colors)
            .depth_attachment(&depth);
        // SAFETY: recording; attachments transitioned above.
        unsafe { dev.cmd_begin_rendering(cmd, &info) };
        util::set_viewport(dev, cmd, self.width, self.height);
        geometry.bind_vertex_buffers(dev, cmd);
        if !kept {
            geometry.draw_surfaces(dev, cmd, |_, cut| {
                let p = if cut {
                    &self.depth_cut
                } else {
                    &self.depth_whole
                };
                p.as_ref().expect("a depth pipeline per kind of draw")
            });
        }
        geometry.draw_surfaces(dev, cmd, |s, _| {
            &self
                .shading
                .iter()
                .find(|(k, _)| *k == s)
                .expect("a shading pipeline per surface the geometry draws")
                .1
        });
    }

    /// The multisampled attachments to their layout, and the depth to its own (a kept depth from
    /// the layout the last frame left it in): the pass's own images. The component images it
    /// hands on are the frame's (their declared uses, `renderer::frame`, put them in
    /// `COLOR_ATTACHMENT_OPTIMAL` before the pass and on to the tone map or the resolve after).
    fn record_attachment_barriers(&self, dev: &ash::Device, cmd: vk::CommandBuffer, kept: bool) {
        for t in &self.multisampled {
            util::image_barrier(
                dev,
                cmd,
                t,
                (
                    vk::PipelineStageFlags2::COMPUTE_SHADER
                        | vk::PipelineStageFlags2::COPY
                        | vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
                    vk::AccessFlags2::SHADER_STORAGE_READ
                        | vk::AccessFlags2::TRANSFER_READ
                        | vk::AccessFlags2::COLOR_ATTACHMENT_WRITE,
                ),
                (
                    vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
                    vk::AccessFlags2::COLOR_ATTACHMENT_WRITE,
                ),
                vk::ImageLayout::UNDEFINED,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            );
        }
        util::image_barrier(
            dev,
            cmd,
            &self.depth,
            (
                vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS,
                vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE,
            ),
            (
                vk::PipelineStageFlags2::EARLY_FRAGMENT_TESTS
                    | vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS,
                vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE
                    | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_READ,
            ),
            // (a kept depth stays in the layout the last frame left it in)
            if kept {
                vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL
            } else {
                vk::ImageLayout::UNDEFINED
            },
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
        );
    }

    /// The colour attachments: each component image, or its multisampled attachment resolved
    /// into it; cleared unless the sky background covers what no surface does.
    fn colour_attachments(&self) -> Vec<vk::RenderingAttachmentInfo<'_>> {
        self.targets()
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let clear = vk::ClearValue {
                    color: vk::ClearColorValue {
                        float32: [0.0, 0.0, 0.0, 1.0],
                    },
                };
                let info = vk::RenderingAttachmentInfo::default()
                    .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                    // Every sample is written when the sky background fills what no surface
                    // covers: nothing to clear.
                    .load_op(if self.covered {
                        vk::AttachmentLoadOp::DONT_CARE
                    } else {
                        vk::AttachmentLoadOp::CLEAR
                    })
                    .clear_value(clear);
                match self.multisampled.get(i) {
                    // The samples' mean lands in the component image; the samples are dropped.
                    Some(ms) => info
                        .image_view(ms.view)
                        .store_op(vk::AttachmentStoreOp::DONT_CARE)
                        .resolve_mode(vk::ResolveModeFlags::AVERAGE)
                        .resolve_image_view(t.view)
                        .resolve_image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL),
                    None => info
                        .image_view(t.view)
                        .store_op(vk::AttachmentStoreOp::STORE),
                }
            })
            .collect()
    }

    /// Ends the rendering scope (the frame's barriers hand the targets on).
    pub fn end(&self, gpu: &Gpu, cmd: vk::CommandBuffer) {
        // SAFETY: matches cmd_begin_rendering in begin_and_draw.
        unsafe { gpu.device().cmd_end_rendering(cmd) };
    }
}
