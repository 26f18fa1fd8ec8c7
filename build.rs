//! Compiles every GLSL shader in `glsl/` with shaderc (glslang), once per variant the renderer can
//! ask for, warnings as errors: a broken shader fails `cargo build` with its file and line.
//! The SPIR-V is embedded through `$OUT_DIR/shaders.rs` (no SPIR-V is committed).

use std::path::{Path, PathBuf};

/// (file, variant name, macro definitions). A variant's name is what `gpu::shaders::spirv` takes.
type Variant = (&'static str, String, Vec<(String, String)>);

fn variants() -> Vec<Variant> {
    let mut v = Vec::new();
    let plain = |f: &'static str| (f, f.to_string(), Vec::new());
    // Leaves fetch their E_ind per vertex (LEAF_IND 1) in per-leaf mode, bark vertices their
    // exchange element's (BARK_IND 1) when bark is exchanged: ind0 (no per-leaf E_ind), ind1
    // (leaves), ind3 (leaves and bark), as scene.frag's IND_MODE.
    for (name, leaf, bark) in [("ind0", 0, 0), ("ind1", 1, 0), ("ind3", 1, 1)] {
        v.push((
            "scene.vert",
            format!("scene.vert/{name}"),
            vec![
                ("LEAF_IND".into(), leaf.to_string()),
                ("BARK_IND".into(), bark.to_string()),
            ],
        ));
    }
    // The forward pass's depth pre-pass: the position and the uv alone.
    v.push((
        "scene.vert",
        "scene.vert/depth".to_string(),
        vec![("DEPTH_ONLY".into(), "1".into())],
    ));
    v.push(plain("shadow.vert"));
    v.push(plain("shadow.frag"));
    v.push(plain("scene_depth.frag"));
    v.push(plain("sky.vert"));
    // The sky background writes the sky component, attachment 1 when a sun image precedes it, and
    // zero into the indirect image when there is one.
    for loc in 0..2 {
        for ind in 0..2 {
            v.push((
                "sky.frag",
                format!("sky.frag/loc{loc}_ind{ind}"),
                vec![
                    ("SKY_LOCATION".into(), loc.to_string()),
                    ("HAS_IND".into(), ind.to_string()),
                ],
            ));
        }
    }
    // Forward shading and per-leaf direct light: sun visibility 0 = no sun, 1 = unoccluded,
    // 2 = shadow map, 3 = density, 4 = hybrid; sky 0 = none, 1 = sky without visibility, 2 = sky
    // with canopy visibility; indirect 0 = none, 1 = per leaf, 2 = per fragment, 3 = per leaf with
    // bark elements (paired with scene.vert/ind3).
    for sun in 0..5 {
        for sky in 0..3 {
            if sun == 0 && sky == 0 {
                continue; // nothing lights the scene: no forward pass, no exchange
            }
            let modes = vec![
                ("SUN_MODE".to_string(), sun.to_string()),
                ("SKY_MODE".to_string(), sky.to_string()),
            ];
            // TOTAL_ONLY 1: one image, the components' sum (passes::scene::Outputs::Total).
            for ind in 0..4 {
                for total in 0..2 {
                    let mut d = modes.clone();
                    d.push(("IND_MODE".into(), ind.to_string()));
                    d.push(("TOTAL_ONLY".into(), total.to_string()));
                    let suffix = if total == 1 { "_total" } else { "" };
                    v.push((
                        "scene.frag",
                        format!("scene.frag/sun{sun}_sky{sky}_ind{ind}{suffix}"),
                        d,
                    ));
                }
            }
            // IRRADIANCE 1: the direct irradiance of each face is written too (per-leaf fluxes,
            // `sylva render --leaf-flux`).
            let mut with_irradiance = modes.clone();
            with_irradiance.push(("IRRADIANCE".into(), "1".into()));
            v.push((
                "leaf_direct.comp",
                format!("leaf_direct.comp/sun{sun}_sky{sky}_irradiance"),
                with_irradiance,
            ));
            v.push((
                "leaf_direct.comp",
                format!("leaf_direct.comp/sun{sun}_sky{sky}"),
                modes,
            ));
        }
    }
    // The exchange: neighbours from the grid (tree 0), the octree pair by pair (1) or with far
    // aggregates (2); the last bounce writes no next exitance.
    // With the ground in the exchange (GROUND 1) the other elements take its light through the
    // ground-plane term, and its patches weight each sender by the sender's view of the ground.
    // Grouped receivers (tree 3, and 4 with aggregates) share one interaction list per group.
    // Grouped receivers run LANES invocations per group of 32: 8 on a CPU device (each holds
    // 4 receivers, so a sender it loads serves 4), 32 elsewhere (one receiver each).
    for tree in 0..5 {
        for next in 0..2 {
            for ground in 0..2 {
                let lanes: &[u32] = if tree >= 3 { &[8, 32] } else { &[0] };
                // Grouped receivers may cache their pair weights (PAIR_CACHE 1 writes them
                // while gathering, 2 reads them; docs/indirect.md "Cached pair weights").
                let caches: &[u32] = if tree >= 3 { &[0, 1, 2] } else { &[0] };
                for &l in lanes {
                    for &cache in caches {
                        let mut d = vec![
                            ("TREE".into(), tree.to_string()),
                            ("NEXT_BOUNCE".into(), next.to_string()),
                            ("GROUND".into(), ground.to_string()),
                        ];
                        let mut name =
                            format!("indirect.comp/tree{tree}_next{next}_ground{ground}");
                        if l > 0 {
                            d.push(("LANES".into(), format!("{l}u")));
                            name += &format!("_lanes{l}");
                        }
                        if cache > 0 {
                            d.push(("PAIR_CACHE".into(), cache.to_string()));
                            // One texel per invocation and term: its receivers' 16-bit codes.
                            let format = if l == 8 { "rgba16ui" } else { "r16ui" };
                            d.push(("PAIR_CODE_FORMAT".into(), format.into()));
                            name += &format!("_cache{cache}");
                        }
                        v.push(("indirect.comp", name, d));
                    }
                }
            }
        }
    }
    v.push(plain("node_exitance.comp"));
    v.push(plain("sender_exitance.comp"));
    // The roofline's kernels (`sylva bench --roofline`).
    v.push(plain("roofline_fma.comp"));
    v.push(plain("roofline_copy.comp"));
    // Supersample resolve and tone map: how many images the forward pass writes (one per light
    // component, or their sum alone).
    for images in 1..=3 {
        for file in ["resolve.comp", "tonemap.comp"] {
            v.push((
                file,
                format!("{file}/images{images}"),
                vec![("IMAGES".into(), images.to_string())],
            ));
        }
    }
    v
}

fn main() {
    let glsl = Path::new("glsl");
    println!("cargo:rerun-if-changed=glsl");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let compiler = shaderc::Compiler::new().expect("shaderc compiler (install libshaderc-dev)");
    let mut table = String::from("/// (variant name, SPIR-V bytes), generated by build.rs.\npub static SHADERS: &[(&str, &[u8])] = &[\n");
    let mut failed = Vec::new();
    for (file, name, defines) in variants() {
        let path = glsl.join(file);
        let source = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: cannot read: {e}", path.display()));
        let kind = match path.extension().and_then(|e| e.to_str()) {
            Some("vert") => shaderc::ShaderKind::Vertex,
            Some("frag") => shaderc::ShaderKind::Fragment,
            Some("comp") => shaderc::ShaderKind::Compute,
            _ => panic!("{}: unknown shader stage", path.display()),
        };
        let mut opts = shaderc::CompileOptions::new().expect("shaderc options");
        opts.set_target_env(
            shaderc::TargetEnv::Vulkan,
            shaderc::EnvVersion::Vulkan1_2 as u32,
        );
        opts.set_warnings_as_errors();
        opts.set_optimization_level(shaderc::OptimizationLevel::Performance);
        opts.set_generate_debug_info();
        for (k, v) in &defines {
            opts.add_macro_definition(k, Some(v));
        }
        let dir = glsl.to_path_buf();
        opts.set_include_callback(move |req, _ty, _src, _depth| {
            let p = dir.join(req);
            std::fs::read_to_string(&p)
                .map(|content| shaderc::ResolvedInclude {
                    resolved_name: p.display().to_string(),
                    content,
                })
                .map_err(|e| format!("{}: {e}", p.display()))
        });
        match compiler.compile_into_spirv(
            &source,
            kind,
            &path.display().to_string(),
            "main",
            Some(&opts),
        ) {
            Ok(art) => {
                let spv = out.join(format!("{}.spv", name.replace(['/', '.'], "_")));
                std::fs::write(&spv, art.as_binary_u8()).expect("write SPIR-V");
                table.push_str(&format!(
                    "    ({name:?}, include_bytes!({:?})),\n",
                    spv.display().to_string()
                ));
            }
            Err(e) => failed.push(format!("variant `{name}`:\n{e}")),
        }
    }
    if !failed.is_empty() {
        for f in &failed {
            println!("cargo:warning={}", f.replace('\n', " | "));
        }
        panic!("shader compilation failed:\n{}", failed.join("\n"));
    }
    table.push_str("];\n");
    std::fs::write(out.join("shaders.rs"), table).expect("write shaders.rs");
}
