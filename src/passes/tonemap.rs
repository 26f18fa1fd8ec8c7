//! Tone map (docs/lighting.md "Display"): `exposure · radiance` of the requested components through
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
    pub fn new(
        gpu: &Gpu,
        sun: Option<&Image>,
        sky: Option<&Image>,
        indirect: Option<&Image>,
        width: u32,
        height: u32,
    ) -> GpuResult<TonemapPass> {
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
        if let Some(s) = sun {
            bindings.push((0, vk::DescriptorType::STORAGE_IMAGE, cs));
            writes.push((0, Desc::StorageImage(s)));
        }
        if let Some(s) = sky {
            bindings.push((1, vk::DescriptorType::STORAGE_IMAGE, cs));
            writes.push((1, Desc::StorageImage(s)));
        }
        if let Some(s) = indirect {
            bindings.push((2, vk::DescriptorType::STORAGE_IMAGE, cs));
            writes.push((2, Desc::StorageImage(s)));
        }
        let layout = util::make_layout(
            ctx,
            &bindings,
            std::mem::size_of::<TonemapPush>() as u32,
            cs,
        )?;
        util::write_set(ctx, layout.set, &writes);
        let variant = format!(
            "tonemap.comp/sun{}_sky{}_ind{}",
            sun.is_some() as u32,
            sky.is_some() as u32,
            indirect.is_some() as u32
        );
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
        component_mask: u32,
        exposure: f32,
        curve: crate::display::ToneCurve,
    ) {
        self.pipeline.bind(cmd);
        let push = TonemapPush {
            width: self.width,
            height: self.height,
            component_mask,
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
