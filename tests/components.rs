//! The component split and the image's basic algebra on the default forest (issue 2):
//! `total = sun + sky (+ indirect)` per pixel from the EXR components the CLI writes, linearity in
//! `sun.irradiance` from ×2^-17 to ×2^17 (exactly), and bit-for-bit determinism. Small images
//! keep it fast.

mod common;

use common::*;
use glam::Vec3;
use std::path::Path;
use sylva::renderer::{Component, Renderer};

/// The default forest, kept fast on lavapipe: a small image, and σ = 0.25 m instead of 1 m for the
/// indirect term (its cost grows with the neighbours per leaf: ~4100 at σ = 1, ~20 s a frame on
/// lavapipe; ~280 at σ = 0.25, a few seconds). The indirect component stays non-zero and in play.
const FAST: [&str; 3] = ["camera.width=96", "camera.height=72", "indirect.sigma=0.25"];

/// Reads a float EXR as linear RGB.
fn read_exr(path: &Path) -> (u32, u32, Vec<Vec3>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .into_rgb32f();
    let (w, h) = img.dimensions();
    let px = img
        .pixels()
        .map(|p| Vec3::new(p.0[0], p.0[1], p.0[2]))
        .collect();
    (w, h, px)
}

/// `sylva render` of the default forest (validation on) to `out`, one component; fails the test
/// on a non-zero exit, a panic or any validation message on stderr.
fn cli_render(component: &str, out: &Path, extra: &[&str]) {
    let mut cmd = common::sylva_command();
    cmd.arg("render").arg("--out").arg(out);
    cmd.args(["--component", component]);
    for s in FAST.iter().chain(extra) {
        cmd.args(["--set", s]);
    }
    common::run_clean(cmd, &format!("sylva render --component {component}"));
}

/// `|a − b| ≤ rel · max(|a|, floor)` per channel; returns the largest `|a − b| / max(|a|, floor)`.
fn worst_rel(a: &[Vec3], b: &[Vec3], floor: f32) -> (f32, usize) {
    assert_eq!(a.len(), b.len());
    let mut worst = (0.0f32, 0usize);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let e = ((*x - *y).abs() / x.abs().max(Vec3::splat(floor))).max_element();
        if e > worst.0 || !e.is_finite() {
            worst = (e, i);
        }
    }
    worst
}

fn same_bits(a: Vec3, b: Vec3) -> bool {
    (0..3).all(|k| a[k].to_bits() == b[k].to_bits())
}

#[test]
fn total_is_sun_plus_sky_plus_indirect_in_the_exr_components() {
    let dir = temp_dir("components");
    let names = ["total", "sun", "sky", "indirect", "direct"];
    let mut imgs = Vec::new();
    for c in names {
        let out = dir.join(format!("{c}.exr"));
        // An exposure other than 1: EXR is linear radiance, with no exposure (docs/lighting.md "Conventions").
        cli_render(c, &out, &["camera.exposure=4"]);
        let (w, h, px) = read_exr(&out);
        assert_eq!((w, h), (96, 72), "{c}.exr");
        if let Some((i, p)) = first_non_finite(&px) {
            panic!("{c}.exr: pixel {i} is {p}");
        }
        imgs.push(px);
    }
    let [total, sun, sky, indirect, direct] = &imgs[..] else {
        unreachable!()
    };
    for (name, img) in [("sun", sun), ("sky", sky), ("indirect", indirect)] {
        assert!(
            img.iter().any(|p| p.max_element() > 0.0),
            "the default forest has {name} light"
        );
    }
    let sum: Vec<Vec3> = sun
        .iter()
        .zip(sky)
        .zip(indirect)
        .map(|((s, k), i)| *s + *k + *i)
        .collect();
    let sun_sky: Vec<Vec3> = sun.iter().zip(sky).map(|(s, k)| *s + *k).collect();
    // |t − (s + k + i)| ≤ 1e-3 · max(t, 1e-3): relative, with an absolute floor for dark pixels.
    for (label, want, got) in [
        ("total = sun + sky + indirect", &sum, total),
        ("direct = sun + sky", &sun_sky, direct),
    ] {
        let (e, i) = worst_rel(got, want, 1e-3);
        println!("{label}: worst relative difference {e:.3e} at pixel {i}");
        assert!(
            e <= 1e-3,
            "{label}: pixel {i}: {} vs {} (relative difference {e:.3e} > 1e-3)",
            got[i],
            want[i]
        );
    }

    // The EXR holds the very radiance the library renders, bit for bit (float32, no exposure,
    // row 0 on top; the renderer is deterministic on one driver, across processes too). The
    // total is drawn alone (`render --component total`: one image, the components' sum).
    let (alone, _) = with_gpu(|gpu| render_alone(gpu, &default_forest(&FAST)));
    if let Some(i) = (0..alone.len()).find(|&i| !same_bits(total[i], alone[i])) {
        panic!(
            "Total: EXR pixel {i} = {} but the library renders {}",
            total[i], alone[i]
        );
    }
    let frame = render(&default_forest(&FAST));
    for (c, img) in [
        (Component::Sun, sun),
        (Component::Sky, sky),
        (Component::Indirect, indirect),
        (Component::Direct, direct),
    ] {
        let lib = frame.get(c);
        assert_eq!(lib.len(), img.len());
        if let Some(i) = (0..lib.len()).find(|&i| !same_bits(img[i], lib[i])) {
            panic!(
                "{c:?}: EXR pixel {i} = {} but the library renders {}",
                img[i], lib[i]
            );
        }
    }
}

/// The [`FAST`] default forest with `render.supersample = s` and `render.msaa = m`.
fn sampled_forest(s: u32, m: u32) -> sylva::scene::Scene {
    let (ss, ms) = (
        format!("render.supersample={s}"),
        format!("render.msaa={m}"),
    );
    let set: Vec<&str> = FAST
        .iter()
        .copied()
        .chain([ss.as_str(), ms.as_str()])
        .collect();
    default_forest(&set)
}

/// The total of `scene` drawn alone ([`Renderer::for_total`]), as float RGB and as the
/// tone-mapped RGBA8 of the same frame.
fn render_alone(gpu: &sylva::gpu::Gpu, scene: &sylva::scene::Scene) -> (Vec<Vec3>, Vec<u8>) {
    let (_, _, out) = first_frame(gpu, scene, Renderer::for_total, Some(Component::Total));
    let images = out.components.expect("float images were requested");
    assert!(
        images.sun.is_none() && images.sky.is_none() && images.indirect.is_none(),
        "the total alone is one image"
    );
    (
        images.get(Component::Total),
        out.ldr.expect("the tone-mapped total"),
    )
}

/// The total drawn alone (one image of the forward pass, the components' sum per sample, then
/// resolved and tone-mapped) is the sum of the component images, to float rounding, with
/// supersampling, with multisampling and with neither; its tone-mapped bytes are those of the
/// components' within one level of rounding. `render.outputs = "components"` keeps the images
/// apart even for the total.
#[test]
fn the_total_drawn_alone_is_the_sum_of_the_component_images() {
    with_gpu(|gpu| {
        for (s, m) in [(4, 1), (1, 4), (1, 1)] {
            let scene = sampled_forest(s, m);
            let (_, _, out) = first_frame(gpu, &scene, Renderer::new, Some(Component::Total));
            let parts = out.components.expect("float images");
            assert!(parts.sun.is_some() && parts.sky.is_some() && parts.indirect.is_some());
            let sum = parts.get(Component::Total);
            let (alone, ldr) = render_alone(gpu, &scene);
            let (e, i) = worst_rel(&alone, &sum, 1e-3);
            println!("supersample {s}, msaa {m}: the total alone is within {e:.2e} of the sum");
            assert!(
                e <= 1e-5,
                "supersample {s}, msaa {m}: pixel {i}: {} alone vs {} summed ({e:.2e})",
                alone[i],
                sum[i]
            );
            let sum_ldr = out.ldr.expect("tone-mapped");
            let worst = ldr
                .iter()
                .zip(&sum_ldr)
                .map(|(a, b)| a.abs_diff(*b))
                .max()
                .unwrap_or(0);
            assert!(
                worst <= 1,
                "supersample {s}, msaa {m}: PNG bytes {worst} levels apart"
            );
            assert!(alone.iter().any(|p| p.max_element() > 0.0), "a lit image");
        }
        // `render.outputs = "components"`: one image per component even for the total.
        let scene = default_forest(&[FAST.as_slice(), &["render.outputs=components"]].concat());
        let (_, _, out) = first_frame(gpu, &scene, Renderer::for_total, None);
        let c = out.components.expect("float images");
        assert!(c.total.is_none() && c.sun.is_some() && c.indirect.is_some());
    });
}

/// Renders the default forest without its sky (so only the sun lights it, directly and through
/// the indirect term) with the sun's irradiance multiplied by `scale`.
fn sun_only(scale: f64) -> Frame {
    let e = [3.0 * scale, 2.9 * scale, 2.7 * scale];
    let set = format!("sun.irradiance=[{:e}, {:e}, {:e}]", e[0], e[1], e[2]);
    let mut scene = default_forest(&[FAST[0], FAST[1], FAST[2], &set]);
    scene.sky = None;
    render(&scene)
}

/// Largest relative deviation of `img` from `base · scale`, channel by channel; a channel that is 0
/// in either must be exactly 0 in both (returns `None` then, naming the pixel through the panic).
fn linear_deviation(label: &str, img: &[Vec3], base: &[Vec3], scale: f32) -> (f32, usize) {
    let mut worst = (0.0f32, 0usize);
    for (i, (got, b)) in img.iter().zip(base).enumerate() {
        let want = *b * scale;
        for c in 0..3 {
            let (g, w) = (got[c], want[c]);
            assert!(g.is_finite(), "{label}: pixel {i} is {got}");
            if w == 0.0 || g == 0.0 {
                assert!(
                    g == w,
                    "{label}: pixel {i} channel {c} is {g} but the scaled ×1 image has {w}"
                );
                continue;
            }
            let e = (g - w).abs() / w.abs();
            if e > worst.0 {
                worst = (e, i);
            }
        }
    }
    worst
}

#[test]
fn image_is_linear_in_sun_irradiance() {
    // Exactly linear: the irradiance is scaled by powers of two (2^±17, about 1e∓5), which every
    // f32 operation carries through without a rounding of its own (no under- or overflow at these
    // magnitudes), so any deviation is a real non-linearity (a clamp, an epsilon, a threshold), not
    // float noise. (A non-power-of-two scale changes the rounding of every step, which the
    // rasteriser's attribute interpolation on sub-pixel bark triangles amplifies to ~3e-4.)
    const REL: f32 = 0.0;
    let base_frame = sun_only(1.0);
    assert!(
        base_frame
            .get(Component::Sky)
            .iter()
            .all(|p| *p == Vec3::ZERO),
        "no sky in the scene"
    );
    let components = [Component::Total, Component::Sun, Component::Indirect];
    let base: Vec<Vec<Vec3>> = components.iter().map(|c| base_frame.get(*c)).collect();
    // The sun lights most of the view; the indirect term reaches the leaves (a smaller share).
    for ((c, img), share) in components.iter().zip(&base).zip([4, 4, 100]) {
        let lit = img.iter().filter(|p| p.max_element() > 0.0).count();
        assert!(
            lit > img.len() / share,
            "{c:?}: only {lit} of {} pixels are lit",
            img.len()
        );
    }
    for scale in [2f64.powi(-17), 2f64.powi(17)] {
        let frame = sun_only(scale);
        for (c, b) in components.iter().zip(&base) {
            let label = format!("{c:?}, sun.irradiance ×{scale:e}");
            let img = frame.get(*c);
            let (e, i) = linear_deviation(&label, &img, b, scale as f32);
            println!(
                "{label}: worst relative deviation from the scaled ×1 image {e:.3e} (pixel {i})"
            );
            assert!(
                e <= REL,
                "{label}: pixel {i} = {} but the ×1 image scaled is {} (relative {e:.3e} > {REL:e})",
                img[i],
                b[i] * scale as f32
            );
        }
    }
}

#[test]
fn two_renders_are_identical_bit_for_bit() {
    // Two devices, one after the other, the whole pipeline each time (forest build included).
    let scene = default_forest(&FAST);
    let a = render(&scene);
    let b = render(&scene);
    assert_eq!((a.leaves, a.trees), (b.leaves, b.trees));
    for c in ALL_COMPONENTS {
        let (x, y) = (a.get(c), b.get(c));
        assert_eq!(x.len(), y.len());
        if let Some(i) = (0..x.len()).find(|&i| !same_bits(x[i], y[i])) {
            panic!(
                "{c:?}: pixel {i} differs between two renders: {} vs {}",
                x[i], y[i]
            );
        }
    }
}

/// `render.supersample = s` shades s × s samples per pixel and averages them: every component of
/// a 32 × 24 image at s = 3 is the 3 × 3 box mean of the same view rendered at 96 × 72 with one
/// sample per pixel (the forward pass rasterises the same samples in both). Rounding of the
/// nine-term sum is all that may differ.
#[test]
fn supersampled_image_is_the_box_mean_of_its_samples() {
    let (w, h, s) = (32u32, 24u32, 3u32);
    let light = ["indirect.sigma=0.25"];
    let size = |w: u32, h: u32, s: u32| {
        [
            format!("camera.width={w}"),
            format!("camera.height={h}"),
            format!("render.supersample={s}"),
        ]
    };
    let frames: Vec<Frame> = with_gpu(|gpu| {
        [size(w, h, s), size(w * s, h * s, 1)]
            .iter()
            .map(|sz| {
                let set: Vec<&str> = light
                    .iter()
                    .copied()
                    .chain(sz.iter().map(String::as_str))
                    .collect();
                render_on(gpu, &default_forest(&set))
            })
            .collect()
    });
    let (resolved, samples) = (&frames[0], &frames[1]);
    assert!(
        resolved.passes.contains(&"resolve"),
        "{:?}",
        resolved.passes
    );
    assert!(!samples.passes.contains(&"resolve"), "{:?}", samples.passes);
    for c in ALL_COMPONENTS {
        let (a, b) = (resolved.get(c), samples.get(c));
        let mut edge_pixels = 0;
        for y in 0..h {
            for x in 0..w {
                let mut sum = Vec3::ZERO;
                let mut lo = Vec3::splat(f32::INFINITY);
                let mut hi = Vec3::splat(f32::NEG_INFINITY);
                for j in 0..s {
                    for i in 0..s {
                        let v = b[idx(w * s, x * s + i, y * s + j)];
                        sum += v;
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
                let mean = sum / (s * s) as f32;
                let got = a[idx(w, x, y)];
                let err = (got - mean).abs().max_element();
                assert!(
                    err <= 1e-6 * mean.max_element().max(1e-6),
                    "{c:?}: pixel ({x}, {y}) = {got}, the mean of its samples is {mean}"
                );
                edge_pixels += ((hi - lo).max_element() > 0.5 * hi.max_element()) as u32;
            }
        }
        // The test means something: the pixels differ from their samples somewhere (edges).
        if a.iter().any(|p| *p != Vec3::ZERO) {
            assert!(edge_pixels > 0, "{c:?}: no pixel mixes different samples");
        }
    }
}

/// `render.msaa = 4`: four coverage samples per shaded sample, the leaf alpha tested at each.
/// Against 4 × 4 supersampling (16 shaded samples per pixel) on the default forest, coverage is
/// what matters at leaf edges, so:
/// - 2 × 2 supersampling with 4 coverage samples each (16 coverage, 4 shaded) must be clearly
///   closer to it than 2 × 2 alone (measured SSIM 0.969 against 0.930 at 96 × 72);
/// - one shaded sample with 4 coverage samples must be clearly closer to it than one sample per
///   pixel (0.927 against 0.838): were the alpha test per pixel, the alpha-cut leaves would keep
///   the one-sample edges;
/// - the images' mean radiance stays that of the 16-sample image (coverage is unbiased).
#[test]
fn multisampled_coverage_approaches_the_supersampled_image() {
    let variants = [(4, 1), (2, 4), (2, 1), (1, 4), (1, 1)];
    let frames: Vec<Frame> = with_gpu(|gpu| {
        variants
            .iter()
            .map(|(s, m)| render_on(gpu, &sampled_forest(*s, *m)))
            .collect()
    });
    let (w, h) = (frames[0].width(), frames[0].height());
    let truth = frames[0].get(Component::Total);
    let mean = |img: &[Vec3]| img.iter().map(|p| p.element_sum() as f64).sum::<f64>();
    let ssim: Vec<f64> = frames
        .iter()
        .map(|f| {
            let m =
                sylva::metrics::compare(&f.get(Component::Total), &truth, w, h).expect("same size");
            m.ssim
        })
        .collect();
    for ((s, m), (f, q)) in variants.iter().zip(frames.iter().zip(&ssim)) {
        let ratio = mean(&f.get(Component::Total)) / mean(&truth);
        println!("supersample {s}, msaa {m}: SSIM {q:.4} against 4 × 4, mean ratio {ratio:.4}");
        assert!(
            (ratio - 1.0).abs() < 0.01,
            "supersample {s}, msaa {m}: mean radiance {ratio:.4} × the 4 × 4 image's"
        );
    }
    assert!(ssim[1] > ssim[2] + 0.02, "{ssim:?}");
    assert!(ssim[3] > ssim[4] + 0.05, "{ssim:?}");
}
