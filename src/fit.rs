//! Measured corrections of the form `y = min(1, a · x^b)` (`x, y ∈ [0, 1]`): what the
//! approximation computes (`x`) against what rays through the scene's geometry measure (`y`), fitted
//! per species from a sample of faces — the canopy field's sky visibility against the sky a face
//! really sees (`crate::reference::sky_view`, docs/lighting.md "The measured sky view") and the
//! exchange's gathered form factor against the hemisphere fraction a face sees closed by leaves
//! (`crate::indirect::visibility`, docs/lighting.md "Fix 2: the energy bound").
//!
//! The fit: for each exponent `b` of a grid, the scale `a` that keeps the mean (`Σ y = Σ min(1,
//! a x^b)`, by bisection where the `min` clamps), and the `b` of least squared error.

/// `y = min(1, a · x^b)`, `a = scale`, `b = exponent`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PowerFit {
    pub scale: f64,
    pub exponent: f64,
}

impl PowerFit {
    /// `a = b = 1`: `y = min(1, x)`.
    pub const IDENTITY: PowerFit = PowerFit {
        scale: 1.0,
        exponent: 1.0,
    };

    /// `min(1, a · x^b)` for `x ≥ 0` (0 for `x ≤ 0`).
    pub fn apply(self, x: f64) -> f64 {
        match x > 0.0 {
            true => (self.scale * x.powf(self.exponent)).min(1.0),
            false => 0.0,
        }
    }

    /// `(a, b)` as the shaders read them.
    pub fn to_gpu(self) -> [f32; 2] {
        [self.scale as f32, self.exponent as f32]
    }

    /// The least-squares fit to `pairs` of `(x, y)` over the exponents `exponents` (hundredths:
    /// `5..=400` tries 0.05, 0.06, …, 4) with the mean kept (see the module's documentation);
    /// `None` without pairs or when every `x` is 0.
    pub fn fit(pairs: &[(f64, f64)], exponents: std::ops::RangeInclusive<u32>) -> Option<PowerFit> {
        let measured: f64 = pairs.iter().map(|p| p.1).sum();
        let mut powers = vec![0.0; pairs.len()];
        exponents
            .filter_map(|i| {
                let b = i as f64 / 100.0;
                for (x, p) in powers.iter_mut().zip(pairs) {
                    *x = if p.0 > 0.0 { p.0.powf(b) } else { 0.0 };
                }
                let x: f64 = powers.iter().sum();
                if x <= 0.0 {
                    return None;
                }
                let a = mean_keeping_scale(&powers, measured, measured / x);
                let error: f64 = powers
                    .iter()
                    .zip(pairs)
                    .map(|(x, p)| ((a * x).min(1.0) - p.1).powi(2))
                    .sum();
                Some((
                    error,
                    PowerFit {
                        scale: a,
                        exponent: b,
                    },
                ))
            })
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map(|(_, f)| f)
    }

    /// The root-mean-square of `apply(x) − y` over `pairs` (0 without pairs).
    pub fn rms(self, pairs: &[(f64, f64)]) -> f64 {
        match pairs.is_empty() {
            true => 0.0,
            false => (pairs
                .iter()
                .map(|p| (self.apply(p.0) - p.1).powi(2))
                .sum::<f64>()
                / pairs.len() as f64)
                .sqrt(),
        }
    }
}

/// The scale `a` at which `Σ min(1, a·x^b)` is `measured`, `powers` holding each `x^b`:
/// `unclamped` (the root without the `min`) when no pair reaches 1 there, else by bisection above
/// it (the sum grows with `a`; a mean the clamp cannot reach takes the largest `a` tried).
fn mean_keeping_scale(powers: &[f64], measured: f64, unclamped: f64) -> f64 {
    let sum = |a: f64| -> f64 { powers.iter().map(|x| (a * x).min(1.0)).sum() };
    if sum(unclamped) >= measured * (1.0 - 1e-12) {
        return unclamped;
    }
    let (mut lo, mut hi) = (unclamped, 2.0 * unclamped);
    while sum(hi) < measured && hi < 1e6 {
        (lo, hi) = (hi, 2.0 * hi);
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        match sum(mid) < measured {
            true => lo = mid,
            false => hi = mid,
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_power_law_and_keeps_the_mean() {
        let truth = PowerFit {
            scale: 0.8,
            exponent: 1.5,
        };
        let pairs: Vec<(f64, f64)> = (1..=50)
            .map(|i| i as f64 / 50.0)
            .map(|v| (v, truth.apply(v)))
            .collect();
        let f = PowerFit::fit(&pairs, 5..=400).expect("a fit");
        assert!((f.exponent - 1.5).abs() < 0.011, "{f:?}");
        assert!((f.scale - 0.8).abs() < 0.01, "{f:?}");
        assert!(f.rms(&pairs) < 1e-3);
        // Noisy pairs, and a scale above 1 that clamps: the fitted mean is the measured mean.
        // (a fixed scramble of the pairs' order as the noise: `fit` is below `random`)
        let noise = |i: usize| ((i * 7919) % 101) as f64 / 100.0 - 0.5;
        for truth in [
            truth,
            PowerFit {
                scale: 1.4,
                exponent: 0.6,
            },
        ] {
            let noisy: Vec<(f64, f64)> = pairs
                .iter()
                .enumerate()
                .map(|(i, &(v, _))| (v, (truth.apply(v) + 0.2 * noise(i)).clamp(0.0, 1.0)))
                .collect();
            let f = PowerFit::fit(&noisy, 5..=400).expect("a fit");
            let fitted: f64 = noisy.iter().map(|p| f.apply(p.0)).sum();
            let measured: f64 = noisy.iter().map(|p| p.1).sum();
            assert!(
                (fitted - measured).abs() < 1e-9 * measured,
                "{fitted} {measured}"
            );
        }
        // A correction that is right is left alone.
        let right: Vec<(f64, f64)> = pairs.iter().map(|&(v, _)| (v, v)).collect();
        assert_eq!(PowerFit::fit(&right, 5..=400), Some(PowerFit::IDENTITY));
        assert_eq!(PowerFit::fit(&[], 5..=400), None);
        assert_eq!(PowerFit::IDENTITY.apply(0.0), 0.0);
    }
}
