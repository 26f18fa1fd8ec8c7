//! Coverage sampling patterns at equal sample counts (docs/performance.md "What the
//! equal-quality ratio is made of", `tools/sample_patterns.sh`).
//!
//! Reads `BIG.exr`, a render at `k` times the image's width and height with one sample per pixel
//! (so each image pixel holds a `k × k` grid of the approximation's samples), and writes one
//! image per pattern into `OUT`, each pixel the mean of the pattern's samples: the regular
//! `n × n` grids that `render.supersample = n` takes (n = 4, 8, 16), and rank-1 lattices of 16
//! and 64 points, which put every sample in a row and a column of its own.
//!
//! Usage: `cargo run --release --example sample_patterns -- BIG.exr K OUT`

use std::path::Path;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(args.len() == 4, "usage: sample_patterns BIG.exr K OUT");
    let (bw, bh, big) = sylva::metrics::read_exr(Path::new(&args[1]))?;
    let k: u32 = args[2].parse()?;
    anyhow::ensure!(
        k == 16,
        "the patterns are laid on a 16 × 16 grid of samples"
    );
    anyhow::ensure!(
        bw % k == 0 && bh % k == 0,
        "{bw} × {bh} is not a multiple of {k}"
    );
    let (w, h) = (bw / k, bh / k);
    let grid = |n: u32| -> Vec<(u32, u32)> {
        let s = k / n;
        (0..n)
            .flat_map(|j| (0..n).map(move |i| (i * s + s / 2, j * s + s / 2)))
            .collect()
    };
    // Rank-1 lattices: point i at (i, g·i mod 16); the 64-point one adds the three shifts of
    // its rows by 4.
    let lattice16 = |g: u32| -> Vec<(u32, u32)> { (0..16).map(|i| (i, (g * i) % 16)).collect() };
    let lattice64 = |g: u32| -> Vec<(u32, u32)> {
        (0..16)
            .flat_map(|i| (0..4).map(move |m| (i, (g * i + 4 * m) % 16)))
            .collect()
    };
    let patterns: Vec<(String, Vec<(u32, u32)>)> = vec![
        ("grid-4x4".into(), grid(4)),
        ("lattice-16-g5".into(), lattice16(5)),
        ("lattice-16-g7".into(), lattice16(7)),
        ("grid-8x8".into(), grid(8)),
        ("lattice-64-g5".into(), lattice64(5)),
        ("lattice-64-g7".into(), lattice64(7)),
        ("grid-16x16".into(), grid(16)),
    ];
    let out = Path::new(&args[3]);
    std::fs::create_dir_all(out)?;
    for (name, p) in &patterns {
        let img: Vec<glam::Vec3> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                p.iter()
                    .map(|&(u, v)| big[((y * k + v) * bw + x * k + u) as usize])
                    .sum::<glam::Vec3>()
                    / p.len() as f32
            })
            .collect();
        sylva::image_files::write_exr(&out.join(format!("{name}.exr")), w, h, &img)?;
        println!("{name} {}", p.len());
    }
    Ok(())
}
