//! Band-2 spherical harmonics of the sky's radiance, for irradiance (Ramamoorthi & Hanrahan 2001).

use super::*;

/// Real SH basis up to band 2 (Ramamoorthi & Hanrahan 2001, eq. 3), evaluated at a unit direction,
/// in the order `[Y00, Y1−1, Y10, Y11, Y2−2, Y2−1, Y20, Y21, Y22]`:
/// `0.282095; 0.488603·(y, z, x); 1.092548·(xy, yz); 0.315392·(3z² − 1); 1.092548·xz;
/// 0.546274·(x² − y²)`, with x, y, z sylva's world components as they are (Y up). The basis spans
/// the same space in any frame, so the irradiance does not depend on that choice; the GLSL mirror
/// must use this exact order and these formulas.
pub fn sh9_basis(d: Vec3) -> [f32; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_095,
        0.488_603 * y,
        0.488_603 * z,
        0.488_603 * x,
        1.092_548 * x * y,
        1.092_548 * y * z,
        0.315_392 * (3.0 * z * z - 1.0),
        1.092_548 * x * z,
        0.546_274 * (x * x - y * y),
    ]
}

/// Clamped-cosine convolution weights per coefficient: A0 = π, A1 = 2π/3, A2 = π/4.
pub(super) const SH9_COSINE: [f32; 9] = {
    const A0: f32 = std::f32::consts::PI;
    const A1: f32 = 2.0 * std::f32::consts::PI / 3.0;
    const A2: f32 = std::f32::consts::PI / 4.0;
    [A0, A1, A1, A1, A2, A2, A2, A2, A2]
};

/// Irradiance `E(n) = Σ A_l L_lm Y_lm(n)` on a plane with unit normal `n` from band-2 SH radiance
/// coefficients (Ramamoorthi & Hanrahan 2001, eq. 7–8), clamped to ≥ 0.
pub fn sh9_irradiance(sh: &[Vec3; 9], n: Vec3) -> Vec3 {
    let y = sh9_basis(n);
    let mut e = Vec3::ZERO;
    for k in 0..9 {
        e += sh[k] * (SH9_COSINE[k] * y[k]);
    }
    e.max(Vec3::ZERO)
}

/// SH radiance coefficients as the GPU reads them (std430/std140: 9 × vec4, 144 bytes), RGB in
/// xyz, w = 0, in [`sh9_basis`] order. The shader applies the cosine weights itself.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SkySh {
    pub coeffs: [[f32; 4]; 9],
}

impl SkySh {
    pub fn from_sh9(sh: &[Vec3; 9]) -> SkySh {
        SkySh {
            coeffs: sh.map(|c| [c.x, c.y, c.z, 0.0]),
        }
    }

    pub fn to_sh9(&self) -> [Vec3; 9] {
        self.coeffs.map(|c| Vec3::new(c[0], c[1], c[2]))
    }
}
