//! The `--aov` probe: what the merging heuristic sees at the first vertex that can merge.

use super::*;

impl VcmPass<'_> {
    /// The `--aov` probe: follows the view sub-path through delta vertices to its first
    /// vertex that can merge, and reports the footprints and the reuse factor the heuristic
    /// gives a merge there with the nearest photon (searched up to 64 merge radii away).
    pub(super) fn probe(
        &self,
        mut ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
    ) -> MergeProbe {
        let mut probe = MergeProbe::default();
        let Some(photons) = &self.photons else { return probe };
        let Some(mut state) = self.view_start(&ray) else { return probe };
        let mut view = vec![SubPathDensities { own_a: 1.0, ..SubPathDensities::default() }];
        let mut hit = first;
        while let Some(surface) = hit {
            let wo = -ray.direction;
            let cos_fix = surface.shading_normal.dot(wo).abs();
            if cos_fix < 1e-7 || state.path_length > self.engine.settings.max_depth {
                break;
            }
            let material = &self.scene.materials[surface.material as usize];
            let bsdf = Bsdf::new(material, surface.shading_normal, surface.geometric_normal);
            view.push(self.view_densities(&state, &surface, cos_fix, &bsdf));
            if !bsdf.is_delta() {
                let epsilon = match self.engine.settings.weighting {
                    Weighting::Ovcm { epsilon, .. } => epsilon,
                    _ => crate::footprint::DEFAULT_EPSILON,
                };
                let i = view.len() - 1;
                let mut scratch = GeneralPath::default();
                scratch.start_view(&view);
                probe.view_footprint = Some(scratch.path.footprints(epsilon)[i].0);
                let Some(photon) = nearest_photon(photons, surface.point, self.k.radius) else {
                    break;
                };
                let eval = bsdf.eval(wo, photon.wo, TransportMode::Radiance);
                let info = &self.paths[photon.path as usize];
                let path = &self.light_vertices[info.start as usize..=photon.index as usize];
                scratch.merge(&view, path, info, eval.pdf_w_fwd, eval.pdf_w_rev);
                let photon_footprint = scratch.path.footprints(epsilon)[i].1;
                scratch.reuse_factors(self);
                let reuse = scratch.reuse[i] / self.k.light_path_count as f64;
                probe.photon = Some((photon_footprint, reuse as f32));
                break;
            }
            let Some((next, rev_w)) =
                self.scatter(&bsdf, &surface, wo, &mut state, TransportMode::Radiance, sampler)
            else {
                break;
            };
            set_predecessor_rev(&mut view, rev_w);
            ray = next;
            hit = self.scene.intersect(&ray);
        }
        probe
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
