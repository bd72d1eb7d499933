//! The general balance-heuristic evaluator: the weight of any technique of a full path when
//! each merge vertex has its own reuse factor n_i (Eq. 1 with per-merge n; docs/ovcm-math.md).
//!
//! A full path x_0 (camera) … x_k (light) is described by, per vertex, the area density of
//! sampling it from either side. A connection technique with `s` camera vertices
//! (x_0 … x_{s−1}; 1 ≤ s ≤ k + 1, s = k + 1 being an emitter hit) has density
//!   p_s = Π_{i=1}^{s−1} p→_i · Π_{i=s}^{k} p←_i,
//! and a merge at interior vertex i has density p_{i+1} · p←_i · π r² (the light sub-path
//! also reaches x_i; Georgiev et al. 2012). Prefix and suffix products give every technique's
//! density in time linear in k. Counts: connections 1, light tracing (s = 1) nΦ, merges n_i.

use crate::footprint::{BandedReuse, Footprint};

/// One vertex of a full path.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FullVertex {
    /// Area density of sampling this vertex from the camera side (from x_{i−1}).
    /// x_0 (the pinhole): 1.
    pub pdf_camera_a: f64,
    /// Area density of sampling this vertex from the light side (from x_{i+1}); for x_k the
    /// light's positional density times its selection probability. x_0: 0 (a pinhole cannot
    /// be hit).
    pub pdf_light_a: f64,
    /// Solid-angle density, at x_{i−1}, of the direction towards x_i (camera side); for x_1
    /// the camera's density per pixel. Used for the footprints.
    pub pdf_camera_w: f32,
    /// Solid-angle density, at x_{i+1}, of the direction towards x_i (light side); for x_{k−1}
    /// the light's emission density of that direction.
    pub pdf_light_w: f32,
    /// Distance to x_{i−1} (0 for x_0).
    pub distance_prev: f32,
    /// A delta BSDF here: no connection or merge can use this vertex, and directions sampled
    /// here add no solid angle to footprints.
    pub delta: bool,
    /// Photons per unit area per iteration here (VCM*'s ρ; 0 when not used).
    pub photon_density: f32,
}

/// Which techniques the estimator uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TechniqueSet {
    /// Inner connections and next-event estimation (2 ≤ s ≤ k).
    pub connections: bool,
    /// Light sub-paths connected to the camera (s = 1).
    pub light_tracing: bool,
    /// View sub-paths hitting the light (s = k + 1).
    pub emitter_hits: bool,
    /// Merges at interior vertices.
    pub merges: bool,
}

impl TechniqueSet {
    pub const BPT: TechniqueSet =
        TechniqueSet { connections: true, light_tracing: true, emitter_hits: true, merges: false };
    pub const VCM: TechniqueSet =
        TechniqueSet { connections: true, light_tracing: true, emitter_hits: true, merges: true };
}

/// A technique of a full path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Technique {
    /// `s` vertices from the camera, the rest from the light (s = k + 1: emitter hit).
    Connection { s: usize },
    /// A merge at interior vertex `i`.
    Merge { i: usize },
}

/// What the weights depend on besides the densities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergeSetup {
    /// π r².
    pub merge_area: f64,
    /// nΦ: light sub-paths per iteration (the count of light tracing).
    pub light_paths: f64,
}

/// How often a merge at each vertex counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reuse<'a> {
    /// Every merge counts the same (plain VCM: nΦ).
    Uniform(f64),
    /// `n_i` given per vertex (indexed like the path's vertices).
    PerVertex(&'a [f64]),
    /// OVCM's Eq. 10 (banded by δ) from the path's own footprints, computed inside the
    /// weight's walk (the same values as [`FullPath::ovcm_reuse`], without a pass of their own).
    Ovcm { reuse: BandedReuse, epsilon: f32 },
}

/// A full path with its source's properties.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FullPath {
    pub vertices: Vec<FullVertex>,
    /// A view sub-path can hit the light at x_k (area lights; not point lights).
    pub light_hittable: bool,
    /// Area of the light's surface (0 for point lights): the light footprint's start.
    pub light_area: f32,
    /// Probability of having selected this light (p0 of Eq. 7 on the light side).
    pub light_selection: f32,
    /// x_k is a distant light's emission disk (a sun, the environment): its first segment
    /// is a parallel beam, which does not spread the light footprint over its length.
    pub light_at_infinity: bool,
}

impl FullPath {
    /// k, the number of segments.
    pub fn segments(&self) -> usize {
        self.vertices.len() - 1
    }

    /// Whether `technique` can sample this path under `set`.
    pub fn is_valid(&self, technique: Technique, set: &TechniqueSet) -> bool {
        let k = self.segments();
        let v = &self.vertices;
        match technique {
            Technique::Connection { s } if s == k + 1 => set.emitter_hits && self.light_hittable,
            Technique::Connection { s: 1 } => set.light_tracing && !v[1].delta,
            Technique::Connection { s } => {
                (2..=k).contains(&s) && set.connections && !v[s - 1].delta && !v[s].delta
            }
            Technique::Merge { i } => (1..k).contains(&i) && set.merges && !v[i].delta,
        }
    }

    /// Every technique index of this path, valid or not.
    pub fn techniques(&self) -> impl Iterator<Item = Technique> {
        let k = self.segments();
        (1..=k + 1)
            .map(|s| Technique::Connection { s })
            .chain((1..k).map(|i| Technique::Merge { i }))
    }

    /// The light footprint `g` at x_{i+1} grown into x_i (Eqs. 5–6, towards the camera).
    fn light_footprint_step(&self, g: Footprint, i: usize, epsilon: f32) -> Footprint {
        let v = &self.vertices;
        let pdf = light_side_pdf(v, i);
        if self.light_at_infinity && i + 1 == self.segments() {
            g.extend_parallel(pdf, epsilon)
        } else {
            g.extend(pdf, v[i + 1].distance_prev, epsilon)
        }
    }

    /// Footprint areas (A_X, A_Y) at every vertex: the view sub-path's from the camera
    /// (Eqs. 5–7 with p0 = 1) and the light sub-path's from the light, as if the path had been
    /// split there. One forward and one backward pass: linear in k.
    pub fn footprints(&self, epsilon: f32) -> Vec<(f32, f32)> {
        let v = &self.vertices;
        let k = self.segments();
        let mut view = vec![0.0f32; k + 1];
        let mut f = Footprint::start(0.0);
        for i in 1..=k {
            f = f.extend(camera_side_pdf(v, i), v[i].distance_prev, epsilon);
            view[i] = f.area(1.0);
        }
        let mut light = vec![0.0f32; k + 1];
        let mut g = Footprint::start(self.light_area);
        light[k] = g.area(self.light_selection);
        for i in (0..k).rev() {
            g = self.light_footprint_step(g, i, epsilon);
            light[i] = g.area(self.light_selection);
        }
        view.into_iter().zip(light).collect()
    }

    /// The balance weight of `technique` among the valid techniques of `set`, merges at
    /// vertex i counting `reuse[i]` times. Linear in k. Zero for an invalid technique.
    pub fn balance_weight(
        &self,
        technique: Technique,
        set: &TechniqueSet,
        setup: &MergeSetup,
        reuse: &[f64],
    ) -> f64 {
        self.balance_weight_with(technique, set, setup, Reuse::PerVertex(reuse), &mut Vec::new())
    }

    /// [`FullPath::balance_weight`] with a scratch buffer reused across calls (no allocation
    /// once it has grown to the longest path).
    pub fn balance_weight_with(
        &self,
        technique: Technique,
        set: &TechniqueSet,
        setup: &MergeSetup,
        reuse: Reuse,
        scratch: &mut Vec<f64>,
    ) -> f64 {
        if !self.is_valid(technique, set) {
            return 0.0;
        }
        let v = &self.vertices[..];
        let k = self.segments();
        if let Reuse::PerVertex(r) = reuse {
            assert!(r.len() > k, "a reuse factor per vertex");
        }
        // The technique's own term is picked up in the walk (it is valid, so it is a term).
        let (this_s, this_merge) = match technique {
            Technique::Connection { s } => (s, None),
            Technique::Merge { i } => (0, Some(i)),
        };
        // suffix[s] = Π_{i=s}^{k} p←_i for s in 1..=k+1; the prefix Π_{i=1}^{s−1} p→_i is
        // accumulated while walking s upwards. Validity is inlined from `is_valid`: this loop
        // runs for every connection and merge of the general heuristics.
        // With OVCM, the backward pass also grows the light footprints, kept beside the
        // suffix products (A_Y at x_i in `light_area[i]`) for the forward pass's Eq. 10.
        scratch.clear();
        scratch.resize(2 * (k + 2), 1.0);
        let (suffix, light_area) = scratch.split_at_mut(k + 2);
        let mut g = Footprint::start(self.light_area);
        for s in (1..=k).rev() {
            suffix[s] = suffix[s + 1] * v[s].pdf_light_a;
            if let Reuse::Ovcm { epsilon, .. } = reuse {
                if s < k {
                    g = self.light_footprint_step(g, s, epsilon);
                    light_area[s] = g.area(self.light_selection) as f64;
                }
            }
        }
        let mut f = Footprint::start(0.0);
        let mut total = 0.0;
        let mut this = 0.0;
        let mut prefix = 1.0f64;
        for s in 1..=k + 1 {
            if s >= 2 {
                prefix *= v[s - 1].pdf_camera_a;
            }
            if let Reuse::Ovcm { epsilon, .. } = reuse {
                if s >= 2 && s <= k {
                    f = f.extend(camera_side_pdf(v, s - 1), v[s - 1].distance_prev, epsilon);
                }
            }
            let connection = prefix * suffix[s];
            let valid = if s == k + 1 {
                set.emitter_hits && self.light_hittable
            } else if s == 1 {
                set.light_tracing && !v[1].delta
            } else {
                set.connections && !v[s - 1].delta && !v[s].delta
            };
            let term = if s == 1 { setup.light_paths * connection } else { connection };
            if valid {
                total += term;
            }
            if s == this_s {
                this = term;
            }
            // A merge at x_i samples x_0 … x_i from the camera and x_i … x_k from the light:
            // the connection with s = i + 1 camera vertices, times p←_i and π r².
            let i = s - 1;
            if i >= 1 && i < k && set.merges && !v[i].delta {
                let n = match reuse {
                    Reuse::Uniform(n) => n,
                    Reuse::PerVertex(r) => r[i],
                    Reuse::Ovcm { reuse, .. } => {
                        reuse.factor(f.area(1.0), light_area[i] as f32) as f64
                    }
                };
                let term = n * connection * v[i].pdf_light_a * setup.merge_area;
                total += term;
                if this_merge == Some(i) {
                    this = term;
                }
            }
        }
        if total > 0.0 && total.is_finite() {
            this / total
        } else {
            0.0
        }
    }

    /// VCM*'s reuse factors: with E_i = π r² ρ(x_i) the expected photons in the merge disc
    /// and d_i = 1 / max(1, E_i), n_i = nΦ d_i m / Σ_j d_j over the m *mergeable* interior
    /// vertices (non-delta: mirrors and glass store no photons and cannot merge, so they take
    /// no part in the normalisation), so that the mean of n_i over the vertices that can merge
    /// stays nΦ (docs/ovcm-math.md, "VCM*"). Delta vertices keep nΦ; no technique uses theirs.
    pub fn vcm_star_reuse(&self, light_paths: f32, merge_area: f32, out: &mut Vec<f64>) {
        let k = self.segments();
        out.clear();
        out.resize(k + 1, light_paths as f64);
        let v = &self.vertices;
        let d = |i: usize| 1.0 / (merge_area as f64 * v[i].photon_density as f64).max(1.0);
        let mergeable = || (1..k).filter(|&i| !v[i].delta);
        let (sum, m) = mergeable().fold((0.0, 0.0), |(sum, m), i| (sum + d(i), m + 1.0));
        if m == 0.0 {
            return;
        }
        for i in mergeable() {
            out[i] = light_paths as f64 * d(i) * m / sum;
        }
    }

    /// OVCM's reuse factor n_i (Eq. 10, banded by δ) at every vertex from the path's
    /// footprints: the view footprints forward into `out`, then the light footprints
    /// backwards, combined in place (no allocation once `out` has grown). Delta vertices
    /// cannot merge: they get 1.
    pub fn ovcm_reuse(&self, reuse: &BandedReuse, epsilon: f32, out: &mut Vec<f64>) {
        let v = &self.vertices;
        let k = self.segments();
        out.clear();
        out.resize(k + 1, 1.0);
        let mut f = Footprint::start(0.0);
        for i in 1..=k {
            f = f.extend(camera_side_pdf(v, i), v[i].distance_prev, epsilon);
            out[i] = f.area(1.0) as f64;
        }
        let mut g = Footprint::start(self.light_area);
        for i in (1..k).rev() {
            g = self.light_footprint_step(g, i, epsilon);
            out[i] = if v[i].delta {
                1.0
            } else {
                reuse.factor(out[i] as f32, g.area(self.light_selection)) as f64
            };
        }
    }

    /// OVCM's n_i (Eq. 10, banded by δ) from *windowed* footprints (docs/ovcm-math.md,
    /// "Windowed footprints"): at each vertex, each footprint is grown as Eqs. 5–7 grow it but
    /// restarted (zero area, zero solid angle) just before the `window`-th non-delta event
    /// before the vertex on its own side — the camera's or a vertex's sampled direction for
    /// the view footprint, the light's emission or a vertex's sampled direction for the light
    /// footprint. Where a side has fewer events than that, its footprint is the exact one
    /// (the light's area and p0 as always), so a window longer than the path gives
    /// [`FullPath::ovcm_reuse`]'s factors. Still a function of the full path alone, so the
    /// weights stay a partition of unity; what it buys is that a vertex more than `window`
    /// events from a technique's joint sees footprints its own sub-path fixes. Delta vertices
    /// cannot merge: they get 1.
    pub fn windowed_ovcm_reuse(
        &self,
        reuse: &BandedReuse,
        epsilon: f32,
        window: usize,
        out: &mut Vec<f64>,
    ) {
        debug_assert!(window >= 1, "a window of at least one event");
        let v = &self.vertices;
        let k = self.segments();
        out.clear();
        out.resize(k + 1, 1.0);
        for i in 1..k {
            if v[i].delta {
                continue;
            }
            // The view footprint: the events are the camera (x_0) and the non-delta vertices
            // before x_i; start just before the window-th nearest (x_0 at the latest).
            let mut start = i - 1;
            let mut events = 0;
            while start > 0 {
                if !v[start].delta {
                    events += 1;
                    if events == window {
                        break;
                    }
                }
                start -= 1;
            }
            let mut f = Footprint::start(0.0);
            for m in start + 1..=i {
                f = f.extend(camera_side_pdf(v, m), v[m].distance_prev, epsilon);
            }
            // The light footprint: the events are the non-delta vertices after x_i and the
            // light's emission (none for a sun's delta direction); the exact footprint if the
            // window reaches the light.
            let mut end = i + 1;
            let mut events = 0;
            while end < k {
                if !v[end].delta {
                    events += 1;
                    if events == window {
                        break;
                    }
                }
                end += 1;
            }
            let mut g = Footprint::start(if end == k { self.light_area } else { 0.0 });
            for m in (i..end).rev() {
                g = self.light_footprint_step(g, m, epsilon);
            }
            out[i] = reuse.factor(f.area(1.0), g.area(self.light_selection)) as f64;
        }
    }
}

/// The solid-angle density with which x_{i−1} sampled the direction to x_i (the camera side's
/// footprint step into x_i); `None` after a delta event, which adds no solid angle.
fn camera_side_pdf(v: &[FullVertex], i: usize) -> Option<f32> {
    (!v[i - 1].delta).then_some(v[i].pdf_camera_w)
}

/// The solid-angle density with which x_{i+1} sampled the direction to x_i (the light side's
/// footprint step into x_i); `None` after a delta event.
fn light_side_pdf(v: &[FullVertex], i: usize) -> Option<f32> {
    (!v[i + 1].delta).then_some(v[i].pdf_light_w)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::footprint::reuse_factor;
    use crate::sampling::Sampler;

    pub(crate) fn random_path(sampler: &mut Sampler, k: usize, deltas: bool) -> FullPath {
        let mut r = || sampler.next_f32() as f64;
        let vertices = (0..=k)
            .map(|i| FullVertex {
                pdf_camera_a: if i == 0 { 1.0 } else { 0.05 + 4.0 * r() },
                pdf_light_a: if i == 0 { 0.0 } else { 0.05 + 4.0 * r() },
                pdf_camera_w: (0.1 + 3.0 * r()) as f32,
                pdf_light_w: (0.1 + 3.0 * r()) as f32,
                distance_prev: if i == 0 { 0.0 } else { (0.2 + r()) as f32 },
                delta: deltas && i > 0 && i < k && r() < 0.3,
                photon_density: (1e3 * r()) as f32,
            })
            .collect();
        FullPath {
            vertices,
            light_hittable: r() < 0.7,
            light_area: 0.5,
            light_selection: 0.6,
            light_at_infinity: false,
        }
    }

    /// Every technique's density by explicit products, O(k²): the reference.
    fn brute_force_weight(
        path: &FullPath,
        technique: Technique,
        set: &TechniqueSet,
        setup: &MergeSetup,
        reuse: &[f64],
    ) -> f64 {
        let v = &path.vertices;
        let k = path.segments();
        let density = |t: Technique| -> f64 {
            let (s, extra) = match t {
                Technique::Connection { s } => (s, 1.0),
                Technique::Merge { i } => (i + 1, v[i].pdf_light_a * setup.merge_area * reuse[i]),
            };
            let mut p = extra;
            for (i, x) in v.iter().enumerate().take(k + 1).skip(1) {
                p *= if i < s { x.pdf_camera_a } else { x.pdf_light_a };
            }
            if t == (Technique::Connection { s: 1 }) {
                p *= setup.light_paths;
            }
            p
        };
        if !path.is_valid(technique, set) {
            return 0.0;
        }
        let total: f64 = path.techniques().filter(|t| path.is_valid(*t, set)).map(density).sum();
        density(technique) / total
    }

    #[test]
    fn weights_sum_to_one_and_match_brute_force() {
        let mut sampler = Sampler::from_seed(17);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 4096.0 };
        for trial in 0..400 {
            let k = 2 + trial % 9;
            let path = random_path(&mut sampler, k, trial % 2 == 1);
            let reuse: Vec<f64> =
                (0..=k).map(|_| 1.0 + 4095.0 * sampler.next_f32() as f64).collect();
            for set in [TechniqueSet::BPT, TechniqueSet::VCM] {
                let mut sum = 0.0;
                let mut any_valid = false;
                for t in path.techniques() {
                    let w = path.balance_weight(t, &set, &setup, &reuse);
                    let reference = brute_force_weight(&path, t, &set, &setup, &reuse);
                    assert!(
                        (w - reference).abs() <= 1e-9 * reference.max(1.0),
                        "{t:?}: {w} vs {reference}"
                    );
                    any_valid |= path.is_valid(t, &set);
                    sum += w;
                }
                if any_valid {
                    assert!((sum - 1.0).abs() < 1e-9, "trial {trial}: weights sum to {sum}");
                }
            }
        }
    }

    #[test]
    fn delta_vertices_exclude_their_techniques() {
        let mut sampler = Sampler::from_seed(3);
        let mut path = random_path(&mut sampler, 4, false);
        path.vertices[2].delta = true;
        let set = TechniqueSet::VCM;
        assert!(!path.is_valid(Technique::Merge { i: 2 }, &set));
        assert!(!path.is_valid(Technique::Connection { s: 2 }, &set));
        assert!(!path.is_valid(Technique::Connection { s: 3 }, &set));
        assert!(path.is_valid(Technique::Connection { s: 4 }, &set));
        assert!(path.is_valid(Technique::Merge { i: 1 }, &set));
    }

    #[test]
    fn footprints_follow_the_recursions() {
        // Camera → two diffuse vertices → an area light: check against Footprint directly.
        let eps = 1e-2;
        let mut sampler = Sampler::from_seed(5);
        let path = random_path(&mut sampler, 3, false);
        let fp = path.footprints(eps);
        let v = &path.vertices;
        let x1 = Footprint::start(0.0).extend(Some(v[1].pdf_camera_w), v[1].distance_prev, eps);
        let x2 = x1.extend(Some(v[2].pdf_camera_w), v[2].distance_prev, eps);
        assert!((fp[2].0 - x2.area(1.0)).abs() <= 1e-6 * x2.area(1.0));
        let y2 = Footprint::start(0.5).extend(Some(v[2].pdf_light_w), v[3].distance_prev, eps);
        let y1 = y2.extend(Some(v[1].pdf_light_w), v[2].distance_prev, eps);
        assert!((fp[1].1 - y1.area(0.6)).abs() <= 1e-6 * y1.area(0.6));
        assert_eq!(fp[0].0, 0.0, "the pinhole has no area");
        assert!((fp[3].1 - 0.5 / 0.6).abs() < 1e-6, "the light's own footprint is A / p0");
    }

    #[test]
    fn a_distant_lights_footprint_starts_with_its_disk_whatever_the_disk_distance() {
        // Camera → two diffuse vertices → an environment's emission disk (x_3). The beam is
        // parallel: at the first hit A_Y is the disk's area / p0 for any distance to the disk;
        // the environment's direction density spreads it from the first bounce on.
        let eps = 1e-2;
        let env_pdf_w = 1.0 / (4.0 * std::f32::consts::PI);
        let mut sampler = Sampler::from_seed(8);
        let mut path = random_path(&mut sampler, 3, false);
        path.light_at_infinity = true;
        path.vertices[2].pdf_light_w = env_pdf_w;
        let mut at_bounce = Vec::new();
        for disk_distance in [1.0, 37.0, 1e4] {
            path.vertices[3].distance_prev = disk_distance;
            let fp = path.footprints(eps);
            let expected = 0.5 / 0.6;
            assert!((fp[2].1 - expected).abs() < 1e-6 * expected, "{disk_distance}: {}", fp[2].1);
            at_bounce.push(fp[1].1);
            // The fused walk and the per-vertex reuse factors use the same footprints.
            let mut reuse = Vec::new();
            path.ovcm_reuse(&BandedReuse::new(1e4, 0.5, 0.0), eps, &mut reuse);
            let (ax, ay) = (fp[2].0, fp[2].1);
            assert!((reuse[2] - reuse_factor(ax, ay, 1e4, 0.5) as f64).abs() < 1e-6 * reuse[2]);
        }
        assert!(at_bounce.iter().all(|&a| a == at_bounce[0]), "{at_bounce:?}");
        let v = &path.vertices;
        let omega = 1.0 / (env_pdf_w + eps).sqrt() + 1.0 / (v[1].pdf_light_w + eps).sqrt();
        let sqrt_area = 0.5f32.sqrt() + omega * v[2].distance_prev;
        let expected = sqrt_area * sqrt_area / 0.6;
        assert!(
            (at_bounce[0] - expected).abs() < 1e-5 * expected,
            "{} vs {expected}",
            at_bounce[0]
        );
    }

    #[test]
    fn vcm_star_normalises_over_the_vertices_that_can_merge() {
        // Camera → mirror → diffuse → glass → light: only x_2 can merge, so its n is nΦ
        // whatever its photon density (the delta vertices store no photons).
        let mut sampler = Sampler::from_seed(9);
        let mut path = random_path(&mut sampler, 4, false);
        path.vertices[1].delta = true;
        path.vertices[3].delta = true;
        let (n_phi, merge_area) = (4096.0f32, 1e-4f32);
        for density in [10.0f32, 1e4, 1e6] {
            path.vertices[2].photon_density = density;
            let mut reuse = Vec::new();
            path.vcm_star_reuse(n_phi, merge_area, &mut reuse);
            assert_eq!(reuse[2], n_phi as f64, "photon density {density}");
        }
        // Two mergeable vertices still share nΦ in proportion to their d_i.
        path.vertices[3].delta = false;
        path.vertices[2].photon_density = 1e6; // E = 100: d = 0.01
        path.vertices[3].photon_density = 1e3; // E = 0.1: d = 1
        let mut reuse = Vec::new();
        path.vcm_star_reuse(n_phi, merge_area, &mut reuse);
        let sum = 0.01 + 1.0;
        assert!((reuse[2] - n_phi as f64 * 0.01 * 2.0 / sum).abs() < 1e-6 * reuse[2]);
        assert!((reuse[3] - n_phi as f64 * 2.0 / sum).abs() < 1e-6 * reuse[3]);
    }
}

#[cfg(test)]
mod reuse_tests {
    use super::*;
    use crate::sampling::Sampler;
    use tests::random_path;

    #[test]
    fn per_vertex_reuse_keeps_a_partition_of_unity_for_all_heuristics() {
        // vcm, ovcm (exact or windowed), vcm-star, vcm-corr, ovcm-corr: every heuristic is a
        // per-vertex n_i.
        let mut s = Sampler::from_seed(29);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 4096.0 };
        for trial in 0..300 {
            let k = 2 + trial % 9;
            let vertices = (0..=k)
                .map(|i| FullVertex {
                    pdf_camera_a: if i == 0 { 1.0 } else { 0.05 + 4.0 * s.next_f32() as f64 },
                    pdf_light_a: if i == 0 { 0.0 } else { 0.05 + 4.0 * s.next_f32() as f64 },
                    pdf_camera_w: 0.1 + 3.0 * s.next_f32(),
                    pdf_light_w: 0.1 + 3.0 * s.next_f32(),
                    distance_prev: if i == 0 { 0.0 } else { 0.2 + s.next_f32() },
                    delta: i > 0 && i < k && s.next_f32() < 0.25,
                    photon_density: 1e4 * s.next_f32(),
                })
                .collect();
            let path = FullPath {
                vertices,
                light_hittable: true,
                light_area: 0.3,
                light_selection: 0.5,
                light_at_infinity: false,
            };
            let (mut reuse, mut ratios) = (Vec::new(), Vec::new());
            // The correlation cone's tangent spans saturated to tiny acceptance discs.
            let tan_angle = [0.017, 0.3, 2.0][trial % 3];
            for heuristic in 0..5 {
                match heuristic {
                    0 => reuse = vec![setup.light_paths; k + 1],
                    1 if trial % 2 == 0 => {
                        path.ovcm_reuse(&BandedReuse::new(4096.0, 0.5, 0.0), 1e-2, &mut reuse)
                    }
                    1 => path.windowed_ovcm_reuse(
                        &BandedReuse::new(4096.0, 0.5, 0.0),
                        1e-2,
                        1 + trial % 3,
                        &mut reuse,
                    ),
                    2 => path.vcm_star_reuse(4096.0, 1e-3, &mut reuse),
                    3 => path.correlation_reuse(4096.0, tan_angle, &mut reuse),
                    _ => path.ovcm_correlation_reuse(
                        &BandedReuse::new(4096.0, 0.5, 0.0),
                        1e-2,
                        tan_angle,
                        &mut reuse,
                        &mut ratios,
                    ),
                }
                if heuristic >= 3 {
                    assert!(
                        reuse[1..k].iter().all(|n| (1.0..=4096.0).contains(n)),
                        "correlation-aware counts lie in [1, nΦ]: {reuse:?}"
                    );
                }
                assert!(
                    reuse[1..k].iter().all(|n| n.is_finite() && *n > 0.0),
                    "{heuristic}: {reuse:?}"
                );
                if heuristic == 2 {
                    let mean = reuse[1..k].iter().sum::<f64>() / (k - 1) as f64;
                    assert!((mean / 4096.0 - 1.0).abs() < 1e-9, "VCM*'s n_i average nΦ: {mean}");
                }
                let sum: f64 = path
                    .techniques()
                    .map(|t| path.balance_weight(t, &TechniqueSet::VCM, &setup, &reuse))
                    .sum();
                assert!((sum - 1.0).abs() < 1e-9, "trial {trial}, heuristic {heuristic}: {sum}");
            }
        }
    }

    #[test]
    fn banded_reuse_factors_are_within_delta_of_eq_10_on_paths() {
        let mut sampler = Sampler::from_seed(71);
        let (mut exact, mut banded) = (Vec::new(), Vec::new());
        let mut saturated = 0;
        for trial in 0..300 {
            let path = random_path(&mut sampler, 2 + trial % 9, trial % 2 == 1);
            let delta = 0.05;
            path.ovcm_reuse(&BandedReuse::new(4096.0, 0.5, 0.0), 1e-2, &mut exact);
            path.ovcm_reuse(&BandedReuse::new(4096.0, 0.5, delta), 1e-2, &mut banded);
            for (n, n_banded) in exact.iter().zip(&banded) {
                assert!((n - n_banded).abs() <= (delta as f64 + 1e-5) * n, "{n} {n_banded}");
                saturated += usize::from(*n_banded == 4096.0 || *n_banded == 1.0);
            }
        }
        assert!(saturated > 100, "the bands are used: {saturated}");
    }

    #[test]
    fn fused_ovcm_weights_equal_the_two_pass_ones() {
        let mut sampler = Sampler::from_seed(23);
        let setup = MergeSetup { merge_area: 1e-3, light_paths: 4096.0 };
        let (c, epsilon) = (0.5, 1e-2);
        let mut reuse = Vec::new();
        let mut checked = 0;
        for trial in 0..300 {
            let k = 2 + trial % 9;
            let mut path = random_path(&mut sampler, k, trial % 2 == 1);
            path.light_at_infinity = trial % 4 >= 2;
            let banded = BandedReuse::new(4096.0, c, 0.0);
            path.ovcm_reuse(&banded, epsilon, &mut reuse);
            for t in path.techniques() {
                let fused = path.balance_weight_with(
                    t,
                    &TechniqueSet::VCM,
                    &setup,
                    Reuse::Ovcm { reuse: banded, epsilon },
                    &mut Vec::new(),
                );
                let two_pass = path.balance_weight(t, &TechniqueSet::VCM, &setup, &reuse);
                assert_eq!(fused, two_pass, "trial {trial}, {t:?}");
                checked += usize::from(fused > 0.0);
            }
        }
        assert!(checked > 1000, "{checked} non-zero weights compared");
    }

    #[test]
    fn a_window_longer_than_the_path_gives_the_exact_footprints() {
        let mut sampler = Sampler::from_seed(83);
        let banded = BandedReuse::new(4096.0, 0.5, 0.0);
        let (mut exact, mut windowed) = (Vec::new(), Vec::new());
        let mut differing = 0;
        for trial in 0..300 {
            let k = 2 + trial % 9;
            let mut path = random_path(&mut sampler, k, trial % 2 == 1);
            path.light_at_infinity = trial % 4 >= 2;
            path.ovcm_reuse(&banded, 1e-2, &mut exact);
            path.windowed_ovcm_reuse(&banded, 1e-2, k, &mut windowed);
            // (The interior vertices: only they merge.)
            assert_eq!(exact[1..k], windowed[1..k], "trial {trial}: a window of k is no window");
            path.windowed_ovcm_reuse(&banded, 1e-2, 1, &mut windowed);
            differing += exact[1..k].iter().zip(&windowed[1..k]).filter(|(a, b)| a != b).count();
        }
        assert!(differing > 300, "a window of one event changes the counts: {differing}");
    }

    #[test]
    fn a_window_of_one_event_restarts_each_footprint_at_the_nearest_event() {
        // x_0 pinhole, x_1, x_2 (delta), x_3, x_4 light; by hand with ϵ = 0 and nΦ = 8.
        let vertex =
            |pdf_camera_w: f32, pdf_light_w: f32, distance_prev: f32, delta: bool| FullVertex {
                pdf_camera_a: 1.0,
                pdf_light_a: 1.0,
                pdf_camera_w,
                pdf_light_w,
                distance_prev,
                delta,
                photon_density: 0.0,
            };
        let path = FullPath {
            vertices: vec![
                vertex(1.0, 0.0, 0.0, false),
                vertex(4.0, 1.0, 2.0, false),
                vertex(1.0, 0.25, 1.0, true),
                vertex(16.0, 9.0, 3.0, false),
                vertex(1.0, 1.0, 0.5, false),
            ],
            light_hittable: true,
            light_area: 4.0,
            light_selection: 0.5,
            light_at_infinity: false,
        };
        let banded = BandedReuse::new(8.0, 0.5, 0.0);
        let mut n = Vec::new();
        path.windowed_ovcm_reuse(&banded, 0.0, 1, &mut n);
        // x_1: view from the pinhole (the exact one): √A = 2 / √4 = 1; light restarted at
        // x_3 (x_2 is a delta: no event), grown through x_2 by x_3's step 1/√0.25 = 2 over
        // 3 + 1: √A = 8, A = 64 / p0 = 128.
        assert_eq!(n[1], banded.factor(1.0, 128.0) as f64);
        // x_3: view restarted at x_1 (x_2 is a delta): step 1/√1 = 1 over 1 + 3: A = 16;
        // light from x_4, the light itself, so the exact footprint: √A = √4 + 1/√9 · 0.5.
        let light = (2.0f32 + 0.5 / 3.0) * (2.0 + 0.5 / 3.0) / 0.5;
        assert_eq!(n[3], banded.factor(16.0, light) as f64);
        assert_eq!(n[2], 1.0, "a delta vertex cannot merge");
        // The exact footprints differ at x_3: the view footprint also carries the pinhole's
        // step (√A = 1 + (1/√4 + 1) · 4 = 7).
        let mut exact = Vec::new();
        path.ovcm_reuse(&banded, 0.0, &mut exact);
        assert_eq!(exact[3], banded.factor(49.0, light) as f64);
        assert_ne!(exact[3], n[3]);
    }
}
