//! Memory: an estimate of what a render will allocate, what the machine has available, and the
//! check that refuses a render that cannot fit before it starts (rather than being killed by
//! the kernel hours later).
//!
//! The estimate is an upper bound on the large buffers: the film, the per-iteration buffers of
//! the render loop, the light sub-path vertices of the bidirectional algorithms (assumed to
//! reach the maximum depth: light paths × max depth vertices, in one store; the split and
//! general evaluators keep each vertex's MIS densities beside it), light tracing's splat
//! records, the photon map (references into that store), and the scene's acceleration
//! structure. Small, fixed allocations are
//! ignored.

use crate::integrator;
use crate::integrator::vcm::{LightPathInfo, LightVertex, SubPathDensities, Weighting};
use crate::settings::RenderSettings;
use crate::spectrum::Rgb;
use glam::DVec3;
use std::fmt;
use std::mem::size_of;
use thiserror::Error;

/// Bytes of the film per pixel: sums, splat sums and sums of squares (`f64` RGB) and a count.
const FILM_PER_PIXEL: u64 = 3 * size_of::<DVec3>() as u64 + size_of::<u64>() as u64;
/// The render loop's per-iteration estimates and tile results, `f32` RGB each.
const LOOP_PER_PIXEL: u64 = 2 * size_of::<Rgb>() as u64;
/// Writing the output: the mean image, the PNG's bytes and the EXR encoder's blocks.
const OUTPUT_PER_PIXEL: u64 = 2 * size_of::<Rgb>() as u64 + 3;
/// With sum layers: nine `f32` high/low pairs and a `u32` count per pixel.
const SUM_LAYERS_PER_PIXEL: u64 = 19 * 4;
/// The photon map per photon besides the photon itself (in the build input and in tree
/// order, `Weighting::photon_bytes`): the kd-tree's node (position and split axis, 16 bytes)
/// and its build scratch (the axis, 1 byte).
const KD_TREE_PER_PHOTON: u64 = 16 + 1;
/// A light-tracing splat recorded by a chunk: pixel index and value.
const SPLAT_RECORD: u64 = (size_of::<u32>() + size_of::<Rgb>()) as u64;
/// Embree's BVH and the per-triangle light records, per triangle (a generous average).
const SCENE_PER_TRIANGLE: u64 = 128;

/// What a render is estimated to need, by part.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MemoryEstimate {
    pub parts: Vec<(&'static str, u64)>,
}

impl MemoryEstimate {
    pub fn total(&self) -> u64 {
        self.parts.iter().map(|&(_, b)| b).fold(0u64, u64::saturating_add)
    }
}

impl fmt::Display for MemoryEstimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", Bytes(self.total()))?;
        let parts: Vec<String> = self
            .parts
            .iter()
            .filter(|&&(_, b)| b > 0)
            .map(|&(name, b)| format!("{name} {}", Bytes(b)))
            .collect();
        if !parts.is_empty() {
            write!(f, " ({})", parts.join(", "))?;
        }
        Ok(())
    }
}

/// Bytes per stored light vertex: the record, and with an evaluator that walks sub-paths
/// (the algorithm's row, `--general-mis`) the MIS densities kept beside it.
fn light_vertex_bytes(weighting: &Weighting) -> u64 {
    let densities = weighting.evaluator.walks_sub_paths();
    (size_of::<LightVertex>() + if densities { size_of::<SubPathDensities>() } else { 0 }) as u64
}

/// The memory a render with `settings` of a scene with `triangles` triangles needs;
/// `sum_layers`: the EXR also gets the sum layers of a slice.
pub fn estimate(settings: &RenderSettings, triangles: usize, sum_layers: bool) -> MemoryEstimate {
    let pixels = u64::from(settings.width) * u64::from(settings.height);
    let per_pixel = |bytes: u64| pixels.saturating_mul(bytes);
    let mut parts = vec![
        ("film", per_pixel(FILM_PER_PIXEL)),
        ("render buffers", per_pixel(LOOP_PER_PIXEL)),
        ("output", per_pixel(OUTPUT_PER_PIXEL + if sum_layers { SUM_LAYERS_PER_PIXEL } else { 0 })),
        ("scene", (triangles as u64).saturating_mul(SCENE_PER_TRIANGLE)),
    ];
    let weighting = integrator::weighting(settings);
    if let Some(mode) = settings.algorithm.engine_mode() {
        let paths = settings.heuristics.light_paths.map_or(pixels, |n| n as u64);
        let count = paths.saturating_mul(u64::from(settings.max_depth));
        // Light tracing splats each light sub-path as it is traced and keeps none.
        if !mode.light_traces_only() {
            parts.push(("light vertices", count.saturating_mul(light_vertex_bytes(&weighting))));
            parts.push(("light paths", paths.saturating_mul(size_of::<LightPathInfo>() as u64)));
        }
        if mode.light_traces_only() || mode.connects() {
            // Splat records (at most one per vertex) and the splat image.
            let records = count.saturating_mul(SPLAT_RECORD);
            parts.push(("splats", records.saturating_add(per_pixel(size_of::<Rgb>() as u64))));
        }
        if mode.merges() {
            let per_photon = 2 * weighting.photon_bytes() as u64 + KD_TREE_PER_PHOTON;
            parts.push(("photon map", count.saturating_mul(per_photon)));
            let records = weighting.merge_record_bytes(settings.max_depth);
            if records > 0 {
                parts.push(("merge records", paths.saturating_mul(records)));
            }
        }
    }
    if let Some(cells) = weighting.rule.density_cells() {
        // VCM*'s photon density: a table of `density_cells` u32 counters.
        let cells = cells as u64;
        parts.push(("photon density", cells.saturating_mul(size_of::<u32>() as u64)));
    }
    MemoryEstimate { parts }
}

/// Memory the process may still allocate, and where that number comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Available {
    pub bytes: u64,
    pub source: String,
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
pub fn parse_meminfo(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line["MemAvailable:".len()..].split_whitespace();
    let value: u64 = words.next()?.parse().ok()?;
    match words.next() {
        Some("kB") | None => value.checked_mul(1024),
        Some(_) => None,
    }
}

/// The tightest cgroup (v2) limit of this process: `memory.max − memory.current` of its cgroup
/// and every ancestor that has a limit (containers, Slurm jobs with cgroup confinement).
fn cgroup_headroom() -> Option<(u64, String)> {
    let cgroups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = cgroups.lines().find_map(|l| l.strip_prefix("0::"))?;
    let mut dir = std::path::PathBuf::from("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let mut best: Option<(u64, String)> = None;
    loop {
        let read = |name: &str| std::fs::read_to_string(dir.join(name)).ok();
        if let (Some(max), Some(current)) = (read("memory.max"), read("memory.current")) {
            if let (Ok(max), Ok(current)) =
                (max.trim().parse::<u64>(), current.trim().parse::<u64>())
            {
                let headroom = max.saturating_sub(current);
                if !matches!(&best, Some((b, _)) if *b <= headroom) {
                    best = Some((headroom, format!("the cgroup limit in {}", dir.display())));
                }
            }
        }
        if dir == std::path::Path::new("/sys/fs/cgroup") || !dir.pop() {
            break;
        }
    }
    best
}

/// What the machine has available: `MemAvailable` from `/proc/meminfo`, or less if a cgroup
/// limit is tighter. `None` where neither can be read (not Linux).
pub fn available() -> Option<Available> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| parse_meminfo(&t));
    let mut best =
        meminfo.map(|bytes| Available { bytes, source: "MemAvailable in /proc/meminfo".into() });
    if let Some((bytes, source)) = cgroup_headroom() {
        if !matches!(&best, Some(b) if b.bytes <= bytes) {
            best = Some(Available { bytes, source });
        }
    }
    best
}

/// A size [`parse_size`] cannot read.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{text:?}{kind}")]
pub struct SizeError {
    pub text: String,
    pub kind: SizeProblem,
}

/// What is wrong with a [`SizeError`]'s text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum SizeProblem {
    #[error(" is negative: give a size such as 8G")]
    Negative,
    #[error(": unknown unit (use K, M, G or T)")]
    UnknownUnit,
    #[error(" is not a size")]
    NotANumber,
    #[error(" is not a usable size")]
    Unusable,
}

/// A render refused by [`check`]: it needs more memory than there is.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error(
    "this render needs about {needed}, but only {} is available ({source_name}); lower the \
     resolution, --light-paths or --max-depth{}",
    Bytes(*.available),
    if *.limit_given { ", or raise --max-memory" } else { ", or override with --max-memory" }
)]
pub struct OutOfMemory {
    pub needed: MemoryEstimate,
    pub available: u64,
    /// Where `available` comes from (`--max-memory`, `/proc/meminfo`, a cgroup).
    pub source_name: String,
    /// `available` is the `--max-memory` limit.
    pub limit_given: bool,
}

/// Parses a size: bytes, or a number with a suffix K, M, G, T (powers of 1024; `KiB`, `MB`, …
/// are read the same way).
pub fn parse_size(text: &str) -> Result<u64, SizeError> {
    let t = text.trim();
    let error = |kind| SizeError { text: text.to_owned(), kind };
    if t.starts_with('-') {
        return Err(error(SizeProblem::Negative));
    }
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let shift = match unit.trim().to_ascii_uppercase().trim_end_matches("IB").trim_end_matches('B')
    {
        "" => 0,
        "K" => 10,
        "M" => 20,
        "G" => 30,
        "T" => 40,
        _ => return Err(error(SizeProblem::UnknownUnit)),
    };
    let value: f64 = number.parse().map_err(|_| error(SizeProblem::NotANumber))?;
    let bytes = value * (1u64 << shift) as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(error(SizeProblem::Unusable));
    }
    Ok(bytes as u64)
}

/// Bytes for people: `12.3 GiB`.
#[derive(Debug, Clone, Copy)]
pub struct Bytes(pub u64);

impl fmt::Display for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
        let mut value = self.0 as f64;
        let mut unit = 0;
        while value >= 1024.0 && unit + 1 < units.len() {
            value /= 1024.0;
            unit += 1;
        }
        if unit == 0 {
            write!(f, "{} B", self.0)
        } else {
            write!(f, "{value:.1} {}", units[unit])
        }
    }
}

/// Refuses an estimate above `limit` (`--max-memory`) or, without one, above what the machine
/// has available; the message says how much is needed, of what, and how much there is.
pub fn check(needed: &MemoryEstimate, limit: Option<u64>) -> Result<(), OutOfMemory> {
    let (bytes, source) = match limit {
        Some(bytes) => (bytes, "the limit given by --max-memory".to_owned()),
        None => match available() {
            Some(a) => (a.bytes, a.source),
            None => return Ok(()),
        },
    };
    if needed.total() <= bytes {
        return Ok(());
    }
    Err(OutOfMemory {
        needed: needed.clone(),
        available: bytes,
        source_name: source,
        limit_given: limit.is_some(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::{Algorithm, Budget};

    #[test]
    fn meminfo_and_sizes_parse() {
        let text = "MemTotal:       24000000 kB\nMemFree:  100 kB\nMemAvailable:   20000000 kB\n";
        assert_eq!(parse_meminfo(text), Some(20_000_000 * 1024));
        assert_eq!(parse_meminfo("MemTotal: 5 kB\n"), None);
        assert_eq!(parse_size("1234"), Ok(1234));
        assert_eq!(parse_size("2K"), Ok(2048));
        assert_eq!(parse_size("1.5G"), Ok(3 << 29));
        assert_eq!(parse_size("16GiB"), Ok(16 << 30));
        assert_eq!(parse_size("512 mb"), Ok(512 << 20));
        assert!(parse_size("lots").is_err());
        assert!(parse_size("3X").is_err());
        assert!(parse_size("0").is_err());
        assert!(parse_size("-1G").is_err());
        assert_eq!(Bytes(512).to_string(), "512 B");
        assert_eq!(Bytes(3 << 29).to_string(), "1.5 GiB");
    }

    #[test]
    fn estimate_scales_with_pixels_paths_and_depth() {
        let pt = RenderSettings::new(Algorithm::Pt, 1000, 1000, Budget::Samples(1));
        let e = estimate(&pt, 0, false);
        assert_eq!(e.total(), 1_000_000 * (FILM_PER_PIXEL + LOOP_PER_PIXEL + OUTPUT_PER_PIXEL));
        assert!(!e.parts.iter().any(|(n, _)| *n == "light vertices"));

        let mut vcm = RenderSettings { algorithm: Algorithm::Vcm, ..pt.clone() };
        vcm.max_depth = 10;
        let v = estimate(&vcm, 0, false);
        let part =
            |e: &MemoryEstimate, name: &str| e.parts.iter().find(|(n, _)| *n == name).unwrap().1;
        // The record sizes docs/results.md §6 states.
        assert_eq!((size_of::<LightVertex>(), size_of::<SubPathDensities>()), (88, 60));
        // One store of light vertices; the photon map holds references into it, each with
        // what a merge reads of its vertex (28 bytes) and its partial sums (12).
        assert_eq!(part(&v, "light vertices"), 1_000_000 * 10 * size_of::<LightVertex>() as u64);
        assert_eq!(part(&v, "photon map"), 1_000_000 * 10 * (2 * 48 + 17));
        // OVCM's split evaluator keeps each vertex's densities beside it; BPT builds no map.
        let ovcm = RenderSettings { algorithm: Algorithm::Ovcm, ..vcm.clone() };
        let densities = size_of::<LightVertex>() + size_of::<SubPathDensities>();
        let o = estimate(&ovcm, 0, false);
        assert_eq!(part(&o, "light vertices"), 10_000_000 * densities as u64);
        // Its photons carry what a merge reads (a reference, 28 bytes of the vertex and the
        // 48-byte light side); each vertex has one more light side in the chunk, and each
        // sub-path at most (10 − 1)(10 − 2)/2 = 36 predecessor records of 16 bytes.
        assert_eq!(part(&o, "photon map"), 10_000_000 * (2 * 84 + 17));
        assert_eq!(part(&o, "merge records"), 1_000_000 * (10 * 48 + 36 * 16));
        assert!(!v.parts.iter().any(|(n, _)| *n == "merge records"));
        let bpt = RenderSettings { algorithm: Algorithm::Bpt, ..vcm.clone() };
        assert!(!estimate(&bpt, 0, false).parts.iter().any(|(n, _)| *n == "photon map"));
        // Light tracing splats its sub-paths as it traces them and keeps no vertices;
        // the photon-mapping algorithms do not splat.
        let lt = RenderSettings { algorithm: Algorithm::Lt, ..vcm.clone() };
        let has = |s: &RenderSettings, name: &str| {
            estimate(s, 0, false).parts.iter().any(|(n, _)| *n == name)
        };
        assert!(!has(&lt, "light vertices") && has(&lt, "splats") && has(&vcm, "splats"));
        let ppm = RenderSettings { algorithm: Algorithm::Ppm, ..vcm.clone() };
        assert!(has(&ppm, "photon map") && !has(&ppm, "splats"));
        vcm.heuristics.light_paths = Some(1000);
        assert!(estimate(&vcm, 0, false).total() < v.total() / 10);
        assert!(estimate(&pt, 0, true).total() > e.total());
        assert_eq!(estimate(&pt, 10, false).total(), e.total() + 10 * SCENE_PER_TRIANGLE);
        let mut star = RenderSettings { algorithm: Algorithm::VcmStar, ..vcm.clone() };
        star.heuristics.density_cells = 1 << 20;
        let density =
            estimate(&star, 0, false).parts.into_iter().find(|(n, _)| *n == "photon density");
        assert_eq!(density, Some(("photon density", 4 << 20)));

        let msg = check(&v, Some(1 << 30)).unwrap_err().to_string();
        assert!(msg.contains("needs about") && msg.contains("1.0 GiB"), "{msg}");
        assert!(msg.contains("light vertices") && msg.contains("--max-memory"), "{msg}");
        check(&e, Some(1 << 40)).unwrap();
        // Absurd sizes saturate instead of overflowing.
        let mut huge = vcm;
        huge.heuristics.light_paths = Some(usize::MAX);
        assert_eq!(estimate(&huge, usize::MAX, true).total(), u64::MAX);
    }
}
