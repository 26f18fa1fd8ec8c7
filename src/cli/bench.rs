//! `sylva bench`: renders frames while the camera and/or the light move and reports per-pass GPU
//! times (median, p5, p95) and frame times; with `--trees` / `--sigma` lists, sweeps forest size and
//! kernel radius (thesis Figure 5-1) and writes a table and an SVG plot. The points compared at one
//! σ and tree count (variants, modes, near radii) render their frames in turn, frame by frame, so
//! that their ratios are measured under the same machine conditions.

use crate::forest::Forest;
use crate::gpu::Gpu;
use crate::metrics;
use crate::renderer::{Component, FramePass, FrameRequest, Renderer};
use crate::scene::Scene;
use anyhow::{Context as _, Result};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What moves between frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Motion {
    /// The camera orbits the target; the light stays (frames re-use the cached light).
    Camera,
    /// The sun's azimuth turns; the camera stays (every frame re-lights).
    Light,
    /// Both (every frame re-lights).
    Both,
}

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Frames measured per point (at least 1).
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
    /// Frames rendered first and not measured.
    #[arg(long, default_value_t = 1)]
    pub warmup: usize,
    /// What moves between frames.
    #[arg(long, value_enum, default_value_t = Motion::Both)]
    pub motion: Motion,
    /// Tree counts to sweep (`forest.count`), e.g. `1,2,4,8`.
    #[arg(long, value_delimiter = ',')]
    pub trees: Vec<u32>,
    /// Kernel radii to sweep (`indirect.sigma`, m, `auto` or `mean-free-path`), e.g. `0.25,0.5,1,auto`.
    #[arg(long, value_delimiter = ',')]
    pub sigma: Vec<String>,
    /// Indirect modes to compare side by side (`indirect.mode`), e.g. `per-leaf,per-fragment`.
    #[arg(long, value_delimiter = ',')]
    pub mode: Vec<String>,
    /// Near radii to compare side by side (`indirect.near`, in σ; `all` is the exact sum), e.g.
    /// `all,0.25`. With `all` among them, every point reports its indirect image's error against
    /// the exact sum of the same forest, σ, variant and mode (wherever `all` is in the list).
    #[arg(long, value_delimiter = ',')]
    pub near: Vec<String>,
    /// Named sets of overrides compared side by side, each `NAME:key=value;key=value`, e.g.
    /// `--variant 'before:indirect.receivers=single;indirect.min_aggregate=16' --variant after:`.
    /// Every point reports its frame-time ratio to its group's first point (text, JSON, CSV and
    /// Markdown).
    #[arg(long = "variant", value_name = "NAME:SETS")]
    pub variants: Vec<String>,
    /// Measure the device's FMA rate and memory bandwidth first (`passes::roofline`) and report each
    /// point's exchange against them.
    #[arg(long)]
    pub roofline: bool,
    /// Folder for the sweep's table (Markdown, CSV) and plot (SVG).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write a Chrome trace-event file of the (last) point's setup and frames.
    #[arg(long, value_name = "T.json")]
    pub timings: Option<PathBuf>,
    /// Print one JSON object with every figure.
    #[arg(long)]
    pub json: bool,
}

/// Median, 5th and 95th percentiles (nearest rank) of `v`.
pub fn percentiles(v: &[f64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let at = |q: f64| s[((q * (s.len() - 1) as f64).round() as usize).min(s.len() - 1)];
    (at(0.5), at(0.05), at(0.95))
}

/// One measured point.
struct Point {
    /// The `--variant` name (empty without variants).
    variant: String,
    mode: String,
    /// `indirect.near` as given (`all`: the exact sum).
    near: String,
    /// Device memory of the exchange (bytes).
    exchange_bytes: Option<u64>,
    /// Relative RMSE of the indirect image against the exact sum's (same forest, σ, variant and
    /// mode).
    error_vs_exact: Option<f64>,
    /// Median frame time over the group's first point's (`None` for that first point).
    frame_ratio_to_first: Option<f64>,
    indirect: Option<Vec<glam::Vec3>>,
    trees: usize,
    leaves: usize,
    sigma: Option<f64>,
    neighbours: Option<f64>,
    frame_ms: (f64, f64, f64),
    passes: BTreeMap<String, (f64, f64, f64)>,
    /// Setup spans and every measured frame, for the trace.
    cpu_spans: Vec<crate::renderer::CpuSpan>,
    frames: Vec<(f64, Vec<crate::gpu::PassTiming>)>,
    exchange: Option<crate::renderer::exchange::ExchangeFigures>,
    /// Texels per side of the sun's shadow map (`render.shadow_map`, resolved), when there is one.
    shadow_map: Option<u32>,
    /// The exchange against the roofline (`--roofline`).
    roofline: Option<Value>,
}

/// Flops of one pair term (`glsl/exchange.glsl` `pair_weight` + `gather_weighted`, counting an
/// FMA as 2 and `exp` as 1): the difference, 3 dot products, the kernel, the disk form factor
/// and its division, and the 8 accumulations.
const FLOPS_PER_PAIR_TERM: f64 = 45.0;

/// The exchange's terms per second (each receiver's evaluation of one pair or aggregate, every
/// bounce), their flops against the FMA peak.
fn exchange_roofline(p: &Point, r: crate::passes::roofline::Roofline) -> Value {
    let Some(x) = &p.exchange else {
        return json!(null);
    };
    let elements = (x.leaf_elements + x.ground_elements + x.bark_elements) as f64;
    let per_element = x
        .far_field
        .and_then(|f| f.list_terms_per_element)
        .unwrap_or(x.neighbours_per_leaf);
    let ms = p
        .passes
        .get(FramePass::Indirect.name())
        .map_or(f64::NAN, |v| v.0);
    let terms_per_s = per_element * elements * x.bounces as f64 / (ms * 1e-3);
    // Cached pair weights: a pair term reads its code instead of computing its weight, so the
    // flop count above no longer describes it; what is read per bounce is (the cache's bytes).
    let cache = x.far_field.and_then(|f| f.pair_cache_bytes);
    let gflops = cache
        .is_none()
        .then_some(terms_per_s * FLOPS_PER_PAIR_TERM * 1e-9);
    let cache_gbs = cache.map(|b| b as f64 * x.bounces as f64 / (ms * 1e-3) * 1e-9);
    json!({
        "device_fma_gflops": r.fma_gflops,
        "device_bandwidth_gbs": r.bandwidth_gbs,
        "terms_per_element": per_element,
        "terms_per_second": terms_per_s,
        "exchange_gflops": gflops,
        "fraction_of_fma_peak": gflops.map(|g| g / r.fma_gflops),
        "pair_cache_gbs": cache_gbs,
        "fraction_of_bandwidth": cache_gbs.map(|g| g / r.bandwidth_gbs),
    })
}

/// One point being measured: its renderer and what its frames have recorded so far. The points
/// of one group (the variants, modes and near radii compared at one σ and tree count) are
/// measured frame by frame in turn, so that a drift of the machine's speed during the run (a
/// shared or throttled CPU) weighs on each of them alike, not on whichever ran last.
struct Measurement {
    forest: Forest,
    scene: Scene,
    /// The scene as moved by the frames so far.
    moved: Scene,
    orbit: glam::DVec3,
    r: Renderer,
    cpu_spans: Vec<crate::renderer::CpuSpan>,
    frames: Vec<(f64, Vec<crate::gpu::PassTiming>)>,
    frame_ms: Vec<f64>,
    passes: BTreeMap<String, Vec<f64>>,
}

impl Measurement {
    /// `total_only`: the frames need the total alone (no indirect image to compare).
    fn new(gpu: &Gpu, scene: &Scene, total_only: bool) -> Result<Measurement> {
        let t = std::time::Instant::now();
        let forest = Forest::build(scene)?;
        let forest_span = crate::renderer::CpuSpan::since("forest", t);
        // The frames are tone-mapped totals: the total alone, unless the point's indirect image
        // is compared with the exact sum's (`--near`).
        let mut r = if total_only {
            Renderer::for_total(gpu, scene, &forest)?
        } else {
            Renderer::new(gpu, scene, &forest)?
        };
        super::print_warnings(super::renderer_warnings(&forest, &r));
        let mut cpu_spans = vec![forest_span];
        cpu_spans.append(&mut r.cpu_spans);
        Ok(Measurement {
            forest,
            scene: scene.clone(),
            moved: scene.clone(),
            orbit: scene.camera.eye - scene.camera.target,
            r,
            cpu_spans,
            frames: Vec::new(),
            frame_ms: Vec::new(),
            passes: BTreeMap::new(),
        })
    }

    /// Frame `f` (the first `a.warmup` are not recorded): the camera and/or the light moved, then
    /// one frame rendered and tone-mapped.
    fn frame(&mut self, gpu: &Gpu, a: &BenchArgs, f: usize) -> Result<()> {
        let sc = &mut self.moved;
        if f > 0 {
            let t = f as f64;
            if matches!(a.motion, Motion::Camera | Motion::Both) {
                let rot = glam::DQuat::from_rotation_y(0.05 * t);
                sc.camera.eye = sc.camera.target + rot * self.orbit;
                self.r.set_view(sc, &self.forest)?;
            }
            if matches!(a.motion, Motion::Light | Motion::Both) {
                if let Some(sun) = sc.sun.as_mut() {
                    sun.azimuth_deg =
                        self.scene.sun.as_ref().map_or(0.0, |s| s.azimuth_deg) + 3.0 * t;
                }
                self.r.set_light(gpu, sc, &self.forest)?;
            }
        }
        let req = FrameRequest::ldr(Component::Total);
        let out = self.r.render(gpu, req)?;
        if f >= a.warmup {
            self.frame_ms.push(out.frame_ms);
            self.frames.push((out.frame_ms, out.gpu_passes.clone()));
            for p in &out.gpu_passes {
                self.passes.entry(p.name.clone()).or_default().push(p.ms);
            }
        }
        Ok(())
    }

    /// The point's figures after its frames (and its indirect image when near radii are compared).
    fn finish(mut self, gpu: &Gpu, a: &BenchArgs) -> Result<Point> {
        let x = self.r.exchange.as_ref().map(|x| x.figures());
        // The indirect image (the light is cached: only the forward pass runs again).
        let indirect = if a.near.is_empty() {
            None
        } else {
            let out = self.r.render(gpu, FrameRequest::float_components())?;
            out.components.map(|c| c.get(Component::Indirect))
        };
        let scene = &self.scene;
        let shadow_map = self.r.shadow_map_texels();
        Ok(Point {
            variant: String::new(),
            mode: x.as_ref().map_or("none".into(), |x| x.mode.to_string()),
            near: match scene.indirect.near {
                None => "all".into(),
                Some(n) => format!("{n} (opening {})", scene.indirect.opening),
            },
            exchange_bytes: x.as_ref().map(|x| x.memory_bytes),
            error_vs_exact: None,
            frame_ratio_to_first: None,
            indirect,
            trees: self.forest.instances.len(),
            leaves: self.forest.leaves.len(),
            sigma: x
                .as_ref()
                .and_then(|x| x.kernel_sigma.iter().flatten().next().copied()),
            neighbours: x.as_ref().map(|x| x.neighbours_per_leaf),
            frame_ms: percentiles(&self.frame_ms),
            passes: self
                .passes
                .into_iter()
                .map(|(k, v)| (k, percentiles(&v)))
                .collect(),
            cpu_spans: self.cpu_spans,
            frames: self.frames,
            exchange: x,
            shadow_map,
            roofline: None,
        })
    }
}

pub fn run(a: BenchArgs) -> Result<()> {
    if a.frames == 0 {
        anyhow::bail!("--frames 0: a bench point needs at least one measured frame");
    }
    let t0 = std::time::Instant::now();
    let base = a.scene.load()?;
    let gpu = super::headless_gpu()?;
    let roofline = measure_roofline(&gpu, &a)?;
    let trees: Vec<Option<u32>> = if a.trees.is_empty() {
        vec![None]
    } else {
        a.trees.iter().copied().map(Some).collect()
    };
    // Numbers or `auto`: the scene's validation names a bad one (`indirect.sigma`).
    let sigmas = axis(&a.sigma);
    let (modes, nears) = (axis(&a.mode), axis(&a.near));
    let named: Vec<Variant> = if a.variants.is_empty() {
        vec![(String::new(), Vec::new())]
    } else {
        a.variants
            .iter()
            .map(|v| parse_variant(v))
            .collect::<Result<_>>()?
    };
    let mut variants: Vec<(&Variant, Option<&str>, Option<&str>)> = Vec::new();
    for v in &named {
        for m in &modes {
            for n in &nears {
                variants.push((v, *m, *n));
            }
        }
    }
    let mut points = Vec::new();
    for s in &sigmas {
        for t in &trees {
            let first = points.len();
            let mut group = Vec::new();
            for ((name, sets), m, n) in &variants {
                let mut set = a.scene.set.clone();
                set.extend(sets.iter().cloned());
                if let Some(m) = m {
                    set.push(format!("indirect.mode={m}"));
                }
                if let Some(n) = n {
                    set.push(format!("indirect.near={n}"));
                }
                if let Some(t) = t {
                    set.push(format!("forest.count={t}"));
                }
                if let Some(s) = s {
                    set.push(format!("indirect.sigma={s}"));
                }
                let scene = match &a.scene.scene {
                    Some(p) => Scene::load(p, &set)?,
                    None => Scene::default_forest(&set)?,
                };
                progress!(
                    "bench: point {}{}: setup …",
                    group.len() + 1,
                    if name.is_empty() {
                        String::new()
                    } else {
                        format!(" ({name})")
                    }
                );
                group.push((
                    name.clone(),
                    Measurement::new(&gpu, &scene, a.near.is_empty())?,
                ));
            }
            let finished = measure_group(&gpu, &a, group, roofline)?;
            let errors = errors_vs_exact(&finished)?;
            let group_first_ms = finished.first().map(|(p, _)| p.frame_ms.0);
            for (i, ((mut p, _), error)) in finished.into_iter().zip(errors).enumerate() {
                p.error_vs_exact = error;
                p.frame_ratio_to_first = group_first_ms.filter(|_| i > 0).map(|b| p.frame_ms.0 / b);
                if !a.json {
                    print_point(&p)?;
                }
                points.push(p);
            }
            if !a.json {
                print_ratios(&points[first..])?;
            }
            for p in &mut points[first..] {
                p.indirect = None;
            }
        }
    }
    let doc = json!({
        "command": "bench",
        "scene": base.source,
        "device": gpu.device_name(),
        "motion": format!("{:?}", a.motion).to_lowercase(),
        "frames": a.frames,
        "warmup": a.warmup,
        "image": { "width": base.camera.width, "height": base.camera.height, "supersample": base.render.supersample },
        "roofline": roofline,
        "points": points.iter().map(point_json).collect::<Vec<Value>>(),
    });
    if let (Some(path), Some(p)) = (&a.timings, points.last()) {
        write_trace(&gpu, &base, p, t0, path)?;
    }
    if let Some(dir) = &a.out {
        write_sweep(dir, &points, &doc)?;
    }
    if a.json {
        out!("{}", serde_json::to_string_pretty(&doc)?);
    }
    super::finish(gpu)
}

/// One axis of the bench from its flag's values: `None` alone (the scene's own) when none is
/// given.
fn axis(values: &[String]) -> Vec<Option<&str>> {
    if values.is_empty() {
        vec![None]
    } else {
        values.iter().map(|v| Some(v.as_str())).collect()
    }
}

/// The device's roofline (`--roofline`): its FMA rate and memory bandwidth.
fn measure_roofline(gpu: &Gpu, a: &BenchArgs) -> Result<Option<crate::passes::roofline::Roofline>> {
    if !a.roofline {
        return Ok(None);
    }
    progress!("bench: measuring the roofline …");
    let r = crate::passes::roofline::Roofline::measure(gpu).context("measuring the roofline")?;
    if !a.json {
        out!(
            "roofline on {}: FMA {:.1} GFLOP/s, memory {:.1} GB/s",
            gpu.device_name(),
            r.fma_gflops,
            r.bandwidth_gbs
        );
    }
    Ok(Some(r))
}

/// Runs a group's frames, each point in turn frame by frame (see `Measurement`), and finishes
/// each point with its image size.
fn measure_group(
    gpu: &Gpu,
    a: &BenchArgs,
    mut group: Vec<(String, Measurement)>,
    roofline: Option<crate::passes::roofline::Roofline>,
) -> Result<Vec<(Point, (u32, u32))>> {
    for f in 0..a.warmup + a.frames {
        progress!(
            "bench: frame {}/{} of {} points …",
            f + 1,
            a.warmup + a.frames,
            group.len()
        );
        for (_, m) in &mut group {
            m.frame(gpu, a, f)?;
        }
    }
    let mut finished = Vec::with_capacity(group.len());
    for (name, m) in group {
        let size = (m.scene.camera.width, m.scene.camera.height);
        let mut p = m.finish(gpu, a)?;
        p.variant = name;
        p.roofline = roofline.map(|r| exchange_roofline(&p, r));
        finished.push((p, size));
    }
    Ok(finished)
}

/// Each point's indirect image against the exact sum's (`near = all`) of its own variant and
/// mode, wherever that point stands in the group.
fn errors_vs_exact(finished: &[(Point, (u32, u32))]) -> Result<Vec<Option<f64>>> {
    finished
        .iter()
        .map(|(p, (w, h))| {
            let exact = finished
                .iter()
                .map(|(q, _)| q)
                .find(|q| q.near == "all" && q.variant == p.variant && q.mode == p.mode)
                .and_then(|q| q.indirect.as_ref());
            match (exact, &p.indirect) {
                (Some(e), Some(img)) => Ok(Some(metrics::compare(img, e, *w, *h)?.relative_rmse)),
                _ => Ok(None),
            }
        })
        .collect::<Result<Vec<_>>>()
}

/// The frame-time ratio of each point of a group to its first.
fn print_ratios(points: &[Point]) -> Result<()> {
    let Some((base, rest)) = points.split_first() else {
        return Ok(());
    };
    for p in rest {
        out!(
            "  frame-time ratio {}{} near {} / {}{} near {}: {:.2}× (speed-up {:.2}×)",
            label(p),
            p.mode,
            p.near,
            label(base),
            base.mode,
            base.near,
            p.frame_ms.0 / base.frame_ms.0,
            base.frame_ms.0 / p.frame_ms.0
        );
    }
    Ok(())
}

/// `--timings`: the trace of the last point.
fn write_trace(
    gpu: &Gpu,
    base: &Scene,
    p: &Point,
    t0: std::time::Instant,
    path: &std::path::Path,
) -> Result<()> {
    let device = gpu.device_name();
    super::output::Trace {
        device: &device,
        driver: gpu.driver_info(),
        scene: base,
        cpu_spans: &p.cpu_spans,
        frames: p.frames.iter().map(|(ms, g)| (*ms, g.as_slice())).collect(),
        trees: p.trees,
        leaves: p.leaves,
        exchange: p.exchange.as_ref(),
        // As for `render`: the whole command so far (every point, not only the traced one).
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
    }
    .write(path)?;
    Ok(())
}

/// A `--variant`: its name and its `--set`s.
type Variant = (String, Vec<String>);

/// `NAME:key=value;key=value` of `--variant` into the name and its `--set`s.
fn parse_variant(v: &str) -> Result<Variant> {
    let (name, sets) = v.split_once(':').with_context(|| {
        format!("--variant {v}: expected NAME:key=value;key=value (the sets may be empty)")
    })?;
    if name.is_empty() {
        anyhow::bail!("--variant {v}: the variant needs a name before the colon");
    }
    let sets: Vec<String> = sets
        .split(';')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect();
    if let Some(bad) = sets.iter().find(|s| !s.contains('=')) {
        anyhow::bail!("--variant {v}: `{bad}` is not key=value");
    }
    Ok((name.to_string(), sets))
}

/// `NAME: ` of a point's variant, or nothing.
fn label(p: &Point) -> String {
    if p.variant.is_empty() {
        String::new()
    } else {
        format!("{}: ", p.variant)
    }
}

fn point_json(p: &Point) -> Value {
    let trio = |(m, lo, hi): (f64, f64, f64)| json!({"median": m, "p5": lo, "p95": hi});
    json!({
        "variant": p.variant,
        "mode": p.mode,
        "near": p.near,
        "exchange_bytes": p.exchange_bytes,
        "exchange": p.exchange,
        "shadow_map": p.shadow_map,
        "indirect_relative_rmse_vs_exact": p.error_vs_exact,
        "trees": p.trees,
        "leaves": p.leaves,
        "sigma": p.sigma,
        "neighbours_per_leaf": p.neighbours,
        "frame_ms": trio(p.frame_ms),
        "frame_time_ratio_to_first": p.frame_ratio_to_first,
        "gpu_ms": p.passes.iter().map(|(k, v)| (k.clone(), trio(*v))).collect::<serde_json::Map<_, _>>(),
        "cpu_ms": p.cpu_spans.iter().map(|c| (c.name.clone(), json!(c.ms))).collect::<serde_json::Map<_, _>>(),
        "leaves_per_second_indirect": p.passes.get(FramePass::Indirect.name()).map(|v| p.leaves as f64 / (v.0 * 1e-3)),
        "roofline": p.roofline,
    })
}

fn print_point(p: &Point) -> Result<()> {
    out!(
        "{}{} near {}: {} trees, {} leaves, σ {}, {} terms/leaf: frame {:.2} ms (p5 {:.2}, p95 {:.2}), exchange {:.1} MiB, indirect vs exact {}",
        label(p),
        p.mode,
        p.near,
        p.trees,
        p.leaves,
        p.sigma.map_or("-".into(), |s| format!("{s}")),
        p.neighbours.map_or("-".into(), |n| format!("{n:.0}")),
        p.frame_ms.0,
        p.frame_ms.1,
        p.frame_ms.2,
        p.exchange_bytes.unwrap_or(0) as f64 / (1 << 20) as f64,
        p.error_vs_exact
            .map_or("-".into(), |e| format!("{:.3} % relative RMSE", 100.0 * e))
    );
    let setup: Vec<String> = p
        .cpu_spans
        .iter()
        .map(|c| format!("{} {:.1} ms", c.name, c.ms))
        .collect();
    out!("  setup: {}", setup.join(", "));
    for (name, (m, lo, hi)) in &p.passes {
        out!("  {name:<12} {m:>10.3} ms  (p5 {lo:.3}, p95 {hi:.3})");
    }
    if let Some(r) = p.roofline.as_ref().filter(|r| !r.is_null()) {
        let f = |k: &str| r[k].as_f64().unwrap_or(0.0);
        let (terms, rate) = (f("terms_per_element"), f("terms_per_second"));
        if r["pair_cache_gbs"].is_null() {
            out!(
                "  exchange: {terms:.0} terms/element, {rate:.3e} terms/s, {:.2} GFLOP/s = {:.1} % of the FMA peak",
                f("exchange_gflops"),
                100.0 * f("fraction_of_fma_peak")
            );
        } else {
            out!(
                "  exchange: {terms:.0} terms/element, {rate:.3e} terms/s, cached pair weights read at {:.2} GB/s = {:.1} % of the copy bandwidth",
                f("pair_cache_gbs"),
                100.0 * f("fraction_of_bandwidth")
            );
        }
    }
    Ok(())
}

fn write_sweep(dir: &std::path::Path, points: &[Point], doc: &Value) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    let mut md = String::from("| variant | mode | near | trees | leaves | σ | terms/leaf | frame ms (median) | p5 | p95 | frame ratio to first | indirect ms | exchange MiB | indirect rel. RMSE vs exact |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut csv = String::from(
        "variant,mode,near,trees,leaves,sigma,neighbours_per_leaf,frame_ms_median,frame_ms_p5,frame_ms_p95,frame_time_ratio_to_first,indirect_ms,exchange_bytes,indirect_relative_rmse_vs_exact\n",
    );
    for p in points {
        let s = p.sigma.map_or(String::new(), |s| s.to_string());
        let n = p.neighbours.map_or(String::new(), |n| format!("{n:.0}"));
        let ind = p
            .passes
            .get(FramePass::Indirect.name())
            .map_or(String::new(), |v| format!("{:.1}", v.0));
        let mib = p.exchange_bytes.map_or(String::new(), |b| {
            format!("{:.1}", b as f64 / (1 << 20) as f64)
        });
        let err = p
            .error_vs_exact
            .map_or(String::new(), |e| format!("{e:.5}"));
        let ratio = p
            .frame_ratio_to_first
            .map_or(String::new(), |r| format!("{r:.3}"));
        md += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {ratio} | {ind} | {mib} | {err} |\n",
            p.variant,
            p.mode, p.near, p.trees, p.leaves, s, n, p.frame_ms.0, p.frame_ms.1, p.frame_ms.2
        );
        csv += &format!(
            "{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{ratio},{ind},{},{err}\n",
            csv_field(&p.variant),
            p.mode,
            csv_field(&p.near),
            p.trees,
            p.leaves,
            s,
            n,
            p.frame_ms.0,
            p.frame_ms.1,
            p.frame_ms.2,
            p.exchange_bytes.unwrap_or(0)
        );
    }
    let w = |name: &str, text: &str| {
        std::fs::write(dir.join(name), text)
            .with_context(|| format!("{}: cannot write", dir.join(name).display()))
    };
    w("bench.md", &md)?;
    w("bench.csv", &csv)?;
    w("bench.json", &serde_json::to_string_pretty(doc)?)?;
    plot_scaling(&dir.join("bench.svg"), points)
}

/// A CSV field (RFC 4180): quoted, with its quotes doubled, when it holds a comma, a quote or a
/// line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Frame time against tree count (thesis Figure 5-1), or against σ when only σ varies, one line
/// per (σ, mode, near).
fn plot_scaling(path: &std::path::Path, points: &[Point]) -> Result<()> {
    use plotters::prelude::*;
    let by_sigma = points.iter().all(|p| p.trees == points[0].trees)
        && points.iter().any(|p| p.sigma != points[0].sigma);
    let x_of = |p: &Point| {
        if by_sigma {
            p.sigma.unwrap_or(0.0)
        } else {
            p.trees as f64
        }
    };
    let mut series: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for p in points {
        let near = if p.near == "all" {
            String::new()
        } else {
            format!(", near {}", p.near)
        };
        let key = if by_sigma {
            format!("{}{}{near}", label(p), p.mode)
        } else {
            format!(
                "{}σ = {} m, {}{near}",
                label(p),
                p.sigma.map_or("-".into(), |s| s.to_string()),
                p.mode
            )
        };
        series.entry(key).or_default().push((x_of(p), p.frame_ms.0));
    }
    let x_max = points.iter().map(x_of).fold(1e-3, f64::max) * 1.05;
    let y_max = points.iter().map(|p| p.frame_ms.0).fold(1e-3, f64::max) * 1.1;
    let caption = if by_sigma {
        "Frame time against σ"
    } else {
        "Frame time against forest size"
    };
    let x_desc = if by_sigma { "σ (m)" } else { "trees" };
    super::output::svg_chart(
        path,
        (800, 500),
        (caption, 22),
        (x_max, y_max),
        (x_desc, "frame time (ms, median)"),
        |chart| {
            for (i, (name, pts)) in series.iter().enumerate() {
                let colour = Palette99::pick(i).to_rgba();
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))?
                    .label(name.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
            }
            Ok(())
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_with_commas_or_quotes_are_quoted() {
        assert_eq!(csv_field("after"), "after");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
    }
}
