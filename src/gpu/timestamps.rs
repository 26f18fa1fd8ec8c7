//! GPU timestamps per pass: a query pool reset inside the command buffer, 64-bit results read after
//! the fence, masked by `timestampValidBits` and scaled by `timestampPeriod`.

use super::{Gpu, GpuResult, VkCall};
use ash::vk;
use std::sync::Arc;

/// Time a named pass took on the GPU.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PassTiming {
    pub name: String,
    /// Start, relative to the first timestamp of the frame (ms).
    pub start_ms: f64,
    pub ms: f64,
}

pub struct TimestampPool {
    ctx: Arc<super::Context>,
    pool: vk::QueryPool,
    capacity: u32,
    names: Vec<&'static str>,
    period_ns: f64,
    valid_mask: u64,
}

impl TimestampPool {
    /// `None` when the queue has no timestamps (the caller reports it; nothing crashes).
    pub fn new(gpu: &Gpu, max_passes: u32) -> GpuResult<Option<TimestampPool>> {
        if !gpu.timestamps_supported {
            return Ok(None);
        }
        // SAFETY: plain query.
        let qprops = unsafe {
            gpu.ctx
                .instance
                .get_physical_device_queue_family_properties(gpu.ctx.physical)
        };
        let bits = qprops[gpu.queue_family as usize].timestamp_valid_bits;
        let capacity = max_passes * 2;
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(capacity);
        // SAFETY: valid create info.
        let pool =
            unsafe { gpu.device().create_query_pool(&info, None) }.call("vkCreateQueryPool")?;
        Ok(Some(TimestampPool {
            ctx: gpu.ctx.clone(),
            pool,
            capacity,
            names: Vec::new(),
            period_ns: gpu.ctx.properties.limits.timestamp_period as f64,
            valid_mask: if bits >= 64 {
                u64::MAX
            } else {
                (1u64 << bits) - 1
            },
        }))
    }

    /// Resets the pool inside `cmd` (must be recorded before the first `begin`).
    pub fn reset(&mut self, cmd: vk::CommandBuffer) {
        self.names.clear();
        // SAFETY: outside a render pass; the pool is not in use by a pending submission
        // (the previous one was waited on).
        unsafe {
            self.ctx
                .device
                .cmd_reset_query_pool(cmd, self.pool, 0, self.capacity)
        };
    }

    /// Writes the start timestamp of pass `name`; returns its slot for `end`.
    pub fn begin(&mut self, cmd: vk::CommandBuffer, name: &'static str) -> Option<u32> {
        let slot = self.names.len() as u32;
        if 2 * slot + 1 >= self.capacity {
            return None;
        }
        self.names.push(name);
        // SAFETY: query index inside the pool, reset earlier in this command buffer.
        unsafe {
            self.ctx.device.cmd_write_timestamp2(
                cmd,
                vk::PipelineStageFlags2::ALL_COMMANDS,
                self.pool,
                2 * slot,
            )
        };
        Some(slot)
    }

    pub fn end(&mut self, cmd: vk::CommandBuffer, slot: Option<u32>) {
        if let Some(slot) = slot {
            // SAFETY: as in `begin`.
            unsafe {
                self.ctx.device.cmd_write_timestamp2(
                    cmd,
                    vk::PipelineStageFlags2::ALL_COMMANDS,
                    self.pool,
                    2 * slot + 1,
                )
            };
        }
    }

    /// Reads the results of the last submission (call after its fence).
    pub fn read(&self) -> GpuResult<Vec<PassTiming>> {
        let n = self.names.len() * 2;
        if n == 0 {
            return Ok(Vec::new());
        }
        let mut data = vec![0u64; n];
        // SAFETY: the queries were written by a submission that has completed (fence waited).
        unsafe {
            self.ctx.device.get_query_pool_results(
                self.pool,
                0,
                &mut data,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .call("vkGetQueryPoolResults")?;
        let first = data[0];
        let tick_ms = self.period_ns * 1e-6;
        let to_ms = |t: u64| ticks_between(first, t, self.valid_mask) as f64 * tick_ms;
        Ok(self
            .names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let (a, b) = (data[2 * i], data[2 * i + 1]);
                PassTiming {
                    name: name.to_string(),
                    start_ms: to_ms(a),
                    ms: ticks_between(a, b, self.valid_mask) as f64 * tick_ms,
                }
            })
            .collect())
    }
}

/// Ticks from timestamp `a` to a later `b` on a counter of `valid_mask`'s bits, across a wrap:
/// the difference modulo 2^bits. (Masking each value first and then subtracting gives a huge
/// number when the counter wrapped between them.)
fn ticks_between(a: u64, b: u64, valid_mask: u64) -> u64 {
    b.wrapping_sub(a) & valid_mask
}

impl Drop for TimestampPool {
    fn drop(&mut self) {
        // SAFETY: owners wait for the GPU before dropping.
        unsafe { self.ctx.device.destroy_query_pool(self.pool, None) };
    }
}

#[cfg(test)]
mod tests {
    use super::ticks_between;

    #[test]
    fn a_counter_wrap_between_two_timestamps_keeps_the_duration() {
        let mask = (1u64 << 36) - 1;
        assert_eq!(ticks_between(100, 250, mask), 150);
        // 6 ticks before the wrap to 10 ticks after it.
        assert_eq!(ticks_between(mask - 5, 10, mask), 16);
        // Bits above the valid ones (undefined per the spec) do not matter.
        assert_eq!(ticks_between(0xdead << 36 | 7, 0xbeef << 36 | 9, mask), 2);
        assert_eq!(ticks_between(u64::MAX - 1, 3, u64::MAX), 5);
    }
}
