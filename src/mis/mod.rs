//! Multiple importance sampling for the bidirectional engine, all balance heuristic:
//! * `vcm_sums`: plain VCM's and BPT's constant-cost recursive partial sums;
//! * `full_path`: the general evaluator, any per-merge reuse factor on an assembled full path
//!   (vcm-corr, ovcm-corr, `--general-mis`), the reference the others are tested against;
//! * `split_path`: OVCM's and VCM*'s weights from the two stored sub-paths, without
//!   assembling a path;
//! * `prepared_side`: a side prepared once for every technique joined at its last vertex (a
//!   photon's light side at trace time, a view vertex's view side), which the split
//!   evaluator reads for OVCM (δ = 0) and the uniform count instead of walking it;
//! * `sub_path`: the per-vertex record all of them read;
//! * `reuse`: how a merge counts (the reuse rule each heuristic is), and which evaluator weighs.

pub mod correlation;
pub mod full_path;
pub mod prepared_side;
pub mod reuse;
pub mod split_path;
pub mod sub_path;
pub mod vcm_sums;

pub use full_path::{FullPath, FullVertex, MergeSetup, Technique, TechniqueSet};
