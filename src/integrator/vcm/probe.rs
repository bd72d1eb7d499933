//! The `--aov` probe: what the merging heuristic sees at the first vertex that can merge.

use super::*;

impl VcmPass<'_> {
    /// The `--aov` probe: follows the view sub-path through delta vertices to its first
    /// vertex that can merge, and reports the footprints and the reuse factor the heuristic
    /// gives a merge there with the nearest photon (searched up to 64 merge radii away).
    pub(super) fn probe(
        &self,
        ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
    ) -> MergeProbe {
        let Some(photons) = &self.photons else { return MergeProbe::default() };
        let mut probe = Probe { photons, result: MergeProbe::default() };
        let mut view = Vec::new();
        let mut rays = RayCounts::default(); // the probe's rays are not the render's
        self.walk_view_path(ray, first, sampler, &mut rays, Some(&mut view), &mut probe);
        probe.result
    }
}

/// The probe's visitor: passes delta vertices, reports at the first one that can merge.
struct Probe<'p> {
    photons: &'p KdTree<LightVertex>,
    result: MergeProbe,
}

impl ViewVisitor for Probe<'_> {
    fn vertex(
        &mut self,
        pass: &VcmPass,
        at: &ViewVertex,
        _: &mut Sampler,
        _: &mut RayCounts,
    ) -> bool {
        if at.bsdf.is_delta() {
            return true;
        }
        let epsilon = match pass.engine.settings.weighting {
            Weighting::Ovcm { epsilon, .. } => epsilon,
            _ => crate::footprint::DEFAULT_EPSILON,
        };
        let view = at.view;
        let i = view.len() - 1;
        let mut scratch = GeneralPath::default();
        scratch.start_view(view);
        self.result.view_footprint = Some(scratch.path.footprints(epsilon)[i].0);
        let Some(photon) = nearest_photon(self.photons, at.surface.point, pass.k.radius) else {
            return false;
        };
        let eval = at.bsdf.eval(at.wo, photon.wo, TransportMode::Radiance);
        let info = &pass.paths[photon.path as usize];
        let path = &pass.light_vertices[info.start as usize..=photon.index as usize];
        scratch.merge(view, path, info, eval.pdf_w_fwd, eval.pdf_w_rev);
        let photon_footprint = scratch.path.footprints(epsilon)[i].1;
        scratch.reuse_factors(pass);
        let reuse = scratch.reuse[i] / pass.k.light_path_count as f64;
        self.result.photon = Some((photon_footprint, reuse as f32));
        false
    }
}

/// The photon nearest to `point` within `radius`, the radius doubled up to six times when
/// none is found.
pub(super) fn nearest_photon(
    photons: &KdTree<LightVertex>,
    point: Vec3,
    radius: f32,
) -> Option<LightVertex> {
    let mut r = radius;
    for _ in 0..7 {
        let mut best: Option<(f32, LightVertex)> = None;
        photons.for_each_within(point, r, |v| {
            let d2 = v.position.distance_squared(point);
            if best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, *v));
            }
        });
        if let Some((_, v)) = best {
            return Some(v);
        }
        r *= 2.0;
    }
    None
}
