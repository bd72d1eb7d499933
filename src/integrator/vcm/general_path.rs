//! The adapter from the engine's sub-paths to the general full-path evaluator
//! (`crate::mis::full_path`): assembles the full path of each technique's sample.

use super::*;

/// The densities of a connection segment, both ways.
pub(super) struct Link {
    pub(super) distance: f32,
    /// The view vertex's density of the direction to the light vertex (solid angle, area).
    pub(super) camera_fwd_w: f32,
    pub(super) camera_fwd_a: f32,
    /// The view vertex's density of its own predecessor, given the connection direction.
    pub(super) camera_rev_w: f32,
    pub(super) light_fwd_w: f32,
    pub(super) light_fwd_a: f32,
    pub(super) light_rev_w: f32,
}

/// A full path assembled for the general evaluator, with its buffers (reused along a path).
#[derive(Default)]
pub(super) struct GeneralPath {
    pub(super) path: FullPath,
    pub(super) reuse: Vec<f64>,
    pub(super) scratch: Vec<f64>,
    /// ovcm-corr's correlation ratios ρ_i, beside OVCM's factors in `reuse`.
    pub(super) ratios: Vec<f64>,
}

impl GeneralPath {
    /// x_0 … from the view sub-path's densities.
    pub(super) fn start_view(&mut self, view: &[SubPathDensities]) {
        self.path.vertices.clear();
        self.path.vertices.extend(view.iter().map(SubPathDensities::as_camera_vertex));
    }

    /// Appends a light sub-path, `light` running from its source to the vertex joined to the
    /// view side; the joined vertex's distance to its full-path predecessor is set later.
    pub(super) fn append_light(&mut self, light: &[SubPathDensities], info: &LightPathInfo) {
        for m in (0..light.len()).rev() {
            let distance = light.get(m + 1).map_or(0.0, |next| next.distance_prev);
            self.path.vertices.push(light[m].as_light_vertex(distance));
        }
        self.set_light(info.light_area, info.selection, info.hittable, info.at_infinity);
    }

    /// The light source's properties: its area (the light footprint's start), selection
    /// probability, whether view sub-paths can hit it, whether it is a distant light's disk.
    pub(super) fn set_light(&mut self, area: f32, selection: f32, hittable: bool, distant: bool) {
        self.path.light_area = area;
        self.path.light_selection = selection;
        self.path.light_hittable = hittable;
        self.path.light_at_infinity = distant;
    }

    /// Sets vertex `i`'s light-side density from a solid-angle density at its successor:
    /// converted with the cosine and distance recorded on vertex `i + 1` of the view side.
    pub(super) fn set_light_side(&mut self, i: usize, pdf_w: f32, cos: f32, distance: f32) {
        if i == 0 {
            return; // the pinhole cannot be sampled from the light
        }
        let v = &mut self.path.vertices[i];
        v.pdf_light_w = pdf_w;
        v.pdf_light_a = (pdf_w * cos / (distance * distance)) as f64;
    }

    pub(super) fn set_camera_side(&mut self, i: usize, pdf_w: f32, pdf_a: f32) {
        let v = &mut self.path.vertices[i];
        v.pdf_camera_w = pdf_w;
        v.pdf_camera_a = pdf_a as f64;
    }

    /// t = 0: the view sub-path `view` (x_0 … x_k) ended on a light.
    pub(super) fn emitter_hit(
        &mut self,
        view: &[SubPathDensities],
        pick: f32,
        pdf_pos: f32,
        pdf_dir: f32,
    ) {
        self.start_view(view);
        let k = view.len() - 1;
        let last = view[k];
        let v = &mut self.path.vertices[k];
        v.pdf_light_a = (pick * pdf_pos) as f64;
        v.delta = false; // a light source point, whatever its surface's BSDF
        self.set_light_side(k - 1, pdf_dir, last.cos_prev, last.distance_prev);
        self.set_light(1.0 / pdf_pos, pick, true, false);
    }

    /// t = 1: next-event estimation from the last view vertex.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn next_event(
        &mut self,
        view: &[SubPathDensities],
        ls: &crate::light::LightSample,
        light: &Light,
        pick: f32,
        cos_to_light: f32,
        bsdf_fwd_w: f32,
        bsdf_rev_w: f32,
    ) {
        self.start_view(view);
        let k = view.len();
        let d = ls.distance;
        self.path.vertices.push(FullVertex {
            pdf_camera_a: (bsdf_fwd_w * ls.cos_at_light / (d * d)) as f64,
            pdf_light_a: (pick * ls.emission_pdf_a) as f64,
            pdf_camera_w: bsdf_fwd_w,
            pdf_light_w: 0.0,
            distance_prev: d,
            delta: false,
            photon_density: 0.0,
        });
        self.set_light_side(k - 1, ls.emission_pdf_w, cos_to_light, d);
        let here = view[k - 1];
        self.set_light_side(k - 2, bsdf_rev_w, here.cos_prev, here.distance_prev);
        let surface = matches!(light, Light::Triangle(_) | Light::Sphere(_));
        let area = if surface { 1.0 / ls.emission_pdf_a } else { 0.0 };
        self.set_light(area, pick, surface, false);
    }

    /// x_k is a distant light's direction, reached from the last view vertex x_{k−1}
    /// (the view sub-path `view`) with solid-angle density `camera_pdf_w` along a direction
    /// at cosine `cos` to x_{k−1}'s normal. Densities of a direction are per solid angle,
    /// and the light reaches x_{k−1} with its disk's density projected there (no 1/d²).
    pub(super) fn distant_end(
        &mut self,
        view: &[SubPathDensities],
        end: &DistantEnd,
        camera_pdf_w: f32,
        cos: f32,
    ) {
        self.start_view(view);
        let k = view.len();
        self.path.vertices.push(FullVertex {
            pdf_camera_a: camera_pdf_w as f64,
            pdf_light_a: (end.pick * end.pdf_dir) as f64,
            pdf_camera_w: camera_pdf_w,
            pdf_light_w: 0.0,
            distance_prev: end.disk_distance,
            delta: false,
            photon_density: 0.0,
        });
        let v = &mut self.path.vertices[k - 1];
        v.pdf_light_a = (end.pdf_pos * cos) as f64;
        // A sun's direction is a delta: an infinite density, no solid angle in the footprint.
        v.pdf_light_w = if end.delta_direction { f32::INFINITY } else { end.pdf_dir };
        self.set_light(1.0 / end.pdf_pos, end.pick, !end.delta_direction, true);
    }

    /// t = 0 on a distant light: the view sub-path `view` escaped to the environment.
    pub(super) fn distant_hit(
        &mut self,
        view: &[SubPathDensities],
        end: &DistantEnd,
        pdf_w: f32,
        cos: f32,
    ) {
        // x_{k−2}'s light-side density was set when x_{k−1} sampled the escaping direction.
        self.distant_end(view, end, pdf_w, cos);
    }

    /// t = 1 on a distant light: next-event estimation from the last view vertex.
    pub(super) fn distant_next_event(
        &mut self,
        view: &[SubPathDensities],
        end: &DistantEnd,
        cos_to_light: f32,
        bsdf_fwd_w: f32,
        bsdf_rev_w: f32,
    ) {
        self.distant_end(view, end, bsdf_fwd_w, cos_to_light);
        let k = view.len();
        let here = view[k - 1];
        self.set_light_side(k - 2, bsdf_rev_w, here.cos_prev, here.distance_prev);
    }

    /// 2 ≤ s ≤ k: the last view vertex joined to the last vertex of `light`.
    pub(super) fn connection(
        &mut self,
        view: &[SubPathDensities],
        light: &[SubPathDensities],
        info: &LightPathInfo,
        link: &Link,
    ) {
        self.start_view(view);
        self.append_light(light, info);
        let s = view.len();
        let joined = light[light.len() - 1];
        self.path.vertices[s].distance_prev = link.distance;
        self.set_camera_side(s, link.camera_fwd_w, link.camera_fwd_a);
        if light.len() >= 2 {
            let pdf_a = toward_source_area(link.light_rev_w, &joined, light.len() == 2, info);
            self.set_camera_side(s + 1, link.light_rev_w, pdf_a);
        }
        let v = &mut self.path.vertices[s - 1];
        v.pdf_light_w = link.light_fwd_w;
        v.pdf_light_a = link.light_fwd_a as f64;
        let here = view[s - 1];
        self.set_light_side(s - 2, link.camera_rev_w, here.cos_prev, here.distance_prev);
    }

    /// s = 1: the last vertex of `light` connected to the camera.
    pub(super) fn light_tracing(
        &mut self,
        light: &[SubPathDensities],
        info: &LightPathInfo,
        camera_pdf_a: f32,
        pixel_pdf_w: f32,
        distance: f32,
        light_rev_w: f32,
    ) {
        self.path.vertices.clear();
        self.path.vertices.push(FullVertex { pdf_camera_a: 1.0, ..FullVertex::default() });
        self.append_light(light, info);
        self.path.vertices[1].distance_prev = distance;
        self.set_camera_side(1, pixel_pdf_w, camera_pdf_a);
        if light.len() >= 2 {
            let joined = light[light.len() - 1];
            let pdf_a = toward_source_area(light_rev_w, &joined, light.len() == 2, info);
            self.set_camera_side(2, light_rev_w, pdf_a);
        }
    }

    /// A merge of the last view vertex with the last vertex of `light` (the photon).
    pub(super) fn merge(
        &mut self,
        view: &[SubPathDensities],
        light: &[SubPathDensities],
        info: &LightPathInfo,
        camera_fwd_w: f32,
        camera_rev_w: f32,
    ) {
        self.start_view(view);
        let i = view.len() - 1;
        let photon = light[light.len() - 1];
        // x_i is sampled by both sides: the photon's own density is x_i's light-side one.
        let v = &mut self.path.vertices[i];
        v.pdf_light_a = photon.own_a as f64;
        v.pdf_light_w = photon.own_w;
        // VCM*: the merge vertex's density is the mean of what both of its vertices see.
        v.photon_density = 0.5 * (v.photon_density + photon.photon_density);
        self.append_light(&light[..light.len() - 1], info);
        if i + 1 < self.path.vertices.len() {
            self.path.vertices[i + 1].distance_prev = photon.distance_prev;
            let pdf_a = toward_source_area(camera_fwd_w, &photon, light.len() == 2, info);
            self.set_camera_side(i + 1, camera_fwd_w, pdf_a);
        }
        let here = view[i];
        self.set_light_side(i - 1, camera_rev_w, here.cos_prev, here.distance_prev);
    }

    /// The balance weight of `technique` on the assembled path under the pass's heuristic.
    pub(super) fn weight(&mut self, pass: &VcmPass, technique: Technique) -> f32 {
        profile::time(Kind::Mis, || self.weight_untimed(pass, technique))
    }

    pub(super) fn weight_untimed(&mut self, pass: &VcmPass, technique: Technique) -> f32 {
        let setup = MergeSetup {
            merge_area: (PI * pass.k.radius * pass.k.radius) as f64,
            light_paths: pass.k.light_path_count as f64,
        };
        let reuse = match pass.engine.settings.weighting {
            // Eq. 10 inside the weight's own walk: no pass of its own.
            Weighting::Ovcm { epsilon, .. } => match pass.k.ovcm {
                Some(reuse) => Reuse::Ovcm { reuse, epsilon },
                None => Reuse::Uniform(f64::from(pass.k.light_path_count)),
            },
            Weighting::VcmStar { .. } | Weighting::VcmCorr { .. } | Weighting::OvcmCorr { .. } => {
                self.reuse_factors(pass);
                Reuse::PerVertex(&self.reuse)
            }
            Weighting::Fast | Weighting::GeneralVcm => {
                Reuse::Uniform(f64::from(pass.k.light_path_count))
            }
        };
        let set = &pass.engine.techniques;
        self.path.balance_weight_with(technique, set, &setup, reuse, &mut self.scratch) as f32
    }

    /// The pass's heuristic's reuse factor n_i at every vertex of the assembled path, into
    /// `self.reuse`.
    pub(super) fn reuse_factors(&mut self, pass: &VcmPass) {
        let n = pass.k.light_path_count;
        let k = self.path.vertices.len();
        match pass.engine.settings.weighting {
            Weighting::Ovcm { epsilon, .. } if pass.k.ovcm.is_some() => {
                if let Some(reuse) = &pass.k.ovcm {
                    self.path.ovcm_reuse(reuse, epsilon, &mut self.reuse)
                }
            }
            Weighting::VcmStar { .. } => {
                let merge_area = PI * pass.k.radius * pass.k.radius;
                self.path.vcm_star_reuse(n, merge_area, &mut self.reuse)
            }
            Weighting::VcmCorr { tan_angle } => {
                self.path.correlation_reuse(n, tan_angle, &mut self.reuse)
            }
            Weighting::OvcmCorr { c, epsilon, tan_angle } => self.path.ovcm_correlation_reuse(
                &BandedReuse::new(n, c, 0.0),
                epsilon,
                tan_angle,
                &mut self.reuse,
                &mut self.ratios,
            ),
            _ => {
                self.reuse.clear();
                self.reuse.resize(k, n as f64);
            }
        }
    }
}
