//! A canopy plot repeated on a grid (docs/canopy.md "The approximation's flux budget"): the
//! periodic plot's cell — the ground square and the trees on it — copied `n × n` times side by
//! side, so that the cell in the middle has the neighbours the infinite tiling would give it
//! (their shadows, the light they exchange with it) in a renderer that knows no periodic
//! boundary. Figures are then taken over the middle cell alone.

use super::{Forest, GroundSquare, Instance};
use crate::scene::GroundExtent;
use glam::DVec3;

/// Why a forest cannot be tiled.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TilingError {
    #[error(
        "a tiled plot needs a square `[ground]` (`extent = \"square\"`): its square is the cell"
    )]
    NoSquareGround,
    #[error("tiles must be an odd number (the plot's own cell in the middle), got {0}")]
    EvenTiles(u32),
}

/// Where the middle cell's elements are in a tiled forest ([`Forest::tiled`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MiddleCell {
    /// Side of the cell (m): the original ground square's.
    pub cell: f64,
    /// Tiles per side.
    pub tiles: u32,
    /// The original forest's instances and leaves come first: instances `0..instances` and
    /// leaves `0..leaves` are the middle cell's.
    pub instances: usize,
    pub leaves: usize,
}

impl MiddleCell {
    /// Whether a point lies over the middle cell (x and z within half a cell of the origin; the
    /// −x and −z sides in, the +x and +z sides out, as in the tiling).
    pub fn contains(&self, p: DVec3) -> bool {
        let h = 0.5 * self.cell;
        (-h..h).contains(&p.x) && (-h..h).contains(&p.z)
    }
}

/// The lowest and the highest leaf centre's height (m; the ground at y = 0), `None` without
/// leaves.
pub fn leaf_heights(forest: &Forest) -> Option<(f64, f64)> {
    let (lo, hi) = forest
        .leaves
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), l| {
            (lo.min(l.centre.y), hi.max(l.centre.y))
        });
    lo.is_finite().then_some((lo, hi))
}

/// Equal height layers between a plot's lowest and highest leaf centre (m above the ground, the
/// ground at y = 0), for absorption profiles: `(bottom, top)` per layer, bottom first; empty
/// without leaves or layers.
pub fn height_layers(forest: &Forest, layers: usize) -> Vec<(f64, f64)> {
    let Some((lo, hi)) = leaf_heights(forest).filter(|_| layers > 0) else {
        return Vec::new();
    };
    let step = (hi - lo) / layers as f64;
    (0..layers)
        .map(|k| (lo + k as f64 * step, lo + (k + 1) as f64 * step))
        .collect()
}

/// The layer of [`height_layers`] a height falls in (heights beyond the ends in the end layers).
pub fn layer_of(layers: &[(f64, f64)], y: f64) -> usize {
    layers
        .iter()
        .position(|&(_, top)| y < top)
        .unwrap_or(layers.len().saturating_sub(1))
}

impl Forest {
    /// This forest's plot tiled `tiles × tiles` (odd) around itself: every instance copied to
    /// each other cell (offsets of whole cells in x and z), the ground square `tiles` times as
    /// wide with its patches of the same size on the same lines (the middle cell's patches are
    /// exactly the original's). The original instances and leaves keep their indices (first).
    pub fn tiled(&self, tiles: u32) -> Result<(Forest, MiddleCell), TilingError> {
        if tiles.is_multiple_of(2) {
            return Err(TilingError::EvenTiles(tiles));
        }
        let ground = self
            .ground
            .as_ref()
            .filter(|g| g.extent == GroundExtent::Square)
            .ok_or(TilingError::NoSquareGround)?;
        let cell = ground.size;
        let (grid, _) = ground.patches(0);
        let mut out = self.clone();
        // Patches of the original's size: `tiles · n` per side, the cell's lines among them (a
        // hair wider so that `ceil` does not round up to one more).
        out.ground = Some(GroundSquare {
            size: cell * tiles as f64,
            patch_size: grid.patch * (1.0 + 1e-9),
            ..ground.clone()
        });
        let half = (tiles / 2) as i64;
        let offsets = (-half..=half)
            .flat_map(|i| (-half..=half).map(move |j| (i, j)))
            .filter(|&o| o != (0, 0));
        for (i, j) in offsets {
            let shift = DVec3::new(i as f64 * cell, 0.0, j as f64 * cell);
            for (k, inst) in self.instances.iter().enumerate() {
                let end = self
                    .instances
                    .get(k + 1)
                    .map_or(self.leaves.len(), |n| n.leaf_base as usize);
                let id = out.instances.len() as u32;
                let mut transform = inst.transform;
                transform.translation += shift;
                out.instances.push(Instance {
                    transform,
                    leaf_base: out.leaves.len() as u32,
                    ..*inst
                });
                out.leaves
                    .extend(self.leaves[inst.leaf_base as usize..end].iter().map(|l| {
                        super::LeafElement {
                            centre: l.centre + shift,
                            instance: id,
                            ..*l
                        }
                    }));
            }
        }
        Ok((
            out,
            MiddleCell {
                cell,
                tiles,
                instances: self.instances.len(),
                leaves: self.leaves.len(),
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    fn plot() -> Forest {
        let scene = Scene::from_toml(
            r#"
[ground]
size = 6.0
patch_size = 0.5
[[species]]
name = "oak"
leaves = 300
height = 2.0
[[tree]]
species = "oak"
position = [1.0, 0.0, -0.5]
[[tree]]
species = "oak"
position = [-1.5, 0.0, 1.0]
"#,
            "plot.toml",
            std::path::Path::new("."),
            &[],
        )
        .expect("scene");
        Forest::build(&scene).expect("forest")
    }

    #[test]
    fn tiles_copy_every_tree_into_every_cell_and_keep_the_middle_first() {
        let f = plot();
        let (t, middle) = f.tiled(3).expect("tiled");
        assert_eq!(t.instances.len(), 9 * f.instances.len());
        assert_eq!(t.leaves.len(), 9 * f.leaves.len());
        assert_eq!(&t.leaves[..f.leaves.len()], &f.leaves[..]);
        assert_eq!(middle.leaves, f.leaves.len());
        // Each leaf's instance holds it, and its copies are whole cells apart.
        for (k, inst) in t.instances.iter().enumerate() {
            let l = &t.leaves[inst.leaf_base as usize];
            assert_eq!(l.instance, k as u32);
        }
        let centre = |l: &super::super::LeafElement| l.centre;
        let in_middle = t
            .leaves
            .iter()
            .filter(|l| middle.contains(centre(l)))
            .count();
        assert_eq!(
            in_middle,
            f.leaves.len(),
            "the middle cell holds the original leaves"
        );
        // The ground: three times as wide, patches of the same size on the same lines.
        let (g0, p0) = f.ground.as_ref().unwrap().patches(0);
        let (g3, p3) = t.ground.as_ref().unwrap().patches(0);
        assert_eq!(g3.n, 3 * g0.n);
        assert!((g3.patch - g0.patch).abs() < 1e-9);
        let mut middle_patches: Vec<_> = p3
            .iter()
            .filter(|p| middle.contains(p.centre))
            .map(|p| p.centre)
            .collect();
        middle_patches.sort_by(|a, b| (a.z, a.x).partial_cmp(&(b.z, b.x)).unwrap());
        assert_eq!(middle_patches.len(), p0.len());
        for (a, b) in middle_patches.iter().zip(&p0) {
            assert!((*a - b.centre).length() < 1e-9);
        }
    }

    /// A cell that is no whole number of patches (5 m over 0.3 m: 17 patches of 0.294 m): the
    /// tiled ground still has three times as many per side, on the same lines.
    #[test]
    fn patches_keep_their_lines_when_the_cell_is_no_whole_number_of_them() {
        let mut f = plot();
        if let Some(g) = &mut f.ground {
            g.size = 5.0;
            g.patch_size = 0.3;
        }
        for tiles in [3, 5, 9] {
            let (t, middle) = f.tiled(tiles).expect("tiled");
            let (g1, p1) = f.ground.as_ref().unwrap().patches(0);
            let (gt, pt) = t.ground.as_ref().unwrap().patches(0);
            assert_eq!(gt.n, tiles * g1.n, "{tiles} tiles");
            let inside: Vec<_> = pt.iter().filter(|p| middle.contains(p.centre)).collect();
            assert_eq!(inside.len(), p1.len(), "{tiles} tiles");
            assert!(inside
                .iter()
                .all(|p| p1.iter().any(|q| (p.centre - q.centre).length() < 1e-9)));
        }
    }

    #[test]
    fn height_layers_span_the_leaves_and_take_every_height() {
        let f = plot();
        let layers = height_layers(&f, 4);
        assert_eq!(layers.len(), 4);
        let lowest = f
            .leaves
            .iter()
            .map(|l| l.centre.y)
            .fold(f64::INFINITY, f64::min);
        let highest = f.leaves.iter().map(|l| l.centre.y).fold(0.0, f64::max);
        assert!((layers[0].0 - lowest).abs() < 1e-12 && (layers[3].1 - highest).abs() < 1e-9);
        assert!(layers.windows(2).all(|w| (w[0].1 - w[1].0).abs() < 1e-12));
        assert_eq!(layer_of(&layers, lowest - 1.0), 0);
        assert_eq!(layer_of(&layers, 0.5 * (layers[1].0 + layers[1].1)), 1);
        assert_eq!(layer_of(&layers, highest + 1.0), 3);
        assert!(height_layers(&f, 0).is_empty());
    }

    #[test]
    fn only_odd_tiles_of_a_square_ground() {
        let f = plot();
        assert_eq!(f.tiled(2).unwrap_err(), TilingError::EvenTiles(2));
        let mut open = f.clone();
        open.ground = None;
        assert_eq!(open.tiled(3).unwrap_err(), TilingError::NoSquareGround);
        let (one, _) = f.tiled(1).expect("one tile");
        assert_eq!(one.leaves, f.leaves);
    }
}
