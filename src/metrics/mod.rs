//! Image metrics of docs/metrics.md, the error heat map, and an EXR reader.
//!
//! Both images of a comparison go through the same display transform before RMSE and SSIM:
//! multiplied by one exposure `e = 0.18 / mean luminance(B)` — `B` the reference, luminance
//! `0.2126 R + 0.7152 G + 0.0722 B` of the linear radiance; `e = 1` when that mean is zero or not
//! finite —, clamped to [0, 1], sRGB-encoded ([`srgb_encode`]). Then
//! - `rmse`: root mean square of the difference over all pixels and all three channels;
//! - `ssim`: Wang et al. 2004 SSIM of the luma `Y' = 0.2126 R' + 0.7152 G' + 0.0722 B'` of the
//!   encoded images, exactly as scikit-image's
//!   `structural_similarity(a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
//!   data_range=1)`: separable Gaussian window σ = 1.5 truncated at 3.5σ (11 taps, normalised),
//!   borders extended by reflection (`d c b a | a b c d`, scipy's `reflect`), population
//!   (co)variances, `C1 = (0.01)²`, `C2 = (0.03)²`, and the mean of the SSIM map over the pixels
//!   at least 5 from every border;
//! - `relative_rmse`: on the linear radiance, no exposure,
//!   `sqrt(mean((a − b)²)) / sqrt(mean(b²))` over all pixels and channels (0 when both are zero
//!   everywhere, +∞ when only `b` is);
//! - `mean_ratio`: the mean luminance of `a` over that of `b`, on the linear radiance — a bias
//!   (too bright above 1, too dark below) that RMSE and SSIM do not show by their sign (1 when
//!   both are zero everywhere, +∞ when only `b` is).

use glam::Vec3;
use std::path::Path;

/// Exposure target: the reference's mean luminance is mapped to this (middle grey).
pub const MIDDLE_GREY: f64 = 0.18;
/// SSIM constants (Wang et al. 2004) and window.
pub const SSIM_K1: f64 = 0.01;
pub const SSIM_K2: f64 = 0.03;
pub const SSIM_SIGMA: f64 = 1.5;
/// Window radius: `int(3.5 σ + 0.5)` = 5, an 11 × 11 window.
pub const SSIM_RADIUS: usize = 5;
/// Error that saturates the heat map: see [`error_heatmap`].
pub const DEFAULT_HEATMAP_MAX: f32 = 0.25;

/// The figures of one comparison (see the module documentation for the definitions).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Metrics {
    pub rmse: f64,
    pub ssim: f64,
    pub relative_rmse: f64,
    pub mean_ratio: f64,
    /// The exposure applied to both images before RMSE and SSIM.
    pub exposure: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    #[error("the images differ in size: {a_width}×{a_height} and {b_width}×{b_height}")]
    SizeMismatch {
        a_width: u32,
        a_height: u32,
        b_width: u32,
        b_height: u32,
    },
    #[error("{which}: {len} pixels for a {width}×{height} image")]
    BadLength {
        which: &'static str,
        len: usize,
        width: u32,
        height: u32,
    },
    #[error("the images are {width}×{height}: SSIM needs at least 11×11 pixels")]
    TooSmall { width: u32, height: u32 },
    #[error("{which}: pixel ({x}, {y}) is not finite: {value}")]
    NonFinite {
        which: &'static str,
        x: u32,
        y: u32,
        value: String,
    },
    #[error("{file}: {message}")]
    Read { file: String, message: String },
}

/// Luminance of a linear RGB pixel (Rec. 709 weights).
fn luminance(p: &Vec3) -> f64 {
    0.2126 * p.x as f64 + 0.7152 * p.y as f64 + 0.0722 * p.z as f64
}

/// Mean luminance of linear RGB pixels.
pub fn mean_luminance(img: &[Vec3]) -> f64 {
    if img.is_empty() {
        return 0.0;
    }
    img.iter().map(luminance).sum::<f64>() / img.len() as f64
}

/// `sqrt(diff2 / ref2)`: 0 when both are 0, +∞ when only the reference's is.
fn relative_rmse_of(diff2: f64, ref2: f64) -> f64 {
    if ref2 > 0.0 {
        (diff2 / ref2).sqrt()
    } else if diff2 > 0.0 {
        f64::INFINITY
    } else {
        0.0
    }
}

/// `a / b` of two mean luminances: 1 when both are 0, +∞ when only the reference's is.
fn mean_ratio_of(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else if a > 0.0 {
        f64::INFINITY
    } else {
        1.0
    }
}

/// The exposure [`compare`] applies: `0.18 / mean luminance(reference)`, 1 when that mean is not
/// positive and finite.
pub fn exposure_for(reference: &[Vec3]) -> f64 {
    let m = mean_luminance(reference);
    let e = MIDDLE_GREY / m;
    if m > 0.0 && e.is_finite() {
        e
    } else {
        1.0
    }
}

pub use crate::display::{srgb_decode, srgb_encode};

/// `exposure · radiance`, clamped to [0, 1], sRGB-encoded: the display values the metrics compare.
pub fn display(img: &[Vec3], exposure: f64) -> Vec<[f64; 3]> {
    img.iter()
        .map(|p| {
            let f = |c: f32| srgb_encode((c as f64 * exposure).clamp(0.0, 1.0));
            [f(p.x), f(p.y), f(p.z)]
        })
        .collect()
}

/// Compares `a` with the reference `b` (both linear RGB, row-major, `width × height`).
pub fn compare(a: &[Vec3], b: &[Vec3], width: u32, height: u32) -> Result<Metrics, MetricsError> {
    check(a, "image A", width, height)?;
    check(b, "image B (the reference)", width, height)?;
    if (width as usize) <= 2 * SSIM_RADIUS || (height as usize) <= 2 * SSIM_RADIUS {
        return Err(MetricsError::TooSmall { width, height });
    }
    let exposure = exposure_for(b);
    let da = display(a, exposure);
    let db = display(b, exposure);
    let n = (da.len() * 3) as f64;
    let se: f64 = da
        .iter()
        .zip(&db)
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>())
        .sum();
    let rmse = (se / n).sqrt();
    let luma = |d: &[[f64; 3]]| -> Vec<f64> {
        d.iter()
            .map(|p| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2])
            .collect()
    };
    let ssim = ssim(&luma(&da), &luma(&db), width as usize, height as usize);
    let (mut diff2, mut ref2) = (0.0f64, 0.0f64);
    for (p, q) in a.iter().zip(b) {
        for k in 0..3 {
            let (x, y) = (p[k] as f64, q[k] as f64);
            diff2 += (x - y).powi(2);
            ref2 += y * y;
        }
    }
    let relative_rmse = relative_rmse_of(diff2, ref2);
    let mean_ratio = mean_ratio_of(mean_luminance(a), mean_luminance(b));
    Ok(Metrics {
        rmse,
        ssim,
        relative_rmse,
        mean_ratio,
        exposure,
    })
}

/// The surface classes of a class image (`sylva reference --classes`): its channels, in order.
pub const CLASSES: [&str; 3] = ["leaves", "bark", "ground"];

/// One surface class's figures (docs/metrics.md "Per surface class").
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ClassFigures {
    /// The class's share of the image: the mean over the pixels of its fraction.
    pub coverage: f64,
    /// `Σ w Y(a) / Σ w Y(b)`, `w` the class's fraction of each pixel, `Y` luminance.
    pub mean_ratio: f64,
    /// `sqrt(Σ w |a − b|² / Σ w |b|²)` over the RGB channels.
    pub relative_rmse: f64,
}

/// Figures of `a` against the reference `b` per surface class, each pixel weighted by its
/// fraction of the class in `classes` (channel k: class [`CLASSES`]`[k]`; all three images
/// `width × height`). A mixed pixel counts for each class by its fraction: at the edges between
/// classes the figures mix the classes' light.
pub fn class_figures(
    a: &[Vec3],
    b: &[Vec3],
    classes: &[Vec3],
    width: u32,
    height: u32,
) -> Result<[ClassFigures; 3], MetricsError> {
    check(a, "image A", width, height)?;
    check(b, "image B (the reference)", width, height)?;
    check(classes, "the class image", width, height)?;
    let n = classes.len().max(1) as f64;
    Ok([0, 1, 2].map(|k| {
        let (mut w_sum, mut ya, mut yb, mut d2, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for ((p, q), c) in a.iter().zip(b).zip(classes) {
            let w = c[k] as f64;
            w_sum += w;
            ya += w * luminance(p);
            yb += w * luminance(q);
            d2 += w * (*p - *q).as_dvec3().length_squared();
            b2 += w * q.as_dvec3().length_squared();
        }
        ClassFigures {
            coverage: w_sum / n,
            mean_ratio: mean_ratio_of(ya, yb),
            relative_rmse: relative_rmse_of(d2, b2),
        }
    }))
}

fn check(img: &[Vec3], which: &'static str, width: u32, height: u32) -> Result<(), MetricsError> {
    if img.len() != width as usize * height as usize {
        return Err(MetricsError::BadLength {
            which,
            len: img.len(),
            width,
            height,
        });
    }
    if let Some(i) = img.iter().position(|p| !p.is_finite()) {
        let p = img[i];
        return Err(MetricsError::NonFinite {
            which,
            x: (i % width as usize) as u32,
            y: (i / width as usize) as u32,
            value: format!("[{}, {}, {}]", p.x, p.y, p.z),
        });
    }
    Ok(())
}

/// Mean SSIM of two single-channel images with values in [0, 1] (data range 1), as
/// scikit-image's `structural_similarity(x, y, gaussian_weights=True, sigma=1.5,
/// use_sample_covariance=False, data_range=1)`. Both dimensions must exceed 10 (panics otherwise,
/// as on images of different sizes: [`compare`] checks both first).
pub fn ssim(x: &[f64], y: &[f64], width: usize, height: usize) -> f64 {
    assert_eq!(x.len(), width * height);
    assert_eq!(y.len(), width * height);
    assert!(width > 2 * SSIM_RADIUS && height > 2 * SSIM_RADIUS);
    let kernel = gaussian_kernel();
    let blur = |img: &[f64]| separable_filter(img, width, height, &kernel);
    let xx: Vec<f64> = x.iter().map(|v| v * v).collect();
    let yy: Vec<f64> = y.iter().map(|v| v * v).collect();
    let xy: Vec<f64> = x.iter().zip(y).map(|(a, b)| a * b).collect();
    let (ux, uy) = (blur(x), blur(y));
    let (uxx, uyy, uxy) = (blur(&xx), blur(&yy), blur(&xy));
    let c1 = SSIM_K1 * SSIM_K1;
    let c2 = SSIM_K2 * SSIM_K2;
    let r = SSIM_RADIUS;
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for j in r..height - r {
        for i in r..width - r {
            let k = j * width + i;
            let (mx, my) = (ux[k], uy[k]);
            let vx = uxx[k] - mx * mx;
            let vy = uyy[k] - my * my;
            let vxy = uxy[k] - mx * my;
            let s = ((2.0 * mx * my + c1) * (2.0 * vxy + c2))
                / ((mx * mx + my * my + c1) * (vx + vy + c2));
            sum += s;
            count += 1;
        }
    }
    sum / count as f64
}

/// The normalised 11-tap Gaussian of σ = 1.5 (scipy's `_gaussian_kernel1d`).
fn gaussian_kernel() -> Vec<f64> {
    let r = SSIM_RADIUS as i64;
    let w: Vec<f64> = (-r..=r)
        .map(|x| (-0.5 * (x * x) as f64 / (SSIM_SIGMA * SSIM_SIGMA)).exp())
        .collect();
    let s: f64 = w.iter().sum();
    w.into_iter().map(|v| v / s).collect()
}

/// scipy's `reflect` boundary: `d c b a | a b c d | d c b a`.
fn reflect(i: i64, n: i64) -> usize {
    let period = 2 * n;
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - 1 - m }) as usize
}

/// Correlates with `kernel` along rows, then along columns (scipy's axis order is irrelevant:
/// the two passes commute up to rounding).
fn separable_filter(img: &[f64], width: usize, height: usize, kernel: &[f64]) -> Vec<f64> {
    let r = (kernel.len() / 2) as i64;
    let mut tmp = vec![0.0f64; img.len()];
    for j in 0..height {
        let row = &img[j * width..(j + 1) * width];
        for i in 0..width {
            let mut s = 0.0;
            for (t, w) in kernel.iter().enumerate() {
                s += w * row[reflect(i as i64 + t as i64 - r, width as i64)];
            }
            tmp[j * width + i] = s;
        }
    }
    let mut out = vec![0.0f64; img.len()];
    for j in 0..height {
        for i in 0..width {
            let mut s = 0.0;
            for (t, w) in kernel.iter().enumerate() {
                s += w * tmp[reflect(j as i64 + t as i64 - r, height as i64) * width + i];
            }
            out[j * width + i] = s;
        }
    }
    out
}

/// Matplotlib's `inferno` colormap sampled at 17 evenly spaced points (perceptually uniform,
/// black to yellow), interpolated linearly between them.
const INFERNO: [[f32; 3]; 17] = [
    [0.001462, 0.000466, 0.013866],
    [0.042253, 0.028139, 0.141141],
    [0.129285, 0.047293, 0.290788],
    [0.238273, 0.036621, 0.396353],
    [0.341500, 0.062325, 0.429425],
    [0.441207, 0.099338, 0.431594],
    [0.540920, 0.134729, 0.415123],
    [0.640135, 0.171438, 0.381065],
    [0.735683, 0.215906, 0.330245],
    [0.822386, 0.275197, 0.266085],
    [0.894305, 0.353399, 0.193584],
    [0.946965, 0.449191, 0.115272],
    [0.978422, 0.557937, 0.034931],
    [0.987874, 0.675267, 0.065257],
    [0.974638, 0.797692, 0.206332],
    [0.947594, 0.917399, 0.410665],
    [0.988362, 0.998364, 0.644924],
];

/// The heat map colour (sRGB-encoded, as stored in a PNG) of `t` ∈ [0, 1] (clamped).
pub fn inferno(t: f32) -> [u8; 3] {
    let t = if t.is_nan() { 1.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (INFERNO.len() - 1) as f32;
    let i = (x as usize).min(INFERNO.len() - 2);
    let f = x - i as f32;
    let (a, b) = (INFERNO[i], INFERNO[i + 1]);
    std::array::from_fn(|k| {
        ((a[k] + (b[k] - a[k]) * f) * 255.0)
            .round()
            .clamp(0.0, 255.0) as u8
    })
}

/// False-colour per-pixel error of `a` against the reference `b` (the thesis's Figure 5-2, third
/// column), RGBA8 row-major, row 0 at the top, alpha 255.
///
/// A pixel's error is the RMS over its three channels of the difference of the display values
/// [`compare`] uses (same exposure, clamp and sRGB encoding), so that the image's mean square is
/// the square of the `rmse` metric. It is shown through [`inferno`] on a linear scale from 0
/// (black) to `max_error` (pale yellow, and anything above); `None` means
/// [`DEFAULT_HEATMAP_MAX`] = 0.25. The scale is fixed, not fitted to the image, so that heat maps
/// of different approximations compare directly.
pub fn error_heatmap(
    a: &[Vec3],
    b: &[Vec3],
    width: u32,
    height: u32,
    max_error: Option<f32>,
) -> Result<Vec<u8>, MetricsError> {
    check(a, "image A", width, height)?;
    check(b, "image B (the reference)", width, height)?;
    let max = max_error
        .filter(|m| *m > 0.0 && m.is_finite())
        .unwrap_or(DEFAULT_HEATMAP_MAX);
    let exposure = exposure_for(b);
    let (da, db) = (display(a, exposure), display(b, exposure));
    let mut out = Vec::with_capacity(da.len() * 4);
    for (p, q) in da.iter().zip(&db) {
        let e = ((0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>() / 3.0).sqrt() as f32;
        let [r, g, b] = inferno(e / max);
        out.extend_from_slice(&[r, g, b, 255]);
    }
    Ok(out)
}

/// Reads an image as linear RGB: EXR (or any float format) as is, 8/16-bit formats sRGB-decoded.
/// Returns `(width, height, pixels)`, row-major, row 0 at the top; errors name the file.
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<Vec3>), MetricsError> {
    let file = path.display().to_string();
    let fail = |message: String| MetricsError::Read {
        file: file.clone(),
        message,
    };
    if !path.exists() {
        return Err(fail("file not found".to_string()));
    }
    let img = image::open(path).map_err(|e| fail(format!("cannot read the image: {e}")))?;
    let linear = matches!(
        img.color(),
        image::ColorType::Rgb32F | image::ColorType::Rgba32F
    );
    let rgb = img.into_rgb32f();
    let (w, h) = rgb.dimensions();
    let pixels = rgb
        .pixels()
        .map(|p| {
            let v = Vec3::from(p.0);
            if linear {
                v
            } else {
                v.map(srgb_decode)
            }
        })
        .collect();
    Ok((w, h, pixels))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_figures_weigh_each_pixel_by_its_class_fraction() {
        // 12 × 12: the top half leaves, the bottom half ground, one column half bark half ground;
        // A is the reference with the leaves 0.8× and the ground 1.25×.
        let (w, h) = (12u32, 12u32);
        let mut b = Vec::new();
        let mut a = Vec::new();
        let mut c = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let v = Vec3::new(0.2, 0.3, 0.1) * (1.0 + x as f32 * 0.1);
                let class = match (y < h / 2, x == 0) {
                    (true, _) => Vec3::X,
                    (false, false) => Vec3::Z,
                    (false, true) => Vec3::new(0.0, 0.5, 0.5),
                };
                b.push(v);
                c.push(class);
                a.push(v * (0.8 * class.x + 1.25 * (class.y + class.z)));
            }
        }
        let [leaves, bark, ground] = class_figures(&a, &b, &c, w, h).unwrap();
        assert!((leaves.coverage - 0.5).abs() < 1e-12);
        assert!((bark.coverage - 3.0 / 144.0).abs() < 1e-12);
        assert!((leaves.mean_ratio - 0.8).abs() < 1e-6, "{leaves:?}");
        assert!((ground.mean_ratio - 1.25).abs() < 1e-6, "{ground:?}");
        assert!((bark.mean_ratio - 1.25).abs() < 1e-6, "{bark:?}");
        assert!((leaves.relative_rmse - 0.2).abs() < 1e-6, "{leaves:?}");
        // A class no pixel holds compares as equal; a size mismatch is an error.
        let none = class_figures(&a, &b, &vec![Vec3::X; 144], w, h).unwrap();
        assert_eq!(
            (none[1].coverage, none[1].mean_ratio, none[1].relative_rmse),
            (0.0, 1.0, 0.0)
        );
        assert!(class_figures(&a, &b, &c[1..], w, h).is_err());
    }

    #[test]
    fn kernel_is_normalised_and_matches_scipy() {
        let k = gaussian_kernel();
        assert_eq!(k.len(), 11);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // scipy.ndimage._filters._gaussian_kernel1d(1.5, 0, 5)[5]
        assert!((k[5] - 0.266_011_724_861_281_7).abs() < 1e-12, "{}", k[5]);
    }

    #[test]
    fn reflect_is_scipy_reflect() {
        let n = 4;
        let got: Vec<usize> = (-5..9).map(|i| reflect(i, n)).collect();
        assert_eq!(got, vec![3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]);
    }

    #[test]
    fn exposure_guards_a_black_reference() {
        assert_eq!(exposure_for(&[Vec3::ZERO; 4]), 1.0);
        assert_eq!(exposure_for(&[]), 1.0);
        let e = exposure_for(&[Vec3::splat(0.36); 4]);
        assert!((e - 0.5).abs() < 1e-6);
    }

    #[test]
    fn srgb_round_trip() {
        for c in [0.0f32, 0.001, 0.2, 0.5, 1.0] {
            let e = srgb_encode(c as f64) as f32;
            assert!((srgb_decode(e) - c).abs() < 1e-5);
        }
    }

    #[test]
    fn colormap_ends() {
        assert_eq!(inferno(0.0), [0, 0, 4]);
        assert_eq!(inferno(1.0), [252, 255, 164]);
        assert_eq!(inferno(2.0), inferno(1.0));
    }
}
