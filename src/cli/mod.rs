//! The `sylva` command line (docs/cli.md). Errors reach the user as one message; never a panic.

/// `eprintln!` for progress (lines that say what is under way, summaries of what was written):
/// silent with `--quiet`. Warnings and errors do not go through it.
macro_rules! progress {
    ($($arg:tt)*) => {{
        if $crate::cli::show_progress() {
            eprintln!($($arg)*);
        }
    }};
}

/// `println!` for the command's data on standard output, returning the write's error to the
/// caller (`?`) instead of panicking: a reader that has gone (`sylva render --json | head`) ends
/// the command through [`run`]'s callers, which treat a broken pipe as success, with every Vulkan
/// object released on the way out.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)?
    }};
}

mod bench;
mod export;
mod output;
mod reference;
mod sweep;
mod view;

use crate::gpu::Gpu;
use crate::renderer::{render_once, render_total_once, Component, FrameRequest};
use crate::scene::Scene;
use anyhow::{bail, Context as _, Result};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(
    name = "sylva",
    version,
    about = "Real-time forest lighting on Vulkan (after Abbas 2018)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Run on the Vulkan device whose name contains NAME (case-insensitive), e.g. `llvmpipe`;
    /// an error, listing the devices, if none does. Overrides `SYLVA_DEVICE`.
    #[arg(long, global = true, value_name = "NAME")]
    pub device: Option<String>,
    /// Worker threads for the CPU work (path tracer, forest and exchange set-up). Default: one
    /// per core, or `RAYON_NUM_THREADS`.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    /// No progress on stderr (lines, bars, summaries); warnings and errors still print.
    #[arg(long, short, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// More log on stderr: `-v` info, `-vv` debug, `-vvv` trace. Overrides `SYLVA_LOG`.
    #[arg(long, short, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
}

impl Cli {
    /// The `tracing` filter for the log on stderr: from `-v`, else `SYLVA_LOG`, else `warn`.
    pub fn log_filter(&self) -> tracing_subscriber::EnvFilter {
        use tracing_subscriber::EnvFilter;
        match self.verbose {
            0 => match std::env::var("SYLVA_LOG") {
                Ok(v) if !v.is_empty() => EnvFilter::try_new(&v).unwrap_or_else(|e| {
                    eprintln!("warning: SYLVA_LOG={v} is not a log filter ({e}); using `warn`");
                    EnvFilter::new("warn")
                }),
                _ => EnvFilter::new("warn"),
            },
            1 => EnvFilter::new("info"),
            2 => EnvFilter::new("debug"),
            _ => EnvFilter::new("trace"),
        }
    }
}

/// `--quiet`: set once by [`run`], read by [`progress!`] and the path tracer's bar.
static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// `--device`, set once by [`run`].
static DEVICE: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

/// True unless `--quiet`.
pub(crate) fn show_progress() -> bool {
    !QUIET.load(std::sync::atomic::Ordering::Relaxed)
}

/// Vulkan options of this run: validation from `SYLVA_VALIDATION`, the device from `--device`,
/// else `SYLVA_DEVICE`.
pub(crate) fn gpu_options() -> crate::gpu::GpuOptions {
    let mut o = crate::gpu::GpuOptions::from_env();
    if let Some(Some(d)) = DEVICE.get() {
        o.device = Some(d.clone());
    }
    o
}

/// A headless device for this run ([`gpu_options`]).
pub(crate) fn headless_gpu() -> Result<Gpu> {
    Gpu::new(&gpu_options()).context("starting Vulkan")
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene (the embedded default forest when none is given) to PNG or EXR.
    Render(RenderArgs),
    /// Render frames with the camera and/or the light moving; per-pass GPU times and frame times.
    Bench(bench::BenchArgs),
    /// Path-trace the ground truth of a scene (CPU, progress bar) with the same component split.
    Reference(reference::ReferenceArgs),
    /// Compare an image with a reference: RMSE, SSIM, relative RMSE; optional error heat map.
    Compare(reference::CompareArgs),
    /// A canopy plot's flux budget (albedo, absorbed, reaching the soil) by tracing the sun's
    /// light through it, the ground square a periodic cell (CPU).
    Fluxes(reference::FluxesArgs),
    /// A canopy plot's bidirectional reflectance factor per view direction (CSV or JSON), the
    /// ground square a periodic cell (CPU path tracing).
    Brf(reference::BrfArgs),
    /// The speed/accuracy trade: the approximation along axes against the reference, one run.
    Sweep(sweep::SweepArgs),
    /// Write the scene as a `sylva-export/1` folder (scene.json, world-space OBJ, sky image).
    Export(export::ExportArgs),
    /// Write one procedural species as a card tree asset (OBJ + MTL and glTF 2.0, textures),
    /// as tree tools make them: its leaves on alpha-cut cards, its bark textured.
    ExportTree(export::ExportTreeArgs),
    /// Open the forest in a window: fly, move the sun, change σ, see every component live.
    View(view::ViewArgs),
}

/// Options every command that reads a scene shares.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// Scene file (TOML, docs/scene.md); the embedded default forest when omitted.
    pub scene: Option<PathBuf>,
    /// Override any scene key: `--set indirect.sigma=2 --set sun.irradiance=[3,3,3]`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl SceneArgs {
    pub fn load(&self) -> Result<Scene> {
        Ok(match &self.scene {
            Some(p) => Scene::load(p, &self.set)?,
            None => Scene::default_forest(&self.set)?,
        })
    }
}

/// `--component`: the neutral [`Component`] itself, its names its own ([`Component::name`]).
impl clap::ValueEnum for Component {
    fn value_variants<'a>() -> &'a [Self] {
        &Component::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        let v = clap::builder::PossibleValue::new(self.name());
        Some(match self {
            Component::Neighbours => v.help(
                "False colour of the neighbours each leaf gathers from (a view, not light; PNG only)",
            ),
            _ => v,
        })
    }
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output image: `.png` (exposure, clamp, sRGB) or `.exr` (linear radiance, float32).
    #[arg(long)]
    pub out: PathBuf,
    /// Which light the image shows.
    #[arg(long, value_enum, default_value_t = Component::Total)]
    pub component: Component,
    /// Print one JSON object with the figures of the run.
    #[arg(long)]
    pub json: bool,
    /// Write a Chrome trace-event file (Perfetto, chrome://tracing) of the CPU spans and GPU passes.
    #[arg(long, value_name = "T.json")]
    pub timings: Option<PathBuf>,
    /// Also write each leaf's light as CSV: position, normal, area, the irradiance on each face and
    /// the flux it absorbs per band (the approximation's; needs the per-leaf exchange).
    #[arg(long, value_name = "F.csv")]
    pub leaf_flux: Option<PathBuf>,
}

pub fn run(cli: Cli) -> Result<()> {
    QUIET.store(cli.quiet, std::sync::atomic::Ordering::Relaxed);
    let _ = DEVICE.set(cli.device.clone());
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
            .with_context(|| format!("--threads {n}: cannot start the worker threads"))?;
    }
    match cli.command {
        Command::Render(a) => render(a),
        Command::Bench(a) => bench::run(a),
        Command::Reference(a) => reference::reference(a),
        Command::Compare(a) => reference::compare(a),
        Command::Fluxes(a) => reference::fluxes(a),
        Command::Brf(a) => reference::brf(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Export(a) => export::run(a),
        Command::ExportTree(a) => export::run_tree(a),
        Command::View(a) => view::run(a),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ImageKind {
    Png,
    Exr,
}

/// For outputs that are always PNG (`view --screenshot`, `compare --heatmap`, …): `what` names the
/// output in the error.
pub(crate) fn require_png(path: &Path, what: &str) -> Result<()> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => Ok(()),
        _ => bail!(
            "{}: {what} is a PNG: the name must end in .png",
            path.display()
        ),
    }
}

pub(crate) fn image_kind(path: &Path) -> Result<ImageKind> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => Ok(ImageKind::Png),
        Some("exr") => Ok(ImageKind::Exr),
        _ => bail!("{}: the output must end in .png or .exr", path.display()),
    }
}

/// Prints warnings (the forest's, the exchange's) to stderr, one `warning: …` line each (after a
/// bench or sweep point's own progress line, which names the point).
pub(crate) fn print_warnings<'a>(warnings: impl IntoIterator<Item = &'a String>) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}

/// The forest's warnings and those of `renderer`'s exchange.
pub(crate) fn renderer_warnings<'a>(
    forest: &'a crate::forest::Forest,
    renderer: &'a crate::renderer::Renderer,
) -> impl Iterator<Item = &'a String> {
    forest
        .warnings
        .iter()
        .chain(renderer.exchange.iter().flat_map(|x| &x.warnings))
}

fn render(a: RenderArgs) -> Result<()> {
    let kind = image_kind(&a.out)?;
    let component = a.component;
    if kind == ImageKind::Exr && component == Component::Neighbours {
        bail!(
            "{}: `--component neighbours` is a false-colour view, not light: write a .png",
            a.out.display()
        );
    }
    let t0 = std::time::Instant::now();
    let scene = a.scene.load()?;
    let gpu = headless_gpu()?;
    let req = FrameRequest {
        ldr: (kind == ImageKind::Png).then_some(component),
        float_components: kind == ImageKind::Exr,
        keep_ldr_on_gpu: false,
    };
    // The total alone needs one image of the forward pass, not one per component.
    let run = if a.leaf_flux.is_some() {
        crate::renderer::render_once_with_leaf_fluxes(&gpu, &scene, req)?
    } else if component == Component::Total {
        render_total_once(&gpu, &scene, req)?
    } else {
        render_once(&gpu, &scene, req)?
    };
    if let Some(path) = &a.leaf_flux {
        let fluxes = run.leaf_fluxes.as_deref().with_context(|| {
            format!(
                "{}: --leaf-flux needs the per-leaf light exchange (indirect.kernel not \"none\", \
                 indirect.mode = \"per-leaf\", a σ that reaches a neighbour, and light)",
                scene.source
            )
        })?;
        output::write_leaf_fluxes(path, fluxes)?;
    }
    print_warnings(&run.warnings);
    let (w, h) = (scene.camera.width, scene.camera.height);
    match kind {
        ImageKind::Png => {
            output::write_png(&a.out, w, h, run.output.ldr.as_deref().unwrap_or_default())?
        }
        ImageKind::Exr => {
            let imgs = run
                .output
                .components
                .as_ref()
                .context("float components were requested")?;
            output::write_exr(&a.out, w, h, &imgs.get(component))?;
        }
    }
    let total_ms = t0.elapsed().as_secs_f64() * 1e3;
    let device = gpu.device_name();
    if let Some(t) = &a.timings {
        output::Trace {
            device: &device,
            driver: gpu.driver_info(),
            scene: &scene,
            cpu_spans: &run.cpu_spans,
            frames: vec![(run.output.frame_ms, &run.output.gpu_passes)],
            trees: run.trees,
            leaves: run.leaves,
            exchange: run.exchange.as_ref(),
            total_ms,
        }
        .write(t)?;
    }
    if a.json {
        out!(
            "{}",
            serde_json::to_string_pretty(&output::run_json(
                &device, &scene, &run, &a.out, component, total_ms
            ))?
        );
    }
    finish(gpu)
}

/// Releases the device and fails if Vulkan reported anything on the way (validation messages
/// when `SYLVA_VALIDATION=1`, allocations still alive at teardown): a command that leaks does not
/// exit 0.
pub(crate) fn finish(gpu: Gpu) -> Result<()> {
    let log = gpu.message_log();
    drop(gpu);
    let messages = log.lock().unwrap_or_else(|p| p.into_inner());
    if !messages.is_empty() {
        bail!(
            "Vulkan reported {} problem(s):\n{}",
            messages.len(),
            messages.join("\n")
        );
    }
    Ok(())
}
