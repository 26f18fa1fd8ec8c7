//! The exchange's elements (docs/lighting.md "Ground and bark"): the leaves, then the ground's patches,
//! then the bark's vertices, with their optical properties per material
//! ([`ExchangeMaterials`]). The renderer uploads exactly this list; the oracle and the tests
//! rebuild it from here.

use super::{ExchangeMaterials, KernelSettings};
use crate::forest::canopy::{CanopyField, GROUND_DIRECTIONS};
use crate::forest::{BarkElements, Forest, GroundPatches, LeafElement};
use crate::scene::Scene;
use glam::Vec3;
use rayon::prelude::*;
use std::borrow::Cow;

/// Optical properties of one material of the exchange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeafOptics {
    pub reflectance: Vec3,
    pub transmittance: Vec3,
    /// Ground and bark: the inner (back) face neither receives nor sends.
    pub one_sided: bool,
}

impl LeafOptics {
    pub fn two_sided(reflectance: Vec3, transmittance: Vec3) -> LeafOptics {
        LeafOptics {
            reflectance,
            transmittance,
            one_sided: false,
        }
    }

    pub fn one_sided(albedo: Vec3) -> LeafOptics {
        LeafOptics {
            reflectance: albedo,
            transmittance: Vec3::ZERO,
            one_sided: true,
        }
    }

    /// Per material index of `settings` (leaves, ground slot, bark and trunk per species); the
    /// leaves' are the forest's resolved optics ([`Forest::leaf_optics`]).
    pub fn of_exchange(
        scene: &Scene,
        forest: &Forest,
        settings: &KernelSettings,
    ) -> Vec<LeafOptics> {
        let mut o: Vec<LeafOptics> = forest
            .leaf_optics
            .iter()
            .map(|s| LeafOptics::two_sided(s.reflectance, s.transmittance))
            .collect();
        let ground = scene.ground.as_ref().map_or(Vec3::ZERO, |g| g.albedo);
        o.push(LeafOptics::one_sided(ground));
        // The bark within the crowns, then the trunks below them: the same optics.
        for _ in 0..2 {
            o.extend(
                scene
                    .species
                    .iter()
                    .map(|s| LeafOptics::one_sided(s.bark_albedo)),
            );
        }
        o.truncate(settings.species.len().max(scene.species.len()));
        o
    }
}

/// The elements of one exchange, in the order the GPU holds them.
#[derive(Debug, Clone)]
pub struct ExchangeElements<'a> {
    pub elements: Cow<'a, [LeafElement]>,
    /// The ground's patch grid and the element of patch (0, 0), when the ground takes part.
    pub ground: Option<(GroundPatches, u32)>,
    /// Elements `bark_first..` are bark vertices.
    pub bark_first: u32,
    /// Per forest instance: the element of its first bark vertex.
    pub bark_instances: Vec<Option<u32>>,
    /// Per element, with the ground in the exchange: how much of the ground each direction of the
    /// ground-plane quadrature sees through the canopy ([`CanopyField::ground_transmittances`];
    /// clear for the ground's own patches, which do not take the term). Empty without the ground.
    pub ground_views: Vec<GroundView>,
}

/// The transmittances of [`CanopyField::ground_transmittances`], 8 bits each, four per word (the
/// GPU's `uvec4`, `glsl/exchange.glsl` `gather_ground_plane`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GroundView(pub [u32; 4]);

impl GroundView {
    /// Every direction clear.
    pub const CLEAR: GroundView = GroundView([u32::MAX; 4]);

    pub fn new(t: &[f64; GROUND_DIRECTIONS]) -> GroundView {
        let mut w = [0u32; 4];
        for (k, t) in t.iter().enumerate() {
            w[k / 4] |= ((t.clamp(0.0, 1.0) * 255.0).round() as u32) << (8 * (k % 4));
        }
        GroundView(w)
    }

    /// Transmittance along direction `k`.
    pub fn transmittance(&self, k: usize) -> f64 {
        ((self.0[k / 4] >> (8 * (k % 4))) & 0xFF) as f64 / 255.0
    }

    /// The element's cosine-weighted visibility of the ground below: the transmittances' mean
    /// weighted by each direction's cosine to −Y (the directions are uniform in solid angle), as
    /// f32, the value the GPU reads.
    pub fn mean(&self) -> f32 {
        let d = crate::forest::canopy::ground_directions();
        let (sum, weights) = (0..GROUND_DIRECTIONS).fold((0.0, 0.0), |(s, w), k| {
            (s - d[k].y * self.transmittance(k), w - d[k].y)
        });
        (sum / weights) as f32
    }
}

impl<'a> ExchangeElements<'a> {
    /// Leaves, ground patches (with `settings.ground`), bark vertices of the species whose bark
    /// has a kernel (with `settings.bark`). Without ground and bark the leaf cloud is borrowed as
    /// it is (no copy of a million leaves).
    pub fn new(forest: &'a Forest, settings: &KernelSettings) -> ExchangeElements<'a> {
        let mut x = Self::without_ground_views(forest, settings);
        x.ground_views = match (&x.ground, forest.tree_bounds()) {
            (Some(_), Some(bounds)) => {
                let canopy = CanopyField::build(&forest.leaves, bounds, settings.extinction, false);
                let first_patch = forest.leaves.len();
                let bark_first = x.bark_first as usize;
                x.elements
                    .par_iter()
                    .enumerate()
                    .map(|(i, e)| {
                        // The field holds the leaves' area: a leaf is not in its own way, bark is
                        // not in the field.
                        let own_area = if i < first_patch { e.area as f64 } else { 0.0 };
                        if (first_patch..bark_first).contains(&i) {
                            GroundView::CLEAR
                        } else {
                            GroundView::new(&canopy.ground_transmittances(
                                e.centre,
                                own_area,
                                settings.extinction,
                            ))
                        }
                    })
                    .collect()
            }
            (Some(_), None) => vec![GroundView::CLEAR; x.elements.len()],
            (None, _) => Vec::new(),
        };
        x
    }

    /// [`Self::new`]'s elements, ground patch grid and bark ranges, without the ground views
    /// (`ground_views` empty): what the exchange's budget sums over.
    pub fn without_ground_views(
        forest: &'a Forest,
        settings: &KernelSettings,
    ) -> ExchangeElements<'a> {
        let ids = ExchangeMaterials {
            species: forest.species.len() as u32,
        };
        let (ground, patches) = match (&forest.ground, settings.ground) {
            (Some(g), true) => {
                let (grid, elements) = g.patches(ids.ground());
                (Some((grid, forest.leaves.len() as u32)), elements)
            }
            _ => (None, Vec::new()),
        };
        let bark = if settings.bark {
            forest.bark_elements(
                |s| {
                    settings
                        .species
                        .get(ids.bark(s) as usize)
                        .is_some_and(Option::is_some)
                },
                |s, trunk| ids.bark_vertex(s, trunk),
            )
        } else {
            BarkElements::default()
        };
        let bark_first = (forest.leaves.len() + patches.len()) as u32;
        let elements = if patches.is_empty() && bark.elements.is_empty() {
            Cow::Borrowed(&forest.leaves[..])
        } else {
            Cow::Owned(
                forest
                    .leaves
                    .iter()
                    .cloned()
                    .chain(patches)
                    .chain(bark.elements)
                    .collect(),
            )
        };
        ExchangeElements {
            elements,
            ground,
            ground_views: Vec::new(),
            bark_first,
            bark_instances: bark
                .first
                .iter()
                .map(|f| f.map(|e| bark_first + e))
                .collect(),
        }
    }
}
