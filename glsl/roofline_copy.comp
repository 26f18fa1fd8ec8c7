#version 460
// The device's memory bandwidth (`sylva bench --roofline`): copies `count` vec4 from one storage
// buffer to another, one per invocation (16 bytes read and 16 written each).
layout(local_size_x = 64) in;
layout(push_constant) uniform Push { uint count; uint pad[3]; } push;
layout(std430, set = 0, binding = ROOFLINE_COPY_IN) readonly buffer In { vec4 src[]; };
layout(std430, set = 0, binding = ROOFLINE_COPY_OUT) writeonly buffer Out { vec4 dst[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i < push.count) dst[i] = src[i];
}
