#version 460
// Indirect light per element (eq. 4-22, docs/lighting.md): each element gathers the exitance its
// neighbours send toward each of its faces, through the kernel and the disk form factor, bounded
// per face. TREE 0: the neighbours come from the uniform grid's cells within the radius (every pair,
// the oracle mode); TREE 1: from a walk of the far field's octree, pair by pair (near ≥ cutoff);
// TREE 2: the walk sends far nodes as one (gather_aggregate, node_exitance.comp's sums). One
// dispatch per bounce (Jacobi): with NEXT_BOUNCE the pass also writes the exitance for the next
// bounce, B_next = B_direct + f·E_ind. GROUND 1: the ground's patches are elements; the others take
// its light through the ground-plane term, seen through the canopy below them (EXCHANGE_GROUND_VIEWS), and the
// patches see each sender through the canopy below it (EXCHANGE_GROUND_FITS; an aggregate through
// its senders' fits weighted by their exitance, NodeExitanceGpu.ground_fit).
// TREE 3 and 4: grouped receivers (src/indirect/groups.rs): one workgroup per group of
// GROUP_SIZE receivers sharing one interaction list (pair ranges of the octree's Morton order, and
// with TREE 4 aggregates). Each invocation holds RPT receivers of its group in registers and runs
// the whole list once, so every sender it loads serves RPT receivers (register tiling, as N-body
// codes do); LANES × RPT = GROUP_SIZE.
#include "shared.glsl"

#ifndef PAIR_CACHE
#define PAIR_CACHE 0
#endif

#if TREE >= 3
#define GROUP_SIZE 32u
#define RPT (GROUP_SIZE / LANES)
layout(local_size_x = LANES) in;
#else
layout(local_size_x = 64) in;
#endif
layout(push_constant) uniform PushBlock { ExchangePush push; };
layout(std430, set = 0, binding = EXCHANGE_LEAVES) readonly buffer Leaves { LeafGpu leaves[]; };
layout(std430, set = 0, binding = EXCHANGE_KERNELS) readonly buffer Kernels { KernelGpu kernels[]; };
#if TREE == 0
layout(std430, set = 0, binding = EXCHANGE_STRUCTURE) readonly buffer CellStart { uint cell_start[]; };
#else
layout(std430, set = 0, binding = EXCHANGE_STRUCTURE) readonly buffer Nodes { NodeGpu nodes[]; };
#endif
layout(std430, set = 0, binding = EXCHANGE_SORTED) readonly buffer Sorted { uint sorted_leaves[]; };
#if TREE == 2
layout(std430, set = 0, binding = EXCHANGE_NODE_EXITANCE) readonly buffer NodeExitance { NodeExitanceGpu node_exitance[]; };
#define EXCHANGE_NODES 1
#endif
#if TREE >= 3
layout(std430, set = 0, binding = EXCHANGE_GROUP_ORDER) readonly buffer GroupOrder { uint group_order[]; };
layout(std430, set = 0, binding = EXCHANGE_GROUPS) readonly buffer Groups { uvec4 groups[]; };
layout(std430, set = 0, binding = EXCHANGE_RANGES) readonly buffer Ranges { uvec2 ranges[]; };
#if TREE == 4
layout(std430, set = 0, binding = EXCHANGE_GROUP_AGGREGATES) readonly buffer GroupAggregates { uint group_aggregates[]; };
#endif
// The senders of the pair ranges, read through the texture path (uniform texel buffers over
// the same buffers): Morton order, the leaf cloud (2 texels per element) and this bounce's
// exitance (2 per element).
layout(set = 0, binding = EXCHANGE_LEAF_TEXELS) uniform samplerBuffer leaf_texels;
layout(set = 0, binding = EXCHANGE_SORTED_TEXELS) uniform usamplerBuffer sorted_texels;
layout(set = 0, binding = EXCHANGE_EXITANCE_TEXELS) uniform samplerBuffer exitance_texels;
#if TREE == 4
// The group's aggregates, by far slot: 3 texels of geometry (centroid and mean sender area; the
// tensor's diagonal and Σ A; its off-diagonal) and the 12 texels of the slot's NodeExitanceGpu.
layout(set = 0, binding = EXCHANGE_FAR_GEOMETRY_TEXELS) uniform samplerBuffer far_geometry_texels;
layout(set = 0, binding = EXCHANGE_FAR_EXITANCE_TEXELS) uniform samplerBuffer far_exitance_texels;
#endif
#define EXCHANGE_VALUES 1
#endif
#if PAIR_CACHE
// Cached pair weights (docs/indirect.md "Cached pair weights"): per group, from its first cached
// term, per pair term of its list and per invocation, the codes of the invocation's RPT receivers
// (one texel: PAIR_CODE_FORMAT); per receiver, its pair form factors' sums per face. PAIR_CACHE 1
// gathers live and writes them, 2 reads them instead of evaluating the pairs.
layout(std430, set = 0, binding = EXCHANGE_PAIR_OFFSETS) readonly buffer PairOffsets { uint pair_offset[]; };
// The senders' exitance in Morton order, both faces in one texel (sender_exitance.comp).
layout(set = 0, binding = EXCHANGE_SENDER_TEXELS) uniform usamplerBuffer sender_texels;
void sender_exitance(uint j, out vec3 b_front, out vec3 b_back) {
    uvec4 p = texelFetch(sender_texels, int(j));
    float m = uintBitsToFloat(p.w);
    vec2 a = unpackHalf2x16(p.x) * m, b = unpackHalf2x16(p.y) * m, c = unpackHalf2x16(p.z) * m;
    b_front = vec3(a, b.x);
    b_back = vec3(b.y, c);
}
#if PAIR_CACHE == 1
layout(PAIR_CODE_FORMAT, set = 0, binding = EXCHANGE_PAIR_CODES) uniform writeonly uimageBuffer pair_codes_out;
layout(std430, set = 0, binding = EXCHANGE_PAIR_SUMS) writeonly buffer PairSums { vec2 pair_sums_out[]; };
#else
layout(set = 0, binding = EXCHANGE_PAIR_CODES) uniform usamplerBuffer pair_codes;
layout(std430, set = 0, binding = EXCHANGE_PAIR_SUMS) readonly buffer PairSums { vec2 pair_sums[]; };
#endif
#endif
layout(std430, set = 0, binding = EXCHANGE_EXITANCE_IN) readonly buffer ExitanceIn { vec4 b_in[]; };
layout(std430, set = 0, binding = EXCHANGE_LEAF_INDIRECT) writeonly buffer LeafIndirect { vec4 e_ind[]; };
#if NEXT_BOUNCE
layout(std430, set = 0, binding = EXCHANGE_DIRECT_EXITANCE) readonly buffer DirectExitance { vec4 b_direct[]; };
layout(std430, set = 0, binding = EXCHANGE_EXITANCE_OUT) writeonly buffer ExitanceOut { vec4 b_out[]; };
layout(std430, set = 0, binding = EXCHANGE_MATERIALS) readonly buffer Materials { MaterialData materials[]; };
#endif

layout(std430, set = 0, binding = EXCHANGE_NEIGHBOUR_COUNT) writeonly buffer NeighbourCount { uint neighbour_count[]; };
#if GROUND
// Per element, its view of the ground through the canopy (GroundView: the ground-plane term's)
// and that view's linear fit (GroundFit); per far-field slot, its senders' fits averaged with
// their exitance as weights (NodeExitanceGpu.ground_fit, node_exitance.comp; ExchangeTree::far_fits):
// the ground's patches see senders through the fits, toward the patch (ground_view_toward).
layout(std430, set = 0, binding = EXCHANGE_GROUND_VIEWS) readonly buffer GroundViews { GroundView ground_views[]; };
layout(std430, set = 0, binding = EXCHANGE_GROUND_FITS) readonly buffer GroundFits { GroundFit ground_fits[]; };
#define SENDER_GROUND_VIEW(i, u) ground_view_toward(ground_fits[i].slope_offset, u)
#endif

#define EXCHANGE_B(slot) b_in[slot]
#if TREE >= 3
// The ground-plane term's lookups go through the texture path too (the same exitance).
#define GROUND_B(k) texelFetch(exitance_texels, int(2u * (k))).rgb
#define GROUND_PLANE_UNROLLED 1
#else
#define GROUND_B(k) b_in[2u * (k)].rgb
#endif
#include "exchange.glsl"

// The closure, the ground-plane term, the energy bound and the outputs of receiver l (its centre c, normal n,
// species, kernel k) from what it gathered.
void finish(uint l, vec3 c, vec3 n, uint species, vec4 k, bool is_ground, Gather g_sum) {
    if (k.y > 0.0) {
        gather_closure(g_sum, kernels[species].closure);
#if GROUND
        if (!is_ground) gather_ground_plane(g_sum, c, n, ground_views[l].transmittances, push.ground_origin, push.ground_ids, push.ground_beyond.rgb);
#endif
        gather_end(g_sum);
    }
#if PAIR_CACHE != 2
    // (geometry only: the cached gathers keep what the gather that built the cache wrote)
    neighbour_count[l] = g_sum.neighbours;
#endif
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

#if TREE >= 3
// The group's interaction list (src/indirect/groups.rs ReceiverGroups::visit): every pair range
// and aggregate, each sender loaded once and evaluated for this invocation's RPT receivers. A
// padding slot (no receiver) computes for the group's first receiver and writes nothing.
void main() {
    uint group = gl_WorkGroupID.x;
    uint id[RPT];
    bool valid[RPT];
    vec3 c[RPT], n[RPT];
    vec4 k[RPT];
    uint species[RPT];
    bool is_ground[RPT];
    Gather g[RPT];
    for (uint q = 0u; q < RPT; ++q) {
        uint l = group_order[group * GROUP_SIZE + q * LANES + gl_LocalInvocationID.x];
        valid[q] = l != 0xFFFFFFFFu;
        id[q] = valid[q] ? l : group_order[group * GROUP_SIZE];
        LeafGpu me = leaves[id[q]];
        c[q] = me.centre_area.xyz;
        n[q] = me.normal_species.xyz;
        species[q] = uint(me.normal_species.w);
        k[q] = kernels[species[q]].params;
        is_ground[q] = GROUND == 1 && species[q] == push.ground_ids.w;
        g[q] = gather_begin();
    }
    uvec4 grp = groups[group];
#if PAIR_CACHE
    uint term = pair_offset[group];
#endif
#if PAIR_CACHE == 2
    for (uint r = grp.x; r < grp.x + grp.y; ++r) {
        uvec2 range = ranges[r];
        for (uint j = range.x; j < range.y; ++j) {
            vec3 bf, bb;
            sender_exitance(j, bf, bb);
            uvec4 codes = texelFetch(pair_codes, int(term * LANES + gl_LocalInvocationID.x));
            ++term;
            for (uint q = 0u; q < RPT; ++q) gather_code(g[q], codes[q], bf, bb);
        }
    }
    for (uint q = 0u; q < RPT; ++q) {
        vec2 f = pair_sums[id[q]];
        g[q].f_front = f.x;
        g[q].f_back = f.y;
    }
#else
    for (uint r = grp.x; r < grp.x + grp.y; ++r) {
        uvec2 range = ranges[r];
        for (uint j = range.x; j < range.y; ++j) {
            uint i = texelFetch(sorted_texels, int(j)).x;
            vec4 centre_area = texelFetch(leaf_texels, int(2u * i));
            vec3 normal = texelFetch(leaf_texels, int(2u * i + 1u)).xyz;
#if PAIR_CACHE == 1
            // (what the cached gathers will read)
            vec3 bf, bb;
            sender_exitance(j, bf, bb);
#else
            vec3 bf = texelFetch(exitance_texels, int(2u * i)).rgb;
            vec3 bb = texelFetch(exitance_texels, int(2u * i + 1u)).rgb;
#endif
            // A ground patch sees the sender through the canopy below it, toward the patch (a
            // group never mixes materials: only the ground's groups read the views).
            float view = 1.0;
#if GROUND
            vec4 sender_view = is_ground[0] ? ground_fits[i].slope_offset : vec4(0.0);
#endif
#if PAIR_CACHE == 1
            uvec4 codes = uvec4(0u);
            for (uint q = 0u; q < RPT; ++q) {
#if GROUND
                if (is_ground[0]) view = ground_view_along(sender_view, centre_area.xyz, c[q]);
#endif
                codes[q] = gather_pair_coded(g[q], c[q], n[q], k[q], centre_area, normal, bf, bb,
                                             is_ground[q] ? view : 1.0, i == id[q]);
            }
            imageStore(pair_codes_out, int(term * LANES + gl_LocalInvocationID.x), codes);
            ++term;
#else
            for (uint q = 0u; q < RPT; ++q) {
#if GROUND
                if (is_ground[0]) view = ground_view_along(sender_view, centre_area.xyz, c[q]);
#endif
                gather_pair(g[q], c[q], n[q], k[q], centre_area, normal, bf, bb,
                            is_ground[q] ? view : 1.0, i == id[q]);
            }
#endif
        }
    }
#if PAIR_CACHE == 1
    for (uint q = 0u; q < RPT; ++q)
        if (valid[q]) pair_sums_out[id[q]] = vec2(g[q].f_front, g[q].f_back);
#endif
#endif
#if TREE == 4
    for (uint a = grp.z; a < grp.z + grp.w; ++a) {
        int slot = int(group_aggregates[a]);
        vec4 centroid_mean = texelFetch(far_geometry_texels, 3 * slot);
        vec4 diag_area = texelFetch(far_geometry_texels, 3 * slot + 1);
        vec4 tensor_off = texelFetch(far_geometry_texels, 3 * slot + 2);
        NodeExitanceGpu x;
        int e = 12 * slot;
        x.s = texelFetch(far_exitance_texels, e);
        for (int c6 = 0; c6 < 6; ++c6) x.t[c6] = texelFetch(far_exitance_texels, e + 1 + c6);
        for (int c3 = 0; c3 < 3; ++c3) x.v[c3] = texelFetch(far_exitance_texels, e + 7 + c3);
        x.b_max = texelFetch(far_exitance_texels, e + 10);
#if GROUND
        vec4 far_view = is_ground[0] ? texelFetch(far_exitance_texels, e + 11) : vec4(0.0);
#endif
        for (uint q = 0u; q < RPT; ++q) {
            float weight = 1.0;
#if GROUND
            if (is_ground[0]) weight = ground_view_along(far_view, centroid_mean.xyz, c[q]);
#endif
            gather_node(g[q], c[q], n[q], k[q], centroid_mean, diag_area.w, diag_area.xyz,
                        tensor_off.xyz, x, weight);
        }
    }
#endif
    for (uint q = 0u; q < RPT; ++q)
        if (valid[q]) finish(id[q], c[q], n[q], species[q], k[q], is_ground[q], g[q]);
}
#else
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
                float weight = 1.0;
#if GROUND
                if (is_ground)
                    weight = ground_view_along(node_exitance[links.w].ground_fit,
                                               nodes[node].centroid_mean.xyz, c);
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
    }
    finish(l, c, n, species, k, is_ground, g_sum);
}
#endif
