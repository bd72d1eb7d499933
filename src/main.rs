//! The `ovcm` command line: parses arguments, calls the library, reports errors.

#![deny(unsafe_code)]

use clap::{Args, Parser, Subcommand};
use indicatif::ProgressBar;
use ovcm::checkpoint::{self, CheckpointError, CheckpointMeta};
use ovcm::driver::{self, LoadedScene, RunPlan, RunRecord, SetupSeconds};
use ovcm::embree::Device;
use ovcm::film::Film;
use ovcm::identity::RenderIdentity;
use ovcm::image_io::{self, Image, SliceMetadata};
use ovcm::integrator::{Algorithm, Integrator, RayCounts};
use ovcm::memory;
use ovcm::merge::{self, IterationRanges};
use ovcm::mis::correlation::DEFAULT_ANGLE_DEGREES;
use ovcm::render::{Control, RenderOutput, RenderStart};
use ovcm::runtime;
use ovcm::scene::{bundled, Scene};
use ovcm::settings::{Budget, Heuristics, RenderSettings, RunOptions};
use ovcm::settings::{DEFAULT_RADIUS_ALPHA, DEFAULT_RADIUS_FACTOR};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// `println!` that ignores a closed standard output (`ovcm … | head`), which would otherwise
/// panic: the render and its files matter, not the report line.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

#[derive(Parser)]
#[command(
    name = "ovcm",
    version,
    about = "Reference renderer for optimized vertex connection and merging"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to EXR (and a tonemapped PNG beside it).
    Render(Box<RenderArgs>),
    /// Compare two EXR images (B is the reference).
    Compare {
        /// The image to measure (EXR).
        a: PathBuf,
        /// The reference it is measured against (EXR).
        b: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Merge render slices (EXRs with sum layers) into the image one run over all their
    /// iterations gives; a PNG is written beside it.
    Merge {
        /// The slices (`ovcm render --first-iteration K --iterations N` outputs, or merges).
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Output EXR (`--output` is accepted too).
        #[arg(short, long = "out", alias = "output", value_name = "OUT.exr")]
        output: PathBuf,
        /// Exposure of the PNG in stops.
        #[arg(long, allow_negative_numbers = true, default_value_t = 0.0)]
        exposure: f32,
    },
    /// Run algorithms × scenes at one budget: renders, σ images, s̄, relMSE and efficiency,
    /// reported in DIR/report.md and DIR/report.html.
    Experiment(ExperimentArgs),
    /// Where a render's time goes (phases, Embree, BSDFs, MIS weights, photon map), and its
    /// rays replayed through Embree alone: the traversal-only limit.
    Profile(ProfileArgs),
    /// List the bundled scenes.
    Scenes,
}

#[derive(Args)]
struct ProfileArgs {
    /// Scene folder, .toml or .pbrt file, or bundled scene name [default: cornell-box].
    scene: Option<String>,
    #[arg(long, value_enum, default_value_t = Algorithm::Vcm)]
    algo: Algorithm,
    /// Iterations (samples per pixel) of each of the two renders.
    #[arg(long, visible_alias = "spp", allow_negative_numbers = true, value_parser = whole::<u32>, default_value_t = 4)]
    iterations: u32,
    /// Resolution [default: the scene's test resolution].
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u32>)]
    width: Option<u32>,
    /// Image height (default: keeps the aspect ratio if only the width is given).
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u32>)]
    height: Option<u32>,
    #[command(flatten)]
    run: RunArgs,
    #[command(flatten)]
    heuristics: HeuristicArgs,
    /// Also write the measurements as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

#[derive(Args)]
struct ExperimentArgs {
    /// Scene folders, .toml files or bundled names [default: the bundled scenes with a
    /// reference].
    scenes: Vec<String>,
    /// Algorithms, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = ovcm::experiment::DEFAULT_ALGORITHMS)]
    algos: Vec<Algorithm>,
    /// Iterations (samples per pixel) per run [default: 16]; a list (1,2,4,8) gives each
    /// run's relMSE at each budget (the points of one run to the largest) and a convergence
    /// plot per scene.
    #[arg(long, visible_alias = "spp", allow_negative_numbers = true, value_parser = whole::<u32>, value_delimiter = ',', conflicts_with = "time")]
    iterations: Vec<u32>,
    /// Seconds per run instead of a fixed number of iterations; a list (2,4,8) as for
    /// --iterations: equal time.
    #[arg(long, allow_negative_numbers = true, value_delimiter = ',')]
    time: Vec<f64>,
    /// Image width [default: the reference's, else the scene's test resolution; keeps the
    /// aspect ratio if only one is given].
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u32>)]
    width: Option<u32>,
    /// Image height (default: keeps the aspect ratio if only the width is given).
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u32>)]
    height: Option<u32>,
    #[command(flatten)]
    run: RunArgs,
    /// Output folder (created if missing).
    #[arg(short, long, value_name = "DIR", default_value = "experiment")]
    out: PathBuf,
    /// Also write the numbers as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Look for references as DIR/SCENE/reference.exr or DIR/SCENE.exr [default: the scene
    /// folder's reference.exr].
    #[arg(long, value_name = "DIR")]
    reference_dir: Option<PathBuf>,
    #[command(flatten)]
    heuristics: HeuristicArgs,
    /// Memory a run may use (e.g. 8G) instead of what the machine has: runs whose estimate
    /// exceeds it are reported as not run.
    #[arg(long, allow_hyphen_values = true, value_name = "SIZE")]
    max_memory: Option<String>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Args)]
struct RenderArgs {
    /// Scene folder, scene .toml file, pbrt-v4 .pbrt file, or the name of a bundled scene
    /// (default: cornell-box).
    scene: Option<String>,
    /// The light transport algorithm.
    // VCM by default: in the default five seconds it resolves the cornell-box's glass-sphere
    // caustic, which path tracing leaves as fireflies, and at 4 s it has the lowest relMSE of
    // the family there (docs/results.md, "cornell-box, 512²").
    #[arg(help_heading = "Algorithm and budget", long, value_enum, default_value_t = Algorithm::Vcm)]
    algo: Algorithm,
    /// Iterations (samples per pixel); of a slice, its iterations [default: 16 for a slice,
    /// else `--time 5`].
    #[arg(help_heading = "Algorithm and budget", long, allow_negative_numbers = true, value_parser = whole::<u32>, visible_alias = "spp", conflicts_with = "time")]
    iterations: Option<u32>,
    /// Render the slice of iterations K..K+N of a longer render (N: --iterations); the EXR
    /// gets the sum layers that `ovcm merge` combines.
    #[arg(help_heading = "Slices, checkpoints and memory", long, allow_negative_numbers = true, value_parser = whole::<u32>, value_name = "K")]
    first_iteration: Option<u32>,
    /// Write the sum layers into the EXR even for a whole render (to merge it later).
    #[arg(help_heading = "Slices, checkpoints and memory", long)]
    keep_sums: bool,
    /// Write a checkpoint every SECONDS (0: after every iteration), and at the end.
    #[arg(
        help_heading = "Slices, checkpoints and memory",
        long,
        allow_negative_numbers = true,
        value_name = "SECONDS"
    )]
    checkpoint_every: Option<f64>,
    /// Checkpoint file [default: the output with extension .checkpoint]. Also written on
    /// Ctrl-C.
    #[arg(help_heading = "Slices, checkpoints and memory", long, value_name = "PATH")]
    checkpoint: Option<PathBuf>,
    /// Continue the render a checkpoint holds (same scene and settings; the budget counts
    /// the iterations already done).
    #[arg(help_heading = "Slices, checkpoints and memory", long, value_name = "CHECKPOINT")]
    resume: Option<PathBuf>,
    /// Memory the render may use (e.g. 8G), instead of what the machine has available.
    #[arg(
        help_heading = "Slices, checkpoints and memory",
        long,
        allow_hyphen_values = true,
        value_name = "SIZE"
    )]
    max_memory: Option<String>,
    /// Render for this many seconds instead of a fixed number of iterations (at least one)
    /// [default: 5 when neither is given, except for a slice].
    #[arg(help_heading = "Algorithm and budget", long, allow_negative_numbers = true)]
    time: Option<f64>,
    /// Image width (default: the scene's; keeps the aspect ratio if only one is given).
    #[arg(help_heading = "Output", long, allow_negative_numbers = true, value_parser = whole::<u32>)]
    width: Option<u32>,
    /// Image height (default: the scene's; keeps the aspect ratio if only one is given).
    #[arg(help_heading = "Output", long, allow_negative_numbers = true, value_parser = whole::<u32>)]
    height: Option<u32>,
    #[command(flatten)]
    run: RunArgs,
    /// Output EXR, ending in .exr (default: a pbrt-v4 file's Film filename as .exr, else
    /// renders/SCENE-ALGO.exr); a PNG is written beside it. (`--output` is accepted too.)
    #[arg(help_heading = "Output", short, long = "out", alias = "output", value_name = "OUT.exr")]
    output: Option<PathBuf>,
    #[command(flatten)]
    heuristics: HeuristicArgs,
    /// Weigh with the general full-path evaluator on assembled paths: vcm/bpt instead of the
    /// partial sums, ovcm instead of its split evaluator (the same weights, a higher cost).
    #[arg(help_heading = "Bidirectional heuristics", long)]
    general_mis: bool,
    /// Only the weighted contribution of the connection with S view and T light vertices
    /// (e.g. `--technique 2,1`: next-event estimation at the first hit), as strategy images.
    #[arg(help_heading = "Diagnostics", long, value_parser = parse_technique)]
    technique: Option<(u32, u32)>,
    /// Only the contributions of paths with exactly K segments (any algorithm; with
    /// --technique, that technique's paths of that length): one bounce count at a time.
    #[arg(help_heading = "Diagnostics", long, allow_negative_numbers = true, value_parser = whole::<u32>, value_name = "K")]
    path_length: Option<u32>,
    /// Trace each view vertex's connection shadow rays as Embree packets (the same image).
    #[arg(help_heading = "Diagnostics", long)]
    connection_packets: bool,
    /// Extra EXR layers from a probe pass after the render (merging algorithms):
    /// `footprint` (footprint.view, footprint.photon: A_X and the nearest photon's A_Y at the
    /// first vertex that can merge), `reuse` (reuse.Y: that merge's reuse factor / nΦ;
    /// reuse.min and reuse.mean over the whole view path; each also as a false-colour PNG beside
    /// the EXR, STEM.reuse-mean.png etc., 0 purple to 1 yellow, reuse.min on a log scale from
    /// 1/nΦ).
    #[arg(help_heading = "Diagnostics", long, value_delimiter = ',')]
    aov: Vec<ovcm::aov::Aov>,
    /// Jittered probes per pixel for `--aov`.
    #[arg(help_heading = "Diagnostics", long, allow_negative_numbers = true, value_parser = whole::<u32>, default_value_t = ovcm::aov::DEFAULT_SAMPLES)]
    aov_samples: u32,
    /// Write render statistics as JSON to this file (`--json`, as for `experiment` and
    /// `profile`).
    #[arg(help_heading = "Output", long, visible_alias = "json", value_name = "FILE")]
    stats_json: Option<PathBuf>,
    /// Exposure of the PNG in stops.
    #[arg(help_heading = "Output", long, allow_negative_numbers = true, default_value_t = 0.0)]
    exposure: f32,
    /// No progress bar.
    #[arg(help_heading = "Output", long, short)]
    quiet: bool,
}

/// Path length, seed and threads, shared by `render`, `experiment` and `profile`.
#[derive(Args)]
#[command(next_help_heading = "Algorithm and budget")]
struct RunArgs {
    /// Longest path in segments (default: the scene's).
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u32>)]
    max_depth: Option<u32>,
    /// Random seed: the same seed gives the same image, whatever the thread count.
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<u64>, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores; at most 4 × the cores).
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<usize>)]
    threads: Option<usize>,
    /// Refuse a scene the loader could only approximate: every warning (a pbrt-v4 stand-in
    /// material, an ignored option or parameter, an unread texture, …) is an error, each at
    /// its file:line, and nothing runs.
    #[arg(long)]
    strict: bool,
}

impl RunArgs {
    /// These options and `heuristics`, checked, as the library takes them.
    fn options(&self, heuristics: &HeuristicArgs) -> CliResult<RunOptions> {
        self.check()?;
        Ok(RunOptions {
            max_depth: self.max_depth,
            seed: self.seed,
            heuristics: heuristics.heuristics()?,
        })
    }

    fn check(&self) -> CliResult {
        if self.max_depth == Some(0) {
            return Err("--max-depth must be at least 1".into());
        }
        Ok(runtime::check_threads(self.threads)?)
    }
}

/// The bidirectional algorithms' parameters, shared by `render`, `experiment` and `profile`.
#[derive(Args)]
#[command(next_help_heading = "Bidirectional heuristics")]
struct HeuristicArgs {
    /// Light sub-paths per iteration for bidirectional algorithms (default: one per pixel).
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<usize>)]
    light_paths: Option<usize>,
    /// Initial merging radius, relative to the radius of the sphere around the scene's
    /// geometry (half its bounding box's diagonal; the camera is not included, as in SmallVCM).
    #[arg(long, allow_negative_numbers = true, default_value_t = DEFAULT_RADIUS_FACTOR)]
    radius: f32,
    /// Radius reduction exponent α in (0, 1]: r_i = r0 (i + 1)^((α − 1)/2).
    #[arg(long, allow_negative_numbers = true, default_value_t = DEFAULT_RADIUS_ALPHA)]
    radius_alpha: f32,
    /// OVCM: the exponent c added to the footprint ratio's power (Eq. 10; 0 gives Eq. 4).
    #[arg(long, allow_negative_numbers = true, default_value_t = ovcm::footprint::DEFAULT_EXPONENT)]
    ovcm_c: f32,
    /// OVCM: the ϵ of the footprint's solid-angle step (Eq. 5).
    #[arg(long, allow_negative_numbers = true, default_value_t = ovcm::footprint::DEFAULT_EPSILON)]
    ovcm_eps: f32,
    /// OVCM: δ of the banded reuse factor — merges count exactly nΦ where Eq. 10's q ≤ δ/nΦ
    /// and 1 where q ≥ 1/δ (within δ·n of Eq. 10, still unbiased; it lets the weight sum runs
    /// of vertices at once). 0: Eq. 10 everywhere.
    #[arg(long, allow_negative_numbers = true, default_value_t = ovcm::footprint::DEFAULT_DELTA)]
    ovcm_delta: f32,
    /// OVCM: restart each footprint this many non-delta events before the vertex it is read
    /// at (issue 23's windowed footprints: beyond the window a vertex's counts are fixed by its
    /// own sub-path). 0: the exact footprints of Eqs. 5–7. Weighed by the full-path evaluator
    /// (`--general-mis`'s), whatever that flag says.
    #[arg(long, default_value_t = 0)]
    ovcm_window: u32,
    /// VCM*: counters in its photon-density grid (4 bytes each), its memory bound.
    #[arg(long, allow_negative_numbers = true, value_parser = whole::<usize>, default_value_t = 1 << 20)]
    density_cells: usize,
    /// vcm-corr, ovcm-corr: half-angle in degrees of the cone around the primary ray whose
    /// footprint is the correlation-aware heuristic's acceptance disc.
    #[arg(long, allow_negative_numbers = true, default_value_t = DEFAULT_ANGLE_DEGREES)]
    corr_angle: f32,
}

impl HeuristicArgs {
    /// The parameters, checked.
    fn heuristics(&self) -> Result<Heuristics, String> {
        if self.light_paths == Some(0) {
            return Err("--light-paths must be at least 1".into());
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(format!("--radius {} is impossible: give a positive number", self.radius));
        }
        if !(self.ovcm_c.is_finite() && self.ovcm_c >= 0.0) {
            return Err(format!("--ovcm-c {} must be a finite number ≥ 0", self.ovcm_c));
        }
        if !(self.ovcm_eps.is_finite() && self.ovcm_eps > 0.0) {
            return Err(format!("--ovcm-eps {} must be a positive number", self.ovcm_eps));
        }
        if !(self.ovcm_delta >= 0.0 && self.ovcm_delta < 1.0) {
            return Err(format!("--ovcm-delta {} must lie in [0, 1)", self.ovcm_delta));
        }
        if !(self.radius_alpha > 0.0 && self.radius_alpha <= 1.0) {
            return Err(format!("--radius-alpha {} must lie in (0, 1]", self.radius_alpha));
        }
        if self.density_cells == 0 {
            return Err("--density-cells must be at least 1".into());
        }
        if !(self.corr_angle > 0.0 && self.corr_angle < 90.0) {
            return Err(format!("--corr-angle {} must lie in (0, 90) degrees", self.corr_angle));
        }
        Ok(Heuristics {
            light_paths: self.light_paths,
            radius: self.radius,
            radius_alpha: self.radius_alpha,
            ovcm_c: self.ovcm_c,
            ovcm_epsilon: self.ovcm_eps,
            ovcm_delta: self.ovcm_delta,
            ovcm_window: self.ovcm_window,
            density_cells: self.density_cells,
            corr_angle: self.corr_angle,
        })
    }
}

/// A command's result: any library error, or a message of the command line's own; `main`
/// prints it once.
type CliResult<T = ()> = Result<T, Box<dyn std::error::Error>>;

/// Exit status of a render stopped by Ctrl-C (or SIGTERM, SIGHUP): 128 + SIGINT.
const EXIT_INTERRUPTED: u8 = 130;

/// Set by the first Ctrl-C: the render finishes its iteration, writes, and exits 130.
static STOP: AtomicBool = AtomicBool::new(false);

fn main() -> ExitCode {
    let cli = Cli::parse();
    driver::set_strict(match &cli.command {
        Command::Render(args) => args.run.strict,
        Command::Experiment(args) => args.run.strict,
        Command::Profile(args) => args.run.strict,
        _ => false,
    });
    let result = match cli.command {
        Command::Render(args) => match run_render(*args) {
            Ok(Finished::Interrupted) => return ExitCode::from(EXIT_INTERRUPTED),
            Ok(Finished::Complete) => Ok(()),
            Err(e) => Err(e),
        },
        Command::Compare { a, b, json } => run_compare(&a, &b, json),
        Command::Merge { parts, output, exposure } => run_merge(&parts, &output, exposure),
        Command::Experiment(args) => match run_experiment(args) {
            Ok(Finished::Interrupted) => return ExitCode::from(EXIT_INTERRUPTED),
            Ok(Finished::Complete) => Ok(()),
            Err(e) => Err(e),
        },
        Command::Profile(args) => run_profile(args),
        Command::Scenes => {
            for (name, description) in bundled::list_bundled() {
                say!("{name:<14} {description}");
            }
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {}", ovcm::scene::error::printable(&message.to_string()));
            ExitCode::FAILURE
        }
    }
}

/// How a render ended.
enum Finished {
    Complete,
    /// Stopped by Ctrl-C: what was rendered is written; exit 130.
    Interrupted,
}

/// Ctrl-C (and SIGTERM, SIGHUP, as a batch system sends them): the first asks the render to
/// finish its iteration and write its image and checkpoint, the second exits at once.
fn install_interrupt_handler(what: &'static str) -> CliResult {
    ctrlc::set_handler(move || {
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("\ninterrupted again: exiting without writing");
            std::process::exit(EXIT_INTERRUPTED.into());
        }
        eprintln!(
            "\ninterrupted: finishing the current iteration, then writing {what} (interrupt \
             again to exit at once)"
        );
    })
    .map_err(|e| format!("cannot install the Ctrl-C handler: {e}").into())
}

/// The budget the scene file asks for (a pbrt-v4 `Sampler`'s pixel samples) when the command
/// line gives none.
fn scene_file_budget(args: &RenderArgs, loaded: &LoadedScene) -> Option<Budget> {
    let given = args.iterations.is_some() || args.time.is_some();
    let spp = loaded.file_defaults.spp.filter(|&spp| spp > 0 && !given)?;
    Some(Budget::Samples(spp))
}

fn validate(args: &RenderArgs) -> CliResult<Budget> {
    let default = match args.first_iteration {
        // Slices of one render must hold the same iterations on every machine.
        Some(_) => DEFAULT_SLICE_BUDGET,
        None => DEFAULT_RENDER_BUDGET,
    };
    let budget = budget_from_args(args.iterations, args.time, default)?;
    args.run.check()?;
    args.heuristics.heuristics()?;
    if !args.exposure.is_finite() {
        return Err("--exposure must be a finite number".into());
    }
    if args.aov_samples == 0 {
        return Err("--aov-samples 0 is impossible: give at least 1 probe per pixel".into());
    }
    if let Some(s) = args.checkpoint_every {
        if !(s.is_finite() && (0.0..1e9).contains(&s)) {
            return Err(
                format!("--checkpoint-every {s} is impossible: give seconds, 0 or more").into()
            );
        }
    }
    if let (Some(k), Budget::Samples(n)) = (args.first_iteration, budget) {
        if u64::from(k) + u64::from(n) > 1 << 32 {
            return Err(format!(
                "--first-iteration {k} with {n} iterations passes the last iteration index, {}",
                u32::MAX
            )
            .into());
        }
    }
    Ok(budget)
}

fn run_render(args: RenderArgs) -> CliResult<Finished> {
    let budget = validate(&args)?;
    let max_memory = parse_max_memory(args.max_memory.as_deref())?;
    install_interrupt_handler("the image and a checkpoint")?;

    let loaded = driver::load_scene(args.scene.as_deref())?;
    let budget = scene_file_budget(&args, &loaded).unwrap_or(budget);
    let camera = &loaded.data.camera;
    let resolution =
        ovcm::settings::resolution(args.width, args.height, (camera.width, camera.height))?;
    let keep_sums = args.first_iteration.is_some() || args.keep_sums;
    ovcm::aov::check(args.algo, &args.aov)?;
    if keep_sums && !args.aov.is_empty() {
        return Err("--aov cannot be combined with slices or --keep-sums: render the layers \
                    in a run of their own"
            .into());
    }
    let device = Device::new()?;
    let request = RenderRequest { resolution, budget, keep_sums, max_memory };
    let plan = plan_render(&args, &loaded, &request, &device)?;
    let settings = &plan.settings;
    let files = RenderFiles::new(&args, &loaded)?;
    let hash_started = Instant::now();
    let identity = RenderIdentity::new(&loaded.file, &loaded.data, settings)
        .map_err(|e| format!("{}: cannot read the scene file: {e}", loaded.file.display()))?;
    let hash_seconds = hash_started.elapsed().as_secs_f64();

    let first_iteration = args.first_iteration.unwrap_or(0);
    let start = match &args.resume {
        None => RenderStart { first_iteration, ..RenderStart::default() },
        Some(path) => resume_from(path, &identity, first_iteration, args.first_iteration, budget)?,
    };
    let resumed_iterations = start.film.as_ref().map_or(0, |f| f.iterations());
    let checkpoints = Checkpoints {
        path: files.checkpoint.clone(),
        every: args.checkpoint_every.map(Duration::from_secs_f64),
        identity: identity.clone(),
        scene_path: ovcm::files::canonical(&loaded.file).display().to_string(),
        first_iteration,
    };
    let (load_seconds, scene_path) = (loaded.load_seconds, loaded.path.clone());
    let (scene, build_seconds) = build_scene(&device, loaded, hash_seconds)?;
    if scene.lights.is_empty() {
        let scene_path = scene_path.display();
        eprintln!("warning: nothing in {scene_path} emits light; the image will be black");
    }
    let (pool, threads) = runtime::thread_pool(args.run.threads)?;
    if STOP.load(Ordering::SeqCst) && resumed_iterations == 0 {
        eprintln!("interrupted before the first iteration: nothing written");
        return Ok(Finished::Interrupted);
    }

    let (result, integrator) =
        render_with_progress(&pool, &scene, settings, start, &checkpoints, args.quiet)?;
    let interrupted = result.interrupted || STOP.load(Ordering::SeqCst) && result.iterations == 0;
    let write_checkpoint = interrupted || args.checkpoint_every.is_some() || args.resume.is_some();
    let finished = FinishedRender {
        scene: &scene,
        settings,
        identity: &identity,
        provenance: identity.provenance(device.version()),
        iterations: IterationRanges::single(
            u64::from(first_iteration),
            u64::from(result.iterations),
        ),
        result: &result,
        resumed_iterations,
        interrupted,
        checkpoint: write_checkpoint.then_some(files.checkpoint.as_path()),
        threads,
        memory_estimate_bytes: plan.memory.total(),
        setup: SetupSeconds { load: load_seconds, hash: hash_seconds, bvh: build_seconds },
        pool: &pool,
        integrator: integrator.as_ref(),
    };
    write_render(&args, &files, &finished)?;
    if write_checkpoint {
        checkpoints.write(result.seconds, result.rays, &result.film)?;
    }
    report_render(&args, &files, &finished);
    if let Some(path) = &args.stats_json {
        write_atomically(path, finished.record(args.algo).to_json()?.as_bytes())?;
    }
    Ok(if interrupted { Finished::Interrupted } else { Finished::Complete })
}

/// What `render` asks for besides its arguments, resolved and checked.
struct RenderRequest {
    resolution: (u32, u32),
    budget: Budget,
    /// The EXR gets the sum layers (a slice, or `--keep-sums`).
    keep_sums: bool,
    /// `--max-memory`, in bytes.
    max_memory: Option<u64>,
}

/// The settings of a render: the command line's, checked against what the integrators can
/// render and the memory.
fn plan_render(
    args: &RenderArgs,
    loaded: &LoadedScene,
    request: &RenderRequest,
    device: &Device,
) -> CliResult<RunPlan> {
    let RenderRequest { resolution, budget, keep_sums, max_memory } = *request;
    let options = args.run.options(&args.heuristics)?;
    let mut settings = settings_for(args.algo, resolution, budget, &options, loaded, device)?;
    settings.general_mis = args.general_mis;
    settings.technique = args.technique;
    settings.path_length = args.path_length;
    settings.connection_packets = args.connection_packets;
    Ok(driver::plan(settings, loaded.triangles(), keep_sums, max_memory)?)
}

/// The settings of a run of `algorithm` at `resolution` for `budget` with a command line's
/// `options`, on `loaded`'s scene (its path length unless given) and `device` (its packet
/// width).
fn settings_for(
    algorithm: Algorithm,
    resolution: (u32, u32),
    budget: Budget,
    options: &RunOptions,
    loaded: &LoadedScene,
    device: &Device,
) -> CliResult<RenderSettings> {
    let (scene_max_depth, packet_width) = (loaded.data.max_depth, device.preferred_packet_width());
    Ok(RenderSettings::for_run(
        algorithm,
        resolution,
        budget,
        options,
        scene_max_depth,
        packet_width,
    )?)
}

/// Says what the render did and wrote, and how to continue an interrupted one.
fn report_render(args: &RenderArgs, files: &RenderFiles, finished: &FinishedRender) {
    let FinishedRender { scene, settings, result, .. } = *finished;
    let (width, height) = (settings.width, settings.height);
    let mrays = driver::mrays_per_second(&result.rays, result.seconds);
    let nonfinite = result.film.nonfinite_count();
    let of_slice = match args.first_iteration {
        Some(_) => format!(" (iterations {})", finished.iterations),
        None => String::new(),
    };
    let threads = finished.threads;
    say!(
        "{}: {width}x{height}, {} spp{of_slice} of {} in {:.2} s ({mrays:.1} Mrays/s, {threads} \
         threads), {nonfinite} non-finite samples dropped",
        scene.name,
        result.iterations,
        args.algo,
        result.seconds
    );
    files.report(finished.checkpoint.is_some());
    if finished.interrupted {
        eprintln!(
            "interrupted after {} iterations; continue with the same command and --resume {}",
            result.iterations,
            files.checkpoint.display()
        );
    }
}

/// `--max-memory SIZE` in bytes.
fn parse_max_memory(text: Option<&str>) -> CliResult<Option<u64>> {
    let bytes = text.map(memory::parse_size).transpose();
    Ok(bytes.map_err(|e| format!("--max-memory {e}"))?)
}

/// Builds the scene's BVH (taking its data) and says what happened before the first
/// iteration (per-iteration work — light sub-paths, the photon map — is in the render time;
/// `ovcm profile` splits it). Returns the scene and the build's wall seconds.
fn build_scene(device: &Device, loaded: LoadedScene, hash_seconds: f64) -> CliResult<(Scene, f64)> {
    let (triangles, spheres) = (loaded.triangles(), loaded.data.spheres.len());
    let build_started = Instant::now();
    let scene = Scene::new(device, loaded.data)?;
    let build_seconds = build_started.elapsed().as_secs_f64();
    let instances = match scene.instance_count() {
        0 => String::new(),
        n => format!(", {n} instances placing {} triangles", scene.instanced_triangle_count()),
    };
    say!(
        "{}: loaded in {:.2} s ({triangles} triangles, {spheres} spheres{instances}), scene \
         hashed in {hash_seconds:.2} s, Embree BVH built in {build_seconds:.2} s",
        scene.name,
        loaded.load_seconds,
    );
    Ok((scene, build_seconds))
}

/// The files a render writes, named and checked before it starts: fail before a long render,
/// not after it.
struct RenderFiles {
    output: PathBuf,
    png: PathBuf,
    checkpoint: PathBuf,
    /// The `--aov` previews.
    previews: Vec<PathBuf>,
}

impl RenderFiles {
    fn new(args: &RenderArgs, loaded: &LoadedScene) -> CliResult<RenderFiles> {
        // Without -o: the scene file's own output name (a pbrt-v4 `Film` filename, written as
        // EXR and PNG whatever its extension), else renders/SCENE-ALGO.exr.
        let from_scene = loaded.file_defaults.output.as_ref().map(|o| o.with_extension("exr"));
        let output = match (&args.output, from_scene) {
            (Some(path), _) => path.clone(),
            (None, Some(path)) => path,
            (None, None) => {
                PathBuf::from("renders").join(format!("{}-{}.exr", loaded.data.name, args.algo))
            }
        };
        if args.output.is_none() && loaded.file_defaults.output.is_none() {
            // The default folder is ours to create; a folder the user names must exist.
            std::fs::create_dir_all("renders")
                .map_err(|e| format!("cannot create renders/: {e}"))?;
        }
        let png = image_io::png_path_for(&output);
        let checkpoint =
            args.checkpoint.clone().unwrap_or_else(|| output.with_extension("checkpoint"));
        let previews = ovcm::aov::preview_paths(&output, &args.aov);
        {
            let mut outputs = vec![
                ("the output (-o)", output.as_path()),
                ("the PNG beside the output", png.as_path()),
            ];
            if let Some(stats) = &args.stats_json {
                outputs.push(("--stats-json", stats.as_path()));
            }
            outputs.extend(previews.iter().map(|p| ("an --aov preview PNG", p.as_path())));
            if let Some(resume) = &args.resume {
                // Resuming overwrites the checkpoint it continues (its purpose), no other output.
                let resumed = [("the --resume checkpoint", resume.as_path())];
                ovcm::files::check_not_inputs(&outputs, &resumed)?;
            }
            outputs.push(("the checkpoint", checkpoint.as_path()));
            ovcm::files::check_not_inputs(&outputs, &scene_inputs(&loaded.inputs))?;
            ovcm::files::check_exr_extension("-o", &output)?;
            ovcm::files::check_distinct(&outputs)?;
            for (_, path) in &outputs {
                image_io::check_writable(path)?;
            }
        }
        Ok(RenderFiles { output, png, checkpoint, previews })
    }

    /// Says which files were written.
    fn report(&self, with_checkpoint: bool) {
        let (output, png) = (self.output.display(), self.png.display());
        if with_checkpoint {
            say!("wrote {output}, {png} and {}", self.checkpoint.display());
        } else {
            say!("wrote {output} and {png}");
        }
        if !self.previews.is_empty() {
            let names: Vec<String> =
                self.previews.iter().map(|p| p.display().to_string()).collect();
            say!("wrote the --aov previews {}", names.join(", "));
        }
    }
}

/// A render's checkpoint: where, how often, and what it is of.
struct Checkpoints {
    path: PathBuf,
    /// Write one every this long during the render (`--checkpoint-every`).
    every: Option<Duration>,
    identity: RenderIdentity,
    /// The scene file, for messages.
    scene_path: String,
    first_iteration: u32,
}

impl Checkpoints {
    fn write(&self, seconds: f64, rays: RayCounts, film: &Film) -> Result<(), CheckpointError> {
        let meta = CheckpointMeta {
            identity: self.identity.clone(),
            scene_path: self.scene_path.clone(),
            first_iteration: self.first_iteration,
            seconds,
            rays,
        };
        checkpoint::write(&self.path, &meta, film)
    }
}

/// The render under a progress bar, stopping on Ctrl-C and writing checkpoints as asked.
fn render_with_progress(
    pool: &rayon::ThreadPool,
    scene: &Scene,
    settings: &RenderSettings,
    start: RenderStart,
    checkpoints: &Checkpoints,
    quiet: bool,
) -> Result<(RenderOutput, Box<dyn Integrator>), ovcm::integrator::Unsupported> {
    let bar = progress_bar(&settings.budget, quiet);
    let mut last_checkpoint = Instant::now();
    let rendered = driver::render(pool, scene, settings, start, |state| {
        let mrays = driver::mrays_per_second(&state.rays, state.elapsed.as_secs_f64());
        // Each number once (the bar already counts iterations when they are the budget),
        // and the message before the position, whose update redraws the bar with it.
        let message = match settings.budget {
            Budget::Samples(_) => format!("{mrays:.1} Mrays/s"),
            Budget::Time(_) => format!("{} iterations, {mrays:.1} Mrays/s", state.iterations_done),
        };
        bar.set_message(message);
        bar.set_position(driver::bar_position(settings.budget, state));
        if STOP.load(Ordering::SeqCst) {
            return Control::Stop;
        }
        if checkpoints.every.is_some_and(|e| last_checkpoint.elapsed() >= e) {
            let written = checkpoints.write(state.elapsed.as_secs_f64(), state.rays, state.film);
            if let Err(e) = written {
                bar.suspend(|| eprintln!("warning: checkpoint not written: {e}"));
            }
            last_checkpoint = Instant::now();
        }
        Control::Continue
    });
    bar.finish_and_clear();
    rendered
}

/// A finished render: what its files are written from.
struct FinishedRender<'a> {
    scene: &'a Scene,
    settings: &'a RenderSettings,
    identity: &'a RenderIdentity,
    /// What made the image ([`RenderIdentity::provenance`]).
    provenance: Vec<(String, String)>,
    iterations: IterationRanges,
    result: &'a RenderOutput,
    /// Iterations that came from the `--resume` checkpoint.
    resumed_iterations: u64,
    interrupted: bool,
    /// The checkpoint written at the end, if one is.
    checkpoint: Option<&'a Path>,
    threads: usize,
    memory_estimate_bytes: u64,
    setup: SetupSeconds,
    /// The pool and the integrator of the render, for the `--aov` probes after it.
    pool: &'a rayon::ThreadPool,
    integrator: &'a dyn Integrator,
}

impl FinishedRender<'_> {
    /// The run's statistics (`--stats-json`).
    fn record(&self, algo: Algorithm) -> RunRecord {
        let (result, settings) = (self.result, self.settings);
        let pixels = f64::from(settings.width) * f64::from(settings.height);
        RunRecord {
            scene: self.scene.name.clone(),
            algo,
            spp: result.iterations,
            first_iteration: result.first_iteration,
            iterations: self.iterations.to_string(),
            resumed_iterations: self.resumed_iterations,
            interrupted: self.interrupted,
            seconds: result.seconds,
            width: settings.width,
            height: settings.height,
            seed: settings.seed,
            max_depth: settings.max_depth,
            threads: self.threads,
            rays: result.rays,
            mrays_per_second: driver::mrays_per_second(&result.rays, result.seconds),
            samples_per_second: pixels * f64::from(result.iterations) / result.seconds.max(1e-9),
            nonfinite_samples: result.film.nonfinite_count(),
            mean_pixel_std: result.film.mean_pixel_std(),
            memory_estimate_bytes: self.memory_estimate_bytes,
            scene_hash: self.identity.scene_hash.clone(),
            setup_seconds: self.setup,
            checkpoint: self.checkpoint.map(|p| p.display().to_string()),
            provenance: self.provenance.iter().cloned().collect(),
        }
    }
}

/// Writes the EXR (with a slice's sum layers, or the `--aov` layers and their previews) and
/// the PNG beside it.
fn write_render(args: &RenderArgs, files: &RenderFiles, finished: &FinishedRender) -> CliResult {
    let FinishedRender { scene, settings, identity, result, .. } = *finished;
    let image =
        Image { width: settings.width, height: settings.height, pixels: result.film.mean() };
    let label = args.algo.to_string();
    let metadata = driver::image_metadata(
        scene,
        settings,
        &finished.provenance,
        label,
        result.iterations,
        result.seconds,
    );
    let output = &files.output;
    if args.first_iteration.is_some() || args.keep_sums {
        let slice_meta = SliceMetadata {
            iterations: finished.iterations.to_string(),
            scene_hash: identity.scene_hash.clone(),
            settings: identity.settings_json(),
            nonfinite: result.film.nonfinite_count(),
        };
        image_io::write_exr_with_sums(output, &image, &metadata, &result.film, &slice_meta)?;
    } else if !args.aov.is_empty() {
        let layers = finished.pool.install(|| {
            let integrator = finished.integrator;
            ovcm::aov::render_aovs(scene, settings, integrator, &args.aov, args.aov_samples)
        })?;
        image_io::write_exr_with_channels(output, &image, &metadata, &layers)?;
        let pixels = settings.width as usize * settings.height as usize;
        let light_paths = ovcm::settings::light_path_count(settings.heuristics.light_paths, pixels);
        ovcm::aov::write_previews(output, &layers, (settings.width, settings.height), light_paths)?;
    } else {
        image_io::write_exr(output, &image, &metadata)?;
    }
    image_io::write_png(&files.png, &image, args.exposure)?;
    Ok(())
}

/// The files a scene read, with their roles, for [`ovcm::files::check_not_inputs`].
fn scene_inputs(files: &[PathBuf]) -> Vec<(&'static str, &Path)> {
    files
        .iter()
        .enumerate()
        .map(|(i, f)| {
            (if i == 0 { "the scene file" } else { "a file the scene reads" }, f.as_path())
        })
        .collect()
}

/// The start of a resumed render: the checkpoint's state, if it is of this scene, these
/// settings and this slice, and within the budget.
fn resume_from(
    path: &Path,
    identity: &RenderIdentity,
    first_iteration: u32,
    first_given: Option<u32>,
    budget: Budget,
) -> CliResult<RenderStart> {
    let (meta, film) = checkpoint::read(path)?;
    let refuse = |why: String| format!("{}: cannot resume: {why}", path.display());
    identity
        .check_same("this render", &meta.identity, "the checkpoint")
        .map_err(|e| refuse(format!("{e} (it was made from {})", meta.scene_path)))?;
    if meta.first_iteration != first_iteration {
        return Err(refuse(format!(
            "it is of the slice starting at iteration {}, this render starts at {first_iteration}{}",
            meta.first_iteration,
            if first_given.is_none() { format!(" (pass --first-iteration {})", meta.first_iteration) } else { String::new() }
        ))
        .into());
    }
    if let Budget::Samples(n) = budget {
        if film.iterations() > u64::from(n) {
            return Err(refuse(format!(
                "it already holds {} iterations, more than the {n} asked for",
                film.iterations()
            ))
            .into());
        }
    }
    Ok(RenderStart { first_iteration, film: Some(film), seconds: meta.seconds, rays: meta.rays })
}

/// The budget of a render without `--iterations` or `--time`: a picture in about five seconds
/// on any machine (the quick start's), as many iterations as fit.
const DEFAULT_RENDER_BUDGET: Budget = Budget::Time(Duration::from_secs(5));

/// The budget of a slice (`--first-iteration`) without one: a fixed number of iterations.
const DEFAULT_SLICE_BUDGET: Budget = Budget::Samples(16);

/// The budget of a command line: `--iterations` or `--time` seconds, `default` if neither is
/// given. Zero iterations and a time that is not a positive, finite number of seconds are
/// refused.
fn budget_from_args(
    iterations: Option<u32>,
    time: Option<f64>,
    default: Budget,
) -> Result<Budget, String> {
    match (iterations, time) {
        (Some(0), _) => Err("--iterations must be at least 1".to_owned()),
        (Some(n), _) => Ok(Budget::Samples(n)),
        (None, Some(t)) if !(t.is_finite() && t > 0.0 && t < 1e7) => {
            Err(format!("--time {t} is impossible: give a positive number of seconds"))
        }
        (None, Some(t)) => Ok(Budget::Time(Duration::from_secs_f64(t))),
        (None, None) => Ok(default),
    }
}

/// A whole number option value (`--iterations`, `--width`, …): a negative one gets its own message
/// rather than clap's "unexpected argument" or "invalid digit".
fn whole<T: std::str::FromStr>(text: &str) -> Result<T, String> {
    let text = text.trim();
    if text.starts_with('-') && text[1..].parse::<f64>().is_ok() {
        return Err(format!("{text} is negative: give a whole number ≥ 0"));
    }
    text.parse::<T>().map_err(|_| format!("{text:?} is not a whole number (or is too large)"))
}

fn parse_technique(text: &str) -> Result<(u32, u32), String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    match parts.as_slice() {
        [s, t] => match (s.parse::<u32>(), t.parse::<u32>()) {
            (Ok(s), Ok(t)) if s >= 1 => Ok((s, t)),
            _ => Err(format!("{text:?}: expected S,T with S ≥ 1 view and T ≥ 0 light vertices")),
        },
        _ => Err(format!("{text:?}: expected S,T, e.g. 2,1")),
    }
}

fn progress_bar(budget: &Budget, quiet: bool) -> ProgressBar {
    let (len, template) = match budget {
        Budget::Samples(n) => (*n as u64, "{bar:40} {pos}/{len} iterations, ETA {eta} ({msg})"),
        Budget::Time(t) => (t.as_millis() as u64, "{bar:40} {elapsed} of the time budget ({msg})"),
    };
    runtime::progress_bar(len, template, quiet)
}

fn write_atomically(path: &Path, bytes: &[u8]) -> CliResult {
    Ok(image_io::write_file_atomically(path, |w| std::io::Write::write_all(w, bytes))?)
}

fn run_merge(parts: &[PathBuf], output: &Path, exposure: f32) -> CliResult {
    if !exposure.is_finite() {
        return Err("--exposure must be a finite number".into());
    }
    let png = image_io::png_path_for(output);
    let outputs = [("the output (-o)", output), ("the PNG beside the output", png.as_path())];
    let inputs: Vec<_> = parts.iter().map(|p| ("the slice", p.as_path())).collect();
    ovcm::files::check_not_inputs(&outputs, &inputs)?;
    ovcm::files::check_exr_extension("-o", output)?;
    for (_, path) in outputs {
        image_io::check_writable(path)?;
    }
    let mut read = Vec::with_capacity(parts.len());
    for path in parts {
        let part = image_io::read_exr_with_sums(path)?;
        read.push((path.clone(), part));
    }
    let merged = merge::merge(read)?;
    for w in &merged.warnings {
        eprintln!("warning: {}", ovcm::scene::error::printable(w));
    }
    let image = merged.film.to_image();
    image_io::write_exr_with_sums(output, &image, &merged.metadata, &merged.film, &merged.slice)?;
    image_io::write_png(&png, &image, exposure)?;
    say!(
        "merged {} parts of {} ({}): iterations {}, {} spp, {} non-finite samples dropped",
        parts.len(),
        merged.metadata.scene,
        merged.metadata.algorithm,
        merged.iterations,
        merged.metadata.spp,
        merged.film.nonfinite_count()
    );
    say!("wrote {} and {}", output.display(), png.display());
    Ok(())
}

fn run_experiment(args: ExperimentArgs) -> CliResult<Finished> {
    install_interrupt_handler("the finished runs' images and the reports")?;
    let config = ovcm::experiment::Config {
        scenes: args.scenes,
        algorithms: args.algos,
        budgets: ovcm::experiment::budgets(&args.iterations, &args.time)?,
        width: args.width,
        height: args.height,
        max_depth: args.run.max_depth,
        seed: args.run.seed,
        threads: args.run.threads,
        out: args.out,
        json: args.json,
        reference_dir: args.reference_dir,
        heuristics: args.heuristics.heuristics()?,
        max_memory: args
            .max_memory
            .as_deref()
            .map(memory::parse_size)
            .transpose()
            .map_err(|e| format!("--max-memory {e}"))?,
        command_line: command_line(),
        quiet: args.quiet,
        stop: Some(&STOP),
    };
    let report = ovcm::experiment::run(&config)?;
    for scene in &report.scenes {
        let note = scene.reference_note.as_deref().map_or(String::new(), |n| format!("; {n}"));
        say!(
            "{} ({}x{}{note})\n{}",
            scene.name,
            scene.width,
            scene.height,
            ovcm::report::markdown_table(scene)
        );
    }
    let out = config.out.display();
    say!("wrote {out}/report.md and {out}/report.html, images in {out}/SCENE/");
    if let Some(json) = &config.json {
        say!("wrote {}", json.display());
    }
    if report.interrupted {
        eprintln!("interrupted: the runs after the interrupted one were not run");
        return Ok(Finished::Interrupted);
    }
    Ok(Finished::Complete)
}

/// This process's command line, quoted for a POSIX shell where needed.
fn command_line() -> String {
    // The program as `ovcm`, not the path it was started by.
    std::iter::once("ovcm".to_owned())
        .chain(std::env::args().skip(1))
        .map(|a| {
            let plain = !a.is_empty()
                && a.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@%".contains(c));
            if plain {
                a
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn run_compare(a: &Path, b: &Path, json: bool) -> CliResult {
    let (image_a, _) = image_io::read_exr(a)?;
    let (image_b, _) = image_io::read_exr(b)?;
    let comparison = ovcm::compare::compare(&image_a, &image_b)
        .map_err(|e| format!("{} vs {}: {e}", a.display(), b.display()))?;
    if json {
        say!("{}", serde_json::to_string_pretty(&comparison)?);
    } else {
        say!("{comparison}");
    }
    Ok(())
}

fn run_profile(args: ProfileArgs) -> CliResult {
    args.run.check()?;
    let budget = budget_from_args(Some(args.iterations), None, Budget::Samples(4))?;
    let loaded = driver::load_scene(args.scene.as_deref())?;
    if let Some(json) = &args.json {
        ovcm::files::check_not_inputs(
            &[("--json", json.as_path())],
            &scene_inputs(&loaded.inputs),
        )?;
    }
    let resolution =
        ovcm::settings::resolution(args.width, args.height, loaded.data.test_resolution)?;
    let device = Device::new()?;
    let options = args.run.options(&args.heuristics)?;
    let settings = settings_for(args.algo, resolution, budget, &options, &loaded, &device)?;
    let plan = driver::plan(settings, loaded.triangles(), false, None)?;
    let settings = plan.settings;
    let scene = Scene::new(&device, loaded.data)?;
    if let Some(json) = &args.json {
        image_io::check_writable(json)?;
    }
    let (pool, threads) = runtime::thread_pool(args.run.threads)?;
    let report = pool.install(|| ovcm::profile::run(&scene, &settings, threads))?;
    say!("{}", report.to_text());
    if let Some(json) = &args.json {
        let text = serde_json::to_string_pretty(&report)?;
        image_io::write_file_atomically(json, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_budget_is_the_one_given_else_the_default() {
        let five_seconds = Budget::Time(Duration::from_secs(5));
        assert_eq!(budget_from_args(None, None, DEFAULT_RENDER_BUDGET), Ok(five_seconds));
        assert_eq!(budget_from_args(None, None, DEFAULT_SLICE_BUDGET), Ok(Budget::Samples(16)));
        assert_eq!(budget_from_args(Some(3), None, DEFAULT_RENDER_BUDGET), Ok(Budget::Samples(3)));
        let two_seconds = Budget::Time(Duration::from_secs(2));
        assert_eq!(budget_from_args(None, Some(2.0), DEFAULT_SLICE_BUDGET), Ok(two_seconds));
        let zero = budget_from_args(Some(0), None, DEFAULT_RENDER_BUDGET).unwrap_err();
        assert_eq!(zero, "--iterations must be at least 1");
        for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(budget_from_args(None, Some(t), DEFAULT_RENDER_BUDGET).is_err(), "{t}");
        }
    }

    #[test]
    fn the_default_render_is_vcm_on_the_bundled_cornell_box() {
        let cli = Cli::try_parse_from(["ovcm", "render"]).unwrap();
        let Command::Render(args) = cli.command else { panic!("not render") };
        assert_eq!(args.algo, Algorithm::Vcm);
        assert_eq!((args.scene, args.iterations, args.time), (None, None, None));
    }
}
