//! Image files sylva writes: 8-bit RGBA PNG (already display-encoded, `crate::display`) and
//! float32 RGB EXR of linear radiance. One home for the commands and the window's screenshots;
//! errors name the file.

use anyhow::{Context as _, Result};
use glam::Vec3;
use std::path::Path;

/// `w × h` pixels of `kind` (row 0 at the top) encoded as a PNG, in memory (what an export
/// writes as a file of its folder).
pub fn png_bytes(
    pixels: &[u8],
    w: u32,
    h: u32,
    kind: image::ExtendedColorType,
) -> image::ImageResult<Vec<u8>> {
    let mut out = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut out),
        pixels,
        w,
        h,
        kind,
        image::ImageFormat::Png,
    )?;
    Ok(out)
}

/// Writes `w × h` RGBA8 pixels (row 0 at the top) as a PNG.
pub fn write_png(path: &Path, w: u32, h: u32, rgba: &[u8]) -> Result<()> {
    image::save_buffer(path, rgba, w, h, image::ExtendedColorType::Rgba8)
        .with_context(|| format!("{}: cannot write PNG", path.display()))
}

/// Writes `w × h` linear RGB pixels (row 0 at the top) as a float32 EXR.
pub fn write_exr(path: &Path, w: u32, h: u32, rgb: &[Vec3]) -> Result<()> {
    let data: Vec<f32> = rgb.iter().flat_map(|p| p.to_array()).collect();
    let img = image::Rgb32FImage::from_raw(w, h, data).context("image size mismatch")?;
    img.save_with_format(path, image::ImageFormat::OpenExr)
        .with_context(|| format!("{}: cannot write EXR", path.display()))
}
