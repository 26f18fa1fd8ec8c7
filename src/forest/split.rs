//! Large leaves as several exchange elements (docs/assets.md "Large cards in the exchange").
//!
//! The light exchange treats each leaf as one element: one centre, one normal, one area
//! (thesis §4.6). A leaf card — one quad carrying many leaves in its texture — can be larger
//! than the scale on which the kernel and the sun's shadows change, and would then gather and
//! send as a point. Such a card (a leaf an alpha texture cuts) is cut, in its own plane, along a
//! square grid of side `side` (a quarter of the kernel's σ, [`super::CELL_PER_SIGMA`]): each
//! cell's part of it becomes a leaf of
//! its own, with the cell's part of the triangles (clipped exactly, texture coordinates
//! interpolated), its opaque area and the centroid of that area. The surface is unchanged —
//! the same triangles, cut — so the shadow map, the forward pass and the path tracer see the
//! same leaves; only the exchange sees more, smaller elements.

use super::{AlphaRun, LeafTexture, LocalLeaf, SpeciesGeometry, Vertex, BARK};
use glam::{DVec2, DVec3, Vec3};

/// A species' leaves after the cut are at most this many times as many as before, or
/// [`MIN_LEAF_BUDGET`], whichever is more: a σ far below the leaves' size (which the exchange
/// allows, down to a radius of a thousandth of a leaf) would otherwise cut every leaf into
/// thousands. The cells grow until the count fits ([`cell_side`]).
pub const MAX_LEAF_GROWTH: usize = 4;

/// The fewest leaves the cut may always make of a species (a tree of a few large cards).
pub const MIN_LEAF_BUDGET: usize = 4096;

/// Texture coordinates of the pieces are rounded to multiples of `1 / UV_GRID`.
const UV_GRID: f64 = 65_536.0;

/// Cut pieces with a smaller area (m², tree-local) are dropped: slivers the clipping leaves at
/// a cell's corner, which no sample can see.
const MIN_PIECE_AREA: f64 = 1e-12;

/// A corner of a clipped polygon: its position in the leaf's plane, in the tree's space, and
/// its texture coordinates.
#[derive(Debug, Clone, Copy)]
struct Corner {
    plane: DVec2,
    position: DVec3,
    uv: DVec2,
}

impl Corner {
    fn lerp(self, other: Corner, t: f64) -> Corner {
        Corner {
            plane: self.plane.lerp(other.plane, t),
            position: self.position.lerp(other.position, t),
            uv: self.uv.lerp(other.uv, t),
        }
    }
}

/// The part of polygon `poly` where `coordinate(axis) · sign ≤ bound · sign` (one
/// Sutherland–Hodgman step).
fn clip(poly: &[Corner], axis: usize, bound: f64, keep_below: bool) -> Vec<Corner> {
    let inside = |c: &Corner| {
        let x = c.plane[axis];
        if keep_below {
            x <= bound
        } else {
            x >= bound
        }
    };
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let (ia, ib) = (inside(&a), inside(&b));
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (bound - a.plane[axis]) / (b.plane[axis] - a.plane[axis]);
            out.push(a.lerp(b, t));
        }
    }
    out
}

/// The side of the cells for `geo`: `wanted`, or, when cutting at `wanted` would make more
/// leaves than the budget ([`MAX_LEAF_GROWTH`], [`MIN_LEAF_BUDGET`]), the smallest side that
/// does not (found by bisection; the count only falls as the side grows).
pub fn cell_side(geo: &SpeciesGeometry, wanted: f64) -> f64 {
    let cards = card_leaves(geo);
    let extents: Vec<Option<DVec2>> = leaf_extents(geo)
        .into_iter()
        .zip(&cards)
        .map(|(e, &c)| e.filter(|_| c))
        .collect();
    let count = |side: f64| -> usize {
        extents
            .iter()
            .map(|e| match e {
                Some(e) if e.max_element() > side => {
                    let c = (*e / side).ceil();
                    c.x as usize * c.y as usize
                }
                _ => 1,
            })
            .sum()
    };
    let budget = (MAX_LEAF_GROWTH * geo.leaves.len()).max(MIN_LEAF_BUDGET);
    if count(wanted) <= budget {
        return wanted;
    }
    // The widest leaf's extent is always within the budget (nothing is cut).
    let (mut lo, mut hi) = (
        wanted,
        extents
            .iter()
            .flatten()
            .map(|e| e.max_element())
            .fold(wanted, f64::max),
    );
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if count(mid) <= budget {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// A leaf's frame in its plane (the unit axes u and v) and its triangles' extent along them
/// (lowest and highest coordinates).
type LeafFrame = ((DVec3, DVec3), DVec2, DVec2);

/// Each leaf's frame in its plane and its triangles' extent along the frame's u and v; `None`
/// for a leaf without a usable frame. u runs along one edge of the leaf's first triangle — of
/// the three, the one whose frame boxes the leaf tightest (a card's side, not its diagonal) —
/// and v = n × u.
fn leaf_frames(geo: &SpeciesGeometry) -> Vec<Option<LeafFrame>> {
    let position = |i: u32| Vec3::from(geo.vertices[i as usize].position).as_dvec3();
    let mut corners: Vec<Vec<DVec3>> = vec![Vec::new(); geo.leaves.len()];
    let mut first: Vec<Option<[u32; 3]>> = vec![None; geo.leaves.len()];
    for tri in geo.leaf_indices.chunks_exact(3) {
        let leaf = geo.vertices[tri[0] as usize].leaf as usize;
        if let (Some(f), Some(c)) = (first.get_mut(leaf), corners.get_mut(leaf)) {
            f.get_or_insert([tri[0], tri[1], tri[2]]);
            c.extend(tri.iter().map(|&i| position(i)));
        }
    }
    let boxed = |points: &[DVec3], u: DVec3, v: DVec3| {
        points.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| {
                let q = DVec2::new(p.dot(u), p.dot(v));
                (lo.min(q), hi.max(q))
            },
        )
    };
    first
        .iter()
        .zip(&geo.leaves)
        .zip(&corners)
        .map(|((tri, leaf), points)| {
            let p = (*tri)?.map(position);
            let n = leaf.normal.as_dvec3();
            [p[1] - p[0], p[2] - p[1], p[0] - p[2]]
                .into_iter()
                .filter_map(|e| {
                    let u = (e - n * e.dot(n)).try_normalize()?;
                    let v = n.cross(u);
                    let (lo, hi) = boxed(points, u, v);
                    Some(((u, v), lo, hi))
                })
                .min_by(|a, b| {
                    let area = |(_, lo, hi): &((DVec3, DVec3), DVec2, DVec2)| {
                        (*hi - *lo).element_product()
                    };
                    area(a).total_cmp(&area(b))
                })
        })
        .collect()
}

/// Per leaf: whether an alpha texture cuts it (a card).
fn card_leaves(geo: &SpeciesGeometry) -> Vec<bool> {
    let mut cut = vec![false; geo.leaves.len()];
    for (t, tri) in geo.leaf_indices.chunks_exact(3).enumerate() {
        if let Some(c) = cut.get_mut(geo.vertices[tri[0] as usize].leaf as usize) {
            *c |= geo.leaf_triangle_texture(t).is_some();
        }
    }
    cut
}

/// Each leaf's extent along its frame's u and v ([`leaf_frames`]).
fn leaf_extents(geo: &SpeciesGeometry) -> Vec<Option<DVec2>> {
    leaf_frames(geo)
        .into_iter()
        .map(|f| f.map(|(_, lo, hi)| hi - lo))
        .collect()
}

/// The pieces of one cell of a cut card, summed: their area, their opaque area, and the
/// centres of both.
#[derive(Default)]
struct CellLeaf {
    area: f64,
    opaque: f64,
    centre: DVec3,
    opaque_centre: DVec3,
    pieces: usize,
}

impl CellLeaf {
    /// Adds piece `c` of area `a`, of which the texture covers `fraction` around the barycentre
    /// `bary` of its opaque part.
    fn add(&mut self, c: &[Corner; 3], a: f64, fraction: f64, bary: [f64; 3]) {
        self.area += a;
        self.centre += (c[0].position + c[1].position + c[2].position) / 3.0 * a;
        self.opaque += a * fraction;
        self.opaque_centre +=
            (c[0].position * bary[0] + c[1].position * bary[1] + c[2].position * bary[2])
                * (a * fraction);
        self.pieces += 1;
    }

    /// The cell's leaf, at the centre of its opaque part (of its whole area when nothing is
    /// opaque); `None` when the cell has no piece.
    fn leaf(&self, normal: Vec3) -> Option<LocalLeaf> {
        (self.pieces > 0).then(|| LocalLeaf {
            centre: if self.opaque > 0.0 {
                self.opaque_centre / self.opaque
            } else {
                self.centre / self.area
            }
            .as_vec3(),
            normal,
            area: self.opaque as f32,
        })
    }
}

/// The new leaves' triangles by texture, so that each texture stays one run.
#[derive(Default)]
struct TextureRuns {
    textures: Vec<Option<u32>>,
    indices: Vec<Vec<u32>>,
}

impl TextureRuns {
    fn push(&mut self, texture: Option<u32>, tri: [u32; 3]) {
        let k = match self.textures.iter().position(|t| *t == texture) {
            Some(k) => k,
            None => {
                self.textures.push(texture);
                self.indices.push(Vec::new());
                self.textures.len() - 1
            }
        };
        self.indices[k].extend(tri);
    }

    /// The runs as `out`'s leaf indices and alpha runs, in the order their textures came.
    fn write_into(self, out: &mut SpeciesGeometry) {
        for (texture, indices) in self.textures.into_iter().zip(self.indices) {
            let at = out.leaf_indices.len() as u32;
            out.leaf_indices.extend(indices);
            out.leaf_alpha.push(AlphaRun {
                indices: at..out.leaf_indices.len() as u32,
                texture,
            });
        }
    }
}

/// A leaf kept whole: the same triangles and vertices, the same leaf (`kept`: old vertex index
/// → new, its vertices belonging to it alone).
fn keep_whole(
    geo: &SpeciesGeometry,
    original: LocalLeaf,
    list: &[([u32; 3], Option<u32>)],
    (out, runs): (&mut SpeciesGeometry, &mut TextureRuns),
    kept: &mut std::collections::HashMap<u32, u32>,
) {
    let id = out.leaves.len() as u32;
    out.leaves.push(original);
    for (tri, texture) in list {
        let t = tri.map(|i| {
            *kept.entry(i).or_insert_with(|| {
                out.vertices.push(Vertex {
                    leaf: id,
                    ..geo.vertices[i as usize]
                });
                out.vertices.len() as u32 - 1
            })
        });
        runs.push(*texture, t);
    }
}

/// `poly` clipped to cell `(cu, cv)` of an `nu × nv` grid whose cell has the sides `u` and `v`;
/// the last cell of a row or column takes everything beyond it (rounding).
fn clip_to_cell(
    mut poly: Vec<Corner>,
    (cu, cv): (usize, usize),
    (nu, nv): (usize, usize),
    ([u0, u1], [v0, v1]): ([f64; 2], [f64; 2]),
) -> Vec<Corner> {
    if cu > 0 {
        poly = clip(&poly, 0, u0, false);
    }
    if cu + 1 < nu {
        poly = clip(&poly, 0, u1, true);
    }
    if cv > 0 {
        poly = clip(&poly, 1, v0, false);
    }
    if cv + 1 < nv {
        poly = clip(&poly, 1, v1, true);
    }
    poly
}

/// `geo` with every card (a leaf an alpha texture cuts) whose extent in its own plane exceeds
/// `side` cut into the cells of a `side` grid (see the module documentation); `textures` are the
/// forest's layers that `geo.leaf_alpha` indexes. `None` when no card is larger than `side` (or
/// `side` is not a positive number): the species stays as it is.
pub fn split_large_leaves(
    geo: &SpeciesGeometry,
    textures: &[LeafTexture],
    side: f64,
) -> Option<SpeciesGeometry> {
    if !(side.is_finite() && side > 0.0) || geo.leaves.is_empty() {
        return None;
    }
    // Each leaf's triangles (in the order of `leaf_indices`) and their textures.
    let mut triangles: Vec<Vec<([u32; 3], Option<u32>)>> = vec![Vec::new(); geo.leaves.len()];
    for (t, tri) in geo.leaf_indices.chunks_exact(3).enumerate() {
        let leaf = geo.vertices[tri[0] as usize].leaf;
        if let Some(list) = triangles.get_mut(leaf as usize) {
            list.push(([tri[0], tri[1], tri[2]], geo.leaf_triangle_texture(t)));
        }
    }
    // A frame in each leaf's plane, along a card's sides ([`leaf_frames`]).
    let frames = leaf_frames(geo);
    let project = |p: DVec3, (u, v): (DVec3, DVec3)| DVec2::new(p.dot(u), p.dot(v));
    // Only cards are cut: a leaf whose triangles an alpha texture cuts may carry many leaves;
    // an uncut one is one leaf (the thesis's disk element), whatever its size.
    let card = |leaf: usize| triangles[leaf].iter().any(|(_, t)| t.is_some());
    let large = |leaf: usize| {
        card(leaf) && frames[leaf].is_some_and(|(_, lo, hi)| (hi - lo).max_element() > side)
    };
    if !(0..geo.leaves.len()).any(large) {
        return None;
    }

    // Rebuild the leaf part: the bark's vertices (first) stay; each new leaf gets its own.
    let bark = geo.bark_vertex_count();
    let mut out = SpeciesGeometry {
        vertices: geo.vertices[..bark].to_vec(),
        bark_indices: geo.bark_indices.clone(),
        bark_colour: geo.bark_colour.clone(),
        file_leaf_optics: geo.file_leaf_optics,
        ..Default::default()
    };
    let mut runs = TextureRuns::default();
    let mut coverage = super::mesh::Coverage::default();
    // A kept leaf's vertices, old index → new (its vertices belong to it alone).
    let mut kept = std::collections::HashMap::new();
    for (leaf, list) in triangles.iter().enumerate() {
        let original = geo.leaves[leaf];
        let (f, lo, hi) = match frames[leaf] {
            Some(f) if large(leaf) => f,
            _ => {
                keep_whole(geo, original, list, (&mut out, &mut runs), &mut kept);
                continue;
            }
        };
        let cells = ((hi - lo) / side).ceil().max(DVec2::ONE);
        let (nu, nv) = (cells.x as usize, cells.y as usize);
        let step = (hi - lo) / cells;
        for cv in 0..nv {
            for cu in 0..nu {
                // A line between two cells is the same number for both (no crack, no overlap).
                let line = |k: usize, axis: usize| lo[axis] + k as f64 * step[axis];
                let (u0, v0) = (line(cu, 0), line(cv, 1));
                let (u1, v1) = (line(cu + 1, 0), line(cv + 1, 1));
                let id = out.leaves.len() as u32;
                let mut piece_sum = CellLeaf::default();
                for (tri, texture) in list {
                    let poly: Vec<Corner> = tri
                        .iter()
                        .map(|&i| {
                            let v = geo.vertices[i as usize];
                            let position = Vec3::from(v.position).as_dvec3();
                            Corner {
                                plane: project(position, f),
                                position,
                                uv: glam::Vec2::from(v.uv).as_dvec2(),
                            }
                        })
                        .collect();
                    let poly = clip_to_cell(poly, (cu, cv), (nu, nv), ([u0, u1], [v0, v1]));
                    for k in 1..poly.len().saturating_sub(1) {
                        let c = [poly[0], poly[k], poly[k + 1]];
                        let a = 0.5
                            * (c[1].position - c[0].position)
                                .cross(c[2].position - c[0].position)
                                .length();
                        if !(a.is_finite() && a >= MIN_PIECE_AREA) {
                            continue;
                        }
                        // The pieces' texture coordinates on a grid of 2⁻¹⁶ (under a
                        // hundredth of a texel of any mask sylva holds): equal cards cut alike
                        // then give bit-equal pieces, whose coverage is integrated once.
                        let uv = c.map(|q| (q.uv * UV_GRID).round() / UV_GRID);
                        let (fraction, bary) =
                            coverage.of(textures, *texture, uv.map(|q| q.as_vec2().to_array()));
                        piece_sum.add(&c, a, fraction, bary);
                        let base = out.vertices.len() as u32;
                        for (q, uv) in c.iter().zip(uv) {
                            out.vertices.push(Vertex {
                                position: q.position.as_vec3().to_array(),
                                leaf: id,
                                normal: original.normal.to_array(),
                                uv: uv.as_vec2().to_array(),
                            });
                        }
                        runs.push(*texture, [base, base + 1, base + 2]);
                    }
                }
                if let Some(leaf) = piece_sum.leaf(original.normal) {
                    out.leaves.push(leaf);
                }
            }
        }
    }
    runs.write_into(&mut out);
    debug_assert!(out.vertices[..bark].iter().all(|v| v.leaf == BARK));
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One leaf: a `w × h` quad in the y = 1 plane (normal +Y), uv (0, 0) → (1, 1) across it,
    /// two triangles, cut by texture 0 when `textured`; and one bark triangle.
    fn card(w: f32, h: f32, textured: bool) -> SpeciesGeometry {
        let bark = |p: [f32; 3]| Vertex {
            position: p,
            leaf: BARK,
            normal: [1.0, 0.0, 0.0],
            uv: [0.0; 2],
        };
        let leaf = |x: f32, z: f32| Vertex {
            position: [x, 1.0, z],
            leaf: 0,
            normal: [0.0, 1.0, 0.0],
            uv: [x / w, z / h],
        };
        SpeciesGeometry {
            vertices: vec![
                bark([0.0, 0.0, 0.0]),
                bark([0.0, 1.0, 0.0]),
                bark([0.0, 0.0, 0.1]),
                leaf(0.0, 0.0),
                leaf(0.0, h),
                leaf(w, h),
                leaf(w, 0.0),
            ],
            bark_indices: vec![0, 1, 2],
            leaf_indices: vec![3, 4, 5, 3, 5, 6],
            leaves: vec![LocalLeaf {
                centre: Vec3::new(w / 2.0, 1.0, h / 2.0),
                normal: Vec3::Y,
                area: w * h,
            }],
            // Texture 0: `quarter()`; texture 1: opaque everywhere (a card all leaf).
            leaf_alpha: vec![AlphaRun {
                indices: 0..6,
                texture: Some(if textured { 0 } else { 1 }),
            }],
            ..Default::default()
        }
    }

    /// An 8 × 8 mask opaque where `x < 2` (the first quarter of u).
    fn quarter() -> LeafTexture {
        LeafTexture {
            size: 8,
            alpha: (0..64).map(|i| if i % 8 < 2 { 255 } else { 0 }).collect(),
            colour: None,
        }
    }

    /// The cards' textures: `quarter()`, then one opaque everywhere.
    fn textures() -> Vec<LeafTexture> {
        vec![
            quarter(),
            LeafTexture {
                size: 1,
                alpha: vec![255],
                colour: None,
            },
        ]
    }

    /// An uncut leaf is one leaf whatever its size.
    #[test]
    fn uncut_leaves_stay_whole() {
        let mut geo = card(2.0, 1.0, false);
        geo.leaf_alpha[0].texture = None;
        assert!(split_large_leaves(&geo, &[], 0.5).is_none());
    }

    fn triangle_area(geo: &SpeciesGeometry, t: &[u32]) -> f64 {
        let p =
            [t[0], t[1], t[2]].map(|i| Vec3::from(geo.vertices[i as usize].position).as_dvec3());
        0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
    }

    /// A 2 m × 1 m opaque card cut at 0.5 m: 4 × 2 leaves of 0.25 m², each centred on its
    /// cell, the triangles' area kept (2 m²), the normal kept, the bark untouched, one run.
    #[test]
    fn an_opaque_card_is_cut_into_its_cells() {
        let geo = card(2.0, 1.0, false);
        let cut = split_large_leaves(&geo, &textures(), 0.5).expect("cut");
        assert_eq!(cut.leaves.len(), 8);
        assert_eq!(&cut.vertices[..3], &geo.vertices[..3]);
        assert_eq!(cut.bark_indices, geo.bark_indices);
        let total: f64 = cut
            .leaf_indices
            .chunks_exact(3)
            .map(|t| triangle_area(&cut, t))
            .sum();
        assert!((total - 2.0).abs() < 1e-6, "{total}");
        let mut centres: Vec<(i32, i32)> = cut
            .leaves
            .iter()
            .map(|l| {
                assert!((l.area - 0.25).abs() < 1e-6, "{l:?}");
                assert_eq!(l.normal, Vec3::Y);
                assert!((l.centre.y - 1.0).abs() < 1e-6);
                // The centres of the 0.5 m cells: x = 0.25 + 0.5 i, z = 0.25 + 0.5 j.
                let (i, j) = ((l.centre.x - 0.25) / 0.5, (l.centre.z - 0.25) / 0.5);
                assert!(
                    (i - i.round()).abs() < 1e-5 && (j - j.round()).abs() < 1e-5,
                    "{l:?}"
                );
                (i.round() as i32, j.round() as i32)
            })
            .collect();
        centres.sort();
        let want: Vec<(i32, i32)> = (0..4).flat_map(|i| (0..2).map(move |j| (i, j))).collect();
        assert_eq!(centres, want);
        // Every triangle of a leaf lies in its cell.
        for t in cut.leaf_indices.chunks_exact(3) {
            let leaf = cut.leaves[cut.vertices[t[0] as usize].leaf as usize];
            for &i in t {
                let p = Vec3::from(cut.vertices[i as usize].position);
                assert!(
                    (p.x - leaf.centre.x).abs() <= 0.25 + 1e-5
                        && (p.z - leaf.centre.z).abs() <= 0.25 + 1e-5
                );
            }
        }
        assert_eq!(cut.leaf_alpha.len(), 1);
        assert_eq!(cut.leaf_alpha[0].indices, 0..cut.leaf_indices.len() as u32);
    }

    /// A textured 2 m card opaque over its first quarter of u, cut at 1 m: the two cells at
    /// x < 1 carry all the opaque area (0.5 m² each, centred at x = 0.25), the other two none;
    /// the interpolated texture coordinates give the cells the same sum as the uncut card.
    #[test]
    fn a_cards_pieces_carry_their_own_opaque_area() {
        let geo = card(2.0, 2.0, true);
        let cut = split_large_leaves(&geo, &textures(), 1.0).expect("cut");
        assert_eq!(cut.leaves.len(), 4);
        let total: f32 = cut.leaves.iter().map(|l| l.area).sum();
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        for l in &cut.leaves {
            if l.centre.x < 1.0 {
                assert!(
                    (l.area - 0.5).abs() < 1e-5 && (l.centre.x - 0.25).abs() < 1e-5,
                    "{l:?}"
                );
            } else {
                assert_eq!(l.area, 0.0, "{l:?}");
            }
        }
        assert!(cut.alpha_tested());
    }

    /// Nothing to cut: a leaf no larger than the cells, or no usable side.
    #[test]
    fn small_leaves_stay_whole() {
        let geo = card(0.4, 0.3, false);
        assert!(split_large_leaves(&geo, &textures(), 0.5).is_none());
        assert!(split_large_leaves(&geo, &textures(), 0.0).is_none());
        assert!(split_large_leaves(&geo, &textures(), f64::NAN).is_none());
    }

    /// A σ far below the leaf: the cells grow until the cut makes at most the budget's leaves
    /// (one leaf → at most [`MIN_LEAF_BUDGET`] = 64 × 64).
    #[test]
    fn the_cut_is_bounded() {
        let geo = card(1.0, 1.0, false);
        let side = cell_side(&geo, 1e-4);
        assert!((1.0 / 64.0..1.0 / 63.0).contains(&side), "{side}");
        let cut = split_large_leaves(&geo, &textures(), side).expect("cut");
        assert_eq!(cut.leaves.len(), MIN_LEAF_BUDGET);
        assert_eq!(cell_side(&geo, 0.1), 0.1);
    }
}
