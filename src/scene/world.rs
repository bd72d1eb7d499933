//! The render-ready scene: Embree geometry, the materials and lights it refers to, and the
//! lookups from an Embree hit back to the surface that was hit.

use super::{CameraData, Instancing, LightData, MaterialId, Mesh, SceneData, SceneError, Sphere};
use crate::camera::Camera;
use crate::embree::{self, Device, Hit, Ray};
use crate::light::{
    DirectionalLight, EnvironmentLight, Light, LightSample, LightSet, PointLight, SceneBounds,
    SphereLight, TriangleLight,
};
use crate::material::Material;
use crate::spectrum::Rgb;
use crate::timing::{self, Kind};
use glam::{Mat3, Mat4, Vec3, Vec3A, Vec4};
use std::sync::Arc;

/// What an Embree geometry id stands for.
#[derive(Debug, Clone, Copy)]
enum Geometry {
    Mesh(usize),
    Spheres,
    /// Index into `Scene::instances`.
    Instance(usize),
}

/// A prototype's shapes and what its Embree geometry ids stand for.
struct PrototypeGeometry {
    geometry: Vec<Geometry>,
    meshes: Vec<Mesh>,
    spheres: Vec<Sphere>,
}

/// One instance: which prototype, and its transforms.
struct Placed {
    prototype: usize,
    object_from_world: Mat4,
    /// Transforms prototype-space normals to world space (inverse transpose).
    normal_matrix: Mat3,
}

/// A ray's closest surface, with everything shading needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    pub point: Vec3,
    /// Unit geometric normal of the front side (triangle winding; outward on spheres).
    pub geometric_normal: Vec3,
    /// Unit interpolated normal, on the geometric normal's side.
    pub shading_normal: Vec3,
    pub material: MaterialId,
    /// The light this surface is, if it emits (for a two-sided emitter, the light of the
    /// side the ray arrived on).
    pub light: Option<u32>,
    /// Distance along the (unit-direction) ray.
    pub distance: f32,
}

/// How far ray ends are pushed off a surface at `point` to avoid hitting it again: relative to
/// the magnitude of the coordinates, since float error grows with them.
///
/// `Vec3A::max_element` takes the largest magnitude with SSE `max`, one instruction where
/// `Vec3::max_element`'s `f32::max` adds a NaN test and a blend per comparison. The two agree
/// bit for bit on the non-negative, non-NaN magnitudes of a real point; a point with a NaN
/// coordinate gives a ray that [`Ray::is_traceable`] refuses whatever its offset.
#[inline]
fn offset_scale(point: Vec3A) -> f32 {
    1e-4 * (1.0 + point.abs().max_element())
}

/// `point` pushed [`offset_scale`] along `normal`, to the side `towards` points to.
///
/// The ray ends are computed in `Vec3A`, one SIMD operation per vector operation where `Vec3`
/// needs two (a pair and a single): the operations are the same IEEE ones lane by lane and
/// glam's `Vec3A::dot` adds `(x + y) + z` as `Vec3::dot` does, so the bits are those of the
/// `Vec3` arithmetic.
///
/// The side is applied by flipping the sign bit of the scale, which is what `-scale` does
/// (IEEE negation), in two SIMD instructions where the `if` became a compare-and-blend of
/// five.
#[inline]
fn offset_towards(point: Vec3A, normal: Vec3A, towards: Vec3A) -> Vec3A {
    let scale = offset_scale(point);
    let flip = if normal.dot(towards) >= 0.0 { 0 } else { 0x8000_0000 };
    point + normal * f32::from_bits(scale.to_bits() ^ flip)
}

/// `v` scaled to unit length, or `fallback` when the reciprocal length is not finite and
/// positive: `Vec3::normalize_or`, bit for bit, with its test written so that it stays two
/// float comparisons. LLVM turns glam's `is_finite() && > 0` into integer tests of the bits
/// (about ten instructions more, two or three times per hit); `r - r == 0` is the same
/// finiteness test (NaN for ±∞ and NaN) in a form it leaves alone.
#[inline]
#[allow(clippy::eq_op)] // `r - r` on purpose: zero exactly when `r` is finite
fn unit_or(v: Vec3, fallback: Vec3) -> Vec3 {
    let r = 1.0 / v.length();
    if (r - r == 0.0) & (r > 0.0) {
        v * r
    } else {
        fallback
    }
}

impl SurfaceHit {
    fn offset_origin(&self, direction: Vec3) -> Vec3 {
        offset_towards(self.point.into(), self.geometric_normal.into(), direction.into()).into()
    }

    /// A ray leaving the surface in unit direction `direction`.
    pub fn spawn(&self, direction: Vec3) -> Ray {
        Ray::new(self.offset_origin(direction), direction)
    }

    /// A shadow ray from this surface to `target`, a point on a surface whose unit normal is
    /// `target_normal` (`None`: a point off every surface, such as the camera or a point
    /// light).
    ///
    /// Both ends are pushed off their surfaces, each towards the other, and the ray is aimed
    /// from one pushed end at the other. A ray that kept the unpushed direction would run
    /// parallel to the segment, shifted by the origin's offset, and where the two surfaces
    /// face each other its end can fall behind the target's surface: the target then occludes
    /// itself, and connections between facing surfaces at grazing angles are lost.
    ///
    /// Inlined into its callers: out of line, the call and the ray returned through memory
    /// cost more than the ray's arithmetic. The callers' `target - point` is not passed in:
    /// it is `Vec3` there, and packing it into a `Vec3A` costs more than the one SIMD
    /// subtraction here (measured: −0.6 M instructions against passing it, VCM 64²).
    #[inline]
    pub fn shadow_ray_to(&self, target: Vec3, target_normal: Option<Vec3>) -> Ray {
        let point = Vec3A::from(self.point);
        let target = Vec3A::from(target);
        let origin = offset_towards(point, self.geometric_normal.into(), target - point);
        let end = match target_normal {
            Some(n) => offset_towards(target, n.into(), origin - target),
            None => target,
        };
        let to_end = end - origin;
        let length = to_end.length();
        if length > 0.0 {
            Ray::segment(origin.into(), (to_end / length).into(), length * (1.0 - 1e-4))
        } else {
            Ray::segment(origin.into(), Vec3::Z, 0.0) // the ends coincide (or are not finite)
        }
    }

    /// A shadow ray towards light sample `light`: to its point, or along its direction
    /// when the light is distant.
    #[inline]
    pub fn shadow_ray_to_light(&self, light: &LightSample) -> Ray {
        if light.distance.is_finite() {
            self.shadow_ray_to(self.point + light.wi * light.distance, light.normal)
        } else {
            Ray::new(self.offset_origin(light.wi), light.wi)
        }
    }
}

pub struct Scene {
    pub name: String,
    pub description: String,
    accel: embree::Scene,
    geometry: Vec<Geometry>,
    meshes: Vec<Mesh>,
    spheres: Vec<Sphere>,
    pub materials: Vec<Material>,
    pub lights: LightSet,
    /// For each mesh, the index of its first triangle's light (triangle i is base + i).
    mesh_light_base: Vec<Option<u32>>,
    /// The same for the back-facing lights of two-sided emitters ([`LightData::MeshBack`]).
    mesh_back_light_base: Vec<Option<u32>>,
    sphere_light: Vec<Option<u32>>,
    pub camera_data: CameraData,
    pub bounds: SceneBounds,
    pub max_depth: u32,
    pub test_resolution: (u32, u32),
    triangle_count: usize,
    prototypes: Vec<PrototypeGeometry>,
    instances: Vec<Placed>,
    /// Triangles the instances place (each prototype's count once per instance).
    instanced_triangle_count: u64,
}

/// The geometric and shading normals of `hit` on the triangle mesh `mesh`, taken to world space
/// by `to_world` (the identity outside instances): the shading normal interpolated from the
/// vertex normals if the mesh has them, turned to the geometric normal's side.
#[inline]
fn mesh_normals(mesh: &Mesh, hit: &Hit, to_world: impl Fn(Vec3) -> Vec3) -> (Vec3, Vec3) {
    let geometric = unit_or(to_world(hit.normal), Vec3::Z);
    let shading = match &mesh.normals {
        Some(normals) => {
            let [a, b, c] = mesh.triangles[hit.primitive_id as usize].map(|i| normals[i as usize]);
            let n = unit_or(to_world(a * (1.0 - hit.u - hit.v) + b * hit.u + c * hit.v), geometric);
            if n.dot(geometric) < 0.0 {
                -n
            } else {
                n
            }
        }
        None => geometric,
    };
    (geometric, shading)
}

fn is_emissive(emission: Rgb) -> bool {
    emission.max_element() > 0.0
}

impl Scene {
    pub fn new(device: &Device, data: SceneData) -> Result<Scene, SceneError> {
        let build_error = |message: String| SceneError::Build { scene: data.name.clone(), message };
        let material_count = data.materials.len() as u32;
        if let Some(m) = data.meshes.iter().find(|m| m.material >= material_count) {
            return Err(build_error(format!("mesh {} refers to a missing material", m.name)));
        }
        if let Some(s) = data.spheres.iter().find(|s| s.material >= material_count) {
            return Err(build_error(format!("sphere {} refers to a missing material", s.name)));
        }
        let bounds = bounding_sphere(&data);

        let mut builder = device.scene_builder().map_err(|e| build_error(e.to_string()))?;
        let mut geometry = Vec::new();
        let mut triangle_count = 0;
        for (index, mesh) in data.meshes.iter().enumerate() {
            if mesh.triangles.is_empty() {
                continue;
            }
            let id = builder
                .add_triangles(&mesh.positions, &mesh.triangles)
                .map_err(|e| build_error(format!("mesh {}: {e}", mesh.name)))?;
            debug_assert_eq!(id as usize, geometry.len());
            geometry.push(Geometry::Mesh(index));
            triangle_count += mesh.triangles.len();
        }
        if !data.spheres.is_empty() {
            let packed: Vec<Vec4> =
                data.spheres.iter().map(|s| s.center.extend(s.radius)).collect();
            builder.add_spheres(&packed).map_err(|e| build_error(e.to_string()))?;
            geometry.push(Geometry::Spheres);
        }
        let (prototypes, instances, instanced_triangle_count) =
            build_instances(device, &mut builder, &mut geometry, &data.instancing, material_count)
                .map_err(build_error)?;
        triangle_count +=
            prototypes.iter().flat_map(|p| &p.meshes).map(|m| m.triangles.len()).sum::<usize>();
        let accel = builder.commit().map_err(|e| build_error(e.to_string()))?;

        // Lights: every emissive triangle and sphere, then the non-surface lights.
        let mut lights = Vec::new();
        let mut mesh_light_base = vec![None; data.meshes.len()];
        for (index, mesh) in data.meshes.iter().enumerate() {
            if !is_emissive(mesh.emission) {
                continue;
            }
            mesh_light_base[index] = Some(lights.len() as u32);
            for t in &mesh.triangles {
                let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                lights.push(Light::Triangle(TriangleLight::new(a, b, c, mesh.emission)));
            }
        }
        let mut sphere_light = vec![None; data.spheres.len()];
        for (index, s) in data.spheres.iter().enumerate() {
            if is_emissive(s.emission) {
                sphere_light[index] = Some(lights.len() as u32);
                lights.push(Light::Sphere(SphereLight {
                    center: s.center,
                    radius: s.radius,
                    radiance: s.emission,
                }));
            }
        }
        let mut mesh_back_light_base = vec![None; data.meshes.len()];
        for light in &data.lights {
            if let LightData::MeshBack { mesh } = *light {
                let Some(m) = data.meshes.get(mesh) else {
                    return Err(build_error(format!(
                        "a two-sided light refers to mesh {mesh}, but the scene has {}",
                        data.meshes.len()
                    )));
                };
                if !is_emissive(m.emission) || mesh_back_light_base[mesh].is_some() {
                    continue;
                }
                mesh_back_light_base[mesh] = Some(lights.len() as u32);
                for t in &m.triangles {
                    // The reversed winding: the same triangle, emitting from its back.
                    let [a, b, c] = t.map(|i| m.positions[i as usize]);
                    lights.push(Light::Triangle(TriangleLight::new(a, c, b, m.emission)));
                }
                continue;
            }
            lights.push(match *light {
                LightData::Point { position, intensity } => {
                    Light::Point(PointLight { position, intensity })
                }
                LightData::Directional { direction, irradiance } => {
                    Light::Directional(DirectionalLight {
                        direction: direction.normalize(),
                        irradiance,
                        bounds,
                    })
                }
                LightData::Environment { radiance } => {
                    Light::Environment(EnvironmentLight { radiance, bounds })
                }
                LightData::MeshBack { .. } => continue, // added above
            });
        }

        Ok(Scene {
            name: data.name,
            description: data.description,
            accel,
            geometry,
            meshes: data.meshes,
            spheres: data.spheres,
            materials: data.materials,
            lights: LightSet::new(lights),
            mesh_light_base,
            mesh_back_light_base,
            sphere_light,
            camera_data: data.camera,
            bounds,
            max_depth: data.max_depth,
            test_resolution: data.test_resolution,
            triangle_count,
            prototypes,
            instances,
            instanced_triangle_count,
        })
    }

    /// Triangles the instances place, counted once per instance (what a flattened copy would
    /// store; the scene stores each prototype once).
    pub fn instanced_triangle_count(&self) -> u64 {
        self.instanced_triangle_count
    }

    pub fn instance_count(&self) -> usize {
        self.instances.len()
    }

    /// A hit inside instance `instance` (an Embree geometry id of the top-level scene): the
    /// prototype's surface, with normals taken to world space.
    ///
    /// Why the lookups cannot miss: Embree numbers the geometries of a scene in the order
    /// they are attached, and `Scene::new` and `build_instances` push one `Geometry` entry
    /// per attachment in that same order (each checked by a `debug_assert_eq!` on the id
    /// returned), so the top-level id Embree reports as `instance_id` indexes a
    /// `Geometry::Instance`, and the prototype-level `geometry_id` and `primitive_id` index
    /// that prototype's own tables. A hit outside them would be an Embree or wrapper bug, not
    /// something any scene file can cause: debug builds stop there, release builds shade it
    /// as the nearest plausible surface ([`Scene::unexpected_hit`]) rather than panic.
    #[cold]
    fn instance_hit(&self, point: Vec3, hit: &Hit, instance: u32) -> SurfaceHit {
        let placed = match self.geometry.get(instance as usize) {
            Some(Geometry::Instance(k)) => self.instances.get(*k),
            _ => None,
        };
        let Some((placed, prototype)) =
            placed.and_then(|p| Some((p, self.prototypes.get(p.prototype)?)))
        else {
            debug_assert!(false, "Embree reported instance {instance}, which is not an instance");
            return self.unexpected_hit(point, hit);
        };
        let nm = placed.normal_matrix;
        match prototype.geometry.get(hit.geometry_id as usize) {
            Some(Geometry::Mesh(index)) if *index < prototype.meshes.len() => {
                let mesh = &prototype.meshes[*index];
                if hit.primitive_id as usize >= mesh.triangles.len() {
                    debug_assert!(
                        false,
                        "primitive {} is not a triangle of its mesh",
                        hit.primitive_id
                    );
                    return self.unexpected_hit(point, hit);
                }
                let (geometric_normal, shading_normal) = mesh_normals(mesh, hit, |n| nm * n);
                SurfaceHit {
                    point,
                    geometric_normal,
                    shading_normal,
                    material: mesh.material,
                    light: None,
                    distance: hit.t,
                }
            }
            Some(Geometry::Spheres) if (hit.primitive_id as usize) < prototype.spheres.len() => {
                let sphere = &prototype.spheres[hit.primitive_id as usize];
                let local = placed.object_from_world.transform_point3(point);
                let n = unit_or(nm * (local - sphere.center), Vec3::Z);
                SurfaceHit {
                    point,
                    geometric_normal: n,
                    shading_normal: n,
                    material: sphere.material,
                    light: None,
                    distance: hit.t,
                }
            }
            _ => {
                debug_assert!(
                    false,
                    "geometry {} is not a shape of its prototype",
                    hit.geometry_id
                );
                self.unexpected_hit(point, hit)
            }
        }
    }

    /// The fallback for a hit the lookups cannot place (see [`Scene::instance_hit`]): the
    /// surface Embree reports, with its geometric normal and the first material, emitting
    /// nothing. Material 0 exists: a hit means there is geometry, and `Scene::new` refuses
    /// geometry whose material is missing.
    #[cold]
    fn unexpected_hit(&self, point: Vec3, hit: &Hit) -> SurfaceHit {
        let n = unit_or(hit.normal, Vec3::Z);
        SurfaceHit {
            point,
            geometric_normal: n,
            shading_normal: n,
            material: 0,
            light: None,
            distance: hit.t,
        }
    }

    /// The camera at the given resolution.
    pub fn camera(&self, width: u32, height: u32) -> Camera {
        Camera::new(&self.camera_data, width, height)
    }

    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    pub fn sphere_count(&self) -> usize {
        self.spheres.len()
    }

    /// The traversal scene, for packet queries.
    pub fn accel(&self) -> &embree::Scene {
        &self.accel
    }

    /// The closest surface along `ray` (whose direction must be unit length).
    ///
    /// Always inlined: the surface is then written straight into the caller's frame.
    #[inline(always)]
    pub fn intersect(&self, ray: &Ray) -> Option<SurfaceHit> {
        let hit = timing::trace(Kind::ClosestHit, ray, || self.accel.intersect(ray));
        hit.map(|hit| self.surface_hit(ray, &hit))
    }

    /// Always inlined, as [`Scene::intersect`]: the shadow ray goes from the caller's
    /// registers into Embree's structure without a store and reload in between.
    #[inline(always)]
    pub fn occluded(&self, ray: &Ray) -> bool {
        timing::trace(Kind::Occlusion, ray, || self.accel.occluded(ray))
    }

    /// Turns an Embree hit of `ray` into the surface it hit.
    #[inline]
    pub fn surface_hit(&self, ray: &Ray, hit: &Hit) -> SurfaceHit {
        let point = ray.at(hit.t);
        if let Some(instance) = hit.instance_id {
            return self.instance_hit(point, hit, instance);
        }
        match self.geometry[hit.geometry_id as usize] {
            Geometry::Mesh(index) => {
                let mesh = &self.meshes[index];
                let (geometric_normal, shading_normal) = mesh_normals(mesh, hit, |n| n);
                SurfaceHit {
                    point,
                    geometric_normal,
                    shading_normal,
                    material: mesh.material,
                    // A two-sided emitter is hit on the side the ray arrives from.
                    light: match self.mesh_back_light_base[index] {
                        Some(back) if ray.direction.dot(geometric_normal) > 0.0 => {
                            Some(back + hit.primitive_id)
                        }
                        _ => self.mesh_light_base[index].map(|base| base + hit.primitive_id),
                    },
                    distance: hit.t,
                }
            }
            // An instance's hits carry `instance_id` (above); one without it is Embree's bug.
            Geometry::Instance(_) => self.unexpected_hit(point, hit),
            Geometry::Spheres => {
                let sphere = &self.spheres[hit.primitive_id as usize];
                let n = unit_or((point - sphere.center) / sphere.radius, Vec3::Z);
                SurfaceHit {
                    point,
                    geometric_normal: n,
                    shading_normal: n,
                    material: sphere.material,
                    light: self.sphere_light[hit.primitive_id as usize],
                    distance: hit.t,
                }
            }
        }
    }

    /// Radiance a surface light emits from `hit` towards `towards_viewer`.
    pub fn emitted(&self, hit: &SurfaceHit, towards_viewer: Vec3) -> Rgb {
        match hit.light.map(|i| &self.lights.lights[i as usize]) {
            Some(Light::Triangle(l)) => l.emitted(towards_viewer),
            Some(Light::Sphere(l)) => l.emitted(hit.point, towards_viewer),
            _ => Rgb::ZERO,
        }
    }

    /// Solid-angle density, at `reference`, of next-event estimation choosing the surface
    /// light `light` and on it the point `point` (selection probability included).
    pub fn light_pdf_incident_w(&self, light: u32, reference: Vec3, point: Vec3) -> f32 {
        let pmf = self.lights.selection_pmf(light as usize);
        pmf * match &self.lights.lights[light as usize] {
            Light::Triangle(l) => l.pdf_incident_w(reference, point),
            Light::Sphere(l) => l.pdf_incident_w(reference, point),
            _ => 0.0,
        }
    }
}

/// The sphere around the geometry's axis-aligned bounds (centre and half diagonal), as
/// SmallVCM's `BuildSceneSphere`: the camera is not part of it, so the default merge radius
/// (`--radius` × this radius) and a distant light's emission disk depend on the geometry
/// alone. A scene without geometry gets a sphere at the camera.
fn bounding_sphere(data: &SceneData) -> SceneBounds {
    let (mut lo, mut hi) = bounds(&data.meshes, &data.spheres);
    // Instances: each prototype's box, its corners placed by each instance.
    let boxes: Vec<(Vec3, Vec3)> =
        data.instancing.prototypes.iter().map(|p| bounds(&p.meshes, &p.spheres)).collect();
    for instance in &data.instancing.instances {
        let Some(&(plo, phi)) = boxes.get(instance.prototype as usize) else { continue };
        if plo.cmpgt(phi).any() {
            continue;
        }
        for corner in 0..8 {
            let c = Vec3::select(
                glam::BVec3::new(corner & 1 != 0, corner & 2 != 0, corner & 4 != 0),
                phi,
                plo,
            );
            let w = instance.world_from_object.transform_point3(c);
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    if lo.cmpgt(hi).any() {
        lo = data.camera.position;
        hi = data.camera.position;
    }
    let center = (lo + hi) * 0.5;
    SceneBounds { center, radius: ((hi - lo).length() * 0.5).max(1e-3) }
}

/// The axis-aligned box (low and high corners) of `meshes` and `spheres`; empty: +∞ and −∞.
fn bounds(meshes: &[Mesh], spheres: &[Sphere]) -> (Vec3, Vec3) {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for p in meshes.iter().flat_map(|m| m.positions.iter()) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    for s in spheres {
        lo = lo.min(s.center - Vec3::splat(s.radius));
        hi = hi.max(s.center + Vec3::splat(s.radius));
    }
    (lo, hi)
}

/// Builds one Embree scene per prototype and an instance of it in `builder` per placement;
/// returns the prototypes, the placements and the triangles the placements stand for.
type Built = (Vec<PrototypeGeometry>, Vec<Placed>, u64);

fn build_instances(
    device: &Device,
    builder: &mut embree::SceneBuilder,
    geometry: &mut Vec<Geometry>,
    instancing: &Instancing,
    material_count: u32,
) -> Result<Built, String> {
    let mut prototypes = Vec::with_capacity(instancing.prototypes.len());
    let mut accels = Vec::with_capacity(instancing.prototypes.len());
    for p in &instancing.prototypes {
        if let Some(m) = p.meshes.iter().find(|m| m.material >= material_count) {
            return Err(format!(
                "prototype {} mesh {} refers to a missing material",
                p.name, m.name
            ));
        }
        if let Some(s) = p.spheres.iter().find(|s| s.material >= material_count) {
            return Err(format!(
                "prototype {} sphere {} refers to a missing material",
                p.name, s.name
            ));
        }
        let emits = p.meshes.iter().any(|m| is_emissive(m.emission))
            || p.spheres.iter().any(|s| is_emissive(s.emission));
        if emits {
            return Err(format!("prototype {}: instanced geometry cannot emit", p.name));
        }
        let mut b = device.scene_builder().map_err(|e| e.to_string())?;
        let mut ids = Vec::new();
        let mut meshes = Vec::new();
        for mesh in p.meshes.iter().filter(|m| !m.triangles.is_empty()) {
            b.add_triangles(&mesh.positions, &mesh.triangles)
                .map_err(|e| format!("prototype {} mesh {}: {e}", p.name, mesh.name))?;
            ids.push(Geometry::Mesh(meshes.len()));
            meshes.push(mesh.clone());
        }
        if !p.spheres.is_empty() {
            let packed: Vec<Vec4> = p.spheres.iter().map(|s| s.center.extend(s.radius)).collect();
            b.add_spheres(&packed).map_err(|e| format!("prototype {}: {e}", p.name))?;
            ids.push(Geometry::Spheres);
        }
        accels.push(Arc::new(b.commit().map_err(|e| e.to_string())?));
        prototypes.push(PrototypeGeometry { geometry: ids, meshes, spheres: p.spheres.clone() });
    }
    let mut placed = Vec::with_capacity(instancing.instances.len());
    let mut triangles = 0u64;
    for (k, instance) in instancing.instances.iter().enumerate() {
        let p = instance.prototype as usize;
        let (Some(accel), Some(proto)) = (accels.get(p), prototypes.get(p)) else {
            return Err(format!("instance {k} refers to a missing prototype"));
        };
        let m = instance.world_from_object;
        let linear = Mat3::from_mat4(m);
        let det = linear.determinant();
        if !(det.is_finite() && det.abs() > 1e-30) {
            return Err(format!("instance {k}: the transform is singular or not finite"));
        }
        let id = builder.add_instance(accel, m).map_err(|e| format!("instance {k}: {e}"))?;
        debug_assert_eq!(id as usize, geometry.len());
        geometry.push(Geometry::Instance(placed.len()));
        triangles += proto.meshes.iter().map(|m| m.triangles.len() as u64).sum::<u64>();
        placed.push(Placed {
            prototype: p,
            object_from_world: m.inverse(),
            normal_matrix: linear.inverse().transpose(),
        });
    }
    Ok((prototypes, placed, triangles))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Vectors over many magnitudes, signs and the edge cases (zeros of both signs,
    /// subnormals, lengths whose square under- or overflows, infinities, NaN).
    fn vectors() -> Vec<Vec3> {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let special =
            [0.0, -0.0, 1e-45, -1e-40, 1e-20, 1.0, -3.5, 1e19, -1e30, f32::INFINITY, f32::NAN];
        let mut out = Vec::new();
        for _ in 0..20_000 {
            let mut c = [0.0f32; 3];
            for x in &mut c {
                let r = next();
                *x = if r % 8 == 0 {
                    special[(r >> 8) as usize % special.len()]
                } else {
                    // Sign, mantissa and an exponent over about 1e-30 .. 1e30.
                    let mantissa = (r >> 8) as u32 & 0x7f_ffff;
                    let exponent = 27 + (r >> 40) as u32 % 200;
                    f32::from_bits(((r >> 63) as u32) << 31 | exponent << 23 | mantissa)
                };
            }
            out.push(Vec3::from(c));
        }
        out
    }

    fn bits(v: Vec3) -> [u32; 3] {
        v.to_array().map(f32::to_bits)
    }

    #[test]
    fn unit_or_is_normalize_or_bit_for_bit() {
        let vs = vectors();
        let mut fallbacks = 0;
        for v in &vs {
            let fallback = Vec3::new(0.25, -0.5, 2.0);
            assert_eq!(bits(unit_or(*v, fallback)), bits(v.normalize_or(fallback)), "{v}");
            fallbacks += (unit_or(*v, fallback) == fallback) as u32;
        }
        // The edge cases were reached: some vectors fall back, most do not.
        assert!(fallbacks > 100 && fallbacks < vs.len() as u32 / 2, "{fallbacks} fallbacks");
    }

    /// A ray end pushed off its surface as it was computed before `Vec3A` and SSE `max`
    /// (commit 48bce4c).
    fn reference_push(p: Vec3, n: Vec3, towards: Vec3) -> Vec3 {
        let side = if n.dot(towards) >= 0.0 { 1.0 } else { -1.0 };
        p + n * (side * (1e-4 * (1.0 + p.abs().max_element())))
    }

    /// `SurfaceHit::shadow_ray_to` as it was computed before (commit 48bce4c).
    fn reference_shadow_ray(hit: &SurfaceHit, target: Vec3, target_normal: Option<Vec3>) -> Ray {
        let origin = reference_push(hit.point, hit.geometric_normal, target - hit.point);
        let end = match target_normal {
            Some(n) => reference_push(target, n, origin - target),
            None => target,
        };
        let to_end = end - origin;
        let length = to_end.length();
        if length > 0.0 {
            Ray::segment(origin, to_end / length, length * (1.0 - 1e-4))
        } else {
            Ray::segment(origin, Vec3::Z, 0.0)
        }
    }

    /// The bits, every NaN as one (which NaN an operation on two returns depends on the
    /// order of its operands, which LLVM may swap for additions and products).
    fn ray_bits(r: &Ray) -> [u32; 8] {
        let b = |x: f32| if x.is_nan() { f32::NAN.to_bits() } else { x.to_bits() };
        let [ox, oy, oz] = r.origin.to_array();
        let [dx, dy, dz] = r.direction.to_array();
        [ox, oy, oz, dx, dy, dz, r.t_near, r.t_far].map(b)
    }

    #[test]
    fn ray_ends_are_the_vec3_arithmetic_bit_for_bit() {
        let vs: Vec<Vec3> = vectors().into_iter().filter(|v| !v.is_nan()).collect();
        let unit = |v: Vec3| v.normalize_or(Vec3::Y);
        let mut checked = 0;
        for w in vs.chunks_exact(4) {
            let hit = SurfaceHit {
                point: w[0],
                geometric_normal: unit(w[1]),
                shading_normal: unit(w[1]),
                material: 0,
                light: None,
                distance: 1.0,
            };
            for target_normal in [Some(unit(w[3])), None] {
                let new = hit.shadow_ray_to(w[2], target_normal);
                let old = reference_shadow_ray(&hit, w[2], target_normal);
                assert_eq!(ray_bits(&new), ray_bits(&old), "{hit:?} -> {} {target_normal:?}", w[2]);
            }
            let spawned = hit.spawn(w[2]);
            let old = Ray::new(reference_push(hit.point, hit.geometric_normal, w[2]), w[2]);
            assert_eq!(ray_bits(&spawned), ray_bits(&old), "{hit:?} along {}", w[2]);
            checked += 1;
        }
        assert!(checked > 4000);
    }
}
