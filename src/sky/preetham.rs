//! The Preetham et al. 1999 analytic daylight sky, pinned to sylva's relative units.

use super::*;

/// Luminance the Preetham sky has at the zenith, for `scale = 1`, in sylva's relative units.
///
/// Preetham's absolute zenith luminance (kcd/m², [`Preetham::zenith_luminance_kcd`]) is not used
/// for the level: sylva's sun irradiance is a free scene parameter (default `[3.0, 2.9, 2.7]`,
/// luminance ≈ 2.9), not tied to the sun's elevation, so the sky is pinned to it by a fixed zenith
/// luminance instead. 0.1 puts the sky's share of the light where a clear sky has it: with the
/// default sun (irradiance ≈ 3, elevation 40°) and turbidity 3, the sky irradiance on a horizontal
/// plane is 0.422 (luminance) against the sun's 2.907·sin 40° = 1.869, a diffuse-to-direct ratio of
/// 0.226 (test `diffuse_to_direct_ratio_default_sky`), the order of a clear day's. `sky.scale`
/// multiplies it.
pub const PREETHAM_ZENITH_LUMINANCE: f64 = 0.1;

/// The lowest sun elevation the Preetham model is evaluated with (degrees). A sun below the
/// horizon (twilight, night) keeps its azimuth but is lifted to this elevation: the fit is only
/// valid for the sun above the horizon, and this keeps a finite, sunset-coloured sky instead of
/// extrapolating the polynomials (its level stays pinned by [`PREETHAM_ZENITH_LUMINANCE`]·scale:
/// dim a night sky with `sky.scale`). With no `[sun]` at all the model's sun is at the zenith
/// (`SkyModel::Preetham`'s documented default).
pub const PREETHAM_MIN_SUN_ELEVATION_DEG: f64 = 0.5;

/// Perez et al. distribution coefficients `[A, B, C, D, E]`, each `a·T + b` (Preetham et al. 1999,
/// appendix A.2): luminance Y.
pub(super) const PEREZ_Y: [(f64, f64); 5] = [
    (0.1787, -1.4630),
    (-0.3554, 0.4275),
    (-0.0227, 5.3251),
    (0.1206, -2.5771),
    (-0.0670, 0.3703),
];
/// Chromaticity x.
pub(super) const PEREZ_X: [(f64, f64); 5] = [
    (-0.0193, -0.2592),
    (-0.0665, 0.0008),
    (-0.0004, 0.2125),
    (-0.0641, -0.8989),
    (-0.0033, 0.0452),
];
/// Chromaticity y.
pub(super) const PEREZ_YC: [(f64, f64); 5] = [
    (-0.0167, -0.2608),
    (-0.0950, 0.0092),
    (-0.0079, 0.2102),
    (-0.0441, -1.6537),
    (-0.0109, 0.0529),
];
/// Zenith chromaticity `x_z = [T² T 1] · M · [θs³ θs² θs 1]ᵀ` (appendix A.2).
pub(super) const ZENITH_X: [[f64; 4]; 3] = [
    [0.00166, -0.00375, 0.00209, 0.0],
    [-0.02903, 0.06377, -0.03202, 0.00394],
    [0.11693, -0.21196, 0.06052, 0.25886],
];
pub(super) const ZENITH_Y: [[f64; 4]; 3] = [
    [0.00275, -0.00610, 0.00317, 0.0],
    [-0.04214, 0.08970, -0.04153, 0.00516],
    [0.15346, -0.26756, 0.06670, 0.26688],
];

/// Preetham, Shirley & Smits 1999, "A practical analytic model for daylight": the Perez
/// distribution `F(θ, γ) = (1 + A e^{B/cos θ})(1 + C e^{Dγ} + E cos²γ)` for Y, x and y with the
/// paper's turbidity-dependent coefficients, `Y(θ, γ) = Y_z F(θ, γ)/F(0, θs)` (same for x, y),
/// Yxy → XYZ → linear sRGB (Rec. 709 primaries, D65). `θ` is the view direction's angle from the
/// zenith, `γ` its angle to the sun, `θs` the sun's zenith angle. The zenith luminance is pinned to
/// [`PREETHAM_ZENITH_LUMINANCE`]·scale; the zenith chromaticity is the paper's.
#[derive(Debug, Clone, PartialEq)]
pub struct Preetham {
    turbidity: f64,
    /// Unit direction toward the sun as the model sees it (elevation ≥ the minimum).
    sun: DVec3,
    theta_s: f64,
    perez: [[f64; 5]; 3],
    /// `Y_z/F_Y(0, θs)`, `x_z/F_x(0, θs)`, `y_z/F_y(0, θs)`.
    norm: [f64; 3],
    zenith_xy: [f64; 2],
}

impl Preetham {
    /// `turbidity` (clamped to the scene's accepted [1.7, 10]), the direction toward the sun (None:
    /// the zenith; below [`PREETHAM_MIN_SUN_ELEVATION_DEG`]: lifted to it, azimuth kept), and the
    /// sky's `scale`.
    pub fn new(turbidity: f64, sun_direction: Option<DVec3>, scale: f64) -> Preetham {
        let t = if turbidity.is_finite() {
            turbidity.clamp(1.7, 10.0)
        } else {
            3.0
        };
        let sun = model_sun_direction(sun_direction);
        let theta_s = sun.y.clamp(-1.0, 1.0).acos();
        let coeffs = |c: &[(f64, f64); 5]| c.map(|(a, b)| a * t + b);
        let perez = [coeffs(&PEREZ_Y), coeffs(&PEREZ_X), coeffs(&PEREZ_YC)];
        let zenith = |m: &[[f64; 4]; 3]| {
            let th = [theta_s.powi(3), theta_s.powi(2), theta_s, 1.0];
            let tt = [t * t, t, 1.0];
            (0..3)
                .map(|r| tt[r] * (0..4).map(|c| m[r][c] * th[c]).sum::<f64>())
                .sum::<f64>()
        };
        let zenith_xy = [zenith(&ZENITH_X), zenith(&ZENITH_Y)];
        let y_z = PREETHAM_ZENITH_LUMINANCE * scale.max(0.0);
        let zenith_vals = [y_z, zenith_xy[0], zenith_xy[1]];
        let norm = std::array::from_fn(|k| zenith_vals[k] / perez_f(&perez[k], 1.0, theta_s));
        Preetham {
            turbidity: t,
            sun,
            theta_s,
            perez,
            norm,
            zenith_xy,
        }
    }

    pub fn turbidity(&self) -> f64 {
        self.turbidity
    }

    /// Unit direction toward the sun used by the model (after the elevation clamp).
    pub fn sun_direction(&self) -> Vec3 {
        self.sun.as_vec3()
    }

    /// Zenith chromaticity (x, y) from the paper's fit.
    pub fn zenith_chromaticity(&self) -> [f64; 2] {
        self.zenith_xy
    }

    /// The paper's absolute zenith luminance in kcd/m²,
    /// `Y_z = (4.0453T − 4.9710) tan χ − 0.2155T + 2.4192`, `χ = (4/9 − T/120)(π − 2θs)`.
    /// Informational: sylva pins the zenith to [`PREETHAM_ZENITH_LUMINANCE`] instead.
    pub fn zenith_luminance_kcd(&self) -> f64 {
        let t = self.turbidity;
        let chi = (4.0 / 9.0 - t / 120.0) * (PI - 2.0 * self.theta_s);
        (4.0453 * t - 4.9710) * chi.tan() - 0.2155 * t + 2.4192
    }

    /// Linear sRGB radiance from `dir` (unit); zero for `dir.y ≤ 0`, finite and ≥ 0 everywhere
    /// (tiny negatives of the out-of-gamut colour conversion are clamped to 0).
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        let d = dir.as_dvec3();
        if d.y.is_nan() || d.y <= 0.0 {
            return Vec3::ZERO;
        }
        let d = d.normalize();
        let cos_theta = d.y.min(1.0);
        let cos_gamma = d.dot(self.sun).clamp(-1.0, 1.0);
        let f = |k: usize| self.norm[k] * perez_f_cos(&self.perez[k], cos_theta, cos_gamma);
        let (lum, x, y) = (f(0).max(0.0), f(1), f(2));
        if y.is_nan() || y <= 1e-6 || !lum.is_finite() || !x.is_finite() {
            return Vec3::ZERO;
        }
        let xyz = DVec3::new(x / y * lum, lum, (1.0 - x - y) / y * lum);
        let rgb = xyz_to_linear_srgb(xyz).max(DVec3::ZERO);
        if rgb.is_finite() {
            rgb.as_vec3()
        } else {
            Vec3::ZERO
        }
    }
}

/// The model's sun: the zenith without a sun; lifted to the minimum elevation (azimuth kept, north
/// if the azimuth is undefined) when below it.
pub(super) fn model_sun_direction(d: Option<DVec3>) -> DVec3 {
    let Some(d) = d.and_then(DVec3::try_normalize) else {
        return DVec3::Y;
    };
    let min_el = PREETHAM_MIN_SUN_ELEVATION_DEG.to_radians();
    if d.y >= min_el.sin() {
        return d;
    }
    let h = DVec3::new(d.x, 0.0, d.z)
        .try_normalize()
        .unwrap_or(DVec3::NEG_Z);
    h * min_el.cos() + DVec3::Y * min_el.sin()
}

/// Perez `F(θ, γ)` with θ, γ given as angles (θ for the zenith-angle argument only as `cos θ`).
pub(super) fn perez_f(c: &[f64; 5], cos_theta: f64, gamma: f64) -> f64 {
    let [a, b, cc, d, e] = *c;
    (1.0 + a * (b / cos_theta).exp()) * (1.0 + cc * (d * gamma).exp() + e * gamma.cos().powi(2))
}

pub(super) fn perez_f_cos(c: &[f64; 5], cos_theta: f64, cos_gamma: f64) -> f64 {
    let [a, b, cc, d, e] = *c;
    let gamma = cos_gamma.acos();
    (1.0 + a * (b / cos_theta).exp()) * (1.0 + cc * (d * gamma).exp() + e * cos_gamma * cos_gamma)
}

/// CIE XYZ → linear sRGB (Rec. 709 primaries, D65 white).
pub(super) fn xyz_to_linear_srgb(c: DVec3) -> DVec3 {
    DVec3::new(
        3.240_454_2 * c.x - 1.537_138_5 * c.y - 0.498_531_4 * c.z,
        -0.969_266_0 * c.x + 1.876_010_8 * c.y + 0.041_556_0 * c.z,
        0.055_643_4 * c.x - 0.204_025_9 * c.y + 1.057_225_2 * c.z,
    )
}
