//! The forest: geometry and the world-space cloud of surface elements built from a [`Scene`].
//!
//! `forest` knows nothing of Vulkan. It produces
//! - one [`SpeciesGeometry`] per species (tree-local meshes, shared by all its instances: the GPU
//!   draws them instanced),
//! - the [`Instance`]s (world transforms in f64, so that a forest far from the origin stays exact),
//! - the world-space leaf cloud ([`LeafElement`]: centre, normal, area, species, instance), ordered
//!   instance by instance so that leaf `instance.leaf_base + local_leaf` is the global leaf id,
//! - the ground square, when the scene has one.

pub mod canopy;
pub mod gltf;
pub mod leaf_cloud;
pub mod leaf_texture;
mod mesh;
pub mod obj;
mod placement;
pub mod split;
pub mod tiling;
mod tree;

pub use crate::scene::GroundExtent;
use crate::scene::{Scene, SpeciesSource};
use glam::{DAffine3, DMat3, DVec3, Vec3};

pub use leaf_texture::{AlphaSource, LeafTexture};

/// Marks a vertex that belongs to bark, not to a leaf.
pub const BARK: u32 = u32::MAX;

/// Mesh vertex in tree-local space, uploaded as is (vertex buffer binding 0).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    /// Species-local leaf index, or [`BARK`].
    pub leaf: u32,
    /// Unit normal (a leaf's vertices all carry the leaf's flat normal).
    pub normal: [f32; 3],
    /// Leaf-texture coordinates (alpha-tested species only; otherwise unused).
    pub uv: [f32; 2],
}

/// One leaf in tree-local space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalLeaf {
    pub centre: Vec3,
    /// Unit normal of the front face.
    pub normal: Vec3,
    /// Visible area `A` (m²): for an alpha-tested quad its area times the texture's coverage.
    pub area: f32,
}

/// Geometry of one species, in tree-local space (base of the trunk at the origin, Y up).
#[derive(Debug, Clone, Default)]
pub struct SpeciesGeometry {
    pub vertices: Vec<Vertex>,
    /// Triangle list of leaf triangles (indices into `vertices`).
    pub leaf_indices: Vec<u32>,
    /// Triangle list of bark triangles.
    pub bark_indices: Vec<u32>,
    /// Leaves, indexed by `Vertex::leaf`.
    pub leaves: Vec<LocalLeaf>,
    /// The leaf triangles' alpha cut, in runs that cover `leaf_indices` in order: each run's
    /// texture (an index into [`Forest::leaf_textures`] once the forest is built, into
    /// `textures` before), or `None` for opaque leaves. Empty without leaves.
    pub leaf_alpha: Vec<AlphaRun>,
    /// The bark triangles' colour textures, in runs that cover `bark_indices` in order (a run's
    /// texture: a layer of [`Forest::leaf_textures`] opaque everywhere, whose colours pattern
    /// the species' bark albedo; docs/assets.md "Bark textures"), or empty when the bark has
    /// no texture. Never an alpha cut.
    pub bark_colour: Vec<AlphaRun>,
    /// The species' own alpha textures as its loader made them; [`Forest::build`] moves them
    /// into [`Forest::leaf_textures`].
    pub textures: Vec<LeafTexture>,
    /// The leaf optics the file itself gives (a glTF leaf material's
    /// `KHR_materials_diffuse_transmission`), if any; [`Forest::build`] resolves them against the
    /// scene's into [`Forest::leaf_optics`].
    pub file_leaf_optics: Option<SpeciesOptics>,
}

/// A species' leaf optics (eq. 4-7): `ρ_r` and `ρ_t`, both faces, `ρ_r + ρ_t ≤ 1` per channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeciesOptics {
    pub reflectance: Vec3,
    pub transmittance: Vec3,
}

impl SpeciesOptics {
    /// What a species' leaves are made of (docs/assets.md "Leaf optics from the file"): the
    /// scene's `leaf_reflectance` / `leaf_transmittance` when it gives either, else the file's own
    /// optics when it has them, else the scene's defaults.
    pub fn resolve(species: &crate::scene::Species, geo: &SpeciesGeometry) -> SpeciesOptics {
        match geo.file_leaf_optics {
            Some(file) if !species.leaf_optics_given => file,
            _ => SpeciesOptics {
                reflectance: species.leaf_reflectance,
                transmittance: species.leaf_transmittance,
            },
        }
    }
}

/// The texture of triangle `t` in `runs` (see [`AlphaRun`]).
fn run_texture(runs: &[AlphaRun], t: usize) -> Option<u32> {
    let i = 3 * t as u32;
    runs.iter()
        .find(|r| r.indices.contains(&i))
        .and_then(|r| r.texture)
}

/// A run of triangles with one texture (or none): for leaves, the alpha texture that cuts them
/// (and its colours); for bark, its colour texture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AlphaRun {
    /// The run's range in `leaf_indices` (a multiple of 3 at both ends).
    pub indices: std::ops::Range<u32>,
    /// The texture's index, or `None`: opaque.
    pub texture: Option<u32>,
}

impl AlphaRun {
    /// `runs` over a list of `count` indices, or, when it has none, one untextured run over all
    /// of them (what each texture is drawn and exported by, one part per run).
    pub fn covering(runs: &[AlphaRun], count: usize) -> std::borrow::Cow<'_, [AlphaRun]> {
        match runs.is_empty() {
            true => std::borrow::Cow::Owned(vec![AlphaRun {
                indices: 0..count as u32,
                texture: None,
            }]),
            false => std::borrow::Cow::Borrowed(runs),
        }
    }
}

impl SpeciesGeometry {
    /// Whether any of its leaves is cut by an alpha texture.
    pub fn alpha_tested(&self) -> bool {
        self.leaf_alpha.iter().any(|r| r.texture.is_some())
    }

    /// The alpha texture of leaf triangle `t` (the `t`-th triple of `leaf_indices`).
    pub fn leaf_triangle_texture(&self, t: usize) -> Option<u32> {
        run_texture(&self.leaf_alpha, t)
    }

    /// The colour texture of bark triangle `t` (the `t`-th triple of `bark_indices`).
    pub fn bark_triangle_texture(&self, t: usize) -> Option<u32> {
        run_texture(&self.bark_colour, t)
    }

    /// Reorders the vertices so that the bark's come first (vertex `k < bark_vertex_count()` is
    /// bark element `k` of every instance: `glsl/scene.vert` finds it from `gl_VertexIndex`).
    pub fn bark_first(mut self) -> SpeciesGeometry {
        let mut order: Vec<u32> = (0..self.vertices.len() as u32).collect();
        order.sort_by_key(|&i| self.vertices[i as usize].leaf != BARK);
        let mut new_index = vec![0u32; order.len()];
        for (new, &old) in order.iter().enumerate() {
            new_index[old as usize] = new as u32;
        }
        self.vertices = order.iter().map(|&i| self.vertices[i as usize]).collect();
        for i in self
            .leaf_indices
            .iter_mut()
            .chain(self.bark_indices.iter_mut())
        {
            *i = new_index[*i as usize];
        }
        self
    }

    /// Bark vertices (the first ones, see [`SpeciesGeometry::bark_first`]).
    pub fn bark_vertex_count(&self) -> usize {
        self.vertices.partition_point(|v| v.leaf == BARK)
    }

    /// The bark's area around each bark vertex: a third of each bark triangle's area to each of
    /// its corners (tree-local m²; Σ = the bark's area).
    pub fn bark_vertex_areas(&self) -> Vec<f64> {
        let mut a = vec![0.0; self.bark_vertex_count()];
        for t in self.bark_indices.chunks_exact(3) {
            let p = [t[0], t[1], t[2]]
                .map(|i| Vec3::from(self.vertices[i as usize].position).as_dvec3());
            let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
            for &i in t {
                if let Some(v) = a.get_mut(i as usize) {
                    *v += area / 3.0;
                }
            }
        }
        a
    }
}

/// One placed tree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Instance {
    /// Index into `Forest::species` (= `Scene::species`).
    pub species: u32,
    /// Tree-local → world: rotation about Y, uniform scale, translation.
    pub transform: DAffine3,
    /// Uniform scale (also inside `transform`), for areas.
    pub scale: f64,
    /// Global id of this instance's first leaf in `Forest::leaves`.
    pub leaf_base: u32,
}

/// One world-space leaf of the cloud the indirect pass reads (thesis §4.6: centre, normal, area).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeafElement {
    pub centre: DVec3,
    pub normal: Vec3,
    pub area: f32,
    pub species: u32,
    pub instance: u32,
}

impl LeafElement {
    /// A uniform point of the element's disc (the exchange's model of a leaf or a bark vertex: its
    /// area around its centre, in its plane), in the tangent frame of `normal` (± the element's
    /// normal: `DVec3::any_orthonormal_pair`). Two draws: the radius, then the angle.
    pub fn point_on_disc(&self, normal: DVec3, rng: &mut impl crate::random::Draw) -> DVec3 {
        let (t, b) = normal.any_orthonormal_pair();
        let r = (self.area as f64 / std::f64::consts::PI).sqrt() * rng.unit_f64().sqrt();
        let phi = 2.0 * std::f64::consts::PI * rng.unit_f64();
        self.centre + r * (phi.cos() * t + phi.sin() * b)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct GroundSquare {
    pub size: f64,
    pub albedo: Vec3,
    pub patch_size: f64,
    /// Whether the plane ends at the square or reaches the horizon (docs/scene.md `ground.extent`).
    pub extent: GroundExtent,
}

/// Half the side of the outermost ring of an infinite ground's mesh (m): seen from 1 km up, the
/// gap it leaves below the horizon is 0.006°, under a pixel of any usual camera.
pub const GROUND_HORIZON_HALF: f64 = 1e7;

/// Most ground patches along one side of the square.
const MAX_PATCHES_PER_SIDE: u32 = 512;

/// The ground's patches in the light exchange: an `n × n` grid over the square, row-major in z then x.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundPatches {
    /// Centre of patch (0, 0) (its −x, −z corner patch), on y = 0.
    pub first_centre: DVec3,
    pub patch: f64,
    pub n: u32,
}

impl GroundSquare {
    /// The ground's triangles (world space, y = 0): the square's two and, for an infinite
    /// ground, square rings around it, each twice as wide as the one inside it, out to
    /// [`GROUND_HORIZON_HALF`]. A triangle's size grows with its distance from the square, so
    /// the `f32` rounding of positions interpolated across it stays as small, relative to the
    /// distance, as on the square (one 10,000 km quad would blur shadows at the square's edge by
    /// metres). What the rasteriser draws and the export writes; the path tracer intersects the
    /// plane itself.
    pub fn mesh(&self) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let corners = |h: f64| {
            let h = h as f32;
            [[-h, 0.0, -h], [h, 0.0, -h], [h, 0.0, h], [-h, 0.0, h]]
        };
        let mut h = 0.5 * self.size;
        let mut positions = corners(h).to_vec();
        let mut triangles = vec![[0, 1, 2], [0, 2, 3]];
        if self.extent == GroundExtent::Infinite {
            while h < GROUND_HORIZON_HALF {
                h = (2.0 * h).min(GROUND_HORIZON_HALF);
                let inner = positions.len() as u32 - 4;
                let outer = inner + 4;
                positions.extend(corners(h));
                for i in 0..4 {
                    let j = (i + 1) % 4;
                    triangles.push([inner + i, outer + i, outer + j]);
                    triangles.push([inner + i, outer + j, inner + j]);
                }
            }
        }
        (positions, triangles)
    }

    /// The patch grid and one surface element per patch (normal +Y, one-sided), with
    /// `species = material` (the ground's material index) and `instance = u32::MAX`.
    pub fn patches(&self, material: u32) -> (GroundPatches, Vec<LeafElement>) {
        let n = ((self.size / self.patch_size).ceil() as u32).clamp(1, MAX_PATCHES_PER_SIDE);
        let patch = self.size / n as f64;
        let first_centre = DVec3::new(
            -0.5 * self.size + 0.5 * patch,
            0.0,
            -0.5 * self.size + 0.5 * patch,
        );
        let elements = (0..n * n)
            .map(|k| LeafElement {
                centre: first_centre
                    + DVec3::new((k % n) as f64 * patch, 0.0, (k / n) as f64 * patch),
                normal: Vec3::Y,
                area: (patch * patch) as f32,
                species: material,
                instance: u32::MAX,
            })
            .collect();
        (
            GroundPatches {
                first_centre,
                patch,
                n,
            },
            elements,
        )
    }
}

#[derive(Debug, Clone)]
pub struct Forest {
    pub species: Vec<SpeciesGeometry>,
    pub instances: Vec<Instance>,
    pub leaves: Vec<LeafElement>,
    pub ground: Option<GroundSquare>,
    /// The leaves' alpha textures, all of one size (the largest species texture's; a smaller
    /// one is resampled to it, [`LeafTexture::resampled`]): the layers of the rasteriser's
    /// texture array, [`AlphaRun::texture`] indexes them.
    pub leaf_textures: Vec<LeafTexture>,
    /// Per species, the leaf optics every renderer uses ([`SpeciesOptics::resolve`]).
    pub leaf_optics: Vec<SpeciesOptics>,
    /// Per species, the side (m, tree-local) of the cells its cards were cut into for the
    /// exchange (docs/assets.md "Large cards in the exchange"), `None` when it has no card or
    /// none was considered (the scene exchanges no light).
    pub card_cells: Vec<Option<f64>>,
    /// Warnings met while building (e.g. degenerate OBJ leaf triangles skipped).
    pub warnings: Vec<String>,
}

/// The bark's elements of the light exchange: one per bark vertex of every instance whose species
/// `takes_part`, at the vertex (world space), along its smooth normal, with its share of the bark's
/// area ([`SpeciesGeometry::bark_vertex_areas`]) — what `render` shades bark with, interpolated
/// between the vertices like the ground between its patches.
#[derive(Debug, Clone, Default)]
pub struct BarkElements {
    pub elements: Vec<LeafElement>,
    /// Per instance: the index (within `elements`) of its first bark vertex's element, or `None`
    /// when its species does not take part.
    pub first: Vec<Option<u32>>,
}

impl Forest {
    /// The instances of species `species`, in order.
    pub fn instances_of(&self, species: usize) -> impl Iterator<Item = &Instance> {
        self.instances
            .iter()
            .filter(move |i| i.species as usize == species)
    }

    /// The bark's elements, material `material(species, trunk)` (see [`BarkElements`]), `trunk`
    /// for a vertex below its tree's lowest leaf centre (the bare trunk under the crown; every
    /// vertex of a tree without leaves).
    pub fn bark_elements(
        &self,
        takes_part: impl Fn(u32) -> bool,
        material: impl Fn(u32, bool) -> u32,
    ) -> BarkElements {
        let areas: Vec<Vec<f64>> = self
            .species
            .iter()
            .map(SpeciesGeometry::bark_vertex_areas)
            .collect();
        let mut crown_base = vec![f64::INFINITY; self.instances.len()];
        for l in &self.leaves {
            if let Some(b) = crown_base.get_mut(l.instance as usize) {
                *b = b.min(l.centre.y);
            }
        }
        let mut out = BarkElements::default();
        for (k, inst) in self.instances.iter().enumerate() {
            if !takes_part(inst.species) {
                out.first.push(None);
                continue;
            }
            out.first.push(Some(out.elements.len() as u32));
            let geo = &self.species[inst.species as usize];
            let rot = inst.transform.matrix3 * (1.0 / inst.scale);
            for (v, &a) in geo.vertices.iter().zip(&areas[inst.species as usize]) {
                let centre = inst
                    .transform
                    .transform_point3(Vec3::from(v.position).as_dvec3());
                out.elements.push(LeafElement {
                    centre,
                    normal: (rot * Vec3::from(v.normal).as_dvec3())
                        .normalize_or(DVec3::Y)
                        .as_vec3(),
                    area: (a * inst.scale * inst.scale) as f32,
                    species: material(inst.species, centre.y < crown_base[k]),
                    instance: k as u32,
                });
            }
        }
        out
    }
}

/// Moves the species' alpha textures into one list of layers of one size (equal textures
/// shared), renumbering the species' runs.
fn gather_textures(species: &mut [SpeciesGeometry]) -> Vec<LeafTexture> {
    let mut layers: Vec<LeafTexture> = Vec::new();
    for geo in species.iter_mut() {
        let own = std::mem::take(&mut geo.textures);
        let global: Vec<u32> = own
            .into_iter()
            .map(|t| match layers.iter().position(|l| *l == t) {
                Some(k) => k as u32,
                None => {
                    layers.push(t);
                    layers.len() as u32 - 1
                }
            })
            .collect();
        for run in geo.leaf_alpha.iter_mut().chain(geo.bark_colour.iter_mut()) {
            run.texture = run.texture.map(|k| global[k as usize]);
        }
    }
    let size = layers.iter().map(|t| t.size).max().unwrap_or(0);
    layers.into_iter().map(|t| t.resampled(size)).collect()
}

/// The side of the cells large leaves are cut into, per unit of the kernel's σ (docs/assets.md
/// "Large cards in the exchange"): a cell gathers and sends as a point, whose error against the
/// cell's integral falls as the square of its size over the distance — under 5 % from σ/2 away
/// at a quarter σ (`indirect::oracle`'s `a_large_card_gathers_as_its_cells_not_as_a_point`),
/// where the kernel's light mostly comes from.
pub const CELL_PER_SIGMA: f64 = 0.25;

/// Neighbour radii below this fraction of the mean leaf size ([`Forest::mean_leaf_size`])
/// switch the exchange off, as σ = 0 does.
pub const MIN_RADIUS_PER_LEAF_SIZE: f64 = 1e-3;

/// Whether a kernel whose neighbours lie within `radius` (m) exchanges any light among leaves
/// of mean size `leaf_size`: a radius below [`MIN_RADIUS_PER_LEAF_SIZE`] of it reaches no
/// neighbour and behaves as σ = 0 (no exchange at all).
pub fn kernel_reaches_a_neighbour(radius: f64, leaf_size: f64) -> bool {
    radius > MIN_RADIUS_PER_LEAF_SIZE * leaf_size && radius.is_finite()
}

/// Largest CPU leaf cloud [`Forest::build`] accepts (the GPU's share is checked by the renderer
/// against the device's memory).
pub const MAX_LEAF_CLOUD_BYTES: u64 = 8 << 30;

#[derive(Debug, thiserror::Error)]
pub enum ForestError {
    #[error("{file}: {message}")]
    Obj { file: String, message: String },
    #[error("{file}: {message}")]
    LeafCloud { file: String, message: String },
    #[error("{file}: {message}")]
    Gltf { file: String, message: String },
    #[error("{file}: `{key}`: {message}")]
    Scene {
        file: String,
        key: String,
        message: String,
    },
}

impl Forest {
    /// Builds all species geometry, places the instances and assembles the world-space leaf cloud.
    pub fn build(scene: &Scene) -> Result<Forest, ForestError> {
        let leaf_texture = LeafTexture::generate();
        let mut warnings = Vec::new();
        let mut species = scene
            .species
            .iter()
            .map(|sp| match &sp.source {
                SpeciesSource::Procedural {
                    shape,
                    seed,
                    height,
                    leaves,
                    leaf_size,
                } => Ok(tree::generate(
                    *shape,
                    *seed,
                    *height,
                    *leaves,
                    *leaf_size,
                    leaf_texture.coverage(),
                )),
                SpeciesSource::Obj {
                    path,
                    leaf_material,
                    scale,
                    up,
                    alpha_cutoff,
                } => obj::load(
                    path,
                    leaf_material,
                    *scale,
                    *up,
                    alpha_cutoff.unwrap_or(leaf_texture::DEFAULT_CUTOFF),
                    &mut warnings,
                ),
                SpeciesSource::Gltf {
                    path,
                    leaf_material,
                    scale,
                    up,
                    alpha_cutoff,
                } => gltf::load(
                    path,
                    leaf_material,
                    *scale,
                    *up,
                    *alpha_cutoff,
                    &mut warnings,
                ),
                SpeciesSource::LeafCloud { path, scale, up } => leaf_cloud::load(path, *scale, *up),
            })
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .map(SpeciesGeometry::bark_first)
            .collect::<Vec<_>>();
        let leaf_textures = gather_textures(&mut species);
        let placements = placement::place(scene)?;
        // Refuse, before allocating it, a leaf cloud that cannot fit in memory.
        let leaf_total: u64 = placements
            .iter()
            .map(|p| species[p.species].leaves.len() as u64)
            .sum();
        let need = leaf_total * std::mem::size_of::<LeafElement>() as u64;
        if need > MAX_LEAF_CLOUD_BYTES {
            return Err(ForestError::Scene {
                file: scene.source.clone(),
                key: "forest".into(),
                message: format!(
                    "{} trees with {leaf_total} leaves need {:.1} GiB for the leaf cloud alone (limit {} GiB); use fewer trees or leaves",
                    placements.len(),
                    need as f64 / (1u64 << 30) as f64,
                    MAX_LEAF_CLOUD_BYTES >> 30
                ),
            });
        }
        let (instances, leaves) = place_leaves(scene, &species, &placements)?;
        let leaf_optics = scene
            .species
            .iter()
            .zip(&species)
            .map(|(sp, geo)| SpeciesOptics::resolve(sp, geo))
            .collect();
        let mut forest = Forest {
            card_cells: vec![None; species.len()],
            leaf_optics,
            species,
            instances,
            leaves,
            ground: scene.ground.as_ref().map(|g| GroundSquare {
                size: g.size,
                albedo: g.albedo,
                patch_size: g.patch_size,
                extent: g.extent,
            }),
            leaf_textures,
            warnings,
        };
        forest.split_large_leaves(scene, &placements)?;
        Ok(forest)
    }

    /// The side of the cells a species' large leaves are cut into for the exchange
    /// ([`split::split_large_leaves`], docs/assets.md "Large cards in the exchange"):
    /// [`CELL_PER_SIGMA`] of the kernel's σ — the scene's σ when it is a number, else the crown's mean free path
    /// ([`canopy::auto_sigma`], which the measured σ of `sigma = "auto"` is of the order of,
    /// and which needs no ray). `None` when the scene exchanges no light (no kernel, no bounce,
    /// or a radius that reaches no neighbour, [`kernel_reaches_a_neighbour`]), and for the
    /// species whose leaves are single leaves by construction — the procedural generator's and
    /// a leaf cloud's discs, the thesis's elements — rather than a file's connected patches,
    /// which may be cards of many leaves.
    fn leaf_split_side(scene: &Scene, forest: &Forest, species: u32) -> Option<f64> {
        let ind = &scene.indirect;
        let from_file = matches!(
            scene.species.get(species as usize).map(|s| &s.source),
            Some(SpeciesSource::Obj { .. } | SpeciesSource::Gltf { .. })
        );
        if !from_file
            || ind.kernel == crate::scene::Kernel::None
            || ind.bounces == crate::scene::Bounces::Fixed(0)
        {
            return None;
        }
        let sigma = match ind.sigma {
            crate::scene::Sigma::Fixed(v) => v,
            _ => canopy::auto_sigma(forest, species)?,
        };
        kernel_reaches_a_neighbour(sigma * ind.cutoff, forest.mean_leaf_size()?)
            .then_some(CELL_PER_SIGMA * sigma)
    }

    /// √ of the mean leaf area of the leaf cloud (m); `None` without leaves.
    pub fn mean_leaf_size(&self) -> Option<f64> {
        (!self.leaves.is_empty()).then(|| {
            (self.leaves.iter().map(|l| l.area as f64).sum::<f64>() / self.leaves.len() as f64)
                .sqrt()
        })
    }

    /// Cuts each file species' cards (alpha-cut leaves) larger than [`Self::leaf_split_side`]
    /// into several leaves ([`split::split_large_leaves`]; in the species' own space, a tree's
    /// scale 1), and places the leaves again when any was cut.
    fn split_large_leaves(
        &mut self,
        scene: &Scene,
        placements: &[placement::Placement],
    ) -> Result<(), ForestError> {
        let mut changed = false;
        for s in 0..self.species.len() {
            let Some(side) = Self::leaf_split_side(scene, self, s as u32) else {
                continue;
            };
            if !self.species[s].alpha_tested() {
                continue;
            }
            let side = split::cell_side(&self.species[s], side);
            self.card_cells[s] = Some(side);
            if let Some(cut) =
                split::split_large_leaves(&self.species[s], &self.leaf_textures, side)
            {
                self.species[s] = cut;
                changed = true;
            }
        }
        if changed {
            (self.instances, self.leaves) = place_leaves(scene, &self.species, placements)?;
        }
        Ok(())
    }
}

/// The instances of `placements` and the world-space leaf cloud, instance by instance.
fn place_leaves(
    scene: &Scene,
    species: &[SpeciesGeometry],
    placements: &[placement::Placement],
) -> Result<(Vec<Instance>, Vec<LeafElement>), ForestError> {
    let mut instances = Vec::with_capacity(placements.len());
    let mut leaves = Vec::new();
    for p in placements {
        let geo = &species[p.species];
        let transform = DAffine3::from_scale_rotation_translation(
            DVec3::splat(p.scale),
            glam::DQuat::from_rotation_y(p.rotation_deg.to_radians()),
            p.position,
        );
        let leaf_base = u32::try_from(leaves.len()).map_err(|_| ForestError::Scene {
            file: scene.source.clone(),
            key: "forest".into(),
            message: "more than 2^32 leaves".into(),
        })?;
        let rot = DMat3::from_rotation_y(p.rotation_deg.to_radians());
        let inst_index = instances.len() as u32;
        leaves.extend(geo.leaves.iter().map(|l| LeafElement {
            centre: transform.transform_point3(l.centre.as_dvec3()),
            normal: rot.mul_vec3(l.normal.as_dvec3()).normalize().as_vec3(),
            area: (l.area as f64 * p.scale * p.scale) as f32,
            species: p.species as u32,
            instance: inst_index,
        }));
        instances.push(Instance {
            species: p.species as u32,
            transform,
            scale: p.scale,
            leaf_base,
        });
    }
    Ok((instances, leaves))
}

impl Forest {
    /// World-space axis-aligned bounds of every drawn surface (trees and ground), or `None` when empty.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for inst in &self.instances {
            for v in &self.species[inst.species as usize].vertices {
                let p = inst
                    .transform
                    .transform_point3(Vec3::from(v.position).as_dvec3());
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        if let Some(g) = &self.ground {
            let h = g.size * 0.5;
            lo = lo.min(DVec3::new(-h, 0.0, -h));
            hi = hi.max(DVec3::new(h, 0.0, h));
        }
        (lo.x <= hi.x).then_some((lo, hi))
    }

    /// The origin both renderers measure positions from: the centre of [`Self::bounds`], or
    /// `fallback` (the camera's target) in an empty scene. Positions relative to it keep the
    /// scene's own precision in `f32`, wherever the scene and the eye are.
    pub fn frame_origin(&self, fallback: DVec3) -> DVec3 {
        self.bounds().map_or(fallback, |(lo, hi)| (lo + hi) * 0.5)
    }

    /// The depth range both renderers' cameras at `eye` use: `far` = the farthest corner of
    /// [`Self::bounds`] from the eye, plus 5 % and 1 m (100 m without bounds; where an
    /// orthographic view ends), `near` = `far · 10⁻⁵` within [1 mm, 5 cm] (5 cm, or closer for a
    /// camera close to a small scene).
    pub fn view_depth_range(&self, eye: DVec3) -> (f64, f64) {
        let far = self
            .bounds()
            .map(|(lo, hi)| {
                (0..8)
                    .map(|i| {
                        let c = DVec3::new(
                            if i & 1 == 0 { lo.x } else { hi.x },
                            if i & 2 == 0 { lo.y } else { hi.y },
                            if i & 4 == 0 { lo.z } else { hi.z },
                        );
                        (c - eye).length()
                    })
                    .fold(0.0f64, f64::max)
            })
            .unwrap_or(100.0)
            * 1.05
            + 1.0;
        ((far * 1e-5).clamp(1e-3, 0.05), far)
    }

    /// The median leaf's width, `√A` of its visible area (m; an alpha-cut card's opaque area), or
    /// `None` without leaves: the size the sun's shadow map must resolve
    /// ([`crate::scene::ShadowMapSize::Auto`]).
    pub fn median_leaf_width(&self) -> Option<f64> {
        let mut areas: Vec<f32> = self.leaves.iter().map(|l| l.area).collect();
        if areas.is_empty() {
            return None;
        }
        let mid = areas.len() / 2;
        let (_, median, _) = areas.select_nth_unstable_by(mid, f32::total_cmp);
        Some((*median as f64).max(0.0).sqrt())
    }

    /// World-space bounds of the trees alone (the leaf cloud and bark), or `None` without trees.
    pub fn tree_bounds(&self) -> Option<(DVec3, DVec3)> {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for inst in &self.instances {
            for v in &self.species[inst.species as usize].vertices {
                let p = inst
                    .transform
                    .transform_point3(Vec3::from(v.position).as_dvec3());
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        (lo.x <= hi.x).then_some((lo, hi))
    }

    /// Total number of drawn triangles (leaves and bark, all instances, and the ground's
    /// [`GroundSquare::mesh`]: 2 for a square).
    pub fn triangle_count(&self) -> usize {
        let trees: usize = self
            .instances
            .iter()
            .map(|i| {
                let g = &self.species[i.species as usize];
                (g.leaf_indices.len() + g.bark_indices.len()) / 3
            })
            .sum();
        trees + self.ground.as_ref().map_or(0, |g| g.mesh().1.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FNV-1a over the bits of everything a seed decides: tree placements, every species' mesh and
    /// every world-space leaf.
    fn fingerprint(forest: &Forest) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut eat = |bits: u64| {
            for byte in bits.to_le_bytes() {
                h = (h ^ byte as u64).wrapping_mul(0x100_0000_01b3);
            }
        };
        for inst in &forest.instances {
            eat(inst.species as u64);
            for c in inst.transform.to_cols_array() {
                eat(c.to_bits());
            }
        }
        for species in &forest.species {
            for v in &species.vertices {
                for c in v.position.iter().chain(&v.normal) {
                    eat(c.to_bits() as u64);
                }
            }
        }
        for leaf in &forest.leaves {
            eat(leaf.centre.x.to_bits() ^ leaf.centre.y.to_bits().rotate_left(21));
            eat(leaf.centre.z.to_bits() ^ (leaf.area.to_bits() as u64).rotate_left(7));
        }
        h
    }

    /// The infinite ground's mesh tiles the square of half-side [`GROUND_HORIZON_HALF`] exactly
    /// (areas add up, every triangle non-degenerate and upward-flat on y = 0), starts with the
    /// square's two triangles, and no triangle is larger than a few times its distance from the
    /// square's centre (the precision argument of [`GroundSquare::mesh`]).
    #[test]
    fn the_infinite_ground_mesh_tiles_the_plane_to_the_horizon() {
        let mut g = GroundSquare {
            size: 60.0,
            albedo: Vec3::splat(0.2),
            patch_size: 0.5,
            extent: GroundExtent::Square,
        };
        let area = |p: &[[f32; 3]], t: &[u32; 3]| {
            let v = |i: u32| Vec3::from(p[i as usize]).as_dvec3();
            0.5 * (v(t[1]) - v(t[0])).cross(v(t[2]) - v(t[0])).length()
        };
        let (p, t) = g.mesh();
        assert_eq!((p.len(), t.len()), (4, 2));
        assert!((t.iter().map(|t| area(&p, t)).sum::<f64>() - 3600.0).abs() < 1e-9);
        g.extent = GroundExtent::Infinite;
        let (p, t) = g.mesh();
        assert_eq!(&t[..2], &[[0, 1, 2], [0, 2, 3]]);
        assert!(p.iter().all(|v| v[1] == 0.0));
        let total: f64 = t.iter().map(|t| area(&p, t)).sum();
        let want = (2.0 * GROUND_HORIZON_HALF).powi(2);
        assert!((total - want).abs() < 1e-6 * want, "{total} vs {want}");
        for tri in &t[2..] {
            assert!(area(&p, tri) > 0.0);
            let v: Vec<DVec3> = tri
                .iter()
                .map(|&i| Vec3::from(p[i as usize]).as_dvec3())
                .collect();
            let near = v.iter().map(|c| c.length()).fold(f64::INFINITY, f64::min);
            let edge = (0..3)
                .map(|k| (v[k] - v[(k + 1) % 3]).length())
                .fold(0.0, f64::max);
            assert!(edge <= 4.0 * near, "edge {edge} at distance {near}");
        }
    }

    /// A seed names one forest in every release (docs/scene.md): the default forest and a second
    /// seed still build exactly the forests recorded before sylva moved to rand 0.10 (whose own
    /// samplers differ from 0.8's; `crate::random` keeps the old draws).
    #[test]
    fn every_seed_keeps_its_forest() {
        let mut got = Vec::new();
        for overrides in [
            vec![],
            vec!["forest.seed=3".into(), "species.0.seed=5".into()],
        ] {
            let scene = Scene::default_forest(&overrides).expect("default scene");
            let forest = Forest::build(&scene).expect("default forest");
            got.push((forest.leaves.len(), fingerprint(&forest)));
        }
        assert_eq!(got, RECORDED);
    }

    const RECORDED: [(usize, u64); 2] =
        [(62500, 13695685515992018907), (62500, 4575336451961511213)];
}
