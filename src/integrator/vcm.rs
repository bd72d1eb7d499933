//! The bidirectional engine: light tracing, PPM, BPM, BPT and VCM as sets of enabled
//! techniques of one algorithm (Georgiev et al. 2012, "Light Transport Simulation with Vertex
//! Connection and Merging", and its technical report "Implementing Vertex Connection and
//! Merging", cited below as [tech. rep. (N)]).
//!
//! Per iteration: `nΦ` light sub-paths are traced (their vertices stored, light tracing
//! splatted), the vertices go into a kd-tree, then one view sub-path per pixel connects to
//! the light source (next-event estimation), to the vertices of "its" light sub-path, and
//! merges with the photons near each of its vertices.
//!
//! MIS: the balance heuristic, evaluated in constant time per technique with the recursive
//! partial sums `d_vcm`, `d_vc`, `d_vm` carried along each sub-path [tech. rep. §4]. With the
//! report's notation, merges count `n_VM = nΦ` times and connections `n_VC = 1`, so
//! `η = π r² nΦ` weighs merging against connecting [tech. rep. (20)].
//!
//! Russian roulette is not folded into the densities: weights computed from the same
//! densities for every technique still sum to one, so the estimate stays unbiased.

use super::{Integrator, IterationPass, MergeProbe, RayCounts};
use crate::camera::Camera;
use crate::embree::Ray;
use crate::light::Light;
use crate::material::{Bsdf, TransportMode};
use crate::mis::full_path::{FullPath, FullVertex, MergeSetup, Reuse, Technique, TechniqueSet};
use crate::mis::vcm_sums::{self, PartialSums, VcmWeights};
use crate::photon::density::PhotonDensity;
use crate::photon::{KdTree, Positioned};
use crate::profile::{self, Kind};
use crate::sampling::{Sampler, Stream};
use crate::scene::{Scene, SurfaceHit};
use crate::spectrum::{max_component, Rgb};
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::PI;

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

/// How the engine weighs its techniques (all balance heuristic, Eq. 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weighting {
    /// The constant-cost recursive partial sums: every merge counts nΦ (plain VCM).
    Fast,
    /// The general full-path evaluator with every merge counting nΦ: the same weights as
    /// `Fast`, at linear cost (a reference and a test).
    GeneralVcm,
    /// OVCM: each merge counts n_i from both sub-paths' footprints (Eq. 10).
    Ovcm { c: f32, epsilon: f32 },
    /// VCM*: each merge counts n_i from the photon density at its vertex, accumulated over
    /// iterations in a hashed grid of `cells` counters.
    VcmStar { cells: usize },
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
            radius_factor: 0.003,
            radius_alpha: 0.75,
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
}

/// `x > 0`, false for NaN: densities that fail it end the path or skip the technique.
fn is_positive(x: f32) -> bool {
    x > 0.0
}

/// Russian roulette starts at this many segments (as in the path tracer).
const ROULETTE_START: u32 = 3;

/// Light sub-paths are traced in chunks of this many, in parallel; results are concatenated
/// in chunk order, so the vertex list does not depend on the number of threads.
const LIGHT_CHUNK: usize = 256;

/// The densities of one sub-path vertex that the general evaluator needs, as seen from the
/// sub-path that traced it ("own": from its predecessor; "rev": from its successor, set once
/// the successor has sampled its next direction).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SubPathDensities {
    /// Solid-angle density, at the predecessor, of the direction to this vertex.
    pub own_w: f32,
    /// The same per area here (for a light's own vertex: its positional density × selection;
    /// for the camera: 1).
    pub own_a: f32,
    /// Solid-angle density, at the successor, of the direction back to this vertex.
    pub rev_w: f32,
    /// The same per area here.
    pub rev_a: f32,
    /// Length of the segment from the predecessor.
    pub distance_prev: f32,
    /// Cosine at the predecessor of the segment to this vertex.
    pub cos_prev: f32,
    pub delta: bool,
    /// VCM*'s photon density here (0 unless VCM* weighs).
    pub photon_density: f32,
}

impl SubPathDensities {
    /// This vertex in a full path traced from the camera.
    fn as_camera_vertex(&self) -> FullVertex {
        FullVertex {
            pdf_camera_a: self.own_a as f64,
            pdf_light_a: self.rev_a as f64,
            pdf_camera_w: self.own_w,
            pdf_light_w: self.rev_w,
            distance_prev: self.distance_prev,
            delta: self.delta,
            photon_density: self.photon_density,
        }
    }

    /// This vertex in a full path traced from the light; `distance_prev` is the distance to
    /// the full path's previous vertex (the successor on the light sub-path).
    fn as_light_vertex(&self, distance_prev: f32) -> FullVertex {
        FullVertex {
            pdf_camera_a: self.rev_a as f64,
            pdf_light_a: self.own_a as f64,
            pdf_camera_w: self.rev_w,
            pdf_light_w: self.own_w,
            distance_prev,
            delta: self.delta,
            photon_density: self.photon_density,
        }
    }
}

/// Where a light sub-path's vertices are in the vertex list, and what its source was.
#[derive(Debug, Clone, Copy, Default)]
struct LightPathInfo {
    /// Index of the source vertex (path length 0); the path runs to `end` (exclusive).
    start: u32,
    end: u32,
    /// Area of the emitting surface (0 for point lights): the light footprint's start.
    light_area: f32,
    /// Probability of having selected the light.
    selection: f32,
    /// View sub-paths can hit this light (area lights, the environment).
    hittable: bool,
    /// A distant light: its source vertex is a direction, whose density from the other side
    /// is per solid angle (no distance conversion).
    at_infinity: bool,
}

/// A light sub-path vertex: what connections and merges need, nothing more. Every vertex of
/// a light sub-path is stored, the source (path length 0) and delta vertices included, since
/// the general evaluator walks whole paths; connections and merges skip those.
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
    pub sums: PartialSums,
    pub densities: SubPathDensities,
    /// Index of this vertex in the iteration's vertex list.
    pub index: u32,
    /// Index of its light sub-path.
    pub path: u32,
}

impl LightVertex {
    /// Whether connections and merges can use this vertex.
    fn connectable(&self) -> bool {
        self.path_length > 0 && !self.densities.delta
    }
}

impl Positioned for LightVertex {
    fn position(&self) -> Vec3 {
        self.position
    }
}

/// The state of a sub-path while it is being traced.
#[derive(Debug, Clone, Copy)]
struct SubPath {
    throughput: Rgb,
    /// Segments so far, counting the one being traced.
    path_length: u32,
    /// Started on a light at a finite distance (not a sun or the environment).
    finite_light: bool,
    /// Every scattering so far was a delta event.
    specular: bool,
    sums: PartialSums,
    /// Density and cosine of the direction just sampled, for the next vertex's record.
    pending_pdf_w: f32,
    pending_cos: f32,
}

/// Per-iteration constants.
#[derive(Debug, Clone, Copy)]
struct IterationConstants {
    radius: f32,
    /// 1 / (π r² nΦ): merges divide their summed contributions by it.
    vm_normalization: f32,
    mis: VcmWeights,
    light_path_count: f32,
}

impl Vcm {
    pub fn new(settings: VcmSettings, scene: &Scene) -> Vcm {
        let (light_trace_only, use_vc, use_vm, ppm) = match settings.mode {
            Mode::LightTracing => (true, false, false, false),
            Mode::Ppm => (false, false, true, true),
            Mode::Bpm => (false, false, true, false),
            Mode::Bpt => (false, true, false, false),
            Mode::Vcm => (false, true, true, false),
        };
        let base_radius = settings.radius_factor * scene.bounds.radius;
        let techniques = TechniqueSet {
            connections: use_vc,
            light_tracing: use_vc,
            emitter_hits: true,
            merges: use_vm,
        };
        // Cells twice the initial merge radius: a few merge discs' worth of photons each.
        let density = match settings.weighting {
            Weighting::VcmStar { cells } => {
                Some(std::sync::RwLock::new(PhotonDensity::new(2.0 * base_radius, cells)))
            }
            _ => None,
        };
        Vcm { settings, techniques, light_trace_only, use_vc, use_vm, ppm, base_radius, density }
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
        }
    }
}

/// One iteration: the light sub-paths, their photon map, and the splatted light tracing.
struct VcmPass<'a> {
    engine: &'a Vcm,
    scene: &'a Scene,
    camera: &'a Camera,
    k: IterationConstants,
    light_vertices: Vec<LightVertex>,
    paths: Vec<LightPathInfo>,
    photons: Option<KdTree<LightVertex>>,
    splats: Option<Vec<Rgb>>,
    /// VCM*'s density, read-only during the camera pass.
    density: Option<std::sync::RwLockReadGuard<'a, PhotonDensity>>,
}

/// Where light tracing puts its contributions: (pixel, value) pairs and the ray counts.
type Splats<'s> = (&'s mut Vec<(u32, Rgb)>, &'s mut RayCounts);

/// What one chunk of light sub-paths produced.
#[derive(Default)]
struct LightChunk {
    vertices: Vec<LightVertex>,
    /// Vertex ranges relative to the chunk.
    paths: Vec<LightPathInfo>,
    splats: Vec<(u32, Rgb)>,
    rays: RayCounts,
    /// The general evaluator's buffers, reused by the chunk's camera connections.
    scratch: GeneralPath,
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
        let light_path_count = self.settings.light_paths.unwrap_or(camera.pixel_count()).max(1);
        let k = self.constants(iteration, light_path_count);
        let mut pass = VcmPass {
            engine: self,
            scene,
            camera,
            k,
            light_vertices: Vec::new(),
            paths: Vec::with_capacity(light_path_count),
            photons: None,
            splats: None,
            density: None,
        };
        let chunk_count = light_path_count.div_ceil(LIGHT_CHUNK);
        let chunks: Vec<LightChunk> = (0..chunk_count)
            .into_par_iter()
            .map(|c| {
                let mut chunk = LightChunk::default();
                let first = c * LIGHT_CHUNK;
                for index in first..(first + LIGHT_CHUNK).min(light_path_count) {
                    let mut sampler =
                        Sampler::new(seed, iteration as u64, Stream::Light, index as u64);
                    let start = chunk.vertices.len() as u32;
                    let mut info = pass.trace_light_path(&mut sampler, index as u32, &mut chunk);
                    info.start = start;
                    info.end = chunk.vertices.len() as u32;
                    chunk.paths.push(info);
                }
                chunk
            })
            .collect();

        let total: usize = chunks.iter().map(|c| c.vertices.len()).sum();
        pass.light_vertices.reserve(total);
        let mut splat_image =
            (self.light_trace_only || self.use_vc).then(|| vec![Rgb::ZERO; camera.pixel_count()]);
        for chunk in &chunks {
            let offset = pass.light_vertices.len() as u32;
            pass.light_vertices.extend(
                chunk
                    .vertices
                    .iter()
                    .enumerate()
                    .map(|(i, v)| LightVertex { index: offset + i as u32, ..*v }),
            );
            pass.paths.extend(chunk.paths.iter().map(|p| LightPathInfo {
                start: p.start + offset,
                end: p.end + offset,
                ..*p
            }));
            rays.add(&chunk.rays);
            if let Some(image) = splat_image.as_mut() {
                for &(pixel, value) in &chunk.splats {
                    image[pixel as usize] += value;
                }
            }
        }
        pass.splats = splat_image;
        if let Some(density) = &self.density {
            // Count this iteration's photons, then give every light vertex its density.
            if let Ok(mut grid) = density.write() {
                let photons = pass.light_vertices.iter().filter(|v| v.connectable());
                grid.add_iteration(photons.map(|v| v.position));
                pass.light_vertices.par_iter_mut().for_each(|v| {
                    v.densities.photon_density = grid.density(v.position, v.geometric_normal);
                });
            }
            pass.density = density.read().ok();
        }
        if self.use_vm {
            let photons: Vec<LightVertex> =
                pass.light_vertices.iter().filter(|v| v.connectable()).copied().collect();
            profile::count_items(Kind::PhotonMapBuild, photons.len() as u64);
            pass.photons = Some(profile::time(Kind::PhotonMapBuild, || KdTree::build(photons)));
        }
        Box::new(pass)
    }
}

impl VcmPass<'_> {
    /// Whether the technique with `s` view and `t` light vertices contributes.
    fn keeps(&self, s: u32, t: u32) -> bool {
        let settings = &self.engine.settings;
        settings.technique.is_none_or(|only| only == (s, t))
            && settings.path_length.is_none_or(|length| s + t == length + 1)
    }

    fn light_bsdf<'s>(&'s self, v: &LightVertex) -> Bsdf<'s> {
        Bsdf::new(&self.scene.materials[v.material as usize], v.shading_normal, v.geometric_normal)
    }

    // ---- light sub-paths ----------------------------------------------------------------

    /// Starts a light sub-path [tech. rep. (31)-(33)], traces it, and stores its vertices.
    fn trace_light_path(
        &self,
        sampler: &mut Sampler,
        path: u32,
        out: &mut LightChunk,
    ) -> LightPathInfo {
        let engine = self.engine;
        let u_pick = sampler.next_f32();
        let (u_pos, u_dir) = (sampler.next_2d(), sampler.next_2d());
        let mut info = LightPathInfo::default();
        let Some((_, light, pick, _)) = self.scene.lights.choose(u_pick) else { return info };
        let Some(emission) = light.sample_emission(u_pos, u_dir) else { return info };
        let emission_pdf_w = pick * emission.pdf_pos_a * emission.pdf_dir_w;
        if !is_positive(emission_pdf_w) || emission.emitted == Rgb::ZERO {
            return info;
        }
        let direct_pdf_a = pick
            * match light {
                Light::Environment(_) => emission.pdf_dir_w,
                Light::Point(_) | Light::Directional(_) => 1.0,
                Light::Triangle(_) | Light::Sphere(_) => emission.pdf_pos_a,
            };
        let surface = matches!(light, Light::Triangle(_) | Light::Sphere(_));
        info.selection = pick;
        info.hittable = surface || matches!(light, Light::Environment(_));
        info.at_infinity = emission.at_infinity;
        // The light footprint starts with the emitting area: the surface, or a distant
        // light's emission disk.
        let emits_from_area = surface || emission.at_infinity;
        info.light_area = if emits_from_area { 1.0 / emission.pdf_pos_a } else { 0.0 };
        let cos_light = if emission.at_infinity { 1.0 } else { emission.cos_at_light };
        let mut state = SubPath {
            throughput: emission.emitted * (emission.cos_at_light / emission_pdf_w),
            path_length: 1,
            finite_light: !emission.at_infinity,
            specular: true,
            sums: PartialSums::light_start(
                &self.k.mis,
                direct_pdf_a,
                emission_pdf_w,
                cos_light,
                light.is_delta(),
            ),
            // A sun's parallel beam is a delta in direction: an infinite density, which adds
            // no solid angle to the light footprint (Eq. 5).
            pending_pdf_w: if emission.delta_direction {
                f32::INFINITY
            } else {
                emission.pdf_dir_w
            },
            pending_cos: cos_light,
        };
        let normal = match light {
            Light::Triangle(l) => l.normal,
            Light::Sphere(l) => (emission.origin - l.center).normalize_or_zero(),
            _ => emission.direction,
        };
        // The source vertex: only its densities matter (the general evaluator's x_k).
        let source = LightVertex {
            position: emission.origin,
            shading_normal: normal,
            geometric_normal: normal,
            material: 0,
            wo: emission.direction,
            throughput: Rgb::ONE / (pick * emission.pdf_pos_a),
            path_length: 0,
            sums: state.sums,
            densities: SubPathDensities { own_a: direct_pdf_a, ..SubPathDensities::default() },
            index: 0,
            path,
        };
        let start = out.vertices.len();
        out.vertices.push(source);

        // Light tracing alone also sees emitters directly (s = 1, t = 1), which the other
        // modes leave to view sub-paths hitting the light.
        if engine.light_trace_only
            && surface
            && normal.dot(self.camera.position - emission.origin) > 0.0
        {
            let lit = match light {
                Light::Triangle(l) => l.radiance,
                Light::Sphere(l) => l.radiance,
                _ => Rgb::ZERO,
            };
            if self.keeps(1, 1) {
                self.splat_to_camera(&source, lit, None, (&mut out.splats, &mut out.rays));
            }
        }

        let scale = 1e-4 * (1.0 + emission.origin.abs().max_element());
        let mut ray = Ray { t_near: scale, ..Ray::new(emission.origin, emission.direction) };
        loop {
            out.rays.bounce += 1;
            let Some(hit) = self.scene.intersect(&ray) else { break };
            let wo = -ray.direction;
            let cos_fix = hit.shading_normal.dot(wo).abs();
            if cos_fix < 1e-7 {
                break;
            }
            // Distant lights' densities are per solid angle: no distance conversion.
            let per_area = state.path_length > 1 || state.finite_light;
            state.sums.after_hit(per_area.then_some(hit.distance), cos_fix);

            let material = &self.scene.materials[hit.material as usize];
            let bsdf = Bsdf::new(material, hit.shading_normal, hit.geometric_normal);
            let own_a = if per_area {
                state.pending_pdf_w * cos_fix / (hit.distance * hit.distance)
            } else {
                // A parallel beam from the disk: the disk's density projected on the surface.
                emission.pdf_pos_a * cos_fix
            };
            let vertex = LightVertex {
                position: hit.point,
                shading_normal: hit.shading_normal,
                geometric_normal: hit.geometric_normal,
                material: hit.material,
                wo,
                throughput: state.throughput,
                path_length: state.path_length,
                sums: state.sums,
                densities: SubPathDensities {
                    own_w: state.pending_pdf_w,
                    own_a,
                    rev_w: 0.0,
                    rev_a: 0.0,
                    distance_prev: hit.distance,
                    cos_prev: state.pending_cos,
                    delta: bsdf.is_delta(),
                    photon_density: 0.0, // set once the iteration's photons are counted
                },
                index: 0, // set when the chunks are joined
                path,
            };
            out.vertices.push(vertex);
            if !bsdf.is_delta()
                && (engine.use_vc || engine.light_trace_only)
                && state.path_length < engine.settings.max_depth
                && self.keeps(1, state.path_length + 1)
            {
                let splat = (&mut out.splats, &mut out.rays);
                let path = &out.vertices[start..];
                self.splat_vertex_to_camera(path, &info, &bsdf, splat, &mut out.scratch);
            }
            if state.path_length + 2 > engine.settings.max_depth {
                break;
            }
            let Some((next, rev_w)) =
                self.scatter(&bsdf, &hit, wo, &mut state, TransportMode::Importance, sampler)
            else {
                break;
            };
            // The predecessor's density as the camera side would sample it from here.
            // A distant light's source is a direction: its density stays per solid angle.
            let n = out.vertices.len();
            let here = out.vertices[n - 1].densities;
            let previous = &mut out.vertices[n - 2].densities;
            previous.rev_w = rev_w;
            previous.rev_a = toward_source_area(rev_w, &here, n - 2 == start, &info);
            ray = next;
        }
        info
    }

    /// Connects the last vertex of `path` (a light sub-path from its source) to the camera
    /// (s = 1) [tech. rep. (46)-(47)].
    fn splat_vertex_to_camera(
        &self,
        path: &[LightVertex],
        info: &LightPathInfo,
        bsdf: &Bsdf,
        out: Splats,
        scratch: &mut GeneralPath,
    ) {
        let Some(v) = path.last() else { return };
        let to_camera = (self.camera.position - v.position).normalize_or_zero();
        let eval = bsdf.eval(v.wo, to_camera, TransportMode::Importance);
        if eval.f == Rgb::ZERO {
            return;
        }
        let weighting = self.engine.settings.weighting;
        let mut weight = |camera_pdf_a: f32, pixel_pdf_w: f32, distance: f32| match weighting {
            Weighting::Fast => profile::time(Kind::Mis, || {
                vcm_sums::camera_connection_weight(
                    &self.k.mis,
                    &v.sums,
                    camera_pdf_a,
                    eval.pdf_w_rev,
                )
            }),
            _ => {
                scratch.light_tracing(
                    path,
                    info,
                    camera_pdf_a,
                    pixel_pdf_w,
                    distance,
                    eval.pdf_w_rev,
                );
                scratch.weight(self, Technique::Connection { s: 1 })
            }
        };
        self.splat_to_camera(v, eval.f, Some(&mut weight), out);
    }

    /// Splats `throughput · f · We · G` of vertex `v` into the pixel it projects to, weighted
    /// by `weight(camera_pdf_a, pixel_pdf_w, distance)` (`None`: unweighted).
    fn splat_to_camera(
        &self,
        v: &LightVertex,
        f: Rgb,
        weight: Option<&mut dyn FnMut(f32, f32, f32) -> f32>,
        (splats, rays): Splats,
    ) {
        let camera = self.camera;
        let to_camera = camera.position - v.position;
        let d2 = to_camera.length_squared();
        let distance = d2.sqrt();
        let dir = to_camera / distance;
        let Some(raster) = camera.raster_of_direction(-dir) else { return };
        let cos_to_camera = v.shading_normal.dot(dir).abs();
        // Density of the camera choosing this direction, per pixel, converted to area at p.
        let pixel_pdf_w = camera.pdf_w(-dir) * camera.pixel_count() as f32;
        let camera_pdf_a = pixel_pdf_w * cos_to_camera / d2;
        let unweighted = v.throughput * f * (camera_pdf_a / self.k.light_path_count);
        if unweighted == Rgb::ZERO || !unweighted.is_finite() {
            return;
        }
        rays.shadow += 1;
        let origin = SurfaceHit {
            point: v.position,
            geometric_normal: v.geometric_normal,
            shading_normal: v.shading_normal,
            material: 0,
            light: None,
            distance: 0.0,
        };
        if self.scene.occluded(&origin.shadow_ray_to(camera.position, None)) {
            return;
        }
        // Weighed only when visible: the general heuristics' weights cost more than the ray.
        let w = match weight {
            Some(weight) if !self.engine.light_trace_only => {
                weight(camera_pdf_a, pixel_pdf_w, distance)
            }
            _ => 1.0,
        };
        let contribution = unweighted * w;
        if contribution == Rgb::ZERO || !contribution.is_finite() {
            return;
        }
        let (x, y) = (raster.x as u32, raster.y as u32);
        if x < camera.width && y < camera.height {
            splats.push((y * camera.width + x, contribution));
        }
    }

    // ---- both sub-paths -------------------------------------------------------------------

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
        // Russian roulette by the vertex's own albedo estimate (the sample weight), so that
        // both sub-paths end at the rate their energy decays.
        if state.path_length >= ROULETTE_START {
            let survive = max_component(weight).min(1.0);
            if sampler.next_f32() >= survive {
                return None;
            }
            state.throughput /= survive;
        }
        if !state.throughput.is_finite() || state.throughput == Rgb::ZERO {
            return None;
        }
        state.path_length += 1;
        state.pending_pdf_w = sample.pdf_w_fwd;
        state.pending_cos = cos_out;
        Some((hit.spawn(sample.wi), sample.pdf_w_rev))
    }

    // ---- view sub-paths ---------------------------------------------------------------------

    fn general(&self) -> bool {
        !matches!(self.engine.settings.weighting, Weighting::Fast)
    }

    /// The state of a view sub-path starting with camera ray `ray`; `None` if the camera
    /// cannot sample it.
    fn view_start(&self, ray: &Ray) -> Option<SubPath> {
        let pixel_pdf_w = self.camera.pdf_w(ray.direction) * self.camera.pixel_count() as f32;
        is_positive(pixel_pdf_w).then(|| SubPath {
            throughput: Rgb::ONE,
            path_length: 1,
            finite_light: true,
            specular: true,
            sums: PartialSums::camera_start(&self.k.mis, pixel_pdf_w),
            pending_pdf_w: pixel_pdf_w,
            pending_cos: ray.direction.dot(self.camera.forward),
        })
    }

    fn trace_view_path(
        &self,
        mut ray: Ray,
        first: Option<SurfaceHit>,
        sampler: &mut Sampler,
        pixel: usize,
        rays: &mut RayCounts,
    ) -> Rgb {
        let engine = self.engine;
        let max_depth = engine.settings.max_depth;
        let Some(mut state) = self.view_start(&ray) else { return Rgb::ZERO };
        // The general evaluator walks whole paths: keep the view sub-path's densities, in
        // buffers that stay with the thread (no allocation per path).
        let general = self.general();
        let (mut view, mut scratch) = if general {
            VIEW_BUFFERS.with(|b| b.take())
        } else {
            (Vec::new(), GeneralPath::default())
        };
        view.clear();
        if general {
            view.push(SubPathDensities { own_a: 1.0, ..SubPathDensities::default() });
        }
        let light_path = pixel % self.paths.len().max(1);
        let mut color = Rgb::ZERO;
        let mut hit = first;
        loop {
            let Some(surface) = hit else {
                if self.keeps(state.path_length + 1, 0) {
                    let env = self.environment_radiance(&state, &ray, &view, &mut scratch);
                    color += state.throughput * env;
                }
                break;
            };
            let wo = -ray.direction;
            let cos_fix = surface.shading_normal.dot(wo).abs();
            if cos_fix < 1e-7 {
                break;
            }
            state.sums.after_hit(Some(surface.distance), cos_fix);
            let material = &self.scene.materials[surface.material as usize];
            let bsdf = Bsdf::new(material, surface.shading_normal, surface.geometric_normal);
            if general {
                view.push(self.view_densities(&state, &surface, cos_fix, &bsdf));
            }
            let ctx = ViewVertex { state: &state, surface: &surface, bsdf: &bsdf, wo, view: &view };

            let s = state.path_length + 1;
            if let Some(light) = surface.light.filter(|_| self.keeps(s, 0)) {
                color += state.throughput * self.emitter_radiance(&ctx, light, &mut scratch);
            }
            if state.path_length >= max_depth {
                break;
            }
            if !bsdf.is_delta() {
                if engine.use_vc {
                    let direct = self.next_event(&ctx, sampler, rays, &mut scratch);
                    if self.keeps(s, 1) {
                        color += state.throughput * direct;
                    }
                    color += state.throughput * self.connect(&ctx, light_path, rays, &mut scratch);
                }
                if engine.use_vm && engine.settings.technique.is_none() {
                    color += state.throughput * self.merge(&ctx, &mut scratch);
                    if engine.ppm {
                        break;
                    }
                }
            }
            let Some((next, rev_w)) =
                self.scatter(&bsdf, &surface, wo, &mut state, TransportMode::Radiance, sampler)
            else {
                break;
            };
            if general {
                set_predecessor_rev(&mut view, rev_w);
            }
            ray = next;
            rays.bounce += 1;
            hit = self.scene.intersect(&ray);
        }
        if general {
            VIEW_BUFFERS.with(|b| b.set((view, scratch)));
        }
        color
    }

    /// The densities of the view vertex `surface` just reached by `state` (its reverse
    /// densities are set by [`set_predecessor_rev`] once the next direction is sampled).
    fn view_densities(
        &self,
        state: &SubPath,
        surface: &SurfaceHit,
        cos_fix: f32,
        bsdf: &Bsdf,
    ) -> SubPathDensities {
        SubPathDensities {
            own_w: state.pending_pdf_w,
            own_a: state.pending_pdf_w * cos_fix / (surface.distance * surface.distance),
            rev_w: 0.0,
            rev_a: 0.0,
            distance_prev: surface.distance,
            cos_prev: state.pending_cos,
            delta: bsdf.is_delta(),
            photon_density: self
                .density
                .as_ref()
                .map_or(0.0, |d| d.density(surface.point, surface.geometric_normal)),
        }
    }

    /// The `--aov` probe: follows the view sub-path through delta vertices to its first
    /// vertex that can merge, and reports the footprints and the reuse factor the heuristic
    /// gives a merge there with the nearest photon (searched up to 64 merge radii away).
    fn probe(&self, mut ray: Ray, first: Option<SurfaceHit>, sampler: &mut Sampler) -> MergeProbe {
        let mut probe = MergeProbe::default();
        let Some(photons) = &self.photons else { return probe };
        let Some(mut state) = self.view_start(&ray) else { return probe };
        let mut view = vec![SubPathDensities { own_a: 1.0, ..SubPathDensities::default() }];
        let mut hit = first;
        while let Some(surface) = hit {
            let wo = -ray.direction;
            let cos_fix = surface.shading_normal.dot(wo).abs();
            if cos_fix < 1e-7 || state.path_length > self.engine.settings.max_depth {
                break;
            }
            let material = &self.scene.materials[surface.material as usize];
            let bsdf = Bsdf::new(material, surface.shading_normal, surface.geometric_normal);
            view.push(self.view_densities(&state, &surface, cos_fix, &bsdf));
            if !bsdf.is_delta() {
                let epsilon = match self.engine.settings.weighting {
                    Weighting::Ovcm { epsilon, .. } => epsilon,
                    _ => crate::footprint::DEFAULT_EPSILON,
                };
                let i = view.len() - 1;
                let mut scratch = GeneralPath::default();
                scratch.start_view(&view);
                probe.view_footprint = Some(scratch.path.footprints(epsilon)[i].0);
                let Some(photon) = nearest_photon(photons, surface.point, self.k.radius) else {
                    break;
                };
                let eval = bsdf.eval(wo, photon.wo, TransportMode::Radiance);
                let info = &self.paths[photon.path as usize];
                let path = &self.light_vertices[info.start as usize..=photon.index as usize];
                scratch.merge(&view, path, info, eval.pdf_w_fwd, eval.pdf_w_rev);
                let photon_footprint = scratch.path.footprints(epsilon)[i].1;
                scratch.reuse_factors(self);
                let reuse = scratch.reuse[i] / self.k.light_path_count as f64;
                probe.photon = Some((photon_footprint, reuse as f32));
                break;
            }
            let Some((next, rev_w)) =
                self.scatter(&bsdf, &surface, wo, &mut state, TransportMode::Radiance, sampler)
            else {
                break;
            };
            set_predecessor_rev(&mut view, rev_w);
            ray = next;
            hit = self.scene.intersect(&ray);
        }
        probe
    }

    /// An emitter hit by the view sub-path (t = 0) [tech. rep. (42)-(43)].
    fn emitter_radiance(&self, at: &ViewVertex, light: u32, scratch: &mut GeneralPath) -> Rgb {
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
        let direct_pdf_a = pick * l.pdf_direct();
        let emission_pdf_w = pick * pdf_pos * pdf_dir;
        let weight = if self.general() {
            scratch.emitter_hit(at.view, pick, pdf_pos, pdf_dir);
            scratch.weight(self, Technique::Connection { s: at.view.len() })
        } else {
            profile::time(Kind::Mis, || {
                vcm_sums::emitter_hit_weight(&state.sums, direct_pdf_a, emission_pdf_w)
            })
        };
        radiance * weight
    }

    /// The environment seen by an escaping view ray [tech. rep. (42)-(43)], called before the
    /// (absent) hit updates the partial sums: distant lights use solid-angle densities.
    fn environment_radiance(
        &self,
        state: &SubPath,
        escaped: &Ray,
        view: &[SubPathDensities],
        scratch: &mut GeneralPath,
    ) -> Rgb {
        let lights = &self.scene.lights;
        let Some((index, env)) = lights.environment_light() else { return Rgb::ZERO };
        if state.path_length == 1 {
            return env.radiance;
        }
        if self.engine.use_vm && !self.engine.use_vc {
            return if state.specular { env.radiance } else { Rgb::ZERO };
        }
        let pick = lights.selection_pmf(index);
        let (pdf_pos, pdf_dir) = env.pdf_emission();
        let weight = if self.general() {
            let light = &lights.lights[index];
            let Some(disk) = light.emission_disk_distance(escaped.origin, escaped.direction) else {
                return Rgb::ZERO;
            };
            let at =
                DistantEnd { pick, pdf_pos, pdf_dir, disk_distance: disk, delta_direction: false };
            scratch.distant_hit(view, &at, state.pending_pdf_w, state.pending_cos);
            scratch.weight(self, Technique::Connection { s: view.len() + 1 })
        } else {
            let direct_pdf_w = pick * env.pdf_incident_w();
            let emission_pdf_w = pick * pdf_pos * pdf_dir;
            profile::time(Kind::Mis, || {
                vcm_sums::emitter_hit_weight(&state.sums, direct_pdf_w, emission_pdf_w)
            })
        };
        env.radiance * weight
    }

    /// Next-event estimation (t = 1) [tech. rep. (44)-(45)].
    fn next_event(
        &self,
        at: &ViewVertex,
        sampler: &mut Sampler,
        rays: &mut RayCounts,
        scratch: &mut GeneralPath,
    ) -> Rgb {
        let (state, surface) = (at.state, at.surface);
        let u_pick = sampler.next_f32();
        let u = sampler.next_2d();
        if state.path_length + 1 > self.engine.settings.max_depth {
            return Rgb::ZERO;
        }
        let Some((_, light, pick, _)) = self.scene.lights.choose(u_pick) else { return Rgb::ZERO };
        let Some(ls) = light.sample_incident(surface.point, u) else { return Rgb::ZERO };
        if ls.arriving == Rgb::ZERO || !is_positive(ls.pdf_w) {
            return Rgb::ZERO;
        }
        let eval = at.bsdf.eval(at.wo, ls.wi, TransportMode::Radiance);
        if eval.f == Rgb::ZERO {
            return Rgb::ZERO;
        }
        let cos_to_light = ls.wi.dot(surface.shading_normal).abs();
        let bsdf_fwd_w = if ls.delta { 0.0 } else { eval.pdf_w_fwd };
        // Visibility first: the general heuristics' weights cost more than a shadow ray.
        rays.shadow += 1;
        if self.scene.occluded(&surface.shadow_ray_to_light(&ls)) {
            return Rgb::ZERO;
        }
        let weight = if self.general() {
            match light.emission_disk_distance(surface.point, ls.wi) {
                Some(disk_distance) => {
                    let end = DistantEnd {
                        pick,
                        pdf_pos: ls.emission_pdf_a,
                        pdf_dir: ls.emission_pdf_w,
                        disk_distance,
                        delta_direction: ls.delta,
                    };
                    scratch.distant_next_event(
                        at.view,
                        &end,
                        cos_to_light,
                        bsdf_fwd_w,
                        eval.pdf_w_rev,
                    );
                }
                None => scratch.next_event(
                    at.view,
                    &ls,
                    light,
                    pick,
                    cos_to_light,
                    bsdf_fwd_w,
                    eval.pdf_w_rev,
                ),
            }
            scratch.weight(self, Technique::Connection { s: at.view.len() })
        } else {
            // A point light's position is a delta: its "solid-angle density" for the ratio of
            // emission to direct sampling is d² (the area density 1 converted at distance d).
            let direct_pdf_w =
                if matches!(light, Light::Point(_)) { ls.distance * ls.distance } else { ls.pdf_w };
            profile::time(Kind::Mis, || {
                vcm_sums::next_event_weight(
                    &self.k.mis,
                    &state.sums,
                    pick,
                    direct_pdf_w,
                    ls.emission_pdf_a * ls.emission_pdf_w,
                    cos_to_light,
                    ls.cos_at_light,
                    bsdf_fwd_w,
                    eval.pdf_w_rev,
                )
            })
        };
        eval.f * ls.arriving * (weight * cos_to_light / (pick * ls.pdf_w))
    }

    /// Connections to the vertices of this pixel's light sub-path [tech. rep. (40)-(41)].
    fn connect(
        &self,
        at: &ViewVertex,
        light_path: usize,
        rays: &mut RayCounts,
        scratch: &mut GeneralPath,
    ) -> Rgb {
        let (state, surface) = (at.state, at.surface);
        let Some(info) = self.paths.get(light_path) else { return Rgb::ZERO };
        let path = &self.light_vertices[info.start as usize..info.end as usize];
        let mut sum = Rgb::ZERO;
        let mut batch = self.engine.settings.connection_packets.then(ShadowBatch::default);
        for (j, v) in path.iter().enumerate() {
            // Vertices are stored in order of path length.
            if v.path_length + 1 + state.path_length > self.engine.settings.max_depth {
                break;
            }
            if !v.connectable() || !self.keeps(state.path_length + 1, v.path_length + 1) {
                continue;
            }
            let to_light = v.position - surface.point;
            let d2 = to_light.length_squared();
            if !is_positive(d2) {
                continue;
            }
            let distance = d2.sqrt();
            let dir = to_light / distance;
            let camera_eval = at.bsdf.eval(at.wo, dir, TransportMode::Radiance);
            if camera_eval.f == Rgb::ZERO {
                continue;
            }
            let light_eval = self.light_bsdf(v).eval(v.wo, -dir, TransportMode::Importance);
            if light_eval.f == Rgb::ZERO {
                continue;
            }
            let cos_camera = dir.dot(surface.shading_normal).abs();
            let cos_light = dir.dot(v.shading_normal).abs();
            let geometry = cos_camera * cos_light / d2;
            let camera_pdf_a = camera_eval.pdf_w_fwd * cos_light / d2;
            let light_pdf_a = light_eval.pdf_w_fwd * cos_camera / d2;
            let unweighted = camera_eval.f * light_eval.f * v.throughput * geometry;
            if unweighted == Rgb::ZERO || !unweighted.is_finite() {
                continue;
            }
            let shadow = surface.shadow_ray_to(v.position, Some(v.geometric_normal));
            rays.shadow += 1;
            // Visibility before the weight (the general heuristics' weights cost more than a
            // shadow ray), except for packets, which trace the whole batch at the end.
            if batch.is_none() && self.scene.occluded(&shadow) {
                continue;
            }
            let weight = if self.general() {
                let link = Link {
                    distance,
                    camera_fwd_w: camera_eval.pdf_w_fwd,
                    camera_fwd_a: camera_pdf_a,
                    camera_rev_w: camera_eval.pdf_w_rev,
                    light_fwd_w: light_eval.pdf_w_fwd,
                    light_fwd_a: light_pdf_a,
                    light_rev_w: light_eval.pdf_w_rev,
                };
                scratch.connection(at.view, &path[..=j], info, &link);
                scratch.weight(self, Technique::Connection { s: at.view.len() })
            } else {
                profile::time(Kind::Mis, || {
                    vcm_sums::connection_weight(
                        &self.k.mis,
                        &state.sums,
                        &v.sums,
                        camera_pdf_a,
                        light_pdf_a,
                        camera_eval.pdf_w_rev,
                        light_eval.pdf_w_rev,
                    )
                })
            };
            let contribution = unweighted * weight;
            if !contribution.is_finite() {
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
    fn merge(&self, at: &ViewVertex, scratch: &mut GeneralPath) -> Rgb {
        let Some(photons) = &self.photons else { return Rgb::ZERO };
        let state = at.state;
        let max_depth = self.engine.settings.max_depth;
        let k = &self.k;
        let ppm = self.engine.ppm;
        let general = self.general();
        let mut sum = Rgb::ZERO;
        profile::time(Kind::PhotonQuery, || {
            photons.for_each_within(at.surface.point, k.radius, |v| {
                let length = v.path_length + state.path_length;
                if length > max_depth
                    || self.engine.settings.path_length.is_some_and(|l| l != length)
                {
                    return;
                }
                let eval = at.bsdf.eval(at.wo, v.wo, TransportMode::Radiance);
                if eval.f == Rgb::ZERO {
                    return;
                }
                let weight = if ppm {
                    1.0
                } else if general {
                    let info = &self.paths[v.path as usize];
                    let path = &self.light_vertices[info.start as usize..=v.index as usize];
                    scratch.merge(at.view, path, info, eval.pdf_w_fwd, eval.pdf_w_rev);
                    scratch.weight(self, Technique::Merge { i: at.view.len() - 1 })
                } else {
                    profile::time(Kind::Mis, || {
                        vcm_sums::merge_weight(
                            &k.mis,
                            &state.sums,
                            &v.sums,
                            eval.pdf_w_fwd,
                            eval.pdf_w_rev,
                        )
                    })
                };
                sum += eval.f * v.throughput * weight;
            })
        });
        sum * k.vm_normalization
    }
}

/// A distant light as the end x_k of a full path assembled from the view side.
struct DistantEnd {
    /// Probability of selecting the light.
    pick: f32,
    /// Density of the emission disk, per area.
    pdf_pos: f32,
    /// Density of choosing the direction, per solid angle (1 for a sun's delta).
    pdf_dir: f32,
    /// Length of the segment from the disk to x_{k−1}.
    disk_distance: f32,
    /// A sun: one direction, which view sub-paths cannot hit.
    delta_direction: bool,
}

/// The camera-side area density of the vertex before `joined` on its light sub-path (towards
/// the source), from the solid-angle density `pdf_w` at `joined`; per solid angle when that
/// vertex is a distant light's direction (`is_source` and the path starts at infinity).
fn toward_source_area(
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

/// Sets the reverse densities of the view vertex before the last one, now that the last
/// has sampled its next direction with reverse density `rev_w` (the pinhole x_0 cannot be
/// sampled from the light: it keeps 0).
fn set_predecessor_rev(view: &mut [SubPathDensities], rev_w: f32) {
    let n = view.len();
    if n >= 3 {
        let here = view[n - 1];
        view[n - 2].rev_w = rev_w;
        view[n - 2].rev_a = rev_w * here.cos_prev / (here.distance_prev * here.distance_prev);
    }
}

/// The photon nearest to `point` within `radius`, the radius doubled up to six times when
/// none is found.
fn nearest_photon(photons: &KdTree<LightVertex>, point: Vec3, radius: f32) -> Option<LightVertex> {
    let mut r = radius;
    for _ in 0..7 {
        let mut best: Option<(f32, LightVertex)> = None;
        photons.for_each_within(point, r, |v| {
            let d2 = v.position.distance_squared(point);
            if best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, *v));
            }
        });
        if let Some((_, v)) = best {
            return Some(v);
        }
        r *= 2.0;
    }
    None
}

thread_local! {
    /// The general evaluator's per-thread buffers for view sub-paths.
    static VIEW_BUFFERS: std::cell::Cell<(Vec<SubPathDensities>, GeneralPath)> =
        std::cell::Cell::new((Vec::new(), GeneralPath::default()));
}

/// A view sub-path vertex while its techniques are evaluated.
struct ViewVertex<'v> {
    state: &'v SubPath,
    surface: &'v SurfaceHit,
    bsdf: &'v Bsdf<'v>,
    wo: Vec3,
    /// The view sub-path's densities x_0 … (this vertex), for the general evaluator (empty
    /// with the fast weights).
    view: &'v [SubPathDensities],
}

/// Connection shadow rays of one view vertex, traced by Embree as packets of
/// [`SHADOW_PACKET`]; each contribution counts if its ray is unoccluded.
#[derive(Default)]
struct ShadowBatch {
    rays: [Option<(Ray, Rgb)>; SHADOW_PACKET],
    len: usize,
    sum: Rgb,
}

/// Connection shadow rays per packet: a light sub-path rarely has more vertices than this.
const SHADOW_PACKET: usize = 8;

impl ShadowBatch {
    fn push(&mut self, ray: Ray, contribution: Rgb, scene: &Scene) {
        self.rays[self.len] = Some((ray, contribution));
        self.len += 1;
        if self.len == SHADOW_PACKET {
            self.flush(scene);
        }
    }

    fn flush(&mut self, scene: &Scene) {
        if self.len == 0 {
            return;
        }
        let rays: [Ray; SHADOW_PACKET] = std::array::from_fn(|i| match self.rays[i] {
            Some((ray, _)) if i < self.len => ray,
            _ => Ray::new(Vec3::ZERO, Vec3::Z),
        });
        let valid: [bool; SHADOW_PACKET] = std::array::from_fn(|i| i < self.len);
        let blocked =
            scene.accel().occluded_packet(&rays, &valid, crate::embree::Coherence::Incoherent);
        for (slot, blocked) in self.rays.iter().zip(blocked).take(self.len) {
            if let (Some((_, contribution)), false) = (slot, blocked) {
                self.sum += *contribution;
            }
        }
        self.len = 0;
    }

    fn finish(mut self, scene: &Scene) -> Rgb {
        self.flush(scene);
        self.sum
    }
}

/// The densities of a connection segment, both ways.
struct Link {
    distance: f32,
    /// The view vertex's density of the direction to the light vertex (solid angle, area).
    camera_fwd_w: f32,
    camera_fwd_a: f32,
    /// The view vertex's density of its own predecessor, given the connection direction.
    camera_rev_w: f32,
    light_fwd_w: f32,
    light_fwd_a: f32,
    light_rev_w: f32,
}

/// A full path assembled for the general evaluator, with its buffers (reused along a path).
#[derive(Default)]
struct GeneralPath {
    path: FullPath,
    reuse: Vec<f64>,
    scratch: Vec<f64>,
}

impl GeneralPath {
    /// x_0 … from the view sub-path's densities.
    fn start_view(&mut self, view: &[SubPathDensities]) {
        self.path.vertices.clear();
        self.path.vertices.extend(view.iter().map(SubPathDensities::as_camera_vertex));
    }

    /// Appends a light sub-path, `light` running from its source to the vertex joined to the
    /// view side; the joined vertex's distance to its full-path predecessor is set later.
    fn append_light(&mut self, light: &[LightVertex], info: &LightPathInfo) {
        for m in (0..light.len()).rev() {
            let distance = light.get(m + 1).map_or(0.0, |next| next.densities.distance_prev);
            self.path.vertices.push(light[m].densities.as_light_vertex(distance));
        }
        self.set_light(info.light_area, info.selection, info.hittable);
    }

    fn set_light(&mut self, area: f32, selection: f32, hittable: bool) {
        self.path.light_area = area;
        self.path.light_selection = selection;
        self.path.light_hittable = hittable;
    }

    /// Sets vertex `i`'s light-side density from a solid-angle density at its successor:
    /// converted with the cosine and distance recorded on vertex `i + 1` of the view side.
    fn set_light_side(&mut self, i: usize, pdf_w: f32, cos: f32, distance: f32) {
        if i == 0 {
            return; // the pinhole cannot be sampled from the light
        }
        let v = &mut self.path.vertices[i];
        v.pdf_light_w = pdf_w;
        v.pdf_light_a = (pdf_w * cos / (distance * distance)) as f64;
    }

    fn set_camera_side(&mut self, i: usize, pdf_w: f32, pdf_a: f32) {
        let v = &mut self.path.vertices[i];
        v.pdf_camera_w = pdf_w;
        v.pdf_camera_a = pdf_a as f64;
    }

    /// t = 0: the view sub-path `view` (x_0 … x_k) ended on a light.
    fn emitter_hit(&mut self, view: &[SubPathDensities], pick: f32, pdf_pos: f32, pdf_dir: f32) {
        self.start_view(view);
        let k = view.len() - 1;
        let last = view[k];
        let v = &mut self.path.vertices[k];
        v.pdf_light_a = (pick * pdf_pos) as f64;
        v.delta = false; // a light source point, whatever its surface's BSDF
        self.set_light_side(k - 1, pdf_dir, last.cos_prev, last.distance_prev);
        self.set_light(1.0 / pdf_pos, pick, true);
    }

    /// t = 1: next-event estimation from the last view vertex.
    #[allow(clippy::too_many_arguments)]
    fn next_event(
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
        self.set_light(area, pick, surface);
    }

    /// x_k is a distant light's direction, reached from the last view vertex x_{k−1}
    /// (the view sub-path `view`) with solid-angle density `camera_pdf_w` along a direction
    /// at cosine `cos` to x_{k−1}'s normal. Densities of a direction are per solid angle,
    /// and the light reaches x_{k−1} with its disk's density projected there (no 1/d²).
    fn distant_end(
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
        self.set_light(1.0 / end.pdf_pos, end.pick, !end.delta_direction);
    }

    /// t = 0 on a distant light: the view sub-path `view` escaped to the environment.
    fn distant_hit(&mut self, view: &[SubPathDensities], end: &DistantEnd, pdf_w: f32, cos: f32) {
        // x_{k−2}'s light-side density was set when x_{k−1} sampled the escaping direction.
        self.distant_end(view, end, pdf_w, cos);
    }

    /// t = 1 on a distant light: next-event estimation from the last view vertex.
    fn distant_next_event(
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
    fn connection(
        &mut self,
        view: &[SubPathDensities],
        light: &[LightVertex],
        info: &LightPathInfo,
        link: &Link,
    ) {
        self.start_view(view);
        self.append_light(light, info);
        let s = view.len();
        let joined = light[light.len() - 1].densities;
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
    fn light_tracing(
        &mut self,
        light: &[LightVertex],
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
            let joined = light[light.len() - 1].densities;
            let pdf_a = toward_source_area(light_rev_w, &joined, light.len() == 2, info);
            self.set_camera_side(2, light_rev_w, pdf_a);
        }
    }

    /// A merge of the last view vertex with the last vertex of `light` (the photon).
    fn merge(
        &mut self,
        view: &[SubPathDensities],
        light: &[LightVertex],
        info: &LightPathInfo,
        camera_fwd_w: f32,
        camera_rev_w: f32,
    ) {
        self.start_view(view);
        let i = view.len() - 1;
        let photon = light[light.len() - 1].densities;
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
    fn weight(&mut self, pass: &VcmPass, technique: Technique) -> f32 {
        profile::time(Kind::Mis, || self.weight_untimed(pass, technique))
    }

    fn weight_untimed(&mut self, pass: &VcmPass, technique: Technique) -> f32 {
        let setup = MergeSetup {
            merge_area: (PI * pass.k.radius * pass.k.radius) as f64,
            light_paths: pass.k.light_path_count as f64,
        };
        let reuse = match pass.engine.settings.weighting {
            // Eq. 10 inside the weight's own walk: no pass of its own.
            Weighting::Ovcm { c, epsilon } => {
                Reuse::Ovcm { light_paths: pass.k.light_path_count, c, epsilon }
            }
            Weighting::VcmStar { .. } => {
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
    fn reuse_factors(&mut self, pass: &VcmPass) {
        let n = pass.k.light_path_count;
        let k = self.path.vertices.len();
        match pass.engine.settings.weighting {
            Weighting::Ovcm { c, epsilon } => self.path.ovcm_reuse(n, c, epsilon, &mut self.reuse),
            Weighting::VcmStar { .. } => {
                let merge_area = PI * pass.k.radius * pass.k.radius;
                self.path.vcm_star_reuse(n, merge_area, &mut self.reuse)
            }
            _ => {
                self.reuse.clear();
                self.reuse.resize(k, n as f64);
            }
        }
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
