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

/// Whether `c` is finite and not zero in every channel (`c != 0 && c.is_finite()`, in fewer
/// instructions: one vector compare says whether any channel is non-zero): what a connection
/// needs to be worth a shadow ray and a splat to be worth its occlusion query.
#[inline]
pub fn contributes(c: Rgb) -> bool {
    all_finite(c) && c.cmpne(Rgb::ZERO).any()
}

/// The largest channel, the usual Russian-roulette survival probability.
pub fn max_component(c: Rgb) -> f32 {
    c.max_element()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cheap tests decide as glam's `is_finite` and `!= ZERO` do, edge cases included.
    #[test]
    fn finiteness_tests_agree_with_glam() {
        let values = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            f32::MIN_POSITIVE,
            1e-45,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        for &x in &values {
            for &y in &values {
                for &z in &values {
                    let c = Rgb::new(x, y, z);
                    assert_eq!(all_finite(c), c.is_finite(), "{c:?}");
                    assert_eq!(contributes(c), c != Rgb::ZERO && c.is_finite(), "{c:?}");
                }
            }
        }
    }
}
