//! VCM*'s photon density (Jendersie & Grosch 2018): a hashed grid counting photons over all
//! iterations so far, giving ρ(x), photons per unit area per iteration, at any surface point.
//!
//! Memory is bounded by the table size, whatever the scene: distinct cells that hash alike
//! share a counter (the discretisation and collision noise the chapter criticises VCM* for).

use glam::Vec3;

#[derive(Debug, Clone)]
pub struct PhotonDensity {
    /// Edge length of a cell.
    cell: f32,
    counts: Vec<u32>,
    /// Iterations counted so far.
    iterations: u32,
}

impl PhotonDensity {
    /// A grid of cells of edge `cell` in a table of `table_size` counters (4 bytes each).
    pub fn new(cell: f32, table_size: usize) -> PhotonDensity {
        PhotonDensity { cell: cell.max(1e-7), counts: vec![0; table_size.max(1)], iterations: 0 }
    }

    pub fn memory_bytes(&self) -> usize {
        self.counts.len() * std::mem::size_of::<u32>()
    }

    fn slot(&self, p: Vec3) -> Option<usize> {
        if !p.is_finite() {
            return None;
        }
        let c = p / self.cell;
        // Teschner et al. 2003's spatial hash.
        let h = (floor_to_i64(c.x) as u64).wrapping_mul(73_856_093)
            ^ (floor_to_i64(c.y) as u64).wrapping_mul(19_349_663)
            ^ (floor_to_i64(c.z) as u64).wrapping_mul(83_492_791);
        Some((h % self.counts.len() as u64) as usize)
    }

    /// Adds one iteration's photons.
    pub fn add_iteration(&mut self, photons: impl Iterator<Item = Vec3>) {
        for p in photons {
            if let Some(i) = self.slot(p) {
                self.counts[i] = self.counts[i].saturating_add(1);
            }
        }
        self.iterations += 1;
    }

    /// ρ at `p` on a surface with unit normal `n`: the cell's count per iteration divided by
    /// the mean area of a plane of that orientation inside a cell, h² / (|n_x| + |n_y| + |n_z|)
    /// (a cube's volume over its width along n).
    pub fn density(&self, p: Vec3, n: Vec3) -> f32 {
        let Some(i) = self.slot(p) else { return 0.0 };
        if self.iterations == 0 {
            return 0.0;
        }
        let width = n.abs().element_sum().max(1.0);
        let area = self.cell * self.cell / width;
        self.counts[i] as f32 / (self.iterations as f32 * area)
    }
}

/// ⌊x⌋ as an integer, exactly `x.floor() as i64` for every finite x (saturating alike beyond
/// i64's range), without the call into libm's `floorf` that baseline x86-64 (no SSE4.1 `roundss`)
/// makes for `f32::floor`: every light and view vertex of VCM* looks up its cell.
#[inline]
fn floor_to_i64(x: f32) -> i64 {
    let truncated = x as i64;
    // Truncation rounds towards zero: one too high for negative non-integers. (From 2^23 up
    // every f32 is an integer, so `truncated as f32` is x itself there; below i64::MIN the
    // truncation saturated, and so does the correction.)
    truncated.saturating_sub(i64::from(truncated as f32 > x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::Sampler;

    #[test]
    fn the_integer_floor_is_floor_for_every_kind_of_value() {
        let mut s = Sampler::from_seed(3);
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            1.5,
            -1.5,
            8_388_607.5,
            -8_388_607.5,
            8_388_608.0,
            -8_388_609.0,
            1e18,
            -1e18,
            1e30,
            -1e30,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1e-45,
            -1e-45,
        ];
        values.extend((0..10_000).map(|_| (s.next_f32() - 0.5) * 2e4));
        for x in values {
            assert_eq!(floor_to_i64(x), x.floor() as i64, "{x:e}");
        }
    }

    #[test]
    fn uniform_photons_on_a_plane_give_their_density() {
        // 20,000 photons per iteration uniformly on the unit square z = 0: ρ = 20,000.
        let mut grid = PhotonDensity::new(0.05, 1 << 16);
        let mut s = Sampler::from_seed(9);
        for _ in 0..4 {
            let photons: Vec<Vec3> =
                (0..20_000).map(|_| Vec3::new(s.next_f32(), s.next_f32(), 0.0)).collect();
            grid.add_iteration(photons.into_iter());
        }
        let mut total = 0.0;
        let n = 100;
        for _ in 0..n {
            // Away from the square's border cells, which it only partly covers.
            let p = Vec3::new(0.1 + 0.8 * s.next_f32(), 0.1 + 0.8 * s.next_f32(), 0.0);
            total += grid.density(p, Vec3::Z);
        }
        let mean = total / n as f32;
        // Each cell holds ~50 photons per iteration (200 in all): ~7% noise per cell, ~1% on
        // the mean of 100 cells.
        assert!((mean / 20_000.0 - 1.0).abs() < 0.05, "{mean}");
        assert_eq!(grid.density(Vec3::new(5.0, 5.0, 5.0), Vec3::Z), 0.0);
        assert_eq!(grid.density(Vec3::NAN, Vec3::Z), 0.0);
        assert_eq!(grid.memory_bytes(), 4 << 16);
    }
}
