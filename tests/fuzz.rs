//! Bounded fuzzing (issue 7 §2): the scene parser and the OBJ → leaf conversion never panic on
//! arbitrary input, and every rejection is one error naming the file. A few hundred cases each,
//! seconds in all; `PROPTEST_CASES=100000 cargo test --release --test fuzz` for a long run.
//! Failures proptest finds are kept in `tests/fuzz.proptest-regressions` and replayed first.

use proptest::prelude::*;
use std::path::Path;
use sylva::scene::Scene;

/// Every key of the scene file (docs/scene.md), as the parser itself lists them, so that random
/// documents reach the validator, not only the TOML parser — and a key added later is fuzzed
/// without anyone remembering to list it here.
static KEYS: std::sync::LazyLock<Vec<(&str, &str)>> = std::sync::LazyLock::new(|| {
    sylva::scene::scene_keys()
        .into_iter()
        .flat_map(|(table, keys)| keys.iter().map(move |&k| (table, k)))
        .collect()
});

/// `table.key` as `--set` addresses it: the first element of an array table.
fn set_key(table: &str, key: &str) -> String {
    match table {
        "species" | "tree" => format!("{table}.0.{key}"),
        _ => format!("{table}.{key}"),
    }
}

/// A TOML value of any shape: numbers at the extremes, NaN, strings, arrays of mixed length.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        prop_oneof![
            Just(0.0f64),
            Just(-1.0),
            Just(1e308),
            Just(-1e-308),
            Just(1e6),
            any::<f64>()
        ]
        .prop_map(|v| if v.is_nan() {
            "nan".to_string()
        } else if v.is_infinite() {
            if v > 0.0 {
                "inf".into()
            } else {
                "-inf".into()
            }
        } else {
            format!("{v:?}")
        }),
        any::<i64>().prop_map(|v| v.to_string()),
        "[a-z-]{0,12}".prop_map(|s| format!("\"{s}\"")),
        prop::collection::vec(-1e3f64..1e3, 0..5).prop_map(|v| format!("{v:?}")),
        Just("true".to_string()),
        Just("[\"oak\", \"nope\"]".to_string()),
    ]
}

fn document() -> impl Strategy<Value = String> {
    prop::collection::vec((0..KEYS.len(), value()), 0..12).prop_map(|entries| {
        let mut tables: std::collections::BTreeMap<&str, Vec<String>> = Default::default();
        for (k, v) in entries {
            let (t, key) = KEYS[k];
            tables.entry(t).or_default().push(format!("{key} = {v}"));
        }
        // One species (and one tree, when a tree key was drawn) that the drawn keys then change.
        let species = tables.remove("species").unwrap_or_default();
        let mut doc = format!(
            "[[species]]\nname = \"oak\"\ngenerator = \"procedural\"\nleaves = 10\nheight = 3.0\n{}\n",
            species.join("\n")
        );
        if let Some(tree) = tables.remove("tree") {
            doc += &format!("[[tree]]\nspecies = \"oak\"\n{}\n", tree.join("\n"));
        }
        for (t, lines) in tables {
            doc += &format!("[{t}]\n{}\n", lines.join("\n"));
        }
        doc
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn scene_parser_never_panics_on_bytes(text in ".{0,400}") {
        if let Err(e) = Scene::from_toml(&text, "fuzz.toml", Path::new("."), &[]) {
            prop_assert!(e.to_string().contains("fuzz.toml"), "error does not name the file: {e}");
        }
    }

    #[test]
    fn scene_validator_never_panics_on_values(doc in document(), set in prop::option::of((0..KEYS.len(), value()))) {
        let overrides: Vec<String> = set.into_iter().map(|(k, v)| format!("{}={v}", set_key(KEYS[k].0, KEYS[k].1))).collect();
        match Scene::from_toml(&doc, "fuzz.toml", Path::new("."), &overrides) {
            Ok(s) => {
                // Whatever validates is finite and in range.
                prop_assert!(s.camera.width > 0 && s.camera.height > 0);
                prop_assert!(s.camera.eye.is_finite() && s.camera.vfov_deg.is_finite());
                prop_assert!((s.camera.eye - s.camera.target).length() > 0.0);
            }
            Err(e) => prop_assert!(e.to_string().contains("fuzz.toml"), "error does not name the file: {e}"),
        }
    }
}

/// OBJ text: vertices (some not numbers), faces with random, negative, huge or missing indices,
/// texture/normal references, materials switching between the leaf material and others.
fn obj_text() -> impl Strategy<Value = String> {
    let line = prop_oneof![
        (-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0)
            .prop_map(|(x, y, z)| format!("v {x} {y} {z}")),
        Just("v 1 nan 2".to_string()),
        Just("v 1 2".to_string()),
        (0.0f64..1.0, 0.0f64..1.0).prop_map(|(u, v)| format!("vt {u} {v}")),
        (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0).prop_map(|(x, y, z)| format!("vn {x} {y} {z}")),
        prop::collection::vec(-12i64..40, 1..6).prop_map(|ix| format!(
            "f {}",
            ix.iter()
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        )),
        (1i64..10, 1i64..10, 1i64..10)
            .prop_map(|(a, b, c)| format!("f {a}/{b}/{c} {b}//{a} {c}/{a}")),
        Just("f 1 2 99999999999".to_string()),
        Just("usemtl Leaves".to_string()),
        Just("usemtl Bark".to_string()),
        Just("o thing".to_string()),
        "[ -~]{0,20}",
    ];
    prop::collection::vec(line, 0..40)
        .prop_map(|lines| format!("mtllib m.mtl\n{}\n", lines.join("\n")))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn obj_to_leaves_never_panics(text in obj_text()) {
        let dir = std::env::temp_dir().join(format!("sylva-fuzz-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("m.mtl"), "newmtl Leaves\nKd 0.2 0.5 0.1\nnewmtl Bark\nKd 0.3 0.2 0.1\n").unwrap();
        let path = dir.join("t.obj");
        std::fs::write(&path, &text).unwrap();
        let mut warnings = Vec::new();
        let leaves = sylva::scene::LeafMaterials::named("Leaves");
        match sylva::forest::obj::load(
            &path,
            &leaves,
            1.0,
            sylva::scene::UpAxis::Y,
            0.5,
            &mut warnings,
        ) {
            Ok(g) => {
                // Every leaf is finite with a positive area, and indices stay in range.
                for l in &g.leaves {
                    prop_assert!(l.area > 0.0 && l.area.is_finite() && l.centre.is_finite() && l.normal.is_finite());
                }
                let n = g.vertices.len() as u32;
                prop_assert!(g.leaf_indices.iter().chain(&g.bark_indices).all(|&i| i < n));
            }
            Err(e) => prop_assert!(e.to_string().contains("t.obj"), "error does not name the file: {e}"),
        }
    }
}

#[test]
fn the_fuzzed_keys_are_every_key_the_parser_accepts() {
    for key in [
        ("indirect", "near"),
        ("indirect", "opening"),
        ("indirect", "ground"),
        ("indirect", "bark"),
        ("indirect", "ground_sigma"),
        ("render", "supersample"),
        ("sky", "rotation_deg"),
        ("species", "leaf_size"),
        ("tree", "position"),
    ] {
        assert!(KEYS.contains(&key), "{key:?} is not fuzzed");
    }
}
