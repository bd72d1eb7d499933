//! An isotropic point light: a delta in position.

use super::{EmissionSample, LightSample};
use crate::sampling::{uniform_sphere, UNIFORM_SPHERE_PDF};
use crate::spectrum::Rgb;
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct PointLight {
    pub position: Vec3,
    /// Radiant intensity (W/sr).
    pub intensity: Rgb,
}

impl PointLight {
    pub fn sample_incident(&self, reference: Vec3) -> Option<LightSample> {
        let to_light = self.position - reference;
        let d2 = to_light.length_squared();
        if d2 <= 0.0 {
            return None;
        }
        let distance = d2.sqrt();
        Some(LightSample {
            wi: to_light / distance,
            distance,
            arriving: self.intensity / d2,
            pdf_w: 1.0,
            emission_pdf_a: 1.0,
            emission_pdf_w: UNIFORM_SPHERE_PDF,
            cos_at_light: 1.0,
            delta: true,
            normal: None,
        })
    }

    pub fn sample_emission(&self, u_dir: Vec2) -> Option<EmissionSample> {
        Some(EmissionSample {
            origin: self.position,
            direction: uniform_sphere(u_dir),
            emitted: self.intensity,
            pdf_pos_a: 1.0,
            pdf_dir_w: UNIFORM_SPHERE_PDF,
            cos_at_light: 1.0,
            delta_position: true,
            delta_direction: false,
            at_infinity: false,
        })
    }

    pub fn power(&self) -> Rgb {
        self.intensity * (4.0 * PI)
    }
}
