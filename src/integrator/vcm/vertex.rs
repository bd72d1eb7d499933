//! The records of sub-path vertices: the densities the general evaluator walks, the stored
//! light vertices, and the state of a sub-path while it is traced.

use crate::material::{BsdfEval, LocalBsdf, TransportMode};
use crate::mis::prepared_side::{Predecessor, PreparedSide};
pub use crate::mis::sub_path::SubPathDensities;
use crate::mis::vcm_sums::PartialSums;
use crate::photon::Positioned;
use crate::spectrum::Rgb;
use glam::Vec3;

/// Where a light sub-path's vertices are in its chunk's store, and what its source was.
#[derive(Debug, Clone, Copy, Default)]
pub struct LightPathInfo {
    /// Its stored vertices, in the chunk's `vertices`: from `start` to `end` (exclusive).
    pub(super) start: u32,
    pub(super) end: u32,
    /// Its source's index in the chunk's `densities` (when kept): the densities of its
    /// vertex of path length l are at `densities + l`.
    pub(super) densities: u32,
    /// Area of the emitting surface (0 for point lights): the light footprint's start.
    pub(super) light_area: f32,
    /// Probability of having selected the light.
    pub(super) selection: f32,
    /// View sub-paths can hit this light (area lights, the environment).
    pub(super) hittable: bool,
    /// A distant light: its source vertex is a direction, whose density from the other side
    /// is per solid angle (no distance conversion).
    pub(super) at_infinity: bool,
}

/// A light sub-path vertex that connections and merges use: what they need, nothing more
/// (88 bytes); the sources and delta vertices are not stored. The MIS densities that the split
/// and general evaluators walk are kept apart, for every vertex of a sub-path from its source,
/// in a side array of [`SubPathDensities`] (60 bytes a vertex) that only those evaluators
/// allocate (`LightChunk::densities`); the constant-cost weights read the partial sums here.
#[derive(Debug, Clone, Copy)]
pub struct LightVertex {
    pub position: Vec3,
    pub shading_normal: Vec3,
    pub geometric_normal: Vec3,
    pub material: u32,
    /// Unit direction towards the previous vertex (where the light came from).
    pub wo: Vec3,
    /// Light throughput: emitted power times the path's f·cos/pdf so far.
    pub throughput: Rgb,
    /// Segments from the light to this vertex (0: on the light).
    pub path_length: u32,
    /// Its BSDF is a delta (nothing connects to or merges with it).
    pub delta: bool,
    pub sums: PartialSums,
    /// Index of its light sub-path.
    pub path: u32,
}

/// The BSDFs of the light sub-path a camera sample connects to, each set up the first time a
/// connection needs it: every vertex of the view sub-path connects to the same light
/// vertices, and would otherwise rebuild their frames and lobes for each connection. Enough
/// for every vertex that can connect at the default maximum depth (10); the rest are set up
/// per connection.
pub(super) struct LightBsdfs<'a>([Option<LocalBsdf<'a>>; 8]);

impl<'a> LightBsdfs<'a> {
    pub(super) fn new() -> LightBsdfs<'a> {
        LightBsdfs([None; 8])
    }

    /// The importance BSDF of the path's `index`-th stored vertex towards `wi`; `bsdf` sets
    /// it up.
    pub(super) fn eval(
        &mut self,
        index: usize,
        wi: Vec3,
        bsdf: impl FnOnce() -> LocalBsdf<'a>,
    ) -> BsdfEval {
        let mode = TransportMode::Importance;
        match self.0.get_mut(index) {
            Some(slot) => slot.get_or_insert_with(bsdf).eval(wi, mode),
            None => bsdf().eval(wi, mode),
        }
    }
}

impl Positioned for LightVertex {
    fn position(&self) -> Vec3 {
        self.position
    }
}

/// Where a light vertex is in the iteration's store: its chunk and its index there. The
/// general evaluator's photon map holds these (8 bytes a photon), not copies of the vertices;
/// the other evaluators' photons carry one beside what their merges read.
#[derive(Debug, Clone, Copy)]
pub struct VertexRef {
    pub(super) chunk: u32,
    pub(super) index: u32,
}

/// The light side of a technique: the light vertex at the joint, the densities of its
/// sub-path from the source up to it (empty with the constant-cost weights, which read the
/// vertex's partial sums instead), and its sub-path's source.
#[derive(Clone, Copy)]
pub(super) struct LightEnd<'a> {
    pub(super) vertex: &'a LightVertex,
    pub(super) path: &'a [SubPathDensities],
    pub(super) info: &'a LightPathInfo,
    /// The vertex's light side prepared when it was traced, and the store of its
    /// predecessors (only where the split evaluator prepares them).
    pub(super) prepared: Option<(&'a PreparedSide, &'a [Predecessor])>,
}

/// The state of a sub-path while it is being traced.
#[derive(Debug, Clone, Copy)]
pub(super) struct SubPath {
    pub(super) throughput: Rgb,
    /// Segments so far, counting the one being traced.
    pub(super) path_length: u32,
    /// Started on a light at a finite distance (not a sun or the environment).
    pub(super) finite_light: bool,
    /// Every scattering so far was a delta event.
    pub(super) specular: bool,
    pub(super) sums: PartialSums,
    /// Density and cosine of the direction just sampled, for the next vertex's record.
    pub(super) pending_pdf_w: f32,
    pub(super) pending_cos: f32,
}

/// The camera-side area density of the vertex before `joined` on its light sub-path (towards
/// the source), from the solid-angle density `pdf_w` at `joined`; per solid angle when that
/// vertex is a distant light's direction (`is_source` and the path starts at infinity).
pub(super) fn toward_source_area(
    pdf_w: f32,
    joined: &SubPathDensities,
    is_source: bool,
    info: &LightPathInfo,
) -> f32 {
    if is_source && info.at_infinity {
        pdf_w
    } else {
        pdf_w * joined.cos_prev / (joined.distance_prev * joined.distance_prev)
    }
}
