//! Species from glTF 2.0 files (`.gltf` with its buffers, or `.glb`), docs/scene.md
//! `species.gltf`, read with the `gltf` crate.
//!
//! - **What is read**: the default scene (or the first one), every node's mesh with the node's
//!   whole transform (translation, rotation, scale, matrix, down the node tree), the triangle
//!   primitives' positions, normals and first texture coordinates. A mesh that several nodes use
//!   is placed once per node. Other primitive modes (points, lines, strips), cameras, lights,
//!   skins and morph targets are not drawn; a warning names the primitives left out.
//! - **Which materials are leaves**: as for OBJ ([`LeafMaterials`]): the materials whose name
//!   matches `species.leaf_material`, or, without it, the alpha-tested ones (`alphaMode` `MASK`
//!   or `BLEND`: leaf cards). A leaf material with `alphaMode` `MASK` or `BLEND` is cut by the
//!   alpha of its `baseColorTexture` (times its `baseColorFactor`'s alpha) at its `alphaCutoff`
//!   (0.5 when absent; `BLEND` is tested like `MASK`), or at `species.alpha_cutoff` when given,
//!   looked up with the texture's `texCoord` set moved by its `KHR_texture_transform`;
//!   docs/assets.md "Leaf cards". Every other triangle is bark. The leaves and bark are then
//!   built as for OBJ (connected patches of leaf triangles are leaves).
//! - **Leaf optics** (docs/assets.md "Leaf optics from the file"): a leaf material with
//!   `KHR_materials_diffuse_transmission` (factor `t`, colour `c_t`) splits its diffuse light as
//!   the extension does: `ρ_t = t · c_t`, `ρ_r = (1 − t) · base colour` (the `baseColorFactor`
//!   times its texture's mean linear colour over the opaque texels). The species takes the mean
//!   of its leaf materials' optics weighted by their triangles' opaque area
//!   ([`SpeciesOptics`]); the scene's `leaf_reflectance` / `leaf_transmittance` override them.
//!   The extension's textures are not read (a warning says so); a file may *require* the
//!   extension.
//! - glTF is Y up; `species.up = "z"` turns a file that is not, and `species.scale` applies.
//! - Refused, with the file named: an unreadable or invalid file (the crate's validation, which
//!   also refuses a file that *requires* an extension it does not support), missing buffers, no
//!   triangle at all, accessors that claim more data than their buffers hold, more than
//!   [`MAX_VERTICES`] vertices.

use super::mesh::{self, BarkTriangle, Gathered, LeafTriangle};
use super::{AlphaSource, ForestError, LeafTexture, SpeciesGeometry, SpeciesOptics};
use crate::scene::{LeafMaterials, UpAxis};
use glam::{DMat3, DMat4, DVec3};
use std::collections::HashMap;
use std::path::Path;

/// Most vertices (over all placed primitives) a glTF species may have.
pub const MAX_VERTICES: usize = 50_000_000;

/// Loads a glTF species (see the module documentation).
pub fn load(
    path: &Path,
    leaf_material: &LeafMaterials,
    scale: f64,
    up: UpAxis,
    alpha_cutoff: Option<f64>,
    warnings: &mut Vec<String>,
) -> Result<SpeciesGeometry, ForestError> {
    let file = path.display().to_string();
    let fail = |message: String| ForestError::Gltf {
        file: file.clone(),
        message,
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(fail(format!("scale {scale} must be positive and finite")));
    }
    let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read the glTF file: {e}")))?;
    // Validation refuses, among others, a file that requires an extension the crate does not
    // support; sylva reads KHR_materials_diffuse_transmission itself, so a file may require it.
    let mut gltf = gltf::Gltf::from_slice_without_validation(&bytes)
        .map_err(|e| fail(format!("not a valid glTF 2.0 file: {e}")))?;
    let mut json = gltf.document.into_json();
    json.extensions_required
        .retain(|e| e != DIFFUSE_TRANSMISSION);
    gltf.document = gltf::Document::from_json(json)
        .map_err(|e| fail(format!("not a valid glTF 2.0 file: {e}")))?;
    let buffers = gltf::import_buffers(&gltf.document, path.parent(), gltf.blob.clone())
        .map_err(|e| fail(format!("cannot load its buffers: {e}")))?;
    let doc = &gltf.document;
    let Some(scene) = doc.default_scene().or_else(|| doc.scenes().next()) else {
        return Err(fail("no scene: the file places no mesh".into()));
    };

    let mut placed = Placed {
        base: path.parent().map(Path::to_path_buf),
        alpha_cutoff,
        ..Default::default()
    };
    let mut stack: Vec<(gltf::Node, DMat4)> = scene
        .nodes()
        .map(|n| (n, DMat4::from_scale(DVec3::splat(scale))))
        .collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * glam::Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4();
        if let Some(m) = node.mesh() {
            for prim in m.primitives() {
                placed
                    .add(&prim, &buffers, world, up, leaf_material)
                    .map_err(&fail)?;
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    if placed.skipped_modes > 0 {
        warnings.push(format!(
            "{file}: {} primitive(s) are not triangles (points, lines or strips) and are not drawn",
            placed.skipped_modes
        ));
    }
    if placed.leaf_tris.is_empty() && placed.bark_tris.is_empty() {
        return Err(fail(
            "no triangles: the scene places no triangle mesh".into(),
        ));
    }
    if placed.leaf_tris.is_empty() {
        let found = if placed.materials.is_empty() {
            "none".to_string()
        } else {
            placed.materials.join(", ")
        };
        return Err(fail(mesh::no_leaves(leaf_material, &found)));
    }
    if placed.transmission_textures > 0 {
        warnings.push(format!(
            "{file}: {} leaf material(s) have {DIFFUSE_TRANSMISSION} textures, which are not read \
             (their factors are)",
            placed.transmission_textures
        ));
    }
    let file_leaf_optics = placed.file_leaf_optics(&file, warnings);
    let mut geo = mesh::species(
        &placed.mesh,
        &placed.leaf_tris,
        std::mem::take(&mut placed.textures),
        &placed.bark_tris,
        &file,
        warnings,
    )
    .map_err(fail)?;
    geo.file_leaf_optics = file_leaf_optics;
    Ok(geo)
}

/// The extension whose factors give a leaf material's transmittance (docs/assets.md).
pub const DIFFUSE_TRANSMISSION: &str = "KHR_materials_diffuse_transmission";

/// A leaf material's optics from `KHR_materials_diffuse_transmission`, `None` without it:
/// `ρ_t = t · c_t`, `ρ_r = (1 − t) · base` (`base`: the base colour's mean linear colour).
fn diffuse_transmission_optics(
    material: &gltf::Material,
    base: glam::Vec3,
) -> Result<Option<(SpeciesOptics, bool)>, String> {
    let Some(ext) = material.extension_value(DIFFUSE_TRANSMISSION) else {
        return Ok(None);
    };
    let number = |v: &serde_json::Value, what: &str| -> Result<f32, String> {
        match v.as_f64() {
            Some(x) if (0.0..=1.0).contains(&x) => Ok(x as f32),
            _ => Err(format!(
                "{DIFFUSE_TRANSMISSION}: `{what}` must be a number in [0, 1], got {v}"
            )),
        }
    };
    let factor = match ext.get("diffuseTransmissionFactor") {
        Some(v) => number(v, "diffuseTransmissionFactor")?,
        None => 0.0,
    };
    let colour = match ext.get("diffuseTransmissionColorFactor") {
        Some(serde_json::Value::Array(c)) if c.len() == 3 => glam::Vec3::new(
            number(&c[0], "diffuseTransmissionColorFactor")?,
            number(&c[1], "diffuseTransmissionColorFactor")?,
            number(&c[2], "diffuseTransmissionColorFactor")?,
        ),
        Some(v) => {
            return Err(format!(
            "{DIFFUSE_TRANSMISSION}: `diffuseTransmissionColorFactor` must be 3 numbers, got {v}"
        ))
        }
        None => glam::Vec3::ONE,
    };
    let textured = ext.get("diffuseTransmissionTexture").is_some()
        || ext.get("diffuseTransmissionColorTexture").is_some();
    let optics = SpeciesOptics {
        reflectance: (1.0 - factor) * base,
        transmittance: factor * colour,
    };
    let sum = optics.reflectance + optics.transmittance;
    if !(sum.is_finite() && sum.max_element() <= 1.0 && base.min_element() >= 0.0) {
        return Err(format!(
            "{DIFFUSE_TRANSMISSION}: reflectance (1 − t)·baseColor + transmittance t·colour = \
             [{:.3}, {:.3}, {:.3}] must be within [0, 1] (energy conservation; the baseColorFactor \
             must be within [0, 1])",
            sum.x, sum.y, sum.z
        ));
    }
    Ok(Some((optics, textured)))
}

/// The triangles placed so far.
#[derive(Default)]
struct Placed {
    mesh: Gathered,
    leaf_tris: Vec<LeafTriangle>,
    bark_tris: Vec<BarkTriangle>,
    /// Material descriptions met (for the no-leaf error).
    materials: Vec<String>,
    skipped_modes: usize,
    /// The file's directory (external images), the species' alpha cutoff.
    base: Option<std::path::PathBuf>,
    alpha_cutoff: Option<f64>,
    /// The leaf materials' alpha textures, and which material (by index) has which.
    textures: Vec<LeafTexture>,
    material_texture: HashMap<Option<usize>, Option<u32>>,
    /// Per leaf material met: its diffuse-transmission optics, if it has the extension.
    material_optics: HashMap<Option<usize>, Option<SpeciesOptics>>,
    /// Per leaf triangle: its material's optics (parallel to `leaf_tris`).
    leaf_tri_optics: Vec<Option<SpeciesOptics>>,
    /// Leaf materials whose extension has textures (not read).
    transmission_textures: usize,
}

impl Placed {
    fn add(
        &mut self,
        prim: &gltf::Primitive,
        buffers: &[gltf::buffer::Data],
        world: DMat4,
        up: UpAxis,
        leaves: &LeafMaterials,
    ) -> Result<(), String> {
        if prim.mode() != gltf::mesh::Mode::Triangles {
            self.skipped_modes += 1;
            return Ok(());
        }
        // Every accessor must hold what it claims, before anything is read.
        for (_, a) in prim.attributes() {
            check_accessor(&a, buffers)?;
        }
        if let Some(a) = prim.indices() {
            check_accessor(&a, buffers)?;
        }
        let material = prim.material();
        let name = material.name().unwrap_or("");
        let masked = material.alpha_mode() != gltf::material::AlphaMode::Opaque;
        let (label, described) = material_label(&material, masked);
        if !self.materials.contains(&described) {
            self.materials.push(described);
        }
        let is_leaf = leaves.matches(name, masked);
        let texture = self.material_texture_of(&material, (is_leaf, masked), &label, buffers)?;

        let optics = match is_leaf {
            true => self.leaf_optics(&material, texture, &label)?,
            false => None,
        };

        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
        let Some(positions) = reader.read_positions() else {
            return Err(format!("{} has no POSITION", primitive_label(prim)));
        };
        let positions: Vec<[f32; 3]> = positions.collect();
        let n = positions.len();
        if self.mesh.positions.len() + n > MAX_VERTICES {
            return Err(format!(
                "more than {MAX_VERTICES} vertices once its meshes are placed"
            ));
        }
        let normals: Option<Vec<[f32; 3]>> = reader
            .read_normals()
            .map(|it| it.collect::<Vec<_>>())
            .filter(|v| v.len() == n);
        let (set, uvs) = tex_coords(&reader, &material, texture, n);
        if texture.is_some() && uvs.is_none() {
            return Err(format!(
                "{}: {} material {label} has a baseColorTexture but the primitive has no \
                 TEXCOORD_{set} for it",
                primitive_label(prim),
                if is_leaf { "leaf" } else { "bark" }
            ));
        }
        let normal_matrix = DMat3::from_mat4(world).inverse().transpose();
        let offset = self.mesh.positions.len();
        for (k, raw) in positions.iter().enumerate() {
            let p = up.to_y_up(world.transform_point3(DVec3::from(raw.map(|x| x as f64))));
            if !p.is_finite() {
                return Err(format!(
                    "{}: vertex {k} is not finite once placed",
                    primitive_label(prim)
                ));
            }
            self.mesh.positions.push(p);
            self.mesh
                .keys
                .push(p.as_vec3().to_array().map(|x| (x + 0.0).to_bits()));
            self.mesh.normals.push(normals.as_ref().and_then(|v| {
                up.to_y_up(normal_matrix * DVec3::from(v[k].map(|x| x as f64)))
                    .try_normalize()
            }));
            self.mesh
                .uvs
                .push(uvs.as_ref().map_or([0.0, 0.0], |v| v[k]));
        }
        let indices: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..n as u32).collect(),
        };
        if !indices.len().is_multiple_of(3) {
            return Err(format!(
                "{}: {} indices are not whole triangles",
                primitive_label(prim),
                indices.len()
            ));
        }
        // A mirroring transform turns the winding: keep each triangle's front where it was.
        let mirrored = DMat3::from_mat4(world).determinant() < 0.0;
        let tris = mesh::triangles(&indices, offset, n, mirrored)
            .map_err(|e| format!("{}: {e}", primitive_label(prim)))?;
        for tri in tris {
            if is_leaf {
                self.leaf_tris.push(LeafTriangle {
                    corners: tri,
                    texture,
                });
                self.leaf_tri_optics.push(optics);
            } else {
                self.bark_tris.push(BarkTriangle {
                    corners: tri,
                    texture,
                });
            }
        }
        Ok(())
    }

    /// A material's texture (loaded once per material): a leaf's cuts it (when masked) and
    /// colours it; a bark's only colours it (docs/assets.md "Bark textures").
    fn material_texture_of(
        &mut self,
        material: &gltf::Material,
        (is_leaf, masked): (bool, bool),
        label: &str,
        buffers: &[gltf::buffer::Data],
    ) -> Result<Option<u32>, String> {
        if let Some(t) = self.material_texture.get(&material.index()) {
            return Ok(*t);
        }
        let t = self
            .leaf_texture(material, masked && is_leaf, buffers)
            .map_err(|e| {
                let kind = if is_leaf { "leaf" } else { "bark" };
                format!("{kind} material {label}: {e}")
            })?;
        self.material_texture.insert(material.index(), t);
        Ok(t)
    }

    /// A leaf material's optics from its diffuse transmission (once per material): its base
    /// colour times its texture's mean colour; `None` without the extension.
    fn leaf_optics(
        &mut self,
        material: &gltf::Material,
        texture: Option<u32>,
        label: &str,
    ) -> Result<Option<SpeciesOptics>, String> {
        if let Some(o) = self.material_optics.get(&material.index()) {
            return Ok(*o);
        }
        let pbr = material.pbr_metallic_roughness();
        let [r, g, b, _] = pbr.base_color_factor();
        // The texture's mean linear colour over its opaque texels (its colour scale's
        // reciprocal; 0 in a channel the texture leaves black).
        let mean = texture
            .and_then(|t| self.textures[t as usize].colour_scale())
            .map_or(glam::Vec3::ONE, |s| {
                glam::Vec3::from(s.map(|x| if x > 0.0 { 1.0 / x } else { 0.0 }))
            });
        let o = diffuse_transmission_optics(material, glam::Vec3::new(r, g, b) * mean)
            .map_err(|e| format!("leaf material {label}: {e}"))?;
        if matches!(o, Some((_, true))) {
            self.transmission_textures += 1;
        }
        let o = o.map(|(o, _)| o);
        self.material_optics.insert(material.index(), o);
        Ok(o)
    }
}

/// A textured primitive's coordinates (`None` without them for every vertex): its texture's
/// set, moved by KHR_texture_transform (`uv' = T · R · S · uv`, the extension's order) when the
/// file has one.
fn tex_coords<'a, 's, F>(
    reader: &gltf::mesh::Reader<'a, 's, F>,
    material: &gltf::Material,
    texture: Option<u32>,
    n: usize,
) -> (u32, Option<Vec<[f32; 2]>>)
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    let info = material.pbr_metallic_roughness().base_color_texture();
    let (set, transform) = match (texture, &info) {
        (Some(_), Some(info)) => match info.texture_transform() {
            Some(t) => {
                let (sin, cos) = t.rotation().sin_cos();
                let ([sx, sy], [ox, oy]) = (t.scale(), t.offset());
                (
                    t.tex_coord().unwrap_or(info.tex_coord()),
                    Some([cos * sx, sin * sy, ox, -sin * sx, cos * sy, oy]),
                )
            }
            None => (info.tex_coord(), None),
        },
        _ => (0, None),
    };
    let uvs: Option<Vec<[f32; 2]>> = reader
        .read_tex_coords(set)
        .map(|t| {
            t.into_f32()
                .map(|[u, v]| match transform {
                    Some(m) => [m[0] * u + m[1] * v + m[2], m[3] * u + m[4] * v + m[5]],
                    None => [u, v],
                })
                .collect::<Vec<_>>()
        })
        .filter(|v| v.len() == n);
    (set, uvs)
}

/// How an error names a primitive's material, and how the list of materials met describes it
/// (with its alpha mode when masked).
fn material_label(material: &gltf::Material, masked: bool) -> (String, String) {
    let name = material.name().unwrap_or("");
    let label = match material.index() {
        Some(i) if name.is_empty() => format!("material #{i}"),
        _ if name.is_empty() => "the default material".to_string(),
        _ => format!("`{name}`"),
    };
    let described = if masked {
        format!("{label} (alphaMode {:?})", material.alpha_mode())
    } else {
        label.clone()
    };
    (label, described)
}

impl Placed {
    /// The species' optics from its leaf materials' `KHR_materials_diffuse_transmission`: their
    /// mean weighted by each leaf triangle's opaque area (its area times its texture's coverage
    /// over its texture coordinates), over the triangles whose material has the extension; `None`
    /// when none has it. A warning when only some leaf materials have it.
    fn file_leaf_optics(&self, file: &str, warnings: &mut Vec<String>) -> Option<SpeciesOptics> {
        let (mut weight, mut reflectance, mut transmittance) =
            (0.0f64, glam::DVec3::ZERO, glam::DVec3::ZERO);
        let mut without = 0usize;
        let mut coverage = mesh::Coverage::default();
        for (tri, optics) in self.leaf_tris.iter().zip(&self.leaf_tri_optics) {
            let Some(o) = optics else {
                without += 1;
                continue;
            };
            let [a, b, c] = tri.corners.map(|i| self.mesh.positions[i]);
            let uv = tri.corners.map(|i| self.mesh.uvs[i]);
            let area = 0.5
                * (b - a).cross(c - a).length()
                * coverage.of(&self.textures, tri.texture, uv).0;
            if !area.is_finite() {
                continue;
            }
            weight += area;
            reflectance += o.reflectance.as_dvec3() * area;
            transmittance += o.transmittance.as_dvec3() * area;
        }
        if weight <= 0.0 {
            return None;
        }
        if without > 0 {
            warnings.push(format!(
                "{file}: {without} leaf triangle(s) have a material without {DIFFUSE_TRANSMISSION}; \
                 the species' leaves all take the mean optics of those that have it"
            ));
        }
        Some(SpeciesOptics {
            reflectance: (reflectance / weight).as_vec3(),
            transmittance: (transmittance / weight).as_vec3(),
        })
    }

    /// The texture of a leaf material with a `baseColorTexture`: its colour, and, for an
    /// alpha-tested (`masked`) material, its alpha times its `baseColorFactor`'s, tested at the
    /// cutoff (opaque where the image has no alpha channel, or the material is not masked).
    fn leaf_texture(
        &mut self,
        material: &gltf::Material,
        masked: bool,
        buffers: &[gltf::buffer::Data],
    ) -> Result<Option<u32>, String> {
        let pbr = material.pbr_metallic_roughness();
        let Some(info) = pbr.base_color_texture() else {
            return Ok(None);
        };
        let source = info.texture().source();
        let data = gltf::image::Data::from_source(source.source(), self.base.as_deref(), buffers)
            .map_err(|e| format!("baseColorTexture image #{}: {e}", source.index()))?;
        let image = dynamic_image(data).ok_or_else(|| {
            format!(
                "baseColorTexture image #{}: pixel data does not match its size",
                source.index()
            )
        })?;
        let cutoff = self
            .alpha_cutoff
            .unwrap_or(material.alpha_cutoff().unwrap_or(0.5) as f64);
        // alpha · factor ≥ cutoff ⇔ alpha ≥ cutoff / factor (a zero factor cuts everything).
        let factor = pbr.base_color_factor()[3] as f64;
        let cutoff = if factor > 0.0 {
            cutoff / factor
        } else {
            f64::INFINITY
        };
        let mask = match masked {
            true => LeafTexture::from_image(&image, AlphaSource::Alpha, cutoff),
            false => None,
        }
        .unwrap_or_else(|| LeafTexture::solid_for(&image));
        self.textures.push(mask.with_colour(&image));
        Ok(Some(self.textures.len() as u32 - 1))
    }
}

/// A decoded glTF image as an `image` crate image (8 bits per channel; 16-bit channels keep
/// their high byte, float ones are clamped to [0, 1]); `None` when its pixels do not fill it.
fn dynamic_image(data: gltf::image::Data) -> Option<image::DynamicImage> {
    use gltf::image::Format;
    use image::DynamicImage as D;
    let (w, h) = (data.width, data.height);
    let p = data.pixels;
    let high = |p: &[u8]| p.chunks_exact(2).map(|c| c[1]).collect::<Vec<u8>>();
    let float = |p: &[u8]| {
        p.chunks_exact(4)
            .map(|c| {
                (f32::from_le_bytes([c[0], c[1], c[2], c[3]]).clamp(0.0, 1.0) * 255.0).round() as u8
            })
            .collect::<Vec<u8>>()
    };
    Some(match data.format {
        Format::R8 => D::ImageLuma8(image::GrayImage::from_raw(w, h, p)?),
        Format::R8G8 => D::ImageLumaA8(image::GrayAlphaImage::from_raw(w, h, p)?),
        Format::R8G8B8 => D::ImageRgb8(image::RgbImage::from_raw(w, h, p)?),
        Format::R8G8B8A8 => D::ImageRgba8(image::RgbaImage::from_raw(w, h, p)?),
        Format::R16 => D::ImageLuma8(image::GrayImage::from_raw(w, h, high(&p))?),
        Format::R16G16 => D::ImageLumaA8(image::GrayAlphaImage::from_raw(w, h, high(&p))?),
        Format::R16G16B16 => D::ImageRgb8(image::RgbImage::from_raw(w, h, high(&p))?),
        Format::R16G16B16A16 => D::ImageRgba8(image::RgbaImage::from_raw(w, h, high(&p))?),
        Format::R32G32B32FLOAT => D::ImageRgb8(image::RgbImage::from_raw(w, h, float(&p))?),
        Format::R32G32B32A32FLOAT => D::ImageRgba8(image::RgbaImage::from_raw(w, h, float(&p))?),
    })
}

fn primitive_label(prim: &gltf::Primitive) -> String {
    format!("primitive #{}", prim.index())
}

/// Refuses an accessor whose elements do not fit in its buffer view (or that has none).
fn check_accessor(a: &gltf::Accessor, buffers: &[gltf::buffer::Data]) -> Result<(), String> {
    let Some(view) = a.view() else {
        return Err(format!(
            "accessor {} has no buffer view (sparse accessors are not read)",
            a.index()
        ));
    };
    let element = a.size();
    let stride = view.stride().unwrap_or(element);
    let count = a.count();
    let need = if count == 0 {
        Some(0)
    } else {
        (count - 1)
            .checked_mul(stride)
            .and_then(|b| b.checked_add(element))
            .and_then(|b| b.checked_add(a.offset()))
    };
    let data = buffers.get(view.buffer().index()).map_or(0, |d| d.0.len());
    match need {
        Some(need) if need <= view.length() && view.offset() + view.length() <= data => Ok(()),
        _ => Err(format!(
            "accessor {} claims {count} elements, more than its buffer view holds",
            a.index()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use serde_json::{json, Value};

    /// One mesh of a test file: its material (name, alpha mask), positions, triangle indices.
    struct TestMesh {
        material: &'static str,
        mask: bool,
        positions: Vec<[f32; 3]>,
        indices: Vec<u32>,
    }

    /// `path` loaded at scale 1, Y up, with `leaves` and the file's own alpha cut-off.
    fn load_y(
        path: &Path,
        leaves: &LeafMaterials,
        w: &mut Vec<String>,
    ) -> Result<SpeciesGeometry, ForestError> {
        load(path, leaves, 1.0, UpAxis::Y, None, w)
    }

    fn dir() -> std::path::PathBuf {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let d = std::env::temp_dir().join(format!(
            "sylva-gltf-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Writes `name.gltf` + `name.bin`: the meshes, and `nodes` (JSON node objects whose
    /// `mesh` indexes `meshes`), all roots of the one scene. `edit` may change the JSON.
    fn write(
        dir: &Path,
        name: &str,
        meshes: &[TestMesh],
        nodes: Vec<Value>,
        edit: impl FnOnce(&mut Value),
    ) -> std::path::PathBuf {
        let mut bin: Vec<u8> = Vec::new();
        let (mut views, mut accessors, mut gl_meshes, mut materials) =
            (vec![], vec![], vec![], vec![]);
        for (k, m) in meshes.iter().enumerate() {
            let p0 = bin.len();
            for p in &m.positions {
                for c in p {
                    bin.extend(c.to_le_bytes());
                }
            }
            let i0 = bin.len();
            for i in &m.indices {
                bin.extend(i.to_le_bytes());
            }
            let (lo, hi) =
                m.positions
                    .iter()
                    .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
                        (
                            [lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])],
                            [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])],
                        )
                    });
            views.push(json!({"buffer": 0, "byteOffset": p0, "byteLength": i0 - p0}));
            views.push(json!({"buffer": 0, "byteOffset": i0, "byteLength": bin.len() - i0}));
            accessors.push(json!({"bufferView": 2 * k, "componentType": 5126,
                "count": m.positions.len(), "type": "VEC3", "min": lo, "max": hi}));
            accessors.push(json!({"bufferView": 2 * k + 1, "componentType": 5125,
                "count": m.indices.len(), "type": "SCALAR"}));
            gl_meshes.push(json!({"primitives": [{"attributes": {"POSITION": 2 * k},
                "indices": 2 * k + 1, "material": k}]}));
            let mut mat = json!({"name": m.material});
            if m.mask {
                mat["alphaMode"] = json!("MASK");
            }
            materials.push(mat);
        }
        let roots: Vec<usize> = (0..nodes.len()).collect();
        let mut doc = json!({
            "asset": {"version": "2.0"},
            "buffers": [{"uri": format!("{name}.bin"), "byteLength": bin.len()}],
            "bufferViews": views, "accessors": accessors, "meshes": gl_meshes,
            "materials": materials, "nodes": nodes,
            "scenes": [{"nodes": roots}], "scene": 0
        });
        edit(&mut doc);
        std::fs::write(dir.join(format!("{name}.bin")), bin).unwrap();
        let path = dir.join(format!("{name}.gltf"));
        std::fs::write(&path, serde_json::to_string(&doc).unwrap()).unwrap();
        path
    }

    /// A quad (two triangles, counter-clockwise seen from +Y) of side `s` at height `y`.
    fn quad(material: &'static str, mask: bool, s: f32, y: f32) -> TestMesh {
        let h = s / 2.0;
        TestMesh {
            material,
            mask,
            positions: vec![[-h, y, h], [h, y, h], [h, y, -h], [-h, y, -h]],
            indices: vec![0, 1, 2, 0, 2, 3],
        }
    }

    fn trunk() -> TestMesh {
        TestMesh {
            material: "bark",
            mask: false,
            positions: vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 1.0, 0.0]],
            indices: vec![0, 1, 2],
        }
    }

    fn leaf() -> LeafMaterials {
        LeafMaterials::named("leaf")
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        a.distance(b) < 1e-5
    }

    /// A `MASK` card with a `baseColorTexture` (texture coordinates in a buffer of their own,
    /// the image a PNG beside the file): its leaf carries the opaque area the texture's alpha
    /// times `baseColorFactor`'s alpha leaves at `alphaCutoff`; `species.alpha_cutoff`
    /// overrides; a missing image is an error naming it.
    #[test]
    fn a_masked_card_is_cut_by_its_base_colour_alpha() {
        let d = dir();
        // Alpha 200 in the left quarter of columns, 100 elsewhere.
        image::RgbaImage::from_fn(8, 8, |x, _| {
            image::Rgba([40, 90, 30, if x < 2 { 200 } else { 100 }])
        })
        .save(d.join("card.png"))
        .unwrap();
        let uv: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        std::fs::write(
            d.join("uv.bin"),
            uv.iter()
                .flatten()
                .flat_map(|c| c.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
        .unwrap();
        let textured = |image: &'static str, cutoff: f64, factor: f64| {
            move |doc: &mut Value| {
                doc["buffers"]
                    .as_array_mut()
                    .unwrap()
                    .push(json!({"uri": "uv.bin", "byteLength": 32}));
                let views = doc["bufferViews"].as_array_mut().unwrap();
                views.push(json!({"buffer": 1, "byteOffset": 0, "byteLength": 32}));
                let view = views.len() - 1;
                let accessors = doc["accessors"].as_array_mut().unwrap();
                accessors.push(
                    json!({"bufferView": view, "componentType": 5126, "count": 4, "type": "VEC2"}),
                );
                let accessor = accessors.len() - 1;
                doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = json!(accessor);
                doc["images"] = json!([{"uri": image}]);
                doc["textures"] = json!([{"source": 0}]);
                doc["materials"][0]["alphaCutoff"] = json!(cutoff);
                doc["materials"][0]["pbrMetallicRoughness"] = json!({
                    "baseColorTexture": {"index": 0},
                    "baseColorFactor": [1.0, 1.0, 1.0, factor]
                });
            }
        };
        let nodes = || vec![json!({"mesh": 0})];
        let card = |name: &str, image: &'static str, cutoff: f64, factor: f64| {
            write(
                &d,
                name,
                &[quad("leaf", true, 2.0, 1.0)],
                nodes(),
                textured(image, cutoff, factor),
            )
        };
        let mut w = Vec::new();
        let area = |path: &Path, cutoff: Option<f64>| {
            let g = load(path, &leaf(), 1.0, UpAxis::Y, cutoff, &mut Vec::new()).unwrap();
            assert!(g.alpha_tested());
            g.leaves[0].area
        };
        // 200/255 ≥ 0.5 > 100/255: a quarter of the 4 m² card.
        assert!((area(&card("a", "card.png", 0.5, 1.0), None) - 1.0).abs() < 1e-5);
        // Both above 0.3.
        assert!((area(&card("b", "card.png", 0.3, 1.0), None) - 4.0).abs() < 1e-5);
        // The factor halves the alpha: 100/255 < 0.5 everywhere.
        assert_eq!(area(&card("c", "card.png", 0.3, 0.5), Some(0.5)), 0.0);
        // species.alpha_cutoff overrides the material's.
        assert!((area(&card("d", "card.png", 0.5, 1.0), Some(0.3)) - 4.0).abs() < 1e-5);
        // KHR_texture_transform: u scaled by ½ from the offset ¼ reads the texture's u ∈ [¼, ¾),
        // whose first quarter of columns (u < ¼) is never read: the card is cut everywhere.
        let moved = write(
            &d,
            "f",
            &[quad("leaf", true, 2.0, 1.0)],
            nodes(),
            |doc: &mut Value| {
                textured("card.png", 0.5, 1.0)(doc);
                doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] =
                    json!({"KHR_texture_transform": {"offset": [0.25, 0.0], "scale": [0.5, 1.0]}});
                doc["extensionsUsed"] = json!(["KHR_texture_transform"]);
            },
        );
        assert_eq!(area(&moved, None), 0.0);
        // A textured leaf material on a primitive without texture coordinates.
        let no_uv = write(
            &d,
            "g",
            &[quad("leaf", true, 2.0, 1.0)],
            nodes(),
            |doc: &mut Value| {
                textured("card.png", 0.5, 1.0)(doc);
                doc["meshes"][0]["primitives"][0]["attributes"]
                    .as_object_mut()
                    .unwrap()
                    .remove("TEXCOORD_0");
            },
        );
        let e = load_y(&no_uv, &leaf(), &mut w).unwrap_err().to_string();
        assert!(e.contains("g.gltf") && e.contains("TEXCOORD_0"), "{e}");
        let e = load_y(&card("e", "missing.png", 0.5, 1.0), &leaf(), &mut w)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("e.gltf") && e.contains("`leaf`") && e.contains("image"),
            "{e}"
        );
    }

    /// Node transforms down the tree place a mesh once per node: a leaf quad used by two nodes,
    /// one moved, one turned on its side under a scaled parent.
    #[test]
    fn nodes_place_their_meshes_with_their_whole_transform() {
        let d = dir();
        let half_turn_x = [(0.5f32).sqrt(), 0.0, 0.0, (0.5f32).sqrt()]; // +90° about X
        let path = write(
            &d,
            "nodes",
            &[quad("leaf", false, 1.0, 0.0), trunk()],
            vec![
                json!({"mesh": 0, "translation": [5.0, 2.0, 0.0]}),
                json!({"scale": [2.0, 2.0, 2.0], "children": [2]}),
                json!({"mesh": 0, "rotation": half_turn_x, "translation": [0.0, 3.0, 0.0]}),
                json!({"mesh": 1}),
            ],
            |doc| doc["scenes"][0]["nodes"] = json!([0, 1, 3]),
        );
        let mut w = Vec::new();
        let g = load_y(&path, &leaf(), &mut w).unwrap();
        assert!(w.is_empty(), "{w:?}");
        assert_eq!(g.leaves.len(), 2);
        let mut leaves = g.leaves.clone();
        leaves.sort_by(|a, b| a.centre.x.total_cmp(&b.centre.x));
        // Under the parent's scale 2: at (0, 6, 0), 2 m × 2 m, facing +Z (+Y turned about X).
        assert!(
            close(leaves[0].centre, Vec3::new(0.0, 6.0, 0.0)),
            "{:?}",
            leaves[0]
        );
        assert!(close(leaves[0].normal, Vec3::Z), "{:?}", leaves[0]);
        assert!((leaves[0].area - 4.0).abs() < 1e-5);
        assert!(close(leaves[1].centre, Vec3::new(5.0, 2.0, 0.0)));
        assert!(close(leaves[1].normal, Vec3::Y) && (leaves[1].area - 1.0).abs() < 1e-6);
        assert_eq!(g.bark_indices.len(), 3);
    }

    /// The same tree as OBJ and as glTF gives the same species; `species.scale` and `up` apply.
    #[test]
    fn a_gltf_tree_is_its_obj_twins_species() {
        let d = dir();
        std::fs::write(
            d.join("t.mtl"),
            "newmtl bark\nKd 0.3 0.2 0.1\nnewmtl leaf\nKd 0.1 0.5 0.1\n",
        )
        .unwrap();
        std::fs::write(
            d.join("t.obj"),
            "mtllib t.mtl\nusemtl bark\nv 0 0 0\nv 0.1 0 0\nv 0 1 0\nf 1 2 3\n\
             usemtl leaf\nv -0.5 2 0.5\nv 0.5 2 0.5\nv 0.5 2 -0.5\nv -0.5 2 -0.5\nf 4 5 6\nf 4 6 7\n",
        )
        .unwrap();
        let path = write(
            &d,
            "t",
            &[trunk(), quad("leaf", false, 1.0, 2.0)],
            vec![json!({"mesh": 0}), json!({"mesh": 1})],
            |_| {},
        );
        let mut w = Vec::new();
        for (scale, up) in [(1.0, UpAxis::Y), (2.5, UpAxis::Z)] {
            let obj =
                super::super::obj::load(&d.join("t.obj"), &leaf(), scale, up, 0.5, &mut w).unwrap();
            let gl = load(&path, &leaf(), scale, up, None, &mut w).unwrap();
            assert_eq!(obj.leaves.len(), gl.leaves.len());
            for (a, b) in obj.leaves.iter().zip(&gl.leaves) {
                assert!(
                    close(a.centre, b.centre) && close(a.normal, b.normal),
                    "{a:?} {b:?}"
                );
                assert!((a.area - b.area).abs() < 1e-6);
            }
            assert_eq!(obj.bark_indices.len(), gl.bark_indices.len());
        }
        assert!(w.is_empty(), "{w:?}");
    }

    /// Without a name, the alpha-tested materials are the leaves; with none, the error lists
    /// the materials.
    #[test]
    fn without_a_name_alpha_masked_materials_are_leaves() {
        let d = dir();
        let cards = write(
            &d,
            "cards",
            &[trunk(), quad("Leaf_Cards", true, 1.0, 2.0)],
            vec![json!({"mesh": 0}), json!({"mesh": 1})],
            |_| {},
        );
        let mut w = Vec::new();
        let g = load_y(&cards, &LeafMaterials::AlphaMapped, &mut w).unwrap();
        assert_eq!(g.leaves.len(), 1);
        // (Masked without a texture: nothing cuts it.)
        assert!(!g.alpha_tested() && w.is_empty(), "{w:?}");
        let plain = write(
            &d,
            "plain",
            &[trunk(), quad("foliage", false, 1.0, 2.0)],
            vec![json!({"mesh": 0}), json!({"mesh": 1})],
            |_| {},
        );
        let e = load_y(&plain, &LeafMaterials::AlphaMapped, &mut w)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("plain.gltf")
                && e.contains("`foliage`")
                && e.contains("species.leaf_material"),
            "{e}"
        );
    }

    /// Bad files fail with the file named and what is wrong, never a panic.
    #[test]
    fn bad_files_are_errors_naming_the_file() {
        let d = dir();
        let meshes = || [trunk(), quad("leaf", false, 1.0, 2.0)];
        let nodes = || vec![json!({"mesh": 0}), json!({"mesh": 1})];
        let mut cases: Vec<(std::path::PathBuf, &str)> = vec![
            (d.join("missing.gltf"), "cannot read"),
            (
                write(&d, "ext", &meshes(), nodes(), |doc| {
                    doc["extensionsUsed"] = json!(["EXT_made_up"]);
                    doc["extensionsRequired"] = json!(["EXT_made_up"]);
                }),
                "\"EXT_made_up\": Unsupported extension",
            ),
            (
                write(&d, "nomesh", &meshes(), nodes(), |doc| {
                    doc["nodes"] = json!([{"name": "empty"}]);
                    doc["scenes"][0]["nodes"] = json!([0]);
                }),
                "no triangles",
            ),
            (
                write(&d, "huge", &meshes(), nodes(), |doc| {
                    doc["accessors"][2]["count"] = json!(1_000_000_000u64);
                }),
                "claims 1000000000 elements",
            ),
            (
                write(&d, "nobin", &meshes(), nodes(), |doc| {
                    doc["buffers"][0]["uri"] = json!("gone.bin");
                }),
                "cannot load its buffers",
            ),
        ];
        std::fs::write(d.join("garbage.glb"), b"glTF\x02\x00\x00\x00not really").unwrap();
        cases.push((d.join("garbage.glb"), "not a valid glTF"));
        std::fs::write(d.join("text.gltf"), "{ this is not json").unwrap();
        cases.push((d.join("text.gltf"), "not a valid glTF"));
        for (path, says) in cases {
            let mut w = Vec::new();
            let e = load_y(&path, &leaf(), &mut w).unwrap_err().to_string();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            assert!(e.contains(&name) && e.contains(says), "{name}: {e}");
        }
    }

    /// Leaf optics from `KHR_materials_diffuse_transmission`: two leaf materials (quads of 1 and
    /// 4 m²) split their diffuse light as the extension does, the species takes their
    /// area-weighted mean; a factor outside [0, 1] is an error naming the file and the
    /// material; without the extension the file gives no optics.
    #[test]
    fn diffuse_transmission_gives_the_leaf_optics() {
        let d = dir();
        let meshes = || {
            [
                quad("leaf", false, 1.0, 1.0),
                quad("leaf2", false, 2.0, 2.0),
                trunk(),
            ]
        };
        let nodes = || (0..3).map(|k| json!({"mesh": k})).collect::<Vec<_>>();
        let both = LeafMaterials::named("leaf*");
        let with = |t: f64| {
            move |doc: &mut Value| {
                doc["materials"][0]["pbrMetallicRoughness"] =
                    json!({"baseColorFactor": [0.4, 0.4, 0.4, 1.0]});
                doc["materials"][0]["extensions"] = json!({DIFFUSE_TRANSMISSION: {
                    "diffuseTransmissionFactor": t, "diffuseTransmissionColorFactor": [1.0, 1.0, 1.0]}});
                doc["materials"][1]["pbrMetallicRoughness"] =
                    json!({"baseColorFactor": [0.8, 0.8, 0.8, 1.0]});
                doc["materials"][1]["extensions"] = json!({DIFFUSE_TRANSMISSION: {
                    "diffuseTransmissionFactor": 0.25, "diffuseTransmissionColorFactor": [0.8, 0.4, 0.2]}});
                doc["extensionsUsed"] = json!([DIFFUSE_TRANSMISSION]);
            }
        };
        let path = write(&d, "dt", &meshes(), nodes(), with(0.5));
        let mut w = Vec::new();
        let g = load_y(&path, &both, &mut w).unwrap();
        assert!(w.is_empty(), "{w:?}");
        let o = g.file_leaf_optics.expect("the file's optics");
        // (1 m² · (0.2, 0.5) + 4 m² · (0.6, 0.25·(0.8, 0.4, 0.2))) / 5 m².
        assert!(
            close(o.reflectance, Vec3::splat((0.2 + 4.0 * 0.6) / 5.0)),
            "{o:?}"
        );
        assert!(
            close(
                o.transmittance,
                (Vec3::splat(0.5) + 4.0 * 0.25 * Vec3::new(0.8, 0.4, 0.2)) / 5.0
            ),
            "{o:?}"
        );
        let bad = write(&d, "dt-bad", &meshes(), nodes(), with(1.5));
        let e = load_y(&bad, &both, &mut w).unwrap_err().to_string();
        assert!(
            e.contains("dt-bad.gltf")
                && e.contains("`leaf`")
                && e.contains("diffuseTransmissionFactor"),
            "{e}"
        );
        let plain = write(&d, "plain", &meshes(), nodes(), |_| {});
        let g = load_y(&plain, &both, &mut w).unwrap();
        assert_eq!(g.file_leaf_optics, None);
    }
}
