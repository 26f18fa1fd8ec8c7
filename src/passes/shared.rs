//! Structs shared by the CPU and the shaders, declared once here (`#[repr(C)]`, std430-compatible:
//! only 16-byte members or explicit padding) and mirrored in `glsl/shared.glsl`. The test
//! `shared_layout_matches_glsl` parses the header and checks every size and offset.

use bytemuck::{Pod, Zeroable};

/// Marks a vertex/fragment of bark or ground (no leaf id); mirrors `BARK` in shared.glsl.
pub const BARK: u32 = crate::forest::BARK;

/// Per-frame constants (uniform buffer, `bindings::shading::FRAME` and `bindings::sky::FRAME`).
/// All positions are relative to the renderer's frame origin, the centre of the scene's bounds
/// (`Renderer::frame_origin`), rounded to `f32` only after that subtraction in `f64`: a forest far
/// from the world's origin, or seen from far away, keeps the precision of its own size.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FrameUniforms {
    /// Frame → clip (the eye's translation folded in, in `f64`, before the cast).
    pub view_proj: [[f32; 4]; 4],
    /// Clip → camera-relative point (the eye at the origin): the camera rays' directions (sky
    /// background), exact at any distance of the eye from the frame's origin.
    pub inv_view_proj_eye: [[f32; 4]; 4],
    /// Frame → sun clip space (xy in [-1,1], depth in [0,1]).
    pub light_view_proj: [[f32; 4]; 4],
    /// xyz: the eye in the frame; w unused.
    pub eye_position: [f32; 4],
    /// xyz: the unit view direction; w: 1 for an orthographic camera (every camera ray along
    /// xyz), 0 for a perspective one (rays from `eye_position`).
    pub view_direction: [f32; 4],
    /// xyz: unit direction toward the sun (docs/lighting.md "Conventions"); w unused.
    pub sun_direction: [f32; 4],
    /// rgb: `E_sun` (eq. 4-9); w unused.
    pub sun_irradiance: [f32; 4],
    /// xyz: min corner of the canopy field in the frame; w: extinction `K` (eq. 4-8).
    pub canopy_origin: [f32; 4],
    /// xyz: 1 / extent of the canopy field (m⁻¹); w: its cell size (m), the march step.
    pub canopy_inv_extent: [f32; 4],
    /// x: normal offset (m) of shadow lookups; y: full (leaves+bark) layer; z: opaque layer;
    /// w: shadow texel size in uv.
    pub shadow_params: [f32; 4],
    /// Sky radiance projected on SH bands 0..2 (eq. 4-11 with the irradiance convolution).
    pub sky_sh: [[f32; 4]; 9],
    /// x: equirect sky texture height (rows), y: 1 if a sky texture is bound; zw unused.
    pub sky_params: [f32; 4],
    /// Ground patches of the exchange: xyz centre of patch (0, 0) in the frame; w: patch edge (m).
    pub ground_patches: [f32; 4],
    /// x: patches per side; y: element index of patch (0, 0); z: 1 when the ground takes part in
    /// the exchange; w: the ground's material index.
    pub ground_ids: [u32; 4],
    /// rgb: exitance (radiance) of the ground beyond the square (open ground under the sun and
    /// the sky, `ground.extent = "infinite"`; zero for a square); w unused.
    pub ground_beyond: [f32; 4],
    /// x: 1 when the indirect image shows neighbours per leaf in false colour; yzw unused.
    pub display: [f32; 4],
}

/// One drawn instance: the vertex stage's per-instance attributes (binding 1,
/// `passes::INSTANCE_ATTRIBUTES`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct InstanceData {
    /// Tree-local → world in the frame (rotation about Y, uniform scale, translation).
    pub model: [[f32; 4]; 4],
    /// x: global id of the instance's first leaf; y: material index; z: exchange element of a bark
    /// vertex minus `gl_VertexIndex` (mod 2³²); w: 1 when its bark is in the exchange.
    pub ids: [u32; 4],
    /// Its material (`MaterialData` at `ids.y`), copied: the vertex stage reads it as attributes
    /// with the rest of the instance instead of loading it per vertex.
    pub leaf_reflectance: [f32; 4],
    pub leaf_transmittance: [f32; 4],
    pub albedo: [f32; 4],
    pub sky_view: [f32; 4],
}

/// Optical properties per species (and one last entry for the ground).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct MaterialData {
    /// rgb `ρ_r`.
    pub leaf_reflectance: [f32; 4],
    /// rgb `ρ_t`.
    pub leaf_transmittance: [f32; 4],
    /// rgb albedo `a` of bark (or of the ground); w: 1 for a one-sided element of the exchange
    /// (the ground), 0 otherwise.
    pub albedo: [f32; 4],
    /// The measured correction of the canopy field's sky visibility
    /// (`forest::canopy::SkyViewFit`, `V' = min(1, a·V^b)`): xy `(a, b)` of the element's own
    /// faces (a leaf's, or a bark element's), zw of the species' bark surfaces as drawn.
    pub sky_view: [f32; 4],
}

/// Push constants of the scene and shadow draws.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct DrawPush {
    /// 1 when the drawn leaves are cut by a leaf alpha texture.
    pub alpha_tested: u32,
    /// Which layer of the leaf texture array cuts them.
    pub alpha_layer: u32,
    pub pad: [u32; 2],
    /// rgb: the layer's colour scale (`LeafTexture::colour_scale`); w: 1 when the layer has
    /// colours (the forward pass tints the leaves' optics), 0 otherwise.
    pub colour_scale: [f32; 4],
}

/// Push constants of the tone-map pass.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TonemapPush {
    pub width: u32,
    pub height: u32,
    /// Bit i adds the forward pass's image i (`TonemapPass::new`'s order).
    pub image_mask: u32,
    pub exposure: f32,
    /// `display::ToneCurve::code`: 0 clamp, 1 filmic.
    pub curve: u32,
    pub pad: [u32; 3],
}

/// Push constants of `glsl/resolve.comp`: the output size and the samples per pixel side.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ResolvePush {
    pub width: u32,
    pub height: u32,
    pub factor: u32,
    pub pad: u32,
}

/// One leaf of the exchange (storage buffer indexed by the global leaf id).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct LeafGpu {
    /// xyz: centre relative to the cloud origin (m); w: visible area `A` (m², docs/lighting.md).
    pub centre_area: [f32; 4],
    /// xyz: unit front normal; w: species index (an exact small integer).
    pub normal_species: [f32; 4],
}

/// The kernel of one species (the receiving leaf's).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct KernelGpu {
    /// x: `σ`; y: neighbour radius² (0: no indirect for the species); z: 0 Gaussian, 1 Laplacian;
    /// w: `1/(2σ²)` (Gaussian) or `1/σ` (Laplacian).
    pub params: [f32; 4],
    /// x: near radius² (m²); y: opening² (the octree walk's criterion, `FarField::accepts`).
    pub far_field: [f32; 4],
    /// xy: `(a, b)` of the closure `min(1, a G^b)` (`indirect::SpeciesKernel::closure`); zw unused.
    pub closure: [f32; 4],
}

/// One node of the far field's octree (`indirect::tree::TreeNode`), depth-first order.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct NodeGpu {
    /// xyz: box min of the senders' centres (cloud frame); w: 1 for a bucket.
    pub box_lo: [f32; 4],
    /// xyz: box max; w: `Σ A`.
    pub box_hi: [f32; 4],
    /// xyz: area-weighted centroid; w: mean sender area.
    pub centroid_mean: [f32; 4],
    /// `Σ A n nᵀ`: xx, yy, zz; w unused.
    pub tensor_diag: [f32; 4],
    /// `Σ A n nᵀ`: xy, xz, yz; w unused.
    pub tensor_off: [f32; 4],
    /// x, y: senders `sorted[x..y]`; z: the node after the subtree; w: far slot or `u32::MAX`.
    pub links: [u32; 4],
}

/// What a node's senders emit (`indirect::tree::NodeExitance`), written by `node_exitance.comp`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct NodeExitanceGpu {
    pub s: [f32; 4],
    pub t: [[f32; 4]; 6],
    pub v: [[f32; 4]; 3],
    pub b_max: [f32; 4],
    /// With the ground in the exchange: the senders' `GroundFit`s weighted by their exitance
    /// (`indirect::ExchangeTree::far_fits`), the view through which a ground patch sees the node.
    pub ground_fit: [f32; 4],
}

/// Push constants of the per-leaf passes.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ExchangePush {
    /// xyz: grid min corner relative to the cloud origin; w: cell size (m).
    pub grid_origin: [f32; 4],
    /// xyz: cells per axis (with a far field x: octree nodes, and for `node_exitance.comp`
    /// y: far slots); w: element count.
    pub grid_dims: [u32; 4],
    /// xyz: cloud origin − frame origin, for the lookups of `FrameUniforms` (shadow map, canopy
    /// field); w unused.
    pub cloud_to_frame: [f32; 4],
    /// xyz: centre of ground patch (0, 0) relative to the cloud origin; w: patch edge (m).
    pub ground_origin: [f32; 4],
    /// x: patches per side; y: element of patch (0, 0); z: 1 when the ground is exchanged;
    /// w: the ground's material index.
    pub ground_ids: [u32; 4],
    /// rgb: exitance (radiance) of the ground beyond the square, as
    /// [`FrameUniforms::ground_beyond`]; w unused.
    pub ground_beyond: [f32; 4],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::indirect::{GroundFit, GroundView};
    use std::collections::HashMap;

    /// std430 size and alignment of the GLSL types the header uses.
    fn glsl_type(ty: &str) -> (usize, usize) {
        match ty {
            "mat4" => (64, 16),
            "vec4" | "uvec4" | "ivec4" => (16, 16),
            "float" | "uint" | "int" => (4, 4),
            other => panic!("shared.glsl uses type `{other}` the layout test does not know"),
        }
    }

    /// Parses `struct Name { type member[N]; ... };` blocks from the header into std430 offsets.
    fn glsl_layouts() -> HashMap<String, (usize, Vec<(String, usize)>)> {
        let src = include_str!("../../glsl/shared.glsl");
        let mut out = HashMap::new();
        let mut rest = src;
        while let Some(i) = rest.find("struct ") {
            rest = &rest[i + 7..];
            let name = rest.split_whitespace().next().unwrap().to_string();
            let body_start = rest.find('{').unwrap() + 1;
            let body_end = rest.find("};").unwrap();
            // Comments may hold `;`: drop them before splitting the declarations.
            let body: String = rest[body_start..body_end]
                .lines()
                .map(|l| l.split("//").next().unwrap_or(""))
                .collect::<Vec<_>>()
                .join("\n");
            let (mut offset, mut align_max, mut members) = (0usize, 16usize, Vec::new());
            for decl in body.split(';') {
                let decl = decl
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .collect::<Vec<_>>()
                    .join(" ");
                let mut it = decl.split_whitespace();
                let (Some(ty), Some(var)) = (it.next(), it.next()) else {
                    continue;
                };
                let (var, count) = match var.split_once('[') {
                    Some((v, n)) => (
                        v.to_string(),
                        n.trim_end_matches(']').parse::<usize>().unwrap(),
                    ),
                    None => (var.to_string(), 1),
                };
                let (size, align) = glsl_type(ty);
                align_max = align_max.max(align);
                offset = offset.div_ceil(align) * align;
                members.push((var, offset));
                offset += size * count;
            }
            let size = offset.div_ceil(align_max) * align_max;
            out.insert(name, (size, members));
            rest = &rest[body_end..];
        }
        out
    }

    macro_rules! check {
        ($layouts:expr, $ty:ty, [$($field:ident),*]) => {{
            let name = stringify!($ty);
            let (size, members) = $layouts.get(name).unwrap_or_else(|| panic!("{name} missing from shared.glsl"));
            assert_eq!(*size, std::mem::size_of::<$ty>(), "size of {name}");
            let rust: Vec<(String, usize)> = vec![$((stringify!($field).to_string(), std::mem::offset_of!($ty, $field))),*];
            assert_eq!(&rust, members, "members and offsets of {name}");
        }};
    }

    #[test]
    fn shared_layout_matches_glsl() {
        let l = glsl_layouts();
        check!(
            l,
            FrameUniforms,
            [
                view_proj,
                inv_view_proj_eye,
                light_view_proj,
                eye_position,
                view_direction,
                sun_direction,
                sun_irradiance,
                canopy_origin,
                canopy_inv_extent,
                shadow_params,
                sky_sh,
                sky_params,
                ground_patches,
                ground_ids,
                ground_beyond,
                display
            ]
        );
        check!(
            l,
            InstanceData,
            [
                model,
                ids,
                leaf_reflectance,
                leaf_transmittance,
                albedo,
                sky_view
            ]
        );
        check!(
            l,
            MaterialData,
            [leaf_reflectance, leaf_transmittance, albedo, sky_view]
        );
        check!(l, DrawPush, [alpha_tested, alpha_layer, pad, colour_scale]);
        check!(
            l,
            TonemapPush,
            [width, height, image_mask, exposure, curve, pad]
        );
        check!(l, ResolvePush, [width, height, factor, pad]);
        check!(l, LeafGpu, [centre_area, normal_species]);
        check!(l, GroundView, [transmittances]);
        check!(l, GroundFit, [slope_offset]);
        check!(l, KernelGpu, [params, far_field, closure]);
        check!(
            l,
            NodeGpu,
            [
                box_lo,
                box_hi,
                centroid_mean,
                tensor_diag,
                tensor_off,
                links
            ]
        );
        check!(l, NodeExitanceGpu, [s, t, v, b_max, ground_fit]);
        check!(
            l,
            ExchangePush,
            [
                grid_origin,
                grid_dims,
                cloud_to_frame,
                ground_origin,
                ground_ids,
                ground_beyond
            ]
        );
        assert_eq!(l.len(), 13, "every struct of shared.glsl is checked here");
    }
}
