//! `sylva-export/1` round trip (issue 4): the exported OBJs hold exactly the triangles `render`
//! draws, and their leaf area (× the alpha texture's coverage for cut leaves) is the leaf cloud's.

use sylva::forest::Forest;
use sylva::scene::Scene;

#[test]
fn export_round_trip_keeps_triangles_and_leaf_area() {
    let scene = Scene::default_forest(&[
        "species.oak.leaves=600".into(),
        "species.pine.leaves=500".into(),
    ])
    .unwrap();
    let forest = Forest::build(&scene).unwrap();
    let dir = std::env::temp_dir().join(format!("sylva-export-{}", std::process::id()));
    let figures = sylva::export::export(&scene, &forest, &dir).expect("export");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("scene.json")).unwrap()).unwrap();
    assert_eq!(doc["format"], "sylva-export/1");
    assert!(doc["sky"]["kind"] == "equirect" && dir.join("sky.exr").exists());
    let (mut triangles, mut leaf_area) = (0usize, 0.0f64);
    for mesh in doc["meshes"].as_array().unwrap() {
        let file = dir.join(mesh["file"].as_str().unwrap());
        let (models, _) = tobj::load_obj(
            &file,
            &tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            },
        )
        .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let material = mesh["material"].as_str().unwrap();
        assert!(
            doc["materials"][material].is_object(),
            "mesh material {material} is described"
        );
        for m in models {
            let p = &m.mesh.positions;
            triangles += m.mesh.indices.len() / 3;
            if material.starts_with("leaf_") {
                for t in m.mesh.indices.chunks_exact(3) {
                    let v = |i: u32| {
                        glam::DVec3::new(
                            p[3 * i as usize] as f64,
                            p[3 * i as usize + 1] as f64,
                            p[3 * i as usize + 2] as f64,
                        )
                    };
                    leaf_area += 0.5 * (v(t[1]) - v(t[0])).cross(v(t[2]) - v(t[0])).length();
                }
                assert_eq!(
                    mesh["opacity"], "leaf_alpha.png",
                    "procedural leaves are alpha-cut"
                );
            }
        }
    }
    assert_eq!(
        triangles,
        forest.triangle_count(),
        "the exported triangles are the drawn ones"
    );
    assert_eq!(triangles, figures.triangles);
    let visible = leaf_area * forest.leaf_textures[0].coverage() as f64;
    let cloud: f64 = forest.leaves.iter().map(|l| l.area as f64).sum();
    assert!(
        (visible - cloud).abs() < 1e-4 * cloud,
        "exported leaf area {visible} (visible) vs leaf cloud {cloud}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The exported normals are the ones sylva shades with (docs/export.md): each bark vertex's `vn`
/// is its species' smooth normal carried by its tree's transform (`normalize(M⁻ᵀ n)`), unit
/// length; leaf and ground meshes carry none (their face normal is the shading normal).
#[test]
fn exported_normals_are_the_shading_normals() {
    let scene = Scene::default_forest(&[
        "species.oak.leaves=300".into(),
        "species.pine.leaves=300".into(),
        "forest.count=3".into(),
    ])
    .unwrap();
    let forest = Forest::build(&scene).unwrap();
    let dir = std::env::temp_dir().join(format!("sylva-export-normals-{}", std::process::id()));
    sylva::export::export(&scene, &forest, &dir).expect("export");
    let mut bark_meshes = 0;
    for (si, species) in scene.species.iter().enumerate() {
        let geo = &forest.species[si];
        let insts: Vec<_> = forest.instances_of(si).collect();
        let load = |name: &str| {
            let file = dir.join(name);
            let (models, _) = tobj::load_obj(&file, &tobj::LoadOptions::default())
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            models
        };
        if insts.is_empty() {
            continue;
        }
        for m in load(&format!("leaf_{}.obj", species.name)) {
            assert!(m.mesh.normals.is_empty(), "leaves carry no vn");
        }
        if geo.bark_indices.is_empty() {
            continue;
        }
        bark_meshes += 1;
        // The `vn` lines in file order (an OBJ loader keeps only the vertices faces use), one per
        // `v` line: every instance's copy of every species vertex.
        let file = dir.join(format!("bark_{}.obj", species.name));
        let text = std::fs::read_to_string(&file).unwrap();
        let normals: Vec<f64> = text
            .lines()
            .filter_map(|l| l.strip_prefix("vn "))
            .flat_map(|l| l.split_whitespace().map(|x| x.parse::<f64>().unwrap()))
            .collect();
        let positions = text.lines().filter(|l| l.starts_with("v ")).count();
        assert_eq!(positions, insts.len() * geo.vertices.len());
        assert!(
            load(&format!("bark_{}.obj", species.name))
                .iter()
                .all(|m| !m.mesh.normals.is_empty()),
            "a loader sees the bark's vn"
        );
        assert_eq!(normals.len(), 3 * insts.len() * geo.vertices.len());
        for (k, inst) in insts.iter().enumerate() {
            let to_world = inst.transform.matrix3.inverse().transpose();
            for (i, v) in geo.vertices.iter().enumerate() {
                let want = (to_world * glam::Vec3::from(v.normal).as_dvec3()).normalize();
                let at = 3 * (k * geo.vertices.len() + i);
                let got = glam::DVec3::new(normals[at], normals[at + 1], normals[at + 2]);
                assert!(
                    (got.length() - 1.0).abs() < 1e-5 && (got - want).length() < 1e-5,
                    "tree {k} vertex {i}: {got} vs {want}"
                );
            }
        }
    }
    assert!(bark_meshes >= 1, "the default species have bark");
    for m in {
        let file = dir.join("ground.obj");
        tobj::load_obj(&file, &tobj::LoadOptions::default())
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
            .0
    } {
        assert!(m.mesh.normals.is_empty(), "the ground carries no vn");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Leaf cards carry their textures out (docs/export.md): a default-forest oak beside an imported
/// card with an alpha map and a colour map — two textures, so two cut-out PNGs named by the
/// meshes (`opacity`), and the card's colours (`colour`) as the file gave them.
#[test]
fn exported_cards_carry_their_cut_out_and_colours() {
    let dir = std::env::temp_dir().join(format!("sylva-export-cards-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    image::RgbaImage::from_fn(4, 4, |x, y| {
        image::Rgba([
            60 * x as u8,
            40 * y as u8,
            200,
            if x + y < 4 { 255 } else { 0 },
        ])
    })
    .save(dir.join("card.png"))
    .unwrap();
    std::fs::write(
        dir.join("card.mtl"),
        "newmtl Cards\nKd 0.2 0.5 0.1\nmap_Kd card.png\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("card.obj"),
        "mtllib card.mtl\nusemtl Cards\nv -1 2 1\nv 1 2 1\nv 1 2 -1\nv -1 2 -1\n\
         vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
    )
    .unwrap();
    let text = "[[species]]\nname = \"oak\"\nshape = \"broadleaf\"\nleaves = 200\n\n\
                [[species]]\nname = \"card\"\nobj = \"card.obj\"\nleaf_material = \"Cards\"\n\n\
                [[tree]]\nspecies = \"oak\"\nposition = [0.0, 0.0, 0.0]\n\n\
                [[tree]]\nspecies = \"card\"\nposition = [5.0, 0.0, 0.0]\n";
    let scene = Scene::from_toml(text, "cards", &dir, &[]).unwrap_or_else(|e| panic!("{e}"));
    let forest = Forest::build(&scene).unwrap();
    assert_eq!(forest.leaf_textures.len(), 2);
    let out = dir.join("out");
    sylva::export::export(&scene, &forest, &out).expect("export");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scene.json")).unwrap()).unwrap();
    let mesh = |file: &str| {
        doc["meshes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["file"] == file)
            .unwrap_or_else(|| panic!("no mesh {file}"))
            .clone()
    };
    assert_eq!(mesh("leaf_oak.obj")["opacity"], "leaf_alpha.png");
    assert!(mesh("leaf_oak.obj").get("colour").is_none());
    let card = mesh("leaf_card.obj");
    assert_eq!(card["opacity"], "leaf_alpha_1.png");
    assert_eq!(card["colour"], "leaf_colour_1.png");
    let t = &forest.leaf_textures[1];
    let alpha = image::open(out.join("leaf_alpha_1.png"))
        .unwrap()
        .to_luma8();
    assert_eq!(alpha.as_raw(), &t.alpha);
    let colour = image::open(out.join("leaf_colour_1.png"))
        .unwrap()
        .to_rgb8();
    let want: Vec<u8> = t
        .colour
        .as_ref()
        .unwrap()
        .iter()
        .flatten()
        .copied()
        .collect();
    assert_eq!(colour.as_raw(), &want);
    // The card's texture is the forest's size (the oak's 128²), its source pixel (1, 2) intact.
    assert_eq!(t.size, 128);
    assert_eq!(colour.get_pixel(32 + 5, 64 + 5).0, [60, 80, 200]);
}
