//! The `--aov` probe: what the merging heuristic sees along a view sub-path.

use super::general_path::GeneralPath;
use super::light_path::LightChunk;
use super::vertex::LightEnd;
use super::view_path::{ViewVertex, ViewVisitor};
use super::weights::{MergeSample, Weights};
use super::{photon_in, MergeProbe, Photon, RayCounts, VcmPass, VertexRef};
use crate::embree::Ray;
use crate::material::TransportMode;
use crate::photon::KdTree;
use crate::sampling::Sampler;
use crate::scene::SurfaceHit;
use crate::spectrum::Rgb;
use glam::Vec3;

impl<W: Weights> VcmPass<'_, W> {
    /// The `--aov` probe: walks the view sub-path as the render does; at its first vertex
    /// that can merge it reports the footprints and the reuse factor the heuristic gives a
    /// merge there with the nearest photon (searched up to 64 merge radii away), and along
    /// the whole path the smallest such factor and the contribution-weighted mean factor of
    /// the merges the render makes.
    pub(super) fn probe(
        &self,
        ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
    ) -> MergeProbe {
        let Some(photons) = &self.photons else { return MergeProbe::default() };
        let mut probe =
            Probe { pass: self, photons, result: MergeProbe::default(), first_done: false };
        let mut view = Vec::new();
        let mut rays = RayCounts::default(); // the probe's rays are not the render's
        let recorder = self.weights.kept();
        let keep = (&mut view, recorder);
        self.walk_view_path((ray, first), sampler, &mut rays, keep, &mut probe);
        probe.result
    }

    /// n_i / nΦ of a merge of `at` (the last vertex of `at.view`) with `photon`, whose
    /// full path `scratch` assembles.
    fn probe_reuse(&self, at: &ViewVertex, photon: VertexRef, scratch: &mut GeneralPath) -> f32 {
        let photon = self.probe_photon(photon);
        let eval = at.bsdf.eval(photon.vertex.wo, TransportMode::Radiance);
        scratch.merge(at.view, photon.path, photon.info, eval.pdf_w_fwd, eval.pdf_w_rev);
        scratch.reuse_factors(&self.k.reuse);
        (scratch.reuse[at.view.len() - 1] / f64::from(self.k.light_path_count)) as f32
    }

    /// The photon `r` with the densities of its sub-path up to it: from the store if it keeps
    /// them, else from the probe's own store, the same light sub-paths traced again with their
    /// densities (serially: this may run inside the probes' parallel loop).
    fn probe_photon(&self, r: VertexRef) -> LightEnd<'_> {
        if W::KEEPS_DENSITIES {
            return self.photon(r);
        }
        let store = self.probe_store.get_or_init(|| {
            let mut chunks: Vec<LightChunk> = Vec::new();
            chunks.resize_with(self.chunks.len(), LightChunk::default);
            for (c, chunk) in chunks.iter_mut().enumerate() {
                self.trace_chunk(c, chunk, self.weights.kept());
            }
            chunks
        });
        // The same sub-paths: the same vertices at the same places.
        photon_in(store, r)
    }
}

/// The probe's visitor.
struct Probe<'p, 'a, W: Weights> {
    pass: &'p VcmPass<'a, W>,
    photons: &'p KdTree<W::Photon>,
    result: MergeProbe,
    /// The first vertex that can merge has been reported.
    first_done: bool,
}

impl<W: Weights> ViewVisitor for Probe<'_, '_, W> {
    fn vertex(&mut self, at: &ViewVertex, _: &mut Sampler, _: &mut RayCounts) -> bool {
        let pass = self.pass;
        if at.bsdf.is_delta() {
            return true;
        }
        let epsilon = pass.k.reuse.rule.footprint_epsilon();
        let i = at.view.len() - 1;
        let mut scratch = GeneralPath::default();
        let mut weights_scratch = W::Scratch::default();
        pass.weights.prepare_view(at, &mut weights_scratch);
        // The merge with the nearest photon: its reuse factor (once), and its full path's
        // footprints at the first vertex.
        let nearest = nearest_photon(pass, self.photons, at.surface.point, pass.k.radius)
            .map(|photon| pass.probe_reuse(at, photon, &mut scratch));
        if !self.first_done {
            self.first_done = true;
            // `scratch` holds the nearest photon's full path, if there is one; the view
            // footprints come from the view side alone either way.
            if nearest.is_none() {
                scratch.start_view(at.view);
            }
            let footprints = scratch.path.footprints(epsilon);
            self.result.view_footprint = Some(footprints[i].0);
            self.result.photon = nearest.map(|reuse| (footprints[i].1, reuse));
        }
        let (state, max_depth) = (at.state, pass.engine.settings.max_depth);
        if state.path_length >= max_depth {
            return false; // the render merges no photon here: the path would be too long
        }
        if let Some(reuse) = nearest {
            let min = self.result.path_min_reuse.map_or(reuse, |m| m.min(reuse));
            self.result.path_min_reuse = Some(min);
        }
        // The render's merges here: each photon within the radius, weighted as it is weighted.
        let (mut sum, mut total) = self.result.merge_reuse;
        self.photons.for_each_within(at.surface.point, pass.k.radius, |item| {
            let r = item.vertex();
            let photon = pass.vertex(r);
            if photon.path_length + state.path_length > max_depth {
                return;
            }
            let eval = at.bsdf.eval(photon.wo, TransportMode::Radiance);
            if eval.f == Rgb::ZERO {
                return;
            }
            let weight = if pass.engine.ppm {
                1.0
            } else {
                let merge = MergeSample {
                    chunks: &pass.chunks,
                    photon: item,
                    camera_fwd_w: eval.pdf_w_fwd,
                    camera_rev_w: eval.pdf_w_rev,
                };
                pass.weights.merge(at, &merge, &mut weights_scratch)
            };
            let contribution = state.throughput * eval.f * photon.throughput * weight;
            let c = f64::from(contribution.element_sum()) / 3.0;
            if c > 0.0 && c.is_finite() {
                sum += c * f64::from(pass.probe_reuse(at, r, &mut scratch));
                total += c;
            }
        });
        self.result.merge_reuse = (sum, total);
        // Progressive photon mapping merges at its first vertex only.
        !pass.engine.ppm
    }
}

/// The photon nearest to `point` within `radius`, the radius doubled up to six times when
/// none is found.
pub(super) fn nearest_photon<W: Weights>(
    pass: &VcmPass<W>,
    photons: &KdTree<W::Photon>,
    point: Vec3,
    radius: f32,
) -> Option<VertexRef> {
    let mut r = radius;
    for _ in 0..7 {
        let mut best: Option<(f32, VertexRef)> = None;
        photons.for_each_within(point, r, |item| {
            let photon = item.vertex();
            let d2 = pass.vertex(photon).position.distance_squared(point);
            if best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, photon));
            }
        });
        if let Some((_, v)) = best {
            return Some(v);
        }
        r *= 2.0;
    }
    None
}
