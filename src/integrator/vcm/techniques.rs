//! The techniques evaluated at a view vertex: emitter hits (t = 0), next-event estimation
//! (t = 1), connections to the pixel's light sub-path, and merges with nearby photons.

use super::shadow_batch::ShadowBatch;
use super::vertex::{LightBsdfs, LightEnd, SubPath};
use super::view_path::ViewVertex;
use super::weights::{EmitterHit, EnvironmentHit, Link, MergeSample, NextEvent, Weights};
use super::Photon;
use super::{is_positive, RayCounts, VcmPass};
use crate::embree::Ray;
use crate::light::{Light, LightSample};
use crate::material::TransportMode;
use crate::mis::sub_path::SubPathDensities;
use crate::sampling::Sampler;
use crate::spectrum::{all_finite, contributes, Rgb};
use crate::timing::{self as profile, Kind};

impl<W: Weights> VcmPass<'_, W> {
    /// An emitter hit by the view sub-path (t = 0) [tech. rep. (42)-(43)].
    pub(super) fn emitter_radiance(
        &self,
        at: &ViewVertex,
        light: u32,
        scratch: &mut W::Scratch,
    ) -> Rgb {
        let (state, surface) = (at.state, at.surface);
        let radiance = self.scene.emitted(surface, at.wo);
        if radiance == Rgb::ZERO || state.path_length == 1 {
            return radiance;
        }
        // Merging alone cannot sample purely specular view paths: they keep the light, and
        // every other path is left to merging.
        if self.engine.use_vm && !self.engine.use_vc {
            return if state.specular { radiance } else { Rgb::ZERO };
        }
        let lights = &self.scene.lights;
        let pick = lights.selection_pmf(light as usize);
        let l = &lights.lights[light as usize];
        let (pdf_pos, pdf_dir) = l.pdf_emission(at.wo, surface.geometric_normal);
        let hit = EmitterHit { pick, pdf_pos, pdf_dir, direct_pdf_a: pick * l.pdf_direct() };
        radiance * self.weights.emitter_hit(at, &hit, scratch)
    }

    /// The environment seen by an escaping view ray [tech. rep. (42)-(43)], called before the
    /// (absent) hit updates the partial sums: distant lights use solid-angle densities.
    pub(super) fn environment_radiance(
        &self,
        state: &SubPath,
        escaped: &Ray,
        view: &[SubPathDensities],
        scratch: &mut W::Scratch,
    ) -> Rgb {
        let lights = &self.scene.lights;
        let Some((index, env)) = lights.environment_light() else { return Rgb::ZERO };
        if state.path_length == 1 {
            return env.radiance;
        }
        if self.engine.use_vm && !self.engine.use_vc {
            return if state.specular { env.radiance } else { Rgb::ZERO };
        }
        let light = &lights.lights[index];
        let (pdf_pos, pdf_dir) = env.pdf_emission();
        let pick = lights.selection_pmf(index);
        let hit = EnvironmentHit { state, view, light, env, pick, pdf_pos, pdf_dir, escaped };
        let weight = self.weights.environment(&hit, scratch);
        weight.map_or(Rgb::ZERO, |w| env.radiance * w)
    }

    /// Next-event estimation (t = 1) [tech. rep. (44)-(45)].
    pub(super) fn next_event(
        &self,
        at: &ViewVertex,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
        scratch: &mut W::Scratch,
    ) -> Rgb {
        let (state, surface) = (at.state, at.surface);
        let u_pick = sampler.next_f32();
        let u = sampler.next_2d();
        if state.path_length + 1 > self.engine.settings.max_depth {
            return Rgb::ZERO;
        }
        let Some((_, light, pick, _)) = self.scene.lights.choose(u_pick) else { return Rgb::ZERO };
        // The rest is inlined once per arm, so a triangle's sample stays in registers; through
        // one `Option<LightSample>` for all lights (the other arms are calls returning it in
        // memory) it was stored to the stack and loaded back.
        match light {
            Light::Triangle(l) => match l.sample_incident(surface.point, u) {
                Some(ls) => self.light_contribution(at, light, pick, &ls, rays, scratch),
                None => Rgb::ZERO,
            },
            _ => match light.sample_incident(surface.point, u) {
                Some(ls) => self.light_contribution(at, light, pick, &ls, rays, scratch),
                None => Rgb::ZERO,
            },
        }
    }

    /// What light sample `ls` of `light`, chosen with probability `pick`, brings to view
    /// vertex `at`, weighted.
    #[inline(always)]
    fn light_contribution(
        &self,
        at: &ViewVertex,
        light: &Light,
        pick: f32,
        ls: &LightSample,
        rays: &mut RayCounts,
        scratch: &mut W::Scratch,
    ) -> Rgb {
        let surface = at.surface;
        if ls.arriving == Rgb::ZERO || !is_positive(ls.pdf_w) {
            return Rgb::ZERO;
        }
        let eval = at.bsdf.eval(ls.wi, TransportMode::Radiance);
        if eval.f == Rgb::ZERO {
            return Rgb::ZERO;
        }
        let cos_to_light = ls.wi.dot(surface.shading_normal).abs();
        let bsdf_fwd_w = if ls.delta { 0.0 } else { eval.pdf_w_fwd };
        // Visibility first: the general heuristics' weights cost more than a shadow ray.
        rays.shadow += 1;
        if self.scene.occluded(&surface.shadow_ray_to_light(ls)) {
            return Rgb::ZERO;
        }
        let sample = NextEvent {
            ls,
            light,
            point: surface.point,
            pick,
            cos_to_light,
            bsdf_fwd_w,
            bsdf_rev_w: eval.pdf_w_rev,
        };
        let weight = self.weights.next_event(at, &sample, scratch);
        eval.f * ls.arriving * (weight * cos_to_light / (pick * ls.pdf_w))
    }

    /// Connections to the vertices of this pixel's light sub-path [tech. rep. (40)-(41)].
    pub(super) fn connect<'s>(
        &'s self,
        at: &ViewVertex,
        light_path: usize,
        light_bsdfs: &mut LightBsdfs<'s>,
        rays: &mut RayCounts,
        scratch: &mut W::Scratch,
    ) -> Rgb {
        let (state, surface) = (at.state, at.surface);
        let Some((chunk, info)) = self.light_path(light_path) else { return Rgb::ZERO };
        let path = &chunk.vertices[info.start as usize..info.end as usize];
        let mut sum = Rgb::ZERO;
        let settings = &self.engine.settings;
        // Read once per view vertex, not per light vertex: the longest light sub-path this
        // vertex can join (none: no light vertex can), and whether a technique filter is set.
        let Some(max_light_length) = settings.max_depth.checked_sub(state.path_length + 1) else {
            return Rgb::ZERO;
        };
        let mut batch = settings.connection_packets.then(ShadowBatch::default);
        let filtered = settings.technique.is_some() || settings.path_length.is_some();
        for (i, v) in path.iter().enumerate() {
            // Vertices are stored in order of path length.
            if v.path_length > max_light_length {
                break;
            }
            if filtered && !self.keeps(state.path_length + 1, v.path_length + 1) {
                continue;
            }
            let to_light = v.position - surface.point;
            let d2 = to_light.length_squared();
            if !is_positive(d2) {
                continue;
            }
            let distance = d2.sqrt();
            let dir = to_light / distance;
            let camera_eval = at.bsdf.eval(dir, TransportMode::Radiance);
            if camera_eval.f == Rgb::ZERO {
                continue;
            }
            let light_eval = light_bsdfs.eval(i, -dir, || self.light_bsdf(v));
            if light_eval.f == Rgb::ZERO {
                continue;
            }
            let cos_camera = dir.dot(surface.shading_normal).abs();
            let cos_light = dir.dot(v.shading_normal).abs();
            let geometry = cos_camera * cos_light / d2;
            let camera_pdf_a = camera_eval.pdf_w_fwd * cos_light / d2;
            let light_pdf_a = light_eval.pdf_w_fwd * cos_camera / d2;
            let unweighted = camera_eval.f * light_eval.f * v.throughput * geometry;
            if !contributes(unweighted) {
                continue;
            }
            let shadow = surface.shadow_ray_to(v.position, Some(v.geometric_normal));
            rays.shadow += 1;
            // Visibility before the weight (the general heuristics' weights cost more than a
            // shadow ray), except for packets, which trace the whole batch at the end.
            if batch.is_none() && self.scene.occluded(&shadow) {
                continue;
            }
            // The constant-cost weights read the light vertex's partial sums alone (its
            // sub-path's densities and prepared side are for the evaluators that keep them):
            // no look-up into the chunk's side stores.
            let joined = if W::KEEPS_DENSITIES {
                chunk.end(info, info.start as usize + i)
            } else {
                LightEnd { vertex: v, path: &[], info, prepared: None }
            };
            let link = Link {
                joined,
                distance,
                camera_fwd_w: camera_eval.pdf_w_fwd,
                camera_fwd_a: camera_pdf_a,
                camera_rev_w: camera_eval.pdf_w_rev,
                light_fwd_w: light_eval.pdf_w_fwd,
                light_fwd_a: light_pdf_a,
                light_rev_w: light_eval.pdf_w_rev,
            };
            let weight = self.weights.connection(at, &link, scratch);
            let contribution = unweighted * weight;
            if !all_finite(contribution) {
                continue;
            }
            match batch.as_mut() {
                Some(batch) => batch.push(shadow, contribution, self.scene),
                None => sum += contribution,
            }
        }
        sum + batch.map_or(Rgb::ZERO, |b| b.finish(self.scene))
    }

    /// Merges with the photons within the radius [tech. rep. (37)-(39)].
    ///
    /// Most queries find no photon (smallvcm-1: 970 merges in 25 485 queries), so the query's
    /// set-up is what a merge costs: the gathering closure captures four references and reads
    /// the settings it needs per photon, not per query.
    pub(super) fn merge(&self, at: &ViewVertex, scratch: &mut W::Scratch) -> Rgb {
        let Some(photons) = &self.photons else { return Rgb::ZERO };
        let mut sum = Rgb::ZERO;
        profile::time(Kind::PhotonQuery, || {
            photons.for_each_within(at.surface.point, self.k.radius, |photon| {
                self.merge_photon(at, photon, scratch, &mut sum)
            })
        });
        sum * self.k.vm_normalization
    }

    /// One photon of [`Self::merge`]: adds its weighted contribution to `sum`.
    #[inline]
    fn merge_photon(
        &self,
        at: &ViewVertex,
        photon: &W::Photon,
        scratch: &mut W::Scratch,
        sum: &mut Rgb,
    ) {
        let v = photon.arrival(&self.chunks);
        let length = v.path_length + at.state.path_length;
        let settings = &self.engine.settings;
        if length > settings.max_depth || settings.path_length.is_some_and(|l| l != length) {
            return;
        }
        let eval = at.bsdf.eval(v.wo, TransportMode::Radiance);
        if eval.f == Rgb::ZERO {
            return;
        }
        let weight = if self.engine.ppm {
            1.0
        } else {
            let merge = MergeSample {
                chunks: &self.chunks,
                photon,
                camera_fwd_w: eval.pdf_w_fwd,
                camera_rev_w: eval.pdf_w_rev,
            };
            self.weights.merge(at, &merge, scratch)
        };
        *sum += eval.f * v.throughput * weight;
    }
}
