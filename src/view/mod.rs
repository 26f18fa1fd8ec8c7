//! `sylva view`: the forest in a window (winit + an ash swapchain), rendering the same frame
//! graph as `render`.
//!
//! A real-time loop: each frame the [`Renderer`] records its passes (rendered and tone-mapped at
//! its own size: the scene camera's, at first the window's) into the command buffer of one of
//! [`swapchain::FRAMES_IN_FLIGHT`] frame slots, and [`swapchain::Presenter`] adds the copy of the
//! tone-mapped pixels onto the swapchain image: one submission, no pixel through the host, the CPU
//! a frame ahead of the GPU. The window's title shows the frame time and each GPU pass's time.
//! When the window's size changes the swapchain is re-created at once and the frame is shown
//! scaled to fit; once the size has held still for [`REBUILD_AFTER`], the renderer is rebuilt at
//! the window's size (a rebuild is a new `Renderer`: geometry upload, exchange set-up). A new
//! σ, kernel, cut-off, bounce count or mode re-builds the exchange and the forward pass only
//! (`Renderer::set_kernel`). Input goes through the window-free [`controller::Controller`].

pub mod controller;
pub mod swapchain;

use crate::forest::Forest;
use crate::gpu::{Gpu, GpuOptions, MessageLog, PassTiming};
use crate::renderer::{Component, CpuSpan, FramePass, FrameRequest, RenderError, Renderer};
use crate::scene::Scene;
use anyhow::{anyhow, Context as _, Result};
use controller::{Controller, Input, Key};
use raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use swapchain::{FrameSource, PresentMode, Presented, Presenter, Screenshot};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{DeviceEvent, DeviceId, ElementState, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{Window, WindowId};

/// How long the window's size must hold still before the renderer is rebuilt at that size.
pub const REBUILD_AFTER: Duration = Duration::from_millis(250);

/// What `sylva view` was asked to do.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    pub scene: Scene,
    pub present_mode: PresentMode,
    /// Render this many frames, then exit (scripted runs).
    pub frames: Option<u64>,
    /// Write the last frame (of `frames`) here.
    pub screenshot: Option<PathBuf>,
    /// Scripted stress: resize the window this many times, minimise and restore it in between.
    pub stress_resize: Option<u32>,
    /// Scripted camera: each frame the camera turns 0.05 rad about the scene camera's target (as
    /// `sylva bench --motion camera` turns it), so that the two measure the same frames.
    pub orbit: bool,
    /// Validation layer on.
    pub validation: bool,
    /// The Vulkan device (a name substring, [`GpuOptions::device`]).
    pub device: Option<String>,
}

/// Figures of a view session.
#[derive(Debug, Clone, Default)]
pub struct ViewReport {
    pub device: String,
    pub driver: String,
    pub frames: u64,
    /// Frames rendered while the window's size and the renderer's differed (shown scaled).
    pub scaled_frames: u64,
    pub swapchains: u32,
    pub renderer_builds: u32,
    /// Kernel changes applied to the renderer in place (`Renderer::set_kernel`).
    pub kernel_changes: u32,
    /// Each presented frame, in order.
    pub frame_times: Vec<ViewFrame>,
    pub cpu_spans: Vec<CpuSpan>,
    pub trees: usize,
    pub leaves: usize,
    pub exchange: Option<crate::renderer::exchange::ExchangeFigures>,
    /// Validation and teardown (leak) messages, collected after everything was released.
    pub messages: Vec<String>,
    pub total_ms: f64,
    /// Where screenshots went.
    pub screenshots: Vec<PathBuf>,
}

/// One presented frame's figures.
#[derive(Debug, Clone, Default)]
pub struct ViewFrame {
    /// Wall time since the previous frame was presented (the first: since it began), ms: what
    /// the frame costs the window, CPU and GPU together.
    pub ms: f64,
    /// Its GPU passes (known once it completed: empty without timestamps).
    pub gpu_passes: Vec<PassTiming>,
    /// It ran a light pass (shadow, leaf-direct or an exchange bounce): the light had changed or
    /// was still converging.
    pub relit: bool,
}

/// Everything that lives as long as the window; fields drop in order: the renderer and the
/// presenter (surface) before the device, the device before the window.
struct Session {
    renderer: Option<Renderer>,
    presenter: Presenter,
    forest: Forest,
    gpu: Gpu,
    window: Arc<Window>,
    /// The scene as the controls have changed it (camera size = the renderer's).
    scene: Scene,
    /// The window's last known inner size and when it last changed.
    size: PhysicalSize<u32>,
    resized_at: Instant,
    needs_swapchain: bool,
}

struct Stress {
    total: u32,
    done: u32,
    /// Frames presented at the current step.
    frames_at_step: u32,
}

struct App {
    opts: ViewOptions,
    controller: Controller,
    session: Option<Session>,
    report: ViewReport,
    log: Option<MessageLog>,
    error: Option<anyhow::Error>,
    last_tick: Instant,
    title_at: Instant,
    title_frames: u64,
    stress: Option<Stress>,
    shots: u32,
    started: Instant,
    /// Warnings already printed: a rebuild (a new σ, a new size) prints only new ones.
    warned: std::collections::BTreeSet<String>,
    /// Where the next frame's screenshot goes (F12).
    shot_pending: Option<PathBuf>,
    /// When the last frame was presented.
    last_present: Option<Instant>,
    /// Frames of `report.frame_times` whose GPU pass times came back.
    timed: usize,
}

fn key_of(code: KeyCode) -> Option<Key> {
    Some(match code {
        KeyCode::KeyW => Key::Forward,
        KeyCode::KeyS => Key::Back,
        KeyCode::KeyA => Key::Left,
        KeyCode::KeyD => Key::Right,
        KeyCode::KeyQ => Key::Down,
        KeyCode::KeyE => Key::Up,
        KeyCode::KeyF => Key::FrameForest,
        KeyCode::ArrowLeft => Key::SunWest,
        KeyCode::ArrowRight => Key::SunEast,
        KeyCode::ArrowUp => Key::SunHigher,
        KeyCode::ArrowDown => Key::SunLower,
        KeyCode::KeyT => Key::TimeOfDay,
        KeyCode::BracketRight | KeyCode::Equal | KeyCode::NumpadAdd => Key::SigmaUp,
        KeyCode::BracketLeft | KeyCode::Minus | KeyCode::NumpadSubtract => Key::SigmaDown,
        KeyCode::Period => Key::CutoffUp,
        KeyCode::Comma => Key::CutoffDown,
        KeyCode::KeyK => Key::NextKernel,
        KeyCode::KeyB => Key::NextBounces,
        KeyCode::KeyM => Key::ToggleMode,
        KeyCode::Digit1 => Key::Show(Component::Sun),
        KeyCode::Digit2 => Key::Show(Component::Sky),
        KeyCode::Digit3 => Key::Show(Component::Indirect),
        KeyCode::Digit4 => Key::Show(Component::Total),
        KeyCode::Digit5 => Key::Show(Component::Neighbours),
        KeyCode::F12 => Key::Screenshot,
        KeyCode::Escape => Key::Quit,
        _ => return None,
    })
}

/// One-line help printed at start.
pub const KEYS_HELP: &str = "drag mouse: look | WASD/QE: fly | wheel: speed | F: frame forest | \
arrows: sun | T: time of day | [ ]: σ ÷/× 1.25 | , .: cutoff | K: kernel | B: bounces | \
M: per-leaf/per-fragment | 1 sun 2 sky 3 indirect 4 total 5 neighbours | F12: screenshot | Esc: quit";

/// Prints each warning not in `warned` yet (`warning: …` on stderr) and remembers it: a rebuild
/// prints only new ones.
fn warn_once<'a>(
    warned: &mut std::collections::BTreeSet<String>,
    warnings: impl IntoIterator<Item = &'a String>,
) {
    for w in warnings {
        if warned.insert(w.clone()) {
            eprintln!("warning: {w}");
        }
    }
}

impl App {
    fn fail(&mut self, el: &ActiveEventLoop, e: anyhow::Error) {
        if self.error.is_none() {
            self.error = Some(e);
        }
        el.exit();
    }

    fn start(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let scene = self.opts.scene.clone();
        let (w, h) = (scene.camera.width, scene.camera.height);
        let attrs = Window::default_attributes()
            .with_title("sylva")
            .with_inner_size(PhysicalSize::new(w, h));
        let window = Arc::new(el.create_window(attrs).context("cannot open a window")?);
        let display = el
            .display_handle()
            .map_err(|e| anyhow!("no display handle: {e}"))?
            .as_raw();
        let exts = ash_window::enumerate_required_extensions(display)
            .context("this display has no Vulkan surface extension")?;
        let surface_extensions = exts
            .iter()
            // SAFETY: ash-window returns pointers to ash's `'static` extension-name constants.
            .map(|p| unsafe { std::ffi::CStr::from_ptr(*p) })
            .collect();
        let gpu = Gpu::new(&GpuOptions {
            validation: self.opts.validation,
            surface_extensions,
            device: self.opts.device.clone(),
        })
        .context("starting Vulkan")?;
        self.log = Some(gpu.message_log());
        self.report.device = gpu.device_name();
        self.report.driver = gpu.driver_info();
        let handle = window
            .window_handle()
            .map_err(|e| anyhow!("no window handle: {e}"))?
            .as_raw();
        // SAFETY: the instance has the surface extensions for this display; the window outlives
        // the surface (the presenter that owns it drops first, see `Session`).
        let surface = unsafe {
            ash_window::create_surface(&gpu.ctx.entry, &gpu.ctx.instance, display, handle, None)
        }
        .map_err(|e| anyhow!("cannot create a Vulkan surface for the window: {e}"))?;
        let presenter = Presenter::new(&gpu, surface, self.opts.present_mode)?;
        let t = Instant::now();
        let forest = Forest::build(&scene)?;
        self.report.cpu_spans.push(CpuSpan::since("forest", t));
        warn_once(&mut self.warned, &forest.warnings);
        self.report.trees = forest.instances.len();
        self.report.leaves = forest.leaves.len();
        let size = window.inner_size();
        self.session = Some(Session {
            renderer: None,
            presenter,
            forest,
            gpu,
            window,
            scene,
            size,
            resized_at: Instant::now() - REBUILD_AFTER,
            needs_swapchain: true,
        });
        self.build_renderer()?;
        if let Some(n) = self.opts.stress_resize {
            self.stress = Some(Stress {
                total: n,
                done: 0,
                frames_at_step: 0,
            });
        }
        if self.opts.frames.is_none() {
            eprintln!("{KEYS_HELP}");
        }
        self.last_tick = Instant::now();
        self.title_at = Instant::now();
        Ok(())
    }

    /// A new renderer for the session's scene (the controller's state applied).
    fn build_renderer(&mut self) -> Result<()> {
        let s = self.session.as_mut().expect("session");
        // The frames in flight use the old renderer's resources.
        s.presenter.wait_idle()?;
        s.renderer = None;
        self.controller.apply(&mut s.scene);
        let t = Instant::now();
        let shown = self.controller.component;
        let mut r = Renderer::for_component(&s.gpu, &s.scene, &s.forest, shown)?;
        // When the sun moves, one bounce of the exchange per frame: the window stays responsive
        // and the image converges to the one-shot render within `indirect.bounces` frames.
        r.set_progressive_bounces(true);
        // The exchange's warnings, as every command prints them.
        warn_once(
            &mut self.warned,
            r.exchange.iter().flat_map(|x| &x.warnings),
        );
        if self.report.renderer_builds == 0 {
            self.report.cpu_spans.append(&mut r.cpu_spans);
            self.report.exchange = r.exchange.as_ref().map(|x| x.figures());
        } else {
            tracing::info!(
                "renderer rebuilt at {}×{} in {:.0} ms",
                r.width,
                r.height,
                t.elapsed().as_secs_f64() * 1e3
            );
        }
        self.report.renderer_builds += 1;
        s.renderer = Some(r);
        Ok(())
    }

    /// A new kernel (σ, kernel, cut-off, bounces, mode) for the renderer: its exchange and forward
    /// pass re-built, the rest kept; a new renderer when the change adds or removes the exchange.
    fn set_kernel(&mut self) -> Result<()> {
        let s = self.session.as_mut().expect("session");
        s.presenter.wait_idle()?;
        self.controller.apply(&mut s.scene);
        let t = Instant::now();
        let r = s.renderer.as_mut().expect("renderer");
        match r.set_kernel(&s.gpu, &s.scene, &s.forest) {
            Ok(_) => {}
            Err(RenderError::Settings(_)) => return self.build_renderer(),
            Err(e) => return Err(e.into()),
        }
        warn_once(
            &mut self.warned,
            r.exchange.iter().flat_map(|x| &x.warnings),
        );
        self.report.kernel_changes += 1;
        tracing::info!(
            "exchange re-built in {:.0} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
        Ok(())
    }

    /// Applies the controller's changes to the renderer.
    fn apply_changes(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let ch = self.controller.take_changes();
        if ch.quit {
            el.exit();
        }
        if ch.screenshot {
            self.shot_pending = Some(PathBuf::from(format!("sylva-view-{:03}.png", self.shots)));
            self.shots += 1;
        }
        let s = self.session.as_mut().expect("session");
        // Size held still and differs from the renderer's: rebuild at the window's size.
        let size = s.size;
        if size.width > 0
            && size.height > 0
            && (size.width != s.scene.camera.width || size.height != s.scene.camera.height)
            && s.resized_at.elapsed() >= REBUILD_AFTER
        {
            s.scene.camera.width = size.width;
            s.scene.camera.height = size.height;
            return self.build_renderer();
        }
        if ch.kernel {
            // (the light and the camera of the same tick follow below)
            self.set_kernel()?;
        }
        let s = self.session.as_mut().expect("session");
        if ch.light || ch.view {
            self.controller.apply(&mut s.scene);
            let r = s.renderer.as_mut().expect("renderer");
            if ch.light {
                // A light change uploads a new sky that frames in flight may still sample (rare,
                // and the frame re-lights anyway: waiting costs nothing that shows).
                s.presenter.wait_idle()?;
                match r.set_light(&s.gpu, &s.scene, &s.forest) {
                    Ok(()) => {}
                    // Built without a (risen) sun: a new renderer has the passes it needs
                    // once the sun is up (below the horizon it brings no light anyway).
                    Err(RenderError::Settings(_)) => {
                        if s.scene.sun.as_ref().is_some_and(|x| x.is_up()) {
                            return self.build_renderer();
                        }
                    }
                    Err(e) => return Err(e.into()),
                }
            } else {
                r.set_view(&s.scene, &s.forest)?;
            }
        }
        Ok(())
    }

    fn frame(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let now = Instant::now();
        let dt = (now - self.last_tick).as_secs_f64();
        self.last_tick = now;
        if self.opts.orbit && self.report.frames > 0 {
            self.controller.orbit(self.opts.scene.camera.target, 0.05);
        }
        self.controller.update(dt);
        self.apply_changes(el)?;
        let s = self.session.as_mut().expect("session");
        if s.size.width == 0 || s.size.height == 0 {
            return Ok(()); // minimised: nothing to draw, nothing to present to
        }
        if s.needs_swapchain {
            s.presenter.recreate(s.size.width, s.size.height)?;
            s.needs_swapchain = false;
            self.report.swapchains = s.presenter.swapchains_created;
        }
        let Some(extent) = s.presenter.extent() else {
            return Ok(());
        };
        let Session {
            renderer,
            presenter,
            gpu,
            ..
        } = s;
        let r = renderer.as_mut().expect("renderer");
        let shown = self.controller.component;
        if !r.shows(&s.scene, shown) {
            // The total alone, or every component apart: the forward pass is re-built for the
            // images the shown component needs (the frames in flight use the old ones).
            presenter.wait_idle()?;
            r.set_shown(gpu, &s.scene, &s.forest, shown)?;
        }
        let (w, h) = (r.width, r.height);
        let matches = extent.width == w && extent.height == h;
        let last = self
            .opts
            .frames
            .is_some_and(|n| self.report.frames + 1 >= n)
            && matches;
        let shot_path = match self.shot_pending.take() {
            Some(p) => Some(p),
            None if last && self.stress.is_none() => self.opts.screenshot.clone(),
            None => None,
        };
        // A screenshot is read back from the swapchain; where it cannot be read, the renderer's
        // pixels come back to the host instead.
        let host_pixels = shot_path.is_some() && !presenter.can_read();
        let req = FrameRequest {
            ldr: Some(shown),
            float_components: false,
            keep_ldr_on_gpu: !host_pixels,
        };
        let mut passes = Vec::new();
        let presented = presenter.present_frame(shot_path.is_some(), |cmd, ts| {
            passes = r.record(gpu, cmd, req, ts)?;
            Ok(r.ldr_pixels().map(|b| FrameSource {
                buffer: b.raw,
                width: w,
                height: h,
            }))
        })?;
        if presented.status == Presented::Recreate {
            s.needs_swapchain = true;
        }
        if let Some(t) = presented.finished {
            self.timings_came_back(t);
        }
        if !presented.submitted {
            return Ok(());
        }
        let start = self.last_present.unwrap_or(now);
        self.last_present = Some(Instant::now());
        self.report.frames += 1;
        if !matches {
            self.report.scaled_frames += 1;
        }
        self.report.frame_times.push(ViewFrame {
            ms: start.elapsed().as_secs_f64() * 1e3,
            gpu_passes: Vec::new(),
            relit: passes
                .iter()
                .any(|p| p.follows_the_light() || *p == FramePass::Indirect),
        });
        self.title_frames += 1;
        if let Some(path) = shot_path {
            self.save_screenshot(path, presented.shot)?;
        }
        self.update_title();
        self.step_stress();
        let done_frames = self.opts.frames.is_some_and(|n| self.report.frames >= n);
        let s = self.session.as_ref().expect("session");
        let settled = s.scene.camera.width == s.size.width
            && s.scene.camera.height == s.size.height
            && !s.needs_swapchain;
        if done_frames && self.stress.is_none() && settled {
            el.exit();
        }
        Ok(())
    }

    /// The GPU pass times of the earliest frame whose times had not come back.
    fn timings_came_back(&mut self, t: Vec<PassTiming>) {
        if let Some(f) = self.report.frame_times.get_mut(self.timed) {
            f.gpu_passes = t;
        }
        self.timed += 1;
    }

    /// Writes the frame just presented to `path`: the image read back from the swapchain
    /// (`shot`), or where it cannot be read, the renderer's pixels that were copied onto it.
    fn save_screenshot(&mut self, path: PathBuf, shot: Option<Screenshot>) -> Result<()> {
        let (w, h, px) = match shot {
            Some(shot) => shot,
            None => {
                let s = self.session.as_ref().expect("session");
                s.presenter.wait_idle()?;
                let r = s.renderer.as_ref().expect("renderer");
                let (w, h) = (r.width, r.height);
                let px = r
                    .ldr_host_pixels()?
                    .unwrap_or_else(|| [0u8, 0, 0, 255].repeat((w * h) as usize));
                (w, h, px)
            }
        };
        crate::image_files::write_png(&path, w, h, &px)?;
        if self.opts.frames.is_none() {
            eprintln!("screenshot: {}", path.display());
        }
        self.report.screenshots.push(path);
        Ok(())
    }

    /// Scripted resizes: every 3 presented frames a new size; every 10th step the window is
    /// minimised (and hidden) for a frame and restored.
    fn step_stress(&mut self) {
        let Some(st) = self.stress.as_mut() else {
            return;
        };
        let s = self.session.as_mut().expect("session");
        st.frames_at_step += 1;
        if st.frames_at_step < 3 {
            return;
        }
        st.frames_at_step = 0;
        if st.done >= st.total {
            // Back to the scene's size; the run ends once the renderer has caught up.
            let (w, h) = (self.opts.scene.camera.width, self.opts.scene.camera.height);
            let _ = s.window.request_inner_size(PhysicalSize::new(w, h));
            self.stress = None;
            return;
        }
        let k = st.done;
        st.done += 1;
        // Drive the controls too, through the same controller as the keyboard and mouse.
        let c = &mut self.controller;
        let hold = |c: &mut Controller, key, pressed| c.input(Input::Key { key, pressed });
        let tap = |c: &mut Controller, key| {
            c.input(Input::Key { key, pressed: true });
            c.input(Input::Key {
                key,
                pressed: false,
            });
        };
        match k {
            5 => hold(c, Key::Forward, true),
            8 => hold(c, Key::Forward, false),
            10 => hold(c, Key::SunEast, true),
            13 => hold(c, Key::SunEast, false),
            15 => {
                c.input(Input::MouseButton { pressed: true });
                c.input(Input::MouseMotion { dx: 40.0, dy: 10.0 });
                c.input(Input::MouseButton { pressed: false });
            }
            20 => tap(c, Key::SigmaUp),
            30 => tap(c, Key::NextKernel),
            35 | 38 => tap(c, Key::TimeOfDay),
            _ => {}
        }
        let comps = [
            Component::Sun,
            Component::Sky,
            Component::Indirect,
            Component::Total,
        ];
        c.input(Input::Key {
            key: Key::Show(comps[k as usize % 4]),
            pressed: true,
        });
        if k % 10 == 9 {
            s.window.set_minimized(true);
            s.window.set_visible(false);
            s.window.set_visible(true);
            s.window.set_minimized(false);
        }
        let w = 64 + (k * 53) % 300;
        let h = 48 + (k * 37) % 220;
        let _ = s.window.request_inner_size(PhysicalSize::new(w, h));
    }

    fn update_title(&mut self) {
        let dt = self.title_at.elapsed().as_secs_f64();
        if dt < 0.5 && self.report.frames > 1 {
            return;
        }
        let fps = self.title_frames as f64 / dt.max(1e-9);
        self.title_at = Instant::now();
        self.title_frames = 0;
        let s = self.session.as_ref().expect("session");
        // The latest frame whose GPU times came back (frames in flight report late).
        let passes = self.report.frame_times[..self.timed.min(self.report.frame_times.len())]
            .iter()
            .rev()
            .find(|f| !f.gpu_passes.is_empty())
            .map(|f| {
                f.gpu_passes
                    .iter()
                    .map(|t| format!("{} {:.2}", t.name, t.ms))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .unwrap_or_default();
        let frame_ms = self.report.frame_times.last().map_or(0.0, |f| f.ms);
        let converging = match s.renderer.as_ref().map(Renderer::exchange_progress) {
            Some((done, n)) if done < n => format!(" | light converging: bounce {done}/{n}"),
            _ => String::new(),
        };
        let title = format!(
            "sylva — {fps:.1} fps, frame {frame_ms:.1} ms | GPU ms: {} | {} leaves | {}{converging}",
            if passes.is_empty() { "n/a" } else { &passes },
            self.report.leaves,
            self.controller.describe()
        );
        s.window.set_title(&title);
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.session.is_some() || self.error.is_some() {
            return;
        }
        el.set_control_flow(ControlFlow::Poll);
        if let Err(e) = self.start(el) {
            self.fail(el, e);
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(s) = self.session.as_mut() else {
            return;
        };
        match event {
            WindowEvent::CloseRequested => el.exit(),
            WindowEvent::Resized(size) if size != s.size => {
                s.size = size;
                s.resized_at = Instant::now();
                s.needs_swapchain = true;
            }
            WindowEvent::KeyboardInput { event, .. } => {
                if let PhysicalKey::Code(code) = event.physical_key {
                    if let Some(key) = key_of(code) {
                        let pressed = event.state == ElementState::Pressed;
                        if key == Key::FrameForest && pressed {
                            if let Some((lo, hi)) =
                                s.forest.tree_bounds().or_else(|| s.forest.bounds())
                            {
                                self.controller.frame(lo, hi, s.scene.camera.vfov_deg);
                            }
                        } else if !(pressed && event.repeat) {
                            self.controller.input(Input::Key { key, pressed });
                        }
                    }
                }
            }
            WindowEvent::MouseInput { state, .. } => self.controller.input(Input::MouseButton {
                pressed: state == ElementState::Pressed,
            }),
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y as f64,
                    MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
                };
                self.controller.input(Input::Scroll(lines));
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.frame(el) {
                    self.fail(el, e);
                }
            }
            _ => {}
        }
    }

    fn device_event(&mut self, _el: &ActiveEventLoop, _id: DeviceId, event: DeviceEvent) {
        if let DeviceEvent::MouseMotion { delta } = event {
            self.controller.input(Input::MouseMotion {
                dx: delta.0,
                dy: delta.1,
            });
        }
    }

    fn exiting(&mut self, _el: &ActiveEventLoop) {
        // Release everything Vulkan (renderer, swapchain, surface, device) while the window
        // and its display connection still exist.
        if let Some(mut s) = self.session.take() {
            // The frames still in flight complete; their pass times join the report.
            if let Ok(late) = s.presenter.finish() {
                for t in late {
                    self.timings_came_back(t);
                }
            }
            drop(s);
        }
    }

    fn about_to_wait(&mut self, _el: &ActiveEventLoop) {
        if let Some(s) = &self.session {
            s.window.request_redraw();
        }
    }
}

/// Opens the window and runs until it is closed (or `frames` are done). Everything Vulkan is
/// released before this returns; `messages` holds what the validation layer and the allocator's
/// leak check said.
pub fn run(opts: ViewOptions) -> Result<ViewReport> {
    let started = Instant::now();
    let event_loop = EventLoop::new().context(
        "cannot connect to a display (is DISPLAY set? for a headless machine use xvfb-run)",
    )?;
    let mut app = App {
        controller: Controller::new(&opts.scene),
        opts,
        session: None,
        report: ViewReport::default(),
        log: None,
        error: None,
        last_tick: Instant::now(),
        title_at: Instant::now(),
        title_frames: 0,
        stress: None,
        shots: 0,
        started,
        warned: Default::default(),
        shot_pending: None,
        last_present: None,
        timed: 0,
    };
    let ran = event_loop.run_app(&mut app);
    drop(app.session.take());
    let mut report = std::mem::take(&mut app.report);
    report.total_ms = app.started.elapsed().as_secs_f64() * 1e3;
    if let Some(log) = &app.log {
        report.messages = log.lock().unwrap_or_else(|p| p.into_inner()).clone();
    }
    if let Some(e) = app.error.take() {
        for m in &report.messages {
            eprintln!("vulkan: {m}");
        }
        return Err(e);
    }
    ran.context("the window's event loop failed")?;
    Ok(report)
}
