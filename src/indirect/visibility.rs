//! The kernel measured from the canopy's own geometry: `indirect.sigma = "auto"`
//! (docs/lighting.md "Choosing σ").
//!
//! The exchange gathers `Σ_i F_li k(d_li)` of form factor on each face of a leaf, where the truth
//! is the form factor of the leaves that face really sees, `Σ_i F_li V_li` — the fraction of its
//! cosine-weighted hemisphere that meets a leaf. `sigma = "auto"` chooses each species' σ so that
//! the two agree on average over the species' leaves:
//!
//! `Σ_l Σ_face min(1, Σ_{i : d_li < cutoff·σ} F_li k_σ(d_li)) = Σ_l Σ_face H_l,face`,
//!
//! the left side the exchange's own gather ([`super::form_factor`], its cutoff and energy bound:
//! docs/lighting.md "Fix 1", "Fix 2"), `H` the hemisphere fraction measured by tracing
//! cosine-distributed rays from random points of the leaf through the path tracer's BVH (every
//! leaf alpha-tested and every bark triangle, as the rasteriser draws them). The receivers are a
//! random sample of the species' leaves. The left side grows with σ, so the equation has one root,
//! found by bisection. What it matches is the light the leaves gather when their neighbours are
//! equally bright — the mean of the exchange, not the shape of a curve — and it takes in
//! whatever the kernel stands in for: the occlusion between leaves (clumping, bark, the crown's
//! shape) and the disk form factor's own error between near leaves, which a kernel fitted to the
//! visibility `P(V | d)` alone would leave (docs/lighting.md "Choosing σ" has the figures).
//! Reported beside σ: where the gathered form factor comes from, by distance, measured (the rays'
//! first leaf hits) and as the exchange gathers it at that σ.
//!
//! The same faces then give the closure ([`KernelMeasurement::closure`], docs/lighting.md "Fix 2:
//! the energy bound"): each face's measured `H` against the `G = Σ F k` the exchange gathers there
//! at the solved σ, fitted as `H ≈ min(1, a G^b)` ([`PowerFit::fit`], the mean kept). The kernel
//! depends on distance alone, so it gathers too little on the faces that look out of a crown and
//! too much on those that look into it; the closure gives each face the share of its hemisphere
//! that faces of its `G` are measured to see closed.
//!
//! The trunks below the crowns receive with a kernel of their own, measured the same way from
//! trunk receivers (bark vertices below their tree's lowest leaf, drawn by area, their one outer
//! face): a trunk sees the crown above it from metres away through open air, where a leaf sees
//! its neighbours through foliage, so the leaves' σ is too short for it (docs/lighting.md "Bark
//! elements").

use super::{form_factor, kernel_weight, ExchangeMaterials, KernelKind, Material};
use crate::fit::PowerFit;
use crate::forest::{Forest, LeafElement};
use crate::random::{running_sums, Draw};
use crate::reference::cosine_sample;
use crate::reference::geometry::{SceneGeometry, NO_PRIM};
use glam::DVec3;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// Receiving leaves sampled over the whole forest, shared among the species by their leaf counts,
/// each species getting at least [`MIN_RECEIVERS`] (so the cost grows with the species, not with
/// their leaves beyond the one sweep over the senders each receiver makes).
pub const RECEIVERS: usize = 512;
pub const MIN_RECEIVERS: usize = 128;
/// Leaf receivers per species of [`mean_gather`] (the gain per bounce needs no more: its spread
/// over them is a few per cent).
pub const GAIN_RECEIVERS: usize = 64;
/// Trunk receivers sampled per species whose bark takes part (vertices drawn by area).
pub const TRUNK_RECEIVERS: usize = 128;
/// Rays traced per face of each leaf receiver.
pub const RAYS_PER_FACE: usize = 16;
/// Rays traced from each trunk receiver's one face.
pub const TRUNK_RAYS: usize = 32;
/// The form-factor histograms bin `d²` by its `f32` bits: the exponent and the top
/// [`MANTISSA_BITS`] of the mantissa, eight bins per octave of `d²` (each ≈ 4.4 % wide in `d`), from
/// [`SMALLEST_D2`] up (nearer pairs fall in the first bin) over [`DISTANCE_BINS`] bins (up to ≈ 10 km).
const MANTISSA_BITS: u32 = 3;
const SMALLEST_D2: f32 = 1e-6;
const DISTANCE_BINS: usize = 8 * 48;
/// Bins of the reported distance profile (log-spaced between the smallest leaf and the forest's
/// extent).
pub const PROFILE_BINS: usize = 16;
/// The closure's exponents tried (hundredths: 0.1 … 2).
const CLOSURE_EXPONENTS: std::ops::RangeInclusive<u32> = 10..=200;
/// The sampling's fixed seed: one forest always measures the same σ.
const SEED: u64 = 0x0005_1C4A_2019;

/// One distance bin of the reported profile: per receiving face, the form factor of the leaves
/// hit in `[d_min, d_max)` (measured) and the exchange's `Σ F k` from there at the solved σ.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ProfileBin {
    pub d_min: f64,
    pub d_max: f64,
    pub measured: f64,
    pub kernel: f64,
}

/// Which elements receive with a measured kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ReceiverClass {
    Leaves,
    /// The bark below a tree's lowest leaf ([`Forest::bark_elements`]).
    Trunk,
}

/// One species' measurement, for its leaves or its trunks.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct KernelMeasurement {
    pub species: u32,
    pub class: ReceiverClass,
    /// The σ at which the exchange gathers what the leaves see; `None` when the species has no
    /// leaves or they see none.
    pub sigma: Option<f64>,
    /// σ reached the forest's extent before the exchange gathered as much as the leaves see.
    pub capped: bool,
    /// Mean over the sampled faces of the measured hemisphere fraction `H` (the right side).
    /// A leaf has two faces, a trunk vertex one.
    pub measured_form_factor: f64,
    /// Mean over the same faces of `Σ_i F_li` with no kernel (what the disk form factors give
    /// with nothing in between).
    pub unoccluded_form_factor: f64,
    pub receivers: usize,
    pub rays: usize,
    pub profile: Vec<ProfileBin>,
    /// The closure fitted at σ (docs/lighting.md "Fix 2: the energy bound"): the measured `H` of
    /// each sampled face against the exchange's `G = Σ F k` there, `H ≈ min(1, a G^b)`
    /// ([`PowerFit::IDENTITY`], the bound alone, without σ).
    pub closure: PowerFit,
    /// Root-mean-square over the sampled faces of `min(1, G) − H` (the bound alone) and of
    /// `closure(G) − H`.
    pub bound_rms: f64,
    pub closure_rms: f64,
}

/// Measures every species' σ (see the module's documentation): the leaves' of each species, in
/// species order, then the trunks' of each species for which `bark(s)` holds (the species whose
/// bark takes part in the exchange). `geometry` is the scene's BVH ([`SceneGeometry::build`]),
/// `cutoff` the exchange's `indirect.cutoff`.
pub fn measure(
    forest: &Forest,
    geometry: &SceneGeometry,
    kind: KernelKind,
    cutoff: f64,
    bark: impl Fn(u32) -> bool,
) -> Vec<KernelMeasurement> {
    let ctx = Context::new(forest, Some(geometry), kind, cutoff);
    let species = 0..forest.species.len() as u32;
    let leaves = species.clone().map(|s| ctx.leaves(s));
    let trunks = species.filter(|&s| bark(s)).map(|s| ctx.trunks(s));
    leaves.chain(trunks).collect()
}

/// Per species, the mean over [`GAIN_RECEIVERS`] of its leaves' faces (drawn as [`measure`] draws them) of
/// the exchange's gather `min(1, Σ_i F_li k(d_li))` at `sigma(s)` — the left side of the
/// measurement alone, no rays — or `None` for a species without leaves or σ. What
/// `indirect::bounces_needed` reads when σ was not measured.
pub fn mean_gather(
    forest: &Forest,
    kind: KernelKind,
    cutoff: f64,
    sigma: impl Fn(u32) -> Option<f64>,
) -> Vec<Option<f64>> {
    let ctx = Context::new(forest, None, kind, cutoff);
    (0..forest.species.len() as u32)
        .map(|s| {
            let sigma = sigma(s)?;
            let receivers = ctx.leaf_receivers(s, |_| GAIN_RECEIVERS, 0)?;
            let faces = 2.0 * receivers.len() as f64;
            Some(ctx.gathered(&receivers, sigma) / faces)
        })
        .collect()
}

struct Context<'a> {
    forest: &'a Forest,
    /// The rays' scene (`None`: receivers with no rays).
    geometry: Option<&'a SceneGeometry>,
    kind: KernelKind,
    cutoff: f64,
    /// The smallest leaf's size and the leaves' extent (m).
    range: (f64, f64),
}

/// What one receiver contributes, per face (two for a leaf, one for a trunk): the disk form factors
/// of every sender binned over distance, and the distances of its rays' leaf hits.
struct Receiver {
    histogram: Vec<Vec<f64>>,
    hits: Vec<Vec<f64>>,
}

/// Histogram bin of a squared distance (see [`MANTISSA_BITS`]).
fn bin_of(d2: f32) -> usize {
    let shift = 23 - MANTISSA_BITS;
    ((d2.to_bits() >> shift).saturating_sub(SMALLEST_D2.to_bits() >> shift) as usize)
        .min(DISTANCE_BINS - 1)
}

/// The middle of a bin (half a mantissa step above its lower edge), as a distance.
fn bin_centre(b: usize) -> f64 {
    let shift = 23 - MANTISSA_BITS;
    let bits = ((b as u32 + (SMALLEST_D2.to_bits() >> shift)) << shift) | (1 << (shift - 1));
    (f32::from_bits(bits) as f64).sqrt()
}

impl<'a> Context<'a> {
    fn new(
        forest: &'a Forest,
        geometry: Option<&'a SceneGeometry>,
        kind: KernelKind,
        cutoff: f64,
    ) -> Context<'a> {
        let (lo, hi) = forest.leaves.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), l| (lo.min(l.centre), hi.max(l.centre)),
        );
        let smallest_leaf = forest
            .leaves
            .iter()
            .map(|l| (l.area as f64).sqrt())
            .fold(f64::INFINITY, f64::min);
        Context {
            forest,
            geometry,
            kind,
            cutoff,
            range: (smallest_leaf, (hi - lo).length()),
        }
    }

    /// The species' leaves: receivers drawn uniformly among them (their share of
    /// [`RECEIVERS`], at least [`MIN_RECEIVERS`]), both faces.
    fn leaves(&self, species: u32) -> KernelMeasurement {
        let all = self.forest.leaves.len() as f64;
        let share = |own: usize| {
            ((RECEIVERS as f64 * own as f64 / all).round() as usize).max(MIN_RECEIVERS)
        };
        match self.leaf_receivers(species, share, RAYS_PER_FACE) {
            Some(receivers) => self.solve(species, ReceiverClass::Leaves, receivers, RAYS_PER_FACE),
            None => KernelMeasurement::none(species, ReceiverClass::Leaves),
        }
    }

    /// `count(n)` of the species' `n` leaves drawn as receivers, with `rays` rays per face
    /// (`None` without leaves).
    fn leaf_receivers(
        &self,
        species: u32,
        count: impl Fn(usize) -> usize,
        rays: usize,
    ) -> Option<Vec<Receiver>> {
        let leaves = &self.forest.leaves;
        let own: Vec<usize> = (0..leaves.len())
            .filter(|&i| leaves[i].species == species)
            .collect();
        if own.is_empty() || leaves.len() < 2 || !self.has_range() {
            return None;
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(SEED ^ species as u64);
        let picks: Vec<(usize, u64)> = (0..count(own.len()))
            .map(|_| {
                let k = ((rng.unit_f64() * own.len() as f64) as usize).min(own.len() - 1);
                (own[k], rng.next_u64())
            })
            .collect();
        Some(
            picks
                .par_iter()
                .map(|&(li, seed)| self.receiver(&leaves[li], Some(li), &[1.0, -1.0], rays, seed))
                .collect(),
        )
    }

    /// The species' trunks: bark vertices below their tree's crown, drawn by their area, their
    /// outer face.
    fn trunks(&self, species: u32) -> KernelMeasurement {
        let ids = ExchangeMaterials {
            species: self.forest.species.len() as u32,
        };
        let trunk: Vec<LeafElement> = self
            .forest
            .bark_elements(|s| s == species, |s, trunk| ids.bark_vertex(s, trunk))
            .elements
            .into_iter()
            .filter(|e| e.species == ids.id(Material::Trunk(species)))
            .collect();
        let total: f64 = trunk.iter().map(|e| e.area as f64).sum();
        if trunk.is_empty() || self.forest.leaves.is_empty() || !self.has_range() || total <= 0.0 {
            return KernelMeasurement::none(species, ReceiverClass::Trunk);
        }
        let running = running_sums(trunk.iter().map(|e| e.area as f64));
        let mut rng = rand_pcg::Pcg64::seed_from_u64(SEED ^ (species as u64) << 32);
        let picks: Vec<(usize, u64)> = (0..TRUNK_RECEIVERS)
            .map(|_| (rng.by_weight(&running), rng.next_u64()))
            .collect();
        let receivers: Vec<Receiver> = picks
            .par_iter()
            .map(|&(k, seed)| self.receiver(&trunk[k], None, &[1.0], TRUNK_RAYS, seed))
            .collect();
        self.solve(species, ReceiverClass::Trunk, receivers, TRUNK_RAYS)
    }

    /// `σ`'s kernel weight at each histogram bin's centre (0 beyond the cutoff).
    fn weights(&self, sigma: f64) -> Vec<f64> {
        (0..DISTANCE_BINS)
            .map(|b| {
                let d = bin_centre(b);
                match d < self.cutoff * sigma {
                    true => kernel_weight(self.kind, sigma, d * d),
                    false => 0.0,
                }
            })
            .collect()
    }

    /// The exchange's gather at σ, summed over the receivers' faces (cutoff and energy bound).
    fn gathered(&self, receivers: &[Receiver], sigma: f64) -> f64 {
        let k = self.weights(sigma);
        receivers
            .iter()
            .flat_map(|r| &r.histogram)
            .map(|h| h.iter().zip(&k).map(|(f, k)| f * k).sum::<f64>().min(1.0))
            .sum()
    }

    fn has_range(&self) -> bool {
        let (d_min, d_max) = self.range;
        d_max > d_min && d_min > 0.0
    }

    /// σ from the receivers' histograms and hits: the root of the gather's equation, and the
    /// report beside it.
    fn solve(
        &self,
        species: u32,
        class: ReceiverClass,
        receivers: Vec<Receiver>,
        rays_per_face: usize,
    ) -> KernelMeasurement {
        let (d_min, d_max) = self.range;
        let faces: f64 = receivers.iter().map(|r| r.hits.len() as f64).sum();
        let measured: f64 = receivers
            .iter()
            .flat_map(|r| &r.hits)
            .map(|h| h.len() as f64 / rays_per_face as f64)
            .sum();
        let gathered = |sigma: f64| self.gathered(&receivers, sigma);
        let (mut lo, mut hi) = (d_min * 1e-3, d_max);
        let capped = measured > 0.0 && gathered(hi) <= measured;
        let sigma = if measured <= 0.0 {
            None
        } else if capped {
            Some(hi)
        } else {
            // Bisection in log σ: 40 halvings take the bracket (nine decades) to 2·10⁻¹¹.
            for _ in 0..40 {
                let mid = (lo * hi).sqrt();
                if gathered(mid) < measured {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            Some((lo * hi).sqrt())
        };
        // The profile: the measured hits and the kernel's gather (before the bound) per bin.
        let (p_lo, p_hi) = (d_min.ln(), d_max.max(d_min * 1.01).ln());
        let edge = |b: usize| (p_lo + b as f64 / PROFILE_BINS as f64 * (p_hi - p_lo)).exp();
        let profile_bin = |d: f64| {
            let t = (d.max(d_min).ln() - p_lo) / (p_hi - p_lo);
            ((t * PROFILE_BINS as f64) as usize).min(PROFILE_BINS - 1)
        };
        let mut profile: Vec<ProfileBin> = (0..PROFILE_BINS)
            .map(|b| ProfileBin {
                d_min: edge(b),
                d_max: edge(b + 1),
                measured: 0.0,
                kernel: 0.0,
            })
            .collect();
        for d in receivers.iter().flat_map(|r| r.hits.iter().flatten()) {
            profile[profile_bin(*d)].measured += 1.0 / (rays_per_face as f64 * faces);
        }
        if let Some(sigma) = sigma {
            let k = self.weights(sigma);
            for h in receivers.iter().flat_map(|r| &r.histogram) {
                for (b, (f, k)) in h.iter().zip(&k).enumerate() {
                    profile[profile_bin(bin_centre(b))].kernel += f * k / faces;
                }
            }
        }
        // The closure: each face's `G` at σ against its `H`.
        let pairs: Vec<(f64, f64)> = match sigma {
            Some(sigma) => {
                let k = self.weights(sigma);
                receivers
                    .iter()
                    .flat_map(|r| r.histogram.iter().zip(&r.hits))
                    .map(|(h, hits)| {
                        let g = h.iter().zip(&k).map(|(f, k)| f * k).sum::<f64>();
                        (g, hits.len() as f64 / rays_per_face as f64)
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        let closure = PowerFit::fit(&pairs, CLOSURE_EXPONENTS).unwrap_or(PowerFit::IDENTITY);
        KernelMeasurement {
            species,
            class,
            sigma,
            capped,
            closure,
            bound_rms: PowerFit::IDENTITY.rms(&pairs),
            closure_rms: closure.rms(&pairs),
            measured_form_factor: measured / faces,
            unoccluded_form_factor: receivers
                .iter()
                .flat_map(|r| &r.histogram)
                .map(|h| h.iter().sum::<f64>())
                .sum::<f64>()
                / faces,
            receivers: receivers.len(),
            rays: faces as usize * rays_per_face,
            profile,
        }
    }

    /// One receiver: `e`'s faces along `sides` × its normal (a leaf both, a trunk its outer one);
    /// `own` is its index among the leaves, which it does not gather from.
    fn receiver(
        &self,
        e: &LeafElement,
        own: Option<usize>,
        sides: &[f64],
        rays_per_face: usize,
        seed: u64,
    ) -> Receiver {
        let n = e.normal.as_dvec3();
        let mut histogram = vec![vec![0.0; DISTANCE_BINS]; sides.len()];
        for (ii, i) in self.forest.leaves.iter().enumerate() {
            if Some(ii) == own {
                continue;
            }
            if let Some((face, _, f, d2)) =
                form_factor(e.centre, n, i.centre, i.normal.as_dvec3(), i.area as f64)
            {
                if let Some(h) = histogram.get_mut(face as usize) {
                    h[bin_of(d2 as f32)] += f;
                }
            }
        }
        let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
        let size = (e.area as f64).sqrt();
        let Some(geometry) = self.geometry else {
            let hits = vec![Vec::new(); sides.len()];
            return Receiver { histogram, hits };
        };
        let hits = sides
            .iter()
            .map(|side| {
                let normal = side * n;
                (0..rays_per_face)
                    .filter_map(|_| {
                        // Off the surface by a thousandth of the element's size: a trunk vertex
                        // lies on its own triangles.
                        let origin =
                            e.point_on_disc(n, &mut rng) + normal * (1e-3 * size) - geometry.origin;
                        let (u1, u2) = (rng.unit_f64() as f32, rng.unit_f64() as f32);
                        let dir = cosine_sample(normal.as_vec3(), u1, u2);
                        let tmin = 1e-4 * size as f32;
                        let hit = geometry.intersect(origin.as_vec3(), dir, tmin, NO_PRIM)?;
                        geometry
                            .leaf_species(&hit)
                            .map(|_| (hit.position - origin.as_vec3()).length() as f64)
                    })
                    .collect()
            })
            .collect();
        Receiver { histogram, hits }
    }
}

impl KernelMeasurement {
    /// Nothing to measure: no receivers, or no leaves to see.
    fn none(species: u32, class: ReceiverClass) -> KernelMeasurement {
        KernelMeasurement {
            species,
            class,
            sigma: None,
            capped: false,
            measured_form_factor: 0.0,
            unoccluded_form_factor: 0.0,
            receivers: 0,
            rays: 0,
            profile: Vec::new(),
            closure: PowerFit::IDENTITY,
            bound_rms: 0.0,
            closure_rms: 0.0,
        }
    }
}
