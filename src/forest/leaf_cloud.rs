//! Species from leaf-cloud files (docs/scene.md `species.leaf_cloud`): the canopy format of the
//! radiative-transfer community (RAMI scenes, Eradiate), one disc-shaped leaf per line,
//!
//! ```text
//! radius x y z nx ny nz
//! ```
//!
//! in metres (before `species.scale`), the normal being the leaf's front face (it need not be of
//! unit length). Blank lines and lines starting with `#` are skipped. RAMI's files are Z up:
//! `species.up = "z"` turns them to sylva's Y up, `(x, y, z) → (x, z, −y)` (as for OBJ files).
//!
//! Each disc becomes a flat regular polygon of [`DISC_SIDES`] sides in the disc's plane, centred
//! on it, whose area is the disc's `π r²` exactly (its circumradius is a little larger than `r`):
//! the rasteriser, the path tracer and the exchange (whose element is the disc: centre, normal,
//! area `π r²`) all see the same leaf area. A leaf cloud has no bark. Never panics on bad input:
//! every problem is a [`ForestError::LeafCloud`] naming the file and the line.

use super::{ForestError, LocalLeaf, SpeciesGeometry, Vertex};
use crate::scene::UpAxis;
use glam::DVec3;
use std::f64::consts::PI;
use std::path::Path;

/// Sides of the polygon a disc leaf is drawn as.
pub const DISC_SIDES: usize = 12;

/// Circumradius of the regular [`DISC_SIDES`]-gon whose area is that of a disc of radius `r`:
/// `n/2 · R² · sin(2π/n) = π r²`.
pub fn polygon_radius(r: f64) -> f64 {
    let n = DISC_SIDES as f64;
    r * (2.0 * PI / (n * (2.0 * PI / n).sin())).sqrt()
}

/// Loads a leaf-cloud species (see the module documentation).
pub fn load(path: &Path, scale: f64, up: UpAxis) -> Result<SpeciesGeometry, ForestError> {
    let file = path.display().to_string();
    let fail = |message: String| ForestError::LeafCloud {
        file: file.clone(),
        message,
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(fail(format!("scale {scale} must be positive and finite")));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| fail(format!("cannot read the leaf-cloud file: {e}")))?;
    let mut geo = SpeciesGeometry::default();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = |message: String| fail(format!("line {}: {message}", k + 1));
        let values: Vec<f64> = line
            .split_whitespace()
            .map(|w| {
                w.parse::<f64>()
                    .map_err(|_| at(format!("`{w}` is not a number")))
            })
            .collect::<Result<_, _>>()?;
        let [r, x, y, z, nx, ny, nz] = values[..] else {
            return Err(at(format!(
                "{} values; a leaf is `radius x y z nx ny nz` (7)",
                values.len()
            )));
        };
        if !values.iter().all(|v| v.is_finite()) {
            return Err(at("a value is not finite".into()));
        }
        if r <= 0.0 {
            return Err(at(format!("radius {r} must be > 0")));
        }
        let Some(normal) = up.to_y_up(DVec3::new(nx, ny, nz)).try_normalize() else {
            return Err(at("the normal (0, 0, 0) has no direction".into()));
        };
        let centre = up.to_y_up(DVec3::new(x, y, z)) * scale;
        let radius = r * scale;
        if !(centre.is_finite() && radius.is_finite() && (PI * radius * radius) > 0.0) {
            return Err(at(format!("not finite once scaled by {scale}")));
        }
        add_disc(&mut geo, centre, normal, radius);
    }
    if geo.leaves.is_empty() {
        return Err(fail(
            "no leaves: the file has no `radius x y z nx ny nz` line".into(),
        ));
    }
    // Discs are opaque.
    geo.leaf_alpha = vec![super::AlphaRun {
        indices: 0..geo.leaf_indices.len() as u32,
        texture: None,
    }];
    Ok(geo)
}

/// One disc leaf as a fan of [`DISC_SIDES`] triangles around its centre, counter-clockwise seen
/// from its front (the side `normal` points to).
fn add_disc(geo: &mut SpeciesGeometry, centre: DVec3, normal: DVec3, radius: f64) {
    let leaf = geo.leaves.len() as u32;
    let (u, v) = normal.any_orthonormal_pair();
    let big = polygon_radius(radius);
    let n = normal.as_vec3();
    let vertex = |p: DVec3| Vertex {
        position: p.as_vec3().to_array(),
        leaf,
        normal: n.to_array(),
        uv: [0.0, 0.0],
    };
    let first = geo.vertices.len() as u32;
    geo.vertices.push(vertex(centre));
    for k in 0..DISC_SIDES {
        let a = 2.0 * PI * k as f64 / DISC_SIDES as f64;
        geo.vertices
            .push(vertex(centre + (u * a.cos() + v * a.sin()) * big));
    }
    for k in 0..DISC_SIDES as u32 {
        let next = (k + 1) % DISC_SIDES as u32;
        geo.leaf_indices
            .extend([first, first + 1 + k, first + 1 + next]);
    }
    geo.leaves.push(LocalLeaf {
        centre: centre.as_vec3(),
        normal: n,
        area: (PI * radius * radius) as f32,
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn write(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("sylva-leaf-cloud-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// Each disc is a polygon of the disc's area in the disc's plane, facing its normal.
    #[test]
    fn discs_become_polygons_of_their_area_facing_their_normal() {
        let p = write(
            "two.txt",
            "# r x y z nx ny nz\n0.1 1 2 3 0 0 2\n\n0.05 -1 0.5 0 1 1 0\n",
        );
        let g = load(&p, 1.0, UpAxis::Y).unwrap();
        assert_eq!(g.leaves.len(), 2);
        assert!(g.bark_indices.is_empty());
        for (l, (r, c, n)) in g.leaves.iter().zip([
            (0.1, Vec3::new(1.0, 2.0, 3.0), Vec3::Z),
            (
                0.05,
                Vec3::new(-1.0, 0.5, 0.0),
                Vec3::new(1.0, 1.0, 0.0).normalize(),
            ),
        ]) {
            assert!((l.area - std::f32::consts::PI * r * r).abs() < 1e-7);
            assert!(l.centre.distance(c) < 1e-6 && l.normal.distance(n) < 1e-6);
        }
        // The drawn triangles: their summed area is the disc's, each faces the normal.
        for (leaf, want) in g.leaves.iter().enumerate() {
            let mut area = 0.0f64;
            for t in g.leaf_indices.chunks_exact(3) {
                let v = [t[0], t[1], t[2]].map(|i| g.vertices[i as usize]);
                if v[0].leaf != leaf as u32 {
                    continue;
                }
                let p = v.map(|v| Vec3::from(v.position).as_dvec3());
                let cross = (p[1] - p[0]).cross(p[2] - p[0]);
                assert!(cross.normalize().as_vec3().distance(want.normal) < 1e-4);
                area += 0.5 * cross.length();
                for q in p {
                    let off = (q - want.centre.as_dvec3()).dot(want.normal.as_dvec3());
                    assert!(off.abs() < 1e-6, "a vertex off the disc's plane");
                }
            }
            assert!((area - want.area as f64).abs() < 1e-6 * want.area as f64 + 1e-9);
        }
    }

    /// RAMI's Z-up files: the same leaves once turned, scaled.
    #[test]
    fn z_up_clouds_are_turned_and_scaled() {
        let p = write("zup.txt", "0.1 1 2 3 0 0 1\n");
        let g = load(&p, 2.0, UpAxis::Z).unwrap();
        let l = g.leaves[0];
        assert!(
            l.centre.distance(Vec3::new(2.0, 6.0, -4.0)) < 1e-6,
            "{:?}",
            l.centre
        );
        assert!(l.normal.distance(Vec3::Y) < 1e-6);
        assert!((l.area - std::f32::consts::PI * 0.04).abs() < 1e-6);
    }

    #[test]
    fn bad_lines_are_errors_naming_the_file_and_line() {
        for (name, text, says) in [
            ("few.txt", "0.1 1 2 3 0 0\n", "line 1: 6 values"),
            (
                "word.txt",
                "# ok\n0.1 1 2 x 0 0 1\n",
                "line 2: `x` is not a number",
            ),
            ("radius.txt", "0 1 2 3 0 0 1\n", "radius 0 must be > 0"),
            ("normal.txt", "0.1 1 2 3 0 0 0\n", "no direction"),
            ("nan.txt", "0.1 nan 2 3 0 0 1\n", "not finite"),
            ("empty.txt", "# nothing\n\n", "no leaves"),
        ] {
            let p = write(name, text);
            let e = load(&p, 1.0, UpAxis::Y).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(says), "{name}: {e}");
        }
        let e = load(Path::new("/nonexistent/cloud.txt"), 1.0, UpAxis::Y)
            .unwrap_err()
            .to_string();
        assert!(e.contains("cloud.txt") && e.contains("cannot read"), "{e}");
        assert!(load(&write("s.txt", "0.1 0 0 0 0 1 0\n"), f64::NAN, UpAxis::Y).is_err());
    }

    #[test]
    fn the_polygon_has_the_discs_area() {
        let n = DISC_SIDES as f64;
        let r = 0.3;
        let big = polygon_radius(r);
        assert!((0.5 * n * big * big * (2.0 * PI / n).sin() - PI * r * r).abs() < 1e-12);
        assert!(big > r && big < 1.05 * r);
    }
}
