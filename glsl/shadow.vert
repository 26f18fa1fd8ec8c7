#version 460
// Sun shadow map: depth of leaves and bark seen from the sun.
#include "shared.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 3) in vec2 in_uv;

layout(set = 0, binding = 0) uniform FrameBlock { FrameUniforms frame; };
layout(std430, set = 0, binding = 1) readonly buffer Instances { InstanceData instances[]; };

layout(location = 0) out vec2 v_uv;

void main() {
    InstanceData inst = instances[gl_InstanceIndex];
    v_uv = in_uv;
    gl_Position = frame.light_view_proj * (inst.model * vec4(in_position, 1.0));
}
