//! The exchange summed over all pairs, in double precision, with no grid: the reference the GPU
//! passes are tested against (eq. 4-22 with the disk form factor and the energy bound).

use super::tree::{aggregate_term, node_exitance, pair_term, NodeExitance, Visit};
use super::{leaf_exitance, ExchangeTree, Face, KernelSettings};
use crate::forest::canopy::ground_directions;
use crate::forest::LeafElement;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

pub use super::LeafOptics;

/// The ground in the exchange: its patch grid, the element index of patch (0, 0) and its material.
/// Leaves take the ground's light from the ground plane (`glsl/exchange.glsl`
/// `gather_ground_plane`), not pair by pair; the ground's patches gather the leaves pair by pair.
#[derive(Debug, Clone)]
pub struct GroundTerm {
    pub patches: crate::forest::GroundPatches,
    pub first: usize,
    pub material: u32,
    /// Per element: the ground-plane quadrature's transmittances through the canopy
    /// ([`super::ExchangeElements::ground_views`]).
    pub views: Vec<super::GroundView>,
    /// The exitance of the ground beyond the square ([`super::open_ground_exitance`]).
    pub beyond: DVec3,
}

impl GroundTerm {
    /// Bilinear exitance of the ground's upper faces under `p` (`beyond` outside the square).
    fn exitance(&self, p: DVec3, b: &[[Vec3; 2]]) -> DVec3 {
        let g = &self.patches;
        let n = g.n as f64;
        let q = glam::DVec2::new(p.x - g.first_centre.x, p.z - g.first_centre.z) / g.patch;
        if q.x < -0.5 || q.y < -0.5 || q.x > n - 0.5 || q.y > n - 0.5 {
            return self.beyond;
        }
        let q = q.clamp(glam::DVec2::ZERO, glam::DVec2::splat(n - 1.0));
        let (i0, j0) = (q.x.floor() as usize, q.y.floor() as usize);
        let (i1, j1) = (
            (i0 + 1).min(g.n as usize - 1),
            (j0 + 1).min(g.n as usize - 1),
        );
        let (tx, tz) = (q.x - i0 as f64, q.y - j0 as f64);
        let at = |i: usize, j: usize| b[self.first + j * g.n as usize + i][0].as_dvec3();
        let lerp = |a: DVec3, c: DVec3, t: f64| a + (c - a) * t;
        lerp(
            lerp(at(i0, j0), at(i1, j0), tx),
            lerp(at(i0, j1), at(i1, j1), tx),
            tz,
        )
    }
}

impl GroundTerm {
    /// The ground-plane term of the two faces of an element at `p` with front normal `n`
    /// (docs/lighting.md "Ground and bark"; `glsl/exchange.glsl` `gather_ground_plane`): per face, the ground's exitance where each of the
    /// [`ground_directions`] meets the ground times the canopy's transmittance along it (`view`),
    /// averaged with the face's own weight of that direction, its cosine `max(0, n_face·d)` (the
    /// directions are uniform in solid angle: a tilted face sees the ground toward its horizon, a
    /// downward one mostly below), and the same mean of the
    /// transmittance. A face takes `π · exitance · ff` of irradiance and `transmittance · ff` of
    /// form factor, `ff` its [`ground_view_factor`]; a face whose weights are all 0 (it looks
    /// up) takes nothing. An element at (or below) the ground's height takes the term's limit at
    /// contact, h → 0⁺: every direction meets the ground where the element stands (the base ring
    /// of a trunk lies on the ground, and its vertical faces see the ground beside it over half
    /// their hemisphere; below the ground the value is only interpolated toward by the visible
    /// surface above).
    pub fn plane_term(
        &self,
        p: DVec3,
        n: DVec3,
        view: &super::GroundView,
        b: &[[Vec3; 2]],
    ) -> [(DVec3, f64); 2] {
        let h = (p.y - self.patches.first_centre.y).max(0.0);
        // Per face: Σ w t B, Σ w t, Σ w.
        let mut sums = [(DVec3::ZERO, 0.0, 0.0); 2];
        for (k, d) in ground_directions().iter().enumerate() {
            let t = view.transmittance(k);
            let exitance = self.exitance(p + *d * (h / -d.y), b);
            for (s, n_face) in sums.iter_mut().zip([n, -n]) {
                let w = face_weight(n_face, *d);
                s.0 += w * t * exitance;
                s.1 += w * t;
                s.2 += w;
            }
        }
        sums.map(|(e, t, w)| match w > 0.0 {
            true => (e / w, t / w),
            false => (DVec3::ZERO, 0.0),
        })
    }
}

/// A face's weight of a ground-plane direction `d` (downward): its cosine `max(0, n_face·d)`, the
/// quadrature's directions being uniform in solid angle
/// ([`crate::forest::canopy::ground_directions`]).
pub fn face_weight(n_face: DVec3, d: DVec3) -> f64 {
    n_face.dot(d).max(0.0)
}

/// `(1 − n·ŷ)/2`: the fraction of a face's hemisphere the ground plane below covers.
pub fn ground_view_factor(n_face: DVec3) -> f64 {
    0.5 * (1.0 - n_face.y)
}

/// `E_ind` per element and face (front, back) after `settings.bounces` Jacobi iterations, starting
/// from the direct exitance `b_direct` (per element and face, radiance). With a far field
/// (`settings.far_field`) the gather walks the octree of [`ExchangeTree`] as the GPU does.
pub fn leaf_indirect(
    leaves: &[LeafElement],
    optics: &[LeafOptics],
    settings: &KernelSettings,
    b_direct: &[[Vec3; 2]],
    ground: Option<&GroundTerm>,
) -> Vec<[Vec3; 2]> {
    let tree = exchange_tree(leaves, settings, ground);
    let mut b = b_direct.to_vec();
    let mut e = vec![[Vec3::ZERO; 2]; leaves.len()];
    for _ in 0..settings.bounces {
        e = gather(leaves, settings, &b, ground, tree.as_ref());
        b = leaves
            .iter()
            .zip(&e)
            .zip(b_direct)
            .map(|((l, e), bd)| {
                let o = optics[l.species as usize];
                // A one-sided element (ground, bark) neither receives nor sends on its inner face.
                let e = if o.one_sided { [e[0], Vec3::ZERO] } else { *e };
                let bi = leaf_exitance(o.reflectance, o.transmittance, e);
                [bd[0] + bi[0], bd[1] + bi[1]]
            })
            .collect();
    }
    e
}

/// The octree of the far field over the elements that send pair by pair (all but the ground's
/// patches, which send through the ground-plane term), when the settings ask for one.
pub fn exchange_tree(
    leaves: &[LeafElement],
    settings: &KernelSettings,
    ground: Option<&GroundTerm>,
) -> Option<ExchangeTree> {
    let skip = ground.map(|g| g.material);
    settings.far_field.map(|_| {
        ExchangeTree::build(
            leaves,
            |e| Some(e.species) != skip,
            settings.aggregate_sizes(),
        )
    })
}

/// One gather: `E_ind(l, face) = π Σ_i B_i(→l) F_li` (plus the ground plane's `π B_g F_g` for
/// elements other than the ground), rescaled so that the form factors sum to at most 1 per face.
/// Without a tree every pair is visited; with one, the octree walk sums pairs in the near field
/// and aggregates beyond it (`tree::aggregate_term`).
pub fn gather(
    leaves: &[LeafElement],
    settings: &KernelSettings,
    b: &[[Vec3; 2]],
    ground: Option<&GroundTerm>,
    tree: Option<&ExchangeTree>,
) -> Vec<[Vec3; 2]> {
    // Each element's view of the ground as a linear function of direction: how the ground's
    // patches see it.
    let fits: Vec<super::GroundFit> = ground.map_or_else(Vec::new, |g| {
        g.views.iter().map(super::GroundView::fit).collect()
    });
    let far = tree.map(|t| {
        let x: Vec<NodeExitance> = t
            .far_nodes
            .par_iter()
            .map(|&n| node_exitance(t, &t.nodes[n as usize], leaves, b))
            .collect();
        let v = match ground {
            Some(_) => t.far_fits(leaves, &fits, b),
            None => Vec::new(),
        };
        // Grouped receivers walk the octree once per group (`groups::ReceiverGroups`).
        let groups = settings.far_field.filter(|f| f.grouped).map(|f| {
            let g = super::ReceiverGroups::build(leaves, settings, t, f);
            let of = g.group_of(leaves.len());
            (g, of)
        });
        (t, x, v, groups)
    });
    leaves
        .par_iter()
        .enumerate()
        .map(|(li, l)| {
            let Some(k) = settings.species[l.species as usize] else {
                return [Vec3::ZERO; 2];
            };
            let n_l = l.normal.as_dvec3();
            let mut e = [DVec3::ZERO; 2];
            let mut f_sum = [0.0f64; 2];
            // The ground's patches see each sender through the canopy below it (reciprocity with
            // the ground-plane term): its view of the ground toward the patch weights its term.
            let to_ground = ground.filter(|g| l.species == g.material);
            let toward = |fit: &super::GroundFit, from: DVec3| {
                fit.toward((l.centre - from).normalize_or_zero())
            };
            let mut add = |t: Option<(Face, f64, DVec3)>, weight: f64| {
                if let Some((face, f, irradiance)) = t {
                    e[face as usize] += weight * irradiance;
                    f_sum[face as usize] += weight * f;
                }
            };
            let sender_weight = |i: usize| match to_ground {
                Some(_) => toward(&fits[i], leaves[i].centre),
                None => 1.0,
            };
            let skip = ground
                .filter(|g| l.species != g.material)
                .map(|g| g.material);
            match &far {
                None => {
                    for (ii, i) in leaves.iter().enumerate() {
                        if ii != li && Some(i.species) != skip {
                            add(pair_term(l, i, &b[ii], &k), sender_weight(ii));
                        }
                    }
                }
                Some((t, x, far_views, groups)) => {
                    let far_field = settings.far_field.expect("a tree has far-field settings");
                    let (r2, n2) = (k.radius * k.radius, k.near_radius * k.near_radius);
                    let visit = |v: Visit| match v {
                        Visit::Pair(i) if i as usize != li => add(
                            pair_term(l, &leaves[i as usize], &b[i as usize], &k),
                            sender_weight(i as usize),
                        ),
                        Visit::Pair(_) => {}
                        Visit::Aggregate(node) => {
                            let slot = node.far_slot as usize;
                            let weight = match to_ground {
                                Some(_) => toward(&far_views[slot], node.centroid),
                                None => 1.0,
                            };
                            add(aggregate_term(node, &x[slot], l.centre, n_l, &k), weight)
                        }
                    };
                    match groups {
                        Some((g, of)) => g.visit(t, of[li] as usize, visit),
                        None => t.walk(far_field, l.centre, r2, n2, visit),
                    }
                }
            }
            for face in 0..2 {
                let c = k.closure_factor(f_sum[face]);
                e[face] *= c;
                f_sum[face] *= c;
            }
            if let (Some(g), Some(_)) = (ground, skip) {
                let faces = g.plane_term(l.centre, n_l, &g.views[li], b);
                for (face, (n, (bg, v))) in [n_l, -n_l].into_iter().zip(faces).enumerate() {
                    let f = ground_view_factor(n);
                    e[face] += std::f64::consts::PI * bg * f;
                    f_sum[face] += v * f;
                }
            }
            let bound = |face: Face| {
                let s = f_sum[face as usize];
                let e = e[face as usize];
                (if s > 1.0 { e / s } else { e }).as_vec3()
            };
            [bound(Face::Front), bound(Face::Back)]
        })
        .collect()
}

/// `Σ_i F_li` per leaf and face, before the bound (for tests of the bound).
pub fn form_factor_sums(leaves: &[LeafElement], settings: &KernelSettings) -> Vec<[f64; 2]> {
    leaves
        .par_iter()
        .enumerate()
        .map(|(li, l)| {
            let mut s = [0.0; 2];
            if let Some(k) = settings.species[l.species as usize] {
                for (ii, i) in leaves.iter().enumerate() {
                    if ii == li {
                        continue;
                    }
                    if let Some((rf, f, _)) = pair_term(l, i, &[Vec3::ZERO; 2], &k) {
                        s[rf as usize] += f;
                    }
                }
            }
            s
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::GroundPatches;

    /// A 4 × 4 ground of 1 m patches centred on the origin, patch exitance `inside`, `beyond` past
    /// it; the element list holds the patches first (`first = 0`).
    fn ground(inside: f32, beyond: f64) -> (GroundTerm, Vec<[Vec3; 2]>) {
        let term = GroundTerm {
            patches: GroundPatches {
                first_centre: DVec3::new(-1.5, 0.0, -1.5),
                patch: 1.0,
                n: 4,
            },
            first: 0,
            material: 0,
            views: Vec::new(),
            beyond: DVec3::splat(beyond),
        };
        (term, vec![[Vec3::splat(inside), Vec3::ZERO]; 16])
    }

    #[test]
    fn a_uniform_ground_sends_its_exitance_to_every_face_that_sees_it() {
        // Whatever the face's tilt, a uniform clear ground is seen at its exitance over the whole
        // view factor: the closed form π B (1 − n·ŷ)/2 of a tilted face over an open plane.
        let (g, b) = ground(0.3, 0.3);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        for n in [
            -DVec3::Y,
            DVec3::X,
            DVec3::new(s, -s, 0.0),
            DVec3::new(s, s, 0.0),
        ] {
            let faces = g.plane_term(
                DVec3::new(0.2, 1.0, 0.1),
                n,
                &super::super::GroundView::CLEAR,
                &b,
            );
            for (face, (e, t)) in [n, -n].into_iter().zip(faces) {
                if ground_view_factor(face) > 1e-9 && face.y < 0.99 {
                    assert!(
                        (e - DVec3::splat(0.3)).abs().max_element() < 1e-6,
                        "{n}: {e}"
                    );
                    assert!((t - 1.0).abs() < 1e-12, "{n}: {t}");
                }
            }
        }
        // A face looking straight up sees no direction of the quadrature, and takes nothing.
        let up = g.plane_term(DVec3::Y, DVec3::Y, &super::super::GroundView::CLEAR, &b);
        assert_eq!(up[0], (DVec3::ZERO, 0.0));
    }

    #[test]
    fn an_element_on_the_ground_takes_the_terms_limit_at_contact() {
        // The base ring of a trunk lies on the ground: its vertical faces see the ground beside
        // them over half their hemisphere (the closed form π B/2), not nothing. Over a dark square
        // in bright ground the value at contact is the dark ground where the element stands, the
        // limit of the term as the element is lowered onto it, and below the ground the same.
        let (g, b) = ground(0.3, 0.3);
        let clear = super::super::GroundView::CLEAR;
        for n in [DVec3::X, DVec3::new(0.6, -0.8, 0.0)] {
            let [(e, t), _] = g.plane_term(DVec3::new(0.2, 0.0, 0.1), n, &clear, &b);
            assert!(
                (e - DVec3::splat(0.3)).abs().max_element() < 1e-6,
                "{n}: {e}"
            );
            assert!((t - 1.0).abs() < 1e-12, "{n}: {t}");
        }
        let (g, b) = ground(0.1, 1.0);
        let at = |y: f64| {
            g.plane_term(DVec3::new(0.2, y, 0.1), DVec3::X, &clear, &b)[0]
                .0
                .x
        };
        assert!((at(0.0) - 0.1).abs() < 1e-6, "{}", at(0.0));
        assert!(
            (at(1e-7) - at(0.0)).abs() < 1e-6,
            "{} against {}",
            at(1e-7),
            at(0.0)
        );
        assert_eq!(at(-0.5), at(0.0));
        // Raised, the vertical face sees the bright ground beyond the square toward its horizon.
        assert!(at(1.0) > 2.0 * at(0.0), "{} against {}", at(1.0), at(0.0));
    }

    #[test]
    fn a_tilted_face_sees_the_ground_toward_its_horizon() {
        // A dark 4 m square under an element 1 m up, bright ground beyond it: a downward face sees
        // mostly the square below; a vertical face, whichever way it looks, the far, bright ground.
        let (g, b) = ground(0.0, 1.0);
        let p = DVec3::new(0.0, 1.0, 0.0);
        let clear = super::super::GroundView::CLEAR;
        let down = g.plane_term(p, -DVec3::Y, &clear, &b)[0].0.x;
        let sides: Vec<f64> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                g.plane_term(p, DVec3::new(a.cos(), 0.0, a.sin()), &clear, &b)[0]
                    .0
                    .x
            })
            .collect();
        let side = sides.iter().sum::<f64>() / 8.0;
        assert!(
            side > 1.5 * down,
            "vertical {side} ({sides:?}) against downward {down}"
        );
        // A vertical face weights the directions near its horizon most, a downward one those below.
        let d = ground_directions();
        let outer = d.iter().map(|d| -d.y).fold(1.0, f64::min);
        let outermost = d.iter().find(|d| -d.y == outer).expect("a direction");
        let side_of = DVec3::new(outermost.x, 0.0, outermost.z).normalize();
        assert!(
            face_weight(side_of, *outermost) > 0.99 && face_weight(-DVec3::Y, *outermost) < 0.05
        );
    }

    /// A leaf card larger than the kernel's cells does not act as one point (docs/assets.md
    /// "Large cards in the exchange"): a small leaf facing a 2 m × 2 m card (Laplacian kernel,
    /// σ = 1), at its centre, off it and near a corner, from σ/2, σ and 2σ away, gathers `Σ F`
    /// from the card as the 8 × 8 cells of a quarter σ that [`crate::forest::split`] cuts it
    /// into within 5 % of the integral (64 × 64 cells; a cell's error falls as the square of its
    /// size over the distance), where the card as one element is up to 92 % off (near a corner:
    /// the card's centre is 1.3 m from its corner) and 22 % too much at its centre.
    #[test]
    fn a_large_card_gathers_as_its_cells_not_as_a_point() {
        use crate::forest::split::split_large_leaves;
        use crate::forest::{AlphaRun, LocalLeaf, SpeciesGeometry, Vertex};
        use crate::indirect::{KernelKind, SpeciesKernel};
        let sigma = 1.0;
        let v = |x: f32, y: f32| Vertex {
            position: [x, y, 0.0],
            leaf: 0,
            normal: [0.0, 0.0, 1.0],
            uv: [0.0; 2],
        };
        let whole = SpeciesGeometry {
            vertices: vec![v(0.0, 0.0), v(2.0, 0.0), v(2.0, 2.0), v(0.0, 2.0)],
            leaf_indices: vec![0, 1, 2, 0, 2, 3],
            leaves: vec![LocalLeaf {
                centre: Vec3::new(1.0, 1.0, 0.0),
                normal: Vec3::Z,
                area: 4.0,
            }],
            // An opaque card: cut by a texture opaque everywhere.
            leaf_alpha: vec![AlphaRun {
                indices: 0..6,
                texture: Some(0),
            }],
            ..Default::default()
        };
        let opaque = [crate::forest::LeafTexture {
            size: 1,
            alpha: vec![255],
            colour: None,
        }];
        let settings = KernelSettings {
            species: vec![Some(SpeciesKernel::new(
                KernelKind::Laplacian,
                sigma,
                &crate::scene::Scene::default_forest(&[]).unwrap().indirect,
            ))],
            bounces: 1,
            bounce_gain: None,
            ground: false,
            bark: false,
            far_field: None,
            extinction: 0.5,
            measured: Vec::new(),
        };
        let gathered = |receiver: DVec3, geo: &SpeciesGeometry| {
            let mut leaves = vec![LeafElement {
                centre: receiver,
                normal: -Vec3::Z,
                area: 1e-4,
                species: 0,
                instance: 0,
            }];
            leaves.extend(geo.leaves.iter().map(|l| LeafElement {
                centre: l.centre.as_dvec3(),
                normal: l.normal,
                area: l.area,
                species: 0,
                instance: 0,
            }));
            let s = form_factor_sums(&leaves, &settings)[0];
            s[0] + s[1]
        };
        let cells = split_large_leaves(&whole, &opaque, crate::forest::CELL_PER_SIGMA * sigma)
            .expect("cut");
        assert_eq!(cells.leaves.len(), 64);
        let fine = split_large_leaves(&whole, &opaque, 2.0 / 64.0).expect("cut");
        let mut worst_point = 0.0f64;
        for z in [0.5, 1.0, 2.0] {
            for (x, y) in [(1.0, 1.0), (0.5, 1.4), (0.1, 0.1)] {
                let r = DVec3::new(x, y, z * sigma);
                let (point, cut, integral) =
                    (gathered(r, &whole), gathered(r, &cells), gathered(r, &fine));
                println!(
                    "receiver at {r}: Σ F one point {point:.4}, 8 × 8 cells {cut:.4}, integral {integral:.4}"
                );
                assert!(
                    (cut / integral - 1.0).abs() <= 0.05,
                    "{r}: {cut} vs {integral}"
                );
                worst_point = worst_point.max((point / integral - 1.0).abs());
            }
        }
        assert!(
            worst_point > 0.5,
            "the card as one point is off by {worst_point} at most"
        );
    }
}
