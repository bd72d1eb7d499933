//! The constant-cost VCM weights: three partial sums carried along each sub-path
//! (Georgiev et al. 2012, "Implementing Vertex Connection and Merging", cited as
//! [tech. rep. (N)]). With them every technique's balance weight costs O(1), but only when
//! every merge counts the same n = nΦ — which is what OVCM gives up.
//!
//! Each sub-path vertex carries `d_vcm`, `d_vc`, `d_vm`: sums of density ratios of the
//! techniques that would have sampled the sub-path's vertices from the other side, divided
//! by the density of the technique that did. Update order per segment: [`PartialSums::after_hit`]
//! once the segment's end is known, then [`PartialSums::after_scatter`] when the next direction
//! is sampled.

/// Per-iteration constants [tech. rep. (20)], with n_VC = 1 and n_VM = nΦ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VcmWeights {
    /// η = π r² nΦ when merging is enabled, else 0.
    pub vm: f32,
    /// 1 / η when connecting is enabled, else 0.
    pub vc: f32,
    /// nΦ, the light sub-paths per iteration (light tracing's count).
    pub light_paths: f32,
}

impl VcmWeights {
    pub fn new(merge_area: f32, light_paths: f32, connections: bool, merges: bool) -> VcmWeights {
        let eta = merge_area * light_paths;
        VcmWeights {
            vm: if merges { eta } else { 0.0 },
            vc: if connections { 1.0 / eta } else { 0.0 },
            light_paths,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PartialSums {
    pub d_vcm: f32,
    pub d_vc: f32,
    pub d_vm: f32,
}

impl PartialSums {
    /// A view sub-path whose first direction had density `pixel_pdf_w` per pixel
    /// [tech. rep. (31)-(33)].
    pub fn camera_start(w: &VcmWeights, pixel_pdf_w: f32) -> PartialSums {
        PartialSums { d_vcm: w.light_paths / pixel_pdf_w, d_vc: 0.0, d_vm: 0.0 }
    }

    /// A light sub-path: `direct_pdf` is the density with which next-event estimation would
    /// pick the start (per area, or per solid angle for distant lights), `emission_pdf_w` the
    /// density of the emitted ray (position × direction), both with the light's selection
    /// probability; `cos_light` the emission cosine (1 for distant lights); delta lights
    /// cannot be connected to from their position, so they start `d_vc` at 0
    /// [tech. rep. (31)-(33)].
    pub fn light_start(
        w: &VcmWeights,
        direct_pdf: f32,
        emission_pdf_w: f32,
        cos_light: f32,
        delta_light: bool,
    ) -> PartialSums {
        let d_vc = if delta_light { 0.0 } else { cos_light / emission_pdf_w };
        PartialSums { d_vcm: direct_pdf / emission_pdf_w, d_vc, d_vm: d_vc * w.vc }
    }

    /// After a segment of length `distance` (`None`: the first segment of a distant light,
    /// whose densities are per solid angle) arrived at a vertex with cosine `cos_fix` there.
    pub fn after_hit(&mut self, distance: Option<f32>, cos_fix: f32) {
        if let Some(d) = distance {
            self.d_vcm *= d * d;
        }
        self.d_vcm /= cos_fix;
        self.d_vc /= cos_fix;
        self.d_vm /= cos_fix;
    }

    /// After sampling the next direction with densities `pdf_fwd_w`/`pdf_rev_w` and cosine
    /// `cos_out` [tech. rep. (34)-(36)]. A delta event's reverse density equals its forward one.
    pub fn after_scatter(
        &mut self,
        w: &VcmWeights,
        delta: bool,
        cos_out: f32,
        pdf_fwd_w: f32,
        pdf_rev_w: f32,
    ) {
        if delta {
            self.d_vcm = 0.0;
            self.d_vc *= cos_out;
            self.d_vm *= cos_out;
        } else {
            let g = cos_out / pdf_fwd_w;
            self.d_vc = g * (self.d_vc * pdf_rev_w + self.d_vcm + w.vm);
            self.d_vm = g * (self.d_vm * pdf_rev_w + self.d_vcm * w.vc + 1.0);
            self.d_vcm = 1.0 / pdf_fwd_w;
        }
    }
}

/// A view sub-path hitting a light (t = 0) [tech. rep. (42)-(43)]: `direct_pdf` and
/// `emission_pdf_w` as in [`PartialSums::light_start`], for the point hit.
pub fn emitter_hit_weight(camera: &PartialSums, direct_pdf: f32, emission_pdf_w: f32) -> f32 {
    1.0 / (1.0 + direct_pdf * camera.d_vcm + emission_pdf_w * camera.d_vc)
}

/// Next-event estimation (t = 1) [tech. rep. (44)-(45)]. `direct_pdf_w`: the light sample's
/// density per solid angle at the view vertex without the selection probability `pick`
/// (for point lights d², the area density 1 converted); `emission_pdf_w`: emission density
/// without `pick`; `bsdf_fwd_w` is 0 for delta lights (no BSDF sample can hit them).
#[allow(clippy::too_many_arguments)]
pub fn next_event_weight(
    w: &VcmWeights,
    camera: &PartialSums,
    pick: f32,
    direct_pdf_w: f32,
    emission_pdf_w: f32,
    cos_to_light: f32,
    cos_at_light: f32,
    bsdf_fwd_w: f32,
    bsdf_rev_w: f32,
) -> f32 {
    let w_light = bsdf_fwd_w / (pick * direct_pdf_w);
    let w_camera = (emission_pdf_w * cos_to_light / (direct_pdf_w * cos_at_light))
        * (w.vm + camera.d_vcm + camera.d_vc * bsdf_rev_w);
    1.0 / (w_light + 1.0 + w_camera)
}

/// A connection between a view and a light vertex [tech. rep. (40)-(41)]: `*_pdf_a` are the
/// densities of each side sampling the other's vertex (per area), `*_rev_w` each vertex's
/// reverse density of its own predecessor.
pub fn connection_weight(
    w: &VcmWeights,
    camera: &PartialSums,
    light: &PartialSums,
    camera_to_light_pdf_a: f32,
    light_to_camera_pdf_a: f32,
    camera_rev_w: f32,
    light_rev_w: f32,
) -> f32 {
    let w_light = camera_to_light_pdf_a * (w.vm + light.d_vcm + light.d_vc * light_rev_w);
    let w_camera = light_to_camera_pdf_a * (w.vm + camera.d_vcm + camera.d_vc * camera_rev_w);
    1.0 / (w_light + 1.0 + w_camera)
}

/// A light vertex connected to the camera (s = 1) [tech. rep. (46)-(47)]: `camera_pdf_a` is
/// the camera's per-pixel density of choosing the vertex, per area.
pub fn camera_connection_weight(
    w: &VcmWeights,
    light: &PartialSums,
    camera_pdf_a: f32,
    light_rev_w: f32,
) -> f32 {
    let w_light = camera_pdf_a / w.light_paths * (w.vm + light.d_vcm + light.d_vc * light_rev_w);
    1.0 / (w_light + 1.0)
}

/// A merge of a view vertex with a photon [tech. rep. (37)-(39)]: `camera_fwd_w` is the view
/// vertex's density of the photon's incoming direction, `camera_rev_w` of its own predecessor.
pub fn merge_weight(
    w: &VcmWeights,
    camera: &PartialSums,
    light: &PartialSums,
    camera_fwd_w: f32,
    camera_rev_w: f32,
) -> f32 {
    let w_light = light.d_vcm * w.vc + light.d_vm * camera_fwd_w;
    let w_camera = camera.d_vcm * w.vc + camera.d_vm * camera_rev_w;
    1.0 / (w_light + 1.0 + w_camera)
}

#[cfg(test)]
mod tests {
    //! The constant-cost weights against the general evaluator (n_i = nΦ) on random paths:
    //! both must agree, technique by technique, and sum to one.

    use super::*;
    use crate::mis::full_path::{FullPath, FullVertex, MergeSetup, Technique, TechniqueSet};
    use crate::sampling::Sampler;

    /// A random full path given by the quantities the sub-path walks see.
    struct Synthetic {
        k: usize,
        /// d[i]: length of segment (i−1, i), i ≥ 1.
        d: Vec<f32>,
        /// Cosines at x_i of segments (i−1, i) and (i, i+1).
        cos_in: Vec<f32>,
        cos_out: Vec<f32>,
        /// Solid-angle densities of the direction towards x_i from x_{i−1} and from x_{i+1}.
        pfw: Vec<f32>,
        prw: Vec<f32>,
        delta: Vec<bool>,
        pick: f32,
        pdf_pos: f32,
    }

    fn synthetic(s: &mut Sampler, k: usize, with_delta: bool) -> Synthetic {
        let mut u = |lo: f32, hi: f32| lo + (hi - lo) * s.next_f32();
        let d = (0..=k).map(|i| if i == 0 { 0.0 } else { u(0.2, 2.0) }).collect();
        let cos_in = (0..=k).map(|_| u(0.1, 1.0)).collect();
        let cos_out = (0..=k).map(|_| u(0.1, 1.0)).collect();
        let mut delta: Vec<bool> =
            (0..=k).map(|i| with_delta && i > 0 && i < k && u(0.0, 1.0) < 0.3).collect();
        delta[0] = false;
        let mut pfw: Vec<f32> = (0..=k).map(|_| u(0.05, 3.0)).collect();
        let mut prw: Vec<f32> = (0..=k).map(|_| u(0.05, 3.0)).collect();
        // A delta vertex scatters with a discrete probability, the same both ways.
        for j in 1..k {
            if delta[j] {
                let p = u(0.3, 1.0);
                pfw[j + 1] = p;
                prw[j - 1] = p;
            }
        }
        Synthetic {
            k,
            d,
            cos_in,
            cos_out,
            pfw,
            prw,
            delta,
            pick: u(0.2, 1.0),
            pdf_pos: u(0.5, 5.0),
        }
    }

    impl Synthetic {
        fn full_path(&self) -> FullPath {
            let k = self.k;
            let vertices = (0..=k)
                .map(|i| FullVertex {
                    pdf_camera_a: if i == 0 {
                        1.0
                    } else {
                        (self.pfw[i] * self.cos_in[i] / (self.d[i] * self.d[i])) as f64
                    },
                    pdf_light_a: if i == k {
                        (self.pick * self.pdf_pos) as f64
                    } else if i == 0 {
                        0.0
                    } else {
                        (self.prw[i] * self.cos_out[i] / (self.d[i + 1] * self.d[i + 1])) as f64
                    },
                    pdf_camera_w: self.pfw[i],
                    pdf_light_w: self.prw[i],
                    distance_prev: self.d[i],
                    delta: self.delta[i],
                    photon_density: 0.0,
                })
                .collect();
            FullPath {
                vertices,
                light_hittable: true,
                light_area: 1.0 / self.pdf_pos,
                light_selection: self.pick,
                light_at_infinity: false,
            }
        }

        /// The view sub-path's sums at x_1 … x_k.
        fn camera_sums(&self, w: &VcmWeights) -> Vec<PartialSums> {
            let mut out = vec![PartialSums::default(); self.k + 1];
            let mut sums = PartialSums::camera_start(w, self.pfw[1]);
            sums.after_hit(Some(self.d[1]), self.cos_in[1]);
            out[1] = sums;
            for j in 1..self.k {
                let rev = if j >= 1 { self.prw[j - 1] } else { 0.0 };
                sums.after_scatter(w, self.delta[j], self.cos_out[j], self.pfw[j + 1], rev);
                sums.after_hit(Some(self.d[j + 1]), self.cos_in[j + 1]);
                out[j + 1] = sums;
            }
            out
        }

        /// The light sub-path's sums at x_{k−1} … x_1.
        fn light_sums(&self, w: &VcmWeights) -> Vec<PartialSums> {
            let k = self.k;
            let mut out = vec![PartialSums::default(); k + 1];
            let direct = self.pick * self.pdf_pos;
            let mut sums = PartialSums::light_start(
                w,
                direct,
                direct * self.prw[k - 1],
                self.cos_in[k],
                false,
            );
            sums.after_hit(Some(self.d[k]), self.cos_out[k - 1]);
            out[k - 1] = sums;
            for j in (2..k).rev() {
                sums.after_scatter(
                    w,
                    self.delta[j],
                    self.cos_in[j],
                    self.prw[j - 1],
                    self.pfw[j + 1],
                );
                sums.after_hit(Some(self.d[j]), self.cos_out[j - 1]);
                out[j - 1] = sums;
            }
            out
        }

        /// The fast weight of a technique (0 where the technique cannot sample the path).
        fn fast_weight(&self, w: &VcmWeights, t: Technique, set: &TechniqueSet) -> f32 {
            let k = self.k;
            let cam = self.camera_sums(w);
            let light = self.light_sums(w);
            if !self.full_path().is_valid(t, set) {
                return 0.0;
            }
            match t {
                Technique::Connection { s } if s == k + 1 => {
                    let direct = self.pick * self.pdf_pos;
                    emitter_hit_weight(&cam[k], direct, direct * self.prw[k - 1])
                }
                Technique::Connection { s } if s == k => next_event_weight(
                    w,
                    &cam[k - 1],
                    self.pick,
                    self.pdf_pos * self.d[k] * self.d[k] / self.cos_in[k],
                    self.pdf_pos * self.prw[k - 1],
                    self.cos_out[k - 1],
                    self.cos_in[k],
                    self.pfw[k],
                    if k >= 2 { self.prw[k - 2] } else { 0.0 },
                ),
                Technique::Connection { s: 1 } => {
                    let camera_pdf_a = self.pfw[1] * self.cos_in[1] / (self.d[1] * self.d[1]);
                    camera_connection_weight(w, &light[1], camera_pdf_a, self.pfw[2])
                }
                Technique::Connection { s } => connection_weight(
                    w,
                    &cam[s - 1],
                    &light[s],
                    self.pfw[s] * self.cos_in[s] / (self.d[s] * self.d[s]),
                    self.prw[s - 1] * self.cos_out[s - 1] / (self.d[s] * self.d[s]),
                    self.prw[s - 2],
                    self.pfw[s + 1],
                ),
                Technique::Merge { i } => {
                    merge_weight(w, &cam[i], &light[i], self.pfw[i + 1], self.prw[i - 1])
                }
            }
        }
    }

    #[test]
    fn fast_weights_equal_the_general_evaluator_and_sum_to_one() {
        let mut sampler = Sampler::from_seed(23);
        let merge_area = 2e-3f32;
        let light_paths = 1024.0f32;
        for trial in 0..600 {
            let k = 3 + trial % 8;
            let path = synthetic(&mut sampler, k, trial % 3 == 0);
            let full = path.full_path();
            for set in [TechniqueSet::BPT, TechniqueSet::VCM] {
                let w = VcmWeights::new(merge_area, light_paths, true, set.merges);
                let setup =
                    MergeSetup { merge_area: merge_area as f64, light_paths: light_paths as f64 };
                let reuse = vec![light_paths as f64; k + 1];
                let mut sum = 0.0f64;
                for t in full.techniques() {
                    let general = full.balance_weight(t, &set, &setup, &reuse);
                    let fast = path.fast_weight(&w, t, &set) as f64;
                    assert!(
                        (general - fast).abs() < 1e-4 * general.max(1e-3),
                        "trial {trial}, k {k}, {t:?}: fast {fast} vs general {general}"
                    );
                    sum += fast;
                }
                assert!((sum - 1.0).abs() < 1e-4, "trial {trial}: fast weights sum to {sum}");
            }
        }
    }
}
