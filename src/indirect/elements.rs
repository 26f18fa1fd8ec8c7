//! The exchange's elements (docs/lighting.md "Ground and bark"): the leaves, then the ground's patches,
//! then the bark's vertices, with their optical properties per material
//! ([`ExchangeMaterials`]). The renderer uploads exactly this list; the oracle and the tests
//! rebuild it from here.

use super::{ExchangeMaterials, KernelSettings, Material};
use crate::forest::canopy::{CanopyField, GROUND_DIRECTIONS};
use crate::forest::{BarkElements, Forest, GroundPatches, LeafElement};
use crate::scene::Scene;
use glam::{DMat4, DVec3, DVec4, Vec3};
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

/// The transmittances of [`CanopyField::ground_transmittances`], 8 bits each, four per word
/// (`GroundView` in `glsl/shared.glsl`, read by `glsl/exchange.glsl` `gather_ground_plane`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GroundView {
    /// Direction k's transmittance in bits 8·(k mod 4) … of word k / 4 (0 opaque, 255 clear).
    pub transmittances: [u32; 4],
}

impl GroundView {
    /// Every direction clear.
    pub const CLEAR: GroundView = GroundView {
        transmittances: [u32::MAX; 4],
    };

    pub fn new(t: &[f64; GROUND_DIRECTIONS]) -> GroundView {
        let mut w = [0u32; 4];
        for (k, t) in t.iter().enumerate() {
            w[k / 4] |= ((t.clamp(0.0, 1.0) * 255.0).round() as u32) << (8 * (k % 4));
        }
        GroundView { transmittances: w }
    }

    /// Transmittance along direction `k`.
    pub fn transmittance(&self, k: usize) -> f64 {
        ((self.transmittances[k / 4] >> (8 * (k % 4))) & 0xFF) as f64 / 255.0
    }

    /// The canopy's transmittance toward the ground as a linear function of the downward
    /// direction, `T(u) ≈ a + b·u` (`[b.x, b.y, b.z, a]`): the least-squares fit to the
    /// quadrature's 16 values (uniform in solid angle), the form a ground patch reads its senders
    /// through ([`GroundFit::toward`]).
    pub fn fit(&self) -> GroundFit {
        let d = crate::forest::canopy::ground_directions();
        let rhs = (0..GROUND_DIRECTIONS).fold(DVec4::ZERO, |r, k| {
            r + self.transmittance(k) * d[k].extend(1.0)
        });
        let [bx, by, bz, a] = (ground_fit_inverse() * rhs).to_array();
        GroundFit {
            slope_offset: [bx as f32, by as f32, bz as f32, a as f32],
        }
    }
}

/// `(Σ_k [d_k, 1][d_k, 1]ᵀ)⁻¹` over the quadrature's directions: the normal equations of
/// [`GroundView::fit`] (the directions are fixed, so the matrix is too).
fn ground_fit_inverse() -> DMat4 {
    static INVERSE: std::sync::OnceLock<DMat4> = std::sync::OnceLock::new();
    *INVERSE.get_or_init(|| {
        let d = crate::forest::canopy::ground_directions();
        let m = d.iter().fold(DMat4::ZERO, |m, d| {
            let v = d.extend(1.0);
            m + DMat4::from_cols(v * v.x, v * v.y, v * v.z, v * v.w)
        });
        m.inverse()
    })
}

/// An element's view of the ground through the canopy as a linear function of direction
/// ([`GroundView::fit`]), `T(u) = a + b·u` (`GroundFit` in `glsl/shared.glsl`, read by
/// `glsl/exchange.glsl` `ground_view_toward`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GroundFit {
    /// `[b.x, b.y, b.z, a]`.
    pub slope_offset: [f32; 4],
}

impl GroundFit {
    /// The transmittance toward the ground along the unit downward direction `u`, within [0, 1]:
    /// what a ground patch sees of a sender in direction `−u` through the canopy below it — the
    /// same line as the sender's own ground-plane term along `u` (reciprocity). The sender's mean
    /// view would give a patch seen at a grazing angle, through metres of foliage, the
    /// transmittance of its steep directions.
    pub fn toward(&self, u: DVec3) -> f64 {
        let [bx, by, bz, a] = self.slope_offset.map(|v| v as f64);
        (a + bx * u.x + by * u.y + bz * u.z).clamp(0.0, 1.0)
    }

    /// The weighted mean of `members` (`(fit, weight)`): what one sender of a far-field
    /// aggregate stands for (the fit is linear in the transmittances, so this is the fit of their
    /// weighted mean; [`crate::indirect::ExchangeTree::far_fits`]). Clear (1 everywhere) without
    /// weight.
    pub fn mean_of(members: impl Iterator<Item = (GroundFit, f64)>) -> GroundFit {
        let (sum, area) = members.fold((DVec4::ZERO, 0.0), |(s, w), (f, a)| {
            (
                s + a * DVec4::from_array(f.slope_offset.map(|v| v as f64)),
                w + a,
            )
        });
        match area > 0.0 {
            true => GroundFit {
                slope_offset: (sum / area).as_vec4().to_array(),
            },
            false => GroundFit {
                slope_offset: [0.0, 0.0, 0.0, 1.0],
            },
        }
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
                let (grid, elements) = g.patches(ids.id(Material::Ground));
                (Some((grid, forest.leaves.len() as u32)), elements)
            }
            _ => (None, Vec::new()),
        };
        let bark = if settings.bark {
            forest.bark_elements(
                |s| {
                    settings
                        .species
                        .get(ids.id(Material::Bark(s)) as usize)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::canopy::ground_directions;

    fn view(t: impl Fn(DVec3) -> f64) -> GroundView {
        GroundView::new(&ground_directions().map(t))
    }

    #[test]
    fn a_ground_fit_recovers_a_view_linear_in_direction() {
        // The quadrature's values are 8 bits: a view that is linear in direction comes back to
        // within their rounding (half a step), in every downward direction, not only the 16.
        let step = 0.5 / 255.0;
        for t in [
            |_: DVec3| 0.6,
            |d: DVec3| 0.2 - 0.7 * d.y,
            |d: DVec3| 0.5 + 0.3 * d.x - 0.2 * d.z - 0.1 * d.y,
        ] {
            let fit = view(t).fit();
            for k in 0..200 {
                let (a, c) = (k as f64 * 2.399963, 1.0 - (k as f64 + 0.5) / 200.0);
                let u = DVec3::new(
                    (1.0 - c * c).sqrt() * a.cos(),
                    -c,
                    (1.0 - c * c).sqrt() * a.sin(),
                );
                assert!(
                    (fit.toward(u) - t(u)).abs() < 2.0 * step,
                    "{u}: {} against {}",
                    fit.toward(u),
                    t(u)
                );
            }
        }
        // A clear view is clear everywhere, a closed one closed.
        assert!((GroundView::CLEAR.fit().toward(-DVec3::Y) - 1.0).abs() < 1e-6);
        assert_eq!(view(|_| 0.0).fit().toward(DVec3::new(0.6, -0.8, 0.0)), 0.0);
    }

    #[test]
    fn a_sender_is_seen_through_the_canopy_along_the_line_to_the_patch() {
        // A leaf at a crown's lower edge: clear straight down, behind metres of foliage toward
        // the horizon. A patch beneath sees it nearly unattenuated, a patch far to the side
        // through the foliage; its mean view would give both the same.
        let v = view(|d| (-d.y).powi(2));
        let (fit, mean) = (v.fit(), {
            let d = ground_directions();
            d.iter()
                .enumerate()
                .map(|(k, d)| -d.y * v.transmittance(k))
                .sum::<f64>()
                / d.iter().map(|d| -d.y).sum::<f64>()
        });
        let below = fit.toward(-DVec3::Y);
        let aside = fit.toward(DVec3::new(0.97, -0.243, 0.0).normalize());
        // (the view's own values there are 1 and 0.06; a line through it gives 0.83 and 0.07,
        // the mean view 0.5 for both)
        assert!(
            below > 0.75 && aside < 0.2,
            "beneath {below}, aside {aside}"
        );
        assert!(below > mean && aside < mean, "mean {mean}");
        // An aggregate's senders are seen through their area-weighted mean fit.
        let m = GroundFit::mean_of([(fit, 3.0), (GroundView::CLEAR.fit(), 1.0)].into_iter());
        let u = DVec3::new(0.3, -0.9, 0.1).normalize();
        assert!((m.toward(u) - (3.0 * fit.toward(u) + 1.0) / 4.0).abs() < 1e-6);
    }
}
