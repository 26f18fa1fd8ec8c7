//! Importance sampling of the sky: a piecewise-constant distribution over the upper hemisphere,
//! tabulated from the sky model on a (θ, φ) grid, mixed with a little uniform-hemisphere density
//! so that no direction the sky lights has zero probability.
//!
//! Cells are `Δθ × Δφ` in the equirect angles of docs/lighting.md "Sky" (θ from the zenith, φ = 2πu from north toward east,
//! via [`crate::sky::equirect_direction`]). A cell's weight is the largest channel of the radiance,
//! maximised over a 3 × 3 grid of points in it, times its solid angle; inside a cell directions
//! are uniform in solid angle. `pdf` is the exact density of `sample`, so the estimator stays
//! unbiased whatever the table misses (the radiance itself always comes from the model).

use crate::sky::{equirect_coords, equirect_direction, SkyRadiance};
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::{FRAC_PI_2, TAU};

/// Share of the uniform-hemisphere density in the mixture.
const UNIFORM_FRACTION: f32 = 0.05;

pub struct SkySampler {
    ntheta: usize,
    nphi: usize,
    /// Cumulative row weights, `ntheta + 1` entries from 0 to 1.
    row_cdf: Vec<f32>,
    /// Per row, cumulative column weights, `nphi + 1` entries from 0 to 1.
    col_cdf: Vec<f32>,
    /// Probability of each cell (row-major), from the table alone.
    cell_prob: Vec<f32>,
    /// `cos θ` at the rows' edges (`ntheta + 1`).
    cos_edges: Vec<f32>,
    /// True when the table is all zero: the uniform density alone is used.
    uniform_only: bool,
}

impl SkySampler {
    /// Tabulates `sky`. The grid follows the sky: 64 × 256 cells for analytic skies, about the
    /// image's own resolution (up to 256 × 1024) for an equirect image.
    pub fn new(sky: &SkyRadiance) -> SkySampler {
        let (ntheta, nphi) = match sky {
            SkyRadiance::Equirect(img) => (
                ((img.height as usize) / 2).clamp(64, 256),
                (img.width as usize).clamp(256, 1024),
            ),
            _ => (64, 256),
        };
        let dtheta = FRAC_PI_2 / ntheta as f32;
        let cos_edges: Vec<f32> = (0..=ntheta)
            .map(|j| {
                if j == ntheta {
                    0.0
                } else {
                    (j as f32 * dtheta).cos()
                }
            })
            .collect();
        let weights: Vec<f32> = (0..ntheta)
            .into_par_iter()
            .flat_map_iter(|j| {
                let cos_edges = &cos_edges;
                (0..nphi).map(move |i| {
                    let mut m = 0.0f32;
                    for a in 0..3 {
                        for b in 0..3 {
                            let theta = (j as f32 + (a as f32 + 0.5) / 3.0) * dtheta;
                            let u = (i as f32 + (b as f32 + 0.5) / 3.0) / nphi as f32;
                            let l = sky.radiance(equirect_direction(u, theta));
                            m = m.max(l.max_element());
                        }
                    }
                    let solid = (cos_edges[j] - cos_edges[j + 1]) * TAU / nphi as f32;
                    if m.is_finite() {
                        m * solid
                    } else {
                        0.0
                    }
                })
            })
            .collect();
        let total: f64 = weights.iter().map(|&w| w as f64).sum();
        let uniform_only = !(total > 0.0 && total.is_finite());
        let mut row_cdf = vec![0.0f32; ntheta + 1];
        let mut col_cdf = vec![0.0f32; (nphi + 1) * ntheta];
        let mut cell_prob = vec![0.0f32; ntheta * nphi];
        if !uniform_only {
            let mut acc = 0.0f64;
            for j in 0..ntheta {
                let row = &weights[j * nphi..(j + 1) * nphi];
                let row_sum: f64 = row.iter().map(|&w| w as f64).sum();
                let cdf = &mut col_cdf[j * (nphi + 1)..(j + 1) * (nphi + 1)];
                let mut c = 0.0f64;
                for (i, &w) in row.iter().enumerate() {
                    cell_prob[j * nphi + i] = (w as f64 / total) as f32;
                    c += w as f64;
                    cdf[i + 1] = if row_sum > 0.0 {
                        (c / row_sum) as f32
                    } else {
                        (i + 1) as f32 / nphi as f32
                    };
                }
                cdf[nphi] = 1.0;
                acc += row_sum;
                row_cdf[j + 1] = (acc / total) as f32;
            }
            row_cdf[ntheta] = 1.0;
        }
        SkySampler {
            ntheta,
            nphi,
            row_cdf,
            col_cdf,
            cell_prob,
            cos_edges,
            uniform_only,
        }
    }

    /// A direction in the upper hemisphere and its density (per steradian), from three uniform
    /// numbers in [0, 1).
    pub fn sample(&self, u0: f32, u1: f32, u2: f32) -> (Vec3, f32) {
        let d = if self.uniform_only || u0 < UNIFORM_FRACTION {
            // Uniform over the hemisphere: cos θ uniform in [0, 1].
            let cos_t = u1.max(1e-7);
            let phi = TAU * u2;
            dir_from(cos_t, phi)
        } else {
            let u0 = (u0 - UNIFORM_FRACTION) / (1.0 - UNIFORM_FRACTION);
            let j = find_interval(&self.row_cdf, u0);
            let cdf = &self.col_cdf[j * (self.nphi + 1)..(j + 1) * (self.nphi + 1)];
            let i = find_interval(cdf, u1);
            let cos_t = self.cos_edges[j] + (self.cos_edges[j + 1] - self.cos_edges[j]) * u2;
            // A second, independent position along φ inside the cell: reuse u1's remainder.
            let (c0, c1) = (cdf[i], cdf[i + 1]);
            let frac = if c1 > c0 {
                ((u1 - c0) / (c1 - c0)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let phi = TAU * (i as f32 + frac) / self.nphi as f32;
            dir_from(cos_t.max(1e-7), phi)
        };
        (d, self.pdf(d))
    }

    /// Density of [`Self::sample`] at the unit direction `d` (0 below the horizon).
    pub fn pdf(&self, d: Vec3) -> f32 {
        if d.y.is_nan() || d.y <= 0.0 {
            return 0.0;
        }
        let uniform = 1.0 / TAU;
        if self.uniform_only {
            return uniform;
        }
        let (u, theta) = equirect_coords(d);
        let j = ((theta / (FRAC_PI_2 / self.ntheta as f32)) as usize).min(self.ntheta - 1);
        let i = ((u * self.nphi as f32) as usize).min(self.nphi - 1);
        let solid = (self.cos_edges[j] - self.cos_edges[j + 1]) * TAU / self.nphi as f32;
        let table = if solid > 0.0 {
            self.cell_prob[j * self.nphi + i] / solid
        } else {
            0.0
        };
        UNIFORM_FRACTION * uniform + (1.0 - UNIFORM_FRACTION) * table
    }
}

fn dir_from(cos_t: f32, phi: f32) -> Vec3 {
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let (sp, cp) = phi.sin_cos();
    Vec3::new(sin_t * sp, cos_t, -sin_t * cp)
}

/// The index `i` with `cdf[i] ≤ u < cdf[i + 1]` (skipping empty intervals), `cdf` non-decreasing
/// from 0 to 1.
fn find_interval(cdf: &[f32], u: f32) -> usize {
    let n = cdf.len() - 1;
    // First index whose cdf exceeds u, minus one.
    let k = cdf.partition_point(|&c| c <= u);
    let mut i = k.saturating_sub(1).min(n - 1);
    // Land on an interval of non-zero width (u can equal a flat run's value at 0).
    while i < n - 1 && cdf[i + 1] <= cdf[i] {
        i += 1;
    }
    while i > 0 && cdf[i + 1] <= cdf[i] {
        i -= 1;
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::Draw;
    use crate::sky::Preetham;
    use glam::DVec3;
    use rand::SeedableRng;

    /// The density integrates to 1 over the hemisphere, and the sample histogram follows it.
    #[test]
    fn pdf_integrates_to_one_and_matches_samples() {
        let sun = DVec3::new(0.5, 0.6, -0.3).normalize();
        for sky in [
            SkyRadiance::Uniform(Vec3::new(0.2, 0.3, 0.5)),
            SkyRadiance::Preetham(Preetham::new(3.0, Some(sun), 1.0)),
        ] {
            let s = SkySampler::new(&sky);
            let (nt, np) = (200, 400);
            let mut integral = 0.0f64;
            for j in 0..nt {
                let (c0, c1) = (
                    (j as f64 / nt as f64 * std::f64::consts::FRAC_PI_2).cos(),
                    ((j + 1) as f64 / nt as f64 * std::f64::consts::FRAC_PI_2).cos(),
                );
                let theta = ((j as f64 + 0.5) / nt as f64 * std::f64::consts::FRAC_PI_2) as f32;
                for i in 0..np {
                    let d = equirect_direction((i as f32 + 0.5) / np as f32, theta);
                    integral += s.pdf(d) as f64 * (c0 - c1) * std::f64::consts::TAU / np as f64;
                }
            }
            assert!((integral - 1.0).abs() < 0.01, "∫pdf = {integral}");
            // Monte Carlo: E[f/pdf] = ∫f for f = radiance's luminance·cos θ (the irradiance).
            let mut rng = rand_pcg::Pcg32::seed_from_u64(3);
            let n = 200_000;
            let mut est = 0.0f64;
            for _ in 0..n {
                let (d, pdf) = s.sample(rng.unit_f32(), rng.unit_f32(), rng.unit_f32());
                assert!(d.y > 0.0 && pdf > 0.0 && (d.length() - 1.0).abs() < 1e-4);
                assert!((s.pdf(d) - pdf).abs() <= 1e-4 * pdf);
                est += (sky.radiance(d).y * d.y / pdf) as f64;
            }
            est /= n as f64;
            let exact = sky.irradiance_reference(Vec3::Y, 256).y as f64;
            assert!((est - exact).abs() < 0.01 * exact, "E_up: {est} vs {exact}");
        }
    }

    #[test]
    fn find_interval_skips_empty_cells() {
        let cdf = [0.0, 0.0, 0.5, 0.5, 1.0];
        assert_eq!(find_interval(&cdf, 0.0), 1);
        assert_eq!(find_interval(&cdf, 0.49), 1);
        assert_eq!(find_interval(&cdf, 0.5), 3);
        assert_eq!(find_interval(&cdf, 0.999), 3);
    }
}
