//! One test per statement and mapping: small scenes written to a temporary folder and
//! loaded through the public entry point.

use super::*;
use crate::material::Material;
use crate::scene::LightData;
use crate::spectrum::Rgb;
use glam::Vec3;

/// Camera and film lines most tests share (the camera is not the subject).
const HEAD: &str =
    "Scale -1 1 1 LookAt 0 0 -5 0 0 0 0 1 0 Camera \"perspective\" \"float fov\" 40\n\
                    Film \"rgb\" \"integer xresolution\" 32 \"integer yresolution\" 16\n";

const TRI: &str =
    "Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 2]";

fn load_files(files: &[(&str, &[u8])]) -> Result<(PbrtScene, Vec<String>), String> {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in files {
        let path = dir.path().join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
    let mut warnings = Warnings::new();
    let scene = load(&dir.path().join(files[0].0), &mut warnings).map_err(|e| e.to_string())?;
    Ok((scene, warnings.into_messages()))
}

fn load_text(text: &str) -> Result<(PbrtScene, Vec<String>), String> {
    load_files(&[("scene.pbrt", text.as_bytes())])
}

fn world(body: &str) -> (PbrtScene, Vec<String>) {
    load_text(&format!("{HEAD}WorldBegin\n{body}")).unwrap()
}

fn mesh_points(s: &PbrtScene, k: usize) -> Vec<Vec3> {
    let m = &s.data.meshes[k];
    m.triangles.iter().flat_map(|t| t.map(|i| m.positions[i as usize])).collect()
}

fn winding_normal(s: &PbrtScene, mesh: usize, tri: usize) -> Vec3 {
    let m = &s.data.meshes[mesh];
    let [a, b, c] = m.triangles[tri].map(|i| m.positions[i as usize]);
    (b - a).cross(c - a).normalize()
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-5
}

#[test]
fn transforms_compose_in_pbrts_order() {
    // Translate then Scale: the scale applies first to the points.
    let (s, _) = world(&format!("Translate 1 0 0 Scale 2 2 2 {TRI}"));
    assert!(close(mesh_points(&s, 0)[1], Vec3::new(3.0, 0.0, 0.0)));
    let (s, _) = world(&format!("Rotate 90 0 0 1 {TRI}"));
    assert!(close(mesh_points(&s, 0)[1], Vec3::new(0.0, 1.0, 0.0)));
    // Transform replaces the CTM; its 16 numbers are column by column (translation last).
    let (s, _) =
        world(&format!("Translate 5 5 5 Transform [1 0 0 0 0 1 0 0 0 0 1 0 0 0 7 1] {TRI}"));
    assert!(close(mesh_points(&s, 0)[0], Vec3::new(0.0, 0.0, 7.0)));
    let (s, _) =
        world(&format!("Translate 1 0 0 ConcatTransform [2 0 0 0 0 2 0 0 0 0 2 0 0 0 0 1] {TRI}"));
    assert!(close(mesh_points(&s, 0)[1], Vec3::new(3.0, 0.0, 0.0)));
    let (s, _) = world(&format!(
        "Translate 0 3 0 CoordinateSystem \"up\" Identity Translate 9 9 9 CoordSysTransform \"up\" {TRI}"
    ));
    assert!(close(mesh_points(&s, 0)[0], Vec3::new(0.0, 3.0, 0.0)));
}

#[test]
fn active_transform_takes_pbrts_bare_keywords_and_renders_the_start_time() {
    // As pbrt-v4-scenes' killeroo-moving.pbrt writes it: bare keywords. The start time's
    // transform is rendered (1 0 2 here; the end time's 0 5 0 is not), with a note.
    let (s, w) = world(&format!(
        "AttributeBegin ActiveTransform StartTime Translate 1 0 0 ActiveTransform EndTime \
         Translate 0 5 0 ActiveTransform All Translate 0 0 2 {TRI} AttributeEnd\n\
         ActiveTransform \"All\" {TRI}"
    ));
    assert!(close(mesh_points(&s, 0)[0], Vec3::new(1.0, 0.0, 2.0)), "{:?}", mesh_points(&s, 0));
    assert!(close(mesh_points(&s, 1)[0], Vec3::ZERO));
    let motion: Vec<_> = w.iter().filter(|m| m.contains("no motion blur")).collect();
    assert_eq!(motion.len(), 1, "{w:?}");
    assert!(motion[0].contains("2 times") && motion[0].contains("scene.pbrt:4"), "{w:?}");
    // Transforms for both times say nothing.
    let (_, w) = world(&format!("ActiveTransform All Translate 1 0 0 {TRI}"));
    assert!(!w.iter().any(|m| m.contains("motion")), "{w:?}");
    for bad in ["ActiveTransform Sometimes", "ActiveTransform [ 1 ]", "ActiveTransform"] {
        let e = load_text(&format!("{HEAD}WorldBegin\n{bad}")).unwrap_err();
        assert!(e.contains("scene.pbrt:4") && e.contains("ActiveTransform"), "{bad}: {e}");
    }
}

#[test]
fn attributes_save_and_restore_the_graphics_state() {
    let (s, _) = world(&format!(
        "AttributeBegin Translate 1 0 0 Material \"diffuse\" \"rgb reflectance\" [0.1 0.2 0.3] {TRI} AttributeEnd {TRI}"
    ));
    assert!(close(mesh_points(&s, 0)[0], Vec3::X));
    assert!(close(mesh_points(&s, 1)[0], Vec3::ZERO));
    assert_eq!(
        s.data.materials[s.data.meshes[0].material as usize],
        Material::Diffuse { albedo: Rgb::new(0.1, 0.2, 0.3) }
    );
    // After AttributeEnd, pbrt's default material again: diffuse 0.5.
    assert_eq!(
        s.data.materials[s.data.meshes[1].material as usize],
        Material::Diffuse { albedo: Rgb::splat(0.5) }
    );
    let (s, _) = world(&format!("TransformBegin Translate 0 0 1 TransformEnd {TRI}"));
    assert!(close(mesh_points(&s, 0)[0], Vec3::ZERO));
}

#[test]
fn orientation_follows_reverse_orientation_and_handedness() {
    // The scene is mirrored for ovcm's camera (Scale -1 1 1 makes none needed here), so
    // winding normals compare directly with pbrt's.
    let (s, _) = world(&format!("AreaLightSource \"diffuse\" \"rgb L\" [1 1 1] {TRI}"));
    assert!(close(winding_normal(&s, 0, 0), Vec3::Z));
    let (s, _) = world(&format!("ReverseOrientation {TRI}"));
    assert!(close(winding_normal(&s, 0, 0), -Vec3::Z));
    // A handedness-swapping transform keeps pbrt's front: the normal transforms as a normal.
    let (s, _) = world(&format!("Scale 1 1 -1 {TRI}"));
    assert!(close(winding_normal(&s, 0, 0), -Vec3::Z));
    let (s, _) = world(&format!("Scale 1 1 -1 ReverseOrientation {TRI}"));
    assert!(close(winding_normal(&s, 0, 0), Vec3::Z));
    // Per-vertex normals decide the front.
    let (s, _) = world(&format!("{TRI} \"normal N\" [0 0 -1 0 0 -1 0 0 -1]"));
    assert!(close(winding_normal(&s, 0, 0), -Vec3::Z));
}

#[test]
fn includes_and_imports_resolve_against_the_main_files_folder() {
    let main = format!("{HEAD}WorldBegin Include \"sub/a.pbrt\" Import \"sub/b.pbrt\"");
    let (s, _) = load_files(&[
        ("scene.pbrt", main.as_bytes()),
        ("sub/a.pbrt", format!("Translate 1 0 0 {TRI}").as_bytes()),
        // Relative to the main file, not to sub/.
        ("sub/b.pbrt", b"Include \"sub/c.pbrt\""),
        ("sub/c.pbrt", TRI.as_bytes()),
    ])
    .unwrap();
    assert_eq!(s.data.meshes.len(), 2);
    // The CTM carries across the Include (it is not a scope).
    assert!(close(mesh_points(&s, 1)[0], Vec3::X));
    assert_eq!(s.files.len(), 4);
}

#[test]
fn named_materials_and_textures() {
    let (s, w) = world(&format!(
        "Texture \"t\" \"spectrum\" \"constant\" \"rgb value\" [0.2 0.4 0.6]\n\
         MakeNamedMaterial \"m\" \"string type\" \"diffuse\" \"texture reflectance\" \"t\"\n\
         MakeNamedMaterial \"metal\" \"string type\" \"conductor\" \"spectrum eta\" \"metal-Ag-eta\" \"spectrum k\" \"metal-Ag-k\"\n\
         NamedMaterial \"m\" {TRI} NamedMaterial \"metal\" {TRI}"
    ));
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(
        s.data.materials[s.data.meshes[0].material as usize],
        Material::Diffuse { albedo: Rgb::new(0.2, 0.4, 0.6) }
    );
    assert!(matches!(
        s.data.materials[s.data.meshes[1].material as usize],
        Material::Mirror { .. }
    ));
    let e = load_text(&format!("{HEAD}WorldBegin MakeNamedMaterial \"glass\" \"string type\" \"dielectric\" NamedMaterial \"glas\"")).unwrap_err();
    assert!(e.contains("did you mean \"glass\""), "{e}");
}

#[test]
fn an_image_texture_is_its_average_with_a_warning() {
    // A 2×1 PNG, black and white: sRGB 255 is linear 1, so the mean is 0.5.
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, 2, 1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&[0, 0, 0, 255, 255, 255]).unwrap();
    }
    let text = format!(
        "{HEAD}WorldBegin Texture \"img\" \"spectrum\" \"imagemap\" \"string filename\" \"tex.png\"\n\
         Material \"diffuse\" \"texture reflectance\" \"img\" {TRI}"
    );
    let (s, w) = load_files(&[("scene.pbrt", text.as_bytes()), ("tex.png", &png_bytes)]).unwrap();
    assert_eq!(
        s.data.materials[s.data.meshes[0].material as usize],
        Material::Diffuse { albedo: Rgb::splat(0.5) }
    );
    assert!(w.iter().any(|m| m.contains("average")), "{w:?}");
}

#[test]
fn lights_map_with_their_transforms_and_scales() {
    let (s, _) = world(
        "Translate 0 2 0 LightSource \"point\" \"rgb I\" [1 2 3] \"float scale\" 2\n\
         LightSource \"distant\" \"point3 from\" [0 10 0] \"point3 to\" [0 0 0] \"blackbody L\" 6500\n\
         LightSource \"infinite\" \"rgb L\" [0.1 0.1 0.1]",
    );
    assert_eq!(
        s.data.lights[0],
        LightData::Point { position: Vec3::new(0.0, 2.0, 0.0), intensity: Rgb::new(2.0, 4.0, 6.0) }
    );
    match s.data.lights[1] {
        LightData::Directional { direction, irradiance } => {
            assert!(close(direction, -Vec3::Y));
            assert!((irradiance.dot(Vec3::new(0.2126, 0.7152, 0.0722)) - 1.0).abs() < 0.03);
        }
        ref other => panic!("{other:?}"),
    }
    assert_eq!(s.data.lights[2], LightData::Environment { radiance: Rgb::splat(0.1) });
    let (s, w) = world("LightSource \"spot\" \"rgb I\" [1 1 1]");
    assert!(s.data.lights.is_empty());
    assert!(w.iter().any(|m| m.contains("\"spot\" is not supported")), "{w:?}");
    let e = load_text(&format!("{HEAD}WorldBegin LightSource \"point\" \"float power\" 10"))
        .unwrap_err();
    assert!(e.contains("power"), "{e}");
}

#[test]
fn area_lights_and_spheres() {
    let (s, w) = world(
        "AttributeBegin AreaLightSource \"diffuse\" \"rgb L\" [4 4 4] \"float scale\" 0.5 \"bool twosided\" true\n\
         Translate 0 1 0 Scale 2 2 2 Shape \"sphere\" \"float radius\" 0.5 AttributeEnd\n\
         Shape \"sphere\" \"float zmax\" 0.5",
    );
    assert_eq!(s.data.spheres[0].emission, Rgb::splat(2.0));
    assert!((s.data.spheres[0].radius - 1.0).abs() < 1e-6);
    assert!(close(s.data.spheres[0].center, Vec3::Y));
    assert_eq!(s.data.spheres[1].emission, Rgb::ZERO);
    assert!(w.iter().any(|m| m.contains("twosided")), "{w:?}");
    assert!(w.iter().any(|m| m.contains("partial sphere")), "{w:?}");
}

#[test]
fn two_sided_area_lights_emit_from_the_back_of_triangle_shapes() {
    let (s, w) = world(&format!(
        "AttributeBegin AreaLightSource \"diffuse\" \"rgb L\" [1 1 1] \"bool twosided\" true\n\
         {TRI}\nAttributeEnd\n\
         AttributeBegin AreaLightSource \"diffuse\" \"rgb L\" [1 1 1]\n{TRI}\nAttributeEnd\n\
         AttributeBegin AreaLightSource \"diffuse\" \"rgb L\" [0 0 0] \"bool twosided\" true\n\
         {TRI}\nAttributeEnd\n\
         ObjectBegin \"o\" AreaLightSource \"diffuse\" \"bool twosided\" true {TRI} ObjectEnd"
    ));
    // The two-sided emitter (mesh 0) gets its back light; the one-sided one (mesh 1) and
    // the black one (mesh 2) do not, nor the instanced one (which does not emit at all).
    assert_eq!(s.data.meshes.len(), 3);
    assert_eq!(s.data.meshes[0].emission, Rgb::ONE);
    assert_eq!(s.data.lights, vec![LightData::MeshBack { mesh: 0 }]);
    assert!(!w.iter().any(|m| m.contains("twosided")), "{w:?}");
    assert!(w.iter().any(|m| m.contains("inside ObjectBegin")), "{w:?}");
}

#[test]
fn shapes_bilinear_disk_and_loop_subdivision() {
    let (s, w) = world(
        "Shape \"bilinearmesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0 1 1 0]\n\
         Shape \"disk\" \"float radius\" 2\n\
         Shape \"loopsubdiv\" \"integer levels\" 2 \"point3 P\" [1 0 0 -1 0 0 0 1 0 0 -1 0 0 0 1 0 0 -1]\n\
         \"integer indices\" [0 2 4 2 1 4 1 3 4 3 0 4 2 0 5 1 2 5 3 1 5 0 3 5]\n\
         Shape \"cylinder\"",
    );
    assert_eq!(s.data.meshes[0].triangles.len(), 2);
    assert_eq!(s.data.meshes[1].triangles.len(), shapes::DISK_SEGMENTS as usize);
    assert_eq!(s.data.meshes[2].triangles.len(), 8 * 16);
    assert!(w.iter().any(|m| m.contains("\"cylinder\" is not supported")), "{w:?}");
}

#[test]
fn plymesh_reads_binary_and_gzip() {
    let ply = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
                element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    let mut gz = Vec::new();
    {
        use std::io::Write;
        let mut e = flate2::write::GzEncoder::new(&mut gz, flate2::Compression::fast());
        e.write_all(ply).unwrap();
        e.finish().unwrap();
    }
    let text = format!("{HEAD}WorldBegin Shape \"plymesh\" \"string filename\" \"a.ply\" Shape \"plymesh\" \"string filename\" \"b.ply.gz\"");
    let (s, _) =
        load_files(&[("scene.pbrt", text.as_bytes()), ("a.ply", ply), ("b.ply.gz", &gz)]).unwrap();
    assert_eq!(s.data.meshes.len(), 2);
    assert_eq!(s.data.meshes[1].triangles.len(), 2);
}

#[test]
fn materials_map_to_ovcms_models() {
    let (s, w) = world(&format!(
        "Material \"dielectric\" \"float eta\" 1.33 {TRI}\n\
         Material \"conductor\" \"float roughness\" 0.09 {TRI}\n\
         Material \"coateddiffuse\" \"rgb reflectance\" [0.5 0.5 0.5] \"float roughness\" 0.1 {TRI}\n\
         Material \"interface\" {TRI}\n\
         Material \"subsurface\" {TRI}"
    ));
    let m = |k: usize| &s.data.materials[s.data.meshes[k].material as usize];
    assert_eq!(m(0), &Material::Dielectric { ior: 1.33, tint: Rgb::ONE });
    assert!(
        matches!(m(1), Material::RoughConductor { roughness, .. } if (roughness - 0.3).abs() < 1e-6)
    );
    assert!(matches!(m(2), Material::Glossy { .. }));
    // The interface's shape is left out: four meshes.
    assert_eq!(s.data.meshes.len(), 4);
    assert!(matches!(m(3), Material::Diffuse { .. }));
    for needle in ["glossy", "interface", "subsurface", "GGX"] {
        assert!(w.iter().any(|x| x.contains(needle)), "{needle}: {w:?}");
    }
}

#[test]
fn film_sampler_and_integrator_give_the_defaults() {
    let (s, _) = load_text(
        "LookAt 0 0 -5 0 0 0 0 1 0 Camera \"perspective\" Film \"rgb\" \"integer xresolution\" 100 \
         \"integer yresolution\" 50 \"string filename\" \"out.exr\" Sampler \"halton\" \"integer pixelsamples\" 128 \
         Integrator \"volpath\" \"integer maxdepth\" 7 WorldBegin",
    )
    .unwrap();
    assert_eq!(s.defaults.spp, Some(128));
    assert_eq!(s.defaults.output, Some("out.exr".into()));
    assert_eq!(s.data.max_depth, 8);
    assert_eq!((s.data.camera.width, s.data.camera.height), (100, 50));
    assert_eq!(s.data.test_resolution, (64, 32));
    // pbrt's default fov (90) is the shorter axis's: here the vertical one.
    assert!((s.data.camera.vertical_fov_degrees - 90.0).abs() < 1e-3);
}

#[test]
fn unsupported_statements_are_warned_once_with_counts() {
    let (_, w) = world(&format!(
        "Option \"bool disablepixeljitter\" true {TRI} \"float bogus\" 1 {TRI} \"float bogus\" 2"
    ));
    assert!(w.iter().any(|m| m.contains("Option statements are ignored")), "{w:?}");
    let bogus: Vec<_> = w.iter().filter(|m| m.contains("bogus")).collect();
    assert_eq!(bogus.len(), 1, "{w:?}");
    assert!(bogus[0].contains("2 times") && bogus[0].contains("scene.pbrt:4"), "{w:?}");
    let (_, w) =
        load_text(&format!("{HEAD}Camera \"perspective\" \"float lensradius\" 0.1 WorldBegin"))
            .unwrap();
    assert!(w.iter().any(|m| m.contains("pinhole")), "{w:?}");
}

#[test]
fn object_instances_place_their_objects() {
    let (s, _) = world(&format!(
        "ObjectBegin \"o\" {TRI} ObjectEnd Translate 5 0 0 ObjectInstance \"o\" Translate 5 0 0 ObjectInstance \"o\""
    ));
    assert_eq!(s.instance_count, 2);
    assert_eq!(s.instanced_triangles, 2);
    // Stored once, placed twice: no copies among the world's meshes.
    assert!(s.data.meshes.is_empty());
    let inst = &s.data.instancing;
    assert_eq!(inst.prototypes.len(), 1);
    assert_eq!(inst.prototypes[0].meshes[0].triangles.len(), 1);
    assert_eq!(inst.instances.len(), 2);
    let placed: Vec<Vec3> =
        inst.instances.iter().map(|i| i.world_from_object.transform_point3(Vec3::ZERO)).collect();
    assert!(
        close(placed[0], Vec3::new(5.0, 0.0, 0.0)) && close(placed[1], Vec3::new(10.0, 0.0, 0.0))
    );
    // An undefined object is a warning, an instance inside an object an error.
    let (s, w) = world("ObjectInstance \"nothing\"");
    assert!(s.data.instancing.instances.is_empty());
    assert!(w.iter().any(|m| m.contains("no such object")), "{w:?}");
    let e =
        load_text(&format!("{HEAD}WorldBegin ObjectBegin \"a\" ObjectInstance \"a\"")).unwrap_err();
    assert!(e.contains("inside ObjectBegin"), "{e}");
    // pbrt-v4 does not instance area lights: the shape is kept without emission.
    let (s, w) = world(&format!(
        "ObjectBegin \"l\" AreaLightSource \"diffuse\" {TRI} ObjectEnd ObjectInstance \"l\""
    ));
    assert_eq!(s.data.instancing.prototypes[0].meshes[0].emission, Rgb::ZERO);
    assert!(w.iter().any(|m| m.contains("does not instance area lights")), "{w:?}");
}

#[test]
fn statements_out_of_place_are_errors_with_positions() {
    let e = load_text(&format!("{HEAD}{TRI}")).unwrap_err();
    assert!(e.contains("scene.pbrt:3:1") && e.contains("before WorldBegin"), "{e}");
    let e = load_text(&format!("{HEAD}WorldBegin AttributeEnd")).unwrap_err();
    assert!(e.contains("without a matching AttributeBegin"), "{e}");
    let e = load_text(&format!("{HEAD}WorldBegin Camera \"perspective\"")).unwrap_err();
    assert!(e.contains("after WorldBegin"), "{e}");
    let e = load_text(HEAD).unwrap_err();
    assert!(e.contains("no WorldBegin"), "{e}");
    let e = load_text(&format!("{HEAD}WorldBegin Shape \"sphear\"")).unwrap_err();
    assert!(e.contains("did you mean \"sphere\""), "{e}");
}
