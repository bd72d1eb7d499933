//! pbrt-v4 materials → ovcm's models. What has no exact counterpart gets the closest model
//! and a warning that names the approximation:
//!
//! | pbrt-v4 | ovcm |
//! |---|---|
//! | `diffuse` | diffuse (exact) |
//! | `conductor`, roughness 0 | mirror with the normal-incidence reflectance of η, k (or `reflectance`) |
//! | `conductor`, rough | GGX conductor, α = √roughness when `remaproughness` (pbrt's default), Schlick Fresnel from that reflectance |
//! | `dielectric`, smooth | smooth dielectric with `eta` |
//! | `dielectric`, rough; `thindielectric` | smooth dielectric (warning) |
//! | `coateddiffuse`, `coatedconductor` | glossy: Phong lobe of the coat's Fresnel reflectance at normal incidence, exponent 2/α² − 2, diffuse the rest (warning) |
//! | `diffusetransmission`, `measured`, `hair`, `subsurface` | diffuse stand-in (warning) |
//! | `mix` | its first material (warning) |
//! | `interface` | the shape is left out: an interface only bounds media, which ovcm does not have (warning) |

use super::params::{ParamSet, SpectrumValue};
use super::spectrum::{self, Approximated};
use crate::material::Material;
use crate::spectrum::Rgb;
use std::collections::HashMap;

/// What a `Material`/`MakeNamedMaterial` statement resolves to.
#[derive(Debug, Clone, PartialEq)]
pub enum Resolved {
    Material(Material),
    /// pbrt's `interface`: no surface at all.
    Interface,
    /// `mix`: the named material it stands in for.
    Named(String),
}

/// A mapped material and what was approximated on the way (each a warning).
#[derive(Debug, Clone, PartialEq)]
pub struct Mapped {
    pub resolved: Resolved,
    pub notes: Vec<String>,
}

/// Named textures: a constant's value (a stand-in's with a note).
pub type Textures = HashMap<String, (SpectrumValue, Option<String>)>;

struct Ctx<'a> {
    params: &'a ParamSet,
    textures: &'a Textures,
    notes: Vec<String>,
}

impl Ctx<'_> {
    fn colour(&mut self, name: &str, default: Rgb) -> Result<Rgb, super::params::ParamError> {
        let Some(value) = self.params.spectrum(name)? else { return Ok(default) };
        let value = match value {
            SpectrumValue::Texture(t) => match self.textures.get(&t) {
                Some((v, note)) => {
                    if let Some(n) = note {
                        self.notes.push(format!("\"{name}\" uses texture \"{t}\": {n}"));
                    }
                    v.clone()
                }
                None => {
                    self.notes
                        .push(format!("\"{name}\": texture \"{t}\" is not defined; grey 0.5 used"));
                    return Ok(Rgb::splat(0.5));
                }
            },
            v => v,
        };
        Ok(match spectrum::reflectance(&value) {
            Approximated::Exact(c) => c,
            Approximated::StandIn(c, why) => {
                self.notes.push(format!("\"{name}\": {why}"));
                c
            }
        })
    }

    fn float(&mut self, name: &str, default: f32) -> Result<f32, super::params::ParamError> {
        match self.params.spectrum(name)? {
            None => Ok(default),
            Some(SpectrumValue::Constant(x)) => Ok(x),
            Some(SpectrumValue::Texture(t)) => match self.textures.get(&t) {
                Some((SpectrumValue::Constant(x), None)) => Ok(*x),
                Some((SpectrumValue::Rgb(c), None)) => Ok(c.dot(Rgb::splat(1.0 / 3.0))),
                _ => {
                    self.notes.push(format!(
                        "\"{name}\": texture \"{t}\" is not a constant; {default} used"
                    ));
                    Ok(default)
                }
            },
            Some(_) => {
                self.notes.push(format!("\"{name}\" is not a number; {default} used"));
                Ok(default)
            }
        }
    }

    /// pbrt's roughness (`roughness`, or the mean of `uroughness`/`vroughness`) as GGX α;
    /// `prefix` names a layer's parameters (`coatedconductor`'s `"interface."`, `"conductor."`).
    fn alpha(&mut self, prefix: &str, default: f32) -> Result<f32, super::params::ParamError> {
        let (name, u_name, v_name) = (
            format!("{prefix}roughness"),
            format!("{prefix}uroughness"),
            format!("{prefix}vroughness"),
        );
        let r = self.float(&name, default)?;
        let has_uv = self.params.params.iter().any(|p| p.name == u_name || p.name == v_name);
        let r = if has_uv {
            let u = self.float(&u_name, r)?;
            let v = self.float(&v_name, r)?;
            if (u - v).abs() > 1e-6 {
                self.notes.push(format!(
                    "anisotropic roughness ({u}, {v}) as the isotropic mean {}",
                    0.5 * (u + v)
                ));
            }
            0.5 * (u + v)
        } else {
            r
        };
        // pbrt-v4's TrowbridgeReitzDistribution::RoughnessToAlpha: α = √roughness.
        let remap = self.params.bool("remaproughness", true)?;
        Ok(if remap { r.max(0.0).sqrt() } else { r.max(0.0) })
    }

    /// The index of refraction: `eta` (after `prefix`) as a float or a named glass.
    fn eta(&mut self, prefix: &str, default: f32) -> Result<f32, super::params::ParamError> {
        Ok(match self.params.spectrum(&format!("{prefix}eta"))? {
            None => default,
            Some(SpectrumValue::Constant(x)) => x,
            Some(SpectrumValue::Named(n)) => match spectrum::named_glass_ior(&n) {
                Some(x) => x,
                None => {
                    self.notes
                        .push(format!("\"eta\" spectrum \"{n}\" is not known; {default} used"));
                    default
                }
            },
            Some(SpectrumValue::Rgb(c)) => {
                self.notes.push(
                    "a coloured \"eta\" as its green value (ovcm's IOR is one number)".into(),
                );
                c.y
            }
            Some(_) => {
                self.notes.push(format!("\"eta\" (dispersive) as {default}"));
                default
            }
        })
    }

    /// A conductor's normal-incidence reflectance: `reflectance`, else η and k (named after
    /// `prefix`: `coatedconductor`'s are `conductor.eta` and `conductor.k`).
    fn conductor_f0(&mut self, prefix: &str) -> Result<Rgb, super::params::ParamError> {
        if self.params.params.iter().any(|p| p.name == "reflectance") {
            return Ok(self.colour("reflectance", Rgb::ONE)?.min(Rgb::ONE));
        }
        let eta = self.params.spectrum(&format!("{prefix}eta"))?;
        let k = self.params.spectrum(&format!("{prefix}k"))?;
        let as_rgb = |v: &Option<SpectrumValue>, default: f32| match v {
            None => Some(Rgb::splat(default)),
            Some(SpectrumValue::Rgb(c)) => Some(*c),
            Some(SpectrumValue::Constant(x)) => Some(Rgb::splat(*x)),
            _ => None,
        };
        match (&eta, &k) {
            // pbrt's default conductor is copper.
            (None, None) => Ok(spectrum::named_metal_f0("metal-Cu-eta").unwrap_or(Rgb::ONE)),
            (Some(SpectrumValue::Named(n)), _) | (_, Some(SpectrumValue::Named(n))) => {
                match spectrum::named_metal_f0(n) {
                    Some(c) => Ok(c),
                    None => {
                        self.notes.push(format!(
                            "metal spectrum \"{n}\" is not known; reflectance 0.9 used"
                        ));
                        Ok(Rgb::splat(0.9))
                    }
                }
            }
            _ => match (as_rgb(&eta, 0.2), as_rgb(&k, 3.9)) {
                (Some(e), Some(k)) => Ok(spectrum::conductor_f0(e, k)),
                _ => {
                    self.notes
                        .push("sampled η/k spectra are not read; reflectance 0.9 used".into());
                    Ok(Rgb::splat(0.9))
                }
            },
        }
    }
}

/// Largest Phong exponent a smooth coat becomes (a near-mirror lobe).
const MAX_PHONG_EXPONENT: f32 = 10_000.0;

/// Maps a material of pbrt type `ty` with `params`.
pub fn map(
    ty: &str,
    params: &ParamSet,
    textures: &Textures,
) -> Result<Mapped, super::params::ParamError> {
    let mut c = Ctx { params, textures, notes: Vec::new() };
    let resolved = match ty {
        "diffuse" => {
            let albedo = c.colour("reflectance", Rgb::splat(0.5))?;
            Resolved::Material(Material::Diffuse { albedo: clamp01(albedo, &mut c.notes) })
        }
        "conductor" => {
            let f0 = c.conductor_f0("")?;
            let alpha = c.alpha("", 0.0)?;
            if alpha <= 1e-3 {
                Resolved::Material(Material::Mirror { reflectance: f0 })
            } else {
                c.notes.push(
                    "a rough conductor as ovcm's GGX conductor (Schlick Fresnel from the \
                     normal-incidence reflectance, not pbrt's exact conductor Fresnel)"
                        .into(),
                );
                Resolved::Material(Material::RoughConductor {
                    reflectance: f0,
                    roughness: alpha.min(1.0),
                })
            }
        }
        "dielectric" | "thindielectric" => {
            let ior = c.eta("", 1.5)?;
            let alpha = if ty == "dielectric" { c.alpha("", 0.0)? } else { 0.0 };
            if ty == "thindielectric" {
                c.notes.push("thindielectric as a smooth (thick) dielectric".into());
            } else if alpha > 1e-3 {
                c.notes.push(format!(
                    "a rough dielectric (α = {alpha}) as a smooth one: ovcm has no rough glass"
                ));
            }
            if !(ior.is_finite() && ior > 0.0) {
                c.notes.push(format!("eta {ior} is not a positive number; 1.5 used"));
                Resolved::Material(Material::Dielectric { ior: 1.5, tint: Rgb::ONE })
            } else if (ior - 1.0).abs() < 1e-6 {
                // An index-matched interface: pbrt passes straight through it.
                Resolved::Interface
            } else {
                Resolved::Material(Material::Dielectric { ior, tint: Rgb::ONE })
            }
        }
        "coateddiffuse" | "coatedconductor" => {
            // pbrt-v4 names coatedconductor's layers: the coat's `interface.roughness` and
            // `interface.eta`, the base's `conductor.eta`, `conductor.k` (or `reflectance`)
            // and `conductor.roughness` (which the glossy model has no lobe for).
            let coat = if ty == "coateddiffuse" { "" } else { "interface." };
            let base = if ty == "coateddiffuse" {
                c.colour("reflectance", Rgb::splat(0.5))?
            } else {
                let base = c.conductor_f0("conductor.")?;
                let _ = c.alpha("conductor.", 0.0)?;
                base
            };
            let alpha = c.alpha(coat, 0.0)?.max(1e-2);
            let eta = c.eta(coat, 1.5)?;
            let f = ((eta - 1.0) / (eta + 1.0)).powi(2);
            let exponent = (2.0 / (alpha * alpha) - 2.0).clamp(1.0, MAX_PHONG_EXPONENT);
            c.notes.push(format!(
                "{ty} as ovcm's glossy model: a Phong lobe of the coat's normal-incidence \
                 Fresnel reflectance {f:.3} (exponent 2/α² − 2 = {exponent:.0}) over the base \
                 scaled by 1 − {f:.3}; no layered interreflection"
            ));
            let diffuse = clamp01(base, &mut c.notes) * (1.0 - f);
            Resolved::Material(Material::Glossy { diffuse, specular: Rgb::splat(f), exponent })
        }
        "mix" => {
            let names = params.params.iter().find(|p| p.name == "materials");
            let first = names.and_then(|p| match p.values.first() {
                Some(super::params::Value::Str(s)) => Some(s.clone()),
                _ => None,
            });
            let _ = c.float("amount", 0.5);
            match first {
                Some(name) => {
                    c.notes.push(format!("mix as its first material \"{name}\""));
                    Resolved::Named(name)
                }
                None => {
                    c.notes.push("mix without \"string materials\": diffuse 0.5 used".into());
                    Resolved::Material(Material::Diffuse { albedo: Rgb::splat(0.5) })
                }
            }
        }
        "interface" => Resolved::Interface,
        "diffusetransmission" | "measured" | "hair" | "subsurface" | "" | "none" => {
            let albedo = c.colour("reflectance", Rgb::splat(0.5))?;
            c.notes.push(format!("{ty} has no ovcm model: diffuse {albedo} stands in"));
            for p in &params.params {
                let _ = params.spectrum(&p.name);
            }
            Resolved::Material(Material::Diffuse { albedo: clamp01(albedo, &mut c.notes) })
        }
        other => {
            c.notes.push(format!("unknown material type \"{other}\": diffuse 0.5 stands in"));
            for p in &params.params {
                let _ = params.spectrum(&p.name);
            }
            Resolved::Material(Material::Diffuse { albedo: Rgb::splat(0.5) })
        }
    };
    // pbrt's `displacement` and `normalmap` change shading only; say so once.
    for name in ["displacement", "normalmap"] {
        if params.params.iter().any(|p| p.name == name) {
            let _ = params.string(name);
            let _ = params.spectrum(name);
            c.notes.push(format!("\"{name}\" is ignored"));
        }
    }
    Ok(Mapped { resolved, notes: c.notes })
}

fn clamp01(c: Rgb, notes: &mut Vec<String>) -> Rgb {
    if c.max_element() > 1.0 || c.min_element() < 0.0 {
        notes.push(format!("reflectance {c} clamped to [0, 1]"));
    }
    c.clamp(Rgb::ZERO, Rgb::ONE)
}

#[cfg(test)]
mod tests {
    use super::super::lexer::Pos;
    use super::super::params::{Param, Value};
    use super::*;

    fn set(params: &[(&str, &str, Vec<Value>)]) -> ParamSet {
        let pos = Pos { file: 0, line: 1, column: 1 };
        ParamSet {
            params: params.iter().map(|(t, n, v)| Param::new(t, n, v.clone(), pos)).collect(),
        }
    }

    fn nums(v: &[f64]) -> Vec<Value> {
        v.iter().map(|x| Value::Num(*x)).collect()
    }

    fn material(m: &Mapped) -> &Material {
        match &m.resolved {
            Resolved::Material(m) => m,
            other => panic!("not a material: {other:?}"),
        }
    }

    #[test]
    fn diffuse_and_smooth_materials_map_exactly() {
        let t = Textures::new();
        let m =
            map("diffuse", &set(&[("rgb", "reflectance", nums(&[0.2, 0.3, 0.4]))]), &t).unwrap();
        assert_eq!(material(&m), &Material::Diffuse { albedo: Rgb::new(0.2, 0.3, 0.4) });
        assert!(m.notes.is_empty());
        let m = map("dielectric", &set(&[("float", "eta", nums(&[1.33]))]), &t).unwrap();
        assert_eq!(material(&m), &Material::Dielectric { ior: 1.33, tint: Rgb::ONE });
        let m = map(
            "conductor",
            &set(&[("spectrum", "eta", vec![Value::Str("metal-Au-eta".into())])]),
            &t,
        )
        .unwrap();
        assert!(matches!(material(&m), Material::Mirror { reflectance } if reflectance.x == 1.0));
        let m =
            map("conductor", &set(&[("rgb", "reflectance", nums(&[0.9, 0.8, 0.7]))]), &t).unwrap();
        assert_eq!(material(&m), &Material::Mirror { reflectance: Rgb::new(0.9, 0.8, 0.7) });
        assert_eq!(map("interface", &set(&[]), &t).unwrap().resolved, Resolved::Interface);
    }

    #[test]
    fn rough_and_layered_materials_are_approximated_with_notes() {
        let t = Textures::new();
        let m = map("conductor", &set(&[("float", "roughness", nums(&[0.04]))]), &t).unwrap();
        match material(&m) {
            Material::RoughConductor { roughness, .. } => assert!((roughness - 0.2).abs() < 1e-6),
            other => panic!("{other:?}"),
        }
        assert!(m.notes[0].contains("GGX"));
        let m = map("coateddiffuse", &set(&[("float", "roughness", nums(&[0.01]))]), &t).unwrap();
        match material(&m) {
            Material::Glossy { diffuse, specular, exponent } => {
                assert!((specular.x - 0.04).abs() < 1e-6);
                assert!((diffuse.x - 0.5 * 0.96).abs() < 1e-6);
                assert!((exponent - 198.0).abs() < 1e-3, "{exponent}");
            }
            other => panic!("{other:?}"),
        }
        assert!(m.notes[0].contains("glossy"));
        // coatedconductor reads its layers' names: the coat's roughness 0.04 (α = 0.2,
        // exponent 48) and η 2 (F0 = 1/9), the base's named gold.
        let params = set(&[
            ("float", "interface.roughness", nums(&[0.04])),
            ("float", "interface.eta", nums(&[2.0])),
            ("float", "conductor.roughness", nums(&[0.1])),
        ]);
        let m = map("coatedconductor", &params, &t).unwrap();
        match material(&m) {
            Material::Glossy { specular, exponent, .. } => {
                assert!((specular.x - 1.0 / 9.0).abs() < 1e-6, "{specular}");
                assert!((exponent - 48.0).abs() < 1e-2, "{exponent}");
            }
            other => panic!("{other:?}"),
        }
        assert!(params.unused().is_empty(), "{:?}", params.unused());
        let m = map("dielectric", &set(&[("float", "roughness", nums(&[0.3]))]), &t).unwrap();
        assert!(m.notes[0].contains("smooth"));
        let m = map("hair", &set(&[]), &t).unwrap();
        assert!(m.notes[0].contains("no ovcm model"));
        let m = map(
            "mix",
            &set(&[("string", "materials", vec![Value::Str("a".into()), Value::Str("b".into())])]),
            &t,
        )
        .unwrap();
        assert_eq!(m.resolved, Resolved::Named("a".into()));
    }

    #[test]
    fn textures_resolve_to_their_constant() {
        let mut t = Textures::new();
        t.insert("c".into(), (SpectrumValue::Rgb(Rgb::new(0.1, 0.2, 0.3)), None));
        t.insert(
            "img".into(),
            (SpectrumValue::Rgb(Rgb::splat(0.4)), Some("an image's average".into())),
        );
        let m =
            map("diffuse", &set(&[("texture", "reflectance", vec![Value::Str("c".into())])]), &t)
                .unwrap();
        assert_eq!(material(&m), &Material::Diffuse { albedo: Rgb::new(0.1, 0.2, 0.3) });
        let m =
            map("diffuse", &set(&[("texture", "reflectance", vec![Value::Str("img".into())])]), &t)
                .unwrap();
        assert!(m.notes[0].contains("average"));
        let m = map(
            "diffuse",
            &set(&[("texture", "reflectance", vec![Value::Str("nope".into())])]),
            &t,
        )
        .unwrap();
        assert!(m.notes[0].contains("not defined"));
    }
}
