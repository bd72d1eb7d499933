//! The film: a width×height image accumulated over progressive iterations.
//!
//! Each iteration contributes one *estimate* per pixel, made of a camera part (eye paths,
//! connections, merges, already divided by that iteration's samples per pixel) and an optional
//! splat part (light-tracing contributions that land on arbitrary pixels, gathered by the
//! integrator into one image per iteration and already normalised). The film keeps, per pixel and in
//! `f64`:
//!
//! * `sum` — the sum of the camera parts,
//! * `splat_sum` — the sum of the splat parts,
//! * `sum_sq` — the sum of the squares of the combined estimates (camera + splat), per channel,
//! * `count` — how many estimates were accumulated.
//!
//! so that the combined mean and the variance of that mean (the iterations being independent)
//! come out directly. Pixels are row-major, row 0 at the top, matching the camera's raster
//! coordinates (x right, y down, pixel `(i, j)` covering `[i, i+1) × [j, j+1)`).
//!
//! Non-finite estimates (a NaN or an infinity in any channel of either part) never enter the
//! sums: they are skipped for that pixel and counted ([`Film::nonfinite_count`]). The pixel's
//! mean is then taken over its remaining estimates, which is why the count is kept per pixel.

use glam::DVec3;
use rayon::prelude::*;
use thiserror::Error;

use crate::image::Image;
use crate::spectrum::{all_finite, Rgb};

/// Errors from combining films.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum FilmError {
    /// The two films do not have the same resolution.
    #[error(
        "cannot merge films of different sizes: {a_width}x{a_height} and {b_width}x{b_height}"
    )]
    SizeMismatch { a_width: u32, a_height: u32, b_width: u32, b_height: u32 },
    /// Raw accumulation buffers (from a checkpoint or an EXR's layers) that cannot be a film.
    #[error("inconsistent film data: {0}")]
    InvalidParts(String),
}

/// A film's raw accumulation, to save and restore it exactly (checkpoints, EXR sum layers).
/// The buffers are row-major with one entry per pixel; see the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct FilmParts {
    pub width: u32,
    pub height: u32,
    /// Sums of the camera parts of the estimates.
    pub sum: Vec<DVec3>,
    /// Sums of the splat (light-tracing) parts.
    pub splat_sum: Vec<DVec3>,
    /// Sums of the squares of the combined estimates.
    pub sum_sq: Vec<DVec3>,
    /// Estimates accumulated per pixel.
    pub count: Vec<u64>,
    /// Iterations accumulated.
    pub iterations: u64,
    /// Estimates skipped because they were not finite.
    pub nonfinite: u64,
}

/// Pixel estimates accumulated over iterations, with enough statistics for a per-pixel
/// variance of the mean.
#[derive(Debug, Clone, PartialEq)]
pub struct Film {
    width: u32,
    height: u32,
    sum: Vec<DVec3>,
    splat_sum: Vec<DVec3>,
    sum_sq: Vec<DVec3>,
    count: Vec<u64>,
    iterations: u64,
    nonfinite: u64,
}

/// Pixels per parallel task of [`Film::add_iteration`]: a few thousand, so that the tasks
/// outweigh rayon's scheduling.
const FILM_CHUNK: usize = 4096;

fn pixel_count(width: u32, height: u32) -> usize {
    width as usize * height as usize
}

impl Film {
    /// An empty film of `width × height` pixels.
    pub fn new(width: u32, height: u32) -> Film {
        let n = pixel_count(width, height);
        Film {
            width,
            height,
            sum: vec![DVec3::ZERO; n],
            splat_sum: vec![DVec3::ZERO; n],
            sum_sq: vec![DVec3::ZERO; n],
            count: vec![0; n],
            iterations: 0,
            nonfinite: 0,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Number of pixels, `width × height`.
    pub fn len(&self) -> usize {
        self.sum.len()
    }

    /// Whether the film has no pixels.
    pub fn is_empty(&self) -> bool {
        self.sum.is_empty()
    }

    /// Accumulates one iteration. Pixel `i`'s estimate is `estimates[i] + splats[i]`; the
    /// camera part goes to `sum`, the splat part to `splat_sum`, and the square of the combined
    /// estimate to `sum_sq`. A pixel whose camera or splat part has a non-finite channel is
    /// skipped for this iteration and counted in [`Film::nonfinite_count`].
    ///
    /// # Panics
    ///
    /// If `estimates` (or `splats`, when given) does not have exactly one entry per pixel; that
    /// is a bug in the caller, not a runtime condition.
    pub fn add_iteration(&mut self, estimates: &[Rgb], splats: Option<&[Rgb]>) {
        assert_eq!(
            estimates.len(),
            self.len(),
            "Film::add_iteration: {} estimates for a {}x{} film",
            estimates.len(),
            self.width,
            self.height
        );
        if let Some(s) = splats {
            assert_eq!(
                s.len(),
                self.len(),
                "Film::add_iteration: {} splats for a {}x{} film",
                s.len(),
                self.width,
                self.height
            );
        }
        // The film pass runs between two camera passes with the other threads idle, so it is
        // split over them; each pixel's sums are its own, so the result does not depend on
        // the split.
        let skipped: u64 = self
            .sum
            .par_chunks_mut(FILM_CHUNK)
            .zip(self.splat_sum.par_chunks_mut(FILM_CHUNK))
            .zip(self.sum_sq.par_chunks_mut(FILM_CHUNK))
            .zip(self.count.par_chunks_mut(FILM_CHUNK))
            .zip(estimates.par_chunks(FILM_CHUNK))
            .enumerate()
            .map(|(chunk, ((((sum, splat_sum), sum_sq), count), estimates))| {
                let pixels = sum.iter_mut().zip(sum_sq.iter_mut()).zip(count.iter_mut());
                let mut skipped = 0;
                match splats.map(|s| &s[chunk * FILM_CHUNK..][..estimates.len()]) {
                    // Without splats (path tracing) the splat sums stay zero: adding 0 to
                    // them, and to the combined estimate, would change nothing.
                    None => {
                        for (((sum, sum_sq), count), &camera) in pixels.zip(estimates) {
                            if !all_finite(camera) {
                                skipped += 1;
                                continue;
                            }
                            let camera = camera.as_dvec3();
                            *sum += camera;
                            *sum_sq += camera * camera;
                            *count += 1;
                        }
                    }
                    Some(splats) => {
                        let pixels = pixels.zip(splat_sum.iter_mut()).zip(estimates.iter());
                        for ((((sum, sum_sq), count), splat_sum), (&camera, &splat)) in
                            pixels.zip(splats).map(|((p, e), s)| (p, (e, s)))
                        {
                            if !all_finite(camera) || !all_finite(splat) {
                                skipped += 1;
                                continue;
                            }
                            let (camera, splat) = (camera.as_dvec3(), splat.as_dvec3());
                            *splat_sum += splat;
                            let combined = camera + splat;
                            *sum += camera;
                            *sum_sq += combined * combined;
                            *count += 1;
                        }
                    }
                }
                skipped
            })
            .sum();
        self.nonfinite += skipped;
        self.iterations += 1;
    }

    /// A film from raw buffers, checked for consistency: every buffer has one entry per pixel,
    /// every sum is finite, and no pixel count exceeds the iterations.
    pub fn from_parts(parts: FilmParts) -> Result<Film, FilmError> {
        let FilmParts { width, height, sum, splat_sum, sum_sq, count, iterations, nonfinite } =
            parts;
        let n = pixel_count(width, height);
        let bad = |what: String| Err(FilmError::InvalidParts(what));
        for (name, len) in [
            ("sum", sum.len()),
            ("splat_sum", splat_sum.len()),
            ("sum_sq", sum_sq.len()),
            ("count", count.len()),
        ] {
            if len != n {
                return bad(format!("{name} has {len} entries for a {width}x{height} film"));
            }
        }
        if let Some(i) = count.iter().position(|&c| c > iterations) {
            return bad(format!(
                "pixel {i} has {} estimates but the film has only {iterations} iterations",
                count[i]
            ));
        }
        for (name, buffer) in [("sum", &sum), ("splat_sum", &splat_sum), ("sum_sq", &sum_sq)] {
            if let Some(i) = buffer.iter().position(|v| !v.is_finite()) {
                return bad(format!("{name} of pixel {i} is not finite"));
            }
        }
        Ok(Film { width, height, sum, splat_sum, sum_sq, count, iterations, nonfinite })
    }

    /// The raw accumulation (a copy), for [`Film::from_parts`].
    pub fn to_parts(&self) -> FilmParts {
        FilmParts {
            width: self.width,
            height: self.height,
            sum: self.sum.clone(),
            splat_sum: self.splat_sum.clone(),
            sum_sq: self.sum_sq.clone(),
            count: self.count.clone(),
            iterations: self.iterations,
            nonfinite: self.nonfinite,
        }
    }

    /// Per pixel, the sum of the camera parts of the estimates.
    pub fn sums(&self) -> &[DVec3] {
        &self.sum
    }

    /// Per pixel, the sum of the splat parts.
    pub fn splat_sums(&self) -> &[DVec3] {
        &self.splat_sum
    }

    /// Per pixel, the sum of the squares of the combined estimates.
    pub fn sums_of_squares(&self) -> &[DVec3] {
        &self.sum_sq
    }

    /// Number of iterations accumulated (including those of merged films).
    pub fn iterations(&self) -> u64 {
        self.iterations
    }

    /// Number of pixel estimates skipped because they were not finite.
    pub fn nonfinite_count(&self) -> u64 {
        self.nonfinite
    }

    /// Number of estimates accumulated in each pixel: [`Film::iterations`] minus the skipped
    /// non-finite ones.
    pub fn sample_counts(&self) -> &[u64] {
        &self.count
    }

    fn per_pixel(&self, f: impl Fn(usize, f64) -> DVec3) -> Vec<Rgb> {
        self.count
            .iter()
            .enumerate()
            .map(|(i, &n)| if n == 0 { Rgb::ZERO } else { f(i, n as f64).as_vec3() })
            .collect()
    }

    /// The combined (camera + splat) mean of every pixel; zero where nothing was accumulated.
    pub fn mean(&self) -> Vec<Rgb> {
        self.per_pixel(|i, n| (self.sum[i] + self.splat_sum[i]) / n)
    }

    /// The mean of the camera part alone.
    pub fn camera_mean(&self) -> Vec<Rgb> {
        self.per_pixel(|i, n| self.sum[i] / n)
    }

    /// The mean of the splat (light-tracing) part alone.
    pub fn splat_mean(&self) -> Vec<Rgb> {
        self.per_pixel(|i, n| self.splat_sum[i] / n)
    }

    /// Per pixel and channel, the unbiased sample variance s² of the combined (camera + splat)
    /// estimates of one iteration, `(sum_sq − sum²/n) / (n − 1)` in `f64`: the spread of a
    /// single iteration's estimate, not of the mean. Zero for pixels with fewer than two
    /// estimates; clamped at zero against rounding. The one place the variance is computed:
    /// [`Film::pixel_std`], [`Film::mean_pixel_std`] and [`Film::variance_of_mean`] derive
    /// from it.
    pub fn sample_variance(&self) -> Vec<DVec3> {
        self.count
            .iter()
            .enumerate()
            .map(|(i, &n)| {
                if n < 2 {
                    return DVec3::ZERO;
                }
                let n = n as f64;
                let total = self.sum[i] + self.splat_sum[i];
                ((self.sum_sq[i] - total * total / n) / (n - 1.0)).max(DVec3::ZERO)
            })
            .collect()
    }

    /// The σ image of the chapter's Figure 31-6: per pixel and channel, the sample standard
    /// deviation √s² of one iteration's estimate ([`Film::sample_variance`]).
    pub fn pixel_std(&self) -> Vec<Rgb> {
        self.sample_variance().iter().map(|v| v.map(f64::sqrt).as_vec3()).collect()
    }

    /// s̄: the image mean of [`Film::pixel_std`] over pixels and channels — the σ image reduced
    /// to one number. Zero before two iterations.
    pub fn mean_pixel_std(&self) -> f64 {
        let variance = self.sample_variance();
        if variance.is_empty() {
            return 0.0;
        }
        let total: f64 = variance.iter().map(|v| v.map(f64::sqrt).element_sum() / 3.0).sum();
        total / variance.len() as f64
    }

    /// Per pixel and channel, [`Film::sample_variance`] divided by the number of estimates: an
    /// estimate of the variance of [`Film::mean`] (the iterations being independent). Zero for
    /// pixels with fewer than two estimates.
    pub fn variance_of_mean(&self) -> Vec<Rgb> {
        self.sample_variance()
            .iter()
            .zip(&self.count)
            .map(|(v, &n)| if n < 2 { Rgb::ZERO } else { (*v / n as f64).as_vec3() })
            .collect()
    }

    /// The combined mean as an image.
    pub fn to_image(&self) -> Image {
        Image { width: self.width, height: self.height, pixels: self.mean() }
    }

    /// Adds another film's accumulation into this one (e.g. the parts of a distributed render).
    /// The result is as if all iterations of both had been added to one film.
    pub fn merge(&mut self, other: &Film) -> Result<(), FilmError> {
        if self.width != other.width || self.height != other.height {
            return Err(FilmError::SizeMismatch {
                a_width: self.width,
                a_height: self.height,
                b_width: other.width,
                b_height: other.height,
            });
        }
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            *a += *b;
        }
        for (a, b) in self.splat_sum.iter_mut().zip(&other.splat_sum) {
            *a += *b;
        }
        for (a, b) in self.sum_sq.iter_mut().zip(&other.sum_sq) {
            *a += *b;
        }
        for (a, b) in self.count.iter_mut().zip(&other.count) {
            *a += *b;
        }
        self.iterations += other.iterations;
        self.nonfinite += other.nonfinite;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rgb(r: f32, g: f32, b: f32) -> Rgb {
        Rgb::new(r, g, b)
    }

    fn close(a: Rgb, b: Rgb, tol: f32) -> bool {
        (a - b).abs().max_element() <= tol
    }

    #[test]
    fn mean_and_variance_with_splats_match_hand_computation() {
        // 2x1 film, three iterations.
        let mut film = Film::new(2, 1);
        // Pixel 0 combined estimates (red channel): 1+0, 2+1, 4+2 = 1, 3, 6.
        // Pixel 1: camera only in channel G: 0.5, 0.5, 0.5 -> variance 0.
        film.add_iteration(&[rgb(1.0, 0.0, 0.0), rgb(0.0, 0.5, 0.0)], None);
        film.add_iteration(
            &[rgb(2.0, 0.0, 0.0), rgb(0.0, 0.5, 0.0)],
            Some(&[rgb(1.0, 0.0, 3.0), Rgb::ZERO]),
        );
        film.add_iteration(
            &[rgb(4.0, 0.0, 0.0), rgb(0.0, 0.5, 0.0)],
            Some(&[rgb(2.0, 0.0, 0.0), Rgb::ZERO]),
        );
        assert_eq!(film.iterations(), 3);
        let mean = film.mean();
        // Pixel 0: R mean (1+3+6)/3 = 10/3; B: (0+3+0)/3 = 1.
        assert!(close(mean[0], rgb(10.0 / 3.0, 0.0, 1.0), 1e-6), "{:?}", mean[0]);
        assert!(close(mean[1], rgb(0.0, 0.5, 0.0), 1e-7), "{:?}", mean[1]);
        assert!(close(film.camera_mean()[0], rgb(7.0 / 3.0, 0.0, 0.0), 1e-6));
        assert!(close(film.splat_mean()[0], rgb(1.0, 0.0, 1.0), 1e-6));
        let var = film.variance_of_mean();
        // R samples 1, 3, 6: mean 10/3, squared deviations 49/9 + 1/9 + 64/9 = 114/9,
        // s² = 114/18 = 19/3, variance of mean = 19/9.
        // B samples 0, 3, 0: mean 1, deviations 1 + 4 + 1 = 6, s² = 3, /3 = 1.
        assert!(close(var[0], rgb(19.0 / 9.0, 0.0, 1.0), 1e-5), "{:?}", var[0]);
        assert_eq!(var[1], Rgb::ZERO);
    }

    #[test]
    fn variance_of_mean_known_sequence() {
        // Samples 1..=10 in every channel: s² = 55/6, variance of the mean = 55/60.
        let mut film = Film::new(1, 1);
        assert_eq!(film.variance_of_mean()[0], Rgb::ZERO);
        film.add_iteration(&[Rgb::splat(1.0)], None);
        assert_eq!(film.variance_of_mean()[0], Rgb::ZERO, "n = 1 must give zero");
        for k in 2..=10 {
            film.add_iteration(&[Rgb::splat(k as f32)], None);
        }
        let v = film.variance_of_mean()[0];
        assert!(close(v, Rgb::splat(55.0 / 60.0), 1e-6), "{v:?}");
        assert!(close(film.mean()[0], Rgb::splat(5.5), 1e-6));
    }

    #[test]
    fn nonfinite_estimates_are_skipped_and_counted() {
        let mut film = Film::new(3, 1);
        film.add_iteration(&[rgb(1.0, 1.0, 1.0), rgb(2.0, 2.0, 2.0), rgb(3.0, 3.0, 3.0)], None);
        film.add_iteration(
            &[rgb(f32::NAN, 0.0, 0.0), rgb(4.0, 4.0, 4.0), rgb(5.0, 5.0, 5.0)],
            Some(&[Rgb::ZERO, Rgb::ZERO, rgb(0.0, f32::INFINITY, 0.0)]),
        );
        assert_eq!(film.nonfinite_count(), 2);
        assert_eq!(film.iterations(), 2);
        assert_eq!(film.sample_counts(), &[1, 2, 1]);
        let mean = film.mean();
        assert!(mean.iter().all(|m| m.is_finite()));
        assert_eq!(mean[0], Rgb::splat(1.0));
        assert_eq!(mean[1], Rgb::splat(3.0));
        assert_eq!(mean[2], Rgb::splat(3.0));
        assert!(film.variance_of_mean().iter().all(|v| v.is_finite()));
    }

    #[test]
    fn merge_equals_single_accumulation() {
        let seq = [rgb(1.0, 2.0, 3.0), rgb(0.5, 0.0, 7.0), rgb(2.0, 1.0, 0.0), rgb(9.0, 1.0, 2.0)];
        let splat = [rgb(0.25, 0.0, 0.0)];
        let mut whole = Film::new(1, 1);
        let mut a = Film::new(1, 1);
        let mut b = Film::new(1, 1);
        for (k, e) in seq.iter().enumerate() {
            whole.add_iteration(&[*e], Some(&splat));
            let part = if k < 2 { &mut a } else { &mut b };
            part.add_iteration(&[*e], Some(&splat));
        }
        a.merge(&b).unwrap();
        assert_eq!(a.iterations(), 4);
        assert!(close(a.mean()[0], whole.mean()[0], 1e-6));
        assert!(close(a.variance_of_mean()[0], whole.variance_of_mean()[0], 1e-6));
        let err = a.merge(&Film::new(2, 1)).unwrap_err();
        assert!(err.to_string().contains("1x1") && err.to_string().contains("2x1"), "{err}");
    }

    #[test]
    fn parts_round_trip_exactly_and_are_checked() {
        let mut film = Film::new(2, 1);
        film.add_iteration(
            &[rgb(0.1, 0.2, 0.3), rgb(f32::NAN, 0.0, 0.0)],
            Some(&[rgb(1e-3, 0.0, 7.0); 2]),
        );
        film.add_iteration(&[rgb(0.7, 0.2, 1e9), rgb(1.0, 2.0, 3.0)], None);
        let parts = film.to_parts();
        assert_eq!(Film::from_parts(parts.clone()).unwrap(), film);
        assert_eq!(film.sums().len(), 2);
        assert_eq!(film.splat_sums()[0].z, 7.0);
        assert_eq!(film.sums_of_squares()[1], DVec3::new(1.0, 4.0, 9.0));

        let short = FilmParts { count: vec![1], ..parts.clone() };
        assert!(Film::from_parts(short).unwrap_err().to_string().contains("count has 1"));
        let too_many = FilmParts { count: vec![3, 1], ..parts.clone() };
        assert!(Film::from_parts(too_many).unwrap_err().to_string().contains("pixel 0"));
        let mut nan = parts;
        nan.sum_sq[1].y = f64::NAN;
        assert!(Film::from_parts(nan).unwrap_err().to_string().contains("sum_sq of pixel 1"));
    }

    #[test]
    #[should_panic(expected = "estimates for a 2x2 film")]
    fn wrong_estimate_count_panics() {
        Film::new(2, 2).add_iteration(&[Rgb::ZERO; 3], None);
    }

    #[test]
    fn to_image_carries_size_and_mean() {
        let mut film = Film::new(2, 1);
        film.add_iteration(&[rgb(1.0, 2.0, 3.0), rgb(4.0, 5.0, 6.0)], None);
        let img = film.to_image();
        assert_eq!((img.width, img.height), (2, 1));
        assert_eq!(img.pixels, vec![rgb(1.0, 2.0, 3.0), rgb(4.0, 5.0, 6.0)]);
    }
}

#[cfg(test)]
mod pixel_std_tests {
    use super::*;

    #[test]
    fn mean_pixel_std_is_the_average_sample_standard_deviation() {
        // Two pixels: estimates 1, 3 (sample variance 2) and 5, 5 (0), the same on every channel.
        let mut film = Film::new(2, 1);
        assert_eq!(film.mean_pixel_std(), 0.0);
        film.add_iteration(&[Rgb::splat(1.0), Rgb::splat(5.0)], None);
        film.add_iteration(&[Rgb::splat(3.0), Rgb::splat(5.0)], None);
        let expected = (2.0f64.sqrt() + 0.0) / 2.0;
        assert!((film.mean_pixel_std() - expected).abs() < 1e-6, "{}", film.mean_pixel_std());
    }
}
