//! Tone map (docs/lighting.md "Display"): `exposure · radiance` of the requested images through
//! the tone curve (clamp or filmic), sRGB-encoded, packed RGBA8 into a host-visible buffer for the
//! PNG. `crate::display` is its CPU oracle.

use super::shared::TonemapPush;
use crate::gpu::util::{self, Desc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult, Image};
use ash::vk;
use gpu_allocator::MemoryLocation;

pub struct TonemapPass {
    pipeline: Pipeline,
    pub pixels: Buffer,
    width: u32,
    height: u32,
}

impl TonemapPass {
    /// Tone maps sums of `images` (1 to 3: the forward pass's, in attachment order).
    pub fn new(gpu: &Gpu, images: &[&Image], width: u32, height: u32) -> GpuResult<TonemapPass> {
        let ctx = &gpu.ctx;
        let pixels = Buffer::new(
            ctx,
            "tonemapped pixels",
            width as u64 * height as u64 * 4,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuToCpu,
        )?;
        let cs = vk::ShaderStageFlags::COMPUTE;
        let mut bindings = vec![(3, vk::DescriptorType::STORAGE_BUFFER, cs)];
        let mut writes = vec![(3, Desc::Storage(&pixels))];
        for (i, s) in images.iter().enumerate() {
            bindings.push((i as u32, vk::DescriptorType::STORAGE_IMAGE, cs));
            writes.push((i as u32, Desc::StorageImage(s)));
        }
        let layout = util::make_layout(
            ctx,
            &bindings,
            std::mem::size_of::<TonemapPush>() as u32,
            cs,
        )?;
        util::write_set(ctx, layout.set, &writes);
        let variant = format!("tonemap.comp/images{}", images.len());
        let pipeline = Pipeline::compute(ctx, &variant, layout)?;
        Ok(TonemapPass {
            pipeline,
            pixels,
            width,
            height,
        })
    }

    pub fn record(
        &self,
        gpu: &Gpu,
        cmd: vk::CommandBuffer,
        image_mask: u32,
        exposure: f32,
        curve: crate::display::ToneCurve,
    ) {
        self.pipeline.bind(cmd);
        let push = TonemapPush {
            width: self.width,
            height: self.height,
            image_mask,
            exposure,
            curve: curve.code(),
            pad: [0; 3],
        };
        self.pipeline
            .push(cmd, vk::ShaderStageFlags::COMPUTE, &push);
        // SAFETY: recording, pipeline and set bound; the inputs are in GENERAL (scene pass end).
        unsafe {
            gpu.device()
                .cmd_dispatch(cmd, self.width.div_ceil(8), self.height.div_ceil(8), 1)
        };
        util::memory_barrier(
            gpu.device(),
            cmd,
            (
                vk::PipelineStageFlags2::COMPUTE_SHADER,
                vk::AccessFlags2::SHADER_STORAGE_WRITE,
            ),
            (vk::PipelineStageFlags2::HOST, vk::AccessFlags2::HOST_READ),
        );
    }
}
