#version 460
// Supersample resolve: each output pixel is the mean of its factor × factor samples, a box filter
// over the pixel (the path tracer's pixel filter, reference/mod.rs), per image of the forward
// pass (IMAGES of them: image i's samples at RESOLVE_SAMPLES_i, its pixels at RESOLVE_PIXELS_i).
#include "shared.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(push_constant) uniform PushBlock { ResolvePush push; };
layout(set = 0, binding = RESOLVE_SAMPLES_0, rgba32f) uniform readonly image2D samples0;
layout(set = 0, binding = RESOLVE_PIXELS_0, rgba32f) uniform writeonly image2D pixels0;
#if IMAGES >= 2
layout(set = 0, binding = RESOLVE_SAMPLES_1, rgba32f) uniform readonly image2D samples1;
layout(set = 0, binding = RESOLVE_PIXELS_1, rgba32f) uniform writeonly image2D pixels1;
#endif
#if IMAGES >= 3
layout(set = 0, binding = RESOLVE_SAMPLES_2, rgba32f) uniform readonly image2D samples2;
layout(set = 0, binding = RESOLVE_PIXELS_2, rgba32f) uniform writeonly image2D pixels2;
#endif

// Mean of the samples of pixel p in `samples`, stored into `pixels`.
#define RESOLVE(samples, pixels)                                                  \
    {                                                                             \
        vec4 sum = vec4(0.0);                                                     \
        for (uint j = 0u; j < push.factor; ++j)                                   \
            for (uint i = 0u; i < push.factor; ++i)                               \
                sum += imageLoad(samples, ivec2(p * push.factor + uvec2(i, j)));  \
        imageStore(pixels, ivec2(p), sum / float(push.factor * push.factor));     \
    }

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= push.width || p.y >= push.height) return;
    RESOLVE(samples0, pixels0)
#if IMAGES >= 2
    RESOLVE(samples1, pixels1)
#endif
#if IMAGES >= 3
    RESOLVE(samples2, pixels2)
#endif
}
