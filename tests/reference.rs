//! The path-traced reference (issue 4, "Tests that must exist"): it converges at the Monte Carlo
//! rate, is deterministic per seed, and reproduces closed forms — a leaf under a zenith sun seen
//! from both faces, the ground under a uniform and under a Preetham sky (no interreflection on a
//! plane), alpha-tested leaves cut by their texture for camera and shadow rays, and the
//! multiple-bounce geometric series between two large facing plates (the furnace); and it agrees
//! with `render` (on lavapipe) where the real-time approximation is exact.
//!
//! Every tolerance is statistical: the noise of a mean is measured from two renders with different
//! seeds (`Noise`), and a check allows 5 standard errors of it, plus `f32` rounding (1e-5
//! relative) where a value is exact up to rounding. No tolerance is tuned to pass.

mod common;

use common::catalogue::*;
use glam::Vec3;
use std::f32::consts::PI;
use std::path::{Path, PathBuf};
use sylva::forest::Forest;
use sylva::reference::{ReferenceImages, ReferenceOptions, ReferenceScene, SamplerKind};
use sylva::renderer::Component;
use sylva::scene::Scene;

/// Standard errors a mean may be off by.
const SIGMAS: f64 = 5.0;
/// Relative rounding allowance for values exact up to `f32` arithmetic.
const ROUNDING: f64 = 1e-5;

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sylva-reference-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `name.obj` + `name.mtl` into `dir`: one horizontal square quad of side `size` at height
/// `y`, centred on the Y axis, front face +Y, of material `material`, with uv 0..1.
fn write_quad_obj(dir: &Path, name: &str, size: f64, y: f64, material: &str) {
    let h = size / 2.0;
    let obj = format!(
        "mtllib {name}.mtl\no quad\nusemtl {material}\n\
         v {a} {y} {h}\nv {h} {y} {h}\nv {h} {y} {a}\nv {a} {y} {a}\n\
         vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
        a = -h
    );
    std::fs::write(dir.join(format!("{name}.obj")), obj).unwrap();
    std::fs::write(
        dir.join(format!("{name}.mtl")),
        format!("newmtl {material}\nKd 0.5 0.5 0.5\n"),
    )
    .unwrap();
}

fn load(text: &str, dir: &Path) -> Scene {
    Scene::from_toml(text, "test scene", dir, &[]).unwrap_or_else(|e| panic!("scene: {e}"))
}

fn opts(spp: u32, seed: u64) -> ReferenceOptions {
    ReferenceOptions {
        spp,
        seed,
        max_depth: 64,
        progress: false,
        sampler: SamplerKind::Sobol,
    }
}

/// Two renders of one scene with different seeds.
struct TwoSeeds {
    a: ReferenceImages,
    b: ReferenceImages,
}

fn two_seeds(scene: &Scene, spp: u32) -> (TwoSeeds, Forest) {
    let forest = Forest::build(scene).unwrap();
    let rs = ReferenceScene::new(scene, &forest).unwrap();
    let a = rs.render(&opts(spp, 1)).unwrap();
    let b = rs.render(&opts(spp, 2)).unwrap();
    assert_eq!(a.stats.dropped_samples + b.stats.dropped_samples, 0);
    (TwoSeeds { a, b }, forest)
}

/// Mean of a component over a set of pixels (both seeds averaged), per channel, with the standard
/// error of that mean measured from the two seeds: the seed difference `d` of a pixel has variance
/// `2σ²` (σ² the variance of one render's pixel), so the mean of `(a + b)/2` over `N` pixels has
/// standard error `std(d)/(2√N)`.
struct Noise {
    mean: [f64; 3],
    se: [f64; 3],
}

impl TwoSeeds {
    fn noise(&self, c: Component, pixels: &[usize]) -> Noise {
        let (ia, ib) = (self.a.get(c), self.b.get(c));
        let n = pixels.len() as f64;
        let mut mean = [0.0; 3];
        let mut se = [0.0; 3];
        for k in 0..3 {
            let m: f64 = pixels
                .iter()
                .map(|&i| 0.5 * (ia[i][k] as f64 + ib[i][k] as f64))
                .sum::<f64>()
                / n;
            let dm: f64 = pixels
                .iter()
                .map(|&i| ia[i][k] as f64 - ib[i][k] as f64)
                .sum::<f64>()
                / n;
            let var_d: f64 = pixels
                .iter()
                .map(|&i| (ia[i][k] as f64 - ib[i][k] as f64 - dm).powi(2))
                .sum::<f64>()
                / (n - 1.0);
            mean[k] = m;
            se[k] = var_d.sqrt() / (2.0 * n.sqrt());
        }
        Noise { mean, se }
    }

    /// Asserts that component `c`'s mean over `pixels` is `want` within the statistics.
    fn check(&self, label: &str, c: Component, pixels: &[usize], want: Vec3) {
        let nz = self.noise(c, pixels);
        for k in 0..3 {
            let w = want[k] as f64;
            let tol = SIGMAS * nz.se[k] + ROUNDING * w.abs() + 1e-12;
            let err = (nz.mean[k] - w).abs();
            println!(
                "{label} {c:?}[{k}]: mean {:.6} want {w:.6} (error {:.2e}, standard error {:.2e}, {:.1} σ)",
                nz.mean[k],
                err,
                nz.se[k],
                if nz.se[k] > 0.0 { err / nz.se[k] } else { 0.0 }
            );
            assert!(
                err <= tol,
                "{label}: {c:?} channel {k}: mean {} over {} pixels but the closed form is {w} \
                 (error {err:.3e} > tolerance {tol:.3e} = {SIGMAS} standard errors {:.3e} + rounding)",
                nz.mean[k],
                pixels.len(),
                nz.se[k]
            );
        }
    }

    /// Every pixel of a 64 × 48 view of open ground under the catalogue's uniform sky is
    /// `a · L` within the statistics, all of it sky light: no sun, and no indirect light (a
    /// plane cannot light itself).
    fn check_open_ground(&self, label: &str) {
        let all: Vec<usize> = (0..64 * 48).collect();
        self.check(label, Component::Sky, &all, open_ground_radiance());
        assert!(self.all_zero(Component::Sun), "{label}: no sun");
        assert!(
            self.all_zero(Component::Indirect),
            "{label}: indirect light on an open plane"
        );
    }

    fn all_zero(&self, c: Component) -> bool {
        self.a
            .get(c)
            .iter()
            .chain(&self.b.get(c))
            .all(|p| *p == Vec3::ZERO)
    }
}

/// Pixels of the central `n × n` block.
fn centre(w: u32, h: u32, n: u32) -> Vec<usize> {
    let mut v = Vec::new();
    for y in h / 2 - n / 2..h / 2 + n / 2 {
        for x in w / 2 - n / 2..w / 2 + n / 2 {
            v.push((y * w + x) as usize);
        }
    }
    v
}

/// The catalogue's one leaf at 48 × 48: its sun component against the closed form, and nothing
/// else in the image.
fn one_leaf(label: &str, leaf: OneLeaf) {
    let leaf = OneLeaf { pixels: 48, ..leaf };
    let want = leaf.radiance();
    let scene = common::scene(&leaf.text());
    let (r, _) = two_seeds(&scene, 8);
    // The leaf spans 48/(5 tan 22.5°) ≈ 23 pixels: the central 16 × 16 are all leaf.
    let px = centre(48, 48, 16);
    r.check(label, Component::Sun, &px, want);
    assert!(r.all_zero(Component::Sky), "no sky in the scene");
    assert!(
        r.all_zero(Component::Indirect),
        "a lone leaf has nothing to bounce light from"
    );
    // Around the leaf the camera sees nothing: black.
    let sun_img = r.a.get(Component::Sun);
    assert_eq!(sun_img[0], Vec3::ZERO);
    assert_eq!(r.a.total(), sun_img);
}

#[test]
fn leaf_under_zenith_sun_seen_from_above_reflects_rho_r_over_pi() {
    one_leaf("leaf-above", OneLeaf::new(ABOVE, 90.0));
}

#[test]
fn leaf_under_zenith_sun_seen_from_below_transmits_rho_t_over_pi() {
    one_leaf("leaf-below", OneLeaf::new(BELOW, 90.0));
}

#[test]
fn leaf_under_oblique_sun_scales_with_its_cosine() {
    one_leaf("leaf-oblique", OneLeaf::new(ABOVE, 30.0));
}

/// A forest far from the origin (1e5 m) renders like one at the origin: positions are made
/// camera-relative in `f64` before they are rounded to `f32`.
#[test]
fn leaf_far_from_the_origin_is_rendered_like_at_the_origin() {
    let dir = scratch_dir("far");
    write_quad_obj(&dir, "leaf", 1.0, 3.0, "Leaves");
    let mut images = Vec::new();
    for offset in [0.0, 1e5] {
        let text = camera(
            [offset + 0.3, 5.5, offset + 1.5],
            [offset, 3.0, offset],
            [0.0, 1.0, 0.0],
            48,
            48,
        ) + &sun(60.0, E_SUN)
            + &species("leaf", "leaf.obj", RHO_R, RHO_T).replace(
                "position = [0.0, 0.0, 0.0]",
                &format!("position = [{offset:.1}, 0.0, {offset:.1}]"),
            );
        let scene = load(&text, &dir);
        let forest = Forest::build(&scene).unwrap();
        let r = ReferenceScene::new(&scene, &forest)
            .unwrap()
            .render(&opts(4, 1))
            .unwrap();
        images.push(r.sun);
    }
    let (near, far) = (&images[0], &images[1]);
    let lit = near.iter().filter(|p| **p != Vec3::ZERO).count();
    assert!(lit > 200, "the leaf is in view ({lit} pixels)");
    // The same pixels see the leaf, with the same radiance up to f32 rounding; edge pixels may
    // differ by a jittered sample landing on the other side of the outline (rounding of the
    // vertices' world positions is ~1e-11 m at the origin and ~1e-6 m here, relative to the eye
    // both are exact in f64).
    let mut differ = 0;
    for (a, b) in near.iter().zip(far) {
        if (*a - *b).abs().max_element() > 1e-5 * a.max_element().max(b.max_element()) {
            differ += 1;
        }
    }
    println!("far from the origin: {lit} leaf pixels, {differ} differ");
    assert!(differ * 50 <= lit, "{differ} of {lit} pixels differ");
}

/// The catalogue's open ground under `sky` instead of its uniform one.
fn ground_scene(sky: &str) -> String {
    open_ground().replace(&uniform_sky(L_SKY), sky)
}

/// The ground alone under a uniform sky of radiance `L`: `a·L` everywhere, all of it direct sky
/// light — a plane cannot light itself, so the indirect component is exactly zero.
#[test]
fn ground_under_uniform_sky_has_radiance_albedo_times_l_and_no_indirect() {
    let scene = load(&open_ground(), Path::new("."));
    let (r, _) = two_seeds(&scene, 16);
    r.check_open_ground("ground, uniform sky");
}

/// An infinite ground (`ground.extent = "infinite"`) seen toward the horizon, every pixel beyond its
/// 1 m square: the same closed form `a·L`, no indirect light; a square ground: black there.
#[test]
fn an_infinite_ground_reaches_the_horizon_and_a_square_ends() {
    let text = ground_beyond_its_square();
    let (square, _) = two_seeds(&load(&text, Path::new(".")), 4);
    for c in [Component::Sun, Component::Sky, Component::Indirect] {
        assert!(square.all_zero(c), "{c:?}: beyond a square ground is black");
    }
    let (r, _) = two_seeds(&load(&infinite(&text), Path::new(".")), 16);
    r.check_open_ground("ground beyond its square");
}

/// The ground alone under a sky that is not uniform: `a/π · E_sky(up)`, with `E_sky(up)` from the
/// sky's brute-force quadrature (its discretisation error estimated by halving the grid and
/// added). Two skies: Preetham, and an equirect image with a small patch 200× brighter than the
/// rest (what the sky importance sampling is for).
fn ground_under_sky(label: &str, sky_text: &str, dir: &Path) {
    let text = ground_scene(sky_text) + &sun(35.0, Vec3::ZERO);
    let scene = load(&text, dir);
    let (r, _) = two_seeds(&scene, 16);
    let sky = sylva::sky::SkyRadiance::from_scene(scene.sky.as_ref().unwrap(), scene.sun.as_ref())
        .unwrap();
    let e = sky.irradiance_reference(Vec3::Y, 256);
    let e_half = sky.irradiance_reference(Vec3::Y, 128);
    let want = ALBEDO / PI * e;
    let quad_err = (ALBEDO / PI * (e - e_half)).abs();
    let all: Vec<usize> = (0..64 * 48).collect();
    let nz = r.noise(Component::Sky, &all);
    for k in 0..3 {
        let tol = SIGMAS * nz.se[k] + quad_err[k] as f64 + ROUNDING * want[k] as f64;
        let err = (nz.mean[k] - want[k] as f64).abs();
        println!(
            "ground, {label} [{k}]: {:.6} want {:.6} (error {err:.2e}, se {:.2e}, quadrature {:.2e})",
            nz.mean[k], want[k], nz.se[k], quad_err[k]
        );
        assert!(
            err <= tol,
            "{label} channel {k}: {} vs {} (tolerance {tol:.3e})",
            nz.mean[k],
            want[k]
        );
    }
    assert!(r.all_zero(Component::Sun), "the sun's irradiance is 0");
    assert!(r.all_zero(Component::Indirect));
}

#[test]
fn ground_under_preetham_sky_has_radiance_albedo_times_irradiance_over_pi() {
    ground_under_sky(
        "Preetham sky",
        "[sky]\nmodel = \"preetham\"\nturbidity = 3.0\n",
        Path::new("."),
    );
}

#[test]
fn ground_under_equirect_sky_with_a_hot_spot_has_radiance_albedo_times_irradiance_over_pi() {
    let dir = scratch_dir("equirect");
    let (w, h) = (64u32, 33u32);
    let img = image::Rgb32FImage::from_fn(w, h, |i, j| {
        let base = [
            0.2 + 0.1 * (i as f32 / w as f32),
            0.3,
            0.5 - 0.2 * (j as f32 / h as f32),
        ];
        let hot = (20..23).contains(&i) && (8..10).contains(&j);
        image::Rgb(if hot { base.map(|c| c * 200.0) } else { base })
    });
    img.save(dir.join("sky.exr")).unwrap();
    ground_under_sky(
        "equirect sky",
        "[sky]\nmodel = \"equirect\"\nfile = \"sky.exr\"\nscale = 1.0\n",
        &dir,
    );
}

/// The furnace: a huge horizontal leaf sheet (`ρ_r`, `ρ_t`) 1 m above a huge ground of albedo
/// `a`, both 1 km wide, under a zenith sun `E`. Between the plates (form factor 1 − O(10⁻⁶)) the
/// light the sheet transmits bounces back and forth: the sheet's lower face leaves
/// `M = ρ_t E + ρ_r a M`, i.e. `M = ρ_t E / (1 − ρ_r a)` — the geometric series
/// `ρ_t E Σ (ρ_r a)^k`. Seen from between the plates:
/// - the ground (in the sheet's shadow): sun 0, indirect `a M / π`;
/// - the sheet's lower face: sun `ρ_t E/π` (transmitted straight), indirect `ρ_r a M / π`.
///
/// A closed box cannot be used as such: sylva has no emitters, and neither the sun nor the sky
/// (both at infinity) can light the inside of a closed box. The two plates are the enclosure of
/// the furnace in the limit of infinite size, lit through the sheet's transmission.
#[test]
fn furnace_between_two_plates_sums_the_geometric_series() {
    let (r_leaf, t_leaf, a) = (
        Vec3::new(0.5, 0.3, 0.1),
        Vec3::new(0.4, 0.3, 0.2),
        Vec3::new(0.8, 0.6, 0.9),
    );
    let dir = scratch_dir("furnace");
    write_quad_obj(&dir, "sheet", 1000.0, 1.0, "Leaves");
    let ground = format!(
        "[ground]\nsize = 1000.0\nalbedo = [{}, {}, {}]\n",
        a.x, a.y, a.z
    );
    let m = t_leaf * E_SUN / (Vec3::ONE - r_leaf * a);
    for (label, target, sun_want, ind_want) in [
        ("ground", 0.0, Vec3::ZERO, a * m / PI),
        ("sheet", 1.0, t_leaf * E_SUN / PI, r_leaf * a * m / PI),
    ] {
        let text = camera(
            [0.0, 0.5, 0.0],
            [0.0, target, 0.0],
            [0.0, 0.0, -1.0],
            32,
            24,
        ) + &sun(90.0, E_SUN)
            + &ground
            + &species("sheet", "sheet.obj", r_leaf, t_leaf);
        let scene = load(&text, &dir);
        let (r, _) = two_seeds(&scene, 64);
        let all: Vec<usize> = (0..32 * 24).collect();
        r.check(label, Component::Sun, &all, sun_want);
        r.check(label, Component::Indirect, &all, ind_want);
        assert!(r.all_zero(Component::Sky));
        // With direct light only (one vertex) nothing is left of the indirect term.
        let forest = Forest::build(&scene).unwrap();
        let direct_only = ReferenceScene::new(&scene, &forest)
            .unwrap()
            .render(&ReferenceOptions {
                max_depth: 1,
                ..opts(4, 3)
            })
            .unwrap();
        assert!(direct_only.indirect.iter().all(|p| *p == Vec3::ZERO));
    }
}

/// Alpha-tested leaves are cut by the leaf texture, for camera rays and for shadow rays. An OBJ
/// quad (uv 0..1) whose material's `map_d` is the procedural leaf's silhouette, seen straight on so that it fills the view, shows on average
/// `c · ρ_r E/π` (`c` the opaque fraction of the texels in view: camera rays through transparent
/// texels see the black background); an opaque leaf under it, seen from below, receives `1 − c`
/// of the zenith sun (shadow rays pass the transparent texels, over the same texels).
#[test]
fn alpha_tested_leaves_are_cut_for_camera_and_shadow_rays() {
    let dir = scratch_dir("alpha");
    // A 0.8 m alpha quad at y = 3.5 and a 2 m opaque leaf at y = 3 (two species).
    let (size, distance) = (0.8, 0.95);
    write_quad_obj(&dir, "top", size, 3.5, "Leaves");
    write_quad_obj(&dir, "bottom", 2.0, 3.0, "Leaves");
    // The top quad's material cut by the procedural leaf's silhouette, as an image (`map_d`).
    let leaf = sylva::forest::LeafTexture::generate();
    image::GrayImage::from_raw(leaf.size, leaf.size, leaf.alpha.clone())
        .unwrap()
        .save(dir.join("leaf.png"))
        .unwrap();
    std::fs::write(
        dir.join("top.mtl"),
        "newmtl Leaves\nKd 0.5 0.5 0.5\nmap_d leaf.png\n",
    )
    .unwrap();
    let species_text =
        species("top", "top.obj", RHO_R, RHO_T) + &species("bottom", "bottom.obj", RHO_R, RHO_T);
    for (label, camera_y, target_y) in [
        ("above", 3.5 + distance, 3.5),
        ("below", 3.0 - distance, 3.0),
    ] {
        let text = camera(
            [0.0, camera_y, 0.0],
            [0.0, target_y, 0.0],
            [0.0, 0.0, -1.0],
            48,
            48,
        ) + &sun(90.0, E_SUN)
            + &species_text;
        let scene = load(&text, &dir);
        let mut forest = Forest::build(&scene).unwrap();
        let top = scene.species_index("top").unwrap();
        assert!(forest.species[top].alpha_tested());
        assert_eq!(forest.leaf_textures, vec![leaf.clone()]);
        if label == "above" {
            // Only the alpha quad: nothing behind it.
            forest.instances.retain(|i| i.species as usize == top);
        }
        let rs = ReferenceScene::new(&scene, &forest).unwrap();
        let r = TwoSeeds {
            a: rs.render(&opts(16, 1)).unwrap(),
            b: rs.render(&opts(16, 2)).unwrap(),
        };
        // The opaque fraction of the view, by quadrature (its error estimated by halving).
        let seen = seen_coverage(&forest, size, distance, 4000);
        let quad_err = (seen - seen_coverage(&forest, size, distance, 2000)).abs();
        let (want, unit) = if label == "above" {
            (seen, RHO_R / PI * E_SUN)
        } else {
            (1.0 - seen, RHO_T / PI * E_SUN)
        };
        println!(
            "alpha {label}: opaque fraction in view {seen:.5} (quadrature error {quad_err:.1e}), \
             texture coverage {:.5}",
            leaf.coverage()
        );
        assert!(
            (0.3..0.8).contains(&seen),
            "the view shows the leaf's outline"
        );
        let all: Vec<usize> = (0..48 * 48).collect();
        let nz = r.noise(Component::Sun, &all);
        for k in 0..3 {
            let w = (want * unit[k]) as f64;
            let tol = SIGMAS * nz.se[k] + (quad_err * unit[k]) as f64 + ROUNDING * w;
            let err = (nz.mean[k] - w).abs();
            println!(
                "  [{k}] mean {:.6} want {w:.6} (error {err:.2e}, se {:.2e})",
                nz.mean[k], nz.se[k]
            );
            assert!(
                err <= tol,
                "alpha {label} channel {k}: {} vs {w} (tolerance {tol:.3e})",
                nz.mean[k]
            );
        }
    }
}

/// Opaque fraction of what a 45° camera sees of a `size` m quad (uv 0..1 as `write_quad_obj`
/// lays it) from `distance` straight above or below its centre: a plane facing the camera maps
/// pixels to equal areas, so this is the area fraction of the square in view (`n × n` midpoints).
fn seen_coverage(forest: &Forest, size: f64, distance: f64, n: usize) -> f32 {
    let half = distance * (22.5f64).to_radians().tan();
    assert!(half < size / 2.0, "the quad fills the view");
    let t = &forest.leaf_textures[0];
    let mut opaque = 0usize;
    for j in 0..n {
        for i in 0..n {
            let x = (-1.0 + 2.0 * (i as f64 + 0.5) / n as f64) * half;
            let z = (-1.0 + 2.0 * (j as f64 + 0.5) / n as f64) * half;
            // (The OBJ's `vt` v runs up the image: the texture's v is 1 − vt's.)
            let (u, v) = ((x / size + 0.5) as f32, (z / size + 0.5) as f32);
            if t.opaque(u, v) {
                opaque += 1;
            }
        }
    }
    opaque as f32 / (n * n) as f32
}

/// Mean square difference between two seeds of the default forest's total image, with its
/// standard error (`std(d²)/√N`).
fn seed_mse(rs: &ReferenceScene, spp: u32, sampler: SamplerKind) -> (f64, f64) {
    let render = |seed: u64| {
        rs.render(&ReferenceOptions {
            sampler,
            ..opts(spp, seed)
        })
        .unwrap()
        .total()
    };
    let (a, b) = (render(11), render(12));
    let d2: Vec<f64> = a
        .iter()
        .zip(&b)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] as f64 - q[k] as f64).powi(2)))
        .collect();
    let n = d2.len() as f64;
    let mean = d2.iter().sum::<f64>() / n;
    let var = d2.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt() / n.sqrt())
}

/// `a / b` with its standard error from theirs.
fn ratio((a, sa): (f64, f64), (b, sb): (f64, f64)) -> (f64, f64) {
    let r = a / b;
    (r, r * ((sa / a).powi(2) + (sb / b).powi(2)).sqrt())
}

fn small_default_forest() -> (Scene, Forest) {
    let scene = Scene::default_forest(&[
        "camera.width=80".to_string(),
        "camera.height=60".to_string(),
    ])
    .unwrap();
    let forest = Forest::build(&scene).unwrap();
    (scene, forest)
}

/// The reference converges: with independent samples and 4× as many of them the seed-to-seed
/// RMSE halves (the MSE of a mean of `n` independent samples is `σ²/n` exactly), within the
/// statistics of the MSE estimates.
#[test]
fn reference_converges_at_the_monte_carlo_rate() {
    let (scene, forest) = small_default_forest();
    let rs = ReferenceScene::new(&scene, &forest).unwrap();
    let m4 = seed_mse(&rs, 4, SamplerKind::Independent);
    let m16 = seed_mse(&rs, 16, SamplerKind::Independent);
    let (r, se) = ratio(m4, m16);
    println!(
        "independent: seed RMSE {:.4e} at 4 spp, {:.4e} at 16 spp (MSE ratio {r:.3} ± {se:.3})",
        m4.0.sqrt(),
        m16.0.sqrt()
    );
    assert!(
        (r - 4.0).abs() <= SIGMAS * se,
        "MSE ratio {r} is not 4 within {SIGMAS} standard errors ({se})"
    );
}

/// Stratified (Owen-scrambled Sobol) samples converge at least at the Monte Carlo rate and are
/// less noisy than independent ones at the same count: on the default forest at 16 spp the
/// seed-to-seed MSE is lower by more than its statistics allow by chance (its estimates are
/// honest: two seeds are two independent scrambles). Printed with `--nocapture`.
#[test]
fn stratified_samples_are_less_noisy_than_independent_ones() {
    let (scene, forest) = small_default_forest();
    let rs = ReferenceScene::new(&scene, &forest).unwrap();
    let s4 = seed_mse(&rs, 4, SamplerKind::Sobol);
    let s16 = seed_mse(&rs, 16, SamplerKind::Sobol);
    let i16 = seed_mse(&rs, 16, SamplerKind::Independent);
    let (rate, rate_se) = ratio(s4, s16);
    let (gain, gain_se) = ratio(i16, s16);
    println!(
        "sobol: seed RMSE {:.4e} at 4 spp, {:.4e} at 16 spp (MSE ratio {rate:.3} ± {rate_se:.3}); \
         independent at 16 spp {:.4e}: MSE {gain:.3} ± {gain_se:.3} × sobol's",
        s4.0.sqrt(),
        s16.0.sqrt(),
        i16.0.sqrt()
    );
    assert!(
        rate >= 4.0 - SIGMAS * rate_se,
        "Sobol's MSE ratio from 4 to 16 spp, {rate} ± {rate_se}, is below the Monte Carlo rate's 4"
    );
    assert!(
        gain - SIGMAS * gain_se > 1.0,
        "independent samples' MSE is only {gain} ± {gain_se} × Sobol's at 16 spp"
    );
}

/// Same seed, same image — whatever the number of threads; another seed, another image.
#[test]
fn reference_is_deterministic_per_seed() {
    let scene = Scene::default_forest(&[
        "camera.width=40".to_string(),
        "camera.height=30".to_string(),
    ])
    .unwrap();
    let forest = Forest::build(&scene).unwrap();
    let rs = ReferenceScene::new(&scene, &forest).unwrap();
    let a = rs.render(&opts(2, 5)).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| rs.render(&opts(2, 5)).unwrap());
    assert_eq!(a.sun, b.sun);
    assert_eq!(a.sky, b.sky);
    assert_eq!(a.indirect, b.indirect);
    assert_eq!(a.stats.rays, b.stats.rays);
    let c = rs.render(&opts(2, 6)).unwrap();
    assert_ne!(a.total(), c.total());
}

/// The default forest at 160 × 120: every component finite and ≥ 0, all three present, the
/// throughput reported (printed: run with `--nocapture`).
#[test]
fn default_forest_renders_and_reports_throughput() {
    let scene = Scene::default_forest(&[
        "camera.width=160".to_string(),
        "camera.height=120".to_string(),
    ])
    .unwrap();
    let forest = Forest::build(&scene).unwrap();
    let rs = ReferenceScene::new(&scene, &forest).unwrap();
    let r = rs.render(&opts(8, 1)).unwrap();
    let s = r.stats;
    println!(
        "default forest 160×120, {} spp: {} triangles (BVH {:.2} s), {} rays in {:.2} s = {:.3} Mrays/s on {} threads",
        s.spp,
        s.triangles,
        s.build_seconds,
        s.rays,
        s.seconds,
        s.rays_per_second / 1e6,
        rayon::current_num_threads()
    );
    assert_eq!(s.dropped_samples, 0);
    assert_eq!(s.triangles, forest.triangle_count());
    assert!(s.rays >= 160 * 120 * 8 && s.rays_per_second > 0.0);
    for (name, img) in [("sun", &r.sun), ("sky", &r.sky), ("indirect", &r.indirect)] {
        assert!(
            img.iter().all(|p| p.is_finite() && p.min_element() >= 0.0),
            "{name}"
        );
        let mean: f32 = img.iter().map(|p| p.y).sum::<f32>() / img.len() as f32;
        println!("  mean {name} (G): {mean:.4}");
        assert!(mean > 0.0, "{name} is black");
    }
}

/// Reference and `render` on scenes where the approximation is exact, pixel by pixel: a lone OBJ
/// leaf (no occluder, no neighbour: shadow map and SH irradiance are exact for it) under an oblique
/// sun and a uniform sky, seen from above (`ρ_r`) and from below against the sky (`ρ_t`, and the
/// sky background `L`); and the open ground under the uniform sky. Pixels whose 3 × 3
/// neighbourhood is not uniform in the render (leaf outlines: the reference antialiases, the
/// rasteriser samples pixel centres) are left out. Every other pixel must agree within 6 standard
/// errors of its mean (the noise pooled over the pixels of the same render value, from the two
/// seeds: a chance of ~1e-9 per pixel for a Gaussian error), and each region's mean within 5.
#[test]
fn reference_agrees_with_render_where_the_approximation_is_exact() {
    let dir = scratch_dir("vs-render");
    write_quad_obj(&dir, "leaf", 1.0, 3.0, "Leaves");
    let sky = uniform_sky(L_SKY);
    let leaf = species("leaf", "leaf.obj", RHO_R, RHO_T);
    let cases = [
        (
            "leaf from above",
            camera([0.3, 5.5, 1.5], [0.0, 3.0, 0.0], [0.0, 1.0, 0.0], 64, 48)
                + &sun(50.0, E_SUN)
                + &sky
                + &leaf,
        ),
        (
            "leaf from below, sky behind",
            camera([0.2, 0.5, 2.5], [0.0, 3.0, 0.0], [0.0, 1.0, 0.0], 64, 48)
                + &sun(50.0, E_SUN)
                + &sky
                + &leaf,
        ),
        ("ground", open_ground()),
    ];
    for (label, text) in cases {
        let scene = load(&text, &dir);
        let frame = common::render(&scene);
        let (r, _) = two_seeds(&scene, 32);
        let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
        for c in [Component::Sun, Component::Sky, Component::Indirect] {
            let raster = frame.get(c);
            let (ra, rb) = (r.a.get(c), r.b.get(c));
            // Interior pixels, grouped by their render value.
            let mut groups: Vec<(Vec3, Vec<usize>)> = Vec::new();
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    let v = raster[y * w + x];
                    let uniform = (0..9).all(|k| {
                        let (dx, dy) = (k % 3, k / 3);
                        (raster[(y + dy - 1) * w + x + dx - 1] - v)
                            .abs()
                            .max_element()
                            <= 1e-6 * v.max_element()
                    });
                    if !uniform {
                        continue;
                    }
                    match groups
                        .iter_mut()
                        .find(|g| (g.0 - v).abs().max_element() <= 1e-6 * v.max_element())
                    {
                        Some(g) => g.1.push(y * w + x),
                        None => groups.push((v, vec![y * w + x])),
                    }
                }
            }
            for (value, pixels) in groups.iter().filter(|g| g.1.len() >= 16) {
                r.check(&format!("{label}, render value {value}"), c, pixels, *value);
                let n = pixels.len() as f64;
                for k in 0..3 {
                    let d: Vec<f64> = pixels
                        .iter()
                        .map(|&i| ra[i][k] as f64 - rb[i][k] as f64)
                        .collect();
                    let md = d.iter().sum::<f64>() / n;
                    let sd = (d.iter().map(|x| (x - md).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
                    // One pixel's mean of the two seeds has standard error std(d)/2.
                    let tol = 6.0 * sd / 2.0 + ROUNDING * value[k] as f64 + 1e-12;
                    for &i in pixels {
                        let got = 0.5 * (ra[i][k] as f64 + rb[i][k] as f64);
                        assert!(
                            (got - value[k] as f64).abs() <= tol,
                            "{label} {c:?}[{k}] pixel ({}, {}): reference {got} vs render {} (tolerance {tol:.3e})",
                            i % w, i / w, value[k]
                        );
                    }
                }
            }
            let covered: usize = groups.iter().map(|g| g.1.len()).sum();
            println!(
                "{label} {c:?}: {} regions, {covered} of {} pixels compared",
                groups.len(),
                w * h
            );
            assert!(covered > w * h / 2, "{label}: most pixels are compared");
        }
    }
}

/// The default scene with its generated forest replaced by one oak at the origin.
fn one_oak() -> String {
    let text = sylva::scene::DEFAULT_SCENE;
    format!(
        "{}[[tree]]\nspecies = \"oak\"\nposition = [0.0, 0.0, 0.0]\n{}",
        &text[..text.find("[forest]").unwrap()],
        &text[text.find("[indirect]").unwrap()..]
    )
}

/// Distance is not a lighting change (docs/lighting.md "The reference path tracer"): a small
/// stand and the default forest seen at nadir from 2 km, 20 km and 200 km, each with the field of
/// view that keeps the same 12 m footprint, and by an orthographic camera with a 12 m view, give
/// the same mean
/// radiance per component within the Monte Carlo noise (5 standard errors of the difference of
/// the means, each measured from two seeds).
/// Before the path tracer worked relative to the scene, a ray leaving a surface started
/// `1e-5 × distance` off it (2 m at 200 km) and the camera's hit points carried the eye's
/// rounding.
#[test]
fn far_cameras_see_the_same_light_as_near_ones() {
    let text = sylva::scene::DEFAULT_SCENE;
    let oak = one_oak();
    // One oak of 3,000 leaves, and the default forest itself.
    for (body, leaves) in [(oak.as_str(), Some(3000)), (text, None)] {
        far_means(body, leaves);
    }
}

fn far_means(body: &str, oak_leaves: Option<u32>) {
    let all: Vec<usize> = (0..48 * 36).collect();
    let mut means = Vec::new();
    // d > 0: a perspective camera d m up; 0: an orthographic one 30 m up with a 12 m view.
    for d in [2e3, 2e4, 2e5, 0.0] {
        let vfov = 2.0 * (6.0f64 / d).atan().to_degrees();
        let mut o: Vec<String> = [
            "camera.width=48".to_string(),
            "camera.height=36".to_string(),
            format!("camera.eye=[0.0, {}, 0.0]", if d > 0.0 { d } else { 30.0 }),
            "camera.target=[0.0, 0.0, 0.0]".to_string(),
            "camera.up=[0.0, 0.0, -1.0]".to_string(),
        ]
        .to_vec();
        if let Some(n) = oak_leaves {
            o.push(format!("species.oak.leaves={n}"));
        }
        if d > 0.0 {
            o.push(format!("camera.vfov_deg={vfov}"));
        } else {
            o.push("camera.projection=orthographic".to_string());
            o.push("camera.view_size=12".to_string());
        }
        let scene = Scene::from_toml(body, "far.toml", Path::new("."), &o).expect("scene");
        let (r, _) = two_seeds(&scene, 16);
        means.push((
            d,
            [Component::Sun, Component::Sky, Component::Indirect].map(|c| r.noise(c, &all)),
        ));
    }
    let (d0, near) = &means[0];
    for (d, far) in &means[1..] {
        for (k, c) in ["sun", "sky", "indirect"].iter().enumerate() {
            for ch in 0..3 {
                let (a, b) = (near[k].mean[ch], far[k].mean[ch]);
                let se = (near[k].se[ch].powi(2) + far[k].se[ch].powi(2)).sqrt();
                println!("{c}[{ch}]: {d0} m {a:.5}, {d} m {b:.5} (se of the difference {se:.1e})");
                assert!(a > 0.0, "{c} is lit");
                assert!(
                    (a - b).abs() <= 5.0 * se + 1e-4 * a,
                    "{c}[{ch}]: {b} at {d} m vs {a} at {d0} m (5 se = {:.2e})",
                    5.0 * se
                );
            }
        }
    }
}

/// The sun's hot spot: seen along the sun's own direction every visible surface is lit, so no
/// shadow may show in either renderer. A stand under a zenith sun at nadir, through an
/// orthographic camera and a perspective one 20 km up (the same 12 m footprint): `render`'s sun
/// component (shadow map) and the reference's (exact shadow rays) agree, means within 1 % and
/// SSIM ≥ 0.98.
#[test]
fn the_hot_spot_shows_no_shadow_in_either_renderer() {
    let body = one_oak();
    for camera in [
        vec![
            "camera.eye=[0.0, 30.0, 0.0]".to_string(),
            "camera.projection=orthographic".to_string(),
            "camera.view_size=12".to_string(),
        ],
        vec![
            "camera.eye=[0.0, 20000.0, 0.0]".to_string(),
            format!(
                "camera.vfov_deg={}",
                2.0 * (6.0f64 / 2e4).atan().to_degrees()
            ),
        ],
    ] {
        let mut o: Vec<String> = [
            "camera.width=96",
            "camera.height=72",
            "camera.target=[0.0, 0.0, 0.0]",
            "camera.up=[0.0, 0.0, -1.0]",
            "sun.elevation_deg=90",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        o.extend(camera.iter().cloned());
        let scene = Scene::from_toml(&body, "hot-spot.toml", Path::new("."), &o).expect("scene");
        let frame = common::render(&scene);
        let raster = frame.get(Component::Sun);
        let (r, _) = two_seeds(&scene, 16);
        let traced: Vec<Vec3> =
            r.a.get(Component::Sun)
                .iter()
                .zip(r.b.get(Component::Sun))
                .map(|(a, b)| 0.5 * (*a + b))
                .collect();
        let (mr, mt) = (
            sylva::metrics::mean_luminance(&raster),
            sylva::metrics::mean_luminance(&traced),
        );
        let m = sylva::metrics::compare(&raster, &traced, 96, 72).expect("metrics");
        println!(
            "{}: render {mr:.5}, reference {mt:.5} ({:+.2} %), SSIM {:.4}",
            camera[1],
            100.0 * (mr / mt - 1.0),
            m.ssim
        );
        assert!(mt > 0.0);
        assert!(
            (mr / mt - 1.0).abs() <= 0.01,
            "{}: render's sun mean {mr} vs the reference's {mt}",
            camera[1]
        );
        assert!(m.ssim >= 0.98, "{}: SSIM {}", camera[1], m.ssim);
    }
}

/// A leaf-cloud species in the path tracer: one horizontal disc of 1 m² (RAMI's Z-up line
/// `radius x y z nx ny nz`) at the one-leaf scene's place, under an oblique sun, seen from above:
/// `ρ_r/π · E_sun · sin(elevation)` at the disc's centre pixels, nothing around it.
#[test]
fn a_leaf_cloud_disc_reflects_rho_r_over_pi_times_the_cosine() {
    let dir = scratch_dir("leaf-cloud");
    std::fs::write(
        dir.join("disc.txt"),
        format!("{} 0 0 3 0 0 1\n", 1.0 / std::f64::consts::PI.sqrt()),
    )
    .unwrap();
    let text = camera([0.0, 5.5, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, -1.0], 48, 48)
        + &sun(60.0, E_SUN)
        + &format!(
            "[[species]]\nname = \"disc\"\nleaf_cloud = \"disc.txt\"\nup = \"z\"\n\
             leaf_reflectance = [{}, {}, {}]\nleaf_transmittance = [{}, {}, {}]\n\n\
             [[tree]]\nspecies = \"disc\"\nposition = [0.0, 0.0, 0.0]\n",
            RHO_R.x, RHO_R.y, RHO_R.z, RHO_T.x, RHO_T.y, RHO_T.z
        );
    let scene = load(&text, &dir);
    let (r, forest) = two_seeds(&scene, 8);
    assert_eq!(forest.leaves.len(), 1);
    // The disc (radius 0.56 m) spans ≈ 26 pixels across: the central 12 × 12 are all disc.
    let cos = (60f32).to_radians().sin();
    r.check(
        "disc",
        Component::Sun,
        &centre(48, 48, 12),
        RHO_R / PI * E_SUN * cos,
    );
    assert!(r.all_zero(Component::Indirect));
    assert_eq!(r.a.get(Component::Sun)[0], Vec3::ZERO);
}

/// `--classes`: a leaf quad and a bark quad over a square ground, seen from above: pixels inside
/// the leaf are all leaf, inside the bark all bark, on the open ground all ground, beyond the
/// ground's square none (the sky); every pixel's fractions are counts of its camera rays.
#[test]
fn the_class_image_says_which_surface_the_camera_rays_first_hit() {
    let dir = scratch_dir("classes");
    // Two horizontal 1.5 m quads 1 m up, the leaf centred at x = −1.5, the bark at x = +1.5.
    let quad = |x: f64, first: usize| {
        let (a, b) = (x - 0.75, x + 0.75);
        format!(
            "v {a} 1 0.75\nv {b} 1 0.75\nv {b} 1 -0.75\nv {a} 1 -0.75\nf {} {} {}\nf {} {} {}\n",
            first,
            first + 1,
            first + 2,
            first,
            first + 2,
            first + 3
        )
    };
    let obj = format!(
        "mtllib two.mtl\nusemtl Leaves\n{}usemtl Bark\n{}",
        quad(-1.5, 1),
        quad(1.5, 5)
    );
    std::fs::write(dir.join("two.obj"), obj).unwrap();
    std::fs::write(
        dir.join("two.mtl"),
        "newmtl Leaves\nKd 0.5 0.5 0.5\nnewmtl Bark\nKd 0.3 0.3 0.3\n",
    )
    .unwrap();
    let (w, h) = (64u32, 48u32);
    let text = camera([0.0, 10.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0], w, h)
        + &sun(60.0, Vec3::ONE)
        + &species("two", "two.obj", Vec3::splat(0.4), Vec3::splat(0.4))
        + "[ground]\nsize = 6.0\nalbedo = [0.2, 0.2, 0.2]\n";
    let scene = load(&text, &dir);
    let forest = Forest::build(&scene).unwrap();
    let spp = 8;
    let img = ReferenceScene::new(&scene, &forest)
        .unwrap()
        .render(&opts(spp, 1))
        .unwrap();
    let at = |x: u32, y: u32| img.classes[(y * w + x) as usize];
    // Image right is +x, image up is −z; 9 m to the quads: a pixel is 0.155 m there.
    assert_eq!(at(22, 24), Vec3::X, "inside the leaf");
    assert_eq!(at(41, 24), Vec3::Y, "inside the bark");
    assert_eq!(
        at(32, 38),
        Vec3::Z,
        "the open ground, 2.5 m below the quads' row"
    );
    assert_eq!(at(0, 0), Vec3::ZERO, "beyond the ground's square: the sky");
    for c in &img.classes {
        let sum = c.x + c.y + c.z;
        assert!(sum <= 1.0 + 1e-6, "fractions add up to at most 1: {c}");
        for v in c.to_array() {
            let k = v * spp as f32;
            assert!((k - k.round()).abs() < 1e-4, "a count of camera rays: {c}");
        }
    }
    let leaf_share = img.classes.iter().map(|c| c.x as f64).sum::<f64>();
    let bark_share = img.classes.iter().map(|c| c.y as f64).sum::<f64>();
    // Both quads cover the same number of pixels, within their edges' two-pixel rims.
    assert!(
        (leaf_share - bark_share).abs() < 0.1 * leaf_share,
        "{leaf_share} against {bark_share}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The sky the leaves and the bark see through the canopy (the field's turbid visibility with the
/// measured correction, docs/lighting.md "The measured sky view") against the path tracer's, on
/// the default forest: the sky component's mean over the pixels of each class (each pixel
/// weighted by the fraction of its camera rays that first hit the class) within 5 % of the
/// reference's — the issue-19 goal per class — plus 5 standard errors of the reference's noise
/// (two seeds). Measured: 0.969 (leaves) and 0.973 (bark); the field alone gives 1.051 and 1.062
/// here, within this tolerance too (at 200 × 150 and 1024 spp, `tools/forest_bench.sh`, 1.07 and
/// 1.075): the per-leaf check of the correction itself is `tests/indirect.rs`
/// `each_leaf_sends_the_measured_sky_view_of_its_species`.
#[test]
fn the_sky_the_leaves_and_the_bark_see_is_the_path_tracers() {
    let (scene, _) = small_default_forest();
    let frame = common::render(&scene);
    let (r, _) = two_seeds(&scene, 32);
    let raster = frame.get(Component::Sky);
    let (ra, rb) = (r.a.get(Component::Sky), r.b.get(Component::Sky));
    for (class, pick) in [("leaves", 0usize), ("bark", 1)] {
        let weight = |i: usize| r.a.classes[i].to_array()[pick] as f64;
        let green = |v: &[Vec3], i: usize| v[i].y as f64 * weight(i);
        let n = raster.len();
        let total: f64 = (0..n).map(weight).sum();
        let approx: f64 = (0..n).map(|i| green(&raster, i)).sum::<f64>() / total;
        let (a, b): (Vec<f64>, Vec<f64>) = (0..n).map(|i| (green(&ra, i), green(&rb, i))).unzip();
        let reference = (a.iter().sum::<f64>() + b.iter().sum::<f64>()) / (2.0 * total);
        // The noise of the two seeds' mean: half the spread of their difference, summed.
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
        let md = d.iter().sum::<f64>() / n as f64;
        let var = d.iter().map(|x| (x - md).powi(2)).sum::<f64>() / (n - 1) as f64;
        let noise = (n as f64 * var).sqrt() / 2.0 / total;
        let ratio = approx / reference;
        println!("{class}: sky {approx:.5} against the path tracer's {reference:.5} ± {noise:.5} (ratio {ratio:.3}; {total:.0} pixels)");
        assert!(total > 100.0, "{class}: {total} pixels");
        assert!(
            (approx - reference).abs() <= 0.05 * reference + SIGMAS * noise,
            "{class}: the sky component is {ratio:.3} of the path tracer's"
        );
    }
}
