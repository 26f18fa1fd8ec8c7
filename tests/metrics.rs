//! `compare` (docs/metrics.md), the error heat map and the EXR reader (issue 4): an image
//! against itself is RMSE 0, SSIM 1; a fixed pair of small images matches scikit-image's SSIM and
//! numpy's RMSE / relative RMSE (`tests/data/metrics/pair.json`, written once by
//! `tools/ssim_expected.py`); the metrics are scale-free; bad input is an error, not a panic.

use glam::Vec3;
use std::path::{Path, PathBuf};
use sylva::metrics::{self, compare, error_heatmap, read_exr, MetricsError};

struct Pair {
    width: u32,
    height: u32,
    a: Vec<Vec3>,
    b: Vec<Vec3>,
    json: serde_json::Value,
}

fn pair() -> Pair {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/metrics/pair.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let img = |key: &str| -> Vec<Vec3> {
        let v: Vec<f32> = json[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();
        v.chunks_exact(3).map(Vec3::from_slice).collect()
    };
    Pair {
        width: json["width"].as_u64().unwrap() as u32,
        height: json["height"].as_u64().unwrap() as u32,
        a: img("a"),
        b: img("b"),
        json,
    }
}

#[test]
fn image_against_itself_is_rmse_0_and_ssim_1() {
    let p = pair();
    for img in [&p.a, &p.b] {
        let m = compare(img, img, p.width, p.height).unwrap();
        assert_eq!((m.rmse, m.ssim, m.relative_rmse), (0.0, 1.0, 0.0), "{m:?}");
    }
    // A black image: the exposure guard (e = 1) keeps everything finite.
    let black = vec![Vec3::ZERO; (p.width * p.height) as usize];
    let m = compare(&black, &black, p.width, p.height).unwrap();
    assert_eq!(
        (m.rmse, m.ssim, m.relative_rmse, m.exposure),
        (0.0, 1.0, 0.0, 1.0)
    );
    // Against a black reference, a lit image has an infinite relative RMSE, finite RMSE/SSIM.
    let m = compare(&p.a, &black, p.width, p.height).unwrap();
    assert!(m.rmse > 0.0 && m.rmse.is_finite() && m.ssim.is_finite() && m.ssim < 1.0);
    assert_eq!(m.relative_rmse, f64::INFINITY);
}

#[test]
fn matches_scikit_image_on_a_fixed_pair() {
    let p = pair();
    let m = compare(&p.a, &p.b, p.width, p.height).unwrap();
    let want = |k: &str| p.json[k].as_f64().unwrap();
    println!(
        "sylva: {m:?}\nexpected (scikit-image {}): exposure {}, rmse {}, ssim {}, relative_rmse {}",
        p.json["scikit_image"],
        want("exposure"),
        want("rmse"),
        want("ssim"),
        want("relative_rmse")
    );
    // Both sides compute in f64 from the same f32 pixels: they agree to rounding.
    assert!((m.exposure - want("exposure")).abs() < 1e-9 * want("exposure"));
    assert!((m.rmse - want("rmse")).abs() < 1e-9, "rmse {}", m.rmse);
    assert!((m.ssim - want("ssim")).abs() < 1e-9, "ssim {}", m.ssim);
    assert!((m.relative_rmse - want("relative_rmse")).abs() < 1e-9);
    // The pair is a real test: far from identical.
    assert!(m.ssim < 0.9 && m.rmse > 0.01);
}

#[test]
fn metrics_are_scale_free() {
    let p = pair();
    let m = compare(&p.a, &p.b, p.width, p.height).unwrap();
    for k in [1e-5f32, 0.37, 1e5] {
        let sa: Vec<Vec3> = p.a.iter().map(|v| *v * k).collect();
        let sb: Vec<Vec3> = p.b.iter().map(|v| *v * k).collect();
        let s = compare(&sa, &sb, p.width, p.height).unwrap();
        assert!((s.rmse - m.rmse).abs() < 1e-5, "×{k}: {s:?} vs {m:?}");
        assert!((s.ssim - m.ssim).abs() < 1e-5, "×{k}: {s:?} vs {m:?}");
        assert!((s.relative_rmse - m.relative_rmse).abs() < 1e-5);
        assert!((s.mean_ratio - m.mean_ratio).abs() < 1e-5);
    }
}

/// The mean ratio is the luminance-weighted mean of A over B's: A = c·B reads c, whatever the
/// image; a pixel's channels weigh by the luminance coefficients; the black cases are 1 and +∞.
#[test]
fn the_mean_ratio_is_the_mean_luminance_of_a_over_b() {
    let p = pair();
    let mean = |img: &[Vec3]| {
        img.iter()
            .map(|v| 0.2126 * v.x as f64 + 0.7152 * v.y as f64 + 0.0722 * v.z as f64)
            .sum::<f64>()
    };
    let m = compare(&p.a, &p.b, p.width, p.height).unwrap();
    let want = mean(&p.a) / mean(&p.b);
    assert!(
        (m.mean_ratio - want).abs() < 1e-9 * want,
        "{} vs {want}",
        m.mean_ratio
    );
    for c in [0.5f32, 1.0, 1.25] {
        let a: Vec<Vec3> = p.b.iter().map(|v| *v * c).collect();
        let r = compare(&a, &p.b, p.width, p.height).unwrap().mean_ratio;
        assert!((r - c as f64).abs() < 1e-6, "×{c}: {r}");
    }
    // Only the green channel brighter: the ratio moves by green's luminance share.
    let flat = vec![Vec3::ONE; (p.width * p.height) as usize];
    let green: Vec<Vec3> = flat.iter().map(|_| Vec3::new(1.0, 2.0, 1.0)).collect();
    let r = compare(&green, &flat, p.width, p.height)
        .unwrap()
        .mean_ratio;
    assert!((r - 1.7152).abs() < 1e-6, "{r}");
    let black = vec![Vec3::ZERO; flat.len()];
    assert_eq!(
        compare(&black, &black, p.width, p.height)
            .unwrap()
            .mean_ratio,
        1.0
    );
    assert_eq!(
        compare(&flat, &black, p.width, p.height)
            .unwrap()
            .mean_ratio,
        f64::INFINITY
    );
    assert_eq!(
        compare(&black, &flat, p.width, p.height)
            .unwrap()
            .mean_ratio,
        0.0
    );
}

#[test]
fn bad_input_is_an_error() {
    let p = pair();
    let (w, h) = (p.width, p.height);
    assert!(matches!(
        compare(&p.a, &p.b[1..], w, h),
        Err(MetricsError::BadLength { .. })
    ));
    let mut nan = p.a.clone();
    nan[(3 * w + 7) as usize].y = f32::NAN;
    let err = compare(&nan, &p.b, w, h).unwrap_err();
    assert!(err.to_string().contains("(7, 3)"), "{err}");
    let small = vec![Vec3::ONE; 10 * 10];
    assert!(matches!(
        compare(&small, &small, 10, 10),
        Err(MetricsError::TooSmall { .. })
    ));
    assert!(error_heatmap(&p.a, &p.b[1..], w, h, None).is_err());
}

#[test]
fn heatmap_is_black_where_equal_and_saturates_at_its_scale() {
    let p = pair();
    let (w, h) = (p.width, p.height);
    let same = error_heatmap(&p.b, &p.b, w, h, None).unwrap();
    assert_eq!(same.len(), (w * h * 4) as usize);
    let zero = metrics::inferno(0.0);
    assert!(same
        .chunks_exact(4)
        .all(|c| c[..3] == zero[..] && c[3] == 255));
    // One pixel off by the full range saturates; the rest stays black.
    let mut a = p.b.clone();
    a[5] = Vec3::splat(1e6);
    let mut b = p.b.clone();
    b[5] = Vec3::ZERO;
    let hm = error_heatmap(&a, &b, w, h, Some(0.5)).unwrap();
    assert_eq!(&hm[20..23], &metrics::inferno(1.0)[..]);
    assert_eq!(&hm[0..3], &zero[..]);
    // The colormap is perceptually ordered: its luminance grows with the error.
    let lum = |c: [u8; 3]| 0.2126 * c[0] as f32 + 0.7152 * c[1] as f32 + 0.0722 * c[2] as f32;
    let mut last = -1.0;
    for i in 0..=64 {
        let l = lum(metrics::inferno(i as f32 / 64.0));
        assert!(l > last, "inferno is not monotone in luminance at {i}");
        last = l;
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sylva-metrics-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn exr_reader_round_trips_and_names_the_file() {
    let p = pair();
    let data: Vec<f32> = p.a.iter().flat_map(|v| v.to_array()).collect();
    let img = image::Rgb32FImage::from_raw(p.width, p.height, data).unwrap();
    let path = scratch("pair-a.exr");
    img.save(&path).unwrap();
    let (w, h, pixels) = read_exr(&path).unwrap();
    assert_eq!((w, h), (p.width, p.height));
    assert_eq!(pixels, p.a);
    std::fs::remove_file(&path).ok();

    let missing = scratch("no-such-image.exr");
    let err = read_exr(&missing).unwrap_err().to_string();
    assert!(err.contains("no-such-image.exr"), "{err}");
    let garbage = scratch("garbage.exr");
    std::fs::write(&garbage, b"not an exr").unwrap();
    let err = read_exr(&garbage).unwrap_err().to_string();
    assert!(err.contains("garbage.exr"), "{err}");
    std::fs::remove_file(&garbage).ok();
}
