//! The hierarchical exchange against the exact sum on random crowns (CPU, both from
//! `indirect::oracle`): the far field's error is measured, not assumed.

use glam::{DVec3, Vec3};
use rand::SeedableRng;
use sylva::forest::LeafElement;
use sylva::indirect::{oracle, FarField, KernelKind, KernelSettings, LeafOptics, SpeciesKernel};
use sylva::random::Draw;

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
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
            );
            let n = Vec3::new(
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
                rng.uniform(-1.0..1.0),
            );
            if u.length_squared() > 1.0 || n.length_squared() > 1.0 || n.length_squared() < 0.01 {
                continue;
            }
            leaves.push(LeafElement {
                centre: centre + u * semi,
                normal: n.normalize(),
                area: rng.uniform(0.005..0.015),
                species: 0,
                instance: c as u32,
            });
        }
    }
    let b = leaves
        .iter()
        .map(|_| {
            let f = Vec3::new(
                rng.uniform(0.0..1.0),
                rng.uniform(0.0..1.0),
                rng.uniform(0.0..1.0),
            );
            [f, f * rng.uniform(0.0..1.0)]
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
            closure: sylva::fit::PowerFit::IDENTITY,
        })],
        bounces: 1,
        bounce_gain: None,
        ground: false,
        bark: false,
        far_field: far,
        extinction: 0.5,
        measured: Vec::new(),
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

/// Mean and largest of the per-leaf errors.
fn mean_max(e: &[f64]) -> (f64, f64) {
    (
        e.iter().sum::<f64>() / e.len() as f64,
        e.iter().copied().fold(0.0, f64::max),
    )
}

/// One two-sided species, ρ_r = ρ_t = 0.4.
fn optics() -> Vec<LeafOptics> {
    vec![LeafOptics::two_sided(Vec3::splat(0.4), Vec3::splat(0.4))]
}

/// The stated bounds of the far field on random crowns, for σ from 0.2 to 5 m, per-leaf relative
/// error of the gathered irradiance against the exact sum:
/// - the defaults (grouped receivers, near 0.25 σ, opening 1.4, aggregates of ≥ 4 senders):
///   1 % on average; the worst leaf within 35 % at σ = 0.2 m (a leaf with a few neighbours, next
///   to a small aggregate), 12 % at 0.5 m, 7 % from 1 m on (measured: 32 %, 11 %, 6.1 %);
/// - the per-receiver walk of earlier versions (near 0.25 σ, opening 0.7, ≥ 16 senders): at
///   most 2 %, 0.5 % on average.
///
/// (Measured: `cargo test --release --test far_field -- --nocapture`.)
#[test]
fn far_field_error_is_within_the_stated_bound_on_random_crowns() {
    let (leaves, b) = crowns(2, 3000, 1);
    let defaults = FarField {
        near: 0.25,
        opening: 1.4,
        grouped: true,
        min_aggregate: 4,
    };
    let single = FarField {
        near: 0.25,
        opening: 0.7,
        grouped: false,
        min_aggregate: 16,
    };
    // (worst-leaf bound per σ of 0.2, 0.5 and ≥ 1 m)
    for (far, mean_bound, max_bounds) in [
        (defaults, 0.01, [0.35, 0.12, 0.07]),
        (single, 0.005, [0.02; 3]),
    ] {
        let mut aggregated_somewhere = false;
        for sigma in [0.2, 0.5, 1.0, 2.0, 5.0] {
            let max_bound = max_bounds[if sigma < 0.3 {
                0
            } else if sigma < 1.0 {
                1
            } else {
                2
            }];
            let exact = oracle::leaf_indirect(&leaves, &optics(), &settings(sigma, None), &b, None);
            let s = settings(sigma, Some(far));
            let h = oracle::leaf_indirect(&leaves, &optics(), &s, &b, None);
            let (mean, max) = mean_max(&errors(&exact, &h));
            let tree = oracle::exchange_tree(&leaves, &s, None).expect("a far field");
            println!(
                "{far:?}, σ {sigma}: mean {mean:.2e}, worst {max:.2e}, {:.0} terms per leaf, {} aggregates",
                terms_per_leaf(&leaves, &s, &tree, far),
                tree.far_nodes.len()
            );
            aggregated_somewhere |= mean > 0.0;
            assert!(
                mean <= mean_bound && max <= max_bound,
                "{far:?}, σ = {sigma}: mean {mean:e}, worst {max:e}"
            );
        }
        assert!(
            aggregated_somewhere,
            "no aggregate was ever used: the test proves nothing"
        );
    }
}

/// Terms a leaf evaluates: its group's list (grouped receivers) or its own walk, mean over leaves.
fn terms_per_leaf(
    leaves: &[LeafElement],
    s: &KernelSettings,
    tree: &sylva::indirect::ExchangeTree,
    far: FarField,
) -> f64 {
    if far.grouped {
        let g = sylva::indirect::ReceiverGroups::build(leaves, s, tree, far);
        (g.pair_terms + g.aggregate_terms()) as f64 / leaves.len() as f64
    } else {
        let k = s.species[0].expect("kernel");
        (0..leaves.len() as u32)
            .step_by(50)
            .map(|l| tree.walk_terms(leaves, far, &k, l))
            .sum::<usize>() as f64
            / leaves.len().div_ceil(50) as f64
    }
}

#[test]
fn a_near_radius_covering_the_cutoff_is_the_exact_sum() {
    let (leaves, b) = crowns(1, 2000, 2);
    for sigma in [0.3, 1.0, 4.0] {
        let exact = oracle::leaf_indirect(&leaves, &optics(), &settings(sigma, None), &b, None);
        let far = FarField {
            near: 3.0,
            opening: 0.7,
            grouped: false,
            min_aggregate: 16,
        };
        let s = settings(sigma, Some(far));
        assert!(!s.aggregates());
        let tree = oracle::exchange_tree(&leaves, &s, None).unwrap();
        assert!(
            tree.far_nodes.is_empty(),
            "no aggregate is built when none can be used"
        );
        let h = oracle::leaf_indirect(&leaves, &optics(), &s, &b, None);
        let (_, max) = mean_max(&errors(&exact, &h));
        // Only the order of the f64 sums differs.
        assert!(max < 1e-6, "σ = {sigma}: {max:e}");
    }
}

#[test]
fn aggregates_keep_the_energy_bound_and_huge_sigma_finite() {
    // Per face, what the gather returns never exceeds π × the brightest exitance (Σ F ≤ 1 and no
    // aggregate sends more than its brightest sender), σ → ∞ included; there the far field
    // stays within its bound of the exact all-pairs sum.
    let (leaves, b) = crowns(2, 1500, 3);
    let b_max = b
        .iter()
        .flat_map(|f| f.iter())
        .map(|v| v.max_element())
        .fold(0.0f32, f32::max) as f64;
    for sigma in [0.5, 3.0, 1e6] {
        let far = FarField {
            near: 0.0,
            opening: 1.0,
            grouped: false,
            min_aggregate: 16,
        };
        let s = settings(sigma, Some(far));
        let h = oracle::gather(
            &leaves,
            &s,
            &b,
            None,
            oracle::exchange_tree(&leaves, &s, None).as_ref(),
        );
        for e in h.iter().flat_map(|f| f.iter()) {
            assert!(e.is_finite());
            assert!(
                e.max_element() as f64 <= std::f64::consts::PI * b_max * (1.0 + 1e-6),
                "σ = {sigma}: {e} exceeds π B_max = {}",
                std::f64::consts::PI * b_max
            );
        }
    }
    // (A near radius in units of σ covers everything at σ = 1e6: the far field starts at once.)
    let exact = oracle::leaf_indirect(&leaves, &optics(), &settings(1e6, None), &b, None);
    let far = Some(FarField {
        near: 0.0,
        opening: 0.7,
        grouped: false,
        min_aggregate: 16,
    });
    let h = oracle::leaf_indirect(&leaves, &optics(), &settings(1e6, far), &b, None);
    let (mean, max) = mean_max(&errors(&exact, &h));
    assert!(
        mean > 0.0 && mean <= 0.005 && max <= 0.02,
        "σ = 1e6: mean {mean:e}, worst {max:e}"
    );
}

#[test]
fn multi_bounce_power_stays_below_incident_power_times_the_largest_albedo() {
    // Three bounces through the far field: the power the exchange returns to the leaves
    // (Σ A (E_front + E_back)) never exceeds the direct power they emit (Σ A π (B_f + B_b))
    // times the geometric series of the largest albedo ρ + τ.
    let (leaves, b) = crowns(1, 2500, 4);
    let albedo = 0.8f64;
    let mut s = settings(
        1.0,
        Some(FarField {
            near: 0.0,
            opening: 1.0,
            grouped: false,
            min_aggregate: 16,
        }),
    );
    s.bounces = 3;
    let e = oracle::leaf_indirect(&leaves, &optics(), &s, &b, None);
    let power = |v: &[[Vec3; 2]], l: &[LeafElement]| -> f64 {
        v.iter()
            .zip(l)
            .map(|(f, l)| l.area as f64 * (f[0] + f[1]).element_sum() as f64)
            .sum()
    };
    let emitted = std::f64::consts::PI * power(&b, &leaves);
    let received = power(&e, &leaves);
    let series: f64 = (0..3).map(|k| albedo.powi(k)).sum();
    assert!(
        received > 0.0 && received <= emitted * series,
        "{received} vs {emitted} × {series}"
    );
}

/// The far field's accuracy against its cost on random crowns, per setting (a measurement, not a
/// check): `cargo test --release --test far_field -- --ignored --nocapture far_field_trade`.
#[test]
#[ignore]
fn far_field_trade() {
    let (leaves, b) = crowns(2, 3000, 1);
    for sigma in [1.0, 2.0] {
        let exact = oracle::leaf_indirect(&leaves, &optics(), &settings(sigma, None), &b, None);
        for min_aggregate in [16, 4] {
            for opening in [0.7, 1.0, 1.4, 2.0] {
                for grouped in [false, true] {
                    let far = FarField {
                        near: 0.25,
                        opening,
                        grouped,
                        min_aggregate,
                    };
                    let s = settings(sigma, Some(far));
                    let h = oracle::leaf_indirect(&leaves, &optics(), &s, &b, None);
                    let (mean, max) = mean_max(&errors(&exact, &h));
                    let tree = oracle::exchange_tree(&leaves, &s, None).expect("a far field");
                    println!(
                        "| {sigma} | {min_aggregate} | {opening} | {} | {:.0} | {:.3} | {:.2} |",
                        if grouped { "grouped" } else { "single" },
                        terms_per_leaf(&leaves, &s, &tree, far),
                        100.0 * mean,
                        100.0 * max
                    );
                }
            }
        }
    }
}
