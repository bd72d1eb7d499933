//! Light sub-paths: tracing and storing them, and light tracing (s = 1) splatted into the
//! camera.

use super::record::SubPathRecorder;
use super::vertex::{LightEnd, LightPathInfo, LightVertex, SubPath, SubPathDensities};
use super::weights::{CameraLink, Weights};
use super::{is_positive, RayCounts, VcmPass, LIGHT_CHUNK};
use crate::embree::Ray;
use crate::footprint::Footprint;
use crate::light::Light;
use crate::material::{Bsdf, LocalBsdf, TransportMode};
use crate::mis::prepared_side::{PathSteps, Predecessor, PreparedSide};
use crate::mis::vcm_sums::PartialSums;
use crate::sampling::Sampler;
use crate::scene::SurfaceHit;
use crate::spectrum::{contributes, Rgb};
use rayon::iter::{IndexedParallelIterator, ParallelIterator};
use rayon::slice::ParallelSliceMut;

/// Where light tracing puts its contributions: the chunk's splats and its ray counts.
pub(super) type Splats<'s> = (&'s mut SplatBands, &'s mut RayCounts);

/// What one chunk of light sub-paths produced. The chunks are the iteration's store of light
/// vertices: nothing is concatenated or copied after they are traced.
#[derive(Default)]
pub(super) struct LightChunk {
    pub(super) vertices: Vec<LightVertex>,
    /// The vertices' MIS densities, index for index, when the split or the general evaluator
    /// weighs (empty with the constant-cost weights, which do not read them).
    pub(super) densities: Vec<SubPathDensities>,
    /// The split evaluator's prepared light sides (OVCM at δ = 0, the uniform count): each
    /// stored vertex's, index for index, which its photon copies and its connections and
    /// light tracing read, and the predecessors they refer to (`crate::mis::prepared_side`);
    /// empty with the other weights.
    pub(super) photon_sides: Vec<PreparedSide>,
    pub(super) predecessors: Vec<Predecessor>,
    /// The split evaluator's scratch for one sub-path's steps while its photons are prepared.
    pub(super) path_steps: PathSteps,
    /// Vertex ranges relative to the chunk.
    pub(super) paths: Vec<LightPathInfo>,
    pub(super) splats: SplatBands,
    pub(super) rays: RayCounts,
}

impl LightChunk {
    /// The stored vertex `index` of this chunk's sub-path `info` as the light side of a
    /// technique.
    pub(super) fn end<'c>(&'c self, info: &'c LightPathInfo, index: usize) -> LightEnd<'c> {
        let vertex = &self.vertices[index];
        let source = info.densities as usize;
        let end = source + vertex.path_length as usize;
        let path = self.densities.get(source..=end).unwrap_or_default();
        let prepared = self.photon_sides.get(index).map(|side| (side, &self.predecessors[..]));
        LightEnd { vertex, path, info, prepared }
    }
}

/// Bands of the image whose splats are summed in parallel.
const SPLAT_BANDS: usize = 16;

/// Light tracing's contributions of one chunk, as (pixel, value), by band of the image (a
/// range of pixel indices): the bands are then summed in parallel, and each pixel still adds
/// its contributions in chunk order and, within a chunk, in the order they were made — the
/// order of one serial pass over the chunks, whatever the number of threads.
#[derive(Default)]
pub(super) struct SplatBands {
    bands: Vec<Vec<(u32, Rgb)>>,
    band_pixels: u32,
}

/// The number of pixels of a splat band of an image of `pixels` pixels.
fn band_pixels(pixels: usize) -> usize {
    pixels.div_ceil(SPLAT_BANDS).max(1)
}

impl SplatBands {
    /// Empties the bands (keeping their allocations) for an image of `pixels` pixels.
    pub(super) fn reset(&mut self, pixels: usize) {
        self.bands.resize_with(SPLAT_BANDS, Vec::new);
        self.bands.iter_mut().for_each(Vec::clear);
        self.band_pixels = band_pixels(pixels) as u32;
    }

    // Always inlined: with the cheaper tests in `splat_to_camera` LLVM keeps this out of line
    // (`#[inline]` does not change that), and the call costs about as much as the push.
    #[inline(always)]
    fn push(&mut self, pixel: u32, value: Rgb) {
        self.bands[(pixel / self.band_pixels) as usize].push((pixel, value));
    }
}

/// Adds the splats of `chunks` (each [`SplatBands::reset`] for this image) into `image`, the
/// bands in parallel.
pub(super) fn add_splats(chunks: &[LightChunk], image: &mut [Rgb]) {
    let band = band_pixels(image.len());
    image.par_chunks_mut(band).enumerate().for_each(|(b, pixels)| {
        let first = (b * band) as u32;
        for chunk in chunks {
            for &(pixel, value) in &chunk.splats.bands[b] {
                pixels[(pixel - first) as usize] += value;
            }
        }
    });
}

impl<W: Weights> VcmPass<'_, W> {
    /// Starts a light sub-path [tech. rep. (31)-(33)], traces it, and stores its vertices,
    /// and what `recorder` keeps of their densities; light tracing's weights use `scratch`.
    pub(super) fn trace_light_path<R: SubPathRecorder>(
        &self,
        sampler: &mut Sampler,
        path: u32,
        out: &mut LightChunk,
        (recorder, scratch): (&R, &mut W::Scratch),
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
            delta: false,
            sums: state.sums,
            path,
        };
        let start = out.densities.len();
        out.path_steps.restart();
        recorder.light_source(&mut out.densities, || SubPathDensities {
            own_a: direct_pdf_a,
            footprint: Footprint::start(info.light_area),
            ..SubPathDensities::default()
        });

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
            let bsdf = Bsdf::new(material, hit.shading_normal, hit.geometric_normal).with_wo(wo);
            let delta = bsdf.is_delta();
            recorder.light_vertex(
                &mut out.densities,
                || SubPathDensities {
                    own_w: state.pending_pdf_w,
                    own_a: if per_area {
                        state.pending_pdf_w * cos_fix / (hit.distance * hit.distance)
                    } else {
                        // A parallel beam from the disk: the disk's density projected on the
                        // surface.
                        emission.pdf_pos_a * cos_fix
                    },
                    rev_w: 0.0,
                    rev_a: 0.0,
                    distance_prev: hit.distance,
                    cos_prev: state.pending_cos,
                    delta,
                    photon_density: 0.0, // set once the iteration's photons are counted
                    ..SubPathDensities::default()  // the recorder grows the footprint
                },
                !per_area,
            );
            // Every vertex past the source that is not a delta is stored (connections and merges
            // use it), and light tracing reads it from the store: built in place, it is not
            // copied there.
            if !delta {
                out.vertices.push(LightVertex {
                    position: hit.point,
                    shading_normal: hit.shading_normal,
                    geometric_normal: hit.geometric_normal,
                    material: hit.material,
                    wo,
                    throughput: state.throughput,
                    path_length: state.path_length,
                    delta,
                    sums: state.sums,
                    path,
                });
                self.weights.prepare_light_vertex(out, &info, start);
                if !self.defers_light_tracing() && self.light_traces(state.path_length) {
                    let LightChunk {
                        densities,
                        splats,
                        rays,
                        vertices,
                        photon_sides,
                        predecessors,
                        ..
                    } = &mut *out;
                    // The side just prepared, if the weights prepare sides (they follow the
                    // stored vertices one for one).
                    let prepared = match photon_sides.last() {
                        Some(side) if photon_sides.len() == vertices.len() => {
                            Some((side, &predecessors[..]))
                        }
                        _ => None,
                    };
                    if let Some(vertex) = vertices.last() {
                        let path = &densities[start..];
                        let joined = LightEnd { vertex, path, info: &info, prepared };
                        self.splat_vertex_to_camera(joined, &bsdf, (splats, rays), &mut *scratch);
                    }
                }
            }
            if state.path_length + 2 > engine.settings.max_depth {
                break;
            }
            let mode = TransportMode::Importance;
            let Some(rev_w) = self.scatter((&bsdf, &hit), &mut state, mode, sampler, &mut ray)
            else {
                break;
            };
            recorder.light_scattered(&mut out.densities, start, rev_w, &info);
        }
        info
    }

    /// Whether a light vertex of `path_length` segments is connected to the camera (s = 1).
    fn light_traces(&self, path_length: u32) -> bool {
        let engine = self.engine;
        (engine.use_vc || engine.light_trace_only)
            && path_length < engine.settings.max_depth
            && self.keeps(1, path_length + 1)
    }

    /// Whether light tracing waits for the iteration's photon densities. VCM\*'s reuse
    /// factors (n_i = nΦ·m·d_i / Σd over the path's mergeable vertices) read the density at
    /// every light vertex; weighed while the paths are traced, before the photons are
    /// counted, light tracing would see ρ = 0 everywhere while the path's other techniques
    /// see the counted ρ, and the weights of a path would not sum to one.
    pub(super) fn defers_light_tracing(&self) -> bool {
        self.engine.density.is_some()
    }

    /// Light tracing (s = 1) of the stored vertices of `chunk`, once their densities are
    /// complete: the same connections, in the same order, as while tracing.
    pub(super) fn light_trace_stored(&self, chunk: &mut LightChunk) {
        let LightChunk { vertices, densities, paths, splats, rays, .. } = chunk;
        let scratch = &mut W::Scratch::default();
        for v in vertices.iter().filter(|v| self.light_traces(v.path_length)) {
            let info = &paths[v.path as usize % LIGHT_CHUNK];
            let source = info.densities as usize;
            let path = &densities[source..=source + v.path_length as usize];
            let bsdf = self.light_bsdf(v);
            let joined = LightEnd { vertex: v, path, info, prepared: None };
            self.splat_vertex_to_camera(joined, &bsdf, (&mut *splats, &mut *rays), scratch);
        }
    }

    /// Connects the light vertex of `joined` (its densities from its source empty with the
    /// constant-cost weights) to the camera (s = 1) [tech. rep. (46)-(47)].
    pub(super) fn splat_vertex_to_camera(
        &self,
        joined: LightEnd,
        bsdf: &LocalBsdf,
        out: Splats,
        scratch: &mut W::Scratch,
    ) {
        let v = joined.vertex;
        let to_camera = (self.camera.position - v.position).normalize_or_zero();
        let eval = bsdf.eval(to_camera, TransportMode::Importance);
        if eval.f == Rgb::ZERO {
            return;
        }
        let mut weight = |camera_pdf_a: f32, pixel_pdf_w: f32, distance: f32| {
            let light_rev_w = eval.pdf_w_rev;
            let link = CameraLink { joined, camera_pdf_a, pixel_pdf_w, distance, light_rev_w };
            self.weights.light_tracing(&link, scratch)
        };
        self.splat_to_camera(v, eval.f, Some(&mut weight), out);
    }

    /// Splats `throughput · f · We · G` of vertex `v` into the pixel it projects to, weighted
    /// by `weight(camera_pdf_a, pixel_pdf_w, distance)` (`None`: unweighted).
    pub(super) fn splat_to_camera(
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
        if !contributes(unweighted) {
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
        if !contributes(contribution) {
            return;
        }
        // The bounds tested on the raster itself, then the conversions: `!(r >= w)` is
        // `r as u32 < w` for every r, NaN included (it converts to 0), and LLVM no longer
        // converts four lanes, each clamped, before the test.
        let (width, height) = (camera.width as f32, camera.height as f32);
        #[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN must pass, as its conversion does
        let inside = !(raster.x >= width) && !(raster.y >= height);
        if inside {
            let (x, y) = (raster.x as u32, raster.y as u32);
            splats.push(y * camera.width + x, contribution);
        }
    }
}
