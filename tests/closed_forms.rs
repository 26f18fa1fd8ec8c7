//! Closed forms the renderer must reproduce within 1 % (issue 2, "Tests that must exist"):
//! a horizontal leaf under a zenith sun seen from above (`ρ_r/π · E_sun`) and from below
//! (`ρ_t/π · E_sun`); the sun below the horizon (sun component 0, nothing non-finite); the ground
//! alone under a uniform sky of radiance `L` (`a · L`, the sky visibility being 1 on open ground).
//! Everything runs on lavapipe with the validation layer on (see `common::render`).

mod common;

use common::catalogue::*;
use common::*;
use glam::Vec3;
use std::f32::consts::PI;
use sylva::renderer::Component;

/// The tolerance the issue fixes for every closed form.
const TOLERANCE: f32 = 0.01;

/// Renders the one-leaf scene and checks every pixel the leaf covers against `want`: the central
/// 16 × 16 pixels must all show the leaf at `want` within 1 %; every leaf pixel (every non-zero one:
/// off the leaf there is no sky and no ground) must be `want` times its coverage, the same in every
/// channel (within 1 %) and never above 1 — so the leaf shadows itself nowhere in the shadow map,
/// and the edge pixels average the supersamples (`render.supersample`) — and the coverage must add
/// up to about the pixels the leaf's size predicts. Returns the largest error. `extra`: TOML
/// appended to the scene (e.g. a `[render]` table).
fn check_one_leaf(label: &str, leaf: OneLeaf) -> f32 {
    check_one_leaf_with(label, leaf, "")
}

fn check_one_leaf_with(label: &str, leaf: OneLeaf, extra: &str) -> f32 {
    check_one_leaf_text(label, &(leaf.text() + extra), leaf.radiance())
}

/// [`check_one_leaf_with`] for the scene `text` (a one-leaf scene).
fn check_one_leaf_text(label: &str, text: &str, want: Vec3) -> f32 {
    let frame = render(&scene(text));
    assert_eq!(frame.trees, 1);
    assert_eq!(frame.leaves, 1, "one_leaf.obj is one leaf");
    assert!(frame.warnings.is_empty(), "{:?}", frame.warnings);
    // The leaf is lit through the shadow map, which it is itself in: that is what is tested.
    assert!(
        frame.passes.contains(&"shadow"),
        "passes run: {:?}",
        frame.passes
    );
    let (w, h) = (frame.width(), frame.height());
    let sun = frame.get(Component::Sun);
    let total = frame.get(Component::Total);
    assert!(
        frame.get(Component::Sky).iter().all(|p| *p == Vec3::ZERO),
        "no sky in the scene"
    );
    assert!(
        frame
            .get(Component::Indirect)
            .iter()
            .all(|p| *p == Vec3::ZERO),
        "one leaf has no neighbour to receive indirect light from"
    );
    assert_eq!(sun, total, "{label}: with only a sun, total = sun");

    let mut worst: Option<(f32, usize)> = None;
    let mut note = |e: f32, i: usize| {
        if worst.is_none_or(|(w, _)| e > w || !e.is_finite()) {
            worst = Some((e, i));
        }
    };
    for y in h / 2 - 8..h / 2 + 8 {
        for x in w / 2 - 8..w / 2 + 8 {
            let i = idx(w, x, y);
            assert!(
                sun[i] != Vec3::ZERO,
                "{label}: pixel ({x}, {y}) at the image centre does not show the leaf"
            );
            note(rel_err(sun[i], want), i);
        }
    }
    let mut coverage_sum = 0.0f64;
    for (i, p) in sun.iter().enumerate() {
        if *p == Vec3::ZERO {
            continue;
        }
        // The pixel's coverage, from its brightest channel; every channel must agree with it.
        let coverage = (*p / want).max_element();
        coverage_sum += coverage as f64;
        note(rel_err(*p, want * coverage.min(1.0)), i);
        note((coverage - 1.0).max(0.0), i);
    }
    let worst = worst.expect("the leaf covers the image centre");
    // Leaf area in pixels: 1 m at 2.5 m, the image spanning 2·2.5·tan(22.5°) m over 64 pixels.
    let expected = (64.0 / (5.0 * (22.5f64).to_radians().tan())).powi(2);
    assert!(
        (coverage_sum - expected).abs() < 0.15 * expected,
        "{label}: the leaf covers {coverage_sum:.1} pixels, expected about {expected:.0}"
    );
    let (x, y) = (worst.1 as u32 % w, worst.1 as u32 / w);
    println!(
        "{label}: {coverage_sum:.1} leaf pixels, want {want}, worst relative error {:.3e} at ({x}, {y}) = {}",
        worst.0, sun[worst.1]
    );
    assert!(
        worst.0 <= TOLERANCE,
        "{label}: leaf pixel ({x}, {y}) = {} but the closed form is {want} times its coverage (relative error {:.3e} > 1 %)",
        sun[worst.1],
        worst.0
    );
    worst.0
}

#[test]
fn leaf_under_zenith_sun_seen_from_above_reflects_rho_r_over_pi() {
    check_one_leaf("from above", OneLeaf::new(ABOVE, 90.0));
}

#[test]
fn leaf_under_zenith_sun_seen_from_below_transmits_rho_t_over_pi() {
    check_one_leaf("from below", OneLeaf::new(BELOW, 90.0));
}

/// Beyond the issue's list: the cosine of eq. 4-9 (`|n·ω_s|` = sin 30° = 1/2 for a horizontal
/// leaf), with the sun shadow map no longer looking straight down the leaf's normal.
#[test]
fn leaf_under_oblique_sun_scales_with_cosine() {
    for (label, y) in [("from above", ABOVE), ("from below", BELOW)] {
        let leaf = OneLeaf::new(y, 30.0);
        assert!((leaf.radiance() - OneLeaf::new(y, 90.0).radiance() * 0.5).length() < 1e-6);
        check_one_leaf(&format!("{label}, sun at 30°"), leaf);
    }
}

/// The same closed form with multisampling (`render.msaa = 4`, four coverage samples per shaded
/// sample, resolved by the rendering scope): the leaf's inside is exact, its edge pixels are
/// `want` times their coverage, and the coverage adds up to the leaf's area — at one shaded
/// sample per pixel and with 2 × 2 supersampling on top.
#[test]
fn leaf_under_zenith_sun_with_multisampling() {
    for s in [1, 2] {
        check_one_leaf_with(
            &format!("from above, msaa 4, supersample {s}"),
            OneLeaf::new(ABOVE, 90.0),
            &format!("\n[render]\nmsaa = 4\nsupersample = {s}\n"),
        );
    }
}

/// Far from unit light: under a sun a million times brighter the leaf's radiance (~2.5e5, beyond
/// what a half float holds) keeps its closed form, scaled, with and without supersampling.
#[test]
fn leaf_under_a_million_fold_sun_keeps_its_closed_form() {
    let scale = 1.0e6;
    let leaf = OneLeaf {
        e_sun: E_SUN * scale,
        ..OneLeaf::new(ABOVE, 90.0)
    };
    for s in [1, 2] {
        check_one_leaf_with(
            &format!("from above, sun × 1e6, supersample {s}"),
            leaf,
            &format!("\n[render]\nsupersample = {s}\n"),
        );
    }
}

#[test]
fn sun_below_horizon_gives_zero_sun_and_finite_images() {
    // The default forest, small, with σ = 0.25 m for the indirect term (at σ = 1 its ~4100
    // neighbours per leaf cost ~20 s a frame on lavapipe; the term is exercised all the same).
    for elevation in [-10.0, 0.0, -90.0] {
        let el = format!("sun.elevation_deg={elevation}");
        let frame = render(&default_forest(&[
            &el,
            "camera.width=80",
            "camera.height=60",
            "indirect.sigma=0.25",
        ]));
        let sun = frame.get(Component::Sun);
        if let Some((i, p)) = sun.iter().enumerate().find(|(_, p)| **p != Vec3::ZERO) {
            panic!("sun at {elevation}°: sun component is {p} at pixel {i}, not 0");
        }
        for c in ALL_COMPONENTS {
            let img = frame.get(c);
            assert_eq!(img.len(), 80 * 60);
            if let Some((i, p)) = first_non_finite(&img) {
                panic!("sun at {elevation}°: {c:?} component is {p} at pixel {i}");
            }
        }
        // The sky still lights the forest (Preetham's sky without a sun in it).
        let sky = frame.get(Component::Sky);
        assert!(
            sky.iter().all(|p| p.min_element() >= 0.0),
            "sun at {elevation}°: negative sky radiance"
        );
        // No sun work for a sun that lights nothing (only what the scene requires).
        assert!(
            !frame.passes.contains(&"shadow"),
            "sun at {elevation}°: passes {:?}",
            frame.passes
        );
        println!(
            "sun at {elevation}°: sun component 0 everywhere; passes {:?}",
            frame.passes
        );
    }
}

/// The catalogue's uniform sky and ground seen from `eye` toward `target` at 64 × 48; `extra` is
/// appended (species, trees).
fn ground_scene(eye: [f64; 3], target: [f64; 3], extra: &str) -> String {
    camera(eye, target, [0.0, 0.0, -1.0], 64, 48) + &uniform_sky(L_SKY) + &ground(60.0) + extra
}

/// Checks that every pixel of `img` is within 1 % of `want`; returns the largest error.
fn check_uniform(label: &str, img: &[Vec3], w: u32, want: Vec3) -> f32 {
    let (mut worst, mut at) = (-1.0f32, 0usize);
    for (i, p) in img.iter().enumerate() {
        let e = rel_err(*p, want);
        if e > worst || !e.is_finite() {
            (worst, at) = (e, i);
        }
    }
    let (x, y) = (at as u32 % w, at as u32 / w);
    println!(
        "{label}: want {want}, worst relative error {worst:.3e} at ({x}, {y}) = {}",
        img[at]
    );
    assert!(
        worst <= TOLERANCE,
        "{label}: pixel ({x}, {y}) = {} but the closed form is {want} (relative error {worst:.3e} > 1 %)",
        img[at]
    );
    worst
}

#[test]
fn ground_alone_under_uniform_sky_has_radiance_albedo_times_l() {
    let frame = render(&scene(&open_ground()));
    assert_eq!((frame.trees, frame.leaves), (0, 0));
    assert!(frame.get(Component::Sun).iter().all(|p| *p == Vec3::ZERO));
    assert_eq!(frame.get(Component::Total), frame.get(Component::Sky));
    check_uniform(
        "ground, no trees",
        &frame.get(Component::Sky),
        frame.width(),
        open_ground_radiance(),
    );
}

/// `ground.extent = "infinite"`: the plane beyond the square is the same open ground, a·L under
/// the uniform sky, out to the horizon; a square ground leaves the world beyond it black.
#[test]
fn an_infinite_ground_reaches_the_horizon_and_a_square_ends() {
    let text = ground_beyond_its_square();
    let square = render(&scene(&text));
    assert!(
        square
            .get(Component::Total)
            .iter()
            .all(|p| *p == Vec3::ZERO),
        "beyond a square ground the world is black"
    );
    let infinite = render(&scene(&infinite(&text)));
    check_uniform(
        "ground beyond its square",
        &infinite.get(Component::Sky),
        infinite.width(),
        open_ground_radiance(),
    );
    assert_eq!(
        infinite.get(Component::Total),
        infinite.get(Component::Sky),
        "no sun, no indirect light beyond the square"
    );
}

#[test]
fn ground_far_from_a_tree_sees_the_whole_sky() {
    // One small tree in a corner of the ground, well out of the view: the ground under the camera
    // is open, so the sky visibility approximation (the canopy field now exists) must give 1.
    let tree = r#"
[[species]]
name = "small"
generator = "procedural"
seed = 3
height = 4.0
leaves = 2000
leaf_size = 0.1

[[tree]]
species = "small"
position = [22.0, 0.0, 22.0]
"#;
    let frame = render(&scene(&ground_scene(
        [-10.0, 10.0, -10.0],
        [-10.0, 0.0, -10.0],
        tree,
    )));
    assert_eq!(frame.trees, 1);
    assert!(frame.leaves > 0);
    check_uniform(
        "ground 45 m from a tree",
        &frame.get(Component::Sky),
        frame.width(),
        open_ground_radiance(),
    );
}

/// Beyond the issue's list: the visible sky background belongs to the sky component (docs/lighting.md)
/// and is the sky's radiance.
#[test]
fn uniform_sky_background_has_radiance_l() {
    // Straight up from 1 m: the widest ray is ~35° from the zenith, all sky.
    let frame = render(&scene(&ground_scene([0.0, 1.0, 0.0], [0.0, 2.0, 0.0], "")));
    check_uniform(
        "sky background",
        &frame.get(Component::Sky),
        frame.width(),
        L_SKY,
    );
}

/// A scene seen straight down by an orthographic camera (`w × w` pixels of `px` m, centred on
/// the ground point `(0, 0, z_centre)`, image up = −Z), the sun at `elevation` (azimuth 0, E_SUN)
/// over a 40 m ground of albedo ALBEDO, no sky; `species` is the TOML of the species (and any
/// `[render]`) whose one tree stands at the origin, named by its `name`.
fn top_down_ground_scene(w: u32, px: f64, z_centre: f64, elevation: f64, species: &str) -> String {
    let name = species
        .split("name = \"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .expect("the species has a name");
    top_down_camera(w, px, z_centre)
        + &sun(elevation, E_SUN)
        + &ground(40.0)
        + species
        + &format!("\n[[tree]]\nspecies = \"{name}\"\nposition = [0.0, 0.0, 0.0]\n")
}

/// A large horizontal leaf casts its whole shadow (issue 16: "a 2 m × 2 m leaf 2 m above the
/// ground under a 45° sun casts only a thin sliver of its shadow"). One square leaf of side
/// `side` at height 2 m over a 40 m ground, the sun at `elevation` (azimuth 0: the sun towards −Z,
/// shadows moved towards +Z by h / tan(elevation)), no sky; seen straight down by an
/// orthographic camera (pixel centre ↔ ground point, 1/8 m per pixel, one sample per pixel).
/// Every ground pixel whose centre lies inside the shadow's square (shrunk by 2 pixels for the
/// shadow map's filter and bias) has no sun; every one outside it (grown by 2 pixels) has the
/// open ground's `a·E·sin(e)/π`; the pixels that show the leaf itself are left out. Returns
/// the shadowed pixels counted and predicted (area check, within the border pixels).
fn large_leaf_shadow(side: f64, elevation: f64) -> (usize, f64) {
    let h = 2.0;
    let dir = temp_dir("large-leaf");
    let s = side / 2.0;
    std::fs::write(dir.join("leaf.mtl"), "newmtl Leaves\nKd 0.1 0.5 0.1\n").unwrap();
    std::fs::write(
        dir.join("leaf.obj"),
        format!(
            "mtllib leaf.mtl\nusemtl Leaves\nv {} {h} {s}\nv {s} {h} {s}\nv {s} {h} {}\nv {} {h} {}\nf 1 2 3\nf 1 3 4\n",
            -s, -s, -s, -s
        ),
    )
    .unwrap();
    let (w, px) = (128u32, 0.125f64);
    let text = top_down_ground_scene(
        w,
        px,
        0.0,
        elevation,
        "[render]\nsupersample = 1\n\n[[species]]\nname = \"big-leaf\"\nobj = \"leaf.obj\"\nleaf_material = \"Leaves\"",
    );
    let scene = sylva::scene::Scene::from_toml(&text, "large leaf", &dir, &[])
        .unwrap_or_else(|e| panic!("{e}"));
    let frame = render(&scene);
    assert!(frame.warnings.is_empty(), "{:?}", frame.warnings);
    let sun = frame.get(Component::Sun);
    let lit = ALBEDO * E_SUN * (elevation.to_radians().sin() as f32) / PI;
    let offset = h / elevation.to_radians().tan();
    let margin = 2.0 * px;
    let (mut shadowed, mut checked) = (0usize, 0usize);
    for y in 0..w {
        for x in 0..w {
            // The pixel centre's ground point.
            let gx = (x as f64 + 0.5 - w as f64 / 2.0) * px;
            let gz = (y as f64 + 0.5 - w as f64 / 2.0) * px;
            if gx.abs() < s + margin && gz.abs() < s + margin {
                continue; // the leaf itself (or its edge) in front of the ground
            }
            let (dx, dz) = (gx.abs(), (gz - offset).abs());
            let p = sun[idx(w, x, y)];
            let label = format!(
                "{side} m leaf, sun at {elevation}°: ground ({gx:.3}, {gz:.3}) pixel ({x}, {y})"
            );
            if dx < s - margin && dz < s - margin {
                assert!(
                    p.max_element() <= 0.01 * lit.max_element(),
                    "{label} is in the shadow's square but has sun {p}"
                );
                checked += 1;
            } else if dx > s + margin || dz > s + margin {
                assert!(
                    rel_err(p, lit) <= TOLERANCE,
                    "{label} is outside the shadow but has sun {p}, not {lit}"
                );
                checked += 1;
            }
            if p.max_element() < 0.5 * lit.max_element() {
                shadowed += 1;
            }
        }
    }
    assert!(checked > 0);
    // The shadow's square z ∈ [offset − s, offset + s] beyond the leaf's own (z < s + margin).
    let seen = ((offset + s) - (offset - s).max(s + margin)).max(0.0);
    (shadowed, 2.0 * s * seen / (px * px))
}

#[test]
fn large_leaves_cast_their_whole_shadow_at_every_elevation() {
    for side in [0.5, 2.0, 5.0] {
        for elevation in [30.0, 45.0, 60.0, 80.0] {
            let (shadowed, predicted) = large_leaf_shadow(side, elevation);
            // The border: the pixels along the shadow's edges (its perimeter in pixels) may
            // fall either way.
            let border = 4.0 * side / 0.125;
            println!(
                "{side} m leaf, sun at {elevation}°: {shadowed} shadowed pixels, {predicted:.0} predicted (± {border:.0})"
            );
            assert!(
                (shadowed as f64 - predicted).abs() <= border,
                "{side} m leaf, sun at {elevation}°: {shadowed} shadowed pixels, {predicted:.0} predicted"
            );
        }
    }
}

/// A leaf-cloud species (docs/scene.md `species.leaf_cloud`, RAMI's Z-up `radius x y z nx ny nz`
/// lines): one horizontal disc of area 1 m² at the one-leaf scene's place, under a zenith sun,
/// seen from above: the same closed form as the OBJ leaf, `ρ_r/π · E_sun`, and the same area.
#[test]
fn a_leaf_cloud_disc_under_zenith_sun_reflects_rho_r_over_pi() {
    let dir = temp_dir("leaf-cloud");
    let cloud = dir.join("disc.txt");
    std::fs::write(
        &cloud,
        format!(
            "# one disc of 1 m², Z up\n{} 0 0 3 0 0 1\n",
            1.0 / std::f64::consts::PI.sqrt()
        ),
    )
    .unwrap();
    let text = OneLeaf::new(ABOVE, 90.0).text().replace(
        "obj = \"one_leaf.obj\"\nleaf_material = \"Leaves\"",
        &format!("leaf_cloud = {:?}\nup = \"z\"", cloud.display().to_string()),
    );
    assert!(text.contains("leaf_cloud"));
    check_one_leaf_text("leaf-cloud disc from above", &text, RHO_R * E_SUN / PI);
}

/// tests/data/one_leaf.obj's leaf as a glTF 2.0 file (written here: positions and indices in a
/// `.bin` beside it), as tree tools export it: the same species, so the same image, pixel for
/// pixel, as the OBJ twin's, and the same closed form `ρ_r/π · E_sun` seen from above.
#[test]
fn a_gltf_leaf_renders_like_its_obj_twin() {
    let dir = temp_dir("gltf-leaf");
    let path = write_gltf_leaf(&dir, r#"{"name": "Leaves"}"#, "");
    let obj_text = OneLeaf::new(ABOVE, 90.0).text();
    let gltf_text = obj_text.replace(
        "obj = \"one_leaf.obj\"",
        &format!("gltf = {:?}", path.display().to_string()),
    );
    assert!(gltf_text.contains("gltf ="));
    let want = RHO_R / PI * E_SUN;
    check_one_leaf_text("glTF leaf from above", &gltf_text, want);
    let (a, b) = (render(&scene(&obj_text)), render(&scene(&gltf_text)));
    assert_eq!(
        a.get(Component::Total),
        b.get(Component::Total),
        "the OBJ and glTF twins render differently"
    );
}

/// tests/data/one_leaf.obj's leaf as `leaf.gltf` + `leaf.bin` in `dir`, its one material the
/// JSON object `material`; `top` is more top-level JSON members (each followed by a comma).
fn write_gltf_leaf(dir: &std::path::Path, material: &str, top: &str) -> std::path::PathBuf {
    let positions: [[f32; 3]; 4] = [
        [-0.5, 3.0, 0.5],
        [0.5, 3.0, 0.5],
        [0.5, 3.0, -0.5],
        [-0.5, 3.0, -0.5],
    ];
    let indices: [u32; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin: Vec<u8> = positions
        .iter()
        .flatten()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    bin.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    std::fs::write(dir.join("leaf.bin"), &bin).unwrap();
    let gltf = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}], {top}
  "nodes": [{{"mesh": 0}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "material": 0}}]}}],
  "materials": [{material}],
  "buffers": [{{"uri": "leaf.bin", "byteLength": {}}}],
  "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}},
                  {{"buffer": 0, "byteOffset": 48, "byteLength": 24}}],
  "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                  "min": [-0.5, 3.0, -0.5], "max": [0.5, 3.0, 0.5]}},
                {{"bufferView": 1, "componentType": 5125, "count": 6, "type": "SCALAR"}}]}}"#,
        bin.len()
    );
    let path = dir.join("leaf.gltf");
    std::fs::write(&path, gltf).unwrap();
    path
}

/// A glTF leaf whose material has `KHR_materials_diffuse_transmission` (factor t = 0.4, colour
/// c_t = (0.5, 0.25, 1), base colour b = (0.3, 0.5, 0.1)), the file *requiring* the extension,
/// the scene giving no leaf optics: the leaf reflects `(1 − t)·b` and transmits `t·c_t`, the
/// extension's split of the diffuse light — under a zenith sun `(1 − t)·b/π · E_sun` seen from
/// above and `t·c_t/π · E_sun` from below. With the scene's `leaf_reflectance` /
/// `leaf_transmittance` given, the scene's optics are used instead.
#[test]
fn a_gltf_leafs_diffuse_transmission_gives_its_optics() {
    let dir = temp_dir("gltf-transmission");
    let path = write_gltf_leaf(
        &dir,
        r#"{"name": "Leaves", "pbrMetallicRoughness": {"baseColorFactor": [0.3, 0.5, 0.1, 1.0]},
            "extensions": {"KHR_materials_diffuse_transmission": {"diffuseTransmissionFactor": 0.4,
              "diffuseTransmissionColorFactor": [0.5, 0.25, 1.0]}}}"#,
        r#""extensionsUsed": ["KHR_materials_diffuse_transmission"],
           "extensionsRequired": ["KHR_materials_diffuse_transmission"],"#,
    );
    let (t, c_t, b) = (0.4, Vec3::new(0.5, 0.25, 1.0), Vec3::new(0.3, 0.5, 0.1));
    let text = |camera_y: f64| {
        let given = OneLeaf::new(camera_y, 90.0).text().replace(
            "obj = \"one_leaf.obj\"",
            &format!("gltf = {:?}", path.display().to_string()),
        );
        let from_file: String = given
            .lines()
            .filter(|l| !l.starts_with("leaf_reflectance") && !l.starts_with("leaf_transmittance"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(given, from_file);
        (given, from_file)
    };
    let (given, from_file) = text(ABOVE);
    check_one_leaf_text(
        "glTF leaf's own optics, from above",
        &from_file,
        (1.0 - t) * b / PI * E_SUN,
    );
    check_one_leaf_text(
        "the scene's optics over the file's, from above",
        &given,
        RHO_R / PI * E_SUN,
    );
    let (_, from_file) = text(BELOW);
    check_one_leaf_text(
        "glTF leaf's own optics, from below",
        &from_file,
        t * c_t / PI * E_SUN,
    );
}

/// A leaf card (issue 16): one 2 m × 2 m quad, 3 m above a 40 m ground, whose `map_d` is an
/// 8 × 8 pattern with an opaque fraction `c` (2 × 2 checks plus one column: 36/64), under a 45°
/// sun, seen straight down by an orthographic camera. Horizontal card, horizontal ground: the
/// sun's parallel projection keeps areas, so the light the card takes from the ground is exactly
/// its opaque area's, `c · L² · a E sin(e)/π`: summed over the ground pixels (the card's own
/// footprint left out; its shadow lies beside it), `Σ (1 − sun/lit) px² = c L²` within 1 % in the
/// rasteriser and in the path tracer; the card's exchange element has area `c L²`. With
/// `indirect.sigma = 1` the card is larger than the cells of a quarter σ (docs/assets.md "Large
/// cards in the exchange"): it becomes 8 × 8 leaves of 0.25 m — one texel of the pattern each,
/// so each carries 0.0625 m² where its texel is opaque and nothing elsewhere — and the cut
/// surface casts the same shadow in both renderers.
#[test]
fn a_leaf_cards_alpha_casts_exactly_its_opaque_shadow() {
    let dir = temp_dir("leaf-card");
    let (side, h, elevation) = (2.0f64, 3.0f64, 45.0f64);
    let s = side / 2.0;
    let opaque = |x: u32, y: u32| (x / 2 + y / 2).is_multiple_of(2) || x == 7;
    let count = (0..64).filter(|&i| opaque(i % 8, i / 8)).count();
    let c = count as f64 / 64.0;
    image::GrayImage::from_fn(8, 8, |x, y| {
        image::Luma([if opaque(x, y) { 255 } else { 0 }])
    })
    .save(dir.join("card.png"))
    .unwrap();
    std::fs::write(
        dir.join("card.mtl"),
        "newmtl Cards\nKd 0.1 0.5 0.1\nmap_d card.png\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("card.obj"),
        format!(
            "mtllib card.mtl\nusemtl Cards\nv {a} {h} {s}\nv {s} {h} {s}\nv {s} {h} {a}\nv {a} {h} {a}\n\
             vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
            a = -s
        ),
    )
    .unwrap();
    let (w, px) = (200u32, 0.04f64);
    let offset = h / elevation.to_radians().tan();
    let text = top_down_ground_scene(
        w,
        px,
        offset / 2.0,
        elevation,
        "[[species]]\nname = \"card\"\nobj = \"card.obj\"",
    );
    for sigma in [None, Some(1.0)] {
        let set: Vec<String> = sigma
            .iter()
            .map(|s| format!("indirect.sigma={s}"))
            .collect();
        let scene = sylva::scene::Scene::from_toml(&text, "leaf card", &dir, &set)
            .unwrap_or_else(|e| panic!("{e}"));
        let forest = sylva::forest::Forest::build(&scene).unwrap();
        assert!(forest.warnings.is_empty(), "{:?}", forest.warnings);
        let area: f64 = forest.leaves.iter().map(|l| l.area as f64).sum();
        assert!(
            (area - c * side * side).abs() < 1e-4,
            "exchange area {area} vs opaque area {}",
            c * side * side
        );
        match sigma {
            None => assert_eq!(forest.leaves.len(), 1, "one card, one leaf"),
            Some(_) => {
                assert_eq!(forest.leaves.len(), 64, "8 × 8 cells of a quarter σ");
                let texel = 0.25 * 0.25;
                let opaque_pieces = forest
                    .leaves
                    .iter()
                    .filter(|l| {
                        let a = l.area as f64;
                        assert!(
                            a.abs() < 1e-6 || (a - texel).abs() < 1e-6,
                            "a piece of area {a}"
                        );
                        a > 0.5 * texel
                    })
                    .count();
                assert_eq!(opaque_pieces, count);
            }
        }
        let lit = ALBEDO * E_SUN * (elevation.to_radians().sin() as f32) / PI;
        let margin = 2.0 * px;
        let shadow_area = |sun: &[Vec3]| {
            let mut missing = 0.0f64;
            for y in 0..w {
                for x in 0..w {
                    let gx = (x as f64 + 0.5 - w as f64 / 2.0) * px;
                    let gz = (y as f64 + 0.5 - w as f64 / 2.0) * px + offset / 2.0;
                    if gx.abs() < s + margin && gz.abs() < s + margin {
                        continue; // the card itself in front of the ground
                    }
                    missing += (1.0 - sun[idx(w, x, y)].y / lit.y) as f64;
                }
            }
            missing * px * px
        };
        let want = c * side * side;
        let frame = render(&scene);
        let raster = shadow_area(&frame.get(Component::Sun));
        let path = shadow_area(&direct_sun_traced(&scene, &forest, 16));
        println!("card with opaque fraction {c}, σ {sigma:?}: shadow {raster:.4} m² (render), {path:.4} m² (reference), closed form {want:.4} m²");
        for (who, got) in [("render", raster), ("reference", path)] {
            assert!(
            (got - want).abs() <= 0.01 * want,
            "{who}, σ {sigma:?}: the card's shadow takes {got:.4} m² of sun, its opaque area is {want:.4} m²"
        );
        }
    }
}

/// A coloured leaf card (issue 16: `map_Kd` colours): one opaque 2 m × 2 m quad whose `map_Kd`
/// is two colours side by side, under a zenith sun, seen straight down. The texture gives the
/// pattern and the species' optics the mean (docs/assets.md "Leaf cards"): a texel of linear
/// colour `c` reflects `ρ_r · c / mean(c) · E/π`, so the card's mean is the plain leaf's `ρ_r E/π`
/// and its left half `ρ_r · 2 c_A / (c_A + c_B) · E/π` — within 1 % in the rasteriser and in
/// the path tracer.
#[test]
fn a_coloured_cards_texture_patterns_its_optics_around_the_species_mean() {
    coloured_quad_patterns_its_optics(true);
}

/// A textured bark quad (issue 16: bark textures, docs/assets.md "Bark textures"): the same
/// two-colour `map_Kd` on a bark material (the species' one small leaf out of view): the bark's
/// albedo `a` patterned around its mean — the quad's mean `a E/π`, its left half
/// `a · 2 c_A / (c_A + c_B) · E/π`, within 1 % in both renderers.
#[test]
fn a_bark_texture_patterns_its_albedo_around_the_species_mean() {
    coloured_quad_patterns_its_optics(false);
}

/// The coloured quad of the two tests above: a leaf card (`leaf`) or bark.
fn coloured_quad_patterns_its_optics(leaf: bool) {
    let dir = temp_dir(if leaf { "colour-card" } else { "colour-bark" });
    let (a, b) = ([200u8, 100, 50], [50u8, 150, 250]);
    image::RgbImage::from_fn(2, 2, |x, _| image::Rgb(if x == 0 { a } else { b }))
        .save(dir.join("colour.png"))
        .unwrap();
    std::fs::write(
        dir.join("card.mtl"),
        "newmtl Cards\nKd 0.1 0.5 0.1\nmap_Kd colour.png\nnewmtl Leaves\nKd 0.1 0.5 0.1\n",
    )
    .unwrap();
    let (s, h) = (1.0f64, 3.0f64);
    // The bark's species needs a leaf: a small one far out of view.
    let other = if leaf {
        String::new()
    } else {
        "usemtl Leaves\nv 20 3 0\nv 20.1 3 0\nv 20 3 -0.1\nf 5/1 6/1 7/1\n".to_string()
    };
    std::fs::write(
        dir.join("card.obj"),
        format!(
            "mtllib card.mtl\nusemtl Cards\nv {m} {h} {s}\nv {s} {h} {s}\nv {s} {h} {m}\nv {m} {h} {m}\n\
             vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n{other}",
            m = -s
        ),
    )
    .unwrap();
    let albedo = Vec3::new(0.3, 0.2, 0.1);
    let (w, px) = (100u32, 0.025f64);
    let text = top_down_camera(w, px, 0.0)
        + &sun(90.0, E_SUN)
        + &format!(
            r#"
[[species]]
name = "card"
obj = "card.obj"
leaf_material = "{}"
leaf_reflectance = [{}, {}, {}]
leaf_transmittance = [{}, {}, {}]
bark_albedo = [{}, {}, {}]

[[tree]]
species = "card"
position = [0.0, 0.0, 0.0]
"#,
            if leaf { "Cards" } else { "Leaves" },
            RHO_R.x,
            RHO_R.y,
            RHO_R.z,
            RHO_T.x,
            RHO_T.y,
            RHO_T.z,
            albedo.x,
            albedo.y,
            albedo.z,
        );
    let scene = sylva::scene::Scene::from_toml(&text, "colour card", &dir, &[])
        .unwrap_or_else(|e| panic!("{e}"));
    let forest = sylva::forest::Forest::build(&scene).unwrap();
    if leaf {
        assert!(
            (forest.leaves[0].area - 4.0).abs() < 1e-4,
            "an opaque card keeps its area"
        );
    } else {
        assert_eq!(
            forest.species[0].bark_colour.len(),
            1,
            "one textured bark run"
        );
    }
    let lin = |c: [u8; 3]| Vec3::from(c.map(|v| sylva::display::srgb_decode(v as f32 / 255.0)));
    let (la, lb) = (lin(a), lin(b));
    let plain = if leaf { RHO_R } else { albedo } * E_SUN / PI;
    let left_want = plain * 2.0 * la / (la + lb);
    // The card spans 80 × 80 pixels in the middle; its left half away from the seam and edges.
    let (lo, hi) = (w / 2 - 40, w / 2 + 40);
    let check = |who: &str, sun: &[Vec3]| {
        let (mut all, mut left, mut n_all, mut n_left) = (Vec3::ZERO, Vec3::ZERO, 0, 0);
        for y in lo + 2..hi - 2 {
            for x in lo + 2..hi - 2 {
                let p = sun[idx(w, x, y)];
                all += p;
                n_all += 1;
                if x < w / 2 - 2 {
                    left += p;
                    n_left += 1;
                }
            }
        }
        let (mean, left) = (all / n_all as f32, left / n_left as f32);
        println!(
            "{who}: quad mean {mean} (untextured {plain}), left half {left} (want {left_want})"
        );
        assert!(
            rel_err(mean, plain) <= TOLERANCE,
            "{who}: the quad's mean {mean} is not the species' {plain}"
        );
        assert!(
            rel_err(left, left_want) <= TOLERANCE,
            "{who}: the left half {left} is not {left_want}"
        );
    };
    check("render", &render(&scene).get(Component::Sun));
    check("reference", &direct_sun_traced(&scene, &forest, 4));
}

/// The path tracer's sun component of `scene` (its forest `forest`) with direct light only
/// (one surface vertex), `spp` Sobol samples per pixel, seed 1.
fn direct_sun_traced(
    scene: &sylva::scene::Scene,
    forest: &sylva::forest::Forest,
    spp: u32,
) -> Vec<Vec3> {
    sylva::reference::ReferenceScene::new(scene, forest)
        .unwrap()
        .render(&sylva::reference::ReferenceOptions {
            spp,
            seed: 1,
            max_depth: 1,
            progress: false,
            sampler: sylva::reference::SamplerKind::Sobol,
        })
        .unwrap()
        .sun
}
