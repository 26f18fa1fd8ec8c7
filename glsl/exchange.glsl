// The leaf-to-leaf exchange term (eq. 4-22 with the fixes of docs/lighting.md); mirrors
// src/indirect/mod.rs (`form_factor`, `kernel_weight`) and src/indirect/oracle.rs (`gather`).
// The includer declares `leaves[]` (LeafGpu) and defines EXCHANGE_B(i) → vec4 exitance of slot i
// (slot 2·leaf for the front face, 2·leaf + 1 for the back) for the pair terms, and/or
// GROUND_B(k) → vec3 exitance of element k (a ground patch) for the ground-plane term.
#ifndef SYLVA_EXCHANGE_GLSL
#define SYLVA_EXCHANGE_GLSL

// Irradiance gathered on each face of a receiving leaf and the sum of its form factors per face.
struct Gather {
    vec3 e_front;
    vec3 e_back;
    float f_front;
    float f_back;
    uint neighbours; // senders within the radius (the false-colour view's count)
};

Gather gather_begin() {
    return Gather(vec3(0.0), vec3(0.0), 0.0, 0.0, 0u);
}

// The canopy's transmittance toward the ground along the unit downward direction u from an element
// whose view of the ground is `fit` (T(u) = fit.w + fit.xyz·u, the least-squares line through its
// quadrature's transmittances; src/indirect/elements.rs GroundFit::toward), within [0, 1]. A
// ground patch sees each sender through it (reciprocity with the sender's ground-plane term along
// the same line).
float ground_view_toward(vec4 fit, vec3 u) {
    return clamp(fit.w + dot(fit.xyz, u), 0.0, 1.0);
}

// The same along the line from a sender at `from` to a patch at `to` (1 where they coincide: the
// pair adds nothing there).
float ground_view_along(vec4 fit, vec3 from, vec3 to) {
    vec3 r = to - from;
    float d2 = dot(r, r);
    return d2 > 0.0 ? ground_view_toward(fit, r * inversesqrt(d2)) : 1.0;
}

#if defined(EXCHANGE_B) || defined(EXCHANGE_VALUES)
// k(d) for d² < radius² (params of KernelGpu).
float kernel_weight(vec4 k, float d2) {
    return k.z == 0.0 ? exp(-d2 * k.w) : exp(-sqrt(d2) * k.w);
}

// F_li of sender i (area a) for a receiver at distance² d2 with dl = n_l·r, di = −n_i·r under
// kernel k: k(d) A_i |cos θ_i||cos θ_l| / (π d² + A_i), written as k A_i |n_l·r||n_i·r| /
// (d² (π d² + A_i)); `pair_weight` below: the same from the positions and normals, 0 beyond the
// cutoff, in either plane, or coincident (d = 0).
// `within`: the sender lies within the cutoff (the neighbour count); `sender_front`: the face of
// i that looks at l is its front; `to_front`: l receives on its front face.
float disk_form_factor(vec4 k, float d2, float a, float dl, float di) {
    return kernel_weight(k, d2) * a * abs(dl * di) / (d2 * (PI * d2 + a));
}

// The same, branch-free (the grouped exchange evaluates every sender of its list for every
// receiver: lanes never diverge).
float pair_weight(vec3 c_l, vec3 n_l, vec4 k, vec3 c_i, float a, vec3 n_i,
                  out bool within, out bool sender_front, out bool to_front) {
    vec3 r = c_i - c_l;
    float d2 = dot(r, r);
    float dl = dot(n_l, r);
    float di = -dot(n_i, r);
    within = d2 < k.y;
    sender_front = di > 0.0;
    to_front = dl > 0.0;
    bool ok = within && dl != 0.0 && di != 0.0 && d2 != 0.0;
    float w = disk_form_factor(k, d2, a, dl, di);
    return ok ? w : 0.0;
}

// Adds irradiance π b w and form factor w to the receiving face.
void gather_weighted(inout Gather g, float w, vec3 b, bool to_front) {
    float front = to_front ? w : 0.0;
    float back = w - front;
    g.e_front += PI * b * front;
    g.f_front += front;
    g.e_back += PI * b * back;
    g.f_back += back;
}

// A pair weight as 16 bits (src/indirect/mod.rs PairCode, docs/indirect.md "Cached pair weights"):
// bit 15 the receiving face is the front, bit 14 the sending face is the front, bits 0–13 the
// weight w ∈ [0, 2) as a float of 6 exponent bits (2^−63 … 2^0) and 8 mantissa bits, rounded to
// nearest (relative error ≤ 2^−9); 0 is exactly 0.
uint pair_code(float w, bool sender_front, bool to_front) {
    int m = (int(floatBitsToUint(max(w, 0.0)) + (1u << 14)) >> 15) - (64 << 8);
    uint bits = uint(clamp(m, 0, 0x3FFF));
    return bits | (sender_front ? 0x4000u : 0u) | (to_front ? 0x8000u : 0u);
}

float pair_code_weight(uint code) {
    uint m = code & 0x3FFFu;
    return m == 0u ? 0.0 : uintBitsToFloat((m << 15) + (64u << 23));
}

// Adds a cached pair (its code) with the sender's exitance of both faces; the form factor is not
// summed (the cache holds each receiver's sums, PairSums).
void gather_code(inout Gather g, uint code, vec3 b_front, vec3 b_back) {
    float w = pair_code_weight(code);
    vec3 b = (code & 0x4000u) != 0u ? b_front : b_back;
    float front = (code & 0x8000u) != 0u ? w : 0.0;
    g.e_front += PI * b * front;
    g.e_back += PI * b * (w - front);
}

// One sender given by value (the grouped exchange fetches a sender once for several receivers):
// its pair term times `weight` (a ground patch's view of the sender through the canopy, or 1).
// `is_self`: the receiver itself, which adds nothing and is not counted.
void gather_pair(inout Gather g, vec3 c_l, vec3 n_l, vec4 k, vec4 centre_area, vec3 n_i,
                 vec3 b_front, vec3 b_back, float weight, bool is_self) {
    bool within, sender_front, to_front;
    float w = pair_weight(c_l, n_l, k, centre_area.xyz, centre_area.w, n_i, within, sender_front, to_front);
    g.neighbours += within && !is_self ? 1u : 0u;
    gather_weighted(g, is_self ? 0.0 : weight * w, sender_front ? b_front : b_back, to_front);
}

// gather_pair with the weight through its code (PAIR_CACHE 1: the gather that writes the cache
// adds exactly what the cached gathers will): returns the code.
uint gather_pair_coded(inout Gather g, vec3 c_l, vec3 n_l, vec4 k, vec4 centre_area, vec3 n_i,
                       vec3 b_front, vec3 b_back, float weight, bool is_self) {
    bool within, sender_front, to_front;
    float w = pair_weight(c_l, n_l, k, centre_area.xyz, centre_area.w, n_i, within, sender_front, to_front);
    g.neighbours += within && !is_self ? 1u : 0u;
    uint code = pair_code(is_self ? 0.0 : weight * w, sender_front, to_front);
    gather_weighted(g, pair_code_weight(code), sender_front ? b_front : b_back, to_front);
    return code;
}
#endif

#ifdef EXCHANGE_B
// Adds sender i of leaves[] to the receiver at c_l with normal n_l (kernel k), loading only the
// exitance of the face that looks at the receiver. Senders of species `skip` add nothing (the
// ground, whose light reaches the leaves through gather_ground_plane instead; 0xFFFFFFFF skips
// none). `to_ground`: the receiver is a ground patch, which sees each sender through the canopy
// below it: SENDER_GROUND_VIEW(i, u), the sender's view toward the patch along u, weights the term
// (the includer defines it with the ground in the exchange).
void gather_add(inout Gather g, vec3 c_l, vec3 n_l, vec4 k, uint i, uint skip, bool to_ground) {
    LeafGpu s = leaves[i];
    if (uint(s.normal_species.w) == skip) return;
    vec3 r = s.centre_area.xyz - c_l;
    float d2 = dot(r, r);
    if (d2 >= k.y) return;
    g.neighbours += 1u;
    float dl = dot(n_l, r);
    float di = -dot(s.normal_species.xyz, r);
    if (dl == 0.0 || di == 0.0 || d2 == 0.0) return;
    float w = disk_form_factor(k, d2, s.centre_area.w, dl, di);
#ifdef SENDER_GROUND_VIEW
    if (to_ground) w *= SENDER_GROUND_VIEW(i, -r * inversesqrt(d2));
#endif
    vec3 b = EXCHANGE_B(2u * i + (di > 0.0 ? 0u : 1u)).rgb;
    if (dl > 0.0) {
        g.e_front += PI * b * w;
        g.f_front += w;
    } else {
        g.e_back += PI * b * w;
        g.f_back += w;
    }
}
#endif

#if defined(EXCHANGE_NODES) || defined(EXCHANGE_VALUES)
// |x| ≈ C0 + C2 x² (degree-2 Legendre projection), as src/indirect/tree.rs ABS_C0/ABS_C2.
const float ABS_C0 = 3.0 / 16.0;
const float ABS_C2 = 15.0 / 16.0;

// An octree node sent as one, given by value: `centroid_mean` (centroid, mean sender area),
// `area` Σ A, the tensor Σ A n nᵀ (diagonal, off-diagonal), and its exitance sums `x`
// (node_exitance.comp). The centroid's distance and direction, the directional description of
// what its senders emit, clamped to what its brightest sender could send (src/indirect/tree.rs
// aggregate_term). `weight` scales the whole term (a ground patch's receiver: the senders' view
// of the ground toward it, their fits averaged by exitance: NodeExitanceGpu.ground_fit).
void gather_node(inout Gather g, vec3 c_l, vec3 n_l, vec4 k, vec4 centroid_mean, float area,
                 vec3 tensor_diag, vec3 tensor_off, NodeExitanceGpu x, float weight) {
    vec3 r = centroid_mean.xyz - c_l;
    float d2 = dot(r, r);
    bool within = d2 < k.y;
    g.neighbours += within ? 1u : 0u;
    float dl = dot(n_l, r);
    // Straight-line code with the excluded cases selected to zero (a CPU device runs both sides
    // of a branch, and an early return is one): beyond the cutoff, at the node's centroid, or in
    // the receiver's plane the node adds nothing.
    bool adds = within && d2 != 0.0 && dl != 0.0;
    float d = sqrt(adds ? d2 : 1.0);
    vec3 w = -r / d;
    vec3 ww = w * w, wx = 2.0 * vec3(w.x * w.y, w.x * w.z, w.y * w.z);
    float geometry = ABS_C0 * area + ABS_C2 * (dot(tensor_diag, ww) + dot(tensor_off, wx));
    vec3 t = x.t[0].rgb * ww.x + x.t[1].rgb * ww.y + x.t[2].rgb * ww.z + x.t[3].rgb * wx.x
           + x.t[4].rgb * wx.y + x.t[5].rgb * wx.z;
    vec3 v = x.v[0].rgb * w.x + x.v[1].rgb * w.y + x.v[2].rgb * w.z;
    vec3 sent = ABS_C0 * x.s.rgb + ABS_C2 * t + v;
    sent = adds ? clamp(sent, vec3(0.0), x.b_max.rgb * geometry) : vec3(0.0);
    float shared_factor = adds ? weight * kernel_weight(k, d2) * abs(dl) / (d * (PI * d2 + centroid_mean.w)) : 0.0;
    float front = dl > 0.0 ? shared_factor : 0.0, back = shared_factor - front;
    g.e_front += PI * front * sent;
    g.f_front += front * geometry;
    g.e_back += PI * back * sent;
    g.f_back += back * geometry;
}
#endif

#ifdef EXCHANGE_NODES
// Adds octree node `nd` (far slot `slot` of node_exitance[]) as one sender (gather_node).
void gather_aggregate(inout Gather g, vec3 c_l, vec3 n_l, vec4 k, NodeGpu nd, uint slot, float weight) {
    // (beyond the cutoff: nothing, before the exitance is loaded)
    vec3 r = nd.centroid_mean.xyz - c_l;
    if (dot(r, r) >= k.y) return;
    gather_node(g, c_l, n_l, k, nd.centroid_mean, nd.box_hi.w, nd.tensor_diag.xyz,
                nd.tensor_off.xyz, node_exitance[slot], weight);
}
#endif

#ifdef GROUND_B
// The ground's exitance under p (bilinear between patch centres; `origin`: centre of patch (0, 0)
// in p's frame, w the patch edge; `ids` as ExchangePush.ground_ids); outside the square `beyond`,
// the open ground's (zero for a square ground).
vec3 ground_plane_exitance(vec3 p, vec4 origin, uvec4 ids, vec3 beyond) {
    float n = float(ids.x);
    vec2 q = (p.xz - origin.xz) / origin.w;
    if (any(lessThan(q, vec2(-0.5))) || any(greaterThan(q, vec2(n - 0.5)))) return beyond;
    q = clamp(q, vec2(0.0), vec2(n - 1.0));
    uvec2 i0 = uvec2(floor(q));
    uvec2 i1 = min(i0 + 1u, uvec2(ids.x - 1u));
    vec2 t = q - vec2(i0);
    uint r = ids.x, f = ids.y;
    vec3 b00 = GROUND_B(f + i0.y * r + i0.x), b10 = GROUND_B(f + i0.y * r + i1.x);
    vec3 b01 = GROUND_B(f + i1.y * r + i0.x), b11 = GROUND_B(f + i1.y * r + i1.x);
    return mix(mix(b00, b10, t.x), mix(b01, b11, t.x), t.y);
}

// The fraction of a face's hemisphere that the (infinite, horizontal) ground below covers:
// the view factor (1 − n·ŷ)/2 of a plane seen from a tilted differential area.
float ground_view_factor(vec3 n_face) {
    return 0.5 * (1.0 - n_face.y);
}

// Direction k of the ground-plane quadrature: 16 uniform in solid angle over the lower
// hemisphere on a Fibonacci spiral (src/forest/canopy.rs ground_directions: cos θ = 1 − (k + ½)/16
// from −Y, azimuth k golden angles).
const uint GROUND_DIRECTIONS = 16u;
vec3 ground_direction(uint k) {
    float cos_t = 1.0 - (float(k) + 0.5) / float(GROUND_DIRECTIONS);
    float phi = PI * (3.0 - sqrt(5.0)) * float(k);
    float sin_t = sqrt(1.0 - cos_t * cos_t);
    return vec3(sin_t * cos(phi), -cos_t, sin_t * sin(phi));
}

// The ground bounce onto an element above the ground at p (normal n), visibility-free like the
// kernel except for the canopy below (docs/lighting.md "Ground and bark"; src/indirect/oracle.rs
// GroundTerm::plane_term): along each quadrature direction k the ground's exitance where the
// direction meets it, times the canopy's transmittance `view` holds for it (8 bits each); each
// face takes the mean through its view factor of the ground plane.
// At (or below) the ground's height the term's limit at contact (h → 0⁺): every direction meets the
// ground where the element stands.
void gather_ground_plane(inout Gather g, vec3 p, vec3 n, uvec4 view, vec4 origin, uvec4 ids, vec3 beyond) {
    float h = max(p.y - origin.y, 0.0);
    // Per face, each direction (uniform in solid angle) weighted by the face's cosine to it: a
    // tilted face sees the ground toward its horizon (src/indirect/oracle.rs GroundTerm::plane_term).
    vec3 bf = vec3(0.0), bb = vec3(0.0);
    float tf = 0.0, tb = 0.0, wf = 0.0, wb = 0.0;
    // Unrolled for the grouped receivers (llvmpipe keeps the loop otherwise and indexes `view`
    // dynamically: the term cost 46 % of the grouped exchange; 17 % unrolled).
#ifdef GROUND_PLANE_UNROLLED
    [[unroll]]
#endif
    for (uint k = 0u; k < GROUND_DIRECTIONS; ++k) {
        float t = float((view[k / 4u] >> (8u * (k % 4u))) & 0xFFu) / 255.0;
        vec3 d = ground_direction(k);
        vec3 b = t * ground_plane_exitance(p + d * (h / -d.y), origin, ids, beyond);
        float c = dot(n, d);
        float w_front = max(c, 0.0), w_back = max(-c, 0.0);
        bf += w_front * b;
        bb += w_back * b;
        tf += w_front * t;
        tb += w_back * t;
        wf += w_front;
        wb += w_back;
    }
    float ff = wf > 0.0 ? ground_view_factor(n) / wf : 0.0;
    float fb = wb > 0.0 ? ground_view_factor(-n) / wb : 0.0;
    g.e_front += PI * bf * ff;
    g.f_front += tf * ff;
    g.e_back += PI * bb * fb;
    g.f_back += tb * fb;
}
#endif

// The closure (docs/lighting.md "Fix 2: the energy bound"): the light and form factor a face
// gathered from the elements, G of it, scaled from what the bound leaves, min(1, G), to what the
// species' faces are measured to see closed, min(1, a G^b) (closure = (a, b) of KernelGpu; (1, 1)
// the bound alone, left exactly as it is). Before the ground-plane term (src/indirect/mod.rs
// SpeciesKernel::closure_factor).
float closure_factor(vec4 closure, float f) {
    return f > 0.0 ? min(1.0, closure.x * pow(f, closure.y)) / min(1.0, f) : 1.0;
}

void gather_closure(inout Gather g, vec4 closure) {
    if (closure.x == 1.0 && closure.y == 1.0) return;
    float sf = closure_factor(closure, g.f_front);
    float sb = closure_factor(closure, g.f_back);
    g.e_front *= sf;
    g.f_front *= sf;
    g.e_back *= sb;
    g.f_back *= sb;
}

// The energy bound (docs/lighting.md "Fix 2: the energy bound"): a face never receives more than its hemisphere allows.
void gather_end(inout Gather g) {
    if (g.f_front > 1.0) g.e_front /= g.f_front;
    if (g.f_back > 1.0) g.e_back /= g.f_back;
}

#endif
