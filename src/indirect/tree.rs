//! The hierarchical exchange (docs/lighting.md "Forest scale"): the near field pair by pair, the far field
//! from aggregates of an octree over the senders.
//!
//! At the σ that matches the ground truth, the kernel's cutoff covers whole crowns (thousands of
//! neighbours per leaf). Far from a receiver, a group of senders subtends a small solid angle and
//! the kernel, the distance and the receiver's cosine barely vary across it, so the group can send
//! as one: its area-weighted centroid, its total area and a directional description of what it
//! emits. A node of the octree is used as one sender when it lies beyond the near radius
//! (`near · σ`, box distance) and looks small (`size ≤ opening · distance`, Barnes–Hut); otherwise
//! the traversal opens it, down to buckets of a few senders summed exactly.
//!
//! **Directional description.** An element `j` sends toward direction `ω` (from it to the
//! receiver) `A_j B_j(ω) |n_j·ω|`, with `B_j(ω)` its front exitance when `n_j·ω > 0` and its back
//! exitance otherwise. With `S = (B_f + B_b)/2` and `D = (B_f − B_b)/2` that is
//! `A_j (S_j |n_j·ω| + D_j n_j·ω)`: the odd part is linear in `ω` and sums exactly into a vector
//! `Σ A_j D_j n_j`; the even part `|n·ω|` is replaced by its projection on spherical harmonics of
//! degree ≤ 2, `|x| ≈ 3/16 + 15/16 x²` (exact on average over directions), which sums into a
//! scalar and a symmetric tensor `Σ A_j S_j n_j n_jᵀ`. The geometry (for the form factor and its
//! energy bound) is the same with `S = 1, D = 0`. Each node therefore stores 7 numbers of geometry
//! (built here, once) and 3 × (1 + 6 + 3) of exitance (summed on the GPU each bounce,
//! `glsl/node_exitance.comp`), plus the largest exitance of its senders, which bounds what the
//! approximation may send (the energy bound survives the aggregation).
//!
//! With `near ≥ cutoff` no node is ever aggregated and the traversal is the exact sum in another
//! order. Memory is O(N): at most one node per bucket plus the inner nodes (single-child chains
//! are collapsed).

use super::{element_form_factor, kernel_weight, Face, SpeciesKernel};
use crate::forest::LeafElement;
use glam::{DVec3, Vec3};

/// Senders per leaf bucket of the octree (a bucket is summed pair by pair when it is opened).
pub const BUCKET: usize = 8;

/// A node with more senders is opened rather than aggregated: one GPU thread sums an aggregate's
/// senders (`glsl/node_exitance.comp`), and some drivers end a shader's loops after 65,535
/// iterations (llvmpipe), which a larger node would cut short.
pub const MAX_AGGREGATE: u32 = 32_768;

/// `|x| ≈ C0 + C2 x²`: the projection of `|x|` on the Legendre polynomials of degree ≤ 2
/// (`|x| = P0/2 + 5/8 P2 + …`).
pub const ABS_C0: f64 = 3.0 / 16.0;
pub const ABS_C2: f64 = 15.0 / 16.0;

/// Bits per axis of the Morton codes the octree is built from.
const MORTON_BITS: u32 = 21;

/// The far-field settings of a scene: `indirect.near` (in units of the receiver's σ) and
/// `indirect.opening` (a node's size over its distance), walked per receiver or per group of
/// receivers (`indirect.receivers`, [`super::groups`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FarField {
    pub near: f64,
    pub opening: f64,
    /// Receivers share one walk per group ([`super::groups::ReceiverGroups`]); `false`: each
    /// receiver walks the octree alone.
    pub grouped: bool,
    /// Nodes of fewer senders never send as one (`indirect.min_aggregate`).
    pub min_aggregate: u32,
}

/// Which octree nodes get an aggregate: at most `max_diagonal` across (a larger node is never
/// accepted within the cutoff) and `min_senders` to [`MAX_AGGREGATE`] senders.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AggregateSizes {
    pub max_diagonal: f64,
    pub min_senders: u32,
}

impl FarField {
    /// Whether a node of box diagonal² `size2` at box distance² `gap2` sends as one to a receiver
    /// with near radius² `near2` (glsl/indirect.comp `accept_aggregate`).
    pub fn accepts(&self, near2: f64, size2: f64, gap2: f64) -> bool {
        gap2 >= near2 && gap2 > 0.0 && size2 <= self.opening * self.opening * gap2
    }
}

/// One octree node: the tight box of its senders' centres, their geometry aggregate and where
/// its senders and its subtree end.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeNode {
    pub lo: DVec3,
    pub hi: DVec3,
    /// Area-weighted centroid of the senders' centres.
    pub centroid: DVec3,
    /// `Σ A_j`.
    pub area: f64,
    pub count: u32,
    /// `Σ A_j n_j n_jᵀ` as (xx, yy, zz, xy, xz, yz).
    pub tensor: [f64; 6],
    /// Senders `sorted[start..end]`.
    pub start: u32,
    pub end: u32,
    /// The node after this one's subtree in depth-first order (`nodes.len()` ends the walk).
    pub skip: u32,
    /// A bucket: no children; opened, its senders are summed pair by pair.
    pub leaf: bool,
    /// Index into the far-field aggregates, for nodes that can be aggregated at all (see
    /// [`ExchangeTree::build`]); `u32::MAX` otherwise.
    pub far_slot: u32,
}

impl TreeNode {
    /// Squared distance from `p` to the node's box (0 inside).
    pub fn gap2(&self, p: DVec3) -> f64 {
        (self.lo - p)
            .max(p - self.hi)
            .max(DVec3::ZERO)
            .length_squared()
    }

    pub fn size2(&self) -> f64 {
        (self.hi - self.lo).length_squared()
    }
}

/// The octree over the exchange's senders in depth-first order (node 0 is the root).
#[derive(Debug, Clone)]
pub struct ExchangeTree {
    pub nodes: Vec<TreeNode>,
    /// Element indices in Morton order; a node's senders are contiguous.
    pub sorted: Vec<u32>,
    /// Node index of each far-field aggregate slot.
    pub far_nodes: Vec<u32>,
}

impl ExchangeTree {
    /// Builds the octree over the elements `senders` selects. Only nodes that some receiver could
    /// accept get an aggregate slot ([`AggregateSizes`]; `None`: no aggregates, the walk is the
    /// exact sum).
    pub fn build(
        elements: &[LeafElement],
        senders: impl Fn(&LeafElement) -> bool,
        aggregates: Option<AggregateSizes>,
    ) -> ExchangeTree {
        let ids: Vec<u32> = (0..elements.len() as u32)
            .filter(|&i| senders(&elements[i as usize]))
            .collect();
        let mut tree = ExchangeTree {
            nodes: Vec::new(),
            sorted: Vec::new(),
            far_nodes: Vec::new(),
        };
        if ids.is_empty() {
            return tree;
        }
        let frame = MortonFrame::over(ids.iter().map(|&i| elements[i as usize].centre));
        let mut coded: Vec<(u64, u32)> = ids
            .iter()
            .map(|&i| (frame.code(elements[i as usize].centre), i))
            .collect();
        coded.sort_unstable();
        tree.sorted = coded.iter().map(|&(_, i)| i).collect();
        let codes: Vec<u64> = coded.iter().map(|&(c, _)| c).collect();
        tree.node(elements, &codes, 0, codes.len(), MORTON_BITS as i32 - 1);
        let (max_size2, min) = aggregates.map_or((-1.0, u32::MAX), |a| {
            (a.max_diagonal * a.max_diagonal, a.min_senders.max(1))
        });
        for (k, n) in tree.nodes.iter_mut().enumerate() {
            if (min..=MAX_AGGREGATE).contains(&n.count) && n.size2() <= max_size2 {
                n.far_slot = tree.far_nodes.len() as u32;
                tree.far_nodes.push(k as u32);
            }
        }
        tree
    }

    /// Emits the node of `codes[start..end]` (and its subtree), splitting at Morton level `bit`
    /// or below.
    fn node(
        &mut self,
        elements: &[LeafElement],
        codes: &[u64],
        start: usize,
        end: usize,
        mut bit: i32,
    ) {
        let index = self.nodes.len();
        let members = &self.sorted[start..end];
        let mut area = 0.0;
        let mut weighted = DVec3::ZERO;
        let mut tensor = [0.0; 6];
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for &i in members {
            let e = &elements[i as usize];
            let (a, n) = (e.area as f64, e.normal.as_dvec3());
            area += a;
            weighted += a * e.centre;
            lo = lo.min(e.centre);
            hi = hi.max(e.centre);
            for (t, v) in tensor.iter_mut().zip(outer(n)) {
                *t += a * v;
            }
        }
        let centroid = if area > 0.0 {
            weighted / area
        } else {
            0.5 * (lo + hi)
        };
        // Descend past the levels at which all senders share one octant (collapsed chains).
        let octant = |c: u64, bit: i32| (c >> (3 * bit as u32)) & 7;
        let mut leaf = end - start <= BUCKET;
        if !leaf {
            while bit >= 0 && octant(codes[start], bit) == octant(codes[end - 1], bit) {
                bit -= 1;
            }
            leaf = bit < 0; // coincident centres: one bucket, however many
        }
        self.nodes.push(TreeNode {
            lo,
            hi,
            centroid,
            area,
            count: (end - start) as u32,
            tensor,
            start: start as u32,
            end: end as u32,
            skip: 0,
            leaf,
            far_slot: u32::MAX,
        });
        if !leaf {
            let mut s = start;
            while s < end {
                let o = octant(codes[s], bit);
                let e = s + codes[s..end].partition_point(|&c| octant(c, bit) <= o);
                self.node(elements, codes, s, e, bit - 1);
                s = e;
            }
        }
        self.nodes[index].skip = self.nodes.len() as u32;
    }

    /// The terms receiver `me` (at `p`, kernel `k`) sums: senders within the cutoff summed pair by
    /// pair plus aggregates (the `neighbours` figure of the far field).
    pub fn walk_terms(
        &self,
        elements: &[LeafElement],
        far: FarField,
        k: &SpeciesKernel,
        me: u32,
    ) -> usize {
        let p = elements[me as usize].centre;
        let mut n = 0;
        self.walk(
            far,
            p,
            k.radius * k.radius,
            k.near_radius * k.near_radius,
            |v| {
                n += match v {
                    Visit::Pair(i) => {
                        (i != me
                            && (elements[i as usize].centre - p).length_squared()
                                < k.radius * k.radius) as usize
                    }
                    Visit::Aggregate(_) => 1,
                }
            },
        );
        n
    }

    /// Visits every sender summed pair by pair and every node sent as one, for a receiver at `p`
    /// with cutoff radius² `radius2` and near radius² `near2`: the walk of `glsl/indirect.comp`
    /// (TREE). Nodes whose box lies beyond the cutoff are skipped whole.
    pub fn walk<'t>(
        &'t self,
        far: FarField,
        p: DVec3,
        radius2: f64,
        near2: f64,
        mut visit: impl FnMut(Visit<'t>),
    ) {
        let mut k = 0usize;
        while k < self.nodes.len() {
            let n = &self.nodes[k];
            let gap2 = n.gap2(p);
            if gap2 >= radius2 {
                k = n.skip as usize;
            } else if n.far_slot != u32::MAX && far.accepts(near2, n.size2(), gap2) {
                visit(Visit::Aggregate(n));
                k = n.skip as usize;
            } else if n.leaf {
                for &i in &self.sorted[n.start as usize..n.end as usize] {
                    visit(Visit::Pair(i));
                }
                k = n.skip as usize;
            } else {
                k += 1;
            }
        }
    }
}

/// What an octree walk hands its visitor.
#[derive(Debug, Clone, Copy)]
pub enum Visit<'t> {
    /// A sender summed pair by pair (the receiver itself included: the caller skips it).
    Pair(u32),
    /// A node sent as one.
    Aggregate(&'t TreeNode),
}

/// `(xx, yy, zz, xy, xz, yz)` of `n nᵀ`.
fn outer(n: DVec3) -> [f64; 6] {
    [
        n.x * n.x,
        n.y * n.y,
        n.z * n.z,
        n.x * n.y,
        n.x * n.z,
        n.y * n.z,
    ]
}

/// `ωᵀ T ω` of a symmetric tensor stored as (xx, yy, zz, xy, xz, yz).
fn quadratic<T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>>(
    t: &[T; 6],
    w: DVec3,
) -> T {
    t[0] * (w.x * w.x)
        + t[1] * (w.y * w.y)
        + t[2] * (w.z * w.z)
        + t[3] * (2.0 * w.x * w.y)
        + t[4] * (2.0 * w.x * w.z)
        + t[5] * (2.0 * w.y * w.z)
}

/// The tight box of `points` (`lo`, `hi`; infinite when there are none).
pub(super) fn bounds(points: impl Iterator<Item = DVec3>) -> (DVec3, DVec3) {
    points.fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    )
}

/// Morton codes of points quantised to [`MORTON_BITS`] per axis over a cube at the min corner of
/// their box: the octree's order (and `export-tree`'s grouping of leaves onto cards).
pub(crate) struct MortonFrame {
    lo: DVec3,
    scale: f64,
}

impl MortonFrame {
    pub(crate) fn over(points: impl Iterator<Item = DVec3>) -> MortonFrame {
        let (lo, hi) = bounds(points);
        let extent = (hi - lo).max_element().max(1e-9);
        MortonFrame {
            lo,
            scale: ((1u64 << MORTON_BITS) - 1) as f64 / extent,
        }
    }

    pub(crate) fn code(&self, p: DVec3) -> u64 {
        let q = ((p - self.lo) * self.scale).round().as_u64vec3();
        morton(q.x, q.y, q.z)
    }
}

fn morton(x: u64, y: u64, z: u64) -> u64 {
    fn spread(mut v: u64) -> u64 {
        v &= (1 << MORTON_BITS) - 1;
        v = (v | v << 32) & 0x1f00000000ffff;
        v = (v | v << 16) & 0x1f0000ff0000ff;
        v = (v | v << 8) & 0x100f00f00f00f00f;
        v = (v | v << 4) & 0x10c30c30c30c30c3;
        (v | v << 2) & 0x1249249249249249
    }
    spread(x) | spread(y) << 1 | spread(z) << 2
}

impl ExchangeTree {
    /// Per far-field aggregate slot, its senders' mean view of the ground ([`super::GroundFit::mean_of`]
    /// of each sender's `fits`) weighted by their exitance `b` — `A (B_front + B_back)`, summed
    /// over the channels; by area where none sends (`glsl/node_exitance.comp`, every bounce):
    /// what one sender of the aggregate stands for when a ground patch gathers it. The senders a
    /// patch sees through the canopy are the bright ones, the lit outer shell of a crown, while
    /// its shaded inside sees the ground through more foliage: a mean by area would give the
    /// node the inside's dimmer view (on the dense-crown forest of `tools/forests.sh` the ground's
    /// first gather through the far field came to 0.873 of the exact sum's by area, 0.998 by
    /// exitance).
    pub fn far_fits(
        &self,
        elements: &[LeafElement],
        fits: &[super::GroundFit],
        b: &[[glam::Vec3; 2]],
    ) -> Vec<super::GroundFit> {
        self.far_nodes
            .iter()
            .map(|&n| {
                let node = &self.nodes[n as usize];
                let members = &self.sorted[node.start as usize..node.end as usize];
                let area = |i: u32| elements[i as usize].area as f64;
                let exitance = |i: u32| {
                    let [f, k] = b[i as usize];
                    area(i) * (f + k).dot(glam::Vec3::ONE) as f64
                };
                let mean_by = |weight: &dyn Fn(u32) -> f64| {
                    super::GroundFit::mean_of(
                        members.iter().map(|&i| (fits[i as usize], weight(i))),
                    )
                };
                match members.iter().any(|&i| exitance(i) > 0.0) {
                    true => mean_by(&exitance),
                    false => mean_by(&area),
                }
            })
            .collect()
    }
}

/// What a node's senders emit, as the directional description of the module docs: `Σ A S`,
/// `Σ A S n nᵀ`, `Σ A D n` and the largest exitance of any face (per channel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeExitance {
    pub s: DVec3,
    pub t: [DVec3; 6],
    pub v: [DVec3; 3],
    pub b_max: DVec3,
}

/// Sums a node's exitance aggregate from the per-element, per-face exitance `b` (the CPU oracle
/// of `glsl/node_exitance.comp`).
pub fn node_exitance(
    tree: &ExchangeTree,
    node: &TreeNode,
    elements: &[LeafElement],
    b: &[[Vec3; 2]],
) -> NodeExitance {
    let mut x = NodeExitance {
        s: DVec3::ZERO,
        t: [DVec3::ZERO; 6],
        v: [DVec3::ZERO; 3],
        b_max: DVec3::ZERO,
    };
    for &i in &tree.sorted[node.start as usize..node.end as usize] {
        let e = &elements[i as usize];
        let (a, n) = (e.area as f64, e.normal.as_dvec3());
        let (bf, bb) = (b[i as usize][0].as_dvec3(), b[i as usize][1].as_dvec3());
        let s = 0.5 * a * (bf + bb);
        let d = 0.5 * a * (bf - bb);
        x.s += s;
        for (t, o) in x.t.iter_mut().zip(outer(n)) {
            *t += s * o;
        }
        for (v, c) in x.v.iter_mut().zip(n.to_array()) {
            *v += d * c;
        }
        x.b_max = x.b_max.max(bf).max(bb);
    }
    x
}

/// One aggregate's contribution to a receiver at `p` (normal `n_l`) under kernel `k`: the
/// receiving face, the form factor `F ≈ k(d) |cos θ_l| Σ A_j |cos θ_j| / (π d² + Ā)` and the
/// irradiance `π Σ A_j B_j |cos θ_j| · k(d) |cos θ_l| / (π d² + Ā)`, both from the centroid (d, ω)
/// and the directional description; `Ā` is the senders' mean area (the disk form factor's
/// regulariser, eq. 4-22 fix 1). `None` when the centroid is beyond the cutoff or in the
/// receiver's plane. The exitance is clamped to `[0, b_max]` so that the aggregate never sends
/// more than its brightest sender could (`glsl/exchange.glsl` `gather_aggregate`).
pub fn aggregate_term(
    node: &TreeNode,
    x: &NodeExitance,
    p: DVec3,
    n_l: DVec3,
    k: &SpeciesKernel,
) -> Option<(Face, f64, DVec3)> {
    let r = node.centroid - p;
    let d2 = r.length_squared();
    let dl = n_l.dot(r);
    if d2 >= k.radius * k.radius || d2 == 0.0 || dl == 0.0 {
        return None;
    }
    let d = d2.sqrt();
    let w = -r / d;
    let geometry = ABS_C0 * node.area + ABS_C2 * quadratic(&node.tensor, w);
    let sent =
        x.s * ABS_C0 + quadratic(&x.t, w) * ABS_C2 + x.v[0] * w.x + x.v[1] * w.y + x.v[2] * w.z;
    let sent = sent.clamp(DVec3::ZERO, x.b_max * geometry);
    let mean_area = node.area / node.count as f64;
    let shared_factor = kernel_weight(k.kind, k.kernel_sigma, d2) * dl.abs()
        / (d * (std::f64::consts::PI * d2 + mean_area));
    let face = if dl > 0.0 { Face::Front } else { Face::Back };
    Some((
        face,
        shared_factor * geometry,
        std::f64::consts::PI * shared_factor * sent,
    ))
}

/// One sender's exact contribution (the pair term shared by the exact and the hierarchical
/// gathers): the receiving face, `F_li` and `π B_i F_li`. `None` beyond the cutoff or in a plane.
pub fn pair_term(
    receiver: &LeafElement,
    sender: &LeafElement,
    b_sender: &[Vec3; 2],
    k: &SpeciesKernel,
) -> Option<(Face, f64, DVec3)> {
    let (rf, ef, f, d2) = element_form_factor(receiver, sender)?;
    if d2 >= k.radius * k.radius {
        return None;
    }
    let w = kernel_weight(k.kind, k.kernel_sigma, d2) * f;
    Some((
        rf,
        w,
        std::f64::consts::PI * b_sender[ef as usize].as_dvec3() * w,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::Draw;
    use rand::SeedableRng;

    fn random_normal(rng: &mut impl Draw) -> Vec3 {
        loop {
            let v = Vec3::new(
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
            );
            if v.length_squared() > 0.01 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }

    fn cloud(n: usize, seed: u64) -> Vec<LeafElement> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|_| LeafElement {
                centre: DVec3::new(
                    rng.uniform(0.0..4.0),
                    rng.uniform(0.0..3.0),
                    rng.uniform(0.0..4.0),
                ),
                normal: random_normal(&mut rng),
                area: rng.uniform(0.002..0.02),
                species: 0,
                instance: 0,
            })
            .collect()
    }

    #[test]
    fn every_sender_is_in_one_bucket_and_subtrees_nest() {
        let e = cloud(3000, 1);
        let far = FarField {
            near: 1.0,
            opening: 0.5,
            grouped: false,
            min_aggregate: 16,
        };
        let t = ExchangeTree::build(
            &e,
            |_| true,
            Some(AggregateSizes {
                max_diagonal: far.opening * 3.0,
                min_senders: 16,
            }),
        );
        let mut seen = vec![0u32; e.len()];
        for n in t.nodes.iter().filter(|n| n.leaf) {
            for &i in &t.sorted[n.start as usize..n.end as usize] {
                seen[i as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
        assert_eq!(t.nodes[0].count as usize, e.len());
        assert_eq!(t.nodes[0].skip as usize, t.nodes.len());
        for (k, n) in t.nodes.iter().enumerate() {
            assert!(n.skip as usize > k);
            // Children lie within their parent's range and box.
            let mut c = k + 1;
            while !n.leaf && c < n.skip as usize {
                let ch = &t.nodes[c];
                assert!(ch.start >= n.start && ch.end <= n.end);
                assert!(ch.lo.cmpge(n.lo).all() && ch.hi.cmple(n.hi).all());
                c = ch.skip as usize;
            }
        }
        // O(N) nodes.
        assert!(t.nodes.len() < e.len(), "{} nodes", t.nodes.len());
    }

    #[test]
    fn the_walk_visits_every_sender_within_the_cutoff_once_when_nothing_is_aggregated() {
        let e = cloud(2000, 2);
        let far = FarField {
            near: 10.0,
            opening: 0.5,
            grouped: false,
            min_aggregate: 16,
        };
        let t = ExchangeTree::build(&e, |_| true, None);
        let p = DVec3::new(2.0, 1.5, 2.0);
        let mut got = Vec::new();
        t.walk(far, p, 1.0, 100.0, |v| match v {
            Visit::Pair(i) => got.push(i),
            Visit::Aggregate(_) => panic!("aggregated"),
        });
        got.retain(|&i| (e[i as usize].centre - p).length_squared() < 1.0);
        got.sort_unstable();
        let want: Vec<u32> = (0..e.len() as u32)
            .filter(|&i| (e[i as usize].centre - p).length_squared() < 1.0)
            .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn the_tensor_description_is_exact_for_isotropic_normals_on_average() {
        // Σ |n·ω| over many random normals vs C0 N + C2 ωᵀ(Σ n nᵀ)ω: within sampling noise.
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let normals: Vec<DVec3> = (0..20000)
            .map(|_| random_normal(&mut rng).as_dvec3())
            .collect();
        let mut t = [0.0; 6];
        for n in &normals {
            for (a, b) in t.iter_mut().zip(outer(*n)) {
                *a += b;
            }
        }
        for w in [DVec3::X, DVec3::Y, DVec3::new(1.0, 2.0, 3.0).normalize()] {
            let exact: f64 = normals.iter().map(|n| n.dot(w).abs()).sum();
            let approx = ABS_C0 * normals.len() as f64 + ABS_C2 * quadratic(&t, w);
            assert!((approx - exact).abs() < 0.01 * exact, "{approx} vs {exact}");
        }
    }
}
