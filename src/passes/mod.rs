//! One file per pass, each owning its pipeline, layouts and resources, recording into a command
//! buffer it is given. Passes receive what they need as arguments.

pub mod geometry;
pub mod resolve;
pub mod scene;
pub mod shadow;
pub mod shared;
pub mod sky;
pub mod tonemap;

use ash::vk;

/// Vertex layout of `forest::Vertex` (binding 0), shared by the scene and shadow pipelines.
pub const VERTEX_STRIDE: u32 = std::mem::size_of::<crate::forest::Vertex>() as u32;
pub const VERTEX_ATTRIBUTES: &[(u32, vk::Format, u32)] = &[
    (0, vk::Format::R32G32B32_SFLOAT, 0),
    (1, vk::Format::R32_UINT, 12),
    (2, vk::Format::R32G32B32_SFLOAT, 16),
    (3, vk::Format::R32G32_SFLOAT, 28),
];

/// The shadow pipeline and the forward pass's depth pre-pass read positions and texture
/// coordinates only.
pub const POSITION_UV_ATTRIBUTES: &[(u32, vk::Format, u32)] =
    &[VERTEX_ATTRIBUTES[0], VERTEX_ATTRIBUTES[3]];

/// Per-instance layout of `shared::InstanceData` (binding 1, one element per instance): the model
/// matrix's four columns (locations 4–7, a `mat4` input), its ids (location 8) and its material
/// (locations 9–11). Instance data read as vertex attributes is fetched by the vertex stage's
/// input path; read from a storage buffer at `gl_InstanceIndex` it was a load per vertex (on a
/// CPU device, per SIMD lane).
pub const INSTANCE_STRIDE: u32 = std::mem::size_of::<shared::InstanceData>() as u32;
pub const INSTANCE_ATTRIBUTES: &[(u32, vk::Format, u32)] = &[
    (4, vk::Format::R32G32B32A32_SFLOAT, 0),
    (5, vk::Format::R32G32B32A32_SFLOAT, 16),
    (6, vk::Format::R32G32B32A32_SFLOAT, 32),
    (7, vk::Format::R32G32B32A32_SFLOAT, 48),
    (8, vk::Format::R32G32B32A32_UINT, 64),
    (9, vk::Format::R32G32B32A32_SFLOAT, 80),
    (10, vk::Format::R32G32B32A32_SFLOAT, 96),
    (11, vk::Format::R32G32B32A32_SFLOAT, 112),
];

/// The shadow pipeline and the depth pre-pass read the model matrix only.
pub const INSTANCE_MODEL_ATTRIBUTES: &[(u32, vk::Format, u32)] = INSTANCE_ATTRIBUTES.split_at(4).0;
