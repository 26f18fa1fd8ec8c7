//! The path tracer's view of the scene: every triangle that `render` draws, flattened to world
//! space (relative to the scene's own centre, in `f32`), in a CWBVH (crate `obvhs`), with the ray
//! queries the integrator needs — closest hit and any hit, both alpha-tested.
//!
//! Positions are made relative to [`SceneGeometry::origin`], the centre of the scene's bounds, in
//! `f64` before they are rounded to `f32`: a forest far from the world's origin, or seen from far
//! away, keeps the precision of its own size (`f32` rounding relative to the scene's extent, not
//! to its distance from the origin or from the eye). Camera rays start near the scene
//! (`reference::CameraRays`), so their hit points are as precise.

use crate::forest::{Forest, LeafTexture};
use crate::scene::Scene;
use glam::{DVec3, UVec2, Vec2, Vec3, Vec3A};
use obvhs::{
    cwbvh::{builder::build_cwbvh, CwBvh},
    ray::{Ray, RayHit},
    triangle::Triangle,
    BvhBuildParams,
};
use std::time::Duration;

/// What a surface does with light: two-sided, Lambertian reflection `reflect` to the side the
/// light came from and Lambertian transmission `transmit` to the other side (`transmit = 0` for
/// bark and ground).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub reflect: Vec3,
    pub transmit: Vec3,
}

/// The triangle as the intersector reads it: `v0` and the two edges.
#[derive(Debug, Clone, Copy)]
struct Tri {
    v0: Vec3A,
    e1: Vec3A,
    e2: Vec3A,
}

/// Shading data of one triangle (read only for the hit one, and for alpha tests).
#[derive(Debug, Clone, Copy)]
struct TriInfo {
    /// Vertex normals (world space, unit): the leaf's flat normal for leaves, the mesh's smooth
    /// normals for bark, +Y for the ground.
    normals: [Vec3; 3],
    /// Texture coordinates (textured leaves and bark only).
    uvs: [Vec2; 3],
    material: u32,
    /// The alpha texture (layer of `Forest::leaf_textures`) that cuts it, or [`OPAQUE`].
    alpha: u32,
    /// The texture whose colours tint its optics (a leaf's alpha texture, a bark's colour
    /// texture), or [`OPAQUE`].
    colour: u32,
}

/// [`TriInfo::alpha`] of a triangle no texture cuts.
const OPAQUE: u32 = u32::MAX;

/// A ray–surface intersection, with what shading needs.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Index of the triangle (in BVH order), to skip it when leaving the surface.
    pub prim: u32,
    /// Camera-relative position.
    pub position: Vec3,
    /// Unit geometric normal (from the winding).
    pub geometric_normal: Vec3,
    /// Unit interpolated vertex normal, turned to the geometric normal's hemisphere.
    pub shading_normal: Vec3,
    pub material: u32,
    /// The optics' factor of a coloured leaf or bark texture at the hit (`LeafTexture::tint`),
    /// 1 elsewhere: [`SceneGeometry::material`] applies it.
    pub tint: Vec3,
}

/// Flattened scene geometry relative to [`Self::origin`], with its BVH.
pub struct SceneGeometry {
    /// The frame's origin in world space: the centre of the forest's bounds (trees and ground
    /// square), or the camera's target in an empty scene.
    pub origin: DVec3,
    bvh: CwBvh,
    tris: Vec<Tri>,
    /// Per triangle (BVH order): the alpha texture that cuts it, or [`OPAQUE`] (kept apart from
    /// `info` to keep the intersection loop's memory traffic small).
    alpha: Vec<u32>,
    info: Vec<TriInfo>,
    pub materials: Vec<Material>,
    textures: Vec<LeafTexture>,
    /// Per texture: its colour scale, when it has colours (`LeafTexture::colour_scale`).
    colour_scales: Vec<Option<[f32; 3]>>,
    ground: Option<GroundPlane>,
    /// Triangles of the ground's mesh in `render` ([`crate::forest::GroundSquare::mesh`]).
    ground_triangles: usize,
    /// Seconds the flattening and the BVH build took.
    pub build_seconds: f64,
}

/// The ground square (relative to the frame's origin): `y = y`, `|x − centre.x| ≤ half`, `|z − centre.y| ≤ half`;
/// `half` is infinite for a ground that reaches the horizon (`ground.extent = "infinite"`).
#[derive(Debug, Clone, Copy)]
struct GroundPlane {
    y: f32,
    centre: Vec2,
    half: f32,
    material: u32,
}

impl GroundPlane {
    /// Distance to the square along the ray, when in `(tmin, tmax)`.
    #[inline]
    fn intersect(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<f32> {
        if dir.y == 0.0 {
            return None;
        }
        let t = (self.y - origin.y) / dir.y;
        if !(t > tmin && t < tmax) {
            return None;
        }
        let x = origin.x + t * dir.x - self.centre.x;
        let z = origin.z + t * dir.z - self.centre.y;
        (x.abs() <= self.half && z.abs() <= self.half).then_some(t)
    }
}

/// `d` with any −0 component made +0: with a −0 component (the sun's direction at azimuth 0,
/// negated) `obvhs`'s traversal missed every triangle (found by `tests/canopy.rs`, which
/// traces such rays); `x + 0.0` is `x` for every other value.
#[inline]
fn positive_zeros(d: Vec3) -> Vec3 {
    d + Vec3::ZERO
}

/// The ground's primitive id in [`Hit::prim`] (never a triangle's).
pub const GROUND_PRIM: u32 = u32::MAX - 1;

/// The kinds of surface the images are scored by (`sylva reference --classes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceClass {
    Leaf = 0,
    Bark = 1,
    Ground = 2,
}

/// No triangle: passed as `skip` when nothing is to be skipped.
pub const NO_PRIM: u32 = u32::MAX;

impl SceneGeometry {
    /// Flattens every instance of every species (leaves and bark) and the ground square into
    /// triangles relative to the scene's centre and builds the BVH.
    pub fn build(scene: &Scene, forest: &Forest) -> SceneGeometry {
        Self::build_with(scene, forest, BvhBuildParams::medium_build())
    }

    /// [`Self::build`] with a BVH built for a few thousand rays rather than millions: quicker to
    /// build, slower to trace; the same hits (`indirect::visibility`).
    pub fn build_quick(scene: &Scene, forest: &Forest) -> SceneGeometry {
        Self::build_with(scene, forest, BvhBuildParams::very_fast_build())
    }

    fn build_with(scene: &Scene, forest: &Forest, params: BvhBuildParams) -> SceneGeometry {
        let start = std::time::Instant::now();
        let origin = forest.frame_origin(scene.camera.target);
        let mut materials = Vec::new();
        // Per species: leaf material then bark material.
        for i in 0..forest.species.len() {
            let sp = scene.species.get(i);
            let optics = forest.leaf_optics.get(i);
            materials.push(Material {
                reflect: optics.map_or(Vec3::ZERO, |o| o.reflectance),
                transmit: optics.map_or(Vec3::ZERO, |o| o.transmittance),
            });
            materials.push(Material {
                reflect: sp.map_or(Vec3::ZERO, |s| s.bark_albedo),
                transmit: Vec3::ZERO,
            });
        }
        let (positions, info) = world_triangles(forest, origin);
        // The ground square is intersected analytically, outside the BVH: two huge triangles
        // would inflate the boxes of every node they share with trees.
        let ground = forest.ground.as_ref().map(|g| {
            let material = materials.len() as u32;
            materials.push(Material {
                reflect: g.albedo,
                transmit: Vec3::ZERO,
            });
            GroundPlane {
                y: (-origin.y) as f32,
                centre: Vec2::new((-origin.x) as f32, (-origin.z) as f32),
                half: match g.extent {
                    crate::forest::GroundExtent::Square => (g.size * 0.5) as f32,
                    crate::forest::GroundExtent::Infinite => f32::INFINITY,
                },
                material,
            }
        });
        let (bvh, order, tris) = bvh_of(&positions, params);
        let info: Vec<TriInfo> = order.iter().map(|&i| info[i]).collect();
        let alpha = info.iter().map(|i| i.alpha).collect();
        SceneGeometry {
            bvh,
            tris,
            alpha,
            info,
            materials,
            textures: forest.leaf_textures.clone(),
            colour_scales: forest
                .leaf_textures
                .iter()
                .map(LeafTexture::colour_scale)
                .collect(),
            origin,
            ground,
            ground_triangles: forest.ground.as_ref().map_or(0, |g| g.mesh().1.len()),
            build_seconds: start.elapsed().as_secs_f64(),
        }
    }

    /// Number of triangles `render` draws: those in the BVH, plus the ground's mesh (the plane
    /// this intersects analytically).
    pub fn triangle_count(&self) -> usize {
        self.tris.len() + self.ground_triangles
    }

    /// Möller–Trumbore, with the leaf alpha test: `(t, b1, b2)` of a hit in `(tmin, tmax)`.
    #[inline(always)]
    fn intersect_prim(&self, ray: &Ray, prim: usize) -> Option<(f32, f32, f32)> {
        let tri = &self.tris[prim];
        let p = ray.direction.cross(tri.e2);
        let det = tri.e1.dot(p);
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let inv = 1.0 / det;
        let s = ray.origin - tri.v0;
        let b1 = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&b1) {
            return None;
        }
        let q = s.cross(tri.e1);
        let b2 = ray.direction.dot(q) * inv;
        if b2 < 0.0 || b1 + b2 > 1.0 {
            return None;
        }
        let t = tri.e2.dot(q) * inv;
        if !(t > ray.tmin && t < ray.tmax) {
            return None;
        }
        let alpha = self.alpha[prim];
        if alpha != OPAQUE {
            let info = &self.info[prim];
            let uv = info.uvs[0] * (1.0 - b1 - b2) + info.uvs[1] * b1 + info.uvs[2] * b2;
            if !self.textures[alpha as usize].opaque(uv.x, uv.y) {
                return None;
            }
        }
        Some((t, b1, b2))
    }

    /// The nearest opaque surface along `origin + t·dir`, `t ∈ (tmin, ∞)`, ignoring triangle
    /// `skip`.
    pub fn intersect(&self, origin: Vec3, dir: Vec3, tmin: f32, skip: u32) -> Option<Hit> {
        self.intersect_within(origin, dir, tmin, f32::INFINITY, skip)
    }

    /// [`Self::intersect`] for `t ∈ (tmin, tmax)`.
    pub fn intersect_within(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmin: f32,
        tmax: f32,
        skip: u32,
    ) -> Option<Hit> {
        let dir = positive_zeros(dir);
        let ground_t = match &self.ground {
            Some(g) if skip != GROUND_PRIM => g.intersect(origin, dir, tmin, tmax),
            _ => None,
        };
        let tmax = ground_t.unwrap_or(tmax);
        let mut hit = RayHit::none();
        let mut bary = (0.0f32, 0.0f32);
        if !self.tris.is_empty() {
            let ray = Ray::new(origin.into(), dir.into(), tmin, tmax);
            self.bvh.ray_traverse(ray, &mut hit, |r, prim| {
                if prim as u32 == skip {
                    return f32::INFINITY;
                }
                match self.intersect_prim(r, prim) {
                    Some((t, b1, b2)) => {
                        // The traversal keeps t only when it is nearer than r.tmax, which
                        // `intersect_prim` already checked: this is the new nearest hit.
                        bary = (b1, b2);
                        t
                    }
                    None => f32::INFINITY,
                }
            });
        }
        if hit.primitive_id == obvhs::ray::INVALID_ID {
            let g = self.ground.as_ref()?;
            let t = ground_t?;
            // On the plane exactly: a hit far out on an infinite ground would otherwise sit
            // `t · ε` off it, and its next ray could start below it.
            let p = origin + dir * t;
            return Some(Hit {
                prim: GROUND_PRIM,
                position: Vec3::new(p.x, g.y, p.z),
                geometric_normal: Vec3::Y,
                shading_normal: Vec3::Y,
                material: g.material,
                tint: Vec3::ONE,
            });
        }
        let prim = hit.primitive_id as usize;
        let tri = &self.tris[prim];
        let info = &self.info[prim];
        let (b1, b2) = bary;
        let ng = Vec3::from(tri.e1.cross(tri.e2)).normalize_or(Vec3::Y);
        let ns = (info.normals[0] * (1.0 - b1 - b2) + info.normals[1] * b1 + info.normals[2] * b2)
            .normalize_or(ng);
        let ns = if ns.dot(ng) < 0.0 { -ns } else { ns };
        let colour = info.colour;
        let tint = match self.colour_scales.get(colour as usize) {
            Some(Some(scale)) => {
                let uv = info.uvs[0] * (1.0 - b1 - b2) + info.uvs[1] * b1 + info.uvs[2] * b2;
                Vec3::from(self.textures[colour as usize].tint(uv.x, uv.y, *scale))
            }
            _ => Vec3::ONE,
        };
        Some(Hit {
            prim: hit.primitive_id,
            position: origin + dir * hit.t,
            geometric_normal: ng,
            shading_normal: ns,
            material: info.material,
            tint,
        })
    }

    /// The optics at a hit: its material's, times a coloured leaf texture's tint there.
    #[inline]
    pub fn material(&self, hit: &Hit) -> Material {
        let m = self.materials[hit.material as usize];
        Material {
            reflect: m.reflect * hit.tint,
            transmit: m.transmit * hit.tint,
        }
    }

    /// What kind of surface `hit` is on (materials: the species' leaf then bark, in species
    /// order, then the ground).
    pub fn surface_class(&self, hit: &Hit) -> SurfaceClass {
        match (hit.prim == GROUND_PRIM, hit.material.is_multiple_of(2)) {
            (true, _) => SurfaceClass::Ground,
            (false, true) => SurfaceClass::Leaf,
            (false, false) => SurfaceClass::Bark,
        }
    }

    /// The species whose leaf `hit` is on (`None` for bark and the ground): materials are the
    /// species' leaf then bark, in species order, then the ground.
    pub fn leaf_species(&self, hit: &Hit) -> Option<u32> {
        (self.surface_class(hit) == SurfaceClass::Leaf).then_some(hit.material / 2)
    }

    /// Whether anything opaque lies along `origin + t·dir`, `t ∈ (0, ∞)`, ignoring `skip`.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, skip: u32) -> bool {
        let dir = positive_zeros(dir);
        if let Some(g) = &self.ground {
            if skip != GROUND_PRIM && g.intersect(origin, dir, 0.0, f32::INFINITY).is_some() {
                return true;
            }
        }
        if self.tris.is_empty() {
            return false;
        }
        let ray = Ray::new(origin.into(), dir.into(), 0.0, f32::INFINITY);
        let mut state = self.bvh.new_traversal(ray.direction);
        let mut node;
        let mut blocked = false;
        obvhs::traverse!(
            self.bvh,
            node,
            state,
            node.intersect_ray(&ray, state.oct_inv4),
            {
                let prim = state.primitive_id;
                if prim != skip && self.intersect_prim(&ray, prim as usize).is_some() {
                    // Any hit will do: end the whole traversal (the macro's `break` alone
                    // leaves only the current primitive group).
                    blocked = true;
                    state.stack.clear();
                    state.current_group = UVec2::ZERO;
                    break;
                }
            }
        );
        blocked
    }
}
/// Every instance's leaf and bark triangles in the frame of `origin`, with their shading
/// normals, uvs, material (per species: leaf, then bark) and textures.
fn world_triangles(forest: &Forest, origin: DVec3) -> (Vec<[Vec3; 3]>, Vec<TriInfo>) {
    let mut positions: Vec<[Vec3; 3]> = Vec::with_capacity(forest.triangle_count());
    let mut info: Vec<TriInfo> = Vec::with_capacity(forest.triangle_count());
    for inst in &forest.instances {
        let geo = &forest.species[inst.species as usize];
        let m3 = inst.transform.matrix3;
        let world: Vec<Vec3> = geo
            .vertices
            .iter()
            .map(|v| {
                (inst
                    .transform
                    .transform_point3(Vec3::from(v.position).as_dvec3())
                    - origin)
                    .as_vec3()
            })
            .collect();
        let normals: Vec<Vec3> = geo
            .vertices
            .iter()
            .map(|v| {
                m3.mul_vec3(Vec3::from(v.normal).as_dvec3())
                    .normalize_or(DVec3::Y)
                    .as_vec3()
            })
            .collect();
        for (indices, leaf) in [(&geo.leaf_indices, true), (&geo.bark_indices, false)] {
            for (k, t) in indices.chunks_exact(3).enumerate() {
                let idx = [t[0] as usize, t[1] as usize, t[2] as usize];
                if idx.iter().any(|&i| i >= world.len()) {
                    continue;
                }
                positions.push(idx.map(|i| world[i]));
                info.push(TriInfo {
                    normals: idx.map(|i| normals[i]),
                    uvs: idx.map(|i| Vec2::from(geo.vertices[i].uv)),
                    material: 2 * inst.species + if leaf { 0 } else { 1 },
                    alpha: match leaf {
                        true => geo.leaf_triangle_texture(k).unwrap_or(OPAQUE),
                        false => OPAQUE,
                    },
                    colour: match leaf {
                        true => geo.leaf_triangle_texture(k),
                        false => geo.bark_triangle_texture(k),
                    }
                    .unwrap_or(OPAQUE),
                });
            }
        }
    }
    (positions, info)
}

/// The BVH over the triangles of non-zero area, the triangle each of its primitives is, and
/// those triangles in the BVH's primitive order (the leaves index them directly).
fn bvh_of(positions: &[[Vec3; 3]], params: BvhBuildParams) -> (CwBvh, Vec<usize>, Vec<Tri>) {
    // Degenerate triangles (zero area) can never be hit; keep them out of the BVH.
    let keep: Vec<usize> = (0..positions.len())
        .filter(|&i| {
            let [a, b, c] = positions[i];
            let n = (b - a).cross(c - a);
            n.is_finite() && n.length_squared() > 0.0
        })
        .collect();
    let obvhs_tris: Vec<Triangle> = keep
        .iter()
        .map(|&i| {
            let [a, b, c] = positions[i];
            Triangle {
                v0: a.into(),
                v1: b.into(),
                v2: c.into(),
            }
        })
        .collect();
    let bvh = if obvhs_tris.is_empty() {
        CwBvh::default()
    } else {
        build_cwbvh(&obvhs_tris, params, &mut Duration::default())
    };
    // Lay the triangles out in the BVH's primitive order: the leaves index them directly.
    let order: Vec<usize> = bvh
        .primitive_indices
        .iter()
        .map(|&p| keep[p as usize])
        .collect();
    let tris = order
        .iter()
        .map(|&i| {
            let [a, b, c] = positions[i];
            Tri {
                v0: a.into(),
                e1: (b - a).into(),
                e2: (c - a).into(),
            }
        })
        .collect();
    (bvh, order, tris)
}
