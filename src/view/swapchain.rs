//! Presentation: the window's surface and swapchain, and the frames in flight that render into
//! them.
//!
//! Path of a frame, all on the GPU and in one command buffer: the renderer's passes (recorded by
//! the caller into the frame's command buffer) → its tone-mapped pixels (a device-local buffer,
//! already exposure·radiance, clamped, sRGB-encoded) → copied into an RGBA8 image
//! (`R8G8B8A8_UNORM`, or `_SRGB` when the swapchain is sRGB, so a blit never re-encodes) →
//! `vkCmdBlitImage` onto the swapchain image (1:1 when the renderer matches the window, else
//! scaled to fit with black bars; the blit does the RGBA→BGRA swizzle) → `PRESENT_SRC`. No pixel
//! goes through the host, except for a screenshot.
//!
//! Frames in flight ([`FRAMES_IN_FLIGHT`]): each slot has its command buffer, fence, acquire
//! semaphore and timestamp pool; the CPU records frame n+1 while the GPU runs frame n, and waits
//! only for the slot's previous frame (n+1−FRAMES_IN_FLIGHT). The frames share the renderer's
//! images and buffers and this presenter's RGBA8 image, so on the GPU each frame begins with one
//! barrier that orders it after everything submitted before it. The acquire semaphore is waited
//! on at the blit stage only: the renderer's passes run before the swapchain image is free.
//!
//! Sync: an acquire semaphore per slot (unsignalled again once the slot's fence has signalled),
//! one render-finished semaphore per swapchain image (re-used only when that image is acquired
//! again, so its previous present has consumed it).

use crate::gpu::util;
use crate::gpu::{
    Buffer, Context, Gpu, GpuError, GpuResult, Image, ImageDesc, PassTiming, TimestampPool, VkCall,
};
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

/// Frames the CPU records ahead of the GPU.
pub const FRAMES_IN_FLIGHT: usize = 2;

/// What a frame shows: `width`×`height` RGBA8 pixels (one `u32` each, row 0 at the top) in a
/// buffer made with `TRANSFER_SRC`, written by the frame's own commands before it returns them
/// and visible to transfers.
#[derive(Debug, Clone, Copy)]
pub struct FrameSource {
    pub buffer: vk::Buffer,
    pub width: u32,
    pub height: u32,
}

/// What [`Presenter::present_frame`] did.
#[derive(Debug)]
pub struct PresentedFrame {
    pub status: Presented,
    /// The frame was submitted (not skipped, nor turned back by an out-of-date swapchain).
    pub submitted: bool,
    /// The presented image, when asked for and the swapchain can be read.
    pub shot: Option<Screenshot>,
    /// The GPU pass times of the earliest submitted frame not reported yet, which has completed
    /// since (frames report in submission order, [`FRAMES_IN_FLIGHT`] − 1 frames late).
    pub finished: Option<Vec<PassTiming>>,
}

/// One frame in flight's own objects.
struct FrameSlot {
    cmd: vk::CommandBuffer,
    /// Signalled when the slot's last submission completed (created signalled).
    fence: vk::Fence,
    acquire: vk::Semaphore,
    timestamps: Option<TimestampPool>,
    /// The slot's last submission wrote timestamps that were not read yet.
    timed: bool,
}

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
    slots: Vec<FrameSlot>,
    /// The slot the next frame records into.
    next: usize,
    source: Option<Image>,
    readback: Option<Buffer>,
    /// Swapchains created so far (1 + re-creations).
    pub swapchains_created: u32,
}

/// One layout transition of a colour image: the work before it (stage, access), the work after
/// it, the old layout and the new.
type Transition = (
    (vk::PipelineStageFlags2, vk::AccessFlags2),
    (vk::PipelineStageFlags2, vk::AccessFlags2),
    vk::ImageLayout,
    vk::ImageLayout,
);

/// The acquired swapchain image, for the frame's writes: after the acquire semaphore's wait
/// ([`ACQUIRED`]), its old contents not kept.
const TAKE_ACQUIRED: Transition = (
    ACQUIRED,
    COPY_WRITE,
    vk::ImageLayout::UNDEFINED,
    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
);
/// An image about to be written whole by a copy, its old contents not kept.
const FOR_A_COPY: Transition = (
    (vk::PipelineStageFlags2::NONE, vk::AccessFlags2::NONE),
    COPY_WRITE,
    vk::ImageLayout::UNDEFINED,
    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
);
/// A written image read by a copy or a blit.
const WRITTEN_TO_READ: Transition = (
    COPY_WRITE,
    COPY_READ,
    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
);
/// A written swapchain image handed to the presentation engine.
const WRITTEN_TO_PRESENT: Transition = (
    COPY_WRITE,
    PRESENT_STAGE,
    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
    vk::ImageLayout::PRESENT_SRC_KHR,
);
/// A swapchain image read back (the screenshot) handed to the presentation engine.
const READ_TO_PRESENT: Transition = (
    COPY_READ,
    PRESENT_STAGE,
    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
    vk::ImageLayout::PRESENT_SRC_KHR,
);

fn barrier(dev: &ash::Device, cmd: vk::CommandBuffer, image: vk::Image, t: Transition) {
    let (src, dst, old, new) = t;
    util::image_barrier_raw(dev, cmd, image, COLOUR_RANGE, src, dst, old, new);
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
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(gpu.queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: device is live.
        let pool = unsafe { dev.create_command_pool(&pool_info, None) }
            .call("vkCreateCommandPool")
            .map_err(destroy_surface)?;
        // From here on the presenter owns the surface and the pool: its drop releases them and
        // every slot made so far, on the failure paths too.
        let mut p = Presenter {
            ctx: ctx.clone(),
            queue: gpu.queue,
            surface_fn,
            swapchain_fn,
            surface,
            chain: None,
            present_mode,
            pool,
            slots: Vec::with_capacity(FRAMES_IN_FLIGHT),
            next: 0,
            source: None,
            readback: None,
            swapchains_created: 0,
        };
        for _ in 0..FRAMES_IN_FLIGHT {
            let slot = p.new_slot(gpu)?;
            p.slots.push(slot);
        }
        Ok(p)
    }

    /// One frame slot's command buffer, fence (signalled), acquire semaphore and timestamps; on
    /// failure what was made is released.
    fn new_slot(&self, gpu: &Gpu) -> GpuResult<FrameSlot> {
        let dev = &self.ctx.device;
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: pool of this device (freed with the pool).
        let cmd =
            unsafe { dev.allocate_command_buffers(&alloc) }.call("vkAllocateCommandBuffers")?[0];
        // SAFETY: device is live. Signalled: the slot's first wait returns at once.
        let fence = unsafe {
            dev.create_fence(
                &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                None,
            )
        }
        .call("vkCreateFence")?;
        // SAFETY: device is live.
        let acquire =
            match unsafe { dev.create_semaphore(&vk::SemaphoreCreateInfo::default(), None) }
                .call("vkCreateSemaphore")
            {
                Ok(s) => s,
                Err(e) => {
                    // SAFETY: never submitted.
                    unsafe { dev.destroy_fence(fence, None) };
                    return Err(e);
                }
            };
        let slot = FrameSlot {
            cmd,
            fence,
            acquire,
            timestamps: None,
            timed: false,
        };
        match TimestampPool::new(gpu, 16) {
            Ok(timestamps) => Ok(FrameSlot { timestamps, ..slot }),
            Err(e) => {
                self.destroy_slot(slot);
                Err(e)
            }
        }
    }

    /// Releases a slot's fence and semaphore (its command buffer goes with the pool).
    fn destroy_slot(&self, slot: FrameSlot) {
        // SAFETY: the slot's submissions completed (callers waited for its fence or never
        // submitted); the objects are this device's.
        unsafe {
            self.ctx.device.destroy_semaphore(slot.acquire, None);
            self.ctx.device.destroy_fence(slot.fence, None);
        }
    }

    /// The swapchain's size, when there is one.
    pub fn extent(&self) -> Option<vk::Extent2D> {
        self.chain.as_ref().map(|c| c.extent)
    }

    pub fn format(&self) -> Option<vk::Format> {
        self.chain.as_ref().map(|c| c.format.format)
    }

    /// Whether the swapchain's images can be read back (a screenshot of what was presented).
    pub fn can_read(&self) -> bool {
        self.chain.as_ref().is_some_and(|c| c.can_read)
    }

    /// Waits for every frame in flight (so nothing of theirs is in use: the renderer that drew
    /// them may go) and the queue's presents.
    pub fn wait_idle(&self) -> GpuResult<()> {
        let fences: Vec<vk::Fence> = self.slots.iter().map(|s| s.fence).collect();
        // SAFETY: fences and queue of this device.
        unsafe {
            if !fences.is_empty() {
                self.ctx
                    .device
                    .wait_for_fences(&fences, true, u64::MAX)
                    .call("vkWaitForFences")?;
            }
            self.ctx
                .device
                .queue_wait_idle(self.queue)
                .call("vkQueueWaitIdle")
        }
    }

    /// Waits for every frame in flight and returns the pass times not reported yet, in
    /// submission order (the end of a session).
    pub fn finish(&mut self) -> GpuResult<Vec<Vec<PassTiming>>> {
        self.wait_idle()?;
        let n = self.slots.len();
        let mut out = Vec::new();
        for i in 0..n {
            if let Some(t) = self.take_timings((self.next + i) % n)? {
                out.push(t);
            }
        }
        Ok(out)
    }

    /// Slot `k`'s pass times, once, when its last submission (complete: callers waited for its
    /// fence) wrote some.
    fn take_timings(&mut self, k: usize) -> GpuResult<Option<Vec<PassTiming>>> {
        let slot = &mut self.slots[k];
        if !std::mem::take(&mut slot.timed) {
            return Ok(None);
        }
        slot.timestamps
            .as_ref()
            .map(TimestampPool::read)
            .transpose()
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
        let mut chain = Chain {
            raw,
            done: Vec::with_capacity(images.len()),
            images,
            extent,
            format,
            can_read,
        };
        for (i, img) in chain.images.iter().enumerate() {
            ctx.set_name(*img, &format!("swapchain image {i}"));
            // SAFETY: device is live.
            match unsafe {
                ctx.device
                    .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
            } {
                Ok(s) => chain.done.push(s),
                Err(e) => {
                    self.destroy_chain(chain);
                    return Err(GpuError::Vk {
                        call: "vkCreateSemaphore",
                        result: e,
                    });
                }
            }
        }
        Ok(chain)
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

    /// Sizes the RGBA8 source image for a `w`×`h` renderer (after the frames in flight that use
    /// the old one).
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
            if self.source.is_some() {
                self.wait_idle()?;
            }
            self.source = None;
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
        }
        Ok(())
    }

    /// Renders and shows one frame: waits for the slot's previous frame, acquires a swapchain
    /// image, records `record` (the renderer's passes, given the frame's command buffer and
    /// timestamp pool; it returns the pixels to show, or `None` for black) and the copy onto the
    /// image, submits and presents. With `read_back`, also returns the presented image (swapchain
    /// size, once the frame completed) when the swapchain can be read.
    pub fn present_frame(
        &mut self,
        read_back: bool,
        record: impl FnOnce(
            vk::CommandBuffer,
            Option<&mut TimestampPool>,
        ) -> GpuResult<Option<FrameSource>>,
    ) -> GpuResult<PresentedFrame> {
        let mut out = PresentedFrame {
            status: Presented::Skipped,
            submitted: false,
            shot: None,
            finished: None,
        };
        let Some(chain) = self.chain.as_ref() else {
            return Ok(out);
        };
        let (extent, format, can_read) = (chain.extent, chain.format.format, chain.can_read);
        let swapchain = chain.raw;
        let dev = self.ctx.device.clone();
        let k = self.next;
        let (cmd, fence, acquire) = (
            self.slots[k].cmd,
            self.slots[k].fence,
            self.slots[k].acquire,
        );
        // SAFETY: the fence belongs to this device; after it the slot's command buffer and
        // acquire semaphore are free again.
        unsafe { dev.wait_for_fences(&[fence], true, u64::MAX) }.call("vkWaitForFences")?;
        out.finished = self.take_timings(k)?;
        let read_back = read_back && can_read;
        if read_back {
            self.ensure_readback(extent)?;
        }
        // SAFETY: swapchain and semaphore live; the semaphore is unsignalled (see module doc).
        let acquired = unsafe {
            self.swapchain_fn
                .acquire_next_image(swapchain, u64::MAX, acquire, vk::Fence::null())
        };
        let (index, suboptimal) = match acquired {
            Ok(r) => r,
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                out.status = Presented::Recreate;
                return Ok(out);
            }
            Err(e) => {
                return Err(GpuError::Vk {
                    call: "vkAcquireNextImageKHR",
                    result: e,
                })
            }
        };
        let chain = self.chain.as_ref().expect("checked above");
        let (image, done) = (chain.images[index as usize], chain.done[index as usize]);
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
        // After everything submitted before (the previous frames in flight, uploads): the frames
        // share the renderer's resources and the source image.
        util::memory_barrier(
            &dev,
            cmd,
            (
                vk::PipelineStageFlags2::ALL_COMMANDS,
                vk::AccessFlags2::MEMORY_WRITE,
            ),
            (
                vk::PipelineStageFlags2::ALL_COMMANDS,
                vk::AccessFlags2::MEMORY_READ | vk::AccessFlags2::MEMORY_WRITE,
            ),
        );
        let source = record(cmd, self.slots[k].timestamps.as_mut())?;
        match source {
            Some(src) => {
                self.ensure_source(src.width, src.height, is_srgb(format))?;
                self.record_upload(cmd, image, extent, src);
            }
            None => record_black(&dev, cmd, image),
        }
        match read_back.then_some(self.readback.as_ref()).flatten() {
            Some(rb) => record_screenshot(&dev, cmd, image, extent, rb),
            None => barrier(&dev, cmd, image, WRITTEN_TO_PRESENT),
        }
        // SAFETY: recording → executable.
        unsafe { dev.end_command_buffer(cmd) }.call("vkEndCommandBuffer")?;
        out.status = self.submit_and_present(k, swapchain, index, done, suboptimal)?;
        // Only a submitted frame's timestamps are ever read (a query never written would not
        // become available).
        self.slots[k].timed = self.slots[k].timestamps.is_some();
        out.submitted = true;
        self.next = (k + 1) % self.slots.len();
        if read_back {
            out.shot = Some(self.read_screenshot(fence, extent, format)?);
        }
        Ok(out)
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

    /// Records the copy of the frame's `w`×`h` pixels into the source image, the clear of the
    /// swapchain image's bars and the blit onto it (fitted), which leaves it in
    /// `TRANSFER_DST_OPTIMAL`.
    fn record_upload(
        &self,
        cmd: vk::CommandBuffer,
        image: vk::Image,
        extent: vk::Extent2D,
        src: FrameSource,
    ) {
        let dev = &self.ctx.device;
        let (w, h) = (src.width, src.height);
        let source = self.source.as_ref().expect("ensure_source made it");
        barrier(dev, cmd, source.raw, FOR_A_COPY);
        barrier(dev, cmd, image, TAKE_ACQUIRED);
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
                src.buffer,
                source.raw,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &region,
            );
            let covers = dst0.x == 0
                && dst0.y == 0
                && dst1.x == extent.width as i32
                && dst1.y == extent.height as i32;
            if !covers {
                clear_black(dev, cmd, image);
            }
        }
        barrier(dev, cmd, source.raw, WRITTEN_TO_READ);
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

    /// Submits slot `k`'s command buffer (waiting on its acquire at the blit, signalling `done`
    /// and its fence) and presents image `index`.
    fn submit_and_present(
        &self,
        k: usize,
        swapchain: vk::SwapchainKHR,
        index: u32,
        done: vk::Semaphore,
        suboptimal: bool,
    ) -> GpuResult<Presented> {
        let dev = &self.ctx.device;
        let FrameSlot {
            cmd,
            fence,
            acquire,
            ..
        } = self.slots[k];
        let waits = [vk::SemaphoreSubmitInfo::default()
            .semaphore(acquire)
            .stage_mask(ACQUIRED.0)];
        let signals = [vk::SemaphoreSubmitInfo::default()
            .semaphore(done)
            .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
        let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
        let submit = [vk::SubmitInfo2::default()
            .wait_semaphore_infos(&waits)
            .command_buffer_infos(&cmds)
            .signal_semaphore_infos(&signals)];
        // SAFETY: fence signalled (waited on by `present_frame`) → reset; the command buffer
        // is executable.
        unsafe {
            dev.reset_fences(&[fence]).call("vkResetFences")?;
            dev.queue_submit2(self.queue, &submit, fence)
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

    /// The presented image, once the frame's submission (`fence`) is done, as RGBA8.
    fn read_screenshot(
        &self,
        fence: vk::Fence,
        extent: vk::Extent2D,
        format: vk::Format,
    ) -> GpuResult<Screenshot> {
        let dev = &self.ctx.device;
        // SAFETY: fence of this device; the read-back is complete after it.
        unsafe { dev.wait_for_fences(&[fence], true, u64::MAX) }.call("vkWaitForFences")?;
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
/// Where a frame waits for its swapchain image (the acquire semaphore's stage): the blit and the
/// clear that follow the image's transition, nothing of the renderer's.
const ACQUIRED: (vk::PipelineStageFlags2, vk::AccessFlags2) =
    (vk::PipelineStageFlags2::BLIT, vk::AccessFlags2::NONE);
/// What the presentation engine waits for (the render-finished semaphore's stage).
const PRESENT_STAGE: (vk::PipelineStageFlags2, vk::AccessFlags2) = (
    vk::PipelineStageFlags2::ALL_COMMANDS,
    vk::AccessFlags2::NONE,
);

/// Records the clear of the whole swapchain image to black (a frame with nothing to show: no light
/// in the scene), which leaves it in `TRANSFER_DST_OPTIMAL`.
fn record_black(dev: &ash::Device, cmd: vk::CommandBuffer, image: vk::Image) {
    barrier(dev, cmd, image, TAKE_ACQUIRED);
    clear_black(dev, cmd, image);
}

/// Clears the whole of `image` (in `TRANSFER_DST_OPTIMAL`) to opaque black.
fn clear_black(dev: &ash::Device, cmd: vk::CommandBuffer, image: vk::Image) {
    // SAFETY: recording, outside a render pass; the caller transitioned the image.
    unsafe {
        dev.cmd_clear_color_image(
            cmd,
            image,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &vk::ClearColorValue {
                float32: [0.0, 0.0, 0.0, 1.0],
            },
            &[COLOUR_RANGE],
        )
    };
}

/// One colour level and layer: the swapchain images and the source image are plain 2D.
const COLOUR_RANGE: vk::ImageSubresourceRange = vk::ImageSubresourceRange {
    aspect_mask: vk::ImageAspectFlags::COLOR,
    base_mip_level: 0,
    level_count: 1,
    base_array_layer: 0,
    layer_count: 1,
};

/// Records the copy of the blitted swapchain image (in `TRANSFER_DST_OPTIMAL`) into `rb`, made
/// visible to the host, and its transition to `PRESENT_SRC_KHR`.
fn record_screenshot(
    dev: &ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    extent: vk::Extent2D,
    rb: &Buffer,
) {
    barrier(dev, cmd, image, WRITTEN_TO_READ);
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
    util::copies_to_host_barrier(dev, cmd);
    barrier(dev, cmd, image, READ_TO_PRESENT);
}

impl Drop for Presenter {
    fn drop(&mut self) {
        let _ = self.wait_idle();
        if let Some(c) = self.chain.take() {
            self.destroy_chain(c);
        }
        self.source = None;
        self.readback = None;
        for slot in std::mem::take(&mut self.slots) {
            self.destroy_slot(slot);
        }
        // SAFETY: the queue is idle; these objects are ours and no longer used.
        unsafe {
            let dev = &self.ctx.device;
            dev.destroy_command_pool(self.pool, None);
            self.surface_fn.destroy_surface(self.surface, None);
        }
    }
}
