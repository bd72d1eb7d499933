//! Emissive surfaces: one light per emissive triangle, one per emissive sphere. Both emit
//! from their front (outer) side only, with constant radiance; positions are sampled
//! uniformly by area and directions cosine-weighted. A two-sided emitter (pbrt's
//! `"twosided"`) is two triangle lights back to back, the second with the reversed winding:
//! light selection by power picks each side with half the pair's probability, which is
//! emission choosing a side, each side's density halved, and twice one side's power.

use super::{EmissionSample, LightSample};
use crate::frame::Frame;
use crate::sampling::{cosine_hemisphere, uniform_sphere, uniform_triangle};
use crate::spectrum::Rgb;
use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

#[derive(Debug, Clone, PartialEq)]
pub struct TriangleLight {
    pub p0: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    /// Unit normal of the emitting side, `e1 x e2` normalised.
    pub normal: Vec3,
    pub area: f32,
    pub radiance: Rgb,
}

impl TriangleLight {
    pub fn new(p0: Vec3, p1: Vec3, p2: Vec3, radiance: Rgb) -> TriangleLight {
        let (e1, e2) = (p1 - p0, p2 - p0);
        let cross = e1.cross(e2);
        let area = 0.5 * cross.length();
        let normal = cross.normalize_or_zero();
        TriangleLight { p0, e1, e2, normal, area, radiance }
    }

    fn point(&self, u: Vec2) -> Vec3 {
        let b = uniform_triangle(u);
        self.p0 + self.e1 * b.x + self.e2 * b.y
    }

    #[inline]
    pub fn sample_incident(&self, reference: Vec3, u: Vec2) -> Option<LightSample> {
        if self.area <= 0.0 {
            return None;
        }
        incident_from_point(reference, self.point(u), self.normal, self.area, self.radiance)
    }

    pub fn sample_emission(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmissionSample> {
        if self.area <= 0.0 {
            return None;
        }
        Some(emission_from_point(self.point(u_pos), self.normal, self.area, self.radiance, u_dir))
    }

    /// Radiance leaving the front side towards `towards_viewer`.
    pub fn emitted(&self, towards_viewer: Vec3) -> Rgb {
        if self.normal.dot(towards_viewer) > 0.0 {
            self.radiance
        } else {
            Rgb::ZERO
        }
    }

    /// Solid-angle density at `reference` of `sample_incident` picking `point`.
    pub fn pdf_incident_w(&self, reference: Vec3, point: Vec3) -> f32 {
        area_to_solid_angle(1.0 / self.area, reference, point, self.normal)
    }

    pub fn power(&self) -> Rgb {
        self.radiance * (PI * self.area)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SphereLight {
    pub center: Vec3,
    pub radius: f32,
    pub radiance: Rgb,
}

impl SphereLight {
    fn area(&self) -> f32 {
        4.0 * PI * self.radius * self.radius
    }

    // Out of line: `Light::sample_incident` is inlined into every integrator, this arm is
    // long and rarer than the triangle's.
    #[inline(never)]
    pub fn sample_incident(&self, reference: Vec3, u: Vec2) -> Option<LightSample> {
        let n = uniform_sphere(u);
        incident_from_point(reference, self.center + n * self.radius, n, self.area(), self.radiance)
    }

    pub fn sample_emission(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmissionSample> {
        let n = uniform_sphere(u_pos);
        let p = self.center + n * self.radius;
        Some(emission_from_point(p, n, self.area(), self.radiance, u_dir))
    }

    pub fn emitted(&self, point: Vec3, towards_viewer: Vec3) -> Rgb {
        if (point - self.center).dot(towards_viewer) > 0.0 {
            self.radiance
        } else {
            Rgb::ZERO
        }
    }

    pub fn pdf_incident_w(&self, reference: Vec3, point: Vec3) -> f32 {
        let normal = (point - self.center).normalize_or_zero();
        area_to_solid_angle(1.0 / self.area(), reference, point, normal)
    }

    pub fn power(&self) -> Rgb {
        self.radiance * (PI * self.area())
    }
}

/// Converts an area density at `point` (normal `normal`) into a solid-angle density at
/// `reference`: p_w = p_a · d² / |cos θ_light|.
fn area_to_solid_angle(pdf_a: f32, reference: Vec3, point: Vec3, normal: Vec3) -> f32 {
    let to_light = point - reference;
    let d2 = to_light.length_squared();
    let cos = normal.dot(to_light).abs() / d2.sqrt();
    if cos <= 0.0 || d2 <= 0.0 {
        return 0.0;
    }
    pdf_a * d2 / cos
}

fn incident_from_point(
    reference: Vec3,
    point: Vec3,
    normal: Vec3,
    area: f32,
    radiance: Rgb,
) -> Option<LightSample> {
    let to_light = point - reference;
    let d2 = to_light.length_squared();
    let distance = d2.sqrt();
    if distance <= 0.0 {
        return None;
    }
    let wi = to_light / distance;
    let cos_at_light = -normal.dot(wi);
    if cos_at_light <= 0.0 {
        return None; // the back side, which does not emit
    }
    Some(LightSample {
        wi,
        distance,
        arriving: radiance,
        pdf_w: d2 / (cos_at_light * area),
        emission_pdf_a: 1.0 / area,
        emission_pdf_w: cos_at_light * FRAC_1_PI,
        cos_at_light,
        delta: false,
        normal: Some(normal),
    })
}

fn emission_from_point(p: Vec3, n: Vec3, area: f32, radiance: Rgb, u_dir: Vec2) -> EmissionSample {
    let local = cosine_hemisphere(u_dir);
    let direction = Frame::from_normal(n).to_world(local);
    EmissionSample {
        origin: p,
        direction,
        emitted: radiance,
        pdf_pos_a: 1.0 / area,
        pdf_dir_w: local.z * FRAC_1_PI,
        cos_at_light: local.z,
        delta_position: false,
        delta_direction: false,
        at_infinity: false,
    }
}
