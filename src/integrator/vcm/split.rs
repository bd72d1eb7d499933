//! The adapter from the engine's sub-paths to the split evaluator (`crate::mis::split_path`):
//! for each technique, the two sides where they are stored, with what the technique's own
//! directions change near the joint — the same densities `general_path.rs` writes into an
//! assembled full path, so the two evaluators give the same weights.

use super::*;

/// What the split evaluator needs of the pass, besides the sides.
#[derive(Clone, Copy)]
pub(super) struct SplitWeights {
    pub(super) count: MergeCount,
    pub(super) epsilon: f32,
    pub(super) setup: MergeSetup,
    /// The view side's rule; the light side's differs only in whether its source is hittable.
    pub(super) view_rule: SideRule,
}

impl SplitWeights {
    fn weight<V, L>(&self, view: &Side<V>, light: &Side<L>, own: Own) -> f32
    where
        V: split_path::SubPathRecords + ?Sized,
        L: split_path::SubPathRecords + ?Sized,
    {
        profile::time(Kind::Mis, || {
            split_path::balance_weight(view, light, own, &self.setup, self.count) as f32
        })
    }

    /// The rule of a light side whose source view sub-paths can (`hittable`) or cannot hit.
    pub(super) fn light_rule(&self, hittable: bool) -> SideRule {
        let rule = light_side_rule(self.view_rule.set, self.view_rule.light_paths, hittable);
        SideRule { density_area: self.view_rule.density_area, ..rule }
    }

    /// VCM*: completes every light vertex again once the iteration's photon densities are
    /// known (they enter the prefix sums), each sub-path from its source.
    pub(super) fn complete_light_paths(
        &self,
        densities: &mut [SubPathDensities],
        paths: &[LightPathInfo],
    ) {
        // A chunk's sub-paths' densities follow one another: each runs to the next's source.
        let sources = paths.iter().map(|info| info.densities as usize);
        let ends = sources.clone().skip(1).chain([densities.len()]);
        for ((info, source), end) in paths.iter().zip(sources).zip(ends) {
            let rule = self.light_rule(info.hittable);
            let path = &mut densities[source..end];
            for m in 0..path.len() {
                let (before, rest) = path.split_at_mut(m);
                let previous = before.last();
                rule.count_density(&mut rest[0], previous, m);
                rule.close(&mut rest[0], previous, m, self.epsilon);
            }
        }
    }

    /// The footprint `from` grown across a segment of length `distance` whose direction was
    /// sampled with solid-angle density `pdf_w` (Eqs. 5–6).
    fn across(&self, from: Footprint, pdf_w: f32, distance: f32) -> Footprint {
        from.extend(Some(pdf_w), distance, self.epsilon)
    }

    /// A side of view vertices y_0 … y_{n−1}, the last one having sampled the direction
    /// back to y_{n−2} with density `rev_w` (converted to area at y_{n−2}; the pinhole keeps 0).
    fn view_side<'v>(
        &self,
        view: &'v [SubPathDensities],
        last_rev_a: f32,
        rev_w: f32,
    ) -> Side<'v, [SubPathDensities]> {
        let n = view.len();
        let mut side = Side::stored(view, self.view_rule, 1.0);
        side.last_rev_a = last_rev_a;
        if n >= 3 {
            let here = view[n - 1];
            let rev_a = rev_w * here.cos_prev / (here.distance_prev * here.distance_prev);
            side.before_last_rev = (rev_a, Step::Density(rev_w));
        }
        side
    }

    /// A side of light vertices z_0 (the source) … z_{t−1}: the technique reaches z_{t−1}
    /// with `last_rev_a` per area, and z_{t−1} samples its predecessor with `rev_w`.
    fn light_side<'l>(
        &self,
        light: &'l [SubPathDensities],
        info: &LightPathInfo,
        last_rev_a: f32,
        rev_w: f32,
    ) -> Side<'l, [SubPathDensities]> {
        let t = light.len();
        let mut side = Side::stored(light, self.light_rule(info.hittable), info.selection);
        side.last_rev_a = last_rev_a;
        if t >= 2 {
            let rev_a = toward_source_area(rev_w, &light[t - 1], t == 2, info);
            side.before_last_rev = (rev_a, Step::Density(rev_w));
        }
        side
    }

    /// A light side of one vertex, the source `source` reached from the view side with
    /// `rev_a` per area: next-event estimation's and emitter hits' x_k.
    fn source_side<'s>(
        &self,
        source: &'s [SubPathDensities; 1],
        pick: f32,
        hittable: bool,
    ) -> Side<'s, [SubPathDensities]> {
        Side::stored(&source[..], self.light_rule(hittable), pick)
    }
}

/// The techniques a view vertex takes part in, seen from the view side.
pub(super) fn view_side_rule(set: TechniqueSet, light_paths: f64) -> SideRule {
    SideRule { is_view: true, set, light_paths, source_hittable: false, density_area: None }
}

/// The same for a light vertex whose source view sub-paths can (`hittable`) or cannot hit.
pub(super) fn light_side_rule(set: TechniqueSet, light_paths: f64, hittable: bool) -> SideRule {
    let source_hittable = set.emitter_hits && hittable;
    SideRule { is_view: false, set, light_paths, source_hittable, density_area: None }
}

impl VcmPass<'_> {
    /// The split evaluator, if it weighs this pass's techniques (built once per pass).
    pub(super) fn split(&self) -> Option<&SplitWeights> {
        self.split.as_ref()
    }
}

impl SplitWeights {
    /// The split evaluator of an iteration with constants `k`, if `engine` weighs with it.
    pub(super) fn for_pass(engine: &Vcm, k: &IterationConstants) -> Option<SplitWeights> {
        let light_paths = k.light_path_count as f64;
        let merge_area = PI * k.radius * k.radius;
        let (count, epsilon, density_area) = match engine.settings.weighting {
            Weighting::Ovcm { epsilon, full_path: false, .. } => {
                (MergeCount::Ovcm { reuse: k.ovcm?, epsilon }, epsilon, None)
            }
            Weighting::VcmStar { full_path: false, .. } => {
                let count = MergeCount::VcmStar { light_paths, merge_area, joint_density: None };
                // VCM* keeps the split records too; it does not read their footprints.
                (count, crate::footprint::DEFAULT_EPSILON, Some(merge_area))
            }
            _ => return None,
        };
        let mut view_rule = view_side_rule(engine.techniques, light_paths);
        view_rule.density_area = density_area;
        Some(SplitWeights {
            count,
            epsilon,
            setup: MergeSetup { merge_area: merge_area as f64, light_paths },
            view_rule,
        })
    }
}

impl SplitWeights {
    /// t = 0: the view sub-path x_0 … x_k (`view`) ended on a surface light.
    pub(super) fn emitter_hit(&self, view: &[SubPathDensities], hit: &EmitterHit) -> f32 {
        let k = view.len() - 1;
        let on_light = view[k];
        let source = [SubPathDensities {
            own_a: hit.pick * hit.pdf_pos,
            rev_a: on_light.own_a,
            footprint: Footprint::start(1.0 / hit.pdf_pos),
            ..SubPathDensities::default()
        }];
        let light = self.source_side(&source, hit.pick, true);
        let d = on_light.distance_prev;
        let last_rev_a = hit.pdf_dir * on_light.cos_prev / (d * d);
        let mut view_side = Side::stored(&view[..k], self.view_rule, 1.0);
        view_side.last_rev_a = last_rev_a;
        view_side.other_footprint = self.across(source[0].footprint, hit.pdf_dir, d);
        view_side.other_p0 = hit.pick;
        self.weight(&view_side, &light, Own::LightSource)
    }

    /// The source vertex of a distant light reached from the view side with `camera_pdf_w`
    /// (per solid angle: a direction), and the light footprint its parallel beam brings to
    /// the last view vertex.
    fn distant_source(
        &self,
        end: &DistantEnd,
        camera_pdf_w: f32,
    ) -> ([SubPathDensities; 1], Footprint) {
        let start = Footprint::start(1.0 / end.pdf_pos);
        // A sun's direction is a delta: an infinite density, no solid angle in the footprint.
        let pdf_dir = if end.delta_direction { f32::INFINITY } else { end.pdf_dir };
        let source = SubPathDensities {
            own_a: end.pick * end.pdf_dir,
            rev_a: camera_pdf_w,
            footprint: start,
            ..SubPathDensities::default()
        };
        ([source], start.extend_parallel(Some(pdf_dir), self.epsilon))
    }

    /// t = 0 on a distant light: the view sub-path `view` escaped with density `pdf_w` along a
    /// direction at cosine `cos` to its last vertex's normal.
    pub(super) fn distant_hit(
        &self,
        view: &[SubPathDensities],
        end: &DistantEnd,
        pdf_w: f32,
        cos: f32,
    ) -> f32 {
        let (source, beam) = self.distant_source(end, pdf_w);
        let light = self.source_side(&source, end.pick, !end.delta_direction);
        // The last view vertex's reverse density was set when it sampled the escape.
        let mut view_side = Side::stored(view, self.view_rule, 1.0);
        view_side.last_rev_a = end.pdf_pos * cos;
        view_side.other_footprint = beam;
        view_side.other_p0 = end.pick;
        self.weight(&view_side, &light, Own::LightSource)
    }

    /// t = 1 on a distant light: next-event estimation from the last view vertex.
    pub(super) fn distant_next_event(
        &self,
        view: &[SubPathDensities],
        end: &DistantEnd,
        cos_to_light: f32,
        bsdf_fwd_w: f32,
        bsdf_rev_w: f32,
    ) -> f32 {
        let (source, beam) = self.distant_source(end, bsdf_fwd_w);
        let light = self.source_side(&source, end.pick, !end.delta_direction);
        let mut view_side = self.view_side(view, end.pdf_pos * cos_to_light, bsdf_rev_w);
        view_side.other_footprint = beam;
        view_side.other_p0 = end.pick;
        self.weight(&view_side, &light, Own::Joint)
    }

    /// t = 1: next-event estimation from the last view vertex to a light at a finite distance.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn next_event(
        &self,
        view: &[SubPathDensities],
        ls: &LightSample,
        light: &Light,
        pick: f32,
        cos_to_light: f32,
        bsdf_fwd_w: f32,
        bsdf_rev_w: f32,
    ) -> f32 {
        let d = ls.distance;
        let surface = matches!(light, Light::Triangle(_) | Light::Sphere(_));
        let area = if surface { 1.0 / ls.emission_pdf_a } else { 0.0 };
        let source = [SubPathDensities {
            own_a: pick * ls.emission_pdf_a,
            rev_a: bsdf_fwd_w * ls.cos_at_light / (d * d),
            footprint: Footprint::start(area),
            ..SubPathDensities::default()
        }];
        let light_side = self.source_side(&source, pick, surface);
        let last_rev_a = ls.emission_pdf_w * cos_to_light / (d * d);
        let mut view_side = self.view_side(view, last_rev_a, bsdf_rev_w);
        view_side.other_footprint = self.across(source[0].footprint, ls.emission_pdf_w, d);
        view_side.other_p0 = pick;
        self.weight(&view_side, &light_side, Own::Joint)
    }

    /// 2 ≤ s ≤ k: the last view vertex joined to the last vertex of `light` along `link`.
    pub(super) fn connection(
        &self,
        view: &[SubPathDensities],
        light: &[SubPathDensities],
        info: &LightPathInfo,
        link: &Link,
    ) -> f32 {
        let (Some(y), Some(z)) = (view.last(), light.last()) else { return 0.0 };
        let mut view_side = self.view_side(view, link.light_fwd_a, link.camera_rev_w);
        let mut light_side = self.light_side(light, info, link.camera_fwd_a, link.light_rev_w);
        view_side.other_footprint = self.across(z.footprint, link.light_fwd_w, link.distance);
        view_side.other_p0 = info.selection;
        light_side.other_footprint = self.across(y.footprint, link.camera_fwd_w, link.distance);
        self.weight(&view_side, &light_side, Own::Joint)
    }

    /// s = 1: the last vertex of `light` connected to the camera, which picks it with
    /// `camera_pdf_a` per area (per pixel: `pixel_pdf_w` per solid angle) at `distance`.
    pub(super) fn light_tracing(
        &self,
        light: &[SubPathDensities],
        info: &LightPathInfo,
        camera_pdf_a: f32,
        pixel_pdf_w: f32,
        distance: f32,
        light_rev_w: f32,
    ) -> f32 {
        let pinhole = [SubPathDensities { own_a: 1.0, ..SubPathDensities::default() }];
        let view_side = Side::stored(&pinhole[..], self.view_rule, 1.0);
        let mut light_side = self.light_side(light, info, camera_pdf_a, light_rev_w);
        light_side.other_footprint = self.across(Footprint::start(0.0), pixel_pdf_w, distance);
        self.weight(&view_side, &light_side, Own::Joint)
    }

    /// A merge of the last view vertex with `photon`, the last vertex of `light`;
    /// `camera_fwd_w` is the view vertex's density of the photon's incoming direction,
    /// `camera_rev_w` of its own predecessor.
    pub(super) fn merge(
        &self,
        view: &[SubPathDensities],
        light: &[SubPathDensities],
        info: &LightPathInfo,
        camera_fwd_w: f32,
        camera_rev_w: f32,
    ) -> f32 {
        let (Some(y), Some(photon)) = (view.last(), light.last()) else { return 0.0 };
        // x_i is sampled by both sides: the photon's own density is its light-side one. The
        // light side ends at the photon's predecessor, which the view vertex reaches along
        // the photon's incoming direction.
        let mut view_side = self.view_side(view, photon.own_a, camera_rev_w);
        view_side.other_footprint = photon.footprint;
        view_side.other_p0 = info.selection;
        let before = &light[..light.len() - 1];
        let last_rev_a = toward_source_area(camera_fwd_w, photon, light.len() == 2, info);
        let mut light_side = Side::stored(before, self.light_rule(info.hittable), info.selection);
        light_side.last_rev_a = last_rev_a;
        // VCM*: the merge vertex's density is the mean of what both of its vertices see.
        let count = match self.count {
            MergeCount::VcmStar { light_paths, merge_area, .. } => {
                let joint_density = Some(0.5 * (y.photon_density + photon.photon_density));
                MergeCount::VcmStar { light_paths, merge_area, joint_density }
            }
            count => count,
        };
        light_side.other_footprint = self.across(y.footprint, camera_fwd_w, photon.distance_prev);
        SplitWeights { count, ..*self }.weight(&view_side, &light_side, Own::ViewMerge)
    }
}
