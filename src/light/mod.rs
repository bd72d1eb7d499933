//! Lights: emissive surfaces (triangles, spheres), point lights, suns and a constant
//! environment, with the two sampling routines every integrator needs:
//!
//! * [`Light::sample_incident`] — next-event estimation from a reference point;
//! * [`Light::sample_emission`] — the start of a light sub-path (position, then direction);
//!
//! and the densities of both, so MIS can evaluate the techniques it did not sample.
//! Densities say their measure: `_a` area, `_w` solid angle.

mod area;
mod distant;
mod point;

pub use area::{SphereLight, TriangleLight};
pub use distant::{DirectionalLight, EnvironmentLight};
pub use point::PointLight;

use crate::sampling::Distribution1D;
use crate::spectrum::{luminance, Rgb};
use glam::{Vec2, Vec3};

/// A sphere bounding the scene: where distant lights start their light sub-paths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBounds {
    pub center: Vec3,
    pub radius: f32,
}

/// Next-event estimation towards a light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightSample {
    /// Unit direction from the reference point towards the light.
    pub wi: Vec3,
    /// Distance to the sampled point (`f32::INFINITY` for distant lights).
    pub distance: f32,
    /// What arrives, such that the contribution is `f · |cos| · arriving / pdf_w`
    /// (radiance for area and environment lights, I/d² for points, irradiance for suns).
    pub arriving: Rgb,
    /// Solid-angle density at the reference point (1 for delta lights).
    pub pdf_w: f32,
    /// Density of emitting from the sampled point, per area (1 for delta positions).
    pub emission_pdf_a: f32,
    /// Density of emitting towards the reference point, per solid angle.
    pub emission_pdf_w: f32,
    /// Cosine between the light's normal and `-wi` (1 for points and distant lights).
    pub cos_at_light: f32,
    /// The light is a delta in position or direction: no BSDF sample can hit it.
    pub delta: bool,
    /// Unit normal of the emitting surface at the sampled point (area lights; `None` for
    /// points and distant lights): the shadow ray's end is pushed off that surface.
    pub normal: Option<Vec3>,
}

/// The start of a light sub-path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmissionSample {
    pub origin: Vec3,
    pub direction: Vec3,
    /// Emitted radiance (intensity for point lights, irradiance for suns) along `direction`.
    pub emitted: Rgb,
    /// Density of the origin, per area (1 for a point light).
    pub pdf_pos_a: f32,
    /// Density of the direction, per solid angle (1 for a sun).
    pub pdf_dir_w: f32,
    /// Cosine at the origin between the light's normal and `direction` (1 if it has none).
    pub cos_at_light: f32,
    pub delta_position: bool,
    pub delta_direction: bool,
    /// Distant lights start their paths on a disk outside the scene: there is no surface.
    pub at_infinity: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Light {
    Triangle(TriangleLight),
    Sphere(SphereLight),
    Point(PointLight),
    Directional(DirectionalLight),
    Environment(EnvironmentLight),
}

impl Light {
    // Always inlined, once per light sample: out of line, its `Option<LightSample>` is
    // written to memory and read back by the caller, and a jump table dispatches. The
    // sphere's and the environment's arms stay calls (they are long, around a `sincosf`).
    #[inline(always)]
    pub fn sample_incident(&self, reference: Vec3, u: Vec2) -> Option<LightSample> {
        match self {
            Light::Triangle(l) => l.sample_incident(reference, u),
            Light::Sphere(l) => l.sample_incident(reference, u),
            Light::Point(l) => l.sample_incident(reference),
            Light::Directional(l) => l.sample_incident(),
            Light::Environment(l) => l.sample_incident(u),
        }
    }

    pub fn sample_emission(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmissionSample> {
        match self {
            Light::Triangle(l) => l.sample_emission(u_pos, u_dir),
            Light::Sphere(l) => l.sample_emission(u_pos, u_dir),
            Light::Point(l) => l.sample_emission(u_dir),
            Light::Directional(l) => l.sample_emission(u_pos),
            Light::Environment(l) => l.sample_emission(u_pos, u_dir),
        }
    }

    /// Total emitted power (luminance), the weight of power-proportional selection.
    pub fn power(&self) -> f32 {
        let p = match self {
            Light::Triangle(l) => l.power(),
            Light::Sphere(l) => l.power(),
            Light::Point(l) => l.power(),
            Light::Directional(l) => l.power(),
            Light::Environment(l) => l.power(),
        };
        luminance(p)
    }

    /// Densities of emitting in `direction` (leaving the light) from a point whose normal is
    /// `normal`: (position per area, direction per solid angle), as `sample_emission` would
    /// have produced them. Only meaningful for lights a ray can hit (surfaces, environment).
    ///
    /// A triangle light turns `normal` to its own emitting side first: the back light of a
    /// two-sided emitter is hit on a surface whose geometric normal is the front's. (For a
    /// front light the two agree and `normal` is used unchanged, bit for bit.)
    pub fn pdf_emission(&self, direction: Vec3, normal: Vec3) -> (f32, f32) {
        let normal = match self {
            Light::Triangle(l) if l.normal.dot(normal) < 0.0 => -normal,
            _ => normal,
        };
        let cosine = normal.dot(direction).max(0.0) * std::f32::consts::FRAC_1_PI;
        match self {
            Light::Triangle(l) => (1.0 / l.area, cosine),
            Light::Sphere(l) => (1.0 / (4.0 * std::f32::consts::PI * l.radius * l.radius), cosine),
            Light::Environment(l) => l.pdf_emission(),
            Light::Point(_) | Light::Directional(_) => (0.0, 0.0),
        }
    }

    /// The density with which next-event estimation picks the point (or direction) a ray
    /// found on this light, in the measure the MIS partial sums expect: per area for
    /// surfaces, per solid angle for the environment (Georgiev et al. 2012, tech. rep. §5.1).
    pub fn pdf_direct(&self) -> f32 {
        match self {
            Light::Triangle(l) => 1.0 / l.area,
            Light::Sphere(l) => 1.0 / (4.0 * std::f32::consts::PI * l.radius * l.radius),
            Light::Environment(l) => l.pdf_incident_w(),
            Light::Point(_) | Light::Directional(_) => 1.0,
        }
    }

    pub fn is_delta(&self) -> bool {
        matches!(self, Light::Point(_) | Light::Directional(_))
    }

    pub fn is_infinite(&self) -> bool {
        matches!(self, Light::Directional(_) | Light::Environment(_))
    }

    /// For a distant light, the length of the segment its light sub-paths travel from their
    /// emission disk to `point` along `-towards_light` (the disk faces the scene from one
    /// bounding-sphere radius beyond its centre): the footprints' first segment, also for
    /// techniques that reach the light from the view side. `None` for finite lights.
    pub fn emission_disk_distance(&self, point: Vec3, towards_light: Vec3) -> Option<f32> {
        let bounds = match self {
            Light::Directional(l) => &l.bounds,
            Light::Environment(l) => &l.bounds,
            _ => return None,
        };
        Some((bounds.radius - (point - bounds.center).dot(towards_light)).max(0.0))
    }
}

/// All lights of a scene with power-proportional selection.
#[derive(Debug, Clone)]
pub struct LightSet {
    pub lights: Vec<Light>,
    selection: Option<Distribution1D>,
    /// Index of the environment light, if any (hit when a ray escapes).
    pub environment: Option<usize>,
}

impl LightSet {
    pub fn new(lights: Vec<Light>) -> LightSet {
        let powers: Vec<f32> = lights.iter().map(Light::power).collect();
        let environment = lights.iter().position(|l| matches!(l, Light::Environment(_)));
        LightSet { selection: Distribution1D::new(&powers), lights, environment }
    }

    /// True when nothing emits (the image is black; callers may warn).
    pub fn is_empty(&self) -> bool {
        self.selection.is_none()
    }

    /// A light chosen in proportion to power, with its probability and `u` rescaled.
    // Always inlined: called once per light sample, and out of line its four results go
    // through memory (LLVM left it out of line with a plain `#[inline]`).
    #[inline(always)]
    pub fn choose(&self, u: f32) -> Option<(usize, &Light, f32, f32)> {
        let selection = self.selection.as_ref()?;
        let (index, rescaled) = selection.sample(u);
        Some((index, &self.lights[index], selection.pmf(index), rescaled))
    }

    /// The probability that [`LightSet::choose`] picks `index`.
    pub fn selection_pmf(&self, index: usize) -> f32 {
        self.selection.as_ref().map_or(0.0, |s| s.pmf(index))
    }

    pub fn environment_light(&self) -> Option<(usize, &EnvironmentLight)> {
        let index = self.environment?;
        match &self.lights[index] {
            Light::Environment(l) => Some((index, l)),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests;
