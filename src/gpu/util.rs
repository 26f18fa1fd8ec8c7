//! Small helpers every pass uses: barriers, pipeline objects that destroy themselves, descriptor
//! writes, staging uploads.

use super::{shaders, Buffer, Context, Gpu, GpuResult, Image, VkCall};
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// One synchronization2 image barrier (layout transition + execution/memory dependency).
#[allow(clippy::too_many_arguments)]
pub fn image_barrier(
    dev: &ash::Device,
    cmd: vk::CommandBuffer,
    image: &Image,
    src: (vk::PipelineStageFlags2, vk::AccessFlags2),
    dst: (vk::PipelineStageFlags2, vk::AccessFlags2),
    old: vk::ImageLayout,
    new: vk::ImageLayout,
) {
    image_barrier_raw(dev, cmd, image.raw, image.full_range(), src, dst, old, new);
}

/// [`image_barrier`] for an image this layer does not own (a swapchain image), on `range`.
#[allow(clippy::too_many_arguments)]
pub fn image_barrier_raw(
    dev: &ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    range: vk::ImageSubresourceRange,
    src: (vk::PipelineStageFlags2, vk::AccessFlags2),
    dst: (vk::PipelineStageFlags2, vk::AccessFlags2),
    old: vk::ImageLayout,
    new: vk::ImageLayout,
) {
    let b = [vk::ImageMemoryBarrier2::default()
        .src_stage_mask(src.0)
        .src_access_mask(src.1)
        .dst_stage_mask(dst.0)
        .dst_access_mask(dst.1)
        .old_layout(old)
        .new_layout(new)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(range)];
    let dep = vk::DependencyInfo::default().image_memory_barriers(&b);
    // SAFETY: recording command buffer; the caller's image is live and the range inside it.
    unsafe { dev.cmd_pipeline_barrier2(cmd, &dep) };
}

/// A global memory barrier between two stages.
pub fn memory_barrier(
    dev: &ash::Device,
    cmd: vk::CommandBuffer,
    src: (vk::PipelineStageFlags2, vk::AccessFlags2),
    dst: (vk::PipelineStageFlags2, vk::AccessFlags2),
) {
    let b = [vk::MemoryBarrier2::default()
        .src_stage_mask(src.0)
        .src_access_mask(src.1)
        .dst_stage_mask(dst.0)
        .dst_access_mask(dst.1)];
    let dep = vk::DependencyInfo::default().memory_barriers(&b);
    // SAFETY: recording command buffer.
    unsafe { dev.cmd_pipeline_barrier2(cmd, &dep) };
}

/// Makes the copies recorded before it (into host-visible buffers) visible to the host once the
/// submission's fence has signalled: a read-back's last command.
pub fn copies_to_host_barrier(dev: &ash::Device, cmd: vk::CommandBuffer) {
    memory_barrier(
        dev,
        cmd,
        (
            vk::PipelineStageFlags2::COPY,
            vk::AccessFlags2::TRANSFER_WRITE,
        ),
        (vk::PipelineStageFlags2::HOST, vk::AccessFlags2::HOST_READ),
    );
}

/// A shader module that lives only until its pipeline is made.
pub struct ShaderModule {
    ctx: Arc<Context>,
    pub raw: vk::ShaderModule,
}

impl ShaderModule {
    pub fn new(ctx: &Arc<Context>, variant: &str) -> GpuResult<ShaderModule> {
        let code = shaders::spirv(variant)?;
        let info = vk::ShaderModuleCreateInfo::default().code(&code);
        // SAFETY: SPIR-V produced by glslang at build time.
        let raw =
            unsafe { ctx.device.create_shader_module(&info, None) }.call("vkCreateShaderModule")?;
        ctx.set_name(raw, variant);
        Ok(ShaderModule {
            ctx: ctx.clone(),
            raw,
        })
    }
}

impl Drop for ShaderModule {
    fn drop(&mut self) {
        // SAFETY: modules may be destroyed once pipelines using them are created.
        unsafe { self.ctx.device.destroy_shader_module(self.raw, None) };
    }
}

/// A pipeline with its layouts and one descriptor set, destroyed together: the pipeline by its
/// `Drop`, then (field drop) its [`Layout`].
pub struct Pipeline {
    pub pipeline: vk::Pipeline,
    pub layout: Layout,
    pub bind_point: vk::PipelineBindPoint,
}

/// The layout half of a [`Pipeline`]: set layout, pipeline layout, pool and set, destroyed when
/// it drops, so that a pipeline that fails to build (a missing shader, a failed create call)
/// leaks nothing.
pub struct Layout {
    ctx: Arc<Context>,
    pub set_layout: vk::DescriptorSetLayout,
    pub layout: vk::PipelineLayout,
    pub pool: vk::DescriptorPool,
    pub set: vk::DescriptorSet,
}

impl Drop for Layout {
    fn drop(&mut self) {
        // SAFETY: owners wait for the GPU before dropping, and a pipeline drops its layout after
        // destroying itself; destroying a null handle is a no-op; the set goes with its pool;
        // children before parents.
        unsafe {
            let d = &self.ctx.device;
            d.destroy_descriptor_pool(self.pool, None);
            d.destroy_pipeline_layout(self.layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// Creates a descriptor set layout from `(binding, type, stages)`, its pool, one set, and a
/// pipeline layout with `push_bytes` of push constants for `push_stages`.
pub fn make_layout(
    ctx: &Arc<Context>,
    bindings: &[(u32, vk::DescriptorType, vk::ShaderStageFlags)],
    push_bytes: u32,
    push_stages: vk::ShaderStageFlags,
) -> GpuResult<Layout> {
    let dev = &ctx.device;
    // Filled in as the parts are made: an error drops it with what exists so far.
    let mut out = Layout {
        ctx: ctx.clone(),
        set_layout: vk::DescriptorSetLayout::null(),
        layout: vk::PipelineLayout::null(),
        pool: vk::DescriptorPool::null(),
        set: vk::DescriptorSet::null(),
    };
    let b: Vec<_> = bindings
        .iter()
        .map(|&(binding, ty, stages)| {
            vk::DescriptorSetLayoutBinding::default()
                .binding(binding)
                .descriptor_type(ty)
                .descriptor_count(1)
                .stage_flags(stages)
        })
        .collect();
    let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&b);
    // SAFETY: valid create info.
    out.set_layout = unsafe { dev.create_descriptor_set_layout(&info, None) }
        .call("vkCreateDescriptorSetLayout")?;
    let ranges = [vk::PushConstantRange {
        stage_flags: push_stages,
        offset: 0,
        size: push_bytes,
    }];
    let set_layouts = [out.set_layout];
    let mut pinfo = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
    if push_bytes > 0 {
        pinfo = pinfo.push_constant_ranges(&ranges);
    }
    // SAFETY: valid create info.
    out.layout =
        unsafe { dev.create_pipeline_layout(&pinfo, None) }.call("vkCreatePipelineLayout")?;
    let mut sizes: Vec<vk::DescriptorPoolSize> = Vec::new();
    for &(_, ty, _) in bindings {
        match sizes.iter_mut().find(|s| s.ty == ty) {
            Some(s) => s.descriptor_count += 1,
            None => sizes.push(vk::DescriptorPoolSize {
                ty,
                descriptor_count: 1,
            }),
        }
    }
    if !sizes.is_empty() {
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&sizes);
        // SAFETY: valid create info.
        out.pool = unsafe { dev.create_descriptor_pool(&pool_info, None) }
            .call("vkCreateDescriptorPool")?;
        let alloc = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(out.pool)
            .set_layouts(&set_layouts);
        // SAFETY: the pool was sized for exactly this set.
        out.set =
            unsafe { dev.allocate_descriptor_sets(&alloc) }.call("vkAllocateDescriptorSets")?[0];
    }
    Ok(out)
}

impl Pipeline {
    /// The pipeline owns `layout` from now on.
    pub fn from_parts(
        layout: Layout,
        pipeline: vk::Pipeline,
        bind_point: vk::PipelineBindPoint,
    ) -> Pipeline {
        Pipeline {
            pipeline,
            layout,
            bind_point,
        }
    }

    /// A compute pipeline from one shader variant.
    pub fn compute(ctx: &Arc<Context>, variant: &str, layout: Layout) -> GpuResult<Pipeline> {
        let pipeline = compile_compute(ctx, variant, layout.layout)?;
        Ok(Self::from_parts(
            layout,
            pipeline,
            vk::PipelineBindPoint::COMPUTE,
        ))
    }

    /// Binds the pipeline and its descriptor set.
    pub fn bind(&self, cmd: vk::CommandBuffer) {
        // SAFETY: recording command buffer; the set was fully written before recording.
        unsafe {
            let (d, l) = (&self.layout.ctx.device, &self.layout);
            d.cmd_bind_pipeline(cmd, self.bind_point, self.pipeline);
            if l.set != vk::DescriptorSet::null() {
                d.cmd_bind_descriptor_sets(cmd, self.bind_point, l.layout, 0, &[l.set], &[]);
            }
        }
    }

    pub fn push<T: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        stages: vk::ShaderStageFlags,
        data: &T,
    ) {
        // SAFETY: the layout declares a push range of at least size_of::<T>() for `stages`.
        unsafe {
            self.layout.ctx.device.cmd_push_constants(
                cmd,
                self.layout.layout,
                stages,
                0,
                bytemuck::bytes_of(data),
            )
        };
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        // SAFETY: owners wait for the GPU before dropping; the layout (a field) goes after.
        unsafe { self.layout.ctx.device.destroy_pipeline(self.pipeline, None) };
    }
}

/// Compiles one compute shader variant against `layout`; the caller owns the pipeline.
fn compile_compute(
    ctx: &Arc<Context>,
    variant: &str,
    layout: vk::PipelineLayout,
) -> GpuResult<vk::Pipeline> {
    let module = ShaderModule::new(ctx, variant)?;
    let stage = vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::COMPUTE)
        .module(module.raw)
        .name(c"main");
    let info = [vk::ComputePipelineCreateInfo::default()
        .stage(stage)
        .layout(layout)];
    // SAFETY: valid create info; the module lives until after the call.
    let pipeline = unsafe {
        ctx.device
            .create_compute_pipelines(vk::PipelineCache::null(), &info, None)
    }
    .map_err(|(_, e)| super::GpuError::Vk {
        call: "vkCreateComputePipelines",
        result: e,
    })?[0];
    ctx.set_name(pipeline, variant);
    Ok(pipeline)
}

/// A compute pipeline whose layout and descriptor set are made (and written) with the pass that
/// owns it, and whose shader is compiled only when a frame first needs it ([`Self::compile`]):
/// a variant that only some frames record costs nothing to the others (on a CPU device compiling
/// a large shader takes tens of milliseconds).
pub struct DeferredCompute {
    ctx: Arc<Context>,
    variant: String,
    /// Exactly one of the two: the layout until the shader is compiled, then the pipeline that
    /// holds it.
    layout: Option<Layout>,
    pipeline: Option<Pipeline>,
}

impl DeferredCompute {
    /// The layout of `writes` (one set, written now) and `P`'s push constants; nothing compiled.
    pub fn new<P>(ctx: &Arc<Context>, variant: &str, writes: &[(u32, Desc)]) -> GpuResult<Self> {
        Ok(DeferredCompute {
            ctx: ctx.clone(),
            variant: variant.to_string(),
            layout: Some(compute_layout::<P>(ctx, writes)?),
            pipeline: None,
        })
    }

    /// Compiles the shader if it is not yet (a failed compile can be tried again).
    pub fn compile(&mut self) -> GpuResult<&Pipeline> {
        if let Some(layout) = &self.layout {
            let raw = compile_compute(&self.ctx, &self.variant, layout.layout)?;
            let layout = self.layout.take().expect("checked above");
            self.pipeline = Some(Pipeline::from_parts(
                layout,
                raw,
                vk::PipelineBindPoint::COMPUTE,
            ));
        }
        Ok(self
            .pipeline
            .as_ref()
            .expect("a deferred pipeline holds its layout or its pipeline"))
    }

    /// The pipeline, once [`Self::compile`] has made it.
    pub fn compiled(&self) -> Option<&Pipeline> {
        self.pipeline.as_ref()
    }
}

/// A descriptor write that is being assembled.
#[derive(Clone, Copy)]
pub enum Desc<'a> {
    Uniform(&'a Buffer),
    Storage(&'a Buffer),
    Sampled(&'a Image, vk::Sampler, vk::ImageLayout),
    StorageImage(&'a Image),
    /// A uniform texel buffer (`samplerBuffer` / `usamplerBuffer`).
    Texels(&'a crate::gpu::TexelView),
    /// A storage texel buffer (`imageBuffer` / `uimageBuffer`).
    StorageTexels(&'a crate::gpu::TexelView),
}

impl<'a> Desc<'a> {
    /// `image` sampled through `sampler`, in `SHADER_READ_ONLY_OPTIMAL` (every texture a pass
    /// samples is in that layout when it runs).
    pub fn sampled(image: &'a Image, sampler: &'a crate::gpu::Sampler) -> Desc<'a> {
        Desc::Sampled(
            image,
            sampler.raw,
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        )
    }

    pub fn descriptor_type(&self) -> vk::DescriptorType {
        match self {
            Desc::Uniform(_) => vk::DescriptorType::UNIFORM_BUFFER,
            Desc::Storage(_) => vk::DescriptorType::STORAGE_BUFFER,
            Desc::Sampled(..) => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
            Desc::StorageImage(_) => vk::DescriptorType::STORAGE_IMAGE,
            Desc::Texels(_) => vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
            Desc::StorageTexels(_) => vk::DescriptorType::STORAGE_TEXEL_BUFFER,
        }
    }
}

/// A compute pipeline of `variant` whose set holds exactly `writes` (the layout is derived from
/// them, so the two cannot disagree) and `P` as push constants.
pub fn compute_pipeline<P>(
    ctx: &Arc<Context>,
    variant: &str,
    writes: &[(u32, Desc)],
) -> GpuResult<Pipeline> {
    Pipeline::compute(ctx, variant, compute_layout::<P>(ctx, writes)?)
}

/// The layout of a compute pipeline reading `writes` (its one set written) with `P`'s push
/// constants.
fn compute_layout<P>(ctx: &Arc<Context>, writes: &[(u32, Desc)]) -> GpuResult<Layout> {
    let cs = vk::ShaderStageFlags::COMPUTE;
    let staged: Vec<_> = writes.iter().map(|(b, d)| (*b, cs, *d)).collect();
    written_layout(ctx, &staged, std::mem::size_of::<P>() as u32, cs)
}

/// One binding of a set: its slot, the stages that read it, what it holds.
pub type Bound<'a> = (u32, vk::ShaderStageFlags, Desc<'a>);

/// A layout whose one set holds exactly `items` — (binding, the stages that read it, what it
/// holds), the descriptor types derived from what each holds, so the layout and the writes cannot
/// disagree — written now, with `push_bytes` of push constants for `push_stages`.
pub fn written_layout(
    ctx: &Arc<Context>,
    items: &[Bound],
    push_bytes: u32,
    push_stages: vk::ShaderStageFlags,
) -> GpuResult<Layout> {
    let bindings: Vec<_> = items
        .iter()
        .map(|(b, stages, d)| (*b, d.descriptor_type(), *stages))
        .collect();
    let layout = make_layout(ctx, &bindings, push_bytes, push_stages)?;
    let writes: Vec<_> = items.iter().map(|(b, _, d)| (*b, *d)).collect();
    write_set(ctx, layout.set, &writes);
    Ok(layout)
}

/// Writes `(binding, descriptor)` pairs into `set`.
pub fn write_set(ctx: &Context, set: vk::DescriptorSet, items: &[(u32, Desc)]) {
    let buffers: Vec<[vk::DescriptorBufferInfo; 1]> = items
        .iter()
        .map(|(_, d)| match d {
            Desc::Uniform(b) | Desc::Storage(b) => [vk::DescriptorBufferInfo {
                buffer: b.raw,
                offset: 0,
                range: vk::WHOLE_SIZE,
            }],
            _ => [vk::DescriptorBufferInfo::default()],
        })
        .collect();
    let images: Vec<[vk::DescriptorImageInfo; 1]> = items
        .iter()
        .map(|(_, d)| match d {
            Desc::Sampled(i, s, l) => [vk::DescriptorImageInfo {
                sampler: *s,
                image_view: i.view,
                image_layout: *l,
            }],
            Desc::StorageImage(i) => [vk::DescriptorImageInfo {
                sampler: vk::Sampler::null(),
                image_view: i.view,
                image_layout: vk::ImageLayout::GENERAL,
            }],
            _ => [vk::DescriptorImageInfo::default()],
        })
        .collect();
    let views: Vec<[vk::BufferView; 1]> = items
        .iter()
        .map(|(_, d)| match d {
            Desc::Texels(v) | Desc::StorageTexels(v) => [v.raw],
            _ => [vk::BufferView::null()],
        })
        .collect();
    let writes: Vec<_> = items
        .iter()
        .enumerate()
        .map(|(k, (binding, d))| {
            let w = vk::WriteDescriptorSet::default()
                .dst_set(set)
                .dst_binding(*binding)
                .descriptor_type(d.descriptor_type());
            match d {
                Desc::Uniform(_) | Desc::Storage(_) => w.buffer_info(&buffers[k]),
                Desc::Sampled(..) | Desc::StorageImage(_) => w.image_info(&images[k]),
                Desc::Texels(_) | Desc::StorageTexels(_) => w.texel_buffer_view(&views[k]),
            }
        })
        .collect();
    // SAFETY: the set is not in use by a pending command buffer (written before recording).
    unsafe { ctx.device.update_descriptor_sets(&writes, &[]) };
}

/// Uploads tightly packed texel bytes into every layer of `image` and leaves it in
/// SHADER_READ_ONLY_OPTIMAL for fragment and compute shaders.
pub fn upload_image(gpu: &Gpu, image: &Image, bytes: &[u8]) -> GpuResult<()> {
    let mut staging = Buffer::new(
        &gpu.ctx,
        &format!("{} (staging)", image.name),
        bytes.len() as u64,
        vk::BufferUsageFlags::TRANSFER_SRC,
        MemoryLocation::CpuToGpu,
    )?;
    staging.write(0, bytes)?;
    let dev = gpu.device();
    gpu.submit_and_wait(|cmd| {
        image_barrier(
            dev,
            cmd,
            image,
            (vk::PipelineStageFlags2::NONE, vk::AccessFlags2::NONE),
            (
                vk::PipelineStageFlags2::COPY,
                vk::AccessFlags2::TRANSFER_WRITE,
            ),
            vk::ImageLayout::UNDEFINED,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
        );
        let region = [whole_image_copy(
            vk::ImageSubresourceLayers {
                aspect_mask: image.desc.aspect,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: image.desc.layers,
            },
            image.desc.extent,
        )];
        // SAFETY: the staging buffer holds the whole image; the image is in TRANSFER_DST.
        unsafe {
            dev.cmd_copy_buffer_to_image(
                cmd,
                staging.raw,
                image.raw,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &region,
            )
        };
        image_barrier(
            dev,
            cmd,
            image,
            (
                vk::PipelineStageFlags2::COPY,
                vk::AccessFlags2::TRANSFER_WRITE,
            ),
            (
                vk::PipelineStageFlags2::FRAGMENT_SHADER | vk::PipelineStageFlags2::COMPUTE_SHADER,
                vk::AccessFlags2::SHADER_SAMPLED_READ,
            ),
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        Ok(())
    })
}

/// A device-local buffer filled through a staging copy.
pub fn device_buffer<T: bytemuck::Pod>(
    gpu: &Gpu,
    name: &str,
    data: &[T],
    usage: vk::BufferUsageFlags,
) -> GpuResult<Buffer> {
    let bytes: &[u8] = bytemuck::cast_slice(data);
    let buffer = Buffer::new(
        &gpu.ctx,
        name,
        bytes.len() as u64,
        usage | vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuOnly,
    )?;
    if bytes.is_empty() {
        return Ok(buffer);
    }
    let mut staging = Buffer::new(
        &gpu.ctx,
        &format!("{name} (staging)"),
        bytes.len() as u64,
        vk::BufferUsageFlags::TRANSFER_SRC,
        MemoryLocation::CpuToGpu,
    )?;
    staging.write(0, bytes)?;
    gpu.submit_and_wait(|cmd| {
        let region = [vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: bytes.len() as u64,
        }];
        // SAFETY: both buffers are at least `bytes.len()` long.
        unsafe {
            gpu.device()
                .cmd_copy_buffer(cmd, staging.raw, buffer.raw, &region)
        };
        Ok(())
    })?;
    Ok(buffer)
}

/// What differs between the graphics pipelines of the passes (everything else is fixed:
/// triangle lists, no culling — leaves are two-sided —, dynamic viewport/scissor).
/// (location, format, offset) of one vertex attribute.
pub type VertexAttribute = (u32, vk::Format, u32);

pub struct GraphicsDesc<'a> {
    pub vertex: &'a str,
    pub fragment: Option<&'a str>,
    /// Vertex buffer layout (binding 0, per vertex): (stride, [(location, format, offset)]).
    pub vertex_input: Option<(u32, &'a [VertexAttribute])>,
    /// Instance buffer layout (binding 1, per instance), the same way.
    pub instance_input: Option<(u32, &'a [VertexAttribute])>,
    pub color_formats: &'a [vk::Format],
    /// One write mask per colour attachment (empty mask: the pipeline leaves it untouched).
    pub color_writes: &'a [vk::ColorComponentFlags],
    pub depth_format: vk::Format,
    pub depth_write: bool,
    pub depth_compare: vk::CompareOp,
    /// (constant, slope) depth bias, for shadow maps.
    pub depth_bias: Option<(f32, f32)>,
    /// Rasterisation samples per pixel (`TYPE_1` unless the attachments are multisampled).
    pub samples: vk::SampleCountFlags,
    /// Values of the fragment shader's specialisation constants 0, 1, … (`constant_id`).
    pub fragment_constants: &'a [u32],
}

/// The sample-count flag of `samples` (1 or 4) samples per pixel.
pub fn sample_count(samples: u32) -> vk::SampleCountFlags {
    match samples {
        4 => vk::SampleCountFlags::TYPE_4,
        _ => vk::SampleCountFlags::TYPE_1,
    }
}

/// The vertex buffer bindings and attributes of `d`: binding 0 per vertex, binding 1 per
/// instance, each when `d` has it.
fn vertex_input_descriptions(
    d: &GraphicsDesc,
) -> (
    Vec<vk::VertexInputBindingDescription>,
    Vec<vk::VertexInputAttributeDescription>,
) {
    let inputs = [
        (0, vk::VertexInputRate::VERTEX, d.vertex_input),
        (1, vk::VertexInputRate::INSTANCE, d.instance_input),
    ];
    let bindings: Vec<_> = inputs
        .iter()
        .filter_map(|&(binding, input_rate, input)| {
            input.map(|(stride, _)| vk::VertexInputBindingDescription {
                binding,
                stride,
                input_rate,
            })
        })
        .collect();
    let attributes: Vec<_> = inputs
        .iter()
        .flat_map(|&(binding, _, input)| {
            input.into_iter().flat_map(move |(_, attrs)| {
                attrs.iter().map(move |&(location, format, offset)| {
                    vk::VertexInputAttributeDescription {
                        location,
                        binding,
                        format,
                        offset,
                    }
                })
            })
        })
        .collect();
    (bindings, attributes)
}

/// A graphics pipeline for dynamic rendering (Vulkan 1.3).
pub fn graphics_pipeline(
    ctx: &Arc<Context>,
    layout: Layout,
    d: &GraphicsDesc,
) -> GpuResult<Pipeline> {
    let vs = ShaderModule::new(ctx, d.vertex)?;
    let fs = d.fragment.map(|f| ShaderModule::new(ctx, f)).transpose()?;
    let mut stages = vec![vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::VERTEX)
        .module(vs.raw)
        .name(c"main")];
    let entries: Vec<_> = (0..d.fragment_constants.len() as u32)
        .map(|i| vk::SpecializationMapEntry {
            constant_id: i,
            offset: 4 * i,
            size: 4,
        })
        .collect();
    let specialization = vk::SpecializationInfo::default()
        .map_entries(&entries)
        .data(bytemuck::cast_slice(d.fragment_constants));
    if let Some(fs) = &fs {
        stages.push(
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(fs.raw)
                .name(c"main")
                .specialization_info(&specialization),
        );
    }
    let (bindings, attributes) = vertex_input_descriptions(d);
    let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
        .vertex_binding_descriptions(&bindings)
        .vertex_attribute_descriptions(&attributes);
    let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
        .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
    let viewport = vk::PipelineViewportStateCreateInfo::default()
        .viewport_count(1)
        .scissor_count(1);
    let (bias_c, bias_s) = d.depth_bias.unwrap_or((0.0, 0.0));
    let raster = vk::PipelineRasterizationStateCreateInfo::default()
        .polygon_mode(vk::PolygonMode::FILL)
        .cull_mode(vk::CullModeFlags::NONE)
        .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
        .line_width(1.0)
        .depth_bias_enable(d.depth_bias.is_some())
        .depth_bias_constant_factor(bias_c)
        .depth_bias_slope_factor(bias_s);
    let multisample =
        vk::PipelineMultisampleStateCreateInfo::default().rasterization_samples(d.samples);
    let depth = vk::PipelineDepthStencilStateCreateInfo::default()
        .depth_test_enable(true)
        .depth_write_enable(d.depth_write)
        .depth_compare_op(d.depth_compare);
    let blend: Vec<_> = d
        .color_writes
        .iter()
        .map(|&m| vk::PipelineColorBlendAttachmentState::default().color_write_mask(m))
        .collect();
    let blend_state = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend);
    let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
    let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
    let mut rendering = vk::PipelineRenderingCreateInfo::default()
        .color_attachment_formats(d.color_formats)
        .depth_attachment_format(d.depth_format);
    let info = [vk::GraphicsPipelineCreateInfo::default()
        .stages(&stages)
        .vertex_input_state(&vertex_input)
        .input_assembly_state(&assembly)
        .viewport_state(&viewport)
        .rasterization_state(&raster)
        .multisample_state(&multisample)
        .depth_stencil_state(&depth)
        .color_blend_state(&blend_state)
        .dynamic_state(&dynamic)
        .layout(layout.layout)
        .push_next(&mut rendering)];
    // SAFETY: every pointer in `info` outlives the call; modules live until after it.
    let pipeline = unsafe {
        ctx.device
            .create_graphics_pipelines(vk::PipelineCache::null(), &info, None)
    }
    .map_err(|(_, e)| super::GpuError::Vk {
        call: "vkCreateGraphicsPipelines",
        result: e,
    })?[0];
    ctx.set_name(pipeline, d.fragment.unwrap_or(d.vertex));
    Ok(Pipeline::from_parts(
        layout,
        pipeline,
        vk::PipelineBindPoint::GRAPHICS,
    ))
}

/// Sets a full-target viewport and scissor.
pub fn set_viewport(dev: &ash::Device, cmd: vk::CommandBuffer, width: u32, height: u32) {
    let vp = [vk::Viewport {
        x: 0.0,
        y: 0.0,
        width: width as f32,
        height: height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    }];
    let sc = [vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent: vk::Extent2D { width, height },
    }];
    // SAFETY: recording command buffer with a pipeline whose viewport/scissor are dynamic.
    unsafe {
        dev.cmd_set_viewport(cmd, 0, &vp);
        dev.cmd_set_scissor(cmd, 0, &sc);
    }
}

/// Copies a device-local buffer (created with TRANSFER_SRC) to the host.
pub fn read_device_buffer(gpu: &Gpu, buffer: &Buffer) -> GpuResult<Vec<u8>> {
    let staging = Buffer::new(
        &gpu.ctx,
        &format!("{} (read-back)", buffer.name),
        buffer.size,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
    )?;
    gpu.submit_and_wait(|cmd| {
        let region = [vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: buffer.size,
        }];
        // After whatever wrote the buffer in earlier submissions.
        memory_barrier(
            gpu.device(),
            cmd,
            (
                vk::PipelineStageFlags2::ALL_COMMANDS,
                vk::AccessFlags2::MEMORY_WRITE,
            ),
            (
                vk::PipelineStageFlags2::COPY,
                vk::AccessFlags2::TRANSFER_READ,
            ),
        );
        // SAFETY: both buffers are `buffer.size` long; the barrier above orders the copy after
        // the buffer's writers.
        unsafe {
            gpu.device()
                .cmd_copy_buffer(cmd, buffer.raw, staging.raw, &region)
        };
        copies_to_host_barrier(gpu.device(), cmd);
        Ok(())
    })?;
    Ok(staging.read()?.to_vec())
}

/// A buffer ↔ image copy of the whole `extent` of mip level 0 of `layers`, the buffer tightly
/// packed from its start.
pub fn whole_image_copy(
    layers: vk::ImageSubresourceLayers,
    extent: vk::Extent3D,
) -> vk::BufferImageCopy {
    vk::BufferImageCopy {
        buffer_offset: 0,
        buffer_row_length: 0,
        buffer_image_height: 0,
        image_subresource: layers,
        image_offset: vk::Offset3D::default(),
        image_extent: extent,
    }
}

/// Mip level 0 of the one colour layer.
pub const COLOUR_LAYER: vk::ImageSubresourceLayers = vk::ImageSubresourceLayers {
    aspect_mask: vk::ImageAspectFlags::COLOR,
    mip_level: 0,
    base_array_layer: 0,
    layer_count: 1,
};
