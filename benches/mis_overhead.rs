//! Claim measured here (Ray Tracing Gems ch. 31): OVCM's footprint-based MIS costs only
//! 0.3–3 % more time than the constant-cost ("fast") VCM weights, with the same memory per
//! light vertex; VCM*, which weighs merges by a photon-density grid, is shown beside it.
//!
//! For every bundled scene (big-mesh with 100k generated triangles) at 48², `max_depth` as the
//! scene says, on one thread: one full iteration (`Budget::Samples(1)`: light pass, photon map,
//! camera pass) of `vcm`, `ovcm` and `vcm-star` with the same seed, so the same light and view
//! sub-paths are sampled (the setup asserts the same primary and bounce ray counts) and only
//! the weights differ. A fourth id, `vcm-general` (`vcm --general-mis`: vcm's weights from the
//! general full-path evaluator, at linear cost), separates the cost of that evaluator, which
//! this renderer's OVCM and VCM* weights go through, from that of the footprints themselves. The integrator is built once per algorithm, outside the timing, so the
//! times are the steady-state cost of an iteration (VCM*'s density grid is allocated once per
//! render, not per iteration). One Criterion group per scene, one id per algorithm.
//!
//! Criterion runs the three one after another; on a shared machine a load change between them
//! moves the ratio. So after the groups the bench also prints, per scene, the ratios of the
//! median and of the minimum times of interleaved runs (vcm, ovcm, vcm-star, vcm-general, vcm,
//! …): the numbers to quote (the minimum is the least disturbed by other load).
//! `scripts/bench-overhead.sh` gives the same ratios in callgrind instructions (repeatable).
//!
//! Memory: every algorithm stores the same `LightVertex` record per light vertex (OVCM's
//! footprints are computed from densities VCM already stores); the bench prints its size and
//! `memory::estimate` per algorithm, where VCM* adds its density grid (4 bytes per cell).
//!
//! Run: `cargo bench --bench mis_overhead` (a few minutes); `-- --quick` for a smoke run;
//! `OVCM_MIS_ROUNDS=N` sets the interleaved rounds (default 30).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ovcm::embree::Device;
use ovcm::integrator::vcm::LightVertex;
use ovcm::integrator::{self, Algorithm, Integrator, RayCounts};
use ovcm::memory;
use ovcm::render::{self, Budget, RenderSettings};
use ovcm::scene::Scene;
use std::time::{Duration, Instant};

mod common;

const SCENES: [&str; 5] = ["cornell-box", "veach-bidir", "pool", "glossy", "big-mesh"];
/// (name, algorithm, `general_mis`): the three, and vcm weighed by the general full-path
/// evaluator (the same weights as vcm at linear cost), which OVCM and VCM* also use.
const VARIANTS: [(&str, Algorithm, bool); 4] = [
    ("vcm", Algorithm::Vcm, false),
    ("ovcm", Algorithm::Ovcm, false),
    ("vcm-star", Algorithm::VcmStar, false),
    ("vcm-general", Algorithm::Vcm, true),
];
const SIZE: u32 = 48;
const SEED: u64 = 7;

fn settings(device: &Device, scene: &Scene, algorithm: Algorithm, general: bool) -> RenderSettings {
    RenderSettings {
        general_mis: general,
        max_depth: scene.max_depth,
        seed: SEED,
        packet_width: device.preferred_packet_width(),
        ..RenderSettings::new(algorithm, SIZE, SIZE, Budget::Samples(1))
    }
}

/// One iteration of `integrator`; its ray counts.
fn iteration(scene: &Scene, settings: &RenderSettings, integrator: &dyn Integrator) -> RayCounts {
    render::render_with(scene, settings, integrator, &|_| {}).rays
}

struct Prepared {
    name: &'static str,
    settings: RenderSettings,
    integrator: Box<dyn Integrator>,
}

fn prepare(device: &Device, scene: &Scene, pool: &rayon::ThreadPool) -> Vec<Prepared> {
    let prepared: Vec<Prepared> = VARIANTS
        .iter()
        .map(|&(name, algorithm, general)| {
            let settings = settings(device, scene, algorithm, general);
            integrator::check(&settings).unwrap_or_else(|e| {
                panic!("{}: {algorithm} would fall back to vcm: {e}", scene.name)
            });
            let integrator = integrator::build(&settings, scene);
            Prepared { name, settings, integrator }
        })
        .collect();
    // Same seed, same sub-paths: the weights do not change what is traced.
    let rays: Vec<RayCounts> = prepared
        .iter()
        .map(|p| pool.install(|| iteration(scene, &p.settings, p.integrator.as_ref())))
        .collect();
    for (p, r) in prepared.iter().zip(&rays) {
        assert_eq!(
            (r.primary, r.bounce),
            (rays[0].primary, rays[0].bounce),
            "{}: {} traces other sub-paths than vcm",
            scene.name,
            p.name
        );
    }
    // Memory: the estimate's total per algorithm, and the parts vcm does not have.
    let estimates: Vec<memory::MemoryEstimate> = prepared
        .iter()
        .map(|p| memory::estimate(&p.settings, scene.triangle_count(), false))
        .collect();
    let memory: Vec<String> = prepared
        .iter()
        .zip(&estimates)
        .map(|(p, e)| {
            let extra: Vec<String> = e
                .parts
                .iter()
                .filter(|part| !estimates[0].parts.contains(part))
                .map(|&(name, bytes)| format!("{name} {}", memory::Bytes(bytes)))
                .collect();
            let extra =
                if extra.is_empty() { String::new() } else { format!(" (+ {})", extra.join(", ")) };
            format!("{} {}{extra}", p.name, memory::Bytes(e.total()))
        })
        .collect();
    eprintln!(
        "{} {SIZE}², max depth {}: rays/iteration {} (shadow rays vcm/ovcm/vcm-star/vcm-general: {}); \
         LightVertex {} bytes, the same record for all; memory estimate: {}",
        scene.name,
        scene.max_depth,
        rays[0].total(),
        rays.iter().map(|r| r.shadow.to_string()).collect::<Vec<_>>().join("/"),
        std::mem::size_of::<LightVertex>(),
        memory.join(", ")
    );
    prepared
}

fn one_thread() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool")
}

fn mis_overhead(c: &mut Criterion) {
    let device = Device::new().expect("Embree device");
    let pool = one_thread();
    for name in SCENES {
        let scene = common::load(&device, name);
        let prepared = prepare(&device, &scene, &pool);
        let mut group = c.benchmark_group(format!("iteration {name} {SIZE}², 1 thread"));
        group.sample_size(10);
        group.warm_up_time(Duration::from_millis(500));
        group.measurement_time(Duration::from_secs(3));
        group.throughput(Throughput::Elements(u64::from(SIZE * SIZE)));
        for p in &prepared {
            group.bench_function(BenchmarkId::from_parameter(p.name), |b| {
                b.iter(|| pool.install(|| iteration(&scene, &p.settings, p.integrator.as_ref())))
            });
        }
        group.finish();
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A table row: the scene, vcm's time and the ratios, from one statistic per variant.
fn row(name: &str, t: &[f64]) -> String {
    format!(
        "| {name} | {:.2} ms | {:.3} | {:.3} | {:.3} | {:.3} |",
        t[0] * 1e3,
        t[1] / t[0],
        t[2] / t[0],
        t[3] / t[0],
        t[1] / t[3]
    )
}

/// Interleaved runs; prints the ratios of the median and of the minimum times to vcm's.
fn interleaved_ratios(_: &mut Criterion) {
    let rounds: usize =
        std::env::var("OVCM_MIS_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(30).max(1);
    let device = Device::new().expect("Embree device");
    let pool = one_thread();
    let (mut medians, mut minima) = (Vec::new(), Vec::new());
    for name in SCENES {
        let scene = common::load(&device, name);
        let prepared = prepare(&device, &scene, &pool);
        let mut times = vec![Vec::with_capacity(rounds); prepared.len()];
        pool.install(|| {
            for _ in 0..rounds {
                for (p, t) in prepared.iter().zip(&mut times) {
                    let start = Instant::now();
                    std::hint::black_box(iteration(&scene, &p.settings, p.integrator.as_ref()));
                    t.push(start.elapsed().as_secs_f64());
                }
            }
        });
        let median_t: Vec<f64> = times.iter_mut().map(|t| median(t)).collect();
        let min_t: Vec<f64> =
            times.iter().map(|t| t.iter().copied().fold(f64::MAX, f64::min)).collect();
        medians.push(row(name, &median_t));
        minima.push(row(name, &min_t));
    }
    for (what, lines) in [("median", medians), ("minimum (best)", minima)] {
        println!("\ninterleaved, {what} of {rounds} rounds, {SIZE}², 1 thread:");
        println!(
            "| scene | vcm iteration | ovcm/vcm | vcm-star/vcm | vcm-general/vcm | \
             ovcm/vcm-general |"
        );
        println!("|---|---|---|---|---|---|");
        for l in lines {
            println!("{l}");
        }
    }
    println!(
        "(the chapter's claim: ovcm/vcm within 1.003–1.03; ovcm/vcm-general is OVCM's cost \
         over the same evaluator; the memory per light vertex is the same, see the LightVertex \
         lines above)"
    );
}

criterion_group!(benches, mis_overhead, interleaved_ratios);
criterion_main!(benches);
