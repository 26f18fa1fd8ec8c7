//! Helpers shared by the integration tests: a validated GPU, one-shot renders, pixel checks.
//!
//! Every GPU test goes through [`with_gpu`]: the Khronos validation layer is on, and once the
//! `Gpu` (and with it every resource of the frame) is dropped, its message log — validation
//! messages and allocator leaks — must be empty.
#![allow(dead_code)]

pub mod catalogue;

use glam::Vec3;
use std::path::{Path, PathBuf};
use std::process::Command;
use sylva::forest::Forest;
use sylva::gpu::{Gpu, GpuOptions};
use sylva::renderer::{
    render_once, BuildRenderer, Component, ComponentImages, FrameOutput, FrameRequest, Renderer,
};
use sylva::scene::Scene;

/// The forest of `scene`, a renderer `build` makes of it and its first frame, with the float
/// images and, when `ldr` says, that component tone-mapped.
pub fn first_frame(
    gpu: &Gpu,
    scene: &Scene,
    build: BuildRenderer,
    ldr: Option<Component>,
) -> (Forest, Renderer, FrameOutput) {
    let forest = Forest::build(scene).expect("forest");
    let mut r = build(gpu, scene, &forest).expect("renderer");
    let out = r
        .render(
            gpu,
            FrameRequest {
                ldr,
                float_components: true,
                keep_ldr_on_gpu: false,
            },
        )
        .expect("frame");
    (forest, r, out)
}

/// `tests/data`, where the small test assets live (OBJ species …).
pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("data")
}

/// Parses scene text (relative paths resolve against `tests/data`); panics with the message.
pub fn scene(text: &str) -> Scene {
    scene_with(text, &[])
}

/// Like [`scene`], with `--set` overrides.
pub fn scene_with(text: &str, overrides: &[&str]) -> Scene {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::from_toml(text, "test scene", &data_dir(), &overrides)
        .unwrap_or_else(|e| panic!("test scene does not load: {e}"))
}

/// The embedded default forest with `--set` overrides.
pub fn default_forest(overrides: &[&str]) -> Scene {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::default_forest(&overrides).unwrap_or_else(|e| panic!("default scene does not load: {e}"))
}

/// The passes a light change runs, in recording order (docs/architecture.md "The frame"): the
/// shadow map, each exchange element's direct light, the exchange.
pub const LIGHT_PASSES: [&str; 3] = ["shadow", "leaf-direct", "indirect"];
/// The passes every frame of a supersampled view runs after them: the forward pass, the sky
/// background nested in it, the resolve.
pub const VIEW_PASSES: [&str; 3] = ["forward", "sky", "resolve"];

/// The embedded default forest with the `--set` overrides `base`, then `extra`.
pub fn default_forest_with(base: &[&str], extra: &[&str]) -> Scene {
    default_forest(&[base, extra].concat())
}

/// Runs `f` with a fresh headless GPU that has the validation layer on, drops the GPU (and with
/// it every resource), and returns `f`'s result with every message the validation layer or the
/// allocator's leak check logged.
pub fn run_validated<R>(f: impl FnOnce(&Gpu) -> R) -> (R, Vec<String>) {
    let gpu = validated_gpu();
    let log = gpu.message_log();
    let result = f(&gpu);
    drop(gpu);
    let messages = log.lock().unwrap_or_else(|p| p.into_inner()).clone();
    (result, messages)
}

/// A GPU with the Khronos validation layer on, for tests that keep one across many frames; end
/// them with [`assert_silent`].
pub fn validated_gpu() -> Gpu {
    Gpu::new(&GpuOptions {
        validation: true,
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("cannot create a validated Vulkan device: {e}"))
}

/// Drops `gpu` (and with it everything on it) and fails when validation or teardown logged anything.
pub fn assert_silent(gpu: Gpu) {
    let log = gpu.message_log();
    drop(gpu);
    let messages = log.lock().unwrap_or_else(|p| p.into_inner()).clone();
    assert_no_messages(&messages);
}

/// Fails the test when the validation layer / teardown logged anything.
pub fn assert_no_messages(messages: &[String]) {
    assert!(
        messages.is_empty(),
        "the validation layer / teardown reported {} message(s):\n{}",
        messages.len(),
        messages.join("\n")
    );
}

/// [`run_validated`], asserting at once that nothing was logged.
pub fn with_gpu<R>(f: impl FnOnce(&Gpu) -> R) -> R {
    let (result, messages) = run_validated(f);
    assert_no_messages(&messages);
    result
}

/// A rendered frame: the float component images and the figures of the run.
///
/// It also carries the validation messages of the GPU that rendered it, and fails the test when
/// it is dropped with any (unless the test is already failing): the test's own checks run first,
/// so a wrong image and a validation message are both reported.
pub struct Frame {
    pub images: ComponentImages,
    pub passes: Vec<&'static str>,
    pub leaves: usize,
    pub trees: usize,
    pub warnings: Vec<String>,
    messages: Vec<String>,
}

impl Frame {
    pub fn width(&self) -> u32 {
        self.images.width
    }
    pub fn height(&self) -> u32 {
        self.images.height
    }
    pub fn get(&self, c: Component) -> Vec<Vec3> {
        self.images.get(c)
    }
}

impl Drop for Frame {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            assert_no_messages(&self.messages);
        }
    }
}

/// Renders `scene` once on a fresh validated GPU (see [`run_validated`]); the returned frame
/// checks the validation log when dropped.
pub fn render(scene: &Scene) -> Frame {
    let (mut frame, messages) = run_validated(|gpu| render_on(gpu, scene));
    frame.messages = messages;
    frame
}

/// Renders `scene` on an existing GPU (whose log the caller checks).
pub fn render_on(gpu: &Gpu, scene: &Scene) -> Frame {
    let run = render_once(gpu, scene, FrameRequest::float_components())
        .unwrap_or_else(|e| panic!("render failed: {e}"));
    let images = run
        .output
        .components
        .expect("float components were requested");
    assert_eq!(
        (images.width, images.height),
        (scene.camera.width, scene.camera.height)
    );
    Frame {
        images,
        passes: run.passes,
        leaves: run.leaves,
        trees: run.trees,
        warnings: run.warnings,
        messages: Vec::new(),
    }
}

/// Every component of the frame, named, for checks that apply to all of them.
pub const ALL_COMPONENTS: [Component; 5] = [
    Component::Total,
    Component::Sun,
    Component::Sky,
    Component::Direct,
    Component::Indirect,
];

/// Index of pixel (x, y), row 0 at the top.
pub fn idx(width: u32, x: u32, y: u32) -> usize {
    (y * width + x) as usize
}

/// Largest per-channel relative error `|got − want| / want` (`want` > 0 in every channel).
pub fn rel_err(got: Vec3, want: Vec3) -> f32 {
    assert!(want.min_element() > 0.0, "reference {want} must be > 0");
    ((got - want).abs() / want).max_element()
}

/// The first non-finite value of an image, as (pixel, value).
pub fn first_non_finite(img: &[Vec3]) -> Option<(usize, Vec3)> {
    img.iter()
        .enumerate()
        .find(|(_, p)| !p.is_finite())
        .map(|(i, p)| (i, *p))
}

/// A fresh, empty folder under the system temp dir, unique to this process and `name`; removed
/// when dropped, unless the test is failing (its files are then left to look at).
pub fn temp_dir(name: &str) -> TempDir {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "sylva-test-{}-{}-{name}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    TempDir(dir)
}

/// See [`temp_dir`].
pub struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The environment every `sylva` run of the tests has: the validation layer on (every message is
/// an error), logs at `warn`, a runtime folder.
pub fn with_test_env(cmd: &mut Command) -> &mut Command {
    cmd.env("SYLVA_VALIDATION", "1").env("SYLVA_LOG", "warn");
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        cmd.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    cmd
}

/// The `sylva` binary, in the tests' environment ([`with_test_env`]).
pub fn sylva_command() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sylva"));
    with_test_env(&mut cmd);
    cmd
}

/// Runs `cmd` (`what` names it in failures), asserts exit 0 and a clean stderr — no validation or
/// teardown message, no panic, no error, no live allocation — and returns stdout.
pub fn run_clean(mut cmd: Command, what: &str) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot run: {e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{what}: exit {:?}\nstderr:\n{stderr}",
        out.status
    );
    for bad in ["panicked", "error:"] {
        assert!(
            !stderr.contains(bad),
            "{what}: stderr contains `{bad}`:\n{stderr}"
        );
    }
    assert_no_validation(&stderr);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Fails on any message of the validation layer or the teardown's leak check in `stderr` (a run
/// that was meant to fail, too).
pub fn assert_no_validation(stderr: &str) {
    for bad in [
        "VALIDATION",
        "Validation",
        "VUID",
        "vulkan:",
        "live allocation",
    ] {
        assert!(!stderr.contains(bad), "stderr contains `{bad}`:\n{stderr}");
    }
}
