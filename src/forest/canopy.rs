//! The canopy as a participating medium: a grid of leaf-area density `u_L` (m²/m³) over the trees,
//! for the statistical sun visibility `Att = exp(−K ∫ u_L ds)` (eq. 4-8) and a sky visibility
//! per cell (eq. 4-11's `V` approximated by the same medium: the transmittance toward the upper
//! hemisphere, cosine-weighted about the receiving face's normal, as a linear function of that
//! normal, [`SkyVisibility`]), and per exchange element the transmittance toward the ground
//! below (the ground-plane term's visibility, docs/lighting.md "Ground and bark").

use super::{Forest, LeafElement};
use glam::DVec3;
use rayon::prelude::*;

/// Cells along the longest side of the field. 96 keeps the default forest's cells at ~0.3 m
/// (a few leaves wide, so the density is a density and not a leaf mask) and the field < 1 M cells.
const CELLS_LONGEST: f64 = 96.0;
/// Directions of the sky-visibility quadrature (Fibonacci, uniform over the upper hemisphere,
/// so that lobes about horizontal normals have as many as the zenith's; as many as the earlier
/// cosine-weighted set had, so the march costs what it did).
const SKY_DIRECTIONS: usize = 32;
/// Directions of the ground-plane quadrature (the same spiral, about −Y; `glsl/exchange.glsl`
/// `ground_direction` mirrors [`ground_directions`]).
pub const GROUND_DIRECTIONS: usize = 16;
/// Ground views are held in 8 bits (`indirect::GroundView`): below half a step a transmittance
/// is stored as 0, so the march toward the ground stops there.
pub const GROUND_VIEW_FLOOR: f64 = 0.5 / 255.0;
/// The sky-visibility march stops below this transmittance (a direction that adds < 1e-6 of the
/// mean).
const SKY_VIEW_FLOOR: f64 = 1e-6;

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
    pub sky_visibility: Option<Vec<SkyVisibility>>,
}

/// A cell's sky visibility as a function of the receiving face's normal `n`:
/// `V(n) = clamp(w₀ + w·n, 0, 1)` (`[w₀, w_x, w_y, w_z]`, `glsl/lighting.glsl`
/// `sky_visibility_both_faces`).
///
/// `V(n)` stands for `∫ T(ω) max(n·ω, 0) dω / ∫ max(n·ω, 0) dω` over the upper hemisphere `ω_y > 0`
/// (the sky the face sees, `T` the canopy's transmittance `exp(−K ∫ u_L ds)` toward `ω`). It is
/// measured for five normals — up and the four horizontal axes — and fitted: `w₀ + w_y` is the
/// upward value exactly, `w₀` the horizontal ones' mean, `w_x`, `w_z` half their differences
/// along each axis. In the open every `T` is 1 and so is `V(n)`, for every normal.
pub type SkyVisibility = [f32; 4];

/// [`SkyVisibility`] at normal `n`.
pub fn sky_visibility_at(v: SkyVisibility, n: DVec3) -> f64 {
    (v[0] as f64 + v[1] as f64 * n.x + v[2] as f64 * n.y + v[3] as f64 * n.z).clamp(0.0, 1.0)
}

/// The measured correction of the field's turbid sky visibility for one material's faces (a
/// species' leaves or its bark): `V' = min(1, a · V^b)` with `V` the field's [`SkyVisibility`]
/// (`glsl/lighting.glsl` `sky_visibility_both_faces`; measured by
/// `crate::reference::sky_view`, docs/lighting.md "The measured sky view"). The field resolves the
/// crowns at its cells' scale and treats the leaves within a cell as a uniform density: what it
/// misses — a leaf's own twig and branch, the clumping of the foliage, the branches' bark, and
/// the gaps between a few leaves per cell, through which more sky passes than a smooth density
/// lets through — changes the sky a leaf really sees: `a` is the part that does not depend on how
/// deep in the canopy the face is, `b` how much faster than the field's the view closes with
/// depth. `IDENTITY` (`a = b = 1`) is the field alone.
pub type SkyViewFit = crate::fit::PowerFit;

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

    /// The sky visibility `V(n)` of a face of normal `n` at `p` with the measured correction `fit`
    /// of its material, as the GPU reads it (`glsl/lighting.glsl` `sky_visibility_both_faces`:
    /// the field's cells as texels, trilinear between their centres, corrected; 1 outside the
    /// field); `None` when the field has no sky visibility.
    pub fn sky_visibility(&self, p: DVec3, n: DVec3, fit: SkyViewFit) -> Option<f64> {
        let field = self.sky_visibility.as_ref()?;
        let uvw = (p - self.origin) / self.extent();
        if uvw.min_element() < 0.0 || uvw.max_element() > 1.0 {
            return Some(1.0);
        }
        let texel = |u: f64, n: u32| (u * n as f64 - 0.5).clamp(0.0, (n - 1) as f64);
        let (x, y, z) = (
            texel(uvw.x, self.dims[0]),
            texel(uvw.y, self.dims[1]),
            texel(uvw.z, self.dims[2]),
        );
        let v: SkyVisibility =
            std::array::from_fn(|k| trilinear(|i| field[i][k], self.dims, x, y, z));
        Some(fit.apply(sky_visibility_at(v, n)))
    }

    /// Optical depth `∫ u_L ds` from `p` along `dir` to the edge of the field, stepping one cell,
    /// starting half a cell out (the leaf's own cell holds its own area).
    pub fn optical_depth(&self, p: DVec3, dir: DVec3) -> f64 {
        self.march(p, dir, None, f64::INFINITY)
    }

    /// The transmittance `exp(−K ∫ u_L ds)` from an element at `p` (of area `own_area`) along
    /// each of the [`ground_directions`] to the edge of the field: how much of the ground each
    /// direction of the ground-plane quadrature sees through the canopy, the same medium as eq.
    /// 4-8's `Att`. The element's own area is not in its way. A march stops once the
    /// transmittance is below [`GROUND_VIEW_FLOOR`] (what the GPU's 8 bits hold as 0).
    pub fn ground_transmittances(
        &self,
        p: DVec3,
        own_area: f64,
        extinction: f64,
    ) -> [f64; GROUND_DIRECTIONS] {
        let own = index_of(self.origin, self.cell, self.dims, p).map(|i| (i, own_area));
        let max_depth = -GROUND_VIEW_FLOOR.ln() / extinction.max(1e-12);
        ground_directions().map(|d| (-extinction * self.march(p, d, own, max_depth)).exp())
    }

    /// `∫ u_L ds` along `p + t·dir`, sampled one cell apart from `t = cell/2` until the first
    /// sample outside the field or until the depth exceeds `max_depth`; `own`: a cell and an area
    /// taken out of that cell's density (an element is not in its own way).
    ///
    /// The samples are taken in cell units (`r = (p − origin)/cell + (k + ½)·dir`), so a step is
    /// three integer adds and an index: this march is most of the scene's CPU setup (the sky
    /// visibility field, every element's ground view).
    fn march(&self, p: DVec3, dir: DVec3, own: Option<(usize, f64)>, max_depth: f64) -> f64 {
        // The samples walk in 32.32 fixed point (cell units): three integer adds per step, the
        // cell index from the integer parts, the bounds check one unsigned compare per axis (a
        // negative coordinate wraps above the field). The positions differ from the exact
        // `r0 + (k + ½)·dir` by under 2⁻³² cell per step.
        const ONE: f64 = (1u64 << 32) as f64;
        let r0 = (p - self.origin) / self.cell + dir * 0.5;
        let fixed = |x: f64| (x * ONE) as i64;
        let (mut x, mut y, mut z) = (fixed(r0.x), fixed(r0.y), fixed(r0.z));
        let (dx, dy, dz) = (fixed(dir.x), fixed(dir.y), fixed(dir.z));
        let [nx, ny, nz] = self.dims.map(|n| n as u64);
        let (sx, sxy) = (nx as usize, (nx * ny) as usize);
        let own_density = own.map(|(i, a)| (i, (a / (self.cell * self.cell * self.cell)) as f32));
        // Samples at t = (k + ½)·cell < |extent| + cell: past that the ray has left the box.
        let steps = ((self.extent().length() / self.cell + 1.0) - 0.5)
            .ceil()
            .max(0.0) as usize;
        let mut sum = 0.0f32;
        let limit = (max_depth / self.cell).min(f32::MAX as f64) as f32;
        for _ in 0..steps {
            let (cx, cy, cz) = ((x as u64) >> 32, (y as u64) >> 32, (z as u64) >> 32);
            if cx >= nx || cy >= ny || cz >= nz {
                break;
            }
            let i = cx as usize + sx * cy as usize + sxy * cz as usize;
            let mut u = self.density[i];
            if let Some((own, own_u)) = own_density {
                if own == i {
                    u = (u - own_u).max(0.0);
                }
            }
            sum += u;
            if sum > limit {
                break;
            }
            x = x.wrapping_add(dx);
            y = y.wrapping_add(dy);
            z = z.wrapping_add(dz);
        }
        sum as f64 * self.cell
    }

    /// [`SkyVisibility`] at every cell centre. Computed on a grid half as fine (visibility varies
    /// over crowns, not leaves) and trilinearly upsampled.
    fn sky_visibility_field(&self, extinction: f64) -> Vec<SkyVisibility> {
        let dirs = sky_directions();
        // Per normal (up, +x, −x, +z, −z) each direction's weight max(n·ω, 0), normalised over
        // the quadrature itself, so that a clear sky gives exactly 1.
        let normals = [DVec3::Y, DVec3::X, -DVec3::X, DVec3::Z, -DVec3::Z];
        let weights: Vec<[f64; 5]> = dirs
            .iter()
            .map(|d| normals.map(|n| n.dot(*d).max(0.0)))
            .collect();
        let sums = (0..5)
            .map(|k| weights.iter().map(|w| w[k]).sum::<f64>())
            .collect::<Vec<_>>();
        let coarse = [
            self.dims[0].div_ceil(2).max(1),
            self.dims[1].div_ceil(2).max(1),
            self.dims[2].div_ceil(2).max(1),
        ];
        let ccell = self.cell * 2.0;
        let max_depth = -SKY_VIEW_FLOOR.ln() / extinction.max(1e-12);
        let cvis: Vec<SkyVisibility> =
            (0..coarse[0] as usize * coarse[1] as usize * coarse[2] as usize)
                .into_par_iter()
                .map(|i| {
                    let (x, y, z) = unflatten(i, coarse);
                    let p = self.origin + (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * ccell;
                    let mut v = [0.0f64; 5];
                    for (d, w) in dirs.iter().zip(&weights) {
                        let t = (-extinction * self.march(p, *d, None, max_depth)).exp();
                        for k in 0..5 {
                            v[k] += t * w[k];
                        }
                    }
                    let v: Vec<f64> = (0..5).map(|k| v[k] / sums[k]).collect();
                    let w0 = (v[1] + v[2] + v[3] + v[4]) / 4.0;
                    [w0, (v[1] - v[2]) / 2.0, v[0] - w0, (v[3] - v[4]) / 2.0].map(|x| x as f32)
                })
                .collect();
        let n = self.density.len();
        (0..n)
            .into_par_iter()
            .map(|i| {
                let (x, y, z) = unflatten(i, self.dims);
                // Fine cell centre in coarse-cell units, minus half a cell for the sample grid.
                let f = |v: u32, c: u32| ((v as f64 + 0.5) / 2.0 - 0.5).clamp(0.0, (c - 1) as f64);
                let (fx, fy, fz) = (f(x, coarse[0]), f(y, coarse[1]), f(z, coarse[2]));
                std::array::from_fn(|k| trilinear(|i| cvis[i][k], coarse, fx, fy, fz))
            })
            .collect()
    }
}

/// `G` of the spherical leaf-angle distribution: the mean projected leaf area per unit leaf area.
pub const SPHERICAL_G: f64 = 0.5;

/// Cells per side at most of [`ground_cover`]'s grid (each at least 1 m).
const COVER_CELLS: usize = 256;

/// The canopy's cover of a ground square of side `size` centred on the origin: the mean over the
/// square of `1 − exp(−G · LAI)`, the vertical Beer–Lambert interception of a column of leaf-area
/// index `LAI` (the leaves' area over the column's, leaves binned by centre into cells of at
/// least 1 m, `G` = [`SPHERICAL_G`]). Leaves beyond the square do not count.
pub fn ground_cover(leaves: &[LeafElement], size: f64) -> f64 {
    if size.is_nan() || size <= 0.0 {
        return 0.0;
    }
    let n = (size.floor() as usize).clamp(1, COVER_CELLS);
    let cell = size / n as f64;
    let mut lai = vec![0.0f64; n * n];
    for l in leaves {
        let (u, v) = (
            (l.centre.x / size + 0.5) * n as f64,
            (l.centre.z / size + 0.5) * n as f64,
        );
        if (0.0..n as f64).contains(&u) && (0.0..n as f64).contains(&v) {
            lai[v as usize * n + u as usize] += l.area as f64 / (cell * cell);
        }
    }
    lai.iter()
        .map(|l| 1.0 - (-SPHERICAL_G * l).exp())
        .sum::<f64>()
        / (n * n) as f64
}

/// Automatic σ for one species: the mean free path `ℓ = 1/(G·u_L)` in its crowns
/// (docs/lighting.md "Choosing σ"), with `u_L` the leaf-area density of a crown: the species' total leaf area of one
/// tree over the volume of the crown's ellipsoid. The ellipsoid's semi-axes come from the spread of
/// the leaf centres (a uniform solid ellipsoid of semi-axis `a` has variance `a²/5` along it), so a
/// few stray leaves do not inflate it as a bounding box would. `None` when the species has no
/// leaves in the forest.
pub fn auto_sigma(forest: &Forest, species: u32) -> Option<f64> {
    let inst = forest.instances.iter().position(|i| i.species == species)?;
    let leaves: Vec<&LeafElement> = forest
        .leaves
        .iter()
        .filter(|l| l.instance == inst as u32)
        .collect();
    crown_mean_free_path(&leaves)
}

/// `ℓ = 1/(G·u_L)` of one crown (see [`auto_sigma`]).
pub fn crown_mean_free_path(leaves: &[&LeafElement]) -> Option<f64> {
    if leaves.len() < 2 {
        return None;
    }
    let n = leaves.len() as f64;
    let mean = leaves.iter().map(|l| l.centre).sum::<DVec3>() / n;
    let var = leaves
        .iter()
        .map(|l| (l.centre - mean) * (l.centre - mean))
        .sum::<DVec3>()
        / n;
    let semi = (var * 5.0).max(DVec3::splat(1e-6)).powf(0.5);
    let volume = 4.0 / 3.0 * std::f64::consts::PI * semi.x * semi.y * semi.z;
    let area: f64 = leaves.iter().map(|l| l.area as f64).sum();
    let density = area / volume;
    (density > 0.0).then(|| 1.0 / (SPHERICAL_G * density))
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

/// Trilinear interpolation of the grid `v` (by flat index) of dimensions `d` at cell coordinates
/// (x, y, z).
fn trilinear(v: impl Fn(usize) -> f32, d: [u32; 3], x: f64, y: f64, z: f64) -> f32 {
    let at = |x: u32, y: u32, z: u32| v((x + d[0] * (y + d[1] * z)) as usize) as f64;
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

/// The ground-plane quadrature's directions: [`GROUND_DIRECTIONS`] uniform in solid angle over the
/// lower hemisphere (`cos θ = 1 − (i + ½)/n` from −Y, azimuth `i` golden angles). Uniform rather
/// than cosine-weighted about −Y: a tilted face weights its directions by its own cosine
/// (`indirect::oracle::face_weight`), most near its horizon, and the uniform set reaches 88° from
/// the nadir (a cosine-weighted set of 16, 80°): from a trunk's base it meets the ground 32 times
/// its height away, past the trees' shade.
pub fn ground_directions() -> [DVec3; GROUND_DIRECTIONS] {
    std::array::from_fn(|i| uniform_hemisphere_direction(i, GROUND_DIRECTIONS, -1.0))
}

/// The sky-visibility quadrature: [`SKY_DIRECTIONS`] directions uniform in solid angle over the
/// upper hemisphere (`cos θ = 1 − (i + ½)/n`), azimuth `i` golden angles.
fn sky_directions() -> Vec<DVec3> {
    (0..SKY_DIRECTIONS)
        .map(|i| uniform_hemisphere_direction(i, SKY_DIRECTIONS, 1.0))
        .collect()
}

/// Direction `i` of `n` uniform in solid angle over the hemisphere about `up`·Y (`up` = ±1) on a
/// Fibonacci spiral (deterministic): `cos θ = 1 − (i + ½)/n`, azimuth `i` golden angles.
fn uniform_hemisphere_direction(i: usize, n: usize, up: f64) -> DVec3 {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let cos_t = 1.0 - (i as f64 + 0.5) / n as f64;
    let sin_t = (1.0 - cos_t * cos_t).sqrt();
    let phi = golden * i as f64;
    DVec3::new(sin_t * phi.cos(), up * cos_t, sin_t * phi.sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_uniform_layer_covers_the_ground_by_beer_lambert() {
        // Leaves of 0.01 m² on a 0.1 m lattice over a 10 m square: LAI 1 in every cell (the
        // areas are f32).
        let mut leaves = Vec::new();
        for i in 0..100 {
            for k in 0..100 {
                leaves.push(LeafElement {
                    centre: DVec3::new(-4.95 + 0.1 * i as f64, 2.0, -4.95 + 0.1 * k as f64),
                    normal: glam::Vec3::Y,
                    area: 0.01,
                    species: 0,
                    instance: 0,
                });
            }
        }
        let cover = ground_cover(&leaves, 10.0);
        assert!((cover - (1.0 - (-0.5f64).exp())).abs() < 1e-6, "{cover}");
        // The same leaves over a square four times as large cover a quarter of it.
        let cover = ground_cover(&leaves, 20.0);
        assert!(
            (cover - 0.25 * (1.0 - (-0.5f64).exp())).abs() < 1e-6,
            "{cover}"
        );
        assert_eq!(ground_cover(&[], 10.0), 0.0);
        assert_eq!(ground_cover(&leaves, 0.0), 0.0);
    }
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
        let normals = [DVec3::Y, -DVec3::Y, DVec3::X, DVec3::new(0.6, -0.48, 0.64)];
        for v in f.sky_visibility.unwrap() {
            for n in normals {
                assert!((sky_visibility_at(v, n) - 1.0).abs() < 1e-6, "{v:?} at {n}");
            }
        }
    }

    /// Below a slab of foliage, a face sees the sky through it and, toward the horizon, past its
    /// edge: `V(n)` (transmittance cosine-weighted about `n` over the upper hemisphere) against
    /// the same integral by a fine midpoint quadrature over the slab's exact Beer–Lambert
    /// transmittance, for a face looking up and faces looking sideways and tilted. The field's
    /// own error: 32 directions, the density sampled one cell apart along each ray, the linear
    /// fit in `n`.
    #[test]
    fn sky_visibility_below_a_slab_follows_the_face_normal() {
        let (u, k) = (0.5, 0.5);
        let mut field = slab_field(u);
        field.sky_visibility = Some(field.sky_visibility_field(k));
        let p = DVec3::new(4.8, 1.0, 4.8);
        let v = field.sky_visibility.as_ref().unwrap()
            [index_of(field.origin, field.cell, field.dims, p).expect("inside")];
        // The slab y ∈ [2, 4), x, z ∈ [0, 9.6): the length of the ray from p along d inside it.
        let inside = |d: DVec3| {
            let (t0, t1) = ((2.0 - p.y) / d.y, (4.0 - p.y) / d.y);
            let mut t_exit = t1;
            for (o, c) in [(p.x, d.x), (p.z, d.z)] {
                if c.abs() > 1e-12 {
                    t_exit = t_exit.min(((if c > 0.0 { 9.6 } else { 0.0 }) - o) / c);
                }
            }
            (t_exit - t0).max(0.0)
        };
        let closed = |n: DVec3| {
            let (m, mut num, mut den) = (400, 0.0, 0.0);
            for i in 0..m {
                let cos_t = 1.0 - (i as f64 + 0.5) / m as f64; // uniform in solid angle
                let sin_t = (1.0 - cos_t * cos_t).sqrt();
                for j in 0..2 * m {
                    let phi = std::f64::consts::TAU * (j as f64 + 0.5) / (2 * m) as f64;
                    let d = DVec3::new(sin_t * phi.cos(), cos_t, sin_t * phi.sin());
                    let w = n.dot(d).max(0.0);
                    num += w * (-k * u * inside(d)).exp();
                    den += w;
                }
            }
            num / den
        };
        let tilted = DVec3::new(0.6, 0.48, 0.64).normalize();
        for n in [DVec3::Y, DVec3::X, -DVec3::Z, tilted] {
            let (got, want) = (sky_visibility_at(v, n), closed(n));
            println!("n = {n:.2}: V {got:.4}, closed form {want:.4}");
            assert!(
                (got - want).abs() < 0.03,
                "n = {n}: V {got:.4}, closed form {want:.4}"
            );
        }
        // The sideways face sees the open horizon under the slab: more sky than the upward one
        // (the earlier, normal-blind visibility gave every face the upward value), by the closed
        // form's margin.
        let side = sky_visibility_at(v, DVec3::X) - sky_visibility_at(v, DVec3::Y);
        let want = closed(DVec3::X) - closed(DVec3::Y);
        assert!(
            want > 0.09 && (side - want).abs() < 0.02,
            "side − up: {side:.4} vs {want:.4}"
        );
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

    /// One leaf per cell of a slab `y ∈ [2, 4)` m over a 9.6 m square, each holding `u · cell³` of
    /// area (density `u`); the field spans the slab, the air down to the ground at y = 0 and up
    /// to y = 6.
    fn slab_field(u: f64) -> CanopyField {
        let side = 9.6;
        let cell = side / CELLS_LONGEST; // the field's own cell for these bounds
        let mut leaves = Vec::new();
        let n = (side / cell).round() as i32;
        for i in 0..n {
            for j in 0..(2.0 / cell).round() as i32 {
                for k in 0..n {
                    let c = DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * cell;
                    leaves.push(leaf(c + DVec3::Y * 2.0, (u * cell * cell * cell) as f32));
                }
            }
        }
        CanopyField::build(
            &leaves,
            (DVec3::ZERO, DVec3::new(side, 6.0, side)),
            0.5,
            false,
        )
    }

    #[test]
    fn ground_directions_are_unit_downward_and_uniform_in_solid_angle() {
        let d = ground_directions();
        for v in &d {
            assert!((v.length() - 1.0).abs() < 1e-12 && v.y < 0.0, "{v}");
        }
        // Uniform in solid angle: E[cos θ] = 1/2 (exact for the midpoint rule in cos θ), and
        // E[cos² θ] = 1/3 within the rule's 1/(12 n²).
        let n = d.len() as f64;
        let mean_cos = d.iter().map(|v| -v.y).sum::<f64>() / n;
        assert!((mean_cos - 0.5).abs() < 1e-12, "{mean_cos}");
        let mean_cos2 = d.iter().map(|v| v.y * v.y).sum::<f64>() / n;
        assert!(
            (mean_cos2 - 1.0 / 3.0).abs() <= 1.0 / (12.0 * n * n) + 1e-12,
            "{mean_cos2}"
        );
        // The outermost direction is within 2° of the horizon.
        let lowest = d.iter().map(|v| -v.y).fold(1.0, f64::min);
        assert!(lowest.acos().to_degrees() > 88.0, "{lowest}");
    }

    /// Through a uniform slab of density `u` and thickness `t` below, direction k sees the ground
    /// with `exp(−K u t / cos θ_k)` (Beer–Lambert): the march samples the density one cell length
    /// apart along the ray, so its optical depth is within one sample's `u · cell` of the closed
    /// form.
    #[test]
    fn ground_transmittance_through_a_uniform_slab_is_beer_lambert() {
        let (u, k) = (1.5, 0.5);
        let field = slab_field(u);
        let p = DVec3::new(4.8, 5.0, 4.8); // 1 m above the slab, over its centre
        let t = field.ground_transmittances(p, 0.0, k);
        for (i, d) in ground_directions().iter().enumerate() {
            // Rays leaving the slab's side before its bottom cross less of it: skip them.
            let reach = 3.0 * d.x.hypot(d.z) / -d.y;
            if reach > 4.5 {
                continue;
            }
            let depth = u * 2.0 / -d.y;
            let got = -t[i].ln() / k;
            let step = u * field.cell * (1.0 + 1e-6);
            assert!(
                (got - depth).abs() <= step,
                "direction {i} ({d}): optical depth {got:.4}, Beer–Lambert {depth:.4} (± {step:.4})"
            );
        }
        // Clear air: nothing in the way.
        let empty = CanopyField::build(&[], (DVec3::ZERO, DVec3::splat(9.6)), k, false);
        assert!(empty
            .ground_transmittances(p, 0.0, k)
            .iter()
            .all(|&t| t == 1.0));
    }

    /// A lone leaf is not in its own way, however small its cell.
    #[test]
    fn a_leaf_does_not_shadow_its_own_view_of_the_ground() {
        let l = leaf(DVec3::new(0.0, 1.0, 0.0), 0.0025);
        let field = CanopyField::build(&[l], (l.centre - 0.025, l.centre + 0.025), 0.5, false);
        let t = field.ground_transmittances(l.centre, l.area as f64, 0.5);
        assert!(t.iter().all(|&t| (t - 1.0).abs() < 1e-9), "{t:?}");
    }
}
