//! The thin Vulkan layer: instance, device, queue, allocator, RAII resources, one-shot submission,
//! timestamps and the embedded SPIR-V. It knows nothing of forests.
//!
//! Lifetime rule: every resource holds an `Arc<Context>`; the context destroys the allocator, the
//! device, the debug messenger and the instance, in that order, when the last holder is gone, so a
//! resource can never outlive the device it was made on.

mod resources;
pub mod shaders;
pub mod sync;
mod timestamps;
pub mod util;

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use std::ffi::{c_void, CStr, CString};
use std::sync::{Arc, Mutex};

pub use resources::{Buffer, Image, ImageDesc, Sampler, TexelView};
pub use timestamps::{PassTiming, TimestampPool};

/// A Vulkan or allocator failure, naming the call (or the resource) that failed.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("Vulkan call {call} failed: {result}")]
    Vk {
        call: &'static str,
        result: vk::Result,
    },
    #[error("cannot load the Vulkan loader (libvulkan.so.1): {0} — run tools/setup")]
    Loader(String),
    #[error("no Vulkan device with a graphics+compute queue and Vulkan 1.3 (dynamic rendering, synchronization2) was found")]
    NoDevice,
    #[error("no Vulkan device's name contains `{wanted}` (--device / SYLVA_DEVICE); the devices are: {available}")]
    NoMatchingDevice { wanted: String, available: String },
    #[error("GPU memory for {what}: {source}")]
    Alloc {
        what: String,
        source: gpu_allocator::AllocationError,
    },
    #[error("{0}")]
    Limit(String),
    #[error("shader `{0}` is not embedded (no such variant was compiled by build.rs)")]
    MissingShader(String),
}

pub type GpuResult<T> = Result<T, GpuError>;

/// Adds the call name to a `vk::Result` error.
pub trait VkCall<T> {
    fn call(self, call: &'static str) -> GpuResult<T>;
}

impl<T> VkCall<T> for Result<T, vk::Result> {
    fn call(self, call: &'static str) -> GpuResult<T> {
        self.map_err(|result| GpuError::Vk { call, result })
    }
}

/// Options for creating the context.
#[derive(Debug, Clone, Default)]
pub struct GpuOptions {
    /// Enable `VK_LAYER_KHRONOS_validation`, with its synchronization validation, and collect
    /// every message it sends.
    pub validation: bool,
    /// Instance extensions a presentation surface needs (from `ash-window`); none when headless.
    pub surface_extensions: Vec<&'static CStr>,
    /// Run on the device whose name contains this (case-insensitive); an error if none does.
    /// `None`: the best device by type.
    pub device: Option<String>,
}

impl GpuOptions {
    /// Validation on when `SYLVA_VALIDATION=1` (or in tests, which set it explicitly); the
    /// device from `SYLVA_DEVICE` (a name substring) when set and not empty.
    pub fn from_env() -> Self {
        Self {
            validation: std::env::var("SYLVA_VALIDATION").is_ok_and(|v| v == "1"),
            surface_extensions: Vec::new(),
            device: std::env::var("SYLVA_DEVICE").ok().filter(|d| !d.is_empty()),
        }
    }
}

/// Validation-layer messages and teardown problems (leaks), shared with whoever wants to check them.
pub type MessageLog = Arc<Mutex<Vec<String>>>;

/// Instance, device and allocator, destroyed in order when the last resource lets go.
pub struct Context {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    pub physical: vk::PhysicalDevice,
    pub device: ash::Device,
    pub properties: vk::PhysicalDeviceProperties,
    allocator: Mutex<Option<Allocator>>,
    debug: Option<Messenger>,
    debug_device: Option<ash::ext::debug_utils::Device>,
    log: MessageLog,
}

// SAFETY: the raw pointer is the messenger's user data, only dereferenced by the callback (which
// locks the mutex) and freed once in Drop after the messenger is destroyed.
unsafe impl Send for Context {}
unsafe impl Sync for Context {}

impl Context {
    /// Locks the allocator for one allocation or free.
    pub(crate) fn with_allocator<R>(&self, f: impl FnOnce(&mut Allocator) -> R) -> R {
        let mut guard = self.allocator.lock().unwrap_or_else(|p| p.into_inner());
        let alloc = guard
            .as_mut()
            .expect("allocator lives as long as the context");
        f(alloc)
    }

    /// Names a Vulkan object for validation messages and capture tools (no-op without debug utils).
    pub fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        if let Some(d) = &self.debug_device {
            if let Ok(cname) = CString::new(name) {
                let info = vk::DebugUtilsObjectNameInfoEXT::default()
                    .object_handle(handle)
                    .object_name(&cname);
                // SAFETY: the handle is a live object of this device; naming never changes it.
                let _ = unsafe { d.set_debug_utils_object_name(&info) };
            }
        }
    }

    /// Number of live allocations in the allocator (0 once every resource is dropped).
    pub fn live_allocations(&self) -> usize {
        self.with_allocator(|a| a.generate_report().allocations.len())
    }

    /// Bytes allocated from device memory blocks right now.
    pub fn allocated_bytes(&self) -> u64 {
        self.with_allocator(|a| a.generate_report().total_allocated_bytes)
    }
}

/// A physical device's name, for choosing it and for reports.
fn name_of(properties: &vk::PhysicalDeviceProperties) -> String {
    properties
        .device_name_as_c_str()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "unknown device".into())
}

/// The debug messenger, its loader and the `MessageLog` box it writes to.
type Messenger = (
    ash::ext::debug_utils::Instance,
    vk::DebugUtilsMessengerEXT,
    *mut MessageLog,
);

/// Vulkan instances this process has created and not yet destroyed (tests check that a failed
/// start releases its instance).
static LIVE_INSTANCES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Number of live Vulkan instances of this process (every `Gpu`, and any start under way).
pub fn live_instances() -> usize {
    LIVE_INSTANCES.load(std::sync::atomic::Ordering::SeqCst)
}

/// What [`Gpu::new`] has created before a [`Context`] owns it: destroyed in order (device →
/// messenger → instance) if the start fails part-way, so that no failure path leaks.
struct Starting {
    instance: Option<ash::Instance>,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    /// The messenger's `MessageLog` box, also the user data of the messenger chained to the
    /// instance's creation: freed after the instance.
    user: Option<*mut MessageLog>,
    device: Option<ash::Device>,
}

impl Starting {
    /// Hands everything over (to a `Context`): nothing is destroyed here any more.
    fn disarm(&mut self) -> Option<Messenger> {
        self.instance = None;
        self.device = None;
        let user = self.user.take();
        self.messenger
            .take()
            .zip(user)
            .map(|((utils, messenger), user)| (utils, messenger, user))
    }
}

impl Drop for Starting {
    fn drop(&mut self) {
        // SAFETY: on a failed start nothing else was created from the device or the instance
        // (the allocator, if made, was dropped first); children go before parents.
        unsafe {
            if let Some(device) = self.device.take() {
                device.destroy_device(None);
            }
            if let Some((utils, messenger)) = self.messenger.take() {
                utils.destroy_debug_utils_messenger(messenger, None);
            }
            if let Some(instance) = self.instance.take() {
                instance.destroy_instance(None);
                LIVE_INSTANCES.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
            }
            if let Some(user) = self.user.take() {
                drop(Box::from_raw(user));
            }
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: the last Arc is gone, so no resource or command buffer of this device is alive;
        // destroy children before parents: allocator memory → device → messenger → instance.
        unsafe {
            let _ = self.device.device_wait_idle();
            if let Some(alloc) = self
                .allocator
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .take()
            {
                let report = alloc.generate_report();
                if !report.allocations.is_empty() {
                    let names: Vec<_> = report.allocations.iter().map(|a| a.name.clone()).collect();
                    self.log
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .push(format!(
                            "allocator: {} live allocation(s) at exit: {}",
                            names.len(),
                            names.join(", ")
                        ));
                }
                drop(alloc);
            }
            self.device.destroy_device(None);
            let user = self.debug.take().map(|(utils, messenger, user)| {
                utils.destroy_debug_utils_messenger(messenger, None);
                user
            });
            self.instance.destroy_instance(None);
            LIVE_INSTANCES.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
            // Last: the messenger chained to the instance's creation writes to it until now.
            if let Some(user) = user {
                drop(Box::from_raw(user));
            }
        }
    }
}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the loader passes valid callback data for the duration of the call; `user` is the
    // `MessageLog` box created with the messenger and freed only after it is destroyed.
    let msg = unsafe {
        if data.is_null() || (*data).p_message.is_null() {
            "(no message)".to_string()
        } else {
            CStr::from_ptr((*data).p_message)
                .to_string_lossy()
                .into_owned()
        }
    };
    let line = format!("[{severity:?} {kind:?}] {msg}");
    tracing::warn!(target: "vulkan", "{line}");
    if !user.is_null() {
        // SAFETY: see above.
        let log = unsafe { &*(user as *const MessageLog) };
        log.lock().unwrap_or_else(|p| p.into_inner()).push(line);
    }
    vk::FALSE
}

/// The device and its one graphics+compute queue.
pub struct Gpu {
    pub ctx: Arc<Context>,
    pub queue: vk::Queue,
    pub queue_family: u32,
    command_pool: vk::CommandPool,
    pub timestamps_supported: bool,
}

/// Whether the queue family's timestamps can time the passes.
fn has_timestamps(ctx: &Context, queue_family: u32) -> bool {
    // SAFETY: plain query.
    let qprops = unsafe {
        ctx.instance
            .get_physical_device_queue_family_properties(ctx.physical)
    };
    qprops[queue_family as usize].timestamp_valid_bits > 0
        && ctx.properties.limits.timestamp_period > 0.0
}

/// The instance's layers and extensions: the window's surface extensions, and with validation
/// the Khronos layer (which must be installed) and debug utils.
fn instance_layers_and_extensions(
    entry: &ash::Entry,
    options: &GpuOptions,
) -> GpuResult<(Vec<*const i8>, Vec<*const i8>)> {
    let mut layers: Vec<*const i8> = Vec::new();
    let mut extensions: Vec<*const i8> = options
        .surface_extensions
        .iter()
        .map(|e| e.as_ptr())
        .collect();
    if options.validation {
        // SAFETY: plain query of the loader.
        let available = unsafe { entry.enumerate_instance_layer_properties() }
            .call("vkEnumerateInstanceLayerProperties")?;
        let has = available
            .iter()
            .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
        if !has {
            return Err(GpuError::Limit(
                "validation requested but VK_LAYER_KHRONOS_validation is not installed (run tools/setup)".into(),
            ));
        }
        layers.push(VALIDATION_LAYER.as_ptr());
        extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        extensions.push(ash::ext::validation_features::NAME.as_ptr());
    }
    Ok((layers, extensions))
}

/// The logical device: one queue of `queue_family`, Vulkan 1.3's dynamic rendering,
/// synchronization2 and maintenance4, and the swapchain extension for a window.
fn create_device(
    instance: &ash::Instance,
    physical: vk::PhysicalDevice,
    queue_family: u32,
    swapchain: bool,
) -> GpuResult<ash::Device> {
    let priorities = [1.0f32];
    let queue_info = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(queue_family)
        .queue_priorities(&priorities)];
    // maintenance4 (required of every Vulkan 1.3 device): a vertex shader may write outputs
    // the fragment shader does not read (the forward pass's depth pre-pass reads only uv).
    let mut f13 = vk::PhysicalDeviceVulkan13Features::default()
        .dynamic_rendering(true)
        .synchronization2(true)
        .maintenance4(true);
    let features = vk::PhysicalDeviceFeatures::default();
    let dev_ext: Vec<*const i8> = if swapchain {
        vec![ash::khr::swapchain::NAME.as_ptr()]
    } else {
        Vec::new()
    };
    let dinfo = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queue_info)
        .enabled_features(&features)
        .enabled_extension_names(&dev_ext)
        .push_next(&mut f13);
    // SAFETY: physical device enumerated from this instance; pointers outlive the call.
    unsafe { instance.create_device(physical, &dinfo, None) }.call("vkCreateDevice")
}

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

impl Gpu {
    /// A headless context (no surface): tests, benchmarks and `render` use it.
    pub fn headless() -> GpuResult<Gpu> {
        Self::new(&GpuOptions::from_env())
    }

    pub fn new(options: &GpuOptions) -> GpuResult<Gpu> {
        // SAFETY: loading the system Vulkan loader; its symbols are only used through ash.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| GpuError::Loader(e.to_string()))?;
        let log: MessageLog = Arc::new(Mutex::new(Vec::new()));

        let app = vk::ApplicationInfo::default()
            .application_name(c"sylva")
            .engine_name(c"sylva")
            .api_version(vk::API_VERSION_1_3);
        let (layers, extensions) = instance_layers_and_extensions(&entry, options)?;
        let severity = vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
            | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR;
        let kinds = vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
            | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
            | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE;
        let user = Box::into_raw(Box::new(log.clone()));
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(severity)
            .message_type(kinds)
            .pfn_user_callback(Some(debug_callback))
            .user_data(user as *mut c_void);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        // Synchronization validation too: a missing or too narrow barrier (a hazard between two
        // commands, or two submissions) is an error like any other.
        let sync = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&sync);
        if options.validation {
            // Also catches messages from vkCreateInstance/vkDestroyInstance themselves.
            info = info.push_next(&mut messenger_info).push_next(&mut features);
        }
        // SAFETY: every pointer in `info` outlives the call.
        let instance = match unsafe { entry.create_instance(&info, None) } {
            Ok(i) => i,
            Err(e) => {
                // SAFETY: never handed to a messenger.
                drop(unsafe { Box::from_raw(user) });
                return Err(GpuError::Vk {
                    call: "vkCreateInstance",
                    result: e,
                });
            }
        };
        LIVE_INSTANCES.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let mut starting = Starting {
            instance: Some(instance.clone()),
            messenger: None,
            user: options.validation.then_some(user),
            device: None,
        };
        if options.validation {
            let utils = ash::ext::debug_utils::Instance::new(&entry, &instance);
            // SAFETY: instance is live; the user data box outlives the messenger (freed in Drop).
            let messenger = unsafe { utils.create_debug_utils_messenger(&messenger_info, None) }
                .call("vkCreateDebugUtilsMessengerEXT")?;
            starting.messenger = Some((utils, messenger));
        } else {
            // SAFETY: never handed to a messenger.
            drop(unsafe { Box::from_raw(user) });
        }

        let (physical, queue_family, properties) =
            Self::pick_device(&instance, options.device.as_deref())?;
        tracing::info!(
            "Vulkan device: {} (validation {})",
            name_of(&properties),
            if options.validation { "on" } else { "off" }
        );
        let swapchain = !options.surface_extensions.is_empty();
        let device = create_device(&instance, physical, queue_family, swapchain)?;
        starting.device = Some(device.clone());
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device: physical,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        });
        let allocator = allocator.map_err(|source| GpuError::Alloc {
            what: "allocator".into(),
            source,
        })?;
        // From here the context owns (and its Drop destroys) the device and the instance.
        let debug = starting.disarm();
        let debug_device = options
            .validation
            .then(|| ash::ext::debug_utils::Device::new(&instance, &device));
        let ctx = Arc::new(Context {
            entry,
            instance,
            physical,
            device,
            properties,
            allocator: Mutex::new(Some(allocator)),
            debug,
            debug_device,
            log,
        });
        // SAFETY: queue family/index were requested at device creation.
        let queue = unsafe { ctx.device.get_device_queue(queue_family, 0) };
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: device is live.
        let command_pool = unsafe { ctx.device.create_command_pool(&pool_info, None) }
            .call("vkCreateCommandPool")?;
        let timestamps_supported = has_timestamps(&ctx, queue_family);
        Ok(Gpu {
            ctx,
            queue,
            queue_family,
            command_pool,
            timestamps_supported,
        })
    }

    /// The device to run on: the best by type (discrete > integrated > virtual > CPU), or the
    /// one whose name contains `wanted` (case-insensitive), which must exist.
    fn pick_device(
        instance: &ash::Instance,
        wanted: Option<&str>,
    ) -> GpuResult<(vk::PhysicalDevice, u32, vk::PhysicalDeviceProperties)> {
        // SAFETY: plain queries on a live instance.
        let devices =
            unsafe { instance.enumerate_physical_devices() }.call("vkEnumeratePhysicalDevices")?;
        let mut best: Option<(i32, vk::PhysicalDevice, u32, vk::PhysicalDeviceProperties)> = None;
        let mut usable = Vec::new();
        for pd in devices {
            // SAFETY: `pd` was enumerated from this instance.
            let (props, families, f13) = unsafe {
                let props = instance.get_physical_device_properties(pd);
                let families = instance.get_physical_device_queue_family_properties(pd);
                let mut f13 = vk::PhysicalDeviceVulkan13Features::default();
                let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f13);
                instance.get_physical_device_features2(pd, &mut f2);
                (
                    props,
                    families,
                    (f13.dynamic_rendering, f13.synchronization2),
                )
            };
            if props.api_version < vk::API_VERSION_1_3 || f13.0 == 0 || f13.1 == 0 {
                continue;
            }
            let want = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
            let Some(qf) = families.iter().position(|f| f.queue_flags.contains(want)) else {
                continue;
            };
            // Prefer real GPUs; lavapipe (CPU) last.
            let name = name_of(&props);
            let matches = wanted.is_none_or(|w| name.to_lowercase().contains(&w.to_lowercase()));
            usable.push(name);
            if !matches {
                continue;
            }
            let score = match props.device_type {
                vk::PhysicalDeviceType::DISCRETE_GPU => 4,
                vk::PhysicalDeviceType::INTEGRATED_GPU => 3,
                vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
                _ => 1,
            };
            if best.as_ref().is_none_or(|b| score > b.0) {
                best = Some((score, pd, qf as u32, props));
            }
        }
        match (best, wanted) {
            (Some((_, pd, qf, p)), _) => Ok((pd, qf, p)),
            (None, Some(w)) if !usable.is_empty() => Err(GpuError::NoMatchingDevice {
                wanted: w.to_string(),
                available: usable.join(", "),
            }),
            (None, _) => Err(GpuError::NoDevice),
        }
    }

    pub fn device(&self) -> &ash::Device {
        &self.ctx.device
    }

    /// Bytes of the largest device-local memory heap.
    pub fn device_local_heap(&self) -> u64 {
        // SAFETY: plain query on a live physical device.
        let mem = unsafe {
            self.ctx
                .instance
                .get_physical_device_memory_properties(self.ctx.physical)
        };
        mem.memory_heaps[..mem.memory_heap_count as usize]
            .iter()
            .filter(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
            .map(|h| h.size)
            .max()
            .unwrap_or(0)
    }

    /// The largest single allocation the device allows (Vulkan 1.1 `maxMemoryAllocationSize`).
    pub fn max_allocation(&self) -> u64 {
        let mut m3 = vk::PhysicalDeviceMaintenance3Properties::default();
        let mut p2 = vk::PhysicalDeviceProperties2::default().push_next(&mut m3);
        // SAFETY: plain query on a live physical device (Vulkan 1.1 core).
        unsafe {
            self.ctx
                .instance
                .get_physical_device_properties2(self.ctx.physical, &mut p2)
        };
        m3.max_memory_allocation_size
    }

    /// Device name and driver version, for reports.
    pub fn device_name(&self) -> String {
        name_of(&self.ctx.properties)
    }

    /// Driver version as the device reports it (vendor-encoded; shown as Vulkan's major.minor.patch)
    /// and the Vulkan API version.
    pub fn driver_info(&self) -> String {
        let p = &self.ctx.properties;
        let v = |x: u32| {
            format!(
                "{}.{}.{}",
                vk::api_version_major(x),
                vk::api_version_minor(x),
                vk::api_version_patch(x)
            )
        };
        format!(
            "driver {} (0x{:x}), Vulkan {}",
            v(p.driver_version),
            p.driver_version,
            v(p.api_version)
        )
    }

    /// The validation/teardown log; clone it to inspect after the `Gpu` is dropped.
    pub fn message_log(&self) -> MessageLog {
        self.ctx.log.clone()
    }

    /// Records `record` into a fresh primary command buffer, submits it and waits for the fence.
    pub fn submit_and_wait(
        &self,
        record: impl FnOnce(vk::CommandBuffer) -> GpuResult<()>,
    ) -> GpuResult<()> {
        let dev = self.device();
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.command_pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: pool belongs to this device and is only used from this thread (&self, not Sync use).
        let cmd =
            unsafe { dev.allocate_command_buffers(&alloc) }.call("vkAllocateCommandBuffers")?[0];
        let result = (|| {
            let begin = vk::CommandBufferBeginInfo::default()
                .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
            // SAFETY: fresh command buffer in the initial state.
            unsafe { dev.begin_command_buffer(cmd, &begin) }.call("vkBeginCommandBuffer")?;
            record(cmd)?;
            // SAFETY: recording state.
            unsafe { dev.end_command_buffer(cmd) }.call("vkEndCommandBuffer")?;
            // SAFETY: device is live.
            let fence = unsafe { dev.create_fence(&vk::FenceCreateInfo::default(), None) }
                .call("vkCreateFence")?;
            let cmds = [cmd];
            let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
            // SAFETY: the command buffer is executable; the fence is unsignalled; we wait below
            // before anything it references is freed.
            let r = unsafe { dev.queue_submit(self.queue, &submit, fence) }
                .call("vkQueueSubmit")
                .and_then(|_| {
                    // SAFETY: fence from this device.
                    unsafe { dev.wait_for_fences(&[fence], true, u64::MAX) }.call("vkWaitForFences")
                });
            // SAFETY: waited on (or never submitted).
            unsafe { dev.destroy_fence(fence, None) };
            r
        })();
        // SAFETY: the submission completed (or failed before submit), so the buffer is not in use.
        unsafe { dev.free_command_buffers(self.command_pool, &[cmd]) };
        result
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // SAFETY: wait for the queue before destroying the pool its command buffers came from.
        unsafe {
            let _ = self.ctx.device.device_wait_idle();
            self.ctx
                .device
                .destroy_command_pool(self.command_pool, None);
        }
    }
}
