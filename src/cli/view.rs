//! `sylva view`: the interactive window (see [`crate::view`]).

use crate::view::swapchain::PresentMode;
use crate::view::{self, ViewOptions};
use anyhow::{bail, Result};
use std::path::PathBuf;

/// `--present-mode` (a [`PresentMode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PresentModeArg {
    Fifo,
    Mailbox,
    Immediate,
}

impl From<PresentModeArg> for PresentMode {
    fn from(m: PresentModeArg) -> PresentMode {
        match m {
            PresentModeArg::Fifo => PresentMode::Fifo,
            PresentModeArg::Mailbox => PresentMode::Mailbox,
            PresentModeArg::Immediate => PresentMode::Immediate,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Swapchain present mode (FIFO when the one asked for is not supported).
    #[arg(long, value_enum, default_value_t = PresentModeArg::Fifo)]
    pub present_mode: PresentModeArg,
    /// Render this many frames, then exit (scripted runs, tests).
    #[arg(long, value_name = "N")]
    pub frames: Option<u64>,
    /// With `--frames`: write the last presented frame (read back from the swapchain) as PNG.
    #[arg(long, value_name = "S.png", requires = "frames")]
    pub screenshot: Option<PathBuf>,
    /// Write a Chrome trace-event file (Perfetto, chrome://tracing) of the setup and every frame.
    #[arg(long, value_name = "T.json")]
    pub timings: Option<PathBuf>,
    /// Window (and camera) width in pixels; the scene's `camera.width` when omitted.
    #[arg(long)]
    pub width: Option<u32>,
    /// Window (and camera) height in pixels; the scene's `camera.height` when omitted.
    #[arg(long)]
    pub height: Option<u32>,
    /// Scripted robustness run: resize the window N times (minimising and restoring it every
    /// 10th time), then exit.
    #[arg(long, value_name = "N", hide = true)]
    pub stress_resize: Option<u32>,
    /// Scripted camera: each frame the camera turns 0.05 rad about its target, as `sylva bench
    /// --motion camera` turns it (a window frame measured against the bench's, tools/view_bench.sh).
    #[arg(long)]
    pub orbit: bool,
    /// Print one JSON object with the figures of the session.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ViewArgs) -> Result<()> {
    if let Some(s) = &a.screenshot {
        super::require_png(s, "the screenshot")?;
    }
    let mut scene = a.scene.load()?;
    for (v, name) in [(a.width, "--width"), (a.height, "--height")] {
        if v == Some(0) {
            bail!("{name} must be at least 1");
        }
    }
    if let Some(w) = a.width {
        scene.camera.width = w;
    }
    if let Some(h) = a.height {
        scene.camera.height = h;
    }
    let frames = match (a.frames, a.stress_resize) {
        (None, Some(_)) => Some(1),
        (f, _) => f,
    };
    let gpu = super::gpu_options();
    let report = view::run(ViewOptions {
        scene: scene.clone(),
        present_mode: a.present_mode.into(),
        frames,
        screenshot: a.screenshot.clone(),
        stress_resize: a.stress_resize,
        orbit: a.orbit,
        validation: gpu.validation,
        device: gpu.device,
    })?;
    if let Some(t) = &a.timings {
        super::output::Trace {
            device: &report.device,
            driver: report.driver.clone(),
            scene: &scene,
            cpu_spans: &report.cpu_spans,
            frames: report
                .frame_times
                .iter()
                .map(|f| (f.ms, f.gpu_passes.as_slice()))
                .collect(),
            trees: report.trees,
            leaves: report.leaves,
            exchange: report.exchange.as_ref(),
            total_ms: report.total_ms,
        }
        .write(t)?;
    }
    if a.json {
        let ms: Vec<f64> = report.frame_times.iter().map(|f| f.ms).collect();
        let (median, p5, p95) = super::bench::percentiles(&ms);
        // Frames that ran no light pass: what a frame costs once the light has converged.
        let steady: Vec<f64> = report
            .frame_times
            .iter()
            .filter(|f| !f.relit)
            .map(|f| f.ms)
            .collect();
        let steady = (!steady.is_empty()).then(|| {
            let (median, p5, p95) = super::bench::percentiles(&steady);
            serde_json::json!({ "frames": steady.len(), "median": median, "p5": p5, "p95": p95 })
        });
        // Median GPU time per pass over the frames that reported it.
        let mut passes: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
        for f in report.frame_times.iter().filter(|f| !f.relit) {
            for p in &f.gpu_passes {
                passes.entry(p.name.as_str()).or_default().push(p.ms);
            }
        }
        let passes: serde_json::Map<String, serde_json::Value> = passes
            .into_iter()
            .map(|(k, v)| (k.to_string(), super::bench::percentiles(&v).0.into()))
            .collect();
        out!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "command": "view",
                "scene": scene.source,
                "device": report.device,
                "frames": report.frames,
                "scaled_frames": report.scaled_frames,
                "swapchains": report.swapchains,
                "renderer_builds": report.renderer_builds,
                "kernel_changes": report.kernel_changes,
                "trees": report.trees,
                "leaves": report.leaves,
                "present_mode": format!("{:?}", a.present_mode).to_lowercase(),
                "frame_ms": { "median": median, "p5": p5, "p95": p95 },
                "steady_frame_ms": steady,
                "steady_gpu_pass_ms": passes,
                "timed_frames": report.frame_times.iter().filter(|f| !f.gpu_passes.is_empty()).count(),
                "screenshots": report.screenshots,
                "messages": report.messages,
                "total_ms": report.total_ms,
            }))?
        );
    }
    if !report.messages.is_empty() {
        for m in &report.messages {
            eprintln!("vulkan: {m}");
        }
        bail!(
            "the validation layer / teardown reported {} message(s)",
            report.messages.len()
        );
    }
    Ok(())
}
