//! The approximation's flux budget over a periodic canopy plot (docs/canopy.md "The
//! approximation's flux budget"): the plot's cell tiled so that the middle cell has its
//! neighbours ([`Forest::tiled`]), lit by the sun alone, the exchange run one bounce per frame
//! (progressive bounces), and after each bounce every element's irradiance read back and summed
//! over the middle cell ([`crate::indirect::budget`]).

use super::{FrameRequest, RenderError, Renderer};
use crate::forest::canopy::{CanopyField, SkyViewFit};
use crate::forest::tiling::{leaf_heights, MiddleCell};
use crate::forest::Forest;
use crate::indirect::budget::{exchange_budget, ElementClass, ElementLight, ExchangeBudget};
use crate::indirect::{ExchangeElements, LeafOptics};
use crate::scene::{GroundExtent, GroundSigma, Scene};
use glam::Vec3;

/// The budget of a plot, per bounce count, as fractions of the incident sun flux.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PlotBudget {
    /// Side of the periodic cell (m).
    pub cell: f64,
    /// Cells per side of the tiled plot the approximation rendered.
    pub tiles: u32,
    /// The sun's flux onto the cell's top, `E_sun sin(elevation) · cell²` (W per band).
    pub incident: [f64; 3],
    /// Elements of the middle cell summed: leaves, ground patches, bark vertices.
    pub elements: [usize; 3],
    /// σ per species of the tiled plot's exchange (m).
    pub kernel_sigma: Vec<Option<f64>>,
    /// After 0, 1, …, `indirect.bounces` bounces.
    pub budgets: Vec<ExchangeBudget>,
    /// The leaves' absorption after the last bounce per height layer, as fractions of the
    /// incident flux (empty unless asked for).
    pub absorbed_by_layer: Vec<LayerAbsorption>,
    /// What the tiling could not do as the plot needs (too few tiles).
    pub warnings: Vec<String>,
}

/// The part of the incident flux the middle cell's leaves absorb in one height layer (m above
/// the ground), by the leaves' centres.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct LayerAbsorption {
    pub bottom: f64,
    pub top: f64,
    pub absorbed: [f64; 3],
}

/// Most cells per side [`auto_tiles`] chooses.
pub const MAX_AUTO_TILES: u32 = 9;

/// Cells per side for a plot whose canopy reaches `height` (m) over cells of side `cell`: the
/// smallest odd number that puts four canopy heights of neighbours around the middle cell (a
/// leaf at height `h` sends the part `h²/(h² + R²)` of its downward light beyond a distance `R`
/// on the soil: under 6 % at `R = 4h`), at most [`MAX_AUTO_TILES`].
pub fn auto_tiles(height: f64, cell: f64) -> u32 {
    wanted_tiles(height, cell).min(MAX_AUTO_TILES)
}

/// [`auto_tiles`] without its bound.
fn wanted_tiles(height: f64, cell: f64) -> u32 {
    let half = (4.0 * height.max(0.0) / cell).ceil().clamp(1.0, 1e6) as u32;
    2 * half + 1
}

/// A periodic plot made ready for the approximation: the forest tiled around its cell, and the
/// scene it is lit by — the sun alone, the ground as wide as the tiles, a black soil in the
/// exchange too, and `indirect.ground_sigma = "auto"` the tiled plot's side.
struct TiledPlot {
    lit: Scene,
    tiled: Forest,
    middle: MiddleCell,
    tiles: u32,
    sun: crate::scene::Sun,
    /// What the tiling could not do as the plot needs.
    warnings: Vec<String>,
}

impl TiledPlot {
    /// The sun's irradiance on a horizontal plane, `E_sun sin(elevation)` (W/m² per band).
    fn horizontal_irradiance(&self) -> glam::DVec3 {
        self.sun.irradiance.as_dvec3() * self.sun.elevation_deg.to_radians().sin()
    }

    fn new(
        scene: &Scene,
        forest: &Forest,
        tiles: Option<u32>,
        what: &str,
    ) -> Result<TiledPlot, RenderError> {
        let settings = |m: String| RenderError::Settings(format!("{}: {m}", scene.source));
        let sun = scene
            .sun
            .clone()
            .filter(|s| s.elevation_deg > 0.0)
            .ok_or_else(|| settings(format!("{what} needs a `[sun]` above the horizon")))?;
        let cell = forest.ground.as_ref().map_or(1.0, |g| g.size);
        let height = leaf_heights(forest).map_or(0.0, |(_, hi)| hi.max(0.0));
        let wanted = wanted_tiles(height, cell);
        let tiles = tiles.unwrap_or_else(|| auto_tiles(height, cell));
        let mut warnings = Vec::new();
        if tiles < wanted {
            warnings.push(format!(
                "{}: the plot tiled {tiles} × {tiles}, fewer than the {wanted} × {wanted} that put four canopy heights ({:.1} m) of neighbours around its {cell} m cell: the soil misses some of the canopy's light and the albedo comes out high (docs/canopy.md)",
                scene.source,
                4.0 * height
            ));
        }
        let (tiled, middle) = forest.tiled(tiles).map_err(|e| settings(e.to_string()))?;
        let mut lit = scene.clone();
        lit.sky = None;
        if lit.indirect.ground_sigma == GroundSigma::Auto {
            lit.indirect.ground_sigma = GroundSigma::Fixed(middle.cell * tiles as f64);
        }
        // A black soil still takes part: the light reaching it is part of the budget.
        lit.indirect.black_ground_joins = true;
        if let Some(g) = &mut lit.ground {
            debug_assert_eq!(g.extent, GroundExtent::Square);
            g.size *= tiles as f64;
        }
        Ok(TiledPlot {
            lit,
            tiled,
            middle,
            tiles,
            sun,
            warnings,
        })
    }
}

/// The flux budget of `scene`'s plot by the approximation, tiled `tiles × tiles` (odd; `None`:
/// [`auto_tiles`]), with the leaves' absorption after the last bounce in `layers` height layers
/// ([`crate::forest::tiling::height_layers`]); the scene's sky is left out (the budget is the sun's, as `sylva fluxes`
/// counts it). In the tiled plot `indirect.ground_sigma = "auto"` is the tiled plot's side: the
/// soil gathers the canopy's light from the whole plot, as an infinite canopy sends it (the
/// ground kernel only bounds the reach; the canopy between is the senders' ground views').
pub fn plot_budget(
    gpu: &crate::gpu::Gpu,
    scene: &Scene,
    forest: &Forest,
    tiles: Option<u32>,
    layers: usize,
) -> Result<PlotBudget, RenderError> {
    let plot = TiledPlot::new(scene, forest, tiles, "a plot's flux budget")?;
    let (tiled, middle, tiles) = (&plot.tiled, plot.middle, plot.tiles);
    let mut lit = plot.lit.clone();
    let settings = |m: String| RenderError::Settings(format!("{}: {m}", scene.source));
    // The frames' images are not looked at: the smallest that renders.
    lit.camera.width = 8;
    lit.camera.height = 8;
    lit.render.supersample = 1;
    let mut renderer = Renderer::for_leaf_fluxes(gpu, &lit, tiled)?;
    renderer.set_progressive_bounces(true);
    let no_exchange = || {
        settings(
            "a plot's flux budget by the approximation needs its per-leaf light exchange (`indirect.mode = \"per-leaf\"`, at least one bounce and a kernel that reaches a neighbour)".into(),
        )
    };
    let x = renderer.exchange.as_ref().ok_or_else(no_exchange)?;
    let elements = ExchangeElements::without_ground_views(tiled, &x.settings);
    let optics = LeafOptics::of_exchange(&lit, tiled, &x.settings);
    let kernel_sigma = x.figures().kernel_sigma;
    let classes = element_classes(&elements, &middle);
    let sky_view = sky_views(tiled, lit.render.extinction, &elements, &classes);
    let mut counted = [0usize; 3];
    for c in classes.iter().flatten() {
        counted[*c as usize] += 1;
    }
    let incident = (plot.horizontal_irradiance() * middle.cell.powi(2)).to_array();
    let req = FrameRequest {
        ldr: None,
        float_components: false,
        keep_ldr_on_gpu: false,
    };
    let (_, bounces) = renderer.exchange_progress();
    if bounces == 0 {
        return Err(no_exchange());
    }
    let mut budgets = Vec::with_capacity(bounces + 1);
    let mut before: Option<Vec<[Vec3; 2]>> = None;
    let mut direct = Vec::new();
    let zero = vec![[Vec3::ZERO; 2]; elements.elements.len()];
    for k in 1..=bounces {
        renderer.render(gpu, req)?;
        let x = renderer.exchange.as_ref().ok_or_else(no_exchange)?;
        let indirect;
        (direct, indirect) = x.read_irradiance(gpu)?.ok_or_else(no_exchange)?;
        let sum = |n: u32, now: &[[Vec3; 2]], then: &[[Vec3; 2]]| {
            exchange_budget(
                n,
                (0..elements.elements.len()).filter_map(|i| {
                    classes[i].map(|c| {
                        (
                            &elements.elements[i],
                            c,
                            ElementLight {
                                direct: direct[i],
                                indirect: now[i],
                                indirect_before: then[i],
                                sky_view: sky_view[i],
                            },
                        )
                    })
                }),
                &optics,
            )
            .fractions_of(incident)
        };
        if k == 1 {
            budgets.push(sum(0, &zero, &zero));
        }
        budgets.push(sum(k as u32, &indirect, before.as_deref().unwrap_or(&zero)));
        before = Some(indirect);
    }
    let absorbed_by_layer = match &before {
        Some(last) => {
            let light = LastLight {
                direct: &direct,
                last,
                sky_view: &sky_view,
            };
            layer_absorption(forest, layers, &middle, &elements, &optics, light, incident)
        }
        None => Vec::new(),
    };
    Ok(PlotBudget {
        cell: middle.cell,
        tiles,
        incident,
        elements: counted,
        kernel_sigma,
        budgets,
        absorbed_by_layer,
        warnings: plot.warnings,
    })
}

/// Each counted face's view of the sky, from the canopy field the sky's visibility uses: the
/// part `(1 + n_y)/2` of a Lambertian face's light that heads above the horizon, times the
/// field's visibility of that part of the sky, `V(n)` (the turbid field alone: the measured
/// correction of `render` is not applied to the plot's tiled canopy).
fn sky_views(
    tiled: &Forest,
    extinction: f64,
    elements: &ExchangeElements,
    classes: &[Option<ElementClass>],
) -> Vec<[f64; 2]> {
    let field = tiled
        .tree_bounds()
        .map(|bounds| CanopyField::build(&tiled.leaves, bounds, extinction, true));
    elements
        .elements
        .iter()
        .zip(classes)
        .map(|(e, c)| match (c, &field) {
            (Some(_), Some(f)) => {
                let n = e.normal.as_dvec3();
                [n, -n].map(|n| {
                    f.sky_visibility(e.centre, n, SkyViewFit::IDENTITY)
                        .unwrap_or(1.0)
                        * (1.0 + n.y)
                        / 2.0
                })
            }
            _ => [1.0; 2],
        })
        .collect()
}

/// Per element: its direct and last indirect irradiance per face, and its sky view.
struct LastLight<'a> {
    direct: &'a [[Vec3; 2]],
    last: &'a [[Vec3; 2]],
    sky_view: &'a [[f64; 2]],
}

/// The middle cell's leaves' absorption after the last bounce, in `layers` height layers, as
/// fractions of the incident flux.
fn layer_absorption(
    forest: &Forest,
    layers: usize,
    middle: &MiddleCell,
    elements: &ExchangeElements,
    optics: &[LeafOptics],
    light: LastLight,
    incident: [f64; 3],
) -> Vec<LayerAbsorption> {
    let bounds = crate::forest::tiling::height_layers(forest, layers);
    let mut by_layer = vec![glam::DVec3::ZERO; bounds.len()];
    if !bounds.is_empty() {
        for i in 0..middle.leaves {
            let e = &elements.elements[i];
            let element_light = ElementLight {
                direct: light.direct[i],
                indirect: light.last[i],
                indirect_before: light.last[i],
                sky_view: light.sky_view[i],
            };
            by_layer[crate::forest::tiling::layer_of(&bounds, e.centre.y)] +=
                crate::indirect::budget::absorbed(e, optics[e.species as usize], &element_light);
        }
    }
    bounds
        .iter()
        .zip(&by_layer)
        .map(|(&(bottom, top), a)| LayerAbsorption {
            bottom,
            top,
            absorbed: [0, 1, 2].map(|k| a[k] / incident[k]),
        })
        .collect()
}

/// Per element of the tiled exchange, its class when it belongs to the middle cell: the original
/// forest's leaves and its instances' bark, the ground patches whose centre lies in the cell.
fn element_classes(x: &ExchangeElements, middle: &MiddleCell) -> Vec<Option<ElementClass>> {
    let count = x.elements.len();
    let ground = x.ground.as_ref().map_or(0..0, |(g, first)| {
        *first as usize..*first as usize + (g.n * g.n) as usize
    });
    let bark_end = x
        .bark_instances
        .get(middle.instances..)
        .unwrap_or_default()
        .iter()
        .flatten()
        .next()
        .map_or(count, |&e| e as usize);
    (0..count)
        .map(|i| {
            if i < middle.leaves {
                Some(ElementClass::Leaf)
            } else if ground.contains(&i) {
                middle
                    .contains(x.elements[i].centre)
                    .then_some(ElementClass::Soil)
            } else if (x.bark_first as usize..bark_end).contains(&i) {
                Some(ElementClass::Bark)
            } else {
                None
            }
        })
        .collect()
}

/// The approximation's BRF toward one view.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct PlotBrf {
    pub zenith_deg: f64,
    pub azimuth_deg: f64,
    /// `π L̄ / E_h` per band, `L̄` the mean radiance of the rays that cross the canopy's middle
    /// height inside the middle cell.
    pub value: [f64; 3],
    /// Pixels averaged.
    pub pixels: usize,
}

/// The approximation's BRFs of a plot, with the tiling and the device time.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PlotBrfs {
    pub cell: f64,
    pub tiles: u32,
    /// Pixels per side of each view's orthographic image (each pixel `render.supersample²`
    /// samples).
    pub pixels_per_side: u32,
    pub brf: Vec<PlotBrf>,
    /// What the tiling could not do as the plot needs (too few tiles).
    pub warnings: Vec<String>,
}

/// The BRF of `scene`'s plot by the approximation toward each `(zenith, azimuth)` of `views`
/// (degrees, zenith < 90°, the sun's azimuth convention): the plot tiled as [`plot_budget`]
/// does and lit once (sun alone, the scene's bounces), then one orthographic camera-only frame
/// of `size × size` pixels per view, looking along `−v` at the middle cell, whose footprint fills
/// it; the pixels whose ray crosses the canopy's middle height inside the middle cell are
/// averaged (over a periodic canopy, any cell-sized area of a horizontal plane gives the plot's
/// mean; the middle height keeps the rays' sideways travel through the canopy shortest).
pub fn plot_brf(
    gpu: &crate::gpu::Gpu,
    scene: &Scene,
    forest: &Forest,
    views: &[(f64, f64)],
    tiles: Option<u32>,
    size: u32,
) -> Result<PlotBrfs, RenderError> {
    let plot = TiledPlot::new(scene, forest, tiles, "a plot's BRF")?;
    let (tiled, middle, tiles) = (&plot.tiled, plot.middle, plot.tiles);
    let mut lit = plot.lit.clone();
    let (lo, hi) = leaf_heights(forest).map_or((0.0, 0.0), |(lo, hi)| (lo, hi.max(0.0)));
    let mid_height = 0.5 * (lo + hi);
    let centre = glam::DVec3::new(0.0, mid_height, 0.0);
    let distance = 2.0 * middle.cell * tiles as f64 + hi;
    let place = |lit: &mut Scene, zenith: f64, azimuth: f64| {
        let v = crate::scene::Sun {
            elevation_deg: 90.0 - zenith,
            azimuth_deg: azimuth,
            irradiance: Vec3::ONE,
        }
        .direction();
        let up = if v.y.abs() > 0.99 {
            glam::DVec3::Z
        } else {
            glam::DVec3::Y
        };
        // The image's axes as the camera makes them (crate::camera::CameraRays).
        let (f, h) = (-v, 0.5 * middle.cell);
        let r = f.cross(up).normalize();
        let u = r.cross(f);
        // The middle cell's square at the middle height, seen along −v: its extent on the
        // image's axes.
        let (mut half_r, mut half_u) = (0.0f64, 0.0f64);
        for (x, z) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
            let c = glam::DVec3::new(x, 0.0, z);
            half_r = half_r.max(c.dot(r).abs());
            half_u = half_u.max(c.dot(u).abs());
        }
        lit.camera.eye = centre + v * distance;
        lit.camera.target = centre;
        lit.camera.up = up;
        lit.camera.width = size;
        lit.camera.height = size;
        lit.camera.projection = crate::scene::Projection::Orthographic {
            height: 2.02 * half_r.max(half_u),
        };
    };
    let (zenith0, azimuth0) = views.first().copied().unwrap_or((0.0, 0.0));
    place(&mut lit, zenith0, azimuth0);
    let mut renderer = Renderer::for_total(gpu, &lit, tiled)?;
    let req = FrameRequest::float_components();
    let e_h = plot.horizontal_irradiance();
    let mut brf = Vec::with_capacity(views.len());
    for &(zenith, azimuth) in views {
        place(&mut lit, zenith, azimuth);
        renderer.set_view(&lit, tiled)?;
        let out = renderer.render(gpu, req)?;
        let image = out
            .components
            .as_ref()
            .map(|c| c.get(crate::component::Component::Total))
            .unwrap_or_default();
        // Each pixel's ray as the path tracer casts it, to where it crosses the middle height.
        let rays = crate::camera::CameraRays::new(&lit, tiled, glam::DVec3::ZERO);
        let (mut sum, mut pixels) = (glam::DVec3::ZERO, 0usize);
        for (i, l) in image.iter().enumerate() {
            let (x, y) = (
                (i as u32 % size) as f32 + 0.5,
                (i as u32 / size) as f32 + 0.5,
            );
            let (o, d, _, _) = rays.ray(x, y);
            let (o, d) = (o.as_dvec3(), d.as_dvec3());
            let q = o + d * ((mid_height - o.y) / d.y);
            if middle.contains(q) {
                sum += l.as_dvec3();
                pixels += 1;
            }
        }
        let mean = sum / pixels.max(1) as f64;
        let b = mean * std::f64::consts::PI / e_h;
        brf.push(PlotBrf {
            zenith_deg: zenith,
            azimuth_deg: azimuth,
            value: [b.x, b.y, b.z],
            pixels,
        });
    }
    Ok(PlotBrfs {
        cell: middle.cell,
        tiles,
        pixels_per_side: size,
        brf,
        warnings: plot.warnings,
    })
}
