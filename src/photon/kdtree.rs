//! A kd-tree over positioned items, rebuilt every iteration, for fixed-radius queries.
//!
//! # Layout
//!
//! The tree is *implicit*: no nodes, no child pointers, no per-node ranges are stored. It is
//! the in-order (sorted-array) layout of a median-split tree:
//!
//! * the node covering the index range `lo..hi` of the storage is the item at
//!   `mid = lo + (hi − lo) / 2`; its left subtree is `lo..mid` and its right subtree
//!   `mid + 1..hi`, the root covering `0..len`;
//! * every item in `lo..mid` has coordinate `≤` the node's along the node's split axis, every
//!   item in `mid + 1..hi` has coordinate `≥` it;
//! * a range of at most [`LEAF_SIZE`] items is a leaf bucket, scanned linearly.
//!
//! Two parallel arrays, indexed by storage position, hold the tree:
//!
//! * `items: Vec<T>` — the caller's items, in tree order;
//! * `nodes: Vec<Node>` — per item its position and, at internal nodes, the split axis
//!   (0 = x, 1 = y, 2 = z), packed in 16 aligned bytes: everything a traversal reads, so a
//!   query touches one 16-byte record per visited item (four per cache line) instead of a
//!   whole photon, and reads the payload only of the items it returns.
//!
//! That is 16 bytes per item on top of the items, with no per-node allocation (plus 1 byte
//! per item of build scratch kept for the next rebuild). Every subtree is a contiguous range,
//! so the bottom levels of a query — most of its work — scan consecutive memory, and items
//! close in space are close in storage. The items need not hold their position: with
//! [`KdTree::build_with`] they can be small references into the caller's own store (the
//! renderer's photons are 8-byte references to its light vertices).
//!
//! # Build
//!
//! Median splits with `select_nth_unstable_by` along the axis of largest extent of the range's
//! items, O(n log n) overall, on the 16-byte nodes themselves (position, and the index of the
//! item in the build input until the split axis replaces it), rather than on the items; the
//! two halves of every range of at least [`PARALLEL_MIN`] nodes are built with `rayon::join`.
//! The items are then cloned into tree order in one parallel O(n) gather. The build is
//! deterministic: the layout does not depend on the number of threads.
//!
//! Items with a non-finite position are dropped at build (see the module
//! [contract](super#the-query-contract-both-structures)).

use super::gather::{gather_into, map_into};
use super::{query_radius_sq, within_radius_a, Positioned};
use glam::{Vec3, Vec3A};
use rayon::prelude::*;

/// Ranges of at most this many items are leaves, scanned without further splits.
pub const LEAF_SIZE: usize = 16;

/// Ranges of at least this many keys build their two halves in parallel.
pub const PARALLEL_MIN: usize = 1 << 12;

/// Depth bound of the traversal stack: every level halves the range, so a tree over `n` items
/// is at most ⌈log2 n⌉ ≤ 64 levels deep and a traversal holds at most one pending range per
/// level.
const STACK_DEPTH: usize = usize::BITS as usize;

/// A stored position and, at an internal node, its split axis: what a traversal reads. While
/// the tree is built, `tag` holds the index of the node's item in the build input instead.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Node {
    p: [f32; 3],
    tag: u32,
}

/// An implicit median-split kd-tree over `T` (see the [module docs](self) for the layout).
#[derive(Clone, Debug)]
pub struct KdTree<T> {
    items: Vec<T>,
    nodes: Vec<Node>,
    /// Build scratch (the split axes) kept so that rebuilding does not allocate.
    axes: Vec<u8>,
}

impl<T> Default for KdTree<T> {
    fn default() -> Self {
        KdTree { items: Vec::new(), nodes: Vec::new(), axes: Vec::new() }
    }
}

impl<T: Positioned + Clone + Send + Sync> KdTree<T> {
    /// An empty tree, to be filled by [`build_into`](Self::build_into).
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds the tree over `items`, dropping those with a non-finite position.
    ///
    /// # Panics
    /// If `items` holds more than `u32::MAX` items.
    pub fn build(mut items: Vec<T>) -> Self {
        let mut tree = Self::new();
        tree.build_into(&mut items);
        tree
    }

    /// Rebuilds the tree over the contents of `items`, reusing the tree's allocations, and
    /// leaves `items` empty with its capacity, ready to be refilled: a renderer that rebuilds
    /// every iteration from the same buffer reaches a steady state without allocation.
    /// Items with a non-finite position are dropped.
    ///
    /// The items are cloned into tree order (a parallel gather, several times faster than
    /// moving them in place along the permutation's cycles), so the build briefly holds two
    /// copies of them.
    ///
    /// # Panics
    /// If `items` holds more than `u32::MAX` items.
    pub fn build_into(&mut self, items: &mut Vec<T>) {
        self.build_with(items, T::position);
    }
}

impl<T: Clone + Send + Sync> KdTree<T> {
    /// [`build_into`](KdTree::build_into) for items that do not carry their position:
    /// `position` gives it (for references into a store of the caller's).
    ///
    /// # Panics
    /// If `items` holds more than `u32::MAX` items.
    pub fn build_with(&mut self, items: &mut Vec<T>, position: impl Fn(&T) -> Vec3 + Sync) {
        let n = items.len();
        assert!(u32::try_from(n).is_ok(), "KdTree holds at most u32::MAX items, got {n}");
        map_into(
            items,
            |i, item| Node { p: position(item).to_array(), tag: i as u32 },
            &mut self.nodes,
        );
        let finite = |k: &Node| k.p.iter().all(|c| c.is_finite());
        if !all(&self.nodes, finite) {
            self.nodes.retain(finite);
        }

        self.axes.clear();
        self.axes.resize(self.nodes.len(), 0);
        build_range(&mut self.nodes, &mut self.axes);

        gather_into(items, &self.nodes, |k| k.tag as usize, &mut self.items);
        items.clear();
        let axes = &self.axes;
        if self.nodes.len() >= PARALLEL_MIN {
            self.nodes.par_iter_mut().zip(axes).for_each(|(node, &a)| node.tag = u32::from(a));
        } else {
            self.nodes.iter_mut().zip(axes).for_each(|(node, &a)| node.tag = u32::from(a));
        }
    }
}

/// Whether `pred` holds for every key (in parallel for large inputs).
fn all(keys: &[Node], pred: impl Fn(&Node) -> bool + Sync + Send) -> bool {
    if keys.len() >= PARALLEL_MIN {
        keys.par_iter().all(pred)
    } else {
        keys.iter().all(pred)
    }
}

impl<T> KdTree<T> {
    /// Number of items stored (those of the build input with a finite position).
    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The stored items, in tree order.
    pub fn items(&self) -> &[T] {
        &self.items
    }

    /// Calls `f` for every item with `|position − center|² ≤ radius²` (inclusive, squared
    /// Euclidean, `radius` in scene units; see the [contract](super#the-query-contract-both-structures)).
    /// Does not allocate: the traversal keeps its pending ranges in a fixed stack array.
    pub fn for_each_within(&self, center: Vec3, radius: f32, mut f: impl FnMut(&T)) {
        let Some(r2) = query_radius_sq(center, radius) else { return };
        let c = Vec3A::from(center);
        let c_axes = center.to_array();
        let mut stack = [(0usize, 0usize); STACK_DEPTH];
        let mut depth = 0;
        let (mut lo, mut hi) = (0, self.nodes.len());
        loop {
            if hi - lo <= LEAF_SIZE {
                for (node, item) in self.nodes[lo..hi].iter().zip(&self.items[lo..hi]) {
                    if within_radius_a(Vec3A::from_array(node.p), c, r2) {
                        f(item);
                    }
                }
                if depth == 0 {
                    return;
                }
                depth -= 1;
                (lo, hi) = stack[depth];
                continue;
            }
            let mid = lo + (hi - lo) / 2;
            let node = self.nodes[mid];
            let p = Vec3A::from_array(node.p);
            if within_radius_a(p, c, r2) {
                f(&self.items[mid]);
            }
            let axis = (node.tag as usize).min(2);
            // Signed distance from the split plane; the far side's items are at least |d| away
            // along this axis, hence (squared, in f32, monotonically) at least d² away in all.
            let d = c_axes[axis] - node.p[axis];
            let (near, far) =
                if d <= 0.0 { ((lo, mid), (mid + 1, hi)) } else { ((mid + 1, hi), (lo, mid)) };
            if d * d <= r2 {
                stack[depth] = far;
                depth += 1;
            }
            (lo, hi) = near;
        }
    }

    /// Number of items [`for_each_within`](Self::for_each_within) would visit.
    pub fn count_within(&self, center: Vec3, radius: f32) -> usize {
        let mut count = 0;
        self.for_each_within(center, radius, |_| count += 1);
        count
    }
}

/// Splits `keys` at its median along its widest axis, records the axis, and recurses into the
/// halves (in parallel for large ranges). `axes` is the slice of the axis array at the same
/// positions.
fn build_range(keys: &mut [Node], axes: &mut [u8]) {
    let n = keys.len();
    if n <= LEAF_SIZE {
        return;
    }
    let axis = widest_axis(keys);
    let mid = n / 2;
    // The coordinates are finite (non-finite items were dropped), so `<` is a total order (up
    // to −0 = +0, which the split invariant does not distinguish either), and it is one
    // comparison instruction where `total_cmp` is several.
    let by = |axis: usize| move |a: &Node, b: &Node| cmp_finite(a.p[axis], b.p[axis]);
    match axis {
        0 => keys.select_nth_unstable_by(mid, by(0)),
        1 => keys.select_nth_unstable_by(mid, by(1)),
        _ => keys.select_nth_unstable_by(mid, by(2)),
    };
    axes[mid] = axis as u8;
    let (left, rest) = keys.split_at_mut(mid);
    let right = &mut rest[1..];
    let (axes_left, axes_rest) = axes.split_at_mut(mid);
    let axes_right = &mut axes_rest[1..];
    if n >= PARALLEL_MIN {
        rayon::join(|| build_range(left, axes_left), || build_range(right, axes_right));
    } else {
        build_range(left, axes_left);
        build_range(right, axes_right);
    }
}

/// The order of two finite coordinates.
#[inline(always)]
fn cmp_finite(a: f32, b: f32) -> std::cmp::Ordering {
    a.partial_cmp(&b).unwrap_or(std::cmp::Ordering::Equal)
}

/// The axis along which the keys' bounding box is largest (ties: the lowest axis).
fn widest_axis(keys: &[Node]) -> usize {
    let mut lo = Vec3A::splat(f32::INFINITY);
    let mut hi = Vec3A::splat(f32::NEG_INFINITY);
    for k in keys {
        let p = Vec3A::from_array(k.p);
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let e = hi - lo;
    if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photon::test_support::*;

    fn check(items: &[Item], queries: &[(Vec3, f32)]) {
        let tree = KdTree::build(items.to_vec());
        let within = |center, radius| {
            let mut found = Vec::new();
            tree.for_each_within(center, radius, |it: &Item| found.push(it.id));
            found
        };
        let count = |center, radius| tree.count_within(center, radius);
        let (kept, len, is_empty) = (tree.items(), tree.len(), tree.is_empty());
        let index = IndexUnderTest { kept, len, is_empty, within: &within, count: &count };
        check_index(&index, items, queries, "");
    }

    #[test]
    fn matches_brute_force_uniform() {
        for (n, seed) in [(0, 1), (1, 2), (2, 3), (3, 4), (7, 5), (1000, 6), (100_000, 7)] {
            let items = uniform_items(n, seed);
            check(&items, &queries_for(&items, seed));
        }
    }

    #[test]
    fn matches_brute_force_clustered() {
        for (n, seed) in [(1, 11), (2, 12), (3, 13), (7, 14), (1000, 15), (100_000, 16)] {
            for items in clustered_sets(n, seed) {
                check(&items, &queries_for(&items, seed));
            }
        }
    }

    #[test]
    fn handles_non_finite_positions() {
        for (n, seed) in [(1, 21), (3, 22), (7, 23), (1000, 24), (20_000, 25)] {
            let items = with_non_finite(uniform_items(n, seed), seed);
            let tree = KdTree::build(items.clone());
            assert!(tree.items().iter().all(|it| it.p.is_finite()));
            let mut queries = queries_for(&items, seed);
            queries.push((Vec3::ZERO, f32::INFINITY));
            queries.push((Vec3::new(f32::INFINITY, 0.0, 0.0), 1.0));
            queries.push((Vec3::new(f32::NAN, 0.0, 0.0), 1.0));
            queries.push((Vec3::new(f32::INFINITY, 0.0, 0.0), f32::INFINITY));
            queries.push((Vec3::new(0.0, f32::NEG_INFINITY, 0.0), 1e30)); // radius² overflows
            queries.push((Vec3::splat(0.5), 1e30));
            check(&items, &queries);
            assert_eq!(tree.count_within(Vec3::ZERO, f32::INFINITY), tree.len());
        }
        let all_bad = vec![Item { id: 0, p: Vec3::NAN }, Item { id: 1, p: Vec3::INFINITY }];
        let tree = KdTree::build(all_bad);
        assert!(tree.is_empty());
        assert_eq!(tree.count_within(Vec3::ZERO, f32::INFINITY), 0);
    }

    #[test]
    fn invalid_queries_match_nothing() {
        let tree = KdTree::build(uniform_items(100, 31));
        assert_eq!(tree.count_within(Vec3::splat(0.5), -1.0), 0);
        assert_eq!(tree.count_within(Vec3::splat(0.5), f32::NAN), 0);
        assert_eq!(tree.count_within(Vec3::NAN, 10.0), 0);
        assert_eq!(tree.count_within(Vec3::splat(0.5), 10.0), 100);
    }

    #[test]
    fn parallel_build_equals_sequential() {
        let items = uniform_items(100_000, 41);
        let mut clustered = clustered_sets(60_000, 42);
        clustered.push(items);
        for items in clustered {
            let sequential = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .expect("thread pool")
                .install(|| KdTree::build(items.clone()));
            let parallel = rayon::ThreadPoolBuilder::new()
                .num_threads(4)
                .build()
                .expect("thread pool")
                .install(|| KdTree::build(items.clone()));
            for (center, radius) in queries_for(&items, 43) {
                let mut a = Vec::new();
                sequential.for_each_within(center, radius, |it| a.push(it.id));
                let mut b = Vec::new();
                parallel.for_each_within(center, radius, |it| b.push(it.id));
                a.sort_unstable();
                b.sort_unstable();
                assert_eq!(a, b);
            }
            // The build is deterministic: the very same layout.
            let ids = |t: &KdTree<Item>| t.items().iter().map(|it| it.id).collect::<Vec<_>>();
            assert_eq!(ids(&sequential), ids(&parallel));
        }
    }

    #[test]
    fn rebuild_reuses_and_hands_back_buffers() {
        let mut tree = KdTree::new();
        let mut buffer = uniform_items(5000, 51);
        tree.build_into(&mut buffer);
        assert!(buffer.is_empty());
        assert_eq!(tree.len(), 5000);
        buffer.extend(uniform_items(3000, 52));
        let next = buffer.clone();
        tree.build_into(&mut buffer);
        assert!(buffer.is_empty() && buffer.capacity() >= 3000, "buffer keeps its capacity");
        check_tree_against(&tree, &next, &queries_for(&next, 53));
        tree.build_into(&mut Vec::new());
        assert!(tree.is_empty());
        assert_eq!(tree.count_within(Vec3::ZERO, f32::INFINITY), 0);
    }

    fn check_tree_against(tree: &KdTree<Item>, items: &[Item], queries: &[(Vec3, f32)]) {
        for &(center, radius) in queries {
            let mut found = Vec::new();
            tree.for_each_within(center, radius, |it| found.push(it.id));
            found.sort_unstable();
            assert_eq!(found, brute_force(items, center, radius));
        }
    }

    #[test]
    fn builds_over_references_into_a_store() {
        let store = with_non_finite(uniform_items(20_000, 61), 61);
        let mut refs: Vec<u32> = (0..store.len() as u32).collect();
        let mut tree = KdTree::default();
        tree.build_with(&mut refs, |&i| store[i as usize].p);
        assert!(refs.is_empty());
        let finite = finite_items(&store);
        for (center, radius) in queries_for(&store, 62) {
            let mut found = Vec::new();
            tree.for_each_within(center, radius, |&i| found.push(store[i as usize].id));
            found.sort_unstable();
            assert_eq!(found, brute_force(&finite, center, radius));
        }
        // The very layout of a tree over the items themselves.
        let by_value = KdTree::build(store.clone());
        let ids: Vec<u32> = tree.items().iter().map(|&i| store[i as usize].id).collect();
        assert_eq!(ids, by_value.items().iter().map(|it| it.id).collect::<Vec<_>>());
    }

    #[test]
    fn traversal_depth_fits_the_stack() {
        // Many duplicates split badly in no axis; the depth bound is by count, not geometry.
        let items: Vec<Item> = (0..50_000).map(|id| Item { id, p: Vec3::splat(1.0) }).collect();
        let tree = KdTree::build(items);
        assert_eq!(tree.count_within(Vec3::splat(1.0), 0.0), 50_000);
        assert_eq!(tree.count_within(Vec3::splat(1.0 + 1e-3), 1e-4), 0);
    }
}
