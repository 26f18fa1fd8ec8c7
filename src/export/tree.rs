//! `sylva export-tree`: a procedural species written as a tree asset of the kind tree tools and
//! asset libraries make (docs/assets.md "Card trees from sylva"): its bark with a colour
//! texture, its leaves regrouped onto **leaf cards** — quads each carrying `n × n` leaves in one
//! alpha texture — as Wavefront OBJ + MTL (Y or Z up) and as glTF 2.0 with
//! `KHR_materials_diffuse_transmission`. The project's own test assets come from here, so no
//! third-party file is needed to check the loaders, the cut of large cards and the renderers.
//!
//! The cards: the species' leaves in Morton order (the exchange octree's), `n²` at a time; a card sits at the group's
//! mean centre, faces its mean normal, and runs across along its first leaf's width and along
//! its length, `n` leaf widths × `n` leaf lengths, its texture `n × n` copies of the procedural
//! leaf ([`LeafTexture::generate`]). Each card therefore carries exactly `n²` leaves' opaque
//! area (the last card too: the tree's leaf area grows by at most `n² − 1` leaves).

use super::ExportError;
use crate::forest::{Forest, LeafTexture, SpeciesGeometry, BARK};
use crate::scene::UpAxis;
use glam::{DVec3, Vec3};
use serde_json::json;
use std::fmt::Write as _;
use std::path::Path;

/// What `export-tree` wrote, for `--json` and tests.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TreeFigures {
    pub cards: usize,
    pub leaves_per_card: u32,
    pub bark_triangles: usize,
    /// The cards' opaque area (m², tree-local scale).
    pub leaf_area: f64,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// The formats `export-tree` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TreeFormats {
    pub obj: bool,
    pub gltf: bool,
}

/// A card's texture coordinates at its four corners.
const CARD_UV: [[f32; 2]; 4] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];

/// The side, in texels, of the bark's colour texture.
const BARK_TEXELS: u32 = 64;

/// One card: its corners (tree-local, counter-clockwise seen from the front) and normal.
struct Card {
    corners: [DVec3; 4],
    normal: Vec3,
}

/// Writes species `species` of `forest` (which must be procedural: its leaves are the
/// generator's quads) as `<name>.obj` + `.mtl` and/or `<name>.gltf` + `.bin`, with the textures
/// `<name>_leaves.png` (alpha), `<name>_leaves_rgba.png` (glTF's base colour: white, the mask in
/// alpha) and `<name>_bark.png`, into `dir`. `n`: leaves per card side; `up`: the OBJ's up axis;
/// `bark_albedo`: the mean of the bark texture (the MTL's `Kd`). The species' leaf optics
/// ([`Forest::leaf_optics`]) become the glTF leaf material's diffuse transmission and base
/// colour; the OBJ's leaves take theirs from the scene that loads it.
#[allow(clippy::too_many_arguments)]
pub fn write_tree(
    forest: &Forest,
    species: usize,
    name: &str,
    n: u32,
    up: UpAxis,
    formats: TreeFormats,
    bark_albedo: Vec3,
    dir: &Path,
) -> Result<TreeFigures, ExportError> {
    let geo = &forest.species[species];
    let folder = super::Folder(dir);
    let fail = |file: &str, message: String| folder.error(file, message);
    if n == 0 {
        return Err(fail(name, "cards need at least 1 leaf per side".into()));
    }
    let cards = cards(geo, n).ok_or_else(|| {
        fail(
            name,
            "the species' leaves are not the procedural generator's quads (export-tree writes \
             procedural species)"
                .into(),
        )
    })?;
    let put = |file: &str, bytes: &[u8]| folder.put(file, bytes);
    let png = |file: &str, bytes: &[u8], w: u32, h: u32, kind: image::ExtendedColorType| {
        folder.png(file, bytes, w, h, kind)
    };
    let mut files = Vec::new();

    // Textures: n × n leaves on a card; the bark's colours.
    let (mask, side) = card_mask(n);
    let leaves_png = format!("{name}_leaves.png");
    png(&leaves_png, &mask, side, side, image::ExtendedColorType::L8)?;
    files.push(leaves_png.clone());
    let bark_png = format!("{name}_bark.png");
    png(
        &bark_png,
        &bark_texture(bark_albedo),
        BARK_TEXELS,
        BARK_TEXELS,
        image::ExtendedColorType::Rgb8,
    )?;
    files.push(bark_png.clone());

    // Bark: the generator's tubes, texture coordinates from a planar map over its bounds.
    let bark_vertices = geo.bark_vertex_count();
    let (lo, hi) = geo.vertices[..bark_vertices].iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), v| (lo.min(v.position.into()), hi.max(v.position.into())),
    );
    let ext = (hi - lo).max(Vec3::splat(1e-6));
    let bark_uv = |p: Vec3| {
        let q = (p - lo) / ext;
        [0.5 * (q.x + q.z), 1.0 - q.y]
    };

    if formats.obj {
        let obj = card_tree_obj(name, n, up, geo, &cards, &bark_uv);
        let obj_file = format!("{name}.obj");
        put(&obj_file, obj.as_bytes())?;
        let mtl = format!(
            "# {name}: leaves are the alpha-mapped material\nnewmtl bark\nKd {} {} {}\nmap_Kd {bark_png}\n\nnewmtl leaves\nKd 0.1 0.2 0.06\nmap_d {leaves_png}\n",
            bark_albedo.x, bark_albedo.y, bark_albedo.z
        );
        put(&format!("{name}.mtl"), mtl.as_bytes())?;
        files.extend([obj_file, format!("{name}.mtl")]);
    }

    if formats.gltf {
        files.extend(write_gltf(
            name,
            geo,
            &cards,
            &mask,
            side,
            &bark_png,
            &bark_uv,
            forest.leaf_optics[species],
            dir,
        )?);
    }
    Ok(TreeFigures {
        cards: cards.len(),
        leaves_per_card: n * n,
        bark_triangles: geo.bark_indices.len() / 3,
        leaf_area: cards.len() as f64 * (n * n) as f64 * leaf_area(geo),
        files,
    })
}

/// The card tree's OBJ text: the bark's tubes (with the planar `bark_uv`) as object `bark`,
/// the cards as object `cards`, in the file's up axis.
fn card_tree_obj(
    name: &str,
    n: u32,
    up: UpAxis,
    geo: &SpeciesGeometry,
    cards: &[Card],
    bark_uv: &dyn Fn(Vec3) -> [f32; 2],
) -> String {
    let bark_vertices = geo.bark_vertex_count();
    let to_file = |p: DVec3| up.from_y_up(p);
    let mut obj = format!(
        "# {name}: a card tree written by sylva export-tree ({n}×{n} leaves per card)\nmtllib {name}.mtl\n"
    );
    let _ = writeln!(obj, "o bark\nusemtl bark");
    for v in &geo.vertices[..bark_vertices] {
        let p = to_file(Vec3::from(v.position).as_dvec3());
        let nn = to_file(Vec3::from(v.normal).as_dvec3());
        let uv = bark_uv(v.position.into());
        let _ = writeln!(
            obj,
            "v {} {} {}\nvt {} {}\nvn {} {} {}",
            p.x,
            p.y,
            p.z,
            uv[0],
            1.0 - uv[1],
            nn.x,
            nn.y,
            nn.z
        );
    }
    for t in geo.bark_indices.chunks_exact(3) {
        let [a, b, c] = [t[0] + 1, t[1] + 1, t[2] + 1];
        let _ = writeln!(obj, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}");
    }
    let _ = writeln!(obj, "o cards\nusemtl leaves");
    for card in cards {
        for (p, uv) in card.corners.iter().zip(CARD_UV) {
            let p = to_file(*p);
            let _ = writeln!(
                obj,
                "v {} {} {}\nvt {} {}",
                p.x,
                p.y,
                p.z,
                uv[0],
                1.0 - uv[1]
            );
        }
    }
    for k in 0..cards.len() {
        let b = bark_vertices + 4 * k + 1;
        let [v0, v1, v2, v3] = [b, b + 1, b + 2, b + 3];
        let _ = writeln!(
            obj,
            "f {v0}/{v0} {v1}/{v1} {v2}/{v2}\nf {v0}/{v0} {v2}/{v2} {v3}/{v3}"
        );
    }
    obj
}

/// The cards' alpha mask: `n × n` of the procedural leaf's, and its side in texels.
fn card_mask(n: u32) -> (Vec<u8>, u32) {
    let leaf = LeafTexture::generate();
    let side = leaf.size * n;
    let mask: Vec<u8> = (0..side * side)
        .map(|i| {
            let (x, y) = (i % side % leaf.size, i / side % leaf.size);
            leaf.alpha[(y * leaf.size + x) as usize]
        })
        .collect();
    (mask, side)
}

/// The opaque area of one of the species' (equal) leaves.
fn leaf_area(geo: &SpeciesGeometry) -> f64 {
    geo.leaves.first().map_or(0.0, |l| l.area as f64)
}

/// The cards of `geo`'s leaves (see the module documentation), `None` when its leaves are not
/// the generator's four-vertex quads.
fn cards(geo: &SpeciesGeometry, n: u32) -> Option<Vec<Card>> {
    // Each leaf's four vertices, in the generator's order (uv (0,0) (1,0) (1,1) (0,1)).
    let mut quads: Vec<Vec<DVec3>> = vec![Vec::new(); geo.leaves.len()];
    for v in geo.vertices.iter().filter(|v| v.leaf != BARK) {
        quads
            .get_mut(v.leaf as usize)?
            .push(Vec3::from(v.position).as_dvec3());
    }
    if quads.is_empty() || quads.iter().any(|q| q.len() != 4) {
        return None;
    }
    // Morton order of the leaf centres (the octree's, indirect::tree::MortonFrame).
    let frame =
        crate::indirect::tree::MortonFrame::over(geo.leaves.iter().map(|l| l.centre.as_dvec3()));
    let mut order: Vec<usize> = (0..geo.leaves.len()).collect();
    order.sort_by_key(|&i| frame.code(geo.leaves[i].centre.as_dvec3()));
    let per_card = (n * n) as usize;
    Some(
        order
            .chunks(per_card)
            .map(|group| {
                let centre = group
                    .iter()
                    .map(|&i| quads[i].iter().sum::<DVec3>() / 4.0)
                    .sum::<DVec3>()
                    / group.len() as f64;
                let first = &quads[group[0]];
                let sum: DVec3 = group.iter().map(|&i| geo.leaves[i].normal.as_dvec3()).sum();
                let normal = sum
                    .try_normalize()
                    .unwrap_or(geo.leaves[group[0]].normal.as_dvec3());
                let (across, along) = (first[1] - first[0], first[3] - first[0]);
                let u = (across - normal * across.dot(normal))
                    .try_normalize()
                    .or_else(|| normal.any_orthonormal_vector().try_normalize())
                    .unwrap_or(DVec3::X);
                let v = normal.cross(u);
                let (w, h) = (
                    across.length() * n as f64 / 2.0,
                    along.length() * n as f64 / 2.0,
                );
                Card {
                    corners: [
                        centre - u * w - v * h,
                        centre + u * w - v * h,
                        centre + u * w + v * h,
                        centre - u * w + v * h,
                    ],
                    normal: normal.as_vec3(),
                }
            })
            .collect(),
    )
}

/// The bark's colour texture: vertical grooves of darker and lighter bark around `albedo`
/// (sRGB-encoded; the renderers take its pattern around the species' albedo).
fn bark_texture(albedo: Vec3) -> Vec<u8> {
    let mut out = Vec::with_capacity((BARK_TEXELS * BARK_TEXELS * 3) as usize);
    for y in 0..BARK_TEXELS {
        for x in 0..BARK_TEXELS {
            // A deterministic hash per column (the grooves) and a slow wave along them.
            let h = (x.wrapping_mul(2_654_435_761) >> 16) % 1000;
            let groove = 0.6 + 0.8 * h as f32 / 1000.0;
            let wave = 1.0 + 0.15 * ((y as f32) * 0.4 + x as f32).sin();
            let c = (albedo * groove * wave).clamp(Vec3::ZERO, Vec3::ONE);
            out.extend(
                c.to_array()
                    .map(|v| (crate::display::srgb_encode(v as f64) * 255.0).round() as u8),
            );
        }
    }
    out
}

/// The glTF's one buffer and the views and accessors into it.
#[derive(Default)]
struct GltfBuffer {
    bin: Vec<u8>,
    views: Vec<serde_json::Value>,
    accessors: Vec<serde_json::Value>,
}

impl GltfBuffer {
    /// Appends one primitive's attributes (positions with their bounds, normals, texture
    /// coordinates) and indices: its `attributes` and `indices` JSON.
    fn primitive(
        &mut self,
        pos: &[[f32; 3]],
        nrm: &[[f32; 3]],
        tex: &[[f32; 2]],
        idx: &[u32],
    ) -> (serde_json::Value, usize) {
        const FLOAT: u32 = 5126;
        const UINT: u32 = 5125;
        let (lo, hi) = pos
            .iter()
            .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
                (
                    [lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])],
                    [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])],
                )
            });
        let parts: [(&[u8], usize, &str, u32); 4] = [
            (bytemuck::cast_slice(pos), pos.len(), "VEC3", FLOAT),
            (bytemuck::cast_slice(nrm), nrm.len(), "VEC3", FLOAT),
            (bytemuck::cast_slice(tex), tex.len(), "VEC2", FLOAT),
            (bytemuck::cast_slice(idx), idx.len(), "SCALAR", UINT),
        ];
        let mut ids = [0usize; 4];
        for (k, (data, count, kind, component)) in parts.into_iter().enumerate() {
            while !self.bin.len().is_multiple_of(4) {
                self.bin.push(0);
            }
            self.views
                .push(json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": data.len()}));
            self.bin.extend_from_slice(data);
            let mut a = json!({"bufferView": self.views.len() - 1, "componentType": component,
                                   "count": count, "type": kind});
            if k == 0 {
                a["min"] = json!(lo);
                a["max"] = json!(hi);
            }
            self.accessors.push(a);
            ids[k] = self.accessors.len() - 1;
        }
        (
            json!({"POSITION": ids[0], "NORMAL": ids[1], "TEXCOORD_0": ids[2]}),
            ids[3],
        )
    }
}

/// The leaf optics as KHR_materials_diffuse_transmission: t = max ρ_t, c_t = ρ_t / t,
/// base = ρ_r / (1 − t) (docs/assets.md "Leaf optics from the file").
fn diffuse_transmission(optics: crate::forest::SpeciesOptics) -> (f32, Vec3, Vec3) {
    let t = optics.transmittance.max_element().clamp(0.0, 1.0);
    let c_t = if t > 0.0 {
        optics.transmittance / t
    } else {
        Vec3::ONE
    };
    let base = if t < 1.0 {
        optics.reflectance / (1.0 - t)
    } else {
        Vec3::ZERO
    };
    (t, c_t, base)
}

/// Writes `<name>.gltf` + `<name>.bin` (and `<name>_leaves_rgba.png`), returning the files.
#[allow(clippy::too_many_arguments)]
fn write_gltf(
    name: &str,
    geo: &SpeciesGeometry,
    cards: &[Card],
    mask: &[u8],
    side: u32,
    bark_png: &str,
    bark_uv: &dyn Fn(Vec3) -> [f32; 2],
    optics: crate::forest::SpeciesOptics,
    dir: &Path,
) -> Result<Vec<String>, ExportError> {
    let folder = super::Folder(dir);
    let fail = |file: &str, message: String| folder.error(file, message);
    let put = |file: &str, bytes: &[u8]| folder.put(file, bytes);
    // The base colour: white, the leaf mask in alpha.
    let rgba: Vec<u8> = mask.iter().flat_map(|&a| [255, 255, 255, a]).collect();
    let rgba_png = format!("{name}_leaves_rgba.png");
    folder.png(
        &rgba_png,
        &rgba,
        side,
        side,
        image::ExtendedColorType::Rgba8,
    )?;

    // The two primitives' attributes and indices, one after another in one buffer.
    let bark_vertices = geo.bark_vertex_count();
    let bark = &geo.vertices[..bark_vertices];
    let mut buffer = GltfBuffer::default();
    let bark_pos: Vec<[f32; 3]> = bark.iter().map(|v| v.position).collect();
    let bark_nrm: Vec<[f32; 3]> = bark.iter().map(|v| v.normal).collect();
    let bark_tex: Vec<[f32; 2]> = bark.iter().map(|v| bark_uv(v.position.into())).collect();
    let (bark_attributes, bark_indices) =
        buffer.primitive(&bark_pos, &bark_nrm, &bark_tex, &geo.bark_indices);
    let card_pos: Vec<[f32; 3]> = cards
        .iter()
        .flat_map(|c| c.corners.map(|p| p.as_vec3().to_array()))
        .collect();
    let card_nrm: Vec<[f32; 3]> = cards
        .iter()
        .flat_map(|c| [c.normal.to_array(); 4])
        .collect();
    let card_tex: Vec<[f32; 2]> = cards.iter().flat_map(|_| CARD_UV).collect();
    let card_idx: Vec<u32> = (0..cards.len() as u32)
        .flat_map(|k| [0, 1, 2, 0, 2, 3].map(|i| 4 * k + i))
        .collect();
    let (card_attributes, card_indices) =
        buffer.primitive(&card_pos, &card_nrm, &card_tex, &card_idx);
    let GltfBuffer {
        bin,
        views,
        accessors,
    } = buffer;

    let (t, c_t, base) = diffuse_transmission(optics);
    let bin_file = format!("{name}.bin");
    let doc = json!({
        "asset": {"version": "2.0", "generator": "sylva export-tree"},
        "extensionsUsed": [crate::forest::gltf::DIFFUSE_TRANSMISSION],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": name, "mesh": 0}],
        "meshes": [{"primitives": [
            {"attributes": bark_attributes, "indices": bark_indices, "material": 0},
            {"attributes": card_attributes, "indices": card_indices, "material": 1}
        ]}],
        "materials": [
            {"name": "bark", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0}},
            {"name": "leaves", "alphaMode": "MASK", "alphaCutoff": 0.5, "doubleSided": true,
             "pbrMetallicRoughness": {"baseColorFactor": [base.x, base.y, base.z, 1.0],
                                      "baseColorTexture": {"index": 1}, "metallicFactor": 0.0},
             "extensions": {crate::forest::gltf::DIFFUSE_TRANSMISSION: {
                 "diffuseTransmissionFactor": t,
                 "diffuseTransmissionColorFactor": c_t.to_array()}}}
        ],
        "textures": [{"source": 0, "sampler": 0}, {"source": 1, "sampler": 0}],
        "samplers": [{"magFilter": 9728, "minFilter": 9728, "wrapS": 33071, "wrapT": 33071}],
        "images": [{"uri": bark_png}, {"uri": rgba_png}],
        "buffers": [{"uri": bin_file, "byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    put(&bin_file, &bin)?;
    let gltf_file = format!("{name}.gltf");
    let text = serde_json::to_string_pretty(&doc).map_err(|e| fail(&gltf_file, e.to_string()))?;
    put(&gltf_file, text.as_bytes())?;
    Ok(vec![gltf_file, bin_file, rgba_png])
}
