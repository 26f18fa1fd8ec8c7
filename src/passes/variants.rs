// The shader variants, declared once: each kind's key (the name a pass asks `gpu::shaders::spirv`
// for) and its macro definitions, for the passes (which name the variant they need) and for
// build.rs (which `include!`s this file and compiles every variant of `all()`). Plain std Rust, no
// inner attributes: it is compiled in both places.

/// One compiled shader: its GLSL file in `glsl/`, its key and its macro definitions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Variant {
    pub file: &'static str,
    pub key: String,
    pub defines: Vec<(String, String)>,
}

impl Variant {
    fn new(file: &'static str, key: String, defines: &[(&str, String)]) -> Variant {
        Variant {
            file,
            key,
            defines: defines
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect(),
        }
    }

    /// A shader of one variant: its key is its file's name.
    fn plain(file: &'static str) -> Variant {
        Variant::new(file, file.to_string(), &[])
    }
}

/// `scene.vert`: the shading pass's vertex stage by what it fetches per vertex (`ind` as
/// scene.frag's `IND_MODE`: 0 nothing, 1 the leaves' E_ind, 3 the leaves' and the bark vertices'),
/// or the depth pre-pass (the position and the uv alone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneVert {
    Shading { ind: u32 },
    Depth,
}

impl SceneVert {
    pub fn variant(self) -> Variant {
        match self {
            SceneVert::Shading { ind } => Variant::new(
                "scene.vert",
                format!("scene.vert/ind{ind}"),
                &[
                    ("LEAF_IND", ((ind >= 1) as u32).to_string()),
                    ("BARK_IND", ((ind == 3) as u32).to_string()),
                ],
            ),
            SceneVert::Depth => Variant::new(
                "scene.vert",
                "scene.vert/depth".into(),
                &[("DEPTH_ONLY", "1".into())],
            ),
        }
    }
}

/// `scene.frag`: sun visibility (0 none, 1 unoccluded, 2 shadow map, 3 density, 4 hybrid), sky
/// (0 none, 1 without visibility, 2 through the canopy's), indirect (0 none, 1 per leaf, 2 per
/// fragment, 3 per leaf with bark elements), and the total alone in one image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneFrag {
    pub sun: u32,
    pub sky: u32,
    pub ind: u32,
    pub total: bool,
}

impl SceneFrag {
    pub fn variant(self) -> Variant {
        let SceneFrag {
            sun,
            sky,
            ind,
            total,
        } = self;
        Variant::new(
            "scene.frag",
            format!(
                "scene.frag/sun{sun}_sky{sky}_ind{ind}{}",
                if total { "_total" } else { "" }
            ),
            &[
                ("SUN_MODE", sun.to_string()),
                ("SKY_MODE", sky.to_string()),
                ("IND_MODE", ind.to_string()),
                ("TOTAL_ONLY", (total as u32).to_string()),
            ],
        )
    }
}

/// `sky.frag`: the sky component at attachment `loc` (1 when a sun image precedes it), and zero
/// into the indirect image when there is one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkyFrag {
    pub loc: u32,
    pub ind: bool,
}

impl SkyFrag {
    pub fn variant(self) -> Variant {
        let ind = self.ind as u32;
        Variant::new(
            "sky.frag",
            format!("sky.frag/loc{}_ind{ind}", self.loc),
            &[
                ("SKY_LOCATION", self.loc.to_string()),
                ("HAS_IND", ind.to_string()),
            ],
        )
    }
}

/// `leaf_direct.comp`: sun and sky as [`SceneFrag`]'s; with `irradiance` each face's direct
/// irradiance is written too (per-leaf fluxes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeafDirect {
    pub sun: u32,
    pub sky: u32,
    pub irradiance: bool,
}

impl LeafDirect {
    pub fn variant(self) -> Variant {
        let LeafDirect {
            sun,
            sky,
            irradiance,
        } = self;
        let mut defines = vec![("SUN_MODE", sun.to_string()), ("SKY_MODE", sky.to_string())];
        if irradiance {
            defines.push(("IRRADIANCE", "1".into()));
        }
        Variant::new(
            "leaf_direct.comp",
            format!(
                "leaf_direct.comp/sun{sun}_sky{sky}{}",
                if irradiance { "_irradiance" } else { "" }
            ),
            &defines,
        )
    }
}

/// `indirect.comp`: neighbours from the grid (tree 0), the octree pair by pair (1) or with far
/// aggregates (2), grouped receivers (3, and 4 with aggregates); whether the dispatch writes the
/// next bounce's exitance; the ground in the exchange; LANES invocations per group of 32 (grouped
/// receivers: 8 on a CPU device, each holding 4 receivers, 32 elsewhere; 0 otherwise); the pair
/// cache (0 none, 1 written while gathering, 2 read; docs/indirect.md "Cached pair weights").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Indirect {
    pub tree: u32,
    pub next: bool,
    pub ground: bool,
    pub lanes: u32,
    pub cache: u32,
}

impl Indirect {
    pub fn variant(self) -> Variant {
        let Indirect {
            tree,
            next,
            ground,
            lanes,
            cache,
        } = self;
        let (next, ground) = (next as u32, ground as u32);
        let mut key = format!("indirect.comp/tree{tree}_next{next}_ground{ground}");
        let mut defines = vec![
            ("TREE", tree.to_string()),
            ("NEXT_BOUNCE", next.to_string()),
            ("GROUND", ground.to_string()),
        ];
        if lanes > 0 {
            defines.push(("LANES", format!("{lanes}u")));
            key += &format!("_lanes{lanes}");
        }
        if cache > 0 {
            defines.push(("PAIR_CACHE", cache.to_string()));
            // One texel per invocation and term: its receivers' 16-bit codes.
            let format = if lanes == 8 { "rgba16ui" } else { "r16ui" };
            defines.push(("PAIR_CODE_FORMAT", format.into()));
            key += &format!("_cache{cache}");
        }
        Variant::new("indirect.comp", key, &defines)
    }
}

/// `resolve.comp` and `tonemap.comp` over the forward pass's `images` images (one per light
/// component, or their sum alone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OverImages {
    pub file: &'static str,
    pub images: u32,
}

impl OverImages {
    pub const RESOLVE: &'static str = "resolve.comp";
    pub const TONEMAP: &'static str = "tonemap.comp";

    pub fn variant(self) -> Variant {
        Variant::new(
            self.file,
            format!("{}/images{}", self.file, self.images),
            &[("IMAGES", self.images.to_string())],
        )
    }
}

/// `node_exitance.comp`: the far field's aggregates, with the senders' views of the ground
/// averaged too when the ground's patches are in the exchange.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeExitance {
    pub ground: bool,
}

impl NodeExitance {
    pub fn variant(self) -> Variant {
        let ground = self.ground as u32;
        Variant::new(
            "node_exitance.comp",
            format!("node_exitance.comp/ground{ground}"),
            &[("GROUND", ground.to_string())],
        )
    }
}

/// Every variant a pass can ask for.
pub fn all() -> Vec<Variant> {
    let mut v: Vec<Variant> = [0, 1, 3]
        .into_iter()
        .map(|ind| SceneVert::Shading { ind }.variant())
        .collect();
    v.push(SceneVert::Depth.variant());
    for file in [
        "shadow.vert",
        "shadow.frag",
        "scene_depth.frag",
        "sky.vert",
        "sender_exitance.comp",
        // The roofline's kernels (`sylva bench --roofline`).
        "roofline_fma.comp",
        "roofline_copy.comp",
    ] {
        v.push(Variant::plain(file));
    }
    for loc in 0..2 {
        for ind in [false, true] {
            v.push(SkyFrag { loc, ind }.variant());
        }
    }
    for sun in 0..5 {
        for sky in 0..3 {
            if sun == 0 && sky == 0 {
                continue; // nothing lights the scene: no forward pass, no exchange
            }
            for ind in 0..4 {
                for total in [false, true] {
                    v.push(
                        SceneFrag {
                            sun,
                            sky,
                            ind,
                            total,
                        }
                        .variant(),
                    );
                }
            }
            for irradiance in [true, false] {
                v.push(
                    LeafDirect {
                        sun,
                        sky,
                        irradiance,
                    }
                    .variant(),
                );
            }
        }
    }
    for tree in 0..5 {
        let grouped = tree >= 3;
        let lanes: &[u32] = if grouped { &[8, 32] } else { &[0] };
        let caches: &[u32] = if grouped { &[0, 1, 2] } else { &[0] };
        for next in [false, true] {
            for ground in [false, true] {
                for &lanes in lanes {
                    for &cache in caches {
                        let i = Indirect {
                            tree,
                            next,
                            ground,
                            lanes,
                            cache,
                        };
                        v.push(i.variant());
                    }
                }
            }
        }
    }
    for ground in [false, true] {
        v.push(NodeExitance { ground }.variant());
    }
    for images in 1..=3 {
        for file in [OverImages::RESOLVE, OverImages::TONEMAP] {
            v.push(OverImages { file, images }.variant());
        }
    }
    v
}
