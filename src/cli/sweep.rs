//! `sylva sweep`: the speed/accuracy trade. Renders the real-time approximation at every point of
//! the requested axes and the path-traced reference once, and writes per point the GPU time per
//! pass, the frame time and RMSE/SSIM per component against the reference (CSV, JSON, Markdown),
//! with an SVG plot of error against time and its Pareto front.

use crate::forest::Forest;
use crate::gpu::Gpu;
use crate::metrics;
use crate::reference::{ReferenceOptions, ReferenceScene};
use crate::renderer::{Component, FrameRequest, Renderer};
use crate::scene::Scene;
use anyhow::{bail, Context as _, Result};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// `indirect.sigma` values (numbers, `auto` or `mean-free-path`), e.g. `0.25,0.5,1,auto`.
    #[arg(long, value_delimiter = ',')]
    pub sigma: Vec<String>,
    /// `indirect.cutoff` values.
    #[arg(long, value_delimiter = ',')]
    pub cutoff: Vec<String>,
    /// `indirect.kernel` values (`gaussian`, `laplacian`, `none`).
    #[arg(long, value_delimiter = ',')]
    pub kernel: Vec<String>,
    /// `indirect.bounces` values.
    #[arg(long, value_delimiter = ',')]
    pub bounces: Vec<String>,
    /// `render.sun_visibility` values (`shadow-map`, `density`, `hybrid`).
    #[arg(long, value_delimiter = ',')]
    pub sun_visibility: Vec<String>,
    /// `render.shadow_map` values (texels per side, or auto).
    #[arg(long, value_delimiter = ',')]
    pub shadow_map: Vec<String>,
    /// `indirect.near` values (the far field's near radius in σ; `all`: the exact sum). Points
    /// with a number are also scored against the `all` point of the same other settings.
    #[arg(long, value_delimiter = ',')]
    pub near: Vec<String>,
    /// `indirect.opening` values (the far field's aggregate size over distance).
    #[arg(long, value_delimiter = ',')]
    pub opening: Vec<String>,
    /// `indirect.ground` values (`true,false`: with and without the ground in the exchange).
    #[arg(long, value_delimiter = ',')]
    pub ground: Vec<String>,
    /// `indirect.bark` values (`true,false`: with and without the bark in the exchange).
    #[arg(long, value_delimiter = ',')]
    pub bark: Vec<String>,
    /// `indirect.ground_sigma` values (`auto`, `widest` or metres).
    #[arg(long, value_delimiter = ',')]
    pub ground_sigma: Vec<String>,
    /// `render.supersample` values (samples per pixel side of the forward pass).
    #[arg(long, value_delimiter = ',')]
    pub supersample: Vec<String>,
    /// Re-use the reference an earlier sweep wrote into this folder (`reference.json` and
    /// `reference-*.exr`) instead of path tracing one; it must be of the same scene, `--set`s and
    /// size. A converged reference is costly: render it once, score many sweeps against it.
    #[arg(long, conflicts_with_all = ["spp", "seed"])]
    pub reference: Option<PathBuf>,
    /// Samples per pixel of the reference.
    #[arg(long, default_value_t = 256)]
    pub spp: u32,
    /// Seed of the reference.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames timed per point (at least 1; the light re-computed each time); the median is reported.
    #[arg(long, default_value_t = 2)]
    pub frames: usize,
    /// Output folder: sweep.csv, sweep.json, sweep.md, sweep.svg, reference-*.exr.
    #[arg(long)]
    pub out: PathBuf,
}

/// One image per component, as `(component, pixels)`.
type ComponentImages = Vec<(Component, Vec<glam::Vec3>)>;

const COMPONENTS: [Component; 4] = [
    Component::Sun,
    Component::Sky,
    Component::Indirect,
    Component::Total,
];

/// One point of the sweep: its settings, timings and metrics.
struct Point {
    settings: Vec<(String, String)>,
    frame_ms: f64,
    gpu_ms: Vec<(String, f64)>,
    sigma: Vec<Option<f64>>,
    /// Per component: (rmse, ssim).
    metrics: Vec<(Component, f64, f64)>,
    /// The indirect image (kept until the far-field points are scored against the exact sum).
    indirect: Vec<glam::Vec3>,
    /// Relative RMSE of the indirect image against the exact sum's (`indirect.near = all`, the
    /// same other settings), for far-field points.
    vs_exact: Option<f64>,
}

pub fn run(a: SweepArgs) -> Result<()> {
    let axes: Vec<(&str, &Vec<String>)> = [
        ("indirect.sigma", &a.sigma),
        ("indirect.cutoff", &a.cutoff),
        ("indirect.kernel", &a.kernel),
        ("indirect.bounces", &a.bounces),
        ("render.sun_visibility", &a.sun_visibility),
        ("render.shadow_map", &a.shadow_map),
        ("render.supersample", &a.supersample),
        ("indirect.near", &a.near),
        ("indirect.opening", &a.opening),
        ("indirect.ground", &a.ground),
        ("indirect.bark", &a.bark),
        ("indirect.ground_sigma", &a.ground_sigma),
    ]
    .into_iter()
    .filter(|(_, v)| !v.is_empty())
    .collect();
    if axes.is_empty() {
        bail!("give at least one axis, e.g. --sigma 0.25,0.5,1,auto");
    }
    if a.frames == 0 {
        bail!("--frames 0: a sweep point needs at least one timed frame");
    }
    let load = |extra: &[String]| -> Result<Scene> {
        let mut set = a.scene.set.clone();
        set.extend(extra.iter().cloned());
        Ok(match &a.scene.scene {
            Some(p) => Scene::load(p, &set)?,
            None => Scene::default_forest(&set)?,
        })
    };
    let base = load(&[])?;
    let (w, h) = (base.camera.width, base.camera.height);
    let forest = Forest::build(&base)?;
    super::print_warnings(&forest.warnings);

    let make_out = || {
        std::fs::create_dir_all(&a.out)
            .with_context(|| format!("{}: cannot create the folder", a.out.display()))
    };
    if a.reference.is_none() {
        make_out()?; // before the reference's minutes, not after
    }
    let (stats, refs) = match &a.reference {
        Some(dir) => load_reference(dir, &base, &a.scene)?,
        None => {
            progress!("reference: {} spp at {w}×{h} …", a.spp);
            let reference = ReferenceScene::new(&base, &forest)?.render(&ReferenceOptions {
                spp: a.spp,
                seed: a.seed,
                max_depth: 64,
                progress: super::show_progress(),
                ..ReferenceOptions::default()
            })?;
            let refs = COMPONENTS.iter().map(|&c| (c, reference.get(c))).collect();
            (reference.stats, refs)
        }
    };
    if a.reference.is_some() {
        // Created once the scene and the saved reference are known good: a refused reference
        // leaves nothing behind.
        make_out()?;
    }
    // The output folder holds the reference its points were scored against.
    if a.reference.as_deref() != Some(a.out.as_path()) {
        save_reference(&a.out, &base, &a.scene, &stats, &refs)?;
    }

    let combos = combinations(&axes);
    let gpu = super::headless_gpu()?;
    let mut points = Vec::new();
    for combo in combos {
        let set: Vec<String> = combo.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let scene = load(&set)?;
        let p = measure(&gpu, &scene, &forest, &refs, a.frames, combo)?;
        progress!(
            "{}: {:.1} ms, total RMSE {:.4} SSIM {:.3}, indirect RMSE {:.4} SSIM {:.3}",
            set.join(" "),
            p.frame_ms,
            p.metrics[3].1,
            p.metrics[3].2,
            p.metrics[2].1,
            p.metrics[2].2
        );
        points.push(p);
    }
    score_against_the_exact_sum(&mut points, w, h)?;
    write(&a.out, &points, &stats, &gpu.device_name())?;
    super::finish(gpu)
}

/// Every combination of the axes' values (the first axis varies slowest), as `(key, value)`s.
fn combinations(axes: &[(&str, &Vec<String>)]) -> Vec<Vec<(String, String)>> {
    let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for (key, values) in axes {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((key.to_string(), v.clone()));
                    c
                })
            })
            .collect();
    }
    combos
}

/// The far field's cost in accuracy, against the exact sum rather than assumed: each point with a
/// near radius against the point of `near = all` with its other settings.
fn score_against_the_exact_sum(points: &mut [Point], w: u32, h: u32) -> Result<()> {
    let others = |p: &Point| -> Vec<(String, String)> {
        p.settings
            .iter()
            .filter(|(k, _)| k != "indirect.near" && k != "indirect.opening")
            .cloned()
            .collect()
    };
    let near_of = |p: &Point| {
        p.settings
            .iter()
            .find(|(k, _)| k == "indirect.near")
            .map(|(_, v)| v.clone())
    };
    for i in 0..points.len() {
        if near_of(&points[i]).is_none_or(|n| n == "all") {
            continue;
        }
        let exact = points
            .iter()
            .find(|q| near_of(q).as_deref() == Some("all") && others(q) == others(&points[i]));
        if let Some(e) = exact {
            let m = metrics::compare(&points[i].indirect, &e.indirect, w, h)?;
            points[i].vs_exact = Some(m.relative_rmse);
        }
    }
    Ok(())
}

fn measure(
    gpu: &Gpu,
    scene: &Scene,
    forest: &Forest,
    refs: &[(Component, Vec<glam::Vec3>)],
    frames: usize,
    settings: Vec<(String, String)>,
) -> Result<Point> {
    let (w, h) = (scene.camera.width, scene.camera.height);
    let mut r = Renderer::new(gpu, scene, forest)?;
    super::print_warnings(r.exchange.iter().flat_map(|x| &x.warnings));
    let req = FrameRequest::float_components();
    // A warm-up frame (the first frame's timings are not representative on every driver), then
    // frames that each re-light (set_light marks the light-dependent passes dirty).
    let mut out = r.render(gpu, req)?;
    let mut times = Vec::new();
    let mut gpu_ms: Vec<(String, Vec<f64>)> = Vec::new();
    for _ in 0..frames {
        r.set_light(gpu, scene, forest)?;
        out = r.render(gpu, req)?;
        times.push(out.frame_ms);
        for p in &out.gpu_passes {
            match gpu_ms.iter_mut().find(|(n, _)| *n == p.name) {
                Some((_, v)) => v.push(p.ms),
                None => gpu_ms.push((p.name.clone(), vec![p.ms])),
            }
        }
    }
    let imgs = out.components.context("float components were requested")?;
    let mut m = Vec::new();
    for (c, reference) in refs {
        let mm = metrics::compare(&imgs.get(*c), reference, w, h)?;
        m.push((*c, mm.rmse, mm.ssim));
    }
    Ok(Point {
        settings,
        frame_ms: super::bench::percentiles(&times).0,
        gpu_ms: gpu_ms
            .into_iter()
            .map(|(n, v)| (n, super::bench::percentiles(&v).0))
            .collect(),
        sigma: r
            .exchange
            .as_ref()
            .map(|x| x.figures().kernel_sigma)
            .unwrap_or_default(),
        metrics: m,
        indirect: imgs.get(Component::Indirect),
        vs_exact: None,
    })
}

/// Points not dominated in (frame time, total RMSE): nobody is both faster and more accurate.
fn pareto(points: &[Point]) -> Vec<bool> {
    points
        .iter()
        .map(|p| {
            !points.iter().any(|q| {
                q.frame_ms <= p.frame_ms
                    && q.metrics[3].1 <= p.metrics[3].1
                    && (q.frame_ms < p.frame_ms || q.metrics[3].1 < p.metrics[3].1)
            })
        })
        .collect()
}

/// What a saved reference was rendered from: a fingerprint of what the path tracer reads of the
/// validated scene (the camera, the lights, the ground and the trees), so that the order of the
/// `--set`s, the spelling of the scene's path and an unchanged edit do not matter and any edit
/// that changes the light does, and the image size. The approximation's own settings
/// (`indirect.*`, `render.*`) and the PNG display keys do not change the linear ground truth and
/// are left out. The scene's name and its `--set`s go along for the reader of a refusal.
fn reference_key(scene: &Scene, args: &super::SceneArgs) -> Value {
    let camera = crate::scene::Camera {
        exposure: 1.0,
        display: Default::default(),
        metering: Default::default(),
        ..scene.camera.clone()
    };
    let reads = format!(
        "{:?}",
        (
            &camera,
            &scene.sun,
            &scene.sky,
            &scene.ground,
            &scene.species,
            &scene.trees,
            &scene.forest
        )
    );
    let fingerprint = reads.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    let set: Vec<&String> = args
        .set
        .iter()
        .filter(|s| {
            !s.trim_start().starts_with("indirect.") && !s.trim_start().starts_with("render.")
        })
        .collect();
    json!({
        "scene": scene.source,
        "set": set,
        "fingerprint": format!("{fingerprint:016x}"),
        "width": scene.camera.width,
        "height": scene.camera.height,
    })
}

/// Writes `reference.json` (what it was rendered from, its figures) and `reference-*.exr`.
fn save_reference(
    dir: &Path,
    scene: &Scene,
    args: &super::SceneArgs,
    stats: &crate::reference::ReferenceStats,
    refs: &ComponentImages,
) -> Result<()> {
    let (w, h) = (scene.camera.width, scene.camera.height);
    for (c, img) in refs {
        super::output::write_exr(&dir.join(format!("reference-{}.exr", c.name())), w, h, img)?;
    }
    let file = dir.join("reference.json");
    let doc = json!({"rendered_from": reference_key(scene, args), "stats": stats});
    std::fs::write(&file, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| format!("{}: cannot write", file.display()))
}

/// Reads a reference [`save_reference`] wrote, refusing one of another scene or size.
fn load_reference(
    dir: &Path,
    scene: &Scene,
    args: &super::SceneArgs,
) -> Result<(crate::reference::ReferenceStats, ComponentImages)> {
    let file = dir.join("reference.json");
    let text = std::fs::read_to_string(&file)
        .with_context(|| format!("{}: cannot read the saved reference", file.display()))?;
    let doc: Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a saved reference (JSON)", file.display()))?;
    let want = reference_key(scene, args);
    let (w, h) = (scene.camera.width, scene.camera.height);
    // The scene's name and the `--set`s are for the reader; the fingerprint and the size decide.
    if ["fingerprint", "width", "height"]
        .iter()
        .any(|k| doc["rendered_from"][k] != want[k])
    {
        bail!(
            "{}: rendered from {}, but this sweep is {}; render the reference again (--spp)",
            file.display(),
            doc["rendered_from"],
            want
        );
    }
    let stats: crate::reference::ReferenceStats = serde_json::from_value(doc["stats"].clone())
        .with_context(|| format!("{}: no reference figures (`stats`)", file.display()))?;
    let mut refs = Vec::new();
    for c in COMPONENTS {
        let path = dir.join(format!("reference-{}.exr", c.name()));
        let (rw, rh, img) = metrics::read_exr(&path)?;
        if (rw, rh) != (w, h) {
            bail!("{}: {rw}×{rh}, the sweep is {w}×{h}", path.display());
        }
        refs.push((c, img));
    }
    progress!("reference: {} spp from {}", stats.spp, dir.display());
    Ok((stats, refs))
}

fn write(
    dir: &Path,
    points: &[Point],
    stats: &crate::reference::ReferenceStats,
    device: &str,
) -> Result<()> {
    let front = pareto(points);
    let keys: Vec<&str> = points
        .first()
        .map(|p| p.settings.iter().map(|(k, _)| k.as_str()).collect())
        .unwrap_or_default();
    let mut csv = keys.join(",") + ",frame_ms";
    let mut md = format!("| {} | frame ms |", keys.join(" | "));
    for c in COMPONENTS {
        csv += &format!(",{0}_rmse,{0}_ssim", c.name());
        md += &format!(" {0} RMSE | {0} SSIM |", c.name());
    }
    let far = points.iter().any(|p| p.vs_exact.is_some());
    if far {
        csv += ",indirect_relative_rmse_vs_exact";
        md += " indirect rel. RMSE vs exact |";
    }
    csv += ",pareto\n";
    md += " Pareto |\n|";
    md += &"---|".repeat(keys.len() + 2 + 2 * COMPONENTS.len() + far as usize);
    md += "\n";
    let mut json_points = Vec::new();
    for (p, on_front) in points.iter().zip(&front) {
        let vals: Vec<&str> = p.settings.iter().map(|(_, v)| v.as_str()).collect();
        csv += &format!("{},{:.3}", vals.join(","), p.frame_ms);
        md += &format!("| {} | {:.1} |", vals.join(" | "), p.frame_ms);
        for (_, rmse, ssim) in &p.metrics {
            csv += &format!(",{rmse:.5},{ssim:.4}");
            md += &format!(" {rmse:.4} | {ssim:.3} |");
        }
        if far {
            let e = p.vs_exact.map_or(String::new(), |e| format!("{e:.5}"));
            csv += &format!(",{e}");
            md += &format!(" {e} |");
        }
        csv += &format!(",{on_front}\n");
        md += &format!(" {} |\n", if *on_front { "★" } else { "" });
        json_points.push(json!({
            "settings": p.settings.iter().map(|(k, v)| (k.clone(), Value::String(v.clone()))).collect::<serde_json::Map<_, _>>(),
            "kernel_sigma": p.sigma,
            "frame_ms": p.frame_ms,
            "gpu_ms": p.gpu_ms.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
            "metrics": p.metrics.iter().map(|(c, r, s)| (c.name().to_string(), json!({"rmse": r, "ssim": s}))).collect::<serde_json::Map<_, _>>(),
            "indirect_relative_rmse_vs_exact": p.vs_exact,
            "pareto": on_front,
        }));
    }
    let doc =
        json!({"command": "sweep", "device": device, "reference": stats, "points": json_points});
    let put = |f: &str, text: &str| {
        std::fs::write(dir.join(f), text)
            .with_context(|| format!("{}: cannot write", dir.join(f).display()))
    };
    put("sweep.csv", &csv)?;
    put("sweep.md", &md)?;
    put("sweep.json", &serde_json::to_string_pretty(&doc)?)?;
    plot(&dir.join("sweep.svg"), points, &front)
}

/// Total RMSE against frame time; the Pareto front joined and starred.
fn plot(path: &Path, points: &[Point], front: &[bool]) -> Result<()> {
    use plotters::prelude::*;
    let x_max = points.iter().map(|p| p.frame_ms).fold(1e-3, f64::max) * 1.1;
    let y_max = points.iter().map(|p| p.metrics[3].1).fold(1e-6, f64::max) * 1.15;
    let mut on: Vec<(f64, f64)> = points
        .iter()
        .zip(front)
        .filter(|(_, f)| **f)
        .map(|(p, _)| (p.frame_ms, p.metrics[3].1))
        .collect();
    on.sort_by(|a, b| a.0.total_cmp(&b.0));
    super::output::svg_chart(
        path,
        (800, 520),
        (
            "Accuracy against time (total image vs path-traced reference)",
            20,
        ),
        (x_max, y_max),
        ("frame time (ms, re-lit)", "RMSE (total)"),
        |chart| {
            chart
                .draw_series(LineSeries::new(on.iter().copied(), RED.stroke_width(2)))?
                .label("Pareto front")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED.stroke_width(2)));
            for (p, f) in points.iter().zip(front) {
                let label: Vec<String> = p
                    .settings
                    .iter()
                    .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
                    .collect();
                let style = if *f { RED.filled() } else { BLUE.filled() };
                chart.draw_series(std::iter::once(
                    EmptyElement::at((p.frame_ms, p.metrics[3].1))
                        + Circle::new((0, 0), 4, style)
                        + Text::new(label.join(" "), (6, -12), ("sans-serif", 12)),
                ))?;
            }
            Ok(())
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(set: &[&str]) -> Value {
        let args = crate::cli::SceneArgs {
            scene: None,
            set: set.iter().map(|s| s.to_string()).collect(),
        };
        let scene = args.load().expect("scene");
        reference_key(&scene, &args)
    }

    /// A saved reference is matched by what the path tracer reads, not by how it was asked for.
    #[test]
    fn the_reference_key_is_the_scene_the_tracer_reads() {
        let a = key(&["camera.width=40", "sun.elevation_deg=30"]);
        let b = key(&["sun.elevation_deg=30", "camera.width=40"]);
        assert_eq!(a["fingerprint"], b["fingerprint"], "the order of the sets");
        let c = key(&[
            "camera.width=40",
            "sun.elevation_deg=30",
            "indirect.sigma=2",
        ]);
        assert_eq!(
            a["fingerprint"], c["fingerprint"],
            "indirect.* is the approximation's"
        );
        let d = key(&["camera.width=40", "sun.elevation_deg=31"]);
        assert_ne!(a["fingerprint"], d["fingerprint"], "a change of the light");
        let e = key(&["camera.width=40", "sun.elevation_deg=30", "forest.seed=3"]);
        assert_ne!(a["fingerprint"], e["fingerprint"], "another forest");
        // The default scene already has sun.elevation_deg = 40: setting it changes nothing.
        assert_eq!(
            key(&[])["fingerprint"],
            key(&["sun.elevation_deg=40"])["fingerprint"]
        );
    }
}
