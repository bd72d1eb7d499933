//! The photon map: the light sub-path vertices of one iteration, indexed for fixed-radius
//! queries by the view vertices that merge with them (the "M" of VCM).
//!
//! [`KdTree`] is the map the renderer uses: rebuilt every iteration from a `Vec` of photons
//! (the renderer's are references into its store of light vertices, with what a merge reads
//! of each vertex, so that a merge disc's photons are read in storage order), stored as an
//! implicit median-split tree (no per-node pointers), queried without allocating.
//! [`HashGrid`] is SmallVCM's uniform hash grid (cell size 2r), kept for comparison in
//! `benches/photon_map.rs`; both answer the same query with exactly the same result.
//!
//! # The query contract (both structures)
//!
//! `for_each_within(center, radius, f)` calls `f` once for every stored item whose position `p`
//! satisfies [`within_radius`]`(p, center, radius * radius)`, i.e. `|p − center|² ≤ radius²`:
//! *inclusive*, *squared Euclidean* distance, `radius` in scene units, evaluated in `f32` by
//! that one function, so a brute-force loop over the same items calling it returns the same set.
//! The order of the calls is unspecified. A negative or NaN `radius` or a NaN `center` matches
//! nothing. Items with a non-finite position (NaN or ±∞ in any coordinate) are dropped when the
//! structure is built and are never returned.

pub mod density;
mod gather;
pub mod hash_grid;
pub mod kdtree;
#[cfg(test)]
mod test_support;

pub use hash_grid::HashGrid;
pub use kdtree::KdTree;

use glam::{Vec3, Vec3A};

/// Anything with a position in the scene: what a photon map indexes.
pub trait Positioned {
    fn position(&self) -> Vec3;
}

impl Positioned for Vec3 {
    #[inline]
    fn position(&self) -> Vec3 {
        *self
    }
}

/// The reference predicate of every photon-map query: `|p − center|² ≤ radius_sq`, computed in
/// `f32` exactly as the structures compute it (use it for brute-force checks).
#[inline]
pub fn within_radius(p: Vec3, center: Vec3, radius_sq: f32) -> bool {
    within_radius_a(Vec3A::from(p), Vec3A::from(center), radius_sq)
}

/// [`within_radius`] on the aligned vectors the structures store (bit-identical result).
#[inline(always)]
pub(crate) fn within_radius_a(p: Vec3A, center: Vec3A, radius_sq: f32) -> bool {
    (p - center).length_squared() <= radius_sq
}

/// The squared radius a query with `radius` tests against, or `None` when it matches nothing
/// (negative or NaN radius, NaN center).
#[inline]
pub(crate) fn query_radius_sq(center: Vec3, radius: f32) -> Option<f32> {
    if radius >= 0.0 && !center.is_nan() {
        Some(radius * radius)
    } else {
        None
    }
}
