//! Sky radiance on the CPU: the three sky models of the scene file (docs/lighting.md "Sky", docs/scene.md), their
//! equirectangular bake for the GPU sky-background pass, and their projection to band-2 spherical
//! harmonics for irradiance: the models and their dispatch here, the equirect mapping and image
//! in `equirect`, the Preetham model in `preetham`, the SH projection in `sh`.
//!
//! Conventions (docs/lighting.md "Conventions"): Y up, −Z north, +X east; a direction passed to [`SkyRadiance::radiance`]
//! points away from the viewer, toward the sky. The sky's radiance is exactly zero for `dir.y ≤ 0`
//! (below the horizon nothing but the ground is lit, and beyond a square ground is black; an infinite ground covers the rest).
//! Radiometric units are relative: a white Lambertian patch facing a sun of irradiance π has
//! radiance 1.
//!
//! Equirect mapping (docs/lighting.md "Sky", the one Mitsuba 3 uses): for a unit direction `d`,
//! `u = atan2(d.x, −d.z)/(2π)` wrapped to [0, 1), `θ = acos(d.y)` (`v = θ/π`, 0 at the zenith);
//! column `i` of a `W × H` image is centred at `u = (i + 0.5)/W` (wrapping horizontally), row `j` at
//! `θ = j·π/(H − 1)`: row 0 is exactly the zenith, row `H − 1` the nadir. [`equirect_direction`] and
//! [`equirect_coords`] are the one implementation of that mapping; the image lookup, the bake and
//! the quadratures all go through them.

use crate::scene::{Sky, SkyModel, Sun};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::PI;
use std::path::Path;

mod equirect;
mod preetham;
mod sh;

pub use equirect::*;
pub use preetham::*;
pub use sh::*;

/// A sky image that could not be used; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SkyError {
    #[error("sky image {file}: file not found")]
    Missing { file: String },
    #[error("sky image {file}: cannot read it: {message}")]
    Unreadable { file: String, message: String },
    #[error("sky image {file}: the image has zero size ({width}×{height})")]
    ZeroSize {
        file: String,
        width: u32,
        height: u32,
    },
    #[error("sky image {file}: pixel ({x}, {y}) is not finite: {value}")]
    NonFinite {
        file: String,
        x: u32,
        y: u32,
        value: String,
    },
    #[error("sky image {file}: pixel ({x}, {y}) is negative: {value} (radiance must be ≥ 0)")]
    Negative {
        file: String,
        x: u32,
        y: u32,
        value: String,
    },
}

/// Sky radiance model, ready to evaluate. `sky.scale` is already folded into every variant.
#[derive(Debug, Clone, PartialEq)]
pub enum SkyRadiance {
    Preetham(Preetham),
    /// Constant radiance over the upper hemisphere (already × scale).
    Uniform(Vec3),
    /// Equirectangular image (pixels already × scale).
    Equirect(EquirectImage),
}

impl SkyRadiance {
    /// Builds the model a scene asks for. The Preetham sky takes its sun position from `sun`
    /// (see [`PREETHAM_MIN_SUN_ELEVATION_DEG`]); an equirect image is loaded and checked here.
    pub fn from_scene(sky: &Sky, sun: Option<&Sun>) -> Result<SkyRadiance, SkyError> {
        Ok(match &sky.model {
            SkyModel::Preetham { turbidity } => SkyRadiance::Preetham(Preetham::new(
                *turbidity,
                sun.map(Sun::direction),
                sky.scale,
            )),
            SkyModel::Uniform { radiance } => SkyRadiance::Uniform(*radiance * sky.scale as f32),
            SkyModel::Equirect { file, rotation_deg } => {
                let mut image = EquirectImage::load(file)?;
                let s = sky.scale as f32;
                image.pixels.iter_mut().for_each(|p| *p *= s);
                image.rotation_deg = *rotation_deg;
                SkyRadiance::Equirect(image)
            }
        })
    }

    /// Linear RGB radiance arriving from the unit direction `dir` (pointing toward the sky).
    /// Exactly zero for `dir.y ≤ 0` (and for a NaN direction); finite and ≥ 0 everywhere.
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        if dir.y.is_nan() || dir.y <= 0.0 {
            return Vec3::ZERO;
        }
        match self {
            SkyRadiance::Preetham(p) => p.radiance(dir),
            SkyRadiance::Uniform(l) => *l,
            SkyRadiance::Equirect(img) => img.lookup(dir),
        }
    }

    /// Bakes the model into a `width × height` RGBA32F equirect image with the equirect mapping of docs/lighting.md "Sky"
    /// (alpha 1), row-major, row 0 = zenith: what the GPU sky-background pass samples.
    pub fn bake_equirect(&self, width: u32, height: u32) -> Vec<[f32; 4]> {
        let (w, h) = (width as usize, height as usize);
        let mut out = vec![[0.0f32; 4]; w * h];
        if w == 0 {
            return out;
        }
        out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
            let theta = equirect_row_theta(j as u32, height);
            // The horizon row (θ = π/2, which rounds below the horizon in f32) holds the limit
            // from above: a bilinear lookup just above the horizon must not fade to black.
            let horizon = 2 * j + 1 == h;
            for (i, px) in row.iter_mut().enumerate() {
                let mut d = equirect_direction(equirect_column_u(i as u32, width), theta);
                if horizon {
                    d = Vec3::new(d.x, 1e-6, d.z).normalize();
                }
                let l = self.radiance(d);
                *px = [l.x, l.y, l.z, 1.0];
            }
        });
        out
    }

    /// Band-2 real SH coefficients of the sky radiance (basis [`sh9_basis`]), projected by
    /// quadrature over the upper hemisphere only (the radiance is zero below): midpoint rule on
    /// 64 × 256 cells in (θ, φ), each weighted by its exact solid angle. Deterministic (rows are
    /// summed in order whatever rayon's scheduling).
    pub fn project_sh9(&self) -> [Vec3; 9] {
        let sums = hemisphere_sum::<9>(64, 256, |d| {
            let l = self.radiance(d).as_dvec3();
            sh9_basis(d).map(|y| l * y as f64)
        });
        sums.map(|c| c.as_vec3())
    }

    /// Brute-force irradiance `E(n) = ∫ L(ω) max(n·ω, 0) dω` over the upper hemisphere: the oracle
    /// for the SH approximation. Midpoint rule on `samples_per_axis` θ-rows × `4·samples_per_axis`
    /// φ-columns (cells of near-equal aspect), exact cell solid angles.
    pub fn irradiance_reference(&self, n: Vec3, samples_per_axis: u32) -> Vec3 {
        let n_theta = samples_per_axis.max(1);
        let [e] = hemisphere_sum::<1>(n_theta, 4 * n_theta, |d| {
            let c = n.dot(d).max(0.0) as f64;
            [self.radiance(d).as_dvec3() * c]
        });
        e.as_vec3()
    }
}

/// Sums `f(ω)·dω` over the upper hemisphere: `n_theta` rows of θ ∈ [0, π/2], `n_phi` columns of
/// u ∈ [0, 1), `f` evaluated at each cell's midpoint (through [`equirect_direction`]), weighted by
/// the cell's exact solid angle `(cos θ₀ − cos θ₁)·2π/n_phi` (the weights sum to 2π exactly).
/// Per-row partial sums are added in row order: deterministic.
fn hemisphere_sum<const K: usize>(
    n_theta: u32,
    n_phi: u32,
    f: impl Fn(Vec3) -> [DVec3; K] + Sync,
) -> [DVec3; K] {
    let dtheta = 0.5 * PI / n_theta as f64;
    let dphi = 2.0 * PI / n_phi as f64;
    let rows: Vec<[DVec3; K]> = (0..n_theta)
        .into_par_iter()
        .map(|j| {
            let (t0, t1) = (j as f64 * dtheta, (j + 1) as f64 * dtheta);
            let weight = (t0.cos() - t1.cos()) * dphi;
            let theta = (0.5 * (t0 + t1)) as f32;
            let mut acc = [DVec3::ZERO; K];
            for i in 0..n_phi {
                let u = ((i as f64 + 0.5) / n_phi as f64) as f32;
                let v = f(equirect_direction(u, theta));
                for (a, x) in acc.iter_mut().zip(v) {
                    *a += x * weight;
                }
            }
            acc
        })
        .collect();
    let mut total = [DVec3::ZERO; K];
    for row in &rows {
        for (t, x) in total.iter_mut().zip(row) {
            *t += *x;
        }
    }
    total
}

/// Irradiance on an unshadowed horizontal plane: the sun's `irradiance · max(sin elevation, 0)`
/// plus the sky's irradiance at the zenith normal from its band-2 SH ([`sh9_irradiance`]).
pub fn horizontal_irradiance(sun: Option<&Sun>, sky_sh9: Option<&[Vec3; 9]>) -> Vec3 {
    let sun = sun.filter(|s| s.is_up()).map_or(Vec3::ZERO, |s| {
        s.irradiance * (s.direction().y.max(0.0) as f32)
    });
    let sky = sky_sh9.map_or(Vec3::ZERO, |sh| sh9_irradiance(sh, Vec3::Y));
    sun + sky.max(Vec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn the_baked_horizon_row_is_the_limit_from_above() {
        // Found by the Mitsuba cross-check: θ = π/2 rounds below the horizon in f32, which made
        // the horizon row black and every lookup in the last half-degree of sky too dark.
        let l = Vec3::new(0.1, 0.2, 0.3);
        let img = SkyRadiance::Uniform(l).bake_equirect(16, 257);
        for j in [127usize, 128] {
            for px in &img[j * 16..(j + 1) * 16] {
                assert_eq!(Vec3::new(px[0], px[1], px[2]), l, "row {j}");
            }
        }
        assert!(img[129 * 16..].iter().all(|p| p[..3] == [0.0; 3]));
    }

    fn lum(c: Vec3) -> f32 {
        0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
    }

    fn sun(el: f64, az: f64) -> Sun {
        Sun {
            elevation_deg: el,
            azimuth_deg: az,
            irradiance: Vec3::new(3.0, 2.9, 2.7),
        }
    }

    fn preetham(t: f64, el: f64, az: f64) -> SkyRadiance {
        let sky = Sky {
            model: SkyModel::Preetham { turbidity: t },
            scale: 1.0,
        };
        SkyRadiance::from_scene(&sky, Some(&sun(el, az))).unwrap()
    }

    /// Up, down and four horizontal normals (N, E, S, W).
    fn normals() -> [Vec3; 6] {
        [Vec3::Y, -Vec3::Y, -Vec3::Z, Vec3::X, Vec3::Z, -Vec3::X]
    }

    #[test]
    fn uniform_sky_sh_irradiance_is_exact() {
        let l = Vec3::new(0.3, 0.4, 0.6);
        let sky = SkyRadiance::Uniform(l);
        let sh = sky.project_sh9();
        let pi_l = l * std::f32::consts::PI;
        let up = sh9_irradiance(&sh, Vec3::Y);
        assert!(
            ((up - pi_l) / pi_l).abs().max_element() < 1e-3,
            "{up} vs {pi_l}"
        );
        let down = sh9_irradiance(&sh, -Vec3::Y);
        assert!((down / pi_l).abs().max_element() < 1e-3, "{down}");
        for n in [
            Vec3::X,
            -Vec3::X,
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(1.0, 0.0, 1.0).normalize(),
        ] {
            let e = sh9_irradiance(&sh, n);
            let exact = pi_l * 0.5;
            assert!(
                ((e - exact) / exact).abs().max_element() < 0.01,
                "{n}: {e} vs {exact}"
            );
        }
        // The oracle agrees too.
        let r = sky.irradiance_reference(Vec3::X, 128);
        assert!(
            ((r - pi_l * 0.5) / (pi_l * 0.5)).abs().max_element() < 1e-3,
            "{r}"
        );
    }

    /// Band-2 SH irradiance of the hemisphere-clipped Preetham sky against brute-force quadrature.
    ///
    /// Rigorous bound, asserted for every case: the band-2 truncation of the clamped cosine
    /// `K(x) = max(x, 0)` is `K̃(x) = 3/32 + x/2 + 15x²/32`, within `max|K̃ − K| = 3/32` of it (at
    /// x = 0), so for any non-negative radiance `|E_sh(n) − E(n)| ≤ (3/32)·∫L dω`.
    ///
    /// Tight bound, asserted for T ≥ 2.5: 5 % of `E_ref(up)`. Why it holds: the SH error is the
    /// even band ≥ 4 content of L weighted by the cosine lobe (A3 = 0, |A4| = π/24, A6 = π/64, …).
    /// A uniform hemisphere has none (its horizon step is odd about the horizon: reproduced
    /// exactly, see the uniform test), so what costs accuracy is the sky's angular contrast, above
    /// all Perez's horizon brightening `1 + A e^{B/cos θ}`, sharp and strong at low turbidity
    /// (horizon/zenith ≈ 2× at T = 3, 3× at T = 2.5, 6.5× at T = 2, 37× at T = 1.7). Measured on a
    /// grid (T ∈ {1.7, 2, 2.5, 3, 4, 6, 10} × sun elevation ∈ {0.5°, 5°, …, 90°} × these six normals),
    /// the worst error / E(up) is 0.7 % (T = 10), 1.2 % (T = 6), 2.6 % (T = 3), 3.8 % (T = 2.5, sun on
    /// the horizon), 7.0 % (T = 2) and 14.6 % (T = 1.7, where the fit's zenith term nearly vanishes).
    /// 5 % covers T ≥ 2.5 with margin; sign, order or weight bugs give tens of %.
    #[test]
    fn preetham_sh_irradiance_matches_reference() {
        let mut worst = 0.0f32;
        for (t, el, az) in [
            (3.0, 40.0, 135.0),
            (3.0, 10.0, 270.0),
            (2.5, 0.5, 20.0),
            (2.5, 70.0, 20.0),
            (6.0, 25.0, 200.0),
            (10.0, 55.0, 90.0),
            (3.0, 0.5, 0.0),
            (3.0, 89.0, 0.0),
            (2.0, 30.0, 300.0),
            (1.7, 10.0, 60.0),
        ] {
            let sky = preetham(t, el, az);
            let sh = sky.project_sh9();
            let up = sky.irradiance_reference(Vec3::Y, 256);
            let [flux] = hemisphere_sum::<1>(128, 512, |d| [sky.radiance(d).as_dvec3()]);
            let flux = flux.as_vec3();
            for n in normals() {
                let e_sh = sh9_irradiance(&sh, n);
                let e_ref = sky.irradiance_reference(n, 256);
                let err = (e_sh - e_ref).abs();
                assert!(
                    (err - flux * (3.0 / 32.0)).max_element() <= 0.0,
                    "rigorous bound broken: T={t} el={el} n={n}: {e_sh} vs {e_ref}"
                );
                let rel = (err / up).max_element();
                println!(
                    "T={t:4} el={el:4} az={az:5} n={n:?}: sh {e_sh:.4} ref {e_ref:.4} err/E(up) {rel:.4}"
                );
                if t >= 2.5 {
                    worst = worst.max(rel);
                    assert!(
                        rel < 0.05,
                        "T={t} el={el} az={az} n={n}: {e_sh} vs {e_ref} (E(up) = {up})"
                    );
                }
            }
        }
        println!("worst SH error / E_ref(up) for T >= 2.5: {worst:.4}");
    }

    /// Clear-sky diffuse-to-direct ratio on a horizontal plane for the default scene's sun (el 40°,
    /// irradiance [3.0, 2.9, 2.7]) and turbidity 3: the calibration of
    /// [`PREETHAM_ZENITH_LUMINANCE`].
    #[test]
    fn diffuse_to_direct_ratio_default_sky() {
        let s = sun(40.0, 135.0);
        let sky = preetham(3.0, s.elevation_deg, s.azimuth_deg);
        let e_sky = lum(sky.irradiance_reference(Vec3::Y, 256));
        let e_sun = lum(s.irradiance) * (40.0f32).to_radians().sin();
        let ratio = e_sky / e_sun;
        println!("E_sky(up) = {e_sky:.4}, E_sun(up) = {e_sun:.4}, diffuse/direct = {ratio:.4}");
        assert!((ratio - 0.226).abs() < 0.005, "{ratio}");
        // Zenith luminance is pinned to 0.1·scale.
        assert!((lum(sky.radiance(Vec3::Y)) - 0.1).abs() < 1e-3);
    }

    #[test]
    fn radiance_zero_below_horizon_and_finite_everywhere() {
        let skies = [
            preetham(3.0, 40.0, 135.0),
            preetham(1.7, 0.5, 0.0),
            preetham(10.0, -30.0, 90.0),
            preetham(3.0, 90.0, 0.0),
            preetham(2.0, -90.0, 0.0),
            SkyRadiance::Uniform(Vec3::ONE),
            SkyRadiance::Equirect(EquirectImage {
                width: 2,
                height: 2,
                pixels: vec![Vec3::ONE; 4],
                rotation_deg: 30.0,
            }),
        ];
        for sky in &skies {
            for j in 0..=64 {
                for i in 0..128 {
                    let d = equirect_direction(
                        i as f32 / 128.0,
                        j as f32 * std::f32::consts::PI / 64.0,
                    );
                    let l = sky.radiance(d);
                    assert!(l.is_finite() && l.min_element() >= 0.0, "{d}: {l}");
                    if d.y <= 0.0 {
                        assert_eq!(l, Vec3::ZERO, "{d}");
                    }
                }
            }
            for d in [
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, -0.0, -1.0),
                -Vec3::Y,
            ] {
                assert_eq!(sky.radiance(d), Vec3::ZERO);
            }
            assert_eq!(sky.radiance(Vec3::new(0.0, f32::NAN, 0.0)), Vec3::ZERO);
            // Grazing directions just above the horizon are finite.
            let l = sky.radiance(Vec3::new(1.0, 1e-30, 0.0));
            assert!(l.is_finite() && l.min_element() >= 0.0);
        }
        // A sun below the horizon is lifted to the minimum elevation, azimuth kept.
        let SkyRadiance::Preetham(p) = preetham(3.0, -30.0, 90.0) else {
            unreachable!()
        };
        let s = p.sun_direction();
        assert!((s.y - PREETHAM_MIN_SUN_ELEVATION_DEG.to_radians().sin() as f32).abs() < 1e-6);
        assert!(s.x > 0.99, "{s}");
        // No sun: the zenith.
        let sky = Sky {
            model: SkyModel::Preetham { turbidity: 3.0 },
            scale: 1.0,
        };
        let SkyRadiance::Preetham(p) = SkyRadiance::from_scene(&sky, None).unwrap() else {
            unreachable!()
        };
        assert!((p.sun_direction() - Vec3::Y).length() < 1e-6);
    }

    /// For T ≥ 2.5 the brightest sky direction is the sun's (circumsolar term `C e^{Dγ}`). In
    /// clearer skies (T ≤ 2) the horizon brightening wins and the maximum sits on the horizon
    /// under the sun instead, so those are checked only for the azimuth.
    #[test]
    fn preetham_is_brightest_near_the_sun() {
        for (t, el, az) in [
            (3.0, 40.0, 135.0),
            (2.5, 15.0, 300.0),
            (6.0, 65.0, 45.0),
            (10.0, 5.0, 200.0),
            (2.0, 15.0, 300.0),
        ] {
            let sky = preetham(t, el, az);
            let sun_dir = sun(el, az).direction().as_vec3();
            let mut best = (0.0f32, Vec3::ZERO);
            for j in 0..180 {
                for i in 0..720 {
                    let theta = (j as f32 + 0.5) / 180.0 * std::f32::consts::FRAC_PI_2;
                    let d = equirect_direction((i as f32 + 0.5) / 720.0, theta);
                    let l = lum(sky.radiance(d));
                    if l > best.0 {
                        best = (l, d);
                    }
                }
            }
            let angle = best.1.dot(sun_dir).clamp(-1.0, 1.0).acos().to_degrees();
            let daz = (equirect_coords(best.1).0 * 360.0 - az as f32).abs();
            assert!(daz < 1.0, "T={t} el={el}: brightest at Δaz {daz}°");
            if t >= 2.5 {
                assert!(
                    angle < 1.0,
                    "T={t} el={el}: brightest {angle}° from the sun"
                );
            }
            // The sun side is brighter than the opposite side at the same elevation.
            let toward = lum(sky.radiance(sun(20.0, az).direction().as_vec3()));
            let away = lum(sky.radiance(sun(20.0, az + 180.0).direction().as_vec3()));
            assert!(toward > away, "T={t} el={el}: {toward} vs {away}");
        }
    }

    /// Horizon brightening, Perez's `1 + A e^{B/cos θ}` with A < 0: in a clear sky (low turbidity)
    /// the horizon away from the sun is brighter than the zenith as long as the zenith is not in
    /// the circumsolar glow (sun not high).
    #[test]
    fn preetham_horizon_brighter_than_zenith_away_from_sun() {
        for (t, el, az) in [
            (2.0, 10.0, 0.0),
            (3.0, 25.0, 90.0),
            (3.0, 40.0, 135.0),
            (2.5, 5.0, 250.0),
        ] {
            let sky = preetham(t, el, az);
            let zenith = lum(sky.radiance(Vec3::Y));
            for daz in [90.0, 180.0, 270.0] {
                let h = lum(sky.radiance(sun(3.0, az + daz).direction().as_vec3()));
                assert!(
                    h > zenith,
                    "T={t} el={el} Δaz={daz}: horizon {h} vs zenith {zenith}"
                );
            }
        }
        // The zenith colour is bluish: blue > red.
        let z = preetham(3.0, 40.0, 135.0).radiance(Vec3::Y);
        assert!(z.z > z.x, "{z}");
    }

    #[test]
    fn equirect_mapping_round_trips() {
        for j in 1..63 {
            for i in 0..128 {
                let (u, theta) = (
                    (i as f32 + 0.25) / 128.0,
                    j as f32 / 63.0 * std::f32::consts::PI,
                );
                let d = equirect_direction(u, theta);
                assert!((d.length() - 1.0).abs() < 1e-6);
                let (u2, t2) = equirect_coords(d);
                let du = (u2 - u).abs();
                assert!(
                    du.min(1.0 - du) < 1e-5 && (t2 - theta).abs() < 1e-4,
                    "{u},{theta} → {u2},{t2}"
                );
                assert!((0.0..1.0).contains(&u2));
            }
        }
        // Axes: north is u = 0, east u = 1/4, south 1/2, west 3/4; zenith θ = 0.
        let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-6;
        assert!(close(
            equirect_direction(0.0, std::f32::consts::FRAC_PI_2),
            -Vec3::Z
        ));
        assert!(close(
            equirect_direction(0.25, std::f32::consts::FRAC_PI_2),
            Vec3::X
        ));
        assert!(close(
            equirect_direction(0.5, std::f32::consts::FRAC_PI_2),
            Vec3::Z
        ));
        assert!(close(
            equirect_direction(0.75, std::f32::consts::FRAC_PI_2),
            -Vec3::X
        ));
        assert!((equirect_coords(Vec3::X).0 - 0.25).abs() < 1e-6);
        assert!((equirect_coords(-Vec3::X).0 - 0.75).abs() < 1e-6);
        assert_eq!(equirect_coords(-Vec3::Z).0, 0.0);
        // Row 0 / row H−1 are the zenith / nadir, in every column.
        for h in [2, 3, 64] {
            for i in 0..8 {
                let u = equirect_column_u(i, 8);
                assert_eq!(equirect_direction(u, equirect_row_theta(0, h)), Vec3::Y);
                assert!(close(
                    equirect_direction(u, equirect_row_theta(h - 1, h)),
                    -Vec3::Y
                ));
            }
        }
        // The sun direction of docs/lighting.md "Conventions" has the azimuth as u.
        let d = sun(30.0, 135.0).direction().as_vec3();
        let (u, theta) = equirect_coords(d);
        assert!((u - 135.0 / 360.0).abs() < 1e-6 && (theta.to_degrees() - 60.0).abs() < 1e-4);
    }

    #[test]
    fn bake_uniform_is_constant_above_and_zero_below() {
        let l = Vec3::new(0.2, 0.5, 0.9);
        let (w, h) = (32u32, 17u32);
        let img = SkyRadiance::Uniform(l).bake_equirect(w, h);
        assert_eq!(img.len(), (w * h) as usize);
        for j in 0..h {
            let d = equirect_direction(0.3, equirect_row_theta(j, h));
            for i in 0..w {
                let p = img[(j * w + i) as usize];
                assert_eq!(p[3], 1.0);
                // The horizon row holds the limit from above.
                let horizon = 2 * j + 1 == h;
                let expect = if d.y > 0.0 || horizon { l } else { Vec3::ZERO };
                assert_eq!(Vec3::new(p[0], p[1], p[2]), expect, "row {j} col {i}");
            }
        }
        assert_eq!(&img[0][..3], &[l.x, l.y, l.z]); // row 0 = zenith
        let last = &img[((h - 1) * w) as usize];
        assert_eq!(&last[..3], &[0.0, 0.0, 0.0]);
        // Baking then looking up along the same mapping reproduces the model at pixel centres.
        let sky = preetham(3.0, 40.0, 135.0);
        let (w, h) = (64u32, 33u32);
        let baked = sky.bake_equirect(w, h);
        let img = EquirectImage {
            width: w,
            height: h,
            pixels: baked.iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect(),
            rotation_deg: 0.0,
        };
        for j in 1..h / 2 {
            for i in (0..w).step_by(7) {
                let d = equirect_direction(equirect_column_u(i, w), equirect_row_theta(j, h));
                let (a, b) = (img.lookup(d), sky.radiance(d));
                assert!(
                    (a - b).abs().max_element() <= 1e-5 * b.max_element(),
                    "{a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn missing_file_is_named() {
        let path = std::env::temp_dir().join("sylva-sky-test-no-such-sky.exr");
        let sky = Sky {
            model: SkyModel::Equirect {
                file: path.clone(),
                rotation_deg: 0.0,
            },
            scale: 1.0,
        };
        let err = SkyRadiance::from_scene(&sky, None).unwrap_err();
        assert!(matches!(err, SkyError::Missing { .. }), "{err:?}");
        assert!(
            err.to_string().contains("sylva-sky-test-no-such-sky.exr"),
            "{err}"
        );
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sylva-sky-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn a_radiance_hdr_sky_is_read_as_linear_radiance() {
        let (w, h) = (6u32, 4u32);
        let value = |i: u32, j: u32| Vec3::new(0.02 + i as f32, 40.0 * j as f32 + 0.5, 3.0);
        let img = image::Rgb32FImage::from_fn(w, h, |i, j| image::Rgb(value(i, j).to_array()));
        let path = scratch("sky.hdr");
        img.save(&path).unwrap();
        let loaded = EquirectImage::load(&path).unwrap();
        assert_eq!((loaded.width, loaded.height), (w, h));
        for j in 0..h {
            for i in 0..w {
                // RGBE keeps 8 bits of mantissa per channel under a shared exponent: a channel
                // far below the brightest one loses its low bits, one channel near it has < 1 %.
                let (a, b) = (loaded.pixel(i, j), value(i, j));
                let tolerance = b.max_element() / 128.0;
                assert!(
                    (a - b).abs().max_element() <= tolerance,
                    "({i},{j}): {a} vs {b} (not sRGB-decoded, not clamped)"
                );
            }
        }
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn sky_rotation_turns_the_image_from_north_toward_east() {
        // One bright column: column 0, centred on azimuth 360°/16 = 22.5°.
        let (w, h) = (8u32, 5u32);
        let bright = Vec3::new(5.0, 4.0, 3.0);
        let pixels = (0..w * h)
            .map(|k| if k % w == 0 { bright } else { Vec3::splat(0.1) })
            .collect();
        let mut img = EquirectImage {
            width: w,
            height: h,
            pixels,
            rotation_deg: 0.0,
        };
        let at = |azimuth_deg: f32| equirect_direction(azimuth_deg / 360.0, 1.0);
        let near = |a: Vec3, b: Vec3| (a - b).abs().max_element() < 1e-4;
        assert!(near(img.lookup(at(22.5)), bright));
        img.rotation_deg = 90.0;
        assert!(
            near(img.lookup(at(112.5)), bright),
            "turned 90° toward east"
        );
        assert!(near(img.lookup(at(22.5)), Vec3::splat(0.1)));
        img.rotation_deg = -450.0; // a whole turn and a quarter back: the same as −90°
        assert!(near(img.lookup(at(292.5)), bright));
        // East is +X: the sun's azimuth convention (docs/lighting.md "Conventions").
        img.rotation_deg = 67.5;
        let east = Vec3::new(1.0, 0.3, 0.0).normalize();
        assert!(near(img.lookup(east), bright));
    }

    #[test]
    fn sky_rotation_needs_an_equirect_sky() {
        let err = crate::scene::Scene::default_forest(&["sky.rotation_deg=30".into()]).unwrap_err();
        assert!(err.to_string().contains("sky.rotation_deg"), "{err}");
    }

    #[test]
    fn exr_round_trip_along_the_mapping() {
        let (w, h) = (8u32, 5u32);
        let value = |i: u32, j: u32| {
            Vec3::new(
                i as f32 * 0.5 + 0.1,
                j as f32 * 2.0,
                1e3 / (1.0 + i as f32 + 3.0 * j as f32),
            )
        };
        let img = image::Rgb32FImage::from_fn(w, h, |i, j| image::Rgb(value(i, j).to_array()));
        let path = scratch("round-trip.exr");
        img.save(&path).unwrap();
        let loaded = EquirectImage::load(&path).unwrap();
        assert_eq!((loaded.width, loaded.height), (w, h));
        for j in 0..h {
            for i in 0..w {
                let d = equirect_direction(equirect_column_u(i, w), equirect_row_theta(j, h));
                let (a, b) = (loaded.lookup(d), value(i, j));
                assert_eq!(loaded.pixel(i, j), b);
                if j == 0 || j == h - 1 {
                    continue; // the poles: every column is the same direction
                }
                assert!(
                    (a - b).abs().max_element() <= 1e-4 * b.max_element(),
                    "({i},{j}): {a} vs {b}"
                );
            }
        }
        // Through the scene, with scale, and cut at the horizon.
        let sky = Sky {
            model: SkyModel::Equirect {
                file: path.clone(),
                rotation_deg: 0.0,
            },
            scale: 2.0,
        };
        let s = SkyRadiance::from_scene(&sky, None).unwrap();
        let d = equirect_direction(equirect_column_u(3, w), equirect_row_theta(1, h));
        assert!((s.radiance(d) - 2.0 * value(3, 1)).abs().max_element() < 1e-3);
        let d = equirect_direction(equirect_column_u(3, w), equirect_row_theta(3, h));
        assert_eq!(s.radiance(d), Vec3::ZERO);
        // Halfway between two columns (wrapping at u = 0) is their average.
        let d = equirect_direction(0.0, equirect_row_theta(1, h));
        let mid = (value(0, 1) + value(w - 1, 1)) * 0.5;
        assert!((loaded.lookup(d) - mid).abs().max_element() < 1e-3 * mid.max_element());
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn png_is_srgb_decoded_and_bad_pixels_are_errors() {
        let png = image::RgbImage::from_pixel(4, 2, image::Rgb([128, 0, 255]));
        let path = scratch("srgb.png");
        png.save(&path).unwrap();
        let loaded = EquirectImage::load(&path).unwrap();
        let p = loaded.pixel(1, 1);
        assert!(
            (p.x - 0.215_861).abs() < 1e-4 && p.y == 0.0 && (p.z - 1.0).abs() < 1e-6,
            "{p}"
        );
        std::fs::remove_file(&path).ok();

        for (name, bad) in [
            ("nan.exr", f32::NAN),
            ("neg.exr", -1.0),
            ("inf.exr", f32::INFINITY),
        ] {
            let mut img = image::Rgb32FImage::from_pixel(4, 2, image::Rgb([0.5; 3]));
            img.put_pixel(2, 1, image::Rgb([0.5, bad, 0.5]));
            let path = scratch(name);
            img.save(&path).unwrap();
            let err = EquirectImage::load(&path).unwrap_err();
            std::fs::remove_file(&path).ok();
            let msg = err.to_string();
            assert!(msg.contains(name) && msg.contains("(2, 1)"), "{msg}");
            if bad < 0.0 {
                assert!(matches!(err, SkyError::Negative { .. }), "{err:?}");
            } else {
                assert!(matches!(err, SkyError::NonFinite { .. }), "{err:?}");
            }
        }
        let path = scratch("garbage.exr");
        std::fs::write(&path, b"not an image").unwrap();
        let err = EquirectImage::load(&path).unwrap_err();
        std::fs::remove_file(&path).ok();
        assert!(
            matches!(err, SkyError::Unreadable { .. }) && err.to_string().contains("garbage.exr")
        );
    }

    #[test]
    fn sh_projection_is_deterministic_and_scales() {
        let sky = preetham(3.0, 40.0, 135.0);
        let a = sky.project_sh9();
        assert_eq!(a, sky.project_sh9());
        let sky2 = {
            let s = Sky {
                model: SkyModel::Preetham { turbidity: 3.0 },
                scale: 2.5,
            };
            SkyRadiance::from_scene(&s, Some(&sun(40.0, 135.0))).unwrap()
        };
        let b = sky2.project_sh9();
        for (x, y) in a.iter().zip(&b) {
            assert!((*x * 2.5 - *y).abs().max_element() <= 1e-5 * (1.0 + y.abs().max_element()));
        }
        // GPU layout: 9 × vec4, RGB in xyz, w = 0.
        assert_eq!(std::mem::size_of::<SkySh>(), 144);
        let g = SkySh::from_sh9(&a);
        assert_eq!(g.to_sh9(), a);
        assert!(g.coeffs.iter().all(|c| c[3] == 0.0));
        // The basis is orthonormal (numerically, over the full sphere).
        let mut gram = [[0.0f64; 9]; 9];
        let n = 256;
        for j in 0..n {
            let (t0, t1) = (j as f64 * PI / n as f64, (j + 1) as f64 * PI / n as f64);
            let w = (t0.cos() - t1.cos()) * 2.0 * PI / (2 * n) as f64;
            for i in 0..2 * n {
                let d =
                    equirect_direction((i as f32 + 0.5) / (2 * n) as f32, (0.5 * (t0 + t1)) as f32);
                let y = sh9_basis(d);
                for (r, gr) in gram.iter_mut().enumerate() {
                    for (c, g) in gr.iter_mut().enumerate() {
                        *g += (y[r] * y[c]) as f64 * w;
                    }
                }
            }
        }
        for (r, gr) in gram.iter().enumerate() {
            for (c, g) in gr.iter().enumerate() {
                let expect = if r == c { 1.0 } else { 0.0 };
                assert!((g - expect).abs() < 1e-3, "<Y{r}, Y{c}> = {g}");
            }
        }
    }
}
