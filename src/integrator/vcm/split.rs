//! The split evaluator (`crate::mis::split_path`) as the engine's weights: for each technique,
//! the two sides where they are stored, with what the technique's own directions change near
//! the joint — the same densities src/integrator/vcm/general_path.rs writes into an assembled
//! full path, so the two evaluators give the same weights. Its recorder keeps every sub-path
//! vertex's densities with its footprint and prefix sums.

use super::light_path::LightChunk;
use super::photon_in;
use super::record::{self, Densities, MakeRecord, Records, SubPathRecorder};
use super::vertex::{toward_source_area, LightEnd, LightPathInfo};
use super::view_path::ViewVertex;
use super::weights::{
    CameraLink, DistantEnd, EmitterHit, EnvironmentHit, Link, MergeSample, NextEvent, Weights,
};
use super::{Arrival, Buffers, IterationConstants, Photon, PhotonBuffers, Vcm, VertexRef};
use crate::footprint::Footprint;
use crate::mis::full_path::{MergeSetup, TechniqueSet};
use crate::mis::prepared_side::{self, Approach, PathSteps, Predecessor, PreparedSide, SideTerms};
use crate::mis::split_path::{self, MergeCount, Own, Side, SideRule, Step};
use crate::mis::sub_path::SubPathDensities;
use crate::timing::{self as profile, Kind};
use std::cell::RefCell;

/// What the split evaluator needs of the pass, besides the sides.
#[derive(Clone, Copy)]
pub(super) struct SplitWeights {
    pub(super) count: MergeCount,
    pub(super) epsilon: f32,
    pub(super) setup: MergeSetup,
    /// The view side's rule; the light side's differs only in whether its source is hittable.
    pub(super) view_rule: SideRule,
    /// The light side's rules, of sources that view sub-paths cannot ([0]) and can ([1]) hit.
    light_rules: [SideRule; 2],
    /// Whether the techniques read prepared sides (`crate::mis::prepared_side`) instead of
    /// walking them: every count but VCM*'s and the bands'. Emitter hits walk anyway (their
    /// view side ends before the vertex the techniques are prepared at).
    prepared: bool,
}

/// The split evaluator's working memory of one thread: the view side prepared at the view
/// vertex whose techniques are being weighed ([`Weights::prepare_view`]).
#[derive(Default)]
pub(super) struct ViewScratch {
    side: PreparedSide,
    store: Vec<Predecessor>,
    steps: PathSteps,
    /// The length of the view sub-path it was prepared for (0: none).
    prepared_for: usize,
}

/// A photon of the split evaluator: the light vertex, and its light side prepared for merges
/// (unused by VCM* and the bands, which walk the vertex's sub-path).
#[derive(Debug, Clone, Copy)]
pub(super) struct SplitPhoton {
    vertex: VertexRef,
    arrival: Arrival,
    side: PreparedSide,
}

impl Photon for SplitPhoton {
    fn vertex(&self) -> VertexRef {
        self.vertex
    }

    /// Kept with the photon: a merge disc's photons are then read in the tree's order, and
    /// their light vertices not at all.
    fn arrival(&self, _: &[LightChunk]) -> Arrival {
        self.arrival
    }

    fn buffers(buffers: &mut Buffers) -> &mut PhotonBuffers<Self> {
        &mut buffers.split_photons
    }
}

impl SplitWeights {
    fn weight<V, L>(&self, view: &Side<V>, light: &Side<L>, own: Own) -> f32
    where
        V: split_path::SubPathRecords + ?Sized,
        L: split_path::SubPathRecords + ?Sized,
    {
        self.weight_counting(view, light, own, self.count)
    }

    /// [`Self::weight`] with merges counting `count` (a merge's own VCM* density).
    fn weight_counting<V, L>(
        &self,
        view: &Side<V>,
        light: &Side<L>,
        own: Own,
        count: MergeCount,
    ) -> f32
    where
        V: split_path::SubPathRecords + ?Sized,
        L: split_path::SubPathRecords + ?Sized,
    {
        profile::time(Kind::Mis, || {
            split_path::balance_weight(view, light, own, &self.setup, count) as f32
        })
    }

    /// The rule of a light side whose source view sub-paths can (`hittable`) or cannot hit.
    pub(super) fn light_rule(&self, hittable: bool) -> SideRule {
        self.light_rules[usize::from(hittable)]
    }

    /// [`Self::light_rule`] from the view side's rule.
    fn light_rule_of(view_rule: &SideRule, hittable: bool) -> SideRule {
        let rule = light_side_rule(view_rule.set, view_rule.light_paths, hittable);
        SideRule {
            density_area: view_rule.density_area,
            keeps_tails: view_rule.keeps_tails,
            ..rule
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
    SideRule {
        is_view: true,
        set,
        light_paths,
        source_hittable: false,
        density_area: None,
        keeps_tails: true,
    }
}

/// The same for a light vertex whose source view sub-paths can (`hittable`) or cannot hit.
pub(super) fn light_side_rule(set: TechniqueSet, light_paths: f64, hittable: bool) -> SideRule {
    let source_hittable = set.emitter_hits && hittable;
    SideRule {
        is_view: false,
        set,
        light_paths,
        source_hittable,
        density_area: None,
        keeps_tails: true,
    }
}

impl SplitWeights {
    /// The split evaluator of an iteration with constants `k` of `engine`, whose rule
    /// `Vcm::new` has checked it can weigh.
    fn new(engine: &Vcm, k: &IterationConstants) -> SplitWeights {
        let reuse = &k.reuse;
        let light_paths = reuse.light_paths as f64;
        // `None` only for the correlation rules and OVCM's windowed footprints, which
        // `Vcm::new` refuses with this evaluator (`Evaluator::weighs`).
        let count = reuse.merge_count().unwrap_or(MergeCount::Uniform(light_paths));
        let mut view_rule = view_side_rule(engine.techniques, light_paths);
        // VCM* weights its prefix sums by the photon density; the others do not.
        view_rule.density_area =
            matches!(count, MergeCount::VcmStar { .. }).then_some(reuse.merge_area);
        // Only VCM*'s walks and OVCM's bands read the vertices' prefix sums.
        view_rule.keeps_tails = match count {
            MergeCount::VcmStar { .. } => true,
            MergeCount::Ovcm { reuse, .. } => reuse.is_banded(),
            MergeCount::Uniform(_) => false,
        };
        let light_rules =
            [false, true].map(|hittable| SplitWeights::light_rule_of(&view_rule, hittable));
        let prepared = reuse.rule.prepares_sides()
            && matches!(count, MergeCount::Uniform(_) | MergeCount::Ovcm { .. });
        SplitWeights {
            count,
            epsilon: reuse.rule.footprint_epsilon(),
            setup: reuse.setup(),
            view_rule,
            light_rules,
            prepared,
        }
    }
}

impl SplitWeights {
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
    fn distant_hit(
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

    /// t = 1 on a distant light: next-event estimation from the last view vertex (from its
    /// `prepared` view side, if given).
    fn distant_next_event(
        &self,
        at: &ViewVertex,
        end: &DistantEnd,
        sample: &NextEvent,
        prepared: Option<&mut ViewScratch>,
    ) -> f32 {
        let (source, beam) = self.distant_source(end, sample.bsdf_fwd_w);
        let last_rev_a = end.pdf_pos * sample.cos_to_light;
        let hittable = !end.delta_direction;
        if let Some(scratch) = prepared {
            let source = (&source[0], hittable);
            return self.prepared_next_event(at, scratch, sample, source, (beam, last_rev_a));
        }
        let light = self.source_side(&source, end.pick, hittable);
        let mut view_side = self.view_side(at.view, last_rev_a, sample.bsdf_rev_w);
        view_side.other_footprint = beam;
        view_side.other_p0 = end.pick;
        self.weight(&view_side, &light, Own::Joint)
    }

    /// t = 1: next-event estimation from the last view vertex to a light at a finite distance
    /// (from its `prepared` view side, if given).
    fn finite_next_event(
        &self,
        at: &ViewVertex,
        sample: &NextEvent,
        prepared: Option<&mut ViewScratch>,
    ) -> f32 {
        let (ls, pick) = (sample.ls, sample.pick);
        let d = ls.distance;
        let surface = sample.on_surface();
        let area = if surface { 1.0 / ls.emission_pdf_a } else { 0.0 };
        let source = [SubPathDensities {
            own_a: pick * ls.emission_pdf_a,
            rev_a: sample.bsdf_fwd_w * ls.cos_at_light / (d * d),
            footprint: Footprint::start(area),
            ..SubPathDensities::default()
        }];
        let last_rev_a = ls.emission_pdf_w * sample.cos_to_light / (d * d);
        let other = self.across(source[0].footprint, ls.emission_pdf_w, d);
        if let Some(scratch) = prepared {
            let source = (&source[0], surface);
            return self.prepared_next_event(at, scratch, sample, source, (other, last_rev_a));
        }
        let light_side = self.source_side(&source, pick, surface);
        let mut view_side = self.view_side(at.view, last_rev_a, sample.bsdf_rev_w);
        view_side.other_footprint = other;
        view_side.other_p0 = pick;
        self.weight(&view_side, &light_side, Own::Joint)
    }
}

impl SplitWeights {
    /// Prepares the view side of `at` in `scratch`: its steps caught up with the vertices the
    /// view sub-path reached since the last preparation, then the side itself.
    fn prepare_view_side(&self, at: &ViewVertex, scratch: &mut ViewScratch) {
        let view = at.view;
        let a = view.len();
        let ViewScratch { side, store, steps, prepared_for } = scratch;
        steps.update(view, a - 1, &self.view_rule, 1.0);
        let y = &view[a - 1];
        // rev_a of y_{a−2} per unit of the density W it is sampled with (the pinhole y_0
        // takes no part).
        let g = if a >= 3 { y.cos_prev / (y.distance_prev * y.distance_prev) } else { 0.0 };
        store.clear();
        *side = PreparedSide::prepare(view, steps, a - 1, g, 1.0, store);
        *prepared_for = a;
    }
    fn view_terms(
        &self,
        at: &ViewVertex,
        scratch: &mut ViewScratch,
        approach: &Approach,
    ) -> SideTerms {
        if scratch.prepared_for != at.view.len() {
            self.prepare_view_side(at, scratch);
        }
        let area = self.setup.merge_area;
        scratch.side.joined_terms::<true>(&scratch.store, approach, area, self.count)
    }

    /// The joint connection's term of a technique joining view vertex `y` (a connection, not
    /// light tracing) to a light vertex that is (`light_connects`) or is not a delta vertex.
    fn joint(&self, y: &SubPathDensities, light_connects: bool) -> f64 {
        let connects = self.view_rule.set.connections && !y.delta && light_connects;
        if connects {
            1.0
        } else {
            0.0
        }
    }

    /// A light side of the source `source` alone (next-event estimation), whose light view
    /// sub-paths can (`hittable`) or cannot hit: the view sub-path reaching it.
    fn source_total(&self, source: &SubPathDensities, hittable: bool) -> f64 {
        let reach = self.light_rule(hittable).connection(0, source, false);
        reach * (source.rev_a as f64 / source.own_a as f64)
    }

    /// Next-event estimation's weight from the prepared view side: the light side is the
    /// source `source` (`hittable` or not) of the light the sample picked, its footprint
    /// grown into the view vertex `other`, the view vertex reached with `last_rev_a`.
    fn prepared_next_event(
        &self,
        at: &ViewVertex,
        scratch: &mut ViewScratch,
        sample: &NextEvent,
        (source, hittable): (&SubPathDensities, bool),
        (other, last_rev_a): (Footprint, f32),
    ) -> f32 {
        let Some(y) = at.view.last() else { return 0.0 };
        let light_scale = 1.0 / sample.pick.sqrt();
        let approach =
            Approach { other, other_scale: light_scale, last_rev_a, rev_w: sample.bsdf_rev_w };
        profile::time(Kind::Mis, || {
            let view = self.view_terms(at, scratch, &approach);
            let light = self.source_total(source, hittable);
            let joint = self.joint(y, !source.delta);
            prepared_side::balance(joint, joint, view.total, light) as f32
        })
    }

    /// [`Weights::connection`] from the prepared view side and the light vertex's prepared
    /// light side.
    fn prepared_connection(
        &self,
        at: &ViewVertex,
        scratch: &mut ViewScratch,
        link: &Link,
        (light_side, store): (&PreparedSide, &[Predecessor]),
    ) -> f32 {
        let (view, info) = (at.view, link.joined.info);
        let Some(y) = view.last() else { return 0.0 };
        let z = &link.joined.vertex;
        let approach = Approach {
            other: self.across(light_side.footprint, link.light_fwd_w, link.distance),
            other_scale: light_side.light_scale,
            last_rev_a: link.light_fwd_a,
            rev_w: link.camera_rev_w,
        };
        let light_approach = Approach {
            other: self.across(y.footprint, link.camera_fwd_w, link.distance),
            other_scale: 1.0,
            last_rev_a: link.camera_fwd_a,
            rev_w: link.light_rev_w,
        };
        debug_assert!(!z.delta && info.selection > 0.0);
        profile::time(Kind::Mis, || {
            let area = self.setup.merge_area;
            let view = self.view_terms(at, scratch, &approach);
            let light = light_side.joined_terms::<false>(store, &light_approach, area, self.count);
            let joint = self.joint(y, true);
            prepared_side::balance(joint, joint, view.total, light.total) as f32
        })
    }

    /// [`Weights::light_tracing`] from the light vertex's prepared side: the view side is the
    /// pinhole alone, which adds nothing.
    fn prepared_light_tracing(
        &self,
        camera: &CameraLink,
        (light_side, store): (&PreparedSide, &[Predecessor]),
    ) -> f32 {
        let approach = Approach {
            other: self.across(Footprint::start(0.0), camera.pixel_pdf_w, camera.distance),
            other_scale: 1.0,
            last_rev_a: camera.camera_pdf_a,
            rev_w: camera.light_rev_w,
        };
        let connects = self.view_rule.set.light_tracing && !camera.joined.vertex.delta;
        let joint = if connects { self.setup.light_paths } else { 0.0 };
        profile::time(Kind::Mis, || {
            let area = self.setup.merge_area;
            let light = light_side.joined_terms::<false>(store, &approach, area, self.count);
            prepared_side::balance(joint, joint, 0.0, light.total) as f32
        })
    }

    /// [`Weights::merge`] from the prepared view side and the photon's prepared light side.
    fn prepared_merge(
        &self,
        at: &ViewVertex,
        scratch: &mut ViewScratch,
        merge: &MergeSample<SplitPhoton>,
    ) -> f32 {
        let Some(y) = at.view.last() else { return 0.0 };
        let side = &merge.photon.side;
        let store = &merge.chunks[merge.photon.vertex.chunk as usize].predecessors;
        // The photon is x_i itself: its own density is its light-side one, and its light
        // footprint is already at the view vertex. The light side ends before the photon,
        // which the view vertex reaches along the photon's incoming direction.
        let approach = Approach {
            other: side.footprint,
            other_scale: side.light_scale,
            last_rev_a: side.own_a,
            rev_w: merge.camera_rev_w,
        };
        let light_approach = Approach {
            other: y.footprint,
            other_scale: 1.0,
            last_rev_a: 0.0,
            rev_w: merge.camera_fwd_w,
        };
        profile::time(Kind::Mis, || {
            let area = self.setup.merge_area;
            let view = self.view_terms(at, scratch, &approach);
            let light = side.light_terms(store, &light_approach, area, self.count);
            let joint = self.joint(y, light.joint_connects);
            prepared_side::balance(view.merge_at_joint, joint, view.total, light.total) as f32
        })
    }
}

thread_local! {
    /// The split evaluator's per-thread buffers: a view sub-path and its prepared side.
    static VIEW_BUFFERS: RefCell<(Vec<SubPathDensities>, ViewScratch)> =
        RefCell::new(Default::default());
}

impl Weights for SplitWeights {
    type Recorder = SplitWeights;
    type Kept = SplitWeights;
    type Scratch = ViewScratch;
    const KEEPS_DENSITIES: bool = true;
    type Photon = SplitPhoton;

    fn photon(&self, chunk: &LightChunk, vertex: VertexRef) -> SplitPhoton {
        let index = vertex.index as usize;
        let side = chunk.photon_sides.get(index).copied().unwrap_or_default();
        SplitPhoton { vertex, arrival: Arrival::of(&chunk.vertices[index]), side }
    }

    /// The light side of the vertex just stored, prepared for the merges that will find it,
    /// the connections that will join it and its light tracing.
    fn prepare_light_vertex(&self, chunk: &mut LightChunk, info: &LightPathInfo, source: usize) {
        if !self.prepared {
            return;
        }
        let LightChunk { vertices, densities, photon_sides, predecessors, path_steps, .. } = chunk;
        let Some(v) = vertices.last() else { return };
        let b = v.path_length as usize;
        let path = &densities[source..=source + b];
        // As the light walk scales its roots: once, by 1 / √p0.
        let light_scale = 1.0 / info.selection.sqrt();
        path_steps.update(path, b, &self.light_rule(info.hittable), light_scale);
        // rev_a of the vertex's predecessor per unit of the density W it is sampled with.
        let g = toward_source_area(1.0, &path[b], b == 1, info);
        let side = PreparedSide::prepare(path, path_steps, b, g, light_scale, predecessors);
        debug_assert_eq!(photon_sides.len() + 1, vertices.len(), "sides follow the vertices");
        photon_sides.push(side);
    }

    /// A new view vertex: its view side is prepared when its first technique with a weight to
    /// compute needs it (most vertices' shadow rays or empty merge discs leave some without).
    fn prepare_view(&self, at: &ViewVertex, scratch: &mut ViewScratch) {
        let a = at.view.len();
        if !self.prepared || a < 2 {
            return;
        }
        // Every view sub-path's first vertex comes with the pinhole alone before it.
        if a == 2 {
            scratch.steps.restart();
        }
        scratch.prepared_for = 0;
    }

    fn for_pass(engine: &Vcm, k: &IterationConstants) -> SplitWeights {
        SplitWeights::new(engine, k)
    }

    fn recorder(&self) -> &SplitWeights {
        self
    }

    fn kept(&self) -> &SplitWeights {
        self
    }

    fn with_buffers<R>(f: impl FnOnce(&mut Vec<SubPathDensities>, &mut ViewScratch) -> R) -> R {
        VIEW_BUFFERS.with(|buffers| match buffers.try_borrow_mut() {
            Ok(mut buffers) => {
                let (view, scratch) = &mut *buffers;
                f(view, scratch)
            }
            // Re-entered on this thread (a probe inside a render): buffers of its own.
            Err(_) => f(&mut Vec::new(), &mut ViewScratch::default()),
        })
    }

    /// VCM*: every light vertex completed again, each sub-path from its source, once the
    /// iteration's photon densities are known (they enter the prefix sums).
    fn complete_light_paths(&self, densities: &mut [SubPathDensities], paths: &[LightPathInfo]) {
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

    /// t = 0: the view sub-path x_0 … x_k ended on a surface light.
    fn emitter_hit(&self, at: &ViewVertex, hit: &EmitterHit, _: &mut ViewScratch) -> f32 {
        let view = at.view;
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

    fn environment(&self, hit: &EnvironmentHit, _: &mut ViewScratch) -> Option<f32> {
        let (state, view) = (hit.state, hit.view);
        let end = hit.distant_end()?;
        Some(self.distant_hit(view, &end, state.pending_pdf_w, state.pending_cos))
    }

    fn next_event(&self, at: &ViewVertex, sample: &NextEvent, scratch: &mut ViewScratch) -> f32 {
        let prepared = self.prepared.then_some(scratch);
        match sample.distant_end() {
            Some(end) => self.distant_next_event(at, &end, sample, prepared),
            None => self.finite_next_event(at, sample, prepared),
        }
    }

    /// 2 ≤ s ≤ k: the last view vertex joined to the last vertex of the light side.
    fn connection(&self, at: &ViewVertex, link: &Link, scratch: &mut ViewScratch) -> f32 {
        let joined = &link.joined;
        if let (true, Some(light_side)) = (self.prepared, joined.prepared) {
            return self.prepared_connection(at, scratch, link, light_side);
        }
        let (view, light, info) = (at.view, joined.path, joined.info);
        let (Some(y), Some(z)) = (view.last(), light.last()) else { return 0.0 };
        let mut view_side = self.view_side(view, link.light_fwd_a, link.camera_rev_w);
        let mut light_side = self.light_side(light, info, link.camera_fwd_a, link.light_rev_w);
        view_side.other_footprint = self.across(z.footprint, link.light_fwd_w, link.distance);
        view_side.other_p0 = info.selection;
        light_side.other_footprint = self.across(y.footprint, link.camera_fwd_w, link.distance);
        self.weight(&view_side, &light_side, Own::Joint)
    }

    /// s = 1: the last vertex of the light side connected to the camera.
    fn light_tracing(&self, camera: &CameraLink, _: &mut ViewScratch) -> f32 {
        let joined = &camera.joined;
        if let (true, Some(light_side)) = (self.prepared, joined.prepared) {
            return self.prepared_light_tracing(camera, light_side);
        }
        let (light, info) = (joined.path, joined.info);
        let pinhole = [SubPathDensities { own_a: 1.0, ..SubPathDensities::default() }];
        let view_side = Side::stored(&pinhole[..], self.view_rule, 1.0);
        let mut light_side = self.light_side(light, info, camera.camera_pdf_a, camera.light_rev_w);
        light_side.other_footprint =
            self.across(Footprint::start(0.0), camera.pixel_pdf_w, camera.distance);
        self.weight(&view_side, &light_side, Own::Joint)
    }

    /// A merge of the last view vertex with `photon`, the last vertex of its light sub-path.
    fn merge(
        &self,
        at: &ViewVertex,
        merge: &MergeSample<SplitPhoton>,
        scratch: &mut ViewScratch,
    ) -> f32 {
        if self.prepared {
            return self.prepared_merge(at, scratch, merge);
        }
        let (camera_fwd_w, camera_rev_w) = (merge.camera_fwd_w, merge.camera_rev_w);
        let LightEnd { path: light, info, .. } = photon_in(merge.chunks, merge.photon.vertex);
        let view = at.view;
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
        self.weight_counting(&view_side, &light_side, Own::ViewMerge, count)
    }
}

/// The split records: each vertex's densities, its footprint grown from its predecessor's, and
/// once its reverse densities are known its footprint step and prefix sums
/// (`SideRule::close`); VCM*'s density sums as each vertex is reached.
impl SubPathRecorder for SplitWeights {
    fn start_view(&self, view: &mut Records) {
        Densities.start_view(view);
    }

    fn view_vertex(&self, view: &mut Records, here: impl MakeRecord) {
        let mut here = here();
        if let Some(previous) = view.last() {
            here.grow_footprint(previous, self.epsilon);
        }
        self.view_rule.count_density(&mut here, view.last(), view.len());
        view.push(here);
    }

    fn view_scattered(&self, view: &mut Records, rev_w: f32) {
        if let Some(m) = record::set_view_predecessor_rev(view, rev_w) {
            let (before, rest) = view.split_at_mut(m);
            self.view_rule.close(&mut rest[0], before.last(), m, self.epsilon);
        }
    }

    fn light_source(&self, out: &mut Records, source: impl MakeRecord) {
        out.push(source());
    }

    fn light_vertex(&self, out: &mut Records, here: impl MakeRecord, parallel_beam: bool) {
        let mut here = here();
        let previous = &out[out.len() - 1];
        if parallel_beam {
            // A parallel beam from a distant light's disk keeps the disk's width.
            here.footprint = previous.footprint.extend_parallel(Some(here.own_w), self.epsilon);
        } else {
            here.grow_footprint(previous, self.epsilon);
        }
        out.push(here);
    }

    fn light_scattered(&self, out: &mut Records, start: usize, rev_w: f32, info: &LightPathInfo) {
        let n = record::set_light_predecessor_rev(out, start, rev_w, info);
        let rule = self.light_rule(info.hittable);
        let m = n - start;
        let (before, rest) = out.split_at_mut(n);
        let earlier = (m >= 1).then(|| &before[n - 1]);
        rule.close(&mut rest[0], earlier, m, self.epsilon);
    }
}
