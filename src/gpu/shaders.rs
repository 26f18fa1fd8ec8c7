//! SPIR-V compiled from `glsl/` by build.rs, one entry per variant.

use super::{GpuError, GpuResult};

include!(concat!(env!("OUT_DIR"), "/shaders.rs"));

/// SPIR-V words of a shader variant (e.g. `"scene.frag/sun2_sky1"`).
pub fn spirv(name: &str) -> GpuResult<Vec<u32>> {
    let bytes = SHADERS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, b)| *b)
        .ok_or_else(|| GpuError::MissingShader(name.to_string()))?;
    ash::util::read_spv(&mut std::io::Cursor::new(bytes))
        .map_err(|_| GpuError::MissingShader(format!("{name} (malformed SPIR-V)")))
}
