#version 460
// Trees (instanced) and ground: camera-relative world position, leaf id, material.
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

void main() {
    InstanceData inst = instances[gl_InstanceIndex];
    vec4 world = inst.model * vec4(in_position, 1.0);
    v_position = world.xyz;
    // Rotation about Y and uniform scale only: the upper 3×3 maps normals up to a scale.
    v_normal = normalize(mat3(inst.model) * in_normal);
    v_uv = in_uv;
    v_leaf = in_leaf == BARK ? BARK : inst.ids.x + in_leaf;
    v_material = inst.ids.y;
    gl_Position = frame.view_proj * world;
}
