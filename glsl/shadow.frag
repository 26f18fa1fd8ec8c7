#version 460
// Alpha test of leaves in the shadow map (same texture and threshold as the forward pass). Only
// the draws a leaf alpha cuts run it; the others draw depth alone (src/passes/shadow.rs).
#include "shared.glsl"

layout(push_constant) uniform PushBlock { DrawPush push; };
layout(set = 0, binding = SHADING_LEAF_TEXTURE) uniform sampler2DArray leaf_alpha;
layout(location = 0) in vec2 v_uv;

void main() {
    if (texture(leaf_alpha, vec3(v_uv, float(push.alpha_layer))).a < 0.5) discard;
}
