//! `sylva view` under an X server (Xvfb on lavapipe in CI): a scripted run's screenshot is the
//! `render` image of the same scene and camera, the validation layer stays silent, and a run that
//! resizes the window 50 times (minimising and restoring it) keeps rendering.
//!
//! Needs a display: `DISPLAY`, or `xvfb-run` (which `tools/setup` installs). Without either the
//! tests fail, so that CI cannot pass them unrun; `SYLVA_SKIP_WINDOW_TESTS=1` is the explicit
//! opt-out (with a notice) for a machine that cannot open windows.

mod common;

use common::{run_clean, LIGHT_PASSES};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// `xvfb-run -a` picks its display number racily: one window test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

const SMALL: [&str; 6] = [
    "--set",
    "camera.width=160",
    "--set",
    "camera.height=120",
    "--set",
    "indirect.sigma=0.2",
];

fn sylva() -> &'static str {
    env!("CARGO_BIN_EXE_sylva")
}

fn has_xvfb_run() -> bool {
    Command::new("sh")
        .args(["-c", "command -v xvfb-run"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// A command that runs `sylva view …` with a display: directly when `DISPLAY` is set, else under
/// `xvfb-run -a`; `None` (after a notice) only with `SYLVA_SKIP_WINDOW_TESTS=1`. With neither a
/// display nor the opt-out, it panics: the test fails.
fn view_command(args: &[&str]) -> Option<Command> {
    let mut cmd = if std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty()) {
        Command::new(sylva())
    } else if has_xvfb_run() {
        let mut c = Command::new("xvfb-run");
        c.args(["-a", "-s", "-screen 0 1024x768x24", sylva()]);
        c
    } else if std::env::var("SYLVA_SKIP_WINDOW_TESTS").is_ok_and(|v| v == "1") {
        eprintln!("NOTICE: skipping the window tests (SYLVA_SKIP_WINDOW_TESTS=1)");
        return None;
    } else {
        panic!(
            "the window tests need a display: DISPLAY is unset and xvfb-run is missing \
             (run tools/setup, or set SYLVA_SKIP_WINDOW_TESTS=1 to skip them on purpose)"
        );
    };
    cmd.arg("view").args(args);
    common::with_test_env(&mut cmd);
    Some(cmd)
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sylva-view-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

fn luma(path: &Path) -> (u32, u32, Vec<f64>, Vec<u8>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8();
    let (w, h) = img.dimensions();
    let raw = img.into_raw();
    let l = raw
        .chunks_exact(4)
        .map(|p| (0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64) / 255.0)
        .collect();
    (w, h, l, raw)
}

#[test]
fn screenshot_matches_render_and_validation_is_silent() {
    let _g = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let shot = tmp("view.png");
    let mut args = vec!["--frames", "30", "--screenshot"];
    let shot_s = shot.to_str().expect("utf-8 temp path").to_string();
    args.push(&shot_s);
    args.push("--json");
    args.extend(SMALL);
    let Some(cmd) = view_command(&args) else {
        return;
    };
    let stdout = run_clean(cmd, "sylva view --frames 30");
    let figures: serde_json::Value = serde_json::from_str(&stdout).expect("--json output");
    assert_eq!(figures["frames"], 30, "{figures}");
    assert_eq!(figures["scaled_frames"], 0, "{figures}");

    let reference = tmp("render.png");
    let mut render = common::sylva_command();
    render
        .arg("render")
        .arg("--out")
        .arg(&reference)
        .args(SMALL);
    run_clean(render, "sylva render");

    let (w, h, a, ra) = luma(&shot);
    let (w2, h2, b, rb) = luma(&reference);
    assert_eq!((w, h), (160, 120), "screenshot size");
    assert_eq!((w, h), (w2, h2));
    let ssim = sylva::metrics::ssim(&a, &b, w as usize, h as usize);
    let max_diff = ra
        .iter()
        .zip(&rb)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0);
    eprintln!("view screenshot vs render: SSIM {ssim:.6}, max channel difference {max_diff}");
    assert!(ssim >= 0.99, "SSIM {ssim} < 0.99");
    // The mean luma is far from black: the image shows the forest, not a cleared swapchain.
    let mean = a.iter().sum::<f64>() / a.len() as f64;
    assert!(mean > 0.05, "mean luma {mean}");
}

#[test]
fn fifty_resizes_and_minimise_keep_rendering() {
    let _g = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let mut args = vec!["--stress-resize", "50", "--json"];
    args.extend(SMALL);
    // The run also moves the sun (every such frame re-runs the light passes): a smaller forest
    // and shadow map keep it quick on lavapipe.
    args.extend(["--set", "forest.count=4", "--set", "render.shadow_map=512"]);
    let Some(cmd) = view_command(&args) else {
        return;
    };
    let stdout = run_clean(cmd, "sylva view --stress-resize 50");
    let figures: serde_json::Value = serde_json::from_str(&stdout).expect("--json output");
    eprintln!("stress figures: {figures}");
    let frames = figures["frames"].as_u64().expect("frames");
    let swapchains = figures["swapchains"].as_u64().expect("swapchains");
    // 3 frames per resize step, each presented.
    assert!(frames >= 150, "{figures}");
    assert!(
        swapchains >= 40,
        "the swapchain follows the window: {figures}"
    );
    assert!(
        figures["renderer_builds"].as_u64().expect("builds") >= 2,
        "the renderer follows the window's final size: {figures}"
    );
    // The run's σ step re-builds the exchange in place, not the renderer.
    assert!(
        figures["kernel_changes"].as_u64().expect("kernel changes") >= 1,
        "{figures}"
    );
}

#[test]
fn frames_in_flight_report_every_frame_and_rerun_only_what_moved() {
    let _g = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let mut args = vec!["--frames", "10", "--orbit", "--json"];
    args.extend(SMALL);
    let Some(cmd) = view_command(&args) else {
        return;
    };
    let stdout = run_clean(cmd, "sylva view --orbit --frames 10");
    let figures: serde_json::Value = serde_json::from_str(&stdout).expect("--json output");
    eprintln!("orbit figures: {figures}");
    assert_eq!(figures["frames"], 10, "{figures}");
    // Frames in flight report their GPU times late; the last ones when the session ends. Every
    // frame's come back (none on a device without timestamps).
    let timed = figures["timed_frames"].as_u64().expect("timed_frames");
    assert!(timed == 10 || timed == 0, "{figures}");
    // The light converges over the first frames (shadow and direct light, then a bounce a frame);
    // after it a moving camera re-runs the forward pass and the tone map only: no light pass and
    // no read-back of the images to the host.
    let steady = figures["steady_frame_ms"]["frames"]
        .as_u64()
        .expect("steady frames");
    assert!(steady >= 6, "{figures}");
    if timed > 0 {
        let passes = figures["steady_gpu_pass_ms"].as_object().expect("passes");
        let names: Vec<&str> = passes.keys().map(String::as_str).collect();
        for want in ["forward", "tonemap"] {
            assert!(names.contains(&want), "{want} missing: {figures}");
        }
        for not in LIGHT_PASSES.iter().chain(&["readback"]) {
            assert!(!names.contains(not), "{not} ran: {figures}");
        }
    }
}
