//! The frame as data: the passes a renderer has are chosen once from its scene
//! ([`Renderer::passes`], built with the renderer), each frame runs those of them it needs
//! ([`Renderer::frame_passes`]), and recording, the timestamp names and the pass list that
//! `--timings` and `--json` report all follow that one list (docs/architecture.md "The frame").

use super::exchange::LeafExchange;
use super::{ComponentImages, FrameOutput, FrameRequest, Renderer};
use crate::component::Component;
use crate::gpu::sync::{Use, UseState};
use crate::gpu::util;
use crate::gpu::{Buffer, Gpu, GpuResult, Image, TimestampPool};
use crate::passes::tonemap::TonemapPass;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::ops::Range;
use std::time::Instant;

/// One pass of the frame. The variants are in recording order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FramePass {
    /// The sun's shadow map (`passes::shadow`).
    Shadow,
    /// Each exchange element's direct light `B_front`, `B_back` (`renderer::exchange`).
    LeafDirect,
    /// The exchange's bounces (`renderer::exchange`).
    Indirect,
    /// The forward pass: depth pre-pass, then every surface shaded (`passes::scene`).
    Forward,
    /// The sky background, drawn inside the forward pass's rendering scope (`passes::sky`).
    Sky,
    /// The supersampled images averaged to the output size (`passes::resolve`).
    Resolve,
    /// One component tone-mapped to RGBA8 (`passes::tonemap`).
    Tonemap,
    /// The float component images copied to host-visible buffers.
    Readback,
}

impl FramePass {
    /// Its name in the GPU timestamps, `--timings` and `--json`.
    pub const fn name(self) -> &'static str {
        match self {
            FramePass::Shadow => "shadow",
            FramePass::LeafDirect => "leaf-direct",
            FramePass::Indirect => "indirect",
            FramePass::Forward => "forward",
            FramePass::Sky => "sky",
            FramePass::Resolve => "resolve",
            FramePass::Tonemap => "tonemap",
            FramePass::Readback => "readback",
        }
    }

    /// Recorded inside the forward pass's rendering scope: its span nests in the forward pass's.
    const fn in_forward_scope(self) -> bool {
        matches!(self, FramePass::Sky)
    }

    /// Depends on the light alone: runs on the first frame after the light changes.
    pub const fn follows_the_light(self) -> bool {
        matches!(self, FramePass::Shadow | FramePass::LeafDirect)
    }
}

/// A resource the frame's passes hand each other; what each pass does with it is declared
/// ([`Renderer::uses`]) and the barriers between the passes follow from those declarations
/// (`gpu::sync`), frame after frame (the state carries over: a frame that does not re-light reads
/// the light an earlier one wrote).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum FrameResource {
    /// The sun's shadow map (depth).
    ShadowMap,
    /// The exchange's buffers: each element's direct exitance, its gathered irradiance, the
    /// bounces' exitance.
    ExchangeLight,
    /// The forward pass's component images (the resolved samples with MSAA).
    ForwardImages,
    /// The supersampled images averaged to the output size.
    ResolvedImages,
    /// The frame uniforms (written in stream order at the head of a frame that changed them).
    FrameUniforms,
}

impl FrameResource {
    pub(super) const COUNT: usize = 5;
}

/// Uses of the frame's resources, as the passes make them.
mod uses {
    use crate::gpu::sync::Use;
    use ash::vk::{AccessFlags2 as A, ImageLayout as L, PipelineStageFlags2 as S};

    pub const SHADOW_WRITE: Use = Use::image(
        S::from_raw(S::EARLY_FRAGMENT_TESTS.as_raw() | S::LATE_FRAGMENT_TESTS.as_raw()),
        A::from_raw(
            A::DEPTH_STENCIL_ATTACHMENT_WRITE.as_raw() | A::DEPTH_STENCIL_ATTACHMENT_READ.as_raw(),
        ),
        L::DEPTH_ATTACHMENT_OPTIMAL,
    )
    .discarding();
    pub const SHADOW_LOOKUP_CS: Use = Use::image(
        S::COMPUTE_SHADER,
        A::SHADER_SAMPLED_READ,
        L::SHADER_READ_ONLY_OPTIMAL,
    );
    pub const SHADOW_LOOKUP_FS: Use = Use::image(
        S::FRAGMENT_SHADER,
        A::SHADER_SAMPLED_READ,
        L::SHADER_READ_ONLY_OPTIMAL,
    );
    /// Leaf-direct writes each element's direct exitance.
    pub const LIGHT_WRITE: Use = Use::buffer(S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE);
    /// The exchange reads its senders (storage and texel views) and writes what it gathers.
    pub const LIGHT_EXCHANGE: Use = Use::buffer(
        S::COMPUTE_SHADER,
        A::from_raw(
            A::SHADER_STORAGE_READ.as_raw()
                | A::SHADER_SAMPLED_READ.as_raw()
                | A::SHADER_STORAGE_WRITE.as_raw(),
        ),
    );
    /// The forward pass reads each element's light: per vertex (texel views, storage) and per
    /// fragment.
    pub const LIGHT_SHADE: Use = Use::buffer(
        S::from_raw(S::VERTEX_SHADER.as_raw() | S::FRAGMENT_SHADER.as_raw()),
        A::from_raw(A::SHADER_STORAGE_READ.as_raw() | A::SHADER_SAMPLED_READ.as_raw()),
    );
    pub const ATTACHMENT: Use = Use::image(
        S::COLOR_ATTACHMENT_OUTPUT,
        A::COLOR_ATTACHMENT_WRITE,
        L::COLOR_ATTACHMENT_OPTIMAL,
    )
    .discarding();
    pub const COMPUTE_READ: Use = Use::image(S::COMPUTE_SHADER, A::SHADER_STORAGE_READ, L::GENERAL);
    pub const COMPUTE_WRITE: Use =
        Use::image(S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE, L::GENERAL).discarding();
    pub const COPY_READ: Use = Use::image(S::COPY, A::TRANSFER_READ, L::TRANSFER_SRC_OPTIMAL);
    /// `vkCmdUpdateBuffer` of the frame uniforms.
    pub const UNIFORMS_WRITE: Use = Use::buffer(S::ALL_TRANSFER, A::TRANSFER_WRITE);
    /// Their readers: the shadow map's vertex stage, the per-leaf direct light's compute shader
    /// (its shadow lookups), the forward pass's and the sky's vertex and fragment stages.
    pub const UNIFORMS_VS: Use = Use::buffer(S::VERTEX_SHADER, A::UNIFORM_READ);
    pub const UNIFORMS_CS: Use = Use::buffer(S::COMPUTE_SHADER, A::UNIFORM_READ);
    pub const UNIFORMS_VS_FS: Use = Use::buffer(
        S::from_raw(S::VERTEX_SHADER.as_raw() | S::FRAGMENT_SHADER.as_raw()),
        A::UNIFORM_READ,
    );
}

/// What one frame records beyond the pass list: the bounces it runs and what it reads back.
#[derive(Debug, Clone)]
struct FramePlan {
    passes: Vec<FramePass>,
    bounces: Range<usize>,
    req: FrameRequest,
    /// The tone map's image mask for `req.ldr`.
    image_mask: u32,
}

impl Renderer {
    /// What `pass` does with the frame's resources, in the order it does it (only those this
    /// renderer has: the shadow map with a sun, the exchange with a kernel).
    fn uses(&self, pass: FramePass) -> Vec<(FrameResource, Use)> {
        use FrameResource as R;
        let shadow = self.shadow.is_some();
        let outputs = match self.resolve.is_some() {
            true => R::ResolvedImages,
            false => R::ForwardImages,
        };
        let mut u = Vec::new();
        match pass {
            FramePass::Shadow => {
                u.push((R::FrameUniforms, uses::UNIFORMS_VS));
                u.push((R::ShadowMap, uses::SHADOW_WRITE));
            }
            FramePass::LeafDirect => {
                u.push((R::FrameUniforms, uses::UNIFORMS_CS));
                if shadow {
                    u.push((R::ShadowMap, uses::SHADOW_LOOKUP_CS));
                }
                u.push((R::ExchangeLight, uses::LIGHT_WRITE));
            }
            FramePass::Indirect => u.push((R::ExchangeLight, uses::LIGHT_EXCHANGE)),
            FramePass::Forward => {
                // (and the sky's, drawn inside the forward pass's rendering scope)
                u.push((R::FrameUniforms, uses::UNIFORMS_VS_FS));
                if shadow {
                    u.push((R::ShadowMap, uses::SHADOW_LOOKUP_FS));
                }
                if self.exchange.is_some() {
                    u.push((R::ExchangeLight, uses::LIGHT_SHADE));
                }
                u.push((R::ForwardImages, uses::ATTACHMENT));
            }
            // Drawn inside the forward pass's rendering scope, into its attachments.
            FramePass::Sky => {}
            FramePass::Resolve => {
                u.push((R::ForwardImages, uses::COMPUTE_READ));
                u.push((R::ResolvedImages, uses::COMPUTE_WRITE));
            }
            FramePass::Tonemap => u.push((outputs, uses::COMPUTE_READ)),
            FramePass::Readback => u.push((outputs, uses::COPY_READ)),
        }
        u
    }

    /// The images of `r` (none for a buffer resource).
    fn images_of(&self, r: FrameResource) -> Vec<&Image> {
        match r {
            FrameResource::ShadowMap => self.shadow.iter().map(|s| &s.map).collect(),
            FrameResource::ExchangeLight | FrameResource::FrameUniforms => Vec::new(),
            FrameResource::ForwardImages => self.scene.iter().flat_map(|s| s.targets()).collect(),
            FrameResource::ResolvedImages => {
                self.resolve.iter().flat_map(|r| r.outputs()).collect()
            }
        }
    }

    /// Records the barriers `pass` needs before it, from its declared uses and what the
    /// resources saw before (in this frame or earlier ones).
    fn record_barriers(&self, gpu: &Gpu, cmd: vk::CommandBuffer, pass: FramePass) {
        let mut states = self.sync.borrow_mut();
        for (r, u) in self.uses(pass) {
            if let Some(b) = states[r as usize].then(u) {
                b.record(gpu.device(), cmd, &self.images_of(r));
            }
        }
    }

    /// Forgets what `resources` saw: they were made anew (a re-built forward pass, exchange).
    pub(super) fn reset_sync(&self, resources: &[FrameResource]) {
        let mut states = self.sync.borrow_mut();
        for r in resources {
            states[*r as usize] = UseState::default();
        }
    }

    /// The passes this renderer has, in recording order: each only when the scene needs it.
    pub(super) fn choose_passes(&self) -> Vec<FramePass> {
        let drawn = self.scene.is_some();
        [
            (FramePass::Shadow, self.shadow.is_some()),
            (FramePass::LeafDirect, self.exchange.is_some()),
            (FramePass::Indirect, self.exchange.is_some()),
            (FramePass::Forward, drawn),
            (FramePass::Sky, drawn && self.sky.is_some()),
            (FramePass::Resolve, self.resolve.is_some()),
            (FramePass::Tonemap, drawn),
            (FramePass::Readback, drawn),
        ]
        .into_iter()
        .filter_map(|(p, has)| has.then_some(p))
        .collect()
    }

    pub fn has_timestamps(&self) -> bool {
        self.timestamps.is_some()
    }

    /// The passes the next frame runs, in order: of the renderer's passes, the light-dependent ones
    /// only after a light change, the exchange while bounces are pending, and the tone map and the
    /// read-back when `req` asks for them.
    pub fn frame_passes(&self, req: FrameRequest) -> Vec<FramePass> {
        let bounces = self.pending_bounces();
        self.passes
            .iter()
            .copied()
            .filter(|p| match p {
                p if p.follows_the_light() => self.lighting_dirty,
                FramePass::Indirect => !bounces.is_empty(),
                FramePass::Tonemap => req.ldr.is_some(),
                FramePass::Readback => req.float_components,
                _ => true,
            })
            .collect()
    }

    /// Records and submits one frame, waits for it, reads back what `req` asks for.
    pub fn render(&mut self, gpu: &Gpu, req: FrameRequest) -> GpuResult<FrameOutput> {
        let t0 = Instant::now();
        let mut ts = self.timestamps.take();
        let mut passes = Vec::new();
        let res = gpu.submit_and_wait(|cmd| {
            passes = self.record(gpu, cmd, req, ts.as_mut())?;
            Ok(())
        });
        let gpu_passes = match (&ts, &res) {
            (Some(t), Ok(())) => t.read()?,
            _ => Vec::new(),
        };
        self.timestamps = ts;
        res?;
        let frame_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(FrameOutput {
            ldr: if req.keep_ldr_on_gpu {
                None
            } else {
                self.read_ldr(req)?
            },
            components: self.read_components(req)?,
            gpu_passes,
            frame_ms,
            passes: passes.iter().map(|p| p.name()).collect(),
        })
    }

    /// Records one frame into `cmd`, a command buffer of the caller's that the caller submits
    /// (a window's frame in flight): the passes it runs, in order, each in a span of `ts` when
    /// given (read it after the submission completed). The renderer counts the frame as run: the
    /// next one re-uses its light and depth. Frames recorded so share the renderer's images and
    /// buffers: a caller that keeps several in flight orders each after the previous one on the
    /// GPU (the window does, with one barrier at the head of each frame).
    pub fn record(
        &mut self,
        gpu: &Gpu,
        cmd: vk::CommandBuffer,
        req: FrameRequest,
        mut ts: Option<&mut TimestampPool>,
    ) -> GpuResult<Vec<FramePass>> {
        let plan = self.prepare_frame(gpu, req)?;
        if let Some(t) = ts.as_deref_mut() {
            t.reset(cmd);
        }
        if self.uniforms_dirty {
            self.record_uniforms(gpu, cmd);
            self.uniforms_dirty = false;
        }
        self.record_frame(gpu, cmd, &plan, ts);
        self.lighting_dirty = false;
        // The depth this frame drew serves the next one until the camera moves.
        if let Some(s) = &self.scene {
            s.keep_depth(true);
        }
        self.bounces_done = plan.bounces.end;
        Ok(plan.passes)
    }

    /// The tone-mapped pixels of the last recorded frame that tone-mapped, on the GPU (RGBA8, one
    /// `u32` per pixel, `width`×`height`, row 0 at the top; visible to transfers after the frame's
    /// tone map); `None` before the first such frame.
    pub fn ldr_pixels(&self) -> Option<&Buffer> {
        self.tonemap.as_ref().map(|t| &t.pixels)
    }

    /// The tone-mapped pixels of the last completed frame that read them back (its request had
    /// `keep_ldr_on_gpu` false), RGBA8.
    pub fn ldr_host_pixels(&self) -> GpuResult<Option<Vec<u8>>> {
        Ok(match &self.tonemap {
            Some(t) => t.host_pixels()?.map(<[u8]>::to_vec),
            None => None,
        })
    }

    /// Writes the frame uniforms into their buffer, in stream order: after every earlier read of
    /// them (this frame's predecessors, in flight or not), before this frame's shaders read them.
    fn record_uniforms(&self, gpu: &Gpu, cmd: vk::CommandBuffer) {
        let r = FrameResource::FrameUniforms;
        if let Some(b) = self.sync.borrow_mut()[r as usize].then(uses::UNIFORMS_WRITE) {
            b.record(gpu.device(), cmd, &[]);
        }
        // SAFETY: recording, outside a render pass; `FrameUniforms` is a multiple of 4 bytes and
        // under 65,536 (vkCmdUpdateBuffer's limits; `frame` was made with TRANSFER_DST).
        unsafe {
            gpu.device().cmd_update_buffer(
                cmd,
                self.frame.raw,
                0,
                bytemuck::bytes_of(&self.uniforms),
            )
        };
    }

    /// What the frame needs before recording: the display flag in the uniforms, the tone map and
    /// read-back buffers on first use, the exchange's bounce chain.
    fn prepare_frame(&mut self, gpu: &Gpu, req: FrameRequest) -> GpuResult<FramePlan> {
        let (w, h) = (self.width, self.height);
        // The false-colour neighbour view replaces the indirect image for this frame.
        let display = (req.ldr == Some(Component::Neighbours)) as u32 as f32;
        if self.uniforms.display[0] != display {
            self.uniforms.display[0] = display;
            self.uniforms_dirty = true;
        }
        if req.ldr.is_some() && self.tonemap.is_none() && self.scene.is_some() {
            let images: Vec<&Image> = self.output_images().iter().map(|i| i.1).collect();
            self.tonemap = Some(TonemapPass::new(gpu, &images, w, h)?);
        }
        if let (Some(tm), Some(_), false) = (&mut self.tonemap, req.ldr, req.keep_ldr_on_gpu) {
            tm.ensure_host_copy(gpu)?;
        }
        let n_targets = self.output_images().len();
        if req.float_components && self.readback.len() != n_targets {
            self.readback = (0..n_targets)
                .map(|i| {
                    Buffer::new(
                        &gpu.ctx,
                        &format!("component read-back {i}"),
                        w as u64 * h as u64 * 16,
                        vk::BufferUsageFlags::TRANSFER_DST,
                        MemoryLocation::GpuToCpu,
                    )
                })
                .collect::<GpuResult<_>>()?;
        }
        let bounces = self.pending_bounces();
        if let Some(x) = &mut self.exchange {
            x.prepare_indirect(bounces.clone())?;
        }
        Ok(FramePlan {
            passes: self.frame_passes(req),
            bounces,
            req,
            image_mask: req.ldr.map_or(0, |c| self.image_mask(c)),
        })
    }

    /// Records the plan's passes in order, each in its timestamp span; the forward pass's
    /// rendering scope (and span) stays open over the passes drawn inside it.
    fn record_frame(
        &self,
        gpu: &Gpu,
        cmd: vk::CommandBuffer,
        plan: &FramePlan,
        mut ts: Option<&mut TimestampPool>,
    ) {
        let mut forward_span = None;
        for (i, &pass) in plan.passes.iter().enumerate() {
            self.record_barriers(gpu, cmd, pass);
            let span = ts.as_deref_mut().and_then(|t| t.begin(cmd, pass.name()));
            self.record_pass(gpu, cmd, pass, plan);
            if pass == FramePass::Forward {
                forward_span = span;
            } else if let Some(t) = ts.as_deref_mut() {
                t.end(cmd, span);
            }
            let in_scope = pass == FramePass::Forward || pass.in_forward_scope();
            let next_in_scope = plan.passes.get(i + 1).is_some_and(|p| p.in_forward_scope());
            if let (true, false, Some(scene)) = (in_scope, next_in_scope, &self.scene) {
                scene.end(gpu, cmd);
                if let Some(t) = ts.as_deref_mut() {
                    t.end(cmd, forward_span.take());
                }
            }
        }
    }

    /// Records one pass. [`Renderer::frame_passes`] lists a pass only when the renderer has it.
    fn record_pass(&self, gpu: &Gpu, cmd: vk::CommandBuffer, pass: FramePass, plan: &FramePlan) {
        match pass {
            FramePass::Shadow => {
                if let Some(sp) = &self.shadow {
                    sp.record(gpu, cmd, &self.geometry)
                }
            }
            FramePass::LeafDirect => {
                if let Some(x) = &self.exchange {
                    x.record_direct(gpu, cmd, self.frame_origin)
                }
            }
            FramePass::Indirect => {
                if let Some(x) = &self.exchange {
                    x.record_indirect(gpu, cmd, plan.bounces.clone(), self.uniforms.ground_beyond)
                }
            }
            FramePass::Forward => {
                if let Some(scene) = &self.scene {
                    scene.begin_and_draw(gpu, cmd, &self.geometry)
                }
            }
            FramePass::Sky => {
                if let Some(sky) = &self.sky {
                    sky.record(gpu, cmd)
                }
            }
            FramePass::Resolve => {
                if let Some(r) = &self.resolve {
                    r.record(gpu, cmd)
                }
            }
            FramePass::Tonemap => {
                if let (Some(c), Some(tm)) = (plan.req.ldr, &self.tonemap) {
                    // Colours, not radiance: the neighbour view is shown as is.
                    let (e, curve) = if c == Component::Neighbours {
                        (1.0, crate::display::ToneCurve::Clamp)
                    } else {
                        (self.exposure, self.curve)
                    };
                    let to_host = !plan.req.keep_ldr_on_gpu;
                    tm.record(gpu, cmd, (plan.image_mask, e, curve), to_host)
                }
            }
            FramePass::Readback => self.record_readback(gpu, cmd),
        }
    }

    /// Copies every output image into its read-back buffer, visible to the host after the frame.
    fn record_readback(&self, gpu: &Gpu, cmd: vk::CommandBuffer) {
        let dev = gpu.device();
        // (in TRANSFER_SRC_OPTIMAL: `FrameResource` uses, before the pass)
        let outputs = self.output_images();
        for ((_, img), buf) in outputs.iter().zip(&self.readback) {
            let region = [util::whole_image_copy(util::COLOUR_LAYER, img.desc.extent)];
            // SAFETY: image in TRANSFER_SRC_OPTIMAL (barrier above); buffer holds w·h texels.
            unsafe {
                dev.cmd_copy_image_to_buffer(
                    cmd,
                    img.raw,
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    buf.raw,
                    &region,
                )
            };
        }
        util::copies_to_host_barrier(dev, cmd);
    }

    /// The tone-mapped RGBA8 pixels of the frame, when `req` asked for them.
    fn read_ldr(&self, req: FrameRequest) -> GpuResult<Option<Vec<u8>>> {
        let n = (self.width * self.height) as usize;
        Ok(match req.ldr {
            None => None,
            Some(_) => Some(match self.ldr_host_pixels()? {
                Some(px) => px,
                // Nothing lights the scene: black, opaque.
                None => [0u8, 0, 0, 255].repeat(n),
            }),
        })
    }

    /// The float component images of the frame, when `req` asked for them.
    fn read_components(&self, req: FrameRequest) -> GpuResult<Option<ComponentImages>> {
        if !req.float_components {
            return Ok(None);
        }
        let n = (self.width * self.height) as usize;
        let mut c = ComponentImages {
            width: self.width,
            height: self.height,
            sun: None,
            sky: None,
            indirect: None,
            total: None,
        };
        let masks: Vec<u32> = self.output_images().iter().map(|i| i.0).collect();
        for (mask, b) in masks.into_iter().zip(&self.readback) {
            let img = bytemuck::cast_slice::<u8, [f32; 4]>(&b.read()?[..n * 16]).to_vec();
            *match mask {
                1 => &mut c.sun,
                2 => &mut c.sky,
                4 => &mut c.indirect,
                _ => &mut c.total,
            } = Some(img);
        }
        Ok(Some(c))
    }

    /// With `on`, a light change no longer runs every bounce of the exchange in its first frame:
    /// each frame runs the next one (the shadow map and the direct light in the first), so that a
    /// window stays responsive while the light converges. The frame after the last bounce is the
    /// one-shot frame: the same dispatches on the same buffers, spread over several submissions.
    pub fn set_progressive_bounces(&mut self, on: bool) {
        self.progressive_bounces = on;
    }

    /// (bounces run, bounces of the exchange) for the current light; equal once it converged.
    pub fn exchange_progress(&self) -> (usize, usize) {
        let n = self
            .exchange
            .as_ref()
            .map_or(0, LeafExchange::bounce_dispatches);
        (self.bounces_done.min(n), n)
    }

    /// The bounce dispatches the next frame runs: all of them after a light change, or with
    /// progressive bounces the next one until the chain is done.
    fn pending_bounces(&self) -> Range<usize> {
        let n = self
            .exchange
            .as_ref()
            .map_or(0, LeafExchange::bounce_dispatches);
        let start = if self.lighting_dirty {
            0
        } else {
            self.bounces_done.min(n)
        };
        let end = if self.progressive_bounces {
            (start + 1).min(n)
        } else {
            n
        };
        start..end
    }

    /// The output images with their component masks, in attachment order (each light the scene
    /// has, or their sum alone): the resolved ones when supersampled, the forward pass's own
    /// otherwise.
    fn output_images(&self) -> Vec<(u32, &Image)> {
        let images = match (&self.resolve, &self.scene) {
            (Some(r), _) => &r.images,
            (None, Some(s)) => &s.images,
            (None, None) => return Vec::new(),
        };
        images.iter().map(|i| (i.mask, &i.image)).collect()
    }

    /// The tone map's image mask for component `c`: bit i for each output image that `c`
    /// includes.
    ///
    /// # Panics
    /// When an image holds `c` only in part: a renderer built by [`Renderer::for_total`] asked for
    /// a single component (a caller's mistake; the CLI asks such a renderer for the total only).
    fn image_mask(&self, c: Component) -> u32 {
        let want = c.mask();
        let mut bits = 0;
        for (i, (mask, _)) in self.output_images().iter().enumerate() {
            assert!(
                mask & want == 0 || mask & want == *mask,
                "this renderer draws the total alone (Renderer::for_total): {c:?} is not among its images"
            );
            if mask & want != 0 {
                bits |= 1 << i;
            }
        }
        bits
    }
}
