//! Random numbers and the warps that turn them into directions and points.
//!
//! Every random stream is keyed by what it samples — (seed, iteration, stream kind, index,
//! e.g. the pixel) — never by thread, so images do not depend on the number of threads.

use crate::spectrum::{max_component, Rgb};
use glam::{Vec2, Vec3};
use rand_core::{RngCore, SeedableRng};
use std::f32::consts::{FRAC_1_PI, PI};

/// Which family of paths a random stream drives, so the streams of one pixel never overlap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    Camera = 1,
    Light = 2,
    Test = 3,
}

/// A PCG32 generator whose state and stream are derived from the key.
#[derive(Debug, Clone)]
pub struct Sampler {
    rng: rand_pcg::Pcg32,
}

/// SplitMix64's finaliser: a bijective mix so neighbouring keys give unrelated seeds.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Sampler {
    pub fn new(seed: u64, iteration: u64, stream: Stream, index: u64) -> Sampler {
        let state = mix(mix(mix(seed ^ 0x9e37_79b9_7f4a_7c15) ^ iteration) ^ index);
        let stream_id = mix(state ^ (stream as u64));
        Sampler { rng: rand_pcg::Pcg32::new(state, stream_id) }
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        // 24 random bits: every value exactly representable and strictly below 1.
        (self.rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    #[inline]
    pub fn next_2d(&mut self) -> Vec2 {
        Vec2::new(self.next_f32(), self.next_f32())
    }

    /// For tests and tools that want a seeded generator without the (iteration, index) key.
    pub fn from_seed(seed: u64) -> Sampler {
        Sampler { rng: rand_pcg::Pcg32::seed_from_u64(seed) }
    }
}

/// Russian roulette starts at this path length (segments): short paths carry the most energy
/// and are cheap, so they are never cut.
pub const ROULETTE_START: u32 = 3;

/// Russian roulette after a scattering with sample weight `weight` (f·|cos|/pdf, without the
/// sample's radiance scaling: divide `BsdfSample::radiance_scale` out) on a path of
/// `path_length` segments: the survival probability if the path goes on (divide its
/// throughput by it), `None` if it ends. From [`ROULETTE_START`] on, one number is drawn.
///
/// One rule for every sub-path, view or light: survival = min(1, the weight's largest
/// channel), the vertex's own albedo estimate, so a path ends at the rate its energy decays.
/// It does not look at the throughput so far: on a light sub-path that carries the light's
/// power, whose scale is arbitrary. The radiance scaling of a refraction is no such decay
/// (the path's crossing back out undoes it), hence the division.
pub fn russian_roulette(path_length: u32, weight: Rgb, sampler: &mut Sampler) -> Option<f32> {
    if path_length < ROULETTE_START {
        return Some(1.0);
    }
    let survive = max_component(weight).min(1.0);
    (sampler.next_f32() < survive).then_some(survive)
}

/// Cosine-weighted direction in the upper hemisphere (local frame, +z up); pdf = cos θ / π.
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// Shirley–Chiu concentric map of the unit square onto the unit disk.
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, PI / 4.0 * (o.y / o.x))
    } else {
        (o.y, PI / 2.0 - PI / 4.0 * (o.x / o.y))
    };
    r * Vec2::new(theta.cos(), theta.sin())
}

/// Uniform direction on the unit sphere; pdf = 1 / (4π).
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

pub const UNIFORM_SPHERE_PDF: f32 = 1.0 / (4.0 * PI);

/// Uniform direction in the cone of half-angle acos(`cos_max`) around +z; pdf = 1/(2π(1−cos_max)).
pub fn uniform_cone(u: Vec2, cos_max: f32) -> Vec3 {
    let cos_theta = (1.0 - u.x) + u.x * cos_max;
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(sin_theta * phi.cos(), sin_theta * phi.sin(), cos_theta)
}

pub fn uniform_cone_pdf(cos_max: f32) -> f32 {
    1.0 / (2.0 * PI * (1.0 - cos_max))
}

/// Barycentric coordinates (b1, b2) uniform over a triangle (Heitz 2019's low-distortion map).
pub fn uniform_triangle(u: Vec2) -> Vec2 {
    let (b0, b1);
    if u.x < u.y {
        b0 = u.x / 2.0;
        b1 = u.y - b0;
    } else {
        b1 = u.y / 2.0;
        b0 = u.x - b1;
    }
    Vec2::new(b1, 1.0 - b0 - b1)
}

/// Up to this many bins [`Distribution1D::sample`] scans the cdf forwards instead of
/// searching it by halves.
const LINEAR_SEARCH_BINS: usize = 8;

/// A discrete distribution over indices proportional to non-negative weights.
#[derive(Debug, Clone, Default)]
pub struct Distribution1D {
    /// cdf[i] = sum of normalised weights before i; cdf.len() = n + 1, last = 1.
    cdf: Vec<f32>,
    pmf: Vec<f32>,
    total: f64,
}

impl Distribution1D {
    /// `None` when there are no weights or they sum to zero (or are not finite).
    pub fn new(weights: &[f32]) -> Option<Distribution1D> {
        let total: f64 = weights.iter().map(|&w| w.max(0.0) as f64).sum();
        if weights.is_empty() || !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut cdf = Vec::with_capacity(weights.len() + 1);
        let mut acc = 0.0f64;
        cdf.push(0.0);
        for &w in weights {
            acc += w.max(0.0) as f64;
            cdf.push((acc / total) as f32);
        }
        *cdf.last_mut().expect("non-empty") = 1.0;
        let pmf = weights.iter().map(|&w| (w.max(0.0) as f64 / total) as f32).collect();
        Some(Distribution1D { cdf, pmf, total })
    }

    pub fn len(&self) -> usize {
        self.pmf.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pmf.is_empty()
    }

    pub fn total(&self) -> f64 {
        self.total
    }

    /// An index with probability `pmf(index)`, and `u` rescaled to [0, 1) within its bin.
    #[inline]
    pub fn sample(&self, u: f32) -> (usize, f32) {
        // First i with cdf[i + 1] > u (skipping zero-weight bins), at most the last bin.
        let cdf = &self.cdf[..];
        let last = cdf.len() - 2;
        let (i, lower, upper) = if last < LINEAR_SEARCH_BINS {
            // A scene's few lights: a forward scan costs a compare per bin passed, where the
            // binary search and its clamp cost ~20 instructions even for two bins. The cdf is
            // non-decreasing, so `c <= u` holds on a prefix and both find the same index. The
            // scan carries the bin's bounds along, which spares their bounds checks.
            let (mut i, mut lower, mut upper) = (0, cdf[0], cdf[1]);
            while i < last && upper <= u {
                i += 1;
                lower = upper;
                upper = cdf[i + 1];
            }
            (i, lower, upper)
        } else {
            let i = cdf[1..].partition_point(|&c| c <= u).min(last);
            (i, cdf[i], cdf[i + 1])
        };
        let width = upper - lower;
        let rescaled =
            if width > 0.0 { ((u - lower) / width).clamp(0.0, 0.999_999_94) } else { 0.0 };
        (i, rescaled)
    }

    pub fn pmf(&self, index: usize) -> f32 {
        self.pmf[index]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn russian_roulette_keeps_short_paths_and_survives_at_the_weights_rate() {
        let mut s = Sampler::new(4, 0, Stream::Light, 0);
        let mut untouched = Sampler::new(4, 0, Stream::Light, 0);
        let weight = Rgb::new(0.25, 0.1, 0.05);
        assert_eq!(russian_roulette(ROULETTE_START - 1, weight, &mut s), Some(1.0));
        assert_eq!(s.next_f32(), untouched.next_f32(), "no number drawn before the start");
        // White or brighter samples always survive.
        assert_eq!(russian_roulette(ROULETTE_START, Rgb::splat(1.5), &mut s), Some(1.0));
        let n = 40_000;
        let kept: Vec<f32> =
            (0..n).filter_map(|_| russian_roulette(ROULETTE_START, weight, &mut s)).collect();
        assert!(kept.iter().all(|&p| p == 0.25), "the survival is the largest channel");
        let rate = kept.len() as f64 / n as f64;
        let se = (0.25f64 * 0.75 / n as f64).sqrt();
        assert!((rate - 0.25).abs() < 4.0 * se, "survived {rate}, expected 0.25 ± {se}");
    }

    #[test]
    fn streams_are_keyed_not_shared() {
        let a: Vec<f32> = {
            let mut s = Sampler::new(1, 2, Stream::Camera, 3);
            (0..4).map(|_| s.next_f32()).collect()
        };
        let mut same = Sampler::new(1, 2, Stream::Camera, 3);
        assert!(a.iter().all(|&x| x == same.next_f32()));
        let mut other = Sampler::new(1, 2, Stream::Light, 3);
        assert!(a.iter().any(|&x| x != other.next_f32()));
        let mut next_pixel = Sampler::new(1, 2, Stream::Camera, 4);
        assert!(a.iter().any(|&x| x != next_pixel.next_f32()));
    }

    #[test]
    fn warps_stay_in_their_domains() {
        let mut s = Sampler::from_seed(5);
        for _ in 0..10_000 {
            let u = s.next_2d();
            assert!(cosine_hemisphere(u).z >= 0.0);
            assert!((uniform_sphere(u).length() - 1.0).abs() < 1e-4);
            assert!(uniform_cone(u, 0.9).z >= 0.9 - 1e-5);
            let b = uniform_triangle(u);
            assert!(b.x >= 0.0 && b.y >= 0.0 && b.x + b.y <= 1.0 + 1e-6);
        }
    }

    #[test]
    fn cosine_hemisphere_mean_cosine_is_two_thirds() {
        // E[cos θ] under pdf cos θ / π is 2/3; the standard deviation of cos θ is sqrt(1/2 - 4/9).
        let mut s = Sampler::from_seed(11);
        let n = 100_000;
        let mean: f64 =
            (0..n).map(|_| cosine_hemisphere(s.next_2d()).z as f64).sum::<f64>() / n as f64;
        let se = (0.5f64 - 4.0 / 9.0).sqrt() / (n as f64).sqrt();
        assert!((mean - 2.0 / 3.0).abs() < 4.0 * se, "mean {mean}");
    }

    /// The search before the forward scan, kept to check the scan against it.
    fn binary_sample(d: &Distribution1D, u: f32) -> (usize, f32) {
        let i = d.cdf[1..].partition_point(|&c| c <= u).min(d.pmf.len() - 1);
        let width = d.cdf[i + 1] - d.cdf[i];
        let rescaled =
            if width > 0.0 { ((u - d.cdf[i]) / width).clamp(0.0, 0.999_999_94) } else { 0.0 };
        (i, rescaled)
    }

    #[test]
    fn distribution_sample_matches_the_binary_search_bit_for_bit() {
        let mut weights: Vec<Vec<f32>> = vec![
            vec![1.0],
            vec![0.0, 1.0],
            vec![1.0, 0.0],
            vec![1.0, 1.0],
            vec![1.0, 0.0, 0.0, 3.0, 0.0],
            vec![0.0, 0.0, 2.0],
            vec![2.0, 0.0, 0.0],
            vec![1e-30, 1.0, 1e-30],
            vec![1.0, f32::NAN, 1.0, -1.0, 1.0],
            vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            vec![1.0; 8],
            vec![1.0; 9],
            vec![0.25, 0.25, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        ];
        let mut s = Sampler::from_seed(17);
        for n in [3usize, 8, 9, 40] {
            weights.push((0..n).map(|_| (s.next_f32() * 4.0).floor()).collect());
        }
        let mut us: Vec<f32> = (0..4000).map(|_| s.next_f32()).collect();
        us.extend([0.0, -0.0, 0.25, 0.5, 0.75, 0.999_999_94, 1.0, 2.0, -1.0, f32::NAN]);
        for w in &weights {
            let Some(d) = Distribution1D::new(w) else { continue };
            // Every cdf value and its neighbours: the ties.
            let mut all = us.clone();
            for &c in &d.cdf {
                all.extend([c, c.next_down(), c.next_up()]);
            }
            for &u in &all {
                let (i, r) = d.sample(u);
                let (j, q) = binary_sample(&d, u);
                assert_eq!(i, j, "weights {w:?}, u {u}");
                assert_eq!(r.to_bits(), q.to_bits(), "weights {w:?}, u {u}");
            }
        }
    }

    #[test]
    fn distribution_samples_by_weight() {
        let d = Distribution1D::new(&[1.0, 0.0, 3.0]).unwrap();
        assert_eq!(d.pmf(1), 0.0);
        let mut counts = [0usize; 3];
        let mut s = Sampler::from_seed(3);
        let n = 40_000;
        for _ in 0..n {
            counts[d.sample(s.next_f32()).0] += 1;
        }
        assert_eq!(counts[1], 0);
        let p = counts[2] as f64 / n as f64;
        let se = (0.75f64 * 0.25 / n as f64).sqrt();
        assert!((p - 0.75).abs() < 4.0 * se, "{p}");
        assert!(Distribution1D::new(&[0.0, 0.0]).is_none());
        assert!(Distribution1D::new(&[]).is_none());
    }
}
