//! The sky the leaves and the bark really see, measured through the path tracer's geometry: the
//! correction [`SkyViewFit`] of the canopy field's turbid sky visibility (docs/lighting.md "Sky",
//! "The measured sky view").
//!
//! The field's `V_sky(p, n)` marches a leaf-area density of ~0.3 m cells, starting half a cell
//! out: it cannot see a leaf's own twig, the clumping of the foliage into shoots and branches, the
//! branches' bark or the gaps between a few leaves per cell, and on the forests of
//! `tools/forests.sh` it gives their leaves 1.3–1.8 times the sky they see (`render --json`'s
//! `sky_view`). Per species and class (its leaves, its trunks below the crowns, its bark among the
//! leaves), faces are drawn by area (a leaf both of its faces, a bark vertex its outer one) and
//! cosine-distributed rays are traced from uniform points of each face's disc through the scene's
//! BVH (every leaf alpha-tested, every bark triangle); of the rays heading above the horizon, the
//! fraction that meets nothing is the face's measured `V` (the sky's `V` is a mean over the upper
//! hemisphere: docs/lighting.md "Sky"). `(a, b)` of `V' = min(1, a · V_field^b)` are fitted to
//! the pairs (field, measured) by [`crate::fit::PowerFit::fit`]: the mean kept, the exponent of
//! least squared error. It counts rays alike, not weighted by the sky's radiance, so it depends
//! on the geometry alone and holds when the sun and the sky change.

use crate::forest::canopy::{CanopyField, SkyViewFit};
use crate::forest::{Forest, LeafElement};
use crate::random::{running_sums, Draw};
use crate::reference::cosine_sample;
use crate::reference::geometry::{SceneGeometry, NO_PRIM};
use glam::DVec3;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// Faces drawn per species and class (a leaf gives two).
pub const FACES: usize = 512;
/// Rays traced from each face.
pub const RAYS_PER_FACE: usize = 16;
/// The exponents tried: `b = 0.05, 0.06, …, 4`.
const EXPONENTS: std::ops::RangeInclusive<u32> = 5..=400;
/// The sampling's fixed seed: one forest always measures the same fit.
const SEED: u64 = 0x5C7_F1E1D;

/// Whose faces a fit is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FaceClass {
    Leaves,
    /// The bark below the tree's lowest leaf (the bare trunk under the crown).
    Trunk,
    /// The bark among the leaves (the crown's branches).
    CrownBark,
}

/// One species' and class's measurement.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SkyViewMeasurement {
    pub species: u32,
    pub class: FaceClass,
    /// [`SkyViewFit::IDENTITY`] where nothing was measured (no faces, no ray above the horizon).
    pub fit: SkyViewFit,
    /// Faces with at least one ray above the horizon.
    pub faces: usize,
    pub rays: usize,
    /// Mean over those faces of the measured `V`, of the field's and of the fitted one.
    pub measured: f64,
    /// The standard error of `measured` (the faces' spread over √faces).
    pub standard_error: f64,
    pub field: f64,
    pub fitted: f64,
}

/// Per species, its leaves', its trunks' and its crown bark's measurement, in that order (species
/// after species); `field` must hold a sky visibility.
pub fn measure(
    forest: &Forest,
    geometry: &SceneGeometry,
    field: &CanopyField,
) -> Vec<SkyViewMeasurement> {
    // Each bark element's `species` field holds 2 × its species + 1 on a trunk.
    let bark = forest
        .bark_elements(|_| true, |s, trunk| 2 * s + trunk as u32)
        .elements;
    (0..forest.species.len() as u32)
        .flat_map(|s| {
            let leaves: Vec<&LeafElement> =
                forest.leaves.iter().filter(|l| l.species == s).collect();
            let bark_of = |code: u32| -> Vec<&LeafElement> {
                bark.iter().filter(|e| e.species == code).collect()
            };
            [
                measure_class(s, FaceClass::Leaves, &leaves, &[1.0, -1.0], geometry, field),
                measure_class(
                    s,
                    FaceClass::Trunk,
                    &bark_of(2 * s + 1),
                    &[1.0],
                    geometry,
                    field,
                ),
                measure_class(
                    s,
                    FaceClass::CrownBark,
                    &bark_of(2 * s),
                    &[1.0],
                    geometry,
                    field,
                ),
            ]
        })
        .collect()
}

/// `faces` drawn by area among `elements` (each with its `sides` × normal), measured and fitted.
fn measure_class(
    species: u32,
    class: FaceClass,
    elements: &[&LeafElement],
    sides: &[f64],
    geometry: &SceneGeometry,
    field: &CanopyField,
) -> SkyViewMeasurement {
    let running = running_sums(elements.iter().map(|e| e.area.max(0.0) as f64));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(SEED ^ (species as u64) << 8 ^ class as u64);
    let picks: Vec<(usize, u64)> = match running.last().is_some_and(|&t| t > 0.0) {
        true => (0..FACES.div_ceil(sides.len()))
            .map(|_| (rng.by_weight(&running), rng.next_u64()))
            .collect(),
        false => Vec::new(),
    };
    // (field V, measured V) of each face with a ray above the horizon.
    let pairs: Vec<(f64, f64)> = picks
        .par_iter()
        .flat_map_iter(|&(k, seed)| {
            let e = elements[k];
            let mut rng = rand_pcg::Pcg32::seed_from_u64(seed);
            sides
                .iter()
                .filter_map(|side| {
                    let n = e.normal.as_dvec3() * *side;
                    let v_field = field.sky_visibility(e.centre, n, SkyViewFit::IDENTITY)?;
                    face_view(e, n, geometry, &mut rng).map(|v| (v_field, v))
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let fit = SkyViewFit::fit(&pairs, EXPONENTS).unwrap_or(SkyViewFit::IDENTITY);
    let mean = |f: &dyn Fn(&(f64, f64)) -> f64| match pairs.is_empty() {
        true => 0.0,
        false => pairs.iter().map(f).sum::<f64>() / pairs.len() as f64,
    };
    SkyViewMeasurement {
        species,
        class,
        fit,
        faces: pairs.len(),
        rays: picks.len() * sides.len() * RAYS_PER_FACE,
        measured: mean(&|p| p.1),
        standard_error: match pairs.len() > 1 {
            true => {
                let m = mean(&|p| p.1);
                let var =
                    pairs.iter().map(|p| (p.1 - m).powi(2)).sum::<f64>() / (pairs.len() - 1) as f64;
                (var / pairs.len() as f64).sqrt()
            }
            false => 0.0,
        },
        field: mean(&|p| p.0),
        fitted: mean(&|p| fit.apply(p.0)),
    }
}

/// The fraction of `RAYS_PER_FACE` cosine-distributed rays from `e`'s face of normal `n` that,
/// heading above the horizon, meet nothing (`None` when none heads above it).
fn face_view(
    e: &LeafElement,
    n: DVec3,
    geometry: &SceneGeometry,
    rng: &mut impl Draw,
) -> Option<f64> {
    let size = (e.area.max(0.0) as f64).sqrt();
    let (mut up, mut open) = (0u32, 0u32);
    for _ in 0..RAYS_PER_FACE {
        // Off the surface by a thousandth of the element's size: a bark vertex lies on its own
        // triangles.
        let origin = e.point_on_disc(n, rng) + n * (1e-3 * size) - geometry.origin;
        let (u1, u2) = (rng.unit_f64() as f32, rng.unit_f64() as f32);
        let dir = cosine_sample(n.as_vec3(), u1, u2);
        if dir.y <= 0.0 {
            continue;
        }
        up += 1;
        let tmin = 1e-4 * size as f32;
        if geometry
            .intersect(origin.as_vec3(), dir, tmin, NO_PRIM)
            .is_none()
        {
            open += 1;
        }
    }
    (up > 0).then(|| open as f64 / up as f64)
}
