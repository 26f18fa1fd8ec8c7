//! The cached exchange's senders (compute, `glsl/sender_exitance.comp`; docs/indirect.md "Cached
//! pair weights"): before each bounce, the exitance of both faces of every sender in the octree's
//! Morton order as one texel (half floats scaled by their largest channel), so that a cached pair
//! term fetches its sender once and needs no Morton index. Exists only with cached pair weights.

use super::far_field::record_per_item;
use crate::gpu::util::{self, Desc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult, TexelView};
use crate::passes::bindings::senders;
use crate::passes::shared::ExchangePush;
use ash::vk;

pub struct SenderExitancePass {
    /// One pipeline per exitance input of the bounce chain (B_direct, then the ping-pong buffers).
    dispatches: Vec<Pipeline>,
    /// One `uvec4` per sender in Morton order, and its texel view.
    _senders: Buffer,
    pub texels: TexelView,
    count: u32,
}

impl SenderExitancePass {
    /// `sorted`: the senders in Morton order (`ExchangeTree::sorted`, `count` of them);
    /// `inputs`: the exitance each bounce reads.
    pub fn new(
        gpu: &Gpu,
        sorted: &Buffer,
        count: u32,
        inputs: &[&Buffer],
    ) -> GpuResult<SenderExitancePass> {
        let senders = Buffer::new(
            &gpu.ctx,
            "cached exchange senders",
            count.max(1) as u64 * 16,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let texels = TexelView::new(&gpu.ctx, &senders, vk::Format::R32G32B32A32_UINT)?;
        let dispatches = inputs
            .iter()
            .map(|b_in| {
                util::compute_pipeline::<ExchangePush>(
                    &gpu.ctx,
                    "sender_exitance.comp",
                    &[
                        (senders::SORTED, Desc::Storage(sorted)),
                        (senders::EXITANCE_IN, Desc::Storage(b_in)),
                        (senders::SENDERS, Desc::Storage(&senders)),
                    ],
                )
            })
            .collect::<GpuResult<Vec<_>>>()?;
        Ok(SenderExitancePass {
            dispatches,
            _senders: senders,
            texels,
            count,
        })
    }

    /// Device memory this pass holds (bytes).
    pub fn bytes(&self) -> u64 {
        self._senders.size
    }

    /// Writes the senders from exitance input `bounce`, visible to the exchange's next dispatch.
    pub fn record(&self, gpu: &Gpu, cmd: vk::CommandBuffer, bounce: usize) {
        let read = vk::AccessFlags2::SHADER_SAMPLED_READ;
        record_per_item(gpu, cmd, &self.dispatches[bounce], self.count, read);
    }
}
