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

    pub(super) fn trace_view_path(
        &self,
        mut ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
        pixel: usize,
        rays: &mut RayCounts,
    ) -> Rgb {
        let engine = self.engine;
        let max_depth = engine.settings.max_depth;
        let Some(mut state) = self.view_start(&ray) else { return Rgb::ZERO };
        // The general evaluator walks whole paths: keep the view sub-path's densities, in
        // buffers that stay with the thread (no allocation per path).
        let general = self.general();
        let (mut view, mut scratch) = if general {
            VIEW_BUFFERS.with(|b| b.take())
        } else {
            (Vec::new(), GeneralPath::default())
        };
        view.clear();
        if general {
            view.push(SubPathDensities { own_a: 1.0, ..SubPathDensities::default() });
        }
        let light_path = pixel % self.paths.len().max(1);
        let mut color = Rgb::ZERO;
        let mut hit = first;
        loop {
            let Some(surface) = hit else {
                if self.keeps(state.path_length + 1, 0) {
                    let env = self.environment_radiance(&state, &ray, &view, &mut scratch);
                    color += state.throughput * env;
                }
                break;
            };
            let wo = -ray.direction;
            let cos_fix = surface.shading_normal.dot(wo).abs();
            if cos_fix < 1e-7 {
                break;
            }
            state.sums.after_hit(Some(surface.distance), cos_fix);
            let material = &self.scene.materials[surface.material as usize];
            let bsdf = Bsdf::new(material, surface.shading_normal, surface.geometric_normal);
            if general {
                view.push(self.view_densities(&state, &surface, cos_fix, &bsdf));
            }
            let ctx = ViewVertex { state: &state, surface: &surface, bsdf: &bsdf, wo, view: &view };

            let s = state.path_length + 1;
            if let Some(light) = surface.light.filter(|_| self.keeps(s, 0)) {
                color += state.throughput * self.emitter_radiance(&ctx, light, &mut scratch);
            }
            if state.path_length >= max_depth {
                break;
            }
            if !bsdf.is_delta() {
                if engine.use_vc {
                    let direct = self.next_event(&ctx, sampler, rays, &mut scratch);
                    if self.keeps(s, 1) {
                        color += state.throughput * direct;
                    }
                    color += state.throughput * self.connect(&ctx, light_path, rays, &mut scratch);
                }
                if engine.use_vm && engine.settings.technique.is_none() {
                    color += state.throughput * self.merge(&ctx, &mut scratch);
                    if engine.ppm {
                        break;
                    }
                }
            }
            let Some((next, rev_w)) =
                self.scatter(&bsdf, &surface, wo, &mut state, TransportMode::Radiance, sampler)
            else {
                break;
            };
            if general {
                set_predecessor_rev(&mut view, rev_w);
            }
            ray = next;
            rays.bounce += 1;
            hit = self.scene.intersect(&ray);
        }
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
        }
    }
}

thread_local! {
    /// The general evaluator's per-thread buffers for view sub-paths.
    static VIEW_BUFFERS: std::cell::Cell<(Vec<SubPathDensities>, GeneralPath)> =
        std::cell::Cell::new((Vec::new(), GeneralPath::default()));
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
