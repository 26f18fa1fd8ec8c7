#version 460
// Depth pre-pass of the forward pass: the leaves' alpha test (the shadow map's texture and
// threshold) writes the visible surface's depth, so that the shading pass (scene.frag, depth
// test EQUAL, no discard) shades each visible sample once instead of every covered fragment.
#include "shared.glsl"

layout(push_constant) uniform PushBlock { DrawPush push; };
layout(set = 0, binding = SHADING_LEAF_TEXTURE) uniform sampler2DArray leaf_alpha;
layout(location = 2) in vec2 v_uv;

// Coverage samples per pixel of the attachments (render.msaa): 1, or 4 at Vulkan's standard
// sample positions, each tested against the leaf alpha.
layout(constant_id = 0) const uint COVERAGE_SAMPLES = 1u;

// Bit i set where sample i of this pixel lies on the leaf's opaque part (alpha ≥ 0.5, the
// single-sample test at each sample): uv moved from the pixel centre by the screen-space
// derivatives to Vulkan's standard 4-sample positions.
int leaf_coverage() {
    const vec2 positions[4] = vec2[](vec2(0.375, 0.125), vec2(0.875, 0.375), vec2(0.125, 0.625), vec2(0.625, 0.875));
    vec2 du = dFdx(v_uv), dv = dFdy(v_uv);
    int mask = 0;
    [[unroll]] for (int i = 0; i < 4; ++i) {
        vec2 o = positions[i] - 0.5;
        if (texture(leaf_alpha, vec3(v_uv + du * o.x + dv * o.y, float(push.alpha_layer))).a >= 0.5) mask |= 1 << i;
    }
    return mask;
}

void main() {
    // Every sample the rasteriser covers, unless the leaf's alpha cuts some (ANDed with coverage).
    gl_SampleMask[0] = -1;
    if (push.alpha_tested != 0u) {
        if (COVERAGE_SAMPLES == 4u) {
            int mask = leaf_coverage();
            if (mask == 0) discard;
            gl_SampleMask[0] = mask;
        } else if (texture(leaf_alpha, vec3(v_uv, float(push.alpha_layer))).a < 0.5) {
            discard;
        }
    }
}
