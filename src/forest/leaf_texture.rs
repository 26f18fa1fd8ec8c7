//! The procedural leaf alpha texture shared by every alpha-tested (procedural) species.
//!
//! A leaf quad carries uv `(0,0)..(1,1)`: `u` across the leaf, `v` along its length, the petiole
//! at `v = 0` and the tip at `v = 1`. The texture is a binary silhouette (alpha 255 inside, 0
//! outside) of an ovate, pointed leaf blade with a short petiole stub. The rasteriser samples it
//! with NEAREST filtering and discards fragments with alpha < 0.5; the path tracer asks
//! [`LeafTexture::opaque`], which applies the same nearest-texel, alpha ≥ 128 test, so both see the
//! very same leaf outline.
//!
//! # Layout
//!
//! `alpha` is `size × size` bytes, row-major, row `y` then column `x`: `alpha[y * size + x]`.
//! Row 0 is at `v ≈ 0` (the petiole end), column 0 at `u ≈ 0`. Texel `(x, y)` covers
//! `u ∈ [x/size, (x+1)/size]`, `v ∈ [y/size, (y+1)/size]` and its centre is at
//! `((x + 0.5)/size, (y + 0.5)/size)`. Uploaded as is (first byte = first row), this matches
//! Vulkan's convention that image row 0 is at texture coordinate `t = 0`.

use std::f64::consts::PI;

/// Binary leaf silhouette (see the module documentation for the layout).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LeafTexture {
    /// Width and height in texels.
    pub size: u32,
    /// `size × size` alpha values, `alpha[y * size + x]`, row 0 at `v ≈ 0`.
    pub alpha: Vec<u8>,
}

/// Texture resolution of [`LeafTexture::generate`].
const SIZE: u32 = 128;
/// Petiole stub: `|u − ½| < PETIOLE_HALF_WIDTH` for `v < PETIOLE_END`.
const PETIOLE_HALF_WIDTH: f64 = 0.035;
const PETIOLE_END: f64 = 0.12;
/// The blade spans `v ∈ [BLADE_START, BLADE_END]`.
const BLADE_START: f64 = 0.08;
const BLADE_END: f64 = 0.985;
/// Greatest half-width of the blade, in `u`.
const BLADE_HALF_WIDTH: f64 = 0.48;

impl LeafTexture {
    /// Draws the leaf: deterministic, `size = 128`, coverage ≈ 0.575.
    ///
    /// The blade's half-width at normalised length `t ∈ [0,1]` is `W · sin(π t^0.75)`: widest at
    /// `t ≈ 0.4` (ovate), rounded at the base, pointed (linear) at the tip.
    pub fn generate() -> LeafTexture {
        let n = SIZE as usize;
        let mut alpha = vec![0u8; n * n];
        for y in 0..n {
            let v = (y as f64 + 0.5) / n as f64;
            for x in 0..n {
                let u = (x as f64 + 0.5) / n as f64;
                if inside_leaf(u, v) {
                    alpha[y * n + x] = 255;
                }
            }
        }
        LeafTexture { size: SIZE, alpha }
    }

    /// Fraction of texels that are opaque (alpha ≥ 128): the visible fraction of a leaf quad.
    pub fn coverage(&self) -> f32 {
        if self.alpha.is_empty() {
            return 0.0;
        }
        let opaque = self.alpha.iter().filter(|&&a| a >= 128).count();
        (opaque as f64 / self.alpha.len() as f64) as f32
    }

    /// Whether the leaf is opaque at `(u, v)`: nearest-texel lookup, `u` and `v` clamped to
    /// `[0, 1]` (non-finite coordinates count as 0), opaque when alpha ≥ 128 — the same test as the
    /// shader's NEAREST sample with `discard` below 0.5.
    pub fn opaque(&self, u: f32, v: f32) -> bool {
        if self.size == 0 {
            return false;
        }
        let x = self.texel_coord(u);
        let y = self.texel_coord(v);
        self.alpha
            .get(y * self.size as usize + x)
            .is_some_and(|&a| a >= 128)
    }

    /// Nearest texel index along one axis (`floor(c · size)`, clamped to `0..size`).
    fn texel_coord(&self, c: f32) -> usize {
        let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
        ((c * self.size as f32) as usize).min(self.size as usize - 1)
    }
}

/// The silhouette: petiole stub plus blade, in quad coordinates.
fn inside_leaf(u: f64, v: f64) -> bool {
    let x = (u - 0.5).abs();
    if v < PETIOLE_END && x < PETIOLE_HALF_WIDTH {
        return true;
    }
    if !(BLADE_START..=BLADE_END).contains(&v) {
        return false;
    }
    let t = (v - BLADE_START) / (BLADE_END - BLADE_START);
    x < BLADE_HALF_WIDTH * (PI * t.powf(0.75)).sin()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_and_values() {
        let t = LeafTexture::generate();
        assert_eq!(t.size, 128);
        assert_eq!(t.alpha.len(), 128 * 128);
        assert!(t.alpha.iter().all(|&a| a == 0 || a == 255));
    }

    #[test]
    fn deterministic() {
        assert_eq!(LeafTexture::generate(), LeafTexture::generate());
    }

    #[test]
    fn coverage_in_range() {
        let c = LeafTexture::generate().coverage();
        assert!((0.5..=0.7).contains(&c), "coverage {c}");
    }

    #[test]
    fn shape() {
        let t = LeafTexture::generate();
        // Centre of the blade, the petiole stub and the tip axis are opaque.
        assert!(t.opaque(0.5, 0.4));
        assert!(t.opaque(0.5, 0.02));
        assert!(t.opaque(0.5, 0.95));
        // Corners and the sides of the petiole are clear.
        for (u, v) in [
            (0.0, 0.0),
            (1.0, 0.0),
            (0.0, 1.0),
            (1.0, 1.0),
            (0.3, 0.03),
            (0.7, 0.03),
        ] {
            assert!(!t.opaque(u, v), "({u}, {v})");
        }
        // Pointed tip: narrower near v = 1 than at the widest point.
        let width = |v: f32| {
            (0..128)
                .filter(|&x| t.opaque((x as f32 + 0.5) / 128.0, v))
                .count()
        };
        assert!(width(0.42) > 110, "{}", width(0.42));
        assert!(width(0.95) < 20, "{}", width(0.95));
        assert!(width(0.42) > width(0.75));
        // Symmetric about u = ½.
        for y in 0..128 {
            for x in 0..64 {
                assert_eq!(t.alpha[y * 128 + x], t.alpha[y * 128 + 127 - x]);
            }
        }
    }

    #[test]
    fn opaque_matches_texels_and_clamps() {
        let t = LeafTexture::generate();
        for y in 0..128usize {
            for x in 0..128usize {
                let (u, v) = ((x as f32 + 0.5) / 128.0, (y as f32 + 0.5) / 128.0);
                assert_eq!(t.opaque(u, v), t.alpha[y * 128 + x] >= 128);
            }
        }
        assert_eq!(t.opaque(-3.0, 0.4), t.opaque(0.0, 0.4));
        assert_eq!(t.opaque(0.5, 7.0), t.opaque(0.5, 1.0));
        assert_eq!(t.opaque(f32::NAN, 0.4), t.opaque(0.0, 0.4));
        assert_eq!(t.opaque(0.5, f32::INFINITY), t.opaque(0.5, 1.0));
    }
}
