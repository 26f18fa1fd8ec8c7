//! Presentation: the window's surface and swapchain, and the per-frame copy of the renderer's
//! tone-mapped RGBA8 pixels onto the acquired swapchain image.
//!
//! Path of a frame: the renderer's pixels (already exposure·radiance, clamped, sRGB-encoded) →
//! a host-visible staging buffer → an RGBA8 image (`R8G8B8A8_UNORM`, or `_SRGB` when the
//! swapchain is sRGB, so a blit never re-encodes) → `vkCmdBlitImage` onto the swapchain image
//! (1:1 when the renderer matches the window, else scaled to fit with black bars; the blit does
//! the RGBA→BGRA swizzle) → `PRESENT_SRC`. One frame in flight: the copy's fence is waited on
//! before the next frame, so the staging buffer is free again.
//!
//! Sync: one acquire semaphore (unsignalled again once the fence of the submission that waited
//! on it has signalled), one render-finished semaphore per swapchain image (re-used only when that
//! image is acquired again, so its previous present has consumed it).

use crate::gpu::util;
use crate::gpu::{Buffer, Context, Gpu, GpuError, GpuResult, Image, ImageDesc, VkCall};
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Which present mode the user asked for (`sylva view --present-mode`, `cli::PresentModeArg`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PresentMode {
    Fifo,
    Mailbox,
    Immediate,
}

impl PresentMode {
    fn vk(self) -> vk::PresentModeKHR {
        match self {
            PresentMode::Fifo => vk::PresentModeKHR::FIFO,
            PresentMode::Mailbox => vk::PresentModeKHR::MAILBOX,
            PresentMode::Immediate => vk::PresentModeKHR::IMMEDIATE,
        }
    }
}

/// The result of presenting one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presented {
    /// Shown; the swapchain still fits.
    Ok,
    /// Shown (or skipped) but the swapchain must be re-created (out of date / suboptimal).
    Recreate,
    /// Nothing to present to (zero extent, minimised).
    Skipped,
}

/// A presented image read back: width, height, RGBA8 (row 0 at the top).
pub type Screenshot = (u32, u32, Vec<u8>);

struct Chain {
    raw: vk::SwapchainKHR,
    images: Vec<vk::Image>,
    extent: vk::Extent2D,
    format: vk::SurfaceFormatKHR,
    /// Render-finished semaphore per image.
    done: Vec<vk::Semaphore>,
    can_read: bool,
}

pub struct Presenter {
    ctx: Arc<Context>,
    queue: vk::Queue,
    surface_fn: ash::khr::surface::Instance,
    swapchain_fn: ash::khr::swapchain::Device,
    surface: vk::SurfaceKHR,
    chain: Option<Chain>,
    /// The present mode in use (FIFO when the asked one is not supported).
    pub present_mode: vk::PresentModeKHR,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    acquire: vk::Semaphore,
    staging: Option<Buffer>,
    source: Option<Image>,
    readback: Option<Buffer>,
    /// Swapchains created so far (1 + re-creations).
    pub swapchains_created: u32,
}

fn barrier(
    dev: &ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    src: (vk::PipelineStageFlags2, vk::AccessFlags2),
    dst: (vk::PipelineStageFlags2, vk::AccessFlags2),
    old: vk::ImageLayout,
    new: vk::ImageLayout,
) {
    // One colour level and layer: the swapchain images and the staging image are plain 2D.
    let range = vk::ImageSubresourceRange {
        aspect_mask: vk::ImageAspectFlags::COLOR,
        base_mip_level: 0,
        level_count: 1,
        base_array_layer: 0,
        layer_count: 1,
    };
    util::image_barrier_raw(dev, cmd, image, range, src, dst, old, new);
}

const LAYERS: vk::ImageSubresourceLayers = util::COLOUR_LAYER;

fn is_srgb(f: vk::Format) -> bool {
    matches!(f, vk::Format::B8G8R8A8_SRGB | vk::Format::R8G8B8A8_SRGB)
}

/// `dst` rectangle that fits a `sw`×`sh` image into `dw`×`dh`, aspect kept, centred.
pub fn fit(sw: u32, sh: u32, dw: u32, dh: u32) -> (vk::Offset3D, vk::Offset3D) {
    if sw == dw && sh == dh {
        return (
            vk::Offset3D::default(),
            vk::Offset3D {
                x: dw as i32,
                y: dh as i32,
                z: 1,
            },
        );
    }
    let s = (dw as f64 / sw as f64).min(dh as f64 / sh as f64);
    let w = ((sw as f64 * s).round() as u32).clamp(1, dw);
    let h = ((sh as f64 * s).round() as u32).clamp(1, dh);
    let x = (dw - w) / 2;
    let y = (dh - h) / 2;
    (
        vk::Offset3D {
            x: x as i32,
            y: y as i32,
            z: 0,
        },
        vk::Offset3D {
            x: (x + w) as i32,
            y: (y + h) as i32,
            z: 1,
        },
    )
}

impl Presenter {
    /// Takes ownership of `surface` (destroyed with the presenter, before the window goes).
    pub fn new(
        gpu: &Gpu,
        surface: vk::SurfaceKHR,
        mode: PresentMode,
    ) -> Result<Presenter, GpuError> {
        let ctx = gpu.ctx.clone();
        let surface_fn = ash::khr::surface::Instance::new(&ctx.entry, &ctx.instance);
        let dev = &ctx.device;
        let destroy_surface = |e: GpuError| {
            // SAFETY: the surface is unused (no swapchain was made from it).
            unsafe { surface_fn.destroy_surface(surface, None) };
            e
        };
        // SAFETY: plain query; queue family and surface belong to this device/instance.
        let supported = unsafe {
            surface_fn.get_physical_device_surface_support(ctx.physical, gpu.queue_family, surface)
        }
        .call("vkGetPhysicalDeviceSurfaceSupportKHR")
        .map_err(destroy_surface)?;
        if !supported {
            return Err(destroy_surface(GpuError::Limit(format!(
                "{}: its graphics queue (family {}) cannot present to this window",
                gpu.device_name(),
                gpu.queue_family
            ))));
        }
        // SAFETY: plain query.
        let modes =
            unsafe { surface_fn.get_physical_device_surface_present_modes(ctx.physical, surface) }
                .call("vkGetPhysicalDeviceSurfacePresentModesKHR")
                .map_err(destroy_surface)?;
        let present_mode = if modes.contains(&mode.vk()) {
            mode.vk()
        } else {
            tracing::warn!(
                "present mode {:?} is not supported by this surface; using FIFO",
                mode.vk()
            );
            vk::PresentModeKHR::FIFO
        };
        let swapchain_fn = ash::khr::swapchain::Device::new(&ctx.instance, dev);
        let make = || -> GpuResult<_> {
            let pool_info = vk::CommandPoolCreateInfo::default()
                .queue_family_index(gpu.queue_family)
                .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
            // SAFETY: device is live.
            let pool =
                unsafe { dev.create_command_pool(&pool_info, None) }.call("vkCreateCommandPool")?;
            let alloc = vk::CommandBufferAllocateInfo::default()
                .command_pool(pool)
                .level(vk::CommandBufferLevel::PRIMARY)
                .command_buffer_count(1);
            // SAFETY: pool of this device.
            let cmd = unsafe { dev.allocate_command_buffers(&alloc) }
                .call("vkAllocateCommandBuffers")?[0];
            // SAFETY: device is live. Signalled: the first frame's wait returns at once.
            let fence = unsafe {
                dev.create_fence(
                    &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                    None,
                )
            }
            .call("vkCreateFence")?;
            // SAFETY: device is live.
            let acquire =
                unsafe { dev.create_semaphore(&vk::SemaphoreCreateInfo::default(), None) }
                    .call("vkCreateSemaphore")?;
            Ok((pool, cmd, fence, acquire))
        };
        let (pool, cmd, fence, acquire) = make().map_err(destroy_surface)?;
        Ok(Presenter {
            ctx,
            queue: gpu.queue,
            surface_fn,
            swapchain_fn,
            surface,
            chain: None,
            present_mode,
            pool,
            cmd,
            fence,
            acquire,
            staging: None,
            source: None,
            readback: None,
            swapchains_created: 0,
        })
    }

    /// The swapchain's size, when there is one.
    pub fn extent(&self) -> Option<vk::Extent2D> {
        self.chain.as_ref().map(|c| c.extent)
    }

    pub fn format(&self) -> Option<vk::Format> {
        self.chain.as_ref().map(|c| c.format.format)
    }

    /// Waits for the last frame's copy (so nothing of it is in use) and the queue's presents.
    pub fn wait_idle(&self) -> GpuResult<()> {
        // SAFETY: fence and queue of this device.
        unsafe {
            self.ctx
                .device
                .wait_for_fences(&[self.fence], true, u64::MAX)
                .call("vkWaitForFences")?;
            self.ctx
                .device
                .queue_wait_idle(self.queue)
                .call("vkQueueWaitIdle")
        }
    }

    /// (Re)creates the swapchain for a window of `width`×`height` pixels; with a zero extent
    /// (minimised) there is no swapchain until the next call with a real size.
    pub fn recreate(&mut self, width: u32, height: u32) -> GpuResult<()> {
        self.wait_idle()?;
        let ctx = self.ctx.clone();
        // SAFETY: plain queries.
        let caps = unsafe {
            self.surface_fn
                .get_physical_device_surface_capabilities(ctx.physical, self.surface)
        }
        .call("vkGetPhysicalDeviceSurfaceCapabilitiesKHR")?;
        let extent = if caps.current_extent.width != u32::MAX {
            caps.current_extent
        } else {
            vk::Extent2D {
                width: width.clamp(caps.min_image_extent.width, caps.max_image_extent.width),
                height: height.clamp(caps.min_image_extent.height, caps.max_image_extent.height),
            }
        };
        let old = self.chain.take();
        if extent.width == 0 || extent.height == 0 || width == 0 || height == 0 {
            if let Some(old) = old {
                self.destroy_chain(old);
            }
            return Ok(());
        }
        let format = self.surface_format(&caps)?;
        let can_read = caps
            .supported_usage_flags
            .contains(vk::ImageUsageFlags::TRANSFER_SRC);
        let mut usage = vk::ImageUsageFlags::TRANSFER_DST;
        if can_read {
            usage |= vk::ImageUsageFlags::TRANSFER_SRC;
        }
        let mut count = caps.min_image_count + 1;
        if caps.max_image_count > 0 {
            count = count.min(caps.max_image_count);
        }
        let alpha = if caps
            .supported_composite_alpha
            .contains(vk::CompositeAlphaFlagsKHR::OPAQUE)
        {
            vk::CompositeAlphaFlagsKHR::OPAQUE
        } else {
            vk::CompositeAlphaFlagsKHR::INHERIT
        };
        let info = vk::SwapchainCreateInfoKHR::default()
            .surface(self.surface)
            .min_image_count(count)
            .image_format(format.format)
            .image_color_space(format.color_space)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(usage)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(alpha)
            .present_mode(self.present_mode)
            .clipped(true)
            .old_swapchain(old.as_ref().map_or(vk::SwapchainKHR::null(), |c| c.raw));
        // SAFETY: valid create info; the old swapchain (if any) is retired by this call.
        let created = unsafe { self.swapchain_fn.create_swapchain(&info, None) };
        if let Some(old) = old {
            self.destroy_chain(old);
        }
        let raw = created.call("vkCreateSwapchainKHR")?;
        self.swapchains_created += 1;
        self.chain = Some(self.chain_of(raw, extent, format, can_read)?);
        Ok(())
    }

    /// The window surface's 8-bit format the frames are blitted onto.
    fn surface_format(&self, caps: &vk::SurfaceCapabilitiesKHR) -> GpuResult<vk::SurfaceFormatKHR> {
        let ctx = &self.ctx;
        // SAFETY: plain query.
        let formats = unsafe {
            self.surface_fn
                .get_physical_device_surface_formats(ctx.physical, self.surface)
        }
        .call("vkGetPhysicalDeviceSurfaceFormatsKHR")?;
        // The pixels are sRGB-encoded bytes: a UNORM swapchain shows them as they are (an sRGB
        // one too, since copies and same-kind blits never convert).
        let pref = [
            vk::Format::B8G8R8A8_UNORM,
            vk::Format::R8G8B8A8_UNORM,
            vk::Format::B8G8R8A8_SRGB,
            vk::Format::R8G8B8A8_SRGB,
        ];
        let format = pref
            .iter()
            .find_map(|p| {
                formats
                    .iter()
                    .find(|f| f.format == *p && f.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR)
            })
            .copied()
            .ok_or_else(|| {
                GpuError::Limit(format!(
                    "the window's surface offers no 8-bit RGBA/BGRA format (it offers {:?})",
                    formats.iter().map(|f| f.format).collect::<Vec<_>>()
                ))
            })?;
        // SAFETY: plain query.
        let props = unsafe {
            ctx.instance
                .get_physical_device_format_properties(ctx.physical, format.format)
        };
        if !props
            .optimal_tiling_features
            .contains(vk::FormatFeatureFlags::BLIT_DST)
        {
            return Err(GpuError::Limit(format!(
                "the swapchain format {:?} cannot be a blit destination on this device",
                format.format
            )));
        }
        if !caps
            .supported_usage_flags
            .contains(vk::ImageUsageFlags::TRANSFER_DST)
        {
            return Err(GpuError::Limit(
                "the window's swapchain images cannot be copied to (no TRANSFER_DST usage)".into(),
            ));
        }
        Ok(format)
    }

    /// The chain of the swapchain `raw` just created: its images and one render-finished
    /// semaphore each; on failure the swapchain and what was made are destroyed.
    fn chain_of(
        &mut self,
        raw: vk::SwapchainKHR,
        extent: vk::Extent2D,
        format: vk::SurfaceFormatKHR,
        can_read: bool,
    ) -> GpuResult<Chain> {
        let ctx = self.ctx.clone();
        // SAFETY: swapchain just created.
        let images = match unsafe { self.swapchain_fn.get_swapchain_images(raw) } {
            Ok(i) => i,
            Err(e) => {
                // SAFETY: unused.
                unsafe { self.swapchain_fn.destroy_swapchain(raw, None) };
                return Err(GpuError::Vk {
                    call: "vkGetSwapchainImagesKHR",
                    result: e,
                });
            }
        };
        let mut done = Vec::with_capacity(images.len());
        for (i, img) in images.iter().enumerate() {
            ctx.set_name(*img, &format!("swapchain image {i}"));
            // SAFETY: device is live.
            match unsafe {
                ctx.device
                    .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
            } {
                Ok(s) => done.push(s),
                Err(e) => {
                    self.destroy_chain(Chain {
                        raw,
                        images,
                        extent,
                        format,
                        done,
                        can_read,
                    });
                    return Err(GpuError::Vk {
                        call: "vkCreateSemaphore",
                        result: e,
                    });
                }
            }
        }
        Ok(Chain {
            raw,
            images,
            extent,
            format,
            done,
            can_read,
        })
    }

    fn destroy_chain(&mut self, c: Chain) {
        // SAFETY: callers waited for the queue (wait_idle), so no submission or present uses the
        // swapchain or its semaphores any more.
        unsafe {
            let _ = self.ctx.device.queue_wait_idle(self.queue);
            for s in c.done {
                self.ctx.device.destroy_semaphore(s, None);
            }
            self.swapchain_fn.destroy_swapchain(c.raw, None);
        }
    }

    /// Sizes the staging buffer and the RGBA8 source image for a `w`×`h` renderer.
    fn ensure_source(&mut self, w: u32, h: u32, srgb: bool) -> GpuResult<()> {
        let format = if srgb {
            vk::Format::R8G8B8A8_SRGB
        } else {
            vk::Format::R8G8B8A8_UNORM
        };
        let fits = self.source.as_ref().is_some_and(|s| {
            s.desc.extent.width == w && s.desc.extent.height == h && s.desc.format == format
        });
        if !fits {
            self.source = None;
            self.staging = None;
            self.source = Some(Image::new(
                &self.ctx,
                "view: frame",
                ImageDesc::d2(
                    w,
                    h,
                    format,
                    // SAMPLED only because `Image` always makes a view.
                    vk::ImageUsageFlags::TRANSFER_DST
                        | vk::ImageUsageFlags::TRANSFER_SRC
                        | vk::ImageUsageFlags::SAMPLED,
                ),
            )?);
            self.staging = Some(Buffer::new(
                &self.ctx,
                "view: staging",
                w as u64 * h as u64 * 4,
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
            )?);
        }
        Ok(())
    }

    /// Shows `rgba` (`w`×`h`, RGBA8, row 0 at the top) in the window. With `read_back`, also
    /// returns the presented image as RGBA8 (swapchain size) when the swapchain allows reading.
    pub fn present(
        &mut self,
        rgba: &[u8],
        w: u32,
        h: u32,
        read_back: bool,
    ) -> GpuResult<(Presented, Option<Screenshot>)> {
        let Some(chain) = self.chain.as_ref() else {
            return Ok((Presented::Skipped, None));
        };
        let (extent, format, can_read) = (chain.extent, chain.format.format, chain.can_read);
        let swapchain = chain.raw;
        let dev = self.ctx.device.clone();
        // SAFETY: the fence belongs to this device; after it, the last frame's resources are free.
        unsafe { dev.wait_for_fences(&[self.fence], true, u64::MAX) }.call("vkWaitForFences")?;
        self.ensure_source(w, h, is_srgb(format))?;
        let read_back = read_back && can_read;
        if read_back {
            self.ensure_readback(extent)?;
        }
        let staging = self.staging.as_mut().expect("ensure_source made it");
        staging.write(0, &rgba[..(w * h * 4) as usize])?;

        // SAFETY: swapchain and semaphore live; the semaphore is unsignalled (see module doc).
        let acquired = unsafe {
            self.swapchain_fn.acquire_next_image(
                swapchain,
                u64::MAX,
                self.acquire,
                vk::Fence::null(),
            )
        };
        let (index, suboptimal) = match acquired {
            Ok(r) => r,
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => return Ok((Presented::Recreate, None)),
            Err(e) => {
                return Err(GpuError::Vk {
                    call: "vkAcquireNextImageKHR",
                    result: e,
                })
            }
        };
        let chain = self.chain.as_ref().expect("checked above");
        let image = chain.images[index as usize];
        let done = chain.done[index as usize];
        let cmd = self.cmd;
        // SAFETY: the fence wait above means the command buffer is no longer pending.
        unsafe {
            dev.reset_command_buffer(cmd, vk::CommandBufferResetFlags::empty())
                .call("vkResetCommandBuffer")?;
            dev.begin_command_buffer(
                cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )
            .call("vkBeginCommandBuffer")?;
        }
        self.record_upload(cmd, image, extent, w, h);
        match read_back.then_some(self.readback.as_ref()).flatten() {
            Some(rb) => record_screenshot(&dev, cmd, image, extent, rb),
            None => barrier(
                &dev,
                cmd,
                image,
                COPY_WRITE,
                PRESENT_STAGE,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                vk::ImageLayout::PRESENT_SRC_KHR,
            ),
        }
        // SAFETY: recording → executable.
        unsafe { dev.end_command_buffer(cmd) }.call("vkEndCommandBuffer")?;
        let status = self.submit_and_present(cmd, swapchain, index, done, suboptimal)?;
        let shot = if read_back {
            Some(self.read_screenshot(extent, format)?)
        } else {
            None
        };
        Ok((status, shot))
    }

    /// A read-back buffer that holds a whole swapchain image of `extent`.
    fn ensure_readback(&mut self, extent: vk::Extent2D) -> GpuResult<()> {
        let need = extent.width as u64 * extent.height as u64 * 4;
        if self.readback.as_ref().is_none_or(|b| b.size < need) {
            self.readback = None;
            self.readback = Some(Buffer::new(
                &self.ctx,
                "view: screenshot read-back",
                need,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?);
        }
        Ok(())
    }

    /// Records the staging buffer's `w`×`h` pixels into the source image, the clear of the
    /// swapchain image's bars and the blit onto it (fitted), which leaves it in
    /// `TRANSFER_DST_OPTIMAL`.
    fn record_upload(
        &self,
        cmd: vk::CommandBuffer,
        image: vk::Image,
        extent: vk::Extent2D,
        w: u32,
        h: u32,
    ) {
        let dev = &self.ctx.device;
        let source = self.source.as_ref().expect("ensure_source made it");
        let staging = self.staging.as_ref().expect("ensure_source made it");
        let none = (vk::PipelineStageFlags2::NONE, vk::AccessFlags2::NONE);
        // The swapchain image's transition waits on the acquire semaphore (signalled before
        // ALL_TRANSFER, the submission's wait stage).
        let acquire_stage = (
            vk::PipelineStageFlags2::ALL_TRANSFER,
            vk::AccessFlags2::NONE,
        );
        barrier(
            dev,
            cmd,
            source.raw,
            none,
            COPY_WRITE,
            vk::ImageLayout::UNDEFINED,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
        );
        barrier(
            dev,
            cmd,
            image,
            acquire_stage,
            COPY_WRITE,
            vk::ImageLayout::UNDEFINED,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
        );
        let (dst0, dst1) = fit(w, h, extent.width, extent.height);
        // SAFETY: recording; both images in the layouts set just above; regions inside them.
        unsafe {
            let region = [util::whole_image_copy(
                LAYERS,
                vk::Extent3D {
                    width: w,
                    height: h,
                    depth: 1,
                },
            )];
            dev.cmd_copy_buffer_to_image(
                cmd,
                staging.raw,
                source.raw,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &region,
            );
            let covers = dst0.x == 0
                && dst0.y == 0
                && dst1.x == extent.width as i32
                && dst1.y == extent.height as i32;
            if !covers {
                dev.cmd_clear_color_image(
                    cmd,
                    image,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    &vk::ClearColorValue {
                        float32: [0.0, 0.0, 0.0, 1.0],
                    },
                    &[vk::ImageSubresourceRange {
                        aspect_mask: vk::ImageAspectFlags::COLOR,
                        base_mip_level: 0,
                        level_count: 1,
                        base_array_layer: 0,
                        layer_count: 1,
                    }],
                );
            }
        }
        barrier(
            dev,
            cmd,
            source.raw,
            COPY_WRITE,
            COPY_READ,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        );
        self.record_scaled_blit(cmd, image, (dst0, dst1), w, h);
    }

    /// Records the blit of the source image's `w`×`h` pixels onto `dst` of the swapchain image,
    /// after the clear of its bars (both in `TRANSFER_DST_OPTIMAL`).
    fn record_scaled_blit(
        &self,
        cmd: vk::CommandBuffer,
        image: vk::Image,
        (dst0, dst1): (vk::Offset3D, vk::Offset3D),
        w: u32,
        h: u32,
    ) {
        let dev = &self.ctx.device;
        let source = self.source.as_ref().expect("ensure_source made it");
        // Clear → blit on the swapchain image: same layout, a write-after-write dependency.
        let b = [vk::MemoryBarrier2::default()
            .src_stage_mask(COPY_WRITE.0)
            .src_access_mask(COPY_WRITE.1)
            .dst_stage_mask(COPY_WRITE.0)
            .dst_access_mask(COPY_WRITE.1)];
        // SAFETY: recording.
        unsafe {
            dev.cmd_pipeline_barrier2(cmd, &vk::DependencyInfo::default().memory_barriers(&b));
            let blit = [vk::ImageBlit {
                src_subresource: LAYERS,
                src_offsets: [
                    vk::Offset3D::default(),
                    vk::Offset3D {
                        x: w as i32,
                        y: h as i32,
                        z: 1,
                    },
                ],
                dst_subresource: LAYERS,
                dst_offsets: [dst0, dst1],
            }];
            let filter = if (dst1.x - dst0.x) as u32 == w && (dst1.y - dst0.y) as u32 == h {
                vk::Filter::NEAREST
            } else {
                vk::Filter::LINEAR
            };
            dev.cmd_blit_image(
                cmd,
                source.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &blit,
                filter,
            );
        }
    }

    /// Submits `cmd` (waiting on the acquire, signalling `done`) and presents image `index`.
    fn submit_and_present(
        &self,
        cmd: vk::CommandBuffer,
        swapchain: vk::SwapchainKHR,
        index: u32,
        done: vk::Semaphore,
        suboptimal: bool,
    ) -> GpuResult<Presented> {
        let dev = &self.ctx.device;
        let waits = [vk::SemaphoreSubmitInfo::default()
            .semaphore(self.acquire)
            .stage_mask(vk::PipelineStageFlags2::ALL_TRANSFER)];
        let signals = [vk::SemaphoreSubmitInfo::default()
            .semaphore(done)
            .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
        let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
        let submit = [vk::SubmitInfo2::default()
            .wait_semaphore_infos(&waits)
            .command_buffer_infos(&cmds)
            .signal_semaphore_infos(&signals)];
        // SAFETY: fence signalled (waited on by `present`) → reset; the command buffer is
        // executable.
        unsafe {
            dev.reset_fences(&[self.fence]).call("vkResetFences")?;
            dev.queue_submit2(self.queue, &submit, self.fence)
                .call("vkQueueSubmit2")?;
        }
        let swapchains = [swapchain];
        let indices = [index];
        let wait = [done];
        let info = vk::PresentInfoKHR::default()
            .wait_semaphores(&wait)
            .swapchains(&swapchains)
            .image_indices(&indices);
        // SAFETY: the image was acquired and is transitioned to PRESENT_SRC by the submission
        // that signals `done`.
        let presented = unsafe { self.swapchain_fn.queue_present(self.queue, &info) };
        match presented {
            Ok(false) if !suboptimal => Ok(Presented::Ok),
            Ok(_) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => Ok(Presented::Recreate),
            Err(e) => Err(GpuError::Vk {
                call: "vkQueuePresentKHR",
                result: e,
            }),
        }
    }

    /// The presented image, once the frame's submission is done, as RGBA8.
    fn read_screenshot(&self, extent: vk::Extent2D, format: vk::Format) -> GpuResult<Screenshot> {
        let dev = &self.ctx.device;
        // SAFETY: fence of this device; the read-back is complete after it.
        unsafe { dev.wait_for_fences(&[self.fence], true, u64::MAX) }.call("vkWaitForFences")?;
        let rb = self.readback.as_ref().expect("ensure_readback made it");
        let n = (extent.width * extent.height * 4) as usize;
        let mut px = rb.read()?[..n].to_vec();
        if matches!(
            format,
            vk::Format::B8G8R8A8_UNORM | vk::Format::B8G8R8A8_SRGB
        ) {
            for p in px.chunks_exact_mut(4) {
                p.swap(0, 2);
            }
        }
        Ok((extent.width, extent.height, px))
    }
}

/// A transfer's write, and its read.
const COPY_WRITE: (vk::PipelineStageFlags2, vk::AccessFlags2) = (
    vk::PipelineStageFlags2::ALL_TRANSFER,
    vk::AccessFlags2::TRANSFER_WRITE,
);
const COPY_READ: (vk::PipelineStageFlags2, vk::AccessFlags2) = (
    vk::PipelineStageFlags2::ALL_TRANSFER,
    vk::AccessFlags2::TRANSFER_READ,
);
/// What the presentation engine waits for (the render-finished semaphore's stage).
const PRESENT_STAGE: (vk::PipelineStageFlags2, vk::AccessFlags2) = (
    vk::PipelineStageFlags2::ALL_COMMANDS,
    vk::AccessFlags2::NONE,
);

/// Records the copy of the blitted swapchain image (in `TRANSFER_DST_OPTIMAL`) into `rb`, made
/// visible to the host, and its transition to `PRESENT_SRC_KHR`.
fn record_screenshot(
    dev: &ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    extent: vk::Extent2D,
    rb: &Buffer,
) {
    barrier(
        dev,
        cmd,
        image,
        COPY_WRITE,
        COPY_READ,
        vk::ImageLayout::TRANSFER_DST_OPTIMAL,
        vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
    );
    let region = [util::whole_image_copy(
        LAYERS,
        vk::Extent3D {
            width: extent.width,
            height: extent.height,
            depth: 1,
        },
    )];
    // SAFETY: recording; image in TRANSFER_SRC; the buffer holds the whole image.
    unsafe {
        dev.cmd_copy_image_to_buffer(
            cmd,
            image,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            rb.raw,
            &region,
        )
    };
    let b = [vk::MemoryBarrier2::default()
        .src_stage_mask(COPY_WRITE.0)
        .src_access_mask(COPY_WRITE.1)
        .dst_stage_mask(vk::PipelineStageFlags2::HOST)
        .dst_access_mask(vk::AccessFlags2::HOST_READ)];
    // SAFETY: recording.
    unsafe { dev.cmd_pipeline_barrier2(cmd, &vk::DependencyInfo::default().memory_barriers(&b)) };
    barrier(
        dev,
        cmd,
        image,
        COPY_READ,
        PRESENT_STAGE,
        vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        vk::ImageLayout::PRESENT_SRC_KHR,
    );
}

impl Drop for Presenter {
    fn drop(&mut self) {
        let _ = self.wait_idle();
        if let Some(c) = self.chain.take() {
            self.destroy_chain(c);
        }
        self.staging = None;
        self.source = None;
        self.readback = None;
        // SAFETY: the queue is idle; these objects are ours and no longer used.
        unsafe {
            let dev = &self.ctx.device;
            dev.destroy_semaphore(self.acquire, None);
            dev.destroy_fence(self.fence, None);
            dev.destroy_command_pool(self.pool, None);
            self.surface_fn.destroy_surface(self.surface, None);
        }
    }
}
