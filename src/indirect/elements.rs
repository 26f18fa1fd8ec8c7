//! The exchange's elements (DESIGN §2 "Ground and bark"): the leaves, then the ground's patches,
//! then the bark's vertices, with their optical properties per material
//! ([`ExchangeMaterials`]). The renderer uploads exactly this list; the oracle and the tests
//! rebuild it from here.

use super::{ExchangeMaterials, KernelSettings};
use crate::forest::{BarkElements, Forest, GroundPatches, LeafElement};
use crate::scene::Scene;
use glam::Vec3;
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

    /// Per material index of `settings` (leaves, ground slot, bark per species).
    pub fn of_exchange(scene: &Scene, settings: &KernelSettings) -> Vec<LeafOptics> {
        let mut o: Vec<LeafOptics> = scene
            .species
            .iter()
            .map(|s| LeafOptics::two_sided(s.leaf_reflectance, s.leaf_transmittance))
            .collect();
        let ground = scene.ground.as_ref().map_or(Vec3::ZERO, |g| g.albedo);
        o.push(LeafOptics::one_sided(ground));
        o.extend(
            scene
                .species
                .iter()
                .map(|s| LeafOptics::one_sided(s.bark_albedo)),
        );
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
}

impl<'a> ExchangeElements<'a> {
    /// Leaves, ground patches (with `settings.ground`), bark vertices of the species whose bark
    /// has a kernel (with `settings.bark`). Without ground and bark the leaf cloud is borrowed as
    /// it is (no copy of a million leaves).
    pub fn new(forest: &'a Forest, settings: &KernelSettings) -> ExchangeElements<'a> {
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
                |s| ids.bark(s),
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
            bark_first,
            bark_instances: bark
                .first
                .iter()
                .map(|f| f.map(|e| bark_first + e))
                .collect(),
        }
    }
}
