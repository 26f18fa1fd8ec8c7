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

use super::geometry::{Hit, SceneGeometry, GROUND_PRIM, NO_PRIM};
use super::{cosine_sample, offset_scale, ReferenceError};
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
    /// Rays that reached [`MAX_INTERACTIONS`] interactions, or crossed as many cells without
    /// meeting anything (counted as absorbed by the leaves).
    pub truncated: u64,
    /// Side of the periodic cell (m).
    pub cell: f64,
    /// The leaves' absorption per height layer ([`trace_with_layers`]; empty otherwise).
    pub absorbed_by_layer: Vec<LayerFraction>,
}

/// The part of the incident flux the leaves absorb in one height layer (m above the ground).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LayerFraction {
    pub bottom: f64,
    pub top: f64,
    pub absorbed: Fraction,
}

/// How one walk ended, and how often it reached the soil.
#[derive(Debug, Clone, Copy, Default)]
struct Walk {
    escaped: bool,
    leaf: bool,
    soil: bool,
    arrivals: u32,
    truncated: bool,
    /// Where a walk that ended on a leaf ended: height above the ground (m).
    height: f32,
}

/// A scene made ready for the periodic-plot estimators: its geometry, its cell, the sun.
pub struct PeriodicPlot {
    geometry: SceneGeometry,
    plot: Plot,
    /// Unit direction toward the sun.
    to_sun: Vec3,
    soil: Vec3,
    cell: f64,
}

impl PeriodicPlot {
    /// The plot of `scene`: its `[ground]` square is the cell; it needs a `[sun]` above the
    /// horizon and a square ground.
    pub fn new(scene: &Scene, forest: &Forest) -> Result<PeriodicPlot, ReferenceError> {
        let need = |what: &str| ReferenceError::Fluxes {
            file: scene.source.clone(),
            message: what.to_string(),
        };
        let sun = scene
            .sun
            .as_ref()
            .filter(|s| s.elevation_deg > 0.0)
            .ok_or_else(|| need("a periodic plot needs a `[sun]` above the horizon"))?;
        let ground = scene
            .ground
            .as_ref()
            .filter(|g| g.extent == crate::scene::GroundExtent::Square)
            .ok_or_else(|| {
                need("a periodic plot needs a square `[ground]`: its square is the plot's cell")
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
        Ok(PeriodicPlot {
            geometry,
            plot: Plot {
                lo,
                cell,
                top,
                ground_y,
            },
            to_sun: sun.direction().as_vec3().normalize(),
            soil: ground.albedo,
            cell: ground.size,
        })
    }

    /// A uniform point of the cell's top.
    fn entry(&self, rng: &mut Pcg32) -> Vec3 {
        let p = &self.plot;
        Vec3::new(
            p.lo.x + p.cell * rng.unit_f32(),
            p.top,
            p.lo.y + p.cell * rng.unit_f32(),
        )
    }

    /// The next surface along `d` from `p` in the tiling (`skip` left out on the first
    /// segment), or how the ray left.
    fn next_hit(&self, mut p: Vec3, d: Vec3, mut skip: u32) -> Next {
        for _ in 0..MAX_INTERACTIONS {
            let (t_side, axis) = self.plot.side_distance(p, d);
            let t_top = if d.y > 0.0 {
                ((self.plot.top - p.y) / d.y).max(0.0)
            } else {
                f32::INFINITY
            };
            if let Some(hit) = self
                .geometry
                .intersect_within(p, d, 0.0, t_side.min(t_top), skip)
            {
                return Next::Hit(hit);
            }
            if t_top <= t_side {
                return Next::Escaped;
            }
            // Through a side: on into the neighbouring tile, which is this one.
            p = self.plot.wrap(p + d * t_side, d, axis);
            skip = NO_PRIM;
        }
        Next::Lost
    }
}

/// Where a ray goes next in the tiling.
enum Next {
    Hit(Hit),
    /// Out of the canopy's top.
    Escaped,
    /// Through `MAX_INTERACTIONS` cells without meeting anything (a ray running along the cell).
    Lost,
}

/// Traces `rays` sun rays (rounded up to a multiple of 3) through the periodic plot of `scene`
/// (its `[ground]` square is the cell; it needs a `[sun]` above the horizon and a square ground).
pub fn trace(
    scene: &Scene,
    forest: &Forest,
    rays: u64,
    seed: u64,
) -> Result<Fluxes, ReferenceError> {
    trace_with_layers(scene, forest, rays, seed, 0)
}

/// [`trace`], with the leaves' absorption counted in `layers` equal height layers between the
/// lowest and highest leaf centre ([`crate::forest::tiling::height_layers`]; an absorption
/// beyond them, on a leaf's rim, in the end layer): `Fluxes::absorbed_by_layer`.
pub fn trace_with_layers(
    scene: &Scene,
    forest: &Forest,
    rays: u64,
    seed: u64,
    layers: usize,
) -> Result<Fluxes, ReferenceError> {
    let plot = PeriodicPlot::new(scene, forest)?;
    let bounds = crate::forest::tiling::height_layers(forest, layers);
    let down = -plot.to_sun;
    let (per_channel, walks) = per_channel_rays(rays, seed, |channel, rng| {
        let start = plot.entry(rng);
        walk(&plot, start, down, channel, rng)
    });
    let mut counts = [[0u64; 4]; 3];
    let mut arrivals = [(0.0f64, 0.0f64); 3];
    let mut truncated = 0;
    let mut by_layer = vec![[0u64; 3]; bounds.len()];
    for (c, w) in &walks {
        if w.leaf && !w.truncated && !bounds.is_empty() {
            by_layer[crate::forest::tiling::layer_of(&bounds, w.height as f64)][*c] += 1;
        }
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
        reaching_soil: mean_and_error(arrivals, per_channel),
        rays_per_channel: per_channel,
        truncated,
        cell: plot.cell,
        absorbed_by_layer: bounds
            .iter()
            .zip(&by_layer)
            .map(|(&(bottom, top), counts)| LayerFraction {
                bottom,
                top,
                absorbed: Fraction {
                    value: counts.map(|k| k as f64 / n),
                    standard_error: counts.map(|k| {
                        let p = k as f64 / n;
                        (p * (1.0 - p) / n).sqrt()
                    }),
                },
            })
            .collect(),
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

/// One analog walk from `p` along `d` in colour channel `channel`.
fn walk(plot: &PeriodicPlot, mut p: Vec3, mut d: Vec3, channel: usize, rng: &mut Pcg32) -> Walk {
    let mut out = Walk::default();
    let mut skip = NO_PRIM;
    for _ in 0..MAX_INTERACTIONS {
        let hit = match plot.next_hit(p, d, skip) {
            Next::Hit(hit) => hit,
            Next::Escaped => {
                out.escaped = true;
                return out;
            }
            Next::Lost => break,
        };
        let u = rng.unit_f32();
        if hit.prim == GROUND_PRIM {
            out.arrivals += 1;
            if u >= plot.soil[channel] {
                out.soil = true;
                return out;
            }
        } else {
            let m = plot.geometry.material(&hit);
            if u >= m.reflect[channel] + m.transmit[channel] {
                out.leaf = true;
                out.height = hit.position.y - plot.plot.ground_y;
                return out;
            }
        }
        let (next, leave) = bounce(plot, &hit, d, u, channel, rng);
        (p, d, skip) = (leave, next, hit.prim);
    }
    out.truncated = true;
    out.leaf = true;
    out
}

/// The face of a hit that a ray travelling along `d` arrives on (the ground's upper face).
fn arrival_face(hit: &Hit, d: Vec3) -> Vec3 {
    if hit.prim == GROUND_PRIM || hit.geometric_normal.dot(d) < 0.0 {
        hit.geometric_normal
    } else {
        -hit.geometric_normal
    }
}

/// The scattered direction and the point it leaves from, for a ray along `d` that scatters
/// (`u` < the surface's ρ_r + ρ_t in `channel`, or its albedo): reflected when `u < ρ_r`,
/// transmitted otherwise, cosine-distributed about the face it leaves.
fn bounce(
    plot: &PeriodicPlot,
    hit: &Hit,
    d: Vec3,
    u: f32,
    channel: usize,
    rng: &mut Pcg32,
) -> (Vec3, Vec3) {
    let n = arrival_face(hit, d);
    let eps = offset_scale(hit.position);
    let reflected = hit.prim == GROUND_PRIM || u < plot.geometry.material(hit).reflect[channel];
    let side = if reflected { n } else { -n };
    let next = cosine_sample(side, rng.unit_f32(), rng.unit_f32());
    let leave = if hit.prim == GROUND_PRIM {
        Vec3::new(hit.position.x, plot.plot.ground_y + eps, hit.position.z)
    } else {
        hit.position + side * eps
    };
    (next, leave)
}

/// The bidirectional reflectance factor of the plot toward one view direction, per channel,
/// with its Monte Carlo standard error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Brf {
    /// View zenith and azimuth (degrees; azimuth as the sun's, docs/lighting.md).
    pub zenith_deg: f64,
    pub azimuth_deg: f64,
    pub value: [f64; 3],
    pub standard_error: [f64; 3],
}

/// The plot's BRF, `π L(v) / E_horizontal`, toward each `(zenith, azimuth)` of `views`
/// (degrees, zenith < 90°), `rays` camera rays per direction (split over the channels): each
/// ray enters the cell's top at a uniform point along `−v` and is path traced through the
/// tiling — at every surface the sun's light through a periodic shadow ray, then an analog
/// bounce (the walk of [`trace`]) — so that its radiance is the mean over the plot (an
/// orthographic sensor over the whole cell).
pub fn brf(plot: &PeriodicPlot, views: &[(f64, f64)], rays: u64, seed: u64) -> Vec<Brf> {
    views
        .iter()
        .enumerate()
        .map(|(k, &(zenith, azimuth))| {
            let view = crate::scene::Sun {
                elevation_deg: 90.0 - zenith,
                azimuth_deg: azimuth,
                irradiance: Vec3::ONE,
            }
            .direction()
            .as_vec3()
            .normalize();
            let (value, standard_error) = brf_mean(
                plot,
                rays,
                seed ^ (k as u64 + 1).wrapping_mul(0xA24B_AED4_963E_E407),
                |_| view,
            );
            Brf {
                zenith_deg: zenith,
                azimuth_deg: azimuth,
                value,
                standard_error,
            }
        })
        .collect()
}

/// The BRF's cosine-weighted mean over the upper hemisphere of views — the plot's albedo under
/// this sun (`(1/π) ∫ BRF cos θ dω`), each ray's view drawn cosine-distributed: the same
/// quantity [`trace`] counts, by an independent estimator.
pub fn brf_albedo(plot: &PeriodicPlot, rays: u64, seed: u64) -> Fraction {
    let (value, standard_error) = brf_mean(plot, rays, seed, |rng| {
        cosine_sample(Vec3::Y, rng.unit_f32(), rng.unit_f32())
    });
    Fraction {
        value,
        standard_error,
    }
}

/// Mean and standard error of `π L / E_h` over `rays` rays (ray `i` in channel `i mod 3`), the
/// view of each drawn by `view`.
fn brf_mean(
    plot: &PeriodicPlot,
    rays: u64,
    seed: u64,
    view: impl Fn(&mut Pcg32) -> Vec3 + Sync,
) -> ([f64; 3], [f64; 3]) {
    let (per_channel, samples) = per_channel_rays(rays, seed, |channel, rng| {
        let v = view(rng);
        let start = plot.entry(rng);
        let l = radiance(plot, start, -v, channel, rng);
        std::f64::consts::PI * l as f64 / plot.to_sun.y as f64
    });
    let mut sums = [(0.0f64, 0.0f64); 3];
    for (c, x) in samples {
        sums[c].0 += x;
        sums[c].1 += x * x;
    }
    let f = mean_and_error(sums, per_channel);
    (f.value, f.standard_error)
}

/// `rays` (rounded up to a multiple of 3) independent walks in parallel, walk `i` in colour
/// channel `i mod 3` with its own seeded stream; the rays per channel and each walk's
/// (channel, result).
fn per_channel_rays<T: Send>(
    rays: u64,
    seed: u64,
    f: impl Fn(usize, &mut Pcg32) -> T + Sync,
) -> (u64, Vec<(usize, T)>) {
    let per_channel = rays.div_ceil(3);
    let out = (0..3 * per_channel)
        .into_par_iter()
        .map(|i| {
            let channel = (i % 3) as usize;
            let mut rng = Pcg32::seed_from_u64(seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15));
            (channel, f(channel, &mut rng))
        })
        .collect();
    (per_channel, out)
}

/// Per channel: the mean of `n` samples and its standard error, from their sums and sums of
/// squares.
fn mean_and_error(sums: [(f64, f64); 3], n: u64) -> Fraction {
    let n = n as f64;
    Fraction {
        value: sums.map(|(s, _)| s / n),
        standard_error: sums.map(|(s, s2)| {
            let m = s / n;
            ((s2 / n - m * m).max(0.0) / (n - 1.0).max(1.0)).sqrt()
        }),
    }
}

/// Radiance (for a sun of unit irradiance) arriving back along a ray from `p` along `d`:
/// the sun's light at each surface met (next-event estimation through the tiling), then an
/// analog bounce, until absorption or escape.
fn radiance(plot: &PeriodicPlot, mut p: Vec3, mut d: Vec3, channel: usize, rng: &mut Pcg32) -> f32 {
    let mut l = 0.0;
    let mut skip = NO_PRIM;
    let s = plot.to_sun;
    for _ in 0..MAX_INTERACTIONS {
        let Next::Hit(hit) = plot.next_hit(p, d, skip) else {
            return l;
        };
        let n = arrival_face(&hit, d);
        let eps = offset_scale(hit.position);
        let (rho_r, rho_t) = if hit.prim == GROUND_PRIM {
            (plot.soil[channel], 0.0)
        } else {
            let m = plot.geometry.material(&hit);
            (m.reflect[channel], m.transmit[channel])
        };
        // The sun on the face the ray arrived on (reflected) or on the other (transmitted).
        let cs = n.dot(s);
        let f = if cs > 0.0 { rho_r } else { rho_t };
        if f > 0.0 && cs != 0.0 {
            let from = if hit.prim == GROUND_PRIM {
                Vec3::new(hit.position.x, plot.plot.ground_y + eps, hit.position.z)
            } else {
                hit.position + n * (eps * cs.signum())
            };
            if matches!(plot.next_hit(from, s, hit.prim), Next::Escaped) {
                l += f / std::f32::consts::PI * cs.abs();
            }
        }
        let u = rng.unit_f32();
        if u >= rho_r + rho_t {
            return l;
        }
        let (next, leave) = bounce(plot, &hit, d, u, channel, rng);
        (p, d, skip) = (leave, next, hit.prim);
    }
    l
}
