//! Sky background: where no surface was drawn the camera sees the sky's radiance (part of the
//! `sky` component, docs/lighting.md). Reads an equirect bake of the sky model (`sky::SkyRadiance`,
//! the one CPU implementation of each model) in the scene pass's rendering scope.

use super::bindings;
use crate::gpu::util::{self, Desc, GraphicsDesc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult, Image, ImageDesc, Sampler};
use ash::vk;

/// The scene pass's attachments the background draws into: besides the sky image, a sun image
/// before it and an indirect image after it (each written zero), with `samples` coverage samples
/// per pixel.
#[derive(Debug, Clone, Copy)]
pub struct SkyTargets {
    pub sun: bool,
    pub indirect: bool,
    pub samples: u32,
}

pub struct SkyPass {
    pipeline: Pipeline,
    pub texture: Image,
    _sampler: Sampler,
}

impl SkyPass {
    /// `equirect` is RGBA32F, `width × height`, row 0 = zenith (equirect mapping of docs/lighting.md "Sky").
    pub fn new(
        gpu: &Gpu,
        frame: &Buffer,
        equirect: &[[f32; 4]],
        width: u32,
        height: u32,
        targets: SkyTargets,
    ) -> GpuResult<SkyPass> {
        let ctx = &gpu.ctx;
        let texture = Image::new(
            ctx,
            "sky equirect",
            ImageDesc::d2(
                width,
                height,
                vk::Format::R32G32B32A32_SFLOAT,
                vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
            ),
        )?;
        util::upload_image(gpu, &texture, bytemuck::cast_slice(equirect))?;
        let sampler = Sampler::new(
            ctx,
            "sky sampler",
            &vk::SamplerCreateInfo::default()
                .mag_filter(vk::Filter::LINEAR)
                .min_filter(vk::Filter::LINEAR)
                .address_mode_u(vk::SamplerAddressMode::REPEAT)
                .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE),
        )?;
        let fs = vk::ShaderStageFlags::FRAGMENT;
        let layout = util::written_layout(
            ctx,
            &[
                (bindings::sky::FRAME, fs, Desc::Uniform(frame)),
                (
                    bindings::sky::RADIANCE,
                    fs,
                    Desc::sampled(&texture, &sampler),
                ),
            ],
            0,
            fs,
        )?;
        let formats: Vec<vk::Format> = vec![
            super::scene::COMPONENT_FORMAT;
            1 + targets.sun as usize + targets.indirect as usize
        ];
        let masks = vec![vk::ColorComponentFlags::RGBA; formats.len()];
        let variant = super::variants::SkyFrag {
            loc: targets.sun as u32,
            ind: targets.indirect,
        }
        .variant()
        .key;
        let pipeline = util::graphics_pipeline(
            ctx,
            layout,
            &GraphicsDesc {
                vertex: "sky.vert",
                fragment: Some(&variant),
                vertex_input: None,
                instance_input: None,
                color_formats: &formats,
                color_writes: &masks,
                depth_format: vk::Format::D32_SFLOAT,
                depth_write: false,
                // Only where the depth buffer still holds the clear value 0 (reversed Z:
                // infinitely far), which every surface drawn at a finite distance exceeds.
                depth_compare: vk::CompareOp::GREATER_OR_EQUAL,
                depth_bias: None,
                samples: util::sample_count(targets.samples),
                fragment_constants: &[],
            },
        )?;
        Ok(SkyPass {
            pipeline,
            texture,
            _sampler: sampler,
        })
    }

    /// Replaces the sky texture (same size) after the sky changed; the GPU must be idle (the
    /// renderer submits frames synchronously).
    pub fn upload(&self, gpu: &Gpu, equirect: &[[f32; 4]]) -> GpuResult<()> {
        util::upload_image(gpu, &self.texture, bytemuck::cast_slice(equirect))
    }

    /// Records the full-screen triangle inside the scene pass's rendering scope.
    pub fn record(&self, gpu: &Gpu, cmd: vk::CommandBuffer) {
        self.pipeline.bind(cmd);
        // SAFETY: inside a rendering scope whose attachments match the pipeline's formats.
        unsafe { gpu.device().cmd_draw(cmd, 3, 1, 0, 0) };
    }
}
