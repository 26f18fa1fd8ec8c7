//! `sylva reference` (the path-traced ground truth) and `sylva compare` (docs/metrics.md).

use super::output;
use crate::forest::Forest;
use crate::metrics;
use crate::reference::{ReferenceOptions, ReferenceScene, SamplerKind};
use crate::renderer::Component;
use anyhow::{bail, Result};
use serde_json::json;
use std::path::PathBuf;

/// The light components a path tracer can show (`render`'s, without its false-colour neighbours
/// view: the reference has no exchange).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LightComponent {
    Total,
    Sun,
    Sky,
    Direct,
    Indirect,
}

impl From<LightComponent> for Component {
    fn from(c: LightComponent) -> Component {
        match c {
            LightComponent::Total => Component::Total,
            LightComponent::Sun => Component::Sun,
            LightComponent::Sky => Component::Sky,
            LightComponent::Direct => Component::Direct,
            LightComponent::Indirect => Component::Indirect,
        }
    }
}

/// `--sampler` (`reference::SamplerKind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SamplerArg {
    Sobol,
    Independent,
}

impl From<SamplerArg> for SamplerKind {
    fn from(s: SamplerArg) -> SamplerKind {
        match s {
            SamplerArg::Sobol => SamplerKind::Sobol,
            SamplerArg::Independent => SamplerKind::Independent,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct ReferenceArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Samples per pixel.
    #[arg(long, default_value_t = 64)]
    pub spp: u32,
    /// Output image: `.exr` (linear radiance) or `.png` (exposure, clamp, sRGB).
    #[arg(long)]
    pub out: PathBuf,
    /// Which light the image shows (the same split as `render`).
    #[arg(long, value_enum, default_value_t = LightComponent::Total)]
    pub component: LightComponent,
    /// Seed of the random streams (the same seed gives the same image).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Most surface vertices on a path.
    #[arg(long, default_value_t = 64)]
    pub max_depth: u32,
    /// Which numbers the paths draw: Owen-scrambled Sobol points (stratified across a pixel's
    /// samples) or independent ones (earlier versions' sampler), docs/reference.md.
    #[arg(long, value_enum, default_value_t = SamplerArg::Sobol)]
    pub sampler: SamplerArg,
    /// Also write the surface classes the camera rays first hit (an EXR: per pixel the fraction
    /// of leaves, bark and ground in R, G, B; the sky the rest), for `sylva compare --classes`.
    #[arg(long)]
    pub classes: Option<PathBuf>,
    /// Print one JSON object with the figures (rays per second …).
    #[arg(long)]
    pub json: bool,
}

pub fn reference(a: ReferenceArgs) -> Result<()> {
    if a.spp == 0 || a.max_depth == 0 {
        bail!("--spp and --max-depth must be at least 1");
    }
    let kind = super::image_kind(&a.out)?;
    if let Some(c) = &a.classes {
        if super::image_kind(c)? != super::ImageKind::Exr {
            bail!(
                "{}: --classes writes an EXR (fractions, not a display image)",
                c.display()
            );
        }
    }
    let component = Component::from(a.component);
    let scene = a.scene.load()?;
    let forest = Forest::build(&scene)?;
    super::print_warnings(&forest.warnings);
    let rs = ReferenceScene::new(&scene, &forest)?;
    let opts = ReferenceOptions {
        spp: a.spp,
        seed: a.seed,
        max_depth: a.max_depth,
        progress: !a.json && super::show_progress(),
        sampler: a.sampler.into(),
    };
    let imgs = rs.render(&opts)?;
    let img = imgs.get(component);
    let (w, h) = (scene.camera.width, scene.camera.height);
    match kind {
        super::ImageKind::Exr => output::write_exr(&a.out, w, h, &img)?,
        super::ImageKind::Png => {
            // The display transform `render` applies (docs/lighting.md "Display"), metered on
            // the same light.
            let exposure =
                crate::camera::scene_exposure(&scene, || rs.sky().map(|s| s.project_sh9()));
            let png = output::to_srgb8(&img, exposure, scene.camera.display);
            output::write_png(&a.out, w, h, &png)?
        }
    }
    if let Some(c) = &a.classes {
        output::write_exr(c, w, h, &imgs.classes)?;
    }
    if a.json {
        let doc = json!({
            "command": "reference",
            "scene": scene.source,
            "out": a.out.display().to_string(),
            "component": component,
            "image": { "width": w, "height": h },
            "sampler": SamplerKind::from(a.sampler).name(),
            "stats": imgs.stats,
        });
        out!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        progress!(
            "{}: {} spp, {:.2} s, {:.2} M rays/s",
            a.out.display(),
            imgs.stats.spp,
            imgs.stats.seconds,
            imgs.stats.rays_per_second / 1e6
        );
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// The image under test: an EXR of linear radiance. A PNG is read too (sRGB-decoded), but
    /// it holds the clamped display image, so the metrics then measure that, not the radiance.
    pub a: PathBuf,
    /// The reference, read as A is.
    pub b: PathBuf,
    /// Write a false-colour per-pixel error heat map (a .png).
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// Upper end of the heat map's scale (display-value error, finite and > 0), default 0.25.
    #[arg(long, value_parser = positive_finite)]
    pub heatmap_max: Option<f32>,
    /// Write A as the metric sees it (exposure 0.18 / mean luminance of B, clamp, sRGB) to a .png.
    #[arg(long)]
    pub png_a: Option<PathBuf>,
    /// Write B the same way.
    #[arg(long)]
    pub png_b: Option<PathBuf>,
    /// Also score each surface class (leaves, bark, ground) apart, by the class image `sylva
    /// reference --classes` wrote for the same camera.
    #[arg(long)]
    pub classes: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `--heatmap-max`: a finite number above zero.
fn positive_finite(s: &str) -> std::result::Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(_) => Err(format!("{s} is not a finite number above 0")),
        Err(e) => Err(format!("{s}: {e}")),
    }
}

pub fn compare(a: CompareArgs) -> Result<()> {
    // Every output name is checked before any work, so that a bad one costs nothing and leaves
    // no file behind.
    for (what, path) in [
        ("the heat map", &a.heatmap),
        ("--png-a", &a.png_a),
        ("--png-b", &a.png_b),
    ] {
        if let Some(p) = path {
            super::require_png(p, what)?;
        }
    }
    let (wa, ha, ia) = metrics::read_exr(&a.a)?;
    let (wb, hb, ib) = metrics::read_exr(&a.b)?;
    if (wa, ha) != (wb, hb) {
        bail!(
            "{} is {wa}×{ha} but {} is {wb}×{hb}: images must have the same size",
            a.a.display(),
            a.b.display()
        );
    }
    let m = metrics::compare(&ia, &ib, wa, ha)?;
    let classes = match &a.classes {
        None => None,
        Some(path) => {
            let (wc, hc, ic) = metrics::read_exr(path)?;
            if (wc, hc) != (wa, ha) {
                bail!(
                    "{} is {wc}×{hc} but the images are {wa}×{ha}: the class image must come from the same camera",
                    path.display()
                );
            }
            Some(metrics::class_figures(&ia, &ib, &ic, wa, ha)?)
        }
    };
    for (path, img) in [(&a.png_a, &ia), (&a.png_b, &ib)] {
        if let Some(p) = path {
            output::write_png(
                p,
                wa,
                ha,
                &output::to_srgb8(img, m.exposure as f32, crate::display::ToneCurve::Clamp),
            )?;
        }
    }
    if let Some(hm) = &a.heatmap {
        let rgba = metrics::error_heatmap(&ia, &ib, wa, ha, a.heatmap_max)?;
        output::write_png(hm, wa, ha, &rgba)?;
    }
    let by_class = classes.map(|c| {
        metrics::CLASSES
            .iter()
            .zip(c)
            .map(|(name, f)| (name.to_string(), json!(f)))
            .collect::<serde_json::Map<_, _>>()
    });
    if a.json {
        let mut doc = json!({
            "a": a.a.display().to_string(),
            "b": a.b.display().to_string(),
            "rmse": m.rmse,
            "ssim": m.ssim,
            "relative_rmse": m.relative_rmse,
            "mean_ratio": m.mean_ratio,
            "exposure": m.exposure,
        });
        if let Some(c) = by_class {
            doc["classes"] = serde_json::Value::Object(c);
        }
        out!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        out!(
            "RMSE {:.5}  SSIM {:.4}  relative RMSE {:.5}  mean ratio {:.4}",
            m.rmse,
            m.ssim,
            m.relative_rmse,
            m.mean_ratio
        );
        for (name, f) in classes.iter().flat_map(|c| metrics::CLASSES.iter().zip(c)) {
            out!(
                "  {name}: coverage {:.3}  mean ratio {:.4}  relative RMSE {:.5}",
                f.coverage,
                f.mean_ratio,
                f.relative_rmse
            );
        }
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct FluxesArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Sun rays traced (split evenly over the three colour channels).
    #[arg(long, default_value_t = 300_000)]
    pub rays: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The budget by the approximation instead (GPU): the exchange's energy balance over the
    /// middle cell of the plot tiled `--tiles` times, after each bounce up to `indirect.bounces`.
    #[arg(long)]
    pub approximation: bool,
    /// The leaves' absorption in this many equal height layers between the lowest and the
    /// highest leaf centre, as well (an absorption profile; both estimators).
    #[arg(long, default_value_t = 0)]
    pub layers: usize,
    /// With `--approximation`: cells per side of the tiled plot (odd; the middle one is
    /// measured). Default: enough for four canopy heights of neighbours around it, at most 9.
    #[arg(long, requires = "approximation")]
    pub tiles: Option<u32>,
    /// Print the figures as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// `sylva fluxes`: the plot's hemispherical flux budget by counting (docs/canopy.md), or by the
/// approximation's exchange (`--approximation`).
pub fn fluxes(a: FluxesArgs) -> Result<()> {
    if a.rays == 0 {
        bail!("--rays must be at least 1");
    }
    let (scene, forest) = plot_scene(&a.scene)?;
    if a.approximation {
        return approximation_fluxes(&a, &scene, &forest);
    }
    let start = std::time::Instant::now();
    let f = crate::reference::flux::trace_with_layers(&scene, &forest, a.rays, a.seed, a.layers)?;
    let seconds = start.elapsed().as_secs_f64();
    if a.json {
        return print_traced("fluxes", &scene, a.seed, seconds, json!({ "fluxes": f }));
    }
    println!(
        "{}: periodic cell {} m, {} rays per channel, {seconds:.1} s (fractions of the incident sun flux, ± 1 standard error)",
        scene.source, f.cell, f.rays_per_channel
    );
    println!("| | red | green | blue |\n|---|---|---|---|");
    for (name, x) in [
        ("albedo", &f.albedo),
        ("absorbed by the leaves", &f.absorbed_by_leaves),
        ("absorbed by the soil", &f.absorbed_by_soil),
        ("reaching the soil", &f.reaching_soil),
    ] {
        let cells: Vec<String> = (0..3)
            .map(|k| format!("{:.4} ± {:.4}", x.value[k], x.standard_error[k]))
            .collect();
        println!("| {name} | {} |", cells.join(" | "));
    }
    if !f.absorbed_by_layer.is_empty() {
        println!("\n| layer (m above the ground) | absorbed by its leaves: red | green | blue |\n|---|---|---|---|");
        for l in f.absorbed_by_layer.iter().rev() {
            let cells: Vec<String> = (0..3)
                .map(|k| {
                    format!(
                        "{:.4} ± {:.4}",
                        l.absorbed.value[k], l.absorbed.standard_error[k]
                    )
                })
                .collect();
            println!("| {:.2}–{:.2} | {} |", l.bottom, l.top, cells.join(" | "));
        }
    }
    if f.truncated > 0 {
        eprintln!(
            "warning: {} rays reached {} interactions and were counted as absorbed by the leaves",
            f.truncated,
            crate::reference::flux::MAX_INTERACTIONS
        );
    }
    Ok(())
}

/// `f` on a headless device: its result, the device, and the seconds it took.
fn on_the_gpu<T>(
    f: impl FnOnce(&crate::gpu::Gpu) -> Result<T, crate::renderer::RenderError>,
) -> Result<(T, crate::gpu::Gpu, f64)> {
    let gpu = super::headless_gpu()?;
    let start = std::time::Instant::now();
    let value = f(&gpu)?;
    Ok((value, gpu, start.elapsed().as_secs_f64()))
}

/// The JSON of a plot command's approximation (`fluxes`, `brf` with `--approximation`).
/// The JSON of a periodic-plot command the path tracer answered: the command, the scene, the
/// seed and the seconds it took, and `figures`' fields.
fn print_traced(
    command: &str,
    scene: &crate::scene::Scene,
    seed: u64,
    seconds: f64,
    figures: serde_json::Value,
) -> Result<()> {
    let mut doc = json!({
        "command": command,
        "scene": scene.source,
        "seed": seed,
        "seconds": seconds,
    });
    if let (Some(doc), serde_json::Value::Object(figures)) = (doc.as_object_mut(), figures) {
        doc.extend(figures);
    }
    println!("{}", serde_json::to_string_pretty(&doc)?);
    Ok(())
}

fn print_approximation(
    command: &str,
    scene: &crate::scene::Scene,
    gpu: &crate::gpu::Gpu,
    seconds: f64,
    figures: &impl serde::Serialize,
) -> Result<()> {
    println!(
        "{}",
        serde_json::to_string_pretty(&json!({
            "command": command,
            "estimator": "approximation",
            "scene": scene.source,
            "device": gpu.device_name(),
            "seconds": seconds,
            "approximation": figures,
        }))?
    );
    Ok(())
}

/// `sylva fluxes --approximation`: the exchange's budget per bounce count (docs/canopy.md).
fn approximation_fluxes(
    a: &FluxesArgs,
    scene: &crate::scene::Scene,
    forest: &Forest,
) -> Result<()> {
    let (b, gpu, seconds) = on_the_gpu(|gpu| {
        crate::renderer::plot::plot_budget(gpu, scene, forest, a.tiles, a.layers)
    })?;
    for w in &b.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        return print_approximation("fluxes", scene, &gpu, seconds, &b);
    }
    println!(
        "{}: periodic cell {} m tiled {t} × {t}, the middle cell's {} leaves, {} ground patches and {} bark vertices, {seconds:.1} s on {} (fractions of the incident sun flux, green band)",
        scene.source,
        b.cell,
        b.elements[0],
        b.elements[1],
        b.elements[2],
        gpu.device_name(),
        t = b.tiles,
    );
    println!("| bounces | intercepted | albedo (reflected to the sky) | escaped (received by no element) | absorbed by the leaves | absorbed by the soil | absorbed by the bark | in flight | reaching the soil |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for x in &b.budgets {
        println!(
            "| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |",
            x.bounces,
            x.intercepted[1],
            x.reflected[1],
            x.escaped[1],
            x.absorbed_by_leaves[1],
            x.absorbed_by_soil[1],
            x.absorbed_by_bark[1],
            x.in_flight[1],
            x.reaching_soil[1]
        );
    }
    if !b.absorbed_by_layer.is_empty() {
        println!("\n| layer (m above the ground) | absorbed by its leaves after the last bounce: red | green | blue |\n|---|---|---|---|");
        for l in b.absorbed_by_layer.iter().rev() {
            println!(
                "| {:.2}–{:.2} | {:.4} | {:.4} | {:.4} |",
                l.bottom, l.top, l.absorbed[0], l.absorbed[1], l.absorbed[2]
            );
        }
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct BrfArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// View zenith angles in degrees: a list (`0,30,60`) or `FROM:TO:STEP` (`-75:75:15`); a
    /// negative zenith looks from the opposite azimuth (the principal-plane convention).
    #[arg(long, default_value = "-75:75:15", allow_hyphen_values = true)]
    pub zenith: String,
    /// View azimuths in degrees (a list), the sun's convention (docs/lighting.md).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0",
        allow_hyphen_values = true
    )]
    pub azimuth: Vec<f64>,
    /// Camera rays per direction (split evenly over the three colour channels).
    #[arg(long, default_value_t = 30_000)]
    pub rays: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The BRF by the approximation instead (GPU): one orthographic image per direction of the
    /// plot tiled `--tiles` times, averaged over the middle cell.
    #[arg(long)]
    pub approximation: bool,
    /// With `--approximation`: cells per side of the tiled plot (odd). Default: as
    /// `fluxes --approximation`.
    #[arg(long, requires = "approximation")]
    pub tiles: Option<u32>,
    /// With `--approximation`: pixels per side of each direction's image.
    #[arg(long, default_value_t = 256, requires = "approximation")]
    pub pixels: u32,
    /// Print JSON on stdout instead of CSV.
    #[arg(long)]
    pub json: bool,
}

/// `--zenith`: a list, or `FROM:TO:STEP` (inclusive of TO when the steps land on it).
fn zenith_list(spec: &str) -> Result<Vec<f64>> {
    let num = |s: &str| -> Result<f64> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| anyhow::anyhow!("--zenith: `{s}` is not a number"))
    };
    let out: Vec<f64> = match spec.split(':').collect::<Vec<_>>()[..] {
        [a, b, step] => {
            let (a, b, step) = (num(a)?, num(b)?, num(step)?);
            if step <= 0.0 || b < a {
                bail!("--zenith {spec}: FROM:TO:STEP needs FROM ≤ TO and STEP > 0");
            }
            let n = ((b - a) / step + 1e-9).floor() as usize;
            if n > 10_000 {
                bail!("--zenith {spec}: more than 10,000 directions");
            }
            (0..=n).map(|k| a + k as f64 * step).collect()
        }
        [_] => spec.split(',').map(num).collect::<Result<_>>()?,
        _ => bail!("--zenith {spec}: a list (0,30,60) or FROM:TO:STEP (-75:75:15)"),
    };
    if let Some(z) = out.iter().find(|z| z.abs() >= 90.0) {
        bail!("--zenith: {z}° is not above the horizon (|zenith| < 90°)");
    }
    Ok(out)
}

/// `sylva brf`: the plot's bidirectional reflectance factor per view direction (docs/canopy.md).
pub fn brf(a: BrfArgs) -> Result<()> {
    if a.rays == 0 {
        bail!("--rays must be at least 1");
    }
    let zeniths = zenith_list(&a.zenith)?;
    if let Some(az) = a.azimuth.iter().find(|x| !x.is_finite()) {
        bail!("--azimuth: {az} is not finite");
    }
    let (scene, forest) = plot_scene(&a.scene)?;
    let views: Vec<(f64, f64)> = a
        .azimuth
        .iter()
        .flat_map(|&az| {
            zeniths.iter().map(move |&z| {
                if z < 0.0 {
                    (-z, (az + 180.0).rem_euclid(360.0))
                } else {
                    (z, az)
                }
            })
        })
        .collect();
    if a.approximation {
        if a.pixels == 0 {
            bail!("--pixels must be at least 1");
        }
        let (b, gpu, seconds) = on_the_gpu(|gpu| {
            crate::renderer::plot::plot_brf(gpu, &scene, &forest, &views, a.tiles, a.pixels)
        })?;
        for w in &b.warnings {
            eprintln!("warning: {w}");
        }
        if a.json {
            return print_approximation("brf", &scene, &gpu, seconds, &b);
        }
        println!("zenith_deg,azimuth_deg,brf_r,brf_g,brf_b,pixels");
        for x in &b.brf {
            println!(
                "{},{},{:.6},{:.6},{:.6},{}",
                x.zenith_deg, x.azimuth_deg, x.value[0], x.value[1], x.value[2], x.pixels
            );
        }
        return Ok(());
    }
    let start = std::time::Instant::now();
    let plot = crate::reference::flux::PeriodicPlot::new(&scene, &forest)?;
    let brfs = crate::reference::flux::brf(&plot, &views, a.rays, a.seed);
    let seconds = start.elapsed().as_secs_f64();
    if a.json {
        let figures = json!({ "rays_per_direction": a.rays, "brf": brfs });
        return print_traced("brf", &scene, a.seed, seconds, figures);
    }
    println!("zenith_deg,azimuth_deg,brf_r,brf_g,brf_b,se_r,se_g,se_b");
    for b in &brfs {
        println!(
            "{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            b.zenith_deg,
            b.azimuth_deg,
            b.value[0],
            b.value[1],
            b.value[2],
            b.standard_error[0],
            b.standard_error[1],
            b.standard_error[2]
        );
    }
    Ok(())
}

/// The scene and forest of a periodic-plot command (`fluxes`, `brf`), the forest's warnings on
/// stderr.
fn plot_scene(args: &super::SceneArgs) -> Result<(crate::scene::Scene, Forest)> {
    let scene = args.load()?;
    let forest = Forest::build(&scene)?;
    for w in &forest.warnings {
        eprintln!("warning: {w}");
    }
    Ok((scene, forest))
}
