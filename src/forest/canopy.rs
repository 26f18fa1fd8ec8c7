//! The canopy as a participating medium: a grid of leaf-area density `u_L` (m²/m³) over the trees,
//! for the statistical sun visibility `Att = exp(−K ∫ u_L ds)` (eq. 4-8) and a sky visibility
//! per cell (the cosine-weighted transmittance toward the upper hemisphere, eq. 4-11's `V`
//! approximated by the same medium).

use super::LeafElement;
use glam::DVec3;
use rayon::prelude::*;

/// Cells along the longest side of the field. 96 keeps the default forest's cells at ~0.3 m
/// (a few leaves wide, so the density is a density and not a leaf mask) and the field < 1 M cells.
const CELLS_LONGEST: f64 = 96.0;
/// Directions of the sky-visibility quadrature (Fibonacci, cosine-weighted about +Y).
const SKY_DIRECTIONS: usize = 32;

#[derive(Debug, Clone)]
pub struct CanopyField {
    /// World position of the min corner.
    pub origin: DVec3,
    /// Cell edge (m).
    pub cell: f64,
    pub dims: [u32; 3],
    /// `u_L` per cell, x fastest, then y, then z.
    pub density: Vec<f32>,
    /// Sky visibility per cell, when the scene has a sky.
    pub sky_visibility: Option<Vec<f32>>,
}

impl CanopyField {
    /// Builds the field over `bounds` (the trees' bounds), padded by one cell.
    pub fn build(
        leaves: &[LeafElement],
        bounds: (DVec3, DVec3),
        extinction: f64,
        with_sky_visibility: bool,
    ) -> CanopyField {
        let (lo, hi) = bounds;
        let extent = (hi - lo).max(DVec3::splat(1e-3));
        let cell = (extent.max_element() / CELLS_LONGEST).max(1e-3);
        let origin = lo - DVec3::splat(cell);
        let dims = ((extent / cell).ceil() + 2.0)
            .as_uvec3()
            .max(glam::UVec3::ONE)
            .to_array();
        let n = dims[0] as usize * dims[1] as usize * dims[2] as usize;
        let mut density = vec![0.0f32; n];
        let volume = cell * cell * cell;
        for l in leaves {
            if let Some(i) = index_of(origin, cell, dims, l.centre) {
                density[i] += (l.area as f64 / volume) as f32;
            }
        }
        let mut field = CanopyField {
            origin,
            cell,
            dims,
            density,
            sky_visibility: None,
        };
        if with_sky_visibility {
            field.sky_visibility = Some(field.sky_visibility_field(extinction));
        }
        field
    }

    pub fn extent(&self) -> DVec3 {
        DVec3::new(
            self.dims[0] as f64,
            self.dims[1] as f64,
            self.dims[2] as f64,
        ) * self.cell
    }

    /// Density of the cell containing `p` (0 outside).
    pub fn density_at(&self, p: DVec3) -> f64 {
        index_of(self.origin, self.cell, self.dims, p).map_or(0.0, |i| self.density[i] as f64)
    }

    /// Optical depth `∫ u_L ds` from `p` along `dir` to the edge of the field, stepping one cell,
    /// starting half a cell out (the leaf's own cell holds its own area).
    pub fn optical_depth(&self, p: DVec3, dir: DVec3) -> f64 {
        let mut t = 0.5 * self.cell;
        let mut depth = 0.0;
        let max_t = self.extent().length() + self.cell;
        while t < max_t {
            let q = p + dir * t;
            match index_of(self.origin, self.cell, self.dims, q) {
                Some(i) => depth += self.density[i] as f64 * self.cell,
                None if self.contains(q) => {}
                None => break,
            }
            t += self.cell;
        }
        depth
    }

    fn contains(&self, p: DVec3) -> bool {
        let r = (p - self.origin) / self.cell;
        r.x >= 0.0
            && r.y >= 0.0
            && r.z >= 0.0
            && r.x < self.dims[0] as f64
            && r.y < self.dims[1] as f64
            && r.z < self.dims[2] as f64
    }

    /// Cosine-weighted upper-hemisphere transmittance at every cell centre. Computed on a grid
    /// half as fine (visibility varies over crowns, not leaves) and trilinearly upsampled.
    fn sky_visibility_field(&self, extinction: f64) -> Vec<f32> {
        let dirs = sky_directions();
        let coarse = [
            self.dims[0].div_ceil(2).max(1),
            self.dims[1].div_ceil(2).max(1),
            self.dims[2].div_ceil(2).max(1),
        ];
        let ccell = self.cell * 2.0;
        let cvis: Vec<f32> = (0..coarse[0] as usize * coarse[1] as usize * coarse[2] as usize)
            .into_par_iter()
            .map(|i| {
                let (x, y, z) = unflatten(i, coarse);
                let p = self.origin + (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * ccell;
                let t: f64 = dirs
                    .iter()
                    .map(|d| (-extinction * self.optical_depth(p, *d)).exp())
                    .sum();
                (t / dirs.len() as f64) as f32
            })
            .collect();
        let n = self.density.len();
        (0..n)
            .into_par_iter()
            .map(|i| {
                let (x, y, z) = unflatten(i, self.dims);
                // Fine cell centre in coarse-cell units, minus half a cell for the sample grid.
                let f = |v: u32, c: u32| ((v as f64 + 0.5) / 2.0 - 0.5).clamp(0.0, (c - 1) as f64);
                trilinear(
                    &cvis,
                    coarse,
                    f(x, coarse[0]),
                    f(y, coarse[1]),
                    f(z, coarse[2]),
                )
            })
            .collect()
    }
}

fn index_of(origin: DVec3, cell: f64, dims: [u32; 3], p: DVec3) -> Option<usize> {
    let r = ((p - origin) / cell).floor();
    if r.x < 0.0 || r.y < 0.0 || r.z < 0.0 {
        return None;
    }
    let (x, y, z) = (r.x as u64, r.y as u64, r.z as u64);
    if x >= dims[0] as u64 || y >= dims[1] as u64 || z >= dims[2] as u64 {
        return None;
    }
    Some((x + dims[0] as u64 * (y + dims[1] as u64 * z)) as usize)
}

fn unflatten(i: usize, dims: [u32; 3]) -> (u32, u32, u32) {
    let (nx, ny) = (dims[0] as usize, dims[1] as usize);
    (
        (i % nx) as u32,
        ((i / nx) % ny) as u32,
        (i / (nx * ny)) as u32,
    )
}

fn trilinear(v: &[f32], d: [u32; 3], x: f64, y: f64, z: f64) -> f32 {
    let at = |x: u32, y: u32, z: u32| v[(x + d[0] * (y + d[1] * z)) as usize] as f64;
    let (x0, y0, z0) = (x.floor() as u32, y.floor() as u32, z.floor() as u32);
    let (x1, y1, z1) = (
        (x0 + 1).min(d[0] - 1),
        (y0 + 1).min(d[1] - 1),
        (z0 + 1).min(d[2] - 1),
    );
    let (fx, fy, fz) = (x - x0 as f64, y - y0 as f64, z - z0 as f64);
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let c00 = lerp(at(x0, y0, z0), at(x1, y0, z0), fx);
    let c10 = lerp(at(x0, y1, z0), at(x1, y1, z0), fx);
    let c01 = lerp(at(x0, y0, z1), at(x1, y0, z1), fx);
    let c11 = lerp(at(x0, y1, z1), at(x1, y1, z1), fx);
    lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz) as f32
}

/// Cosine-weighted directions about +Y on a Fibonacci spiral (deterministic).
fn sky_directions() -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..SKY_DIRECTIONS)
        .map(|i| {
            // Cosine-weighted: sin²θ uniform in [0,1).
            let u = (i as f64 + 0.5) / SKY_DIRECTIONS as f64;
            let sin_t = u.sqrt();
            let cos_t = (1.0 - u).sqrt();
            let phi = golden * i as f64;
            DVec3::new(sin_t * phi.cos(), cos_t, sin_t * phi.sin())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn leaf(c: DVec3, area: f32) -> LeafElement {
        LeafElement {
            centre: c,
            normal: Vec3::Y,
            area,
            species: 0,
            instance: 0,
        }
    }

    #[test]
    fn density_integrates_to_leaf_area() {
        let leaves: Vec<_> = (0..100)
            .map(|i| {
                leaf(
                    DVec3::new((i % 10) as f64 * 0.3, 1.0 + (i / 10) as f64 * 0.2, 0.5),
                    0.01,
                )
            })
            .collect();
        let f = CanopyField::build(
            &leaves,
            (DVec3::ZERO, DVec3::new(3.0, 3.0, 1.0)),
            0.5,
            false,
        );
        let total: f64 = f.density.iter().map(|&d| d as f64).sum::<f64>() * f.cell.powi(3);
        assert!((total - 1.0).abs() < 1e-4, "total leaf area {total}");
    }

    #[test]
    fn empty_canopy_sees_the_whole_sky() {
        let f = CanopyField::build(&[], (DVec3::ZERO, DVec3::ONE), 0.5, true);
        assert!(f
            .sky_visibility
            .unwrap()
            .iter()
            .all(|&v| (v - 1.0).abs() < 1e-6));
    }

    #[test]
    fn a_slab_of_foliage_attenuates_as_beer_lambert() {
        // A horizontal slab of leaf-area index 2 above the sample point: straight up the optical
        // depth is LAI, so the transmittance is exp(−K·LAI).
        let mut leaves = Vec::new();
        let n = 60;
        for i in 0..n {
            for j in 0..n {
                for k in 0..4 {
                    let c = DVec3::new(
                        i as f64 * 0.1 + 0.05,
                        2.0 + k as f64 * 0.1,
                        j as f64 * 0.1 + 0.05,
                    );
                    leaves.push(leaf(c, 0.005));
                }
            }
        }
        let f = CanopyField::build(
            &leaves,
            (DVec3::ZERO, DVec3::new(6.0, 3.0, 6.0)),
            0.5,
            false,
        );
        let lai = 4.0 * 0.005 / 0.01;
        // The grid aliases individual leaves into columns, so the optical depth of one column is not
        // the LAI, but its mean over the slab's interior is (the medium conserves leaf area).
        let m = 64; // one sample per cell column: 4 m / 0.0625 m
        let depth: f64 = (0..m * m)
            .map(|s| {
                let (x, z) = (
                    1.0 + 4.0 * (s % m) as f64 / m as f64,
                    1.0 + 4.0 * (s / m) as f64 / m as f64,
                );
                f.optical_depth(DVec3::new(x + 0.013, 0.5, z + 0.007), DVec3::Y)
            })
            .sum::<f64>()
            / (m * m) as f64;
        assert!(
            (depth - lai).abs() < 0.05 * lai,
            "mean optical depth {depth} vs LAI {lai}"
        );
    }
}
