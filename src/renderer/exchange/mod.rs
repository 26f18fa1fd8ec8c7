//! The light exchange on the GPU, one module with one entry point ([`LeafExchange`]): the
//! exchange's buffers (elements, kernels, ground views, interaction data) packed from its CPU side
//! ([`crate::indirect`], the oracle of every shader here) and its passes, one file each — the
//! per-element direct light ([`leaf_direct`]), the exchange itself ([`indirect`]: the exact sum
//! over a neighbour grid, the far field's octree, receiver groups or cached pair weights), the
//! octree's aggregation ([`far_field`]) and the cached senders' exitance ([`sender_exitance`]) —
//! or the thesis's per-fragment neighbour lists. Built only when the scene has indirect light.

pub mod far_field;
pub mod indirect;
pub mod leaf_direct;
pub mod sender_exitance;

use super::{span, CpuSpan, RenderError};
use crate::forest::{Forest, LeafElement};
use crate::gpu::util;
use crate::gpu::{Buffer, Gpu, GpuResult};
use crate::indirect::groups::GROUP;
use crate::indirect::tree::Visit;
use crate::indirect::{
    ExchangeElements, ExchangeMaterials, ExchangeTree, GroundFit, GroundView, KernelKind,
    KernelSettings, Material, NeighbourGrid, NeighbourLists, ReceiverGroups,
};
use crate::passes::scene::{IndirectSource, SceneInputs, SkyShading, SunShading};
use crate::passes::shared::{ExchangePush, KernelGpu, LeafGpu};
use crate::scene::{IndirectMode, Scene};
use ash::vk;
use glam::{DVec3, Vec3};
use indirect::{ExchangeInputs, GroundPlanePush, GroundViewInputs, IndirectPass, Neighbours};
use leaf_direct::LeafDirectPass;

/// Leaves sampled to estimate the mean neighbour count of the per-leaf mode.
const NEIGHBOUR_SAMPLE: usize = 1024;

pub struct LeafExchange {
    /// World position the leaf centres are stored relative to (the cloud's min corner), so that
    /// f32 keeps millimetres for a forest far from the world origin.
    pub origin: DVec3,
    /// Elements in the exchange: leaves, then ground patches.
    pub count: u32,
    /// The ground's patches, when the ground takes part (elements `forest.leaves.len()..`).
    pub ground_patches: Option<crate::forest::GroundPatches>,
    pub ground_first: u32,
    pub ground_material: u32,
    /// Elements `bark_first..count` are bark vertices.
    pub bark_first: u32,
    /// Per forest instance: the element of its first bark vertex (`None`: its bark is not in the
    /// exchange).
    pub bark_instances: Vec<Option<u32>>,
    pub settings: KernelSettings,
    pub mode: IndirectMode,
    /// Mean number of leaves within a leaf's radius (exact for per-fragment lists, sampled for
    /// per-leaf).
    pub neighbours_per_leaf: f64,
    pub grid_cells: usize,
    pub far_field: Option<FarFieldFigures>,
    leaves: Buffer,
    kernels: Buffer,
    pub b_direct: Buffer,
    /// Each element's direct irradiance per face (2 × vec4), written only for per-leaf fluxes
    /// (`sylva render --leaf-flux`).
    e_direct: Option<Buffer>,
    direct: LeafDirectPass,
    pub indirect: Option<IndirectPass>,
    lists: Option<(Buffer, Buffer)>,
    /// What the exchange could not do as the scene asked (and did instead).
    pub warnings: Vec<String>,
    /// With the ground: how each element sees it through the canopy.
    ground_views: Option<GroundViewBuffers>,
}

/// The buffers of [`GroundViewInputs`]: per element its view of the ground through the canopy
/// (`GroundView`) and that view's linear fit (`GroundFit`).
struct GroundViewBuffers {
    views: Buffer,
    fits: Buffer,
}

impl GroundViewBuffers {
    fn inputs(&self) -> GroundViewInputs<'_> {
        GroundViewInputs {
            views: &self.views,
            fits: &self.fits,
        }
    }

    fn bytes(&self) -> u64 {
        self.views.size + self.fits.size
    }
}

/// The far field's octree: its nodes and how many of them can send as one; with grouped
/// receivers, the groups and what their lists hold.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct FarFieldFigures {
    pub nodes: usize,
    pub aggregates: usize,
    /// `indirect.receivers`: "grouped" or "single".
    pub receivers: &'static str,
    /// Receiver groups (grouped receivers).
    pub groups: Option<usize>,
    /// Terms each receiver evaluates from its group's list (pairs in the ranges plus aggregates,
    /// in or beyond its own cutoff), mean over receivers: the work the GPU does per element.
    pub list_terms_per_element: Option<f64>,
    /// Of those, the aggregates.
    pub list_aggregates_per_element: Option<f64>,
    /// Bytes of the groups' lists (order, groups, ranges, aggregates).
    pub list_bytes: Option<u64>,
    /// Bytes of the cached pair weights (codes, pair sums, offsets; docs/indirect.md "Cached
    /// pair weights"), null when the pairs are evaluated on every bounce.
    pub pair_cache_bytes: Option<u64>,
}

/// The exchange's figures for `--json` and traces.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExchangeFigures {
    pub mode: &'static str,
    /// σ per species (m); null for a species without indirect light.
    pub kernel_sigma: Vec<Option<f64>>,
    pub bounces: u32,
    /// Under `indirect.bounces = "auto"`, the gain per bounce the count was chosen for
    /// (docs/lighting.md "Bounces").
    pub bounce_gain: Option<f64>,
    /// Mean terms an element sums: senders within its radius (exact), or pairs plus aggregates
    /// (far field).
    pub neighbours_per_leaf: f64,
    pub grid_cells: usize,
    /// The octree of the far field (`indirect.near` set).
    pub far_field: Option<FarFieldFigures>,
    /// Device memory of the exchange (bytes): elements, kernels, exitance, neighbour structure,
    /// outputs and aggregates.
    pub memory_bytes: u64,
    /// Elements of each class in the exchange.
    pub leaf_elements: u32,
    pub ground_elements: u32,
    pub bark_elements: u32,
    /// Per species, the visibility measurement behind `sigma = "auto"` (empty otherwise).
    pub kernel_fit: Vec<crate::indirect::KernelMeasurement>,
}

impl LeafExchange {
    pub fn figures(&self) -> ExchangeFigures {
        ExchangeFigures {
            mode: self.mode.name(),
            kernel_sigma: self
                .settings
                .species
                .iter()
                .map(|k| k.map(|k| k.kernel_sigma))
                .collect(),
            bounces: self.settings.bounces,
            bounce_gain: self.settings.bounce_gain,
            neighbours_per_leaf: self.neighbours_per_leaf,
            grid_cells: self.grid_cells,
            far_field: self.far_field,
            memory_bytes: self.leaves.size
                + self.kernels.size
                + self.b_direct.size
                + self.e_direct.as_ref().map_or(0, |b| b.size)
                + self.indirect.as_ref().map_or(0, |p| p.bytes())
                + self.lists.as_ref().map_or(0, |(o, l)| o.size + l.size)
                + self
                    .ground_views
                    .as_ref()
                    .map_or(0, GroundViewBuffers::bytes),
            leaf_elements: self.ground_first,
            ground_elements: self.bark_first - self.ground_first,
            bark_elements: self.count - self.bark_first,
            kernel_fit: self.settings.measured.clone(),
        }
    }

    /// Everything but the forward pass's bindings; `inputs` are the forward pass's (frame uniforms,
    /// shadow map, canopy field), which the direct pass reads too.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        gpu: &Gpu,
        scene: &Scene,
        forest: &Forest,
        settings: KernelSettings,
        sun: SunShading,
        sky: SkyShading,
        inputs: &SceneInputs,
        materials: &Buffer,
        leaf_irradiance: bool,
        spans: &mut Vec<CpuSpan>,
    ) -> Result<LeafExchange, RenderError> {
        let mode = scene.indirect.mode;
        let (mut settings, mut warnings) = kernel_warnings(scene, settings);
        // The exchange's elements: the leaves (their ids are the forward pass's leaf ids), then the
        // ground's patches when the ground takes part.
        let ground_material = ExchangeMaterials {
            species: forest.species.len() as u32,
        }
        .id(Material::Ground);
        let ExchangeElements {
            elements,
            ground,
            bark_first,
            bark_instances,
            ground_views,
        } = span(spans, "exchange elements", || {
            ExchangeElements::new(forest, &settings)
        });
        let count = elements.len() as u32;
        let origin = elements
            .iter()
            .fold(DVec3::splat(f64::INFINITY), |m, l| m.min(l.centre));
        let cloud = CloudBuffers::new(gpu, &elements, origin, &settings, leaf_irradiance, spans)?;
        let direct = LeafDirectPass::new(
            gpu,
            sun,
            sky,
            inputs,
            &cloud.leaves,
            materials,
            &cloud.b_direct,
            cloud.e_direct.as_ref(),
        )?;
        // With the ground: each element's view of it through the canopy (the quadrature's, and
        // its linear fit that the ground's patches see the element through).
        let ground_fits: Vec<GroundFit> = ground_views.iter().map(GroundView::fit).collect();
        let ground_buffers = if ground_views.is_empty() {
            None
        } else {
            let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
            Some(GroundViewBuffers {
                views: util::device_buffer(gpu, "ground views", &ground_views, storage)?,
                fits: util::device_buffer(gpu, "ground view fits", &ground_fits, storage)?,
            })
        };
        let build = ExchangeBuild {
            gpu,
            scene,
            elements: &elements,
            origin,
            ground_material,
        };
        let mut far_field = None;
        let (indirect, lists, neighbours_per_leaf, grid_cells) = match mode {
            IndirectMode::PerLeaf => {
                let exchange = build.per_leaf(
                    &mut settings,
                    &cloud,
                    materials,
                    ground_buffers.as_ref(),
                    spans,
                    &mut warnings,
                )?;
                far_field = exchange.far_field;
                let mean = exchange.neighbours_per_leaf;
                (Some(exchange.pass), None, mean, exchange.grid_cells)
            }
            IndirectMode::PerFragment => {
                let (lists, mean, cells) = build.per_fragment(forest, &settings, spans)?;
                (None, Some(lists), mean, cells)
            }
        };
        let CloudBuffers {
            leaves,
            kernels,
            b_direct,
            e_direct,
        } = cloud;
        Ok(LeafExchange {
            origin,
            count,
            ground_patches: ground.map(|(g, _)| g),
            ground_first: forest.leaves.len() as u32,
            ground_material,
            bark_first,
            bark_instances,
            settings,
            mode,
            neighbours_per_leaf,
            grid_cells,
            far_field,
            leaves,
            kernels,
            b_direct,
            e_direct,
            direct,
            indirect,
            lists,
            ground_views: ground_buffers,
            warnings,
        })
    }

    /// What the forward pass binds for the indirect term.
    pub fn source(&self) -> IndirectSource<'_> {
        match (&self.indirect, &self.lists) {
            (Some(p), _) => IndirectSource::PerLeaf {
                e_ind: &p.e_ind,
                b_direct: &self.b_direct,
                neighbour_count: &p.neighbour_count,
                bark: self.count > self.bark_first,
            },
            (None, Some((offsets, lists))) => IndirectSource::PerFragment {
                leaves: &self.leaves,
                b_direct: &self.b_direct,
                kernels: &self.kernels,
                offsets,
                lists,
            },
            (None, None) => unreachable!("an exchange has one of the two modes"),
        }
    }

    /// Records the per-leaf direct light; `frame_origin`: the origin of `FrameUniforms`' positions.
    /// The ground's patch grid tells the pass which elements are patches (their sun is the mean
    /// over the patch's square).
    pub fn record_direct(&self, gpu: &Gpu, cmd: vk::CommandBuffer, frame_origin: DVec3) {
        let ground = self.ground_push([0.0; 4]);
        let push = ExchangePush {
            grid_origin: [0.0; 4],
            grid_dims: [0, 0, 0, self.count],
            cloud_to_frame: (self.origin - frame_origin)
                .as_vec3()
                .extend(0.0)
                .to_array(),
            ground_origin: ground.origin,
            ground_ids: ground.ids,
            ground_beyond: [0.0; 4],
        };
        self.direct.record(gpu, cmd, &push);
    }

    /// Compiles what recording the bounces `bounces` will need (see [`IndirectPass::prepare`]).
    pub fn prepare_indirect(&mut self, bounces: std::ops::Range<usize>) -> GpuResult<()> {
        match &mut self.indirect {
            Some(p) => p.prepare(bounces),
            None => Ok(()),
        }
    }

    /// Records the bounces `bounces` of the exchange (`0..bounce_dispatches()`: all of it).
    pub fn record_indirect(
        &self,
        gpu: &Gpu,
        cmd: vk::CommandBuffer,
        bounces: std::ops::Range<usize>,
        ground_beyond: [f32; 4],
    ) {
        if let Some(p) = &self.indirect {
            p.record(
                gpu,
                cmd,
                self.count,
                &self.ground_push(ground_beyond),
                bounces,
            );
        }
    }

    /// Dispatches of the exchange's bounce chain (0 without an indirect pass).
    pub fn bounce_dispatches(&self) -> usize {
        self.indirect.as_ref().map_or(0, |p| p.dispatch_count())
    }

    /// Senders within each element's radius, as the indirect pass counted them (per-leaf mode).
    pub fn read_neighbour_counts(&self, gpu: &Gpu) -> GpuResult<Option<Vec<u32>>> {
        self.indirect
            .as_ref()
            .map(|p| {
                util::read_device_buffer(gpu, &p.neighbour_count)
                    .map(|b| bytemuck::cast_slice(&b).to_vec())
            })
            .transpose()
    }

    /// The ground-plane term's push constants: patch (0, 0) relative to the cloud origin, the
    /// grid, and the exitance of the ground beyond the square (`FrameUniforms::ground_beyond`).
    pub fn ground_push(&self, beyond: [f32; 4]) -> GroundPlanePush {
        match &self.ground_patches {
            None => GroundPlanePush::default(),
            Some(g) => {
                let o = (g.first_centre - self.origin).as_vec3();
                GroundPlanePush {
                    origin: [o.x, o.y, o.z, g.patch as f32],
                    ids: [g.n, self.ground_first, 1, self.ground_material],
                    beyond,
                }
            }
        }
    }

    /// Reads `B_direct` and (per-leaf mode) `E_ind` back, per leaf and face (for tests and tools).
    pub fn read_back(&self, gpu: &Gpu) -> GpuResult<(Vec<FacePair>, Option<Vec<FacePair>>)> {
        let b = faces(util::read_device_buffer(gpu, &self.b_direct)?);
        let e = self
            .indirect
            .as_ref()
            .map(|p| util::read_device_buffer(gpu, &p.e_ind))
            .transpose()?
            .map(faces);
        Ok((b, e))
    }

    /// Each element's direct and indirect irradiance per face, when the exchange was built for
    /// per-leaf fluxes (per-leaf mode): `None` otherwise.
    pub fn read_irradiance(&self, gpu: &Gpu) -> GpuResult<Option<(Vec<FacePair>, Vec<FacePair>)>> {
        let (Some(direct), Some(indirect)) = (&self.e_direct, &self.indirect) else {
            return Ok(None);
        };
        Ok(Some((
            faces(util::read_device_buffer(gpu, direct)?),
            faces(util::read_device_buffer(gpu, &indirect.e_ind)?),
        )))
    }
}

/// The settings the exchange runs with and what it could not do as the scene asked: the
/// per-fragment baseline does one bounce, and `bounces = "auto"` says how much light its most
/// bounces leave out.
fn kernel_warnings(scene: &Scene, mut settings: KernelSettings) -> (KernelSettings, Vec<String>) {
    let mut warnings = Vec::new();
    if scene.indirect.mode == IndirectMode::PerFragment && settings.bounces > 1 {
        // (only a fixed count reaches here: "auto" is one bounce per fragment)
        warnings.push(format!(
            "{}: `indirect.bounces` = {}: the per-fragment baseline (the thesis's scheme) does one bounce; use `indirect.mode = \"per-leaf\"` for more",
            scene.source, settings.bounces
        ));
        settings.bounces = 1;
    }
    if let Some(gain) = settings.bounce_gain {
        if let Some(missing) = crate::indirect::light_left_out(gain, settings.bounces) {
            warnings.push(format!(
                "{}: `indirect.bounces` = \"auto\": the exchange keeps {:.0} % of each bounce's light, so its {} bounces (the most \"auto\" runs) leave about {:.0} % of the multiple scattering out; set `indirect.bounces` higher for more",
                scene.source,
                100.0 * gain,
                settings.bounces,
                100.0 * missing
            ));
        }
    }
    (settings, warnings)
}

/// The element cloud on the device: each element's centre, area, normal and species
/// ([`LeafGpu`]), the species' kernels, the direct exitance per face, and (for per-leaf fluxes)
/// the direct irradiance per face.
struct CloudBuffers {
    leaves: Buffer,
    kernels: Buffer,
    b_direct: Buffer,
    e_direct: Option<Buffer>,
}

impl CloudBuffers {
    fn new(
        gpu: &Gpu,
        elements: &[LeafElement],
        origin: DVec3,
        settings: &KernelSettings,
        leaf_irradiance: bool,
        spans: &mut Vec<CpuSpan>,
    ) -> GpuResult<CloudBuffers> {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let leaf_data: Vec<LeafGpu> = elements
            .iter()
            .map(|l| LeafGpu {
                centre_area: (l.centre - origin).as_vec3().extend(l.area).to_array(),
                normal_species: l.normal.extend(l.species as f32).to_array(),
            })
            .collect();
        // (Texel usage: grouped receivers read senders through texel views, `IndirectPass`.)
        let texels = vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER;
        let leaves = span(spans, "upload leaf cloud", || {
            util::device_buffer(gpu, "leaf cloud", &leaf_data, storage | texels)
        })?;
        let kernels = util::device_buffer(gpu, "species kernels", &kernel_data(settings), storage)?;
        let faces = 2 * elements.len() as u64 * 16;
        let b_direct = Buffer::new(
            &gpu.ctx,
            "leaf direct exitance",
            faces,
            storage | vk::BufferUsageFlags::TRANSFER_SRC | texels,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let e_direct = leaf_irradiance
            .then(|| {
                Buffer::new(
                    &gpu.ctx,
                    "leaf direct irradiance",
                    faces,
                    storage | vk::BufferUsageFlags::TRANSFER_SRC,
                    gpu_allocator::MemoryLocation::GpuOnly,
                )
            })
            .transpose()?;
        Ok(CloudBuffers {
            leaves,
            kernels,
            b_direct,
            e_direct,
        })
    }
}

/// What the exchange's neighbour structures are built from.
struct ExchangeBuild<'a> {
    gpu: &'a Gpu,
    scene: &'a Scene,
    elements: &'a [LeafElement],
    /// The world position the element cloud is stored relative to.
    origin: DVec3,
    ground_material: u32,
}

/// The per-leaf exchange's pass and its figures.
struct PerLeafExchange {
    pass: IndirectPass,
    neighbours_per_leaf: f64,
    grid_cells: usize,
    far_field: Option<FarFieldFigures>,
}

impl ExchangeBuild<'_> {
    /// The per-leaf exchange: its senders over a neighbour grid (the exact sum) or the far
    /// field's octree (with receiver groups and cached pair weights where the scene and the
    /// device allow), and its pass. With the ground in the exchange, `ground` holds the ground
    /// views' buffers.
    fn per_leaf(
        &self,
        settings: &mut KernelSettings,
        cloud: &CloudBuffers,
        materials: &Buffer,
        ground: Option<&GroundViewBuffers>,
        spans: &mut Vec<CpuSpan>,
        warnings: &mut Vec<String>,
    ) -> Result<PerLeafExchange, RenderError> {
        let (gpu, elements) = (self.gpu, self.elements);
        let mut grid_built = None;
        let mut tree_built = None;
        let mut groups_built = None;
        let mut cached = false;
        let neighbours = match settings.far_field {
            None => {
                let grid = grid_built.insert(span(spans, "neighbour grid", || {
                    NeighbourGrid::build(elements, settings.max_radius())
                }));
                Neighbours::Grid {
                    origin: (grid.origin - self.origin).as_vec3().to_array(),
                    grid,
                }
            }
            Some(_) => self.tree_neighbours(
                settings,
                (&mut tree_built, &mut groups_built),
                &mut cached,
                spans,
                warnings,
            ),
        };
        let inputs = ExchangeInputs {
            leaves: &cloud.leaves,
            kernels: &cloud.kernels,
            materials,
            b_direct: &cloud.b_direct,
            ground: ground.map(GroundViewBuffers::inputs),
        };
        let count = elements.len() as u32;
        // (on a CPU device most of this span is compiling the exchange's shader variants)
        let pass = span(spans, "exchange pass", || {
            IndirectPass::new(gpu, &neighbours, &inputs, count, settings.bounces, cached)
        })?;
        let neighbours_per_leaf = sampled_terms(&neighbours, elements, settings);
        let far_field = tree_built
            .as_ref()
            .map(|tree| far_field_figures(tree, groups_built.as_ref(), cached, &pass));
        if let Some(grid) = &grid_built {
            warn_loop_limit(gpu, &self.scene.source, grid, elements, settings);
        }
        Ok(PerLeafExchange {
            pass,
            neighbours_per_leaf,
            grid_cells: grid_built.as_ref().map_or(0, NeighbourGrid::cell_count),
            far_field,
        })
    }

    /// The far field's octree over the senders (the ground's patches send through the
    /// ground-plane term instead when the ground takes part), with receiver groups when the
    /// scene asks and the device's texel views allow, and whether their pair weights are cached.
    fn tree_neighbours<'t>(
        &self,
        settings: &mut KernelSettings,
        built: (&'t mut Option<ExchangeTree>, &'t mut Option<ReceiverGroups>),
        cached: &mut bool,
        spans: &mut Vec<CpuSpan>,
        warnings: &mut Vec<String>,
    ) -> Neighbours<'t> {
        let (scene, elements) = (self.scene, self.elements);
        let ground_material = self.ground_material;
        let tree: &ExchangeTree = built.0.insert(span(spans, "far-field octree", || {
            ExchangeTree::build(
                elements,
                |e| !settings.ground || e.species != ground_material,
                settings.aggregate_sizes(),
            )
        }));
        // Grouped receivers read the senders and aggregates through texel views, which a device
        // bounds (at least 65,536 texels): past it, one by one.
        let texels = (2 * elements.len()).max(11 * tree.far_nodes.len()) as u64;
        let limit = self.gpu.ctx.properties.limits.max_texel_buffer_elements as u64;
        if let Some(f) = settings
            .far_field
            .as_mut()
            .filter(|f| f.grouped && texels > limit)
        {
            warnings.push(format!(
                "{}: `indirect.receivers = \"grouped\"` needs {texels} texels per view, more than this device's {limit}: the receivers walk the far field one by one",
                scene.source
            ));
            f.grouped = false;
        }
        let far = settings.far_field.expect("a far field");
        let groups = far.grouped.then(|| {
            &*built.1.insert(span(spans, "receiver groups", || {
                ReceiverGroups::build(elements, settings, tree, far)
            }))
        });
        // Grouped receivers cache their pair weights where the device allows.
        if let Some(g) = groups.filter(|_| scene.indirect.cache) {
            match pair_cache_refusal(self.gpu, g) {
                None => *cached = true,
                Some(why) => warnings.push(format!(
                    "{}: the exchange evaluates its pair weights on every bounce: {why} (`indirect.cache = false` says so without this warning)",
                    scene.source
                )),
            }
        }
        Neighbours::Tree {
            tree,
            cloud_origin: self.origin,
            groups,
        }
    }

    /// The thesis's per-fragment baseline: each leaf's neighbour list within its radius, on the
    /// device, with the mean list length and the grid's cell count.
    fn per_fragment(
        &self,
        forest: &Forest,
        settings: &KernelSettings,
        spans: &mut Vec<CpuSpan>,
    ) -> Result<((Buffer, Buffer), f64, usize), RenderError> {
        let gpu = self.gpu;
        let grid = span(spans, "neighbour grid", || {
            NeighbourGrid::build(self.elements, settings.max_radius())
        });
        let limit = (gpu.ctx.properties.limits.max_storage_buffer_range as u64 / 4).min(1 << 28);
        let radius_of = |species: u32| settings.species[species as usize].map_or(0.0, |k| k.radius);
        let l = span(spans, "neighbour lists", || {
            NeighbourLists::build(&forest.leaves, &grid, |l| radius_of(l.species), limit)
        })
        .map_err(|e| RenderError::Settings(format!("{}: {e}", self.scene.source)))?;
        let mean = l.mean_neighbours();
        // A storage buffer may not be empty: one padding entry when no leaf has neighbours.
        let list = if l.list.is_empty() { vec![0] } else { l.list };
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let offsets = util::device_buffer(gpu, "neighbour list offsets", &l.offsets, storage)?;
        let list = util::device_buffer(gpu, "neighbour lists", &list, storage)?;
        Ok(((offsets, list), mean, grid.cell_count()))
    }
}

/// The mean terms an element gathers, from [`NEIGHBOUR_SAMPLE`] elements evenly spread.
fn sampled_terms(
    neighbours: &Neighbours,
    elements: &[LeafElement],
    settings: &KernelSettings,
) -> f64 {
    let step = (elements.len() / NEIGHBOUR_SAMPLE).max(1);
    let sampled: Vec<usize> = (0..elements.len()).step_by(step).collect();
    let group_of = match neighbours {
        Neighbours::Tree {
            groups: Some(g), ..
        } => Some(g.group_of(elements.len())),
        _ => None,
    };
    let terms: usize = sampled
        .iter()
        .map(|&l| terms_of(neighbours, group_of.as_deref(), elements, settings, l))
        .sum();
    terms as f64 / sampled.len().max(1) as f64
}

/// The far field's figures for `--json` and the bench.
fn far_field_figures(
    tree: &ExchangeTree,
    groups: Option<&ReceiverGroups>,
    cached: bool,
    pass: &IndirectPass,
) -> FarFieldFigures {
    let receivers = groups.map_or(0, ReceiverGroups::receiver_count);
    FarFieldFigures {
        nodes: tree.nodes.len(),
        aggregates: tree.far_nodes.len(),
        receivers: if groups.is_some() {
            "grouped"
        } else {
            "single"
        },
        groups: groups.map(|g| g.groups.len()),
        list_terms_per_element: groups
            .map(|g| (g.pair_terms + g.aggregate_terms()) as f64 / receivers.max(1) as f64),
        list_aggregates_per_element: groups
            .map(|g| g.aggregate_terms() as f64 / receivers.max(1) as f64),
        list_bytes: groups.map(ReceiverGroups::bytes),
        pair_cache_bytes: cached.then(|| pass.pair_cache_bytes()),
    }
}

/// Per element, its two faces' vec4s (front, back) as RGB.
fn faces(bytes: Vec<u8>) -> Vec<FacePair> {
    bytemuck::cast_slice::<u8, [[f32; 4]; 2]>(&bytes)
        .iter()
        .map(|p| [Vec3::from_slice(&p[0][..3]), Vec3::from_slice(&p[1][..3])])
        .collect()
}

/// Iterations after which llvmpipe ends a shader invocation's loops (gallivm's loop limiter).
const LLVMPIPE_LOOP_LIMIT: usize = 65_535;

/// Why the groups' pair weights cannot be cached on this device, if they cannot: they may take a
/// quarter of the largest device-local heap and one allocation, and must fit one texel view
/// (docs/indirect.md "Cached pair weights").
fn pair_cache_refusal(gpu: &Gpu, groups: &ReceiverGroups) -> Option<String> {
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    let terms = groups.cache_terms();
    let bytes = groups.cache_bytes();
    let budget = (gpu.device_local_heap() / 4).min(gpu.max_allocation());
    let texels = indirect::pair_code_texels(gpu, terms);
    let limit = gpu.ctx.properties.limits.max_texel_buffer_elements as u64;
    if indirect::pair_code_format(gpu).is_none() {
        Some(format!(
            "{} cannot read and write 16-bit unsigned texel buffers",
            gpu.device_name()
        ))
    } else if bytes > budget {
        Some(format!(
            "they would take {:.0} MiB, more than a quarter of {}'s memory or one allocation ({:.0} MiB)",
            mib(bytes),
            gpu.device_name(),
            mib(budget)
        ))
    } else if texels > limit || terms * GROUP as u64 > i32::MAX as u64 {
        Some(format!(
            "they would take {texels} texels, more than one texel view of {} holds ({limit})",
            gpu.device_name()
        ))
    } else {
        None
    }
}

/// Warns when an exact-sum receiver would visit more candidates than llvmpipe runs loop
/// iterations (the driver then ends the loop early, silently): the far field
/// (`indirect.near` a number) visits far fewer.
fn warn_loop_limit(
    gpu: &Gpu,
    source: &str,
    grid: &NeighbourGrid,
    elements: &[crate::forest::LeafElement],
    settings: &KernelSettings,
) {
    if !gpu.device_name().contains("llvmpipe") {
        return;
    }
    let worst = elements
        .iter()
        .step_by((elements.len() / NEIGHBOUR_SAMPLE).max(1))
        .filter_map(|e| {
            let k = settings.species[e.species as usize]?;
            let mut n = 0usize;
            grid.for_each_candidate(e.centre, k.radius, |_| n += 1);
            Some(n)
        })
        .max()
        .unwrap_or(0);
    if worst > LLVMPIPE_LOOP_LIMIT {
        tracing::warn!(
            "{source}: the exact sum visits up to {worst} candidates per element, more than the {LLVMPIPE_LOOP_LIMIT} loop iterations llvmpipe runs per shader invocation: its sums are cut short; use the far field (`indirect.near` a number) or a smaller radius"
        );
    }
}

/// The terms element `l` sums (the `neighbours_per_leaf` figure): senders within its radius for
/// the exact sum, pairs plus aggregates for the far field.
fn terms_of(
    neighbours: &Neighbours,
    group_of: Option<&[u32]>,
    elements: &[crate::forest::LeafElement],
    settings: &KernelSettings,
    l: usize,
) -> usize {
    let me = &elements[l];
    let Some(k) = settings.species[me.species as usize] else {
        return 0;
    };
    match neighbours {
        Neighbours::Grid { grid, .. } => {
            let r2 = k.radius * k.radius;
            let mut n = 0;
            grid.for_each_candidate(me.centre, k.radius, |i| {
                n += (i as usize != l
                    && (elements[i as usize].centre - me.centre).length_squared() < r2)
                    as usize
            });
            n
        }
        Neighbours::Tree {
            tree,
            groups: Some(groups),
            ..
        } => {
            let g = group_of.expect("grouped receivers come with their groups")[l] as usize;
            let r2 = k.radius * k.radius;
            let mut n = 0;
            groups.visit(tree, g, |v| match v {
                Visit::Pair(i) => {
                    n += (i as usize != l
                        && (elements[i as usize].centre - me.centre).length_squared() < r2)
                        as usize
                }
                Visit::Aggregate(node) => {
                    n += ((node.centroid - me.centre).length_squared() < r2) as usize
                }
            });
            n
        }
        Neighbours::Tree { tree, .. } => {
            let far = settings.far_field.expect("a tree has far-field settings");
            tree.walk_terms(elements, far, &k, l as u32)
        }
    }
}

/// A per-leaf quantity on its (front, back) faces.
pub type FacePair = [Vec3; 2];

/// `KernelGpu` per species (radius² 0 for a species without a kernel).
fn kernel_data(settings: &KernelSettings) -> Vec<KernelGpu> {
    settings
        .species
        .iter()
        .map(|k| match k {
            None => KernelGpu {
                params: [0.0; 4],
                far_field: [0.0; 4],
                closure: [1.0, 1.0, 0.0, 0.0],
            },
            Some(k) => {
                let s = k.kernel_sigma;
                let (kind, w) = match k.kind {
                    KernelKind::Gaussian => (0.0, 1.0 / (2.0 * s * s)),
                    KernelKind::Laplacian => (1.0, 1.0 / s),
                };
                let opening = settings.far_field.map_or(0.0, |f| f.opening);
                KernelGpu {
                    params: [s as f32, (k.radius * k.radius) as f32, kind, w as f32],
                    far_field: [
                        (k.near_radius * k.near_radius) as f32,
                        (opening * opening) as f32,
                        0.0,
                        0.0,
                    ],
                    closure: {
                        let [a, b] = k.closure.to_gpu();
                        [a, b, 0.0, 0.0]
                    },
                }
            }
        })
        .collect()
}
