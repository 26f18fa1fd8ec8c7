//! Receiver groups (docs/indirect.md "Grouped receivers"): the exchange's receivers in small,
//! spatially coherent groups that share one interaction list.
//!
//! The per-receiver walk of the far field ([`ExchangeTree::walk`]) gives every receiver its own
//! list of pairs and aggregates: on a GPU the lanes of one subgroup then load different senders
//! and take different branches. Neighbouring receivers need almost the same senders, so the
//! receivers of each material are split into compact groups of [`GROUP`] (a k-d split of their
//! centres, [`split_into_groups`]); each group walks the octree once with its receivers' bounding
//! box instead of a point:
//!
//! - a node whose box lies beyond the group's cutoff (box to box) is skipped whole;
//! - a node that every receiver of the group would accept (box-to-box distance beyond the near
//!   radius, size ≤ `opening` × that distance) is the group's aggregate;
//! - otherwise it is opened, down to buckets whose senders every receiver sums pair by pair.
//!
//! Box-to-box distance is at most any receiver's own distance, so each receiver sums exactly what
//! its own walk would, except that some nodes its own walk would have aggregated are summed pair
//! by pair (more exact, never less). Each receiver still evaluates every term with its own
//! position, normal and kernel, so senders beyond its own cutoff add nothing. The lists depend on
//! geometry only: they are built once per scene and re-used by every bounce and every re-light.
//!
//! Pair senders are stored as ranges of the octree's Morton order (a bucket's senders are
//! contiguous, and consecutive buckets merge into one range), aggregates as far slots, so a
//! group's list costs a few hundred words whatever the number of pairs it stands for.

use super::tree::{bounds, ExchangeTree, FarField};
use super::KernelSettings;
use crate::forest::LeafElement;
use glam::DVec3;
use rayon::prelude::*;

/// Receivers per group: one GPU workgroup (`glsl/indirect.comp`, TREE 3 and 4).
pub const GROUP: usize = 32;

/// A padding slot of [`ReceiverGroups::order`] (a material's last group is not full).
pub const NO_RECEIVER: u32 = u32::MAX;

/// The receivers in groups and each group's interaction list.
#[derive(Debug, Clone, Default)]
pub struct ReceiverGroups {
    /// Element indices, [`GROUP`] per group (padded with [`NO_RECEIVER`]): a group never mixes
    /// materials.
    pub order: Vec<u32>,
    /// Per group: first pair range, pair ranges, first aggregate, aggregates.
    pub groups: Vec<[u32; 4]>,
    /// Pair ranges `[start, end)` into [`ExchangeTree::sorted`].
    pub ranges: Vec<[u32; 2]>,
    /// Aggregates: far slots of the octree ([`ExchangeTree::far_nodes`]).
    pub aggregates: Vec<u32>,
    /// Pair terms the groups' lists stand for (Σ over groups of receivers × senders in ranges).
    pub pair_terms: u64,
}

impl ReceiverGroups {
    /// Groups every element of `elements` (those without a kernel in groups of their own, with
    /// empty lists) and walks `tree` for each group.
    pub fn build(
        elements: &[LeafElement],
        settings: &KernelSettings,
        tree: &ExchangeTree,
        far: FarField,
    ) -> ReceiverGroups {
        if elements.is_empty() {
            return ReceiverGroups::default();
        }
        let mut by_material: Vec<u32> = (0..elements.len() as u32).collect();
        by_material.sort_by_key(|&i| elements[i as usize].species);
        // Cut each material's receivers into compact groups (a group never mixes materials).
        let mut order = Vec::with_capacity(elements.len() + GROUP);
        for run in by_material
            .chunk_by_mut(|&a, &b| elements[a as usize].species == elements[b as usize].species)
        {
            split_into_groups(elements, run);
            for chunk in run.chunks(GROUP) {
                order.extend_from_slice(chunk);
                order.extend(std::iter::repeat_n(NO_RECEIVER, GROUP - chunk.len()));
            }
        }
        let lists: Vec<(Vec<[u32; 2]>, Vec<u32>, u64)> = order
            .par_chunks(GROUP)
            .map(|g| group_list(elements, settings, tree, far, g))
            .collect();
        let mut out = ReceiverGroups {
            order,
            ..Default::default()
        };
        for (ranges, aggregates, terms) in lists {
            out.groups.push([
                out.ranges.len() as u32,
                ranges.len() as u32,
                out.aggregates.len() as u32,
                aggregates.len() as u32,
            ]);
            out.ranges.extend(ranges);
            out.aggregates.extend(aggregates);
            out.pair_terms += terms;
        }
        out
    }

    /// The receivers of group `g` (padding removed).
    pub fn receivers(&self, g: usize) -> impl Iterator<Item = u32> + '_ {
        self.order[g * GROUP..(g + 1) * GROUP]
            .iter()
            .copied()
            .filter(|&i| i != NO_RECEIVER)
    }

    /// Receivers in all groups (padding excluded).
    pub fn receiver_count(&self) -> usize {
        self.order.iter().filter(|&&i| i != NO_RECEIVER).count()
    }

    /// Aggregate terms the lists stand for (Σ over groups of receivers × aggregates).
    pub fn aggregate_terms(&self) -> u64 {
        (0..self.groups.len())
            .map(|g| self.groups[g][3] as u64 * self.receivers(g).count() as u64)
            .sum()
    }

    /// Pair terms of group `g`'s list: the senders in its ranges (each evaluated for all
    /// [`GROUP`] receiver slots of the group).
    pub fn list_pairs(&self, g: usize) -> u64 {
        let [r0, rn, ..] = self.groups[g];
        self.ranges[r0 as usize..(r0 + rn) as usize]
            .iter()
            .map(|r| (r[1] - r[0]) as u64)
            .sum()
    }

    /// The cached pair weights' layout (docs/indirect.md "Cached pair weights"): per group, its
    /// first term (the groups' pair terms one after the other); each term holds one
    /// [`super::PairCode`] per receiver slot of its group.
    pub fn cache_offsets(&self) -> Vec<u32> {
        let mut total = 0u64;
        (0..self.groups.len())
            .map(|g| {
                let first = u32::try_from(total).unwrap_or(u32::MAX);
                total += self.list_pairs(g);
                first
            })
            .collect()
    }

    /// Pair terms of all groups' lists: the cached pair weights' terms.
    pub fn cache_terms(&self) -> u64 {
        (0..self.groups.len()).map(|g| self.list_pairs(g)).sum()
    }

    /// Bytes of the cached pair weights' codes: 2 per receiver slot and pair term.
    pub fn cache_bytes(&self) -> u64 {
        self.cache_terms() * GROUP as u64 * 2
    }

    /// Bytes the lists take on the device (order, groups, ranges, aggregates).
    pub fn bytes(&self) -> u64 {
        (self.order.len() * 4 + self.groups.len() * 16 + self.ranges.len() * 8) as u64
            + self.aggregates.len() as u64 * 4
    }

    /// Visits what receiver `me` of group `g` sums: every sender of the group's ranges pair by
    /// pair (itself included: the caller skips it) and every aggregate.
    pub fn visit<'t>(
        &self,
        tree: &'t ExchangeTree,
        g: usize,
        mut visit: impl FnMut(super::tree::Visit<'t>),
    ) {
        let [r0, rn, a0, an] = self.groups[g];
        for r in &self.ranges[r0 as usize..(r0 + rn) as usize] {
            for &i in &tree.sorted[r[0] as usize..r[1] as usize] {
                visit(super::tree::Visit::Pair(i));
            }
        }
        for &slot in &self.aggregates[a0 as usize..(a0 + an) as usize] {
            let node = tree.far_nodes[slot as usize] as usize;
            visit(super::tree::Visit::Aggregate(&tree.nodes[node]));
        }
    }

    /// Per element, its group (elements in no group: `u32::MAX`).
    pub fn group_of(&self, elements: usize) -> Vec<u32> {
        let mut g = vec![u32::MAX; elements];
        for (k, &i) in self.order.iter().enumerate() {
            if i != NO_RECEIVER {
                g[i as usize] = (k / GROUP) as u32;
            }
        }
        g
    }
}

/// Orders `ids` so that its consecutive runs of [`GROUP`] are compact boxes: a k-d split of the
/// receivers' centres along the longest axis of their box, at the multiple of [`GROUP`] nearest
/// below the median, so that every group but the last is full. The group's box is what its list
/// pays for (every sender within it and the near radius around it is summed pair by pair), and
/// Morton-ordered runs of 32, cut wherever the curve jumps, spanned half as much again.
fn split_into_groups(elements: &[LeafElement], ids: &mut [u32]) {
    if ids.len() <= GROUP {
        return;
    }
    let (lo, hi) = bounds(ids.iter().map(|&i| elements[i as usize].centre));
    let axis = (hi - lo).max_position();
    let cut = ids.len().div_ceil(GROUP) / 2 * GROUP;
    ids.select_nth_unstable_by(cut, |&a, &b| {
        let (a, b) = (elements[a as usize].centre, elements[b as usize].centre);
        a[axis].total_cmp(&b[axis])
    });
    let (left, right) = ids.split_at_mut(cut);
    rayon::join(
        || split_into_groups(elements, left),
        || split_into_groups(elements, right),
    );
}

/// The walk of one group (see the module docs): its merged pair ranges, its aggregates and the
/// pair terms they stand for.
fn group_list(
    elements: &[LeafElement],
    settings: &KernelSettings,
    tree: &ExchangeTree,
    far: FarField,
    group: &[u32],
) -> (Vec<[u32; 2]>, Vec<u32>, u64) {
    let members: Vec<&LeafElement> = group
        .iter()
        .filter(|&&i| i != NO_RECEIVER)
        .map(|&i| &elements[i as usize])
        .collect();
    let Some(k) = members
        .first()
        .and_then(|e| settings.species[e.species as usize])
    else {
        return (Vec::new(), Vec::new(), 0);
    };
    let (lo, hi) = bounds(members.iter().map(|e| e.centre));
    let (r2, near2) = (k.radius * k.radius, k.near_radius * k.near_radius);
    let mut ranges: Vec<[u32; 2]> = Vec::new();
    let mut aggregates = Vec::new();
    let mut senders = 0u64;
    let mut n = 0usize;
    while n < tree.nodes.len() {
        let node = &tree.nodes[n];
        let gap2 = (node.lo - hi)
            .max(lo - node.hi)
            .max(DVec3::ZERO)
            .length_squared();
        if gap2 >= r2 {
            n = node.skip as usize;
        } else if node.far_slot != u32::MAX && far.accepts(near2, node.size2(), gap2) {
            aggregates.push(node.far_slot);
            n = node.skip as usize;
        } else if node.leaf {
            match ranges.last_mut() {
                Some(last) if last[1] == node.start => last[1] = node.end,
                _ => ranges.push([node.start, node.end]),
            }
            senders += (node.end - node.start) as u64;
            n = node.skip as usize;
        } else {
            n += 1;
        }
    }
    (ranges, aggregates, senders * members.len() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::indirect::{KernelKind, SpeciesKernel};
    use crate::random::Draw;
    use rand::SeedableRng;

    fn cloud(n: usize) -> Vec<LeafElement> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        (0..n)
            .map(|i| LeafElement {
                centre: DVec3::new(
                    rng.uniform(0.0..6.0),
                    rng.uniform(0.0..3.0),
                    rng.uniform(0.0..6.0),
                ),
                normal: glam::Vec3::Y,
                area: 0.01,
                species: (i % 3 == 0) as u32,
                instance: 0,
            })
            .collect()
    }

    fn settings(near: f64) -> KernelSettings {
        let k = |sigma: f64| SpeciesKernel {
            kind: KernelKind::Gaussian,
            kernel_sigma: sigma,
            radius: 3.0 * sigma,
            near_radius: near * sigma,
            closure: crate::fit::PowerFit::IDENTITY,
        };
        KernelSettings {
            species: vec![Some(k(0.5)), Some(k(0.8))],
            bounces: 1,
            bounce_gain: None,
            ground: false,
            bark: false,
            far_field: Some(FarField {
                near,
                opening: 0.7,
                grouped: true,
                min_aggregate: 4,
            }),
            extinction: 0.5,
            measured: Vec::new(),
        }
    }

    #[test]
    fn the_shader_groups_as_many_receivers() {
        let src = include_str!("../../glsl/indirect.comp");
        assert!(
            src.contains(&format!("#define GROUP_SIZE {GROUP}u\n")),
            "glsl/indirect.comp GROUP_SIZE must be {GROUP}"
        );
    }

    #[test]
    fn every_receiver_is_in_one_group_of_one_material() {
        let e = cloud(1000);
        let s = settings(0.25);
        let far = s.far_field.unwrap();
        let t = ExchangeTree::build(&e, |_| true, s.aggregate_sizes());
        let g = ReceiverGroups::build(&e, &s, &t, far);
        let mut seen = vec![0; e.len()];
        for k in 0..g.groups.len() {
            let ids: Vec<u32> = g.receivers(k).collect();
            assert!(!ids.is_empty() && ids.len() <= GROUP);
            assert!(ids
                .iter()
                .all(|&i| e[i as usize].species == e[ids[0] as usize].species));
            for i in ids {
                seen[i as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
    }

    #[test]
    fn groups_are_full_but_one_per_material_and_compact() {
        let e = cloud(4000);
        let s = settings(0.25);
        let t = ExchangeTree::build(&e, |_| true, s.aggregate_sizes());
        let g = ReceiverGroups::build(&e, &s, &t, s.far_field.unwrap());
        let mut partial = [0; 2];
        let mut extent = [0.0; 2];
        let mut count = [0; 2];
        for k in 0..g.groups.len() {
            let ids: Vec<u32> = g.receivers(k).collect();
            let m = e[ids[0] as usize].species as usize;
            partial[m] += (ids.len() < GROUP) as usize;
            let (lo, hi) = bounds(ids.iter().map(|&i| e[i as usize].centre));
            extent[m] += (hi - lo).max_element();
            count[m] += 1;
        }
        assert!(
            partial.iter().all(|&p| p <= 1),
            "partial groups {partial:?}"
        );
        // Each material fills the 6 × 3 × 6 m box uniformly: a cube holding GROUP of its centres
        // has side (GROUP / density)^⅓; a group's box is that cube's size, not the cloud's.
        for m in 0..2 {
            let n = e.iter().filter(|l| l.species as usize == m).count() as f64;
            let cube = (GROUP as f64 * 108.0 / n).cbrt();
            let mean = extent[m] / count[m] as f64;
            assert!(
                mean < 1.5 * cube,
                "material {m}: mean extent {mean:.3} m, cube {cube:.3} m"
            );
        }
    }

    #[test]
    fn a_group_sums_every_sender_its_receivers_reach_once() {
        // Each receiver must see every sender within its cutoff exactly once, as a pair or inside
        // exactly one aggregate, and each aggregate must be one its own walk could accept.
        let e = cloud(3000);
        let s = settings(0.25);
        let far = s.far_field.unwrap();
        let t = ExchangeTree::build(&e, |_| true, s.aggregate_sizes());
        let g = ReceiverGroups::build(&e, &s, &t, far);
        assert!(
            !g.aggregates.is_empty(),
            "the test should exercise aggregates"
        );
        for k in (0..g.groups.len()).step_by(7) {
            for me in g.receivers(k) {
                let p = e[me as usize].centre;
                let kern = s.species[e[me as usize].species as usize].unwrap();
                let r2 = kern.radius * kern.radius;
                let mut count = vec![0u32; e.len()];
                g.visit(&t, k, |v| match v {
                    super::super::tree::Visit::Pair(i) => count[i as usize] += 1,
                    super::super::tree::Visit::Aggregate(n) => {
                        assert!(far.accepts(
                            kern.near_radius * kern.near_radius,
                            n.size2(),
                            n.gap2(p)
                        ));
                        for &i in &t.sorted[n.start as usize..n.end as usize] {
                            count[i as usize] += 1;
                        }
                    }
                });
                for (i, c) in count.iter().enumerate() {
                    let within = (e[i].centre - p).length_squared() < r2;
                    assert!(*c <= 1, "sender {i} counted {c} times");
                    assert!(!within || *c == 1, "sender {i} within the cutoff is missed");
                }
            }
        }
    }
}
