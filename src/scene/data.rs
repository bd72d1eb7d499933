//! A scene as the loader resolves it: plain data, before anything is built for rendering.
//! `loader` produces it from TOML/OBJ; tests and generators may build it directly.

pub use crate::camera::CameraData;
use crate::material::Material;
use crate::spectrum::Rgb;
use glam::Vec3;

/// Index into [`SceneData::materials`].
pub type MaterialId = u32;

/// A triangle mesh with one material (an OBJ with several materials becomes several meshes).
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// For messages: "file.obj: object name" or the TOML shape's name.
    pub name: String,
    /// World-space positions (transforms already applied).
    pub positions: Vec<Vec3>,
    /// Optional per-vertex unit shading normals, same length as `positions`.
    pub normals: Option<Vec<Vec3>>,
    /// Counter-clockwise triangles (geometric normal `(p1 - p0) x (p2 - p0)`).
    pub triangles: Vec<[u32; 3]>,
    pub material: MaterialId,
    /// Emitted radiance of each face's front side (zero: not a light).
    pub emission: Rgb,
}

/// An exact sphere.
#[derive(Debug, Clone, PartialEq)]
pub struct Sphere {
    pub name: String,
    pub center: Vec3,
    pub radius: f32,
    pub material: MaterialId,
    /// Emitted radiance of the outer surface (zero: not a light).
    pub emission: Rgb,
}

/// Lights that are not surfaces (surfaces emit through `emission` on meshes and spheres).
#[derive(Debug, Clone, PartialEq)]
pub enum LightData {
    /// Radiant intensity `intensity` (W/sr per channel) in every direction.
    Point { position: Vec3, intensity: Rgb },
    /// A sun: irradiance `irradiance` on a surface facing it, light travelling along `direction`.
    Directional { direction: Vec3, irradiance: Rgb },
    /// Constant radiance from every direction at infinity.
    Environment { radiance: Rgb },
    /// The back of every face of `meshes[mesh]` emits that mesh's `emission` too (pbrt's
    /// two-sided area lights): the render-ready scene adds one back-facing triangle light
    /// per face, so each side is a one-sided light of its own, sampled cosine-weighted from
    /// its side, and the pair emits twice one side's power.
    MeshBack { mesh: usize },
}

/// Geometry stored once and placed many times (pbrt's `ObjectBegin` … `ObjectInstance`), in
/// its own space. It does not emit (pbrt-v4 does not instance area lights either).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Prototype {
    pub name: String,
    pub meshes: Vec<Mesh>,
    pub spheres: Vec<Sphere>,
}

/// One placement of a [`Prototype`]: an Embree instance, not a copy of its triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// Index into [`Instancing::prototypes`].
    pub prototype: u32,
    /// World from prototype space: affine (bottom row 0 0 0 1), finite, invertible.
    pub world_from_object: glam::Mat4,
}

/// Instanced geometry (empty for scenes without it).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Instancing {
    pub prototypes: Vec<Prototype>,
    pub instances: Vec<Instance>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SceneData {
    /// Short name (the scene folder's name).
    pub name: String,
    /// One line: what light transport this scene stresses.
    pub description: String,
    pub camera: CameraData,
    /// A small resolution for tests and quick checks.
    pub test_resolution: (u32, u32),
    pub materials: Vec<Material>,
    /// Same order as `materials`, for messages and overrides.
    pub material_names: Vec<String>,
    pub meshes: Vec<Mesh>,
    pub spheres: Vec<Sphere>,
    pub lights: Vec<LightData>,
    /// Maximum path length (segments) the scene suggests; the command line overrides it.
    pub max_depth: u32,
    /// Prototypes placed by instances (pbrt scenes' `ObjectInstance`).
    pub instancing: Instancing,
}
