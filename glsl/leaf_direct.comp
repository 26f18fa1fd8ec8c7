#version 460
// Per-leaf direct light (the light each leaf re-emits into the exchange): the sun (eq. 4-9, with
// the same visibility as the forward pass, at the leaf's centre; over a ground patch, its mean on
// a 4 × 4 grid) and the sky (eq. 4-11) on each
// face, turned into the exitance B_front, B_back of the two-sided leaf (eq. 4-7).
// Variants: SUN_MODE, SKY_MODE as scene.frag; IRRADIANCE 1 also writes each face's direct
// irradiance E_front, E_back (the per-leaf fluxes of `sylva render --leaf-flux`).
#include "shared.glsl"

layout(local_size_x = 64) in;
layout(push_constant) uniform PushBlock { ExchangePush push; };
layout(set = 0, binding = SHADING_FRAME) uniform FrameBlock { FrameUniforms frame; };
layout(std430, set = 0, binding = SHADING_LEAVES) readonly buffer Leaves { LeafGpu leaves[]; };
layout(std430, set = 0, binding = SHADING_MATERIALS) readonly buffer Materials { MaterialData materials[]; };
#if SUN_MODE >= 2
layout(set = 0, binding = SHADING_SHADOW_MAP) uniform sampler2DArrayShadow shadow_map;
#endif
#if SUN_MODE >= 3
layout(set = 0, binding = SHADING_CANOPY_DENSITY) uniform sampler3D canopy;
#endif
#if SKY_MODE == 2
layout(set = 0, binding = SHADING_SKY_VISIBILITY) uniform sampler3D sky_visibility_field;
#endif
layout(std430, set = 0, binding = SHADING_DIRECT_EXITANCE) writeonly buffer DirectExitance { vec4 b_direct[]; };
#if IRRADIANCE == 1
layout(std430, set = 0, binding = SHADING_DIRECT_IRRADIANCE) writeonly buffer DirectIrradiance { vec4 e_direct[]; };
#endif

#include "lighting.glsl"

void main() {
    uint l = gl_GlobalInvocationID.x;
    if (l >= push.grid_dims.w) return;
    LeafGpu leaf = leaves[l];
    vec3 n = leaf.normal_species.xyz;
    vec3 p = leaf.centre_area.xyz + push.cloud_to_frame.xyz;
    MaterialData m = materials[uint(leaf.normal_species.w)];
    vec3 e_front = vec3(0.0), e_back = vec3(0.0);
#if SUN_MODE >= 1
    float cos_s = dot(n, frame.sun_direction.xyz);
    vec3 n_sun = cos_s >= 0.0 ? n : -n;
    float lit = 0.0;
    uint patch_index = l - push.ground_ids.y;
    if (push.ground_ids.z == 1u && l >= push.ground_ids.y
            && patch_index < push.ground_ids.x * push.ground_ids.x) {
        // A ground patch sends the mean of the sun on its square, not a point sample of a
        // shadow pattern finer than the patch (a 4 × 4 grid over it).
        float edge = push.ground_origin.w;
        for (uint i = 0u; i < 16u; ++i) {
            vec2 o = (vec2(float(i % 4u), float(i / 4u)) + 0.5) / 4.0 - 0.5;
            lit += sun_visibility(p + vec3(o.x, 0.0, o.y) * edge, n_sun);
        }
        lit /= 16.0;
    } else {
        lit = sun_visibility(p, n_sun);
    }
    vec3 e_sun = frame.sun_irradiance.rgb * abs(cos_s) * lit;
    if (cos_s >= 0.0) e_front += e_sun; else e_back += e_sun;
#endif
#if SKY_MODE >= 1
    vec3 sky_front, sky_back;
    sh9_irradiance_both_faces(frame.sky_sh, n, sky_front, sky_back);
    vec2 v = sky_visibility_both_faces(p, n, m.sky_view.xy);
    e_front += v.x * sky_front;
    e_back += v.y * sky_back;
#endif
    if (m.albedo.w > 0.5) e_back = vec3(0.0); // one-sided (the ground): nothing from below
    vec3 rr = m.leaf_reflectance.rgb, rt = m.leaf_transmittance.rgb;
    b_direct[2u * l] = vec4((rr * e_front + rt * e_back) / PI, 0.0);
    b_direct[2u * l + 1u] = vec4((rr * e_back + rt * e_front) / PI, 0.0);
#if IRRADIANCE == 1
    e_direct[2u * l] = vec4(e_front, 0.0);
    e_direct[2u * l + 1u] = vec4(e_back, 0.0);
#endif
}
