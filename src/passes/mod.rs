//! One file per pass, each owning its pipeline, layouts and resources, recording into a command
//! buffer it is given. Passes receive what they need as arguments.

/// The descriptor binding slots, declared once for the passes, build.rs and the GLSL.
pub mod bindings;
pub mod geometry;
pub mod resolve;
pub mod roofline;
pub mod scene;
pub mod shadow;
pub mod shared;
pub mod sky;
pub mod tonemap;
/// The shader variants' keys and macro definitions, declared once for the passes and build.rs.
pub mod variants;

use crate::forest::Vertex;
use ash::vk;
use std::mem::offset_of;

/// Vertex layout of `forest::Vertex` (binding 0), shared by the scene and shadow pipelines: the
/// inputs at locations 0–3 of `glsl/scene.vert` and `glsl/shadow.vert` (checked by the test
/// below against the shaders' declarations).
pub const VERTEX_STRIDE: u32 = std::mem::size_of::<Vertex>() as u32;
pub const VERTEX_ATTRIBUTES: &[(u32, vk::Format, u32)] = &[
    (
        0,
        vk::Format::R32G32B32_SFLOAT,
        offset_of!(Vertex, position) as u32,
    ),
    (1, vk::Format::R32_UINT, offset_of!(Vertex, leaf) as u32),
    (
        2,
        vk::Format::R32G32B32_SFLOAT,
        offset_of!(Vertex, normal) as u32,
    ),
    (3, vk::Format::R32G32_SFLOAT, offset_of!(Vertex, uv) as u32),
];

/// The shadow pipeline and the forward pass's depth pre-pass read positions and texture
/// coordinates only.
pub const POSITION_UV_ATTRIBUTES: &[(u32, vk::Format, u32)] =
    &[VERTEX_ATTRIBUTES[0], VERTEX_ATTRIBUTES[3]];

/// Per-instance layout of `shared::InstanceData` (binding 1, one element per instance): the model
/// matrix's four columns (locations 4–7, a `mat4` input), its ids (location 8) and its material
/// (locations 9–11). Instance data read as vertex attributes is fetched by the vertex stage's
/// input path; read from a storage buffer at `gl_InstanceIndex` it was a load per vertex (on a
/// CPU device, per SIMD lane).
pub const INSTANCE_STRIDE: u32 = std::mem::size_of::<shared::InstanceData>() as u32;
const MODEL: u32 = offset_of!(shared::InstanceData, model) as u32;
pub const INSTANCE_ATTRIBUTES: &[(u32, vk::Format, u32)] = &[
    (4, vk::Format::R32G32B32A32_SFLOAT, MODEL),
    (5, vk::Format::R32G32B32A32_SFLOAT, MODEL + 16),
    (6, vk::Format::R32G32B32A32_SFLOAT, MODEL + 32),
    (7, vk::Format::R32G32B32A32_SFLOAT, MODEL + 48),
    (
        8,
        vk::Format::R32G32B32A32_UINT,
        offset_of!(shared::InstanceData, ids) as u32,
    ),
    (
        9,
        vk::Format::R32G32B32A32_SFLOAT,
        offset_of!(shared::InstanceData, leaf_reflectance) as u32,
    ),
    (
        10,
        vk::Format::R32G32B32A32_SFLOAT,
        offset_of!(shared::InstanceData, leaf_transmittance) as u32,
    ),
    (
        11,
        vk::Format::R32G32B32A32_SFLOAT,
        offset_of!(shared::InstanceData, albedo) as u32,
    ),
    (
        12,
        vk::Format::R32G32B32A32_SFLOAT,
        offset_of!(shared::InstanceData, sky_view) as u32,
    ),
];

/// The shadow pipeline and the depth pre-pass read the model matrix only.
pub const INSTANCE_MODEL_ATTRIBUTES: &[(u32, vk::Format, u32)] = INSTANCE_ATTRIBUTES.split_at(4).0;

#[cfg(test)]
mod tests {
    use super::*;

    /// The formats a GLSL vertex input of `ty` takes, one per location it fills.
    fn formats_of(ty: &str) -> Vec<vk::Format> {
        match ty {
            "vec2" => vec![vk::Format::R32G32_SFLOAT],
            "vec3" => vec![vk::Format::R32G32B32_SFLOAT],
            "vec4" => vec![vk::Format::R32G32B32A32_SFLOAT],
            "uint" => vec![vk::Format::R32_UINT],
            "uvec4" => vec![vk::Format::R32G32B32A32_UINT],
            "mat4" => vec![vk::Format::R32G32B32A32_SFLOAT; 4],
            other => panic!("a vertex input of type `{other}` the test does not know"),
        }
    }

    /// `layout(location = N) in TYPE name;` of `src`: (location, format) of each location filled.
    fn glsl_inputs(src: &str) -> Vec<(u32, vk::Format)> {
        let mut out = Vec::new();
        for line in src.lines().map(str::trim) {
            let Some(rest) = line.strip_prefix("layout(location = ") else {
                continue;
            };
            let (loc, decl) = rest.split_once(')').expect("layout(location = N)");
            let mut words = decl.split_whitespace();
            if words.next() != Some("in") {
                continue;
            }
            let ty = words.next().expect("an input's type");
            let loc: u32 = loc.parse().expect("a location number");
            for (k, f) in formats_of(ty).into_iter().enumerate() {
                out.push((loc + k as u32, f));
            }
        }
        out
    }

    /// The binding slots are declared in one place only: no shader in `glsl/` writes a binding
    /// number (each names a slot of `bindings`, which build.rs defines), every slot a shader
    /// names is declared, and within an interface each slot has one name and one number.
    #[test]
    fn binding_slots_are_declared_once() {
        let declared: Vec<String> = bindings::defines().into_iter().map(|d| d.0).collect();
        let mut used = 0;
        for entry in std::fs::read_dir("glsl").expect("glsl/") {
            let path = entry.expect("a glsl/ entry").path();
            let src = std::fs::read_to_string(&path).expect("a shader");
            for (n, line) in src.lines().enumerate() {
                let Some((_, rest)) = line.split_once("binding = ") else {
                    continue;
                };
                let slot: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                let at = format!("{}:{}", path.display(), n + 1);
                assert!(
                    !slot.starts_with(|c: char| c.is_ascii_digit()),
                    "{at}: a binding number ({slot}) instead of a slot of passes::bindings"
                );
                assert!(declared.contains(&slot), "{at}: `{slot}` is not declared");
                used += 1;
            }
        }
        assert!(used >= 80, "only {used} bindings found in glsl/");
        for (prefix, slots) in bindings::INTERFACES {
            for (i, (name, slot)) in slots.iter().enumerate() {
                for (other, other_slot) in &slots[..i] {
                    assert_ne!(name, other, "{prefix}: {name} declared twice");
                    assert_ne!(
                        slot, other_slot,
                        "{prefix}: {name} and {other} share slot {slot}"
                    );
                }
            }
        }
    }

    /// The variants build.rs compiled are the ones `variants::all` declares, each once: a key a
    /// pass builds from its variant type names a compiled shader.
    #[test]
    fn every_declared_variant_is_compiled_once() {
        let declared: Vec<String> = variants::all().into_iter().map(|v| v.key).collect();
        let compiled: Vec<&str> = crate::gpu::shaders::SHADERS.iter().map(|s| s.0).collect();
        let mut unique = declared.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), declared.len(), "a key declared twice");
        assert_eq!(compiled.len(), declared.len());
        for k in &declared {
            assert!(compiled.contains(&k.as_str()), "{k} not compiled");
        }
        // The keys the passes build for a few settings are among them.
        let some = [
            variants::Indirect {
                tree: 4,
                next: true,
                ground: true,
                lanes: 8,
                cache: 2,
            }
            .variant()
            .key,
            variants::SceneFrag {
                sun: 2,
                sky: 2,
                ind: 3,
                total: true,
            }
            .variant()
            .key,
        ];
        for k in some {
            assert!(declared.contains(&k), "{k}");
        }
    }

    /// Every vertex input of the shaders that read the forest's vertices and instances is an
    /// attribute the pipelines bind, at the same location and of the same format; and the
    /// attributes cover their structs' fields in order, within the stride.
    #[test]
    fn vertex_inputs_match_the_shaders() {
        let attributes: Vec<(u32, vk::Format)> = VERTEX_ATTRIBUTES
            .iter()
            .chain(INSTANCE_ATTRIBUTES)
            .map(|&(l, f, _)| (l, f))
            .collect();
        for (name, src) in [
            ("scene.vert", include_str!("../../glsl/scene.vert")),
            ("shadow.vert", include_str!("../../glsl/shadow.vert")),
        ] {
            let inputs = glsl_inputs(src);
            assert!(!inputs.is_empty(), "{name}: no vertex inputs found");
            for i in &inputs {
                assert!(
                    attributes.contains(i),
                    "{name}: input {i:?} is no attribute"
                );
            }
        }
        for (attrs, stride) in [
            (VERTEX_ATTRIBUTES, VERTEX_STRIDE),
            (INSTANCE_ATTRIBUTES, INSTANCE_STRIDE),
        ] {
            for w in attrs.windows(2) {
                assert!(w[0].2 < w[1].2, "attributes in field order: {w:?}");
            }
            assert!(attrs.iter().all(|a| a.2 < stride));
        }
    }
}
