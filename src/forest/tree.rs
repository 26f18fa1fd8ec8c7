//! Procedural trees: a branch skeleton meshed as tapered cylinders, and alpha-tested leaf quads.
//!
//! Everything is in tree-local space: Y up, the base of the trunk at the origin, metres. A tree is
//! grown in three steps, all drawn from one `Pcg64` seeded with the species seed, so that a seed
//! always gives the same tree:
//!
//! 1. the *skeleton*: branches as polylines with a radius per node, plus the *leaf sites* — the
//!    twig segments that carry leaves, each with a spread (how far from the twig axis a petiole may
//!    sit) and a weight (its share of the leaves);
//! 2. the *bark*: every branch becomes a tapered tube (8 sides for the trunk, 5–6 for branches),
//!    closed at its tip by a small cone, with outward normals and counter-clockwise winding seen
//!    from outside;
//! 3. the *leaves*: exactly the requested number of quads, each with its petiole near a point of a
//!    leaf site, facing mostly outward and upward with a broad spread of angles.
//!
//! Two shapes are grown: [`TreeShape::Broadleaf`] (a trunk to ~40 % of the height that forks into
//! 3–5 limbs, two more levels of branching — branches, then twigs grown toward the outer shell of
//! the crown — and leaves in a rounded, roughly ellipsoidal crown about 0.7 × height across) and [`TreeShape::Conifer`] (a straight stem to the full height with whorls
//! of near-horizontal, drooping branches whose length falls linearly toward the top: a cone).
//! The bark is a few thousand triangles whatever the leaf count (≈ 2.7k broadleaf, ≈ 4k conifer);
//! the leaves cost O(count) (50k leaves: ~30 ms in release).
//!
//! # Leaf quads
//!
//! A leaf of length `ℓ = leaf_size` and width `0.6 ℓ` is a quad of four vertices with uv
//! `(0,0) (1,0) (1,1) (0,1)`: `v` runs along the leaf from the petiole (`v = 0`) to the tip
//! (`v = 1`), `u` across it, left to right seen from the front. Its two triangles wind
//! counter-clockwise seen from the front face, whose unit normal all four vertices carry, together
//! with the leaf's index. [`LocalLeaf::area`] is `ℓ · 0.6 ℓ · coverage`, the visible part of the
//! quad once the [leaf texture](super::LeafTexture) has cut it out.

use super::{AlphaRun, LeafTexture, LocalLeaf, SpeciesGeometry, Vertex, BARK};
use crate::random::Draw;
use crate::scene::TreeShape;
use glam::{DQuat, DVec3};
use rand::SeedableRng;
use rand_pcg::Pcg64;
use std::f64::consts::{PI, TAU};

/// Leaf width as a fraction of its length.
const LEAF_ASPECT: f64 = 0.6;

/// Grows one species: bark and `leaves` leaf quads (see the module documentation).
///
/// `height` and `leaf_size` are in metres; `coverage` is the leaf texture's opaque fraction, used
/// for the leaves' visible area. Non-finite or non-positive sizes (which the scene validator never
/// lets through) fall back to 1 m so that the output stays finite.
pub(super) fn generate(
    shape: TreeShape,
    seed: u64,
    height: f64,
    leaves: u32,
    leaf_size: f64,
    coverage: f32,
) -> SpeciesGeometry {
    let height = sane_length(height);
    let leaf_size = sane_length(leaf_size);
    let coverage = if coverage.is_finite() {
        coverage.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let mut rng = Pcg64::seed_from_u64(seed);
    let skeleton = match shape {
        TreeShape::Broadleaf => broadleaf(&mut rng, height, leaf_size),
        TreeShape::Conifer => conifer(&mut rng, height, leaf_size),
    };

    let mut geo = SpeciesGeometry::default();
    let bark_vertices: usize = skeleton
        .branches
        .iter()
        .map(|b| b.points.len() * b.sides as usize + 1)
        .sum();
    geo.vertices
        .reserve_exact(bark_vertices + 4 * leaves as usize);
    geo.leaf_indices.reserve_exact(6 * leaves as usize);
    geo.leaves.reserve_exact(leaves as usize);
    for branch in &skeleton.branches {
        mesh_branch(&mut geo, branch);
    }
    grow_leaves(&mut rng, &mut geo, &skeleton, leaves, leaf_size, coverage);
    // Every leaf quad is cut by the procedural leaf texture.
    geo.leaf_alpha = vec![AlphaRun {
        indices: 0..geo.leaf_indices.len() as u32,
        texture: Some(0),
    }];
    geo.textures = vec![LeafTexture::generate()];
    geo
}

fn sane_length(x: f64) -> f64 {
    if x.is_finite() && x > 0.0 {
        x
    } else {
        1.0
    }
}

/// One branch: a polyline of axis points, a radius per point, meshed with `sides` sides.
struct Branch {
    points: Vec<DVec3>,
    radii: Vec<f64>,
    sides: u32,
}

impl Branch {
    /// Point, radius and segment direction at parameter `t ∈ [0,1]` (uniform per segment).
    fn at(&self, t: f64) -> (DVec3, f64, DVec3) {
        let segments = self.points.len() - 1;
        let x = t.clamp(0.0, 1.0) * segments as f64;
        let i = (x.floor() as usize).min(segments - 1);
        let f = x - i as f64;
        let (a, b) = (self.points[i], self.points[i + 1]);
        let dir = (b - a).normalize_or(DVec3::Y);
        (
            a.lerp(b, f),
            self.radii[i] + (self.radii[i + 1] - self.radii[i]) * f,
            dir,
        )
    }
}

/// A twig segment that carries leaves.
struct LeafSite {
    a: DVec3,
    b: DVec3,
    /// Greatest distance of a petiole from the segment.
    spread: f64,
    /// Relative share of the leaves.
    weight: f64,
}

/// Which way "outward" is for a leaf at a point.
enum Outward {
    /// Along the normal of the crown ellipsoid (centre, radii).
    Ellipsoid(DVec3, DVec3),
    /// Horizontally away from the stem (the Y axis).
    Axis,
}

impl Outward {
    fn at(&self, p: DVec3) -> DVec3 {
        match self {
            Outward::Ellipsoid(c, r) => ((p - *c) / (*r * *r)).normalize_or(DVec3::Y),
            Outward::Axis => DVec3::new(p.x, 0.0, p.z).normalize_or(DVec3::X),
        }
    }
}

/// How leaves are oriented: weights of the terms summed into the normal and the length direction.
struct LeafStyle {
    outward: Outward,
    /// Normal = normalize(n_out·outward + n_up·Y + n_rand·random unit vector).
    n_out: f64,
    n_up: f64,
    n_rand: f64,
    /// Length direction, before projection onto the leaf plane: d_along·twig direction +
    /// d_offset·(petiole offset direction) + d_out·outward + d_rand·random unit vector.
    d_along: f64,
    d_offset: f64,
    d_out: f64,
    d_rand: f64,
}

struct Skeleton {
    branches: Vec<Branch>,
    sites: Vec<LeafSite>,
    style: LeafStyle,
}

fn random_unit(rng: &mut Pcg64) -> DVec3 {
    let z: f64 = rng.uniform_inclusive(-1.0..=1.0);
    let phi = rng.uniform(0.0..TAU);
    let s = (1.0 - z * z).max(0.0).sqrt();
    DVec3::new(s * phi.cos(), z, s * phi.sin())
}

/// A unit vector perpendicular to unit `d`, in a random direction.
fn random_perpendicular(rng: &mut Pcg64, d: DVec3) -> DVec3 {
    let r = random_unit(rng);
    let p = d.cross(r);
    if p.length_squared() > 1e-8 {
        p.normalize()
    } else {
        d.any_orthonormal_vector()
    }
}

/// `d` tilted by `angle` radians toward a random perpendicular direction.
fn deviate(rng: &mut Pcg64, d: DVec3, angle: f64) -> DVec3 {
    let axis = random_perpendicular(rng, d);
    (DQuat::from_axis_angle(axis, angle) * d).normalize_or(d)
}

/// Distance from `p` along unit `d` to the surface of the ellipsoid (centre `c`, radii `r`);
/// 0 when `p` is outside and the ray leaves at once or misses.
fn to_ellipsoid_surface(p: DVec3, d: DVec3, c: DVec3, r: DVec3) -> f64 {
    let q = (p - c) / r;
    let e = d / r;
    let a = e.length_squared();
    let b = 2.0 * q.dot(e);
    let cc = q.length_squared() - 1.0;
    let disc = b * b - 4.0 * a * cc;
    if disc < 0.0 || a <= 0.0 {
        return 0.0;
    }
    ((-b + disc.sqrt()) / (2.0 * a)).max(0.0)
}

/// A polyline branch from `start` along `dir`, `segments` segments, with a small random wobble,
/// radius tapering linearly from `r0` to `r1`.
#[allow(clippy::too_many_arguments)]
fn straight_branch(
    rng: &mut Pcg64,
    start: DVec3,
    dir: DVec3,
    length: f64,
    segments: usize,
    r0: f64,
    r1: f64,
    wobble: f64,
    sides: u32,
) -> Branch {
    let mut points = Vec::with_capacity(segments + 1);
    let mut radii = Vec::with_capacity(segments + 1);
    points.push(start);
    radii.push(r0);
    for k in 1..=segments {
        let f = k as f64 / segments as f64;
        let off = random_perpendicular(rng, dir) * (wobble * length * rng.uniform(0.0..1.0));
        points.push(start + dir * (length * f) + off);
        radii.push(r0 + (r1 - r0) * f);
    }
    Branch {
        points,
        radii,
        sides,
    }
}

/// The oak's trunk up to its fork: the branch, the fork's point and direction, and the radius
/// there.
fn broadleaf_trunk(rng: &mut Pcg64, h: f64) -> (Branch, DVec3, DVec3, f64) {
    // Trunk: a vertical first segment (so the base ring lies flat on the ground), then a gentle
    // random bend up to the fork; slightly flared base.
    let fork_y = h * rng.uniform(0.35..0.45);
    let r0 = 0.03 * h;
    let r_fork = 0.72 * r0;
    let bend_phi = rng.uniform(0.0..TAU);
    let bend = DVec3::new(bend_phi.cos(), 0.0, bend_phi.sin()) * (0.03 * h * rng.uniform(0.3..1.0));
    let fractions = [0.0, 0.12, 0.4, 0.7, 1.0];
    let trunk_pts: Vec<DVec3> = fractions
        .iter()
        .map(|&f: &f64| {
            let g = ((f - 0.12) / 0.88).max(0.0);
            DVec3::new(0.0, fork_y * f, 0.0) + bend * (g * g)
        })
        .collect();
    let trunk_r: Vec<f64> = fractions
        .iter()
        .map(|&f| (r0 + (r_fork - r0) * f) * if f == 0.0 { 1.2 } else { 1.0 })
        .collect();
    let fork = trunk_pts[4];
    let trunk_dir = (trunk_pts[4] - trunk_pts[3]).normalize_or(DVec3::Y);
    let trunk = Branch {
        points: trunk_pts,
        radii: trunk_r,
        sides: 8,
    };
    (trunk, fork, trunk_dir, r_fork)
}

/// Oak-like tree: forked trunk, limbs, branches, twigs; leaves in an ellipsoidal crown.
///
/// Limbs and branches grow outward, each stopping short of the crown ellipsoid; the twigs are then
/// grown the other way round, from target points spread through the outer shell of the crown back
/// to the nearest branch point, so that the leaves fill a rounded crown evenly.
fn broadleaf(rng: &mut Pcg64, h: f64, leaf_size: f64) -> Skeleton {
    // Crown ellipsoid: ~0.7 h across, from ~0.28 h to the top.
    let centre = DVec3::new(0.0, 0.64 * h, 0.0);
    let radii = DVec3::new(0.35 * h, 0.36 * h, 0.35 * h);
    let outward = |p: DVec3| Outward::Ellipsoid(centre, radii).at(p);
    let mut branches = Vec::new();
    let mut sites = Vec::new();
    // Points twigs may grow from: (position, radius there).
    let mut anchors: Vec<(DVec3, f64)> = Vec::new();

    let (trunk, fork, trunk_dir, r_fork) = broadleaf_trunk(rng, h);
    branches.push(trunk);

    // Main limbs, spread evenly around the trunk.
    let n_limbs = rng.integer(3..=5);
    let phase = rng.uniform(0.0..TAU);
    let r_limb = 1.3 * r_fork / (n_limbs as f64).sqrt();
    for i in 0..n_limbs {
        let step = TAU / n_limbs as f64;
        let phi = phase + step * i as f64 + rng.uniform(-0.25..0.25) * step;
        let theta = rng.uniform(25.0f64..55.0).to_radians();
        let dir = (DVec3::new(
            theta.sin() * phi.cos(),
            theta.cos(),
            theta.sin() * phi.sin(),
        ) + 0.3 * trunk_dir)
            .normalize();
        let reach = to_ellipsoid_surface(fork, dir, centre, radii);
        let len = (rng.uniform(0.55..0.7) * reach).max(0.1 * h);
        let limb = straight_branch(rng, fork, dir, len, 3, r_limb, 0.45 * r_limb, 0.025, 6);
        for t in [0.6, 0.8, 1.0] {
            let (p, r, _) = limb.at(t);
            anchors.push((p, r));
        }

        // Branches off the limb; the last one continues it from its tip.
        let n_br = rng.integer(3..=5);
        for j in 0..n_br {
            let t = if j + 1 == n_br {
                1.0
            } else {
                rng.uniform(0.35..0.95)
            };
            let (p, r_parent, pdir) = limb.at(t);
            let angle = rng.uniform(30.0f64..60.0).to_radians();
            let mut d = deviate(rng, pdir, angle);
            d = (d + 0.4 * outward(p)).normalize_or(pdir);
            if d.y < -0.3 {
                d = DVec3::new(d.x, -0.3, d.z).normalize_or(DVec3::Y);
            }
            let reach = to_ellipsoid_surface(p, d, centre, radii);
            let len = (rng.uniform(0.5..0.75) * reach).clamp(0.06 * h, 0.9 * len);
            let r_br = 0.65 * r_parent;
            let branch = straight_branch(rng, p, d, len, 2, r_br, 0.4 * r_br, 0.04, 6);
            for t in [0.3, 0.55, 0.8, 1.0] {
                let (p, r, _) = branch.at(t);
                anchors.push((p, r));
            }
            let (mid, _, _) = branch.at(0.5);
            sites.push(LeafSite {
                a: mid,
                b: *branch.points.last().unwrap(),
                spread: 0.1 * len + leaf_size,
                weight: 0.25 * len,
            });
            branches.push(branch);
        }
        branches.push(limb);
    }

    // Twigs: from target points in the crown's outer shell back to the nearest anchor.
    let n_twigs = rng.integer(110..=140);
    for _ in 0..n_twigs {
        let mut u = random_unit(rng);
        if u.y < -0.55 {
            // A flatter underside.
            u = DVec3::new(u.x, -0.55, u.z).normalize_or(DVec3::NEG_Y);
        }
        let target = centre + radii * u * rng.uniform(0.62..0.95);
        let (p, r_parent) = anchors
            .iter()
            .copied()
            .min_by(|a, b| {
                a.0.distance_squared(target)
                    .total_cmp(&b.0.distance_squared(target))
            })
            .unwrap_or((fork, r_fork));
        let (d, len) = match (target - p).try_normalize() {
            Some(d) if p.distance(target) > 0.03 * h => (d, p.distance(target)),
            _ => (outward(p), 0.03 * h),
        };
        let r_tw = (0.5 * r_parent).min(0.006 * h + 0.02 * len);
        let twig = straight_branch(rng, p, d, len, 1, r_tw, 0.35 * r_tw, 0.0, 5);
        sites.push(LeafSite {
            a: twig.points[0],
            b: twig.points[1],
            spread: 0.2 * len + leaf_size,
            weight: len,
        });
        branches.push(twig);
    }

    Skeleton {
        branches,
        sites,
        style: LeafStyle {
            outward: Outward::Ellipsoid(centre, radii),
            n_out: 0.9,
            n_up: 0.6,
            n_rand: 1.1,
            d_along: 0.3,
            d_offset: 0.8,
            d_out: 0.5,
            d_rand: 0.6,
        },
    }
}

/// Pine/spruce-like tree: straight stem, whorls of drooping branches shortening toward the top.
fn conifer(rng: &mut Pcg64, h: f64, leaf_size: f64) -> Skeleton {
    let mut branches = Vec::new();
    let mut sites = Vec::new();

    // Stem: straight, to the full height (its tip cone ends at y = h).
    let r0 = 0.015 * h;
    let r_tip = 0.1 * r0;
    let top = h - r_tip;
    let stem_r = |y: f64| r0 + (r_tip - r0) * (y / top).clamp(0.0, 1.0);
    let stem_segments = 8;
    branches.push(Branch {
        points: (0..=stem_segments)
            .map(|k| DVec3::new(0.0, top * k as f64 / stem_segments as f64, 0.0))
            .collect(),
        radii: (0..=stem_segments)
            .map(|k| stem_r(top * k as f64 / stem_segments as f64))
            .collect(),
        sides: 8,
    });

    let y0 = h * rng.uniform(0.18..0.28);
    let y_top = 0.95 * h;
    let l_max = 0.21 * h * rng.uniform(0.95..1.05);
    let n_whorls = rng.integer(12..=15);
    let golden = PI * (3.0 - 5.0f64.sqrt());
    let needle_spread = |branch_len: f64| 0.6 * leaf_size + 0.08 * branch_len;
    let mut y_last = y0;
    for k in 0..n_whorls {
        let y = y0 + (y_top - y0) * (k as f64 + rng.uniform(-0.3..0.3)) / n_whorls as f64;
        let y = y.clamp(y0, y_top);
        y_last = y_last.max(y);
        let cone = (h - y) / (h - y0);
        let n_br = rng.integer(4..=6);
        let phase = k as f64 * golden + rng.uniform(0.0..TAU);
        for i in 0..n_br {
            let phi = phase + TAU * (i as f64 + rng.uniform(-0.2..0.2)) / n_br as f64;
            let horizontal = DVec3::new(phi.cos(), 0.0, phi.sin());
            let len = l_max * cone * rng.uniform(0.85..1.1);
            let len = len.max(0.02 * h);
            // Three segments, starting near horizontal and drooping further at each node.
            let mut elevation = rng.uniform(-5.0f64..10.0).to_radians();
            let r_b = 0.45 * stem_r(y);
            let mut p = DVec3::new(0.0, y, 0.0);
            let mut points = vec![p];
            let mut radii = vec![r_b];
            for s in 1..=3 {
                elevation -= rng.uniform(5.0f64..10.0).to_radians();
                let d = horizontal * elevation.cos() + DVec3::Y * elevation.sin();
                p += d * (len / 3.0);
                points.push(p);
                radii.push(r_b * (1.0 - 0.8 * s as f64 / 3.0));
            }
            let branch = Branch {
                points,
                radii,
                sides: 6,
            };
            for w in branch.points.windows(2) {
                sites.push(LeafSite {
                    a: w[0],
                    b: w[1],
                    spread: needle_spread(len),
                    weight: w[0].distance(w[1]),
                });
            }

            // Two side branchlets, one either side, in the branch's (nearly horizontal) plane.
            if len > 0.06 * h {
                for side in [-1.0, 1.0] {
                    let t = rng.uniform(0.3..0.8);
                    let (q, r_parent, pdir) = branch.at(t);
                    let up = (DVec3::Y - pdir * pdir.y).normalize_or(DVec3::Y);
                    let angle = side * rng.uniform(35.0f64..60.0).to_radians();
                    let d =
                        (DQuat::from_axis_angle(up, angle) * pdir - 0.15 * up).normalize_or(pdir);
                    let b_len = 0.4 * len * (1.1 - t) * rng.uniform(0.8..1.2);
                    let r_bl = 0.5 * r_parent;
                    let bl = straight_branch(rng, q, d, b_len, 1, r_bl, 0.3 * r_bl, 0.0, 5);
                    sites.push(LeafSite {
                        a: bl.points[0],
                        b: bl.points[1],
                        spread: needle_spread(len),
                        weight: b_len,
                    });
                    branches.push(bl);
                }
            }
            branches.push(branch);
        }
    }
    // The leader above the last whorl carries a few needles too.
    let leader = (h - y_last).max(0.0);
    sites.push(LeafSite {
        a: DVec3::new(0.0, y_last, 0.0),
        b: DVec3::new(0.0, 0.99 * h, 0.0),
        spread: 0.6 * leaf_size,
        weight: 0.5 * leader,
    });

    Skeleton {
        branches,
        sites,
        style: LeafStyle {
            outward: Outward::Axis,
            n_out: 0.4,
            n_up: 0.5,
            n_rand: 1.0,
            d_along: 0.8,
            d_offset: 0.6,
            d_out: 0.2,
            d_rand: 0.5,
        },
    }
}

/// Appends the tube of one branch (and its tip cone) to the bark.
fn mesh_branch(geo: &mut SpeciesGeometry, branch: &Branch) {
    let n = branch.points.len();
    let sides = branch.sides.max(3);
    if n < 2 {
        return;
    }
    let seg_dir = |i: usize| (branch.points[i + 1] - branch.points[i]).normalize_or(DVec3::Y);
    let mut e1 = seg_dir(0).any_orthonormal_vector();
    let base = geo.vertices.len() as u32;
    let mut tangent = DVec3::Y;
    for i in 0..n {
        tangent = if i == 0 {
            seg_dir(0)
        } else if i == n - 1 {
            seg_dir(n - 2)
        } else {
            (seg_dir(i - 1) + seg_dir(i)).normalize_or(seg_dir(i))
        };
        // Parallel transport of the ring's reference direction.
        e1 = (e1 - tangent * tangent.dot(e1))
            .try_normalize()
            .unwrap_or_else(|| tangent.any_orthonormal_vector());
        let e2 = tangent.cross(e1);
        for j in 0..sides {
            let a = TAU * j as f64 / sides as f64;
            let radial = e1 * a.cos() + e2 * a.sin();
            geo.vertices.push(bark_vertex(
                branch.points[i] + radial * branch.radii[i],
                radial,
            ));
        }
    }
    for i in 0..n as u32 - 1 {
        for j in 0..sides {
            let j1 = (j + 1) % sides;
            let a = base + i * sides + j;
            let b = base + i * sides + j1;
            let c = base + (i + 1) * sides + j1;
            let d = base + (i + 1) * sides + j;
            geo.bark_indices.extend_from_slice(&[a, b, c, a, c, d]);
        }
    }
    // Tip cone.
    let last = n - 1;
    let apex = geo.vertices.len() as u32;
    let cap = branch.radii[last].max(1e-6);
    geo.vertices
        .push(bark_vertex(branch.points[last] + tangent * cap, tangent));
    let ring = base + last as u32 * sides;
    for j in 0..sides {
        geo.bark_indices
            .extend_from_slice(&[ring + j, ring + (j + 1) % sides, apex]);
    }
}

fn bark_vertex(p: DVec3, normal: DVec3) -> Vertex {
    Vertex {
        position: p.as_vec3().to_array(),
        leaf: BARK,
        normal: normal.as_vec3().normalize_or(glam::Vec3::Y).to_array(),
        uv: [0.0, 0.0],
    }
}

/// Places `count` leaf quads on the skeleton's leaf sites.
fn grow_leaves(
    rng: &mut Pcg64,
    geo: &mut SpeciesGeometry,
    skeleton: &Skeleton,
    count: u32,
    leaf_size: f64,
    coverage: f32,
) {
    // Cumulative weights, for drawing a site in proportion to its weight.
    let mut cumulative = Vec::with_capacity(skeleton.sites.len());
    let mut total = 0.0;
    for s in &skeleton.sites {
        total += s.weight.max(0.0);
        cumulative.push(total);
    }
    let length = leaf_size;
    let width = LEAF_ASPECT * leaf_size;
    let area = (length * width * coverage as f64) as f32;
    let style = &skeleton.style;
    for index in 0..count {
        let site = if total > 0.0 {
            let x = rng.uniform(0.0..total);
            let k = cumulative.partition_point(|&c| c <= x);
            &skeleton.sites[k.min(skeleton.sites.len() - 1)]
        } else {
            &skeleton.sites[rng.index(skeleton.sites.len())]
        };
        // Petiole: near a point of the twig, biased toward its tip.
        let along_twig = (site.b - site.a).normalize_or(DVec3::Y);
        let s: f64 = rng.uniform(0.0f64..1.0).powf(0.7);
        let offset_dir = random_unit(rng);
        let offset = offset_dir * (site.spread * rng.uniform(0.0f64..1.0).sqrt());
        let petiole = site.a.lerp(site.b, s) + offset;

        let out = style.outward.at(petiole);
        let normal = (style.n_out * out + style.n_up * DVec3::Y + style.n_rand * random_unit(rng))
            .try_normalize()
            .unwrap_or(DVec3::Y);
        let d0 = style.d_along * along_twig
            + style.d_offset * offset_dir
            + style.d_out * out
            + style.d_rand * random_unit(rng);
        let along = (d0 - normal * normal.dot(d0))
            .try_normalize()
            .unwrap_or_else(|| normal.any_orthonormal_vector());
        push_leaf(geo, index, petiole, along, normal, length, width, area);
    }
}

/// Appends one leaf quad: petiole at `petiole`, tip at `petiole + along·length`, unit `normal`
/// perpendicular to unit `along`.
#[allow(clippy::too_many_arguments)]
fn push_leaf(
    geo: &mut SpeciesGeometry,
    index: u32,
    petiole: DVec3,
    along: DVec3,
    normal: DVec3,
    length: f64,
    width: f64,
    area: f32,
) {
    // (side, along, normal) is right-handed, so u grows to the right seen from the front.
    let half = along.cross(normal) * (0.5 * width);
    let tip = petiole + along * length;
    let n = normal.as_vec3().normalize_or(glam::Vec3::Y);
    let base = geo.vertices.len() as u32;
    for (p, uv) in [
        (petiole - half, [0.0, 0.0]),
        (petiole + half, [1.0, 0.0]),
        (tip + half, [1.0, 1.0]),
        (tip - half, [0.0, 1.0]),
    ] {
        geo.vertices.push(Vertex {
            position: p.as_vec3().to_array(),
            leaf: index,
            normal: n.to_array(),
            uv,
        });
    }
    geo.leaf_indices
        .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    geo.leaves.push(LocalLeaf {
        centre: (petiole + along * (0.5 * length)).as_vec3(),
        normal: n,
        area,
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    const COVERAGE: f32 = 0.575;

    fn oak(leaves: u32) -> SpeciesGeometry {
        generate(TreeShape::Broadleaf, 1, 8.0, leaves, 0.16, COVERAGE)
    }

    fn pine(leaves: u32) -> SpeciesGeometry {
        generate(TreeShape::Conifer, 2, 10.0, leaves, 0.14, COVERAGE)
    }

    fn pos(v: &Vertex) -> Vec3 {
        Vec3::from(v.position)
    }

    /// Structural invariants every generated species must satisfy.
    fn check_invariants(g: &SpeciesGeometry, leaves: u32, leaf_size: f64) {
        assert!(g.alpha_tested());
        assert_eq!(g.leaves.len(), leaves as usize);
        assert_eq!(g.leaf_indices.len(), 6 * leaves as usize);
        assert_eq!(g.bark_indices.len() % 3, 0);
        let nv = g.vertices.len() as u32;
        for v in &g.vertices {
            assert!(v
                .position
                .iter()
                .chain(&v.normal)
                .chain(&v.uv)
                .all(|x| x.is_finite()));
            assert!((Vec3::from(v.normal).length() - 1.0).abs() < 1e-4);
            assert!(v.leaf == BARK || v.leaf < leaves);
        }
        for &i in &g.bark_indices {
            assert!(i < nv);
            assert_eq!(g.vertices[i as usize].leaf, BARK);
        }
        let expected_area = (leaf_size * LEAF_ASPECT * leaf_size) as f32 * COVERAGE;
        for k in 0..g.leaves.len().min(2000) {
            let quad = &g.leaf_indices[6 * k..6 * k + 6];
            let leaf = &g.leaves[k];
            assert!(leaf.centre.is_finite());
            assert!((leaf.normal.length() - 1.0).abs() < 1e-5);
            assert!((leaf.area - expected_area).abs() < 1e-6 * expected_area.max(1.0));
            let verts: Vec<&Vertex> = quad.iter().map(|&i| &g.vertices[i as usize]).collect();
            for v in &verts {
                assert_eq!(v.leaf, k as u32);
                assert_eq!(Vec3::from(v.normal), leaf.normal);
            }
            // Both triangles wind counter-clockwise seen from the normal's side.
            for t in quad.chunks(3) {
                let [a, b, c] = [0, 1, 2].map(|i| pos(&g.vertices[t[i] as usize]));
                assert!((b - a).cross(c - a).dot(leaf.normal) > 0.0);
            }
            // Quad dimensions, uv and centre.
            let (p0, p1, p3) = (pos(verts[0]), pos(verts[1]), pos(verts[5]));
            assert_eq!(verts[0].uv, [0.0, 0.0]);
            assert_eq!(verts[5].uv, [0.0, 1.0]);
            let w = (leaf_size * LEAF_ASPECT) as f32;
            assert!((p0.distance(p1) - w).abs() < 1e-4 * w.max(1.0));
            assert!(
                (p0.distance(p3) - leaf_size as f32).abs() < 1e-4 * (leaf_size as f32).max(1.0)
            );
            let centre: Vec3 = quad[..3]
                .iter()
                .chain(&quad[5..])
                .map(|&i| pos(&g.vertices[i as usize]))
                .sum::<Vec3>()
                / 4.0;
            assert!(centre.distance(leaf.centre) < 1e-4 * (leaf_size as f32).max(1.0));
        }
    }

    #[test]
    fn broadleaf_invariants() {
        check_invariants(&oak(3000), 3000, 0.16);
    }

    #[test]
    fn conifer_invariants() {
        check_invariants(&pine(3000), 3000, 0.14);
    }

    #[test]
    fn one_leaf_and_odd_inputs() {
        for shape in [TreeShape::Broadleaf, TreeShape::Conifer] {
            let g = generate(shape, 9, 8.0, 1, 0.1, COVERAGE);
            check_invariants(&g, 1, 0.1);
            let g = generate(shape, 9, 0.5, 10, 2.0, COVERAGE);
            check_invariants(&g, 10, 2.0);
            let g = generate(shape, 9, 300.0, 10, 0.01, COVERAGE);
            check_invariants(&g, 10, 0.01);
        }
    }

    #[test]
    fn deterministic_and_seed_dependent() {
        for shape in [TreeShape::Broadleaf, TreeShape::Conifer] {
            let a = generate(shape, 5, 8.0, 500, 0.15, COVERAGE);
            let b = generate(shape, 5, 8.0, 500, 0.15, COVERAGE);
            let c = generate(shape, 6, 8.0, 500, 0.15, COVERAGE);
            assert_eq!(a.vertices, b.vertices);
            assert_eq!(a.leaf_indices, b.leaf_indices);
            assert_eq!(a.bark_indices, b.bark_indices);
            assert_eq!(a.leaves, b.leaves);
            assert_ne!(a.vertices, c.vertices);
        }
    }

    #[test]
    fn bark_is_modest_and_outward() {
        for g in [oak(10), pine(10)] {
            let tris = g.bark_indices.len() / 3;
            assert!((200..8000).contains(&tris), "{tris} bark triangles");
            // Winding agrees with the (outward) vertex normals.
            for t in g.bark_indices.chunks(3) {
                let [a, b, c] = [0, 1, 2].map(|i| &g.vertices[t[i] as usize]);
                let n = (pos(b) - pos(a)).cross(pos(c) - pos(a));
                if n.length() < 1e-10 {
                    continue;
                }
                for v in [a, b, c] {
                    assert!(n.dot(Vec3::from(v.normal)) > 0.0);
                }
            }
        }
    }

    #[test]
    fn trunk_base_at_origin() {
        for (g, h) in [(oak(10), 8.0f32), (pine(10), 10.0)] {
            let bark: Vec<Vec3> = g
                .vertices
                .iter()
                .filter(|v| v.leaf == BARK)
                .map(pos)
                .collect();
            let min_y = bark.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
            assert!(min_y.abs() < 1e-5, "lowest bark at {min_y}");
            // Near the ground the only bark is the trunk, close to the Y axis.
            for p in bark.iter().filter(|p| p.y < 0.04 * h) {
                assert!(Vec3::new(p.x, 0.0, p.z).length() < 0.06 * h);
            }
            let max_y = g
                .vertices
                .iter()
                .map(|v| v.position[1])
                .fold(f32::MIN, f32::max);
            assert!(max_y > 0.9 * h && max_y < 1.1 * h, "top at {max_y}");
        }
    }

    #[test]
    fn broadleaf_crown_is_rounded() {
        let h = 8.0f32;
        let g = oak(20_000);
        let c = Vec3::new(0.0, 0.64 * h, 0.0);
        let r = Vec3::new(0.35, 0.36, 0.35) * h;
        let mut outside = 0;
        for l in &g.leaves {
            let q = (l.centre - c) / r;
            if q.length() > 1.2 {
                outside += 1;
            }
            assert!(l.centre.y > 0.2 * h);
        }
        assert!(
            outside < g.leaves.len() / 50,
            "{outside} leaves outside the crown"
        );
        // Crown diameter ≈ 0.7 h in x and in z.
        for axis in [0, 2] {
            let mut xs: Vec<f32> = g.leaves.iter().map(|l| l.centre[axis]).collect();
            xs.sort_by(f32::total_cmp);
            let lo = xs[xs.len() / 100];
            let hi = xs[xs.len() * 99 / 100];
            assert!(
                ((0.5 * h)..(0.9 * h)).contains(&(hi - lo)),
                "crown width {}",
                hi - lo
            );
        }
        // Leaves mostly face up/outward, but with a broad spread.
        let up =
            g.leaves.iter().filter(|l| l.normal.y > 0.0).count() as f32 / g.leaves.len() as f32;
        assert!((0.6..0.95).contains(&up), "{up}");
        let outward = g
            .leaves
            .iter()
            .filter(|l| l.normal.dot(l.centre - c) > 0.0)
            .count() as f32
            / g.leaves.len() as f32;
        assert!(outward > 0.6, "{outward}");
    }

    #[test]
    fn conifer_is_a_cone() {
        let h = 10.0f32;
        let g = pine(20_000);
        let ys: Vec<f32> = g.leaves.iter().map(|l| l.centre.y).collect();
        let top = ys.iter().copied().fold(f32::MIN, f32::max);
        let bottom = ys.iter().copied().fold(f32::MAX, f32::min);
        assert!(top > 0.9 * h);
        assert!(bottom > 0.1 * h);
        // The crown radius (95th percentile of the distance from the stem) shrinks steadily
        // from band to band toward the top.
        let bands = 5;
        let mut radius = Vec::new();
        for b in 0..bands {
            let (y0, y1) = (
                bottom + (top - bottom) * b as f32 / bands as f32,
                bottom + (top - bottom) * (b + 1) as f32 / bands as f32,
            );
            let mut r: Vec<f32> = g
                .leaves
                .iter()
                .filter(|l| l.centre.y >= y0 && l.centre.y < y1)
                .map(|l| Vec3::new(l.centre.x, 0.0, l.centre.z).length())
                .collect();
            r.sort_by(f32::total_cmp);
            radius.push(r[r.len() * 95 / 100]);
        }
        for w in radius.windows(2) {
            assert!(w[1] < 0.9 * w[0], "radii {radius:?}");
        }
        assert!(
            radius[0] > 0.15 * h && radius[0] < 0.3 * h,
            "radii {radius:?}"
        );
        assert!(radius[bands - 1] < 0.4 * radius[0], "radii {radius:?}");
    }

    #[test]
    fn shapes_differ() {
        // The conifer's upper crown is much narrower, relative to its lower crown, than the oak's.
        let spread = |g: &SpeciesGeometry, y0: f32, y1: f32| {
            g.leaves
                .iter()
                .filter(|l| l.centre.y >= y0 && l.centre.y < y1)
                .map(|l| Vec3::new(l.centre.x, 0.0, l.centre.z).length())
                .fold(0.0f32, f32::max)
        };
        let o = oak(5000);
        let p = generate(TreeShape::Conifer, 1, 8.0, 5000, 0.16, COVERAGE);
        let ratio_o = spread(&o, 6.0, 7.0) / spread(&o, 4.0, 5.0);
        let ratio_p = spread(&p, 6.0, 7.0) / spread(&p, 2.5, 3.5);
        assert!(ratio_p < 0.7 * ratio_o, "{ratio_o} {ratio_p}");
    }

    /// The scene validator allows up to 2,000,000 leaves (≈ 400 MB of geometry).
    #[test]
    #[ignore = "allocates ~400 MB; run with --ignored"]
    fn two_million_leaves() {
        let g = generate(TreeShape::Broadleaf, 3, 12.0, 2_000_000, 0.1, COVERAGE);
        assert_eq!(g.leaves.len(), 2_000_000);
        assert_eq!(g.leaf_indices.len(), 12_000_000);
        assert!(g
            .vertices
            .iter()
            .all(|v| v.position.iter().all(|x| x.is_finite())));
    }
}
