#version 460
// Sum of the requested images × exposure, through the tone curve (clamp or filmic), sRGB-encoded,
// packed RGBA8 (docs/lighting.md "Display"; the CPU oracle is src/display.rs). The forward pass's
// IMAGES images (each one light component, or their sum) at TONEMAP_IMAGE_0 …; bit i of
// `image_mask` adds image i.
#include "shared.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(push_constant) uniform PushBlock { TonemapPush push; };
layout(set = 0, binding = TONEMAP_IMAGE_0, rgba32f) uniform readonly image2D image0;
#if IMAGES >= 2
layout(set = 0, binding = TONEMAP_IMAGE_1, rgba32f) uniform readonly image2D image1;
#endif
#if IMAGES >= 3
layout(set = 0, binding = TONEMAP_IMAGE_2, rgba32f) uniform readonly image2D image2;
#endif
layout(std430, set = 0, binding = TONEMAP_PIXELS) writeonly buffer Pixels { uint pixels[]; };

// Narkowicz 2015 ACES fit (display::filmic).
vec3 filmic(vec3 x) {
    x = max(x, vec3(0.0));
    return clamp(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
}

float srgb(float c) {
    return c <= 0.0031308 ? 12.92 * c : 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= push.width || p.y >= push.height) return;
    vec3 c = vec3(0.0);
    if ((push.image_mask & 1u) != 0u) c += imageLoad(image0, ivec2(p)).rgb;
#if IMAGES >= 2
    if ((push.image_mask & 2u) != 0u) c += imageLoad(image1, ivec2(p)).rgb;
#endif
#if IMAGES >= 3
    if ((push.image_mask & 4u) != 0u) c += imageLoad(image2, ivec2(p)).rgb;
#endif
    c *= push.exposure;
    c = push.curve == 1u ? filmic(c) : clamp(c, 0.0, 1.0);
    uvec3 b = uvec3(round(vec3(srgb(c.r), srgb(c.g), srgb(c.b)) * 255.0));
    pixels[p.y * push.width + p.x] = b.r | (b.g << 8) | (b.b << 16) | (255u << 24);
}
