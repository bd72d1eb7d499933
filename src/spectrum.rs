//! Colour: linear RGB in `f32`, as a SIMD-friendly glam vector.

/// Linear RGB radiance, importance, reflectance or throughput.
pub type Rgb = glam::Vec3;

/// Rec. 709 luminance, used for power-proportional selection and Russian roulette.
pub fn luminance(c: Rgb) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Whether every channel of `c` is finite, without a branch per channel: `x − x` is 0 for a
/// finite `x` and NaN for an infinity or a NaN, and a NaN makes the sum NaN. (`Vec3::is_finite`
/// is three tests that LLVM turns into integer compares of the bits and branches.)
#[inline]
#[allow(clippy::eq_op)] // `c - c` is the test
pub fn all_finite(c: Rgb) -> bool {
    (c - c).element_sum() == 0.0
}

/// The largest channel, the usual Russian-roulette survival probability.
pub fn max_component(c: Rgb) -> f32 {
    c.max_element()
}
