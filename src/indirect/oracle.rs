//! The exchange summed over all pairs, in double precision, with no grid: the reference the GPU
//! passes are tested against (eq. 4-22 with the disk form factor and the energy bound).

use super::{form_factor, kernel_weight, leaf_exitance, Face, KernelSettings};
use crate::forest::LeafElement;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Optical properties per species: `(ρ_r, ρ_t)`.
pub type LeafOptics = (Vec3, Vec3);

/// `E_ind` per leaf and face (front, back) after `settings.bounces` Jacobi iterations, starting from
/// the direct exitance `b_direct` (per leaf and face, radiance).
pub fn leaf_indirect(
    leaves: &[LeafElement],
    optics: &[LeafOptics],
    settings: &KernelSettings,
    b_direct: &[[Vec3; 2]],
) -> Vec<[Vec3; 2]> {
    let mut b = b_direct.to_vec();
    let mut e = vec![[Vec3::ZERO; 2]; leaves.len()];
    for _ in 0..settings.bounces {
        e = gather(leaves, settings, &b);
        b = leaves
            .iter()
            .zip(&e)
            .zip(b_direct)
            .map(|((l, e), bd)| {
                let (rho_r, rho_t) = optics[l.species as usize];
                let bi = leaf_exitance(rho_r, rho_t, *e);
                [bd[0] + bi[0], bd[1] + bi[1]]
            })
            .collect();
    }
    e
}

/// One gather: `E_ind(l, face) = π Σ_i B_i(→l) F_li`, rescaled so that `Σ_i F_li ≤ 1` per face.
pub fn gather(
    leaves: &[LeafElement],
    settings: &KernelSettings,
    b: &[[Vec3; 2]],
) -> Vec<[Vec3; 2]> {
    leaves
        .par_iter()
        .enumerate()
        .map(|(li, l)| {
            let Some(k) = settings.species[l.species as usize] else {
                return [Vec3::ZERO; 2];
            };
            let n_l = l.normal.as_dvec3();
            let mut e = [DVec3::ZERO; 2];
            let mut f_sum = [0.0f64; 2];
            for (ii, i) in leaves.iter().enumerate() {
                if ii == li {
                    continue;
                }
                let Some((rf, ef, f, d2)) =
                    form_factor(l.centre, n_l, i.centre, i.normal.as_dvec3(), i.area as f64)
                else {
                    continue;
                };
                if d2 >= k.radius * k.radius {
                    continue;
                }
                let w = kernel_weight(k.kind, k.kernel_sigma, d2) * f;
                let bi = b[ii][ef as usize].as_dvec3();
                e[rf as usize] += std::f64::consts::PI * bi * w;
                f_sum[rf as usize] += w;
            }
            let bound = |face: Face| {
                let s = f_sum[face as usize];
                let e = e[face as usize];
                (if s > 1.0 { e / s } else { e }).as_vec3()
            };
            [bound(Face::Front), bound(Face::Back)]
        })
        .collect()
}

/// `Σ_i F_li` per leaf and face, before the bound (for tests of the bound).
pub fn form_factor_sums(leaves: &[LeafElement], settings: &KernelSettings) -> Vec<[f64; 2]> {
    leaves
        .par_iter()
        .enumerate()
        .map(|(li, l)| {
            let mut s = [0.0; 2];
            if let Some(k) = settings.species[l.species as usize] {
                for (ii, i) in leaves.iter().enumerate() {
                    if ii == li {
                        continue;
                    }
                    if let Some((rf, _, f, d2)) = form_factor(
                        l.centre,
                        l.normal.as_dvec3(),
                        i.centre,
                        i.normal.as_dvec3(),
                        i.area as f64,
                    ) {
                        if d2 < k.radius * k.radius {
                            s[rf as usize] += kernel_weight(k.kind, k.kernel_sigma, d2) * f;
                        }
                    }
                }
            }
            s
        })
        .collect()
}
