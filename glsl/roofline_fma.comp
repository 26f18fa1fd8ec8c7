#version 460
// The device's fused multiply-add rate (`sylva bench --roofline`): every invocation runs CHAINS
// independent vec4 FMA chains for `iterations` steps in registers and writes one value (so the
// work cannot be removed). 2 × 4 × CHAINS flops per step.
layout(local_size_x = 64) in;
layout(push_constant) uniform Push { uint iterations; uint pad[3]; } push;
layout(std430, set = 0, binding = ROOFLINE_FMA_OUT) writeonly buffer Out { vec4 result[]; };

#define CHAINS 8

void main() {
    float s = float(gl_GlobalInvocationID.x) * 1e-7;
    vec4 a[CHAINS];
    for (int c = 0; c < CHAINS; ++c) a[c] = vec4(s + float(c), s - float(c), s * 0.5, 1.0 - s);
    const vec4 m = vec4(0.999999, 0.9999995, 1.0000001, 0.9999998);
    const vec4 b = vec4(1e-7, -1e-7, 2e-7, -2e-7);
    for (uint i = 0u; i < push.iterations; ++i)
        for (int c = 0; c < CHAINS; ++c) a[c] = fma(a[c], m, b);
    vec4 sum = vec4(0.0);
    for (int c = 0; c < CHAINS; ++c) sum += a[c];
    result[gl_GlobalInvocationID.x] = sum;
}
