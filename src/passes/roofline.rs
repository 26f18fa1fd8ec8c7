//! The device's roofline (`sylva bench --roofline`): two small compute kernels that measure what
//! the device can do at best, so that a pass's throughput can be read as a fraction of it.
//! `glsl/roofline_fma.comp` runs independent vec4 FMA chains in registers (the arithmetic peak);
//! `glsl/roofline_copy.comp` copies a large buffer (the memory bandwidth). Wall-clock timed around
//! a submission (lavapipe's timestamps around compute are unreliable, docs/performance.md), best
//! of a few runs.

use super::bindings::{roofline_copy, roofline_fma};
use crate::gpu::util::{self, Desc};
use crate::gpu::{Buffer, Gpu, GpuResult};
use ash::vk;
use std::time::Instant;

/// FMA chains per invocation in `roofline_fma.comp` (its `CHAINS`).
const CHAINS: u64 = 8;
/// Steps of each chain: within llvmpipe's 65,535 loop iterations per invocation.
const ITERATIONS: u32 = 4096;
/// Invocations of the FMA kernel.
const FMA_INVOCATIONS: u32 = 64 * 256;
/// vec4 copied by the bandwidth kernel (64 MiB read, 64 MiB written).
const COPY_COUNT: u32 = 1 << 22;
/// Runs of each kernel; the fastest counts.
const RUNS: usize = 3;

/// What the device reached on the two kernels.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Roofline {
    /// Fused multiply-adds, as 2 flops each, per second (×10⁹).
    pub fma_gflops: f64,
    /// Bytes read plus written per second (×10⁹).
    pub bandwidth_gbs: f64,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    n: u32,
    pad: [u32; 3],
}

impl Roofline {
    pub fn measure(gpu: &Gpu) -> GpuResult<Roofline> {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let buffer = |name: &str, bytes: u64| {
            Buffer::new(
                &gpu.ctx,
                name,
                bytes,
                storage,
                gpu_allocator::MemoryLocation::GpuOnly,
            )
        };
        let fma_out = buffer("roofline fma results", FMA_INVOCATIONS as u64 * 16)?;
        let fma = util::compute_pipeline::<Push>(
            &gpu.ctx,
            "roofline_fma.comp",
            &[(roofline_fma::OUT, Desc::Storage(&fma_out))],
        )?;
        let src = buffer("roofline copy source", COPY_COUNT as u64 * 16)?;
        let dst = buffer("roofline copy destination", COPY_COUNT as u64 * 16)?;
        let copy = util::compute_pipeline::<Push>(
            &gpu.ctx,
            "roofline_copy.comp",
            &[
                (roofline_copy::IN, Desc::Storage(&src)),
                (roofline_copy::OUT, Desc::Storage(&dst)),
            ],
        )?;
        let best = |pipeline: &util::Pipeline, n: u32, groups: u32| -> GpuResult<f64> {
            let mut best = f64::INFINITY;
            for _ in 0..RUNS {
                let t = Instant::now();
                gpu.submit_and_wait(|cmd| {
                    pipeline.bind(cmd);
                    pipeline.push(cmd, vk::ShaderStageFlags::COMPUTE, &Push { n, pad: [0; 3] });
                    // SAFETY: recording; pipeline and its fully written set are bound.
                    unsafe { gpu.device().cmd_dispatch(cmd, groups, 1, 1) };
                    Ok(())
                })?;
                best = best.min(t.elapsed().as_secs_f64());
            }
            Ok(best)
        };
        let fma_s = best(&fma, ITERATIONS, FMA_INVOCATIONS / 64)?;
        let copy_s = best(&copy, COPY_COUNT, COPY_COUNT / 64)?;
        let flops = FMA_INVOCATIONS as f64 * ITERATIONS as f64 * (CHAINS * 4 * 2) as f64;
        Ok(Roofline {
            fma_gflops: flops / fma_s * 1e-9,
            bandwidth_gbs: 2.0 * COPY_COUNT as f64 * 16.0 / copy_s * 1e-9,
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_kernel_runs_as_many_chains_as_counted() {
        let src = include_str!("../../glsl/roofline_fma.comp");
        assert!(src.contains(&format!("#define CHAINS {}\n", super::CHAINS)));
    }
}
