// Direct-light visibility shared by the forward pass and the per-leaf direct pass (one
// implementation of eq. 4-8/4-9's V·Att and of the sky visibility). The includer declares `frame`
// and, per SUN_MODE/SKY_MODE, `shadow_map` (SHADING_SHADOW_MAP), `canopy` (SHADING_CANOPY_DENSITY, the leaf-area
// density) and `sky_visibility_field` (SHADING_SKY_VISIBILITY).
#ifndef SYLVA_LIGHTING_GLSL
#define SYLVA_LIGHTING_GLSL

#if SUN_MODE >= 3 || SKY_MODE == 2
vec3 canopy_uvw(vec3 p) {
    return (p - frame.canopy_origin.xyz) * frame.canopy_inv_extent.xyz;
}
bool inside_canopy(vec3 uvw) {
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
        if (!inside_canopy(uvw)) break;
        optical_depth += textureLod(canopy, uvw, 0.0).r * step_len;
        t += step_len;
    }
    return exp(-frame.canopy_origin.w * optical_depth);
}
#endif

#if SUN_MODE >= 2
// 3×3 PCF of one shadow-map layer: nine bilinear comparison taps one texel apart. In texel units
// (sample at s = base + f) those weigh the texels base−1 … base+2 by (1 − f, 1, 1, f)/3 per axis;
// two bilinear taps per axis give exactly that filter (the first over base−1, base at fraction
// 1/(2 − f), weight (2 − f)/3; the second over base+1, base+2 at f/(1 + f), weight (1 + f)/3),
// so four taps replace the nine. textureGrad with zero gradients: the map has one level, and
// compute shaders have no implicit derivatives.
float shadow_lit(vec3 p, vec3 n_sun, float layer) {
    vec3 q = p + n_sun * frame.shadow_params.x;
    vec4 c = frame.light_view_proj * vec4(q, 1.0);
    vec3 s = c.xyz / c.w;
    vec2 uv = s.xy * 0.5 + 0.5;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0))) || s.z <= 0.0)
        return 1.0; // outside the map, or nearer the sun than any caster: nothing shadows it
    // Beyond the map's far plane (an infinite ground past the trees): behind every caster, so it
    // is compared at the far plane itself.
    s.z = min(s.z, 1.0);
    float texel = frame.shadow_params.w;
    vec2 st = uv / texel - 0.5;
    vec2 base = floor(st);
    vec2 f = st - base;
    // Tap positions (texel units, + 0.5 → uv) and weights per axis.
    vec2 pos_a = base - 1.0 + 1.0 / (2.0 - f), pos_b = base + 1.0 + f / (1.0 + f);
    vec2 w_a = (2.0 - f) / 3.0, w_b = (1.0 + f) / 3.0;
    vec2 uv_a = (pos_a + 0.5) * texel, uv_b = (pos_b + 0.5) * texel;
    float lit = w_a.x * w_a.y * textureGrad(shadow_map, vec4(uv_a.x, uv_a.y, layer, s.z), vec2(0.0), vec2(0.0))
              + w_b.x * w_a.y * textureGrad(shadow_map, vec4(uv_b.x, uv_a.y, layer, s.z), vec2(0.0), vec2(0.0))
              + w_a.x * w_b.y * textureGrad(shadow_map, vec4(uv_a.x, uv_b.y, layer, s.z), vec2(0.0), vec2(0.0))
              + w_b.x * w_b.y * textureGrad(shadow_map, vec4(uv_b.x, uv_b.y, layer, s.z), vec2(0.0), vec2(0.0));
    return lit;
}
#endif

#if SUN_MODE >= 1
// V·Att of eq. 4-9 at p (in the frame of FrameUniforms), for the face whose normal n_sun points to the sun.
float sun_visibility(vec3 p, vec3 n_sun) {
#if SUN_MODE == 2
    return shadow_lit(p, n_sun, frame.shadow_params.y);
#elif SUN_MODE == 3
    return shadow_lit(p, n_sun, frame.shadow_params.z) * sun_attenuation(p);
#elif SUN_MODE == 4
    // Opaque occluders are exact; where leaves block the sun, foliage transmits statistically.
    float leaf_lit = shadow_lit(p, n_sun, frame.shadow_params.y);
    return shadow_lit(p, n_sun, frame.shadow_params.z) * mix(sun_attenuation(p), 1.0, leaf_lit);
#else
    return 1.0;
#endif
}
#endif

#if SKY_MODE >= 1
// The sky's V of eq. 4-11 at p (in the frame) for the faces of normal n and −n: 1 in the open;
// among the trees the canopy field's transmittance toward the sky, cosine-weighted about each
// face's normal, V(±n) = w₀ ± w·n (forest::canopy::SkyVisibility), corrected by the surface's
// measured sky view fit = (a, b): V' = min(1, a V^b) (forest::canopy::SkyViewFit,
// docs/lighting.md "The measured sky view").
vec2 sky_visibility_both_faces(vec3 p, vec3 n, vec2 fit) {
#if SKY_MODE == 2
    vec3 uvw = canopy_uvw(p);
    if (inside_canopy(uvw)) {
        vec4 w = textureLod(sky_visibility_field, uvw, 0.0);
        float d = dot(w.yzw, n);
        vec2 v = clamp(vec2(w.x + d, w.x - d), 0.0, 1.0);
        return min(vec2(1.0), fit.x * pow(v, vec2(fit.y)));
    }
#endif
    return vec2(1.0);
}
#endif

#endif
