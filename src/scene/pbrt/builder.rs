//! The graphics state machine: pbrt-v4's statements, in order, build the scene. The CTM,
//! `ReverseOrientation`, the current material and area light are attributes, saved and
//! restored by `AttributeBegin`/`AttributeEnd`; shapes are put in world space as they come
//! (or in an object's space between `ObjectBegin` and `ObjectEnd`).
//!
//! Orientation (pbrt-v4's rule for one-sided lights and for which side of a dielectric is
//! inside): a triangle's front is its winding normal transformed as a normal by the CTM,
//! flipped by `ReverseOrientation`; when the mesh has per-vertex normals, the front is their
//! side. ovcm's front is the winding normal of the world-space triangle, so the winding is
//! swapped where the two differ — for a transform that swaps handedness, which reverses the
//! winding normal, exactly when `ReverseOrientation` is not set.

use super::camera::{self, PbrtCamera};
use super::lexer::Pos;
use super::materials::{self, Resolved, Textures};
use super::params::{Param, ParamSet, SpectrumValue};
use super::shapes::{self, ObjectMesh};
use super::spectrum::{self, Approximated};
use super::statements::{Arg, PbrtError, Statement};
use super::{ply, Report};
use crate::camera::CameraData;
use crate::material::Material;
use crate::scene::loader::MAX_COORDINATE;
use crate::scene::{LightData, MaterialId, Mesh, SceneData, Sphere};
use crate::spectrum::Rgb;
use glam::{Mat3, Mat4, Vec3};
use std::collections::HashMap;
use std::path::PathBuf;

/// Film, sampler and integrator settings a pbrt file gives, which the command line may use
/// as its defaults.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FileDefaults {
    /// `Film "string filename"` (relative to the scene file's folder).
    pub output: Option<PathBuf>,
    /// `Sampler "integer pixelsamples"`.
    pub spp: Option<u32>,
    /// `Integrator "integer maxdepth"` (pbrt counts bounces; ovcm's max depth, in segments,
    /// is one more: see [`SceneData::max_depth`]).
    pub pbrt_max_depth: Option<u32>,
    /// `Film` resolution.
    pub resolution: (u32, u32),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum MatRef {
    /// pbrt's default, diffuse 0.5 (created when first used).
    Default,
    Id(MaterialId),
    Interface,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct AreaLight {
    radiance: Rgb,
    two_sided: bool,
}

#[derive(Debug, Clone)]
struct State {
    ctm: Mat4,
    /// `ActiveTransform`: whether transforms apply to the start time (the only one used)
    /// and to the end time (where they differ, pbrt blurs the motion between the two).
    start_active: bool,
    end_active: bool,
    reverse: bool,
    material: MatRef,
    area: Option<AreaLight>,
    /// `Attribute "shape" …` parameters: defaults for later shapes.
    shape_defaults: Vec<Param>,
    light_defaults: Vec<Param>,
    material_defaults: Vec<Param>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scope {
    Attribute,
    Transform,
    Object,
}

/// A shape list: the world's, or one object's.
#[derive(Debug, Clone, Default)]
pub struct Shapes {
    pub meshes: Vec<Mesh>,
    pub spheres: Vec<Sphere>,
}

/// An `ObjectInstance`: which object, and its transform (pbrt world from object).
#[derive(Debug, Clone)]
pub struct InstanceUse {
    pub object: String,
    pub transform: Mat4,
    pub pos: Pos,
}

/// Everything the statements built, in pbrt's world space (before any mirroring).
pub struct Built {
    pub world: Shapes,
    pub objects: HashMap<String, Shapes>,
    pub instances: Vec<InstanceUse>,
    pub materials: Vec<Material>,
    pub material_names: Vec<String>,
    pub lights: Vec<LightData>,
    pub camera: Option<PbrtCamera>,
    pub defaults: FileDefaults,
}

/// Reads a file named by the scene (PLY, image), relative to the main file's folder;
/// returns its bytes. The loader checks and records it.
pub type ReadFile<'a> = dyn FnMut(&str, Pos) -> Result<Vec<u8>, PbrtError> + 'a;

pub struct Builder<'a> {
    state: State,
    stack: Vec<(State, Scope, Pos)>,
    in_world: bool,
    named_cs: HashMap<String, Mat4>,
    named_materials: HashMap<String, MatRef>,
    textures: Textures,
    materials: Vec<Material>,
    material_names: Vec<String>,
    default_material: Option<MaterialId>,
    world: Shapes,
    objects: HashMap<String, Shapes>,
    object: Option<(String, Shapes)>,
    instances: Vec<InstanceUse>,
    lights: Vec<LightData>,
    camera: Option<PbrtCamera>,
    defaults: FileDefaults,
    pub report: &'a mut Report,
    read: &'a mut ReadFile<'a>,
}

fn err(pos: Pos, message: impl Into<String>) -> PbrtError {
    PbrtError { pos, message: message.into() }
}

fn number(args: &[Arg], i: usize) -> f32 {
    match args.get(i) {
        Some(Arg::Num(x)) => *x as f32,
        _ => 0.0,
    }
}

fn string(args: &[Arg], i: usize) -> &str {
    match args.get(i) {
        Some(Arg::Str(s)) => s,
        _ => "",
    }
}

/// pbrt's `LookAt`: camera from world for an eye at `eye` looking at `target`.
pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Option<Mat4> {
    let dir = (target - eye).normalize_or_zero();
    let right = up.normalize_or_zero().cross(dir).normalize_or_zero();
    if dir == Vec3::ZERO || right == Vec3::ZERO {
        return None;
    }
    let new_up = dir.cross(right);
    let world_from_camera =
        Mat4::from_cols(right.extend(0.0), new_up.extend(0.0), dir.extend(0.0), eye.extend(1.0));
    Some(world_from_camera.inverse())
}

/// The normal matrix of `m`'s linear part up to a positive factor (its cofactor matrix,
/// `det · M⁻ᵀ`, with the determinant's sign divided out): defined even for a singular `m`.
fn normal_matrix(m: &Mat4) -> Mat3 {
    let l = Mat3::from_mat4(*m);
    let (a, b, c) = (l.x_axis, l.y_axis, l.z_axis);
    let cof = Mat3::from_cols(b.cross(c), c.cross(a), a.cross(b));
    if l.determinant() < 0.0 {
        -cof
    } else {
        cof
    }
}

impl<'a> Builder<'a> {
    pub fn new(report: &'a mut Report, read: &'a mut ReadFile<'a>) -> Builder<'a> {
        Builder {
            state: State {
                ctm: Mat4::IDENTITY,
                start_active: true,
                end_active: true,
                reverse: false,
                material: MatRef::Default,
                area: None,
                shape_defaults: Vec::new(),
                light_defaults: Vec::new(),
                material_defaults: Vec::new(),
            },
            stack: Vec::new(),
            in_world: false,
            named_cs: HashMap::new(),
            named_materials: HashMap::new(),
            textures: Textures::new(),
            materials: Vec::new(),
            material_names: Vec::new(),
            default_material: None,
            world: Shapes::default(),
            objects: HashMap::new(),
            object: None,
            instances: Vec::new(),
            lights: Vec::new(),
            camera: None,
            defaults: FileDefaults { resolution: (1280, 720), ..FileDefaults::default() },
            report,
            read,
        }
    }

    fn note(&mut self, pos: Pos, key: &str, message: impl Into<String>) {
        self.report.note(pos, key, message.into());
    }

    /// Reports the parameters a statement did not read.
    fn unused(&mut self, st: &Statement, what: &str) {
        for (pos, name) in st.params.unused() {
            self.note(
                pos,
                &format!("unused {what} {name}"),
                format!("{what}: parameter {name} is not used by ovcm"),
            );
        }
    }

    fn transform(&mut self, st: &Statement, m: Mat4) {
        self.motion_note(st);
        if self.state.start_active {
            self.state.ctm *= m;
        }
    }

    /// A transform for one of the two times only: pbrt would blur the motion between them;
    /// ovcm renders the start time's transform.
    fn motion_note(&mut self, st: &Statement) {
        if self.state.start_active != self.state.end_active {
            let which = if self.state.start_active { "start" } else { "end" };
            self.note(
                st.pos,
                "motion",
                format!(
                    "a transform for the {which} time only (ActiveTransform): no motion blur, \
                     the start time's transform is rendered"
                ),
            );
        }
    }

    fn matrix(st: &Statement) -> Mat4 {
        match st.args.first() {
            // pbrt's matrices are written column by column (translation in 13–15).
            Some(Arg::List(v)) if v.len() == 16 => {
                let a: [f32; 16] = std::array::from_fn(|i| v[i] as f32);
                Mat4::from_cols_array(&a)
            }
            _ => Mat4::IDENTITY,
        }
    }

    fn require_world(&self, st: &Statement) -> Result<(), PbrtError> {
        if self.in_world {
            Ok(())
        } else {
            Err(err(
                st.pos,
                format!("{} before WorldBegin (it belongs in the world block)", st.directive),
            ))
        }
    }

    fn require_options(&self, st: &Statement) -> Result<(), PbrtError> {
        if self.in_world {
            Err(err(st.pos, format!("{} after WorldBegin (it belongs before it)", st.directive)))
        } else {
            Ok(())
        }
    }

    /// Executes one statement.
    pub fn statement(&mut self, st: Statement) -> Result<(), PbrtError> {
        let a = &st.args;
        match st.directive {
            "Translate" => self.transform(
                &st,
                Mat4::from_translation(Vec3::new(number(a, 0), number(a, 1), number(a, 2))),
            ),
            "Scale" => self.transform(
                &st,
                Mat4::from_scale(Vec3::new(number(a, 0), number(a, 1), number(a, 2))),
            ),
            "Rotate" => {
                let axis = Vec3::new(number(a, 1), number(a, 2), number(a, 3));
                if axis.length_squared() == 0.0 {
                    return Err(err(st.pos, "Rotate: the axis is the zero vector"));
                }
                self.transform(
                    &st,
                    Mat4::from_axis_angle(axis.normalize(), number(a, 0).to_radians()),
                );
            }
            "LookAt" => {
                let v = |i| Vec3::new(number(a, i), number(a, i + 1), number(a, i + 2));
                let Some(m) = look_at(v(0), v(3), v(6)) else {
                    return Err(err(
                        st.pos,
                        "LookAt: the eye and the target coincide, or the up vector is parallel to the view",
                    ));
                };
                self.transform(&st, m);
            }
            "Transform" => {
                self.motion_note(&st);
                if self.state.start_active {
                    self.state.ctm = Self::matrix(&st);
                }
            }
            "ConcatTransform" => self.transform(&st, Self::matrix(&st)),
            "Identity" => {
                self.motion_note(&st);
                if self.state.start_active {
                    self.state.ctm = Mat4::IDENTITY;
                }
            }
            "CoordinateSystem" => {
                self.named_cs.insert(string(a, 0).to_owned(), self.state.ctm);
            }
            "CoordSysTransform" => match self.named_cs.get(string(a, 0)) {
                Some(m) => self.state.ctm = *m,
                None => {
                    let name = string(a, 0).to_owned();
                    self.note(
                        st.pos,
                        "coordsys",
                        format!("CoordSysTransform: no coordinate system \"{name}\"; ignored"),
                    );
                }
            },
            "ActiveTransform" => match string(a, 0) {
                "StartTime" => (self.state.start_active, self.state.end_active) = (true, false),
                "EndTime" => (self.state.start_active, self.state.end_active) = (false, true),
                "All" => (self.state.start_active, self.state.end_active) = (true, true),
                other => {
                    return Err(err(
                        st.pos,
                        format!(
                            "ActiveTransform: expected StartTime, EndTime or All, got \"{other}\""
                        ),
                    ))
                }
            },
            "TransformTimes" => {
                self.note(st.pos, "motion", "TransformTimes: motion blur is not supported")
            }
            "ReverseOrientation" => self.state.reverse = !self.state.reverse,
            "AttributeBegin" => self.stack.push((self.state.clone(), Scope::Attribute, st.pos)),
            "TransformBegin" => self.stack.push((self.state.clone(), Scope::Transform, st.pos)),
            "AttributeEnd" | "TransformEnd" => {
                let want = if st.directive == "AttributeEnd" {
                    Scope::Attribute
                } else {
                    Scope::Transform
                };
                match self.stack.pop() {
                    Some((saved, scope, _)) if scope == want => {
                        if want == Scope::Transform {
                            self.state.ctm = saved.ctm;
                            self.state.start_active = saved.start_active;
                            self.state.end_active = saved.end_active;
                        } else {
                            self.state = saved;
                        }
                    }
                    Some((_, _, begin)) => {
                        return Err(err(
                            st.pos,
                            format!(
                                "{} does not match the block opened at line {}",
                                st.directive, begin.line
                            ),
                        ))
                    }
                    None => {
                        let begin = if want == Scope::Attribute {
                            "AttributeBegin"
                        } else {
                            "TransformBegin"
                        };
                        return Err(err(
                            st.pos,
                            format!("{} without a matching {begin}", st.directive),
                        ));
                    }
                }
            }
            "Attribute" => {
                let target = string(a, 0).to_owned();
                let params = st.params.params.clone();
                match target.as_str() {
                    "shape" => self.state.shape_defaults.extend(params),
                    "light" => self.state.light_defaults.extend(params),
                    "material" => self.state.material_defaults.extend(params),
                    "medium" | "texture" => {
                        self.note(st.pos, "attribute", format!("Attribute \"{target}\" is not used by ovcm"))
                    }
                    other => return Err(err(st.pos, format!("Attribute: unknown target \"{other}\" (shape, light, material, medium or texture)"))),
                }
                return Ok(());
            }
            "Option" => {
                self.note(st.pos, "option", "Option statements are ignored");
                return Ok(());
            }
            "ColorSpace" => {
                if string(a, 0) != "srgb" {
                    let cs = string(a, 0).to_owned();
                    self.note(
                        st.pos,
                        "colorspace",
                        format!("ColorSpace \"{cs}\": colours are read as linear sRGB"),
                    );
                }
            }
            "Camera" => {
                self.require_options(&st)?;
                self.camera_statement(&st)?;
                self.unused(&st, "Camera");
            }
            "Film" => {
                self.require_options(&st)?;
                self.film(&st)?;
                self.unused(&st, "Film");
            }
            "Sampler" => {
                self.require_options(&st)?;
                let spp = st.params.int("pixelsamples", 16)?;
                if !(1..=1 << 20).contains(&spp) {
                    return Err(err(
                        st.pos,
                        format!("Sampler: pixelsamples must be in 1 … {}, got {spp}", 1 << 20),
                    ));
                }
                self.defaults.spp = Some(spp as u32);
                // The sampler's kind and its options do not change the expected image.
                for p in &st.params.params {
                    let _ = st.params.spectrum(&p.name).ok();
                    let _ = st.params.string(&p.name).ok();
                    let _ = st.params.bool(&p.name, false).ok();
                }
            }
            "Integrator" => {
                self.require_options(&st)?;
                let depth = st.params.int("maxdepth", 5)?;
                if !(0..=100_000).contains(&depth) {
                    return Err(err(
                        st.pos,
                        format!("Integrator: maxdepth must be in 0 … 100000, got {depth}"),
                    ));
                }
                self.defaults.pbrt_max_depth = Some(depth as u32);
                let kind = string(a, 0).to_owned();
                if !matches!(
                    kind.as_str(),
                    "path" | "volpath" | "bdpt" | "mlt" | "sppm" | "lightpath" | "simplepath"
                ) {
                    self.note(st.pos, "integrator", format!("Integrator \"{kind}\": ovcm renders the full light transport with the algorithm its command line picks"));
                }
                self.unused(&st, "Integrator");
            }
            "PixelFilter" => {
                let kind = string(a, 0).to_owned();
                if kind != "box" {
                    self.note(
                        st.pos,
                        "filter",
                        format!("PixelFilter \"{kind}\": ovcm's box filter (one pixel) is used"),
                    );
                }
                for p in &st.params.params {
                    let _ = st.params.floats(&p.name, &["float"]);
                }
            }
            "Accelerator" => {
                for p in &st.params.params {
                    let _ = st.params.spectrum(&p.name);
                    let _ = st.params.string(&p.name);
                }
            }
            "WorldBegin" => {
                self.require_options(&st)?;
                self.in_world = true;
                self.state.ctm = Mat4::IDENTITY;
                self.named_cs.insert("world".into(), Mat4::IDENTITY);
            }
            "WorldEnd" => {}
            "MakeNamedMedium" | "MediumInterface" => {
                self.note(
                    st.pos,
                    "media",
                    format!("{}: participating media are not supported (ignored)", st.directive),
                );
                for p in &st.params.params {
                    let _ = st.params.spectrum(&p.name);
                    let _ = st.params.string(&p.name);
                }
            }
            "Texture" => {
                self.require_world(&st)?;
                self.texture(&st)?;
                self.unused(&st, "Texture");
            }
            "Material" | "MakeNamedMaterial" => {
                self.require_world(&st)?;
                self.material(&st)?;
                self.unused(&st, st.directive);
            }
            "NamedMaterial" => {
                self.require_world(&st)?;
                let name = string(a, 0);
                match self.named_materials.get(name) {
                    Some(m) => self.state.material = *m,
                    None => {
                        let known: Vec<&str> =
                            self.named_materials.keys().map(String::as_str).collect();
                        let mut message = format!("NamedMaterial: no material \"{name}\" was made");
                        if let Some(s) = known
                            .iter()
                            .find(|k| crate::scene::unknown_keys::edit_distance(k, name) <= 2)
                        {
                            message.push_str(&format!(" (did you mean \"{s}\"?)"));
                        }
                        return Err(err(st.pos, message));
                    }
                }
            }
            "LightSource" => {
                self.require_world(&st)?;
                self.light(&st)?;
                self.unused(&st, "LightSource");
            }
            "AreaLightSource" => {
                self.require_world(&st)?;
                self.area_light(&st)?;
                self.unused(&st, "AreaLightSource");
            }
            "Shape" => {
                self.require_world(&st)?;
                self.shape(&st)?;
                self.unused(&st, &format!("Shape \"{}\"", string(a, 0)));
            }
            "ObjectBegin" => {
                self.require_world(&st)?;
                if self.object.is_some() {
                    return Err(err(st.pos, "ObjectBegin inside another ObjectBegin"));
                }
                self.stack.push((self.state.clone(), Scope::Object, st.pos));
                self.object = Some((string(a, 0).to_owned(), Shapes::default()));
            }
            "ObjectEnd" => {
                let Some((name, shapes)) = self.object.take() else {
                    return Err(err(st.pos, "ObjectEnd without a matching ObjectBegin"));
                };
                match self.stack.pop() {
                    Some((saved, Scope::Object, _)) => self.state = saved,
                    Some((_, _, begin)) => {
                        return Err(err(
                            st.pos,
                            format!(
                                "ObjectEnd does not match the block opened at line {}",
                                begin.line
                            ),
                        ))
                    }
                    None => return Err(err(st.pos, "ObjectEnd without a matching ObjectBegin")),
                }
                if self.objects.insert(name.clone(), shapes).is_some() {
                    self.note(
                        st.pos,
                        "object twice",
                        format!(
                            "ObjectBegin \"{name}\": defined again; the last definition is used"
                        ),
                    );
                }
            }
            "ObjectInstance" => {
                self.require_world(&st)?;
                if self.object.is_some() {
                    return Err(err(st.pos, "ObjectInstance inside ObjectBegin (nested instancing is not supported by pbrt-v4)"));
                }
                self.instances.push(InstanceUse {
                    object: string(a, 0).to_owned(),
                    transform: self.state.ctm,
                    pos: st.pos,
                });
            }
            "Include" | "Import" => {}
            other => {
                self.note(st.pos, other, format!("{other} is not supported (ignored)"));
            }
        }
        Ok(())
    }

    fn camera_statement(&mut self, st: &Statement) -> Result<(), PbrtError> {
        let kind = string(&st.args, 0);
        if kind != "perspective" {
            return Err(err(
                st.pos,
                format!("Camera \"{kind}\": only \"perspective\" cameras are supported"),
            ));
        }
        let det = self.state.ctm.determinant();
        if !(det.is_finite() && det.abs() > 1e-30) {
            return Err(err(st.pos, "Camera: the transform (CTM) is singular"));
        }
        let world_from_camera = self.state.ctm.inverse();
        if !world_from_camera.is_finite() {
            return Err(err(st.pos, "Camera: the transform (CTM) is singular"));
        }
        let fov = st.params.float("fov", 90.0)?;
        if !(fov > 0.0 && fov < 180.0) {
            return Err(err(st.pos, format!("Camera: fov must be in (0, 180) degrees, got {fov}")));
        }
        let lens = st.params.float("lensradius", 0.0)?;
        if lens != 0.0 {
            self.note(
                st.pos,
                "lens",
                format!(
                    "Camera: lensradius {lens} — ovcm's camera is a pinhole (no depth of field)"
                ),
            );
        }
        let _ = st.params.float("focaldistance", 1e6)?;
        let screen_window = match st.params.floats("screenwindow", &["float"])? {
            None => None,
            Some(v) if v.len() == 4 && v[1] != v[0] && v[3] != v[2] => {
                Some([v[0], v[1], v[2], v[3]])
            }
            Some(_) => {
                return Err(err(
                    st.pos,
                    "Camera: screenwindow must be four numbers x0 x1 y0 y1 (x0 ≠ x1, y0 ≠ y1)",
                ))
            }
        };
        self.named_cs.insert("camera".into(), world_from_camera);
        self.camera = Some(PbrtCamera { world_from_camera, fov_degrees: fov, screen_window });
        Ok(())
    }

    fn film(&mut self, st: &Statement) -> Result<(), PbrtError> {
        let kind = string(&st.args, 0).to_owned();
        if kind != "rgb" {
            self.note(st.pos, "film", format!("Film \"{kind}\": ovcm writes an RGB film"));
        }
        let max = i64::from(crate::settings::MAX_RESOLUTION);
        let x = st.params.int("xresolution", 1280)?;
        let y = st.params.int("yresolution", 720)?;
        for (name, v) in [("xresolution", x), ("yresolution", y)] {
            if !(1..=max).contains(&v) {
                return Err(err(st.pos, format!("Film: {name} must be in 1 … {max}, got {v}")));
            }
        }
        self.defaults.resolution = (x as u32, y as u32);
        if let Some(name) = st.params.string("filename")? {
            self.defaults.output = Some(PathBuf::from(name));
        }
        for name in ["cropwindow", "pixelbounds"] {
            if st.params.params.iter().any(|p| p.name == name) {
                let _ = st.params.floats(name, &["float", "integer"]);
                let _ = st.params.ints(name);
                self.note(
                    st.pos,
                    name,
                    format!("Film: {name} is ignored (the whole image is rendered)"),
                );
            }
        }
        // Exposure-like film settings pbrt applies after rendering.
        for name in
            ["iso", "whitebalance", "exposuretime", "diagonal", "maxcomponentvalue", "savefp16"]
        {
            if st.params.params.iter().any(|p| p.name == name) {
                let _ = st.params.float(name, 0.0);
                let _ = st.params.bool(name, false);
                self.note(
                    st.pos,
                    name,
                    format!("Film: \"{name}\" is ignored (ovcm writes the radiance)"),
                );
            }
        }
        if let Some(sensor) = st.params.string("sensor")? {
            if sensor != "cie1931" {
                self.note(
                    st.pos,
                    "sensor",
                    format!("Film: sensor \"{sensor}\" is ignored (CIE 1931)"),
                );
            }
        }
        Ok(())
    }

    fn texture(&mut self, st: &Statement) -> Result<(), PbrtError> {
        let (name, class) = (string(&st.args, 0).to_owned(), string(&st.args, 2).to_owned());
        let value = match class.as_str() {
            "constant" => match st.params.spectrum("value")? {
                Some(SpectrumValue::Texture(_)) | None => (SpectrumValue::Constant(1.0), None),
                Some(v) => match spectrum::reflectance(&v) {
                    Approximated::Exact(c) => (SpectrumValue::Rgb(c), None),
                    Approximated::StandIn(c, why) => (SpectrumValue::Rgb(c), Some(why)),
                },
            },
            "scale" => {
                let tex = st.params.spectrum("tex")?;
                let scale = st.params.spectrum("scale")?;
                let resolve = |v: Option<SpectrumValue>, textures: &Textures| -> Option<Rgb> {
                    match v {
                        None => Some(Rgb::ONE),
                        Some(SpectrumValue::Texture(t)) => match textures.get(&t) {
                            Some((SpectrumValue::Rgb(c), None)) => Some(*c),
                            Some((SpectrumValue::Constant(x), None)) => Some(Rgb::splat(*x)),
                            _ => None,
                        },
                        Some(v) => match spectrum::reflectance(&v) {
                            Approximated::Exact(c) => Some(c),
                            _ => None,
                        },
                    }
                };
                match (resolve(tex, &self.textures), resolve(scale, &self.textures)) {
                    (Some(a), Some(b)) => (SpectrumValue::Rgb(a * b), None),
                    _ => (
                        SpectrumValue::Rgb(Rgb::splat(0.5)),
                        Some("a scaled non-constant texture: grey 0.5".into()),
                    ),
                }
            }
            "imagemap" => {
                let file = st.params.string("filename")?.unwrap_or_default();
                for p in &st.params.params {
                    let _ = st.params.spectrum(&p.name);
                    let _ = st.params.string(&p.name);
                    let _ = st.params.bool(&p.name, false);
                }
                match self.image_average(&file, st.pos) {
                    Some(c) => (
                        SpectrumValue::Rgb(c),
                        Some(format!("image \"{file}\" replaced by its average {c}")),
                    ),
                    None => (
                        SpectrumValue::Rgb(Rgb::splat(0.5)),
                        Some(format!(
                            "image \"{file}\" could not be read as an EXR or PNG: grey 0.5"
                        )),
                    ),
                }
            }
            other => {
                for p in &st.params.params {
                    let _ = st.params.spectrum(&p.name);
                    let _ = st.params.string(&p.name);
                }
                (
                    SpectrumValue::Rgb(Rgb::splat(0.5)),
                    Some(format!("texture class \"{other}\" is not evaluated: grey 0.5")),
                )
            }
        };
        if let Some(why) = &value.1 {
            self.note(st.pos, &format!("texture {why}"), format!("Texture \"{name}\": {why}"));
        }
        self.textures.insert(name, value);
        Ok(())
    }

    /// The mean colour of an image file (EXR or 8-bit PNG, sRGB-decoded), if readable.
    fn image_average(&mut self, file: &str, pos: Pos) -> Option<Rgb> {
        let bytes = (self.read)(file, pos).ok()?;
        super::images::average(file, &bytes)
    }

    fn material(&mut self, st: &Statement) -> Result<(), PbrtError> {
        let named = st.directive == "MakeNamedMaterial";
        let mut params = st.params.clone();
        let defaults = self.state.material_defaults.clone();
        params.params.splice(0..0, defaults);
        let ty = if named {
            params
                .string("type")?
                .ok_or_else(|| err(st.pos, "MakeNamedMaterial: \"string type\" is missing"))?
        } else {
            string(&st.args, 0).to_owned()
        };
        let mapped = materials::map(&ty, &params, &self.textures)?;
        // Mark what `map` read as read in the statement's own set too.
        for p in &st.params.params {
            if !params.unused().iter().any(|(pos, _)| *pos == p.pos) {
                let _ = st.params.spectrum(&p.name);
                let _ = st.params.string(&p.name);
                let _ = st.params.bool(&p.name, false);
                let _ = st.params.floats(&p.name, &[p.ty.as_str()]);
            }
        }
        for note in &mapped.notes {
            self.note(
                st.pos,
                &format!("material {ty} {note}"),
                format!("{} \"{ty}\": {note}", st.directive),
            );
        }
        let name =
            if named { string(&st.args, 0).to_owned() } else { format!("{ty}@{}", st.pos.line) };
        let reference = match mapped.resolved {
            Resolved::Material(m) => {
                self.materials.push(m);
                self.material_names.push(name.clone());
                MatRef::Id(self.materials.len() as u32 - 1)
            }
            Resolved::Interface => MatRef::Interface,
            Resolved::Named(first) => match self.named_materials.get(&first) {
                Some(m) => *m,
                None => {
                    return Err(err(
                        st.pos,
                        format!("mix: material \"{first}\" was not made before"),
                    ))
                }
            },
        };
        if named {
            self.named_materials.insert(name, reference);
        } else {
            self.state.material = reference;
        }
        Ok(())
    }

    fn emission(
        &mut self,
        st: &Statement,
        params: &ParamSet,
        name: &str,
    ) -> Result<Rgb, PbrtError> {
        let scale = params.float("scale", 1.0)?;
        if params.params.iter().any(|p| p.name == "power") {
            return Err(err(
                st.pos,
                format!(
                    "{}: \"power\" is not supported; give \"{name}\" and \"scale\" instead",
                    st.directive
                ),
            ));
        }
        let value = params.spectrum(name)?.unwrap_or(SpectrumValue::Rgb(Rgb::ONE));
        let c = match spectrum::emission(&value) {
            Approximated::Exact(c) => c,
            Approximated::StandIn(c, why) => {
                self.note(st.pos, &format!("emission {why}"), format!("{}: {why}", st.directive));
                c
            }
        };
        let c = c * scale;
        if !(c.is_finite() && c.min_element() >= 0.0) {
            return Err(err(
                st.pos,
                format!("{}: the emission {c} must be finite and not negative", st.directive),
            ));
        }
        Ok(c)
    }

    fn light_params(&self, st: &Statement) -> ParamSet {
        let mut params = st.params.clone();
        params.params.splice(0..0, self.state.light_defaults.clone());
        params
    }

    fn light(&mut self, st: &Statement) -> Result<(), PbrtError> {
        let kind = string(&st.args, 0).to_owned();
        let params = self.light_params(st);
        let ctm = self.state.ctm;
        match kind.as_str() {
            "point" => {
                let intensity = self.emission(st, &params, "I")?;
                let from = params
                    .vec3s("from", &["point3", "point"])?
                    .and_then(|v| v.first().copied())
                    .unwrap_or(Vec3::ZERO);
                self.lights
                    .push(LightData::Point { position: ctm.transform_point3(from), intensity });
            }
            "distant" => {
                let irradiance = self.emission(st, &params, "L")?;
                let from = params
                    .vec3s("from", &["point3", "point"])?
                    .and_then(|v| v.first().copied())
                    .unwrap_or(Vec3::ZERO);
                let to = params
                    .vec3s("to", &["point3", "point"])?
                    .and_then(|v| v.first().copied())
                    .unwrap_or(Vec3::Z);
                let direction = ctm.transform_vector3(to - from).normalize_or_zero();
                if direction == Vec3::ZERO || !direction.is_finite() {
                    return Err(err(
                        st.pos,
                        "LightSource \"distant\": \"from\" and \"to\" coincide",
                    ));
                }
                self.lights.push(LightData::Directional { direction, irradiance });
            }
            "infinite" => {
                let scale = params.float("scale", 1.0)?;
                if let Some(file) = params.string("filename")? {
                    match self.image_average(&file, st.pos) {
                        Some(c) => {
                            let _ = params.spectrum("L");
                            self.note(st.pos, "envmap", format!(
                                "LightSource \"infinite\": environment map \"{file}\" replaced by a constant of its average radiance {c} (ovcm has no image lights)"
                            ));
                            self.lights.push(LightData::Environment { radiance: c * scale });
                        }
                        None => self.note(st.pos, "envmap unread", format!(
                            "LightSource \"infinite\": environment map \"{file}\" could not be read; the light is left out"
                        )),
                    }
                    for p in &params.params {
                        let _ = params.spectrum(&p.name);
                        let _ = params.floats(&p.name, &[p.ty.as_str()]);
                    }
                } else {
                    let radiance = self.emission(st, &params, "L")?;
                    self.lights.push(LightData::Environment { radiance });
                }
            }
            "spot" | "goniometric" | "projection" => {
                for p in &params.params {
                    let _ = params.spectrum(&p.name);
                    let _ = params.floats(&p.name, &[p.ty.as_str()]);
                    let _ = params.string(&p.name);
                }
                self.note(st.pos, &format!("light {kind}"), format!(
                    "LightSource \"{kind}\" is not supported (ovcm has point, distant, constant infinite and area lights); the light is left out"
                ));
            }
            other => {
                return Err(err(st.pos, format!("LightSource: unknown light type \"{other}\"")))
            }
        }
        for p in &st.params.params {
            if !params.unused().iter().any(|(pos, _)| *pos == p.pos) {
                let _ = st.params.spectrum(&p.name);
                let _ = st.params.floats(&p.name, &[p.ty.as_str()]);
                let _ = st.params.string(&p.name);
            }
        }
        Ok(())
    }

    fn area_light(&mut self, st: &Statement) -> Result<(), PbrtError> {
        let kind = string(&st.args, 0).to_owned();
        if kind != "diffuse" {
            return Err(err(
                st.pos,
                format!("AreaLightSource \"{kind}\": only \"diffuse\" area lights exist"),
            ));
        }
        let params = self.light_params(st);
        let radiance = self.emission(st, &params, "L")?;
        let two_sided = params.bool("twosided", false)?;
        if params.string("filename")?.is_some() {
            self.note(
                st.pos,
                "area image",
                "AreaLightSource: an emission image is not read; \"L\" is used",
            );
        }
        for p in &st.params.params {
            if !params.unused().iter().any(|(pos, _)| *pos == p.pos) {
                let _ = st.params.spectrum(&p.name);
                let _ = st.params.float(&p.name, 0.0);
                let _ = st.params.bool(&p.name, false);
                let _ = st.params.string(&p.name);
            }
        }
        self.state.area = Some(AreaLight { radiance, two_sided });
        Ok(())
    }

    fn material_id(&mut self) -> Option<MaterialId> {
        match self.state.material {
            MatRef::Id(id) => Some(id),
            MatRef::Interface => None,
            MatRef::Default => Some(*self.default_material.get_or_insert_with(|| {
                self.materials.push(Material::Diffuse { albedo: Rgb::splat(0.5) });
                self.material_names.push("pbrt default (diffuse 0.5)".into());
                self.materials.len() as u32 - 1
            })),
        }
    }

    fn shape(&mut self, st: &Statement) -> Result<(), PbrtError> {
        let kind = string(&st.args, 0).to_owned();
        let mut params = st.params.clone();
        params.params.splice(0..0, self.state.shape_defaults.clone());
        let at = |m: String| err(st.pos, format!("Shape \"{kind}\": {m}"));
        let name = format!("{kind} at line {}", st.pos.line);
        let mesh = match kind.as_str() {
            "trianglemesh" | "bilinearmesh" | "loopsubdiv" => {
                let p = params
                    .vec3s("P", &["point3", "point"])?
                    .ok_or_else(|| at("\"point3 P\" is missing".into()))?;
                let indices = params.ints("indices")?;
                let n = params.vec3s("N", &["normal", "normal3"])?;
                let _ = params.floats("uv", &["point2", "float"]);
                let _ = params.floats("st", &["point2", "float"]);
                let _ = params.ints("faceIndices");
                match kind.as_str() {
                    "trianglemesh" => Some(shapes::triangle_mesh(p, indices, n).map_err(at)?),
                    "bilinearmesh" => Some(shapes::bilinear_mesh(p, indices, n).map_err(at)?),
                    _ => {
                        let levels = params.int("levels", 3)?;
                        let control = shapes::triangle_mesh(p, indices, None).map_err(at)?;
                        Some(
                            super::loop_subdiv::subdivide(&control, levels.clamp(0, 8) as u32)
                                .map_err(at)?,
                        )
                    }
                }
            }
            "plymesh" => {
                let file = params
                    .string("filename")?
                    .ok_or_else(|| at("\"string filename\" is missing".into()))?;
                if params.params.iter().any(|p| p.name == "displacement") {
                    let _ = params.string("displacement");
                    let _ = params.float("edgelength", 1.0);
                    self.note(st.pos, "displacement", "Shape \"plymesh\": displacement is ignored");
                }
                let bytes = (self.read)(&file, st.pos)?;
                let bytes = super::images::gunzip_if(&file, bytes)
                    .map_err(|e| at(format!("\"{file}\": {e}")))?;
                let ply = ply::parse(&bytes).map_err(|e| at(format!("\"{file}\": {e}")))?;
                Some(ObjectMesh {
                    positions: ply.positions,
                    normals: ply.normals,
                    triangles: ply.triangles,
                })
            }
            "sphere" => {
                let radius = params.float("radius", 1.0)?;
                let zmin = params.float("zmin", -radius)?;
                let zmax = params.float("zmax", radius)?;
                let phimax = params.float("phimax", 360.0)?;
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(at(format!("radius must be positive, got {radius}")));
                }
                if zmin > -radius || zmax < radius || phimax < 360.0 {
                    self.note(
                        st.pos,
                        "partial sphere",
                        "Shape \"sphere\": a partial sphere (zmin, zmax, phimax) is rendered whole",
                    );
                }
                self.add_sphere(st, radius, name.clone())?;
                None
            }
            "disk" => {
                let radius = params.float("radius", 1.0)?;
                let inner = params.float("innerradius", 0.0)?;
                let height = params.float("height", 0.0)?;
                if params.float("phimax", 360.0)? < 360.0 {
                    self.note(
                        st.pos,
                        "partial disk",
                        "Shape \"disk\": a partial disk (phimax) is rendered whole",
                    );
                }
                if !(radius > 0.0 && inner >= 0.0 && inner < radius) {
                    return Err(at(format!(
                        "needs 0 ≤ innerradius < radius, got {inner} and {radius}"
                    )));
                }
                self.note(
                    st.pos,
                    "disk",
                    format!(
                        "Shape \"disk\": tessellated into {} triangles",
                        shapes::DISK_SEGMENTS * if inner > 0.0 { 2 } else { 1 }
                    ),
                );
                Some(shapes::disk(radius, inner, height))
            }
            "cylinder" | "cone" | "paraboloid" | "hyperboloid" | "curve" => {
                for p in &params.params {
                    let _ = params.spectrum(&p.name);
                    let _ = params.floats(&p.name, &[p.ty.as_str()]);
                    let _ = params.string(&p.name);
                }
                self.note(
                    st.pos,
                    &format!("shape {kind}"),
                    format!("Shape \"{kind}\" is not supported; left out"),
                );
                None
            }
            other => {
                let known = [
                    "trianglemesh",
                    "plymesh",
                    "bilinearmesh",
                    "loopsubdiv",
                    "sphere",
                    "disk",
                    "cylinder",
                    "curve",
                ];
                let mut message = format!("unknown shape \"{other}\"");
                if let Some(s) = super::statements::suggestion(other, &known) {
                    message.push_str(&format!(" (did you mean \"{s}\"?)"));
                }
                return Err(err(st.pos, message));
            }
        };
        if params.params.iter().any(|p| p.name == "alpha") {
            let _ = params.spectrum("alpha");
            self.note(
                st.pos,
                "alpha",
                "Shape: \"alpha\" cut-outs are ignored (the surface is opaque)",
            );
        }
        for p in &st.params.params {
            if !params.unused().iter().any(|(pos, _)| *pos == p.pos) {
                let _ = st.params.spectrum(&p.name);
                let _ = st.params.floats(&p.name, &[p.ty.as_str()]);
                let _ = st.params.ints(&p.name);
                let _ = st.params.string(&p.name);
            }
        }
        if let Some(mesh) = mesh {
            self.add_mesh(st, mesh, name)?;
        }
        Ok(())
    }

    /// The emission of a shape made now (zero where it may not emit), and whether its back
    /// emits too: `"twosided"` area lights on triangle shapes (`mesh`); ovcm's sphere
    /// lights emit from their outside only.
    fn shape_emission(&mut self, st: &Statement, mesh: bool) -> (Rgb, bool) {
        let Some(area) = self.state.area else { return (Rgb::ZERO, false) };
        if self.object.is_some() {
            self.note(st.pos, "instanced light", "an area light inside ObjectBegin: pbrt-v4 does not instance area lights; the shape does not emit");
            return (Rgb::ZERO, false);
        }
        if area.two_sided && !mesh {
            self.note(
                st.pos,
                "twosided sphere",
                "AreaLightSource \"twosided\" on a sphere: ovcm's sphere lights emit from their outside only",
            );
        }
        (area.radiance, area.two_sided && mesh && area.radiance.max_element() > 0.0)
    }

    fn add_mesh(
        &mut self,
        st: &Statement,
        mesh: ObjectMesh,
        name: String,
    ) -> Result<(), PbrtError> {
        let Some(material) = self.material_id() else {
            self.note(st.pos, "interface", "a shape with the \"interface\" material (or an index-matched dielectric) is left out: ovcm has no media to bound");
            return Ok(());
        };
        let (emission, two_sided) = self.shape_emission(st, true);
        let ctm = self.state.ctm;
        let mut positions = mesh.positions;
        for p in &mut positions {
            *p = ctm.transform_point3(*p);
            if !p.is_finite() || p.abs().max_element() > MAX_COORDINATE {
                return Err(err(st.pos, format!("a vertex lands at {p} after the transforms (beyond ±{MAX_COORDINATE:e} or not finite)")));
            }
        }
        let nm = normal_matrix(&ctm);
        let normals = mesh
            .normals
            .map(|n| n.into_iter().map(|v| (nm * v).normalize_or_zero()).collect::<Vec<_>>());
        let mut triangles = mesh.triangles;
        // See the module notes: flip where pbrt's front differs from the winding normal.
        let swap_all = self.state.reverse ^ (Mat3::from_mat4(ctm).determinant() < 0.0);
        for t in &mut triangles {
            let flip = match &normals {
                Some(n) => {
                    let [a, b, c] = t.map(|i| positions[i as usize]);
                    let winding = (b - a).cross(c - a);
                    let shading = n[t[0] as usize] + n[t[1] as usize] + n[t[2] as usize];
                    let facing = winding.dot(shading);
                    // pbrt: the shading normal decides; ReverseOrientation still flips it.
                    (facing < 0.0) ^ self.state.reverse
                }
                None => swap_all,
            };
            if flip {
                t.swap(1, 2);
            }
        }
        // Reversed orientation with normals: pbrt flips the shading normals as well.
        let normals = if self.state.reverse {
            normals.map(|n| n.into_iter().map(|v| -v).collect())
        } else {
            normals
        };
        let mesh = Mesh { name, positions, normals, triangles, material, emission };
        match &mut self.object {
            Some((_, shapes)) => shapes.meshes.push(mesh),
            None => {
                self.world.meshes.push(mesh);
                if two_sided {
                    self.lights.push(LightData::MeshBack { mesh: self.world.meshes.len() - 1 });
                }
            }
        }
        Ok(())
    }

    fn add_sphere(&mut self, st: &Statement, radius: f32, name: String) -> Result<(), PbrtError> {
        let Some(material) = self.material_id() else {
            self.note(st.pos, "interface", "a shape with the \"interface\" material (or an index-matched dielectric) is left out: ovcm has no media to bound");
            return Ok(());
        };
        let (emission, _) = self.shape_emission(st, false);
        let ctm = self.state.ctm;
        let center = ctm.transform_point3(Vec3::ZERO);
        let l = Mat3::from_mat4(ctm);
        let scales = Vec3::new(l.x_axis.length(), l.y_axis.length(), l.z_axis.length());
        let uniform = (scales.max_element() - scales.min_element()) <= 1e-4 * scales.max_element()
            && (l.x_axis.dot(l.y_axis).abs()
                + l.y_axis.dot(l.z_axis).abs()
                + l.z_axis.dot(l.x_axis).abs())
                <= 1e-4 * scales.max_element() * scales.max_element();
        let scale = if uniform {
            scales.x
        } else {
            self.note(st.pos, "ellipsoid", "Shape \"sphere\" under a non-uniform scale or shear: a sphere of the mean scale is used");
            l.determinant().abs().cbrt()
        };
        let radius = radius * scale;
        if !(center.is_finite() && radius.is_finite() && radius > 0.0)
            || center.abs().max_element() > MAX_COORDINATE
        {
            return Err(err(
                st.pos,
                format!("Shape \"sphere\": centre {center} radius {radius} after the transforms"),
            ));
        }
        if emission.max_element() > 0.0 && (self.state.reverse ^ (l.determinant() < 0.0)) {
            self.note(
                st.pos,
                "inward sphere",
                "an emitting sphere with reversed orientation: ovcm's spheres emit outwards",
            );
        }
        let sphere = Sphere { name, center, radius, material, emission };
        match &mut self.object {
            Some((_, shapes)) => shapes.spheres.push(sphere),
            None => self.world.spheres.push(sphere),
        }
        Ok(())
    }

    /// The scene at the end of the statements; `end` is where the main file ended.
    pub fn finish(mut self, end: Pos) -> Result<Built, PbrtError> {
        if let Some((_, scope, pos)) = self.stack.last() {
            let what = match scope {
                Scope::Attribute => "AttributeBegin",
                Scope::Transform => "TransformBegin",
                Scope::Object => "ObjectBegin",
            };
            let (line, open) = (pos.line, self.stack.len());
            self.note(*pos, "unclosed", format!("{open} block(s) left open at the end of the file (the innermost a {what} on line {line})"));
        }
        if let Some((name, shapes)) = self.object.take() {
            self.objects.insert(name, shapes);
        }
        if !self.in_world {
            return Err(err(end, "the file has no WorldBegin"));
        }
        Ok(Built {
            world: self.world,
            objects: self.objects,
            instances: self.instances,
            materials: self.materials,
            material_names: self.material_names,
            lights: self.lights,
            camera: self.camera,
            defaults: self.defaults,
        })
    }
}

/// The ovcm camera for the built scene; also returns the mirroring to apply.
pub fn resolve_camera(
    built: &Built,
    report: &mut Report,
    camera_pos: Pos,
) -> Result<(CameraData, Option<Mat4>), PbrtError> {
    let (w, h) = built.defaults.resolution;
    // No Camera statement: pbrt's default, at the origin looking along +z, fov 90°.
    let c = built.camera.clone().unwrap_or(PbrtCamera {
        world_from_camera: Mat4::IDENTITY,
        fov_degrees: 90.0,
        screen_window: None,
    });
    let converted = camera::convert(&c, w, h)
        .ok_or_else(|| err(camera_pos, "Camera: the transform leaves no view direction"))?;
    for n in converted.notes {
        report.note(camera_pos, "camera", format!("Camera: {n}"));
    }
    Ok((converted.camera, converted.mirror))
}

/// Applies the mirroring `m` (a reflection) to world-space meshes: positions, normals, and
/// windings swapped so each front stays the front.
pub fn mirror_meshes(meshes: &mut [Mesh], m: &Mat4) {
    let nm = normal_matrix(m);
    for mesh in meshes {
        for p in &mut mesh.positions {
            *p = m.transform_point3(*p);
        }
        if let Some(n) = &mut mesh.normals {
            for v in n.iter_mut() {
                *v = (nm * *v).normalize_or_zero();
            }
        }
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
}

/// Applies the mirroring to everything else in world space.
pub fn mirror_rest(spheres: &mut [Sphere], lights: &mut [LightData], m: &Mat4) {
    for s in spheres {
        s.center = m.transform_point3(s.center);
    }
    for l in lights {
        match l {
            LightData::Point { position, .. } => *position = m.transform_point3(*position),
            LightData::Directional { direction, .. } => {
                *direction = m.transform_vector3(*direction)
            }
            LightData::Environment { .. } | LightData::MeshBack { .. } => {}
        }
    }
}

/// Assembles the scene data from the world shapes (the caller adds the instances).
pub fn scene_data(
    name: String,
    description: String,
    camera: CameraData,
    built: &mut Built,
    max_depth: u32,
) -> SceneData {
    let (w, h) = (camera.width, camera.height);
    let long = w.max(h) as f32;
    let test = |s: u32| ((s as f32 * 64.0 / long).round() as u32).max(1);
    SceneData {
        name,
        description,
        camera,
        test_resolution: (test(w), test(h)),
        materials: std::mem::take(&mut built.materials),
        material_names: std::mem::take(&mut built.material_names),
        meshes: std::mem::take(&mut built.world.meshes),
        spheres: std::mem::take(&mut built.world.spheres),
        lights: std::mem::take(&mut built.lights),
        max_depth,
        instancing: Default::default(),
    }
}
