//! The light side of a merge, prepared once per photon when its light sub-path is traced, so
//! that a merge's weight reads one small record beside the photon instead of walking the
//! photon's whole sub-path (`split_path`'s light walk, which it replaces for OVCM at δ = 0 and
//! for the uniform count).
//!
//! A merge of view vertex y with photon z_b weighs the light side z_0 … z_{b−1}. Every density
//! on it is fixed at trace time but one: the reverse density of z_{b−1}, which the view
//! vertex's BSDF gives: W = `camera_fwd_w` per solid angle at z_b, so rev_a(z_{b−1}) = W·g
//! with g = cos/d² of the photon's segment (1 towards a distant light's direction). In the
//! light walk every term carries that factor exactly once (through R_{m+1}, or as the
//! nearest merge's own density), so the walk's total is
//!   W · (S + π r² Σ_m n_m c_m),
//! with S the connections' terms and c_m = rev_a(z_m) R_{m+1} / W for each predecessor z_m
//! that can merge: both fixed at trace time. What is left per merge is n_m of Eq. 10, from the
//! light footprint at z_m (fixed: stored as √A / √p0) and the view footprint grown from y into
//! z_m. That growth (Eqs. 5–6) is linear in the view footprint (a0, w0) it starts from at
//! z_{b−1}: one vertex further, w += s (the reverse step sampled there) and a += w·d, so
//!   a_m = a0 + w0 D_m + C_m,   D_m = Σ d,   C_m = Σ d · (the steps taken up to that segment),
//! both sums over the segments from z_m to z_{b−1}, fixed at trace time. A merge then costs one
//! square root for w0, and per predecessor two multiply-adds and Eq. 10.
//!
//! VCM* and the bands (δ > 0) keep `split_path`'s walk: their counts need prefix sums or an
//! early exit that this record does not hold.

use super::split_path::{LightTerms, MergeCount, SideRule};
use super::sub_path::SubPathDensities;
use crate::footprint::{Band, Footprint};

/// One predecessor of a photon that can merge, beyond the nearest (16 bytes).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Predecessor {
    /// Its light footprint's √A / √p0 (Eq. 7's p0 folded in).
    pub light_root: f32,
    /// D_m and C_m: the view footprint at z_m is a0 + w0 D_m + C_m.
    pub distance_sum: f32,
    pub step_sum: f32,
    /// c_m: its merge's density relative to the joint's, without W and without its count.
    pub coefficient: f32,
}

/// What a merge needs of a photon and its light sub-path (44 bytes): the photon's own data,
/// which the view side's walk reads, and the light side prepared as the module doc says.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhotonSide {
    /// The photon's own area density (from its predecessor), its light footprint, the length
    /// of its segment from its predecessor, and its light's selection probability p0.
    pub own_a: f32,
    pub footprint: Footprint,
    pub distance: f32,
    pub selection: f32,
    /// S: the light side's connections, relative to the joint's density, without W.
    connections: f32,
    /// The nearest predecessor z_{b−1}: its light root and c (0 if it cannot merge).
    nearest_root: f32,
    nearest_coefficient: f32,
    /// The other predecessors that can merge: `first .. first + len` of the store.
    /// (u32: a sub-path may be as long as `--max-depth`, which has no bound.)
    first: u32,
    len: u32,
    /// Whether the connection of the view vertex with z_{b−1} is a technique on the light's
    /// part (z_{b−1} is not a delta vertex).
    joint_connects: bool,
}

/// What the light walk computes at a vertex z_m of a light sub-path that no photon changes:
/// made once per sub-path ([`PathSteps`]) and read by each of its photons' light sides.
#[derive(Debug, Clone, Copy, Default)]
struct VertexStep {
    /// ρ_m = rev_a / own_a with the stored reverse density (every photon's but the one right
    /// after z_m, for which the view vertex samples z_m), and 1 / own_a for that one.
    rho: f64,
    inverse_own_a: f64,
    rev_a: f32,
    /// How often the connection keeping z_0 … z_{m−1} counts (0: no technique).
    connection: f32,
    /// Whether a merge at z_m is a technique, and its light root √A / √p0.
    merges: bool,
    light_root: f32,
    /// Growing the view footprint from z_m into z_{m−1} (m ≥ 2): the reverse step sampled at
    /// z_m (0 after a delta vertex), then the segment between them.
    step_in: f32,
    distance: f32,
}

/// A light sub-path's [`VertexStep`]s (the buffer is kept from one sub-path to the next).
#[derive(Debug, Clone, Default)]
pub struct PathSteps {
    steps: Vec<VertexStep>,
}

impl PathSteps {
    /// The steps of `path`, z_0 … z_L, completed by `rule` (each vertex's reverse densities
    /// and footprint step set once its successor scattered; the last two may be unset, as no
    /// photon reads them), its light chosen with probability `selection`.
    pub fn prepare(&mut self, path: &[SubPathDensities], rule: &SideRule, selection: f32) {
        // As the light walk scales its roots: once, by 1 / √p0.
        let light_scale = 1.0 / selection.sqrt();
        self.steps.clear();
        self.steps.extend(path.iter().enumerate().map(|(m, z)| {
            let previous_delta = m >= 1 && path[m - 1].delta;
            let step_in = match m {
                0 | 1 => 0.0,
                _ if z.delta => 0.0,
                _ => path[m - 1].rev_u,
            };
            VertexStep {
                rho: z.rev_a as f64 / z.own_a as f64,
                inverse_own_a: 1.0 / z.own_a as f64,
                rev_a: z.rev_a,
                connection: rule.connection(m, z, previous_delta) as f32,
                merges: rule.merges(m, z),
                light_root: z.footprint.sqrt_area * light_scale,
                step_in,
                distance: z.distance_prev,
            }
        }));
    }
}

impl PhotonSide {
    /// The record of the photon z_b = `path[b]` (b ≥ 1) of the sub-path `path` whose steps
    /// `steps` holds; `g` = rev_a(z_{b−1}) per unit of W. Its predecessors beyond the nearest
    /// are appended to `store`.
    pub fn prepare(
        path: &[SubPathDensities],
        steps: &PathSteps,
        b: usize,
        g: f32,
        selection: f32,
        store: &mut Vec<Predecessor>,
    ) -> PhotonSide {
        let photon = &path[b];
        let steps = &steps.steps[..b];
        let first = store.len();
        let mut side = PhotonSide {
            own_a: photon.own_a,
            footprint: photon.footprint,
            distance: photon.distance_prev,
            selection,
            first: first as u32,
            joint_connects: !path[b - 1].delta,
            ..PhotonSide::default()
        };
        // The nearest predecessor: the view vertex samples it (rev_a = W·g), R = 1 there.
        let nearest = &steps[b - 1];
        if nearest.merges {
            (side.nearest_root, side.nearest_coefficient) = (nearest.light_root, g);
        }
        // R_{m+1} / W while at z_m, and the view footprint's growth from z_{b−1} to z_m.
        let mut ratio = g as f64 * nearest.inverse_own_a;
        let mut connections = nearest.connection as f64 * ratio;
        let (mut distance_sum, mut step_sum, mut grown) = (0.0f32, 0.0f32, 0.0f32);
        let mut grow = |z: &VertexStep| {
            grown += z.step_in;
            distance_sum += z.distance;
            step_sum += grown * z.distance;
            (distance_sum, step_sum)
        };
        let mut sums = (0.0, 0.0);
        if b >= 2 {
            sums = grow(nearest);
        }
        for m in (0..b - 1).rev() {
            let z = &steps[m];
            if z.merges {
                let coefficient = (z.rev_a as f64 * ratio) as f32;
                let (distance_sum, step_sum) = sums;
                store.push(Predecessor {
                    light_root: z.light_root,
                    distance_sum,
                    step_sum,
                    coefficient,
                });
            }
            ratio *= z.rho;
            connections += z.connection as f64 * ratio;
            if m >= 2 {
                sums = grow(z);
            }
        }
        side.connections = connections as f32;
        side.len = (store.len() - first) as u32;
        side
    }

    /// This photon's predecessors beyond the nearest, in `store`.
    pub fn predecessors<'s>(&self, store: &'s [Predecessor]) -> &'s [Predecessor] {
        let first = self.first as usize;
        store.get(first..first + self.len as usize).unwrap_or_default()
    }

    /// The light side's terms of a merge with a view vertex whose footprint is `view` and
    /// whose BSDF samples the photon's incoming direction with density `camera_fwd_w`,
    /// merges counting `count` (the uniform count or OVCM without bands), π r² `merge_area`.
    pub fn light_terms(
        &self,
        store: &[Predecessor],
        view: Footprint,
        camera_fwd_w: f32,
        merge_area: f64,
        count: MergeCount,
    ) -> LightTerms {
        let rest = self.predecessors(store);
        let merges = match count {
            MergeCount::Ovcm { reuse, epsilon } => {
                // The view footprint crossing the photon's segment into z_{b−1}.
                let w0 = view.sqrt_solid_angle + Footprint::solid_angle_step(camera_fwd_w, epsilon);
                let a0 = view.sqrt_area + w0 * self.distance;
                let n = |view_root: f32, light_root: f32| match reuse
                    .band_of_roots(view_root, light_root)
                {
                    Band::Full => reuse.light_paths as f64,
                    Band::Once => 1.0,
                    Band::Between(n) => n as f64,
                };
                let mut sum = 0.0f64;
                if self.nearest_coefficient != 0.0 {
                    sum = self.nearest_coefficient as f64 * n(a0, self.nearest_root);
                }
                for p in rest {
                    let view_root = a0 + w0 * p.distance_sum + p.step_sum;
                    sum += p.coefficient as f64 * n(view_root, p.light_root);
                }
                sum
            }
            MergeCount::Uniform(light_paths) | MergeCount::VcmStar { light_paths, .. } => {
                // (VCM* never comes here: its counts differ per vertex; `split_path` walks it.)
                let sum: f64 = rest.iter().map(|p| p.coefficient as f64).sum();
                light_paths * (self.nearest_coefficient as f64 + sum)
            }
        };
        LightTerms {
            total: camera_fwd_w as f64 * (self.connections as f64 + merge_area * merges),
            joint_connects: self.joint_connects,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::footprint::BandedReuse;
    use crate::mis::full_path::tests::random_path;
    use crate::mis::full_path::{FullPath, MergeSetup, Reuse, Technique, TechniqueSet};
    use crate::mis::split_path::tests::{sides, EPSILON};
    use crate::mis::split_path::{prepared_merge_weight, Side};
    use crate::sampling::Sampler;

    /// The weight of the merge at x_i with the light side prepared from the photon's sub-path
    /// (`photon_side`), or `None` if the path gives the view vertex no density towards the
    /// photon's predecessor (W = 0: no merge to weigh).
    fn prepared_merge_weight_of(
        path: &FullPath,
        i: usize,
        set: TechniqueSet,
        setup: &MergeSetup,
        count: MergeCount,
    ) -> Option<f64> {
        let s = i + 1;
        let (view, _, view_rule, _) = sides(path, s, set, setup.light_paths, None, false);
        // z_0 … z_b with the photon z_b = x_i last.
        let (_, photon_path, _, light_rule) = sides(path, i, set, setup.light_paths, None, false);
        let b = photon_path.len() - 1;
        let nearest = photon_path[b - 1];
        // The view vertex samples the photon's predecessor with W = its reverse density.
        let w = nearest.rev_w;
        if w.is_nan() || w <= 0.0 {
            return None;
        }
        let mut store = Vec::new();
        let g = nearest.rev_a / w;
        let mut steps = PathSteps::default();
        steps.prepare(&photon_path, &light_rule, path.light_selection);
        let side =
            PhotonSide::prepare(&photon_path, &steps, b, g, path.light_selection, &mut store);
        let y = view[s - 1];
        let terms = side.light_terms(&store, y.footprint, w, setup.merge_area, count);
        let mut view_side = Side::stored(&view[..], view_rule, 1.0);
        view_side.other_footprint = side.footprint;
        view_side.other_p0 = side.selection;
        Some(prepared_merge_weight(&view_side, terms, setup, count))
    }

    #[test]
    fn prepared_merge_weights_equal_the_full_path_ones() {
        let mut sampler = Sampler::from_seed(89);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 4096.0 };
        let set = TechniqueSet::VCM;
        let reuse = BandedReuse::new(4096.0, 0.5, 0.0);
        let counts = [
            (MergeCount::Ovcm { reuse, epsilon: EPSILON }, Reuse::Ovcm { reuse, epsilon: EPSILON }),
            (MergeCount::Uniform(4096.0), Reuse::Uniform(4096.0)),
        ];
        let (mut compared, mut deep) = (0, 0);
        for trial in 0..600 {
            let k = 2 + trial % 11;
            let path = random_path(&mut sampler, k, trial % 3 == 1);
            for technique in path.techniques() {
                let Technique::Merge { i } = technique else { continue };
                for (count, full_count) in counts {
                    let full = path.balance_weight_with(
                        technique,
                        &set,
                        &setup,
                        full_count,
                        &mut Vec::new(),
                    );
                    let Some(prepared) = prepared_merge_weight_of(&path, i, set, &setup, count)
                    else {
                        continue;
                    };
                    assert!(
                        (prepared - full).abs() <= 1e-6 * full.max(1e-12),
                        "trial {trial}, merge at {i} of {k}, {count:?}: prepared {prepared} full {full}"
                    );
                    compared += usize::from(full > 0.0);
                    deep += usize::from(full > 0.0 && k - i >= 3);
                }
            }
        }
        assert!(compared > 2000, "{compared} non-zero weights compared");
        assert!(deep > 500, "{deep} merges with predecessors beyond the nearest");
    }
}
