//! pbrt-v4 scene files: the bundled cornell-blocks written as pbrt-v4 (three ways) loads into
//! the same scene as its TOML and renders the same image; a scene with one light on one side
//! is not mirrored; and bad input is an error naming file:line:column, never a panic.

mod common;

use common::*;
use glam::Vec3;
use ovcm::integrator::Algorithm;
use ovcm::scene::loader::{load_scene_with_warnings, LoadedScene};
use ovcm::scene::{bundled, SceneData};
use std::path::PathBuf;

const SIZE: u32 = 16;

fn pbrt_dir() -> PathBuf {
    bundled::bundled_scenes_dir().join("cornell-blocks").join("pbrt")
}

fn toml_scene() -> SceneData {
    let path = bundled::resolve_scene(Some("cornell-blocks")).expect("bundled");
    load_scene_with_warnings(&path).expect("loads").data
}

fn pbrt_scene(file: &str) -> LoadedScene {
    load_scene_with_warnings(&pbrt_dir().join(file)).expect("the pbrt file loads")
}

const VARIANTS: [&str; 4] = [
    "cornell-blocks.pbrt",
    "cornell-blocks-ply.pbrt",
    "cornell-blocks-camera.pbrt",
    "cornell-blocks-instanced.pbrt",
];

/// Every triangle as (its corners from the lowest one on, keeping the winding; albedo;
/// emission), sorted: equal lists mean the same oriented surfaces with the same materials.
/// Instances count as the triangles they place (wound so that their winding normal is the
/// instance's transformed normal, as the renderer sees them).
fn surfaces(data: &SceneData) -> Vec<[f32; 15]> {
    let mut out = Vec::new();
    let mut placed: Vec<(&ovcm::scene::Mesh, glam::Mat4)> =
        data.meshes.iter().map(|m| (m, glam::Mat4::IDENTITY)).collect();
    for i in &data.instancing.instances {
        for m in &data.instancing.prototypes[i.prototype as usize].meshes {
            placed.push((m, i.world_from_object));
        }
    }
    for (m, transform) in placed {
        let albedo = match data.materials[m.material as usize] {
            ovcm::material::Material::Diffuse { albedo } => albedo,
            ref other => panic!("cornell-blocks is diffuse, got {other:?}"),
        };
        let swaps = glam::Mat3::from_mat4(transform).determinant() < 0.0;
        for t in &m.triangles {
            let mut p = t.map(|i| transform.transform_point3(m.positions[i as usize]));
            if swaps {
                p.swap(1, 2);
            }
            let key = |v: Vec3| (v.x, v.y, v.z);
            let first = (0..3).min_by(|&a, &b| key(p[a]).partial_cmp(&key(p[b])).unwrap()).unwrap();
            let mut row = [0.0; 15];
            for k in 0..3 {
                row[3 * k..3 * k + 3].copy_from_slice(&p[(first + k) % 3].to_array());
            }
            row[9..12].copy_from_slice(&albedo.to_array());
            row[12..15].copy_from_slice(&m.emission.to_array());
            out.push(row);
        }
    }
    out.sort_by(|a, b| a.partial_cmp(b).unwrap());
    out
}

#[test]
fn the_pbrt_versions_load_into_the_toml_scene() {
    let toml = toml_scene();
    let expected = surfaces(&toml);
    for file in VARIANTS {
        let loaded = pbrt_scene(file);
        assert!(loaded.warnings.is_empty(), "{file}: {:?}", loaded.warnings);
        let data = &loaded.data;
        let got = surfaces(data);
        assert_eq!(got.len(), expected.len(), "{file}");
        for (g, e) in got.iter().zip(&expected) {
            let worst = g.iter().zip(e).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(worst < 1e-5, "{file}: {g:?} vs {e:?}");
        }
        let (c, t) = (&data.camera, &toml.camera);
        let dir = |c: &ovcm::scene::CameraData| (c.look_at - c.position).normalize();
        assert!((c.position - t.position).length() < 1e-5, "{file}: {c:?}");
        assert!((dir(c) - dir(t)).length() < 1e-5, "{file}: {c:?}");
        assert!((c.up.normalize() - t.up.normalize()).length() < 1e-5, "{file}: {c:?}");
        assert!((c.vertical_fov_degrees - t.vertical_fov_degrees).abs() < 1e-3, "{file}");
        assert_eq!(data.max_depth, toml.max_depth, "{file}");
        assert_eq!(data.test_resolution, toml.test_resolution, "{file}");
        assert_eq!(loaded.file_defaults.spp, Some(64));
    }
    let instanced = pbrt_scene("cornell-blocks-instanced.pbrt").data;
    assert_eq!(instanced.instancing.instances.len(), 2);
    assert_eq!(instanced.meshes.iter().map(|m| m.triangles.len()).sum::<usize>(), 12);
    // The PLY variant read its Included file and eight PLY files.
    assert_eq!(pbrt_scene("cornell-blocks-ply.pbrt").files.len(), 10);
}

/// Region means (and standard errors) of a PT render at SIZE².
fn regions(mut data: SceneData, spp: u32, seed: u64) -> Vec<(f64, f64)> {
    data.camera.width = SIZE;
    data.camera.height = SIZE;
    let max_depth = data.max_depth;
    let film = render(data, Algorithm::Pt, spp, max_depth, seed, 2).film;
    // Below the rows that see the light (its edge is noise), four quadrants and their union.
    rectangle_means(
        &film,
        SIZE,
        &[(0, 3, 8, 9), (8, 3, 16, 9), (0, 9, 8, 16), (8, 9, 16, 16), (0, 3, 16, 16)],
    )
}

#[test]
fn the_pbrt_versions_render_the_toml_image() {
    let spp = 1024;
    let reference = regions(toml_scene(), spp, 1);
    for (k, file) in VARIANTS.iter().enumerate() {
        let got = regions(pbrt_scene(file).data, spp, 100 + k as u64);
        for (r, ((m, se), (m_ref, se_ref))) in got.iter().zip(&reference).enumerate() {
            let combined = (se * se + se_ref * se_ref).sqrt();
            let z = (m - m_ref) / combined;
            eprintln!(
                "{file}, region {r}: {:+.3} % (z = {z:+.2}, se {:.3} %)",
                100.0 * (m / m_ref - 1.0),
                100.0 * combined / m_ref
            );
            assert!(combined / m_ref < 0.01, "{file}, region {r}: too coarse a comparison");
            assert!(z.abs() < 3.0, "{file}, region {r}: {m} vs {m_ref} (z = {z:.2})");
        }
    }
}

/// A black room-less scene with one emitter facing the camera at world x = +1.
fn asymmetric(camera_prefix: &str) -> String {
    format!(
        "{camera_prefix}LookAt 0 0 -5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" 40\n\
         Film \"rgb\" \"integer xresolution\" {SIZE} \"integer yresolution\" {SIZE}\nWorldBegin\n\
         AttributeBegin\n  AreaLightSource \"diffuse\" \"rgb L\" [1 1 1]\n\
         # Wound so that pbrt's front (the winding normal) faces -z, the camera.\n\
         Shape \"trianglemesh\" \"point3 P\" [0.5 -0.5 0  1.5 -0.5 0  1.5 0.5 0  0.5 0.5 0]\n\
         \"integer indices\" [0 2 1 0 3 2]\nAttributeEnd\n"
    )
}

fn left_and_right(text: &str) -> (f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("asymmetric.pbrt");
    std::fs::write(&path, text).unwrap();
    let data = load_scene_with_warnings(&path).unwrap().data;
    let film = render(data, Algorithm::Pt, 4, 2, 7, 2).film;
    let r = rectangle_means(&film, SIZE, &[(0, 0, SIZE / 2, SIZE), (SIZE / 2, 0, SIZE, SIZE)]);
    (r[0].0, r[1].0)
}

#[test]
fn images_are_not_mirrored() {
    // pbrt: with a plain LookAt from -z, camera +x (the image's right) is up × view = +x.
    let (left, right) = left_and_right(&asymmetric(""));
    assert!(right > 0.05 && left == 0.0, "left {left}, right {right}");
    // Scale -1 1 1 before LookAt flips it to the left.
    let (left, right) = left_and_right(&asymmetric("Scale -1 1 1\n"));
    assert!(left > 0.05 && right == 0.0, "left {left}, right {right}");
    // A one-sided emitter facing away is black in both (its front is its front).
    let away = asymmetric("").replace("[0 2 1 0 3 2]", "[0 1 2 0 2 3]");
    let (left, right) = left_and_right(&away);
    assert!(left.max(right) < 1e-6, "left {left}, right {right}");
}

/// A floor under a small vertical emitter that the camera, straight above, sees edge-on
/// (never hit): the floor's far half (+z) is lit by the emitter's front (its winding normal
/// faces +z), the near half by its back, if it has one. `twosided` is its pbrt value.
fn emitter_over_a_floor(twosided: bool) -> SceneData {
    let text = format!(
        "LookAt 0 5 0  0 0 0  0 0 1\nCamera \"perspective\" \"float fov\" 40\n\
         Film \"rgb\" \"integer xresolution\" {SIZE} \"integer yresolution\" {SIZE}\n\
         WorldBegin\n\
         Shape \"trianglemesh\" \"point3 P\" [-2 0 -2  2 0 -2  2 0 2  -2 0 2]\n\
           \"integer indices\" [0 2 1 0 3 2]\n\
         AttributeBegin\n  AreaLightSource \"diffuse\" \"rgb L\" [4 4 4] \"bool twosided\" {twosided}\n\
           Shape \"trianglemesh\" \"point3 P\" [-0.5 1 0  0.5 1 0  0.5 1.5 0  -0.5 1.5 0]\n\
           \"integer indices\" [0 1 2 0 2 3]\nAttributeEnd\n"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two-sided.pbrt");
    std::fs::write(&path, text).unwrap();
    let loaded = load_scene_with_warnings(&path).unwrap();
    assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
    loaded.data
}

/// The image's halves (the floor on either side of the emitter) and its quadrants.
const HALVES_AND_QUADRANTS: [(u32, u32, u32, u32); 6] = [
    (0, 0, SIZE, SIZE / 2),
    (0, SIZE / 2, SIZE, SIZE),
    (0, 0, SIZE / 2, SIZE / 2),
    (SIZE / 2, 0, SIZE, SIZE / 2),
    (0, SIZE / 2, SIZE / 2, SIZE),
    (SIZE / 2, SIZE / 2, SIZE, SIZE),
];

fn floor_regions(data: SceneData, algorithm: Algorithm, spp: u32, seed: u64) -> Vec<(f64, f64)> {
    let film = render(data, algorithm, spp, 4, seed, 2).film;
    rectangle_means(&film, SIZE, &HALVES_AND_QUADRANTS)
}

fn z_score((m, se): (f64, f64), (m_ref, se_ref): (f64, f64)) -> f64 {
    (m - m_ref) / (se * se + se_ref * se_ref).sqrt()
}

/// pbrt's `"twosided"` area light emits from both faces, cosine-distributed from each, and
/// every algorithm agrees on it: path tracing (next-event estimation and emitter hits,
/// under MIS), light tracing (emission choosing a side), BPT, VCM and OVCM, region by region
/// within 3 standard errors measured from the films; and the front half is what the
/// one-sided emitter gives it (the back adds its own power, it does not split the front's).
/// It has the power to see the MIS densities wrong: with `Light::pdf_emission` reading the
/// back light's cosine off the front's normal, BPT's back half came out 1.8 % high (z = 3.6).
#[test]
fn two_sided_area_lights_agree_across_algorithms() {
    let pt = floor_regions(emitter_over_a_floor(true), Algorithm::Pt, 2048, 1);
    for (k, &(m, se)) in pt.iter().enumerate() {
        assert!(m > 0.0 && se / m < 0.01, "PT region {k}: {m} ± {se}");
    }
    // Both halves are lit alike (the scene is symmetric through the emitter's plane).
    let z = z_score(pt[0], pt[1]);
    eprintln!("PT halves: {:.5} and {:.5} (z = {z:+.2})", pt[0].0, pt[1].0);
    assert!(z.abs() < 3.0, "the back half differs from the front half: z = {z:.2}");
    let one_sided = floor_regions(emitter_over_a_floor(false), Algorithm::Pt, 2048, 2);
    assert!(
        one_sided[1].0 < 0.01 * one_sided[0].0,
        "the one-sided emitter lights its back: {one_sided:?}"
    );
    let z = z_score(pt[0], one_sided[0]);
    eprintln!(
        "front half, two-sided vs one-sided: {:.5} vs {:.5} (z = {z:+.2})",
        pt[0].0, one_sided[0].0
    );
    assert!(z.abs() < 3.0, "the front half changed with the back's emission: z = {z:.2}");
    for (algorithm, spp, seed) in [
        (Algorithm::Lt, 2048, 3),
        (Algorithm::Bpt, 512, 4),
        (Algorithm::Vcm, 512, 5),
        (Algorithm::Ovcm, 512, 6),
    ] {
        let got = floor_regions(emitter_over_a_floor(true), algorithm, spp, seed);
        for (k, (g, r)) in got.iter().zip(&pt).enumerate() {
            let z = z_score(*g, *r);
            eprintln!(
                "{algorithm:?} region {k}: {:+.3} % (z = {z:+.2})",
                100.0 * (g.0 / r.0 - 1.0)
            );
            assert!(g.1 / g.0 < 0.01, "{algorithm:?} region {k}: too coarse ({} ± {})", g.0, g.1);
            assert!(z.abs() < 3.0, "{algorithm:?} region {k}: {} vs PT {} (z = {z:.2})", g.0, r.0);
        }
    }
}

/// `--strict`: an approximation is an error at its file:line, in `render`, `experiment` and
/// `profile`, and nothing is written; without it the same scene renders with the warning, and
/// a scene that needs no approximation renders under `--strict` as well.
#[test]
fn strict_turns_every_approximation_into_an_error_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let clean = "LookAt 0 0 -5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" 40\n\
                 Film \"rgb\" \"integer xresolution\" 8 \"integer yresolution\" 8\nWorldBegin\n\
                 AttributeBegin\n  AreaLightSource \"diffuse\" \"rgb L\" [1 1 1]\n\
                 Shape \"trianglemesh\" \"point3 P\" [-1 -1 1  1 -1 1  1 1 1  -1 1 1]\n\
                 \"integer indices\" [0 2 1 0 3 2]\nAttributeEnd\n\
                 Shape \"sphere\" \"float radius\" 0.5\n";
    // Line 11: a stand-in material, and line 12: an ignored option.
    let approximate = format!(
        "{clean}Material \"coateddiffuse\" \"float roughness\" 0.1\nShape \"sphere\" \"float radius\" 0.2\n"
    );
    let approximate =
        approximate.replace("WorldBegin\n", "Option \"bool wavefront\" true\nWorldBegin\n");
    std::fs::write(dir.path().join("clean.pbrt"), clean).unwrap();
    std::fs::write(dir.path().join("approximate.pbrt"), &approximate).unwrap();
    let line = |needle: &str| approximate.lines().position(|l| l.contains(needle)).unwrap() + 1;
    let (material, option) = (line("coateddiffuse"), line("Option"));
    let at = |l: usize| format!("approximate.pbrt:{l}:");
    let (material_at, option_at) = (at(material), at(option));
    let render = ["render", "approximate.pbrt", "--iterations", "1", "-o", "out.exr"];
    let o = ovcm(&[&render[..], &["--strict"]].concat(), dir.path());
    refused_with(&o, &[&material_at, "coateddiffuse", &option_at, "Option", "--strict"]);
    assert!(!stderr(&o).contains("warning:"), "{}", stderr(&o));
    assert!(!dir.path().join("out.exr").exists(), "a refused render wrote its image");
    for command in [
        &["profile", "approximate.pbrt", "--iterations", "1", "--strict"][..],
        &[
            "experiment",
            "approximate.pbrt",
            "--algos",
            "pt",
            "--iterations",
            "1",
            "-o",
            "exp",
            "--strict",
        ],
    ] {
        refused_with(&ovcm(command, dir.path()), &[&material_at, "--strict"]);
    }
    // Without --strict: warnings, and an image.
    let o = ovcm(&render, dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning:") && stderr(&o).contains(&material_at), "{}", stderr(&o));
    assert!(dir.path().join("out.exr").exists());
    // A scene without approximations renders under --strict.
    let o = ovcm(
        &["render", "clean.pbrt", "--iterations", "1", "-o", "clean.exr", "--strict"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.path().join("clean.exr").exists());
}

// ---- Bad input: each an error at file:line:column (or naming the file), none a panic. ----

fn load_error(files: &[(&str, &[u8])]) -> String {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in files {
        let p = dir.path().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
    let main = dir.path().join(files[0].0);
    match std::panic::catch_unwind(|| load_scene_with_warnings(&main)) {
        Ok(Ok(_)) => panic!("{} loaded", files[0].0),
        Ok(Err(e)) => e.to_string(),
        Err(_) => panic!("loading {} panicked", files[0].0),
    }
}

const HEAD: &str = "LookAt 0 0 -5 0 0 0 0 1 0\nCamera \"perspective\"\nWorldBegin\n";

fn ply(vertices: &str, faces: &str, body: &[u8]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n\
         property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    out.extend_from_slice(body);
    out
}

fn ply_triangle(index: i32) -> Vec<u8> {
    let mut body = Vec::new();
    for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in v {
            body.extend(c.to_le_bytes());
        }
    }
    body.push(3);
    for i in [0, 1, index] {
        body.extend(i.to_le_bytes());
    }
    ply("3", "1", &body)
}

fn with_ply(ply_bytes: &[u8]) -> String {
    let main = format!("{HEAD}Shape \"plymesh\" \"string filename\" \"m.ply\"\n");
    load_error(&[("s.pbrt", main.as_bytes()), ("m.ply", ply_bytes)])
}

fn assert_has(message: &str, parts: &[&str]) {
    for p in parts {
        assert!(message.contains(p), "{p:?} missing from: {message}");
    }
}

#[test]
fn a_misspelt_directive_is_pointed_at_with_a_suggestion() {
    let e = load_error(&[("s.pbrt", format!("{HEAD}  AtributeBegin\n").as_bytes())]);
    assert_has(
        &e,
        &["s.pbrt:4:3:", "unknown directive `AtributeBegin`", "did you mean `AttributeBegin`"],
    );
}

#[test]
fn truncated_files_are_errors() {
    let e = load_error(&[(
        "s.pbrt",
        format!("{HEAD}Shape \"trianglemesh\" \"point3 P\" [ 0 0 0 1").as_bytes(),
    )]);
    assert_has(&e, &["s.pbrt:4:", "ends before the `]`"]);
    let e = load_error(&[("s.pbrt", b"LookAt 0 0 -5 0 0")]);
    assert_has(&e, &["s.pbrt:1:", "ends before LookAt's arguments"]);
    let e = load_error(&[("s.pbrt", format!("{HEAD}Shape \"triangle").as_bytes())]);
    assert_has(&e, &["s.pbrt:4:7:", "unterminated string"]);
    // Every prefix of a real scene file loads or fails cleanly.
    let text = std::fs::read(pbrt_dir().join("cornell-blocks.pbrt")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for cut in (0..text.len()).step_by(13) {
        let p = dir.path().join("cut.pbrt");
        std::fs::write(&p, &text[..cut]).unwrap();
        let result = std::panic::catch_unwind(|| load_scene_with_warnings(&p).map(|_| ()));
        assert!(result.is_ok(), "a cut at byte {cut} panicked");
    }
}

#[test]
fn unbalanced_blocks_are_errors() {
    let e = load_error(&[(
        "s.pbrt",
        format!("{HEAD}AttributeBegin\nAttributeEnd\nAttributeEnd\n").as_bytes(),
    )]);
    assert_has(&e, &["s.pbrt:6:1:", "AttributeEnd without a matching AttributeBegin"]);
    let e = load_error(&[("s.pbrt", format!("{HEAD}ObjectEnd\n").as_bytes())]);
    assert_has(&e, &["s.pbrt:4:1:", "ObjectEnd without a matching ObjectBegin"]);
}

#[test]
fn a_missing_include_is_an_error_at_the_include() {
    let e = load_error(&[("s.pbrt", format!("{HEAD}\n  Include \"nowhere.pbrt\"\n").as_bytes())]);
    assert_has(&e, &["s.pbrt:5:3:", "Include \"nowhere.pbrt\"", "nowhere.pbrt"]);
    // An error inside an included file names that file.
    let e = load_error(&[
        ("s.pbrt", format!("{HEAD}Include \"inc.pbrt\"\n").as_bytes()),
        ("inc.pbrt", b"\n\nTranslate 1 1\n"),
    ]);
    assert_has(&e, &["inc.pbrt:3:", "Translate"]);
}

#[test]
fn bad_ply_files_are_errors() {
    let e = with_ply(&ply_triangle(3));
    assert_has(&e, &["s.pbrt:4:1:", "m.ply", "uses vertex 3 but the file has 3 vertices"]);
    let mut short = ply_triangle(2);
    short.truncate(short.len() - 2);
    assert_has(&with_ply(&short), &["m.ply", "data ends before"]);
    // Absurd counts fail when the data runs out, not in an allocation.
    assert_has(
        &with_ply(&ply("4000000000000000000", "1", &[0; 64])),
        &["m.ply", "data ends before"],
    );
    assert_has(&with_ply(&ply("1", "99999999999999999999999", &[])), &["m.ply", "header line"]);
    let mut nan = ply_triangle(2);
    let at = nan.len() - 13 - 36;
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_has(&with_ply(&nan), &["m.ply", "not finite"]);
    assert_has(&with_ply(b"not a ply\n"), &["m.ply", "not a PLY"]);
    let e = load_error(&[(
        "s.pbrt",
        format!("{HEAD}Shape \"plymesh\" \"string filename\" \"none.ply\"").as_bytes(),
    )]);
    assert_has(&e, &["s.pbrt:4:1:", "none.ply"]);
}

#[test]
fn nan_and_out_of_range_values_are_errors() {
    let e = load_error(&[(
        "s.pbrt",
        format!("{HEAD}Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 nan 0 0 1 0]").as_bytes(),
    )]);
    assert_has(&e, &["s.pbrt:4:", "point3 P", "not a finite number"]);
    let e = load_error(&[("s.pbrt", format!("{HEAD}Translate inf 0 0").as_bytes())]);
    assert_has(&e, &["s.pbrt:4:", "finite number"]);
    let e = load_error(&[("s.pbrt", format!("{HEAD}Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 7]").as_bytes())]);
    assert_has(&e, &["s.pbrt:4:1:", "outside the 3 vertices"]);
    let e = load_error(&[(
        "s.pbrt",
        format!(
            "{HEAD}Scale 1e30 1e30 1e30 Shape \"trianglemesh\" \"point3 P\" [0 0 0 1e10 0 0 0 1 0]"
        )
        .as_bytes(),
    )]);
    assert_has(&e, &["s.pbrt:4:", "after the transforms"]);
    let e = load_error(&[("s.pbrt", b"Scale 0 0 0 Camera \"perspective\" WorldBegin")]);
    assert_has(&e, &["s.pbrt:1:13:", "singular"]);
    let e =
        load_error(&[("s.pbrt", format!("{HEAD}Shape \"sphere\" \"float radius\" -1").as_bytes())]);
    assert_has(&e, &["s.pbrt:4:1:", "radius"]);
}

#[test]
fn a_scene_that_includes_itself_stops() {
    let e = load_error(&[("s.pbrt", b"Include \"s.pbrt\"\n")]);
    assert_has(&e, &["nest more than"]);
}

#[test]
fn loading_writes_nothing() {
    // The Film filename is only a default for the command line: loading reads files only.
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.pbrt");
    let text = format!("Film \"rgb\" \"string filename\" \"s.pbrt\"\n{HEAD}");
    std::fs::write(&scene, &text).unwrap();
    let loaded = load_scene_with_warnings(&scene).unwrap();
    assert_eq!(loaded.file_defaults.output.as_deref(), Some(dir.path().join("s.pbrt").as_path()));
    assert_eq!(std::fs::read_to_string(&scene).unwrap(), text);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn instanced_surfaces_report_world_normals() {
    use ovcm::embree::{Device, Ray};
    use ovcm::scene::{Instance, Instancing, Mesh, Prototype, Scene};
    let mut data = empty_scene(camera(Vec3::new(0.0, 0.0, -5.0), Vec3::ZERO, Vec3::Y, 8));
    let m = add_material(
        &mut data,
        "white",
        ovcm::material::Material::Diffuse { albedo: glam::Vec3::splat(0.5) },
    );
    // A triangle in z = 0 facing +z, with shading normals tilted towards +x.
    let tilt = Vec3::new(0.3, 0.0, 1.0).normalize();
    let mesh = Mesh {
        name: "t".into(),
        positions: vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        normals: Some(vec![tilt; 3]),
        triangles: vec![[0, 1, 2]],
        material: m,
        emission: glam::Vec3::ZERO,
    };
    // Placed at x = 10 turned to face +x, and at x = −10 mirrored in x (a handedness swap).
    let turn = glam::Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0))
        * glam::Mat4::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let mirror = glam::Mat4::from_translation(Vec3::new(-10.0, 0.0, 0.0))
        * glam::Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
    data.instancing = Instancing {
        prototypes: vec![Prototype { name: "p".into(), meshes: vec![mesh], spheres: Vec::new() }],
        instances: vec![
            Instance { prototype: 0, world_from_object: turn },
            Instance { prototype: 0, world_from_object: mirror },
        ],
    };
    let device = Device::new().unwrap();
    let scene = Scene::new(&device, data).unwrap();
    assert_eq!(
        (scene.instance_count(), scene.instanced_triangle_count(), scene.triangle_count()),
        (2, 2, 1)
    );
    let hit = scene.intersect(&Ray::new(Vec3::new(13.0, 0.0, 0.0), -Vec3::X)).unwrap();
    assert!((hit.point.x - 10.0).abs() < 1e-4);
    assert!((hit.geometric_normal - Vec3::X).length() < 1e-5, "{}", hit.geometric_normal);
    // The shading normal's tilt (+x in the prototype) turns to −z.
    assert!(
        (hit.shading_normal - Vec3::new(tilt.z, 0.0, -tilt.x)).length() < 1e-4,
        "{}",
        hit.shading_normal
    );
    // Mirrored in x: the normal stays +z (a normal transforms by the inverse transpose),
    // the tilt flips to −x.
    let hit = scene.intersect(&Ray::new(Vec3::new(-10.0, 0.0, 3.0), -Vec3::Z)).unwrap();
    assert!((hit.geometric_normal - Vec3::Z).length() < 1e-5, "{}", hit.geometric_normal);
    assert!(hit.shading_normal.x < -0.2, "{}", hit.shading_normal);
    assert_eq!(hit.light, None);
}

#[test]
fn mutated_scene_and_ply_files_never_panic() {
    // Random byte edits (a fixed seed) of a scene file and of a binary PLY it reads: each
    // load is an error or a scene, never a panic.
    let dir = tempfile::tempdir().unwrap();
    let scene = std::fs::read(pbrt_dir().join("cornell-blocks-ply.pbrt")).unwrap();
    let room = std::fs::read(pbrt_dir().join("geometry/room.pbrt")).unwrap();
    let ply = std::fs::read(pbrt_dir().join("geometry/short_block.ply")).unwrap();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let alphabet = b" \n\"[]#0123456789.-eE+naifAbcdsTxyz\x00\xff";
    std::fs::create_dir_all(dir.path().join("geometry")).unwrap();
    std::fs::write(dir.path().join("geometry/room.pbrt"), &room).unwrap();
    for name in ["floor", "ceiling", "back_wall", "left_wall", "right_wall", "light", "tall_block"]
    {
        let f = format!("geometry/{name}.ply");
        std::fs::copy(pbrt_dir().join(&f), dir.path().join(&f)).unwrap();
    }
    for round in 0..300 {
        let (mut s, mut p) = (scene.clone(), ply.clone());
        for _ in 0..1 + next() % 4 {
            let target = if next() % 2 == 0 { &mut s } else { &mut p };
            let at = (next() % target.len() as u64) as usize;
            match next() % 3 {
                0 => target[at] = alphabet[(next() % alphabet.len() as u64) as usize],
                1 => {
                    target.remove(at);
                }
                _ => target.insert(at, alphabet[(next() % alphabet.len() as u64) as usize]),
            }
        }
        std::fs::write(dir.path().join("s.pbrt"), &s).unwrap();
        std::fs::write(dir.path().join("geometry/short_block.ply"), &p).unwrap();
        let path = dir.path().join("s.pbrt");
        let result = std::panic::catch_unwind(|| load_scene_with_warnings(&path).map(|_| ()));
        assert!(result.is_ok(), "round {round} panicked");
    }
}

/// A pbrt-v4 file's `Film` filename and `Sampler` pixel samples are `render`'s defaults: the
/// image is written where the file names it (as EXR and PNG, whatever its extension) with the
/// file's samples per pixel, and `-o`/`--iterations` still win.
#[test]
fn the_film_filename_and_pixel_samples_are_render_defaults() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = dir.path().join("lit.pbrt");
    std::fs::write(
        &scene,
        "LookAt 0 0 5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" [ 40 ]\n\
         Film \"rgb\" \"integer xresolution\" [ 8 ] \"integer yresolution\" [ 6 ] \
         \"string filename\" [ \"picture.png\" ]\n\
         Sampler \"zsobol\" \"integer pixelsamples\" [ 3 ]\nWorldBegin\n\
         LightSource \"point\" \"rgb I\" [ 5 5 5 ] \"point3 from\" [ 0 0 3 ]\n\
         Material \"diffuse\"\nShape \"sphere\" \"float radius\" [ 1 ]\n",
    )
    .expect("scene written");
    let scene_arg = scene.to_str().expect("utf-8 path");
    let stats = dir.path().join("stats.json");
    let stats_arg = stats.to_str().expect("utf-8 path");
    let out = ovcm(
        &["render", scene_arg, "--algo", "pt", "--quiet", "--stats-json", stats_arg],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(dir.path().join("picture.exr").is_file() && dir.path().join("picture.png").is_file());
    assert_eq!(json(&stats)["spp"], 3, "the Sampler's pixel samples");
    assert!(!dir.path().join("renders").exists(), "no default folder when the file names one");
    // The command line wins over the file.
    let given = dir.path().join("given.exr");
    let given_arg = given.to_str().expect("utf-8 path");
    let args =
        ["render", scene_arg, "--algo", "pt", "--quiet", "--iterations", "2", "-o", given_arg];
    let out = ovcm(&[&args[..], &["--stats-json", stats_arg]].concat(), dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(given.is_file());
    assert_eq!(json(&stats)["spp"], 2);
}

/// The real killeroo (pbrt-v4-scenes `killeroos/`, not in this repository: its licence)
/// subdivides to pbrt's counts, V + E vertices and 4F triangles a level: 16,899 and 33,264
/// after `killeroo.pbrt`'s 1 level, 267,189 and 532,224 after `killeroo3.pbrt`'s 3 (counted
/// from the control mesh's 4,290 vertices, 8,316 triangles and 12,609 edges). Run with
/// `OVCM_PBRT_SCENES=DIR cargo test --release --test pbrt_scenes -- --ignored` on a copy.
#[test]
#[ignore = "needs a copy of pbrt-v4-scenes: OVCM_PBRT_SCENES=DIR"]
fn the_killeroo_subdivides_to_pbrts_counts() {
    let dir = PathBuf::from(std::env::var("OVCM_PBRT_SCENES").expect("OVCM_PBRT_SCENES=DIR"));
    for (file, vertices, triangles) in
        [("killeroo-simple.pbrt", 16_899, 33_264), ("killeroo-gold.pbrt", 267_189, 532_224)]
    {
        let data = load_scene_with_warnings(&dir.join("killeroos").join(file)).unwrap().data;
        let subdivided: Vec<_> =
            data.meshes.iter().filter(|m| m.triangles.len() == triangles).collect();
        assert!(!subdivided.is_empty(), "{file}: no mesh of {triangles} triangles");
        for m in subdivided {
            assert_eq!(m.positions.len(), vertices, "{file}: {}", m.name);
        }
    }
}
