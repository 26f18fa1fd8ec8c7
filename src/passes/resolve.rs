//! Supersample resolve (`render.supersample` > 1): the forward pass shades `s × s` samples per
//! pixel into component images `s` times the output's size; this pass averages each pixel's
//! samples into output-sized component images (a box filter over the pixel, as the path tracer
//! filters its samples). Only built when `s > 1`: at `s = 1` the forward pass's images are the
//! output.

use super::bindings::resolve;
use super::scene::{mask_name, ForwardImage, ScenePass, COMPONENT_FORMAT};
use super::shared::ResolvePush;
use crate::gpu::util::{self, Desc, Pipeline};
use crate::gpu::{Gpu, GpuResult, Image, ImageDesc};
use ash::vk;

pub struct ResolvePass {
    pipeline: Pipeline,
    /// One output per image of the forward pass, with its components, in the same order.
    pub images: Vec<ForwardImage>,
    width: u32,
    height: u32,
    factor: u32,
}

impl ResolvePass {
    /// Output images of `width × height` for each component image of `samples`, which is
    /// `factor` times that size.
    pub fn new(
        gpu: &Gpu,
        samples: &ScenePass,
        width: u32,
        height: u32,
        factor: u32,
    ) -> GpuResult<ResolvePass> {
        debug_assert_eq!(
            (samples.width, samples.height),
            (width * factor, height * factor)
        );
        let ctx = &gpu.ctx;
        let usage = vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC;
        let images = samples
            .images
            .iter()
            .map(|s| {
                Ok(ForwardImage {
                    mask: s.mask,
                    image: Image::new(
                        ctx,
                        &format!("{} (resolved)", mask_name(s.mask)),
                        ImageDesc::d2(width, height, COMPONENT_FORMAT, usage),
                    )?,
                })
            })
            .collect::<GpuResult<Vec<_>>>()?;
        let mut writes = Vec::new();
        for (&(from, to), (s, d)) in resolve::IMAGES
            .iter()
            .zip(samples.images.iter().zip(&images))
        {
            writes.push((from, Desc::StorageImage(&s.image)));
            writes.push((to, Desc::StorageImage(&d.image)));
        }
        let variant = super::variants::OverImages {
            file: super::variants::OverImages::RESOLVE,
            images: images.len() as u32,
        }
        .variant()
        .key;
        let pipeline = util::compute_pipeline::<ResolvePush>(ctx, &variant, &writes)?;
        Ok(ResolvePass {
            pipeline,
            images,
            width,
            height,
            factor,
        })
    }

    /// The resolved images in attachment order.
    pub fn outputs(&self) -> Vec<&Image> {
        self.images.iter().map(|i| &i.image).collect()
    }

    /// Records the resolve. The frame's barriers (its declared uses, `renderer::frame`) put the
    /// samples and the outputs in GENERAL before it and hand the outputs on after.
    pub fn record(&self, gpu: &Gpu, cmd: vk::CommandBuffer) {
        let dev = gpu.device();
        self.pipeline.bind(cmd);
        let push = ResolvePush {
            width: self.width,
            height: self.height,
            factor: self.factor,
            pad: 0,
        };
        self.pipeline
            .push(cmd, vk::ShaderStageFlags::COMPUTE, &push);
        // SAFETY: recording, pipeline and set bound; samples and outputs in GENERAL (the frame's
        // barriers before this pass).
        unsafe { dev.cmd_dispatch(cmd, self.width.div_ceil(8), self.height.div_ceil(8), 1) };
    }
}
