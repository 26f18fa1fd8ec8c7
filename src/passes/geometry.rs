//! The forest's meshes, instances and materials on the GPU, shared by the shadow and scene passes.

use crate::forest::{AlphaRun, Forest, Vertex, BARK};
use crate::gpu::util::{self, Pipeline};
use crate::gpu::{Buffer, Gpu, GpuResult, Image, ImageDesc, Sampler};
use crate::indirect::{ExchangeMaterials, Material};
use crate::passes::shared::{DrawPush, InstanceData, MaterialData};
use crate::scene::Scene;
use ash::vk;
use bytemuck::Zeroable;
use glam::{DAffine3, DVec3};

/// One instanced indexed draw.
#[derive(Debug, Clone, Copy)]
pub struct DrawRange {
    pub first_index: u32,
    pub index_count: u32,
    pub vertex_offset: i32,
    pub first_instance: u32,
    pub instance_count: u32,
    /// The layer of the leaf texture array that cuts the drawn leaves, if any.
    pub alpha_layer: Option<u32>,
    /// The layer whose colours pattern the surface's optics (a leaf's alpha layer when it has
    /// colours, a bark's colour texture), if any.
    pub colour_layer: Option<u32>,
    /// That layer's [`crate::forest::LeafTexture::colour_scale`], when it has colours.
    pub colour_scale: Option<[f32; 3]>,
}

/// The kinds of surface the forward pass shades with code of their own (the specialization
/// constants of `glsl/scene.frag`, in this order: `SURFACE`, `COLOURED`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    Leaf,
    /// A leaf whose texture has colours ([`DrawRange::colour_scale`]).
    ColouredLeaf,
    Bark,
    /// Bark with a colour texture.
    ColouredBark,
    Ground,
}

impl Surface {
    /// `glsl/scene.frag`'s specialization constants: `SURFACE` (0 leaf, 1 bark, 2 ground) and
    /// `COLOURED`.
    pub fn constants(self) -> [u32; 2] {
        match self {
            Surface::Leaf => [0, 0],
            Surface::ColouredLeaf => [0, 1],
            Surface::Bark => [1, 0],
            Surface::ColouredBark => [1, 1],
            Surface::Ground => [2, 0],
        }
    }
}

pub struct SceneGeometry {
    pub vertices: Buffer,
    pub indices: Buffer,
    /// Per instance ([`InstanceData`], the vertex stage's binding 1): its transform in the
    /// renderer's frame ([`Self::set_frame_origin`]), its ids and its material.
    pub instances: Buffer,
    pub materials: Buffer,
    /// The same, on the host: each instance carries a copy of its own ([`InstanceData`]).
    material_data: Vec<MaterialData>,
    /// `Forest::leaf_textures` as the layers of one RGBA8 array: the sRGB-encoded colour in rgb
    /// (white without one), the mask in alpha (one clear texel without any texture).
    pub leaf_texture: Image,
    pub leaf_sampler: Sampler,
    pub leaf_draws: Vec<DrawRange>,
    pub bark_draws: Vec<DrawRange>,
    pub ground_draw: Option<DrawRange>,
    /// World transforms in the order of the instance buffer (grouped by species), ground last.
    world: Vec<(DAffine3, [u32; 4])>,
    /// Per instance-buffer slot: the forest instance (`None` for the ground).
    slot_instance: Vec<Option<usize>>,
    /// Per species: the index of its first vertex in the vertex buffer.
    species_vertex_offset: Vec<i32>,
}

fn mat4_rel(t: &DAffine3, origin: DVec3) -> [[f32; 4]; 4] {
    let mut rel = *t;
    // Subtract the frame's origin in f64 before the cast: vertex data keeps full precision
    // for a forest far from the origin.
    rel.translation -= origin;
    glam::DMat4::from(rel).as_mat4().to_cols_array_2d()
}

/// The forest's meshes batched for drawing, on the host: one vertex and index list for every
/// species (and the ground), the instances grouped by species, and the draws.
#[derive(Default)]
struct MeshBatch {
    vertices: Vec<Vertex>,
    indices: Vec<u32>,
    world: Vec<(DAffine3, [u32; 4])>,
    leaf_draws: Vec<DrawRange>,
    bark_draws: Vec<DrawRange>,
    slot_instance: Vec<Option<usize>>,
    species_vertex_offset: Vec<i32>,
}

impl MeshBatch {
    /// Every species with instances: its vertices, its leaf and bark indices, one draw per run
    /// of its leaves (per alpha texture, which cuts them) and of its bark (per colour texture).
    fn of_species(forest: &Forest) -> MeshBatch {
        let mut batch = MeshBatch {
            species_vertex_offset: vec![0; forest.species.len()],
            ..Default::default()
        };
        batch.add_species(forest);
        batch
    }

    fn add_species(&mut self, forest: &Forest) {
        for (s, geo) in forest.species.iter().enumerate() {
            let insts: Vec<_> = forest
                .instances
                .iter()
                .enumerate()
                .filter(|(_, i)| i.species as usize == s)
                .collect();
            if insts.is_empty() {
                continue;
            }
            let first_instance = self.world.len() as u32;
            for (k, i) in &insts {
                self.world
                    .push((i.transform, [i.leaf_base, s as u32, 0, 0]));
                self.slot_instance.push(Some(*k));
            }
            let vertex_offset = self.vertices.len() as i32;
            self.species_vertex_offset[s] = vertex_offset;
            self.vertices.extend_from_slice(&geo.vertices);
            // One draw per run of the leaves (per alpha texture, which cuts them) and of the bark
            // (per colour texture), none for an empty list.
            for (list, runs, cut, draws) in [
                (
                    &geo.leaf_indices,
                    &geo.leaf_alpha,
                    true,
                    &mut self.leaf_draws,
                ),
                (
                    &geo.bark_indices,
                    &geo.bark_colour,
                    false,
                    &mut self.bark_draws,
                ),
            ] {
                let first = self.indices.len() as u32;
                self.indices.extend_from_slice(list);
                for run in AlphaRun::covering(runs, list.len()).iter() {
                    if run.indices.is_empty() {
                        continue;
                    }
                    let colour_scale = run
                        .texture
                        .and_then(|k| forest.leaf_textures[k as usize].colour_scale());
                    draws.push(DrawRange {
                        first_index: first + run.indices.start,
                        index_count: run.indices.len() as u32,
                        vertex_offset,
                        first_instance,
                        instance_count: insts.len() as u32,
                        alpha_layer: run.texture.filter(|_| cut),
                        colour_layer: colour_scale.and(run.texture),
                        colour_scale,
                    });
                }
            }
        }
    }

    /// The ground's square, one instance of material `material`, drawn once.
    fn add_ground(&mut self, forest: &Forest, material: u32) -> Option<DrawRange> {
        forest.ground.as_ref().map(|g| {
            let base = self.vertices.len() as i32;
            let (positions, triangles) = g.mesh();
            self.vertices
                .extend(positions.into_iter().map(|position| Vertex {
                    position,
                    leaf: BARK,
                    normal: [0.0, 1.0, 0.0],
                    uv: [0.0; 2],
                }));
            let first_index = self.indices.len() as u32;
            self.indices.extend(triangles.iter().flatten());
            let index_count = self.indices.len() as u32 - first_index;
            let first_instance = self.world.len() as u32;
            self.world.push((DAffine3::IDENTITY, [0, material, 0, 0]));
            self.slot_instance.push(None);
            DrawRange {
                first_index,
                index_count,
                vertex_offset: base,
                first_instance,
                instance_count: 1,
                alpha_layer: None,
                colour_layer: None,
                colour_scale: None,
            }
        })
    }
}

/// `MaterialData::sky_view` until [`SceneGeometry::set_sky_views`]: the canopy field's sky
/// visibility as it is (`a = b = 1`).
const FIELD_SKY_VIEW: [f32; 4] = [1.0; 4];

/// Each species' leaf optics and bark albedo ([`MaterialData`]), in species order.
fn material_data(m: Material, scene: &Scene, forest: &Forest) -> MaterialData {
    // A one-sided reflector (albedo.w = 1) as an element of the exchange: ρ_r = a, ρ_t = 0,
    // nothing received from below.
    let reflector = |a: glam::Vec3| MaterialData {
        leaf_reflectance: a.extend(0.0).to_array(),
        leaf_transmittance: [0.0; 4],
        albedo: a.extend(1.0).to_array(),
        sky_view: FIELD_SKY_VIEW,
    };
    match m {
        // The leaves' optics; the species' bark albedo shades its drawn bark surfaces.
        Material::Leaf(s) => {
            let o = forest.leaf_optics[s as usize];
            MaterialData {
                leaf_reflectance: o.reflectance.extend(0.0).to_array(),
                leaf_transmittance: o.transmittance.extend(0.0).to_array(),
                albedo: scene.species[s as usize].bark_albedo.extend(0.0).to_array(),
                sky_view: FIELD_SKY_VIEW,
            }
        }
        Material::Ground => forest
            .ground
            .as_ref()
            .map_or_else(MaterialData::zeroed, |g| reflector(g.albedo)),
        Material::Bark(s) | Material::Trunk(s) => reflector(scene.species[s as usize].bark_albedo),
    }
}

/// `Forest::leaf_textures` as the layers of one RGBA8 array, and its sampler.
fn leaf_texture_array(gpu: &Gpu, forest: &Forest) -> GpuResult<(Image, Sampler)> {
    // sRGB colour (white without one) and the mask in alpha, layer after layer.
    let (size, layers, texels) = match forest.leaf_textures.first() {
        None => (1, 1, vec![0u8; 4]),
        Some(t) => (
            t.size,
            forest.leaf_textures.len() as u32,
            forest
                .leaf_textures
                .iter()
                .flat_map(|t| {
                    t.alpha.iter().enumerate().flat_map(|(i, &a)| {
                        let [r, g, b] = t.colour.as_ref().map_or([255; 3], |c| c[i]);
                        [r, g, b, a]
                    })
                })
                .collect(),
        ),
    };
    let mut desc = ImageDesc::d2(
        size,
        size,
        // UNORM: scene.frag decodes the sRGB colour with the CPU's formula.
        vk::Format::R8G8B8A8_UNORM,
        vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
    );
    desc.layers = layers;
    desc.view_type = vk::ImageViewType::TYPE_2D_ARRAY;
    let leaf_texture = Image::new(&gpu.ctx, "leaf alpha textures", desc)?;
    util::upload_image(gpu, &leaf_texture, &texels)?;
    // NEAREST: the alpha test must cut exactly the texels `LeafTexture::opaque` says (the
    // leaf area and the path tracer use the same cut).
    let leaf_sampler = Sampler::clamped(&gpu.ctx, "leaf alpha sampler", vk::Filter::NEAREST)?;
    Ok((leaf_texture, leaf_sampler))
}

impl SceneGeometry {
    /// The leaf textures as the shaders sample them (`bindings::shading::LEAF_TEXTURE`).
    pub fn leaf_texture_sampled(&self) -> crate::gpu::util::Desc<'_> {
        crate::gpu::util::Desc::sampled(&self.leaf_texture, &self.leaf_sampler)
    }

    pub fn new(gpu: &Gpu, scene: &Scene, forest: &Forest) -> GpuResult<SceneGeometry> {
        let mut batch = MeshBatch::of_species(forest);
        let ids = ExchangeMaterials {
            species: forest.species.len() as u32,
        };
        let materials: Vec<MaterialData> =
            ids.all().map(|m| material_data(m, scene, forest)).collect();
        let ground_draw = batch.add_ground(forest, ids.id(Material::Ground));
        let vbuf = util::device_buffer(
            gpu,
            "scene vertices",
            &batch.vertices,
            vk::BufferUsageFlags::VERTEX_BUFFER,
        )?;
        let ibuf = util::device_buffer(
            gpu,
            "scene indices",
            &batch.indices,
            vk::BufferUsageFlags::INDEX_BUFFER,
        )?;
        let mbuf = util::device_buffer(
            gpu,
            "materials",
            &materials,
            vk::BufferUsageFlags::STORAGE_BUFFER,
        )?;
        let instances = Buffer::new(
            &gpu.ctx,
            "instances",
            (batch.world.len().max(1) * std::mem::size_of::<InstanceData>()) as u64,
            vk::BufferUsageFlags::VERTEX_BUFFER,
            gpu_allocator::MemoryLocation::CpuToGpu,
        )?;
        let (leaf_texture, leaf_sampler) = leaf_texture_array(gpu, forest)?;
        Ok(SceneGeometry {
            vertices: vbuf,
            indices: ibuf,
            instances,
            materials: mbuf,
            material_data: materials,
            leaf_texture,
            leaf_sampler,
            leaf_draws: batch.leaf_draws,
            bark_draws: batch.bark_draws,
            ground_draw,
            world: batch.world,
            slot_instance: batch.slot_instance,
            species_vertex_offset: batch.species_vertex_offset,
        })
    }

    /// Sets each material's measured sky view (`MaterialData::sky_view`, `view(m)`) and uploads
    /// the materials again (before any descriptor set names the buffer: the old one goes). The
    /// instances take theirs at the next [`Self::set_frame_origin`].
    pub fn set_sky_views(
        &mut self,
        gpu: &Gpu,
        forest: &Forest,
        view: impl Fn(Material) -> [f32; 4],
    ) -> GpuResult<()> {
        let ids = ExchangeMaterials {
            species: forest.species.len() as u32,
        };
        for (m, data) in ids.all().zip(self.material_data.iter_mut()) {
            data.sky_view = view(m);
        }
        self.materials = util::device_buffer(
            gpu,
            "materials",
            &self.material_data,
            vk::BufferUsageFlags::STORAGE_BUFFER,
        )?;
        Ok(())
    }

    /// Points the bark vertices of the instances whose bark is in the exchange at their elements:
    /// `first_element(instance)` is the exchange index of the instance's first bark vertex.
    /// `glsl/scene.vert` finds a bark vertex's element as `ids.z + gl_VertexIndex` (mod 2³², the
    /// vertex offset folded in) when `ids.w = 1`. Takes effect at the next [`Self::set_frame_origin`].
    pub fn set_bark_elements(&mut self, first_element: impl Fn(usize) -> Option<u32>) {
        for (slot, inst) in self.slot_instance.iter().enumerate() {
            let ids = &mut self.world[slot].1;
            match inst.and_then(&first_element) {
                Some(e) => {
                    let offset = self.species_vertex_offset[ids[1] as usize];
                    ids[2] = e.wrapping_sub(offset as u32);
                    ids[3] = 1;
                }
                None => {
                    ids[2] = 0;
                    ids[3] = 0;
                }
            }
        }
    }

    /// Writes the instance transforms relative to the frame's origin `origin` (once: the camera
    /// moves in the frame, through `FrameUniforms`).
    pub fn set_frame_origin(&mut self, origin: DVec3) -> GpuResult<()> {
        let data: Vec<InstanceData> = self
            .world
            .iter()
            .map(|(t, ids)| {
                let m = self.material_data[ids[1] as usize];
                InstanceData {
                    model: mat4_rel(t, origin),
                    ids: *ids,
                    leaf_reflectance: m.leaf_reflectance,
                    leaf_transmittance: m.leaf_transmittance,
                    albedo: m.albedo,
                    sky_view: m.sky_view,
                }
            })
            .collect();
        self.instances.write(0, bytemuck::cast_slice(&data))
    }

    pub fn has_trees(&self) -> bool {
        !self.leaf_draws.is_empty() || !self.bark_draws.is_empty()
    }

    pub fn bind_vertex_buffers(&self, dev: &ash::Device, cmd: vk::CommandBuffer) {
        // SAFETY: recording command buffer; buffers live as long as `self`.
        unsafe {
            dev.cmd_bind_vertex_buffers(cmd, 0, &[self.vertices.raw, self.instances.raw], &[0, 0]);
            dev.cmd_bind_index_buffer(cmd, self.indices.raw, 0, vk::IndexType::UINT32);
        }
    }

    fn draw(
        dev: &ash::Device,
        cmd: vk::CommandBuffer,
        pipeline: &Pipeline,
        stages: vk::ShaderStageFlags,
        r: &DrawRange,
    ) {
        let push = DrawPush {
            alpha_tested: r.alpha_layer.is_some() as u32,
            alpha_layer: r.alpha_layer.or(r.colour_layer).unwrap_or(0),
            pad: [0; 2],
            colour_scale: match r.colour_scale {
                Some([x, y, z]) => [x, y, z, 1.0],
                None => [0.0; 4],
            },
        };
        pipeline.push(cmd, stages, &push);
        // SAFETY: the ranges lie inside the bound vertex/index/instance buffers (built together).
        unsafe {
            dev.cmd_draw_indexed(
                cmd,
                r.index_count,
                r.instance_count,
                r.first_index,
                r.vertex_offset,
                r.first_instance,
            )
        };
    }

    /// Draws bark, and leaves when `leaves`, each with the pipeline `pipeline` gives for whether a
    /// leaf alpha cuts it, bound whenever it changes.
    pub fn draw_trees<'a>(
        &self,
        dev: &ash::Device,
        cmd: vk::CommandBuffer,
        leaves: bool,
        pipeline: impl Fn(bool) -> &'a Pipeline,
    ) {
        Self::draw_each(dev, cmd, self.tree_draws(leaves), |_, cut| pipeline(cut));
    }

    /// Draws `draws` in order, each with the pipeline `pipeline` gives for its kind of surface
    /// and whether a leaf alpha cuts it, bound (with its set) whenever it changes.
    fn draw_each<'a, 'd>(
        dev: &ash::Device,
        cmd: vk::CommandBuffer,
        draws: impl Iterator<Item = (Surface, &'d DrawRange)>,
        pipeline: impl Fn(Surface, bool) -> &'a Pipeline,
    ) {
        let mut bound: Option<&Pipeline> = None;
        for (s, r) in draws {
            let p = pipeline(s, r.alpha_layer.is_some());
            if !bound.is_some_and(|b| std::ptr::eq(b, p)) {
                p.bind(cmd);
                bound = Some(p);
            }
            Self::draw(dev, cmd, p, vk::ShaderStageFlags::FRAGMENT, r);
        }
    }

    /// The trees' draws (the ground's left out): bark, then leaves when `leaves`.
    fn tree_draws(&self, leaves: bool) -> impl Iterator<Item = (Surface, &DrawRange)> {
        self.surface_draws().filter(move |(s, _)| {
            matches!(s, Surface::Bark | Surface::ColouredBark) || (leaves && *s != Surface::Ground)
        })
    }

    /// Whether some tree draw (bark, and leaves when `leaves`) is cut by a leaf alpha, and whether
    /// some is not.
    pub fn tree_alpha_kinds(&self, leaves: bool) -> (bool, bool) {
        alpha_kinds_of(self.tree_draws(leaves))
    }

    /// Every draw with the kind of surface it covers, in drawing order (bark, leaves, ground).
    fn surface_draws(&self) -> impl Iterator<Item = (Surface, &DrawRange)> {
        let leaf = |r: &DrawRange| match r.colour_scale {
            Some(_) => Surface::ColouredLeaf,
            None => Surface::Leaf,
        };
        let bark = |r: &DrawRange| match r.colour_scale {
            Some(_) => Surface::ColouredBark,
            None => Surface::Bark,
        };
        self.bark_draws
            .iter()
            .map(move |r| (bark(r), r))
            .chain(self.leaf_draws.iter().map(move |r| (leaf(r), r)))
            .chain(self.ground_draw.iter().map(|r| (Surface::Ground, r)))
    }

    /// The kinds of surface this scene draws, each once.
    pub fn surfaces(&self) -> Vec<Surface> {
        let mut kinds: Vec<Surface> = Vec::new();
        for (s, _) in self.surface_draws() {
            if !kinds.contains(&s) {
                kinds.push(s);
            }
        }
        kinds
    }

    /// Draws every surface (bark, leaves, ground) with the pipeline `pipeline` gives for its kind
    /// and whether its leaf alpha cuts it, bound (with its set) whenever it changes.
    pub fn draw_surfaces<'a>(
        &self,
        dev: &ash::Device,
        cmd: vk::CommandBuffer,
        pipeline: impl Fn(Surface, bool) -> &'a Pipeline,
    ) {
        Self::draw_each(dev, cmd, self.surface_draws(), pipeline);
    }

    /// Whether some draw is cut by a leaf alpha, and whether some is not.
    pub fn alpha_kinds(&self) -> (bool, bool) {
        alpha_kinds_of(self.surface_draws())
    }
}

/// Whether some of `draws` is cut by a leaf alpha, and whether some is not.
fn alpha_kinds_of<'d>(draws: impl Iterator<Item = (Surface, &'d DrawRange)>) -> (bool, bool) {
    draws.fold((false, false), |(cut, whole), (_, r)| {
        (
            cut || r.alpha_layer.is_some(),
            whole || r.alpha_layer.is_none(),
        )
    })
}
