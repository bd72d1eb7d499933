//! A perfect mirror: a delta lobe at the mirror direction about the shading normal with weight
//! `reflectance` (no Fresnel falloff; use `Dielectric` or a low-roughness `RoughConductor` for
//! that).

use super::phong::reflect_z;
use super::DeltaSample;
use crate::spectrum::Rgb;
use glam::Vec3;

/// Local frame; works from either side of the shading normal. `None` at grazing `wo`.
pub(super) fn sample(reflectance: Rgb, wo: Vec3) -> Option<DeltaSample> {
    let cos = wo.z.abs();
    if cos <= 0.0 {
        return None;
    }
    // The delta's weight is `reflectance`; dividing by |cos θi| makes f·|cos θi|/pdf = R.
    Some(DeltaSample {
        wi: reflect_z(wo),
        f: reflectance / cos,
        pdf_w_fwd: 1.0,
        pdf_w_rev: 1.0,
        transmission: false,
        radiance_scale: 1.0,
    })
}
