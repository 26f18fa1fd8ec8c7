//! Parsing, `--set` overrides and validation of the scene file.

use super::file::*;
use super::*;
use crate::display::{Metering, ToneCurve};
use serde::Deserialize;

/// `render.supersample` when the scene does not say: 4 × 4 samples per pixel (docs/results.md
/// measures 1, 2 and 4 against the path tracer).
pub const DEFAULT_SUPERSAMPLE: i64 = 4;

/// `render.msaa` when the scene does not say: one coverage sample per shaded sample.
pub const DEFAULT_MSAA: i64 = 1;

/// One clear message naming the file and the key or position of the problem.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: cannot read the scene file: {message}")]
    Io { file: String, message: String },
    /// TOML syntax or type errors, with line and column.
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}: `{key}`: {message}")]
    Invalid {
        file: String,
        key: String,
        message: String,
    },
    #[error("--set {arg}: {message}")]
    Override { arg: String, message: String },
    /// An override whose value the scene's schema rejects (names the scene and the argument).
    #[error("{file}: --set {arg}: {message}")]
    OverrideValue {
        file: String,
        arg: String,
        message: String,
    },
}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn syntax_error(file: &str, text: &str, err: &toml::de::Error) -> SceneError {
    let (line, column) = err.span().map_or((1, 1), |s| line_col(text, s.start));
    SceneError::Syntax {
        file: file.to_string(),
        line,
        column,
        message: err.message().to_string(),
    }
}

/// Reads the value of `--set key=value` as TOML, or as a string when it is a bare word.
fn parse_override_value(raw: &str) -> toml::Value {
    let wrapped = format!("v = {raw}");
    match wrapped.parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

/// Applies one dotted-path assignment; arrays of tables are addressed by index or by `name`
/// (`species.oak.leaves=4000` or `species.0.leaves=4000`).
fn apply_override(root: &mut toml::Table, arg: &str) -> Result<(), SceneError> {
    let err = |message: String| SceneError::Override {
        arg: arg.to_string(),
        message,
    };
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected key=value".into()))?;
    let path: Vec<&str> = key.trim().split('.').collect();
    if path.iter().any(|p| p.is_empty()) {
        return Err(err("empty key component".into()));
    }
    let value = parse_override_value(raw.trim());
    let mut table = root;
    for (i, part) in path.iter().enumerate() {
        let last = i + 1 == path.len();
        if last {
            table.insert(part.to_string(), value);
            return Ok(());
        }
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = match entry {
            toml::Value::Table(t) => t,
            toml::Value::Array(items) => {
                let sel = path[i + 1];
                let idx = match sel.parse::<usize>() {
                    Ok(n) => Some(n),
                    Err(_) => items.iter().position(|it| {
                        it.get("name").and_then(|n| n.as_str()) == Some(sel)
                            || it.get("species").and_then(|n| n.as_str()) == Some(sel)
                    }),
                }
                .filter(|&n| n < items.len())
                .ok_or_else(|| err(format!("`{}` has no element `{sel}`", path[..=i].join("."))))?;
                // Skip the selector component.
                let rest = &path[i + 2..];
                let item = items[idx]
                    .as_table_mut()
                    .ok_or_else(|| err(format!("`{}` is not a table", path[..=i + 1].join("."))))?;
                let sub = format!("{}={}", rest.join("."), raw.trim());
                if rest.is_empty() {
                    return Err(err("cannot replace a whole array element".into()));
                }
                return apply_override(item, &sub);
            }
            _ => {
                return Err(err(format!(
                    "`{}` is a value, not a table",
                    path[..=i].join(".")
                )))
            }
        };
    }
    Ok(())
}

pub(super) fn parse(
    text: &str,
    source: &str,
    base_dir: &Path,
    overrides: &[String],
) -> Result<Scene, SceneError> {
    // Pass 1: the text itself, so syntax, type and unknown-key errors carry line:column.
    let _: SceneFile = toml::from_str(text).map_err(|e| syntax_error(source, text, &e))?;
    let mut table: toml::Table = text.parse().map_err(|e| syntax_error(source, text, &e))?;
    // Pass 2: with overrides applied one at a time, so that a type or unknown-key error names the
    // --set argument that caused it (and the scene it was applied to).
    for arg in overrides {
        apply_override(&mut table, arg)?;
        SceneFile::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
            SceneError::OverrideValue {
                file: source.to_string(),
                arg: arg.clone(),
                message: e.message().to_string(),
            }
        })?;
    }
    let file = SceneFile::deserialize(toml::Value::Table(table)).map_err(|e| {
        SceneError::OverrideValue {
            file: source.to_string(),
            arg: overrides.join(" "),
            message: e.message().to_string(),
        }
    })?;
    Validator { source }.scene(file, base_dir)
}

struct Validator<'a> {
    source: &'a str,
}

impl Validator<'_> {
    fn invalid(&self, key: &str, message: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            file: self.source.to_string(),
            key: key.to_string(),
            message: message.into(),
        }
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64, SceneError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.invalid(key, format!("must be a finite number, got {v}")))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64, SceneError> {
        let v = self.finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(key, format!("must be > 0, got {v}")))
        }
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<f64, SceneError> {
        let v = self.finite(key, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(key, format!("must be ≥ 0, got {v}")))
        }
    }

    fn vec3(&self, key: &str, v: [f64; 3]) -> Result<DVec3, SceneError> {
        for c in v {
            self.finite(key, c)?;
        }
        Ok(DVec3::from_array(v))
    }

    /// RGB colour, every channel finite and ≥ 0 (and ≤ `max` when given).
    fn colour(&self, key: &str, v: [f64; 3], max: Option<f64>) -> Result<Vec3, SceneError> {
        for c in v {
            self.non_negative(key, c)?;
            if let Some(m) = max {
                if c > m {
                    return Err(self.invalid(key, format!("must be ≤ {m}, got {c}")));
                }
            }
        }
        Ok(DVec3::from_array(v).as_vec3())
    }

    fn range_int(&self, key: &str, v: i64, lo: i64, hi: i64) -> Result<i64, SceneError> {
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.invalid(key, format!("must be in {lo}..={hi}, got {v}")))
        }
    }

    fn scene(&self, f: SceneFile, base_dir: &Path) -> Result<Scene, SceneError> {
        let camera = self.camera(f.camera.unwrap_or_default())?;
        let sun = f.sun.map(|s| self.sun(s)).transpose()?;
        let sky = f.sky.map(|s| self.sky(s, base_dir)).transpose()?;
        let ground = f.ground.map(|g| self.ground(g)).transpose()?;
        let mut species = Vec::with_capacity(f.species.len());
        for (i, s) in f.species.into_iter().enumerate() {
            let sp = self.species(i, s, base_dir)?;
            if species.iter().any(|o: &Species| o.name == sp.name) {
                return Err(self.invalid(
                    &format!("species[{i}].name"),
                    format!("duplicate species name `{}`", sp.name),
                ));
            }
            species.push(sp);
        }
        let find = |key: &str, name: &str| -> Result<usize, SceneError> {
            species
                .iter()
                .position(|s| s.name == name)
                .ok_or_else(|| self.invalid(key, format!("no [[species]] is named `{name}`")))
        };
        let mut trees = Vec::with_capacity(f.tree.len());
        for (i, t) in f.tree.into_iter().enumerate() {
            let k = |n: &str| format!("tree[{i}].{n}");
            trees.push(TreeInstance {
                species: find(&k("species"), &t.species)?,
                position: self.vec3(&k("position"), t.position.unwrap_or([0.0; 3]))?,
                rotation_deg: self.finite(&k("rotation_deg"), t.rotation_deg.unwrap_or(0.0))?,
                scale: self.positive(&k("scale"), t.scale.unwrap_or(1.0))?,
            });
        }
        let forest = match f.forest {
            None => None,
            Some(ff) => {
                let names = ff
                    .species
                    .unwrap_or_else(|| species.iter().map(|s| s.name.clone()).collect());
                if names.is_empty() {
                    return Err(self.invalid("forest.species", "needs at least one species"));
                }
                let idx = names
                    .iter()
                    .map(|n| find("forest.species", n))
                    .collect::<Result<Vec<_>, _>>()?;
                let area = ff.area.unwrap_or([40.0, 40.0]);
                Some(ForestSpec {
                    species: idx,
                    count: self.range_int("forest.count", ff.count.unwrap_or(10), 0, 100_000)?
                        as u32,
                    area: [
                        self.positive("forest.area", area[0])?,
                        self.positive("forest.area", area[1])?,
                    ],
                    seed: ff.seed.unwrap_or(7) as u64,
                    min_spacing: self
                        .non_negative("forest.min_spacing", ff.min_spacing.unwrap_or(3.0))?,
                })
            }
        };
        Ok(Scene {
            source: self.source.to_string(),
            base_dir: base_dir.to_path_buf(),
            camera,
            sun,
            sky,
            ground,
            species,
            trees,
            forest,
            indirect: self.indirect(f.indirect.unwrap_or_default())?,
            render: self.render(f.render.unwrap_or_default())?,
        })
    }

    fn camera(&self, c: CameraFile) -> Result<Camera, SceneError> {
        let eye = self.vec3("camera.eye", c.eye.unwrap_or([0.0, 6.0, 30.0]))?;
        let target = self.vec3("camera.target", c.target.unwrap_or([0.0, 4.0, 0.0]))?;
        let up = self.vec3("camera.up", c.up.unwrap_or([0.0, 1.0, 0.0]))?;
        let dir = target - eye;
        if dir.length() <= 1e-9 * (1.0 + eye.length()) {
            return Err(self.invalid("camera.target", "equals camera.eye: no view direction"));
        }
        if up.length() < 1e-12 || dir.normalize().cross(up.normalize()).length() < 1e-6 {
            return Err(self.invalid("camera.up", "is zero or parallel to the view direction"));
        }
        let vfov = self.positive("camera.vfov_deg", c.vfov_deg.unwrap_or(45.0))?;
        if vfov >= 179.0 {
            return Err(self.invalid("camera.vfov_deg", format!("must be < 179, got {vfov}")));
        }
        // 16384 is the largest 2D image Vulkan guarantees on every device with maxImageDimension2D
        // ≥ 4096 rounded up; the GPU layer checks the device limit again.
        let width = self.range_int("camera.width", c.width.unwrap_or(640), 1, 16384)? as u32;
        let height = self.range_int("camera.height", c.height.unwrap_or(480), 1, 16384)? as u32;
        let projection = match c.projection.as_deref().unwrap_or("perspective") {
            "perspective" => {
                if c.view_size.is_some() {
                    return Err(self.invalid(
                        "camera.view_size",
                        "applies to camera.projection = \"orthographic\" only",
                    ));
                }
                Projection::Perspective
            }
            // Default: the perspective view's height at the target's distance (the same framing).
            "orthographic" => Projection::Orthographic {
                height: match c.view_size {
                    Some(v) => self.positive("camera.view_size", v)?,
                    None => 2.0 * dir.length() * (vfov.to_radians() * 0.5).tan(),
                },
            },
            other => {
                return Err(self.invalid(
                    "camera.projection",
                    format!("unknown projection `{other}` (expected perspective or orthographic)"),
                ))
            }
        };
        Ok(Camera {
            projection,
            eye,
            target,
            up,
            vfov_deg: vfov,
            width,
            height,
            exposure: self.positive("camera.exposure", c.exposure.unwrap_or(1.0))?,
            display: match c.display.as_deref().unwrap_or("clamp") {
                "clamp" => ToneCurve::Clamp,
                "filmic" => ToneCurve::Filmic,
                other => {
                    return Err(self.invalid(
                        "camera.display",
                        format!("unknown tone curve `{other}` (expected clamp or filmic)"),
                    ))
                }
            },
            metering: match c.metering.as_deref().unwrap_or("manual") {
                "manual" => Metering::Manual,
                "incident" => Metering::Incident,
                other => {
                    return Err(self.invalid(
                        "camera.metering",
                        format!("unknown metering `{other}` (expected manual or incident)"),
                    ))
                }
            },
        })
    }

    fn sun(&self, s: SunFile) -> Result<Sun, SceneError> {
        let el = self.finite("sun.elevation_deg", s.elevation_deg.unwrap_or(40.0))?;
        if !(-90.0..=90.0).contains(&el) {
            return Err(self.invalid(
                "sun.elevation_deg",
                format!("must be in [-90, 90], got {el}"),
            ));
        }
        Ok(Sun {
            elevation_deg: el,
            azimuth_deg: self.finite("sun.azimuth_deg", s.azimuth_deg.unwrap_or(135.0))?,
            irradiance: self.colour(
                "sun.irradiance",
                s.irradiance.unwrap_or([3.0, 2.9, 2.7]),
                None,
            )?,
        })
    }

    fn sky(&self, s: SkyFile, base_dir: &Path) -> Result<Sky, SceneError> {
        if s.rotation_deg.is_some() && s.model.as_deref() != Some("equirect") {
            return Err(self.invalid(
                "sky.rotation_deg",
                "turns an equirect image; this sky has none (set `sky.model = \"equirect\"`)",
            ));
        }
        let model = match s.model.as_deref().unwrap_or("preetham") {
            "preetham" => {
                let t = self.finite("sky.turbidity", s.turbidity.unwrap_or(3.0))?;
                // Preetham's fit is valid for turbidity 2..10 (Preetham et al. 1999, §A).
                if !(1.7..=10.0).contains(&t) {
                    return Err(
                        self.invalid("sky.turbidity", format!("must be in [1.7, 10], got {t}"))
                    );
                }
                SkyModel::Preetham { turbidity: t }
            }
            "uniform" => SkyModel::Uniform {
                radiance: self.colour(
                    "sky.radiance",
                    s.radiance.unwrap_or([0.3, 0.4, 0.6]),
                    None,
                )?,
            },
            "equirect" => {
                let f = s
                    .file
                    .ok_or_else(|| self.invalid("sky.file", "model = \"equirect\" needs a file"))?;
                SkyModel::Equirect {
                    file: base_dir.join(f),
                    rotation_deg: self.finite("sky.rotation_deg", s.rotation_deg.unwrap_or(0.0))?,
                }
            }
            other => {
                return Err(self.invalid(
                    "sky.model",
                    format!("unknown sky model `{other}` (expected preetham, uniform or equirect)"),
                ))
            }
        };
        Ok(Sky {
            model,
            scale: self.non_negative("sky.scale", s.scale.unwrap_or(1.0))?,
        })
    }

    fn ground(&self, g: GroundFile) -> Result<Ground, SceneError> {
        Ok(Ground {
            size: self.positive("ground.size", g.size.unwrap_or(60.0))?,
            albedo: self.colour(
                "ground.albedo",
                g.albedo.unwrap_or([0.25, 0.22, 0.18]),
                Some(1.0),
            )?,
            patch_size: self.positive("ground.patch_size", g.patch_size.unwrap_or(0.5))?,
            extent: match g.extent.as_deref().unwrap_or("square") {
                "square" => GroundExtent::Square,
                "infinite" => GroundExtent::Infinite,
                other => {
                    return Err(self.invalid(
                        "ground.extent",
                        format!("unknown extent `{other}` (expected square or infinite)"),
                    ))
                }
            },
        })
    }

    fn species(&self, i: usize, s: SpeciesFile, base_dir: &Path) -> Result<Species, SceneError> {
        let k = |n: &str| format!("species[{i}].{n}");
        if s.name.trim().is_empty() {
            return Err(self.invalid(&k("name"), "must not be empty"));
        }
        let source = self.species_source(i, &s, base_dir)?;
        let leaf_optics_given = s.leaf_reflectance.is_some() || s.leaf_transmittance.is_some();
        let (rr, rt) = self.leaf_optics(i, &s)?;
        Ok(Species {
            name: s.name,
            source,
            leaf_reflectance: rr,
            leaf_transmittance: rt,
            leaf_optics_given,
            bark_albedo: self.colour(
                &k("bark_albedo"),
                s.bark_albedo.unwrap_or([0.22, 0.16, 0.11]),
                Some(1.0),
            )?,
        })
    }

    /// Where species `i`'s trees come from: one model file (OBJ, glTF, leaf cloud) or the
    /// procedural generator, with the file's leaf materials, scale, up axis and alpha cutoff.
    fn species_source(
        &self,
        i: usize,
        s: &SpeciesFile,
        base_dir: &Path,
    ) -> Result<SpeciesSource, SceneError> {
        let k = |n: &str| format!("species[{i}].{n}");
        let up = match s.up.as_deref().unwrap_or("y") {
            "y" | "Y" => UpAxis::Y,
            "z" | "Z" => UpAxis::Z,
            o => {
                return Err(self.invalid(
                    &k("up"),
                    format!("unknown axis `{o}` (expected \"y\" or \"z\")"),
                ))
            }
        };
        // A species comes from at most one file, whose kind a `generator` may repeat.
        let files: Vec<(&str, &String)> = [
            ("obj", &s.obj),
            ("gltf", &s.gltf),
            ("leaf_cloud", &s.leaf_cloud),
        ]
        .into_iter()
        .filter_map(|(kind, f)| f.as_ref().map(|f| (kind, f)))
        .collect();
        if let [(a, _), (b, _), ..] = files[..] {
            return Err(self.invalid(
                &k(b),
                format!("given together with {a}: a species comes from one file"),
            ));
        }
        let leaf_material = || -> Result<LeafMaterials, SceneError> {
            Ok(match s.leaf_material.clone() {
                None => LeafMaterials::AlphaMapped,
                Some(m) => {
                    let names = match m {
                        OneOrMany::One(n) => vec![n],
                        OneOrMany::Many(v) => v,
                    };
                    if names.is_empty() || names.iter().any(|n| n.trim().is_empty()) {
                        return Err(self.invalid(
                            &k("leaf_material"),
                            "must be a material name (or pattern) or a non-empty list of them, none empty",
                        ));
                    }
                    LeafMaterials::Named(names)
                }
            })
        };
        let scale = || self.positive(&k("scale"), s.scale.unwrap_or(1.0));
        let alpha_cutoff = match s.alpha_cutoff {
            Some(c) if !(0.0..=1.0).contains(&c) => {
                return Err(self.invalid(&k("alpha_cutoff"), format!("{c} is not in [0, 1]")))
            }
            c => c,
        };
        Ok(match (files.first(), s.generator.as_deref()) {
            (Some((kind, _)), Some(g)) if g != *kind => {
                return Err(
                    self.invalid(&k("generator"), format!("`{g}` given together with {kind}"))
                )
            }
            (Some((kind, file)), _) => {
                let path = base_dir.join(file);
                match *kind {
                    "obj" => SpeciesSource::Obj {
                        path,
                        leaf_material: leaf_material()?,
                        scale: scale()?,
                        up,
                        alpha_cutoff,
                    },
                    "gltf" => SpeciesSource::Gltf {
                        path,
                        leaf_material: leaf_material()?,
                        scale: scale()?,
                        up,
                        alpha_cutoff,
                    },
                    _ => SpeciesSource::LeafCloud {
                        path,
                        scale: scale()?,
                        up,
                    },
                }
            }
            (None, None | Some("procedural")) => self.procedural(i, s)?,
            (None, Some(g)) => {
                return Err(self.invalid(
                    &k("generator"),
                    format!(
                        "unknown generator `{g}` (expected procedural, or give obj, gltf or leaf_cloud)"
                    ),
                ))
            }
        })
    }

    /// A procedural species: its shape, seed, height, leaf count and leaf size.
    fn procedural(&self, i: usize, s: &SpeciesFile) -> Result<SpeciesSource, SceneError> {
        let k = |n: &str| format!("species[{i}].{n}");
        let shape = match s.shape.as_deref().unwrap_or("broadleaf") {
            "broadleaf" => TreeShape::Broadleaf,
            "conifer" => TreeShape::Conifer,
            o => {
                return Err(self.invalid(
                    &k("shape"),
                    format!("unknown shape `{o}` (expected broadleaf or conifer)"),
                ))
            }
        };
        let seed = s.seed.unwrap_or(1);
        if seed < 0 {
            return Err(self.invalid(&k("seed"), format!("must be ≥ 0, got {seed}")));
        }
        Ok(SpeciesSource::Procedural {
            shape,
            seed: seed as u64,
            height: self.positive(&k("height"), s.height.unwrap_or(8.0))?,
            leaves: self.range_int(&k("leaves"), s.leaves.unwrap_or(6000), 1, 2_000_000)? as u32,
            leaf_size: self.positive(&k("leaf_size"), s.leaf_size.unwrap_or(0.12))?,
        })
    }

    /// A species' leaf reflectance and transmittance, which together conserve energy.
    fn leaf_optics(&self, i: usize, s: &SpeciesFile) -> Result<(Vec3, Vec3), SceneError> {
        let k = |n: &str| format!("species[{i}].{n}");
        let rr = self.colour(
            &k("leaf_reflectance"),
            s.leaf_reflectance.unwrap_or([0.10, 0.20, 0.06]),
            Some(1.0),
        )?;
        let rt = self.colour(
            &k("leaf_transmittance"),
            s.leaf_transmittance.unwrap_or([0.06, 0.16, 0.04]),
            Some(1.0),
        )?;
        let sum = rr + rt;
        if sum.max_element() > 1.0 {
            return Err(self.invalid(
                &k("leaf_reflectance"),
                format!(
                    "leaf_reflectance + leaf_transmittance = [{:.3}, {:.3}, {:.3}] exceeds 1 (energy conservation)",
                    sum.x, sum.y, sum.z
                ),
            ));
        }
        Ok((rr, rt))
    }

    fn indirect(&self, d: IndirectFile) -> Result<Indirect, SceneError> {
        let o = d.kernel.as_deref().unwrap_or(Kernel::Laplacian.name());
        let kernel = Kernel::ALL
            .into_iter()
            .find(|k| k.name() == o)
            .ok_or_else(|| {
                self.invalid(
                    "indirect.kernel",
                    format!("unknown kernel `{o}` (expected gaussian, laplacian or none)"),
                )
            })?;
        let sigma = match d.sigma {
            None => Sigma::Auto,
            Some(SigmaFile::Number(v)) => Sigma::Fixed(self.non_negative("indirect.sigma", v)?),
            Some(SigmaFile::Word(w)) if w == "auto" => Sigma::Auto,
            Some(SigmaFile::Word(w)) if w == "mean-free-path" => Sigma::MeanFreePath,
            Some(SigmaFile::Word(w)) => {
                return Err(self.invalid(
                    "indirect.sigma",
                    format!("expected a number, \"auto\" or \"mean-free-path\", got `{w}`"),
                ))
            }
        };
        let o = d.mode.as_deref().unwrap_or(IndirectMode::PerLeaf.name());
        let mode = IndirectMode::ALL
            .into_iter()
            .find(|m| m.name() == o)
            .ok_or_else(|| {
                self.invalid(
                    "indirect.mode",
                    format!("unknown mode `{o}` (expected per-leaf or per-fragment)"),
                )
            })?;
        // Per leaf, the far field is on by default (0.25 σ, opening 0.7: 0.2 % mean per-leaf error,
        // tests/far_field.rs); the per-fragment baseline is the thesis's scheme, every pair.
        let default_near = match mode {
            IndirectMode::PerLeaf => SigmaFile::Number(DEFAULT_NEAR),
            IndirectMode::PerFragment => SigmaFile::Word("all".into()),
        };
        let near = match d.near.clone().unwrap_or(default_near) {
            SigmaFile::Number(v) => Some(self.non_negative("indirect.near", v)?),
            SigmaFile::Word(w) if w == "all" => None,
            SigmaFile::Word(w) => {
                return Err(self.invalid(
                    "indirect.near",
                    format!("expected a number (in units of σ) or \"all\", got `{w}`"),
                ))
            }
        };
        let opening = self.positive("indirect.opening", d.opening.unwrap_or(DEFAULT_OPENING))?;
        if near.is_some() && mode == IndirectMode::PerFragment {
            return Err(self.invalid(
                "indirect.near",
                "the per-fragment baseline (the thesis's lists) has no far field; use `indirect.mode = \"per-leaf\"` or `indirect.near = \"all\"`".to_string(),
            ));
        }
        let grouped = match d.receivers.as_deref().unwrap_or("grouped") {
            "grouped" => true,
            "single" => false,
            o => {
                return Err(self.invalid(
                    "indirect.receivers",
                    format!("unknown receivers `{o}` (expected grouped or single)"),
                ))
            }
        };
        let min_aggregate = match d.min_aggregate {
            None => super::DEFAULT_MIN_AGGREGATE,
            Some(v) if (1..=u32::MAX as i64).contains(&v) => v as u32,
            Some(v) => {
                return Err(self.invalid(
                    "indirect.min_aggregate",
                    format!("expected a sender count of at least 1, got {v}"),
                ))
            }
        };
        Ok(Indirect {
            near,
            opening,
            grouped,
            cache: d.cache.unwrap_or(true),
            min_aggregate,
            ground: d.ground.unwrap_or(true),
            black_ground_joins: false,
            ground_sigma: match d.ground_sigma {
                None => GroundSigma::Auto,
                Some(SigmaFile::Number(v)) => {
                    GroundSigma::Fixed(self.positive("indirect.ground_sigma", v)?)
                }
                Some(SigmaFile::Word(w)) if w == "auto" => GroundSigma::Auto,
                Some(SigmaFile::Word(w)) if w == "widest" => GroundSigma::Widest,
                Some(SigmaFile::Word(w)) => {
                    return Err(self.invalid(
                        "indirect.ground_sigma",
                        format!("expected a number (m), \"auto\" or \"widest\", got `{w}`"),
                    ))
                }
            },
            bark: d.bark.unwrap_or(true),
            kernel,
            sigma,
            cutoff: self.non_negative("indirect.cutoff", d.cutoff.unwrap_or(3.0))?,
            bounces: match d.bounces {
                None => Bounces::Auto,
                Some(CountFile::Word(w)) if w == "auto" => Bounces::Auto,
                Some(CountFile::Number(n)) => {
                    Bounces::Fixed(self.range_int("indirect.bounces", n, 0, 64)? as u32)
                }
                Some(CountFile::Word(w)) => {
                    return Err(self.invalid(
                        "indirect.bounces",
                        format!("expected a count (0 to 64) or \"auto\", got `{w}`"),
                    ))
                }
            },
            mode,
        })
    }

    fn render(&self, r: RenderFile) -> Result<RenderSettings, SceneError> {
        let sun_visibility = match r.sun_visibility.as_deref().unwrap_or("shadow-map") {
            "shadow-map" => SunVisibility::ShadowMap,
            "density" => SunVisibility::Density,
            "hybrid" => SunVisibility::Hybrid,
            o => {
                return Err(self.invalid(
                    "render.sun_visibility",
                    format!("unknown mode `{o}` (expected shadow-map, density or hybrid)"),
                ))
            }
        };
        Ok(RenderSettings {
            shadow_map: match r.shadow_map {
                None => ShadowMapSize::Auto,
                Some(CountFile::Word(w)) if w == "auto" => ShadowMapSize::Auto,
                Some(CountFile::Number(n)) => {
                    ShadowMapSize::Texels(self.range_int("render.shadow_map", n, 16, 16384)? as u32)
                }
                Some(CountFile::Word(w)) => {
                    return Err(self.invalid(
                        "render.shadow_map",
                        format!("expected texels per side (16 to 16384) or \"auto\", got `{w}`"),
                    ))
                }
            },
            sun_visibility,
            extinction: self.non_negative("render.extinction", r.extinction.unwrap_or(0.5))?,
            supersample: self.range_int(
                "render.supersample",
                r.supersample.unwrap_or(DEFAULT_SUPERSAMPLE),
                1,
                8,
            )? as u32,
            outputs: match r.outputs.as_deref().unwrap_or("auto") {
                "auto" => OutputImages::Auto,
                "components" => OutputImages::Components,
                o => {
                    return Err(self.invalid(
                        "render.outputs",
                        format!("unknown choice `{o}` (expected auto or components)"),
                    ))
                }
            },
            msaa: match r.msaa.unwrap_or(DEFAULT_MSAA) {
                m @ (1 | 4) => m as u32,
                m => {
                    return Err(self.invalid(
                        "render.msaa",
                        format!("{m} coverage samples (expected 1 or 4)"),
                    ))
                }
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(text: &str, sets: &[&str]) -> Result<Scene, SceneError> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scene::from_toml(text, "t.toml", Path::new("/scenes"), &sets)
    }

    #[test]
    fn default_scene_parses() {
        let s = Scene::default_forest(&[]).expect("default scene");
        assert!(s.species.len() >= 2);
        assert!(s.sun.is_some() && s.sky.is_some() && s.ground.is_some());
    }

    #[test]
    fn unknown_key_names_key_and_position() {
        let e = parse_str("[camera]\nwidht = 3\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml:2:1"), "{e}");
        assert!(e.contains("widht"), "{e}");
    }

    #[test]
    fn syntax_error_has_line_column() {
        let e = parse_str("[sun]\nelevation_deg = = 3\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml:2:"), "{e}");
    }

    #[test]
    fn energy_violation_names_key() {
        let e = parse_str(
            "[[species]]\nname='a'\nleaf_reflectance=[0.6,0.6,0.6]\nleaf_transmittance=[0.5,0.1,0.1]\n",
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("species[0].leaf_reflectance") && e.contains("exceeds 1"),
            "{e}"
        );
    }

    #[test]
    fn nan_and_negative_rejected() {
        let e = parse_str("[camera]\nview_size = 10.0\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("camera.view_size") && e.contains("orthographic"),
            "{e}"
        );
        let e = parse_str("[camera]\nprojection = \"fisheye\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("camera.projection") && e.contains("fisheye"),
            "{e}"
        );
        let e = parse_str(
            "[camera]\nprojection = \"orthographic\"\nview_size = 0.0\n",
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("camera.view_size") && e.contains("> 0"), "{e}");
        // The default view size frames what the perspective camera frames at the target.
        let s = parse_str("[camera]\nprojection = \"orthographic\"\n", &[]).expect("valid");
        let c = &s.camera;
        let want = 2.0 * (c.target - c.eye).length() * (c.vfov_deg.to_radians() * 0.5).tan();
        assert_eq!(
            s.camera.projection,
            Projection::Orthographic { height: want }
        );
        let e = parse_str("[ground]\nsize = nan\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("ground.size") && e.contains("finite"), "{e}");
        let e = parse_str("[ground]\nsize = -3.0\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("ground.size") && e.contains("> 0"), "{e}");
    }

    #[test]
    fn overrides_apply_with_toml_values_and_bare_words() {
        let s = parse_str(
            "[[species]]\nname='oak'\n[indirect]\nsigma=1.0\n",
            &[
                "indirect.sigma=auto",
                "sun.irradiance=[1,2,3]",
                "species.oak.leaves=42",
                "indirect.mode=per-fragment",
            ],
        )
        .unwrap();
        assert_eq!(s.indirect.sigma, Sigma::Auto);
        assert_eq!(s.indirect.mode, IndirectMode::PerFragment);
        assert_eq!(s.sun.unwrap().irradiance, Vec3::new(1.0, 2.0, 3.0));
        match &s.species[0].source {
            SpeciesSource::Procedural { leaves, .. } => assert_eq!(*leaves, 42),
            o => panic!("{o:?}"),
        }
    }

    #[test]
    fn far_field_receivers_and_aggregate_size_are_checked() {
        let s = parse_str("", &[]).unwrap();
        assert!(s.indirect.grouped);
        assert_eq!(
            s.indirect.min_aggregate,
            super::super::DEFAULT_MIN_AGGREGATE
        );
        let s = parse_str(
            "",
            &["indirect.receivers=single", "indirect.min_aggregate=16"],
        )
        .unwrap();
        assert!(!s.indirect.grouped);
        assert_eq!(s.indirect.min_aggregate, 16);
        let e = parse_str("[indirect]\nreceivers = 'both'\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("indirect.receivers") && e.contains("both"),
            "{e}"
        );
        for bad in ["0", "-3"] {
            let e = parse_str(&format!("[indirect]\nmin_aggregate = {bad}\n"), &[])
                .unwrap_err()
                .to_string();
            assert!(e.contains("indirect.min_aggregate"), "{bad}: {e}");
        }
        // Not an integer: the parser's type error, at its line (as for every integer key).
        let e = parse_str("[indirect]\nmin_aggregate = 2.5\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains(":2:") && e.contains("2.5"), "{e}");
    }

    #[test]
    fn outputs_are_auto_or_components() {
        let s = parse_str("", &[]).unwrap();
        assert_eq!(s.render.outputs, OutputImages::Auto);
        let s = parse_str("[render]\noutputs = \"components\"\n", &[]).unwrap();
        assert_eq!(s.render.outputs, OutputImages::Components);
        let e = parse_str("", &["render.outputs=total"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("render.outputs") && e.contains("expected auto or components"),
            "{e}"
        );
    }

    #[test]
    fn the_shadow_map_is_texels_or_auto() {
        let s = parse_str("", &[]).unwrap();
        assert_eq!(s.render.shadow_map, ShadowMapSize::Auto);
        let s = parse_str("[render]\nshadow_map = 4096\n", &[]).unwrap();
        assert_eq!(s.render.shadow_map, ShadowMapSize::Texels(4096));
        let s = parse_str("[render]\nshadow_map = 1024\n", &["render.shadow_map=auto"]).unwrap();
        assert_eq!(s.render.shadow_map, ShadowMapSize::Auto);
        for (bad, says) in [
            ("8", "must be in 16..=16384, got 8"),
            ("99999", "must be in 16..=16384"),
            (
                "many",
                "expected texels per side (16 to 16384) or \"auto\", got `many`",
            ),
            ("2048.5", "got `2048.5`"),
            ("[1]", "expected an integer or a word such as \"auto\""),
        ] {
            let e = parse_str("", &[&format!("render.shadow_map={bad}")])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("render.shadow_map") && e.contains(says),
                "{bad}: {e}"
            );
        }
        let e = parse_str("", &["indirect.sigma=[1]"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("a number or a word such as \"auto\""), "{e}");
        // σ's two automatic rules by name; any other word names both.
        let s = parse_str("", &["indirect.sigma=mean-free-path"]).unwrap();
        assert_eq!(s.indirect.sigma, Sigma::MeanFreePath);
        let e = parse_str("", &["indirect.sigma=free-path"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("indirect.sigma")
                && e.contains("\"auto\" or \"mean-free-path\"")
                && e.contains("free-path"),
            "{e}"
        );
    }

    #[test]
    fn msaa_is_one_or_four_coverage_samples() {
        let s = parse_str("", &[]).unwrap();
        assert_eq!(s.render.msaa as i64, super::DEFAULT_MSAA);
        let s = parse_str("[render]\nmsaa = 4\n", &[]).unwrap();
        assert_eq!(s.render.msaa, 4);
        for bad in ["0", "2", "8", "-4"] {
            let e = parse_str("", &[&format!("render.msaa={bad}")])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("render.msaa") && e.contains("expected 1 or 4"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn override_of_unknown_key_is_rejected() {
        let e = parse_str("", &["camera.fov=3"]).unwrap_err().to_string();
        assert!(e.contains("--set") && e.contains("fov"), "{e}");
    }

    #[test]
    fn relative_paths_resolve_against_scene_folder() {
        let s = parse_str(
            "[[species]]\nname='t'\nobj='trees/a.obj'\nleaf_material='L'\n",
            &[],
        )
        .unwrap();
        match &s.species[0].source {
            SpeciesSource::Obj { path, .. } => assert_eq!(path, Path::new("/scenes/trees/a.obj")),
            o => panic!("{o:?}"),
        }
    }

    #[test]
    fn obj_leaf_materials_and_up_axis() {
        let obj =
            |extra: &str| parse_str(&format!("[[species]]\nname='t'\nobj='a.obj'\n{extra}"), &[]);
        let source = |extra: &str| obj(extra).unwrap().species[0].source.clone();
        match source("leaf_material='Leaf*'\n") {
            SpeciesSource::Obj {
                leaf_material, up, ..
            } => {
                assert_eq!(leaf_material, LeafMaterials::named("Leaf*"));
                assert_eq!(up, UpAxis::Y);
            }
            o => panic!("{o:?}"),
        }
        match source("leaf_material=['a', 'b*']\nup='z'\n") {
            SpeciesSource::Obj {
                leaf_material, up, ..
            } => {
                assert_eq!(
                    leaf_material,
                    LeafMaterials::Named(vec!["a".into(), "b*".into()])
                );
                assert_eq!(up, UpAxis::Z);
            }
            o => panic!("{o:?}"),
        }
        match source("") {
            SpeciesSource::Obj { leaf_material, .. } => {
                assert_eq!(leaf_material, LeafMaterials::AlphaMapped)
            }
            o => panic!("{o:?}"),
        }
        for (bad, key) in [
            ("leaf_material=[]\n", "species[0].leaf_material"),
            ("leaf_material=['a', ' ']\n", "species[0].leaf_material"),
            ("up='x'\n", "species[0].up"),
        ] {
            let e = obj(bad).unwrap_err().to_string();
            assert!(e.contains(key), "{bad}: {e}");
        }
    }

    #[test]
    fn leaf_cloud_species() {
        let s = parse_str(
            "[[species]]\nname='c'\nleaf_cloud='rami/hom.txt'\nup='z'\nscale=2\n",
            &[],
        )
        .unwrap();
        let g = parse_str(
            "[[species]]\nname='g'\ngltf='t/a.glb'\nleaf_material='L*'\n",
            &[],
        )
        .unwrap();
        assert_eq!(
            g.species[0].source,
            SpeciesSource::Gltf {
                path: Path::new("/scenes/t/a.glb").to_path_buf(),
                leaf_material: LeafMaterials::named("L*"),
                scale: 1.0,
                up: UpAxis::Y,
                alpha_cutoff: None,
            }
        );
        assert_eq!(
            s.species[0].source,
            SpeciesSource::LeafCloud {
                path: Path::new("/scenes/rami/hom.txt").to_path_buf(),
                scale: 2.0,
                up: UpAxis::Z,
            }
        );
        for (bad, key) in [
            ("leaf_cloud='a.txt'\nobj='a.obj'\n", "species[0].leaf_cloud"),
            ("obj='a.obj'\nalpha_cutoff=1.5\n", "species[0].alpha_cutoff"),
            ("gltf='a.glb'\nobj='a.obj'\n", "species[0].gltf"),
            (
                "gltf='a.glb'\ngenerator='procedural'\n",
                "species[0].generator",
            ),
            (
                "leaf_cloud='a.txt'\ngenerator='procedural'\n",
                "species[0].generator",
            ),
            ("leaf_cloud='a.txt'\nup='q'\n", "species[0].up"),
            ("leaf_cloud='a.txt'\nscale=0\n", "species[0].scale"),
        ] {
            let e = parse_str(&format!("[[species]]\nname='c'\n{bad}"), &[])
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{bad}: {e}");
        }
    }

    #[test]
    fn camera_eye_equal_target_rejected() {
        let e = parse_str("[camera]\neye=[1,2,3]\ntarget=[1,2,3]\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("camera.target"), "{e}");
    }

    #[test]
    fn sun_direction_convention() {
        let s = Sun {
            elevation_deg: 0.0,
            azimuth_deg: 90.0,
            irradiance: Vec3::ONE,
        };
        assert!((s.direction() - DVec3::X).length() < 1e-12, "east is +X");
        let s = Sun {
            elevation_deg: 0.0,
            azimuth_deg: 0.0,
            irradiance: Vec3::ONE,
        };
        assert!((s.direction() + DVec3::Z).length() < 1e-12, "north is -Z");
    }
}
