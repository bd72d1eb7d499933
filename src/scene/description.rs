//! The scene file (`scene.toml`) as written: serde types mirroring the TOML, before any
//! validation. Unknown keys are ignored here and reported as warnings by
//! [`super::unknown_keys`].
//! `docs/scene-format.md` documents each key; [`super::loader`] validates and resolves.

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;
use std::fmt;

/// Three numbers written either as `[x, y, z]` or as one number meaning `[n, n, n]`
/// (colours: a grey; scales: uniform).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triple(pub [f32; 3]);

impl Triple {
    pub const ONE: Triple = Triple([1.0; 3]);
}

impl Serialize for Triple {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Triple {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Triple, D::Error> {
        struct TripleVisitor;

        impl<'de> Visitor<'de> for TripleVisitor {
            type Value = Triple;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or an array of 3 numbers")
            }

            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Triple, E> {
                Ok(Triple([v as f32; 3]))
            }

            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Triple, E> {
                Ok(Triple([v as f32; 3]))
            }

            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Triple, E> {
                Ok(Triple([v as f32; 3]))
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Triple, A::Error> {
                let mut out = [0.0f32; 3];
                let mut n = 0usize;
                while let Some(x) = seq.next_element::<f64>()? {
                    if let Some(slot) = out.get_mut(n) {
                        *slot = x as f32;
                    }
                    n += 1;
                }
                if n != 3 {
                    return Err(de::Error::invalid_length(n, &self));
                }
                Ok(Triple(out))
            }
        }

        deserializer.deserialize_any(TripleVisitor)
    }
}

fn default_max_depth() -> u32 {
    10
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

fn default_center() -> [f32; 3] {
    [0.0; 3]
}

fn default_tint() -> Triple {
    Triple::ONE
}

/// The whole `scene.toml`.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct SceneFile {
    /// Defaults to the scene folder's name (or the file stem for other `.toml` files).
    pub name: Option<String>,
    /// One line: the light transport this scene stresses.
    #[serde(default)]
    pub description: String,
    #[serde(default = "default_max_depth")]
    pub max_depth: u32,
    /// Defaults to the camera resolution scaled down to at most 64 pixels on the long side.
    pub test_resolution: Option<[u32; 2]>,
    pub camera: CameraDesc,
    #[serde(default)]
    pub materials: BTreeMap<String, MaterialDesc>,
    #[serde(default, rename = "mesh")]
    pub meshes: Vec<MeshDesc>,
    #[serde(default, rename = "shape")]
    pub shapes: Vec<ShapeDesc>,
    #[serde(default, rename = "light")]
    pub lights: Vec<LightDesc>,
    #[serde(default, rename = "generate")]
    pub generators: Vec<GenerateDesc>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct CameraDesc {
    pub position: [f32; 3],
    pub look_at: [f32; 3],
    #[serde(default = "default_up")]
    pub up: [f32; 3],
    /// Vertical field of view in degrees.
    pub fov: f32,
    pub resolution: [u32; 2],
}

/// `[materials.NAME]`: one of the renderer's material models.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum MaterialDesc {
    Diffuse {
        albedo: Triple,
    },
    Glossy {
        diffuse: Triple,
        specular: Triple,
        exponent: f32,
    },
    RoughConductor {
        reflectance: Triple,
        roughness: f32,
    },
    Mirror {
        #[serde(default = "default_tint")]
        reflectance: Triple,
    },
    Dielectric {
        ior: f32,
        #[serde(default = "default_tint")]
        tint: Triple,
    },
}

/// `transform = { scale = …, rotate = […], translate = […] }`: scale, then rotate about X,
/// Y, Z (degrees), then translate. Only a table: serde would read an array such as
/// `[[2, 2, 2], [0, 90, 0], [0, 1, 0]]` as `[scale, rotate, translate]`, which looks like a
/// matrix and is not one, so an array is refused.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TransformDesc {
    pub scale: Option<Triple>,
    pub rotate: Option<[f32; 3]>,
    pub translate: Option<[f32; 3]>,
}

/// [`TransformDesc`]'s fields, read by serde's derived code (from a table only).
#[derive(Deserialize)]
struct TransformFields {
    scale: Option<Triple>,
    rotate: Option<[f32; 3]>,
    translate: Option<[f32; 3]>,
}

impl<'de> Deserialize<'de> for TransformDesc {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<TransformDesc, D::Error> {
        struct TableOnly;

        impl<'de> Visitor<'de> for TableOnly {
            type Value = TransformDesc;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(
                    "`transform` as a table such as { scale = 2, rotate = [0, 90, 0], translate = [0, 1, \
                     0] } (an array is not read as a matrix)",
                )
            }

            fn visit_map<A: de::MapAccess<'de>>(self, map: A) -> Result<TransformDesc, A::Error> {
                let f = TransformFields::deserialize(de::value::MapAccessDeserializer::new(map))?;
                Ok(TransformDesc { scale: f.scale, rotate: f.rotate, translate: f.translate })
            }
        }

        deserializer.deserialize_map(TableOnly)
    }
}

/// `[[mesh]]`: triangles from an OBJ file.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct MeshDesc {
    /// OBJ path, relative to the scene file.
    pub file: String,
    /// A name for messages (default: the file name).
    pub name: Option<String>,
    /// Replaces every material the OBJ's MTL files give.
    pub material: Option<String>,
    /// Replaces the emission of every face (default: the MTL `Ke`).
    pub emission: Option<Triple>,
    pub transform: Option<TransformDesc>,
    /// MTL material name → scene material name, replacing single MTL materials.
    #[serde(default)]
    pub overrides: BTreeMap<String, String>,
}

/// `[[shape]]`: a built-in shape.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum ShapeDesc {
    Sphere {
        name: Option<String>,
        #[serde(default = "default_center")]
        center: [f32; 3],
        radius: f32,
        material: String,
        emission: Option<Triple>,
        transform: Option<TransformDesc>,
        /// `[slices, stacks]` when a non-uniform transform turns it into a mesh.
        tessellation: Option<[u32; 2]>,
    },
    Rectangle {
        name: Option<String>,
        material: String,
        emission: Option<Triple>,
        transform: Option<TransformDesc>,
    },
    Box {
        name: Option<String>,
        material: String,
        emission: Option<Triple>,
        transform: Option<TransformDesc>,
    },
    /// An open cone frustum (a tube when the radii are equal) around the y axis from `y = 0`
    /// to `y = height`, optionally closed by flat caps.
    Cone {
        name: Option<String>,
        bottom_radius: f32,
        top_radius: f32,
        height: f32,
        #[serde(default)]
        caps: Caps,
        /// Facets around the axis.
        segments: Option<u32>,
        material: String,
        emission: Option<Triple>,
        transform: Option<TransformDesc>,
    },
}

/// Which ends of a [`ShapeDesc::Cone`] are closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Caps {
    #[default]
    None,
    Bottom,
    Top,
    Both,
}

impl ShapeDesc {
    pub fn kind(&self) -> &'static str {
        match self {
            ShapeDesc::Sphere { .. } => "sphere",
            ShapeDesc::Rectangle { .. } => "rectangle",
            ShapeDesc::Box { .. } => "box",
            ShapeDesc::Cone { .. } => "cone",
        }
    }

    pub fn name(&self) -> Option<&str> {
        match self {
            ShapeDesc::Sphere { name, .. }
            | ShapeDesc::Rectangle { name, .. }
            | ShapeDesc::Box { name, .. }
            | ShapeDesc::Cone { name, .. } => name.as_deref(),
        }
    }
}

/// `[[light]]`: a light that is not a surface.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum LightDesc {
    Point { position: [f32; 3], intensity: Triple },
    Directional { direction: [f32; 3], irradiance: Triple },
    Environment { radiance: Triple },
}

fn default_octaves() -> u32 {
    8
}

fn default_roughness() -> f32 {
    0.5
}

fn default_frequency() -> f32 {
    3.0
}

fn default_waves() -> u32 {
    8
}

/// `[[generate]]`: a mesh generated at load time, in the xz plane centred at the origin and
/// facing +y before `transform`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum GenerateDesc {
    /// A fractal height field.
    Terrain {
        name: Option<String>,
        material: String,
        emission: Option<Triple>,
        transform: Option<TransformDesc>,
        /// At least this many triangles (the loader option may replace it).
        triangles: u64,
        /// Extent in x and z.
        size: [f32; 2],
        /// Heights span `0 … height`.
        height: f32,
        #[serde(default)]
        seed: u32,
        #[serde(default = "default_octaves")]
        octaves: u32,
        #[serde(default = "default_roughness")]
        roughness: f32,
        #[serde(default = "default_frequency")]
        frequency: f32,
    },
    /// A water surface: a sum of sine waves.
    Waves {
        name: Option<String>,
        material: String,
        emission: Option<Triple>,
        transform: Option<TransformDesc>,
        triangles: u64,
        size: [f32; 2],
        amplitude: f32,
        wavelength: f32,
        #[serde(default = "default_waves")]
        waves: u32,
        #[serde(default)]
        seed: u32,
    },
    /// A plane of square tiles whose materials alternate.
    Tiles {
        name: Option<String>,
        /// Tile `(i, j)` gets `materials[(i + j) % len]`.
        materials: Vec<String>,
        emission: Option<Triple>,
        transform: Option<TransformDesc>,
        size: [f32; 2],
        /// Tiles along x and along z.
        tiles: [u32; 2],
    },
}

impl GenerateDesc {
    pub fn kind(&self) -> &'static str {
        match self {
            GenerateDesc::Terrain { .. } => "terrain",
            GenerateDesc::Waves { .. } => "waves",
            GenerateDesc::Tiles { .. } => "tiles",
        }
    }

    pub fn name(&self) -> Option<&str> {
        match self {
            GenerateDesc::Terrain { name, .. }
            | GenerateDesc::Waves { name, .. }
            | GenerateDesc::Tiles { name, .. } => name.as_deref(),
        }
    }

    /// The requested triangle count of the generators that take one.
    pub fn triangles(&self) -> Option<u64> {
        match self {
            GenerateDesc::Terrain { triangles, .. } | GenerateDesc::Waves { triangles, .. } => {
                Some(*triangles)
            }
            GenerateDesc::Tiles { .. } => None,
        }
    }
}
