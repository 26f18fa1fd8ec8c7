// The descriptor binding slots, declared once: each descriptor-set interface's slots, for the
// passes (which lay out and write their sets at these slots) and for build.rs (which `include!`s
// this file and defines `<PREFIX>_<SLOT>` in every shader, so that the GLSL declares
// `layout(set = 0, binding = SHADING_MATERIALS)` and no slot number is written twice). Plain std
// Rust, no inner attributes: it is compiled in both places. Within an interface every slot has
// one name and one number (checked by `passes::tests`).

/// Declares each interface as a module of `u32` slot constants (plus any further items in a
/// second block) and lists them all in `INTERFACES` with their macro prefix.
macro_rules! interfaces {
    ($(
        $(#[$doc:meta])*
        $module:ident $prefix:literal {
            $($(#[$slot_doc:meta])* $slot:ident = $value:literal,)*
        } $({ $($extra:item)* })?
    )*) => {
        $(
            $(#[$doc])*
            pub mod $module {
                $($(#[$slot_doc])* pub const $slot: u32 = $value;)*
                $($($extra)*)?
            }
        )*
        /// Every interface: its macro prefix and its slots (name, binding).
        pub const INTERFACES: &[(&str, &[(&str, u32)])] = &[
            $(($prefix, &[$((stringify!($slot), $value),)*]),)*
        ];
    };
}

interfaces! {
    /// What sees the scene through the frame uniforms: the shadow map (`shadow.*`), the forward
    /// pass's depth pre-pass and shading (`scene.vert`, `scene_depth.frag`, `scene.frag`) and the
    /// per-leaf direct light (`leaf_direct.comp`), which shares the forward pass's light inputs.
    shading "SHADING" {
        /// `FrameUniforms`.
        FRAME = 0,
        /// `LeafGpu` per leaf (the per-leaf direct light; the per-fragment baseline's senders).
        LEAVES = 1,
        /// `MaterialData` per material.
        MATERIALS = 2,
        /// The leaf textures (colour and alpha mask).
        LEAF_TEXTURE = 3,
        /// The sun's shadow map (comparison sampler).
        SHADOW_MAP = 4,
        /// The canopy field's leaf-area density u_L.
        CANOPY_DENSITY = 5,
        /// The exchange's `E_ind`, two faces per element.
        LEAF_INDIRECT = 6,
        /// The exchange's direct exitance `B_direct`, two faces per element.
        DIRECT_EXITANCE = 7,
        /// Neighbours per leaf (the `neighbours` debug view).
        NEIGHBOUR_COUNT = 8,
        /// `KernelGpu` per species (the per-fragment baseline).
        KERNELS = 9,
        /// Each leaf's first entry in `NEIGHBOUR_LISTS` (the per-fragment baseline).
        LIST_OFFSETS = 10,
        /// `LEAF_INDIRECT` as texels (the ground's four patches per sample).
        INDIRECT_TEXELS = 11,
        /// The canopy field's sky visibility.
        SKY_VISIBILITY = 12,
        /// The thesis's neighbour lists (the per-fragment baseline).
        NEIGHBOUR_LISTS = 13,
        /// Each face's direct irradiance (`leaf_direct.comp` with `IRRADIANCE`).
        DIRECT_IRRADIANCE = 14,
    }

    /// The sky's background (`sky.frag`).
    sky "SKY" {
        FRAME = 0,
        /// The sky's radiance, equirectangular.
        RADIANCE = 1,
    }

    /// The light exchange (`indirect.comp`).
    exchange "EXCHANGE" {
        LEAVES = 0,
        KERNELS = 1,
        /// The neighbour structure: the grid's cell starts, or the octree's nodes.
        STRUCTURE = 2,
        /// Element indices in the structure's order.
        SORTED = 3,
        /// The exitance a bounce gathers.
        EXITANCE_IN = 4,
        /// `E_ind`, two faces per element.
        LEAF_INDIRECT = 5,
        /// `B_direct` (the bounce that sums the next exitance reads it).
        DIRECT_EXITANCE = 6,
        /// The next bounce's exitance.
        EXITANCE_OUT = 7,
        MATERIALS = 8,
        NEIGHBOUR_COUNT = 9,
        /// The far field's aggregates' exitance.
        NODE_EXITANCE = 10,
        /// Each element's view of the ground.
        GROUND_VIEWS = 11,
        /// The ground's exitance fit per element.
        GROUND_FITS = 12,
        /// Receiver groups: their order, heads, sender ranges and aggregates.
        GROUP_ORDER = 14,
        GROUPS = 15,
        RANGES = 16,
        GROUP_AGGREGATES = 17,
        /// Texel views of the leaves, the sorted indices and the exitance in.
        LEAF_TEXELS = 18,
        SORTED_TEXELS = 19,
        EXITANCE_TEXELS = 20,
        /// Texel views of the far field's aggregates.
        FAR_GEOMETRY_TEXELS = 22,
        FAR_EXITANCE_TEXELS = 23,
        /// The cached pair weights: their codes (written as storage texels by the bounce that
        /// writes the cache, read as uniform texels by those that read it), sums and offsets.
        PAIR_CODES = 24,
        PAIR_SUMS = 25,
        PAIR_OFFSETS = 26,
        /// The senders' packed exitance.
        SENDER_TEXELS = 28,
    }

    /// The far field's aggregates' exitance (`node_exitance.comp`).
    far_field "FAR_FIELD" {
        LEAVES = 0,
        NODES = 1,
        SORTED = 2,
        FAR_NODES = 3,
        EXITANCE_IN = 4,
        NODE_EXITANCE = 5,
        /// Each element's view of the ground, fitted (with the ground in the exchange).
        GROUND_FITS = 6,
    }

    /// The senders' packed exitance (`sender_exitance.comp`).
    senders "SENDERS" {
        SORTED = 0,
        EXITANCE_IN = 1,
        SENDERS = 2,
    }

    /// The supersample resolve (`resolve.comp`): image k's samples and its pixels.
    resolve "RESOLVE" {
        SAMPLES_0 = 0,
        SAMPLES_1 = 1,
        SAMPLES_2 = 2,
        PIXELS_0 = 3,
        PIXELS_1 = 4,
        PIXELS_2 = 5,
    } {
        /// Image k's (samples, pixels).
        pub const IMAGES: [(u32, u32); 3] =
            [(SAMPLES_0, PIXELS_0), (SAMPLES_1, PIXELS_1), (SAMPLES_2, PIXELS_2)];
    }

    /// The tone map (`tonemap.comp`): the forward pass's images and the packed pixels.
    tonemap "TONEMAP" {
        IMAGE_0 = 0,
        IMAGE_1 = 1,
        IMAGE_2 = 2,
        PIXELS = 3,
    } {
        /// Image k's slot.
        pub const IMAGES: [u32; 3] = [IMAGE_0, IMAGE_1, IMAGE_2];
    }

    /// The roofline's FMA kernel (`roofline_fma.comp`).
    roofline_fma "ROOFLINE_FMA" {
        OUT = 0,
    }

    /// The roofline's copy kernel (`roofline_copy.comp`).
    roofline_copy "ROOFLINE_COPY" {
        IN = 0,
        OUT = 1,
    }
}

/// Every slot as the macro definition build.rs gives each shader: (`<PREFIX>_<SLOT>`, its number).
pub fn defines() -> Vec<(String, String)> {
    INTERFACES
        .iter()
        .flat_map(|(prefix, slots)| {
            slots
                .iter()
                .map(move |(name, slot)| (format!("{prefix}_{name}"), slot.to_string()))
        })
        .collect()
}
