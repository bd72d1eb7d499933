//! A side of a technique prepared once for every technique joined at its last vertex, so
//! that a weight reads one small record beside the vertex instead of walking the sub-path
//! behind it (`split_path`'s walks, which it replaces for OVCM at δ = 0 and for the uniform
//! count). Two users:
//! * a photon's light side, prepared when its light sub-path is traced, for the merges that
//!   find it, the connections that join it and light tracing;
//! * a view vertex's view side, prepared once at the vertex, for its next-event estimation,
//!   its connections and every photon of its merge disc.
//!
//! Seen from a vertex x_b of a sub-path x_0 … x_b (x_0 the source or the pinhole) joined to
//! the other side, every density on x_0 … x_{b−1} is fixed when x_b is reached but one: the
//! reverse density of x_{b−1}, which x_b's BSDF gives for the technique's direction:
//! W per solid angle, so rev_a(x_{b−1}) = W·g with g = cos/d² of the segment (1 towards a
//! distant light's direction). In the walk every term of x_0 … x_{b−1} carries that factor
//! exactly once (through R_{m+1}, or as the nearest merge's own density), so their total is
//!   W · (S + π r² Σ_m n_m c_m),
//! with S the connections' terms and c_m = rev_a(x_m) R_{m+1} / W for each predecessor x_m
//! that can merge: both fixed in advance. What is left per technique is n_m of Eq. 10, from
//! x_m's own footprint (fixed: stored as its root, p0 folded in on the light side) and the
//! other side's footprint grown from the joint into x_m. That growth (Eqs. 5–6) is linear in
//! the footprint (a0, w0) it starts from at x_{b−1}: one vertex further, w += s (the reverse
//! step sampled there) and a += w·d, so
//!   a_m = a0 + w0 D_m + C_m,   D_m = Σ d,   C_m = Σ d · (the steps taken up to that segment),
//! both sums over the segments from x_m to x_{b−1}, fixed in advance. A technique then costs
//! one square root for w0 (Eq. 5's step of W), and per predecessor two multiply-adds and
//! Eq. 10.
//!
//! x_b itself: a merge at x_b and the connection keeping x_0 … x_{b−1} carry the technique's
//! own density of reaching x_b (L), and everything else carries L / own_a(x_b) too, so the
//! whole side is n_b π r² L + L / own_a(x_b) · (connection_b + the total above)
//! ([`PreparedSide::joined_terms`]); a merge at x_b has its light side behind the photon only
//! ([`PreparedSide::light_terms`]).
//!
//! VCM* and the bands (δ > 0) keep `split_path`'s walks: their counts need prefix sums or an
//! early exit that this record does not hold.

use super::split_path::{MergeCount, SideRule};
use super::sub_path::SubPathDensities;
use crate::footprint::{Band, BandedReuse, Footprint, DEFAULT_EXPONENT};

/// One predecessor that can merge, beyond the nearest (16 bytes).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Predecessor {
    /// Its own footprint's root: √A, divided by √p0 on the light side (Eq. 7).
    pub root: f32,
    /// D_m and C_m: the other side's footprint at x_m is a0 + w0 D_m + C_m.
    pub distance_sum: f32,
    pub step_sum: f32,
    /// c_m: its merge's density relative to the joint's, without W and without its count.
    pub coefficient: f32,
}

/// What the techniques joined at a vertex x_b need of it and of the sub-path behind it
/// (48 bytes), prepared as the module doc says.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PreparedSide {
    /// x_b's own area density (from its predecessor), its footprint, the length of its
    /// segment from its predecessor, and 1 / √p0 of its sub-path (1 on the view side).
    pub own_a: f32,
    pub footprint: Footprint,
    pub distance: f32,
    pub light_scale: f32,
    /// S: the connections behind x_b, relative to the joint's density, without W.
    connections: f32,
    /// The nearest predecessor x_{b−1}: its root and c (0 if it cannot merge).
    nearest_root: f32,
    nearest_coefficient: f32,
    /// The other predecessors that can merge: `first .. first + len` of the store.
    /// (u32: a sub-path may be as long as `--max-depth`, which has no bound.)
    first: u32,
    len: u32,
    /// How often the connection keeping x_0 … x_{b−1} counts (0: no technique).
    joint_connection: f32,
    /// Whether a merge at x_b is a technique.
    joint_merges: bool,
    /// Whether x_{b−1} can take part in a connection with the other side's joint vertex (it
    /// is not a delta vertex).
    joint_connects: bool,
}

/// A side's terms as a technique joined at its last vertex sees them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideTerms {
    /// Every technique that moves the joint into this side, relative to the joint's.
    pub total: f64,
    /// The merge at the joint vertex (0 if it cannot merge).
    pub merge_at_joint: f64,
}

/// A merge's light side, prepared with its photon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightTerms {
    /// Every technique that moves the joint into the light side, relative to the joint's.
    pub total: f64,
    /// Whether the light side's joint vertex can take part in the joint's connection.
    pub joint_connects: bool,
}

/// How a technique reaches the joint vertex x_b of a prepared side from the other side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// The other side's footprint grown into x_b, and its 1 / √p0 (1 for the view side).
    pub other: Footprint,
    pub other_scale: f32,
    /// L: the technique's area density of x_b from the other side (0 for a merge's light
    /// side, which ends before the photon).
    pub last_rev_a: f32,
    /// W: x_b's solid-angle density of sampling x_{b−1}, for the technique's direction.
    pub rev_w: f32,
}

/// What the walk computes at a vertex x_m of a sub-path that no technique changes: made
/// once per sub-path ([`PathSteps`]) and read by each of its vertices' prepared sides.
#[derive(Debug, Clone, Copy, Default)]
struct VertexStep {
    /// 1 / own_a, and the stored reverse density (every technique's but those joined at
    /// x_{m+1}, whose own direction samples x_m): ρ_m = rev_a / own_a is their product.
    inverse_own_a: f64,
    rev_a: f32,
    /// How often the connection keeping x_0 … x_{m−1} counts (0: no technique).
    connection: f32,
    /// Whether a merge at x_m is a technique, and its root (√A, over √p0 on the light side).
    merges: bool,
    root: f32,
    /// Growing the other side's footprint from x_m into x_{m−1} (m ≥ 2): the reverse step
    /// sampled at x_m (0 after a delta vertex), then the segment between them.
    step_in: f32,
    distance: f32,
}

impl VertexStep {
    /// x_m's step of `path` under `rule`, its root scaled by `light_scale`.
    fn of(path: &[SubPathDensities], m: usize, rule: &SideRule, light_scale: f32) -> VertexStep {
        let x = &path[m];
        let previous_delta = m >= 1 && path[m - 1].delta;
        VertexStep {
            inverse_own_a: 1.0 / x.own_a as f64,
            rev_a: x.rev_a,
            connection: rule.connection(m, x, previous_delta) as f32,
            merges: rule.merges(m, x),
            root: x.footprint.sqrt_area * light_scale,
            step_in: VertexStep::step_in(path, m),
            distance: x.distance_prev,
        }
    }

    /// The footprint step into x_{m−1} sampled at x_m: known once x_m has scattered.
    fn step_in(path: &[SubPathDensities], m: usize) -> f32 {
        match m {
            0 | 1 => 0.0,
            _ if path[m].delta => 0.0,
            _ => path[m - 1].rev_u,
        }
    }
}

/// A sub-path's [`VertexStep`]s, made as the sub-path is traced (the buffer is kept from one
/// sub-path to the next).
#[derive(Debug, Clone, Default)]
pub struct PathSteps {
    steps: Vec<VertexStep>,
    /// How many of `steps` are final: x_m's step is, once x_{m+1} has scattered (its reverse
    /// density is then known, and x_{m−1}'s footprint step before it).
    complete: usize,
}

impl PathSteps {
    /// Forgets the steps: a new sub-path starts.
    pub fn restart(&mut self) {
        self.steps.clear();
        self.complete = 0;
    }

    /// The steps of x_0 … x_b of `path` (the sub-path traced so far, x_b its last vertex),
    /// completed by `rule`, its roots scaled by `light_scale` (1 / √p0; 1 for a view
    /// sub-path). Each step is made once; the two read at the last call before their
    /// sub-path went on (a reverse density and a footprint step) are read again.
    pub fn update(
        &mut self,
        path: &[SubPathDensities],
        b: usize,
        rule: &SideRule,
        light_scale: f32,
    ) {
        self.steps.truncate(b + 1);
        let made = self.steps.len();
        for m in self.complete.min(made)..made {
            let step = &mut self.steps[m];
            step.rev_a = path[m].rev_a;
            step.step_in = VertexStep::step_in(path, m);
        }
        for m in made..=b {
            self.steps.push(VertexStep::of(path, m, rule, light_scale));
        }
        // x_b has not scattered yet: x_{b−1}'s reverse density is the technique's.
        self.complete = b.saturating_sub(1);
    }
}

/// How often a merge counts, from its view and light footprints' roots (p0 folded in): the
/// count decided once per technique, so that the sums below are compiled once per kind and
/// decide nothing per vertex.
trait Count: Copy {
    fn of_roots(self, view_root: f32, light_root: f32) -> f64;
}

/// Every merge counts nΦ.
#[derive(Clone, Copy)]
struct UniformCount(f64);

impl Count for UniformCount {
    #[inline(always)]
    fn of_roots(self, _: f32, _: f32) -> f64 {
        self.0
    }
}

/// Eq. 10 with the default c = 0.5 and no bands: OVCM's default.
#[derive(Clone, Copy)]
struct DefaultOvcm(BandedReuse);

impl Count for DefaultOvcm {
    #[inline(always)]
    fn of_roots(self, view_root: f32, light_root: f32) -> f64 {
        self.0.default_count_of_roots(view_root, light_root) as f64
    }
}

/// Eq. 10 with any other c (no bands: the prepared sides never see them).
#[derive(Clone, Copy)]
struct AnyOvcm(BandedReuse);

impl Count for AnyOvcm {
    #[inline(always)]
    fn of_roots(self, view_root: f32, light_root: f32) -> f64 {
        match self.0.band_of_roots(view_root, light_root) {
            Band::Full => self.0.light_paths as f64,
            Band::Once => 1.0,
            Band::Between(n) => n as f64,
        }
    }
}

/// Runs `$body` with `$n` bound to `count` as a [`Count`] (and `$epsilon` to its footprint ϵ),
/// one copy of `$body` per kind.
macro_rules! with_count {
    ($count:expr, |$n:ident, $epsilon:ident| $body:expr) => {
        match $count {
            MergeCount::Ovcm { reuse, epsilon: $epsilon } if reuse.c == DEFAULT_EXPONENT => {
                let $n = DefaultOvcm(reuse);
                $body
            }
            MergeCount::Ovcm { reuse, epsilon: $epsilon } => {
                let $n = AnyOvcm(reuse);
                $body
            }
            // (VCM* never comes here: its counts differ per vertex; `split_path` walks it.)
            MergeCount::Uniform(light_paths) | MergeCount::VcmStar { light_paths, .. } => {
                debug_assert!(!matches!($count, MergeCount::VcmStar { .. }), "VCM* walks");
                let ($n, $epsilon) = (UniformCount(light_paths), 0.0);
                $body
            }
        }
    };
}

impl PreparedSide {
    /// The record of x_b = `path[b]` (b ≥ 1) of the sub-path `path` whose steps `steps`
    /// holds; `g` = rev_a(x_{b−1}) per unit of W. Its predecessors beyond the nearest are
    /// appended to `store`.
    pub fn prepare(
        path: &[SubPathDensities],
        steps: &PathSteps,
        b: usize,
        g: f32,
        light_scale: f32,
        store: &mut Vec<Predecessor>,
    ) -> PreparedSide {
        let here = &path[b];
        let joint = &steps.steps[b];
        let steps = &steps.steps[..b];
        let first = store.len();
        let mut side = PreparedSide {
            own_a: here.own_a,
            footprint: here.footprint,
            distance: here.distance_prev,
            light_scale,
            first: first as u32,
            joint_connection: joint.connection,
            joint_merges: joint.merges,
            joint_connects: !path[b - 1].delta,
            ..PreparedSide::default()
        };
        // The nearest predecessor: x_b samples it (rev_a = W·g), R = 1 there.
        let nearest = &steps[b - 1];
        if nearest.merges {
            (side.nearest_root, side.nearest_coefficient) = (nearest.root, g);
        }
        // R_{m+1} / W while at x_m, and the other footprint's growth from x_{b−1} to x_m.
        let mut ratio = g as f64 * nearest.inverse_own_a;
        let mut connections = nearest.connection as f64 * ratio;
        let (mut distance_sum, mut step_sum, mut grown) = (0.0f32, 0.0f32, 0.0f32);
        let mut grow = |x: &VertexStep| {
            grown += x.step_in;
            distance_sum += x.distance;
            step_sum += grown * x.distance;
            (distance_sum, step_sum)
        };
        let mut sums = (0.0, 0.0);
        if b >= 2 {
            sums = grow(nearest);
        }
        for m in (0..b - 1).rev() {
            let x = &steps[m];
            if x.merges {
                let coefficient = (x.rev_a as f64 * ratio) as f32;
                let (distance_sum, step_sum) = sums;
                store.push(Predecessor { root: x.root, distance_sum, step_sum, coefficient });
            }
            ratio *= x.rev_a as f64 * x.inverse_own_a;
            connections += x.connection as f64 * ratio;
            if m >= 2 {
                sums = grow(x);
            }
        }
        side.connections = connections as f32;
        side.len = (store.len() - first) as u32;
        side
    }

    /// This side's predecessors beyond the nearest, in `store`.
    pub fn predecessors<'s>(&self, store: &'s [Predecessor]) -> &'s [Predecessor] {
        if self.len == 0 {
            return &[]; // most sides: short sub-paths, no bounds to check
        }
        let first = self.first as usize;
        store.get(first..first + self.len as usize).unwrap_or_default()
    }

    /// The terms of x_0 … x_{b−1} (`VIEW`: of a view side) for a technique whose x_b
    /// samples x_{b−1} with `approach.rev_w` and brings the other side's footprint
    /// `approach.other` to x_b: W · (S + π r² Σ n_m c_m), merges counting `n` (footprints
    /// grown with ϵ = `epsilon`).
    #[inline(always)]
    fn behind<const VIEW: bool, C: Count>(
        &self,
        store: &[Predecessor],
        approach: &Approach,
        merge_area: f64,
        (n, epsilon): (C, f32),
    ) -> f64 {
        let rev_w = approach.rev_w as f64;
        if self.nearest_coefficient == 0.0 && self.len == 0 {
            // Nothing behind can merge (a vertex one bounce from its source or the pinhole):
            // no footprint to grow.
            return rev_w * self.connections as f64;
        }
        let (other, scale) = (approach.other, approach.other_scale);
        // The other footprint crossing x_b's segment into x_{b−1}.
        let w0 = other.sqrt_solid_angle + Footprint::solid_angle_step(approach.rev_w, epsilon);
        let a0 = other.sqrt_area + w0 * self.distance;
        let count = |own_root: f32, other_root: f32| {
            let other_root = other_root * scale;
            if VIEW {
                n.of_roots(own_root, other_root)
            } else {
                n.of_roots(other_root, own_root)
            }
        };
        let mut merges = 0.0f64;
        if self.nearest_coefficient != 0.0 {
            merges = self.nearest_coefficient as f64 * count(self.nearest_root, a0);
        }
        for p in self.predecessors(store) {
            let other_root = a0 + w0 * p.distance_sum + p.step_sum;
            merges += p.coefficient as f64 * count(p.root, other_root);
        }
        rev_w * (self.connections as f64 + merge_area * merges)
    }

    /// A merge's light side, the photon being x_b: the terms of x_0 … x_{b−1}, for a view
    /// vertex whose footprint is `approach.other` and whose BSDF samples the photon's
    /// incoming direction with `approach.rev_w`, merges counting `count` (the uniform count
    /// or OVCM without bands).
    pub fn light_terms(
        &self,
        store: &[Predecessor],
        approach: &Approach,
        merge_area: f64,
        count: MergeCount,
    ) -> LightTerms {
        let total = with_count!(count, |n, epsilon| {
            self.behind::<false, _>(store, approach, merge_area, (n, epsilon))
        });
        LightTerms { total, joint_connects: self.joint_connects }
    }

    /// The whole side x_0 … x_b (`VIEW`: a view side) of a technique joined at x_b, which
    /// reaches x_b as `approach` says, merges counting `count`.
    pub fn joined_terms<const VIEW: bool>(
        &self,
        store: &[Predecessor],
        approach: &Approach,
        merge_area: f64,
        count: MergeCount,
    ) -> SideTerms {
        with_count!(count, |n, epsilon| {
            self.joined_with::<VIEW, _>(store, approach, merge_area, (n, epsilon))
        })
    }

    /// [`Self::joined_terms`] with the count decided.
    #[inline(always)]
    fn joined_with<const VIEW: bool, C: Count>(
        &self,
        store: &[Predecessor],
        approach: &Approach,
        merge_area: f64,
        (n, epsilon): (C, f32),
    ) -> SideTerms {
        let last_rev_a = approach.last_rev_a as f64;
        let merge_at_joint = if self.joint_merges {
            let (own, other) = (self.footprint.sqrt_area, approach.other.sqrt_area);
            let count = if VIEW {
                n.of_roots(own, other * approach.other_scale)
            } else {
                n.of_roots(other * approach.other_scale, own * self.light_scale)
            };
            count * merge_area * last_rev_a
        } else {
            0.0
        };
        let ratio = last_rev_a / self.own_a as f64;
        let behind = self.behind::<VIEW, C>(store, approach, merge_area, (n, epsilon));
        let total = merge_at_joint + ratio * self.joint_connection as f64 + ratio * behind;
        SideTerms { total, merge_at_joint }
    }
}

/// The balance weight of a technique whose own term is `own`, from the joint's term and the
/// two sides' totals (0 if the technique has no density or the sum overflowed).
pub fn balance(own: f64, joint: f64, view_total: f64, light_total: f64) -> f64 {
    let total = joint + view_total + light_total;
    if own > 0.0 && total.is_finite() {
        own / total
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::footprint::BandedReuse;
    use crate::mis::full_path::tests::random_path;
    use crate::mis::full_path::{FullPath, MergeSetup, Reuse, Technique, TechniqueSet};
    use crate::mis::split_path::tests::{sides, EPSILON};
    use crate::sampling::Sampler;

    /// The prepared side of x_b = `path[b]` under `rule`, and its store; `None` if x_b gives
    /// its predecessor no density (W = 0: no technique to weigh).
    fn prepared(
        path: &[SubPathDensities],
        b: usize,
        rule: &SideRule,
        light_scale: f32,
    ) -> Option<(PreparedSide, Vec<Predecessor>, f32)> {
        let w = path[b - 1].rev_w;
        if w.is_nan() || w <= 0.0 {
            return None;
        }
        let (mut steps, mut store) = (PathSteps::default(), Vec::new());
        steps.update(path, b, rule, light_scale);
        let side =
            PreparedSide::prepare(path, &steps, b, path[b - 1].rev_a / w, light_scale, &mut store);
        Some((side, store, w))
    }

    /// The weight of `technique` of `path` from prepared sides, as the engine joins them:
    /// the view side prepared at its last vertex, the light side at its joint vertex (or at
    /// the photon), a light side of the source alone and light tracing's pinhole by hand.
    /// `None` where a side gives no density to weigh.
    fn prepared_weight(
        path: &FullPath,
        technique: Technique,
        set: TechniqueSet,
        setup: &MergeSetup,
        count: MergeCount,
    ) -> Option<f64> {
        let k = path.segments();
        let light_scale = 1.0 / path.light_selection.sqrt();
        let area = setup.merge_area;
        match technique {
            Technique::Connection { s } if (1..=k).contains(&s) => {
                let (view, light, view_rule, light_rule) =
                    sides(path, s, set, setup.light_paths, None, false);
                let (y, z) = (view[s - 1], light[light.len() - 1]);
                let d = path.vertices[s].distance_prev;
                let view_total = if s == 1 {
                    0.0 // the pinhole alone
                } else {
                    let (side, store, w) = prepared(&view, s - 1, &view_rule, 1.0)?;
                    let other = z.footprint.extend((!z.delta).then_some(y.rev_w), d, EPSILON);
                    let approach =
                        Approach { other, other_scale: light_scale, last_rev_a: y.rev_a, rev_w: w };
                    side.joined_terms::<true>(&store, &approach, area, count).total
                };
                let light_total = if light.len() == 1 {
                    // Next-event estimation's source.
                    light_rule.connection(0, &z, false) * (z.rev_a as f64 / z.own_a as f64)
                } else {
                    let (side, store, w) =
                        prepared(&light, light.len() - 1, &light_rule, light_scale)?;
                    let other = y.footprint.extend((!y.delta).then_some(z.rev_w), d, EPSILON);
                    let approach =
                        Approach { other, other_scale: 1.0, last_rev_a: z.rev_a, rev_w: w };
                    side.joined_terms::<false>(&store, &approach, area, count).total
                };
                let joint = match s {
                    1 if set.light_tracing && !z.delta => setup.light_paths,
                    1 => 0.0,
                    _ if set.connections && !y.delta && !z.delta => 1.0,
                    _ => 0.0,
                };
                Some(balance(joint, joint, view_total, light_total))
            }
            Technique::Merge { i } => {
                let (view, _, view_rule, _) =
                    sides(path, i + 1, set, setup.light_paths, None, false);
                // z_0 … z_b with the photon z_b = x_i last.
                let (_, photon_path, _, light_rule) =
                    sides(path, i, set, setup.light_paths, None, false);
                let b = photon_path.len() - 1;
                let photon = photon_path[b];
                let (light, light_store, w_light) =
                    prepared(&photon_path, b, &light_rule, light_scale)?;
                let (view_side, view_store, w_view) = prepared(&view, i, &view_rule, 1.0)?;
                let y = view[i];
                let approach = Approach {
                    other: y.footprint,
                    other_scale: 1.0,
                    last_rev_a: 0.0,
                    rev_w: w_light,
                };
                let light_terms = light.light_terms(&light_store, &approach, area, count);
                let approach = Approach {
                    other: photon.footprint,
                    other_scale: light_scale,
                    last_rev_a: photon.own_a,
                    rev_w: w_view,
                };
                let v = view_side.joined_terms::<true>(&view_store, &approach, area, count);
                let joint = if set.connections && !y.delta && light_terms.joint_connects {
                    1.0
                } else {
                    0.0
                };
                Some(balance(v.merge_at_joint, joint, v.total, light_terms.total))
            }
            _ => None, // emitter hits keep the walk
        }
    }

    #[test]
    fn prepared_weights_equal_the_full_path_ones() {
        let mut sampler = Sampler::from_seed(89);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 4096.0 };
        let set = TechniqueSet::VCM;
        let reuse = BandedReuse::new(4096.0, 0.5, 0.0);
        let counts = [
            (MergeCount::Ovcm { reuse, epsilon: EPSILON }, Reuse::Ovcm { reuse, epsilon: EPSILON }),
            (MergeCount::Uniform(4096.0), Reuse::Uniform(4096.0)),
        ];
        let (mut merges, mut connections, mut deep) = (0, 0, 0);
        for trial in 0..600 {
            let k = 2 + trial % 11;
            let path = random_path(&mut sampler, k, trial % 3 == 1);
            for technique in path.techniques() {
                for (count, full_count) in counts {
                    let full = path.balance_weight_with(
                        technique,
                        &set,
                        &setup,
                        full_count,
                        &mut Vec::new(),
                    );
                    let Some(prepared) = prepared_weight(&path, technique, set, &setup, count)
                    else {
                        continue;
                    };
                    assert!(
                        (prepared - full).abs() <= 1e-6 * full.max(1e-12),
                        "trial {trial}, {technique:?} of {k}, {count:?}: prepared {prepared} full {full}"
                    );
                    if full > 0.0 {
                        match technique {
                            Technique::Merge { i } => {
                                merges += 1;
                                deep += usize::from(k - i >= 3 && i >= 3);
                            }
                            Technique::Connection { .. } => connections += 1,
                        }
                    }
                }
            }
        }
        assert!(merges > 2000, "{merges} non-zero merge weights compared");
        assert!(connections > 4000, "{connections} non-zero connection weights compared");
        assert!(deep > 300, "{deep} merges with predecessors beyond the nearest on both sides");
    }
}
