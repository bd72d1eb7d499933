//! The command line on good and bad input: clear messages naming the file and the problem, a
//! non-zero exit, no panic, and nothing already on disk destroyed.

mod common;

use common::{fails_with, ovcm, stderr};
use std::path::Path;
use std::process::{Command, Output};

const SCENE_HEAD: &str = r#"
description = "a test scene"
[camera]
position = [0, 1, 3]
look_at = [0, 1, 0]
fov = 40
resolution = [16, 16]
[materials.white]
type = "diffuse"
albedo = 0.5
[[light]]
type = "point"
position = [0, 2, 0]
intensity = 5
"#;

fn write_scene(dir: &Path, body: &str) -> String {
    let path = dir.join("scene.toml");
    std::fs::write(&path, format!("{SCENE_HEAD}{body}")).unwrap();
    path.to_string_lossy().into_owned()
}

#[test]
fn renders_a_small_image_and_its_statistics() {
    let dir = tempfile::tempdir().unwrap();
    let o = ovcm(
        &[
            "render",
            "--spp",
            "2",
            "--width",
            "24",
            "--height",
            "16",
            "-o",
            "out.exr",
            "--stats-json",
            "s.json",
            "--quiet",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("out.exr") && stdout.contains("out.png"), "says where: {stdout}");
    assert!(dir.path().join("out.png").metadata().unwrap().len() > 0);
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("s.json")).unwrap()).unwrap();
    // The default algorithm (the quick start's).
    assert_eq!(stats["algo"], "vcm");
    assert_eq!(stats["spp"], 2);
    assert_eq!((stats["width"].as_u64(), stats["height"].as_u64()), (Some(24), Some(16)));
    assert_eq!(stats["rays"]["primary"], 24 * 16 * 2);
    for part in ["load", "hash", "bvh"] {
        assert!(stats["setup_seconds"][part].as_f64().is_some_and(|s| s >= 0.0), "{part}");
    }
    assert!(stdout.contains("Embree BVH built in"), "says what happened before: {stdout}");
    assert!(stats["rays"]["shadow"].as_u64().unwrap() > 0);

    let c = ovcm(&["compare", "out.exr", "out.exr", "--json"], dir.path());
    assert!(c.status.success(), "{}", stderr(&c));
    let cmp: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap();
    assert_eq!(cmp["rmse"], 0.0);
}

/// Every key path of `value` with the JSON type of its value, objects' keys in the order of
/// the text (`serde_json::Value` keeps them sorted, as the text must be).
fn json_shape(value: &serde_json::Value, path: &str, out: &mut Vec<String>) {
    use serde_json::Value;
    let kind = match value {
        Value::Null => "null",
        Value::Bool(_) => "bool",
        Value::Number(n) if n.is_f64() => "float",
        Value::Number(_) => "integer",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    };
    out.push(format!("{path}: {kind}"));
    if let Value::Object(map) = value {
        for (key, v) in map {
            json_shape(v, &format!("{path}.{key}"), out);
        }
    }
}

/// The keys and types of `render --stats-json` as they were when it was a hand-built
/// `json!` object: scripts read this file, so a change must be deliberate (and versioned).
#[test]
fn the_statistics_json_keeps_its_keys_types_and_sorted_order() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["render", "--algo", "vcm", "--iterations", "2", "--width", "8", "--height", "8"];
    let more = ["-o", "a.exr", "--stats-json", "s.json", "--checkpoint-every", "100", "--quiet"];
    let o = ovcm(&[&args[..], &more[..]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("s.json")).unwrap();
    let stats: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut shape = Vec::new();
    json_shape(&stats, "", &mut shape);
    let provenance: Vec<String> = shape
        .iter()
        .filter(|line| line.starts_with(".provenance."))
        .map(|line| line.trim_end_matches(": string").to_owned())
        .collect();
    shape.retain(|line| !line.starts_with(".provenance."));
    let expected = [
        ": object",
        ".algo: string",
        ".checkpoint: string",
        ".first_iteration: integer",
        ".height: integer",
        ".interrupted: bool",
        ".iterations: string",
        ".max_depth: integer",
        ".mean_pixel_std: float",
        ".memory_estimate_bytes: integer",
        ".mrays_per_second: float",
        ".nonfinite_samples: integer",
        ".provenance: object",
        ".rays: object",
        ".rays.bounce: integer",
        ".rays.primary: integer",
        ".rays.shadow: integer",
        ".resumed_iterations: integer",
        ".samples_per_second: float",
        ".scene: string",
        ".scene_hash: string",
        ".seconds: float",
        ".seed: integer",
        ".setup_seconds: object",
        ".setup_seconds.bvh: float",
        ".setup_seconds.hash: float",
        ".setup_seconds.load: float",
        ".spp: integer",
        ".threads: integer",
        ".width: integer",
    ];
    assert_eq!(shape, expected);
    // The provenance is the EXR's: versions, hash, date and the image's settings.
    let mut settings: Vec<&str> =
        provenance.iter().filter_map(|p| p.strip_prefix(".provenance.settings.")).collect();
    settings.sort_unstable();
    assert_eq!(
        settings,
        [
            "algorithm",
            "corr_angle",
            "density_cells",
            "general_mis",
            "height",
            "light_paths",
            "max_depth",
            "ovcm_c",
            "ovcm_delta",
            "ovcm_epsilon",
            "ovcm_window",
            "path_length",
            "radius",
            "radius_alpha",
            "seed",
            "technique",
            "width",
        ]
    );
    for key in ["date", "embree", "scene_hash", "version"] {
        assert!(provenance.contains(&format!(".provenance.{key}")), "{key}: {provenance:?}");
    }
    // The text lists the keys in sorted order, as the `json!` object did: byte for byte the
    // same file but for the numbers.
    let keys_in_text: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("  \"")?.split_once('"').map(|(k, _)| k))
        .collect();
    let mut sorted = keys_in_text.clone();
    sorted.sort_unstable();
    assert_eq!(keys_in_text, sorted);
    assert_eq!(stats["checkpoint"], "a.checkpoint");
}

#[test]
fn the_exr_and_the_statistics_say_how_the_image_was_made() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["render", "--algo", "vcm", "--spp", "1", "--width", "8", "--height", "8"];
    let more = ["--radius", "0.004", "--max-depth", "5", "-o", "a.exr", "--stats-json", "s.json"];
    let o = ovcm(&[&args[..], &more[..], &["--quiet"]].concat(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, meta) = ovcm::image_io::read_exr(dir.path().join("a.exr")).unwrap();
    let meta = meta.expect("metadata");
    let get = |key: &str| {
        meta.provenance
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.clone())
            .unwrap_or_else(|| panic!("no ovcm.{key} in {:?}", meta.provenance))
    };
    assert_eq!(get("version"), env!("CARGO_PKG_VERSION"));
    assert!(get("embree").starts_with(['3', '4']), "{}", get("embree"));
    assert_eq!(get("scene_hash").len(), 64);
    assert!(get("date").starts_with("20") && get("date").ends_with('Z'), "{}", get("date"));
    assert_eq!(get("settings.max_depth"), "5");
    assert_eq!(get("settings.radius"), "0.004");
    for key in ["radius_alpha", "ovcm_c", "ovcm_epsilon", "light_paths", "seed", "algorithm"] {
        get(&format!("settings.{key}"));
    }
    assert_eq!((meta.algorithm.as_str(), meta.spp), ("vcm", 1));
    // The default camera looks along +z from z = −0.8: camera z is world z, shifted.
    let m = meta.world_to_camera.expect("worldToCamera");
    assert!((m[10] - 1.0).abs() < 1e-6 && (m[11] - 0.8).abs() < 1e-6, "{m:?}");
    // worldToNDC takes the point 1 in front of the camera (at (0.278, 0.273, −0.8), looking
    // along +z, so the image's right is −x) to the image's centre (0.5, 0.5), and a point up
    // and to the left of it towards the top-left corner (0, 0).
    let ndc = meta.world_to_ndc.expect("worldToNDC");
    let project = |p: [f32; 3]| {
        let h: Vec<f32> = (0..4)
            .map(|r| (0..3).map(|c| ndc[4 * r + c] * p[c]).sum::<f32>() + ndc[4 * r + 3])
            .collect();
        (h[0] / h[3], h[1] / h[3], h[2] / h[3])
    };
    let (u, v, z) = project([0.278, 0.273, 0.2]);
    assert!((u - 0.5).abs() < 1e-5 && (v - 0.5).abs() < 1e-5 && (0.0..1.0).contains(&z), "{u} {v}");
    let (u, v, _) = project([0.378, 0.373, 0.2]);
    assert!(u < 0.5 && v < 0.5, "up-left goes to the top-left: {u} {v}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("s.json")).unwrap()).unwrap();
    for (key, value) in &meta.provenance {
        assert_eq!(stats["provenance"][key].as_str(), Some(value.as_str()), "{key}");
    }
}

#[test]
fn every_option_and_argument_has_help_text() {
    let dir = tempfile::tempdir().unwrap();
    for sub in ["render", "experiment", "profile", "merge", "compare", "scenes"] {
        let o = ovcm(&[sub, "-h"], dir.path());
        assert!(o.status.success(), "{sub} -h: {}", stderr(&o));
        let help = String::from_utf8_lossy(&o.stdout).into_owned();
        for line in help.lines() {
            let entry = line.trim_start();
            if !entry.starts_with(['-', '<', '[']) {
                continue;
            }
            // "  --flag <VALUE>   What it does": a gap of two spaces, then the description.
            let described = entry.split("  ").map(str::trim).filter(|p| !p.is_empty()).count() > 1;
            assert!(described, "{sub}: no help text for {entry:?}");
        }
    }
    let render = String::from_utf8_lossy(&ovcm(&["render", "-h"], dir.path()).stdout).into_owned();
    for heading in ["Algorithm and budget:", "Output:", "Bidirectional heuristics:", "Diagnostics:"]
    {
        assert!(render.contains(heading), "render -h lacks the heading {heading}");
    }
}

#[test]
fn malformed_toml_names_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "[[shape]\ntype = \"sphere\"\n");
    let line = format!(":{}:", SCENE_HEAD.lines().count() + 1);
    fails_with(&ovcm(&["render", &scene, "-o", "x.exr"], dir.path()), &["scene.toml", &line]);
    assert!(!dir.path().join("x.exr").exists());
}

#[test]
fn missing_obj_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "[[mesh]]\nfile = \"nowhere.obj\"\nmaterial = \"white\"\n");
    fails_with(&ovcm(&["render", &scene, "-o", "x.exr"], dir.path()), &["nowhere.obj"]);
}

#[test]
fn unknown_material_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(
        dir.path(),
        "[[shape]]\ntype = \"sphere\"\ncenter = [0, 1, 0]\nradius = 0.5\nmaterial = \"chrome\"\n",
    );
    fails_with(&ovcm(&["render", &scene, "-o", "x.exr"], dir.path()), &["scene.toml", "chrome"]);
}

#[test]
fn nan_vertex_names_the_obj_and_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("bad.obj"), "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n").unwrap();
    let scene = write_scene(dir.path(), "[[mesh]]\nfile = \"bad.obj\"\nmaterial = \"white\"\n");
    fails_with(&ovcm(&["render", &scene, "-o", "x.exr"], dir.path()), &["bad.obj", ":3"]);
}

#[test]
fn impossible_parameters_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(&ovcm(&["render", "--width", "0", "--height", "8"], dir.path()), &["resolution"]);
    // One budget vocabulary: the message names --iterations whichever spelling was used.
    for spelling in ["--iterations", "--spp"] {
        for command in ["render", "profile"] {
            let o = ovcm(&[command, spelling, "0"], dir.path());
            fails_with(&o, &["--iterations must be at least 1"]);
        }
    }
    fails_with(&ovcm(&["render", "--time=-3"], dir.path()), &["--time"]);
    fails_with(&ovcm(&["render", "--radius-alpha", "1.5"], dir.path()), &["--radius-alpha"]);
    for delta in ["1", "-0.1", "nan"] {
        let args = ["render", "--algo", "ovcm", "--ovcm-delta", delta];
        fails_with(&ovcm(&args, dir.path()), &["--ovcm-delta", "[0, 1)"]);
    }
    for angle in ["0", "-1", "90", "nan"] {
        let args = ["render", "--algo", "vcm-corr", "--corr-angle", angle];
        fails_with(&ovcm(&args, dir.path()), &["--corr-angle", "(0, 90) degrees"]);
    }
    for length in ["0", "11"] {
        let args = ["render", "--path-length", length, "--max-depth", "10"];
        fails_with(&ovcm(&args, dir.path()), &["--path-length", "--max-depth (10)"]);
    }
    fails_with(&ovcm(&["render", "no-such-scene"], dir.path()), &["no-such-scene", "cornell-box"]);
    let scene = write_scene(dir.path(), "");
    let zero = std::fs::read_to_string(&scene).unwrap().replace("[16, 16]", "[0, 16]");
    std::fs::write(&scene, zero).unwrap();
    fails_with(&ovcm(&["render", &scene], dir.path()), &["scene.toml", "resolution"]);
    assert!(!dir.path().join("renders").exists(), "nothing written for a refused render");
}

#[test]
fn unwritable_output_is_refused_before_rendering_and_keeps_old_files() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &ovcm(&["render", "--spp", "1", "-o", "missing-dir/out.exr"], dir.path()),
        &["missing-dir"],
    );
    // An existing output survives a failed run.
    std::fs::write(dir.path().join("keep.exr"), b"old").unwrap();
    let o = ovcm(&["render", "--spp", "1", "--width", "0", "-o", "keep.exr"], dir.path());
    assert!(!o.status.success());
    assert_eq!(std::fs::read(dir.path().join("keep.exr")).unwrap(), b"old");
    // A directory where the image should go.
    std::fs::create_dir(dir.path().join("taken.exr")).unwrap();
    fails_with(&ovcm(&["render", "--spp", "1", "-o", "taken.exr"], dir.path()), &["taken.exr"]);
}

#[test]
fn scenes_lists_the_bundled_default() {
    let dir = tempfile::tempdir().unwrap();
    let o = ovcm(&["scenes"], dir.path());
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("cornell-box"));
}

#[test]
fn bundled_scenes_are_found_by_a_copied_binary_and_through_ovcm_scenes() {
    let dir = tempfile::tempdir().unwrap();
    let copy_scene = |from: &str, to: &Path| {
        std::fs::create_dir_all(to).unwrap();
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(from);
        for entry in std::fs::read_dir(src).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    };
    // A binary copied elsewhere finds the scenes/ folder beside it.
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::copy(env!("CARGO_BIN_EXE_ovcm"), bin.join("ovcm")).unwrap();
    copy_scene("cornell-box", &bin.join("scenes/cornell-box"));
    copy_scene("cornell-box", &bin.join("scenes/beside-the-binary"));
    let listed = |o: Output| {
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let run = |envs: &[(&str, &Path)]| {
        let mut command = Command::new(bin.join("ovcm"));
        command.arg("scenes").current_dir(dir.path()).env_remove("OVCM_SCENES");
        for (k, v) in envs {
            command.env(k, v);
        }
        // A test thread that forks while the copy's write handle is open (between its fork
        // and exec) keeps the file busy for a moment: retry then, as build tools do.
        for _ in 0..100 {
            match command.output() {
                Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy => {
                    std::thread::sleep(std::time::Duration::from_millis(20))
                }
                result => return result.unwrap(),
            }
        }
        panic!("the copied binary stayed busy");
    };
    let beside = listed(run(&[]));
    assert!(beside.contains("beside-the-binary"), "{beside}");
    // OVCM_SCENES names another folder, which wins.
    let elsewhere = dir.path().join("elsewhere");
    copy_scene("glossy", &elsewhere.join("from-the-variable"));
    let from_env = listed(run(&[("OVCM_SCENES", &elsewhere)]));
    assert!(from_env.contains("from-the-variable"), "{from_env}");
    assert!(!from_env.contains("beside-the-binary"), "{from_env}");
}

#[test]
fn a_render_that_cannot_fit_in_memory_is_refused_before_it_starts() {
    let dir = tempfile::tempdir().unwrap();
    // 16384² VCM: the film alone is 20 GiB, the light vertices hundreds more.
    let o = ovcm(
        &["render", "--algo", "vcm", "--width", "16384", "--height", "16384", "-o", "x.exr"],
        dir.path(),
    );
    fails_with(&o, &["16384x16384", "needs about", "GiB", "light vertices", "available"]);
    // Against an explicit limit, whatever the machine has.
    let o = ovcm(
        &["render", "--algo", "vcm", "--width", "1024", "--height", "1024", "--max-memory", "1G"],
        dir.path(),
    );
    fails_with(&o, &["needs about", "only 1.0 GiB", "--max-memory"]);
    let o = ovcm(&["render", "--max-memory", "lots"], dir.path());
    fails_with(&o, &["--max-memory", "lots"]);
    assert!(!dir.path().join("x.exr").exists() && !dir.path().join("renders").exists());
    // A limit that fits.
    let o = ovcm(
        &[
            "render",
            "--spp",
            "1",
            "--width",
            "8",
            "--height",
            "8",
            "--max-memory",
            "1T",
            "-o",
            "x.exr",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn one_and_two_threads_give_the_same_pixels() {
    let dir = tempfile::tempdir().unwrap();
    for algo in ["pt", "bpt", "vcm"] {
        let mut images = Vec::new();
        for threads in ["1", "2"] {
            let out = format!("{algo}-{threads}.exr");
            let o = ovcm(
                &[
                    "render",
                    "--algo",
                    algo,
                    "--spp",
                    "3",
                    "--width",
                    "40",
                    "--height",
                    "24",
                    "--threads",
                    threads,
                    "--quiet",
                    "-o",
                    &out,
                ],
                dir.path(),
            );
            assert!(o.status.success(), "{}", stderr(&o));
            let (image, _) = ovcm::image_io::read_exr(dir.path().join(&out)).unwrap();
            images.push(
                image.pixels.iter().map(|p| p.to_array().map(f32::to_bits)).collect::<Vec<_>>(),
            );
        }
        assert_eq!(images[0], images[1], "{algo}: 1 and 2 threads differ");
    }
}

#[test]
fn the_end_of_run_line_and_stats_report_dropped_samples() {
    let dir = tempfile::tempdir().unwrap();
    let o = ovcm(
        &[
            "render",
            "--spp",
            "1",
            "--width",
            "8",
            "--height",
            "8",
            "--stats-json",
            "s.json",
            "-o",
            "x.exr",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 non-finite samples dropped"));
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("s.json")).unwrap()).unwrap();
    assert_eq!(stats["nonfinite_samples"], 0);
    assert_eq!(stats["interrupted"], false);
    assert!(stats["memory_estimate_bytes"].as_u64().unwrap() > 8 * 8 * 80);
}

#[test]
fn a_closed_stdout_is_not_a_panic() {
    // `ovcm scenes | head -1`: the reader goes away before ovcm has written everything.
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ovcm"))
        .args(["render", "--spp", "1", "--width", "8", "--height", "8", "-o", "x.exr", "--quiet"])
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // close the pipe's read end at once
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.status.success(), "{err}");
    assert!(dir.path().join("x.exr").exists());
}

// ---- Issue 14: never overwrite an input, never exhaust the machine, never hang -------------

const TINY: [&str; 7] = ["--width", "8", "--height", "8", "--spp", "1", "--quiet"];

/// `ovcm render SCENE ARGS… --width 8 --height 8 --spp 1 --quiet`.
fn render_tiny(dir: &Path, scene: &str, args: &[&str]) -> Output {
    let mut all = vec!["render", scene];
    all.extend_from_slice(args);
    all.extend_from_slice(&TINY);
    ovcm(&all, dir)
}

/// Runs ovcm, killing it (and failing the test) if it has not finished within 20 s.
fn ovcm_within_20s(args: &[&str], dir: &Path) -> Output {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_ovcm"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > std::time::Duration::from_secs(20) {
            child.kill().unwrap();
            panic!("ovcm {args:?} hangs");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

const TRIANGLE_OBJ: &str = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n";
const RED_MTL: &str = "newmtl red\nKd 0.5 0.1 0.1\n";

#[test]
fn an_output_that_is_one_of_the_renders_inputs_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("t.obj"), TRIANGLE_OBJ).unwrap();
    std::fs::write(d.join("m.mtl"), RED_MTL).unwrap();
    let scene = write_scene(d, "[[mesh]]\nfile = \"t.obj\"\n");
    let files = ["scene.toml", "t.obj", "m.mtl"];
    let before: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(d.join(f)).unwrap()).collect();
    fails_with(&render_tiny(d, &scene, &["-o", "scene.toml"]), &["-o", "the scene file"]);
    fails_with(&render_tiny(d, &scene, &["-o", "./t.obj"]), &["t.obj", "an input"]);
    // The PNG beside `m.exr` would be… not the MTL, but the stats JSON may be anything.
    fails_with(&render_tiny(d, &scene, &["--stats-json", "m.mtl"]), &["--stats-json", "m.mtl"]);
    fails_with(&render_tiny(d, &scene, &["--stats-json", &scene]), &["the scene file"]);
    fails_with(
        &render_tiny(d, &scene, &["--checkpoint", "t.obj", "--checkpoint-every", "0"]),
        &["the checkpoint", "t.obj"],
    );
    let o = ovcm(&["profile", &scene, "--spp", "1", "--width", "8", "--json", "t.obj"], d);
    fails_with(&o, &["--json", "t.obj", "a file the scene reads"]);
    let o = ovcm(&["merge", "a.exr", "-o", "./m.mtl"], d);
    fails_with(&o, &["m.mtl"]);
    let after: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(d.join(f)).unwrap()).collect();
    assert_eq!(before, after, "no input changed");

    // Two outputs on one path.
    let o = render_tiny(d, &scene, &["-o", "a.exr", "--stats-json", "a.png"]);
    fails_with(&o, &["the PNG beside the output", "--stats-json", "same file"]);
    assert!(!d.join("a.exr").exists());

    // The --resume checkpoint: it may be continued (the checkpoint output), nothing else.
    let ok = render_tiny(d, &scene, &["-o", "r.exr", "--checkpoint-every", "0"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    let checkpoint = std::fs::read(d.join("r.checkpoint")).unwrap();
    let o = render_tiny(
        d,
        &scene,
        &["-o", "r.exr", "--resume", "r.checkpoint", "--stats-json", "r.checkpoint"],
    );
    fails_with(&o, &["--stats-json", "the --resume checkpoint"]);
    assert_eq!(std::fs::read(d.join("r.checkpoint")).unwrap(), checkpoint);
}

#[test]
fn the_output_image_must_be_an_exr() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for name in ["out.jpg", "out.png", "out"] {
        fails_with(&render_tiny(d, "cornell-box", &["-o", name]), &[name, ".exr"]);
        assert!(!d.join(name).exists(), "{name}: nothing written");
    }
    let ok = render_tiny(d, "cornell-box", &["-o", "OUT.EXR"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    assert!(d.join("OUT.EXR").exists() && d.join("OUT.png").exists());
    let o = ovcm(&["merge", "OUT.EXR", "-o", "merged.png"], d);
    fails_with(&o, &["merged.png", ".exr"]);
    let o = ovcm(&["merge", "OUT.EXR", "-o", "OUT.EXR"], d);
    fails_with(&o, &["the slice", "refusing to overwrite"]);
}

#[test]
fn compare_and_merge_refuse_a_fifo_instead_of_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let made = Command::new("mkfifo").arg(d.join("fifo.exr")).status().unwrap();
    assert!(made.success());
    let ok = render_tiny(d, "cornell-box", &["-o", "ref.exr", "--keep-sums"]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    let o = ovcm_within_20s(&["compare", "fifo.exr", "ref.exr"], d);
    fails_with(&o, &["fifo.exr", "not a regular file"]);
    let o = ovcm_within_20s(&["compare", "ref.exr", "."], d);
    fails_with(&o, &["it is a directory"]);
    let o = ovcm_within_20s(&["merge", "fifo.exr", "ref.exr", "-o", "m.exr"], d);
    fails_with(&o, &["fifo.exr", "not a regular file"]);
    let o = ovcm_within_20s(&["render", "cornell-box", "--resume", "fifo.exr", "-o", "x.exr"], d);
    fails_with(&o, &["fifo.exr", "not a regular file"]);
}

#[test]
fn absurd_thread_counts_are_refused_with_the_bound() {
    let dir = tempfile::tempdir().unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let bound = (4 * cores).to_string();
    let too_many = (4 * cores + 1).to_string();
    for command in ["render", "profile", "experiment"] {
        let o = ovcm_within_20s(&[command, "cornell-box", "--threads", "100000"], dir.path());
        fails_with(&o, &["--threads 100000", &bound, "available cores"]);
        let o = ovcm_within_20s(&[command, "cornell-box", "--threads", &too_many], dir.path());
        fails_with(&o, &["--threads", &bound]);
    }
    assert!(!dir.path().join("renders").exists() && !dir.path().join("experiment").exists());
    let o = render_tiny(dir.path(), "cornell-box", &["--threads", &bound, "-o", "x.exr"]);
    assert!(o.status.success(), "the bound itself is fine: {}", stderr(&o));
}

#[test]
fn a_resolution_over_the_one_documented_limit_names_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "");
    let text = std::fs::read_to_string(&scene).unwrap();
    for (resolution, ok) in [("[20000, 1]", false), ("[16385, 8]", false), ("[16384, 1]", true)] {
        std::fs::write(&scene, text.replace("[16, 16]", resolution)).unwrap();
        let o = ovcm(&["render", &scene, "-o", "x.exr", "--spp", "1", "--width", "8"], dir.path());
        if ok {
            assert!(o.status.success(), "{resolution}: {}", stderr(&o));
        } else {
            fails_with(&o, &["scene.toml", "camera.resolution", "1 … 16384"]);
        }
    }
    let docs =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/scene-format.md"))
            .unwrap();
    let limit = format!("1 … {} each", ovcm::render::MAX_RESOLUTION);
    assert_eq!(docs.matches(&limit).count(), 2, "both resolution keys documented: {limit}");
    let o = ovcm(&["render", "--width", "16385", "--height", "8"], dir.path());
    fails_with(&o, &["--width/--height", "16384"]);
}

#[test]
fn negative_option_values_get_the_options_own_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: [(&[&str], &[&str]); 7] = [
        (&["render", "--height", "-24"], &["--height", "-24 is negative"]),
        (&["render", "--spp", "-1"], &["--iterations", "-1 is negative"]),
        (&["render", "--threads", "-2"], &["--threads", "-2 is negative"]),
        (&["render", "--radius", "-1"], &["--radius -1 is impossible"]),
        (&["render", "--max-memory", "-5G"], &["--max-memory", "-5G", "negative"]),
        (&["experiment", "--max-memory", "-5G"], &["--max-memory", "negative"]),
        (&["profile", "--width", "-8"], &["--width", "-8 is negative"]),
    ];
    for (args, needles) in cases {
        let o = ovcm(args, d);
        fails_with(&o, needles);
        assert!(!stderr(&o).contains("unexpected argument"), "{args:?}: {}", stderr(&o));
    }
    // A negative exposure is a value, not an option.
    let o = render_tiny(d, "cornell-box", &["--exposure", "-1", "-o", "x.exr"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!d.join("renders").exists());
}

#[test]
fn a_binary_obj_is_refused_and_control_bytes_are_never_printed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = write_scene(d, "[[mesh]]\nfile = \"m.obj\"\nmaterial = \"white\"\n");
    let mut binary: Vec<u8> = (0..=255u8).cycle().take(4096).collect();
    binary[..4].copy_from_slice(b"v 0 ");
    std::fs::write(d.join("m.obj"), &binary).unwrap();
    let o = render_tiny(d, &scene, &["-o", "x.exr"]);
    fails_with(&o, &["m.obj", "not a text file", "NUL"]);
    assert!(!o.stderr.contains(&0x1b), "no raw escape bytes: {}", stderr(&o));

    // Control bytes in otherwise text lines: escaped in warnings and errors.
    let garbage = "\x1b[31mjunk 1 2\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\r\n";
    std::fs::write(d.join("m.obj"), garbage).unwrap();
    let o = render_tiny(d, &scene, &["-o", "x.exr"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("\\u{1b}[31mjunk"), "escaped: {}", stderr(&o));
    std::fs::write(d.join("m.obj"), "v 0 0 \x1b[2J\n").unwrap();
    let o = render_tiny(d, &scene, &["-o", "x.exr"]);
    fails_with(&o, &["m.obj:1", "\\u{1b}[2J"]);
    let raw: Vec<u8> = o.stderr.iter().copied().filter(|&b| b < 0x20 && b != b'\n').collect();
    assert!(raw.is_empty(), "control bytes printed: {raw:?}");
}

/// stderr of a render of the test scene with `body` added, which must succeed.
fn render_warnings(dir: &Path, body: &str) -> String {
    let scene = write_scene(dir, body);
    let o = render_tiny(dir, &scene, &["-o", "x.exr"]);
    assert!(o.status.success(), "{}", stderr(&o));
    stderr(&o)
}

#[test]
fn empty_meshes_powerless_lights_and_scenes_without_geometry_are_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Zero-area triangles only: a repeated corner and three collinear ones.
    std::fs::write(d.join("flat.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n").unwrap();
    let mesh = "[[mesh]]\nfile = \"flat.obj\"\nmaterial = \"white\"\n";
    let err = render_warnings(d, mesh);
    assert!(err.contains("flat.obj"), "{err}");
    assert!(err.contains("no faces kept: all 2 triangles have zero area"), "{err}");
    assert!(err.contains("no geometry"), "{err}");
    assert!(!err.contains("no power"), "it does not emit: {err}");
    // The same as a light.
    let err = render_warnings(d, &format!("{mesh}emission = 5\n"));
    assert!(err.contains("a light without area has no power"), "{err}");
    // Nothing at all to hit.
    let err = render_warnings(d, "");
    assert!(err.contains("the scene has no geometry") && err.contains("scene.toml"), "{err}");
    // A proper scene gets none of these.
    std::fs::write(d.join("ok.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let err = render_warnings(d, "[[mesh]]\nfile = \"ok.obj\"\nmaterial = \"white\"\n");
    assert!(!err.contains("zero area") && !err.contains("no geometry"), "{err}");
}

#[test]
fn absurd_faces_are_refused_and_degenerate_fan_triangles_dropped_with_a_count() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A face of 5 million corners: refused at once, with the line and the limit.
    let mut huge = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\nf");
    huge.push_str(&" 1 2 3".repeat(5_000_000 / 3 + 1));
    huge.push('\n');
    std::fs::write(d.join("huge.obj"), huge).unwrap();
    let scene = write_scene(d, "[[mesh]]\nfile = \"huge.obj\"\nmaterial = \"white\"\n");
    let start = std::time::Instant::now();
    let o = render_tiny(d, &scene, &["-o", "x.exr"]);
    fails_with(
        &o,
        &["huge.obj:4", "5000001 corners", &ovcm::scene::obj::MAX_FACE_CORNERS.to_string()],
    );
    assert!(start.elapsed().as_secs() < 10, "refused quickly: {:?}", start.elapsed());
    // A face whose fan has degenerate triangles: those are dropped and counted.
    std::fs::write(d.join("fan.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 1 2 3 1 2 3\n").unwrap();
    let err = render_warnings(d, "[[mesh]]\nfile = \"fan.obj\"\nmaterial = \"white\"\n");
    assert!(err.contains("fan.obj") && err.contains("4 of 7 triangles have zero area"), "{err}");
}

/// `render`, `experiment` and `profile` name their budget the same way: `--iterations`, with
/// `--spp` (the older name of `render` and `profile`) accepted too, and `--time` seconds where
/// a run can stop on the clock.
#[test]
fn every_command_takes_its_budget_as_iterations_with_spp_as_an_alias() {
    let dir = tempfile::tempdir().unwrap();
    for (command, takes_time) in [("render", true), ("experiment", true), ("profile", false)] {
        let o = ovcm(&[command, "--help"], dir.path());
        assert!(o.status.success(), "{}", stderr(&o));
        let help = String::from_utf8_lossy(&o.stdout);
        assert!(help.contains("--iterations <ITERATIONS>"), "{command}: {help}");
        assert!(help.contains("[alias: --spp]"), "{command}: {help}");
        assert_eq!(help.contains("--time <TIME>"), takes_time, "{command}: {help}");
    }
    let o = ovcm(&["profile", "--spp", "1", "--iterations", "1"], dir.path());
    fails_with(&o, &["--iterations"]);
}

#[test]
fn zero_aov_samples_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--algo", "vcm", "--aov", "footprint", "--aov-samples", "0", "-o", "x.exr"];
    fails_with(&render_tiny(dir.path(), "cornell-box", &args), &["--aov-samples 0"]);
    assert!(!dir.path().join("x.exr").exists());
    let args = ["--algo", "vcm", "--aov", "footprint", "--aov-samples", "1", "-o", "x.exr"];
    let o = render_tiny(dir.path(), "cornell-box", &args);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn every_command_names_its_output_with_o_or_out_and_old_spellings_still_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = write_scene(d, "");
    for (flag, file) in [("--out", "a.exr"), ("--output", "b.exr"), ("-o", "c.exr")] {
        let o = render_tiny(d, &scene, &[flag, file, "--keep-sums", "--json", "s.json"]);
        assert!(o.status.success(), "render {flag}: {}", stderr(&o));
        assert!(d.join(file).is_file(), "render {flag} wrote {file}");
    }
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    assert!(stats["spp"].is_number(), "render --json is --stats-json: {stats}");
    for (flag, file) in [("--out", "m1.exr"), ("--output", "m2.exr"), ("-o", "m3.exr")] {
        let o = ovcm(&["merge", "a.exr", flag, file], d);
        assert!(o.status.success(), "merge {flag}: {}", stderr(&o));
        assert!(d.join(file).is_file(), "merge {flag} wrote {file}");
    }
    let help = ovcm(&["experiment", "--help"], d);
    assert!(String::from_utf8_lossy(&help.stdout).contains("-o, --out <DIR>"));
}
