//! `sylva-export/1` (docs/export.md): the scene as any renderer can read it — `scene.json`, world-space
//! OBJ meshes of exactly the triangles `render` draws, the leaf alpha texture and the sky image.
//!
//! Materials are per species (`leaf_<name>`, `bark_<name>`) plus `ground`; each mesh names its
//! material. Alpha-tested leaves keep their quads, with `vt` in the OBJ convention (v = 0 at the
//! image's bottom row) and `"opacity": "leaf_alpha.png"` on the mesh entry (alpha ≥ 0.5 is opaque).

pub mod tree;

use crate::forest::{AlphaRun, Forest};
use crate::scene::{Scene, SkyModel};
use crate::sky::SkyRadiance;
use glam::DVec3;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{file}: {message}")]
    Write { file: String, message: String },
    #[error(transparent)]
    Sky(#[from] crate::sky::SkyError),
}

/// What an export holds, for `--json` and tests.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ExportFigures {
    pub triangles: usize,
    pub leaf_triangles: usize,
    /// Σ leaf area as the renderer counts it (quad area × texture coverage for alpha-tested leaves).
    pub leaf_area: f64,
}

/// Resolution of the sky image of an analytic sky (as the renderer's background bake).
const SKY_SIZE: (u32, u32) = (512, 257);

/// The folder an export writes into (created on the first file); errors name the file.
pub(crate) struct Folder<'a>(pub &'a Path);

impl Folder<'_> {
    /// The error of file `name` of the folder.
    pub fn error(&self, name: &str, message: impl ToString) -> ExportError {
        ExportError::Write {
            file: self.0.join(name).display().to_string(),
            message: message.to_string(),
        }
    }

    /// Writes `bytes` as file `name`.
    pub fn put(&self, name: &str, bytes: &[u8]) -> Result<(), ExportError> {
        std::fs::create_dir_all(self.0)
            .and_then(|_| std::fs::write(self.0.join(name), bytes))
            .map_err(|e| self.error(name, e))
    }

    /// Writes `w × h` pixels of `kind` as the PNG file `name`.
    pub fn png(
        &self,
        name: &str,
        pixels: &[u8],
        w: u32,
        h: u32,
        kind: image::ExtendedColorType,
    ) -> Result<(), ExportError> {
        let bytes =
            crate::image_files::png_bytes(pixels, w, h, kind).map_err(|e| self.error(name, e))?;
        self.put(name, &bytes)
    }
}

pub fn export(scene: &Scene, forest: &Forest, dir: &Path) -> Result<ExportFigures, ExportError> {
    let folder = Folder(dir);
    let put = |name: &str, bytes: &[u8]| folder.put(name, bytes);
    let mut meshes = Vec::new();
    let mut materials = serde_json::Map::new();
    let mut figures = ExportFigures {
        triangles: 0,
        leaf_triangles: 0,
        leaf_area: 0.0,
    };
    // The alpha textures the exported leaves use (layers of `Forest::leaf_textures`).
    let mut layers_used: Vec<u32> = Vec::new();
    // The colour textures the exported bark uses (colours only: bark is never cut).
    let mut colour_layers: Vec<u32> = Vec::new();
    for (si, sp) in scene.species.iter().enumerate() {
        let geo = &forest.species[si];
        let insts: Vec<_> = forest.instances_of(si).collect();
        if insts.is_empty() {
            continue;
        }
        // The leaves in one part per alpha run (each with its texture), the bark in one per
        // colour run.
        let mut parts: Vec<(&str, &[u32], Option<u32>, String)> = Vec::new();
        for (kind, list, runs) in [
            ("leaf", &geo.leaf_indices, &geo.leaf_alpha),
            ("bark", &geo.bark_indices, &geo.bark_colour),
        ] {
            let runs = AlphaRun::covering(runs, list.len());
            for (k, run) in runs.iter().enumerate() {
                let range = run.indices.start as usize..run.indices.end as usize;
                let name = match runs.len() {
                    1 => sp.name.clone(),
                    _ => format!("{}_{k}", sp.name),
                };
                parts.push((kind, &list[range], run.texture, name));
            }
        }
        for (kind, indices, texture, part_name) in parts {
            if indices.is_empty() {
                continue;
            }
            let obj = part_obj(geo, &insts, indices, texture.is_some(), kind == "bark");
            let n_tri = indices.len() / 3 * insts.len();
            figures.triangles += n_tri;
            let file = format!("{kind}_{part_name}.obj");
            put(&file, obj.as_bytes())?;
            let material = format!("{kind}_{}", sp.name);
            let mut mesh = json!({"file": file, "material": material});
            if kind == "leaf" {
                figures.leaf_triangles += n_tri;
                if let Some(layer) = texture {
                    mesh["opacity"] = json!(alpha_file(layer));
                    if forest.leaf_textures[layer as usize].colour.is_some() {
                        mesh["colour"] = json!(colour_file(layer));
                    }
                    if !layers_used.contains(&layer) {
                        layers_used.push(layer);
                    }
                }
                materials.insert(
                    material,
                    json!({"reflectance": forest.leaf_optics[si].reflectance.to_array(), "transmittance": forest.leaf_optics[si].transmittance.to_array()}),
                );
            } else {
                if let Some(layer) = texture {
                    mesh["colour"] = json!(colour_file(layer));
                    if !colour_layers.contains(&layer) {
                        colour_layers.push(layer);
                    }
                }
                materials.insert(material, json!({"albedo": sp.bark_albedo.to_array()}));
            }
            meshes.push(mesh);
        }
    }
    figures.leaf_area = forest.leaves.iter().map(|l| l.area as f64).sum();
    if let Some(g) = &forest.ground {
        let (obj, triangles) = ground_obj(g);
        put("ground.obj", obj.as_bytes())?;
        figures.triangles += triangles;
        materials.insert("ground".into(), json!({"albedo": g.albedo.to_array()}));
        meshes.push(json!({"file": "ground.obj", "material": "ground"}));
    }
    write_textures(&folder, forest, &layers_used, &colour_layers)?;
    let sky = sky_json(scene, dir)?;
    let c = &scene.camera;
    let v = |d: DVec3| d.to_array();
    let doc = json!({
        "format": "sylva-export/1",
        "units": "m",
        "up": [0, 1, 0],
        "camera": match c.projection {
            crate::scene::Projection::Perspective => json!({"eye": v(c.eye), "target": v(c.target), "up": v(c.up), "projection": "perspective", "vfov_deg": c.vfov_deg, "width": c.width, "height": c.height}),
            crate::scene::Projection::Orthographic { height } => json!({"eye": v(c.eye), "target": v(c.target), "up": v(c.up), "projection": "orthographic", "view_size": height, "width": c.width, "height": c.height}),
        },
        "sun": scene.sun.as_ref().filter(|s| s.is_up()).map(|s| json!({"direction": v(s.direction()), "irradiance": s.irradiance.to_array()})),
        "sky": sky,
        "materials": materials,
        "meshes": meshes,
    });
    put(
        "scene.json",
        serde_json::to_string_pretty(&doc).expect("JSON").as_bytes(),
    )?;
    Ok(figures)
}

/// One exported part's OBJ text: every instance's copy of the species' vertices in world
/// space (with uv for a textured part, with normals for bark, which is shaded with its smooth
/// vertex normals; leaves with their flat face normal), then `indices`' faces per instance.
fn part_obj(
    geo: &crate::forest::SpeciesGeometry,
    insts: &[&crate::forest::Instance],
    indices: &[u32],
    with_uv: bool,
    with_normals: bool,
) -> String {
    let mut obj = String::from("# sylva-export/1, world space, metres, Y up\n");
    for inst in insts {
        let normal_matrix = inst.transform.matrix3.inverse().transpose();
        for v in &geo.vertices {
            let p = inst
                .transform
                .transform_point3(glam::Vec3::from(v.position).as_dvec3());
            let _ = writeln!(obj, "v {} {} {}", p.x, p.y, p.z);
            if with_uv {
                let _ = writeln!(obj, "vt {} {}", v.uv[0], 1.0 - v.uv[1]);
            }
            if with_normals {
                let n = (normal_matrix * glam::Vec3::from(v.normal).as_dvec3()).normalize_or_zero();
                let _ = writeln!(obj, "vn {} {} {}", n.x, n.y, n.z);
            }
        }
    }
    let nv = geo.vertices.len();
    for (k, _) in insts.iter().enumerate() {
        for t in indices.chunks_exact(3) {
            let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize].map(|i| k * nv + i + 1);
            if with_uv && with_normals {
                let _ = writeln!(obj, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}");
            } else if with_uv {
                let _ = writeln!(obj, "f {a}/{a} {b}/{b} {c}/{c}");
            } else if with_normals {
                let _ = writeln!(obj, "f {a}//{a} {b}//{b} {c}//{c}");
            } else {
                let _ = writeln!(obj, "f {a} {b} {c}");
            }
        }
    }
    obj
}

/// The ground's OBJ text and its triangle count.
fn ground_obj(g: &crate::forest::GroundSquare) -> (String, usize) {
    // The rasteriser's mesh: the square's two triangles, and for an infinite ground the
    // rings out to the horizon (docs/export.md "ground.obj").
    let (positions, triangles) = g.mesh();
    let mut obj = String::from("# sylva-export/1 ground, y = 0\n");
    for p in &positions {
        obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for t in &triangles {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    (obj, triangles.len())
}

/// The cut-out textures the leaves use, and the coloured ones' colours (sRGB, as the files gave
/// them), the bark's colours too.
fn write_textures(
    folder: &Folder,
    forest: &Forest,
    layers_used: &[u32],
    colour_layers: &[u32],
) -> Result<(), ExportError> {
    let png = |name: &str, bytes: &[u8], size: u32, colour: image::ExtendedColorType| {
        folder.png(name, bytes, size, size, colour)
    };
    for &layer in layers_used
        .iter()
        .chain(colour_layers.iter().filter(|l| !layers_used.contains(l)))
    {
        let t = &forest.leaf_textures[layer as usize];
        if layers_used.contains(&layer) {
            png(
                &alpha_file(layer),
                &t.alpha,
                t.size,
                image::ExtendedColorType::L8,
            )?;
        }
        if let Some(colour) = &t.colour {
            png(
                &colour_file(layer),
                bytemuck::cast_slice(colour),
                t.size,
                image::ExtendedColorType::Rgb8,
            )?;
        }
    }
    Ok(())
}

/// The sky of `scene.json`: uniform radiance as is, any other model baked into `sky.exr`.
fn sky_json(scene: &Scene, dir: &Path) -> Result<Value, ExportError> {
    Ok(match &scene.sky {
        None => Value::Null,
        Some(s) => match &s.model {
            SkyModel::Uniform { radiance } => {
                json!({"kind": "uniform", "radiance": (*radiance * s.scale as f32).to_array()})
            }
            _ => {
                let radiance = SkyRadiance::from_scene(s, scene.sun.as_ref())?;
                let (w, h) = match &radiance {
                    SkyRadiance::Equirect(img) => (img.width, img.height),
                    _ => SKY_SIZE,
                };
                let px: Vec<f32> = radiance
                    .bake_equirect(w, h)
                    .iter()
                    .flat_map(|p| [p[0], p[1], p[2]])
                    .collect();
                let img = image::Rgb32FImage::from_raw(w, h, px).expect("w·h·3 floats");
                let path = dir.join("sky.exr");
                image::DynamicImage::ImageRgb32F(img)
                    .save(&path)
                    .map_err(|e| ExportError::Write {
                        file: path.display().to_string(),
                        message: e.to_string(),
                    })?;
                json!({"kind": "equirect", "file": "sky.exr", "scale": 1.0})
            }
        },
    })
}

/// The exported PNG of alpha texture `layer`: `leaf_alpha.png` for the first (the procedural
/// leaf's, in a scene with procedural trees), `leaf_alpha_<layer>.png` for the others.
fn alpha_file(layer: u32) -> String {
    match layer {
        0 => "leaf_alpha.png".into(),
        k => format!("leaf_alpha_{k}.png"),
    }
}

/// The exported PNG of alpha texture `layer`'s colours (sRGB, `N × N`).
fn colour_file(layer: u32) -> String {
    format!("leaf_colour_{layer}.png")
}
