//! Integrators: each estimates the radiance through a pixel sample. Path tracing stays a
//! separate, simplest-possible reference; the bidirectional family shares one engine.

pub mod pt;
pub mod vcm;

pub use crate::algorithm::Algorithm;
use crate::camera::Camera;
use crate::embree::Ray;
use crate::mis::reuse::{Evaluator, ReuseKind, ReuseParameters, ReuseRule};
use crate::sampling::Sampler;
use crate::scene::{Scene, SurfaceHit};
use crate::settings::RenderSettings;
use crate::spectrum::Rgb;

/// An algorithm, configured for one render.
pub trait Integrator: Sync {
    /// Work done once per iteration before the camera pass — tracing light sub-paths,
    /// building the photon map — and the pass that then estimates each pixel.
    fn begin_iteration<'a>(
        &'a self,
        start: IterationStart<'a>,
        rays: &mut RayCounts,
    ) -> Box<dyn IterationPass + 'a>;

    /// Whether an iteration depends on the earlier ones through state the integrator keeps
    /// (VCM*'s photon density). A render that starts at iteration K > 0 (a slice, a resumed
    /// checkpoint) then first replays `begin_iteration` for iterations 0..K, without their
    /// camera passes, so that it gives the image a single run gives.
    fn carries_state(&self) -> bool {
        false
    }
}

/// What an iteration's light pass starts from: the scene seen by `camera`, and the key of
/// its random streams (every stream is keyed by seed and iteration, never by thread).
#[derive(Clone, Copy)]
pub struct IterationStart<'a> {
    pub scene: &'a Scene,
    pub camera: &'a Camera,
    pub seed: u64,
    pub iteration: u32,
}

/// A camera ray through pixel `pixel` (row-major index), whose closest hit `first` was already
/// found (primary rays are traced as packets).
#[derive(Debug, Clone, Copy)]
pub struct CameraSample {
    pub ray: Ray,
    pub first: Option<SurfaceHit>,
    pub pixel: usize,
}

/// One iteration's camera pass (shared by the threads rendering its tiles).
pub trait IterationPass: Sync {
    /// The radiance estimate of a camera ray.
    fn radiance(&self, camera: CameraSample, sampler: &mut Sampler, rays: &mut RayCounts) -> Rgb;

    /// This iteration's light-tracing contributions per pixel, if the algorithm splats.
    fn splats(&self) -> Option<&[Rgb]> {
        None
    }

    /// What the MIS heuristic sees at the first vertex of the view sub-path that can merge
    /// (the `--aov` layers); `None` when the pass does not merge.
    fn merge_probe(
        &self,
        _ray: Ray,
        _first: Option<SurfaceHit>,
        _sampler: &mut Sampler,
    ) -> Option<MergeProbe> {
        None
    }

    /// False when the pass estimates nothing per camera ray (light tracing alone).
    fn traces_camera_paths(&self) -> bool {
        true
    }
}

/// [`IterationPass::merge_probe`]'s report on one camera ray.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MergeProbe {
    /// The view sub-path's footprint A_X (Eq. 7) at its first vertex that can merge; `None`
    /// when the path escapes or ends before one.
    pub view_footprint: Option<f32>,
    /// The nearest photon's light footprint A_Y there, and the effective reuse factor the
    /// heuristic gives that merge divided by nΦ (1 for plain VCM); `None` without a photon.
    pub photon: Option<(f32, f32)>,
    /// Over the whole view sub-path: the smallest n_i / nΦ of a merge with the nearest photon
    /// at each vertex that can merge; `None` if no vertex found a photon.
    pub path_min_reuse: Option<f32>,
    /// Over the merges the render makes along the whole view sub-path (every photon within
    /// the radius of every vertex that can merge): Σ c·n_i/nΦ and Σ c, c the merge's weighted
    /// contribution to the pixel (channel mean), for the contribution-weighted mean of n_i/nΦ.
    pub merge_reuse: (f64, f64),
}

/// Settings no integrator can render ([`check`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unsupported {
    #[error(
        "--technique needs an algorithm with connection techniques ({}), not {}",
        connecting_algorithms(),
        .0
    )]
    Technique(Algorithm),
    #[error("--technique {s},{t} is not a technique of lt, which has only light tracing (1,T)")]
    LightTracingTechnique { s: u32, t: u32 },
    #[error(
        "--path-length {length} is impossible: paths have 1 to --max-depth ({max_depth}) segments"
    )]
    PathLength { length: u32, max_depth: u32 },
    #[error("the {evaluator} evaluator cannot weigh merges counted by the {rule:?} reuse rule")]
    Evaluator { evaluator: &'static str, rule: ReuseKind },
}

/// The algorithms `--technique` applies to: those with connection techniques.
fn connecting_algorithms() -> String {
    Algorithm::names_where(|a| {
        a.engine_mode().is_some_and(|m| m.connects() || m.light_traces_only())
    })
}

/// Whether `settings` can render `scene`; the error says why not.
pub fn check(settings: &RenderSettings) -> Result<(), Unsupported> {
    if let Some((s, t)) = settings.technique {
        match settings.algorithm.engine_mode() {
            Some(mode) if mode.connects() => {}
            Some(mode) if mode.light_traces_only() => {
                if s != 1 {
                    return Err(Unsupported::LightTracingTechnique { s, t });
                }
            }
            _ => return Err(Unsupported::Technique(settings.algorithm)),
        }
    }
    let weighting = weighting(settings);
    if !weighting.evaluator.weighs(weighting.rule) {
        let evaluator = weighting.evaluator.name();
        return Err(Unsupported::Evaluator { evaluator, rule: weighting.rule.kind() });
    }
    if let Some(length) = settings.path_length {
        if length == 0 || length > settings.max_depth {
            return Err(Unsupported::PathLength { length, max_depth: settings.max_depth });
        }
    }
    Ok(())
}

/// The integrator `settings.algorithm` names, or why it cannot render them ([`check`]).
pub fn build(settings: &RenderSettings, scene: &Scene) -> Result<Box<dyn Integrator>, Unsupported> {
    check(settings)?;
    let Some(engine) = settings.algorithm.engine() else {
        return Ok(Box::new(pt::PathTracer {
            max_depth: settings.max_depth,
            path_length: settings.path_length,
        }));
    };
    let vcm_settings = vcm::VcmSettings {
        mode: engine.mode,
        weighting: weighting(settings),
        max_depth: settings.max_depth,
        light_paths: settings.heuristics.light_paths,
        radius_factor: settings.heuristics.radius,
        radius_alpha: settings.heuristics.radius_alpha,
        technique: settings.technique,
        path_length: settings.path_length,
        connection_packets: settings.connection_packets,
    };
    Ok(Box::new(vcm::Vcm::new(vcm_settings, scene)?))
}

/// How the bidirectional engine weighs the techniques of `settings.algorithm`: its row's
/// reuse rule with the settings' parameters, and its row's evaluator (the full-path one with
/// `--general-mis` where the row allows it). Path tracing: plain VCM's (unused).
pub fn weighting(settings: &RenderSettings) -> vcm::Weighting {
    let Some(engine) = settings.algorithm.engine() else {
        return vcm::Weighting { rule: ReuseRule::Uniform, evaluator: Evaluator::PartialSums };
    };
    let parameters = ReuseParameters {
        c: settings.heuristics.ovcm_c,
        epsilon: settings.heuristics.ovcm_epsilon,
        delta: settings.heuristics.ovcm_delta,
        window: settings.heuristics.ovcm_window,
        density_cells: settings.heuristics.density_cells,
        tan_angle: settings.corr_tan_angle(),
    };
    let rule = engine.reuse.rule(&parameters);
    let evaluator = if (settings.general_mis && engine.general_mis) || rule.needs_full_paths() {
        Evaluator::FullPath
    } else {
        engine.evaluator
    };
    vcm::Weighting { rule, evaluator }
}

/// Rays traced, by purpose. Counted per tile and summed, so totals do not depend on threads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RayCounts {
    pub primary: u64,
    pub bounce: u64,
    pub shadow: u64,
}

impl RayCounts {
    pub fn total(&self) -> u64 {
        self.primary + self.bounce + self.shadow
    }

    pub fn add(&mut self, other: &RayCounts) {
        self.primary += other.primary;
        self.bounce += other.bounce;
        self.shadow += other.shadow;
    }
}
