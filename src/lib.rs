//! sylva — real-time dynamic lighting and shadowing of forests on Vulkan (after Abbas 2018),
//! with a path-traced ground truth.
//!
//! Layers look only down (docs/architecture.md draws them, `tests/architecture.rs` holds the
//! code to them): `gpu`, `display` → `scene` → `forest`, `sky` → `camera` → `reference`,
//! `metrics` → `indirect` (the exchange's CPU side) → `passes`, `export` → `renderer` (the frame,
//! and the exchange's GPU side) → `view` → `cli`.

pub mod camera;
pub mod cli;
pub mod component;
pub mod display;
pub mod export;
pub mod fit;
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
