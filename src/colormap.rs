//! A perceptual colour map for false-colour images (σ images of `ovcm experiment`): viridis
//! (van der Walt and Smith, matplotlib), as its 11 stops at 0, 0.1, …, 1 in sRGB, linearly
//! interpolated between them. Dark purple is 0, yellow is the top of the scale.

/// Viridis at t = 0, 0.1, …, 1 (sRGB, 8 bits).
const VIRIDIS: [[u8; 3]; 11] = [
    [68, 1, 84],
    [72, 36, 117],
    [65, 68, 135],
    [53, 95, 141],
    [42, 120, 142],
    [33, 145, 140],
    [34, 168, 132],
    [68, 191, 112],
    [122, 209, 81],
    [189, 223, 38],
    [253, 231, 37],
];

/// The viridis colour of `t`, clamped to `[0, 1]`; NaN gives the colour of 0.
pub fn viridis(t: f32) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f32;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    std::array::from_fn(|c| {
        (f32::from(a[c]) + f * (f32::from(b[c]) - f32::from(a[c]))).round() as u8
    })
}

/// False-colour 8-bit sRGB pixels (`R G B` each) of `values` on the linear scale
/// `[0, scale]` → viridis `[0, 1]`; values above `scale` saturate. A scale that is not
/// positive and finite maps everything to 0.
pub fn false_colour(values: &[f32], scale: f32) -> Vec<u8> {
    let inverse = if scale.is_finite() && scale > 0.0 { 1.0 / scale } else { 0.0 };
    values.iter().flat_map(|&v| viridis(v * inverse)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_stops_and_interpolation() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[10]);
        assert_eq!(viridis(-3.0), VIRIDIS[0]);
        assert_eq!(viridis(7.0), VIRIDIS[10]);
        assert_eq!(viridis(f32::NAN), VIRIDIS[0]);
        assert_eq!(viridis(0.5), VIRIDIS[5]);
        // Halfway between the stops at 0.9 and 1.0.
        assert_eq!(viridis(0.95), [221, 227, 38]);
        // Monotonic in lightness: green rises over the whole map.
        let greens: Vec<u8> = (0..=100).map(|k| viridis(k as f32 / 100.0)[1]).collect();
        assert!(greens.windows(2).all(|w| w[0] <= w[1]), "{greens:?}");
    }

    #[test]
    fn false_colour_scales_and_saturates() {
        let px = false_colour(&[0.0, 2.0, 4.0, 100.0], 4.0);
        assert_eq!(px.len(), 12);
        assert_eq!(&px[0..3], &VIRIDIS[0]);
        assert_eq!(&px[3..6], &VIRIDIS[5]);
        assert_eq!(&px[6..9], &VIRIDIS[10]);
        assert_eq!(&px[9..12], &VIRIDIS[10]);
        assert_eq!(&false_colour(&[5.0], 0.0)[..], &VIRIDIS[0]);
    }
}
