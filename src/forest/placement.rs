//! Where the trees stand: the scene's explicit trees, then a seeded random forest.
//!
//! The random forest (`[forest]`) is laid out by dart throwing: candidate positions are drawn
//! uniformly in the rectangle `area` centred on the origin (`x ∈ ±area[0]/2`, `z ∈ ±area[1]/2`,
//! `y = 0`) and kept only if no tree already standing — explicit or generated — is closer than
//! `min_spacing`. Distances are measured horizontally (in the XZ plane), as between trunks. Each
//! kept tree then draws its species uniformly from `forest.species`, a rotation about Y uniform in
//! `[0°, 360°)` and a uniform scale in `[0.85, 1.15]`. Everything comes from one `Pcg64` seeded
//! with `forest.seed`, so a scene always gives the same forest.

use super::ForestError;
use crate::random::Draw;
use crate::scene::Scene;
use glam::DVec3;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use std::collections::HashMap;

/// One tree to instance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Placement {
    /// Index into `Scene::species`.
    pub species: usize,
    /// World position of the trunk base.
    pub position: DVec3,
    /// Rotation about +Y, degrees.
    pub rotation_deg: f64,
    /// Uniform scale.
    pub scale: f64,
}

/// Attempts per requested tree before dart throwing gives up.
const ATTEMPTS_PER_TREE: u64 = 1000;
/// Dart throwing also gives up after this many failures in a row (the area is full).
const MAX_CONSECUTIVE_FAILURES: u64 = 200_000;
/// Range of the random per-tree scale.
const SCALE_RANGE: std::ops::RangeInclusive<f64> = 0.85..=1.15;

/// All trees of the scene: `scene.trees` in order, then the random `scene.forest`, if any.
///
/// Fails (key `forest.min_spacing`) when the requested count does not fit in the area at the
/// requested spacing within `1000 · count` attempts, and (keys `trees` / `forest.species`) on
/// species indices the validator should have rejected, rather than panicking later.
pub(super) fn place(scene: &Scene) -> Result<Vec<Placement>, ForestError> {
    let err = |key: &str, message: String| ForestError::Scene {
        file: scene.source.clone(),
        key: key.into(),
        message,
    };
    let n_species = scene.species.len();
    let mut out = Vec::with_capacity(
        scene.trees.len() + scene.forest.as_ref().map_or(0, |f| f.count as usize),
    );
    for (i, t) in scene.trees.iter().enumerate() {
        if t.species >= n_species {
            return Err(err(
                "trees",
                format!(
                    "tree {i} uses species {} but the scene has {n_species} species",
                    t.species
                ),
            ));
        }
        out.push(Placement {
            species: t.species,
            position: t.position,
            rotation_deg: t.rotation_deg,
            scale: t.scale,
        });
    }

    let Some(forest) = &scene.forest else {
        return Ok(out);
    };
    if forest.count == 0 {
        return Ok(out);
    }
    if forest.species.is_empty() {
        return Err(err(
            "forest.species",
            format!(
                "{} trees requested but no species to draw from",
                forest.count
            ),
        ));
    }
    if let Some(&bad) = forest.species.iter().find(|&&s| s >= n_species) {
        return Err(err(
            "forest.species",
            format!("species index {bad} but the scene has {n_species} species"),
        ));
    }

    let mut rng = Pcg64::seed_from_u64(forest.seed);
    let [width, depth] = forest.area;
    let spacing = forest.min_spacing;
    let mut grid = Grid::new(spacing);
    for p in &out {
        grid.insert(p.position);
    }
    let max_attempts = ATTEMPTS_PER_TREE * forest.count as u64;
    let mut attempts = 0u64;
    let mut failures_in_a_row = 0u64;
    let mut placed = 0u32;
    while placed < forest.count {
        if attempts >= max_attempts || failures_in_a_row >= MAX_CONSECUTIVE_FAILURES {
            return Err(err(
                "forest.min_spacing",
                format!(
                    "only {placed} of {} trees fit in the {width} × {depth} m area with at least \
                     {spacing} m between trees (gave up after {attempts} attempts); lower \
                     `forest.min_spacing` or `forest.count`, or enlarge `forest.area`",
                    forest.count
                ),
            ));
        }
        attempts += 1;
        let x = (rng.unit_f64() - 0.5) * width;
        let z = (rng.unit_f64() - 0.5) * depth;
        let position = DVec3::new(x, 0.0, z);
        if !grid.is_free(position) {
            failures_in_a_row += 1;
            continue;
        }
        failures_in_a_row = 0;
        grid.insert(position);
        let species = forest.species[rng.index(forest.species.len())];
        let rotation_deg = rng.uniform(0.0..360.0);
        let scale = rng.uniform_inclusive(SCALE_RANGE);
        out.push(Placement {
            species,
            position,
            rotation_deg,
            scale,
        });
        placed += 1;
    }
    Ok(out)
}

/// Uniform hash grid over XZ with cells `min_spacing` wide: a point conflicts only with points in
/// its own or the eight neighbouring cells.
struct Grid {
    spacing: f64,
    cells: HashMap<(i64, i64), Vec<DVec3>>,
}

impl Grid {
    fn new(spacing: f64) -> Grid {
        Grid {
            spacing,
            cells: HashMap::new(),
        }
    }

    fn cell(&self, p: DVec3) -> (i64, i64) {
        // `as` saturates, so far-away or huge coordinates stay well defined.
        (
            (p.x / self.spacing).floor() as i64,
            (p.z / self.spacing).floor() as i64,
        )
    }

    fn insert(&mut self, p: DVec3) {
        if self.spacing > 0.0 {
            let c = self.cell(p);
            self.cells.entry(c).or_default().push(p);
        }
    }

    /// True when no stored point is closer than `spacing` (horizontally) to `p`.
    fn is_free(&self, p: DVec3) -> bool {
        if self.spacing.is_nan() || self.spacing <= 0.0 {
            return true;
        }
        let (cx, cz) = self.cell(p);
        let s2 = self.spacing * self.spacing;
        for dx in -1..=1i64 {
            for dz in -1..=1i64 {
                let key = (cx.saturating_add(dx), cz.saturating_add(dz));
                if let Some(points) = self.cells.get(&key) {
                    if points.iter().any(|q| {
                        let (ex, ez) = (q.x - p.x, q.z - p.z);
                        ex * ex + ez * ez < s2
                    }) {
                        return false;
                    }
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{ForestSpec, TreeInstance};

    /// The default scene with its forest and trees replaced.
    fn scene(trees: Vec<TreeInstance>, forest: Option<ForestSpec>) -> Scene {
        let mut s = Scene::default_forest(&[]).expect("default scene");
        assert!(s.species.len() >= 2);
        s.trees = trees;
        s.forest = forest;
        s
    }

    fn spec(count: u32, area: [f64; 2], seed: u64, min_spacing: f64) -> ForestSpec {
        ForestSpec {
            species: vec![0, 1],
            count,
            area,
            seed,
            min_spacing,
        }
    }

    fn horizontal(a: DVec3, b: DVec3) -> f64 {
        DVec3::new(a.x - b.x, 0.0, a.z - b.z).length()
    }

    #[test]
    fn deterministic_and_seeded() {
        let a = place(&scene(vec![], Some(spec(50, [40.0, 30.0], 7, 2.0)))).unwrap();
        let b = place(&scene(vec![], Some(spec(50, [40.0, 30.0], 7, 2.0)))).unwrap();
        let c = place(&scene(vec![], Some(spec(50, [40.0, 30.0], 8, 2.0)))).unwrap();
        assert_eq!(a.len(), 50);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn ranges_and_spacing() {
        let explicit = vec![
            TreeInstance {
                species: 1,
                position: DVec3::new(0.0, 0.0, 0.0),
                rotation_deg: 10.0,
                scale: 2.0,
            },
            TreeInstance {
                species: 0,
                position: DVec3::new(3.0, 0.5, -2.0),
                rotation_deg: 20.0,
                scale: 1.0,
            },
        ];
        let p = place(&scene(
            explicit.clone(),
            Some(spec(200, [60.0, 40.0], 3, 2.5)),
        ))
        .unwrap();
        assert_eq!(p.len(), 202);
        // Explicit trees first, unchanged.
        for (t, q) in explicit.iter().zip(&p) {
            assert_eq!(
                (t.species, t.position, t.rotation_deg, t.scale),
                (q.species, q.position, q.rotation_deg, q.scale)
            );
        }
        let mut seen = [false; 2];
        for q in &p[2..] {
            assert!(q.position.x.abs() <= 30.0 && q.position.z.abs() <= 20.0);
            assert_eq!(q.position.y, 0.0);
            assert!((0.0..360.0).contains(&q.rotation_deg));
            assert!((0.85..=1.15).contains(&q.scale));
            seen[q.species] = true;
        }
        assert_eq!(seen, [true, true]);
        for (i, a) in p.iter().enumerate() {
            // (Explicit pairs are the user's choice; here they are far enough apart anyway.)
            for b in &p[i + 1..] {
                assert!(horizontal(a.position, b.position) >= 2.5);
            }
        }
    }

    #[test]
    fn zero_spacing_and_no_forest() {
        let p = place(&scene(vec![], Some(spec(1000, [1.0, 1.0], 1, 0.0)))).unwrap();
        assert_eq!(p.len(), 1000);
        assert!(place(&scene(vec![], None)).unwrap().is_empty());
        assert!(place(&scene(vec![], Some(spec(0, [1.0, 1.0], 1, 5.0))))
            .unwrap()
            .is_empty());
    }

    #[test]
    fn too_crowded_is_an_error() {
        // At most a handful of trees 4 m apart fit in a 10 × 10 m square.
        let s = scene(vec![], Some(spec(40, [10.0, 10.0], 1, 4.0)));
        match place(&s) {
            Err(ForestError::Scene { file, key, message }) => {
                assert_eq!(file, s.source);
                assert_eq!(key, "forest.min_spacing");
                assert!(message.contains("of 40 trees fit"), "{message}");
            }
            other => panic!("expected an error, got {other:?}"),
        }
    }

    #[test]
    fn bad_species_is_an_error_not_a_panic() {
        let mut f = spec(5, [50.0, 50.0], 1, 1.0);
        f.species = vec![99];
        assert!(matches!(
            place(&scene(vec![], Some(f))),
            Err(ForestError::Scene { key, .. }) if key == "forest.species"
        ));
        let t = TreeInstance {
            species: 99,
            position: DVec3::ZERO,
            rotation_deg: 0.0,
            scale: 1.0,
        };
        assert!(matches!(
            place(&scene(vec![t], None)),
            Err(ForestError::Scene { key, .. }) if key == "trees"
        ));
    }
}
