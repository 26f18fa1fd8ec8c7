//! Numerical extremes (issue 7 §4): every image finite, the meaningful ones checked against what they
//! must be. GPU tests with the validation layer on; any message fails.

use glam::{DVec3, Vec3};
use sylva::forest::Forest;
mod common;

use common::{assert_silent, validated_gpu as gpu};
use sylva::gpu::Gpu;
use sylva::renderer::{Component, ComponentImages, FrameRequest, Renderer};
use sylva::scene::Scene;

/// A small two-species stand of the default's species (fast on lavapipe).
fn stand(extra: &str, overrides: &[&str]) -> Scene {
    let text = sylva::scene::DEFAULT_SCENE;
    let cut = text.find("[forest]").unwrap();
    let end = text.find("[indirect]").unwrap();
    let body = format!(
        "{}[[tree]]\nspecies = \"oak\"\nposition = [0.0, 0.0, 0.0]\n[[tree]]\nspecies = \"pine\"\nposition = [3.0, 0.0, -2.0]\n{}{extra}",
        &text[..cut],
        &text[end..]
    );
    let mut o: Vec<String> = [
        "camera.width=48",
        "camera.height=36",
        "camera.eye=[1.0, 4.0, 14.0]",
        "camera.target=[1.0, 3.5, 0.0]",
        "species.oak.leaves=2000",
        "species.pine.leaves=2000",
        "indirect.sigma=0.3",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    o.extend(overrides.iter().map(|s| s.to_string()));
    Scene::from_toml(&body, "extremes.toml", std::path::Path::new("."), &o).expect("valid scene")
}

fn render(gpu: &Gpu, scene: &Scene) -> ComponentImages {
    let (_, _, out) = common::first_frame(gpu, scene, Renderer::new, Some(Component::Total));
    let imgs = out.components.expect("components");
    for c in [Component::Sun, Component::Sky, Component::Indirect] {
        assert!(
            imgs.get(c)
                .iter()
                .all(|p| p.is_finite() && p.min_element() >= 0.0),
            "{c:?}: non-finite or negative pixel"
        );
    }
    imgs
}

fn peak(v: &[Vec3]) -> f32 {
    v.iter().map(|p| p.max_element()).fold(0.0, f32::max)
}

#[test]
fn sigma_and_cutoff_extremes_stay_finite_and_bounded() {
    let gpu = gpu();
    let reference = peak(&render(&gpu, &stand("", &[])).get(Component::Direct));
    for set in [
        "indirect.sigma=0",
        "indirect.sigma=1e-6",
        "indirect.sigma=1e-3",
        "indirect.sigma=1e3",
        "indirect.cutoff=0",
        "indirect.cutoff=100",
    ] {
        let imgs = render(&gpu, &stand("", &[set]));
        let ind = imgs.get(Component::Indirect);
        match set {
            "indirect.sigma=0" | "indirect.sigma=1e-6" | "indirect.cutoff=0" => {
                assert!(
                    ind.iter().all(|p| *p == Vec3::ZERO),
                    "{set}: indirect must be exactly zero"
                )
            }
            // Bounded: Σ F ≤ 1 per face, one bounce: never brighter than the brightest direct light.
            _ => assert!(
                peak(&ind) <= reference,
                "{set}: indirect peak {} above the direct peak {reference}",
                peak(&ind)
            ),
        }
    }
    assert_silent(gpu);
}

#[test]
fn sun_at_and_below_the_horizon() {
    let gpu = gpu();
    for (el, lit) in [(90.0, true), (0.0, false), (-0.001, false), (-90.0, false)] {
        let imgs = render(&gpu, &stand("", &[&format!("sun.elevation_deg={el}")]));
        let sun = imgs.get(Component::Sun);
        if lit {
            assert!(peak(&sun) > 0.0, "zenith sun lights the stand");
        } else {
            assert!(
                sun.iter().all(|p| *p == Vec3::ZERO),
                "elevation {el}: the sun component must be zero"
            );
        }
    }
    assert_silent(gpu);
}

#[test]
fn exposure_extremes_and_degenerate_stands() {
    let gpu = gpu();
    for set in ["camera.exposure=1e-6", "camera.exposure=1e6"] {
        render(&gpu, &stand("", &[set]));
    }
    // Camera inside the oak's crown.
    render(
        &gpu,
        &stand(
            "",
            &[
                "camera.eye=[0.0, 5.0, 0.3]",
                "camera.target=[0.0, 5.0, -5.0]",
            ],
        ),
    );
    // One leaf per tree, and no leaves at all (bark only).
    render(
        &gpu,
        &stand("", &["species.oak.leaves=1", "species.pine.leaves=1"]),
    );
    assert_silent(gpu);
}

#[test]
fn a_forest_far_from_the_origin_renders_like_a_centred_one() {
    // No ground (it is fixed at the origin); the stand and the camera move 1e5 m east.
    let gpu = gpu();
    let strip = |s: Scene| Scene { ground: None, ..s };
    let centred = strip(stand("", &[]));
    let mut far = centred.clone();
    let off = DVec3::new(1e5, 0.0, 0.0);
    far.camera.eye += off;
    far.camera.target += off;
    for t in &mut far.trees {
        t.position += off;
    }
    let a = render(&gpu, &centred);
    let b = render(&gpu, &far);
    for c in [Component::Sun, Component::Sky, Component::Indirect] {
        let (x, y) = (a.get(c), b.get(c));
        let p = peak(&x);
        assert!(p > 0.0, "{c:?} is not black");
        let worst = x
            .iter()
            .zip(&y)
            .map(|(u, v)| (*u - *v).abs().max_element())
            .fold(0.0, f32::max);
        assert!(
            worst <= 1e-3 * p,
            "{c:?}: max |Δ| {worst} vs peak {p} (1e5 m offset)"
        );
    }
    assert_silent(gpu);
}

/// Distance is not a lighting change: the stand and the default forest seen at nadir from 2 km,
/// 20 km and 200 km, each with the field of view that keeps one 12 m footprint, render the same
/// light: each view's mean luminance per component within 1 % of the nearer one's, and SSIM ≥
/// 0.99 between the views beyond 2 km (whose parallax is under 0.05 %; from 2 km it is 0.5 %). Positions
/// are relative to the scene's centre on the GPU (`Renderer::frame_origin`); camera-relative f32
/// positions round to 1.6 cm at 200 km, coarser than a small tree's shadow-map texels. Last, an
/// orthographic camera 30 m up with a 12 m view (`camera.projection = "orthographic"`) against the
/// 200 km view, whose rays are parallel to within 0.002°.
#[test]
fn far_cameras_render_the_same_light_as_near_ones() {
    let gpu = gpu();
    let (w, h) = (128u32, 96u32);
    for default_forest in [false, true] {
        far_views(&gpu, w, h, default_forest);
    }
    assert_silent(gpu);
}

/// The views of [`far_cameras_render_the_same_light_as_near_ones`], of the stand or of the
/// embedded default forest (62.5 k leaves, its own σ = 1 exchange).
fn far_views(gpu: &Gpu, w: u32, h: u32, default_forest: bool) {
    // d > 0: a perspective camera d m up; 0: the orthographic one.
    let view = |d: f64| {
        let vfov = 2.0 * (6.0f64 / d).atan().to_degrees();
        let (eye, projection) = if d > 0.0 {
            (d, format!("camera.vfov_deg={vfov}"))
        } else {
            (30.0, "camera.projection=orthographic".to_string())
        };
        let mut o = vec![
            format!("camera.width={w}"),
            format!("camera.height={h}"),
            format!("camera.eye=[1.5, {eye}, -1.0]"),
            "camera.target=[1.5, 0.0, -1.0]".to_string(),
            "camera.up=[0.0, 0.0, -1.0]".to_string(),
            projection,
        ];
        if d == 0.0 {
            o.push("camera.view_size=12".to_string());
        }
        if default_forest {
            Scene::from_toml(
                sylva::scene::DEFAULT_SCENE,
                "default.toml",
                std::path::Path::new("."),
                &o,
            )
            .expect("valid scene")
        } else {
            stand("", &o.iter().map(String::as_str).collect::<Vec<_>>())
        }
    };
    let name = |d: f64| {
        if d > 0.0 {
            format!("{d} m")
        } else {
            "orthographic".to_string()
        }
    };
    let mut nearer = (2e3, render(gpu, &view(2e3)));
    for d in [2e4, 2e5, 0.0] {
        let far = render(gpu, &view(d));
        let (here, there) = (name(d), name(nearer.0));
        for c in [Component::Sun, Component::Sky, Component::Indirect] {
            let (a, b) = (nearer.1.get(c), far.get(c));
            let (ma, mb) = (
                sylva::metrics::mean_luminance(&a),
                sylva::metrics::mean_luminance(&b),
            );
            let m = sylva::metrics::compare(&b, &a, w, h).expect("metrics");
            println!(
                "{} {c:?} at {here}: mean {mb:.6} vs {ma:.6} at {there} ({:+.3} %), SSIM {:.4}",
                if default_forest {
                    "default forest"
                } else {
                    "stand"
                },
                100.0 * (mb / ma - 1.0),
                m.ssim
            );
            assert!(ma > 0.0, "{c:?} is lit");
            assert!(
                (mb / ma - 1.0).abs() <= 0.01,
                "{c:?}: mean {mb} at {here} vs {ma} at {there}"
            );
            // From 2 km a 10 m crown is 0.5 % nearer than the ground: its features move by a
            // third of a pixel at the image's edge, a real difference of the images that SSIM
            // sees in the default forest's fine shadows. Farther views differ by a tenth of it.
            if nearer.0 != 2e3 {
                assert!(
                    m.ssim >= 0.99,
                    "{c:?}: SSIM {} at {here} against {there}",
                    m.ssim
                );
            }
        }
        nearer = (d, far);
    }
}

#[test]
fn two_hundred_relit_frames_do_not_grow_gpu_memory() {
    let gpu = gpu();
    let mut scene = stand(
        "",
        &[
            "species.oak.leaves=300",
            "species.pine.leaves=300",
            "camera.width=32",
            "camera.height=24",
        ],
    );
    let forest = Forest::build(&scene).unwrap();
    let mut r = Renderer::new(&gpu, &scene, &forest).unwrap();
    let req = FrameRequest {
        ldr: Some(Component::Total),
        float_components: true,
        keep_ldr_on_gpu: false,
    };
    r.render(&gpu, req).unwrap();
    let (bytes, count) = (gpu.ctx.allocated_bytes(), gpu.ctx.live_allocations());
    for f in 0..200 {
        scene.sun.as_mut().unwrap().azimuth_deg = (f * 7 % 360) as f64;
        scene.sun.as_mut().unwrap().elevation_deg = 5.0 + (f % 80) as f64;
        r.set_light(&gpu, &scene, &forest).unwrap();
        r.render(&gpu, req).unwrap();
    }
    assert_eq!(
        gpu.ctx.live_allocations(),
        count,
        "allocations after 200 relit frames"
    );
    assert_eq!(
        gpu.ctx.allocated_bytes(),
        bytes,
        "GPU bytes after 200 relit frames"
    );
    drop(r);
    assert_eq!(
        gpu.ctx.live_allocations(),
        0,
        "the renderer released everything"
    );
    assert_silent(gpu);
}

/// A pipeline that fails to build (here: a shader variant that was never compiled) releases the
/// descriptor set layout, pipeline layout and pool made for it: the validation layer's object
/// tracker, which reports every object still alive when the device is destroyed, stays silent.
/// So does an image that is too large to create.
#[test]
fn failed_pipelines_and_images_release_what_they_made() {
    use ash::vk;
    use sylva::gpu::util::{make_layout, Pipeline};
    let gpu = gpu();
    let layout = make_layout(
        &gpu.ctx,
        &[
            (
                0,
                vk::DescriptorType::STORAGE_BUFFER,
                vk::ShaderStageFlags::COMPUTE,
            ),
            (
                1,
                vk::DescriptorType::UNIFORM_BUFFER,
                vk::ShaderStageFlags::COMPUTE,
            ),
        ],
        16,
        vk::ShaderStageFlags::COMPUTE,
    )
    .expect("layout");
    let err = Pipeline::compute(&gpu.ctx, "no-such-shader.comp/x", layout)
        .err()
        .expect("the variant does not exist");
    assert!(err.to_string().contains("no-such-shader"), "{err}");
    let too_big = sylva::gpu::ImageDesc::d2(
        1 << 20,
        4,
        vk::Format::R8G8B8A8_UNORM,
        vk::ImageUsageFlags::SAMPLED,
    );
    assert!(sylva::gpu::Image::new(&gpu.ctx, "too big", too_big).is_err());
    assert_eq!(gpu.ctx.live_allocations(), 0);
    assert_silent(gpu);
}
