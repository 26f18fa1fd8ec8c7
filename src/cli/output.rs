//! Files and reports the commands write: PNG, EXR, the `--json` figures, Chrome traces.

use crate::renderer::{Component, RenderRun};
use crate::scene::Scene;
use anyhow::{Context as _, Result};
use glam::Vec3;
use serde_json::{json, Value};
use std::path::Path;

pub fn write_png(path: &Path, w: u32, h: u32, rgba: &[u8]) -> Result<()> {
    image::save_buffer(path, rgba, w, h, image::ExtendedColorType::Rgba8)
        .with_context(|| format!("{}: cannot write PNG", path.display()))
}

pub fn write_exr(path: &Path, w: u32, h: u32, rgb: &[Vec3]) -> Result<()> {
    let data: Vec<f32> = rgb.iter().flat_map(|p| p.to_array()).collect();
    let img = image::Rgb32FImage::from_raw(w, h, data).context("image size mismatch")?;
    img.save_with_format(path, image::ImageFormat::OpenExr)
        .with_context(|| format!("{}: cannot write EXR", path.display()))
}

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
        "image": { "width": scene.camera.width, "height": scene.camera.height },
        "trees": run.trees,
        "leaves": run.leaves,
        "triangles": run.triangles,
        "passes": run.passes,
        "indirect": run.exchange,
        "gpu_ms": gpu,
        "cpu_ms": cpu,
        "frame_ms": run.output.frame_ms,
        "total_ms": total_ms,
    })
}

/// Chrome trace-event format: CPU spans on thread 1, GPU passes on thread 2, all "complete" events
/// (`ph: "X"`, microseconds). GPU passes are placed after the setup spans, at the frame's start.
pub fn write_trace(
    path: &Path,
    device: &str,
    scene: &Scene,
    run: &RenderRun,
    total_ms: f64,
) -> Result<()> {
    let mut events = vec![
        json!({"ph": "M", "pid": 1, "tid": 1, "name": "thread_name", "args": {"name": "CPU"}}),
        json!({"ph": "M", "pid": 1, "tid": 2, "name": "thread_name", "args": {"name": "GPU"}}),
    ];
    let mut t_us = 0.0;
    for s in &run.cpu_spans {
        events.push(
            json!({"ph": "X", "pid": 1, "tid": 1, "name": s.name, "ts": t_us, "dur": s.ms * 1e3}),
        );
        t_us += s.ms * 1e3;
    }
    let frame_start = t_us;
    events.push(json!({"ph": "X", "pid": 1, "tid": 1, "name": "frame", "ts": frame_start, "dur": run.output.frame_ms * 1e3}));
    for p in &run.output.gpu_passes {
        events.push(json!({"ph": "X", "pid": 1, "tid": 2, "name": p.name, "ts": frame_start + p.start_ms * 1e3, "dur": p.ms * 1e3}));
    }
    let doc = json!({
        "traceEvents": events,
        "displayTimeUnit": "ms",
        "metadata": {
            "device": device,
            "scene": scene.source,
            "trees": run.trees,
            "leaves": run.leaves,
            "pixels": scene.camera.width as u64 * scene.camera.height as u64,
            "indirect": run.exchange,
            "total_ms": total_ms,
        }
    });
    std::fs::write(path, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("{}: cannot write the trace", path.display()))
}
