//! `ovcm profile`: where a render's time goes, and how far it is from Embree's own limit.
//!
//! Timing every call would distort what it measures (an `Instant` pair costs about as much as
//! a BSDF evaluation), so the work is *sampled*: each thread times one call in
//! [`SAMPLE_EVERY`] of each kind and counts all of them; a kind's time is its call count times
//! the mean of its timed calls. Phases (light pass, photon-map build, camera pass, film) are
//! few and long, so they are timed whole. Switched off, each hook costs one relaxed atomic
//! load; hooks sit only on calls that cost far more than that (traversal, MIS weights, photon
//! queries) — BSDF calls are too cheap and too many, and fall into "the rest".
//!
//! The traversal limit comes from a second, untimed run of the same seed that *records*
//! every ray (the same rays, since every random stream is keyed by seed, iteration and
//! pixel); [`replay`] then traces them through Embree alone, with the render's thread count
//! and packet width, and the ratio of the render's time to the replay's says how much of the
//! render is not traversal.

use crate::embree::query::{PacketWidth, Width};
use crate::embree::{Coherence, Ray};
use crate::scene::Scene;
use rayon::prelude::*;
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One call in this many of each kind is timed.
pub const SAMPLE_EVERY: u32 = 32;

/// What a render spends its time on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Phase: tracing the iteration's light sub-paths (and their camera splats).
    LightPass,
    /// Phase: building the photon map.
    PhotonMapBuild,
    /// Phase: the camera pass over all tiles.
    CameraPass,
    /// Phase: accumulating the iteration into the film.
    Film,
    /// Work: Embree closest-hit queries for single rays.
    ClosestHit,
    /// Work: Embree closest-hit queries for primary-ray packets.
    PrimaryPackets,
    /// Work: Embree occlusion queries (shadow rays).
    Occlusion,
    /// Work: MIS weights.
    Mis,
    /// Work: photon-map radius queries (with the merges they feed).
    PhotonQuery,
}

impl Kind {
    pub const PHASES: [Kind; 4] =
        [Kind::LightPass, Kind::PhotonMapBuild, Kind::CameraPass, Kind::Film];
    pub const WORK: [Kind; 5] =
        [Kind::ClosestHit, Kind::PrimaryPackets, Kind::Occlusion, Kind::Mis, Kind::PhotonQuery];

    pub fn name(self) -> &'static str {
        match self {
            Kind::LightPass => "light pass",
            Kind::PhotonMapBuild => "photon-map build",
            Kind::CameraPass => "camera pass",
            Kind::Film => "film",
            Kind::ClosestHit => "Embree closest hit",
            Kind::PrimaryPackets => "Embree primary packets",
            Kind::Occlusion => "Embree occlusion",
            Kind::Mis => "MIS weights",
            Kind::PhotonQuery => "photon-map queries + merges",
        }
    }

    fn is_phase(self) -> bool {
        Kind::PHASES.contains(&self)
    }
}

const KINDS: usize = 9;

static TIMING: AtomicBool = AtomicBool::new(false);
static RECORDING: AtomicBool = AtomicBool::new(false);

#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    calls: u64,
    /// What the calls processed, where counted ([`count_items`]): photons per build.
    items: u64,
    timed_calls: u64,
    timed: Duration,
}

#[derive(Default)]
struct Local {
    tallies: [Tally; KINDS],
    rays: RecordedRays,
}

/// The rays of a recording run, by kind.
#[derive(Debug, Clone, Default)]
pub struct RecordedRays {
    pub closest: Vec<Ray>,
    pub occlusion: Vec<Ray>,
    /// Primary rays, in the packets the render traced (`packet_width` lanes each, the unused
    /// lanes of a short last packet left out).
    pub primary: Vec<Ray>,
}

thread_local! {
    static LOCAL: RefCell<Local> = RefCell::new(Local::default());
}

/// Per-thread results collected from the threads that ran the render.
static COLLECTED: Mutex<Vec<Local>> = Mutex::new(Vec::new());

/// Runs `f`, timing it if profiling is on (every call for phases, one in [`SAMPLE_EVERY`]
/// otherwise).
#[inline]
pub fn time<R>(kind: Kind, f: impl FnOnce() -> R) -> R {
    if !TIMING.load(Ordering::Relaxed) {
        return f();
    }
    let timed = LOCAL.with(|l| {
        let mut l = l.borrow_mut();
        let tally = &mut l.tallies[kind as usize];
        tally.calls += 1;
        kind.is_phase() || tally.calls % u64::from(SAMPLE_EVERY) == 1
    });
    if !timed {
        return f();
    }
    let start = Instant::now();
    let out = f();
    let elapsed = start.elapsed().saturating_sub(timer_cost());
    LOCAL.with(|l| {
        let mut l = l.borrow_mut();
        let tally = &mut l.tallies[kind as usize];
        tally.timed_calls += 1;
        tally.timed += elapsed;
    });
    out
}

/// What timing an empty call measures (the clock's own cost), subtracted from every timed
/// call; measured once.
fn timer_cost() -> Duration {
    static COST: std::sync::OnceLock<Duration> = std::sync::OnceLock::new();
    *COST.get_or_init(|| {
        const N: u32 = 2000;
        let mut best = Duration::MAX;
        for _ in 0..5 {
            let mut total = Duration::ZERO;
            for _ in 0..N {
                let start = Instant::now();
                total += std::hint::black_box(start).elapsed();
            }
            best = best.min(total / N);
        }
        best
    })
}

/// Adds `n` processed items (e.g. the photons of a build) to `kind`'s tally, if timing.
#[inline]
pub fn count_items(kind: Kind, n: u64) {
    if TIMING.load(Ordering::Relaxed) {
        LOCAL.with(|l| l.borrow_mut().tallies[kind as usize].items += n);
    }
}

/// Records a single ray traced for a closest hit (`occlusion == false`) or a shadow query,
/// if a recording run is on.
#[inline]
pub fn record(ray: &Ray, occlusion: bool) {
    if RECORDING.load(Ordering::Relaxed) {
        LOCAL.with(|l| {
            let rays = &mut l.borrow_mut().rays;
            if occlusion {
                rays.occlusion.push(*ray)
            } else {
                rays.closest.push(*ray)
            }
        });
    }
}

/// Records one packet of primary rays (its valid lanes), if a recording run is on.
#[inline]
pub fn record_primary(rays: &[Ray]) {
    if RECORDING.load(Ordering::Relaxed) {
        LOCAL.with(|l| l.borrow_mut().rays.primary.extend_from_slice(rays));
    }
}

/// Starts timing (`record == false`) or recording, clearing what earlier runs left.
pub fn start(record: bool) {
    rayon::broadcast(|_| LOCAL.with(|l| *l.borrow_mut() = Local::default()));
    LOCAL.with(|l| *l.borrow_mut() = Local::default());
    if let Ok(mut c) = COLLECTED.lock() {
        c.clear();
    }
    timer_cost();
    TIMING.store(!record, Ordering::SeqCst);
    RECORDING.store(record, Ordering::SeqCst);
}

/// Stops and gathers every thread's results (call it in the pool that rendered).
fn stop() -> Vec<Local> {
    TIMING.store(false, Ordering::SeqCst);
    RECORDING.store(false, Ordering::SeqCst);
    let gather = || {
        let local = LOCAL.with(|l| std::mem::take(&mut *l.borrow_mut()));
        if let Ok(mut c) = COLLECTED.lock() {
            c.push(local);
        }
    };
    rayon::broadcast(|_| gather());
    gather(); // the calling thread, if it is not in the pool
    COLLECTED.lock().map(|mut c| std::mem::take(&mut *c)).unwrap_or_default()
}

/// Estimated time and calls of one kind, summed over threads.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub calls: u64,
    /// Items processed, where counted (photons for the photon-map build), else 0.
    pub items: u64,
    pub seconds: f64,
}

/// Stops timing and returns the estimate per kind, in [`Kind`] order.
pub fn finish_timing() -> Vec<(Kind, Estimate)> {
    let locals = stop();
    let all = Kind::PHASES.iter().chain(Kind::WORK.iter()).copied();
    all.map(|kind| {
        let mut total = Tally::default();
        for l in &locals {
            let t = l.tallies[kind as usize];
            total.calls += t.calls;
            total.items += t.items;
            total.timed_calls += t.timed_calls;
            total.timed += t.timed;
        }
        let mean = if total.timed_calls > 0 {
            total.timed.as_secs_f64() / total.timed_calls as f64
        } else {
            0.0
        };
        let seconds = mean * total.calls as f64;
        (kind, Estimate { calls: total.calls, items: total.items, seconds })
    })
    .collect()
}

/// Stops recording and returns every thread's rays.
pub fn finish_recording() -> RecordedRays {
    let mut all = RecordedRays::default();
    for l in stop() {
        all.closest.extend(l.rays.closest);
        all.occlusion.extend(l.rays.occlusion);
        all.primary.extend(l.rays.primary);
    }
    all
}

/// Wall time of tracing `rays` through Embree alone, in the current rayon pool.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Replay {
    pub closest_seconds: f64,
    pub occlusion_seconds: f64,
    pub primary_seconds: f64,
    /// Hits and occluded rays found, so the work cannot be optimised away (and as a check).
    pub hits: u64,
}

impl Replay {
    pub fn seconds(&self) -> f64 {
        self.closest_seconds + self.occlusion_seconds + self.primary_seconds
    }
}

/// Traces the recorded rays through Embree alone: single rays for closest hits and shadow
/// rays (as the render does), primary rays in packets of `packet_width`.
pub fn replay(scene: &Scene, rays: &RecordedRays, packet_width: usize) -> Replay {
    const CHUNK: usize = 1024;
    let accel = scene.accel();
    let timed = |f: &dyn Fn() -> u64| {
        let start = Instant::now();
        let hits = f();
        (start.elapsed().as_secs_f64(), hits)
    };
    let (closest_seconds, h1) = timed(&|| {
        rays.closest
            .par_chunks(CHUNK)
            .map(|c| c.iter().filter(|r| accel.intersect(r).is_some()).count() as u64)
            .sum()
    });
    let (occlusion_seconds, h2) = timed(&|| {
        rays.occlusion
            .par_chunks(CHUNK)
            .map(|c| c.iter().filter(|r| accel.occluded(r)).count() as u64)
            .sum()
    });
    let (primary_seconds, h3) = timed(&|| match packet_width {
        4 => primary_packets::<4>(scene, &rays.primary),
        16 => primary_packets::<16>(scene, &rays.primary),
        _ => primary_packets::<8>(scene, &rays.primary),
    });
    Replay { closest_seconds, occlusion_seconds, primary_seconds, hits: h1 + h2 + h3 }
}

fn primary_packets<const N: usize>(scene: &Scene, rays: &[Ray]) -> u64
where
    Width<N>: PacketWidth,
{
    rays.par_chunks(N * 64)
        .map(|chunk| {
            let mut hits = 0;
            for packet in chunk.chunks(N) {
                let mut lanes = [Ray::new(packet[0].origin, packet[0].direction); N];
                let mut valid = [false; N];
                for (i, r) in packet.iter().enumerate() {
                    lanes[i] = *r;
                    valid[i] = true;
                }
                let found = scene.accel().intersect_packet(&lanes, &valid, Coherence::Coherent);
                hits += found.iter().filter(|h| h.is_some()).count() as u64;
            }
            hits
        })
        .sum()
}

/// Everything `ovcm profile` measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProfileReport {
    pub scene: String,
    pub algorithm: String,
    pub width: u32,
    pub height: u32,
    pub iterations: u32,
    pub threads: usize,
    /// Wall time of the timed render.
    pub render_seconds: f64,
    /// Phases (wall time; the light pass includes the photon-map build) and work kinds
    /// (thread time, summed over threads; the photon-map queries include the BSDF and MIS
    /// work of their merges, which is also counted under those kinds).
    pub kinds: Vec<(String, Estimate)>,
    pub rays: crate::integrator::RayCounts,
    /// Rays the recording run traced (they must equal `rays`).
    pub recorded: [u64; 3],
    pub replay: Replay,
}

/// Renders `scene` with `settings` twice in the current pool — timed with sampling, then
/// recording its rays — and replays the rays through Embree alone.
pub fn run(
    scene: &Scene,
    settings: &crate::render::RenderSettings,
    threads: usize,
) -> ProfileReport {
    start(false);
    let output = crate::render::render(scene, settings, &|_| {});
    let kinds = finish_timing();

    start(true);
    crate::render::render(scene, settings, &|_| {});
    let recorded = finish_recording();
    let replay = replay(scene, &recorded, settings.packet_width);
    ProfileReport {
        scene: scene.name.clone(),
        algorithm: settings.algorithm.to_string(),
        width: settings.width,
        height: settings.height,
        iterations: output.iterations,
        threads,
        render_seconds: output.seconds,
        kinds: kinds.into_iter().map(|(k, e)| (k.name().to_string(), e)).collect(),
        rays: output.rays,
        recorded: [
            recorded.primary.len() as u64,
            recorded.closest.len() as u64,
            recorded.occlusion.len() as u64,
        ],
        replay,
    }
}

impl ProfileReport {
    fn kind(&self, kind: Kind) -> Estimate {
        self.kinds.iter().find(|(n, _)| n == kind.name()).map(|(_, e)| *e).unwrap_or_default()
    }

    /// The report as text tables.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let wall = self.render_seconds.max(1e-9);
        let _ = writeln!(
            s,
            "profile: {} with {}, {}x{}, {} iterations, {} threads: {:.3} s",
            self.scene,
            self.algorithm,
            self.width,
            self.height,
            self.iterations,
            self.threads,
            wall
        );
        let _ = writeln!(s, "\nphase (wall time)            seconds   share");
        let light = self.kind(Kind::LightPass).seconds;
        let build = self.kind(Kind::PhotonMapBuild).seconds;
        let camera = self.kind(Kind::CameraPass).seconds;
        let film = self.kind(Kind::Film).seconds;
        // What the phases do not cover (iteration set-up, the checks between them), so that
        // the shares add up to 100 %.
        let between = (wall - light - camera - film).max(0.0);
        let wall = wall.max(light + camera + film);
        let phases = [
            ("light sub-paths", light - build),
            (Kind::PhotonMapBuild.name(), build),
            (Kind::CameraPass.name(), camera),
            (Kind::Film.name(), film),
            ("between phases", between),
        ];
        for (name, seconds) in phases {
            let _ = write!(s, "  {name:<26} {seconds:>8.3} {:>6.1}%", 100.0 * seconds / wall);
            let builds = self.kind(Kind::PhotonMapBuild);
            if name == Kind::PhotonMapBuild.name() && builds.calls > 0 {
                let _ = write!(s, "   ({} photons a build)", builds.items / builds.calls);
            }
            let _ = writeln!(s);
        }
        let thread_time = wall * self.threads as f64;
        let _ = writeln!(
            s,
            "\nwork (thread time, 1 call in {SAMPLE_EVERY} timed)   calls    seconds   share"
        );
        // The rows that do not overlap, then the rest: their shares add up to 100 %. The photon
        // queries contain their merges' MIS work, so they get a line of their own below.
        let rows = || Kind::WORK.into_iter().filter(|&k| k != Kind::PhotonQuery);
        let leaf: f64 = rows().map(|k| self.kind(k).seconds).sum();
        // Sampled timings are estimates: on a loaded machine they can add up to more than the
        // thread time. The shares are then of their sum, and the report says so.
        let oversampled = leaf > thread_time;
        let thread_time = thread_time.max(leaf);
        for kind in rows() {
            let e = self.kind(kind);
            let _ = writeln!(
                s,
                "  {:<30} {:>10} {:>9.3} {:>6.1}%",
                kind.name(),
                e.calls,
                e.seconds,
                100.0 * e.seconds / thread_time
            );
        }
        let other = (thread_time - leaf).max(0.0);
        let _ = writeln!(
            s,
            "  {:<30} {:>10} {:>9.3} {:>6.1}%   (BSDFs, shading, sampling, photon queries, idle \
             threads)",
            "the rest",
            "",
            other,
            100.0 * other / thread_time
        );
        if oversampled {
            let _ = writeln!(
                s,
                "  (the sampled times exceed the thread time, a busy machine's timing noise: the \
                 shares are of their sum)"
            );
        }
        let queries = self.kind(Kind::PhotonQuery);
        let _ = writeln!(
            s,
            "  {:<30} {:>10} {:>9.3} {:>6.1}%   (part of the two rows above: the queries with \
             their merges' BSDF and MIS work)",
            Kind::PhotonQuery.name(),
            queries.calls,
            queries.seconds,
            100.0 * queries.seconds / thread_time
        );
        let r = &self.replay;
        let mrays = |n: u64, t: f64| n as f64 / t.max(1e-9) / 1e6;
        let _ = writeln!(
            s,
            "\nrays: {} primary, {} bounce, {} shadow",
            self.rays.primary, self.rays.bounce, self.rays.shadow
        );
        let _ = writeln!(
            s,
            "replayed through Embree alone ({} threads):\n  primary packets {:>8.3} s {:>7.2} Mrays/s\n  closest hit     {:>8.3} s {:>7.2} Mrays/s\n  occlusion       {:>8.3} s {:>7.2} Mrays/s\n  traversal only  {:>8.3} s {:>7.2} Mrays/s",
            self.threads,
            r.primary_seconds,
            mrays(self.recorded[0], r.primary_seconds),
            r.closest_seconds,
            mrays(self.recorded[1], r.closest_seconds),
            r.occlusion_seconds,
            mrays(self.recorded[2], r.occlusion_seconds),
            r.seconds(),
            mrays(self.recorded.iter().sum(), r.seconds()),
        );
        let _ = writeln!(
            s,
            "render / traversal only = {:.2}x (the render at {:.2} Mrays/s)",
            wall / r.seconds().max(1e-9),
            mrays(self.rays.total(), wall)
        );
        if self.recorded != [self.rays.primary, self.rays.bounce, self.rays.shadow] {
            let _ = writeln!(
                s,
                "note: the recording run traced {:?} rays (primary, bounce, shadow), not the \
                 timed run's counts",
                self.recorded
            );
        }
        s
    }
}
