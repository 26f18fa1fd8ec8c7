//! Sun shadow map (thesis eq. 4-9, `V`): depth of the trees seen from the sun, one layer per
//! occluder set the sun-visibility mode needs — `full` (leaves, alpha-tested, and bark) and/or
//! `opaque` (bark only, for the density modes).

use super::bindings::shading;
use super::geometry::SceneGeometry;
use super::shared::DrawPush;
use super::{INSTANCE_MODEL_ATTRIBUTES, INSTANCE_STRIDE, POSITION_UV_ATTRIBUTES, VERTEX_STRIDE};
use crate::gpu::util::{self, Desc, GraphicsDesc, Pipeline};
use crate::gpu::{Gpu, GpuResult, Image, ImageDesc, Sampler};
use ash::vk;

/// Which occluders a shadow-map layer holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShadowLayer {
    Full,
    Opaque,
}

/// 16-bit depth: the fit spans the trees along the sun, so a step is 1/65,536 of that span — on
/// any forest about an eighth of a texel of the fit's width, finer than the 1.5-texel normal offset
/// the receivers take — and it halves the map's memory (128 MiB a layer at 8192 texels). On
/// llvmpipe a re-lit frame's shadow pass takes what the 32-bit map's did; a one-shot render's first
/// pass is faster (≈ 290 against 350–420 ms at 8192); the default forest's image moved by 2 × 10⁻⁵
/// RMSE against the path tracer (docs/lighting.md "Shadow map and PCF").
pub const SHADOW_DEPTH_FORMAT: vk::Format = vk::Format::D16_UNORM;

pub struct ShadowPass {
    /// Draws a leaf alpha cuts (shadow.frag's alpha test), built when the map holds some.
    cut: Option<Pipeline>,
    /// Draws no alpha cuts, with no fragment shader at all: depth alone, which the driver may test
    /// and write before any shading. Only the pipelines the scene's draws need are built. On
    /// llvmpipe the default forest's one-shot shadow pass (opaque leaf polygons, 8192 texels) read
    /// 288 → 278 ms (medians of six runs alternating two builds), within this machine's noise:
    /// the pass is the map's clear (≈ 120 ms, measured with no draws) and its rasterisation.
    whole: Option<Pipeline>,
    pub map: Image,
    /// Comparison sampler (LESS_OR_EQUAL: lit when the receiver is not behind the stored depth).
    pub sampler: Sampler,
    pub layers: Vec<ShadowLayer>,
    pub resolution: u32,
}

impl ShadowPass {
    pub fn new(
        gpu: &Gpu,
        resolution: u32,
        layers: Vec<ShadowLayer>,
        frame: &crate::gpu::Buffer,
        geometry: &SceneGeometry,
    ) -> GpuResult<ShadowPass> {
        let ctx = &gpu.ctx;
        let mut desc = ImageDesc::d2(
            resolution,
            resolution,
            SHADOW_DEPTH_FORMAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::SAMPLED,
        );
        desc.layers = layers.len() as u32;
        desc.view_type = vk::ImageViewType::TYPE_2D_ARRAY;
        let map = Image::new(ctx, "shadow map", desc)?;
        // Depth bias: slope-scaled so that grazing leaves do not shadow themselves; the
        // constant covers the depth format's quantisation. Together with the receiver's normal offset
        // (FrameUniforms::shadow_params.x) this removes acne on flat leaves.
        let pipeline = |fragment: Option<&'static str>| -> GpuResult<Pipeline> {
            let layout = util::written_layout(
                ctx,
                &[
                    (
                        shading::FRAME,
                        vk::ShaderStageFlags::VERTEX,
                        Desc::Uniform(frame),
                    ),
                    (
                        shading::LEAF_TEXTURE,
                        vk::ShaderStageFlags::FRAGMENT,
                        geometry.leaf_texture_sampled(),
                    ),
                ],
                std::mem::size_of::<DrawPush>() as u32,
                vk::ShaderStageFlags::FRAGMENT,
            )?;
            util::graphics_pipeline(
                ctx,
                layout,
                &GraphicsDesc {
                    vertex: "shadow.vert",
                    fragment,
                    vertex_input: Some((VERTEX_STRIDE, POSITION_UV_ATTRIBUTES)),
                    instance_input: Some((INSTANCE_STRIDE, INSTANCE_MODEL_ATTRIBUTES)),
                    color_formats: &[],
                    color_writes: &[],
                    depth_format: SHADOW_DEPTH_FORMAT,
                    depth_write: true,
                    depth_compare: vk::CompareOp::LESS,
                    depth_bias: Some((1.0, 1.5)),
                    samples: vk::SampleCountFlags::TYPE_1,
                    fragment_constants: &[],
                },
            )
        };
        // Only the pipelines some layer's draws need.
        let (mut cut, mut whole) = (false, false);
        for layer in &layers {
            let (c, w) = geometry.tree_alpha_kinds(*layer == ShadowLayer::Full);
            cut |= c;
            whole |= w;
        }
        let cut = cut.then(|| pipeline(Some("shadow.frag"))).transpose()?;
        let whole = whole.then(|| pipeline(None)).transpose()?;
        let sampler = Sampler::new(
            ctx,
            "shadow comparison sampler",
            &vk::SamplerCreateInfo::default()
                .mag_filter(vk::Filter::LINEAR)
                .min_filter(vk::Filter::LINEAR)
                .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .compare_enable(true)
                .compare_op(vk::CompareOp::LESS_OR_EQUAL),
        )?;
        Ok(ShadowPass {
            cut,
            whole,
            map,
            sampler,
            layers,
            resolution,
        })
    }

    /// Layer index of `which`, as a float for the shader (−1 when absent).
    pub fn layer_index(&self, which: ShadowLayer) -> f32 {
        self.layers
            .iter()
            .position(|&l| l == which)
            .map_or(-1.0, |i| i as f32)
    }

    /// Renders every layer into the map, which the frame has put in `DEPTH_ATTACHMENT_OPTIMAL`
    /// (its declared use, `renderer::frame`); the frame's barriers hand it on to its readers.
    pub fn record(&self, gpu: &Gpu, cmd: vk::CommandBuffer, geometry: &SceneGeometry) {
        let dev = gpu.device();
        for (i, layer) in self.layers.iter().enumerate() {
            let view = if self.layers.len() > 1 {
                self.map.layer_views[i]
            } else {
                self.map.view
            };
            let depth = vk::RenderingAttachmentInfo::default()
                .image_view(view)
                .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
                .load_op(vk::AttachmentLoadOp::CLEAR)
                .store_op(vk::AttachmentStoreOp::STORE)
                .clear_value(vk::ClearValue {
                    depth_stencil: vk::ClearDepthStencilValue {
                        depth: 1.0,
                        stencil: 0,
                    },
                });
            let info = vk::RenderingInfo::default()
                .render_area(vk::Rect2D {
                    offset: vk::Offset2D::default(),
                    extent: vk::Extent2D {
                        width: self.resolution,
                        height: self.resolution,
                    },
                })
                .layer_count(1)
                .depth_attachment(&depth);
            // SAFETY: recording; the attachment is in DEPTH_ATTACHMENT_OPTIMAL (barrier above).
            unsafe { dev.cmd_begin_rendering(cmd, &info) };
            util::set_viewport(dev, cmd, self.resolution, self.resolution);
            geometry.bind_vertex_buffers(dev, cmd);
            geometry.draw_trees(dev, cmd, *layer == ShadowLayer::Full, |alpha_cut| {
                match alpha_cut {
                    true => &self.cut,
                    false => &self.whole,
                }
                .as_ref()
                .expect("a shadow pipeline per kind of draw")
            });
            // SAFETY: matches cmd_begin_rendering above.
            unsafe { dev.cmd_end_rendering(cmd) };
        }
    }
}
