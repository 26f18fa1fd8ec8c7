//! The window's state machine, without a window: camera (mouse-look, fly), sun (azimuth,
//! elevation, time of day), kernel (σ, cutoff, kernel, bounces, mode) and the shown component,
//! driven by plain [`Input`] events and [`Controller::update`] ticks. It says what changed
//! ([`Changes`]), and [`Controller::apply`] writes its state into a [`Scene`].

use crate::renderer::Component;
use crate::scene::{Bounces, IndirectMode, Kernel, Scene, Sigma};
use glam::DVec3;

/// A key the controller understands (the window maps physical keys onto these).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    Forward,
    Back,
    Left,
    Right,
    Down,
    Up,
    /// Frame the forest (`F`).
    FrameForest,
    SunWest,
    SunEast,
    SunHigher,
    SunLower,
    /// Toggle the time-of-day animation (`T`).
    TimeOfDay,
    SigmaUp,
    SigmaDown,
    CutoffUp,
    CutoffDown,
    /// gaussian → laplacian → none → gaussian.
    NextKernel,
    /// auto → 1 → 2 → 3 → 4 → auto bounces (per-leaf; the per-fragment baseline does one).
    NextBounces,
    /// per-leaf ↔ per-fragment (which sets one bounce).
    ToggleMode,
    Show(Component),
    Screenshot,
    Quit,
}

/// What the window feeds the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    Key {
        key: Key,
        pressed: bool,
    },
    /// Raw mouse motion (pixels); turns the camera while a button is held.
    MouseMotion {
        dx: f64,
        dy: f64,
    },
    /// A mouse button went down (`true`) or up.
    MouseButton {
        pressed: bool,
    },
    /// Scroll lines (positive: away from the user): fly speed × 1.25 per line.
    Scroll(f64),
}

/// What changed since the last [`Controller::take_changes`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Changes {
    /// The camera moved: `Renderer::set_view`.
    pub view: bool,
    /// The sun moved: `Renderer::set_light` (re-runs the per-leaf passes).
    pub light: bool,
    /// The kernel changed (σ, kernel, cut-off, bounces, mode): `Renderer::set_kernel` (re-runs
    /// the exchange's set-up and the light).
    pub kernel: bool,
    pub screenshot: bool,
    pub quit: bool,
}

/// Factor of one σ step.
pub const SIGMA_STEP: f64 = 1.25;
/// Degrees of camera turn per pixel of mouse motion.
pub const LOOK_DEG_PER_PIXEL: f64 = 0.15;
/// Sun azimuth / elevation speed while a sun key is held (degrees per second).
pub const SUN_AZ_DEG_PER_S: f64 = 45.0;
pub const SUN_EL_DEG_PER_S: f64 = 20.0;
/// Time-of-day animation: hours of the day per second, and the noon elevation.
pub const HOURS_PER_S: f64 = 1.0;
pub const NOON_ELEVATION_DEG: f64 = 60.0;

#[derive(Debug, Clone)]
pub struct Controller {
    pub eye: DVec3,
    /// Heading from north toward east (degrees), like the sun's azimuth.
    pub yaw_deg: f64,
    /// Above the horizon (degrees), within ±89.
    pub pitch_deg: f64,
    /// Fly speed (m/s).
    pub speed: f64,
    /// Distance to the scene's target, kept so an unmoved camera writes back the same target.
    target_distance: f64,
    /// The camera was moved at least once (until then the scene camera is left as it is).
    camera_moved: bool,
    pub sun_azimuth_deg: f64,
    pub sun_elevation_deg: f64,
    pub has_sun: bool,
    /// Time-of-day animation running, and the hour it shows.
    pub time_of_day: bool,
    pub hour: f64,
    pub kernel: Kernel,
    pub sigma: Sigma,
    pub cutoff: f64,
    pub bounces: Bounces,
    pub mode: IndirectMode,
    pub component: Component,
    held: [bool; 10],
    looking: bool,
    changes: Changes,
}

fn held_index(k: Key) -> Option<usize> {
    Some(match k {
        Key::Forward => 0,
        Key::Back => 1,
        Key::Left => 2,
        Key::Right => 3,
        Key::Down => 4,
        Key::Up => 5,
        Key::SunWest => 6,
        Key::SunEast => 7,
        Key::SunHigher => 8,
        Key::SunLower => 9,
        _ => return None,
    })
}

/// Unit view direction for a heading and pitch (docs/lighting.md "Conventions" axes: −Z north, +X east, Y up).
pub fn direction(yaw_deg: f64, pitch_deg: f64) -> DVec3 {
    let (y, p) = (yaw_deg.to_radians(), pitch_deg.to_radians());
    DVec3::new(p.cos() * y.sin(), p.sin(), -p.cos() * y.cos())
}

impl Controller {
    /// Starts at the scene's camera, sun and kernel.
    pub fn new(scene: &Scene) -> Controller {
        let cam = &scene.camera;
        let d = cam.target - cam.eye;
        let dist = d.length().max(1e-6);
        let f = d / dist;
        let (az, el) = scene
            .sun
            .as_ref()
            .map_or((180.0, 45.0), |s| (s.azimuth_deg, s.elevation_deg));
        Controller {
            eye: cam.eye,
            yaw_deg: f.x.atan2(-f.z).to_degrees(),
            pitch_deg: f.y.clamp(-1.0, 1.0).asin().to_degrees().clamp(-89.0, 89.0),
            speed: 5.0,
            target_distance: dist,
            camera_moved: false,
            sun_azimuth_deg: az,
            sun_elevation_deg: el,
            has_sun: scene.sun.is_some(),
            time_of_day: false,
            hour: hour_of(az),
            kernel: scene.indirect.kernel,
            sigma: scene.indirect.sigma,
            cutoff: scene.indirect.cutoff,
            bounces: scene.indirect.bounces,
            mode: scene.indirect.mode,
            component: Component::Total,
            held: [false; 10],
            looking: false,
            changes: Changes::default(),
        }
    }

    pub fn forward(&self) -> DVec3 {
        direction(self.yaw_deg, self.pitch_deg)
    }

    /// Handles one event; continuous keys act in [`Controller::update`].
    pub fn input(&mut self, ev: Input) {
        match ev {
            Input::Key { key, pressed } => {
                if let Some(i) = held_index(key) {
                    self.held[i] = pressed;
                    return;
                }
                if !pressed {
                    return;
                }
                match key {
                    Key::TimeOfDay if self.has_sun => {
                        self.time_of_day = !self.time_of_day;
                        if self.time_of_day {
                            self.hour = hour_of(self.sun_azimuth_deg);
                        }
                    }
                    Key::SigmaUp | Key::SigmaDown => {
                        let s = match self.sigma {
                            Sigma::Fixed(s) if s > 0.0 => s,
                            // From `auto` or 0, start at 1 m.
                            _ => 1.0,
                        };
                        let s = if key == Key::SigmaUp {
                            s * SIGMA_STEP
                        } else {
                            s / SIGMA_STEP
                        };
                        self.sigma = Sigma::Fixed(s.clamp(1e-3, 1e3));
                        self.changes.kernel = true;
                    }
                    Key::CutoffUp => {
                        self.cutoff = (self.cutoff + 0.5).min(10.0);
                        self.changes.kernel = true;
                    }
                    Key::CutoffDown => {
                        self.cutoff = (self.cutoff - 0.5).max(0.5);
                        self.changes.kernel = true;
                    }
                    Key::NextKernel => {
                        self.kernel = match self.kernel {
                            Kernel::Gaussian => Kernel::Laplacian,
                            Kernel::Laplacian => Kernel::None,
                            Kernel::None => Kernel::Gaussian,
                        };
                        self.changes.kernel = true;
                    }
                    // The per-fragment baseline (the thesis's scheme) does one bounce.
                    Key::NextBounces if self.mode == IndirectMode::PerFragment => {}
                    Key::NextBounces => {
                        // auto → 1 → 2 → 3 → 4 → auto
                        self.bounces = match self.bounces {
                            Bounces::Auto => Bounces::Fixed(1),
                            Bounces::Fixed(n) if n >= 4 => Bounces::Auto,
                            Bounces::Fixed(n) => Bounces::Fixed(n + 1),
                        };
                        self.changes.kernel = true;
                    }
                    Key::ToggleMode => {
                        self.mode = match self.mode {
                            IndirectMode::PerLeaf => IndirectMode::PerFragment,
                            IndirectMode::PerFragment => IndirectMode::PerLeaf,
                        };
                        if self.mode == IndirectMode::PerFragment {
                            self.bounces = Bounces::Fixed(1);
                        }
                        self.changes.kernel = true;
                    }
                    Key::Show(c) => self.component = c,
                    Key::Screenshot => self.changes.screenshot = true,
                    Key::Quit => self.changes.quit = true,
                    _ => {}
                }
            }
            Input::MouseButton { pressed } => self.looking = pressed,
            Input::MouseMotion { dx, dy } => {
                if self.looking && (dx != 0.0 || dy != 0.0) {
                    self.yaw_deg = (self.yaw_deg + dx * LOOK_DEG_PER_PIXEL).rem_euclid(360.0);
                    self.pitch_deg = (self.pitch_deg - dy * LOOK_DEG_PER_PIXEL).clamp(-89.0, 89.0);
                    self.moved();
                }
            }
            Input::Scroll(lines) => {
                self.speed = (self.speed * SIGMA_STEP.powf(lines)).clamp(0.05, 1000.0);
            }
        }
    }

    fn moved(&mut self) {
        self.camera_moved = true;
        self.changes.view = true;
    }

    /// Advances held keys and the time-of-day animation by `dt` seconds.
    pub fn update(&mut self, dt: f64) {
        let dt = dt.clamp(0.0, 0.25);
        let axis = |a: bool, b: bool| a as i32 as f64 - b as i32 as f64;
        let h = self.held;
        let f = self.forward();
        let right = f.cross(DVec3::Y).normalize_or_zero();
        let v = f * axis(h[0], h[1]) + right * axis(h[3], h[2]) + DVec3::Y * axis(h[5], h[4]);
        if v != DVec3::ZERO && dt > 0.0 {
            self.eye += v.normalize() * self.speed * dt;
            self.moved();
        }
        if !self.has_sun {
            return;
        }
        if self.time_of_day && dt > 0.0 {
            self.hour = (self.hour + HOURS_PER_S * dt).rem_euclid(24.0);
            let (az, el) = sun_at(self.hour);
            self.sun_azimuth_deg = az;
            self.sun_elevation_deg = el;
            self.changes.light = true;
        }
        let daz = axis(h[7], h[6]) * SUN_AZ_DEG_PER_S * dt;
        let del = axis(h[8], h[9]) * SUN_EL_DEG_PER_S * dt;
        if daz != 0.0 || del != 0.0 {
            self.sun_azimuth_deg = (self.sun_azimuth_deg + daz).rem_euclid(360.0);
            self.sun_elevation_deg = (self.sun_elevation_deg + del).clamp(-10.0, 90.0);
            self.changes.light = true;
        }
    }

    /// Places the camera to see the whole box `(lo, hi)` along its current heading, from 15°
    /// above, with vertical field of view `vfov_deg`.
    pub fn frame(&mut self, lo: DVec3, hi: DVec3, vfov_deg: f64) {
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(0.1);
        let half = (vfov_deg.to_radians() * 0.5).clamp(0.05, 1.5);
        let dist = radius / half.sin() * 1.05;
        self.pitch_deg = -15.0;
        self.eye = centre - self.forward() * dist;
        self.target_distance = dist;
        self.speed = (radius * 0.25).max(0.5);
        self.moved();
    }

    /// Turns the camera by `radians` about the vertical through `centre`, looking at `centre`
    /// (the scripted orbit of `sylva view --orbit`, the turn `sylva bench --motion camera` makes).
    pub fn orbit(&mut self, centre: DVec3, radians: f64) {
        self.eye = centre + glam::DQuat::from_rotation_y(radians) * (self.eye - centre);
        let d = centre - self.eye;
        let dist = d.length().max(1e-6);
        let f = d / dist;
        self.yaw_deg = f.x.atan2(-f.z).to_degrees();
        self.pitch_deg = f.y.clamp(-1.0, 1.0).asin().to_degrees().clamp(-89.0, 89.0);
        self.target_distance = dist;
        self.moved();
    }

    /// Changes since the last call (and clears them).
    pub fn take_changes(&mut self) -> Changes {
        std::mem::take(&mut self.changes)
    }

    /// Writes the camera (once moved), the sun and the kernel into `scene`.
    pub fn apply(&self, scene: &mut Scene) {
        if self.camera_moved {
            scene.camera.eye = self.eye;
            scene.camera.target = self.eye + self.forward() * self.target_distance;
            scene.camera.up = DVec3::Y;
        }
        if let Some(sun) = scene.sun.as_mut() {
            sun.azimuth_deg = self.sun_azimuth_deg;
            sun.elevation_deg = self.sun_elevation_deg;
        }
        let ind = &mut scene.indirect;
        ind.kernel = self.kernel;
        ind.sigma = self.sigma;
        ind.cutoff = self.cutoff;
        ind.bounces = self.bounces;
        ind.mode = self.mode;
    }

    /// One line for the window title: σ, kernel, component, sun.
    pub fn describe(&self) -> String {
        let sigma = match (self.kernel, self.sigma) {
            (Kernel::None, _) => "no kernel".to_string(),
            (_, Sigma::Auto) => "σ auto".to_string(),
            (_, Sigma::MeanFreePath) => "σ mean free path".to_string(),
            (_, Sigma::Fixed(s)) => format!("σ {s:.3} m"),
        };
        let kernel = self.kernel.name();
        let mode = self.mode.name();
        let comp = self.component.name();
        let sun = if self.has_sun {
            format!(
                " | sun az {:.0}° el {:.0}°{}",
                self.sun_azimuth_deg,
                self.sun_elevation_deg,
                if self.time_of_day { " (T)" } else { "" }
            )
        } else {
            String::new()
        };
        format!(
            "{sigma} c {:.1} {kernel} ×{} {mode} | {comp}{sun}",
            self.cutoff, self.bounces
        )
    }
}

/// The hour whose sun stands at azimuth `az` on the time-of-day path (east 6 h, south 12 h,
/// west 18 h).
fn hour_of(az: f64) -> f64 {
    (6.0 + (az - 90.0).rem_euclid(360.0) / 180.0 * 12.0).rem_euclid(24.0)
}

/// Sun on the time-of-day path: azimuth sweeps 15°/h through the south at noon, elevation
/// `NOON_ELEVATION_DEG · sin(π (h − 6) / 12)` (below the horizon at night).
pub fn sun_at(hour: f64) -> (f64, f64) {
    let az = (90.0 + (hour - 6.0) * 15.0).rem_euclid(360.0);
    let el = NOON_ELEVATION_DEG * (std::f64::consts::PI * (hour - 6.0) / 12.0).sin();
    (az, el.max(-10.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        Scene::default_forest(&[]).expect("default scene")
    }

    /// Holds `key` down (`pressed`) or lets it go.
    fn hold(c: &mut Controller, key: Key, pressed: bool) {
        c.input(Input::Key { key, pressed });
    }

    fn press(c: &mut Controller, key: Key) {
        hold(c, key, true);
        hold(c, key, false);
    }

    #[test]
    fn starts_at_the_scene_camera_and_leaves_it_untouched() {
        let s = scene();
        let c = Controller::new(&s);
        let f = (s.camera.target - s.camera.eye).normalize();
        assert!((c.forward() - f).length() < 1e-9);
        let mut s2 = s.clone();
        c.apply(&mut s2);
        assert_eq!(s2, s, "an unmoved controller must not change the scene");
    }

    #[test]
    fn wasd_flies_along_the_view_and_qe_vertically() {
        let s = scene();
        let mut c = Controller::new(&s);
        c.speed = 4.0; // update() clamps a tick to 0.25 s
        let e0 = c.eye;
        hold(&mut c, Key::Forward, true);
        c.update(0.25);
        assert!((c.eye - (e0 + c.forward())).length() < 1e-9);
        assert!(c.take_changes().view);
        hold(&mut c, Key::Forward, false);
        c.update(0.25);
        assert!(!c.take_changes().view, "released keys do not move");
        let e1 = c.eye;
        hold(&mut c, Key::Up, true);
        c.update(0.25);
        assert!((c.eye - (e1 + DVec3::Y)).length() < 1e-9);
        hold(&mut c, Key::Up, false);
        // D moves right (east when looking north).
        c.yaw_deg = 0.0;
        c.pitch_deg = 0.0;
        let e2 = c.eye;
        hold(&mut c, Key::Right, true);
        c.update(0.25);
        assert!((c.eye - (e2 + DVec3::X)).length() < 1e-9);
        let mut s2 = s.clone();
        c.apply(&mut s2);
        assert_eq!(s2.camera.eye, c.eye);
        assert!(((s2.camera.target - s2.camera.eye).normalize() - c.forward()).length() < 1e-9);
    }

    #[test]
    fn mouse_looks_only_while_a_button_is_held() {
        let mut c = Controller::new(&scene());
        let (y0, p0) = (c.yaw_deg, c.pitch_deg);
        c.input(Input::MouseMotion { dx: 100.0, dy: 0.0 });
        assert_eq!((c.yaw_deg, c.pitch_deg), (y0, p0));
        c.input(Input::MouseButton { pressed: true });
        c.input(Input::MouseMotion {
            dx: 100.0,
            dy: -100.0,
        });
        assert!(((c.yaw_deg - y0).rem_euclid(360.0) - 15.0).abs() < 1e-9);
        assert!((c.pitch_deg - (p0 + 15.0)).abs() < 1e-9);
        c.input(Input::MouseMotion { dx: 0.0, dy: -1e6 });
        assert_eq!(c.pitch_deg, 89.0, "pitch is clamped");
        assert!(c.take_changes().view);
    }

    #[test]
    fn scroll_scales_the_speed() {
        let mut c = Controller::new(&scene());
        let v = c.speed;
        c.input(Input::Scroll(2.0));
        assert!((c.speed - v * 1.5625).abs() < 1e-12);
        c.input(Input::Scroll(-2.0));
        assert!((c.speed - v).abs() < 1e-12);
    }

    #[test]
    fn sun_keys_move_the_light_not_the_view() {
        let s = scene();
        let mut c = Controller::new(&s);
        hold(&mut c, Key::SunEast, true);
        hold(&mut c, Key::SunHigher, true);
        c.update(0.1);
        let ch = c.take_changes();
        assert!(ch.light && !ch.view && !ch.kernel);
        assert!((c.sun_azimuth_deg - 139.5).abs() < 1e-9);
        assert!((c.sun_elevation_deg - 42.0).abs() < 1e-9);
        let mut s2 = s.clone();
        c.apply(&mut s2);
        let sun = s2.sun.as_ref().expect("sun");
        assert!((sun.azimuth_deg - 139.5).abs() < 1e-9);
        assert_eq!(s2.camera, s.camera);
        // Nothing held: no light change.
        hold(&mut c, Key::SunEast, false);
        hold(&mut c, Key::SunHigher, false);
        c.update(0.1);
        assert!(!c.take_changes().light);
    }

    #[test]
    fn time_of_day_animates_the_sun_along_its_path() {
        let mut c = Controller::new(&scene());
        press(&mut c, Key::TimeOfDay);
        assert!(c.time_of_day);
        // az 135 is 9 h on the path.
        assert!((c.hour - 9.0).abs() < 1e-9);
        c.update(0.25);
        c.update(0.25);
        c.update(0.25);
        assert!((c.hour - 9.75).abs() < 1e-9);
        assert!(c.take_changes().light);
        let (az, el) = sun_at(12.0);
        assert!((az - 180.0).abs() < 1e-9 && (el - NOON_ELEVATION_DEG).abs() < 1e-9);
        assert!(sun_at(0.0).1 < 0.0, "night: below the horizon");
        press(&mut c, Key::TimeOfDay);
        c.update(0.1);
        assert!(!c.take_changes().light);
    }

    #[test]
    fn kernel_keys_ask_for_a_new_renderer() {
        let s = scene();
        let mut c = Controller::new(&s);
        assert_eq!(c.sigma, Sigma::Auto, "the default forest's σ");
        // From "auto" the keys start at 1 m.
        press(&mut c, Key::SigmaUp);
        assert_eq!(c.sigma, Sigma::Fixed(1.25));
        press(&mut c, Key::SigmaDown);
        press(&mut c, Key::SigmaDown);
        assert_eq!(c.sigma, Sigma::Fixed(0.8));
        assert!(c.take_changes().kernel);
        press(&mut c, Key::CutoffUp);
        assert_eq!(c.cutoff, 3.5);
        assert_eq!(c.kernel, Kernel::Laplacian, "the default forest's kernel");
        press(&mut c, Key::NextKernel);
        press(&mut c, Key::NextKernel);
        assert_eq!(c.kernel, Kernel::Gaussian, "laplacian → none → gaussian");
        assert_eq!(c.bounces, Bounces::Fixed(2), "the default forest's bounces");
        press(&mut c, Key::NextBounces);
        assert_eq!(c.bounces, Bounces::Fixed(3));
        press(&mut c, Key::ToggleMode);
        assert_eq!(c.mode, IndirectMode::PerFragment);
        assert_eq!(
            c.bounces,
            Bounces::Fixed(1),
            "the per-fragment baseline does one bounce"
        );
        press(&mut c, Key::NextBounces);
        assert_eq!(c.bounces, Bounces::Fixed(1), "… and stays at one");
        let ch = c.take_changes();
        assert!(ch.kernel && !ch.light && !ch.view);
        let mut s2 = s.clone();
        c.apply(&mut s2);
        assert_eq!(s2.indirect.sigma, Sigma::Fixed(0.8));
        assert_eq!(s2.indirect.cutoff, 3.5);
        assert_eq!(s2.indirect.kernel, Kernel::Gaussian);
        assert_eq!(s2.indirect.bounces, Bounces::Fixed(1));
        assert_eq!(s2.indirect.mode, IndirectMode::PerFragment);
        press(&mut c, Key::ToggleMode);
        let fixed = Bounces::Fixed;
        for want in [fixed(2), fixed(3), fixed(4), Bounces::Auto, fixed(1)] {
            press(&mut c, Key::NextBounces);
            assert_eq!(c.bounces, want, "bounces wrap 1..=4 through auto");
        }
    }

    #[test]
    fn components_screenshot_and_quit() {
        let mut c = Controller::new(&scene());
        press(&mut c, Key::Show(Component::Indirect));
        assert_eq!(c.component, Component::Indirect);
        assert_eq!(c.take_changes(), Changes::default());
        press(&mut c, Key::Screenshot);
        press(&mut c, Key::Quit);
        let ch = c.take_changes();
        assert!(ch.screenshot && ch.quit);
        assert!(c.describe().contains("indirect"));
    }

    #[test]
    fn framing_sees_the_whole_box() {
        let mut c = Controller::new(&scene());
        let (lo, hi) = (DVec3::new(-10.0, 0.0, -8.0), DVec3::new(10.0, 9.0, 8.0));
        c.frame(lo, hi, 45.0);
        let centre = (lo + hi) * 0.5;
        let to_centre = centre - c.eye;
        assert!((to_centre.normalize() - c.forward()).length() < 1e-9);
        let radius = (hi - lo).length() * 0.5;
        // The bounding sphere fits in the vertical field of view.
        assert!(radius / to_centre.length() <= (22.5f64).to_radians().sin() + 1e-9);
        assert!(c.take_changes().view);
    }
}
