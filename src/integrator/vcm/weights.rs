//! Each technique's balance weight, behind one interface. A technique describes its sample
//! once — the densities at the joint, the sub-paths on either side — and the pass's evaluator
//! weighs it: the constant-cost partial sums of plain VCM and BPT [tech. rep. §4], the split
//! evaluator that OVCM and VCM* use (`crate::mis::split_path`, through `split.rs`: the stored
//! sub-paths, no assembly), or the general full-path evaluator (`crate::mis::full_path`,
//! through [`GeneralPath`]) that vcm-corr, ovcm-corr and `--general-mis` use. A further evaluator is one more
//! arm in each function here; the techniques themselves do not change.

use super::*;

/// A view sub-path that ended on a surface light (t = 0): the light's selection probability
/// and its emission densities at the point hit.
pub(super) struct EmitterHit {
    pub(super) pick: f32,
    /// Density of the point, per area.
    pub(super) pdf_pos: f32,
    /// Density of emitting towards the view sub-path, per solid angle.
    pub(super) pdf_dir: f32,
    /// Density of next-event estimation picking the point, per area, with `pick`.
    pub(super) direct_pdf_a: f32,
}

impl VcmPass<'_> {
    /// Whether the general full-path evaluator weighs this pass's techniques.
    pub(super) fn general(&self) -> bool {
        self.engine.settings.weighting.walks_sub_paths()
    }

    /// t = 0 on a surface light [tech. rep. (42)-(43)].
    pub(super) fn emitter_hit_weight(
        &self,
        at: &ViewVertex,
        hit: &EmitterHit,
        scratch: &mut GeneralPath,
    ) -> f32 {
        if let Some(split) = self.split() {
            return split.emitter_hit(at.view, hit);
        }
        if self.general() {
            scratch.emitter_hit(at.view, hit.pick, hit.pdf_pos, hit.pdf_dir);
            return scratch.weight(self, Technique::Connection { s: at.view.len() });
        }
        let emission_pdf_w = hit.pick * hit.pdf_pos * hit.pdf_dir;
        profile::time(Kind::Mis, || {
            vcm_sums::emitter_hit_weight(&at.state.sums, hit.direct_pdf_a, emission_pdf_w)
        })
    }

    /// t = 0 on the environment, seen by `escaped`, the ray that left the last view vertex
    /// (before any hit updated the partial sums); `None` if the ray misses the environment's
    /// emission disk, which no light sub-path can then have started on.
    pub(super) fn environment_weight(
        &self,
        state: &SubPath,
        view: &[SubPathDensities],
        escaped: &Ray,
        light_index: usize,
        scratch: &mut GeneralPath,
    ) -> Option<f32> {
        let lights = &self.scene.lights;
        let light = &lights.lights[light_index];
        let Light::Environment(env) = light else { return None };
        let pick = lights.selection_pmf(light_index);
        let (pdf_pos, pdf_dir) = env.pdf_emission();
        if self.general() {
            let disk = light.emission_disk_distance(escaped.origin, escaped.direction)?;
            let end =
                DistantEnd { pick, pdf_pos, pdf_dir, disk_distance: disk, delta_direction: false };
            if let Some(split) = self.split() {
                return Some(split.distant_hit(view, &end, state.pending_pdf_w, state.pending_cos));
            }
            scratch.distant_hit(view, &end, state.pending_pdf_w, state.pending_cos);
            return Some(scratch.weight(self, Technique::Connection { s: view.len() + 1 }));
        }
        let direct_pdf_w = pick * env.pdf_incident_w();
        let emission_pdf_w = pick * pdf_pos * pdf_dir;
        Some(profile::time(Kind::Mis, || {
            vcm_sums::emitter_hit_weight(&state.sums, direct_pdf_w, emission_pdf_w)
        }))
    }

    /// t = 1: next-event estimation from `at` towards light sample `ls` of `light` (chosen
    /// with probability `pick`) [tech. rep. (44)-(45)]. `bsdf_fwd_w` is 0 for delta lights.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn next_event_weight(
        &self,
        at: &ViewVertex,
        ls: &LightSample,
        light: &Light,
        pick: f32,
        cos_to_light: f32,
        bsdf_fwd_w: f32,
        bsdf_rev_w: f32,
        scratch: &mut GeneralPath,
    ) -> f32 {
        if self.general() {
            let end = light.emission_disk_distance(at.surface.point, ls.wi).map(|disk_distance| {
                DistantEnd {
                    pick,
                    pdf_pos: ls.emission_pdf_a,
                    pdf_dir: ls.emission_pdf_w,
                    disk_distance,
                    delta_direction: ls.delta,
                }
            });
            let (fwd, rev) = (bsdf_fwd_w, bsdf_rev_w);
            if let Some(split) = self.split() {
                return match &end {
                    Some(end) => split.distant_next_event(at.view, end, cos_to_light, fwd, rev),
                    None => split.next_event(at.view, ls, light, pick, cos_to_light, fwd, rev),
                };
            }
            match &end {
                Some(end) => scratch.distant_next_event(at.view, end, cos_to_light, fwd, rev),
                None => scratch.next_event(at.view, ls, light, pick, cos_to_light, fwd, rev),
            }
            return scratch.weight(self, Technique::Connection { s: at.view.len() });
        }
        // A point light's position is a delta: its "solid-angle density" for the ratio of
        // emission to direct sampling is d² (the area density 1 converted at distance d).
        let direct_pdf_w =
            if matches!(light, Light::Point(_)) { ls.distance * ls.distance } else { ls.pdf_w };
        profile::time(Kind::Mis, || {
            vcm_sums::next_event_weight(
                &self.k.mis,
                &at.state.sums,
                pick,
                direct_pdf_w,
                ls.emission_pdf_a * ls.emission_pdf_w,
                cos_to_light,
                ls.cos_at_light,
                bsdf_fwd_w,
                bsdf_rev_w,
            )
        })
    }

    /// 2 ≤ s: `at` joined to the light vertex `joined` along `link` [tech. rep. (40)-(41)].
    pub(super) fn connection_weight(
        &self,
        at: &ViewVertex,
        joined: &LightEnd,
        link: &Link,
        scratch: &mut GeneralPath,
    ) -> f32 {
        let (path, info) = (joined.path, joined.info);
        if let Some(split) = self.split() {
            return split.connection(at.view, path, info, link);
        }
        if self.general() {
            scratch.connection(at.view, path, info, link);
            return scratch.weight(self, Technique::Connection { s: at.view.len() });
        }
        profile::time(Kind::Mis, || {
            vcm_sums::connection_weight(
                &self.k.mis,
                &at.state.sums,
                &joined.vertex.sums,
                link.camera_fwd_a,
                link.light_fwd_a,
                link.camera_rev_w,
                link.light_rev_w,
            )
        })
    }

    /// s = 1: the light vertex `joined` connected to the camera, which picks it with
    /// `camera_pdf_a` per area (per pixel: `pixel_pdf_w` per solid angle) at `distance`;
    /// `light_rev_w` is the vertex's density of its own predecessor [tech. rep. (46)-(47)].
    pub(super) fn light_tracing_weight(
        &self,
        joined: &LightEnd,
        camera_pdf_a: f32,
        pixel_pdf_w: f32,
        distance: f32,
        light_rev_w: f32,
        scratch: &mut GeneralPath,
    ) -> f32 {
        let (path, info) = (joined.path, joined.info);
        if let Some(split) = self.split() {
            return split.light_tracing(
                path,
                info,
                camera_pdf_a,
                pixel_pdf_w,
                distance,
                light_rev_w,
            );
        }
        if self.general() {
            scratch.light_tracing(path, info, camera_pdf_a, pixel_pdf_w, distance, light_rev_w);
            return scratch.weight(self, Technique::Connection { s: 1 });
        }
        profile::time(Kind::Mis, || {
            let sums = &joined.vertex.sums;
            vcm_sums::camera_connection_weight(&self.k.mis, sums, camera_pdf_a, light_rev_w)
        })
    }

    /// A merge of `at` with `photon`; `camera_fwd_w` is `at`'s density of the photon's
    /// incoming direction, `camera_rev_w` of its own predecessor [tech. rep. (37)-(39)].
    pub(super) fn merge_weight(
        &self,
        at: &ViewVertex,
        photon: VertexRef,
        camera_fwd_w: f32,
        camera_rev_w: f32,
        scratch: &mut GeneralPath,
    ) -> f32 {
        if self.general() {
            // Only these evaluators look up the photon's sub-path.
            let LightEnd { path, info, .. } = self.photon(photon);
            if let Some(split) = self.split() {
                return split.merge(at.view, path, info, camera_fwd_w, camera_rev_w);
            }
            scratch.merge(at.view, path, info, camera_fwd_w, camera_rev_w);
            return scratch.weight(self, Technique::Merge { i: at.view.len() - 1 });
        }
        profile::time(Kind::Mis, || {
            vcm_sums::merge_weight(
                &self.k.mis,
                &at.state.sums,
                &self.vertex(photon).sums,
                camera_fwd_w,
                camera_rev_w,
            )
        })
    }
}
