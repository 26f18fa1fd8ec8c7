#version 460
// Forward shading of leaves, bark and ground: L_sun (eq. 4-9), L_sky (eq. 4-11) per pixel and
// L_ind = (ρ_r E_ind(eye side) + ρ_t E_ind(other side))/π of the leaf (docs/lighting.md).
// Variants (build.rs): SUN_MODE 0 no sun, 1 unoccluded, 2 shadow map, 3 density, 4 hybrid;
// SKY_MODE 0 no sky, 1 sky unoccluded, 2 sky with canopy visibility; IND_MODE 0 no indirect,
// 1 per-leaf (E_ind fetched by leaf id), 2 per-fragment (the thesis: the kernel sum over the
// leaf's neighbour list evaluated here, for every pixel), 3 per-leaf with bark elements (their
// E_ind interpolated from scene.vert/ind3); TOTAL_ONLY 1 writes one image, the three's sum
// (passes::scene::Outputs::Total), instead of one image per component.
#include "shared.glsl"

layout(set = 0, binding = SHADING_FRAME) uniform FrameBlock { FrameUniforms frame; };
layout(push_constant) uniform PushBlock { DrawPush push; };
// The leaf textures: sRGB-encoded colour in rgb (the optics' pattern), the alpha mask in a
// (scene_depth.frag).
layout(set = 0, binding = SHADING_LEAF_TEXTURE) uniform sampler2DArray leaf_texture;
layout(std430, set = 0, binding = SHADING_MATERIALS) readonly buffer Materials { MaterialData materials[]; };
#if SUN_MODE >= 2
layout(set = 0, binding = SHADING_SHADOW_MAP) uniform sampler2DArrayShadow shadow_map;
#endif
#if SUN_MODE >= 3
// The canopy field's leaf-area density u_L (m²/m³).
layout(set = 0, binding = SHADING_CANOPY_DENSITY) uniform sampler3D canopy;
#endif
#if SKY_MODE == 2
// The canopy field's sky visibility per cell (forest::canopy::SkyVisibility).
layout(set = 0, binding = SHADING_SKY_VISIBILITY) uniform sampler3D sky_visibility_field;
#endif
#if IND_MODE == 1 || IND_MODE == 3
layout(std430, set = 0, binding = SHADING_LEAF_INDIRECT) readonly buffer LeafIndirect { vec4 e_ind[]; };
layout(std430, set = 0, binding = SHADING_DIRECT_EXITANCE) readonly buffer DirectExitance { vec4 b_direct[]; };
layout(std430, set = 0, binding = SHADING_NEIGHBOUR_COUNT) readonly buffer NeighbourCount { uint neighbour_count[]; };
// The same E_ind as texels: the ground's four patches per sample are read through the texture
// path (on a CPU device a storage-buffer load at a varying index is a loop over the lanes).
layout(set = 0, binding = SHADING_INDIRECT_TEXELS) uniform samplerBuffer e_ind_texels;
// The ground's exitance after the bounces: B_direct + a·E_ind/π of its patches.
#define GROUND_B(k) (b_direct[2u * (k)].rgb + materials[frame.ground_ids.w].albedo.rgb / PI * e_ind[2u * (k)].rgb)
#include "exchange.glsl"
#elif IND_MODE == 2
layout(std430, set = 0, binding = SHADING_LEAVES) readonly buffer Leaves { LeafGpu leaves[]; };
layout(std430, set = 0, binding = SHADING_DIRECT_EXITANCE) readonly buffer DirectExitance { vec4 b_direct[]; };
layout(std430, set = 0, binding = SHADING_KERNELS) readonly buffer Kernels { KernelGpu kernels[]; };
layout(std430, set = 0, binding = SHADING_LIST_OFFSETS) readonly buffer ListOffsets { uint list_offsets[]; };
layout(std430, set = 0, binding = SHADING_NEIGHBOUR_LISTS) readonly buffer Lists { uint neighbour_list[]; };
#define EXCHANGE_B(slot) b_direct[slot]
#include "exchange.glsl"
#endif

#include "lighting.glsl"

// Shading inputs at the centroid of the covered samples (never extrapolated off the triangle).
layout(location = 0) centroid in vec3 v_position;
layout(location = 1) centroid in vec3 v_normal;
layout(location = 2) centroid in vec2 v_uv;
layout(location = 3) flat in uint v_leaf;
#if IND_MODE == 3
layout(location = 5) in vec3 v_bark_e; // bark in the exchange: E_ind on its outer face
layout(location = 6) flat in uint v_bark;
#endif
// Computed once per vertex (scene.vert): the material's f, a leaf's sky irradiance on its front
// and back faces and, per leaf, its E_ind on both.
layout(location = 7) flat in vec3 v_f_same;
layout(location = 8) flat in vec3 v_f_other;
layout(location = 9) in vec3 v_sky_front;
layout(location = 10) in vec3 v_sky_back;
#if IND_MODE == 1 || IND_MODE == 3
layout(location = 11) flat in vec3 v_e_front;
layout(location = 12) flat in vec3 v_e_back;
#endif
#if SKY_MODE == 2
layout(location = 13) flat in vec2 v_sky_view; // the measured sky view (a, b): scene.vert
#endif

#if TOTAL_ONLY
layout(location = 0) out vec4 out_total;
#else
#if SUN_MODE >= 1
layout(location = 0) out vec4 out_sun;
#define SKY_LOCATION 1
#else
#define SKY_LOCATION 0
#endif
#if SKY_MODE >= 1
layout(location = SKY_LOCATION) out vec4 out_sky;
#define IND_LOCATION (SKY_LOCATION + 1)
#else
#define IND_LOCATION SKY_LOCATION
#endif
#if IND_MODE >= 1
layout(location = IND_LOCATION) out vec4 out_indirect;
#endif
#endif

// The kind of surface this pipeline shades (passes::geometry::Surface, specialization
// constants): a CPU device runs both sides of every branch its lanes could take, so the code of
// the other surfaces is compiled out instead of branched around.
layout(constant_id = 0) const uint SURFACE = 0u; // 0 leaf, 1 bark, 2 ground
layout(constant_id = 1) const uint COLOURED = 0u; // 1: a leaf texture with colours

void main() {
    // The depth pre-pass (scene_depth.frag) cut the leaves by their alpha: only the visible
    // surface's samples pass the EQUAL depth test, and nothing here discards (early depth test).
    const bool is_leaf = SURFACE == 0u;

    // (the ground's normal is +Y exactly: passes::geometry draws it flat)
    vec3 n = SURFACE == 2u ? vec3(0.0, 1.0, 0.0) : normalize(v_normal);
    // The eye sees the face toward it (positions relative to the frame's origin); an orthographic
    // camera's rays all run along the view direction.
    vec3 to_eye = frame.view_direction.w > 0.5 ? -frame.view_direction.xyz : frame.eye_position.xyz - v_position;
    bool eye_on_front = dot(n, to_eye) >= 0.0;
    vec3 n_eye = eye_on_front ? n : -n;
    // Each component's radiance toward the eye (zero for a light the scene does not have).
    vec3 l_sun = vec3(0.0), l_sky = vec3(0.0), l_ind = vec3(0.0);
    // f for light arriving on the eye's side (reflection) and on the other side (transmission).
    vec3 f_same = v_f_same;
    vec3 f_other = v_f_other;
    if (COLOURED == 1u) {
        // A coloured leaf texture: the texel's colour over the texture's mean scales the
        // species' optics (docs/assets.md "Leaf cards"; LeafTexture::tint).
        // (Decoded here as src/display.rs srgb_decode does: the same linear colour as the path
        // tracer's, where llvmpipe's sRGB formats decode by an approximation.)
        vec3 c = texture(leaf_texture, vec3(v_uv, float(push.alpha_layer))).rgb;
        vec3 linear = mix(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, lessThanEqual(c, vec3(0.04045)));
        vec3 tint = linear * push.colour_scale.rgb;
        f_same *= tint;
        f_other *= tint;
    }

#if SUN_MODE >= 1
    vec3 w_s = frame.sun_direction.xyz;
    float cos_s = dot(n_eye, w_s);
    vec3 f = cos_s >= 0.0 ? f_same : f_other;
    // The lit face's normal: shadow lookups step toward the sun off the surface.
    vec3 n_sun = cos_s >= 0.0 ? n_eye : -n_eye;
    l_sun = f * sun_visibility(v_position, n_sun) * frame.sun_irradiance.rgb * abs(cos_s);
#endif

#if SKY_MODE >= 1
    vec3 e_eye, e_other;
    if (is_leaf) {
        e_eye = eye_on_front ? v_sky_front : v_sky_back;
        e_other = eye_on_front ? v_sky_back : v_sky_front;
    } else if (SURFACE == 2u) {
        // The ground is flat (its normal +Y, passes::geometry): the same two irradiances at
        // every sample, the eye's side choosing which it sees.
        vec3 e_up, e_down;
        sh9_irradiance_both_faces(frame.sky_sh, vec3(0.0, 1.0, 0.0), e_up, e_down);
        e_eye = eye_on_front ? e_up : e_down;
        e_other = eye_on_front ? e_down : e_up;
    } else {
        sh9_irradiance_both_faces(frame.sky_sh, n_eye, e_eye, e_other);
    }
    // Each face's sky through the canopy about its own normal: the eye's side and the other.
#if SKY_MODE == 2
    vec2 v = sky_visibility_both_faces(v_position, n_eye, v_sky_view);
#else
    vec2 v = sky_visibility_both_faces(v_position, n_eye, vec2(1.0));
#endif
    l_sky = f_same * (v.x * e_eye) + f_other * (v.y * e_other);
#endif

#if IND_MODE >= 1
    vec3 e_front = vec3(0.0), e_back = vec3(0.0);
    if (is_leaf) {
#if IND_MODE == 1 || IND_MODE == 3
        e_front = v_e_front;
        e_back = v_e_back;
#else
        LeafGpu me = leaves[v_leaf];
        vec4 k = kernels[uint(me.normal_species.w)].params;
        Gather g = gather_begin();
        if (k.y > 0.0) {
            for (uint j = list_offsets[v_leaf]; j < list_offsets[v_leaf + 1u]; ++j)
                gather_add(g, me.centre_area.xyz, me.normal_species.xyz, k, neighbour_list[j], 0xFFFFFFFFu, false);
            gather_closure(g, kernels[uint(me.normal_species.w)].closure);
            gather_end(g);
        }
        e_front = g.e_front;
        e_back = g.e_back;
#endif
    }
#if IND_MODE == 1 || IND_MODE == 3
    if (SURFACE == 2u && frame.ground_ids.z == 1u) {
        // The ground: bilinear between the patch centres (no blocky grid), upper face only.
        float n_side = float(frame.ground_ids.x);
        vec2 q = (v_position.xz - frame.ground_patches.xz) / frame.ground_patches.w;
        // Beyond the square (an infinite ground) no patch gathers: no indirect light there, as
        // the ground-plane term's `beyond` carries none.
        bool beyond = any(lessThan(q, vec2(-0.5))) || any(greaterThan(q, vec2(n_side - 0.5)));
        q = clamp(q, vec2(0.0), vec2(n_side - 1.0));
        uvec2 i0 = uvec2(floor(q));
        uvec2 i1 = min(i0 + 1u, uvec2(frame.ground_ids.x - 1u));
        vec2 t = q - vec2(i0);
        uint n_row = frame.ground_ids.x, first = frame.ground_ids.y;
        vec3 e00 = texelFetch(e_ind_texels, int(2u * (first + i0.y * n_row + i0.x))).rgb;
        vec3 e10 = texelFetch(e_ind_texels, int(2u * (first + i0.y * n_row + i1.x))).rgb;
        vec3 e01 = texelFetch(e_ind_texels, int(2u * (first + i1.y * n_row + i0.x))).rgb;
        vec3 e11 = texelFetch(e_ind_texels, int(2u * (first + i1.y * n_row + i1.x))).rgb;
        e_front = beyond ? vec3(0.0) : mix(mix(e00, e10, t.x), mix(e01, e11, t.x), t.y);
        e_back = vec3(0.0);
        eye_on_front = true; // the ground's albedo applies to its upper face's light
#if IND_MODE == 3
    } else if (SURFACE == 1u && v_bark == 1u) {
        // Bark in the exchange: its vertices' E_ind (leaves, ground plane, other bark), smooth.
        e_front = v_bark_e;
        e_back = vec3(0.0);
        eye_on_front = true;
#endif
    } else if (SURFACE == 1u && frame.ground_ids.z == 1u) {
        // Bark outside the exchange: the ground bounce onto the face the eye sees.
        vec4 origin = frame.ground_patches;
        if (v_position.y > origin.y) {
            e_front = PI * ground_plane_exitance(v_position, origin, frame.ground_ids, frame.ground_beyond.rgb) * ground_view_factor(n_eye);
        }
        e_back = vec3(0.0);
        eye_on_front = true;
    }
#endif
    vec3 e_eye_ind = eye_on_front ? e_front : e_back;
    vec3 e_other_ind = eye_on_front ? e_back : e_front;
    l_ind = f_same * e_eye_ind + f_other * e_other_ind;
#endif

#if TOTAL_ONLY
    out_total = vec4(l_sun + l_sky + l_ind, 1.0);
#else
#if SUN_MODE >= 1
    out_sun = vec4(l_sun, 1.0);
#endif
#if SKY_MODE >= 1
    out_sky = vec4(l_sky, 1.0);
#endif
#if IND_MODE >= 1
    out_indirect = vec4(l_ind, 1.0);
    if (frame.display.x > 0.5) {
        // The false-colour view: neighbours per leaf (black elsewhere).
#if IND_MODE == 1 || IND_MODE == 3
        uint n_count = is_leaf ? neighbour_count[v_leaf] : 0u;
#else
        uint n_count = is_leaf ? list_offsets[v_leaf + 1u] - list_offsets[v_leaf] : 0u;
#endif
        out_indirect = vec4(is_leaf ? neighbour_colour(n_count) : vec3(0.0), 1.0);
    }
#endif
#endif
}
