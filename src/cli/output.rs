//! Files and reports the commands write: PNG, EXR, the `--json` figures, Chrome traces.

use crate::gpu::PassTiming;
use crate::renderer::exchange::ExchangeFigures;
use crate::renderer::{Component, CpuSpan, RenderRun};
use crate::scene::Scene;
use anyhow::{Context as _, Result};
use glam::Vec3;
use serde_json::{json, Value};
use std::path::Path;

pub use crate::image_files::{write_exr, write_png};

pub fn run_json(
    device: &str,
    scene: &Scene,
    run: &RenderRun,
    out: &Path,
    component: Component,
    total_ms: f64,
) -> Value {
    let gpu: serde_json::Map<String, Value> = run
        .output
        .gpu_passes
        .iter()
        .map(|p| (p.name.clone(), json!(p.ms)))
        .collect();
    let cpu: serde_json::Map<String, Value> = run
        .cpu_spans
        .iter()
        .map(|s| (s.name.clone(), json!(s.ms)))
        .collect();
    json!({
        "command": "render",
        "scene": scene.source,
        "device": device,
        "out": out.display().to_string(),
        "component": component,
        "image": { "width": scene.camera.width, "height": scene.camera.height, "supersample": scene.render.supersample },
        "shadow_map": run.shadow_map,
        "trees": run.trees,
        "leaves": run.leaves,
        "card_cells_m": scene.species.iter().zip(&run.card_cells).map(|(s, c)| json!({"species": s.name, "cell": c})).collect::<Vec<_>>(),
        "triangles": run.triangles,
        "passes": run.passes,
        "sky_view": run.sky_view,
        "indirect": run.exchange,
        "gpu_ms": gpu,
        "cpu_ms": cpu,
        "frame_ms": run.output.frame_ms,
        "total_ms": total_ms,
    })
}

/// What a trace shows: setup spans, then frames (each with its GPU passes).
pub struct Trace<'a> {
    pub device: &'a str,
    pub driver: String,
    pub scene: &'a Scene,
    pub cpu_spans: &'a [CpuSpan],
    /// (wall ms of the frame, GPU passes of the frame).
    pub frames: Vec<(f64, &'a [PassTiming])>,
    pub trees: usize,
    pub leaves: usize,
    pub exchange: Option<&'a ExchangeFigures>,
    pub total_ms: f64,
}

impl Trace<'_> {
    /// Chrome trace-event format (Perfetto, chrome://tracing): CPU spans at their start times
    /// (from the first span's) on thread 1, or on a row of its own per rayon worker a span ran on
    /// (spans that ran side by side overlap), then the frames on thread 1 from the last span's
    /// end; GPU passes on thread 2; all "complete" events (`ph: "X"`, microseconds). A frame's
    /// GPU passes start at the frame's start (their offsets are from the frame's first
    /// timestamp).
    pub fn to_json(&self) -> Value {
        let mut events = vec![
            json!({"ph": "M", "pid": 1, "tid": 1, "name": "thread_name", "args": {"name": "CPU"}}),
            json!({"ph": "M", "pid": 1, "tid": 2, "name": "thread_name", "args": {"name": "GPU"}}),
        ];
        let t0 = self.cpu_spans.iter().map(|s| s.start).min();
        let mut t_us = 0.0f64;
        let mut workers: Vec<usize> = Vec::new();
        for s in self.cpu_spans {
            let ts = t0.map_or(0.0, |t0| s.start.duration_since(t0).as_secs_f64() * 1e6);
            let tid = match s.worker {
                None => 1,
                Some(w) => {
                    if !workers.contains(&w) {
                        workers.push(w);
                        events.push(
                            json!({"ph": "M", "pid": 1, "tid": 3 + w, "name": "thread_name",
                                           "args": {"name": format!("CPU worker {w}")}}),
                        );
                    }
                    3 + w
                }
            };
            events.push(json!({"ph": "X", "pid": 1, "tid": tid, "cat": "setup", "name": s.name, "ts": ts, "dur": s.ms * 1e3}));
            t_us = t_us.max(ts + s.ms * 1e3);
        }
        for (i, (frame_ms, passes)) in self.frames.iter().enumerate() {
            events.push(json!({"ph": "X", "pid": 1, "tid": 1, "cat": "frame", "name": "frame", "ts": t_us, "dur": frame_ms * 1e3, "args": {"frame": i}}));
            for p in passes.iter() {
                events.push(json!({"ph": "X", "pid": 1, "tid": 2, "cat": "gpu", "name": p.name, "ts": t_us + p.start_ms * 1e3, "dur": p.ms * 1e3, "args": {"frame": i}}));
            }
            t_us += frame_ms * 1e3;
        }
        json!({
            "traceEvents": events,
            "displayTimeUnit": "ms",
            "metadata": {
                "device": self.device,
                "driver": self.driver,
                "scene": self.scene.source,
                "trees": self.trees,
                "leaves": self.leaves,
                "pixels": self.scene.camera.width as u64 * self.scene.camera.height as u64,
                "indirect": self.exchange,
                "total_ms": self.total_ms,
            }
        })
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        std::fs::write(path, serde_json::to_string_pretty(&self.to_json())?)
            .with_context(|| format!("{}: cannot write the trace", path.display()))
    }
}

/// RGBA8 of linear radiance through [`crate::display::encode`] (exposure, tone curve, sRGB) on
/// the CPU: the tone-map pass's twin, for CPU-made images such as the reference.
pub fn to_srgb8(img: &[Vec3], exposure: f32, curve: crate::display::ToneCurve) -> Vec<u8> {
    img.iter()
        .flat_map(|p| {
            let [r, g, b] = crate::display::encode(*p, exposure, curve);
            [r, g, b, 255]
        })
        .collect()
}

/// Writes per-leaf fluxes as CSV (docs/cli.md `render --leaf-flux`): one row per leaf, in the
/// forest's leaf order; positions in metres (world), irradiance W/m² and absorbed flux W per band.
pub fn write_leaf_fluxes(path: &Path, fluxes: &[crate::renderer::LeafFlux]) -> Result<()> {
    use std::fmt::Write as _;
    let mut csv = String::from(
        "leaf,species,instance,x,y,z,nx,ny,nz,area_m2,e_front_r,e_front_g,e_front_b,e_back_r,e_back_g,e_back_b,absorbed_r,absorbed_g,absorbed_b\n",
    );
    for (k, f) in fluxes.iter().enumerate() {
        let (l, [ef, eb], a) = (&f.leaf, f.irradiance, f.absorbed);
        let (c, n) = (l.centre, l.normal);
        let _ = writeln!(
            csv,
            "{k},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            l.species,
            l.instance,
            c.x,
            c.y,
            c.z,
            n.x,
            n.y,
            n.z,
            l.area,
            ef.x,
            ef.y,
            ef.z,
            eb.x,
            eb.y,
            eb.z,
            a.x,
            a.y,
            a.z
        );
    }
    std::fs::write(path, csv)
        .with_context(|| format!("{}: cannot write the leaf fluxes", path.display()))
}

/// The plotting area of [`svg_chart`]: linear axes from 0.
pub type Chart<'a, 'b> = plotters::chart::ChartContext<
    'a,
    plotters::backend::SVGBackend<'b>,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// What drawing on a [`Chart`] can fail with.
pub type ChartError = plotters::drawing::DrawingAreaErrorKind<std::io::Error>;

/// An SVG chart of `size` pixels at `path`, the axes from 0 to `x_max`, `y_max` with labels
/// `x_desc`, `y_desc` and the title `caption` (its font size beside it): `series` draws the series
/// in, then the legend goes on and the file is written. Errors name the file.
pub fn svg_chart(
    path: &Path,
    size: (u32, u32),
    caption: (&str, u32),
    (x_max, y_max): (f64, f64),
    (x_desc, y_desc): (&str, &str),
    series: impl FnOnce(&mut Chart) -> std::result::Result<(), ChartError>,
) -> Result<()> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| {
        anyhow::anyhow!("{}: cannot draw the plot: {e}", path.display())
    };
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption.0, ("sans-serif", caption.1))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(|e| err(&e))?;
    series(&mut chart).map_err(|e| err(&e))?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
