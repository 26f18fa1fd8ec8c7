#version 460
// The far field's aggregates for one bounce (src/indirect/tree.rs node_exitance): for every octree
// node that a receiver may send as one (a far slot), the sums of the directional description of
// what its senders emit, from the exitance B of the bounce in progress: Σ A S, Σ A S n nᵀ,
// Σ A D n with S = (B_front + B_back)/2, D = (B_front − B_back)/2, and the brightest face; with
// GROUND 1 (the ground's patches in the exchange) the senders' views of the ground (GroundFit)
// averaged with their exitance Σ A (B_front + B_back) as weights (by area where none sends): the
// senders a patch sees through the canopy are the bright ones of the node's outer shell, so a view
// averaged by area would dim the node (src/indirect/tree.rs ExchangeTree::far_fits).
#include "shared.glsl"

layout(local_size_x = 64) in;
layout(push_constant) uniform PushBlock { ExchangePush push; };
layout(std430, set = 0, binding = FAR_FIELD_LEAVES) readonly buffer Leaves { LeafGpu leaves[]; };
layout(std430, set = 0, binding = FAR_FIELD_NODES) readonly buffer Nodes { NodeGpu nodes[]; };
layout(std430, set = 0, binding = FAR_FIELD_SORTED) readonly buffer Sorted { uint sorted_leaves[]; };
layout(std430, set = 0, binding = FAR_FIELD_FAR_NODES) readonly buffer FarNodes { uint far_nodes[]; };
layout(std430, set = 0, binding = FAR_FIELD_EXITANCE_IN) readonly buffer ExitanceIn { vec4 b_in[]; };
layout(std430, set = 0, binding = FAR_FIELD_NODE_EXITANCE) writeonly buffer NodeExitance { NodeExitanceGpu node_exitance[]; };
#if GROUND
layout(std430, set = 0, binding = FAR_FIELD_GROUND_FITS) readonly buffer GroundFits { GroundFit ground_fits[]; };
#endif

void main() {
    uint slot = gl_GlobalInvocationID.x;
    // grid_dims.y: far slots (the dispatch is rounded up to whole groups).
    if (slot >= push.grid_dims.y) return;
    uvec4 links = nodes[far_nodes[slot]].links;
    vec3 s = vec3(0.0), b_max = vec3(0.0);
    vec3 t[6] = vec3[6](vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0));
    vec3 v[3] = vec3[3](vec3(0.0), vec3(0.0), vec3(0.0));
    vec4 fit_by_exitance = vec4(0.0), fit_by_area = vec4(0.0);
    float exitance = 0.0, area = 0.0;
    for (uint j = links.x; j < links.y; ++j) {
        uint i = sorted_leaves[j];
        float a = leaves[i].centre_area.w;
        vec3 n = leaves[i].normal_species.xyz;
        vec3 bf = b_in[2u * i].rgb, bb = b_in[2u * i + 1u].rgb;
        vec3 si = 0.5 * a * (bf + bb), di = 0.5 * a * (bf - bb);
        s += si;
        t[0] += si * (n.x * n.x);
        t[1] += si * (n.y * n.y);
        t[2] += si * (n.z * n.z);
        t[3] += si * (n.x * n.y);
        t[4] += si * (n.x * n.z);
        t[5] += si * (n.y * n.z);
        v[0] += di * n.x;
        v[1] += di * n.y;
        v[2] += di * n.z;
        b_max = max(b_max, max(bf, bb));
#if GROUND
        vec4 fit = ground_fits[i].slope_offset;
        float w = a * dot(bf + bb, vec3(1.0));
        fit_by_exitance += w * fit;
        exitance += w;
        fit_by_area += a * fit;
        area += a;
#endif
    }
    node_exitance[slot].s = vec4(s, 0.0);
    for (int c = 0; c < 6; ++c) node_exitance[slot].t[c] = vec4(t[c], 0.0);
    for (int c = 0; c < 3; ++c) node_exitance[slot].v[c] = vec4(v[c], 0.0);
    node_exitance[slot].b_max = vec4(b_max, 0.0);
    node_exitance[slot].ground_fit = exitance > 0.0 ? fit_by_exitance / exitance
                                   : area > 0.0 ? fit_by_area / area : vec4(0.0, 0.0, 0.0, 1.0);
}
