// Declarations shared by every shader; mirrors src/passes/shared.rs (checked by
// passes::shared::tests::shared_layout_matches_glsl). Only 16-byte members or explicit padding.
#ifndef SYLVA_SHARED_GLSL
#define SYLVA_SHARED_GLSL
#extension GL_EXT_control_flow_attributes : require

#define PI 3.14159265358979
#define BARK 0xFFFFFFFFu

struct FrameUniforms {
    mat4 view_proj;         // frame → clip (positions relative to the frame's origin, the scene's centre)
    mat4 inv_view_proj_eye; // clip → camera-relative point: camera-ray directions
    mat4 light_view_proj;   // frame → sun clip space
    vec4 eye_position;      // xyz: the eye in the frame
    vec4 view_direction;    // xyz: unit view direction; w: 1 orthographic (rays along xyz), 0 perspective
    vec4 sun_direction;
    vec4 sun_irradiance;
    vec4 canopy_origin;
    vec4 canopy_inv_extent;
    vec4 shadow_params;
    vec4 sky_sh[9];
    vec4 sky_params;
    vec4 ground_patches; // xyz: centre of patch (0, 0) in the frame; w: patch edge (m)
    uvec4 ground_ids;    // x: patches per side; y: element of patch (0, 0); z: 1 if exchanged; w: material
    vec4 ground_beyond;  // rgb: exitance (radiance) of the ground beyond the square (0 for a square)
    vec4 display;        // x: 1 → the indirect image shows neighbours per leaf in false colour
};

// The vertex stage reads it as per-instance attributes (scene.vert, shadow.vert).
struct InstanceData {
    mat4 model;
    uvec4 ids; // x: first leaf id; y: material; z: bark element − gl_VertexIndex; w: 1 if bark exchanged
    vec4 leaf_reflectance; // the material at ids.y, copied
    vec4 leaf_transmittance;
    vec4 albedo;
    vec4 sky_view;
};

struct MaterialData {
    vec4 leaf_reflectance;
    vec4 leaf_transmittance;
    vec4 albedo;
    vec4 sky_view; // xy: (a, b) of V' = min(1, a V^b) for the element's faces; zw: its bark's
};

struct DrawPush {
    uint alpha_tested;
    uint alpha_layer;
    uint pad[2];
    vec4 colour_scale;
};

struct TonemapPush {
    uint width;
    uint height;
    uint image_mask;
    float exposure;
    uint curve;  // 0 clamp, 1 filmic (display::ToneCurve)
    uint pad[3];
};

struct ResolvePush {
    uint width;
    uint height;
    uint factor;
    uint pad;
};

// An exchange element's view of the ground through the canopy (indirect::GroundView): the
// transmittance along each of the ground-plane quadrature's 16 directions, 8 bits each (0 opaque,
// 255 clear), direction k in bits 8·(k % 4) of word k / 4.
struct GroundView {
    uvec4 transmittances;
};

// That view as a linear function of the downward direction u (indirect::GroundFit):
// T(u) = a + b·u, slope_offset = (b, a).
struct GroundFit {
    vec4 slope_offset;
};

// One leaf of the exchange (storage buffer, indexed by the global leaf id).
struct LeafGpu {
    vec4 centre_area;    // xyz: centre relative to the cloud origin (m); w: visible area A (m²)
    vec4 normal_species; // xyz: unit front normal; w: species index (exact small integer)
};

// The kernel of one species (the receiving leaf's).
struct KernelGpu {
    vec4 params;    // x: σ; y: neighbour radius² (0: no indirect for this species); z: 0 gaussian,
                    // 1 laplacian; w: 1/(2σ²) (gaussian) or 1/σ (laplacian)
    vec4 far_field; // x: near radius² (m²); y: opening²; zw unused (the octree walk's criterion)
    vec4 closure;   // xy: (a, b) of the closure min(1, a G^b) (exchange.glsl gather_closure); zw unused
};

// One node of the far field's octree (src/indirect/tree.rs TreeNode), depth-first order.
struct NodeGpu {
    vec4 box_lo;        // xyz: box min of the senders' centres (cloud frame); w: 1 for a bucket
    vec4 box_hi;        // xyz: box max; w: Σ A
    vec4 centroid_mean; // xyz: area-weighted centroid; w: mean sender area
    vec4 tensor_diag;   // Σ A n nᵀ: xx, yy, zz; w unused
    vec4 tensor_off;    // Σ A n nᵀ: xy, xz, yz; w unused
    uvec4 links;        // x, y: senders sorted[x..y]; z: node after the subtree; w: far slot or ~0
};

// What a node's senders emit (src/indirect/tree.rs NodeExitance), per far slot, per bounce.
struct NodeExitanceGpu {
    vec4 s;     // rgb: Σ A S, S = (B_front + B_back)/2
    vec4 t[6];  // rgb: Σ A S n nᵀ as xx, yy, zz, xy, xz, yz
    vec4 v[3];  // rgb: Σ A D n_x, n_y, n_z, D = (B_front − B_back)/2
    vec4 b_max; // rgb: the largest exitance of any of the senders' faces
    vec4 ground_fit; // with the ground in the exchange: the senders' GroundFit, exitance-weighted
};

// Push constants of the per-leaf passes.
struct ExchangePush {
    vec4 grid_origin;     // xyz: grid min corner relative to the cloud origin; w: cell size (m)
    uvec4 grid_dims;      // xyz: cells per axis (x: octree nodes with a far field); w: elements
    vec4 cloud_to_frame;  // xyz: cloud origin − frame origin (FrameUniforms lookups); w unused
    vec4 ground_origin;   // xyz: centre of ground patch (0, 0), cloud-relative; w: patch edge (m)
    uvec4 ground_ids;     // x: patches per side; y: element of patch (0, 0); z: 1 if exchanged; w: material
    vec4 ground_beyond;   // rgb: exitance (radiance) of the ground beyond the square (0 for a square)
};

// False colour for a neighbour count: log scale, 1 → blue, ~100 → green, ≥ 10000 → red.
vec3 neighbour_colour(uint n) {
    float t = clamp(log(1.0 + float(n)) / log(1.0 + 10000.0), 0.0, 1.0);
    vec3 c0 = vec3(0.05, 0.05, 0.35), c1 = vec3(0.1, 0.45, 0.95), c2 = vec3(0.2, 0.85, 0.3);
    vec3 c3 = vec3(0.98, 0.85, 0.1), c4 = vec3(0.9, 0.1, 0.05);
    float s = t * 4.0;
    if (s < 1.0) return mix(c0, c1, s);
    if (s < 2.0) return mix(c1, c2, s - 1.0);
    if (s < 3.0) return mix(c2, c3, s - 2.0);
    return mix(c3, c4, s - 3.0);
}

// Irradiance from band-0..2 SH of the sky radiance (Ramamoorthi & Hanrahan 2001, clamped-cosine
// convolution A0 = π, A1 = 2π/3, A2 = π/4) at n and at −n together (mirrors sky::sh9_irradiance):
// the degree-1 band is odd in n, bands 0 and 2 even, so E(±n) = even ± odd.
void sh9_irradiance_both_faces(vec4 sh[9], vec3 n, out vec3 e_n, out vec3 e_minus_n) {
    const float A0 = PI, A1 = 2.0 * PI / 3.0, A2 = PI / 4.0;
    vec3 even = A0 * 0.282095 * sh[0].rgb
              + A2 * (1.092548 * (n.x * n.y * sh[4].rgb + n.y * n.z * sh[5].rgb + n.x * n.z * sh[7].rgb)
                    + 0.315392 * (3.0 * n.z * n.z - 1.0) * sh[6].rgb
                    + 0.546274 * (n.x * n.x - n.y * n.y) * sh[8].rgb);
    vec3 odd = A1 * 0.488603 * (n.y * sh[1].rgb + n.z * sh[2].rgb + n.x * sh[3].rgb);
    e_n = max(even + odd, vec3(0.0));
    e_minus_n = max(even - odd, vec3(0.0));
}

#endif
