//! The bidirectional engine: light tracing, PPM, BPM, BPT and VCM as sets of enabled
//! techniques of one algorithm (Georgiev et al. 2012, "Light Transport Simulation with Vertex
//! Connection and Merging", and its technical report "Implementing Vertex Connection and
//! Merging", cited below as [tech. rep. (N)]).
//!
//! Per iteration: `nΦ` light sub-paths are traced in parallel chunks, which are the one store
//! of their vertices (light tracing splatted by image band, the bands summed in parallel), a
//! kd-tree of references to those vertices is built (the photons), then one view sub-path per
//! pixel connects to the light source (next-event estimation), to the vertices of "its" light
//! sub-path, and merges with the photons near each of its vertices.
//!
//! MIS: the balance heuristic. Plain VCM and BPT evaluate it in constant time per technique
//! with the recursive partial sums `d_vcm`, `d_vc`, `d_vm` carried along each sub-path
//! [tech. rep. §4]: with the report's notation, merges count `n_VM = nΦ` times and connections
//! `n_VC = 1`, so `η = π r² nΦ` weighs merging against connecting [tech. rep. (20)]. OVCM and
//! VCM* use per-merge reuse factors, weighed by the split evaluator on the stored sub-paths
//! (the correlation-aware ones by the general full-path evaluator); `weights.rs` is where they
//! meet.
//!
//! The files: this one (settings, the iteration: light sub-paths in, photon map built),
//! `vertex.rs` (the sub-path records), `light_path.rs` (tracing light sub-paths, light tracing),
//! `view_path.rs` (the view walk), `techniques.rs` (what is evaluated at a view vertex),
//! `weights.rs` (each technique's weight, by evaluator), `general_path.rs` (full paths for the
//! general evaluator), `split.rs` (the sides for the split evaluator), `shadow_batch.rs` (connection rays as packets), `probe.rs` (`--aov`).
//!
//! Russian roulette is not folded into the densities: weights computed from the same
//! densities for every technique still sum to one, so the estimate stays unbiased.

use super::{Integrator, IterationPass, MergeProbe, RayCounts};
use crate::camera::Camera;
use crate::embree::Ray;
use crate::footprint::{BandedReuse, Footprint};
use crate::light::{Light, LightSample};
use crate::material::{Bsdf, TransportMode};
use crate::mis::full_path::{FullPath, FullVertex, MergeSetup, Reuse, Technique, TechniqueSet};
use crate::mis::split_path::{self, MergeCount, Own, Side, SideRule, Step};
use crate::mis::vcm_sums::{self, PartialSums, VcmWeights};
use crate::photon::density::PhotonDensity;
use crate::photon::{KdTree, Positioned};
use crate::sampling::{russian_roulette, Sampler, Stream};
use crate::scene::{Scene, SurfaceHit};
use crate::spectrum::Rgb;
use crate::timing::{self as profile, Kind};
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::PI;

mod general_path;
mod light_path;
mod probe;
mod shadow_batch;
mod split;
mod techniques;
mod vertex;
mod view_path;
mod weights;
use general_path::*;
use light_path::*;
use shadow_batch::*;
use split::SplitWeights;
use techniques::*;
use vertex::*;
pub use vertex::{LightPathInfo, LightVertex, SubPathDensities, VertexRef};
use view_path::*;
use weights::*;

/// Which techniques are enabled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Light sub-paths connected to the camera only (s = 1), unweighted.
    LightTracing,
    /// Merging at the first non-delta view vertex only, unweighted.
    Ppm,
    /// Merging at every non-delta view vertex, weighted among merges.
    Bpm,
    /// Every connection: emitter hits, next-event, camera connections, inner connections.
    Bpt,
    /// Connections and merges.
    Vcm,
}

/// What each mode enables: the one table the engine, the memory estimate and the `--aov`
/// check read.
impl Mode {
    /// Only light sub-paths, splatted into the camera (s = 1).
    pub fn light_traces_only(self) -> bool {
        self == Mode::LightTracing
    }

    /// Connections: emitter hits, next-event estimation, light tracing and inner connections.
    pub fn connects(self) -> bool {
        matches!(self, Mode::Bpt | Mode::Vcm)
    }

    /// Merges with the iteration's photons (which then go into a kd-tree).
    pub fn merges(self) -> bool {
        matches!(self, Mode::Ppm | Mode::Bpm | Mode::Vcm)
    }

    /// Merges at the first non-delta view vertex only (progressive photon mapping).
    pub fn merges_first_vertex_only(self) -> bool {
        self == Mode::Ppm
    }
}

/// The merging radius defaults (initial radius, reduction exponent α), with the settings.
pub use crate::settings::{DEFAULT_RADIUS_ALPHA, DEFAULT_RADIUS_FACTOR};

/// How the engine weighs its techniques (all balance heuristic, Eq. 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weighting {
    /// The constant-cost recursive partial sums: every merge counts nΦ (plain VCM).
    Fast,
    /// The general full-path evaluator with every merge counting nΦ: the same weights as
    /// `Fast`, at linear cost (a reference and a test).
    GeneralVcm,
    /// OVCM: each merge counts n_i from both sub-paths' footprints (Eq. 10), weighed by the
    /// split evaluator from the stored sub-paths, or (`full_path`) by the general evaluator on
    /// assembled full paths (the same weights at a higher cost: the reference).
    /// `delta` is the δ of the banded reuse factor (`footprint::BandedReuse`; 0: Eq. 10).
    Ovcm { c: f32, epsilon: f32, delta: f32, full_path: bool },
    /// VCM*: each merge counts n_i from the photon density at its vertex, accumulated over
    /// iterations in a hashed grid of `cells` counters.
    /// `full_path`: weighed by the general evaluator on assembled paths (the reference), else
    /// by the split evaluator.
    VcmStar { cells: usize, full_path: bool },
    /// vcm-corr: each merge counts max(1, nΦ ρ_i), the correlation-aware correction of
    /// Grittmann et al. 2021 (`mis::correlation`), ρ_i from a cone of half-angle θ around
    /// the primary ray (`tan_angle` = tan θ).
    VcmCorr { tan_angle: f32 },
    /// ovcm-corr: OVCM's n_i (Eq. 10) times the same ρ_i, at least 1.
    OvcmCorr { c: f32, epsilon: f32, tan_angle: f32 },
}

impl Weighting {
    /// Whether the split or the general evaluator weighs, walking the stored MIS densities of
    /// whole sub-paths (`SubPathDensities`, then kept for every light vertex); the
    /// constant-cost weights read the partial sums of the joined vertices alone.
    pub fn walks_sub_paths(self) -> bool {
        self != Weighting::Fast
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
            weighting: Weighting::Fast,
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
    density: Option<std::sync::RwLock<PhotonDensity>>,
    /// The last iteration's buffers, emptied, for the next one: an iteration then allocates
    /// nothing once the buffers have grown (no page faults from freeing and refilling them).
    spare: std::sync::Mutex<Buffers>,
}

/// An iteration's buffers (their contents are the pass's; their allocations outlive it).
#[derive(Default)]
struct Buffers {
    chunks: Vec<LightChunk>,
    photons: Vec<VertexRef>,
    tree: KdTree<VertexRef>,
    splats: Vec<Rgb>,
}

/// `x > 0`, false for NaN: densities that fail it end the path or skip the technique.
fn is_positive(x: f32) -> bool {
    x > 0.0
}

/// Light sub-paths are traced in chunks of this many, in parallel, each chunk storing its own
/// (path `p` is in chunk `p / LIGHT_CHUNK`), so the store does not depend on the number of
/// threads.
const LIGHT_CHUNK: usize = 256;

/// Per-iteration constants.
#[derive(Debug, Clone, Copy)]
struct IterationConstants {
    radius: f32,
    /// 1 / (π r² nΦ): merges divide their summed contributions by it.
    vm_normalization: f32,
    mis: VcmWeights,
    light_path_count: f32,
    /// OVCM's reuse factor for this iteration's nΦ.
    ovcm: Option<BandedReuse>,
}

impl Vcm {
    pub fn new(settings: VcmSettings, scene: &Scene) -> Vcm {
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
        let density = match settings.weighting {
            Weighting::VcmStar { cells, .. } => {
                Some(std::sync::RwLock::new(PhotonDensity::new(2.0 * base_radius, cells)))
            }
            _ => None,
        };
        Vcm {
            settings,
            techniques,
            light_trace_only,
            use_vc,
            use_vm,
            ppm,
            base_radius,
            density,
            spare: Default::default(),
        }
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
            ovcm: match self.settings.weighting {
                Weighting::Ovcm { c, delta, .. } => Some(BandedReuse::new(n, c, delta)),
                _ => None,
            },
        }
    }
}

/// One iteration: the light sub-paths, their photon map, and the splatted light tracing.
struct VcmPass<'a> {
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
    /// The store keeps the light vertices' densities (the split and general evaluators).
    keep_densities: bool,
    /// `--aov`'s copy of the light sub-paths with their densities, when the store has none
    /// (traced again, the same paths, on the first probe).
    probe_store: std::sync::OnceLock<Vec<LightChunk>>,
    /// The photon map: references to the chunks' connectable vertices.
    photons: Option<KdTree<VertexRef>>,
    splats: Option<Vec<Rgb>>,
    /// VCM*'s density, read-only during the camera pass.
    density: Option<std::sync::RwLockReadGuard<'a, PhotonDensity>>,
    /// OVCM's split evaluator for this iteration.
    split: Option<SplitWeights>,
    /// Buffers of this iteration that are not needed after `begin_iteration`, and whose
    /// allocations go back to the engine with the others when the pass ends.
    leftover: Buffers,
}

impl Drop for VcmPass<'_> {
    fn drop(&mut self) {
        let mut buffers = std::mem::take(&mut self.leftover);
        buffers.chunks = std::mem::take(&mut self.chunks);
        if let Some(tree) = self.photons.take() {
            buffers.tree = tree;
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
        scene: &'a Scene,
        camera: &'a Camera,
        seed: u64,
        iteration: u32,
        rays: &mut RayCounts,
    ) -> Box<dyn IterationPass + 'a> {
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
            keep_densities: self.settings.weighting.walks_sub_paths(),
            probe_store: Default::default(),
            photons: None,
            splats: None,
            density: None,
            split: SplitWeights::for_pass(self, &k),
            leftover: Buffers::default(),
        };
        let keep_densities = pass.keep_densities;
        chunks
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, chunk)| pass.trace_chunk(c, chunk, keep_densities));
        pass.chunks = chunks;
        if let Some(density) = &self.density {
            // Count this iteration's photons, then give every light vertex its density.
            if let Ok(mut grid) = density.write() {
                let vertices = pass.chunks.iter().flat_map(|c| &c.vertices);
                grid.add_iteration(vertices.map(|v| v.position));
                let (grid, split) = (&*grid, pass.split.as_ref());
                pass.chunks.par_iter_mut().for_each(|chunk| {
                    // The vertices that can merge (the weights read no other's density).
                    for v in &chunk.vertices {
                        let info = &chunk.paths[v.path as usize % LIGHT_CHUNK];
                        let d = &mut chunk.densities[(info.densities + v.path_length) as usize];
                        d.photon_density = grid.density(v.position, v.geometric_normal);
                    }
                    if let Some(split) = split {
                        split.complete_light_paths(&mut chunk.densities, &chunk.paths);
                    }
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
            let mut photons = std::mem::take(&mut buffers.photons);
            let mut tree = std::mem::take(&mut buffers.tree);
            let chunks = &pass.chunks;
            profile::time(Kind::PhotonMapBuild, || {
                photons.clear();
                photons.par_extend(chunks.par_iter().enumerate().flat_map_iter(|(c, chunk)| {
                    let (chunk, count) = (c as u32, chunk.vertices.len() as u32);
                    (0..count).map(move |index| VertexRef { chunk, index })
                }));
                profile::count_items(Kind::PhotonMapBuild, photons.len() as u64);
                tree.build_with(&mut photons, |r| pass_vertex(chunks, *r).position);
            });
            pass.photons = Some(tree);
            buffers.photons = photons;
        }
        pass.leftover = buffers;
        Box::new(pass)
    }
}

/// The light vertex `r` refers to in `chunks`, with its sub-path up to it.
fn photon_in(chunks: &[LightChunk], r: VertexRef) -> LightEnd<'_> {
    let chunk = &chunks[r.chunk as usize];
    let vertex = &chunk.vertices[r.index as usize];
    chunk.end(&chunk.paths[vertex.path as usize % LIGHT_CHUNK], vertex)
}

/// The light vertex `r` refers to.
fn pass_vertex(chunks: &[LightChunk], r: VertexRef) -> &LightVertex {
    &chunks[r.chunk as usize].vertices[r.index as usize]
}

impl VcmPass<'_> {
    /// Traces chunk `c` of the iteration's light sub-paths into `chunk`, with their densities
    /// if `keep_densities`.
    fn trace_chunk(&self, c: usize, chunk: &mut LightChunk, keep_densities: bool) {
        chunk.vertices.clear();
        chunk.densities.clear();
        chunk.paths.clear();
        chunk.splats.reset(self.camera.pixel_count());
        chunk.rays = RayCounts::default();
        let first = c * LIGHT_CHUNK;
        for index in first..(first + LIGHT_CHUNK).min(self.light_paths) {
            let stream = (self.iteration as u64, Stream::Light, index as u64);
            let mut sampler = Sampler::new(self.seed, stream.0, stream.1, stream.2);
            let (start, source) = (chunk.vertices.len(), chunk.densities.len());
            let mut info = self.trace_light_path(&mut sampler, index as u32, chunk, keep_densities);
            if self.engine.light_trace_only {
                // Light tracing has splatted the path: nothing connects to or merges with
                // its vertices later, so they are not kept.
                chunk.vertices.truncate(start);
                chunk.densities.truncate(source);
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

    fn light_bsdf<'s>(&'s self, v: &LightVertex) -> Bsdf<'s> {
        Bsdf::new(&self.scene.materials[v.material as usize], v.shading_normal, v.geometric_normal)
    }

    /// Samples the next direction and updates the partial sums [tech. rep. (34)-(36)];
    /// returns the next ray and the reverse density of the sample (of the direction back
    /// to the predecessor), or `None` when the path ends.
    fn scatter(
        &self,
        bsdf: &Bsdf,
        hit: &SurfaceHit,
        wo: Vec3,
        state: &mut SubPath,
        mode: TransportMode,
        sampler: &mut Sampler,
    ) -> Option<(Ray, f32)> {
        let u_lobe = sampler.next_f32();
        let sample = bsdf.sample(wo, u_lobe, sampler.next_2d(), mode)?;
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
        if !state.throughput.is_finite() || state.throughput == Rgb::ZERO {
            return None;
        }
        state.path_length += 1;
        state.pending_pdf_w = sample.pdf_w_fwd;
        state.pending_cos = cos_out;
        Some((hit.spawn(sample.wi), sample.pdf_w_rev))
    }
}

impl IterationPass for VcmPass<'_> {
    fn radiance(
        &self,
        ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
        pixel: usize,
        rays: &mut RayCounts,
    ) -> Rgb {
        if self.engine.light_trace_only {
            return Rgb::ZERO;
        }
        self.trace_view_path(ray, first, sampler, pixel, rays)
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
