//! Bad scene input through the real binary (issue 2; docs/cli.md): a missing file, TOML syntax
//! errors, unknown keys, `ρ_r + ρ_t > 1`, negative or zero sizes, NaN and infinities, bad `--set`
//! arguments, missing or malformed OBJ files. Each must exit non-zero with one message on stderr
//! that names the file and the key (or the problem), write no image, and never panic. Plus the
//! success case: a tiny valid scene renders to a PNG of the right size and the right values.

mod common;

use common::{sylva_command, temp_dir, TempDir};
use std::path::{Path, PathBuf};
use std::process::Output;

fn sylva(args: &[&str], dir: &Path) -> Output {
    sylva_command()
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run sylva")
}

/// Runs `sylva render SCENE --out OUT extra…` in `dir`.
fn render_file(scene: &Path, out: &Path, dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    sylva(&args, dir)
}

/// Runs `sylva args…` in `dir`, asserts that it fails with status 1 and that stderr holds every
/// needle; returns stderr.
fn refused(args: &[&str], dir: &Path, needles: &[&str]) -> String {
    let run = sylva(args, dir);
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    assert_eq!(run.status.code(), Some(1), "sylva {args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "sylva {args:?}: no `{n}` in: {stderr}");
    }
    stderr
}

/// A valid little scene (ground and uniform sky, no trees) the error cases break one key of.
const VALID: &str = r#"
[camera]
eye = [0.0, 10.0, 0.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
vfov_deg = 45.0
width = 40
height = 30

[sky]
model = "uniform"
radiance = [0.5, 0.8, 1.2]

[ground]
size = 60.0
albedo = [0.25, 0.5, 0.75]
"#;

/// Replaces `key = …` in table `[table]` of `VALID`-like text (or appends it to the table).
fn with(text: &str, table: &str, key: &str, value: &str) -> String {
    let mut out = Vec::new();
    let mut in_table = false;
    let mut done = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            if in_table && !done {
                out.push(format!("{key} = {value}"));
                done = true;
            }
            in_table = t == format!("[{table}]") || t == format!("[[{table}]]");
        }
        if in_table && !done && t.split('=').next().map(str::trim) == Some(key) {
            out.push(format!("{key} = {value}"));
            done = true;
            continue;
        }
        out.push(line.to_string());
    }
    if !done {
        if !in_table {
            out.push(format!("[{table}]"));
        }
        out.push(format!("{key} = {value}"));
    }
    out.join("\n") + "\n"
}

/// A run of `sylva render` on a scene file written for it.
struct SceneRun {
    run: Output,
    /// The scene file.
    scene: PathBuf,
    /// The image it was asked to write.
    out: PathBuf,
    /// Holds the folder (removed once the test passes).
    _dir: TempDir,
}

/// Writes `text` to `<fresh dir>/<name>` and runs `sylva render` on it with `extra` arguments.
fn render_scene(name: &str, text: &str, extra: &[&str]) -> SceneRun {
    let dir = temp_dir(name.trim_end_matches(".toml"));
    let scene = dir.join(name);
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out.png");
    SceneRun {
        run: render_file(&scene, &out, &dir, extra),
        scene,
        out,
        _dir: dir,
    }
}

/// The run failed cleanly: non-zero exit, one `error: …` message (its first line starts with
/// `error: `, no other line does, and nothing else — no warning, no log — is printed) naming every
/// `needle`, no panic, no image written. Returns stderr.
fn assert_clean_failure(what: &str, run: &Output, out: &Path, needles: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    println!("{what}: {}", stderr.trim_end());
    assert!(
        !run.status.success(),
        "{what}: exit status {} (expected a failure); stderr:\n{stderr}",
        run.status
    );
    assert!(
        !stderr.contains("panicked") && !stderr.contains("RUST_BACKTRACE"),
        "{what}: panicked:\n{stderr}"
    );
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(
        lines.first().is_some_and(|l| l.starts_with("error: "))
            && lines[1..].iter().all(|l| {
                let l = l.trim_start().to_lowercase();
                !l.starts_with("error") && !l.starts_with("warn") && !l.contains("caused by")
            }),
        "{what}: expected one `error: …` message on stderr, got:\n{stderr}"
    );
    for n in needles {
        assert!(
            stderr.contains(n),
            "{what}: the message does not name `{n}`:\n{stderr}"
        );
    }
    assert!(!out.exists(), "{what}: wrote {} anyway", out.display());
    stderr
}

/// Renders `text` as `name` and checks the failure names the scene file and every needle.
fn fails(name: &str, text: &str, needles: &[&str]) -> String {
    fails_with(name, text, &[], needles)
}

fn fails_with(name: &str, text: &str, extra: &[&str], needles: &[&str]) -> String {
    let SceneRun {
        run,
        scene,
        out,
        _dir,
    } = render_scene(name, text, extra);
    let file = scene.display().to_string();
    let mut all = vec![file.as_str()];
    all.extend_from_slice(needles);
    assert_clean_failure(name, &run, &out, &all)
}

#[test]
fn valid_scene_is_valid() {
    // The base every error case breaks: it must itself render (see also the PNG test below).
    let SceneRun { run, out, _dir, .. } = render_scene("valid.toml", VALID, &[]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(out.exists());
}

#[test]
fn missing_scene_file() {
    let dir = temp_dir("missing");
    let scene = dir.join("no-such-scene.toml");
    let out = dir.join("out.png");
    let run = render_file(&scene, &out, &dir, &[]);
    assert_clean_failure(
        "missing scene file",
        &run,
        &out,
        &[&scene.display().to_string()],
    );
}

#[test]
fn toml_syntax_error_gives_file_line_column() {
    let text = VALID.replace("vfov_deg = 45.0", "vfov_deg = = 45.0");
    let line = text
        .lines()
        .position(|l| l.contains("= ="))
        .expect("broken line")
        + 1;
    let stderr = fails("syntax.toml", &text, &[]);
    // `<file>:<line>:<column>:` with the broken line's number.
    let at = stderr.find("syntax.toml:").expect("file named") + "syntax.toml:".len();
    let rest = &stderr[at..];
    let mut parts = rest.splitn(3, ':');
    let (l, c) = (parts.next().unwrap(), parts.next().unwrap_or(""));
    assert_eq!(l, line.to_string(), "line of the error in: {stderr}");
    assert!(
        !c.is_empty() && c.chars().all(|ch| ch.is_ascii_digit()),
        "no column in: {stderr}"
    );

    // An unterminated string and an unclosed array, elsewhere in the file.
    let text = VALID.replace("model = \"uniform\"", "model = \"uniform");
    fails("syntax-string.toml", &text, &["syntax-string.toml:"]);
    let text = VALID.replace("albedo = [0.25, 0.5, 0.75]", "albedo = [0.25, 0.5, 0.75");
    fails("syntax-array.toml", &text, &["syntax-array.toml:"]);
}

#[test]
fn unknown_keys_are_named() {
    fails(
        "unknown-key.toml",
        &VALID.replace("vfov_deg", "vfvo_deg"),
        &["vfvo_deg"],
    );
    fails(
        "unknown-table.toml",
        &format!("{VALID}\n[grund]\nsize = 3.0\n"),
        &["grund"],
    );
    fails(
        "unknown-species-key.toml",
        &format!("{VALID}\n[[species]]\nname = \"oak\"\nleaf_colour = [0.1, 0.2, 0.1]\n"),
        &["leaf_colour"],
    );
}

#[test]
fn reflectance_plus_transmittance_above_one() {
    let text = format!(
        "{VALID}\n[[species]]\nname = \"oak\"\nleaf_reflectance = [0.1, 0.6, 0.1]\n\
         leaf_transmittance = [0.1, 0.5, 0.1]\n[[tree]]\nspecies = \"oak\"\n"
    );
    fails(
        "energy.toml",
        &text,
        &["leaf_reflectance", "leaf_transmittance"],
    );
}

/// Each `(table, key, value, named)` of `cases` set in [`VALID`] fails naming `named`.
fn fails_each(prefix: &str, cases: &[(&str, &str)]) {
    for (i, (path, value)) in cases.iter().enumerate() {
        let (table, key) = path.split_once('.').expect("table.key");
        fails(
            &format!("{prefix}-{i}.toml"),
            &with(VALID, table, key, value),
            &[path],
        );
    }
}

/// [`VALID`] with one species `oak` whose `key` is `value`, and a tree of it.
fn oak_with(key: &str, value: &str) -> String {
    format!("{VALID}\n[[species]]\nname = \"oak\"\n{key} = {value}\n[[tree]]\nspecies = \"oak\"\n")
}

#[test]
fn negative_and_zero_sizes() {
    let cases = [
        ("ground.size", "-1.0"),
        ("ground.size", "0.0"),
        ("camera.width", "0"),
        ("camera.height", "-30"),
        ("camera.vfov_deg", "-45.0"),
        ("camera.exposure", "-1.0"),
    ];
    fails_each("size", &cases);
    fails(
        "leaf-size.toml",
        &oak_with("leaf_size", "-0.1"),
        &["leaf_size"],
    );
    fails("height.toml", &oak_with("height", "0.0"), &["height"]);
    fails("leaves.toml", &oak_with("leaves", "-5"), &["leaves"]);
    fails(
        "tree-scale.toml",
        &format!(
            "{VALID}\n[[species]]\nname = \"oak\"\n[[tree]]\nspecies = \"oak\"\nscale = -1.0\n"
        ),
        &["scale"],
    );
    fails(
        "forest-area.toml",
        &format!("{VALID}\n[[species]]\nname = \"oak\"\n[forest]\narea = [-10.0, 10.0]\n"),
        &["forest.area"],
    );
}

#[test]
fn nan_and_infinity() {
    let cases = [
        ("ground.size", "nan"),
        ("ground.albedo", "[0.2, nan, 0.2]"),
        ("camera.eye", "[0.0, nan, 0.0]"),
        ("camera.vfov_deg", "nan"),
        ("camera.target", "[inf, 0.0, 0.0]"),
        ("sky.radiance", "[inf, 1.0, 1.0]"),
        ("sun.irradiance", "[nan, 1.0, 1.0]"),
    ];
    fails_each("nan", &cases);
    fails(
        "nan-sun-elevation.toml",
        &format!("{VALID}\n[sun]\nelevation_deg = -nan\n"),
        &["sun.elevation_deg"],
    );
    fails(
        "nan-leaf.toml",
        &oak_with("leaf_reflectance", "[nan, 0.1, 0.1]"),
        &["leaf_reflectance"],
    );
}

#[test]
fn bad_set_overrides() {
    // Unknown key, no `=`, a value of the wrong type, a value out of range, a path through a
    // value, an array element that does not exist.
    let cases: [(&str, &[&str]); 6] = [
        ("camera.fov=30", &["--set", "fov"]),
        ("camera.width", &["--set", "camera.width"]),
        ("camera.width=wide", &["camera.width"]),
        ("ground.size=-1", &["ground.size"]),
        ("camera.width.x=3", &["camera.width"]),
        ("species.nosuch.leaves=3", &["nosuch"]),
    ];
    for (i, (set, needles)) in cases.into_iter().enumerate() {
        let SceneRun { run, out, _dir, .. } =
            render_scene(&format!("set-{i}.toml"), VALID, &["--set", set]);
        assert_clean_failure(&format!("--set {set}"), &run, &out, needles);
    }
    // Array elements are selected by name or index; one that does not exist is named.
    let with_species = format!("{VALID}\n[[species]]\nname = \"oak\"\n");
    for (i, set) in ["species.pine.leaves=3", "species.3.leaves=3"]
        .into_iter()
        .enumerate()
    {
        let SceneRun { run, out, _dir, .. } = render_scene(
            &format!("set-elem-{i}.toml"),
            &with_species,
            &["--set", set],
        );
        let elem = set.split('.').nth(1).unwrap();
        assert_clean_failure(&format!("--set {set}"), &run, &out, &["--set", elem]);
    }
    // Without a scene file, on the embedded default forest.
    let dir = temp_dir("set-default");
    let out = dir.join("out.png");
    let run = sylva(
        &[
            "render",
            "--out",
            out.to_str().unwrap(),
            "--set",
            "sun.elevation_deg=nan",
        ],
        &dir,
    );
    assert_clean_failure(
        "--set on the default scene",
        &run,
        &out,
        &["sun.elevation_deg"],
    );
}

#[test]
fn missing_and_malformed_obj_files() {
    let species = |obj: &str| {
        format!(
            "{VALID}\n[[species]]\nname = \"t\"\nobj = \"{obj}\"\nleaf_material = \"Leaves\"\n\
             [[tree]]\nspecies = \"t\"\n"
        )
    };
    // The message names the OBJ file (resolved against the scene's folder) and the problem.
    let SceneRun {
        run,
        scene,
        out,
        _dir,
    } = render_scene("obj-missing.toml", &species("gone.obj"), &[]);
    let gone = scene.with_file_name("gone.obj").display().to_string();
    assert_clean_failure("missing OBJ", &run, &out, &[&gone]);

    let dir = temp_dir("obj-bad");
    std::fs::write(dir.join("bad.obj"), "v 1 2 x\nf 1 2 3\n").unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, species("bad.obj")).unwrap();
    let out = dir.join("out.png");
    let run = render_file(&scene, &out, &dir, &[]);
    assert_clean_failure("malformed OBJ", &run, &out, &["bad.obj"]);
}

/// sRGB transfer function of one channel, to 8 bits (docs/lighting.md "Conventions": PNG = sRGB(clamp(e · L))).
fn srgb8(linear: f32) -> u8 {
    let c = linear.clamp(0.0, 1.0);
    let v = if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (v * 255.0).round() as u8
}

#[test]
fn tiny_scene_renders_to_png() {
    // The one-leaf OBJ species, copied next to the scene and referenced by a relative path (which
    // resolves against the scene's folder, not the working directory), standing out of view;
    // the camera looks down on open ground under a uniform sky: every pixel is a · L.
    let dir = temp_dir("png");
    let data = common::data_dir();
    std::fs::create_dir_all(dir.join("trees")).unwrap();
    for f in ["one_leaf.obj", "one_leaf.mtl"] {
        std::fs::copy(data.join(f), dir.join("trees").join(f)).unwrap();
    }
    let text = format!(
        "{}\n[[species]]\nname = \"leaf\"\nobj = \"trees/one_leaf.obj\"\nleaf_material = \"Leaves\"\n\
         [[tree]]\nspecies = \"leaf\"\nposition = [25.0, 0.0, 25.0]\n",
        with(VALID, "camera", "exposure", "2.0")
    );
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("forest.png");
    let elsewhere = std::env::temp_dir();
    let run = render_file(&scene, &out, &elsewhere, &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{}: {stderr}", run.status);
    assert!(
        stderr.trim().is_empty(),
        "a clean render (validation on) prints nothing on stderr, got:\n{stderr}"
    );
    let img = image::open(&out)
        .unwrap_or_else(|e| panic!("{}: {e}", out.display()))
        .into_rgba8();
    assert_eq!(img.dimensions(), (40, 30));
    // Exposure 2 × a · L = 2 × [0.125, 0.4, 0.9] = [0.25, 0.8, 1.8 → clamped to 1].
    let want = [srgb8(0.25), srgb8(0.8), srgb8(1.8), 255];
    for (x, y, p) in img.enumerate_pixels() {
        for c in 0..4 {
            assert!(
                (p.0[c] as i32 - want[c] as i32).abs() <= 1,
                "pixel ({x}, {y}) = {:?}, expected {want:?} (±1)",
                p.0
            );
        }
    }
}

/// `reference --component` offers only the light components a path tracer has: the false-colour
/// neighbours view is refused by the argument parser, before any work, and not listed.
#[test]
fn reference_offers_only_light_components() {
    let d = std::env::temp_dir().join(format!("sylva-cli-refcomp-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let out = d.join("r.exr");
    let run = sylva(
        &[
            "reference",
            "--spp",
            "1",
            "--component",
            "neighbours",
            "--out",
            out.to_str().unwrap(),
        ],
        &d,
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("possible values") && stderr.contains("indirect"),
        "{stderr}"
    );
    let listed = stderr
        .lines()
        .find(|l| l.contains("possible values"))
        .unwrap_or_default();
    assert!(!listed.contains("neighbours"), "{listed}");
    assert!(!out.exists(), "nothing written");
    let help = sylva(&["reference", "--help"], &d);
    assert!(!String::from_utf8_lossy(&help.stdout).contains("neighbours"));
}

/// The output names `compare` writes are checked before it reads anything: a heat map that is not
/// a `.png` is refused (naming it once) and leaves no file; `--heatmap-max` must be a finite
/// number above 0 (a syntax error, status 2), where it used to fall back to 0.25 silently.
#[test]
fn compare_checks_its_outputs_before_any_work() {
    let d = temp_dir("compare-names");
    let stderr = refused(
        &[
            "compare",
            "missing-a.exr",
            "missing-b.exr",
            "--heatmap",
            "h.jpg",
        ],
        &d,
        &["h.jpg", ".png"],
    );
    assert_eq!(
        stderr.matches("h.jpg").count(),
        1,
        "the path once: {stderr}"
    );
    assert!(
        !stderr.contains("missing-a"),
        "checked before reading: {stderr}"
    );
    assert!(!d.join("h.jpg").exists());
    for bad in ["0", "-1", "NaN", "inf"] {
        let run = sylva(&["compare", "a.exr", "b.exr", "--heatmap-max", bad], &d);
        assert_eq!(run.status.code(), Some(2), "--heatmap-max {bad}");
    }
}

/// `--frames 0` is an error for `bench` and `sweep` (it used to report zeros, or time one frame
/// silently), and the sweep creates no output folder for it.
#[test]
fn zero_frames_is_an_error() {
    let d = temp_dir("zero-frames");
    refused(&["bench", "--frames", "0"], &d, &["--frames 0"]);
    refused(
        &["sweep", "--sigma", "1", "--frames", "0", "--out", "swept"],
        &d,
        &["--frames 0"],
    );
    assert!(!d.join("swept").exists(), "no folder for a refused sweep");
}

/// `--device` names the Vulkan device; one that matches nothing is an error that lists the
/// devices there are (it used to be ignored without a word), and writes nothing. `--threads 0`
/// is a syntax error.
#[test]
fn an_unknown_device_is_named_with_the_devices_there_are() {
    let d = temp_dir("device");
    refused(
        &["--device", "no-such-gpu", "render", "--out", "x.png"],
        &d,
        &["no-such-gpu", "the devices are: "],
    );
    assert!(!d.join("x.png").exists());
    // The flag is global: after the command too.
    refused(
        &["render", "--out", "x.png", "--device", "nor-this"],
        &d,
        &["nor-this"],
    );
    assert_eq!(
        sylva(&["--threads", "0", "render", "--out", "x.png"], &d)
            .status
            .code(),
        Some(2)
    );
}

/// A start that fails part-way (here: after the instance and the validation messenger, at the
/// device choice) destroys what it created: the process has no Vulkan instance left.
#[test]
fn a_failed_start_releases_its_instance() {
    use sylva::gpu::{live_instances, Gpu, GpuOptions};
    let before = live_instances();
    let err = Gpu::new(&GpuOptions {
        validation: true,
        device: Some("no-such-gpu".into()),
        ..Default::default()
    })
    .err()
    .expect("no device is called that");
    assert!(err.to_string().contains("no-such-gpu"), "{err}");
    assert_eq!(live_instances(), before, "the instance was destroyed");
}

/// `--quiet` silences progress and summaries on stderr, nothing else: the files are the same.
#[test]
fn quiet_silences_progress_only() {
    let d = temp_dir("quiet");
    let small = ["--set", "camera.width=16", "--set", "camera.height=12"];
    let mut loud = vec!["export", "--out", "loud"];
    loud.extend(small);
    let run = sylva(&loud, &d);
    assert!(run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("triangles"), "the summary: {stderr}");
    let mut quiet = vec!["-q", "export", "--out", "quiet"];
    quiet.extend(small);
    let run = sylva(&quiet, &d);
    assert!(run.status.success());
    assert_eq!(
        String::from_utf8_lossy(&run.stderr),
        "",
        "nothing on stderr"
    );
    assert_eq!(
        std::fs::read(d.join("loud/scene.json")).unwrap(),
        std::fs::read(d.join("quiet/scene.json")).unwrap()
    );
    assert_eq!(
        sylva(&["-q", "-v", "export", "--out", "x"], &d)
            .status
            .code(),
        Some(2),
        "--quiet and --verbose conflict"
    );
}

/// The display transform on the GPU against its closed form (docs/lighting.md "Display"): open
/// ground of albedo a under a uniform sky L, rendered with `camera.display = "filmic"` and
/// `camera.metering = "incident"`. The horizontal irradiance is π L, so the metered exposure is
/// e = exposure · π / Y(π L) and every pixel is sRGB(filmic(e · a · L)), computed by
/// `sylva::display` (the CPU oracle).
#[test]
fn filmic_display_with_incident_metering_is_its_closed_form() {
    use sylva::display::{encode, metered_exposure, Metering, ToneCurve};
    let dir = temp_dir("filmic");
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        with(
            &with(
                &with(VALID, "camera", "display", "\"filmic\""),
                "camera",
                "metering",
                "\"incident\"",
            ),
            "camera",
            "exposure",
            "1.5",
        ),
    )
    .unwrap();
    let out = dir.join("filmic.png");
    let run = render_file(&scene, &out, &dir, &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.trim().is_empty(), "{stderr}");
    let sky = glam::Vec3::new(0.5, 0.8, 1.2);
    let albedo = glam::Vec3::new(0.25, 0.5, 0.75);
    let e = metered_exposure(1.5, Metering::Incident, std::f32::consts::PI * sky);
    let [r, g, b] = encode(albedo * sky, e, ToneCurve::Filmic);
    let clamp = encode(albedo * sky, e, ToneCurve::Clamp);
    assert_ne!([r, g, b], clamp, "the curve is visible in this scene");
    let img = image::open(&out).unwrap().into_rgba8();
    for (x, y, p) in img.enumerate_pixels() {
        for (c, want) in [r, g, b, 255].into_iter().enumerate() {
            assert!(
                (p.0[c] as i32 - want as i32).abs() <= 1,
                "pixel ({x}, {y}) = {:?}, expected {:?} (±1)",
                p.0,
                [r, g, b, 255]
            );
        }
    }
}

/// `bench --sigma` takes what `indirect.sigma` takes (numbers or `auto`, as `sweep --sigma`); a bad
/// value is refused by the scene's validation, naming the key.
#[test]
fn bench_sigma_is_validated_as_the_scene_key() {
    let d = temp_dir("bench-sigma");
    refused(
        &["bench", "--sigma", "bogus", "--frames", "1"],
        &d,
        &["indirect.sigma", "auto"],
    );
}

/// `render --leaf-flux F.csv`: the default forest (small image, few leaves) writes one row per
/// leaf with the header docs/cli.md lists, every absorbed flux finite and ≥ 0 and some > 0;
/// a scene without the exchange (`indirect.kernel = "none"`) is refused, naming why.
#[test]
fn leaf_fluxes_are_written_or_refused() {
    let dir = temp_dir("leaf-flux");
    let small = [
        "--set",
        "camera.width=32",
        "--set",
        "camera.height=24",
        "--set",
        "species.oak.leaves=300",
        "--set",
        "species.pine.leaves=200",
        "--set",
        "indirect.sigma=0.5",
    ];
    let mut args = vec!["render", "--out", "f.png", "--leaf-flux", "f.csv", "--json"];
    args.extend(small);
    let run = sylva(&args, &dir);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let figures: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let csv = std::fs::read_to_string(dir.join("f.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("leaf,species,instance,x,y,z,nx,ny,nz,area_m2,e_front_r,e_front_g,e_front_b,e_back_r,e_back_g,e_back_b,absorbed_r,absorbed_g,absorbed_b")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len() as u64, figures["leaves"].as_u64().unwrap());
    assert!(rows
        .iter()
        .all(|r| r.len() == 19 && r[16..].iter().all(|a| a.is_finite() && *a >= 0.0)));
    assert!(rows.iter().any(|r| r[17] > 0.0), "some leaf absorbs light");
    let mut args = vec![
        "render",
        "--out",
        "g.png",
        "--leaf-flux",
        "g.csv",
        "--set",
        "indirect.kernel=none",
    ];
    args.extend(small);
    refused(
        &args,
        &dir,
        &["--leaf-flux needs the per-leaf light exchange"],
    );
    assert!(!dir.join("g.csv").exists());
}

/// `fluxes --approximation`: a plot's budget as JSON, one row per bounce count with a balance
/// that adds up; an even `--tiles`, a round ground and `--tiles` without `--approximation` are
/// refused, naming the problem.
#[test]
fn approximation_fluxes_are_printed_or_refused() {
    let dir = temp_dir("approximation-fluxes");
    let mut leaves = String::new();
    for i in 0..40 {
        let (x, z) = ((i % 7) as f64 * 0.5 - 1.5, (i / 7) as f64 * 0.5 - 1.4);
        leaves += &format!("0.1 {x} {} {z} 0 1 0\n", 1.0 + 0.05 * (i % 3) as f64);
    }
    std::fs::write(dir.join("plot.txt"), leaves).unwrap();
    let plot = |ground: &str| {
        format!(
            "[sun]\nelevation_deg = 60.0\n[ground]\n{ground}albedo = [0.2, 0.2, 0.2]\n[indirect]\nbounces = 2\nsigma = 0.5\n[[species]]\nname = \"p\"\nleaf_cloud = \"plot.txt\"\n[[tree]]\nspecies = \"p\"\nposition = [0.0, 0.0, 0.0]\n"
        )
    };
    std::fs::write(dir.join("plot.toml"), plot("size = 4.0\n")).unwrap();
    let run = sylva(&["fluxes", "plot.toml", "--approximation", "--json"], &dir);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let b = &v["approximation"];
    // Leaves up to 1.1 m over 4 m cells: four canopy heights (4.4 m) need two cells around.
    assert_eq!(b["tiles"].as_u64(), Some(5), "{v}");
    let budgets = b["budgets"].as_array().unwrap();
    assert_eq!(budgets.len(), 3, "0, 1 and 2 bounces");
    for x in budgets {
        let g = |k: &str| x[k][1].as_f64().unwrap();
        let sum = g("absorbed_by_leaves")
            + g("absorbed_by_soil")
            + g("absorbed_by_bark")
            + g("escaped")
            + g("in_flight");
        assert!((sum - g("intercepted")).abs() < 1e-6, "{x}");
    }
    refused(
        &["fluxes", "plot.toml", "--approximation", "--tiles", "4"],
        &dir,
        &["plot.toml", "odd"],
    );
    // A usage error (clap's status 2), naming the missing flag.
    let run = sylva(&["fluxes", "plot.toml", "--tiles", "3"], &dir);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--approximation"));
    std::fs::write(
        dir.join("round.toml"),
        plot("size = 4.0\nextent = \"infinite\"\n"),
    )
    .unwrap();
    refused(
        &["fluxes", "round.toml", "--approximation"],
        &dir,
        &["round.toml", "square"],
    );
}
