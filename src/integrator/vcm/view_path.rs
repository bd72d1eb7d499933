//! View sub-paths: the walk from the camera that evaluates every technique at each vertex.

use super::record::SubPathRecorder;
use super::vertex::{LightBsdfs, SubPath, SubPathDensities};
use super::weights::Weights;
use super::{is_positive, CameraSample, RayCounts, VcmPass};
use crate::embree::Ray;
use crate::material::{Bsdf, LocalBsdf, TransportMode};
use crate::mis::vcm_sums::PartialSums;
use crate::sampling::Sampler;
use crate::scene::SurfaceHit;
use crate::spectrum::Rgb;
use glam::Vec3;

impl<W: Weights> VcmPass<'_, W> {
    /// The state of a view sub-path starting with camera ray `ray`; `None` if the camera
    /// cannot sample it.
    pub(super) fn view_start(&self, ray: &Ray) -> Option<SubPath> {
        let pixel_pdf_w = self.camera.pdf_w(ray.direction) * self.camera.pixel_count() as f32;
        is_positive(pixel_pdf_w).then(|| SubPath {
            throughput: Rgb::ONE,
            path_length: 1,
            finite_light: true,
            specular: true,
            sums: PartialSums::camera_start(&self.k.mis, pixel_pdf_w),
            pending_pdf_w: pixel_pdf_w,
            pending_cos: ray.direction.dot(self.camera.forward),
        })
    }

    /// Walks the view sub-path of camera ray `ray` (whose first hit is `first`), telling
    /// `visitor` about every vertex, and about the escape if the path leaves the scene, and
    /// keeping in `view` what `recorder` keeps of the sub-path's densities x_0 ….
    /// The walk ends when the visitor says so, at the max depth, or when sampling fails.
    pub(super) fn walk_view_path<R: SubPathRecorder>(
        &self,
        (mut ray, first): (Ray, Option<SurfaceHit>),
        sampler: &mut Sampler,
        rays: &mut RayCounts,
        (view, recorder): (&mut Vec<SubPathDensities>, &R),
        visitor: &mut impl ViewVisitor,
    ) {
        let max_depth = self.engine.settings.max_depth;
        let Some(mut state) = self.view_start(&ray) else { return };
        recorder.start_view(view);
        let mut hit = first;
        loop {
            let Some(surface) = hit else {
                visitor.escaped(&state, &ray, view);
                return;
            };
            let wo = -ray.direction;
            let cos_fix = surface.shading_normal.dot(wo).abs();
            if cos_fix < 1e-7 {
                return;
            }
            state.sums.after_hit(Some(surface.distance), cos_fix);
            let material = &self.scene.materials[surface.material as usize];
            let bsdf =
                Bsdf::new(material, surface.shading_normal, surface.geometric_normal).with_wo(wo);
            recorder.view_vertex(view, || self.view_densities(&state, &surface, cos_fix, &bsdf));
            let at = ViewVertex { state: &state, surface: &surface, bsdf: &bsdf, wo, view };
            if !visitor.vertex(&at, sampler, rays) || state.path_length >= max_depth {
                return;
            }
            let mode = TransportMode::Radiance;
            let Some(rev_w) = self.scatter((&bsdf, &surface), &mut state, mode, sampler, &mut ray)
            else {
                return;
            };
            recorder.view_scattered(view, rev_w);
            rays.bounce += 1;
            hit = self.scene.intersect(&ray);
        }
    }

    /// The radiance estimate of a camera ray: every enabled technique at every vertex of its
    /// view sub-path.
    pub(super) fn trace_view_path(
        &self,
        camera: CameraSample,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
    ) -> Rgb {
        let (camera_ray, pixel) = ((camera.ray, camera.first), camera.pixel);
        // The evaluator's buffers stay with the thread (no allocation per path).
        W::with_buffers(|view, scratch| {
            let light_path = pixel % self.light_paths().max(1);
            let light_bsdfs = LightBsdfs::new();
            let mut estimate =
                Estimate { pass: self, light_path, light_bsdfs, color: Rgb::ZERO, scratch };
            let recorder = self.weights.recorder();
            self.walk_view_path(camera_ray, sampler, rays, (view, recorder), &mut estimate);
            estimate.color
        })
    }

    /// The densities of the view vertex `surface` just reached by `state` (its reverse
    /// densities are set by [`set_predecessor_rev`] once the next direction is sampled).
    pub(super) fn view_densities(
        &self,
        state: &SubPath,
        surface: &SurfaceHit,
        cos_fix: f32,
        bsdf: &LocalBsdf,
    ) -> SubPathDensities {
        SubPathDensities {
            own_w: state.pending_pdf_w,
            own_a: state.pending_pdf_w * cos_fix / (surface.distance * surface.distance),
            rev_w: 0.0,
            rev_a: 0.0,
            distance_prev: surface.distance,
            cos_prev: state.pending_cos,
            delta: bsdf.is_delta(),
            photon_density: self
                .density
                .as_ref()
                .map_or(0.0, |d| d.density(surface.point, surface.geometric_normal)),
            ..SubPathDensities::default() // the footprint is grown by the walk
        }
    }
}

/// What a walk along a view sub-path does at its vertices ([`VcmPass::walk_view_path`]).
pub(super) trait ViewVisitor {
    /// At vertex `at`, before the next direction is sampled; `false` ends the walk.
    fn vertex(&mut self, at: &ViewVertex, sampler: &mut Sampler, rays: &mut RayCounts) -> bool;

    /// The path left the scene along `escaped` (`view`: its densities, if kept).
    fn escaped(&mut self, _state: &SubPath, _escaped: &Ray, _view: &[SubPathDensities]) {}
}

/// The render's visitor: sums every enabled technique's weighted contribution.
struct Estimate<'p, 'a, W: Weights> {
    pass: &'p VcmPass<'a, W>,
    /// The light sub-path this pixel connects to.
    light_path: usize,
    light_bsdfs: LightBsdfs<'p>,
    color: Rgb,
    /// The evaluator's scratch memory.
    scratch: &'p mut W::Scratch,
}

impl<W: Weights> ViewVisitor for Estimate<'_, '_, W> {
    fn vertex(&mut self, at: &ViewVertex, sampler: &mut Sampler, rays: &mut RayCounts) -> bool {
        let (pass, engine) = (self.pass, self.pass.engine);
        let (state, scratch) = (at.state, &mut *self.scratch);
        let s = state.path_length + 1;
        if let Some(light) = at.surface.light.filter(|_| pass.keeps(s, 0)) {
            self.color += state.throughput * pass.emitter_radiance(at, light, scratch);
        }
        if state.path_length >= engine.settings.max_depth {
            return false;
        }
        pass.weights.prepare_view(at, scratch);
        if at.bsdf.is_delta() {
            return true;
        }
        if engine.use_vc {
            let direct = pass.next_event(at, sampler, rays, scratch);
            if pass.keeps(s, 1) {
                self.color += state.throughput * direct;
            }
            self.color += state.throughput
                * pass.connect(at, self.light_path, &mut self.light_bsdfs, rays, scratch);
        }
        if engine.use_vm && engine.settings.technique.is_none() {
            self.color += state.throughput * pass.merge(at, scratch);
            if engine.ppm {
                return false;
            }
        }
        true
    }

    fn escaped(&mut self, state: &SubPath, escaped: &Ray, view: &[SubPathDensities]) {
        if self.pass.keeps(state.path_length + 1, 0) {
            let env = self.pass.environment_radiance(state, escaped, view, self.scratch);
            self.color += state.throughput * env;
        }
    }
}

/// A view sub-path vertex while its techniques are evaluated.
pub(super) struct ViewVertex<'v> {
    pub(super) state: &'v SubPath,
    pub(super) surface: &'v SurfaceHit,
    pub(super) bsdf: &'v LocalBsdf<'v>,
    pub(super) wo: Vec3,
    /// The view sub-path's densities x_0 … (this vertex), as the evaluator's recorder keeps
    /// them (empty with the partial sums).
    pub(super) view: &'v [SubPathDensities],
}
