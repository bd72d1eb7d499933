//! The evaluator interface: what the engine needs from a MIS evaluator, and what each
//! technique tells it about its sample. A technique describes its sample once — the densities
//! at the joint, the sub-paths on either side — and the pass's [`Weights`] weighs it. Three
//! implementations: the constant-cost partial sums of plain VCM and BPT
//! (src/integrator/vcm/partial_sums.rs), the split evaluator of OVCM and VCM*
//! (src/integrator/vcm/split.rs, over `crate::mis::split_path`), and the general evaluator on
//! assembled full paths (src/integrator/vcm/general_path.rs, over `crate::mis::full_path`).
//! The pass is generic over it, so each is compiled into its own copy of the walks and the
//! techniques, and none of them is decided inside a walk.

use super::light_path::LightChunk;
use super::record::SubPathRecorder;
use super::vertex::{LightEnd, LightPathInfo, SubPath};
use super::view_path::ViewVertex;
use super::{IterationConstants, Photon, Vcm, VertexRef};
use crate::embree::Ray;
use crate::light::{EnvironmentLight, Light, LightSample};
use crate::mis::sub_path::SubPathDensities;
use glam::Vec3;

/// A MIS evaluator: the balance weight of each technique of the bidirectional engine, and what
/// it keeps of the sub-paths to compute them.
pub(super) trait Weights: Sized + Sync {
    /// What the evaluator keeps of each sub-path while it is traced.
    type Recorder: SubPathRecorder;
    /// A recorder that keeps the sub-paths' densities, for the `--aov` probe (which reads
    /// them whatever the evaluator): the evaluator's own if it keeps them.
    type Kept: SubPathRecorder;
    /// Working memory of one thread's weights (reused along its paths).
    type Scratch: Default;
    /// Whether [`Self::Recorder`] keeps the light vertices' densities.
    const KEEPS_DENSITIES: bool;
    /// What the photon map holds of each light vertex.
    type Photon: Photon;

    /// The photon of light vertex `r` of `chunk`.
    fn photon(&self, chunk: &LightChunk, r: VertexRef) -> Self::Photon;

    /// Prepares what merges, connections and light tracing will read of the light vertex just
    /// stored in `chunk` (the last of its vertices), of the sub-path `path` whose source's
    /// densities are at `source`. Called for each stored vertex in order along its sub-path,
    /// `chunk.path_steps` restarted with the sub-path.
    fn prepare_light_vertex(&self, _chunk: &mut LightChunk, _path: &LightPathInfo, _source: usize) {
    }

    /// Prepares what the techniques at view vertex `at` will read of its view sub-path, in
    /// `scratch`. Called at every vertex of a view sub-path, in order and delta vertices
    /// included (the preparation follows the sub-path), before the vertex's techniques.
    fn prepare_view(&self, _at: &ViewVertex, _scratch: &mut Self::Scratch) {}

    /// The evaluator of an iteration of `engine` with constants `k`.
    fn for_pass(engine: &Vcm, k: &IterationConstants) -> Self;

    fn recorder(&self) -> &Self::Recorder;

    fn kept(&self) -> &Self::Kept;

    /// Runs `f` with this thread's buffers for a view sub-path's densities and the scratch
    /// memory (no allocation per path once they have grown).
    fn with_buffers<R>(f: impl FnOnce(&mut Vec<SubPathDensities>, &mut Self::Scratch) -> R) -> R;

    /// Completes the light vertices of one chunk (`densities`, its sub-paths `paths`) once the
    /// iteration's photon densities are known (VCM*'s prefix sums read them).
    fn complete_light_paths(&self, _densities: &mut [SubPathDensities], _paths: &[LightPathInfo]) {}

    /// t = 0: the view sub-path ended on a surface light [tech. rep. (42)-(43)].
    fn emitter_hit(&self, at: &ViewVertex, hit: &EmitterHit, scratch: &mut Self::Scratch) -> f32;

    /// t = 0 on the environment; `None` if the ray misses the environment's emission disk,
    /// which no light sub-path can then have started on.
    fn environment(&self, hit: &EnvironmentHit, scratch: &mut Self::Scratch) -> Option<f32>;

    /// t = 1: next-event estimation [tech. rep. (44)-(45)].
    fn next_event(&self, at: &ViewVertex, sample: &NextEvent, scratch: &mut Self::Scratch) -> f32;

    /// 2 ≤ s: `at` joined to a light vertex along `link` [tech. rep. (40)-(41)].
    fn connection(&self, at: &ViewVertex, link: &Link, scratch: &mut Self::Scratch) -> f32;

    /// s = 1: a light vertex connected to the camera [tech. rep. (46)-(47)].
    fn light_tracing(&self, link: &CameraLink, scratch: &mut Self::Scratch) -> f32;

    /// A merge of `at` with a photon [tech. rep. (37)-(39)].
    fn merge(
        &self,
        at: &ViewVertex,
        merge: &MergeSample<Self::Photon>,
        scratch: &mut Self::Scratch,
    ) -> f32;
}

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

/// A view ray `escaped` from the last vertex of a view sub-path (`state`, its densities `view`)
/// to the environment `env` (the light `light`, chosen with `pick`).
pub(super) struct EnvironmentHit<'a> {
    pub(super) state: &'a SubPath,
    pub(super) view: &'a [SubPathDensities],
    pub(super) light: &'a Light,
    pub(super) env: &'a EnvironmentLight,
    pub(super) pick: f32,
    /// The environment's emission densities: of its disk per area, of the direction.
    pub(super) pdf_pos: f32,
    pub(super) pdf_dir: f32,
    pub(super) escaped: &'a Ray,
}

impl EnvironmentHit<'_> {
    /// The environment as the end of a full path; `None` if the ray misses its emission disk.
    pub(super) fn distant_end(&self) -> Option<DistantEnd> {
        let disk =
            self.light.emission_disk_distance(self.escaped.origin, self.escaped.direction)?;
        Some(DistantEnd {
            pick: self.pick,
            pdf_pos: self.pdf_pos,
            pdf_dir: self.pdf_dir,
            disk_distance: disk,
            delta_direction: false,
        })
    }
}

/// Next-event estimation from a view vertex at `point` towards light sample `ls` of `light`
/// (chosen with probability `pick`), at cosine `cos_to_light` to the vertex's normal; the
/// vertex's BSDF densities of the light direction (`bsdf_fwd_w`, 0 for delta lights) and of
/// its predecessor given that direction (`bsdf_rev_w`).
pub(super) struct NextEvent<'a> {
    pub(super) ls: &'a LightSample,
    pub(super) light: &'a Light,
    pub(super) point: Vec3,
    pub(super) pick: f32,
    pub(super) cos_to_light: f32,
    pub(super) bsdf_fwd_w: f32,
    pub(super) bsdf_rev_w: f32,
}

impl NextEvent<'_> {
    /// The light as the end of a full path when it is distant (its source vertex is then a
    /// direction); `None` for lights at a finite distance.
    pub(super) fn distant_end(&self) -> Option<DistantEnd> {
        let ls = self.ls;
        let disk_distance = self.light.emission_disk_distance(self.point, ls.wi)?;
        Some(DistantEnd {
            pick: self.pick,
            pdf_pos: ls.emission_pdf_a,
            pdf_dir: ls.emission_pdf_w,
            disk_distance,
            delta_direction: ls.delta,
        })
    }

    /// Whether the light is an emitting surface (the others are points or distant).
    pub(super) fn on_surface(&self) -> bool {
        matches!(self.light, Light::Triangle(_) | Light::Sphere(_))
    }
}

/// A connection to the light vertex `joined`: the densities of its segment, both ways.
pub(super) struct Link<'a> {
    pub(super) joined: LightEnd<'a>,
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

/// The light vertex `joined` connected to the camera, which picks it with `camera_pdf_a` per
/// area (per pixel: `pixel_pdf_w` per solid angle) at `distance`; `light_rev_w` is the vertex's
/// density of its own predecessor.
#[derive(Clone, Copy)]
pub(super) struct CameraLink<'a> {
    pub(super) joined: LightEnd<'a>,
    pub(super) camera_pdf_a: f32,
    pub(super) pixel_pdf_w: f32,
    pub(super) distance: f32,
    pub(super) light_rev_w: f32,
}

/// A merge with the photon `photon` of the store `chunks`; `camera_fwd_w` is the view vertex's
/// density of the photon's incoming direction, `camera_rev_w` of its own predecessor.
pub(super) struct MergeSample<'a, P> {
    pub(super) chunks: &'a [LightChunk],
    pub(super) photon: &'a P,
    pub(super) camera_fwd_w: f32,
    pub(super) camera_rev_w: f32,
}

/// A distant light as the end x_k of a full path assembled from the view side.
pub(super) struct DistantEnd {
    /// Probability of selecting the light.
    pub(super) pick: f32,
    /// Density of the emission disk, per area.
    pub(super) pdf_pos: f32,
    /// Density of choosing the direction, per solid angle (1 for a sun's delta).
    pub(super) pdf_dir: f32,
    /// Length of the segment from the disk to x_{k−1}.
    pub(super) disk_distance: f32,
    /// A sun: one direction, which view sub-paths cannot hit.
    pub(super) delta_direction: bool,
}
