//! The command line on good and bad input: clear messages naming the file and the problem, a
//! non-zero exit, no panic, and nothing already on disk destroyed.

use std::path::Path;
use std::process::{Command, Output};

fn ovcm(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ovcm")).args(args).current_dir(dir).output().expect("runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts a clean failure whose message contains every one of `needles`.
fn fails_with(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert!(!o.status.success(), "should fail: {err}");
    // 1: our errors; 2: clap's usage errors. A signal or panic gives neither.
    assert!(matches!(o.status.code(), Some(1 | 2)), "an error exit, not a crash: {err}");
    assert!(!err.contains("panicked"), "panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "message should mention {n:?}: {err}");
    }
}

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
    assert_eq!(stats["algo"], "pt");
    assert_eq!(stats["spp"], 2);
    assert_eq!((stats["width"].as_u64(), stats["height"].as_u64()), (Some(24), Some(16)));
    assert_eq!(stats["rays"]["primary"], 24 * 16 * 2);
    assert!(stats["rays"]["shadow"].as_u64().unwrap() > 0);

    let c = ovcm(&["compare", "out.exr", "out.exr", "--json"], dir.path());
    assert!(c.status.success(), "{}", stderr(&c));
    let cmp: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap();
    assert_eq!(cmp["rmse"], 0.0);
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
    fails_with(&ovcm(&["render", "--spp", "0"], dir.path()), &["--spp"]);
    fails_with(&ovcm(&["render", "--time=-3"], dir.path()), &["--time"]);
    fails_with(&ovcm(&["render", "--radius-alpha", "1.5"], dir.path()), &["--radius-alpha"]);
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
