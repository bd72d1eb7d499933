//! Plain VCM's and BPT's weights from the constant-cost recursive partial sums carried on each
//! sub-path vertex (`crate::mis::vcm_sums`, [tech. rep. §4]): every merge counts nΦ, and each
//! technique's weight reads only the two vertices it joins. Nothing is kept of the sub-paths.

use super::record::{Densities, NoRecord};

use super::light_path::LightChunk;
use super::view_path::ViewVertex;
use super::weights::{
    CameraLink, EmitterHit, EnvironmentHit, Link, MergeSample, NextEvent, Weights,
};
use super::{Arrival, Buffers, IterationConstants, Photon, PhotonBuffers, Vcm, VertexRef};
use crate::light::Light;
use crate::mis::sub_path::SubPathDensities;
use crate::mis::vcm_sums::{self, PartialSums, VcmWeights};
use crate::timing::{self as profile, Kind};

/// The partial-sum evaluator of one iteration.
pub(super) struct PartialSumWeights {
    mis: VcmWeights,
}

/// A photon of the partial-sum evaluator: the light vertex, what every merge reads of it,
/// and its partial sums, which are all its merges' weights read. Kept in the tree's order, a
/// merge disc's photons are read one after another and their light vertices not at all.
#[derive(Debug, Clone, Copy)]
pub(super) struct SumsPhoton {
    vertex: VertexRef,
    arrival: Arrival,
    sums: PartialSums,
}

impl Photon for SumsPhoton {
    fn vertex(&self) -> VertexRef {
        self.vertex
    }

    fn arrival(&self, _: &[LightChunk]) -> Arrival {
        self.arrival
    }

    fn buffers(buffers: &mut Buffers) -> &mut PhotonBuffers<Self> {
        &mut buffers.sums_photons
    }
}

impl Weights for PartialSumWeights {
    type Recorder = NoRecord;
    type Kept = Densities;
    type Scratch = ();
    const KEEPS_DENSITIES: bool = false;
    type Photon = SumsPhoton;

    fn photon(&self, chunk: &LightChunk, vertex: VertexRef) -> SumsPhoton {
        let v = &chunk.vertices[vertex.index as usize];
        SumsPhoton { vertex, arrival: Arrival::of(v), sums: v.sums }
    }

    fn for_pass(_: &Vcm, k: &IterationConstants) -> PartialSumWeights {
        PartialSumWeights { mis: k.mis }
    }

    fn recorder(&self) -> &NoRecord {
        &NoRecord
    }

    fn kept(&self) -> &Densities {
        &Densities
    }

    fn with_buffers<R>(f: impl FnOnce(&mut Vec<SubPathDensities>, &mut ()) -> R) -> R {
        f(&mut Vec::new(), &mut ())
    }

    fn emitter_hit(&self, at: &ViewVertex, hit: &EmitterHit, _: &mut ()) -> f32 {
        let emission_pdf_w = hit.pick * hit.pdf_pos * hit.pdf_dir;
        profile::time(Kind::Mis, || {
            vcm_sums::emitter_hit_weight(&at.state.sums, hit.direct_pdf_a, emission_pdf_w)
        })
    }

    fn environment(&self, hit: &EnvironmentHit, _: &mut ()) -> Option<f32> {
        let state = hit.state;
        let direct_pdf_w = hit.pick * hit.env.pdf_incident_w();
        let emission_pdf_w = hit.pick * hit.pdf_pos * hit.pdf_dir;
        Some(profile::time(Kind::Mis, || {
            vcm_sums::emitter_hit_weight(&state.sums, direct_pdf_w, emission_pdf_w)
        }))
    }

    fn next_event(&self, at: &ViewVertex, sample: &NextEvent, _: &mut ()) -> f32 {
        let ls = sample.ls;
        // A point light's position is a delta: its "solid-angle density" for the ratio of
        // emission to direct sampling is d² (the area density 1 converted at distance d).
        let direct_pdf_w = if matches!(sample.light, Light::Point(_)) {
            ls.distance * ls.distance
        } else {
            ls.pdf_w
        };
        profile::time(Kind::Mis, || {
            vcm_sums::next_event_weight(
                &self.mis,
                &at.state.sums,
                sample.pick,
                direct_pdf_w,
                ls.emission_pdf_a * ls.emission_pdf_w,
                sample.cos_to_light,
                ls.cos_at_light,
                sample.bsdf_fwd_w,
                sample.bsdf_rev_w,
            )
        })
    }

    // The weights below read their arguments out of the technique's description first and
    // time a `move` closure of those values: a closure borrowing the description would have
    // the caller build it in memory (the cold timed path takes the closure's address), where
    // a connection's `Link` or a splat's `CameraLink` was stored field by field per call.
    fn connection(&self, at: &ViewVertex, link: &Link, _: &mut ()) -> f32 {
        let (mis, view, light) = (&self.mis, &at.state.sums, &link.joined.vertex.sums);
        let (camera_fwd_a, light_fwd_a) = (link.camera_fwd_a, link.light_fwd_a);
        let (camera_rev_w, light_rev_w) = (link.camera_rev_w, link.light_rev_w);
        profile::time(Kind::Mis, move || {
            vcm_sums::connection_weight(
                mis,
                view,
                light,
                camera_fwd_a,
                light_fwd_a,
                camera_rev_w,
                light_rev_w,
            )
        })
    }

    fn light_tracing(&self, camera: &CameraLink, _: &mut ()) -> f32 {
        let (mis, sums) = (&self.mis, &camera.joined.vertex.sums);
        let (camera_pdf_a, light_rev_w) = (camera.camera_pdf_a, camera.light_rev_w);
        profile::time(Kind::Mis, move || {
            vcm_sums::camera_connection_weight(mis, sums, camera_pdf_a, light_rev_w)
        })
    }

    fn merge(&self, at: &ViewVertex, merge: &MergeSample<SumsPhoton>, _: &mut ()) -> f32 {
        let (mis, view, light) = (&self.mis, &at.state.sums, &merge.photon.sums);
        let (camera_fwd_w, camera_rev_w) = (merge.camera_fwd_w, merge.camera_rev_w);
        profile::time(Kind::Mis, move || {
            vcm_sums::merge_weight(mis, view, light, camera_fwd_w, camera_rev_w)
        })
    }
}
