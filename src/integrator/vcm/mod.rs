//! The bidirectional engine: light tracing, PPM, BPM, BPT and VCM as sets of enabled
//! techniques of one algorithm (Georgiev et al. 2012, "Light Transport Simulation with Vertex
//! Connection and Merging", and its technical report "Implementing Vertex Connection and
//! Merging", cited below as [tech. rep. (N)]).
//!
//! Per iteration: `nΦ` light sub-paths are traced in parallel chunks, which are the one store
//! of their vertices (light tracing splatted by image band, the bands summed in parallel), a
//! kd-tree of the photons is built (each a reference to its vertex with what a merge reads of
//! it: its arrival, and its partial sums or, with the split evaluator, its light side prepared
//! when its sub-path was traced, `crate::mis::prepared_side`), then one view sub-path per
//! pixel connects to the light source (next-event estimation), to the vertices of "its" light
//! sub-path, and merges with the photons near each of its vertices.
//!
//! MIS: the balance heuristic, computed by one of three evaluators, each a [`Weights`] type the
//! pass is generic over (chosen once per render, compiled per evaluator): the constant-cost
//! partial sums of plain VCM and BPT (`partial_sums.rs`, [tech. rep. §4]), the split evaluator
//! on the stored sub-paths (`split.rs`: OVCM, VCM*), and the general evaluator on assembled
//! full paths (`general_path.rs`: the correlation-aware heuristics and `--general-mis`). How
//! merges count is the weighting's reuse rule (`crate::mis::reuse`).
//!
//! The files (all in src/integrator/vcm/): this one (settings, the iteration: light sub-paths
//! in, photon map built), `vertex.rs` (the sub-path records), `record.rs` (what an evaluator
//! keeps of a sub-path as it is traced), `light_path.rs` (tracing light sub-paths, light
//! tracing), `view_path.rs` (the view walk), `techniques.rs` (what is evaluated at a view
//! vertex), `weights.rs` (the evaluator interface and what each technique tells it),
//! `shadow_batch.rs` (connection rays as packets), `probe.rs` (`--aov`).
//!
//! Russian roulette is not folded into the densities: weights computed from the same
//! densities for every technique still sum to one, so the estimate stays unbiased.

use super::{
    CameraSample, Integrator, IterationPass, IterationStart, MergeProbe, RayCounts, Unsupported,
};
use crate::camera::Camera;
use crate::embree::Ray;
use crate::material::{Bsdf, LocalBsdf, TransportMode};
use crate::mis::full_path::TechniqueSet;
use crate::mis::reuse::{Evaluator, IterationReuse, ReuseRule};
use crate::mis::vcm_sums::VcmWeights;
use crate::photon::density::PhotonDensity;
use crate::photon::KdTree;
use crate::sampling::{russian_roulette, Sampler, Stream};
use crate::scene::{Scene, SurfaceHit};
use crate::spectrum::{contributes, Rgb};
use crate::timing::{self as profile, Kind};
use general_path::FullPathWeights;
use glam::Vec3;
use light_path::{add_splats, LightChunk};
use partial_sums::{PartialSumWeights, SumsPhoton};
use rayon::iter::{
    IndexedParallelIterator, IntoParallelRefIterator, IntoParallelRefMutIterator, ParallelExtend,
    ParallelIterator,
};
use record::SubPathRecorder;
use split::{SplitPhoton, SplitWeights};
use std::f32::consts::PI;
use std::sync::{Mutex, OnceLock, RwLock, RwLockReadGuard};
use vertex::{LightEnd, SubPath};
use weights::Weights;

mod general_path;
mod light_path;
mod partial_sums;
mod probe;
mod record;
mod shadow_batch;
mod split;
mod techniques;
mod vertex;
mod view_path;
mod weights;
pub use crate::algorithm::Mode;
pub use vertex::{LightPathInfo, LightVertex, SubPathDensities, VertexRef};

/// The merging radius defaults (initial radius, reduction exponent α), with the settings.
pub use crate::settings::{DEFAULT_RADIUS_ALPHA, DEFAULT_RADIUS_FACTOR};

/// How the engine weighs its techniques (all balance heuristic, Eq. 1): how merges count,
/// and which evaluator computes the weights ([`Vcm::new`] refuses a pair it cannot evaluate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weighting {
    pub rule: ReuseRule,
    pub evaluator: Evaluator,
}

impl Weighting {
    /// Plain VCM's: every merge counting nΦ, the constant-cost partial sums.
    pub const PARTIAL_SUMS: Weighting =
        Weighting { rule: ReuseRule::Uniform, evaluator: Evaluator::PartialSums };

    /// Bytes of one photon in the photon map (a reference, and with the split evaluator the
    /// light side its merges read).
    pub fn photon_bytes(&self) -> usize {
        match self.evaluator {
            Evaluator::PartialSums => std::mem::size_of::<SumsPhoton>(),
            Evaluator::Split => std::mem::size_of::<SplitPhoton>(),
            Evaluator::FullPath => std::mem::size_of::<VertexRef>(),
        }
    }

    /// The split evaluator's merge records of one light sub-path of at most `max_depth`
    /// stored vertices (0 unless it prepares them): each vertex's light side, and a
    /// predecessor record for each of its predecessors beyond the nearest, at most
    /// (D − 1)(D − 2) / 2 a sub-path.
    pub fn merge_record_bytes(&self, max_depth: u32) -> u64 {
        use crate::mis::prepared_side::{Predecessor, PreparedSide};
        if self.evaluator != Evaluator::Split || !self.rule.prepares_sides() {
            return 0;
        }
        let depth = u64::from(max_depth);
        let predecessors = depth.saturating_sub(1) * depth.saturating_sub(2) / 2;
        depth * std::mem::size_of::<PreparedSide>() as u64
            + predecessors * std::mem::size_of::<Predecessor>() as u64
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VcmSettings {
    pub mode: Mode,
    pub weighting: Weighting,
    /// Longest path in segments.
    pub max_depth: u32,
    /// Light sub-paths per iteration (`None`: one per pixel).
    pub light_paths: Option<usize>,
    /// Initial merging radius relative to the scene's bounding-sphere radius.
    pub radius_factor: f32,
    /// Radius reduction exponent α of r_i = r0 (i + 1)^((α − 1)/2).
    pub radius_alpha: f32,
    /// Keep only the connection technique with `s` view and `t` light vertices (pbrt's
    /// strategy images; merges are dropped when set).
    pub technique: Option<(u32, u32)>,
    /// Keep only paths of this many segments, merges included.
    pub path_length: Option<u32>,
    /// Trace the shadow rays of a view vertex's connections as Embree packets (the same
    /// image; `benches/traversal.rs` measures which is faster).
    pub connection_packets: bool,
}

impl VcmSettings {
    pub fn new(mode: Mode, max_depth: u32) -> VcmSettings {
        VcmSettings {
            mode,
            weighting: Weighting::PARTIAL_SUMS,
            max_depth,
            light_paths: None,
            radius_factor: DEFAULT_RADIUS_FACTOR,
            radius_alpha: DEFAULT_RADIUS_ALPHA,
            technique: None,
            path_length: None,
            connection_packets: false,
        }
    }
}

pub struct Vcm {
    settings: VcmSettings,
    /// The techniques for the general evaluator.
    techniques: TechniqueSet,
    light_trace_only: bool,
    use_vc: bool,
    use_vm: bool,
    ppm: bool,
    base_radius: f32,
    /// VCM*'s photon counts over the iterations so far.
    density: Option<RwLock<PhotonDensity>>,
    /// The last iteration's buffers, emptied, for the next one: an iteration then allocates
    /// nothing once the buffers have grown (no page faults from freeing and refilling them).
    spare: Mutex<Buffers>,
}

/// An iteration's buffers (their contents are the pass's; their allocations outlive it).
#[derive(Default)]
struct Buffers {
    chunks: Vec<LightChunk>,
    /// The photon map's buffers, of the photon type the engine's evaluator uses.
    references: PhotonBuffers<VertexRef>,
    sums_photons: PhotonBuffers<SumsPhoton>,
    split_photons: PhotonBuffers<SplitPhoton>,
    splats: Vec<Rgb>,
}

/// The photon map and its build input.
struct PhotonBuffers<P> {
    photons: Vec<P>,
    tree: KdTree<P>,
}

impl<P> Default for PhotonBuffers<P> {
    fn default() -> Self {
        PhotonBuffers { photons: Vec::new(), tree: KdTree::default() }
    }
}

/// What the photon map holds of a light vertex: a reference to it, and whatever the
/// evaluator reads of it for every merge (kept beside it in the tree, in the order of the
/// tree's items, so that a merge disc's photons are close in memory).
trait Photon: Copy + Send + Sync + 'static {
    /// The light vertex.
    fn vertex(&self) -> VertexRef;

    /// What every merge reads of the light vertex, from `chunks` or kept with the photon.
    fn arrival(&self, chunks: &[LightChunk]) -> Arrival;

    /// The engine's spare buffers for photons of this type.
    fn buffers(buffers: &mut Buffers) -> &mut PhotonBuffers<Self>;
}

/// What a merge reads of a photon's light vertex whatever its weight: its path length, the
/// direction the light came from and the light's throughput.
#[derive(Debug, Clone, Copy)]
struct Arrival {
    pub(super) path_length: u32,
    pub(super) wo: Vec3,
    pub(super) throughput: Rgb,
}

impl Arrival {
    pub(super) fn of(v: &LightVertex) -> Arrival {
        Arrival { path_length: v.path_length, wo: v.wo, throughput: v.throughput }
    }
}

impl Photon for VertexRef {
    fn vertex(&self) -> VertexRef {
        *self
    }

    fn arrival(&self, chunks: &[LightChunk]) -> Arrival {
        Arrival::of(pass_vertex(chunks, *self))
    }

    fn buffers(buffers: &mut Buffers) -> &mut PhotonBuffers<Self> {
        &mut buffers.references
    }
}

/// `x > 0`, false for NaN: densities that fail it end the path or skip the technique.
fn is_positive(x: f32) -> bool {
    x > 0.0
}

/// Light sub-paths are traced in chunks of this many, in parallel, each chunk storing its own
/// (path `p` is in chunk `p / LIGHT_CHUNK`), so the store does not depend on the number of
/// threads.
const LIGHT_CHUNK: usize = 256;

/// At least this many photons are made in parallel (fewer cost less than the parallel
/// collect's own work).
const PARALLEL_PHOTONS: usize = 1 << 14;

/// Per-iteration constants.
#[derive(Debug, Clone, Copy)]
struct IterationConstants {
    radius: f32,
    /// 1 / (π r² nΦ): merges divide their summed contributions by it.
    vm_normalization: f32,
    mis: VcmWeights,
    light_path_count: f32,
    /// How this iteration's merges count.
    reuse: IterationReuse,
}

impl Vcm {
    /// The engine for `settings`, or why it cannot run them (an evaluator that cannot weigh
    /// the reuse rule).
    pub fn new(settings: VcmSettings, scene: &Scene) -> Result<Vcm, Unsupported> {
        let Weighting { rule, evaluator } = settings.weighting;
        if !evaluator.weighs(rule) {
            return Err(Unsupported::Evaluator { evaluator: evaluator.name(), rule: rule.kind() });
        }
        let mode = settings.mode;
        let (light_trace_only, use_vc, use_vm) =
            (mode.light_traces_only(), mode.connects(), mode.merges());
        let ppm = mode.merges_first_vertex_only();
        let base_radius = settings.radius_factor * scene.bounds.radius;
        let techniques = TechniqueSet {
            connections: use_vc,
            light_tracing: use_vc,
            emitter_hits: true,
            merges: use_vm,
        };
        // Cells twice the initial merge radius: a few merge discs' worth of photons each.
        let density = rule
            .density_cells()
            .map(|cells| RwLock::new(PhotonDensity::new(2.0 * base_radius, cells)));
        Ok(Vcm {
            settings,
            techniques,
            light_trace_only,
            use_vc,
            use_vm,
            ppm,
            base_radius,
            density,
            spare: Default::default(),
        })
    }

    fn constants(&self, iteration: u32, light_path_count: usize) -> IterationConstants {
        let exponent = 0.5 * (self.settings.radius_alpha - 1.0);
        let radius = (self.base_radius * ((iteration + 1) as f32).powf(exponent)).max(1e-7);
        let n = light_path_count as f32;
        let merge_area = PI * radius * radius;
        IterationConstants {
            radius,
            vm_normalization: 1.0 / (merge_area * n),
            mis: VcmWeights::new(merge_area, n, self.use_vc, self.use_vm),
            light_path_count: n,
            reuse: self.settings.weighting.rule.for_iteration(n, merge_area),
        }
    }
}

/// One iteration: the light sub-paths, their photon map, and the splatted light tracing,
/// weighed by the evaluator `W`.
struct VcmPass<'a, W: Weights> {
    engine: &'a Vcm,
    scene: &'a Scene,
    camera: &'a Camera,
    k: IterationConstants,
    /// The iteration's light sub-paths, by chunk: the one store of their vertices.
    chunks: Vec<LightChunk>,
    light_paths: usize,
    /// What the light sub-paths were traced with.
    seed: u64,
    iteration: u32,
    /// `--aov`'s copy of the light sub-paths with their densities, when the store has none
    /// (traced again, the same paths, on the first probe).
    probe_store: OnceLock<Vec<LightChunk>>,
    /// The photon map: the chunks' connectable vertices, as the evaluator's photons.
    photons: Option<KdTree<W::Photon>>,
    splats: Option<Vec<Rgb>>,
    /// VCM*'s density, read-only during the camera pass.
    density: Option<RwLockReadGuard<'a, PhotonDensity>>,
    /// This iteration's evaluator.
    weights: W,
    /// Buffers of this iteration that are not needed after `begin_iteration`, and whose
    /// allocations go back to the engine with the others when the pass ends.
    leftover: Buffers,
}

impl<W: Weights> Drop for VcmPass<'_, W> {
    fn drop(&mut self) {
        let mut buffers = std::mem::take(&mut self.leftover);
        buffers.chunks = std::mem::take(&mut self.chunks);
        if let Some(tree) = self.photons.take() {
            W::Photon::buffers(&mut buffers).tree = tree;
        }
        if let Some(splats) = self.splats.take() {
            buffers.splats = splats;
        }
        if let Ok(mut spare) = self.engine.spare.lock() {
            *spare = buffers;
        }
    }
}

impl Integrator for Vcm {
    fn carries_state(&self) -> bool {
        self.density.is_some()
    }

    fn begin_iteration<'a>(
        &'a self,
        start: IterationStart<'a>,
        rays: &mut RayCounts,
    ) -> Box<dyn IterationPass + 'a> {
        match self.settings.weighting.evaluator {
            Evaluator::PartialSums => Box::new(self.begin::<PartialSumWeights>(start, rays)),
            Evaluator::Split => Box::new(self.begin::<SplitWeights>(start, rays)),
            Evaluator::FullPath => Box::new(self.begin::<FullPathWeights>(start, rays)),
        }
    }
}

impl Vcm {
    /// An iteration's light pass and photon map, weighed by `W`.
    fn begin<'a, W: Weights>(
        &'a self,
        start: IterationStart<'a>,
        rays: &mut RayCounts,
    ) -> VcmPass<'a, W> {
        let IterationStart { scene, camera, seed, iteration } = start;
        let light_path_count =
            crate::settings::light_path_count(self.settings.light_paths, camera.pixel_count());
        let k = self.constants(iteration, light_path_count);
        let mut buffers =
            self.spare.lock().map(|mut b| std::mem::take(&mut *b)).unwrap_or_default();
        let mut chunks = std::mem::take(&mut buffers.chunks);
        let chunk_count = light_path_count.div_ceil(LIGHT_CHUNK);
        chunks.resize_with(chunk_count, LightChunk::default);
        let mut pass = VcmPass {
            engine: self,
            scene,
            camera,
            k,
            chunks: Vec::new(),
            light_paths: light_path_count,
            seed,
            iteration,
            probe_store: Default::default(),
            photons: None,
            splats: None,
            density: None,
            weights: W::for_pass(self, &k),
            leftover: Buffers::default(),
        };
        let recorder = pass.weights.recorder();
        chunks
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, chunk)| pass.trace_chunk(c, chunk, recorder));
        pass.chunks = chunks;
        if let Some(density) = &self.density {
            // Count this iteration's photons, then give every light vertex its density.
            if let Ok(mut grid) = density.write() {
                let vertices = pass.chunks.iter().flat_map(|c| &c.vertices);
                grid.add_iteration(vertices.map(|v| v.position));
                let (grid, weights) = (&*grid, &pass.weights);
                pass.chunks.par_iter_mut().for_each(|chunk| {
                    // The vertices that can merge (the weights read no other's density).
                    for v in &chunk.vertices {
                        let info = &chunk.paths[v.path as usize % LIGHT_CHUNK];
                        let d = &mut chunk.densities[(info.densities + v.path_length) as usize];
                        d.photon_density = grid.density(v.position, v.geometric_normal);
                    }
                    weights.complete_light_paths(&mut chunk.densities, &chunk.paths);
                });
            }
            // Light tracing's weights read the same densities as every other technique of
            // its paths, so it is weighed only now (see `defers_light_tracing`).
            let mut chunks = std::mem::take(&mut pass.chunks);
            chunks.par_iter_mut().for_each(|chunk| pass.light_trace_stored(chunk));
            pass.chunks = chunks;
            pass.density = density.read().ok();
        }
        for chunk in &pass.chunks {
            rays.add(&chunk.rays);
        }
        pass.splats = (self.light_trace_only || self.use_vc).then(|| {
            let mut image = std::mem::take(&mut buffers.splats);
            image.clear();
            image.resize(camera.pixel_count(), Rgb::ZERO);
            add_splats(&pass.chunks, &mut image);
            image
        });
        if self.use_vm {
            let spare = W::Photon::buffers(&mut buffers);
            let mut photons = std::mem::take(&mut spare.photons);
            let mut tree = std::mem::take(&mut spare.tree);
            let (chunks, weights) = (&pass.chunks, &pass.weights);
            profile::time(Kind::PhotonMapBuild, || {
                photons.clear();
                let total: usize = chunks.iter().map(|chunk| chunk.vertices.len()).sum();
                if total >= PARALLEL_PHOTONS {
                    photons.par_extend(chunks.par_iter().enumerate().flat_map_iter(
                        |(c, chunk)| {
                            let count = chunk.vertices.len() as u32;
                            (0..count).map(move |index| {
                                weights.photon(chunk, VertexRef { chunk: c as u32, index })
                            })
                        },
                    ));
                } else {
                    // Serially, chunk by chunk, each an extend of known length: no partial
                    // vectors allocated, grown and appended as the parallel collect makes.
                    photons.reserve(total);
                    for (c, chunk) in chunks.iter().enumerate() {
                        let count = chunk.vertices.len() as u32;
                        photons.extend((0..count).map(|index| {
                            weights.photon(chunk, VertexRef { chunk: c as u32, index })
                        }));
                    }
                }
                profile::count_items(Kind::PhotonMapBuild, photons.len() as u64);
                tree.build_with(&mut photons, |p| pass_vertex(chunks, p.vertex()).position);
            });
            pass.photons = Some(tree);
            W::Photon::buffers(&mut buffers).photons = photons;
        }
        pass.leftover = buffers;
        pass
    }
}

/// The light vertex `r` refers to in `chunks`, with its sub-path up to it.
fn photon_in(chunks: &[LightChunk], r: VertexRef) -> LightEnd<'_> {
    let chunk = &chunks[r.chunk as usize];
    let vertex = &chunk.vertices[r.index as usize];
    chunk.end(&chunk.paths[vertex.path as usize % LIGHT_CHUNK], r.index as usize)
}

/// The light vertex `r` refers to.
fn pass_vertex(chunks: &[LightChunk], r: VertexRef) -> &LightVertex {
    &chunks[r.chunk as usize].vertices[r.index as usize]
}

impl<W: Weights> VcmPass<'_, W> {
    /// Traces chunk `c` of the iteration's light sub-paths into `chunk`, keeping what
    /// `recorder` keeps of them.
    fn trace_chunk<R: SubPathRecorder>(&self, c: usize, chunk: &mut LightChunk, recorder: &R) {
        chunk.vertices.clear();
        chunk.densities.clear();
        chunk.photon_sides.clear();
        chunk.predecessors.clear();
        chunk.paths.clear();
        chunk.splats.reset(self.camera.pixel_count());
        chunk.rays = RayCounts::default();
        let first = c * LIGHT_CHUNK;
        let mut scratch = W::Scratch::default();
        for index in first..(first + LIGHT_CHUNK).min(self.light_paths) {
            let stream = (self.iteration as u64, Stream::Light, index as u64);
            let mut sampler = Sampler::new(self.seed, stream.0, stream.1, stream.2);
            let (start, source) = (chunk.vertices.len(), chunk.densities.len());
            let mut info =
                self.trace_light_path(&mut sampler, index as u32, chunk, (recorder, &mut scratch));
            if self.engine.light_trace_only {
                // Light tracing has splatted the path: nothing connects to or merges with
                // its vertices later, so they are not kept.
                chunk.vertices.truncate(start);
                chunk.densities.truncate(source);
                chunk.photon_sides.truncate(start);
            }
            info.start = start as u32;
            info.end = chunk.vertices.len() as u32;
            info.densities = source as u32;
            chunk.paths.push(info);
        }
    }

    /// The number of light sub-paths of the iteration.
    fn light_paths(&self) -> usize {
        self.light_paths
    }

    /// Light sub-path `path`: its chunk and where it is there.
    fn light_path(&self, path: usize) -> Option<(&LightChunk, &LightPathInfo)> {
        let chunk = self.chunks.get(path / LIGHT_CHUNK)?;
        Some((chunk, chunk.paths.get(path % LIGHT_CHUNK)?))
    }

    /// The light vertex `r` refers to (a photon).
    fn vertex(&self, r: VertexRef) -> &LightVertex {
        pass_vertex(&self.chunks, r)
    }

    /// The light vertex `r` refers to (a photon), with its sub-path up to it.
    fn photon(&self, r: VertexRef) -> LightEnd<'_> {
        photon_in(&self.chunks, r)
    }

    /// Whether the technique with `s` view and `t` light vertices contributes.
    fn keeps(&self, s: u32, t: u32) -> bool {
        let settings = &self.engine.settings;
        settings.technique.is_none_or(|only| only == (s, t))
            && settings.path_length.is_none_or(|length| s + t == length + 1)
    }

    // Inlined: set up in the caller, the BSDF is built where it is kept (a connection's
    // `LightBsdfs` slot) instead of returned through a temporary and copied there.
    #[inline(always)]
    fn light_bsdf(&self, v: &LightVertex) -> LocalBsdf<'_> {
        let material = &self.scene.materials[v.material as usize];
        Bsdf::new(material, v.shading_normal, v.geometric_normal).with_wo(v.wo)
    }

    /// Samples the next direction and updates the partial sums [tech. rep. (34)-(36)];
    /// sets `ray` to the next ray and returns the reverse density of the sample (of the
    /// direction back to the predecessor), or `None` when the path ends (`ray` is then
    /// unchanged). The ray is written in place rather than returned: the walks keep it in one
    /// place, and an `Option<(Ray, f32)>` goes through memory and is copied there.
    // Inlined into the two walks: out of line, its entry and exit (six registers saved and
    // restored, the arguments reloaded) were a quarter of its own instructions.
    #[inline(always)]
    fn scatter(
        &self,
        (bsdf, hit): (&LocalBsdf, &SurfaceHit),
        state: &mut SubPath,
        mode: TransportMode,
        sampler: &mut Sampler,
        ray: &mut Ray,
    ) -> Option<f32> {
        let u_lobe = sampler.next_f32();
        let sample = bsdf.sample(u_lobe, sampler.next_2d(), mode)?;
        if !is_positive(sample.pdf_w_fwd) {
            return None;
        }
        let cos_out = sample.wi.dot(hit.shading_normal).abs();
        state.sums.after_scatter(
            &self.k.mis,
            sample.delta,
            cos_out,
            sample.pdf_w_fwd,
            sample.pdf_w_rev,
        );
        state.specular &= sample.delta;
        let weight = sample.f * (cos_out / sample.pdf_w_fwd);
        state.throughput *= weight;
        // A refraction's radiance scaling is not light lost: roulette on it would cut view
        // paths entering glass and overweight the survivors (light sub-paths' scale is 1).
        let survival =
            russian_roulette(state.path_length, weight / sample.radiance_scale, sampler)?;
        state.throughput /= survival;
        // `contributes`: the same decision as `!is_finite() || == ZERO`, in fewer tests.
        if !contributes(state.throughput) {
            return None;
        }
        state.path_length += 1;
        state.pending_pdf_w = sample.pdf_w_fwd;
        state.pending_cos = cos_out;
        *ray = hit.spawn(sample.wi);
        Some(sample.pdf_w_rev)
    }
}

impl<W: Weights> IterationPass for VcmPass<'_, W> {
    fn radiance(&self, camera: CameraSample, sampler: &mut Sampler, rays: &mut RayCounts) -> Rgb {
        if self.engine.light_trace_only {
            return Rgb::ZERO;
        }
        self.trace_view_path(camera, sampler, rays)
    }

    fn splats(&self) -> Option<&[Rgb]> {
        self.splats.as_deref()
    }

    fn traces_camera_paths(&self) -> bool {
        !self.engine.light_trace_only
    }

    fn merge_probe(
        &self,
        ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
    ) -> Option<MergeProbe> {
        self.engine.use_vm.then(|| self.probe(ray, first, sampler))
    }
}
