//! A smooth dielectric interface: Fresnel-weighted choice between the mirror reflection and
//! the Snell refraction, both delta lobes tinted by `tint`.
//!
//! * Fresnel: the exact unpolarised reflectance of a dielectric interface (Born & Wolf;
//!   pbrt-v4 §9.3 `FrDielectric`), `F = (r∥² + r⊥²)/2` with
//!   `r∥ = (η cos θi − cos θt)/(η cos θi + cos θt)`, `r⊥ = (cos θi − η cos θt)/(cos θi + η cos θt)`,
//!   `η = n_t / n_i`; `F = 1` beyond the critical angle (total internal reflection).
//! * Lobe choice with probability `F` (reflect) or `1 − F` (refract), so both delta pdfs are
//!   these probabilities and `f·|cos|/pdf` is `tint` (times the radiance scaling below).
//! * Radiance scaling (Veach 1997 §5.2; pbrt-v3 §16.1): basic radiance `L/n²` is invariant
//!   along a refracted ray, so radiance that crosses from the medium of `wi` into the medium of
//!   `wo` (the direction light flows in `Radiance` mode) is multiplied by `(n_wo/n_wi)²`; for a
//!   camera outside looking into glass that is `1/η²` with `η = ior`. Importance obeys no such
//!   law (the adjoint of the BTDF lacks the factor: the non-symmetry of refraction), so
//!   `Importance` mode carries no scaling.
//! * Which medium `wo` is in comes from the geometric normal (it points outside); the optics
//!   use the shading normal, oriented towards `wo`.

use super::phong::reflect_z;
use super::{DeltaSample, TransportMode};
use crate::spectrum::Rgb;
use glam::Vec3;

/// Exact unpolarised Fresnel reflectance for light arriving at `cos_i ∈ [0, 1]` (measured
/// from the normal on its own side) with relative index `eta = n_t / n_i`. Also returns the
/// transmitted `cos θt`, `None` under total internal reflection.
pub(super) fn fresnel(cos_i: f32, eta: f32) -> (f32, Option<f32>) {
    let cos_i = cos_i.clamp(0.0, 1.0);
    // Snell: sin θt = sin θi / η.
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return (1.0, None);
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let r_parallel = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perpendicular = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    (0.5 * (r_parallel * r_parallel + r_perpendicular * r_perpendicular), Some(cos_t))
}

/// Samples reflection or refraction in the local shading frame. `outside`: `wo` is on the
/// side the geometric normal points to (the medium of index 1 relative to `ior`).
pub(super) fn sample(
    ior: f32,
    tint: Rgb,
    wo: Vec3,
    outside: bool,
    u_lobe: f32,
    mode: TransportMode,
) -> Option<DeltaSample> {
    // η = n_t / n_i for a refraction from wo's medium into the other one.
    let eta = if outside { ior } else { 1.0 / ior };
    let cos_o = wo.z.abs();
    if cos_o <= 0.0 || !eta.is_finite() || eta <= 0.0 {
        return None;
    }
    let (f_r, cos_t) = fresnel(cos_o, eta);
    let cos_t = match cos_t {
        Some(cos_t) if u_lobe >= f_r => cos_t,
        // Reflection (always, under total internal reflection). The reverse walk sees the same
        // angle from the same medium, hence the same probability F.
        _ => {
            return Some(DeltaSample {
                wi: reflect_z(wo),
                f: tint * (f_r / cos_o),
                pdf_w_fwd: f_r,
                pdf_w_rev: f_r,
                transmission: false,
                radiance_scale: 1.0,
            });
        }
    };
    // Refraction about the normal n' on wo's side: wi = −wo/η + (cos θo/η − cos θt) n'
    // (tangential part −wo_t/η, i.e. sin θt = sin θo/η; normal part −cos θt).
    let n = Vec3::new(0.0, 0.0, wo.z.signum());
    let wi = (-wo / eta + (cos_o / eta - cos_t) * n).normalize();
    let f_t = 1.0 - f_r;
    // n_wo / n_wi = 1/η; the radiance factor (n_wo/n_wi)² only in Radiance mode.
    let scale = match mode {
        TransportMode::Radiance => 1.0 / (eta * eta),
        TransportMode::Importance => 1.0,
    };
    // The reverse walk arrives from wi's medium at cos θt with relative index 1/η.
    let (f_r_rev, _) = fresnel(cos_t, 1.0 / eta);
    Some(DeltaSample {
        wi,
        f: tint * (f_t * scale / cos_t),
        pdf_w_fwd: f_t,
        pdf_w_rev: 1.0 - f_r_rev,
        transmission: true,
        radiance_scale: scale,
    })
}
