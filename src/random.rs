//! Seeded draws that do not change between releases.
//!
//! A scene's `forest.seed` names one forest, and the reference path tracer's seed names one noise
//! pattern (docs/scene.md). Both promises would break whenever the `rand` crate changes how it turns
//! a generator's words into numbers — rand 0.9 changed its float and integer range samplers — so
//! sylva draws through this trait instead of `rand`'s distributions. The generators themselves
//! (`rand_pcg`'s PCG64 and PCG32) are fixed algorithms; this module fixes what is made of their
//! output. The formulas are those sylva's forests were generated with from the start (rand 0.8's
//! samplers), so every seed keeps its forest; tests below hold the streams to recorded values.

use std::ops::{Range, RangeInclusive};

use rand::Rng;

/// A float type that can be drawn uniformly from a half-open range.
pub trait UniformFloat: Copy + PartialOrd {
    /// A value in [0, 1) from the high mantissa bits of one generator word.
    fn unit_from_mantissa<R: Rng + ?Sized>(rng: &mut R) -> Self;
    /// `unit · scale + low`, in this order (a multiply, then an add).
    fn scale_and_offset(unit: Self, low: Self, high: Self) -> Self;
}

impl UniformFloat for f64 {
    fn unit_from_mantissa<R: Rng + ?Sized>(rng: &mut R) -> f64 {
        // 52 bits under the exponent of 1.0 give a value in [1, 2); minus one gives [0, 1).
        f64::from_bits((rng.next_u64() >> 12) | 1.0f64.to_bits()) - 1.0
    }
    fn scale_and_offset(unit: f64, low: f64, high: f64) -> f64 {
        unit * (high - low) + low
    }
}

impl UniformFloat for f32 {
    fn unit_from_mantissa<R: Rng + ?Sized>(rng: &mut R) -> f32 {
        f32::from_bits((rng.next_u32() >> 9) | 1.0f32.to_bits()) - 1.0
    }
    fn scale_and_offset(unit: f32, low: f32, high: f32) -> f32 {
        unit * (high - low) + low
    }
}

/// The draws sylva makes from a seeded generator. Implemented for every [`Rng`].
pub trait Draw: Rng {
    /// Uniform in [0, 1), 53 random bits (the top bits of one 64-bit word).
    fn unit_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [0, 1), 24 random bits (the top bits of one 32-bit word).
    fn unit_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// Uniform in the half-open `range`; a draw that rounds up to `range.end` is drawn again.
    ///
    /// Panics when the range is empty or not finite (a programming error: ranges are constants or
    /// validated scene values).
    fn uniform<T: UniformFloat>(&mut self, range: Range<T>) -> T {
        let (low, high) = (range.start, range.end);
        assert!(low < high, "Draw::uniform: empty range");
        for _ in 0..64 {
            let value = T::scale_and_offset(T::unit_from_mantissa(self), low, high);
            if value < high {
                return value;
            }
        }
        panic!("Draw::uniform: range is not finite");
    }

    /// Uniform in the closed `range`: the largest draw maps exactly to `range.end`.
    fn uniform_inclusive(&mut self, range: RangeInclusive<f64>) -> f64 {
        let (low, high) = (*range.start(), *range.end());
        assert!(low <= high, "Draw::uniform_inclusive: empty range");
        let max_unit = f64::from_bits((u64::MAX >> 12) | 1.0f64.to_bits()) - 1.0;
        let mut scale = (high - low) / max_unit;
        assert!(
            scale.is_finite(),
            "Draw::uniform_inclusive: range is not finite"
        );
        // Shrink the scale by ulps until the largest draw does not pass `high`.
        while scale * max_unit + low > high {
            scale = f64::from_bits(scale.to_bits() - 1);
        }
        f64::unit_from_mantissa(self) * scale + low
    }

    /// Uniform integer in the closed `range`, without bias (widening multiply with rejection).
    fn integer(&mut self, range: RangeInclusive<usize>) -> usize {
        let (low, high) = (*range.start(), *range.end());
        assert!(low <= high, "Draw::integer: empty range");
        let span = (high - low).wrapping_add(1) as u64;
        if span == 0 {
            return self.next_u64() as usize;
        }
        let zone = (span << span.leading_zeros()).wrapping_sub(1);
        loop {
            let product = self.next_u64() as u128 * span as u128;
            if product as u64 <= zone {
                return low + (product >> 64) as usize;
            }
        }
    }

    /// Uniform index into a collection of `len` items. Panics when `len` is 0.
    fn index(&mut self, len: usize) -> usize {
        assert!(len > 0, "Draw::index: no items");
        self.integer(0..=len - 1)
    }

    /// An index drawn in proportion to weights whose [`running_sums`] are `running` (one
    /// `unit_f64`, scaled to the total and searched). Panics when `running` is empty.
    fn by_weight(&mut self, running: &[f64]) -> usize {
        let total = *running.last().expect("Draw::by_weight: no weights");
        let u = self.unit_f64() * total;
        running.partition_point(|&c| c <= u).min(running.len() - 1)
    }
}

/// The running sums of `weights`, in order: what [`Draw::by_weight`] draws from.
pub fn running_sums(weights: impl IntoIterator<Item = f64>) -> Vec<f64> {
    weights
        .into_iter()
        .scan(0.0, |acc, w| {
            *acc += w;
            Some(*acc)
        })
        .collect()
}

impl<R: Rng + ?Sized> Draw for R {}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::{Pcg32, Pcg64};

    /// Bits of the first draws of each kind from `Pcg64::seed_from_u64(2018)`, as sylva's forests
    /// were generated before this module existed (recorded with rand 0.8 / rand_pcg 0.3). A change
    /// here changes every seeded forest.
    #[test]
    fn forest_draws_match_the_recorded_stream() {
        let mut rng = Pcg64::seed_from_u64(2018);
        let got: Vec<u64> = vec![
            rng.next_u64(),
            rng.unit_f64().to_bits(),
            rng.uniform(0.0..360.0f64).to_bits(),
            rng.uniform(-0.25..0.25f64).to_bits(),
            rng.uniform_inclusive(-1.0..=1.0).to_bits(),
            rng.uniform_inclusive(0.85..=1.15).to_bits(),
            rng.integer(3..=5) as u64,
            rng.integer(110..=140) as u64,
            rng.index(7) as u64,
            rng.uniform(-0.5..0.5f32).to_bits() as u64,
        ];
        assert_eq!(got, RECORDED_PCG64);
    }

    /// The reference path tracer's draws from a PCG32 stream (recorded as above).
    #[test]
    fn path_tracer_draws_match_the_recorded_stream() {
        let mut rng = Pcg32::new(0x853c_49e6_748f_ea9b, 0xda3e_39cb_94b9_5bdb);
        let got: Vec<u64> = vec![
            rng.next_u32() as u64,
            rng.unit_f32().to_bits() as u64,
            rng.unit_f32().to_bits() as u64,
            rng.uniform(0.0..1.0f32).to_bits() as u64,
        ];
        assert_eq!(got, RECORDED_PCG32);
    }

    #[test]
    fn draws_stay_in_their_ranges_and_cover_them() {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut seen = [false; 3];
        for _ in 0..10_000 {
            let u = rng.unit_f64();
            assert!((0.0..1.0).contains(&u));
            let f = rng.unit_f32();
            assert!((0.0..1.0).contains(&f));
            let r = rng.uniform(2.0..3.0f64);
            assert!((2.0..3.0).contains(&r));
            let c = rng.uniform_inclusive(-1.0..=1.0);
            assert!((-1.0..=1.0).contains(&c));
            let i = rng.integer(3..=5);
            seen[i - 3] = true;
        }
        assert_eq!(seen, [true; 3]);
        // A degenerate closed range gives its one value.
        assert_eq!(rng.uniform_inclusive(4.0..=4.0), 4.0);
        assert_eq!(rng.integer(9..=9), 9);
    }

    const RECORDED_PCG64: [u64; 10] = [
        12633755292154497012,
        4601580870867580642,
        4639397304745855991,
        13818815901886154496,
        4590705778553161296,
        4606073987989518308,
        3,
        116,
        6,
        3198947736,
    ];
    const RECORDED_PCG32: [u64; 4] = [465482994, 1063792265, 1053833722, 1063260066];
}
