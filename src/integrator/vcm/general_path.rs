//! The general full-path evaluator (`crate::mis::full_path`) as the engine's weights:
//! assembles the full path of each technique's sample from the stored sub-paths and weighs it
//! under the iteration's reuse rule. The reference the other evaluators are tested against,
//! and the evaluator of the rules only it can weigh (the correlation-aware ones).

use super::light_path::LightChunk;
use super::photon_in;
use super::record::Densities;
use super::vertex::{toward_source_area, LightEnd, LightPathInfo};
use super::view_path::ViewVertex;
use super::weights::{
    CameraLink, DistantEnd, EmitterHit, EnvironmentHit, Link, MergeSample, NextEvent, Weights,
};
use super::{IterationConstants, Vcm, VertexRef};
use crate::mis::full_path::{FullPath, FullVertex, Technique, TechniqueSet};
use crate::mis::reuse::IterationReuse;
use crate::mis::sub_path::SubPathDensities;
use crate::timing::{self as profile, Kind};
use std::cell::RefCell;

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

    /// t = 1: next-event estimation from the last view vertex to a light at a finite distance.
    pub(super) fn next_event(&mut self, view: &[SubPathDensities], sample: &NextEvent) {
        let (ls, pick) = (sample.ls, sample.pick);
        let (bsdf_fwd_w, bsdf_rev_w) = (sample.bsdf_fwd_w, sample.bsdf_rev_w);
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
        self.set_light_side(k - 1, ls.emission_pdf_w, sample.cos_to_light, d);
        let here = view[k - 1];
        self.set_light_side(k - 2, bsdf_rev_w, here.cos_prev, here.distance_prev);
        let surface = sample.on_surface();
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
        camera: &CameraLink,
    ) {
        let CameraLink { camera_pdf_a, pixel_pdf_w, distance, light_rev_w, .. } = *camera;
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

    /// The balance weight of `technique` on the assembled path, merges counted by `reuse`
    /// among the techniques of `set`.
    fn weight(&mut self, reuse: &IterationReuse, set: &TechniqueSet, technique: Technique) -> f32 {
        profile::time(Kind::Mis, || {
            let counts = reuse.full_path(&self.path, &mut self.reuse, &mut self.ratios);
            let setup = reuse.setup();
            self.path.balance_weight_with(technique, set, &setup, counts, &mut self.scratch) as f32
        })
    }

    /// n_i under `reuse` at every vertex of the assembled path, into `self.reuse`.
    pub(super) fn reuse_factors(&mut self, reuse: &IterationReuse) {
        reuse.factors(&self.path, &mut self.reuse, &mut self.ratios);
    }
}

/// The full-path evaluator of one iteration.
pub(super) struct FullPathWeights {
    reuse: IterationReuse,
    set: TechniqueSet,
}

thread_local! {
    /// The full-path evaluator's per-thread buffers for view sub-paths and assembled paths.
    static BUFFERS: RefCell<(Vec<SubPathDensities>, GeneralPath)> =
        RefCell::new((Vec::new(), GeneralPath::default()));
}

impl Weights for FullPathWeights {
    type Recorder = Densities;
    type Kept = Densities;
    type Scratch = GeneralPath;
    const KEEPS_DENSITIES: bool = true;
    type Photon = VertexRef;

    fn photon(&self, _: &LightChunk, r: VertexRef) -> VertexRef {
        r
    }

    fn for_pass(engine: &Vcm, k: &IterationConstants) -> FullPathWeights {
        FullPathWeights { reuse: k.reuse, set: engine.techniques }
    }

    fn recorder(&self) -> &Densities {
        &Densities
    }

    fn kept(&self) -> &Densities {
        &Densities
    }

    fn with_buffers<R>(f: impl FnOnce(&mut Vec<SubPathDensities>, &mut GeneralPath) -> R) -> R {
        BUFFERS.with(|buffers| match buffers.try_borrow_mut() {
            Ok(mut buffers) => {
                let (view, path) = &mut *buffers;
                f(view, path)
            }
            // Re-entered on this thread (a probe inside a render): buffers of its own.
            Err(_) => f(&mut Vec::new(), &mut GeneralPath::default()),
        })
    }

    fn emitter_hit(&self, at: &ViewVertex, hit: &EmitterHit, path: &mut GeneralPath) -> f32 {
        path.emitter_hit(at.view, hit.pick, hit.pdf_pos, hit.pdf_dir);
        path.weight(&self.reuse, &self.set, Technique::Connection { s: at.view.len() })
    }

    fn environment(&self, hit: &EnvironmentHit, path: &mut GeneralPath) -> Option<f32> {
        let (state, view) = (hit.state, hit.view);
        let end = hit.distant_end()?;
        path.distant_hit(view, &end, state.pending_pdf_w, state.pending_cos);
        Some(path.weight(&self.reuse, &self.set, Technique::Connection { s: view.len() + 1 }))
    }

    fn next_event(&self, at: &ViewVertex, sample: &NextEvent, path: &mut GeneralPath) -> f32 {
        let (fwd, rev) = (sample.bsdf_fwd_w, sample.bsdf_rev_w);
        match sample.distant_end() {
            Some(end) => path.distant_next_event(at.view, &end, sample.cos_to_light, fwd, rev),
            None => path.next_event(at.view, sample),
        }
        path.weight(&self.reuse, &self.set, Technique::Connection { s: at.view.len() })
    }

    fn connection(&self, at: &ViewVertex, link: &Link, path: &mut GeneralPath) -> f32 {
        let joined = &link.joined;
        path.connection(at.view, joined.path, joined.info, link);
        path.weight(&self.reuse, &self.set, Technique::Connection { s: at.view.len() })
    }

    fn light_tracing(&self, camera: &CameraLink, path: &mut GeneralPath) -> f32 {
        let joined = &camera.joined;
        path.light_tracing(joined.path, joined.info, camera);
        path.weight(&self.reuse, &self.set, Technique::Connection { s: 1 })
    }

    fn merge(
        &self,
        at: &ViewVertex,
        merge: &MergeSample<VertexRef>,
        path: &mut GeneralPath,
    ) -> f32 {
        let (camera_fwd_w, camera_rev_w) = (merge.camera_fwd_w, merge.camera_rev_w);
        let LightEnd { path: light, info, .. } = photon_in(merge.chunks, *merge.photon);
        path.merge(at.view, light, info, camera_fwd_w, camera_rev_w);
        path.weight(&self.reuse, &self.set, Technique::Merge { i: at.view.len() - 1 })
    }
}
