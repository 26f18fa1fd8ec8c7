#version 460
// Trees (instanced) and ground: world position in the frame (relative to the scene's centre), leaf id; with BARK_IND
// the bark vertices' indirect irradiance from the exchange. What is constant over a leaf is
// computed here, once per vertex instead of once per shaded sample (4 × 4 per pixel), and handed
// to scene.frag: the material's f (flat), a leaf's sky irradiance on both faces (the SH at its
// normal, the same at its four vertices: exact for a planar leaf) and, with LEAF_IND, its E_ind
// on both faces (flat, by leaf id).
#include "shared.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in uint in_leaf;
layout(location = 2) in vec3 in_normal;
layout(location = 3) in vec2 in_uv;

#ifndef DEPTH_ONLY
#define DEPTH_ONLY 0
#endif

// Per instance (binding 1, src/passes/mod.rs INSTANCE_ATTRIBUTES): InstanceData's model matrix
// and, but for the pre-pass, its ids and material.
layout(location = 4) in mat4 inst_model;
#if !DEPTH_ONLY
layout(location = 8) in uvec4 inst_ids;
layout(location = 9) in vec4 inst_leaf_reflectance;
layout(location = 10) in vec4 inst_leaf_transmittance;
layout(location = 11) in vec4 inst_albedo;
layout(location = 12) in vec4 inst_sky_view;
#endif

layout(set = 0, binding = SHADING_FRAME) uniform FrameBlock { FrameUniforms frame; };

layout(location = 0) out vec3 v_position;
layout(location = 1) out vec3 v_normal;
layout(location = 2) out vec2 v_uv;
layout(location = 3) flat out uint v_leaf;
// Bark in the exchange (BARK_IND): the E_ind of this bark vertex's element (its outer face),
// interpolated across the bark like the ground between its patches; v_bark = 1 where it applies.
#if BARK_IND
layout(location = 5) out vec3 v_bark_e;
layout(location = 6) flat out uint v_bark;
#endif
#if LEAF_IND || BARK_IND
layout(std430, set = 0, binding = SHADING_LEAF_INDIRECT) readonly buffer LeafIndirect { vec4 e_ind[]; };
#endif
// f for light arriving on the face the eye sees (reflection) and on the other (transmission).
layout(location = 7) flat out vec3 v_f_same;
layout(location = 8) flat out vec3 v_f_other;
// A leaf's sky irradiance E_SH(n) and E_SH(−n), n its front normal (zero for bark and ground,
// whose normals curve or whose triangles are large: scene.frag evaluates theirs per sample).
layout(location = 9) out vec3 v_sky_front;
layout(location = 10) out vec3 v_sky_back;
#if LEAF_IND
// A leaf's E_ind on its front and back faces (zero for bark and ground).
layout(location = 11) flat out vec3 v_e_front;
layout(location = 12) flat out vec3 v_e_back;
#endif
// The measured correction (a, b) of the canopy field's sky visibility for this surface: the
// species' leaves' or its bark's (MaterialData.sky_view).
layout(location = 13) flat out vec2 v_sky_view;

void main() {
    // `precise` (no contraction into FMAs, no reassociation): the depth pre-pass (DEPTH_ONLY 1)
    // and the shading pass run this shader in two pipelines, and the shading pass tests depth
    // EQUAL, so both must compute every position identically whatever the compiler makes of the
    // rest of each: the same two `precise` expressions in both variants.
    precise vec4 world = inst_model * vec4(in_position, 1.0);
#if DEPTH_ONLY
    // The pre-pass needs the position and, for the leaves' alpha test, the uv: nothing else is
    // computed or interpolated (on a CPU device the vertex stage runs on one thread, and every
    // output is a plane equation per triangle).
    v_uv = in_uv;
#else
    v_position = world.xyz;
    // Rotation about Y and uniform scale only: the upper 3×3 maps normals up to a scale.
    v_normal = normalize(mat3(inst_model) * in_normal);
    v_uv = in_uv;
    v_leaf = in_leaf == BARK ? BARK : inst_ids.x + in_leaf;
    bool is_leaf = in_leaf != BARK;
    MaterialData m = MaterialData(inst_leaf_reflectance, inst_leaf_transmittance, inst_albedo,
                                  inst_sky_view);
    v_sky_view = is_leaf ? m.sky_view.xy : m.sky_view.zw;
    v_f_same = (is_leaf ? m.leaf_reflectance.rgb : m.albedo.rgb) / PI;
    v_f_other = is_leaf ? m.leaf_transmittance.rgb / PI : vec3(0.0);
    v_sky_front = vec3(0.0);
    v_sky_back = vec3(0.0);
    if (is_leaf) sh9_irradiance_both_faces(frame.sky_sh, v_normal, v_sky_front, v_sky_back);
#if LEAF_IND
    v_e_front = is_leaf ? e_ind[2u * v_leaf].rgb : vec3(0.0);
    v_e_back = is_leaf ? e_ind[2u * v_leaf + 1u].rgb : vec3(0.0);
#endif
#if BARK_IND
    v_bark_e = vec3(0.0);
    v_bark = 0u;
    if (in_leaf == BARK && inst_ids.w == 1u) {
        v_bark_e = e_ind[2u * (inst_ids.z + uint(gl_VertexIndex))].rgb;
        v_bark = 1u;
    }
#endif
#endif
    precise vec4 clip = frame.view_proj * world;
    gl_Position = clip;
}
