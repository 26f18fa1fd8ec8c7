//! The exchange's energy balance over a set of its elements (docs/canopy.md "The approximation's
//! flux budget"): where the direct light the elements intercept goes after `N` bounces.
//!
//! Every element of area `A` and scattering albedo `s` (`ρ_r + ρ_t` for a leaf, the albedo for
//! the ground and bark) holds, per face, its direct irradiance `D` and the indirect irradiance
//! `E_N` of the `N`-bounce exchange (the Jacobi iteration of docs/indirect.md: `E_N` is what the
//! elements' exitance `s (D + E_{N−1}) / π` sends). Then, summed over the elements:
//!
//! - **intercepted** `Σ A D`: the direct light the elements catch;
//! - **absorbed** `Σ A (1 − s)(D + E_N)`, per class (leaves, soil, bark);
//! - **escaped** `Σ A s (D + E_{N−1}) − Σ A E_N`: what the first `N` scatterings sent and no
//!   element received — in a closed plot it left the canopy upward (the approximation's albedo);
//! - **in flight** `Σ A s (E_N − E_{N−1})`: what the `N`-th bounce's light scatters on, whose fate
//!   the `N`-bounce exchange does not follow (`Σ A s D` with no bounce at all).
//!
//! intercepted = absorbed + escaped + in flight, exactly. Summed over a whole periodic cell, what
//! its elements send to the neighbouring cells is what they receive from them, so a cell's
//! budget is the plot's.
//!
//! "Escaped" is what the exchange lets go, up or anywhere: light its kernels deliver to no
//! element. What the approximation *shows* leaving upward — the light of its images — is each
//! face's exitance times that face's view of the sky through the canopy — `(1 + n_y)/2`, the
//! part of a Lambertian face's light that heads above the horizon, times the sky visibility
//! `V(n)` of docs/lighting.md "Sky" (by reciprocity, the part of it that reaches the sky):
//! **reflected** `Σ A π (B_front S_front + B_back S_back)`, `S` that view, with the exitance
//! of `D + E_N` (eq. 4-7). That is the approximation's albedo; escaped − reflected is the light the
//! exchange loses (received by nothing, yet not seen to leave).

use super::LeafOptics;
use crate::forest::LeafElement;
use glam::{DVec3, Vec3};

/// What kind of surface an element is, for the absorbed flux's split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementClass {
    Leaf,
    Soil,
    Bark,
}

/// Fluxes (W per band) of one budget; see the module's documentation.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ExchangeBudget {
    pub bounces: u32,
    pub intercepted: [f64; 3],
    pub absorbed_by_leaves: [f64; 3],
    pub absorbed_by_soil: [f64; 3],
    pub absorbed_by_bark: [f64; 3],
    pub escaped: [f64; 3],
    pub in_flight: [f64; 3],
    /// The light the faces send to the sky (the albedo, see the module's documentation).
    pub reflected: [f64; 3],
    /// The flux the soil receives, direct and indirect: `Σ_soil A (D + E_N)`.
    pub reaching_soil: [f64; 3],
}

impl ExchangeBudget {
    /// Every flux divided by `incident` (per band), as fractions of the light that came in.
    pub fn fractions_of(&self, incident: [f64; 3]) -> ExchangeBudget {
        let f = |x: [f64; 3]| [0, 1, 2].map(|k| x[k] / incident[k]);
        ExchangeBudget {
            bounces: self.bounces,
            intercepted: f(self.intercepted),
            absorbed_by_leaves: f(self.absorbed_by_leaves),
            absorbed_by_soil: f(self.absorbed_by_soil),
            absorbed_by_bark: f(self.absorbed_by_bark),
            escaped: f(self.escaped),
            in_flight: f(self.in_flight),
            reflected: f(self.reflected),
            reaching_soil: f(self.reaching_soil),
        }
    }
}

/// One element's light: direct irradiance per face (front, back), the exchange's indirect
/// irradiance after `N` and `N − 1` bounces, and the part of each face's light that reaches the
/// sky (`(1 + n_y)/2 · V(n)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElementLight {
    pub direct: [Vec3; 2],
    pub indirect: [Vec3; 2],
    pub indirect_before: [Vec3; 2],
    pub sky_view: [f64; 2],
}

/// The flux an element absorbs after the exchange, `A (1 − s)(D + E_N)` over its faces (a
/// one-sided element's front alone; for a leaf, [`super::leaf_absorbed`] of the same light).
pub fn absorbed(e: &LeafElement, o: LeafOptics, light: &ElementLight) -> DVec3 {
    let s = (o.reflectance + o.transmittance).as_dvec3();
    let faces = if o.one_sided { 1 } else { 2 };
    let received: DVec3 = (0..faces)
        .map(|f| (light.direct[f] + light.indirect[f]).as_dvec3())
        .sum();
    e.area as f64 * (DVec3::ONE - s).max(DVec3::ZERO) * received
}

/// The budget of the elements `counted` after `bounces` bounces (`0`: the direct light alone,
/// all of its scattering in flight). `optics` is indexed by each element's material
/// ([`LeafOptics::of_exchange`]); a one-sided element's back face is left out.
pub fn exchange_budget<'a>(
    bounces: u32,
    counted: impl Iterator<Item = (&'a LeafElement, ElementClass, ElementLight)>,
    optics: &[LeafOptics],
) -> ExchangeBudget {
    let mut b = ExchangeBudget {
        bounces,
        ..Default::default()
    };
    let add = |acc: &mut [f64; 3], v: DVec3| {
        acc[0] += v.x;
        acc[1] += v.y;
        acc[2] += v.z;
    };
    for (e, class, light) in counted {
        let o = optics[e.species as usize];
        let s = (o.reflectance + o.transmittance).as_dvec3();
        let a = e.area as f64;
        let faces = if o.one_sided { 1 } else { 2 };
        let sum = |x: &[Vec3; 2]| x[..faces].iter().map(|v| v.as_dvec3()).sum::<DVec3>();
        let (d, e_n, e_prev) = (
            sum(&light.direct),
            sum(&light.indirect),
            sum(&light.indirect_before),
        );
        add(&mut b.intercepted, a * d);
        let absorbed = absorbed(e, o, &light);
        add(
            match class {
                ElementClass::Leaf => &mut b.absorbed_by_leaves,
                ElementClass::Soil => &mut b.absorbed_by_soil,
                ElementClass::Bark => &mut b.absorbed_by_bark,
            },
            absorbed,
        );
        if bounces == 0 {
            add(&mut b.in_flight, a * s * d);
        } else {
            add(&mut b.escaped, a * s * (d + e_prev) - a * e_n);
            add(&mut b.in_flight, a * s * (e_n - e_prev));
        }
        // π B per face (eq. 4-7; a one-sided element sends from its front alone).
        let e = [0, 1].map(|f| (light.direct[f] + light.indirect[f]).as_dvec3());
        let (rr, rt) = (o.reflectance.as_dvec3(), o.transmittance.as_dvec3());
        let sent = [rr * e[0] + rt * e[1], rr * e[1] + rt * e[0]];
        for (view, sent) in light.sky_view.iter().zip(sent).take(faces) {
            add(&mut b.reflected, a * *view * sent);
        }
        if class == ElementClass::Soil {
            add(&mut b.reaching_soil, a * (d + e_n));
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leaf(area: f32, species: u32) -> LeafElement {
        LeafElement {
            centre: DVec3::ZERO,
            normal: Vec3::Y,
            area,
            species,
            instance: 0,
        }
    }

    #[test]
    fn the_budget_balances_and_splits_by_class() {
        let optics = [
            LeafOptics::two_sided(Vec3::splat(0.4), Vec3::splat(0.3)),
            LeafOptics::one_sided(Vec3::splat(0.2)),
        ];
        let elements = [leaf(0.5, 0), leaf(2.0, 1)];
        let lights = [
            ElementLight {
                direct: [Vec3::splat(3.0), Vec3::splat(0.5)],
                indirect: [Vec3::splat(0.4), Vec3::splat(0.6)],
                indirect_before: [Vec3::splat(0.3), Vec3::splat(0.5)],
                sky_view: [0.5, 0.25],
            },
            ElementLight {
                direct: [Vec3::splat(2.0), Vec3::splat(9.0)], // the back is not counted
                indirect: [Vec3::splat(0.25), Vec3::ZERO],
                indirect_before: [Vec3::splat(0.2), Vec3::ZERO],
                sky_view: [0.8, 1.0],
            },
        ];
        let classes = [ElementClass::Leaf, ElementClass::Soil];
        let b = exchange_budget(
            2,
            elements
                .iter()
                .zip(classes)
                .zip(lights)
                .map(|((e, c), l)| (e, c, l)),
            &optics,
        );
        let g = |x: [f64; 3]| x[1];
        assert!((g(b.intercepted) - (0.5 * 3.5 + 2.0 * 2.0)).abs() < 1e-6);
        assert!((g(b.absorbed_by_leaves) - 0.5 * 0.3 * 4.5).abs() < 1e-6);
        assert!((g(b.absorbed_by_soil) - 2.0 * 0.8 * 2.25).abs() < 1e-6);
        assert!((g(b.reaching_soil) - 2.0 * 2.25).abs() < 1e-6);
        // Leaf: E = (3.4, 1.1): front sends 0.4·3.4 + 0.3·1.1, back 0.4·1.1 + 0.3·3.4; the
        // soil's front 0.2 · 2.25.
        let up = 0.5 * (0.5 * (0.4 * 3.4 + 0.3 * 1.1) + 0.25 * (0.4 * 1.1 + 0.3 * 3.4))
            + 2.0 * 0.8 * 0.2 * 2.25;
        assert!((g(b.reflected) - up).abs() < 1e-6);
        let balance =
            g(b.absorbed_by_leaves) + g(b.absorbed_by_soil) + g(b.escaped) + g(b.in_flight);
        assert!((balance - g(b.intercepted)).abs() < 1e-6);
        let none = exchange_budget(
            0,
            elements
                .iter()
                .zip(classes)
                .zip(lights)
                .map(|((e, c), mut l)| {
                    l.indirect = [Vec3::ZERO; 2];
                    l.indirect_before = [Vec3::ZERO; 2];
                    (e, c, l)
                }),
            &optics,
        );
        assert_eq!(g(none.escaped), 0.0);
        assert!((g(none.in_flight) - (0.5 * 0.7 * 3.5 + 2.0 * 0.2 * 2.0)).abs() < 1e-6);
    }
}
