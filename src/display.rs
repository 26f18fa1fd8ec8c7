//! What a PNG shows of linear radiance (docs/lighting.md "Display"): an exposure, a tone curve,
//! the sRGB encoding. EXR files and every metric stay linear; only 8-bit output goes through here.
//! The CPU functions are the oracle of `glsl/tonemap.comp`.

use glam::Vec3;

/// How exposed radiance becomes a display value in [0, 1] (`camera.display`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ToneCurve {
    /// `clamp(e · L, 0, 1)`: linear up to white, then flat (the default).
    #[default]
    Clamp,
    /// Narkowicz's fit of the ACES filmic curve: a toe, a linear middle and a shoulder that rolls
    /// highlights off toward white instead of cutting them.
    Filmic,
}

impl ToneCurve {
    /// The value `glsl/tonemap.comp` reads (`TonemapPush::curve`).
    pub fn code(self) -> u32 {
        match self {
            ToneCurve::Clamp => 0,
            ToneCurve::Filmic => 1,
        }
    }

    /// One exposed channel to a display value in [0, 1].
    pub fn apply(self, x: f32) -> f32 {
        match self {
            ToneCurve::Clamp => x.clamp(0.0, 1.0),
            ToneCurve::Filmic => filmic(x),
        }
    }
}

/// How the exposure is chosen (`camera.metering`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Metering {
    /// `camera.exposure` as given (the default).
    #[default]
    Manual,
    /// Incident-light metering, as a light meter held flat in the open: `camera.exposure · π / Y(E)`,
    /// with `E` the irradiance of the sun and the sky on an unshadowed horizontal plane and `Y` its
    /// luminance, so that a Lambertian surface of albedo ρ lying in the open shows as ρ (× the
    /// curve). It follows the light (a lower sun, a dimmer sky) and not the image, so it does not
    /// flicker as the camera moves.
    Incident,
}

/// Narkowicz 2015, "ACES Filmic Tone Mapping Curve": `x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14)`,
/// clamped to [0, 1]. 0 ↦ 0, 0.18 ↦ 0.27, 1 ↦ 0.80, and it reaches 1 near x = 10.
pub fn filmic(x: f32) -> f32 {
    let x = x.max(0.0);
    (x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

/// The sRGB transfer function (IEC 61966-2-1) of a value in [0, 1].
pub fn srgb_encode(c: f64) -> f64 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The sRGB transfer function decoded (IEC 61966-2-1): an 8/16-bit image's value in [0, 1] to
/// linear. The one decoder of sky images and of PNGs read for the metrics.
pub fn srgb_decode(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Rec. 709 luminance of linear RGB.
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// One pixel of linear radiance `l` to 8-bit sRGB: `round(255 · sRGB(curve(e · l)))` per channel.
pub fn encode(l: Vec3, exposure: f32, curve: ToneCurve) -> [u8; 3] {
    let e = l * exposure;
    [e.x, e.y, e.z].map(|c| (srgb_encode(curve.apply(c) as f64) * 255.0).round() as u8)
}

/// The exposure a frame is shown at: `exposure` itself with [`Metering::Manual`]; with
/// [`Metering::Incident`], `exposure · π / Y(horizontal_irradiance)`, or `exposure` when the scene
/// has no light on the open ground (nothing to meter).
pub fn metered_exposure(exposure: f64, metering: Metering, horizontal_irradiance: Vec3) -> f32 {
    let y = luminance(horizontal_irradiance) as f64;
    match metering {
        Metering::Incident if y > 0.0 && y.is_finite() => {
            (exposure * std::f64::consts::PI / y) as f32
        }
        _ => exposure as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_filmic_curve_has_its_published_values_and_shape() {
        assert_eq!(filmic(0.0), 0.0);
        assert_eq!(filmic(-1.0), 0.0);
        assert!((filmic(1.0) - 2.54 / 3.16).abs() < 1e-6);
        assert!((filmic(0.18) - 0.0867 / 0.32492).abs() < 1e-3);
        assert_eq!(filmic(1e6), 1.0);
        let mut last = 0.0;
        for i in 1..2000 {
            let y = filmic(i as f32 * 0.01);
            assert!(y >= last, "monotone at {}", i as f32 * 0.01);
            last = y;
        }
    }

    #[test]
    fn clamp_encoding_is_the_conventional_srgb_of_the_clamped_value() {
        let px = encode(Vec3::new(0.125, 0.4, 0.9), 2.0, ToneCurve::Clamp);
        let want = [0.25f64, 0.8, 1.0].map(|c| (srgb_encode(c) * 255.0).round() as u8);
        assert_eq!(px, want);
        assert_eq!(encode(Vec3::splat(-1.0), 1.0, ToneCurve::Filmic), [0, 0, 0]);
    }

    /// Incident metering shows an albedo as itself: open ground of albedo ρ under a uniform sky
    /// of radiance L (E = π L on the horizontal) has radiance ρ L, shown at ρ · L / Y(L).
    #[test]
    fn incident_metering_shows_albedo_as_itself() {
        let l_sky = Vec3::splat(0.7);
        let e = metered_exposure(1.0, Metering::Incident, std::f32::consts::PI * l_sky);
        assert!((0.3 * l_sky.x * e - 0.3).abs() < 1e-5);
        assert_eq!(metered_exposure(2.0, Metering::Manual, Vec3::ONE), 2.0);
        assert_eq!(metered_exposure(2.0, Metering::Incident, Vec3::ZERO), 2.0);
    }
}
