//! `sylva export [SCENE] --out DIR`: the `sylva-export/1` folder (docs/export.md).

use crate::forest::Forest;
use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Print one JSON object with the figures (triangles, leaf area).
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: ExportArgs) -> Result<()> {
    let scene = a.scene.load()?;
    let forest = Forest::build(&scene)?;
    super::print_warnings(&forest.warnings);
    let f = crate::export::export(&scene, &forest, &a.out)?;
    if a.json {
        out!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({"command": "export", "out": a.out.display().to_string(), "figures": f})
            )?
        );
    } else {
        progress!(
            "{}: {} triangles ({} leaf), leaf area {:.2} m²",
            a.out.display(),
            f.triangles,
            f.leaf_triangles,
            f.leaf_area
        );
    }
    Ok(())
}
