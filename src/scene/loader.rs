//! The scene loader: a scene folder's `scene.toml` (plus the OBJ/MTL files it names) →
//! [`SceneData`]. The format is documented in `docs/scene-format.md`; the TOML's serde types
//! are in [`super::description`], OBJ/MTL reading in [`super::obj`], built-in shapes in
//! [`super::shapes`], generated meshes (`[[generate]]`) in [`super::generate`].
//!
//! Every problem is an error naming the file and, where known, the line (TOML syntax and
//! OBJ/MTL statements) or the key (`camera.fov`, `shape[2].radius`, …).
//! Recoverable oddities (unknown keys, unsupported MTL statements, rescaled glossy materials, …) are
//! warnings: [`load_scene`] prints them to stderr, [`load_scene_with_warnings`] returns them.

use super::description::{
    CameraDesc, Caps, GenerateDesc, LightDesc, MaterialDesc, MeshDesc, SceneFile, ShapeDesc,
    TransformDesc, Triple,
};
use super::error::Warnings;
use super::generate::{self, TerrainParams, WavesParams};
use super::input::{line_of_offset, read_regular_file};
use super::materials::{check_material, make_glossy};
use super::obj::{self, ObjOptions};
use super::shapes::{
    self, LocalMesh, Transform, DEFAULT_CONE_SEGMENTS, DEFAULT_SPHERE_TESSELLATION,
};
use super::unknown_keys;
use super::{CameraData, LightData, MaterialId, Mesh, SceneData, SceneError, Sphere};
use crate::material::Material;
use crate::settings::MAX_RESOLUTION;
use crate::spectrum::Rgb;
use glam::{Vec2, Vec3};
use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::path::{Path, PathBuf};

/// Largest coordinate magnitude of any point after transforms. Embree and the MIS code square
/// distances in f32 (max ≈ 3.4e38), so points much farther out overflow to infinity; Embree
/// 3 has been seen to abort on rays from such points.
pub const MAX_COORDINATE: f32 = 1.0e18;

/// Largest scene file read.
pub const MAX_TOML_BYTES: u64 = 16 << 20;
/// Largest tessellation (per direction) of an ellipsoid.
pub const MAX_TESSELLATION: u32 = 4096;
/// Long side of the default `test_resolution`.
pub const DEFAULT_TEST_SIDE: u32 = 64;

/// Largest number of facets around a cone.
pub const MAX_CONE_SEGMENTS: u32 = 65536;
/// Environment variable read by [`LoadOptions::from_env`] (and so by [`load_scene`] and
/// [`load_scene_with_warnings`]): the value of [`LoadOptions::generated_triangles`].
pub const GENERATED_TRIANGLES_ENV: &str = "OVCM_GENERATED_TRIANGLES";

/// Choices made by whoever loads a scene rather than by the scene file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Replaces the total triangle count of the `[[generate]]` entries that take a
    /// `triangles` count (`terrain`, `waves`): each gets a share in proportion to its own
    /// `triangles` (at least 2). Must be in 2 … 50,000,000. `None`: as the file says.
    pub generated_triangles: Option<u64>,
}

/// An [`GENERATED_TRIANGLES_ENV`] value that is not a number of triangles.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{GENERATED_TRIANGLES_ENV}={value:?}: expected a number of triangles")]
pub struct BadEnvironment {
    pub value: String,
}

impl LoadOptions {
    /// Options from the environment: `OVCM_GENERATED_TRIANGLES` (an integer; `_` separators
    /// are allowed) sets [`LoadOptions::generated_triangles`]. Unset or empty: no override.
    pub fn from_env() -> Result<LoadOptions, BadEnvironment> {
        let Some(value) = std::env::var_os(GENERATED_TRIANGLES_ENV) else {
            return Ok(LoadOptions::default());
        };
        let text = value.to_string_lossy();
        let text = text.trim();
        if text.is_empty() {
            return Ok(LoadOptions::default());
        }
        let count = text
            .replace('_', "")
            .parse::<u64>()
            .map_err(|_| BadEnvironment { value: text.to_owned() })?;
        Ok(LoadOptions { generated_triangles: Some(count) })
    }
}

/// A loaded scene and the warnings met while loading it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedScene {
    pub data: SceneData,
    pub warnings: Vec<String>,
    /// Every file the scene read: the scene file, then each OBJ and the MTL files it names
    /// (the inputs a render must not overwrite).
    pub files: Vec<PathBuf>,
    /// What a pbrt file's `Film`, `Sampler` and `Integrator` ask for (all `None` for TOML
    /// scenes), for the command line to use where it was given nothing.
    pub file_defaults: FileDefaults,
}

/// Render settings a scene file suggests (pbrt's `Film` filename, `Sampler` pixel samples).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FileDefaults {
    /// The output image, relative to the scene file's folder.
    pub output: Option<PathBuf>,
    /// Samples per pixel.
    pub spp: Option<u32>,
}

/// Loads a scene folder (containing `scene.toml`) or a `.toml` file with the options of
/// [`LoadOptions::from_env`]; warnings go to stderr.
pub fn load_scene(path: &Path) -> Result<SceneData, SceneError> {
    load_scene_reporting(path).map(|loaded| loaded.data)
}

/// Like [`load_scene`], but also returns the files read (the warnings, already printed to
/// stderr, are left out).
pub fn load_scene_reporting(path: &Path) -> Result<LoadedScene, SceneError> {
    let options = LoadOptions::from_env().map_err(|e| SceneError::invalid(path, e.to_string()))?;
    let mut warnings = Warnings::new();
    let result = load_into(path, &options, &mut warnings);
    for w in warnings.messages() {
        eprintln!("warning: {w}");
    }
    let (data, files, file_defaults) = result?;
    Ok(LoadedScene { data, warnings: Vec::new(), files, file_defaults })
}

/// Like [`load_scene`], but returns the warnings instead of printing them.
pub fn load_scene_with_warnings(path: &Path) -> Result<LoadedScene, SceneError> {
    let options = LoadOptions::from_env().map_err(|e| SceneError::invalid(path, e.to_string()))?;
    load_scene_with_options(path, &options)
}

/// Loads a scene with the given options (the environment is not read); returns the warnings.
pub fn load_scene_with_options(
    path: &Path,
    options: &LoadOptions,
) -> Result<LoadedScene, SceneError> {
    let mut warnings = Warnings::new();
    let (data, files, file_defaults) = load_into(path, options, &mut warnings)?;
    Ok(LoadedScene { data, warnings: warnings.into_messages(), files, file_defaults })
}

/// The scene file a path names: `dir/scene.toml` for a folder, the path itself for a
/// `.toml` or `.pbrt` file.
pub fn scene_file_path(path: &Path) -> Result<PathBuf, SceneError> {
    let meta =
        fs::metadata(path).map_err(|e| SceneError::io(path, format!("cannot open scene: {e}")))?;
    if meta.is_dir() {
        Ok(path.join("scene.toml"))
    } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"))
        || super::pbrt::is_pbrt_path(path)
    {
        Ok(path.to_path_buf())
    } else {
        Err(SceneError::invalid(
            path,
            "expected a scene folder (containing scene.toml), a .toml file or a .pbrt file",
        ))
    }
}

/// For toml's "invalid table header / duplicate key `K` in table `T`" at byte `at` of
/// `text`: a message naming the table and the line where it was first defined.
fn duplicate_table(text: &str, at: usize, message: &str) -> Option<String> {
    if !message.starts_with("invalid table header") || !message.contains("duplicate key") {
        return None;
    }
    let line_start = text[..at.min(text.len())].rfind('\n').map_or(0, |i| i + 1);
    let header = text[line_start..].lines().next()?.trim();
    let header = header.split('#').next().unwrap_or(header).trim();
    let name = header.trim_start_matches('[').trim_end_matches(']').trim();
    let normalised = |h: &str| h.split('#').next().unwrap_or(h).replace(' ', "");
    let first = text[..line_start]
        .lines()
        .position(|l| normalised(l.trim()) == normalised(header))
        .map_or(String::new(), |i| format!(" (first on line {})", i + 1));
    Some(format!(
        "table [{name}] is defined twice{first}: each table may appear only once (merge the two)"
    ))
}

/// `name` of serde's "missing field `name`" message.
fn missing_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("missing field `")?;
    rest.split('`').next()
}

/// The scene and every file read for it.
fn load_into(
    path: &Path,
    options: &LoadOptions,
    warnings: &mut Warnings,
) -> Result<(SceneData, Vec<PathBuf>, FileDefaults), SceneError> {
    let toml_path = scene_file_path(path)?;
    if super::pbrt::is_pbrt_path(&toml_path) {
        let scene = super::pbrt::load(&toml_path, warnings)?;
        let base = toml_path.parent().map(Path::to_path_buf).unwrap_or_default();
        let defaults = FileDefaults {
            output: scene.defaults.output.map(|o| base.join(o)),
            spp: scene.defaults.spp,
        };
        return Ok((scene.data, scene.files, defaults));
    }
    let bytes = read_regular_file(&toml_path, MAX_TOML_BYTES, "scene file")?;
    let bytes = bytes.strip_prefix(&[0xEF, 0xBB, 0xBF][..]).unwrap_or(&bytes);
    let text = std::str::from_utf8(bytes).map_err(|e| {
        SceneError::parse(&toml_path, line_of_offset(bytes, e.valid_up_to()), "not valid UTF-8")
    })?;
    let file: SceneFile = toml::from_str(text).map_err(|e| {
        let mut message = e.message().trim().to_string();
        if let Some(missing) = missing_field(&message).map(str::to_string) {
            for (key, line) in unknown_keys::misspellings_of(text, &missing) {
                let at = line.map(|l| format!(" on line {l}")).unwrap_or_default();
                message.push_str(&format!(" (is `{key}`{at} a misspelling of `{missing}`?)"));
            }
        }
        if let Some(better) = e.span().and_then(|span| duplicate_table(text, span.start, &message))
        {
            message = better;
        }
        match e.span() {
            Some(span) => {
                SceneError::parse(&toml_path, line_of_offset(text.as_bytes(), span.start), message)
            }
            None => SceneError::invalid(&toml_path, message),
        }
    })?;
    for unknown in unknown_keys::unknown_keys(text, &file) {
        warnings.warn(unknown.message(&toml_path));
    }
    let name = file.name.clone().unwrap_or_else(|| default_scene_name(&toml_path));
    let base_dir = toml_path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut builder = Builder {
        toml_path: &toml_path,
        options,
        base_dir,
        warnings,
        materials: Vec::new(),
        material_names: Vec::new(),
        toml_ids: BTreeMap::new(),
        mtl_ids: HashMap::new(),
        used: Vec::new(),
        meshes: Vec::new(),
        spheres: Vec::new(),
        lights: Vec::new(),
        files: vec![toml_path.clone()],
    };
    let data = builder.build(name, file)?;
    Ok((data, builder.files, FileDefaults::default()))
}

/// The folder's name for `…/NAME/scene.toml`, else the file stem.
fn default_scene_name(toml_path: &Path) -> String {
    let stem = toml_path.file_stem().map(|s| s.to_string_lossy().into_owned());
    if toml_path.file_name().is_some_and(|n| n == "scene.toml") {
        let parent = toml_path.parent().unwrap_or(Path::new("."));
        let parent = if parent.as_os_str().is_empty() { Path::new(".") } else { parent };
        let folder = parent.file_name().map(|n| n.to_string_lossy().into_owned()).or_else(|| {
            fs::canonicalize(parent)
                .ok()
                .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        });
        if let Some(folder) = folder {
            return folder;
        }
    }
    stem.unwrap_or_else(|| "scene".to_string())
}

struct Builder<'a> {
    toml_path: &'a Path,
    options: &'a LoadOptions,
    base_dir: PathBuf,
    warnings: &'a mut Warnings,
    materials: Vec<Material>,
    material_names: Vec<String>,
    toml_ids: BTreeMap<String, MaterialId>,
    /// (MTL file, material name) → id, so that MTL materials are added once.
    mtl_ids: HashMap<(PathBuf, String), MaterialId>,
    used: Vec<bool>,
    meshes: Vec<Mesh>,
    spheres: Vec<Sphere>,
    lights: Vec<LightData>,
    /// Every file read, the scene file first ([`LoadedScene::files`]).
    files: Vec<PathBuf>,
}

impl Builder<'_> {
    fn err(&self, key: &str, message: impl std::fmt::Display) -> SceneError {
        SceneError::invalid(self.toml_path, format!("{key}: {message}"))
    }

    fn vec3(&self, key: &str, v: [f32; 3]) -> Result<Vec3, SceneError> {
        let v = Vec3::from(v);
        if !v.is_finite() {
            Err(self.err(key, format!("must be finite, got {v}")))
        } else if v.abs().max_element() > MAX_COORDINATE {
            Err(self.err(key, format!("must be within ±{MAX_COORDINATE:e}, got {v}")))
        } else {
            Ok(v)
        }
    }

    fn number(&self, key: &str, x: f32) -> Result<f32, SceneError> {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(key, format!("must be finite, got {x}")))
        }
    }

    /// A non-negative finite colour (emission, light power).
    fn colour(&self, key: &str, c: Triple) -> Result<Rgb, SceneError> {
        let c = self.vec3(key, c.0)?;
        if c.min_element() < 0.0 {
            return Err(self.err(key, format!("colours must not be negative, got {c}")));
        }
        Ok(c)
    }

    fn resolution(&self, key: &str, r: [u32; 2]) -> Result<(u32, u32), SceneError> {
        for side in r {
            if side == 0 || side > MAX_RESOLUTION {
                return Err(self.err(
                    key,
                    format!("width and height must be in 1 … {MAX_RESOLUTION}, got {r:?}"),
                ));
            }
        }
        Ok((r[0], r[1]))
    }

    fn transform(&self, key: &str, t: Option<&TransformDesc>) -> Result<Transform, SceneError> {
        let Some(t) = t else { return Ok(Transform::IDENTITY) };
        let scale = self.vec3(&format!("{key}.scale"), t.scale.unwrap_or(Triple::ONE).0)?;
        if scale.abs().min_element() == 0.0 {
            return Err(self.err(&format!("{key}.scale"), format!("must not be zero, got {scale}")));
        }
        let rotate = self.vec3(&format!("{key}.rotate"), t.rotate.unwrap_or([0.0; 3]))?;
        let translate = self.vec3(&format!("{key}.translate"), t.translate.unwrap_or([0.0; 3]))?;
        let transform = Transform::from_scale_rotate_translate(scale, rotate, translate);
        if !transform.is_invertible() {
            return Err(self.err(key, "the transform is singular or not finite"));
        }
        Ok(transform)
    }

    /// The id of scene material `name` (`key` is where it was named).
    fn toml_material(&mut self, key: &str, name: &str) -> Result<MaterialId, SceneError> {
        match self.toml_ids.get(name) {
            Some(&id) => {
                self.used[id as usize] = true;
                Ok(id)
            }
            None => {
                let known: Vec<&str> = self.toml_ids.keys().map(String::as_str).collect();
                let known = if known.is_empty() {
                    "none are defined".to_string()
                } else {
                    known.join(", ")
                };
                Err(self.err(
                    key,
                    format!("unknown material '{name}' (the [materials] tables define: {known})"),
                ))
            }
        }
    }

    fn add_material(&mut self, name: String, material: Material) -> MaterialId {
        let id = self.materials.len() as MaterialId;
        self.materials.push(material);
        self.material_names.push(name);
        self.used.push(false);
        id
    }

    fn intern_mtl(&mut self, m: &obj::MtlMaterial) -> MaterialId {
        let key = (m.file.clone(), m.name.clone());
        if let Some(&id) = self.mtl_ids.get(&key) {
            return id;
        }
        let file = m
            .file
            .file_name()
            .map_or_else(|| m.file.display().to_string(), |n| n.to_string_lossy().into_owned());
        let id = self.add_material(format!("{file}:{}", m.name), m.material.clone());
        self.used[id as usize] = true;
        self.mtl_ids.insert(key, id);
        id
    }

    fn material(&mut self, name: &str, desc: &MaterialDesc) -> Result<Material, SceneError> {
        let key = format!("materials.{name}");
        let c = |field: &str, t: Triple| -> Result<Rgb, SceneError> {
            self.vec3(&format!("{key}.{field}"), t.0)
        };
        let material = match desc {
            MaterialDesc::Diffuse { albedo } => Material::Diffuse { albedo: c("albedo", *albedo)? },
            MaterialDesc::Glossy { diffuse, specular, exponent } => {
                let diffuse = c("diffuse", *diffuse)?;
                let specular = c("specular", *specular)?;
                let exponent = self.number(&format!("{key}.exponent"), *exponent)?;
                check_material(&Material::Glossy { diffuse, specular, exponent })
                    .map_err(|e| self.err(&key, e))?;
                make_glossy(diffuse, specular, exponent, &key, self.warnings)
            }
            MaterialDesc::RoughConductor { reflectance, roughness } => Material::RoughConductor {
                reflectance: c("reflectance", *reflectance)?,
                roughness: self.number(&format!("{key}.roughness"), *roughness)?,
            },
            MaterialDesc::Mirror { reflectance } => {
                Material::Mirror { reflectance: c("reflectance", *reflectance)? }
            }
            MaterialDesc::Dielectric { ior, tint } => Material::Dielectric {
                ior: self.number(&format!("{key}.ior"), *ior)?,
                tint: c("tint", *tint)?,
            },
        };
        check_material(&material).map_err(|e| self.err(&key, e))?;
        Ok(material)
    }

    fn camera(&self, c: &CameraDesc) -> Result<CameraData, SceneError> {
        let position = self.vec3("camera.position", c.position)?;
        let look_at = self.vec3("camera.look_at", c.look_at)?;
        let up = self.vec3("camera.up", c.up)?;
        let fov = self.number("camera.fov", c.fov)?;
        if !(fov > 0.0 && fov < 180.0) {
            return Err(self.err("camera.fov", format!("must be in (0, 180) degrees, got {fov}")));
        }
        let (width, height) = self.resolution("camera.resolution", c.resolution)?;
        let view = look_at - position;
        let view_dir = view.normalize_or_zero();
        if view_dir == Vec3::ZERO || !view_dir.is_finite() {
            return Err(self.err("camera.look_at", "must differ from camera.position"));
        }
        let up_dir = up.normalize_or_zero();
        if up_dir == Vec3::ZERO {
            return Err(self.err("camera.up", "must not be zero"));
        }
        if view_dir.cross(up_dir).length() < 1e-4 {
            return Err(
                self.err("camera.up", format!("{up} is parallel to the view direction {view_dir}"))
            );
        }
        Ok(CameraData { position, look_at, up, vertical_fov_degrees: fov, width, height })
    }

    fn build(&mut self, name: String, file: SceneFile) -> Result<SceneData, SceneError> {
        if file.description.contains(['\n', '\r']) {
            return Err(self.err("description", "must be a single line"));
        }
        if file.max_depth == 0 {
            return Err(self.err("max_depth", "must be at least 1"));
        }
        let camera = self.camera(&file.camera)?;
        let test_resolution = match file.test_resolution {
            Some(r) => self.resolution("test_resolution", r)?,
            None => default_test_resolution(camera.width, camera.height),
        };

        for (mat_name, desc) in &file.materials {
            let material = self.material(mat_name, desc)?;
            let id = self.add_material(mat_name.clone(), material);
            self.toml_ids.insert(mat_name.clone(), id);
        }
        for (i, mesh) in file.meshes.iter().enumerate() {
            self.mesh(i, mesh)?;
        }
        for (i, shape) in file.shapes.iter().enumerate() {
            self.shape(i, shape)?;
        }
        let counts = self.generated_triangles(&file.generators)?;
        for (i, (desc, count)) in file.generators.iter().zip(counts).enumerate() {
            self.generate(i, desc, count)?;
        }
        for (i, light) in file.lights.iter().enumerate() {
            let light = self.light(i, light)?;
            self.lights.push(light);
        }

        let emits = |c: Rgb| c.max_element() > 0.0;
        let has_light = self.lights.iter().any(|l| match l {
            LightData::Point { intensity, .. } => emits(*intensity),
            LightData::Directional { irradiance, .. } => emits(*irradiance),
            LightData::Environment { radiance } => emits(*radiance),
            LightData::MeshBack { .. } => false, // its mesh's emission counts below
        }) || self.meshes.iter().any(|m| emits(m.emission))
            || self.spheres.iter().any(|s| emits(s.emission));
        if self.meshes.is_empty() && self.spheres.is_empty() {
            self.warnings.warn(format!(
                "{}: the scene has no geometry (no mesh, shape or generated mesh with a face): \
                 nothing for rays to hit",
                self.toml_path.display()
            ));
        }
        if !has_light {
            return Err(SceneError::invalid(
                self.toml_path,
                "the scene has no light: add a [[light]], an `emission` on a shape or mesh, or \
                 an MTL material with Ke > 0",
            ));
        }
        let unused: Vec<&str> = self
            .toml_ids
            .iter()
            .filter(|(_, &id)| !self.used[id as usize])
            .map(|(n, _)| n.as_str())
            .collect();
        if !unused.is_empty() {
            self.warnings.warn(format!(
                "{}: materials defined but not used: {}",
                self.toml_path.display(),
                unused.join(", ")
            ));
        }

        Ok(SceneData {
            name,
            description: file.description,
            camera,
            test_resolution,
            materials: std::mem::take(&mut self.materials),
            material_names: std::mem::take(&mut self.material_names),
            meshes: std::mem::take(&mut self.meshes),
            spheres: std::mem::take(&mut self.spheres),
            lights: std::mem::take(&mut self.lights),
            max_depth: file.max_depth,
            instancing: Default::default(),
        })
    }

    fn mesh(&mut self, i: usize, desc: &MeshDesc) -> Result<(), SceneError> {
        let key = format!("mesh[{i}]");
        let transform = self.transform(&format!("{key}.transform"), desc.transform.as_ref())?;
        let override_all = match &desc.material {
            Some(n) => Some(self.toml_material(&format!("{key}.material"), n)?),
            None => None,
        };
        let emission = match desc.emission {
            Some(e) => Some(self.colour(&format!("{key}.emission"), e)?),
            None => None,
        };
        let mut overrides = BTreeMap::new();
        for (mtl_name, scene_name) in &desc.overrides {
            let id = self.toml_material(&format!("{key}.overrides.\"{mtl_name}\""), scene_name)?;
            overrides.insert(mtl_name.as_str(), id);
        }

        if desc.file.trim().is_empty() {
            return Err(self.err(&format!("{key}.file"), "is empty: name an OBJ file"));
        }
        let obj_path = self.base_dir.join(&desc.file);
        let toml_name = self.toml_path.file_name().unwrap_or_default().to_string_lossy();
        let options = ObjOptions {
            materials_overridden: override_all.is_some(),
            referenced_by: format!("{key}.file in {toml_name}"),
        };
        let data = obj::load_obj(&obj_path, &options, self.warnings)?;
        self.files.extend(data.files.iter().cloned());

        for mtl_name in overrides.keys() {
            if !data.materials.iter().any(|m| m.name == *mtl_name) {
                let mut known: Vec<&str> = data.materials.iter().map(|m| m.name.as_str()).collect();
                known.sort_unstable();
                known.dedup();
                return Err(self.err(
                    &format!("{key}.overrides"),
                    format!(
                        "{} has no MTL material '{mtl_name}' (it has: {})",
                        desc.file,
                        if known.is_empty() { "none".to_string() } else { known.join(", ") }
                    ),
                ));
            }
        }

        let label = desc.name.clone();
        for group in data.groups {
            let mtl = group.material.and_then(|k| data.materials.get(k));
            let material = match (override_all, mtl) {
                (Some(id), _) => id,
                (None, Some(m)) => match overrides.get(m.name.as_str()) {
                    Some(&id) => id,
                    None => self.intern_mtl(m),
                },
                (None, None) => {
                    return Err(SceneError::invalid(
                        &obj_path,
                        format!(
                            "'{}' has faces without a material (no usemtl before them); set \
                             `material` on {key} in {toml_name}",
                            group.name
                        ),
                    ))
                }
            };
            let emission = emission.or(mtl.map(|m| m.emission)).unwrap_or(Vec3::ZERO);
            let name = match &label {
                Some(l) => match group.name.split_once(": ") {
                    Some((_, object)) => format!("{l}: {object}"),
                    None => l.clone(),
                },
                None => group.name,
            };
            let local = LocalMesh {
                positions: group.positions,
                normals: group.normals,
                triangles: group.triangles,
            };
            self.push_mesh(&key, name, local, &transform, material, emission)?;
        }
        Ok(())
    }

    fn push_mesh(
        &mut self,
        key: &str,
        name: String,
        mut local: LocalMesh,
        transform: &Transform,
        material: MaterialId,
        emission: Rgb,
    ) -> Result<(), SceneError> {
        transform.apply(&mut local);
        if local.positions.iter().any(|p| !p.is_finite()) {
            return Err(self.err(key, format!("'{name}': transformed positions are not finite")));
        }
        if let Some(p) = local.positions.iter().find(|p| p.abs().max_element() > MAX_COORDINATE) {
            return Err(self.err(
                key,
                format!("'{name}': transformed position {p} is beyond ±{MAX_COORDINATE:e}"),
            ));
        }
        if let Some(normals) = &local.normals {
            if normals.iter().any(|n| *n == Vec3::ZERO || !n.is_finite()) {
                local.normals = None;
            }
        }
        // Zero-area triangles (repeated or collinear corners, e.g. the fan of a degenerate
        // polygon) can never be hit and would be lights of zero area: dropped, counted.
        let all = local.triangles.len();
        let positions = &local.positions;
        local.triangles.retain(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            (b - a).cross(c - a).length_squared() > 0.0
        });
        let dropped = all - local.triangles.len();
        let at = format!("{}: {key} '{name}'", self.toml_path.display());
        if local.triangles.is_empty() && all > 0 {
            let light = if emission.max_element() > 0.0 {
                "; it emits light, but a light without area has no power"
            } else {
                ""
            };
            self.warnings
                .warn(format!("{at}: no faces kept: all {all} triangles have zero area{light}"));
            return Ok(());
        }
        if dropped > 0 {
            self.warnings
                .warn(format!("{at}: {dropped} of {all} triangles have zero area; dropped"));
        }
        self.meshes.push(Mesh {
            name,
            positions: local.positions,
            normals: local.normals,
            triangles: local.triangles,
            material,
            emission,
        });
        Ok(())
    }

    fn shape(&mut self, i: usize, desc: &ShapeDesc) -> Result<(), SceneError> {
        let key = format!("shape[{i}]");
        let name = desc.name().map_or_else(|| format!("{key} ({})", desc.kind()), str::to_string);
        let (material, emission, transform) = match desc {
            ShapeDesc::Sphere { material, emission, transform, .. }
            | ShapeDesc::Rectangle { material, emission, transform, .. }
            | ShapeDesc::Box { material, emission, transform, .. }
            | ShapeDesc::Cone { material, emission, transform, .. } => {
                (material, emission, transform)
            }
        };
        let material = self.toml_material(&format!("{key}.material"), material)?;
        let emission = match emission {
            Some(e) => self.colour(&format!("{key}.emission"), *e)?,
            None => Vec3::ZERO,
        };
        let transform = self.transform(&format!("{key}.transform"), transform.as_ref())?;
        match desc {
            ShapeDesc::Sphere { center, radius, tessellation, .. } => {
                let center = self.vec3(&format!("{key}.center"), *center)?;
                let radius = self.number(&format!("{key}.radius"), *radius)?;
                if radius <= 0.0 {
                    return Err(
                        self.err(&format!("{key}.radius"), format!("must be > 0, got {radius}"))
                    );
                }
                if let Some(s) = transform.uniform_scale() {
                    let center = transform.point(center);
                    let radius = radius * s;
                    if !center.is_finite() || !radius.is_finite() || radius <= 0.0 {
                        return Err(self.err(&key, "the transformed sphere is not finite"));
                    }
                    if center.abs().max_element() + radius > MAX_COORDINATE {
                        return Err(self.err(
                            &key,
                            format!("the transformed sphere reaches beyond ±{MAX_COORDINATE:e}"),
                        ));
                    }
                    self.spheres.push(Sphere { name, center, radius, material, emission });
                    return Ok(());
                }
                let (slices, stacks) = match tessellation {
                    Some([a, b]) => (*a, *b),
                    None => DEFAULT_SPHERE_TESSELLATION,
                };
                if !(3..=MAX_TESSELLATION).contains(&slices)
                    || !(2..=MAX_TESSELLATION).contains(&stacks)
                {
                    return Err(self.err(
                        &format!("{key}.tessellation"),
                        format!(
                            "[slices, stacks] must be in [3 … {MAX_TESSELLATION}, 2 … \
                             {MAX_TESSELLATION}], got [{slices}, {stacks}]"
                        ),
                    ));
                }
                let mut local = shapes::uv_sphere(slices, stacks);
                let to_place =
                    Transform::from_scale_rotate_translate(Vec3::splat(radius), Vec3::ZERO, center);
                to_place.apply(&mut local);
                self.push_mesh(&key, name, local, &transform, material, emission)
            }
            ShapeDesc::Rectangle { .. } => {
                self.push_mesh(&key, name, shapes::rectangle(), &transform, material, emission)
            }
            ShapeDesc::Box { .. } => {
                self.push_mesh(&key, name, shapes::unit_box(), &transform, material, emission)
            }
            ShapeDesc::Cone { bottom_radius, top_radius, height, caps, segments, .. } => {
                let bottom = self.number(&format!("{key}.bottom_radius"), *bottom_radius)?;
                let top = self.number(&format!("{key}.top_radius"), *top_radius)?;
                let height = self.number(&format!("{key}.height"), *height)?;
                for (field, r) in [("bottom_radius", bottom), ("top_radius", top)] {
                    if r < 0.0 {
                        return Err(
                            self.err(&format!("{key}.{field}"), format!("must be ≥ 0, got {r}"))
                        );
                    }
                }
                if bottom == 0.0 && top == 0.0 {
                    return Err(self.err(&key, "bottom_radius and top_radius are both 0"));
                }
                if height <= 0.0 {
                    return Err(
                        self.err(&format!("{key}.height"), format!("must be > 0, got {height}"))
                    );
                }
                let segments = segments.unwrap_or(DEFAULT_CONE_SEGMENTS);
                if !(3..=MAX_CONE_SEGMENTS).contains(&segments) {
                    return Err(self.err(
                        &format!("{key}.segments"),
                        format!("must be in 3 … {MAX_CONE_SEGMENTS}, got {segments}"),
                    ));
                }
                let (cap_bottom, cap_top) = match caps {
                    Caps::None => (false, false),
                    Caps::Bottom => (true, false),
                    Caps::Top => (false, true),
                    Caps::Both => (true, true),
                };
                let local = shapes::cone(bottom, top, height, segments, cap_bottom, cap_top);
                self.push_mesh(&key, name, local, &transform, material, emission)
            }
        }
    }

    /// Checks the `triangles` of every `[[generate]]` entry and applies
    /// [`LoadOptions::generated_triangles`]: the count each entry is built with (`None` for
    /// the generators without one).
    fn generated_triangles(
        &self,
        generators: &[GenerateDesc],
    ) -> Result<Vec<Option<u64>>, SceneError> {
        let range = generate::MIN_TRIANGLES..=generate::MAX_TRIANGLES;
        let mut counts = Vec::with_capacity(generators.len());
        for (i, g) in generators.iter().enumerate() {
            let count = g.triangles();
            if let Some(t) = count {
                if !range.contains(&t) {
                    return Err(self.err(
                        &format!("generate[{i}].triangles"),
                        format!(
                            "must be in {} … {}, got {t}",
                            generate::MIN_TRIANGLES,
                            generate::MAX_TRIANGLES
                        ),
                    ));
                }
            }
            counts.push(count);
        }
        let Some(total) = self.options.generated_triangles else { return Ok(counts) };
        if !range.contains(&total) {
            return Err(self.err(
                "generated triangles",
                format!(
                    "the override ({GENERATED_TRIANGLES_ENV} or LoadOptions::generated_triangles) \
                     must be in {} … {}, got {total}",
                    generate::MIN_TRIANGLES,
                    generate::MAX_TRIANGLES
                ),
            ));
        }
        let declared: u64 = counts.iter().flatten().sum();
        Ok(counts
            .into_iter()
            .map(|c| {
                c.map(|t| {
                    let share = (total as f64 * t as f64 / declared as f64).round() as u64;
                    share.clamp(generate::MIN_TRIANGLES, generate::MAX_TRIANGLES)
                })
            })
            .collect())
    }

    fn size2(&self, key: &str, size: [f32; 2]) -> Result<Vec2, SceneError> {
        let v = Vec2::from(size);
        if !(v.is_finite() && v.min_element() > 0.0) {
            return Err(self.err(key, format!("must be two finite numbers > 0, got {size:?}")));
        }
        Ok(v)
    }

    fn positive(&self, key: &str, x: f32) -> Result<f32, SceneError> {
        let x = self.number(key, x)?;
        if x <= 0.0 {
            return Err(self.err(key, format!("must be > 0, got {x}")));
        }
        Ok(x)
    }

    fn generate(
        &mut self,
        i: usize,
        desc: &GenerateDesc,
        triangles: Option<u64>,
    ) -> Result<(), SceneError> {
        let key = format!("generate[{i}]");
        let name = desc.name().map_or_else(|| format!("{key} ({})", desc.kind()), str::to_string);
        let (emission, transform) = match desc {
            GenerateDesc::Terrain { emission, transform, .. }
            | GenerateDesc::Waves { emission, transform, .. }
            | GenerateDesc::Tiles { emission, transform, .. } => (emission, transform),
        };
        let emission = match emission {
            Some(e) => self.colour(&format!("{key}.emission"), *e)?,
            None => Vec3::ZERO,
        };
        let transform = self.transform(&format!("{key}.transform"), transform.as_ref())?;
        let triangles = triangles.unwrap_or(0);
        match desc {
            GenerateDesc::Terrain {
                material,
                size,
                height,
                seed,
                octaves,
                roughness,
                frequency,
                ..
            } => {
                let material = self.toml_material(&format!("{key}.material"), material)?;
                let size = self.size2(&format!("{key}.size"), *size)?;
                let height = self.positive(&format!("{key}.height"), *height)?;
                let frequency = self.positive(&format!("{key}.frequency"), *frequency)?;
                let roughness = self.number(&format!("{key}.roughness"), *roughness)?;
                if !(roughness > 0.0 && roughness < 1.0) {
                    return Err(self.err(
                        &format!("{key}.roughness"),
                        format!("must be in (0, 1), got {roughness}"),
                    ));
                }
                if !(1..=generate::MAX_OCTAVES).contains(octaves) {
                    return Err(self.err(
                        &format!("{key}.octaves"),
                        format!("must be in 1 … {}, got {octaves}", generate::MAX_OCTAVES),
                    ));
                }
                let params = TerrainParams {
                    triangles,
                    size,
                    height,
                    seed: *seed,
                    octaves: *octaves,
                    roughness,
                    frequency,
                };
                let local = generate::terrain(&params);
                self.push_mesh(&key, name, local, &transform, material, emission)
            }
            GenerateDesc::Waves { material, size, amplitude, wavelength, waves, seed, .. } => {
                let material = self.toml_material(&format!("{key}.material"), material)?;
                let size = self.size2(&format!("{key}.size"), *size)?;
                let amplitude = self.number(&format!("{key}.amplitude"), *amplitude)?;
                if amplitude < 0.0 {
                    return Err(self.err(
                        &format!("{key}.amplitude"),
                        format!("must be ≥ 0, got {amplitude}"),
                    ));
                }
                let wavelength = self.positive(&format!("{key}.wavelength"), *wavelength)?;
                if !(1..=generate::MAX_WAVES).contains(waves) {
                    return Err(self.err(
                        &format!("{key}.waves"),
                        format!("must be in 1 … {}, got {waves}", generate::MAX_WAVES),
                    ));
                }
                let params = WavesParams {
                    triangles,
                    size,
                    amplitude,
                    wavelength,
                    waves: *waves,
                    seed: *seed,
                };
                let local = generate::waves(&params);
                self.push_mesh(&key, name, local, &transform, material, emission)
            }
            GenerateDesc::Tiles { materials, size, tiles, .. } => {
                if materials.is_empty() {
                    return Err(
                        self.err(&format!("{key}.materials"), "must name at least one material")
                    );
                }
                let ids = materials
                    .iter()
                    .enumerate()
                    .map(|(k, m)| self.toml_material(&format!("{key}.materials[{k}]"), m))
                    .collect::<Result<Vec<_>, _>>()?;
                let size = self.size2(&format!("{key}.size"), *size)?;
                if tiles.iter().any(|&n| !(1..=generate::MAX_TILES).contains(&n)) {
                    return Err(self.err(
                        &format!("{key}.tiles"),
                        format!(
                            "tiles along x and z must be in 1 … {}, got {tiles:?}",
                            generate::MAX_TILES
                        ),
                    ));
                }
                let groups = generate::tiles(size, (tiles[0], tiles[1]), ids.len());
                for (k, (local, id)) in groups.into_iter().zip(ids).enumerate() {
                    if local.triangles.is_empty() {
                        continue;
                    }
                    let part = format!("{name}: {}", materials[k]);
                    self.push_mesh(&key, part, local, &transform, id, emission)?;
                }
                Ok(())
            }
        }
    }

    fn light(&self, i: usize, desc: &LightDesc) -> Result<LightData, SceneError> {
        let key = format!("light[{i}]");
        Ok(match desc {
            LightDesc::Point { position, intensity } => LightData::Point {
                position: self.vec3(&format!("{key}.position"), *position)?,
                intensity: self.colour(&format!("{key}.intensity"), *intensity)?,
            },
            LightDesc::Directional { direction, irradiance } => {
                let d = self.vec3(&format!("{key}.direction"), *direction)?.normalize_or_zero();
                if d == Vec3::ZERO || !d.is_finite() {
                    return Err(self.err(&format!("{key}.direction"), "must not be zero"));
                }
                LightData::Directional {
                    direction: d,
                    irradiance: self.colour(&format!("{key}.irradiance"), *irradiance)?,
                }
            }
            LightDesc::Environment { radiance } => LightData::Environment {
                radiance: self.colour(&format!("{key}.radiance"), *radiance)?,
            },
        })
    }
}

/// The camera resolution scaled down so that its long side is at most 64 pixels.
fn default_test_resolution(width: u32, height: u32) -> (u32, u32) {
    let long = width.max(height);
    if long <= DEFAULT_TEST_SIDE {
        return (width, height);
    }
    let scale = DEFAULT_TEST_SIDE as f64 / long as f64;
    let side = |s: u32| ((s as f64 * scale).round() as u32).max(1);
    (side(width), side(height))
}
