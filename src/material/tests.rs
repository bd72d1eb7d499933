//! Tests of the BSDFs: sampling against densities (chi-square), normalisation, energy,
//! reciprocity, the dielectric's optics and the two transport modes.
//!
//! Every random test uses a fixed seed; tolerances come from the statistics of the estimator
//! (standard errors, a chi-square quantile at significance 1e-4), so each test can fail, and
//! `chi_square_rejects_a_wrong_density` checks that the chi-square harness has the power to.

use super::*;
use crate::sampling::{uniform_sphere, Sampler};
use std::f64::consts::PI;

const RAD: TransportMode = TransportMode::Radiance;
const IMP: TransportMode = TransportMode::Importance;

/// A unit vector at polar angle θ from +z and azimuth φ (degrees).
fn spherical(theta_deg: f32, phi_deg: f32) -> Vec3 {
    let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
    Vec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
}

/// `a ≈ b` to a relative tolerance (with a small absolute floor for values near zero).
fn close(a: f32, b: f32, rel: f32) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-7
}

fn close_rgb(a: Rgb, b: Rgb, rel: f32) -> bool {
    close(a.x, b.x, rel) && close(a.y, b.y, rel) && close(a.z, b.z, rel)
}

fn mirror_about(w: Vec3, n: Vec3) -> Vec3 {
    2.0 * w.dot(n) * n - w
}

// ---------------------------------------------------------------------------------------------
// Chi-square harness.

/// Φ⁻¹(1 − 10⁻⁴): the standard normal quantile for an upper-tail significance of 1e-4.
const Z_SIGNIFICANCE: f64 = 3.719_016_485_455_68;

/// Upper quantile of χ²(k) from the Wilson–Hilferty (1931) approximation:
/// `(χ²/k)^(1/3)` is nearly normal with mean `1 − 2/(9k)` and variance `2/(9k)`.
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let v = 2.0 / (9.0 * dof);
    dof * (1.0 - v + z * v.sqrt()).powi(3)
}

const N_COS: usize = 20;
const N_PHI: usize = 40;
/// Midpoint-rule subdivisions per cell side when integrating a density over a cell.
const SUB: usize = 4;

/// Cells on the sphere in (cos θ', φ') about `frame.n`: `N_COS` bands uniform in cos θ' over
/// the cap `[c_min, 1]`, and (when `c_min > −1`) another `N_COS` over `[−1, c_min]`, each cut
/// into `N_PHI` sectors. Zooming the cap onto a narrow lobe keeps it resolved; cells are
/// equal-area within each range because dω = d(cos θ) dφ.
struct Grid {
    frame: Frame,
    c_min: f64,
}

impl Grid {
    fn new(axis: Vec3, c_min: f64) -> Grid {
        Grid { frame: Frame::from_normal(axis.normalize()), c_min }
    }

    fn has_outer(&self) -> bool {
        self.c_min > -1.0
    }

    fn cells(&self) -> usize {
        (if self.has_outer() { 2 * N_COS } else { N_COS }) * N_PHI
    }

    fn band_range(&self, band: usize) -> (f64, f64) {
        if self.has_outer() && band < N_COS {
            let w = (self.c_min + 1.0) / N_COS as f64;
            (-1.0 + band as f64 * w, -1.0 + (band + 1) as f64 * w)
        } else {
            let b = if self.has_outer() { band - N_COS } else { band };
            let w = (1.0 - self.c_min) / N_COS as f64;
            (self.c_min + b as f64 * w, self.c_min + (b + 1) as f64 * w)
        }
    }

    fn cell(&self, w: Vec3) -> usize {
        let l = self.frame.to_local(w);
        let c = (l.z as f64).clamp(-1.0, 1.0);
        let mut phi = (l.y as f64).atan2(l.x as f64);
        if phi < 0.0 {
            phi += 2.0 * PI;
        }
        let j = ((phi / (2.0 * PI) * N_PHI as f64) as usize).min(N_PHI - 1);
        let band = if c < self.c_min {
            (((c + 1.0) / (self.c_min + 1.0) * N_COS as f64) as usize).min(N_COS - 1)
        } else {
            let offset = if self.has_outer() { N_COS } else { 0 };
            offset
                + (((c - self.c_min) / (1.0 - self.c_min) * N_COS as f64) as usize).min(N_COS - 1)
        };
        band * N_PHI + j
    }

    /// ∫ f dω over every cell, adaptively: a midpoint rule on `SUB × SUB` equal-area
    /// sub-cells, compared with the same rule on the four quadrants, refined where they
    /// disagree (narrow lobes and the horizon's discontinuity need it; a uniform rule would
    /// bias the expected counts more than the sampling noise the test is looking for).
    fn integrate(&self, f: impl Fn(Vec3) -> f64) -> Vec<f64> {
        let dphi = 2.0 * PI / N_PHI as f64;
        (0..self.cells())
            .map(|i| {
                let (c0, c1) = self.band_range(i / N_PHI);
                let phi0 = (i % N_PHI) as f64 * dphi;
                self.adaptive(&f, [c0, c1, phi0, phi0 + dphi], 0)
            })
            .collect()
    }

    fn midpoint(&self, f: &impl Fn(Vec3) -> f64, [c0, c1, p0, p1]: [f64; 4]) -> f64 {
        let mut sum = 0.0;
        for a in 0..SUB {
            let c = c0 + (a as f64 + 0.5) / SUB as f64 * (c1 - c0);
            let s = (1.0 - c * c).max(0.0).sqrt();
            for b in 0..SUB {
                let phi = p0 + (b as f64 + 0.5) / SUB as f64 * (p1 - p0);
                let local = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, c as f32);
                sum += f(self.frame.to_world(local));
            }
        }
        sum * (c1 - c0) * (p1 - p0) / (SUB * SUB) as f64
    }

    fn adaptive(&self, f: &impl Fn(Vec3) -> f64, r: [f64; 4], depth: u32) -> f64 {
        let [c0, c1, p0, p1] = r;
        let (cm, pm) = (0.5 * (c0 + c1), 0.5 * (p0 + p1));
        let quads = [[c0, cm, p0, pm], [c0, cm, pm, p1], [cm, c1, p0, pm], [cm, c1, pm, p1]];
        let coarse = self.midpoint(f, r);
        let fine: f64 = quads.iter().map(|&q| self.midpoint(f, q)).sum();
        // Absolute tolerance: 1e-7 of probability is 0.01 expected samples at n = 1e5; the fine
        // rule's error is about a third of the difference (Richardson).
        if depth >= 6 || (fine - coarse).abs() <= 1e-3 * fine.abs() + 1e-7 {
            fine
        } else {
            quads.iter().map(|&q| self.adaptive(f, q, depth + 1)).sum()
        }
    }
}

#[derive(Debug)]
struct Chi2 {
    stat: f64,
    dof: usize,
    threshold: f64,
}

impl Chi2 {
    fn passes(&self) -> bool {
        self.stat <= self.threshold
    }
}

/// Pearson's statistic with cells of expected count < 5 pooled (and a too-small pool merged
/// into the smallest remaining cell), threshold at significance 1e-4.
fn chi2(expected: &[f64], observed: &[u64]) -> Chi2 {
    let mut bins: Vec<(f64, f64)> = Vec::new();
    let mut pool = (0.0, 0.0);
    for (&e, &o) in expected.iter().zip(observed) {
        if e < 5.0 {
            pool.0 += e;
            pool.1 += o as f64;
        } else {
            bins.push((e, o as f64));
        }
    }
    if pool.0 >= 5.0 {
        bins.push(pool);
    } else if pool.0 > 0.0 || pool.1 > 0.0 {
        match bins.iter_mut().min_by(|a, b| a.0.total_cmp(&b.0)) {
            Some(smallest) => {
                smallest.0 += pool.0;
                smallest.1 += pool.1;
            }
            None => bins.push(pool),
        }
    }
    let stat = bins.iter().map(|&(e, o)| (o - e) * (o - e) / e).sum();
    let dof = bins.len().saturating_sub(1).max(1);
    Chi2 { stat, dof, threshold: chi2_quantile(dof as f64, Z_SIGNIFICANCE) }
}

/// Draws `n` samples, bins them on `grid` (plus one bin for rejected samples), and compares
/// with `n` times the density integrated over each cell (the rejected bin expects the
/// missing mass).
fn run_chi2(
    grid: &Grid,
    n: usize,
    seed: u64,
    mut sample: impl FnMut(&mut Sampler) -> Option<Vec3>,
    pdf: impl Fn(Vec3) -> f64,
) -> Chi2 {
    let integrals = grid.integrate(pdf);
    let mut observed = vec![0u64; grid.cells() + 1];
    let mut rng = Sampler::from_seed(seed);
    for _ in 0..n {
        match sample(&mut rng) {
            Some(w) => observed[grid.cell(w)] += 1,
            None => observed[grid.cells()] += 1,
        }
    }
    let mut expected: Vec<f64> = integrals.iter().map(|p| p * n as f64).collect();
    let total: f64 = integrals.iter().sum();
    expected.push(n as f64 * (1.0 - total).max(0.0));
    chi2(&expected, &observed)
}

// ---------------------------------------------------------------------------------------------
// Test cases.

fn gray(v: f32) -> Rgb {
    Rgb::splat(v)
}

fn phong(ks: f32, exponent: f32) -> Material {
    Material::Glossy { diffuse: Rgb::ZERO, specular: gray(ks), exponent }
}

fn ggx(reflectance: Rgb, roughness: f32) -> Material {
    Material::RoughConductor { reflectance, roughness }
}

/// The outgoing directions every non-delta material is tested with.
fn wos() -> [Vec3; 3] {
    [spherical(0.0, 0.0), spherical(40.0, 30.0), spherical(75.0, 200.0)]
}

/// A non-delta material and the caps (`c_min`) of the grids to test it on, centred on the
/// normal (`about_normal`, or a whole-sphere grid) or on the mirror direction of `wo`.
struct Case {
    name: &'static str,
    material: Material,
    about_normal: bool,
    caps: &'static [f64],
}

/// A sample's value and densities must be what `eval` and `pdf` say at its direction.
fn check_sample_against_eval(
    bsdf: &Bsdf,
    wo: Vec3,
    s: &BsdfSample,
    mode: TransportMode,
) -> Result<(), String> {
    let e = bsdf.eval(wo, s.wi, mode);
    let (fwd, rev) = bsdf.pdf(wo, s.wi, mode);
    let ok = !s.delta
        && (s.wi.length() - 1.0).abs() < 1e-4
        && close(s.pdf_w_fwd, e.pdf_w_fwd, 2e-3)
        && close(s.pdf_w_rev, e.pdf_w_rev, 2e-3)
        && close(fwd, e.pdf_w_fwd, 1e-5)
        && close(rev, e.pdf_w_rev, 1e-5)
        && close_rgb(s.f, e.f, 2e-3);
    if ok {
        Ok(())
    } else {
        Err(format!("wo {wo} sample {s:?} but eval {e:?}, pdf ({fwd}, {rev})"))
    }
}

/// Chi-square tests of `sample` against `pdf` for every case, `wo` and grid, plus the
/// per-sample consistency of `sample` with `eval` in both modes.
fn chi2_cases(cases: &[Case], shading_normal: Vec3, extra_wos: &[Vec3], seed: u64) {
    const N: usize = 100_000;
    let ng = Vec3::Z;
    let mut failures = Vec::new();
    let mut seed = seed;
    for case in cases {
        let bsdf = Bsdf::new(&case.material, shading_normal, ng);
        for wo in wos().into_iter().chain(extra_wos.iter().copied()) {
            let normal = shading_normal * wo.dot(shading_normal).signum();
            for &c_min in case.caps {
                seed += 1;
                // A whole-sphere grid goes about the normal, where its horizon is a band edge;
                // a cap zooms onto the mirror direction. (A whole-sphere grid about the mirror
                // direction would put a narrow lobe's peak at the pole, where the cells are
                // slivers that neither the sampling nor the quadrature resolves.)
                let axis = if case.about_normal || c_min <= -1.0 {
                    normal
                } else {
                    mirror_about(wo, shading_normal)
                };
                let grid = Grid::new(axis, c_min);
                let mut mismatch: Option<String> = None;
                let result = run_chi2(
                    &grid,
                    N,
                    seed,
                    |rng| {
                        let mode = if rng.next_f32() < 0.5 { RAD } else { IMP };
                        let s = bsdf.sample(wo, rng.next_f32(), rng.next_2d(), mode)?;
                        if mismatch.is_none() {
                            mismatch = check_sample_against_eval(&bsdf, wo, &s, mode).err();
                        }
                        Some(s.wi)
                    },
                    |w| bsdf.pdf(wo, w, RAD).0 as f64,
                );
                // Enough populated cells for the test to resolve the lobe's shape.
                if !result.passes() || result.dof < 30 {
                    failures.push(format!("{} wo {wo} cap {c_min}: {result:?}", case.name));
                }
                if let Some(m) = mismatch {
                    failures.push(format!("{}: {m}", case.name));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn chi_square_lambert() {
    let cases = [Case {
        name: "lambert",
        material: Material::Diffuse { albedo: Rgb::new(0.8, 0.5, 0.2) },
        about_normal: true,
        caps: &[-1.0],
    }];
    chi2_cases(&cases, Vec3::Z, &[-spherical(40.0, 30.0)], 100);
    // A tilted shading normal: samples below the geometric surface are rejected and the
    // density is zero there.
    chi2_cases(&cases, Vec3::new(0.3, 0.1, 1.0).normalize(), &[], 200);
}

#[test]
fn chi_square_phong() {
    let cases = [
        Case { name: "phong n=10", material: phong(0.9, 10.0), about_normal: false, caps: &[0.6] },
        Case {
            name: "phong n=200",
            material: phong(0.9, 200.0),
            about_normal: false,
            caps: &[0.975],
        },
    ];
    chi2_cases(&cases, Vec3::Z, &[], 300);
}

fn ggx_case(roughness: f32, caps: &'static [f64]) -> Case {
    let name = if roughness < 0.1 { "ggx near-mirror" } else { "ggx rough" };
    Case { name, material: ggx(Rgb::new(0.9, 0.6, 0.3), roughness), about_normal: false, caps }
}

#[test]
fn chi_square_ggx_near_mirror() {
    // The whole sphere, the lobe's heavy tails, and its core.
    chi2_cases(&[ggx_case(0.05, &[-1.0, 0.88, 0.993])], Vec3::Z, &[], 400);
}

#[test]
fn chi_square_ggx_rough() {
    let cases = [ggx_case(0.5, &[-1.0, 0.7])];
    chi2_cases(&cases, Vec3::Z, &[-spherical(40.0, 30.0)], 450);
    chi2_cases(&cases, Vec3::new(-0.2, 0.3, 1.0).normalize(), &[], 500);
}

#[test]
fn chi_square_glossy() {
    let cases = [Case {
        name: "glossy",
        material: Material::Glossy {
            diffuse: Rgb::new(0.5, 0.3, 0.2),
            specular: Rgb::new(0.4, 0.4, 0.3),
            exponent: 50.0,
        },
        about_normal: false,
        caps: &[-1.0, 0.9],
    }];
    chi2_cases(&cases, Vec3::Z, &[], 600);
}

/// The harness must have the power to reject a density that is only slightly wrong.
#[test]
fn chi_square_rejects_a_wrong_density() {
    let pairs = [
        (ggx(Rgb::ONE, 0.05), ggx(Rgb::ONE, 0.055), 0.993),
        (phong(1.0, 200.0), phong(1.0, 220.0), 0.975),
    ];
    for (i, (sampled, claimed, c_min)) in pairs.iter().enumerate() {
        let (bs, bc) = (Bsdf::new(sampled, Vec3::Z, Vec3::Z), Bsdf::new(claimed, Vec3::Z, Vec3::Z));
        let wo = spherical(40.0, 30.0);
        let grid = Grid::new(mirror_about(wo, Vec3::Z), *c_min);
        let result = run_chi2(
            &grid,
            100_000,
            700 + i as u64,
            |rng| bs.sample(wo, rng.next_f32(), rng.next_2d(), RAD).map(|s| s.wi),
            |w| bc.pdf(wo, w, RAD).0 as f64,
        );
        assert!(!result.passes(), "{sampled:?} vs {claimed:?}: {result:?}");
    }
    // And the quantile itself against the exact 1e-4 quantiles of χ²(100) and χ²(1000)
    // (161.32 and 1174.93, from the regularised incomplete gamma function).
    assert!((chi2_quantile(100.0, Z_SIGNIFICANCE) - 161.32).abs() < 0.5);
    assert!((chi2_quantile(1000.0, Z_SIGNIFICANCE) - 1174.93).abs() < 1.0);
}

// ---------------------------------------------------------------------------------------------
// Normalisation and energy.

/// Every non-delta material used by the energy and normalisation tests (white where that
/// means anything) with the `c_min` of a grid that resolves it around the mirror direction.
fn white_materials() -> Vec<(&'static str, Material, f64)> {
    vec![
        ("lambert", Material::Diffuse { albedo: Rgb::ONE }, -1.0),
        ("phong n=10", phong(1.0, 10.0), 0.6),
        ("phong n=200", phong(1.0, 200.0), 0.975),
        (
            "glossy",
            Material::Glossy { diffuse: gray(0.5), specular: gray(0.5), exponent: 20.0 },
            0.8,
        ),
        ("ggx a=0.05", ggx(Rgb::ONE, 0.05), 0.9),
        ("ggx a=0.5", ggx(Rgb::ONE, 0.5), -1.0),
        ("ggx a=1", ggx(Rgb::ONE, 1.0), -1.0),
    ]
}

#[test]
fn densities_integrate_to_at_most_one() {
    for (name, material, c_min) in white_materials() {
        let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
        for wo in wos() {
            let grid = Grid::new(mirror_about(wo, Vec3::Z), c_min);
            let fwd: f64 = grid.integrate(|w| bsdf.pdf(wo, w, RAD).0 as f64).iter().sum();
            // The reverse density is a density over wo for fixed wi (here wi := wo).
            let rev: f64 = grid.integrate(|w| bsdf.pdf(w, wo, RAD).1 as f64).iter().sum();
            assert!(fwd <= 1.0 + 2e-3 && rev <= 1.0 + 2e-3, "{name} wo {wo}: {fwd} {rev}");
            // GGX α = 1 at normal incidence sends half its samples below the horizon.
            assert!(fwd > 0.3, "{name} wo {wo}: {fwd}");
            if name == "lambert" {
                // cos θ / π over the hemisphere; the midpoint rule is exact for it.
                assert!((fwd - 1.0).abs() < 1e-3 && (rev - 1.0).abs() < 1e-3, "{fwd} {rev}");
            }
        }
    }
}

/// The throughput `f |cos θi| / pdf` of one sample (zero if rejected).
fn throughput(bsdf: &Bsdf, wo: Vec3, rng: &mut Sampler, mode: TransportMode) -> Rgb {
    match bsdf.sample(wo, rng.next_f32(), rng.next_2d(), mode) {
        Some(s) => s.f * s.wi.dot(bsdf.shading.n).abs() / s.pdf_w_fwd,
        None => Rgb::ZERO,
    }
}

#[test]
fn white_materials_conserve_energy_and_estimate_their_albedo() {
    const N: usize = 100_000;
    for (k, (name, material, c_min)) in white_materials().into_iter().enumerate() {
        let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
        for (j, wo) in wos().into_iter().enumerate() {
            let mut rng = Sampler::from_seed(800 + 10 * k as u64 + j as u64);
            let (mut sum, mut sum2) = (0.0f64, 0.0f64);
            for _ in 0..N {
                let t = throughput(&bsdf, wo, &mut rng, RAD).x as f64;
                sum += t;
                sum2 += t * t;
            }
            let mean = sum / N as f64;
            let se = ((sum2 / N as f64 - mean * mean).max(0.0) / N as f64).sqrt();
            assert!(mean <= 1.0 + 3.0 * se, "{name} wo {wo}: albedo {mean} ± {se}");
            // The directional albedo ∫ f |cos θi| dωi by quadrature: agreement checks f/pdf,
            // not just pdf (numerical error of the quadrature allowed for).
            let grid = Grid::new(mirror_about(wo, Vec3::Z), c_min);
            let albedo: f64 =
                grid.integrate(|w| (bsdf.eval(wo, w, RAD).f.x * w.z.abs()) as f64).iter().sum();
            assert!(
                (mean - albedo).abs() <= 4.0 * se + 2e-3,
                "{name} wo {wo}: estimate {mean} ± {se}, quadrature {albedo}"
            );
        }
    }
}

#[test]
fn lambert_recovers_its_albedo_exactly() {
    let albedo = Rgb::new(0.8, 0.5, 0.2);
    let material = Material::Diffuse { albedo };
    let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
    let mut rng = Sampler::from_seed(900);
    for wo in wos() {
        for mode in [RAD, IMP] {
            for _ in 0..2_000 {
                let t = throughput(&bsdf, wo, &mut rng, mode);
                assert!(close_rgb(t, albedo, 1e-5), "{t} vs {albedo}");
            }
        }
    }
}

#[test]
fn dielectric_importance_weights_sum_to_one() {
    for ior in [1.5f32, 1.0 / 1.33] {
        let material = Material::Dielectric { ior, tint: Rgb::ONE };
        let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
        for theta in [0.0f32, 20.0, 45.0, 70.0, 85.0] {
            for wo in [spherical(theta, 10.0), -spherical(theta, 10.0)] {
                // Reflection and (unless totally reflected) refraction, each weighted f·|cos|.
                let weight = |u_lobe: f32| {
                    bsdf.sample(wo, u_lobe, Vec2::ZERO, IMP).map_or(0.0, |s| s.f.x * s.wi.z.abs())
                };
                let reflect = bsdf.sample(wo, 0.0, Vec2::ZERO, IMP).expect("reflection");
                let f_r = reflect.pdf_w_fwd;
                let total = weight(0.0) + if f_r < 1.0 { weight(0.999_999) } else { 0.0 };
                assert!(close(total, 1.0, 1e-5), "ior {ior} wo {wo}: {total}");
                // And every sample's throughput is exactly the tint.
                let mut rng = Sampler::from_seed(1000);
                for _ in 0..200 {
                    let t = throughput(&bsdf, wo, &mut rng, IMP);
                    assert!(t == Rgb::ZERO || close_rgb(t, Rgb::ONE, 1e-5), "{t}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Reciprocity and the shading-normal correction.

fn lobe_materials() -> Vec<Material> {
    let mut m: Vec<Material> = white_materials().into_iter().map(|(_, m, _)| m).collect();
    m.push(Material::Glossy {
        diffuse: Rgb::new(0.3, 0.2, 0.1),
        specular: Rgb::new(0.1, 0.5, 0.6),
        exponent: 30.0,
    });
    m.push(ggx(Rgb::new(0.95, 0.6, 0.2), 0.2));
    m
}

/// Pairs (wo, wi) with wi sampled from the material, so they lie in its lobe.
fn lobe_pairs(bsdf: &Bsdf, seed: u64, n: usize) -> Vec<(Vec3, Vec3)> {
    let mut rng = Sampler::from_seed(seed);
    let mut pairs = Vec::new();
    while pairs.len() < n {
        let mut wo = uniform_sphere(rng.next_2d());
        wo.z = wo.z.abs();
        if wo.z < 0.02 {
            continue;
        }
        if let Some(s) = bsdf.sample(wo, rng.next_f32(), rng.next_2d(), RAD) {
            pairs.push((wo, s.wi));
        }
    }
    pairs
}

#[test]
fn reflection_is_reciprocal_and_reverse_density_is_swapped_forward() {
    for (k, material) in lobe_materials().iter().enumerate() {
        let bsdf = Bsdf::new(material, Vec3::Z, Vec3::Z);
        for (wo, wi) in lobe_pairs(&bsdf, 1100 + k as u64, 500) {
            let a = bsdf.eval(wo, wi, RAD);
            let b = bsdf.eval(wi, wo, RAD);
            assert!(a.pdf_w_fwd > 0.0, "{material:?}");
            assert!(close_rgb(a.f, b.f, 1e-3), "{material:?}: {a:?} {b:?}");
            assert!(close(a.pdf_w_rev, b.pdf_w_fwd, 1e-3), "{material:?}: {a:?} {b:?}");
            assert!(close(a.pdf_w_fwd, b.pdf_w_rev, 1e-3), "{material:?}: {a:?} {b:?}");
        }
    }
    // With a tilted shading normal f is not reciprocal in one mode, but the densities are.
    let ns = Vec3::new(0.3, -0.25, 1.0).normalize();
    for material in lobe_materials() {
        let bsdf = Bsdf::new(&material, ns, Vec3::Z);
        for (wo, wi) in lobe_pairs(&bsdf, 1200, 200) {
            let (fwd, rev) = bsdf.pdf(wo, wi, RAD);
            let (fwd_swapped, rev_swapped) = bsdf.pdf(wi, wo, IMP);
            assert!(close(rev, fwd_swapped, 1e-3) && close(fwd, rev_swapped, 1e-3));
        }
    }
}

#[test]
fn importance_mode_applies_the_shading_normal_correction() {
    let ns = Vec3::new(0.35, -0.2, 1.0).normalize();
    let ng = Vec3::Z;
    let correction = |wo: Vec3, wi: Vec3| {
        wo.dot(ns).abs() * wi.dot(ng).abs() / (wo.dot(ng).abs() * wi.dot(ns).abs())
    };
    let mut seen_large = false;
    for material in lobe_materials() {
        let bsdf = Bsdf::new(&material, ns, ng);
        for (wo, wi) in lobe_pairs(&bsdf, 1300, 200) {
            let (r, i) = (bsdf.eval(wo, wi, RAD), bsdf.eval(wo, wi, IMP));
            let c = correction(wo, wi);
            seen_large |= (c - 1.0).abs() > 0.1;
            assert!(close_rgb(i.f, r.f * c, 1e-4), "{material:?}: {r:?} {i:?} {c}");
            assert_eq!((r.pdf_w_fwd, r.pdf_w_rev), (i.pdf_w_fwd, i.pdf_w_rev));
            // Veach's adjoint identity: importance's f·|wi·n_s|/|wi·n_g| is radiance's
            // f·|wo·n_s|/|wo·n_g| with the directions swapped.
            let adjoint = bsdf.eval(wi, wo, RAD).f * (wo.dot(ns).abs() / wo.dot(ng).abs());
            assert!(close_rgb(i.f * (wi.dot(ns).abs() / wi.dot(ng).abs()), adjoint, 2e-3));
        }
    }
    assert!(seen_large, "the test directions should make the correction matter");
    // Delta lobes: the same sample in both modes differs by the same factor.
    let glass = Material::Dielectric { ior: 1.5, tint: Rgb::ONE };
    let mirror = Material::Mirror { reflectance: Rgb::new(0.9, 0.8, 0.7) };
    for (material, u_lobe) in [(&mirror, 0.5), (&glass, 0.0), (&glass, 0.999)] {
        let bsdf = Bsdf::new(material, ns, ng);
        let wo = spherical(50.0, 100.0);
        let r = bsdf.sample(wo, u_lobe, Vec2::ZERO, RAD).expect("sample");
        let i = bsdf.sample(wo, u_lobe, Vec2::ZERO, IMP).expect("sample");
        assert_eq!(r.wi, i.wi);
        // Radiance-mode refraction also carries 1/η² (wo is outside).
        let eta_scale = if r.wi.z < 0.0 { 1.0 / (1.5 * 1.5) } else { 1.0 };
        let c = correction(wo, r.wi);
        assert!((c - 1.0).abs() > 0.05, "{c}");
        assert!(close_rgb(i.f * eta_scale, r.f * c, 1e-4), "{material:?}: {r:?} {i:?} {c}");
    }
}

#[test]
fn no_light_leaks_through_the_geometric_surface() {
    // A shading normal tilted by 45°: some directions above it are below the real surface.
    let ns = Vec3::new(1.0, 0.0, 1.0).normalize();
    let ng = Vec3::Z;
    let wo = spherical(30.0, 180.0);
    let wi_below = Vec3::new(1.0, 0.0, -0.3).normalize();
    assert!(wi_below.dot(ns) > 0.0 && wi_below.dot(ng) < 0.0 && wo.dot(ns) > 0.0);
    let mut all: Vec<Material> = lobe_materials();
    all.push(Material::Mirror { reflectance: Rgb::ONE });
    all.push(Material::Dielectric { ior: 1.5, tint: Rgb::ONE });
    for material in &all {
        let bsdf = Bsdf::new(material, ns, ng);
        for mode in [RAD, IMP] {
            assert_eq!(bsdf.eval(wo, wi_below, mode), BsdfEval::ZERO, "{material:?}");
            assert_eq!(bsdf.pdf(wo, wi_below, mode), (0.0, 0.0));
        }
        let mut rng = Sampler::from_seed(1400);
        let mut rejected = 0;
        for _ in 0..5_000 {
            let wo = {
                let mut w = uniform_sphere(rng.next_2d());
                w.z = w.z.abs();
                w
            };
            match bsdf.sample(wo, rng.next_f32(), rng.next_2d(), RAD) {
                Some(s) => {
                    let transmitted = s.wi.dot(ng) * wo.dot(ng) < 0.0;
                    let refracted = matches!(material, Material::Dielectric { .. })
                        && s.wi.dot(ns) * wo.dot(ns) < 0.0;
                    assert!(s.wi.dot(ng) != 0.0 && transmitted == refracted, "{material:?} {s:?}");
                }
                None => rejected += 1,
            }
        }
        if matches!(material, Material::Diffuse { .. }) {
            // With this tilt a sizeable part of the cosine lobe is below the surface.
            assert!(rejected > 200, "{rejected}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Delta materials.

#[test]
fn delta_materials_have_no_density_and_mirror_reflects() {
    let mirror = Material::Mirror { reflectance: Rgb::new(0.9, 0.5, 0.1) };
    let glass = Material::Dielectric { ior: 1.5, tint: Rgb::ONE };
    for material in [&mirror, &glass] {
        let bsdf = Bsdf::new(material, Vec3::Z, Vec3::Z);
        assert!(bsdf.is_delta());
        let (wo, wi) = (spherical(30.0, 0.0), spherical(30.0, 180.0));
        assert_eq!(bsdf.eval(wo, wi, RAD), BsdfEval::ZERO);
        assert_eq!(bsdf.pdf(wo, wi, IMP), (0.0, 0.0));
    }
    let bsdf = Bsdf::new(&mirror, Vec3::Z, Vec3::Z);
    for wo in [spherical(30.0, 20.0), -spherical(60.0, 20.0)] {
        let s = bsdf.sample(wo, 0.3, Vec2::new(0.1, 0.9), RAD).expect("mirror sample");
        assert!(s.delta && s.pdf_w_fwd == 1.0 && s.pdf_w_rev == 1.0);
        assert!((s.wi - mirror_about(wo, Vec3::Z)).length() < 1e-6);
        assert!(close_rgb(s.f * s.wi.z.abs() / s.pdf_w_fwd, Rgb::new(0.9, 0.5, 0.1), 1e-6));
    }
    for m in [Material::Diffuse { albedo: Rgb::ONE }, ggx(Rgb::ONE, 0.3), phong(1.0, 5.0)] {
        assert!(!Bsdf::new(&m, Vec3::Z, Vec3::Z).is_delta());
    }
}

/// Walter et al. 2007 eq. 22: the same unpolarised Fresnel term in another algebraic form,
/// as an independent check (`eta = n_t/n_i`; total internal reflection when g² < 0).
fn fresnel_walter(c: f64, eta: f64) -> f64 {
    let g2 = eta * eta - 1.0 + c * c;
    if g2 < 0.0 {
        return 1.0;
    }
    let g = g2.sqrt();
    let a = (g - c) / (g + c);
    let b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    0.5 * a * a * (1.0 + b * b)
}

#[test]
fn dielectric_fresnel_matches_the_exact_formula() {
    for eta in [1.5f32, 1.0 / 1.5, 2.4, 1.0 / 1.33] {
        // Normal incidence: ((η − 1)/(η + 1))².
        let f0 = ((eta - 1.0) / (eta + 1.0)).powi(2);
        assert!(close(dielectric::fresnel(1.0, eta).0, f0, 1e-5));
        for k in 0..=20 {
            let c = k as f32 / 20.0;
            let ours = dielectric::fresnel(c, eta).0 as f64;
            let theirs = fresnel_walter(c as f64, eta as f64);
            assert!((ours - theirs).abs() < 1e-5, "eta {eta} cos {c}: {ours} vs {theirs}");
        }
    }
    // Through the BSDF: lobe probabilities at normal incidence from outside and inside.
    let ior = 1.5f32;
    let f0 = ((ior - 1.0) / (ior + 1.0)).powi(2);
    let tint = Rgb::new(0.9, 0.8, 0.7);
    let material = Material::Dielectric { ior, tint };
    let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
    for wo in [Vec3::Z, -Vec3::Z] {
        let r = bsdf.sample(wo, 0.0, Vec2::ZERO, RAD).expect("reflection");
        assert!(r.delta && close(r.pdf_w_fwd, f0, 1e-5) && close(r.pdf_w_rev, f0, 1e-5));
        assert!((r.wi - wo).length() < 1e-6);
        assert!(close_rgb(r.f * r.wi.z.abs(), tint * f0, 1e-5));
        let t = bsdf.sample(wo, 0.5, Vec2::ZERO, IMP).expect("refraction");
        assert!(close(t.pdf_w_fwd, 1.0 - f0, 1e-5) && close(t.pdf_w_rev, 1.0 - f0, 1e-5));
        assert!((t.wi + wo).length() < 1e-6);
    }
}

#[test]
fn dielectric_total_internal_reflection_beyond_the_critical_angle() {
    let ior = 1.5f32;
    let material = Material::Dielectric { ior, tint: Rgb::ONE };
    let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
    let critical = (1.0 / ior).asin().to_degrees();
    // Inside the glass (wo below the outward normal), just beyond the critical angle.
    for theta in [critical + 0.2, 60.0, 89.0] {
        let wo = -spherical(theta, 40.0);
        for u_lobe in [0.0, 0.5, 0.999_999] {
            let s = bsdf.sample(wo, u_lobe, Vec2::ZERO, RAD).expect("reflection");
            assert!(s.wi.z < 0.0 && s.pdf_w_fwd == 1.0 && s.pdf_w_rev == 1.0, "{s:?}");
            assert!(close(s.f.x * s.wi.z.abs(), 1.0, 1e-5));
        }
    }
    // Just inside the critical angle light still gets out, grazing.
    let wo = -spherical(critical - 0.5, 40.0);
    let s = bsdf.sample(wo, 0.999_999, Vec2::ZERO, RAD).expect("refraction");
    assert!(s.wi.z > 0.0 && s.wi.z < 0.2 && s.pdf_w_fwd < 1.0, "{s:?}");
    // From outside there is no total reflection even at grazing angles.
    let s = bsdf.sample(spherical(89.0, 40.0), 0.999_999, Vec2::ZERO, RAD).expect("refraction");
    assert!(s.wi.z < 0.0);
}

#[test]
fn dielectric_refraction_obeys_snell_and_is_reversible() {
    let ior = 1.5f32;
    let material = Material::Dielectric { ior, tint: Rgb::ONE };
    let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
    for theta in [0.0f32, 15.0, 30.0, 40.0] {
        for outside in [true, false] {
            let wo = if outside { spherical(theta, 70.0) } else { -spherical(theta, 70.0) };
            let s = bsdf.sample(wo, 0.999, Vec2::ZERO, RAD).expect("refraction");
            assert!(s.delta && s.wi.z * wo.z < 0.0, "{s:?}");
            let (n_o, n_i) = if outside { (1.0, ior) } else { (ior, 1.0) };
            let sin = |w: Vec3| (1.0 - w.z * w.z).max(0.0).sqrt();
            assert!((n_o * sin(wo) - n_i * sin(s.wi)).abs() < 1e-5, "{theta} {outside}");
            // In the plane of incidence, on the far side of the normal.
            assert!(s.wi.dot(Vec3::Z.cross(wo)).abs() < 1e-5);
            assert!(s.wi.x * wo.x + s.wi.y * wo.y <= 1e-6);
            // Refracting back from wi retraces wo, with the two densities swapped.
            let back = bsdf.sample(s.wi, 0.999, Vec2::ZERO, RAD).expect("refraction back");
            assert!((back.wi - wo).length() < 1e-5);
            assert!(close(back.pdf_w_fwd, s.pdf_w_rev, 1e-5));
            assert!(close(back.pdf_w_rev, s.pdf_w_fwd, 1e-5));
        }
    }
}

#[test]
fn dielectric_radiance_mode_scales_refraction_by_inverse_eta_squared() {
    let ior = 1.5f32;
    let tint = Rgb::new(0.9, 0.8, 0.7);
    let material = Material::Dielectric { ior, tint };
    let bsdf = Bsdf::new(&material, Vec3::Z, Vec3::Z);
    for theta in [0.0f32, 25.0, 40.0] {
        for outside in [true, false] {
            let wo = if outside { spherical(theta, 10.0) } else { -spherical(theta, 10.0) };
            let r = bsdf.sample(wo, 0.999, Vec2::ZERO, RAD).expect("refraction");
            let i = bsdf.sample(wo, 0.999, Vec2::ZERO, IMP).expect("refraction");
            // wo outside: light comes from inside the glass (n = η) to the camera's side
            // (n = 1), so radiance drops by 1/η²; the other way it grows by η².
            let expected = if outside { 1.0 / (ior * ior) } else { ior * ior };
            assert!(close_rgb(r.f, i.f * expected, 1e-5), "{r:?} {i:?}");
            assert!(close_rgb(i.f * i.wi.z.abs() / i.pdf_w_fwd, tint, 1e-5));
            // The sample says which scaling it carries (Russian roulette divides it out).
            assert!(close(r.radiance_scale, expected, 1e-6) && i.radiance_scale == 1.0);
            // Reflection is the same in both modes.
            let rr = bsdf.sample(wo, 0.0, Vec2::ZERO, RAD).expect("reflection");
            let ri = bsdf.sample(wo, 0.0, Vec2::ZERO, IMP).expect("reflection");
            assert_eq!(rr.f, ri.f);
            assert_eq!((rr.radiance_scale, ri.radiance_scale), (1.0, 1.0));
        }
    }
    // Physics: in thermal equilibrium radiance is n² L0 in a medium of index n (basic radiance
    // L/n² is constant), so the radiance gathered at any wo — reflected from wo's medium plus
    // refracted from the other — must again be n_wo² L0.
    let clear = Material::Dielectric { ior, tint: Rgb::ONE };
    let bsdf = Bsdf::new(&clear, Vec3::Z, Vec3::Z);
    for theta in [0.0f32, 20.0, 35.0, 41.0, 50.0, 80.0] {
        for outside in [true, false] {
            let wo = if outside { spherical(theta, 10.0) } else { -spherical(theta, 10.0) };
            let n2 = |w: Vec3| if w.z > 0.0 { 1.0 } else { ior * ior };
            let mut gathered = 0.0;
            for u_lobe in [0.0, 0.999_999] {
                if let Some(s) = bsdf.sample(wo, u_lobe, Vec2::ZERO, RAD) {
                    // E[f |cos| / pdf · L] summed over the two lobes = Σ f |cos| L.
                    gathered += s.f.x * s.wi.z.abs() * n2(s.wi);
                    if s.pdf_w_fwd == 1.0 {
                        break; // total internal reflection: a single lobe
                    }
                }
            }
            assert!(close(gathered, n2(wo), 1e-4), "θ {theta} outside {outside}: {gathered}");
        }
    }
}

#[test]
fn albedo_hints_are_the_nominal_reflectances() {
    let cases = [
        (Material::Diffuse { albedo: gray(0.5) }, gray(0.5)),
        (Material::Glossy { diffuse: gray(0.25), specular: gray(0.5), exponent: 10.0 }, gray(0.75)),
        (ggx(gray(0.7), 0.2), gray(0.7)),
        (Material::Mirror { reflectance: gray(0.8) }, gray(0.8)),
        (Material::Dielectric { ior: 1.5, tint: gray(0.95) }, gray(0.95)),
    ];
    for (m, hint) in cases {
        assert_eq!(Bsdf::new(&m, Vec3::Z, Vec3::Z).albedo_hint(), hint);
    }
}
