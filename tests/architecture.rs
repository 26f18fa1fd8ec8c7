//! The module graph against its documented layers (docs/architecture.md "Layers"): every
//! `crate::…` path in a module of `src/` (outside comments) names a module of a lower layer.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The layer table of docs/architecture.md: module → layer.
fn documented_layers() -> BTreeMap<String, usize> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc =
        std::fs::read_to_string(root.join("docs/architecture.md")).expect("docs/architecture.md");
    let start = doc
        .find("<!-- layers")
        .expect("the layer table's start marker");
    let end = doc
        .find("<!-- /layers -->")
        .expect("the layer table's end marker");
    let mut layers = BTreeMap::new();
    for row in doc[start..end].lines().filter(|l| l.starts_with("| ")) {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let Ok(layer) = cells[1].parse::<usize>() else {
            continue; // the header
        };
        for module in cells[2].split(',') {
            let module = module.trim().trim_matches('`');
            assert!(
                layers.insert(module.to_string(), layer).is_none(),
                "`{module}` is listed twice"
            );
        }
    }
    layers
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("src/") {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file of `src/` belongs to (`None`: the crate root and the binary).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    (!matches!(name, "lib" | "main")).then(|| name.to_string())
}

/// Each `crate::name` in `line` before a `//` comment.
fn crate_paths(line: &str) -> Vec<String> {
    let code = line.split("//").next().unwrap_or("");
    code.match_indices("crate::")
        .map(|(i, m)| {
            code[i + m.len()..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect()
        })
        .collect()
}

#[test]
fn every_module_uses_only_the_layers_below_it() {
    let layers = documented_layers();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut upward = Vec::new();
    let mut modules = std::collections::BTreeSet::new();
    for file in &files {
        let Some(module) = module_of(&src, file) else {
            continue;
        };
        modules.insert(module.clone());
        let own = *layers
            .get(&module)
            .unwrap_or_else(|| panic!("`{module}` has no layer in docs/architecture.md"));
        let text = std::fs::read_to_string(file).expect("a source file");
        for (n, line) in text.lines().enumerate() {
            for used in crate_paths(line) {
                if used == module {
                    continue;
                }
                let Some(&theirs) = layers.get(&used) else {
                    panic!("{}:{}: `crate::{used}` has no layer", file.display(), n + 1);
                };
                if theirs >= own {
                    upward.push(format!(
                        "{}:{}: `{module}` (layer {own}) uses `{used}` (layer {theirs})",
                        file.display(),
                        n + 1
                    ));
                }
            }
        }
    }
    assert!(
        upward.is_empty(),
        "arrows that do not run down:\n{}",
        upward.join("\n")
    );
    // The table names the modules there are, no more.
    let listed: std::collections::BTreeSet<String> = layers.keys().cloned().collect();
    assert_eq!(
        listed, modules,
        "docs/architecture.md's layers against src/"
    );
}

/// The scan sees what it must: a path in code, not one in a comment.
#[test]
fn the_scan_reads_code_and_skips_comments() {
    assert_eq!(
        crate_paths("use crate::gpu::Buffer; // crate::view"),
        ["gpu"]
    );
    assert!(crate_paths("/// see [`crate::renderer`]").is_empty());
    assert_eq!(
        crate_paths("let x = crate::scene::A + crate::sky::B;"),
        ["scene", "sky"]
    );
}
