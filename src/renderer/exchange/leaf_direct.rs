//! Per-leaf direct light (compute): the sun and sky irradiance on both faces of every leaf, with
//! the forward pass's visibility, turned into the exitance `B_front`, `B_back` (eq. 4-7) that the
//! exchange gathers. Runs only when the light changes.

use crate::gpu::util::{self, Desc, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult};
use crate::passes::bindings::shading;
use crate::passes::scene::{SceneInputs, SkyShading, SunShading};
use crate::passes::shared::ExchangePush;
use ash::vk;

pub struct LeafDirectPass {
    pipeline: Pipeline,
}

impl LeafDirectPass {
    /// `leaves`: `LeafGpu` per leaf; `materials`: per species; `b_direct`: 2 × vec4 per leaf (out);
    /// `e_direct`: when given, each face's direct irradiance too, 2 × vec4 per leaf (out).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        gpu: &Gpu,
        sun: SunShading,
        sky: SkyShading,
        inputs: &SceneInputs,
        leaves: &Buffer,
        materials: &Buffer,
        b_direct: &Buffer,
        e_direct: Option<&Buffer>,
    ) -> GpuResult<LeafDirectPass> {
        let ctx = &gpu.ctx;
        let cs = vk::ShaderStageFlags::COMPUTE;
        let mut items = vec![
            (shading::FRAME, cs, Desc::Uniform(inputs.frame)),
            (shading::LEAVES, cs, Desc::Storage(leaves)),
            (shading::MATERIALS, cs, Desc::Storage(materials)),
            (shading::DIRECT_EXITANCE, cs, Desc::Storage(b_direct)),
        ];
        if let Some(e) = e_direct {
            items.push((shading::DIRECT_IRRADIANCE, cs, Desc::Storage(e)));
        }
        crate::passes::scene::bind_light_inputs(sun, sky, inputs, cs, &mut items);
        let layout =
            util::written_layout(ctx, &items, std::mem::size_of::<ExchangePush>() as u32, cs)?;
        let variant = crate::passes::variants::LeafDirect {
            sun: sun as u32,
            sky: sky as u32,
            irradiance: e_direct.is_some(),
        }
        .variant()
        .key;
        Ok(LeafDirectPass {
            pipeline: Pipeline::compute(ctx, &variant, layout)?,
        })
    }

    /// Records the dispatch. The frame's barriers (its declared uses, `renderer::frame`) put the
    /// shadow map in `SHADER_READ_ONLY_OPTIMAL` before it and make `B_direct` visible to what
    /// reads it after (the exchange, the per-fragment baseline).
    pub fn record(&self, gpu: &Gpu, cmd: vk::CommandBuffer, push: &ExchangePush) {
        self.pipeline.bind(cmd);
        self.pipeline.push(cmd, vk::ShaderStageFlags::COMPUTE, push);
        // SAFETY: recording; pipeline and set bound; the shadow map is in SHADER_READ_ONLY_OPTIMAL
        // and written (the frame's barrier before this pass).
        unsafe {
            gpu.device()
                .cmd_dispatch(cmd, push.grid_dims[3].div_ceil(64), 1, 1)
        };
    }
}
