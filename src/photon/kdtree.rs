//! A kd-tree over positioned items, rebuilt every iteration, for fixed-radius queries.
//!
//! # Layout
//!
//! The tree is *implicit* in its shape: a complete binary tree of depth `D`, the smallest with
//! `len / 2^D ≤` [`LEAF_SIZE`], whose `2^D` leaves split the storage evenly. Leaf `j` holds the
//! items at storage positions `⌊j·len / 2^D⌋ .. ⌊(j + 1)·len / 2^D⌋` (between `LEAF_SIZE / 2`
//! and `LEAF_SIZE` of them), so the subtree over leaves `a .. a + 2^h` is a contiguous range of
//! storage computed, like every leaf's, from `a` and `h` alone: no child pointers and no
//! per-node ranges are stored. Internal nodes hold no items, only a split plane:
//!
//! * `splits: Vec<Split>` — per internal node its split coordinate and axis (0 = x, 1 = y,
//!   2 = z), 8 bytes, in heap order (the root is entry 1, the children of entry `i` are `2i`
//!   and `2i + 1`, and entry `i ≥ 2^D` would be leaf `i − 2^D`), so that a descent step is
//!   `i ← 2i + (centre right of the plane)` and the far child is `i ^ 1`; every item of the
//!   left subtree has coordinate `≤` the split along its axis, every item of the right `≥` it;
//! * `nodes: Vec<Node>` — per item, in storage order, its position (16 aligned bytes): what a
//!   leaf scan reads, so a query reads the payload only of the items it returns;
//! * `items: Vec<T>` — the caller's items, in storage order.
//!
//! That is 16 bytes per item plus 8 per `LEAF_SIZE / 2`…`LEAF_SIZE` items on top of the items,
//! with no per-node allocation. A query's descent reads only the small split array (8 KB for
//! 16 k photons, cache-resident) and one comparison per level, instead of a whole item and
//! its distance test at every level as in a tree that stores an item per node; its leaf scans
//! read consecutive memory, and items close in space are close in storage. The items need not
//! hold their position: with [`KdTree::build_with`] they can be small references into the
//! caller's own store (the renderer's photons are references to its light vertices, with
//! the 40–72 bytes of the vertex that a merge reads).
//!
//! # Build
//!
//! Median splits with `select_nth_unstable_by` along the axis of largest extent of the range's
//! items, at the position where the range's two halves of leaves meet, O(n log n) overall, on
//! the 16-byte nodes themselves (position, and the index of the item in the build input),
//! rather than on the items; the two halves of every range of at least [`PARALLEL_MIN`] nodes
//! are built with `rayon::join`. The items are then cloned into storage order in one parallel
//! O(n) gather. The build is deterministic: the layout does not depend on the number of
//! threads.
//!
//! Items with a non-finite position are dropped at build (see the module
//! [contract](super#the-query-contract-both-structures)).

use super::gather::{gather_into, map_into};
use super::{query_radius_sq, within_radius_a, Positioned};
use glam::{Vec3, Vec3A, Vec4};
use rayon::prelude::*;

/// Leaves hold at most this many items (and at least half as many, unless the tree has a
/// single leaf).
pub const LEAF_SIZE: usize = 16;

/// Ranges of at least this many keys build their two halves in parallel.
pub const PARALLEL_MIN: usize = 1 << 12;

/// Depth bound of the traversal stack: a tree over at most `u32::MAX` items has at most 32
/// levels and a traversal holds at most one pending subtree per level.
const STACK_DEPTH: usize = 32;

/// A stored position. While the tree is built, `tag` holds the index of the node's item in the
/// build input (then it is left as it is: no query reads it).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Node {
    p: [f32; 3],
    tag: u32,
}

/// An internal node: its split plane.
#[derive(Clone, Copy, Debug, Default)]
struct Split {
    value: f32,
    axis: u32,
}

/// An implicit median-split kd-tree over `T` (see the [module docs](self) for the layout).
#[derive(Clone, Debug)]
pub struct KdTree<T> {
    items: Vec<T>,
    nodes: Vec<Node>,
    /// Heap order, entry 0 unused.
    splits: Vec<Split>,
    /// The splits in in-order while they are built (every subtree's are contiguous there, so
    /// the halves of a build can write theirs in parallel), kept so rebuilding does not allocate.
    splits_in_order: Vec<Split>,
    /// `D`: the tree has `2^D` leaves.
    depth: u32,
}

impl<T> Default for KdTree<T> {
    fn default() -> Self {
        KdTree {
            items: Vec::new(),
            nodes: Vec::new(),
            splits: Vec::new(),
            splits_in_order: Vec::new(),
            depth: 0,
        }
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

        let len = self.nodes.len();
        self.depth = depth_for(len);
        let leaves = 1usize << self.depth;
        self.splits_in_order.clear();
        self.splits_in_order.resize(leaves - 1, Split::default());
        build_range(&mut self.nodes, &mut self.splits_in_order, len, 0, self.depth, self.depth);
        // Into heap order (one split per ~LEAF_SIZE items: cheap next to the build).
        self.splits.clear();
        self.splits.push(Split::default());
        let in_order = &self.splits_in_order;
        self.splits.extend((1..leaves).map(|i| in_order[in_order_index(i, self.depth)]));

        gather_into(items, &self.nodes, |k| k.tag as usize, &mut self.items);
        items.clear();
    }
}

/// `D` for `len` items: the smallest depth whose `2^D` leaves hold at most [`LEAF_SIZE`] each.
fn depth_for(len: usize) -> u32 {
    let mut depth = 0;
    while len >> depth > LEAF_SIZE {
        depth += 1;
    }
    // ⌊len / 2^D⌋ ≤ LEAF_SIZE is not quite enough: the largest leaf holds ⌈len / 2^D⌉.
    if len.div_ceil(1 << depth) > LEAF_SIZE {
        depth += 1;
    }
    depth
}

/// The in-order index of the internal node with heap index `heap` (≥ 1) in a tree of depth
/// `depth`: the node at level `l` (the root's is 0), `j`-th from the left, spans leaves
/// `j·2^h .. (j + 1)·2^h` with `h = depth − l` and has in-order index `j·2^h + 2^(h−1) − 1`.
fn in_order_index(heap: usize, depth: u32) -> usize {
    let level = heap.ilog2();
    let h = depth - level;
    ((heap - (1 << level)) << h) + (1 << (h - 1)) - 1
}

/// Storage position where leaf `leaf` of a tree of `2^depth` leaves over `len` items starts.
#[inline(always)]
fn leaf_start(leaf: usize, len: usize, depth: u32) -> usize {
    ((leaf as u64 * len as u64) >> depth) as usize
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
        let (len, depth) = (self.nodes.len(), self.depth);
        let leaves = 1usize << depth;
        // Heap indices of the subtrees still to visit: below 2^29 (a tree over at most u32::MAX
        // items has at most 2^28 leaves), so u32, whose 128 bytes are zeroed in a few stores
        // where 256 bytes of usize took a call to memset on every query.
        let mut stack = [0u32; STACK_DEPTH];
        let mut pending = 0;
        let mut node = 1usize;
        loop {
            if node >= leaves {
                let leaf = node - leaves;
                let (lo, hi) = (leaf_start(leaf, len, depth), leaf_start(leaf + 1, len, depth));
                for (node, item) in self.nodes[lo..hi].iter().zip(&self.items[lo..hi]) {
                    if within_radius_a(Vec3A::from_array(node.p), c, r2) {
                        f(item);
                    }
                }
                if pending == 0 {
                    return;
                }
                pending -= 1;
                node = stack[pending] as usize;
                continue;
            }
            let split = self.splits[node];
            // Signed distance from the split plane; the far side's items are at least |d| away
            // along this axis, hence (squared, in f32, monotonically) at least d² away in all.
            let d = c_axes[(split.axis as usize).min(2)] - split.value;
            node = 2 * node + usize::from(d > 0.0);
            if d * d <= r2 {
                stack[pending] = (node ^ 1) as u32;
                pending += 1;
            }
        }
    }

    /// Number of items [`for_each_within`](Self::for_each_within) would visit.
    pub fn count_within(&self, center: Vec3, radius: f32) -> usize {
        let mut count = 0;
        self.for_each_within(center, radius, |_| count += 1);
        count
    }
}

/// Builds the subtree over leaves `first .. first + 2^height` of a tree of `2^depth` leaves over
/// `len` items: `keys` are its items' nodes, `splits` the in-order slice of its internal nodes.
/// Splits `keys` at the start of its right half of leaves, by the median along the keys'
/// widest axis, and recurses into the halves (in parallel for large ranges).
fn build_range(
    keys: &mut [Node],
    splits: &mut [Split],
    len: usize,
    first: usize,
    height: u32,
    depth: u32,
) {
    if height == 0 {
        return;
    }
    let axis = widest_axis(keys);
    let right = first + (1 << (height - 1));
    let mid = leaf_start(right, len, depth) - leaf_start(first, len, depth);
    // The coordinates are finite (non-finite items were dropped), so `<` is a total order (up
    // to −0 = +0, which the split invariant does not distinguish either), and it is one
    // comparison instruction where `total_cmp` is several.
    let by = |axis: usize| move |a: &Node, b: &Node| cmp_finite(a.p[axis], b.p[axis]);
    match axis {
        0 => keys.select_nth_unstable_by(mid, by(0)),
        1 => keys.select_nth_unstable_by(mid, by(1)),
        _ => keys.select_nth_unstable_by(mid, by(2)),
    };
    // Every key before `mid` is ≤ it along `axis`, every key from it on ≥.
    let (splits_left, rest) = splits.split_at_mut(right - first - 1);
    let (this, splits_right) = rest.split_first_mut().expect("an internal node has a split");
    *this = Split { value: keys[mid].p[axis], axis: axis as u32 };
    let (left, right_keys) = keys.split_at_mut(mid);
    let h = height - 1;
    if left.len() + right_keys.len() >= PARALLEL_MIN {
        rayon::join(
            || build_range(left, splits_left, len, first, h, depth),
            || build_range(right_keys, splits_right, len, right, h, depth),
        );
    } else {
        build_range(left, splits_left, len, first, h, depth);
        build_range(right_keys, splits_right, len, right, h, depth);
    }
}

/// The order of two finite coordinates.
#[inline(always)]
fn cmp_finite(a: f32, b: f32) -> std::cmp::Ordering {
    a.partial_cmp(&b).unwrap_or(std::cmp::Ordering::Equal)
}

/// The axis along which the keys' bounding box is largest (ties: the lowest axis).
fn widest_axis(keys: &[Node]) -> usize {
    // Each node is loaded whole, as four lanes (the fourth, its tag, is ignored): one aligned
    // 16-byte load where `Vec3A::from_array` assembled the three lanes in four instructions,
    // with two pairs of bounds so that consecutive nodes do not wait on each other's min/max.
    let lanes = |k: &Node| Vec4::from_array([k.p[0], k.p[1], k.p[2], f32::from_bits(k.tag)]);
    let (mut lo, mut hi) = (Vec4::splat(f32::INFINITY), Vec4::splat(f32::NEG_INFINITY));
    let (mut lo2, mut hi2) = (lo, hi);
    let mut pairs = keys.chunks_exact(2);
    for pair in &mut pairs {
        let (a, b) = (lanes(&pair[0]), lanes(&pair[1]));
        (lo, hi) = (lo.min(a), hi.max(a));
        (lo2, hi2) = (lo2.min(b), hi2.max(b));
    }
    for k in pairs.remainder() {
        let a = lanes(k);
        (lo, hi) = (lo.min(a), hi.max(a));
    }
    let e = hi.max(hi2) - lo.min(lo2);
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

    /// Checks the layout's invariants: leaf sizes, and every item of a subtree on its side of
    /// every split above it.
    fn check_layout(tree: &KdTree<Item>) {
        let (len, depth) = (tree.nodes.len(), tree.depth);
        assert_eq!(tree.splits.len(), 1 << depth);
        for leaf in 0..1usize << depth {
            let size = leaf_start(leaf + 1, len, depth) - leaf_start(leaf, len, depth);
            assert!(size <= LEAF_SIZE, "leaf of {size} items");
            assert!(depth == 0 || size >= LEAF_SIZE / 2, "leaf of {size} items, depth {depth}");
        }
        for heap in 1..1usize << depth {
            // The subtree of heap node `heap` spans leaves first .. first + 2^h.
            let level = heap.ilog2();
            let h = depth - level;
            let first = (heap - (1 << level)) << h;
            let right = first + (1 << (h - 1));
            assert_eq!(in_order_index(heap, depth), right - 1);
            let Split { value, axis } = tree.splits[heap];
            let at = |leaf| leaf_start(leaf, len, depth);
            let coordinate = |k: &Node| k.p[axis as usize];
            let left = &tree.nodes[at(first)..at(right)];
            let right = &tree.nodes[at(right)..at(first + (1 << h))];
            assert!(!left.is_empty() && !right.is_empty());
            assert!(left.iter().all(|k| coordinate(k) <= value));
            assert!(right.iter().all(|k| coordinate(k) >= value));
            assert!(right.iter().any(|k| coordinate(k) == value), "the split is a median");
        }
        assert!(tree.nodes.iter().zip(&tree.items).all(|(k, it)| Vec3::from_array(k.p) == it.p));
    }

    #[test]
    fn layout_invariants_hold_at_leaf_size_boundaries() {
        let mut sizes = vec![0, 1, LEAF_SIZE, LEAF_SIZE + 1, 2 * LEAF_SIZE, 2 * LEAF_SIZE + 1];
        sizes.extend([LEAF_SIZE << 10, (LEAF_SIZE << 10) + 1, (LEAF_SIZE + 1) << 10, 70_001]);
        for (k, &n) in sizes.iter().enumerate() {
            let seed = 71 + k as u64;
            let uniform = uniform_items(n, seed);
            let mut sets = clustered_sets(n, seed);
            sets.push(with_non_finite(uniform.clone(), seed));
            sets.push(uniform);
            for items in sets {
                let tree = KdTree::build(items.clone());
                check_layout(&tree);
                check_tree_against(&tree, &finite_items(&items), &queries_for(&items, seed));
            }
        }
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
