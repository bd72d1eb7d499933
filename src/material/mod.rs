//! Materials and their BSDFs.
//!
//! Conventions (shared by every integrator):
//! * Directions are world-space unit vectors pointing *away* from the surface: `wo` is where
//!   the path came from (towards the camera on view paths, towards the light on light paths),
//!   `wi` is where it goes next.
//! * `f` is the BSDF value without any cosine. The walk multiplies by `|wi · n_s|` (shading
//!   normal) and divides by `pdf_w_fwd`. In [`TransportMode::Importance`] `f` already carries
//!   Veach's shading-normal correction `|wo·n_s||wi·n_g| / (|wo·n_g||wi·n_s|)`, and refraction
//!   carries the `1/η²` radiance scaling only in [`TransportMode::Radiance`].
//! * Densities are solid-angle densities (`pdf_w`). `fwd` is the density of sampling `wi`
//!   given `wo`; `rev` the density of sampling `wo` given `wi` (what the reverse walk would use),
//!   both including the lobe-selection probability.
//! * For delta lobes the delta is implied: `f` is the discrete weight divided by `|wi · n_s|`
//!   (so `f·|wi·n_s|/pdf_w_fwd` is the throughput), both pdfs are the lobe-selection
//!   probabilities, and `eval`/`pdf` of a delta-only BSDF return zero.
//! * Reflection lobes are two-sided (evaluated with the shading frame mirrored so `wo` is above
//!   it), zero unless `wo` and `wi` are on the same side of the shading normal *and* of the
//!   geometric normal (no light leaks); a smooth dielectric's refraction needs opposite sides
//!   of the geometric normal. Samples violating this are rejected (`None`), so the densities
//!   are exact but may integrate to less than one.

mod dielectric;
mod ggx;
mod glossy;
mod lambert;
mod mirror;
mod phong;
#[cfg(test)]
mod tests;

use crate::frame::Frame;
use crate::spectrum::Rgb;
use glam::{Vec2, Vec3};

/// What is being transported along the path: radiance (view paths) or importance (light paths).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransportMode {
    Radiance,
    Importance,
}

/// The parameters of a surface's scattering; see each variant for its model.
#[derive(Debug, Clone, PartialEq)]
pub enum Material {
    /// Lambertian reflection with the given albedo.
    Diffuse { albedo: Rgb },
    /// Lambert plus a normalised modified Phong lobe ((n+2)/2π cosⁿ α around the mirror
    /// direction), one lobe chosen per sample in proportion to the lobes' albedos.
    /// `diffuse + specular` ≤ 1 per channel (the loader rescales otherwise).
    Glossy { diffuse: Rgb, specular: Rgb, exponent: f32 },
    /// GGX (Trowbridge–Reitz) microfacet conductor: Schlick Fresnel from the normal-incidence
    /// reflectance, Smith height-correlated masking, visible-normal sampling. `roughness` is
    /// GGX's α (0.02 near-mirror … 1 very rough).
    RoughConductor { reflectance: Rgb, roughness: f32 },
    /// A perfect mirror.
    Mirror { reflectance: Rgb },
    /// A smooth dielectric interface with relative index of refraction `ior` (inside/outside);
    /// Fresnel-weighted choice of reflection and refraction, both tinted by `tint`.
    Dielectric { ior: f32, tint: Rgb },
}

/// A sampled direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsdfSample {
    pub wi: Vec3,
    /// BSDF value (no cosine), see the module notes.
    pub f: Rgb,
    pub pdf_w_fwd: f32,
    pub pdf_w_rev: f32,
    /// Sampled from a delta lobe (mirror, smooth glass): no connection or merge can reach it.
    pub delta: bool,
    /// The radiance scaling `(n_wo/n_wi)²` that `f` carries (a refraction in
    /// [`TransportMode::Radiance`]; 1 otherwise). It is no loss of energy: the crossing back
    /// out undoes it, so Russian roulette must not read it as one (divide it out of the
    /// sample's weight first). Otherwise a view path entering glass of index 1.6 survives
    /// with probability 1/1.6² = 0.39, and the survivors carry 2.56 times the throughput.
    pub radiance_scale: f32,
}

/// The BSDF value and both densities of a given pair of directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsdfEval {
    pub f: Rgb,
    pub pdf_w_fwd: f32,
    pub pdf_w_rev: f32,
}

impl BsdfEval {
    pub const ZERO: BsdfEval = BsdfEval { f: Rgb::ZERO, pdf_w_fwd: 0.0, pdf_w_rev: 0.0 };
}

/// A material at a surface point: the material with its local frames.
#[derive(Debug, Clone, Copy)]
pub struct Bsdf<'a> {
    pub material: &'a Material,
    /// Shading frame (interpolated normal).
    pub shading: Frame,
    /// Unit geometric normal, on the same side as the shading normal.
    pub geometric_normal: Vec3,
    /// The material's non-delta reflection model (`None`: delta-only), set up once here
    /// rather than in every `eval`/`pdf`/`sample`: a bidirectional vertex evaluates its BSDF
    /// once per connection and merge.
    reflection: Option<Reflection>,
}

impl<'a> Bsdf<'a> {
    pub fn new(material: &'a Material, shading_normal: Vec3, geometric_normal: Vec3) -> Bsdf<'a> {
        Bsdf {
            material,
            shading: Frame::from_normal(shading_normal),
            geometric_normal,
            reflection: Reflection::of(material),
        }
    }

    /// True when every lobe is a delta (mirror, smooth dielectric): skip NEE and connections.
    pub fn is_delta(&self) -> bool {
        self.reflection.is_none()
    }

    /// `f(wo, wi)` and both densities; zero for delta-only materials.
    pub fn eval(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> BsdfEval {
        self.eval_from(&self.outgoing(wo), wi, mode)
    }

    /// `(pdf_w_fwd, pdf_w_rev)` of [`Bsdf::eval`], without computing `f`. The densities do not
    /// depend on `mode`; the parameter keeps the call sites symmetric with `eval`.
    pub fn pdf(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> (f32, f32) {
        let _ = mode;
        let Some(lobe) = &self.reflection else { return (0.0, 0.0) };
        let wo = self.outgoing(wo);
        match self.reflection_wi(&wo, wi) {
            Some((wi_l, _)) => lobe.pdf(wo.up, wi_l),
            None => (0.0, 0.0),
        }
    }

    /// This BSDF seen from `wo`, what a path vertex hands its techniques: next-event
    /// estimation, every connection and merge, and the sampling of the next direction all
    /// start from the same `wo`, whose side and local direction are then found once.
    pub fn with_wo(self, wo: Vec3) -> LocalBsdf<'a> {
        LocalBsdf { wo: self.outgoing(wo), bsdf: self }
    }

    /// Samples `wi` given `wo`: `u_lobe` picks the lobe, `u` the direction within it.
    pub fn sample(
        &self,
        wo: Vec3,
        u_lobe: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        self.sample_from(&self.outgoing(wo), u_lobe, u, mode)
    }

    /// A rough reflectance (per channel, ≤ 1 for energy-conserving parameters) for Russian
    /// roulette and lobe selection by callers: the models' nominal albedos, not the exact
    /// directional albedo.
    pub fn albedo_hint(&self) -> Rgb {
        match *self.material {
            Material::Diffuse { albedo } => albedo,
            Material::Glossy { diffuse, specular, .. } => diffuse + specular,
            Material::RoughConductor { reflectance, .. } => reflectance,
            Material::Mirror { reflectance } => reflectance,
            Material::Dielectric { tint, .. } => tint,
        }
    }
}

/// A BSDF with its outgoing direction `wo` fixed ([`Bsdf::with_wo`]), `wo`'s side and local
/// direction found once: what `eval` costs beyond it is `wi`'s own transform and the lobe.
#[derive(Debug, Clone, Copy)]
pub struct LocalBsdf<'a> {
    bsdf: Bsdf<'a>,
    wo: Outgoing,
}

impl LocalBsdf<'_> {
    /// See [`Bsdf::is_delta`].
    pub fn is_delta(&self) -> bool {
        self.bsdf.is_delta()
    }

    /// `f(wo, wi)` and both densities; zero for delta-only materials.
    pub fn eval(&self, wi: Vec3, mode: TransportMode) -> BsdfEval {
        self.bsdf.eval_from(&self.wo, wi, mode)
    }

    /// Samples `wi`: `u_lobe` picks the lobe, `u` the direction within it.
    pub fn sample(&self, u_lobe: f32, u: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        self.bsdf.sample_from(&self.wo, u_lobe, u, mode)
    }
}

/// What a BSDF's evaluations from one `wo` share.
#[derive(Debug, Clone, Copy)]
struct Outgoing {
    /// `wo · n_g`.
    cos_go: f32,
    /// `wo` in the shading frame, mirrored above it (`flip`) if it is below: the reflection
    /// lobes are two-sided.
    up: Vec3,
    flip: bool,
}

impl Outgoing {
    /// `wo` in the shading frame, not mirrored.
    fn unmirrored(&self) -> Vec3 {
        if self.flip {
            flip_z(self.up)
        } else {
            self.up
        }
    }
}

impl Bsdf<'_> {
    fn outgoing(&self, wo: Vec3) -> Outgoing {
        let wo_l = self.shading.to_local(wo);
        let flip = wo_l.z < 0.0;
        Outgoing {
            cos_go: wo.dot(self.geometric_normal),
            up: if flip { flip_z(wo_l) } else { wo_l },
            flip,
        }
    }

    #[inline]
    fn eval_from(&self, wo: &Outgoing, wi: Vec3, mode: TransportMode) -> BsdfEval {
        let Some(lobe) = &self.reflection else { return BsdfEval::ZERO };
        let Some((wi_l, cos_gi)) = self.reflection_wi(wo, wi) else { return BsdfEval::ZERO };
        let e = lobe.eval(wo.up, wi_l);
        BsdfEval { f: e.f * adjoint_factor(wo.up.z, wo.cos_go, wi_l.z, cos_gi, mode), ..e }
    }

    fn sample_from(
        &self,
        wo: &Outgoing,
        u_lobe: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        let cos_go = wo.cos_go;
        if cos_go == 0.0 || !cos_go.is_finite() {
            return None;
        }
        let (wi_l, f, pdf_w_fwd, pdf_w_rev, delta, transmission, radiance_scale) =
            match &self.reflection {
                Some(lobe) => {
                    // Two-sided: sample with wo mirrored above the shading frame, mirror back.
                    let wo_up = wo.up;
                    if wo_up.z <= 0.0 {
                        return None;
                    }
                    let wi_up = lobe.sample_wi(wo_up, u_lobe, u)?;
                    // Evaluating the sampled direction (rather than a separate formula) keeps
                    // `sample` and `eval` consistent by construction.
                    let e = lobe.eval(wo_up, wi_up);
                    if e.pdf_w_fwd.is_nan() || e.pdf_w_fwd <= 0.0 {
                        return None;
                    }
                    let wi_l = if wo.flip { flip_z(wi_up) } else { wi_up };
                    (wi_l, e.f, e.pdf_w_fwd, e.pdf_w_rev, false, false, 1.0)
                }
                None => {
                    let wo_l = wo.unmirrored();
                    let s = match *self.material {
                        Material::Mirror { reflectance } => mirror::sample(reflectance, wo_l),
                        Material::Dielectric { ior, tint } => {
                            dielectric::sample(ior, tint, wo_l, cos_go > 0.0, u_lobe, mode)
                        }
                        _ => None,
                    }?;
                    (s.wi, s.f, s.pdf_w_fwd, s.pdf_w_rev, true, s.transmission, s.radiance_scale)
                }
            };
        let wi = self.shading.to_world(wi_l);
        // Light leaks: a shading-frame direction on the wrong side of the actual surface.
        let cos_gi = wi.dot(self.geometric_normal);
        let same_side = (cos_gi > 0.0) == (cos_go > 0.0);
        if cos_gi == 0.0 || same_side == transmission {
            return None;
        }
        let f = f * adjoint_factor(wo.up.z, cos_go, wi.dot(self.shading.n), cos_gi, mode);
        Some(BsdfSample { wi, f, pdf_w_fwd, pdf_w_rev, delta, radiance_scale })
    }

    /// `wi` in the local frame (mirrored with `wo`) and `wi · n_g`; `None` unless `wo` and
    /// `wi` are strictly on the same side of the geometric normal and of the shading normal.
    #[inline]
    fn reflection_wi(&self, wo: &Outgoing, wi: Vec3) -> Option<(Vec3, f32)> {
        let (cos_go, cos_gi) = (wo.cos_go, wi.dot(self.geometric_normal));
        if cos_go == 0.0 || cos_gi == 0.0 || (cos_go > 0.0) != (cos_gi > 0.0) {
            return None;
        }
        let wi_l = self.shading.to_local(wi);
        let wi_l = if wo.flip { flip_z(wi_l) } else { wi_l };
        (wo.up.z > 0.0 && wi_l.z > 0.0).then_some((wi_l, cos_gi))
    }
}

/// Veach's shading-normal correction for adjoint transport (Veach 1997 §5.3), from the
/// cosines of `wo` and `wi` with the shading (`s`) and geometric (`g`) normals (their signs
/// do not matter: a frame mirrored for a two-sided lobe gives the same factor): with shading
/// normals the BSDF actually applied to radiance is `f_s(wo, wi) |wi·n_s| / |wi·n_g|`, and
/// importance must use its adjoint, `f_s(wi, wo) |wo·n_s| / |wo·n_g|`. Divided by the
/// `|wi·n_s|` the walk multiplies by, and with `f_s` reciprocal, that is `f_s` times
/// `|wo·n_s||wi·n_g| / (|wo·n_g||wi·n_s|)`; 1 in radiance mode.
#[inline]
fn adjoint_factor(cos_so: f32, cos_go: f32, cos_si: f32, cos_gi: f32, mode: TransportMode) -> f32 {
    match mode {
        TransportMode::Radiance => 1.0,
        TransportMode::Importance => {
            let den = cos_go.abs() * cos_si.abs();
            if den > 0.0 {
                cos_so.abs() * cos_gi.abs() / den
            } else {
                0.0
            }
        }
    }
}

fn flip_z(w: Vec3) -> Vec3 {
    Vec3::new(w.x, w.y, -w.z)
}

/// A sampled delta lobe in the local shading frame (`f` already divided by `|cos θi|`).
struct DeltaSample {
    wi: Vec3,
    f: Rgb,
    pdf_w_fwd: f32,
    pdf_w_rev: f32,
    /// Crosses the surface (must end up on the other side of the geometric normal).
    transmission: bool,
    /// See [`BsdfSample::radiance_scale`].
    radiance_scale: f32,
}

/// The non-delta reflection models, in the local shading frame with `wo.z > 0` (and, for
/// `eval`/`pdf`, `wi.z > 0`).
#[derive(Debug, Clone, Copy)]
enum Reflection {
    Lambert(lambert::Lambert),
    Glossy(glossy::Glossy),
    Ggx(ggx::GgxConductor),
}

impl Reflection {
    /// The non-delta reflection model, `None` for the delta-only materials.
    fn of(material: &Material) -> Option<Reflection> {
        Some(match *material {
            Material::Diffuse { albedo } => Reflection::Lambert(lambert::Lambert { albedo }),
            Material::Glossy { diffuse, specular, exponent } => {
                Reflection::Glossy(glossy::Glossy::new(diffuse, specular, exponent))
            }
            Material::RoughConductor { reflectance, roughness } => {
                Reflection::Ggx(ggx::GgxConductor::new(reflectance, roughness))
            }
            Material::Mirror { .. } | Material::Dielectric { .. } => return None,
        })
    }

    #[inline]
    fn eval(&self, wo: Vec3, wi: Vec3) -> BsdfEval {
        match self {
            Reflection::Lambert(l) => l.eval(wo, wi),
            Reflection::Glossy(g) => g.eval(wo, wi),
            Reflection::Ggx(g) => g.eval(wo, wi),
        }
    }

    #[inline]
    fn pdf(&self, wo: Vec3, wi: Vec3) -> (f32, f32) {
        match self {
            Reflection::Lambert(l) => l.pdf(wo, wi),
            Reflection::Glossy(g) => g.pdf(wo, wi),
            Reflection::Ggx(g) => g.pdf(wo, wi),
        }
    }

    /// A direction above the shading frame, or `None` if the lobe's sample fell below it.
    #[inline]
    fn sample_wi(&self, wo: Vec3, u_lobe: f32, u: Vec2) -> Option<Vec3> {
        let wi = match self {
            Reflection::Lambert(l) => Some(l.sample_wi(u)),
            Reflection::Glossy(g) => g.sample_wi(wo, u_lobe, u),
            Reflection::Ggx(g) => g.sample_wi(wo, u),
        }?;
        (wi.z > 0.0).then_some(wi)
    }
}
