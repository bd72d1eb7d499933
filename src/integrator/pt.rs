//! Unidirectional path tracing: at every non-delta vertex one light sample (next-event
//! estimation) and one BSDF sample, combined with the balance heuristic (Veach 1997, §9.2);
//! Russian roulette after the third vertex.

use super::{CameraSample, Integrator, IterationPass, IterationStart, RayCounts};
use crate::embree::Ray;
use crate::light::{Light, LightSample};
use crate::material::{Bsdf, LocalBsdf, TransportMode};
use crate::sampling::{russian_roulette, Sampler};
use crate::scene::{Scene, SurfaceHit};
use crate::spectrum::{contributes, Rgb};

#[derive(Debug, Clone, Copy)]
pub struct PathTracer {
    /// Longest path, in segments (1 = only emitters seen directly).
    pub max_depth: u32,
    /// Keep only paths of exactly this many segments (`--path-length`); `None`: all.
    pub path_length: Option<u32>,
}

/// Balance heuristic for two techniques with one sample each (Eq. 1 with n = 1).
fn balance(pdf_this: f32, pdf_other: f32) -> f32 {
    let sum = pdf_this + pdf_other;
    if sum > 0.0 {
        pdf_this / sum
    } else {
        0.0
    }
}

/// Path tracing needs nothing per iteration: its pass is the tracer and the scene.
struct PtPass<'a> {
    tracer: &'a PathTracer,
    scene: &'a Scene,
}

impl Integrator for PathTracer {
    fn begin_iteration<'a>(
        &'a self,
        start: IterationStart<'a>,
        _rays: &mut RayCounts,
    ) -> Box<dyn IterationPass + 'a> {
        Box::new(PtPass { tracer: self, scene: start.scene })
    }
}

impl IterationPass for PtPass<'_> {
    fn radiance(&self, camera: CameraSample, sampler: &mut Sampler, rays: &mut RayCounts) -> Rgb {
        self.tracer.radiance(self.scene, camera.ray, camera.first, sampler, rays)
    }
}

impl PathTracer {
    /// Whether paths of `length` segments contribute.
    fn keeps(&self, length: u32) -> bool {
        self.path_length.is_none_or(|only| only == length)
    }

    /// The radiance arriving along `ray` (unit direction), whose closest hit `first` has been
    /// found already (by a packet query).
    // Always inlined into its one caller, `PtPass::radiance`: out of line the camera ray and
    // the first hit were copied to the stack once more for the call.
    #[inline(always)]
    pub fn radiance(
        &self,
        scene: &Scene,
        mut ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
    ) -> Rgb {
        let mut radiance = Rgb::ZERO;
        let mut throughput = Rgb::ONE;
        // Set at each vertex for the next segment's MIS of an emitter hit by BSDF sampling.
        let mut previous_point = ray.origin;
        let mut previous_pdf_w = 0.0;
        let mut previous_delta = true; // the camera: nothing else could have sampled this
        let mut hit = first;

        for depth in 1..=self.max_depth {
            let Some(surface) = hit else {
                if let Some((index, env)) = scene.lights.environment_light() {
                    let light_pdf = scene.lights.selection_pmf(index) * env.pdf_incident_w();
                    let weight =
                        if previous_delta { 1.0 } else { balance(previous_pdf_w, light_pdf) };
                    if self.keeps(depth) {
                        radiance += throughput * env.radiance * weight;
                    }
                }
                break;
            };
            let wo = -ray.direction;

            if let Some(light) = surface.light {
                let emitted = scene.emitted(&surface, wo);
                if emitted != Rgb::ZERO {
                    let weight = if previous_delta {
                        1.0
                    } else {
                        let light_pdf =
                            scene.light_pdf_incident_w(light, previous_point, surface.point);
                        balance(previous_pdf_w, light_pdf)
                    };
                    if self.keeps(depth) {
                        radiance += throughput * emitted * weight;
                    }
                }
            }
            if depth == self.max_depth {
                break;
            }

            let material = &scene.materials[surface.material as usize];
            let bsdf =
                Bsdf::new(material, surface.shading_normal, surface.geometric_normal).with_wo(wo);

            if !bsdf.is_delta() {
                let direct = self.next_event(scene, &surface, &bsdf, sampler, rays);
                if self.keeps(depth + 1) {
                    radiance += throughput * direct;
                }
            }

            let u_lobe = sampler.next_f32();
            let Some(sample) = bsdf.sample(u_lobe, sampler.next_2d(), TransportMode::Radiance)
            else {
                break;
            };
            let cos = sample.wi.dot(surface.shading_normal).abs();
            if sample.pdf_w_fwd <= 0.0 {
                break;
            }
            let weight = sample.f * (cos / sample.pdf_w_fwd);
            throughput *= weight;
            let Some(survive) = russian_roulette(depth, weight / sample.radiance_scale, sampler)
            else {
                break;
            };
            throughput /= survive;
            // The same decision as `!is_finite() || == ZERO`, in a few vector instructions
            // instead of glam's integer tests of each channel's bits.
            if !contributes(throughput) {
                break;
            }

            ray = surface.spawn(sample.wi);
            rays.bounce += 1;
            hit = scene.intersect(&ray);
            previous_point = surface.point;
            previous_pdf_w = sample.pdf_w_fwd;
            previous_delta = sample.delta;
        }
        radiance
    }

    /// One light sample from `surface`, weighted against BSDF sampling.
    fn next_event(
        &self,
        scene: &Scene,
        surface: &SurfaceHit,
        bsdf: &LocalBsdf,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
    ) -> Rgb {
        let u_light = sampler.next_f32();
        let u = sampler.next_2d();
        let Some((_, light, pmf, _)) = scene.lights.choose(u_light) else {
            return Rgb::ZERO;
        };
        // The rest is inlined once per arm, so a triangle's sample stays in registers; through
        // one `Option<LightSample>` for all lights (the other arms are calls returning it in
        // memory) it was stored to the stack and loaded back.
        match light {
            Light::Triangle(l) => match l.sample_incident(surface.point, u) {
                Some(sample) => self.light_contribution(scene, surface, bsdf, pmf, &sample, rays),
                None => Rgb::ZERO,
            },
            _ => match light.sample_incident(surface.point, u) {
                Some(sample) => self.light_contribution(scene, surface, bsdf, pmf, &sample, rays),
                None => Rgb::ZERO,
            },
        }
    }

    /// What light sample `sample`, chosen with probability `pmf`, brings to `surface`.
    #[inline(always)]
    fn light_contribution(
        &self,
        scene: &Scene,
        surface: &SurfaceHit,
        bsdf: &LocalBsdf,
        pmf: f32,
        sample: &LightSample,
        rays: &mut RayCounts,
    ) -> Rgb {
        if sample.arriving == Rgb::ZERO || sample.pdf_w <= 0.0 {
            return Rgb::ZERO;
        }
        let eval = bsdf.eval(sample.wi, TransportMode::Radiance);
        if eval.f == Rgb::ZERO {
            return Rgb::ZERO;
        }
        rays.shadow += 1;
        if scene.occluded(&surface.shadow_ray_to_light(sample)) {
            return Rgb::ZERO;
        }
        let light_pdf = pmf * sample.pdf_w;
        let weight = if sample.delta { 1.0 } else { balance(light_pdf, eval.pdf_w_fwd) };
        let cos = sample.wi.dot(surface.shading_normal).abs();
        eval.f * sample.arriving * (cos * weight / light_pdf)
    }
}
