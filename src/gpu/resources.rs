//! RAII buffers, images and samplers: handle + description + named allocation. The same name goes
//! to gpu-allocator and to `vkSetDebugUtilsObjectNameEXT`.

use super::{Context, GpuError, GpuResult, VkCall};
use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

pub struct Buffer {
    ctx: Arc<Context>,
    pub raw: vk::Buffer,
    pub size: u64,
    pub name: String,
    allocation: Option<Allocation>,
}

impl Buffer {
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> GpuResult<Buffer> {
        let size = size.max(4);
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid create info on a live device.
        let raw = unsafe { ctx.device.create_buffer(&info, None) }.call("vkCreateBuffer")?;
        // SAFETY: `raw` is a live buffer of this device.
        let requirements = unsafe { ctx.device.get_buffer_memory_requirements(raw) };
        let allocation = ctx.with_allocator(|a| {
            a.allocate(&AllocationCreateDesc {
                name,
                requirements,
                location,
                linear: true,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
        });
        let allocation = match allocation {
            Ok(a) => a,
            Err(source) => {
                // SAFETY: never bound or used.
                unsafe { ctx.device.destroy_buffer(raw, None) };
                return Err(GpuError::Alloc {
                    what: format!("buffer `{name}` ({size} bytes)"),
                    source,
                });
            }
        };
        // Owned from here: a failure below drops it, which destroys the buffer and frees the memory.
        let buffer = Buffer {
            ctx: ctx.clone(),
            raw,
            size,
            name: name.to_string(),
            allocation: Some(allocation),
        };
        if let Some(a) = &buffer.allocation {
            // SAFETY: the allocation's memory is live (freed only by `buffer`'s Drop) and
            // satisfies the buffer's requirements; bound once.
            unsafe { ctx.device.bind_buffer_memory(raw, a.memory(), a.offset()) }
                .call("vkBindBufferMemory")?;
        }
        ctx.set_name(raw, name);
        Ok(buffer)
    }

    /// A host-visible buffer filled with `data`.
    pub fn with_data<T: bytemuck::Pod>(
        ctx: &Arc<Context>,
        name: &str,
        data: &[T],
        usage: vk::BufferUsageFlags,
    ) -> GpuResult<Buffer> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let mut b = Self::new(
            ctx,
            name,
            bytes.len() as u64,
            usage,
            MemoryLocation::CpuToGpu,
        )?;
        b.write(0, bytes)?;
        Ok(b)
    }

    /// Writes into a host-visible buffer.
    pub fn write(&mut self, offset: usize, bytes: &[u8]) -> GpuResult<()> {
        let name = self.name.clone();
        let slice = self
            .allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .ok_or_else(|| GpuError::Limit(format!("buffer `{name}` is not host visible")))?;
        let end = offset + bytes.len();
        if end > slice.len() {
            return Err(GpuError::Limit(format!(
                "write of {} bytes at {offset} past the end of buffer `{name}` ({} bytes)",
                bytes.len(),
                slice.len()
            )));
        }
        slice[offset..end].copy_from_slice(bytes);
        Ok(())
    }

    /// Reads a host-visible buffer.
    pub fn read(&self) -> GpuResult<&[u8]> {
        self.allocation
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..self.size as usize])
            .ok_or_else(|| GpuError::Limit(format!("buffer `{}` is not host visible", self.name)))
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: owners wait for the GPU (fence) before dropping resources it may still use.
        unsafe { self.ctx.device.destroy_buffer(self.raw, None) };
        if let Some(a) = self.allocation.take() {
            let _ = self.ctx.with_allocator(|al| al.free(a));
        }
    }
}

/// A formatted view of a buffer (created with `UNIFORM_TEXEL_BUFFER` usage) that shaders read
/// with `texelFetch`: read-only data through the texture path instead of storage-buffer loads.
pub struct TexelView {
    ctx: Arc<Context>,
    pub raw: vk::BufferView,
}

impl TexelView {
    /// The whole of `buffer` as texels of `format`.
    pub fn new(ctx: &Arc<Context>, buffer: &Buffer, format: vk::Format) -> GpuResult<TexelView> {
        let info = vk::BufferViewCreateInfo::default()
            .buffer(buffer.raw)
            .format(format)
            .offset(0)
            .range(vk::WHOLE_SIZE);
        // SAFETY: the buffer is alive and was created with UNIFORM_TEXEL_BUFFER usage (the
        // validation layer checks it); the view is destroyed before the buffer by its owner.
        let raw =
            unsafe { ctx.device.create_buffer_view(&info, None) }.call("vkCreateBufferView")?;
        Ok(TexelView {
            ctx: ctx.clone(),
            raw,
        })
    }
}

impl Drop for TexelView {
    fn drop(&mut self) {
        // SAFETY: owners wait for the GPU (fence) before dropping resources it may still use.
        unsafe { self.ctx.device.destroy_buffer_view(self.raw, None) };
    }
}

/// What an image is: enough to re-create it, or describe it in messages.
#[derive(Debug, Clone, Copy)]
pub struct ImageDesc {
    pub extent: vk::Extent3D,
    pub format: vk::Format,
    pub usage: vk::ImageUsageFlags,
    pub image_type: vk::ImageType,
    pub view_type: vk::ImageViewType,
    pub layers: u32,
    pub aspect: vk::ImageAspectFlags,
    /// Samples per texel: `TYPE_1` except for multisampled attachments.
    pub samples: vk::SampleCountFlags,
}

impl ImageDesc {
    pub fn d2(width: u32, height: u32, format: vk::Format, usage: vk::ImageUsageFlags) -> Self {
        // The depth-only formats sylva uses (stencil formats would need their own aspect).
        let aspect = if matches!(format, vk::Format::D32_SFLOAT | vk::Format::D16_UNORM) {
            vk::ImageAspectFlags::DEPTH
        } else {
            vk::ImageAspectFlags::COLOR
        };
        Self {
            extent: vk::Extent3D {
                width,
                height,
                depth: 1,
            },
            format,
            usage,
            image_type: vk::ImageType::TYPE_2D,
            view_type: vk::ImageViewType::TYPE_2D,
            layers: 1,
            aspect,
            samples: vk::SampleCountFlags::TYPE_1,
        }
    }

    /// The same image with `samples` samples per texel (a multisampled attachment).
    pub fn multisampled(self, samples: vk::SampleCountFlags) -> Self {
        Self { samples, ..self }
    }
}

pub struct Image {
    ctx: Arc<Context>,
    pub raw: vk::Image,
    /// View of the whole image (all layers).
    pub view: vk::ImageView,
    /// One 2D view per layer (for array images rendered layer by layer); empty otherwise.
    pub layer_views: Vec<vk::ImageView>,
    pub desc: ImageDesc,
    pub name: String,
    allocation: Option<Allocation>,
}

impl Image {
    pub fn new(ctx: &Arc<Context>, name: &str, desc: ImageDesc) -> GpuResult<Image> {
        let limits = &ctx.properties.limits;
        let max = match desc.image_type {
            vk::ImageType::TYPE_3D => limits.max_image_dimension3_d,
            _ => limits.max_image_dimension2_d,
        };
        let e = desc.extent;
        if e.width == 0 || e.height == 0 || e.width.max(e.height).max(e.depth) > max {
            return Err(GpuError::Limit(format!(
                "image `{name}` of {}×{}×{} exceeds the device limit of {max} per side",
                e.width, e.height, e.depth
            )));
        }
        let info = vk::ImageCreateInfo::default()
            .image_type(desc.image_type)
            .format(desc.format)
            .extent(desc.extent)
            .mip_levels(1)
            .array_layers(desc.layers)
            .samples(desc.samples)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(desc.usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: valid create info (extent checked against the device limits above).
        let raw = unsafe { ctx.device.create_image(&info, None) }.call("vkCreateImage")?;
        // SAFETY: `raw` is a live image of this device.
        let requirements = unsafe { ctx.device.get_image_memory_requirements(raw) };
        let allocation = ctx.with_allocator(|a| {
            a.allocate(&AllocationCreateDesc {
                name,
                requirements,
                location: MemoryLocation::GpuOnly,
                linear: false,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
        });
        let allocation = match allocation {
            Ok(a) => a,
            Err(source) => {
                // SAFETY: never bound or used.
                unsafe { ctx.device.destroy_image(raw, None) };
                return Err(GpuError::Alloc {
                    what: format!("image `{name}` ({}×{}×{})", e.width, e.height, e.depth),
                    source,
                });
            }
        };
        // Owned from here: a failure below (binding, a view) drops it, which destroys the views
        // made so far and the image and frees the memory (destroying a null view is a no-op).
        let mut image = Image {
            ctx: ctx.clone(),
            raw,
            view: vk::ImageView::null(),
            layer_views: Vec::new(),
            desc,
            name: name.to_string(),
            allocation: Some(allocation),
        };
        if let Some(a) = &image.allocation {
            // SAFETY: the allocation's memory is live (freed only by `image`'s Drop) and
            // satisfies the image's requirements; bound once.
            unsafe { ctx.device.bind_image_memory(raw, a.memory(), a.offset()) }
                .call("vkBindImageMemory")?;
        }
        ctx.set_name(raw, name);
        image.view = image.make_view(desc.view_type, 0, desc.layers)?;
        if desc.layers > 1 {
            for l in 0..desc.layers {
                let v = image.make_view(vk::ImageViewType::TYPE_2D, l, 1)?;
                image.layer_views.push(v);
            }
        }
        Ok(image)
    }

    fn make_view(&self, ty: vk::ImageViewType, layer: u32, count: u32) -> GpuResult<vk::ImageView> {
        let info = vk::ImageViewCreateInfo::default()
            .image(self.raw)
            .view_type(ty)
            .format(self.desc.format)
            .subresource_range(vk::ImageSubresourceRange {
                aspect_mask: self.desc.aspect,
                base_mip_level: 0,
                level_count: 1,
                base_array_layer: layer,
                layer_count: count,
            });
        // SAFETY: the image is live and the range lies inside it.
        unsafe { self.ctx.device.create_image_view(&info, None) }.call("vkCreateImageView")
    }

    pub fn full_range(&self) -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange {
            aspect_mask: self.desc.aspect,
            base_mip_level: 0,
            level_count: 1,
            base_array_layer: 0,
            layer_count: self.desc.layers,
        }
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        // SAFETY: owners wait for the GPU before dropping; views go before their image.
        unsafe {
            for v in self.layer_views.drain(..) {
                self.ctx.device.destroy_image_view(v, None);
            }
            self.ctx.device.destroy_image_view(self.view, None);
            self.ctx.device.destroy_image(self.raw, None);
        }
        if let Some(a) = self.allocation.take() {
            let _ = self.ctx.with_allocator(|al| al.free(a));
        }
    }
}

pub struct Sampler {
    ctx: Arc<Context>,
    pub raw: vk::Sampler,
}

impl Sampler {
    pub fn new(ctx: &Arc<Context>, name: &str, info: &vk::SamplerCreateInfo) -> GpuResult<Sampler> {
        // SAFETY: valid create info on a live device.
        let raw = unsafe { ctx.device.create_sampler(info, None) }.call("vkCreateSampler")?;
        ctx.set_name(raw, name);
        Ok(Sampler {
            ctx: ctx.clone(),
            raw,
        })
    }

    /// A sampler with `filter` for magnification and minification that clamps every axis to
    /// the edge.
    pub fn clamped(ctx: &Arc<Context>, name: &str, filter: vk::Filter) -> GpuResult<Sampler> {
        let clamp = vk::SamplerAddressMode::CLAMP_TO_EDGE;
        Self::new(
            ctx,
            name,
            &vk::SamplerCreateInfo::default()
                .mag_filter(filter)
                .min_filter(filter)
                .address_mode_u(clamp)
                .address_mode_v(clamp)
                .address_mode_w(clamp),
        )
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        // SAFETY: owners wait for the GPU before dropping.
        unsafe { self.ctx.device.destroy_sampler(self.raw, None) };
    }
}
