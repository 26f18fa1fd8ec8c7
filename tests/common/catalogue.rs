//! The closed-form scenes, one catalogue for both suites: the rasteriser and the exchange on the
//! GPU (`tests/closed_forms.rs`) and the path tracer on the CPU (`tests/reference.rs`) render the
//! same scene texts and compare them against the same closed forms — one leaf under a sun,
//! open ground under a uniform sky — so a change to a scene or to its closed form reaches both.

use glam::Vec3;
use std::f32::consts::PI;

/// The sun's irradiance (W/m² per channel): unequal channels, so a swapped channel shows.
pub const E_SUN: Vec3 = Vec3::new(3.0, 2.0, 1.0);
/// The leaf's reflectance and transmittance.
pub const RHO_R: Vec3 = Vec3::new(0.3, 0.4, 0.2);
pub const RHO_T: Vec3 = Vec3::new(0.2, 0.1, 0.05);
/// The uniform sky's radiance and the ground's albedo.
pub const L_SKY: Vec3 = Vec3::new(0.5, 0.8, 1.2);
pub const ALBEDO: Vec3 = Vec3::new(0.25, 0.5, 0.75);

/// A `[camera]` table: perspective, 45° vertical field of view.
pub fn camera(eye: [f64; 3], target: [f64; 3], up: [f64; 3], w: u32, h: u32) -> String {
    format!(
        "[camera]\neye = {eye:?}\ntarget = {target:?}\nup = {up:?}\nvfov_deg = 45.0\n\
         width = {w}\nheight = {h}\n"
    )
}

/// A `[camera]` table looking straight down from 30 m, orthographic: `w` × `w` pixels of `px` m
/// centred on the ground point (0, 0, `z_centre`), image up = −Z (pixel centre ↔ ground point).
pub fn top_down_camera(w: u32, px: f64, z_centre: f64) -> String {
    camera(
        [0.0, 30.0, z_centre],
        [0.0, 0.0, z_centre],
        [0.0, 0.0, -1.0],
        w,
        w,
    ) + &format!(
        "projection = \"orthographic\"\nview_size = {}\n",
        w as f64 * px
    )
}

/// A `[sun]` table: at `elevation` degrees, azimuth 0, irradiance `e`.
pub fn sun(elevation: f64, e: Vec3) -> String {
    format!(
        "[sun]\nelevation_deg = {elevation}\nazimuth_deg = 0.0\nirradiance = [{}, {}, {}]\n",
        e.x, e.y, e.z
    )
}

/// A uniform `[sky]` of radiance `l`.
pub fn uniform_sky(l: Vec3) -> String {
    format!(
        "[sky]\nmodel = \"uniform\"\nradiance = [{}, {}, {}]\n",
        l.x, l.y, l.z
    )
}

/// A square `[ground]` of side `size` and albedo `ALBEDO`.
pub fn ground(size: f64) -> String {
    format!(
        "[ground]\nsize = {size:.1}\nalbedo = [{}, {}, {}]\n",
        ALBEDO.x, ALBEDO.y, ALBEDO.z
    )
}

/// An OBJ species `name` of leaf material "Leaves" (`ρ_r`, `ρ_t` as given) and its one tree at
/// the origin.
pub fn species(name: &str, obj: &str, rho_r: Vec3, rho_t: Vec3) -> String {
    format!(
        "[[species]]\nname = \"{name}\"\nobj = \"{obj}\"\nleaf_material = \"Leaves\"\nscale = 1.0\n\
         leaf_reflectance = [{}, {}, {}]\nleaf_transmittance = [{}, {}, {}]\n\
         bark_albedo = [0.3, 0.3, 0.3]\n\n[[tree]]\nspecies = \"{name}\"\nposition = [0.0, 0.0, 0.0]\n",
        rho_r.x, rho_r.y, rho_r.z, rho_t.x, rho_t.y, rho_t.z
    )
}

/// One leaf under a sun: the 1 m × 1 m horizontal leaf of `tests/data/one_leaf.obj` (at y = 3,
/// centred on the Y axis, front face up; load the scene from `common::data_dir()`) as the only
/// tree, no sky, no ground, seen straight at its centre from 2.5 m away, down from above
/// ([`ABOVE`]) or up from below ([`BELOW`]), at `pixels` × `pixels`.
#[derive(Debug, Clone, Copy)]
pub struct OneLeaf {
    pub camera_y: f64,
    pub elevation_deg: f64,
    pub e_sun: Vec3,
    pub pixels: u32,
}

/// Eye heights of [`OneLeaf`]'s two views.
pub const ABOVE: f64 = 5.5;
pub const BELOW: f64 = 0.5;

impl OneLeaf {
    /// Seen from `camera_y` under a sun of `E_SUN` at `elevation_deg`, at 64 × 64 pixels.
    pub fn new(camera_y: f64, elevation_deg: f64) -> OneLeaf {
        OneLeaf {
            camera_y,
            elevation_deg,
            e_sun: E_SUN,
            pixels: 64,
        }
    }

    pub fn text(&self) -> String {
        let (p, y) = (self.pixels, self.camera_y);
        camera([0.0, y, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, -1.0], p, p)
            + &sun(self.elevation_deg, self.e_sun)
            + &species("one-leaf", "one_leaf.obj", RHO_R, RHO_T)
    }

    /// The leaf's radiance: `ρ/π · E_sun · |n·ω_s|` (eq. 4-9), `ρ` its reflectance seen from
    /// the sun's side (above), its transmittance from below; `|n·ω_s|` = sin(elevation).
    pub fn radiance(&self) -> Vec3 {
        let rho = if self.camera_y > 3.0 { RHO_R } else { RHO_T };
        rho / PI * self.e_sun * (self.elevation_deg as f32).to_radians().sin()
    }
}

/// Open ground under a uniform sky, no sun, no trees: every point sees the whole sky, so its
/// radiance is `a · L` ([`open_ground_radiance`]) and, a plane not lighting itself, nothing else.
/// Seen straight down from 10 m at 64 × 48 (every pixel ground: the view spans about 8 m of
/// the 60 m square).
pub fn open_ground() -> String {
    camera([0.0, 10.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0], 64, 48)
        + &uniform_sky(L_SKY)
        + &ground(60.0)
}

/// [`open_ground`] seen toward the horizon from 2 m above a 1 m square, 30° down: the view spans
/// 7.5°–52.5° below the horizon, ground 1.5 m to 15 m away, every pixel beyond the square — black
/// for a square ground, `a · L` with `extent = "infinite"` ([`infinite`]).
pub fn ground_beyond_its_square() -> String {
    camera(
        [0.0, 2.0, 0.0],
        [0.0, 1.5, -0.866_025],
        [0.0, 1.0, 0.0],
        64,
        48,
    ) + &uniform_sky(L_SKY)
        + &ground(1.0)
}

/// `text` (a [`ground_beyond_its_square`]) with its ground made infinite.
pub fn infinite(text: &str) -> String {
    text.replace("size = 1.0", "size = 1.0\nextent = \"infinite\"")
}

/// The closed form of [`open_ground`]: `a · L`.
pub fn open_ground_radiance() -> Vec3 {
    ALBEDO * L_SKY
}
