#version 460
// Sky background: the radiance the camera sees straight from the sky (part of the `sky` component).
#include "shared.glsl"

layout(set = 0, binding = SKY_FRAME) uniform FrameBlock { FrameUniforms frame; };
layout(set = 0, binding = SKY_RADIANCE) uniform sampler2D sky_equirect;

layout(location = 0) in vec2 v_ndc;
layout(location = SKY_LOCATION) out vec4 out_sky;
// The sun and indirect components of the background are zero; written (not masked) so that every
// attachment shares one blend state (no independentBlend feature needed).
#if SKY_LOCATION == 1
layout(location = 0) out vec4 out_sun;
#endif
#if HAS_IND
layout(location = SKY_LOCATION + 1) out vec4 out_indirect;
#endif

void main() {
#if SKY_LOCATION == 1
    out_sun = vec4(0.0, 0.0, 0.0, 1.0);
#endif
#if HAS_IND
    out_indirect = vec4(0.0, 0.0, 0.0, 1.0);
#endif
    // The pixel's point on the near plane (depth 1 with reversed Z; depth 0 is at infinity and
    // has w = 0), camera-relative: its direction is the ray's.
    vec4 near = frame.inv_view_proj_eye * vec4(v_ndc, 1.0, 1.0);
    // An orthographic camera's rays are parallel: every pixel looks along the view direction.
    vec3 d = frame.view_direction.w > 0.5 ? frame.view_direction.xyz : normalize(near.xyz / near.w);
    if (d.y <= 0.0) { // zero below the horizon (docs/lighting.md): beyond a square ground is black (an infinite one is drawn over it)
        out_sky = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    // Equirect mapping (docs/lighting.md "Sky"): u = atan2(x, −z)/2π, row j at θ = j·π/(H−1).
    float u = fract(atan(d.x, -d.z) / (2.0 * PI));
    float h = frame.sky_params.x;
    float v = (acos(clamp(d.y, -1.0, 1.0)) / PI * (h - 1.0) + 0.5) / h;
    out_sky = vec4(textureLod(sky_equirect, vec2(u, v), 0.0).rgb, 1.0);
}
