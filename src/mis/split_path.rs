//! The split-path evaluator: the balance weight of any technique with per-merge reuse factors
//! (OVCM's Eq. 10, VCM*'s densities), computed from the two sub-paths where they are stored — no full path is
//! assembled, nothing is copied or allocated. It gives the same weights as the full-path
//! evaluator (`full_path`, the reference it is tested against) at a fraction of its cost.
//!
//! A technique's sample is a view sub-path y_0 (the pinhole) … y_{a−1} and a light sub-path
//! z_0 (the source) … z_{b−1}, joined between y_{a−1} and z_{b−1}: the full path x_0 … x_k
//! with k = a + b − 1, x_i = y_i for i < a, x_{k−j} = z_j. Every other technique of that path
//! moves the joint into one side. With C_s the density of the connection that takes s camera
//! vertices (src/mis/full_path.rs), moving the joint one vertex into a side multiplies C by that
//! vertex's rev_a / own_a, on either side alike: the connection keeping j vertices of a side
//! of n has, relative to the joint's,
//!   R_j = Π_{m=j}^{n−1} rev_a(y_m) / own_a(y_m),
//! and a merge at y_m (m ≥ 1) has n_m · π r² · rev_a(y_m) · R_{m+1} (a merge at x_i has
//! density p←_i · C_{i+1}, which is the same expression seen from either side). So the total
//! is the joint's term plus one walk per side, outwards from the joint; each walk also grows
//! the *other* side's footprint into its vertices (Eqs. 5–6), from the cached per-vertex steps
//! `rev_u`, for Eq. 10 against the side's own cached footprint.
//!
//! Near the joint a technique sees densities of its own (the connection's directions): the
//! reverse density of a side's last vertex, and of the one before it, are given with the side.
//!
//! Bands (`footprint::BandedReuse`, δ > 0): along the view side, from the joint towards the
//! camera, the view footprint only shrinks and the light footprint only grows, so q of Eq. 10
//! only falls; once a vertex counts nΦ (q ≤ δ/nΦ) every vertex beyond it does. Along the light
//! side q only rises, and once a vertex counts 1 so do the rest. Each stored vertex keeps the
//! sum of its sub-path's techniques up to it — merges without their count and connections,
//! VCM's partial sums split in two ([`SideRule::close`]) — so a walk stops at the first vertex
//! in its side's saturated band and adds the sums of the vertex before it with the band's
//! count: the weight costs the vertices near the joint that Eq. 10 really weighs, not the
//! path's length. (Measured on the bundled scenes, the bands save instructions but not time:
//! the early exit is a branch the processor mispredicts; the default is δ = 0.)
//!
//! VCM* (`MergeCount::VcmStar`): n_i = K d_i with K = nΦ m / Σ d a constant of the path, so the
//! prefix sums weighted by d stand for every vertex but the joint's two, with no bands.

use super::full_path::{MergeSetup, TechniqueSet};
use super::sub_path::SubPathDensities;
use crate::footprint::{Band, BandedReuse, Footprint};

/// How often a merge at a vertex counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MergeCount {
    /// Every merge counts the same (plain VCM: nΦ).
    Uniform(f64),
    /// OVCM's Eq. 10 (banded by δ) from the two footprints at the vertex, grown with ϵ.
    Ovcm { reuse: BandedReuse, epsilon: f32 },
    /// VCM*: n_i = nΦ d_i m / Σ_j d_j over the path's m vertices that can merge. The factor
    /// K = nΦ m / Σ d is the path's, so each side is its joint's two vertices and one prefix
    /// sum; `joint_density` is the photon density of a merge's own vertex (both sub-paths'
    /// mean), in place of the view vertex's own.
    VcmStar { light_paths: f64, merge_area: f32, joint_density: Option<f32> },
}

/// Which techniques a side's vertices take part in: the technique set, seen from one side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideRule {
    /// The view side (y_0 the pinhole), or the light side (y_0 the source).
    pub is_view: bool,
    pub set: TechniqueSet,
    /// nΦ: how often light tracing (the view side keeping only the pinhole) counts.
    pub light_paths: f64,
    /// Whether the other side can reach y_0 itself (a view sub-path hitting the light; never
    /// a light sub-path hitting the pinhole).
    pub source_hittable: bool,
    /// VCM*: π r², with which a vertex's photon density gives its d = 1 / max(1, π r² ρ);
    /// its merges' prefix sums are then weighted by d.
    pub density_area: Option<f32>,
    /// Whether completed vertices keep their prefix sums ([`Self::close`]): only VCM*'s walks
    /// and the bands of δ > 0 read them, so OVCM at δ = 0 does not pay for them.
    pub keeps_tails: bool,
}

/// VCM*'s d_i = 1 / max(1, E_i), E_i = π r² ρ(x_i) the expected photons in the merge disc
/// (docs/ovcm-math.md, "VCM*"; the same as `FullPath::vcm_star_reuse`).
pub fn density_weight(merge_area: f32, photon_density: f32) -> f64 {
    1.0 / (merge_area as f64 * photon_density as f64).max(1.0)
}

impl SideRule {
    /// VCM*: y_m's running Σ d and count of vertices that can merge, from y_{m−1}'s.
    pub fn count_density(
        &self,
        y: &mut SubPathDensities,
        previous: Option<&SubPathDensities>,
        m: usize,
    ) {
        let (sum, count) = previous.map_or((0.0, 0.0), |p| (p.density_sum, p.mergeable_count));
        (y.density_sum, y.mergeable_count) = match self.density_area {
            Some(area) if self.merges(m, y) => {
                ((sum as f64 + density_weight(area, y.photon_density)) as f32, count + 1.0)
            }
            _ => (sum, count),
        };
    }

    /// The connection that keeps y_0 … y_{m−1} on this side, y_m moved to the other: how often
    /// it counts (light tracing nΦ, the others once), 0 if it is not a technique
    /// (`previous_delta`: y_{m−1} is a delta vertex).
    pub fn connection(&self, m: usize, y: &SubPathDensities, previous_delta: bool) -> f64 {
        let (valid, count) = if m == 0 {
            (self.source_hittable, 1.0)
        } else if m == 1 && self.is_view {
            (self.set.light_tracing && !y.delta, self.light_paths)
        } else {
            (self.set.connections && !y.delta && !previous_delta, 1.0)
        };
        if valid {
            count
        } else {
            0.0
        }
    }

    /// Whether a merge at y_m is a technique.
    pub(super) fn merges(&self, m: usize, y: &SubPathDensities) -> bool {
        m >= 1 && self.set.merges && !y.delta
    }

    /// Completes vertex y_m (`previous` = y_{m−1}, already complete) once its reverse
    /// densities are known: the footprint step `rev_u` and the prefix sums of [`Self::tails`].
    pub fn close(
        &self,
        y: &mut SubPathDensities,
        previous: Option<&SubPathDensities>,
        m: usize,
        epsilon: f32,
    ) {
        y.rev_u = Footprint::solid_angle_step(y.rev_w, epsilon);
        if !self.keeps_tails {
            return;
        }
        let before = previous.map_or((0.0, 0.0), Tails::of);
        let tails = self.tails(m, y, y.rev_a, previous, before);
        (y.tail_merges, y.tail_connections) = (tails.0 as f32, tails.1 as f32);
    }

    /// The prefix sums of y_m with reverse area density `rev_a`, from y_{m−1}'s (`before`):
    ///   merges(m)      = ρ_m · merges(m−1) + [y_m merges] · rev_a(y_m),
    ///   connections(m) = ρ_m · (connections(m−1) + [connection m] · count_m),
    /// ρ_m = rev_a(y_m) / own_a(y_m): every technique of y_m … y_0, relative to R_{m+1}, the
    /// merges without their count.
    fn tails(
        &self,
        m: usize,
        y: &SubPathDensities,
        rev_a: f32,
        previous: Option<&SubPathDensities>,
        before: Tails,
    ) -> Tails {
        let rho = rev_a as f64 / y.own_a as f64;
        let merge_here = match (self.merges(m, y), self.density_area) {
            (false, _) => 0.0,
            (true, None) => rev_a as f64,
            (true, Some(area)) => density_weight(area, y.photon_density) * rev_a as f64,
        };
        let connect_here = self.connection(m, y, previous.is_some_and(|p| p.delta));
        (rho * before.0 + merge_here, rho * (before.1 + connect_here))
    }
}

/// A vertex's prefix sums (merges without their count, connections).
type Tails = (f64, f64);

trait KeptTails {
    fn of(y: &SubPathDensities) -> Tails;
}

impl KeptTails for Tails {
    fn of(y: &SubPathDensities) -> Tails {
        (y.tail_merges as f64, y.tail_connections as f64)
    }
}

/// A sub-path's vertex records, wherever they are stored (the engine keeps light vertices in
/// larger records; view vertices as a list of densities).
pub trait SubPathRecords {
    fn count(&self) -> usize;
    fn densities(&self, m: usize) -> &SubPathDensities;
}

impl SubPathRecords for [SubPathDensities] {
    fn count(&self) -> usize {
        self.len()
    }

    fn densities(&self, m: usize) -> &SubPathDensities {
        &self[m]
    }
}

/// The footprint step into a vertex (Eq. 5's 1 / √(p + ϵ)): kept, or from its density.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    Kept(f32),
    /// The solid-angle density; the step is taken only if the walk gets there.
    Density(f32),
}

/// One side of a technique's sample: a sub-path from its source to the vertex at the joint,
/// with what the technique changes near the joint.
#[derive(Clone, Copy)]
pub struct Side<'a, V: SubPathRecords + ?Sized> {
    /// y_0 … y_{n−1}, in the sub-path's own order (source first), at least one.
    pub vertices: &'a V,
    pub rule: SideRule,
    /// The technique's reverse area density of y_{n−1} (from the other side's joint vertex).
    pub last_rev_a: f32,
    /// The technique's reverse densities of y_{n−2}: per area, and the footprint step.
    pub before_last_rev: (f32, Step),
    /// The other side's footprint grown into y_{n−1}, and the other side's p0 (Eq. 7).
    pub other_footprint: Footprint,
    pub other_p0: f32,
    /// This side's p0: 1 for the camera, the light's selection probability for the light.
    pub own_p0: f32,
}

impl<'a, V: SubPathRecords + ?Sized> Side<'a, V> {
    /// `vertices` with their stored densities (the other side's footprint still to be set).
    pub fn stored(vertices: &'a V, rule: SideRule, own_p0: f32) -> Side<'a, V> {
        let n = vertices.count();
        let before_last = if n >= 2 {
            let y = vertices.densities(n - 2);
            (y.rev_a, Step::Kept(y.rev_u))
        } else {
            (0.0, Step::Kept(0.0))
        };
        Side {
            vertices,
            rule,
            last_rev_a: vertices.densities(n - 1).rev_a,
            before_last_rev: before_last,
            other_footprint: Footprint::default(),
            other_p0: 1.0,
            own_p0,
        }
    }

    /// The prefix sums of y_j (j < n − 1) as this technique sees them: kept up to y_{n−3},
    /// from y_{n−3}'s and the technique's reverse density at y_{n−2}.
    fn tails(&self, j: usize) -> Tails {
        let n = self.vertices.count();
        let y = self.vertices.densities(j);
        if j + 2 != n {
            return Tails::of(y);
        }
        let previous = (j >= 1).then(|| self.vertices.densities(j - 1));
        let before = previous.map_or((0.0, 0.0), Tails::of);
        self.rule.tails(j, y, self.before_last_rev.0, previous, before)
    }

    /// The footprint step into y_m (m < n − 1) as this technique sees it.
    fn reverse_step(&self, m: usize, epsilon: f32) -> f32 {
        if m + 2 == self.vertices.count() {
            match self.before_last_rev.1 {
                Step::Kept(u) => u,
                Step::Density(pdf_w) => Footprint::solid_angle_step(pdf_w, epsilon),
            }
        } else {
            self.vertices.densities(m).rev_u
        }
    }
}

/// Which term of the path is the technique's own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Own {
    /// The connection at the joint (s = a camera vertices; light tracing when a = 1).
    Joint,
    /// The merge at the view side's last vertex y_{a−1}.
    ViewMerge,
    /// The view sub-path reaching the light side's source z_0 (an emitter hit, s = k + 1).
    LightSource,
}

/// What a side's walk adds to the total, and the terms a technique may own.
struct SideSums {
    /// Every valid technique that moves the joint into this side, relative to the joint's.
    total: f64,
    /// The merge at y_{n−1} (0 if it cannot merge).
    merge_at_joint: f64,
    /// The connection keeping none of this side (the other side reaching y_0; 0 if invalid).
    source: f64,
}

impl SideSums {
    /// Adds the term of the connection that keeps y_0 … y_{m−1} (0 if it is no technique).
    fn add_connection(&mut self, m: usize, term: f64) {
        self.total += term;
        if m == 0 {
            self.source = term;
        }
    }
}

/// The balance weight of technique `own` of the sample `view` + `light` (see the module doc)
/// among the valid techniques of the sides' rules, merges counting `count`.
pub fn balance_weight<V, L>(
    view: &Side<V>,
    light: &Side<L>,
    own: Own,
    setup: &MergeSetup,
    count: MergeCount,
) -> f64
where
    V: SubPathRecords + ?Sized,
    L: SubPathRecords + ?Sized,
{
    let (a, b) = (view.vertices.count(), light.vertices.count());
    if a == 0 || b == 0 {
        return 0.0;
    }
    let (y, z) = (view.vertices.densities(a - 1), light.vertices.densities(b - 1));
    let set = &view.rule.set;
    let joint_valid = if a == 1 {
        set.light_tracing && !z.delta
    } else {
        set.connections && !y.delta && !z.delta
    };
    let joint = match (joint_valid, a) {
        (false, _) => 0.0,
        (true, 1) => setup.light_paths,
        (true, _) => 1.0,
    };
    let count = match count {
        MergeCount::VcmStar { light_paths, merge_area, joint_density } => {
            // K = nΦ m / Σ d over both sides, a merge's own vertex at its mean density.
            let mut sum = y.density_sum as f64 + z.density_sum as f64;
            let m = y.mergeable_count as f64 + z.mergeable_count as f64;
            if let (Some(mean), true) = (joint_density, view.rule.merges(a - 1, y)) {
                sum +=
                    density_weight(merge_area, mean) - density_weight(merge_area, y.photon_density);
            }
            let k = if m > 0.0 && sum > 0.0 { light_paths * m / sum } else { light_paths };
            Count::Density { k, merge_area, joint_density }
        }
        MergeCount::Ovcm { reuse, epsilon } => Count::Ovcm { reuse, epsilon },
        MergeCount::Uniform(n) => Count::Uniform(n),
    };
    let v = walk(view, setup, count);
    let l = walk(light, setup, count);
    let this = match own {
        Own::Joint => joint,
        Own::ViewMerge => v.merge_at_joint,
        Own::LightSource => l.source,
    };
    let total = joint + v.total + l.total;
    if this > 0.0 && total.is_finite() {
        this / total
    } else {
        0.0
    }
}

/// A [`MergeCount`] with VCM*'s path factor worked out.
#[derive(Clone, Copy)]
enum Count {
    Uniform(f64),
    Ovcm { reuse: BandedReuse, epsilon: f32 },
    Density { k: f64, merge_area: f32, joint_density: Option<f32> },
}

/// One side's terms, walking from its joint vertex y_{n−1} towards its source y_0: one copy
/// of the loop per side and per count, so that neither is decided inside it.
fn walk<V: SubPathRecords + ?Sized>(side: &Side<V>, setup: &MergeSetup, count: Count) -> SideSums {
    match (side.rule.is_view, count) {
        (true, Count::Ovcm { reuse, epsilon }) => {
            walk_side::<V, true, true>(side, setup, reuse, epsilon)
        }
        (false, Count::Ovcm { reuse, epsilon }) => {
            walk_side::<V, false, true>(side, setup, reuse, epsilon)
        }
        (true, Count::Uniform(n)) => {
            walk_side::<V, true, false>(side, setup, BandedReuse::new(n as f32, 0.0, 0.0), 0.0)
        }
        (false, Count::Uniform(n)) => {
            walk_side::<V, false, false>(side, setup, BandedReuse::new(n as f32, 0.0, 0.0), 0.0)
        }
        (is_view, Count::Density { k, merge_area, joint_density }) => {
            let joint_density = joint_density.filter(|_| is_view);
            walk_density(side, setup, k, merge_area, joint_density)
        }
    }
}

/// [`walk`] for VCM*: n_m = K d_m. The joint's two vertices are weighed one by one (their
/// reverse densities are the technique's); the rest of the side is y_{n−3}'s prefix sums,
/// whose merges are already weighted by d.
fn walk_density<V: SubPathRecords + ?Sized>(
    side: &Side<V>,
    setup: &MergeSetup,
    k: f64,
    merge_area: f32,
    joint_density: Option<f32>,
) -> SideSums {
    let (v, rule) = (side.vertices, &side.rule);
    let n = v.count();
    let mut sums = SideSums { total: 0.0, merge_at_joint: 0.0, source: 0.0 };
    let mut ratio = 1.0f64;
    for m in (0..n).rev() {
        if m + 3 <= n {
            let tails = side.tails(m);
            sums.total += ratio * (k * setup.merge_area * tails.0 + tails.1);
            return sums;
        }
        let y = v.densities(m);
        let rev_a = if m + 1 == n { side.last_rev_a } else { side.before_last_rev.0 };
        let previous_delta = m >= 1 && v.densities(m - 1).delta;
        if rule.merges(m, y) {
            let density = joint_density.filter(|_| m + 1 == n).unwrap_or(y.photon_density);
            let count = k * density_weight(merge_area, density);
            let term = count * setup.merge_area * rev_a as f64 * ratio;
            sums.total += term;
            if m + 1 == n {
                sums.merge_at_joint = term;
            }
        }
        ratio *= rev_a as f64 / y.own_a as f64;
        sums.add_connection(m, rule.connection(m, y, previous_delta) * ratio);
    }
    sums
}

/// [`walk`] on the view side (`VIEW`) or the light side, with OVCM's footprints
/// (`FOOTPRINTS`) or every merge counting `reuse.light_paths`.
fn walk_side<V, const VIEW: bool, const FOOTPRINTS: bool>(
    side: &Side<V>,
    setup: &MergeSetup,
    reuse: BandedReuse,
    epsilon: f32,
) -> SideSums
where
    V: SubPathRecords + ?Sized,
{
    let (v, rule) = (side.vertices, &side.rule);
    let n = v.count();
    let mut sums = SideSums { total: 0.0, merge_at_joint: 0.0, source: 0.0 };
    let merge_area = setup.merge_area;
    // R_{m+1} while at y_m; the other side's footprint grown into y_m.
    let mut ratio = 1.0f64;
    let mut other = side.other_footprint;
    // 1 / √p0 of the light side: √A_Y = √A / √p0 (Eq. 7), once per walk.
    let light_scale =
        if FOOTPRINTS { 1.0 / if VIEW { side.other_p0 } else { side.own_p0 }.sqrt() } else { 1.0 };
    // The view side's y_0, the pinhole, adds nothing: it cannot merge, the light never reaches
    // it (its reverse density is 0, or light tracing's own), and the connection that would keep
    // none of the view side is no technique (a light sub-path cannot hit the pinhole). Light
    // tracing's view side is the pinhole alone: no walk at all.
    let first = usize::from(VIEW);
    for m in (first..n).rev() {
        let y = v.densities(m);
        // The last two vertices' reverse densities are the technique's.
        let rev_a = if m + 1 == n {
            side.last_rev_a
        } else if m + 2 == n {
            side.before_last_rev.0
        } else {
            y.rev_a
        };
        let previous_delta = m >= 1 && v.densities(m - 1).delta;
        let rho = rev_a as f64 / y.own_a as f64;
        if m >= 1 && rule.set.merges && !y.delta {
            let (count, saturated) = if FOOTPRINTS {
                // Eq. 10 on the footprints' square roots, Eq. 7's p0 folded into the light
                // side's (the view side's p0 is 1).
                let (own, other) = (y.footprint.sqrt_area, other.sqrt_area);
                let (view_root, light_root) =
                    if VIEW { (own, other * light_scale) } else { (other, own * light_scale) };
                match reuse.band_of_roots(view_root, light_root) {
                    Band::Full => (reuse.light_paths as f64, VIEW),
                    Band::Once => (1.0, !VIEW),
                    Band::Between(n) => (n as f64, false),
                }
            } else {
                (reuse.light_paths as f64, false)
            };
            let term = count * merge_area * rev_a as f64 * ratio;
            sums.total += term;
            if m + 1 == n {
                sums.merge_at_joint = term;
            }
            if saturated {
                // The side's saturated band: every vertex from here to the source counts
                // `count`, so the rest is y_{m−1}'s prefix sums (m ≥ 1 here, as y_m merges).
                let before = side.tails(m - 1);
                let connection = rule.connection(m, y, previous_delta);
                let rest = connection + before.1 + count * merge_area * before.0;
                sums.total += ratio * rho * rest;
                return sums;
            }
        }
        ratio *= rho;
        // The connection that keeps y_0 … y_{m−1} on this side.
        sums.add_connection(m, rule.connection(m, y, previous_delta) * ratio);
        // Grow the other side's footprint into y_{m−1} if that vertex can merge (m − 1 ≥ 1):
        // the step is y_{m−1}'s reverse direction, sampled at y_m (none after a delta).
        if FOOTPRINTS && m >= 2 {
            let step = if y.delta { 0.0 } else { side.reverse_step(m - 1, epsilon) };
            other = other.advance(other.sqrt_solid_angle + step, y.distance_prev);
        }
    }
    sums
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::mis::full_path::tests::random_path;
    use crate::mis::full_path::{FullPath, Reuse, Technique};
    use crate::sampling::Sampler;

    pub(crate) const EPSILON: f32 = 1e-2;

    /// The sub-paths of `path` split after x_{s−1}: the view side x_0 … x_{s−1} and the light
    /// side x_k … x_s, as the engine would have stored them (own densities from their own
    /// source, footprints grown, vertices completed by the side's rule).
    pub(crate) fn sides(
        path: &FullPath,
        s: usize,
        set: TechniqueSet,
        light_paths: f64,
        density_area: Option<f32>,
        keeps_tails: bool,
    ) -> (Vec<SubPathDensities>, Vec<SubPathDensities>, SideRule, SideRule) {
        let v = &path.vertices;
        let k = path.segments();
        let source_hittable = false;
        let view_rule = SideRule {
            is_view: true,
            set,
            light_paths,
            source_hittable,
            density_area,
            keeps_tails,
        };
        let light_rule = SideRule {
            keeps_tails,
            is_view: false,
            set,
            light_paths,
            source_hittable: set.emitter_hits && path.light_hittable,
            density_area,
        };
        let mut view: Vec<SubPathDensities> = (0..s)
            .map(|i| SubPathDensities {
                own_w: v[i].pdf_camera_w,
                own_a: v[i].pdf_camera_a as f32,
                rev_w: v[i].pdf_light_w,
                rev_a: v[i].pdf_light_a as f32,
                distance_prev: v[i].distance_prev,
                delta: v[i].delta,
                photon_density: v[i].photon_density,
                ..SubPathDensities::default()
            })
            .collect();
        let mut light: Vec<SubPathDensities> = (s..=k)
            .rev()
            .map(|i| SubPathDensities {
                own_w: v[i].pdf_light_w,
                own_a: v[i].pdf_light_a as f32,
                rev_w: v[i].pdf_camera_w,
                rev_a: v[i].pdf_camera_a as f32,
                distance_prev: if i < k { v[i + 1].distance_prev } else { 0.0 },
                delta: v[i].delta,
                photon_density: v[i].photon_density,
                ..SubPathDensities::default()
            })
            .collect();
        light[0].footprint = Footprint::start(path.light_area);
        for (records, rule) in [(&mut view, &view_rule), (&mut light, &light_rule)] {
            for m in 1..records.len() {
                let previous = records[m - 1];
                records[m].grow_footprint(&previous, EPSILON);
            }
            for m in 0..records.len() {
                let (before, rest) = records.split_at_mut(m);
                rule.count_density(&mut rest[0], before.last(), m);
                rule.close(&mut rest[0], before.last(), m, EPSILON);
            }
        }
        (view, light, view_rule, light_rule)
    }

    /// The split evaluator's weight of `technique` of `path`, its sides built by [`sides`].
    fn split_weight(
        path: &FullPath,
        technique: Technique,
        set: TechniqueSet,
        setup: &MergeSetup,
        count: MergeCount,
    ) -> f64 {
        let k = path.segments();
        // The joint: after x_{s−1}; a merge at x_i splits after x_i, an emitter hit after
        // x_{k−1}.
        let (s, own) = match technique {
            Technique::Connection { s } if s == k + 1 => (k, Own::LightSource),
            Technique::Connection { s } => (s, Own::Joint),
            Technique::Merge { i } => (i + 1, Own::ViewMerge),
        };
        let density = match count {
            MergeCount::VcmStar { merge_area, .. } => Some(merge_area),
            _ => None,
        };
        // The records keep their prefix sums only where the walks read them (VCM*, the bands):
        // a walk that read them elsewhere would see zeros and these tests would fail.
        let tails = match count {
            MergeCount::VcmStar { .. } => true,
            MergeCount::Ovcm { reuse, .. } => reuse.is_banded(),
            MergeCount::Uniform(_) => false,
        };
        let (view, light, view_rule, light_rule) =
            sides(path, s, set, setup.light_paths, density, tails);
        let (y, z) = (view[s - 1], light[light.len() - 1]);
        let d = path.vertices[s].distance_prev;
        let mut view_side = Side::stored(&view[..], view_rule, 1.0);
        let mut light_side = Side::stored(&light[..], light_rule, path.light_selection);
        // The light footprint crossing into y and the view footprint into z.
        view_side.other_footprint = z.footprint.extend((!z.delta).then_some(y.rev_w), d, EPSILON);
        view_side.other_p0 = path.light_selection;
        light_side.other_footprint = y.footprint.extend((!y.delta).then_some(z.rev_w), d, EPSILON);
        if own == Own::ViewMerge {
            // The photon is x_i itself: its light footprint is the light side's grown into it,
            // and the light side ends before it.
            let (_, light_merge, ..) = sides(path, s - 1, set, setup.light_paths, density, tails);
            view_side.other_footprint = light_merge[light_merge.len() - 1].footprint;
        }
        balance_weight(&view_side, &light_side, own, setup, count)
    }

    #[test]
    fn split_weights_equal_the_full_path_evaluators_and_sum_to_one() {
        let mut sampler = Sampler::from_seed(61);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 4096.0 };
        let set = TechniqueSet::VCM;
        let mut compared = 0;
        for trial in 0..400 {
            let k = 2 + trial % 8;
            let path = random_path(&mut sampler, k, trial % 3 == 1);
            for delta in [0.0, 1e-2, 0.3] {
                let reuse = BandedReuse::new(4096.0, 0.5, delta);
                let count = MergeCount::Ovcm { reuse, epsilon: EPSILON };
                let mut sum = 0.0;
                for technique in path.techniques() {
                    let split = split_weight(&path, technique, set, &setup, count);
                    let full = path.balance_weight_with(
                        technique,
                        &set,
                        &setup,
                        Reuse::Ovcm { reuse, epsilon: EPSILON },
                        &mut Vec::new(),
                    );
                    let tolerance = 1e-5 * full.max(1e-12);
                    assert!(
                        (split - full).abs() <= tolerance,
                        "trial {trial}, δ {delta}, {technique:?}: split {split} full {full}"
                    );
                    compared += usize::from(full > 0.0);
                    sum += split;
                }
                let valid = path.techniques().any(|t| path.is_valid(t, &set));
                if valid {
                    assert!((sum - 1.0).abs() < 1e-5, "trial {trial}, δ {delta}: Σ = {sum}");
                }
            }
        }
        assert!(compared > 5000, "{compared} non-zero weights compared");
    }

    #[test]
    fn vcm_star_split_weights_equal_the_full_path_ones() {
        let mut sampler = Sampler::from_seed(73);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 4096.0 };
        // Photon densities up to 1e3 (`random_path`): E = 0.05 ρ up to 50, so d spans 0.02 … 1.
        let count =
            MergeCount::VcmStar { light_paths: 4096.0, merge_area: 0.05, joint_density: None };
        let mut reuse = Vec::new();
        let (mut compared, mut spreads) = (0, 0);
        for trial in 0..300 {
            let path = random_path(&mut sampler, 2 + trial % 9, trial % 3 == 0);
            path.vcm_star_reuse(4096.0, 0.05, &mut reuse);
            let spread = reuse.iter().fold(0.0f64, |a, &n| a.max((n / 4096.0 - 1.0).abs()));
            spreads += usize::from(spread > 0.1);
            let mut sum = 0.0;
            for technique in path.techniques() {
                let split = split_weight(&path, technique, TechniqueSet::VCM, &setup, count);
                let full = path.balance_weight(technique, &TechniqueSet::VCM, &setup, &reuse);
                let tolerance = 1e-5 * full.max(1e-12);
                assert!((split - full).abs() <= tolerance, "{trial} {technique:?}: {split} {full}");
                compared += usize::from(full > 0.0);
                sum += split;
            }
            if path.techniques().any(|t| path.is_valid(t, &TechniqueSet::VCM)) {
                assert!((sum - 1.0).abs() < 1e-5, "trial {trial}: Σ = {sum}");
            }
        }
        assert!(compared > 2000, "{compared} non-zero weights compared");
        assert!(spreads > 100, "VCM*'s counts differ from nΦ on {spreads} paths only");
    }

    #[test]
    fn uniform_counts_give_plain_vcm_weights() {
        let mut sampler = Sampler::from_seed(67);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 1024.0 };
        for trial in 0..200 {
            let path = random_path(&mut sampler, 2 + trial % 7, trial % 2 == 0);
            for technique in path.techniques() {
                let count = MergeCount::Uniform(setup.light_paths);
                let split = split_weight(&path, technique, TechniqueSet::VCM, &setup, count);
                let full = path.balance_weight_with(
                    technique,
                    &TechniqueSet::VCM,
                    &setup,
                    Reuse::Uniform(setup.light_paths),
                    &mut Vec::new(),
                );
                // The records keep f32 densities; the full path has f64 ones.
                let tolerance = 1e-6 * full.max(1e-12);
                assert!((split - full).abs() <= tolerance, "{trial} {technique:?}: {split} {full}");
            }
        }
    }
}
