//! Indirect light per element (compute, eq. 4-22 with the fixes of docs/lighting.md): every element gathers
//! from the neighbour grid's cells within its radius (every pair) or from a walk of the far
//! field's octree (pairs near, aggregates far); one dispatch per bounce (Jacobi, ping-pong
//! exitance buffers), each preceded by the far field's aggregation when there is one.
//! Runs only when the light or the kernel changes; the forward pass fetches `E_ind` by leaf id.

use super::far_field::FarFieldPass;
use super::sender_exitance::SenderExitancePass;
use crate::gpu::util::{self, DeferredCompute, Desc};
use crate::gpu::{Buffer, Gpu, GpuResult, TexelView};
use crate::indirect::{ExchangeTree, NeighbourGrid, ReceiverGroups};
use crate::passes::bindings::exchange;
use crate::passes::shared::{ExchangePush, NodeGpu};
use ash::vk;
use glam::DVec3;
use rayon::prelude::*;

/// What the exchange reads besides the grid.
/// The ground-plane term's members of [`ExchangePush`] (`ground_origin`, `ground_ids`,
/// `ground_beyond`), zero without a ground in the exchange.
#[derive(Debug, Clone, Copy, Default)]
pub struct GroundPlanePush {
    pub origin: [f32; 4],
    pub ids: [u32; 4],
    pub beyond: [f32; 4],
}

pub struct ExchangeInputs<'a> {
    pub leaves: &'a Buffer,
    pub kernels: &'a Buffer,
    pub materials: &'a Buffer,
    pub b_direct: &'a Buffer,
    /// Present exactly when the ground is in the exchange.
    pub ground: Option<GroundViewInputs<'a>>,
}

/// How each element sees the ground through the canopy (`indirect::GroundView`): the ground-plane
/// term's quadrature for the elements above the ground, and the weights of the senders the
/// ground's patches gather (reciprocity).
pub struct GroundViewInputs<'a> {
    /// Per element, the quadrature's transmittances (`GroundView`): its ground-plane term.
    pub views: &'a Buffer,
    /// Per element, their linear fit (`GroundFit`): how the ground's patches see it (an
    /// aggregate through its senders' fits, averaged by the far field's pass each bounce).
    pub fits: &'a Buffer,
}

/// Where the exchange finds each element's senders.
pub enum Neighbours<'a> {
    /// Every pair within the cutoff from a uniform grid (the oracle mode); `origin`: the grid's
    /// min corner relative to the cloud origin.
    Grid {
        grid: &'a NeighbourGrid,
        origin: [f32; 3],
    },
    /// The far field's octree; `cloud_origin`: the world position the leaf buffer is relative to.
    /// With `groups`, receivers walk it per group (`indirect::groups`) instead of one by one.
    Tree {
        tree: &'a ExchangeTree,
        cloud_origin: DVec3,
        groups: Option<&'a ReceiverGroups>,
    },
}

pub struct IndirectPass {
    /// One pipeline per dispatch of the bounce chain (each with its own in/out bindings); with
    /// cached pair weights, the ones that read them. With the cache, the first is compiled by
    /// [`Self::prepare`] before the first exchange that reads the cache (a re-light): a one-shot
    /// render never compiles it.
    dispatches: Vec<DeferredCompute>,
    /// Cached pair weights: the first dispatch's gather that writes them (run once, by the
    /// scene's first exchange), and whether it has been recorded.
    cache_build: Option<DeferredCompute>,
    cache_built: std::cell::Cell<bool>,
    /// Cached pair weights: the codes (and their texel view), each receiver's pair form factor
    /// sums and each group's first term.
    _cache: Option<PairCache>,
    /// Cached pair weights: the senders' exitance in Morton order, written before each bounce.
    senders: Option<SenderExitancePass>,
    /// The grid's cell starts or the octree's nodes.
    _structure: Buffer,
    /// Element indices by grid cell or in Morton order.
    _sorted: Buffer,
    /// The far field's aggregates, when some node can send as one.
    far_field: Option<FarFieldPass>,
    /// `E_ind` per leaf: 2 × vec4 (front, back).
    pub e_ind: Buffer,
    /// Senders within each element's radius, pairs and aggregates (the false-colour view).
    pub neighbour_count: Buffer,
    /// Exitance of the bounce in progress (only with more than one bounce).
    _ping_pong: Vec<Buffer>,
    /// Grouped receivers: their order, groups, pair ranges and aggregates.
    _groups: Vec<Buffer>,
    /// Grouped receivers read the senders through texel views of the leaf cloud, the Morton
    /// order, each bounce's exitance and the ground views.
    _texels: Vec<TexelView>,
    /// Grouped receivers with aggregates: the far slots' geometry and the two texel views.
    _far_geometry: Option<(Buffer, [TexelView; 2])>,
    push_grid: GridPush,
    /// Workgroups per dispatch.
    workgroups: u32,
}

/// Cached pair weights on the device (grouped receivers only): the codes and their texel view,
/// each receiver's pair form factor sums and each group's first term.
struct PairCache {
    codes: Buffer,
    view: TexelView,
    sums: Buffer,
    offsets: Buffer,
}

impl PairCache {
    fn new(gpu: &Gpu, groups: &ReceiverGroups, leaf_count: u32) -> GpuResult<PairCache> {
        let ctx = &gpu.ctx;
        let format = pair_code_format(gpu).ok_or_else(|| {
            crate::gpu::GpuError::Limit(
                "cached pair weights need 16-bit unsigned storage and uniform texel buffers".into(),
            )
        })?;
        let codes = Buffer::new(
            ctx,
            "cached pair weights",
            groups.cache_bytes().max(8),
            vk::BufferUsageFlags::STORAGE_TEXEL_BUFFER | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let view = TexelView::new(ctx, &codes, format)?;
        let sums = Buffer::new(
            ctx,
            "cached pair form factor sums",
            leaf_count.max(1) as u64 * 8,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let offsets = util::device_buffer(
            gpu,
            "cached pair offsets",
            &groups.cache_offsets(),
            vk::BufferUsageFlags::STORAGE_BUFFER,
        )?;
        Ok(PairCache {
            codes,
            view,
            sums,
            offsets,
        })
    }

    fn bytes(&self) -> u64 {
        self.codes.size + self.sums.size + self.offsets.size
    }
}

/// The grid's min corner and cell size, and its dimensions (the octree: its node count).
type GridPush = ([f32; 4], [u32; 3]);

/// The senders' structure on the device: the grid's cell starts or the octree's nodes, the
/// element indices by cell or in Morton order, and the push constants that locate them.
fn sender_structure(gpu: &Gpu, neighbours: &Neighbours) -> GpuResult<(Buffer, Buffer, GridPush)> {
    let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
    Ok(match neighbours {
        Neighbours::Grid { grid, origin } => (
            util::device_buffer(gpu, "neighbour grid cell starts", &grid.cell_start, storage)?,
            util::device_buffer(gpu, "neighbour grid sorted leaves", &grid.sorted, storage)?,
            (
                [origin[0], origin[1], origin[2], grid.cell as f32],
                grid.dims,
            ),
        ),
        Neighbours::Tree {
            tree, cloud_origin, ..
        } => (
            util::device_buffer(
                gpu,
                "far-field octree",
                &node_data(tree, *cloud_origin),
                storage,
            )?,
            util::device_buffer(
                gpu,
                "far-field sorted senders",
                &tree.sorted,
                storage | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
            )?,
            ([0.0; 4], [tree.nodes.len() as u32, 0, 0]),
        ),
    })
}

/// Grouped receivers' lists on the device: their order, groups, pair ranges and aggregates.
fn group_buffers(gpu: &Gpu, groups: &ReceiverGroups) -> GpuResult<Vec<Buffer>> {
    let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
    // A storage buffer may not be empty: one padding entry for an empty list.
    let non_empty = |v: &[u32]| if v.is_empty() { vec![0] } else { v.to_vec() };
    let ranges: Vec<u32> = groups.ranges.iter().flatten().copied().collect();
    let heads: Vec<u32> = groups.groups.iter().flatten().copied().collect();
    Ok(vec![
        util::device_buffer(gpu, "receiver group order", &groups.order, storage)?,
        util::device_buffer(gpu, "receiver groups", &heads, storage)?,
        util::device_buffer(gpu, "receiver group ranges", &non_empty(&ranges), storage)?,
        util::device_buffer(
            gpu,
            "receiver group aggregates",
            &non_empty(&groups.aggregates),
            storage,
        )?,
    ])
}

/// Grouped receivers with aggregates: each far slot's geometry as 3 texels, and the texel views
/// of it and of the slots' exitance sums.
fn far_slot_geometry(
    gpu: &Gpu,
    tree: &ExchangeTree,
    cloud_origin: DVec3,
    far_field: &FarFieldPass,
) -> GpuResult<(Buffer, [TexelView; 2])> {
    let rgba = vk::Format::R32G32B32A32_SFLOAT;
    let buffer = util::device_buffer(
        gpu,
        "far-field slot geometry",
        &far_geometry(tree, cloud_origin),
        vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
    )?;
    let views = [
        TexelView::new(&gpu.ctx, &buffer, rgba)?,
        TexelView::new(&gpu.ctx, &far_field.node_exitance, rgba)?,
    ];
    Ok((buffer, views))
}

/// Everything one dispatch of the exchange binds, and the shader variant it runs
/// (`glsl/indirect.comp`: `TREE`, `NEXT`, `GROUND`, `LANES`, `CACHE`).
struct DispatchBindings<'a> {
    inputs: &'a ExchangeInputs<'a>,
    structure: &'a Buffer,
    sorted: &'a Buffer,
    e_ind: &'a Buffer,
    neighbour_count: &'a Buffer,
    far_field: Option<&'a FarFieldPass>,
    /// Grouped receivers' lists ([`group_buffers`]; empty when receivers walk one by one).
    group_buffers: &'a [Buffer],
    /// Grouped receivers' texel views: leaf cloud, Morton order, then one per bounce input.
    texels: &'a [TexelView],
    far_geometry: Option<&'a [TexelView; 2]>,
    cache: Option<&'a PairCache>,
    senders: Option<&'a SenderExitancePass>,
    /// `TREE`: 0 grid, 1 octree, 2 with aggregates, 3 grouped, 4 grouped with aggregates.
    variant: u32,
    lanes: u32,
}

impl DispatchBindings<'_> {
    /// The pipeline of bounce `bounce`, reading `b_in` and writing `b_out` (none on the last
    /// bounce); `cached`: 0 without the pair cache, 1 writing it, 2 reading it.
    fn pipeline(
        &self,
        gpu: &Gpu,
        bounce: usize,
        b_in: &Buffer,
        b_out: Option<&Buffer>,
        cached: u32,
    ) -> GpuResult<DeferredCompute> {
        let inputs = self.inputs;
        let mut writes = vec![
            (exchange::LEAVES, Desc::Storage(inputs.leaves)),
            (exchange::KERNELS, Desc::Storage(inputs.kernels)),
            (exchange::STRUCTURE, Desc::Storage(self.structure)),
            (exchange::SORTED, Desc::Storage(self.sorted)),
            (exchange::EXITANCE_IN, Desc::Storage(b_in)),
            (exchange::LEAF_INDIRECT, Desc::Storage(self.e_ind)),
            (
                exchange::NEIGHBOUR_COUNT,
                Desc::Storage(self.neighbour_count),
            ),
        ];
        if let Some(out) = b_out {
            writes.push((exchange::DIRECT_EXITANCE, Desc::Storage(inputs.b_direct)));
            writes.push((exchange::EXITANCE_OUT, Desc::Storage(out)));
            writes.push((exchange::MATERIALS, Desc::Storage(inputs.materials)));
        }
        // (grouped receivers read the aggregates through texel views, FAR_*_TEXELS)
        let grouped = !self.group_buffers.is_empty();
        if let (Some(f), false) = (self.far_field, grouped) {
            writes.push((exchange::NODE_EXITANCE, Desc::Storage(&f.node_exitance)));
        }
        if let [order, heads, ranges, aggregates] = self.group_buffers {
            writes.push((exchange::GROUP_ORDER, Desc::Storage(order)));
            writes.push((exchange::GROUPS, Desc::Storage(heads)));
            writes.push((exchange::RANGES, Desc::Storage(ranges)));
            if self.far_field.is_some() {
                writes.push((exchange::GROUP_AGGREGATES, Desc::Storage(aggregates)));
            }
            writes.push((exchange::LEAF_TEXELS, Desc::Texels(&self.texels[0])));
            writes.push((exchange::SORTED_TEXELS, Desc::Texels(&self.texels[1])));
            writes.push((
                exchange::EXITANCE_TEXELS,
                Desc::Texels(&self.texels[FIXED_TEXELS + bounce]),
            ));
        }
        if let Some([geometry, exitance]) = self.far_geometry {
            writes.push((exchange::FAR_GEOMETRY_TEXELS, Desc::Texels(geometry)));
            writes.push((exchange::FAR_EXITANCE_TEXELS, Desc::Texels(exitance)));
        }
        if let Some(c) = self.cache.filter(|_| cached > 0) {
            // (written as storage texels by the bounce that writes the cache, read as texels)
            let codes = match cached {
                1 => Desc::StorageTexels(&c.view),
                _ => Desc::Texels(&c.view),
            };
            writes.push((exchange::PAIR_CODES, codes));
            writes.push((exchange::PAIR_SUMS, Desc::Storage(&c.sums)));
            writes.push((exchange::PAIR_OFFSETS, Desc::Storage(&c.offsets)));
            if let Some(s) = self.senders {
                writes.push((exchange::SENDER_TEXELS, Desc::Texels(&s.texels)));
            }
        }
        if let Some(g) = &inputs.ground {
            writes.push((exchange::GROUND_VIEWS, Desc::Storage(g.views)));
            writes.push((exchange::GROUND_FITS, Desc::Storage(g.fits)));
        }
        let variant = crate::passes::variants::Indirect {
            tree: self.variant,
            next: b_out.is_some(),
            ground: inputs.ground.is_some(),
            lanes: if grouped { self.lanes } else { 0 },
            cache: cached,
        }
        .variant();
        DeferredCompute::new::<ExchangePush>(&gpu.ctx, &variant.key, &writes)
    }
}

/// Grouped receivers' texel views before the bounce inputs': the leaf cloud and the Morton order.
const FIXED_TEXELS: usize = 2;

impl IndirectPass {
    pub fn new(
        gpu: &Gpu,
        neighbours: &Neighbours,
        inputs: &ExchangeInputs,
        leaf_count: u32,
        bounces: u32,
        cache: bool,
    ) -> GpuResult<IndirectPass> {
        let ctx = &gpu.ctx;
        let (structure, sorted, push_grid) = sender_structure(gpu, neighbours)?;
        let (tree, cloud_origin, groups) = match neighbours {
            Neighbours::Tree {
                tree,
                cloud_origin,
                groups,
            } => (Some(*tree), *cloud_origin, *groups),
            Neighbours::Grid { .. } => (None, DVec3::ZERO, None),
        };
        let far_nodes = tree.map(|t| &t.far_nodes).filter(|far| !far.is_empty());
        let variant = match (tree, far_nodes, groups) {
            (None, _, _) => 0,
            (Some(_), None, None) => 1,
            (Some(_), Some(_), None) => 2,
            (Some(_), None, Some(_)) => 3,
            (Some(_), Some(_), Some(_)) => 4,
        };
        let group_buffers = groups.map(|g| group_buffers(gpu, g)).transpose()?;
        let workgroups = groups.map_or(leaf_count.div_ceil(64), |g| g.groups.len() as u32);
        let (e_ind, neighbour_count, ping_pong) = bounce_buffers(gpu, leaf_count, bounces)?;
        let chain = bounce_chain(inputs.b_direct, &ping_pong, bounces as usize);
        let b_ins: Vec<&Buffer> = chain.iter().map(|(b, _)| *b).collect();
        let far_field = far_nodes
            .map(|far| {
                let fits = inputs.ground.as_ref().map(|g| g.fits);
                FarFieldPass::new(gpu, inputs.leaves, &structure, &sorted, far, &b_ins, fits)
            })
            .transpose()?;
        // Texel views for grouped receivers: leaf cloud, Morton order, then one per bounce input.
        let rgba = vk::Format::R32G32B32A32_SFLOAT;
        let mut texels = Vec::new();
        if groups.is_some() {
            texels.push(TexelView::new(ctx, inputs.leaves, rgba)?);
            texels.push(TexelView::new(ctx, &sorted, vk::Format::R32_UINT)?);
            for b_in in &b_ins {
                texels.push(TexelView::new(ctx, b_in, rgba)?);
            }
        }
        let far_geometry = match (groups, tree, &far_field) {
            (Some(_), Some(tree), Some(f)) => Some(far_slot_geometry(gpu, tree, cloud_origin, f)?),
            _ => None,
        };
        // Cached pair weights (grouped receivers only), and the senders' exitance they read.
        let cache = match groups {
            Some(g) if cache => Some(PairCache::new(gpu, g, leaf_count)?),
            _ => None,
        };
        let senders = match (&cache, tree) {
            (Some(_), Some(tree)) => Some(SenderExitancePass::new(
                gpu,
                &sorted,
                tree.sorted.len() as u32,
                &b_ins,
            )?),
            _ => None,
        };
        let bindings = DispatchBindings {
            inputs,
            structure: &structure,
            sorted: &sorted,
            e_ind: &e_ind,
            neighbour_count: &neighbour_count,
            far_field: far_field.as_ref(),
            group_buffers: group_buffers.as_deref().unwrap_or_default(),
            texels: &texels,
            far_geometry: far_geometry.as_ref().map(|(_, v)| v),
            cache: cache.as_ref(),
            senders: senders.as_ref(),
            variant,
            lanes: group_lanes(gpu),
        };
        let read_cache = if cache.is_some() { 2 } else { 0 };
        let mut dispatches = chain
            .iter()
            .enumerate()
            .map(|(bounce, &(b_in, b_out))| bindings.pipeline(gpu, bounce, b_in, b_out, read_cache))
            .collect::<GpuResult<Vec<_>>>()?;
        let mut cache_build = match (&cache, chain.first()) {
            (Some(_), Some(&(b_in, b_out))) => Some(bindings.pipeline(gpu, 0, b_in, b_out, 1)?),
            _ => None,
        };
        compile_first_exchange(&mut dispatches, cache_build.as_mut())?;
        Ok(IndirectPass {
            dispatches,
            cache_build,
            cache_built: std::cell::Cell::new(false),
            _cache: cache,
            senders,
            _structure: structure,
            _sorted: sorted,
            far_field,
            e_ind,
            neighbour_count,
            _ping_pong: ping_pong,
            _groups: group_buffers.unwrap_or_default(),
            _texels: texels,
            _far_geometry: far_geometry,
            push_grid,
            workgroups,
        })
    }

    /// Device memory this pass holds (bytes): its neighbour structure, outputs, bounce buffers and
    /// far-field aggregates.
    pub fn bytes(&self) -> u64 {
        self._structure.size
            + self._sorted.size
            + self.e_ind.size
            + self.neighbour_count.size
            + self._ping_pong.iter().map(|b| b.size).sum::<u64>()
            + self._groups.iter().map(|b| b.size).sum::<u64>()
            + self._far_geometry.as_ref().map_or(0, |(b, _)| b.size)
            + self.far_field.as_ref().map_or(0, |f| f.bytes())
            + self.pair_cache_bytes()
    }

    /// Device memory of the cached pair weights (codes, pair sums, offsets, the senders' packed
    /// exitance); 0 without them.
    pub fn pair_cache_bytes(&self) -> u64 {
        self._cache.as_ref().map_or(0, PairCache::bytes)
            + self.senders.as_ref().map_or(0, SenderExitancePass::bytes)
    }

    /// Dispatches of the bounce chain (one per bounce).
    pub fn dispatch_count(&self) -> usize {
        self.dispatches.len()
    }

    /// Compiles what recording `bounces` will need and is not compiled yet: the first dispatch
    /// that reads the cached pair weights, once the scene's first exchange has written them.
    pub fn prepare(&mut self, bounces: std::ops::Range<usize>) -> GpuResult<()> {
        for k in bounces.start..bounces.end.min(self.dispatches.len()) {
            if !self.builds_cache(k) {
                self.dispatches[k].compile()?;
            }
        }
        Ok(())
    }

    /// Whether dispatch `k` records the cache's builder instead of its own pipeline: the scene's
    /// first exchange writes the cached pair weights as it gathers.
    fn builds_cache(&self, k: usize) -> bool {
        k == 0 && self.cache_build.is_some() && !self.cache_built.get()
    }

    /// Records the bounce chain's dispatches `bounces` (all of `0..dispatch_count()` for a whole
    /// exchange; a later range continues a chain whose earlier dispatches ran in earlier
    /// submissions, whose outputs these buffers still hold). `ground`: the ground-plane term's
    /// members of [`ExchangePush`]. Between its dispatches the chain records its own barriers; the
    /// frame's (its declared uses, `renderer::frame`) order it after what wrote its inputs and
    /// before what reads its light.
    pub fn record(
        &self,
        gpu: &Gpu,
        cmd: vk::CommandBuffer,
        leaf_count: u32,
        ground: &GroundPlanePush,
        bounces: std::ops::Range<usize>,
    ) {
        let (origin, dims) = self.push_grid;
        let push = ExchangePush {
            grid_origin: origin,
            grid_dims: [dims[0], dims[1], dims[2], leaf_count],
            cloud_to_frame: [0.0; 4],
            ground_origin: ground.origin,
            ground_ids: ground.ids,
            ground_beyond: ground.beyond,
        };
        for (k, p) in self.dispatches.iter().enumerate() {
            if !bounces.contains(&k) {
                continue;
            }
            if k > bounces.start {
                // This bounce reads the previous one's exitance (storage and texels) and the
                // cached weights it wrote, and writes where it read.
                util::memory_barrier(
                    gpu.device(),
                    cmd,
                    (
                        vk::PipelineStageFlags2::COMPUTE_SHADER,
                        vk::AccessFlags2::SHADER_STORAGE_WRITE
                            | vk::AccessFlags2::SHADER_STORAGE_READ,
                    ),
                    (
                        vk::PipelineStageFlags2::COMPUTE_SHADER,
                        vk::AccessFlags2::SHADER_STORAGE_READ
                            | vk::AccessFlags2::SHADER_STORAGE_WRITE
                            | vk::AccessFlags2::SHADER_SAMPLED_READ,
                    ),
                );
            }
            if let Some(f) = &self.far_field {
                f.record(gpu, cmd, k);
            }
            if let Some(s) = &self.senders {
                s.record(gpu, cmd, k);
            }
            // The scene's first exchange writes the cached pair weights as it gathers; every
            // later dispatch reads them (the barrier below orders the two).
            let p = match &self.cache_build {
                Some(build) if self.builds_cache(k) => {
                    self.cache_built.set(true);
                    build
                }
                _ => p,
            }
            .compiled()
            .expect("IndirectPass::prepare compiles every dispatch before it is recorded");
            p.bind(cmd);
            p.push(cmd, vk::ShaderStageFlags::COMPUTE, &push);
            // SAFETY: recording; the inputs were written by the previous dispatch (or pass, or
            // submission) and made visible by the barrier above (or the frame's, for the first);
            // likewise the cached pair weights by the dispatch that wrote them.
            unsafe { gpu.device().cmd_dispatch(cmd, self.workgroups, 1, 1) };
        }
    }
}

/// Invocations per receiver group (`glsl/indirect.comp` LANES): on a CPU device each invocation is
/// a SIMD lane and memory loads are scalar per lane, so 8 invocations each hold 4 of the group's
/// 32 receivers and every sender loaded serves 4 of them; a GPU runs one receiver per invocation.
pub fn group_lanes(gpu: &Gpu) -> u32 {
    if gpu.ctx.properties.device_type == vk::PhysicalDeviceType::CPU {
        8
    } else {
        32
    }
}

/// The texel format of the cached pair weights on this device (one texel per invocation and term,
/// its receivers' 16-bit codes: 4 on a CPU device, 1 elsewhere, [`group_lanes`]), if the device can
/// write and read it as texel buffers.
pub fn pair_code_format(gpu: &Gpu) -> Option<vk::Format> {
    let format = if group_lanes(gpu) == 8 {
        vk::Format::R16G16B16A16_UINT
    } else {
        vk::Format::R16_UINT
    };
    // SAFETY: plain query on a live physical device.
    let features = unsafe {
        gpu.ctx
            .instance
            .get_physical_device_format_properties(gpu.ctx.physical, format)
    }
    .buffer_features;
    let need =
        vk::FormatFeatureFlags::STORAGE_TEXEL_BUFFER | vk::FormatFeatureFlags::UNIFORM_TEXEL_BUFFER;
    features.contains(need).then_some(format)
}

/// Texels of the cached pair weights for `terms` pair terms: one per invocation and term.
pub fn pair_code_texels(gpu: &Gpu, terms: u64) -> u64 {
    terms * group_lanes(gpu) as u64
}

/// Per far slot, what `glsl/indirect.comp` (TREE 4) reads of its node: (centroid relative to the
/// cloud origin, mean sender area), (tensor diagonal, Σ A), (tensor off-diagonal, unused).
fn far_geometry(tree: &ExchangeTree, cloud_origin: DVec3) -> Vec<[f32; 4]> {
    tree.far_nodes
        .iter()
        .flat_map(|&node| {
            let n = &tree.nodes[node as usize];
            let t = n.tensor.map(|v| v as f32);
            let c = (n.centroid - cloud_origin).as_vec3();
            [
                [c.x, c.y, c.z, (n.area / n.count.max(1) as f64) as f32],
                [t[0], t[1], t[2], n.area as f32],
                [t[3], t[4], t[5], 0.0],
            ]
        })
        .collect()
}

/// The octree's nodes as `glsl/indirect.comp` reads them, relative to the cloud origin.
fn node_data(tree: &ExchangeTree, cloud_origin: DVec3) -> Vec<NodeGpu> {
    tree.nodes
        .iter()
        .map(|n| {
            let rel = |p: DVec3| (p - cloud_origin).as_vec3();
            let t = n.tensor.map(|v| v as f32);
            NodeGpu {
                box_lo: rel(n.lo).extend(n.leaf as u32 as f32).to_array(),
                box_hi: rel(n.hi).extend(n.area as f32).to_array(),
                centroid_mean: rel(n.centroid)
                    .extend((n.area / n.count.max(1) as f64) as f32)
                    .to_array(),
                tensor_diag: [t[0], t[1], t[2], 0.0],
                tensor_off: [t[3], t[4], t[5], 0.0],
                links: [n.start, n.end, n.skip, n.far_slot],
            }
        })
        .collect()
}

/// The exchange's outputs and bounce buffers: `E_ind` (2 × vec4 per element, front and back), the
/// senders each element gathers, and the ping-pong exitance of the bounce in progress (only with
/// more than one bounce).
fn bounce_buffers(
    gpu: &Gpu,
    leaf_count: u32,
    bounces: u32,
) -> GpuResult<(Buffer, Buffer, Vec<Buffer>)> {
    let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let gpu_buffer = |name: &str| {
        Buffer::new(
            &gpu.ctx,
            name,
            2 * leaf_count as u64 * 16,
            storage
                | vk::BufferUsageFlags::TRANSFER_SRC
                | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER,
            gpu_allocator::MemoryLocation::GpuOnly,
        )
    };
    let e_ind = gpu_buffer("leaf indirect irradiance")?;
    let neighbour_count = Buffer::new(
        &gpu.ctx,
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
    Ok((e_ind, neighbour_count, ping_pong))
}

/// Compiles, side by side, what the scene's first exchange records (compiling this shader is
/// most of the pass's set-up on a CPU device): every dispatch but the first when the cache's
/// builder stands in for it.
fn compile_first_exchange(
    dispatches: &mut [DeferredCompute],
    cache_build: Option<&mut DeferredCompute>,
) -> GpuResult<()> {
    let skip = cache_build.is_some() as usize;
    dispatches
        .iter_mut()
        .skip(skip)
        .chain(cache_build)
        .collect::<Vec<_>>()
        .into_par_iter()
        .try_for_each(|p| p.compile().map(|_| ()))
}

/// What each bounce reads and writes: bounce 1 reads B_direct; bounce k > 1 reads what bounce
/// k − 1 wrote; the last writes no exitance (only its E_ind is kept).
fn bounce_chain<'a>(
    b_direct: &'a Buffer,
    ping_pong: &'a [Buffer],
    bounces: usize,
) -> Vec<(&'a Buffer, Option<&'a Buffer>)> {
    (0..bounces)
        .map(|k| {
            let b_in = if k == 0 {
                b_direct
            } else {
                &ping_pong[(k - 1) % 2]
            };
            (b_in, (k + 1 < bounces).then(|| &ping_pong[k % 2]))
        })
        .collect()
}
