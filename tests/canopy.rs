//! Canopy radiative transfer with known answers (docs/canopy.md): the flux budget of periodic
//! leaf-cloud plots counted by `sylva::reference::flux` against closed forms (CPU), and the
//! approximation's budget (`sylva::renderer::plot`, GPU with the validation layer) against the
//! counted one.

mod common;

use glam::Vec3;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use std::path::{Path, PathBuf};
use sylva::forest::Forest;
use sylva::random::Draw;
use sylva::reference::flux::{self, Fluxes};
use sylva::scene::Scene;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-canopy-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A periodic plot: `n` discs of radius `r` at uniform positions inside the cell
/// `[−side/2, side/2)²` (at least `r` from its edges, so that no disc crosses into the next
/// tile) and heights in `[1, 3)` m, written as a Y-up leaf-cloud file — horizontal (front face
/// up), or with normals uniform on the sphere when `spherical` (a spherical leaf-angle
/// distribution, `G = ½`: the canopy the exchange's turbid-medium terms assume); the scene has
/// the square ground of the cell, the sun at `zenith_deg`, no sky.
#[allow(clippy::too_many_arguments)]
fn plot(
    dir: &Path,
    n: usize,
    r: f64,
    side: f64,
    (zenith_deg, azimuth_deg): (f64, f64),
    optics: (f64, f64),
    soil: f64,
    spherical: bool,
) -> Scene {
    let mut rng = Pcg64::seed_from_u64(7);
    let mut text = String::from("# radius x y z nx ny nz\n");
    let h = side / 2.0 - r;
    for _ in 0..n {
        let (x, z) = (rng.uniform(-h..h), rng.uniform(-h..h));
        let y = rng.uniform(1.0..3.0);
        let normal = if spherical {
            let c = rng.uniform(-1.0..1.0f64);
            let phi = rng.uniform(0.0..std::f64::consts::TAU);
            let s = (1.0 - c * c).sqrt();
            [s * phi.cos(), c, s * phi.sin()]
        } else {
            [0.0, 1.0, 0.0]
        };
        text += &format!(
            "{r} {x} {y} {z} {} {} {}\n",
            normal[0], normal[1], normal[2]
        );
    }
    std::fs::write(dir.join("plot.txt"), text).unwrap();
    let (rho, tau) = optics;
    let toml = format!(
        r#"
[camera]
eye = [0.0, 20.0, 0.01]
target = [0.0, 0.0, 0.0]

[sun]
elevation_deg = {}
azimuth_deg = {azimuth_deg}
irradiance = [1.0, 1.0, 1.0]

[ground]
size = {side}
albedo = [{soil}, {soil}, {soil}]

[[species]]
name = "plot"
leaf_cloud = "plot.txt"
leaf_reflectance = [{rho}, {rho}, {rho}]
leaf_transmittance = [{tau}, {tau}, {tau}]

[[tree]]
species = "plot"
position = [0.0, 0.0, 0.0]
"#,
        90.0 - zenith_deg
    );
    Scene::from_toml(&toml, "canopy plot", dir, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// The fraction of the cell's ground that the leaves' triangles, projected along the sun's
/// direction and wrapped around the torus, leave uncovered: `m × m` points (pure geometry: no
/// ray tracing, no BVH).
fn projected_gap_fraction(scene: &Scene, forest: &Forest, m: usize) -> f64 {
    let side = scene.ground.as_ref().unwrap().size;
    let to_sun = scene.sun.as_ref().unwrap().direction();
    let mut covered = vec![false; m * m];
    let cell = side / m as f64;
    for inst in &forest.instances {
        let geo = &forest.species[inst.species as usize];
        for t in geo.leaf_indices.chunks_exact(3) {
            // Each corner slid along the sun's direction down to y = 0, in cell units.
            let q = [t[0], t[1], t[2]].map(|i| {
                let p = inst
                    .transform
                    .transform_point3(Vec3::from(geo.vertices[i as usize].position).as_dvec3());
                let g = p - to_sun * (p.y / to_sun.y);
                [(g.x + side / 2.0) / cell, (g.z + side / 2.0) / cell]
            });
            let lo = [0, 1].map(|k| q.iter().map(|c| c[k]).fold(f64::INFINITY, f64::min));
            let hi = [0, 1].map(|k| q.iter().map(|c| c[k]).fold(f64::NEG_INFINITY, f64::max));
            let edge = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| {
                (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
            };
            for j in (lo[1] - 0.5).ceil() as i64..=(hi[1] - 0.5).floor() as i64 {
                for i in (lo[0] - 0.5).ceil() as i64..=(hi[0] - 0.5).floor() as i64 {
                    let p = [i as f64 + 0.5, j as f64 + 0.5];
                    let e = [
                        edge(q[0], q[1], p),
                        edge(q[1], q[2], p),
                        edge(q[2], q[0], p),
                    ];
                    let inside = e.iter().all(|&v| v >= 0.0) || e.iter().all(|&v| v <= 0.0);
                    if inside {
                        let (x, z) = (i.rem_euclid(m as i64), j.rem_euclid(m as i64));
                        covered[z as usize * m + x as usize] = true;
                    }
                }
            }
        }
    }
    covered.iter().filter(|&&c| !c).count() as f64 / (m * m) as f64
}

fn fluxes(scene: &Scene, rays: u64) -> (Fluxes, Forest) {
    let forest = Forest::build(scene).unwrap();
    (flux::trace(scene, &forest, rays, 3).unwrap(), forest)
}

/// Black leaves over a black soil: the light reaching the soil is the canopy's gap fraction
/// seen from the sun, whatever the sun's height — the leaves' own shadows on the torus,
/// computed here by projecting their triangles (geometry, not ray tracing), which tests the
/// periodic plot: a slanted ray crosses the cell's sides and must meet the next tile's leaves.
/// The layer's gap fraction is Beer–Lambert's `exp(−LAI)` for horizontal leaves, within the
/// spread of one random layout (`σ ≈ T √(LAI · a / A)` for leaves of area `a` in a cell `A`).
#[test]
fn a_black_canopy_transmits_its_gap_fraction_at_every_sun_height() {
    let dir = scratch("black");
    let (r, side): (f64, f64) = (0.1, 4.0);
    let a = std::f64::consts::PI * r * r;
    let lai = 1.0;
    let n = (lai * side * side / a).round() as usize;
    // (Azimuth 0 makes the rays' x exactly −0, which the BVH once missed.)
    for (zenith, azimuth) in [(0.0, 30.0), (30.0, 30.0), (30.0, 0.0), (60.0, 30.0)] {
        let scene = plot(&dir, n, r, side, (zenith, azimuth), (0.0, 0.0), 0.0, false);
        let (f, forest) = fluxes(&scene, 90_000);
        let gap = projected_gap_fraction(&scene, &forest, 1000);
        let grid_error = (gap - projected_gap_fraction(&scene, &forest, 500)).abs();
        let layer_lai = forest.leaves.iter().map(|l| l.area as f64).sum::<f64>() / (side * side);
        let beer = (-layer_lai).exp();
        let spread = beer * (layer_lai * a / (side * side)).sqrt();
        println!(
            "zenith {zenith}°, azimuth {azimuth}°: reaching the soil {:.4} ± {:.4}, projected gap fraction {gap:.4} (grid ± {grid_error:.1e}), Beer–Lambert exp(−{layer_lai:.3}) = {beer:.4} ± {spread:.4}",
            f.reaching_soil.value[1], f.reaching_soil.standard_error[1]
        );
        for k in 0..3 {
            let (t, se) = (f.reaching_soil.value[k], f.reaching_soil.standard_error[k]);
            assert!(
                (t - gap).abs() <= 4.0 * se + grid_error + 1e-3,
                "zenith {zenith}°, channel {k}: {t} ± {se} of the light reaches the soil, the gap fraction is {gap}"
            );
            assert_eq!(
                f.albedo.value[k], 0.0,
                "black leaves and soil reflect nothing"
            );
            assert!(
                (f.absorbed_by_soil.value[k] - t).abs() < 1e-12,
                "a black soil absorbs what reaches it"
            );
        }
        assert!(
            (gap - beer).abs() <= 3.0 * spread,
            "zenith {zenith}°: gap fraction {gap} is not Beer–Lambert's {beer} ± {spread}"
        );
        assert_eq!(f.truncated, 0);
    }
}

/// The conservative canopy (RAMI's "purist corner"): leaves that reflect and transmit half each,
/// a white soil, nothing absorbed anywhere: in the periodic plot every ray of sunlight leaves
/// the canopy upward — the albedo is exactly 1 (a ray lost through a seam of the tiling, or
/// through the ground, would never come back and be counted as absorbed).
#[test]
fn a_conservative_canopy_reflects_all_the_light() {
    let dir = scratch("conservative");
    let (r, side) = (0.1, 4.0);
    let n = (2.0 * side * side / (std::f64::consts::PI * r * r)).round() as usize; // LAI 2
    let scene = plot(&dir, n, r, side, (30.0, 30.0), (0.5, 0.5), 1.0, false);
    let (f, _) = fluxes(&scene, 30_000);
    println!(
        "conservative canopy: albedo {:?}, reaching the soil {:?}",
        f.albedo.value, f.reaching_soil.value
    );
    assert_eq!(f.truncated, 0);
    for k in 0..3 {
        assert_eq!(f.albedo.value[k], 1.0, "channel {k}: {:?}", f.albedo);
        assert_eq!(f.absorbed_by_leaves.value[k], 0.0);
        assert_eq!(f.absorbed_by_soil.value[k], 0.0);
    }
}

/// A bare white-and-grey soil: albedo = the soil's albedo, by counting, within binomial noise;
/// its budget adds up to 1.
#[test]
fn bare_soil_reflects_its_albedo() {
    let dir = scratch("bare");
    let scene = plot(&dir, 1, 0.001, 4.0, (40.0, 30.0), (0.0, 0.0), 0.3, false);
    let (f, _) = fluxes(&scene, 60_000);
    for k in 0..3 {
        let (a, se) = (f.albedo.value[k], f.albedo.standard_error[k]);
        assert!(
            (a - 0.3).abs() <= 4.0 * se,
            "channel {k}: albedo {a} ± {se}"
        );
        let sum = a + f.absorbed_by_leaves.value[k] + f.absorbed_by_soil.value[k];
        assert!((sum - 1.0).abs() < 1e-12, "{sum}");
    }
}

/// A bare Lambertian soil's BRF is its albedo toward every view (the sun's light at the soil,
/// then nothing else comes back: exactly `a`, up to the one tiny disc the plot must hold).
#[test]
fn a_bare_soils_brf_is_its_albedo_in_every_direction() {
    let dir = scratch("bare-brf");
    let scene = plot(&dir, 1, 0.001, 4.0, (40.0, 30.0), (0.0, 0.0), 0.3, false);
    let forest = Forest::build(&scene).unwrap();
    let p = flux::PeriodicPlot::new(&scene, &forest).unwrap();
    let views = [(0.0, 0.0), (30.0, 90.0), (60.0, 200.0), (80.0, 10.0)];
    for b in flux::brf(&p, &views, 3_000, 1) {
        for k in 0..3 {
            assert!(
                (b.value[k] - 0.3).abs() < 1e-3,
                "view {}°/{}°, channel {k}: BRF {}",
                b.zenith_deg,
                b.azimuth_deg,
                b.value[k]
            );
        }
    }
}

/// Helmholtz reciprocity: with the sun and the view swapped, a canopy's BRF is the same, within
/// the two estimates' noise; and the BRF's cosine-weighted mean over all views (a backward,
/// next-event estimator) is the albedo that `trace` counts (a forward, analog one).
#[test]
fn the_brf_is_reciprocal_and_integrates_to_the_counted_albedo() {
    let dir = scratch("brf");
    let (r, side) = (0.1, 4.0);
    let n = (1.5 * side * side / (std::f64::consts::PI * r * r)).round() as usize; // LAI 1.5
    let (s, v) = ((30.0, 0.0), (50.0, 120.0));
    let optics = (0.4, 0.3);
    let at_sun = |sun: (f64, f64)| {
        let scene = plot(&dir, n, r, side, sun, optics, 0.3, false);
        let forest = Forest::build(&scene).unwrap();
        (
            flux::PeriodicPlot::new(&scene, &forest).unwrap(),
            scene,
            forest,
        )
    };
    let (plot_s, scene_s, forest_s) = at_sun(s);
    let (plot_v, _, _) = at_sun(v);
    let a = flux::brf(&plot_s, &[v], 60_000, 1)[0];
    let b = flux::brf(&plot_v, &[s], 60_000, 2)[0];
    println!(
        "BRF sun {s:?} → view {v:?}: {:?} ± {:?}",
        a.value, a.standard_error
    );
    println!(
        "BRF sun {v:?} → view {s:?}: {:?} ± {:?}",
        b.value, b.standard_error
    );
    for k in 0..3 {
        let tol = 4.0 * a.standard_error[k].hypot(b.standard_error[k]);
        assert!(
            (a.value[k] - b.value[k]).abs() <= tol,
            "channel {k}: {} vs {} (tolerance {tol})",
            a.value[k],
            b.value[k]
        );
    }
    let by_brf = flux::brf_albedo(&plot_s, 60_000, 3);
    let counted = flux::trace(&scene_s, &forest_s, 60_000, 4).unwrap().albedo;
    println!(
        "albedo: BRF integral {:?} ± {:?}, counted {:?} ± {:?}",
        by_brf.value, by_brf.standard_error, counted.value, counted.standard_error
    );
    for k in 0..3 {
        let tol = 4.0 * by_brf.standard_error[k].hypot(counted.standard_error[k]);
        assert!(
            (by_brf.value[k] - counted.value[k]).abs() <= tol,
            "channel {k}: the BRF integrates to {} but {} is counted (tolerance {tol})",
            by_brf.value[k],
            counted.value[k]
        );
    }
}

/// A turbid ball for the measured kernel: `n` discs of radius `r` at uniform positions inside a
/// ball of radius `radius` centred 4 m up, uniform (spherical) orientations; no ground, no sky.
fn turbid_ball(dir: &Path, n: usize, r: f64, radius: f64, sigma: &str) -> Scene {
    let mut rng = Pcg64::seed_from_u64(3);
    let mut text = String::from("# radius x y z nx ny nz\n");
    let inside = |rng: &mut Pcg64, k: f64| loop {
        let v = [0; 3].map(|_| rng.uniform(-k..k));
        let s = v.iter().map(|x| x * x).sum::<f64>();
        if s <= k * k && s > 1e-4 * k * k {
            return (v, s.sqrt());
        }
    };
    for _ in 0..n {
        let (p, _) = inside(&mut rng, radius);
        let (m, len) = inside(&mut rng, 1.0);
        text += &format!(
            "{r} {} {} {} {} {} {}\n",
            p[0],
            p[1] + 4.0,
            p[2],
            m[0] / len,
            m[1] / len,
            m[2] / len
        );
    }
    std::fs::write(dir.join("ball.txt"), text).unwrap();
    let ball = std::fs::read_to_string(common::data_dir().join("turbid_ball.toml")).unwrap();
    let toml = format!("{ball}\n[indirect]\nsigma = \"{sigma}\"\n");
    Scene::from_toml(&toml, "turbid ball", dir, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// The turbid ball of the measured kernel's and sky view's tests: radius 2 m, discs of 5 cm radius,
/// mean free path 1 m.
const BALL: (f64, f64, f64) = (2.0, 0.05, 1.0);

/// Discs of radius `r` that give a ball of radius `radius` the mean free path `ell` (`G` = ½).
fn ball_leaves(radius: f64, r: f64, ell: f64) -> usize {
    let volume = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    (volume / (0.5 * ell) / (std::f64::consts::PI * r * r)).round() as usize
}

/// `sigma = "auto"` traces each sampled leaf's hemisphere (`sylva::indirect::visibility`). In a
/// turbid ball of small, randomly oriented leaves (mean free path `ℓ = 1/(G u_L)`, G = ½) the
/// fraction of a leaf's cosine-weighted rays that meet another leaf, averaged over the leaves, is
/// `1 − E[exp(−s/ℓ)]`, `s` the distance from a uniform point of the ball to its surface along a
/// uniform direction, whose density is `p(s) = 3/(4R) (1 − s²/(4R²))` on `[0, 2R]` (the sphere's
/// chord-length distribution). Then the solved σ must make the exchange's own gather — the
/// oracle's `Σ F k` over *every* leaf, with the energy bound — equal that fraction, for both
/// kernels (the measurement samples a few hundred leaves, so within their spread).
#[test]
fn the_measured_kernel_gathers_what_the_leaves_of_a_turbid_ball_see() {
    use sylva::indirect::{oracle, KernelSettings};
    let dir = scratch("ball");
    let (radius, r, ell) = BALL;
    let n = ball_leaves(radius, r, ell);
    let steps = 4000;
    let beer: f64 = (0..steps)
        .map(|k| {
            let s = (k as f64 + 0.5) / steps as f64 * 2.0 * radius;
            3.0 / (4.0 * radius) * (1.0 - s * s / (4.0 * radius * radius)) * (-s / ell).exp()
        })
        .sum::<f64>()
        * (2.0 * radius / steps as f64);
    let expected = 1.0 - beer;
    for (kernel, sigma_range) in [("gaussian", 0.3..1.5), ("laplacian", 0.5..3.0)] {
        let mut scene = turbid_ball(&dir, n, r, radius, "auto");
        scene.indirect.kernel = match kernel {
            "gaussian" => sylva::scene::Kernel::Gaussian,
            _ => sylva::scene::Kernel::Laplacian,
        };
        let forest = Forest::build(&scene).unwrap();
        let settings = KernelSettings::resolve(&scene, &forest).expect("an exchange");
        let m = &settings.measured[0];
        let sigma = m.sigma.expect("a σ");
        // The receivers' own spread: a leaf near the surface sees half as much as one inside.
        let tolerance = 0.03;
        println!(
            "{kernel}: {n} leaves, measured hemisphere fraction {:.4} (closed form {expected:.4}), unoccluded Σ F {:.3}, σ {sigma:.3} m, {} rays",
            m.measured_form_factor, m.unoccluded_form_factor, m.rays
        );
        assert!(
            (m.measured_form_factor - expected).abs() < tolerance,
            "{kernel}: the leaves see {} of their hemisphere, Beer–Lambert says {expected}",
            m.measured_form_factor
        );
        assert!(
            !m.capped && sigma_range.contains(&sigma),
            "{kernel}: σ = {sigma}"
        );
        let sums = oracle::form_factor_sums(&forest.leaves, &settings);
        let gathered = sums
            .iter()
            .map(|s| s[0].min(1.0) + s[1].min(1.0))
            .sum::<f64>()
            / (2 * sums.len()) as f64;
        assert!(
            (gathered - m.measured_form_factor).abs() < tolerance,
            "{kernel}: at σ = {sigma} the exchange gathers {gathered} of form factor per face, the leaves see {}",
            m.measured_form_factor
        );
        // The closure fitted at σ keeps that mean over every leaf too, and fits the faces at least
        // as well as the bound alone.
        let k = settings.species[0].expect("the ball's kernel");
        let closed = sums
            .iter()
            .map(|s| k.closure.apply(s[0]) + k.closure.apply(s[1]))
            .sum::<f64>()
            / (2 * sums.len()) as f64;
        println!(
            "{kernel}: closure a {:.3}, b {:.2}: {closed:.4} of form factor per face; per-face RMS {:.4} (the bound's {:.4})",
            k.closure.scale, k.closure.exponent, m.closure_rms, m.bound_rms
        );
        assert!(
            (closed - m.measured_form_factor).abs() < tolerance,
            "{kernel}: the closure gathers {closed} per face, the leaves see {}",
            m.measured_form_factor
        );
        assert!(
            m.closure_rms <= m.bound_rms,
            "{kernel}: {} > {}",
            m.closure_rms,
            m.bound_rms
        );
        // The profile accounts for every hit and for the kernel's whole gather (before the bound).
        let hits: f64 = m.profile.iter().map(|b| b.measured).sum();
        assert!((hits - m.measured_form_factor).abs() < 1e-9);
        assert!(m
            .profile
            .iter()
            .all(|b| b.kernel >= 0.0 && b.d_max > b.d_min));
    }
}

/// The measured sky view (`sylva::reference::sky_view`) in a turbid ball of small, randomly
/// oriented leaves (mean free path `ℓ` = 1 m): a face's measured `V` is the fraction of its
/// cosine-distributed rays above the horizon that leave the ball unmet, whose mean over the
/// leaves is Beer–Lambert's `exp(−s/ℓ)` (`s` the distance to the ball's surface) averaged the
/// same way — each face by the share of its rays above the horizon, a face counting when one of
/// its 16 rays heads there. The closed form's own integral is a Monte Carlo one of 400,000 faces;
/// the tolerance is 5 standard errors of the measurement (its faces' spread) and of that integral.
/// The fit then keeps the measured mean (its scale is chosen for it).
#[test]
fn the_measured_sky_view_of_a_turbid_ball_is_its_beer_lambert_transmittance() {
    use sylva::forest::canopy::CanopyField;
    use sylva::reference::geometry::SceneGeometry;
    use sylva::reference::sky_view::{self, FaceClass, RAYS_PER_FACE};
    let dir = scratch("ball-sky");
    let (radius, r, ell) = BALL;
    let n = ball_leaves(radius, r, ell);
    let scene = turbid_ball(&dir, n, r, radius, "auto");
    let forest = Forest::build(&scene).unwrap();
    let geometry = SceneGeometry::build_quick(&scene, &forest);
    let field = CanopyField::build(&forest.leaves, forest.tree_bounds().unwrap(), 0.5, true);
    let measured = sky_view::measure(&forest, &geometry, &field);
    let m = measured
        .iter()
        .find(|m| m.class == FaceClass::Leaves)
        .expect("the leaves' measurement");
    // The closed form, by Monte Carlo over faces (uniform points, uniform normals).
    let mut rng = Pcg64::seed_from_u64(11);
    let unit = |rng: &mut Pcg64| loop {
        let v = glam::DVec3::new(
            rng.uniform(-1.0..1.0),
            rng.uniform(-1.0..1.0),
            rng.uniform(-1.0..1.0),
        );
        let s = v.length_squared();
        if s <= 1.0 && s > 1e-6 {
            return v;
        }
    };
    let (mut sum, mut weights, mut sum2) = (0.0, 0.0, 0.0);
    let faces = 400_000;
    for _ in 0..faces {
        let p = unit(&mut rng) * radius;
        let normal = unit(&mut rng).normalize();
        let up_share = (1.0 + normal.y) / 2.0;
        let w = 1.0 - (1.0 - up_share).powi(RAYS_PER_FACE as i32);
        // One cosine-distributed direction about the normal, above the horizon.
        let (t, b) = normal.any_orthonormal_pair();
        let dir = loop {
            let (u1, u2) = (rng.unit_f64(), rng.unit_f64());
            let phi = 2.0 * std::f64::consts::PI * u2;
            let d = t * (u1.sqrt() * phi.cos())
                + b * (u1.sqrt() * phi.sin())
                + normal * (1.0 - u1).sqrt();
            if d.y > 0.0 {
                break d;
            }
        };
        let pd = p.dot(dir);
        let s = -pd + (pd * pd - p.length_squared() + radius * radius).sqrt();
        let v = (-s / ell).exp();
        sum += w * v;
        sum2 += w * v * v;
        weights += w;
    }
    let expected = sum / weights;
    let integral_error = ((sum2 / weights - expected * expected) / faces as f64).sqrt();
    let tolerance = 5.0 * (m.standard_error.powi(2) + integral_error.powi(2)).sqrt();
    println!(
        "{n} leaves: measured V {:.4} ± {:.4} over {} faces ({} rays), Beer–Lambert {expected:.4}; the field gives {:.4}, fitted (a {:.3}, b {:.2}) {:.4}",
        m.measured, m.standard_error, m.faces, m.rays, m.field, m.fit.scale, m.fit.exponent, m.fitted
    );
    assert!(m.faces > 400, "{} faces", m.faces);
    assert!(
        (m.measured - expected).abs() < tolerance,
        "the leaves see {} of their sky, Beer–Lambert says {expected} (tolerance {tolerance})",
        m.measured
    );
    assert!(
        (m.fitted - m.measured).abs() < 1e-9,
        "the fit keeps the mean: {} against {}",
        m.fitted,
        m.measured
    );
    // No bark in a leaf cloud: nothing measured, the field left as it is.
    for b in measured.iter().filter(|m| m.class != FaceClass::Leaves) {
        assert_eq!(
            (b.faces, b.fit),
            (0, sylva::forest::canopy::SkyViewFit::IDENTITY)
        );
    }
}

/// `indirect.bounces = "auto"` (docs/lighting.md "Bounces") runs as many bounces as leave at most
/// `MISSING_LIGHT` of the exchange's whole multiple scattering out, and not many more: in a turbid
/// ball of bright leaves (`ρ_r = ρ_t = 0.4`; 2,000 discs of 5 cm in 1.5 m, mean free path 1.8 m), every leaf
/// lit alike, the exchange's own series (its oracle, the scene's far field) after the chosen count
/// holds all but at most 2 % of what 48 bounces gather, and one bounce fewer misses more than a
/// quarter of that.
#[test]
fn automatic_bounces_leave_out_at_most_the_light_they_promise() {
    use sylva::indirect::{oracle, ExchangeElements, KernelSettings, LeafOptics, MISSING_LIGHT};
    let dir = scratch("ball-bounces");
    let scene = turbid_ball(&dir, 2000, 0.05, 1.5, "auto");
    assert_eq!(scene.indirect.bounces, sylva::scene::Bounces::Auto);
    let forest = Forest::build(&scene).unwrap();
    let settings = KernelSettings::resolve(&scene, &forest).expect("an exchange");
    let x = ExchangeElements::new(&forest, &settings);
    let optics = LeafOptics::of_exchange(&scene, &forest, &settings);
    let lit = vec![[Vec3::ONE; 2]; x.elements.len()];
    let power = |bounces: u32| -> f64 {
        let mut s = settings.clone();
        s.bounces = bounces;
        let e = oracle::leaf_indirect(&x.elements, &optics, &s, &lit, None);
        e.iter()
            .zip(x.elements.iter())
            .map(|(e, l)| l.area as f64 * (e[0] + e[1]).y as f64)
            .sum()
    };
    let n = settings.bounces;
    let all = power(48);
    let missing = |b: u32| 1.0 - power(b) / all;
    let (at_n, before) = (missing(n), missing(n - 1));
    println!(
        "gain {:.3} → {n} bounces: missing {at_n:.4} (one fewer {before:.4})",
        settings.bounce_gain.unwrap()
    );
    assert!(n > 1, "bright leaves need more than one bounce");
    assert!(at_n <= MISSING_LIGHT, "{n} bounces miss {at_n}");
    assert!(
        before > MISSING_LIGHT / 4.0,
        "{} bounces already miss only {before}",
        n - 1
    );
}

/// The approximation's budget of `scene`'s plot (tiled as `sylva fluxes --approximation` does)
/// on a validated GPU.
fn approximation_budget(scene: &Scene) -> sylva::renderer::plot::PlotBudget {
    let forest = Forest::build(scene).unwrap();
    let (b, messages) = common::run_validated(|gpu| {
        sylva::renderer::plot::plot_budget(gpu, scene, &forest, None, 0)
            .unwrap_or_else(|e| panic!("{e}"))
    });
    common::assert_no_messages(&messages);
    b
}

/// Each bounce of the exchange only passes light on: what escapes never shrinks and what is in
/// flight shrinks, and every budget balances (intercepted = absorbed + escaped + in flight).
fn assert_bounces_pass_light_on(b: &sylva::renderer::plot::PlotBudget) {
    for k in 0..3 {
        for w in b.budgets.windows(2) {
            assert!(
                w[1].escaped[k] >= w[0].escaped[k] - 1e-6,
                "channel {k}: bounce {} lets less light escape than bounce {}: {:?}",
                w[1].bounces,
                w[0].bounces,
                b.budgets
            );
            assert!(w[1].in_flight[k] < w[0].in_flight[k], "{:?}", b.budgets);
        }
        for x in &b.budgets {
            let sum = x.absorbed_by_leaves[k]
                + x.absorbed_by_soil[k]
                + x.absorbed_by_bark[k]
                + x.escaped[k]
                + x.in_flight[k];
            assert!((sum - x.intercepted[k]).abs() < 1e-6, "{x:?}");
        }
    }
}

/// The approximation's flux budget of a leaf layer (LAI 1, a spherical leaf-angle distribution,
/// bright leaves over a grey soil, sun 30° from the zenith; defaults but six bounces, the plot
/// tiled as `sylva fluxes --approximation` does) against the path tracer's counting of the same periodic plot. The intercepted
/// light is the incident within 4 standard deviations of the approximation's point sampling of
/// the sun (each leaf lit or not at its centre: at most `A √(N/4)` of flux over `N` leaves of
/// area `A`; each soil patch the mean of 4 × 4 points, nearly independent at a spacing above the
/// leaves' radius: at most `√(1/4 / points)` of the cell). The albedo (by the balance) and the
/// absorption by the leaves and by the soil are within 10 % of the counts — the issue's
/// tolerance for the approximation's BRF — and so is the leaves' absorption in each of four
/// height layers (the count's standard error there ≈ 2.5 %); docs/canopy.md has the measured
/// figures.
#[test]
fn the_approximations_flux_budget_agrees_with_the_counted_one() {
    let dir = scratch("approximation");
    let (r, side) = (0.05, 4.0);
    let n = (side * side / (std::f64::consts::PI * r * r)).round() as usize; // LAI 1
    let mut scene = plot(&dir, n, r, side, (30.0, 30.0), (0.4, 0.3), 0.3, true);
    scene.indirect.bounces = sylva::scene::Bounces::Fixed(6);
    // Patches of an eighth of a metre: the soil's sun is their mean over 4 × 4 points each.
    let patch = 0.125;
    scene.ground.as_mut().unwrap().patch_size = patch;
    let forest = Forest::build(&scene).unwrap();
    let counted = flux::trace_with_layers(&scene, &forest, 90_000, 3, 4).unwrap();
    let (b, messages) = common::run_validated(|gpu| {
        sylva::renderer::plot::plot_budget(gpu, &scene, &forest, None, 4)
            .unwrap_or_else(|e| panic!("{e}"))
    });
    common::assert_no_messages(&messages);
    let last = b.budgets.last().unwrap();
    let leaf_area = std::f64::consts::PI * r * r;
    let points = 16.0 * (side / patch).powi(2);
    let sampling = leaf_area * (n as f64 / 4.0).sqrt() / (side * side) + (0.25 / points).sqrt();
    println!(
        "counted: {counted:?}\napproximation: {last:?}\nsampling σ of the interception {sampling:.4}"
    );
    assert_eq!(last.bounces, 6);
    assert_bounces_pass_light_on(&b);
    assert_eq!(counted.absorbed_by_layer.len(), 4);
    assert_eq!(b.absorbed_by_layer.len(), 4);
    for (c, a) in counted.absorbed_by_layer.iter().zip(&b.absorbed_by_layer) {
        println!(
            "layer {:.2}–{:.2} m: counted {:.4} ± {:.4}, approximated {:.4}",
            c.bottom, c.top, c.absorbed.value[1], c.absorbed.standard_error[1], a.absorbed[1]
        );
        assert!((c.bottom - a.bottom).abs() < 1e-3 && (c.top - a.top).abs() < 1e-3);
        for k in 0..3 {
            assert!(
                (a.absorbed[k] / c.absorbed.value[k] - 1.0).abs() < 0.10,
                "layer {:.2}–{:.2} m, channel {k}: the approximation {}, counted {} ± {}",
                c.bottom,
                c.top,
                a.absorbed[k],
                c.absorbed.value[k],
                c.absorbed.standard_error[k]
            );
        }
    }
    // The layers share out the leaves' absorption.
    let layered: f64 = b.absorbed_by_layer.iter().map(|l| l.absorbed[1]).sum();
    assert!((layered - last.absorbed_by_leaves[1]).abs() < 1e-6);
    let within = |what: &str, a: f64, c: f64, tolerance: f64| {
        assert!(
            (a / c - 1.0).abs() < tolerance,
            "{what}: the approximation {a}, counted {c}"
        );
    };
    for k in 0..3 {
        within("intercepted", last.intercepted[k], 1.0, 4.0 * sampling);
        within("albedo", last.escaped[k], counted.albedo.value[k], 0.10);
        within(
            "absorbed by the leaves",
            last.absorbed_by_leaves[k],
            counted.absorbed_by_leaves.value[k],
            0.10,
        );
        within(
            "absorbed by the soil",
            last.absorbed_by_soil[k],
            counted.absorbed_by_soil.value[k],
            0.10,
        );
    }
}

/// The conservative canopy by the approximation: nothing is absorbed, so every bounce moves
/// light from "in flight" to "escaped", and the albedo converges to the light the elements
/// intercept (the direct light's budget, 1 up to the shadow map): within 5 % of 1 after twelve
/// bounces of a LAI-1 layer.
#[test]
fn the_approximations_conservative_canopy_converges_to_an_albedo_of_one() {
    let dir = scratch("approximation-conservative");
    let (r, side) = (0.1, 4.0);
    let n = (side * side / (std::f64::consts::PI * r * r)).round() as usize; // LAI 1
    let mut scene = plot(&dir, n, r, side, (30.0, 30.0), (0.5, 0.5), 1.0, false);
    scene.indirect.bounces = sylva::scene::Bounces::Fixed(12);
    let b = approximation_budget(&scene);
    println!("conservative canopy by the approximation: {:?}", b.budgets);
    assert_bounces_pass_light_on(&b);
    let last = b.budgets.last().unwrap();
    for k in 0..3 {
        assert_eq!(last.absorbed_by_leaves[k], 0.0);
        assert_eq!(last.absorbed_by_soil[k], 0.0);
        assert!(
            (last.escaped[k] - 1.0).abs() < 0.05,
            "channel {k}: albedo {} after 12 bounces",
            last.escaped[k]
        );
    }
}

/// The approximation's BRF (orthographic images of the tiled plot, the middle cell's mean)
/// against the path tracer's in the sun's principal plane, hot spot included: the LAI-1
/// spherical canopy of bright leaves of [`the_approximations_flux_budget_agrees_with_the_counted_one`]
/// (three bounces), within 10 % per direction — the issue's tolerance for the approximation's
/// BRF (the path tracer's standard error here is under 1 %).
#[test]
fn the_approximations_brf_agrees_with_the_path_traced_one() {
    let dir = scratch("approximation-brf");
    let (r, side) = (0.05, 4.0);
    let n = (side * side / (std::f64::consts::PI * r * r)).round() as usize; // LAI 1
    let mut scene = plot(&dir, n, r, side, (30.0, 0.0), (0.4, 0.3), 0.3, true);
    scene.indirect.bounces = sylva::scene::Bounces::Fixed(3);
    let forest = Forest::build(&scene).unwrap();
    // View zenith 60° and 30° on the forward side, the zenith, the hot spot (30° toward the
    // sun) and 60° on the sun's side.
    let views = [
        (60.0, 180.0),
        (30.0, 180.0),
        (0.0, 0.0),
        (30.0, 0.0),
        (60.0, 0.0),
    ];
    let plot = flux::PeriodicPlot::new(&scene, &forest).unwrap();
    let traced = flux::brf(&plot, &views, 60_000, 5);
    let (approximated, messages) = common::run_validated(|gpu| {
        sylva::renderer::plot::plot_brf(gpu, &scene, &forest, &views, None, 128)
            .unwrap_or_else(|e| panic!("{e}"))
    });
    common::assert_no_messages(&messages);
    for (t, a) in traced.iter().zip(&approximated.brf) {
        println!(
            "zenith {} azimuth {}: traced {:.4} ± {:.4}, approximated {:.4} ({} pixels)",
            t.zenith_deg, t.azimuth_deg, t.value[1], t.standard_error[1], a.value[1], a.pixels
        );
        assert!(a.pixels > 1000);
        for k in 0..3 {
            assert!(
                (a.value[k] / t.value[k] - 1.0).abs() < 0.10,
                "zenith {} azimuth {}, channel {k}: the approximation {}, the path tracer {} ± {}",
                t.zenith_deg,
                t.azimuth_deg,
                a.value[k],
                t.value[k],
                t.standard_error[k]
            );
        }
    }
}
