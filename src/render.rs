//! The render loop: iterations over the image, tiles in parallel, primary rays as Embree
//! packets, estimates accumulated in a [`Film`].
//!
//! Determinism: every pixel sample draws from a stream keyed by (seed, iteration, pixel), and
//! tiles write to fixed places, so the image does not depend on the number of threads.

use crate::camera::Camera;
use crate::embree::{query::PacketWidth, query::Width, Coherence, Ray};
use crate::film::Film;
use crate::integrator::{CameraSample, Integrator, IterationPass, IterationStart, RayCounts};
use crate::sampling::{Sampler, Stream};
use crate::scene::Scene;
pub use crate::settings::{
    resolution, Algorithm, Budget, Heuristics, RenderSettings, MAX_RESOLUTION,
};
use crate::spectrum::Rgb;
use crate::timing::{self, Kind};
use glam::Vec2;
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// Tiles are square blocks of this many pixels a side: small enough to balance two threads
/// on small images, large enough to amortise scheduling.
pub const TILE_SIZE: u32 = 16;

/// Progress after each iteration, for a progress bar.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    pub iterations_done: u32,
    pub elapsed: Duration,
    pub rays: RayCounts,
}

#[derive(Debug)]
pub struct RenderOutput {
    pub film: Film,
    pub rays: RayCounts,
    /// Render time, including that of the run a [`RenderStart`] resumed.
    pub seconds: f64,
    /// Iterations in `film`: `first_iteration..first_iteration + iterations`.
    pub iterations: u32,
    /// Index of the first iteration.
    pub first_iteration: u32,
    /// The render stopped because the callback asked it to, before its budget was spent.
    pub interrupted: bool,
}

/// Where a render starts: iteration `first_iteration` of a longer render (0 for a whole one),
/// with the accumulation of a previous run of the same slice when resuming.
#[derive(Debug, Clone, Default)]
pub struct RenderStart {
    /// Index of the first iteration of the slice. Iteration indices drive the random streams
    /// and the radius schedules, so a slice gives the iterations a single run would.
    pub first_iteration: u32,
    /// Iterations `first_iteration..first_iteration + film.iterations()`, already accumulated.
    pub film: Option<Film>,
    /// Render time and rays of that previous run.
    pub seconds: f64,
    pub rays: RayCounts,
}

/// What the callback of [`render_slice`] decides after each iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Continue,
    /// Stop now (e.g. on Ctrl-C): the output holds the iterations done.
    Stop,
}

/// The state after an iteration, passed to the callback of [`render_slice`].
#[derive(Debug, Clone, Copy)]
pub struct IterationState<'a> {
    pub film: &'a Film,
    pub first_iteration: u32,
    /// Iterations in `film`, counting those of a resumed run.
    pub iterations_done: u32,
    /// Time so far, counting that of a resumed run.
    pub elapsed: Duration,
    pub rays: RayCounts,
}

#[derive(Debug, Clone, Copy)]
struct Tile {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

fn tiles(width: u32, height: u32) -> Vec<Tile> {
    let mut tiles = Vec::new();
    for y0 in (0..height).step_by(TILE_SIZE as usize) {
        for x0 in (0..width).step_by(TILE_SIZE as usize) {
            tiles.push(Tile {
                x0,
                y0,
                x1: (x0 + TILE_SIZE).min(width),
                y1: (y0 + TILE_SIZE).min(height),
            });
        }
    }
    tiles
}

/// Renders `scene` in the current rayon pool; `progress` is called after every iteration.
/// Settings no integrator can render are refused ([`crate::integrator::check`]).
pub fn render(
    scene: &Scene,
    settings: &RenderSettings,
    progress: &dyn Fn(Progress),
) -> Result<RenderOutput, crate::integrator::Unsupported> {
    let integrator = crate::integrator::build(settings, scene)?;
    Ok(render_with(scene, settings, integrator.as_ref(), progress))
}

/// [`render`] with a given integrator.
pub fn render_with(
    scene: &Scene,
    settings: &RenderSettings,
    tracer: &dyn Integrator,
    progress: &dyn Fn(Progress),
) -> RenderOutput {
    render_slice(scene, settings, tracer, RenderStart::default(), &mut |state| {
        progress(Progress {
            iterations_done: state.iterations_done,
            elapsed: state.elapsed,
            rays: state.rays,
        });
        Control::Continue
    })
}

/// Renders iterations `start.first_iteration..` until the budget is spent, continuing the
/// accumulation in `start.film` if given; `on_iteration` runs after every iteration and may
/// stop the render early. The budget counts the resumed run: `Samples(n)` ends the slice at
/// `n` iterations in all, `Time(t)` after `t` of render time in all (at least one iteration).
///
/// The iterations are those a single run from iteration 0 would render, so a resumed render
/// gives a bit-identical film, and slices merged with [`Film::merge`] give the single run's
/// film up to the order of the floating-point additions. An integrator that
/// [carries state](Integrator::carries_state) across iterations first replays the light passes
/// of the iterations before the start.
///
/// # Panics
///
/// If `start.film` is not of the settings' size (a caller bug: check it when loading), or
/// the settings' packet width is not one of [`crate::settings::PACKET_WIDTHS`] (a caller bug:
/// [`RenderSettings::for_run`] refuses it).
pub fn render_slice(
    scene: &Scene,
    settings: &RenderSettings,
    tracer: &dyn Integrator,
    start: RenderStart,
    on_iteration: &mut dyn FnMut(&IterationState) -> Control,
) -> RenderOutput {
    let camera = scene.camera(settings.width, settings.height);
    let tiles = tiles(settings.width, settings.height);
    let mut film = start.film.unwrap_or_else(|| Film::new(settings.width, settings.height));
    assert!(
        film.width() == settings.width && film.height() == settings.height,
        "render_slice: a {}x{} film for a {}x{} render",
        film.width(),
        film.height(),
        settings.width,
        settings.height
    );
    let first_iteration = start.first_iteration;
    let mut estimates = vec![Rgb::ZERO; camera.pixel_count()];
    let mut tile_results: Vec<(Vec<Rgb>, RayCounts)> = Vec::with_capacity(tiles.len());
    let mut rays = start.rays;
    let before = Duration::try_from_secs_f64(start.seconds).unwrap_or_default();
    let clock = Instant::now();
    let elapsed = || before + clock.elapsed();
    let mut done = u32::try_from(film.iterations()).unwrap_or(u32::MAX);
    let mut interrupted = false;
    if tracer.carries_state() {
        // Rebuild the state iterations 0..first_iteration + done left behind. Their rays were
        // counted by the runs that rendered them.
        for iteration in 0..first_iteration.saturating_add(done) {
            let mut replay_rays = RayCounts::default();
            let start = IterationStart { scene, camera: &camera, seed: settings.seed, iteration };
            drop(tracer.begin_iteration(start, &mut replay_rays));
        }
    }

    loop {
        let finished = match settings.budget {
            Budget::Samples(n) => done >= n,
            Budget::Time(limit) => done > 0 && elapsed() >= limit,
        };
        // Iteration indices are u32: a slice ends where they would overflow.
        let Some(iteration) = first_iteration.checked_add(done) else { break };
        if finished {
            break;
        }
        let mut pass_rays = RayCounts::default();
        let pass = timing::time(Kind::LightPass, || {
            let start = IterationStart { scene, camera: &camera, seed: settings.seed, iteration };
            tracer.begin_iteration(start, &mut pass_rays)
        });
        let pass = pass.as_ref();
        rays.add(&pass_rays);
        // One monomorphised tile loop per packet width, chosen once.
        let render_tile: TileFn = match settings.packet_width {
            4 => render_tile::<4>,
            8 => render_tile::<8>,
            16 => render_tile::<16>,
            other => panic!("render_slice: {}", crate::settings::PacketWidthError(other)),
        };
        timing::time(Kind::CameraPass, || {
            tiles
                .par_iter()
                .map(|tile| {
                    let mut counts = RayCounts::default();
                    let pixels =
                        render_tile(scene, &camera, pass, tile, settings, iteration, &mut counts);
                    (pixels, counts)
                })
                .collect_into_vec(&mut tile_results)
        });
        for (tile, (pixels, counts)) in tiles.iter().zip(&tile_results) {
            rays.add(counts);
            let tile_width = (tile.x1 - tile.x0) as usize;
            for (row, y) in (tile.y0..tile.y1).enumerate() {
                let start = y as usize * settings.width as usize + tile.x0 as usize;
                estimates[start..start + tile_width]
                    .copy_from_slice(&pixels[row * tile_width..(row + 1) * tile_width]);
            }
        }
        timing::time(Kind::Film, || film.add_iteration(&estimates, pass.splats()));
        done += 1;
        let state = IterationState {
            film: &film,
            first_iteration,
            iterations_done: done,
            elapsed: elapsed(),
            rays,
        };
        if on_iteration(&state) == Control::Stop {
            interrupted = !match settings.budget {
                Budget::Samples(n) => done >= n,
                Budget::Time(limit) => elapsed() >= limit,
            };
            break;
        }
    }
    RenderOutput {
        film,
        rays,
        seconds: elapsed().as_secs_f64(),
        iterations: done,
        first_iteration,
        interrupted,
    }
}

/// [`render_tile`] for one packet width.
type TileFn = fn(
    &Scene,
    &Camera,
    &dyn IterationPass,
    &Tile,
    &RenderSettings,
    u32,
    &mut RayCounts,
) -> Vec<Rgb>;

/// One iteration of one tile: `N`-wide packets of primary rays, then each path on its own.
///
/// The pixels go row by row through the tile, `N` to a packet (a packet may span rows). The
/// packet's arrays are the tile's, written lane by lane: a lane past a short last packet's end
/// keeps an earlier ray but is not valid, and is neither traced nor read.
fn render_tile<const N: usize>(
    scene: &Scene,
    camera: &Camera,
    pass: &dyn IterationPass,
    tile: &Tile,
    settings: &RenderSettings,
    iteration: u32,
    rays: &mut RayCounts,
) -> Vec<Rgb>
where
    Width<N>: PacketWidth,
{
    let tile_width = tile.x1 - tile.x0;
    let count = tile_width as usize * (tile.y1 - tile.y0) as usize;
    if !pass.traces_camera_paths() {
        return vec![Rgb::ZERO; count];
    }
    let mut out = Vec::with_capacity(count);
    // Placeholders: every lane's sampler is replaced before its path uses it.
    let mut samplers: [Sampler; N] = std::array::from_fn(|_| Sampler::from_seed(0));
    let mut packet = [Ray::new(camera.position, camera.forward); N];
    let mut valid = [false; N];
    let mut pixels = [0usize; N];
    let (mut x, mut y) = (tile.x0, tile.y0);
    let mut remaining = count;
    while remaining > 0 {
        let len = remaining.min(N);
        remaining -= len;
        for lane in 0..N {
            valid[lane] = lane < len;
            if lane >= len {
                continue;
            }
            let index = y as u64 * settings.width as u64 + x as u64;
            let mut sampler = Sampler::new(settings.seed, iteration as u64, Stream::Camera, index);
            let jitter = sampler.next_2d();
            packet[lane] = camera.generate_ray(Vec2::new(x as f32, y as f32) + jitter);
            samplers[lane] = sampler;
            pixels[lane] = index as usize;
            x += 1;
            if x == tile.x1 {
                (x, y) = (tile.x0, y + 1);
            }
        }
        timing::record_primary(&packet[..len]);
        let hits = timing::time(Kind::PrimaryPackets, || {
            scene.accel().intersect_packet(&packet, &valid, Coherence::Coherent)
        });
        rays.primary += len as u64;
        let lanes = samplers.iter_mut().zip(&packet).zip(&hits).zip(&pixels).take(len);
        for (((sampler, ray), hit), &pixel) in lanes {
            // By reference and built in place: the ray and hit are not copied on the way.
            let first = hit.as_ref().map(|h| scene.surface_hit(ray, h));
            out.push(pass.radiance(CameraSample { ray: *ray, first, pixel }, sampler, rays));
        }
    }
    out
}
