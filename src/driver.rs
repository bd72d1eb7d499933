//! The one way a command runs a render — plan, render, write — shared by `render`,
//! `experiment` and `profile`:
//!
//! 1. plan: [`load_scene`] resolves and loads the scene; [`RenderSettings::for_run`] makes the
//!    settings; [`plan`] checks them against what the integrators can render and against the
//!    memory ([`RunPlan`]);
//! 2. render: [`render`] builds the integrator once and runs the render loop in a thread pool,
//!    calling back after each iteration ([`bar_position`] puts a progress bar where the budget
//!    says);
//! 3. write: [`image_metadata`] is what the EXR header records of the run; [`RunRecord`] is
//!    the run's statistics (`render --stats-json`).
//!
//! What the commands do around these steps is their own: checkpoints and slices (`render`),
//! references, σ images and reports (`experiment`), timing hooks and ray replay (`profile`).

use crate::image_io::ImageMetadata;
use crate::integrator::{self, Integrator, RayCounts, Unsupported};
use crate::memory::{self, MemoryEstimate, OutOfMemory};
use crate::render::{self, Control, IterationState, RenderOutput, RenderStart};
use crate::scene::{bundled, loader, Scene, SceneData, SceneError};
use crate::settings::{Algorithm, Budget, PacketWidthError, RenderSettings};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use thiserror::Error;

/// A scene as a command loaded it.
#[derive(Debug)]
pub struct LoadedScene {
    /// The scene folder or file the argument named (a bundled name resolved).
    pub path: PathBuf,
    /// Its scene file (`scene.toml` of a folder).
    pub file: PathBuf,
    pub data: SceneData,
    /// Every file the scene read, the scene file first (the inputs no output may overwrite).
    pub inputs: Vec<PathBuf>,
    /// Wall time of reading and parsing them.
    pub load_seconds: f64,
    /// What the scene file asks of a render besides the scene (a pbrt-v4 file's `Film`
    /// filename and `Sampler` pixel samples), for the command line's defaults.
    pub file_defaults: loader::FileDefaults,
}

impl LoadedScene {
    /// Triangles in all its meshes (for the memory estimate).
    pub fn triangles(&self) -> usize {
        self.data.meshes.iter().map(|m| m.triangles.len()).sum()
    }
}

/// `--strict` for this process: [`load_scene`] refuses a scene the loader could only
/// approximate. `main` sets it once, from the command's flag, before any scene is loaded.
static STRICT: AtomicBool = AtomicBool::new(false);

/// Turns `--strict` (`render`, `experiment`, `profile`) on or off for the scenes this process
/// loads from now on.
pub fn set_strict(strict: bool) {
    STRICT.store(strict, Ordering::Relaxed);
}

/// Loads the scene a command names (a folder, a `.toml` file or a bundled name; `None`: the
/// bundled default), printing the loader's warnings; under `--strict` ([`set_strict`]) a
/// warning is an error instead ([`SceneError::Strict`], every warning at its file:line).
pub fn load_scene(scene: Option<&str>) -> Result<LoadedScene, SceneError> {
    let path = bundled::resolve_scene(scene)?;
    let file = loader::scene_file_path(&path)?;
    let started = Instant::now();
    let loaded = if STRICT.load(Ordering::Relaxed) {
        let loaded = loader::load_scene_with_warnings(&path)?;
        if !loaded.warnings.is_empty() {
            return Err(SceneError::Strict { warnings: loaded.warnings });
        }
        loaded
    } else {
        loader::load_scene_reporting(&path)?
    };
    let load_seconds = started.elapsed().as_secs_f64();
    let (data, inputs, file_defaults) = (loaded.data, loaded.files, loaded.file_defaults);
    Ok(LoadedScene { path, file, data, inputs, load_seconds, file_defaults })
}

/// Why settings cannot be rendered ([`plan`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    #[error(transparent)]
    PacketWidth(#[from] PacketWidthError),
    #[error(transparent)]
    Unsupported(#[from] Unsupported),
    #[error("{width}x{height} with {algorithm}: {source}")]
    Memory { width: u32, height: u32, algorithm: Algorithm, source: OutOfMemory },
}

/// Settings that can be rendered, and the memory they need.
#[derive(Debug, Clone)]
pub struct RunPlan {
    pub settings: RenderSettings,
    pub memory: MemoryEstimate,
}

/// `settings` checked before anything is rendered: an integrator can render them
/// ([`integrator::check`]), and their memory estimate for a scene of `triangles` triangles
/// (`sum_layers`: the EXR gets a slice's sum layers) fits `max_memory`, else what the machine
/// has.
pub fn plan(
    settings: RenderSettings,
    triangles: usize,
    sum_layers: bool,
    max_memory: Option<u64>,
) -> Result<RunPlan, PlanError> {
    integrator::check(&settings)?;
    let needed = memory::estimate(&settings, triangles, sum_layers);
    memory::check(&needed, max_memory).map_err(|source| PlanError::Memory {
        width: settings.width,
        height: settings.height,
        algorithm: settings.algorithm,
        source,
    })?;
    Ok(RunPlan { settings, memory: needed })
}

/// Renders `settings` in `pool` from `start` until the budget is spent
/// ([`render::render_slice`]); `on_iteration` runs after each iteration and may stop it. The
/// integrator is built once, here, and returned with the output for what comes after the
/// render (the `--aov` probes); settings no integrator can render are refused (`plan` has
/// refused them already).
pub fn render(
    pool: &rayon::ThreadPool,
    scene: &Scene,
    settings: &RenderSettings,
    start: RenderStart,
    mut on_iteration: impl FnMut(&IterationState) -> Control + Send,
) -> Result<(RenderOutput, Box<dyn Integrator>), Unsupported> {
    let integrator = integrator::build(settings, scene)?;
    let output = pool.install(|| {
        render::render_slice(scene, settings, integrator.as_ref(), start, &mut on_iteration)
    });
    Ok((output, integrator))
}

/// Where a progress bar over `budget` stands after `state`: iterations done, or milliseconds
/// of the time budget.
pub fn bar_position(budget: Budget, state: &IterationState) -> u64 {
    match budget {
        Budget::Samples(_) => u64::from(state.iterations_done),
        Budget::Time(_) => state.elapsed.as_millis() as u64,
    }
}

/// What the EXR header of an image of a run of `settings` on `scene` records: `label` as its
/// algorithm (e.g. `ovcm sigma` for a σ image), `iterations` samples per pixel in `seconds`,
/// the `provenance` ([`crate::identity::RenderIdentity::provenance`]) and the camera.
pub fn image_metadata(
    scene: &Scene,
    settings: &RenderSettings,
    provenance: &[(String, String)],
    label: String,
    iterations: u32,
    seconds: f64,
) -> ImageMetadata {
    let camera = scene.camera(settings.width, settings.height);
    ImageMetadata {
        scene: scene.name.clone(),
        algorithm: label,
        spp: u64::from(iterations),
        seed: settings.seed,
        seconds,
        provenance: provenance.to_vec(),
        world_to_camera: Some(camera.world_to_camera()),
        world_to_ndc: Some(camera.world_to_ndc()),
    }
}

/// Setup before the first iteration, in wall seconds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SetupSeconds {
    /// Reading and parsing the scene's files.
    pub load: f64,
    /// Hashing them for the image's identity.
    pub hash: f64,
    /// Building Embree's BVH.
    pub bvh: f64,
}

/// The statistics of one render, as `ovcm render --stats-json` writes them ([`RunRecord::to_json`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunRecord {
    pub scene: String,
    pub algo: Algorithm,
    /// Iterations in the image (samples per pixel).
    pub spp: u32,
    /// The slice's first iteration (0 for a whole render).
    pub first_iteration: u32,
    /// Rendered iterations as ranges `K..L` ([`crate::merge::IterationRanges`]).
    pub iterations: String,
    /// Iterations taken from the `--resume` checkpoint.
    pub resumed_iterations: u64,
    /// Stopped by Ctrl-C before the budget was spent.
    pub interrupted: bool,
    /// Render time, counting that of a resumed run.
    pub seconds: f64,
    pub width: u32,
    pub height: u32,
    pub seed: u64,
    pub max_depth: u32,
    pub threads: usize,
    pub rays: RayCounts,
    pub mrays_per_second: f64,
    pub samples_per_second: f64,
    /// Estimates dropped as non-finite.
    pub nonfinite_samples: u64,
    /// The per-pixel standard deviation of one iteration's estimate, image mean (s̄).
    pub mean_pixel_std: f64,
    pub memory_estimate_bytes: u64,
    pub scene_hash: String,
    pub setup_seconds: SetupSeconds,
    /// The checkpoint written, if any.
    pub checkpoint: Option<String>,
    /// What made the image (the EXR's `ovcm.KEY` attributes).
    pub provenance: BTreeMap<String, String>,
}

impl RunRecord {
    /// The record as pretty JSON text, every object's keys sorted: the form earlier versions
    /// wrote (from a `serde_json::Value`, whose objects are sorted maps), so that the file is
    /// the same byte for byte.
    pub fn to_json(&self) -> serde_json::Result<String> {
        serde_json::to_string_pretty(&serde_json::to_value(self)?)
    }
}

/// Millions of rays a second of `rays` traced in `seconds`.
pub fn mrays_per_second(rays: &RayCounts, seconds: f64) -> f64 {
    rays.total() as f64 / seconds.max(1e-9) / 1e6
}
