//! Russian roulette through glass (found on `scenes/smallvcm-4`, issue 17, docs/results.md §6).
//!
//! A refraction in radiance mode carries the factor `(n_wo/n_wi)²` (1/1.6² = 0.39 into glass of
//! index 1.6), which the crossing back out undoes. Roulette that read it as an albedo let a
//! view path entering glass survive with probability 0.39 and the survivors carry 2.56 times
//! the throughput: unbiased, but on smallvcm-4 it doubled the path tracer's pixel variance on
//! the walls and gave the bidirectional images fireflies in the glass and mirror spheres.
//!
//! The scene makes that visible in one sample: two clear glass spheres in a row under a
//! uniform environment of radiance 1, nothing else. Every path a camera ray can take (Fresnel
//! reflections, refractions in and out, each of weight 1 after the scalings cancel) ends in the
//! environment with value exactly 1, so every pixel must be 1 whatever the seed: a path
//! entering the second sphere has ≥ 3 segments (roulette is on) and must survive it for sure.

mod common;

use common::*;
use glam::Vec3;
use ovcm::integrator::Algorithm;
use ovcm::material::Material;
use ovcm::scene::{LightData, SceneData, Sphere};
use ovcm::spectrum::Rgb;

const SIZE: u32 = 8;

fn two_glass_spheres() -> SceneData {
    let mut cam = camera(Vec3::new(0.0, 0.0, -4.0), Vec3::ZERO, Vec3::Y, SIZE);
    // Narrow enough that every primary ray hits the first sphere.
    cam.vertical_fov_degrees = 20.0;
    let mut data = empty_scene(cam);
    let glass = add_material(&mut data, "glass", Material::Dielectric { ior: 1.6, tint: Rgb::ONE });
    for (name, z) in [("front sphere", 0.0), ("back sphere", 2.5)] {
        data.spheres.push(Sphere {
            name: name.into(),
            center: Vec3::new(0.0, 0.0, z),
            radius: 1.0,
            material: glass,
            emission: Rgb::ZERO,
        });
    }
    data.lights.push(LightData::Environment { radiance: Rgb::ONE });
    data
}

/// The largest deviation of a pixel from 1 (every pixel of every iteration is 1 exactly).
fn worst_pixel(algorithm: Algorithm) -> f32 {
    // Longer than any path that matters: each extra bounce inside a sphere is a Fresnel
    // reflection of probability ≤ 0.2 (no total internal reflection in a sphere entered
    // from outside).
    let film = render(two_glass_spheres(), algorithm, 4, 64, 7, 1).film;
    film.mean().iter().map(|p| (*p - Rgb::ONE).abs().max_element()).fold(0.0, f32::max)
}

#[test]
fn path_tracing_keeps_every_path_through_glass() {
    let worst = worst_pixel(Algorithm::Pt);
    assert!(worst < 1e-4, "a pixel is off 1 by {worst}: roulette cut a path through glass");
}

#[test]
fn bidirectional_view_paths_keep_every_path_through_glass() {
    for algorithm in [Algorithm::Bpt, Algorithm::Vcm] {
        let worst = worst_pixel(algorithm);
        assert!(worst < 1e-4, "{algorithm:?}: a pixel is off 1 by {worst}");
    }
}
