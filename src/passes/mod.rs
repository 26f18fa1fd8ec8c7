//! One file per pass, each owning its pipeline, layouts and resources, recording into a command
//! buffer it is given. Passes receive what they need as arguments.

pub mod far_field;
pub mod indirect;
pub mod leaf_direct;
pub mod resolve;
pub mod scene;
pub mod sender_exitance;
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
pub const SHADOW_VERTEX_ATTRIBUTES: &[(u32, vk::Format, u32)] =
    &[VERTEX_ATTRIBUTES[0], VERTEX_ATTRIBUTES[3]];
