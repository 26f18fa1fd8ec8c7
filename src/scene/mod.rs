//! Scene description: the TOML scene file of docs/scene.md, parsed, overridden with `--set`, validated.
//!
//! `scene` knows nothing of Vulkan or of geometry: it turns user input into a [`Scene`] whose every
//! value is finite and in range, or into one [`SceneError`] that names the file and the key.

mod file;

pub use file::scene_keys;
mod validate;

use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};

pub use validate::SceneError;

/// The embedded default forest: a small mixed forest (oaks and pines, ~60k leaves).
pub const DEFAULT_SCENE: &str = include_str!("../../assets/default.toml");

/// Name used in messages for the embedded scene.
pub const DEFAULT_SCENE_NAME: &str = "<default scene>";

#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    pub vfov_deg: f64,
    pub width: u32,
    pub height: u32,
    pub exposure: f64,
    /// The PNG tone curve (`camera.display`; docs/lighting.md "Display").
    pub display: crate::display::ToneCurve,
    /// How the PNG exposure is chosen (`camera.metering`).
    pub metering: crate::display::Metering,
    /// Perspective (`vfov_deg`) or orthographic (`camera.projection`).
    pub projection: Projection,
}

/// The camera's projection (docs/scene.md `camera.projection`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// A pinhole at the eye with vertical field of view `vfov_deg`.
    Perspective,
    /// Parallel rays along the view direction through a `height` m tall view (its width
    /// `height · width / height` pixels), centred on the eye's line of sight.
    Orthographic { height: f64 },
}

impl Camera {
    /// Unit view direction (eye → target).
    pub fn forward(&self) -> DVec3 {
        (self.target - self.eye).normalize()
    }
}

/// Directional sun (eq. 4-9): irradiance `E_sun` on a plane facing it, direction from angles (docs/lighting.md "Conventions").
#[derive(Debug, Clone, PartialEq)]
pub struct Sun {
    pub elevation_deg: f64,
    pub azimuth_deg: f64,
    pub irradiance: Vec3,
}

impl Sun {
    /// Unit direction *toward* the sun: `(cos el·sin az, sin el, −cos el·cos az)` (docs/lighting.md "Conventions").
    pub fn direction(&self) -> DVec3 {
        let (el, az) = (
            self.elevation_deg.to_radians(),
            self.azimuth_deg.to_radians(),
        );
        DVec3::new(el.cos() * az.sin(), el.sin(), -el.cos() * az.cos())
    }
    /// True when the sun lights anything: above the horizon and with non-zero irradiance.
    pub fn is_up(&self) -> bool {
        self.direction().y > 0.0 && self.irradiance.max_element() > 0.0
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum SkyModel {
    /// Preetham et al. 1999 analytic clear sky; the sun position comes from `[sun]` (or the zenith).
    Preetham { turbidity: f64 },
    /// Constant radiance over the upper hemisphere.
    Uniform { radiance: Vec3 },
    /// Equirectangular image (equirect mapping of docs/lighting.md "Sky"), radiance = pixel · scale,
    /// turned `rotation_deg` about the vertical, from north toward east (the image's north,
    /// u = 0, then lies at azimuth `rotation_deg`).
    Equirect { file: PathBuf, rotation_deg: f64 },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Sky {
    pub model: SkyModel,
    pub scale: f64,
}

/// Ground: a square of side `size` centred on the origin at y = 0, Lambertian albedo `a`.
#[derive(Debug, Clone, PartialEq)]
pub struct Ground {
    pub size: f64,
    pub albedo: Vec3,
    /// Edge (m) of the ground patches that take part in the light exchange (an extension of
    /// docs/scene.md: `ground.patch_size`, default 0.5).
    pub patch_size: f64,
    /// Where the ground plane ends (docs/scene.md `ground.extent`).
    pub extent: GroundExtent,
}

/// How far the ground plane reaches (docs/lighting.md "Ground and bark").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroundExtent {
    /// The square of side `size` and nothing beyond it: the world beyond is black.
    Square,
    /// The plane y = 0 to the horizon, with the ground's albedo everywhere; the square of side
    /// `size` is the part that takes part in the light exchange.
    Infinite,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TreeShape {
    /// Rounded crown on a trunk that forks (oak-like).
    Broadleaf,
    /// Single straight stem with whorls of drooping branches in a cone (pine/spruce-like).
    Conifer,
}

#[derive(Debug, Clone, PartialEq)]
pub enum SpeciesSource {
    Procedural {
        shape: TreeShape,
        seed: u64,
        height: f64,
        leaves: u32,
        leaf_size: f64,
    },
    Obj {
        path: PathBuf,
        leaf_material: LeafMaterials,
        scale: f64,
        up: UpAxis,
        /// The leaves' alpha test: opaque where alpha ≥ this (`species.alpha_cutoff`; `None`:
        /// 0.5).
        alpha_cutoff: Option<f64>,
    },
    /// A glTF 2.0 file (`.gltf` or `.glb`), leaves chosen as for OBJ.
    Gltf {
        path: PathBuf,
        leaf_material: LeafMaterials,
        scale: f64,
        up: UpAxis,
        /// As for OBJ; `None`: each material's own `alphaCutoff` (0.5 when it has none).
        alpha_cutoff: Option<f64>,
    },
    /// Disc leaves from a leaf-cloud file (`radius x y z nx ny nz` per line).
    LeafCloud {
        path: PathBuf,
        scale: f64,
        up: UpAxis,
    },
}

/// Which materials of an OBJ species are its leaves (docs/scene.md `species.leaf_material`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LeafMaterials {
    /// Materials whose name matches one of these patterns (`*` stands for any run of characters;
    /// letter case does not matter).
    Named(Vec<String>),
    /// Materials with an alpha map (`map_d` in the .mtl), what tree tools give their leaf cards.
    AlphaMapped,
}

impl LeafMaterials {
    /// Exactly one name (or pattern).
    pub fn named(pattern: &str) -> LeafMaterials {
        LeafMaterials::Named(vec![pattern.to_string()])
    }

    /// Whether the material `name` (with an alpha map or not) holds leaves.
    pub fn matches(&self, name: &str, alpha_mapped: bool) -> bool {
        match self {
            LeafMaterials::Named(patterns) => patterns.iter().any(|p| glob_match(p, name)),
            LeafMaterials::AlphaMapped => alpha_mapped,
        }
    }

    /// The rule in words, for messages.
    pub fn describe(&self) -> String {
        match self {
            LeafMaterials::Named(p) => {
                let names: Vec<String> = p.iter().map(|n| format!("`{n}`")).collect();
                format!("the leaf material {}", names.join(" or "))
            }
            LeafMaterials::AlphaMapped => {
                "a leaf material (none is named: leaves are the materials with an alpha map, `map_d`)"
                    .to_string()
            }
        }
    }
}

/// `pattern` against `text`, `*` matching any run of characters, case-insensitive.
fn glob_match(pattern: &str, text: &str) -> bool {
    let p: Vec<char> = pattern.to_lowercase().chars().collect();
    let t: Vec<char> = text.to_lowercase().chars().collect();
    // Greedy with backtracking to the last star (linear in practice).
    let (mut i, mut j) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while j < t.len() {
        if i < p.len() && p[i] == '*' {
            star = Some((i, j));
            i += 1;
        } else if i < p.len() && p[i] == t[j] {
            i += 1;
            j += 1;
        } else if let Some((si, sj)) = star {
            i = si + 1;
            j = sj + 1;
            star = Some((si, sj + 1));
        } else {
            return false;
        }
    }
    p[i..].iter().all(|&c| c == '*')
}

/// The axis an OBJ file points up (`species.up`): sylva's is +Y; a Z-up file's (x, y, z) is
/// read as (x, z, −y), a right-handed turn of −90° about X.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpAxis {
    #[default]
    Y,
    Z,
}

impl UpAxis {
    /// A point or direction of a file with this up axis in sylva's Y-up frame.
    pub fn to_y_up(self, v: DVec3) -> DVec3 {
        match self {
            UpAxis::Y => v,
            UpAxis::Z => DVec3::new(v.x, v.z, -v.y),
        }
    }

    /// The inverse of [`Self::to_y_up`]: sylva's (Y-up) `v` as a file with this up axis holds it.
    pub fn from_y_up(self, v: DVec3) -> DVec3 {
        match self {
            UpAxis::Y => v,
            UpAxis::Z => DVec3::new(v.x, -v.z, v.y),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Species {
    pub name: String,
    pub source: SpeciesSource,
    /// `ρ_r`, both faces (eq. 4-7).
    pub leaf_reflectance: Vec3,
    /// `ρ_t`, diffuse transmittance; `ρ_r + ρ_t ≤ 1` per channel.
    pub leaf_transmittance: Vec3,
    /// Whether the scene gives `leaf_reflectance` or `leaf_transmittance` (then they override a
    /// file's own leaf optics, docs/assets.md "Leaf optics from the file"). What the renderers
    /// use is the forest's [`crate::forest::Forest::leaf_optics`].
    pub leaf_optics_given: bool,
    pub bark_albedo: Vec3,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TreeInstance {
    /// Index into `Scene::species`.
    pub species: usize,
    pub position: DVec3,
    pub rotation_deg: f64,
    pub scale: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ForestSpec {
    /// Indices into `Scene::species`, drawn from uniformly.
    pub species: Vec<usize>,
    pub count: u32,
    /// Width (x) and depth (z) of the rectangle centred on the origin.
    pub area: [f64; 2],
    pub seed: u64,
    pub min_spacing: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// `k(d) = exp(−d²/(2σ²))` (thesis eq. 4-20).
    Gaussian,
    /// `k(d) = exp(−d/σ)`: Beer–Lambert free-flight probability.
    Laplacian,
    /// No indirect light.
    None,
}

impl Kernel {
    pub const ALL: [Kernel; 3] = [Kernel::Gaussian, Kernel::Laplacian, Kernel::None];

    /// Its name in the scene file (`indirect.kernel`) and in reports.
    pub const fn name(self) -> &'static str {
        match self {
            Kernel::Gaussian => "gaussian",
            Kernel::Laplacian => "laplacian",
            Kernel::None => "none",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sigma {
    Fixed(f64),
    /// Measured per species from the canopy's visibility (`indirect::visibility`).
    Auto,
    /// Derived per species from the crown's mean free path `1/(G·u_L)`.
    MeanFreePath,
}

/// `indirect.bounces`: how many times light is exchanged (docs/lighting.md "Bounces").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bounces {
    /// As many as the scene's exchange needs for all but [`crate::indirect::MISSING_LIGHT`] of
    /// its multiple scattering, from its albedos and its leaves' measured gather
    /// (`indirect::bounces_needed`).
    Auto,
    Fixed(u32),
}

impl Bounces {
    /// The count when the scene fixes it.
    pub fn fixed(self) -> Option<u32> {
        match self {
            Bounces::Fixed(n) => Some(n),
            Bounces::Auto => None,
        }
    }
}

impl std::fmt::Display for Bounces {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Bounces::Auto => f.write_str("auto"),
            Bounces::Fixed(n) => write!(f, "{n}"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IndirectMode {
    PerLeaf,
    PerFragment,
}

impl IndirectMode {
    pub const ALL: [IndirectMode; 2] = [IndirectMode::PerLeaf, IndirectMode::PerFragment];

    /// Its name in the scene file (`indirect.mode`) and in reports.
    pub const fn name(self) -> &'static str {
        match self {
            IndirectMode::PerLeaf => "per-leaf",
            IndirectMode::PerFragment => "per-fragment",
        }
    }
}

/// σ of the ground's gather from the canopy (`indirect.ground_sigma`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GroundSigma {
    /// Twice the canopy's height above the ground (the highest leaf). On the ground's paths the
    /// canopy's own transmittance stands in for visibility (each sender is weighted by its view of
    /// the ground, `indirect::GroundView`), so the kernel only bounds the reach: at σ = 2H it is
    /// ≥ 0.88 within a canopy height and fades out senders several heights away.
    Auto,
    /// The widest species kernel (the leaves' own σ).
    Widest,
    Fixed(f64),
}

/// `indirect.near` of a per-leaf exchange unless the scene says otherwise (units of σ).
pub const DEFAULT_NEAR: f64 = 0.25;
/// `indirect.opening` unless the scene says otherwise.
pub const DEFAULT_OPENING: f64 = 1.4;
/// `indirect.min_aggregate` unless the scene says otherwise: octree nodes of fewer senders are
/// always summed pair by pair (docs/indirect.md "Grouped receivers" measures the trade).
pub const DEFAULT_MIN_AGGREGATE: u32 = 4;

#[derive(Debug, Clone, PartialEq)]
pub struct Indirect {
    pub kernel: Kernel,
    pub sigma: Sigma,
    /// Neighbours are summed within `cutoff · σ`.
    pub cutoff: f64,
    pub bounces: Bounces,
    pub mode: IndirectMode,
    /// The far field (docs/lighting.md "Forest scale"): `None` (`near = "all"`) sums every pair within
    /// the cutoff; `Some(near)` sums pairs within `near · σ` and octree aggregates beyond it.
    pub near: Option<f64>,
    /// Barnes–Hut opening: an aggregate's size over its distance (with `near`).
    pub opening: f64,
    /// With the far field: receivers walk the octree in groups that share one interaction list
    /// (`indirect.receivers = "grouped"`, the default) or one by one (`"single"`).
    pub grouped: bool,
    /// With grouped receivers: their pair weights are computed once per scene and read back by
    /// every later bounce and re-light (`indirect.cache`, docs/indirect.md "Cached pair weights").
    pub cache: bool,
    /// With the far field: octree nodes of fewer senders are always summed pair by pair.
    pub min_aggregate: u32,
    /// The ground's patches join the exchange (per leaf, when the ground reflects); `false`
    /// leaves the exchange to the leaves alone, as the thesis (to measure what the ground adds).
    pub ground: bool,
    /// A black ground's patches join the exchange too (they receive and absorb the canopy's
    /// light and send nothing): not a scene key — `sylva fluxes --approximation` sets it to
    /// measure the light that reaches a black soil.
    pub black_ground_joins: bool,
    /// The bark's elements join the exchange (per leaf, for species whose bark reflects).
    pub bark: bool,
    /// σ of the ground patches' gather.
    pub ground_sigma: GroundSigma,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SunVisibility {
    /// `V` from a shadow map with alpha-tested leaves, `Att = 1`.
    ShadowMap,
    /// `V` from an opaque-only shadow map, `Att = exp(−K ℓ)` through the leaf-area density field.
    Density,
    /// Opaque shadow map × (lit in the leaf shadow map ? 1 : `exp(−K ℓ)`).
    Hybrid,
}

/// `render.shadow_map`: the sun's shadow map's texels per side (docs/scene.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShadowMapSize {
    /// Chosen from the forest: a texel a sixteenth of the median leaf's width over the widest
    /// the map's fit can be (docs/lighting.md "Shadow map and PCF").
    #[default]
    Auto,
    /// This many texels per side.
    Texels(u32),
}

#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    pub shadow_map: ShadowMapSize,
    pub sun_visibility: SunVisibility,
    /// `K` of eq. 4-8 (for a spherical leaf-angle distribution `G = 0.5`).
    pub extinction: f64,
    /// Samples per pixel side: the forward pass shades `s × s` samples on a regular grid in each
    /// pixel and averages them (a box filter over the pixel, the path tracer's pixel filter).
    pub supersample: u32,
    /// Coverage samples per shaded sample (1 or 4): with 4, each of the `s × s` shaded samples
    /// covers four depth and coverage samples (multisampling), the leaf alpha tested at each.
    pub msaa: u32,
    /// Which images the forward pass writes.
    pub outputs: OutputImages,
}

/// `render.outputs`: the forward pass's images (docs/scene.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputImages {
    /// One image per light component, or their sum alone when the command needs only the total
    /// (`sylva render --component total`, `sylva bench`): a third of the forward pass's
    /// attachment writes and of the resolve.
    #[default]
    Auto,
    /// One image per light component (sun, sky, indirect) whatever the command needs: the
    /// forward pass of earlier versions, kept to measure the difference.
    Components,
}

/// A validated scene. Every number is finite and within its documented range.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Where the scene came from (a path, or [`DEFAULT_SCENE_NAME`]), for messages.
    pub source: String,
    /// Folder that relative paths resolve against.
    pub base_dir: PathBuf,
    pub camera: Camera,
    pub sun: Option<Sun>,
    pub sky: Option<Sky>,
    pub ground: Option<Ground>,
    pub species: Vec<Species>,
    pub trees: Vec<TreeInstance>,
    pub forest: Option<ForestSpec>,
    pub indirect: Indirect,
    pub render: RenderSettings,
}

impl Scene {
    /// Loads a scene file, applies `--set key=value` overrides, validates.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::from_toml(&text, &path.display().to_string(), &base, overrides)
    }

    /// The embedded default forest, with overrides.
    pub fn default_forest(overrides: &[String]) -> Result<Scene, SceneError> {
        Self::from_toml(DEFAULT_SCENE, DEFAULT_SCENE_NAME, Path::new("."), overrides)
    }

    /// Parses scene text; `source` names it in errors, `base_dir` resolves relative paths.
    pub fn from_toml(
        text: &str,
        source: &str,
        base_dir: &Path,
        overrides: &[String],
    ) -> Result<Scene, SceneError> {
        validate::parse(text, source, base_dir, overrides)
    }

    /// Species index by name.
    pub fn species_index(&self, name: &str) -> Option<usize> {
        self.species.iter().position(|s| s.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaf_material_patterns_match_names_with_stars_in_any_case() {
        let m = |p: &str, t: &str| glob_match(p, t);
        assert!(m("leaf", "leaf") && m("leaf", "LEAF") && !m("leaf", "leaves"));
        assert!(m("leaf*", "Leaf_Oak") && m("*oak", "Bark_Oak") && m("*af*", "leaf"));
        assert!(m("l*f*k", "leaf_oak") && m("*", "") && m("**", "x"));
        assert!(!m("leaf*", "oak_leaf") && !m("*oak", "oak_bark") && !m("a*b", "ac"));
        assert!(m("*.001", "Material.001") && !m("*.001", "Material.002"));
        let named = LeafMaterials::Named(vec!["needles".into(), "leaf*".into()]);
        assert!(named.matches("Needles", false) && named.matches("leaf2", true));
        assert!(!named.matches("bark", true));
        assert!(LeafMaterials::AlphaMapped.matches("anything", true));
        assert!(!LeafMaterials::AlphaMapped.matches("leaf", false));
    }

    /// Each kernel's and mode's name is what the scene file reads back as it.
    #[test]
    fn kernel_and_mode_names_read_back_as_themselves() {
        for k in Kernel::ALL {
            let scene = Scene::default_forest(&[format!("indirect.kernel=\"{}\"", k.name())])
                .expect("scene");
            assert_eq!(scene.indirect.kernel, k);
        }
        for m in IndirectMode::ALL {
            let scene =
                Scene::default_forest(&[format!("indirect.mode=\"{}\"", m.name())]).expect("scene");
            assert_eq!(scene.indirect.mode, m);
        }
    }
}
