//! The reuse rule: how often a merge at vertex i counts, n_i — the one thing the merging
//! heuristics differ in (docs/ovcm-math.md, from "Eq. 1 — the balance heuristic"). Plain VCM
//! counts every merge nΦ times; OVCM takes n_i from both sub-paths' footprints (Eq. 10); VCM*
//! from the photon density at x_i; the correlation-aware heuristics correct a count for the
//! view prefix a merge shares with the pixel's other merges (`mis::correlation`). Every n_i is
//! a function of the full path alone, so the balance weights of a path's techniques still sum
//! to one.
//!
//! A rule is evaluated by one of three evaluators ([`Evaluator`]); [`IterationReuse`] is a
//! rule with an iteration's nΦ and merge radius, in the form each evaluator reads.

use super::full_path::{FullPath, MergeSetup, Reuse};
use super::split_path::MergeCount;
use crate::footprint::{BandedReuse, DEFAULT_EPSILON};

/// How the bidirectional engine evaluates the balance weights (all give the same weights
/// where they apply; they differ in cost).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evaluator {
    /// The constant-cost recursive partial sums of plain VCM and BPT (`mis::vcm_sums`): only
    /// the uniform rule.
    PartialSums,
    /// The split evaluator (`mis::split_path`): the two stored sub-paths, no assembly; the
    /// uniform, footprint and photon-density rules.
    Split,
    /// The general evaluator on assembled full paths (`mis::full_path`): every rule, the
    /// reference the others are tested against.
    FullPath,
}

impl Evaluator {
    /// Whether the evaluator walks the stored MIS densities of whole sub-paths (kept for every
    /// light vertex); the partial sums read the joined vertices' sums alone.
    pub fn walks_sub_paths(self) -> bool {
        self != Evaluator::PartialSums
    }

    /// Whether this evaluator can weigh merges counted by `kind`.
    pub fn evaluates(self, kind: ReuseKind) -> bool {
        match self {
            Evaluator::PartialSums => kind == ReuseKind::Uniform,
            Evaluator::Split => {
                matches!(kind, ReuseKind::Uniform | ReuseKind::Footprint | ReuseKind::PhotonDensity)
            }
            Evaluator::FullPath => true,
        }
    }

    /// Whether this evaluator can weigh `rule` with its parameters: a rule of a kind it
    /// evaluates, and OVCM's windowed footprints only on full paths.
    pub fn weighs(self, rule: ReuseRule) -> bool {
        self.evaluates(rule.kind()) && (self == Evaluator::FullPath || !rule.needs_full_paths())
    }

    pub fn name(self) -> &'static str {
        match self {
            Evaluator::PartialSums => "partial sums",
            Evaluator::Split => "split",
            Evaluator::FullPath => "full path",
        }
    }
}

/// The reuse rules, without their parameters (the algorithm table names these).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReuseKind {
    /// n_i = nΦ (plain VCM).
    Uniform,
    /// OVCM: Eq. 10 from both sub-paths' footprints.
    Footprint,
    /// VCM*: n_i = nΦ d_i m / Σ d from the photon density.
    PhotonDensity,
    /// vcm-corr: n_i = max(1, nΦ ρ_i).
    Correlation,
    /// ovcm-corr: Eq. 10's n_i times ρ_i, at least 1.
    FootprintCorrelation,
}

/// The parameters a rule may read (the command line's `--ovcm-c`, `--ovcm-eps`,
/// `--ovcm-delta`, `--ovcm-window`, `--density-cells`, `--corr-angle`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReuseParameters {
    /// Eq. 10's exponent c.
    pub c: f32,
    /// Eq. 5's ϵ.
    pub epsilon: f32,
    /// The bands' δ of [`BandedReuse`] (0: Eq. 10 everywhere).
    pub delta: f32,
    /// OVCM's footprint window in non-delta events (0: the exact footprints;
    /// [`FullPath::windowed_ovcm_reuse`]).
    pub window: u32,
    /// VCM*'s photon-density grid size, in counters.
    pub density_cells: usize,
    /// tan θ of the correlation cone.
    pub tan_angle: f32,
}

/// A reuse rule with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReuseRule {
    Uniform,
    Footprint { c: f32, epsilon: f32, delta: f32, window: u32 },
    PhotonDensity { cells: usize },
    Correlation { tan_angle: f32 },
    FootprintCorrelation { c: f32, epsilon: f32, tan_angle: f32 },
}

impl ReuseKind {
    /// The rule of this kind with the parameters it reads from `p`.
    pub fn rule(self, p: &ReuseParameters) -> ReuseRule {
        match self {
            ReuseKind::Uniform => ReuseRule::Uniform,
            ReuseKind::Footprint => ReuseRule::Footprint {
                c: p.c,
                epsilon: p.epsilon,
                delta: p.delta,
                window: p.window,
            },
            ReuseKind::PhotonDensity => ReuseRule::PhotonDensity { cells: p.density_cells },
            ReuseKind::Correlation => ReuseRule::Correlation { tan_angle: p.tan_angle },
            ReuseKind::FootprintCorrelation => ReuseRule::FootprintCorrelation {
                c: p.c,
                epsilon: p.epsilon,
                tan_angle: p.tan_angle,
            },
        }
    }
}

impl ReuseRule {
    pub fn kind(self) -> ReuseKind {
        match self {
            ReuseRule::Uniform => ReuseKind::Uniform,
            ReuseRule::Footprint { .. } => ReuseKind::Footprint,
            ReuseRule::PhotonDensity { .. } => ReuseKind::PhotonDensity,
            ReuseRule::Correlation { .. } => ReuseKind::Correlation,
            ReuseRule::FootprintCorrelation { .. } => ReuseKind::FootprintCorrelation,
        }
    }

    /// The ϵ with which footprints are grown: the rule's own, else the default (the `--aov`
    /// probe's footprints and VCM*'s split records, which do not read them).
    pub fn footprint_epsilon(self) -> f32 {
        match self {
            ReuseRule::Footprint { epsilon, .. }
            | ReuseRule::FootprintCorrelation { epsilon, .. } => epsilon,
            _ => DEFAULT_EPSILON,
        }
    }

    /// Whether the split evaluator reads its sides from records prepared once per vertex
    /// (`crate::mis::prepared_side`) under this rule: the uniform count and OVCM without
    /// bands; VCM*'s counts and the bands' early exit need the walks.
    pub fn prepares_sides(self) -> bool {
        match self {
            ReuseRule::Uniform => true,
            ReuseRule::Footprint { delta, window, .. } => delta <= 0.0 && window == 0,
            _ => false,
        }
    }

    /// Whether only the full-path evaluator weighs this rule whatever its kind: OVCM with
    /// windowed footprints, which the split evaluator does not carry (yet).
    pub fn needs_full_paths(self) -> bool {
        matches!(self, ReuseRule::Footprint { window, .. } if window > 0)
    }

    /// VCM*'s grid size, if the rule counts photon densities.
    pub fn density_cells(self) -> Option<usize> {
        match self {
            ReuseRule::PhotonDensity { cells } => Some(cells),
            _ => None,
        }
    }

    /// The rule for an iteration of `light_paths` light sub-paths and merge disc area
    /// `merge_area` (π r²).
    pub fn for_iteration(self, light_paths: f32, merge_area: f32) -> IterationReuse {
        let banded = match self {
            ReuseRule::Footprint { c, delta, .. } => Some(BandedReuse::new(light_paths, c, delta)),
            _ => None,
        };
        IterationReuse { rule: self, light_paths, merge_area, banded }
    }
}

/// A reuse rule for one iteration: its nΦ and merge area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationReuse {
    pub rule: ReuseRule,
    /// nΦ.
    pub light_paths: f32,
    /// π r².
    pub merge_area: f32,
    /// OVCM's Eq. 10 with its bands for this nΦ.
    banded: Option<BandedReuse>,
}

impl IterationReuse {
    /// The merge set-up both path evaluators read.
    pub fn setup(&self) -> MergeSetup {
        MergeSetup { merge_area: self.merge_area as f64, light_paths: self.light_paths as f64 }
    }

    /// How the split evaluator counts merges under this rule; `None` for the rules it cannot
    /// evaluate (the correlation-aware ones mix both sub-paths in a way its prefix sums do not
    /// carry).
    pub fn merge_count(&self) -> Option<MergeCount> {
        let light_paths = self.light_paths as f64;
        match self.rule {
            ReuseRule::Uniform => Some(MergeCount::Uniform(light_paths)),
            ReuseRule::Footprint { window, .. } if window > 0 => None,
            ReuseRule::Footprint { epsilon, .. } => {
                Some(MergeCount::Ovcm { reuse: self.banded?, epsilon })
            }
            ReuseRule::PhotonDensity { .. } => Some(MergeCount::VcmStar {
                light_paths,
                merge_area: self.merge_area,
                joint_density: None,
            }),
            ReuseRule::Correlation { .. } | ReuseRule::FootprintCorrelation { .. } => None,
        }
    }

    /// How the full-path evaluator counts the merges of `path`: uniform and Eq. 10 inside the
    /// weight's own walk; the others as factors per vertex, computed into `factors` (with
    /// `scratch` for the correlation ratios).
    pub fn full_path<'f>(
        &self,
        path: &FullPath,
        factors: &'f mut Vec<f64>,
        scratch: &mut Vec<f64>,
    ) -> Reuse<'f> {
        match (self.rule, self.banded) {
            (ReuseRule::Uniform, _) => Reuse::Uniform(f64::from(self.light_paths)),
            (ReuseRule::Footprint { epsilon, window: 0, .. }, Some(reuse)) => {
                Reuse::Ovcm { reuse, epsilon }
            }
            _ => {
                self.factors(path, factors, scratch);
                Reuse::PerVertex(factors)
            }
        }
    }

    /// n_i at every vertex of `path` into `out` (`scratch`: the correlation ratios).
    pub fn factors(&self, path: &FullPath, out: &mut Vec<f64>, scratch: &mut Vec<f64>) {
        let n = self.light_paths;
        match self.rule {
            ReuseRule::Uniform => {
                out.clear();
                out.resize(path.vertices.len(), n as f64);
            }
            ReuseRule::Footprint { epsilon, c, delta, window } => {
                let reuse = self.banded.unwrap_or_else(|| BandedReuse::new(n, c, delta));
                match window {
                    0 => path.ovcm_reuse(&reuse, epsilon, out),
                    w => path.windowed_ovcm_reuse(&reuse, epsilon, w as usize, out),
                }
            }
            ReuseRule::PhotonDensity { .. } => path.vcm_star_reuse(n, self.merge_area, out),
            ReuseRule::Correlation { tan_angle } => path.correlation_reuse(n, tan_angle, out),
            ReuseRule::FootprintCorrelation { c, epsilon, tan_angle } => path
                .ovcm_correlation_reuse(
                    &BandedReuse::new(n, c, 0.0),
                    epsilon,
                    tan_angle,
                    out,
                    scratch,
                ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARAMETERS: ReuseParameters = ReuseParameters {
        c: 0.5,
        epsilon: 1e-2,
        delta: 0.0,
        window: 0,
        density_cells: 64,
        tan_angle: 0.02,
    };

    const KINDS: [ReuseKind; 5] = [
        ReuseKind::Uniform,
        ReuseKind::Footprint,
        ReuseKind::PhotonDensity,
        ReuseKind::Correlation,
        ReuseKind::FootprintCorrelation,
    ];

    #[test]
    fn each_kind_gives_its_rule_and_back() {
        for kind in KINDS {
            assert_eq!(kind.rule(&PARAMETERS).kind(), kind);
        }
    }

    #[test]
    fn the_split_evaluator_counts_only_the_rules_it_can_carry() {
        for kind in KINDS {
            let reuse = kind.rule(&PARAMETERS).for_iteration(1024.0, 1e-3);
            assert_eq!(reuse.merge_count().is_some(), Evaluator::Split.evaluates(kind), "{kind:?}");
            assert!(Evaluator::FullPath.evaluates(kind));
            assert_eq!(Evaluator::PartialSums.evaluates(kind), kind == ReuseKind::Uniform);
        }
    }

    #[test]
    fn windowed_footprints_go_to_the_full_path_evaluator_alone() {
        let windowed = ReuseParameters { window: 1, ..PARAMETERS };
        let rule = ReuseKind::Footprint.rule(&windowed);
        assert!(rule.needs_full_paths() && !rule.prepares_sides());
        assert!(Evaluator::FullPath.weighs(rule) && !Evaluator::Split.weighs(rule));
        assert!(Evaluator::Split.weighs(ReuseKind::Footprint.rule(&PARAMETERS)));
        assert!(!ReuseKind::Footprint.rule(&PARAMETERS).needs_full_paths());
        let reuse = rule.for_iteration(1024.0, 1e-3);
        assert_eq!(reuse.merge_count(), None, "the split evaluator cannot count them");
        let path = crate::mis::full_path::tests::random_path(
            &mut crate::sampling::Sampler::from_seed(9),
            6,
            false,
        );
        let (mut out, mut scratch) = (Vec::new(), Vec::new());
        let Reuse::PerVertex(factors) = reuse.full_path(&path, &mut out, &mut scratch) else {
            panic!("windowed counts are given per vertex");
        };
        let mut expected = Vec::new();
        path.windowed_ovcm_reuse(&BandedReuse::new(1024.0, 0.5, 0.0), 1e-2, 1, &mut expected);
        assert_eq!(factors, &expected[..]);
    }

    #[test]
    fn uniform_factors_are_the_light_path_count() {
        let path = crate::mis::full_path::tests::random_path(
            &mut crate::sampling::Sampler::from_seed(5),
            4,
            false,
        );
        let reuse = ReuseRule::Uniform.for_iteration(300.0, 1e-3);
        let (mut out, mut scratch) = (Vec::new(), Vec::new());
        reuse.factors(&path, &mut out, &mut scratch);
        assert_eq!(out, vec![300.0; path.vertices.len()]);
        assert_eq!(reuse.full_path(&path, &mut out, &mut scratch), Reuse::Uniform(300.0));
    }
}
