// The leaf-to-leaf exchange term (eq. 4-22 with DESIGN §2's fixes); mirrors
// src/indirect/mod.rs (`form_factor`, `kernel_weight`) and src/indirect/oracle.rs (`gather`).
// The includer declares `leaves[]` (LeafGpu) and defines EXCHANGE_B(i) → vec4 exitance of slot i
// (slot 2·leaf for the front face, 2·leaf + 1 for the back).
#ifndef SYLVA_EXCHANGE_GLSL
#define SYLVA_EXCHANGE_GLSL

// k(d) for d² < radius² (params of KernelGpu).
float kernel_weight(vec4 k, float d2) {
    return k.z == 0.0 ? exp(-d2 * k.w) : exp(-sqrt(d2) * k.w);
}

// Irradiance gathered on each face of a receiving leaf and the sum of its form factors per face.
struct Gather {
    vec3 e_front;
    vec3 e_back;
    float f_front;
    float f_back;
};

Gather gather_begin() {
    return Gather(vec3(0.0), vec3(0.0), 0.0, 0.0);
}

// Adds sender i to the receiver at c_l with normal n_l (kernel k): F_li = k(d) A_i |cos θ_i||cos θ_l|
// / (π d² + A_i), written as k A_i |n_l·r||n_i·r| / (d² (π d² + A_i)). Senders in the receiver's
// plane or coincident with it (d = 0) add nothing.
void gather_add(inout Gather g, vec3 c_l, vec3 n_l, vec4 k, uint i) {
    LeafGpu s = leaves[i];
    vec3 r = s.centre_area.xyz - c_l;
    float d2 = dot(r, r);
    if (d2 >= k.y) return;
    float dl = dot(n_l, r);
    float di = -dot(s.normal_species.xyz, r);
    if (dl == 0.0 || di == 0.0 || d2 == 0.0) return;
    float a = s.centre_area.w;
    float w = kernel_weight(k, d2) * a * abs(dl * di) / (d2 * (PI * d2 + a));
    vec3 b = EXCHANGE_B(2u * i + (di > 0.0 ? 0u : 1u)).rgb;
    if (dl > 0.0) {
        g.e_front += PI * b * w;
        g.f_front += w;
    } else {
        g.e_back += PI * b * w;
        g.f_back += w;
    }
}

// The energy bound (DESIGN §2 fix 2): a face never receives more than its hemisphere allows.
void gather_end(inout Gather g) {
    if (g.f_front > 1.0) g.e_front /= g.f_front;
    if (g.f_back > 1.0) g.e_back /= g.f_back;
}

#endif
