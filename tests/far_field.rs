//! The hierarchical exchange against the exact sum on random crowns (CPU, both from
//! `indirect::oracle`): the far field's error is measured, not assumed.

use glam::{DVec3, Vec3};
use rand::{Rng, SeedableRng};
use sylva::forest::LeafElement;
use sylva::indirect::{oracle, FarField, KernelKind, KernelSettings, SpeciesKernel};

/// `crowns` ellipsoidal crowns of `per_crown` leaves (uniform in the ellipsoid, isotropic normals,
/// areas 0.005–0.015 m²) 6 m apart, with random direct exitance per face.
fn crowns(crowns: usize, per_crown: usize, seed: u64) -> (Vec<LeafElement>, Vec<[Vec3; 2]>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut leaves = Vec::new();
    for c in 0..crowns {
        let centre = DVec3::new(6.0 * c as f64, 4.0, 0.0);
        let semi = DVec3::new(2.5, 2.0, 2.5);
        while leaves.len() < (c + 1) * per_crown {
            let u = DVec3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let n = Vec3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            if u.length_squared() > 1.0 || n.length_squared() > 1.0 || n.length_squared() < 0.01 {
                continue;
            }
            leaves.push(LeafElement {
                centre: centre + u * semi,
                normal: n.normalize(),
                area: rng.gen_range(0.005..0.015),
                species: 0,
                instance: c as u32,
            });
        }
    }
    let b = leaves
        .iter()
        .map(|_| {
            let f = Vec3::new(
                rng.gen_range(0.0..1.0),
                rng.gen_range(0.0..1.0),
                rng.gen_range(0.0..1.0),
            );
            [f, f * rng.gen_range(0.0..1.0)]
        })
        .collect();
    (leaves, b)
}

fn settings(sigma: f64, far: Option<FarField>) -> KernelSettings {
    let radius = 3.0 * sigma;
    KernelSettings {
        species: vec![Some(SpeciesKernel {
            kind: KernelKind::Gaussian,
            kernel_sigma: sigma,
            radius,
            near_radius: far.map_or(radius, |f| (f.near * sigma).min(radius)),
        })],
        bounces: 1,
        ground: false,
        far_field: far,
    }
}

/// Per-leaf relative error of the gathered irradiance (both faces, all channels).
fn errors(exact: &[[Vec3; 2]], approx: &[[Vec3; 2]]) -> Vec<f64> {
    exact
        .iter()
        .zip(approx)
        .map(|(x, a)| {
            let num: f64 = (0..2)
                .map(|f| (x[f] - a[f]).abs().element_sum() as f64)
                .sum();
            let den: f64 = (0..2).map(|f| x[f].element_sum() as f64).sum();
            num / den.max(1e-30)
        })
        .collect()
}

#[test]
fn explore() {
    let (leaves, b) = crowns(2, 3000, 1);
    let optics = vec![(Vec3::splat(0.4), Vec3::splat(0.4))];
    for sigma in [0.2, 0.5, 1.0, 2.0, 5.0] {
        let exact = oracle::leaf_indirect(&leaves, &optics, &settings(sigma, None), &b, None);
        for (near, opening) in [(0.0, 0.5), (0.0, 0.7), (0.25, 0.7), (0.5, 0.7), (0.0, 1.0)] {
            let far = FarField { near, opening };
            let t0 = std::time::Instant::now();
            let h = oracle::leaf_indirect(&leaves, &optics, &settings(sigma, Some(far)), &b, None);
            let dt = t0.elapsed().as_secs_f64();
            let mut e = errors(&exact, &h);
            e.sort_by(f64::total_cmp);
            let mean = e.iter().sum::<f64>() / e.len() as f64;
            let tree = oracle::exchange_tree(&leaves, &settings(sigma, Some(far)), None).unwrap();
            let (mut pairs, mut aggs, mut exact_pairs) = (0usize, 0usize, 0usize);
            let r = 3.0 * sigma;
            for l in leaves.iter().step_by(50) {
                tree.walk(
                    far,
                    l.centre,
                    r * r,
                    (near * sigma).min(r).powi(2),
                    |v| match v {
                        sylva::indirect::tree::Visit::Pair(_) => pairs += 1,
                        sylva::indirect::tree::Visit::Aggregate(_) => aggs += 1,
                    },
                );
                exact_pairs += leaves
                    .iter()
                    .filter(|o| (o.centre - l.centre).length_squared() < r * r)
                    .count();
            }
            let m = leaves.len().div_ceil(50) as f64;
            println!(
                "  exact {:.0} pairs; walk {:.0} pairs + {:.0} aggregates",
                exact_pairs as f64 / m,
                pairs as f64 / m,
                aggs as f64 / m
            );
            println!("σ {sigma} near {near} θ {opening}: mean {mean:.2e} p99 {:.2e} max {:.2e} ({dt:.2}s)", e[e.len() * 99 / 100], e[e.len() - 1]);
        }
    }
}
