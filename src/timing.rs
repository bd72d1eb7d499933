//! The profiling hooks: what `ovcm profile` ([`crate::profile`]) measures, called from the
//! code it measures (traversal, MIS weights, photon queries, the render's phases).
//!
//! Timing every call would distort what it measures (an `Instant` pair costs about as much as
//! a BSDF evaluation), so the work is *sampled*: each thread times one call in
//! [`SAMPLE_EVERY`] of each kind and counts all of them; a kind's time is its call count times
//! the mean of its timed calls, each less what timing it adds (calibrated once, by `timer_cost`).
//! Phases (light pass, photon-map build, camera pass, film) are few and long, so they are
//! timed whole. Switched off, each hook costs one relaxed atomic load and a branch (a ray's
//! timing and recording share one: [`trace`]; callgrind: 2 instructions per ray); hooks sit
//! only on calls that cost far more than that (traversal, MIS weights, photon queries) — BSDF
//! calls are too cheap and too many, and fall into "the rest". A recording run instead keeps
//! every ray traced, for the profile's replay through Embree alone.
//!
//! The clock is the wall clock, and on a shared machine a thread spends much of its wall time
//! off the CPU (at load 7 on 2 cores a 1-thread render ran 0.16 s of its 0.45 s): a timed call
//! the scheduler interrupts takes milliseconds instead of the 0.05–65 µs of every timed call
//! measured, and counted 32 times it alone doubled its kind's estimate. So a timed call longer
//! than [`PREEMPTED`] is left out (and counted: [`Estimate::dropped`]), and the shares are of
//! the threads' time *on the CPU* ([`Timings::cpu_seconds`], from the kernel's per-thread
//! accounting), which is also what a sampling profiler such as `perf record` divides by.

use crate::embree::Ray;
use std::cell::RefCell;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One call in this many of each kind is timed.
pub const SAMPLE_EVERY: u32 = 32;

/// A timed call longer than this is taken for one the scheduler interrupted and left out of
/// its kind's mean: 3× the longest uninterrupted call measured (65 µs, a primary packet and a
/// photon query on smallvcm-1 at 128²), and a fraction of the scheduler's time slices (the
/// interrupted calls measured took 2.8–2.9 ms).
pub const PREEMPTED: Duration = Duration::from_micros(200);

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

/// What the hooks do: nothing ([`OFF`]), time ([`TIMING`]) or record rays ([`RECORDING`]).
static MODE: AtomicU8 = AtomicU8::new(OFF);
const OFF: u8 = 0;
const TIMING: u8 = 1;
const RECORDING: u8 = 2;

fn mode() -> u8 {
    MODE.load(Ordering::Relaxed)
}

#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    calls: u64,
    /// What the calls processed, where counted ([`count_items`]): photons per build.
    items: u64,
    timed_calls: u64,
    timed: Duration,
    /// Timed calls longer than [`PREEMPTED`], left out.
    dropped: u64,
}

#[derive(Default)]
struct Local {
    tallies: [Tally; KINDS],
    rays: RecordedRays,
    /// The thread's CPU time when the run started, then (at [`stop`]) what it spent since.
    cpu: Option<Duration>,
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
///
/// Always inlined, with the timed path out of line and cold: the hook then adds only the
/// mode's load and a branch to its caller, and leaves a wrapped call small enough to inline
/// where it is called (with the timing inlined, the wrapped MIS weights kept a full frame and
/// stayed out-of-line calls).
#[inline(always)]
pub fn time<R>(kind: Kind, f: impl FnOnce() -> R) -> R {
    if mode() != TIMING {
        return f();
    }
    timed(kind, f)
}

/// Traces a single ray with `f`: [`time`]s it as `kind` ([`Kind::ClosestHit`] or
/// [`Kind::Occlusion`]) if timing, records it if recording; one atomic load when off.
#[inline(always)]
pub fn trace<R>(kind: Kind, ray: &Ray, f: impl FnOnce() -> R) -> R {
    let mode = mode();
    if mode == OFF {
        return f();
    }
    profiled_trace(mode, kind, ray, f)
}

/// [`trace`] once profiling is known to be on: out of line, as for [`timed`].
#[cold]
#[inline(never)]
fn profiled_trace<R>(mode: u8, kind: Kind, ray: &Ray, f: impl FnOnce() -> R) -> R {
    if mode == TIMING {
        return timed(kind, f);
    }
    record(ray, kind == Kind::Occlusion);
    f()
}

/// [`time`] once timing is known to be on.
#[cold]
#[inline(never)]
fn timed<R>(kind: Kind, f: impl FnOnce() -> R) -> R {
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
        if elapsed > PREEMPTED && !kind.is_phase() {
            tally.dropped += 1;
        } else {
            tally.timed_calls += 1;
            tally.timed += elapsed;
        }
    });
    out
}

/// What timing a call adds to its measured time, subtracted from every timed call; measured
/// once. More than the clock's own cost (an empty pair of reads, 18 ns on the 2-core Xeon):
/// the reads are ordered (`lfence; rdtsc`), so a timed call is measured from start to finish,
/// whereas untimed, its tail overlaps the independent code after it, and only what it adds
/// to the thread's time is its cost (what a sampling profiler sees). Calibrated on chains of
/// dependent multiply-adds half a ray query long: the mean timed chain, one in two, against
/// the time per chain of untimed ones (76 against 48 ns: 29 ns), the best of a few rounds, as
/// an interrupted round only gets longer.
fn timer_cost() -> Duration {
    static COST: std::sync::OnceLock<Duration> = std::sync::OnceLock::new();
    *COST.get_or_init(|| {
        const N: u32 = 256;
        let chain = |seed: u64| {
            let mut x = std::hint::black_box(seed);
            for i in 0..64 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(std::hint::black_box(i));
            }
            x
        };
        let (mut untimed, mut timed) = (Duration::MAX, Duration::MAX);
        for _ in 0..20 {
            let start = Instant::now();
            let mut x = 0;
            for i in 0..2 * N {
                x ^= chain(u64::from(i));
            }
            std::hint::black_box(x);
            untimed = untimed.min(start.elapsed() / (2 * N));
            let mut total = Duration::ZERO;
            for i in 0..N {
                x ^= chain(u64::from(i));
                let start = Instant::now();
                x ^= std::hint::black_box(chain(u64::from(i)));
                total += start.elapsed();
            }
            std::hint::black_box(x);
            timed = timed.min(total / N);
        }
        timed.saturating_sub(untimed)
    })
}

/// The calling thread's CPU time so far, from the kernel's scheduler statistics (Linux;
/// `None` elsewhere). The kernel brings a running thread's figure up to date only at its
/// scheduling events, up to a tick (1–4 ms) late; yielding first is such an event.
fn thread_cpu_time() -> Option<Duration> {
    std::thread::yield_now();
    let stat = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns = stat.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

/// Adds `n` processed items (e.g. the photons of a build) to `kind`'s tally, if timing.
#[inline]
pub fn count_items(kind: Kind, n: u64) {
    if mode() == TIMING {
        LOCAL.with(|l| l.borrow_mut().tallies[kind as usize].items += n);
    }
}

/// Records a single ray traced for a closest hit (`occlusion == false`) or a shadow query.
fn record(ray: &Ray, occlusion: bool) {
    LOCAL.with(|l| {
        let rays = &mut l.borrow_mut().rays;
        if occlusion {
            rays.occlusion.push(*ray)
        } else {
            rays.closest.push(*ray)
        }
    });
}

/// Records one packet of primary rays (its valid lanes), if a recording run is on.
#[inline]
pub fn record_primary(rays: &[Ray]) {
    if mode() == RECORDING {
        LOCAL.with(|l| l.borrow_mut().rays.primary.extend_from_slice(rays));
    }
}

/// Starts timing (`record == false`) or recording, clearing what earlier runs left.
pub fn start(record: bool) {
    let reset = || {
        let cpu = thread_cpu_time();
        LOCAL.with(|l| *l.borrow_mut() = Local { cpu, ..Local::default() })
    };
    rayon::broadcast(|_| reset());
    reset();
    if let Ok(mut c) = COLLECTED.lock() {
        c.clear();
    }
    timer_cost();
    MODE.store(if record { RECORDING } else { TIMING }, Ordering::SeqCst);
}

/// Stops and gathers every thread's results (call it in the pool that rendered).
fn stop() -> Vec<Local> {
    MODE.store(OFF, Ordering::SeqCst);
    let gather = || {
        let mut local = LOCAL.with(|l| std::mem::take(&mut *l.borrow_mut()));
        local.cpu = local.cpu.zip(thread_cpu_time()).map(|(start, now)| now.saturating_sub(start));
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
    /// Timed calls left out as interrupted (longer than [`PREEMPTED`]).
    pub dropped: u64,
}

/// What a timing run measured.
#[derive(Debug, Clone, Default)]
pub struct Timings {
    /// The estimate per kind, in [`Kind`] order.
    pub kinds: Vec<(Kind, Estimate)>,
    /// The time the run's threads spent on the CPU, summed (`None` where the system does not
    /// say).
    pub cpu_seconds: Option<f64>,
}

/// Stops timing and returns what it measured.
pub fn finish_timing() -> Timings {
    let locals = stop();
    // A thread gathered twice (the calling thread, when it is in the pool) has no second figure.
    let cpu: Vec<f64> = locals.iter().filter_map(|l| l.cpu.map(|d| d.as_secs_f64())).collect();
    let cpu_seconds = (!cpu.is_empty()).then(|| cpu.iter().sum());
    let all = Kind::PHASES.iter().chain(Kind::WORK.iter()).copied();
    let kinds = all
        .map(|kind| {
            let mut total = Tally::default();
            for l in &locals {
                let t = l.tallies[kind as usize];
                total.calls += t.calls;
                total.items += t.items;
                total.timed_calls += t.timed_calls;
                total.timed += t.timed;
                total.dropped += t.dropped;
            }
            let mean = if total.timed_calls > 0 {
                total.timed.as_secs_f64() / total.timed_calls as f64
            } else {
                0.0
            };
            let seconds = mean * total.calls as f64;
            let (calls, items, dropped) = (total.calls, total.items, total.dropped);
            (kind, Estimate { calls, items, seconds, dropped })
        })
        .collect();
    Timings { kinds, cpu_seconds }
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
