//! GPU timing captures (issue 5): the Chrome trace of `render` and `bench` names exactly the passes
//! that ran, with positive durations nested in their frame; camera-only frames re-use the light.
//! Runs the binary with the validation layer on (`SYLVA_VALIDATION=1`) and fails on any message.

mod common;

use common::{assert_no_validation, LIGHT_PASSES, VIEW_PASSES};
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-timings-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The `sylva` binary with the validation layer on.
fn command() -> Command {
    common::sylva_command()
}

/// Runs `sylva args…`, asserts success and a silent validation layer, returns stdout.
fn sylva(args: &[&str]) -> String {
    let mut cmd = command();
    cmd.args(args);
    common::run_clean(cmd, &format!("sylva {args:?}"))
}

/// A GPU event: (name, ts, dur, frame index).
type GpuEvent = (String, f64, f64, u64);

/// (frame events as (ts, dur), GPU events) of a trace file.
fn events(path: &PathBuf) -> (Vec<(f64, f64)>, Vec<GpuEvent>) {
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).expect("trace is JSON");
    assert!(doc["metadata"]["device"].is_string() && doc["metadata"]["leaves"].is_u64());
    let (mut frames, mut gpu) = (Vec::new(), Vec::new());
    for e in doc["traceEvents"].as_array().expect("traceEvents") {
        if e["ph"] != "X" {
            continue;
        }
        let (ts, dur) = (e["ts"].as_f64().unwrap(), e["dur"].as_f64().unwrap());
        match e["cat"].as_str() {
            Some("frame") => frames.push((ts, dur)),
            Some("gpu") => gpu.push((
                e["name"].as_str().unwrap().to_string(),
                ts,
                dur,
                e["args"]["frame"].as_u64().unwrap(),
            )),
            _ => {}
        }
    }
    (frames, gpu)
}

const SMALL: [&str; 6] = [
    "--set",
    "camera.width=64",
    "--set",
    "camera.height=48",
    "--set",
    "indirect.sigma=0.15",
];

#[test]
fn render_trace_has_one_event_per_pass_that_ran() {
    let d = dir("render");
    let trace = d.join("t.json");
    let png = d.join("f.png");
    let mut args = vec![
        "render",
        "--out",
        png.to_str().unwrap(),
        "--json",
        "--timings",
        trace.to_str().unwrap(),
    ];
    args.extend(SMALL);
    let figures: Value = serde_json::from_str(&sylva(&args)).unwrap();
    let passes: Vec<&str> = figures["passes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect();
    assert_eq!(
        passes,
        [&LIGHT_PASSES[..], &VIEW_PASSES, &["tonemap"]].concat()
    );
    let (frames, gpu) = events(&trace);
    assert_eq!(frames.len(), 1);
    let names: Vec<&str> = gpu.iter().map(|g| g.0.as_str()).collect();
    let mut sorted_names = names.clone();
    sorted_names.sort();
    let mut sorted_passes = passes.clone();
    sorted_passes.sort();
    assert_eq!(
        sorted_names, sorted_passes,
        "one GPU event per pass that ran"
    );
    let (f_ts, f_dur) = frames[0];
    for (name, ts, dur, _) in &gpu {
        assert!(*dur > 0.0, "{name} has duration {dur}");
        assert!(
            *ts >= f_ts && ts + dur <= f_ts + f_dur + 1.0,
            "{name} [{ts}, {}] outside its frame [{f_ts}, {}]",
            ts + dur,
            f_ts + f_dur
        );
    }
}

/// The set-up spans sit at their start times: none before the first (t = 0), the frame after
/// the last one's end; and the canopy field and σ's measurement (`sigma = "auto"`), which run
/// side by side on two workers, overlap on rows of their own instead of following each other.
#[test]
fn setup_spans_that_ran_side_by_side_overlap_in_the_trace() {
    let d = dir("overlap");
    let trace = d.join("t.json");
    let png = d.join("f.png");
    sylva(&[
        "render",
        "--out",
        png.to_str().unwrap(),
        "--timings",
        trace.to_str().unwrap(),
        "--threads",
        "2",
        "--set",
        "camera.width=32",
        "--set",
        "camera.height=24",
    ]);
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
    let setup: Vec<(String, f64, f64, u64)> = doc["traceEvents"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["cat"] == "setup")
        .map(|e| {
            (
                e["name"].as_str().unwrap().to_string(),
                e["ts"].as_f64().unwrap(),
                e["dur"].as_f64().unwrap(),
                e["tid"].as_u64().unwrap(),
            )
        })
        .collect();
    let (frames, _) = events(&trace);
    let first = setup.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    let last_end = setup.iter().map(|s| s.1 + s.2).fold(0.0, f64::max);
    assert_eq!(first, 0.0);
    // The frame starts where the last set-up span ends (the writer's own `ts + dur`); the sum of
    // the two numbers as written may differ from it in the last bit: compared to the nanosecond.
    let ns = |t: f64| (t * 1e3).round() as i64;
    assert!(
        ns(frames[0].0) >= ns(last_end),
        "the frame at {} before the set-up's end {last_end}",
        frames[0].0
    );
    let span = |n: &str| {
        setup
            .iter()
            .find(|s| s.0 == n)
            .unwrap_or_else(|| panic!("no `{n}` span"))
    };
    let (c, k) = (span("canopy field"), span("exchange kernel"));
    println!("canopy field {c:?}, exchange kernel {k:?}");
    assert!(c.3 != k.3, "on rows of their own: {c:?} {k:?}");
    assert!(
        c.1 < k.1 + k.2 && k.1 < c.1 + c.2,
        "side by side: {c:?} {k:?}"
    );
}

#[test]
fn passes_the_scene_does_not_need_are_absent() {
    let d = dir("absent");
    let scene = d.join("nosun.toml");
    // The default forest without its [sun] table: no shadow map.
    let text = sylva::scene::DEFAULT_SCENE;
    let start = text.find("[sun]").unwrap();
    let end = start + text[start..].find("[sky]").unwrap();
    std::fs::write(&scene, format!("{}{}", &text[..start], &text[end..])).unwrap();
    for (extra, absent) in [
        (None, ["shadow"].as_slice()),
        (Some("indirect.kernel=none"), LIGHT_PASSES.as_slice()),
    ] {
        let trace = d.join("t.json");
        let png = d.join("f.png");
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "--out",
            png.to_str().unwrap(),
            "--timings",
            trace.to_str().unwrap(),
        ];
        args.extend(SMALL);
        if let Some(e) = extra {
            args.extend(["--set", e]);
        }
        sylva(&args);
        let (_, gpu) = events(&trace);
        assert!(gpu.iter().any(|g| g.0 == "forward"));
        for a in absent {
            assert!(
                !gpu.iter().any(|g| g.0 == *a),
                "{a} ran in a scene that does not need it ({extra:?})"
            );
        }
    }
}

#[test]
fn camera_only_frames_have_no_per_leaf_passes() {
    let d = dir("bench");
    let trace = d.join("t.json");
    let mut args = vec![
        "bench",
        "--frames",
        "3",
        "--warmup",
        "0",
        "--motion",
        "camera",
        "--timings",
        trace.to_str().unwrap(),
    ];
    args.extend(SMALL);
    sylva(&args);
    let (frames, gpu) = events(&trace);
    assert_eq!(frames.len(), 3);
    // `total_ms` is the whole command, as for `render`: more than the frames it traced (µs).
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
    let total_ms = doc["metadata"]["total_ms"].as_f64().expect("total_ms");
    let frames_ms: f64 = frames.iter().map(|f| f.1).sum::<f64>() / 1e3;
    assert!(
        total_ms > frames_ms,
        "total {total_ms} ms, frames {frames_ms} ms"
    );
    for (name, _, _, frame) in &gpu {
        if LIGHT_PASSES.contains(&name.as_str()) {
            assert_eq!(*frame, 0, "{name} ran in camera-only frame {frame}");
        }
    }
    assert!(gpu.iter().filter(|g| g.0 == "forward").count() == 3);
    assert!(
        gpu.iter().any(|g| g.0 == "leaf-direct" && g.3 == 0),
        "the first frame lights the leaves"
    );
}

/// `sweep --reference DIR` scores against the reference an earlier sweep saved instead of path
/// tracing again (the same figures, point for point), with the approximation's own settings free
/// to differ; a reference of another scene is refused, naming the file.
#[test]
fn sweep_reuses_a_saved_reference_and_refuses_another_scenes() {
    let (a, b) = (dir("sweep-a"), dir("sweep-b"));
    let size = [
        "--set",
        "camera.width=24",
        "--set",
        "camera.height=18",
        "--set",
        "forest.count=2",
    ];
    let sweep = |out: &PathBuf, extra: &[&str]| -> Value {
        let mut args = vec!["sweep", "--sigma", "0.25", "--frames", "1", "--out"];
        args.push(out.to_str().unwrap());
        args.extend(size);
        args.extend(extra);
        sylva(&args);
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap()
    };
    let first = sweep(&a, &["--spp", "2"]);
    let again = sweep(
        &b,
        &[
            "--reference",
            a.to_str().unwrap(),
            "--set",
            "indirect.bounces=2",
        ],
    );
    assert_eq!(
        first["reference"], again["reference"],
        "the saved reference's figures"
    );
    for c in ["sun", "sky"] {
        // Direct light does not depend on the bounces: the same image against the same reference.
        assert_eq!(
            first["points"][0]["metrics"][c], again["points"][0]["metrics"][c],
            "{c}"
        );
    }
    assert!(
        b.join("reference-total.exr").exists(),
        "the output holds its reference"
    );

    // The same scene asked for with the sets in another order: the same reference.
    let c = dir("sweep-c");
    let mut reordered = vec!["sweep", "--sigma", "0.25", "--frames", "1", "--reference"];
    reordered.push(a.to_str().unwrap());
    reordered.extend(["--out", c.to_str().unwrap()]);
    reordered.extend([
        "--set",
        "forest.count=2",
        "--set",
        "camera.height=18",
        "--set",
        "camera.width=24",
    ]);
    sylva(&reordered);

    let out = command()
        .args(["sweep", "--sigma", "0.25", "--frames", "1", "--reference"])
        .arg(&a)
        .arg("--out")
        .arg(&b)
        .args(size)
        .args(["--set", "ground.albedo=[0.1,0.1,0.1]"])
        .output()
        .expect("run sylva");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "another scene's reference was accepted"
    );
    assert_no_validation(&stderr);
    assert!(
        stderr.contains("reference.json") && stderr.contains("ground.albedo"),
        "the message names the file and what differs: {stderr}"
    );
}

/// `--set indirect.mode=per-fragment` (with σ small enough for its lists, as docs/scene.md's
/// example) works on the default forest (2 bounces): the thesis's baseline does one bounce, and says so.
#[test]
fn per_fragment_on_the_default_forest_runs_one_bounce_and_says_so() {
    let d = dir("per-fragment");
    let out = command()
        .args([
            "render",
            "--set",
            "indirect.mode=per-fragment",
            "--json",
            "--out",
        ])
        .arg(d.join("pf.png"))
        .args(["--set", "camera.width=32", "--set", "camera.height=24"])
        .args(["--set", "indirect.sigma=0.25"])
        .output()
        .expect("run sylva");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert_no_validation(&stderr);
    assert!(stderr.contains("does one bounce"), "the warning: {stderr}");
    let figures: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(figures["indirect"]["mode"], "per-fragment");
    assert_eq!(figures["indirect"]["bounces"], 1);
}

/// `bench` says what `render` says: the per-fragment baseline's one-bounce warning reaches stderr
/// (it used to be swallowed, so a 2-bounce scene silently ran one).
#[test]
fn bench_prints_the_exchange_warnings() {
    let out = command()
        .args([
            "bench",
            "--frames",
            "1",
            "--warmup",
            "0",
            "--mode",
            "per-fragment",
        ])
        .args(["--set", "camera.width=16", "--set", "camera.height=12"])
        .args([
            "--set",
            "indirect.sigma=0.25",
            "--set",
            "indirect.bounces=2",
        ])
        .output()
        .expect("run sylva");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert_no_validation(&stderr);
    assert!(
        stderr.contains("warning:") && stderr.contains("does one bounce"),
        "the warning: {stderr}"
    );
}

/// `bench --near 0.25,all`: the far-field point is scored against the exact sum even though the
/// exact point comes after it (it used to need `all` first), the exact point scores 0 against
/// itself, and the frame-time ratio to the group's first point is in the JSON (it was text only).
#[test]
fn bench_scores_every_near_radius_against_the_exact_sum_wherever_it_stands() {
    let mut args = vec![
        "bench", "--frames", "1", "--warmup", "0", "--near", "0.25,all", "--json",
    ];
    args.extend(["--set", "forest.count=1"]);
    args.extend(SMALL);
    let doc: Value = serde_json::from_str(&sylva(&args)).expect("bench JSON");
    let points = doc["points"].as_array().expect("points");
    assert_eq!(points.len(), 2);
    assert_ne!(points[0]["near"], "all");
    let far = points[0]["indirect_relative_rmse_vs_exact"]
        .as_f64()
        .expect("the far-field point is scored");
    assert!(
        far > 0.0 && far < 0.5,
        "a far field close to the exact sum: {far}"
    );
    assert_eq!(points[1]["indirect_relative_rmse_vs_exact"], 0.0);
    assert!(points[0]["frame_time_ratio_to_first"].is_null());
    let ratio = points[1]["frame_time_ratio_to_first"]
        .as_f64()
        .expect("the second point's ratio");
    let median = |p: &Value| p["frame_ms"]["median"].as_f64().unwrap();
    assert!((ratio - median(&points[1]) / median(&points[0])).abs() < 1e-9);
}
