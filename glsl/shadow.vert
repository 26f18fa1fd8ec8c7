#version 460
// Sun shadow map: depth of leaves and bark seen from the sun.
#include "shared.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 3) in vec2 in_uv;

// Per instance (binding 1, src/passes/mod.rs INSTANCE_ATTRIBUTES): InstanceData's model matrix.
layout(location = 4) in mat4 inst_model;

layout(set = 0, binding = SHADING_FRAME) uniform FrameBlock { FrameUniforms frame; };

layout(location = 0) out vec2 v_uv;

void main() {
    v_uv = in_uv;
    gl_Position = frame.light_view_proj * (inst_model * vec4(in_position, 1.0));
}
