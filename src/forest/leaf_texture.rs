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

/// Binary leaf silhouette (see the module documentation for the layout), and the leaf's colour
/// texture where it has one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LeafTexture {
    /// Width and height in texels.
    pub size: u32,
    /// `size × size` alpha values, `alpha[y * size + x]`, row 0 at `v ≈ 0`.
    pub alpha: Vec<u8>,
    /// `size × size` sRGB-encoded colours in the same layout (an MTL `map_Kd`, a glTF
    /// `baseColorTexture`): the pattern of the leaf's reflectance and transmittance around the
    /// species' own (see [`LeafTexture::colour_scale`]).
    pub colour: Option<Vec<[u8; 3]>>,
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
        LeafTexture {
            size: SIZE,
            alpha,
            colour: None,
        }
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

/// Where an image's alpha comes from ([`LeafTexture::from_image`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlphaSource {
    /// The alpha channel when the image has one, its luminance otherwise: an MTL `map_d`.
    AlphaOrLuminance,
    /// The alpha channel only (`None` from an image without one): the alpha of an MTL `map_Kd`
    /// or of a glTF `baseColorTexture`.
    Alpha,
}

/// Largest side of an alpha texture: larger images are resampled down to it (nearest texel).
pub const MAX_SIZE: u32 = 2048;

/// The alpha test's default threshold: opaque where alpha ≥ 0.5 (glTF's `alphaCutoff` default).
pub const DEFAULT_CUTOFF: f64 = 0.5;

impl LeafTexture {
    /// The binary mask of an image's alpha (`source`), opaque where alpha ≥ `cutoff` (in
    /// `[0, 1]`), resampled (nearest texel) onto a square of the image's larger side (at most
    /// [`MAX_SIZE`]): row 0 is the image's top row, which texture coordinate `v = 0` reads (the
    /// Vulkan and glTF convention; an OBJ's `vt` is turned to it on loading). `None` when
    /// `source` is [`AlphaSource::Alpha`] and the image has no alpha channel.
    pub fn from_image(
        image: &image::DynamicImage,
        source: AlphaSource,
        cutoff: f64,
    ) -> Option<LeafTexture> {
        let has_alpha = image.color().has_alpha();
        if source == AlphaSource::Alpha && !has_alpha {
            return None;
        }
        let (w, h) = (image.width().max(1), image.height().max(1));
        let values: Vec<u8> = if has_alpha {
            image.to_luma_alpha8().pixels().map(|p| p.0[1]).collect()
        } else {
            image.to_luma8().pixels().map(|p| p.0[0]).collect()
        };
        let size = w.max(h).min(MAX_SIZE);
        // alpha ≥ cutoff on the 8-bit value: v/255 ≥ cutoff.
        let threshold = (cutoff.max(0.0) * 255.0).ceil().min(256.0) as u32;
        let n = size as usize;
        let mut alpha = vec![0u8; n * n];
        for y in 0..n {
            let sy = ((y as u64 * h as u64) / size as u64) as usize;
            for x in 0..n {
                let sx = ((x as u64 * w as u64) / size as u64) as usize;
                let v = values.get(sy * w as usize + sx).copied().unwrap_or(0);
                alpha[y * n + x] = if v as u32 >= threshold { 255 } else { 0 };
            }
        }
        Some(LeafTexture {
            size,
            alpha,
            colour: None,
        })
    }

    /// A mask opaque everywhere, of the image's larger side (at most [`MAX_SIZE`]): a colour
    /// texture without alpha.
    pub fn solid_for(image: &image::DynamicImage) -> LeafTexture {
        let size = image.width().max(image.height()).clamp(1, MAX_SIZE);
        LeafTexture {
            size,
            alpha: vec![255; (size * size) as usize],
            colour: None,
        }
    }

    /// This mask with `image`'s colours, resampled (nearest texel) onto its texels.
    pub fn with_colour(mut self, image: &image::DynamicImage) -> LeafTexture {
        let rgb = image.to_rgb8();
        let (w, h) = (rgb.width().max(1) as u64, rgb.height().max(1) as u64);
        let n = self.size as u64;
        let mut colour = Vec::with_capacity((n * n) as usize);
        for y in 0..n {
            for x in 0..n {
                let (sx, sy) = ((x * w / n) as u32, (y * h / n) as u32);
                colour.push(rgb.get_pixel_checked(sx, sy).map_or([0; 3], |p| p.0));
            }
        }
        self.colour = Some(colour);
        self
    }

    /// What multiplies a texel's linear colour into the factor of the species' reflectance and
    /// transmittance there: `1 / mean colour` over the opaque texels (per channel; 0 where that
    /// mean is 0), so that the texture gives the pattern and the species' optics its mean — the
    /// light exchange, which sees a leaf as one element, keeps the species' own ρ and τ.
    /// `None` without colour.
    pub fn colour_scale(&self) -> Option<[f32; 3]> {
        let colour = self.colour.as_ref()?;
        let (mut sum, mut n) = ([0.0f64; 3], 0usize);
        for (c, &a) in colour.iter().zip(&self.alpha) {
            if a >= 128 {
                for k in 0..3 {
                    sum[k] += crate::display::srgb_decode(c[k] as f32 / 255.0) as f64;
                }
                n += 1;
            }
        }
        Some(sum.map(|s| {
            let mean = s / n.max(1) as f64;
            if mean > 0.0 {
                (1.0 / mean) as f32
            } else {
                0.0
            }
        }))
    }

    /// The factor of the species' optics at `(u, v)` (nearest texel, as [`Self::opaque`]): the
    /// texel's linear colour times [`Self::colour_scale`]; 1 without colour. `scale` is
    /// `self.colour_scale()`, passed in so that a caller computes it once.
    pub fn tint(&self, u: f32, v: f32, scale: [f32; 3]) -> [f32; 3] {
        let Some(colour) = &self.colour else {
            return [1.0; 3];
        };
        if self.size == 0 {
            return [1.0; 3];
        }
        let i = self.texel_coord(v) * self.size as usize + self.texel_coord(u);
        let c = colour.get(i).copied().unwrap_or([0; 3]);
        [0, 1, 2].map(|k| crate::display::srgb_decode(c[k] as f32 / 255.0) * scale[k])
    }

    /// The same mask on `size × size` texels (nearest texel): exact when `size` is a multiple of
    /// `self.size` (each texel repeated), within one source texel of its edges otherwise.
    pub fn resampled(&self, size: u32) -> LeafTexture {
        if size == self.size || self.size == 0 {
            return self.clone();
        }
        let (n, m) = (size as usize, self.size as usize);
        let source = |x: usize, y: usize| (y * m / n) * m + x * m / n;
        let mut alpha = vec![0u8; n * n];
        for y in 0..n {
            for x in 0..n {
                alpha[y * n + x] = self.alpha[source(x, y)];
            }
        }
        let colour = self.colour.as_ref().map(|c| {
            (0..n * n)
                .map(|i| c[source(i % n, i / n)])
                .collect::<Vec<_>>()
        });
        LeafTexture {
            size,
            alpha,
            colour,
        }
    }

    /// The opaque fraction of a triangle with texture coordinates `uv`, and the barycentric
    /// coordinates of its opaque part's centroid (the triangle's centroid when none of it is
    /// opaque), exactly: the triangle is clipped (in uv) against every texel it overlaps, and
    /// the opaque texels' pieces are summed — the region [`Self::opaque`] (the renderers'
    /// nearest-texel test, coordinates clamped to the edge texels) calls opaque.
    pub fn triangle_coverage(&self, uv: [[f32; 2]; 3]) -> (f64, [f64; 3]) {
        let p = uv.map(|q| [q[0] as f64, q[1] as f64]);
        let [a, b, c] = p;
        let (e1, e2) = ([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]);
        let det = e1[0] * e2[1] - e2[0] * e1[1];
        let total = 0.5 * det.abs();
        let centre = [1.0 / 3.0; 3];
        if self.size == 0 || !p.iter().flatten().all(|x| x.is_finite()) {
            return (0.0, centre);
        }
        if total <= 1e-300 {
            let u = (a[0] + b[0] + c[0]) / 3.0;
            let v = (a[1] + b[1] + c[1]) / 3.0;
            return (self.opaque(u as f32, v as f32) as u8 as f64, centre);
        }
        let n = self.size as usize;
        let s = n as f64;
        // The texel range the triangle overlaps (outside [0, 1] the edge texels, clamped).
        let range = |k: usize| {
            let lo = p.iter().map(|q| q[k]).fold(f64::INFINITY, f64::min);
            let hi = p.iter().map(|q| q[k]).fold(f64::NEG_INFINITY, f64::max);
            let at = |x: f64| ((x * s).floor().max(0.0) as usize).min(n - 1);
            at(lo)..=at(hi)
        };
        // Texel i's interval along an axis; the edge texels reach out to infinity (clamping).
        let bounds = |i: usize| {
            let lo = if i == 0 {
                f64::NEG_INFINITY
            } else {
                i as f64 / s
            };
            let hi = if i + 1 == n {
                f64::INFINITY
            } else {
                (i + 1) as f64 / s
            };
            (lo, hi)
        };
        let (mut area, mut moment) = (0.0f64, [0.0f64; 2]);
        let triangle = p.to_vec();
        for y in range(1) {
            let (v0, v1) = bounds(y);
            let strip = clip(&clip(&triangle, 1, v0, true), 1, v1, false);
            if strip.len() < 3 {
                continue;
            }
            for x in range(0) {
                if self.alpha[y * n + x] < 128 {
                    continue;
                }
                let (u0, u1) = bounds(x);
                let piece = clip(&clip(&strip, 0, u0, true), 0, u1, false);
                let (a_piece, m) = polygon_moments(&piece);
                area += a_piece;
                moment[0] += m[0];
                moment[1] += m[1];
            }
        }
        if area <= 0.0 {
            return (0.0, centre);
        }
        // The opaque centroid in uv, then in barycentric coordinates of the triangle.
        let q = [moment[0] / area - a[0], moment[1] / area - a[1]];
        let l1 = (q[0] * e2[1] - e2[0] * q[1]) / det;
        let l2 = (e1[0] * q[1] - q[0] * e1[1]) / det;
        ((area / total).min(1.0), [1.0 - l1 - l2, l1, l2])
    }
}

/// The part of a convex polygon on one side of the line `coordinate[axis] = at`: above it
/// (`keep_above`) or below it (Sutherland–Hodgman); an infinite `at` keeps everything.
fn clip(poly: &[[f64; 2]], axis: usize, at: f64, keep_above: bool) -> Vec<[f64; 2]> {
    if at.is_infinite() {
        return poly.to_vec();
    }
    let inside = |q: &[f64; 2]| {
        if keep_above {
            q[axis] >= at
        } else {
            q[axis] <= at
        }
    };
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (i, cur) in poly.iter().enumerate() {
        let prev = &poly[(i + poly.len() - 1) % poly.len()];
        let (ci, pi) = (inside(cur), inside(prev));
        if ci != pi {
            let t = (at - prev[axis]) / (cur[axis] - prev[axis]);
            out.push([
                prev[0] + t * (cur[0] - prev[0]),
                prev[1] + t * (cur[1] - prev[1]),
            ]);
        }
        if ci {
            out.push(*cur);
        }
    }
    out
}

/// A simple polygon's area and first moments (`area × centroid`), by the shoelace formula.
fn polygon_moments(poly: &[[f64; 2]]) -> (f64, [f64; 2]) {
    if poly.len() < 3 {
        return (0.0, [0.0; 2]);
    }
    let (mut a2, mut mx, mut my) = (0.0, 0.0, 0.0);
    for (i, p) in poly.iter().enumerate() {
        let q = &poly[(i + 1) % poly.len()];
        let cross = p[0] * q[1] - q[0] * p[1];
        a2 += cross;
        mx += (p[0] + q[0]) * cross;
        my += (p[1] + q[1]) * cross;
    }
    let sign = a2.signum();
    (0.5 * a2.abs(), [sign * mx / 6.0, sign * my / 6.0])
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

    /// An image's alpha (or luminance) becomes the mask its cutoff says, with row 0 the top.
    #[test]
    fn an_image_becomes_its_mask() {
        let mut img = image::RgbaImage::new(4, 2);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgba([
                255,
                255,
                255,
                [0, 100, 128, 255][x as usize] / (y as u8 + 1),
            ]);
        }
        let dynamic = image::DynamicImage::ImageRgba8(img);
        let t = LeafTexture::from_image(&dynamic, AlphaSource::Alpha, 0.5).unwrap();
        assert_eq!(t.size, 4);
        // Rows 0–1 from image row 0, rows 2–3 from image row 1 (alpha halved).
        assert_eq!(&t.alpha[0..4], &[0, 0, 255, 255]);
        assert_eq!(&t.alpha[8..12], &[0, 0, 0, 0]);
        let low = LeafTexture::from_image(&dynamic, AlphaSource::Alpha, 0.2).unwrap();
        assert_eq!(&low.alpha[8..12], &[0, 0, 255, 255]);
        let grey = image::DynamicImage::ImageLuma8(image::GrayImage::from_fn(2, 2, |x, _| {
            image::Luma([if x == 0 { 0 } else { 200 }])
        }));
        assert!(LeafTexture::from_image(&grey, AlphaSource::Alpha, 0.5).is_none());
        let t = LeafTexture::from_image(&grey, AlphaSource::AlphaOrLuminance, 0.5).unwrap();
        assert_eq!(t.alpha, vec![0, 255, 0, 255]);
    }

    /// Resampling by a whole factor keeps every texel's test; the coverage of a triangle is the
    /// opaque fraction of its footprint.
    #[test]
    fn resampling_and_triangle_coverage() {
        let t = LeafTexture::generate();
        let big = t.resampled(512);
        for (u, v) in [
            (0.5, 0.4),
            (0.31, 0.77),
            (0.02, 0.5),
            (0.5, 0.01),
            (0.9, 0.99),
        ] {
            assert_eq!(t.opaque(u, v), big.opaque(u, v), "({u}, {v})");
        }
        // The two triangles of the unit square cover exactly the texture's coverage.
        let (f1, _) = t.triangle_coverage([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]);
        let (f2, _) = t.triangle_coverage([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
        let whole = 0.5 * (f1 + f2);
        assert!(
            (whole - t.coverage() as f64).abs() < 1e-6,
            "{whole} vs {}",
            t.coverage()
        );
        // Left half opaque: a triangle over the square is half opaque, its opaque centroid left.
        let half = LeafTexture {
            size: 2,
            alpha: vec![255, 0, 255, 0],
            colour: None,
        };
        let (f, bary) = half.triangle_coverage([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
        // The part of the triangle u + v ≤ 1 with u < ½ is ¾ of it.
        assert!((f - 0.75).abs() < 1e-12, "{f}");
        let u = bary[1]; // u of the opaque centroid (b = (1, 0))
        assert!(u < 0.25, "{u}");
    }

    /// A colour texture's tint averages to 1 over the opaque texels (the species' optics are the
    /// mean), follows the texels, and is resampled with the mask.
    #[test]
    fn colour_tints_average_to_one_over_the_opaque_texels() {
        let img = image::DynamicImage::ImageRgba8(image::RgbaImage::from_fn(4, 4, |x, y| {
            let alpha = if y < 3 { 255 } else { 0 };
            image::Rgba(if x < 2 {
                [200, 50, 0, alpha]
            } else {
                [100, 150, 255, alpha]
            })
        }));
        let t = LeafTexture::from_image(&img, AlphaSource::Alpha, 0.5)
            .unwrap()
            .with_colour(&img);
        let scale = t.colour_scale().unwrap();
        let mut mean = [0.0f32; 3];
        let mut n = 0;
        for y in 0..4 {
            for x in 0..4 {
                let (u, v) = ((x as f32 + 0.5) / 4.0, (y as f32 + 0.5) / 4.0);
                if t.opaque(u, v) {
                    let c = t.tint(u, v, scale);
                    for k in 0..3 {
                        mean[k] += c[k];
                    }
                    n += 1;
                }
            }
        }
        assert_eq!(n, 12);
        // Blue is 0 on the left half: its mean is the right half's, over half the texels.
        for (k, m) in mean.iter().enumerate() {
            assert!(
                (m / n as f32 - 1.0).abs() < 1e-5,
                "channel {k}: {}",
                m / n as f32
            );
        }
        let left = t.tint(0.1, 0.1, scale);
        assert!(left[0] > 1.0 && left[2] == 0.0, "{left:?}");
        let big = t.resampled(8);
        assert_eq!(big.tint(0.1, 0.1, scale), left);
        assert_eq!(big.colour_scale(), t.colour_scale());
        assert_eq!(LeafTexture::generate().tint(0.5, 0.5, [3.0; 3]), [1.0; 3]);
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
