//! Triangles to a species (the OBJ and glTF loaders' common part): leaf triangles grouped into
//! leaves, the others bark (the rules are in `obj.rs`'s module documentation).

use super::{AlphaRun, LeafTexture, LocalLeaf, SpeciesGeometry, Vertex, BARK};
use crate::scene::LeafMaterials;
use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// Leaf triangles with a smaller area (m², after scaling) are degenerate.
pub(super) const MIN_LEAF_AREA: f64 = 1e-12;

/// The error of a file none of whose triangles uses a leaf material, `found` listing the
/// materials it has.
pub(super) fn no_leaves(leaf_material: &LeafMaterials, found: &str) -> String {
    let hint = match leaf_material {
        LeafMaterials::AlphaMapped => {
            "; name the leaves' material(s) with `species.leaf_material` (a name, a pattern with `*`, or a list)"
        }
        LeafMaterials::Named(_) => "",
    };
    format!(
        "no triangles use {}; materials found: {found}{hint}",
        leaf_material.describe()
    )
}

/// The species of `mesh`'s triangles `leaf_tris` (leaves) and `bark_tris` (bark); a warning in
/// `warnings` (naming `file`) for skipped degenerate leaf triangles; an error when every leaf
/// triangle is degenerate.
pub(super) fn species(
    mesh: &Gathered,
    leaf_tris: &[LeafTriangle],
    textures: Vec<LeafTexture>,
    bark_tris: &[BarkTriangle],
    file: &str,
    warnings: &mut Vec<String>,
) -> Result<SpeciesGeometry, String> {
    let mut geo = SpeciesGeometry {
        textures,
        ..Default::default()
    };
    add_bark(&mut geo, mesh, bark_tris);
    let skipped = add_leaves(&mut geo, mesh, leaf_tris)?;
    if skipped > 0 {
        warnings.push(format!(
            "{file}: skipped {skipped} degenerate leaf triangle{} (area below {MIN_LEAF_AREA:e} m² \
             or not finite) of {}",
            if skipped == 1 { "" } else { "s" },
            leaf_tris.len()
        ));
    }
    Ok(geo)
}

/// A bark triangle (indices into [`Gathered`]) and its colour texture (an index into the
/// species' `textures`), if any.
#[derive(Debug, Clone, Copy)]
pub(super) struct BarkTriangle {
    pub corners: [usize; 3],
    pub texture: Option<u32>,
}

/// A leaf triangle (indices into [`Gathered`]) and the alpha texture that cuts it (an index
/// into the species' `textures`), if any.
#[derive(Debug, Clone, Copy)]
pub(super) struct LeafTriangle {
    pub corners: [usize; 3],
    pub texture: Option<u32>,
}

/// All meshes of a file, concatenated (positions already scaled and turned Y up).
#[derive(Default)]
pub(super) struct Gathered {
    pub positions: Vec<DVec3>,
    /// Bit patterns of the raw coordinates (−0 folded onto +0), for merging equal positions.
    pub keys: Vec<[u32; 3]>,
    /// The file's unit normal at each vertex, where it has a usable one.
    pub normals: Vec<Option<DVec3>>,
    pub uvs: Vec<[f32; 2]>,
}

impl Gathered {
    /// Twice the area times the unit normal: `(b − a) × (c − a)`.
    fn cross(&self, t: [usize; 3]) -> DVec3 {
        let [a, b, c] = t.map(|i| self.positions[i]);
        (b - a).cross(c - a)
    }
}

fn vertex(p: DVec3, normal: Vec3, leaf: u32, uv: [f32; 2]) -> Vertex {
    Vertex {
        position: p.as_vec3().to_array(),
        leaf,
        normal: normal.to_array(),
        uv,
    }
}

/// Bark: vertices with usable file normals are shared; a triangle lacking one gets three vertices
/// of its own with its face normal (+Y for a degenerate triangle). The triangles of one colour
/// texture make one run of `bark_colour` (none when no bark triangle has a texture).
fn add_bark(geo: &mut SpeciesGeometry, mesh: &Gathered, tris: &[BarkTriangle]) {
    let mut tris = tris.to_vec();
    tris.sort_by_key(|t| t.texture.map_or(0, |k| k as u64 + 1));
    if tris.iter().any(|t| t.texture.is_some()) {
        for t in &tris {
            let start = geo.bark_colour.last().map_or(0, |r| r.indices.end);
            match geo.bark_colour.last_mut() {
                Some(run) if run.texture == t.texture => run.indices.end += 3,
                _ => geo.bark_colour.push(AlphaRun {
                    indices: start..start + 3,
                    texture: t.texture,
                }),
            }
        }
    }
    let mut shared: HashMap<usize, u32> = HashMap::new();
    for t in tris.iter().map(|t| t.corners) {
        if t.iter().all(|&i| mesh.normals[i].is_some()) {
            for i in t {
                let k = *shared.entry(i).or_insert_with(|| {
                    let n = mesh.normals[i].unwrap_or(DVec3::Y).as_vec3();
                    geo.vertices.push(vertex(
                        mesh.positions[i],
                        n.normalize_or(Vec3::Y),
                        BARK,
                        mesh.uvs[i],
                    ));
                    geo.vertices.len() as u32 - 1
                });
                geo.bark_indices.push(k);
            }
        } else {
            let n = mesh.cross(t).as_vec3().try_normalize().unwrap_or(Vec3::Y);
            for i in t {
                geo.bark_indices.push(geo.vertices.len() as u32);
                geo.vertices
                    .push(vertex(mesh.positions[i], n, BARK, mesh.uvs[i]));
            }
        }
    }
}

/// The opaque fraction of leaf triangles and the barycentric centroid of their opaque part
/// ([`LeafTexture::triangle_coverage`]; the whole triangle without a texture). Cards repeat their
/// texture coordinates: each distinct (texture, uv) triangle is integrated once.
#[derive(Default)]
pub(super) struct Coverage(HashMap<(u32, [u32; 6]), (f64, [f64; 3])>);

impl Coverage {
    /// The coverage of a triangle with texture coordinates `uv` by `textures[texture]`.
    pub fn of(
        &mut self,
        textures: &[LeafTexture],
        texture: Option<u32>,
        uv: [[f32; 2]; 3],
    ) -> (f64, [f64; 3]) {
        let Some(k) = texture else {
            return (1.0, [1.0 / 3.0; 3]);
        };
        let key = (k, [0, 1, 2, 3, 4, 5].map(|j| uv[j / 2][j % 2].to_bits()));
        *self
            .0
            .entry(key)
            .or_insert_with(|| textures[k as usize].triangle_coverage(uv))
    }
}

/// Union–find over vertex ids, with path halving.
struct Sets(Vec<usize>);

impl Sets {
    fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
}

/// Per-leaf sums while grouping: the geometric area and centroid, the opaque (alpha-cut) area
/// and its centroid, the normals.
struct LeafSum {
    area: f64,
    weighted_centre: DVec3,
    opaque_area: f64,
    opaque_centre: DVec3,
    cross_sum: DVec3,
    largest: (f64, DVec3),
}

impl LeafSum {
    /// The leaf's normal: its triangles' summed cross product, or its largest triangle's when
    /// they nearly cancel (|Σ cross| is at most 2·area; "nearly" is relative to that).
    fn normal(&self) -> Vec3 {
        let n = if self.cross_sum.length() > 1e-6 * 2.0 * self.area {
            self.cross_sum.normalize()
        } else {
            self.largest.1
        };
        n.as_vec3().try_normalize().unwrap_or(Vec3::Y)
    }

    /// The leaf at the centre of its opaque part; a leaf wholly cut away keeps its geometric
    /// centre (and no area).
    fn leaf(&self, normal: Vec3) -> LocalLeaf {
        LocalLeaf {
            centre: if self.opaque_area > 0.0 {
                self.opaque_centre / self.opaque_area
            } else {
                self.weighted_centre / self.area
            }
            .as_vec3(),
            normal,
            area: self.opaque_area as f32,
        }
    }
}

/// The triangles of `indices` (whole triangles) into the `n` vertices a loader gathered from
/// `offset`, each turned when `mirrored`; an index past the `n` vertices is an error.
pub fn triangles(
    indices: &[u32],
    offset: usize,
    n: usize,
    mirrored: bool,
) -> Result<Vec<[usize; 3]>, String> {
    indices
        .chunks_exact(3)
        .map(|t| {
            let mut tri = [0usize; 3];
            for (slot, &i) in tri.iter_mut().zip(t) {
                if i as usize >= n {
                    return Err(format!("face vertex index {i} out of range ({n} vertices)"));
                }
                *slot = offset + i as usize;
            }
            if mirrored {
                tri.swap(1, 2);
            }
            Ok(tri)
        })
        .collect()
}

/// A leaf triangle of non-zero area: its corners, cross product, area and texture.
type GoodTriangle = ([usize; 3], DVec3, f64, Option<u32>);

/// The leaf triangles without the degenerate ones (dropped first, so that they neither make
/// leaves nor join two), those of one texture together: one run (one draw) per texture.
fn good_triangles(mesh: &Gathered, tris: &[LeafTriangle]) -> Vec<GoodTriangle> {
    let mut good: Vec<GoodTriangle> = Vec::with_capacity(tris.len());
    for tri in tris {
        let t = tri.corners;
        let cross = mesh.cross(t);
        let area = 0.5 * cross.length();
        if area.is_finite() && area >= MIN_LEAF_AREA {
            good.push((t, cross, area, tri.texture));
        }
    }
    good.sort_by_key(|g| g.3.map_or(0, |k| k as u64 + 1));
    good
}

/// Leaves from the leaf triangles; returns how many degenerate triangles were skipped.
fn add_leaves(
    geo: &mut SpeciesGeometry,
    mesh: &Gathered,
    tris: &[LeafTriangle],
) -> Result<usize, String> {
    let good = good_triangles(mesh, tris);
    let skipped = tris.len() - good.len();
    if good.is_empty() {
        return Err(format!(
            "all {} triangles with the leaf material are degenerate (area below {MIN_LEAF_AREA:e} \
             m² or not finite)",
            tris.len()
        ));
    }

    // Merge vertices at identical positions, then connect each triangle's corners.
    let n = mesh.positions.len();
    let mut canonical = vec![usize::MAX; n];
    let mut by_position: HashMap<[u32; 3], usize> = HashMap::new();
    let mut sets = Sets((0..n).collect());
    for (t, _, _, _) in &good {
        for &i in t {
            if canonical[i] == usize::MAX {
                canonical[i] = *by_position.entry(mesh.keys[i]).or_insert(i);
            }
        }
        sets.union(canonical[t[0]], canonical[t[1]]);
        sets.union(canonical[t[0]], canonical[t[2]]);
    }

    let mut coverage = Coverage::default();
    // Leaves are numbered in the order of their first triangle.
    let mut leaf_of_root: HashMap<usize, u32> = HashMap::new();
    let mut sums: Vec<LeafSum> = Vec::new();
    let mut tri_leaf = Vec::with_capacity(good.len());
    for (t, cross, area, texture) in &good {
        let root = sets.find(canonical[t[0]]);
        let next = sums.len();
        let leaf = *leaf_of_root.entry(root).or_insert(next as u32);
        if leaf as usize == next {
            if next >= BARK as usize {
                return Err("too many leaves (more than 2^32 − 1)".into());
            }
            sums.push(LeafSum {
                area: 0.0,
                weighted_centre: DVec3::ZERO,
                opaque_area: 0.0,
                opaque_centre: DVec3::ZERO,
                cross_sum: DVec3::ZERO,
                largest: (0.0, DVec3::Y),
            });
        }
        let s = &mut sums[leaf as usize];
        let corners = t.map(|i| mesh.positions[i]);
        let centroid = corners.iter().sum::<DVec3>() / 3.0;
        s.area += area;
        s.weighted_centre += centroid * *area;
        // The opaque part of a cut triangle: its coverage of the texture over the triangle's
        // uv footprint, at the centroid of that part (docs/assets.md "Leaf cards").
        let (fraction, bary) = coverage.of(&geo.textures, *texture, t.map(|i| mesh.uvs[i]));
        let opaque_centroid = corners[0] * bary[0] + corners[1] * bary[1] + corners[2] * bary[2];
        s.opaque_area += area * fraction;
        s.opaque_centre += opaque_centroid * (area * fraction);
        s.cross_sum += *cross;
        if *area > s.largest.0 {
            s.largest = (*area, *cross / (2.0 * area));
        }
        tri_leaf.push(leaf);
    }

    let normals: Vec<Vec3> = sums.iter().map(LeafSum::normal).collect();
    geo.leaves
        .extend(sums.iter().zip(&normals).map(|(s, &normal)| s.leaf(normal)));

    // Each merged vertex belongs to exactly one leaf, so one leaf vertex per merged vertex.
    let mut emitted = vec![u32::MAX; n];
    for ((t, _, _, texture), &leaf) in good.iter().zip(&tri_leaf) {
        let at = geo.leaf_indices.len() as u32;
        match geo.leaf_alpha.last_mut() {
            Some(run) if run.texture == *texture => run.indices.end = at + 3,
            _ => geo.leaf_alpha.push(AlphaRun {
                indices: at..at + 3,
                texture: *texture,
            }),
        }
        for &i in t {
            let c = canonical[i];
            if emitted[c] == u32::MAX {
                emitted[c] = geo.vertices.len() as u32;
                geo.vertices.push(vertex(
                    mesh.positions[c],
                    normals[leaf as usize],
                    leaf,
                    mesh.uvs[c],
                ));
            }
            geo.leaf_indices.push(emitted[c]);
        }
    }
    Ok(skipped)
}
