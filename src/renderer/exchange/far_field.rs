//! The far field's aggregates (compute, `glsl/node_exitance.comp`): before each bounce of the
//! hierarchical exchange, every octree node that a receiver may send as one sums what its senders
//! emit into its directional description (`indirect::tree::node_exitance` is the CPU oracle).
//! Exists only when the scene's near radius is shorter than its cutoff.

use crate::gpu::util::{self, Desc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult};
use crate::passes::bindings::far_field;
use crate::passes::shared::{ExchangePush, NodeExitanceGpu};
use ash::vk;

pub struct FarFieldPass {
    /// One pipeline per exitance input of the bounce chain (B_direct, then the ping-pong buffers).
    dispatches: Vec<Pipeline>,
    /// `NodeExitanceGpu` per far slot.
    pub node_exitance: Buffer,
    _far_nodes: Buffer,
    slots: u32,
}

impl FarFieldPass {
    /// `far_nodes`: the node of each far slot; `inputs`: the exitance each bounce reads;
    /// `ground_fits`: each element's `GroundFit`, with the ground's patches in the exchange (the
    /// aggregates then average their senders' fits too).
    pub fn new(
        gpu: &Gpu,
        leaves: &Buffer,
        nodes: &Buffer,
        sorted: &Buffer,
        far_nodes: &[u32],
        inputs: &[&Buffer],
        ground_fits: Option<&Buffer>,
    ) -> GpuResult<FarFieldPass> {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let far_buffer = util::device_buffer(gpu, "far-field nodes", far_nodes, storage)?;
        let node_exitance = Buffer::new(
            &gpu.ctx,
            "far-field node exitance",
            (far_nodes.len() * std::mem::size_of::<NodeExitanceGpu>()) as u64,
            // (grouped receivers read it through a texel view)
            storage | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let variant = crate::passes::variants::NodeExitance {
            ground: ground_fits.is_some(),
        }
        .variant()
        .key;
        let dispatches = inputs
            .iter()
            .map(|b_in| {
                let mut writes = vec![
                    (far_field::LEAVES, Desc::Storage(leaves)),
                    (far_field::NODES, Desc::Storage(nodes)),
                    (far_field::SORTED, Desc::Storage(sorted)),
                    (far_field::FAR_NODES, Desc::Storage(&far_buffer)),
                    (far_field::EXITANCE_IN, Desc::Storage(b_in)),
                    (far_field::NODE_EXITANCE, Desc::Storage(&node_exitance)),
                ];
                if let Some(fits) = ground_fits {
                    writes.push((far_field::GROUND_FITS, Desc::Storage(fits)));
                }
                util::compute_pipeline::<ExchangePush>(&gpu.ctx, &variant, &writes)
            })
            .collect::<GpuResult<Vec<_>>>()?;
        Ok(FarFieldPass {
            dispatches,
            node_exitance,
            _far_nodes: far_buffer,
            slots: far_nodes.len() as u32,
        })
    }

    /// Device memory this pass holds (bytes).
    pub fn bytes(&self) -> u64 {
        self.node_exitance.size + self._far_nodes.size
    }

    /// Sums the aggregates from exitance input `bounce`, visible to the exchange's next dispatch
    /// (grouped receivers read the sums as texels).
    pub fn record(&self, gpu: &Gpu, cmd: vk::CommandBuffer, bounce: usize) {
        let read = vk::AccessFlags2::SHADER_STORAGE_READ | vk::AccessFlags2::SHADER_SAMPLED_READ;
        record_per_item(gpu, cmd, &self.dispatches[bounce], self.slots, read);
    }
}

/// Records one of the exchange's per-item passes (far slots, senders: `ExchangePush.grid_dims.y`
/// items, 64 per workgroup) and makes what it wrote visible to the exchange's next dispatch as
/// `read`.
pub(super) fn record_per_item(
    gpu: &Gpu,
    cmd: vk::CommandBuffer,
    p: &Pipeline,
    items: u32,
    read: vk::AccessFlags2,
) {
    let push = ExchangePush {
        grid_dims: [0, items, 0, 0],
        ..bytemuck::Zeroable::zeroed()
    };
    p.bind(cmd);
    p.push(cmd, vk::ShaderStageFlags::COMPUTE, &push);
    // SAFETY: recording; the input exitance was made visible by the barrier that follows the
    // dispatch that wrote it (leaf-direct or the previous bounce).
    unsafe { gpu.device().cmd_dispatch(cmd, items.div_ceil(64), 1, 1) };
    util::memory_barrier(
        gpu.device(),
        cmd,
        (
            vk::PipelineStageFlags2::COMPUTE_SHADER,
            vk::AccessFlags2::SHADER_STORAGE_WRITE,
        ),
        (vk::PipelineStageFlags2::COMPUTE_SHADER, read),
    );
}
