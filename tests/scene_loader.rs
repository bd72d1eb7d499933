//! Integration tests of the scene loader against the library API, with inputs written into
//! temporary folders.

use glam::Vec3;
use ovcm::material::Material;
use ovcm::scene::bundled::{bundled_scenes_dir, list_bundled, resolve_scene};
use ovcm::scene::loader::{load_scene, load_scene_with_warnings, LoadedScene};
use ovcm::scene::{LightData, Mesh, SceneData, SceneError};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A camera and a point light: enough for a valid scene.
const BASE: &str = r#"
[camera]
position = [0, 0, -5]
look_at = [0, 0, 0]
fov = 40
resolution = [32, 24]

[[light]]
type = "point"
position = [0, 2, 0]
intensity = 1
"#;

const QUAD_OBJ: &str =
    "mtllib quad.mtl\nusemtl grey\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";

fn write(dir: &Path, name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap();
    path
}

/// Writes `scene.toml` (BASE + `extra`) and loads the folder.
fn load_with(dir: &Path, extra: &str) -> Result<LoadedScene, SceneError> {
    write(dir, "scene.toml", format!("{BASE}\n{extra}"));
    load_scene_with_warnings(dir)
}

fn load_err(dir: &Path, toml: &str) -> String {
    write(dir, "scene.toml", toml);
    match load_scene(dir) {
        Ok(_) => panic!("expected an error for:\n{toml}"),
        Err(e) => e.to_string(),
    }
}

fn assert_contains(message: &str, parts: &[&str]) {
    for part in parts {
        assert!(message.contains(part), "message {message:?} lacks {part:?}");
    }
}

fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn face_normal(mesh: &Mesh, t: usize) -> Vec3 {
    let [a, b, c] = mesh.triangles[t].map(|k| mesh.positions[k as usize]);
    (b - a).cross(c - a)
}

fn cornell() -> SceneData {
    load_scene(&bundled_scenes_dir().join("cornell-box")).expect("the bundled scene loads")
}

// ---------------------------------------------------------------- the bundled scene

#[test]
fn cornell_box_loads_with_expected_contents() {
    let scene = cornell();
    assert_eq!(scene.name, "cornell-box");
    assert!(!scene.description.is_empty() && !scene.description.contains('\n'));
    assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
    assert_eq!(scene.test_resolution, (64, 64));
    assert!((scene.camera.position - Vec3::new(0.278, 0.273, -0.8)).length() < 1e-6);
    assert!((scene.camera.vertical_fov_degrees - 39.3).abs() < 0.1);
    assert!((scene.camera.look_at - scene.camera.position).normalize().dot(Vec3::Z) > 0.9999);
    assert_eq!(scene.max_depth, 10);

    // 4 MTL materials (white, red, green, light) + aluminium + glass.
    assert_eq!(scene.materials.len(), 6, "{:?}", scene.material_names);
    assert_eq!(scene.material_names.len(), 6);
    assert!(scene
        .materials
        .iter()
        .any(|m| matches!(m, Material::Dielectric { ior, .. } if *ior == 1.5)));
    assert!(scene
        .materials
        .iter()
        .any(|m| matches!(m, Material::RoughConductor { .. } | Material::Glossy { .. })));

    // Floor, ceiling, 3 walls, light from the OBJ; the tall block as a box.
    assert_eq!(scene.meshes.len(), 7);
    let emissive: Vec<&Mesh> =
        scene.meshes.iter().filter(|m| m.emission.max_element() > 0.0).collect();
    assert_eq!(emissive.len(), 1, "exactly one light source");
    assert!((emissive[0].emission - Vec3::new(17.0, 12.0, 4.0)).length() < 1e-5);
    assert!(scene.lights.is_empty());
    assert_eq!(scene.spheres.len(), 1);
    assert!((scene.spheres[0].radius - 0.1).abs() < 1e-6);
    let glass = scene.spheres[0].material as usize;
    assert!(matches!(scene.materials[glass], Material::Dielectric { .. }));
}

#[test]
fn cornell_box_walls_face_into_the_room_and_the_light_faces_down() {
    let scene = cornell();
    let center = Vec3::new(0.278, 0.274, 0.28);
    let mut walls = 0;
    for mesh in scene.meshes.iter().filter(|m| m.name.starts_with("cornell-box.obj")) {
        let light = mesh.emission.max_element() > 0.0;
        for t in 0..mesh.triangles.len() {
            let n = face_normal(mesh, t).normalize();
            if light {
                assert!(n.y < -0.999, "light triangle faces {n}");
                let p = mesh.positions[mesh.triangles[t][0] as usize];
                assert!(p.y < 0.5488 && p.y > 0.54, "light just below the ceiling");
            } else {
                let p = mesh.positions[mesh.triangles[t][0] as usize];
                assert!(n.dot(center - p) > 0.0, "{} faces out of the room", mesh.name);
                walls += 1;
            }
        }
        for p in &mesh.positions {
            assert!(p.x >= -1e-6 && p.x <= 0.5561 && p.y >= 0.0 && p.y <= 0.5489 && p.z <= 0.5593);
        }
    }
    assert_eq!(walls, 10, "5 walls of 2 triangles");
    let light = scene.meshes.iter().find(|m| m.emission.max_element() > 0.0).unwrap();
    let (min, max) = light
        .positions
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), p| (a.min(*p), b.max(*p)));
    assert!(((max - min) - Vec3::new(0.13, 0.0, 0.105)).length() < 1e-5);
}

#[test]
fn bundled_scenes_are_listed_and_resolved() {
    let list = list_bundled();
    let cornell = list.iter().find(|(n, _)| n == "cornell-box").expect("cornell-box listed");
    assert!(cornell.1.contains("glass"));
    let mut sorted = list.clone();
    sorted.sort();
    assert_eq!(list, sorted);

    let default = resolve_scene(None).unwrap();
    assert_eq!(default, bundled_scenes_dir().join("cornell-box"));
    assert_eq!(resolve_scene(Some("cornell-box")).unwrap(), default);
    let dir = tempdir();
    let here = dir.path().to_str().unwrap();
    assert_eq!(resolve_scene(Some(here)).unwrap(), dir.path());
    let err = resolve_scene(Some("no-such-scene")).unwrap_err().to_string();
    assert_contains(&err, &["no-such-scene", "cornell-box"]);
}

// ---------------------------------------------------------------- shapes and transforms

#[test]
fn transformed_rectangle_has_world_positions_and_normals() {
    let dir = tempdir();
    let scene = load_with(
        dir.path(),
        r#"
[materials.grey]
type = "diffuse"
albedo = 0.5

[[shape]]
type = "rectangle"
material = "grey"
transform = { scale = [2, 1, 1], rotate = [90, 0, 0], translate = [0, 1, 0] }
"#,
    )
    .unwrap()
    .data;
    assert_eq!(scene.meshes.len(), 1);
    let mesh = &scene.meshes[0];
    // Rotating +90° about x takes (x, y, z) to (x, -z, y): the square lies in y = 1, facing -y.
    let mut got: Vec<[i32; 3]> =
        mesh.positions.iter().map(|p| (*p * 10.0).round().as_ivec3().to_array()).collect();
    got.sort();
    assert_eq!(got, vec![[-10, 10, -5], [-10, 10, 5], [10, 10, -5], [10, 10, 5]]);
    assert_eq!(mesh.triangles.len(), 2);
    for t in 0..2 {
        assert!((face_normal(mesh, t).normalize() - Vec3::NEG_Y).length() < 1e-5);
    }
    assert_eq!(
        scene.materials[mesh.material as usize],
        Material::Diffuse { albedo: Vec3::splat(0.5) }
    );
}

#[test]
fn mirroring_transforms_keep_faces_outwards() {
    let dir = tempdir();
    let scene = load_with(
        dir.path(),
        r#"
[materials.grey]
type = "diffuse"
albedo = [0.5, 0.5, 0.5]

[[shape]]
type = "rectangle"
material = "grey"
transform = { scale = [-1, 1, 1] }

[[shape]]
type = "box"
material = "grey"
transform = { scale = [-1, 2, 3], rotate = [10, 20, 30], translate = [5, 0, 0] }
"#,
    )
    .unwrap()
    .data;
    let rect = &scene.meshes[0];
    for t in 0..2 {
        assert!((face_normal(rect, t).normalize() - Vec3::Z).length() < 1e-5);
    }
    let cube = &scene.meshes[1];
    assert_eq!(cube.triangles.len(), 12);
    for t in 0..12 {
        let p = cube.positions[cube.triangles[t][0] as usize];
        assert!(face_normal(cube, t).dot(p - Vec3::new(5.0, 0.0, 0.0)) > 0.0);
    }
}

#[test]
fn spheres_stay_exact_under_uniform_scale_and_become_ellipsoid_meshes_otherwise() {
    let dir = tempdir();
    let scene = load_with(
        dir.path(),
        r#"
[materials.grey]
type = "diffuse"
albedo = 0.5

[[shape]]
type = "sphere"
center = [1, 0, 0]
radius = 0.5
material = "grey"
emission = [1, 2, 3]
transform = { scale = 2, rotate = [0, 90, 0], translate = [0, 1, 0] }

[[shape]]
type = "sphere"
name = "egg"
radius = 1
material = "grey"
tessellation = [16, 8]
transform = { scale = [1, 2, 1] }
"#,
    )
    .unwrap()
    .data;
    assert_eq!(scene.spheres.len(), 1);
    let s = &scene.spheres[0];
    // (1,0,0) scaled by 2 → (2,0,0), rotated 90° about y → (0,0,-2), translated → (0,1,-2).
    assert!((s.center - Vec3::new(0.0, 1.0, -2.0)).length() < 1e-5, "{}", s.center);
    assert!((s.radius - 1.0).abs() < 1e-6);
    assert_eq!(s.emission, Vec3::new(1.0, 2.0, 3.0));

    assert_eq!(scene.meshes.len(), 1);
    let egg = &scene.meshes[0];
    assert_eq!(egg.name, "egg");
    assert_eq!(egg.triangles.len(), 2 * 16 * 7);
    let normals = egg.normals.as_ref().expect("smooth normals");
    for (p, n) in egg.positions.iter().zip(normals) {
        // On the ellipsoid x² + y²/4 + z² = 1, with the gradient (x, y/4, z) as normal.
        assert!((p.x * p.x + p.y * p.y / 4.0 + p.z * p.z - 1.0).abs() < 1e-4);
        let expected = Vec3::new(p.x, p.y / 4.0, p.z).normalize();
        assert!((*n - expected).length() < 1e-4, "{n} vs {expected}");
    }
    for t in 0..egg.triangles.len() {
        let p = egg.positions[egg.triangles[t][0] as usize];
        assert!(face_normal(egg, t).dot(p) > 0.0);
    }
}

// ---------------------------------------------------------------- TOML errors

#[test]
fn malformed_toml_reports_the_line() {
    let dir = tempdir();
    let err = load_err(dir.path(), "name = \"x\"\n\n[camera\nposition = [0, 0, 0]\n");
    assert_contains(&err, &["scene.toml:3:"]);
}

#[test]
fn unknown_keys_are_warnings_naming_table_and_line() {
    let dir = tempdir();
    let extra = "[materials.m]\ntype = \"diffuse\"\nalbedo = 0.5\nalbdo = 0.2\n\
                 [[shape]]\ntype = \"box\"\nmaterial = \"m\"\ncolour = 1\n\
                 transform = { scale = 2, rotat = [0, 90, 0] }\n";
    let loaded = load_with(dir.path(), extra).unwrap();
    let toml = format!("{BASE}\n{extra}");
    let line_of = |key: &str| toml.lines().position(|l| l.starts_with(key)).unwrap() + 1;
    let expect = [
        (line_of("albdo"), "`albdo` in materials.m"),
        (line_of("colour"), "`colour` in shape[0]"),
        (line_of("transform"), "`rotat` in shape[0].transform"),
    ];
    assert_eq!(loaded.warnings.len(), expect.len(), "{:?}", loaded.warnings);
    for (warning, (line, what)) in loaded.warnings.iter().zip(expect) {
        assert_contains(warning, &[&format!("scene.toml:{line}:"), "unknown key", what, "ignored"]);
    }
    // The known keys were still read.
    let Material::Diffuse { albedo } = loaded.data.materials[0] else { panic!("not diffuse") };
    assert_eq!(albedo, Vec3::splat(0.5));
    assert_eq!(loaded.data.meshes.len(), 1);

    // A clean file has no warnings (one without geometry gets that one).
    let clean = "[materials.m]\ntype = \"diffuse\"\nalbedo = 0.5\n\
                 [[shape]]\ntype = \"box\"\nmaterial = \"m\"\n";
    assert_eq!(load_with(dir.path(), clean).unwrap().warnings, Vec::<String>::new());
    let bare = load_with(dir.path(), "").unwrap().warnings;
    assert!(bare.len() == 1 && bare[0].contains("no geometry"), "{bare:?}");
}

#[test]
fn misspelled_required_key_is_an_error_that_names_the_misspelling() {
    let dir = tempdir();
    let toml = BASE.replace("fov = 40", "fovv = 40");
    let line = toml.lines().position(|l| l.starts_with("fovv")).unwrap() + 1;
    let err = load_err(dir.path(), &toml);
    assert_contains(
        &err,
        &["scene.toml:", "missing field `fov`", &format!("`fovv` on line {line}")],
    );
}

#[test]
fn unknown_types_are_errors() {
    let dir = tempdir();
    let err =
        load_err(dir.path(), &format!("{BASE}\n[materials.m]\ntype = \"difuse\"\nalbedo = 0.5\n"));
    assert_contains(&err, &["scene.toml", "difuse", "diffuse"]);
    let err = load_err(
        dir.path(),
        &format!("{BASE}\n[[light]]\ntype = \"spot\"\nposition = [0, 0, 0]\n"),
    );
    assert_contains(&err, &["scene.toml", "spot"]);
}

#[test]
fn zero_resolution_is_rejected() {
    let dir = tempdir();
    let err = load_err(dir.path(), &BASE.replace("[32, 24]", "[0, 24]"));
    assert_contains(&err, &["scene.toml", "camera.resolution"]);
    let err = load_err(dir.path(), &format!("test_resolution = [8, 0]\n{BASE}"));
    assert_contains(&err, &["scene.toml", "test_resolution"]);
}

#[test]
fn invalid_values_are_rejected_with_their_key() {
    let dir = tempdir();
    let grey = "[materials.grey]\ntype = \"diffuse\"\nalbedo = 0.5\n";
    let cases: Vec<(String, &[&str])> = vec![
        (BASE.replace("fov = 40", "fov = 180"), &["camera.fov"]),
        (BASE.replace("fov = 40", "fov = 0"), &["camera.fov"]),
        (BASE.replace("fov = 40", "fov = nan"), &["camera.fov", "finite"]),
        (BASE.replace("look_at = [0, 0, 0]", "look_at = [0, 0, -5]"), &["camera.look_at"]),
        (BASE.replace("fov = 40", "fov = 40\nup = [0, 0, 1]"), &["camera.up", "parallel"]),
        (BASE.replace("intensity = 1", "intensity = [1, -1, 1]"), &["light[0].intensity", "negative"]),
        (BASE.replace("position = [0, 2, 0]", "position = [0, inf, 0]"), &["light[0].position"]),
        (format!("{BASE}\n[materials.g]\ntype = \"dielectric\"\nior = 0\n"), &["materials.g", "ior"]),
        (format!("{BASE}\n[materials.g]\ntype = \"diffuse\"\nalbedo = -0.5\n"), &["materials.g", "negative"]),
        (format!("{BASE}\n[materials.g]\ntype = \"rough-conductor\"\nreflectance = 1\nroughness = 0\n"), &["materials.g", "roughness"]),
        (
            format!("{BASE}\n{grey}\n[[shape]]\ntype = \"sphere\"\nradius = 0\nmaterial = \"grey\"\n"),
            &["shape[0].radius"],
        ),
        (
            format!("{BASE}\n{grey}\n[[shape]]\ntype = \"box\"\nmaterial = \"grey\"\ntransform = {{ scale = [1, 0, 1] }}\n"),
            &["shape[0].transform.scale"],
        ),
        (format!("max_depth = 0\n{BASE}"), &["max_depth"]),
        (format!("description = \"a\\nb\"\n{BASE}"), &["description"]),
    ];
    for (toml, parts) in cases {
        let err = load_err(dir.path(), &toml);
        assert_contains(&err, &["scene.toml"]);
        assert_contains(&err, parts);
    }
}

#[test]
fn unknown_material_lists_the_known_ones() {
    let dir = tempdir();
    let err = load_err(
        dir.path(),
        &format!(
            "{BASE}\n[materials.red]\ntype = \"diffuse\"\nalbedo = [0.5, 0, 0]\n\
             [materials.green]\ntype = \"diffuse\"\nalbedo = [0, 0.5, 0]\n\
             [[shape]]\ntype = \"box\"\nmaterial = \"gren\"\n"
        ),
    );
    assert_contains(&err, &["scene.toml", "shape[0].material", "gren", "green, red"]);
}

#[test]
fn a_scene_without_lights_is_an_error() {
    let dir = tempdir();
    let toml = BASE.split("[[light]]").next().unwrap().to_string()
        + "[materials.grey]\ntype = \"diffuse\"\nalbedo = 0.5\n[[shape]]\ntype = \"box\"\nmaterial = \"grey\"\n";
    let err = load_err(dir.path(), &toml);
    assert_contains(&err, &["scene.toml", "no light"]);
    // A zero-power light does not count either.
    let err = load_err(
        dir.path(),
        &toml.replace("[materials", "[[light]]\ntype = \"environment\"\nradiance = 0\n[materials"),
    );
    assert_contains(&err, &["no light"]);
}

#[test]
fn overbright_glossy_is_rescaled_with_one_warning() {
    let dir = tempdir();
    let loaded = load_with(
        dir.path(),
        "[materials.shiny]\ntype = \"glossy\"\ndiffuse = 0.8\nspecular = [0.4, 0.2, 0.2]\nexponent = 50\n\
         [[shape]]\ntype = \"box\"\nmaterial = \"shiny\"\n",
    )
    .unwrap();
    let Material::Glossy { diffuse, specular, exponent } = loaded.data.materials[0] else {
        panic!("not glossy")
    };
    assert_eq!(exponent, 50.0);
    assert!(((diffuse + specular).max_element() - 1.0).abs() < 1e-5);
    assert!((diffuse.x / specular.x - 2.0).abs() < 1e-4, "ratio kept");
    let warnings: Vec<&String> = loaded.warnings.iter().filter(|w| w.contains("shiny")).collect();
    assert_eq!(warnings.len(), 1, "{:?}", loaded.warnings);
}

#[test]
fn toml_file_paths_and_other_files_are_handled() {
    let dir = tempdir();
    let file = write(dir.path(), "my-scene.toml", BASE);
    let scene = load_scene(&file).unwrap();
    assert_eq!(scene.name, "my-scene");
    assert_eq!(scene.test_resolution, (32, 24));
    let other = write(dir.path(), "scene.txt", BASE);
    assert_contains(&load_scene(&other).unwrap_err().to_string(), &["scene.txt", ".toml"]);
    let missing = load_scene(&dir.path().join("nothing-here")).unwrap_err().to_string();
    assert_contains(&missing, &["nothing-here"]);
    let empty = tempdir();
    assert_contains(&load_scene(empty.path()).unwrap_err().to_string(), &["scene.toml"]);
}

// ---------------------------------------------------------------- OBJ / MTL

/// A scene with one `[[mesh]]` of `quad.obj` (plus `mesh_extra` keys).
fn obj_scene(
    dir: &Path,
    obj: &str,
    mtl: &str,
    mesh_extra: &str,
) -> Result<LoadedScene, SceneError> {
    write(dir, "quad.obj", obj);
    write(dir, "quad.mtl", mtl);
    load_with(dir, &format!("[[mesh]]\nfile = \"quad.obj\"\n{mesh_extra}\n"))
}

fn obj_err(dir: &Path, obj: &str, mtl: &str) -> String {
    match obj_scene(dir, obj, mtl, "") {
        Ok(_) => panic!("expected an error for OBJ:\n{obj}\nMTL:\n{mtl}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn obj_with_mtl_loads() {
    let dir = tempdir();
    let scene =
        obj_scene(dir.path(), QUAD_OBJ, "newmtl grey\nKd 0.25 0.5 0.75\n", "").unwrap().data;
    assert_eq!(scene.meshes.len(), 1);
    let mesh = &scene.meshes[0];
    assert_eq!(mesh.triangles.len(), 2);
    assert_eq!(mesh.positions.len(), 4);
    assert_eq!(scene.material_names, vec!["quad.mtl:grey".to_string()]);
    assert_eq!(scene.materials[0], Material::Diffuse { albedo: Vec3::new(0.25, 0.5, 0.75) });
    for t in 0..2 {
        assert!((face_normal(mesh, t).normalize() - Vec3::Z).length() < 1e-6);
    }
}

#[test]
fn missing_obj_names_the_file() {
    let dir = tempdir();
    let err = load_with(dir.path(), "[[mesh]]\nfile = \"missing.obj\"\n").unwrap_err().to_string();
    assert_contains(&err, &["missing.obj", "mesh[0]"]);
}

#[test]
fn nan_vertex_reports_file_and_line() {
    let dir = tempdir();
    let obj = "mtllib quad.mtl\nusemtl grey\nv nan 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n";
    let err = obj_err(dir.path(), obj, "newmtl grey\nKd 0.5\n");
    assert_contains(&err, &["quad.obj:3:", "not finite"]);
    let err = obj_err(dir.path(), &obj.replace("nan", "1e39"), "newmtl grey\nKd 0.5\n");
    assert_contains(&err, &["quad.obj:3:", "not finite"]);
}

#[test]
fn single_value_kd_loads_as_grey() {
    let dir = tempdir();
    let scene = obj_scene(dir.path(), QUAD_OBJ, "newmtl grey\nKd 0.5\nKs 0\n", "").unwrap().data;
    assert_eq!(scene.materials, vec![Material::Diffuse { albedo: Vec3::splat(0.5) }]);
}

#[test]
fn bom_and_crlf_obj_and_mtl_load() {
    let dir = tempdir();
    // The BOM sits right before the first vertex: losing that line would break the faces.
    let obj = "\u{feff}v 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\nmtllib quad.mtl\r\nusemtl grey\r\nf 1 2 3 4\r\n";
    let mtl = "\u{feff}newmtl grey\r\nKd 0.5 0.5 0.5\r\n";
    let scene = obj_scene(dir.path(), obj, mtl, "").unwrap().data;
    assert_eq!(scene.meshes.len(), 1);
    assert_eq!(scene.meshes[0].triangles.len(), 2);
    assert_eq!(scene.meshes[0].positions.len(), 4);
    assert_eq!(scene.materials, vec![Material::Diffuse { albedo: Vec3::splat(0.5) }]);
}

/// Runs the loader on another thread and fails (instead of hanging) after 20 s.
fn load_within_deadline(dir: &Path) -> Result<SceneData, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let dir = dir.to_path_buf();
    std::thread::spawn(move || {
        let _ = tx.send(load_scene(&dir).map_err(|e| e.to_string()));
    });
    rx.recv_timeout(Duration::from_secs(20)).expect("the loader hung")
}

#[cfg(unix)]
#[test]
fn fifo_as_mtllib_errors_quickly() {
    let dir = tempdir();
    let fifo = dir.path().join("pipe.mtl");
    let status = std::process::Command::new("mkfifo").arg(&fifo).status().expect("mkfifo runs");
    assert!(status.success());
    write(dir.path(), "quad.obj", QUAD_OBJ.replace("quad.mtl", "pipe.mtl"));
    write(dir.path(), "scene.toml", format!("{BASE}\n[[mesh]]\nfile = \"quad.obj\"\n"));
    let started = std::time::Instant::now();
    let err = load_within_deadline(dir.path()).unwrap_err();
    assert!(started.elapsed() < Duration::from_secs(5));
    assert_contains(&err, &["pipe.mtl", "not a regular file", "quad.obj:1"]);
}

#[cfg(unix)]
#[test]
fn device_and_directory_as_mtllib_are_errors() {
    let dir = tempdir();
    write(dir.path(), "quad.obj", QUAD_OBJ.replace("quad.mtl", "/dev/zero"));
    write(dir.path(), "scene.toml", format!("{BASE}\n[[mesh]]\nfile = \"quad.obj\"\n"));
    let err = load_within_deadline(dir.path()).unwrap_err();
    assert_contains(&err, &["/dev/zero", "not a regular file"]);

    std::fs::create_dir(dir.path().join("sub.mtl")).unwrap();
    write(dir.path(), "quad.obj", QUAD_OBJ.replace("quad.mtl", "sub.mtl"));
    let err = load_within_deadline(dir.path()).unwrap_err();
    assert_contains(&err, &["sub.mtl", "directory"]);
}

#[test]
fn unsupported_mtl_statement_is_a_warning_not_an_error() {
    let dir = tempdir();
    let mtl = "newmtl grey\nKd 0.5 0.5 0.5\nmap_Kd wood.png\nbump bumps.png\nnewmtl other\nmap_Kd x.png\n";
    let loaded = obj_scene(dir.path(), QUAD_OBJ, mtl, "").unwrap();
    assert_eq!(loaded.data.materials, vec![Material::Diffuse { albedo: Vec3::splat(0.5) }]);
    let map_kd: Vec<&String> = loaded.warnings.iter().filter(|w| w.contains("map_Kd")).collect();
    assert_eq!(map_kd.len(), 1, "once per file and statement: {:?}", loaded.warnings);
    assert_contains(map_kd[0], &["quad.mtl:3"]);
    assert!(loaded.warnings.iter().any(|w| w.contains("bump")));
}

#[test]
fn mtl_values_tobj_would_panic_on_are_errors_with_lines() {
    let dir = tempdir();
    for (mtl, line) in [
        ("newmtl grey\nKd 0.5 0.5\n", 2),
        ("newmtl grey\n\nKs\n", 3),
        ("newmtl grey\nKd 0.5 nan 0.5\n", 2),
        ("newmtl grey\nKd -0.5\n", 2),
        ("newmtl grey\nillum 999\n", 2),
    ] {
        let err = obj_err(dir.path(), QUAD_OBJ, mtl);
        assert_contains(&err, &[&format!("quad.mtl:{line}:")]);
    }
    let err = obj_err(dir.path(), QUAD_OBJ, "newmtl grey\nKd 1.5\n");
    assert_contains(&err, &["quad.mtl:1:", "grey", "albedo"]);
    // Ni problems are reported at the Ni line, not at the newmtl line.
    let err = obj_err(dir.path(), QUAD_OBJ, "newmtl grey\nillum 7\nKd 0.5\nNi 0\n");
    assert_contains(&err, &["quad.mtl:4:", "Ni", "grey", "> 0"]);
    let err = obj_err(dir.path(), QUAD_OBJ, "newmtl grey\nillum 7\nNi -1\n");
    assert_contains(&err, &["quad.mtl:3:", "Ni", "negative"]);
    let err = obj_err(dir.path(), QUAD_OBJ, "newmtl grey\nillum 2\n\nNi -1\n");
    assert_contains(&err, &["quad.mtl:4:", "Ni"]);
}

#[test]
fn wording_duplicate_tables_empty_file_names_and_transform_arrays() {
    let dir = tempdir();
    let table = "[materials.m]\ntype = \"diffuse\"\nalbedo = 0.5\n";
    let toml = format!("{BASE}\n{table}{table}");
    let first = toml.lines().position(|l| l == "[materials.m]").unwrap() + 1;
    let err = load_err(dir.path(), &toml);
    assert_contains(
        &err,
        &["scene.toml:", "[materials.m]", "defined twice", &format!("first on line {first}")],
    );
    assert!(!err.contains("invalid table header"), "{err}");

    let mesh = "[[mesh]]\nfile = \"\"\nmaterial = \"m\"\n";
    let err = load_err(dir.path(), &format!("{BASE}\n{table}{mesh}"));
    assert_contains(&err, &["scene.toml", "mesh[0].file", "empty"]);
    assert!(!err.contains("directory"), "{err}");

    let shape = "[[shape]]\ntype = \"box\"\nmaterial = \"m\"\n";
    let matrix = "transform = [[2, 2, 2], [0, 90, 0], [0, 1, 0]]\n";
    let err = load_err(dir.path(), &format!("{BASE}\n{table}{shape}{matrix}"));
    assert_contains(&err, &["scene.toml", "`transform` as a table", "not read as a matrix"]);
    let err = load_err(
        dir.path(),
        &format!("{BASE}\n{table}{mesh}{matrix}").replace("\"\"", "\"a.obj\""),
    );
    assert_contains(&err, &["scene.toml", "`transform` as a table"]);
    // The table form still works.
    let table_form = "transform = { scale = 2, rotate = [0, 90, 0], translate = [0, 1, 0] }\n";
    let loaded = load_with(dir.path(), &format!("{table}{shape}{table_form}")).unwrap();
    assert_eq!(loaded.data.meshes.len(), 1);
}

#[test]
fn hostile_face_indices_are_errors_with_lines() {
    let dir = tempdir();
    let mtl = "newmtl grey\nKd 0.5\n";
    for face in [
        "f 1 2 99999999999999999999",
        "f 1 2 9223372036854775807",
        "f 1 2 -9223372036854775808",
        "f 0 1 2",
        "f 1 2 5",
        "f 1 2 -4",
        "f 1/1 2 3",
        "f 1//7 2 3",
        "f 1/2/3/4 2 3",
        "f 1 2 x",
    ] {
        let obj = format!("mtllib quad.mtl\nusemtl grey\nv 0 0 0\nv 1 0 0\nv 1 1 0\n{face}\n");
        let err = obj_err(dir.path(), &obj, mtl);
        assert_contains(&err, &["quad.obj:6:"]);
    }
    // Negative (relative) indices that are in range are fine.
    let obj = "mtllib quad.mtl\nusemtl grey\nv 0 0 0\nv 1 0 0\nv 1 1 0\nf -3 -2 -1\n";
    let scene = obj_scene(dir.path(), obj, mtl, "").unwrap().data;
    assert_eq!(scene.meshes[0].triangles.len(), 1);
}

#[test]
fn unknown_usemtl_is_an_error_with_its_line() {
    let dir = tempdir();
    let err = obj_err(
        dir.path(),
        &QUAD_OBJ.replace("usemtl grey", "usemtl gray"),
        "newmtl grey\nKd 0.5\n",
    );
    assert_contains(&err, &["quad.obj:2:", "gray", "grey"]);
    let no_lib = "usemtl grey\nv 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n";
    let err = obj_err(dir.path(), no_lib, "");
    assert_contains(&err, &["quad.obj:1:", "grey"]);
    // Without any usemtl, the faces need a material from the scene.
    let bare = "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n";
    let err = obj_err(dir.path(), bare, "");
    assert_contains(&err, &["quad.obj", "material"]);
}

#[test]
fn mtl_emission_and_models_map_to_materials() {
    let dir = tempdir();
    let obj = "mtllib quad.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
               o lamp\nusemtl lamp\nf 1 2 3\no mirror\nusemtl mirror\nf 1 3 4\n\
               o glass\nusemtl glass\nf 1 2 4\no shiny\nusemtl shiny\nf 2 3 4\n";
    let mtl = "newmtl lamp\nKd 0.5\nKe 1 2 3\n\
               newmtl mirror\nillum 3\nKs 0.9\n\
               newmtl glass\nillum 7\nNi 1.33\nKd 0\n\
               newmtl shiny\nKd 0.2\nKs 0.3\nNs 100\n";
    let scene = obj_scene(dir.path(), obj, mtl, "").unwrap().data;
    assert_eq!(scene.meshes.len(), 4);
    let by_name = |n: &str| scene.meshes.iter().find(|m| m.name.ends_with(n)).unwrap();
    let mat = |n: &str| &scene.materials[by_name(n).material as usize];
    assert_eq!(by_name("lamp").emission, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(by_name("mirror").emission, Vec3::ZERO);
    assert_eq!(mat("lamp"), &Material::Diffuse { albedo: Vec3::splat(0.5) });
    assert_eq!(mat("mirror"), &Material::Mirror { reflectance: Vec3::splat(0.9) });
    assert_eq!(mat("glass"), &Material::Dielectric { ior: 1.33, tint: Vec3::ONE });
    assert_eq!(
        mat("shiny"),
        &Material::Glossy {
            diffuse: Vec3::splat(0.2),
            specular: Vec3::splat(0.3),
            exponent: 100.0
        }
    );
}

#[test]
fn scene_materials_override_mtl_ones() {
    let dir = tempdir();
    let obj = "mtllib quad.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
               o a\nusemtl lamp\nf 1 2 3\no b\nusemtl grey\nf 1 3 4\n";
    let mtl = "newmtl lamp\nKd 0.5\nKe 4\nnewmtl grey\nKd 0.5\n";
    let red = "[materials.red]\ntype = \"diffuse\"\nalbedo = [0.5, 0, 0]\n";
    write(dir.path(), "quad.obj", obj);
    write(dir.path(), "quad.mtl", mtl);

    // Per MTL material.
    let scene = load_with(
        dir.path(),
        &format!("{red}[[mesh]]\nfile = \"quad.obj\"\noverrides = {{ grey = \"red\" }}\n"),
    )
    .unwrap()
    .data;
    let b = scene.meshes.iter().find(|m| m.name.ends_with(": b")).unwrap();
    assert_eq!(scene.material_names[b.material as usize], "red");
    let a = scene.meshes.iter().find(|m| m.name.ends_with(": a")).unwrap();
    assert_eq!(scene.material_names[a.material as usize], "quad.mtl:lamp");
    assert_eq!(a.emission, Vec3::splat(4.0));

    // Everything, with the emission replaced too.
    let scene = load_with(
        dir.path(),
        &format!("{red}[[mesh]]\nfile = \"quad.obj\"\nmaterial = \"red\"\nemission = 0\n"),
    )
    .unwrap()
    .data;
    assert_eq!(scene.materials.len(), 1);
    assert!(scene.meshes.iter().all(|m| m.material == 0 && m.emission == Vec3::ZERO));

    // Overriding a material the OBJ does not have is a typo.
    let err = load_with(
        dir.path(),
        &format!("{red}[[mesh]]\nfile = \"quad.obj\"\noverrides = {{ gery = \"red\" }}\n"),
    )
    .unwrap_err()
    .to_string();
    assert_contains(&err, &["scene.toml", "mesh[0].overrides", "gery", "grey, lamp"]);
}

#[test]
fn transformed_obj_with_normals() {
    let dir = tempdir();
    let obj =
        "mtllib quad.mtl\nusemtl grey\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 0 0 1\nvn 1 0 1\n\
               f 1//1 2//2 3//3\n";
    let scene = obj_scene(
        dir.path(),
        obj,
        "newmtl grey\nKd 0.5\n",
        "transform = { scale = [2, 1, 1], translate = [0, 0, 3] }",
    )
    .unwrap()
    .data;
    let mesh = &scene.meshes[0];
    assert!(mesh.positions.contains(&Vec3::new(2.0, 0.0, 3.0)));
    let normals = mesh.normals.as_ref().unwrap();
    assert!(normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
    // (1, 0, 1) under diag(2, 1, 1)'s inverse transpose → (0.5, 0, 1), normalised.
    let expected = Vec3::new(0.5, 0.0, 1.0).normalize();
    assert!(normals.iter().any(|n| (*n - expected).length() < 1e-5));
}

#[test]
fn bad_normals_are_dropped_and_empty_objects_skipped() {
    let dir = tempdir();
    let obj = "mtllib quad.mtl\nusemtl grey\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn nan 0 1\nvn 0 0 1\n\
               o tri\nf 1//1 2//2 3//2\no empty\n";
    let loaded = obj_scene(dir.path(), obj, "newmtl grey\nKd 0.5\n", "").unwrap();
    assert_eq!(loaded.data.meshes.len(), 1);
    assert!(loaded.data.meshes[0].normals.is_none());
    assert!(loaded.warnings.iter().any(|w| w.contains("quad.obj:6")), "{:?}", loaded.warnings);
    assert!(loaded.warnings.iter().any(|w| w.contains("'empty'")), "{:?}", loaded.warnings);
}

#[test]
fn obj_without_faces_is_a_warning() {
    let dir = tempdir();
    let loaded = obj_scene(dir.path(), "v 0 0 0\nv 1 0 0\n", "", "").unwrap();
    assert!(loaded.data.meshes.is_empty());
    assert!(loaded.warnings.iter().any(|w| w.contains("quad.obj") && w.contains("no faces")));
}

#[test]
fn garbage_input_never_panics() {
    let dir = tempdir();
    let inputs: Vec<Vec<u8>> = vec![
        b"\xff\xfe\x00v 1 2 3\n".to_vec(),
        b"f\nf 1\nl 1 2\np 1\nv 1 2\n".to_vec(),
        b"v 1 2 3 0\nf 1 1 1\n".to_vec(),
        b"o\ng\nusemtl\n".to_vec(),
        b"mtllib\nmtllib ../../../../../../nonexistent.mtl\n".to_vec(),
        b"vn 1\n".to_vec(),
        b"v 1 2 3 4 5\nv a b c\n".to_vec(),
        vec![b'f'; 10_000],
    ];
    for bytes in inputs {
        write(dir.path(), "quad.obj", &bytes);
        write(dir.path(), "quad.mtl", "newmtl\nKd\nNs\nd -halo\nKe 1 2 3 4\n");
        write(dir.path(), "scene.toml", format!("{BASE}\n[[mesh]]\nfile = \"quad.obj\"\n"));
        let result = std::panic::catch_unwind(|| load_scene_with_warnings(dir.path()));
        assert!(result.is_ok(), "the loader panicked on {:?}", String::from_utf8_lossy(&bytes));
    }
}

#[test]
fn environment_and_directional_lights_are_loaded() {
    let dir = tempdir();
    let scene = load_with(
        dir.path(),
        "[[light]]\ntype = \"directional\"\ndirection = [0, -2, 0]\nirradiance = [1, 2, 3]\n\
         [[light]]\ntype = \"environment\"\nradiance = 0.5\n",
    )
    .unwrap()
    .data;
    assert_eq!(scene.lights.len(), 3);
    assert_eq!(
        scene.lights[0],
        LightData::Point { position: Vec3::new(0.0, 2.0, 0.0), intensity: Vec3::ONE }
    );
    assert_eq!(
        scene.lights[1],
        LightData::Directional { direction: Vec3::NEG_Y, irradiance: Vec3::new(1.0, 2.0, 3.0) }
    );
    assert_eq!(scene.lights[2], LightData::Environment { radiance: Vec3::splat(0.5) });
}

#[test]
fn points_beyond_the_coordinate_limit_are_rejected() {
    let dir = tempdir();
    let shape = |body: &str| {
        format!("[materials.m]\ntype = \"diffuse\"\nalbedo = 0.5\n[[shape]]\nmaterial = \"m\"\n{body}\n")
    };
    // Within the limit before the transform, beyond it after.
    let err = load_with(
        dir.path(),
        &shape(
            "type = \"box\"\ntransform = { scale = [1e13, 1, 1], translate = [9.99999e17, 0, 0] }",
        ),
    )
    .unwrap_err()
    .to_string();
    assert_contains(&err, &["shape[0]", "beyond", "1e18"]);
    let err =
        load_with(dir.path(), &shape("type = \"sphere\"\nradius = 2e18")).unwrap_err().to_string();
    assert_contains(&err, &["shape[0]", "sphere reaches beyond"]);
    let toml = BASE.replace("position = [0, 0, -5]", "position = [0, 0, -1e19]");
    assert_contains(&load_err(dir.path(), &toml), &["camera.position", "within"]);
    // Large but representable scenes still load.
    load_with(dir.path(), &shape("type = \"box\"\ntransform = { scale = 1e11 }")).unwrap();
}
