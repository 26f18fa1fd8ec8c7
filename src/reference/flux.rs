//! Hemispherical fluxes of a canopy plot by counting (docs/canopy.md): the sun's light traced
//! forward through the same geometry and the same Lambertian leaves and soil as the path tracer,
//! in a **periodic plot** — the ground square is one cell of an infinite tiling, so light that
//! leaves the cell through a side comes back through the opposite one (the canopy repeats; no
//! light leaks out of the plot, as in RAMI's infinite homogeneous canopies).
//!
//! Each ray carries an equal share of the incident horizontal flux: it enters the cell at a
//! uniform point above the canopy, along the sun's direction, and walks (analog Monte Carlo) until
//! it is absorbed or leaves the canopy upward:
//! - at a leaf it is reflected with probability ρ_r (cosine-distributed, on the side it came
//!   from), transmitted with probability ρ_t (on the other side), absorbed otherwise;
//! - at the soil it is reflected with the soil's albedo (cosine about +Y), absorbed otherwise.
//!
//! The fractions of the incident flux are then plain counts: **albedo** (reflected out of the
//! top), **absorbed by the leaves**, **absorbed by the soil**, and the **flux reaching the soil**
//! (every arrival, multiply scattered ones included; with a black soil it is the canopy's
//! transmittance). albedo + absorbed by leaves + absorbed by soil = 1 exactly, ray by ray.
//! Standard errors are binomial (`√(p(1−p)/N)`; for the arrivals, the sample standard error).
//! Each ray walks in one colour channel (ray `i` in channel `i mod 3`), so every figure is per
//! channel.

use super::geometry::{SceneGeometry, GROUND_PRIM, NO_PRIM};
use super::{cosine_sample, ReferenceError};
use crate::forest::Forest;
use crate::random::Draw;
use crate::scene::Scene;
use glam::{Vec2, Vec3};
use rand::SeedableRng;
use rand_pcg::Pcg32;
use rayon::prelude::*;

/// Most interactions one ray may have before it is counted as absorbed by the leaves (a
/// conservative canopy ends every walk by escaping; this only bounds a pathological one).
pub const MAX_INTERACTIONS: u32 = 100_000;

/// A fraction of the incident flux with its Monte Carlo standard error, per channel.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Fraction {
    pub value: [f64; 3],
    pub standard_error: [f64; 3],
}

/// The plot's hemispherical flux budget, as fractions of the incident sun flux.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Fluxes {
    /// Reflected out of the top of the canopy.
    pub albedo: Fraction,
    pub absorbed_by_leaves: Fraction,
    pub absorbed_by_soil: Fraction,
    /// The flux that reaches the soil (all arrivals).
    pub reaching_soil: Fraction,
    /// Rays traced per channel.
    pub rays_per_channel: u64,
    /// Rays that reached [`MAX_INTERACTIONS`] (counted as absorbed by the leaves).
    pub truncated: u64,
    /// Side of the periodic cell (m).
    pub cell: f64,
}

/// How one walk ended, and how often it reached the soil.
#[derive(Debug, Clone, Copy, Default)]
struct Walk {
    escaped: bool,
    leaf: bool,
    soil: bool,
    arrivals: u32,
    truncated: bool,
}

/// Traces `rays` sun rays (rounded up to a multiple of 3) through the periodic plot of `scene`
/// (its `[ground]` square is the cell; it needs a `[sun]` above the horizon and a square ground).
pub fn trace(
    scene: &Scene,
    forest: &Forest,
    rays: u64,
    seed: u64,
) -> Result<Fluxes, ReferenceError> {
    let need = |what: &str| ReferenceError::Fluxes {
        file: scene.source.clone(),
        message: what.to_string(),
    };
    let sun = scene
        .sun
        .as_ref()
        .filter(|s| s.elevation_deg > 0.0)
        .ok_or_else(|| need("the fluxes need a `[sun]` above the horizon"))?;
    let ground = scene
        .ground
        .as_ref()
        .filter(|g| g.extent == crate::scene::GroundExtent::Square)
        .ok_or_else(|| {
            need("the fluxes need a square `[ground]`: its square is the periodic plot's cell")
        })?;
    let geometry = SceneGeometry::build(scene, forest);
    let origin = geometry.origin;
    let cell = ground.size as f32;
    // The cell in the geometry's frame: x, z ∈ [lo, lo + cell).
    let lo = Vec2::new(
        (-0.5 * ground.size - origin.x) as f32,
        (-0.5 * ground.size - origin.z) as f32,
    );
    let ground_y = (-origin.y) as f32;
    let top = forest
        .tree_bounds()
        .map_or(ground_y, |(_, hi)| (hi.y - origin.y) as f32)
        .max(ground_y)
        + 1e-3 * (1.0 + cell);
    let down = -sun.direction().as_vec3().normalize();
    let albedo = scene.ground.as_ref().map_or(Vec3::ZERO, |g| g.albedo);
    let per_channel = rays.div_ceil(3);
    let walks: Vec<(usize, Walk)> = (0..3 * per_channel)
        .into_par_iter()
        .map(|i| {
            let channel = (i % 3) as usize;
            let mut rng = Pcg32::seed_from_u64(seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let start = Vec3::new(
                lo.x + cell * rng.unit_f32(),
                top,
                lo.y + cell * rng.unit_f32(),
            );
            let walk = walk(
                &geometry,
                Plot {
                    lo,
                    cell,
                    top,
                    ground_y,
                },
                start,
                down,
                channel,
                albedo[channel],
                &mut rng,
            );
            (channel, walk)
        })
        .collect();
    let mut counts = [[0u64; 4]; 3];
    let mut arrivals = [(0.0f64, 0.0f64); 3];
    let mut truncated = 0;
    for (c, w) in &walks {
        counts[*c][0] += w.escaped as u64;
        counts[*c][1] += w.leaf as u64;
        counts[*c][2] += w.soil as u64;
        let a = w.arrivals as f64;
        arrivals[*c].0 += a;
        arrivals[*c].1 += a * a;
        truncated += w.truncated as u64;
    }
    let n = per_channel as f64;
    let binomial = |k: usize| Fraction {
        value: counts.map(|c| c[k] as f64 / n),
        standard_error: counts.map(|c| {
            let p = c[k] as f64 / n;
            (p * (1.0 - p) / n).sqrt()
        }),
    };
    Ok(Fluxes {
        albedo: binomial(0),
        absorbed_by_leaves: binomial(1),
        absorbed_by_soil: binomial(2),
        reaching_soil: Fraction {
            value: arrivals.map(|(s, _)| s / n),
            standard_error: arrivals.map(|(s, s2)| {
                let mean = s / n;
                ((s2 / n - mean * mean).max(0.0) / (n - 1.0).max(1.0)).sqrt()
            }),
        },
        rays_per_channel: per_channel,
        truncated,
        cell: ground.size,
    })
}

/// The periodic cell, in the geometry's frame.
#[derive(Debug, Clone, Copy)]
struct Plot {
    lo: Vec2,
    cell: f32,
    /// Height above which a ray going up has left the canopy.
    top: f32,
    ground_y: f32,
}

impl Plot {
    /// Distance along `d` from `p` to the cell's side walls (∞ when `d` is vertical), and which
    /// axis (0: x, 1: z) it leaves by.
    fn side_distance(&self, p: Vec3, d: Vec3) -> (f32, usize) {
        let wall = |x: f32, dx: f32, lo: f32| {
            if dx > 0.0 {
                (lo + self.cell - x) / dx
            } else if dx < 0.0 {
                (lo - x) / dx
            } else {
                f32::INFINITY
            }
        };
        let (tx, tz) = (wall(p.x, d.x, self.lo.x), wall(p.z, d.z, self.lo.y));
        if tx <= tz {
            (tx.max(0.0), 0)
        } else {
            (tz.max(0.0), 1)
        }
    }

    /// `p` on a side wall moved to the opposite wall (the next tile's copy of the same point).
    fn wrap(&self, mut p: Vec3, d: Vec3, axis: usize) -> Vec3 {
        let step = if (if axis == 0 { d.x } else { d.z }) > 0.0 {
            -self.cell
        } else {
            self.cell
        };
        if axis == 0 {
            p.x += step;
        } else {
            p.z += step;
        }
        p
    }
}

/// One analog walk from `p` along `d` in colour channel `channel`; `soil` is the soil's albedo
/// in it.
fn walk(
    geometry: &SceneGeometry,
    plot: Plot,
    mut p: Vec3,
    mut d: Vec3,
    channel: usize,
    soil: f32,
    rng: &mut Pcg32,
) -> Walk {
    let mut out = Walk::default();
    let mut skip = NO_PRIM;
    for _ in 0..MAX_INTERACTIONS {
        let (t_side, axis) = plot.side_distance(p, d);
        let t_top = if d.y > 0.0 {
            ((plot.top - p.y) / d.y).max(0.0)
        } else {
            f32::INFINITY
        };
        let t_leave = t_side.min(t_top);
        match geometry.intersect_within(p, d, 0.0, t_leave, skip) {
            None if t_top <= t_side => {
                out.escaped = true;
                return out;
            }
            None => {
                // Through a side: on into the neighbouring tile, which is this one.
                p = plot.wrap(p + d * t_side, d, axis);
                skip = NO_PRIM;
            }
            Some(hit) => {
                let u = rng.unit_f32();
                let eps = 1e-5 * (1.0 + hit.position.abs().max_element());
                if hit.prim == GROUND_PRIM {
                    out.arrivals += 1;
                    if u >= soil {
                        out.soil = true;
                        return out;
                    }
                    d = cosine_sample(Vec3::Y, rng.unit_f32(), rng.unit_f32());
                    p = Vec3::new(hit.position.x, plot.ground_y + eps, hit.position.z);
                    skip = GROUND_PRIM;
                    continue;
                }
                let m = geometry.material(&hit);
                let (rho_r, rho_t) = (m.reflect[channel], m.transmit[channel]);
                // The face the ray arrived on.
                let n = if hit.geometric_normal.dot(d) < 0.0 {
                    hit.geometric_normal
                } else {
                    -hit.geometric_normal
                };
                let side = if u < rho_r {
                    n
                } else if u < rho_r + rho_t {
                    -n
                } else {
                    out.leaf = true;
                    return out;
                };
                d = cosine_sample(side, rng.unit_f32(), rng.unit_f32());
                p = hit.position + side * eps;
                skip = hit.prim;
            }
        }
    }
    out.truncated = true;
    out.leaf = true;
    out
}
