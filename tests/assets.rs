//! Card trees written by `sylva export-tree` (issue 16, docs/assets.md "Card trees from sylva"),
//! read back as a tree tool's asset would be: OBJ + MTL (Y and Z up) and glTF 2.0 with
//! `KHR_materials_diffuse_transmission`, alpha-cut leaf cards and a textured bark.

mod common;

use common::*;

use sylva::export::tree::{write_tree, TreeFormats};
use sylva::forest::Forest;
use sylva::renderer::Component;
use sylva::scene::{Scene, UpAxis};

/// The default scene with one oak of `leaves` leaves at the origin, a small camera on it, and
/// the species block `species` (TOML) in place of the oak and pine.
fn one_tree(species: &str) -> String {
    let text = sylva::scene::DEFAULT_SCENE;
    let cut = text.find("[[species]]").unwrap();
    let end = text.find("[indirect]").unwrap();
    format!(
        "{}{species}\n[[tree]]\nspecies = \"oak\"\nposition = [0.0, 0.0, 0.0]\n{}",
        &text[..cut],
        &text[end..]
    )
}

const VIEW: [&str; 5] = [
    "camera.width=64",
    "camera.height=48",
    "camera.eye=[0.0, 4.0, 12.0]",
    "camera.target=[0.0, 4.0, 0.0]",
    "render.supersample=2",
];

/// The oak written as a card tree (3 × 3 leaves a card) three ways — OBJ Y up, OBJ Z up, glTF —
/// and read back:
/// - every card carries nine leaves' opaque area (the cards' alpha is nine copies of the
///   procedural leaf), so the three species' leaf area is `cards · 9 · a` (to 10⁻⁴), cut or not
///   into cells for the exchange;
/// - the Z-up OBJ loads with `up = "z"` as its Y-up twin, leaf for leaf;
/// - the glTF's diffuse transmission gives back the oak's optics (to 10⁻⁶);
/// - the OBJ (optics from the scene) and the glTF (optics from the file) render the same
///   image, component by component, to a relative RMSE of 10⁻⁴, bark texture included.
#[test]
fn a_card_tree_reads_back_the_same_from_obj_and_gltf() {
    let dir = temp_dir("card-tree");
    let base = Scene::default_forest(&["species.oak.leaves=900".into()]).unwrap();
    let oak = base.species.iter().position(|s| s.name == "oak").unwrap();
    let forest = Forest::build(&base).unwrap();
    let both = TreeFormats {
        obj: true,
        gltf: true,
    };
    let bark = base.species[oak].bark_albedo;
    let f = write_tree(&forest, oak, "oak", 3, UpAxis::Y, both, bark, &dir).unwrap();
    let zdir = (*dir).join("z");
    let obj_only = TreeFormats {
        obj: true,
        gltf: false,
    };
    write_tree(&forest, oak, "oak", 3, UpAxis::Z, obj_only, bark, &zdir).unwrap();
    assert_eq!(f.cards, 100, "900 leaves, 9 a card");
    let leaf_area = forest.species[oak].leaves[0].area as f64;
    assert!((f.leaf_area - 900.0 * leaf_area).abs() < 1e-9);

    let optics = forest.leaf_optics[oak];
    let species = |source: &str, optics_given: bool| {
        let mut s = format!(
            "[[species]]\nname = \"oak\"\n{source}\nbark_albedo = [{}, {}, {}]\n",
            bark.x, bark.y, bark.z
        );
        if optics_given {
            let (r, t) = (optics.reflectance, optics.transmittance);
            s += &format!(
                "leaf_reflectance = [{}, {}, {}]\nleaf_transmittance = [{}, {}, {}]\n",
                r.x, r.y, r.z, t.x, t.y, t.z
            );
        }
        s
    };
    let path = |p: std::path::PathBuf| format!("{:?}", p.display().to_string());
    let load = |text: String| {
        let v: Vec<String> = VIEW.iter().map(|s| s.to_string()).collect();
        Scene::from_toml(&text, "card tree", &dir, &v).unwrap_or_else(|e| panic!("{e}"))
    };
    let obj = load(one_tree(&species(
        &format!("obj = {}", path((*dir).join("oak.obj"))),
        true,
    )));
    let obj_z = load(one_tree(&species(
        &format!("obj = {}\nup = \"z\"", path(zdir.join("oak.obj"))),
        true,
    )));
    let gltf = load(one_tree(&species(
        &format!("gltf = {}", path((*dir).join("oak.gltf"))),
        false,
    )));
    let forests: Vec<Forest> = [&obj, &obj_z, &gltf]
        .iter()
        .map(|s| Forest::build(s).unwrap_or_else(|e| panic!("{e}")))
        .collect();
    for (label, fo) in ["obj", "obj z-up", "gltf"].iter().zip(&forests) {
        assert!(fo.warnings.is_empty(), "{label}: {:?}", fo.warnings);
        let area: f64 = fo.leaves.iter().map(|l| l.area as f64).sum();
        assert!(
            (area / f.leaf_area - 1.0).abs() < 1e-4,
            "{label}: leaf area {area} vs the cards' {}",
            f.leaf_area
        );
        assert!(
            fo.leaves.len() >= f.cards,
            "{label}: {} leaves",
            fo.leaves.len()
        );
        assert!(
            !fo.species[0].bark_colour.is_empty(),
            "{label}: the bark is textured"
        );
    }
    for (a, b) in forests[0].leaves.iter().zip(&forests[1].leaves) {
        assert!(a.centre.distance(b.centre) < 1e-5 && (a.area - b.area).abs() < 1e-7);
    }
    assert_eq!(forests[0].leaves.len(), forests[1].leaves.len());
    let got = forests[2].leaf_optics[0];
    assert!(
        (got.reflectance - optics.reflectance).abs().max_element() < 1e-6
            && (got.transmittance - optics.transmittance)
                .abs()
                .max_element()
                < 1e-6,
        "the glTF's optics {got:?} vs the oak's {optics:?}"
    );

    let (a, b) = (render(&obj), render(&gltf));
    for c in [
        Component::Sun,
        Component::Sky,
        Component::Indirect,
        Component::Total,
    ] {
        let (x, y) = (a.get(c), b.get(c));
        let (mut d, mut n) = (0.0f64, 0.0f64);
        for (p, q) in x.iter().zip(y) {
            d += (*p - q).length_squared() as f64;
            n += p.length_squared() as f64;
        }
        let rel = (d / n.max(1e-30)).sqrt();
        println!("{c:?}: OBJ vs glTF relative RMSE {rel:.2e}");
        assert!(n > 0.0 && rel < 1e-4, "{c:?}: OBJ and glTF differ by {rel}");
    }
    // A card tree is a forest: light on the leaves, the bark and the ground.
    assert!(a
        .get(Component::Indirect)
        .iter()
        .any(|p| p.max_element() > 0.0));
}

/// Rasteriser against path tracer on a textured card tree, judged by what the procedural tree
/// it was written from meets (issue 16): one oak of 1,800 leaves, and the same oak as 200 cards
/// of 3 × 3 leaves with a textured bark (OBJ), each rendered by `render` and path traced (64 spp,
/// two seeds averaged) at 64 × 48. Per component (sun, sky, indirect) the card tree's relative
/// RMSE against its reference is at most 1.25 × the procedural tree's against its own, and its
/// mean ratio (render / reference) within 0.05 of the procedural tree's.
#[test]
fn a_card_tree_meets_what_the_procedural_tree_meets_against_the_path_tracer() {
    let dir = temp_dir("card-vs-reference");
    let leaves = "species.oak.leaves=1800".to_string();
    let base = Scene::default_forest(std::slice::from_ref(&leaves)).unwrap();
    let oak = base.species.iter().position(|s| s.name == "oak").unwrap();
    let forest = Forest::build(&base).unwrap();
    let bark = base.species[oak].bark_albedo;
    let obj = TreeFormats {
        obj: true,
        gltf: false,
    };
    write_tree(&forest, oak, "oak", 3, UpAxis::Y, obj, bark, &dir).unwrap();
    let (r, t) = (
        forest.leaf_optics[oak].reflectance,
        forest.leaf_optics[oak].transmittance,
    );
    let cards = one_tree(&format!(
        "[[species]]\nname = \"oak\"\nobj = {:?}\nbark_albedo = [{}, {}, {}]\n\
         leaf_reflectance = [{}, {}, {}]\nleaf_transmittance = [{}, {}, {}]\n",
        dir.join("oak.obj").display().to_string(),
        bark.x,
        bark.y,
        bark.z,
        r.x,
        r.y,
        r.z,
        t.x,
        t.y,
        t.z
    ));
    let text = sylva::scene::DEFAULT_SCENE;
    let oak_block = &text
        [text.find("[[species]]").unwrap()..text.find("[[species]]\nname = \"pine\"").unwrap()];
    let procedural = one_tree(oak_block);
    let mut v: Vec<String> = VIEW.iter().map(|s| s.to_string()).collect();
    v.push(leaves);
    let scores = |text: &str| {
        let scene =
            Scene::from_toml(text, "card vs reference", &dir, &v).unwrap_or_else(|e| panic!("{e}"));
        let fo = Forest::build(&scene).unwrap();
        let frame = render(&scene);
        let rs = sylva::reference::ReferenceScene::new(&scene, &fo).unwrap();
        let traced: Vec<_> = [1, 2]
            .map(|seed| {
                rs.render(&sylva::reference::ReferenceOptions {
                    spp: 64,
                    seed,
                    max_depth: 64,
                    progress: false,
                    sampler: sylva::reference::SamplerKind::Sobol,
                })
                .unwrap()
            })
            .into_iter()
            .collect();
        [Component::Sun, Component::Sky, Component::Indirect].map(|c| {
            let a = frame.get(c);
            let pick = |t: &sylva::reference::ReferenceImages| match c {
                Component::Sun => t.sun.clone(),
                Component::Sky => t.sky.clone(),
                _ => t.indirect.clone(),
            };
            let (r1, r2) = (pick(&traced[0]), pick(&traced[1]));
            let (mut d, mut n, mut sa, mut sr) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            for i in 0..a.len() {
                let rf = (r1[i] + r2[i]) * 0.5;
                d += (a[i] - rf).length_squared() as f64;
                n += rf.length_squared() as f64;
                sa += a[i].element_sum() as f64;
                sr += rf.element_sum() as f64;
            }
            ((d / n).sqrt(), sa / sr)
        })
    };
    let (p, k) = (scores(&procedural), scores(&cards));
    for (i, c) in ["sun", "sky", "indirect"].iter().enumerate() {
        println!(
            "{c}: procedural relative RMSE {:.4}, mean ratio {:.4}; cards {:.4}, {:.4}",
            p[i].0, p[i].1, k[i].0, k[i].1
        );
        assert!(
            k[i].0 <= 1.25 * p[i].0,
            "{c}: cards' relative RMSE {} vs procedural {}",
            k[i].0,
            p[i].0
        );
        assert!(
            (k[i].1 - p[i].1).abs() <= 0.05,
            "{c}: cards' mean ratio {} vs procedural {}",
            k[i].1,
            p[i].1
        );
    }
}
