//! The scene file as written (DESIGN §5): serde structs that mirror the TOML one to one.
//! Every table rejects unknown keys; validation and defaults live in `scene::validate`.

use serde::Deserialize;

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub camera: Option<CameraFile>,
    pub sun: Option<SunFile>,
    pub sky: Option<SkyFile>,
    pub ground: Option<GroundFile>,
    #[serde(default)]
    pub species: Vec<SpeciesFile>,
    #[serde(default)]
    pub tree: Vec<TreeFile>,
    pub forest: Option<ForestFile>,
    pub indirect: Option<IndirectFile>,
    pub render: Option<RenderFile>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CameraFile {
    pub eye: Option<[f64; 3]>,
    pub target: Option<[f64; 3]>,
    pub up: Option<[f64; 3]>,
    pub vfov_deg: Option<f64>,
    pub width: Option<i64>,
    pub height: Option<i64>,
    pub exposure: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SunFile {
    pub elevation_deg: Option<f64>,
    pub azimuth_deg: Option<f64>,
    pub irradiance: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SkyFile {
    pub model: Option<String>,
    pub turbidity: Option<f64>,
    pub radiance: Option<[f64; 3]>,
    pub file: Option<String>,
    pub scale: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GroundFile {
    pub size: Option<f64>,
    pub albedo: Option<[f64; 3]>,
    pub patch_size: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SpeciesFile {
    pub name: String,
    pub generator: Option<String>,
    /// sylva extension: crown shape of the procedural generator ("broadleaf" | "conifer").
    pub shape: Option<String>,
    pub seed: Option<i64>,
    pub height: Option<f64>,
    pub leaves: Option<i64>,
    pub leaf_size: Option<f64>,
    pub leaf_reflectance: Option<[f64; 3]>,
    pub leaf_transmittance: Option<[f64; 3]>,
    pub bark_albedo: Option<[f64; 3]>,
    pub obj: Option<String>,
    pub leaf_material: Option<String>,
    pub scale: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TreeFile {
    pub species: String,
    pub position: Option<[f64; 3]>,
    pub rotation_deg: Option<f64>,
    pub scale: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ForestFile {
    pub species: Option<Vec<String>>,
    pub count: Option<i64>,
    pub area: Option<[f64; 2]>,
    pub seed: Option<i64>,
    pub min_spacing: Option<f64>,
}

/// `sigma` is a number or the string "auto" (and `near` a number or "all").
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum SigmaFile {
    Number(f64),
    Word(String),
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct IndirectFile {
    pub kernel: Option<String>,
    pub sigma: Option<SigmaFile>,
    pub cutoff: Option<f64>,
    pub bounces: Option<i64>,
    pub mode: Option<String>,
    pub near: Option<SigmaFile>,
    pub opening: Option<f64>,
    pub receivers: Option<String>,
    pub min_aggregate: Option<i64>,
    pub ground: Option<bool>,
    pub bark: Option<bool>,
    pub ground_sigma: Option<SigmaFile>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RenderFile {
    pub shadow_map: Option<i64>,
    pub sun_visibility: Option<String>,
    pub extinction: Option<f64>,
    pub supersample: Option<i64>,
    pub msaa: Option<i64>,
}
