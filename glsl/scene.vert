#version 460
// Trees (instanced) and ground: camera-relative world position, leaf id, material; with BARK_IND
// the bark vertices' indirect irradiance from the exchange.
#include "shared.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in uint in_leaf;
layout(location = 2) in vec3 in_normal;
layout(location = 3) in vec2 in_uv;

layout(set = 0, binding = 0) uniform FrameBlock { FrameUniforms frame; };
layout(std430, set = 0, binding = 1) readonly buffer Instances { InstanceData instances[]; };

layout(location = 0) out vec3 v_position;
layout(location = 1) out vec3 v_normal;
layout(location = 2) out vec2 v_uv;
layout(location = 3) flat out uint v_leaf;
layout(location = 4) flat out uint v_material;
// Bark in the exchange (BARK_IND): the E_ind of this bark vertex's element (its outer face),
// interpolated across the bark like the ground between its patches; v_bark = 1 where it applies.
#if BARK_IND
layout(location = 5) out vec3 v_bark_e;
layout(location = 6) flat out uint v_bark;
layout(std430, set = 0, binding = 6) readonly buffer LeafIndirect { vec4 e_ind[]; };
#endif

void main() {
    InstanceData inst = instances[gl_InstanceIndex];
    // `precise` (no contraction into FMAs, no reassociation): the depth pre-pass and the shading
    // pass run this shader in two pipelines, and the shading pass tests depth EQUAL, so both must
    // compute every position identically whatever the compiler makes of the rest of each.
    precise vec4 world = inst.model * vec4(in_position, 1.0);
    v_position = world.xyz;
    // Rotation about Y and uniform scale only: the upper 3×3 maps normals up to a scale.
    v_normal = normalize(mat3(inst.model) * in_normal);
    v_uv = in_uv;
    v_leaf = in_leaf == BARK ? BARK : inst.ids.x + in_leaf;
    v_material = inst.ids.y;
#if BARK_IND
    v_bark_e = vec3(0.0);
    v_bark = 0u;
    if (in_leaf == BARK && inst.ids.w == 1u) {
        v_bark_e = e_ind[2u * (inst.ids.z + uint(gl_VertexIndex))].rgb;
        v_bark = 1u;
    }
#endif
    precise vec4 clip = frame.view_proj * world;
    gl_Position = clip;
}
