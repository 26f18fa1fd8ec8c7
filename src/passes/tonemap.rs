//! Tone map (docs/lighting.md "Display"): `exposure · radiance` of the requested images through
//! the tone curve (clamp or filmic), sRGB-encoded, packed RGBA8 into a device-local buffer that a
//! window copies onto its swapchain on the GPU, and copied on to a host-visible buffer for a PNG
//! when a frame asks for it. `crate::display` is its CPU oracle.

use super::bindings::tonemap;
use super::shared::TonemapPush;
use crate::gpu::util::{self, Desc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult, Image};
use ash::vk;
use gpu_allocator::MemoryLocation;

pub struct TonemapPass {
    pipeline: Pipeline,
    /// The tone-mapped pixels, RGBA8 (one `u32` each), row 0 at the top; device-local.
    pub pixels: Buffer,
    /// Their host-visible copy, made on the first frame that reads pixels back.
    host: Option<Buffer>,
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
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::GpuOnly,
        )?;
        let cs = vk::ShaderStageFlags::COMPUTE;
        let mut items = vec![(tonemap::PIXELS, cs, Desc::Storage(&pixels))];
        for (&slot, s) in tonemap::IMAGES.iter().zip(images) {
            items.push((slot, cs, Desc::StorageImage(s)));
        }
        let layout =
            util::written_layout(ctx, &items, std::mem::size_of::<TonemapPush>() as u32, cs)?;
        let variant = super::variants::OverImages {
            file: super::variants::OverImages::TONEMAP,
            images: images.len() as u32,
        }
        .variant()
        .key;
        let pipeline = Pipeline::compute(ctx, &variant, layout)?;
        Ok(TonemapPass {
            pipeline,
            pixels,
            host: None,
            width,
            height,
        })
    }

    /// Makes the host-visible copy of the pixels (once), for frames that read them back.
    pub fn ensure_host_copy(&mut self, gpu: &Gpu) -> GpuResult<()> {
        if self.host.is_none() {
            self.host = Some(Buffer::new(
                &gpu.ctx,
                "tonemapped pixels read-back",
                self.pixels.size,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?);
        }
        Ok(())
    }

    /// The pixels of the last frame that copied them to the host (after its fence), RGBA8.
    pub fn host_pixels(&self) -> GpuResult<Option<&[u8]>> {
        let n = self.width as usize * self.height as usize * 4;
        Ok(match &self.host {
            Some(b) => Some(&b.read()?[..n]),
            None => None,
        })
    }

    /// Records the tone map; with `to_host`, also the copy of its pixels to the host-visible
    /// buffer ([`TonemapPass::ensure_host_copy`] made it). Afterwards the pixels are visible to
    /// transfers (a presenter's copy) and, with `to_host`, their copy to the host.
    pub fn record(
        &self,
        gpu: &Gpu,
        cmd: vk::CommandBuffer,
        (image_mask, exposure, curve): (u32, f32, crate::display::ToneCurve),
        to_host: bool,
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
        let dev = gpu.device();
        util::memory_barrier(
            dev,
            cmd,
            (
                vk::PipelineStageFlags2::COMPUTE_SHADER,
                vk::AccessFlags2::SHADER_STORAGE_WRITE,
            ),
            (
                vk::PipelineStageFlags2::COPY,
                vk::AccessFlags2::TRANSFER_READ,
            ),
        );
        let Some(host) = self.host.as_ref().filter(|_| to_host) else {
            return;
        };
        let region = [vk::BufferCopy::default().size(self.pixels.size)];
        // SAFETY: recording, outside a render pass; both buffers hold `size` bytes and the
        // barrier above made the dispatch's writes visible to the copy.
        unsafe { dev.cmd_copy_buffer(cmd, self.pixels.raw, host.raw, &region) };
        util::copies_to_host_barrier(dev, cmd);
    }
}
