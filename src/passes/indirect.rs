//! Indirect light per leaf (compute, eq. 4-22 with DESIGN §2's fixes): every leaf gathers over the
//! 27 neighbour-grid cells around it; one dispatch per bounce (Jacobi, ping-pong exitance buffers).
//! Runs only when the light or the kernel changes; the forward pass fetches `E_ind` by leaf id.

use super::shared::ExchangePush;
use crate::gpu::util::{self, Desc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult};
use crate::indirect::NeighbourGrid;
use ash::vk;

/// What the exchange reads besides the grid.
pub struct ExchangeInputs<'a> {
    pub leaves: &'a Buffer,
    pub kernels: &'a Buffer,
    pub materials: &'a Buffer,
    pub b_direct: &'a Buffer,
}

pub struct IndirectPass {
    /// One pipeline per dispatch of the bounce chain (each with its own in/out bindings).
    dispatches: Vec<Pipeline>,
    pub cell_start: Buffer,
    pub sorted: Buffer,
    /// `E_ind` per leaf: 2 × vec4 (front, back).
    pub e_ind: Buffer,
    /// Senders within each element's radius (the false-colour view).
    pub neighbour_count: Buffer,
    /// Exitance of the bounce in progress (only with more than one bounce).
    _ping_pong: Vec<Buffer>,
    pub push_grid: ([f32; 4], [u32; 3]),
}

impl IndirectPass {
    /// `grid_origin_rel`: the grid's min corner relative to the cloud origin.
    pub fn new(
        gpu: &Gpu,
        grid: &NeighbourGrid,
        grid_origin_rel: [f32; 3],
        inputs: &ExchangeInputs,
        leaf_count: u32,
        bounces: u32,
    ) -> GpuResult<IndirectPass> {
        let ctx = &gpu.ctx;
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let cell_start =
            util::device_buffer(gpu, "neighbour grid cell starts", &grid.cell_start, storage)?;
        let sorted =
            util::device_buffer(gpu, "neighbour grid sorted leaves", &grid.sorted, storage)?;
        let slots = 2 * leaf_count as u64 * 16;
        let gpu_buffer = |name: &str| {
            Buffer::new(
                ctx,
                name,
                slots,
                storage | vk::BufferUsageFlags::TRANSFER_SRC,
                gpu_allocator::MemoryLocation::GpuOnly,
            )
        };
        let e_ind = gpu_buffer("leaf indirect irradiance")?;
        let neighbour_count = Buffer::new(
            ctx,
            "neighbours per element",
            leaf_count as u64 * 4,
            storage | vk::BufferUsageFlags::TRANSFER_SRC,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let ping_pong = if bounces > 1 {
            vec![gpu_buffer("exitance ping")?, gpu_buffer("exitance pong")?]
        } else {
            Vec::new()
        };
        let cs = vk::ShaderStageFlags::COMPUTE;
        let make = |b_in: &Buffer, b_out: Option<&Buffer>| -> GpuResult<Pipeline> {
            let mut bindings: Vec<_> = (0..6)
                .chain([9])
                .map(|b| (b, vk::DescriptorType::STORAGE_BUFFER, cs))
                .collect();
            let mut writes = vec![
                (0, Desc::Storage(inputs.leaves)),
                (1, Desc::Storage(inputs.kernels)),
                (2, Desc::Storage(&cell_start)),
                (3, Desc::Storage(&sorted)),
                (4, Desc::Storage(b_in)),
                (5, Desc::Storage(&e_ind)),
                (9, Desc::Storage(&neighbour_count)),
            ];
            if let Some(out) = b_out {
                bindings.extend((6..9).map(|b| (b, vk::DescriptorType::STORAGE_BUFFER, cs)));
                writes.push((6, Desc::Storage(inputs.b_direct)));
                writes.push((7, Desc::Storage(out)));
                writes.push((8, Desc::Storage(inputs.materials)));
            }
            let layout = util::make_layout(
                ctx,
                &bindings,
                std::mem::size_of::<ExchangePush>() as u32,
                cs,
            )?;
            util::write_set(ctx, layout.set, &writes);
            Pipeline::compute(
                ctx,
                &format!("indirect.comp/next{}", b_out.is_some() as u32),
                layout,
            )
        };
        // Bounce 1 reads B_direct; bounce k > 1 reads what bounce k − 1 wrote; only the last
        // bounce's E_ind is kept.
        let mut dispatches = Vec::new();
        let mut b_in = inputs.b_direct;
        for k in 0..bounces {
            let last = k + 1 == bounces;
            let out = (!last).then(|| &ping_pong[(k % 2) as usize]);
            dispatches.push(make(b_in, out)?);
            if let Some(o) = out {
                b_in = o;
            }
        }
        let push_grid = (
            [
                grid_origin_rel[0],
                grid_origin_rel[1],
                grid_origin_rel[2],
                grid.cell as f32,
            ],
            grid.dims,
        );
        Ok(IndirectPass {
            dispatches,
            cell_start,
            sorted,
            e_ind,
            neighbour_count,
            _ping_pong: ping_pong,
            push_grid,
        })
    }

    /// `ground`: the ground-plane term's (`ground_origin`, `ground_ids`) of [`ExchangePush`].
    pub fn record(
        &self,
        gpu: &Gpu,
        cmd: vk::CommandBuffer,
        leaf_count: u32,
        ground: ([f32; 4], [u32; 4]),
    ) {
        let (origin, dims) = self.push_grid;
        let push = ExchangePush {
            grid_origin: origin,
            grid_dims: [dims[0], dims[1], dims[2], leaf_count],
            cloud_to_camera: [0.0; 4],
            ground_origin: ground.0,
            ground_ids: ground.1,
        };
        for p in &self.dispatches {
            p.bind(cmd);
            p.push(cmd, vk::ShaderStageFlags::COMPUTE, &push);
            // SAFETY: recording; the inputs were written by the previous dispatch, made visible
            // by the barrier below (or by the leaf-direct pass's barrier for the first).
            unsafe {
                gpu.device()
                    .cmd_dispatch(cmd, leaf_count.div_ceil(64), 1, 1)
            };
            util::memory_barrier(
                gpu.device(),
                cmd,
                (
                    vk::PipelineStageFlags2::COMPUTE_SHADER,
                    vk::AccessFlags2::SHADER_STORAGE_WRITE | vk::AccessFlags2::SHADER_STORAGE_READ,
                ),
                (
                    vk::PipelineStageFlags2::COMPUTE_SHADER
                        | vk::PipelineStageFlags2::FRAGMENT_SHADER
                        | vk::PipelineStageFlags2::COPY,
                    vk::AccessFlags2::SHADER_STORAGE_READ
                        | vk::AccessFlags2::SHADER_STORAGE_WRITE
                        | vk::AccessFlags2::TRANSFER_READ,
                ),
            );
        }
    }
}
