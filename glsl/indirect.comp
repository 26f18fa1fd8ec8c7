#version 460
// Indirect light per leaf (eq. 4-22, DESIGN §2): each leaf gathers, over the 27 grid cells around
// it, the exitance its neighbours send toward each of its faces, through the kernel and the disk
// form factor, bounded per face. One dispatch per bounce (Jacobi): with NEXT_BOUNCE the pass also
// writes the exitance for the next bounce, B_next = B_direct + f·E_ind.
#include "shared.glsl"

layout(local_size_x = 64) in;
layout(push_constant) uniform PushBlock { ExchangePush push; };
layout(std430, set = 0, binding = 0) readonly buffer Leaves { LeafGpu leaves[]; };
layout(std430, set = 0, binding = 1) readonly buffer Kernels { KernelGpu kernels[]; };
layout(std430, set = 0, binding = 2) readonly buffer CellStart { uint cell_start[]; };
layout(std430, set = 0, binding = 3) readonly buffer Sorted { uint sorted_leaves[]; };
layout(std430, set = 0, binding = 4) readonly buffer ExitanceIn { vec4 b_in[]; };
layout(std430, set = 0, binding = 5) writeonly buffer LeafIndirect { vec4 e_ind[]; };
#if NEXT_BOUNCE
layout(std430, set = 0, binding = 6) readonly buffer DirectExitance { vec4 b_direct[]; };
layout(std430, set = 0, binding = 7) writeonly buffer ExitanceOut { vec4 b_out[]; };
layout(std430, set = 0, binding = 8) readonly buffer Materials { MaterialData materials[]; };
#endif

#define EXCHANGE_B(slot) b_in[slot]
#include "exchange.glsl"

void main() {
    uint l = gl_GlobalInvocationID.x;
    if (l >= push.grid_dims.w) return;
    LeafGpu me = leaves[l];
    vec3 c = me.centre_area.xyz, n = me.normal_species.xyz;
    uint species = uint(me.normal_species.w);
    vec4 k = kernels[species].params;
    Gather g = gather_begin();
    if (k.y > 0.0) {
        ivec3 dims = ivec3(push.grid_dims.xyz);
        ivec3 cell = clamp(ivec3(floor((c - push.grid_origin.xyz) / push.grid_origin.w)), ivec3(0), dims - 1);
        ivec3 lo = max(cell - 1, ivec3(0)), hi = min(cell + 1, dims - 1);
        for (int z = lo.z; z <= hi.z; ++z)
            for (int y = lo.y; y <= hi.y; ++y)
                for (int x = lo.x; x <= hi.x; ++x) {
                    uint cid = uint(x + dims.x * (y + dims.y * z));
                    for (uint j = cell_start[cid]; j < cell_start[cid + 1u]; ++j) {
                        uint i = sorted_leaves[j];
                        if (i != l) gather_add(g, c, n, k, i);
                    }
                }
        gather_end(g);
    }
    e_ind[2u * l] = vec4(g.e_front, 0.0);
    e_ind[2u * l + 1u] = vec4(g.e_back, 0.0);
#if NEXT_BOUNCE
    MaterialData m = materials[species];
    vec3 rr = m.leaf_reflectance.rgb, rt = m.leaf_transmittance.rgb;
    b_out[2u * l] = b_direct[2u * l] + vec4((rr * g.e_front + rt * g.e_back) / PI, 0.0);
    b_out[2u * l + 1u] = b_direct[2u * l + 1u] + vec4((rr * g.e_back + rt * g.e_front) / PI, 0.0);
#endif
}
