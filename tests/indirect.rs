//! The leaf-to-leaf exchange (issue 3): the GPU passes against the CPU oracle, closed forms, the
//! extremes of σ, energy, convergence of bounces, per-fragment against per-leaf. Every GPU test runs
//! with the Khronos validation layer and fails on any message.

use glam::{DVec3, Vec3};
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use sylva::forest::Forest;
use sylva::random::Draw;
mod common;

use common::{assert_silent, default_forest_with, validated_gpu as gpu, LIGHT_PASSES, VIEW_PASSES};
use sylva::gpu::Gpu;
use sylva::indirect::{
    oracle, ExchangeElements, KernelSettings, LeafOptics, PairCode, SENDER_EXITANCE_ERROR,
};
use sylva::renderer::{Component, FrameRequest, Renderer};
use sylva::scene::Scene;

/// A leaf of a test cloud: centre, unit normal, edge of its square.
struct TestLeaf {
    centre: DVec3,
    normal: DVec3,
    size: f64,
}

/// An OBJ whose every square (two triangles, material `Leaves`, vertices of its own) is one leaf.
/// [`CAMERA`], a sun at `elevation_deg`, `azimuth_deg` with `irradiance`, then `rest` (the scene
/// file's other tables).
fn sun_over(elevation_deg: f64, azimuth_deg: f64, irradiance: [f64; 3], rest: &str) -> String {
    let [r, g, b] = irradiance;
    format!(
        "{CAMERA}[sun]\nelevation_deg = {elevation_deg:?}\nazimuth_deg = {azimuth_deg:?}\nirradiance = [{r:?}, {g:?}, {b:?}]\n{rest}"
    )
}

/// A fresh scratch folder named after `name` and a validated GPU: every exchange test's start.
fn scratch_and_gpu(name: &str) -> (PathBuf, Gpu) {
    (temp_dir(name), gpu())
}

/// [`sun_over`] a grey sun of 3 W/m² at azimuth 0, over the species of [`write_species`].
fn grey_sun_over(dir: &Path, elevation_deg: f64, species: &[Vec<TestLeaf>]) -> String {
    sun_over(elevation_deg, 0.0, [3.0; 3], &write_species(dir, species))
}

fn leaf_obj(leaves: &[TestLeaf]) -> String {
    let mut s = String::from("mtllib leaves.mtl\nusemtl Leaves\n");
    for (k, l) in leaves.iter().enumerate() {
        let u = l.normal.any_orthonormal_vector();
        let v = l.normal.cross(u);
        let h = l.size * 0.5;
        for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let p = l.centre + u * (a * h) + v * (b * h);
            s += &format!("v {} {} {}\n", p.x, p.y, p.z);
        }
        let o = 4 * k + 1;
        s += &format!("f {} {} {}\nf {} {} {}\n", o, o + 1, o + 2, o, o + 2, o + 3);
    }
    s
}

/// A fresh folder under the system temp dir for one test.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-indirect-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Writes `leaves.obj` (+ mtl) into `dir` for each species, and a scene using them.
fn write_species(dir: &Path, species: &[Vec<TestLeaf>]) -> String {
    std::fs::write(dir.join("leaves.mtl"), "newmtl Leaves\nKd 0.2 0.5 0.1\n").unwrap();
    let mut toml = String::new();
    for (i, leaves) in species.iter().enumerate() {
        std::fs::write(dir.join(format!("s{i}.obj")), leaf_obj(leaves)).unwrap();
        let rho = [[0.10, 0.45, 0.08], [0.3, 0.2, 0.1]][i % 2];
        let tau = [[0.05, 0.40, 0.04], [0.25, 0.1, 0.3]][i % 2];
        toml += &format!(
            "[[species]]\nname = \"s{i}\"\nobj = \"s{i}.obj\"\nleaf_material = \"Leaves\"\nscale = 1.0\n\
             leaf_reflectance = {rho:?}\nleaf_transmittance = {tau:?}\nbark_albedo = [0.2, 0.2, 0.2]\n\
             [[tree]]\nspecies = \"s{i}\"\nposition = [0.0, 0.0, 0.0]\n"
        );
    }
    toml
}

const CAMERA: &str =
    "[camera]\neye = [0.0, 3.0, 12.0]\ntarget = [0.0, 1.5, 0.0]\nwidth = 48\nheight = 36\n";

fn scene(dir: &Path, body: &str, overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::from_toml(body, &dir.join("scene.toml").display().to_string(), dir, &o)
        .expect("valid test scene")
}

/// Renders one frame and reads the exchange back: (forest, B_direct, E_ind, indirect image).
struct Run {
    forest: Forest,
    b_direct: Vec<[Vec3; 2]>,
    e_ind: Option<Vec<[Vec3; 2]>>,
    indirect: Vec<Vec3>,
    settings: Option<KernelSettings>,
}

fn run(gpu: &Gpu, scene: &Scene) -> Run {
    let (forest, r, out) = common::first_frame(gpu, scene, Renderer::new, None);
    let imgs = out.components.expect("components");
    for c in [Component::Sun, Component::Sky, Component::Indirect] {
        assert!(
            imgs.get(c).iter().all(|p| p.is_finite()),
            "{c:?} image has a non-finite pixel"
        );
    }
    let (b_direct, e_ind) = match &r.exchange {
        Some(x) => x.read_back(gpu).expect("read back"),
        None => (Vec::new(), None),
    };
    let settings = r.exchange.as_ref().map(|x| x.settings.clone());
    Run {
        forest,
        b_direct,
        e_ind,
        indirect: imgs.get(Component::Indirect),
        settings,
    }
}

fn optics(forest: &Forest) -> Vec<oracle::LeafOptics> {
    forest
        .leaf_optics
        .iter()
        .map(|s| oracle::LeafOptics::two_sided(s.reflectance, s.transmittance))
        .collect()
}

/// The exchange's elements as the renderer uploads them, their optics and the ground term, for the
/// oracle (the scene must have a ground in the exchange).
fn exchange_of(
    forest: &Forest,
    sc: &Scene,
    settings: &KernelSettings,
) -> (
    Vec<sylva::forest::LeafElement>,
    Vec<LeafOptics>,
    oracle::GroundTerm,
) {
    let x = ExchangeElements::new(forest, settings);
    let (patches, first) = x.ground.clone().expect("the ground is in the exchange");
    let sky_sh9 = sc.sky.as_ref().map(|s| {
        sylva::sky::SkyRadiance::from_scene(s, sc.sun.as_ref())
            .expect("sky")
            .project_sh9()
    });
    let term = oracle::GroundTerm {
        patches,
        first: first as usize,
        material: sc.species.len() as u32,
        views: x.ground_views.clone(),
        beyond: sylva::indirect::open_ground_exitance(sc, sky_sh9.as_ref()).as_dvec3(),
    };
    (
        x.elements.into_owned(),
        LeafOptics::of_exchange(sc, forest, settings),
        term,
    )
}

/// Random leaves in a box of side `size` around (0, 1.5, 0), random orientations.
fn random_cloud(n: usize, seed: u64, size: f64) -> Vec<TestLeaf> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let c = DVec3::new(
                rng.uniform(-0.5..0.5),
                rng.uniform(-0.5..0.5),
                rng.uniform(-0.5..0.5),
            ) * size
                + DVec3::new(0.0, 1.5, 0.0);
            let n = DVec3::new(
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
            )
            .try_normalize()
            .unwrap_or(DVec3::Y);
            TestLeaf {
                centre: c,
                normal: n,
                size: rng.uniform(0.05..0.2),
            }
        })
        .collect()
}

/// Largest |gpu − cpu| relative to the largest |cpu| value over all leaves, faces and channels.
/// The GPU's error against the oracle (which evaluates every weight exactly, in f64): 1e-4, and
/// with cached pair weights each weight within PairCode::RELATIVE_ERROR, so each face's sum and
/// its energy bound within twice that per bounce, and each sender's exitance within
/// SENDER_EXITANCE_ERROR of its largest channel (at most the scale `max_relative_error` divides
/// by) per bounce.
fn oracle_tolerance(cache: bool, bounces: u32) -> f64 {
    if cache {
        1e-4 + bounces as f64 * (2.0 * PairCode::RELATIVE_ERROR + SENDER_EXITANCE_ERROR)
    } else {
        1e-4
    }
}

fn max_relative_error(gpu: &[[Vec3; 2]], cpu: &[[Vec3; 2]]) -> f64 {
    let scale = cpu
        .iter()
        .flat_map(|f| f.iter())
        .map(|v| v.max_element() as f64)
        .fold(0.0, f64::max);
    assert!(
        scale > 0.0,
        "the oracle's indirect light is zero everywhere: the test would prove nothing"
    );
    let worst = gpu
        .iter()
        .zip(cpu)
        .flat_map(|(g, c)| (0..2).map(move |f| (g[f] - c[f]).abs().max_element() as f64))
        .fold(0.0, f64::max);
    worst / scale
}

#[test]
fn gpu_exchange_matches_the_cpu_oracle() {
    let dir = temp_dir("oracle");
    let species = vec![random_cloud(300, 1, 3.0), random_cloud(200, 2, 2.0)];
    let body = sun_over(
        55.0,
        30.0,
        [3.0, 2.9, 2.7],
        &format!(
            "[sky]\nmodel = \"uniform\"\nradiance = [0.3, 0.4, 0.6]\n{}",
            write_species(&dir, &species)
        ),
    );
    let gpu = gpu();
    // near = all: the grid, every pair (the oracle mode); a number: the far field's octree, walked
    // per group of receivers (the default) or per receiver ("single").
    // Grouped receivers evaluate their pair weights on every bounce or cache them. σ = "auto"
    // measures σ and the closure (docs/lighting.md "Fix 2: the energy bound"), which scales
    // every face's gather.
    for (sigma, bounces, kernel, near, receivers, cache) in [
        ("0.05", 1, "gaussian", "all", "grouped", false),
        ("0.3", 2, "gaussian", "all", "grouped", false),
        ("0.3", 2, "gaussian", "0.25", "grouped", false),
        ("0.3", 2, "gaussian", "0.25", "grouped", true),
        ("1.0", 3, "laplacian", "all", "grouped", false),
        ("1.0", 3, "laplacian", "0", "grouped", false),
        ("1.0", 3, "laplacian", "0", "grouped", true),
        ("1.0", 2, "laplacian", "0", "single", false),
        ("5.0", 1, "gaussian", "all", "grouped", false),
        ("20.0", 2, "laplacian", "all", "grouped", false),
        ("auto", 2, "laplacian", "all", "grouped", false),
        ("auto", 2, "laplacian", "0.25", "grouped", true),
    ] {
        let sc = scene(
            &dir,
            &body,
            &[
                &format!("indirect.sigma={sigma}"),
                &format!("indirect.bounces={bounces}"),
                &format!("indirect.kernel={kernel}"),
                &format!("indirect.near={near}"),
                &format!("indirect.receivers={receivers}"),
                &format!("indirect.cache={cache}"),
            ],
        );
        let r = run(&gpu, &sc);
        let settings = r.settings.expect("the scene has an exchange");
        if sigma == "auto" {
            for k in settings.species.iter().flatten() {
                assert_ne!(
                    k.closure,
                    sylva::fit::PowerFit::IDENTITY,
                    "a measured closure"
                );
            }
        }
        let cpu = oracle::leaf_indirect(
            &r.forest.leaves,
            &optics(&r.forest),
            &settings,
            &r.b_direct,
            None,
        );
        let err = max_relative_error(r.e_ind.as_deref().expect("per-leaf E_ind"), &cpu);
        assert!(
            err < oracle_tolerance(cache, bounces),
            "σ = {sigma}, {bounces} bounce(s), {kernel}, near {near}, {receivers}, cache {cache}: GPU vs oracle relative error {err:e}"
        );
    }
    assert_silent(gpu);
}

/// The scene body of two horizontal square leaves of side `size` facing up, A at y = 2 and B
/// `d` below it, under a zenith sun of irradiance 2 (written into `dir`).
fn facing_leaves(dir: &Path, size: f64, d: f64) -> String {
    let leaves = vec![
        TestLeaf {
            centre: DVec3::new(0.0, 2.0, 0.0),
            normal: DVec3::Y,
            size,
        },
        TestLeaf {
            centre: DVec3::new(0.0, 2.0 - d, 0.0),
            normal: DVec3::Y,
            size,
        },
    ];
    sun_over(90.0, 0.0, [2.0, 2.0, 2.0], &write_species(dir, &[leaves]))
}

/// Per-leaf fluxes (`sylva render --leaf-flux`): two facing leaves under a zenith sun, A on top,
/// B below it in its shadow. A's front takes the sun, `E = E_sun`, B's front the light A
/// transmits (the exchange's `E_ind`, read back on its own); each absorbs
/// `A (1 − ρ_r − ρ_t)(E_front + E_back)` — the sun A takes minus what it reflects and transmits.
#[test]
fn leaf_fluxes_are_each_leafs_light_and_what_it_absorbs() {
    let dir = temp_dir("fluxes");
    let size = 0.2;
    let body = facing_leaves(&dir, size, 0.3);
    let sc = scene(&dir, &body, &["indirect.sigma=0.5", "indirect.bounces=1"]);
    let gpu = gpu();
    let e_ind = run(&gpu, &sc).e_ind.expect("per-leaf E_ind");
    let req = FrameRequest {
        ldr: None,
        float_components: false,
        keep_ldr_on_gpu: false,
    };
    let fluxes = sylva::renderer::render_once_with_leaf_fluxes(&gpu, &sc, req)
        .expect("render")
        .leaf_fluxes
        .expect("per-leaf fluxes");
    assert_eq!(fluxes.len(), 2);
    let (rho, tau) = (
        sc.species[0].leaf_reflectance,
        sc.species[0].leaf_transmittance,
    );
    let area = (size * size) as f32;
    let e_sun = Vec3::splat(2.0);
    for (k, f) in fluxes.iter().enumerate() {
        let direct = if k == 0 {
            [e_sun, Vec3::ZERO]
        } else {
            [Vec3::ZERO; 2]
        };
        let want = [direct[0] + e_ind[k][0], direct[1] + e_ind[k][1]];
        for (face, (got, want)) in f.irradiance.iter().zip(&want).enumerate() {
            let err = (*got - *want).abs().max_element();
            assert!(
                err <= 1e-5 * e_sun.x,
                "leaf {k} face {face}: E {got} vs {want}"
            );
        }
        let absorbed = (Vec3::ONE - rho - tau) * (want[0] + want[1]) * area;
        assert!(
            (f.absorbed - absorbed).abs().max_element() <= 1e-5 * absorbed.max_element(),
            "leaf {k}: absorbed {} vs {absorbed}",
            f.absorbed
        );
        assert!((f.leaf.area - area).abs() < 1e-6 && f.leaf.normal.abs_diff_eq(Vec3::Y, 1e-6));
    }
    // B is lit only through A.
    assert!(e_ind[1][0].min_element() > 0.0 && fluxes[1].absorbed.min_element() > 0.0);
    assert_silent(gpu);
}

#[test]
fn two_facing_leaves_exchange_through_the_disk_form_factor() {
    // Leaf A at y = 2 lit by a zenith sun; leaf B below it, in its shadow, facing up. B's front
    // receives A's transmitted light: E = π (ρ_t E_sun / π) F with F = k(d) A / (π d² + A).
    let dir = temp_dir("facing");
    let size = 0.2;
    let area = size * size;
    let gpu = gpu();
    for d in [0.05, 0.3, 1.0] {
        let body = facing_leaves(&dir, size, d);
        let sigma = 0.5;
        // Pair weights evaluated on every bounce, and cached as 16-bit codes (within half a
        // step of the code, PairCode::RELATIVE_ERROR) with the sender's exitance as half floats
        // of its largest channel (A's sunlit front: ρ E/π; it sends τ E/π from its back).
        for cache in [false, true] {
            let sc = scene(
                &dir,
                &body,
                &[
                    "indirect.kernel=gaussian",
                    &format!("indirect.sigma={sigma}"),
                    "indirect.cutoff=10",
                    "indirect.bounces=1",
                    &format!("indirect.cache={cache}"),
                ],
            );
            let r = run(&gpu, &sc);
            let e = r.e_ind.expect("per-leaf E_ind");
            let tau = sc.species[0].leaf_transmittance;
            let rho = sc.species[0].leaf_reflectance;
            let half = SENDER_EXITANCE_ERROR * rho.max(tau).max_element() as f64
                / tau.min_element() as f64;
            let bound = if cache {
                1e-4 + PairCode::RELATIVE_ERROR + half
            } else {
                1e-4
            };
            let k = (-(d * d) / (2.0 * sigma * sigma)).exp();
            let f = k * area / (std::f64::consts::PI * d * d + area);
            let expected = tau.as_dvec3() * 2.0 * f;
            // Leaf 1 (B) gathers on its front (its normal points at A).
            let got = e[1][0].as_dvec3();
            let rel = ((got - expected).abs() / expected).max_element();
            assert!(
                rel < bound,
                "d = {d}, cache {cache}: E_ind {got} vs disk form factor {expected} (rel {rel:e})"
            );
            if cache {
                // The shader's code is PairCode's: the weight it added is the coded closed form.
                let coded = tau.as_dvec3() * 2.0 * PairCode::quantise(f);
                let rel = ((got - coded).abs() / coded).max_element();
                assert!(
                    rel < 1e-5 + half,
                    "d = {d}: E_ind {got} vs the coded weight's {coded}"
                );
            }
            assert_eq!(e[1][1], Vec3::ZERO, "nothing reaches B's back face");
            // B is shadowed and there is no sky: A receives nothing.
            assert_eq!(
                e[0],
                [Vec3::ZERO; 2],
                "B sends nothing (it is in A's shadow)"
            );
        }
    }
    assert_silent(gpu);
}

#[test]
fn no_kernel_zero_sigma_and_a_lone_leaf_give_exactly_zero_indirect() {
    let (dir, gpu) = scratch_and_gpu("zero");
    let sun = "[sun]\nelevation_deg = 50.0\nazimuth_deg = 10.0\nirradiance = [3.0, 3.0, 3.0]\n[sky]\nmodel = \"uniform\"\nradiance = [0.5, 0.5, 0.5]\n";
    let body = format!(
        "{CAMERA}{sun}{}",
        write_species(&dir, &[random_cloud(200, 5, 2.0)])
    );
    for set in [
        "indirect.kernel=none",
        "indirect.sigma=0",
        "indirect.sigma=1e-6",
        "indirect.bounces=0",
    ] {
        let r = run(&gpu, &scene(&dir, &body, &[set]));
        assert!(
            r.indirect.iter().all(|p| *p == Vec3::ZERO),
            "{set}: indirect image not exactly zero"
        );
        if let Some(e) = &r.e_ind {
            assert!(
                e.iter().all(|f| f[0] == Vec3::ZERO && f[1] == Vec3::ZERO),
                "{set}: E_ind not zero"
            );
        }
    }
    let lone_dir = temp_dir("lone");
    let lone = vec![TestLeaf {
        centre: DVec3::new(0.0, 1.5, 0.0),
        normal: DVec3::Z,
        size: 1.0,
    }];
    let body = format!("{CAMERA}{sun}{}", write_species(&lone_dir, &[lone]));
    let r = run(&gpu, &scene(&lone_dir, &body, &[]));
    assert!(
        r.indirect.iter().all(|p| *p == Vec3::ZERO),
        "a lone leaf receives no indirect light"
    );
    assert_silent(gpu);
}

#[test]
fn huge_sigma_is_the_bounded_all_pairs_sum() {
    let (dir, gpu) = scratch_and_gpu("huge");
    let leaves = random_cloud(400, 7, 1.5);
    let body = sun_over(
        60.0,
        100.0,
        [3.0, 3.0, 3.0],
        &write_species(&dir, &[leaves]),
    );
    let sc = scene(&dir, &body, &["indirect.sigma=1e6", "indirect.cache=false"]);
    let r = run(&gpu, &sc);
    let settings = r.settings.expect("exchange");
    let e = r.e_ind.expect("E_ind");
    // k = 1 within float precision: the oracle with σ = 1e6 is the all-pairs sum without a kernel.
    let cpu = oracle::leaf_indirect(
        &r.forest.leaves,
        &optics(&r.forest),
        &settings,
        &r.b_direct,
        None,
    );
    let err = max_relative_error(&e, &cpu);
    assert!(err < 1e-4, "σ = 1e6 vs all pairs: {err:e}");
    // The energy bound: no face receives more than π·max B (Σ F ≤ 1).
    let b_max = r
        .b_direct
        .iter()
        .flat_map(|f| f.iter())
        .map(|v| v.max_element())
        .fold(0.0, f32::max);
    let sums = oracle::form_factor_sums(&r.forest.leaves, &settings);
    assert!(
        sums.iter().any(|s| s[0] > 1.0 || s[1] > 1.0),
        "the bound is exercised: some Σ F exceeds 1 at σ = 1e6"
    );
    for (l, f) in e.iter().enumerate() {
        for face in f {
            assert!(
                face.max_element() <= std::f32::consts::PI * b_max * (1.0 + 1e-5),
                "leaf {l} receives {face} > π·max B"
            );
        }
    }
    assert_silent(gpu);
}

#[test]
fn coincident_leaves_stay_finite() {
    // Two trees of one species at the same place: every leaf has a coincident twin (d = 0).
    let (dir, gpu) = scratch_and_gpu("coincident");
    let mut body = grey_sun_over(&dir, 45.0, &[random_cloud(100, 9, 1.0)]);
    body += "[[tree]]\nspecies = \"s0\"\nposition = [0.0, 0.0, 0.0]\n";
    let r = run(&gpu, &scene(&dir, &body, &["indirect.sigma=0.5"]));
    let e = r.e_ind.expect("E_ind");
    assert!(e.iter().all(|f| f[0].is_finite() && f[1].is_finite()));
    assert_silent(gpu);
}

#[test]
fn bounces_converge_geometrically() {
    let (dir, gpu) = scratch_and_gpu("bounces");
    let body = grey_sun_over(&dir, 70.0, &[random_cloud(400, 11, 1.2)]);
    let totals: Vec<f64> = (1..=5)
        .map(|b| {
            let r = run(
                &gpu,
                &scene(
                    &dir,
                    &body,
                    &["indirect.sigma=2", &format!("indirect.bounces={b}")],
                ),
            );
            r.e_ind
                .expect("E_ind")
                .iter()
                .flat_map(|f| f.iter())
                .map(|v| v.element_sum() as f64)
                .sum()
        })
        .collect();
    let inc: Vec<f64> = totals.windows(2).map(|w| w[1] - w[0]).collect();
    // Each bounce re-emits at most max(ρ_r + ρ_t) = 0.85 of what it received (species 0, green),
    // and the bound keeps Σ F ≤ 1: the increments shrink at least by that ratio.
    for w in inc.windows(2) {
        assert!(w[0] > 0.0, "every bounce adds light: {totals:?}");
        let ratio = w[1] / w[0];
        assert!(
            ratio > 0.0 && ratio < 0.85,
            "increment ratio {ratio} (totals {totals:?})"
        );
    }
    assert_silent(gpu);
}

#[test]
fn per_fragment_baseline_matches_per_leaf() {
    let (dir, gpu) = scratch_and_gpu("perfragment");
    let body = sun_over(
        40.0,
        135.0,
        [3.0, 2.9, 2.7],
        &format!(
            "[sky]\nmodel = \"uniform\"\nradiance = [0.3, 0.4, 0.6]\n{}",
            write_species(
                &dir,
                &[random_cloud(600, 13, 3.0), random_cloud(300, 14, 2.0)]
            )
        ),
    );
    // (per leaf, the exact sum: the far field's aggregates are what the thesis's lists lack)
    let a = run(
        &gpu,
        &scene(
            &dir,
            &body,
            &[
                "indirect.sigma=0.4",
                "indirect.near=all",
                "indirect.bounces=1",
            ],
        ),
    )
    .indirect;
    let b = run(
        &gpu,
        &scene(
            &dir,
            &body,
            &["indirect.sigma=0.4", "indirect.mode=per-fragment"],
        ),
    )
    .indirect;
    let peak = a.iter().map(|p| p.max_element()).fold(0.0, f32::max);
    assert!(peak > 0.0, "the indirect image is not black");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let d = (*x - *y).abs().max_element();
        assert!(
            d <= 1e-3 * x.max_element().max(1e-3 * peak),
            "pixel {i}: per-leaf {x} vs per-fragment {y}"
        );
    }
    assert_silent(gpu);
}

#[test]
fn default_forest_shows_indirect_light_on_its_leaves() {
    let gpu = gpu();
    let sc = Scene::default_forest(&[
        "camera.width=80".into(),
        "camera.height=60".into(),
        "indirect.sigma=0.25".into(),
    ])
    .expect("default scene");
    let r = run(&gpu, &sc);
    let lit = r.indirect.iter().filter(|p| p.max_element() > 0.0).count();
    // Leaves cover a good part of the default view; most of their pixels receive some light.
    assert!(lit > 80 * 60 / 20, "only {lit} pixels show indirect light");
    assert!(r
        .e_ind
        .expect("E_ind")
        .iter()
        .any(|f| f[0].max_element() > 0.0 && f[1].max_element() > 0.0));
    assert_silent(gpu);
}

/// The brightest channel of `want` and the largest per-channel difference of `got` from it.
fn peak_and_worst(got: &[Vec3], want: &[Vec3]) -> (f32, f32) {
    let peak = want.iter().map(|p| p.max_element()).fold(0.0, f32::max);
    let worst = got
        .iter()
        .zip(want)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max);
    (peak, worst)
}

#[test]
fn camera_moves_reuse_the_light_and_light_changes_rerun_it() {
    let (dir, gpu) = scratch_and_gpu("cache");
    let body = sun_over(40.0, 135.0, [3.0, 2.9, 2.7], &format!("[sky]\nmodel = \"preetham\"\nturbidity = 3.0\n[ground]\nsize = 20.0\nalbedo = [0.2, 0.2, 0.2]\n{}",
        write_species(&dir, &[random_cloud(400, 21, 2.5)])
    ));
    let req = FrameRequest::float_components();
    let first = scene(&dir, &body, &["indirect.sigma=0.5"]);
    let moved = scene(
        &dir,
        &body,
        &["indirect.sigma=0.5", "camera.eye=[4.0, 2.0, 9.0]"],
    );
    let relit = scene(
        &dir,
        &body,
        &[
            "indirect.sigma=0.5",
            "camera.eye=[4.0, 2.0, 9.0]",
            "sun.elevation_deg=65",
            "sun.azimuth_deg=200",
        ],
    );
    let forest = Forest::build(&first).unwrap();
    let fresh = |sc: &Scene| {
        let mut r = Renderer::new(&gpu, sc, &forest).unwrap();
        r.render(&gpu, req).unwrap().components.unwrap()
    };
    let mut r = Renderer::new(&gpu, &first, &forest).unwrap();
    let f1 = r.render(&gpu, req).unwrap();
    assert_eq!(
        f1.passes,
        [&LIGHT_PASSES[..], &VIEW_PASSES, &["readback"]].concat()
    );
    r.set_view(&moved, &forest).unwrap();
    let f2 = r.render(&gpu, req).unwrap();
    assert_eq!(
        f2.passes,
        ["forward", "sky", "resolve", "readback"],
        "a camera move re-uses the light"
    );
    r.set_light(&gpu, &relit, &forest).unwrap();
    let f3 = r.render(&gpu, req).unwrap();
    assert_eq!(
        f3.passes, f1.passes,
        "a light change re-runs the light-dependent passes"
    );
    for (frame, sc) in [(f2, &moved), (f3, &relit)] {
        let got = frame.components.unwrap();
        let want = fresh(sc);
        for c in [Component::Sun, Component::Sky, Component::Indirect] {
            let (peak, worst) = peak_and_worst(&got.get(c), &want.get(c));
            assert!(peak > 0.0, "{c:?} is not black");
            assert!(
                worst <= 1e-4 * peak,
                "{c:?}: cached frame differs from a fresh render by {worst} (peak {peak})"
            );
        }
    }
    drop(r);
    assert_silent(gpu);
}

/// The ground's patches gather the canopy through the far field as through the exact sum when
/// the senders' exitance goes with their view of the ground (a crown's lit outer shell sees the
/// ground, its shaded inside sees it through more foliage; here each leaf's exitance is the
/// fourth power of its mean view): an aggregate stands for its senders' views weighted by their
/// exitance (`ExchangeTree::far_fits`). Weighted by area instead, the far field gave this ground
/// 0.967 of the exact sum's light; by exitance 1.006. CPU only: the oracle's two gathers.
#[test]
fn the_grounds_far_field_sees_its_senders_as_bright_as_they_are() {
    let dir = temp_dir("far-ground");
    let mut leaves = random_cloud(3000, 77, 3.0);
    for l in &mut leaves {
        l.centre.y += 2.0; // a 3 m box of leaves from 2 m to 5 m above the ground
    }
    let body = sun_over(
        60.0,
        0.0,
        [3.0, 3.0, 3.0],
        &format!(
            "[ground]\nsize = 12.0\nalbedo = [0.3, 0.3, 0.3]\npatch_size = 0.5\n{}",
            write_species(&dir, &[leaves])
        ),
    );
    let sc = scene(&dir, &body, &["indirect.sigma=0.3", "indirect.bounces=1"]);
    let forest = Forest::build(&sc).unwrap();
    let settings = KernelSettings::resolve(&sc, &forest).expect("an exchange");
    assert!(
        settings.ground && settings.aggregates(),
        "ground patches and aggregates"
    );
    let (elements, _, term) = exchange_of(&forest, &sc, &settings);
    let is_ground = |e: &sylva::forest::LeafElement| e.species == term.material;
    // Each leaf as bright as its mean view of the ground.
    let b: Vec<[Vec3; 2]> = elements
        .iter()
        .zip(&term.views)
        .map(|(e, v)| {
            let t = (0..16).map(|k| v.transmittance(k)).sum::<f64>() / 16.0;
            [Vec3::splat(if is_ground(e) { 0.0 } else { t.powi(4) as f32 }); 2]
        })
        .collect();
    let tree = oracle::exchange_tree(&elements, &settings, Some(&term));
    let far = oracle::gather(&elements, &settings, &b, Some(&term), tree.as_ref());
    let exact = oracle::gather(&elements, &settings, &b, Some(&term), None);
    let on_the_ground = |e: &[[Vec3; 2]]| -> f64 {
        elements
            .iter()
            .zip(e)
            .filter(|(x, _)| is_ground(x))
            .map(|(_, e)| e[0].x as f64)
            .sum()
    };
    let ratio = on_the_ground(&far) / on_the_ground(&exact);
    println!("the ground's gather, far field / exact sum: {ratio:.4}");
    assert!(
        (ratio - 1.0).abs() < 0.02,
        "the far field gives the ground {ratio:.4} of the exact sum's light"
    );
}

#[test]
fn ground_patches_join_the_exchange_and_match_the_oracle() {
    // A low cloud over a ground of albedo 0.3: the ground's patches gather the leaves' light and
    // send theirs to the leaves' undersides; all of it against the all-pairs oracle.
    let dir = temp_dir("ground");
    let mut leaves = random_cloud(300, 31, 2.0);
    for l in &mut leaves {
        l.centre.y -= 0.4; // leaf centres 0.1 m to 2.1 m above the ground
    }
    let body = sun_over(50.0, 30.0, [3.0, 3.0, 3.0], &format!("[sky]\nmodel = \"uniform\"\nradiance = [0.3, 0.4, 0.6]\n[ground]\nsize = 6.0\nalbedo = [0.3, 0.3, 0.3]\npatch_size = 0.25\n{}",
        write_species(&dir, &[leaves])
    ));
    let gpu = gpu();
    // A square ground, and one that reaches the horizon: grazing directions of the ground-plane
    // term leave the 6 m square and meet the open ground beyond it.
    for (extent, cache) in [("infinite", false), ("square", false), ("infinite", true)] {
        let sc = scene(
            &dir,
            &body,
            &[
                "indirect.sigma=0.6",
                "indirect.bounces=2",
                &format!("ground.extent={extent}"),
                &format!("indirect.cache={cache}"),
            ],
        );
        let r = run(&gpu, &sc);
        let settings = r.settings.expect("exchange");
        let (elements, optics, term) = exchange_of(&r.forest, &sc, &settings);
        assert_eq!(term.beyond == DVec3::ZERO, extent == "square");
        let gpu_e = r.e_ind.expect("E_ind");
        let cpu = oracle::leaf_indirect(&elements, &optics, &settings, &r.b_direct, Some(&term));
        let err = max_relative_error(&gpu_e, &cpu);
        assert!(
            err < oracle_tolerance(cache, 2),
            "{extent} ground, cache {cache}: GPU vs oracle with ground patches: {err:e}"
        );
    }
    let sc = scene(
        &dir,
        &body,
        &[
            "indirect.sigma=0.6",
            "indirect.bounces=2",
            "indirect.cache=false",
        ],
    );
    let r = run(&gpu, &sc);
    let settings = r.settings.expect("exchange");
    assert!(settings.ground, "the ground takes part");
    let n_leaves = r.forest.leaves.len();
    let (elements, optics, term) = exchange_of(&r.forest, &sc, &settings);
    let gpu_e = r.e_ind.expect("E_ind");
    assert_eq!(gpu_e.len(), elements.len());
    let cpu = oracle::leaf_indirect(&elements, &optics, &settings, &r.b_direct, Some(&term));
    let err = max_relative_error(&gpu_e, &cpu);
    assert!(err < 1e-4, "GPU vs oracle with ground patches: {err:e}");
    // The ground receives from the leaves (front face) and nothing on its back face; leaves'
    // faces that look down receive the ground plane's light.
    assert!(gpu_e[n_leaves..].iter().any(|e| e[0].max_element() > 0.0));
    assert!(gpu_e[n_leaves..].iter().all(|e| e[1] == Vec3::ZERO));
    // And the ground's pixels show it: the indirect image has lit pixels outside the leaves.
    assert!(r.indirect.iter().filter(|p| p.max_element() > 0.0).count() > 0);
    assert_silent(gpu);
}

#[test]
fn neighbour_view_counts_what_the_exchange_gathers() {
    // The false-colour view's counts (`--component neighbours`) are the leaves within each leaf's
    // radius: the same as the thesis's explicit lists built on the CPU.
    let dir = temp_dir("neighbours");
    let body = grey_sun_over(
        &dir,
        45.0,
        &[random_cloud(500, 41, 2.0), random_cloud(300, 42, 1.5)],
    );
    let gpu = gpu();
    // (the exact sum: with the far field an aggregate counts as one term)
    let sc = scene(&dir, &body, &["indirect.sigma=0.3", "indirect.near=all"]);
    let forest = Forest::build(&sc).unwrap();
    let mut r = Renderer::new(&gpu, &sc, &forest).unwrap();
    let out = r
        .render(&gpu, FrameRequest::ldr(Component::Neighbours))
        .unwrap();
    let x = r.exchange.as_ref().expect("exchange");
    let counts = x
        .read_neighbour_counts(&gpu)
        .unwrap()
        .expect("per-leaf counts");
    let radius = x.settings.species[0].unwrap().radius;
    let grid = sylva::indirect::NeighbourGrid::build(&forest.leaves, radius);
    let lists = sylva::indirect::NeighbourLists::build(&forest.leaves, &grid, |_| radius, u64::MAX)
        .unwrap();
    let mut off = 0;
    for (l, c) in counts.iter().enumerate() {
        let cpu = lists.offsets[l + 1] - lists.offsets[l];
        // f32 against f64 distances: a pair lying exactly on the radius may fall either way.
        assert!(
            c.abs_diff(cpu) <= 1,
            "leaf {l}: GPU counts {c}, CPU lists {cpu}"
        );
        off += (*c != cpu) as usize;
    }
    assert!(
        off * 1000 <= counts.len(),
        "{off} of {} counts differ",
        counts.len()
    );
    assert!(counts.iter().any(|&c| c > 0));
    // The view is colour: some leaf pixels are lit, the rest black.
    let ldr = out.ldr.expect("PNG pixels");
    assert!(ldr
        .chunks_exact(4)
        .any(|p| p[0] > 0 || p[1] > 0 || p[2] > 0));
    drop(r);
    assert_silent(gpu);
}

#[test]
fn gpu_far_field_matches_its_oracle_with_ground_patches() {
    // The octree walk on the GPU (pairs near, aggregates far, node aggregates summed per bounce)
    // against the same walk on the CPU, leaves and ground patches mixed; near radius covering the
    // cutoff: pair by pair through the octree, equal to the all-pairs oracle.
    let dir = temp_dir("far-field");
    let mut leaves = random_cloud(1500, 51, 3.0);
    leaves.extend(random_cloud(800, 52, 2.0));
    let body = sun_over(50.0, 30.0, [3.0, 3.0, 3.0], &format!("[sky]\nmodel = \"uniform\"\nradiance = [0.3, 0.4, 0.6]\n[ground]\nsize = 6.0\nalbedo = [0.3, 0.3, 0.3]\npatch_size = 0.5\n{}",
        write_species(&dir, &[leaves])
    ));
    let gpu = gpu();
    // Receivers one by one (their own walks, aggregates of ≥ 16 senders as in earlier versions)
    // and in groups (one list per group, indirect::groups; the default ≥ 4), each against the
    // exact sum within its stated bound (tests/far_field.rs: per element 2 %, and 35 % below
    // σ = 0.5 m, 12 % below 1 m, 7 % above for the defaults).
    // Grouped receivers with their pair weights evaluated on every bounce, and cached
    // (`oracle_tolerance`).
    for (sigma, near, opening, bounces, receivers, cache) in [
        (0.4, "0", 1.0, 2, "single", false),
        (1.0, "0.25", 0.7, 1, "single", false),
        (5.0, "0", 0.5, 2, "single", false),
        (1.0, "3", 0.7, 2, "single", false),
        (0.4, "0", 1.4, 2, "grouped", false),
        (1.0, "0.25", 1.4, 1, "grouped", false),
        (5.0, "0", 0.5, 2, "grouped", false),
        (1.0, "3", 0.7, 2, "grouped", false),
        (0.4, "0", 1.4, 2, "grouped", true),
        (1.0, "0.25", 1.4, 1, "grouped", true),
        (1.0, "3", 0.7, 2, "grouped", true),
    ] {
        let (min_aggregate, bound) = match (receivers, sigma) {
            ("single", _) => (16, 0.02),
            (_, s) if s < 0.5 => (4, 0.35),
            (_, s) if s < 1.0 => (4, 0.12),
            _ => (4, 0.07),
        };
        let sc = scene(
            &dir,
            &body,
            &[
                &format!("indirect.sigma={sigma}"),
                &format!("indirect.near={near}"),
                &format!("indirect.opening={opening}"),
                &format!("indirect.bounces={bounces}"),
                &format!("indirect.receivers={receivers}"),
                &format!("indirect.min_aggregate={min_aggregate}"),
                &format!("indirect.cache={cache}"),
            ],
        );
        let r = run(&gpu, &sc);
        let tolerance = oracle_tolerance(cache, bounces);
        let settings = r.settings.expect("exchange");
        assert!(settings.ground && settings.far_field.is_some());
        let (elements, optics, term) = exchange_of(&r.forest, &sc, &settings);
        let gpu_e = r.e_ind.expect("E_ind");
        let cpu = oracle::leaf_indirect(&elements, &optics, &settings, &r.b_direct, Some(&term));
        let err = max_relative_error(&gpu_e, &cpu);
        assert!(
            err < tolerance,
            "σ = {sigma}, near {near}, {receivers}, cache {cache}: GPU vs its oracle {err:e}"
        );
        let mut exact_settings = settings.clone();
        exact_settings.far_field = None;
        let exact = oracle::leaf_indirect(
            &elements,
            &optics,
            &exact_settings,
            &r.b_direct,
            Some(&term),
        );
        let vs_exact = max_relative_error(&gpu_e, &exact);
        if settings.aggregates() {
            // The aggregates were used (the walk differs from the exact sum), within their bound.
            assert!(
                vs_exact > 1e-5 && vs_exact < bound,
                "σ = {sigma}, {receivers}: vs exact {vs_exact:e}"
            );
        } else {
            assert!(vs_exact < tolerance, "near ≥ cutoff: vs exact {vs_exact:e}");
        }
    }
    assert_silent(gpu);
}

/// Two small procedural trees (oak and pine) with bark on a small ground, two bounces at σ = 0.5 m:
/// every class of element in the exchange.
const TWO_TREES: [&str; 8] = [
    "forest.count=2",
    "forest.area=[8,8]",
    "species.oak.leaves=1200",
    "species.pine.leaves=900",
    "ground.size=16",
    "ground.patch_size=0.5",
    "indirect.sigma=0.5",
    "indirect.bounces=2",
];

#[test]
fn cached_pair_weights_match_the_live_exchange_and_serve_every_relight() {
    // Two small procedural trees with ground and bark, grouped receivers with aggregates, two
    // bounces: the exchange with its pair weights cached (written by the first exchange, read by
    // every later bounce and re-light) against the same exchange evaluating them on every bounce.
    let gpu = gpu();
    let load = |cache: bool, azimuth: f64| {
        let set: Vec<String> = TWO_TREES
            .iter()
            .chain(&["camera.width=32", "camera.height=24"])
            .map(|s| s.to_string())
            .chain([
                format!("indirect.cache={cache}"),
                format!("sun.azimuth_deg={azimuth}"),
            ])
            .collect();
        Scene::default_forest(&set).expect("default forest")
    };
    let req = FrameRequest {
        ldr: None,
        float_components: false,
        keep_ldr_on_gpu: false,
    };
    let (first, turned) = (load(true, 30.0), load(true, 140.0));
    let forest = Forest::build(&first).expect("forest");
    let mut cached = Renderer::new(&gpu, &first, &forest).expect("renderer");
    let mut live = Renderer::new(&gpu, &load(false, 30.0), &forest).expect("renderer");
    let read = |r: &Renderer| {
        let (_, e) = r.exchange.as_ref().unwrap().read_back(&gpu).unwrap();
        e.expect("E_ind")
    };
    let mut frames = Vec::new();
    for sc in [&first, &turned, &first] {
        cached.set_light(&gpu, sc, &forest).unwrap();
        cached.render(&gpu, req).unwrap();
        frames.push(read(&cached));
    }
    live.render(&gpu, req).unwrap();
    let want = read(&live);
    // The first frame's exchange wrote the weights as it gathered, the third read them back for
    // the same light: the same sums.
    let again = max_relative_error(&frames[2], &frames[0]);
    assert!(
        again < 1e-6,
        "re-lit from the cache: {again:e} from the frame that built it"
    );
    assert!(
        max_relative_error(&frames[1], &frames[0]) > 1e-2,
        "the light moved"
    );
    // Within the cache's bounds (`oracle_tolerance`, less the oracle's own 1e-4); and not equal
    // (the codes are what ran).
    let err = max_relative_error(&frames[0], &want);
    assert!(
        err > 0.0 && err < oracle_tolerance(true, 2) - 1e-4,
        "cached vs live: {err:e}"
    );
    // Reported: the codes (2 bytes per receiver slot and pair term), the sums and offsets.
    let figures = |r: &Renderer| r.exchange.as_ref().unwrap().figures();
    let (c, l) = (figures(&cached), figures(&live));
    let far = c.far_field.expect("a far field");
    let bytes = far.pair_cache_bytes.expect("the weights are cached");
    assert_eq!(l.far_field.expect("a far field").pair_cache_bytes, None);
    assert_eq!(c.memory_bytes - l.memory_bytes, bytes);
    println!(
        "cached vs live {err:.2e}; cache {:.1} MiB for {} elements",
        bytes as f64 / (1u64 << 20) as f64,
        c.leaf_elements + c.ground_elements + c.bark_elements
    );
    drop((cached, live));
    assert_silent(gpu);
}

#[test]
fn bark_joins_the_exchange_and_matches_the_oracle() {
    // Procedural trees (bark albedo > 0) on a small ground: leaves, ground patches and bark
    // vertices exchange light; the GPU matches the oracle over the same elements (the exact sum
    // and the far field), the bark receives light and shows it in the indirect image.
    let gpu = gpu();
    let base: Vec<&str> = TWO_TREES
        .iter()
        .copied()
        .chain([
            "camera.width=64",
            "camera.height=48",
            "camera.eye=[0,4,16]",
            "camera.target=[0,3,0]",
        ])
        .collect();
    let load = |extra: &[&str]| default_forest_with(&base, extra);
    // (near 0.25: grouped receivers, their pair weights evaluated on every bounce and cached,
    // `oracle_tolerance`)
    for (near, cache) in [("all", false), ("0.25", false), ("0.25", true)] {
        let sc = load(&[
            &format!("indirect.near={near}"),
            &format!("indirect.cache={cache}"),
        ]);
        let r = run(&gpu, &sc);
        let tolerance = oracle_tolerance(cache, 2);
        let settings = r.settings.expect("exchange");
        assert!(settings.bark && settings.ground);
        let bark_first = ExchangeElements::new(&r.forest, &settings).bark_first as usize;
        let (elements, optics, term) = exchange_of(&r.forest, &sc, &settings);
        assert!(elements.len() > bark_first, "bark elements exist");
        let gpu_e = r.e_ind.expect("E_ind");
        assert_eq!(gpu_e.len(), elements.len());
        let cpu = oracle::leaf_indirect(&elements, &optics, &settings, &r.b_direct, Some(&term));
        let err = max_relative_error(&gpu_e, &cpu);
        assert!(
            err < tolerance,
            "near {near}, cache {cache}: GPU vs oracle with bark {err:e}"
        );
        // The bark's outer faces receive light; one-sided, they send nothing from the inside.
        assert!(gpu_e[bark_first..].iter().any(|e| e[0].max_element() > 0.0));
        assert!(r.b_direct[bark_first..].iter().all(|b| b[1] == Vec3::ZERO));
        // Energy: what the first bounce delivers to all elements, Σ A (E_front + E_back), never
        // exceeds the power their direct exitance sends, π Σ A (B_front + B_back).
        {
            let power = |v: &[[Vec3; 2]]| -> f64 {
                v.iter()
                    .zip(elements.iter())
                    .map(|(f, e)| e.area as f64 * (f[0] + f[1]).element_sum() as f64)
                    .sum()
            };
            let mut first = settings.clone();
            first.bounces = 1;
            let e1 = oracle::leaf_indirect(&elements, &optics, &first, &r.b_direct, Some(&term));
            let (received, sent) = (power(&e1), std::f64::consts::PI * power(&r.b_direct));
            println!(
                "near {near}: first bounce receives {:.3} of the direct power",
                received / sent
            );
            assert!(received > 0.0 && received <= sent, "{received} > {sent}");
        }
    }
    // Without bark in the exchange the trunks get only the ground bounce: less indirect light.
    let with: f64 = run(&gpu, &load(&[]))
        .indirect
        .iter()
        .map(|p| p.element_sum() as f64)
        .sum();
    let without: f64 = run(&gpu, &load(&["indirect.bark=false"]))
        .indirect
        .iter()
        .map(|p| p.element_sum() as f64)
        .sum();
    assert!(with > without, "bark adds light: {with} vs {without}");
    assert_silent(gpu);
}

/// One horizontal leaf of edge `size` at height `h` above a ground of albedo `a` (patch 0.5 m), lit
/// by a zenith sun `E` only; `x` the leaf's horizontal position.
/// `cache`: `indirect.cache` (the pair weights cached as codes, or evaluated every bounce).
fn leaf_over_ground(
    dir: &Path,
    size: f64,
    h: f64,
    x: f64,
    a: f64,
    sigma: f64,
    cache: bool,
) -> (Scene, Run) {
    let leaves = vec![TestLeaf {
        centre: DVec3::new(x, h, x),
        normal: DVec3::Y,
        size,
    }];
    let body = sun_over(90.0, 0.0, [2.0, 2.0, 2.0], &format!("[ground]\nsize = 30.0\nextent = \"infinite\"\nalbedo = [{a}, {a}, {a}]\npatch_size = 0.5\n{}",
        write_species(dir, &[leaves])
    ));
    let sc = scene(
        dir,
        &body,
        &[
            &format!("indirect.sigma={sigma}"),
            "render.shadow_map=4096",
            &format!("indirect.cache={cache}"),
        ],
    );
    let gpu = gpu();
    let r = run(&gpu, &sc);
    assert_silent(gpu);
    (sc, r)
}

#[test]
fn a_leaf_over_a_bright_ground_receives_its_bounce_on_its_lower_face() {
    // Closed form: a small horizontal leaf 1 m over an infinite ground of albedo a
    // under a zenith sun E, no other leaf: its lower face sees the whole ground (view factor
    // (1 − n·ŷ)/2 = 1 for n = −ŷ), which sends a E/π (the leaf sits between patch centres, so
    // none of the four it interpolates, 0.35 m away, is in its shadow): E_back = π (a E/π) · 1 = a E; the
    // upper face sees no ground (view factor 0) and nothing else: E_front = 0.
    let dir = temp_dir("leaf-over-ground");
    let (a, e) = (0.4f32, 2.0f32);
    let (_, r) = leaf_over_ground(&dir, 0.05, 1.0, 0.0, a as f64, 0.5, true);
    let x = r.e_ind.expect("a leaf and the ground exchange");
    let want = a * e;
    let got = x[0];
    assert!(
        (got[1] - Vec3::splat(want)).abs().max_element() < 1e-4 * want,
        "lower face {} vs a·E = {want}",
        got[1]
    );
    assert_eq!(
        got[0],
        Vec3::ZERO,
        "the upper face sees no ground and no leaf"
    );
}

#[test]
fn a_leaf_over_a_small_square_sees_the_open_ground_beyond_it_when_the_ground_is_infinite() {
    // Closed form: a small horizontal leaf 3 m above the centre of a 2 m ground square under a
    // zenith sun E, no sky. With `ground.extent = "infinite"` the plane beyond the square is open
    // ground of exitance a E/π like the square's unshadowed patches, so the lower face takes the
    // whole ground's light, E_back = a E (view factor 1). With a square ground only the
    // quadrature's directions that meet the ground within the square (|x|, |z| < 1 m from 3 m up)
    // bring its light, each by its weight for the downward face, its cosine:
    // E_back = a E · Σ_inside cos θ_k / Σ_k cos θ_k.
    let dir = temp_dir("leaf-over-open-ground");
    let (a, e) = (0.4f32, 2.0f32);
    let leaves = vec![TestLeaf {
        centre: DVec3::new(0.0, 3.0, 0.0),
        normal: DVec3::Y,
        size: 0.05,
    }];
    let body = sun_over(
        90.0,
        0.0,
        [e as f64; 3],
        &format!(
            "[ground]\nsize = 2.0\nalbedo = [{a}, {a}, {a}]\npatch_size = 0.5\n{}",
            write_species(&dir, &[leaves])
        ),
    );
    let d = sylva::forest::canopy::ground_directions();
    let inside = |v: &DVec3| {
        let x = *v * (3.0 / -v.y);
        x.x.abs() < 1.0 && x.z.abs() < 1.0
    };
    let share = d.iter().filter(|v| inside(v)).map(|v| -v.y).sum::<f64>()
        / d.iter().map(|v| -v.y).sum::<f64>();
    assert!(share > 0.0 && share < 0.5, "{share}");
    let gpu = gpu();
    for (extent, want) in [("infinite", a * e), ("square", a * e * share as f32)] {
        let sc = scene(
            &dir,
            &body,
            &[
                "indirect.sigma=0.5",
                "render.shadow_map=4096",
                &format!("ground.extent={extent}"),
            ],
        );
        let r = run(&gpu, &sc);
        let got = r.e_ind.expect("a leaf and the ground exchange")[0];
        assert!(
            (got[1] - Vec3::splat(want)).abs().max_element() < 1e-4 * want,
            "{extent} ground: lower face {} vs {want}",
            got[1]
        );
    }
    assert_silent(gpu);
}

#[test]
fn the_ground_under_a_large_leaf_is_darkened_and_lit_by_its_form_factor() {
    // A 1 m × 1 m leaf 2 m over the ground under a zenith sun E: the patch right below is in its
    // shadow (direct exitance 0, the open ground a E/π) and receives the light the leaf
    // transmits downward, B = ρ_t E/π, through the kernel and the disk form factor:
    // E_ind = π B k(d) A / (π d² + A) with d = 2 m, A = 1 m², both cosines 1.
    let dir = temp_dir("ground-under-leaf");
    let (a, e, h, sigma) = (0.3f64, 2.0f64, 2.0f64, 1.5f64);
    let (sc, r) = leaf_over_ground(&dir, 1.0, h, 0.0, a, sigma, true);
    let settings = r.settings.expect("exchange");
    let ground = r.forest.ground.as_ref().unwrap();
    let (grid, _) = ground.patches(sc.species.len() as u32);
    // The patch whose centre is nearest (0, 0): centres at first_centre + patch · (i, j).
    let q = (-grid.first_centre.x / grid.patch).round() as usize;
    let below = r.forest.leaves.len() + q * grid.n as usize + q;
    let c = grid.first_centre + DVec3::new(q as f64, 0.0, q as f64) * grid.patch;
    assert!(
        c.x.abs() < 0.3 && c.z.abs() < 0.3,
        "patch {c} is under the leaf"
    );
    let open = r.forest.leaves.len() + q * grid.n as usize + q + 6; // 3 m from the leaf
    let b = &r.b_direct;
    assert_eq!(
        b[below][0],
        Vec3::ZERO,
        "the patch under the leaf is in its shadow"
    );
    let lit = (a * e / std::f64::consts::PI) as f32;
    assert!(
        (b[open][0] - Vec3::splat(lit)).abs().max_element() < 1e-5,
        "{}",
        b[open][0]
    );
    let tau = sc.species[0].leaf_transmittance.as_dvec3();
    let d = (r.forest.leaves[0].centre - c).length();
    let area = r.forest.leaves[0].area as f64;
    // The ground gathers with its own kernel (`indirect.ground_sigma`, by default twice the
    // canopy's height: 4 m here); the lone leaf's view of the ground is clear (weight 1).
    let k = settings.species[sc.species.len()].unwrap().kernel_sigma;
    assert!(
        (k - 2.0 * h).abs() < 1e-3,
        "ground σ {k} is twice the canopy's height {h}"
    );
    let ff = (-(d * d) / (2.0 * k * k)).exp() * area / (std::f64::consts::PI * d * d + area);
    // Both cosines: the patch centre is (almost) straight below the leaf's centre.
    let cos = (h / d).powi(2);
    let want = tau * e * ff * cos;
    let got = r.e_ind.expect("E_ind")[below][0].as_dvec3();
    // (one pair: its weight is cached as a 16-bit code, within PairCode::RELATIVE_ERROR, and the
    // leaf's exitance as half floats of its largest channel, its front's ρ E/π)
    let rho = sc.species[0].leaf_reflectance.as_dvec3();
    let half = SENDER_EXITANCE_ERROR * rho.max(tau).max_element() / tau.min_element();
    assert!(
        (got - want).abs().max_element()
            < (1e-4 + PairCode::RELATIVE_ERROR + half) * want.max_element(),
        "ground under the leaf: {got} vs {want}"
    );
    // The pair weight evaluated on every bounce: the closed form to 1e-4.
    let (_, live) = leaf_over_ground(&dir, 1.0, h, 0.0, a, sigma, false);
    let got = live.e_ind.expect("E_ind")[below][0].as_dvec3();
    assert!(
        (got - want).abs().max_element() < 1e-4 * want.max_element(),
        "ground under the leaf, live weights: {got} vs {want}"
    );
}

#[test]
fn all_black_elements_give_exactly_zero_indirect() {
    // Leaves, bark and ground of zero reflectance: the exchange has nothing to send.
    let gpu = gpu();
    let sc = Scene::default_forest(&[
        "camera.width=48".to_string(),
        "camera.height=36".to_string(),
        "forest.count=2".to_string(),
        "species.oak.leaves=800".to_string(),
        "species.pine.leaves=600".to_string(),
        "species.oak.leaf_reflectance=[0,0,0]".to_string(),
        "species.oak.leaf_transmittance=[0,0,0]".to_string(),
        "species.pine.leaf_reflectance=[0,0,0]".to_string(),
        "species.pine.leaf_transmittance=[0,0,0]".to_string(),
        "species.oak.bark_albedo=[0,0,0]".to_string(),
        "species.pine.bark_albedo=[0,0,0]".to_string(),
        "ground.albedo=[0,0,0]".to_string(),
    ])
    .expect("scene");
    let r = run(&gpu, &sc);
    assert!(r.settings.is_some(), "the exchange still runs");
    assert!(r
        .e_ind
        .unwrap()
        .iter()
        .all(|f| f[0] == Vec3::ZERO && f[1] == Vec3::ZERO));
    assert!(r.indirect.iter().all(|p| *p == Vec3::ZERO));
    assert_silent(gpu);
}

/// Three trees of the default forest at 64 × 48, with the `--set` overrides `extra`.
fn three_trees(extra: &[&str]) -> Scene {
    default_forest_with(
        &["camera.width=64", "camera.height=48", "forest.count=3"],
        extra,
    )
}

/// Progressive bounces (the window's mode, `Renderer::set_progressive_bounces`): after a light
/// change frame k runs bounce k of the exchange, so frame k's indirect light is the k-bounce
/// render's, and the frame after the last bounce is the one-shot render itself (the same
/// dispatches on the same buffers, bit for bit); then frames re-use it, until the light moves.
#[test]
fn progressive_bounces_converge_to_the_one_shot_frame() {
    let gpu = gpu();
    let req = FrameRequest::float_components();
    let with = |extra: &[&str]| three_trees(&[&["indirect.sigma=0.25"], extra].concat());
    let scene = with(&["indirect.bounces=3"]);
    let forest = Forest::build(&scene).unwrap();
    let one_shot = |sc: &Scene| {
        let mut r = Renderer::new(&gpu, sc, &forest).unwrap();
        r.render(&gpu, req).unwrap().components.unwrap()
    };
    let mut r = Renderer::new(&gpu, &scene, &forest).unwrap();
    r.set_progressive_bounces(true);
    for k in 1..=3usize {
        let f = r.render(&gpu, req).unwrap();
        assert_eq!(r.exchange_progress(), (k, 3), "after frame {k}");
        let light = if k == 1 {
            LIGHT_PASSES.to_vec()
        } else {
            vec!["indirect"]
        };
        assert_eq!(f.passes[..light.len()], light[..], "frame {k}");
        let got = f.components.unwrap();
        let want = one_shot(&with(&[&format!("indirect.bounces={k}")]));
        let (peak, worst) = peak_and_worst(
            &got.get(Component::Indirect),
            &want.get(Component::Indirect),
        );
        assert!(peak > 0.0, "bounce {k}: the indirect light is not black");
        assert!(
            worst <= 1e-5 * peak,
            "frame {k}: differs from the {k}-bounce render by {worst} (peak {peak})"
        );
        if k == 3 {
            for c in [Component::Sun, Component::Sky, Component::Indirect] {
                assert!(
                    got.get(c) == want.get(c),
                    "{c:?}: the converged frame is the one-shot render"
                );
            }
        }
    }
    let f = r.render(&gpu, req).unwrap();
    assert!(!f.passes.contains(&"indirect"), "converged: {:?}", f.passes);
    r.set_light(
        &gpu,
        &with(&["indirect.bounces=3", "sun.elevation_deg=60"]),
        &forest,
    )
    .unwrap();
    let f = r.render(&gpu, req).unwrap();
    assert_eq!(f.passes[..3], LIGHT_PASSES);
    assert_eq!(r.exchange_progress(), (1, 3), "a light change starts over");
    drop(r);
    assert_silent(gpu);
}

/// A new kernel in place (`Renderer::set_kernel`, the window's σ / kernel / bounce / mode keys):
/// the exchange and the forward pass are re-built, the rest kept, and the next frame is what a
/// new renderer of the changed scene draws, bit for bit; a kernel of `none` removes the exchange,
/// which changes the frame's passes: refused, with the scene and the key named.
#[test]
fn a_new_kernel_in_place_draws_what_a_new_renderer_draws() {
    let gpu = gpu();
    let req = FrameRequest::float_components();
    let first = three_trees(&["indirect.sigma=0.25", "indirect.bounces=1"]);
    let forest = Forest::build(&first).unwrap();
    let mut r = Renderer::new(&gpu, &first, &forest).unwrap();
    let before = r.render(&gpu, req).unwrap().components.unwrap();
    for (k, sets) in [
        ["indirect.sigma=0.5", "indirect.bounces=2"],
        ["indirect.kernel=laplacian", "indirect.bounces=2"],
    ]
    .iter()
    .enumerate()
    {
        let changed = three_trees(sets);
        r.set_kernel(&gpu, &changed, &forest).unwrap();
        let f = r.render(&gpu, req).unwrap();
        assert_eq!(f.passes[..3], LIGHT_PASSES, "{sets:?}");
        let got = f.components.unwrap();
        let mut fresh = Renderer::new(&gpu, &changed, &forest).unwrap();
        let want = fresh.render(&gpu, req).unwrap().components.unwrap();
        for c in [Component::Sun, Component::Sky, Component::Indirect] {
            assert!(
                got.get(c) == want.get(c),
                "{sets:?}: {c:?} differs from a new renderer's"
            );
        }
        if k == 0 {
            let (peak, worst) = peak_and_worst(
                &got.get(Component::Indirect),
                &before.get(Component::Indirect),
            );
            assert!(
                worst > 1e-3 * peak,
                "the new σ changed nothing ({worst} of {peak})"
            );
        }
    }
    let none = three_trees(&["indirect.kernel=none"]);
    match r.set_kernel(&gpu, &none, &forest) {
        Err(sylva::renderer::RenderError::Settings(m)) => {
            assert!(
                m.contains("indirect") && m.contains(&none.source.to_string()),
                "{m}"
            )
        }
        other => panic!("a kernel of none in place: {:?}", other.map(|_| ())),
    }
    drop(r);
    assert_silent(gpu);
}

/// Switching what a window shows (`Renderer::set_shown`): a renderer drawing the total alone
/// re-builds its forward pass (and sky background) for every component apart, and back, keeping
/// the light (no light pass runs again); each frame is what a new renderer draws, bit for bit.
#[test]
fn switching_the_shown_component_keeps_the_light() {
    let gpu = gpu();
    let req = FrameRequest::float_components();
    let scene = three_trees(&["indirect.sigma=0.25"]);
    let forest = Forest::build(&scene).unwrap();
    let mut r = Renderer::for_component(&gpu, &scene, &forest, Component::Total).unwrap();
    let total = r.render(&gpu, req).unwrap().components.unwrap().total;
    assert!(total.is_some(), "the total alone");
    assert!(r.shows(&scene, Component::Total) && !r.shows(&scene, Component::Sun));
    r.set_shown(&gpu, &scene, &forest, Component::Sun).unwrap();
    let f = r.render(&gpu, req).unwrap();
    for light in LIGHT_PASSES {
        assert!(
            !f.passes.contains(&light),
            "the light is kept: {:?}",
            f.passes
        );
    }
    let got = f.components.unwrap();
    let want = Renderer::new(&gpu, &scene, &forest)
        .unwrap()
        .render(&gpu, req)
        .unwrap()
        .components
        .unwrap();
    for c in [Component::Sun, Component::Sky, Component::Indirect] {
        assert!(
            got.get(c) == want.get(c),
            "{c:?} differs from a new renderer's"
        );
    }
    r.set_shown(&gpu, &scene, &forest, Component::Total)
        .unwrap();
    let back = r.render(&gpu, req).unwrap().components.unwrap().total;
    assert!(
        back == total,
        "back to the total alone: the first frame's image"
    );
    drop(r);
    assert_silent(gpu);
}

/// The trunks below the crowns receive with a kernel of their own (docs/lighting.md "Bark
/// elements"): a bark vertex below its tree's lowest leaf is trunk, its σ is measured from trunk
/// receivers, and at that σ the exchange's gather over *every* trunk vertex (the leaves as
/// senders, its cutoff and energy bound) is what the sampled ones' rays saw, within four standard
/// errors of the 128-vertex sample. Bark within the crowns keeps its species' kernel, and so does
/// the trunk under a fixed σ.
#[test]
fn trunks_below_the_crowns_gather_with_their_own_measured_kernel() {
    use sylva::indirect::{
        element_form_factor, kernel_weight, ExchangeMaterials, KernelKind, Material, ReceiverClass,
    };
    let overrides = [
        "forest.count=3",
        "species.0.leaves=3000",
        "species.1.leaves=2500",
        "ground.albedo=[0,0,0]",
    ];
    let scene = common::default_forest(&overrides);
    let forest = Forest::build(&scene).unwrap();
    let settings = KernelSettings::resolve(&scene, &forest).expect("an exchange");
    let x = ExchangeElements::new(&forest, &settings);
    let ids = ExchangeMaterials {
        species: forest.species.len() as u32,
    };
    let mut crown_base = vec![f64::INFINITY; forest.instances.len()];
    for l in &forest.leaves {
        crown_base[l.instance as usize] = crown_base[l.instance as usize].min(l.centre.y);
    }
    let bark = &x.elements[x.bark_first as usize..];
    for e in bark {
        let s = forest.instances[e.instance as usize].species;
        let below = e.centre.y < crown_base[e.instance as usize];
        assert_eq!(
            e.species,
            if below {
                ids.id(Material::Trunk(s))
            } else {
                ids.id(Material::Bark(s))
            }
        );
    }
    for s in 0..forest.species.len() as u32 {
        let leaves = settings.species[s as usize].expect("a leaf kernel");
        assert_eq!(
            settings.species[ids.id(Material::Bark(s)) as usize],
            Some(leaves)
        );
        let m = settings
            .measured
            .iter()
            .find(|m| m.class == ReceiverClass::Trunk && m.species == s)
            .expect("a trunk measurement");
        let sigma = m.sigma.expect("a trunk σ");
        let trunk = settings.species[ids.id(Material::Trunk(s)) as usize].expect("a trunk kernel");
        assert_eq!(trunk.kernel_sigma, sigma);
        assert!(
            sigma > leaves.kernel_sigma,
            "species {s}: the trunk's σ {sigma} is not beyond the leaves' {}",
            leaves.kernel_sigma
        );
        // The gather of every trunk vertex of the species at the trunk's kernel, by area.
        let gathers: Vec<(f64, f64)> = bark
            .iter()
            .filter(|e| e.species == ids.id(Material::Trunk(s)))
            .map(|e| {
                let g: f64 = forest
                    .leaves
                    .iter()
                    .filter_map(|i| {
                        let (face, _, f, d2) = element_form_factor(e, i)?;
                        let within = d2.sqrt() < trunk.radius && face as usize == 0;
                        within.then(|| f * kernel_weight(KernelKind::Laplacian, sigma, d2))
                    })
                    .sum();
                (e.area as f64, g.min(1.0))
            })
            .collect();
        let area: f64 = gathers.iter().map(|g| g.0).sum();
        let mean = gathers.iter().map(|g| g.0 * g.1).sum::<f64>() / area;
        let var = gathers
            .iter()
            .map(|g| g.0 * (g.1 - mean).powi(2))
            .sum::<f64>()
            / area;
        let error = 4.0 * (var / m.receivers as f64).sqrt();
        println!(
            "species {s}: {} trunk vertices, σ {sigma:.2} m (leaves {:.2}), measured {:.4}, gathered {mean:.4} ± {error:.4}",
            gathers.len(),
            leaves.kernel_sigma,
            m.measured_form_factor
        );
        assert!(
            (mean - m.measured_form_factor).abs() < error,
            "species {s}: the trunks gather {mean}, their rays saw {}",
            m.measured_form_factor
        );
    }
}

/// The sky each leaf sends into the exchange (`glsl/leaf_direct.comp`) is the canopy field's
/// visibility with its species' measured correction (`sylva::reference::sky_view`, docs/lighting.md
/// "The measured sky view") times the SH irradiance, face by face, as the CPU computes it from the
/// same field and the fits the render reports: a default forest of two trees under its sky alone,
/// every surface black (so a leaf's irradiance is its direct sky). The fits darken the leaves by a
/// quarter, so a shader that left them out fails by far more than the tolerance (a thousandth of
/// the face's SH irradiance; lavapipe's filtering and `pow` land within 3e-5).
#[test]
fn each_leaf_sends_the_measured_sky_view_of_its_species() {
    use sylva::forest::canopy::{CanopyField, SkyViewFit};
    use sylva::reference::sky_view::FaceClass;
    use sylva::sky::{sh9_irradiance, SkyRadiance};
    let black = [
        "forest.count=2",
        "camera.width=32",
        "camera.height=24",
        "sun.irradiance=[0,0,0]",
        "ground.albedo=[0,0,0]",
        "species.0.leaf_reflectance=[0,0,0]",
        "species.0.leaf_transmittance=[0,0,0]",
        "species.0.bark_albedo=[0,0,0]",
        "species.1.leaf_reflectance=[0,0,0]",
        "species.1.leaf_transmittance=[0,0,0]",
        "species.1.bark_albedo=[0,0,0]",
    ];
    let sc = common::default_forest(&black);
    let gpu = gpu();
    let req = FrameRequest {
        ldr: None,
        float_components: false,
        keep_ldr_on_gpu: false,
    };
    let run = sylva::renderer::render_once_with_leaf_fluxes(&gpu, &sc, req).expect("render");
    let fluxes = run.leaf_fluxes.as_ref().expect("per-leaf fluxes");
    let forest = Forest::build(&sc).unwrap();
    let field = CanopyField::build(
        &forest.leaves,
        forest.tree_bounds().unwrap(),
        sc.render.extinction,
        true,
    );
    let sky = sc.sky.as_ref().expect("a sky");
    let sh = SkyRadiance::from_scene(sky, sc.sun.as_ref())
        .unwrap()
        .project_sh9();
    let fit = |s: u32| {
        run.sky_view
            .iter()
            .find(|m| m.species == s && m.class == FaceClass::Leaves)
            .map(|m| m.fit)
            .expect("a measured fit per species")
    };
    let (mut worst, mut darkened) = (0.0f64, 0.0f64);
    let (mut field_sum, mut fitted_sum) = (0.0, 0.0);
    for f in fluxes {
        let n = f.leaf.normal.as_dvec3();
        for (face, normal) in [n, -n].into_iter().enumerate() {
            let e_sh = sh9_irradiance(&sh, normal.as_vec3());
            let v = field
                .sky_visibility(f.leaf.centre, normal, fit(f.leaf.species))
                .unwrap();
            let v_field = field
                .sky_visibility(f.leaf.centre, normal, SkyViewFit::IDENTITY)
                .unwrap();
            let want = e_sh * v as f32;
            let got = f.irradiance[face];
            let err = ((got - want).abs().max_element() / e_sh.max_element().max(1e-6)) as f64;
            worst = worst.max(err);
            field_sum += v_field * e_sh.y as f64;
            fitted_sum += v * e_sh.y as f64;
            darkened = 1.0 - fitted_sum / field_sum;
        }
    }
    println!(
        "{} leaves: worst face off by {worst:.2e} of its SH irradiance; the fits darken the sky by {:.1} %",
        fluxes.len(),
        100.0 * darkened
    );
    assert!(
        worst < 1e-3,
        "a leaf's direct sky is off by {worst} of its SH irradiance"
    );
    assert!(
        darkened > 0.1,
        "the fits darken the leaves' sky by {darkened}"
    );
    assert_silent(gpu);
}
