//! sylva — real-time dynamic lighting and shadowing of forests on Vulkan (after Abbas 2018),
//! with a path-traced ground truth.
//!
//! Layers look only down: `scene` (user input) → `forest` (geometry, leaf cloud) → `sky` (sky
//! radiance, spherical harmonics) → `gpu` (Vulkan, knows nothing of forests) → `passes` (one file
//! per pass) → `renderer` (the frame graph) → `cli`.

pub mod camera;
pub mod cli;
pub mod component;
pub mod display;
pub mod export;
pub mod forest;
pub mod gpu;
pub mod image_files;
pub mod indirect;
pub mod metrics;
pub mod passes;
pub mod random;
pub mod reference;
pub mod renderer;
pub mod scene;
pub mod sky;
pub mod view;
