//! What a render is asked to do besides the scene: the algorithm, the budget, the resolution,
//! the path length, the seed and the bidirectional heuristics' parameters, with their
//! defaults. A plain record below the integrators, the render loop and the memory estimate,
//! which all read it; `render`, `experiment` and `profile` build it the same way
//! ([`RenderSettings::for_run`]).

pub use crate::algorithm::Algorithm;
use crate::footprint;
use std::time::Duration;
use thiserror::Error;

/// Default initial merging radius, relative to the scene's bounding-sphere radius.
pub const DEFAULT_RADIUS_FACTOR: f32 = 0.003;
/// Default radius reduction exponent α of r_i = r0 (i + 1)^((α − 1)/2).
pub const DEFAULT_RADIUS_ALPHA: f32 = 0.75;

/// When to stop rendering.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Budget {
    /// Exactly this many samples (iterations) per pixel.
    Samples(u32),
    /// Iterations until this much wall time has passed (at least one).
    Time(Duration),
}

/// Largest image side a render accepts.
pub const MAX_RESOLUTION: u32 = 1 << 14;

/// A resolution a render refuses ([`resolution`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error(
    "resolution {width}x{height} (--width/--height, else the scene's) is impossible: each side \
     must be 1 … {MAX_RESOLUTION}"
)]
pub struct ResolutionError {
    pub width: u32,
    pub height: u32,
}

/// The resolution of a render asked for `width` × `height` of a scene whose own is `scene`:
/// both given, both used; one given, the other keeps the scene's aspect ratio; none, the
/// scene's. Each side must be 1..=[`MAX_RESOLUTION`].
pub fn resolution(
    width: Option<u32>,
    height: Option<u32>,
    scene: (u32, u32),
) -> Result<(u32, u32), ResolutionError> {
    let (sw, sh) = (scene.0.max(1), scene.1.max(1));
    let (w, h) = match (width, height) {
        (Some(w), Some(h)) => (w, h),
        (Some(w), None) => (w, ((w as u64 * sh as u64) / sw as u64).max(1) as u32),
        (None, Some(h)) => (((h as u64 * sw as u64) / sh as u64).max(1) as u32, h),
        (None, None) => (sw, sh),
    };
    if w == 0 || h == 0 || w > MAX_RESOLUTION || h > MAX_RESOLUTION {
        return Err(ResolutionError { width: w, height: h });
    }
    Ok((w, h))
}

/// Everything a render needs besides the scene. Serialised (`serde`) as the record of what
/// made an image: checkpoints and slices are combined only when these agree, except for the
/// fields that do not change the image ([`crate::identity::NOT_IMAGE_SETTINGS`]).
#[derive(Debug, Clone, serde::Serialize)]
pub struct RenderSettings {
    pub algorithm: Algorithm,
    pub budget: Budget,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    pub seed: u64,
    /// Packet width for primary rays: one of [`PACKET_WIDTHS`]
    /// (`Device::preferred_packet_width`; [`check_packet_width`]).
    pub packet_width: usize,
    /// The bidirectional algorithms' parameters. Flattened: an image's identity (EXR
    /// metadata `ovcm.settings.NAME`, checkpoints, slices) names them as settings of their
    /// own, as it did before they were grouped, so that older files still resume and merge.
    #[serde(flatten)]
    pub heuristics: Heuristics,
    /// Weigh with the general full-path evaluator on assembled paths: `vcm`/`bpt` instead of
    /// the constant-cost partial sums, `ovcm` instead of its split evaluator (the same weights
    /// at a higher cost: the reference both are tested against, and a baseline for OVCM's).
    pub general_mis: bool,
    /// Keep only the connection technique with (s view, t light) vertices.
    pub technique: Option<(u32, u32)>,
    /// Keep only paths of exactly this many segments (every algorithm): images of one path
    /// length, which path tracing and the bidirectional family must agree on.
    pub path_length: Option<u32>,
    /// Trace connection shadow rays as Embree packets (the same image).
    pub connection_packets: bool,
}

/// The packet widths of primary rays the render loop is compiled for.
pub const PACKET_WIDTHS: [usize; 3] = [4, 8, 16];

/// A packet width the render loop has no code for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("packet width {0} is not one the renderer traces: 4, 8 or 16")]
pub struct PacketWidthError(pub usize);

/// `width`, if it is one of [`PACKET_WIDTHS`].
pub fn check_packet_width(width: usize) -> Result<usize, PacketWidthError> {
    if PACKET_WIDTHS.contains(&width) {
        Ok(width)
    } else {
        Err(PacketWidthError(width))
    }
}

/// Light sub-paths an iteration: `light_paths` if given (`--light-paths`), else one per pixel
/// of an image of `pixels` pixels (nΦ of the merges' reuse), at least 1.
pub fn light_path_count(light_paths: Option<usize>, pixels: usize) -> usize {
    light_paths.unwrap_or(pixels).max(1)
}

impl RenderSettings {
    /// tan θ of the correlation heuristics' cone ([`Heuristics::corr_angle`]).
    pub fn corr_tan_angle(&self) -> f32 {
        self.heuristics.corr_angle.to_radians().tan()
    }

    /// Defaults for everything but the algorithm, resolution and budget.
    pub fn new(algorithm: Algorithm, width: u32, height: u32, budget: Budget) -> RenderSettings {
        RenderSettings {
            algorithm,
            budget,
            width,
            height,
            max_depth: 10,
            seed: 1,
            packet_width: 8,
            heuristics: Heuristics::default(),
            general_mis: false,
            technique: None,
            path_length: None,
            connection_packets: false,
        }
    }
}

/// The bidirectional algorithms' parameters a user tunes, kept together so that `render`,
/// `experiment` and `profile` take the same (and their records report the same).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Heuristics {
    /// Light sub-paths per iteration for the bidirectional algorithms (`None`: one per pixel).
    pub light_paths: Option<usize>,
    /// Initial merging radius, relative to the scene's bounding-sphere radius.
    pub radius: f32,
    /// Radius reduction exponent α: r_i = r0 (i + 1)^((α − 1)/2).
    pub radius_alpha: f32,
    /// OVCM's exponent c of Eq. 10 (0: Eq. 4).
    pub ovcm_c: f32,
    /// OVCM's ϵ of Eq. 5.
    pub ovcm_epsilon: f32,
    /// OVCM's δ: the bands where its reuse factor counts nΦ or 1 exactly
    /// (`footprint::BandedReuse`; 0: Eq. 10 everywhere).
    pub ovcm_delta: f32,
    /// OVCM's footprint window: each footprint restarted `ovcm_window` non-delta events
    /// before the vertex it is read at (0: the exact footprints of Eqs. 5–7;
    /// `FullPath::windowed_ovcm_reuse`). Weighed by the full-path evaluator.
    pub ovcm_window: u32,
    /// VCM*: counters in the photon-density grid (4 bytes each): its memory bound.
    pub density_cells: usize,
    /// vcm-corr, ovcm-corr: half-angle θ in degrees of the cone around the primary ray whose
    /// footprint is the correlation-aware heuristic's acceptance disc (`mis::correlation`).
    pub corr_angle: f32,
}

impl Default for Heuristics {
    fn default() -> Heuristics {
        Heuristics {
            light_paths: None,
            radius: DEFAULT_RADIUS_FACTOR,
            radius_alpha: DEFAULT_RADIUS_ALPHA,
            ovcm_c: footprint::DEFAULT_EXPONENT,
            ovcm_epsilon: footprint::DEFAULT_EPSILON,
            ovcm_delta: footprint::DEFAULT_DELTA,
            ovcm_window: 0,
            density_cells: 1 << 20,
            corr_angle: crate::mis::correlation::DEFAULT_ANGLE_DEGREES,
        }
    }
}

/// What every command (`render`, `experiment`, `profile`) takes the same way: `--max-depth`
/// (else the scene's), `--seed` and the bidirectional heuristics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    pub max_depth: Option<u32>,
    pub seed: u64,
    pub heuristics: Heuristics,
}

impl Default for RunOptions {
    /// Those of [`RenderSettings::new`] (the scene's max depth).
    fn default() -> RunOptions {
        let s = RenderSettings::new(Algorithm::Vcm, 1, 1, Budget::Samples(1));
        RunOptions { max_depth: None, seed: s.seed, heuristics: s.heuristics }
    }
}

impl RenderSettings {
    /// The settings of a run of `algorithm` at `width` × `height` for `budget`: the one place
    /// `render`, `experiment` and `profile` assemble them. The path length is `run`'s, else
    /// `scene_max_depth` (the scene's); `packet_width` is the device's
    /// ([`crate::embree::Device::preferred_packet_width`]), refused if the render loop has no
    /// code for it. What only one command sets (`--general-mis`, `--technique`, …) keeps
    /// [`RenderSettings::new`]'s default, for the caller to change.
    pub fn for_run(
        algorithm: Algorithm,
        (width, height): (u32, u32),
        budget: Budget,
        run: &RunOptions,
        scene_max_depth: u32,
        packet_width: usize,
    ) -> Result<RenderSettings, PacketWidthError> {
        let mut settings = RenderSettings::new(algorithm, width, height, budget);
        settings.max_depth = run.max_depth.unwrap_or(scene_max_depth);
        settings.seed = run.seed;
        settings.packet_width = check_packet_width(packet_width)?;
        settings.heuristics = run.heuristics;
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn for_run_takes_the_scene_depth_unless_given() {
        let mut run = RunOptions { seed: 7, ..RunOptions::default() };
        run.heuristics.radius = 0.01;
        let for_run = |run: &RunOptions, packet_width| {
            RenderSettings::for_run(
                Algorithm::Ovcm,
                (4, 2),
                Budget::Samples(3),
                run,
                5,
                packet_width,
            )
        };
        let s = for_run(&run, 16).unwrap();
        assert_eq!((s.max_depth, s.seed, s.packet_width, s.heuristics.radius), (5, 7, 16, 0.01));
        assert_eq!((s.width, s.height, s.budget), (4, 2, Budget::Samples(3)));
        run.max_depth = Some(2);
        let s = for_run(&run, 16).unwrap();
        assert_eq!(s.max_depth, 2);
        // What the other fields default to is `new`'s.
        let d = RenderSettings::new(Algorithm::Ovcm, 4, 2, Budget::Samples(3));
        assert_eq!((s.general_mis, s.technique, s.path_length), (d.general_mis, None, None));
    }

    #[test]
    fn a_packet_width_without_code_is_refused_not_replaced() {
        let run = RunOptions::default();
        let for_run = |packet_width| {
            RenderSettings::for_run(
                Algorithm::Pt,
                (4, 2),
                Budget::Samples(1),
                &run,
                5,
                packet_width,
            )
        };
        for width in PACKET_WIDTHS {
            assert_eq!(for_run(width).map(|s| s.packet_width), Ok(width));
        }
        for width in [0, 1, 2, 6, 12, 32] {
            assert_eq!(for_run(width).map(|s| s.packet_width), Err(PacketWidthError(width)));
        }
    }

    /// The serialised settings are the identity of an image (EXR metadata, checkpoints,
    /// slices): grouping the heuristics must not change them. This is what they were before
    /// `Heuristics` became a field.
    #[test]
    fn the_serialised_settings_keep_their_form() {
        let mut s = RenderSettings::new(Algorithm::Ovcm, 64, 48, Budget::Samples(4));
        s.heuristics.light_paths = Some(100);
        s.technique = Some((2, 1));
        let expected = serde_json::json!({
            "algorithm": "ovcm",
            "budget": { "Samples": 4 },
            "width": 64,
            "height": 48,
            "max_depth": 10,
            "seed": 1,
            "packet_width": 8,
            "light_paths": 100,
            "radius": DEFAULT_RADIUS_FACTOR,
            "radius_alpha": DEFAULT_RADIUS_ALPHA,
            "ovcm_c": footprint::DEFAULT_EXPONENT,
            "ovcm_epsilon": footprint::DEFAULT_EPSILON,
            "ovcm_delta": footprint::DEFAULT_DELTA,
            "ovcm_window": 0,
            "general_mis": false,
            "technique": [2, 1],
            "path_length": null,
            "density_cells": 1 << 20,
            "corr_angle": crate::mis::correlation::DEFAULT_ANGLE_DEGREES,
            "connection_packets": false,
        });
        assert_eq!(serde_json::to_value(&s).unwrap(), expected);
    }
}
