//! The equirect mapping (the module documentation of `sky`) and equirect sky images.

use super::*;

/// Unit direction for equirect coordinates `u` ∈ [0, 1) (azimuth from north, −Z, toward east, +X)
/// and polar angle `theta` ∈ [0, π] from the zenith: `(sin θ sin 2πu, cos θ, −sin θ cos 2πu)`.
/// Inverse of [`equirect_coords`].
pub fn equirect_direction(u: f32, theta: f32) -> Vec3 {
    let phi = 2.0 * std::f32::consts::PI * u;
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    Vec3::new(st * sp, ct, -st * cp)
}

/// Equirect coordinates `(u, θ)` of a unit direction: `u = atan2(d.x, −d.z)/(2π)` wrapped to
/// [0, 1), `θ = acos(d.y)` ∈ [0, π] (`v = θ/π`). Inverse of [`equirect_direction`].
pub fn equirect_coords(d: Vec3) -> (f32, f32) {
    let mut u = d.x.atan2(-d.z) / (2.0 * std::f32::consts::PI);
    if u < 0.0 {
        u += 1.0;
    }
    if u >= 1.0 || !u.is_finite() {
        u = 0.0;
    }
    (u, d.y.clamp(-1.0, 1.0).acos())
}

/// `u` of the centre of column `i` in an image `width` wide: `(i + 0.5)/W`.
pub fn equirect_column_u(i: u32, width: u32) -> f32 {
    ((i as f64 + 0.5) / width as f64) as f32
}

/// Polar angle of row `j` in an image `height` tall: `j·π/(H − 1)` (a one-row image is all zenith).
pub fn equirect_row_theta(j: u32, height: u32) -> f32 {
    if height <= 1 {
        0.0
    } else {
        (j as f64 * PI / (height - 1) as f64) as f32
    }
}

/// A linear-radiance equirect image (equirect mapping of docs/lighting.md "Sky"), row-major, row 0 = zenith.
#[derive(Debug, Clone, PartialEq)]
pub struct EquirectImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
    /// The image turned about the vertical by this much, from north toward east (`sky.rotation_deg`):
    /// its column u = 0 lies at azimuth `rotation_deg`. [`EquirectImage::lookup`] applies it.
    pub rotation_deg: f64,
}

impl EquirectImage {
    /// Loads an EXR (linear float, used as is) or PNG/other 8/16-bit image (sRGB-decoded to
    /// linear) and checks it: non-empty, every pixel finite and ≥ 0. Alpha is ignored.
    pub fn load(path: &Path) -> Result<EquirectImage, SkyError> {
        let file = path.display().to_string();
        if !path.exists() {
            return Err(SkyError::Missing { file });
        }
        let img = image::open(path).map_err(|e| match &e {
            image::ImageError::IoError(io) if io.kind() == std::io::ErrorKind::NotFound => {
                SkyError::Missing { file: file.clone() }
            }
            _ => SkyError::Unreadable {
                file: file.clone(),
                message: e.to_string(),
            },
        })?;
        let linear = matches!(
            img.color(),
            image::ColorType::Rgb32F | image::ColorType::Rgba32F
        );
        let rgb = img.into_rgb32f();
        let (width, height) = rgb.dimensions();
        if width == 0 || height == 0 {
            return Err(SkyError::ZeroSize {
                file,
                width,
                height,
            });
        }
        let mut pixels = Vec::with_capacity(width as usize * height as usize);
        for (x, y, p) in rgb.enumerate_pixels() {
            let v = Vec3::from(p.0);
            let v = if linear {
                v
            } else {
                v.map(crate::display::srgb_decode)
            };
            let value = || format!("[{}, {}, {}]", v.x, v.y, v.z);
            if !v.is_finite() {
                return Err(SkyError::NonFinite {
                    file,
                    x,
                    y,
                    value: value(),
                });
            }
            if v.min_element() < 0.0 {
                return Err(SkyError::Negative {
                    file,
                    x,
                    y,
                    value: value(),
                });
            }
            pixels.push(v);
        }
        Ok(EquirectImage {
            width,
            height,
            pixels,
            rotation_deg: 0.0,
        })
    }

    /// `dir` in the image's own frame: turned back by `rotation_deg` about +Y. Azimuth runs from
    /// north (−Z) toward east (+X), so a world direction at azimuth β reads the image at β − rotation.
    fn unrotate(&self, dir: Vec3) -> Vec3 {
        if self.rotation_deg == 0.0 {
            return dir;
        }
        let (sin, cos) = self.rotation_deg.to_radians().sin_cos();
        let (sin, cos) = (sin as f32, cos as f32);
        // (east, north) components: (d.x, −d.z); rotate them by −rotation.
        let (east, north) = (dir.x, -dir.z);
        Vec3::new(east * cos - north * sin, dir.y, -(north * cos + east * sin))
    }

    /// Pixel `(i, j)` (column, row).
    pub fn pixel(&self, i: u32, j: u32) -> Vec3 {
        self.pixels[j as usize * self.width as usize + i as usize]
    }

    /// Bilinear lookup along the equirect mapping of docs/lighting.md "Sky", for any direction (no horizon cut: that is
    /// [`SkyRadiance::radiance`]'s job). Wraps in u, clamps in θ. At the poles every column is the
    /// same direction and the lookup takes the columns around the direction's (arbitrary) u: the
    /// first and last rows of a well-formed image are constant.
    pub fn lookup(&self, dir: Vec3) -> Vec3 {
        if self.width == 0 || self.height == 0 {
            return Vec3::ZERO;
        }
        let (u, theta) = equirect_coords(self.unrotate(dir));
        let (w, h) = (self.width as i64, self.height as i64);
        let x = u as f64 * w as f64 - 0.5;
        let x0 = x.floor();
        let fx = (x - x0) as f32;
        let i0 = (x0 as i64).rem_euclid(w) as u32;
        let i1 = ((x0 as i64) + 1).rem_euclid(w) as u32;
        let y = if h > 1 {
            (theta as f64 / PI * (h - 1) as f64).clamp(0.0, (h - 1) as f64)
        } else {
            0.0
        };
        let y0 = y.floor();
        let fy = (y - y0) as f32;
        let j0 = y0 as u32;
        let j1 = (j0 + 1).min(self.height - 1);
        let top = self.pixel(i0, j0).lerp(self.pixel(i1, j0), fx);
        let bottom = self.pixel(i0, j1).lerp(self.pixel(i1, j1), fx);
        top.lerp(bottom, fy)
    }
}
