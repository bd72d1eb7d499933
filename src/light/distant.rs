//! Lights at infinity: a sun (delta in direction) and a constant environment. Their light
//! sub-paths start on a disk of the scene's bounding radius, perpendicular to the direction,
//! outside the scene (pbrt-v3 §16.1.5), with positional density 1 / (π R²).

use super::{EmissionSample, LightSample, SceneBounds};
use crate::frame::Frame;
use crate::sampling::{concentric_disk, uniform_sphere, UNIFORM_SPHERE_PDF};
use crate::spectrum::Rgb;
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct DirectionalLight {
    /// Unit direction the light travels in.
    pub direction: Vec3,
    /// Irradiance on a surface facing the sun.
    pub irradiance: Rgb,
    pub bounds: SceneBounds,
}

impl DirectionalLight {
    pub fn sample_incident(&self) -> Option<LightSample> {
        Some(LightSample {
            wi: -self.direction,
            distance: f32::INFINITY,
            arriving: self.irradiance,
            pdf_w: 1.0,
            emission_pdf_a: disk_pdf(&self.bounds),
            emission_pdf_w: 1.0,
            cos_at_light: 1.0,
            delta: true,
            normal: None,
        })
    }

    pub fn sample_emission(&self, u_pos: Vec2) -> Option<EmissionSample> {
        Some(EmissionSample {
            origin: disk_point(&self.bounds, self.direction, u_pos),
            direction: self.direction,
            emitted: self.irradiance,
            pdf_pos_a: disk_pdf(&self.bounds),
            pdf_dir_w: 1.0,
            cos_at_light: 1.0,
            delta_position: false,
            delta_direction: true,
            at_infinity: true,
        })
    }

    pub fn power(&self) -> Rgb {
        self.irradiance * (PI * self.bounds.radius * self.bounds.radius)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct EnvironmentLight {
    pub radiance: Rgb,
    pub bounds: SceneBounds,
}

impl EnvironmentLight {
    // Out of line, like the sphere light's: see `Light::sample_incident`.
    #[inline(never)]
    pub fn sample_incident(&self, u: Vec2) -> Option<LightSample> {
        Some(LightSample {
            wi: uniform_sphere(u),
            distance: f32::INFINITY,
            arriving: self.radiance,
            pdf_w: UNIFORM_SPHERE_PDF,
            emission_pdf_a: disk_pdf(&self.bounds),
            emission_pdf_w: UNIFORM_SPHERE_PDF,
            cos_at_light: 1.0,
            delta: false,
            normal: None,
        })
    }

    /// Solid-angle density of `sample_incident` producing any direction.
    pub fn pdf_incident_w(&self) -> f32 {
        UNIFORM_SPHERE_PDF
    }

    /// (position per area on the disk, direction per solid angle) of any emitted ray.
    pub fn pdf_emission(&self) -> (f32, f32) {
        (disk_pdf(&self.bounds), UNIFORM_SPHERE_PDF)
    }

    pub fn sample_emission(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmissionSample> {
        let direction = -uniform_sphere(u_dir);
        Some(EmissionSample {
            origin: disk_point(&self.bounds, direction, u_pos),
            direction,
            emitted: self.radiance,
            pdf_pos_a: disk_pdf(&self.bounds),
            pdf_dir_w: UNIFORM_SPHERE_PDF,
            cos_at_light: 1.0,
            delta_position: false,
            delta_direction: false,
            at_infinity: true,
        })
    }

    pub fn power(&self) -> Rgb {
        self.radiance * (4.0 * PI * PI * self.bounds.radius * self.bounds.radius)
    }
}

fn disk_pdf(bounds: &SceneBounds) -> f32 {
    1.0 / (PI * bounds.radius * bounds.radius)
}

/// A point on the disk of radius R, a distance R before the scene along `direction`.
fn disk_point(bounds: &SceneBounds, direction: Vec3, u: Vec2) -> Vec3 {
    let frame = Frame::from_normal(direction);
    let d = concentric_disk(u) * bounds.radius;
    bounds.center + frame.s * d.x + frame.t * d.y - direction * bounds.radius
}
