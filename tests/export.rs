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
    let visible = leaf_area * forest.leaf_texture.coverage() as f64;
    let cloud: f64 = forest.leaves.iter().map(|l| l.area as f64).sum();
    assert!(
        (visible - cloud).abs() < 1e-4 * cloud,
        "exported leaf area {visible} (visible) vs leaf cloud {cloud}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
