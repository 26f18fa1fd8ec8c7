#version 460
// Indirect light per element (eq. 4-22, DESIGN §2): each element gathers the exitance its
// neighbours send toward each of its faces, through the kernel and the disk form factor, bounded
// per face. TREE 0: the neighbours come from the uniform grid's cells within the radius (every pair,
// the oracle mode); TREE 1: from a walk of the far field's octree, pair by pair (near ≥ cutoff);
// TREE 2: the walk sends far nodes as one (gather_aggregate, node_exitance.comp's sums). One
// dispatch per bounce (Jacobi): with NEXT_BOUNCE the pass also writes the exitance for the next
// bounce, B_next = B_direct + f·E_ind. GROUND 1: the ground's patches are elements; the others take
// its light through the ground-plane term, seen through the canopy below them (binding 11), and the
// patches see each sender through the canopy below it (bindings 12, 13).
#include "shared.glsl"

layout(local_size_x = 64) in;
layout(push_constant) uniform PushBlock { ExchangePush push; };
layout(std430, set = 0, binding = 0) readonly buffer Leaves { LeafGpu leaves[]; };
layout(std430, set = 0, binding = 1) readonly buffer Kernels { KernelGpu kernels[]; };
#if TREE == 0
layout(std430, set = 0, binding = 2) readonly buffer CellStart { uint cell_start[]; };
#else
layout(std430, set = 0, binding = 2) readonly buffer Nodes { NodeGpu nodes[]; };
#endif
layout(std430, set = 0, binding = 3) readonly buffer Sorted { uint sorted_leaves[]; };
#if TREE == 2
layout(std430, set = 0, binding = 10) readonly buffer NodeExitance { NodeExitanceGpu node_exitance[]; };
#define EXCHANGE_NODES 1
#endif
layout(std430, set = 0, binding = 4) readonly buffer ExitanceIn { vec4 b_in[]; };
layout(std430, set = 0, binding = 5) writeonly buffer LeafIndirect { vec4 e_ind[]; };
#if NEXT_BOUNCE
layout(std430, set = 0, binding = 6) readonly buffer DirectExitance { vec4 b_direct[]; };
layout(std430, set = 0, binding = 7) writeonly buffer ExitanceOut { vec4 b_out[]; };
layout(std430, set = 0, binding = 8) readonly buffer Materials { MaterialData materials[]; };
#endif

layout(std430, set = 0, binding = 9) writeonly buffer NeighbourCount { uint neighbour_count[]; };
#if GROUND
layout(std430, set = 0, binding = 11) readonly buffer GroundViews { uvec4 ground_views[]; };
// Per element, its mean view of the ground (GroundView::mean); per far-field slot, its senders'
// area-weighted mean (ExchangeTree::far_means): the ground's patches see senders through them.
layout(std430, set = 0, binding = 12) readonly buffer GroundViewMeans { float ground_view_mean[]; };
#if TREE == 2
layout(std430, set = 0, binding = 13) readonly buffer FarGroundViews { float far_ground_view[]; };
#endif
#define SENDER_GROUND_VIEW(i) ground_view_mean[i]
#endif

#define EXCHANGE_B(slot) b_in[slot]
#define GROUND_B(k) b_in[2u * (k)].rgb
#include "exchange.glsl"

void main() {
    uint l = gl_GlobalInvocationID.x;
    if (l >= push.grid_dims.w) return;
    LeafGpu me = leaves[l];
    vec3 c = me.centre_area.xyz, n = me.normal_species.xyz;
    uint species = uint(me.normal_species.w);
    vec4 k = kernels[species].params;
    Gather g_sum = gather_begin();
    // Leaves (and bark) take the ground's light from the ground plane term, not pair by pair.
    const bool ground_on = GROUND == 1;
    bool is_ground = ground_on && species == push.ground_ids.w;
    uint skip = ground_on && !is_ground ? push.ground_ids.w : 0xFFFFFFFFu;
    if (k.y > 0.0) {
#if TREE == 0
        // Cells are half the largest radius: visit the cells within this leaf's radius only
        // (box-to-point distance), about 3× fewer candidates than the 27 cells of radius size.
        ivec3 dims = ivec3(push.grid_dims.xyz);
        float cell_size = push.grid_origin.w;
        vec3 g = (c - push.grid_origin.xyz) / cell_size;
        ivec3 cell = clamp(ivec3(floor(g)), ivec3(0), dims - 1);
        float radius = sqrt(k.y);
        int reach = int(ceil(radius / cell_size));
        ivec3 lo = max(cell - reach, ivec3(0)), hi = min(cell + reach, dims - 1);
        for (int z = lo.z; z <= hi.z; ++z)
            for (int y = lo.y; y <= hi.y; ++y)
                for (int x = lo.x; x <= hi.x; ++x) {
                    vec3 box_lo = vec3(x, y, z), box_hi = box_lo + 1.0;
                    vec3 gap = max(max(box_lo - g, g - box_hi), vec3(0.0)) * cell_size;
                    if (dot(gap, gap) >= k.y) continue;
                    uint cid = uint(x + dims.x * (y + dims.y * z));
                    for (uint j = cell_start[cid]; j < cell_start[cid + 1u]; ++j) {
                        uint i = sorted_leaves[j];
                        if (i != l) gather_add(g_sum, c, n, k, i, skip, is_ground);
                    }
                }
#else
        // The octree walk of src/indirect/tree.rs ExchangeTree::walk: skip nodes beyond the
        // cutoff, send far nodes that look small as one, open the others down to buckets.
        vec4 far_field = kernels[species].far_field;
        uint node = 0u;
        while (node < push.grid_dims.x) {
            vec4 box_lo = nodes[node].box_lo, box_hi = nodes[node].box_hi;
            uvec4 links = nodes[node].links;
            vec3 gap = max(max(box_lo.xyz - c, c - box_hi.xyz), vec3(0.0));
            float gap2 = dot(gap, gap);
            if (gap2 >= k.y) {
                node = links.z;
                continue;
            }
#if TREE == 2
            vec3 diag = box_hi.xyz - box_lo.xyz;
            if (links.w != 0xFFFFFFFFu && gap2 >= far_field.x && gap2 > 0.0
                && dot(diag, diag) <= far_field.y * gap2) {
#if GROUND
                float weight = is_ground ? far_ground_view[links.w] : 1.0;
#else
                float weight = 1.0;
#endif
                gather_aggregate(g_sum, c, n, k, nodes[node], links.w, weight);
                node = links.z;
                continue;
            }
#endif
            if (box_lo.w != 0.0) {
                for (uint j = links.x; j < links.y; ++j) {
                    uint i = sorted_leaves[j];
                    if (i != l) gather_add(g_sum, c, n, k, i, skip, is_ground);
                }
                node = links.z;
            } else {
                node += 1u;
            }
        }
#endif
#if GROUND
        if (!is_ground) gather_ground_plane(g_sum, c, n, ground_views[l], push.ground_origin, push.ground_ids);
#endif
        gather_end(g_sum);
    }
    neighbour_count[l] = g_sum.neighbours;
    e_ind[2u * l] = vec4(g_sum.e_front, 0.0);
    e_ind[2u * l + 1u] = vec4(g_sum.e_back, 0.0);
#if NEXT_BOUNCE
    MaterialData m = materials[species];
    vec3 rr = m.leaf_reflectance.rgb, rt = m.leaf_transmittance.rgb;
    // A one-sided element (ground, bark) neither receives nor sends on its inner face.
    vec3 e_back = m.albedo.w > 0.5 ? vec3(0.0) : g_sum.e_back;
    b_out[2u * l] = b_direct[2u * l] + vec4((rr * g_sum.e_front + rt * e_back) / PI, 0.0);
    b_out[2u * l + 1u] = b_direct[2u * l + 1u] + vec4((rr * e_back + rt * g_sum.e_front) / PI, 0.0);
#endif
}
