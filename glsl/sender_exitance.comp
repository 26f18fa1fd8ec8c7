#version 460
// The cached exchange's senders (docs/indirect.md "Cached pair weights"): before each bounce, the
// exitance of both faces of every sender in the octree's Morton order, as one texel: the six
// channels over their largest, m, as half floats (each within 2^-11 m) and m itself, so that a
// pair term fetches its sender once, without the Morton index (glsl/indirect.comp PAIR_CACHE).
#include "shared.glsl"

layout(local_size_x = 64) in;
layout(push_constant) uniform PushBlock { ExchangePush push; };
layout(std430, set = 0, binding = SENDERS_SORTED) readonly buffer Sorted { uint sorted_leaves[]; };
layout(std430, set = 0, binding = SENDERS_EXITANCE_IN) readonly buffer ExitanceIn { vec4 b_in[]; };
layout(std430, set = 0, binding = SENDERS_SENDERS) writeonly buffer Senders { uvec4 senders[]; };

void main() {
    uint j = gl_GlobalInvocationID.x;
    // grid_dims.y: senders in the Morton order (the dispatch is rounded up to whole groups).
    if (j >= push.grid_dims.y) return;
    uint i = sorted_leaves[j];
    vec3 bf = b_in[2u * i].rgb, bb = b_in[2u * i + 1u].rgb;
    float m = max(max(max(bf.r, bf.g), bf.b), max(max(bb.r, bb.g), bb.b));
    float inv = m > 0.0 ? 1.0 / m : 0.0;
    senders[j] = uvec4(packHalf2x16(bf.rg * inv), packHalf2x16(vec2(bf.b, bb.r) * inv),
                       packHalf2x16(bb.gb * inv), floatBitsToUint(m));
}
