//! Shared by the benches that need points and rays of real scenes: loading a bundled scene,
//! and tracing light and view sub-paths with the public API only (the renderer's own light
//! vertices live inside its iteration pass and are not exposed).
//!
//! The sub-paths follow the renderer's light pass (`integrator::vcm`): a light chosen by power,
//! an emission sample, BSDF sampling in the right transport mode, Russian roulette from the
//! third segment by the sample weight, at most `max_depth` segments. Only the vertices the
//! renderer stores in its photon map are kept (on a surface, not on a delta material), so the
//! positions have the photon map's distribution; only the MIS bookkeeping is left out.

#![allow(dead_code)] // each bench uses a part

use glam::Vec2;
use ovcm::embree::{Device, Ray};
use ovcm::material::{Bsdf, TransportMode};
use ovcm::sampling::{Sampler, Stream};
use ovcm::scene::loader::{load_scene_with_options, LoadOptions};
use ovcm::scene::{bundled, Scene, SurfaceHit};
use ovcm::spectrum::{max_component, Rgb};

/// Triangles of the generated meshes (big-mesh), to keep setup and memory small.
pub const GENERATED_TRIANGLES: u64 = 100_000;

/// A bundled scene, generated meshes capped at [`GENERATED_TRIANGLES`].
pub fn load(device: &Device, name: &str) -> Scene {
    let options = LoadOptions { generated_triangles: Some(GENERATED_TRIANGLES) };
    let loaded = load_scene_with_options(&bundled::bundled_scenes_dir().join(name), &options)
        .unwrap_or_else(|e| panic!("bundled scene {name}: {e}"));
    Scene::new(device, loaded.data).unwrap_or_else(|e| panic!("bundled scene {name}: {e}"))
}

/// A stored sub-path vertex: the surface, the direction back along the path, and the
/// throughput (what a merge or connection reads).
#[derive(Debug, Clone, Copy)]
pub struct PathVertex {
    pub hit: SurfaceHit,
    pub wo: glam::Vec3,
    pub throughput: Rgb,
    /// Which sub-path it is on.
    pub path: u32,
}

/// `x > 0`, false for NaN (as the renderer tests densities).
fn is_positive(x: f32) -> bool {
    x > 0.0
}

/// Follows `ray` (a sub-path's first segment) through the scene, calling `record` at each
/// non-delta surface vertex, with the renderer's scattering and roulette.
fn walk(
    scene: &Scene,
    mut ray: Ray,
    mut throughput: Rgb,
    max_depth: u32,
    mode: TransportMode,
    sampler: &mut Sampler,
    mut record: impl FnMut(&SurfaceHit, glam::Vec3, Rgb),
) {
    let mut path_length = 1;
    loop {
        let Some(hit) = scene.intersect(&ray) else { return };
        let wo = -ray.direction;
        if hit.shading_normal.dot(wo).abs() < 1e-7 {
            return;
        }
        let bsdf = Bsdf::new(
            &scene.materials[hit.material as usize],
            hit.shading_normal,
            hit.geometric_normal,
        );
        if !bsdf.is_delta() {
            record(&hit, wo, throughput);
        }
        if path_length + 2 > max_depth {
            return;
        }
        let u_lobe = sampler.next_f32();
        let Some(s) = bsdf.sample(wo, u_lobe, sampler.next_2d(), mode) else { return };
        if !is_positive(s.pdf_w_fwd) {
            return;
        }
        let weight = s.f * (s.wi.dot(hit.shading_normal).abs() / s.pdf_w_fwd);
        throughput *= weight;
        if path_length >= 3 {
            let survive = max_component(weight).min(1.0);
            if sampler.next_f32() >= survive {
                return;
            }
            throughput /= survive;
        }
        if !throughput.is_finite() || throughput == Rgb::ZERO {
            return;
        }
        path_length += 1;
        ray = hit.spawn(s.wi);
    }
}

/// The photon-map vertices of `paths` light sub-paths of iteration `iteration` (as the
/// renderer's light pass stores them, minus the MIS data), in path order.
pub fn light_vertices(scene: &Scene, paths: usize, seed: u64, iteration: u32) -> Vec<PathVertex> {
    let max_depth = scene.max_depth;
    let mut out = Vec::with_capacity(paths * 4);
    for index in 0..paths {
        let mut sampler = Sampler::new(seed, iteration as u64, Stream::Light, index as u64);
        let u_pick = sampler.next_f32();
        let (u_pos, u_dir) = (sampler.next_2d(), sampler.next_2d());
        let Some((_, light, pick, _)) = scene.lights.choose(u_pick) else { continue };
        let Some(e) = light.sample_emission(u_pos, u_dir) else { continue };
        let pdf = pick * e.pdf_pos_a * e.pdf_dir_w;
        if !is_positive(pdf) || e.emitted == Rgb::ZERO {
            continue;
        }
        let scale = 1e-4 * (1.0 + e.origin.abs().max_element());
        let ray = Ray { t_near: scale, ..Ray::new(e.origin, e.direction) };
        let throughput = e.emitted * (e.cos_at_light / pdf);
        let path = index as u32;
        walk(
            scene,
            ray,
            throughput,
            max_depth,
            TransportMode::Importance,
            &mut sampler,
            |hit, wo, throughput| out.push(PathVertex { hit: *hit, wo, throughput, path }),
        );
    }
    out
}

/// The vertices of one view sub-path per pixel of a `width`×`height` image (jittered in the
/// pixel), where VCM merges and connects, in pixel order.
pub fn view_vertices(
    scene: &Scene,
    width: u32,
    height: u32,
    seed: u64,
    iteration: u32,
) -> Vec<PathVertex> {
    let camera = scene.camera(width, height);
    let max_depth = scene.max_depth;
    let mut out = Vec::with_capacity((width * height) as usize * 3);
    for pixel in 0..width * height {
        let mut sampler = Sampler::new(seed, iteration as u64, Stream::Camera, pixel as u64);
        let raster = Vec2::new((pixel % width) as f32, (pixel / width) as f32) + sampler.next_2d();
        let ray = camera.generate_ray(raster);
        walk(
            scene,
            ray,
            Rgb::ONE,
            max_depth,
            TransportMode::Radiance,
            &mut sampler,
            |hit, wo, throughput| out.push(PathVertex { hit: *hit, wo, throughput, path: pixel }),
        );
    }
    out
}
