//! The neighbour structures of the exchange, as the shaders read them from storage buffers.

use crate::forest::LeafElement;
use glam::DVec3;
use rayon::prelude::*;

/// At most this many grid cells (4 MiB of cell starts): past it the cells grow (fewer, larger
/// cells; a gather then visits fewer of them).
const MAX_CELLS: u64 = 1 << 20;

/// A uniform grid over the leaf cloud with cells half the largest neighbour radius, leaves sorted
/// by cell with a counting sort (O(N)): the leaves of cell `c` are
/// `sorted[cell_start[c] .. cell_start[c + 1]]`. A gather visits the cells within its radius
/// (about 5×5×5 cells, culled to the sphere: ~3× fewer candidates than 27 cells of radius size).
#[derive(Debug, Clone)]
pub struct NeighbourGrid {
    /// World position of the grid's min corner.
    pub origin: DVec3,
    pub cell: f64,
    pub dims: [u32; 3],
    /// `cells + 1` prefix sums.
    pub cell_start: Vec<u32>,
    /// Leaf indices ordered by cell.
    pub sorted: Vec<u32>,
}

impl NeighbourGrid {
    /// Builds the grid over `leaves` for the largest neighbour radius `radius` (> 0).
    pub fn build(leaves: &[LeafElement], radius: f64) -> NeighbourGrid {
        let (lo, hi) = leaves.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), l| (lo.min(l.centre), hi.max(l.centre)),
        );
        let (lo, hi) = if leaves.is_empty() {
            (DVec3::ZERO, DVec3::ZERO)
        } else {
            (lo, hi)
        };
        let extent = (hi - lo).max(DVec3::splat(1e-6));
        let mut cell = (0.5 * radius).max(1e-6);
        let dims_for = |cell: f64| (extent / cell).floor().as_uvec3() + glam::UVec3::ONE;
        while {
            let d = dims_for(cell);
            d.x as u64 * d.y as u64 * d.z as u64 > MAX_CELLS
        } {
            cell *= 1.25;
        }
        let dims = dims_for(cell).to_array();
        let cells = dims[0] as usize * dims[1] as usize * dims[2] as usize;
        let cell_of: Vec<u32> = leaves
            .par_iter()
            .map(|l| {
                let c = ((l.centre - lo) / cell)
                    .floor()
                    .as_uvec3()
                    .min(glam::UVec3::from(dims) - 1);
                c.x + dims[0] * (c.y + dims[1] * c.z)
            })
            .collect();
        let mut cell_start = vec![0u32; cells + 1];
        for &c in &cell_of {
            cell_start[c as usize + 1] += 1;
        }
        for i in 0..cells {
            cell_start[i + 1] += cell_start[i];
        }
        let mut fill = cell_start.clone();
        let mut sorted = vec![0u32; leaves.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            sorted[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        NeighbourGrid {
            origin: lo,
            cell,
            dims,
            cell_start,
            sorted,
        }
    }

    pub fn cell_count(&self) -> usize {
        self.cell_start.len() - 1
    }

    /// Calls `f(i)` for every leaf in the cells that the sphere of `radius` around `p` touches
    /// (the same cells `glsl/indirect.comp` visits).
    pub fn for_each_candidate(&self, p: DVec3, radius: f64, mut f: impl FnMut(u32)) {
        let g = (p - self.origin) / self.cell;
        let d = glam::IVec3::new(
            self.dims[0] as i32,
            self.dims[1] as i32,
            self.dims[2] as i32,
        );
        let c = g.floor().as_ivec3().clamp(glam::IVec3::ZERO, d - 1);
        let reach = (radius / self.cell).ceil().min(i32::MAX as f64 / 4.0) as i32;
        let (lo, hi) = ((c - reach).max(glam::IVec3::ZERO), (c + reach).min(d - 1));
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let b = DVec3::new(x as f64, y as f64, z as f64);
                    let gap = (b - g).max(g - (b + 1.0)).max(DVec3::ZERO) * self.cell;
                    if gap.length_squared() >= radius * radius {
                        continue;
                    }
                    let k = (x + d.x * (y + d.y * z)) as usize;
                    for &i in
                        &self.sorted[self.cell_start[k] as usize..self.cell_start[k + 1] as usize]
                    {
                        f(i);
                    }
                }
            }
        }
    }
}

/// The thesis's scheme: for every leaf, the explicit list of the leaves inside its prediction
/// sphere (radius per receiving leaf), in CSR form: leaf `l`'s neighbours are
/// `list[offsets[l] .. offsets[l + 1]]`, in increasing index order.
#[derive(Debug, Clone)]
pub struct NeighbourLists {
    pub offsets: Vec<u32>,
    pub list: Vec<u32>,
}

#[derive(Debug, thiserror::Error)]
#[error(
    "the per-fragment neighbour lists need {needed} entries ({mib} MiB) and at most {limit} fit; \
     lower `indirect.sigma` or `indirect.cutoff`, or use `indirect.mode = \"per-leaf\"`"
)]
pub struct ListsTooLarge {
    pub needed: u64,
    pub mib: u64,
    pub limit: u64,
}

impl NeighbourLists {
    /// Builds the lists with `radius(l)` per receiving leaf (0: no neighbours), refusing more than
    /// `max_entries` in all.
    pub fn build(
        leaves: &[LeafElement],
        grid: &NeighbourGrid,
        radius: impl Fn(&LeafElement) -> f64 + Sync,
        max_entries: u64,
    ) -> Result<NeighbourLists, ListsTooLarge> {
        let neighbours = |l: usize| -> Vec<u32> {
            let me = &leaves[l];
            let r = radius(me);
            let mut v = Vec::new();
            if r > 0.0 {
                grid.for_each_candidate(me.centre, r, |i| {
                    if i as usize != l
                        && (leaves[i as usize].centre - me.centre).length_squared() < r * r
                    {
                        v.push(i);
                    }
                });
            }
            v.sort_unstable();
            v
        };
        // Count first so that an oversized request is refused before it is allocated.
        let counts: Vec<u32> = (0..leaves.len())
            .into_par_iter()
            .map(|l| neighbours(l).len() as u32)
            .collect();
        let needed: u64 = counts.iter().map(|&c| c as u64).sum();
        if needed > max_entries {
            return Err(ListsTooLarge {
                needed,
                mib: (needed * 4) >> 20,
                limit: max_entries,
            });
        }
        let mut offsets = Vec::with_capacity(leaves.len() + 1);
        offsets.push(0u32);
        for c in &counts {
            offsets.push(offsets.last().copied().unwrap_or(0) + c);
        }
        let list: Vec<u32> = (0..leaves.len())
            .into_par_iter()
            .flat_map_iter(neighbours)
            .collect();
        Ok(NeighbourLists { offsets, list })
    }

    pub fn mean_neighbours(&self) -> f64 {
        self.list.len() as f64 / (self.offsets.len() - 1).max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::Draw;
    use glam::Vec3;
    use rand::SeedableRng;

    fn cloud(n: usize, seed: u64, size: f64) -> Vec<LeafElement> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|_| LeafElement {
                centre: DVec3::new(
                    rng.uniform(0.0..size),
                    rng.uniform(0.0..size),
                    rng.uniform(0.0..size),
                ),
                normal: Vec3::Y,
                area: 0.01,
                species: 0,
                instance: 0,
            })
            .collect()
    }

    #[test]
    fn grid_holds_every_leaf_once_and_lists_match_brute_force() {
        let leaves = cloud(2000, 1, 5.0);
        let r = 0.6;
        let grid = NeighbourGrid::build(&leaves, r);
        let mut seen = grid.sorted.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..leaves.len() as u32).collect::<Vec<_>>());
        let lists = NeighbourLists::build(&leaves, &grid, |_| r, u64::MAX).unwrap();
        for l in (0..leaves.len()).step_by(97) {
            let brute: Vec<u32> = (0..leaves.len() as u32)
                .filter(|&i| {
                    i as usize != l && (leaves[i as usize].centre - leaves[l].centre).length() < r
                })
                .collect();
            assert_eq!(
                &lists.list[lists.offsets[l] as usize..lists.offsets[l + 1] as usize],
                &brute[..]
            );
        }
    }

    #[test]
    fn tiny_and_huge_radii_stay_bounded() {
        let leaves = cloud(500, 2, 50.0);
        let g = NeighbourGrid::build(&leaves, 1e-6);
        assert!(g.cell_count() as u64 <= MAX_CELLS);
        let g = NeighbourGrid::build(&leaves, 1e6);
        assert_eq!(g.cell_count(), 1);
    }

    #[test]
    fn oversized_lists_are_refused() {
        let leaves = cloud(300, 3, 1.0);
        let grid = NeighbourGrid::build(&leaves, 10.0);
        let e = NeighbourLists::build(&leaves, &grid, |_| 10.0, 1000).unwrap_err();
        assert_eq!(e.needed, 300 * 299);
    }
}
