//! The path tracer's sample streams (docs/reference.md "Sampling").
//!
//! Each pixel draws its samples from its own stream, so an image depends on the seed, the sample
//! count and the sampler alone (not on the threads). The path asks for its numbers by *event*
//! (the pixel jitter, each vertex's sky light sample, BSDF sample and Russian roulette), up to
//! four numbers per event:
//!
//! - [`SamplerKind::Sobol`] (the default): each event is one 4-dimensional Owen-scrambled Sobol
//!   point (Burley 2020, "Practical Hash-based Owen Scrambling", the `sobol_burley` crate), the
//!   sample's index being the point's index. The pixel's `spp` points of one event are
//!   stratified together (each 4-D set is scrambled by its own seed: the sets are padded, not one
//!   high-dimensional Sobol sequence, as Burley recommends), and every pixel and event gets its
//!   own scramble, so errors stay noise rather than structure. Different seeds are independent
//!   randomisations: the seed-to-seed difference of two images measures the error honestly.
//!   Indices past 2¹⁶ (the crate's longest sequence) start a new, independently scrambled block.
//! - [`SamplerKind::Independent`]: independent uniform numbers from a PCG32 stream per pixel, in
//!   the order earlier versions drew them (the same seed gives the same image as they did).

use crate::random::Draw;
use rand_pcg::Pcg32;

/// Which numbers the path tracer draws (`sylva reference --sampler`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SamplerKind {
    /// Owen-scrambled Sobol points, one 4-D set per event (stratified across a pixel's samples).
    #[default]
    Sobol,
    /// Independent uniform numbers (PCG32), the sampler of earlier versions.
    Independent,
}

impl SamplerKind {
    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Sobol => "sobol",
            SamplerKind::Independent => "independent",
        }
    }
}

/// Longest Sobol sequence `sobol_burley` scrambles: later indices start a new block.
const SOBOL_BLOCK: u32 = 1 << 16;

/// The stream of one pixel: [`PixelSampler::start`] each sample, then one `event_*` call per
/// event of the path.
pub struct PixelSampler {
    kind: SamplerKind,
    /// The pixel's key (seed, spp and pixel hashed together).
    key: u64,
    rng: Pcg32,
    /// The current sample's index and its next event.
    index: u32,
    event: u32,
}

impl PixelSampler {
    pub fn new(kind: SamplerKind, seed: u64, spp: u32, pixel: u64) -> PixelSampler {
        let a = splitmix64(splitmix64(seed ^ 0x5851_f42d_4c95_7f2d) ^ spp as u64);
        let key = splitmix64(a ^ pixel.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        PixelSampler {
            kind,
            key,
            rng: Pcg32::new(key, splitmix64(key ^ pixel) | 1),
            index: 0,
            event: 0,
        }
    }

    /// Begins sample `index` of the pixel (0, 1, 2, … in turn).
    pub fn start(&mut self, index: u32) {
        self.index = index;
        self.event = 0;
    }

    /// The next event's point in `[0, 1)⁴`; an event that needs `k < 4` numbers uses the first
    /// `k` (the independent stream draws only those: see `event1` … `event3`).
    fn point(&mut self) -> [f32; 4] {
        let block = self.index / SOBOL_BLOCK;
        let scramble = splitmix64(
            self.key
                ^ ((self.event as u64) << 32 | block as u64).wrapping_mul(0xd1b5_4a32_d192_ed03),
        );
        self.event += 1;
        sobol_burley::sample_4d(self.index % SOBOL_BLOCK, 0, (scramble >> 32) as u32)
    }

    pub fn event1(&mut self) -> f32 {
        match self.kind {
            SamplerKind::Sobol => self.point()[0],
            SamplerKind::Independent => self.rng.unit_f32(),
        }
    }

    pub fn event2(&mut self) -> [f32; 2] {
        match self.kind {
            SamplerKind::Sobol => {
                let p = self.point();
                [p[0], p[1]]
            }
            SamplerKind::Independent => [self.rng.unit_f32(), self.rng.unit_f32()],
        }
    }

    pub fn event3(&mut self) -> [f32; 3] {
        match self.kind {
            SamplerKind::Sobol => {
                let p = self.point();
                [p[0], p[1], p[2]]
            }
            SamplerKind::Independent => [
                self.rng.unit_f32(),
                self.rng.unit_f32(),
                self.rng.unit_f32(),
            ],
        }
    }
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// The independent stream is the one earlier versions drew: PCG32 seeded from
    /// `(seed, spp, pixel)`, numbers in the order the path asks for them.
    #[test]
    fn the_independent_stream_is_the_earlier_one() {
        let key = |seed: u64, spp: u32, pixel: u64| {
            let a = splitmix64(splitmix64(seed ^ 0x5851_f42d_4c95_7f2d) ^ spp as u64);
            let b = splitmix64(a ^ pixel.wrapping_mul(0x9e37_79b9_7f4a_7c15));
            Pcg32::new(b, splitmix64(b ^ pixel) | 1)
        };
        let mut old = key(3, 16, 77);
        let mut s = PixelSampler::new(SamplerKind::Independent, 3, 16, 77);
        s.start(0);
        let got = [s.event2().to_vec(), s.event3().to_vec(), vec![s.event1()]].concat();
        let want: Vec<f32> = (0..6).map(|_| old.unit_f32()).collect();
        assert_eq!(got, want);
        // (and the generator is the same one further on)
        assert_eq!(s.rng.next_u32(), old.next_u32());
    }

    /// Sobol points: in [0, 1), the same for the same pixel, sample and event, different across
    /// pixels, events and seeds; a pixel's points of one event are stratified (each of 16 samples
    /// in its own sixteenth of every axis, Sobol's (0, m, 2)-net property in the first two
    /// dimensions: one point in every elementary interval of a 4 × 4 grid).
    #[test]
    fn sobol_points_are_deterministic_decorrelated_and_stratified() {
        let points = |seed: u64, pixel: u64, event: u32| -> Vec<[f32; 2]> {
            let mut s = PixelSampler::new(SamplerKind::Sobol, seed, 16, pixel);
            (0..16)
                .map(|i| {
                    s.start(i);
                    for _ in 0..event {
                        s.event1();
                    }
                    s.event2()
                })
                .collect()
        };
        let a = points(1, 5, 0);
        assert_eq!(a, points(1, 5, 0));
        assert_ne!(a, points(1, 6, 0), "another pixel");
        assert_ne!(a, points(1, 5, 1), "another event");
        assert_ne!(a, points(2, 5, 0), "another seed");
        for pts in [a, points(1, 5, 3), points(9, 1234, 7)] {
            assert!(pts.iter().flatten().all(|&u| (0.0..1.0).contains(&u)));
            for axis in 0..2 {
                let mut bins = [0; 16];
                for p in &pts {
                    bins[(p[axis] * 16.0) as usize] += 1;
                }
                assert_eq!(bins, [1; 16], "axis {axis}: one sample per sixteenth");
            }
            let mut cells = [0; 16];
            for p in &pts {
                cells[(p[0] * 4.0) as usize * 4 + (p[1] * 4.0) as usize] += 1;
            }
            assert_eq!(cells, [1; 16], "one sample per cell of the 4 × 4 grid");
        }
    }

    /// Past 2¹⁶ samples the points go on (a new scramble), still in [0, 1) and not repeating the
    /// first block.
    #[test]
    fn sobol_indices_past_the_crates_sequence_start_a_new_block() {
        let mut s = PixelSampler::new(SamplerKind::Sobol, 0, 1 << 17, 3);
        s.start(5);
        let first = s.event3();
        s.start(5 + SOBOL_BLOCK);
        let again = s.event3();
        assert_ne!(first, again);
        assert!(again.iter().all(|&u| (0.0..1.0).contains(&u)));
    }
}
