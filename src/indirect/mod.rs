//! Indirect light between leaves (thesis §4.6, eq. 4-20..4-22, with the fixes of docs/lighting.md).
//!
//! The visibility between two leaves is replaced by a radial kernel `k(d)`; each leaf gathers the
//! radiance its neighbours send toward it through the disk form factor
//! `F_li = k(d)·A_i·|cos θ_i||cos θ_l| / (π d² + A_i)`, per face, with `Σ_i F_li ≤ 1` enforced.
//!
//! This module is the CPU side of the exchange and the oracle of its shaders: the kernel and form
//! factor ([`kernel_weight`], [`form_factor`]), the per-species kernel settings with the automatic σ
//! ([`KernelSettings`]), the uniform neighbour grid ([`NeighbourGrid`]), the thesis's explicit
//! neighbour lists ([`NeighbourLists`]) and a brute-force all-pairs gather ([`oracle`]). The same
//! formulas are written once more, in `glsl/exchange.glsl`; tests check one against the other.

pub mod budget;
pub mod elements;
pub mod grid;
pub mod groups;
pub mod oracle;
pub mod tree;
pub mod visibility;

pub use elements::{ExchangeElements, GroundFit, GroundView, LeafOptics};
pub use grid::{NeighbourGrid, NeighbourLists};
pub use groups::ReceiverGroups;
pub use tree::{AggregateSizes, ExchangeTree, FarField};
pub use visibility::{KernelMeasurement, ReceiverClass};

use crate::fit::PowerFit;
use crate::forest::Forest;
use crate::scene::{Bounces, GroundSigma, Indirect, Kernel, Scene, Sigma};
use glam::{DVec3, Vec3};

pub use crate::forest::canopy::SPHERICAL_G;
pub use crate::forest::canopy::{auto_sigma, crown_mean_free_path};

pub use crate::forest::MIN_RADIUS_PER_LEAF_SIZE;

/// Kernel type as the shaders encode it (`SpeciesKernel::params.z`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelKind {
    Gaussian = 0,
    Laplacian = 1,
}

/// The kernel of one species (the receiving leaf's species picks it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeciesKernel {
    pub kind: KernelKind,
    /// `σ` (m), > 0.
    pub kernel_sigma: f64,
    /// Neighbours count within `cutoff · σ` (m).
    pub radius: f64,
    /// Senders are summed pair by pair within `near · σ` (m, at most `radius`); beyond it octree
    /// aggregates send (`radius` when the scene has no far field).
    pub near_radius: f64,
    /// The closure (docs/lighting.md "Fix 2: the energy bound"): a face that gathers `G = Σ F k`
    /// of form factor from the elements sees `closure(G) = min(1, a G^b)` of its hemisphere
    /// closed by them where the bound alone says `min(1, G)`: the bound itself
    /// ([`PowerFit::IDENTITY`]) unless `sigma = "auto"` measured it ([`visibility`]).
    pub closure: PowerFit,
}

impl SpeciesKernel {
    /// The kernel of σ `sigma` under `[indirect]`: radius `cutoff · σ`, near radius `near · σ`
    /// (at most the radius; the radius itself without a far field).
    pub fn new(kind: KernelKind, sigma: f64, ind: &Indirect) -> SpeciesKernel {
        let radius = sigma * ind.cutoff;
        SpeciesKernel {
            kind,
            kernel_sigma: sigma,
            radius,
            near_radius: ind.near.map_or(radius, |n| (n * sigma).min(radius)),
            closure: PowerFit::IDENTITY,
        }
    }

    /// The factor on the light and the form factor a face gathers from the elements before the
    /// ground-plane term and the bound: `closure(G)/min(1, G)`, exactly 1 for the bound alone
    /// (and where nothing is gathered). `glsl/exchange.glsl` `gather_closure`.
    pub fn closure_factor(&self, gathered: f64) -> f64 {
        match gathered > 0.0 && self.closure != PowerFit::IDENTITY {
            true => self.closure.apply(gathered) / gathered.min(1.0),
            false => 1.0,
        }
    }
}

/// The exchange as a scene asks for it, resolved per species. `None` when the scene has no
/// indirect light at all (kernel `none`, σ = 0, cutoff 0, no leaves or no bounces).
#[derive(Debug, Clone, PartialEq)]
pub struct KernelSettings {
    /// Per material index of the exchange's elements (see [`ExchangeMaterials`]): the species'
    /// leaves, then the ground when it takes part, then each species' bark within its crown and
    /// each species' trunk when any bark does.
    pub species: Vec<Option<SpeciesKernel>>,
    /// Jacobi iterations of the exchange: the scene's count, or under `bounces = "auto"`
    /// [`bounces_needed`] of [`Self::bounce_gain`].
    pub bounces: u32,
    /// Under `bounces = "auto"`, the gain per bounce it was chosen for ([`bounce_gain`]).
    pub bounce_gain: Option<f64>,
    /// The ground's patches take part in the exchange (element material `ground_material`).
    pub ground: bool,
    /// Bark elements take part (materials `ExchangeMaterials::bark(s)` and `trunk(s)`, `None`
    /// kernels for black bark).
    pub bark: bool,
    /// Far field from octree aggregates (`None`: every pair within the cutoff, the oracle mode).
    pub far_field: Option<FarField>,
    /// `K` of eq. 4-8 (`render.extinction`): the canopy between an element and the ground
    /// attenuates the ground-plane term ([`crate::forest::canopy::CanopyField::ground_transmittances`]).
    pub extinction: f64,
    /// Per species, how `sigma = "auto"` measured its σ ([`visibility`]); empty for other σ.
    pub measured: Vec<KernelMeasurement>,
}

impl KernelSettings {
    /// Resolves `[indirect]` for `forest`: `sigma = "auto"` measures each species' σ from the
    /// canopy's visibility ([`visibility::measure`], through a BVH of the scene built here),
    /// `"mean-free-path"` takes [`auto_sigma`].
    pub fn resolve(scene: &Scene, forest: &Forest) -> Option<KernelSettings> {
        Self::resolve_with(scene, forest, None)
    }

    /// Whether [`Self::resolve`] will measure σ through a BVH of the scene: `sigma = "auto"` with
    /// an exchange to measure it for (a kernel, bounces, a cutoff, leaves).
    pub fn measures_sigma(scene: &Scene, forest: &Forest) -> bool {
        scene.indirect.sigma == Sigma::Auto && Self::may_exchange(&scene.indirect, forest)
    }

    /// `[indirect]` leaves the exchange possible: a kernel, bounces, a cutoff and leaves (the
    /// scene validates cutoff ≥ 0 and finite).
    fn may_exchange(ind: &Indirect, forest: &Forest) -> bool {
        ind.kernel != Kernel::None
            && ind.bounces != Bounces::Fixed(0)
            && !forest.leaves.is_empty()
            && ind.cutoff > 0.0
    }

    /// [`Self::resolve`] with the scene's BVH when the caller has one
    /// ([`crate::reference::geometry::SceneGeometry::build_quick`]; built here when `"auto"`
    /// needs it and `geometry` is `None`).
    pub fn resolve_with(
        scene: &Scene,
        forest: &Forest,
        geometry: Option<&crate::reference::geometry::SceneGeometry>,
    ) -> Option<KernelSettings> {
        let ind: &Indirect = &scene.indirect;
        if !Self::may_exchange(ind, forest) {
            return None;
        }
        let kind = match ind.kernel {
            Kernel::None => return None,
            Kernel::Gaussian => KernelKind::Gaussian,
            Kernel::Laplacian => KernelKind::Laplacian,
        };
        let leaf_size = forest.mean_leaf_size()?;
        let per_leaf = ind.mode == crate::scene::IndirectMode::PerLeaf;
        // Bark joins for the species whose bark reflects (docs/lighting.md "Ground and bark").
        let bark_reflects = |s: usize| {
            ind.bark
                && per_leaf
                && scene.species[s].bark_albedo.max_element() > 0.0
                && forest.instances_of(s).next().is_some()
                && forest.species[s].bark_vertex_count() > 0
        };
        let measured = match ind.sigma {
            Sigma::Auto => {
                let built;
                let geometry = match geometry {
                    Some(g) => g,
                    None => {
                        built =
                            crate::reference::geometry::SceneGeometry::build_quick(scene, forest);
                        &built
                    }
                };
                visibility::measure(forest, geometry, kind, ind.cutoff, |s| {
                    bark_reflects(s as usize)
                })
            }
            _ => Vec::new(),
        };
        let species: Vec<Option<SpeciesKernel>> = (0..forest.species.len())
            .map(|s| {
                let sigma = match ind.sigma {
                    Sigma::Fixed(v) => v,
                    Sigma::Auto => measured[s].sigma?,
                    Sigma::MeanFreePath => auto_sigma(forest, s as u32)?,
                };
                // A radius below a thousandth of the leaves' size reaches no neighbour: it behaves
                // as σ = 0 (no exchange at all, the ground-plane term included).
                let k = SpeciesKernel {
                    closure: match ind.sigma {
                        Sigma::Auto => measured[s].closure,
                        _ => PowerFit::IDENTITY,
                    },
                    ..SpeciesKernel::new(kind, sigma, ind)
                };
                crate::forest::kernel_reaches_a_neighbour(k.radius, leaf_size).then_some(k)
            })
            .collect();
        let species_count = species.len() as u32;
        let mut settings = KernelSettings {
            species,
            bounces: ind.bounces.fixed().unwrap_or(1),
            bounce_gain: None,
            ground: false,
            bark: false,
            far_field: ind.near.map(|near| FarField {
                near,
                opening: ind.opening,
                grouped: ind.grouped,
                min_aggregate: ind.min_aggregate,
            }),
            extinction: scene.render.extinction,
            measured,
        };
        if !settings.species.iter().any(Option::is_some) {
            return None;
        }
        settings.add_ground_kernel(scene, forest);
        if (0..species_count as usize).any(bark_reflects) {
            settings.add_bark_kernels(kind, ind, species_count, bark_reflects);
        }
        if !settings.ground && !settings.bark {
            settings.species.truncate(species_count as usize);
            // A lone leaf with nothing else in the exchange has nobody to exchange with.
            if forest.leaves.len() < 2 {
                return None;
            }
        }
        // `bounces = "auto"`: as many as the exchange's gain per bounce needs (the per-fragment
        // baseline does one).
        if ind.bounces == Bounces::Auto && per_leaf {
            settings.choose_bounces(scene, forest, kind, species_count);
        }
        Some(settings)
    }

    /// The ground's kernel (docs/lighting.md "Ground and bark"), in the slot after the species':
    /// when the ground reflects anything (or is asked to join black, for a budget) and the
    /// exchange is per leaf (the thesis's per-fragment baseline exchanges between leaves only).
    /// Its patches gather with the widest species kernel, they see whole crowns above them, or
    /// with their own σ.
    fn add_ground_kernel(&mut self, scene: &Scene, forest: &Forest) {
        let ind = &scene.indirect;
        let ground_reflects = forest
            .ground
            .as_ref()
            .is_some_and(|g| g.albedo.max_element() > 0.0 || ind.black_ground_joins);
        let widest = self
            .species
            .iter()
            .flatten()
            .copied()
            .max_by(|a, b| a.radius.total_cmp(&b.radius));
        let per_leaf = ind.mode == crate::scene::IndirectMode::PerLeaf;
        let ground = ground_reflects && ind.ground && per_leaf;
        // The ground gathers with its own σ (`indirect.ground_sigma`, docs/lighting.md "Ground and
        // bark"): by default twice the canopy's height. Between the crowns and the ground there
        // is open air, not the foliage the leaves' σ stands for, and each sender's view of the
        // ground through the canopy weights its term (`GroundSigma::Auto`).
        let canopy_height = forest.leaves.iter().map(|l| l.centre.y).fold(0.0, f64::max);
        let auto_ground_sigma = 2.0 * canopy_height;
        // (the ground's patches are not leaves: the leaves' closure is not theirs)
        let widest = widest.map(|w| SpeciesKernel {
            closure: PowerFit::IDENTITY,
            ..w
        });
        let ground_kernel = widest.map(|w| {
            let sigma = match ind.ground_sigma {
                GroundSigma::Widest => return w,
                GroundSigma::Auto if canopy_height > 0.0 => auto_ground_sigma,
                GroundSigma::Auto => return w,
                GroundSigma::Fixed(s) => s,
            };
            // Its near radius stays the canopy's: the near field guards the aggregates' geometry
            // (a node close to its size away), which the ground's wide kernel does not change.
            // Always a Gaussian: its flat top over the open air below the crowns (the canopy's
            // attenuation is the ground views' part), whatever kernel the foliage uses.
            SpeciesKernel {
                near_radius: w.near_radius,
                ..SpeciesKernel::new(KernelKind::Gaussian, sigma, ind)
            }
        });
        // Called with the species' kernels alone: the next slot is `Material::Ground`'s.
        self.species.push(if ground { ground_kernel } else { None });
        self.ground = ground;
    }

    /// The bark's kernels (docs/lighting.md "Bark elements"), for the species whose bark
    /// reflects: within the crown, its species' (it sees its neighbours through the foliage as a
    /// leaf does); the trunk below the crown, which sees the crown through open air, under
    /// `sigma = "auto"` its own measured σ (otherwise, or when its rays found no leaf, the
    /// species'). The slot of the ground stays (empty) so that materials keep their ids.
    fn add_bark_kernels(
        &mut self,
        kind: KernelKind,
        ind: &Indirect,
        species_count: u32,
        bark_reflects: impl Fn(usize) -> bool,
    ) {
        let ids = ExchangeMaterials {
            species: species_count,
        };
        let leaves: Vec<_> = self.species[..species_count as usize].to_vec();
        self.species.resize(ids.count() as usize, None);
        for (s, k) in leaves.iter().enumerate() {
            let s32 = s as u32;
            let own = self
                .measured
                .iter()
                .find(|m| m.class == ReceiverClass::Trunk && m.species == s32)
                .and_then(|m| {
                    m.sigma.map(|sigma| SpeciesKernel {
                        closure: m.closure,
                        ..SpeciesKernel::new(kind, sigma, ind)
                    })
                });
            let reflects = |k: Option<SpeciesKernel>| k.filter(|_| bark_reflects(s));
            self.species[ids.id(Material::Bark(s32)) as usize] = reflects(*k);
            self.species[ids.id(Material::Trunk(s32)) as usize] = reflects(k.and(own.or(*k)));
        }
        self.bark = true;
    }

    /// `bounces = "auto"`: as many bounces as the exchange's gain per bounce needs to leave at
    /// most [`MISSING_LIGHT`] of the multiple scattering out (`bounce_gain`, `bounces_needed`),
    /// the gain from each species' measured (or computed) gather and the ground's cover.
    fn choose_bounces(
        &mut self,
        scene: &Scene,
        forest: &Forest,
        kind: KernelKind,
        species_count: u32,
    ) {
        let ind = &scene.indirect;
        let gathers = match ind.sigma {
            Sigma::Auto => self.measured[..species_count as usize]
                .iter()
                .map(|m| m.sigma.map(|_| m.measured_form_factor))
                .collect(),
            _ => visibility::mean_gather(forest, kind, ind.cutoff, |s| {
                self.species[s as usize].map(|k| k.kernel_sigma)
            }),
        };
        let leaves: Vec<(f64, f64)> = gathers
            .iter()
            .zip(&forest.leaf_optics)
            .filter_map(|(h, o)| {
                Some((
                    (o.reflectance + o.transmittance).max_element() as f64,
                    (*h)?,
                ))
            })
            .collect();
        let ground = forest.ground.as_ref().filter(|_| self.ground).map(|g| {
            let cover = crate::forest::canopy::ground_cover(&forest.leaves, g.size);
            (g.albedo.max_element() as f64, cover)
        });
        let gain = bounce_gain(&leaves, ground);
        self.bounces = bounces_needed(gain);
        self.bounce_gain = Some(gain);
    }

    /// Whether the far field can aggregate anything: some near radius is shorter than its cutoff
    /// (otherwise the octree walk is the exact sum and no aggregate is ever read).
    pub fn aggregates(&self) -> bool {
        self.far_field.is_some()
            && self
                .species
                .iter()
                .flatten()
                .any(|k| k.near_radius < k.radius)
    }

    /// Which octree nodes may send as one (`None` when none can: [`Self::aggregates`]): at most
    /// `opening · largest radius` across, at least `indirect.min_aggregate` senders.
    pub fn aggregate_sizes(&self) -> Option<AggregateSizes> {
        let far = self.far_field?;
        self.aggregates().then(|| AggregateSizes {
            max_diagonal: far.opening * self.max_radius(),
            min_senders: far.min_aggregate,
        })
    }

    /// The largest neighbour radius (the grid's cell size).
    pub fn max_radius(&self) -> f64 {
        self.species
            .iter()
            .flatten()
            .map(|k| k.radius)
            .fold(0.0, f64::max)
    }
}

/// The share of the exchange's multiple scattering `indirect.bounces = "auto"` may leave out
/// (docs/lighting.md "Bounces").
pub const MISSING_LIGHT: f64 = 0.02;
/// The most bounces `"auto"` runs.
pub const MAX_AUTO_BOUNCES: u32 = 16;

/// The exchange's gain per bounce `g`, the factor by which each bounce's added light shrinks
/// (docs/lighting.md "Bounces"): the largest eigenvalue of the mean transfer between the leaves
/// and the ground, `[[g_l, a_g/2], [a_l C, 0]]`, `g_l = max_s a_s H_s` (a species' albedo
/// `a_s = max(ρ_r + ρ_t)` times its leaves' mean gathered form factor `H_s`), `a_l = max_s a_s`, `a_g`
/// the ground's albedo, `½` a leaf face's mean view of the plane below and `C` the canopy's cover
/// of the ground ([`crate::forest::canopy::ground_cover`]):
///
/// `g = (g_l + √(g_l² + 2 a_g a_l C)) / 2`
///
/// `leaves` holds `(a_s, H_s)` per species, `ground` `(a_g, C)` when the ground takes part.
pub fn bounce_gain(leaves: &[(f64, f64)], ground: Option<(f64, f64)>) -> f64 {
    let g_l = leaves.iter().map(|(a, h)| a * h).fold(0.0, f64::max);
    let a_l = leaves.iter().map(|(a, _)| *a).fold(0.0, f64::max);
    match ground {
        Some((a_g, cover)) => 0.5 * (g_l + (g_l * g_l + 2.0 * a_g * a_l * cover).sqrt()),
        None => g_l,
    }
}

/// The bounces `"auto"` runs for a gain `g` per bounce: after `N` bounces the light still missing
/// is `g^N` of the whole series' (`E₁ gᴺ/(1 − g)` of `E₁/(1 − g)`), so `N = ⌈ln ε / ln g⌉` with
/// `ε` = [`MISSING_LIGHT`], at least 1 and at most [`MAX_AUTO_BOUNCES`].
pub fn bounces_needed(gain: f64) -> u32 {
    if gain.is_nan() || gain <= MISSING_LIGHT {
        return 1;
    }
    if gain >= 1.0 {
        return MAX_AUTO_BOUNCES;
    }
    ((MISSING_LIGHT.ln() / gain.ln()).ceil() as u32).clamp(1, MAX_AUTO_BOUNCES)
}

/// What `bounces` bounces at a gain `g` per bounce leave out of the multiple scattering, `gᴺ`, when
/// that is more than [`MISSING_LIGHT`] (`"auto"`'s cap bound: the renderer warns).
pub fn light_left_out(gain: f64, bounces: u32) -> Option<f64> {
    let missing = gain.powi(bounces as i32);
    (missing > MISSING_LIGHT).then_some(missing)
}

/// What an exchange element, and a row of the materials table (`MaterialData`, the kernels of
/// [`KernelSettings::species`]), is made of (docs/lighting.md "Ground and bark", "Bark elements").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// The leaves of species `s` (its row also shades the species' bark surfaces when drawn).
    Leaf(u32),
    /// The ground's patches.
    Ground,
    /// Species `s`'s bark within its crown, as exchange elements.
    Bark(u32),
    /// Species `s`'s trunk below its crown: the bark's optics, a kernel of its own.
    Trunk(u32),
}

/// The material ids of a forest of `species` species: the one place that turns a [`Material`]
/// into the index its elements, the materials table and the kernels carry (and back). Leaves of
/// species `s` are `s`, the ground `species`, bark `species + 1 + s`, trunk `2 species + 1 + s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExchangeMaterials {
    pub species: u32,
}

impl ExchangeMaterials {
    /// The index of material `m`.
    pub const fn id(&self, m: Material) -> u32 {
        match m {
            Material::Leaf(s) => s,
            Material::Ground => self.species,
            Material::Bark(s) => self.species + 1 + s,
            Material::Trunk(s) => 2 * self.species + 1 + s,
        }
    }

    /// The material of index `id` (`None` past the last).
    pub const fn material(&self, id: u32) -> Option<Material> {
        let n = self.species;
        Some(match id {
            _ if id < n => Material::Leaf(id),
            _ if id == n => Material::Ground,
            _ if id < 2 * n + 1 => Material::Bark(id - n - 1),
            _ if id < 3 * n + 1 => Material::Trunk(id - 2 * n - 1),
            _ => return None,
        })
    }

    /// How many materials there are.
    pub const fn count(&self) -> u32 {
        3 * self.species + 1
    }

    /// Every material, in index order (the rows of the materials table).
    pub fn all(self) -> impl Iterator<Item = Material> {
        (0..self.count()).filter_map(move |id| self.material(id))
    }

    /// A bark vertex's material: the trunk below its crown, the bark within it (the `material`
    /// of [`crate::forest::Forest::bark_elements`]).
    pub const fn bark_vertex(&self, species: u32, trunk: bool) -> u32 {
        self.id(match trunk {
            true => Material::Trunk(species),
            false => Material::Bark(species),
        })
    }
}

/// `k(d)`: Gaussian `exp(−d²/(2σ²))` (eq. 4-20) or Laplacian `exp(−d/σ)` (Beer–Lambert free flight).
pub fn kernel_weight(kind: KernelKind, sigma: f64, d2: f64) -> f64 {
    match kind {
        KernelKind::Gaussian => (-d2 / (2.0 * sigma * sigma)).exp(),
        KernelKind::Laplacian => (-d2.sqrt() / sigma).exp(),
    }
}

/// A pair weight as the cached exchange stores it (docs/indirect.md "Cached pair weights";
/// `glsl/exchange.glsl` `pair_code`, which this mirrors bit for bit): bit 15 the receiving face is
/// the front, bit 14 the sending face is the front, bits 0–13 the weight `w ∈ [0, 2)` as a float
/// of 6 exponent bits (2⁻⁶³ … 2⁰) and 8 mantissa bits, rounded to nearest; 0 is exactly 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairCode(pub u16);

impl PairCode {
    /// The largest relative error of a coded weight in its range: half a step of 8 mantissa bits.
    pub const RELATIVE_ERROR: f64 = 1.0 / 512.0;

    pub fn new(w: f32, sender_front: bool, to_front: bool) -> PairCode {
        let bits = w.max(0.0).to_bits();
        let m = (bits.wrapping_add(1 << 14) >> 15) as i64 - (64 << 8);
        let m = m.clamp(0, 0x3FFF) as u16;
        PairCode(m | (sender_front as u16) << 14 | (to_front as u16) << 15)
    }

    /// The weight the code stands for.
    pub fn weight(self) -> f32 {
        let m = (self.0 & 0x3FFF) as u32;
        if m == 0 {
            0.0
        } else {
            f32::from_bits((m << 15) + (64 << 23))
        }
    }

    pub fn sender_front(self) -> bool {
        self.0 & 0x4000 != 0
    }

    pub fn to_front(self) -> bool {
        self.0 & 0x8000 != 0
    }

    /// `w` as the cache holds it (computed in `f32`, as the shader does).
    pub fn quantise(w: f64) -> f64 {
        PairCode::new(w as f32, false, false).weight() as f64
    }
}

/// The cached exchange's senders' exitance (`glsl/sender_exitance.comp`): each channel of both
/// faces as a half float over the largest of the six, so within this fraction of the largest.
pub const SENDER_EXITANCE_ERROR: f64 = 1.0 / 2048.0;

/// Which face of a two-sided element a direction leaves or reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Face {
    /// The side the normal points to.
    Front = 0,
    Back = 1,
}

/// One sender's contribution to a receiver: the receiving face of `l`, the emitting face of `i`
/// and the disk form factor `F_li` without the kernel (docs/lighting.md "Fix 1: the disk form factor"):
/// `A_i |cos θ_i||cos θ_l| / (π d² + A_i)`. `None` when `i` lies in the plane of `l` or of itself
/// (coincident leaves included: they exchange nothing, and nothing divides by zero).
pub fn form_factor(
    receiver: DVec3,
    receiver_normal: DVec3,
    sender: DVec3,
    sender_normal: DVec3,
    sender_area: f64,
) -> Option<(Face, Face, f64, f64)> {
    let r = sender - receiver;
    let d2 = r.length_squared();
    let dl = receiver_normal.dot(r);
    let di = -sender_normal.dot(r);
    if dl == 0.0 || di == 0.0 || d2 == 0.0 {
        return None;
    }
    let receiving = if dl > 0.0 { Face::Front } else { Face::Back };
    let emitting = if di > 0.0 { Face::Front } else { Face::Back };
    let f = sender_area * (dl * di).abs() / (d2 * (std::f64::consts::PI * d2 + sender_area));
    Some((receiving, emitting, f, d2))
}

/// [`form_factor`] between two exchange elements: `sender`'s toward `receiver`.
pub fn element_form_factor(
    receiver: &crate::forest::LeafElement,
    sender: &crate::forest::LeafElement,
) -> Option<(Face, Face, f64, f64)> {
    form_factor(
        receiver.centre,
        receiver.normal.as_dvec3(),
        sender.centre,
        sender.normal.as_dvec3(),
        sender.area as f64,
    )
}

/// The flux a leaf of area `area` absorbs (W per band) under irradiance `e` on its faces (front,
/// back): what it neither reflects nor transmits, `A (1 − ρ_r − ρ_t)(E_front + E_back)` — the
/// energy balance of eq. 4-7's two-sided Lambertian leaf.
pub fn leaf_absorbed(area: f64, reflectance: Vec3, transmittance: Vec3, e: [Vec3; 2]) -> Vec3 {
    (Vec3::ONE - reflectance - transmittance).max(Vec3::ZERO) * (e[0] + e[1]) * area as f32
}

/// Radiance leaving each face of a two-sided leaf given the irradiance on each face:
/// `B_front = (ρ_r E_front + ρ_t E_back)/π`, `B_back = (ρ_r E_back + ρ_t E_front)/π` (eq. 4-7).
pub fn leaf_exitance(reflectance: Vec3, transmittance: Vec3, e: [Vec3; 2]) -> [Vec3; 2] {
    let inv_pi = std::f32::consts::FRAC_1_PI;
    [
        (reflectance * e[0] + transmittance * e[1]) * inv_pi,
        (reflectance * e[1] + transmittance * e[0]) * inv_pi,
    ]
}

/// The exitance (radiance) `a/π · E_h` of an infinite ground beyond its square
/// (docs/lighting.md "The ground-plane term"): open ground of albedo `a` under the sun and the sky,
/// `E_h` their irradiance on an unshadowed horizontal plane ([`crate::sky::horizontal_irradiance`],
/// the sky through its band-2 SH `sky_sh9` as the direct pass lights the patches), so the
/// ground-plane term is continuous at the square's edge. No indirect light: no patch gathers
/// there. Zero for a square ground (nothing beyond it) and without a ground.
pub fn open_ground_exitance(scene: &Scene, sky_sh9: Option<&[Vec3; 9]>) -> Vec3 {
    match &scene.ground {
        Some(g) if g.extent == crate::scene::GroundExtent::Infinite => {
            let e = crate::sky::horizontal_irradiance(scene.sun.as_ref(), sky_sh9);
            g.albedo * e / std::f32::consts::PI
        }
        _ => Vec3::ZERO,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn material_ids_are_one_to_one_and_in_table_order() {
        for species in [0u32, 1, 3] {
            let ids = ExchangeMaterials { species };
            let all: Vec<Material> = ids.all().collect();
            assert_eq!(all.len() as u32, ids.count());
            for (k, m) in all.iter().enumerate() {
                assert_eq!(ids.id(*m), k as u32, "{m:?}");
                assert_eq!(ids.material(k as u32), Some(*m));
            }
            assert_eq!(ids.material(ids.count()), None);
            assert_eq!(all.iter().filter(|m| **m == Material::Ground).count(), 1);
            for s in 0..species {
                for m in [Material::Leaf(s), Material::Bark(s), Material::Trunk(s)] {
                    assert!(all.contains(&m), "{m:?}");
                }
            }
            assert_eq!(ids.bark_vertex(0, true), ids.id(Material::Trunk(0)));
        }
    }

    #[test]
    fn automatic_bounces_leave_out_at_most_the_missing_light() {
        // g^N ≤ ε < g^(N−1)
        for g in [0.05, 0.1, 0.2, 0.37, 0.53, 0.75] {
            let n = bounces_needed(g);
            assert!(g.powi(n as i32) <= MISSING_LIGHT, "g {g}: {n}");
            assert!(n == 1 || g.powi(n as i32 - 1) > MISSING_LIGHT, "g {g}: {n}");
        }
        assert_eq!(bounces_needed(0.2), 3);
        assert_eq!(bounces_needed(MISSING_LIGHT), 1);
        assert_eq!(bounces_needed(0.0), 1);
        assert_eq!(bounces_needed(f64::NAN), 1);
        // Beyond g ≈ 0.78 the cap binds.
        assert_eq!(bounces_needed(0.8), MAX_AUTO_BOUNCES);
        assert_eq!(bounces_needed(0.999), MAX_AUTO_BOUNCES);
        assert_eq!(bounces_needed(1.0), MAX_AUTO_BOUNCES);
        // Below the cap nothing is left out beyond the promise; at the cap it is, and said.
        assert_eq!(light_left_out(0.5, bounces_needed(0.5)), None);
        let missing = light_left_out(0.9, bounces_needed(0.9)).expect("the cap binds");
        assert!((missing - 0.9f64.powi(MAX_AUTO_BOUNCES as i32)).abs() < 1e-12);
    }

    #[test]
    fn the_gain_per_bounce_is_the_transfers_largest_eigenvalue() {
        let leaves = [(0.37, 0.5), (0.8, 0.1)];
        assert_eq!(bounce_gain(&leaves, None), 0.185);
        // Power iteration on [[g_l, a_g/2], [a_l C, 0]].
        let (g_l, a_l, a_g, c) = (0.185, 0.8, 0.6, 0.4);
        let mut v = [1.0f64, 1.0];
        let mut lambda = 0.0;
        for _ in 0..200 {
            let w = [g_l * v[0] + a_g / 2.0 * v[1], a_l * c * v[0]];
            lambda = w[0].hypot(w[1]) / v[0].hypot(v[1]);
            v = w;
        }
        let g = bounce_gain(&leaves, Some((a_g, c)));
        assert!((g - lambda).abs() < 1e-9, "{g} against {lambda}");
        assert_eq!(bounce_gain(&leaves, Some((0.0, 1.0))), 0.185);
    }
    use crate::forest::LeafElement;

    #[test]
    fn pair_codes_keep_the_faces_and_the_weight_to_half_a_step() {
        for (sf, tf) in [(false, false), (true, false), (false, true), (true, true)] {
            let c = PairCode::new(0.3, sf, tf);
            assert_eq!((c.sender_front(), c.to_front()), (sf, tf));
        }
        assert_eq!(PairCode::new(0.0, true, true).weight(), 0.0);
        assert_eq!(PairCode::new(-1.0, false, false).weight(), 0.0);
        assert_eq!(PairCode::new(1.0, false, false).weight(), 1.0);
        assert_eq!(PairCode::new(0.25, false, false).weight(), 0.25);
        // Below the range: 0; at its top: the largest code.
        assert_eq!(PairCode::new(1e-20, false, false).weight(), 0.0);
        assert!(PairCode::new(5.0, false, false).weight() < 2.0);
        let mut worst = 0.0f64;
        let mut bias = 0.0f64;
        let n = 100_000;
        for k in 0..n {
            // log-uniform over 2^-40 … 1
            let w = (2.0f64).powf(-40.0 * (k as f64 + 0.5) / n as f64);
            let q = PairCode::quantise(w);
            let rel = (q - w) / w;
            worst = worst.max(rel.abs());
            bias += rel;
        }
        assert!(
            worst <= PairCode::RELATIVE_ERROR * 1.0001,
            "worst {worst:e}"
        );
        assert!(
            worst > PairCode::RELATIVE_ERROR * 0.9,
            "the step is what it claims: {worst:e}"
        );
        // Rounding to nearest: no systematic error (the mean of a log-uniform set, a few 1e-6).
        assert!((bias / n as f64).abs() < 2e-5, "bias {:e}", bias / n as f64);
    }

    #[test]
    fn disk_form_factor_matches_the_thesis_far_away_and_stays_bounded_at_contact() {
        let a = 0.01;
        let n = DVec3::Y;
        // Facing leaves 10 m apart: F ≈ A/(π d²) (the thesis's A cos cos / d², over π).
        let (rf, ef, f, _) =
            form_factor(DVec3::ZERO, n, DVec3::new(0.0, 10.0, 0.0), -n, a).unwrap();
        assert_eq!((rf, ef), (Face::Front, Face::Front));
        let thesis = a / (std::f64::consts::PI * 100.0);
        // They differ by the relative amount A/(π d² + A) (3e-5 here), vanishing as d² ≫ A.
        let rel = (thesis - f) / thesis;
        assert!(
            (rel - a / (std::f64::consts::PI * 100.0 + a)).abs() < 1e-12 && rel < 1e-4,
            "{rel}"
        );
        // Touching (d → 0): at most the full hemisphere.
        let (_, _, f0, _) = form_factor(DVec3::ZERO, n, DVec3::new(0.0, 1e-9, 0.0), -n, a).unwrap();
        assert!(f0 <= 1.0 && f0 > 0.99, "{f0}");
        // Coincident: nothing, no NaN.
        assert!(form_factor(DVec3::ZERO, n, DVec3::ZERO, n, a).is_none());
    }

    #[test]
    fn faces_follow_the_normals() {
        let n = DVec3::Y;
        // Sender below the receiver, its normal pointing up (toward the receiver): back of l, front of i.
        let (rf, ef, _, _) =
            form_factor(DVec3::ZERO, n, DVec3::new(0.0, -1.0, 0.0), n, 0.01).unwrap();
        assert_eq!((rf, ef), (Face::Back, Face::Front));
    }

    #[test]
    fn kernels_are_one_at_zero_and_decay() {
        for k in [KernelKind::Gaussian, KernelKind::Laplacian] {
            assert_eq!(kernel_weight(k, 1.0, 0.0), 1.0);
            assert!(kernel_weight(k, 1.0, 4.0) < kernel_weight(k, 1.0, 1.0));
        }
        assert!((kernel_weight(KernelKind::Gaussian, 2.0, 4.0) - (-0.5f64).exp()).abs() < 1e-15);
        assert!((kernel_weight(KernelKind::Laplacian, 2.0, 4.0) - (-1.0f64).exp()).abs() < 1e-15);
    }

    #[test]
    fn mean_free_path_of_a_uniform_ball() {
        // Leaves filling a ball of radius 2 with density u_L: ℓ = 1/(0.5 u_L).
        use crate::random::Draw;
        use rand::SeedableRng;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let mut leaves = Vec::new();
        while leaves.len() < 20000 {
            let p = DVec3::new(
                rng.uniform(-2.0..2.0),
                rng.uniform(-2.0..2.0),
                rng.uniform(-2.0..2.0),
            );
            if p.length() < 2.0 {
                leaves.push(LeafElement {
                    centre: p,
                    normal: Vec3::Y,
                    area: 0.01,
                    species: 0,
                    instance: 0,
                });
            }
        }
        let refs: Vec<_> = leaves.iter().collect();
        let u_l = 200.0 / (4.0 / 3.0 * std::f64::consts::PI * 8.0);
        let l = crown_mean_free_path(&refs).unwrap();
        let expect = 1.0 / (0.5 * u_l);
        assert!((l - expect).abs() < 0.03 * expect, "{l} vs {expect}");
    }
}
