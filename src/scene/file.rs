//! The scene file as written (docs/scene.md): serde structs that mirror the TOML one to one.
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
    pub display: Option<String>,
    pub metering: Option<String>,
    pub projection: Option<String>,
    pub view_size: Option<f64>,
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
    pub rotation_deg: Option<f64>,
    pub scale: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct GroundFile {
    pub size: Option<f64>,
    pub albedo: Option<[f64; 3]>,
    pub patch_size: Option<f64>,
    pub extent: Option<String>,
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
    /// One name (pattern) or a list of them.
    pub leaf_material: Option<OneOrMany>,
    pub scale: Option<f64>,
    /// "y" | "z".
    pub up: Option<String>,
    pub leaf_cloud: Option<String>,
    pub gltf: Option<String>,
    /// The alpha test's threshold in [0, 1] for textured leaves.
    pub alpha_cutoff: Option<f64>,
}

/// A string or an array of strings.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum OneOrMany {
    One(String),
    Many(Vec<String>),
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

/// An integer count or a word (`render.shadow_map`: texels per side or "auto"; `indirect.bounces`).
#[derive(Debug, Clone)]
pub enum CountFile {
    Number(i64),
    Word(String),
}

/// `sigma` is a number or the string "auto" (and `near` a number or "all").
#[derive(Debug, Clone)]
pub enum SigmaFile {
    Number(f64),
    Word(String),
}

/// A number or a word, with an error that says so (serde's untagged enums say only that no
/// variant matched).
struct NumberOrWord<T>(std::marker::PhantomData<T>, &'static str);

impl<T: From<f64> + From<i64> + From<String>> serde::de::Visitor<'_> for NumberOrWord<T> {
    type Value = T;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(self.1)
    }
    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<T, E> {
        Ok(T::from(v))
    }
    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<T, E> {
        i64::try_from(v)
            .map(T::from)
            .map_err(|_| E::invalid_value(serde::de::Unexpected::Unsigned(v), &self))
    }
    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<T, E> {
        Ok(T::from(v))
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<T, E> {
        Ok(T::from(v.to_owned()))
    }
}

impl From<i64> for CountFile {
    fn from(v: i64) -> Self {
        CountFile::Number(v)
    }
}
impl From<f64> for CountFile {
    /// A whole float is the integer; any other is kept as a word for the validator to refuse by
    /// name.
    fn from(v: f64) -> Self {
        if v.fract() == 0.0 && v.abs() < 9.0e15 {
            CountFile::Number(v as i64)
        } else {
            CountFile::Word(v.to_string())
        }
    }
}
impl From<String> for CountFile {
    fn from(v: String) -> Self {
        CountFile::Word(v)
    }
}
impl<'de> Deserialize<'de> for CountFile {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumberOrWord(
            std::marker::PhantomData,
            "an integer or a word such as \"auto\"",
        ))
    }
}

impl From<i64> for SigmaFile {
    fn from(v: i64) -> Self {
        SigmaFile::Number(v as f64)
    }
}
impl From<f64> for SigmaFile {
    fn from(v: f64) -> Self {
        SigmaFile::Number(v)
    }
}
impl From<String> for SigmaFile {
    fn from(v: String) -> Self {
        SigmaFile::Word(v)
    }
}
impl<'de> Deserialize<'de> for SigmaFile {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumberOrWord(
            std::marker::PhantomData,
            "a number or a word such as \"auto\"",
        ))
    }
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct IndirectFile {
    pub kernel: Option<String>,
    pub sigma: Option<SigmaFile>,
    pub cutoff: Option<f64>,
    pub bounces: Option<CountFile>,
    pub mode: Option<String>,
    pub near: Option<SigmaFile>,
    pub opening: Option<f64>,
    pub receivers: Option<String>,
    pub cache: Option<bool>,
    pub min_aggregate: Option<i64>,
    pub ground: Option<bool>,
    pub bark: Option<bool>,
    pub ground_sigma: Option<SigmaFile>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RenderFile {
    pub shadow_map: Option<CountFile>,
    pub sun_visibility: Option<String>,
    pub extinction: Option<f64>,
    pub supersample: Option<i64>,
    pub msaa: Option<i64>,
    pub outputs: Option<String>,
}

/// The tables of a scene file and the keys each accepts, from the serde structs themselves
/// (what `deny_unknown_fields` checks against): `(table, keys)` for every table of
/// [`SceneFile`] (`species` and `tree` are arrays of tables). (The parser's own errors list the
/// keys a table accepts; the documentation test checks docs/scene.md against these.)
pub fn scene_keys() -> Vec<(&'static str, &'static [&'static str])> {
    let tables = fields_of::<SceneFile>();
    tables
        .iter()
        .map(|&t| {
            let keys = match t {
                "camera" => fields_of::<CameraFile>(),
                "sun" => fields_of::<SunFile>(),
                "sky" => fields_of::<SkyFile>(),
                "ground" => fields_of::<GroundFile>(),
                "species" => fields_of::<SpeciesFile>(),
                "tree" => fields_of::<TreeFile>(),
                "forest" => fields_of::<ForestFile>(),
                "indirect" => fields_of::<IndirectFile>(),
                "render" => fields_of::<RenderFile>(),
                other => panic!("scene_keys: table `{other}` of SceneFile has no entry here"),
            };
            (t, keys)
        })
        .collect()
}

/// The field names a derived `Deserialize` struct accepts: a deserializer that records what
/// `deserialize_struct` is asked for and stops there.
fn fields_of<T: serde::de::DeserializeOwned>() -> &'static [&'static str] {
    use serde::de::{Error, Visitor};
    struct Recorder(std::cell::Cell<&'static [&'static str]>);
    impl<'de> serde::Deserializer<'de> for &Recorder {
        type Error = serde::de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(Self::Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _name: &'static str,
            fields: &'static [&'static str],
            _visitor: V,
        ) -> Result<V::Value, Self::Error> {
            self.0.set(fields);
            Err(Self::Error::custom("fields recorded"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
            option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
            ignored_any
        }
    }
    let r = Recorder(std::cell::Cell::new(&[]));
    let _ = T::deserialize(&r);
    r.0.get()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/scene.md documents every key the parser accepts, as `` `table.key` ``, and names no
    /// key the parser would refuse.
    #[test]
    fn every_scene_key_is_documented_and_every_documented_key_exists() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/scene.md");
        let doc = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let keys = scene_keys();
        assert!(keys.len() >= 9 && keys.iter().all(|(_, k)| !k.is_empty()));
        let mut missing = Vec::new();
        for (table, names) in &keys {
            for name in names.iter() {
                if !doc.contains(&format!("`{table}.{name}`")) {
                    missing.push(format!("{table}.{name}"));
                }
            }
        }
        assert!(missing.is_empty(), "{path} does not document {missing:?}");
        // Every backticked `table.key` of a known table names a real key.
        let mut unknown = Vec::new();
        for token in doc.split('`').skip(1).step_by(2) {
            let Some((table, key)) = token.split_once('.') else {
                continue;
            };
            let Some((_, names)) = keys.iter().find(|(t, _)| *t == table) else {
                continue;
            };
            let key = key.split(['=', ' ', '[']).next().unwrap_or_default();
            let is_word =
                !key.is_empty() && key.chars().all(|c| c.is_ascii_lowercase() || c == '_');
            if is_word && !names.contains(&key) {
                unknown.push(token.to_string());
            }
        }
        assert!(
            unknown.is_empty(),
            "{path} names keys the parser does not accept: {unknown:?}"
        );
    }
}
