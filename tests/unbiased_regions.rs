//! Unbiasedness of the bidirectional family, region by region, on the classic Cornell box
//! (`scenes/cornell-blocks`: two diffuse blocks of tilted quads that face the walls).
//!
//! One image mean hides a bias that only some surfaces have: an earlier bug lost connections
//! whose shadow rays ended between two surfaces facing each other (a block face and a wall),
//! which left the image mean 0.16 % low (z ≈ −3) but block faces and walls 0.3–0.5 % low.
//! So these tests compare region means, each with its standard error from the film's
//! per-pixel variances, at a precision of about 0.1–0.2 % per region: the full images at a
//! fixed max depth, and the images of one path length at a time (the sum of the strategy
//! images of that length), where the inner connections carry a larger share.

mod common;

use common::*;
use glam::Vec3;
use ovcm::film::Film;
use ovcm::integrator::Algorithm;
use ovcm::render::RenderSettings;
use ovcm::spectrum::Rgb;

const SIZE: u32 = 16;

fn cornell_blocks() -> ovcm::scene::SceneData {
    let path = ovcm::scene::bundled::resolve_scene(Some("cornell-blocks")).expect("bundled");
    let mut data = ovcm::scene::loader::load_scene(&path).expect("loads");
    data.camera.width = SIZE;
    data.camera.height = SIZE;
    data
}

/// Four quadrants below the rows that see the light (rows 0–2 at 16²: the emitter's edge
/// there is noise that would swamp the regions' standard errors), and their union.
const REGIONS: [(u32, u32, u32, u32); 5] =
    [(0, 3, 8, 9), (8, 3, 16, 9), (0, 9, 8, 16), (8, 9, 16, 16), (0, 3, 16, 16)];

fn region_stats(film: &Film) -> Vec<(f64, f64)> {
    rectangle_means(film, SIZE, &REGIONS)
}

/// Asserts every region of `film` is within 3 combined standard errors of `reference`, and
/// that the comparison is as precise as it claims (`max_relative_se` per region). Prints the
/// table (`--nocapture`), since the margins are what a change to the engine should watch.
fn assert_agrees(film: &Film, reference: &[(f64, f64)], max_relative_se: f64, label: &str) {
    for (k, ((m, se), &(m_ref, se_ref))) in
        region_stats(film).into_iter().zip(reference).enumerate()
    {
        assert!(m_ref > 0.0, "{label}, region {k}: the reference is black");
        let combined = (se * se + se_ref * se_ref).sqrt();
        let (relative, z) = (m / m_ref - 1.0, (m - m_ref) / combined);
        eprintln!(
            "{label}, region {k}: {:+.3} % (z = {z:+.2}, combined standard error {:.3} %)",
            100.0 * relative,
            100.0 * combined / m_ref
        );
        assert!(
            combined / m_ref < max_relative_se,
            "{label}, region {k}: relative standard error {:.3} % is too coarse",
            100.0 * combined / m_ref
        );
        assert!(
            z.abs() < 3.0,
            "{label}, region {k}: {m:.6} vs path tracing {m_ref:.6} ({:+.3} %, z = {z:+.2})",
            100.0 * relative
        );
    }
}

fn render_with(
    algorithm: Algorithm,
    spp: u32,
    max_depth: u32,
    seed: u64,
    tune: impl FnOnce(&mut RenderSettings),
) -> Film {
    render_tuned(cornell_blocks(), algorithm, spp, max_depth, seed, 2, tune).film
}

#[test]
fn bidirectional_images_match_path_tracing_per_region() {
    let max_depth = 5;
    let reference = region_stats(&render_with(Algorithm::Pt, 8192, max_depth, 1, |_| {}));
    for (algorithm, spp) in [
        (Algorithm::Bpt, 2048),
        (Algorithm::Vcm, 2048),
        (Algorithm::Ovcm, 1536),
        (Algorithm::VcmStar, 1536),
        (Algorithm::VcmCorr, 1536),
    ] {
        let film = render_with(algorithm, spp, max_depth, 2, |_| {});
        assert_agrees(&film, &reference, 0.0035, &format!("{algorithm}, max depth {max_depth}"));
    }
    // OVCM's windowed footprints (issue 23, step 4): other counts, still a function of the
    // full path, so the same image.
    let film = render_with(Algorithm::Ovcm, 1536, max_depth, 2, |s| s.heuristics.ovcm_window = 1);
    assert_agrees(&film, &reference, 0.0035, &format!("ovcm window 1, max depth {max_depth}"));
}

#[test]
fn paths_of_one_length_match_path_tracing_per_region() {
    // Paths of exactly 4 segments: the sum of the strategy images (s, t) with s + t − 1 = 4
    // (and, for VCM, the merges of that length), against path tracing's. The inner
    // connections (3, 2) and (2, 3) carry about half of it; the lost connections of the
    // shadow-ray bug left this image 1.1 % low (z ≈ −5 here), the full image only 0.2 %.
    let length = 4;
    let only = |s: &mut RenderSettings| s.path_length = Some(length);
    let reference = region_stats(&render_with(Algorithm::Pt, 16384, length, 3, only));
    for algorithm in [Algorithm::Bpt, Algorithm::Vcm] {
        let film = render_with(algorithm, 4096, length, 4, only);
        assert_agrees(&film, &reference, 0.006, &format!("{algorithm}, length {length}"));
    }
}

#[test]
fn path_length_images_add_up_to_the_full_image() {
    // The same seed draws the same paths whatever is kept, so the images of lengths 1..=D
    // must sum to the image at max depth D, for path tracing and for the engine.
    let max_depth = 4;
    for algorithm in [Algorithm::Pt, Algorithm::Bpt, Algorithm::Vcm] {
        let full = render_with(algorithm, 4, max_depth, 9, |_| {}).mean();
        let mut sum = vec![Rgb::ZERO; full.len()];
        for length in 1..=max_depth {
            let image =
                render_with(algorithm, 4, max_depth, 9, |s| s.path_length = Some(length)).mean();
            assert!(
                image.iter().any(|c| c.max_element() > 0.0),
                "{algorithm}: paths of length {length} are black"
            );
            for (acc, c) in sum.iter_mut().zip(&image) {
                *acc += *c;
            }
        }
        if algorithm == Algorithm::Bpt {
            // The only path of one segment is the emitter seen directly: strategy (2, 0).
            let direct = render_with(algorithm, 4, max_depth, 9, |s| s.technique = Some((2, 0)));
            let one = render_with(algorithm, 4, max_depth, 9, |s| s.path_length = Some(1));
            assert!(direct.mean() == one.mean(), "strategy (2, 0) is not the paths of length 1");
        }
        for (i, (a, b)) in sum.iter().zip(&full).enumerate() {
            let tolerance = 1e-4 * b.max_element().max(1e-2);
            assert!(
                (*a - *b).abs().max_element() <= tolerance,
                "{algorithm}, pixel {i}: lengths sum to {a}, full image {b}"
            );
        }
    }
}

#[test]
fn shadow_rays_between_facing_surfaces_reach_grazing_targets() {
    // The bug's mechanism, without Monte Carlo: a floor and a ceiling 0.1 apart, connected
    // from x on the floor to y on the ceiling 1.0 away sideways (cosine 0.1 at y). Nothing is
    // in between, so the connection must be visible, and so must the reverse one.
    let mut data = empty_scene(camera(Vec3::new(0.0, 0.05, 3.0), Vec3::ZERO, Vec3::Y, 4));
    let m = add_material(
        &mut data,
        "white",
        ovcm::material::Material::Diffuse { albedo: Rgb::splat(0.5) },
    );
    let plane = |y: f32, towards: Vec3| {
        let s = 10.0;
        let corners =
            [Vec3::new(-s, y, -s), Vec3::new(s, y, -s), Vec3::new(s, y, s), Vec3::new(-s, y, s)];
        quad("plane", corners, towards, m, Rgb::ZERO)
    };
    data.meshes = vec![plane(0.0, Vec3::Y), plane(0.1, Vec3::ZERO)];
    let device = ovcm::embree::Device::new().expect("Embree device");
    let scene = ovcm::scene::Scene::new(&device, data).expect("scene builds");
    let hit = |from: Vec3, direction: Vec3| {
        scene.intersect(&ovcm::embree::Ray::new(from, direction)).expect("the plane is hit")
    };
    let x = hit(Vec3::new(0.0, 0.05, 0.0), Vec3::NEG_Y);
    let y = hit(Vec3::new(1.0, 0.05, 0.0), Vec3::Y);
    assert!((x.point.y - 0.0).abs() < 1e-6 && (y.point.y - 0.1).abs() < 1e-6);
    for (from, to) in [(&x, &y), (&y, &x)] {
        let ray = from.shadow_ray_to(to.point, Some(to.geometric_normal));
        assert!(
            !scene.occluded(&ray),
            "{:?} -> {:?}: the target occludes itself",
            from.point,
            to.point
        );
        // The segment ends short of the target, on the side it was reached from.
        let end = ray.at(ray.t_far);
        assert!((end - to.point).length() < 1e-3);
        assert!(
            (end - to.point).dot(to.geometric_normal)
                * (from.point - to.point).dot(to.geometric_normal)
                > 0.0
        );
    }
}
