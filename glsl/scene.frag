#version 460
// Forward shading of leaves, bark and ground: L_sun (eq. 4-9) and L_sky (eq. 4-11) per pixel.
// Variants (build.rs): SUN_MODE 0 no sun, 1 unoccluded, 2 shadow map, 3 density, 4 hybrid;
// SKY_MODE 0 no sky, 1 sky unoccluded, 2 sky with canopy visibility.
#include "shared.glsl"

layout(push_constant) uniform PushBlock { DrawPush push; };
layout(set = 0, binding = 0) uniform FrameBlock { FrameUniforms frame; };
layout(std430, set = 0, binding = 2) readonly buffer Materials { MaterialData materials[]; };
layout(set = 0, binding = 3) uniform sampler2D leaf_alpha;
#if SUN_MODE >= 2
layout(set = 0, binding = 4) uniform sampler2DArrayShadow shadow_map;
#endif
#if SUN_MODE >= 3 || SKY_MODE == 2
// r: leaf-area density u_L (m²/m³); g: sky visibility (cosine-weighted transmittance).
layout(set = 0, binding = 5) uniform sampler3D canopy;
#endif

layout(location = 0) in vec3 v_position;
layout(location = 1) in vec3 v_normal;
layout(location = 2) in vec2 v_uv;
layout(location = 3) flat in uint v_leaf;
layout(location = 4) flat in uint v_material;

#if SUN_MODE >= 1
layout(location = 0) out vec4 out_sun;
#define SKY_LOCATION 1
#else
#define SKY_LOCATION 0
#endif
#if SKY_MODE >= 1
layout(location = SKY_LOCATION) out vec4 out_sky;
#endif

#if SUN_MODE >= 3 || SKY_MODE == 2
vec3 canopy_uvw(vec3 p) {
    return (p - frame.canopy_origin.xyz) * frame.canopy_inv_extent.xyz;
}
bool inside(vec3 uvw) {
    return all(greaterThanEqual(uvw, vec3(0.0))) && all(lessThanEqual(uvw, vec3(1.0)));
}
#endif

#if SUN_MODE >= 3
// Beer–Lambert attenuation exp(−K ∫ u_L ds) along the sun ray through the canopy field (eq. 4-8).
float sun_attenuation(vec3 p) {
    vec3 d = frame.sun_direction.xyz;
    float step_len = frame.canopy_inv_extent.w;
    // Leave the leaf's own cell first: its area is in the density it would otherwise cross.
    float t = 0.5 * step_len;
    float optical_depth = 0.0;
    for (int i = 0; i < 512; ++i) {
        vec3 uvw = canopy_uvw(p + d * t);
        if (!inside(uvw)) break;
        optical_depth += textureLod(canopy, uvw, 0.0).r * step_len;
        t += step_len;
    }
    return exp(-frame.canopy_origin.w * optical_depth);
}
#endif

#if SUN_MODE >= 2
// 3×3 PCF of one shadow-map layer (each tap a 2×2 hardware comparison).
float shadow_lit(vec3 p, vec3 n_sun, float layer) {
    vec3 q = p + n_sun * frame.shadow_params.x;
    vec4 c = frame.light_view_proj * vec4(q, 1.0);
    vec3 s = c.xyz / c.w;
    vec2 uv = s.xy * 0.5 + 0.5;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0))) || s.z <= 0.0 || s.z >= 1.0)
        return 1.0; // outside the map: nothing casts a shadow there
    float texel = frame.shadow_params.w;
    float lit = 0.0;
    for (int y = -1; y <= 1; ++y)
        for (int x = -1; x <= 1; ++x)
            lit += texture(shadow_map, vec4(uv + vec2(x, y) * texel, layer, s.z));
    return lit / 9.0;
}
#endif

void main() {
    bool is_leaf = v_leaf != BARK;
    if (is_leaf && push.alpha_tested != 0u && texture(leaf_alpha, v_uv).r < 0.5) discard;

    vec3 n = normalize(v_normal);
    // The camera is at the origin (camera-relative positions): the eye sees the face toward it.
    vec3 n_eye = dot(n, -v_position) >= 0.0 ? n : -n;
    MaterialData m = materials[v_material];
    // f for light arriving on the eye's side (reflection) and on the other side (transmission).
    vec3 f_same = (is_leaf ? m.leaf_reflectance.rgb : m.albedo.rgb) / PI;
    vec3 f_other = is_leaf ? m.leaf_transmittance.rgb / PI : vec3(0.0);

#if SUN_MODE >= 1
    vec3 w_s = frame.sun_direction.xyz;
    float cos_s = dot(n_eye, w_s);
    vec3 f = cos_s >= 0.0 ? f_same : f_other;
    // The lit face's normal: shadow lookups step toward the sun off the surface.
    vec3 n_sun = cos_s >= 0.0 ? n_eye : -n_eye;
    float visibility = 1.0;
#if SUN_MODE == 2
    visibility = shadow_lit(v_position, n_sun, frame.shadow_params.y);
#elif SUN_MODE == 3
    visibility = shadow_lit(v_position, n_sun, frame.shadow_params.z) * sun_attenuation(v_position);
#elif SUN_MODE == 4
    // Opaque occluders are exact; where leaves block the sun, foliage transmits statistically.
    float leaf_lit = shadow_lit(v_position, n_sun, frame.shadow_params.y);
    visibility = shadow_lit(v_position, n_sun, frame.shadow_params.z)
               * mix(sun_attenuation(v_position), 1.0, leaf_lit);
#endif
    out_sun = vec4(f * visibility * frame.sun_irradiance.rgb * abs(cos_s), 1.0);
#endif

#if SKY_MODE >= 1
    float sky_visibility = 1.0;
#if SKY_MODE == 2
    vec3 uvw = canopy_uvw(v_position);
    if (inside(uvw)) sky_visibility = textureLod(canopy, uvw, 0.0).g;
#endif
    vec3 e_eye = sh9_irradiance(frame.sky_sh, n_eye);
    vec3 e_other = sh9_irradiance(frame.sky_sh, -n_eye);
    out_sky = vec4(sky_visibility * (f_same * e_eye + f_other * e_other), 1.0);
#endif
}
