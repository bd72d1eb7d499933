//! Footprints of sub-paths and the reuse factor they give a merge (Jendersie, Ray Tracing
//! Gems ch. 31; equations as restated in `docs/ovcm-math.md`).
//!
//! A sub-path carries two floats, √A (area) and √Ω (solid angle), grown segment by segment:
//! * Eq. 5: √Ω_j = √Ω_{j−1} + 1 / √(p_j + ϵ), p_j the solid-angle density with which the
//!   segment's direction was sampled (a delta event adds nothing);
//! * Eq. 6: √A_j = √A_{j−1} + √Ω_j · d_j (the outgoing area is the incoming one);
//! * Eq. 7: A = (√A)² / p0, p0 the probability of having chosen the path's source.

/// The chapter's ϵ in Eq. 5, which keeps Ω finite at near-zero densities.
pub const DEFAULT_EPSILON: f32 = 1e-2;

/// The chapter's artificial exponent c of Eq. 10 (0 gives Eq. 4 exactly).
pub const DEFAULT_EXPONENT: f32 = 0.5;

/// The default δ of the banded reuse factor ([`BandedReuse`], `--ovcm-delta`): 0, Eq. 10 at
/// every vertex. Measured (docs/results.md §3): δ = 0.01 saves 1–2 % of the instructions on
/// the small scenes, but an iteration takes 1–4 % longer than at δ = 0 (the bands' early exit
/// is a branch the processor cannot predict, where δ = 0's walk always runs to the end).
pub const DEFAULT_DELTA: f32 = 0.0;

/// √A and √Ω of a sub-path at its current vertex.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Footprint {
    pub sqrt_area: f32,
    pub sqrt_solid_angle: f32,
}

impl Footprint {
    /// The start of a sub-path whose source has area `source_area` (0 for a point light or a
    /// pinhole camera).
    pub fn start(source_area: f32) -> Footprint {
        Footprint { sqrt_area: source_area.max(0.0).sqrt(), sqrt_solid_angle: 0.0 }
    }

    /// The footprint after a segment of length `distance` whose direction was sampled with
    /// solid-angle density `pdf_w` (`None`: a delta event, Eqs. 5–6).
    pub fn extend(self, pdf_w: Option<f32>, distance: f32, epsilon: f32) -> Footprint {
        let sqrt_solid_angle = match pdf_w {
            Some(p) => self.sqrt_solid_angle + Footprint::solid_angle_step(p, epsilon),
            None => self.sqrt_solid_angle,
        };
        self.advance(sqrt_solid_angle, distance)
    }

    /// Eq. 5's increment of √Ω for a direction sampled with solid-angle density `pdf_w`.
    pub fn solid_angle_step(pdf_w: f32, epsilon: f32) -> f32 {
        1.0 / (pdf_w.max(0.0) + epsilon).sqrt()
    }

    /// Eq. 6 with √Ω already grown to `sqrt_solid_angle`: the footprint `distance` further on.
    pub fn advance(self, sqrt_solid_angle: f32, distance: f32) -> Footprint {
        Footprint { sqrt_area: self.sqrt_area + sqrt_solid_angle * distance, sqrt_solid_angle }
    }

    /// The footprint after its first "segment" from a distant light's emission disk: a
    /// parallel beam, whose width does not grow with the arbitrary distance from the disk, so
    /// √A stays the disk's; the direction's density `pdf_w` (`None`: a sun's delta) adds its
    /// solid angle, which spreads the footprint from the first bounce on.
    pub fn extend_parallel(self, pdf_w: Option<f32>, epsilon: f32) -> Footprint {
        Footprint { sqrt_area: self.sqrt_area, ..self.extend(pdf_w, 0.0, epsilon) }
    }

    /// Eq. 7: the footprint area, `source_probability` being p0.
    pub fn area(self, source_probability: f32) -> f32 {
        self.sqrt_area * self.sqrt_area / source_probability
    }
}

/// Eq. 10: the effective reuse factor of a merge between a view footprint `view_area` (A_X)
/// and a light footprint `light_area` (A_Y), with `light_paths` = nΦ and exponent `c`.
///
/// In the reordered form n = (1 + q) / (1/nΦ + q), q = (A_X / A_Y)^(2 + c): q → 0 gives nΦ,
/// q → ∞ gives 1, and nothing overflows when either area is tiny or huge.
pub fn reuse_factor(view_area: f32, light_area: f32, light_paths: f32, c: f32) -> f32 {
    reuse_factor_of_ratio(view_area / light_area, 1.0 / light_paths, c)
}

/// [`reuse_factor`] of the area ratio A_X / A_Y, given 1 / nΦ.
fn reuse_factor_of_ratio(ratio: f32, inverse_light_paths: f32, c: f32) -> f32 {
    let q = if ratio.is_nan() {
        // 0/0: both footprints vanish (e.g. a point light seen through a pinhole);
        // treat them as equal.
        1.0
    } else if c == DEFAULT_EXPONENT {
        // The default exponent 2.5 without a general power (this runs per vertex per weight).
        ratio * ratio * ratio.sqrt()
    } else if c == 0.0 {
        ratio * ratio
    } else {
        ratio.powf(2.0 + c)
    };
    if q.is_infinite() {
        return 1.0;
    }
    (1.0 + q) / (inverse_light_paths + q)
}

/// Eq. 10 with its saturated ends made exact (`--ovcm-delta δ`): n' = nΦ where
/// q ≤ δ / nΦ, n' = 1 where q ≥ 1 / δ, Eq. 10 in between. There Eq. 10 itself is within δ·n
/// of those ends (q ≤ δ/nΦ gives nΦ/(1 + δ) ≤ n ≤ nΦ; q ≥ 1/δ gives 1 ≤ n ≤ 1 + δ), so
/// |n' − n| ≤ δ·n. n' is still a function of the full path alone, so the weights still sum to
/// one and the estimator stays unbiased; what the bands buy is that whole runs of vertices
/// count nΦ (or 1) and can be summed from prefix sums (`mis::split_path`). δ = 0 is Eq. 10.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandedReuse {
    /// nΦ.
    pub light_paths: f32,
    /// The exponent c of Eq. 10.
    pub c: f32,
    /// The bands' edges on the area ratio A_X / A_Y: (δ/nΦ)^(1/(2+c)) and (1/δ)^(1/(2+c)).
    ratio_low: f32,
    ratio_high: f32,
    inverse_light_paths: f32,
    /// δ > 0: the bands are in use.
    banded: bool,
}

/// Where a vertex's footprint ratio falls among the bands of [`BandedReuse`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Band {
    /// Counts nΦ: the view footprint is tiny against the light's.
    Full,
    /// Counts 1: the view footprint is huge against the light's.
    Once,
    /// Counts Eq. 10's n.
    Between(f32),
}

impl BandedReuse {
    pub fn new(light_paths: f32, c: f32, delta: f32) -> BandedReuse {
        let (ratio_low, ratio_high) = if delta > 0.0 {
            let power = 1.0 / (2.0 + c);
            ((delta / light_paths).powf(power), (1.0 / delta).powf(power))
        } else {
            (-1.0, f32::INFINITY) // no band: Eq. 10 everywhere
        };
        BandedReuse {
            light_paths,
            c,
            ratio_low,
            ratio_high,
            inverse_light_paths: 1.0 / light_paths,
            banded: delta > 0.0,
        }
    }

    /// Whether δ > 0: some vertices fall in a saturated band.
    pub fn is_banded(&self) -> bool {
        self.banded
    }

    /// The band of a merge between a view footprint `view_area` and a light footprint
    /// `light_area`.
    #[inline]
    pub fn band(&self, view_area: f32, light_area: f32) -> Band {
        let ratio = view_area / light_area;
        if ratio <= self.ratio_low {
            Band::Full
        } else if ratio >= self.ratio_high {
            Band::Once
        } else {
            Band::Between(reuse_factor_of_ratio(ratio, self.inverse_light_paths, self.c))
        }
    }

    /// [`BandedReuse::band`] from the footprints' square roots: a = √A_X and b = √A_Y, Eq. 7's
    /// p0 folded into b (b = √A / √p0), as a walk carries them. Eq. 10 in its cheapest exact
    /// form: with q = (A_X / A_Y)^(2+c) = (a/b)^(4+2c),
    ///   n = (1 + q) / (1/nΦ + q) = (b^(4+2c) + a^(4+2c)) / (b^(4+2c) / nΦ + a^(4+2c))
    /// (numerator and denominator times b^(4+2c)): one division and no square root for the
    /// default c = 0.5 (powers 5: a²·a²·a), none of the ratio's division nor of Eq. 7's; c = 0
    /// has powers 4, other c a general power. The bands compare a² with edge · b², no
    /// division either. Where f32 cannot hold the powers (both footprints below about 1e-8 or
    /// above 4e7 in √A, or 0/0) the ratio form of [`reuse_factor`] answers instead, exactly
    /// as before.
    #[inline]
    pub fn band_of_roots(&self, a: f32, b: f32) -> Band {
        let (a2, b2) = (a * a, b * b);
        if self.banded {
            if a2 <= self.ratio_low * b2 {
                return Band::Full;
            }
            if a2 >= self.ratio_high * b2 {
                return Band::Once;
            }
        }
        let powers = if self.c == DEFAULT_EXPONENT {
            (a2 * a2 * a, b2 * b2 * b)
        } else if self.c == 0.0 {
            (a2 * a2, b2 * b2)
        } else {
            let power = 4.0 + 2.0 * self.c;
            (a.powf(power), b.powf(power))
        };
        Band::Between(self.count_of_powers((a2, b2), powers))
    }

    /// Eq. 10's one division, from the squared roots (a², b²) and their powers
    /// (a^(4+2c), b^(4+2c)); the ratio form where f32 cannot hold the powers.
    #[inline(always)]
    fn count_of_powers(&self, (a2, b2): (f32, f32), (qa, qb): (f32, f32)) -> f32 {
        let denominator = qb * self.inverse_light_paths + qa;
        let n = (qb + qa) / denominator;
        if n.is_finite() && denominator >= f32::MIN_POSITIVE {
            n
        } else {
            reuse_factor_of_ratio(a2 / b2, self.inverse_light_paths, self.c)
        }
    }

    /// [`BandedReuse::band_of_roots`]'s n for the default c = 0.5 without bands (δ = 0), the
    /// same operations without deciding c and δ at every vertex: for loops that decided them
    /// once.
    #[inline(always)]
    pub fn default_count_of_roots(&self, a: f32, b: f32) -> f32 {
        debug_assert!(!self.banded && self.c == DEFAULT_EXPONENT);
        let (a2, b2) = (a * a, b * b);
        self.count_of_powers((a2, b2), (a2 * a2 * a, b2 * b2 * b))
    }

    /// n' of that merge.
    pub fn factor(&self, view_area: f32, light_area: f32) -> f32 {
        match self.band(view_area, light_area) {
            Band::Full => self.light_paths,
            Band::Once => 1.0,
            Band::Between(n) => n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn propagation_matches_hand_computed_values() {
        // Light of area 4 chosen with probability 0.5; first segment density 1/π over 2 m,
        // then a delta bounce over 1 m, then density 3 over 0.5 m.
        let eps = DEFAULT_EPSILON;
        let f0 = Footprint::start(4.0);
        assert_eq!(f0, Footprint { sqrt_area: 2.0, sqrt_solid_angle: 0.0 });
        let w1 = 1.0 / (1.0 / std::f32::consts::PI + eps).sqrt();
        let f1 = f0.extend(Some(1.0 / std::f32::consts::PI), 2.0, eps);
        assert!((f1.sqrt_solid_angle - w1).abs() < 1e-6);
        assert!((f1.sqrt_area - (2.0 + 2.0 * w1)).abs() < 1e-5);
        let f2 = f1.extend(None, 1.0, eps);
        assert_eq!(f2.sqrt_solid_angle, f1.sqrt_solid_angle, "a delta event adds no angle");
        assert!((f2.sqrt_area - (f1.sqrt_area + w1)).abs() < 1e-5);
        let w3 = w1 + 1.0 / (3.0f32 + eps).sqrt();
        let f3 = f2.extend(Some(3.0), 0.5, eps);
        assert!((f3.sqrt_solid_angle - w3).abs() < 1e-5);
        assert!((f3.sqrt_area - (f2.sqrt_area + 0.5 * w3)).abs() < 1e-5);
        assert!((f3.area(0.5) - f3.sqrt_area * f3.sqrt_area * 2.0).abs() < 1e-4);
        // A pinhole starts with no area.
        assert_eq!(Footprint::start(0.0).sqrt_area, 0.0);
        // A parallel beam keeps its width and gathers the direction's solid angle.
        let beam = f0.extend_parallel(Some(0.25), eps);
        assert_eq!(beam.sqrt_area, f0.sqrt_area);
        assert!((beam.sqrt_solid_angle - 1.0 / (0.25f32 + eps).sqrt()).abs() < 1e-6);
        assert_eq!(f0.extend_parallel(None, eps), f0, "a sun adds nothing");
    }

    #[test]
    fn banded_reuse_is_within_delta_of_eq_10_and_exact_at_zero() {
        let n = 4096.0;
        for delta in [0.0, 1e-4, 1e-3, 1e-2, 0.1] {
            let banded = BandedReuse::new(n, 0.5, delta);
            let mut bands = [0; 3];
            for k in -400..400 {
                let ratio = 10f32.powf(k as f32 * 0.02);
                let exact = reuse_factor(ratio, 1.0, n, 0.5);
                let band = banded.band(ratio, 1.0);
                bands[match band {
                    Band::Full => 0,
                    Band::Once => 1,
                    Band::Between(_) => 2,
                }] += 1;
                let approx = banded.factor(ratio, 1.0);
                // f32 rounding of Eq. 10 itself, besides δ.
                assert!((approx - exact).abs() <= (delta + 1e-5) * exact, "{delta} {ratio}");
            }
            if delta == 0.0 {
                assert_eq!(bands[..2], [0, 0], "δ = 0 is Eq. 10 everywhere");
            } else {
                assert!(bands.iter().all(|&b| b > 0), "δ = {delta}: every band used: {bands:?}");
            }
        }
    }

    #[test]
    fn the_one_division_form_is_eq_10() {
        // √A from 1e-7 to 1e6 on either side, every exponent form, with and without bands,
        // nΦ from 1 to 2^20: the square-root form agrees with Eq. 10 on the areas.
        let mut sampler = crate::sampling::Sampler::from_seed(17);
        let mut compared = 0;
        for c in [0.5, 0.0, 0.25, 1.0] {
            for delta in [0.0, 1e-2] {
                for n in [1.0, 37.0, 4096.0, 1048576.0] {
                    let banded = BandedReuse::new(n, c, delta);
                    for _ in 0..2000 {
                        let a = 10f32.powf(sampler.next_f32() * 13.0 - 7.0);
                        let b = 10f32.powf(sampler.next_f32() * 13.0 - 7.0);
                        let n_roots = match banded.band_of_roots(a, b) {
                            Band::Full => n,
                            Band::Once => 1.0,
                            Band::Between(n) => n,
                        };
                        let n_areas = banded.factor(a * a, b * b);
                        let exact = f64::from(reuse_factor(a * a, b * b, n, c));
                        let tolerance =
                            if delta > 0.0 { (delta as f64 + 1e-5) * exact } else { 2e-6 * exact };
                        assert!(
                            (f64::from(n_roots) - exact).abs() <= tolerance,
                            "c {c} δ {delta} nΦ {n} a {a} b {b}: {n_roots} vs {exact}"
                        );
                        assert!((f64::from(n_areas) - exact).abs() <= tolerance);
                        compared += 1;
                    }
                }
            }
        }
        assert_eq!(compared, 4 * 2 * 4 * 2000);
        // The limits: no view footprint gives full reuse, no light footprint none, 0/0 as
        // Eq. 10's ratio form has it (equal footprints).
        let reuse = BandedReuse::new(4096.0, 0.5, 0.0);
        assert_eq!(reuse.band_of_roots(0.0, 1.0), Band::Between(4096.0));
        assert_eq!(reuse.band_of_roots(1.0, 0.0), Band::Between(1.0));
        let equal = reuse_factor(1.0, 1.0, 4096.0, 0.5);
        assert_eq!(reuse.band_of_roots(0.0, 0.0), Band::Between(equal));
    }

    #[test]
    fn reuse_factor_limits() {
        let n = 65536.0;
        // nΦ = 1: no reuse whatever the footprints.
        for (a, b) in [(1e-6, 1.0), (1.0, 1.0), (1e3, 1e-3)] {
            assert!((reuse_factor(a, b, 1.0, 0.5) - 1.0).abs() < 1e-6);
        }
        // A vanishing view footprint: full reuse; a huge one: none.
        assert!((reuse_factor(1e-9, 1.0, n, 0.5) / n - 1.0).abs() < 1e-4);
        assert!((reuse_factor(0.0, 1.0, n, 0.5) / n - 1.0).abs() < 1e-6);
        assert!((reuse_factor(1e9, 1.0, n, 0.5) - 1.0).abs() < 1e-4);
        assert_eq!(reuse_factor(1.0, 0.0, n, 0.5), 1.0);
        // c = 0 is Eq. 4: q = (A_X / A_Y)².
        let (ax, ay) = (0.3f32, 0.2f32);
        let q = (ax / ay).powi(2);
        let eq4 = (1.0 + q) / (1.0 / n + q);
        assert!((reuse_factor(ax, ay, n, 0.0) - eq4).abs() < 1e-4 * eq4);
        // Equal footprints: n = 2 / (1/nΦ + 1), about 2.
        assert!((reuse_factor(1.0, 1.0, n, 0.5) - 2.0 / (1.0 / n + 1.0)).abs() < 1e-5);
        // Monotone: a larger view footprint never increases the reuse.
        let mut last = f32::INFINITY;
        for k in -20..20 {
            let r = reuse_factor(10f32.powf(k as f32 * 0.25), 1.0, n, 0.5);
            assert!(r <= last + 1e-3 && (1.0..=n).contains(&r));
            last = r;
        }
    }
}
