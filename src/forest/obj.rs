//! Species from Wavefront OBJ files: leaves are the triangles of the leaf materials.
//!
//! The file is read with `tobj` (triangulated, one index per vertex). Each triangle's material is
//! the name, in the `.mtl` library, of its mesh's `usemtl`; when the library is missing or fails to
//! load, no triangle has a known material (and, no leaf material being known, loading fails with
//! a message that says so).
//!
//! - **Which materials are leaves** ([`LeafMaterials`], docs/scene.md `species.leaf_material`):
//!   those whose name matches one of the given patterns (`*` for any run of characters, letter
//!   case ignored), or, with no pattern given, those with an alpha map (`map_d`): what tree tools
//!   export for leaf cards. When no triangle uses a leaf material the error lists the materials
//!   found (and which have an alpha map).
//! - **Leaf cards.** A leaf material's alpha — its `map_d` (the image's alpha channel, or its
//!   luminance without one), else the alpha channel of its `map_Kd` — cuts its leaves where it
//!   is below the cutoff (`species.alpha_cutoff`, 0.5): [`LeafTexture::from_image`], with the
//!   texture paths relative to the OBJ's directory and the OBJ's `vt` turned to the textures'
//!   rows (`v → 1 − v`); its `map_Kd` colours pattern the leaf's optics. A leaf then carries
//!   only its opaque area, at that part's centroid ([`LeafTexture::triangle_coverage`]).
//! - **Leaves.** Leaf triangles are grouped into leaves: a leaf is a
//!   connected patch of such triangles, two triangles being connected when they share a vertex
//!   *position* (vertices with bit-identical coordinates are merged first, so a leaf whose faces
//!   repeat their `v` lines is still one leaf). A leaf's centre is the area-weighted centroid of
//!   its triangles, its normal the normalised area-weighted sum of their normals (the largest
//!   triangle's normal when that sum nearly cancels), its area the sum of their areas; all its
//!   vertices carry the leaf's flat normal and index. Degenerate leaf triangles (area below
//!   `1e-12` m², or not finite) are skipped with one warning.
//! - **Bark.** Every other triangle, shaded with the file's normals where it has usable ones and
//!   with its face normal otherwise.
//!
//! Positions are multiplied by `scale`, and a Z-up file ([`UpAxis::Z`]) is turned to sylva's Y
//! up: `(x, y, z) → (x, z, −y)`, normals alike.

use super::mesh::{self, BarkTriangle, Gathered, LeafTriangle};
use super::{AlphaSource, ForestError, LeafTexture, SpeciesGeometry};
use crate::scene::{LeafMaterials, UpAxis};
use glam::DVec3;
use std::collections::HashMap;
use std::path::Path;

/// Loads an OBJ species (see the module documentation). Never panics on bad input: every
/// problem is a [`ForestError::Obj`] naming the file and what is wrong with it.
pub fn load(
    path: &Path,
    leaf_material: &LeafMaterials,
    scale: f64,
    up: UpAxis,
    alpha_cutoff: f64,
    warnings: &mut Vec<String>,
) -> Result<SpeciesGeometry, ForestError> {
    let file = path.display().to_string();
    let fail = |message: String| ForestError::Obj {
        file: file.clone(),
        message,
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(fail(format!("scale {scale} must be positive and finite")));
    }
    match std::fs::metadata(path) {
        Err(e) => return Err(fail(format!("cannot read the OBJ file: {e}"))),
        Ok(m) if m.is_dir() => {
            return Err(fail("is a directory, not an OBJ file".into()));
        }
        Ok(_) => {}
    }

    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let loaded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        tobj::load_obj(path, &options)
    }));
    let (models, materials) = match loaded {
        Err(_) => return Err(fail("the OBJ parser failed on this file".into())),
        Ok(Err(e)) => return Err(fail(describe(e))),
        Ok(Ok(x)) => x,
    };
    let (materials, mtl_error) = match materials {
        Ok(m) => (m, None),
        Err(e) => (Vec::new(), Some(e)),
    };

    // Gather every mesh into global arrays; triangles index them.
    let mut mesh = Gathered::default();
    let mut leaf_tris: Vec<LeafTriangle> = Vec::new();
    let mut bark_tris: Vec<BarkTriangle> = Vec::new();
    // Per material (by index): its alpha texture, once loaded.
    let mut textures: Vec<LeafTexture> = Vec::new();
    let mut material_texture: HashMap<usize, Option<u32>> = HashMap::new();
    let dir = path.parent().unwrap_or(Path::new("."));
    for model in &models {
        let m = &model.mesh;
        let name = &model.name;
        let (offset, n, has_uvs) = gather_vertices(&mut mesh, m, name, scale, up).map_err(&fail)?;
        if m.indices.len() % 3 != 0 {
            return Err(fail(format!(
                "object `{name}`: a face has fewer than 3 vertices"
            )));
        }
        let material = m.material_id.and_then(|id| materials.get(id));
        let is_leaf = material
            .is_some_and(|mat| leaf_material.matches(&mat.name, mat.dissolve_texture.is_some()));
        // A leaf's texture cuts and colours it, a bark's `map_Kd` colours it (docs/assets.md
        // "Leaf cards", "Bark textures").
        let texture = match (m.material_id, material) {
            (Some(id), Some(mat)) if is_leaf || mat.diffuse_texture.is_some() => {
                let t = match material_texture.get(&id) {
                    Some(t) => *t,
                    None => {
                        let t = match is_leaf {
                            true => leaf_texture(mat, dir, alpha_cutoff, &mut textures),
                            false => bark_texture(mat, dir, &mut textures),
                        }
                        .map_err(&fail)?;
                        material_texture.insert(id, t);
                        t
                    }
                };
                // (Every object of a textured material needs its coordinates, not only the
                // first that loaded the texture.)
                if t.is_some() && !has_uvs {
                    return Err(fail(format!(
                        "object `{name}`: {} material `{}` has a texture but the object has \
                         no texture coordinates (`vt`)",
                        if is_leaf { "leaf" } else { "bark" },
                        mat.name
                    )));
                }
                t
            }
            _ => None,
        };
        let tris = mesh::triangles(&m.indices, offset, n, false)
            .map_err(|e| fail(format!("object `{name}`: {e}")))?;
        for corners in tris {
            if is_leaf {
                leaf_tris.push(LeafTriangle { corners, texture });
            } else {
                bark_tris.push(BarkTriangle { corners, texture });
            }
        }
    }

    if leaf_tris.is_empty() && bark_tris.is_empty() {
        return Err(fail("empty mesh: the file has no triangles".into()));
    }
    if leaf_tris.is_empty() {
        let found = leaf_materials_found(&materials, mtl_error.as_ref());
        return Err(fail(mesh::no_leaves(leaf_material, &found)));
    }

    mesh::species(&mesh, &leaf_tris, textures, &bark_tris, &file, warnings).map_err(fail)
}

/// Appends object `name`'s vertices to `mesh` (scaled, turned to Y up, its normals and uvs
/// when it has them for every vertex): their first index, their count and whether they have uvs.
fn gather_vertices(
    mesh: &mut Gathered,
    m: &tobj::Mesh,
    name: &str,
    scale: f64,
    up: UpAxis,
) -> Result<(usize, usize, bool), String> {
    if !m.positions.len().is_multiple_of(3) {
        return Err(format!(
            "object `{name}`: malformed vertex data ({} coordinates)",
            m.positions.len()
        ));
    }
    let n = m.positions.len() / 3;
    let offset = mesh.positions.len();
    let has_normals = m.normals.len() == m.positions.len();
    let has_uvs = m.texcoords.len() == 2 * n;
    for k in 0..n {
        let raw = [
            m.positions[3 * k],
            m.positions[3 * k + 1],
            m.positions[3 * k + 2],
        ];
        if !raw.iter().all(|x| x.is_finite()) {
            return Err(format!(
                "object `{name}`: vertex {} has a non-finite coordinate ({}, {}, {})",
                k + 1,
                raw[0],
                raw[1],
                raw[2]
            ));
        }
        let p = up.to_y_up(DVec3::new(raw[0] as f64, raw[1] as f64, raw[2] as f64) * scale);
        if !p.is_finite() {
            return Err(format!(
                "object `{name}`: vertex {} is not finite once scaled by {scale}",
                k + 1
            ));
        }
        mesh.positions.push(p);
        mesh.keys.push(raw.map(|x| (x + 0.0).to_bits()));
        mesh.normals.push(if has_normals {
            up.to_y_up(DVec3::new(
                m.normals[3 * k] as f64,
                m.normals[3 * k + 1] as f64,
                m.normals[3 * k + 2] as f64,
            ))
            .try_normalize()
        } else {
            None
        });
        // OBJ's v runs up the image, the textures' rows down it (LeafTexture).
        mesh.uvs.push(if has_uvs {
            [m.texcoords[2 * k], 1.0 - m.texcoords[2 * k + 1]]
        } else {
            [0.0, 0.0]
        });
    }
    Ok((offset, n, has_uvs))
}

/// The materials a file without leaves offers, for the error that says so.
fn leaf_materials_found(
    materials: &[tobj::Material],
    mtl_error: Option<&tobj::LoadError>,
) -> String {
    if materials.is_empty() {
        match mtl_error {
            Some(e) => format!(
                "none, because its material library could not be loaded ({})",
                describe(*e)
            ),
            None => "none (the file names no .mtl material library)".into(),
        }
    } else {
        materials
            .iter()
            .map(|m| match &m.dissolve_texture {
                Some(a) => format!("`{}` (alpha map `{a}`)", m.name),
                None => format!("`{}`", m.name),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The texture of leaf material `mat` (docs/assets.md "Leaf cards"): its alpha from its `map_d`
/// (the image's alpha, or its luminance when it has none), else from the alpha channel of its
/// `map_Kd` (opaque when that image has none); its colour from its `map_Kd`. `None` without
/// either map. Texture paths are relative to the OBJ file's directory; a texture that is missing
/// or not an image is an error naming it.
fn leaf_texture(
    mat: &tobj::Material,
    dir: &Path,
    cutoff: f64,
    textures: &mut Vec<LeafTexture>,
) -> Result<Option<u32>, String> {
    let what = format!("leaf material `{}`", mat.name);
    let open = |key: &str, name: &str| open_texture(dir, &what, key, name);
    let colour = match &mat.diffuse_texture {
        Some(kd) => Some(open("map_Kd", kd)?),
        None => None,
    };
    let mask = match (&mat.dissolve_texture, &colour) {
        (Some(d), _) => {
            LeafTexture::from_image(&open("map_d", d)?, AlphaSource::AlphaOrLuminance, cutoff)
        }
        (None, Some(kd)) => Some(
            LeafTexture::from_image(kd, AlphaSource::Alpha, cutoff)
                .unwrap_or_else(|| LeafTexture::solid_for(kd)),
        ),
        (None, None) => None,
    };
    Ok(mask.map(|m| {
        textures.push(match &colour {
            Some(kd) => m.with_colour(kd),
            None => m,
        });
        textures.len() as u32 - 1
    }))
}

/// The colour texture of bark material `mat` (docs/assets.md "Bark textures"): its `map_Kd`,
/// opaque everywhere (bark is never cut); `None` without one.
fn bark_texture(
    mat: &tobj::Material,
    dir: &Path,
    textures: &mut Vec<LeafTexture>,
) -> Result<Option<u32>, String> {
    let Some(kd) = &mat.diffuse_texture else {
        return Ok(None);
    };
    let image = open_texture(dir, &format!("bark material `{}`", mat.name), "map_Kd", kd)?;
    textures.push(LeafTexture::solid_for(&image).with_colour(&image));
    Ok(Some(textures.len() as u32 - 1))
}

/// Opens texture `name` of a material (`what`, e.g. "leaf material `Leaves`") from `key`
/// (`map_Kd`, `map_d`), relative to `dir`; the error names the material, the key and the file.
fn open_texture(
    dir: &Path,
    what: &str,
    key: &str,
    name: &str,
) -> Result<image::DynamicImage, String> {
    // `map_d -clamp on leaf.png`: the file is the last word after the options.
    let file = if name.trim_start().starts_with('-') {
        name.split_whitespace().last().unwrap_or(name)
    } else {
        name.trim()
    };
    let full = dir.join(file);
    image::open(&full).map_err(|e| {
        format!(
            "{what}: `{key} {file}` ({}): {}",
            full.display(),
            match e {
                image::ImageError::IoError(e) => format!("cannot read the texture: {e}"),
                e => format!("not an image sylva reads: {e}"),
            }
        )
    })
}

/// Human words for a `tobj` error.
fn describe(e: tobj::LoadError) -> String {
    use tobj::LoadError as E;
    match e {
        E::OpenFileFailed => "cannot open the file".into(),
        E::ReadError => "read error".into(),
        E::FaceVertexOutOfBounds => "a face's vertex index is out of range".into(),
        E::FaceTexCoordOutOfBounds => "a face's texture-coordinate index is out of range".into(),
        E::FaceNormalOutOfBounds => "a face's normal index is out of range".into(),
        E::FaceColorOutOfBounds => "a face's vertex-colour index is out of range".into(),
        other => format!("parse error: {other}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::BARK;
    use glam::Vec3;
    use std::path::PathBuf;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A fresh folder under the system temp dir holding the given files.
    fn write(files: &[(&str, &str)]) -> PathBuf {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "sylva-obj-test-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, text) in files {
            std::fs::write(dir.join(name), text).unwrap();
        }
        dir
    }

    const MTL: &str = "newmtl bark\nKd 0.3 0.2 0.1\nnewmtl leaf\nKd 0.1 0.5 0.1\n";

    /// A 0.2 × 1 × 0.2 bark box (CCW outward) and two leaves: a 1 × 1 square facing +Z centred
    /// at (0.5, 2.5, 0) and a 2 × 0.75 rectangle facing +Y centred at (6, 1, 0.375).
    const TREE: &str = "mtllib tree.mtl
o trunk
usemtl bark
v -0.1 0 -0.1
v 0.1 0 -0.1
v 0.1 0 0.1
v -0.1 0 0.1
v -0.1 1 -0.1
v 0.1 1 -0.1
v 0.1 1 0.1
v -0.1 1 0.1
f 1 2 3 4
f 5 8 7 6
f 4 3 7 8
f 1 5 6 2
f 2 6 7 3
f 1 4 8 5
o leaves
usemtl leaf
v 0 2 0
v 1 2 0
v 1 3 0
v 0 3 0
f 9 10 11 12
v 5 1 0
v 5 1 0.75
v 7 1 0.75
v 7 1 0
f 13 14 15 16
";

    /// `obj` as `name` beside the shared `tree.mtl`, loaded at scale 1: its geometry and
    /// warnings.
    fn load_with_tree_mtl(name: &str, obj: &str) -> (SpeciesGeometry, Vec<String>) {
        let dir = write(&[(name, obj), ("tree.mtl", MTL)]);
        load_ok(&dir, name, 1.0)
    }

    fn load_ok(dir: &Path, name: &str, scale: f64) -> (SpeciesGeometry, Vec<String>) {
        let mut w = Vec::new();
        let g = load(&dir.join(name), &leaf(), scale, UpAxis::Y, 0.5, &mut w)
            .unwrap_or_else(|e| panic!("{e}"));
        (g, w)
    }

    fn load_err(dir: &Path, name: &str) -> String {
        let mut w = Vec::new();
        match load(&dir.join(name), &leaf(), 1.0, UpAxis::Y, 0.5, &mut w) {
            Err(e @ ForestError::Obj { .. }) => {
                let text = e.to_string();
                assert!(text.contains(name), "{text}");
                text
            }
            other => panic!("expected an OBJ error, got {other:?}"),
        }
    }

    /// `dir/name` loaded at scale 1, Y up, with `leaves` and the alpha cut-off `cutoff`.
    fn load_as(
        dir: &Path,
        name: &str,
        leaves: &LeafMaterials,
        cutoff: f64,
        w: &mut Vec<String>,
    ) -> Result<SpeciesGeometry, ForestError> {
        load(&dir.join(name), leaves, 1.0, UpAxis::Y, cutoff, w)
    }

    fn leaf() -> LeafMaterials {
        LeafMaterials::named("leaf")
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        a.distance(b) < 1e-5
    }

    #[test]
    fn two_leaves_and_a_box() {
        let dir = write(&[("tree.obj", TREE), ("tree.mtl", MTL)]);
        let (g, warnings) = load_ok(&dir, "tree.obj", 1.0);
        assert!(warnings.is_empty(), "{warnings:?}");
        assert!(!g.alpha_tested());
        assert_eq!(g.bark_indices.len(), 36);
        assert_eq!(g.leaf_indices.len(), 12);
        assert_eq!(g.leaves.len(), 2);
        let (a, b) = (g.leaves[0], g.leaves[1]);
        assert!((a.area - 1.0).abs() < 1e-6);
        assert!(close(a.centre, Vec3::new(0.5, 2.5, 0.0)));
        assert!(close(a.normal, Vec3::Z));
        assert!((b.area - 1.5).abs() < 1e-6);
        assert!(close(b.centre, Vec3::new(6.0, 1.0, 0.375)));
        assert!(close(b.normal, Vec3::Y));
        // Leaf vertices carry their leaf's index and flat normal.
        for &i in &g.leaf_indices {
            let v = g.vertices[i as usize];
            assert!(v.leaf < 2);
            assert_eq!(Vec3::from(v.normal), g.leaves[v.leaf as usize].normal);
        }
        // Bark gets outward face normals (the file has none).
        let centre = Vec3::new(0.0, 0.5, 0.0);
        for &i in &g.bark_indices {
            let v = g.vertices[i as usize];
            assert_eq!(v.leaf, BARK);
            let n = Vec3::from(v.normal);
            assert!((n.length() - 1.0).abs() < 1e-6);
            assert!(n.dot(Vec3::from(v.position) - centre) > 0.0);
        }
    }

    #[test]
    fn scale_applies_to_positions_and_areas() {
        let dir = write(&[("tree.obj", TREE), ("tree.mtl", MTL)]);
        let (g, _) = load_ok(&dir, "tree.obj", 2.0);
        assert!((g.leaves[0].area - 4.0).abs() < 1e-5);
        assert!((g.leaves[1].area - 6.0).abs() < 1e-5);
        assert!(close(g.leaves[1].centre, Vec3::new(12.0, 2.0, 0.75)));
        let top = g
            .vertices
            .iter()
            .map(|v| v.position[1])
            .fold(f32::MIN, f32::max);
        assert!((top - 6.0).abs() < 1e-5);
    }

    #[test]
    fn leaves_connect_through_equal_positions_and_normals_are_area_weighted() {
        // One leaf folded along x = 1: a 1 × 1 square facing +Z and a 2 × 1 rectangle facing +X
        // (separate `v` lines at the shared edge), plus a lone triangle elsewhere.
        let obj = "mtllib tree.mtl
usemtl leaf
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
f 1 2 3 4
v 1 0 0
v 1 0 -2
v 1 1 -2
v 1 1 0
f 5 6 7 8
v 10 0 0
v 11 0 0
v 10 1 0
f 9 10 11
";
        let (g, _) = load_with_tree_mtl("fold.obj", obj);
        assert_eq!(g.leaves.len(), 2);
        let l = g.leaves[0];
        assert!((l.area - 3.0).abs() < 1e-6);
        assert!(
            close(l.normal, Vec3::new(2.0, 0.0, 1.0).normalize()),
            "{:?}",
            l.normal
        );
        // Area-weighted centroid: (1·(0.5, 0.5, 0) + 2·(1, 0.5, −1)) / 3.
        assert!(
            close(l.centre, Vec3::new(2.5 / 3.0, 0.5, -2.0 / 3.0)),
            "{:?}",
            l.centre
        );
        // The shared edge's positions are emitted once.
        assert_eq!(g.vertices.iter().filter(|v| v.leaf == 0).count(), 6);
        assert!((g.leaves[1].area - 0.5).abs() < 1e-6);
        assert!(g.bark_indices.is_empty());
    }

    #[test]
    fn cancelling_normals_use_the_largest_triangle() {
        // The same triangle twice, wound both ways: the normals cancel, so the leaf takes the
        // (first) largest triangle's normal.
        let obj = "mtllib tree.mtl
usemtl leaf
v 0 0 0
v 1 0 0
v 0 1 0
f 1 2 3
f 1 3 2
";
        let (g, _) = load_with_tree_mtl("flat.obj", obj);
        assert_eq!(g.leaves.len(), 1);
        let n = g.leaves[0].normal;
        assert!((n.length() - 1.0).abs() < 1e-6);
        assert!(close(n, Vec3::Z), "{n:?}");
        assert!((g.leaves[0].area - 1.0).abs() < 1e-6);
    }

    #[test]
    fn bark_uses_file_normals() {
        let obj = "mtllib tree.mtl
usemtl bark
v 0 0 0
v 1 0 0
v 0 1 0
vn 0 0 5
f 1//1 2//1 3//1
usemtl leaf
v 0 0 1
v 1 0 1
v 0 1 1
f 4 5 6
";
        let (g, _) = load_with_tree_mtl("n.obj", obj);
        assert_eq!(g.bark_indices.len(), 3);
        for &i in &g.bark_indices {
            assert_eq!(g.vertices[i as usize].normal, [0.0, 0.0, 1.0]);
        }
    }

    #[test]
    fn degenerate_leaf_triangles_are_skipped_with_a_warning() {
        let obj = "mtllib tree.mtl
usemtl leaf
v 0 0 0
v 1 0 0
v 0 1 0
f 1 2 3
v 5 0 0
v 6 0 0
v 7 0 0
f 4 5 6
v 8 0 0
f 7 7 7
";
        let (g, warnings) = load_with_tree_mtl("degen.obj", obj);
        assert_eq!(g.leaves.len(), 1);
        assert_eq!(g.leaf_indices.len(), 3);
        assert_eq!(warnings.len(), 1);
        assert!(
            warnings[0].contains("skipped 2 degenerate"),
            "{}",
            warnings[0]
        );
        assert!(warnings[0].contains("degen.obj"), "{}", warnings[0]);
    }

    #[test]
    fn all_degenerate_is_an_error() {
        let obj = "mtllib tree.mtl\nusemtl leaf\nv 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n";
        let dir = write(&[("d.obj", obj), ("tree.mtl", MTL)]);
        assert!(load_err(&dir, "d.obj").contains("degenerate"));
    }

    #[test]
    fn errors_name_the_problem() {
        let dir = write(&[
            ("tree.mtl", MTL),
            ("bad.obj", "v 1 2 x\n"),
            ("empty.obj", "# nothing here\nv 0 0 0\n"),
            ("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n"),
            (
                "nan.obj",
                "mtllib tree.mtl\nusemtl leaf\nv nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            ),
            (
                "huge.obj",
                "mtllib tree.mtl\nusemtl leaf\nv 1e39 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            ),
            (
                "bark.obj",
                "mtllib tree.mtl\nusemtl bark\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            ),
            (
                "nomtl.obj",
                "usemtl leaf\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            ),
            (
                "lostmtl.obj",
                "mtllib gone.mtl\nusemtl leaf\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            ),
        ]);
        assert!(load_err(&dir, "missing.obj").contains("cannot read"));
        assert!(load_err(&dir, "bad.obj").contains("parse"));
        assert!(load_err(&dir, "empty.obj").contains("no triangles"));
        assert!(load_err(&dir, "range.obj").contains("out of range"));
        assert!(load_err(&dir, "nan.obj").contains("non-finite"));
        assert!(load_err(&dir, "huge.obj").contains("non-finite"));
        let e = load_err(&dir, "bark.obj");
        assert!(e.contains("`leaf`") && e.contains("`bark`"), "{e}");
        let e = load_err(&dir, "nomtl.obj");
        assert!(e.contains("`leaf`") && e.contains("no .mtl"), "{e}");
        let e = load_err(&dir, "lostmtl.obj");
        assert!(
            e.contains("`leaf`") && e.contains("could not be loaded"),
            "{e}"
        );
        // A directory and a bad scale.
        let mut w = Vec::new();
        assert!(load(&dir, &leaf(), 1.0, UpAxis::Y, 0.5, &mut w).is_err());
        assert!(load(
            &dir.join("bark.obj"),
            &leaf(),
            f64::NAN,
            UpAxis::Y,
            0.5,
            &mut w
        )
        .is_err());
        assert!(w.is_empty());
    }

    /// Tree tools name their materials their own way: a list of patterns (`*`, any case) picks
    /// every leaf material, and each one's triangles become leaves.
    #[test]
    fn leaf_materials_are_chosen_by_name_patterns() {
        let mtl = "newmtl Bark_Oak\nKd 0.3 0.2 0.1\nnewmtl Leaves_Oak\nKd 0.1 0.5 0.1\nnewmtl leaf.001\nKd 0.1 0.5 0.1\n";
        let obj = TREE
            .replace("mtllib tree.mtl", "mtllib named.mtl")
            .replace("usemtl bark", "usemtl Bark_Oak")
            .replacen("usemtl leaf", "usemtl Leaves_Oak", 1)
            .replace("v 5 1 0\n", "usemtl leaf.001\nv 5 1 0\n");
        let dir = write(&[("named.mtl", mtl), ("named.obj", &obj)]);
        let mut w = Vec::new();
        let both = LeafMaterials::Named(vec!["leaves*".into(), "LEAF.*".into()]);
        let g = load_as(&dir, "named.obj", &both, 0.5, &mut w).unwrap();
        assert_eq!(g.leaves.len(), 2);
        let one = LeafMaterials::named("*oak");
        let g = load_as(&dir, "named.obj", &one, 0.5, &mut w).unwrap();
        // `Bark_Oak` matches too: its box (connected: one leaf) and the `Leaves_Oak` square.
        assert_eq!(g.leaves.len(), 2);
        assert!(
            g.bark_indices.len() == 6,
            "only the leaf.001 rectangle stays bark"
        );
        let none = LeafMaterials::named("needles*");
        let e = load(&dir.join("named.obj"), &none, 1.0, UpAxis::Y, 0.5, &mut w)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`needles*`") && e.contains("`Leaves_Oak`") && e.contains("`leaf.001`"),
            "{e}"
        );
        assert!(w.is_empty(), "{w:?}");
    }

    /// With no name given, the materials with an alpha map are the leaves (leaf cards); with
    /// none, the error lists the materials and says how to name them.
    #[test]
    fn without_a_name_the_alpha_mapped_materials_are_leaves() {
        let mtl =
            "newmtl bark\nKd 0.3 0.2 0.1\nnewmtl cards\nKd 0.1 0.5 0.1\nmap_d cards_alpha.png\n";
        let obj = CARD.replace("card.mtl", "cards.mtl");
        let plain = TREE.replace("tree.mtl", "plain.mtl");
        let dir = write(&[
            ("cards.mtl", mtl),
            ("cards.obj", &obj),
            ("plain.mtl", MTL),
            ("plain.obj", &plain),
        ]);
        write_alpha(&dir.join("cards_alpha.png"), 4, |x, _| x < 1);
        let mut w = Vec::new();
        let g = load_as(&dir, "cards.obj", &LeafMaterials::AlphaMapped, 0.5, &mut w).unwrap();
        assert_eq!(g.leaves.len(), 1);
        assert!(g.alpha_tested());
        assert!(w.is_empty(), "{w:?}");
        let e = load_as(&dir, "plain.obj", &LeafMaterials::AlphaMapped, 0.5, &mut w)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("plain.obj")
                && e.contains("alpha map")
                && e.contains("`leaf`")
                && e.contains("species.leaf_material"),
            "{e}"
        );
    }

    /// One 2 m × 1 m card (a quad with texture coordinates) of material `card`, `map_d card.png`.
    const CARD: &str = "mtllib card.mtl
o card
usemtl cards
v 0 1 0
v 2 1 0
v 2 2 0
v 0 2 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
f 1/1 2/2 3/3 4/4
";

    /// A grey PNG of `n × n` pixels, white (opaque) where `opaque(x, y)` (y = 0 the top row).
    fn write_alpha(path: &Path, n: u32, opaque: impl Fn(u32, u32) -> bool) {
        image::GrayImage::from_fn(n, n, |x, y| {
            image::Luma([if opaque(x, y) { 255 } else { 0 }])
        })
        .save(path)
        .unwrap();
    }

    /// A card's leaf carries the opaque part of its area, centred on that part; the texture's
    /// rows run down the image while the OBJ's `v` runs up; the cutoff applies.
    #[test]
    fn a_cards_leaf_is_its_opaque_part() {
        let mtl = "newmtl cards\nKd 0.1 0.5 0.1\nmap_d card.png\n";
        let dir = write(&[("card.mtl", mtl), ("card.obj", CARD)]);
        // The image's top quarter of rows opaque: the card's top (v near 1, y = 2 m).
        write_alpha(&dir.join("card.png"), 8, |_, y| y < 2);
        let mut w = Vec::new();
        let g = load_as(&dir, "card.obj", &leaf_cards(), 0.5, &mut w).unwrap();
        assert_eq!(g.leaves.len(), 1);
        let l = g.leaves[0];
        assert!((l.area - 0.5).abs() < 1e-5, "area {}", l.area);
        assert!((l.centre.y - 1.875).abs() < 1e-5, "centre {}", l.centre);
        assert!((l.centre.x - 1.0).abs() < 1e-5, "centre {}", l.centre);
        assert_eq!(g.textures.len(), 1);
        assert_eq!(g.leaf_alpha.len(), 1);
        assert_eq!(g.leaf_triangle_texture(0), Some(0));
        // A grey image at half: 128/255 ≥ 0.5 is opaque; at cutoff 0.6 it is not.
        image::GrayImage::from_pixel(4, 4, image::Luma([128]))
            .save(dir.join("card.png"))
            .unwrap();
        let g = load_as(&dir, "card.obj", &leaf_cards(), 0.5, &mut w).unwrap();
        assert!((g.leaves[0].area - 2.0).abs() < 1e-4);
        let g = load_as(&dir, "card.obj", &leaf_cards(), 0.6, &mut w).unwrap();
        assert_eq!(g.leaves[0].area, 0.0);
    }

    fn leaf_cards() -> LeafMaterials {
        LeafMaterials::named("cards")
    }

    /// A bark material's `map_Kd` colours its triangles (one run, an opaque texture with
    /// colours; docs/assets.md "Bark textures"); a missing bark texture and textured bark
    /// without `vt` are errors naming the OBJ, the material and the texture.
    #[test]
    fn bark_textures_colour_the_bark() {
        let mtl = "newmtl cards\nKd 0.1 0.5 0.1\nnewmtl wood\nKd 0.3 0.2 0.1\nmap_Kd wood.png\n";
        let bark = "o trunk\nusemtl wood\nv 0 0 0\nv 0.2 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 5/5 6/6 7/7\n";
        let with = format!("{CARD}{bark}");
        let bare: String = with.replace("f 5/5 6/6 7/7", "f 5 6 7");
        let no_uv = format!(
            "{CARD}{}",
            bare.lines()
                .skip(CARD.lines().count())
                .filter(|l| !l.starts_with("vt"))
                .map(|l| format!("{l}\n"))
                .collect::<String>()
        );
        let dir = write(&[("card.mtl", mtl), ("tree.obj", &with), ("nouv.obj", &no_uv)]);
        let mut w = Vec::new();
        let load_tree =
            |name: &str, w: &mut Vec<String>| load_as(&dir, name, &leaf_cards(), 0.5, w);
        let e = load_tree("tree.obj", &mut w).unwrap_err().to_string();
        assert!(
            e.contains("tree.obj") && e.contains("bark material `wood`") && e.contains("wood.png"),
            "{e}"
        );
        image::RgbImage::from_fn(4, 4, |x, _| image::Rgb([40 * x as u8, 90, 30]))
            .save(dir.join("wood.png"))
            .unwrap();
        let g = load_tree("tree.obj", &mut w).unwrap();
        assert_eq!(g.bark_colour.len(), 1);
        assert_eq!(g.bark_colour[0].indices, 0..3);
        let t = g.bark_colour[0].texture.expect("a colour texture") as usize;
        assert!(g.textures[t].colour.is_some() && g.textures[t].coverage() == 1.0);
        assert!(!g.alpha_tested(), "bark textures cut nothing");
        let e = load_tree("nouv.obj", &mut w).unwrap_err().to_string();
        assert!(
            e.contains("nouv.obj")
                && e.contains("bark material `wood`")
                && e.contains("texture coordinates"),
            "{e}"
        );
    }

    /// A texture that is missing, not an image, or a textured leaf without `vt` lines: clear
    /// errors naming the OBJ and the texture.
    #[test]
    fn bad_textures_are_named() {
        let mtl = "newmtl cards\nKd 0.1 0.5 0.1\nmap_d card.png\n";
        let no_uv: String = CARD
            .lines()
            .filter(|l| !l.starts_with("vt"))
            .map(|l| format!("{}\n", l.replace("f 1/1 2/2 3/3 4/4", "f 1 2 3 4")))
            .collect();
        let dir = write(&[("card.mtl", mtl), ("card.obj", CARD), ("nouv.obj", &no_uv)]);
        let mut w = Vec::new();
        let err = |name: &str, w: &mut Vec<String>| {
            load_as(&dir, name, &leaf_cards(), 0.5, w)
                .unwrap_err()
                .to_string()
        };
        let e = err("card.obj", &mut w);
        assert!(
            e.contains("card.obj") && e.contains("card.png") && e.contains("cannot read"),
            "{e}"
        );
        std::fs::write(dir.join("card.png"), "not a png").unwrap();
        let e = err("card.obj", &mut w);
        assert!(e.contains("card.png") && e.contains("not an image"), "{e}");
        write_alpha(&dir.join("card.png"), 2, |_, _| true);
        let e = err("nouv.obj", &mut w);
        assert!(
            e.contains("nouv.obj") && e.contains("texture coordinates"),
            "{e}"
        );
        // A second object of the same (already loaded) material without `vt` is refused too.
        let second = format!("{CARD}o bare\nusemtl cards\nv 0 3 0\nv 1 3 0\nv 1 4 0\nf 5 6 7\n");
        std::fs::write(dir.join("second.obj"), second).unwrap();
        let e = err("second.obj", &mut w);
        assert!(
            e.contains("`bare`") && e.contains("texture coordinates"),
            "{e}"
        );
    }

    /// A Z-up file is the Y-up one turned: the same leaves, bark and normals once loaded.
    #[test]
    fn a_z_up_file_loads_as_its_y_up_twin() {
        // (X, Y, Z) of the Y-up file is (X, −Z, Y) in the Z-up one.
        let z_up: String = TREE
            .lines()
            .map(|l| match l.strip_prefix("v ") {
                Some(v) => {
                    let c: Vec<f64> = v.split_whitespace().map(|x| x.parse().unwrap()).collect();
                    format!("v {} {} {}\n", c[0], -c[2], c[1])
                }
                None => format!("{l}\n"),
            })
            .collect();
        let dir = write(&[("tree.mtl", MTL), ("y.obj", TREE), ("z.obj", &z_up)]);
        let mut w = Vec::new();
        let y = load(&dir.join("y.obj"), &leaf(), 1.0, UpAxis::Y, 0.5, &mut w).unwrap();
        let z = load(&dir.join("z.obj"), &leaf(), 1.0, UpAxis::Z, 0.5, &mut w).unwrap();
        assert_eq!(y.leaves.len(), z.leaves.len());
        for (a, b) in y.leaves.iter().zip(&z.leaves) {
            assert!(
                close(a.centre, b.centre) && close(a.normal, b.normal),
                "{a:?} {b:?}"
            );
            assert!((a.area - b.area).abs() < 1e-6);
        }
        assert_eq!(y.vertices.len(), z.vertices.len());
        for (a, b) in y.vertices.iter().zip(&z.vertices) {
            assert!(close(Vec3::from(a.position), Vec3::from(b.position)));
            assert!(close(Vec3::from(a.normal), Vec3::from(b.normal)));
        }
        // and read as Y up, the Z-up file's square leaf faces another way
        let wrong = load(&dir.join("z.obj"), &leaf(), 1.0, UpAxis::Y, 0.5, &mut w).unwrap();
        assert!(!close(wrong.leaves[0].normal, y.leaves[0].normal));
    }
}
