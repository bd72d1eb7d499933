//! View sub-paths: the walk from the camera that evaluates every technique at each vertex.

use super::*;

impl VcmPass<'_> {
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
    /// `visitor` about every vertex, and about the escape if the path leaves the scene. With
    /// `view` given, the sub-path's densities x_0 … are kept in it for the general evaluator.
    /// The walk ends when the visitor says so, at the max depth, or when sampling fails.
    pub(super) fn walk_view_path(
        &self,
        mut ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
        mut view: Option<&mut Vec<SubPathDensities>>,
        visitor: &mut impl ViewVisitor,
    ) {
        let max_depth = self.engine.settings.max_depth;
        let split = self.split().map(|split| (split.epsilon, &split.view_rule));
        let footprints = split.map(|(epsilon, _)| epsilon);
        let Some(mut state) = self.view_start(&ray) else { return };
        if let Some(view) = view.as_deref_mut() {
            view.clear();
            view.push(SubPathDensities { own_a: 1.0, ..SubPathDensities::default() });
        }
        let mut hit = first;
        loop {
            let Some(surface) = hit else {
                visitor.escaped(self, &state, &ray, view.as_deref().map_or(&[], |v| v));
                return;
            };
            let wo = -ray.direction;
            let cos_fix = surface.shading_normal.dot(wo).abs();
            if cos_fix < 1e-7 {
                return;
            }
            state.sums.after_hit(Some(surface.distance), cos_fix);
            let material = &self.scene.materials[surface.material as usize];
            let bsdf = Bsdf::new(material, surface.shading_normal, surface.geometric_normal);
            if let Some(view) = view.as_deref_mut() {
                let mut here = self.view_densities(&state, &surface, cos_fix, &bsdf);
                if let (Some(epsilon), Some(previous)) = (footprints, view.last()) {
                    here.grow_footprint(previous, epsilon);
                }
                if let Some((_, rule)) = split {
                    rule.count_density(&mut here, view.last(), view.len());
                }
                view.push(here);
            }
            let densities = view.as_deref().map_or(&[][..], |v| &v[..]);
            let at =
                ViewVertex { state: &state, surface: &surface, bsdf: &bsdf, wo, view: densities };
            if !visitor.vertex(self, &at, sampler, rays) || state.path_length >= max_depth {
                return;
            }
            let Some((next, rev_w)) =
                self.scatter(&bsdf, &surface, wo, &mut state, TransportMode::Radiance, sampler)
            else {
                return;
            };
            if let Some(view) = view.as_deref_mut() {
                set_predecessor_rev(view, rev_w, split);
            }
            ray = next;
            rays.bounce += 1;
            hit = self.scene.intersect(&ray);
        }
    }

    /// The radiance estimate of a camera ray: every enabled technique at every vertex of its
    /// view sub-path.
    pub(super) fn trace_view_path(
        &self,
        ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
        pixel: usize,
        rays: &mut RayCounts,
    ) -> Rgb {
        // The general evaluator walks whole paths: keep the view sub-path's densities, in
        // buffers that stay with the thread (no allocation per path).
        let general = self.general();
        let (mut view, scratch) = if general {
            VIEW_BUFFERS.with(|b| b.take())
        } else {
            (Vec::new(), GeneralPath::default())
        };
        let light_path = pixel % self.light_paths().max(1);
        let mut estimate = Estimate { light_path, color: Rgb::ZERO, scratch };
        self.walk_view_path(ray, first, sampler, rays, general.then_some(&mut view), &mut estimate);
        let Estimate { color, scratch, .. } = estimate;
        if general {
            VIEW_BUFFERS.with(|b| b.set((view, scratch)));
        }
        color
    }

    /// The densities of the view vertex `surface` just reached by `state` (its reverse
    /// densities are set by [`set_predecessor_rev`] once the next direction is sampled).
    pub(super) fn view_densities(
        &self,
        state: &SubPath,
        surface: &SurfaceHit,
        cos_fix: f32,
        bsdf: &Bsdf,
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

thread_local! {
    /// The general evaluator's per-thread buffers for view sub-paths.
    static VIEW_BUFFERS: std::cell::Cell<(Vec<SubPathDensities>, GeneralPath)> =
        std::cell::Cell::new((Vec::new(), GeneralPath::default()));
}

/// What a walk along a view sub-path does at its vertices ([`VcmPass::walk_view_path`]).
pub(super) trait ViewVisitor {
    /// At vertex `at`, before the next direction is sampled; `false` ends the walk.
    fn vertex(
        &mut self,
        pass: &VcmPass,
        at: &ViewVertex,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
    ) -> bool;

    /// The path left the scene along `escaped` (`view`: its densities, if kept).
    fn escaped(
        &mut self,
        _pass: &VcmPass,
        _state: &SubPath,
        _escaped: &Ray,
        _view: &[SubPathDensities],
    ) {
    }
}

/// The render's visitor: sums every enabled technique's weighted contribution.
struct Estimate {
    /// The light sub-path this pixel connects to.
    light_path: usize,
    color: Rgb,
    scratch: GeneralPath,
}

impl ViewVisitor for Estimate {
    fn vertex(
        &mut self,
        pass: &VcmPass,
        at: &ViewVertex,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
    ) -> bool {
        let engine = pass.engine;
        let (state, scratch) = (at.state, &mut self.scratch);
        let s = state.path_length + 1;
        if let Some(light) = at.surface.light.filter(|_| pass.keeps(s, 0)) {
            self.color += state.throughput * pass.emitter_radiance(at, light, scratch);
        }
        if state.path_length >= engine.settings.max_depth {
            return false;
        }
        if at.bsdf.is_delta() {
            return true;
        }
        if engine.use_vc {
            let direct = pass.next_event(at, sampler, rays, scratch);
            if pass.keeps(s, 1) {
                self.color += state.throughput * direct;
            }
            self.color += state.throughput * pass.connect(at, self.light_path, rays, scratch);
        }
        if engine.use_vm && engine.settings.technique.is_none() {
            self.color += state.throughput * pass.merge(at, scratch);
            if engine.ppm {
                return false;
            }
        }
        true
    }

    fn escaped(
        &mut self,
        pass: &VcmPass,
        state: &SubPath,
        escaped: &Ray,
        view: &[SubPathDensities],
    ) {
        if pass.keeps(state.path_length + 1, 0) {
            let env = pass.environment_radiance(state, escaped, view, &mut self.scratch);
            self.color += state.throughput * env;
        }
    }
}

/// A view sub-path vertex while its techniques are evaluated.
pub(super) struct ViewVertex<'v> {
    pub(super) state: &'v SubPath,
    pub(super) surface: &'v SurfaceHit,
    pub(super) bsdf: &'v Bsdf<'v>,
    pub(super) wo: Vec3,
    /// The view sub-path's densities x_0 … (this vertex), for the general evaluator (empty
    /// with the fast weights).
    pub(super) view: &'v [SubPathDensities],
}
