//! `sylva export [SCENE] --out DIR`: the `sylva-export/1` folder (docs/export.md);
//! `sylva export-tree [SCENE] --species NAME --out DIR`: a species as a card tree asset
//! (docs/assets.md "Card trees from sylva").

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

/// Which up axis the written OBJ uses.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpArg {
    Y,
    Z,
}

#[derive(clap::Args, Debug)]
pub struct ExportTreeArgs {
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// The species to write (its `name` in the scene); it must be procedural.
    #[arg(long)]
    pub species: String,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Leaves per card side: each card carries N × N leaves.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=16))]
    pub cards: u32,
    /// The OBJ's up axis (glTF is Y up by its specification).
    #[arg(long, value_enum, default_value = "y")]
    pub up: UpArg,
    /// Write only the OBJ + MTL, or only the glTF (default: both).
    #[arg(long, value_parser = ["obj", "gltf"])]
    pub only: Option<String>,
    /// Print one JSON object with the figures (cards, leaf area, files).
    #[arg(long)]
    pub json: bool,
}

pub fn run_tree(a: ExportTreeArgs) -> Result<()> {
    let scene = a.scene.load()?;
    let Some(species) = scene.species.iter().position(|s| s.name == a.species) else {
        let names: Vec<&str> = scene.species.iter().map(|s| s.name.as_str()).collect();
        anyhow::bail!(
            "{}: no species `{}` (the scene has: {})",
            scene.source,
            a.species,
            names.join(", ")
        );
    };
    if !matches!(
        scene.species[species].source,
        crate::scene::SpeciesSource::Procedural { .. }
    ) {
        anyhow::bail!(
            "{}: species `{}` is not procedural: export-tree writes the generator's trees",
            scene.source,
            a.species
        );
    }
    let forest = Forest::build(&scene)?;
    super::print_warnings(&forest.warnings);
    let formats = crate::export::tree::TreeFormats {
        obj: a.only.as_deref() != Some("gltf"),
        gltf: a.only.as_deref() != Some("obj"),
    };
    let up = match a.up {
        UpArg::Y => crate::scene::UpAxis::Y,
        UpArg::Z => crate::scene::UpAxis::Z,
    };
    let f = crate::export::tree::write_tree(
        &forest,
        species,
        &a.species,
        a.cards,
        up,
        formats,
        scene.species[species].bark_albedo,
        &a.out,
    )?;
    if a.json {
        out!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({"command": "export-tree", "out": a.out.display().to_string(), "figures": f})
            )?
        );
    } else {
        progress!(
            "{}: {} cards of {} leaves, leaf area {:.2} m², {} bark triangles; {}",
            a.out.display(),
            f.cards,
            f.leaves_per_card,
            f.leaf_area,
            f.bark_triangles,
            f.files.join(", ")
        );
    }
    Ok(())
}
